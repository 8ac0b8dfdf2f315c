"""The classic force-closure tests: the baseline the fast planner is compared against, and oracles.

* :func:`hull_force_closure` is Miller & Allen's test: a grasp is force closure iff the origin of
  the wrench space lies strictly inside the convex hull of its primitive wrenches (qhull in 6D).
* :func:`classic_nth_finger` applies that test to every candidate position of the n-th finger,
  one qhull call per candidate. It is deliberately the slow reference.
* :func:`lp_force_closure` is an independent oracle that uses no convex hull: the wrenches
  positively span the wrench space iff they have rank 6 and some strictly positive combination of
  them sums to zero (a linear programme).

None of these functions raise on degenerate wrench sets (too few, flat, duplicated): the outcome
is reported through a status Enum, so "could not compute" is never confused with "not force
closure". They do raise :class:`planner.errors.InputError` on arguments of the wrong shape or with
non-finite values.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import linprog

from planner._types import BoolArray, FloatArray, Wrenches
from planner.closure.hull import EXACT_FIRST, convex_hull
from planner.config import DEFAULT_TOLERANCES, Tolerances
from planner.errors import InputError
from planner.validation import as_rows

#: (V,) object array (of :class:`HullStatus`)
ObjectArray = npt.NDArray[np.object_]

__all__ = [
    "LP_TOLERANCE",
    "ClassicResult",
    "HullStatus",
    "HullTest",
    "LPStatus",
    "LPTest",
    "classic_nth_finger",
    "hull_force_closure",
    "lp_force_closure",
    "wrench_rank",
]

#: Threshold of the LP oracle on ``N * t``: the smallest weight of the best strictly positive
#: combination, measured in units of the uniform weight ``1 / N``. Dimensionless.
LP_TOLERANCE = 1e-7

#: Feasibility tolerances handed to HiGHS. They are well below ``LP_TOLERANCE`` so that the
#: solver's own slack cannot turn a boundary grasp (true ``t* = 0``) into a force-closure verdict.
_HIGHS_FEASIBILITY = 1e-10


class HullStatus(enum.Enum):
    """How :func:`hull_force_closure` reached its verdict."""

    #: The hull was computed (possibly after joggling); the verdict is meaningful.
    OK = "ok"
    #: The wrenches have rank < 6: their hull has no interior, so the grasp is certainly not force
    #: closure. qhull was not called.
    RANK_DEFICIENT = "rank_deficient"
    #: qhull failed even with joggled input ("QJ"). No verdict could be computed.
    QHULL_ERROR = "qhull_error"


@dataclass(frozen=True)
class HullTest:
    """Outcome of :func:`hull_force_closure`.

    Attributes
    ----------
    force_closure : bool
        True iff ``status`` is OK and ``distance > tol.strict``.
    status : HullStatus
        OK, RANK_DEFICIENT or QHULL_ERROR.
    distance : float, dimensionless (units of the normalised wrenches)
        Signed distance from the origin to the hull's boundary: ``min`` over facets of the distance
        to the facet's hyperplane, positive when the origin is inside, ``<= 0`` outside. For the L1
        metric this is the Ferrari-Canny epsilon when positive. ``0.0`` when RANK_DEFICIENT (the
        hull has no interior), ``nan`` when QHULL_ERROR.
    message : str
        Human-readable explanation (empty when nothing noteworthy happened).
    """

    force_closure: bool
    status: HullStatus
    distance: float
    message: str


class LPStatus(enum.Enum):
    """How :func:`lp_force_closure` reached its verdict."""

    #: The LP was solved (optimal or proved infeasible); the verdict is meaningful.
    OK = "ok"
    #: The wrenches have rank < 6: certainly not force closure. The LP was not solved.
    RANK_DEFICIENT = "rank_deficient"
    #: HiGHS stopped without an optimum or a proof of infeasibility. No verdict.
    SOLVER_FAILED = "solver_failed"


@dataclass(frozen=True)
class LPTest:
    """Outcome of :func:`lp_force_closure`.

    Attributes
    ----------
    force_closure : bool
        True iff ``status`` is OK and ``N * t > LP_TOLERANCE``.
    t : float, dimensionless
        Optimal value ``t*``: the largest smallest weight of a convex combination of the ``N``
        wrenches that sums to zero, so ``t* <= 1 / N``. ``-inf`` when no convex combination sums
        to zero (the origin is outside the hull: the LP is infeasible), ``nan`` when the LP was not
        solved (RANK_DEFICIENT) or failed (SOLVER_FAILED).
    status : LPStatus
        OK, RANK_DEFICIENT or SOLVER_FAILED.
    message : str
        Human-readable explanation (empty when nothing noteworthy happened).
    """

    force_closure: bool
    t: float
    status: LPStatus
    message: str


@dataclass(frozen=True)
class ClassicResult:
    """Outcome of :func:`classic_nth_finger`, one entry per candidate. Arrays are read-only.

    Attributes
    ----------
    feasible : (V,) bool
        Whether the fixed wrenches together with candidate ``v``'s wrenches are force closure.
    distance : (V,) float, dimensionless
        :attr:`HullTest.distance` of each candidate grasp.
    status : (V,) object
        :class:`HullStatus` of each candidate grasp.
    """

    feasible: BoolArray
    distance: FloatArray
    status: ObjectArray


def wrench_rank(wrenches: Wrenches, tol: Tolerances = DEFAULT_TOLERANCES) -> int:
    """Numerical rank of a set of wrenches.

    Parameters
    ----------
    wrenches : (N, 6) float
        Normalised wrenches, one per row.
    tol : Tolerances
        ``tol.rank`` is the singular-value threshold relative to the largest singular value.

    Returns
    -------
    rank : int
        Number of singular values above ``tol.rank * s_max``, in ``[0, 6]``; 0 for an empty or all
        zero input.
    """
    w = np.asarray(wrenches, dtype=np.float64)
    if w.shape[0] == 0:
        return 0
    s = np.linalg.svd(w, compute_uv=False)
    if not s[0] > 0.0:
        return 0
    return int(np.count_nonzero(s > tol.rank * s[0]))


def _hull_distance(w: FloatArray) -> tuple[float | None, str]:
    """``-max(offset)`` over the hull's facets, retrying once with joggled input on failure.

    Returns ``(None, message)`` when qhull fails both times.
    """
    run = convex_hull(w, EXACT_FIRST)
    if run.result is None:
        (_, first), (_, second) = run.failures
        return None, f"qhull failed ({first}), and again with QJ ({second})"
    distance = -float(np.max(run.result.equations[:, -1]))
    if run.failures:
        return distance, f"qhull needed joggled input (QJ): {run.failures[0][1]}"
    return distance, ""


def hull_force_closure(wrenches: Wrenches, tol: Tolerances = DEFAULT_TOLERANCES) -> HullTest:
    """Miller & Allen's force-closure test: is the origin strictly inside the wrenches' hull?

    Parameters
    ----------
    wrenches : (N, 6) float
        Normalised primitive wrenches (unit forces; torques divided by the torque scale), one per
        row, for example ``primitive_wrenches(...).reshape(-1, 6)``.
    tol : Tolerances
        ``tol.rank`` decides the rank (relative singular-value threshold) and ``tol.strict`` is the
        margin the distance must exceed for force closure.

    Returns
    -------
    HullTest
        Verdict, status and signed distance of the origin to the hull's boundary.

    Raises
    ------
    InputError
        ``wrenches`` is not an ``(N, 6)`` array of finite numbers. Degenerate wrench sets never
        raise; see :class:`HullStatus`.

    Notes
    -----
    The rank is checked first (SVD): with rank < 6 the hull is flat and qhull is not called. With
    rank 6 but fewer than 7 wrenches (qhull needs 7 points in 6D) the hull is a simplex lying in
    the affine hyperplane through the 6 wrenches, which misses the origin; ``distance`` is then
    minus the origin's distance to that hyperplane, exactly, without qhull. Otherwise qhull is
    called; if it raises ``QhullError`` (flat simplex QH6154, coplanar input QH6013, dupridge
    QH6271, ...) it is retried once with ``"QJ"`` (joggled input), and a second failure gives
    QHULL_ERROR. ``scipy`` reports facets as ``normal . x + offset <= 0`` for interior points with
    unit normals, so the origin's distance to the boundary is ``-max(offset)``.
    """
    w = as_rows(wrenches, "wrenches", width=6)
    rank = wrench_rank(w, tol)
    if rank < 6:
        return HullTest(
            force_closure=False,
            status=HullStatus.RANK_DEFICIENT,
            distance=0.0,
            message=f"the {w.shape[0]} wrenches have rank {rank} < 6: their hull has no interior",
        )
    if w.shape[0] < 7:
        # Exactly 6 independent wrenches: the affine hyperplane {x : n . x = 1} with W n = 1.
        normal = np.linalg.solve(w, np.ones(6))
        distance = -1.0 / float(np.linalg.norm(normal))
        return HullTest(
            force_closure=False,
            status=HullStatus.OK,
            distance=distance,
            message="6 wrenches cannot positively span R^6 (at least 7 are needed); distance is "
            "to their affine hyperplane",
        )
    distance_or_none, message = _hull_distance(w)
    if distance_or_none is None:
        return HullTest(
            force_closure=False, status=HullStatus.QHULL_ERROR, distance=math.nan, message=message
        )
    return HullTest(
        force_closure=distance_or_none > tol.strict,
        status=HullStatus.OK,
        distance=distance_or_none,
        message=message,
    )


def classic_nth_finger(
    fixed_wrenches: Wrenches,
    candidate_wrenches: FloatArray,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> ClassicResult:
    """The classic n-th finger search: one hull test per candidate contact.

    Parameters
    ----------
    fixed_wrenches : (K, 6) float
        Primitive wrenches of the fixed fingers, flattened over contacts and edges.
    candidate_wrenches : (V, m, 6) float
        Primitive wrenches of each candidate position of the n-th finger (``m`` cone edges).
    tol : Tolerances
        Passed to :func:`hull_force_closure`.

    Returns
    -------
    ClassicResult
        Per candidate: force closure of ``fixed + candidate``, hull distance and status.

    Raises
    ------
    InputError
        ``fixed_wrenches`` or ``candidate_wrenches`` has the wrong shape or non-finite values.

    Notes
    -----
    This is the baseline of the benchmark: a Python loop calling qhull ``V`` times on ``K + m``
    points each. It makes no attempt to be fast.
    """
    fixed = as_rows(fixed_wrenches, "fixed_wrenches", width=6)
    try:
        cand = np.asarray(candidate_wrenches, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(
            "candidate_wrenches", f"expected an array of numbers with shape (V, m, 6); {exc}"
        ) from exc
    if cand.ndim != 3 or cand.shape[2] != 6:
        raise InputError("candidate_wrenches", f"expected shape (V, m, 6); got {cand.shape}")
    if not np.all(np.isfinite(cand)):
        bad = int(np.argwhere(~np.isfinite(cand))[0, 0])
        raise InputError("candidate_wrenches", f"expected finite values; candidate {bad} is not")
    n_cand = cand.shape[0]
    feasible = np.zeros(n_cand, dtype=np.bool_)
    distance = np.empty(n_cand, dtype=np.float64)
    status = np.empty(n_cand, dtype=object)
    for v in range(n_cand):
        test = hull_force_closure(np.concatenate([fixed, cand[v]], axis=0), tol)
        feasible[v] = test.force_closure
        distance[v] = test.distance
        status[v] = test.status
    for arr in (feasible, distance, status):
        arr.flags.writeable = False
    return ClassicResult(feasible=feasible, distance=distance, status=status)


def lp_force_closure(wrenches: Wrenches, tol: Tolerances = DEFAULT_TOLERANCES) -> LPTest:
    """Independent LP oracle: do the wrenches positively span the wrench space?

    Parameters
    ----------
    wrenches : (N, 6) float
        Normalised primitive wrenches, one per row.
    tol : Tolerances
        ``tol.rank`` decides the rank (relative singular-value threshold).

    Returns
    -------
    LPTest
        Verdict, optimal value ``t*`` and status.

    Raises
    ------
    InputError
        ``wrenches`` is not an ``(N, 6)`` array of finite numbers. Degenerate wrench sets never
        raise; see :class:`LPStatus`.

    Notes
    -----
    A set of wrenches positively spans R^6 iff it has rank 6 and a strictly positive combination
    of them sums to zero. The LP (HiGHS) is::

        maximise t  subject to  sum_i a_i w_i = 0,  sum_i a_i = 1,  a_i >= t,  a_i >= 0,

    solved in the better-scaled variables ``b = N a`` and ``s = N t`` (so ``s <= 1``, reached by
    the uniform combination). Force closure iff rank 6 and ``s* = N t* > LP_TOLERANCE = 1e-7``:
    the threshold is relative to the uniform weight ``1 / N``. HiGHS runs with feasibility
    tolerances of 1e-10 so that its slack stays well below the threshold. The verdict agrees with
    :func:`hull_force_closure` except within tolerance of the boundary (the two margins are
    different quantities: a weight here, a distance there).
    """
    w = as_rows(wrenches, "wrenches", width=6)
    n = w.shape[0]
    rank = wrench_rank(w, tol)
    if rank < 6:
        return LPTest(
            force_closure=False,
            t=math.nan,
            status=LPStatus.RANK_DEFICIENT,
            message=f"the {n} wrenches have rank {rank} < 6: they cannot positively span R^6",
        )
    # Variables x = (b_1, ..., b_N, s); minimise -s.
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    a_eq = np.zeros((7, n + 1))
    a_eq[:6, :n] = w.T
    a_eq[6, :n] = 1.0
    b_eq = np.zeros(7)
    b_eq[6] = float(n)
    a_ub = np.concatenate([-np.eye(n), np.ones((n, 1))], axis=1)  # s - b_i <= 0
    b_ub = np.zeros(n)
    bounds = [(0.0, None)] * n + [(None, 1.0)]
    try:
        res = linprog(
            cost,
            A_ub=a_ub,
            b_ub=b_ub,
            A_eq=a_eq,
            b_eq=b_eq,
            bounds=bounds,
            method="highs",
            options={
                "primal_feasibility_tolerance": _HIGHS_FEASIBILITY,
                "dual_feasibility_tolerance": _HIGHS_FEASIBILITY,
            },
        )
    except (ValueError, RuntimeError) as exc:  # pragma: no cover - defensive
        return LPTest(
            force_closure=False, t=math.nan, status=LPStatus.SOLVER_FAILED, message=str(exc)
        )
    if res.status == 2:
        return LPTest(
            force_closure=False,
            t=-math.inf,
            status=LPStatus.OK,
            message="no convex combination of the wrenches is zero: the origin is outside the hull",
        )
    if res.status != 0:
        return LPTest(
            force_closure=False,
            t=math.nan,
            status=LPStatus.SOLVER_FAILED,
            message=f"HiGHS status {res.status}: {res.message}",
        )
    s = float(res.x[-1])
    return LPTest(force_closure=s > LP_TOLERANCE, t=s / n, status=LPStatus.OK, message="")
