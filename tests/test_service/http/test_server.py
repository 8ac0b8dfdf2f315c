"""The service over real HTTP: ``python -m service.cli serve`` (uvicorn, forkserver workers) on a
free loopback port, exercised with httpx2.

Covers what the in-process ASGI tests cannot: the CLI entry point, the worker processes behind a
real socket, the SIGTERM drain and the offline ``/docs`` assets.
"""

from __future__ import annotations

import json
import re
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import httpx2
import pytest
from live_server import LiveServer, http_status, shared_server, start_server
from pool_jobs import plan_gate

from planner.geometry.objects import box602
from service.models import MeshOut, PlanRequest, PlanResponse

_EXTRA: Any = PlanRequest.model_config["json_schema_extra"]
PLAN_EXAMPLE: dict[str, Any] = _EXTRA["examples"][0]

#: the plan example with its own seed: it waits at ``plan_gate(HELD_SEED)`` while the test keeps
#: that gate closed (the servers run the test job table), so a hang-up or a SIGTERM lands while
#: it runs on any machine
HELD_SEED = 21
HELD_PLAN: dict[str, Any] = {
    **PLAN_EXAMPLE,
    "candidates": {**PLAN_EXAMPLE["candidates"], "seed": HELD_SEED},
}

#: points on three different faces of the 0.1 m cube centred at the origin (x = -0.05,
#: x = +0.05, z = -0.05)
BOX_CONTACTS = [[-0.05, 0.01, 0.02], [0.05, -0.02, 0.01], [0.01, 0.03, -0.05]]


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with shared_server(log_dir=tmp_path_factory.mktemp("server")) as live:
        yield live


@pytest.fixture(scope="module")
def client(server: LiveServer) -> Iterator[httpx2.Client]:
    with httpx2.Client(base_url=server.base_url, timeout=60.0) as c:
        yield c


def _fail_with_log(server: LiveServer, response: httpx2.Response, what: str) -> str:
    return (
        f"{what}: {response.status_code} {response.headers.get('content-type')}\n"
        f"{response.text[:2000]}\n--- server stderr ---\n{server.stderr(4000)}"
    )


# ------------------------------------------------------------------------------------ planning


def test_plan_example_over_http(server: LiveServer, client: httpx2.Client) -> None:
    r = client.post("/v1/plan", json=PLAN_EXAMPLE)
    assert r.status_code == 200, _fail_with_log(server, r, "POST /v1/plan (example)")
    assert r.headers["content-type"].startswith("application/json")
    body = PlanResponse.model_validate(r.json())
    assert body.grasps, "the documented example should find grasps on the demo mesh"
    assert all(g.collision_free is True for g in body.grasps)
    assert [g.rank for g in body.grasps] == list(range(1, len(body.grasps) + 1))
    assert len(body.grasps) <= PLAN_EXAMPLE["top_k"]
    assert body.fingers == len(PLAN_EXAMPLE["contacts"]) + 1


def _gauge(client: httpx2.Client, name: str) -> float:
    for line in client.get("/metrics").text.splitlines():
        if line.startswith(name + " "):
            return float(line.split()[1])
    raise AssertionError(f"{name} not in /metrics")


def _hung_up(client: httpx2.Client) -> float:
    """Requests whose client hung up before the answer started (status 499)."""
    return sum(
        float(line.split()[-1])
        for line in client.get("/metrics").text.splitlines()
        if line.startswith("grasp_requests_total{") and 'status="499"' in line
    )


def test_clients_that_disconnect_mid_request_leak_nothing(
    server: LiveServer, client: httpx2.Client
) -> None:
    """Four clients send a held plan (one per worker runs, the rest wait for a worker) and hang
    up: the plans still waiting leave the queue unrun (service.http.disconnect), the ones running
    finish once the gate opens, their workers are handed back, and the service answers
    everyone after them."""
    workers = int(_gauge(client, "grasp_pool_workers"))
    clients = workers + 2  # within the per-client cap (4 by default): nobody is refused
    started, hung_up = _gauge(client, "grasp_pool_jobs_started"), _hung_up(client)
    body = json.dumps(HELD_PLAN).encode()
    head = (
        "POST /v1/plan HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
        f"Content-Length: {len(body)}\r\n\r\n"
    ).encode()
    gate = plan_gate(HELD_SEED).close()
    try:
        socks = [
            socket.create_connection(("127.0.0.1", server.port), timeout=10) for _ in range(clients)
        ]
        try:
            for sock in socks:
                sock.sendall(head + body)
            deadline = time.monotonic() + 60  # until every plan is running or waiting
            while time.monotonic() < deadline:
                if (_gauge(client, "grasp_pool_busy"), _gauge(client, "grasp_pool_waiting")) == (
                    workers,
                    clients - workers,
                ) and gate.arrived == workers:
                    break
                time.sleep(0.05)
            else:
                pytest.fail(f"the plans never all reached the pool\n{server.stderr(3000)}")
        finally:
            for sock in socks:
                sock.close()
        # the waiting plans leave the queue while the running ones are still held
        deadline = time.monotonic() + 60
        while _gauge(client, "grasp_pool_waiting") != 0:
            assert time.monotonic() < deadline, server.stderr(3000)
            time.sleep(0.05)
        assert _gauge(client, "grasp_pool_busy") == workers and gate.passed == 0
    finally:
        gate.open()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if _gauge(client, "grasp_pool_busy") == 0 and _gauge(client, "grasp_pool_waiting") == 0:
            break
        time.sleep(0.2)
    assert _gauge(client, "grasp_pool_busy") == 0 and _gauge(client, "grasp_pool_waiting") == 0
    # the plans that had a worker ran to their end; the ones still waiting never started
    assert _gauge(client, "grasp_pool_jobs_started") - started == workers
    assert _hung_up(client) - hung_up == clients
    codes = [client.post("/v1/plan", json=PLAN_EXAMPLE).status_code for _ in range(3)]
    assert codes == [200, 200, 200]


