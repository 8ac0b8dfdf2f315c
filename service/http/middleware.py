"""The service's ASGI middleware: body limits and shedding (:class:`Intake`), request metrics
(:class:`Count`)."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Mapping
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.http.disconnect import CLIENT_CLOSED
from service.http.handlers import response as problem_response
from service.http.metrics import Metrics
from service.problems import ProblemError


class Admission:
    """The work requests (``POST /v1/...``) under way at once, from their complete body to
    their answer: at most ``limit`` (the planning workers plus their queue, so that every
    request admitted finds a worker or a place in the queue). :class:`Intake` takes a place
    when a body has arrived, before anything parses it, and gives it back after the answer;
    a request that finds no place is refused with 503 at once."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.admitted = 0

    @property
    def full(self) -> bool:
        return self.admitted >= self.limit

    def take(self) -> bool:
        """Take a place; False (and nothing taken) when every place is taken."""
        if self.full:
            return False
        self.admitted += 1
        return True

    def give_back(self) -> None:
        self.admitted -= 1


def overloaded_problem() -> ProblemError:
    """The 503 ``overloaded`` of a work request the service has no room for."""
    return ProblemError(
        503,
        "Overloaded",
        "every planning worker is busy and the queue is full; retry later",
        kind="overloaded",
        headers={"Retry-After": "1"},
    )


class Canned:
    """A fixed answer rendered once (an ASGI app): its status, headers and body bytes are sent
    as they are, without building a response per request (a shed request's 503 under a flood:
    what the event loop spends per refusal, every other request waits for)."""

    def __init__(self, problem: ProblemError) -> None:
        response = problem_response(problem)
        self.status = response.status_code
        self.headers = response.raw_headers
        self.body = bytes(response.body)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        await self.send_to(send)

    async def send_to(self, send: Send, extra: list[tuple[bytes, bytes]] | None = None) -> None:
        """Send the answer through ``send``, with the ``extra`` headers after its own."""
        # a fresh list of headers each time: middleware (and the server) may add to it
        head = [*self.headers, *(extra or ())]
        await send({"type": "http.response.start", "status": self.status, "headers": head})
        await send({"type": "http.response.body", "body": self.body})


def is_work(scope: Mapping[str, object]) -> bool:
    """Whether a request is work for the planning pool (``POST /v1/...``)."""
    return scope.get("method") == "POST" and str(scope.get("path", "")).startswith("/v1/")


class Refusal:
    """What the service refuses while it is full, and how: a work request (``POST /v1/...``)
    that arrives while the planning pool is saturated (``overloaded()``) or every place of
    ``admission`` is taken gets the 503 ``overloaded`` rendered once (:attr:`answer`), counted
    as the request counter would count it (``unmatched``, 503) and as shed.

    Two places answer it: :class:`Shed`, the app's outermost ASGI layer, and, before any ASGI
    task is made, the httptools protocol (:mod:`service.http.protocols_httptools`, which finds
    this object as ``app.state.refusal``); both give the same bytes, the same counts and the
    same access log line. A cross-origin page's request from one of ``cors_origins``
    (``GRASP_CORS_ORIGINS``) gets the headers the CORS layer would have added
    (``Access-Control-Allow-Origin``, the exposed ``cors_expose`` headers, ``Vary: Origin``),
    so the page reads the 503 and its ``Retry-After`` instead of a CORS failure."""

    def __init__(
        self,
        overloaded: Any,
        admission: Admission,
        metrics: Metrics,
        cors_origins: tuple[str, ...] = (),
        cors_expose: tuple[str, ...] = (),
    ) -> None:
        self.overloaded = overloaded
        self.admission = admission
        self.metrics = metrics
        self.answer = Canned(overloaded_problem())
        self.any_origin = "*" in cors_origins
        self.origins = {o.encode("latin-1") for o in cors_origins}
        self.expose = ", ".join(cors_expose).encode("latin-1")

    def refuses(self, scope: Mapping[str, object]) -> bool:
        """Whether the request of ``scope`` (an ASGI HTTP scope) is refused now."""
        return is_work(scope) and (self.admission.full or self.overloaded())

    def cors_headers(self, headers: Any) -> list[tuple[bytes, bytes]]:
        """The CORS headers of the 503 for a request with ``headers`` (lower-case names, as
        in an ASGI scope): none unless it comes from an allowed origin."""
        if not (self.origins or self.any_origin):
            return []
        origin = next((v for k, v in headers if k == b"origin"), None)
        if origin is None or not (self.any_origin or origin in self.origins):
            return []
        extra = [(b"access-control-allow-origin", b"*" if self.any_origin else origin)]
        if self.expose:
            extra.append((b"access-control-expose-headers", self.expose))
        if not self.any_origin:
            extra.append((b"vary", b"Origin"))
        return extra

    def count(self, seconds: float) -> None:
        """Count one refusal that took ``seconds`` to answer."""
        self.metrics.shed()
        self.metrics.request("POST", "unmatched", 503, seconds)


