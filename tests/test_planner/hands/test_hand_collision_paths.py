"""The fast path of planner.hands.check_hand (prefilter=True: bounds before fcl, the shapes that
keep their pose checked once, a fingertip sphere that is also its link's shape checked once)
against the plain path (prefilter=False: every shape and pair to fcl in every configuration):
the same verdicts and the same clearance, bit for bit, on the demo hand as a plan moves it
(three fingers placed and still, well or into the object and each other; the thumb moving;
seeded) and with every finger moving, including thumbs touching, barely apart from and pushed
into the surface."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from planner import Box, Plane
from planner.geometry.objects import torus1225
from planner.hands import (
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    HandCollisionOptions,
    HandCollisionReport,
    HandPose,
    check_hand,
    demo_hand,
    forward_kinematics,
    solve_ik,
)
from planner.hands.pose import link_shapes, skipped_pairs, touching_spheres

HAND = demo_hand()
POSE = HandPose(HAND, DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
THUMB = [HAND.joint_index(j) for j in HAND.finger("th").joints]


def _thumbs(
    mesh: trimesh.Trimesh, rng: np.random.Generator, k: int, base: dict[str, float]
) -> np.ndarray:
    """(k, dof) the demo pose changed by ``base`` (joint values that stay put in every row),
    the thumb moved: half uniform within its limits, half put by IK at surface points
    ``p + (r + offset) n``, the offsets from 2 mm in to 1 mm out, so many thumbs touch or
    nearly touch."""
    q = np.tile(HAND.configuration({**DEMO_HAND_JOINTS, **base}), (k, 1))
    half = k // 2
    q[:half, THUMB] = rng.uniform(HAND.lower[THUMB], HAND.upper[THUMB], (half, len(THUMB)))
    faces = rng.integers(0, len(mesh.faces), 20 * k)
    points = np.asarray(mesh.triangles_center)[faces]
    normals = np.asarray(mesh.face_normals)[faces]
    offsets = rng.choice([-0.002, -0.0006, 0.0, 0.0002, 0.001], len(faces))
    radius = HAND.finger("th").tip.radius
    targets = points + (radius + offsets)[:, None] * normals
    ik = solve_ik(HAND, "th", targets, base=POSE.q, wrist=POSE.wrist, rng_seed=1)
    placed = np.flatnonzero(ik.converged)[: k - half]
    assert len(placed) == k - half, "too few thumb targets reached"
    q[half:, THUMB] = ik.q[placed][:, THUMB]
    return q


def _report(mesh, q, obstacles, prefilter: bool) -> HandCollisionReport:
    return check_hand(
        link_shapes(HAND),
        forward_kinematics(HAND, q, POSE.wrist),
        mesh,
        obstacles,
        touching=touching_spheres(HAND, ("ff", "mf", "rf", "th")),
        skip_pairs=skipped_pairs(HAND),
        options=HandCollisionOptions(prefilter=prefilter),
    )


def _identical(a: HandCollisionReport, b: HandCollisionReport) -> None:
    for name in ("free", "object_hits", "obstacle_hits", "self_hits"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.array_equal(a.clearance, b.clearance)
    assert np.array_equal(a.tip_distances, b.tip_distances)


TABLE = Plane((0.0, 0.0, -0.02), (0.0, 0.0, 1.0))  # under the torus
WALL = Box((0.0, -0.2, 0.0), (0.3, 0.1, 0.3))  # beside the hand: the box obstacle's fcl path


#: the placed fingers as in the demo; the first finger curled into a fist (into the object and
#: the palm: fcl's box-capsule pair and object hits of links that stay put); the first and middle
#: fingers crossed and the ring finger pressed into the torus (capsule pairs that stay put)
BASES = {
    "demo": {},
    "fist": {"ff_1": 1.6, "ff_2": 1.7, "ff_3": 1.7},
    "crossed": {"ff_0": -0.47, "mf_0": 0.47, "rf_2": 1.7},
}


@pytest.mark.parametrize("base", BASES)
@pytest.mark.parametrize("obstacles", [[TABLE], [TABLE, WALL]], ids=["table", "table+wall"])
def test_the_fast_path_is_the_plain_path_as_a_plan_moves_the_thumb(base, obstacles) -> None:
    mesh = torus1225()
    rng = np.random.default_rng(7)
    q = _thumbs(mesh, rng, 200, BASES[base])
    fast = _report(mesh, q, obstacles, prefilter=True)
    plain = _report(mesh, q, obstacles, prefilter=False)
    _identical(fast, plain)
    # the batch is not trivial: thumbs in the object and touching; the demo has free rows
    thumb_links = [HAND.link_index(f"th_{part}") for part in ("proximal", "middle", "distal")]
    assert fast.object_hits[:, thumb_links].any()
    assert (np.abs(fast.tip_distances[:, -1]) < 1e-3).sum() > 20
    if base == "demo":
        assert 0 < fast.free.sum() < len(q)
    else:  # the links that stay put collide in every row
        assert not fast.free.any()


def test_the_fast_path_is_the_plain_path_with_every_finger_moving() -> None:
    mesh = torus1225()
    rng = np.random.default_rng(8)
    q = _thumbs(mesh, rng, 120, {})
    others = [i for i in range(HAND.dof) if i not in THUMB]
    moved = rng.random(len(q)) < 0.5  # half the rows: the other fingers bent a little too
    q[np.ix_(moved, others)] += rng.normal(0.0, 0.05, (int(moved.sum()), len(others)))
    q = np.clip(q, HAND.lower, HAND.upper)
    fast = _report(mesh, q, [TABLE], prefilter=True)
    plain = _report(mesh, q, [TABLE], prefilter=False)
    _identical(fast, plain)
    assert 0 < fast.free.sum() < len(q) and fast.self_hits.any()
