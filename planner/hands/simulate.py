"""A physics check that does not trust the planner's own model: a grasp of a hand simulated in
MuJoCo (the optional ``sim`` extra: ``pip install 'grasp-planner[sim]'``).

:func:`simulate_grasp` builds a MuJoCo model of the scene (:mod:`planner.hands.sim_scene`):
the hand fixed at its wrist pose, each joint driven by a position actuator within the model's
effort limits, the object a free body (its convex hull, or a CoACD decomposition when it is
not convex) with the mass of the request and the Coulomb friction of the request. The
touching fingers' targets are offset so that they press: by default with balanced contact
forces inside the friction cones (``squeeze="balanced"``), or each a little further along
its contact normal (``squeeze="normal"``). The grip settles first without gravity; then, from that
settled state, one fresh simulation per direction applies gravity along it. In a direction the
grasp **holds** when, throughout the run, the object's centre of mass stays within
``max_translation`` (2 cm) and its orientation within ``max_rotation`` (10 degrees) of its
pose at grip (DexGraspBench's rule is 5 cm and 15 degrees). The grasp holds when it holds in
every direction.

Frames and units: the object frame (the world of the simulation), metres, kilograms, seconds,
radians; the wrist is the root frame's pose in the object frame, ``(position (3,), quaternion
(4,) w x y z)``. No randomness (CoACD is seeded): the same input gives the same result on the
same machine. mujoco (and coacd) are imported only when a simulation runs.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
import trimesh

from planner._types import BoolArray, FloatArray, readonly
from planner.errors import InputError, MissingDependencyError, SolverError
from planner.geometry.collision import inside_from_nearest
from planner.geometry.contacts import closest_points
from planner.geometry.mesh import MeshInfo, as_mesh_info
from planner.hands.jacobians import contact_jacobians
from planner.hands.kinematics import fingertip_centres, wrist_matrix
from planner.hands.model import Hand
from planner.hands.pose import HandPose
from planner.hands.sim_scene import (
    SIM_INSTALL,
    ConvexPieces,
    Decomposition,
    SceneParams,
    convex_pieces,
    scene_mjcf,
)
from planner.validation import as_rows, positive_float

#: ±x, ±y, ±z: the default gravity directions (object frame)
SIX_DIRECTIONS = ((1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, -1.0, 0.0),
                  (0.0, 0.0, 1.0), (0.0, 0.0, -1.0))  # fmt: skip
#: kg: the object's mass when neither a mass nor a density is given (DexGraspBench's 100 g)
DEFAULT_MASS = 0.1
#: the balanced squeeze's friction cones, as shares of the friction: the narrowest that
#: balances is taken, so the squeeze leans on friction no more than it must
_FRICTION_SHARES = (0.1, 0.25, 0.5, 0.75, 0.9)
#: steps between two looks at the object's pose (the run stops once it has moved too far)
_CHECK_EVERY = 10


@dataclass(frozen=True, eq=False)
class SimulationOptions:
    """How a grasp is simulated (:func:`simulate_grasp`; docs/library/hands.md).

    Attributes
    ----------
    mass : float, kg, optional
        The object's mass. Neither ``mass`` nor ``density``: :data:`DEFAULT_MASS` (0.1 kg).
    density : float, kg / m^3, optional
        The object's mass is ``density`` times its volume (the mesh's, or its hull's when the
        mesh does not enclose one). Not with ``mass``.
    friction : float
        Coulomb coefficient between the hand and the object, 0 (frictionless) .. 10.
    torsional_friction : float, metres
        MuJoCo's torsional coefficient (soft fingers), 0 .. 1; 0 for hard fingers.
    directions : (d, 3) float
        Gravity's directions, object frame, one run each (normalised); default ±x, ±y, ±z.
    gravity : float, m / s^2
    max_translation : float, metres
        The largest motion of the object's centre of mass that still holds (2 cm).
    max_rotation : float, radians
        The largest turn of the object that still holds (10 degrees).
    settle_time : float, s
        How long the grip settles without gravity: in its first half the touching fingers,
        starting at their contacts, squeeze the object held in place (the targets ramp from
        the grasp's configuration to the squeeze), in its second half the object is let go.
    duration : float, s
        How long gravity acts in each direction.
    squeeze : "balanced" or "normal"
        How the touching fingers press. ``"balanced"``: each joint's target is offset from
        the grasp's configuration by ``J^T f / stiffness``, where ``f`` are contact forces with
        zero net force and torque inside the friction cones, each with a normal part of at
        least ``grip`` newtons, the least in total (a linear program over 8-sided cones of
        10, 25, 50, 75 or 90 % of ``friction``: the narrowest that admits such forces, so the
        squeeze leans on friction no more than it must): at the grasp's configuration the
        motors press exactly with ``f``. Where no such forces exist (not force closure
        under 90 % of the friction), the ``"normal"`` squeeze, with a warning.
        ``"normal"``: each touching fingertip's target is ``depth`` past its contact along
        the inward normal (the issue's literal squeeze: equal pushes, balanced only for
        opposed fingers).
    grip : float, newtons
        The smallest normal force of the balanced squeeze (scaled down, with a warning,
        where a joint would need more than 80 % of its effort limit).
    depth : float, metres
        How far past its contact each touching fingertip's target goes (``"normal"``).
    stiffness : float, N m / rad
        The position actuators' gain on revolute joints.
    linear_stiffness : float, N / m
        The gain on prismatic joints.
    timestep : float, s
    decomposition : "auto", "hull" or "coacd"
        The object's collision model (:func:`planner.hands.sim_scene.convex_pieces`).
    """

    mass: float | None = None
    density: float | None = None
    friction: float = 0.5
    torsional_friction: float = 0.0
    directions: Any = SIX_DIRECTIONS
    gravity: float = 9.81
    max_translation: float = 0.02
    max_rotation: float = math.radians(10.0)
    settle_time: float = 0.6
    duration: float = 1.0
    squeeze: Literal["balanced", "normal"] = "balanced"
    grip: float = 2.0
    depth: float = 0.005
    stiffness: float = 5.0
    linear_stiffness: float = 200.0
    timestep: float = 0.002
    decomposition: Decomposition = "auto"

    def __post_init__(self) -> None:
        if self.mass is not None and self.density is not None:
            raise InputError("density", "give the object's mass or its density, not both")
        for name in ("mass", "density"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, positive_float(value, name, 1e-6, 1e5))
        _set_float(self, "friction", 0.0, 10.0, zero=True)
        _set_float(self, "torsional_friction", 0.0, 1.0, zero=True)
        _set_float(self, "gravity", 1e-3, 1e3)
        _set_float(self, "max_translation", 1e-6, 10.0)
        _set_float(self, "max_rotation", 1e-6, math.pi)
        _set_float(self, "settle_time", 1e-3, 60.0)
        _set_float(self, "duration", 1e-3, 60.0)
        if self.squeeze not in ("balanced", "normal"):
            raise InputError("squeeze", f"expected 'balanced' or 'normal'; got {self.squeeze!r}")
        _set_float(self, "grip", 1e-3, 1e3)
        _set_float(self, "depth", 0.0, 0.05, zero=True)
        _set_float(self, "stiffness", 1e-3, 1e6)
        _set_float(self, "linear_stiffness", 1e-3, 1e8)
        _set_float(self, "timestep", 1e-5, 0.01)
        if self.decomposition not in ("auto", "hull", "coacd"):
            raise InputError(
                "decomposition", f"expected 'auto', 'hull' or 'coacd'; got {self.decomposition!r}"
            )
        dirs = as_rows(self.directions, "directions")
        norms = np.linalg.norm(dirs, axis=1)
        if len(dirs) < 1 or len(dirs) > 64 or not np.all(norms > 1e-9):
            raise InputError(
                "directions", f"expected 1..64 non-zero 3-vectors; got {len(dirs)} rows"
            )
        object.__setattr__(self, "directions", readonly(dirs / norms[:, None]))


def _set_float(obj: object, name: str, lo: float, hi: float, zero: bool = False) -> None:
    value = getattr(obj, name)
    if isinstance(value, bool):
        raise InputError(name, f"expected a number; got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(name, f"expected a number; got {value!r}") from exc
    if not (math.isfinite(out) and ((zero and out == 0.0) or lo <= out <= hi)):
        allowed = f"0 or [{lo:g}, {hi:g}]" if zero and lo > 0 else f"[{lo:g}, {hi:g}]"
        raise InputError(name, f"expected a finite number in {allowed}; got {value!r}")
    object.__setattr__(obj, name, out)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """What :func:`simulate_grasp` found.

    Attributes
    ----------
    holds : bool
        The grasp holds in every direction.
    directions : (d, 3) float
        Gravity's directions, unit, object frame.
    held : (d,) bool
        Per direction: the object stayed within both thresholds throughout the run.
    translation : (d,) float, metres
        Per direction: the largest distance of the centre of mass from its place at grip seen
        during the run (a run stops once a threshold is passed, so a failure's number is where
        it stopped, at least the threshold).
    rotation : (d,) float, radians
        Per direction: the largest turn of the object from its orientation at grip, likewise.
    settle_translation : float, metres
        How far the centre of mass moved while the grip settled (from where the planner put
        the object).
    settle_rotation : float, radians
    in_contact : tuple of str
        The hand's links touching the object at grip (after settling).
    mass : float, kg
        The object's mass simulated.
    collision_model : "hull" or "coacd"
        The object's collision model; ``pieces`` convex pieces.
    pieces : int
    squeeze : "balanced" or "normal"
        The squeeze simulated (a balanced one falls back to ``"normal"`` where none exists).
    pressing : dict str -> float
        Per touching finger: the normal force commanded (newtons, ``"balanced"``) or how far
        past its contact its target went (metres, ``"normal"``; less than ``depth`` where a
        joint limit stopped it).
    warnings : tuple of str
    """

    holds: bool
    directions: FloatArray
    held: BoolArray
    translation: FloatArray
    rotation: FloatArray
    settle_translation: float
    settle_rotation: float
    in_contact: tuple[str, ...]
    mass: float
    collision_model: str
    pieces: int
    squeeze: str = "balanced"
    pressing: Mapping[str, float] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    @property
    def success_rate(self) -> float:
        """The share of directions in which the grasp holds, 0..1."""
        return float(np.mean(self.held))


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as exc:
        raise MissingDependencyError(
            "mujoco", f"simulate_grasp needs MuJoCo: {SIM_INSTALL}"
        ) from exc
    return mujoco


def _mass_properties(
    mesh: trimesh.Trimesh, info: MeshInfo, options: SimulationOptions
) -> tuple[float, FloatArray, FloatArray, list[str]]:
    """The object's mass (kg), centre of mass (3,) and inertia (3, 3) about it, uniform
    density, from the mesh when it encloses a volume, else from its convex hull."""
    notes = []
    solid = mesh if info.volume is not None and info.volume > 0 else mesh.convex_hull
    if solid is not mesh:
        notes.append("the mesh encloses no volume: mass properties from its convex hull")
    volume = float(solid.volume)
    if options.density is not None:
        mass = options.density * volume
    else:
        mass = options.mass if options.mass is not None else DEFAULT_MASS
    unit = solid.moment_inertia / volume  # trimesh: density 1, about the centre of mass
    return mass, np.asarray(solid.center_mass, dtype=float), unit * mass, notes


def _normals(
    pose: HandPose, mesh: trimesh.Trimesh, touching: Sequence[str]
) -> tuple[FloatArray, list[str]]:
    """(n, 3) each touching fingertip's contact normal (outward, object frame: from the
    nearest surface point to the tip's centre; the nearest face's normal where the centre is
    on the surface or inside the object) and notes on tips away from the surface."""
    hand, notes, normals = pose.hand, [], []
    for name in touching:
        centre = fingertip_centres(hand, name, pose.q, pose.wrist)[0]
        point, distance, face = closest_points(mesh, centre[None, :])
        inside = bool(inside_from_nearest(mesh, centre[None, :], point, face)[0])
        radius = hand.finger(name).tip.radius
        gap = -float(distance[0]) - radius if inside else float(distance[0]) - radius
        if abs(gap) > max(1e-3, 0.1 * radius):
            notes.append(f"finger {name!r}'s fingertip is {gap * 1e3:.1f} mm from the surface")
        normal = centre - point[0]
        length = float(np.linalg.norm(normal))
        if inside or length < 1e-9:
            normal, length = np.asarray(mesh.face_normals[face[0]], dtype=float), 1.0
        normals.append(normal / length)
    return np.reshape(normals, (-1, 3)), notes


def _moved(
    pose: HandPose, touching: Sequence[str], normals: FloatArray, distance: float
) -> tuple[FloatArray, dict[str, float]]:
    """(dof,) the configuration with each touching fingertip moved ``distance`` (metres)
    against its outward normal (into the object when positive): damped least squares on the
    tip's Jacobian from the given configuration, within the limits; and how far each got."""
    hand, q, got = pose.hand, np.array(pose.q), {}
    for name, normal in zip(touching, normals, strict=True):
        centre = fingertip_centres(hand, name, q, pose.wrist)[0]
        goal = centre - distance * normal
        columns = np.array([hand.joint_index(j) for j in hand.finger(name).joints])
        for _ in range(30):
            at = fingertip_centres(hand, name, q, pose.wrist)[0]
            error = goal - at
            if float(np.linalg.norm(error)) < 1e-7:
                break
            here = HandPose(hand, pose.wrist, dict(zip(hand.joint_names, q, strict=True)))
            jac = contact_jacobians(here, [name], at[None, :])[0][:, columns]
            step = jac.T @ np.linalg.solve(jac @ jac.T + 1e-6 * np.eye(3), error)
            q[columns] = np.clip(q[columns] + step, hand.lower[columns], hand.upper[columns])
        at = fingertip_centres(hand, name, q, pose.wrist)[0]
        got[name] = float(np.dot(centre - at, normal))
    return q, got


