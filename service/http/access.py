"""Who may call the service: bearer tokens, cross-origin pages, and a fair share per client.

:func:`install` wraps the app in two layers (outermost first):

* **CORS** (``GRASP_CORS_ORIGINS``, empty by default: no cross-origin calls): pages of the
  listed origins (or of any, ``*``) may call the API from a browser with the
  ``Authorization`` and ``Content-Type`` headers. The service authenticates by a header, never
  by cookies, so it never allows credentials: ``*`` is never combined with them. A preflight
  that is refused is a 403 problem (``cors-refused``).
* **Access**, on every request whose path is ``/v1`` or under it (whatever routes exist, so a
  new route is covered without an edit here), and on ``/metrics`` when
  ``GRASP_METRICS_PUBLIC=false``. Everything else stays open: ``/healthz``, ``/readyz``,
  ``/docs``, ``/openapi.json``, ``/viewer`` and the static files.

  - With ``GRASP_API_TOKENS`` set, a request needs ``Authorization: Bearer <token>`` with one
    of the listed tokens: no token, a wrong one, or another scheme is a 401 problem with
    ``WWW-Authenticate: Bearer``; a read-only token on a route that changes the mesh store is
    a 403. Which routes do is declared where they are declared, as a dependency:
    ``dependencies=[Depends(require_write)]`` (:func:`require_write`). The presented token is
    compared with every listed one in constant time (SHA-256 digests through
    :func:`hmac.compare_digest`, all of them, no early exit); only digests are kept in memory,
    and no token is ever logged or put in an answer (a token is named by its ``NAME``). Not
    set: the service is open, as it was, and its start-up log says so.
  - Each client (its token's name; its address when the service is open) may have
    ``GRASP_CLIENT_CONCURRENCY`` requests waiting or running at once; one more is a 429
    problem with ``Retry-After``, answered after a short pause (:data:`REFUSE_PAUSE_S`) so a
    client that retries at once cannot turn refusals into a busy loop. The request's client
    is also the owner of its planning jobs (:data:`service.runtime.workers.JOB_OWNER`): the pool
    serves waiting jobs fairly between clients.

Why a middleware and not only dependencies: a dependency runs once FastAPI has matched the route
and read its body, inside the body limits of :mod:`service.http.middleware`. The token check
must answer before all of that, on any path under ``/v1`` (an unknown one too: no route is
left open by forgetting a dependency, and nothing about the routes shows without a token), and
the per-client cap must count a request for as long as it holds its connection, body included.
So :class:`Access` authenticates and caps; for the scope it looks up the route the request
matches and enforces what that route declares (:func:`require_write`) right there, in the
order the service always had: token (401), scope (403), cap (429), then the body's limits. The
dependency itself applies the same rule to a route reached without :class:`Access`. The token
the request presented is in its scope (:data:`TOKEN_KEY`) for the routes.

Token syntax, the same in a file and in the list: one entry ``TOKEN [ro|rw] [NAME]`` per line
of the file (``#`` starts a comment, blank lines are skipped) or per comma of the list.
``TOKEN`` is at least 16 characters of ``A-Z a-z 0-9 - . _ ~ + /`` (RFC 6750's token68, with
optional trailing ``=``); ``rw`` (the default) may do everything, ``ro`` every read; ``NAME``
(letters, digits, ``- _ . @``, default ``token-<entry number>``) names the token in logs,
error details and ``/metrics``. A ``GRASP_API_TOKENS`` value that starts with ``/``, ``.`` or
``~`` is a file's path (the file must exist); any other is the list. Errors name the entry by
its number and never show a field's text (a space instead of a comma turns the next token into
the scope or the name field: ``'SECRET1 SECRET2'``), only its length.
"""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import logging
import re
import stat
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fastapi import Request
from prometheus_client import Counter, Gauge
from starlette.datastructures import Headers
from starlette.middleware.cors import CORSMiddleware
from starlette.responses import Response
from starlette.routing import Match
from starlette.types import ASGIApp, Receive, Scope, Send

from service.http.handlers import response as problem_response
from service.http.openapi import operations
from service.problems import ProblemError
from service.runtime.workers import JOB_OWNER

if TYPE_CHECKING:
    from fastapi import FastAPI

    from service.http.metrics import Metrics
    from service.settings import Settings

