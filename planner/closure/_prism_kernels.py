"""Compiled per-candidate kernel (numba) for the exact soft-finger (prism) n-th finger test.

The linearised soft test (:mod:`planner.closure.prism`) decides each candidate on a tiny 3D
problem: the affine functions ``h_f(y) = a_f . g(y)`` of the fixed cone's facets over the prism
``P = Q x [-gamma', gamma']``. This kernel applies the numpy path's rules in one compiled loop
per candidate, as :mod:`planner.closure._kernels` does for the polygon: a few facets in an
adaptive order for a single-facet rejection (the facet that rejected the previous candidate
first), then every facet at the centre and the ``2 m`` vertices of ``P`` (accept at a sample
with ``min_f h_f > tol``; reject when one facet has ``h_f <= tol`` at every vertex), and only
for the candidates these leave undecided the linear program

    max t  subject to  t <= h_f(y) for every facet f,  y in P

in its four variables ``(x1, x2, s, t)``, by cutting planes: a dense primal simplex
(:func:`_simplex`, from a vertex of ``P``) on ``P``'s rows and the facets least at ``P``'s
vertices, then again with the facet least at the optimum added, until no facet is below the
optimum (the program's optimum) or the relaxation's optimum is already ``<= level`` (a
relaxation bounds the program: reject). As on the numpy path with HiGHS's point: feasible iff
``t* > level`` and ``min_f h_f`` at the optimal point, recomputed on every facet, ``> tol``. A
program the simplex cannot finish (a singular 4 x 4 basis, more than ``max_iter`` pivots in a
round, a cut violated again through rounding) is flagged for the numpy path's HiGHS program,
so no candidate is ever decided by an unfinished walk.

Compilation as in :mod:`planner.closure._kernels` (``cache=True``; :func:`warm_up` compiles or
loads the kernel, the service calls it when its planning processes start).
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from planner._types import FloatArray, IntArray
from planner.closure._kernels import DECISIONS, KernelSet

VERTEX_ACCEPT, CLIP_ACCEPT, FACET_REJECT, CLIP_REJECT = DECISIONS

#: facets tried one by one (adaptive order) before all are evaluated together
_PROBE = 4
#: reduced costs above ``-_DUAL_EPS`` count as optimal; pivot rates below ``_RATE_EPS`` as 0
_DUAL_EPS = 1e-12
_RATE_EPS = 1e-12
#: the cutting planes stop when no facet is below the relaxation's optimum by more than this
#: (relative)
_CUT_EPS = 1e-12


def _put_facet(h: FloatArray, f: int, rows: FloatArray, rhs: FloatArray, n_rows: int) -> int:
    """Append facet ``f``'s row ``t - h[1:, f] . y <= h[0, f]``; returns the new row count."""
    rows[n_rows, 0] = -h[1, f]
    rows[n_rows, 1] = -h[2, f]
    rows[n_rows, 2] = -h[3, f]
    rows[n_rows, 3] = 1.0
    rhs[n_rows] = h[0, f]
    return n_rows + 1


def _solve4(a: FloatArray, rhs: FloatArray, out: FloatArray, work: FloatArray) -> bool:
    """Solve ``a x = rhs`` for one 4 x 4 system by Gaussian elimination with partial
    pivoting (``work`` (4, 5) scratch); False when a pivot is below ``1e-14`` of the
    matrix's largest entry (treated as singular)."""
    scale = 0.0
    for r in range(4):
        for c in range(4):
            work[r, c] = a[r, c]
            scale = max(scale, abs(a[r, c]))
        work[r, 4] = rhs[r]
    if not scale > 0.0:
        return False
    for col in range(4):
        piv = col
        big = abs(work[col, col])
        for r in range(col + 1, 4):
            if abs(work[r, col]) > big:
                big = abs(work[r, col])
                piv = r
        if not big > 1e-14 * scale:
            return False
        if piv != col:
            for c in range(5):
                work[col, c], work[piv, c] = work[piv, c], work[col, c]
        for r in range(col + 1, 4):
            factor = work[r, col] / work[col, col]
            for c in range(col, 5):
                work[r, c] -= factor * work[col, c]
    for r in range(3, -1, -1):
        s = work[r, 4]
        for c in range(r + 1, 4):
            s -= work[r, c] * out[c]
        out[r] = s / work[r, r]
    return True


