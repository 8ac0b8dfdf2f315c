"""Contact Jacobians (issue 24, item 3) against finite differences of the forward kinematics and
against Pinocchio's own frame Jacobian (a frame placed at the contact point, LOCAL_WORLD_ALIGNED)
on the demo hand and on a hand with a wrist joint shared by its fingers and a prismatic one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hand_models import pin_configuration, random_configurations, two_finger_urdf, write

from planner import (
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    HandPose,
    InputError,
    contact_jacobians,
    demo_hand,
    forward_kinematics,
    load_hand,
)
from planner.hands.demo import demo_hand_path
from planner.hands.kinematics import wrist_matrix

WRIST = ((0.1, -0.2, 0.05), (0.9, 0.1, -0.3, 0.2))


def _wrist_urdf() -> str:
    """two_finger_urdf with a revolute wrist joint between a base and the palm (shared by both
    fingers), the second finger's middle joint prismatic."""
    text = two_finger_urdf(middle_kind="prismatic")
    wrist = (
        '<link name="base"/><joint name="wrist" type="revolute"><parent link="base"/>'
        '<child link="palm"/><origin xyz="0 0 0.02" rpy="0.3 0 0"/><axis xyz="0 0.6 0.8"/>'
        '<limit lower="-1" upper="1" effort="5" velocity="1"/></joint>'
    )
    return text.replace('<robot name="two">', '<robot name="two">' + wrist, 1)


def _contact_points(pose: HandPose, names: list[str], seed: int) -> np.ndarray:
    """A point on each named fingertip sphere's surface, object frame."""
    centres, radii = pose.fingertips(names)
    u = np.random.default_rng(seed).normal(size=(len(names), 3))
    return centres + radii[:, None] * u / np.linalg.norm(u, axis=1, keepdims=True)


def _finite_differences(pose: HandPose, names: list[str], points: np.ndarray) -> np.ndarray:
    """(n, 3, dof): central differences of each point moved rigidly with its tip link."""
    hand, q0 = pose.hand, np.array(pose.q)
    links = [hand.link_index(hand.finger(n).tip.link) for n in names]
    base = forward_kinematics(hand, q0, pose.wrist)[0]
    pairs = zip(links, points, strict=True)
    local = [np.linalg.solve(base[lk], np.append(p, 1.0)) for lk, p in pairs]
    h = 1e-6
    out = np.zeros((len(names), 3, hand.dof))
    for j in range(hand.dof):
        step = np.zeros(hand.dof)
        step[j] = h
        plus = forward_kinematics(hand, q0 + step, pose.wrist)[0]
        minus = forward_kinematics(hand, q0 - step, pose.wrist)[0]
        for i, (lk, p) in enumerate(zip(links, local, strict=True)):
            out[i, :, j] = (plus[lk] @ p - minus[lk] @ p)[:3] / (2 * h)
    return out


def _pinocchio(path: Path, pose: HandPose, names: list[str], points: np.ndarray) -> np.ndarray:
    """(n, 3, dof): Pinocchio's frame Jacobian (LOCAL_WORLD_ALIGNED) of an operational frame
    placed at each point on its tip link's joint, rotated into the object frame."""
    hand = pose.hand
    model = pin.buildModelFromUrdf(str(path))
    qp = pin_configuration(model, hand, np.array(pose.q))
    w = wrist_matrix(pose.wrist)
    data = model.createData()
    pin.forwardKinematics(model, data, qp)
    fids = []
    for i, (name, p) in enumerate(zip(names, points, strict=True)):
        link_frame = model.frames[model.getFrameId(hand.finger(name).tip.link)]
        joint = link_frame.parentJoint
        in_root = np.linalg.solve(w, np.append(p, 1.0))[:3]
        local = data.oMi[joint].actInv(in_root)
        frame = pin.Frame(f"contact{i}", joint, pin.SE3(np.eye(3), local), pin.FrameType.OP_FRAME)
        fids.append(model.addFrame(frame))
    data = model.createData()
    pin.computeJointJacobians(model, data, qp)
    pin.updateFramePlacements(model, data)
    cols = [model.joints[model.getJointId(j.name)].idx_v for j in hand.joints]
    out = np.zeros((len(names), 3, hand.dof))
    for i, fid in enumerate(fids):
        jac = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        out[i] = w[:3, :3] @ jac[:3, cols]
        # the frame is at the point: Pinocchio's placement of it is ours
        np.testing.assert_allclose(w[:3, :3] @ data.oMf[fid].translation + w[:3, 3], points[i])
    return out