class Shed:
    """The outermost layer: a work request that :class:`Refusal` refuses gets its 503 at once,
    on its headers, before any other layer runs (the disconnect watcher's task, the Host and
    cross-site checks, access control and the per-client cap, the intake). Under a flood these
    refusals are most of what the event loop does, and every health check and admitted request
    waits behind them. So a client without a valid token, or over its cap, learns only that
    the service is full (503 with ``Retry-After``, as it would at its next try) while the pool
    is; everything else goes on to the other layers, whose own checks are unchanged
    (:class:`Intake` checks again: the pool may fill between this layer and it).

    The httptools protocol answers most of these refusals itself, before this layer; this
    layer answers those of the h11 protocol, of a pipelined request, and of a test client."""

    def __init__(self, app: ASGIApp, refusal: Refusal) -> None:
        self.app = app
        self.refusal = refusal

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        refusal = self.refusal
        if scope["type"] == "http" and refusal.refuses(scope):
            start = time.perf_counter()
            await refusal.answer.send_to(send, refusal.cors_headers(scope.get("headers", ())))
            refusal.count(time.perf_counter() - start)
            return
        await self.app(scope, receive, send)


class Intake:
    """Refuse bodies over ``max_bytes`` (JSON bodies: over ``max_json_bytes``), counted on the
    bytes actually received (a lying or absent Content-Length, chunked transfer) as well as on
    the declared length, and bodies
    that do not arrive within ``body_timeout_s`` of the headers (408: a slow body would hold
    its client's slots, ``GRASP_CLIENT_CONCURRENCY``, for as long as it trickles).

    And it sheds work requests (``POST /v1/...``) with 503 before any expensive work: on their
    headers, without reading the body, when the planning pool is saturated (``overloaded()``)
    or every place of ``admission`` is taken; else when the body has arrived, before anything
    decodes or validates it, if no place of ``admission`` is left (the others took the last
    ones meanwhile). So a refusal costs the event loop the same small work whatever the body,
    and a request admitted is never refused later for a full queue."""

    def __init__(
        self,
        app: ASGIApp,
        max_bytes: int,
        overloaded: Any = None,
        on_shed: Any = None,
        body_timeout_s: float = 60.0,
        max_json_bytes: int | None = None,
        admission: Admission | None = None,
    ) -> None:
        self.app = app
        self.admission = admission
        self.max_bytes = max_bytes
        self.max_json_bytes = max_bytes if max_json_bytes is None else max_json_bytes
        self.overloaded = overloaded
        self.on_shed = on_shed
        self.body_timeout_s = body_timeout_s
        self.shed = Canned(overloaded_problem())

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        work = is_work(scope)
        if work and (
            (self.overloaded is not None and self.overloaded())
            or (self.admission is not None and self.admission.full)
        ):
            if self.on_shed is not None:
                self.on_shed()
            await self.shed(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        declared = headers.get(b"content-length")
        limit, setting = self.max_bytes, "GRASP_MAX_BODY_BYTES"
        if _is_json(headers.get(b"content-type", b"")) and self.max_json_bytes < limit:
            limit, setting = self.max_json_bytes, "GRASP_MAX_JSON_BYTES"
        if declared is not None:
            try:
                size = int(declared)
            except ValueError:
                size = -1
            if size > limit:
                too_large = ProblemError(
                    413,
                    "Payload too large",
                    _detail(f"declares {size} bytes", limit, setting),
                    field="body",
                )
                await problem_response(too_large)(scope, receive, send)
                return
        received = 0
        complete = False
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.body_timeout_s

        async def counted() -> Message:
            nonlocal received, complete
            if complete:  # after the body: the wait for a disconnect has no deadline
                return await receive()
            try:
                message = await _received_by(receive, deadline)
            except TimeoutError:
                raise self._too_slow(received, declared) from None
            if message["type"] != "http.request" or not message.get("more_body", False):
                complete = True
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise ProblemError(
                        413,
                        "Payload too large",
                        _detail(f"sent more than {limit} bytes", limit, setting),
                        field="body",
                    )
                if complete and work:
                    admit()
            return message

        admitted = False

        def admit() -> None:
            """The body has arrived: take a place before anything reads it, or refuse."""
            nonlocal admitted
            if self.admission is None or admitted:
                return
            if not self.admission.take():
                if self.on_shed is not None:
                    self.on_shed()
                raise overloaded_problem()
            admitted = True

        try:
            await self.app(scope, counted, send)
        finally:
            if admitted:
                assert self.admission is not None
                self.admission.give_back()

    def _too_slow(self, received: int, declared: bytes | None) -> ProblemError:
        """The 408 for a body that did not arrive within ``body_timeout_s`` of the headers;
        the connection is closed after it (the rest of the body is not waited for)."""
        of = f" of {int(declared)}" if declared is not None and declared.isdigit() else ""
        return ProblemError(
            408,
            "Request timeout",
            f"the request body did not arrive within {self.body_timeout_s:g} s "
            f"(GRASP_BODY_TIMEOUT_S): {received}{of} bytes received",
            field="body",
            kind="request-timeout",
            headers={"Connection": "close"},
        )


async def _received_by(receive: Receive, deadline: float) -> Message:
    """``receive()`` by ``deadline`` (the loop's clock; else TimeoutError), in the caller's
    task: not ``asyncio.wait_for``, which in Python 3.11 runs it as a task of its own, and under
    a flood each hand-off between tasks waits for a turn of the event loop."""
    async with asyncio.timeout_at(deadline):
        return await receive()


def _detail(what: str, limit: int, setting: str) -> str:
    kind = "JSON body" if setting == "GRASP_MAX_JSON_BYTES" else "request body"
    return f"the {kind} {what}; the limit is {limit} bytes ({setting})"


def _is_json(content_type: bytes) -> bool:
    """Whether FastAPI reads a body of this Content-Type as JSON (``application/json`` or
    ``application/*+json``)."""
    media = content_type.split(b";", 1)[0].strip().lower()
    main, _, sub = media.partition(b"/")
    return main == b"application" and (sub == b"json" or sub.endswith(b"+json"))


class Count:
    """ASGI middleware: count every request by method, route and status, with its latency.

    Pure ASGI, not ``app.middleware("http")``: Starlette's ``BaseHTTPMiddleware`` (what that
    decorator builds) runs each request through a task group and memory streams of its own,
    which under a flood of requests is a good part of the event loop's work per request."""

    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = 500  # unless an answer starts: an exception the server answers with a 500

        async def counted(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, counted)
        except asyncio.CancelledError:  # the client hung up first (service.http.disconnect)
            status = CLIENT_CLOSED
            raise
        finally:
            route = scope.get("route")
            path = getattr(route, "path", None) or "unmatched"
            method = str(scope.get("method", ""))
            self.metrics.request(method, path, status, time.perf_counter() - start)
