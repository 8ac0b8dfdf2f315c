"""Overload: a full service refuses work with 503 before any expensive work, and answers
``/healthz`` while every worker is busy.

At the ASGI level (:class:`service.http.middleware.Intake` around an app the test controls): a
saturated pool or a full admission is refused on the headers, the body never read; a request
whose body arrives after the last place was taken is refused before the app decodes it. Through
the whole app: every worker held by a job the test controls, ``/healthz`` still answers and a
plan is a 503 ``overloaded`` with ``Retry-After``; no dependency of a route is a plain function
(FastAPI would run it in a thread of its pool, a round trip per request under load).
"""

from __future__ import annotations

import asyncio
import inspect
import json
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from pool_jobs import TABLE, Gate
from starlette.types import Message, Receive, Scope, Send

from service.http.app import create_app
from service.http.handlers import response as problem_response
from service.http.middleware import Admission, Intake, overloaded_problem
from service.models import PlanRequest
from service.problems import ProblemError
from service.settings import Settings

PLAN = PlanRequest.model_config["json_schema_extra"]["examples"][0]  # type: ignore[index]
BODY = json.dumps(PLAN).encode()


def _scope(method: str = "POST", path: str = "/v1/plan") -> Scope:
    headers = [(b"content-type", b"application/json"), (b"content-length", b"%d" % len(BODY))]
    return {"type": "http", "method": method, "path": path, "headers": headers}


class Connection:
    """The server side of one request: the body in the parts the test releases, what the
    middleware sent back, and how often anything asked for the body."""

    def __init__(self) -> None:
        self.parts: asyncio.Queue[Message] = asyncio.Queue()
        self.asked = 0
        self.sent: list[Message] = []

    def arrive(self, body: bytes, more: bool = False) -> None:
        self.parts.put_nowait({"type": "http.request", "body": body, "more_body": more})

    async def receive(self) -> Message:
        self.asked += 1
        return await self.parts.get()

    async def send(self, message: Message) -> None:
        self.sent.append(message)

    @property
    def status(self) -> int:
        return int(self.sent[0]["status"])

    @property
    def headers(self) -> dict[str, str]:
        return {k.decode(): v.decode() for k, v in self.sent[0]["headers"]}

    def problem(self) -> dict[str, Any]:
        doc: dict[str, Any] = json.loads(b"".join(m.get("body", b"") for m in self.sent[1:]))
        return doc


class Inner:
    """The app behind the intake: reads the whole body (counting the reads), then answers 200
    once the test sets :attr:`go` (so the test decides how long a request holds its place)."""

    def __init__(self) -> None:
        self.calls = 0
        self.bodies: list[bytes] = []
        self.refusals: list[ProblemError] = []
        self.go = asyncio.Event()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        self.calls += 1
        body = b""
        try:
            while True:
                message = await receive()
                body += message.get("body", b"")
                if not message.get("more_body", False):
                    break
        except ProblemError as refusal:  # the real app answers it with its problem handler
            self.refusals.append(refusal)
            return
        self.bodies.append(body)
        await self.go.wait()
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"{}"})


def _intake(inner: Inner, admission: Admission, saturated: list[bool], shed: list[int]) -> Intake:
    return Intake(
        inner,
        max_bytes=1 << 20,
        overloaded=lambda: saturated[0],
        on_shed=lambda: shed.append(1),
        admission=admission,
    )


def _assert_overloaded(conn: Connection) -> None:
    assert conn.status == 503
    assert conn.headers["content-type"] == "application/problem+json"
    assert conn.headers["retry-after"] == "1"
    doc = conn.problem()
    assert doc["status"] == 503 and doc["type"].endswith("/overloaded"), doc


@pytest.mark.parametrize("why", ["saturated pool", "full admission"])
def test_a_full_service_answers_503_without_reading_the_body(why: str) -> None:
    async def main() -> None:
        inner, shed = Inner(), []
        admission = Admission(1)
        if why == "full admission":
            assert admission.take()  # another request holds the only place
        intake = _intake(inner, admission, [why == "saturated pool"], shed)
        conn = Connection()
        conn.arrive(BODY)
        await asyncio.wait_for(intake(_scope(), conn.receive, conn.send), 5)
        _assert_overloaded(conn)
        assert conn.asked == 0 and inner.calls == 0  # the body was never read
        assert shed == [1]
        assert admission.admitted == (1 if why == "full admission" else 0)

    asyncio.run(asyncio.wait_for(main(), 60))