logger = logging.getLogger(__name__)

#: the realm of every ``WWW-Authenticate`` challenge
REALM = "grasp-planner"
MIN_TOKEN_CHARS = 16
_TOKEN = re.compile(r"[A-Za-z0-9._~+/-]+=*")
_NAME = re.compile(r"[A-Za-z0-9._@-]{1,64}")
#: how long a request over its client's cap waits for its 429 (seconds)
REFUSE_PAUSE_S = 0.25
#: how often a client over its cap is logged, at most (seconds)
_LOG_EVERY_S = 60.0
#: where :class:`Access` leaves the request's :class:`Token` in its scope (absent: open)
TOKEN_KEY = "grasp.token"
#: what a cross-origin page may send and read
CORS_METHODS = ("GET", "POST", "DELETE")
CORS_HEADERS = ("authorization", "content-type")
CORS_EXPOSE = ("retry-after", "www-authenticate")


class AccessConfigError(ValueError):
    """``GRASP_API_TOKENS`` cannot be used; the message names the entry, never a token."""


@dataclass(frozen=True)
class Token:
    """One accepted token: its name, whether it may write, and the SHA-256 of the token
    (the token itself is not kept)."""

    name: str
    write: bool
    digest: bytes


@dataclass(frozen=True)
class TokenTable:
    """The tokens of ``GRASP_API_TOKENS`` and where they came from (for the start-up log)."""

    tokens: tuple[Token, ...]
    source: str
    #: something the operator should fix (a token file others can read), for the log
    warning: str | None = None

    def match(self, presented: bytes) -> Token | None:
        """The listed token equal to ``presented``, or None; in constant time: every listed
        digest is compared, whatever matches first."""
        digest = hashlib.sha256(presented).digest()
        found = None
        for token in self.tokens:
            if hmac.compare_digest(digest, token.digest):
                found = token
        return found

    def describe(self) -> str:
        rw = sum(t.write for t in self.tokens)
        ro = len(self.tokens) - rw
        return f"{len(self.tokens)} tokens ({rw} read-write, {ro} read-only) from {self.source}"


def parse_tokens(entries: Iterable[tuple[int, str]], where: str, source: str) -> TokenTable:
    """The table of ``entries`` (entry number, text ``TOKEN [ro|rw] [NAME]``); ``where`` names
    the place in errors (``line``, ``entry``)."""
    tokens: list[Token] = []
    names: dict[str, int] = {}  # name: its entry number
    digests: set[bytes] = set()
    hint = "" if where == "line" else " (a value starting with / . or ~ is read as a file's path)"
    for number, text in entries:
        fields = text.split()
        at = f"GRASP_API_TOKENS {where} {number}"
        if len(fields) > 3:
            raise AccessConfigError(
                f"{at}: expected 'TOKEN [ro|rw] [NAME]'; got {len(fields)} fields{hint}"
            )
        secret = fields[0]
        if len(secret) < MIN_TOKEN_CHARS or not _TOKEN.fullmatch(secret):
            raise AccessConfigError(
                f"{at}: a token must be at least {MIN_TOKEN_CHARS} characters of A-Z a-z 0-9 "
                f"- . _ ~ + / (optionally ending in =); this one has {len(secret)} characters"
                f"{'' if _TOKEN.fullmatch(secret) else ' and others'}{hint}"
            )
        scope = fields[1] if len(fields) > 1 else "rw"
        if scope not in ("ro", "rw"):
            raise AccessConfigError(
                f"{at}: expected the scope 'ro' or 'rw' as the second field; got "
                f"{_described(scope)}{hint}"
            )
        name = fields[2] if len(fields) > 2 else f"token-{number}"
        if not _NAME.fullmatch(name):
            raise AccessConfigError(
                f"{at}: a name is 1 to 64 letters, digits or - _ . @; got {_described(name)}"
            )
        if name in names:
            raise AccessConfigError(f"{at}: the name is taken by entry {names[name]}")
        digest = hashlib.sha256(secret.encode("ascii")).digest()
        if digest in digests:
            raise AccessConfigError(f"{at}: the same token as an earlier entry")
        names[name] = number
        digests.add(digest)
        tokens.append(Token(name, scope == "rw", digest))
    if not tokens:
        raise AccessConfigError(
            f"GRASP_API_TOKENS is set but {source} lists no token (unset it to run an open service)"
        )
    return TokenTable(tuple(tokens), source)


