"""What a whole-hand synthesis checks before it returns a grasp: the hand's motors hold a
margin over the load in every direction (re-checked here by ``evaluate_grasp(hand=...,
load=...)``, a different program: the contact forces of each direction, not the payload),
and its vertex candidates on sharp edges and corners stand on the faces with the faces'
normals (``planner.synthesis.sharp``).

The runs use a clock that never moves: the search ends on its own, after the same work on any
machine.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from planner import (
    HandPose,
    HandSynthesisResult,
    Load,
    Plane,
    SearchTuning,
    contact_jacobians,
    demo_hand,
    evaluate_grasp,
    load_hand,
    synthesize,
)
from planner.geometry.mesh import MeshInfo, as_mesh_info
from planner.geometry.objects import box602, torus1225
from planner.hands import Hand
from planner.hands.kinematics import wrist_matrix
from planner.synthesis import grasp_distance, hand_hold
from planner.synthesis.hand_entry import GATED_SQUEEZE_FRICTION, _motor_check, squeeze_share
from planner.synthesis.hand_hold import (
    CONTACT_COMPLIANCE,
    HOLD_DIRECTIONS,
    GripOptions,
    MotorCheck,
    grip_springs,
    grip_turn,
    held_mass,
    slip_turn,
    squeeze_mass,
)
from planner.synthesis.sharp import face_normal_candidates

MU = 0.5
TABLE = Plane((0.0, 0.0, -0.02), (0.0, 0.0, 1.0))
SHARP = SearchTuning().sharp_angle


def frozen() -> float:
    return 0.0


@pytest.fixture(scope="module")
def hand() -> Hand:
    return demo_hand()


@pytest.fixture(scope="module")
def torus() -> MeshInfo:
    return as_mesh_info(torus1225())


def _vertices(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pts = np.asarray(mesh.vertices, dtype=np.float64)
    return np.arange(len(pts)), pts, np.asarray(mesh.vertex_normals, dtype=np.float64)


# ------------------------------------------------------------------------------ sharp vertices


def test_a_box_s_corners_stand_on_each_of_their_three_faces() -> None:
    """A 10 cm box of 8 vertices: each corner (its vertex normal the diagonal) becomes three
    candidates, one per face, each on its face (off the edges) with the face's normal."""
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    ids, pts, nrm = face_normal_candidates(box, *_vertices(box), SHARP)
    assert len(ids) == 24
    assert np.bincount(ids).tolist() == [3] * 8
    axis = np.argmax(np.abs(nrm), axis=1)
    assert np.allclose(np.abs(nrm).max(axis=1), 1.0)  # a face normal, not the diagonal
    for v in range(8):
        rows = np.flatnonzero(ids == v)
        assert sorted(axis[rows].tolist()) == [0, 1, 2]  # one candidate per face
    on_face = np.einsum("ci,ci->c", pts, nrm)
    assert np.allclose(on_face, 0.05)  # on the face's plane
    assert np.all(np.abs(pts) <= 0.05 + 1e-12)
    across = np.array([np.delete(np.abs(p), a) for p, a in zip(pts, axis, strict=True)])
    assert np.all(across < 0.05 - 1e-3)  # off the edges, into the face
    corner = np.asarray(box.vertices)[ids]
    assert np.all(np.sign(pts) == np.sign(corner))  # near their own corner


def test_smooth_vertices_are_kept_as_they_are() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    before = _vertices(sphere)
    after = face_normal_candidates(sphere, *before, SHARP)
    for a, b in zip(before, after, strict=True):
        assert np.array_equal(a, b)
    torus = torus1225()
    ids, _, _ = face_normal_candidates(torus, *_vertices(torus), SHARP)
    assert len(ids) == len(torus.vertices)


def test_a_subdivided_box_splits_only_its_edges_and_corners() -> None:
    """box602: 486 vertices inside the faces kept, 108 on the edges split in two, 8 corners in
    three: 486 + 216 + 24 = 726 candidates; the face vertices' rows unchanged."""
    box = box602()
    ids, pts, nrm = face_normal_candidates(box, *_vertices(box), SHARP)
    counts = np.bincount(ids, minlength=len(box.vertices))
    assert sorted(np.bincount(counts).tolist()) == sorted([0, 486, 108, 8])
    assert len(ids) == 726
    single = np.flatnonzero(counts == 1)
    rows = np.searchsorted(ids, single)
    assert np.array_equal(pts[rows], np.asarray(box.vertices)[single])
    assert np.allclose(np.abs(nrm).max(axis=1), 1.0)


