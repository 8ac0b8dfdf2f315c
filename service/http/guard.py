"""Requests a browser was tricked into sending: another site's form posts, DNS rebinding.

The service authenticates by a header, never by cookies, but an open service (no
``GRASP_API_TOKENS``, the default) needs no credential at all, so any web page its user opens
could use it through the browser:

* **Cross-site writes.** A page on any website can ``POST`` a multipart form or a
  ``text/plain`` body to ``http://127.0.0.1:8000/v1/meshes``: such requests need no CORS
  preflight, so the browser sends them (it only hides the answer). :class:`BrowserGuard`
  refuses a state-changing request (``POST``, ``PUT``, ``PATCH``, ``DELETE``) whose ``Origin``
  is another origin than the service's own (scheme-less ``host:port`` of the ``Host`` header)
  and not one of ``GRASP_CORS_ORIGINS``, or that has no ``Origin`` but a ``Sec-Fetch-Site`` of
  ``cross-site`` or ``same-site``: a 403 ``cors-refused`` problem. Programs (curl, Python,
  the CLI) send neither header and are not affected; the service's own pages (``/docs``,
  ``/viewer``) are same-origin.
* **DNS rebinding.** A page of ``evil.example`` whose name then resolves to 127.0.0.1 is
  same-origin with the service in the browser's eyes; its requests carry
  ``Host: evil.example``. Every request but the health checks (``/healthz``, ``/readyz``: a
  load balancer or a container's probe may name the service by any address) must name one
  of ``GRASP_ALLOWED_HOSTS`` in its ``Host`` header (the port is not compared); default: the
  loopback names and the address ``serve`` binds (unless that is a wildcard, 0.0.0.0 or ::).
  Otherwise a 421 ``host-not-allowed`` problem.
"""

from __future__ import annotations

from urllib.parse import urlsplit

from starlette.datastructures import Headers
from starlette.types import ASGIApp, Receive, Scope, Send

from service.http.handlers import response as problem_response
from service.problems import ProblemError

#: names of this machine that no other site can make a browser use for itself
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
#: bind addresses that are no name of the service
WILDCARDS = ("0.0.0.0", "::", "")
#: paths answered whatever the Host header says (they reveal and change nothing)
HEALTH_PATHS = ("/healthz", "/readyz")
WRITE_METHODS = ("POST", "PUT", "PATCH", "DELETE")


def allowed_hosts(configured: tuple[str, ...], bind_host: str) -> tuple[str, ...]:
    """The host names a request may use: ``configured`` (``GRASP_ALLOWED_HOSTS``; ``("*",)``:
    any), or by default the loopback names and ``bind_host`` unless it is a wildcard."""
    if configured:
        return configured
    extra = () if bind_host in WILDCARDS else (normal_host(bind_host),)
    return tuple(dict.fromkeys((*LOOPBACK_NAMES, *extra)))


def normal_host(name: str) -> str:
    """A host name as compared: lower case, no brackets around an IPv6 address, no final
    dot."""
    name = name.strip().lower()
    if name.startswith("[") and name.endswith("]"):
        name = name[1:-1]
    return name.rstrip(".")


def _split_host(value: str) -> tuple[str, int | None]:
    """(name, port) of a ``Host`` header value (``example.org:8000``, ``[::1]:8000``)."""
    value = value.strip()
    if value.startswith("["):
        name, _, rest = value[1:].partition("]")
        port = rest[1:] if rest.startswith(":") else ""
    elif value.count(":") == 1:
        name, _, port = value.partition(":")
    else:
        name, port = value, ""
    return normal_host(name), int(port) if port.isdigit() else None


class BrowserGuard:
    """ASGI middleware: the Host check and the cross-site write check (see the module)."""

    def __init__(self, app: ASGIApp, hosts: tuple[str, ...], cors_origins: tuple[str, ...]) -> None:
        self.app = app
        self.hosts = frozenset(normal_host(h) for h in hosts)
        self.any_host = "*" in hosts
        self.cors_origins = frozenset(cors_origins)
        self.shown = ", ".join(hosts)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        refusal = self._refusal(scope, headers)
        if refusal is None:
            await self.app(scope, receive, send)
        elif scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 1008})
        else:
            await problem_response(refusal)(scope, receive, send)

    def _refusal(self, scope: Scope, headers: Headers) -> ProblemError | None:
        path = str(scope.get("path", ""))
        if path in HEALTH_PATHS:
            return None
        host = headers.get("host")
        name, port = _split_host(host or "")
        if not self.any_host and name not in self.hosts:
            return ProblemError(
                421,
                "Misdirected request",
                f"the Host header {host!r} is not a name of this service (GRASP_ALLOWED_HOSTS: "
                f"{self.shown})",
                field="host",
                kind="host-not-allowed",
            )
        if scope["type"] == "http" and str(scope.get("method", "")) not in WRITE_METHODS:
            return None
        origin = headers.get("origin")
        if origin is not None:
            if self._same_origin(origin, name, port) or self._allowed(origin):
                return None
            return ProblemError(
                403,
                "Cross-origin request refused",
                f"the origin {origin!r} is not allowed (GRASP_CORS_ORIGINS)",
                field="origin",
                kind="cors-refused",
            )
        site = headers.get("sec-fetch-site", "").strip().lower()
        if site in ("cross-site", "same-site"):
            return ProblemError(
                403,
                "Cross-origin request refused",
                f"the request comes from another site (Sec-Fetch-Site: {site}) and names no "
                "allowed origin (GRASP_CORS_ORIGINS)",
                field="sec-fetch-site",
                kind="cors-refused",
            )
        return None

    def _allowed(self, origin: str) -> bool:
        return "*" in self.cors_origins or origin.rstrip("/").lower() in self.cors_origins

    @staticmethod
    def _same_origin(origin: str, host: str, port: int | None) -> bool:
        """Whether ``origin`` is the service's own (the Host's name and port; a missing port
        is the scheme's default)."""
        try:
            parts = urlsplit(origin)
            origin_port = parts.port
        except ValueError:
            return False
        if parts.scheme not in ("http", "https") or not parts.hostname:
            return False
        default = 443 if parts.scheme == "https" else 80
        return normal_host(parts.hostname) == host and (origin_port or default) == (port or default)
