"""Tests of the Ferrari-Canny L1 epsilon."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest
from scipy.spatial import QhullError
from scipy.spatial.transform import Rotation

import planner.closure.hull as hull
from planner.closure.classic import hull_force_closure
from planner.closure.quality import Epsilon, QualityStatus, epsilon_of_wrenches, ferrari_canny
from planner.closure.wrenches import primitive_wrenches
from planner.errors import InputError
from planner.geometry.objects import icosphere642

ORIGIN = np.zeros(3)
TETRAHEDRON = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / math.sqrt(3.0)


def tetra_kwargs(**over: Any) -> dict[str, Any]:
    kwargs: dict[str, Any] = {
        "points": 0.05 * TETRAHEDRON,
        "normals": TETRAHEDRON,
        "friction": 0.5,
        "cone_edges": 6,
        "center": ORIGIN,
        "torque_scale": 0.05,
    }
    kwargs.update(over)
    return kwargs


def random_fc_grasp(seed: int, avoid_x: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Four icosphere vertices forming a force-closure grasp with mu = 0.5 (seeded search).

    With ``avoid_x``, no normal is within the cone ``|n . x| >= 0.9`` where the tangent convention
    switches to the y axis.
    """
    mesh = icosphere642()
    rng = np.random.default_rng(seed)
    while True:
        idx = rng.choice(len(mesh.vertices), size=4, replace=False)
        if avoid_x and np.any(np.abs(mesh.vertex_normals[idx, 0]) >= 0.85):
            continue
        eps = ferrari_canny(
            mesh.vertices[idx],
            mesh.vertex_normals[idx],
            friction=0.5,
            cone_edges=6,
            center=ORIGIN,
            torque_scale=0.05,
        )
        if eps.force_closure and eps.value > 0.02:
            return np.array(mesh.vertices[idx]), np.array(mesh.vertex_normals[idx])


def test_hypercube_epsilon_is_one() -> None:
    cube = np.array(list(itertools.product([-1.0, 1.0], repeat=6)))
    eps = epsilon_of_wrenches(cube)
    assert isinstance(eps, Epsilon)
    assert eps.value == pytest.approx(1.0, abs=1e-12)
    assert eps.force_closure
    assert eps.status is QualityStatus.OK
    assert eps.torque_scale is None


def test_tetrahedral_grasp_epsilon_is_hull_distance() -> None:
    eps = ferrari_canny(**tetra_kwargs())
    assert eps.status is QualityStatus.OK
    assert eps.force_closure
    assert eps.torque_scale == 0.05
    w = primitive_wrenches(0.05 * TETRAHEDRON, TETRAHEDRON, 0.5, 6, ORIGIN, 0.05).reshape(-1, 6)
    assert eps.value == pytest.approx(hull_force_closure(w).distance, rel=1e-12)
    assert eps.value > 0.0
    # The force parts are unit vectors, so the hull's support along a pure force direction is at
    # most 1, and so is the epsilon.
    assert eps.value < 1.0


def test_not_force_closure_gives_zero_with_ok_status() -> None:
    points = np.array([[0.01, 0.0, 0.05], [-0.01, 0.01, 0.05], [0.0, -0.02, 0.05]])
    normals = np.tile([0.0, 0.0, 1.0], (3, 1))
    eps = ferrari_canny(**tetra_kwargs(points=points, normals=normals))
    assert eps.value == 0.0
    assert not eps.force_closure
    assert eps.status is QualityStatus.OK


def test_pinch_is_rank_deficient_with_zero() -> None:
    points = np.array([[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0]])
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    eps = ferrari_canny(**tetra_kwargs(points=points, normals=normals))
    assert eps.value == 0.0
    assert not eps.force_closure
    assert eps.status is QualityStatus.RANK_DEFICIENT


