"""The typed inputs and answers of the contact-force programs: :class:`Load`,
:class:`ForceOptions`, :class:`ForceStatus`, :class:`ContactForces` (with its Farkas
:class:`ForceCertificate`), :class:`ForceCheck`, :class:`Payload` and :class:`GripForce`.

Units: newtons, metres, newton metres, kilograms; the object frame; rows are contacts."""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from planner._types import BoolArray, FloatArray, readonly

Objective = Literal["max_normal", "sum", "norm2"]
Backend = Literal["clarabel", "cvxpy"]


class ForceStatus(enum.Enum):
    """How a contact-force program ended. Solver trouble is its own status, never
    ``INFEASIBLE``: an infeasible answer carries a certificate that was checked."""

    #: solved, and the forces re-checked in numpy (:func:`planner.verify_forces`)
    OPTIMAL = "optimal"
    #: no forces exist; the Farkas certificate was re-checked in numpy
    INFEASIBLE = "infeasible"
    #: the solver stopped (iterations, numerics) or its answer did not pass the re-check
    SOLVER_ERROR = "solver_error"


@dataclass(frozen=True)
class Load:
    """A rigid load: the object's weight and inertia, applied at the problem's ``center``.

    The external wrench on the object is ``(mass_kg (gravity - acceleration), 0)`` about the
    centre (the contacts must supply ``mass_kg (acceleration - gravity)``).

    Attributes
    ----------
    mass_kg : float, kilograms
    gravity : (3,) float, m/s^2, object frame
    acceleration : (3,) float, m/s^2, object frame (the object's own, e.g. a hand lifting it)
    """

    mass_kg: float
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    acceleration: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ForceOptions:
    """How the programs are solved and checked.

    Attributes
    ----------
    backend : "clarabel" or "cvxpy"
        clarabel's own API on a program built once per shape and updated in place (the fast
        path), or the cvxpy model with DPP parameters (the reference the tests compare with).
    max_iter : int
        Interior-point iterations, 1..10000 (the payload's simplex may take five times as
        many steps per direction).
    tolerance : float
        Relative tolerance of the numpy re-check (equilibrium residual over the wrench scale,
        cone margins and bounds over the force scale, the certificate's dual cones and gap).
    """

    backend: Backend = "clarabel"
    max_iter: int = 200
    tolerance: float = 1e-6


DEFAULT_FORCE_OPTIONS = ForceOptions()


