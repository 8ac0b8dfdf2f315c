"""The exact n-th finger test for linearised soft fingers: a prism instead of a polygon.

A soft finger (torsional friction ``gamma``, metres) linearised as in
:mod:`planner.closure.wrenches` pushes, per unit normal force, with the wrenches

    g(y) = E0 + x1 E1 + x2 E2 + s E3,   y = (x1, x2, s) in P = Q x [-gamma', gamma'],

``Q`` the friction polygon (:func:`planner.closure.exact.polygon_vertices`), ``E0..E2`` the wrenches
of the unit forces ``n_in, t1, t2`` and ``E3 = (0, n_in)`` the unit normalised torsion,
``gamma' = gamma / rho``. As for the polygon (:mod:`planner.closure.exact`), the candidate
completes force closure iff ``max_{y in P} min_f h_f(y) > 0`` with ``h_f(y) = a_f . g(y)``
affine over the fixed cone's facets ``a_f``. The rules, with the same tolerances:

1. accept when the centre or one of the ``2 m`` vertices of ``P`` has ``min_f h_f > tol``;
   reject when one facet has ``h_f <= tol`` at every vertex (hence on all of ``P``);
2. the rest: the linear program ``max t : h_f(y) >= t, y in P``; feasible iff its
   optimum exceeds ``2 tol`` and ``min_f h_f`` at the optimal point, recomputed, exceeds ``tol``
   (the point is then the witness). A solver failure is a :class:`planner.errors.SolverError`.

Two paths, the same rules: the compiled kernel (:mod:`planner.closure._prism_kernels`: one loop
per candidate, the program by a four-variable simplex over the facets not already satisfied on
all of ``P``, HiGHS for a program it does not finish) and vectorised numpy passes with every
program in HiGHS (the reference the tests compare the kernel with).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog, nnls

from planner._types import FloatArray, IntArray, Normals, Points
from planner.closure import _prism_kernels
from planner.closure.bases import BasisSet, make_bases
from planner.closure.cone import FixedCone
from planner.closure.coulomb import contact_basis
from planner.closure.exact import (
    CLIP_ACCEPT,
    CLIP_REJECT,
    FACET_REJECT,
    VERTEX_ACCEPT,
    ExactOutcome,
    Kernel,
    polygon_vertices,
    section_basis_wrenches,
)
from planner.closure.wrenches import cone_angles
from planner.config import DEFAULT_TOLERANCES, Tolerances
from planner.errors import SolverError

_CHUNK_FLOATS = 4_000_000
#: undecided candidates per block-diagonal LP
_LP_BATCH = 128
#: simplex pivots allowed per candidate's program in the compiled kernel (then HiGHS)
_MAX_PIVOTS = 200


def prism_vertices(friction: float, cone_edges: int, gamma: float) -> FloatArray:
    """(2 m, 3) float: the vertices ``(x1, x2, s)`` of ``P``, ``s = +gamma'`` ones first."""
    verts = polygon_vertices(friction, cone_edges)
    up = np.hstack([verts, np.full((cone_edges, 1), gamma)])
    down = np.hstack([verts, np.full((cone_edges, 1), -gamma)])
    return np.vstack([up, down])


def _polygon_halfplanes(cone_edges: int) -> tuple[FloatArray, float]:
    """Outward unit normals (m, 2) of ``Q1``'s edges and their distance from the centre
    (``Q1`` the polygon for friction 1): ``x in mu Q1 <=> dirs @ x <= mu * dist``."""
    phi = cone_angles(cone_edges) + np.pi / cone_edges
    return np.stack([np.cos(phi), np.sin(phi)], axis=1), float(np.cos(np.pi / cone_edges))


