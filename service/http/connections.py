"""What uvicorn is told about connections: how long a request's headers may take, which peers
may speak for a client (``X-Forwarded-For``), and an access log without query strings.

* **The HTTP parser and the event loop** (``GRASP_HTTP_PARSER``, ``GRASP_EVENT_LOOP``, both
  ``auto`` by default): httptools (llhttp, in C) and uvloop (libuv) when they are installed,
  else h11 and asyncio's own loop (:func:`parser_name`, :func:`loop_name`). Under a flood the
  server's event loop is the bottleneck, and httptools on uvloop costs it 0.44x the CPU per
  shed request of h11 on asyncio, 0.57x per health check (docs/reliability.md,
  ``bench/protocols.py``).
* **Header timeout** (``GRASP_HEADER_TIMEOUT_S``): both parsers' protocols answer a request
  whose headers do not arrive in time with a 408 and close the connection
  (:mod:`service.http.protocols`). (The body's timeout, ``GRASP_BODY_TIMEOUT_S``, is the ASGI
  intake's: :class:`service.http.middleware.Intake`.)
* **Trusted proxies** (``GRASP_TRUSTED_PROXIES``, default none): uvicorn reads
  ``X-Forwarded-For`` and ``X-Forwarded-Proto`` only from these peers (its
  ``forwarded_allow_ips``); uvicorn's own default trusts 127.0.0.1, so any local client
  could name itself anyone and dodge the per-client cap.
* **Access log** (:func:`log_config`): uvicorn's access lines without the query string (a
  client may put a token there: ``?access_token=...`` is refused, but it would be logged).
"""

from __future__ import annotations

import asyncio
import copy
import importlib
import importlib.util
import logging
from typing import Any, Literal

from uvicorn.config import LOGGING_CONFIG

from service.settings import Settings

#: the protocol class of each HTTP parser (``module:class``; a worker process of
#: ``--workers N`` imports it, the header timeout from ``GRASP_HEADER_TIMEOUT_S``)
PROTOCOLS = {
    "httptools": "service.http.protocols_httptools:TimedHttpToolsProtocol",
    "h11": "service.http.protocols:TimedH11Protocol",
}


class ServerOptionError(ValueError):
    """A parser or event loop was asked for that is not installed (``GRASP_HTTP_PARSER``,
    ``GRASP_EVENT_LOOP``)."""


def _installed(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def parser_name(setting: str) -> Literal["httptools", "h11"]:
    """The HTTP parser for ``GRASP_HTTP_PARSER``: ``auto`` is httptools when it is installed,
    else h11.

    Raises
    ------
    ServerOptionError
        ``httptools`` was asked for and is not installed.
    """
    if setting == "h11":
        return "h11"
    if _installed("httptools"):
        return "httptools"
    if setting == "httptools":
        raise ServerOptionError(
            "http_parser: expected an installed parser; got 'httptools', which is not "
            "installed (pip install httptools, or GRASP_HTTP_PARSER=h11)"
        )
    return "h11"


def loop_name(setting: str) -> Literal["uvloop", "asyncio"]:
    """uvicorn's event loop for ``GRASP_EVENT_LOOP``: ``auto`` is uvloop when it is installed,
    else asyncio's own.

    Raises
    ------
    ServerOptionError
        ``uvloop`` was asked for and is not installed.
    """
    if setting == "asyncio":
        return "asyncio"
    if _installed("uvloop"):
        return "uvloop"
    if setting == "uvloop":
        raise ServerOptionError(
            "event_loop: expected an installed event loop; got 'uvloop', which is not "
            "installed (pip install uvloop, or GRASP_EVENT_LOOP=asyncio)"
        )
    return "asyncio"


def protocol_class(parser: str) -> type[asyncio.Protocol]:
    """The protocol class of ``parser`` (``GRASP_HTTP_PARSER``, see :func:`parser_name`)."""
    module, _, name = PROTOCOLS[parser_name(parser)].partition(":")
    cls: type[asyncio.Protocol] = getattr(importlib.import_module(module), name)
    return cls


def timed_protocol(seconds: float, parser: str = "auto") -> type[asyncio.Protocol]:
    """:func:`protocol_class` with a header timeout of ``seconds`` (one server process)."""
    base = protocol_class(parser)
    return type(base.__name__, (base,), {"header_timeout_s": seconds})


class DropQueryString(logging.Filter):
    """Removes the query string from uvicorn's access log lines (``GET /v1/meshes/demo``, not
    ``GET /v1/meshes/demo?access_token=...``)."""

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if isinstance(args, tuple) and len(args) == 5 and isinstance(args[2], str):
            path, sep, _ = args[2].partition("?")
            if sep:
                record.args = (args[0], args[1], path + "?...", args[3], args[4])
        return True


def log_config() -> dict[str, Any]:
    """uvicorn's logging configuration, its access handler filtered by
    :class:`DropQueryString` (a dict: worker processes of ``--workers N`` build it again)."""
    config = copy.deepcopy(LOGGING_CONFIG)
    config.setdefault("filters", {})["drop_query"] = {"()": f"{__name__}.DropQueryString"}
    config["handlers"]["access"]["filters"] = ["drop_query"]
    return config


def proxy_options(settings: Settings) -> dict[str, Any]:
    """uvicorn's ``proxy_headers`` and ``forwarded_allow_ips`` for ``GRASP_TRUSTED_PROXIES``:
    forwarded headers are read only from the listed peers, and from none by default."""
    if not settings.trusted_proxies:
        return {"proxy_headers": False, "forwarded_allow_ips": ""}
    return {"proxy_headers": True, "forwarded_allow_ips": ",".join(settings.trusted_proxies)}