def test_the_canned_503_is_the_overloaded_problem_and_each_answer_has_its_own_headers() -> None:
    """Intake renders the 503 once: the same bytes as the problem's response, and a header
    list per answer (a layer that adds a header to one answer must not add it to the next)."""

    async def main() -> None:
        inner, shed = Inner(), []
        intake = _intake(inner, Admission(1), [True], shed)
        answers = []
        for _ in range(2):
            conn = Connection()
            await asyncio.wait_for(intake(_scope(), conn.receive, conn.send), 5)
            _assert_overloaded(conn)
            answers.append(conn)
        expected = problem_response(overloaded_problem())
        for conn in answers:
            assert conn.sent[0]["headers"] == expected.raw_headers
            assert conn.sent[1]["body"] == expected.body
        answers[0].sent[0]["headers"].append((b"x-added", b"1"))
        assert answers[1].sent[0]["headers"] == expected.raw_headers
        assert shed == [1, 1]

    asyncio.run(asyncio.wait_for(main(), 60))


def test_only_work_requests_are_shed() -> None:
    async def main() -> None:
        inner, shed = Inner(), []
        inner.go.set()
        intake = _intake(inner, Admission(0), [True], shed)  # saturated and no place at all
        for method, path in (("GET", "/healthz"), ("GET", "/v1/meshes"), ("POST", "/metrics")):
            conn = Connection()
            conn.arrive(b"")
            await asyncio.wait_for(intake(_scope(method, path), conn.receive, conn.send), 5)
            assert conn.status == 200, (method, path)
        assert shed == [] and inner.calls == 3

    asyncio.run(asyncio.wait_for(main(), 60))


def test_a_body_that_arrives_after_the_last_place_was_taken_is_refused_before_the_app() -> None:
    async def main() -> None:
        inner, shed = Inner(), []
        admission = Admission(1)
        intake = _intake(inner, admission, [False], shed)
        first, second = Connection(), Connection()
        one = asyncio.ensure_future(intake(_scope(), first.receive, first.send))
        two = asyncio.ensure_future(intake(_scope(), second.receive, second.send))
        # both passed the headers' check with the place free; their bodies are on the way
        first.arrive(BODY[:10], more=True)
        second.arrive(BODY[:10], more=True)
        while first.asked < 2 or second.asked < 2:
            await asyncio.sleep(0)
        assert admission.admitted == 0  # a body on the way holds no place
        first.arrive(BODY[10:])  # complete: takes the only place
        while not inner.bodies:
            await asyncio.sleep(0)
        assert admission.admitted == 1
        second.arrive(BODY[10:])  # complete too late: refused as it arrives
        while not inner.refusals:
            await asyncio.sleep(0)
        assert inner.refusals[0].status == 503 and inner.refusals[0].kind == "overloaded"
        assert inner.refusals[0].headers == {"Retry-After": "1"}
        assert inner.bodies == [BODY] and shed == [1]
        await asyncio.wait_for(two, 5)
        inner.go.set()
        await asyncio.wait_for(one, 5)
        assert first.status == 200
        assert admission.admitted == 0  # given back after the answer
        again = Connection()
        again.arrive(BODY)
        await asyncio.wait_for(intake(_scope(), again.receive, again.send), 5)
        assert again.status == 200

    asyncio.run(asyncio.wait_for(main(), 60))


def test_a_failing_app_gives_its_place_back() -> None:
    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        await receive()
        raise RuntimeError("a bug")

    async def main() -> None:
        admission = Admission(1)
        intake = Intake(app, max_bytes=1 << 20, admission=admission)
        conn = Connection()
        conn.arrive(BODY)
        with pytest.raises(RuntimeError):
            await intake(_scope(), conn.receive, conn.send)
        assert admission.admitted == 0

    asyncio.run(asyncio.wait_for(main(), 60))


# ------------------------------------------------------------------------- the whole app


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    settings = Settings(pool_size=1, queue_size=0, deadline_s=120.0)  # type: ignore[call-arg]
    with TestClient(create_app(settings, job_table=TABLE)) as c:
        yield c


def test_healthz_answers_while_every_worker_is_busy_and_work_is_refused(
    client: TestClient,
) -> None:
    pool = client.app.state.pool  # type: ignore[attr-defined]
    with Gate("overload-busy") as gate:
        busy = client.portal.start_task_soon(pool.run, "block", {"gate": gate.name}, 60.0)
        gate.wait_arrived()  # the only worker runs the test's job: the pool is saturated
        assert pool.busy == pool.size and pool.saturated
        for _ in range(3):
            r = client.get("/healthz")
            assert r.status_code == 200 and r.json() == {"status": "ok"}
        r = client.post("/v1/plan", json=PLAN)
        assert r.status_code == 503 and r.headers["retry-after"] == "1"
        assert r.headers["content-type"].startswith("application/problem+json")
        assert r.json()["type"].endswith("/overloaded")
        assert client.get("/readyz").status_code == 200
        assert gate.arrived == 1  # nothing else reached the worker meanwhile
    assert busy.result(timeout=60) == {"gate": "overload-busy"}
    assert client.post("/v1/plan", json=PLAN).status_code == 200
    assert client.app.state.admission.admitted == 0  # type: ignore[attr-defined]


