"""6D bases extracted from the fixed contacts' primitive wrenches, and how to choose them.

A basis is a 6-subset of the ``N = k m`` fixed primitive wrenches whose 6 x 6 matrix ``B``
(columns are the wrenches) is well conditioned. A candidate wrench ``g`` with ``B^-1 g < 0``
strictly completes force closure (the paper's Proposition 9): ``-g`` lies in the open simplicial
cone ``cone(B)``, which is inside ``C = cone(W)``.

Selections:

* ``"random"`` -- the paper's choice: uniformly random 6-subsets.
* ``"lp_margin"`` -- ours. The pool is the set of simplicial cones of a triangulation of ``C``
  (:func:`triangulation_pool`): together they cover all of ``C``, so every wrench that *any*
  basis certifies is certified by one of them, up to their shared walls. The score of a basis on
  a target wrench ``g`` is its *margin*: the
  radius of the largest ball around ``-g`` inside ``cone(B)``, i.e. the optimum of the LP
  ``max r s.t. x + r u in cone(B) for all |u| <= 1``. It has the closed form
  ``min_i -(B^-1 g)_i / |row_i(B^-1)|`` (proof in :func:`basis_margins`). Targets are the
  normal and edge wrenches of a seeded sample of the candidates that lie inside ``-int(C)``
  (known from ``C``'s facets), so only wrenches that *can* be certified count. From the pool a
  greedy maximum-coverage pass picks, one at a time, the basis with a positive margin
  on the most targets not yet covered (ties: the largest total margin), starting a new round of
  coverage when every coverable target is covered, so the chosen bases spread over the part of
  ``-C`` where candidate wrenches actually fall instead of crowding at its centre.
* ``"all"`` -- every 6-subset (for the benchmark; enumerated only when there are at most
  ``ALL_BASES_LIMIT``, otherwise a seeded sample of that size).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from math import comb

import numpy as np
import numpy.typing as npt

from planner._types import FloatArray, IntArray, Wrenches
from planner.closure.hull import EXACT_FIRST, delaunay
from planner.config import DEFAULT_TOLERANCES, Tolerances

ALL_BASES_LIMIT = 200_000
#: a basis whose determinant is not above this in magnitude is singular
_DET_TOL = 1e-14


@dataclass(frozen=True)
class BasisSet:
    """A set of 6D bases of the fixed wrenches.

    Attributes
    ----------
    indices : (nb, 6) int
        Rows of the flattened fixed wrenches ``W`` (row ``contact * m + edge``) forming each basis.
    inverse : (nb, 6, 6) float
        ``B^-1`` of each basis (``B[:, i] = W[indices[b, i]]``).
    unit_rows : (nb, 6, 6) float
        ``B^-1`` with each row scaled to unit length: ``-(unit_rows @ g)`` are the distances from
        ``-g`` to the facet hyperplanes of ``cone(B)``.
    """

    indices: IntArray
    inverse: FloatArray
    unit_rows: FloatArray

    def __len__(self) -> int:
        return int(self.indices.shape[0])

    def take(self, rows: IntArray) -> BasisSet:
        """The bases at positions ``rows``."""
        return BasisSet(self.indices[rows], self.inverse[rows], self.unit_rows[rows])


def _all_subsets(n: int) -> IntArray:
    """(C(n, 6), 6) int: every sorted 6-subset of ``range(n)``, in lexicographic order."""
    from itertools import combinations

    return np.array(list(combinations(range(n), 6)), dtype=np.intp).reshape(-1, 6)


def _random_subsets(n: int, count: int, rng: np.random.Generator) -> IntArray:
    """(<= count, 6) int: distinct sorted random 6-subsets of ``range(n)``."""
    total = comb(n, 6)
    if total <= 4 * count:
        subsets = _all_subsets(n)
        return subsets[np.sort(rng.permutation(total)[: min(count, total)])]
    keys = rng.random((int(count * 1.2) + 8, n)).argsort(axis=1)[:, :6]
    keys.sort(axis=1)
    unique = np.unique(keys, axis=0)
    return unique[rng.permutation(len(unique))[:count]]


def _invert(
    wrenches: Wrenches, subsets: IntArray, tol: Tolerances
) -> tuple[npt.NDArray[np.bool_], FloatArray, FloatArray]:
    """(nb,) bool well-conditioned, (nb, 6, 6) inverses and unit-row inverses of the subsets
    (zeros where not well-conditioned); see :func:`make_bases`."""
    mats = wrenches[subsets].transpose(0, 2, 1)
    det = np.linalg.det(mats)
    ok = np.abs(det) > _DET_TOL
    inv = np.zeros_like(mats)
    inv[ok] = np.linalg.inv(mats[ok])
    cond = np.linalg.norm(mats, axis=(1, 2)) * np.linalg.norm(inv, axis=(1, 2))
    ok &= np.isfinite(cond) & (cond < tol.basis_condition)
    inv[~ok] = 0.0
    norms = np.linalg.norm(inv, axis=2, keepdims=True)
    rows = np.divide(inv, norms, out=np.zeros_like(inv), where=norms > 0)
    return ok, inv, rows


def make_bases(
    wrenches: Wrenches, subsets: IntArray, tol: Tolerances = DEFAULT_TOLERANCES
) -> BasisSet:
    """Invert the 6-subsets of ``wrenches`` and keep the well-conditioned ones.

    Parameters
    ----------
    wrenches : (N, 6) float
        Flattened fixed primitive wrenches.
    subsets : (nb, 6) int
        Candidate 6-subsets (rows of ``wrenches``).

    Returns
    -------
    BasisSet
        Only subsets whose condition number (Frobenius estimate ``|B| |B^-1|``) is below
        ``tol.basis_condition``; order preserved.
    """
    if len(subsets) == 0:
        empty = np.zeros((0, 6, 6))
        return BasisSet(np.zeros((0, 6), dtype=np.intp), empty, empty)
    ok, inv, rows = _invert(wrenches, subsets, tol)
    return BasisSet(subsets[ok], inv[ok], rows[ok])


def stacked_rows(bases: BasisSet) -> FloatArray:
    """(6, 6 nb) float: ``unit_rows`` laid out so that row ``i`` of basis ``b`` is column
    ``i * nb + b`` (the max over ``i`` is then a max of 6 contiguous blocks)."""
    nb = len(bases)
    return bases.unit_rows.transpose(1, 0, 2).reshape(6 * nb, 6).T.copy()


def max_projection(rows: FloatArray, targets: Wrenches, nb: int) -> npt.NDArray[np.float32]:
    """(T, nb) float32: ``max_i (unit_rows[b] @ g_t)_i`` for stacked rows (see ``stacked_rows``).

    Computed in float32 (a matrix product with inner dimension 6 is several times faster than in
    float64 here): a *screening* value, accurate to ~1e-6. Callers that accept a basis recompute
    its margin in float64 (:func:`exact_margins`) before trusting it.
    """
    proj = targets.astype(np.float32) @ rows.astype(np.float32)
    out = proj[:, :nb].copy()
    for i in range(1, 6):
        np.maximum(out, proj[:, i * nb : (i + 1) * nb], out=out)
    return out


def basis_margins(bases: BasisSet, targets: Wrenches) -> FloatArray:
    """Margin of every basis on every target wrench.

    The margin of basis ``B`` on ``g`` is the LP optimum
    ``max r  s.t.  -g + r u in cone(B)  for every |u| <= 1``. Closed form: ``cone(B)`` is
    ``{x : B^-1 x >= 0}``, an intersection of 6 half-spaces with inward normals ``c_i``
    (rows of ``B^-1``). A ball of radius ``r`` around ``x`` lies in the half-space
    ``c_i . y >= 0`` iff ``c_i . x >= r |c_i|``, so the largest ball has
    ``r = min_i c_i . x / |c_i|``; with ``x = -g`` that is ``min_i -(B^-1 g)_i / |c_i|``. It is
    positive exactly when ``B^-1 g < 0`` strictly (the sufficient test), and it is the distance
    from ``-g`` to the boundary of ``cone(B)`` when positive.

    Parameters
    ----------
    bases : BasisSet, nb bases
    targets : (T, 6) float

    Returns
    -------
    margins : (nb, T) float
        Screening values from a float32 product (accurate to ~1e-6); recompute a chosen basis's
        margin with :func:`exact_margins` before relying on its sign.
    """
    if len(bases) == 0:
        return np.zeros((0, len(targets)))
    proj = max_projection(stacked_rows(bases), targets, len(bases))
    return -proj.T.astype(np.float64)


def exact_margins(bases: BasisSet, which: IntArray, targets: Wrenches) -> FloatArray:
    """(T,) float64: the margin of basis ``which[t]`` on ``targets[t]`` (:func:`basis_margins`)."""
    return -np.einsum("tij,tj->ti", bases.unit_rows[which], targets).max(axis=1)


def triangulation_pool(
    wrenches: Wrenches, rng: np.random.Generator, tol: Tolerances = DEFAULT_TOLERANCES
) -> BasisSet:
    """Bases that triangulate the cone ``C = cone(W)``.

    The Delaunay triangulation of ``{0} u W`` triangulates ``conv({0} u W)``, which coincides with
    ``C`` near the origin (see :mod:`planner.closure.cone`); the simplices at the origin are
    therefore simplicial cones ``cone(B)`` whose union is ``C``. Any wrench with ``-g`` in
    ``int(C)``, off the cells' shared walls, is certified by exactly one of them. Falls back to a
    seeded random pool when qhull cannot triangulate (the origin is then not a vertex).
    """
    points = np.vstack([np.zeros((1, 6)), wrenches])
    scale = float(np.max(np.linalg.norm(wrenches, axis=1)))
    # an attempt whose triangulation has no simplex at the origin is refused: the next one runs
    tri = delaunay(points / scale, EXACT_FIRST, accept=lambda t: bool((t.simplices == 0).any()))
    if tri.result is not None:
        cells = tri.result.simplices[(tri.result.simplices == 0).any(axis=1)]
        star = np.sort(cells, axis=1)[:, 1:] - 1
    else:
        star = _random_subsets(len(wrenches), 400, rng)
    return make_bases(wrenches, np.unique(star, axis=0), tol)


def pulling_pool(
    wrenches: Wrenches,
    cells: IntArray,
    apexes: int = 3,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> BasisSet:
    """Bases of pulling triangulations of ``C = cone(W)`` from a few of its generators.

    For a generator ``a`` of a pointed cone ``C``, the cones ``cone(a, F)`` over the boundary
    cells ``F`` not containing ``a`` cover ``C`` (every ray of ``C`` leaves it through the
    boundary, away from ``a``). The cells come with the fixed cone's facets
    (:attr:`planner.closure.cone.FixedCone.cells`), so this costs no extra qhull call, unlike
    :func:`triangulation_pool`. Several apexes (generators spread evenly over the wrench rows,
    row 0 first) give overlapping covers and so larger certificate margins.

    Parameters
    ----------
    wrenches : (N, 6) float
        Flattened fixed primitive wrenches.
    cells : (S, 5) int
        Boundary cells (rows of ``wrenches``).
    apexes : int
        Number of apex generators.

    Returns
    -------
    BasisSet
        Empty when ``cells`` is empty.
    """
    if len(cells) == 0:
        return make_bases(wrenches, np.zeros((0, 6), dtype=np.intp), tol)
    subsets = []
    for a in pulling_apexes(len(wrenches), apexes):
        use = cells[~(cells == a).any(axis=1)]
        subsets.append(np.sort(np.hstack([np.full((len(use), 1), a), use]), axis=1))
    return make_bases(wrenches, np.unique(np.vstack(subsets), axis=0), tol)


@dataclass(frozen=True)
class PullingCover:
    """The pulling triangulation of ``C`` from one generator, grouped by facet.

    Attributes
    ----------
    apex : int
        Row of the fixed wrenches ``W`` pulled from.
    bases : BasisSet
        ``cone(apex, F)`` for the boundary cells ``F`` of
        :attr:`planner.closure.cone.FixedCone.cells`
        not containing the apex (well-conditioned ones only).
    start : (F + 1,) int
    members : (nb,) int
        The bases over the cells of facet ``f`` are ``members[start[f]:start[f + 1]]``.
    apex_dot : (F,) float
        ``facets @ W[apex]`` (0 on the facets through the apex, negative on the others).
    """

    apex: int
    bases: BasisSet
    start: IntArray
    members: IntArray
    apex_dot: FloatArray


def pulling_apexes(n_wrenches: int, apexes: int = 3) -> list[int]:
    """The apex generators of :func:`pulling_pool` (evenly spread over the rows, row 0 first)."""
    step = max(1, n_wrenches // max(apexes, 1))
    return list(range(0, n_wrenches, step)[:apexes])


def cover_apexes(
    wrenches: Wrenches, facets: FloatArray, apexes: int = 3, scale: float | None = None
) -> list[int]:
    """Apexes for :func:`pulling_cover`: those of :func:`pulling_apexes` that are off some
    facet (an apex on every facet, e.g. in the boundary hyperplane of a half-space, pulls
    nothing), topped up to ``apexes`` with other generators off some facet, evenly spread
    (a half-space's pinch puts two of the three default apexes in its hyperplane, and a
    witness on a wall of the one left then took the slow searches); else the generator
    deepest inside the cone.

    Parameters
    ----------
    wrenches : (N, 6) float
    facets : (F, 6) float
        Unit outward facet normals of ``C``.
    apexes : int
    scale : float, optional
        The largest row norm of ``wrenches`` when the caller has it (computed otherwise).

    Returns
    -------
    list of int
        Rows of ``wrenches``, the default ones (row 0 first) before the others.
    """
    if scale is None:
        scale = float(np.max(np.linalg.norm(wrenches, axis=1)))
    off = -(wrenches @ facets.T).min(axis=1) if len(facets) else np.zeros(len(wrenches))
    usable = off > 1e-9 * scale
    chosen = [a for a in pulling_apexes(len(wrenches), apexes) if usable[a]]
    if len(chosen) < apexes:
        usable[chosen] = False
        rest = np.flatnonzero(usable)
        chosen += [int(rest[i]) for i in pulling_apexes(len(rest), apexes - len(chosen))]
    if not chosen and len(wrenches):
        chosen = [int(np.argmax(off))]
    return chosen


def pulling_cover(
    wrenches: Wrenches,
    facets: FloatArray,
    cells: IntArray,
    apex: int,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> PullingCover:
    """The :class:`PullingCover` of ``C = cone(wrenches)`` from generator ``apex``.

    One compiled pass (:func:`planner.closure._basis_kernels._pulling_cover`); the same bases,
    groups and order as :func:`pulling_cover_numpy`, the inverses equal to rounding. Raises
    ValueError for cells or an apex that are not rows of ``wrenches`` (the kernel does not
    check its indices).

    Parameters
    ----------
    wrenches : (N, 6) float
    facets : (F, 6) float
        Unit outward facet normals of ``C`` (:class:`planner.closure.cone.FixedCone`).
    cells : (S, 5) int
        Its boundary cells.
    apex : int
    """
    from planner.closure import _basis_kernels

    w = _basis_kernels.kernel_input(wrenches)
    fac = _basis_kernels.kernel_input(facets)
    cell_rows = _basis_kernels.kernel_input(cells, np.intp)
    n_cells, n_fac = len(cell_rows), len(fac)
    if w.shape[1:] != (6,) or fac.shape[1:] != (6,) or not 0 <= apex < len(w):
        raise ValueError(
            f"pulling_cover: (N, 6) wrenches, (F, 6) facets, apex in [0, N); got {apex}"
        )
    if n_cells and (
        cell_rows.shape[1:] != (5,) or cell_rows.min() < 0 or cell_rows.max() >= len(w)
    ):
        raise ValueError("pulling_cover: cells must be (S, 5) rows of the wrenches")
    subsets = np.zeros((n_cells, 6), dtype=np.intp)
    inverse = np.zeros((n_cells, 6, 6))
    unit_rows = np.zeros((n_cells, 6, 6))
    members = np.zeros(n_cells, dtype=np.intp)
    start = np.zeros(n_fac + 1, dtype=np.intp)
    count = 0
    if n_cells and n_fac:
        count = _basis_kernels.pulling_cover_kernel(
            w,
            fac,
            cell_rows,
            int(apex),
            _DET_TOL,
            float(tol.basis_condition),
            subsets,
            inverse,
            unit_rows,
            members,
            start,
        )
    bases = BasisSet(subsets[:count], inverse[:count], unit_rows[:count])
    return PullingCover(int(apex), bases, start, members[:count], fac @ w[apex])


def pulling_cover_numpy(
    wrenches: Wrenches,
    facets: FloatArray,
    cells: IntArray,
    apex: int,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> PullingCover:
    """The :class:`PullingCover` of ``C = cone(wrenches)`` from generator ``apex``, in numpy
    (the reference for :func:`pulling_cover`, which the tests compare with it).

    Parameters
    ----------
    wrenches : (N, 6) float
    facets : (F, 6) float
        Unit outward facet normals of ``C`` (:class:`planner.closure.cone.FixedCone`).
    cells : (S, 5) int
        Its boundary cells.
    apex : int
    """
    use = cells[~(cells == apex).any(axis=1)]
    n_fac = len(facets)
    if len(use) == 0 or n_fac == 0:
        empty = make_bases(wrenches, np.zeros((0, 6), dtype=np.intp), tol)
        return PullingCover(
            apex,
            empty,
            np.zeros(n_fac + 1, dtype=np.intp),
            np.zeros(0, dtype=np.intp),
            facets @ wrenches[apex],
        )
    # the facet each cell lies in: the facet hyperplane through its 5 generators
    # (from the (N, F) products, not the (S, 5, F) ones: far fewer)
    facet_of = np.abs((wrenches @ facets.T)[use]).max(axis=1).argmin(axis=1)
    subsets = np.sort(np.hstack([np.full((len(use), 1), apex), use]), axis=1)
    ok, inv, rows = _invert(wrenches, subsets, tol)
    bases = BasisSet(subsets[ok], inv[ok], rows[ok])
    f_ok = facet_of[ok]
    members = np.argsort(f_ok, kind="stable")
    start = np.searchsorted(f_ok[members], np.arange(n_fac + 1))
    return PullingCover(apex, bases, start, members, facets @ wrenches[apex])


def pulling_certificates(
    covers: Sequence[PullingCover | Callable[[], PullingCover]],
    facets: FloatArray,
    targets: Wrenches,
    scale: float,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> tuple[IntArray, FloatArray, FloatArray, npt.NDArray[np.bool_]]:
    """Certificate bases for wrenches ``g`` with ``-g`` in ``int(C)``, by ray shooting.

    With the apex ``a`` of a pulling triangulation, ``x = -g - t a`` leaves ``C`` at the least
    ``t_f = (a_f . (-g)) / (a_f . a)`` over the facets not through ``a``, in a boundary cell
    ``F`` of that facet; then ``-g`` lies in ``cone(a, F)``, whose basis ``B`` has
    ``B^-1 g <= 0``. So each target costs one pass over the facets and a few 6 x 6 products (the
    cells of one facet) instead of a search through every basis. A target on a wall between
    cells (margin not above ``tol.strict``) tries the next apex; what is left is not found.

    Parameters
    ----------
    covers : list of PullingCover, or of functions returning one
        Tried in order (a function is called only when some target is still left).
    facets : (F, 6) float
    targets : (U, 6) float
    scale : float
        Largest norm of the fixed wrenches (for the test "facet through the apex").

    Returns
    -------
    indices : (U, 6) int
        Rows of the fixed wrenches forming each basis.
    coefficients : (U, 6) float
        ``B^-1 g``.
    margins : (U,) float
        The basis margin of ``g`` (:func:`basis_margins`).
    found : (U,) bool
    """
    from planner.closure import _basis_kernels

    n = len(targets)
    indices = np.zeros((n, 6), dtype=np.intp)
    coeffs = np.zeros((n, 6))
    margins = np.zeros(n)
    found = np.zeros(n, dtype=bool)
    g = _basis_kernels.kernel_input(targets)
    fac = _basis_kernels.kernel_input(facets.T)  # (6, F)
    for item in covers:
        if n == 0 or found.all():
            break
        cover = item if isinstance(item, PullingCover) else item()
        if len(cover.bases) == 0:
            continue
        _basis_kernels.ray_certificates(
            g,
            fac,
            _basis_kernels.kernel_input(cover.apex_dot),
            _basis_kernels.kernel_input(cover.start, np.intp),
            _basis_kernels.kernel_input(cover.members, np.intp),
            _basis_kernels.kernel_input(cover.bases.indices, np.intp),
            _basis_kernels.kernel_input(cover.bases.inverse),
            _basis_kernels.kernel_input(cover.bases.unit_rows),
            1e-9 * scale,
            float(tol.strict),
            indices,
            coeffs,
            margins,
            found,
        )
    return indices, coeffs, margins, found


def select_random(
    wrenches: Wrenches, count: int, rng: np.random.Generator, tol: Tolerances = DEFAULT_TOLERANCES
) -> BasisSet:
    """The paper's selection: ``count`` uniformly random well-conditioned bases."""
    n = len(wrenches)
    subsets = _random_subsets(n, int(count * 1.5) + 16, rng)
    bases = make_bases(wrenches, subsets, tol)
    return bases.take(np.arange(min(count, len(bases))))