def _turn(q0: FloatArray, q1: FloatArray) -> float:
    """The angle (radians) between two unit quaternions (w x y z)."""
    return float(2.0 * math.acos(min(1.0, abs(float(np.dot(q0, q1))))))


@dataclass
class _Sim:
    """A compiled scene and the indices the runs read (internal)."""

    mj: Any
    model: Any
    data: Any
    body: int  # the object's body
    steps_check: int


def _build(pose: HandPose, pieces: ConvexPieces, params: SceneParams, q_start: FloatArray) -> _Sim:
    mj = _mujoco()
    xml = scene_mjcf(pose.hand, wrist_matrix(pose.wrist), pieces, params)
    try:
        model = mj.MjModel.from_xml_string(xml)
    except ValueError as exc:  # MuJoCo's compiler refuses the scene (a degenerate hull)
        raise SolverError(f"MuJoCo could not compile the grasp's scene: {exc}") from exc
    data = mj.MjData(model)
    for j in range(pose.hand.dof):
        data.qpos[model.jnt_qposadr[mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, f"J{j}")]] = (
            q_start[j]
        )
    data.ctrl[:] = q_start
    mj.mj_forward(model, data)
    body = mj.mj_name2id(model, mj.mjtObj.mjOBJ_BODY, "object")
    return _Sim(mj, model, data, body, _CHECK_EVERY)