def test_a_full_pool_sheds_work_before_the_other_layers_and_counts_it() -> None:
    """With tokens required and the pool saturated, a plan without a token, one naming a
    foreign Host and one from another site's page are each the 503 (not 401, 421 or 403: the
    outermost layer refused them before those checks ran), counted as shed and as
    ``unmatched`` 503s; once the pool has room, the same requests get those answers."""
    token = "t" * 32
    settings = Settings(pool_size=1, queue_size=0, deadline_s=120.0, api_tokens=token)  # type: ignore[call-arg]
    strangers = [
        ({}, 401),
        ({"authorization": f"Bearer {token}", "host": "evil.example"}, 421),
        ({"authorization": f"Bearer {token}", "origin": "https://evil.example"}, 403),
    ]
    with TestClient(create_app(settings, job_table=TABLE)) as c:
        pool = c.app.state.pool  # type: ignore[attr-defined]
        with Gate("overload-shed-first") as gate:
            busy = c.portal.start_task_soon(pool.run, "block", {"gate": gate.name}, 60.0)
            gate.wait_arrived()
            for headers, _ in strangers:
                r = c.post("/v1/plan", json=PLAN, headers=headers)
                assert r.status_code == 503 and r.json()["type"].endswith("/overloaded"), r.text
            text = c.get("/metrics", headers={"authorization": f"Bearer {token}"}).text
            assert "grasp_shed_total 3.0" in text
            assert 'grasp_requests_total{method="POST",route="unmatched",status="503"} 3.0' in text
        busy.result(timeout=60)
        for headers, status in strangers:
            assert c.post("/v1/plan", json=PLAN, headers=headers).status_code == status


def test_a_shed_503_carries_the_cors_headers_an_allowed_page_needs_to_read_it() -> None:
    """While the pool is full, a page of an allowed origin gets the 503 with the headers the
    CORS layer gives every other answer (it could not read it otherwise, nor its Retry-After);
    a page of another origin gets none of them; the same page's answer once the pool has room
    has the same CORS headers."""
    lab = "https://lab.example"
    settings = Settings(pool_size=1, queue_size=0, deadline_s=120.0, cors_origins=lab)  # type: ignore[call-arg]
    cors = ("access-control-allow-origin", "access-control-expose-headers", "vary")
    with TestClient(create_app(settings, job_table=TABLE)) as c:
        pool = c.app.state.pool  # type: ignore[attr-defined]
        with Gate("overload-shed-cors") as gate:
            busy = c.portal.start_task_soon(pool.run, "block", {"gate": gate.name}, 60.0)
            gate.wait_arrived()
            shed = c.post("/v1/plan", json=PLAN, headers={"origin": lab})
            other = c.post("/v1/plan", json=PLAN, headers={"origin": "https://other.example"})
            plain = c.post("/v1/plan", json=PLAN)
        busy.result(timeout=60)
        served = c.post("/v1/plan", json=PLAN, headers={"origin": lab})
    assert shed.status_code == 503 and shed.json()["type"].endswith("/overloaded")
    assert shed.headers["access-control-allow-origin"] == lab
    assert "retry-after" in shed.headers["access-control-expose-headers"]
    assert shed.headers["vary"] == "Origin"
    assert served.status_code == 200
    assert {h: served.headers.get(h) for h in cors} == {h: shed.headers.get(h) for h in cors}
    assert other.status_code == plain.status_code == 503
    for r in (other, plain):
        assert not any(h in r.headers for h in cors[:2]), r.headers


def test_no_route_dependency_runs_in_a_thread(client: TestClient) -> None:
    def calls(dependant: Any) -> Iterator[Any]:
        for sub in dependant.dependencies:
            yield sub.call
            yield from calls(sub)

    def routes(items: Any) -> Iterator[Any]:
        for route in items:
            inner = getattr(route, "original_router", None)  # an included router: its routes
            yield from routes(inner.routes) if inner is not None else [route]

    seen = 0
    for route in routes(client.app.routes):  # type: ignore[attr-defined]
        dependant = getattr(route, "dependant", None)
        if dependant is None:
            continue
        for call in calls(dependant):
            seen += 1
            assert inspect.iscoroutinefunction(call), (route.path, call)
    assert seen > 10


def test_the_intake_reads_the_body_in_the_requests_own_task() -> None:
    """The body's deadline is on the request's task: each message is received there, not in a
    task of its own (``asyncio.wait_for`` in 3.11 makes one per message, and under a flood
    every hand-off waits for a turn of the event loop)."""

    async def main() -> None:
        inner, conn = Inner(), Connection()
        inner.go.set()
        me = asyncio.current_task()
        where: list[asyncio.Task[Any] | None] = []

        async def receive() -> Message:
            where.append(asyncio.current_task())
            return await conn.receive()

        conn.arrive(BODY)
        await _intake(inner, Admission(1), [False], [])(_scope(), receive, conn.send)
        assert conn.status == 200 and inner.bodies == [BODY]
        assert where == [me]

    asyncio.run(asyncio.wait_for(main(), 30))
