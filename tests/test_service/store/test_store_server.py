"""The durable mesh store behind a real ``grasp-planner serve``: several uvicorn workers, a
SIGKILL in the middle of an upload, and a restart.

Each server runs with its own store directory (``GRASP_STORE_DIR``, see tests/live_server.py).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx2
import pytest
from live_server import ROOT, LiveServer, free_port, start_server
from pool_jobs import environ

from planner.geometry.objects import box602, torus
from service.models import PlanRequest
from service.store.durable import MeshStore

PLAN = PlanRequest.model_config["json_schema_extra"]["examples"][0]  # type: ignore[index]
BOX_CONTACTS = [
    {"position": [-0.05, 0.01, 0.02]},
    {"position": [0.05, -0.02, 0.01]},
    {"position": [0.01, 0.03, -0.05]},
]
STL = {"content-type": "model/stl"}


def _box_plan(mesh_id: str, size: float = 0.1) -> dict[str, Any]:
    h = size / 2
    contacts = [
        {"position": [-h, 0.01, 0.02]},
        {"position": [h, -0.02, 0.01]},
        {"position": [0.01, 0.03, -h]},
    ]
    return {**PLAN, "mesh": {"id": mesh_id}, "contacts": contacts, "obstacles": []}


def _fresh(server: LiveServer, method: str, path: str, **kw: Any) -> httpx2.Response:
    """One request on a new connection (so the kernel may hand it to any uvicorn worker)."""
    with httpx2.Client(base_url=server.base_url, timeout=120.0) as c:
        return c.request(method, path, **kw)


def _without_timings(doc: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in doc.items() if k != "timings_ms"}


def _temporaries(root: Path) -> list[str]:
    return [n for n in os.listdir(root) if n.startswith(".tmp-")]


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory: pytest.TempPathFactory) -> Any:
    log_dir = tmp_path_factory.mktemp("two-workers")
    # the concurrent uploads below play many clients: no per-client cap (test_access tests it)
    env = {"GRASP_POOL_SIZE": "1", "GRASP_CLIENT_CONCURRENCY": "0"}
    server = start_server(env=env, log_dir=log_dir, args=["--workers", "2"])
    try:
        yield server, log_dir / "meshes"
    finally:
        server.stop()


def test_every_worker_serves_every_stored_mesh(two_workers: Any) -> None:
    """The issue's failing flow: with 2 workers, a mesh uploaded with 201 answered 404 on 12 of
    12 following GETs. With the store, every GET and every plan on a new connection finds it."""
    server, _ = two_workers
    stl = bytes(box602().export(file_type="stl"))
    r = _fresh(server, "POST", "/v1/meshes", content=stl, headers=STL)
    assert r.status_code == 201, r.text
    mesh_id = r.json()["id"]
    codes = [_fresh(server, "GET", f"/v1/meshes/{mesh_id}").status_code for _ in range(24)]
    assert codes == [200] * 24
    plans = [_fresh(server, "POST", "/v1/plan", json=_box_plan(mesh_id)) for _ in range(8)]
    assert [p.status_code for p in plans] == [200] * 8
    docs = [_without_timings(p.json()) for p in plans]
    assert all(d == docs[0] for d in docs) and docs[0]["grasps"]
    assert _fresh(server, "DELETE", f"/v1/meshes/{mesh_id}").status_code == 204
    codes = [_fresh(server, "GET", f"/v1/meshes/{mesh_id}").status_code for _ in range(12)]
    assert codes == [404] * 12  # deleted for every worker, also one that held it in memory


def test_concurrent_uploads_to_several_workers_share_one_file(two_workers: Any) -> None:
    server, store_dir = two_workers
    stl = bytes(box602(0.08).export(file_type="stl"))

    def upload(_: int) -> tuple[int, str]:
        r = _fresh(server, "POST", "/v1/meshes", content=stl, headers=STL)
        return r.status_code, r.json().get("id", r.text)

    with ThreadPoolExecutor(8) as ex:
        results = list(ex.map(upload, range(16)))
    assert {code for code, _ in results} == {201}, results
    (mesh_id,) = {i for _, i in results}
    assert [p.name for p in store_dir.glob(f"{mesh_id}*")] == [f"{mesh_id}.mesh"]
    assert not _temporaries(store_dir)
    assert MeshStore(store_dir, 10**9).get(mesh_id) is not None  # whole and verified


def test_several_workers_without_a_store_are_refused_at_start() -> None:
    env = {**os.environ, "GRASP_STORE_DIR": ""}
    cmd = [sys.executable, "-m", "service.cli", "serve", "--port", str(free_port())]
    proc = subprocess.run(
        [*cmd, "--workers", "2"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2, proc.stderr
    assert "--workers 2 needs the durable mesh store" in proc.stderr
    assert "GRASP_STORE_DIR" in proc.stderr


#: run in every Python process that starts with it on PYTHONPATH: a child of ``serve`` (one of
#: uvicorn's worker processes) first sleeps, as a worker importing the planner on a loaded
#: machine or from a slow disk does, before it can answer the supervisor's health ping
SLOW_CHILD = """
import os, time
try:
    with open(f"/proc/{os.getppid()}/cmdline", "rb") as f:
        parent = f.read()
