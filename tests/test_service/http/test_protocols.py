"""The httptools protocol's header timer, driven by hand: bytes fed to the protocol, the
timer's expiry called directly, a transport that records what is written (no clock, no
sockets). The same behaviour against real servers, with both parsers, is in
test_hostile_http.py."""

from __future__ import annotations

import asyncio
import json
import logging
from types import SimpleNamespace
from typing import Any

import pytest
from uvicorn.config import Config
from uvicorn.middleware.proxy_headers import ProxyHeadersMiddleware
from uvicorn.server import ServerState

from service.http.metrics import Metrics
from service.http.middleware import Admission, Refusal, Shed
from service.http.protocols_httptools import TimedHttpToolsProtocol, refusal_of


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


# ------------------------------------------------ the overload's 503 answered in the protocol

PLAN_HEAD = (
    b"POST /v1/plan HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
    b"X-Forwarded-For: 10.9.8.7\r\n"
)
PLAN_BODY = b'{"mesh": "demo"}'


class Served:
    """An app with the service's refusal in its state (as ``create_app`` makes it) that
    counts its calls and answers 200 ``ok``."""

    def __init__(self, limit: int = 1, cors_origins: tuple[str, ...] = ()) -> None:
        self.saturated = False
        self.calls: list[str] = []
        self.state = SimpleNamespace(
            refusal=Refusal(
                overloaded=lambda: self.saturated,
                admission=Admission(limit),
                metrics=Metrics(),
                cors_origins=cors_origins,
                cors_expose=("Retry-After",),
            )
        )

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            return
        self.calls.append(f"{scope['method']} {scope['path']}")
        while (await receive()).get("more_body"):
            pass
        headers = [(b"content-length", b"2")]
        await send({"type": "http.response.start", "status": 200, "headers": headers})
        await send({"type": "http.response.body", "body": b"ok"})

    def counts(self) -> tuple[float, float]:
        """(refusals counted as shed, as ``unmatched`` 503s)."""
        metrics = self.state.refusal.metrics
        return (
            metrics.registry.get_sample_value("grasp_shed_total") or 0.0,
            metrics.registry.get_sample_value(
                "grasp_requests_total",
                {"method": "POST", "route": "unmatched", "status": "503"},
            )
            or 0.0,
        )


def _answers(written: bytes) -> list[tuple[str, dict[str, str], bytes]]:
    """The answers in ``written``: (status line, headers, body), by their Content-Length."""
    out = []
    while written:
        head, _, rest = written.partition(b"\r\n\r\n")
        status, *lines = head.decode().split("\r\n")
        headers = {k.lower(): v for k, v in (line.split(": ", 1) for line in lines)}
        n = int(headers["content-length"])
        out.append((status, headers, rest[:n]))
        written = rest[n:]
    return out


async def _settle(p: TimedHttpToolsProtocol) -> None:
    for _ in range(100):
        if not p.tasks:
            return
        await asyncio.sleep(0)


