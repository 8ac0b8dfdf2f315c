"""Faults: deadlines, cancelled requests, dying workers, concurrent and streamed uploads."""

from __future__ import annotations

import os
import signal
import time
from concurrent.futures import ThreadPoolExecutor

import pytest
from fastapi.testclient import TestClient
from pool_jobs import TABLE, Gate, plan_gate

from planner.geometry.objects import box602
from service.http.app import create_app
from service.models import PlanRequest
from service.settings import Settings

PLAN = PlanRequest.model_config["json_schema_extra"]["examples"][0]  # type: ignore[index]


def _wait_busy(pool, n: int, timeout: float = 10.0) -> None:  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout
    while pool.busy < n and time.monotonic() < end:
        time.sleep(0.01)
    assert pool.busy == n


def _settle(pool, timeout: float = 10.0) -> None:  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout
    while pool.busy and time.monotonic() < end:
        time.sleep(0.05)
    assert pool.busy == 0


def _wait_dead(pool, pids: set[int], timeout: float = 30.0) -> None:  # type: ignore[no-untyped-def]
    """Until the pool's workers among ``pids`` are seen dead (as the pool will see them), so
    that a request sent next finds them dead, not dying."""
    end = time.monotonic() + timeout
    while any(w.process.is_alive() for w in list(pool._workers) if w.pid in pids):
        assert time.monotonic() < end, "a killed worker is still alive"
        time.sleep(0.01)


def _client(deadline_s: float):  # type: ignore[no-untyped-def]
    # one TestClient plays many clients here: no per-client cap (test_access.py tests it)
    settings = Settings(pool_size=2, queue_size=8, deadline_s=deadline_s, client_concurrency=0)
    return TestClient(create_app(settings, job_table=TABLE))


@pytest.fixture
def client():  # type: ignore[no-untyped-def]
    """A service whose real plans never meet their deadline, even on a loaded machine (its
    replacement workers may take seconds to start there): only held jobs do."""
    with _client(deadline_s=60.0) as c:
        yield c


def test_deadline_is_504_and_frees_the_worker() -> None:
    with _client(deadline_s=3.0) as client:
        pool = client.app.state.pool
        before = set(pool.pids)
        # a plan held at its gate far past the 3 s deadline
        held = {**PLAN, "candidates": {**PLAN["candidates"], "seed": 2}}
        with plan_gate(2, hold_s=60.0) as gate:
            r = client.post("/v1/plan", json=held)
            assert r.status_code == 504 and r.json()["type"].endswith("deadline")
            # answered at the deadline, not when the work ends: the job had started and never
            # got past its gate (only the test opens it; the worker was killed waiting there)
            assert (gate.arrived, gate.passed) == (1, 0)
        _settle(pool)
        assert pool.replaced == 1 and len(set(pool.pids) - before) == 1
        # both workers serve again (jobs with a deadline no machine misses: not the 3 s one)
        runs = [client.portal.start_task_soon(pool.run, "pid", {}, 60.0) for _ in range(4)]
        assert all(isinstance(job.result(timeout=120)["pid"], int) for job in runs)


def test_a_cancelled_request_leaks_no_worker(client) -> None:  # type: ignore[no-untyped-def]
    """A client that disconnects cancels its request's coroutine; the worker is handed back
    when its job ends (by the pool's helper thread, not by the cancelled coroutine)."""
    pool = client.app.state.pool
    with Gate("cancelled") as gate:
        futures = [
            client.portal.start_task_soon(pool.run, "block", {"gate": gate.name}, 60.0)
            for _ in range(2)
        ]
        gate.wait_arrived(2)
        _wait_busy(pool, 2)
        for f in futures:
            f.cancel()
    # the gate is open: the jobs end, and their workers are handed back
    _settle(pool)
    with ThreadPoolExecutor(2) as ex:
        codes = list(ex.map(lambda _: client.post("/v1/plan", json=PLAN).status_code, range(2)))
    assert codes == [200, 200] and pool.replaced == 0