def _simplex(
    rows: FloatArray,
    rhs: FloatArray,
    n_rows: int,
    basis: IntArray,
    z: FloatArray,
    max_iter: int,
    mat: FloatArray,
    vec: FloatArray,
    lam: FloatArray,
    d: FloatArray,
    work: FloatArray,
) -> bool:
    """``max z[3]`` subject to ``rows[:n_rows] @ z <= rhs[:n_rows]``, from the vertex ``z``
    (4,) where the rows ``basis`` (4,) are tight (and linearly independent); the program must
    be bounded. A primal simplex: at each vertex the multipliers ``lam`` of its tight rows
    (``A_B^T lam = e_3``); all ``>= -_DUAL_EPS`` is optimal; else leave the most negative one
    (the least row index once a step was degenerate: Bland's rule, which cannot cycle) along
    ``A_B d = -e_k`` to the first row it meets (ties to the least index). Writes the optimum
    to ``z``; False when a basis is singular, no row blocks, or after ``max_iter`` pivots."""
    bland = False
    for _ in range(max_iter):
        for r in range(4):
            for c in range(4):
                mat[c, r] = rows[basis[r], c]  # A_B^T
            vec[r] = 1.0 if r == 3 else 0.0
        if not _solve4(mat, vec, lam, work):
            return False
        k = -1
        best = -_DUAL_EPS
        for r in range(4):
            if lam[r] < -_DUAL_EPS:
                if bland:
                    if k < 0 or basis[r] < basis[k]:
                        k = r
                elif lam[r] < best:
                    best = lam[r]
                    k = r
        if k < 0:
            return True
        for r in range(4):
            for c in range(4):
                mat[r, c] = rows[basis[r], c]  # A_B
            vec[r] = -1.0 if r == k else 0.0
        if not _solve4(mat, vec, d, work):
            return False
        enter = -1
        step = np.inf
        for i in range(n_rows):
            inside = False
            for r in range(4):
                if basis[r] == i:
                    inside = True
            if inside:
                continue
            rate = rows[i, 0] * d[0] + rows[i, 1] * d[1] + rows[i, 2] * d[2] + rows[i, 3] * d[3]
            if rate > _RATE_EPS:
                slack = rhs[i] - (
                    rows[i, 0] * z[0] + rows[i, 1] * z[1] + rows[i, 2] * z[2] + rows[i, 3] * z[3]
                )
                ratio = max(slack, 0.0) / rate
                if ratio < step:
                    step = ratio
                    enter = i
        if enter < 0:
            return False
        if step == 0.0:
            bland = True
        for c in range(4):
            z[c] += step * d[c]
        basis[k] = enter
    return False


def _sample_value(
    basis4: FloatArray, i: int, facets_t: FloatArray, y: FloatArray, tol: float
) -> float:
    """``min_f h_f(y)`` of candidate ``i`` at the point ``y`` (3,) of its prism, from its one
    wrench ``g(y)``; stops at the first facet with ``h_f <= tol`` (returns that value)."""
    g = np.empty(6)
    for k in range(6):
        g[k] = basis4[i, 0, k] + y[0] * basis4[i, 1, k] + y[1] * basis4[i, 2, k]
        g[k] += y[2] * basis4[i, 3, k]
    low = np.inf
    for f in range(facets_t.shape[1]):
        v = 0.0
        for k in range(6):
            v += facets_t[k, f] * g[k]
        if v <= tol:
            return v
        low = min(low, v)
    return low


