"""Which HTTP parser and event loop a server runs (service.http.connections): httptools and
uvloop when installed, h11 and asyncio as the fallback, and a clear error for one asked for
that is missing. (Both parsers' header timeouts run against real servers in
test_hostile_http.py.)"""

from __future__ import annotations

import pytest
from uvicorn.protocols.http.h11_impl import H11Protocol
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from service.http import connections
from service.http.protocols import TimedH11Protocol
from service.http.protocols_httptools import TimedHttpToolsProtocol
from service.server import serve
from service.settings import Settings


@pytest.fixture
def missing(monkeypatch: pytest.MonkeyPatch) -> None:
    """httptools and uvloop as if not installed."""
    monkeypatch.setattr(connections, "_installed", lambda module: False)


def test_installed_parser_and_loop_are_the_defaults() -> None:
    settings = Settings()
    assert (settings.http_parser, settings.event_loop) == ("auto", "auto")
    assert connections.parser_name("auto") == "httptools"
    assert connections.loop_name("auto") == "uvloop"
    assert connections.parser_name("h11") == "h11"
    assert connections.loop_name("asyncio") == "asyncio"


@pytest.mark.usefixtures("missing")
def test_without_httptools_and_uvloop_auto_falls_back_to_h11_and_asyncio() -> None:
    assert connections.parser_name("auto") == "h11"
    assert connections.loop_name("auto") == "asyncio"
    assert connections.protocol_class("auto") is TimedH11Protocol


@pytest.mark.usefixtures("missing")
@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: connections.parser_name("httptools"), "http_parser: .*got 'httptools'"),
        (lambda: connections.loop_name("uvloop"), "event_loop: .*got 'uvloop'"),
    ],
)
def test_a_missing_parser_or_loop_asked_for_is_an_error(call: object, match: str) -> None:
    with pytest.raises(connections.ServerOptionError, match=match):
        call()  # type: ignore[operator]


@pytest.mark.usefixtures("missing")
def test_serve_stops_with_a_message_for_a_missing_parser(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("GRASP_HTTP_PARSER", "httptools")
    monkeypatch.setenv("GRASP_STORE_DIR", "")
    assert serve() == 2
    assert "http_parser: expected an installed parser" in capsys.readouterr().err


def test_protocol_classes_carry_the_header_timeout() -> None:
    fast = connections.timed_protocol(2.5, "httptools")
    slow = connections.timed_protocol(3.5, "h11")
    assert issubclass(fast, TimedHttpToolsProtocol) and issubclass(fast, HttpToolsProtocol)
    assert issubclass(slow, TimedH11Protocol) and issubclass(slow, H11Protocol)
    assert (fast.header_timeout_s, slow.header_timeout_s) == (2.5, 3.5)  # type: ignore[attr-defined]
    for parser, path in connections.PROTOCOLS.items():
        name = path.partition(":")[2]
        assert connections.protocol_class(parser).__name__ == name
