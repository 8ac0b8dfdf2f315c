"""How much a grasp holds: :func:`payload` (the heaviest mass, gravity in every direction)
and :func:`grip_force` (the smallest finger force that holds a load in every direction).

Without joint limits both are answered by the compiled simplex of
:mod:`planner.forces.simplex` (every direction in one call, its forces and its dual bound
re-checked). Otherwise, or where its answer fails a check (and for a grip force some direction
of which no force holds: clarabel's certificates name it), each is one clarabel program of
``k`` independent blocks, one per gravity direction ``d_j`` (:mod:`planner.forces.conic`):

* payload: ``maximise sum_j m_j`` subject to, per block, ``sum_i W_i x_ij + m_j g (d_j, 0) = 0``,
  ``x_ij`` in its cone, ``f_n,ij <= max_force_i``. The blocks share nothing, so each ``m_j``
  is the largest mass held along ``d_j``; the payload is their minimum.
* grip force: ``minimise sum_j t_j`` subject to, per block, the load's wrench balanced and
  ``f_n,ij <= t_j``: each ``t_j`` is the smallest largest normal force along ``d_j``, and the
  grip force ``max_j t_j`` is the optimum of "minimise t with every f_n,ij <= t".

Every direction's forces are re-checked in numpy (:mod:`planner.forces.check`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner._types import FloatArray, readonly
from planner.forces import conic
from planner.forces.arguments import (
    Contacts,
    checked_contacts,
    checked_directions,
    checked_gravity,
    checked_load,
    checked_max_force,
    reference_backend,
)
from planner.forces.check import check_answer, check_answers
from planner.forces.cones import Columns, columns
from planner.forces.results import (
    ForceCertificate,
    ForceOptions,
    ForceStatus,
    GripForce,
    Load,
    Payload,
)
from planner.forces.simplex import simplex_grip_forces, simplex_payloads
from planner.forces.solve import normalised, solve_contacts, torque_rows


def payload(
    points: Any,
    normals: Any,
    *,
    max_force: Any,
    directions: Any = None,
    gravity: float = 9.81,
    friction: float = 0.5,
    friction_model: str = "coulomb",
    cone_edges: int = 8,
    torsional_friction: float = 0.0,
    center: Any = None,
    options: ForceOptions | None = None,
    jacobians: Any = None,
    effort: Any = None,
) -> Payload:
    """The largest mass a grasp holds with gravity along each direction, and the smallest.

    Parameters
    ----------
    points, normals, friction, friction_model, cone_edges, torsional_friction, center, options
        As :func:`planner.contact_forces` (``center``: where the mass acts).
    max_force : float or (n,) float, newtons
        Each finger's largest normal force (required: without it any mass is held).
    directions : (k, 3) float, optional
        Gravity directions (normalised here); default the 26 unit vectors to the cube's
        faces, edges and corners.
    gravity : float, m/s^2
    jacobians, effort
        As :func:`planner.contact_forces`: every direction's joint torques within the
        efforts (and reported in ``torques``).

    Returns
    -------
    Payload
    """
    contacts = checked_contacts(
        points,
        normals,
        friction=friction,
        friction_model=friction_model,
        cone_edges=cone_edges,
        torsional_friction=torsional_friction,
        center=center,
        max_force=max_force,
        options=options,
        jacobians=jacobians,
        effort=effort,
    )
    if contacts.max_force is None:  # without a bound any mass is held
        checked_max_force(None, len(contacts.points), required=True)
        raise AssertionError  # (unreachable: the line above raises)
    dirs = checked_directions(directions)
    g = checked_gravity(gravity)
    if contacts.options.backend == "clarabel" and not contacts.joints_limited:
        fast = simplex_payloads(
            contacts.points[None],
            contacts.normals[None],
            contacts.model,
            contacts.center,
            contacts.max_force,
            dirs,
            g,
            contacts.options.tolerance,
            contacts.options.max_iter,
        )
        if fast.ok[0]:
            return _payload_of(
                contacts, dirs, g, "optimal", fast.masses[0], fast.forces[0], fast.torsion[0], ""
            )
    cols = columns(contacts.points, contacts.normals, contacts.model, contacts.center)
    scale = float(contacts.max_force.max())
    g_hat = normalised(cols, contacts.torque_scale)
    u_hat = contacts.max_force / scale
    k = len(dirs)
    status, m_hat, x, message = _payload_program(contacts, cols, dirs, g_hat, u_hat)
    masses = m_hat * scale / g
    x = x * scale
    forces = np.einsum("kid,idc->kic", x, cols.force)
    torsion = np.einsum("kid,id->ki", x, cols.torsion)
    if status == "optimal":
        w = np.concatenate([masses[:, None] * g * dirs, np.zeros((k, 3))], axis=1)
        j, reasons = check_answers(contacts, w, forces, torsion, floor=scale)
        if j >= 0:
            status = "error"
            message = f"direction {j} failed the re-check: " + "; ".join(reasons)
    return _payload_of(contacts, dirs, g, status, masses, forces, torsion, message)


def _payload_of(
    contacts: Contacts,
    dirs: FloatArray,
    g: float,
    status: str,
    masses: FloatArray,
    forces: FloatArray,
    torsion: FloatArray,
    message: str,
) -> Payload:
    """The :class:`Payload` of a solved (and re-checked) program's masses (k,) kg."""
    assert contacts.max_force is not None
    masses = np.maximum(masses, 0.0)  # (an optimum of 0 comes back as -1e-10 or so)
    worst = int(np.argmin(masses))
    torques = None if contacts.torques is None else readonly(contacts.torques.of(forces))
    return Payload(
        status=ForceStatus.OPTIMAL if status == "optimal" else ForceStatus.SOLVER_ERROR,
        mass_kg=float(masses[worst]),
        worst=worst,
        worst_direction=readonly(dirs[worst]),
        masses_kg=readonly(masses),
        directions=readonly(dirs),
        forces=readonly(forces),
        torsion=readonly(torsion),
        max_force=readonly(contacts.max_force),
        gravity=g,
        message=message,
        torques=torques,
    )