def _prism_scan(
    basis4: FloatArray,
    facets_t: FloatArray,
    order: IntArray,
    verts: FloatArray,
    gamma: float,
    dirs: FloatArray,
    radius: float,
    tol: float,
    level: float,
    max_iter: int,
    reuse: bool,
    feasible: np.ndarray,
    margin: FloatArray,
    witness: FloatArray,
    decided: np.ndarray,
    fallback: np.ndarray,
) -> None:
    """The prism test of every candidate (outputs written in place; the module docstring).

    Parameters
    ----------
    basis4 : (V, 4, 6) float
        Each candidate's wrenches ``E0..E3`` (:func:`planner.closure.coulomb.contact_basis`,
        soft).
    facets_t : (6, F) float
        Unit outward facet normals of the fixed cone, one per column, F >= 1.
    order : (F,) int
        Facets to try first for a single-facet rejection (a permutation, updated in place).
    verts : (m, 2) float
        The friction polygon's vertices, counter-clockwise, vertex ``j`` on edges ``j - 1`` and
        ``j``.
    gamma : float
        ``gamma'``, the half-height of the prism.
    dirs : (m, 2) float, radius : float
        The polygon as ``dirs @ x <= radius`` (edge ``j`` between vertices ``j`` and ``j + 1``).
    tol, level : float
        ``tol.strict`` and ``2 tol.strict``.
    max_iter : int
        Pivots allowed per program.
    reuse : bool
        Try the last accepted candidate's witness first on each candidate the probe does not
        reject (one wrench against every facet, stopping at the first that fails, where the
        vertex rules evaluate every facet at ``2 m + 1`` points): accepted there
        (``VERTEX_ACCEPT``) with that witness and its ``min_f h_f`` as the margin (a lower bound
        of the best vertex's).
    feasible : (V,) bool, margin : (V,) float, witness : (V, 3) float, decided : (V,) int8
        Outputs (``witness``: ``(x1, x2, s)``).
    fallback : (V,) bool
        Output: the candidates whose program the simplex did not finish (undecided, code 0).
    """
    # one piece: numba compiles the loop over candidates as a whole (frame, vertex rules, the
    # cutting-plane programs), as the hard kernel's scan; split, each piece is a call per candidate
    n_cand = basis4.shape[0]
    n_fac = facets_t.shape[1]
    m = verts.shape[0]
    n_probe = min(_PROBE, n_fac)
    h = np.empty((4, n_fac))
    lows = np.empty(2 * m)
    tops = np.empty(n_fac)
    in_cut = np.zeros(n_fac, dtype=np.bool_)
    cut_list = np.empty(n_fac, dtype=np.int64)
    y0, y1, y2, value = 0.0, 0.0, 0.0, 0.0
    cap = n_fac + m + 2
    rows = np.empty((cap, 4))
    rhs = np.empty(cap)
    lp_basis = np.empty(4, dtype=np.int64)
    z = np.empty(4)
    mat = np.empty((4, 4))
    vec = np.empty(4)
    lam = np.empty(4)
    d = np.empty(4)
    work = np.empty((4, 5))
    last = np.zeros(3)  # the last accepted candidate's witness
    have_last = False
    for i in range(n_cand):
        feasible[i] = False
        margin[i] = 0.0
        witness[i, 0] = 0.0
        witness[i, 1] = 0.0
        witness[i, 2] = 0.0
        fallback[i] = False
        # 1. a few facets in the adaptive order: most rejected candidates stop here
        rejected = False
        for q in range(n_probe):
            f = order[q]
            h0, h1, h2, h3 = 0.0, 0.0, 0.0, 0.0
            for k in range(6):
                h0 += basis4[i, 0, k] * facets_t[k, f]
                h1 += basis4[i, 1, k] * facets_t[k, f]
                h2 += basis4[i, 2, k] * facets_t[k, f]
                h3 += basis4[i, 3, k] * facets_t[k, f]
            top = -np.inf
            for j in range(m):
                top = max(top, h0 + verts[j, 0] * h1 + verts[j, 1] * h2)
            top += gamma * abs(h3)
            if top <= tol and h0 <= tol:
                rejected = True
                if q > 0:
                    order[q] = order[0]
                    order[0] = f
                break
        if rejected:
            decided[i] = FACET_REJECT
            continue
        if reuse and have_last:  # neighbouring candidates mostly accept at the same point
            low = _sample_value(basis4, i, facets_t, last, tol)
            if low > tol:
                feasible[i] = True
                margin[i] = low
                witness[i, 0], witness[i, 1], witness[i, 2] = last[0], last[1], last[2]
                decided[i] = VERTEX_ACCEPT
                continue
        # 2. every facet at the centre and the 2 m vertices (s = +gamma' first)
        for k in range(4):
            for f in range(n_fac):
                h[k, f] = 0.0
            for c in range(6):
                w = basis4[i, k, c]
                for f in range(n_fac):
                    h[k, f] += w * facets_t[c, f]
        # one pass over the polygon's vertices: each facet's largest value on P (at its
        # polygon part, ``tops``, plus ``gamma' |h3|``) and each vertex's least value over the
        # facets (``lows``: s = +gamma' first, then -gamma')
        for f in range(n_fac):
            tops[f] = -np.inf
        for j in range(m):
            vx, vy = verts[j, 0], verts[j, 1]
            up, down = np.inf, np.inf
            for f in range(n_fac):
                base = h[0, f] + vx * h[1, f] + vy * h[2, f]
                tops[f] = max(tops[f], base)
                up = min(up, base + gamma * h[3, f])
                down = min(down, base - gamma * h[3, f])
            lows[j] = up
            lows[m + j] = down
        # the single-facet rejection on every facet, in the adaptive order (h_f <= tol on all
        # of P and at its centre: no sample can accept)
        for q in range(n_probe, n_fac):
            f = order[q]
            if tops[f] + gamma * abs(h[3, f]) <= tol and h[0, f] <= tol:
                rejected = True
                order[q] = order[0]
                order[0] = f
                break
        if rejected:
            decided[i] = FACET_REJECT
            continue
        # the centre and the 2 m vertices: a witness with min_f h_f > tol accepts
        best_val = np.inf
        for f in range(n_fac):
            best_val = min(best_val, h[0, f])
        best_s = -1  # -1: the centre
        for j in range(2 * m):
            if lows[j] > best_val:
                best_val = lows[j]
                best_s = j
        if best_val > tol:
            feasible[i] = True
            margin[i] = best_val
            if best_s >= 0:
                p = best_s % m
                witness[i, 0] = verts[p, 0]
                witness[i, 1] = verts[p, 1]
                witness[i, 2] = gamma if best_s < m else -gamma
            decided[i] = VERTEX_ACCEPT
            last[0], last[1], last[2] = witness[i, 0], witness[i, 1], witness[i, 2]
            have_last = True
            continue
        for f in range(n_fac):
            if tops[f] + gamma * abs(h[3, f]) <= tol:
                rejected = True  # h_f <= tol on all of P (not at the centre: rounding)
                break
        if rejected:
            decided[i] = FACET_REJECT
            continue
        # 3. the program, by cutting planes: P's rows, then the facets least at P's vertices,
        # then each round the facet least at the program's optimum
        n_rows = 0
        for j in range(m):
            rows[n_rows, 0] = dirs[j, 0]
            rows[n_rows, 1] = dirs[j, 1]
            rows[n_rows, 2] = 0.0
            rows[n_rows, 3] = 0.0
            rhs[n_rows] = radius
            n_rows += 1
        for sign in (1.0, -1.0):
            rows[n_rows, 0] = 0.0
            rows[n_rows, 1] = 0.0
            rows[n_rows, 2] = sign
            rows[n_rows, 3] = 0.0
            rhs[n_rows] = gamma
            n_rows += 1
        n_cut = 0
        for j in range(2 * m):
            p = j % m
            sj = gamma if j < m else -gamma
            low, f = np.inf, 0
            for g in range(n_fac):
                v = h[0, g] + verts[p, 0] * h[1, g] + verts[p, 1] * h[2, g] + sj * h[3, g]
                if v < low:
                    low, f = v, g
            if not in_cut[f]:
                in_cut[f] = True
                cut_list[n_cut] = f
                n_cut += 1
                n_rows = _put_facet(h, f, rows, rhs, n_rows)
        start = best_s if best_s >= 0 else 0
        p = start % m
        verdict = 0
        for _ in range(n_fac + 1):
            # start: P's best vertex, t its least value over the cuts so far
            z[0], z[1] = verts[p, 0], verts[p, 1]
            z[2] = gamma if start < m else -gamma
            low, low_row = np.inf, 0
            for a in range(m + 2, n_rows):
                v = rhs[a] - (rows[a, 0] * z[0] + rows[a, 1] * z[1] + rows[a, 2] * z[2])
                if v < low:
                    low, low_row = v, a
            z[3] = low
            lp_basis[0] = low_row
            lp_basis[1] = (p - 1 + m) % m
            lp_basis[2] = p
            lp_basis[3] = m + (0 if start < m else 1)
            if not _simplex(rows, rhs, n_rows, lp_basis, z, max_iter, mat, vec, lam, d, work):
                break
            t_opt = z[3]
            if not t_opt > level:
                verdict = CLIP_REJECT  # a relaxation's optimum bounds the program's
                break
            # the point, put back into P against the walk's rounding, and its least facet
            y0, y1, y2 = z[0], z[1], min(max(z[2], -gamma), gamma)
            over = 0.0
            for j in range(m):
                over = max(over, (dirs[j, 0] * y0 + dirs[j, 1] * y1) / radius)
            if over > 1.0:
                y0, y1 = y0 / over, y1 / over
            value, worst_f = np.inf, 0
            for f in range(n_fac):
                v = h[0, f] + y0 * h[1, f] + y1 * h[2, f] + y2 * h[3, f]
                if v < value:
                    value, worst_f = v, f
            if value >= t_opt - _CUT_EPS * (1.0 + abs(t_opt)):
                # every facet holds at the relaxation's optimum: the program's optimum
                verdict = CLIP_ACCEPT if value > tol else CLIP_REJECT
                break
            if in_cut[worst_f]:
                break  # a cut already in the program is violated: rounding; HiGHS decides
            in_cut[worst_f] = True
            cut_list[n_cut] = worst_f
            n_cut += 1
            n_rows = _put_facet(h, worst_f, rows, rhs, n_rows)
        for a in range(n_cut):
            in_cut[cut_list[a]] = False
        if verdict == 0:
            fallback[i] = True
            decided[i] = 0
        elif verdict == CLIP_ACCEPT:
            feasible[i] = True
            margin[i] = value
            witness[i, 0] = y0
            witness[i, 1] = y1
            witness[i, 2] = y2
            decided[i] = CLIP_ACCEPT
            last[0], last[1], last[2] = y0, y1, y2
            have_last = True
        else:
            decided[i] = CLIP_REJECT