def _settle(sim: _Sim, q_start: FloatArray, q_goal: FloatArray, options: SimulationOptions) -> None:
    """Squeeze the object held in place, then let it go, without gravity: over the first half
    of the settling time the object is welded to the world and the actuators' targets ramp
    from the grasp's configuration to the squeeze (in that half's first 60 %); over the
    second half the weld is off and the object finds its place in the grip. (Fingers that
    start a few millimetres off and close touch down unevenly and slide: the grip is then
    not the planned one, and the planned demo grasps slipped out of it.)"""
    steps = max(2, round(options.settle_time / options.timestep))
    close = steps // 2
    ramp = max(1, round(0.6 * close))
    for k in range(close):
        s = min(1.0, (k + 1) / ramp)
        sim.data.ctrl[:] = q_start + s * (q_goal - q_start)
        sim.mj.mj_step(sim.model, sim.data)
    sim.data.ctrl[:] = q_goal
    sim.data.eq_active[:] = 0
    sim.mj.mj_step(sim.model, sim.data, nstep=steps - close)


def _run(sim: _Sim, direction: FloatArray, options: SimulationOptions) -> tuple[float, float]:
    """One direction from the settled state (a copy of it): the largest translation (m) and
    rotation (rad) of the object seen, stopping once a threshold is passed."""
    data = copy.copy(sim.data)
    sim.model.opt.gravity[:] = options.gravity * direction
    c0 = np.array(data.xipos[sim.body])
    q0 = np.array(data.xquat[sim.body])
    steps = max(1, round(options.duration / options.timestep))
    moved = turned = 0.0
    done = 0
    while done < steps:
        n = min(sim.steps_check, steps - done)
        sim.mj.mj_step(sim.model, data, nstep=n)
        done += n
        if _diverged(sim, data):  # never a reset or a NaN that looks like a verdict
            sim.model.opt.gravity[:] = 0.0
            raise SolverError(f"the simulation diverged with gravity along {direction.tolist()}")
        moved = max(moved, float(np.linalg.norm(data.xipos[sim.body] - c0)))
        turned = max(turned, _turn(q0, np.array(data.xquat[sim.body])))
        if moved >= options.max_translation or turned >= options.max_rotation:
            break
    sim.model.opt.gravity[:] = 0.0
    return moved, turned