def test_qhull_failure_is_not_a_zero(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(points: np.ndarray, qhull_options: str | None = None) -> None:
        raise QhullError("QH6271 simulated")

    monkeypatch.setattr(hull, "ConvexHull", broken)
    eps = ferrari_canny(**tetra_kwargs())
    assert eps.status is QualityStatus.QHULL_ERROR
    assert math.isnan(eps.value)
    assert not eps.force_closure
    assert "QH6271" in eps.message


def test_epsilon_invariant_under_contact_order() -> None:
    points, normals = random_fc_grasp(3)
    base = ferrari_canny(**tetra_kwargs(points=points, normals=normals))
    for perm in itertools.permutations(range(4)):
        p = list(perm)
        eps = ferrari_canny(**tetra_kwargs(points=points[p], normals=normals[p]))
        assert eps.value == pytest.approx(base.value, rel=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_epsilon_invariant_under_rotation_about_x(seed: int) -> None:
    # Rotations about x preserve the tangent-frame convention t1 = unit(n_in x x) for normals away
    # from the x axis (near it the convention uses the y axis, which does not rotate along), so the
    # linearised cones rotate rigidly with the grasp and the epsilon is exactly invariant.
    points, normals = random_fc_grasp(10 + seed, avoid_x=True)
    rng = np.random.default_rng(seed)
    center = rng.normal(scale=0.005, size=3)
    base = ferrari_canny(**tetra_kwargs(points=points, normals=normals, center=center))
    rot = Rotation.from_rotvec([rng.uniform(-np.pi, np.pi), 0.0, 0.0]).as_matrix()
    eps = ferrari_canny(
        **tetra_kwargs(points=points @ rot.T, normals=normals @ rot.T, center=rot @ center)
    )
    assert eps.value == pytest.approx(base.value, rel=1e-9)
    # ... and translations too.
    shift = rng.normal(size=3)
    moved = ferrari_canny(
        **tetra_kwargs(points=points + shift, normals=normals, center=center + shift)
    )
    assert moved.value == pytest.approx(base.value, rel=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_epsilon_of_wrenches_invariant_under_any_rotation(seed: int) -> None:
    # A rigid rotation R maps each wrench (f, tau) to (R f, R tau): an orthogonal map of R^6, which
    # preserves distances, hence the epsilon, whatever the rotation.
    points, normals = random_fc_grasp(20 + seed)
    w = primitive_wrenches(points, normals, 0.5, 6, ORIGIN, 0.05).reshape(-1, 6)
    rot = Rotation.random(random_state=seed).as_matrix()
    block = np.zeros((6, 6))
    block[:3, :3] = rot
    block[3:, 3:] = rot
    assert epsilon_of_wrenches(w @ block.T).value == pytest.approx(
        epsilon_of_wrenches(w).value, rel=1e-9
    )


def test_general_rotation_changes_epsilon_only_through_linearisation() -> None:
    # For a general rotation the cone edges' phase about each normal changes (the tangent
    # convention is fixed in the object frame), so only approximate invariance holds; it tightens
    # as the cones get finer.
    points, normals = random_fc_grasp(5)
    rot = Rotation.random(random_state=11).as_matrix()
    for m, rel in ((8, 0.1), (32, 0.01)):
        base = ferrari_canny(**tetra_kwargs(points=points, normals=normals, cone_edges=m))
        eps = ferrari_canny(
            **tetra_kwargs(points=points @ rot.T, normals=normals @ rot.T, cone_edges=m)
        )
        assert eps.value == pytest.approx(base.value, rel=rel)


@pytest.mark.parametrize("scale", [0.1, 3.0, 40.0])
def test_epsilon_invariant_under_scaling_object_and_torque_scale(scale: float) -> None:
    points, normals = random_fc_grasp(4)
    center = np.array([0.001, -0.002, 0.0005])
    base = ferrari_canny(**tetra_kwargs(points=points, normals=normals, center=center))
    eps = ferrari_canny(
        **tetra_kwargs(
            points=scale * points, normals=normals, center=scale * center, torque_scale=0.05 * scale
        )
    )
    assert eps.value == pytest.approx(base.value, rel=1e-9)
    assert eps.torque_scale == pytest.approx(0.05 * scale)


def test_normals_are_normalised() -> None:
    base = ferrari_canny(**tetra_kwargs())
    eps = ferrari_canny(**tetra_kwargs(normals=3.0 * TETRAHEDRON))
    assert eps.value == pytest.approx(base.value, rel=1e-12)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("friction", 0.0),
        ("friction", -0.3),
        ("friction", math.nan),
        ("cone_edges", 2),
        ("cone_edges", 4.0),
        ("torque_scale", 0.0),
        ("center", np.zeros(2)),
        ("center", np.array([0.0, math.inf, 0.0])),
        ("points", np.full((4, 3), math.nan)),
        ("points", np.zeros((4, 2))),
        ("points", np.zeros((1, 3))),
        ("normals", TETRAHEDRON[:3]),
        ("normals", np.zeros((4, 3))),
    ],
)
def test_invalid_arguments_name_the_field(field: str, value: Any) -> None:
    with pytest.raises(InputError) as info:
        ferrari_canny(**tetra_kwargs(**{field: value}))
    assert info.value.field == field


def test_epsilon_of_wrenches_validates() -> None:
    with pytest.raises(InputError) as info:
        epsilon_of_wrenches(np.zeros((8, 3)))
    assert info.value.field == "wrenches"


def test_epsilon_is_frozen() -> None:
    eps = ferrari_canny(**tetra_kwargs())
    with pytest.raises(AttributeError):
        eps.value = 2.0  # type: ignore[misc]