def test_the_hand_s_box_grasps_touch_its_faces(hand: Hand) -> None:
    """The hand's synthesis on the box runs on those candidates (the fingertip synthesis
    does not), so every returned contact's normal is a face's; ``sharp_angle=0`` keeps the
    vertices as they are."""
    box = as_mesh_info(box602())
    table = Plane((0.0, 0.0, -0.05), (0.0, 0.0, 1.0))
    r = synthesize(box, hand=hand, count=2, attempts=4, obstacles=[table], seed=0, clock=frozen)
    assert r.candidates_total == 726
    assert r.grasps, r.warnings
    for g in r.grasps:
        assert np.allclose(np.abs(g.normals).max(axis=1), 1.0)
    plain = synthesize(
        box, hand=hand, count=1, attempts=1, obstacles=[table], seed=0, clock=frozen,
        tuning=SearchTuning(sharp_angle=0.0),
    )  # fmt: skip
    assert plain.candidates_total == 602
    fingertips = synthesize(box, count=1, attempts=1, seed=0, clock=frozen)
    assert fingertips.candidates_total == 602


# ------------------------------------------------------------------------------ the motors


@pytest.fixture(scope="module")
def held(hand: Hand, torus: MeshInfo) -> HandSynthesisResult:
    return synthesize(
        torus, hand=hand, count=10, friction=MU, obstacles=[TABLE], seed=1, clock=frozen
    )


def test_every_returned_grasp_s_motors_hold_three_times_the_load(
    held: HandSynthesisResult, hand: Hand, torus: MeshInfo
) -> None:
    """With gravity along each of +-x, +-y, +-z, ``evaluate_grasp`` (the contact forces of
    that one load, torques within the effort limits) says the motors hold 3 x 0.1 kg; the same
    search without the check returns grasps that do not (so the check left some out, and
    said so, and the search went on for others)."""
    assert len(held.grasps) == 10, held.warnings
    assert any("motors do not hold 3 x 0.1 kg" in w for w in held.warnings), held.warnings
    center = np.asarray(torus.center_of_mass)
    for g in held.grasps:
        pose = HandPose(hand, g.wrist, dict(g.joints))
        for d in HOLD_DIRECTIONS:
            load = Load(0.3, gravity=(9.81 * d[0], 9.81 * d[1], 9.81 * d[2]))
            ev = evaluate_grasp(  # on the search's own (linearised) cones, as strict as it
                torus, hand=pose, friction=MU, load=load, friction_model="linearized"
            )
            assert ev.force_closure and ev.motors_hold is True, (g.rank, d)
        mass = held_mass(hand, g, center, MU, 0.0)
        assert mass is not None and mass >= 0.3
    off = synthesize(
        torus, hand=hand, count=10, friction=MU, obstacles=[TABLE], seed=1, clock=frozen,
        tuning=SearchTuning(hold_mass=0.0),
    )  # fmt: skip
    weak = [held_mass(hand, g, center, MU, 0.0) for g in off.grasps]
    assert any(m is not None and m < 0.3 for m in weak), weak


def test_the_check_leaves_out_weak_grasps_and_says_so(hand: Hand, torus: MeshInfo) -> None:
    """A margin no grasp meets (the motors of the demo hand hold well under 30 kg) leaves every
    grasp out, with a warning; the check off returns grasps without one, and so does the
    random protocol; a request's load is the mass the motors are checked with (their part of
    the check alone: the grip's turn under 0.2 kg is more than 0.8 degrees on these three)."""
    kw = dict(count=3, attempts=3, friction=MU, obstacles=[TABLE], seed=0, clock=frozen)
    none = synthesize(torus, hand=hand, tuning=SearchTuning(hold_margin=300.0), **kw)
    assert none.grasps == ()
    assert any("motors do not hold 300 x 0.1 kg" in w for w in none.warnings), none.warnings
    off = synthesize(torus, hand=hand, tuning=SearchTuning(hold_mass=0.0), **kw)
    assert off.grasps
    assert not any("motors" in w for w in off.warnings)
    contact = SimpleNamespace(friction=MU, torsional_friction=0.0)
    search = SimpleNamespace(tuning=SearchTuning(), hand=hand, info=torus)
    for strategy, checked in (("guided", True), ("random", False)):  # the baseline: no check
        args = SimpleNamespace(strategy=strategy, load=None, contact=contact)
        assert (_motor_check(search, args) is not None) == checked  # type: ignore[arg-type]
    motors = SearchTuning(hold_margin=1.0, hold_turn=0.0, hold_grip=0.0)  # the motors alone
    loaded = synthesize(torus, hand=hand, load=0.2, tuning=motors, **kw)
    assert loaded.grasps, loaded.warnings
    for g in loaded.grasps:
        mass = held_mass(hand, g, np.asarray(torus.center_of_mass), MU, 0.0)
        assert mass is not None and mass >= 0.2


