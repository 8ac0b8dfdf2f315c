"""The two engines that hand the jobs of a batch run (:mod:`service.batch`) to workers, each
running :func:`service.batch.worker.execute` there:

* :class:`LocalEngine`: the service's own pool of planning processes
  (:class:`service.runtime.workers.WorkerPool`) on this machine, running the batch's job table
  (:data:`service.batch.worker.JOBS`): a job past its deadline is killed and recorded (504), a
  worker that dies is replaced and its job recorded (503), a job over the memory limit fails
  alone (413).
* :class:`RayEngine`: Ray tasks (``ray.init()`` embedded, or ``address=`` an existing cluster).
  Each distinct mesh file is read once by the driver and put once in Ray's object store; a
  worker fetches it from there only when it has not parsed that mesh yet, and parses it
  once. A task runs up to :data:`TASK_JOBS` consecutive jobs of one mesh (fewer near the
  end): Ray's cost per task is paid once for them. No scheduler of our own: at most a few
  tasks per CPU are in flight and Ray places them.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from pathlib import Path
from typing import Any

from service.batch.manifest import Job, problem_doc
from service.batch.worker import (
    BATCH_TABLE,
    DEFAULT_TABLE,
    OnDone,
    Outcome,
    execute,
    has_mesh,
)
from service.runtime.workers import DeadlineExceeded, JobFailed, PoolClosed, WorkerDied, WorkerPool

logger = logging.getLogger(__name__)


def payload_of(job: Job, worker_job: str, settings: dict[str, Any]) -> dict[str, Any]:
    """What a worker needs to run ``job`` (picklable)."""
    return {
        "kind": job.kind,
        "worker_job": worker_job,
        "request": job.request,
        "mesh": job.mesh,
        "mesh_key": job.mesh_key,
        "hand": job.hand,
        **settings,
    }


# ----------------------------------------------------------------------------------- engines


class LocalEngine:
    """Jobs in ``workers`` planning processes on this machine: the service's pool, running the
    ``batch`` job of the batch's table (:data:`~service.batch.worker.JOBS`), which runs each
    job from ``job_table``."""

    name = "local"

    def __init__(
        self, workers: int, memory_bytes: int, deadline_s: float, job_table: str = DEFAULT_TABLE
    ) -> None:
        self.workers = workers
        self.workers_used = workers
        self.memory_bytes = memory_bytes
        self.deadline_s = deadline_s
        self.job_table = job_table

    def run(self, todo: list[tuple[Job, dict[str, Any]]], on_done: OnDone) -> None:
        asyncio.run(self._run(todo, on_done))

    async def _run(self, todo: list[tuple[Job, dict[str, Any]]], on_done: OnDone) -> None:
        module = self.job_table.partition(":")[0]  # the table the batch job runs inside
        pool = WorkerPool(
            self.workers,
            queue_size=len(todo) + 1,
            memory_bytes=self.memory_bytes,
            job_table=BATCH_TABLE,
            preload=tuple(dict.fromkeys(("service.jobs", module, BATCH_TABLE.partition(":")[0]))),
            niceness=0,
        )
        await pool.start()
        queue = list(reversed(todo))

        async def one(job: Job, payload: dict[str, Any]) -> None:
            t = time.perf_counter()
            try:
                out = await pool.run("batch", payload, self.deadline_s)
            except DeadlineExceeded as exc:
                out = _failed(problem_doc("deadline", str(exc)), t)
            except WorkerDied as exc:
                doc = problem_doc("worker-died", f"{exc}; it was replaced, retry")
                out = _failed(doc, t)
            except JobFailed as exc:  # execute() catches everything but a broken pipe
                out = _failed(problem_doc("internal", exc.message), t)
            except PoolClosed:
                return
            out["wall_ms"] = 1e3 * (time.perf_counter() - t)
            on_done(job, out)

        async def feeder() -> None:
            while queue:
                job, payload = queue.pop()
                await one(job, payload)

        try:
            await asyncio.gather(*(feeder() for _ in range(self.workers)))
        finally:
            await pool.close()


def _failed(doc: dict[str, Any], t: float) -> Outcome:
    return {
        "status": "failed",
        "doc": doc,
        "mesh_ms": None,
        "job_ms": 1e3 * (time.perf_counter() - t),
        "worker": None,
    }


#: the Ray worker process's one threadpoolctl controller (made at its first task: looking the
#: libraries up costs ~10 ms, which ``threadpool_limits`` would pay again at every task)
_CONTROLLER: list[Any] = []


def _one_thread() -> Any:
    """A context in which OpenBLAS and OpenMP run one thread in this process."""
    if not _CONTROLLER:
        from threadpoolctl import ThreadpoolController

        _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0].limit(limits=1)


def _ray_execute(jobs: list[dict[str, Any]], shipped: list[Any]) -> list[Outcome]:
    """The Ray task: :func:`execute` for each of ``jobs`` (jobs of one mesh, in order) with
    OpenBLAS on one thread (a task has one CPU). ``shipped``: ``[ObjectRef of the mesh's
    bytes]`` or ``[None]``, in a list so that Ray does not fetch the bytes before the task
    runs: they are fetched only when this worker has not parsed the mesh yet."""
    import ray

    ref = shipped[0]
    data: bytes | None = None
    out = []
    with _one_thread():
        for job in jobs:
            if data is None and ref is not None and not has_mesh(job["mesh_key"]):
                data = ray.get(ref)
            out.append(execute(job, data))
    return out


#: the most jobs (of one mesh) a Ray task runs: a task costs the driver, the raylet and the
#: worker a few milliseconds each, a sizeable part of a job of ~50-100 ms
TASK_JOBS = 4


class RayEngine:
    """Jobs as Ray tasks: on a local Ray started here (``address`` None; ``workers`` CPUs) or on
    the cluster at ``address`` (``"auto"``: the one ``RAY_ADDRESS`` or ``ray start`` names). A
    Ray already initialised in this process (a notebook) is used as it is."""

    name = "ray"

    def __init__(self, workers: int | None, address: str | None, deadline_s: float) -> None:
        self.workers = workers
        self.workers_used = workers or 0  # the cluster's CPUs once known
        self.address = address
        self.deadline_s = deadline_s

    def run(self, todo: list[tuple[Job, dict[str, Any]]], on_done: OnDone) -> None:
        try:
            import ray
        except ImportError:
            raise ImportError(
                "--ray needs Ray: pip install 'grasp-planner[ray]' (the service image does "
                "not carry it)"
            ) from None
        started = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {
                "include_dashboard": False,
                "log_to_driver": False,
                "logging_level": logging.WARNING,
            }
            if self.address:
                ray.init(address=self.address, **kwargs)
            else:
                ray.init(num_cpus=self.workers, **kwargs)
            started = True
        try:
            self._run(ray, todo, on_done)
        finally:
            if started:
                ray.shutdown()

    def _run(self, ray: Any, todo: list[tuple[Job, dict[str, Any]]], on_done: OnDone) -> None:
        from ray.exceptions import RayError, TaskCancelledError

        task = ray.remote(num_cpus=1, max_retries=0)(_ray_execute)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers_used = self.workers or cpus
        window = max(2, 2 * self.workers_used)
        remaining: dict[str, int] = {}
        for job, _ in todo:
            remaining[job.mesh_key] = remaining.get(job.mesh_key, 0) + 1
        shared: dict[str, Any] = {}  # mesh key -> ObjectRef of its bytes, while jobs need it
        pending: dict[Any, tuple[list[Job], float]] = {}
        queue = list(reversed(todo))
        try:
            while queue or pending:
                while queue and len(pending) < window:
                    chunk = _next_task(queue, self.workers_used)
                    key = chunk[0][0].mesh_key
                    ref = shared.get(key)
                    if ref is None:
                        raw = _shipped_bytes(chunk[0][1]["mesh"])
                        ref = ray.put(raw) if raw is not None else None
                        shared[key] = ref
                    payloads = [{**p, "deadline_s": self.deadline_s} for _, p in chunk]
                    jobs = [job for job, _ in chunk]
                    pending[task.remote(payloads, [ref])] = (jobs, time.perf_counter())
                ready, _ = ray.wait(list(pending), num_returns=1)
                for r in ready:
                    jobs, t = pending.pop(r)
                    try:
                        outs = ray.get(r)
                    except TaskCancelledError:
                        continue
                    except RayError as exc:  # the worker process died (or its node)
                        why = str(exc).strip().splitlines()[0][:300]
                        doc = problem_doc(
                            "worker-died", f"the Ray worker died ({why}); retry", None
                        )
                        outs = [_failed(doc, t) for _ in jobs]
                    wall_ms = 1e3 * (time.perf_counter() - t)
                    for job, out in zip(jobs, outs, strict=True):
                        out["wall_ms"] = wall_ms
                        remaining[job.mesh_key] -= 1
                        if remaining[job.mesh_key] == 0:
                            shared.pop(job.mesh_key, None)  # the object store may free it
                        on_done(job, out)
        finally:
            for r in pending:
                with contextlib.suppress(Exception):
                    ray.cancel(r, force=True)


def _next_task(
    queue: list[tuple[Job, dict[str, Any]]], workers: int
) -> list[tuple[Job, dict[str, Any]]]:
    """The jobs of the next Ray task, taken from the end of ``queue`` (the next job first):
    up to :data:`TASK_JOBS` consecutive jobs of one mesh, fewer as the queue runs short (at
    most a quarter of what is left per worker, so that the last tasks keep every worker busy
    to the end)."""
    size = max(1, min(TASK_JOBS, len(queue) // max(1, 4 * workers)))
    chunk = [queue.pop()]
    while queue and len(chunk) < size and queue[-1][0].mesh_key == chunk[0][0].mesh_key:
        chunk.append(queue.pop())
    return chunk


def _shipped_bytes(spec: dict[str, Any] | None) -> bytes | None:
    """The bytes the driver ships for a mesh read from this machine's disk (a file, a stored
    mesh): Ray workers elsewhere cannot read the driver's files."""
    if spec is None or spec["source"] not in ("file", "store"):
        return None
    return Path(spec["path"]).read_bytes()
