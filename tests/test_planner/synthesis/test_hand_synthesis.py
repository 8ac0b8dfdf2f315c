"""Whole grasps of a real hand (``synthesize(mesh, hand=...)``): every returned grasp re-checked
by methods the search does not use (forward kinematics against trimesh's exact closest points,
the LP oracle and the classic hull, trimesh's signed distance of every link's shapes, the joint
limits, the certificate checker, the hand-aware evaluation), diversity, the document, seeds that
reproduce, a budget read from a clock the test controls, and the bad-input catalogue.

The runs use a clock that never moves (the search ends on its own, after the same work on any
machine) or one that advances a fixed step per reading (the budget runs out after the same work).
"""

from __future__ import annotations

import itertools
import json
import math
from typing import Any

import numpy as np
import pytest
import trimesh

from planner import (
    FingerModel,
    HandPose,
    HandSynthesisResult,
    InputError,
    Plane,
    SearchTuning,
    demo_hand,
    evaluate_grasp,
    fingertip_centres,
    forward_kinematics,
    synthesize,
    verify_certificate,
)
from planner.closure.classic import hull_force_closure, lp_force_closure
from planner.closure.quality import ferrari_canny
from planner.closure.wrenches import primitive_wrenches
from planner.geometry.mesh import MeshInfo, as_mesh_info
from planner.geometry.objects import torus1225
from planner.hands import Hand
from planner.synthesis import grasp_distance

MU, M = 0.5, 8
TABLE = Plane((0.0, 0.0, -0.02), (0.0, 0.0, 1.0))  # under the torus, touching its lowest point
#: how far any link may reach into the object or the table (metres)
PENETRATION = 5e-4
#: how far a touching fingertip sphere may be from the surface (metres)
TOUCH = 5e-4


def frozen() -> float:
    """A clock that never moves: the time budget never runs out (the run ends on its own)."""
    return 0.0


class StepClock:
    """A clock that advances ``step`` seconds at each reading."""

    def __init__(self, step: float) -> None:
        self.step, self.now = step, 0.0

    def __call__(self) -> float:
        self.now += self.step
        return self.now


@pytest.fixture(scope="module")
def hand() -> Hand:
    return demo_hand()


@pytest.fixture(scope="module")
def torus() -> MeshInfo:
    return as_mesh_info(torus1225())


@pytest.fixture(scope="module")
def result(hand: Hand, torus: MeshInfo) -> HandSynthesisResult:
    return synthesize(
        torus,
        hand=hand,
        count=10,
        friction=MU,
        cone_edges=M,
        obstacles=[TABLE],
        seed=0,
        clock=frozen,
    )


def _wrenches(info: MeshInfo, points: np.ndarray, normals: np.ndarray) -> Any:
    return primitive_wrenches(
        points, normals, MU, M, info.center_of_mass, info.torque_scale
    ).reshape(-1, 6)


