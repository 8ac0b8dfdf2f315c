"""Evaluate a whole grasp: is it force closure, how good is it, and a certificate.

The verdict is the exact test of :func:`planner.nth_finger` with the last contact playing the
n-th finger (the same verdict as the classic hull test, with a certificate over the other
contacts' wrenches); the quality is the Ferrari-Canny L1 epsilon of all contacts. With 2
contacts, or when the first k-1 contacts' wrenches have rank < 6, the hull test decides alone
(no certificate; two hard-finger contacts are never force closure: nothing resists a torque
about the line through them).

Under ``friction_model="coulomb"`` the verdict is the conic program of
:mod:`planner.closure.coulomb` on the whole grasp (any k >= 2: two soft fingers can be force
closure), its certificate the contact forces; the epsilon is an interval (``epsilon`` a lower
bound, ``epsilon_upper`` an upper bound, :func:`planner.closure.quality.coulomb_wrench_sets`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, cast

import numpy as np
import trimesh

from planner._types import FloatArray
from planner.closure.certificates import Certificate
from planner.closure.contact_model import ContactModel
from planner.closure.coulomb import (
    CoulombCertificate,
    certificate_from_dict,
    check_forces,
    contact_basis,
    coulomb_margins,
    make_certificate,
)
from planner.closure.nth_finger import NthFingerOptions, NthFingerQuery, decide
from planner.closure.quality import (
    QualityStatus,
    coulomb_wrench_sets,
    epsilon_of_contacts,
    epsilon_of_wrenches,
)
from planner.closure.verdict import DecidedBy
from planner.config import DEFAULT_TOLERANCES, Tolerances
from planner.errors import DegenerateContactsError, InputError
from planner.forces.results import ForceStatus, Load
from planner.geometry.collision import Box, Plane, checked_obstacles
from planner.geometry.contacts import Contact, FixedContact, snap_contacts
from planner.geometry.mesh import MeshInfo, as_mesh_info
from planner.hands.pose import HandPose
from planner.limits import (
    CONE_EDGES,
    DOCUMENT_FRICTION_MODEL,
    FRICTION,
    FRICTION_MODELS,
)
from planner.pipeline.hand import fingertip_contacts, hand_clear
from planner.pipeline.hand_forces import hand_forces
from planner.pipeline.holding import (
    checked_load_option,
    checked_max_force_option,
    holding,
    holding_doc,
    holding_of_doc,
)
from planner.pipeline.params import EvaluationParams
from planner.validation import (
    bounded_float,
    bounded_int,
    checked_torsional_friction,
    choice,
    normalised_rows,
)

__all__ = ["GraspEvaluation", "evaluate_grasp"]


@dataclass(frozen=True)
class GraspEvaluation:
    """Verdict and quality of a whole grasp.

    Attributes
    ----------
    force_closure : bool
    epsilon : float
        Ferrari-Canny L1 epsilon (0 when not force closure; ``nan`` when qhull failed).
    margin : float
        The exact-test margin of the last contact as the n-th finger (0 when not force closure
        or not computed).
    certificate : Certificate or None
        Basis over contacts ``0 .. k-2`` and the last contact's wrench.
    torque_scale : float, metres
    contacts : tuple of FixedContact
        The contacts after snapping.
    decided_by : DecidedBy
        The exact test's code for the last contact as the n-th finger, or ``DecidedBy.HULL``
        when the hull test alone decided (the first k-1 contacts do not reach rank 6), or
        under Coulomb ``DecidedBy.COULOMB_CONIC`` / ``COULOMB_CONIC_REJECT`` (one conic
        program for the whole grasp).
    friction_model : str
        ``"linearized"`` or ``"coulomb"``.
    torsional_friction : float, metres
    epsilon_upper : float or None
        Coulomb: the upper bound of the epsilon (``epsilon`` is the lower one); None when
        linearised.
    collision_free : bool or None
        With a hand (``evaluate_grasp(mesh, hand=...)``): no link of the hand is in the object
        or in another link (the touching fingertips at their contacts aside); None without.
    clearance : float or None, metres
        With a hand: the smallest distance from a link that does not touch to the object.
    grip_force, payload, payload_direction
        With ``load`` / ``max_force``: as :class:`planner.Grasp`'s, for all the contacts
        (None when not asked).
    motors_hold : bool or None
        With a hand and a load: whether the hand's motors hold it, i.e. forces exist that
        balance the load inside the friction cones, within ``max_force`` if given, whose joint
        torques ``J^T f`` stay within the model's effort limits (:func:`planner.hand_forces`);
        None otherwise (and when the program failed).
    torques : mapping str -> float or None, newton metres
        Those torques by joint name (the forces minimising the largest normal force); None
        unless ``motors_hold`` is True.
    from_json : bool
        True for an evaluation rebuilt by :meth:`from_dict` from its JSON document (what the
        Python client, :mod:`service.client`, returns); the document does not carry the
        snapped ``contacts`` (then empty) nor, when linearised, ``decided_by`` (then
        ``DecidedBy.NOT_DECIDED``; under Coulomb it follows from the verdict).
    """

    force_closure: bool
    epsilon: float
    margin: float
    certificate: Certificate | CoulombCertificate | None
    torque_scale: float
    contacts: tuple[FixedContact, ...]
    decided_by: DecidedBy
    friction_model: str = "linearized"
    torsional_friction: float = 0.0
    epsilon_upper: float | None = None
    from_json: bool = False
    collision_free: bool | None = None
    clearance: float | None = None
    grip_force: float | None = None
    payload: float | None = None
    payload_direction: FloatArray | None = None
    motors_hold: bool | None = None
    torques: Mapping[str, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        cert = None if self.certificate is None else self.certificate.to_dict()
        up = self.epsilon_upper
        doc: dict[str, Any] = {
            "friction_model": self.friction_model,
            "torsional_friction": float(self.torsional_friction),
            "force_closure": bool(self.force_closure),
            "epsilon_upper": None if up is None or not math.isfinite(up) else float(up),
            "epsilon": float(self.epsilon) if math.isfinite(self.epsilon) else None,
            "margin": float(self.margin),
            "certificate": cert,
            "torque_scale": float(self.torque_scale),
        }
        if self.collision_free is not None:  # (with a hand only: other documents as before)
            doc["collision_free"] = bool(self.collision_free)
            clear = self.clearance
            doc["clearance"] = None if clear is None or not math.isfinite(clear) else float(clear)
        holding_doc(doc, self.grip_force, self.payload, self.payload_direction)  # (when asked)
        if self.motors_hold is not None or self.torques is not None:  # (a hand and a load)
            doc["motors_hold"] = self.motors_hold
            doc["torques"] = None if self.torques is None else dict(self.torques)
        return doc

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> GraspEvaluation:
        """The evaluation of its :meth:`to_dict` document, whose ``to_dict`` is that document
        again (``from_json`` True: see there). A null ``epsilon`` is ``nan`` (qhull failed), a
        null ``epsilon_upper`` ``nan`` under Coulomb and None when linearised, a null
        ``grip_force`` ``inf``, a null ``payload`` ``nan``. A document without
        ``friction_model`` (and ``torsional_friction``) is an older one: linearised, hard
        fingers (:data:`planner.limits.DOCUMENT_FRICTION_MODEL`)."""
        held = holding_of_doc(doc)
        model = str(doc.get("friction_model", DOCUMENT_FRICTION_MODEL))
        coulomb = model == "coulomb"
        fc = bool(doc["force_closure"])
        if coulomb:
            decided = DecidedBy.COULOMB_CONIC if fc else DecidedBy.COULOMB_CONIC_REJECT
        else:
            decided = DecidedBy.NOT_DECIDED
        up = doc.get("epsilon_upper")
        return cls(
            force_closure=fc,
            epsilon=math.nan if doc["epsilon"] is None else float(doc["epsilon"]),
            margin=float(doc["margin"]),
            # the last contact is the one candidate of the linearised test; -1: a whole grasp
            certificate=certificate_from_dict(doc["certificate"], -1 if coulomb else 0),
            torque_scale=float(doc["torque_scale"]),
            contacts=(),
            decided_by=decided,
            friction_model=model,
            torsional_friction=float(doc.get("torsional_friction", 0.0)),
            epsilon_upper=float(up) if up is not None else (math.nan if coulomb else None),
            from_json=True,
            collision_free=None
            if doc.get("collision_free") is None
            else bool(doc["collision_free"]),
            clearance=None
            if doc.get("collision_free") is None
            else (math.inf if doc.get("clearance") is None else float(doc["clearance"])),
            grip_force=held.grip_force,
            payload=held.payload,
            payload_direction=held.payload_direction,
            motors_hold=doc.get("motors_hold"),
            torques=None if doc.get("torques") is None else dict(doc["torques"]),
        )


def evaluate_grasp(
    mesh: MeshInfo | trimesh.Trimesh,
    contacts: Sequence[Contact] | Any = None,
    *,
    hand: HandPose | None = None,
    obstacles: Sequence[Plane | Box] = (),
    friction: float = 0.5,
    cone_edges: int = 8,
    snap_tolerance: float | None = None,
    friction_model: str = "coulomb",
    torsional_friction: float = 0.0,
    load: Load | float | None = None,
    max_force: float | Sequence[float] | None = None,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> GraspEvaluation:
    """Evaluate a grasp of k >= 2 contacts on ``mesh`` (see the module docstring). The keyword
    form of :func:`run_evaluation`: the options are the fields of
    :class:`planner.EvaluationParams`.

    Parameters
    ----------
    mesh : MeshInfo or trimesh.Trimesh
    contacts : sequence of Contact, or (k, 3) / (k, 6) float
        Metres, object frame; snapped to the surface like :func:`planner.plan`'s. Not given
        with ``hand``.
    hand : HandPose, optional
        A real hand on the object: the contacts are its fingertips (``hand.touching``, or
        every finger), each of which must touch the surface within the snap tolerance; the
        evaluation then also says whether the hand is free of the object and of itself
        (``collision_free``, ``clearance``) and, with a ``load``, whether its motors hold it
        (``motors_hold``, ``torques``).
    obstacles : sequence of Plane or Box, optional
        With ``hand`` only: what no link may enter (a table, walls), as for
        :func:`planner.plan`.
    friction, cone_edges
        As for :func:`planner.nth_finger`.
    snap_tolerance : float, metres, optional
    friction_model : "coulomb" (default) or "linearized"
    torsional_friction : float, metres
        As for :func:`planner.nth_finger` (soft fingers).
    load : Load or float, optional
        A load (a number: a mass in kg): the evaluation reports the grasp's ``grip_force``
        (:func:`planner.grip_force` over the 26 default directions, about the centre of mass).
    max_force : float or (k,) float, newtons, optional
        The fingers' largest normal forces: the evaluation reports ``payload`` and
        ``payload_direction`` (:func:`planner.payload`).

    Returns
    -------
    GraspEvaluation

    Raises
    ------
    InputError
        Naming the field (``contacts``, ``contacts[i]``, ``friction``, ``cone_edges``, ...).
    """
    obstacles = checked_obstacles(obstacles)
    if hand is not None:
        if not isinstance(hand, HandPose):
            raise InputError("hand", f"expected a planner.HandPose; got {type(hand).__name__}")
        if contacts is not None:
            raise InputError("contacts", "with a hand the fingertips are the contacts")
        mesh = as_mesh_info(mesh)  # (once, for the contacts, the verdict and the hand)
        names = hand.touching or hand.hand.finger_names
        contacts = fingertip_contacts(mesh, hand, names, snap_tolerance)
    elif contacts is None:
        raise InputError("contacts", "expected the grasp's contacts (or a hand=...)")
    elif obstacles:
        raise InputError("obstacles", "obstacles are checked against a hand: give hand=... too")
    params = EvaluationParams(
        contacts=cast(tuple[Contact, ...], contacts),  # snapped as given
        friction=friction,
        cone_edges=cone_edges,
        snap_tolerance=snap_tolerance,
        friction_model=friction_model,  # type: ignore[arg-type]
        torsional_friction=torsional_friction,
        load=load,
        max_force=cast(Any, max_force),  # checked by the evaluation
    )
    result = run_evaluation(mesh, params, tol=tol)
    if hand is None:
        return result
    free, clearance = hand_clear(as_mesh_info(mesh), hand, names, obstacles)  # (one MeshInfo)
    result = replace(result, collision_free=free, clearance=clearance)
    if params.load is None:
        return result
    motors = hand_forces(
        mesh,
        hand,
        names,
        load=checked_load_option(params.load),
        friction=friction,
        friction_model=result.friction_model,
        cone_edges=cone_edges,
        torsional_friction=torsional_friction,
        max_force=max_force,
        snap_tolerance=snap_tolerance,
    )
    hold = {ForceStatus.OPTIMAL: True, ForceStatus.INFEASIBLE: False}.get(motors.status)
    torques = None
    if hold and motors.torques is not None:
        torques = {j: float(t) for j, t in zip(hand.hand.joint_names, motors.torques, strict=True)}
    return replace(result, motors_hold=hold, torques=torques)


def run_evaluation(
    mesh: MeshInfo | trimesh.Trimesh,
    params: EvaluationParams,
    *,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> GraspEvaluation:
    """:func:`evaluate_grasp` of a request described as :class:`planner.EvaluationParams`
    (what the REST service and its workers build); same result, same errors."""
    if not isinstance(params, EvaluationParams):
        raise InputError(
            "params", f"expected a planner.EvaluationParams; got {type(params).__name__}"
        )
    info = as_mesh_info(mesh)
    load = checked_load_option(params.load)
    max_force = checked_max_force_option(params.max_force, len(params.contacts))
    result = _evaluation(info, params, tol)
    if load is None and max_force is None:
        return result
    pts = np.array([c.position for c in result.contacts])
    nrm = normalised_rows(np.array([c.normal for c in result.contacts]))
    contact = ContactModel(
        params.friction,
        params.cone_edges,
        result.friction_model,  # type: ignore[arg-type]
        result.torsional_friction,
    )
    h = holding(pts, nrm, contact, info.center_of_mass, load, max_force)
    return replace(
        result, grip_force=h.grip_force, payload=h.payload, payload_direction=h.payload_direction
    )


def _evaluation(info: MeshInfo, params: EvaluationParams, tol: Tolerances) -> GraspEvaluation:
    """The verdict and the quality (:func:`run_evaluation` without the forces)."""
    model = choice(params.friction_model, "friction_model", FRICTION_MODELS)
    gamma = checked_torsional_friction(params.torsional_friction)
    snapped = snap_contacts(info, params.contacts, tolerance=params.snap_tolerance, min_contacts=2)
    pts = np.array([c.position for c in snapped])
    nrm = np.array([c.normal for c in snapped])
    # the physics checked once here (in ferrari_canny's order; the centre and the torque scale
    # are the mesh's, checked when it was made), then the trusted cores
    mu = bounded_float(params.friction, "friction", FRICTION)
    m = bounded_int(params.cone_edges, "cone_edges", CONE_EDGES)
    center, rho = info.center_of_mass, info.torque_scale
    contact = ContactModel(mu, m, model, gamma, center, rho)  # type: ignore[arg-type]
    if model == "coulomb":
        return _coulomb(snapped, pts, nrm, contact, tol)
    unit = normalised_rows(nrm)
    eps = epsilon_of_contacts(pts, unit, contact)
    value = eps.value
    if len(pts) >= 3:
        query = NthFingerQuery.of(
            pts[:-1],
            unit[:-1],
            pts[-1:],
            unit[-1:],
            center,
            rho,
            0,
            NthFingerOptions(ContactModel(mu, m, "linearized", gamma)),
        )
        try:
            res = decide(query)
        except DegenerateContactsError:
            pass
        else:
            fc = bool(res.feasible[0])
            if not fc:
                value = 0.0 if eps.status is not QualityStatus.QHULL_ERROR else math.nan
            return GraspEvaluation(
                force_closure=fc,
                epsilon=max(value, 0.0) if fc and math.isfinite(value) else value,
                margin=float(res.margin[0]),
                certificate=res.certificate(0),
                torque_scale=rho,
                contacts=snapped,
                decided_by=DecidedBy(int(res.decided_by[0])),
                torsional_friction=gamma,
            )
    return GraspEvaluation(
        force_closure=eps.force_closure,
        epsilon=value,
        margin=0.0,
        certificate=None,
        torque_scale=rho,
        contacts=snapped,
        decided_by=DecidedBy.HULL,
        torsional_friction=gamma,
    )


def _coulomb(
    snapped: tuple[FixedContact, ...],
    pts: FloatArray,
    nrm: FloatArray,
    contact: ContactModel,
    tol: Tolerances,
) -> GraspEvaluation:
    """The whole grasp under the true friction law: one conic program, its certificate checked,
    and the epsilon interval (``contact`` checked by :func:`evaluate_grasp`, in its frame)."""
    mu, m, gamma = contact.friction, contact.cone_edges, contact.torsional_friction
    center, rho = contact.frame
    soft = gamma > 0
    basis = contact_basis(pts, nrm, center, rho, soft)
    t, forces = coulomb_margins(basis[:-1], basis[-1:], mu, gamma / rho)
    cert = make_certificate(-1, basis, forces[0], mu, gamma / rho)
    check = check_forces(basis, cert.forces, mu, gamma / rho, tol)
    fc = bool(t[0] > tol.conic and check.valid)
    inner, outer = coulomb_wrench_sets(pts, nrm, mu, m, gamma, center, rho)
    low = epsilon_of_wrenches(inner.reshape(-1, 6), tol)
    high = epsilon_of_wrenches(outer.reshape(-1, 6), tol)
    value = low.value if fc else (0.0 if math.isfinite(low.value) else math.nan)
    upper = high.value if fc else (0.0 if math.isfinite(high.value) else math.nan)
    return GraspEvaluation(
        force_closure=fc,
        epsilon=value,
        margin=float(t[0]) if fc else 0.0,
        certificate=cert if fc else None,
        torque_scale=rho,
        contacts=snapped,
        decided_by=DecidedBy.COULOMB_CONIC if fc else DecidedBy.COULOMB_CONIC_REJECT,
        friction_model="coulomb",
        torsional_friction=gamma,
        epsilon_upper=upper,
    )