def test_the_spread_keeps_to_its_family_and_apart(hand: Hand, torus: MeshInfo) -> None:
    """A grasp done climbing spreads at its wrist (each finger moved beyond the separation
    from every held grasp): grasps that share a wrist pose, at most ``spread_family`` of them,
    pairwise more than the separation apart by the bottleneck distance; with
    ``spread_family=1`` no grasp shares its wrist. (A family of 4, below the count: the
    default, 10, lets one start fill the count.)"""
    family = 4
    held = synthesize(
        torus, hand=hand, count=10, friction=MU, obstacles=[TABLE], seed=1, clock=frozen,
        tuning=SearchTuning(hold_gate=True, spread_family=family),
    )  # fmt: skip
    assert len(held.grasps) == 10, held.warnings
    center = np.asarray(torus.center_of_mass)
    for g in held.grasps:  # the gate held only grasps whose motors hold 3 x 0.1 kg
        mass = held_mass(hand, g, center, MU, 0.0)
        assert mass is not None and mass >= 0.3
    wrists: dict[tuple[float, ...], list[int]] = {}
    for i, g in enumerate(held.grasps):
        wrists.setdefault(tuple(g.wrist[0]) + tuple(g.wrist[1]), []).append(i)
    sizes = sorted(len(v) for v in wrists.values())
    assert sizes[-1] >= 2, sizes  # the spread found some
    assert sizes[-1] <= family, sizes
    for rows in wrists.values():
        for a in rows:
            for b in rows:
                if a < b:
                    pa, pb = held.grasps[a].points, held.grasps[b].points
                    assert grasp_distance(pa, pb) > held.min_separation
    alone = synthesize(
        torus, hand=hand, count=4, attempts=8, friction=MU, obstacles=[TABLE], seed=1,
        clock=frozen, tuning=SearchTuning(hold_gate=True, spread_family=1),
    )  # fmt: skip
    assert alone.grasps, alone.warnings
    keys = {tuple(g.wrist[0]) + tuple(g.wrist[1]) for g in alone.grasps}
    assert len(keys) == len(alone.grasps)


