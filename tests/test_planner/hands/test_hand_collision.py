"""Tests of planner.hands.collision: whole-hand checks against the object, obstacles and itself.

Known answers on a 10 cm cube (box602: [-0.05, 0.05]^3) with shapes placed at distances worked
out by hand; invariance under a rigid motion; the clearance against independent computations
(the cube's exact distance function, brute-force closest points on the torus); bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from planner import demo_hand, forward_kinematics, load_hand
from planner.errors import InputError
from planner.geometry.collision import Box, Plane, inside_from_nearest
from planner.geometry.mesh import mesh_from_arrays
from planner.geometry.objects import box602, torus1225
from planner.hands import (
    HandCollisionOptions,
    HandCollisionReport,
    Shape,
    adjacent_pairs,
    check_hand,
)
from planner.hands.demo import demo_hand_path
from planner.hands.pose import link_shapes, skipped_pairs

CUBE = box602()
TOP = 0.05  # the cube's top face, z = 0.05


def _pose(t=(0.0, 0.0, 0.0), rot=None) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = np.eye(3) if rot is None else rot
    out[:3, 3] = t
    return out


def _rot(axis, angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _one(shape: Shape, pose: np.ndarray, mesh=CUBE, **kw) -> HandCollisionReport:
    """One link carrying one shape, in one configuration."""
    return check_hand([(0, shape)], pose[None, None], mesh, **kw)


SPHERE = Shape("sphere", (0.01,))
CUBELET = Shape("box", (0.01, 0.02, 0.005))
CAPSULE = Shape("capsule", (0.005, 0.04))
CYLINDER = Shape("cylinder", (0.006, 0.03))


# ----------------------------------------------------------------------------------------------
# against the object: known answers


@pytest.mark.parametrize("gap", [0.003, 0.0005])
def test_shapes_apart_from_the_cube_are_free_at_their_distance(gap: float) -> None:
    lying = _rot([0, 1, 0], math.pi / 2)  # capsule and cylinder along x, parallel to the face
    cases = [
        (SPHERE, _pose((0.01, -0.02, TOP + 0.01 + gap))),
        (CUBELET, _pose((0.0, 0.0, TOP + 0.005 + gap), _rot([0, 0, 1], 0.3))),
        (CAPSULE, _pose((0.0, 0.01, TOP + 0.005 + gap), lying)),
        (CYLINDER, _pose((0.0, 0.0, TOP + 0.006 + gap), lying)),
        (SPHERE, _pose((TOP + 0.01 + gap, 0.0, 0.0))),  # beside the +x face
    ]
    for shape, pose in cases:
        report = _one(shape, pose)
        assert report.free.tolist() == [True], shape.kind
        assert report.object_hits.tolist() == [[False]]
        assert report.clearance[0] == pytest.approx(gap, abs=1e-7), shape.kind


def test_a_sphere_beyond_a_corner_is_at_its_euclidean_distance() -> None:
    a = 0.01
    report = _one(SPHERE, _pose((TOP + a, TOP + a, TOP + a)))
    assert report.free.tolist() == [True]
    assert report.clearance[0] == pytest.approx(math.sqrt(3) * a - 0.01, abs=1e-7)


@pytest.mark.parametrize("depth", [0.002, 0.0004])
def test_shapes_pushed_into_a_face_collide_and_the_clearance_is_minus_the_depth(
    depth: float,
) -> None:
    lying = _rot([0, 1, 0], math.pi / 2)
    tilted = _rot([0, 1, 0], math.pi / 2 + 0.2)  # one end deeper: an end is sampled
    cases = [
        (SPHERE, _pose((0.01, -0.02, TOP + 0.01 - depth)), depth),
        (CAPSULE, _pose((0.0, 0.01, TOP + 0.005 - depth), lying), depth),
        (CAPSULE, _pose((0.0, 0.01, TOP + 0.005 + 0.02 * math.sin(0.2) - depth), tilted), depth),
        (CUBELET, _pose((0.0, 0.0, TOP + 0.005 - depth)), 0.0),  # no depth for a box: 0
        (CYLINDER, _pose((0.0, 0.0, TOP + 0.006 - depth), lying), 0.0),
    ]
    for shape, pose, expected in cases:
        report = _one(shape, pose)
        assert report.free.tolist() == [False], shape.kind
        assert report.object_hits.tolist() == [[True]]
        assert report.clearance[0] == pytest.approx(-expected, abs=1e-7), shape.kind


def test_a_shape_wholly_inside_the_object_collides() -> None:
    report = _one(Shape("sphere", (0.005,)), _pose((0.0, 0.0, 0.01)))
    assert report.object_hits.tolist() == [[True]]
    # it is 0.05 - 0.01 - 0.005 = 35 mm from the top face, so at least 35 mm deep
    assert report.clearance[0] == pytest.approx(-0.035, abs=1e-7)
    assert _one(CUBELET, _pose((0.01, 0.0, -0.02))).object_hits.tolist() == [[True]]


def _wedge(angle_deg: float = 30.0) -> trimesh.Trimesh:
    """A prism along y (|y| <= 0.05) whose cross-section is a triangle with a sharp apex of
    ``angle_deg`` at the origin, opening towards +x (6 cm long)."""
    half = math.radians(angle_deg) / 2
    section = [(0.0, 0.0), (0.06 * math.cos(half), 0.06 * math.sin(half))]
    section.append((section[1][0], -section[1][1]))
    vertices = [(x, y, z) for y in (-0.05, 0.05) for x, z in section]
    faces = [[0, 1, 2], [3, 5, 4], [0, 3, 4], [0, 4, 1], [0, 2, 5], [0, 5, 3], [1, 4, 5], [1, 5, 2]]
    wedge = trimesh.Trimesh(vertices, faces, process=True)
    trimesh.repair.fix_normals(wedge)
    assert wedge.is_watertight and wedge.volume > 0
    return wedge


def test_outside_a_sharp_edge_is_outside() -> None:
    """Beyond a 30 degree edge, the nearest point is on the edge and the normal of either face
    there may point away from the query: the edge's pseudonormal decides."""
    wedge = _wedge()
    ball = Shape("sphere", (0.001,))
    poses = []
    for y in np.linspace(-0.04, 0.04, 9):
        for deg in (110.0, 130.0, 150.0, 170.0, 190.0, 210.0, 230.0, 250.0):  # around the apex
            a = math.radians(deg)
            poses.append(_pose((0.004 * math.cos(a), y, 0.004 * math.sin(a))))
    report = check_hand([(0, ball)], np.array(poses)[:, None], wedge)
    assert report.free.all()
    np.testing.assert_allclose(report.clearance, 0.003, atol=1e-9)
    inside = check_hand([(0, ball)], _pose((0.02, 0.0, 0.0))[None, None], wedge)
    assert inside.object_hits.tolist() == [[True]]
    # the side test itself, given either face at the edge (check_hand skips points outside
    # the object's bounding box, as these are)
    points = np.array([p[:3, 3] for p in poses])
    on_edge = points * np.array([0.0, 1.0, 0.0])  # the apex line, x = z = 0
    for face in np.flatnonzero(np.abs(wedge.face_normals[:, 1]) < 0.5):
        corners = wedge.vertices[wedge.faces[face]]
        if np.sum(np.abs(corners[:, [0, 2]]).sum(axis=1) < 1e-12) == 2:  # on the apex
            faces = np.full(len(points), face)
            assert not inside_from_nearest(wedge, points, on_edge, faces).any()
            assert inside_from_nearest(
                wedge, on_edge + np.array([0.01, 0.0, 0.0]), on_edge, faces
            ).all()


