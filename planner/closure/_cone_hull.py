"""The fixed cone's facets and boundary cells from a compiled hull of ``{0} u W`` (numba).

Near the origin ``conv({0} u W)`` coincides with ``C = cone(W)`` (:mod:`planner.closure.cone`),
so ``C``'s facets are the hull's facets through the origin, and the hull's simplices that have
the origin as a vertex are the boundary cells. scipy's qhull takes 0.8-1.3 ms for the 18
generators of three contacts (the Python wrapper, a 5D section hull, the minimum-norm point
that chooses it); this beneath-beyond hull in compiled code takes a few tens of microseconds.

The hull is the epsilon ranking's (:mod:`planner.closure._incremental_hull`), built by the same
compiled steps (:mod:`planner.closure._hull_kernels`, where the kernels of both are): a
simplicial hull with neighbours, a point inserted when it lies beyond a facet by more than
``tol``, the facets it sees *and those it is coplanar with* replaced by the cone over the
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
origin lying strictly below every facet across them and on none of them
(:func:`._hull_kernels._rim`). For three contacts at m = 6, ``Q`` is the join of two hexagons
(the pinch's cone sections) and the rim has 48 cells; scipy's joggled qhull, which the caller
keeps as the fallback, took about 0.5 ms for them.
"""

from __future__ import annotations

import numpy as np

from planner._types import FloatArray, IntArray
from planner.closure._hull_kernels import (  # the status codes, re-exported
    ILL_CONDITIONED,
    NOT_POINTED,
    NOT_SUPPORTING,
    OK,
    OPEN_SURFACE,
    OVERFLOW,
    RANK_DEFICIENT,
    kernel,
)

#: coplanarity tolerance of the hull, relative to the largest coordinate of the scaled points
TOLERANCE = 1e-11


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
        others instead (:func:`._hull_kernels._rim`): the triangulated boundary of the hull of
        the generators in its hyperplane, around the origin.
    consistent : bool
        There are cells, and every facet has one (always so when the origin is a vertex; for a
        half-space, the ridges passed :func:`._hull_kernels._rim`'s checks).
    pointed : bool
        ``C`` is pointed with room to spare (every generator clearly inside ``{z . x > 0}``).
    """
    w = np.asarray(wrenches, dtype=np.float64)
    scale = float(np.sqrt((w * w).sum(axis=1).max()))
    pts = np.empty((len(w) + 1, 6))
    pts[0] = 0.0
    np.divide(w, scale, out=pts[1:])
    tol = TOLERANCE * float(np.abs(pts).max())
    status, facets, cells, consistent, pointed = kernel("_cone_facets")(
        pts, tol, 1e3 * strict, dedupe, star
    )
    return int(status), facets, cells, bool(consistent), bool(pointed)


_WARM = [False]


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernel, on a small cone; once per process."""
    if _WARM[0]:
        return
    rng = np.random.default_rng(0)
    cone_facets(np.abs(rng.standard_normal((9, 6))), 1e-9, 1e-7)
    _WARM[0] = True


__all__ = [
    "ILL_CONDITIONED",
    "NOT_POINTED",
    "NOT_SUPPORTING",
    "OK",
    "OPEN_SURFACE",
    "OVERFLOW",
    "RANK_DEFICIENT",
    "TOLERANCE",
    "cone_facets",
    "warm_up",
]
