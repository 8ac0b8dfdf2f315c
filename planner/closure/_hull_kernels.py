"""Compiled convex hulls in 6D (beneath-beyond, numba): the epsilon ranking's and the fixed cone's.

Two hulls are built here with the same steps: the epsilon ranking's (:mod:`._incremental_hull`:
the hull of a fixed wrench set once, then each candidate's wrenches inserted into a copy of it)
and the fixed cone's (:mod:`._cone_hull`: the hull of ``{0} u W``, or only the star of the origin).
They are in one file because numba's cache of a kernel (``cache=True``) is invalidated by the
timestamp of the kernel's own file only: a kernel calling a compiled helper of another file keeps
its stale copy of that helper after the helper is edited.

The hull is simplicial, with facets ``n . x <= b`` (``n`` a unit outward normal) and, for every
facet, its neighbour across the ridge opposite each of its vertices; it is held as the tuple
``hull = (verts (cap, 6) int, normals (cap, 6), offsets (cap,), neighbours (cap, 6) int,
alive (cap,) bool)``. It starts from a simplex of 7 affinely independent points (greedily, each
the farthest from the span of those before). A point is inserted when it lies beyond some facet
by more than ``tol``; the facets it sees, and those it is coplanar with (within ``tol``), are
replaced by the cone from the point over the horizon (the ridges between them and the rest).
Treating coplanar facets as seen keeps the new facets away from degenerate ones: the ``m`` edge
wrenches of one contact lie on a plane (a 2-flat), and a facet through three of them contains
all ``m``, so the next one of them is coplanar with it rather than beyond it. With ``star`` (the
cone's first try) row 0 is the origin and only the facets through it are kept.

Nothing is trusted that was not checked: the new facets must pair up along every new ridge (the
surface stays closed), every facet's hyperplane must be well conditioned, and every point must
lie below every facet within ``tol`` (a closed surface of supporting facets is the hull's
boundary). Any failed check returns a status, and the callers fall back on qhull.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.closure._kernels import KernelSet

#: status codes of the kernels
OK, RANK_DEFICIENT, OPEN_SURFACE, ILL_CONDITIONED, NOT_SUPPORTING, OVERFLOW = 0, 1, 2, 3, 4, 5
#: the star of the origin found the cone not pointed (a point saw every facet)
NOT_POINTED = 6

#: smallest pivot ratio accepted for a facet's hyperplane
_MIN_PIVOT = 1e-9
#: ``C`` is pointed when every unit generator has ``z . u > _POINTED * |z|`` for
#: ``z = -(sum of the facet normals)``; below it the caller treats the cone as not pointed
_POINTED = 1e-6


def _hyperplane(pts: Any, ids: Any, interior: Any, out_n: Any, a: Any, perm: Any) -> Any:
    """Unit normal (into ``out_n``) and offset of the hyperplane through ``pts[ids]`` (6 points
    in 6D, full pivoting), oriented away from ``interior``; returns ``(offset, pivot ratio)``.
    ``a`` (5, 6) and ``perm`` (6,) are scratch space."""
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


def _farthest_from_centroid(pts: Any) -> int:
    """The row of ``pts`` (N, 6) farthest from their centroid (the first on a tie)."""
    n = pts.shape[0]
    cen = np.zeros(6)
    for i in range(n):
        for c in range(6):
            cen[c] += pts[i, c] / n
    best = -1.0
    far = 0
    for i in range(n):
        d = 0.0
        for c in range(6):
            d += (pts[i, c] - cen[c]) ** 2
        if d > best:
            best = d
            far = i
    return far


def _start(pts: Any, origin: bool, tol: float, chosen: Any) -> bool:
    """The starting simplex into ``chosen`` (7,): the origin ``pts[0]`` when ``origin``, else the
    point farthest from the centroid, then greedily the point farthest from the span of those
    before; False when the points span less than 6D.

    The inner products are numpy's ``@`` (BLAS) for the epsilon ranking's hull and loops for
    the cone's (``origin``), as each hull always took them: they round differently, and on
    near-ties (symmetric objects such as box602) that picks another starting simplex, the same
    hull by other rounding, so one way for both would move the results in the last bits."""
    n = pts.shape[0]
    chosen[0] = 0 if origin else _farthest_from_centroid(pts)
    o = chosen[0]
    basis = np.zeros((6, 6))
    v = np.empty(6)
    resid = np.empty(6)
    for k in range(6):
        best = -1.0
        bi = -1
        for i in range(n):
            for c in range(6):
                v[c] = pts[i, c] - pts[o, c]
            for j in range(k):
                s = 0.0
                if origin:
                    for c in range(6):
                        s += v[c] * basis[j, c]
                else:
                    s = float(v @ basis[j])
                for c in range(6):
                    v[c] -= s * basis[j, c]
            d = 0.0
            if origin:
                for c in range(6):
                    d += v[c] * v[c]
            else:
                d = float(v @ v)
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


def _initial(
    pts: Any, tol: float, hull: Any, interior: Any, origin: bool, star: bool, chosen: Any
) -> int:
    """The starting simplex (:func:`_start`, its points into ``chosen``) and its 7 facets into
    ``hull``, without the one opposite the origin when ``star``; the centroid into ``interior``;
    returns a status."""
    verts, nrm, off, nbr, alive = hull
    if not _start(pts, origin, tol, chosen):
        return RANK_DEFICIENT
    for c in range(6):
        interior[c] = 0.0
        for k in range(7):
            interior[c] += pts[chosen[k], c] / 7.0
    a = np.empty((5, 6))
    perm = np.empty(6, dtype=np.int64)
    for f in range(7):
        j = 0
        for k in range(7):
            if k != f:
                verts[f, j] = chosen[k]
                nbr[f, j] = k  # the facet opposite simplex vertex k
                j += 1
        o, piv = _hyperplane(pts, verts[f], interior, nrm[f], a, perm)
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
    solved: Any,
) -> Any:
    """The cone from point ``p`` over the horizon of the facets it sees (``vis``, distances
    ``dist``) appended to ``hull``: (status, new count). Each new facet's hyperplane comes from
    the pencil of the seen and the unseen facet of its ridge when they are well separated at
    ``p``, else it is solved from its vertices. With ``star``, only the ridges through the
    origin count (the cone's). ``solved[0]`` counts the new facets whose hyperplane was solved.
    (One loop, no calls in it but the rare solve: numba counts
    references of every array passed to a call, which here cost more than the arithmetic.)"""
    verts, nrm, off, nbr, alive = hull
    cap = verts.shape[0]
    start = count
    well = 1e3 * tol
    a = np.empty((5, 6))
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
                off[h], piv = _hyperplane(pts, verts[h], interior, nrm[h], a, perm)
                if piv < _MIN_PIVOT:
                    return ILL_CONDITIONED, count
                solved[0] += 1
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


def _insert(
    pts: Any,
    p: int,
    tol: float,
    hull: Any,
    count: int,
    interior: Any,
    vis: Any,
    dist: Any,
    star: bool,
    solved: Any,
) -> Any:
    """Insert point ``p`` into ``hull`` (facets ``:count``): the facets it sees or is coplanar
    with (into ``vis``, their distances into ``dist``; both (cap,) scratch) replaced by the cone
    over their horizon when it lies beyond one by more than ``tol``; (status, new count)."""
    nrm, off, alive = hull[1], hull[2], hull[4]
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
        return OK, count
    start = count
    status, count = _horizon(pts, p, tol, hull, count, interior, vis, dist, star, solved)
    if status != OK:
        return status, count
    if not _pair(hull, start, count, pts.shape[0], star):
        return OPEN_SURFACE, count
    for f in range(start):
        if vis[f]:
            alive[f] = False
    return OK, count


def _build(
    pts: Any,
    tol: float,
    hull: Any,
    interior: Any,
    vis: Any,
    dist: Any,
    origin: bool,
    star: bool,
    solved: Any,
) -> Any:
    """The hull of ``pts`` into ``hull`` (the rows inserted in order after the starting
    simplex's), or with ``star`` only the star of the origin (row 0; the facets through it: the
    cone's, for a pointed cone): (status, count). With ``origin`` (row 0 is the origin and
    starts the simplex) every other row is inserted, the simplex's again too (as the cone's hull
    always did: a no-op, they lie on the hull); else the simplex's rows are skipped."""
    alive = hull[4]
    alive[:] = False
    chosen = np.zeros(7, dtype=np.int64)
    status = _initial(pts, tol, hull, interior, origin, star, chosen)
    if status != OK:
        return status, 0
    skip = np.zeros(pts.shape[0], dtype=np.bool_)
    skip[0] = origin
    if not origin:
        for k in range(7):
            skip[chosen[k]] = True
    count = 7
    for p in range(pts.shape[0]):
        if skip[p]:
            continue
        status, count = _insert(pts, p, tol, hull, count, interior, vis, dist, star, solved)
        if status != OK:
            return status, count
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