def test_a_family_grows_no_further_than_the_count(
    hand: Hand, torus: MeshInfo, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With the gate and ``spread_family`` (10) above the count, a start's family stops
    spreading once it holds ``count`` grasps: after every spread, no family of the held set
    has more than ``count``; and some family reached it (the spread ran)."""
    from planner.synthesis import hand_search

    sizes: list[int] = []
    spread = hand_search.HandSearch.spread

    def watched(self: hand_search.HandSearch, g: hand_search.HandHeld, floor: float, count: int):
        out = spread(self, g, floor, count)
        families = [x.family for x in self.s.held if isinstance(x, hand_search.HandHeld)]
        sizes.append(max(families.count(f) for f in families))
        return out

    monkeypatch.setattr(hand_search.HandSearch, "spread", watched)
    r = synthesize(
        torus, hand=hand, count=2, attempts=6, friction=MU, obstacles=[TABLE], seed=1,
        clock=frozen, tuning=SearchTuning(hold_gate=True, spread_family=10),
    )  # fmt: skip
    assert r.grasps, r.warnings
    assert sizes and max(sizes) == 2, sizes


def test_the_screen_is_the_grip_turn_of_the_touching_fingers(
    held: HandSynthesisResult, hand: Hand, torus: MeshInfo
) -> None:
    """:meth:`MotorCheck.promising` on a returned grasp's wrist, joints and contacts: its
    grip's turn (:func:`grip_turn` of the touching fingers) against ``start_turn``, the
    finger that does not touch (-1) left out of the grip; no limit, no screen."""
    g = held.grasps[0]
    center = np.asarray(torus.center_of_mass)
    pose = HandPose(hand, g.wrist, dict(g.joints), touching=hand.finger_names)
    wrist = wrist_matrix(pose.wrist)
    q = np.asarray(pose.q)
    points = np.asarray(g.points)
    every = np.arange(len(points))
    turn = grip_turn(pose, hand.finger_names, points, center, 0.1, 5.0, 200.0)
    three = grip_turn(pose, hand.finger_names[1:], points[1:], center, 0.1, 5.0, 200.0)
    assert 0.0 < turn < three < math.inf  # a finger fewer: a softer grip

    def check(limit: float) -> MotorCheck:
        return MotorCheck(hand, center, GripOptions(0.1, 3.0, MU, 0.0, start_turn=limit))

    assert check(1.01 * turn).promising(wrist, q, every, points)
    assert not check(0.99 * turn).promising(wrist, q, every, points)
    missing = np.array([-1, 1, 2, 3])
    assert check(1.01 * three).promising(wrist, q, missing, points)
    assert not check(0.99 * three).promising(wrist, q, missing, points)
    assert check(math.inf).promising(wrist, q, every, points[::-1] * 100.0)  # not computed


def test_the_gated_search_screens_its_starts_and_repeats_by_seed(
    hand: Hand, torus: MeshInfo, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With the gate, starts whose own grip turns the object by more than ``start_turn`` are
    passed over before their check and moves (counted as attempts made); without the gate,
    or with ``start_turn=0``, none is; and a seed repeats the gated search's grasps."""
    from planner.synthesis import hand_search

    screened: list[int] = []
    init = hand_search.HandSearch.__init__

    def watched(self: hand_search.HandSearch, *args, **kwargs) -> None:
        init(self, *args, **kwargs)
        screened.append(0)
        original = self._screened

        def counted(sel, wrists, q, rows):  # type: ignore[no-untyped-def]
            kept = original(sel, wrists, q, rows)
            screened[-1] += len(sel) - len(kept)
            return kept

        self._screened = counted  # type: ignore[method-assign]

    monkeypatch.setattr(hand_search.HandSearch, "__init__", watched)
    kw = dict(count=2, attempts=8, friction=MU, obstacles=[TABLE], seed=1, clock=frozen)
    gated = synthesize(torus, hand=hand, tuning=SearchTuning(hold_gate=True), **kw)
    again = synthesize(torus, hand=hand, tuning=SearchTuning(hold_gate=True), **kw)
    synthesize(torus, hand=hand, tuning=SearchTuning(hold_gate=True, start_turn=0.0), **kw)
    synthesize(torus, hand=hand, **kw)
    assert screened[0] > 0 and screened[0] == screened[1], screened
    assert screened[2:] == [0, 0], screened
    assert gated.grasps, gated.warnings
    assert gated.attempts_made >= 8
    assert [(g.wrist, dict(g.joints)) for g in gated.grasps] == [
        (g.wrist, dict(g.joints)) for g in again.grasps
    ]


def test_the_early_spread_runs_before_the_climb(
    hand: Hand, torus: MeshInfo, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With the gate and ``early_spread``, a grasp held while fewer than the count are held
    spreads before it is done climbing (some finger still has a move to try); without it,
    only grasps done climbing spread."""
    from planner.synthesis import hand_search

    climbing: list[bool] = []
    spread = hand_search.HandSearch.spread

    def watched(self: hand_search.HandSearch, g: hand_search.HandHeld, floor: float, count: int):
        climbing.append(len(g.stable) < self.n or g.refined < self.tuning.wrist_rounds)
        return spread(self, g, floor, count)

    monkeypatch.setattr(hand_search.HandSearch, "spread", watched)
    kw = dict(count=4, attempts=6, friction=MU, obstacles=[TABLE], seed=1, clock=frozen)
    early = synthesize(torus, hand=hand, tuning=SearchTuning(hold_gate=True), **kw)
    assert early.grasps, early.warnings
    assert any(climbing), climbing
    climbing.clear()
    late = SearchTuning(hold_gate=True, early_spread=False)
    synthesize(torus, hand=hand, tuning=late, **kw)
    assert climbing and not any(climbing), climbing


def test_a_pending_start_is_held_once_a_step_makes_it_pass(
    hand: Hand, torus: MeshInfo, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With the gate, a start whose grasp fails it climbs ``pending_steps`` steps unheld and
    is held once one makes it pass (every grasp returned passes the check); with
    ``pending_steps=0`` no pending grasp is ever held."""
    from planner.synthesis import hand_search

    became: list[int] = []
    kept = hand_search._kept

    def watched(h: hand_search.HandSearch, g: hand_search.HandHeld) -> bool:
        was = g.pending
        out = kept(h, g)
        if was and not g.pending:
            became.append(g.pending_steps)
        return out

    monkeypatch.setattr(hand_search, "_kept", watched)
    kw = dict(count=2, attempts=30, friction=MU, obstacles=[TABLE], seed=1, clock=frozen)
    r = synthesize(torus, hand=hand, tuning=SearchTuning(hold_gate=True), **kw)
    assert became and max(became) <= SearchTuning().pending_steps == 3, became
    assert r.grasps, r.warnings
    center = np.asarray(torus.center_of_mass)
    for g in r.grasps:
        mass = held_mass(hand, g, center, MU, 0.0)
        assert mass is not None and mass >= 0.3
    became.clear()
    synthesize(torus, hand=hand, tuning=SearchTuning(hold_gate=True, pending_steps=0), **kw)
    assert became == []


# ------------------------------------------------------------------------------ the grip's turn


def _square_hand(tmp: Path) -> Hand:
    """Four fingers, each three prismatic joints along x, y, z (a point spring of the same
    stiffness in every direction at its tip), their tips 3 cm from the palm's centre along
    +-x and +-y in the plane z = 0."""
    parts = ['<robot name="square">', '<link name="palm"/>']
    for name, (x, y) in (("a", (0.03, 0)), ("b", (-0.03, 0)), ("c", (0, 0.03)), ("d", (0, -0.03))):
        parent = "palm"
        for j, axis in enumerate(("1 0 0", "0 1 0", "0 0 1")):
            child = f"{name}_l{j}"
            shape = '<sphere radius="0.005"/>' if j == 2 else ""
            body = f"<collision><geometry>{shape}</geometry></collision>" if shape else ""
            origin = f"{x} {y} 0" if j == 0 else "0 0 0"
            parts += [
                f'<link name="{child}">{body}</link>',
                f'<joint name="{name}_j{j}" type="prismatic"><parent link="{parent}"/>'
                f'<child link="{child}"/><origin xyz="{origin}"/><axis xyz="{axis}"/>'
                '<limit lower="-0.1" upper="0.1" effort="10" velocity="1"/></joint>',
            ]
            parent = child
    parts.append("</robot>")
    path = tmp / "square.urdf"
    path.write_text("\n".join(parts))
    return load_hand(path)


def test_the_grip_turn_of_four_springs_in_a_square(tmp_path: Path) -> None:
    """Four contacts at (+-a, 0, 0) and (0, +-a, 0), each a spring of k = 200 N/m in every
    direction: the grip's rotational stiffness about x and y is 2 k a^2; the load m g on a
    centre of mass h above the square's centre (gravity along x or y) has the torque m g h,
    so the object turns by m g h / (2 k a^2): 0.136 rad for m = 0.1 kg, h = 5 cm, a = 3 cm
    (gravity along z: no turn), each contact's own 1e-6 m/N in series. The centre of mass
    at the square's centre: no turn in any direction. Two contacts (a line) have no stiffness
    about their line: inf."""
    hand = _square_hand(tmp_path)
    assert hand.finger_names == ("a", "b", "c", "d")
    assert all(j.kind == "prismatic" for j in hand.joints)
    pose = HandPose(hand, ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)), {}, touching=hand.finger_names)
    a, k, m, h = 0.03, 200.0, 0.1, 0.05
    points = np.array([[a, 0, 0], [-a, 0, 0], [0, a, 0], [0, -a, 0]], dtype=float)
    names = hand.finger_names
    for gain in (k, 100 * k):  # in series with each contact's own compliance
        spring = 1.0 / (1.0 / gain + CONTACT_COMPLIANCE)
        turn = grip_turn(pose, names, points, np.array([0.0, 0.0, h]), m, 5.0, gain)
        assert turn == pytest.approx(m * 9.81 * h / (2 * spring * a * a), rel=1e-9)
    assert m * 9.81 * h / (2 * k * a * a) == pytest.approx(0.136, abs=1e-3)
    centred = grip_turn(pose, names, points, np.zeros(3), m, 5.0, k)
    assert centred == pytest.approx(0.0, abs=1e-9)
    line = grip_turn(pose, ("a", "b"), points[:2], np.zeros(3), m, 5.0, k)
    assert line == math.inf


