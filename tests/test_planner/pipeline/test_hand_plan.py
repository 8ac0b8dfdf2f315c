"""plan() with a real hand (issue 23): the fixed contacts from the placed fingertips, and the
n-th finger's locations that force closure allows, the finger reaches within its joint limits
and the whole hand takes without a collision. Checked against the fingertip plan on the same
contacts, by forward kinematics and the collision check, and under a rigid motion."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from planner import (
    GraspEvaluation,
    InputError,
    Plane,
    evaluate_grasp,
    plan,
    torus1225,
)
from planner.hands import (
    DEMO_HAND_FINGERS,
    DEMO_HAND_FREE,
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    IK_TOLERANCE,
    HandPose,
    check_hand,
    demo_hand,
    fingertip_centres,
    forward_kinematics,
)
from planner.hands.pose import link_shapes, skipped_pairs, touching_spheres
from planner.pipeline.plan import Grasp

TABLE = Plane(point=(0.0, 0.0, -0.02), normal=(0.0, 0.0, 1.0))  # under the torus
OPTIONS = {"friction": 0.5, "cone_edges": 8, "top_k": 50}


@pytest.fixture(scope="module")
def pose() -> HandPose:
    return HandPose(demo_hand(), DEMO_HAND_WRIST, DEMO_HAND_JOINTS)


@pytest.fixture(scope="module")
def mesh() -> trimesh.Trimesh:
    return torus1225()


@pytest.fixture(scope="module")
def result(pose, mesh):  # type: ignore[no-untyped-def]
    return plan(mesh, hand=pose, finger=DEMO_HAND_FREE, obstacles=[TABLE], **OPTIONS)


def _q(pose: HandPose, joints) -> np.ndarray:  # type: ignore[no-untyped-def]
    return pose.hand.configuration({**pose.joints, **joints})


def test_the_demo_pose_has_grasps_with_the_n_th_finger_s_joints(result, pose) -> None:  # type: ignore[no-untyped-def]
    assert result.grasps, result.warnings
    finger = pose.hand.finger(DEMO_HAND_FREE)
    for g in result.grasps:
        assert g.joints is not None and set(g.joints) == set(finger.joints)
        assert g.collision_free is True and g.clearance is not None and g.clearance > 0


def test_every_grasp_is_reached_within_the_limits_and_free(result, pose, mesh) -> None:  # type: ignore[no-untyped-def]
    hand = pose.hand
    radius = hand.finger(DEMO_HAND_FREE).tip.radius
    qs = np.array([_q(pose, g.joints) for g in result.grasps])
    assert np.all(qs >= hand.lower) and np.all(qs <= hand.upper)
    tips = fingertip_centres(hand, DEMO_HAND_FREE, qs, pose.wrist)
    wanted = np.array([g.position + radius * g.normal for g in result.grasps])
    assert np.max(np.linalg.norm(tips - wanted, axis=1)) <= IK_TOLERANCE
    touching = touching_spheres(hand, (*pose.placed(DEMO_HAND_FREE), DEMO_HAND_FREE))
    report = check_hand(
        link_shapes(hand),
        forward_kinematics(hand, qs, pose.wrist),
        mesh,
        [TABLE],
        touching=touching,
        skip_pairs=skipped_pairs(hand),
    )
    assert report.free.all()
    assert np.allclose(report.clearance, [g.clearance for g in result.grasps])


def test_the_hand_keeps_a_subset_of_the_fingertip_plan_with_the_same_epsilons(result, mesh) -> None:  # type: ignore[no-untyped-def]
    contacts = np.array([np.r_[c.position, c.normal] for c in result.fixed_contacts])
    free = plan(mesh, contacts, **{**OPTIONS, "top_k": 10_000})
    assert free.feasible_count == result.feasible_count
    assert np.array_equal(free.feasible, result.feasible)
    by_candidate = {g.candidate: g.epsilon for g in free.grasps}
    for g in result.grasps:
        assert g.candidate in by_candidate
        assert math.isclose(g.epsilon, by_candidate[g.candidate], rel_tol=1e-9, abs_tol=1e-12)
    assert result.collision_free_count is not None
    assert len(result.grasps) == min(OPTIONS["top_k"], result.collision_free_count)
    assert result.collision_free_count < result.feasible_count  # the hand does rule some out


def test_a_table_through_the_palm_leaves_nothing(pose, mesh) -> None:  # type: ignore[no-untyped-def]
    palm = forward_kinematics(pose.hand, pose.q[None], pose.wrist)[0, 0, :3, 3]
    high = Plane(point=tuple(palm), normal=(0.0, 0.0, 1.0))
    r = plan(mesh, hand=pose, finger=DEMO_HAND_FREE, obstacles=[high], **OPTIONS)
    assert r.grasps == () and r.collision_free_count == 0
    assert any("collides" in w for w in r.warnings)


def test_a_rigid_motion_of_object_and_wrist_changes_nothing(pose, mesh) -> None:  # type: ignore[no-untyped-def]
    """Under Coulomb's law (the linearised cones turn with the frame, not with the object):
    the same candidates are force closure, reached and free, with the same joints."""
    options = {**OPTIONS, "friction_model": "coulomb", "rank_by": "margin"}
    before = plan(mesh, hand=pose, finger=DEMO_HAND_FREE, obstacles=[TABLE], **options)
    rng = np.random.default_rng(7)
    quat = rng.normal(size=4)
    motion = trimesh.transformations.quaternion_matrix(quat / np.linalg.norm(quat))
    motion[:3, 3] = [0.3, -0.1, 0.2]
    moved = mesh.copy()
    moved.apply_transform(motion)
    wrist = trimesh.transformations.quaternion_matrix(DEMO_HAND_WRIST[1])
    wrist[:3, 3] = DEMO_HAND_WRIST[0]
    new = motion @ wrist
    new_pose = HandPose(
        pose.hand,
        (new[:3, 3], trimesh.transformations.quaternion_from_matrix(new)),
        DEMO_HAND_JOINTS,
    )
    table = Plane(
        point=tuple(motion[:3, :3] @ np.array(TABLE.point) + motion[:3, 3]),
        normal=tuple(motion[:3, :3] @ np.array(TABLE.normal)),
    )
    after = plan(moved, hand=new_pose, finger=DEMO_HAND_FREE, obstacles=[table], **options)
    assert np.array_equal(after.feasible_mask, before.feasible_mask)
    assert np.array_equal(after.collision_free, before.collision_free)
    assert before.grasps and {g.candidate for g in after.grasps} == {
        g.candidate for g in before.grasps
    }
    joints = {g.candidate: g.joints for g in before.grasps}
    for g in after.grasps:
        assert g.joints is not None and joints[g.candidate] is not None
        assert np.allclose(list(g.joints.values()), list(joints[g.candidate].values()), atol=1e-3)


def test_a_fingertip_off_the_surface_names_its_finger(pose, mesh) -> None:  # type: ignore[no-untyped-def]
    lifted = HandPose(
        pose.hand,
        (np.add(DEMO_HAND_WRIST[0], [0.0, 0.0, 0.01]), DEMO_HAND_WRIST[1]),
        DEMO_HAND_JOINTS,
    )
    with pytest.raises(InputError) as info:
        plan(mesh, hand=lifted, finger=DEMO_HAND_FREE)
    assert info.value.field.startswith("hand.")
    assert info.value.field.removeprefix("hand.") in pose.placed(DEMO_HAND_FREE)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"finger": "th"}, "finger"),  # a name without a hand
        ({"hand": "pose", "finger": "nope"}, "finger"),
        ({"hand": "pose", "finger": None}, "finger"),
        ({"hand": "pose", "finger": DEMO_HAND_FREE, "contacts": [[0, 0, 0]] * 3}, "contacts"),
        ({"hand": "few", "finger": DEMO_HAND_FREE}, "hand.touching"),
        ({"hand": "self", "finger": DEMO_HAND_FREE}, "finger"),
    ],
)
def test_bad_arguments_name_their_field(pose, mesh, kwargs, field) -> None:  # type: ignore[no-untyped-def]
    hands = {
        "pose": pose,
        "few": HandPose(pose.hand, DEMO_HAND_WRIST, DEMO_HAND_JOINTS, touching=("mf", "rf")),
        "self": HandPose(
            pose.hand, DEMO_HAND_WRIST, DEMO_HAND_JOINTS, touching=("mf", "rf", DEMO_HAND_FREE)
        ),
    }
    args = dict(kwargs)
    if "hand" in args:
        args["hand"] = hands[args["hand"]]
    with pytest.raises(InputError) as info:
        plan(mesh, **args)
    assert info.value.field == field


def test_joint_values_outside_the_limits_are_refused(pose) -> None:  # type: ignore[no-untyped-def]
    name = pose.hand.joints[0].name
    with pytest.raises(InputError) as info:
        HandPose(pose.hand, DEMO_HAND_WRIST, {name: 100.0})
    assert info.value.field == f"joints.{name}"


def test_the_document_carries_joints_only_with_a_hand(result, mesh) -> None:  # type: ignore[no-untyped-def]
    doc = result.grasps[0].to_dict()
    assert set(doc["joints"]) == set(result.grasps[0].joints)
    again = Grasp.from_dict(doc)
    assert again.to_dict() == doc
    contacts = np.array([np.r_[c.position, c.normal] for c in result.fixed_contacts])
    plain = plan(mesh, contacts, **OPTIONS).grasps[0]
    assert plain.joints is None and "joints" not in plain.to_dict()


# ------------------------------------------------------------------------- evaluate_grasp


def test_evaluating_a_planned_grasp_with_the_hand_gives_the_plan_s_numbers(
    result, pose, mesh
) -> None:  # type: ignore[no-untyped-def]
    """The hand closed on each of the plan's grasps (the n-th finger at its joints): the whole
    grasp is force closure with the plan's epsilon, and the hand is free with the plan's
    clearance (two routes to one answer: the n-th finger query and the whole-grasp test)."""
    for g in result.grasps[:5]:
        assert g.joints is not None
        closed = HandPose(pose.hand, DEMO_HAND_WRIST, {**DEMO_HAND_JOINTS, **g.joints})
        e = evaluate_grasp(mesh, hand=closed, friction=OPTIONS["friction"])
        assert e.force_closure and e.collision_free is True
        assert math.isclose(e.epsilon, g.epsilon, rel_tol=1e-9, abs_tol=1e-12)
        assert g.clearance is not None and e.clearance is not None
        assert math.isclose(e.clearance, g.clearance, rel_tol=1e-9, abs_tol=1e-12)
        doc = e.to_dict()
        assert doc["collision_free"] is True and doc["clearance"] == e.clearance
        assert GraspEvaluation.from_dict(doc).to_dict() == doc


def test_evaluating_the_three_placed_fingers(pose, mesh) -> None:  # type: ignore[no-untyped-def]
    names = pose.placed(DEMO_HAND_FREE)  # the plan's order of them
    assert set(names) == set(DEMO_HAND_FINGERS)
    placed = HandPose(pose.hand, DEMO_HAND_WRIST, DEMO_HAND_JOINTS, touching=names)
    e = evaluate_grasp(mesh, hand=placed)
    assert [c.position.tolist() for c in e.contacts] == [
        c.position.tolist() for c in plan(mesh, hand=pose, finger=DEMO_HAND_FREE).fixed_contacts
    ]
    assert e.collision_free is True
    plain = evaluate_grasp(mesh, [np.r_[c.position, c.normal] for c in e.contacts])
    assert plain.force_closure == e.force_closure and plain.epsilon == e.epsilon
    assert plain.collision_free is None and "collision_free" not in plain.to_dict()


def test_an_obstacle_through_the_hand_is_a_collision_of_the_whole_grasp(pose, mesh) -> None:  # type: ignore[no-untyped-def]
    """The placed grasp with a table far below is free; with a table's surface through the
    palm's frame (solid below it) the hand is not, and the grasp's verdict and epsilon stay."""
    placed = HandPose(pose.hand, DEMO_HAND_WRIST, DEMO_HAND_JOINTS, touching=DEMO_HAND_FINGERS)
    palm = forward_kinematics(pose.hand, pose.q, pose.wrist)[0, pose.hand.link_index("palm")]
    far = Plane((0.0, 0.0, -1.0), (0.0, 0.0, 1.0))
    through = Plane(palm[:3, 3], (0.0, 0.0, 1.0))
    free = evaluate_grasp(mesh, hand=placed, obstacles=[far])
    hit = evaluate_grasp(mesh, hand=placed, obstacles=[through])
    assert free.collision_free is True and hit.collision_free is False
    assert hit.force_closure == free.force_closure and hit.epsilon == free.epsilon
    assert evaluate_grasp(mesh, hand=placed).clearance == free.clearance


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"hand": "pose", "contacts": [[0, 0, 0]] * 3}, "contacts"),
        ({}, "contacts"),
        ({"hand": 1}, "hand"),
        ({"contacts": [[0, 0, 0]] * 3, "obstacles": [Plane((0, 0, -1), (0, 0, 1))]}, "obstacles"),
        ({"hand": "pose", "obstacles": ["table"]}, "obstacles"),
    ],
)
def test_evaluate_grasp_s_bad_arguments(pose, mesh, kwargs, field) -> None:  # type: ignore[no-untyped-def]
    args = {k: pose if v == "pose" else v for k, v in kwargs.items()}
    with pytest.raises(InputError) as info:
        evaluate_grasp(mesh, **args)
    assert info.value.field == field
