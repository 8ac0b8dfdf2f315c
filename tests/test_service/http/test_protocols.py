"""The httptools protocol's header timer, driven by hand: bytes fed to the protocol, the
timer's expiry called directly, a transport that records what is written (no clock, no
sockets). The same behaviour against real servers, with both parsers, is in
test_hostile_http.py."""

from __future__ import annotations

import asyncio
import json
from typing import Any

from uvicorn.config import Config
from uvicorn.server import ServerState

from service.http.protocols_httptools import TimedHttpToolsProtocol


class Transport(asyncio.Transport):
    """What the protocol writes, and whether it closed the connection."""

    def __init__(self) -> None:
        super().__init__()
        self.written = b""
        self.closed = False

    def write(self, data: bytes | bytearray | memoryview) -> None:
        self.written += bytes(data)

    def close(self) -> None:
        self.closed = True

    def is_closing(self) -> bool:
        return self.closed

    def get_extra_info(self, name: str, default: Any = None) -> Any:
        return {"peername": ("127.0.0.1", 50000), "sockname": ("127.0.0.1", 8000)}.get(
            name, default
        )

    def pause_reading(self) -> None:
        pass

    def resume_reading(self) -> None:
        pass


def _protocol(app: Any) -> tuple[TimedHttpToolsProtocol, Transport]:
    config = Config(app=app, http="httptools", lifespan="off", log_level="warning")
    protocol = type("P", (TimedHttpToolsProtocol,), {"header_timeout_s": 3600.0})
    p = protocol(config=config, server_state=ServerState(), app_state={})
    transport = Transport()
    p.connection_made(transport)
    return p, transport


def test_a_pipelined_half_request_never_cuts_the_answer_before_it() -> None:
    """Request 1 is answered while request 2's headers are half there: the timer's expiry
    during answer 1 does nothing; answer 1 is whole; then request 2 is timed again and gets
    the 408 and the close."""

    async def main() -> None:
        go = asyncio.Event()

        async def app(scope: Any, receive: Any, send: Any) -> None:
            await go.wait()
            headers = [(b"content-length", b"3")]
            await send({"type": "http.response.start", "status": 200, "headers": headers})
            await send({"type": "http.response.body", "body": b"one"})

        p, transport = _protocol(app)
        assert p._header_timer is not None  # armed at the opening
        p.data_received(b"GET /1 HTTP/1.1\r\nHost: x\r\n\r\nGET /2 HTTP/1.1\r\nHo")
        assert p._in_headers and p._header_timer is not None  # request 2's headers: timed
        p._header_timer_fired(3600.0)  # the timer expires while answer 1 is under way
        assert transport.written == b"" and not transport.closed
        go.set()
        for _ in range(100):
            if transport.written.endswith(b"one"):
                break
            await asyncio.sleep(0)
        assert transport.written.startswith(b"HTTP/1.1 200 OK\r\n")
        assert transport.written.endswith(b"\r\n\r\none") and not transport.closed
        assert p._header_timer is not None  # answer 1 done: request 2 timed again
        answer_1 = transport.written
        p._header_timer_fired(3600.0)
        head, _, body = transport.written[len(answer_1) :].partition(b"\r\n\r\n")
        assert head.startswith(b"HTTP/1.1 408 Request Timeout\r\n"), head
        assert b"content-type: application/problem+json" in head
        assert json.loads(body)["type"].endswith("/request-timeout")
        assert transport.closed
        p._cancel_header_timer()

    asyncio.run(asyncio.wait_for(main(), 30))


def test_complete_headers_cancel_the_timer_and_silence_is_a_plain_close() -> None:
    async def main() -> None:
        async def app(scope: Any, receive: Any, send: Any) -> None:
            await send({"type": "http.response.start", "status": 204, "headers": []})
            await send({"type": "http.response.body", "body": b""})

        p, _ = _protocol(app)
        p.data_received(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n")
        assert p._header_timer is None and not p._in_headers
        silent, quiet = _protocol(app)
        silent._header_timer_fired(3600.0)  # nothing of a request arrived
        assert quiet.written == b"" and quiet.closed
        for _ in range(100):
            await asyncio.sleep(0)
        p.connection_lost(None)

    asyncio.run(asyncio.wait_for(main(), 30))