def test_a_killed_idle_worker_is_replaced_and_the_next_request_succeeds(client) -> None:  # type: ignore[no-untyped-def]
    pool = client.app.state.pool
    victim = pool.pids[0]
    os.kill(victim, signal.SIGKILL)
    _wait_dead(pool, {victim})
    with ThreadPoolExecutor(2) as ex:
        codes = list(ex.map(lambda _: client.post("/v1/plan", json=PLAN).status_code, range(4)))
    assert codes == [200] * 4
    assert victim not in pool.pids and pool.replaced == 1


def test_a_worker_killed_mid_job_fails_that_request_only(client) -> None:  # type: ignore[no-untyped-def]
    pool = client.app.state.pool
    job = client.portal.start_task_soon(pool.run, "pid", {}, 5.0)
    job.result(timeout=5)
    with Gate("mid-job") as gate:
        slow = client.portal.start_task_soon(pool.run, "block", {"gate": gate.name}, 60.0)
        gate.wait_arrived()  # the job has reached the worker
        busy_pids = set(pool.pids)
        # kill every worker: the waiting one's request fails, the pool heals
        for pid in busy_pids:
            os.kill(pid, signal.SIGKILL)
        with pytest.raises(Exception) as info:
            slow.result(timeout=30)
    assert type(info.value).__name__ == "WorkerDied"
    _wait_dead(pool, busy_pids)  # the idle one too, before the next requests
    assert client.post("/v1/plan", json=PLAN).status_code == 200
    assert client.post("/v1/plan", json=PLAN).status_code == 200
    assert not busy_pids & set(pool.pids)
    assert client.get("/healthz").status_code == 200


def test_concurrent_uploads_of_one_mesh_give_one_entry(client) -> None:  # type: ignore[no-untyped-def]
    cache = client.app.state.cache
    before = len(cache)
    data = bytes(box602(0.07).export(file_type="stl"))

    def upload(_: int) -> tuple[int, str]:
        r = client.post("/v1/meshes", content=data, headers={"content-type": "model/stl"})
        return r.status_code, r.json()["id"]

    with ThreadPoolExecutor(8) as ex:
        results = list(ex.map(upload, range(16)))
    assert {code for code, _ in results} == {201}
    assert len({mesh_id for _, mesh_id in results}) == 1
    assert len(cache) == before + 1


def test_the_cache_stays_within_its_byte_bound() -> None:
    bound = 1024 * 1024
    with TestClient(create_app(Settings(pool_size=1, cache_bytes=bound))) as c:
        cache = c.app.state.cache
        ids = []
        for i in range(40):  # 40 distinct boxes of about 43 kB each after cleaning
            data = bytes(box602(0.05 + 0.001 * i).export(file_type="stl"))
            r = c.post("/v1/meshes", content=data, headers={"content-type": "model/stl"})
            assert r.status_code == 201
            ids.append(r.json()["id"])
            assert cache.nbytes <= bound
        assert cache.evictions > 0
        assert c.get(f"/v1/meshes/{ids[0]}").status_code == 404  # least recently used: gone
        assert c.get(f"/v1/meshes/{ids[-1]}").status_code == 200
        assert c.get("/v1/meshes/demo").status_code == 200  # pinned
        plan = {
            **PLAN,
            "mesh": {"id": ids[-1]},
            "contacts": [
                {"position": [-0.089 / 2, 0.01, 0.02]},
                {"position": [0.089 / 2, -0.02, 0.01]},
                {"position": [0.01, 0.03, -0.089 / 2]},
            ],
            "finger": None,
            "obstacles": [],
        }
        assert c.post("/v1/plan", json=plan).status_code == 200


def test_a_job_over_the_memory_limit_fails_alone() -> None:
    """A worker's address space is bounded: a job that needs more gets MemoryError, reported
    as kind "memory" (413 over HTTP), and the same worker goes on serving."""
    settings = Settings(pool_size=1, worker_memory_bytes=1024**3)
    with TestClient(create_app(settings, job_table=TABLE)) as c:
        pool = c.app.state.pool
        pids = list(pool.pids)
        job = c.portal.start_task_soon(pool.run, "allocate", {"bytes": 2 * 1024**3}, 30.0)
        with pytest.raises(Exception) as info:
            job.result(timeout=30)
        assert type(info.value).__name__ == "JobFailed" and info.value.kind == "memory"
        small = c.portal.start_task_soon(pool.run, "allocate", {"bytes": 10**7}, 30.0)
        assert small.result(timeout=30)["allocated"] == 10**7
        assert c.post("/v1/plan", json=PLAN).status_code == 200
        assert pool.pids == pids and pool.replaced == 0


