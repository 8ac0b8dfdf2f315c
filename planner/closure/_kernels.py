"""Compiled per-candidate kernels (numba) for the exact n-th finger test.

The exact test (:mod:`planner.closure.exact`) decides each candidate on a tiny 2D problem: the
affine
functions ``h_f(x) = a_f . g(x)`` of the fixed cone's facets over the friction polygon ``Q``.
In numpy every step is a pass over a ``(candidates, samples, facets)`` array and the polygon
clipping is a Python loop over rounds; here one compiled loop per candidate builds its contact
frame, evaluates the facets in an adaptive order (the facet that rejected the previous candidate
first: neighbouring candidates are mostly rejected by the same facet, so a rejected candidate
usually costs one facet), and clips its polygon only when the vertex checks leave it undecided.
The rules and the arithmetic are the numpy path's
(:func:`planner.closure.exact._exact_test_numpy`), so
the verdicts are the same; the tests cross-check both on seeded inputs.

Compilation: ``cache=True`` stores the machine code next to this file or, where that is not
writable, in ``NUMBA_CACHE_DIR`` or the user cache directory (the container sets
``NUMBA_CACHE_DIR`` to a directory on its tmpfs). Where no directory is writable the kernels
compile without a cache. :func:`warm_up` compiles (or loads) them: the service calls it when its
planning processes start, so no request pays for the JIT.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from planner import _aot
from planner._types import FloatArray, IntArray
from planner.closure.verdict import DecidedBy

logger = logging.getLogger(__name__)

#: facets tried one by one (adaptive order) before all are evaluated together
_PROBE = 4

#: values of ``ExactOutcome.decided_by`` (plain ints for the compiled kernel), which
#: :mod:`planner.closure.exact` uses too
DECISIONS = tuple(
    int(d)
    for d in (
        DecidedBy.EXACT_VERTEX,
        DecidedBy.EXACT_CLIP,
        DecidedBy.FACET_REJECT,
        DecidedBy.CLIP_REJECT,
    )
)
VERTEX_ACCEPT, CLIP_ACCEPT, FACET_REJECT, CLIP_REJECT = DECISIONS


def _jit(func: Callable[..., Any]) -> Callable[..., Any]:
    """``numba.njit(cache=True)``, or without a cache when no cache directory is writable."""
    import numba  # imported on first use: processes that never run a kernel do not load LLVM

    try:
        return numba.njit(cache=True, nogil=True, error_model="numpy")(func)
    except RuntimeError as exc:  # "cannot cache function ...: no locator available"
        logger.info("numba cache unavailable (%s); compiling without a cache", exc)
        return numba.njit(cache=False, nogil=True, error_model="numpy")(func)


def kernel_input(value: Any, dtype: Any = np.float64) -> Any:
    """``value`` as a C-contiguous, writeable array of ``dtype`` (copied only when it is not
    one): the signature the kernels were warmed up with (a read-only array would compile anew).
    An array that already is one is returned at the cost of a few attribute reads (``np.require``
    costs some microseconds even then, and the kernels' callers pass a dozen arrays a query)."""
    if (
        type(value) is np.ndarray
        and value.dtype == dtype
        and value.flags.c_contiguous
        and value.flags.writeable
    ):
        return value
    return np.require(value, dtype=dtype, requirements=["C", "W"])


class KernelSet:
    """The compiled kernels of one kernel module, wrapped on first use: the module's helpers
    first (its kernels call them through the module's globals, which then hold the compiled
    helpers), then its kernels; numba compiles each, or loads it from its cache, at its first
    call. Thread-safe. A kernel may call only helpers of its own file: numba's cache of a
    kernel notices edits of that file only.

    Parameters
    ----------
    namespace : dict
        The module's ``globals()``.
    helpers, kernels : tuple of str
        The names of its helpers and of its kernels.
    """

    def __init__(
        self, namespace: dict[str, Any], helpers: tuple[str, ...], kernels: tuple[str, ...]
    ) -> None:
        self._namespace = namespace
        self._helpers = helpers
        self._kernels = kernels
        self._lock = threading.Lock()
        #: the compiled kernels by name (empty before the first call)
        self.compiled: dict[str, Callable[..., Any]] = {}

    def __call__(self, name: str) -> Callable[..., Any]:
        """The compiled kernel ``name``."""
        compiled = self.compiled.get(name)
        if compiled is None:
            with self._lock:
                if not self.compiled:
                    self._compile()
                compiled = self.compiled[name]
        return compiled

    def _compile(self) -> None:
        if not _aot.numba_available():  # the container image: the kernels its build compiled
            module = self._namespace["__name__"]
            self.compiled.update({k: _aot.compiled(module, k) for k in self._kernels})
            return
        for helper in self._helpers:
            self._namespace[helper] = _jit(self._namespace[helper])
        for kernel in self._kernels:
            self.compiled[kernel] = _jit(self._namespace[kernel])


_kernel = KernelSet(
    globals(),
    ("_frame", "_facet_values", "_frame_h", "_clip_poly", "_pick_row", "_cut", "_vertex_min"),
    ("_exact_scan", "_min_friction_scan", "_transplant_scan"),
)


def _exact_scan(
    points: FloatArray,
    normals: FloatArray,
    center: FloatArray,
    rho: float,
    facets_t: FloatArray,
    order: IntArray,
    verts: FloatArray,
    tol: float,
    level: float,
    feasible: np.ndarray,
    margin: FloatArray,
    witness: FloatArray,
    decided: np.ndarray,
) -> None:
    """The exact test of every candidate (outputs written in place; see the module docstring).

    Parameters
    ----------
    points, normals : (V, 3) float
        Candidates (metres) and their outward unit normals.
    center : (3,) float, metres
    rho : float, metres
    facets_t : (6, F) float
        Unit outward facet normals of the fixed cone, one per column, F >= 1.
    order : (F,) int
        Facets to try first for a single-facet rejection, first to last (a permutation; it is
        updated in place: the last rejecting facet moves to the front).
    verts : (m, 2) float
        Vertices of the friction polygon, counter-clockwise.
    tol, level : float
        ``tol.strict`` and the clipping level ``2 tol.strict``.
    feasible : (V,) bool, margin : (V,) float, witness : (V, 2) float, decided : (V,) int8
        Outputs.
    """
    # one piece: the compiled numba loop over candidates (frame, facet order, vertex checks,
    # clip), whose decision path tests/test_planner/closure/test_kernels.py compares step by step
    # with the numpy path; splitting a JIT kernel changes what numba compiles, so it waits for
    # a measured change
    n_cand = points.shape[0]
    n_fac = facets_t.shape[1]
    m = verts.shape[0]
    n_probe = min(_PROBE, n_fac)
    h = np.empty((3, n_fac))
    vmax = np.empty(n_fac)
    vmin = np.empty(n_fac)
    vals = np.empty((m, n_fac))
    cap = m + n_fac + 2
    poly = np.empty((cap, 2))
    nxt_poly = np.empty((cap, 2))
    rows = np.empty(n_fac, dtype=np.int64)
    row_min = np.empty(n_fac)
    frame = np.empty((3, 6))
    for i in range(n_cand):
        _frame(points[i], normals[i], center, rho, frame)
        feasible[i] = False
        margin[i] = 0.0
        witness[i, 0] = 0.0
        witness[i, 1] = 0.0
        # 1. a few facets in the adaptive order: most rejected candidates stop here
        rejected = False
        for q in range(n_probe):
            f = order[q]
            h0, h1, h2 = 0.0, 0.0, 0.0
            for d in range(6):
                h0 += frame[0, d] * facets_t[d, f]
                h1 += frame[1, d] * facets_t[d, f]
                h2 += frame[2, d] * facets_t[d, f]
            top = -np.inf
            for j in range(m):
                v = h0 + verts[j, 0] * h1 + verts[j, 1] * h2
                if v > top:
                    top = v
            if top <= tol and h0 <= tol:
                # h_f <= tol on all of Q and at its centre: no sample can accept either
                rejected = True
                if q > 0:
                    order[q] = order[0]
                    order[0] = f
                break
        if rejected:
            decided[i] = FACET_REJECT
            continue
        # 2. every facet (loops over facets, which vectorise), then the same single-facet test
        _facet_values(frame, facets_t, h)
        for f in range(n_fac):
            vmax[f] = -np.inf
            vmin[f] = np.inf
        for j in range(m):
            vx, vy = verts[j, 0], verts[j, 1]
            for f in range(n_fac):
                v = h[0, f] + vx * h[1, f] + vy * h[2, f]
                vals[j, f] = v
                vmax[f] = max(vmax[f], v)
                vmin[f] = min(vmin[f], v)
        any_reject = False
        for q in range(n_fac):
            f = order[q]
            if vmax[f] <= tol:
                any_reject = True
                if h[0, f] <= tol:
                    rejected = True
                    if q > 0:
                        order[q] = order[0]
                        order[0] = f
                    break
        if rejected:
            decided[i] = FACET_REJECT
            continue
        # 3. the centre and the vertices of Q: a witness with min_f h_f > tol accepts
        best_val = -np.inf
        best_s = 0
        for s_idx in range(m + 1):
            # the vertices' values were kept from step 2 (the same sums, so the same floats)
            worst = np.inf
            if s_idx == 0:
                for f in range(n_fac):
                    worst = min(worst, h[0, f])
            else:
                for f in range(n_fac):
                    worst = min(worst, vals[s_idx - 1, f])
            if worst > best_val:
                best_val = worst
                best_s = s_idx
        if best_val > tol:
            feasible[i] = True
            margin[i] = best_val
            if best_s > 0:
                witness[i, 0] = verts[best_s - 1, 0]
                witness[i, 1] = verts[best_s - 1, 1]
            decided[i] = VERTEX_ACCEPT
            continue
        if any_reject:
            decided[i] = FACET_REJECT
            continue
        # 4. clip Q by h_f >= level over the facets not satisfied on all of Q, most violated
        # first (planner.closure.exact.clip_polygons)
        count = _clip_poly(h, verts, level, poly, nxt_poly, rows, row_min, vmin)
        if count == 0:
            decided[i] = CLIP_REJECT
            continue
        weight = 1.0 / count
        c1, c2 = 0.0, 0.0
        for j in range(count):
            c1 += weight * poly[j, 0]
            c2 += weight * poly[j, 1]
        value = np.inf
        for f in range(n_fac):
            v = h[0, f] + c1 * h[1, f] + c2 * h[2, f]
            if v < value:
                value = v
        if value > tol:
            feasible[i] = True
            margin[i] = value
            witness[i, 0] = c1
            witness[i, 1] = c2
            decided[i] = CLIP_ACCEPT
        else:
            decided[i] = CLIP_REJECT


def _facet_values(frame: FloatArray, facets_t: FloatArray, h: FloatArray) -> None:
    """(3, F) ``h``: each facet's affine function on the friction polygon, ``h[k, f] =
    frame[k] . facets_t[:, f]`` (the facets innermost, so the loop vectorises)."""
    n_fac = facets_t.shape[1]
    for k in range(3):
        for f in range(n_fac):
            h[k, f] = 0.0
        for d in range(6):
            w = frame[k, d]
            for f in range(n_fac):
                h[k, f] += w * facets_t[d, f]


def _clip_poly(
    h: FloatArray,
    verts: FloatArray,
    level: float,
    poly: FloatArray,
    nxt_poly: FloatArray,
    rows: IntArray,
    row_min: FloatArray,
    vmin: FloatArray,
) -> int:
    """Clip the polygon ``verts`` by ``h[0, f] + h[1, f] x1 + h[2, f] x2 >= level`` for every
    facet ``f`` (:func:`planner.closure.exact.clip_polygons` for one candidate): the facets not
    satisfied at every vertex (``vmin`` (F,): each facet's minimum over the vertices, from
    :func:`_vertex_min`), each round the one the current polygon violates most (ties to the
    least ``vmin``, then to the first facet: the order of a stable sort by ``vmin``), by
    Sutherland-Hodgman, until every one holds or the polygon is empty. The first round needs no
    evaluation (the polygon is still ``Q``: the values are ``vmin``).

    A facet that holds on the current polygon with room to spare (by more than a guard of
    ``1e-9`` of its values' scale, far above the rounding of the cuts) holds on every later,
    smaller polygon, so it could never be the one picked: it is dropped from the scan (the
    picks, and so the polygon, are the same as with every facet scanned each round).

    Writes the polygon to ``poly`` (counter-clockwise) and returns its vertex count (0: empty).
    ``nxt_poly``, ``rows``, ``row_min`` are scratch arrays (at least ``m + F + 2`` rows for the
    polygons, ``F`` for the others).
    """
    n_fac = h.shape[1]
    m = verts.shape[0]
    radius = 0.0
    for j in range(m):
        radius = max(radius, abs(verts[j, 0]) + abs(verts[j, 1]))
    n_rows = 0
    for f in range(n_fac):
        if vmin[f] < level:
            rows[n_rows] = f
            row_min[n_rows] = vmin[f]
            n_rows += 1
    # The old order (rows sorted by their minimum over Q, stably, and the first of the most
    # violated picked each round) without the sort: a pick is the least current value, ties
    # to the least minimum over Q, then to the first facet (the rows stay in facet order).
    count = m
    for j in range(m):
        poly[j, 0] = verts[j, 0]
        poly[j, 1] = verts[j, 1]
    # the first pick needs no evaluation: the polygon is still Q, each row's least value its
    # row_min (no rows: pick -1)
    pick, pick_val = -1, np.inf
    for a in range(n_rows):
        if row_min[a] < pick_val:
            pick, pick_val = a, row_min[a]
    while pick >= 0 and pick_val < level:
        f = rows[pick]
        for a in range(pick, n_rows - 1):  # used once: out of the scan, the order kept
            rows[a] = rows[a + 1]
            row_min[a] = row_min[a + 1]
        n_rows -= 1
        count = _cut(h, f, level, poly, nxt_poly, count)
        if count == 0:
            break
        pick, pick_val, n_rows = _pick_row(h, poly, count, level, radius, rows, row_min, n_rows)
    return count


def _pick_row(
    h: FloatArray,
    poly: FloatArray,
    count: int,
    level: float,
    radius: float,
    rows: IntArray,
    row_min: FloatArray,
    n_rows: int,
) -> tuple[int, float, int]:
    """One round of :func:`_clip_poly`: the row the polygon ``poly[:count]`` violates most
    (ties to the least ``row_min``, then to the first), as ``(index, value, rows left)``; the
    rows that hold with room to spare are dropped (``rows``, ``row_min`` compacted in order; the
    index is -1 when the least value is such a row's, which is then >= ``level``)."""
    pick = -1
    pick_val = np.inf
    pick_min = np.inf
    keep = 0
    for a in range(n_rows):
        f = rows[a]
        low = np.inf
        for j in range(count):
            v = h[0, f] + poly[j, 0] * h[1, f] + poly[j, 1] * h[2, f]
            if v < low:
                low = v
        guard = 1e-9 * (abs(h[0, f]) + radius * (abs(h[1, f]) + abs(h[2, f])))
        kept = low < level + guard
        if low < pick_val or (low == pick_val and row_min[a] < pick_min):
            pick_val, pick_min = low, row_min[a]
            pick = keep if kept else -1
        if kept:
            rows[keep] = f
            row_min[keep] = row_min[a]
            keep += 1
    return pick, pick_val, keep


def _cut(
    h: FloatArray, f: int, level: float, poly: FloatArray, nxt_poly: FloatArray, count: int
) -> int:
    """Clip ``poly[:count]`` (counter-clockwise) by ``h[0, f] + h[1, f] x1 + h[2, f] x2 >=
    level`` in place (Sutherland-Hodgman, ``nxt_poly`` scratch); returns the new count."""
    new_count = 0
    for j in range(count):
        jn = j + 1 if j + 1 < count else 0
        s0 = h[0, f] + poly[j, 0] * h[1, f] + poly[j, 1] * h[2, f] - level
        s1 = h[0, f] + poly[jn, 0] * h[1, f] + poly[jn, 1] * h[2, f] - level
        inside = s0 >= 0.0
        if inside:
            nxt_poly[new_count, 0] = poly[j, 0]
            nxt_poly[new_count, 1] = poly[j, 1]
            new_count += 1
        if inside != (s1 >= 0.0):
            t = s0 / (s0 - s1)
            nxt_poly[new_count, 0] = poly[j, 0] + t * (poly[jn, 0] - poly[j, 0])
            nxt_poly[new_count, 1] = poly[j, 1] + t * (poly[jn, 1] - poly[j, 1])
            new_count += 1
    for j in range(new_count):
        poly[j, 0] = nxt_poly[j, 0]
        poly[j, 1] = nxt_poly[j, 1]
    return new_count


def _vertex_min(h: FloatArray, verts: FloatArray, vmin: FloatArray) -> None:
    """(F,) ``vmin``: each facet's affine function ``h[0, f] + h[1, f] x1 + h[2, f] x2`` at its
    least over the vertices ``verts`` (m, 2) of the polygon."""
    for f in range(h.shape[1]):
        low = np.inf
        for j in range(verts.shape[0]):
            v = h[0, f] + verts[j, 0] * h[1, f] + verts[j, 1] * h[2, f]
            if v < low:
                low = v
        vmin[f] = low


def _frame_h(
    point: FloatArray,
    normal: FloatArray,
    center: FloatArray,
    rho: float,
    facets_t: FloatArray,
    frame: FloatArray,
    h: FloatArray,
) -> None:
    """The wrenches of ``n_in``, ``t1``, ``t2`` at one contact (``frame``, (3, 6)) and every
    facet's affine function on the friction polygon (``h``, (3, F))."""
    _frame(point, normal, center, rho, frame)
    _facet_values(frame, facets_t, h)


def _frame(
    point: FloatArray, normal: FloatArray, center: FloatArray, rho: float, frame: FloatArray
) -> None:
    """(3, 6) ``frame``: the wrenches of the unit forces ``n_in``, ``t1``, ``t2`` at ``point``
    (the contact frame of :func:`planner.closure.wrenches.contact_frames`)."""
    nx, ny, nz = -normal[0], -normal[1], -normal[2]
    if abs(nx) >= 0.9:
        ax, ay, az = 0.0, 1.0, 0.0
    else:
        ax, ay, az = 1.0, 0.0, 0.0
    t1x = ny * az - nz * ay
    t1y = nz * ax - nx * az
    t1z = nx * ay - ny * ax
    length = math.sqrt(t1x * t1x + t1y * t1y + t1z * t1z)
    t1x, t1y, t1z = t1x / length, t1y / length, t1z / length
    t2x = ny * t1z - nz * t1y
    t2y = nz * t1x - nx * t1z
    t2z = nx * t1y - ny * t1x
    rx = point[0] - center[0]
    ry = point[1] - center[1]
    rz = point[2] - center[2]
    for k in range(3):
        if k == 0:
            fx, fy, fz = nx, ny, nz
        elif k == 1:
            fx, fy, fz = t1x, t1y, t1z
        else:
            fx, fy, fz = t2x, t2y, t2z
        frame[k, 0] = fx
        frame[k, 1] = fy
        frame[k, 2] = fz
        frame[k, 3] = (ry * fz - rz * fy) / rho
        frame[k, 4] = (rz * fx - rx * fz) / rho
        frame[k, 5] = (rx * fy - ry * fx) / rho


def _min_friction_scan(
    points: FloatArray,
    normals: FloatArray,
    center: FloatArray,
    rho: float,
    facets_t: FloatArray,
    verts: FloatArray,
    rays: FloatArray,
    sides: FloatArray,
    friction: float,
    level: float,
    out: FloatArray,
) -> None:
    """:func:`planner.closure.exact.min_friction` per candidate (``out`` (V,) written in place): the
    least gauge of the unit polygon over ``R = {x in Q : h_f(x) >= level}``, at a vertex of
    ``R`` or where an edge of ``R`` crosses a ray through a vertex of the unit polygon; 0 when
    ``R`` holds the origin, nan when ``R`` is empty.

    ``facets_t`` (6, F): the facet normals as columns; ``verts`` (m, 2): ``Q`` (circumradius
    ``friction``); ``rays`` (m, 2): the unit polygon's
    vertices; ``sides`` (m, 2): its edge normals scaled so that the gauge is ``max x . side``.
    """
    n_fac = facets_t.shape[1]
    m = verts.shape[0]
    h = np.empty((3, n_fac))
    cap = m + n_fac + 2
    poly = np.empty((cap, 2))
    nxt_poly = np.empty((cap, 2))
    rows = np.empty(n_fac, dtype=np.int64)
    row_min = np.empty(n_fac)
    vmin = np.empty(n_fac)
    frame = np.empty((3, 6))
    for i in range(points.shape[0]):
        _frame_h(points[i], normals[i], center, rho, facets_t, frame, h)
        origin = np.inf
        for f in range(n_fac):
            if h[0, f] < origin:
                origin = h[0, f]
        if origin >= level:
            out[i] = 0.0
            continue
        _vertex_min(h, verts, vmin)
        count = _clip_poly(h, verts, level, poly, nxt_poly, rows, row_min, vmin)
        if count == 0:
            out[i] = np.nan
            continue
        best = np.inf
        for j in range(count):
            px, py = poly[j, 0], poly[j, 1]
            gauge = -np.inf
            for k in range(m):
                g = px * sides[k, 0] + py * sides[k, 1]
                if g > gauge:
                    gauge = g
            if gauge < best:
                best = gauge
            jn = j + 1 if j + 1 < count else 0
            ex, ey = poly[jn, 0] - px, poly[jn, 1] - py
            for r in range(m):
                dx, dy = rays[r, 0], rays[r, 1]
                d_x_p = dx * py - dy * px
                d_x_e = dx * ey - dy * ex
                if d_x_e == 0.0:
                    continue
                t = -d_x_p / d_x_e
                if not (t >= 0.0 and t <= 1.0):
                    continue
                cx, cy = px + t * ex, py + t * ey
                gauge = -np.inf
                for k in range(m):
                    g = cx * sides[k, 0] + cy * sides[k, 1]
                    if g > gauge:
                        gauge = g
                if gauge < best:
                    best = gauge
        out[i] = min(max(best, 0.0), friction)


def _transplant_scan(
    fixed: FloatArray,
    cand: FloatArray,
    rows: IntArray,
    facets: IntArray,
    n_fixed: int,
    ridge: float,
    out: FloatArray,
) -> None:
    """Epsilon upper bounds from transplanted facets
    (:func:`planner.pipeline.ranking._transplanted_bounds`;
    ``out`` (R,) written in place).

    For candidate ``rows[r]`` and each facet (6 indices: ``< n_fixed`` a fixed wrench, else
    the candidate's own wrench ``index - n_fixed``), the unit normal ``u`` of the hyperplane
    ``p . x = 1`` through those 6 points (solved with ``ridge`` on the diagonal, partial
    pivoting) gives the bound ``max(h_W(u), h_c(u))``; the least over the facets is kept (inf
    when every system is singular). Any unit ``u`` gives a valid bound, so the solve need not be
    exact.
    """
    n_w = fixed.shape[0]
    m = cand.shape[1]
    a = np.empty((6, 7))
    x = np.empty(6)
    for r_i in range(rows.shape[0]):
        c = rows[r_i]
        best = np.inf
        for f in range(facets.shape[0]):
            for i in range(6):
                idx = facets[f, i]
                for d in range(6):
                    if idx < n_fixed:
                        a[i, d] = fixed[idx, d]
                    else:
                        a[i, d] = cand[c, idx - n_fixed, d]
                a[i, i] += ridge
                a[i, 6] = 1.0
            ok = True
            for col in range(6):
                piv = col
                big = abs(a[col, col])
                for row in range(col + 1, 6):
                    if abs(a[row, col]) > big:
                        big = abs(a[row, col])
                        piv = row
                if not big > 0.0:
                    ok = False
                    break
                if piv != col:
                    for d in range(7):
                        a[col, d], a[piv, d] = a[piv, d], a[col, d]
                for row in range(col + 1, 6):
                    factor = a[row, col] / a[col, col]
                    for d in range(col, 7):
                        a[row, d] -= factor * a[col, d]
            if not ok:
                continue
            for i in range(5, -1, -1):
                s = a[i, 6]
                for d in range(i + 1, 6):
                    s -= a[i, d] * x[d]
                x[i] = s / a[i, i]
            length = 0.0
            for d in range(6):
                length += x[d] * x[d]
            length = math.sqrt(length)
            if not (length > 0.0 and length < np.inf):
                continue
            hf = -np.inf
            for n in range(n_w):
                s = 0.0
                for d in range(6):
                    s += x[d] * fixed[n, d]
                if s > hf:
                    hf = s
            hc = -np.inf
            for j in range(m):
                s = 0.0
                for d in range(6):
                    s += x[d] * cand[c, j, d]
                if s > hc:
                    hc = s
            value = max(hf, hc) / length
            if value < best:
                best = value
        out[r_i] = best


def exact_scan(*args: Any) -> None:
    """Compiled :func:`_exact_scan` (same arguments)."""
    _kernel("_exact_scan")(*args)


def min_friction_scan(*args: Any) -> None:
    """Compiled :func:`_min_friction_scan` (same arguments)."""
    _kernel("_min_friction_scan")(*args)


def transplant_scan(*args: Any) -> None:
    """Compiled :func:`_transplant_scan` (same arguments)."""
    _kernel("_transplant_scan")(*args)


_WARM = [False]
_WARM_LOCK = threading.Lock()


def warm_up() -> None:
    """Compile (or load from the cache) every kernel, once per process; cheap afterwards."""
    if _WARM[0]:
        return
    with _WARM_LOCK:
        if _WARM[0]:
            return
        theta = 2.0 * np.pi * np.arange(6) / 6
        verts = 0.5 * np.stack([np.cos(theta), np.sin(theta)], axis=1)
        pts = np.array([[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]])
        out = (
            np.zeros(2, dtype=np.bool_),
            np.zeros(2),
            np.zeros((2, 2)),
            np.zeros(2, dtype=np.int8),
        )
        facets_t = np.ascontiguousarray(np.eye(6)[:, :2])  # (6, F): two facets as columns
        exact_scan(pts, pts * 10, np.zeros(3), 0.1, facets_t, np.arange(2), verts, 1e-9, 2e-9, *out)
        min_friction_scan(
            pts,
            pts * 10,
            np.zeros(3),
            0.1,
            facets_t,
            verts,
            verts * 2,
            verts * 2,
            0.5,
            2e-9,
            np.zeros(2),
        )
        transplant_scan(
            np.eye(6),
            np.ones((2, 3, 6)),
            np.arange(2),
            np.array([[0, 1, 2, 3, 4, 6]]),
            6,
            1e-12,
            np.zeros(2),
        )
        _WARM[0] = True
