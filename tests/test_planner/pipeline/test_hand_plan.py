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
    Load,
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
    solve_ik,
)
from planner.hands.kinematics import joint_frames, wrist_matrix
from planner.hands.pose import link_shapes, skipped_pairs, touching_spheres
from planner.pipeline.export import (
    HAND_STATUSES,
    STATUS_COLOURS,
    STATUS_LABELS,
    heatmap_document,
    vertex_colours,
    vertex_states,
)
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


# ------------------------------------------------------------------------- out of reach


def _targets(result, pose):  # type: ignore[no-untyped-def]
    """The feasible candidates' indices and their fingertip-centre targets p + r n."""
    rows = np.flatnonzero(result.feasible_mask)
    r = pose.hand.finger(DEMO_HAND_FREE).tip.radius
    return rows, result.candidate_points[rows] + r * result.candidate_normals[rows]


def test_the_reach_mask_is_the_ik_s_verdict_on_the_force_closure_candidates(result, pose) -> None:  # type: ignore[no-untyped-def]
    reached = result.reached
    assert reached is not None and reached.shape == result.feasible_mask.shape
    assert reached.dtype == bool
    assert not np.any(reached & ~result.feasible_mask)  # only force-closure candidates
    free = result.feasible_mask & result.collision_free
    assert not np.any(free & ~reached)  # free means reached and clear
    rows, targets = _targets(result, pose)
    ik = solve_ik(pose.hand, DEMO_HAND_FREE, targets, base=pose.q, wrist=pose.wrist, rng_seed=0)
    assert np.array_equal(reached[rows], ik.converged)
    n, k = len(rows), int(np.count_nonzero(reached))
    assert 0 < k < n
    assert f"finger {DEMO_HAND_FREE!r} reaches {k} of the {n} force-closure candidates" in (
        result.warnings
    )
    # reached but not free: the whole hand there collides (checked again, independently)
    colliding = np.flatnonzero(reached[rows] & ~result.collision_free[rows])
    assert len(colliding)
    touching = touching_spheres(pose.hand, (*pose.placed(DEMO_HAND_FREE), DEMO_HAND_FREE))
    report = check_hand(
        link_shapes(pose.hand),
        forward_kinematics(pose.hand, np.asarray(ik.q)[colliding], pose.wrist),
        torus1225(),
        [TABLE],
        touching=touching,
        skip_pairs=skipped_pairs(pose.hand),
    )
    assert not report.free.any()


def test_a_target_beyond_the_finger_s_length_is_out_of_reach(result, pose) -> None:  # type: ignore[no-untyped-def]
    """The thumb's tip is at most the sum of its links' lengths from its first joint (a
    revolute joint's origin lies on its axis): a target farther away cannot be reached."""
    hand = pose.hand
    cols = [hand.joint_index(n) for n in hand.finger(DEMO_HAND_FREE).joints]
    _, trans = joint_frames(hand, pose.q[None])
    origins = trans[0, cols]
    tip = fingertip_centres(hand, DEMO_HAND_FREE, pose.q[None])[0]
    length = np.sum(np.linalg.norm(np.diff(origins, axis=0), axis=1))
    length += np.linalg.norm(tip - origins[-1])
    w = wrist_matrix(pose.wrist)
    base = w[:3, :3] @ origins[0] + w[:3, 3]  # the first joint's origin, object frame
    rows, targets = _targets(result, pose)
    far = np.linalg.norm(targets - base, axis=1) > length + 1e-9
    assert far.any() and not far.all()
    assert not np.any(result.reached[rows[far]])
    # and reached ones are within it
    assert np.all(np.linalg.norm(targets[result.reached[rows]] - base, axis=1) <= length + 1e-6)