def test_a_loose_grip_fails_the_check_and_a_stiff_one_passes(tmp_path: Path) -> None:
    """The same square through the check (:class:`MotorCheck`, the motors' program too):
    the centre of mass 5 cm above (a 7.8 degree turn) fails a 0.8 degree limit, and is
    counted as loose; 5 mm above (0.78 degrees) passes it."""
    hand = _square_hand(tmp_path)
    a = 0.03
    points = np.array([[a, 0, 0], [-a, 0, 0], [0, a, 0], [0, -a, 0]], dtype=float)
    normals = points / a  # outward: the object is the square's inside
    held = SimpleNamespace(idx=np.arange(4), wrist=np.eye(4), q=np.zeros(hand.dof))
    options = GripOptions(
        mass=0.1, margin=1.0, friction=MU, torsional_friction=0.0,
        max_turn=math.radians(0.8), stiffness=5.0, linear_stiffness=200.0,
    )  # fmt: skip
    loose = MotorCheck(hand, np.array([0.0, 0.0, 0.05]), options)
    assert not loose.holds(held, points, normals)  # type: ignore[arg-type]
    assert loose.loose == 1 and loose.weak == 0
    assert any("grip turns the object" in n for n in loose.notes(1.0))
    firm = MotorCheck(hand, np.array([0.0, 0.0, 0.005]), options)
    assert firm.holds(held, points, normals)  # type: ignore[arg-type]
    assert firm.loose == 0
    off = MotorCheck(hand, np.array([0.0, 0.0, 0.05]), replace(options, max_turn=math.inf))
    assert off.holds(held, points, normals)  # type: ignore[arg-type]


