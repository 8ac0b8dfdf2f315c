"""The ranking of :func:`planner.plan`: the exact top-k of the candidates by the Ferrari-Canny
epsilon, branch-and-bound over upper bounds from support functions (the method is described in
:mod:`planner.pipeline.plan`, stage 5), the rank order (values rounded, ties by id) and the
process-wide pool of threads for the epsilon hulls."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from planner._types import FloatArray, IntArray
from planner.closure import _kernels
from planner.closure.cone import cone_derived, cone_key
from planner.closure.hull import JOGGLE_FIRST, convex_hull
from planner.closure.quality import epsilon_fixed_hull, grasp_epsilons
from planner.config import DEFAULT_TOLERANCES, Tolerances

__all__ = ["epsilon_executor", "rank_order", "rank_order_by", "top_by_epsilon"]

#: random unit directions seeding the epsilon upper bounds
_BOUND_DIRECTIONS = 256
#: facet normals (nearest the origin) each computed hull adds to the bound directions
_LEARNED_FACETS = 8
#: candidates (highest bounds first) that receive transplanted facets after each batch
_TRANSPLANT_ROWS = 32
#: hulls per round and thread (more rounds: tighter bounds before each hull; fewer: less
#: overhead per hull). With the hulls inserted into the fixed hull (about 0.25 ms for 32 points
#: in 6D) a round's bookkeeping (bounds, transplanted facets) costs about as much as a hull.
_BATCH_PER_THREAD = 2
#: significant digits kept for ranking (ties then break by candidate index)
_RANK_DIGITS = 12


def _rank_key(values: FloatArray) -> FloatArray:
    """Values rounded to ``_RANK_DIGITS`` significant digits (nan -> -inf: ranked last)."""
    v = np.where(np.isfinite(values), values, -np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        mag = np.where(np.isfinite(v) & (v != 0), np.floor(np.log10(np.abs(v))), 0.0)
    scale = 10.0 ** (_RANK_DIGITS - 1 - mag)
    return np.where(np.isfinite(v), np.round(v * scale) / scale, v)


def rank_order(values: FloatArray, ids: IntArray) -> IntArray:
    """Positions sorted by value descending, ties by id ascending."""
    return np.lexsort((ids, -_rank_key(values)))


def rank_order_by(primary: FloatArray, secondary: FloatArray, ids: IntArray) -> IntArray:
    """Positions sorted by ``primary`` descending, ties by ``secondary`` descending, then by id
    ascending (nan ranks last in both)."""
    return np.lexsort((ids, -_rank_key(secondary), -_rank_key(primary)))


def _hull_normals(points: FloatArray) -> FloatArray:
    """(F, 6) float: facet normals of the hull of ``points`` (none when qhull fails)."""
    hull = convex_hull(points, JOGGLE_FIRST).result
    if hull is None:
        return np.zeros((0, points.shape[1]))
    return np.asarray(hull.equations[:, :-1])


def _transplanted_bounds(
    fixed: FloatArray,
    cand: FloatArray,
    rows: IntArray,
    facets: IntArray,
    n_fixed: int,
    compiled: bool = True,
) -> FloatArray:
    """Epsilon bounds for candidates ``rows`` from other candidates' nearest facets.

    A facet of another candidate's hull with vertices among the fixed wrenches and that
    candidate's wrenches ``j`` becomes, for candidate ``c``, the hyperplane through the same
    fixed wrenches and ``c``'s wrenches ``j``: for neighbouring candidates it is nearly the facet
    that limits ``c``, so its support value ``max(h_W(u), h_c(u))`` is a tight upper bound.
    One 6 x 6 solve per (candidate, facet): compiled
    (:func:`planner.closure._kernels.transplant_scan`),
    or in numpy with ``compiled=False``.
    """
    f = facets.reshape(-1, 6)
    f = f[(f >= 0).all(axis=1) & (f >= n_fixed).any(axis=1)]  # facets that involve the candidate
    if len(f) == 0 or len(rows) == 0:
        return np.full(len(rows), np.inf)
    out = np.full(len(rows), np.inf)
    if compiled:
        diagonal = 1e-12 * max(float(np.abs(fixed).max()), float(np.abs(cand[rows]).max()))
        _kernels.transplant_scan(
            np.require(fixed, dtype=np.float64, requirements=["C", "W"]),
            np.require(cand, dtype=np.float64, requirements=["C", "W"]),
            np.require(rows, dtype=np.int64, requirements=["C", "W"]),
            np.require(f, dtype=np.int64, requirements=["C", "W"]),
            int(n_fixed),
            diagonal,
            out,
        )
        return out
    chunk = max(1, 20_000 // len(f))
    safe = np.where(f < n_fixed, f, 0)
    fixed_part = fixed[safe]  # (F, 6, 6)
    for start in range(0, len(rows), chunk):
        part = rows[start : start + chunk]
        own = cand[part][:, np.where(f >= n_fixed, f - n_fixed, 0)]  # (r, F, 6, 6)
        pts = np.where((f >= n_fixed)[None, :, :, None], own, fixed_part[None])
        # Any unit direction gives a valid bound, so the hyperplane need not be exact: a tiny
        # ridge keeps the systems of coplanar points (4 edges of one cone) from being singular.
        ridge = 1e-12 * float(np.abs(pts).max()) * np.eye(6)
        with np.errstate(all="ignore"):
            normal = np.linalg.solve(pts + ridge, np.ones((*pts.shape[:3], 1)))[..., 0]
        length = np.linalg.norm(normal, axis=2, keepdims=True)
        ok = np.isfinite(length[..., 0]) & (length[..., 0] > 0)
        u = np.where(ok[..., None], normal / np.where(ok[..., None], length, 1.0), 0.0)
        hf = np.einsum("rfd,nd->rfn", u, fixed).max(axis=2)
        hc = np.einsum("rfd,rjd->rfj", u, cand[part]).max(axis=2)
        value = np.where(ok, np.maximum(hf, hc), np.inf)
        out[start : start + len(part)] = value.min(axis=1)
    return out


_EXECUTORS_LOCK = threading.Lock()
_EXECUTORS: dict[int, ThreadPoolExecutor] = {}


def epsilon_executor(threads: int) -> ThreadPoolExecutor:
    """A process-wide pool of ``threads`` workers for the epsilon hulls (warm threads: a fresh
    pool per request costs about as much as a hull)."""
    with _EXECUTORS_LOCK:
        pool = _EXECUTORS.get(threads)
        if pool is None:
            pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="epsilon")
            _EXECUTORS[threads] = pool
        return pool


def top_by_epsilon(
    fixed: FloatArray,
    extra: FloatArray,
    cand: FloatArray,
    ids: IntArray,
    k: int,
    rng: np.random.Generator,
    threads: int,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> tuple[IntArray, FloatArray, int]:
    """Exact top-k of ``cand`` by epsilon, branch-and-bound (see the module docstring).

    Returns the chosen positions (best first), their epsilons, and the number of hulls computed.
    The fixed hull's facet normals (bound directions) are kept with the fixed cone's cache
    (:func:`planner.closure.cone.cone_derived`): plans on the same fixed contacts compute them once.
    """
    n = len(cand)
    random_dirs = rng.standard_normal((_BOUND_DIRECTIONS, 6))
    key = cone_key(fixed, tol)
    hull_dirs = cone_derived(key, "hull_normals", lambda: _hull_normals(fixed))
    fixed_hull = cone_derived(key, "epsilon_hull", lambda: epsilon_fixed_hull(fixed))
    dirs = np.vstack([hull_dirs, extra, random_dirs])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    fixed32 = fixed.astype(np.float32)
    cand32 = cand.astype(np.float32)
    # float32 products: pad the bound by far more than their rounding (wrenches are O(1))
    slack = 1e-5 * max(1.0, float(np.abs(cand).max()), float(np.abs(fixed).max()))

    def bounds(u: FloatArray, rows: IntArray) -> FloatArray:
        u32 = u.astype(np.float32).T
        hf = (fixed32 @ u32).max(axis=0)  # (D,)
        hc = (cand32[rows] @ u32).max(axis=1)  # (r, D)
        return np.maximum(hc, hf[None, :]).min(axis=1).astype(np.float64) + slack

    ub = bounds(dirs, np.arange(n))
    eps = np.full(n, np.nan)
    done = np.zeros(n, dtype=bool)
    batch = _BATCH_PER_THREAD * threads
    n_fixed = len(fixed)
    executor = epsilon_executor(threads)
    while True:
        todo = np.flatnonzero(~done)
        if len(todo) == 0:
            break
        kth = -np.inf
        if done.sum() >= k:
            best = np.sort(np.where(np.isfinite(eps[done]), eps[done], -np.inf))[::-1]
            kth = best[k - 1]
            if kth >= ub[todo].max():
                break
        pick = todo[rank_order(ub[todo], ids[todo])[:batch]]
        values, normals, facets = grasp_epsilons(
            fixed, cand[pick], threads, _LEARNED_FACETS, executor=executor, fixed_hull=fixed_hull
        )
        eps[pick] = values
        done[pick] = True
        rest = np.flatnonzero(~done & (ub > kth))
        if len(rest) == 0:
            continue
        normals = normals.reshape(-1, 6)
        new = normals[np.linalg.norm(normals, axis=1) > 0]
        ub[rest] = np.minimum(ub[rest], bounds(new, rest))
        # transplanting facets costs a 6 x 6 solve per (candidate, facet): only for the
        # candidates next in line
        nxt = rest[rank_order(ub[rest], ids[rest])[:_TRANSPLANT_ROWS]]
        # (float64 directions; the slack covers the joggle of the hulls, about 1e-11)
        moved = _transplanted_bounds(fixed, cand, nxt, facets, n_fixed) + 1e-4 * slack
        ub[nxt] = np.minimum(ub[nxt], moved)
    chosen = np.flatnonzero(done)
    chosen = chosen[rank_order(eps[chosen], ids[chosen])][:k]
    return chosen, eps[chosen], int(done.sum())