def test_the_heatmap_tells_out_of_reach_apart_from_colliding(result, pose, mesh) -> None:  # type: ignore[no-untyped-def]
    states = vertex_states(mesh, result)
    ids = result.candidate_ids
    status = states.status[ids]  # vertex candidates: the candidate's own vertex
    marked = np.isin(status, (4, 5))  # fixed contacts and ranked grasps are marked over
    reached, feasible = result.reached, result.feasible_mask
    assert np.all((status == 6) == (feasible & ~reached & ~marked))
    assert np.all((status == 2) == (feasible & reached & ~result.collision_free & ~marked))
    assert np.count_nonzero(status == 6) and np.count_nonzero(status == 2)
    colours = vertex_colours(states.status, states.quality)
    assert np.all(colours[states.status == 6, :3] == STATUS_COLOURS[6])
    assert len(set(STATUS_COLOURS.values())) == len(STATUS_COLOURS)  # its own colour
    doc = heatmap_document(mesh, result)
    legend = {e["status"]: e for e in doc["legend"]}
    assert legend[6]["label"] == STATUS_LABELS[6] == "force closure, out of the finger's reach"
    assert legend[6]["colours"] == [list(STATUS_COLOURS[6])]
    assert legend[2]["label"] == "force closure, collides"


def test_a_plan_without_a_hand_has_no_reach_status(result, mesh) -> None:  # type: ignore[no-untyped-def]
    contacts = np.array([np.r_[c.position, c.normal] for c in result.fixed_contacts])
    plain = plan(mesh, contacts, obstacles=[TABLE], **OPTIONS)
    assert plain.reached is None
    doc = heatmap_document(mesh, plain)
    assert [e["status"] for e in doc["legend"]] == [0, 1, 2, 3, 4, 5]
    assert not HAND_STATUSES & set(doc["status"])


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
        ({"hand": "pose", "obstacles": ["table"]}, "obstacles[0]"),
    ],
)
def test_evaluate_grasp_s_bad_arguments(pose, mesh, kwargs, field) -> None:  # type: ignore[no-untyped-def]
    args = {k: pose if v == "pose" else v for k, v in kwargs.items()}
    with pytest.raises(InputError) as info:
        evaluate_grasp(mesh, **args)
    assert info.value.field == field


def test_with_a_load_the_evaluation_says_whether_the_motors_hold_it(result, pose, mesh) -> None:  # type: ignore[no-untyped-def]
    """The hand closed on the plan's best grasp: 50 g is held within the demo's 0.7 N m motors,
    with the torques hand_forces gives; 1 kg is not, though fingers without motor limits would
    hold it (a finite grip force): the motors are what fails."""
    from planner import hand_forces

    g = result.grasps[0]
    assert g.joints is not None
    closed = HandPose(pose.hand, DEMO_HAND_WRIST, {**DEMO_HAND_JOINTS, **g.joints})
    light = evaluate_grasp(mesh, hand=closed, load=0.05, friction=OPTIONS["friction"])
    ref = hand_forces(  # under the evaluation's (default) law
        mesh, closed, load=Load(0.05), friction=OPTIONS["friction"], friction_model="coulomb"
    )
    assert light.motors_hold is True and light.torques is not None and ref.torques is not None
    assert list(light.torques) == list(pose.hand.joint_names)
    assert list(light.torques.values()) == pytest.approx(list(ref.torques), abs=1e-9)
    effort = [j.effort for j in pose.hand.joints]
    assert all(abs(t) <= e + 1e-9 for t, e in zip(light.torques.values(), effort, strict=True))
    doc = light.to_dict()
    assert doc["motors_hold"] is True and GraspEvaluation.from_dict(doc).to_dict() == doc
    heavy = evaluate_grasp(mesh, hand=closed, load=1.0, friction=OPTIONS["friction"])
    assert heavy.motors_hold is False and heavy.torques is None
    assert heavy.grip_force is not None and math.isfinite(heavy.grip_force)
    plain = evaluate_grasp(mesh, hand=closed, friction=OPTIONS["friction"])
    assert plain.motors_hold is None and "motors_hold" not in plain.to_dict()