def test_a_worker_killed_by_two_threads_at_once_closes_its_pipe_once() -> None:
    """The pool's close() and a job's helper thread that sees the worker die may kill it at
    the same moment (seen as ``OSError: [Errno 9] Bad file descriptor`` ending a Ctrl-C'd batch
    run): the pipe is closed once. The pipe here is a stand-in whose close() takes 0.2 s, so
    that two unguarded closes would overlap."""
    import multiprocessing as mp
    import threading

    from service.runtime.workers import _Worker

    class SlowPipe:
        def __init__(self, real: object) -> None:
            self.real, self.closes, self._closed = real, 0, False

        @property
        def closed(self) -> bool:
            return self._closed

        def close(self) -> None:
            self.closes += 1
            time.sleep(0.2)
            self.real.close()  # type: ignore[attr-defined]
            self._closed = True

    worker = _Worker(mp.get_context("spawn"), 0, "service.jobs:JOBS")
    pipe = SlowPipe(worker.conn)
    worker.conn = pipe  # type: ignore[assignment]
    threads = [threading.Thread(target=worker.kill) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert pipe.closes == 1 and pipe.closed
    assert not worker.process.is_alive()


def test_a_worker_started_while_the_pool_closes_is_not_left_running(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A replacement that starts while close() runs (a worker died just before a Ctrl-C) is
    killed, not left alive outside the pool (where it took the retried job and held the
    batch process's exit, 60 s past its SIGINT under load). The replacement's start is held
    on an event until close() has returned."""
    import asyncio
    import threading

    import service.runtime.workers as workers

    started = threading.Event()
    go = threading.Event()
    made: list[workers._Worker] = []

    class HeldWorker(workers._Worker):
        def __init__(self, *args: object) -> None:
            super().__init__(*args)  # type: ignore[arg-type]
            made.append(self)
            started.set()
            assert go.wait(30)

    async def scenario() -> tuple[object, object]:
        pool = workers.WorkerPool(1, queue_size=0, memory_bytes=0)
        await pool.start()
        (old,) = pool._workers
        monkeypatch.setattr(workers, "_Worker", HeldWorker)
        got: list[object] = []
        t = threading.Thread(target=lambda: got.append(pool._replace(old)))
        t.start()
        assert await asyncio.to_thread(started.wait, 30)
        await pool.close()
        go.set()
        await asyncio.to_thread(t.join, 30)
        return old, got[0]

    old, got = asyncio.run(scenario())
    assert got is old  # no new worker handed out by a closed pool
    (new,) = made
    assert not new.process.is_alive()


def test_close_leaves_a_busy_workers_pipe_to_its_job_thread() -> None:
    """close() kills a worker in the middle of a job (held at a gate) but does not close its
    pipe under the job's thread, which is polling it: closed there, the pipe's number could be
    taken by the next file opened and the poll never wake (a Ctrl-C'd batch run then waited at
    exit). The job's thread sees the worker die, closes the pipe itself, and the job ends
    WorkerDied."""
    import asyncio
    import threading

    from service.runtime.workers import WorkerDied, WorkerPool

    closed_by: list[str] = []

    async def scenario() -> BaseException | None:
        pool = WorkerPool(1, queue_size=0, memory_bytes=0, job_table=TABLE)
        await pool.start()
        (worker,) = pool._workers
        real_close = worker.conn.close

        def close() -> None:
            closed_by.append(threading.current_thread().name)
            real_close()

        worker.conn.close = close  # type: ignore[method-assign]
        with Gate("close-busy") as gate:
            job = asyncio.ensure_future(pool.run("block", {"gate": gate.name}, 60.0))
            await asyncio.to_thread(gate.wait_arrived)
            await pool.close()
            try:
                await asyncio.wait_for(job, 30)
            except BaseException as exc:
                return exc
        return None

    outcome = asyncio.run(scenario())
    assert isinstance(outcome, WorkerDied), outcome
    assert len(closed_by) == 1 and closed_by[0].startswith("pool-io"), closed_by