def _contacts(sim: _Sim, hand: Hand) -> tuple[str, ...]:
    """The hand's links touching the object now (names, in the hand's link order)."""
    model, data, mj = sim.model, sim.data, sim.mj
    links = set()
    for c in data.contact[: data.ncon]:
        for geom in (int(c.geom1), int(c.geom2)):
            name = mj.mj_id2name(model, mj.mjtObj.mjOBJ_GEOM, geom) or ""
            if name.startswith("L"):
                links.add(int(name[1:].split("_")[0]))
    return tuple(hand.links[i].name for i in sorted(links))


def _checked(
    mesh: MeshInfo | trimesh.Trimesh,
    hand: Hand,
    wrist: Any,
    joints: Any,
    touching: Any,
    options: Any,
    pieces: Any,
) -> tuple[MeshInfo, HandPose, tuple[str, ...], SimulationOptions]:
    if not isinstance(mesh, MeshInfo | trimesh.Trimesh):
        raise InputError(
            "mesh", f"expected a MeshInfo or trimesh.Trimesh; got {type(mesh).__name__}"
        )
    if not isinstance(hand, Hand):
        raise InputError("hand", f"expected a planner.Hand; got {type(hand).__name__}")
    if isinstance(touching, str) or not isinstance(touching, Sequence):
        raise InputError("touching", f"expected a sequence of finger names; got {touching!r}")
    names = tuple(hand.finger(str(n)).name for n in touching)
    if len(set(names)) != len(names):
        raise InputError("touching", f"a finger is named twice: {list(names)}")
    if joints is None or not isinstance(joints, Mapping):
        raise InputError("joints", "expected a mapping of joint names to values (radians)")
    pose = HandPose(hand, wrist, joints, touching=names)
    if options is None:
        options = SimulationOptions()
    if not isinstance(options, SimulationOptions):
        raise InputError("options", f"expected a SimulationOptions; got {type(options).__name__}")
    if pieces is not None and not isinstance(pieces, ConvexPieces):
        raise InputError("pieces", f"expected a ConvexPieces; got {type(pieces).__name__}")
    return as_mesh_info(mesh), pose, names, options