def _described(value: str) -> str:
    """A field of a token entry, described without its text (it may be a token: a space
    where a comma belongs makes the next token the scope or the name)."""
    kind = "a token-like value" if len(value) >= MIN_TOKEN_CHARS else "a value"
    return f"{kind} of {len(value)} characters (not shown: it may be a secret)"


def read_tokens(value: str | None) -> TokenTable | None:
    """The tokens ``GRASP_API_TOKENS`` gives: None when it is not set (an open service), the
    entries of the file it names, or those of the comma-separated list it is."""
    if value is None or not value.strip():
        return None
    value = value.strip()
    if value[0] in "/.~":
        path = Path(value).expanduser()
        try:
            text = path.read_text(encoding="utf-8")
            mode = path.stat().st_mode
        except (OSError, UnicodeDecodeError) as exc:
            raise AccessConfigError(
                f"GRASP_API_TOKENS names the file {str(path)!r}, which cannot be read "
                f"({type(exc).__name__}: {exc.strerror if isinstance(exc, OSError) else exc})"
            ) from None
        lines = [(i, line.split("#", 1)[0].strip()) for i, line in enumerate(text.splitlines(), 1)]
        table = parse_tokens([(i, t) for i, t in lines if t], "line", f"the file {path}")
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            warning = (
                f"the token file {path} can be read by other users (mode "
                f"{stat.S_IMODE(mode):o}); chmod 600 it"
            )
            table = TokenTable(table.tokens, table.source, warning)
        return table
    items = [item.strip() for item in value.split(",")]
    return parse_tokens(
        [(i, t) for i, t in enumerate(items, 1) if t], "entry", "the list in GRASP_API_TOKENS"
    )


def settings_tokens(settings: Settings) -> TokenTable | None:
    """The token table of ``settings.api_tokens`` (None: an open service).

    Raises
    ------
    AccessConfigError
    """
    raw = settings.api_tokens.get_secret_value() if settings.api_tokens is not None else None
    return read_tokens(raw)


def _challenge(error: str | None = None, **params: str) -> str:
    parts = [f'realm="{REALM}"']
    if error:
        parts.append(f'error="{error}"')
    parts += [f'{k}="{v}"' for k, v in params.items()]
    return "Bearer " + ", ".join(parts)


def read_only(method: str, path: str, token: Token) -> ProblemError:
    """The 403 ``read-only-token`` of ``token`` on ``method path``, a write."""
    return ProblemError(
        403,
        "Read-only token",
        f"{method} {path} changes the mesh store and needs a read-write token; "
        f"the token {token.name!r} is read-only",
        field="authorization",
        kind="read-only-token",
        headers={"WWW-Authenticate": _challenge("insufficient_scope", scope="rw")},
    )


async def require_write(request: Request) -> None:
    """The dependency of a route that changes the mesh store (uploading, deleting a mesh): a
    read-only token may not call it (403 ``read-only-token``). Declared on the route,
    ``dependencies=[Depends(require_write)]``; :class:`Access` enforces it first (see the
    module's docstring), this is the same rule where the request's token is known."""
    token = request.scope.get(TOKEN_KEY)
    if isinstance(token, Token) and not token.write:
        raise read_only(request.method, request.url.path, token)


def declares_write(route: Any) -> bool:
    """Whether ``route`` (or its router) declares :func:`require_write` in its
    ``dependencies``."""
    declared = getattr(route, "dependencies", None) or ()
    return any(getattr(d, "dependency", None) is require_write for d in declared)


def write_operations(routes: Iterable[Any]) -> set[tuple[str, str]]:
    """The operations (lower-case method, path template) of ``routes`` that need a read-write
    token: their route declares :func:`require_write`."""
    return {op for op, route in operations(routes).items() if declares_write(route)}


