"""Compiling the planner's numba kernels up front: the exact test's, the hand's and the
payload's."""

from __future__ import annotations

from planner.closure import exact
from planner.forces import _checks, _simplex, simplex
from planner.hands import _ik_kernel


def warm_up() -> None:
    """Compile the planner's kernels now (or load them from numba's cache), once per process.

    The exact test's kernels (:func:`planner.closure.exact.warm_up`), the hand's forward
    and inverse kinematics (:mod:`planner.hands._ik_kernel`), the payload's simplex
    (:mod:`planner.forces._simplex`), the payload pruning's combinations of the default
    directions (:func:`planner.forces.simplex.warm_up`) and its compiled re-checks
    (:mod:`planner.forces._checks`). The first exact query or hand plan in a process otherwise
    pays for it (about 2-3 s to compile the exact test, a few more
    for the hand, a fraction of a second to load them from the cache). The service calls this
    in its planning pool's fork server, so the workers inherit the compiled code and no
    request waits for the JIT.
    """
    exact.warm_up()
    _ik_kernel.warm_up()
    _simplex.warm_up()
    simplex.warm_up()
    _checks.warm_up()
