"""Grasp quality: the Ferrari-Canny epsilon in the L1 metric.

The L1 epsilon of a grasp is the radius of the largest ball around the origin of the wrench space
that fits inside the convex hull of all contacts' primitive wrenches (unit edge forces, torques
divided by the torque scale ``rho``): the smallest wrench, in that metric, the grasp can resist
with a unit total contact force. It is positive iff the grasp is force closure.

Unlike implementations that return 0 both for "not force closure" and for "the hull could not be
computed" (Dex-Net's classic pitfall), :class:`Epsilon` carries a :class:`QualityStatus`: a value
of 0.0 with status OK or RANK_DEFICIENT means "not force closure"; QHULL_ERROR means "unknown" and
comes with ``value = nan``.
"""

from __future__ import annotations

import hashlib
import math
import threading
from collections import OrderedDict
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from planner._types import FloatArray, Wrenches
from planner.closure import _incremental_hull as incremental
from planner.closure._incremental_hull import FixedHull
from planner.closure.classic import HullStatus, HullTest, hull_force_closure
from planner.closure.contact_model import ContactModel
from planner.closure.hull import JOGGLE_FIRST, hull_facets
from planner.config import DEFAULT_TOLERANCES, Tolerances
from planner.validation import MAX_COORDINATE, as_rows, checked_physics, unit_normals

__all__ = [
    "Epsilon",
    "QualityStatus",
    "coulomb_wrench_sets",
    "epsilon_fixed_hull",
    "epsilon_of_contacts",
    "epsilon_of_wrenches",
    "ferrari_canny",
    "grasp_epsilons",
]

#: edges of the inscribed and circumscribed linearisations that bound the Coulomb epsilon
#: (at least; more when the request's ``cone_edges`` is larger). A 6D hull's cost grows
#: steeply with its points: on the demo plan (torus1225, 3 fixed fingertips, top 20, hard
#: fingers) the Coulomb plan took 141 ms at 16 edges, 80 at 12, 59 at 10 and 38 at 8 against
#: the linearised plan's 21 ms (median of 5, one process, session 15, load about 2), its best
#: grasp's interval [0.0537, 0.0613] at 16 and [0.0531, 0.0646] at 8 (the lower bound at 8 is
#: the 8-edge polygons' epsilon: inscribed polygons of different edge counts are not nested,
#: so it is not monotone in the edges, 0.0545 at 10)
COULOMB_QUALITY_EDGES = 8


#: How an :class:`Epsilon` was obtained: the status of the hull it was read from (one enum, the
#: same three cases): ``OK``, the hull was computed and ``value`` is the epsilon (0.0 when not
#: force closure); ``RANK_DEFICIENT``, rank < 6, certainly not force closure, ``value`` 0.0;
#: ``QHULL_ERROR``, qhull failed even with joggled input, ``value`` is ``nan``.
QualityStatus = HullStatus

#: fewest candidates per thread in grasp_epsilons' compiled path
_ROWS_PER_THREAD = 4


@dataclass(frozen=True)
class Epsilon:
    """A Ferrari-Canny L1 epsilon.

    Attributes
    ----------
    value : float, dimensionless (units of the normalised wrenches)
        Distance from the origin to the boundary of the primitive wrenches' convex hull when the
        origin is strictly inside (force closure); 0.0 when it is not; ``nan`` when the hull could
        not be computed (status QHULL_ERROR).
    force_closure : bool
        Whether the grasp is force closure (False when QHULL_ERROR: unknown is not a yes).
    status : QualityStatus
        OK, RANK_DEFICIENT or QHULL_ERROR.
    torque_scale : float or None, metres
        The torque scale ``rho`` the wrenches were normalised with; None when the epsilon was
        computed from given wrenches (:func:`epsilon_of_wrenches`).
    message : str
        Human-readable explanation (empty when nothing noteworthy happened).
    """

    value: float
    force_closure: bool
    status: QualityStatus
    torque_scale: float | None
    message: str


