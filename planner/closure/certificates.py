"""Checkable certificates of force closure.

A certificate says: these 6 fixed primitive wrenches form a basis ``B``, this wrench ``g`` lies in
the n-th finger's linearised friction cone, and ``beta = B^-1 g`` is strictly negative. By the
paper's Proposition 3, the 7 vectors then positively span R^6, so the grasp is force closure.
:func:`verify_certificate` re-checks all of it from the raw contacts, trusting nothing computed by
the planner.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import nnls

from planner._types import FloatArray, IntArray
from planner.closure.wrenches import friction_cone_edges
from planner.config import DEFAULT_TOLERANCES, Tolerances
from planner.validation import MAX_COORDINATE, as_rows, as_vector, checked_physics, unit_normals


@dataclass(frozen=True)
class Certificate:
    """A force-closure certificate for one candidate.

    Attributes
    ----------
    candidate : int
        Index of the candidate it certifies.
    basis : (6, 2) int
        ``(fixed contact, cone edge)`` index pairs of the 6 fixed primitive wrenches forming ``B``.
    wrench : (6,) float
        The n-th finger wrench ``g = (f; (p - c) x f / rho)``, with ``f`` in its linearised cone
        and a unit normal component ``n_in . f = 1``.
    coefficients : (6,) float
        ``beta = B^-1 g``, every entry strictly negative.
    """

    candidate: int
    basis: IntArray
    wrench: FloatArray
    coefficients: FloatArray

    def to_dict(self) -> dict[str, object]:
        """Plain-Python form (lists), the shape the JSON API uses."""
        return {
            "basis": self.basis.tolist(),
            "wrench": self.wrench.tolist(),
            "coefficients": self.coefficients.tolist(),
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], candidate: int = -1) -> Certificate:
        """The certificate of its :meth:`to_dict` document (``to_dict`` of the result gives the
        document back). The document does not carry ``candidate``: -1 unless given."""
        return cls(
            candidate=int(candidate),
            basis=np.array(doc["basis"], dtype=np.intp).reshape(6, 2),
            wrench=np.array(doc["wrench"], dtype=np.float64).reshape(6),
            coefficients=np.array(doc["coefficients"], dtype=np.float64).reshape(6),
        )


@dataclass(frozen=True)
class CertificateCheck:
    """Outcome of :func:`verify_certificate`.

    Attributes
    ----------
    valid : bool
    reasons : tuple of str
        Why it is invalid (empty when valid).
    margin : float
        ``min_i -beta_i / |row_i(B^-1)|``, recomputed (the distance from ``-g`` to the boundary of
        ``cone(B)``); ``nan`` when ``B`` could not be formed.
    """

    valid: bool
    reasons: tuple[str, ...]
    margin: float


def verify_certificate(
    certificate: Certificate,
    fixed_points: object,
    fixed_normals: object,
    point: object,
    normal: object,
    *,
    friction: float,
    cone_edges: int,
    center: object,
    torque_scale: float,
    torsional_friction: float = 0.0,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> CertificateCheck:
    """Re-check a certificate from scratch.

    Parameters
    ----------
    certificate : Certificate
    fixed_points : (k, 3) float, metres
    fixed_normals : (k, 3) float, outward normals
    point : (3,) float, metres -- the certified candidate's position
    normal : (3,) float -- its outward normal
    friction, cone_edges, center, torque_scale
        As given to :func:`planner.nth_finger`.
    torsional_friction : float, metres
        Soft fingers linearised (edge indices then run to ``2 m``, the ``-gamma`` ones from
        ``m``; the wrench may add a torsion ``s n_in / rho`` with ``|s| <= gamma n_in . f``).

    Returns
    -------
    CertificateCheck
    """
    fp = as_rows(fixed_points, "fixed_points", min_rows=1, max_abs=MAX_COORDINATE)
    fn = unit_normals(fixed_normals, "fixed_normals", len(fp))
    p = as_vector(point, "point", max_abs=MAX_COORDINATE)
    n = unit_normals(as_vector(normal, "normal").reshape(1, 3), "normal", 1)
    contact = checked_physics(friction, cone_edges, center, torque_scale, torsional_friction)
    mu, m, gamma = contact.friction, contact.cone_edges, contact.torsional_friction
    c, rho = contact.frame
    n_gen = 2 * m if gamma > 0 else m
    reasons: list[str] = []
    basis = np.asarray(certificate.basis)
    g = np.asarray(certificate.wrench, dtype=np.float64)
    beta = np.asarray(certificate.coefficients, dtype=np.float64)
    if basis.shape != (6, 2) or g.shape != (6,) or beta.shape != (6,):
        return CertificateCheck(
            False, ("basis must be (6, 2), wrench and coefficients (6,)",), np.nan
        )
    if not (np.all(np.isfinite(g)) and np.all(np.isfinite(beta))):
        return CertificateCheck(False, ("wrench and coefficients must be finite",), np.nan)
    if basis[:, 0].min() < 0 or basis[:, 0].max() >= len(fp) or basis[:, 1].min() < 0:
        return CertificateCheck(False, ("basis names a contact or edge out of range",), np.nan)
    if basis[:, 1].max() >= n_gen:
        return CertificateCheck(False, ("basis names a contact or edge out of range",), np.nan)
    if len({(int(a), int(b)) for a, b in basis}) != 6:
        return CertificateCheck(False, ("basis repeats a wrench",), np.nan)
    wrenches = contact.wrenches(fp, fn)
    mat = wrenches[basis[:, 0], basis[:, 1]].T
    try:
        inv = np.linalg.inv(mat)
    except np.linalg.LinAlgError:
        return CertificateCheck(False, ("the basis matrix is singular",), np.nan)
    cond = np.linalg.norm(mat) * np.linalg.norm(inv)
    if not np.isfinite(cond) or cond > tol.basis_condition:
        reasons.append(f"the basis is ill-conditioned (condition ~ {cond:.3g})")
    # g must be the wrench of a force at the candidate, inside its linearised cone
    force = g[:3]
    scale = max(float(np.linalg.norm(g)), 1e-300)
    torque = np.cross(p - c, force) / rho
    extra = g[3:] - torque
    n_in = -n[0]
    twist = float(extra @ n_in)  # soft fingers: the torsion s / rho about the inward normal
    if gamma == 0:
        twist = 0.0
    if np.linalg.norm(extra - twist * n_in) > 1e-9 * scale:
        reasons.append("the wrench's torque is not (p - c) x f / rho for its force f")
    if abs(twist) * rho > gamma * float(force @ n_in) + 1e-9 * scale * rho:
        reasons.append("the wrench's torsion exceeds gamma times its normal force")
    edges = friction_cone_edges(n, mu, m)[0]
    _, residual = nnls(edges.T, force)
    if residual > 1e-9 * max(float(np.linalg.norm(force)), 1e-300):
        reasons.append("the wrench's force is outside the candidate's linearised friction cone")
    recomputed = inv @ g
    if not np.allclose(recomputed, beta, rtol=1e-6, atol=1e-9 * float(np.abs(recomputed).max())):
        reasons.append("coefficients differ from B^-1 g")
    margin = float(np.min(-recomputed / np.linalg.norm(inv, axis=1)))
    if not margin > tol.strict:
        reasons.append(f"B^-1 g is not strictly negative (margin {margin:.3g})")
    return CertificateCheck(not reasons, tuple(reasons), margin)
