"""What a whole-hand synthesis checks before it returns a grasp: the hand's motors hold a
margin over the load in every direction (re-checked here by ``evaluate_grasp(hand=...,
load=...)``, a different program: the contact forces of each direction, not the payload),
and its vertex candidates on sharp edges and corners stand on the faces with the faces'
normals (``planner.synthesis.sharp``).

The runs use a clock that never moves: the search ends on its own, after the same work on any
machine.
"""

from __future__ import annotations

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
    demo_hand,
    evaluate_grasp,
    synthesize,
)
from planner.geometry.mesh import MeshInfo, as_mesh_info
from planner.geometry.objects import box602, torus1225
from planner.hands import Hand
from planner.synthesis import grasp_distance
from planner.synthesis.hand_entry import _motor_check
from planner.synthesis.hand_hold import HOLD_DIRECTIONS, held_mass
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
            ev = evaluate_grasp(torus, hand=pose, friction=MU, load=load)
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
    random protocol; a request's load is the mass checked."""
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
    loaded = synthesize(torus, hand=hand, load=0.2, tuning=SearchTuning(hold_margin=1.0), **kw)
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