def test_upload_get_and_plan_on_box(server: LiveServer, client: httpx2.Client) -> None:
    stl = box602().export(file_type="stl")
    assert isinstance(stl, bytes) and stl
    r = client.post("/v1/meshes", content=stl, headers={"content-type": "model/stl"})
    assert r.status_code == 201, _fail_with_log(server, r, "POST /v1/meshes (box stl)")
    mesh = MeshOut.model_validate(r.json())
    assert mesh.id and re.fullmatch(r"[A-Za-z0-9_.-]+", mesh.id)
    assert mesh.faces == 1200
    assert mesh.watertight
    assert mesh.extents == pytest.approx([0.1, 0.1, 0.1], abs=1e-6)  # STL: float32

    # the id is a content hash: the same upload gives the same id
    again = client.post("/v1/meshes", content=stl, headers={"content-type": "model/stl"})
    assert again.status_code == 201 and again.json()["id"] == mesh.id

    got = client.get(f"/v1/meshes/{mesh.id}")
    assert got.status_code == 200, _fail_with_log(server, got, "GET /v1/meshes/{id}")
    assert MeshOut.model_validate(got.json()) == mesh

    plan = client.post(
        "/v1/plan",
        json={
            "mesh": {"id": mesh.id},
            "contacts": [{"position": p} for p in BOX_CONTACTS],
            "friction": 0.5,
            "top_k": 5,
        },
    )
    assert plan.status_code == 200, _fail_with_log(server, plan, "POST /v1/plan (box)")
    body = PlanResponse.model_validate(plan.json())
    assert body.fingers == 4
    assert len(body.fixed_contacts) == 3
    # the contacts lie on the surface already: snapping moves them (next to) nothing
    assert all(c.distance_moved < 1e-6 for c in body.fixed_contacts)
    assert body.grasps, "a fourth finger on the box should complete force closure"


# ------------------------------------------------------------------------------ SIGTERM drain


@dataclass
class DrainRun:
    """What happened when a server got SIGTERM during a (held) plan."""

    plan_status: int | None = None
    plan_body: Any = None
    plan_error: BaseException | None = None
    busy_before_sigterm: bool = False
    stopped_accepting_s: float | None = None
    readyz_after_sigterm: list[int | None] = field(default_factory=list)
    plan_running_after_probes: bool = False
    exit_code: int | None = None
    exit_seconds: float | None = None
    stderr: str = ""


def _pool_busy(base_url: str) -> float:
    try:
        text = httpx2.get(base_url + "/metrics", timeout=2.0).text
    except httpx2.HTTPError:
        return 0.0
    m = re.search(r"^grasp_pool_busy\s+(\S+)$", text, re.MULTILINE)
    return float(m.group(1)) if m else 0.0


@pytest.fixture(scope="module")
def drain_run(tmp_path_factory: pytest.TempPathFactory) -> DrainRun:
    """A private server: a held plan in a thread, SIGTERM once a worker runs it, then watch;
    the plan's gate opens only after the probes, so the plan is in flight throughout."""
    live = start_server(log_dir=tmp_path_factory.mktemp("drain-server"))
    run = DrainRun()
    gate = plan_gate(HELD_SEED).close()
    try:

        def post() -> None:
            try:
                r = httpx2.post(live.base_url + "/v1/plan", json=HELD_PLAN, timeout=120.0)
                run.plan_status, run.plan_body = r.status_code, r.json()
            except BaseException as exc:  # reported by the test
                run.plan_error = exc

        thread = threading.Thread(target=post, daemon=True)
        thread.start()
        # the request is in flight once a planning worker runs it (it waits at the gate)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and thread.is_alive():
            if gate.arrived >= 1 and _pool_busy(live.base_url) >= 1:
                run.busy_before_sigterm = True
                break
            time.sleep(0.02)
        sent = time.monotonic()
        live.proc.send_signal(signal.SIGTERM)
        # stop accepting: /readyz answers 503 (draining) or the connection is refused, once the
        # signal has been handled (the bound only keeps a broken server from hanging the test)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and http_status(live.base_url + "/readyz", 1.0) == 200:
            time.sleep(0.02)
        if http_status(live.base_url + "/readyz", 1.0) != 200:
            run.stopped_accepting_s = time.monotonic() - sent
        for _ in range(3):
            run.readyz_after_sigterm.append(http_status(live.base_url + "/readyz", timeout=2.0))
            time.sleep(0.05)
        run.plan_running_after_probes = thread.is_alive() and gate.passed == 0
        gate.open()  # now the plan may finish: the drain must wait for it
        thread.join(timeout=60)
        try:
            run.exit_code = live.proc.wait(timeout=30)
            run.exit_seconds = time.monotonic() - sent
        except subprocess.TimeoutExpired:
            run.exit_code = None
    finally:
        gate.open()
        live.stop(timeout=10)
        run.stderr = live.stderr()
    return run


