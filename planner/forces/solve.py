"""The contact forces of a grasp: :func:`contact_forces` and :func:`verify_forces`.

The program (newtons; torques about ``center``), with ``W_i`` the wrench columns of contact
``i``'s variables ``x_i`` (:mod:`planner.forces.cones`) and ``w`` the external wrench::

    minimise  max_i f_n,i  (or sum_i f_n,i, or ||(f_1, ..., f_n)||_2)
    subject to  sum_i W_i x_i + w = 0,  x_i in its cone,  f_n,i <= max_force_i,
                |tau_j| <= effort_j  with  tau = sum_i J_i^T f_i  (with a hand's Jacobians).

It is solved in units where the wrench has size 1 (forces over ``||w_f|| + ||w_t|| / rho``,
torques also over the torque scale ``rho``, the largest distance from the centre to a
contact), by clarabel (:mod:`planner.forces.conic`) or the cvxpy reference
(:mod:`planner.forces.reference`); its answer is re-checked in numpy
(:mod:`planner.forces.check`) before it is returned: a failed check is ``SOLVER_ERROR``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from planner._types import FloatArray, readonly
from planner.forces import conic
from planner.forces.arguments import (
    Contacts,
    checked_contacts,
    checked_objective,
    external_wrench,
    reference_backend,
)
from planner.forces.check import check_answer, check_certificate, wrench_scale
from planner.forces.cones import Columns, columns, margins, torque_columns, wrenches

if TYPE_CHECKING:
    from planner.forces.reference import Cert
from planner.forces.results import (
    ContactForces,
    ForceCertificate,
    ForceCheck,
    ForceOptions,
    ForceStatus,
    Load,
    Objective,
)


def contact_forces(
    points: Any,
    normals: Any,
    *,
    wrench: Any = None,
    load: Load | None = None,
    friction: float = 0.5,
    friction_model: str = "coulomb",
    cone_edges: int = 8,
    torsional_friction: float = 0.0,
    center: Any = None,
    max_force: Any = None,
    objective: str = "max_normal",
    options: ForceOptions | None = None,
    jacobians: Any = None,
    effort: Any = None,
) -> ContactForces:
    """The contact forces that hold a wrench or a load, optimal and checked.

    Parameters
    ----------
    points : (n, 3) float, metres
        The contacts, object frame.
    normals : (n, 3) float
        Outward surface normals there (normalised here); fingers push along ``-normals``.
    wrench : (6,) float, newtons then newton metres, optional
        The external wrench on the object about ``center`` (force, torque). Exactly one of
        ``wrench`` and ``load``.
    load : Load, optional
        A mass under gravity (and acceleration) acting at ``center``.
    friction : float
        mu, 0 (frictionless fingers) to 100.
    friction_model : "coulomb" or "linearized"
        The exact cone ``||f_t|| <= mu f_n`` or the ``cone_edges``-edge pyramid inscribed in it
        (planner.closure's edges).
    cone_edges : int
        The pyramid's edges, 3..64 (unused under Coulomb).
    torsional_friction : float, metres
        gamma: 0 (hard fingers) or soft fingers (Coulomb: the elliptic cone
        ``||(f_t / mu, tau / gamma)|| <= f_n``; linearised: ``|tau| <= gamma f_n``).
    center : (3,) float, metres, optional
        Where the load acts and torques are taken: the centre of mass (default: the
        contacts' centroid, which is rarely the centre of mass: pass it).
    max_force : float or (n,) float, newtons, optional
        Each finger's largest normal force.
    objective : "max_normal", "sum" or "norm2"
        Minimise the largest normal force, their sum, or the 2-norm of the stacked forces.
    options : ForceOptions, optional
        The backend, iterations and the re-check's tolerance.
    jacobians : (n, 3, dof) float, metres, optional
        A hand's contact Jacobians (:func:`planner.contact_jacobians`): the joint torques
        that press with the forces ``f_i`` (on the object; the object pushes back with
        ``-f_i``) are ``tau = sum_i J_i^T f_i``, N m (N for a prismatic joint). Soft
        fingers' torsional moments are not part of ``tau``.
    effort : (dof,) float or None, N m or N, optional
        Each joint's effort limit, ``|tau_j| <= effort_j`` (>= 0); None (or inf) for a joint
        without a limit. With ``jacobians`` only; None: no joint limited (the torques are
        still reported).

    Returns
    -------
    ContactForces
        ``OPTIMAL`` (re-checked forces), ``INFEASIBLE`` (with a re-checked Farkas
        certificate) or ``SOLVER_ERROR``; ``torques`` (dof,) with ``jacobians``.

    Raises
    ------
    InputError
        A bad argument (the error names it).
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
    kind = checked_objective(objective)
    return solve_contacts(contacts, external_wrench(wrench, load), kind)


def normalised(cols: Columns, rho: float) -> FloatArray:
    """(n, d, 6): the wrench columns with torques over ``rho``."""
    out = cols.wrench.copy()
    out[..., 3:] /= rho
    return out


def force_scale(contacts: Contacts, wrench: FloatArray) -> float:
    """Newtons: the program's unit (the wrench scale; else the largest max_force, else 1)."""
    scale = wrench_scale(wrench, contacts.torque_scale)
    if scale > 0:
        return scale
    return 1.0 if contacts.max_force is None else float(contacts.max_force.max())


def torque_rows(
    contacts: Contacts, cols: Columns, scale: float
) -> tuple[FloatArray, FloatArray] | None:
    """The limited joints' torque rows in the program's units: ``T`` (m, n, d) over ``rho``
    and their efforts (m,) over ``scale rho`` (None: no joint limited)."""
    torques = contacts.torques
    if torques is None or not contacts.joints_limited:
        return None
    rho = contacts.torque_scale
    t = torque_columns(cols, torques.jacobians)[:, :, torques.limited]
    return np.moveaxis(t, 2, 0) / rho, torques.effort[torques.limited] / (scale * rho)


def joint_multipliers(contacts: Contacts, v_hat: FloatArray) -> FloatArray:
    """(dof,) the limited joints' multipliers (m,) of the program's torque rows, 0 elsewhere
    (still over ``rho``: :func:`finish` divides)."""
    assert contacts.torques is not None
    out = np.zeros(len(contacts.torques.effort))
    out[contacts.torques.limited] = v_hat
    return out


def solve_contacts(contacts: Contacts, wrench: FloatArray, objective: Objective) -> ContactForces:
    """:func:`contact_forces` on checked arguments."""
    cols = columns(contacts.points, contacts.normals, contacts.model, contacts.center)
    rho = contacts.torque_scale
    scale = force_scale(contacts, wrench)
    g_hat = normalised(cols, rho)
    w_hat = np.concatenate([wrench[:3], wrench[3:] / rho]) / scale
    u_hat = None if contacts.max_force is None else contacts.max_force / scale
    t_hat = torque_rows(contacts, cols, scale)
    options = contacts.options
    if options.backend == "cvxpy":
        status, x, cert, message = reference_backend().solve(
            cols, g_hat, w_hat, u_hat, objective, options.max_iter, t_hat
        )
    else:
        status, x, cert, message = _fast(
            cols, g_hat, w_hat, u_hat, objective, options.max_iter, t_hat
        )
    full = None
    if cert is not None:
        v = joint_multipliers(contacts, cert[2]) if contacts.torques is not None else None
        full = (cert[0], cert[1], v)
    return finish(contacts, cols, wrench, objective, status, x * scale, full, message, scale)


def _fast(
    cols: Columns,
    g_hat: FloatArray,
    w_hat: FloatArray,
    u_hat: FloatArray | None,
    objective: Objective,
    max_iter: int,
    t_hat: tuple[FloatArray, FloatArray] | None = None,
) -> tuple[str, FloatArray, Cert | None, str]:
    """The clarabel path: status ("optimal", "infeasible", "error"), x (n, d) in the
    program's units, the certificate (c_hat, z, the limited joints' multipliers) and a
    message."""
    n, d = cols.shape
    bounds: tuple[bool, ...] = () if u_hat is None else (False,)
    if objective == "max_normal":
        bounds = (*bounds, True)
    shape = conic.Shape(
        n,
        d,
        cols.kind == "soc",
        1,
        objective != "sum",
        False,
        bounds,
        objective == "norm2",
        max_iter,
        0 if t_hat is None else len(t_hat[1]),
    )
    data = conic.Data(
        wrench=g_hat,
        sigma=cols.sigma,
        normal=cols.normal,
        force=cols.force,
        eq_rhs=-w_hat[None, :],
        eq_col=np.zeros((1, 6)),
        upper=np.zeros(n) if u_hat is None else u_hat,
        q_x=cols.normal if objective == "sum" else np.zeros((n, d)),
        q_e=1.0,
        torque=None if t_hat is None else t_hat[0],
        effort=None if t_hat is None else t_hat[1],
    )
    sol = conic.solve(shape, data)
    if sol.status in conic.OK:
        return "optimal", sol.x[0], None, ""
    if sol.status in conic.INFEASIBLE:
        z = sol.z_bounds[0, 0] if u_hat is not None else np.zeros(n)
        return "infeasible", np.zeros((n, d)), (sol.z_eq[0], z, sol.z_torque[0]), ""
    return "error", np.zeros((n, d)), None, f"clarabel ended with {sol.status}"


def _certificate(
    contacts: Contacts, wrench: FloatArray, cert: tuple[FloatArray, FloatArray, FloatArray | None]
) -> ForceCertificate:
    """The :class:`ForceCertificate` of a program's ``(c_hat, z, v_hat)`` (not yet checked),
    scaled so that its largest part is 1."""
    n = len(contacts.points)
    c_hat, z, v_hat = cert
    if contacts.max_force is None:
        z = np.zeros(n)  # no bounds: no multipliers (the reference's are ~0, not 0)
    rho = contacts.torque_scale
    direction = np.concatenate([c_hat[:3], c_hat[3:] / rho])
    norm = max(
        float(np.linalg.norm(c_hat)),
        float(np.max(z, initial=0.0)),
        0.0 if v_hat is None else float(np.abs(v_hat).max(initial=0.0)),
        1e-300,
    )
    direction, z = direction / norm, np.maximum(z, 0.0) / norm
    upper = np.zeros(n) if contacts.max_force is None else contacts.max_force
    gap = float(direction @ -wrench + z @ upper)
    joint = None
    if v_hat is not None and contacts.torques is not None:
        joint = readonly(v_hat / (norm * rho))
        limited = contacts.torques.limited
        gap += float(np.abs(joint[limited]) @ contacts.torques.effort[limited])
    return ForceCertificate(readonly(direction), readonly(z), gap, joint)


def finish(
    contacts: Contacts,
    cols: Columns,
    wrench: FloatArray,
    objective: Objective,
    status: str,
    x: FloatArray,
    cert: tuple[FloatArray, FloatArray, FloatArray | None] | None,
    message: str,
    scale: float,
) -> ContactForces:
    """The result of a solve (x (n, d) newtons), re-checked: a failed check is SOLVER_ERROR.
    ``cert``: ``(c_hat, z, v_hat)``, the joints' multipliers ``v_hat`` (dof,) of the torque
    rows over ``rho`` (None without Jacobians)."""
    n = len(contacts.points)
    options = contacts.options
    forces = np.einsum("id,idk->ik", x, cols.force)
    torsion = np.einsum("id,id->i", x, cols.torsion)
    certificate = None
    if status == "optimal":
        check = check_answer(contacts, wrench, forces, torsion)
        if not check.valid:
            status, message = (
                "error",
                "the solver's answer failed the re-check: " + "; ".join(check.reasons),
            )
    elif status == "infeasible" and cert is not None:
        certificate = _certificate(contacts, wrench, cert)
        check = check_certificate(contacts, cols, wrench, certificate)
        if not check.valid:
            status, certificate = "error", None
            message = "the infeasibility certificate failed the re-check: " + "; ".join(
                check.reasons
            )
    if status != "optimal":
        forces, torsion = np.zeros((n, 3)), np.zeros(n)
    f_n = -np.einsum("ij,ij->i", forces, contacts.normals)
    value: float | None = None
    if status == "optimal":
        value = {
            "max_normal": float(f_n.max()),
            "sum": float(f_n.sum()),
            "norm2": float(np.linalg.norm(forces)),
        }[objective]
    total = wrenches(contacts.points, contacts.normals, forces, torsion, contacts.center).sum(0)
    torques = None if contacts.torques is None else readonly(contacts.torques.of(forces))
    return ContactForces(
        feasible=status == "optimal",
        status={"optimal": ForceStatus.OPTIMAL, "infeasible": ForceStatus.INFEASIBLE}.get(
            status, ForceStatus.SOLVER_ERROR
        ),
        forces=readonly(forces),
        normal_forces=readonly(f_n),
        torsion=readonly(torsion),
        objective=value,
        objective_kind=objective,
        residual=readonly(total + wrench),
        cone_margins=readonly(margins(contacts.normals, forces, torsion, contacts.model)),
        wrench=readonly(wrench),
        center=readonly(contacts.center),
        friction_model=contacts.model.friction_model,
        certificate=certificate,
        backend=options.backend,
        message=message,
        torques=torques,
    )


def verify_forces(
    points: Any,
    normals: Any,
    result: ContactForces,
    *,
    wrench: Any = None,
    load: Load | None = None,
    friction: float = 0.5,
    friction_model: str = "coulomb",
    cone_edges: int = 8,
    torsional_friction: float = 0.0,
    center: Any = None,
    max_force: Any = None,
    options: ForceOptions | None = None,
    jacobians: Any = None,
    effort: Any = None,
) -> ForceCheck:
    """Re-check a :class:`ContactForces` from the raw problem, without a solver.

    The keywords are those given to :func:`contact_forces`. A feasible answer: its forces
    balance the wrench (equilibrium residual over the wrench scale within
    ``options.tolerance``, default 1e-6), each lies in its cone (margin >= -tol scale, N),
    hard fingers have no torsion, every normal force is at most ``max_force``, every joint
    torque ``|J^T f|`` at most its ``effort``, and its ``normal_forces`` (and ``torques``)
    are its forces' normal components (and ``J^T f``). An infeasible one: its Farkas
    certificate, against the pyramid's generator wrenches or the dual second-order cones
    (with the joints' multipliers), with a negative gap. A solver error has nothing to check
    (invalid).

    Returns
    -------
    ForceCheck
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
    w = external_wrench(wrench, load)
    if result.status is ForceStatus.OPTIMAL:
        forces = np.asarray(result.forces, dtype=np.float64)
        check = check_answer(contacts, w, forces, np.asarray(result.torsion, dtype=np.float64))
        f_n = -np.einsum("ij,ij->i", forces, contacts.normals) if check.valid else None
        scale = max(wrench_scale(w, contacts.torque_scale), float(np.abs(forces).max(initial=0.0)))
        tol = contacts.options.tolerance * max(scale, 1e-300)
        if f_n is not None and not np.allclose(result.normal_forces, f_n, rtol=0.0, atol=tol):
            return ForceCheck(
                False,
                ("normal_forces are not the forces' normal components",),
                check.residual,
                check.margin,
            )
        if f_n is not None and not _same_torques(contacts, result, forces, tol):
            reason = "torques are not J^T f of the forces (or given without jacobians)"
            return ForceCheck(False, (reason,), check.residual, check.margin)
        return check
    if result.status is ForceStatus.INFEASIBLE:
        if result.certificate is None:
            return ForceCheck(False, ("an infeasible answer without a certificate",), 0.0, 0.0)
        cols = columns(contacts.points, contacts.normals, contacts.model, contacts.center)
        return check_certificate(contacts, cols, w, result.certificate)
    return ForceCheck(False, (f"a solver error has nothing to check ({result.message})",), 0.0, 0.0)


def _same_torques(
    contacts: Contacts, result: ContactForces, forces: FloatArray, tol: float
) -> bool:
    """Whether ``result.torques`` is ``J^T f`` (within ``tol`` times the longest lever), or
    None without Jacobians."""
    if contacts.torques is None or result.torques is None:
        return contacts.torques is None and result.torques is None
    want = contacts.torques.of(forces)
    got = np.asarray(result.torques, dtype=np.float64)
    atol = tol * contacts.torques.lever
    return got.shape == want.shape and bool(np.allclose(got, want, rtol=0.0, atol=atol))