def prism_exact_test(
    cone: FixedCone,
    points: Points,
    normals: Normals,
    friction: float,
    cone_edges: int,
    gamma: float,
    center: FloatArray,
    torque_scale: float,
    tol: Tolerances = DEFAULT_TOLERANCES,
    kernel: Kernel = "auto",
    reuse_witness: bool = True,
) -> ExactOutcome:
    """Decide every candidate on its prism (module docstring).

    Parameters
    ----------
    cone : FixedCone
        The fixed contacts' cone; not the full space.
    points : (V, 3) float, metres
    normals : (V, 3) float, outward unit normals
    friction, cone_edges
    gamma : float
        ``gamma' = gamma / rho`` (normalised torsion per unit normal force).
    center : (3,) float, metres
    torque_scale : float, metres
    kernel : "auto", "compiled" or "numpy"
        The compiled kernel (``"auto"``) or the numpy passes with HiGHS: the same rules.
    reuse_witness : bool
        Compiled kernel: try the last accepted candidate's witness first on each candidate
        (:func:`planner.closure._prism_kernels._prism_scan`'s ``reuse``): the same verdicts,
        some accepted there (``VERTEX_ACCEPT``, that witness's margin) that the vertex rules or
        the program would have accepted at a deeper point. False: the numpy path's codes and
        margins exactly.

    Returns
    -------
    ExactOutcome
        With ``witness`` of shape (V, 3): ``(x1, x2, s)``.
    """
    if kernel != "numpy":
        return _prism_test_compiled(
            cone, points, normals, friction, cone_edges, gamma, center, torque_scale, tol,
            reuse_witness,
        )  # fmt: skip
    n_cand = len(points)
    feasible = np.zeros(n_cand, dtype=bool)
    margin = np.zeros(n_cand)
    witness = np.zeros((n_cand, 3))
    decided = np.zeros(n_cand, dtype=np.int8)
    if n_cand == 0:
        return ExactOutcome(feasible, margin, witness, decided)
    facets = cone.facets
    verts = prism_vertices(friction, cone_edges, gamma)
    samples = np.vstack([np.zeros((1, 3)), verts])
    affine = np.hstack([np.ones((len(samples), 1)), samples])  # (1 + 2m, 4)
    basis = contact_basis(points, normals, center, torque_scale, soft=True)  # (V, 4, 6)
    chunk = max(1, _CHUNK_FLOATS // (len(facets) * len(samples)))
    dirs, dist = _polygon_halfplanes(cone_edges)
    for start in range(0, n_cand, chunk):
        idx = np.arange(start, min(start + chunk, n_cand))
        h = basis[idx] @ facets.T  # (c, 4, F)
        vals = affine @ h  # (c, 1 + 2m, F)
        worst = vals.min(axis=2)
        best = worst.argmax(axis=1)
        best_val = worst[np.arange(len(idx)), best]
        accept = best_val > tol.strict
        reject = ~accept & (vals[:, 1:, :].max(axis=1) <= tol.strict).any(axis=1)
        feasible[idx[accept]] = True
        witness[idx[accept]] = samples[best[accept]]
        margin[idx[accept]] = best_val[accept]
        decided[idx[accept]] = VERTEX_ACCEPT
        decided[idx[reject]] = FACET_REJECT
        amb = np.flatnonzero(~accept & ~reject)
        for start_lp in range(0, len(amb), _LP_BATCH):
            part = amb[start_lp : start_lp + _LP_BATCH]
            t_opt, y = _prism_lps(h[part], dirs, friction * dist, gamma)
            hv = h[part]
            value = (hv[:, 0, :] + np.einsum("ck,ckf->cf", y, hv[:, 1:, :])).min(axis=1)
            ok = (t_opt > 2.0 * tol.strict) & (value > tol.strict)
            rows = idx[part]
            feasible[rows[ok]] = True
            witness[rows[ok]] = y[ok]
            margin[rows[ok]] = value[ok]
            decided[rows] = np.where(ok, CLIP_ACCEPT, CLIP_REJECT)
    return ExactOutcome(feasible, margin, witness, decided)


def soft_basis(
    points: Points, normals: Normals, center: FloatArray, torque_scale: float
) -> FloatArray:
    """(V, 4, 6) float: :func:`planner.closure.coulomb.contact_basis` (soft), from the
    compiled section wrenches: ``E0..E2`` and the torsion ``E3 = (0, n_in)``, ``n_in`` being
    ``E0``'s force."""
    b3 = section_basis_wrenches(points, normals, center, torque_scale)
    basis = np.zeros((len(b3), 4, 6))
    basis[:, :3] = b3
    basis[:, 3, 3:] = b3[:, 0, :3]
    return basis


def _prism_test_compiled(
    cone: FixedCone,
    points: Points,
    normals: Normals,
    friction: float,
    cone_edges: int,
    gamma: float,
    center: FloatArray,
    torque_scale: float,
    tol: Tolerances,
    reuse_witness: bool = True,
) -> ExactOutcome:
    """:func:`prism_exact_test` by :func:`planner.closure._prism_kernels.prism_scan`; the
    programs it leaves go to HiGHS (:func:`_prism_lps`)."""
    n_cand = len(points)
    feasible = np.zeros(n_cand, dtype=np.bool_)
    margin = np.zeros(n_cand)
    witness = np.zeros((n_cand, 3))
    decided = np.zeros(n_cand, dtype=np.int8)
    if n_cand == 0:
        return ExactOutcome(feasible, margin, witness, decided)
    fallback = np.zeros(n_cand, dtype=np.bool_)
    basis = soft_basis(points, normals, center, torque_scale)
    facets_t = np.ascontiguousarray(cone.facets.T, dtype=np.float64)
    dirs, dist = _polygon_halfplanes(cone_edges)
    _prism_kernels.prism_scan(
        np.ascontiguousarray(basis, dtype=np.float64),
        facets_t,
        np.arange(facets_t.shape[1], dtype=np.int64),
        np.ascontiguousarray(polygon_vertices(friction, cone_edges)),
        float(gamma),
        np.ascontiguousarray(dirs),
        float(friction * dist),
        float(tol.strict),
        2.0 * float(tol.strict),
        _MAX_PIVOTS,
        bool(reuse_witness),
        feasible,
        margin,
        witness,
        decided,
        fallback,
    )
    rest = np.flatnonzero(fallback)
    for start in range(0, len(rest), _LP_BATCH):
        part = rest[start : start + _LP_BATCH]
        h = basis[part] @ cone.facets.T  # (c, 4, F)
        t_opt, y = _prism_lps(h, dirs, friction * dist, gamma)
        value = (h[:, 0, :] + np.einsum("ck,ckf->cf", y, h[:, 1:, :])).min(axis=1)
        ok = (t_opt > 2.0 * tol.strict) & (value > tol.strict)
        feasible[part[ok]] = True
        witness[part[ok]] = y[ok]
        margin[part[ok]] = value[ok]
        decided[part] = np.where(ok, CLIP_ACCEPT, CLIP_REJECT)
    return ExactOutcome(feasible, margin, witness, decided)


def _prism_lps(
    h: FloatArray, dirs: FloatArray, radius: float, gamma: float
) -> tuple[FloatArray, FloatArray]:
    """``max t : h_f(y) >= t, dirs @ x <= radius, |s| <= gamma`` for c candidates at once.

    Parameters
    ----------
    h : (c, 4, F) float
        ``h_f(y) = h[0] + y . h[1:]`` per candidate.

    Returns
    -------
    t : (c,) float
    y : (c, 3) float
        Optima and optimal points. The candidates' programs are independent, so they are solved
        as one block-diagonal LP (one HiGHS call: its per-call overhead exceeds a small LP's
        solve): the optimum of the sum is every block's optimum. (Cutting planes, starting
        from the facets lowest on the prism's vertices, took more rounds than they saved.)
    """
    every = list(range(h.shape[2]))
    return _block_lp(h, [every] * len(h), dirs, radius, gamma)


def _block_lp(
    h: FloatArray, active: list[list[int]], dirs: FloatArray, radius: float, gamma: float
) -> tuple[FloatArray, FloatArray]:
    """One block-diagonal HiGHS LP over each candidate's ``active`` facets (see
    :func:`_prism_lps`); optima (c,) and points (c, 3)."""
    c = len(h)
    n_dir = len(dirs)
    blocks, rhs = [], []
    for k in range(c):
        hk = h[k][:, active[k]]  # (4, a)
        blocks.append(
            np.vstack(
                [
                    np.column_stack([-hk[1:].T, np.ones(hk.shape[1])]),
                    np.column_stack([dirs, np.zeros((n_dir, 2))]),
                ]
            )
        )
        rhs.append(np.concatenate([hk[0], np.full(n_dir, radius)]))
    a_ub = sp.block_diag(blocks, format="csc")
    cost = np.tile([0.0, 0.0, 0.0, -1.0], c)
    bounds = [(None, None), (None, None), (-gamma, gamma), (None, None)] * c
    res = linprog(cost, A_ub=a_ub, b_ub=np.concatenate(rhs), bounds=bounds, method="highs")
    if res.status != 0 or res.x is None:
        raise SolverError(f"HiGHS: the prism program ended with status {res.status}")
    x = res.x.reshape(c, 4)
    return x[:, 3].copy(), x[:, :3].copy()


def prism_min_friction(
    cone: FixedCone,
    points: Points,
    normals: Normals,
    friction: float,
    cone_edges: int,
    gamma: float,
    center: FloatArray,
    torque_scale: float,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> FloatArray:
    """(V,) float: the least friction of each candidate's polygon (its torsion interval and the
    fixed contacts unchanged) at which it completes force closure, in ``[0, friction]``: one LP
    ``min z : dirs @ x <= z dist, |s| <= gamma', h_f(y) >= 2 tol``; ``nan`` where infeasible at
    ``friction``; 0 everywhere when ``C = R^6``."""
    n_cand = len(points)
    if cone.full_space:
        return np.zeros(n_cand)
    out = np.full(n_cand, np.nan)
    dirs, dist = _polygon_halfplanes(cone_edges)
    basis = contact_basis(points, normals, center, torque_scale, soft=True)
    level = 2.0 * tol.strict
    for i in range(n_cand):
        hf = basis[i] @ cone.facets.T  # (4, F)
        a_ub = np.vstack(
            [
                np.column_stack([-hf[1:].T, np.zeros(hf.shape[1])]),
                np.column_stack([dirs, np.zeros(len(dirs)), np.full(len(dirs), -dist)]),
            ]
        )
        b_ub = np.concatenate([hf[0] - level, np.zeros(len(dirs))])
        res = linprog(
            np.array([0.0, 0.0, 0.0, 1.0]),
            A_ub=a_ub,
            b_ub=b_ub,
            bounds=[(None, None), (None, None), (-gamma, gamma), (0.0, friction)],
            method="highs",
        )
        if res.status == 2:  # infeasible: not force closure at ``friction``
            continue
        if res.status != 0 or res.x is None:
            raise SolverError(f"HiGHS: the prism min-friction program ended with {res.status}")
        out[i] = float(np.clip(res.x[3], 0.0, friction))
    return out


#: how far toward a random point of the prism a soft witness may move (largest first)
_MIX_STEPS = (0.5, 0.25, 0.1, 0.03, 0.01)
#: fixed wrenches tried as the seventh of a spanning cover (:func:`spanning_cover`)
_COVER_TRIES = 3
#: the least-squares residual of a spanning cover, relative to the wrench, that counts as 0
_COVER_RESIDUAL = 1e-10


def prism_random_witnesses(
    cone: FixedCone,
    points: Points,
    normals: Normals,
    wrenches: FloatArray,
    friction: float,
    cone_edges: int,
    gamma: float,
    center: FloatArray,
    torque_scale: float,
    rng: np.random.Generator,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> FloatArray:
    """(U, 6) float: a random witness wrench for each of U feasible soft candidates, off the
    walls between simplicial cones on which ``wrenches`` (U, 6) (their witnesses) may lie.

    A random point ``u`` of each prism (Dirichlet weights on its ``2 m`` vertices) gives the
    wrench ``g(u)``. When ``C = R^6`` that is the witness; otherwise the witness moves toward it,
    ``(1 - lam) w + lam g(u)``, by the largest ``lam`` of ``_MIX_STEPS`` that keeps ``-g``
    strictly inside ``C`` (depth ``> tol.strict``); ``w`` itself where none does (``gamma`` is
    ``gamma'``; points (U, 3) metres, unit normals, centre (3,) and torque scale metres)."""
    basis = soft_basis(points, normals, center, torque_scale)
    verts = prism_vertices(friction, cone_edges, gamma)
    weight = -np.log(rng.random((len(points), len(verts))) + 1e-300)
    u = (weight / weight.sum(axis=1, keepdims=True)) @ verts  # (U, 3)
    g_rand = basis[:, 0] + np.einsum("uk,uki->ui", u, basis[:, 1:])
    if cone.full_space:
        return g_rand
    out = wrenches.copy()
    todo = np.ones(len(points), dtype=bool)
    for lam in _MIX_STEPS:
        mixed = (1.0 - lam) * wrenches + lam * g_rand
        ok = todo & (cone.depth(-mixed) > tol.strict)
        out[ok] = mixed[ok]
        todo &= ~ok
    return out


def covering_bases(
    flat: FloatArray, pool: BasisSet, tol: Tolerances = DEFAULT_TOLERANCES
) -> BasisSet | None:
    """Seven bases whose cones cover ``R^6``, from fixed wrenches ``flat`` (N, 6) whose cone is
    the whole space; None when ``pool`` offers none.

    A basis ``B`` of ``pool`` and a wrench ``w`` of ``flat`` with ``B^-1 w < 0`` (every
    coefficient negative) positively span ``R^6`` (``w + sum_i |beta_i| b_i = 0``): any ``x``
    is ``sum_i a_i t_i`` over those seven ``t_i``, and adding a multiple of the dependency
    makes one coefficient 0 and keeps the others ``>= 0``, so the seven cones "drop one ``t_i``"
    cover the space. Certificates of soft fingers whose fixed contacts are already force
    closure use them first (their ``2 m`` wrenches per contact make a triangulation costly);
    ``w`` is the one with the most negative largest coefficient over the pool."""
    if len(pool) == 0:
        return None
    coef = pool.inverse @ flat.T  # (nb, 6, N)
    worst = coef.max(axis=1)  # (nb, N)
    b, j = np.unravel_index(int(np.argmin(worst)), worst.shape)
    if not worst[b, j] < -tol.strict:
        return None
    return _drop_one_bases(flat, np.append(pool.indices[b], j), tol)


def _drop_one_bases(flat: FloatArray, seven: IntArray, tol: Tolerances) -> BasisSet | None:
    """The seven bases "drop one of ``seven``" (7,) int (rows of ``flat`` (N, 6)), each
    basis's indices sorted, basis ``i`` without ``seven[i]``; None unless all seven are bases
    (within the pools' condition bound)."""
    subsets = np.sort(np.array([np.delete(seven, i) for i in range(7)]), axis=1)
    bases = make_bases(flat, subsets, tol)
    return bases if len(bases) == 7 else None


def _minus_in_cone(flat: FloatArray, j: int) -> tuple[FloatArray, bool] | None:
    """Nonnegative least squares ``min |W' a + w_j|, a >= 0`` over the wrenches ``W'`` of
    ``flat`` (N, 6) other than ``w_j``: ``a`` (N - 1,) and whether the residual is 0 (relative
    to ``w_j``: ``-w_j`` is in the cone of the others); None when the solver fails."""
    others = np.arange(len(flat)) != j
    try:
        a, residual = nnls(flat[others].T, -flat[j])
    except (RuntimeError, ValueError):
        return None
    return a, not residual > _COVER_RESIDUAL * float(np.linalg.norm(flat[j]))


def not_spanning(flat: FloatArray, j: int = 0) -> bool:
    """True when one non-negative least-squares solve proves that the fixed wrenches ``flat``
    (N, 6) do not positively span ``R^6``: ``-w_j`` is not in the cone of the others (if
    ``cone(W) = R^6``, ``-w_j = W' a + b w_j`` gives ``-(1 + b) w_j = W' a``); False when it
    is (then unknown). About 40 us for 48 wrenches."""
    tried = _minus_in_cone(flat, j)
    return tried is not None and not tried[1]


def spanning_cover(flat: FloatArray, tol: Tolerances = DEFAULT_TOLERANCES) -> BasisSet | None:
    """Seven bases whose cones cover ``R^6`` (as :func:`covering_bases`), found without the
    fixed cone's hull or a basis pool: a proof that ``cone(flat) = R^6`` (fixed wrenches
    ``flat`` (N, 6)), or None when the tries find none (the cone may still be ``R^6``: the
    caller then builds the hull). When ``cone(W) = R^6``, ``-w_j`` is in it, so in the cone
    of the other wrenches (``-w_j = W' a + b w_j`` gives ``-(1 + b) w_j = W' a``): a first try
    whose residual is not 0 ends the search.

    For a few wrenches ``w_j`` (spread over ``flat``), nonnegative least squares
    ``min |W' a + w_j|, a >= 0`` over the other wrenches ``W'``: the active-set solution has
    linearly independent columns, so a zero residual with exactly six of them is a basis
    ``B`` with ``B^-1 w_j = -a < 0``, which with ``w_j`` positively spans ``R^6``. Of the tries,
    the one with the largest smallest ``a`` is kept (:func:`covering_bases`' choice, the most
    negative largest coefficient); the proof is then rechecked on ``B``'s inverse (every
    coefficient of ``B^-1 w_j`` below ``-tol.strict``, the seven bases within the pools'
    condition bound; else the next try). About 35 us a try, where the hull of soft fingers'
    ``2 m`` wrenches per contact takes 1-2 ms."""
    n = len(flat)
    found: list[tuple[float, IntArray, int]] = []
    for j in np.unique(np.linspace(0, n - 1, min(_COVER_TRIES, n)).astype(np.intp)):
        tried = _minus_in_cone(flat, int(j))
        if tried is None:
            continue
        a, in_cone = tried
        if not in_cone:
            return None  # -w_j is not in cone(W'), so cone(W) is not R^6 (not_spanning)
        support = np.flatnonzero(np.arange(n) != j)[a > 0]
        if len(support) == 6:
            found.append((-float(a[a > 0].min()), support, int(j)))
    for _, support, j in sorted(found, key=lambda item: item[0]):
        seven = np.sort(np.append(support, j))
        bases = _drop_one_bases(flat, seven, tol)
        drop_j = int(np.searchsorted(seven, j))  # the subset without j is the support
        if bases is not None and float((bases.inverse[drop_j] @ flat[j]).max()) < -tol.strict:
            return bases
    return None
