"""The numpy re-check of a contact-force answer and of an infeasibility certificate, trusting
no solver (what :func:`planner.verify_forces` and every solve run before they answer)."""

from __future__ import annotations

import functools

import numpy as np

from planner._rows import along, distinct_slots, dots
from planner._types import BoolArray, FloatArray, IntArray
from planner.closure.contact_model import ContactModel
from planner.closure.wrenches import contact_frames
from planner.forces import _checks
from planner.forces.arguments import Contacts
from planner.forces.cones import (
    Columns,
    dual_margins,
    margins,
    margins_of_local,
    pyramid_facets,
    torque_columns,
    wrenches,
)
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
    cone (margin >= -tol scale), hard fingers have no torsion, normal forces <= ``max_force``,
    joint torques ``|J^T f| <= effort`` (within tol scale times the longest lever).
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
    torques = contacts.torques
    if torques is not None and len(torques.limited):
        tau = torques.of(forces)[torques.limited]
        excess = np.abs(tau) - torques.effort[torques.limited]
        if not excess.max() <= tol * scale * torques.lever:
            j = int(torques.limited[int(np.argmax(excess))])
            reasons.append(
                f"joint {j}'s torque exceeds its effort ({abs(float(torques.of(forces)[j])):.6g}"
                f" > {float(torques.effort[j]):.6g})"
            )
    return ForceCheck(not reasons, tuple(reasons), residual, margin)


def check_certificate(
    contacts: Contacts, cols: Columns, wrench: FloatArray, certificate: ForceCertificate
) -> ForceCheck:
    """A Farkas certificate (:class:`ForceCertificate`) against the contacts' cones: every
    contact's ``W_i^T c + z_i normal_i`` in the dual of its cone (pyramid: against each
    generator's wrench; second-order: a cone condition on it) to the tolerance, ``z >= 0``
    (0 without ``max_force``) and ``c . (-w) + z . max_force < -tol scale``, in the units where
    ``max(||(c_f, rho c_t)||, max z) = 1`` and ``scale`` is the wrench scale (or the largest
    ``max_force``). With Jacobians, the joints' multipliers ``v`` (0 for a joint without a
    limit) add ``T_i^T v`` to each dual vector and ``|v| . effort`` to the gap (and
    ``rho max |v|`` to the normalisation)."""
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
    v, reasons = _joint_multipliers(contacts, certificate)
    norm = max(
        float(np.linalg.norm(np.concatenate([c[:3], c[3:] * rho]))),
        float(z.max(initial=0.0)),
        rho * float(np.abs(v).max(initial=0.0)),
    )
    if not norm > 0:
        return ForceCheck(False, ("the certificate is zero",), 0.0, 0.0)
    c, z, v = c / norm, z / norm, v / norm
    if not z.min(initial=0.0) >= 0.0:
        reasons.append("a bound multiplier is negative")
    upper = contacts.max_force
    if upper is None:
        if z.any():
            reasons.append("bound multipliers without max_force")
        upper = np.zeros(n)
    scale = max(wrench_scale(wrench, rho), float(upper.max(initial=0.0)), 1e-300)
    torque = None
    effort_gap = 0.0
    if contacts.torques is not None:
        torque = torque_columns(cols, contacts.torques.jacobians)
        limited = contacts.torques.limited
        effort_gap = float(np.abs(v[limited]) @ contacts.torques.effort[limited])
    dual = dual_margins(cols, c, np.maximum(z, 0.0), torque, v)
    if not dual.min() >= -tol:
        i = int(np.argmin(dual))
        reasons.append(f"the direction is not in contact {i}'s dual cone ({dual[i]:.3g})")
    gap = (float(c @ -wrench) + float(z @ upper) + effort_gap) / scale
    if not gap < -tol:
        reasons.append(f"the certificate does not separate the wrench (gap {gap:.3g})")
    return ForceCheck(not reasons, tuple(reasons), 0.0, gap)


