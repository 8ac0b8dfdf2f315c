"""simulate_grasp (issue 25, item 3): a grasp checked in MuJoCo, not by the planner's own model.

Known answers a person can check: a box pinched by two antipodal fingertips holds with
friction in every direction and, frictionless, only along the pinch; a grasp the planner finds
on the demo holds in most directions while one finger alone, or fingers opened, drop the
object. Plus the scene itself (MuJoCo moves the hand as our kinematics does), a rigid motion of
everything, determinism, the missing extra and the bad-input catalogue. Nothing here depends
on the machine's speed: simulated time is counted in steps."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import trimesh

from planner import (
    DEMO_HAND_FINGERS,
    DEMO_HAND_FREE,
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    ConvexPieces,
    Finger,
    Fingertip,
    Hand,
    HandPose,
    InputError,
    Joint,
    Link,
    MissingDependencyError,
    Plane,
    Shape,
    SimulationOptions,
    SolverError,
    convex_pieces,
    demo_hand,
    fingertip_centres,
    plan,
    simulate_grasp,
    torus1225,
)
from planner.hands import sim_scene, simulate
from planner.hands.kinematics import wrist_matrix

mujoco = pytest.importorskip("mujoco")

TIP = 0.01  # the gripper's fingertip radius, metres
BOX = 0.04  # the box's side, metres
IDENTITY = ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
PINCH = {"left": 0.02, "right": 0.02}  # the tips on the box's faces x = -+0.02


def _t(p: tuple[float, float, float]) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = p
    return m


def gripper(effort: float = 5.0) -> Hand:
    """Two fingertips on prismatic joints along x, facing each other 10 cm apart at q = 0;
    at q = 0.02 each tip touches a 4 cm box centred at the origin."""
    joints = (
        Joint("left", "prismatic", -1, _t((-0.05, 0, 0)), (1, 0, 0), -0.05, 0.05, effort),
        Joint("right", "prismatic", -1, _t((0.05, 0, 0)), (-1, 0, 0), -0.05, 0.05, effort),
    )
    links = (
        Link("base", -1, np.eye(4), (Shape("box", (0.01, 0.03, 0.01), _t((0, 0, 0.06))),)),
        Link("left_tip", 0, np.eye(4), (Shape("sphere", (TIP,)),), parent="base"),
        Link("right_tip", 1, np.eye(4), (Shape("sphere", (TIP,)),), parent="base"),
    )
    fingers = (
        Finger("left", ("left",), Fingertip("left_tip", (0.0, 0.0, 0.0), TIP)),
        Finger("right", ("right",), Fingertip("right_tip", (0.0, 0.0, 0.0), TIP)),
    )
    return Hand("gripper", "", joints, links, fingers, "base")


def _box() -> trimesh.Trimesh:
    return trimesh.creation.box((BOX, BOX, BOX))


def torus_sectors(mesh: trimesh.Trimesh, n: int = 16) -> ConvexPieces:
    """The torus (axis z) as n overlapping angular sectors, each convex enough: a stand-in
    for CoACD (seconds on the torus), which a test of its own covers on a smaller object."""
    v = np.asarray(mesh.vertices)
    angle = np.arctan2(v[:, 1], v[:, 0])
    width = 2 * np.pi / n
    pieces = []
    for k in range(n):
        lo = -np.pi + k * width
        pick = ((angle - lo) % (2 * np.pi) <= width + 1e-3) | ((lo - angle) % (2 * np.pi) < 0.2)
        pieces.append(v[pick])
    return ConvexPieces(tuple(pieces), "coacd")


# ----------------------------------------------------------------------------- known answers


def test_a_box_pinched_by_two_fingertips_holds_with_friction_and_not_without() -> None:
    """Friction 0.5: the grip holds the 100 g box in all six directions. Frictionless:
    only along the pinch (+-x), where a fingertip carries the weight; across it the box
    falls (it passes 2 cm)."""
    hand = gripper()
    rough = simulate_grasp(_box(), hand, IDENTITY, PINCH, ("left", "right"))
    assert rough.holds and rough.held.all(), rough
    assert rough.collision_model == "hull" and rough.pieces == 1
    assert rough.squeeze == "balanced" and set(rough.in_contact) == {"left_tip", "right_tip"}
    assert np.all(rough.translation < 0.01) and np.all(rough.rotation < np.radians(2))
    assert rough.mass == pytest.approx(simulate.DEFAULT_MASS)
    for array in (rough.held, rough.translation, rough.rotation, rough.directions):
        assert not array.flags.writeable
    smooth = simulate_grasp(
        _box(), hand, IDENTITY, PINCH, ("left", "right"), SimulationOptions(friction=0.0)
    )
    assert not smooth.holds
    assert smooth.held.tolist() == [True, True, False, False, False, False]
    assert np.all(smooth.translation[2:] >= 0.02)
    assert smooth.success_rate == pytest.approx(2 / 6)


def test_the_normal_squeeze_holds_the_pinched_box_too() -> None:
    """The issue's literal squeeze (each target past its contact along the normal) on opposed
    fingers is balanced: 2 cm at 200 N/m presses with about 4 N, and holds the box; the
    default 5 mm (about 1 N each, friction 0.5: just the box's weight) does not."""
    deep = SimulationOptions(squeeze="normal", depth=0.02)
    r = simulate_grasp(_box(), gripper(), IDENTITY, PINCH, ("left", "right"), deep)
    assert r.squeeze == "normal" and r.holds
    assert r.pressing == pytest.approx({"left": 0.02, "right": 0.02}, abs=1e-6)
    shallow = SimulationOptions(squeeze="normal")
    r = simulate_grasp(_box(), gripper(), IDENTITY, PINCH, ("left", "right"), shallow)
    assert not r.holds and r.held[:2].all()


def test_one_fingertip_or_open_fingers_drop_the_box() -> None:
    """One finger touching (the other drawn back 7 cm) cannot balance (the normal squeeze,
    with a warning) and pushes the box away; fingers 3 cm off the box never touch it: it
    falls in every direction."""
    hand = gripper()
    one = simulate_grasp(_box(), hand, IDENTITY, {"left": 0.02, "right": -0.05}, ("left",))
    assert one.squeeze == "normal" and any("no balanced squeeze" in w for w in one.warnings)
    assert not one.held.any()
    opened = {"left": -0.01, "right": -0.01}
    off = simulate_grasp(_box(), hand, IDENTITY, opened, ("left", "right"))
    assert not off.held.any() and off.in_contact == ()
    assert any("30.0 mm from the surface" in w for w in off.warnings)


def test_the_scene_moves_the_hand_as_our_kinematics_does() -> None:
    """The MJCF scene of the demo hand at the demo wrist: every fingertip sphere's centre in
    MuJoCo's kinematics is where forward kinematics puts it (to 1e-9 m)."""
    hand = demo_hand()
    pose = HandPose(hand, DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
    mesh = trimesh.creation.box((0.02, 0.02, 0.02))
    params = sim_scene.SceneParams(0.1, np.zeros(3), np.eye(3) * 1e-5, 0.5, 0.0, 5.0, 200.0, 0.002)
    xml = sim_scene.scene_mjcf(hand, wrist_matrix(pose.wrist), convex_pieces(mesh), params)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    for j, value in enumerate(pose.q):
        data.qpos[model.jnt_qposadr[model.joint(f"J{j}").id]] = value
    mujoco.mj_kinematics(model, data)
    for name in hand.finger_names:
        tip = hand.finger(name).tip
        link = hand.link_index(tip.link)
        spheres = [
            g
            for g in range(model.ngeom)
            if model.geom(g).name.startswith(f"L{link}_")
            and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
        ]
        assert len(spheres) == 1
        ours = fingertip_centres(hand, name, pose.q, pose.wrist)[0]
        assert np.allclose(data.geom_xpos[spheres[0]], ours, atol=1e-9)


# ------------------------------------------------------------------------------- the demo


@pytest.fixture(scope="module")
def demo():  # type: ignore[no-untyped-def]
    hand = demo_hand()
    mesh = torus1225()
    pose = HandPose(hand, DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
    table = Plane((0.0, 0.0, -0.02), (0.0, 0.0, 1.0))
    grasps = plan(  # linearised: the plan of bench/simulate.py and docs/library/hands.md
        mesh, hand=pose, finger=DEMO_HAND_FREE, obstacles=[table], top_k=5,
        friction_model="linearized",
    ).grasps  # fmt: skip
    return hand, mesh, grasps, torus_sectors(mesh)


def test_a_grasp_the_planner_finds_on_the_demo_holds_in_most_directions(demo) -> None:  # type: ignore[no-untyped-def]
    """The hand closed on the plan's top five thumb locations (the placed joints merged with
    the thumb's): the best of them in simulation holds in at least four of the six
    directions; the three placed fingers alone (the thumb straight, not touching) in fewer."""
    hand, mesh, grasps, pieces = demo
    touching = (*DEMO_HAND_FINGERS, DEMO_HAND_FREE)
    counts = []
    for g in grasps:
        joints = {**DEMO_HAND_JOINTS, **g.joints}
        r = simulate_grasp(mesh, hand, DEMO_HAND_WRIST, joints, touching, pieces=pieces)
        counts.append(int(r.held.sum()))
    best = max(counts)
    assert best >= 4, counts
    three = simulate_grasp(
        mesh, hand, DEMO_HAND_WRIST, DEMO_HAND_JOINTS, DEMO_HAND_FINGERS, pieces=pieces
    )
    assert int(three.held.sum()) < best


def test_the_same_grasp_gives_the_same_result(demo) -> None:  # type: ignore[no-untyped-def]
    hand, mesh, grasps, pieces = demo
    joints = {**DEMO_HAND_JOINTS, **grasps[0].joints}
    touching = (*DEMO_HAND_FINGERS, DEMO_HAND_FREE)
    a = simulate_grasp(mesh, hand, DEMO_HAND_WRIST, joints, touching, pieces=pieces)
    b = simulate_grasp(mesh, hand, DEMO_HAND_WRIST, joints, touching, pieces=pieces)
    assert a.held.tolist() == b.held.tolist()
    assert a.translation.tolist() == b.translation.tolist()
    assert a.rotation.tolist() == b.rotation.tolist()


# ------------------------------------------------------------------------------ invariance


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _quat(rot: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in sim_scene._quat(rot))


@pytest.mark.parametrize("friction", [0.5, 0.0])
def test_a_rigid_motion_of_object_wrist_and_gravity_keeps_the_verdicts(friction: float) -> None:
    """The box, the gripper's wrist and the six directions moved by one seeded rigid motion:
    the same verdict per direction and, with friction, the displacements within a
    millimetre."""
    rng = np.random.default_rng(7)
    rot = _rotation(rng.normal(size=3), float(rng.uniform(0.3, 2.5)))
    shift = rng.uniform(-0.2, 0.2, size=3)
    moved = _box()
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot, shift
    moved.apply_transform(m)
    options = SimulationOptions(friction=friction)
    turned = SimulationOptions(friction=friction, directions=options.directions @ rot.T)
    hand = gripper()
    a = simulate_grasp(_box(), hand, IDENTITY, PINCH, ("left", "right"), options)
    b = simulate_grasp(moved, hand, (shift, _quat(rot)), PINCH, ("left", "right"), turned)
    assert a.held.tolist() == b.held.tolist()
    if friction == 0.0:
        return  # frictionless, the box may drift sideways between the tips (neutrally stable)
    held = a.held
    assert np.allclose(a.translation[held], b.translation[held], atol=1e-3)
    assert np.allclose(a.rotation[held], b.rotation[held], atol=np.radians(1))


def test_a_rigid_motion_of_the_demo_keeps_what_holds_with_margin(demo) -> None:  # type: ignore[no-untyped-def]
    """The torus (and its pieces), the demo hand's wrist and the six directions moved by one
    seeded rigid motion, on the plan's top five: every direction that held with margin
    (under 5 mm and 5 degrees) still holds, and at least 90 % of the 30 verdicts agree. (A
    direction on the edge of slipping may flip: the floating-point differs in another frame;
    measured, 29 of 30 agree, the flip a direction that had slid 20 mm.)"""
    hand, mesh, grasps, pieces = demo
    rng = np.random.default_rng(7)
    rot = _rotation(rng.normal(size=3), float(rng.uniform(0.3, 2.5)))
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot, rng.uniform(-0.2, 0.2, size=3)
    moved = mesh.copy()
    moved.apply_transform(m)
    moved_pieces = ConvexPieces(tuple(v @ rot.T + m[:3, 3] for v in pieces.vertices), "coacd")
    w = m @ wrist_matrix(DEMO_HAND_WRIST)
    wrist = (w[:3, 3], _quat(w[:3, :3]))
    options = SimulationOptions()
    turned = SimulationOptions(directions=options.directions @ rot.T)
    touching = (*DEMO_HAND_FINGERS, DEMO_HAND_FREE)
    agree = 0
    for g in grasps:
        joints = {**DEMO_HAND_JOINTS, **g.joints}
        a = simulate_grasp(mesh, hand, DEMO_HAND_WRIST, joints, touching, options, pieces=pieces)
        b = simulate_grasp(moved, hand, wrist, joints, touching, turned, pieces=moved_pieces)
        margin = (a.translation < 0.005) & (a.rotation < np.radians(5))
        assert b.held[margin].all(), (a, b)
        agree += int((a.held == b.held).sum())
    assert agree >= 0.9 * 6 * len(grasps), agree


# ------------------------------------------------------------------ the collision model


def _l_prism() -> trimesh.Trimesh:
    """An L-shaped prism, 6 x 6 x 2 cm (nonconvex)."""
    outline = np.array([[0, 0], [0.06, 0], [0.06, 0.02], [0.02, 0.02], [0.02, 0.06], [0, 0.06]])
    return trimesh.creation.extrude_triangulation(
        outline, [[0, 1, 2], [0, 2, 3], [0, 3, 5], [3, 4, 5]], 0.02
    )


def test_a_convex_object_is_its_own_hull_and_a_nonconvex_one_is_decomposed() -> None:
    box = convex_pieces(_box())
    assert box.method == "hull" and len(box.vertices) == 1 and box.warnings == ()
    pytest.importorskip("coacd")
    ell = convex_pieces(_l_prism())
    assert ell.method == "coacd" and len(ell.vertices) >= 2
    again = convex_pieces(_l_prism())
    assert [v.tolist() for v in again.vertices] == [v.tolist() for v in ell.vertices]


def test_an_l_pinched_off_its_centre_of_mass_swings_unless_the_fingers_are_soft() -> None:
    """The L prism (CoACD: two or more pieces) pinched at the ends of its long arm, its centre
    of mass 12 mm off the pinch axis (x): gravity along -z turns it about that axis with
    0.1 kg * 9.81 * 0.012 m = 0.012 N m, which two hard point contacts cannot resist (it
    swings past 10 degrees); gravity along +y pulls through the axis (it holds). Soft fingers
    (torsional friction 0.02 m, at 2 N each up to 0.08 N m) hold both."""
    pytest.importorskip("coacd")
    ell = _l_prism()
    ell.apply_translation((-0.03, -0.01, -0.01))  # the long arm centred at the origin
    assert np.allclose(ell.center_mass, (-0.008, 0.012, 0.0))
    pinch = {"left": 0.01, "right": 0.01}
    down_and_across = [[0, 0, -1], [0, 1, 0]]
    hard = SimulationOptions(duration=0.5, directions=down_and_across)
    r = simulate_grasp(ell, gripper(), IDENTITY, pinch, ("left", "right"), hard)
    assert r.collision_model == "coacd" and r.pieces >= 2 and r.warnings == ()
    assert set(r.in_contact) == {"left_tip", "right_tip"}
    assert r.held.tolist() == [False, True] and r.rotation[0] >= np.radians(10)
    soft = SimulationOptions(duration=0.5, directions=down_and_across, torsional_friction=0.02)
    r = simulate_grasp(ell, gripper(), IDENTITY, pinch, ("left", "right"), soft)
    assert r.held.all() and np.all(r.rotation < np.radians(2))


def test_without_coacd_a_nonconvex_object_is_its_hull_and_says_so(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(sim_scene, "_coacd", lambda: None)
    hull = convex_pieces(_l_prism())
    assert hull.method == "hull" and len(hull.vertices) == 1
    assert any("CoACD is not installed" in w for w in hull.warnings)
    with pytest.raises(MissingDependencyError, match=r"pip install 'grasp-planner\[sim\]'"):
        convex_pieces(_l_prism(), "coacd")


def test_without_mujoco_the_simulator_says_what_to_install(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now raises ImportError
    with pytest.raises(MissingDependencyError, match=r"pip install 'grasp-planner\[sim\]'") as e:
        simulate_grasp(_box(), gripper(), IDENTITY, PINCH, ("left", "right"))
    assert e.value.package == "mujoco" and isinstance(e.value, ImportError)


def test_the_planner_imports_without_mujoco() -> None:
    code = (
        "import sys; sys.modules['mujoco'] = None; sys.modules['coacd'] = None\n"
        "import planner; assert 'mujoco' not in [m for m in sys.modules if sys.modules[m]]\n"
        "print(planner.simulate_grasp.__name__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "simulate_grasp"


# ------------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"mesh": "box.stl"}, "mesh"),
        ({"hand": "gripper"}, "hand"),
        ({"wrist": ((0, 0), (1, 0, 0, 0))}, "wrist.position"),
        ({"wrist": ((0, 0, 0), (0, 0, 0, 0))}, "wrist.quaternion"),
        ({"joints": [0.02, 0.02]}, "joints"),
        ({"joints": {"thumb": 0.1}}, "joints"),
        ({"joints": {"left": 1.0}}, "joints.left"),
        ({"touching": "left"}, "touching"),
        ({"touching": ("left", "left")}, "touching"),
        ({"touching": ("middle",)}, "finger"),
        ({"options": {"friction": 0.5}}, "options"),
        ({"pieces": [np.zeros((4, 3))]}, "pieces"),
    ],
)
def test_bad_arguments_name_their_field(change, field) -> None:  # type: ignore[no-untyped-def]
    args = {
        "mesh": _box(),
        "hand": gripper(),
        "wrist": IDENTITY,
        "joints": PINCH,
        "touching": ("left", "right"),
        "options": None,
        **change,
    }
    pieces = args.pop("pieces", None)
    with pytest.raises(InputError) as info:
        simulate_grasp(**args, pieces=pieces)
    assert info.value.field == field


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mass": -1.0}, "mass"),
        ({"mass": 0.1, "density": 500.0}, "density"),
        ({"density": float("nan")}, "density"),
        ({"friction": -0.1}, "friction"),
        ({"friction": float("inf")}, "friction"),
        ({"torsional_friction": 2.0}, "torsional_friction"),
        ({"directions": [[0, 0, 0]]}, "directions"),
        ({"directions": [[1, 0]]}, "directions"),
        ({"max_translation": 0.0}, "max_translation"),
        ({"max_rotation": 4.0}, "max_rotation"),
        ({"duration": 0.0}, "duration"),
        ({"settle_time": -1.0}, "settle_time"),
        ({"squeeze": "hard"}, "squeeze"),
        ({"grip": 0.0}, "grip"),
        ({"depth": 0.1}, "depth"),
        ({"stiffness": True}, "stiffness"),
        ({"timestep": 0.1}, "timestep"),
        ({"decomposition": "vhacd"}, "decomposition"),
    ],
)
def test_bad_options_name_their_field(kwargs, field) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InputError) as info:
        SimulationOptions(**kwargs)
    assert info.value.field == field


def test_the_mass_follows_a_density() -> None:
    r = simulate_grasp(
        _box(), gripper(), IDENTITY, PINCH, ("left", "right"),
        SimulationOptions(density=500.0, duration=0.05, directions=[[0, 0, -1]]),
    )  # fmt: skip
    assert r.mass == pytest.approx(500.0 * BOX**3)
    assert r.directions.shape == (1, 3) and r.held.shape == (1,)


def test_a_diverged_simulation_is_an_error_not_a_verdict(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """MuJoCo resets a state gone bad by itself (and counts a warning): the simulator raises
    SolverError then, rather than judge the reset object. Provoked by a settle that flings
    the box at 1e12 m/s, whatever the machine."""
    settle = simulate._settle

    def flung(sim, *args):  # type: ignore[no-untyped-def]
        settle(sim, *args)
        sim.data.qvel[:] = 1e12
        mujoco.mj_step(sim.model, sim.data)

    monkeypatch.setattr(simulate, "_settle", flung)
    with pytest.raises(SolverError, match="diverged"):
        simulate_grasp(_box(), gripper(), IDENTITY, PINCH, ("left", "right"))
