"""uvicorn's httptools protocol with the header timeout of :mod:`service.http.protocols`, and
the overload's 503 answered in the protocol.

**The refusal in the protocol.** While the service is full, a work request's 503 is answered
here, when its headers are parsed, before any ASGI task is made: the app's
:class:`service.http.middleware.Refusal` (``app.state.refusal``) says whether it is refused,
and the protocol writes its answer (the same status line, headers and problem+json body as the
ASGI layer :class:`service.http.middleware.Shed` sends, with ``Retry-After`` and the CORS
headers of an allowed page), counts it and logs its access line as uvicorn would. Under a
flood these refusals are most of what the event loop does; as an ASGI request each one cost a
task, a turn of the loop before it ran, and the ASGI layers' calls, and every health check and
every new connection waited behind them (docs/reliability.md, session 15). The body that
follows the headers is read and dropped, the connection kept alive, as before. A pipelined
request behind an unfinished answer, the h11 protocol and the test clients get the same 503
from :class:`~service.http.middleware.Shed`.

Imported only when httptools is installed (:func:`service.http.connections.parser_name`).
"""

from __future__ import annotations

import asyncio
import time
from typing import Any

from uvicorn._types import ASGI3Application
from uvicorn.middleware.proxy_headers import ProxyHeadersMiddleware
from uvicorn.protocols.http.httptools_impl import (
    STATUS_LINE,
    HttpToolsProtocol,
    RequestResponseCycle,
)
from uvicorn.protocols.utils import get_path_with_query_string

from service.http.middleware import Refusal
from service.http.protocols import HeaderTimer
from service.problems import PROBLEM

#: how many ASGI wrappers (uvicorn's proxy headers, its message logger) may stand between the
#: server and the app whose ``state.refusal`` the protocol reads
_WRAPPERS = 8


def refusal_of(app: Any) -> tuple[Refusal | None, ProxyHeadersMiddleware | None]:
    """The :class:`Refusal` of the app that ``app`` is or wraps (uvicorn's ``loaded_app``:
    the app inside its ASGI wrappers), and uvicorn's proxy-headers wrapper among them (the
    client address of the access log line); None for what is not there."""
    proxy = None
    for _ in range(_WRAPPERS):
        if isinstance(app, ProxyHeadersMiddleware):
            proxy = app
        state = getattr(app, "state", None)
        refusal = getattr(state, "refusal", None) if state is not None else None
        if isinstance(refusal, Refusal):
            return refusal, proxy
        app = getattr(app, "app", None)
        if app is None:
            break
    return None, proxy


def _client(scope: Any, proxy: ProxyHeadersMiddleware | None) -> str:
    """The client's address as uvicorn's access log writes it, after its proxy headers
    (``X-Forwarded-For`` from a trusted peer: :func:`service.http.connections.proxy_options`)."""
    client = scope.get("client")
    if proxy is not None and client and client[0] in proxy.trusted_hosts:
        forwarded = [v for k, v in scope["headers"] if k == b"x-forwarded-for"]
        if forwarded:
            trusted = proxy.trusted_hosts
            host, port = trusted.get_trusted_client_address(b", ".join(forwarded).decode("latin1"))
            if host:
                client = (host, port)
    return f"{client[0]}:{client[1]}" if client else ""


def _head(status: int, headers: list[tuple[bytes, bytes]]) -> bytes:
    """An answer's status line and header lines, up to the blank line before its body."""
    head = [STATUS_LINE[status]]
    for name, value in headers:
        head.extend([name, b": ", value, b"\r\n"])
    head.append(b"\r\n")
    return b"".join(head)


class TimedHttpToolsProtocol(HeaderTimer, HttpToolsProtocol):
    """uvicorn's httptools protocol with a timeout on a request's headers.

    llhttp calls :meth:`on_message_begin` at a request's first byte and
    :meth:`on_headers_complete` at the end of its headers: the timer (armed at the
    connection's opening) is armed at the first and cancelled at the second. While an answer
    is under way the timer does nothing (a pipelined request's half headers never cut the
    answer before them); when that answer completes, a pipelined request whose headers are
    still arriving is timed again."""

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        self._header_timer = None
        self._in_headers = False  # part of a request's headers has arrived, not all of them
        self._refusal, self._proxy = refusal_of(self.app)
        super().connection_made(transport)
        self._arm_header_timer(self.loop)

    def _start_asgi_task(self, cycle: RequestResponseCycle, app: ASGI3Application) -> None:
        """A request whose headers are complete (and whose turn it is): refused here while
        the service is full (see the module), else its ASGI task, as uvicorn does."""
        refusal = self._refusal
        if refusal is not None and app is self.app and refusal.refuses(cycle.scope):
            self._refuse(cycle, refusal)
        else:
            super()._start_asgi_task(cycle, app)

    def _refuse(self, cycle: RequestResponseCycle, refusal: Refusal) -> None:
        """Answer ``cycle``'s request with the refusal's 503 and complete it, without a task:
        what uvicorn's cycle does for an ASGI app's answer (the status line, the server's
        default headers, the answer's, ``connection: close`` when the connection ends, the
        access log line), in one write."""
        start = time.perf_counter()
        answer = refusal.answer
        scope = cycle.scope
        headers = [*cycle.default_headers, *answer.headers, *refusal.cors_headers(scope["headers"])]
        if not cycle.keep_alive:
            headers.append((b"connection", b"close"))
        if self.access_log:
            self.access_logger.info(
                '%s - "%s %s HTTP/%s" %d',
                _client(scope, self._proxy),
                scope["method"],
                get_path_with_query_string(scope),
                scope["http_version"],
                answer.status,
            )
        cycle.response_started = cycle.response_complete = True
        if not self.transport.is_closing():
            self.transport.write(_head(answer.status, headers) + answer.body)
        cycle.message_event.set()
        if not cycle.keep_alive:
            self.transport.close()
        refusal.count(time.perf_counter() - start)
        cycle.on_response()

    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._in_headers = True
        self._arm_header_timer(self.loop)

    def on_headers_complete(self) -> None:
        self._in_headers = False
        self._cancel_header_timer()
        super().on_headers_complete()

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_header_timer()
        super().connection_lost(exc)

    def on_response_complete(self) -> None:
        super().on_response_complete()  # between requests: uvicorn's keep-alive timeout
        if self._in_headers:  # a pipelined request's headers are still arriving: timed
            self._arm_header_timer(self.loop)
        else:
            self._cancel_header_timer()

    def _headers_too_slow(self, seconds: float) -> None:
        if self.transport.is_closing():
            return
        if self.cycle is not None and not self.cycle.response_complete:
            return  # an answer is under way: its end arms the timer again (above)
        if not self._in_headers:  # nothing of a request arrived: a plain close
            self.transport.close()
            return
        body = self._timeout_answer(seconds, self.client)
        headers = [
            *self.server_state.default_headers,
            (b"content-type", PROBLEM.encode()),
            (b"content-length", str(len(body)).encode()),
            (b"connection", b"close"),
        ]
        self.transport.write(_head(408, headers) + body)
        self.transport.close()