def _joint_multipliers(
    contacts: Contacts, certificate: ForceCertificate
) -> tuple[FloatArray, list[str]]:
    """(dof,) the certificate's joint multipliers (zeros without Jacobians) and what is wrong
    with them: multipliers without Jacobians, a wrong shape, a non-finite value, a non-zero
    one on a joint without a limit (those joints have no constraint to weigh)."""
    given = certificate.torque_multipliers
    if contacts.torques is None:
        if given is not None and np.any(np.asarray(given) != 0):
            return np.zeros(0), ["joint multipliers without jacobians"]
        return np.zeros(0), []
    dof = len(contacts.torques.effort)
    v = np.zeros(dof) if given is None else np.asarray(given, dtype=np.float64)
    if v.shape != (dof,) or not np.isfinite(v).all():
        return np.zeros(dof), [f"a certificate needs finite ({dof},) joint multipliers"]
    free = ~np.isfinite(contacts.torques.effort)
    if np.any(v[free] != 0):
        return v, ["a joint without an effort limit has a multiplier"]
    return v, []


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
    k, n = len(wrench), len(contacts.points)
    if forces.shape != (k, n, 3) or torsion.shape != (k, n):
        return 0, (f"forces must be ({k}, {n}, 3) and torsion ({k}, {n})",)
    rho = np.full(1, contacts.torque_scale)
    fails = [
        (mask[0], why)
        for mask, why in answer_failures(
            contacts.points[None],
            contacts.normals[None],
            contacts.model,
            contacts.center,
            rho,
            contacts.max_force,
            contacts.options.tolerance,
            wrench[None],
            forces[None],
            torsion[None],
            floor,
        )
    ]
    torques = contacts.torques
    if torques is not None and len(torques.limited):
        scale = _answer_scales(wrench[None], forces[None], rho, floor)[0]
        tau = torques.of(forces)[:, torques.limited]
        excess = (np.abs(tau) - torques.effort[torques.limited]).max(axis=1)
        tol = contacts.options.tolerance
        fails.append(
            (~(excess <= tol * scale * torques.lever), "a joint's torque exceeds its effort")
        )
    bad = np.zeros(k, dtype=bool)
    for mask, _ in fails:
        bad |= mask
    if not bad.any():
        return -1, ()
    j = int(np.argmax(bad))
    return j, tuple(why for mask, why in fails if mask[j])


def _answer_scales(
    wrench: FloatArray, forces: FloatArray, rho: FloatArray, floor: float
) -> FloatArray:
    """(g, k) each answer's force scale: its wrench's, its largest force, ``floor``."""
    w_f, w_t = wrench[..., :3], wrench[..., 3:]
    w_scale = np.sqrt(dots(w_f, w_f)) + np.sqrt(dots(w_t, w_t)) / rho[:, None]
    g, k, n = forces.shape[:3]
    biggest = np.abs(forces).reshape(g * k, 3 * n).T.max(axis=0, initial=0.0).reshape(g, k)
    return np.asarray(np.maximum(np.maximum(w_scale, biggest), max(floor, 1e-300)))


