"""Compiled kernels (numba) for the certificate bases of the exact n-th finger test.

:func:`planner.closure.bases.pulling_cover` builds, for a new set of fixed contacts, the pulling
triangulation of the fixed cone ``C`` from one generator: about a hundred 6 x 6 bases, each
inverted, checked for its condition and scaled to unit rows, grouped by the facet of ``C`` its
boundary cell lies in. In numpy that is a dozen passes over ``(nb, 6, 6)`` arrays (gathers,
``det``, ``inv``, three norms, a divide, a sort); here it is one loop over the cells with a 6 x 6
Gauss-Jordan inverse each. :func:`planner.closure.bases.pulling_certificates` then shoots one ray
per target through a cover (:func:`_ray_certificates`), writing the basis, its coefficients
``B^-1 g`` and its margin at once. :func:`_rank_bound` certifies, for most fixed contacts, that
their wrenches have full rank without an SVD.

The inverse is Gauss-Jordan elimination with partial pivoting, not LAPACK's, so it agrees with
``numpy.linalg.inv`` to rounding (the tests bound the difference), not bit for bit; the bases
are certificates, re-checked by whoever uses them (``B^-1 g < 0``), and no verdict depends on
them. Compilation and caching as in :mod:`planner.closure._kernels` (whose ``KernelSet`` this uses);
:func:`warm_up` compiles or loads them, and :func:`planner.closure.exact.warm_up` calls it.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from planner._types import BoolArray, FloatArray, IntArray
from planner.closure._kernels import KernelSet, kernel_input


def _invert6(mat: FloatArray, inv: FloatArray, work: FloatArray) -> float:
    """Invert the 6 x 6 ``mat`` into ``inv`` (Gauss-Jordan, partial pivoting); returns
    ``det(mat)`` (0 when a pivot is exactly 0, ``inv`` then undefined). ``work`` (6, 6) is
    scratch; ``mat`` is left unchanged."""
    for r in range(6):
        for c in range(6):
            work[r, c] = mat[r, c]
            inv[r, c] = 1.0 if r == c else 0.0
    det = 1.0
    for col in range(6):
        piv = col
        big = abs(work[col, col])
        for r in range(col + 1, 6):
            if abs(work[r, col]) > big:
                big = abs(work[r, col])
                piv = r
        if big == 0.0:
            return 0.0
        if piv != col:
            det = -det
            for c in range(6):
                work[col, c], work[piv, c] = work[piv, c], work[col, c]
                inv[col, c], inv[piv, c] = inv[piv, c], inv[col, c]
        p = work[col, col]
        det *= p
        for c in range(6):
            work[col, c] /= p
            inv[col, c] /= p
        for r in range(6):
            if r == col:
                continue
            f = work[r, col]
            if f != 0.0:
                for c in range(6):
                    work[r, c] -= f * work[col, c]
                    inv[r, c] -= f * inv[col, c]
    return det


def _cell_facet(dots: FloatArray, cell: IntArray) -> int:
    """The facet a boundary cell lies in: the least largest ``|facet . w|`` over its generators
    (``dots`` (N, F) holds ``|facet . w|``; the first facet on a tie)."""
    best_f, best_v = 0, np.inf
    for f in range(dots.shape[1]):
        v_max = 0.0
        for j in range(cell.shape[0]):
            v_max = max(v_max, dots[cell[j], f])
        if v_max < best_v:
            best_v, best_f = v_max, f
    return best_f


def _group_by_facet(facet_of: IntArray, count: int, start: IntArray, members: IntArray) -> None:
    """A stable counting sort of the first ``count`` entries of ``facet_of`` (F + 1 = len(start)
    groups): ``members[start[f]:start[f + 1]]`` are those with facet ``f``, in order."""
    n_f = start.shape[0] - 1
    for f in range(n_f + 1):
        start[f] = 0
    for k in range(count):
        start[facet_of[k] + 1] += 1
    for f in range(n_f):
        start[f + 1] += start[f]
    fill = start[:n_f].copy()
    for k in range(count):
        members[fill[facet_of[k]]] = k
        fill[facet_of[k]] += 1


def _pulling_cover(
    wrenches: FloatArray,
    facets: FloatArray,
    cells: IntArray,
    apex: int,
    det_tol: float,
    cond_limit: float,
    subsets: IntArray,
    inverse: FloatArray,
    unit_rows: FloatArray,
    members: IntArray,
    start: IntArray,
) -> int:
    """The bases ``cone(apex, F)`` over the cells ``F`` without the apex, in cell order; returns
    how many are well conditioned (the first rows of the outputs).

    Parameters
    ----------
    wrenches : (N, 6) float
    facets : (F, 6) float
        Unit outward facet normals of ``C``.
    cells : (S, 5) int
        Boundary cells (rows of ``wrenches``).
    apex : int
    det_tol, cond_limit : float
        A basis is kept when ``|det B| > det_tol`` and ``|B|_F |B^-1|_F < cond_limit``.
    subsets : (S, 6) int, inverse : (S, 6, 6) float, unit_rows : (S, 6, 6) float
        Outputs: each kept basis's sorted rows, ``B^-1`` and ``B^-1`` with unit rows (a zero
        row stays zero); ``B[:, i] = wrenches[subsets[b, i]]``.
    members : (S,) int, start : (F + 1,) int
        Outputs: the kept bases grouped by the facet their cell lies in (the facet with the
        least largest ``|facet . w|`` over the cell's generators), stable:
        ``members[start[f]:start[f + 1]]``.
    """
    n_w, n_f = wrenches.shape[0], facets.shape[0]
    dots = np.empty((n_w, n_f))
    for w in range(n_w):
        for f in range(n_f):
            s = 0.0
            for d in range(6):
                s += wrenches[w, d] * facets[f, d]
            dots[w, f] = abs(s)
    facet_of = np.empty(cells.shape[0], dtype=np.int64)
    sub = np.empty(6, dtype=np.int64)
    mat = np.empty((6, 6))
    inv = np.empty((6, 6))
    work = np.empty((6, 6))
    count = 0
    for s in range(cells.shape[0]):
        skip = False
        for j in range(5):
            if cells[s, j] == apex:
                skip = True
        if skip:
            continue
        sub[0] = apex
        for j in range(5):
            sub[j + 1] = cells[s, j]
        for i in range(1, 6):  # insertion sort
            v = sub[i]
            j = i - 1
            while j >= 0 and sub[j] > v:
                sub[j + 1] = sub[j]
                j -= 1
            sub[j + 1] = v
        norm_b = 0.0
        for i in range(6):
            for r in range(6):
                mat[r, i] = wrenches[sub[i], r]
                norm_b += mat[r, i] * mat[r, i]
        det = _invert6(mat, inv, work)
        if not abs(det) > det_tol:
            continue
        norm_inv = 0.0
        for r in range(6):
            for c in range(6):
                norm_inv += inv[r, c] * inv[r, c]
        cond = np.sqrt(norm_b) * np.sqrt(norm_inv)
        if not (np.isfinite(cond) and cond < cond_limit):
            continue
        facet_of[count] = _cell_facet(dots, cells[s])
        for r in range(6):
            subsets[count, r] = sub[r]
            length = 0.0
            for c in range(6):
                inverse[count, r, c] = inv[r, c]
                length += inv[r, c] * inv[r, c]
            length = np.sqrt(length)
            for c in range(6):
                unit_rows[count, r, c] = inv[r, c] / length if length > 0 else 0.0
        count += 1
    _group_by_facet(facet_of, count, start, members)
    return count


def _ray_certificates(
    targets: FloatArray,
    facets_t: FloatArray,
    apex_dot: FloatArray,
    start: IntArray,
    members: IntArray,
    subsets: IntArray,
    inverse: FloatArray,
    unit_rows: FloatArray,
    exit_tol: float,
    strict: float,
    indices: IntArray,
    coefficients: FloatArray,
    margins: FloatArray,
    found: BoolArray,
) -> None:
    """Ray shooting through one pulling cover for the targets not yet ``found`` (see
    :func:`planner.closure.bases.pulling_certificates`; outputs written in place).

    The ray from ``x = -g`` away from the apex ``a`` leaves ``C`` through the facet ``f`` with
    the least ``t_f = (a_f . x) / (a_f . a)`` over the facets with ``a_f . a < -exit_tol``;
    ``x`` lies in ``cone(a, F)`` for a cell ``F`` of that facet: the one of its bases with the
    largest margin ``min_i -(unit_rows @ g)_i``, taken when that margin is above ``strict``.

    Parameters
    ----------
    targets : (U, 6) float
    facets_t : (6, F) float
        The facet normals as columns.
    apex_dot : (F,) float
        ``facets @ a``.
    start : (F + 1,) int, members : (K,) int
        The cover's bases per facet (:func:`_pulling_cover`).
    subsets : (P, 6) int, inverse : (P, 6, 6) float, unit_rows : (P, 6, 6) float
        The cover's bases.
    indices : (U, 6) int, coefficients : (U, 6) float, margins : (U,) float, found : (U,) bool
        In and out: a target found here gets its basis rows, ``B^-1 g``, margin and True.
    """
    # only the facets not through the apex can be exits: their normals and apex dots, packed
    n_fac = facets_t.shape[1]
    exits = np.empty(n_fac, dtype=np.int64)
    n_exit = 0
    for f in range(n_fac):
        if not apex_dot[f] >= -exit_tol:
            exits[n_exit] = f
            n_exit += 1
    packed = np.empty((6, n_exit))
    packed_dot = np.empty(n_exit)
    for k in range(n_exit):
        packed_dot[k] = apex_dot[exits[k]]
        for d in range(6):
            packed[d, k] = facets_t[d, exits[k]]
    dots = np.empty(n_exit)
    for u in range(targets.shape[0]):
        if found[u]:
            continue
        for k in range(n_exit):
            dots[k] = 0.0
        for d in range(6):
            w = targets[u, d]
            for k in range(n_exit):
                dots[k] -= w * packed[d, k]
        for k in range(n_exit):
            dots[k] /= packed_dot[k]  # the exit parameter t_f (a separate pass: it vectorises)
        t_best = np.inf
        f_best = -1
        for k in range(n_exit):
            if dots[k] < t_best:
                t_best = dots[k]
                f_best = exits[k]
        if f_best < 0:
            continue
        best, best_margin = -1, -np.inf
        for k in range(start[f_best], start[f_best + 1]):
            b = members[k]
            worst = np.inf
            for r in range(6):
                s = 0.0
                for d in range(6):
                    s += unit_rows[b, r, d] * targets[u, d]
                worst = min(worst, -s)
            if worst > best_margin:
                best_margin, best = worst, b
        if best < 0 or not best_margin > strict:
            continue
        for r in range(6):
            indices[u, r] = subsets[best, r]
            s = 0.0
            for d in range(6):
                s += inverse[best, r, d] * targets[u, d]
            coefficients[u, r] = s
        margins[u] = best_margin
        found[u] = True


def _rank_bound(wrenches: FloatArray) -> float:
    """A lower bound of ``s_min / s_max`` of the (N, 6) ``wrenches`` (singular values), or 0
    where none is found (fewer than 6 independent rows, or a badly conditioned choice).

    Six rows ``B`` are chosen by pivoted Gram-Schmidt (the largest residual next); then
    ``s_min(W) >= s_min(B) = 1 / |B^-1|_2 >= 1 / |B^-1|_F`` (rows added to ``B`` never shrink
    ``|W x|``) and ``s_max(W) <= |W|_F``, so ``1 / (|B^-1|_F |W|_F)`` bounds the ratio from below.
    ``B^-1`` is computed, so the bound is only returned where ``|B|_F |B^-1|_F < 1e6``: the
    inverse is then accurate to far better than the factor the caller keeps in hand
    (:func:`planner.closure.nth_finger._fixed_wrenches` takes the bound only above
    1000 times the rank threshold).
    """
    n = wrenches.shape[0]
    res = wrenches.copy()
    used = np.zeros(n, dtype=np.bool_)
    mat = np.empty((6, 6))
    for k in range(6):
        pick, big = -1, 0.0
        for r in range(n):
            if used[r]:
                continue
            s = 0.0
            for d in range(6):
                s += res[r, d] * res[r, d]
            if s > big:
                pick, big = r, s
        if pick < 0:
            return 0.0
        used[pick] = True
        length = np.sqrt(big)
        for d in range(6):
            mat[k, d] = wrenches[pick, d]
        for r in range(n):
            if used[r]:
                continue
            s = 0.0
            for d in range(6):
                s += res[r, d] * res[pick, d]
            s /= length * length
            for d in range(6):
                res[r, d] -= s * res[pick, d]
    inv, work = np.empty((6, 6)), np.empty((6, 6))
    if _invert6(mat, inv, work) == 0.0:
        return 0.0
    norm_b, norm_inv, norm_w = 0.0, 0.0, 0.0
    for r in range(6):
        for c in range(6):
            norm_b += mat[r, c] * mat[r, c]
            norm_inv += inv[r, c] * inv[r, c]
    for r in range(n):
        for d in range(6):
            norm_w += wrenches[r, d] * wrenches[r, d]
    cond = np.sqrt(norm_b) * np.sqrt(norm_inv)
    if not (np.isfinite(cond) and cond < 1e6 and norm_w > 0):
        return 0.0
    return 1.0 / (np.sqrt(norm_inv) * np.sqrt(norm_w))


_kernel = KernelSet(
    globals(),
    ("_invert6", "_cell_facet", "_group_by_facet"),
    ("_pulling_cover", "_ray_certificates", "_rank_bound"),
)


def pulling_cover_kernel(*args: Any) -> int:
    """Compiled :func:`_pulling_cover` (same arguments)."""
    return int(_kernel("_pulling_cover")(*args))


def ray_certificates(*args: Any) -> None:
    """Compiled :func:`_ray_certificates` (same arguments)."""
    _kernel("_ray_certificates")(*args)


def rank_bound(wrenches: FloatArray) -> float:
    """Compiled :func:`_rank_bound` of (N, 6) wrenches (0 for any other shape)."""
    w = kernel_input(wrenches)
    if w.ndim != 2 or w.shape[1] != 6 or not np.isfinite(w).all():
        return 0.0
    return float(_kernel("_rank_bound")(w))


def ready() -> bool:
    """The kernels are compiled (:func:`warm_up` has run in this process)."""
    return _WARM[0]


_WARM = [False]
_WARM_LOCK = threading.Lock()


def warm_up() -> None:
    """Compile (or load from the cache) both kernels on a tiny cone, once per process."""
    if _WARM[0]:
        return
    with _WARM_LOCK:
        if not _WARM[0]:
            _warm_calls()
            _WARM[0] = True


def _warm_calls() -> None:
    """One call of each kernel with the argument types of the real calls."""
    wrenches = np.vstack([np.eye(6), -np.ones((1, 6))])
    facets = np.ascontiguousarray(-np.eye(6)[:2])
    cells = np.array([[1, 2, 3, 4, 5], [0, 2, 3, 4, 5]], dtype=np.int64)
    subsets = np.zeros((2, 6), dtype=np.int64)
    inverse, unit_rows = np.zeros((2, 6, 6)), np.zeros((2, 6, 6))
    members, start = np.zeros(2, dtype=np.int64), np.zeros(3, dtype=np.int64)
    count = pulling_cover_kernel(
        wrenches, facets, cells, 6, 1e-14, 1e12, subsets, inverse, unit_rows, members, start
    )
    rank_bound(wrenches)
    targets = -np.ones((2, 6))
    ray_certificates(
        targets,
        np.ascontiguousarray(facets.T),
        facets @ wrenches[6],
        start,
        members[:count],
        subsets[:count],
        inverse[:count],
        unit_rows[:count],
        1e-12,
        1e-12,
        np.zeros((2, 6), dtype=np.int64),
        np.zeros((2, 6)),
        np.zeros(2),
        np.zeros(2, dtype=np.bool_),
    )