def test_every_returned_grasp_s_grip_turns_the_load_less_than_the_limit(
    held: HandSynthesisResult, hand: Hand, torus: MeshInfo
) -> None:
    """The search's grasps (seed 1, the default check): each turns the object by at most
    ``hold_turn`` under 0.1 kg; without the grip's parts of the check (``hold_turn=0,
    hold_grip=0``) the same search returns some that turn more (so the check left them out,
    and said so), and one whose squeeze holds less than 0.1 kg, which the squeeze's hold alone
    (``hold_turn=0, hold_slip_turn=0``) leaves out."""
    limit = SearchTuning().hold_turn
    center = np.asarray(torus.center_of_mass)

    def turns(r: HandSynthesisResult) -> list[float]:
        out = []
        for g in r.grasps:
            pose = HandPose(hand, g.wrist, dict(g.joints), touching=hand.finger_names)
            out.append(grip_turn(pose, hand.finger_names, g.points, center, 0.1, 5.0, 200.0))
        return out

    assert len(held.grasps) == 10, held.warnings
    assert max(turns(held)) <= limit
    assert any("grip turns the object" in w for w in held.warnings), held.warnings
    off = synthesize(
        torus, hand=hand, count=10, friction=MU, obstacles=[TABLE], seed=1, clock=frozen,
        tuning=SearchTuning(hold_turn=0.0, hold_grip=0.0),
    )  # fmt: skip
    assert len(off.grasps) == 10, off.warnings
    assert max(turns(off)) > limit
    assert not any("grip turns" in w for w in off.warnings)
    squeezing = synthesize(
        torus, hand=hand, count=10, friction=MU, obstacles=[TABLE], seed=1, clock=frozen,
        tuning=SearchTuning(hold_turn=0.0, hold_slip_turn=0.0),
    )  # fmt: skip
    assert len(squeezing.grasps) == 10, squeezing.warnings
    squeezed = [
        squeeze_mass(
            HandPose(hand, g.wrist, dict(g.joints), touching=hand.finger_names),
            hand.finger_names, g.points, g.normals, center, MU, 0.0, 2.0,
        )
        for g in (*squeezing.grasps, *off.grasps)
    ]  # fmt: skip
    assert all(m is not None and m >= 0.1 for m in squeezed[:10]), squeezed
    assert any(m is not None and m < 0.1 for m in squeezed[10:]), squeezed
    assert any("pressing only as hard as the hand's squeeze" in w for w in squeezing.warnings)


def test_the_squeeze_of_four_springs_in_a_square_holds_by_its_friction(tmp_path: Path) -> None:
    """The square's four fingers pressing inwards: the balanced squeeze presses each with the
    grip (2 N; symmetric, the least in total), and the load is held with normal forces at
    most that: along z by friction alone, 4 x 0.5 x 2 N; along x by the +x finger's 2 N and
    the friction of the two y fingers, 2 x 0.5 x 2 N: 4 N both, 0.408 kg. Twice the grip, twice
    the mass; 20 N is more than 80 % of the 10 N effort limits, scaled to 8 N: 1.63 kg."""
    hand = _square_hand(tmp_path)
    pose = HandPose(hand, ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)), {}, touching=hand.finger_names)
    a = 0.03
    points = np.array([[a, 0, 0], [-a, 0, 0], [0, a, 0], [0, -a, 0]], dtype=float)
    normals = points / a
    names, center = hand.finger_names, np.zeros(3)
    for grip, newtons in ((2.0, 4.0), (4.0, 8.0), (20.0, 16.0)):
        mass = squeeze_mass(pose, names, points, normals, center, MU, 0.0, grip)
        assert mass == pytest.approx(newtons / 9.81, rel=1e-3), grip
    # two opposed fingers: a pinch holds its friction's 2 x 0.5 x 2 N with the centre of mass
    # on its line, nothing with it 1 cm off (a torque about the line that no force resists)
    on_line = squeeze_mass(pose, names[:2], points[:2], normals[:2], center, MU, 0.0, 2.0)
    assert on_line == pytest.approx(2.0 / 9.81, rel=1e-3)
    off = np.array([0.0, 0.01, 0.0])
    pinch = squeeze_mass(pose, names[:2], points[:2], normals[:2], off, MU, 0.0, 2.0)
    assert pinch is not None and pinch < 1e-6


def test_the_squeeze_s_hold_takes_its_own_share_of_the_friction(tmp_path: Path) -> None:
    """The square's balanced squeeze (2 N each) holds 4 N along z by friction alone at 0.5
    (0.408 kg, the test above); the squeeze's hold with friction 0.35 (``squeeze_friction``,
    the squeeze itself still made at 0.5) holds 4 x 0.35 x 2 = 2.8 N along z (and 2 + 2 x 0.35
    x 2 = 3.4 N along x): 0.285 kg. So a check asking 0.3 kg passes at the whole friction and
    fails at 0.35, counted as slack, and its note names the friction."""
    hand = _square_hand(tmp_path)
    points, normals, _ = _square_springs(hand)
    pose = HandPose(hand, ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)), {}, touching=hand.finger_names)
    center = np.zeros(3)
    jac = np.asarray(contact_jacobians(pose, hand.finger_names, points))
    squeeze = hand_hold.hand_squeeze(hand, points, normals, jac, MU, 2.0)
    names = hand.finger_names
    low = squeeze_mass(pose, names, points, normals, center, 0.35, 0.0, 2.0, jac, squeeze)
    assert low == pytest.approx(2.8 / 9.81, rel=1e-3)
    held = SimpleNamespace(idx=np.arange(4), wrist=np.eye(4), q=np.zeros(hand.dof))
    options = GripOptions(
        mass=0.3, margin=1.0, friction=MU, torsional_friction=0.0, stiffness=5.0,
        linear_stiffness=200.0, grip=2.0,
    )  # fmt: skip
    whole = MotorCheck(hand, center, options)
    assert whole.holds(held, points, normals)  # type: ignore[arg-type]
    assert whole.slack == 0
    share = MotorCheck(hand, center, replace(options, squeeze_friction=0.35))
    assert not share.holds(held, points, normals)  # type: ignore[arg-type]
    assert share.slack == 1 and share.weak == 0
    assert any("with friction 0.35" in n for n in share.notes(1.0))