# the epsilon ranking's hull: built once per fixed set, candidates inserted into copies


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
    hull = (
        np.full((cap, 6), -1, dtype=np.int64),
        np.zeros((cap, 6)),
        np.zeros(cap),
        np.full((cap, 6), -1, dtype=np.int64),
        np.zeros(cap, dtype=np.bool_),
    )
    interior = np.zeros(6)
    vis, dist, solved = np.empty(cap, dtype=np.bool_), np.empty(cap), np.zeros(1, dtype=np.int64)
    status, count = _build(pts, tol, hull, interior, vis, dist, False, False, solved)
    if status == OK:  # every facet must support every point
        status = _supports(pts, tol, hull, count)
    if status != OK:
        count = 0
    v2, n2, o2, b2 = _compact(hull[0], hull[1], hull[2], hull[3], hull[4], count)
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
    vis, dist = np.empty(cap, dtype=np.bool_), np.empty(cap)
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
        hull = (verts, nrm, off, nbr, alive)
        for j in range(m):
            st, count = _insert(
                pts, nf + order_in[j], t, hull, count, interior, vis, dist, False, solved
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
            vis, dist = np.empty(cap, dtype=np.bool_), np.empty(cap)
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


# the fixed cone's hull: the facets through the origin, and its cells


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
    """The hull of ``pts`` (row 0 the origin) by :func:`_build`, with room for the facets
    (retried with more on OVERFLOW), then the support check: (status, hull, count)."""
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
        vis, dist, solved = np.empty(cap, dtype=np.bool_), np.empty(cap), np.zeros(1, np.int64)
        status, count = _build(pts, tol, hull, np.empty(6), vis, dist, True, star, solved)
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


#: the compiled kernels: kernel("_fixed_hull"), kernel("_grasp_scan"), kernel("_cone_facets")
kernel = KernelSet(
    globals(),
    (
        "_hyperplane",
        "_farthest_from_centroid",
        "_start",
        "_initial",
        "_horizon",
        "_pair",
        "_insert",
        "_build",
        "_supports",
        "_compact",
        "_groups",
        "_lexsorted",
        "_cells",
        "_rim",
        "_pointed",
        "_hull",
    ),
    ("_fixed_hull", "_grasp_scan", "_cone_facets"),
)