class AccessMetrics:
    """What access control counts, in the app's registry (``/metrics``)."""

    def __init__(self, metrics: Metrics) -> None:
        r = metrics.registry
        self.refused = Counter(
            "grasp_auth_refused",
            "Requests refused for their token (missing, invalid, read-only)",
            ["reason"],
            registry=r,
        )
        self.limited = Counter(
            "grasp_client_limited",
            "Requests refused with 429: the client's cap (GRASP_CLIENT_CONCURRENCY)",
            ["client"],
            registry=r,
        )
        self.active = Gauge(
            "grasp_clients_active", "Clients with requests waiting or running", registry=r
        )
        self.in_flight = Gauge(
            "grasp_client_requests_in_flight",
            "Requests waiting or running, counted against the clients' caps",
            registry=r,
        )
        self.cors_refused = Counter(
            "grasp_cors_refused", "Cross-origin preflights refused", registry=r
        )


class Access:
    """ASGI middleware: the token check and the per-client cap on ``/v1`` (and ``/metrics``
    when it is not public); see the module's docstring."""

    def __init__(
        self,
        app: ASGIApp,
        tokens: TokenTable | None,
        cap: int,
        metrics_public: bool,
        counters: AccessMetrics,
        route_of: Callable[[Scope], Any] | None = None,
        refuse_pause_s: float = REFUSE_PAUSE_S,
    ) -> None:
        self.app = app
        self.tokens = tokens
        self.cap = cap
        self.metrics_public = metrics_public
        self.counters = counters
        self.route_of = route_of
        self.refuse_pause_s = refuse_pause_s
        self.in_flight: dict[str, int] = {}
        self._logged: dict[str, float] = {}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        path = str(scope.get("path", ""))
        root = str(scope.get("root_path", "")).rstrip("/")
        if root and path.startswith(root + "/"):
            path = path[len(root) :]
        api = path == "/v1" or path.startswith("/v1/")
        if scope["type"] == "websocket":  # none exists today; one under /v1 needs a token too
            if api and self.tokens is not None and self._authenticate(scope)[0] is None:
                await send({"type": "websocket.close", "code": 1008})
                return
            await self.app(scope, receive, send)
            return
        guarded_metrics = path == "/metrics" and self.tokens is not None and not self.metrics_public
        if not (api or guarded_metrics):
            await self.app(scope, receive, send)
            return
        method = str(scope.get("method", "GET"))
        if self.tokens is not None:
            token, refusal = self._authenticate(scope)
            if token is None:
                assert refusal is not None
                await self._refuse(scope, receive, send, refusal)
                return
            if api and not token.write and self._needs_write(scope):
                self.counters.refused.labels("read-only").inc()
                answer = problem_response(read_only(method, path, token))
                await self._refuse(scope, receive, send, answer)
                return
            scope[TOKEN_KEY] = token
            key, label, who = f"token:{token.name}", token.name, f"the token {token.name!r}"
        else:
            host = (scope.get("client") or ("unknown", 0))[0]
            key, label, who = f"address:{host}", "anonymous", f"the address {host}"
        if not api:  # /metrics: a token is enough, no cap
            await self.app(scope, receive, send)
            return
        held = self.in_flight.get(key, 0)
        if self.cap and held >= self.cap:
            await self._refuse(scope, receive, send, await self._over_cap(key, label, who, held))
            return
        self.in_flight[key] = held + 1
        self._gauges()
        owner = JOB_OWNER.set(key)
        try:
            await self.app(scope, receive, send)
        finally:
            JOB_OWNER.reset(owner)
            left = self.in_flight.get(key, 1) - 1
            if left > 0:
                self.in_flight[key] = left
            else:
                self.in_flight.pop(key, None)
            self._gauges()

    async def _over_cap(self, key: str, label: str, who: str, held: int) -> Response:
        """The 429 for a client over its cap (counted, logged at most every
        :data:`_LOG_EVERY_S`, answered after :attr:`refuse_pause_s`)."""
        self.counters.limited.labels(label).inc()
        now = time.monotonic()
        if now - self._logged.get(key, -_LOG_EVERY_S) >= _LOG_EVERY_S:
            if len(self._logged) > 1000:  # many addresses: forget the old ones
                self._logged = {k: t for k, t in self._logged.items() if now - t < _LOG_EVERY_S}
            self._logged[key] = now
            logger.warning(
                "%s is over its cap of %d requests waiting or running "
                "(GRASP_CLIENT_CONCURRENCY): answering 429",
                who,
                self.cap,
            )
        await asyncio.sleep(self.refuse_pause_s)
        return problem_response(
            ProblemError(
                429,
                "Too many requests",
                f"{who} already has {held} requests waiting or running, the limit per client "
                "(GRASP_CLIENT_CONCURRENCY); retry when one has finished",
                kind="client-limit",
                headers={"Retry-After": "1"},
            )
        )

    def _needs_write(self, scope: Scope) -> bool:
        """Whether the route ``scope`` matches declares :func:`require_write`."""
        route = self.route_of(scope) if self.route_of is not None else None
        return route is not None and declares_write(route)

    def _gauges(self) -> None:
        self.counters.active.set(len(self.in_flight))
        self.counters.in_flight.set(sum(self.in_flight.values()))

    def _authenticate(self, scope: Scope) -> tuple[Token | None, Response | None]:
        """The request's token, or the 401 to answer. Nothing of the presented credential
        goes into the answer or the log."""
        assert self.tokens is not None
        given = [v for k, v in scope.get("headers") or [] if k.lower() == b"authorization"]
        if not given:
            return None, self._unauthorized(
                "missing",
                "this service needs a token: send the header `Authorization: Bearer <token>`",
                _challenge(),
            )
        if len(given) > 1:
            return None, self._unauthorized(
                "invalid",
                "more than one Authorization header; send one: `Authorization: Bearer <token>`",
                _challenge("invalid_request"),
            )
        scheme, _, credential = given[0].strip().partition(b" ")
        credential = credential.strip()
        if scheme.lower() != b"bearer" or not credential:
            return None, self._unauthorized(
                "invalid",
                "the Authorization header does not hold a bearer token; send "
                "`Authorization: Bearer <token>`",
                _challenge("invalid_request"),
            )
        token = self.tokens.match(credential)
        if token is None:
            return None, self._unauthorized(
                "invalid",
                "the bearer token is not one of this service's tokens",
                _challenge("invalid_token"),
            )
        return token, None

    def _unauthorized(self, reason: str, detail: str, challenge: str) -> Response:
        self.counters.refused.labels(reason).inc()
        return problem_response(
            ProblemError(
                401,
                "Unauthorized",
                detail,
                field="authorization",
                kind="unauthorized",
                headers={"WWW-Authenticate": challenge},
            )
        )

    async def _refuse(self, scope: Scope, receive: Receive, send: Send, answer: Response) -> None:
        """Send a refusal; the route it was for (if any) goes into the scope, so the request
        counter of ``/metrics`` files it under that route."""
        if self.route_of is not None and "route" not in scope:
            route = self.route_of(scope)
            if route is not None:
                scope["route"] = route
        await answer(scope, receive, send)


