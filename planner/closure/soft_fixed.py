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

When the first corners' wrenches do not span ``R^6`` (the prisms are a coarse inside of the
ellipse), a finer set is tried: ``FINE_EDGES``-edge polygons at the five elevations of
``FINE_ANGLES`` (on the bench's box602 sets, two of three soft Coulomb force-closure sets are
proved only by it); a first least-squares try that fails ends each search.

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
#: the finer corners' elevations (radians) and least polygon edges, tried when the first
#: corners (``SOFT_INSCRIBED_ANGLES``, ``cone_edges``) give no proof
FINE_ANGLES = tuple(math.radians(a) for a in (15.0, 30.0, 45.0, 60.0, 75.0))
FINE_EDGES = 12


@functools.lru_cache(maxsize=32)
def inscribed_corners(
    friction: float,
    cone_edges: int,
    gamma: float,
    angles: tuple[float, ...] = SOFT_INSCRIBED_ANGLES,
) -> FloatArray:
    """(M, 4) float: the local forces ``(f_n, f_t1, f_t2, tau')`` at the corners of a soft
    contact's inscribed prisms (``M = 2 m`` per elevation of ``angles``, radians in ``(0, pi /
    2)``; by default :data:`planner.closure.bracket.SOFT_INSCRIBED_ANGLES`), each on the
    ellipse with ``f_n = 1``; ``gamma`` is ``gamma'``."""
    theta = cone_angles(cone_edges)
    rows = []
    for angle in angles:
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
    ``cone_edges``: the inscribed prisms' polygon edges, ``gamma``: ``gamma'``. The first
    corners, then the finer ones (module docstring); about 0.1 ms and 0.4 ms when their first
    least-squares tries fail, which ends each search."""
    for corners in (
        inscribed_corners(friction, cone_edges, gamma),
        inscribed_corners(friction, max(cone_edges, FINE_EDGES), gamma, FINE_ANGLES),
    ):
        proof = _corner_proof(fixed_basis, corners, tol)
        if proof is not None:
            return proof
    return None


def _corner_proof(
    fixed_basis: FloatArray, corners: FloatArray, tol: Tolerances
) -> SoftFixedProof | None:
    """:func:`soft_fixed_proof` on the corners ``corners`` (M, 4) of every fixed contact."""
    k = len(fixed_basis)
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
    inverse = proof.cover.inverse  # (7, 6, 6)
    coef = ((-g) @ inverse.reshape(-1, 6).T).reshape(len(g), *inverse.shape[:2])  # (V, 7, 6)
    least = coef[..., 0].copy()  # (V, 7): each basis's least coefficient
    for j in range(1, coef.shape[2]):
        np.minimum(least, coef[..., j], out=least)
    best = least.argmax(axis=1)
    rows = np.arange(len(g))
    idx = proof.cover.indices[best]  # (V, 6) rows of the corners' wrenches
    weight = np.maximum(coef[rows, best], 0.0)  # (V, 6)
    corner_forces = weight[:, :, None] * proof.corners[idx % n_corner]  # (V, 6, 4)
    onto = (idx // n_corner)[:, None, :] == np.arange(k)[None, :, None]  # (V, k, 6): contact
    phi = onto.astype(float) @ corner_forces  # (V, k, 4): closed cones
    scale = np.maximum(phi[:, :, 0].sum(axis=1), 1.0) / float(proof.interior[:, 0].sum())
    forces = np.zeros((len(g), k + 1, 4))
    forces[:, :k] = phi + scale[:, None, None] * proof.interior[None]
    forces[:, k, 0] = 1.0
    forces /= forces[:, :, 0].sum(axis=1)[:, None, None]
    return forces