def _plate_on_a_base() -> trimesh.Trimesh:
    """A 2 mm plate 40 mm above a base slab (top at z = 0), covering x < 0."""
    base = trimesh.creation.box(extents=(0.2, 0.2, 0.02))
    base.apply_translation((0.0, 0.0, -0.01))
    plate = trimesh.creation.box(extents=(0.1, 0.2, 0.002))
    plate.apply_translation((-0.05, 0.0, 0.04))
    out = trimesh.util.concatenate([base, plate])
    assert isinstance(out, trimesh.Trimesh)
    return out


def test_a_capsule_through_a_thin_wall_collides_beside_it_is_free() -> None:
    mesh = _plate_on_a_base()
    rod = Shape("capsule", (0.003, 0.03))  # axis z from 25 to 55 mm, through the plate
    through = _one(rod, _pose((-0.05, 0.0, 0.04)), mesh)
    assert through.object_hits.tolist() == [[True]]
    # 10 mm beyond the plate's edge at x = 0: 10 - 3 mm from the plate's side
    beside = _one(rod, _pose((0.01, 0.0, 0.04)), mesh)
    assert beside.free.tolist() == [True]
    assert beside.clearance[0] == pytest.approx(0.007, abs=1e-7)


# ----------------------------------------------------------------------------------------------
# touching fingertips

R = 0.008  # fingertip radius
#: a distal phalanx: a capsule along the link's z whose lower end cap is the fingertip sphere
PHALANX = Shape("capsule", (R, 0.03), _pose((0.0, 0.0, 0.015)))
TIP = {0: ((0.0, 0.0, 0.0), R)}


