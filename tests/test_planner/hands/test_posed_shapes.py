"""``planner.posed_shapes``: every link's collision shapes in the object frame, what the REST
service's ``POST /v1/hands/{id}/shapes`` and the viewer draw."""

from __future__ import annotations

import numpy as np
import pytest

from planner import (
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    HandPose,
    InputError,
    demo_hand,
    fingertip_centres,
    forward_kinematics,
    posed_shapes,
)


def test_each_shape_is_its_link_frame_times_its_pose() -> None:
    hand = demo_hand()
    pose = HandPose(hand, DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
    out = posed_shapes(pose)
    assert [name for name, _ in out] == [link.name for link in hand.links]
    frames = forward_kinematics(hand, pose.q, DEMO_HAND_WRIST)[0]
    for (name, shapes), link, frame in zip(out, hand.links, frames, strict=True):
        assert len(shapes) == len(link.shapes), name
        for (shape, matrix), own in zip(shapes, link.shapes, strict=True):
            assert shape is own
            np.testing.assert_allclose(matrix, frame @ own.pose, atol=1e-15)


def test_the_fingertip_spheres_sit_on_the_fingertip_centres() -> None:
    """An independent check: the demo hand's fingertip spheres (the derived tips) are centred
    where fingertip_centres puts them, in the object frame."""
    hand = demo_hand()
    pose = HandPose(hand, DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
    by_link = dict(posed_shapes(pose))
    for finger in hand.fingers:
        spheres = [m for s, m in by_link[finger.tip.link] if s.kind == "sphere"]
        assert len(spheres) == 1
        centre = fingertip_centres(hand, finger.name, pose.q, DEMO_HAND_WRIST)[0]
        np.testing.assert_allclose(spheres[0][:3, 3], centre, atol=1e-12)
        assert np.allclose(spheres[0][:3, :3].T @ spheres[0][:3, :3], np.eye(3))


def test_not_a_pose_names_the_hand() -> None:
    with pytest.raises(InputError, match="HandPose") as err:
        posed_shapes(demo_hand())  # type: ignore[arg-type]
    assert err.value.field == "hand"
