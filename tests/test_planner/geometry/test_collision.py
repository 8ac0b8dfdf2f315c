"""Tests of planner.geometry.collision: finger checks against the object, fixed fingers and
obstacles."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from planner.errors import InputError
from planner.geometry.collision import Box, CollisionReport, FingerModel, Plane, check_fingers
from planner.geometry.mesh import mesh_from_arrays

R = 0.01  # finger radius, metres
FINGER = FingerModel(radius=R, length=0.05)
NONE = np.zeros((0, 3))
UP = np.array([[0.0, 0.0, 1.0]])


def _box(extents=(0.1, 0.1, 0.1), center=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=extents)
    box.apply_translation(center)
    return box


def _single(mesh, point, normal, finger=FINGER, obstacles=(), **kw) -> CollisionReport:
    return check_fingers(mesh, NONE, NONE, [point], [normal], finger, obstacles, **kw)


def _box_samples(mesh: trimesh.Trimesh, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    points, faces = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return points, mesh.face_normals[faces]


# ----------------------------------------------------------------------------------------------
# against the object


def test_finger_on_top_face_is_free() -> None:
    report = _single(_box(), [0.0, 0.0, 0.05], [0.0, 0.0, 1.0])
    assert report.collision_free.tolist() == [True]
    assert report.object_ok.tolist() == [True]
    assert report.clearance.tolist() == [np.inf]  # nothing to keep clear of


def test_every_sampled_face_point_of_a_convex_object_is_free() -> None:
    box = _box()
    points, normals = _box_samples(box, 300, seed=3)
    report = check_fingers(box, NONE, NONE, points, normals, FINGER)
    assert report.object_ok.all()
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    points, normals = _box_samples(sphere, 300, seed=4)
    assert check_fingers(sphere, NONE, NONE, points, normals, FINGER).object_ok.all()


def test_finger_on_a_convex_edge_with_bisector_normal_is_free() -> None:
    normal = np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)
    assert _single(_box(), [0.05, 0.0, 0.05], normal).object_ok.tolist() == [True]


def test_normal_tilted_within_tolerance_is_free_beyond_it_collides() -> None:
    def tilted(deg: float) -> list[float]:
        a = np.radians(deg)
        return [np.sin(a), 0.0, np.cos(a)]

    # the lifted sphere's centre is (1 + 0.05) r cos(tilt) above the face
    assert _single(_box(), [0.0, 0.0, 0.05], tilted(15.0)).object_ok.tolist() == [True]
    assert _single(_box(), [0.0, 0.0, 0.05], tilted(25.0)).object_ok.tolist() == [False]


def test_approach_into_the_object_collides() -> None:
    box = _box()
    inward = _single(box, [0.0, 0.0, 0.05], [0.0, 0.0, 1.0], candidate_approach=[[0, 0, -1.0]])
    assert inward.object_ok.tolist() == [False]
    tilted = _single(box, [0.0, 0.0, 0.05], [0.0, 0.0, 1.0], candidate_approach=[[1, 0, 1.0]])
    assert tilted.object_ok.tolist() == [True]


def _floor_and_wall() -> trimesh.Trimesh:
    """A floor slab (top at z = 0) with a wall standing on it for x in [0.05, 0.1]."""
    floor = _box((0.2, 0.2, 0.02), (0.0, 0.0, -0.01))
    wall = _box((0.05, 0.2, 0.1), (0.075, 0.0, 0.05))
    both = trimesh.util.concatenate([floor, wall])
    assert isinstance(both, trimesh.Trimesh)
    return both


def test_concave_corner_collides() -> None:
    mesh = _floor_and_wall()
    points = [[0.045, 0.0, 0.0], [0.039, 0.0, 0.0], [0.03, 0.0, 0.0], [0.05, 0.0, 0.0]]
    normals = [[0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0], [-1.0, 0.0, 1.0]]
    report = check_fingers(mesh, NONE, NONE, points, normals, FINGER)
    # 5 mm and 11 mm from the wall (r = 10 mm, lifted by 0.5 mm: only the first reaches it),
    # 20 mm from the wall, and in the inner corner itself
    assert report.object_ok.tolist() == [False, True, True, False]
    # on the wall's face, low down: the fingertip reaches into the floor
    wall_low = _single(mesh, [0.05, 0.0, 0.005], [-1.0, 0.0, 0.0])
    wall_high = _single(mesh, [0.05, 0.0, 0.05], [-1.0, 0.0, 0.0])
    assert wall_low.object_ok.tolist() == [False]
    assert wall_high.object_ok.tolist() == [True]


def test_link_through_a_thin_wall_collides() -> None:
    base = _box((0.2, 0.2, 0.02), (0.0, 0.0, -0.01))
    # a 2 mm plate 40 mm above the base, covering x < 0
    plate = _box((0.1, 0.2, 0.002), (-0.05, 0.0, 0.04))
    mesh = trimesh.util.concatenate([base, plate])
    assert isinstance(mesh, trimesh.Trimesh)
    finger = FingerModel(radius=R, length=0.1)
    points = [[-0.05, 0.0, 0.0], [0.05, 0.0, 0.0]]
    report = check_fingers(mesh, NONE, NONE, points, [[0, 0, 1.0]] * 2, finger)
    assert report.object_ok.tolist() == [False, True]
    # a short finger fits under the plate: tip 0..20 mm, link to 20 + 15 = 35 mm < 39 mm
    short = check_fingers(mesh, NONE, NONE, points, [[0, 0, 1.0]] * 2, FingerModel(R, 0.015))
    assert short.object_ok.tolist() == [True, True]


def test_bare_sphere_finger() -> None:
    finger = FingerModel(radius=R, length=0.0)
    assert _single(_box(), [0.0, 0.0, 0.05], [0, 0, 1.0], finger=finger).object_ok.tolist() == [
        True
    ]
    corner = _single(_floor_and_wall(), [0.045, 0, 0], [0, 0, 1.0], finger=finger)
    assert corner.object_ok.tolist() == [False]


def test_mesh_info_accepted() -> None:
    box = _box()
    info = mesh_from_arrays(box.vertices, box.faces)
    report = _single(info, [0.0, 0.0, 0.05], [0.0, 0.0, 1.0])
    assert report.collision_free.tolist() == [True]


# ----------------------------------------------------------------------------------------------
# against obstacles


def test_table_above_the_bottom_kills_candidates_under_it() -> None:
    box = _box()
    height = -0.02
    table = Plane(point=[0.0, 0.0, height], normal=[0.0, 0.0, 1.0])
    points, normals = _box_samples(box, 400, seed=11)
    report = check_fingers(box, NONE, NONE, points, normals, FINGER, [table])
    below = points[:, 2] < height
    assert below.sum() > 50
    assert not report.collision_free[below].any()
    assert not report.obstacles_ok[below].any()
    # candidates whose whole finger stays above the table are clear of it
    clear_of_table = (points[:, 2] > height + R) & (normals[:, 2] > -0.5)
    assert clear_of_table.sum() > 50
    assert report.obstacles_ok[clear_of_table].all()
    # the distance is the lower end of the finger above the table
    lowest = np.minimum(points[:, 2] + R * normals[:, 2], points[:, 2] + (R + 0.05) * normals[:, 2])
    np.testing.assert_allclose(report.obstacle_distances[:, 0], lowest - R - height, atol=1e-12)


def test_clearance_to_a_plane_is_analytic() -> None:
    table = Plane(point=[0.0, 0.0, -0.55], normal=[0.0, 0.0, 2.0])  # 0.5 below the bottom
    report = _single(_box(), [0.0, 0.0, 0.05], [0.0, 0.0, 1.0], obstacles=[table])
    # the finger's lowest point is its contact, z = 0.05
    assert report.clearance[0] == pytest.approx(0.6, abs=1e-12)
    assert report.collision_free.tolist() == [True]
    # a finger pointing down at the table from the bottom face
    down = _single(_box(), [0.0, 0.0, -0.05], [0.0, 0.0, -1.0], obstacles=[table])
    assert down.clearance[0] == pytest.approx(0.5 - 2 * R - 0.05, abs=1e-12)


def test_box_obstacle_distance_is_analytic() -> None:
    lid = Box(center=[0.0, 0.0, 0.2], extents=[0.1, 0.1, 0.02])  # bottom at z = 0.19
    report = _single(_box(), [0.0, 0.0, 0.05], [0.0, 0.0, 1.0], obstacles=[lid])
    # link axis ends at z = 0.05 + r + L = 0.11
    assert report.clearance[0] == pytest.approx(0.19 - 0.11 - R, abs=1e-9)
    side = Box(center=[0.2, 0.0, 0.0], extents=[0.1, 0.1, 0.1])  # face at x = 0.15
    report = _single(_box(), [0.05, 0.0, 0.0], [1.0, 0.0, 0.0], obstacles=[side])
    assert report.clearance[0] == pytest.approx(0.15 - 0.11 - R, abs=1e-9)
    # a corner of the box obstacle, off the axis: distance to the nearest axis point
    corner = Box(center=[0.1, 0.1, 0.2], extents=[0.1, 0.1, 0.1])  # corner at (0.05, 0.05, 0.15)
    report = _single(_box(), [0.0, 0.0, 0.05], [0.0, 0.0, 1.0], obstacles=[corner])
    expected = np.linalg.norm([0.05, 0.05, 0.15 - 0.11]) - R
    assert report.clearance[0] == pytest.approx(expected, abs=1e-9)


def test_link_through_a_box_obstacle() -> None:
    shelf = Box(center=[0.0, 0.0, 0.09], extents=[0.05, 0.05, 0.01])
    report = _single(_box(), [0.0, 0.0, 0.05], [0.0, 0.0, 1.0], obstacles=[shelf])
    assert report.obstacles_ok.tolist() == [False]
    assert report.object_ok.tolist() == [True]
    assert report.clearance[0] < 0
    # deepest point: the axis passes through the shelf's centre, 5 mm from its top and bottom
    assert report.clearance[0] == pytest.approx(-0.005 - R, abs=1e-9)


def test_required_clearance() -> None:
    table = Plane(point=[0.0, 0.0, -0.06], normal=[0.0, 0.0, 1.0])
    point, normal = [0.05, 0.0, -0.04], [1.0, 0.0, 0.0]  # side face, 20 mm above the table
    gap = 0.02 - R
    ok = _single(_box(), point, normal, FingerModel(R, 0.05, clearance=gap - 1e-6), [table])
    tight = _single(_box(), point, normal, FingerModel(R, 0.05, clearance=gap + 1e-6), [table])
    assert ok.obstacles_ok.tolist() == [True]
    assert tight.obstacles_ok.tolist() == [False]
    assert ok.clearance[0] == pytest.approx(gap, abs=1e-12)


# ----------------------------------------------------------------------------------------------
# against fixed fingers


def test_two_fingers_at_the_same_point_collide() -> None:
    point, normal = [[0.0, 0.0, 0.05]], [[0.0, 0.0, 1.0]]
    report = check_fingers(_box(), point, normal, point, normal, FINGER)
    assert report.fingers_ok.tolist() == [False]
    assert report.collision_free.tolist() == [False]
    assert report.object_ok.tolist() == [True]
    assert report.finger_distances[0, 0] == pytest.approx(-2 * R)
    assert report.fixed_ok.tolist() == [True]


def test_finger_distances_are_analytic() -> None:
    box = _box()
    fixed_p = [[0.05, 0.0, 0.0], [0.0, 0.0, -0.05]]
    fixed_n = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]
    cand_p = [[0.0, 0.0, 0.05], [0.05, 0.0, 0.015]]
    cand_n = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]
    report = check_fingers(box, fixed_p, fixed_n, cand_p, cand_n, FINGER)
    # top finger axis (0,0,.06)-(0,0,.11); side finger axis (.06,0,0)-(.11,0,0)
    np.testing.assert_allclose(
        report.finger_distances,
        [[0.06 * np.sqrt(2) - 2 * R, 0.12 - 2 * R], [0.015 - 2 * R, np.hypot(0.06, 0.075) - 2 * R]],
        atol=1e-12,
    )
    assert report.fingers_ok.tolist() == [True, False]
    assert report.clearance[0] == pytest.approx(0.06 * np.sqrt(2) - 2 * R)
    np.testing.assert_allclose(report.fixed_clearance, [0.06 * np.sqrt(2) - 2 * R] * 2)


def test_parallel_links_side_by_side() -> None:
    fixed = [[0.0, 0.0, 0.05]]
    cand = [[0.03, 0.0, 0.05]]
    up = [[0.0, 0.0, 1.0]]
    report = check_fingers(_box(), fixed, up, cand, up, FingerModel(R, 0.05, clearance=0.005))
    assert report.finger_distances[0, 0] == pytest.approx(0.01)
    assert report.fingers_ok.tolist() == [True]
    report = check_fingers(_box(), fixed, up, cand, up, FingerModel(R, 0.05, clearance=0.011))
    assert report.fingers_ok.tolist() == [False]


# ----------------------------------------------------------------------------------------------
# the fixed fingers themselves


def test_fixed_fingers_checked_against_obstacles_object_and_each_other() -> None:
    mesh = _floor_and_wall()
    table = Plane(point=[0.0, 0.0, -0.015], normal=[0.0, 0.0, 1.0])
    fixed_p = [
        [0.0, 0.0, 0.0],  # floor top, free
        [0.045, 0.05, 0.0],  # against the wall
        [0.1, 0.0, -0.018],  # floor's side face, below the table
        [-0.005, 0.0, 0.0],  # 5 mm from the first one
    ]
    fixed_n = [[0, 0, 1.0], [0, 0, 1.0], [1.0, 0, 0], [0, 0, 1.0]]
    report = check_fingers(mesh, fixed_p, fixed_n, [[-0.05, 0.05, 0.0]], UP, FINGER, [table])
    assert report.fixed_ok.tolist() == [False, False, False, False]
    assert report.collision_free.tolist() == [True]
    text = "\n".join(report.warnings)
    assert "fixed finger 1 penetrates the object" in text
    assert "fixed finger 2 is" in text and "from obstacle 0 (Plane)" in text
    assert "fixed fingers 0 and 3 are -0.015 m apart" in text
    assert report.fixed_clearance[3] == pytest.approx(-0.015)


def test_report_shapes_and_frozen() -> None:
    box = _box()
    points, normals = _box_samples(box, 7, seed=1)
    obstacles: list[Plane | Box] = [
        Plane([0, 0, -0.05], [0, 0, 1]),
        Box([0.5, 0, 0], [0.1, 0.1, 0.1]),
    ]
    report = check_fingers(box, points[:2], normals[:2], points, normals, FINGER, obstacles)
    assert report.collision_free.shape == (7,) and report.collision_free.dtype == bool
    assert report.clearance.shape == (7,)
    assert report.finger_distances.shape == (7, 2)
    assert report.obstacle_distances.shape == (7, 2)
    assert report.fixed_ok.shape == (2,)
    np.testing.assert_array_equal(
        report.collision_free, report.object_ok & report.fingers_ok & report.obstacles_ok
    )
    with pytest.raises(dataclasses.FrozenInstanceError):
        report.clearance = np.zeros(7)  # type: ignore[misc]


def test_no_candidates() -> None:
    report = check_fingers(_box(), UP * 0.05, UP, NONE, NONE, FINGER)
    assert report.collision_free.shape == (0,)
    assert report.finger_distances.shape == (0, 1)
    assert report.fixed_ok.tolist() == [True]


def test_seeded_batch_is_reproducible() -> None:
    box = _box()
    points, normals = _box_samples(box, 200, seed=5)
    obstacles = [Plane([0, 0, -0.03], [0, 0, 1])]
    a = check_fingers(box, points[:3], normals[:3], points, normals, FINGER, obstacles)
    b = check_fingers(box, points[:3], normals[:3], points, normals, FINGER, obstacles)
    np.testing.assert_array_equal(a.collision_free, b.collision_free)
    np.testing.assert_array_equal(a.clearance, b.clearance)


# ----------------------------------------------------------------------------------------------
# input errors


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"radius": 0.0, "length": 0.1}, r"^finger.radius: expected a finite number > 0; got 0.0"),
        ({"radius": float("nan"), "length": 0.1}, r"^finger.radius: expected a finite number > 0"),
        ({"radius": "a", "length": 0.1}, r"^finger.radius: expected a number > 0; got 'a'"),
        ({"radius": 0.01, "length": -1.0}, r"^finger.length: expected a finite number >= 0"),
        ({"radius": 0.01, "length": None}, r"^finger.length: expected a number >= 0; got None"),
        (
            {"radius": 0.01, "length": 0.1, "clearance": -0.1},
            r"^finger.clearance: expected a finite number >= 0",
        ),
        (
            {"radius": 0.01, "length": 0.1, "touch_tolerance": 1.0},
            r"^finger.touch_tolerance: expected a fraction in \[0, 1\); got 1.0",
        ),
    ],
)
def test_bad_finger(kwargs: dict, match: str) -> None:
    with pytest.raises(InputError, match=match):
        FingerModel(**kwargs)


def test_bad_obstacle_geometry() -> None:
    with pytest.raises(InputError, match=r"^plane.normal: expected a non-zero vector"):
        Plane([0, 0, 0], [0, 0, 0])
    with pytest.raises(InputError, match=r"^plane.point: expected shape \(3,\); got \(2,\)"):
        Plane([0, 0], [0, 0, 1])
    with pytest.raises(InputError, match=r"^box.extents: expected side lengths > 0; got"):
        Box([0, 0, 0], [0.1, 0.0, 0.1])
    with pytest.raises(InputError, match=r"^box.center: expected finite values"):
        Box([0, np.nan, 0], [0.1, 0.1, 0.1])


def test_plane_normal_is_normalised_and_read_only() -> None:
    plane = Plane([0, 0, 1], [0, 0, 5])
    np.testing.assert_allclose(plane.normal, [0, 0, 1])
    with pytest.raises(ValueError, match="read-only"):
        plane.normal[0] = 1.0


def test_bad_check_arguments() -> None:
    box = _box()
    p, n = [[0.0, 0.0, 0.05]], [[0.0, 0.0, 1.0]]
    with pytest.raises(InputError, match=r"^mesh: expected a trimesh.Trimesh or a MeshInfo; got"):
        check_fingers("box", NONE, NONE, p, n, FINGER)  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"^mesh: expected a mesh with faces"):
        check_fingers(trimesh.Trimesh(), NONE, NONE, p, n, FINGER)
    with pytest.raises(InputError, match=r"^finger: expected a FingerModel; got float"):
        check_fingers(box, NONE, NONE, p, n, 0.01)  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"^obstacles\[0\]: expected a Plane or a Box; got tuple"):
        check_fingers(box, NONE, NONE, p, n, FINGER, [(0, 0, 1)])  # type: ignore[list-item]
    with pytest.raises(InputError, match=r"^obstacles: expected a sequence of Plane or Box; got"):
        check_fingers(box, NONE, NONE, p, n, FINGER, 3)  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"^candidate_points: expected shape \(n, 3\)"):
        check_fingers(box, NONE, NONE, [[0.0, 0.0]], n, FINGER)
    with pytest.raises(InputError, match=r"^candidate_normals: expected 1 rows to match"):
        check_fingers(box, NONE, NONE, p, n * 2, FINGER)
    with pytest.raises(InputError, match=r"^candidate_normals: expected non-zero normals"):
        check_fingers(box, NONE, NONE, p, [[0.0, 0.0, 0.0]], FINGER)
    with pytest.raises(InputError, match=r"^fixed_points: expected finite values"):
        check_fingers(box, [[np.inf, 0, 0]], n, p, n, FINGER)
    with pytest.raises(InputError, match=r"^fixed_normals: expected 1 rows to match"):
        check_fingers(box, p, NONE, p, n, FINGER)
    with pytest.raises(InputError, match=r"^fixed_approach: expected 1 rows"):
        check_fingers(box, p, n, p, n, FINGER, fixed_approach=n * 2)
    with pytest.raises(InputError, match=r"^candidate_approach: expected non-zero normals"):
        check_fingers(box, NONE, NONE, p, n, FINGER, candidate_approach=[[0, 0, 0]])


def test_single_obstacle_and_empty_lists_accepted() -> None:
    table = Plane([0, 0, -0.05], [0, 0, 1])
    report = check_fingers(_box(), [], [], [[0.0, 0.0, 0.05]], [[0.0, 0.0, 1.0]], FINGER, table)  # type: ignore[arg-type]
    assert report.obstacle_distances.shape == (1, 1)