def _tip_at(height: float, x: float = 0.0, rot=None) -> np.ndarray:
    """The fingertip's centre ``height`` above the cube's top face."""
    return _pose((x, 0.0, TOP + height), rot)


@pytest.mark.parametrize(
    "push, free",
    [(0.0, True), (0.03 * R, True), (0.049 * R, True), (0.06 * R, False), (0.3 * R, False)],
)
def test_a_fingertip_may_be_pushed_in_by_the_tolerance_not_beyond(push: float, free: bool) -> None:
    report = _one(PHALANX, _tip_at(R - push), touching=TIP)
    assert report.free.tolist() == [free]
    assert report.object_hits.tolist() == [[not free]]
    assert report.touching_links.tolist() == [0]
    assert report.tip_distances[0, 0] == pytest.approx(-push, abs=1e-7)
    assert report.clearance.tolist() == [np.inf]  # no link that is not touching


def test_the_tolerance_is_an_option() -> None:
    pose = _tip_at(R - 0.08 * R)
    assert _one(PHALANX, pose, touching=TIP).free.tolist() == [False]
    wider = HandCollisionOptions(touch_tolerance=0.1)
    assert _one(PHALANX, pose, touching=TIP, options=wider).free.tolist() == [True]


def test_the_same_link_not_touching_collides() -> None:
    assert _one(PHALANX, _tip_at(R - 0.03 * R)).free.tolist() == [False]


def test_a_fingertip_hovering_is_not_lifted_and_shows_its_gap() -> None:
    report = _one(PHALANX, _tip_at(R + 0.002), touching=TIP)
    assert report.free.tolist() == [True]
    assert report.tip_distances[0, 0] == pytest.approx(0.002, abs=1e-7)


def test_the_rest_of_a_touching_link_still_collides() -> None:
    # the tip on the face; the phalanx tilted 100 degrees from upright points sideways and
    # 10 degrees down: 20 mm along it, short of the cube's edge, it is 3.5 mm lower, into the
    # face by more than the lift (0.05 R)
    tilt = _rot([0, 1, 0], math.radians(100.0))
    report = _one(PHALANX, _tip_at(R, x=0.03, rot=tilt), touching=TIP)
    assert report.object_hits.tolist() == [[True]]
    upright = _one(PHALANX, _tip_at(R, x=0.03), touching=TIP)
    assert upright.free.tolist() == [True]


def _floor_and_wall() -> trimesh.Trimesh:
    """A floor slab (top at z = 0) with a wall on it for x in [0.05, 0.1]."""
    floor = trimesh.creation.box(extents=(0.2, 0.2, 0.02))
    floor.apply_translation((0.0, 0.0, -0.01))
    wall = trimesh.creation.box(extents=(0.05, 0.2, 0.1))
    wall.apply_translation((0.075, 0.0, 0.05))
    out = trimesh.util.concatenate([floor, wall])
    assert isinstance(out, trimesh.Trimesh)
    return out


def test_a_fingertip_in_a_concave_corner_collides_with_the_wall_beside_it() -> None:
    mesh = _floor_and_wall()
    near = _one(PHALANX, _pose((0.05 - 0.7 * R, 0.0, R)), mesh, touching=TIP)
    assert near.object_hits.tolist() == [[True]]
    away = _one(PHALANX, _pose((0.05 - 1.2 * R, 0.0, R)), mesh, touching=TIP)
    assert away.free.tolist() == [True]


def test_the_clearance_is_that_of_the_links_not_touching() -> None:
    palm = Shape("box", (0.03, 0.03, 0.01))
    poses = np.stack([_tip_at(R), _pose((0.0, 0.0, TOP + 0.045))])[None]
    report = check_hand([(0, PHALANX), (1, palm)], poses, CUBE, touching=TIP, skip_pairs=[(0, 1)])
    assert report.free.tolist() == [True]
    assert report.clearance[0] == pytest.approx(0.035, abs=1e-7)  # 45 - 10 mm


# ----------------------------------------------------------------------------------------------
# against itself


def _crossing(skip=()) -> HandCollisionReport:
    """Links 0 and 2 carry capsules crossing at right angles above the cube."""
    rod = Shape("capsule", (0.004, 0.06))
    along_x = _pose((0.0, 0.0, 0.2), _rot([0, 1, 0], math.pi / 2))
    along_y = _pose((0.0, 0.0, 0.205), _rot([1, 0, 0], math.pi / 2))
    spare = _pose((0.0, 0.0, 0.5))  # link 1, no shape
    poses = np.stack([along_x, spare, along_y])[None]
    return check_hand([(0, rod), (2, rod)], poses, CUBE, skip_pairs=skip)


