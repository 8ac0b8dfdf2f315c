"""A job's failure, both ways across the pool: in the worker a planner error becomes a
:class:`~service.runtime.workers.JobFailed` (kind, message, field) that the pool carries back
without knowing the planner (:func:`typed`); on the caller's side :func:`rebuild` turns it back
into the planner's own exception (or :class:`JobCrashed` / :class:`JobOutOfMemory`), which
:mod:`service.problems` maps to its problem.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

from planner import DegenerateContactsError, InputError, LimitError, PlannerError, SolverError
from service.runtime.workers import JobFailed


class JobCrashed(Exception):
    """A job failed on a bug or a planner error that names no input (kind ``internal``)."""


class JobOutOfMemory(Exception):
    """A job ran out of its worker's memory limit (kind ``memory``)."""


#: the planner's errors as job-failure kinds, most derived first (both directions)
_KINDS: tuple[tuple[type[PlannerError], str], ...] = (
    (LimitError, "limit"),
    (DegenerateContactsError, "degenerate"),
    (InputError, "input"),
    (SolverError, "solver"),
    (PlannerError, "internal"),
)


def typed(job: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """``job``, with a planner error raised as :class:`JobFailed` (its kind, message, field):
    the pool carries it back without knowing the planner."""

    @functools.wraps(job)
    def run(payload: Any) -> Any:
        try:
            return job(payload)
        except PlannerError as exc:
            kind = next(k for t, k in _KINDS if isinstance(exc, t))
            if isinstance(exc, InputError):
                raise JobFailed(kind, exc.message, exc.field) from None
            raise JobFailed(kind, str(exc), None) from None

    return run


def rebuild(failed: JobFailed) -> Exception:
    """The exception a failed job stands for, in the server: the planner's own InputError,
    LimitError or SolverError (with the field and message it had in the worker), or
    :class:`JobCrashed` / :class:`JobOutOfMemory`."""
    if failed.kind == "memory":
        return JobOutOfMemory(failed.message)
    if failed.kind == "limit":
        return LimitError(failed.field or "mesh", failed.message)
    if failed.kind in ("input", "degenerate"):
        return InputError(failed.field or "body", failed.message)
    if failed.kind == "solver":
        return SolverError(failed.message)
    return JobCrashed(failed.message)
