"""Test-only jobs for the worker pool: the production table plus ``sleep``, ``block``,
``allocate`` and ``pid``, and a ``plan`` that waits at a :class:`Gate` first. Apps that run them
are built with ``create_app(settings, job_table=TABLE)``, batch runs with
``Settings(job_table=TABLE)``, and processes the tests start (``serve``, ``batch``) get
``GRASP_JOB_TABLE=pool_jobs:JOBS`` and this directory on ``PYTHONPATH`` (:func:`environ`); the
workers import this module by name (pytest puts tests/ on sys.path, the fork server inherits
it).

Gates are how a test makes a job last exactly as long as it wants, on any machine: a job that
reaches a closed gate waits there (in its worker process) until the test opens it, so a
deadline, a worker's death or a signal lands while the job is running however fast the planner
is. A gate is a file in the session's gate directory (``GRASP_TEST_GATES``, set by
``tests/conftest.py`` for every process the session starts); a job that arrives leaves a mark,
so the test knows the job has reached its worker. Nothing here runs in production: the service's
table (:data:`service.jobs.JOBS`) has no gates.
"""

from __future__ import annotations

import os
import secrets
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from service.jobs import JOBS as SERVICE_JOBS

#: the job table spec for create_app / WorkerPool / Settings(job_table=...)
TABLE = "pool_jobs:JOBS"
#: the environment variable that names the session's gate directory
GATES_ENV = "GRASP_TEST_GATES"
#: how long a job waits at a closed gate at most (then it goes on: a test that forgot to open
#: a gate, or whose check failed, ends instead of hanging)
HOLD_S = 120.0


def environ() -> dict[str, str]:
    """The environment of a process a test starts (``serve``, ``batch``) that runs this table:
    this one (with the gate directory) plus ``GRASP_JOB_TABLE`` and tests/ on ``PYTHONPATH``."""
    here = Path(__file__).resolve().parent
    paths = [str(here), str(here.parent), *filter(None, [os.environ.get("PYTHONPATH")])]
    return {**os.environ, "GRASP_JOB_TABLE": TABLE, "PYTHONPATH": os.pathsep.join(paths)}


def _root() -> Path:
    root = os.environ.get(GATES_ENV)
    if not root:
        raise RuntimeError(f"{GATES_ENV} is not set (tests/conftest.py sets it for the session)")
    return Path(root)


class Gate:
    """A gate named ``name``: closed, jobs that reach it wait (at most ``hold_s`` seconds);
    open, they pass. ``with Gate(name) as gate:`` closes it and opens it on the way out.

    The plans of ``plan_gate(seed)`` wait at it (the test's ``candidates.seed`` picks which
    plans); the ``block`` job takes a gate's name.
    """

    def __init__(self, name: str, hold_s: float = HOLD_S) -> None:
        self.name = name
        self.hold_s = hold_s

    @property
    def path(self) -> Path:
        return _root() / self.name

    def _marks(self, what: str = "arrived") -> Path:
        return _root() / f"{self.name}.{what}"

    def close(self) -> Gate:
        """Close the gate (written whole, then renamed: a job never reads half of it); the
        counts of arrivals and passages start again from 0."""
        for what in ("arrived", "passed"):
            shutil.rmtree(self._marks(what), ignore_errors=True)
        tmp = self.path.with_name(f".{self.name}.{secrets.token_hex(4)}")
        tmp.write_text(repr(float(self.hold_s)))
        os.replace(tmp, self.path)
        return self

    def open(self) -> None:
        """Open the gate: the jobs waiting at it go on."""
        self.path.unlink(missing_ok=True)

    def _count(self, what: str) -> int:
        try:
            return sum(1 for _ in self._marks(what).iterdir())
        except FileNotFoundError:
            return 0

    @property
    def arrived(self) -> int:
        """How many jobs have reached the gate since it was last closed."""
        return self._count("arrived")

    @property
    def passed(self) -> int:
        """How many of them have gone on (the gate opened, or their hold time passed); a job
        killed while it waits never passes."""
        return self._count("passed")

    def wait_arrived(self, n: int = 1, timeout: float = 120.0) -> None:
        """Wait until ``n`` jobs have reached the closed gate (they run in their workers)."""
        end = time.monotonic() + timeout
        while self.arrived < n:
            assert time.monotonic() < end, f"{self.arrived} of {n} jobs reached gate {self.name}"
            time.sleep(0.005)

    def __enter__(self) -> Gate:
        return self.close()

    def __exit__(self, *exc: object) -> None:
        self.open()