def simulate_grasp(
    mesh: MeshInfo | trimesh.Trimesh,
    hand: Hand,
    wrist: tuple[Sequence[float], Sequence[float]],
    joints: Mapping[str, float],
    touching: Sequence[str],
    options: SimulationOptions | None = None,
    *,
    pieces: ConvexPieces | None = None,
) -> SimulationResult:
    """Simulate a grasp in MuJoCo: does it hold the object under gravity in six directions?
    (module docstring; docs/library/hands.md, "Simulated grasps").

    Parameters
    ----------
    mesh : MeshInfo or trimesh.Trimesh
        The object, metres, object frame (a Trimesh is cleaned first).
    hand : Hand
        The model (:func:`planner.load_hand`, :func:`planner.demo_hand`).
    wrist : (position (3,), quaternion (4,) w x y z)
        The hand's root frame in the object frame, metres; fixed during the simulation.
    joints : mapping str -> float
        The whole configuration by joint name, radians (metres for a prismatic joint); a joint
        not given is at :meth:`Hand.neutral`. Each within its limits.
    touching : sequence of str
        The fingers whose tips hold the object: their targets squeeze; the other fingers hold
        their joints.
    options : SimulationOptions, optional
    pieces : ConvexPieces, optional
        The object's collision model, when computed once for many grasps
        (:func:`planner.hands.sim_scene.convex_pieces`); otherwise made here from
        ``options.decomposition``.

    Returns
    -------
    SimulationResult

    Raises
    ------
    InputError
        A bad argument, naming its field.
    MissingDependencyError
        MuJoCo (or, for ``decomposition="coacd"``, CoACD) is not installed.
    SolverError
        MuJoCo could not compile the scene or the simulation diverged.
    """
    info, pose, names, opts = _checked(mesh, hand, wrist, joints, touching, options, pieces)
    _mujoco()  # before any work: the typed error when the extra is missing
    obj = info.mesh
    if pieces is None:
        pieces = convex_pieces(obj, opts.decomposition)
    mass, center, inertia, notes = _mass_properties(obj, info, opts)
    params = SceneParams(
        mass, center, inertia, opts.friction, opts.torsional_friction, opts.stiffness,
        opts.linear_stiffness, opts.timestep,
    )  # fmt: skip
    normals, target_notes = _normals(pose, obj, names)
    q_start = np.array(pose.q)
    mode, q_goal, pressing, notes_goal = _goal(pose, names, normals, opts)
    target_notes += notes_goal
    sim = _build(pose, pieces, params, q_start)
    c_start = np.array(sim.data.xipos[sim.body])
    quat_start = np.array(sim.data.xquat[sim.body])
    _settle(sim, q_start, q_goal, opts)
    _finite(sim)
    settle_move = float(np.linalg.norm(sim.data.xipos[sim.body] - c_start))
    settle_turn = _turn(quat_start, np.array(sim.data.xquat[sim.body]))
    in_contact = _contacts(sim, hand)
    runs = [_run(sim, d, opts) for d in opts.directions]
    moved = np.array([r[0] for r in runs])
    turned = np.array([r[1] for r in runs])
    held = (moved < opts.max_translation) & (turned < opts.max_rotation)
    return SimulationResult(
        holds=bool(held.all()),
        directions=readonly(opts.directions),
        held=_frozen_mask(held),
        translation=readonly(moved),
        rotation=readonly(turned),
        settle_translation=settle_move,
        settle_rotation=settle_turn,
        in_contact=in_contact,
        mass=float(mass),
        collision_model=pieces.method,
        pieces=len(pieces.vertices),
        squeeze=mode,
        pressing=MappingProxyType(dict(pressing)),
        warnings=tuple(pieces.warnings) + tuple(notes) + tuple(target_notes),
    )