def test_sigterm_drains_in_flight_request(drain_run: DrainRun) -> None:
    run = drain_run
    assert run.busy_before_sigterm, f"the slow plan never reached a worker\n{run.stderr}"
    assert run.plan_error is None, f"in-flight request failed: {run.plan_error!r}\n{run.stderr}"
    assert run.plan_status == 200, f"{run.plan_status}: {run.plan_body}\n{run.stderr}"
    body = PlanResponse.model_validate(run.plan_body)
    assert body.candidates_tested > 0


def test_sigterm_stops_accepting(drain_run: DrainRun) -> None:
    """After SIGTERM, while the in-flight plan still runs, /readyz answers 503 (draining) or the
    connection is refused."""
    run = drain_run
    stopped = run.stopped_accepting_s
    assert stopped is not None, "/readyz still 200 30 s after SIGTERM"
    statuses = run.readyz_after_sigterm
    assert statuses and all(s in (503, None) for s in statuses), statuses
    assert run.plan_running_after_probes, "the plan ended before the probes: nothing was drained"


def test_sigterm_exits_within_30_s(drain_run: DrainRun) -> None:
    assert drain_run.exit_code is not None, f"still running 30 s after SIGTERM\n{drain_run.stderr}"
    assert drain_run.exit_seconds is not None and drain_run.exit_seconds < 30
    assert "Application shutdown complete" in drain_run.stderr, drain_run.stderr


def test_sigterm_exit_code_is_zero(drain_run: DrainRun) -> None:
    assert drain_run.exit_code == 0, f"exit code {drain_run.exit_code}"


def _read_response(sock: socket.socket) -> tuple[int, bytes]:
    """Read one HTTP/1.1 response (the server closes the connection after it) from ``sock``."""
    data = b""
    while True:
        chunk = sock.recv(65536)
        if not chunk:
            break
        data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    status = int(head.split(b" ", 2)[1])
    return status, body


def test_sigterm_drains_request_still_receiving_its_body(tmp_path: Path) -> None:
    """Deterministic in-flight request: the app has started reading the body (uvicorn answers
    ``100 Continue`` on the app's first ``receive()``) when SIGTERM lands; the rest of the body
    follows once the server has stopped accepting."""
    live = start_server(log_dir=tmp_path / "server")
    try:
        body = json.dumps(PLAN_EXAMPLE).encode()
        head = (
            "POST /v1/plan HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
            f"Content-Length: {len(body)}\r\nExpect: 100-continue\r\n\r\n"
        ).encode()
        with socket.create_connection(("127.0.0.1", live.port), timeout=30) as sock:
            sock.sendall(head)
            interim = sock.recv(4096)
            assert interim.startswith(b"HTTP/1.1 100"), interim
            sock.sendall(body[:10])
            live.terminate()
            deadline = time.monotonic() + 10
            while http_status(live.base_url + "/readyz", timeout=1.0) == 200:
                assert time.monotonic() < deadline, "SIGTERM was not handled within 10 s"
                time.sleep(0.05)
            sock.sendall(body[10:])
            status, payload = _read_response(sock)
        live.proc.wait(timeout=30)
    finally:
        live.stop(timeout=10)
    assert status == 200, payload.decode(errors="replace")[:500]


# ------------------------------------------------------------------------------------- /docs


class _Assets(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.urls: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag in ("script", "img", "iframe") and a.get("src"):
            self.urls.append(str(a["src"]))
        if tag == "link" and a.get("href"):
            self.urls.append(str(a["href"]))


def test_docs_load_without_internet(server: LiveServer, client: httpx2.Client) -> None:
    r = client.get("/docs")
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/html")
    parser = _Assets()
    parser.feed(r.text)
    assert any(u.endswith(".js") for u in parser.urls), parser.urls
    assert any(u.endswith(".css") for u in parser.urls), parser.urls
    remote = [u for u in parser.urls if not u.startswith("/static/")]
    assert not remote, f"/docs references assets outside /static/: {remote}"
    for url in parser.urls:
        asset = client.get(url)
        assert asset.status_code == 200, f"GET {url}: {asset.status_code}"
        assert asset.content, f"GET {url}: empty"
    # the page loads the app's own OpenAPI document
    m = re.search(r'"url":\s*"([^"]+)"', r.text)
    assert m and m.group(1) == "/openapi.json", r.text
    assert client.get(m.group(1)).json()["info"]["title"] == "grasp-planner"