def _payload_program(
    contacts: Contacts, cols: Columns, dirs: FloatArray, g_hat: FloatArray, u_hat: FloatArray
) -> tuple[str, FloatArray, FloatArray, str]:
    """Status, the held masses times g over the force scale (k,), x (k, n, d), message."""
    n, d = cols.shape
    k = len(dirs)
    assert contacts.max_force is not None
    t_hat = torque_rows(contacts, cols, float(contacts.max_force.max()))  # payload's scale
    if contacts.options.backend == "cvxpy":
        status, m_hat, x, message = reference_backend().payload(
            cols, g_hat, dirs, u_hat, contacts.options.max_iter, t_hat
        )
    else:
        m = 0 if t_hat is None else len(t_hat[1])
        shape = conic.Shape(
            n, d, cols.kind == "soc", k, True, True, (False,), False, contacts.options.max_iter, m
        )
        data = conic.Data(
            wrench=g_hat,
            sigma=cols.sigma,
            normal=cols.normal,
            force=cols.force,
            eq_rhs=np.zeros((k, 6)),
            eq_col=np.concatenate([dirs, np.zeros((k, 3))], axis=1),
            upper=u_hat,
            q_x=np.zeros((n, d)),
            q_e=-1.0,
            torque=None if t_hat is None else t_hat[0],
            effort=None if t_hat is None else t_hat[1],
        )
        sol = conic.solve(shape, data)
        status = "optimal" if sol.status in conic.OK else "error"
        message = "" if status == "optimal" else f"clarabel ended with {sol.status}"
        m_hat, x = sol.e, sol.x
    return status, m_hat, x, message


def grip_force(
    points: Any,
    normals: Any,
    *,
    load: Load,
    directions: Any = None,
    friction: float = 0.5,
    friction_model: str = "coulomb",
    cone_edges: int = 8,
    torsional_friction: float = 0.0,
    center: Any = None,
    options: ForceOptions | None = None,
) -> GripForce:
    """The smallest finger force (the same ``max_force`` at every finger) that holds ``load``
    with gravity along every direction.

    Parameters
    ----------
    load : Load
        Its mass and acceleration; its gravity's magnitude is used along each direction.
    directions : (k, 3) float, optional
        As :func:`payload`.
    points, normals, friction, friction_model, cone_edges, torsional_friction, center, options
        As :func:`planner.contact_forces`.

    Returns
    -------
    GripForce
        Not feasible when some direction cannot be held at all (``holds``; each such
        direction's certificate in ``certificates``).
    """
    contacts = checked_contacts(
        points,
        normals,
        friction=friction,
        friction_model=friction_model,
        cone_edges=cone_edges,
        torsional_friction=torsional_friction,
        center=center,
        max_force=None,
        options=options,
    )
    mass, g_vec, acc = checked_load(load)
    dirs = checked_directions(directions)
    g = float(np.linalg.norm(g_vec))
    wrenches = np.concatenate([mass * (g * dirs - acc), np.zeros((len(dirs), 3))], axis=1)
    if contacts.options.backend == "clarabel":
        quick = simplex_grip_forces(
            contacts.points[None],
            contacts.normals[None],
            contacts.model,
            contacts.center,
            wrenches[:, :3],
            contacts.options.tolerance,
            contacts.options.max_iter,
        )
        if quick.ok[0] and np.isfinite(quick.needed[0]).all():  # (else the certificates)
            return _held_everywhere(dirs, quick.needed[0], quick.forces[0], quick.torsion[0])
        fast = _grip_blocks(contacts, dirs, wrenches)
        if fast is not None:
            return fast
    return _grip_each(contacts, dirs, wrenches)


