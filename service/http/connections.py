"""What uvicorn is told about connections: how long a request's headers may take, which peers
may speak for a client (``X-Forwarded-For``), and an access log without query strings.

* **Header timeout** (``GRASP_HEADER_TIMEOUT_S``): uvicorn's h11 protocol has a keep-alive
  timeout between requests but none while a request's headers arrive, so a connection that
  sends half a header stays open for good (and 60 of them hold 60 sockets).
  :class:`TimedH11Protocol` arms a timer when a connection opens and when the first byte of
  a further request arrives; if the request's headers are not complete when it fires, the
  client gets a 408 ``request-timeout`` problem and the connection is closed. (The body's
  timeout, ``GRASP_BODY_TIMEOUT_S``, is the ASGI intake's: :class:`service.http.middleware.Intake`.)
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
import functools
import logging
from typing import Any

import h11
from uvicorn.config import LOGGING_CONFIG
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


class TimedH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with a timeout on a request's headers (see the module)."""

    #: seconds; None: ``GRASP_HEADER_TIMEOUT_S`` from the environment
    header_timeout_s: float | None = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        self._header_timer: asyncio.TimerHandle | None = None
        super().connection_made(transport)
        self._arm_header_timer()

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        if self.conn.their_state is h11.IDLE and self.conn.trailing_data[0]:
            self._arm_header_timer()  # part of a request's headers: they have until the timer
        elif self.conn.their_state is not h11.IDLE:
            self._cancel_header_timer()  # the headers are complete

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_header_timer()
        super().connection_lost(exc)

    def on_response_complete(self) -> None:
        super().on_response_complete()  # between requests: uvicorn's keep-alive timeout
        self._cancel_header_timer()

    def _arm_header_timer(self) -> None:
        if self._header_timer is None:
            seconds = self.header_timeout_s
            if seconds is None:
                seconds = _environment_header_timeout()
            self._header_timer = self.loop.call_later(seconds, self._headers_too_slow, seconds)

    def _cancel_header_timer(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _headers_too_slow(self, seconds: float) -> None:
        self._header_timer = None
        if self.transport.is_closing() or self.conn.their_state is not h11.IDLE:
            return
        if not self.conn.trailing_data[0]:  # nothing of a request arrived: a plain close
            self.transport.close()
            return
        problem = header_timeout_problem(seconds)
        logger.info("closing a connection from %s: %s", _peer(self.client), problem.detail)
        body = bytes(problem_response(problem).body)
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


def timed_protocol(seconds: float) -> type[TimedH11Protocol]:
    """:class:`TimedH11Protocol` with a header timeout of ``seconds`` (one server process)."""
    return type("TimedH11Protocol", (TimedH11Protocol,), {"header_timeout_s": seconds})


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