def answer_failures(
    points: FloatArray,
    normals: FloatArray,
    model: ContactModel,
    center: FloatArray,
    rho: FloatArray,
    max_force: FloatArray | None,
    tol: float,
    wrench: FloatArray,
    forces: FloatArray,
    torsion: FloatArray,
    floor: float = 0.0,
    slots: tuple[IntArray, IntArray] | None = None,
) -> list[tuple[BoolArray, str]]:
    """:func:`check_answer`'s tests (joint torques apart) of ``k`` answers on each of ``g``
    grasps: points and normals (g, n, 3), torque scales ``rho`` (g,) metres, wrenches
    (g, k, 6), forces (g, k, n, 3) N, torsions (g, k, n) N m, ``max_force`` (n,) N or one per
    answer (broadcast against (g, k, n)). Each test's failures (g, k) bool and its reason.
    ``slots``: :func:`planner._rows.distinct_slots` of the points and normals, if known (the
    contact frames are computed once per distinct contact)."""
    if not (np.isfinite(forces).all() and np.isfinite(torsion).all()):
        bad = np.asarray(~(np.isfinite(forces).all(axis=(2, 3)) & np.isfinite(torsion).all(axis=2)))
        return [(bad, "forces and torsion must be finite")]
    scale = _answer_scales(wrench, forces, rho, floor)
    g, k, n = forces.shape[:3]
    pick, index = distinct_slots(normals) if slots is None else slots
    n_in, t1, t2 = (f[index] for f in contact_frames(normals.reshape(-1, 3)[pick]))
    # one map (g, 3n, 6 + 3n) of every answer's forces (g, k, 3n): to their total wrench
    # (forces and moments about the centre) and to each force in its contact frame
    a = points - center
    cross = np.zeros((g, n, 3, 3))  # cross[g, i, c] = a_i x e_c: the moment of f_c = 1
    cross[..., 0, 1], cross[..., 0, 2] = a[..., 2], -a[..., 1]
    cross[..., 1, 0], cross[..., 1, 2] = -a[..., 2], a[..., 0]
    cross[..., 2, 0], cross[..., 2, 1] = a[..., 1], -a[..., 0]
    grasp = np.zeros((g, n, 3, 6 + 3 * n))
    grasp[..., :3] = np.eye(3)
    grasp[..., 3:6] = cross
    frames = np.stack([n_in, t1, t2], axis=-1)  # (g, n, 3 coordinates, 3 axes)
    for i in range(n):
        grasp[:, i, :, 6 + 3 * i : 9 + 3 * i] = frames[:, i]
    out = forces.reshape(g, k, 3 * n) @ grasp.reshape(g, 3 * n, 6 + 3 * n)
    r_f = out[..., :3] + wrench[..., :3]
    r_t = out[..., 3:6] + torsion @ n_in + wrench[..., 3:]
    residual = np.sqrt(dots(r_f, r_f) + dots(r_t, r_t) / (rho * rho)[:, None])
    local = out[..., 6:].reshape(g, k, n, 3)
    f_n = local[..., 0]
    m = margins_of_local((f_n, local[..., 1], local[..., 2]), torsion, model)
    fails = [
        (~(residual / scale <= tol), BALANCE),
        (~(along(np.minimum, m, 2) >= -tol * scale), CONE),
    ]
    if model.torsional_friction == 0:
        fails.append(
            (~(along(np.maximum, np.abs(torsion), 2) <= tol * scale * rho[:, None]), TWIST)
        )
    if max_force is not None:
        over = along(np.maximum, f_n - max_force, 2)
        fails.append((~(over <= tol * scale), LIMIT))
    return fails


_NO_FACETS = np.zeros((1, 3))


@functools.lru_cache(maxsize=16)
def _facets(friction: float, cone_edges: int) -> FloatArray:
    """:func:`planner.forces.cones.pyramid_facets`, once per friction and number of edges."""
    return pyramid_facets(ContactModel(friction, cone_edges, "linearized", 0.0))


#: the reasons of :func:`answer_failures` and :func:`compiled_answer_failures`
BALANCE = "the forces do not balance the wrench"
CONE = "a contact is outside its cone"
TWIST = "a hard finger has a torsion"
LIMIT = "a contact pushes more than max_force"


def compiled_answer_failures(
    points: FloatArray,
    normals: FloatArray,
    model: ContactModel,
    center: FloatArray,
    rho: FloatArray,
    max_force: FloatArray | None,
    tol: float,
    wrench: FloatArray,
    forces: FloatArray,
    torsion: FloatArray,
    floor: float = 0.0,
    slots: tuple[IntArray, IntArray] | None = None,
) -> list[tuple[BoolArray, str]]:
    """:func:`answer_failures` in one compiled pass (:mod:`planner.forces._checks`): the same
    arguments, tests, reasons and order; the same formulas, summed in another order (an
    answer within a few ulps of a threshold may be judged the other way). Non-finite answers
    go to :func:`answer_failures`; ``slots`` is not needed (the kernel builds each contact's
    frame as it goes)."""
    if not (np.isfinite(forces).all() and np.isfinite(torsion).all()):
        return answer_failures(
            points, normals, model, center, rho, max_force, tol, wrench, forces, torsion, floor
        )
    limit = np.asarray(np.inf if max_force is None else max_force, dtype=np.float64)
    limit = limit.reshape((1,) * (3 - limit.ndim) + limit.shape)  # (broadcast in the kernel)
    mu, gamma = model.friction, model.torsional_friction
    if mu == 0:
        cone = (_checks.FRICTIONLESS, mu, gamma, _NO_FACETS)
    elif model.friction_model == "coulomb":
        cone = (_checks.COULOMB, mu, gamma, _NO_FACETS)
    else:
        cone = (_checks.PYRAMID, mu, gamma, _facets(mu, model.cone_edges))
    arm = points - center
    out = _checks.failures(arm, normals, rho, limit, tol, floor, wrench, forces, torsion, cone)
    fails = [(out[0], BALANCE), (out[1], CONE)]
    if gamma == 0:
        fails.append((out[2], TWIST))
    if max_force is not None:
        fails.append((out[3], LIMIT))
    return fails