def _frozen_mask(mask: Any) -> BoolArray:
    out = np.array(mask, dtype=bool)
    out.setflags(write=False)
    return out


def _diverged(sim: _Sim, data: Any) -> bool:
    """MuJoCo met a non-finite or huge acceleration, position or velocity (it then resets the
    state by itself and warns: counted in ``data.warning``), or the state is not finite."""
    bad = (sim.mj.mjtWarning.mjWARN_BADQACC, sim.mj.mjtWarning.mjWARN_BADQPOS,
           sim.mj.mjtWarning.mjWARN_BADQVEL)  # fmt: skip
    if any(int(data.warning[int(w)].number) > 0 for w in bad):
        return True
    return not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel)))


def _finite(sim: _Sim) -> None:
    if _diverged(sim, sim.data):
        raise SolverError("the simulation diverged while the grip settled (non-finite state)")


def _cone_edges(normal: FloatArray, mu: float, m: int = 8) -> FloatArray:
    """(m, 3) edges ``-n + mu t_k`` of the friction cone about the inward normal ``-n``
    (each with normal part 1)."""
    a = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(normal, a)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(normal, t1)
    k = np.arange(m) * (2.0 * math.pi / m)
    return np.asarray(-normal + mu * (np.cos(k)[:, None] * t1 + np.sin(k)[:, None] * t2))