def test_the_gated_search_s_squeeze_takes_0_7_of_the_friction_by_default(
    hand: Hand, torus: MeshInfo
) -> None:
    """``hold_squeeze_friction=None`` (the default): the squeeze's hold at 0.7 of the request's
    friction with the gate, the whole without; a value given is taken either way; the check
    the search builds carries it (``GripOptions.squeeze_friction``)."""
    assert squeeze_share(SearchTuning()) == 1.0
    assert squeeze_share(SearchTuning(hold_gate=True)) == GATED_SQUEEZE_FRICTION == 0.7
    assert squeeze_share(SearchTuning(hold_squeeze_friction=0.5)) == 0.5
    assert squeeze_share(SearchTuning(hold_gate=True, hold_squeeze_friction=1.0)) == 1.0
    contact = SimpleNamespace(friction=MU, torsional_friction=0.0)
    args = SimpleNamespace(strategy="guided", load=None, contact=contact)
    for tuning, mu in ((SearchTuning(), MU), (SearchTuning(hold_gate=True), 0.7 * MU)):
        search = SimpleNamespace(tuning=tuning, hand=hand, info=torus)
        check = _motor_check(search, args)  # type: ignore[arg-type]
        assert check is not None and check.options.squeeze_friction == pytest.approx(mu)


# ------------------------------------------------------------------ the turn, the contacts slipping


def _square_springs(hand: Hand) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The square's contacts (fingers a, b on +-x, c, d on +-y, 3 cm out), outward normals
    and springs (each isotropic, 200 N/m in series with the contact's 1e-6 m/N)."""
    a = 0.03
    points = np.array([[a, 0, 0], [-a, 0, 0], [0, a, 0], [0, -a, 0]], dtype=float)
    pose = HandPose(hand, ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)), {}, touching=hand.finger_names)
    jac = np.asarray(contact_jacobians(pose, hand.finger_names, points))
    return points, points / a, grip_springs(hand, jac, 5.0, 200.0)


def test_a_pinch_with_two_weak_fingers_slips_and_turns(tmp_path: Path) -> None:
    """A pinch of a and b (10 N each, across x) with c and d pressing less, the centre of
    mass h = 5 mm above the square's centre, 0.1 kg (F = 0.981 N), friction 0.5, springs k.
    Gravity along y turns the object about x, the pinch's line, which only c's and d's
    tangential springs resist: sticking, by h F / (2 k a^2) = 0.78 degrees (:func:`grip_turn`'s
    turn), each of them carrying h F / (2 a) = 0.08 N along z while the load's F / 4 = 0.245 N
    moves from d's normal force to c's. With c and d at 2 N they stick: the same turn. At 0.3 N
    d keeps p = 0.3 - F / 4 = 0.055 N, whose cone (0.0275 N) the 0.08 N leaves: d slides, a
    friction force mu p along -z; the object shifts by t along z and turns by phi about x,
    a's and b's springs stretched by t, c's by t + a phi: the forces along z, k (3 t + a phi)
    = -mu p, and the torques about x, h F = k a (t + a phi) - a mu p, give
    phi = (3 h F - 4 a mu p) / (2 k a^2) = 1.82 degrees. At 0.1 N d lets go (0.1 - F / 4 < 0)
    and c sticks (its h F / a = 0.164 N within its 0.5 x 0.345 N): phi = 3 h F / (2 k a^2) =
    2.34 degrees. With the centre of mass 2 cm above, c slides too (its h F / (2 a) = 0.33 N
    over 0.5 x 0.345 N), and nothing resists a turn about the pinch's line: inf. The centre
    of mass on the line (h = 0): no turn, whatever slides."""
    hand = _square_hand(tmp_path)
    points, normals, springs = _square_springs(hand)
    a, h, mass, mu, force = 0.03, 0.005, 0.1, 0.5, 0.1 * 9.81
    k = 1.0 / (1.0 / 200.0 + CONTACT_COMPLIANCE)

    def turn(weak: float, center: tuple[float, float, float] = (0.0, 0.0, h)) -> float:
        squeeze = -np.array([10.0, 10.0, weak, weak])[:, None] * normals
        return slip_turn(points, normals, np.array(center), springs, squeeze, mass, mu)

    sticking = h * force / (2 * k * a * a)
    assert math.degrees(sticking) == pytest.approx(0.78, abs=0.005)
    pose = HandPose(hand, ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)), {}, touching=hand.finger_names)
    assert grip_turn(pose, hand.finger_names, points, np.array([0, 0, h]), mass, 5.0, 200.0) == (
        pytest.approx(sticking, rel=1e-9)
    )
    assert turn(2.0) == pytest.approx(sticking, rel=1e-9)
    sliding = (3 * h * force - 4 * a * mu * (0.3 - force / 4)) / (2 * k * a * a)
    assert math.degrees(sliding) == pytest.approx(1.82, abs=0.005)
    assert turn(0.3) == pytest.approx(sliding, rel=1e-6)
    let_go = 3 * h * force / (2 * k * a * a)
    assert math.degrees(let_go) == pytest.approx(2.34, abs=0.005)
    assert turn(0.1) == pytest.approx(let_go, rel=1e-6)
    assert turn(0.1, (0.0, 0.0, 0.02)) == math.inf
    assert turn(0.1, (0.0, 0.0, 0.0)) == pytest.approx(0.0, abs=1e-12)