class Cors(CORSMiddleware):
    """Starlette's CORS middleware, whose refused preflights are problem+json (403
    ``cors-refused``) without any ``Access-Control-Allow-*`` header."""

    def __init__(self, app: ASGIApp, origins: tuple[str, ...], counter: Counter) -> None:
        super().__init__(
            app,
            allow_origins=origins,
            allow_methods=CORS_METHODS,
            allow_headers=CORS_HEADERS,
            allow_credentials=False,
            expose_headers=CORS_EXPOSE,
            max_age=600,
        )
        self.counter = counter

    def preflight_response(self, request_headers: Headers) -> Response:
        response = super().preflight_response(request_headers)
        if response.status_code < 400:
            return response
        self.counter.inc()
        origin = request_headers["origin"]
        method = request_headers["access-control-request-method"]
        if not self.is_allowed_origin(origin):
            detail = f"the origin {origin!r} is not allowed (GRASP_CORS_ORIGINS)"
            field = "origin"
        elif method not in self.allow_methods:
            detail = (
                f"the method {method!r} is not allowed from another origin; allowed: "
                f"{', '.join(CORS_METHODS)}"
            )
            field = "access-control-request-method"
        else:
            asked = request_headers.get("access-control-request-headers", "")
            extra = sorted(
                {h.strip().lower() for h in asked.split(",") if h.strip()} - set(self.allow_headers)
            )
            detail = (
                f"the headers {extra} are not allowed from another origin; allowed: "
                f"{', '.join(CORS_HEADERS)} (and the CORS-safelisted ones)"
            )
            field = "access-control-request-headers"
        return problem_response(
            ProblemError(
                403,
                "Cross-origin request refused",
                detail,
                field=field,
                kind="cors-refused",
                headers={"Vary": "Origin"},
            )
        )