def select_all(
    wrenches: Wrenches, rng: np.random.Generator, tol: Tolerances = DEFAULT_TOLERANCES
) -> BasisSet:
    """Every well-conditioned basis (a seeded sample of ``ALL_BASES_LIMIT`` when there are more)."""
    n = len(wrenches)
    if comb(n, 6) <= ALL_BASES_LIMIT:
        subsets = _all_subsets(n)
    else:
        subsets = _random_subsets(n, ALL_BASES_LIMIT, rng)
    return make_bases(wrenches, subsets, tol)


def select_lp_margin(
    pool: BasisSet,
    count: int,
    targets: Wrenches,
    target_groups: IntArray,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> BasisSet:
    """Greedy maximum coverage of target wrenches by basis margin (see the module docstring).

    Parameters
    ----------
    pool : BasisSet
        Bases to choose from (:func:`triangulation_pool`).
    count : int
        Number of bases to return (fewer if the pool has fewer).
    targets : (T, 6) float
        Target wrenches ``g`` (each with ``-g`` inside ``int(C)``).
    target_groups : (T,) int
        The sample candidate each target belongs to, ``0 .. S-1``: a candidate counts as covered
        when a basis has a positive margin on any of its wrenches.

    Returns
    -------
    BasisSet
    """
    if len(pool) <= count:
        return pool
    if len(targets) == 0:
        return pool.take(np.arange(count))
    margins = basis_margins(pool, targets)
    # a group is covered when any of its targets is: reduce over runs of equal group ids
    order = np.argsort(target_groups, kind="stable")
    sorted_groups = target_groups[order]
    starts = np.flatnonzero(np.r_[True, sorted_groups[1:] != sorted_groups[:-1]])
    positive = margins[:, order] > tol.strict
    hit = np.logical_or.reduceat(positive, starts, axis=1)
    # pack each basis's covered groups into bits, so a greedy step is a popcount
    words = np.packbits(hit, axis=1, bitorder="little")
    pad = (-words.shape[1]) % 8
    words = np.pad(words, ((0, 0), (0, pad))).view(np.uint64)
    strength = margins.clip(min=0).sum(axis=1)
    strength = strength / (strength.max() + 1e-300)
    coverable = np.bitwise_or.reduce(words, axis=0)
    uncovered = coverable.copy()
    chosen: list[int] = []
    available = np.ones(len(pool), dtype=bool)
    while len(chosen) < count and available.any():
        if not uncovered.any():
            uncovered = coverable.copy()
        gain = np.bitwise_count(words & uncovered).sum(axis=1).astype(np.float64)
        score = np.where(available, gain + strength, -1.0)
        best = int(np.argmax(score))
        chosen.append(best)
        available[best] = False
        uncovered &= ~words[best]
    return pool.take(np.asarray(chosen, dtype=np.intp))
