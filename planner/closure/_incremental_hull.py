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

The kernels are in :mod:`planner.closure._hull_kernels`, with the fixed cone's hull
(:mod:`planner.closure._cone_hull`), which is built by the same steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner._types import FloatArray, IntArray
from planner.closure._hull_kernels import (  # the status codes, re-exported
    ILL_CONDITIONED,
    NOT_SUPPORTING,
    OK,
    OPEN_SURFACE,
    OVERFLOW,
    RANK_DEFICIENT,
    kernel,
)

#: coplanarity tolerance, relative to the largest wrench coordinate
TOLERANCE = 1e-11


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
    st, verts, nrm, off, nbr, interior = kernel("_fixed_hull")(pts, TOLERANCE * scale)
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
    kernel("_grasp_scan")(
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


__all__ = [
    "ILL_CONDITIONED",
    "NOT_SUPPORTING",
    "OK",
    "OPEN_SURFACE",
    "OVERFLOW",
    "RANK_DEFICIENT",
    "TOLERANCE",
    "FixedHull",
    "fixed_hull",
    "insert_candidates",
    "warm_up",
]