@dataclass(frozen=True)
class ForceCertificate:
    """A Farkas certificate that no contact forces balance the wrench.

    ``direction`` ``c`` (a wrench direction, force part then torque part, 1/m) and
    multipliers ``z >= 0`` of the bounds ``f_n <= max_force`` with: for every contact's cone,
    ``c . W_i x + z_i f_n(x) >= 0`` for each force ``x`` of the cone (its wrench ``W_i x``),
    and ``c . (-w) + z . max_force < 0``. Any balancing forces would give
    ``c . (-w) = c . sum_i W_i x_i >= -z . f_n >= -z . max_force``, a contradiction.

    With a hand's Jacobians, multipliers ``v`` of the joints' limits ``|tau_j| <= effort_j``
    (``tau = sum_i J_i^T f_i``) join in: ``c . W_i x + z_i f_n(x) + v . J_i^T f(x) >= 0`` for
    each force of each cone and ``c . (-w) + z . max_force + |v| . effort < 0`` (then
    ``c . (-w) >= -z . max_force - v . tau >= -z . max_force - |v| . effort``).

    Attributes
    ----------
    direction : (6,) float
        ``c``: dimensionless on the force, 1/m on the torque.
    bound_multipliers : (n,) float
        ``z`` (zeros without ``max_force``).
    gap : float, newtons
        ``c . (-w) + z . max_force (+ |v| . effort)`` (< 0).
    torque_multipliers : (dof,) float or None, 1/m (1 for a prismatic joint)
        ``v``, with Jacobians (0 for a joint without a limit); None without.
    """

    direction: FloatArray
    bound_multipliers: FloatArray
    gap: float
    torque_multipliers: FloatArray | None = None

    def to_dict(self) -> dict[str, object]:
        """Plain-Python form (lists), the shape the JSON API uses."""
        v = self.torque_multipliers
        return {
            "direction": self.direction.tolist(),
            "bound_multipliers": self.bound_multipliers.tolist(),
            "gap": float(self.gap),
            "torque_multipliers": None if v is None else v.tolist(),
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> ForceCertificate:
        """The certificate of its :meth:`to_dict` document."""
        v = doc.get("torque_multipliers")
        return cls(
            direction=readonly(np.reshape(doc["direction"], 6)),
            bound_multipliers=readonly(np.reshape(doc["bound_multipliers"], -1)),
            gap=float(doc["gap"]),
            torque_multipliers=None if v is None else readonly(np.reshape(v, -1)),
        )


@dataclass(frozen=True)
class ContactForces:
    """The answer of :func:`planner.contact_forces`.

    Attributes
    ----------
    feasible : bool
        Some forces in the cones (and within ``max_force``) balance the wrench.
    status : ForceStatus
    forces : (n, 3) float, newtons, object frame
        Each contact's force on the object (zeros when not feasible).
    normal_forces : (n,) float, newtons
        ``forces . n_in`` (the inward normal).
    torsion : (n,) float, newton metres
        Each soft finger's moment about its inward normal (zeros for hard fingers).
    objective : float or None, newtons
        The optimum: the largest normal force, their sum, or the 2-norm of the stacked forces;
        None when not feasible.
    objective_kind : "max_normal", "sum" or "norm2"
    residual : (6,) float, newtons then newton metres
        ``sum_i wrench_i + w``: the equilibrium's error (``w`` itself when not feasible).
    cone_margins : (n,) float, newtons
        Each force's margin in its cone (>= 0 inside; docs/library/forces.md).
    wrench : (6,) float, newtons then newton metres
        The external wrench ``w`` about ``center`` the contacts balance.
    center : (3,) float, metres
        The torque reference point (where a load acts).
    friction_model : "coulomb" or "linearized"
    certificate : ForceCertificate or None
        When ``status`` is ``INFEASIBLE``.
    backend : "clarabel" or "cvxpy"
    message : str
        What went wrong, for ``SOLVER_ERROR`` ("" otherwise).
    torques : (dof,) float or None, N m (N for a prismatic joint)
        With a hand's ``jacobians``: the joint torques ``sum_i J_i^T f_i`` that press with
        ``forces`` (zeros when not feasible); None without.
    """

    feasible: bool
    status: ForceStatus
    forces: FloatArray
    normal_forces: FloatArray
    torsion: FloatArray
    objective: float | None
    objective_kind: Objective
    residual: FloatArray
    cone_margins: FloatArray
    wrench: FloatArray
    center: FloatArray
    friction_model: str
    certificate: ForceCertificate | None = None
    backend: Backend = "clarabel"
    message: str = ""
    torques: FloatArray | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python form (lists; enums as their values), the shape the JSON API uses."""
        return {
            "feasible": bool(self.feasible),
            "status": self.status.value,
            "forces": self.forces.tolist(),
            "normal_forces": self.normal_forces.tolist(),
            "torsion": self.torsion.tolist(),
            "objective": None if self.objective is None else float(self.objective),
            "objective_kind": self.objective_kind,
            "residual": self.residual.tolist(),
            "cone_margins": self.cone_margins.tolist(),
            "wrench": self.wrench.tolist(),
            "center": self.center.tolist(),
            "friction_model": self.friction_model,
            "certificate": None if self.certificate is None else self.certificate.to_dict(),
            "backend": self.backend,
            "message": self.message,
            "torques": None if self.torques is None else self.torques.tolist(),
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> ContactForces:
        """The result of its :meth:`to_dict` document (whose ``to_dict`` is that document)."""
        cert = doc.get("certificate")
        torques = doc.get("torques")
        forces = np.array(doc["forces"], dtype=np.float64).reshape(-1, 3)
        return cls(
            feasible=bool(doc["feasible"]),
            status=ForceStatus(doc["status"]),
            forces=readonly(forces),
            normal_forces=readonly(np.reshape(doc["normal_forces"], -1)),
            torsion=readonly(np.reshape(doc["torsion"], -1)),
            objective=None if doc["objective"] is None else float(doc["objective"]),
            objective_kind=doc["objective_kind"],
            residual=readonly(np.reshape(doc["residual"], 6)),
            cone_margins=readonly(np.reshape(doc["cone_margins"], -1)),
            wrench=readonly(np.reshape(doc["wrench"], 6)),
            center=readonly(np.reshape(doc["center"], 3)),
            friction_model=str(doc["friction_model"]),
            certificate=None if cert is None else ForceCertificate.from_dict(cert),
            backend=doc.get("backend", "clarabel"),
            message=str(doc.get("message", "")),
            torques=None if torques is None else readonly(np.reshape(torques, -1)),
        )


@dataclass(frozen=True)
class ForceCheck:
    """Outcome of :func:`planner.verify_forces`.

    Attributes
    ----------
    valid : bool
    reasons : tuple of str
        Why it is invalid (empty when valid).
    residual : float
        The equilibrium residual over the wrench scale (feasible answers; 0 otherwise).
    margin : float, newtons
        The smallest cone margin (feasible answers), or the certificate's gap (infeasible).
    """

    valid: bool
    reasons: tuple[str, ...]
    residual: float
    margin: float


@dataclass(frozen=True)
class Payload:
    """The answer of :func:`planner.payload`.

    Attributes
    ----------
    status : ForceStatus
        ``OPTIMAL`` (every direction solved and re-checked) or ``SOLVER_ERROR``.
    mass_kg : float, kilograms
        The largest mass held in every direction: ``masses_kg.min()`` (0 when some direction
        cannot be held at all).
    worst : int
        The direction of that minimum (the first, on ties).
    worst_direction : (3,) float
        ``directions[worst]``.
    masses_kg : (k,) float, kilograms
        The largest mass held with gravity along each direction.
    directions : (k, 3) float
        Unit gravity directions.
    forces : (k, n, 3) float, newtons
        The contact forces holding ``masses_kg[j]`` along ``directions[j]``.
    torsion : (k, n) float, newton metres
    max_force : (n,) float, newtons
    gravity : float, m/s^2
    message : str
    torques : (k, dof) float or None, N m (N for a prismatic joint)
        With a hand's ``jacobians``: each direction's joint torques ``sum_i J_i^T f_i``;
        None without.
    """

    status: ForceStatus
    mass_kg: float
    worst: int
    worst_direction: FloatArray
    masses_kg: FloatArray
    directions: FloatArray
    forces: FloatArray
    torsion: FloatArray
    max_force: FloatArray
    gravity: float
    message: str = ""
    torques: FloatArray | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python form (lists), the shape the JSON API uses."""
        return {
            "status": self.status.value,
            "mass_kg": float(self.mass_kg),
            "worst": int(self.worst),
            "worst_direction": self.worst_direction.tolist(),
            "masses_kg": self.masses_kg.tolist(),
            "directions": self.directions.tolist(),
            "forces": self.forces.tolist(),
            "torsion": self.torsion.tolist(),
            "max_force": self.max_force.tolist(),
            "gravity": float(self.gravity),
            "message": self.message,
            "torques": None if self.torques is None else self.torques.tolist(),
        }


@dataclass(frozen=True)
class GripForce:
    """The answer of :func:`planner.grip_force`.

    Attributes
    ----------
    feasible : bool
        The load can be held in every direction (with forces large enough).
    status : ForceStatus
    force : float or None, newtons
        The smallest ``max_force`` (the same at every finger) that holds the load in every
        direction: ``needed.max()``; None when not feasible.
    worst : int
        The direction needing it (-1 when not feasible).
    worst_direction : (3,) float
    needed : (k,) float, newtons
        The smallest largest normal force per direction (0 where ``holds`` is False).
    holds : (k,) bool
        Whether each direction can be held at all.
    directions : (k, 3) float
    forces : (k, n, 3) float, newtons
        Each direction's forces (zeros where it does not hold).
    torsion : (k, n) float, newton metres
    message : str
    certificates : tuple of (ForceCertificate or None)
        Per direction: the checked certificate of a direction that does not hold (when not
        feasible; empty otherwise).
    """

    feasible: bool
    status: ForceStatus
    force: float | None
    worst: int
    worst_direction: FloatArray
    needed: FloatArray
    holds: BoolArray
    directions: FloatArray
    forces: FloatArray
    torsion: FloatArray
    message: str = ""
    certificates: tuple[ForceCertificate | None, ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python form (lists), the shape the JSON API uses."""
        return {
            "feasible": bool(self.feasible),
            "status": self.status.value,
            "force": None if self.force is None else float(self.force),
            "worst": int(self.worst),
            "worst_direction": self.worst_direction.tolist(),
            "needed": self.needed.tolist(),
            "holds": self.holds.tolist(),
            "directions": self.directions.tolist(),
            "forces": self.forces.tolist(),
            "torsion": self.torsion.tolist(),
            "message": self.message,
        }