def plan_gate(seed: int, hold_s: float = HOLD_S) -> Gate:
    """The gate where every ``plan`` job whose ``candidates.seed`` is ``seed`` waits."""
    return Gate(f"plan-seed-{seed}", hold_s)


def wait_at(name: str) -> None:
    """In a worker: if gate ``name`` is closed, leave a mark and wait until it opens (or its
    hold time passes)."""
    root = os.environ.get(GATES_ENV)
    if not root:
        return
    gate = Path(root) / name
    try:
        hold = float(gate.read_text())
    except FileNotFoundError:
        return
    me = f"{os.getpid()}-{secrets.token_hex(4)}"
    _mark(gate.with_name(f"{name}.arrived"), me)
    end = time.monotonic() + hold
    while gate.exists() and time.monotonic() < end:
        time.sleep(0.005)
    _mark(gate.with_name(f"{name}.passed"), me)


def _mark(folder: Path, name: str) -> None:
    folder.mkdir(exist_ok=True)
    (folder / name).touch()


def sleep(job: dict[str, Any]) -> dict[str, Any]:
    """Sleep ``seconds`` (for tests of deadlines and worker replacement)."""
    time.sleep(float(job["seconds"]))
    return {"slept": float(job["seconds"])}


def block(job: dict[str, Any]) -> dict[str, Any]:
    """Wait at the gate named ``gate`` (a job that lasts as long as the test wants)."""
    wait_at(str(job["gate"]))
    return {"gate": str(job["gate"])}


def plan(job: dict[str, Any]) -> Any:
    """The service's ``plan``, after waiting at ``plan_gate(seed)`` if it is closed."""
    wait_at(plan_gate(int(job["params"].seed)).name)
    return SERVICE_JOBS["plan"](job)


def allocate(job: dict[str, Any]) -> dict[str, Any]:
    """Allocate and touch ``bytes`` bytes (for tests of the workers' memory limit)."""
    data = np.ones(int(job["bytes"]), dtype=np.uint8)
    return {"allocated": int(data.sum())}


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
    """The ``grasps`` job of :mod:`service.jobs` (with a hand too), its time budget read from
    a clock that advances 0.5 s a reading."""
    from service.jobs import _mesh, hand_of
    from service.jobs import run_synthesis as run_synthesis_

    info = _mesh(job["mesh_id"], job["mesh"])
    ref = job.get("hand")
    hand = None if ref is None else hand_of(ref)
    result = run_synthesis_(
        info, job["params"], hand=hand, threads=job.get("threads", 1), clock=StepClock(0.5)
    )
    return result.to_dict()


JOBS: dict[str, Callable[[Any], Any]] = {
    **SERVICE_JOBS,
    "plan": plan,
    "sleep": sleep,
    "block": block,
    "allocate": allocate,
    "pid": pid,
}

#: the production table with ``grasps`` on a step clock
STEPPED_TABLE = "pool_jobs:STEPPED_JOBS"
STEPPED_JOBS: dict[str, Callable[[Any], Any]] = {**JOBS, "grasps": grasps_on_a_step_clock}


def forces_in_one_iteration(job: dict[str, Any]) -> dict[str, Any]:
    """The ``forces`` job of :mod:`service.jobs` with the solver allowed one interior-point
    iteration (the default :class:`planner.ForceOptions` swapped for the call): it stops
    before it converges, real solver trouble on any machine."""
    import planner.forces.arguments as arguments
    from planner import ForceOptions

    saved = arguments.DEFAULT_FORCE_OPTIONS
    arguments.DEFAULT_FORCE_OPTIONS = ForceOptions(max_iter=1)
    try:
        return SERVICE_JOBS["forces"](job)  # type: ignore[no-any-return]
    finally:
        arguments.DEFAULT_FORCE_OPTIONS = saved


#: the production table with ``forces`` starved of solver iterations
STARVED_TABLE = "pool_jobs:STARVED_JOBS"
STARVED_JOBS: dict[str, Callable[[Any], Any]] = {**JOBS, "forces": forces_in_one_iteration}
