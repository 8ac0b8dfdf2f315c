"""Whether a whole-hand grasp's motors hold the object, with a margin: the check a grasp of
:func:`planner.synthesize` with a hand passes before it is returned.

Force closure says the contacts can resist any wrench with forces large enough; a real hand's
motors give only so much torque. A grasp passes when, with gravity along each of ``+-x, +-y,
+-z`` in turn, contact forces exist inside Coulomb cones of ``hold_friction`` times the
request's friction that hold ``hold_margin`` times the load's mass at the object's centre of
mass, with the joint torques ``tau = sum_i J_i^T f_i`` within every joint's effort limit
(:func:`planner.payload` with the hand's contact Jacobians: the largest mass held in each
direction). The load is the request's
``load`` when it gives one, else :attr:`planner.SearchTuning.hold_mass` (0.1 kg, the
simulator's default); the margin (3 by default) stands for what the planner's rigid model does
not see: the fingers' position control gives way under the load, and the contacts shift.

Why (docs/synthesis.md, "Why grasps slipped"): the demo hand's grasps that slipped in MuJoCo
(:func:`planner.simulate_grasp`) were those whose motors held the load with little to spare
(the demo hand's 0.7 N m joints hold 0.02 to 0.27 kg in their worst direction there), or that
needed nearly all the friction; of 32 torus grasps whose motors held 0.3 kg in every
direction, 31 held in simulation.
"""

from __future__ import annotations

import numpy as np

from planner.forces import ForceStatus, payload
from planner.hands.jacobians import contact_jacobians
from planner.hands.kinematics import quaternion
from planner.hands.model import Hand
from planner.hands.pose import HandPose
from planner.synthesis.hand_results import HandGrasp
from planner.synthesis.hand_search import HandHeld

#: gravity's directions of the check (object frame): +-x, +-y, +-z
HOLD_DIRECTIONS = np.array(
    [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0],
     [0.0, 0.0, -1.0]]
)  # fmt: skip
#: newtons: each finger's normal force bound in the payload program (the effort limits bind)
_UNBOUNDED = 1e4


def held_mass(
    hand: Hand,
    grasp: HandGrasp,
    center: np.ndarray,
    friction: float,
    torsional_friction: float,
) -> float | None:
    """The largest mass (kg) the grasp's motors hold with gravity along each of
    :data:`HOLD_DIRECTIONS` (the smallest over them), contact forces in Coulomb cones of
    ``friction`` at its contacts, torques within the model's effort limits; None when the
    program failed (never a verdict).

    Parameters
    ----------
    hand : Hand
    grasp : HandGrasp
        Its wrist, joints and contacts (positions and outward normals, object frame, metres).
    center : (3,) float, metres
        The object's centre of mass, where the mass acts.
    friction : float
    torsional_friction : float, metres
    """
    names = tuple(c.finger for c in grasp.contacts)
    points = np.array([c.position for c in grasp.contacts], dtype=np.float64)
    normals = np.array([c.normal for c in grasp.contacts], dtype=np.float64)
    pose = HandPose(hand, grasp.wrist, dict(grasp.joints), touching=names)
    return _mass(pose, names, points, normals, center, friction, torsional_friction)


def _mass(
    pose: HandPose,
    names: tuple[str, ...],
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    friction: float,
    torsional_friction: float,
) -> float | None:
    """:func:`held_mass` of the hand at ``pose`` touching with fingers ``names`` at
    ``points`` (n, 3) metres with outward ``normals`` (n, 3), object frame."""
    effort = [j.effort for j in pose.hand.joints]
    result = payload(
        points,
        normals,
        max_force=_UNBOUNDED,
        directions=HOLD_DIRECTIONS,
        friction=friction,
        torsional_friction=torsional_friction,
        center=center,
        jacobians=contact_jacobians(pose, names, points),
        effort=effort,
    )
    if result.status != ForceStatus.OPTIMAL:
        return None
    return float(result.mass_kg)


class MotorCheck:
    """The accept of :func:`planner.synthesis.hand_entry._details`: a held grasp is kept when
    its motors hold ``margin`` times ``mass`` (kg) in every direction with ``friction``
    (module docstring); each grasp checked once (by its contacts, wrist and joints)."""

    def __init__(
        self,
        hand: Hand,
        center: np.ndarray,
        mass: float,
        margin: float,
        friction: float,
        torsional_friction: float,
    ) -> None:
        self.hand, self.center = hand, np.asarray(center, dtype=np.float64)
        self.load, self.margin, self.mass = mass, margin, mass * margin
        self.friction, self.torsional = friction, torsional_friction
        self.seen: dict[bytes, float | None] = {}
        self.tried = self.weak = self.failed = 0

    def __call__(self, held: HandHeld, grasp: HandGrasp) -> HandGrasp | None:
        return grasp if self._held(held, grasp) else None

    def holds(self, held: HandHeld, points: np.ndarray, normals: np.ndarray) -> bool:
        """Whether the motors of the search's grasp ``held`` hold the load: its fingers at
        ``points[held.idx]`` with outward ``normals[held.idx]`` ((C, 3) the search's
        candidates, object frame, metres); the gate of the search
        (:attr:`planner.synthesis.hand_search.HandSearch.gate`)."""
        return self._held(held, None, points, normals)

    def _held(
        self,
        held: HandHeld,
        grasp: HandGrasp | None,
        points: np.ndarray | None = None,
        normals: np.ndarray | None = None,
    ) -> bool:
        """The verdict on ``held`` (cached by its contacts, wrist and joints), computed from
        ``grasp`` when given, else from the candidates ``points`` and ``normals``."""
        key = b"".join(np.ascontiguousarray(x).tobytes() for x in (held.idx, held.wrist, held.q))
        if key not in self.seen:
            if grasp is not None:
                got = held_mass(self.hand, grasp, self.center, self.friction, self.torsional)
            else:
                assert points is not None and normals is not None
                hand = self.hand
                wrist = (tuple(float(v) for v in held.wrist[:3, 3]), quaternion(held.wrist[:3, :3]))
                joints = {name: float(held.q[i]) for i, name in enumerate(hand.joint_names)}
                names = hand.finger_names
                pose = HandPose(hand, wrist, joints, touching=names)
                got = _mass(
                    pose,
                    names,
                    np.asarray(points[held.idx], dtype=np.float64),
                    np.asarray(normals[held.idx], dtype=np.float64),
                    self.center,
                    self.friction,
                    self.torsional,
                )
            self.seen[key] = got
            self.tried += 1
            self.failed += int(got is None)
            self.weak += int(got is not None and got < self.mass)
        got = self.seen[key]
        return got is not None and got >= self.mass

    def notes(self, share: float) -> list[str]:
        """What the caller should know: the grasps left out, and why."""
        out = []
        if self.weak:
            out.append(
                f"{self.weak} of the {self.tried} grasps checked were left out: the hand's "
                f"motors do not hold {self.margin:g} x {self.load:g} kg with gravity along each "
                f"of +-x, +-y, +-z at {share:.0%} of the friction (SearchTuning.hold_mass, "
                "hold_margin, hold_friction)"
            )
        if self.failed:
            out.append(
                f"{self.failed} grasps were left out: the program of their motors' load failed"
            )
        return out