def test_crossing_capsules_on_links_that_are_not_adjacent_collide() -> None:
    report = _crossing(skip=adjacent_pairs([-1, 0, 1]))
    assert report.free.tolist() == [False]
    assert report.self_pairs(0) == [(0, 2)]
    assert report.self_hits[0, 2, 0] and not report.self_hits[0].diagonal().any()
    assert not report.object_hits.any() and not report.obstacle_hits.any()


def test_the_same_pair_skipped_is_free() -> None:
    assert _crossing(skip=[(2, 0)]).free.tolist() == [True]
    assert _crossing(skip=adjacent_pairs([-1, 0, 0])).free.tolist() == [True]
    assert _crossing(skip=adjacent_pairs([-1, 2, 0])).free.tolist() == [True]
    assert _crossing(skip=adjacent_pairs([-1, 0, 1])).free.tolist() == [False]


def test_adjacent_pairs_of_a_tree() -> None:
    assert adjacent_pairs([-1, 0, 1, 0, 3]) == ((0, 1), (0, 3), (1, 2), (3, 4))
    assert adjacent_pairs([2, 2, -1]) == ((0, 2), (1, 2))
    assert adjacent_pairs(np.zeros(0, dtype=int)) == ()


@pytest.mark.parametrize("gap, hit", [(0.001, False), (-0.001, True)])
def test_a_box_and_a_capsule_on_two_links(gap: float, hit: bool) -> None:
    box = Shape("box", (0.02, 0.02, 0.01))
    rod = Shape("capsule", (0.004, 0.03))
    lying = _rot([0, 1, 0], math.pi / 2)
    poses = np.stack([_pose((0, 0, 0.2)), _pose((0, 0, 0.2 + 0.01 + 0.004 + gap), lying)])[None]
    for prefilter in (True, False):
        options = HandCollisionOptions(prefilter=prefilter)
        report = check_hand([(0, box), (1, rod)], poses, CUBE, options=options)
        assert report.self_hits[0, 0, 1] == hit


# ----------------------------------------------------------------------------------------------
# obstacles

TABLE = Plane((0.0, 0.0, -0.05), (0.0, 0.0, 1.0))  # the cube rests on it


@pytest.mark.parametrize("gap, hit", [(0.0005, False), (-0.0005, True)])
def test_shapes_on_a_table_beside_the_cube(gap: float, hit: bool) -> None:
    turn = _rot([1, 2, 3], 0.7)
    corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * CUBELET.size
    lowest = (corners @ turn.T)[:, 2].min()
    cases = [
        (SPHERE, _pose((0.1, 0.0, -0.05 + 0.01 + gap))),
        (CAPSULE, _pose((0.1, 0.0, -0.05 + 0.005 + 0.02 + gap))),  # upright
        (CUBELET, _pose((0.1, 0.0, -0.05 - lowest + gap), turn)),
    ]
    for shape, pose in cases:
        report = _one(shape, pose, obstacles=[TABLE])
        assert report.obstacle_hits.tolist() == [[hit]], shape.kind
        assert not report.object_hits.any()


def test_resting_on_a_table_is_free() -> None:
    table = Plane((0.0, 0.0, -0.125), (0.0, 0.0, 1.0))  # binary fractions: distances exact
    ball = Shape("sphere", (0.125,))
    assert _one(ball, _pose((0.5, 0.0, 0.0)), obstacles=table).free.tolist() == [True]
    assert _one(ball, _pose((0.5, 0.0, -(2.0**-20))), obstacles=table).free.tolist() == [False]


def test_plane_heights_match_the_lowest_sampled_point() -> None:
    """Every kind against a tilted plane, cross-checked by points sampled on the shape."""
    rng = np.random.default_rng(7)
    plane = Plane((0.0, 0.0, -0.2), (0.3, -0.2, 1.0))
    cyl = trimesh.creation.cylinder(radius=0.006, height=0.03, sections=256)
    mesh_shape = Shape("mesh", (), vertices=cyl.vertices, faces=cyl.faces)
    for shape, solid in [
        (CUBELET, trimesh.creation.box(extents=2 * np.array(CUBELET.size))),
        (CYLINDER, cyl),
        (mesh_shape, cyl),
        (CAPSULE, trimesh.creation.capsule(height=0.04, radius=0.005, count=[64, 64])),
    ]:
        points = np.asarray(solid.vertices)
        for _ in range(5):
            pose = _pose(
                np.array([0.3, 0.0, -0.2]) + rng.uniform(-0.02, 0.02, 3), _random_rotation(rng)
            )
            lowest = ((points @ pose[:3, :3].T + pose[:3, 3] - plane.point) @ plane.normal).min()
            above = pose.copy()
            above[:3, 3] += (1e-4 - lowest) * plane.normal
            below = pose.copy()
            below[:3, 3] += (-1e-4 - lowest) * plane.normal
            assert _one(shape, above, obstacles=plane).obstacle_hits.tolist() == [[False]]
            assert _one(shape, below, obstacles=plane).obstacle_hits.tolist() == [[True]]


