"""The fast path of planner.hands.check_hand (prefilter=True: bounds before fcl, the shapes that
keep their pose checked once, a fingertip sphere that is also its link's shape checked once)
against the plain path (prefilter=False: every shape and pair to fcl in every configuration):
the same verdicts and the same clearance, bit for bit, on the demo hand as a plan moves it
(three fingers placed and still, well or into the object and each other; the thumb moving;
seeded) and with every finger moving, including thumbs touching, barely apart from and pushed
into the surface."""

from __future__ import annotations

import fcl
import numpy as np
import pytest
import trimesh

from planner import Box, Plane
from planner.geometry.collision import mesh_collision_object
from planner.geometry.objects import torus1225
from planner.hands import (
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    HandCollisionOptions,
    HandCollisionReport,
    HandPose,
    Shape,
    check_hand,
    demo_hand,
    forward_kinematics,
    solve_ik,
)
from planner.hands.collision import _face_tree, _Pieces, _surface_bounds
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


def test_the_surface_bound_is_below_the_distance_and_near_it() -> None:
    """The bound that keeps a shape from fcl's collision test: never above fcl's distance from
    the shape to the surface, and, on a fine mesh, within the bound's own slack of it (so a
    bound that is too loose or too tight fails here)."""
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=0.05)  # faces about 1.2 mm
    rng = np.random.default_rng(4)
    shapes = [
        (0, Shape("sphere", (0.008,))),
        (0, Shape("capsule", (0.006, 0.04))),
        (0, Shape("box", (0.01, 0.004, 0.02))),
        (0, Shape("sphere", (0.0002,))),
    ]
    pieces = _Pieces.build(shapes, {})
    k = 300
    world = np.tile(np.eye(4), (k, len(shapes), 1, 1))
    for i in range(k):
        for s in range(3):
            direction = rng.normal(size=3)
            q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
            world[i, s, :3, :3] = q * np.sign(np.linalg.det(q))
            world[i, s, :3, 3] = direction / np.linalg.norm(direction) * rng.uniform(0.055, 0.1)
    # small spheres touching a vertex (or nearly), where the nearest centroid is farthest
    # from the nearest surface point: the bound's worst case
    vertices = np.asarray(mesh.vertices)[rng.integers(0, len(mesh.vertices), k)]
    lift = 0.0002 + rng.uniform(0.0, 0.00005, k)
    world[:, 3, :3, 3] = vertices * (1.0 + lift / 0.05)[:, None]
    near = np.ones((k, len(shapes)), dtype=bool)
    bound = _surface_bounds(mesh, world, pieces, near, np.zeros(len(shapes), dtype=bool))
    target = mesh_collision_object(mesh)
    request = fcl.DistanceRequest()
    dist = np.empty((k, len(shapes)))
    for i in range(k):
        for s in range(len(shapes)):
            rot, t = world[i, s, :3, :3], world[i, s, :3, 3]
            obj = fcl.CollisionObject(pieces.geometries[s], fcl.Transform(rot, t))
            dist[i, s] = max(fcl.distance(obj, target, request, fcl.DistanceResult()), 0.0)
    assert np.all(bound <= dist + 1e-9)
    _, spread = _face_tree(mesh)
    assert spread < 1.5e-3
    # a sphere's bound is its centre's distance to the nearest centroid less the spread:
    # within twice the spread of the true distance
    assert np.all(bound[:, [0, 3]] >= dist[:, [0, 3]] - 2 * spread)
    assert np.all(dist[:, 3] < 1e-4)
    # a capsule's covering spheres add at most an eighth of its radius
    assert np.all(bound[:, 1] >= dist[:, 1] - 2 * spread - 0.006 / 8 - 1e-9)
    assert (bound > 0).mean() > 0.5


@pytest.mark.parametrize("prefilter", [True, False])
def test_without_the_colliding_clearance_only_colliding_rows_change(prefilter: bool) -> None:
    mesh = torus1225()
    q = _thumbs(mesh, np.random.default_rng(9), 200, {})
    args = (
        link_shapes(HAND),
        forward_kinematics(HAND, q, POSE.wrist),
        mesh,
        [TABLE, WALL],
        touching_spheres(HAND, ("ff", "mf", "rf", "th")),
        skipped_pairs(HAND),
    )
    full = check_hand(*args, options=HandCollisionOptions(prefilter=prefilter))
    options = HandCollisionOptions(prefilter=prefilter, colliding_clearance=False)
    cheap = check_hand(*args, options=options)
    for name in ("free", "object_hits", "obstacle_hits", "self_hits", "tip_distances"):
        assert np.array_equal(getattr(full, name), getattr(cheap, name)), name
    assert np.array_equal(full.clearance[full.free], cheap.clearance[full.free])
    assert 0 < full.free.sum() < len(q)
    assert np.all(cheap.clearance[~full.free] == 0.0)
    assert (full.clearance[~full.free] < 0.0).any()  # thumbs crossing the torus: depths
