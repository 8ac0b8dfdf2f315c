"""The demo hand's pose on the demo object: three fingertip spheres touch the torus at the demo
contacts, within the joint limits, and the rest of the hand (the free thumb included) stays
clear of the torus and of the table under it (the torus's exact signed distance, sampled
along every link's shapes)."""

from __future__ import annotations

import numpy as np

from planner import (
    DEMO_CONTACT_VERTICES,
    DEMO_HAND_FINGERS,
    DEMO_HAND_FREE,
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    demo_hand,
    fingertip_centres,
    forward_kinematics,
    torus1225,
)

MAJOR, MINOR = 0.05, 0.02  # torus1225's radii
#: a placed fingertip sphere's distance from the surface (refined to 0.1 um, then rounded)
TOUCH = 1e-6


def _torus_distance(points: np.ndarray) -> np.ndarray:
    ring = np.hypot(points[..., 0], points[..., 1]) - MAJOR
    return np.hypot(ring, points[..., 2]) - MINOR


def test_three_fingertips_touch_the_demo_contacts() -> None:
    hand = demo_hand()
    q = hand.configuration(DEMO_HAND_JOINTS)  # refuses a value outside the limits
    assert set(DEMO_HAND_FINGERS) | {DEMO_HAND_FREE} == set(hand.finger_names)
    vertices = np.asarray(torus1225().vertices)
    for finger, vertex in zip(DEMO_HAND_FINGERS, DEMO_CONTACT_VERTICES, strict=True):
        centre = fingertip_centres(hand, finger, q, DEMO_HAND_WRIST)[0]
        radius = hand.finger(finger).tip.radius
        assert abs(_torus_distance(centre) - radius) <= TOUCH, finger
        # it touches at the contact vertex: its centre is on the vertex's normal line
        v = vertices[vertex]
        ring = MAJOR * np.array([v[0], v[1], 0.0]) / np.hypot(v[0], v[1])
        normal = (v - ring) / MINOR
        assert np.linalg.norm(centre - (v + radius * normal)) <= TOUCH, finger


def test_the_rest_of_the_hand_is_clear() -> None:
    hand = demo_hand()
    poses = forward_kinematics(hand, hand.configuration(DEMO_HAND_JOINTS), DEMO_HAND_WRIST)[0]
    touching = {hand.finger(f).tip.link: hand.finger(f).tip for f in DEMO_HAND_FINGERS}
    for n, link in enumerate(hand.links):
        for shape in link.shapes:
            tip = touching.get(link.name)
            if tip is not None and shape.kind == "sphere":
                continue  # the fingertip sphere itself: it touches
            if shape.kind == "box":
                grid = [np.linspace(-h, h, 7) for h in shape.size]
                local = np.stack(np.meshgrid(*grid, indexing="ij"), -1).reshape(-1, 3)
                radius = 0.0
            else:
                half = shape.size[1] / 2 if len(shape.size) > 1 else 0.0
                local = np.stack([np.zeros(9), np.zeros(9), np.linspace(-half, half, 9)], -1)
                radius = shape.size[0]
            pose = poses[n] @ shape.pose
            points = local @ pose[:3, :3].T + pose[:3, 3]
            assert _torus_distance(points).min() - radius > 1e-3, (link.name, shape.kind)
            assert (points[:, 2] - radius).min() > -MINOR + 1e-3, (link.name, "table")