def _closest(info: MeshInfo, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Brute force: each point's closest point on the mesh (p, 3) and its signed distance (p,),
    negative inside (the side from the exact torus: within 0.3 mm of its surface the mesh and
    the torus may disagree, which moves a distance that small by at most twice itself)."""
    tri = np.asarray(info.mesh.triangles)
    closest = np.array(
        [
            (c := trimesh.triangles.closest_point(tri, np.repeat(p[None], len(tri), axis=0)))[
                int(np.argmin(np.linalg.norm(c - p, axis=1)))
            ]
            for p in points
        ]
    )
    dist = np.linalg.norm(closest - points, axis=1)
    ring = np.hypot(points[:, 0], points[:, 1]) - 0.05
    inside = np.hypot(ring, points[:, 2]) < 0.02
    return closest, np.where(inside, -dist, dist)


def _q(hand: Hand, joints: Any) -> np.ndarray:
    return np.array([joints[name] for name in hand.joint_names])


# ------------------------------------------------------------------------------ what it returns


def test_ten_diverse_grasps_best_first(result: HandSynthesisResult) -> None:
    assert len(result.grasps) == 10, result.warnings
    assert [g.rank for g in result.grasps] == list(range(1, 11))
    eps = [g.epsilon for g in result.grasps]
    assert eps == sorted(eps, reverse=True) and eps[-1] > 0
    assert result.ended_by in ("attempts", "count") and not result.budget_exhausted
    for a, b in itertools.combinations(result.grasps, 2):
        assert grasp_distance(a.points, b.points) > result.min_separation


def test_every_finger_touches_with_its_own_fingertip(
    result: HandSynthesisResult, hand: Hand
) -> None:
    for g in result.grasps:
        assert [c.finger for c in g.contacts] == list(hand.finger_names)
        assert [c.link for c in g.contacts] == [f.tip.link for f in hand.fingers]


def test_joints_are_every_joint_within_its_limits(result: HandSynthesisResult, hand: Hand) -> None:
    for g in result.grasps:
        assert set(g.joints) == set(hand.joint_names)
        q = _q(hand, g.joints)
        assert np.all(q >= hand.lower) and np.all(q <= hand.upper), g.rank


def test_forward_kinematics_puts_each_fingertip_on_the_surface(
    result: HandSynthesisResult, hand: Hand, torus: MeshInfo
) -> None:
    """FK of the returned joints at the returned wrist: each fingertip centre is one radius
    out along its contact's normal (to the IK's 0.1 mm), and trimesh's exact closest point
    puts the sphere on the surface within 0.5 mm, at its contact."""
    for g in result.grasps:
        q = _q(hand, g.joints)
        for c, f in zip(g.contacts, hand.fingers, strict=True):
            centre = fingertip_centres(hand, c.finger, q, g.wrist)[0]
            r = f.tip.radius
            assert np.linalg.norm(centre - (c.position + r * c.normal)) <= 1e-4 + 1e-9
            closest, dist = _closest(torus, centre[None])
            assert abs(float(dist[0]) - r) <= TOUCH, (g.rank, c.finger, float(dist[0]) - r)
            assert np.linalg.norm(closest[0] - c.position) <= 2 * TOUCH + 1e-3


def _shape_points(hand: Hand, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (p, 3) object frame and radii (p,) covering every link's collision shapes: a
    capsule's or cylinder's axis (11 points), a sphere's centre, a box's 5 x 5 x 5 grid."""
    pts, radii = [], []
    for i, link in enumerate(hand.links):
        for shape in link.shapes:
            pose = frames[i] @ shape.pose
            if shape.kind == "box":
                axes = [np.linspace(-h, h, 5) for h in shape.size]
                local = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
                r = np.zeros(len(local))
            elif shape.kind in ("capsule", "cylinder"):
                rad, length = shape.size
                z = np.linspace(-length / 2, length / 2, 11)
                local = np.stack([np.zeros(11), np.zeros(11), z], -1)
                r = np.full(11, rad)
            else:
                local, r = np.zeros((1, 3)), np.full(1, shape.size[0])
            pts.append(local @ pose[:3, :3].T + pose[:3, 3])
            radii.append(r)
    return np.vstack(pts), np.concatenate(radii)


def test_no_link_penetrates_the_object_or_the_table(
    result: HandSynthesisResult, hand: Hand, torus: MeshInfo
) -> None:
    """Brute-force distances (no fcl, no bounds) of points covering every shape of every link,
    touching fingertips included: none is deeper than 0.5 mm in the torus or the table."""
    for g in result.grasps:
        frames = forward_kinematics(hand, _q(hand, g.joints), g.wrist)[0]
        pts, radii = _shape_points(hand, frames)
        _, signed = _closest(torus, pts)
        depth = radii - signed
        assert float(depth.max()) <= PENETRATION, (g.rank, float(depth.max()))
        height = (pts - np.asarray(TABLE.point)) @ np.asarray(TABLE.normal) - radii
        assert float(height.min()) >= -PENETRATION, g.rank


