"""The contact forces of a grasp: :func:`contact_forces` and :func:`verify_forces`.

The program (newtons; torques about ``center``), with ``W_i`` the wrench columns of contact
``i``'s variables ``x_i`` (:mod:`planner.forces.cones`) and ``w`` the external wrench::

    minimise  max_i f_n,i  (or sum_i f_n,i, or ||(f_1, ..., f_n)||_2)
    subject to  sum_i W_i x_i + w = 0,  x_i in its cone,  f_n,i <= max_force_i.

It is solved in units where the wrench has size 1 (forces over ``||w_f|| + ||w_t|| / rho``,
torques also over the torque scale ``rho``, the largest distance from the centre to a
contact), by clarabel (:mod:`planner.forces.conic`) or the cvxpy reference
(:mod:`planner.forces.reference`); its answer is re-checked in numpy
(:mod:`planner.forces.check`) before it is returned: a failed check is ``SOLVER_ERROR``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner._types import FloatArray, readonly
from planner.forces import conic, reference
from planner.forces.arguments import (
    Contacts,
    checked_contacts,
    checked_objective,
    external_wrench,
)
from planner.forces.check import check_answer, check_certificate, wrench_scale
from planner.forces.cones import Columns, columns, margins, wrenches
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

    Returns
    -------
    ContactForces
        ``OPTIMAL`` (re-checked forces), ``INFEASIBLE`` (with a re-checked Farkas
        certificate) or ``SOLVER_ERROR``.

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


def solve_contacts(contacts: Contacts, wrench: FloatArray, objective: Objective) -> ContactForces:
    """:func:`contact_forces` on checked arguments."""
    cols = columns(contacts.points, contacts.normals, contacts.model, contacts.center)
    rho = contacts.torque_scale
    scale = force_scale(contacts, wrench)
    g_hat = normalised(cols, rho)
    w_hat = np.concatenate([wrench[:3], wrench[3:] / rho]) / scale
    u_hat = None if contacts.max_force is None else contacts.max_force / scale
    options = contacts.options
    if options.backend == "cvxpy":
        status, x, cert, message = reference.solve(
            cols, g_hat, w_hat, u_hat, objective, options.max_iter
        )
    else:
        status, x, cert, message = _fast(cols, g_hat, w_hat, u_hat, objective, options.max_iter)
    return finish(contacts, cols, wrench, objective, status, x * scale, cert, message, scale)


def _fast(
    cols: Columns,
    g_hat: FloatArray,
    w_hat: FloatArray,
    u_hat: FloatArray | None,
    objective: Objective,
    max_iter: int,
) -> tuple[str, FloatArray, tuple[FloatArray, FloatArray] | None, str]:
    """The clarabel path: status ("optimal", "infeasible", "error"), x (n, d) in the
    program's units, the certificate (c_hat, z) and a message."""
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
    )
    sol = conic.solve(shape, data)
    if sol.status in conic.OK:
        return "optimal", sol.x[0], None, ""
    if sol.status in conic.INFEASIBLE:
        z = sol.z_bounds[0, 0] if u_hat is not None else np.zeros(n)
        return "infeasible", np.zeros((n, d)), (sol.z_eq[0], z), ""
    return "error", np.zeros((n, d)), None, f"clarabel ended with {sol.status}"


def finish(
    contacts: Contacts,
    cols: Columns,
    wrench: FloatArray,
    objective: Objective,
    status: str,
    x: FloatArray,
    cert: tuple[FloatArray, FloatArray] | None,
    message: str,
    scale: float,
) -> ContactForces:
    """The result of a solve (x (n, d) newtons), re-checked: a failed check is SOLVER_ERROR."""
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
        c_hat, z = cert
        if contacts.max_force is None:
            z = np.zeros(n)  # no bounds: no multipliers (the reference's are ~0, not 0)
        direction = np.concatenate([c_hat[:3], c_hat[3:] / contacts.torque_scale])
        norm = max(float(np.linalg.norm(c_hat)), float(np.max(z, initial=0.0)), 1e-300)
        direction, z = direction / norm, np.maximum(z, 0.0) / norm
        upper = np.zeros(n) if contacts.max_force is None else contacts.max_force
        certificate = ForceCertificate(
            readonly(direction), readonly(z), float(direction @ -wrench + z @ upper)
        )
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
) -> ForceCheck:
    """Re-check a :class:`ContactForces` from the raw problem, without a solver.

    The keywords are those given to :func:`contact_forces`. A feasible answer: its forces
    balance the wrench (equilibrium residual over the wrench scale within
    ``options.tolerance``, default 1e-6), each lies in its cone (margin >= -tol scale, N),
    hard fingers have no torsion, every normal force is at most ``max_force``, and its
    ``normal_forces`` are its forces' normal components. An infeasible one: its Farkas
    certificate, against the pyramid's generator wrenches or the dual second-order cones, with
    a negative gap. A solver error has nothing to check (invalid).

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
        return check
    if result.status is ForceStatus.INFEASIBLE:
        if result.certificate is None:
            return ForceCheck(False, ("an infeasible answer without a certificate",), 0.0, 0.0)
        cols = columns(contacts.points, contacts.normals, contacts.model, contacts.center)
        return check_certificate(contacts, cols, w, result.certificate)
    return ForceCheck(False, (f"a solver error has nothing to check ({result.message})",), 0.0, 0.0)