_kernel = KernelSet(
    globals(), ("_solve4", "_simplex", "_put_facet", "_sample_value"), ("_prism_scan",)
)


def prism_scan(*args: Any) -> None:
    """Compiled :func:`_prism_scan` (same arguments)."""
    _kernel("_prism_scan")(*args)


_WARM = [False]
_WARM_LOCK = threading.Lock()


def ready() -> bool:
    """The kernel is compiled (or loaded): :func:`warm_up` ran in this process."""
    return _WARM[0]


def warm_up() -> None:
    """Compile (or load from the cache) the kernel, once per process; cheap afterwards."""
    if _WARM[0]:
        return
    with _WARM_LOCK:
        if _WARM[0]:
            return
        theta = 2.0 * np.pi * np.arange(6) / 6
        verts = 0.5 * np.stack([np.cos(theta), np.sin(theta)], axis=1)
        phi = theta + np.pi / 6
        dirs = np.stack([np.cos(phi), np.sin(phi)], axis=1)
        basis4 = np.zeros((2, 4, 6))
        basis4[:, 0, 0] = 1.0
        basis4[:, 3, 3] = 1.0
        facets_t = np.ascontiguousarray(np.eye(6)[:, :2])
        prism_scan(
            basis4,
            facets_t,
            np.arange(2, dtype=np.int64),
            verts,
            0.1,
            dirs,
            0.5 * np.cos(np.pi / 6),
            1e-9,
            2e-9,
            100,
            True,
            np.zeros(2, dtype=np.bool_),
            np.zeros(2),
            np.zeros((2, 3)),
            np.zeros(2, dtype=np.int8),
            np.zeros(2, dtype=np.bool_),
        )
        _WARM[0] = True
