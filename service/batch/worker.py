"""Where the jobs of a batch run (:mod:`service.batch`): in a worker process, and the two
engines that hand jobs to workers.

:func:`execute` runs one job in a worker: it gets the mesh (a file, bytes shipped by the driver,
the service's store, the demo, inline arrays), keeps the last few meshes of the process by
content (so each mesh is parsed and its collision structures built once per worker, not once
per job), runs the job as the REST API's worker does (from the job table the job names:
:data:`service.jobs.JOBS` unless ``GRASP_JOB_TABLE`` names another) and returns its document
or, for a failure, the problem+json document the REST API would answer. It never raises for a
job's failure.

Engines:

* :class:`LocalEngine`: the service's own pool of planning processes
  (:class:`service.runtime.workers.WorkerPool`) on this machine: a job past its deadline is killed and
  recorded (504), a worker that dies is replaced and its job recorded (503), a job over the
  memory limit fails alone (413).
* :class:`RayEngine`: Ray tasks (``ray.init()`` embedded, or ``address=`` an existing cluster).
  Each distinct mesh file is read once by the driver and put once in Ray's object store; the
  tasks of that mesh take it from there, and each Ray worker parses it once. No scheduler of
  our own: at most a few tasks per CPU are in flight and Ray places them.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import logging
import os
import signal
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from service.batch.manifest import Job, problem_doc

logger = logging.getLogger(__name__)

#: meshes (parsed, or the problem of parsing them) kept per worker process, by content key
_KEEP = 8
_LOADED: OrderedDict[str, tuple[str, dict[str, Any]] | dict[str, Any]] = OrderedDict()

#: the job table a job runs from unless it names one (``job_table``)
DEFAULT_TABLE = "service.jobs:JOBS"
#: what a finished job hands back to the driver
Outcome = dict[str, Any]
#: called by an engine for each finished job
OnDone = Callable[[Job, Outcome], None]


class JobDeadline(Exception):
    """Raised in a Ray worker by SIGALRM when a job runs past its deadline."""


def classify(exc: BaseException) -> dict[str, Any]:
    """The REST API's problem document for an exception raised by a planning job: the one
    table of :data:`service.problems.EXCEPTION_PROBLEMS` (a failed job rebuilt as the planner's
    exception, as the REST API does; running out of memory is the pool's ``mesh-limit``)."""
    from service import jobs
    from service.problems import problem_of
    from service.runtime.workers import JobFailed

    if isinstance(exc, JobFailed):
        exc = jobs.rebuild(exc)
    elif isinstance(exc, MemoryError):
        exc = jobs.JobOutOfMemory("the job ran out of its memory limit")
    found = problem_of(exc)
    if found is not None:
        return found.document()
    logger.error("batch job failed", exc_info=exc)
    return problem_doc("internal", f"{type(exc).__name__}: {exc}")


def _load(job: dict[str, Any], data: bytes | None) -> tuple[str, dict[str, Any]]:
    """(mesh id, payload) of the job's mesh; raises what parsing raises."""
    from service import jobs

    spec = job["mesh"]
    source = spec["source"]
    max_faces = job["max_faces"]
    if source == "demo":
        from planner.geometry.objects import torus1225

        demo = torus1225()
        payload = jobs.parse_arrays(
            {
                "vertices": demo.vertices,
                "faces": demo.faces,
                "units": "m",
                "max_faces": len(demo.faces),
            }
        )
        return "demo", payload
    if source == "store":
        from service.store.durable import decode

        raw = data if data is not None else Path(spec["path"]).read_bytes()
        try:
            return spec["id"], decode(raw, spec["id"]).payload
        except (ValueError, KeyError, TypeError) as exc:
            raise _Damaged(spec["id"], str(exc)) from None
    if source == "arrays":
        payload = jobs.parse_arrays({**spec, "max_faces": max_faces})
    else:
        if source == "file":
            raw = data if data is not None else Path(spec["path"]).read_bytes()
            if hashlib.sha256(raw).hexdigest() != spec["sha256"]:
                from planner.errors import InputError

                raise InputError("mesh.path", "the file changed while the batch ran; run again")
        else:
            raw = spec["data"]
        payload = jobs.parse_file(
            {"data": raw, "format": spec["format"], "units": spec["units"], "max_faces": max_faces}
        )
    from service.store.cache import mesh_id

    return mesh_id(payload["vertices"], payload["faces"]), payload


class _Damaged(Exception):
    def __init__(self, key: str, why: str) -> None:
        super().__init__(why)
        self.key = key
        self.why = why


def _mesh(
    job: dict[str, Any], data: bytes | None
) -> tuple[tuple[str, dict[str, Any]] | None, dict[str, Any] | None, float]:
    """The job's mesh from this process's memory, else loaded: ((id, payload) or None, problem
    or None, milliseconds spent loading)."""
    key = job["mesh_key"]
    hit = _LOADED.get(key)
    if hit is not None:
        _LOADED.move_to_end(key)
        return (hit, None, 0.0) if isinstance(hit, tuple) else (None, hit, 0.0)
    t = time.perf_counter()
    try:
        loaded: tuple[str, dict[str, Any]] | dict[str, Any] = _load(job, data)
    except _Damaged as exc:
        from service.store.durable import MeshDamaged

        loaded = problem_doc("mesh-damaged", str(MeshDamaged(exc.key, exc.why)), "mesh.id")
    except OSError as exc:
        loaded = problem_doc(
            "invalid-input", f"mesh.path: cannot read the file ({exc})", "mesh.path"
        )
    except Exception as exc:  # parsing failed: the same for every job of this mesh
        loaded = classify(exc)
    ms = 1e3 * (time.perf_counter() - t)
    _LOADED[key] = loaded
    while len(_LOADED) > _KEEP:
        _LOADED.popitem(last=False)
    return (loaded, None, ms) if isinstance(loaded, tuple) else (None, loaded, ms)


@contextlib.contextmanager
def _alarm(seconds: float | None) -> Iterator[None]:
    """SIGALRM after ``seconds`` (only in a main thread, where signals can be handled)."""
    if not seconds or threading.current_thread() is not threading.main_thread():
        yield
        return

    def ring(signum: int, frame: Any) -> None:
        raise JobDeadline()

    previous = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def execute(job: dict[str, Any], data: bytes | None = None) -> Outcome:
    """Run one job in this process: ``{"status": "ok" | "failed", "doc", "mesh_ms", "job_ms",
    "worker"}``.

    ``job``: ``kind``, ``worker_job`` (a name of the job table ``job_table``, by default
    :data:`service.jobs.JOBS`), ``request`` (the validated request without its mesh), ``mesh``
    (where the mesh comes from), ``mesh_key`` (its content key), ``max_faces``, ``threads``,
    ``deadline_s`` (enforced here only when given: the Ray engine; the local pool enforces its
    own). ``data``: the mesh's bytes when the driver shipped them (Ray's object store).
    """
    from service.runtime.workers import load_job_table

    table = load_job_table(job.get("job_table", DEFAULT_TABLE))
    worker = f"{os.uname().nodename}:{os.getpid()}"
    t = time.perf_counter()
    try:
        with _alarm(job.get("deadline_s")):
            mesh, problem, mesh_ms = _mesh(job, data)
            if problem is not None:
                return _outcome("failed", problem, mesh_ms, t, worker)
            assert mesh is not None
            mesh_id, payload = mesh
            doc = table[job["worker_job"]](_worker_payload(job, mesh_id, payload))
    except JobDeadline:
        limit = float(job["deadline_s"])
        return _outcome(
            "failed",
            problem_doc("deadline", f"the job ran past the {limit:g} s deadline"),
            0.0,
            t,
            worker,
        )
    except BaseException as exc:
        if isinstance(exc, KeyboardInterrupt | SystemExit):
            raise
        return _outcome("failed", classify(exc), 0.0, t, worker)
    return _outcome("ok", doc, mesh_ms, t, worker)


def _worker_payload(job: dict[str, Any], mesh_id: str, payload: dict[str, Any]) -> dict[str, Any]:
    """The worker job's payload, as the REST API builds it (a plan carries PlanParams, a
    synthesis SynthesisParams, an evaluation EvaluationParams)."""
    from service import jobs
    from service.models import ForceClosureRequest, GraspsRequest, PlanRequest

    threads = job.get("threads", 1)
    body = {**job["request"], "mesh": {"id": mesh_id}}
    if job["worker_job"] == "plan":
        return jobs.plan_job(PlanRequest.model_validate(body), mesh_id, payload, threads)
    if job["worker_job"] == "grasps":
        return jobs.grasps_job(GraspsRequest.model_validate(body), mesh_id, payload, threads)
    if job["worker_job"] == "force_closure":
        return jobs.force_closure_job(ForceClosureRequest.model_validate(body), mesh_id, payload)
    return {"mesh_id": mesh_id, "mesh": payload, "request": job["request"], "threads": threads}


def _outcome(status: str, doc: dict[str, Any], mesh_ms: float, t: float, worker: str) -> Outcome:
    return {
        "status": status,
        "doc": doc,
        "mesh_ms": mesh_ms,
        "job_ms": 1e3 * (time.perf_counter() - t),
        "worker": worker,
    }


def payload_of(job: Job, worker_job: str, settings: dict[str, Any]) -> dict[str, Any]:
    """What a worker needs to run ``job`` (picklable)."""
    return {
        "kind": job.kind,
        "worker_job": worker_job,
        "request": job.request,
        "mesh": job.mesh,
        "mesh_key": job.mesh_key,
        **settings,
    }


# ----------------------------------------------------------------------------------- engines


class LocalEngine:
    """Jobs in ``workers`` planning processes on this machine (the service's pool, running
    ``job_table``'s ``batch`` job)."""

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
        from service.runtime.workers import DeadlineExceeded, JobFailed, PoolClosed, WorkerDied, WorkerPool

        module = self.job_table.partition(":")[0]
        pool = WorkerPool(
            self.workers,
            queue_size=len(todo) + 1,
            memory_bytes=self.memory_bytes,
            job_table=self.job_table,
            preload=tuple(dict.fromkeys(("service.jobs", module))),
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


def _ray_execute(job: dict[str, Any], data: bytes | None) -> Outcome:
    """The Ray task: :func:`execute` with OpenBLAS on one thread (a task has one CPU)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        return execute(job, data)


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
        pending: dict[Any, tuple[Job, float]] = {}
        queue = list(reversed(todo))
        try:
            while queue or pending:
                while queue and len(pending) < window:
                    job, payload = queue.pop()
                    payload = {**payload, "deadline_s": self.deadline_s}
                    ref = shared.get(job.mesh_key)
                    if ref is None:
                        raw = _shipped_bytes(payload["mesh"])
                        ref = ray.put(raw) if raw is not None else None
                        shared[job.mesh_key] = ref
                    pending[task.remote(payload, ref)] = (job, time.perf_counter())
                ready, _ = ray.wait(list(pending), num_returns=1)
                for r in ready:
                    job, t = pending.pop(r)
                    try:
                        out = ray.get(r)
                    except TaskCancelledError:
                        continue
                    except RayError as exc:  # the worker process died (or its node)
                        why = str(exc).strip().splitlines()[0][:300]
                        doc = problem_doc(
                            "worker-died", f"the Ray worker died ({why}); retry", None
                        )
                        out = _failed(doc, t)
                    out["wall_ms"] = 1e3 * (time.perf_counter() - t)
                    remaining[job.mesh_key] -= 1
                    if remaining[job.mesh_key] == 0:
                        shared.pop(job.mesh_key, None)  # the object store may free it
                    on_done(job, out)
        finally:
            for r in pending:
                with contextlib.suppress(Exception):
                    ray.cancel(r, force=True)


def _shipped_bytes(spec: dict[str, Any] | None) -> bytes | None:
    """The bytes the driver ships for a mesh read from this machine's disk (a file, a stored
    mesh): Ray workers elsewhere cannot read the driver's files."""
    if spec is None or spec["source"] not in ("file", "store"):
        return None
    return Path(spec["path"]).read_bytes()
