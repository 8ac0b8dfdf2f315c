"""uvicorn's HTTP protocols with a timeout on a request's headers (``GRASP_HEADER_TIMEOUT_S``).

uvicorn's protocols have a keep-alive timeout between requests but none while a request's
headers arrive, so a connection that sends half a header stays open for good (and 60 of them
hold 60 sockets). Both protocols here arm a timer when a connection opens and when the first
byte of a further request arrives; if the request's headers are not complete when it fires,
the client gets a 408 ``request-timeout`` problem and the connection is closed; a connection
that sent nothing is closed without an answer.

* :class:`service.http.protocols_httptools.TimedHttpToolsProtocol`: uvicorn's httptools
  protocol (llhttp, in C), the default when httptools is installed;
* :class:`TimedH11Protocol`: uvicorn's h11 protocol (pure Python), the fallback.

Which one a server runs is :func:`service.http.connections.parser_name`'s choice.
"""

from __future__ import annotations

import asyncio
import functools
import logging

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from service.http.handlers import response as problem_response
from service.problems import PROBLEM, ProblemError
from service.settings import Settings

logger = logging.getLogger(__name__)


def header_timeout_problem(seconds: float) -> ProblemError:
    """The 408 for a request whose headers did not arrive within ``seconds``."""
    return ProblemError(
        408,
        "Request timeout",
        f"the request's headers did not arrive within {seconds:g} s (GRASP_HEADER_TIMEOUT_S)",
        kind="request-timeout",
    )


@functools.cache
def _environment_header_timeout() -> float:
    """``GRASP_HEADER_TIMEOUT_S`` of the environment (a worker process of ``--workers N``)."""
    return Settings().header_timeout_s


class HeaderTimer:
    """The timer of a request's headers, shared by both protocols: armed when a connection
    opens and at the first byte of a further request, cancelled when the headers are complete.
    The protocol says, when it fires, whether part of a request's headers has arrived."""

    #: seconds; None: ``GRASP_HEADER_TIMEOUT_S`` from the environment
    header_timeout_s: float | None = None
    _header_timer: asyncio.TimerHandle | None = None

    def _arm_header_timer(self, loop: asyncio.AbstractEventLoop) -> None:
        if self._header_timer is None:
            seconds = self.header_timeout_s
            if seconds is None:
                seconds = _environment_header_timeout()
            self._header_timer = loop.call_later(seconds, self._header_timer_fired, seconds)

    def _cancel_header_timer(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _header_timer_fired(self, seconds: float) -> None:
        self._header_timer = None
        self._headers_too_slow(seconds)

    def _headers_too_slow(self, seconds: float) -> None:
        raise NotImplementedError

    @staticmethod
    def _timeout_answer(seconds: float, client: tuple[str, int] | None) -> bytes:
        """The 408 problem's body (and its log line)."""
        problem = header_timeout_problem(seconds)
        logger.info("closing a connection from %s: %s", _peer(client), problem.detail)
        return bytes(problem_response(problem).body)


class TimedH11Protocol(HeaderTimer, H11Protocol):
    """uvicorn's h11 protocol with a timeout on a request's headers (see the module): the
    fallback when httptools is not installed."""

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        self._header_timer = None
        super().connection_made(transport)
        self._arm_header_timer(self.loop)

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        if self.conn.their_state is h11.IDLE and self.conn.trailing_data[0]:
            self._arm_header_timer(self.loop)  # part of a request's headers: until the timer
        elif self.conn.their_state is not h11.IDLE:
            self._cancel_header_timer()  # the headers are complete

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_header_timer()
        super().connection_lost(exc)

    def on_response_complete(self) -> None:
        super().on_response_complete()  # between requests: uvicorn's keep-alive timeout
        self._cancel_header_timer()

    def _headers_too_slow(self, seconds: float) -> None:
        if self.transport.is_closing() or self.conn.their_state is not h11.IDLE:
            return
        if not self.conn.trailing_data[0]:  # nothing of a request arrived: a plain close
            self.transport.close()
            return
        body = self._timeout_answer(seconds, self.client)
        try:
            for event in (
                h11.Response(
                    status_code=408,
                    reason=b"Request Timeout",
                    headers=[
                        (b"content-type", PROBLEM.encode()),
                        (b"content-length", str(len(body)).encode()),
                        (b"connection", b"close"),
                    ],
                ),
                h11.Data(data=body),
                h11.EndOfMessage(),
            ):
                self.transport.write(self.conn.send(event) or b"")
        except h11.LocalProtocolError:
            pass  # the connection's state does not allow an answer: close it anyway
        self.transport.close()


def _peer(client: tuple[str, int] | None) -> str:
    return f"{client[0]}:{client[1]}" if client else "an unknown peer"
