"""The exact, complete n-th finger test for linearised friction cones.

Let ``C = cone(W)`` be the cone of the fixed primitive wrenches, full-dimensional (rank 6) and
not the whole space, with unit outward facet normals ``a_f`` (:mod:`planner.closure.cone`).

**Claim.** A candidate whose linearised cone generates the wrenches ``G`` completes force closure
iff some ``g`` in ``cone(G)`` has ``-g`` in ``int(C)``.
*If*: every nonzero ``y`` of the dual ``C*`` has ``y . (-g) > 0``, so ``y . g < 0`` and ``y`` does
not separate; hence ``cone(W u G)`` has a trivial dual and is ``R^6``.
*Only if*: a positively spanning set has a strictly positive combination summing to zero,
``sum a_i w_i + sum b_j g_j = 0``; ``g = sum b_j g_j`` then has ``-g = sum a_i w_i`` with every
``a_i > 0``, a point of ``relint(C) = int(C)``.

**Reduction to a plane.** The forces of the candidate's cone with unit normal component are
``f(x) = n_in + x1 t1 + x2 t2`` for ``x`` in the regular m-gon ``Q`` with vertices
``mu (cos 2 pi j / m, sin 2 pi j / m)``, and the wrench ``g(x)`` is linear in ``f``. So
``h_f(x) = a_f . g(x)`` is affine in ``x`` and the candidate is feasible iff
``max_{x in Q} min_f h_f(x) > 0``. That maximum is the *margin*: the largest distance from
``-g(x)`` to the boundary of ``C`` (for a point inside a convex polyhedron the distance to the
boundary is the distance to the nearest facet hyperplane), in normalised wrench units, over the
wrenches the finger can push with a unit normal force.

**Algorithm, vectorised over candidates.**

1. Values at the m vertices of ``Q`` and at its centre (the normal wrench). If one of them has
   ``min_f h_f > tol``: feasible (witness found). If some facet has ``h_f <= tol`` at every vertex
   (hence on all of ``Q``, ``h_f`` being affine): infeasible.
2. The rest: clip ``Q`` by the half-planes ``h_f(x) >= 2 tol`` of the facets not already satisfied
   on all of ``Q`` (Sutherland-Hodgman on padded arrays, most-cutting facet first, candidates
   dropped as soon as their polygon is empty). A non-empty result is a convex polygon on which every
   ``h_f >= 2 tol``; its vertex centroid is the witness (``min_f h_f`` is concave, so the centroid
   keeps the bound). Empty: infeasible.

The factor 2 in step 2 makes "feasible" mean a witness with ``min_f h_f >= 2 tol`` there, which
settles boundary cases (flat faces, symmetric contacts: ``h_f`` exactly 0 in exact arithmetic,
``1e-16`` in floating point) as not force closure, the same way the hull test does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from planner._types import BoolArray, FloatArray, IntArray, Normals, Points
from planner.closure import (
    _basis_kernels,
    _cone_hull,
    _conic_kernels,
    _frame_kernels,
    _incremental_hull,
    _kernels,
    _prism_kernels,
    _soft_conic_kernels,
)
from planner.closure.cone import FixedCone
from planner.closure.wrenches import cone_angles, contact_frames, wrenches_of_forces
from planner.config import DEFAULT_TOLERANCES, Tolerances

_CHUNK_FLOATS = 4_000_000
#: reject screening (see :func:`_rejecting_facets`): used from this many candidates, with at
#: most this many facets found on a sample of this size
_SCREEN_MIN_CANDIDATES = 2000
_SCREEN_FACETS = 16
_SCREEN_SAMPLE = 512

Kernel = Literal["auto", "compiled", "numpy"]

#: values of ``ExactOutcome.decided_by``: the :class:`DecidedBy` codes of the exact test
VERTEX_ACCEPT, CLIP_ACCEPT, FACET_REJECT, CLIP_REJECT = _kernels.DECISIONS


@dataclass(frozen=True)
class ExactOutcome:
    """Per-candidate result of the exact test.

    Attributes
    ----------
    feasible : (V,) bool
    margin : (V,) float
        ``min_f h_f`` at the witness: the distance from ``-g(witness)`` to the boundary of ``C``
        where feasible (> 0); where infeasible, the best value over the vertices and centre of
        ``Q``, clipped to at most 0.
    witness : (V, 2) float
        Section coordinates of the witness force ``n_in + x1 t1 + x2 t2`` (0 where infeasible).
    decided_by : (V,) int8
        ``VERTEX_ACCEPT``, ``CLIP_ACCEPT``, ``FACET_REJECT`` or ``CLIP_REJECT``.
    """

    feasible: BoolArray
    margin: FloatArray
    witness: FloatArray
    decided_by: np.ndarray


def warm_up() -> None:
    """Compile the exact test's kernels now (or load them from numba's cache), once per process.

    The first exact query in a process otherwise pays for it (about 2-3 s to compile, 0.3 s to
    load from the cache). The service calls this in its planning pool's fork server, so the
    workers inherit the compiled code and no request waits for the JIT.
    """
    _kernels.warm_up()
    _incremental_hull.warm_up()
    _cone_hull.warm_up()
    _basis_kernels.warm_up()
    _frame_kernels.warm_up()
    _conic_kernels.warm_up()
    _prism_kernels.warm_up()
    _soft_conic_kernels.warm_up()


def section_basis_wrenches(
    points: Points, normals: Normals, center: FloatArray, torque_scale: float
) -> FloatArray:
    """(V, 3, 6) float: the wrenches of the unit forces ``n_in``, ``t1``, ``t2`` at each point.

    The wrench of ``f(x) = n_in + x1 t1 + x2 t2`` is ``E[0] + x1 E[1] + x2 E[2]``. Compiled
    once the kernels are warm (:mod:`planner.closure._frame_kernels`: the same bits).
    """
    if _frame_kernels.ready():
        fast = _frame_kernels.section_wrenches(points, normals, center, torque_scale)
        if fast is not None:
            return fast
    n_in, t1, t2 = contact_frames(normals)
    forces = np.stack([n_in, t1, t2], axis=1)
    return wrenches_of_forces(points, forces, center, torque_scale)


def polygon_vertices(friction: float, cone_edges: int) -> FloatArray:
    """(m, 2) float: vertices of the friction polygon ``Q`` in section coordinates, in order."""
    theta = cone_angles(cone_edges)
    return friction * np.stack([np.cos(theta), np.sin(theta)], axis=1)


def clip_polygons(coef: FloatArray, verts: FloatArray, level: float) -> tuple[FloatArray, IntArray]:
    """Clip the polygon ``verts`` by ``coef[:, r, 0] + coef[:, r, 1:] . x >= level`` for every r.

    Most-violated cut first: each round, every candidate is clipped by the row its current polygon
    violates most (at a vertex); a candidate whose polygon satisfies every row is final (the
    polygon is convex and the rows affine, so checking its vertices is enough). A row is used at
    most once, so there are at most R rounds; typically a handful.

    Parameters
    ----------
    coef : (c, R, 3) float
        Affine functions per candidate (padding rows must hold everywhere, e.g. ``(1, 0, 0)``).
    verts : (m, 2) float
        The starting convex polygon, counter-clockwise, shared by all candidates.

    Returns
    -------
    poly : (c, P, 2) float
        Vertices of each clipped polygon, counter-clockwise, padded (``P`` is the largest count).
    count : (c,) int
        Number of vertices of each; 0 where the polygon is empty.
    """
    n_cand, n_rows = coef.shape[:2]
    pieces: list[tuple[IntArray, FloatArray, IntArray]] = []
    alive = np.arange(n_cand)
    poly = np.broadcast_to(verts, (n_cand, *verts.shape)).copy()
    count = np.full(n_cand, len(verts))
    used = np.zeros((n_cand, n_rows), dtype=bool)
    rows_t = np.ascontiguousarray(coef.transpose(0, 2, 1))  # (c, 3, R)
    for _ in range(n_rows):
        if len(alive) == 0:
            break
        width = poly.shape[1]
        slot = np.arange(width)
        valid = slot[None, :] < count[:, None]
        lifted = np.concatenate([np.ones((len(alive), width, 1)), poly], axis=2)
        every = lifted @ rows_t[alive]  # (a, W, R): every row at every vertex
        every[~valid] = np.inf
        worst_row = every.min(axis=1)  # (a, R)
        worst_row[used[alive]] = np.inf
        r = worst_row.argmin(axis=1)
        done = worst_row[np.arange(len(alive)), r] >= level
        if done.any():
            pieces.append((alive[done], poly[done], count[done]))
            keep_rows = ~done
            alive, poly, count, r = (
                alive[keep_rows],
                poly[keep_rows],
                count[keep_rows],
                r[keep_rows],
            )
            every, valid = every[keep_rows], valid[keep_rows]
            if len(alive) == 0:
                break
        used[alive, r] = True
        s = np.take_along_axis(every, r[:, None, None], axis=2)[:, :, 0] - level
        s[~valid] = 0.0
        nxt = np.where(slot[None, :] + 1 < count[:, None], slot[None, :] + 1, 0)
        s_next = np.take_along_axis(s, nxt, axis=1)
        p_next = np.take_along_axis(poly, nxt[..., None], axis=1)
        inside = s >= 0.0
        keep = valid & inside
        cross = valid & (inside != (s_next >= 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(cross, s / (s - s_next), 0.0)
        cut = poly + t[..., None] * (p_next - poly)
        out = np.stack([poly, cut], axis=2).reshape(len(alive), 2 * width, 2)
        mask = np.stack([keep, cross], axis=2).reshape(len(alive), 2 * width)
        order = np.argsort(~mask, axis=1, kind="stable")
        count = mask.sum(axis=1)
        width = max(int(count.max()), 1)
        poly = np.take_along_axis(out, order[:, :width, None], axis=1)
        empty = count == 0
        if empty.any():
            alive, poly, count = alive[~empty], poly[~empty], count[~empty]
    if len(alive):
        pieces.append((alive, poly, count))
    width = max([p.shape[1] for _, p, _ in pieces], default=1)
    poly_out = np.zeros((n_cand, width, 2))
    count_out = np.zeros(n_cand, dtype=np.intp)
    for rows, p, k in pieces:
        poly_out[rows, : p.shape[1]] = p
        count_out[rows] = k
    return poly_out, count_out


def _clip(
    coef: FloatArray, verts: FloatArray, level: float, rng: np.random.Generator | None = None
) -> tuple[BoolArray, FloatArray]:
    """:func:`clip_polygons`, reduced to (nonempty (c,) bool, witness (c, 2) float): the vertex
    centroid of each non-empty polygon (with ``rng``: a random convex combination of its
    vertices, Dirichlet weights); 0 where empty."""
    poly, count = clip_polygons(coef, verts, level)
    nonempty = count > 0
    slot = np.arange(poly.shape[1])
    weight = (slot[None, :] < count[:, None]).astype(float)
    if rng is not None:
        weight *= -np.log(rng.random(weight.shape) + 1e-300)
    total = weight.sum(axis=1, keepdims=True)
    weight = np.divide(weight, total, out=np.zeros_like(weight), where=total > 0)
    return nonempty, np.einsum("cv,cvk->ck", weight, poly)


def _rejecting_facets(
    basis: FloatArray, facets: FloatArray, affine: FloatArray, tol: Tolerances
) -> IntArray:
    """Up to ``_SCREEN_FACETS`` facets that alone reject most of an evenly spaced sample of the
    candidates (greedy set cover); empty when they would reject too few to pay off."""
    n = len(basis)
    sample = np.linspace(0, n - 1, min(n, _SCREEN_SAMPLE)).astype(np.intp)
    row_max = (affine[1:] @ (basis[sample] @ facets.T)).max(axis=1)  # (s, F)
    rejects = row_max <= tol.strict
    chosen: list[int] = []
    left = rejects.copy()
    while len(chosen) < _SCREEN_FACETS:
        gain = left.sum(axis=0)
        best = int(np.argmax(gain))
        if gain[best] < max(2, len(sample) // 200):
            break
        chosen.append(best)
        left &= ~left[:, best : best + 1]
    covered = rejects[:, chosen].any(axis=1).mean() if chosen else 0.0
    return np.array(chosen if covered >= 0.25 else [], dtype=np.intp)


def exact_test(
    cone: FixedCone,
    points: Points,
    normals: Normals,
    friction: float,
    cone_edges: int,
    center: FloatArray,
    torque_scale: float,
    tol: Tolerances = DEFAULT_TOLERANCES,
    rng: np.random.Generator | None = None,
    kernel: Kernel = "auto",
) -> ExactOutcome:
    """Decide every candidate exactly (see the module docstring).

    Parameters
    ----------
    cone : FixedCone
        Facets of the fixed contacts' cone; must not be the full space.
    points : (V, 3) float, metres
    normals : (V, 3) float, outward unit normals
    friction : float
    cone_edges : int
    center : (3,) float, metres
    torque_scale : float, metres
    rng : numpy.random.Generator, optional
        Pick each feasible candidate's witness at random in its feasible polygon (a random convex
        combination of the clipped polygon's vertices) instead of the first vertex or centroid
        found: a generic witness, off the walls between simplicial cones, for certificates.
        (numpy path only.)
    kernel : "auto", "compiled" or "numpy"
        ``"compiled"``: one compiled loop per candidate (:mod:`planner.closure._kernels`);
        ``"numpy"``:
        vectorised passes over all candidates. Same rules, same verdicts; ``"auto"`` takes the
        compiled one unless ``rng`` is given.

    Returns
    -------
    ExactOutcome
    """
    if kernel == "compiled" or (kernel == "auto" and rng is None):
        if rng is not None:
            raise ValueError("the compiled exact kernel takes no rng")
        return _exact_test_compiled(
            cone, points, normals, friction, cone_edges, center, torque_scale, tol
        )
    return _exact_test_numpy(
        cone, points, normals, friction, cone_edges, center, torque_scale, tol, rng
    )


def _screen_order(
    points: Points,
    normals: Normals,
    center: FloatArray,
    torque_scale: float,
    facets: FloatArray,
    affine: FloatArray,
    tol: Tolerances,
) -> IntArray:
    """(F,) int64: the order in which the compiled kernel tries facets for a single-facet
    rejection: from ``_SCREEN_MIN_CANDIDATES`` candidates, the facets that reject most of an
    evenly spaced sample first (:func:`_rejecting_facets`), then the rest."""
    n, n_fac = len(points), len(facets)
    order = np.arange(n_fac, dtype=np.int64)
    if n >= _SCREEN_MIN_CANDIDATES and n_fac > _SCREEN_FACETS:
        sample = np.linspace(0, n - 1, min(n, _SCREEN_SAMPLE)).astype(np.intp)
        basis = section_basis_wrenches(points[sample], normals[sample], center, torque_scale)
        few = _rejecting_facets(basis, facets, affine, tol)
        if len(few):
            rest = np.setdiff1d(order, few)
            order = np.concatenate([few, rest]).astype(np.int64)
    return order


def _plain(arr: FloatArray) -> FloatArray:
    """``arr`` as a writable C-contiguous float64 array (a copy only when it is not one)."""
    out: FloatArray = _kernels.kernel_input(arr)
    return out


def _exact_test_compiled(
    cone: FixedCone,
    points: Points,
    normals: Normals,
    friction: float,
    cone_edges: int,
    center: FloatArray,
    torque_scale: float,
    tol: Tolerances,
) -> ExactOutcome:
    """:func:`exact_test` by :func:`planner.closure._kernels.exact_scan`."""
    n_cand = len(points)
    feasible = np.zeros(n_cand, dtype=np.bool_)
    margin = np.zeros(n_cand)
    witness = np.zeros((n_cand, 2))
    decided = np.zeros(n_cand, dtype=np.int8)
    if n_cand == 0:
        return ExactOutcome(feasible, margin, witness, decided)
    # writable C-contiguous float64 everywhere: one compiled specialisation (numba types
    # read-only arrays, e.g. trimesh's cached ones, separately)
    facets = _plain(cone.facets)
    verts = polygon_vertices(friction, cone_edges)
    pts, nrm = _plain(points), _plain(normals)
    affine = np.hstack([np.ones((cone_edges + 1, 1)), np.vstack([np.zeros((1, 2)), verts])])
    order = _screen_order(pts, nrm, center, torque_scale, facets, affine, tol)
    _kernels.exact_scan(
        pts,
        nrm,
        _plain(center),
        float(torque_scale),
        _plain(facets.T),
        order,
        _plain(verts),
        float(tol.strict),
        2.0 * float(tol.strict),
        feasible,
        margin,
        witness,
        decided,
    )
    return ExactOutcome(feasible, margin, witness, decided)


def _exact_test_numpy(
    cone: FixedCone,
    points: Points,
    normals: Normals,
    friction: float,
    cone_edges: int,
    center: FloatArray,
    torque_scale: float,
    tol: Tolerances = DEFAULT_TOLERANCES,
    rng: np.random.Generator | None = None,
) -> ExactOutcome:
    """:func:`exact_test` in vectorised numpy passes (also the only path that takes ``rng``)."""
    n_cand = len(points)
    feasible = np.zeros(n_cand, dtype=bool)
    margin = np.zeros(n_cand)
    witness = np.zeros((n_cand, 2))
    decided = np.zeros(n_cand, dtype=np.int8)
    if n_cand == 0:
        return ExactOutcome(feasible, margin, witness, decided)
    facets = cone.facets
    n_fac = len(facets)
    verts = polygon_vertices(friction, cone_edges)
    # the centre first, then the m vertices
    samples = np.vstack([np.zeros((1, 2)), verts])
    affine = np.hstack([np.ones((len(samples), 1)), samples])  # (1 + m, 3): rows (1, x1, x2)
    basis = section_basis_wrenches(points, normals, center, torque_scale)
    chunk = max(1, _CHUNK_FLOATS // (n_fac * (cone_edges + 1)))
    level = 2.0 * tol.strict
    todo = np.arange(n_cand)
    if n_cand >= _SCREEN_MIN_CANDIDATES and n_fac > _SCREEN_FACETS:
        # Most candidates are rejected by a single facet, and mostly by the same few: find those
        # on an evenly spaced sample and reject with them first (the same rule on fewer facets).
        few = _rejecting_facets(basis, facets, affine, tol)
        if len(few):
            row_max = (affine[1:] @ (basis @ facets[few].T)).max(axis=1)  # (V, s)
            out = (row_max <= tol.strict).any(axis=1)
            decided[out] = FACET_REJECT
            todo = np.flatnonzero(~out)
    for start in range(0, len(todo), chunk):
        idx = todo[start : start + chunk]
        h = basis[idx] @ facets.T  # (c, 3, F): h_f(x) = h[0] + x1 h[1] + x2 h[2]
        vals = affine @ h  # (c, 1 + m, F): h_f at the centre and the vertices of Q
        worst = vals.min(axis=2)  # (c, 1 + m): min over facets at each sample
        best = worst.argmax(axis=1)
        best_val = worst[np.arange(len(best)), best]
        accept = (best_val > tol.strict) & (rng is None)
        row_max = vals[:, 1:, :].max(axis=1)  # (c, F): max over Q of each h_f
        reject = ~accept & (row_max <= tol.strict).any(axis=1)
        feasible[idx[accept]] = True
        witness[idx[accept]] = samples[best[accept]]
        margin[idx] = best_val
        decided[idx[accept]] = VERTEX_ACCEPT
        decided[idx[reject]] = FACET_REJECT
        amb = np.flatnonzero(~accept & ~reject)
        if len(amb) == 0:
            continue
        row_min = vals[amb, 1:, :].min(axis=1)  # (a, F)
        order = np.argsort(row_min, axis=1)
        n_mixed = int((row_min < level).sum(axis=1).max())
        order = order[:, :n_mixed]
        coef = np.take_along_axis(h[amb].transpose(0, 2, 1), order[..., None], axis=1)
        satisfied = np.take_along_axis(row_min, order, axis=1) >= level
        coef[satisfied] = (1.0, 0.0, 0.0)
        nonempty, centroid = _clip(coef, verts, level, rng)
        hc = h[amb]
        at = hc[:, 0, :] + centroid[:, 0:1] * hc[:, 1, :] + centroid[:, 1:2] * hc[:, 2, :]
        value = at.min(axis=1)
        ok = nonempty & (value > tol.strict)
        gi = idx[amb]
        feasible[gi[ok]] = True
        witness[gi[ok]] = centroid[ok]
        margin[gi[ok]] = value[ok]
        decided[gi[ok]] = CLIP_ACCEPT
        decided[gi[~ok]] = CLIP_REJECT
    margin[~feasible] = 0.0
    return ExactOutcome(feasible, margin, witness, decided)


def min_friction(
    cone: FixedCone,
    points: Points,
    normals: Normals,
    friction: float,
    cone_edges: int,
    center: FloatArray,
    torque_scale: float,
    tol: Tolerances = DEFAULT_TOLERANCES,
    kernel: Kernel = "auto",
) -> FloatArray:
    """The smallest friction coefficient at which each candidate still completes force closure.

    Only the candidate's coefficient varies: the fixed contacts keep ``friction`` (their cone
    ``C`` is given). With the candidate's polygon ``s Q1`` (``Q1`` the unit regular m-gon), the
    candidate is feasible at ``s`` iff some ``x`` in ``s Q1`` has ``min_f h_f(x) >= 2 tol`` (the
    level of :func:`exact_test`), so the answer is the least gauge ``||x||_Q1`` over the polygon
    ``R = {x in friction Q1 : h_f(x) >= 2 tol for all f}``: a convex piecewise-linear function on
    a convex polygon, least at a vertex of ``R`` or where an edge of ``R`` crosses a ray through a
    vertex of ``Q1`` (where the gauge changes piece), or 0 when ``R`` holds the origin. Exact up
    to rounding; no bisection.

    Parameters
    ----------
    cone : FixedCone
    points : (V, 3) float, metres
    normals : (V, 3) float, outward unit normals
    friction : float
        The coefficient of the fixed contacts, and the largest value searched.
    cone_edges : int
    center : (3,) float, metres
    torque_scale : float, metres

    kernel : "auto", "compiled" or "numpy"
        As for :func:`exact_test` (``"auto"``: compiled).

    Returns
    -------
    min_friction : (V,) float
        In ``[0, friction]``; 0 where the normal force alone completes force closure (also for
        every candidate when ``C = R^6``); ``nan`` where the candidate is not feasible at
        ``friction``.
    """
    n_cand = len(points)
    if cone.full_space:
        return np.zeros(n_cand)
    out = np.full(n_cand, np.nan)
    if n_cand == 0:
        return out
    level = 2.0 * tol.strict
    m = cone_edges
    theta = cone_angles(m)
    rays = np.stack([np.cos(theta), np.sin(theta)], axis=1)  # (m, 2) vertices of Q1
    phi = theta + np.pi / m
    sides = np.stack([np.cos(phi), np.sin(phi)], axis=1) / np.cos(np.pi / m)  # gauge = max x.side
    if kernel != "numpy":
        _kernels.min_friction_scan(
            _plain(points),
            _plain(normals),
            _plain(center),
            float(torque_scale),
            _plain(cone.facets.T),
            _plain(polygon_vertices(friction, m)),
            _plain(rays),
            _plain(sides),
            float(friction),
            level,
            out,
        )
        return out
    basis = section_basis_wrenches(points, normals, center, torque_scale)
    chunk = max(1, _CHUNK_FLOATS // (3 * max(len(cone.facets), 1) * (m + 2)))
    for start in range(0, n_cand, chunk):
        sl = slice(start, min(start + chunk, n_cand))
        h = basis[sl] @ cone.facets.T  # (c, 3, F)
        part = np.full(h.shape[0], np.nan)
        origin_ok = h[:, 0, :].min(axis=1) >= level
        part[origin_ok] = 0.0
        todo = np.flatnonzero(~origin_ok)
        if len(todo):
            poly, count = clip_polygons(
                h[todo].transpose(0, 2, 1), polygon_vertices(friction, m), level
            )
            width = poly.shape[1]
            slot = np.arange(width)
            valid = slot[None, :] < count[:, None]
            gauge_v = np.where(valid, (poly @ sides.T).max(axis=2), np.inf)  # (a, W)
            nxt = np.where(slot[None, :] + 1 < count[:, None], slot[None, :] + 1, 0)
            edge = np.take_along_axis(poly, nxt[..., None], axis=1) - poly  # (a, W, 2)
            # p + t e = s d  <=>  t = -(d x p) / (d x e)
            d_x_p = (
                rays[None, None, :, 0] * poly[..., 1:2] - rays[None, None, :, 1] * poly[..., 0:1]
            )
            d_x_e = (
                rays[None, None, :, 0] * edge[..., 1:2] - rays[None, None, :, 1] * edge[..., 0:1]
            )
            with np.errstate(divide="ignore", invalid="ignore"):
                t = -d_x_p / d_x_e  # (a, W, m)
            hit = valid[..., None] & np.isfinite(t) & (t >= 0.0) & (t <= 1.0)
            cross = poly[:, :, None, :] + np.where(hit, t, 0.0)[..., None] * edge[:, :, None, :]
            gauge_c = np.where(hit, (cross @ sides.T).max(axis=3), np.inf)  # (a, W, m)
            best = np.minimum(gauge_v.min(axis=1), gauge_c.min(axis=(1, 2)))
            best = np.where(count > 0, np.clip(best, 0.0, friction), np.nan)
            part[todo] = best
        out[sl] = part
    return out