except OSError:
    parent = b""
if b"service.cli\\x00serve" in parent:
    time.sleep(float(os.environ.get("GRASP_TEST_WORKER_DELAY_S", "0")))
"""


def test_workers_slow_to_start_are_not_killed_as_hung(tmp_path: Path) -> None:
    """uvicorn kills a worker process that does not answer its health ping in time (5 s by
    default) and starts another, which is as slow: a loaded machine never got a ready service
    (seen in a full test run). The service gives its workers WORKER_HEALTHCHECK_S; workers
    delayed 8 s before they can answer start, and none is killed."""
    from service.server import WORKER_HEALTHCHECK_S

    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(SLOW_CHILD)
    delay = 8.0
    assert delay < WORKER_HEALTHCHECK_S
    env = {
        "PYTHONPATH": os.pathsep.join([str(site), environ()["PYTHONPATH"]]),
        "GRASP_TEST_WORKER_DELAY_S": str(delay),
        "GRASP_POOL_SIZE": "1",
    }
    server = start_server(env=env, log_dir=tmp_path / "log", args=["--workers", "2"])
    try:
        assert _fresh(server, "GET", "/healthz").status_code == 200
    finally:
        server.stop()
    log = server.stderr()
    assert "died" not in log and log.count("Application startup complete") == 2, log


def _big_stls(n: int) -> list[bytes]:
    """Distinct meshes of 100,352 faces (about 5 MB of STL, 3.6 MB stored) each."""
    return [
        bytes(torus(0.05 + 0.0005 * i, 0.02, grid=224).export(file_type="stl")) for i in range(n)
    ]


def test_sigkill_during_an_upload_loses_nothing_acknowledged(tmp_path: Path) -> None:
    """Meshes acknowledged with 201, then uploads of large meshes and a SIGKILL of the server
    while a mesh file is being written (a temporary file is seen in the store at that moment).
    After a restart: no partial mesh is visible (the leftover is removed, the listing has only
    whole meshes), every acknowledged mesh is served and plans exactly as before the kill."""
    store_dir = tmp_path / "meshes"
    env = {"GRASP_STORE_DIR": str(store_dir), "GRASP_POOL_SIZE": "2"}
    big = _big_stls(6)
    acknowledged: dict[str, dict[str, Any]] = {}
    sizes: dict[str, float] = {}
    killed_mid_write = False
    for attempt in range(4):
        server = start_server(env=env, log_dir=tmp_path / f"run{attempt}")
        try:
            for i in range(2):  # small boxes, planned before the kill
                size = 0.06 + 0.01 * i + 0.001 * attempt
                stl = bytes(box602(size).export(file_type="stl"))
                r = _fresh(server, "POST", "/v1/meshes", content=stl, headers=STL)
                assert r.status_code == 201, r.text
                mesh_id = r.json()["id"]
                doc = _fresh(server, "POST", "/v1/plan", json=_box_plan(mesh_id, size)).json()
                acknowledged[mesh_id] = doc
                sizes[mesh_id] = size
            done: list[str] = []
            stop = threading.Event()

            def uploads(
                server: LiveServer = server, done: list[str] = done, stop: Any = stop
            ) -> None:
                for data in big:
                    if stop.is_set():
                        return
                    try:
                        r = _fresh(server, "POST", "/v1/meshes", content=data, headers=STL)
                    except httpx2.TransportError:
                        return  # the server was killed
                    if r.status_code == 201:
                        done.append(r.json()["id"])

            workers = [threading.Thread(target=uploads) for _ in range(2)]
            for w in workers:
                w.start()
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and any(w.is_alive() for w in workers):
                if _temporaries(store_dir):
                    os.kill(server.proc.pid, signal.SIGKILL)
                    break
            stop.set()
            server.proc.wait(timeout=30)
            for w in workers:
                w.join(timeout=120)
            killed_mid_write = bool(_temporaries(store_dir))
            for mesh_id in done:
                acknowledged.setdefault(mesh_id, {})
        finally:
            server.stop()
        if killed_mid_write:
            break
    assert killed_mid_write, "the kill never landed during a write"

    restarted = start_server(env=env, log_dir=tmp_path / "restarted")
    try:
        assert not _temporaries(store_dir), "a partial file survived the restart"
        listed = _fresh(restarted, "GET", "/v1/meshes").json()["meshes"]
        listed_ids = {m["id"] for m in listed if not m["built_in"]}
        assert set(acknowledged) <= listed_ids
        for mesh_id in listed_ids:  # whatever is listed is whole (a rename done, no 201 sent)
            assert _fresh(restarted, "GET", f"/v1/meshes/{mesh_id}").status_code == 200
            assert MeshStore(store_dir, 10**10).get(mesh_id) is not None
        for mesh_id, before in acknowledged.items():
            if not before:
                continue
            after = _fresh(restarted, "POST", "/v1/plan", json=_box_plan(mesh_id, sizes[mesh_id]))
            assert after.status_code == 200, after.text
            assert _without_timings(after.json()) == _without_timings(before)
    finally:
        restarted.stop()