def test_every_grasp_is_force_closure_by_the_lp_oracle_and_the_hull(
    result: HandSynthesisResult, torus: MeshInfo
) -> None:
    for g in result.grasps:
        w = _wrenches(torus, g.points, g.normals)
        assert lp_force_closure(w).force_closure, g.rank
        assert hull_force_closure(w).force_closure, g.rank
        e = ferrari_canny(
            g.points,
            g.normals,
            friction=MU,
            cone_edges=M,
            center=torus.center_of_mass,
            torque_scale=torus.torque_scale,
        )
        assert e.force_closure and e.value == pytest.approx(g.epsilon, abs=1e-8)


def test_certificates_verify(result: HandSynthesisResult) -> None:
    for g in result.grasps:
        j = g.certificate_finger
        check = verify_certificate(
            g.certificate,
            g.points,
            g.normals,
            g.points[j],
            g.normals[j],
            friction=MU,
            cone_edges=M,
            center=result.center_of_mass,
            torque_scale=result.torque_scale,
        )
        assert check.valid, g.rank


def test_the_hand_aware_evaluation_agrees(
    result: HandSynthesisResult, hand: Hand, torus: MeshInfo
) -> None:
    """Closing the returned hand pose through evaluate_grasp (its own snapping and whole-hand
    check): force closure and free, with the grasp's clearance."""
    for g in result.grasps[:4]:
        e = evaluate_grasp(
            torus,
            hand=HandPose(hand, g.wrist, dict(g.joints)),
            obstacles=[TABLE],
            friction=MU,
            cone_edges=M,
            friction_model="linearized",  # the search's own law
        )
        assert e.force_closure and e.collision_free, g.rank
        assert e.clearance == pytest.approx(g.clearance, abs=1e-5)


def test_the_document(result: HandSynthesisResult, hand: Hand) -> None:
    doc = json.loads(json.dumps(result.to_dict()))
    assert doc["hand"] == hand.name and doc["fingers"] == list(hand.finger_names)
    g = doc["grasps"][0]
    assert len(g["wrist"]["position"]) == 3 and len(g["wrist"]["quaternion"]) == 4
    assert math.isclose(float(np.linalg.norm(g["wrist"]["quaternion"])), 1.0, abs_tol=1e-12)
    assert set(g["joints"]) == set(hand.joint_names)
    assert {"finger", "link", "position", "normal"} <= set(g["contacts"][0])
    for key in ("epsilon", "margin", "min_friction", "certificate", "clearance", "rank"):
        assert key in g
    assert "payload" not in g  # only when asked
    back = HandSynthesisResult.from_dict(doc, friction=MU, cone_edges=M)
    assert back.to_dict() == doc


def test_another_hand_s_grasps_hold_the_same_checks(tmp_path: Any, torus: MeshInfo) -> None:
    """A hand of other sizes (longer fingers, a wider palm: written by demo_hand_urdf and read
    by load_hand, so nothing of the search is tuned to it): its grasps pass the same
    independent checks (limits, FK on the surface, depths, the LP oracle; the motors' check
    off: these longer fingers are weaker at the tip, and the geometry is what is checked)."""
    from planner import load_hand
    from planner.hands import DemoHandSizes, demo_hand_urdf

    sizes = DemoHandSizes(palm=(0.03, 0.1, 0.09), proximal=0.065, middle=0.045, tip_radius=0.01)
    path = tmp_path / "long.urdf"
    path.write_text(demo_hand_urdf(sizes))
    other = load_hand(path)
    r = synthesize(
        torus, hand=other, count=2, attempts=4, friction=MU, cone_edges=M, obstacles=[TABLE],
        seed=2, clock=frozen, tuning=SearchTuning(hold_mass=0.0),
    )  # fmt: skip
    assert r.grasps, r.warnings
    for g in r.grasps:
        q = _q(other, g.joints)
        assert np.all(q >= other.lower) and np.all(q <= other.upper)
        assert lp_force_closure(_wrenches(torus, g.points, g.normals)).force_closure
        frames = forward_kinematics(other, q, g.wrist)[0]
        pts, radii = _shape_points(other, frames)
        _, signed = _closest(torus, pts)
        assert float((radii - signed).max()) <= PENETRATION
        for c in g.contacts:
            centre = fingertip_centres(other, c.finger, q, g.wrist)[0]
            _, dist = _closest(torus, centre[None])
            assert abs(float(dist[0]) - 0.01) <= TOUCH


