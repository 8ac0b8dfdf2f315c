"""The batch job in a worker process (:mod:`service.batch`): :func:`execute` runs one job of a
batch run.

It gets the mesh (a file, bytes shipped by the driver, the service's store, the demo, inline
arrays), keeps the last few meshes of the process by content (so each mesh is parsed and its
collision structures built once per worker, not once per job), runs the job as the REST API's
worker does (from the job table the job names: :data:`service.jobs.JOBS` unless
``GRASP_JOB_TABLE`` names another) and returns its document or, for a failure, the
problem+json document the REST API would answer. It never raises for a job's failure.

:data:`JOBS` is the batch's own job table, what the local engine's worker pool runs: ``batch``
(:func:`execute`).
"""

from __future__ import annotations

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

from planner import InputError, torus1225
from service import jobs
from service.batch.manifest import Job, problem_doc
from service.models import ForceClosureRequest, GraspsRequest, PlanRequest
from service.problems import problem_of
from service.runtime.failures import JobOutOfMemory, rebuild, typed
from service.runtime.workers import JobFailed, load_job_table
from service.store.cache import mesh_id
from service.store.durable import MeshDamaged, decode

logger = logging.getLogger(__name__)

#: meshes (parsed, or the problem of parsing them) kept per worker process, by content key
_KEEP = 8
_LOADED: OrderedDict[str, tuple[str, dict[str, Any]] | dict[str, Any]] = OrderedDict()

#: the job table a job runs from unless it names one (``job_table``)
DEFAULT_TABLE = "service.jobs:JOBS"
#: the batch's job table, what the local engine's pool runs (``BATCH_TABLE``)
BATCH_TABLE = "service.batch.worker:JOBS"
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
    if isinstance(exc, JobFailed):
        exc = rebuild(exc)
    elif isinstance(exc, MemoryError):
        exc = JobOutOfMemory("the job ran out of its memory limit")
    found = problem_of(exc)
    if found is not None:
        return found.document()
    logger.error("batch job failed", exc_info=exc)
    return problem_doc("internal", f"{type(exc).__name__}: {exc}")


def _load(job: dict[str, Any], data: bytes | None) -> tuple[str, dict[str, Any]]:
    """(mesh id, payload) of the job's mesh; raises what parsing raises."""
    spec = job["mesh"]
    source = spec["source"]
    max_faces = job["max_faces"]
    if source == "demo":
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
                raise InputError("mesh.path", "the file changed while the batch ran; run again")
        else:
            raw = spec["data"]
        payload = jobs.parse_file(
            {"data": raw, "format": spec["format"], "units": spec["units"], "max_faces": max_faces}
        )
    return mesh_id(payload["vertices"], payload["faces"]), payload


class _Damaged(Exception):
    def __init__(self, key: str, why: str) -> None:
        super().__init__(why)
        self.key = key
        self.why = why


def has_mesh(key: str) -> bool:
    """This process holds the mesh of content key ``key`` (parsed, or its problem)."""
    return key in _LOADED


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
    threads = job.get("threads", 1)
    body = {**job["request"], "mesh": {"id": mesh_id}}
    if job["worker_job"] == "plan":
        return jobs.plan_job(PlanRequest.model_validate(body), mesh_id, payload, threads)
    if job["worker_job"] == "grasps":
        ref = job.get("hand")  # a hand's synthesis: its fingers unless the job gives them
        fingers = None if ref is None else len(jobs.hand_of(ref).fingers)
        request = GraspsRequest.model_validate(body)
        return jobs.grasps_job(request, mesh_id, payload, threads, ref, fingers)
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


#: the batch's own job table: the service's start hook (the planner's kernels) and ``batch``,
#: one job of a batch run (:func:`execute`, which runs the job's own table inside)
JOBS: dict[str, Callable[[Any], Any]] = {
    "__start__": jobs.JOBS["__start__"],
    "batch": typed(execute),
}