def test_a_grip_that_slips_fails_the_check_and_one_that_sticks_passes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The square through the check with the squeeze: at 2 N each (the balanced squeeze of
    the square, 2 N at least) the centre of mass 5 mm above sticks (0.78 degrees) and passes
    a 1.5 degree limit on the slipping turn; at 0.3 N each a and b too slide under gravity
    along y (its 0.245 N per finger over their 0.15 N cones), the turn leaves the limit, and the
    grasp is counted as sliding, before the squeeze's hold is asked. And the verdict comes
    from :func:`slip_turn`: with it answering inf the same firm grip fails; with no limit it is
    not asked."""
    hand = _square_hand(tmp_path)
    points, normals, _ = _square_springs(hand)
    held = SimpleNamespace(idx=np.arange(4), wrist=np.eye(4), q=np.zeros(hand.dof))
    options = GripOptions(
        mass=0.1, margin=1.0, friction=MU, torsional_friction=0.0, stiffness=5.0,
        linear_stiffness=200.0, grip=2.0, max_slip_turn=math.radians(1.5),
    )  # fmt: skip
    center = np.array([0.0, 0.0, 0.005])
    firm = MotorCheck(hand, center, options)
    assert firm.holds(held, points, normals)  # type: ignore[arg-type]
    assert firm.sliding == 0 and firm.slack == 0
    weak = MotorCheck(hand, center, replace(options, grip=0.3))
    assert not weak.holds(held, points, normals)  # type: ignore[arg-type]
    assert weak.sliding == 1 and weak.slack == 0
    assert any("contacts slipping" in n for n in weak.notes(1.0))
    calls: list[float] = []

    def slipping(*args: object) -> float:
        calls.append(1.0)
        return math.inf

    monkeypatch.setattr(hand_hold, "slip_turn", slipping)
    patched = MotorCheck(hand, center, options)
    assert not patched.holds(held, points, normals)  # type: ignore[arg-type]
    assert patched.sliding == 1 and calls == [1.0]
    off = MotorCheck(hand, center, replace(options, max_slip_turn=math.inf))
    assert off.holds(held, points, normals)  # type: ignore[arg-type]
    assert calls == [1.0]


def test_every_returned_grasp_s_slipping_turn_is_within_the_limit(
    held: HandSynthesisResult, hand: Hand, torus: MeshInfo
) -> None:
    """The search's grasps (seed 1, the default check), re-checked from their returned wrist,
    joints and contacts: held by the hand's squeeze (2 N at least), the contacts slipping, the
    object turns by at most ``hold_slip_turn`` under 0.1 kg."""
    tuning = SearchTuning()
    center = np.asarray(torus.center_of_mass)
    assert len(held.grasps) == 10, held.warnings
    for g in held.grasps:
        pose = HandPose(hand, g.wrist, dict(g.joints), touching=hand.finger_names)
        jac = np.asarray(contact_jacobians(pose, hand.finger_names, g.points))
        squeeze = hand_hold.hand_squeeze(hand, g.points, g.normals, jac, MU, tuning.hold_grip)
        assert squeeze is not None
        springs = grip_springs(hand, jac, tuning.hold_stiffness, tuning.hold_linear_stiffness)
        turn = slip_turn(g.points, g.normals, center, springs, squeeze, 0.1, MU)
        assert turn <= tuning.hold_slip_turn, (g.rank, math.degrees(turn))
