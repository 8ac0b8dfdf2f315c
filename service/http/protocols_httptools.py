"""uvicorn's httptools protocol with the header timeout of :mod:`service.http.protocols`.

Imported only when httptools is installed (:func:`service.http.connections.parser_name`).
"""

from __future__ import annotations

import asyncio

from uvicorn.protocols.http.httptools_impl import STATUS_LINE, HttpToolsProtocol

from service.http.protocols import HeaderTimer
from service.problems import PROBLEM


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
        super().connection_made(transport)
        self._arm_header_timer(self.loop)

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
        head = [STATUS_LINE[408]]
        for name, value in self.server_state.default_headers:
            head.extend([name, b": ", value, b"\r\n"])
        head.extend(
            [
                b"content-type: " + PROBLEM.encode() + b"\r\n",
                b"content-length: " + str(len(body)).encode() + b"\r\n",
                b"connection: close\r\n\r\n",
            ]
        )
        self.transport.write(b"".join(head) + body)
        self.transport.close()