# ------------------------------------------------------------------------------ the protocols


def test_the_random_protocol_keeps_closed_grasps_as_they_are(hand: Hand, torus: MeshInfo) -> None:
    r = synthesize(
        torus, hand=hand, count=3, strategy="random", friction=MU, cone_edges=M, seed=1,
        clock=frozen,
    )  # fmt: skip
    assert r.strategy == "random" and r.exact_queries == 0
    for g in r.grasps:
        assert lp_force_closure(_wrenches(torus, g.points, g.normals)).force_closure
        q = _q(hand, g.joints)
        assert np.all(q >= hand.lower) and np.all(q <= hand.upper)


def test_seeds_reproduce(hand: Hand, torus: MeshInfo) -> None:
    def run(seed: int) -> dict[str, Any]:
        r = synthesize(
            torus, hand=hand, count=2, attempts=3, friction=MU, cone_edges=M, seed=seed,
            clock=frozen,
        )  # fmt: skip
        doc = r.to_dict()
        doc.pop("timings_ms")
        return doc

    first = run(3)
    assert first["grasps"], first["warnings"]
    assert run(3) == first
    assert run(4)["grasps"] != first["grasps"]


def test_the_budget_is_honoured(hand: Hand, torus: MeshInfo) -> None:
    """A clock that advances 1 ms per reading runs out of a 0.2 s budget after the same
    readings on any machine: the search stops, says so and returns what it holds (the same
    each time)."""

    def run() -> HandSynthesisResult:
        return synthesize(
            torus, hand=hand, count=10, friction=MU, cone_edges=M, seed=0, time_budget_s=0.2,
            clock=StepClock(0.001),
        )  # fmt: skip

    r = run()
    assert r.ended_by == "budget" and r.budget_exhausted
    assert any("time budget" in w for w in r.warnings)
    assert len(r.grasps) < 10
    again = run()
    assert [g.candidates.tolist() for g in again.grasps] == [
        g.candidates.tolist() for g in r.grasps
    ]


def test_payload_ranking_and_a_table_above_the_object(hand: Hand, torus: MeshInfo) -> None:
    """``rank_by="payload"`` ranks the grasps by the mass they hold; a table above the torus
    leaves no wrist pose: the search gives up ("crowded") and says why."""
    r = synthesize(
        torus, hand=hand, count=2, attempts=3, friction=MU, cone_edges=M, seed=0,
        rank_by="payload", max_force=10.0, load=0.1, clock=frozen,
    )  # fmt: skip
    assert r.grasps
    mass = [g.payload for g in r.grasps]
    assert all(m is not None and m > 0 for m in mass) and mass == sorted(mass, reverse=True)
    assert all(g.grip_force is not None for g in r.grasps)
    doc = json.loads(json.dumps(r.to_dict()))
    assert "payload" in doc["grasps"][0]
    assert HandSynthesisResult.from_dict(doc, friction=MU, cone_edges=M).to_dict() == doc
    lid = Plane((0.0, 0.0, 0.05), (0.0, 0.0, 1.0))
    none = synthesize(torus, hand=hand, count=2, obstacles=[lid], seed=0, clock=frozen)
    assert none.grasps == () and none.ended_by == "crowded"
    assert any("no wrist pose" in w for w in none.warnings)


# ------------------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"hand": "demo"}, "hand"),
        ({"fingers": 3}, "fingers"),
        ({"finger": FingerModel(radius=0.004, length=0.03)}, "finger"),
        ({"count": 0}, "count"),
        ({"strategy": "greedy"}, "strategy"),
    ],
)
def test_bad_arguments_name_their_field(
    kwargs: dict[str, Any], field: str, hand: Hand, torus: MeshInfo
) -> None:
    args: dict[str, Any] = {"hand": hand, "clock": frozen, **kwargs}
    with pytest.raises(InputError) as info:
        synthesize(torus, **args)
    assert info.value.field == field