def _router_match(app: FastAPI) -> Callable[[Scope], Any]:
    def first(routes: Iterable[Any], scope: Scope) -> Any:
        for route in routes:
            match, _ = route.matches(scope)
            if match == Match.FULL:
                # an included APIRouter (service/http/routers/) matches as a whole: its own route
                inner = getattr(route, "original_router", None)
                return route if inner is None else first(inner.routes, scope)
        return None

    def route_of(scope: Scope) -> Any:
        return first(app.router.routes, scope)

    return route_of


def install(app: FastAPI, settings: Settings, metrics: Metrics) -> TokenTable | None:
    """Add CORS and access control to ``app`` (call it where the middleware should sit: the
    layers added after it wrap it) and log who may call; the token table (None: open).

    Raises
    ------
    AccessConfigError
        ``GRASP_API_TOKENS`` cannot be used (the message names the entry).
    """
    tokens = settings_tokens(settings)
    counters = AccessMetrics(metrics)
    app.add_middleware(
        Access,
        tokens=tokens,
        cap=settings.client_concurrency,
        metrics_public=settings.metrics_public,
        counters=counters,
        route_of=_router_match(app),
    )
    if settings.cors_origins:
        app.add_middleware(Cors, origins=settings.cors_origins, counter=counters.cors_refused)
    cap = (
        f"at most {settings.client_concurrency} requests waiting or running per client"
        if settings.client_concurrency
        else "no cap per client"
    )
    cors = ", ".join(settings.cors_origins) or "none"
    if tokens is None:
        logger.warning(
            "access: open: GRASP_API_TOKENS is not set, so anyone who can reach the port may "
            "upload, plan and delete meshes; %s (by address); cross-origin pages: %s",
            cap,
            cors,
        )
        if "*" in settings.cors_origins:
            logger.warning("access: open and GRASP_CORS_ORIGINS='*': any web page may call it")
    else:
        if tokens.warning:
            logger.warning("access: %s", tokens.warning)
        logger.info(
            "access: bearer tokens required on /v1%s: %s; %s (by token); cross-origin pages: %s",
            "" if settings.metrics_public else " and /metrics",
            tokens.describe(),
            cap,
            cors,
        )
    app.state.access_tokens = tokens
    return tokens


def document(
    doc: dict[str, Any],
    settings: Settings,
    tokens: TokenTable | None,
    writes: set[tuple[str, str]],
) -> None:
    """Declare access in the OpenAPI document ``doc``: with tokens, the bearer scheme (the
    docs page's Authorize button) on every ``/v1`` operation (and ``/metrics`` unless public),
    and which operations need a read-write token (``writes``, from :func:`write_operations`);
    in any case a section of the description."""
    cap = settings.client_concurrency
    limit = (
        f"Each client (its token, or its address when the service is open) may have {cap} "
        "requests waiting or running at once; one more is a 429 with `Retry-After`, and the "
        "planning workers are shared fairly between the clients that wait."
        if cap
        else "There is no cap on the requests of one client (`GRASP_CLIENT_CONCURRENCY=0`)."
    )
    if tokens is None:
        text = (
            "This service is **open**: `GRASP_API_TOKENS` is not set, so no token is needed. "
            + limit
        )
    else:
        text = (
            "Every `/v1` operation needs `Authorization: Bearer <token>`: press **Authorize** "
            "and paste your token (the page keeps it until it is reloaded). A read-only token "
            "may plan, evaluate and read; uploading and deleting meshes need a read-write one. "
            "No token or a wrong one is a 401, a read-only token on a write a 403. " + limit
        )
        doc.setdefault("components", {})["securitySchemes"] = {
            "bearer": {
                "type": "http",
                "scheme": "bearer",
                "description": "a token of GRASP_API_TOKENS (ask the service's operator)",
            }
        }
        for path, item in doc.get("paths", {}).items():
            metrics_guarded = path == "/metrics" and not settings.metrics_public
            if not (path.startswith("/v1/") or metrics_guarded):
                continue
            for method, op in item.items():
                op["security"] = [{"bearer": []}]
                if path.startswith("/v1/") and (method, path) in writes:
                    op["description"] = (
                        op.get("description", "") + "\n\nNeeds a read-write token."
                    ).lstrip()
    doc["info"]["description"] = doc["info"].get("description", "") + "\n### Access\n\n" + text