def _epsilon_of_hull(test: HullTest, torque_scale: float | None) -> Epsilon:
    if test.status is HullStatus.QHULL_ERROR:
        value = math.nan
    elif test.force_closure:
        value = test.distance
    else:
        value = 0.0
    return Epsilon(
        value=value,
        force_closure=test.force_closure,
        status=test.status,
        torque_scale=torque_scale,
        message=test.message,
    )


def epsilon_of_wrenches(wrenches: Wrenches, tol: Tolerances = DEFAULT_TOLERANCES) -> Epsilon:
    """L1 epsilon of a set of primitive wrenches.

    Parameters
    ----------
    wrenches : (N, 6) float
        Normalised primitive wrenches of every contact and cone edge, one per row.
    tol : Tolerances
        ``tol.rank`` for the rank check and ``tol.strict`` for the force-closure margin.

    Returns
    -------
    Epsilon
        With ``torque_scale = None``.

    Raises
    ------
    InputError
        ``wrenches`` is not an ``(N, 6)`` array of finite numbers.

    Notes
    -----
    One call to :func:`planner.closure.classic.hull_force_closure`: the epsilon is its
    ``distance`` when that exceeds ``tol.strict``.
    """
    return _epsilon_of_hull(hull_force_closure(wrenches, tol), None)


