"""The service's job table with a ``plan`` that first waits while a file exists, for
``bench/protocols.py``: one held plan keeps the only planning worker busy (with no queue, the
pool is saturated), so every further work request of the flood is shed with a 503. Workers
import it by name (``GRASP_JOB_TABLE=_held_jobs:JOBS``, bench/ on ``PYTHONPATH``).

The hold file is ``GRASP_BENCH_HOLD``; a plan waits at most :data:`HOLD_S` seconds, then runs
as the service's own (a benchmark that died leaves no worker stuck)."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

from service.jobs import JOBS as SERVICE_JOBS

HOLD_ENV = "GRASP_BENCH_HOLD"
HOLD_S = 600.0


def held_plan(job: Any) -> Any:
    """The service's plan, after waiting while the file ``GRASP_BENCH_HOLD`` names exists."""
    path = os.environ.get(HOLD_ENV)
    end = time.monotonic() + HOLD_S
    while path and os.path.exists(path) and time.monotonic() < end:
        time.sleep(0.02)
    return SERVICE_JOBS["plan"](job)


JOBS: dict[str, Callable[[Any], Any]] = {**SERVICE_JOBS, "plan": held_plan}