def test_the_demo_pose_matches_finite_differences_and_pinocchio() -> None:
    pose = HandPose(demo_hand(), DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
    names = ["mf", "rf", "ff", "th", "ff"]
    points = _contact_points(pose, names, seed=0)
    jac = contact_jacobians(pose, names, points)
    assert jac.shape == (5, 3, 16)
    assert np.abs(jac - _finite_differences(pose, names, points)).max() < 1e-9
    assert np.abs(jac - _pinocchio(demo_hand_path("urdf"), pose, names, points)).max() < 1e-9
    # the joints of other fingers have zero columns, a finger's own joints do not
    hand = pose.hand
    for i, name in enumerate(names):
        own = [hand.joint_index(j) for j in hand.finger(name).joints]
        others = [j for j in range(hand.dof) if j not in own]
        assert not jac[i][:, others].any()
        assert (np.linalg.norm(jac[i][:, own], axis=0) > 1e-3).all()


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_configurations_match_pinocchio(seed: int) -> None:
    hand = demo_hand()
    q = random_configurations(hand, 1, seed=seed)[0]
    pose = HandPose(hand, WRIST, dict(zip(hand.joint_names, q, strict=True)))
    names = list(hand.finger_names)
    points = _contact_points(pose, names, seed=seed)
    jac = contact_jacobians(pose, names, points)
    assert np.abs(jac - _pinocchio(demo_hand_path("urdf"), pose, names, points)).max() < 1e-9


def test_a_shared_wrist_joint_and_a_prismatic_joint(tmp_path: Path) -> None:
    path = write(tmp_path, _wrist_urdf())
    hand = load_hand(path)
    assert hand.joint_names[0] == "wrist" and len(hand.fingers) == 2
    assert hand.joints[hand.joint_index("b_j1")].kind == "prismatic"
    q = random_configurations(hand, 1, seed=4)[0]
    pose = HandPose(hand, WRIST, dict(zip(hand.joint_names, q, strict=True)))
    names = list(hand.finger_names)
    points = _contact_points(pose, names, seed=4)
    jac = contact_jacobians(pose, names, points)
    assert np.abs(jac - _finite_differences(pose, names, points)).max() < 1e-9
    assert np.abs(jac - _pinocchio(path, pose, names, points)).max() < 1e-9
    # the wrist moves both fingertips: its column is not zero for either
    assert (np.linalg.norm(jac[:, :, 0], axis=1) > 1e-3).all()


@pytest.mark.parametrize(
    ("fingers", "points", "field", "match"),
    [
        ("ff", [[0.0, 0.0, 0.0]], "fingers", "sequence of finger names"),
        (["xx"], [[0.0, 0.0, 0.0]], "finger", "expected one of"),
        (["ff", "mf"], [[0.0, 0.0, 0.0]], "points", r"shape \(2, 3\), one per finger"),
        (["ff"], [[0.0, np.nan, 0.0]], "points", "finite"),
    ],
)
def test_bad_input_names_the_field(fingers: object, points: object, field: str, match: str) -> None:
    pose = HandPose(demo_hand(), DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
    with pytest.raises(InputError, match=match) as info:
        contact_jacobians(pose, fingers, points)  # type: ignore[arg-type]
    assert info.value.field == field