def test_a_full_service_refuses_work_in_the_protocol_without_an_asgi_task() -> None:
    """While the pool is saturated, a plan's headers get the overloaded 503 (problem+json,
    Retry-After) written by the protocol itself: no ASGI task is made and the app is never
    called; it is counted as shed and as an ``unmatched`` 503; its body, arriving after the
    answer, is dropped and the connection stays open for the next request, which the app
    answers. Once the pool has room, the same plan reaches the app."""

    async def main() -> None:
        app = Served()
        p, transport = _protocol(app)
        app.saturated = True
        p.data_received(PLAN_HEAD + b"Content-Length: %d\r\n\r\n" % len(PLAN_BODY))
        assert not p.tasks and app.calls == []  # answered before any task
        [(status, headers, body)] = _answers(transport.written)
        assert status == "HTTP/1.1 503 Service Unavailable"
        assert headers["content-type"] == "application/problem+json"
        assert headers["retry-after"] == "1" and "connection" not in headers
        assert json.loads(body)["type"].endswith("/overloaded")
        assert app.counts() == (1.0, 1.0)
        p.data_received(PLAN_BODY + b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        await _settle(p)
        assert app.calls == ["GET /healthz"] and not transport.closed
        app.saturated = False
        p.data_received(PLAN_HEAD + b"Content-Length: %d\r\n\r\n" % len(PLAN_BODY) + PLAN_BODY)
        await _settle(p)
        assert app.calls == ["GET /healthz", "POST /v1/plan"]
        assert [a[0].split()[1] for a in _answers(transport.written)] == ["503", "200", "200"]
        assert app.counts() == (1.0, 1.0)
        p.connection_lost(None)

    asyncio.run(asyncio.wait_for(main(), 30))


def test_a_full_admission_is_refused_in_the_protocol_and_other_requests_are_not() -> None:
    """Every place of the admission taken: a plan (and an upload) is refused by the protocol;
    a GET, and a POST outside ``/v1/``, go to the app as before."""

    async def main() -> None:
        app = Served(limit=1)
        assert app.state.refusal.admission.take()
        p, transport = _protocol(app)
        for request in (
            b"POST /v1/meshes HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n\r\n",
            b"GET /v1/meshes/demo HTTP/1.1\r\nHost: x\r\n\r\n",
            b"POST /other HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n\r\n",
        ):
            p.data_received(request)
            await _settle(p)
        assert app.calls == ["GET /v1/meshes/demo", "POST /other"]
        assert [a[0].split()[1] for a in _answers(transport.written)] == ["503", "200", "200"]
        p.connection_lost(None)

    asyncio.run(asyncio.wait_for(main(), 30))


def test_the_protocols_refusal_is_the_asgi_layers_answer_byte_for_byte() -> None:
    """The same refused plan from an allowed page, answered by the protocol and (with the
    protocol's refusal off, as for the h11 protocol) by the ASGI layer ``Shed`` in front of
    the app: the same status line, the same headers (the server's, Retry-After, the CORS
    headers the page needs) and the same body; with ``Connection: close`` both close."""

    async def answer(in_protocol: bool, close: bool) -> tuple[bytes, bool]:
        served = Served(cors_origins=("https://lab.example",))
        served.saturated = True

        async def hidden(scope: Any, receive: Any, send: Any) -> None:
            await served(scope, receive, send)  # (the protocol cannot find its refusal)

        # without a refusal in the protocol's reach: the ASGI layer in front of the app
        app: Any = served if in_protocol else Shed(hidden, served.state.refusal)
        p, transport = _protocol(app)
        p.server_state.default_headers = [(b"date", b"Thu, 24 Dec 2026 12:00:00 GMT")]
        head = PLAN_HEAD + b"Origin: https://lab.example\r\n"
        head += b"Connection: close\r\n" if close else b""
        p.data_received(head + b"Content-Length: %d\r\n\r\n" % len(PLAN_BODY) + PLAN_BODY)
        await _settle(p)
        assert served.calls == [] and served.counts() == (1.0, 1.0)
        assert bool(p.tasks) is False
        return transport.written, transport.closed

    async def main() -> None:
        for close in (False, True):
            ours, closed = await answer(True, close)
            theirs, closed_too = await answer(False, close)
            assert ours == theirs and closed is closed_too is close
            [(_, headers, _)] = _answers(ours)
            assert headers["access-control-allow-origin"] == "https://lab.example"
            assert headers["vary"] == "Origin" and headers["retry-after"] == "1"

    asyncio.run(asyncio.wait_for(main(), 30))


def test_the_protocols_refusal_logs_the_access_line_with_the_forwarded_client(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """The access log line of a refusal answered by the protocol is uvicorn's, with the client
    that the trusted peer (127.0.0.1) forwarded."""

    access = logging.getLogger("uvicorn.access")  # (uvicorn's own: it does not propagate)

    async def main() -> None:
        app = Served()
        app.saturated = True
        p, _ = _protocol(app)  # (its Config sets uvicorn's loggers up: the handler after it)
        access.addHandler(caplog.handler)
        access.setLevel(logging.INFO)
        p.data_received(PLAN_HEAD + b"Content-Length: %d\r\n\r\n" % len(PLAN_BODY) + PLAN_BODY)
        p.connection_lost(None)

    level = access.level
    try:
        asyncio.run(asyncio.wait_for(main(), 30))
    finally:
        access.removeHandler(caplog.handler)
        access.setLevel(level)
    lines = [r.getMessage() for r in caplog.records if r.name == "uvicorn.access"]
    assert lines == ['10.9.8.7:0 - "POST /v1/plan HTTP/1.1" 503'], lines


def test_the_protocol_finds_the_refusal_inside_uvicorns_wrappers() -> None:
    app = Served()
    wrapped = ProxyHeadersMiddleware(app, trusted_hosts="127.0.0.1")  # type: ignore[arg-type]
    assert refusal_of(wrapped) == (app.state.refusal, wrapped)
    assert refusal_of(SimpleNamespace(state=SimpleNamespace())) == (None, None)