def _grip_blocks(contacts: Contacts, dirs: FloatArray, wrenches: FloatArray) -> GripForce | None:
    """The one-program grip force; None when it is not solved (some direction may not hold:
    :func:`_grip_each` then says which)."""
    cols = columns(contacts.points, contacts.normals, contacts.model, contacts.center)
    rho = contacts.torque_scale
    k = len(dirs)
    n, d = cols.shape
    scale = float(np.max(np.linalg.norm(wrenches[:, :3], axis=1))) or 1.0
    shape = conic.Shape(
        n, d, cols.kind == "soc", k, True, False, (True,), False, contacts.options.max_iter
    )
    data = conic.Data(
        wrench=normalised(cols, rho),
        sigma=cols.sigma,
        normal=cols.normal,
        force=cols.force,
        eq_rhs=-wrenches / scale,
        eq_col=np.zeros((k, 6)),
        upper=np.zeros(n),
        q_x=np.zeros((n, d)),
        q_e=1.0,
    )
    sol = conic.solve(shape, data)
    if sol.status not in conic.OK:
        return None
    x = sol.x * scale
    forces = np.einsum("kid,idc->kic", x, cols.force)
    torsion = np.einsum("kid,id->ki", x, cols.torsion)
    for j in range(k):
        if not check_answer(contacts, wrenches[j], forces[j], torsion[j], floor=scale).valid:
            return None
    needed = (-np.einsum("kic,ic->ki", forces, contacts.normals)).max(axis=1)
    return _held_everywhere(dirs, needed, forces, torsion)


def _held_everywhere(
    dirs: FloatArray, needed: FloatArray, forces: FloatArray, torsion: FloatArray
) -> GripForce:
    """The :class:`GripForce` of a load held along every direction (k, 3) with the normal-force
    limits ``needed`` (k,) N by ``forces`` (k, n, 3) N and ``torsion`` (k, n) N m."""
    worst = int(np.argmax(needed))
    return GripForce(
        feasible=True,
        status=ForceStatus.OPTIMAL,
        force=float(needed[worst]),
        worst=worst,
        worst_direction=readonly(dirs[worst]),
        needed=readonly(needed),
        holds=np.ones(len(dirs), dtype=bool),
        directions=readonly(dirs),
        forces=readonly(forces),
        torsion=readonly(torsion),
    )


def _grip_each(contacts: Contacts, dirs: FloatArray, wrenches: FloatArray) -> GripForce:
    """The grip force one direction at a time (the reference, and the infeasible case)."""
    k, n = len(dirs), len(contacts.points)
    results = [solve_contacts(contacts, wrenches[j], "max_normal") for j in range(k)]
    errors = [j for j, r in enumerate(results) if r.status is ForceStatus.SOLVER_ERROR]
    holds = np.array([r.feasible for r in results])
    needed = np.array([r.objective if r.objective is not None else 0.0 for r in results])
    forces = np.stack([r.forces for r in results]) if k else np.zeros((0, n, 3))
    torsion = np.stack([r.torsion for r in results]) if k else np.zeros((0, n))
    certs: tuple[ForceCertificate | None, ...] = tuple(r.certificate for r in results)
    feasible = bool(holds.all())
    if errors:
        status, message = (
            ForceStatus.SOLVER_ERROR,
            f"direction {errors[0]}: {results[errors[0]].message}",
        )
    elif feasible:
        status, message, certs = ForceStatus.OPTIMAL, "", ()
    else:
        status, message = ForceStatus.INFEASIBLE, ""
    worst = int(np.argmax(needed)) if feasible else -1
    return GripForce(
        feasible=feasible and not errors,
        status=status,
        force=float(needed[worst]) if feasible and not errors else None,
        worst=worst,
        worst_direction=readonly(dirs[worst] if worst >= 0 else np.zeros(3)),
        needed=readonly(needed),
        holds=holds,
        directions=readonly(dirs),
        forces=readonly(forces),
        torsion=readonly(torsion),
        message=message,
        certificates=certs,
    )