def balanced_forces(
    points: FloatArray, normals: FloatArray, friction: float, minimum: float
) -> FloatArray | None:
    """(n, 3) contact forces on the object (newtons, object frame) with zero net force and
    torque, each inside the 8-sided friction cone of ``friction`` about its inward normal with
    a normal part of at least ``minimum``, the least in total normal force (a linear program);
    None when there are none.

    Parameters
    ----------
    points : (n, 3) float, metres, object frame
    normals : (n, 3) float, unit outward normals
    friction : float
    minimum : float, newtons
    """
    from scipy.optimize import linprog

    n, m = len(points), 8
    edges = np.stack([_cone_edges(nrm, friction, m) for nrm in normals])  # (n, m, 3)
    arms = points - points.mean(axis=0)
    torques = np.cross(arms[:, None, :], edges)
    g = np.concatenate([edges, torques], axis=2).reshape(n * m, 6).T
    pick = np.kron(np.eye(n), np.ones((1, m)))  # each contact's normal force
    res = linprog(
        np.ones(n * m), A_ub=-pick, b_ub=-minimum * np.ones(n), A_eq=g, b_eq=np.zeros(6),
        bounds=(0, None), method="highs",
    )  # fmt: skip
    if res.status != 0:
        return None
    return np.asarray(np.einsum("nm,nmk->nk", np.reshape(res.x, (n, m)), edges))


def balanced_squeeze(
    points: FloatArray,
    normals: FloatArray,
    jacobians: FloatArray,
    effort: FloatArray,
    friction: float,
    grip: float,
) -> tuple[FloatArray, float] | None:
    """The balanced squeeze (``SimulationOptions.squeeze="balanced"``): :func:`balanced_forces`
    in the narrowest cone share of :data:`_FRICTION_SHARES` times ``friction`` that admits
    them (forces as near the normals as balance allows, which holds better in MuJoCo than
    forces on the cones' rims, even where the motors then give less of them), each normal part
    at least ``grip`` newtons, then scaled so that every joint torque ``J^T f`` stays within 80 %
    of its effort limit: the forces (n, 3) newtons on the object, object frame, and the scale
    (<= 1); None when no share balances.

    Parameters
    ----------
    points : (n, 3) float, metres, object frame
    normals : (n, 3) float, unit outward normals
    jacobians : (n, 3, dof) float
        The contact Jacobians (:func:`planner.contact_jacobians`).
    effort : (dof,) float, N m or N
        The joints' effort limits (``inf``: none).
    friction : float
    grip : float, newtons
    """
    found = _squeeze(points, normals, jacobians, effort, friction, grip)
    if found is None:
        return None
    forces, _, scale = found
    return np.asarray(scale * forces), scale


