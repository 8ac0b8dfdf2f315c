"""The hand's kinematics against independent computations: Pinocchio's own forward kinematics
on the same file (URDF and MJCF), MuJoCo's (its own parser and kinematics, on the MJCF and on
the URDF, which MuJoCo reads too), the URDF and the MJCF of the demo hand against each other,
inverse kinematics re-checked by forward kinematics, its completeness on reachable targets
(stated as a rate), the joint limits, and a rigid motion of the wrist."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from hand_models import pin_configuration, random_configurations, two_finger_urdf, write

from planner import (
    IK_TOLERANCE,
    InputError,
    demo_hand,
    fingertip_centres,
    forward_kinematics,
    load_hand,
    solve_ik,
)
from planner.hands import ik_workspace
from planner.hands.demo import demo_hand_path
from planner.hands.kinematics import wrist_matrix

#: IK must place at least this share of fingertip centres reached by random configurations
#: (measured on the demo hand: see docs/library/hands.md)
COMPLETENESS = 0.99


def _pinocchio_link_poses(path: Path, hand, q: np.ndarray) -> np.ndarray:
    """(k, L, 4, 4) every link's frame from Pinocchio's forwardKinematics, one q at a time."""
    build = pin.buildModelFromUrdf if path.suffix == ".urdf" else pin.buildModelFromMJCF
    model = build(str(path))
    data = model.createData()
    ids = [model.getFrameId(link.name, pin.FrameType.BODY) for link in hand.links]
    out = np.empty((len(q), len(hand.links), 4, 4))
    for c, qc in enumerate(q):
        pin.forwardKinematics(model, data, pin_configuration(model, hand, qc))
        pin.updateFramePlacements(model, data)
        out[c] = [data.oMf[i].homogeneous for i in ids]
    return out


@pytest.mark.parametrize("kind", ["urdf", "mjcf"])
def test_fk_matches_pinocchio_on_the_demo_hand(kind: str) -> None:
    path = demo_hand_path(kind)
    hand = load_hand(path)
    q = random_configurations(hand, 64, seed=1)
    ours = forward_kinematics(hand, q)
    theirs = _pinocchio_link_poses(path, hand, q)
    assert np.abs(ours - theirs).max() < 1e-12


def _mujoco_link_poses(path: Path, hand, q: np.ndarray) -> np.ndarray:
    """(k, L, 4, 4) every link's frame from MuJoCo's mj_kinematics, one q at a time (joints and
    bodies matched by name; MuJoCo's world is the hand's root frame)."""
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    addr = [model.jnt_qposadr[model.joint(j.name).id] for j in hand.joints]
    bodies = [model.body(link.name).id if link.parent is not None else 0 for link in hand.links]
    out = np.tile(np.eye(4), (len(q), len(hand.links), 1, 1))
    for c, qc in enumerate(q):
        data.qpos[:] = 0.0
        data.qpos[addr] = qc
        mujoco.mj_kinematics(model, data)
        out[c, :, :3, :3] = data.xmat[bodies].reshape(-1, 3, 3)
        out[c, :, :3, 3] = data.xpos[bodies]
    return out


@pytest.mark.parametrize("kind", ["mjcf", "urdf"])
def test_fk_matches_mujoco_on_the_demo_hand(kind: str) -> None:
    """MuJoCo reads the file with its own parser and moves it with its own kinematics: nothing
    is shared with Pinocchio or with our kernels. The MJCF's root body is the palm (the world
    body carries nothing); MuJoCo reads a URDF with its root link as the world body."""
    path = demo_hand_path(kind)
    hand = load_hand(path)
    q = random_configurations(hand, 64, seed=3)
    ours = forward_kinematics(hand, q)
    theirs = _mujoco_link_poses(path, hand, q)
    assert np.abs(ours - theirs).max() < 1e-9


def test_fk_matches_pinocchio_with_unaligned_continuous_and_prismatic_joints(
    tmp_path: Path,
) -> None:
    for kind in ("continuous", "prismatic"):
        path = write(tmp_path, two_finger_urdf(middle_kind=kind), f"{kind}.urdf")
        hand = load_hand(path)
        middle = hand.joints[hand.joint_index("b_j1")]
        assert (middle.kind, middle.continuous) == (
            ("revolute", True) if kind == "continuous" else ("prismatic", False)
        )
        q = random_configurations(hand, 32, seed=2)
        theirs = _pinocchio_link_poses(path, hand, q)
        assert np.abs(forward_kinematics(hand, q) - theirs).max() < 1e-12


def test_the_urdf_and_the_mjcf_demo_hands_move_alike() -> None:
    urdf, mjcf = load_hand(demo_hand_path("urdf")), load_hand(demo_hand_path("mjcf"))
    assert sorted(urdf.joint_names) == sorted(mjcf.joint_names)
    assert sorted(link.name for link in urdf.links) == sorted(link.name for link in mjcf.links)
    q = random_configurations(urdf, 64, seed=3)
    order = [urdf.joint_index(name) for name in mjcf.joint_names]
    pu, pm = forward_kinematics(urdf, q), forward_kinematics(mjcf, q[:, order])
    for n, link in enumerate(urdf.links):
        assert np.abs(pu[:, n] - pm[:, mjcf.link_index(link.name)]).max() < 1e-12, link.name
    for finger in urdf.fingers:
        assert mjcf.finger(finger.name).tip == finger.tip
        a = fingertip_centres(urdf, finger.name, q)
        b = fingertip_centres(mjcf, finger.name, q[:, order])
        assert np.abs(a - b).max() < 1e-12


def test_fingertip_centres_are_the_tip_link_s_pose_times_the_offset() -> None:
    hand = demo_hand()
    q = random_configurations(hand, 16, seed=4)
    poses = forward_kinematics(hand, q)
    for finger in hand.fingers:
        link = hand.link_index(finger.tip.link)
        expected = poses[:, link, :3, :3] @ np.array(finger.tip.offset) + poses[:, link, :3, 3]
        assert np.allclose(fingertip_centres(hand, finger.name, q), expected, atol=1e-15)


def _random_wrist(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    quat = rng.normal(size=4)
    return rng.uniform(-0.3, 0.3, 3), quat / np.linalg.norm(quat)


def test_a_wrist_moves_everything_rigidly() -> None:
    hand = demo_hand()
    q = random_configurations(hand, 16, seed=5)
    wrist = _random_wrist(6)
    w = wrist_matrix(wrist)
    assert np.allclose(w[:3, :3] @ w[:3, :3].T, np.eye(3), atol=1e-15)
    moved = forward_kinematics(hand, q, wrist)
    assert np.allclose(moved, w @ forward_kinematics(hand, q), atol=1e-15)
    tips = fingertip_centres(hand, "th", q)
    assert np.allclose(fingertip_centres(hand, "th", q, wrist), tips @ w[:3, :3].T + w[:3, 3])


@pytest.mark.parametrize("finger", ["th", "ff", "mf", "rf"])
def test_ik_finds_the_fingertips_of_random_configurations(finger: str) -> None:
    """Completeness: centres reached by random joint angles within the limits are reachable,
    so IK must place (nearly) all of them; every answer is re-checked by FK."""
    hand = demo_hand()
    q = random_configurations(hand, 2000, seed=7)
    targets = fingertip_centres(hand, finger, q)
    result = solve_ik(hand, finger, targets)
    rate = result.converged.mean()
    assert rate >= COMPLETENESS, rate
    placed = fingertip_centres(hand, finger, result.q)
    error = np.linalg.norm(placed - targets, axis=1)
    assert np.allclose(error, result.error, atol=1e-12)
    assert np.all(error[result.converged] <= IK_TOLERANCE)
    assert np.all(result.q >= hand.lower) and np.all(result.q <= hand.upper)


def test_ik_holds_the_other_joints_and_never_leaves_the_limits() -> None:
    hand = demo_hand()
    base = random_configurations(hand, 1, seed=8)[0]
    rng = np.random.default_rng(9)
    targets = rng.uniform(-0.3, 0.3, (500, 3))  # mostly out of reach: limits matter here
    result = solve_ik(hand, "ff", targets, base=base)
    own = [hand.joint_index(j) for j in hand.finger("ff").joints]
    others = [i for i in range(hand.dof) if i not in own]
    assert np.array_equal(result.q[:, others], np.repeat(base[None, others], 500, 0))
    assert np.all(result.q >= hand.lower) and np.all(result.q <= hand.upper)
    assert result.converged.mean() < 0.5
    # the errors are true distances, also for the targets beyond reach (no search for them)
    placed = fingertip_centres(hand, "ff", result.q)
    assert np.allclose(np.linalg.norm(placed - targets, axis=1), result.error, atol=1e-12)
    far = solve_ik(hand, "ff", [[1.0, 0.0, 0.0]])
    assert not far.converged[0] and far.error[0] > 0.7


def test_ik_in_the_object_frame_is_ik_in_the_root_frame_moved() -> None:
    hand = demo_hand()
    q = random_configurations(hand, 300, seed=10)
    wrist = _random_wrist(11)
    local = fingertip_centres(hand, "th", q)
    in_object = fingertip_centres(hand, "th", q, wrist)
    a = solve_ik(hand, "th", local)
    b = solve_ik(hand, "th", in_object, wrist=wrist)
    assert np.array_equal(a.converged, b.converged)
    assert np.allclose(a.q, b.q, atol=1e-6)
    reached = fingertip_centres(hand, "th", b.q, wrist)
    assert np.all(np.linalg.norm(reached - in_object, axis=1)[b.converged] <= IK_TOLERANCE)


def test_ik_is_seeded() -> None:
    hand = demo_hand()
    targets = fingertip_centres(hand, "mf", random_configurations(hand, 100, seed=12))
    a, b = solve_ik(hand, "mf", targets), solve_ik(hand, "mf", targets)
    assert np.array_equal(a.q, b.q)


def test_a_reused_workspace_gives_the_same_seeds_and_answers() -> None:
    """ik_workspace draws the sample solve_ik draws; reused with another base and a wrist
    (its tips are kept in the frame the chain hangs from), the answers are the same."""
    hand = demo_hand()
    q = random_configurations(hand, 60, seed=5)
    base = np.asarray(q[0])
    targets = fingertip_centres(hand, "ff", q)
    wrist = ((0.01, -0.2, 0.05), (0.8, 0.2, -0.3, 0.4))
    moved = targets @ wrist_matrix(wrist)[:3, :3].T + wrist_matrix(wrist)[:3, 3]
    ws = ik_workspace(hand, "ff", rng_seed=3)
    for pts, w in ((targets, None), (moved, wrist)):
        a = solve_ik(hand, "ff", pts, base=base, wrist=w, rng_seed=3)
        b = solve_ik(hand, "ff", pts, base=base, wrist=w, workspace=ws)
        assert np.array_equal(a.converged, b.converged) and a.converged.mean() > 0.9
        np.testing.assert_allclose(a.q, b.q, atol=1e-9)
    with pytest.raises(InputError) as info:
        solve_ik(hand, "mf", targets, workspace=ws)
    assert info.value.field == "workspace"


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"finger": "xx"}, "finger"),
        ({"targets": [[0.0, 0.0]]}, "targets"),
        ({"targets": [[np.nan, 0.0, 0.0]]}, "targets"),
        ({"seeds": 0}, "seeds"),
        ({"tolerance": -1.0}, "tolerance"),
        ({"base": np.full(16, 9.0)}, "base"),
        ({"base": np.zeros(3)}, "base"),
        ({"wrist": ((0.0, 0.0), (1.0, 0.0, 0.0, 0.0))}, "wrist.position"),
        ({"wrist": ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))}, "wrist.quaternion"),
    ],
)
def test_ik_refuses_bad_input(kwargs: dict, field: str) -> None:
    hand = demo_hand()
    args = {"finger": "th", "targets": [[0.05, 0.0, 0.15]], **kwargs}
    with pytest.raises(InputError) as info:
        solve_ik(hand, args.pop("finger"), args.pop("targets"), **args)
    assert info.value.field == field


def test_fk_refuses_bad_configurations() -> None:
    hand = demo_hand()
    for q in (np.zeros(3), np.full((2, 16), np.inf)):
        with pytest.raises(InputError, match="q: expected finite"):
            forward_kinematics(hand, q)


def test_ik_of_a_fingertip_given_on_an_inner_link_moves_only_the_joints_before_it() -> None:
    spec = {"th": {"link": "th_middle", "offset": [0.0, 0.01, 0.02], "radius": 0.009}}
    hand = load_hand(demo_hand_path("urdf"), fingertips=spec)
    q = random_configurations(hand, 300, seed=13)
    targets = fingertip_centres(hand, "th", q)
    result = solve_ik(hand, "th", targets)
    assert result.converged.mean() >= COMPLETENESS
    assert np.all(result.q[:, hand.joint_index("th_3")] == 0.0)  # beyond the tip: held
    reached = fingertip_centres(hand, "th", result.q)
    assert np.all(np.linalg.norm(reached - targets, axis=1)[result.converged] <= IK_TOLERANCE)
