"""The fixed cone's facets and boundary cells from a compiled hull of ``{0} u W`` (numba).

Near the origin ``conv({0} u W)`` coincides with ``C = cone(W)`` (:mod:`planner.closure.cone`),
so ``C``'s facets are the hull's facets through the origin, and the hull's simplices that have
the origin as a vertex are the boundary cells. scipy's qhull takes 0.8-1.3 ms for the 18
generators of three contacts (the Python wrapper, a 5D section hull, the minimum-norm point
that chooses it); this beneath-beyond hull in compiled code takes a few tens of microseconds.

The hull is built as in :mod:`planner.closure._incremental_hull` (the same steps, kept
separate because numba's cache of a kernel does not notice edits of another file's kernels it
calls): a simplicial hull with neighbours, a point inserted when it lies beyond a facet by more
than ``tol``, the facets it sees *and those it is coplanar with* replaced by the cone over the
horizon. Here the origin (row 0) is a vertex of the starting simplex, so it stays a vertex as
long as it is an extreme point (a pointed cone), whatever the insertion order.

Nothing is trusted that was not checked, and any failed check returns a status (the caller then
takes qhull): the new facets pair up along every new ridge (the surface stays closed), every
facet's hyperplane is well conditioned, every point lies below every facet within ``tol``
(a closed surface of supporting facets is the hull's boundary: no facet is missing), and every
facet of ``C`` found has a simplex at the origin when the origin is a vertex (a facet through
the origin without one means the origin was dropped or the facet is not one of ``C``'s).

A half-space (two opposed contacts and a third: the pinch's wrenches span a hyperplane ``H``)
has no simplex at the origin, which lies inside the hull ``Q`` of the generators in ``H``. Its
cells are then the ridges between the hull's simplices in ``H`` and those off it, which
triangulate ``Q``'s boundary: the cones from the origin over them cover ``H``, checked by the
origin lying strictly below every facet across them and on none of them (:func:`_rim`). For
three contacts at m = 6, ``Q`` is the join of two hexagons (the pinch's cone sections) and the
rim has 48 cells; scipy's joggled qhull, which the caller keeps as the fallback, took about
0.5 ms for them.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from planner._types import FloatArray, IntArray
from planner.closure._kernels import jit

#: status codes of the kernels (the same meanings as in :mod:`._incremental_hull`)
OK, RANK_DEFICIENT, OPEN_SURFACE, ILL_CONDITIONED, NOT_SUPPORTING, OVERFLOW = 0, 1, 2, 3, 4, 5
#: the star of the origin found the cone not pointed (a point saw every facet)
NOT_POINTED = 6

#: coplanarity tolerance of the hull, relative to the largest coordinate of the scaled points
TOLERANCE = 1e-11
#: smallest pivot ratio accepted for a facet's hyperplane
_MIN_PIVOT = 1e-9
#: ``C`` is pointed when every unit generator has ``z . u > _POINTED * |z|`` for
#: ``z = -(sum of the facet normals)``; below it the caller treats the cone as not pointed
_POINTED = 1e-6


def _plane(pts: Any, ids: Any, interior: Any, out_n: Any, a: Any, perm: Any) -> Any:
    """Unit normal (into ``out_n``) and offset of the hyperplane through ``pts[ids]`` (6 points
    in 6D, full pivoting), oriented away from ``interior``; returns ``(offset, pivot ratio)``.
    ``a`` (5, 7) and ``perm`` (6,) are scratch space."""
    for r in range(5):
        for c in range(6):
            a[r, c] = pts[ids[r + 1], c] - pts[ids[0], c]
    for c in range(6):
        perm[c] = c
    first = 0.0
    last = 0.0
    for r in range(5):
        bi, bj, best = r, r, -1.0
        for i in range(r, 5):
            for j in range(r, 6):
                if abs(a[i, j]) > best:
                    best, bi, bj = abs(a[i, j]), i, j
        if bi != r:
            for c in range(6):
                a[r, c], a[bi, c] = a[bi, c], a[r, c]
        if bj != r:
            for i in range(5):
                a[i, r], a[i, bj] = a[i, bj], a[i, r]
            perm[r], perm[bj] = perm[bj], perm[r]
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
    out_n[5] = 1.0  # the solution in pivoted order, then permuted back through a[0, :6]
    for r in range(4, -1, -1):
        s = a[r, 5]
        for c in range(r + 1, 5):
            s += a[r, c] * out_n[c]
        out_n[r] = -s / a[r, r]
    norm = 0.0
    for c in range(6):
        norm += out_n[c] * out_n[c]
    norm = np.sqrt(norm)
    for c in range(6):
        a[0, c] = out_n[c] / norm
    for c in range(6):
        out_n[perm[c]] = a[0, c]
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


def _start(pts: Any, tol: float, chosen: Any) -> bool:
    """The starting simplex into ``chosen`` (7,): the origin ``pts[0]``, then greedily the point
    farthest from the span of those before; False when the points span less than 6D."""
    n = pts.shape[0]
    basis = np.zeros((6, 6))
    v = np.empty(6)
    resid = np.empty(6)
    chosen[0] = 0
    for k in range(6):
        best = -1.0
        bi = -1
        for i in range(1, n):
            for c in range(6):
                v[c] = pts[i, c] - pts[0, c]
            for j in range(k):
                s = 0.0
                for c in range(6):
                    s += v[c] * basis[j, c]
                for c in range(6):
                    v[c] -= s * basis[j, c]
            d = 0.0
            for c in range(6):
                d += v[c] * v[c]
            d = np.sqrt(d)
            if d > best:
                best = d
                bi = i
                resid[:] = v
        if best <= tol:
            return False
        chosen[k + 1] = bi
        for c in range(6):
            basis[k, c] = resid[c] / best
    return True


def _initial(pts: Any, tol: float, hull: Any, interior: Any, star: bool) -> int:
    """The starting simplex's 7 facets into ``hull`` = (verts, nrm, off, nbr, alive), without
    the one opposite the origin when ``star``; the centroid into ``interior``; returns a
    status."""
    verts, nrm, off, nbr, alive = hull
    chosen = np.zeros(7, dtype=np.int64)
    if not _start(pts, tol, chosen):
        return RANK_DEFICIENT
    for c in range(6):
        interior[c] = 0.0
        for k in range(7):
            interior[c] += pts[chosen[k], c] / 7.0
    a = np.empty((5, 7))
    perm = np.empty(6, dtype=np.int64)
    for f in range(7):
        j = 0
        for k in range(7):
            if k != f:
                verts[f, j] = chosen[k]
                nbr[f, j] = k  # the facet opposite simplex vertex k
                j += 1
        o, piv = _plane(pts, verts[f], interior, nrm[f], a, perm)
        if piv < _MIN_PIVOT:
            return ILL_CONDITIONED
        off[f] = o
        alive[f] = True
    alive[0] = not star  # facet 0 is the one opposite chosen[0], the origin
    return OK


def _horizon(
    pts: Any,
    p: int,
    tol: float,
    hull: Any,
    count: int,
    interior: Any,
    vis: Any,
    dist: Any,
    star: bool,
) -> Any:
    """The cone from point ``p`` over the horizon of the facets it sees (``vis``, distances
    ``dist``) appended to ``hull``: (status, new count). Each new facet's hyperplane comes from
    the pencil of the seen and the unseen facet of its ridge when they are well separated at
    ``p``, else it is solved from its vertices. With ``star``, only the ridges through the
    origin count (the cone's). (One loop, no calls in it but the rare solve: numba counts
    references of every array passed to a call, which here cost more than the arithmetic.)"""
    verts, nrm, off, nbr, alive = hull
    cap = verts.shape[0]
    start = count
    well = 1e3 * tol
    a = np.empty((5, 7))
    perm = np.empty(6, dtype=np.int64)
    for f in range(start):
        if not vis[f]:
            continue
        for j in range(6):
            if star and verts[f, j] == 0:
                continue  # the ridge opposite the origin: not one of the cone's
            g = nbr[f, j]
            if vis[g]:
                continue
            if count >= cap:
                return OVERFLOW, count
            h = count
            count += 1
            r = 0
            for k in range(6):  # the ridge, sorted by insertion (the sub-ridge keys are too)
                if k != j:
                    v = verts[f, k]
                    q = r - 1
                    while q >= 0 and verts[h, q] > v:
                        verts[h, q + 1] = verts[h, q]
                        q -= 1
                    verts[h, q + 1] = v
                    r += 1
            verts[h, 5] = p
            # |d_g| (n_f . x - b_f) + d_f (n_g . x - b_g) = 0 passes through the ridge and p
            # (a coplanar f, -tol < d_f <= 0, gives f's own hyperplane: p is within tol of it)
            dg = -dist[g]
            df = max(dist[f], 0.0)
            if dg + df > well:
                norm = 0.0
                for c in range(6):
                    nrm[h, c] = dg * nrm[f, c] + df * nrm[g, c]
                    norm += nrm[h, c] * nrm[h, c]
                norm = np.sqrt(norm)
                off[h] = (dg * off[f] + df * off[g]) / norm
                zi = 0.0
                for c in range(6):
                    nrm[h, c] /= norm
                    zi += nrm[h, c] * interior[c]
                if zi >= off[h]:
                    return ILL_CONDITIONED, count
            else:
                off[h], piv = _plane(pts, verts[h], interior, nrm[h], a, perm)
                if piv < _MIN_PIVOT:
                    return ILL_CONDITIONED, count
            alive[h] = True
            nbr[h, 5] = g
            for s in range(6):
                if nbr[g, s] == f:
                    nbr[g, s] = h
    if star and count == start:
        return NOT_POINTED, count
    return OK, count


def _pair(hull: Any, start: int, count: int, npts: int, star: bool) -> bool:
    """Pair the new facets ``start:count`` along their new ridges (open addressing on the
    sub-ridge keys; with ``star`` only those through the origin, vertex 0, first in each sorted
    ridge); False when a ridge has one new facet or more than two (the surface would be
    open)."""
    verts, nbr = hull[0], hull[3]
    first = 1 if star else 0
    per = 5 - first
    n_keys = per * (count - start)
    size = 16
    while size < 2 * n_keys:
        size *= 2
    table = np.full(size, -1, dtype=np.int64)
    keys = np.empty(n_keys, dtype=np.int64)
    matched = np.zeros(n_keys, dtype=np.bool_)
    for i in range(n_keys):
        h = start + i // per
        k = first + i % per
        if star:
            nbr[h, 0] = -1  # across the ridge opposite the origin: no facet of the cone
        key = 0
        for q in range(5):  # the new facet's ridge without vertex k, and its apex
            if q != k:
                key = key * npts + verts[h, q]
        keys[i] = key
        slot = ((key * 2654435761) >> 11) & (size - 1)  # (wraps for huge keys: still a hash)
        while True:
            j = table[slot]
            if j < 0:
                table[slot] = i
                break
            if keys[j] == key:
                if matched[j]:  # a third new facet on the same ridge
                    return False
                matched[j] = True
                matched[i] = True
                nbr[start + j // per, first + j % per] = h
                nbr[h, k] = start + j // per
                break
            slot = (slot + 1) & (size - 1)
    for i in range(n_keys):
        if not matched[i]:
            return False
    return True


def _build(pts: Any, tol: float, hull: Any, interior: Any, vis: Any, dist: Any, star: bool) -> Any:
    """The hull of ``pts`` (row 0 the origin) into ``hull``, or with ``star`` only the star of
    the origin (the facets through it: the cone's, for a pointed cone): (status, count)."""
    nrm, off, alive = hull[1], hull[2], hull[4]
    alive[:] = False
    status = _initial(pts, tol, hull, interior, star)
    if status != OK:
        return status, 0
    count = 7
    for p in range(1, pts.shape[0]):
        beyond = False
        for f in range(count):
            vis[f] = False
            if not alive[f]:
                continue
            d = -off[f]
            for c in range(6):
                d += nrm[f, c] * pts[p, c]
            dist[f] = d
            if d > -tol:
                vis[f] = True
                beyond = beyond or d > tol
        if not beyond:
            continue
        start = count
        status, count = _horizon(pts, p, tol, hull, count, interior, vis, dist, star)
        if status != OK:
            return status, count
        if not _pair(hull, start, count, pts.shape[0], star):
            return OPEN_SURFACE, count
        for f in range(start):
            if vis[f]:
                alive[f] = False
    return OK, count


def _supports(pts: Any, tol: float, hull: Any, count: int) -> int:
    """OK when every point lies below every live facet within ``tol``, else NOT_SUPPORTING."""
    nrm, off, alive = hull[1], hull[2], hull[4]
    for f in range(count):
        if not alive[f]:
            continue
        for i in range(pts.shape[0]):
            d = -off[f]
            for c in range(6):
                d += nrm[f, c] * pts[i, c]
            if d > tol:
                return NOT_SUPPORTING
    return OK


def _groups(hull: Any, count: int, near: float, dedupe: float) -> Any:
    """The facets through the origin (offset <= ``near``, or the origin a vertex), deduplicated
    (unit normals closer than ``dedupe`` are one facet; simplices at the origin first, so each
    facet's normal is one of theirs): (normals (R, 6), has a simplex at the origin (R,) bool,
    ids of the simplices at the origin (S,))."""
    verts, nrm, off, alive = hull[0], hull[1], hull[2], hull[4]
    reps = np.empty((count, 6))
    has_cell = np.zeros(count, dtype=np.bool_)
    at_origin = np.empty(count, dtype=np.int64)
    n_rep = 0
    n_cells = 0
    for sweep in range(2):
        for f in range(count):
            if not alive[f]:
                continue
            at0 = False
            for k in range(6):
                if verts[f, k] == 0:
                    at0 = True
            if at0 != (sweep == 0) or not (at0 or off[f] <= near):
                continue
            g = -1
            for r in range(n_rep):
                d = 0.0
                for c in range(6):
                    d += (nrm[f, c] - reps[r, c]) ** 2
                    if d > dedupe * dedupe:
                        break
                if d <= dedupe * dedupe:
                    g = r
                    break
            if g < 0:
                g = n_rep
                reps[g] = nrm[f]
                n_rep += 1
            if at0:
                has_cell[g] = True
                at_origin[n_cells] = f
                n_cells += 1
    return reps[:n_rep].copy(), has_cell[:n_rep].copy(), at_origin[:n_cells].copy()


def _cells(verts: Any, ids: Any, n: int) -> Any:
    """(S, 5) int: the generators (rows of ``W``: point index - 1) of the simplices ``ids`` at
    the origin, each row sorted, rows in lexicographic order."""
    cells = np.empty((ids.shape[0], 5), dtype=np.int64)
    for s in range(ids.shape[0]):
        r = 0
        for k in range(6):
            v = verts[ids[s], k]
            if v != 0:
                q = r - 1
                while q >= 0 and cells[s, q] > v - 1:
                    cells[s, q + 1] = cells[s, q]
                    q -= 1
                cells[s, q + 1] = v - 1
                r += 1
    return _lexsorted(cells, n)


def _rim(hull: Any, count: int, near: float, n: int) -> Any:
    """(S, 5) int: the boundary cells of a half-space cone whose origin is not a vertex, or an
    empty array when the hull does not give them.

    The facets through the origin (offset <= ``near``) triangulate ``Q``, the hull of the
    generators in the cone's boundary hyperplane ``H``; the ridges between one of them and a
    facet off ``H`` triangulate ``Q``'s boundary (the hull's surface is closed), and the cones
    from the origin over them cover ``H`` when the origin is strictly inside ``Q``: every facet
    across such a ridge has the origin strictly below it (offset > ``near``), and no ridge has
    the origin (vertex 0) as a vertex. Rows of ``W`` (point index - 1), each row sorted, rows
    in lexicographic order. (Only for one facet through the origin: with more, facets off
    ``H`` would pass through it.)"""
    verts, off, nbr, alive = hull[0], hull[2], hull[3], hull[4]
    cells = np.empty((6 * count, 5), dtype=np.int64)
    m = 0
    for f in range(count):
        if not alive[f] or off[f] > near:
            continue
        for j in range(6):
            g = nbr[f, j]
            if g < 0 or not alive[g]:
                return cells[:0]
            if off[g] <= near:
                continue  # another simplex of Q
            r = 0
            for k in range(6):
                if k != j:
                    v = verts[f, k] - 1
                    if v < 0:  # the origin on Q's boundary: not strictly inside
                        return cells[:0]
                    q = r - 1
                    while q >= 0 and cells[m, q] > v:
                        cells[m, q + 1] = cells[m, q]
                        q -= 1
                    cells[m, q + 1] = v
                    r += 1
            m += 1
    return _lexsorted(cells[:m], n)


def _lexsorted(cells: Any, n: int) -> Any:
    """The rows of ``cells`` (S, 5) (entries below ``n``) in lexicographic order, through one
    integer key per row (in the given order when the keys would overflow)."""
    if float(n) ** 5 >= 2.0**62:
        return cells
    keys = np.zeros(cells.shape[0], dtype=np.int64)
    for s in range(cells.shape[0]):
        for k in range(5):
            keys[s] = keys[s] * n + cells[s, k]
    return cells[np.argsort(keys)]


def _pointed(pts: Any, reps: Any) -> bool:
    """``z . u > _POINTED |z|`` for every unit generator ``u``, ``z = -(sum of reps)``: ``z``
    is inside the dual cone, strictly when ``C`` is pointed (the normals span R^6)."""
    z = np.zeros(6)
    for r in range(reps.shape[0]):
        for c in range(6):
            z[c] -= reps[r, c]
    zn = np.sqrt(np.sum(z * z))
    if reps.shape[0] == 0 or not zn > 0:
        return False
    for i in range(1, pts.shape[0]):
        d = 0.0
        u = 0.0
        for c in range(6):
            d += z[c] * pts[i, c]
            u += pts[i, c] * pts[i, c]
        if not d > _POINTED * zn * np.sqrt(u):
            return False
    return True


def _hull(pts: Any, tol: float, star: bool) -> Any:
    """:func:`_build` with room for the facets (retried with more on OVERFLOW), then the
    support check: (status, hull, count)."""
    n = pts.shape[0]
    cap = (24 if star else 48) * n + 256
    while True:
        hull = (
            np.empty((cap, 6), dtype=np.int64),
            np.empty((cap, 6)),
            np.empty(cap),
            np.empty((cap, 6), dtype=np.int64),
            np.zeros(cap, dtype=np.bool_),
        )
        vis = np.empty(cap, dtype=np.bool_)
        status, count = _build(pts, tol, hull, np.empty(6), vis, np.empty(cap), star)
        if status != OVERFLOW or cap > 4096 * n:
            break
        cap *= 4
    if status == OK:
        status = _supports(pts, tol, hull, count)
    return status, hull, count


def _cone_facets(pts: Any, tol: float, near: float, dedupe: float, star: bool) -> Any:
    """The kernel: (status, facets (F, 6), cells (S, 5), consistent, pointed) for the points
    ``pts`` (N + 1, 6), row 0 the origin (see :func:`cone_facets`): from the star of the
    origin when ``star`` and the cone is pointed, else from the whole hull."""
    status = OK
    for attempt in range(2):
        use_star = star and attempt == 0
        status, hull, count = _hull(pts, tol, use_star)
        if status != OK and use_star:
            continue
        if status != OK:
            break
        reps, has_cell, at_origin = _groups(hull, count, near, dedupe)
        consistent = at_origin.shape[0] > 0 and bool(has_cell.all())
        pointed = _pointed(pts, reps)
        if use_star and not (pointed and consistent):
            continue
        if reps.shape[0] == 1 and at_origin.shape[0] == 0:  # a half-space (or nothing found)
            cells = _rim(hull, count, near, pts.shape[0] - 1)
            return OK, reps, cells, cells.shape[0] > 0, pointed
        return OK, reps, _cells(hull[0], at_origin, pts.shape[0] - 1), consistent, pointed
    return status, np.zeros((0, 6)), np.zeros((0, 5), dtype=np.int64), False, False


_LOCK = threading.Lock()
_COMPILED: dict[str, Callable[..., Any]] = {}
_HELPERS = ("_plane", "_start", "_initial", "_horizon", "_pair", "_build")
_HELPERS_2 = ("_supports", "_hull", "_groups", "_lexsorted", "_cells", "_rim", "_pointed")


def _kernel() -> Callable[..., Any]:
    """The compiled :func:`_cone_facets` (helpers wrapped first, as in :mod:`._kernels`)."""
    compiled = _COMPILED.get("_cone_facets")
    if compiled is None:
        with _LOCK:
            if not _COMPILED:
                for helper in _HELPERS + _HELPERS_2:
                    globals()[helper] = jit(globals()[helper])
                _COMPILED["_cone_facets"] = jit(_cone_facets)
            compiled = _COMPILED["_cone_facets"]
    return compiled


def cone_facets(
    wrenches: FloatArray, strict: float, dedupe: float, star: bool = True
) -> tuple[int, FloatArray, IntArray, bool, bool]:
    """Facets and boundary cells of ``C = cone(wrenches)`` from the hull of ``{0} u W``.

    Parameters
    ----------
    wrenches : (N, 6) float
        The generators (any units: scaled here by their largest norm).
    strict : float
        A hull facet is through the origin when its offset is at most ``1e3 * strict`` (scaled
        units), as in :func:`planner.closure.cone._origin_hull_cone`.
    dedupe : float
        Unit normals closer than this (Euclidean) are one facet.
    star : bool
        Try the star of the origin first (the facets through it only: a third of the work),
        kept when it passes the checks and the cone is pointed; else the whole hull.

    Returns
    -------
    status : int
        OK, or the failed check (RANK_DEFICIENT, OPEN_SURFACE, ILL_CONDITIONED, NOT_SUPPORTING,
        OVERFLOW): the caller then takes qhull.
    facets : (F, 6) float
        Unit outward normals of the hull's facets through the origin, deduplicated: ``C``'s
        facets. Empty when the origin is inside the hull (``C = R^6``).
    cells : (S, 5) int
        Rows of ``wrenches`` of each hull simplex at the origin (the origin dropped), each row
        sorted, rows in lexicographic order. For a half-space whose origin is not a vertex
        (one facet, no simplex at the origin), the ridges between its facet's simplices and the
        others instead (:func:`_rim`): the triangulated boundary of the hull of the generators
        in its hyperplane, around the origin.
    consistent : bool
        There are cells, and every facet has one (always so when the origin is a vertex; for a
        half-space, the ridges passed :func:`_rim`'s checks).
    pointed : bool
        ``C`` is pointed with room to spare (every generator clearly inside ``{z . x > 0}``).
    """
    w = np.asarray(wrenches, dtype=np.float64)
    scale = float(np.sqrt((w * w).sum(axis=1).max()))
    pts = np.empty((len(w) + 1, 6))
    pts[0] = 0.0
    np.divide(w, scale, out=pts[1:])
    tol = TOLERANCE * float(np.abs(pts).max())
    status, facets, cells, consistent, pointed = _kernel()(pts, tol, 1e3 * strict, dedupe, star)
    return int(status), facets, cells, bool(consistent), bool(pointed)


_WARM = [False]


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernel, on a small cone; once per process."""
    if _WARM[0]:
        return
    rng = np.random.default_rng(0)
    cone_facets(np.abs(rng.standard_normal((9, 6))), 1e-9, 1e-7)
    _WARM[0] = True
