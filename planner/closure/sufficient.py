"""The paper's sufficient test (Proposition 9), vectorised over candidates and bases.

A candidate completes force closure if, for some selected basis ``B`` and some tested wrench ``g``
of its friction cone, ``B^-1 g < 0`` strictly. Tested wrenches are normalised to a unit *normal*
force component (``n_in . f = 1``): the normal wrench ``(n_in; r x n_in / rho)`` and the ``m``
edge wrenches scaled by ``sqrt(1 + mu^2)``. Margins are then comparable across wrenches and
candidates: the distance from ``-g`` to the boundary of ``cone(B)`` (see
:func:`planner.closure.bases.basis_margins`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner._types import BoolArray, FloatArray, IntArray, Normals, Points
from planner.closure.bases import BasisSet, exact_margins, max_projection, stacked_rows
from planner.closure.wrenches import friction_cone_edges, wrenches_of_forces
from planner.config import DEFAULT_TOLERANCES, Tolerances

#: floats of the (chunk, J, nb, 6) intermediate, bounding the memory of one chunk (~4 MB in float32)
_CHUNK_FLOATS = 1_000_000


def candidate_wrenches(
    points: Points,
    normals: Normals,
    friction: float,
    cone_edges: int,
    center: FloatArray,
    torque_scale: float,
    include_edges: bool = True,
) -> FloatArray:
    """Wrenches tested for each candidate, with unit normal force.

    Returns
    -------
    wrenches : (V, J, 6) float
        ``J = 1 + m`` (normal, then edges ``0 .. m-1``), or ``J = 1`` without edges.
    """
    n_in = -normals
    forces = n_in[:, None, :]
    if include_edges:
        edges = friction_cone_edges(normals, friction, cone_edges) * np.sqrt(1.0 + friction**2)
        forces = np.concatenate([forces, edges], axis=1)
    return wrenches_of_forces(points, forces, center, torque_scale)


@dataclass(frozen=True)
class SufficientOutcome:
    """Per-candidate outcome of the sufficient test.

    Attributes
    ----------
    accepted : (V,) bool
        Some (basis, wrench) pair has ``B^-1 g < 0`` strictly (margin > tol.strict).
    margin : (V,) float
        Best margin over all pairs: the distance from ``-g`` to the boundary of ``cone(B)``
        (positive exactly where accepted).
    basis : (V,) int
        Position in the basis set of the best pair's basis.
    wrench : (V,) int
        Index of the best pair's wrench: 0 normal, ``1 + j`` edge ``j``.
    """

    accepted: BoolArray
    margin: FloatArray
    basis: IntArray
    wrench: IntArray


def sufficient_test(
    bases: BasisSet, wrenches: FloatArray, tol: Tolerances = DEFAULT_TOLERANCES
) -> SufficientOutcome:
    """Test every candidate against every basis.

    Parameters
    ----------
    bases : BasisSet, nb bases
    wrenches : (V, J, 6) float
        Tested wrenches per candidate (see :func:`candidate_wrenches`).

    Returns
    -------
    SufficientOutcome

    Notes
    -----
    The best pair per candidate is chosen from float32 margins and then re-checked in float64, so
    an acceptance is always exact to float64; a candidate whose best margin is within ~1e-6 of 0
    may be missed (the test is incomplete anyway; the exact mode decides it).
    """
    n_cand, n_wr = wrenches.shape[:2]
    nb = len(bases)
    margin = np.full(n_cand, -np.inf)
    best_basis = np.zeros(n_cand, dtype=np.intp)
    best_wrench = np.zeros(n_cand, dtype=np.intp)
    if nb == 0 or n_cand == 0:
        return SufficientOutcome(margin > tol.strict, margin, best_basis, best_wrench)
    rows = stacked_rows(bases)
    chunk = max(1, _CHUNK_FLOATS // (n_wr * nb * 6))
    for start in range(0, n_cand, chunk):
        stop = min(start + chunk, n_cand)
        depth = -max_projection(rows, wrenches[start:stop].reshape(-1, 6), nb)
        depth = depth.reshape(stop - start, n_wr * nb)
        best = depth.argmax(axis=1)
        best_wrench[start:stop] = best // nb
        best_basis[start:stop] = best % nb
    # the screening pass is float32: recompute the chosen pair's margin in float64
    chosen = wrenches[np.arange(n_cand), best_wrench]
    margin = exact_margins(bases, best_basis, chosen)
    return SufficientOutcome(margin > tol.strict, margin, best_basis, best_wrench)