def ferrari_canny(
    points: Any,
    normals: Any,
    *,
    friction: float,
    cone_edges: int,
    center: Any,
    torque_scale: float,
    torsional_friction: float = 0.0,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> Epsilon:
    """Ferrari-Canny L1 epsilon of a grasp of point contacts with linearised Coulomb friction.

    Parameters
    ----------
    points : (n, 3) float, metres
        Contact points in the object frame, ``n >= 2``.
    normals : (n, 3) float
        Outward surface normals at the contacts (normalised here; zero rows are refused).
    friction : float
        Coulomb coefficient mu > 0.
    cone_edges : int
        Number of edges m >= 3 of each linearised friction cone.
    center : (3,) float, metres
        Centre of mass (the torque reference point).
    torque_scale : float, metres
        rho > 0: torques are divided by it. Scaling the object and ``torque_scale`` by the same
        factor leaves the epsilon unchanged.
    torsional_friction : float, metres
        gamma >= 0: soft fingers, each edge with torsions ``+-gamma f_n``
        (:func:`planner.closure.wrenches.primitive_wrenches`); 0: hard fingers.
    tol : Tolerances
        ``tol.rank`` for the rank check and ``tol.strict`` for the force-closure margin.

    Returns
    -------
    Epsilon
        With ``torque_scale`` set to the value used.

    Raises
    ------
    InputError
        An argument is invalid; its ``field`` names it (``"points"``, ``"normals"``,
        ``"friction"``, ``"cone_edges"``, ``"center"``, ``"torque_scale"``).

    Notes
    -----
    The primitive wrenches are :func:`planner.closure.wrenches.primitive_wrenches` (unit edge
    forces, ``(p - c) x f / rho`` torques). The epsilon is invariant under permutations of the
    contacts. It is invariant under rigid motions of the whole grasp only up to the linearisation:
    the cone edges' angular position about each normal follows the fixed tangent convention of
    :mod:`planner.closure.wrenches`, which does not rotate with the grasp. (Exceptions: rotations
    about the x axis when no normal has ``|n . x| >= 0.9``.) The difference shrinks as
    ``cone_edges`` grows.
    """
    pts = as_rows(points, "points", width=3, min_rows=2, max_abs=MAX_COORDINATE)
    nrm = unit_normals(normals, "normals", pts.shape[0])
    contact = checked_physics(friction, cone_edges, center, torque_scale, torsional_friction)
    return epsilon_of_contacts(pts, nrm, contact, tol)


def epsilon_of_contacts(
    points: FloatArray,
    normals: FloatArray,
    contact: ContactModel,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> Epsilon:
    """Trusted: (n, 3) points (metres, n >= 2) and unit normals as :func:`ferrari_canny` checks
    them, and a checked contact model in its frame. The epsilon of :func:`ferrari_canny`."""
    wrenches: FloatArray = contact.wrenches(points, normals).reshape(-1, 6)
    return _epsilon_of_hull(hull_force_closure(wrenches, tol), contact.frame[1])


def coulomb_wrench_sets(
    points: FloatArray,
    normals: FloatArray,
    friction: float,
    cone_edges: int,
    torsional_friction: float,
    center: FloatArray,
    torque_scale: float,
) -> tuple[FloatArray, FloatArray]:
    """Wrench sets whose L1 epsilons bound the epsilon of the true friction law.

    The Coulomb L1 epsilon is that of the wrenches of every unit force (and torsion) each
    contact can apply. ``m = max(cone_edges, COULOMB_QUALITY_EDGES)``.

    * inner (a lower bound): unit forces on the boundary of the Coulomb cone at ``m`` angles
      (the inscribed linearisation); soft fingers: points of the elliptic contact's boundary
      ``||(x / mu, s / gamma')|| = 1`` at ``m`` angles at elevation 0 and ``m / 2`` angles
      (half a step apart) at the elevations +-60 degrees, plus the pure torsions
      ``(0, +-gamma')``, each scaled to a unit force. Every one is a unit-force wrench of the
      law, so their hull lies inside the law's.
    * outer (an upper bound): the circumscribed cone's edges with a unit *normal* component
      (``n_in + mu / cos(pi / m) (cos, sin)``; soft: with torsions ``+-gamma'``, the prism's
      vertices). A unit force of the law has a normal component <= 1, so it lies in the pyramid
      of these points and the origin; when the grasp is force closure the origin is inside
      their hull, so that hull holds every unit-force wrench of the law.

    Returns
    -------
    inner, outer : (n, M, 6) float each
    """
    from planner.closure.coulomb import contact_basis

    m = max(int(cone_edges), COULOMB_QUALITY_EDGES)
    theta = 2.0 * np.pi * np.arange(m) / m
    ring = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    soft = torsional_friction > 0
    gp = torsional_friction / torque_scale
    basis = contact_basis(points, normals, center, torque_scale, soft)  # (n, d, 6)
    if soft:
        # the rings at +-60 degrees have half the points, half a step apart: a 6D hull's cost
        # grows steeply with its points (the demo torus's 4 contacts: 200 points 255 ms, 136
        # points 48 ms), and its epsilon moved by 1e-4 of itself there
        half = max(m // 2, 4)
        tilt = 2.0 * np.pi * (np.arange(half) + 0.5) / half
        tilted = np.stack([np.cos(tilt), np.sin(tilt)], axis=1)
        rows = [np.column_stack([np.ones(m), friction * ring, np.zeros(m)])]
        for elev in (np.pi / 3, -np.pi / 3):
            rows.append(
                np.column_stack(
                    [
                        np.ones(half),
                        friction * np.cos(elev) * tilted,
                        np.full(half, gp * np.sin(elev)),
                    ]
                )
            )
        rows.append(np.array([[1.0, 0.0, 0.0, gp], [1.0, 0.0, 0.0, -gp]]))
        inner_y = np.vstack(rows)  # (M, 4): (f_n, x1, x2, tau')
        mu_out = friction / np.cos(np.pi / m)
        up = np.column_stack([np.ones(m), mu_out * ring, np.full(m, gp)])
        down = np.column_stack([np.ones(m), mu_out * ring, np.full(m, -gp)])
        outer_y = np.vstack([up, down])
    else:
        inner_y = np.column_stack([np.ones(m), friction * ring])
        outer_y = np.column_stack([np.ones(m), friction / np.cos(np.pi / m) * ring])
    unit = 1.0 / np.linalg.norm(inner_y[:, :3], axis=1)
    inner = np.einsum("vd,ndk->nvk", inner_y * unit[:, None], basis)
    outer = np.einsum("vd,ndk->nvk", outer_y, basis)
    return inner, outer


def _hull_epsilon(
    wrenches: FloatArray, nearest: int = 1
) -> tuple[float, FloatArray, npt.NDArray[np.intp]]:
    """Signed distance from the origin to the hull boundary, and the nearest facets.

    Joggled input ("QJ") first: the per-contact edge wrenches lie on planar polygons, so the
    exact hull needs many facet merges and costs about twice as much; joggling moves the value
    by about 1e-11 of the wrench scale. On failure, the exact hull; ``nan`` when both fail.
    Returns the value, the ``(nearest, 6)`` unit normals and the ``(nearest, 6)`` vertex indices
    (rows of ``wrenches``) of the facets nearest the origin, nearest first, padded with zero
    normals and -1 indices.
    """
    normals = np.zeros((nearest, wrenches.shape[1]))
    vertices = np.full((nearest, wrenches.shape[1]), -1, dtype=np.intp)
    run = hull_facets(wrenches, JOGGLE_FIRST)
    if run.result is None:
        return math.nan, normals, vertices
    eq, simplices = run.result
    order = np.argsort(-eq[:, -1], kind="stable")[:nearest]
    normals[: len(order)] = eq[order, :-1]
    vertices[: len(order)] = simplices[order]
    return -float(eq[order[0], -1]), normals, vertices


def grasp_epsilons(
    fixed_wrenches: Wrenches,
    candidate_wrenches: FloatArray,
    threads: int = 1,
    nearest: int = 1,
    *,
    executor: Executor | None = None,
    fixed_hull: FixedHull | None = None,
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.intp]]:
    """L1 epsilon of each grasp "fixed contacts + one candidate".

    Parameters
    ----------
    fixed_wrenches : (N, 6) float
        Primitive wrenches of the fixed contacts.
    candidate_wrenches : (U, m, 6) float
        The m primitive wrenches of each candidate.
    threads : int
        Worker threads (the compiled kernel and qhull release the GIL).
    nearest : int
        Number of facet normals returned per grasp.
    executor : concurrent.futures.Executor, optional
        Runs the work (instead of a pool of ``threads`` made for this call).
    fixed_hull : FixedHull, optional
        :func:`epsilon_fixed_hull` of ``fixed_wrenches`` (a caller that scores many candidates
        against the same fixed contacts keeps it); when not given, the one kept for the last
        16 fixed sets (by their bytes), made here the first time.

    Returns
    -------
    value : (U,) float
        Signed distance from the origin to the boundary of the hull of the ``N + m`` wrenches:
        the epsilon where positive; ``<= 0`` where the grasp is not force closure; ``nan`` where
        qhull failed.
    normals : (U, nearest, 6) float
        Unit outward normals of the facets nearest the origin, nearest first (zero rows where
        qhull failed or the hull has fewer facets): the weakest wrench directions, which also
        bound other candidates' epsilons (see :mod:`planner.pipeline.plan`).
    facets : (U, nearest, 6) int
        Their vertices: rows of the stacked ``(fixed_wrenches, candidate's wrenches)`` (an index
        ``N + j`` is the candidate's wrench ``j``); -1 as padding.

    Notes
    -----
    Each candidate's wrenches are inserted into the fixed wrenches' hull (built once:
    :mod:`planner.closure._incremental_hull`), which is exact to rounding (it agrees with
    qhull's exact hull to about 1e-15 of the wrench scale; the joggled hull qhull needs
    otherwise moves epsilon by about 1e-9). Where the insertion's checks fail (degenerate input)
    or the fixed wrenches span less than 6D, the candidate's hull comes from qhull, joggled.
    """
    cand = np.asarray(candidate_wrenches, dtype=np.float64)
    fixed = np.asarray(fixed_wrenches, dtype=np.float64)
    u = len(cand)
    if fixed_hull is None and u:
        fixed_hull = _recent_fixed_hull(fixed)
    values = np.full(u, np.nan)
    normals = np.zeros((u, nearest, 6))
    facets = np.full((u, nearest, 6), -1, dtype=np.intp)
    todo = np.arange(u)
    if u and fixed_hull is not None and fixed_hull.status == incremental.OK:
        # a thread per _ROWS_PER_THREAD candidates at least (a hull takes about 0.25 ms:
        # handing fewer to a thread costs more than it saves)
        parts = np.array_split(np.arange(u), max(1, min(threads, u // _ROWS_PER_THREAD)))

        def inserted(rows: npt.NDArray[np.intp]) -> tuple[Any, ...]:
            return incremental.insert_candidates(fixed_hull, fixed, cand[rows], nearest)

        if executor is not None and len(parts) > 1:
            done = list(executor.map(inserted, parts))
        else:
            done = [inserted(rows) for rows in parts]
        for rows, (_st, v, nrm, fac) in zip(parts, done, strict=True):
            values[rows], normals[rows], facets[rows] = v, nrm, fac
        status = np.concatenate([d[0] for d in done])
        todo = np.flatnonzero(status != incremental.OK)
    if len(todo):
        v, nrm, fac = _qhull_epsilons(fixed, cand[todo], threads, nearest, executor)
        values[todo], normals[todo], facets[todo] = v, nrm, fac
    return values, normals, facets


def epsilon_fixed_hull(fixed_wrenches: Wrenches) -> FixedHull:
    """The hull of the ``(N, 6)`` fixed wrenches that :func:`grasp_epsilons` inserts each
    candidate into (status RANK_DEFICIENT when they span less than 6D: qhull then)."""
    return incremental.fixed_hull(np.asarray(fixed_wrenches, dtype=np.float64))


_RECENT: OrderedDict[bytes, FixedHull] = OrderedDict()
_RECENT_LOCK = threading.Lock()
#: fixed hulls kept for callers that pass none (whole-grasp synthesis scores one fixed set's
#: completions over many calls)
_RECENT_SIZE = 16


def _recent_fixed_hull(fixed: FloatArray) -> FixedHull:
    """:func:`epsilon_fixed_hull`, kept for the last ``_RECENT_SIZE`` fixed sets (by bytes)."""
    arr = np.ascontiguousarray(fixed, dtype=np.float64)
    key = hashlib.blake2b(arr.tobytes(), digest_size=20)
    key.update(repr(arr.shape).encode())
    digest = key.digest()
    with _RECENT_LOCK:
        hit = _RECENT.get(digest)
        if hit is not None:
            _RECENT.move_to_end(digest)
            return hit
    hull = epsilon_fixed_hull(arr)
    with _RECENT_LOCK:
        _RECENT[digest] = hull
        while len(_RECENT) > _RECENT_SIZE:
            _RECENT.popitem(last=False)
    return hull


def _qhull_epsilons(
    fixed_wrenches: Wrenches,
    candidate_wrenches: FloatArray,
    threads: int,
    nearest: int,
    executor: Executor | None,
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.intp]]:
    """:func:`grasp_epsilons` with one joggled qhull hull per candidate."""
    sets = [np.vstack([fixed_wrenches, c]) for c in candidate_wrenches]

    def one(w: FloatArray) -> tuple[float, FloatArray, npt.NDArray[np.intp]]:
        return _hull_epsilon(w, nearest)

    if executor is not None:
        out = list(executor.map(one, sets))
    elif threads > 1 and len(sets) > 1:
        with ThreadPoolExecutor(max_workers=threads) as pool:
            out = list(pool.map(one, sets))
    else:
        out = [one(w) for w in sets]
    values = np.array([v for v, _, _ in out], dtype=np.float64).reshape(len(sets))
    normals = np.array([u for _, u, _ in out], dtype=np.float64).reshape(len(sets), nearest, 6)
    facets = np.array([f for _, _, f in out], dtype=np.intp).reshape(len(sets), nearest, 6)
    return values, normals, facets