@pytest.mark.parametrize("prefilter", [True, False])
def test_shapes_against_a_box_obstacle(prefilter: bool) -> None:
    wall = Box((0.2, 0.0, 0.0), (0.02, 0.2, 0.2))  # x in [0.19, 0.21]
    options = HandCollisionOptions(prefilter=prefilter)
    for shape, reach in [(SPHERE, 0.01), (CUBELET, 0.01), (CYLINDER, 0.006)]:
        for gap, hit in [(0.001, False), (-0.001, True)]:
            pose = _pose((0.19 - reach - gap, 0.0, 0.0))
            report = _one(shape, pose, obstacles=[wall, TABLE], options=options)
            assert report.obstacle_hits.tolist() == [[hit]], (shape.kind, gap)


# ----------------------------------------------------------------------------------------------
# a whole random hand: invariance and cross-checks


def _random_hand(rng: np.random.Generator, n_links: int = 8):
    kinds = [SPHERE, CUBELET, CAPSULE, CYLINDER, Shape("capsule", (0.006, 0.02))]
    shapes = []
    for link in range(n_links):
        for _ in range(int(rng.integers(1, 3))):
            base = kinds[int(rng.integers(len(kinds)))]
            local = _pose(rng.uniform(-0.01, 0.01, 3), _random_rotation(rng))
            shapes.append((link, Shape(base.kind, base.size, local)))
    return shapes


