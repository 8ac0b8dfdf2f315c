"""Soft fixed contacts that are already force closure under the elliptic law.

When the fixed soft fingers alone are force closure, every candidate completes a force-closure
grasp, and they are decided and certified all at once, without the
brackets or the conic programs of :mod:`planner.closure.bracket`: :func:`soft_fixed_proof`
finds the proof, :func:`soft_fixed_forces` the certificate forces of the candidates.

The proof: each fixed contact's inscribed prisms (the polygon of friction ``cos(a) mu`` times the
torsions ``+-sin(a) gamma'`` for the angles ``a`` of ``SOFT_INSCRIBED_ANGLES``: their corners lie
on the ellipse ``||(f_t / mu, tau' / gamma')|| = f_n``) give ``M`` local forces per contact inside
the elliptic cone; when their wrenches ``W`` (k M, 6) positively span ``R^6``
(:func:`planner.closure.prism.spanning_cover`) so do the elliptic cones.

The certificates (:class:`planner.closure.coulomb.CoulombCertificate`, checked like every
other): the candidate pushes along its normal (slack ``mu``). Its wrench ``g`` is balanced by
the fixed contacts' corners: ``-g`` lies in one of the cover's seven closed simplicial cones,
``-g = B c`` with ``c >= 0``, which gives forces ``phi_i`` in the closed cones. A strictly
positive dependency ``W^T lam = 0``, ``lam > 0`` (non-negative least squares for ``W^T a =
-W^T 1``, ``lam = 1 + a``) gives forces ``F_i`` strictly inside every cone (a positive
combination of all of a contact's corners) whose wrenches sum to 0, and ``phi_i + t F_i``
(``t > 0``) balances ``g`` with every fixed force strictly inside its cone (the slack is concave
and positively homogeneous: ``s(phi + t F) >= s(phi) + t s(F) > 0``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from planner._types import FloatArray
from planner.closure.bases import BasisSet
from planner.closure.bracket import SOFT_INSCRIBED_ANGLES
from planner.closure.prism import spanning_cover
from planner.closure.wrenches import cone_angles
from planner.config import Tolerances

#: the least-squares residual of the dependency, relative to ``|W^T 1|``, that counts as 0
_DEPENDENCY_RESIDUAL = 1e-10


@functools.lru_cache(maxsize=32)
def inscribed_corners(friction: float, cone_edges: int, gamma: float) -> FloatArray:
    """(M, 4) float: the local forces ``(f_n, f_t1, f_t2, tau')`` at the corners of a soft
    contact's inscribed prisms (``M = 2 m`` per angle of
    :data:`planner.closure.bracket.SOFT_INSCRIBED_ANGLES`), each on
    the ellipse with ``f_n = 1``; ``gamma`` is ``gamma'``."""
    theta = cone_angles(cone_edges)
    rows = []
    for angle in SOFT_INSCRIBED_ANGLES:
        mu_a, tau_a = math.cos(angle) * friction, math.sin(angle) * gamma
        for sign in (1.0, -1.0):
            rows.append(
                np.stack(
                    [
                        np.ones(cone_edges),
                        mu_a * np.cos(theta),
                        mu_a * np.sin(theta),
                        np.full(cone_edges, sign * tau_a),
                    ],
                    axis=1,
                )
            )
    out = np.vstack(rows)
    out.flags.writeable = False  # shared by the cache
    return out


@dataclass(frozen=True)
class SoftFixedProof:
    """Fixed soft contacts proved force closure (module docstring).

    Attributes
    ----------
    cover : BasisSet
        Seven bases of rows of the corners' wrenches (k M, 6) whose cones cover ``R^6``.
    corners : (M, 4) float
        The local corner forces (:func:`inscribed_corners`), row ``contact * M + corner``.
    interior : (k, 4) float
        Local forces strictly inside every fixed contact's cone whose wrenches sum to 0.
    """

    cover: BasisSet
    corners: FloatArray
    interior: FloatArray


def soft_fixed_proof(
    fixed_basis: FloatArray, friction: float, cone_edges: int, gamma: float, tol: Tolerances
) -> SoftFixedProof | None:
    """The proof that the fixed soft contacts with wrench columns ``fixed_basis`` (k, 4, 6)
    (:func:`planner.closure.coulomb.contact_basis`, soft) are force closure under the
    elliptic law, or None when it is not found (the caller then runs the usual test);
    ``cone_edges``: the inscribed prisms' polygon edges, ``gamma``: ``gamma'``. About 0.1 ms
    when the first least-squares try fails, which ends the search."""
    k = len(fixed_basis)
    corners = inscribed_corners(friction, cone_edges, gamma)  # (M, 4)
    flat = np.einsum("md,kdi->kmi", corners, fixed_basis).reshape(k * len(corners), 6)
    cover = spanning_cover(flat, tol)
    if cover is None:
        return None
    total = flat.sum(axis=0)
    a, residual = nnls(flat.T, -total)
    if residual > _DEPENDENCY_RESIDUAL * max(float(np.linalg.norm(total)), 1e-300):
        return None
    interior = (1.0 + a).reshape(k, len(corners)) @ corners
    return SoftFixedProof(cover, corners, interior)


def soft_fixed_forces(proof: SoftFixedProof, cand_basis: FloatArray) -> FloatArray:
    """(V, k + 1, 4) float: certificate forces (fixed contacts first, total normal force 1) of
    every candidate with wrench columns ``cand_basis`` (V, 4, 6), the candidate pushing along
    its normal (module docstring). Unchecked here: the caller checks them
    (:func:`planner.closure.coulomb.check_forces_candidates`) before trusting them."""
    k, n_corner = len(proof.interior), len(proof.corners)
    g = cand_basis[:, 0]  # (V, 6): the candidate's normal force
    coef = np.einsum("bij,vj->vbi", proof.cover.inverse, -g)  # (V, 7, 6)
    best = coef.min(axis=2).argmax(axis=1)
    rows = np.arange(len(g))
    weights = np.zeros((len(g), k * n_corner))
    weights[rows[:, None], proof.cover.indices[best]] = np.maximum(coef[rows, best], 0.0)
    phi = weights.reshape(len(g), k, n_corner) @ proof.corners  # (V, k, 4), closed cones
    scale = np.maximum(phi[:, :, 0].sum(axis=1), 1.0) / float(proof.interior[:, 0].sum())
    forces = np.zeros((len(g), k + 1, 4))
    forces[:, :k] = phi + scale[:, None, None] * proof.interior[None]
    forces[:, k, 0] = 1.0
    forces /= forces[:, :, 0].sum(axis=1)[:, None, None]
    return forces