def _squeeze(
    points: FloatArray,
    normals: FloatArray,
    jacobians: FloatArray,
    effort: FloatArray,
    friction: float,
    grip: float,
) -> tuple[FloatArray, FloatArray, float] | None:
    """:func:`balanced_squeeze` before its scaling: the forces (n, 3), their joint torques
    ``J^T f`` (dof,) and the scale (<= 1); None when no share balances."""
    for share in _FRICTION_SHARES:
        forces = balanced_forces(points, normals, share * friction, grip)
        if forces is None:
            continue
        tau = np.einsum("nkd,nk->d", jacobians, forces)
        worst = float(np.max(np.abs(tau) / effort))
        scale = min(1.0, 0.8 / worst) if worst > 0 else 1.0
        return forces, tau, scale
    return None


def _balanced(
    pose: HandPose, names: tuple[str, ...], normals: FloatArray, opts: SimulationOptions
) -> tuple[FloatArray, FloatArray, float] | None:
    """The balanced squeeze (:func:`balanced_squeeze`) at the fingertips of ``pose``: its
    joint torques ``J^T f`` (dof,) unscaled, each finger's normal force (n,) newtons unscaled,
    and the scale (<= 1) that keeps every torque within 80 % of its effort limit; None when no
    share balances."""
    hand = pose.hand
    radii = np.array([hand.finger(n).tip.radius for n in names])
    centres = np.array([fingertip_centres(hand, n, pose.q, pose.wrist)[0] for n in names])
    points = centres - radii[:, None] * normals
    jacobians = contact_jacobians(pose, names, points)
    effort = np.array([np.inf if j.effort is None else j.effort for j in hand.joints])
    found = _squeeze(points, normals, jacobians, effort, opts.friction, opts.grip)
    if found is None:
        return None
    forces, tau, scale = found
    return tau, -np.einsum("nk,nk->n", forces, normals), scale


def _goal(
    pose: HandPose, names: tuple[str, ...], normals: FloatArray, opts: SimulationOptions
) -> tuple[str, FloatArray, dict[str, float], list[str]]:
    """The squeeze (``SimulationOptions.squeeze``): its mode, (dof,) the actuators' targets,
    what each touching finger is commanded, notes."""
    hand, notes = pose.hand, []
    if opts.squeeze == "balanced" and names:
        found = _balanced(pose, names, normals, opts)
        if found is not None:
            tau, normal_forces, scale = found
            if scale < 1.0:
                notes.append(
                    f"the balanced squeeze scaled by {scale:.2f} to stay within 80 % of the "
                    "joints' effort limits"
                )
            gains = np.array(
                [opts.stiffness if j.kind == "revolute" else opts.linear_stiffness
                 for j in hand.joints]
            )  # fmt: skip
            q = np.clip(np.array(pose.q) + scale * tau / gains, hand.lower, hand.upper)
            pressing = {n: float(scale * f) for n, f in zip(names, normal_forces, strict=True)}
            return "balanced", q, pressing, notes
        notes.append(
            "no balanced squeeze within the friction cones (not force closure at 90 % of the "
            "friction): the fingers squeeze along their normals"
        )
    q, depth = _moved(pose, names, normals, opts.depth)
    notes += [
        f"finger {n!r} closes only {d * 1e3:.2f} mm past its contact (its joint limits)"
        for n, d in depth.items()
        if d < 0.5 * opts.depth
    ]
    return "normal", q, depth, notes
