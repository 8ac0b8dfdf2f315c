"""Incremental convex hulls (beneath-beyond) for the epsilon ranking, compiled with numba.

Every grasp the ranking scores is "the fixed contacts + one candidate": the same ``N`` fixed
wrenches plus the candidate's ``m``. qhull builds each hull of ``N + m`` points from nothing
(about 2.4 ms for 32 points in 6D, most of it for the facets of the fixed part, which are the
same every time). Here the fixed hull is built once per fixed wrench set and each candidate's
``m`` points are inserted into a copy of it (beneath-beyond): only the facets the candidate
changes are made.

The hull is simplicial, with facets ``n . x <= b`` (``n`` a unit outward normal) and, for
every facet, its neighbour across the ridge opposite each of its vertices. A point is inserted
when it lies beyond some facet by more than ``tol``; the facets it sees, and those it is
coplanar with (within ``tol``), are replaced by the cone from the point over the horizon (the
ridges between them and the rest). Treating coplanar facets as seen keeps the new facets away
from degenerate ones: the ``m`` edge wrenches of one contact lie on a plane (a 2-flat), and a
facet through three of them contains all ``m``, so the next one of them is coplanar with it
rather than beyond it.

Nothing is trusted that was not checked: the new facets must pair up along every new ridge
(the surface stays closed), every facet must be well conditioned, and at the end every point
must lie below every facet within ``tol``. A closed surface of facets that all support the
points is the hull's boundary, so its smallest offset is the epsilon (to within ``tol``). Any
failed check returns a status, and the caller falls back on qhull.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner._types import FloatArray, IntArray
from planner.closure._kernels import jit

#: status codes of the kernels
OK, RANK_DEFICIENT, OPEN_SURFACE, ILL_CONDITIONED, NOT_SUPPORTING, OVERFLOW = 0, 1, 2, 3, 4, 5

#: smallest pivot ratio accepted for a facet's hyperplane
_MIN_PIVOT = 1e-9


def _hyperplane(pts: Any, ids: Any, interior: Any, out_n: Any, a: Any, x: Any, perm: Any) -> Any:
    """Unit normal (into ``out_n``) and offset of the hyperplane through ``pts[ids]`` (6 points
    in 6D), oriented away from ``interior``; returns ``(offset, pivot ratio)``. ``a`` (5, 6),
    ``x`` (6,) and ``perm`` (6,) are scratch space."""
    for r in range(5):
        for c in range(6):
            a[r, c] = pts[ids[r + 1], c] - pts[ids[0], c]
    for c in range(6):
        perm[c] = c
    first = 0.0
    last = 0.0
    for r in range(5):
        bi = r
        bj = r
        best = -1.0
        for i in range(r, 5):
            for j in range(r, 6):
                v = abs(a[i, j])
                if v > best:
                    best = v
                    bi = i
                    bj = j
        if bi != r:
            for c in range(6):
                t = a[r, c]
                a[r, c] = a[bi, c]
                a[bi, c] = t
        if bj != r:
            for i in range(5):
                t = a[i, r]
                a[i, r] = a[i, bj]
                a[i, bj] = t
            t2 = perm[r]
            perm[r] = perm[bj]
            perm[bj] = t2
        piv = a[r, r]
        if r == 0:
            first = abs(piv)
        last = abs(piv)
        if piv == 0.0:
            return 0.0, 0.0
        for i in range(r + 1, 5):
            f = a[i, r] / piv
            if f != 0.0:
                for c in range(r, 6):
                    a[i, c] -= f * a[r, c]
    x[5] = 1.0
    for r in range(4, -1, -1):
        s = a[r, 5]
        for c in range(r + 1, 5):
            s += a[r, c] * x[c]
        x[r] = -s / a[r, r]
    norm = 0.0
    for c in range(6):
        norm += x[c] * x[c]
    norm = np.sqrt(norm)
    for c in range(6):
        out_n[perm[c]] = x[c] / norm
    off = 0.0
    zi = 0.0
    for c in range(6):
        off += out_n[c] * pts[ids[0], c]
        zi += out_n[c] * interior[c]
    if zi > off:
        for c in range(6):
            out_n[c] = -out_n[c]
        off = -off
    return off, (last / first if first > 0 else 0.0)


def _simplex(pts: Any, n_use: int, tol: float, chosen: Any) -> bool:
    """Seven affinely independent points of ``pts[:n_use]`` (greedy: each the farthest from
    the span of those before) into ``chosen``; False when the points span less than 6D."""
    basis = np.zeros((6, 6))
    # first: the point farthest from the centroid
    cen = np.zeros(6)
    for i in range(n_use):
        for c in range(6):
            cen[c] += pts[i, c] / n_use
    best = -1.0
    for i in range(n_use):
        d = 0.0
        for c in range(6):
            d += (pts[i, c] - cen[c]) ** 2
        if d > best:
            best = d
            chosen[0] = i
    o = chosen[0]
    for k in range(6):
        best = -1.0
        bi = -1
        resid = np.zeros(6)
        for i in range(n_use):
            v = pts[i] - pts[o]
            for j in range(k):
                v = v - (v @ basis[j]) * basis[j]
            d = np.sqrt(v @ v)
            if d > best:
                best = d
                bi = i
                resid[:] = v
        if best <= tol:
            return False
        chosen[k + 1] = bi
        basis[k] = resid / best
    return True


def _build(pts: Any, n_use: int, tol: float, cap: int) -> Any:
    """The hull of ``pts[:n_use]``: (status, verts, normals, offsets, neighbours, alive, count,
    interior)."""
    verts = np.full((cap, 6), -1, dtype=np.int64)
    nrm = np.zeros((cap, 6))
    off = np.zeros(cap)
    nbr = np.full((cap, 6), -1, dtype=np.int64)
    alive = np.zeros(cap, dtype=np.bool_)
    interior = np.zeros(6)
    chosen = np.zeros(7, dtype=np.int64)
    if not _simplex(pts, n_use, tol, chosen):
        return RANK_DEFICIENT, verts, nrm, off, nbr, alive, 0, interior
    for k in range(7):
        interior += pts[chosen[k]] / 7.0
    for f in range(7):
        j = 0
        for k in range(7):
            if k != f:
                verts[f, j] = chosen[k]
                nbr[f, j] = k  # the facet opposite simplex vertex k
                j += 1
        o, piv = _hyperplane(
            pts, verts[f], interior, nrm[f], np.empty((5, 6)), np.empty(6), np.empty(6, np.int64)
        )
        if piv < _MIN_PIVOT:
            return ILL_CONDITIONED, verts, nrm, off, nbr, alive, 0, interior
        off[f] = o
        alive[f] = True
    count = 7
    solved = np.zeros(1, dtype=np.int64)
    used = np.zeros(n_use, dtype=np.bool_)
    for k in range(7):
        used[chosen[k]] = True
    for i in range(n_use):
        if used[i]:
            continue
        status, count = _insert(
            pts, i, tol, 1e3 * tol, verts, nrm, off, nbr, alive, count, interior, solved
        )
        if status != OK:
            return status, verts, nrm, off, nbr, alive, count, interior
    return OK, verts, nrm, off, nbr, alive, count, interior


def _insert(
    pts: Any,
    p: int,
    tol: float,
    well: float,
    verts: Any,
    nrm: Any,
    off: Any,
    nbr: Any,
    alive: Any,
    count: int,
    interior: Any,
    solved: Any,
) -> Any:
    """Insert point ``p``: (status, new facet count); ``solved[0]`` counts the new facets whose
    hyperplane was solved from their vertices (not taken from the pencil of two facets)."""
    # one piece: a compiled insertion (visible set, horizon cone, ridge pairing) whose steps
    # share the scratch arrays; split, each part would take a dozen of them as arguments
    cap = verts.shape[0]
    beyond = False
    vis = np.zeros(count, dtype=np.bool_)
    dist = np.empty(count)
    n_vis = 0
    for f in range(count):
        if not alive[f]:
            continue
        d = -off[f]
        for c in range(6):
            d += nrm[f, c] * pts[p, c]
        dist[f] = d
        if d > -tol:
            vis[f] = True
            n_vis += 1
            if d > tol:
                beyond = True
    if not beyond:
        return OK, count
    # the cone over the horizon
    start = count
    keys = np.empty(5 * 6 * n_vis, dtype=np.int64)
    owner = np.empty(5 * 6 * n_vis, dtype=np.int64)
    n_keys = 0
    npts = pts.shape[0]
    ridge = np.empty(5, dtype=np.int64)
    sa = np.empty((5, 6))
    sx = np.empty(6)
    sp = np.empty(6, dtype=np.int64)
    for f in range(start):
        if not vis[f]:
            continue
        for j in range(6):
            g = nbr[f, j]
            if vis[g]:
                continue
            if count >= cap:
                return OVERFLOW, count
            h = count
            count += 1
            r = 0
            for k in range(6):
                if k != j:
                    ridge[r] = verts[f, k]
                    r += 1
            # sorted ridge (insertion sort: np.sort costs more on 5 items): the sub-ridge keys
            # are then sorted too
            for k in range(1, 5):
                v = ridge[k]
                q = k - 1
                while q >= 0 and ridge[q] > v:
                    ridge[q + 1] = ridge[q]
                    q -= 1
                ridge[q + 1] = v
            for k in range(5):
                verts[h, k] = ridge[k]
            verts[h, 5] = p
            # the hyperplane through the ridge and p is in the pencil of f's and g's:
            # |d_g| (n_f . x - b_f) + d_f (n_g . x - b_g) = 0
            # (a coplanar f, -tol < d_f <= 0, gives f's own hyperplane: p is within tol of it)
            dg = -dist[g]
            df = max(dist[f], 0.0)
            if dg + df > well:
                norm = 0.0
                for c in range(6):
                    v6 = dg * nrm[f, c] + df * nrm[g, c]
                    sx[c] = v6
                    norm += v6 * v6
                norm = np.sqrt(norm)
                o = (dg * off[f] + df * off[g]) / norm
                zi = 0.0
                for c in range(6):
                    nrm[h, c] = sx[c] / norm
                    zi += nrm[h, c] * interior[c]
                if zi >= o:
                    return ILL_CONDITIONED, count
            else:
                o, piv = _hyperplane(pts, verts[h], interior, nrm[h], sa, sx, sp)
                if piv < _MIN_PIVOT:
                    return ILL_CONDITIONED, count
                solved[0] += 1
            off[h] = o
            alive[h] = True
            nbr[h, 5] = g
            for s in range(6):
                if nbr[g, s] == f:
                    nbr[g, s] = h
            for k in range(5):
                key = 0
                for q in range(5):
                    if q != k:
                        key = key * npts + ridge[q]
                keys[n_keys] = key
                owner[n_keys] = h * 6 + k
                n_keys += 1
    # pair the new facets along their new ridges (open addressing on the sub-ridge keys)
    size = 16
    while size < 2 * n_keys:
        size *= 2
    table = np.full(size, -1, dtype=np.int64)
    matched = np.zeros(n_keys, dtype=np.bool_)
    for i in range(n_keys):
        key = keys[i]
        slot = ((key * 2654435761) >> 11) & (size - 1)  # (wraps for huge keys: still a hash)
        while True:
            j = table[slot]
            if j < 0:
                table[slot] = i
                break
            if keys[j] == key:
                if matched[j]:  # a third new facet on the same ridge
                    return OPEN_SURFACE, count
                matched[j] = True
                matched[i] = True
                u = owner[j]
                w = owner[i]
                nbr[u // 6, u % 6] = w // 6
                nbr[w // 6, w % 6] = u // 6
                break
            slot = (slot + 1) & (size - 1)
    for i in range(n_keys):
        if not matched[i]:
            return OPEN_SURFACE, count
    for f in range(start):
        if vis[f]:
            alive[f] = False
    return OK, count


def _compact(verts: Any, nrm: Any, off: Any, nbr: Any, alive: Any, count: int) -> Any:
    """The live facets only, neighbours renumbered."""
    new_id = np.full(count, -1, dtype=np.int64)
    n = 0
    for f in range(count):
        if alive[f]:
            new_id[f] = n
            n += 1
    v2 = np.empty((n, 6), dtype=np.int64)
    n2 = np.empty((n, 6))
    o2 = np.empty(n)
    b2 = np.empty((n, 6), dtype=np.int64)
    for f in range(count):
        i = new_id[f]
        if i < 0:
            continue
        v2[i] = verts[f]
        n2[i] = nrm[f]
        o2[i] = off[f]
        for k in range(6):
            b2[i, k] = new_id[nbr[f, k]]
    return v2, n2, o2, b2


def _fixed_hull(pts: Any, tol: float) -> Any:
    """(status, verts, normals, offsets, neighbours, interior) of the hull of ``pts``."""
    cap = 400 * pts.shape[0] + 4096
    status, verts, nrm, off, nbr, alive, count, interior = _build(pts, pts.shape[0], tol, cap)
    if status == OK:  # every facet must support every point
        for f in range(count):
            if alive[f] and status == OK:
                for i in range(pts.shape[0]):
                    d = -off[f]
                    for c in range(6):
                        d += nrm[f, c] * pts[i, c]
                    if d > tol:
                        status = NOT_SUPPORTING
                        break
    if status != OK:
        count = 0
    v2, n2, o2, b2 = _compact(verts, nrm, off, nbr, alive, count)
    return status, v2, n2, o2, b2, interior


def _grasp_scan(
    fixed: Any,
    cand: Any,
    rows: Any,
    f_verts: Any,
    f_nrm: Any,
    f_off: Any,
    f_nbr: Any,
    interior: Any,
    tol: Any,
    nearest: int,
    status: Any,
    values: Any,
    normals: Any,
    facets: Any,
    work: Any,
    order_in: Any,
) -> None:
    """For each candidate ``rows[r]``: insert its wrenches ``cand[rows[r]]`` (m, 6) into a copy of
    the fixed hull; status, smallest offset, and the ``nearest`` facets nearest the origin."""
    # one piece: the compiled loop over candidates (copy, insert, check, report) that keeps its
    # work arrays from one candidate to the next
    nf = fixed.shape[0]
    m = cand.shape[1]
    nfac = f_verts.shape[0]
    cap = nfac + 400 * m + 1024
    pts = np.empty((nf + m, 6))
    pts[:nf] = fixed
    verts = np.empty((cap, 6), dtype=np.int64)
    nrm = np.empty((cap, 6))
    off = np.empty(cap)
    nbr = np.empty((cap, 6), dtype=np.int64)
    alive = np.zeros(cap, dtype=np.bool_)
    solved = np.zeros(1, dtype=np.int64)
    best = np.zeros(max(nearest, 1), dtype=np.int64)
    r = 0
    while r < rows.shape[0]:
        pts[nf:] = cand[rows[r]]
        t = tol[r]
        verts[:nfac] = f_verts
        nrm[:nfac] = f_nrm
        off[:nfac] = f_off
        nbr[:nfac] = f_nbr
        alive[:nfac] = True
        alive[nfac:] = False
        count = nfac
        st = OK
        solved[0] = 0
        for j in range(m):
            st, count = _insert(
                pts,
                nf + order_in[j],
                t,
                1e3 * t,
                verts,
                nrm,
                off,
                nbr,
                alive,
                count,
                interior,
                solved,
            )
            if st != OK:
                break
        if st == OVERFLOW and cap < 64 * (nfac + 400 * m + 1024):
            cap *= 2  # more room, and this candidate again
            verts = np.empty((cap, 6), dtype=np.int64)
            nrm = np.empty((cap, 6))
            off = np.empty(cap)
            nbr = np.empty((cap, 6), dtype=np.int64)
            alive = np.zeros(cap, dtype=np.bool_)
            continue
        status[r] = st
        values[r] = np.nan
        if st != OK:
            r += 1
            continue
        work[r] = count - nfac
        # the k facets nearest the origin, nearest first (insertion into a sorted short list)
        k = 0
        for f in range(count):
            if not alive[f]:
                continue
            if k == nearest and off[f] >= off[best[k - 1]]:
                continue
            q = k if k < nearest else nearest - 1
            while q > 0 and off[best[q - 1]] > off[f]:
                best[q] = best[q - 1]
                q -= 1
            best[q] = f
            if k < nearest:
                k += 1
        # A facet from the pencil of f and g is below every point below both (a positive
        # combination), and every later point was tested against it: only facets solved from
        # their vertices, and the nearest ones (the answer), are checked against every point.
        for f in range(count):
            if not alive[f]:
                continue
            if solved[0] == 0 or f < nfac:
                continue
            for i in range(nf + m):
                d = -off[f]
                for c in range(6):
                    d += nrm[f, c] * pts[i, c]
                if d > t:
                    st = NOT_SUPPORTING
            if st != OK:
                break
        for q in range(k):
            f = best[q]
            for i in range(nf + m):
                d = -off[f]
                for c in range(6):
                    d += nrm[f, c] * pts[i, c]
                if d > t:
                    st = NOT_SUPPORTING
        status[r] = st
        if st != OK:
            r += 1
            continue
        values[r] = off[best[0]]
        for q in range(k):
            f = best[q]
            normals[r, q] = nrm[f]
            facets[r, q] = verts[f]
        r += 1


_LOCK = threading.Lock()
_COMPILED: dict[str, Callable[..., Any]] = {}

#: coplanarity tolerance, relative to the largest wrench coordinate
TOLERANCE = 1e-11


def _kernel(name: str) -> Callable[..., Any]:
    """The compiled kernel ``name`` (helpers wrapped first, as in :mod:`._kernels`)."""
    compiled = _COMPILED.get(name)
    if compiled is None:
        with _LOCK:
            if not _COMPILED:
                for helper in ("_hyperplane", "_simplex", "_insert", "_build", "_compact"):
                    globals()[helper] = jit(globals()[helper])
                for kernel in ("_fixed_hull", "_grasp_scan"):
                    _COMPILED[kernel] = jit(globals()[kernel])
            compiled = _COMPILED[name]
    return compiled


@dataclass(frozen=True, eq=False)
class FixedHull:
    """The hull of a fixed wrench set, ready for candidates to be inserted.

    Attributes
    ----------
    status : int
        OK, or why the hull is unusable (RANK_DEFICIENT: the points span less than 6D).
    vertices : (F, 6) int
        Each facet's vertices (rows of the fixed wrenches).
    normals : (F, 6) float
        Unit outward normals.
    offsets : (F,) float
        ``b`` of each facet ``n . x <= b`` (normalised wrench units).
    neighbours : (F, 6) int
        The facet across the ridge opposite each vertex.
    interior : (6,) float
        A point strictly inside (the centroid of the starting simplex).
    scale : float
        The largest absolute coordinate of the fixed wrenches.
    """

    status: int
    vertices: IntArray
    normals: FloatArray
    offsets: FloatArray
    neighbours: IntArray
    interior: FloatArray
    scale: float


def fixed_hull(fixed: FloatArray) -> FixedHull:
    """The hull of the ``(N, 6)`` fixed wrenches (normalised units), once per fixed set."""
    pts = np.ascontiguousarray(fixed, dtype=np.float64)
    scale = float(np.abs(pts).max()) if pts.size else 0.0
    if pts.ndim != 2 or pts.shape[1] != 6 or pts.shape[0] < 7 or not np.isfinite(scale):
        empty = np.zeros((0, 6))
        return FixedHull(
            RANK_DEFICIENT,
            empty.astype(np.int64),
            empty,
            np.zeros(0),
            empty.astype(np.int64),
            np.zeros(6),
            scale,
        )
    st, verts, nrm, off, nbr, interior = _kernel("_fixed_hull")(pts, TOLERANCE * scale)
    return FixedHull(int(st), verts, nrm, off, nbr, interior, scale)


def insert_candidates(
    hull: FixedHull, fixed: FloatArray, cand: FloatArray, nearest: int
) -> tuple[IntArray, FloatArray, FloatArray, IntArray]:
    """Each candidate's wrenches inserted into the fixed hull.

    Parameters
    ----------
    hull : FixedHull
        Of ``fixed`` (status OK).
    fixed : (N, 6) float
    cand : (U, m, 6) float
    nearest : int
        Facets returned per candidate.

    Returns
    -------
    status : (U,) int
        OK where the hull was built and checked; otherwise the caller falls back on qhull.
    values : (U,) float
        The smallest facet offset: the signed distance from the origin to the boundary of the
        hull of the ``N + m`` wrenches (``nan`` where the status is not OK).
    normals : (U, nearest, 6) float
        Unit outward normals of the facets nearest the origin, nearest first, zero-padded.
    facets : (U, nearest, 6) int
        Their vertices (rows of ``(fixed, candidate's wrenches)``), -1 as padding.
    """
    u = len(cand)
    near = max(1, int(nearest))
    status = np.full(u, OK, dtype=np.int64)
    values = np.full(u, np.nan)
    normals = np.zeros((u, near, 6))
    facets = np.full((u, near, 6), -1, dtype=np.int64)
    if u == 0:
        return status, values, normals[:, :nearest], facets[:, :nearest]
    c = np.ascontiguousarray(cand, dtype=np.float64)
    tol = TOLERANCE * np.maximum(np.abs(c).max(axis=(1, 2)), hull.scale)
    work = np.zeros(u, dtype=np.int64)
    _kernel("_grasp_scan")(
        np.ascontiguousarray(fixed, dtype=np.float64),
        c,
        np.arange(u, dtype=np.int64),
        hull.vertices,
        hull.normals,
        hull.offsets,
        hull.neighbours,
        hull.interior,
        tol,
        near,
        status,
        values,
        normals,
        facets,
        work,
        np.arange(c.shape[1], dtype=np.int64),
    )
    return status, values, normals[:, :nearest], facets[:, :nearest]


_WARM = [False]


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels, on a small hull; once per process."""
    if _WARM[0]:
        return
    rng = np.random.default_rng(0)
    fixed = rng.standard_normal((12, 6))
    insert_candidates(fixed_hull(fixed), fixed, rng.standard_normal((1, 4, 6)), 1)
    _WARM[0] = True
