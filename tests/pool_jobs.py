"""Test-only jobs for the worker pool: the production table plus ``sleep``,
``wait_for_file``, ``allocate`` and ``pid``. Apps that run them are built with
``create_app(settings, job_table=TABLE)``; the workers import this module by name (pytest puts
tests/ on sys.path, the fork server inherits it)."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from service.jobs import JOBS as SERVICE_JOBS

#: the job table spec for create_app / WorkerPool
TABLE = "pool_jobs:JOBS"


def sleep(job: dict[str, Any]) -> dict[str, Any]:
    """Sleep ``seconds`` (for tests of deadlines and worker replacement)."""
    time.sleep(float(job["seconds"]))
    return {"slept": float(job["seconds"])}


def wait_for_file(job: dict[str, Any]) -> dict[str, Any]:
    """Block until the file ``path`` exists (for tests that hold a worker busy exactly as long
    as they need), at most ``timeout`` seconds."""
    end = time.monotonic() + float(job.get("timeout", 60.0))
    while not os.path.exists(job["path"]):
        if time.monotonic() > end:
            raise TimeoutError(f"{job['path']} did not appear")
        time.sleep(0.01)
    return {"waited": True}


def allocate(job: dict[str, Any]) -> dict[str, Any]:
    """Allocate and touch ``bytes`` bytes (for tests of the workers' memory limit)."""
    block = np.ones(int(job["bytes"]), dtype=np.uint8)
    return {"allocated": int(block.sum())}


def pid(job: dict[str, Any]) -> dict[str, Any]:
    """The worker's process id."""
    return {"pid": os.getpid()}


class StepClock:
    """A clock that advances ``step`` seconds at each reading (see
    :func:`planner.synthesize`'s ``clock``): a time budget runs out after the same work on any
    machine."""

    def __init__(self, step: float) -> None:
        self.step, self.now = step, 0.0

    def __call__(self) -> float:
        self.now += self.step
        return self.now


def grasps_on_a_step_clock(job: dict[str, Any]) -> dict[str, Any]:
    """The ``grasps`` job of :mod:`service.jobs`, its time budget read from a clock that
    advances 0.5 s a reading."""
    from service.jobs import _mesh
    from service.jobs import run_synthesis as run_synthesis_

    info = _mesh(job["mesh_id"], job["mesh"])
    result = run_synthesis_(
        info, job["params"], threads=job.get("threads", 1), clock=StepClock(0.5)
    )
    return result.to_dict()


JOBS: dict[str, Callable[[Any], Any]] = {
    **SERVICE_JOBS,
    "sleep": sleep,
    "wait_for_file": wait_for_file,
    "allocate": allocate,
    "pid": pid,
}

#: the production table with ``grasps`` on a step clock
STEPPED_TABLE = "pool_jobs:STEPPED_JOBS"
STEPPED_JOBS: dict[str, Callable[[Any], Any]] = {**JOBS, "grasps": grasps_on_a_step_clock}
