"""The numpy re-check of a contact-force answer and of an infeasibility certificate, trusting
no solver (what :func:`planner.verify_forces` and every solve run before they answer)."""

from __future__ import annotations

import numpy as np

from planner._types import FloatArray
from planner.forces.arguments import Contacts
from planner.forces.cones import Columns, dual_margins, margins, wrenches
from planner.forces.results import ForceCertificate, ForceCheck


def wrench_scale(wrench: FloatArray, torque_scale: float) -> float:
    """Newtons: ``||w_f|| + ||w_t|| / rho`` (0 for a zero wrench)."""
    return float(np.linalg.norm(wrench[:3]) + np.linalg.norm(wrench[3:]) / torque_scale)


def check_answer(
    contacts: Contacts,
    wrench: FloatArray,
    forces: FloatArray,
    torsion: FloatArray,
    floor: float = 0.0,
) -> ForceCheck:
    """Forces (n, 3) N and torsions (n,) N m: they balance ``wrench`` (residual over the
    scale ``max(wrench scale, largest force, floor)`` at most the tolerance), each lies in its
    cone (margin >= -tol scale), hard fingers have no torsion, normal forces <= ``max_force``.
    ``floor`` (N): the problem's force unit where the wrench may be ~0 (a payload's max_force)."""
    tol = contacts.options.tolerance
    rho = contacts.torque_scale
    n = len(contacts.points)
    if forces.shape != (n, 3) or torsion.shape != (n,):
        return ForceCheck(False, (f"forces must be ({n}, 3) and torsion ({n},)",), np.inf, -np.inf)
    if not (np.isfinite(forces).all() and np.isfinite(torsion).all()):
        return ForceCheck(False, ("forces and torsion must be finite",), np.inf, -np.inf)
    scale = max(wrench_scale(wrench, rho), float(np.abs(forces).max(initial=0.0)), floor, 1e-300)
    total = wrenches(contacts.points, contacts.normals, forces, torsion, contacts.center).sum(0)
    r = total + wrench
    residual = float(np.linalg.norm(np.concatenate([r[:3], r[3:] / rho]))) / scale
    reasons: list[str] = []
    if not residual <= tol:
        reasons.append(f"the forces do not balance the wrench (residual {residual:.3g} > {tol:g})")
    m = margins(contacts.normals, forces, torsion, contacts.model)
    margin = float(m.min())
    if not margin >= -tol * scale:
        reasons.append(f"contact {int(np.argmin(m))} is outside its cone (margin {margin:.3g} N)")
    if contacts.model.torsional_friction == 0 and not np.abs(torsion).max() <= tol * scale * rho:
        reasons.append("a hard finger has a torsion")
    if contacts.max_force is not None:
        f_n = -np.einsum("ij,ij->i", forces, contacts.normals)
        over = f_n - contacts.max_force
        if not over.max() <= tol * scale:
            reasons.append(f"contact {int(np.argmax(over))} pushes more than max_force")
    return ForceCheck(not reasons, tuple(reasons), residual, margin)


