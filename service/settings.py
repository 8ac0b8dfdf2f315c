"""Service settings, from environment variables prefixed ``GRASP_`` (pydantic-settings).

``GRASP_PORT=9000 grasp-planner serve`` or, in a container, ``-e GRASP_POOL_SIZE=4``.
"""

from __future__ import annotations

import ipaddress
import re
from typing import Annotated, Any, Literal
from urllib.parse import urlsplit

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from planner import limits


class Settings(BaseSettings):
    """Limits, pool and cache of the REST service.

    Attributes
    ----------
    host, port
        Where ``grasp-planner serve`` listens.
    workers : int
        uvicorn worker processes (each has its own planning pool and mesh cache; more than
        one needs the mesh store, ``store_dir``, so that every worker serves every mesh).
    pool_size : int
        Planning worker processes per server process.
    queue_size : int
        Requests that may wait for a free planning worker; beyond it: 503.
    deadline_s : float
        Per-request deadline (queueing plus work); beyond it: 504 and the worker is replaced.
    max_body_bytes : int
        Largest request body accepted (counted on the bytes received); beyond it: 413.
    max_json_bytes : int
        Largest JSON body accepted (plans, whole grasps, force closure; inline meshes ride in
        it): decoding JSON takes far more memory than the bytes, so this is smaller than
        ``max_body_bytes``, which bounds uploaded mesh files; beyond it: 413.
    max_mesh_faces : int
        Largest mesh accepted; beyond it: 413.
    cache_bytes : int
        Byte bound of the mesh cache (least recently used meshes are evicted first).
    worker_memory_bytes : int
        Address-space limit of each planning worker (a hostile file fails alone); 0: none.
    plan_threads : int
        Threads per plan for the epsilon hulls (the pool already runs plans in parallel).
    preload_demo : bool
        Load the built-in demo mesh as id ``demo`` at start-up.
    api_tokens : SecretStr or None
        Who may call ``/v1`` (:mod:`service.http.access`): a token file's path (starting with ``/``,
        ``.`` or ``~``) or a comma-separated list of entries ``TOKEN [ro|rw] [NAME]``. Not set:
        the service is open (and its start-up log says so).
    metrics_public : bool
        ``/metrics`` answers without a token even when ``api_tokens`` is set (``false``: it
        needs one, read-only is enough).
    cors_origins : tuple of str
        Origins (``scheme://host[:port]``) whose pages may call the API from a browser, or
        ``*`` for any; comma-separated; empty (the default): no cross-origin calls.
    client_concurrency : int
        Requests one client (a token, or an address when the service is open) may have waiting
        or running at once; beyond it: 429. 0: no cap.
    store_dir : str or None
        Directory of the durable mesh store (:mod:`service.store.durable`): every uploaded mesh
        is on disk there before its 201, and every worker process serves it. Unset: ``serve`` uses
        ``~/.local/share/grasp-planner/meshes`` (``$XDG_DATA_HOME``), an app built directly
        (tests) none; empty: none (meshes live in memory only, ``workers`` must be 1).
    store_bytes : int
        Byte bound of the store's mesh files (least recently used meshes are evicted first),
        and separately of the stored hands' files (the hands stored longest ago go first).
    header_timeout_s : float
        Seconds a request's headers may take to arrive (from the connection's opening, or from
        the first byte of a further request on it); beyond it: 408 and the connection is closed.
    body_timeout_s : float
        Seconds a request's body may take to arrive, from its first read; beyond it: 408.
    http_parser : {"auto", "httptools", "h11"}
        uvicorn's HTTP parser (:mod:`service.http.connections`): ``auto``, httptools when it
        is installed, else h11.
    event_loop : {"auto", "uvloop", "asyncio"}
        The server's event loop: ``auto``, uvloop when it is installed, else asyncio's own.
    allowed_hosts : tuple of str
        Host names (the ``Host`` header, without its port) requests may use, comma-separated,
        or ``*`` for any; empty (the default): ``localhost``, ``127.0.0.1``, ``::1`` and
        ``host`` unless it is 0.0.0.0 or :: (:mod:`service.http.guard`). Other names: 421.
    trusted_proxies : tuple of str
        Addresses or networks (``10.0.0.0/8``) of reverse proxies whose ``X-Forwarded-For``
        and ``X-Forwarded-Proto`` headers are believed, comma-separated, or ``*``; empty (the
        default): none, the client is the peer of the connection.
    docs_url : str
        The documentation site that the ``/docs`` page links to (``make docs-serve`` serves it
        at the default, ``http://127.0.0.1:8001/``): an ``http`` or ``https`` URL; empty: no
        link.
    job_table : str
        What the planning workers run (``module:attr``, a mapping from job name to function,
        see :class:`service.runtime.workers.WorkerPool`), for ``serve`` and ``batch`` alike: the
        service's own :data:`service.jobs.JOBS` (the default), or a table that extends it.
        The test suite's ``tests/pool_jobs.py`` adds jobs whose duration the test controls.
    """

    model_config = SettingsConfigDict(env_prefix="GRASP_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(8000, ge=1, le=65535)
    workers: int = Field(1, ge=1, le=64)
    pool_size: int = Field(2, ge=1, le=64)
    queue_size: int = Field(16, ge=0, le=10_000)
    deadline_s: float = Field(30.0, gt=0, le=3600)
    max_body_bytes: int = Field(64 * 1024 * 1024, ge=1024)
    max_json_bytes: int = Field(16 * 1024 * 1024, ge=1024)
    max_mesh_faces: int = Field(limits.MAX_FACES, ge=4)
    cache_bytes: int = Field(512 * 1024 * 1024, ge=1024 * 1024)
    worker_memory_bytes: int = Field(3 * 1024**3, ge=0)
    plan_threads: int = Field(1, ge=1, le=16)
    preload_demo: bool = True
    api_tokens: SecretStr | None = None
    metrics_public: bool = True
    cors_origins: Annotated[tuple[str, ...], NoDecode] = ()
    client_concurrency: int = Field(4, ge=0, le=10_000)

    @field_validator("cors_origins", mode="before")
    @classmethod
    def _origins(cls, value: Any) -> tuple[str, ...]:
        """``GRASP_CORS_ORIGINS="http://lab-pc:8888, https://notebooks.lab"``: each an origin
        as a browser sends it (scheme, host, optional port; no path), or ``*`` alone."""
        items = value.split(",") if isinstance(value, str) else list(value or ())
        origins = [str(item).strip() for item in items if str(item).strip()]
        if "*" in origins:
            if len(origins) > 1:
                raise ValueError("cors_origins: '*' allows every origin; give it alone")
            return ("*",)
        out = []
        for origin in origins:
            parts = urlsplit(origin)
            if (
                parts.scheme.lower() not in ("http", "https")
                or not parts.hostname
                or parts.path not in ("", "/")
                or parts.query
                or parts.fragment
                or parts.username is not None
            ):
                raise ValueError(
                    "cors_origins: expected origins like 'http://lab-pc:8888' (http or https, "
                    f"a host, an optional port, no path) or '*'; got {origin!r}"
                )
            out.append(origin.rstrip("/").lower())
        return tuple(dict.fromkeys(out))

    store_dir: str | None = None
    store_bytes: int = Field(10 * 1024**3, ge=1024 * 1024)
    header_timeout_s: float = Field(10.0, gt=0, le=3600)
    body_timeout_s: float = Field(60.0, gt=0, le=24 * 3600)
    http_parser: Literal["auto", "httptools", "h11"] = "auto"
    event_loop: Literal["auto", "uvloop", "asyncio"] = "auto"
    trusted_proxies: Annotated[tuple[str, ...], NoDecode] = ()
    allowed_hosts: Annotated[tuple[str, ...], NoDecode] = ()
    docs_url: str = "http://127.0.0.1:8001/"
    job_table: str = Field("service.jobs:JOBS", pattern=r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")

    @field_validator("allowed_hosts", mode="before")
    @classmethod
    def _hosts(cls, value: Any) -> tuple[str, ...]:
        """``GRASP_ALLOWED_HOSTS="lab-pc, lab-pc.example.org, 192.168.1.20"``: names or
        addresses (IPv6 with or without brackets), or ``*``."""
        items = value.split(",") if isinstance(value, str) else list(value or ())
        hosts = [str(item).strip().lower() for item in items if str(item).strip()]
        if "*" in hosts:
            if len(hosts) > 1:
                raise ValueError("allowed_hosts: '*' allows every name; give it alone")
            return ("*",)
        out = []
        for host in hosts:
            name = host[1:-1] if host.startswith("[") and host.endswith("]") else host
            is_name = re.fullmatch(r"[a-z0-9]([a-z0-9.-]*[a-z0-9])?\.?", name) is not None
            if not (is_name or _is_ip(name)):
                raise ValueError(
                    "allowed_hosts: expected host names or addresses without a port or scheme "
                    f"(like 'lab-pc' or '192.168.1.20'), or '*'; got {host!r}"
                )
            out.append(name.rstrip("."))
        return tuple(dict.fromkeys(out))

    @field_validator("trusted_proxies", mode="before")
    @classmethod
    def _proxies(cls, value: Any) -> tuple[str, ...]:
        """``GRASP_TRUSTED_PROXIES="127.0.0.1, 10.0.0.0/8"``: addresses or networks, or ``*``."""
        items = value.split(",") if isinstance(value, str) else list(value or ())
        proxies = [str(item).strip() for item in items if str(item).strip()]
        if "*" in proxies:
            if len(proxies) > 1:
                raise ValueError("trusted_proxies: '*' trusts every peer; give it alone")
            return ("*",)
        for proxy in proxies:
            try:
                ipaddress.ip_network(proxy, strict=False)
            except ValueError:
                raise ValueError(
                    "trusted_proxies: expected IP addresses or networks like '127.0.0.1' or "
                    f"'10.0.0.0/8', or '*'; got {proxy!r}"
                ) from None
        return tuple(dict.fromkeys(proxies))

    @field_validator("docs_url")
    @classmethod
    def _docs_url(cls, value: str) -> str:
        """An absolute http(s) URL, or empty for no link."""
        value = value.strip()
        parts = urlsplit(value)
        if value and (parts.scheme.lower() not in ("http", "https") or not parts.hostname):
            raise ValueError(
                "docs_url: expected an http or https URL like 'http://127.0.0.1:8001/' or "
                f"empty (no link); got {value!r}"
            )
        return value


def _is_ip(text: str) -> bool:
    try:
        ipaddress.ip_address(text)
    except ValueError:
        return False
    return True
