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

And the grip must be stiff enough (:func:`grip_turn`): the fingers are position-controlled
joints, springs of :attr:`planner.SearchTuning.hold_stiffness` (5 N m / rad, the simulator's
gain); with the contacts sticking, each fingertip is a spring of stiffness
``(J_i K^-1 J_i^T)^-1`` at its contact, the grasp a 6 x 6 spring ``sum_i G_i K_i G_i^T`` on
the object (``G_i`` the contact's wrench map about the centre of mass), and the load (its mass,
gravity along each of +-x, +-y, +-z) turns the object by ``K^-1 w``. A grasp whose object
turns more than :attr:`planner.SearchTuning.hold_turn` (0.8 degrees) in some direction is
left out: its grip gives way about an axis only a few weak fingers resist. The motors' program
cannot see that (it takes the best forces that exist, as if the fingers were rigid), and the
simulator does: there the weak fingers lose their grip and the object turns about the line of
the two that pinch it until another link stops it, past 10 degrees (docs/synthesis.md, "Why
the grip turned"). The check is cheap (a 6 x 6 solve) and runs first.

And the fingers press only as hard as the hand squeezes (:func:`squeeze_mass`): the load
(1 x) must be held with each finger's normal force at most what the hand's balanced squeeze
presses it with (:attr:`planner.SearchTuning.hold_grip`, 2 N at least, within 80 % of the
motors: :func:`planner.hands.simulate.balanced_squeeze`, the squeeze the simulator applies).
A finger the squeeze barely presses then adds nothing: a grasp whose squeeze is a pinch of
two fingers, the others pressing tenths of a newton, fails (the object turns about the
pinch's line in the simulator). It runs last, on the grasps whose motors hold, with a share
of the friction (:attr:`planner.SearchTuning.hold_squeeze_friction`, 0.7 with the search's
gate and 1 without; the squeeze itself made with the whole): the gated search's grasps of
the demo torus that slipped in the simulator after the other parts came in families (one
wrist's grasps) whose squeeze held the load with little friction to spare
(docs/synthesis.md, "Why the squeeze's families slipped").

And, before the squeeze's hold, the grip must not give way when its contacts slip
(:func:`slip_turn`, :attr:`planner.SearchTuning.hold_slip_turn`, 1.5 degrees): the fingertip
springs of :func:`grip_turn`, pressed by that squeeze, under the load; a contact whose force
leaves its friction cone slides (its spring along the normal only, a friction force of
``mu`` times its normal force along its tangential force), one whose normal force vanishes
lets go, and the springs are solved again until no contact changes (a few 6 x 6 solves). The
sticking turn cannot see a weak finger slip: the demo torus's grasps that slipped in the
simulator after the two checks above were pinches whose weak fingers slid off and let the
object turn about the pinch's line (docs/synthesis.md, "Why the pinch slipped").

Why (docs/synthesis.md, "Why grasps slipped"): the demo hand's grasps that slipped in MuJoCo
(:func:`planner.simulate_grasp`) were those whose motors held the load with little to spare
(the demo hand's 0.7 N m joints hold 0.02 to 0.27 kg in their worst direction there), or that
needed nearly all the friction; of 32 torus grasps whose motors held 0.3 kg in every
direction, 31 held in simulation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.forces import ForceStatus, payload
from planner.hands.jacobians import contact_jacobians
from planner.hands.kinematics import quaternion
from planner.hands.model import Hand
from planner.hands.pose import HandPose
from planner.hands.simulate import balanced_squeeze
from planner.synthesis.hand_results import HandGrasp
from planner.synthesis.hand_search import HandHeld

#: gravity's directions of the check (object frame): +-x, +-y, +-z
HOLD_DIRECTIONS = np.array(
    [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0],
     [0.0, 0.0, -1.0]]
)  # fmt: skip
#: newtons: each finger's normal force bound in the payload program (the effort limits bind)
_UNBOUNDED = 1e4
#: m / N: each contact's own compliance, in series with its finger's (a finger at a singular
#: configuration is then stiff, not infinitely so, along the directions its joints cannot move)
CONTACT_COMPLIANCE = 1e-6
#: m / s^2: gravity of the grip's load
GRAVITY = 9.81


def grip_springs(
    hand: Hand, jacobians: np.ndarray, stiffness: float, linear_stiffness: float
) -> np.ndarray:
    """(n, 3, 3) float, N / m: each fingertip's stiffness ``(J_i K^-1 J_i^T + c I)^-1`` at
    its contact, the joints springs of ``stiffness`` (N m / rad, revolute) or
    ``linear_stiffness`` (N / m, prismatic), ``c`` :data:`CONTACT_COMPLIANCE`;
    ``jacobians`` (n, 3, dof) the contacts' (:func:`planner.contact_jacobians`)."""
    gains = np.array([stiffness if j.kind == "revolute" else linear_stiffness for j in hand.joints])
    jac = np.asarray(jacobians, dtype=np.float64)
    compliance = np.einsum("nkd,nld->nkl", jac / gains, jac) + CONTACT_COMPLIANCE * np.eye(3)
    return np.asarray(np.linalg.inv(compliance))


def _wrench_maps(points: np.ndarray, center: np.ndarray) -> np.ndarray:
    """(n, 6, 3): each contact's map from a force at ``points[i]`` (n, 3) to its wrench about
    ``center`` (3,) (force, then torque), and (transposed) from the object's small motion
    (translation, rotation) to the contact's displacement."""
    arms = points - center
    cross = np.zeros((len(arms), 3, 3))
    cross[:, 0, 1], cross[:, 0, 2], cross[:, 1, 2] = -arms[:, 2], arms[:, 1], -arms[:, 0]
    cross -= np.transpose(cross, (0, 2, 1))
    return np.concatenate([np.broadcast_to(np.eye(3), cross.shape), cross], axis=1)


def grip_turn(
    pose: HandPose,
    names: tuple[str, ...],
    points: np.ndarray,
    center: np.ndarray,
    mass: float,
    stiffness: float,
    linear_stiffness: float,
    jacobians: np.ndarray | None = None,
) -> float:
    """The largest turn (radians) of the object held by the fingers ``names`` of ``pose`` at
    ``points`` under gravity on ``mass`` (kg) along each of :data:`HOLD_DIRECTIONS`, the
    joints springs of ``stiffness`` (N m / rad, revolute) or ``linear_stiffness`` (N / m,
    prismatic), the contacts sticking (module docstring); ``inf`` when the grip has no
    stiffness about some axis.

    Parameters
    ----------
    pose : HandPose
    names : tuple of str, length n
        The touching fingers.
    points : (n, 3) float, metres, object frame
        Their contacts.
    center : (3,) float, metres
        The object's centre of mass, where the load acts and about which the object turns.
    mass : float, kg
    stiffness, linear_stiffness : float
    jacobians : (n, 3, dof) float, optional
        The contacts' Jacobians (:func:`planner.contact_jacobians`), when computed already.
    """
    jac = np.asarray(contact_jacobians(pose, names, points) if jacobians is None else jacobians)
    springs = grip_springs(pose.hand, jac, stiffness, linear_stiffness)
    maps = _wrench_maps(np.asarray(points, dtype=np.float64), np.asarray(center, dtype=np.float64))
    grip = np.einsum("nai,nij,nbj->ab", maps, springs, maps)
    loads = np.zeros((6, len(HOLD_DIRECTIONS)))
    loads[:3] = mass * GRAVITY * HOLD_DIRECTIONS.T
    values = np.linalg.eigvalsh(0.5 * (grip + grip.T))
    if not values[0] > 1e-9 * values[-1]:
        return math.inf
    moved = np.linalg.solve(grip, loads)
    return float(np.linalg.norm(moved[3:], axis=0).max())


def slip_turn(
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    springs: np.ndarray,
    squeeze: np.ndarray,
    mass: float,
    friction: float,
) -> float:
    """The largest turn (radians) of the object under gravity on ``mass`` (kg) along each of
    :data:`HOLD_DIRECTIONS`, held by fingertip springs pressing with the hand's squeeze, the
    contacts slipping where Coulomb's law says so (module docstring): each contact sticks
    (its spring ``springs[i]`` whole) until the force on it leaves the cone of ``friction``;
    then it slides (only its spring along the normal; a friction force of ``friction`` times
    its normal force along the tangential force it had) and lets go when its normal force
    does; solved again until no contact changes (each contact changes at most twice, so at
    most ``2 n + 1`` solves of 6 x 6 per direction). ``inf`` when nothing resists the load
    (a pinch of two contacts, the others slipping, with the load turning the object about
    the pinch's line).

    Parameters
    ----------
    points, normals : (n, 3) float
        The contacts (metres) and their outward unit normals, object frame.
    center : (3,) float, metres
        The object's centre of mass, where the load acts and about which the object turns.
    springs : (n, 3, 3) float, N / m
        Each fingertip's stiffness at its contact (:func:`grip_springs`).
    squeeze : (n, 3) float, newtons
        The squeeze's forces on the object, with zero net force and torque
        (:func:`planner.hands.simulate.balanced_squeeze`).
    mass : float, kg
    friction : float
    """
    maps = _wrench_maps(np.asarray(points, dtype=np.float64), np.asarray(center, dtype=np.float64))
    normal_springs = 1.0 / np.einsum("nk,nkl,nl->n", normals, np.linalg.inv(springs), normals)
    worst = 0.0
    for direction in HOLD_DIRECTIONS:
        load = np.concatenate([mass * GRAVITY * direction, np.zeros(3)])
        turn = _slipping(maps, normals, springs, normal_springs, squeeze, load, friction)
        worst = max(worst, turn)
    return worst


def _slipping(
    maps: np.ndarray,
    normals: np.ndarray,
    springs: np.ndarray,
    normal_springs: np.ndarray,
    squeeze: np.ndarray,
    load: np.ndarray,
    friction: float,
) -> float:
    """:func:`slip_turn` under one ``load`` (6,) (newtons, newton metres about the centre):
    the contacts' states (0 sticking, 1 sliding, 2 let go) from all sticking until none
    changes; a sliding contact's force is ``(-n + friction t) (p + k_n n . d)`` (``p`` its
    squeeze's normal force, ``d`` its displacement, ``t`` its slip's fixed direction)."""
    n = len(maps)
    state, slide = np.zeros(n, dtype=np.int64), np.zeros((n, 3))
    pressing = -np.einsum("nk,nk->n", squeeze, normals)
    for _ in range(2 * n + 1):
        grip, rhs = np.zeros((6, 6)), load.copy()
        for i in np.flatnonzero(state == 0):
            grip += maps[i] @ springs[i] @ maps[i].T
            rhs += maps[i] @ squeeze[i]
        for i in np.flatnonzero(state == 1):
            cone = maps[i] @ (friction * slide[i] - normals[i])
            grip -= np.outer(cone, normal_springs[i] * (maps[i] @ normals[i]))
            rhs += cone * pressing[i]
        moved = np.linalg.lstsq(grip, rhs, rcond=1e-9)[0]
        if not np.linalg.norm(grip @ moved - rhs) <= 1e-6 * np.linalg.norm(rhs):
            return math.inf  # nothing resists some part of the load
        shift = np.einsum("nai,a->ni", maps, moved)  # (n, 3) each contact's displacement
        forces = squeeze - np.einsum("nij,nj->ni", springs, shift)
        normal = -np.einsum("nk,nk->n", forces, normals)
        tangent = forces + normal[:, None] * normals
        sliding_normal = pressing + normal_springs * np.einsum("nk,nk->n", normals, shift)
        before = state.copy()
        state[(state == 1) & (sliding_normal <= 0.0)] = 2
        stuck = state == 0
        state[stuck & (normal <= 0.0)] = 2
        slips = stuck & (normal > 0.0) & (np.linalg.norm(tangent, axis=1) > friction * normal)
        state[slips] = 1
        slide[slips] = tangent[slips] / np.linalg.norm(tangent[slips], axis=1)[:, None]
        if np.array_equal(state, before):
            return float(np.linalg.norm(moved[3:]))
    return float(np.linalg.norm(moved[3:]))


def hand_squeeze(
    hand: Hand,
    points: np.ndarray,
    normals: np.ndarray,
    jacobians: np.ndarray,
    friction: float,
    grip: float,
) -> np.ndarray | None:
    """(n, 3) float, newtons: the forces on the object of ``hand``'s balanced squeeze at the
    contacts ``points`` with outward ``normals`` ((n, 3), object frame) and Jacobians
    (n, 3, dof), each normal part at least ``grip`` newtons before the scaling that keeps the
    torques within 80 % of the motors (:func:`planner.hands.simulate.balanced_squeeze`);
    None when no squeeze balances."""
    effort = np.array([math.inf if j.effort is None else j.effort for j in hand.joints])
    found = balanced_squeeze(points, normals, jacobians, effort, friction, grip)
    return None if found is None else np.asarray(found[0])


def squeeze_mass(
    pose: HandPose,
    names: tuple[str, ...],
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    friction: float,
    torsional_friction: float,
    grip: float,
    jacobians: np.ndarray | None = None,
    squeeze: np.ndarray | None = None,
) -> float | None:
    """The largest mass (kg) held with gravity along each of :data:`HOLD_DIRECTIONS` (the
    smallest over them) by contact forces in Coulomb cones of ``friction`` whose normal parts
    are at most those of the hand's squeeze (:func:`planner.hands.simulate.balanced_squeeze`
    with ``grip`` newtons, within 80 % of the motors: how hard each position-controlled finger
    presses), the torques within the effort limits; 0 when no squeeze balances, None when the
    program failed (never a verdict).

    Parameters
    ----------
    pose : HandPose
    names : tuple of str, length n
    points, normals : (n, 3) float
        The contacts (metres) and their outward unit normals, object frame.
    center : (3,) float, metres
    friction : float
    torsional_friction : float, metres
    grip : float, newtons
    jacobians : (n, 3, dof) float, optional
    squeeze : (n, 3) float, newtons, optional
        The squeeze's forces (:func:`hand_squeeze`), when computed already.
    """
    jac = np.asarray(contact_jacobians(pose, names, points) if jacobians is None else jacobians)
    found = (
        hand_squeeze(pose.hand, points, normals, jac, friction, grip)
        if squeeze is None
        else squeeze
    )
    if found is None:
        return 0.0
    pressing = -np.einsum("nk,nk->n", found, normals)
    return _mass(
        pose, names, points, normals, center, friction, torsional_friction,
        max_force=np.maximum(pressing, 1e-9), jacobians=jac,
    )  # fmt: skip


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
    pose, names, points, normals = _touching(hand, grasp)
    return _mass(pose, names, points, normals, center, friction, torsional_friction)


def _touching(
    hand: Hand, grasp: HandGrasp
) -> tuple[HandPose, tuple[str, ...], np.ndarray, np.ndarray]:
    """The pose of ``hand`` in ``grasp`` touching with its contacts' fingers, those fingers,
    and the contacts' points and outward normals ((n, 3), object frame, metres)."""
    names = tuple(c.finger for c in grasp.contacts)
    points = np.array([c.position for c in grasp.contacts], dtype=np.float64)
    normals = np.array([c.normal for c in grasp.contacts], dtype=np.float64)
    return HandPose(hand, grasp.wrist, dict(grasp.joints), touching=names), names, points, normals


def _mass(
    pose: HandPose,
    names: tuple[str, ...],
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    friction: float,
    torsional_friction: float,
    max_force: float | np.ndarray = _UNBOUNDED,
    jacobians: np.ndarray | None = None,
) -> float | None:
    """:func:`held_mass` of the hand at ``pose`` touching with fingers ``names`` at
    ``points`` (n, 3) metres with outward ``normals`` (n, 3), object frame; each finger's
    normal force at most ``max_force`` (newtons: a scalar or (n,)); ``jacobians`` (n, 3,
    dof) the contacts' when computed already."""
    if jacobians is None:
        jacobians = contact_jacobians(pose, names, points)
    result = payload(
        points,
        normals,
        max_force=max_force,
        directions=HOLD_DIRECTIONS,
        friction=friction,
        torsional_friction=torsional_friction,
        center=center,
        jacobians=jacobians,
        effort=[j.effort for j in pose.hand.joints],
    )
    if result.status != ForceStatus.OPTIMAL:
        return None
    return float(result.mass_kg)


@dataclass(frozen=True)
class GripOptions:
    """What :class:`MotorCheck` asks of a grasp (:class:`planner.SearchTuning`'s ``hold_*``).

    Attributes
    ----------
    mass : float, kg
        The load.
    margin : float
        The motors hold ``margin`` times ``mass`` in every direction.
    friction : float
        The Coulomb coefficient the motors' program allows.
    torsional_friction : float, metres
    max_turn : float, radians
        The largest turn of the object under ``mass`` (:func:`grip_turn`); ``inf``: no limit.
    stiffness : float, N m / rad
    linear_stiffness : float, N / m
    grip : float, newtons
        The squeeze's smallest normal force (:func:`squeeze_mass`); 0: the squeeze not checked.
    max_slip_turn : float, radians
        The largest turn of the object under ``mass`` held by the squeeze, the contacts
        slipping (:func:`slip_turn`); ``inf``, or ``grip`` 0: not checked.
    squeeze_friction : float or None
        The Coulomb coefficient of the squeeze's hold (:func:`squeeze_mass`: the load held
        with the squeeze's normal forces); the squeeze itself is made with ``friction``, as
        the simulator's is. None: ``friction``.
    start_turn : float, radians
        :meth:`MotorCheck.promising`: a start whose own touching contacts' grip turns the
        object by more than this under ``mass`` is passed over (:func:`grip_turn`); ``inf``:
        every start is climbed.
    """

    mass: float
    margin: float
    friction: float
    torsional_friction: float
    max_turn: float = math.inf
    stiffness: float = 5.0
    linear_stiffness: float = 200.0
    grip: float = 0.0
    max_slip_turn: float = math.inf
    start_turn: float = math.inf
    squeeze_friction: float | None = None


def _wrist_pose(hand: Hand, wrist: np.ndarray, q: np.ndarray, names: tuple[str, ...]) -> HandPose:
    """The pose of ``hand`` at ``wrist`` (4, 4), object frame, with the configuration ``q``
    (dof,) radians (metres for a prismatic joint), touching with the fingers ``names``."""
    position = tuple(float(v) for v in wrist[:3, 3])
    joints = {name: float(q[i]) for i, name in enumerate(hand.joint_names)}
    return HandPose(hand, (position, quaternion(wrist[:3, :3])), joints, touching=names)


class MotorCheck:
    """The accept of :func:`planner.synthesis.hand_entry._details`: a held grasp is kept when
    its grip turns the object by at most ``options.max_turn`` under the load and its motors
    hold ``margin`` times the load (kg) in every direction with ``friction`` (module
    docstring); each grasp checked once (by its contacts, wrist and joints)."""

    def __init__(self, hand: Hand, center: np.ndarray, options: GripOptions) -> None:
        self.hand, self.center = hand, np.asarray(center, dtype=np.float64)
        self.options = options
        self.load, self.margin = options.mass, options.margin
        self.mass = options.mass * options.margin
        self.seen: dict[bytes, bool] = {}
        self.tried = self.weak = self.failed = self.loose = self.slack = self.sliding = 0

    def __call__(self, held: HandHeld, grasp: HandGrasp) -> HandGrasp | None:
        return grasp if self._held(held, grasp) else None

    def holds(self, held: HandHeld, points: np.ndarray, normals: np.ndarray) -> bool:
        """Whether the grip and the motors of the search's grasp ``held`` hold the load: its
        fingers at ``points[held.idx]`` with outward ``normals[held.idx]`` ((C, 3) the search's
        candidates, object frame, metres); the gate of the search
        (:attr:`planner.synthesis.hand_search.HandSearch.gate`)."""
        return self._held(held, None, points, normals)

    def promising(
        self,
        wrist: np.ndarray,
        q: np.ndarray,
        rows: np.ndarray,
        points: np.ndarray,
    ) -> bool:
        """Whether a start of the search is worth its moves: the grip of its touching fingers
        (``rows`` (n,) their candidates, -1 where one does not touch, of ``points`` (C, 3)
        metres, object frame) at ``wrist`` (4, 4) with the configuration ``q`` (dof,) turns the
        object by at most ``options.start_turn`` under the load (:func:`grip_turn`). A
        predictor of the gate, not a bound: a start's moves change one finger's contact, and
        with it the grip (the screen of
        :attr:`planner.synthesis.hand_search.HandSearch.screen`)."""
        o = self.options
        if not math.isfinite(o.start_turn):
            return True
        touching = np.flatnonzero(rows >= 0)
        names = tuple(self.hand.finger_names[i] for i in touching)
        at = np.asarray(points[rows[touching]], dtype=np.float64)
        pose = _wrist_pose(self.hand, wrist, q, names)
        turn = grip_turn(pose, names, at, self.center, o.mass, o.stiffness, o.linear_stiffness)
        return turn <= o.start_turn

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
            hand = self.hand
            names = hand.finger_names
            if grasp is not None:
                pose, names, at, out = _touching(hand, grasp)
            else:
                assert points is not None and normals is not None
                pose = _wrist_pose(hand, held.wrist, held.q, names)
                at = np.asarray(points[held.idx], dtype=np.float64)
                out = np.asarray(normals[held.idx], dtype=np.float64)
            self.seen[key] = self._verdict(pose, names, at, out)
            self.tried += 1
        return self.seen[key]

    def _verdict(
        self, pose: HandPose, names: tuple[str, ...], points: np.ndarray, normals: np.ndarray
    ) -> bool:
        """The grip's turn first (a 6 x 6 solve), then the motors' program (six cone
        programs, about 20 ms; most starts fail it), then the squeeze's parts (its squeeze's
        linear programs, the turn with the contacts slipping, six cone programs, about 40 ms);
        the counts of each failure kept for :meth:`notes`."""
        o = self.options
        jac = np.asarray(contact_jacobians(pose, names, points))
        if math.isfinite(o.max_turn):
            turn = grip_turn(
                pose, names, points, self.center, o.mass, o.stiffness, o.linear_stiffness, jac
            )
            if not turn <= o.max_turn:
                self.loose += 1
                return False
        got = _mass(
            pose, names, points, normals, self.center, o.friction, o.torsional_friction,
            jacobians=jac,
        )  # fmt: skip
        self.failed += int(got is None)
        self.weak += int(got is not None and got < self.mass)
        if got is None or got < self.mass:
            return False
        return o.grip <= 0.0 or self._squeezed(pose, names, points, normals, jac)

    def _squeezed(
        self,
        pose: HandPose,
        names: tuple[str, ...],
        points: np.ndarray,
        normals: np.ndarray,
        jac: np.ndarray,
    ) -> bool:
        """The squeeze's parts of :meth:`_verdict`: the turn with the contacts slipping (a
        few 6 x 6 solves), then the squeeze's hold (six cone programs, with
        ``options.squeeze_friction``)."""
        o = self.options
        squeeze = hand_squeeze(self.hand, points, normals, jac, o.friction, o.grip)
        if squeeze is None:  # no squeeze balances: it holds nothing
            self.slack += 1
            return False
        if math.isfinite(o.max_slip_turn):
            springs = grip_springs(self.hand, jac, o.stiffness, o.linear_stiffness)
            turn = slip_turn(points, normals, self.center, springs, squeeze, o.mass, o.friction)
            if not turn <= o.max_slip_turn:
                self.sliding += 1
                return False
        held = squeeze_mass(
            pose, names, points, normals, self.center, self._squeeze_mu(),
            o.torsional_friction, o.grip, jac, squeeze,
        )  # fmt: skip
        if held is None or held < o.mass:
            self.slack += 1
            return False
        return True

    def _squeeze_mu(self) -> float:
        """The Coulomb coefficient of the squeeze's hold."""
        o = self.options
        return o.friction if o.squeeze_friction is None else o.squeeze_friction

    def notes(self, share: float) -> list[str]:
        """What the caller should know: the grasps left out, and why."""
        out = []
        if self.loose:
            out.append(
                f"{self.loose} of the {self.tried} grasps checked were left out: their grip "
                f"turns the object by more than {math.degrees(self.options.max_turn):.2g} "
                f"degrees under {self.load:g} kg (fingers of {self.options.stiffness:g} N m/rad; "
                "SearchTuning.hold_turn, hold_stiffness)"
            )
        if self.slack:
            out.append(
                f"{self.slack} of the {self.tried} grasps checked were left out: the fingers "
                f"pressing only as hard as the hand's squeeze ({self.options.grip:g} N at "
                f"least, within 80 % of the motors) do not hold {self.load:g} kg in every "
                f"direction with friction {self._squeeze_mu():.2g} (SearchTuning.hold_grip, "
                "hold_squeeze_friction)"
            )
        if self.sliding:
            out.append(
                f"{self.sliding} of the {self.tried} grasps checked were left out: held by the "
                f"hand's squeeze, their contacts slipping where the load pushes them out of "
                f"the friction cone, the object turns by more than "
                f"{math.degrees(self.options.max_slip_turn):.2g} degrees under {self.load:g} kg "
                "(SearchTuning.hold_slip_turn)"
            )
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