def check_certificate(
    contacts: Contacts, cols: Columns, wrench: FloatArray, certificate: ForceCertificate
) -> ForceCheck:
    """A Farkas certificate (:class:`ForceCertificate`) against the contacts' cones: every
    contact's ``W_i^T c + z_i normal_i`` in the dual of its cone (pyramid: against each
    generator's wrench; second-order: a cone condition on it) to the tolerance, ``z >= 0``
    (0 without ``max_force``) and ``c . (-w) + z . max_force < -tol scale``, in the units where
    ``max(||(c_f, rho c_t)||, max z) = 1`` and ``scale`` is the wrench scale (or the largest
    ``max_force``)."""
    tol = contacts.options.tolerance
    rho = contacts.torque_scale
    n = len(contacts.points)
    c = np.asarray(certificate.direction, dtype=np.float64)
    z = np.asarray(certificate.bound_multipliers, dtype=np.float64)
    if c.shape != (6,) or z.shape != (n,) or not (np.isfinite(c).all() and np.isfinite(z).all()):
        return ForceCheck(
            False,
            (f"a certificate needs a finite (6,) direction and ({n},) multipliers",),
            0.0,
            0.0,
        )
    norm = max(
        float(np.linalg.norm(np.concatenate([c[:3], c[3:] * rho]))), float(z.max(initial=0.0))
    )
    if not norm > 0:
        return ForceCheck(False, ("the certificate is zero",), 0.0, 0.0)
    c, z = c / norm, z / norm
    reasons: list[str] = []
    if not z.min(initial=0.0) >= 0.0:
        reasons.append("a bound multiplier is negative")
    upper = contacts.max_force
    if upper is None:
        if z.any():
            reasons.append("bound multipliers without max_force")
        upper = np.zeros(n)
    scale = max(wrench_scale(wrench, rho), float(upper.max(initial=0.0)), 1e-300)
    dual = dual_margins(cols, c, np.maximum(z, 0.0))
    if not dual.min() >= -tol:
        i = int(np.argmin(dual))
        reasons.append(f"the direction is not in contact {i}'s dual cone ({dual[i]:.3g})")
    gap = (float(c @ -wrench) + float(z @ upper)) / scale
    if not gap < -tol:
        reasons.append(f"the certificate does not separate the wrench (gap {gap:.3g})")
    return ForceCheck(not reasons, tuple(reasons), 0.0, gap)


def check_answers(
    contacts: Contacts,
    wrench: FloatArray,
    forces: FloatArray,
    torsion: FloatArray,
    floor: float = 0.0,
) -> tuple[int, tuple[str, ...]]:
    """:func:`check_answer` of ``k`` answers at once (wrenches (k, 6), forces (k, n, 3) N,
    torsions (k, n) N m; the same contacts): the first answer that fails and why, or
    ``(-1, ())`` when all pass. The same tests and tolerances, each answer on its own scale."""
    tol = contacts.options.tolerance
    rho = contacts.torque_scale
    k, n = len(wrench), len(contacts.points)
    if forces.shape != (k, n, 3) or torsion.shape != (k, n):
        return 0, (f"forces must be ({k}, {n}, 3) and torsion ({k}, {n})",)
    if not (np.isfinite(forces).all() and np.isfinite(torsion).all()):
        bad = ~(np.isfinite(forces).all(axis=(1, 2)) & np.isfinite(torsion).all(axis=1))
        return int(np.argmax(bad)), ("forces and torsion must be finite",)
    w_scale = np.linalg.norm(wrench[:, :3], axis=1) + np.linalg.norm(wrench[:, 3:], axis=1) / rho
    scale = np.maximum.reduce(
        [w_scale, np.abs(forces).reshape(k, -1).max(axis=1), np.full(k, floor), np.full(k, 1e-300)]
    )
    pts = np.tile(contacts.points, (k, 1))
    nrm = np.tile(contacts.normals, (k, 1))
    total = wrenches(pts, nrm, forces.reshape(-1, 3), torsion.reshape(-1), contacts.center)
    r = total.reshape(k, n, 6).sum(axis=1) + wrench
    residual = np.linalg.norm(np.concatenate([r[:, :3], r[:, 3:] / rho], axis=1), axis=1) / scale
    m = margins(nrm, forces.reshape(-1, 3), torsion.reshape(-1), contacts.model).reshape(k, n)
    fails = [
        (~(residual <= tol), "the forces do not balance the wrench"),
        (~(m.min(axis=1) >= -tol * scale), "a contact is outside its cone"),
    ]
    if contacts.model.torsional_friction == 0:
        fails.append(
            (~(np.abs(torsion).max(axis=1) <= tol * scale * rho), "a hard finger has a torsion")
        )
    if contacts.max_force is not None:
        f_n = -np.einsum("kij,ij->ki", forces, contacts.normals)
        over = (f_n - contacts.max_force).max(axis=1)
        fails.append((~(over <= tol * scale), "a contact pushes more than max_force"))
    bad = np.zeros(k, dtype=bool)
    for mask, _ in fails:
        bad |= mask
    if not bad.any():
        return -1, ()
    j = int(np.argmax(bad))
    return j, tuple(why for mask, why in fails if mask[j])