def _random_poses(rng: np.random.Generator, k: int, n_links: int, spread: float) -> np.ndarray:
    """k configurations of a hand of n_links: a wrist at a random pose (its origin up to
    ``spread`` from the object's centre), link j 40 mm apart on a 4-wide grid in the wrist's
    frame, each turned at random."""
    poses = np.empty((k, n_links, 4, 4))
    for i in range(k):
        direction = rng.normal(size=3)
        wrist = _pose(
            direction / np.linalg.norm(direction) * rng.uniform(0.04, spread),
            _random_rotation(rng),
        )
        for j in range(n_links):
            offset = (0.04 * (j % 4), 0.04 * (j // 4), 0.0)
            poses[i, j] = wrist @ _pose(offset, _random_rotation(rng))
    return poses


def _same(a: HandCollisionReport, b: HandCollisionReport, atol: float = 1e-6) -> None:
    for name in ("free", "object_hits", "obstacle_hits", "self_hits"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    np.testing.assert_allclose(a.clearance, b.clearance, atol=atol)
    np.testing.assert_allclose(a.tip_distances, b.tip_distances, atol=atol)


def test_a_rigid_motion_of_object_and_hand_changes_nothing() -> None:
    rng = np.random.default_rng(11)
    shapes = _random_hand(rng)
    poses = _random_poses(rng, 60, 8, 0.2)
    touching = {3: ((0.0, 0.0, 0.0), 0.006)}
    skip = adjacent_pairs([-1, 0, 1, 2, 0, 4, 5, 6])
    table = Plane((0.0, 0.0, -0.1), (0.0, 0.0, 1.0))
    before = check_hand(shapes, poses, CUBE, [table], touching, skip)
    assert 5 < before.free.sum() < 55 and before.self_hits.any() and before.obstacle_hits.any()
    motion = _pose(rng.uniform(-0.3, 0.3, 3), _random_rotation(rng))
    moved_mesh = CUBE.copy()
    moved_mesh.apply_transform(motion)
    moved_table = Plane(motion[:3, :3] @ table.point + motion[:3, 3], motion[:3, :3] @ table.normal)
    after = check_hand(shapes, motion @ poses, moved_mesh, [moved_table], touching, skip)
    _same(before, after, atol=1e-5)  # GJK (capsules, cylinders): micrometres


def test_each_configuration_of_a_batch_is_checked_as_if_alone() -> None:
    """k configurations with several touching fingertips: row i of the batch is what row i
    alone gives (a fingertip's centres once came out in (fingertip, configuration) order, so
    a batch checked each configuration's tips at another configuration's places)."""
    rng = np.random.default_rng(3)
    shapes = _random_hand(rng)
    poses = _random_poses(rng, 12, 8, 0.08)
    touching = {3: ((0.0, 0.0, 0.0), 0.006), 5: ((0.0, 0.0, 0.01), 0.008)}
    skip = adjacent_pairs([-1, 0, 1, 2, 0, 4, 5, 6])
    batch = check_hand(shapes, poses, CUBE, (), touching, skip)
    assert 0 < batch.free.sum() < 12
    for i in range(len(poses)):
        alone = check_hand(shapes, poses[i : i + 1], CUBE, (), touching, skip)
        assert alone.free[0] == batch.free[i], i
        assert np.array_equal(alone.object_hits[0], batch.object_hits[i]), i
        np.testing.assert_allclose(alone.tip_distances[0], batch.tip_distances[i], atol=1e-9)
        np.testing.assert_allclose(alone.clearance[0], batch.clearance[i], atol=1e-9)


def test_the_prefilter_changes_no_verdict_and_no_clearance() -> None:
    rng = np.random.default_rng(5)
    shapes = _random_hand(rng)
    poses = _random_poses(rng, 80, 8, 0.2)
    wall = Box((0.0, 0.1, 0.0), (0.3, 0.02, 0.3))
    args = (shapes, poses, torus1225(), [wall], {2: ((0.0, 0.0, 0.0), 0.005)}, [(0, 1)])
    on = check_hand(*args, options=HandCollisionOptions(prefilter=True))
    off = check_hand(*args, options=HandCollisionOptions(prefilter=False))
    assert 0 < on.free.sum() < 80
    _same(on, off, atol=0.0)


def _cube_distance(points: np.ndarray) -> np.ndarray:
    q = np.abs(points) - TOP
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)


def test_the_clearance_of_spheres_is_the_cubes_exact_distance() -> None:
    rng = np.random.default_rng(3)
    k = 200
    poses = _random_poses(rng, k, 3, 0.12)
    shapes = [(j, Shape("sphere", (0.004 + 0.002 * j,))) for j in range(3)]
    report = check_hand(shapes, poses, CUBE, skip_pairs=[(0, 1), (0, 2), (1, 2)])
    exact = (_cube_distance(poses[:, :, :3, 3]) - (0.004 + 0.002 * np.arange(3))).min(axis=1)
    apart = exact > 0
    assert 50 < apart.sum() < k
    np.testing.assert_allclose(report.clearance[apart], exact[apart], atol=1e-7)
    assert np.array_equal(report.free, apart)
    # pushed in: minus the depth, which for a sphere under a face is exact
    np.testing.assert_allclose(
        report.clearance[~apart & (exact > -0.003)], exact[~apart & (exact > -0.003)], atol=2e-4
    )


def _torus_distance(points: np.ndarray, major: float = 0.05, minor: float = 0.02) -> np.ndarray:
    ring = np.hypot(points[:, 0], points[:, 1]) - major
    return np.hypot(ring, points[:, 2]) - minor


def _closest_distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Distance from each point to the mesh surface, brute force over every triangle."""
    tri = np.asarray(mesh.triangles)
    out = np.empty(len(points))
    for i, p in enumerate(points):
        nearest = trimesh.triangles.closest_point(tri, np.repeat(p[None], len(tri), axis=0))
        out[i] = np.linalg.norm(nearest - p, axis=1).min()
    return out


def test_the_clearance_of_boxes_and_capsules_on_the_torus_matches_sampled_points() -> None:
    """fcl's distance against brute-force closest points on the mesh (trimesh) from points
    sampled densely on each shape's surface (the 40 nearest to the smooth torus): the sampled
    minimum is at least the true one, and within the sampling step of it."""
    torus = torus1225()
    rng = np.random.default_rng(9)
    solids = {
        "box": trimesh.creation.box(extents=2 * np.array(CUBELET.size)),
        "capsule": trimesh.creation.capsule(height=0.04, radius=0.005, count=[24, 24]),
    }
    checked = 0
    for shape in (CUBELET, CAPSULE):
        samples = trimesh.sample.sample_surface_even(solids[shape.kind], 1500, seed=1)[0]
        for pose in _random_poses(rng, 12, 1, 0.1)[:, 0]:
            report = _one(shape, pose, torus)
            if not report.free[0]:
                continue
            placed = samples @ pose[:3, :3].T + pose[:3, 3]
            nearest = placed[np.argsort(_torus_distance(placed))[:40]]
            sampled = _closest_distance(torus, nearest).min()
            assert report.clearance[0] <= sampled + 1e-5  # GJK: micrometres
            assert report.clearance[0] >= sampled - 2e-3
            checked += 1
    assert checked >= 8


# ----------------------------------------------------------------------------------------------
# input


def _good() -> dict:
    return {
        "shapes": [(0, SPHERE), (1, CAPSULE)],
        "link_poses": np.stack([_pose((0, 0, 0.2)), _pose((0, 0, 0.3))])[None],
        "mesh": CUBE,
    }


def _bad_pose(kind: str) -> np.ndarray:
    poses = _good()["link_poses"].copy()
    if kind == "nan":
        poses[0, 1, 0, 3] = np.nan
    elif kind == "scaled":
        poses[0, 1, :3, :3] *= 1.01
    elif kind == "mirrored":
        poses[0, 1, :3, :3] = np.diag([1.0, 1.0, -1.0])
    elif kind == "projective":
        poses[0, 1, 3, 0] = 0.1
    return poses


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("link_poses", np.zeros((1, 2, 3, 4)), r"link_poses: expected shape \(k, L, 4, 4\)"),
        ("link_poses", np.zeros((2, 4, 4)), r"link_poses: expected shape"),
        ("link_poses", "poses", r"link_poses: expected a \(k, L, 4, 4\) array"),
        ("link_poses", _bad_pose("nan"), r"link_poses: expected finite values; configuration 0"),
        ("link_poses", _bad_pose("scaled"), r"link_poses: expected rigid transforms"),
        ("link_poses", _bad_pose("mirrored"), r"link_poses: expected rigid transforms"),
        ("link_poses", _bad_pose("projective"), r"link_poses: expected rigid transforms"),
        ("shapes", [(2, SPHERE)], r"shapes: item 0: link 2 out of range for 2 links"),
        ("shapes", [(-1, SPHERE)], r"shapes: item 0: link -1 out of range"),
        ("shapes", [(0, "sphere")], r"shapes: expected \(link index, Shape\) items"),
        ("shapes", [(True, SPHERE)], r"shapes: item 0: expected an integer link"),
        ("shapes", SPHERE, r"shapes: expected a sequence"),
        ("mesh", "cube.stl", r"mesh: expected a trimesh.Trimesh"),
        ("obstacles", ["table"], r"obstacles\[0\]: expected a Plane or a Box; got str"),
        ("touching", {5: ((0, 0, 0), 0.01)}, r"touching: link 5 out of range for 2 links"),
        ("touching", {0: ((0, 0), 0.01)}, r"touching: expected shape \(3,\)"),
        ("touching", {0: ((0, 0, 0), -0.01)}, r"touching: expected a finite number > 0"),
        ("touching", {0: ((0, 0, np.nan), 0.01)}, r"touching: expected finite values"),
        ("touching", [0], r"touching: expected a mapping"),
        ("skip_pairs", [(0, 2)], r"skip_pairs: expected pairs of link indices below 2"),
        ("skip_pairs", [(0, 1, 1)], r"skip_pairs: expected pairs"),
        ("skip_pairs", 3, r"skip_pairs: expected link index pairs"),
        ("options", {"touch_tolerance": 0.1}, r"options: expected a HandCollisionOptions"),
    ],
)
def test_bad_input_names_its_field(field: str, value, match: str) -> None:
    args = _good()
    args[field] = value
    with pytest.raises(InputError, match=match) as info:
        check_hand(**args)
    assert info.value.field.split("[")[0] == field  # an item's error names it: obstacles[0]


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"touch_tolerance": 1.0}, "options.touch_tolerance"),
        ({"touch_tolerance": -0.1}, "options.touch_tolerance"),
        ({"touch_tolerance": math.nan}, "options.touch_tolerance"),
        ({"prefilter": 1}, "options.prefilter"),
        ({"colliding_clearance": "no"}, "options.colliding_clearance"),
    ],
)
def test_bad_options(kw: dict, match: str) -> None:
    with pytest.raises(InputError, match=match):
        HandCollisionOptions(**kw)


@pytest.mark.parametrize("parents", [[0], [-1, 5], [-2, 0], [[-1, 0]], [-1.0, 0.0]])
def test_bad_parents(parents) -> None:
    with pytest.raises(InputError, match="parents"):
        adjacent_pairs(parents)


def test_a_mesh_info_is_its_mesh_and_the_report_is_read_only() -> None:
    info = mesh_from_arrays(np.asarray(CUBE.vertices), np.asarray(CUBE.faces))
    pose = _pose((0.0, 0.0, TOP + 0.01 + 0.002))
    report = _one(SPHERE, pose, info)
    assert report.clearance[0] == pytest.approx(0.002, abs=1e-7)
    for name in ("free", "object_hits", "obstacle_hits", "self_hits", "clearance"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(report, name)[0] = 0


def test_an_open_mesh_detects_crossings_only() -> None:
    """Without a closed surface there is no inside: a shape crossing the surface collides, one
    wholly within the cube's five remaining faces does not (documented)."""
    top = np.flatnonzero(CUBE.face_normals[:, 2] > 0.9)
    open_box = trimesh.Trimesh(CUBE.vertices, np.delete(CUBE.faces, top, axis=0), process=False)
    assert not open_box.is_watertight
    assert _one(SPHERE, _pose((0.0, 0.0, -TOP)), open_box).object_hits.tolist() == [[True]]
    assert _one(SPHERE, _pose((0.0, 0.0, 0.0)), open_box).object_hits.tolist() == [[False]]


def test_no_configuration_gives_empty_answers() -> None:
    report = check_hand([(0, SPHERE)], np.zeros((0, 1, 4, 4)), CUBE, touching={0: ((0, 0, 0), R)})
    assert report.free.shape == (0,) and report.self_hits.shape == (0, 1, 1)
    assert report.tip_distances.shape == (0, 1)


def _self_hits_of_the_demo_hand(hand, q: np.ndarray) -> np.ndarray:
    """(k, L, L) the link pairs in collision with each other in each configuration (the object
    far away)."""
    far = trimesh.creation.box((0.01, 0.01, 0.01))
    far.apply_translation((5.0, 5.0, 5.0))
    report = check_hand(
        link_shapes(hand), forward_kinematics(hand, q), far, skip_pairs=skipped_pairs(hand)
    )
    return np.array(report.self_hits)


@pytest.mark.parametrize("how", ["mjcf", "srdf"])
def test_the_pairs_a_model_excludes_are_not_checked(tmp_path: Path, how: str) -> None:
    """The demo hand pressed into itself at random configurations collides with itself; its
    colliding link pairs excluded (an MJCF ``<contact><exclude>``, or an SRDF
    ``<disable_collisions>`` beside the URDF) are no longer checked, the others still are."""
    hand = demo_hand()
    q = np.random.default_rng(0).uniform(hand.lower, hand.upper, (200, hand.dof))
    hits = _self_hits_of_the_demo_hand(hand, q)
    row = int(np.flatnonzero(hits.any(axis=(1, 2)))[0])
    names = [link.name for link in hand.links]
    pairs = sorted(
        {(names[a], names[b]) for a, b in zip(*np.nonzero(hits[row]), strict=True) if a < b}
    )
    assert pairs
    if how == "mjcf":
        text = demo_hand_path("mjcf").read_text()
        ex = "".join(f'<exclude body1="{a}" body2="{b}"/>' for a, b in pairs)
        path = tmp_path / "hand.xml"
        path.write_text(text.replace("</mujoco>", f"<contact>{ex}</contact></mujoco>"))
        excluding = load_hand(path)
    else:
        srdf = tmp_path / "hand.srdf"
        body = "".join(
            f'<disable_collisions link1="{b}" link2="{a}" reason="Test"/>' for a, b in pairs
        )
        srdf.write_text(f'<robot name="demo_hand">{body}</robot>')
        excluding = load_hand(demo_hand_path("urdf"), srdf=srdf)
    assert excluding.excluded == tuple(pairs)
    after = _self_hits_of_the_demo_hand(excluding, q)
    assert not after[row].any()
    for a, b in pairs:  # those pairs only: every other pair is as before
        i, j = names.index(a), names.index(b)
        hits[:, i, j] = hits[:, j, i] = False
    assert np.array_equal(after, hits)


def test_exclusions_naming_no_link_are_refused(tmp_path: Path) -> None:
    srdf = tmp_path / "hand.srdf"
    srdf.write_text('<robot name="x"><disable_collisions link1="palm" link2="nope"/></robot>')
    with pytest.raises(InputError, match="no link 'nope'") as info:
        load_hand(demo_hand_path("urdf"), srdf=srdf)
    assert info.value.field == "srdf"
    with pytest.raises(InputError) as info:
        load_hand(demo_hand_path("urdf"), srdf=tmp_path / "missing.srdf")
    assert info.value.field == "srdf"
    path = tmp_path / "hand.xml"
    text = demo_hand_path("mjcf").read_text()
    path.write_text(
        text.replace("</mujoco>", '<contact><exclude body1="palm"/></contact></mujoco>')
    )
    with pytest.raises(InputError, match="body1 and body2") as info:
        load_hand(path)
    assert info.value.field == "path"
