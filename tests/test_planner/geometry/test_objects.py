"""Tests of the benchmark objects."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
import trimesh

from planner.errors import InputError
from planner.geometry.objects import benchmark_objects, box602, cylinder, icosphere642, torus1225

EXPECTED_COUNTS = {"box602": 602, "torus1225": 1225, "icosphere642": 642, "cylinder546": 546}


@pytest.fixture(scope="module")
def objects() -> dict[str, trimesh.Trimesh]:
    return benchmark_objects()


def test_benchmark_objects_order_and_counts(objects: dict[str, trimesh.Trimesh]) -> None:
    assert list(objects) == list(EXPECTED_COUNTS)
    for name, mesh in objects.items():
        assert len(mesh.vertices) == EXPECTED_COUNTS[name], name


@pytest.mark.parametrize("name", list(EXPECTED_COUNTS))
def test_watertight_outward_and_centred(objects: dict[str, trimesh.Trimesh], name: str) -> None:
    mesh = objects[name]
    assert mesh.is_watertight
    assert mesh.is_winding_consistent
    assert mesh.volume > 0.0
    assert mesh.is_volume
    # Every vertex is used, none is duplicated, no face is degenerate.
    assert len(np.unique(mesh.faces)) == len(mesh.vertices)
    assert len(np.unique(np.round(mesh.vertices, 12), axis=0)) == len(mesh.vertices)
    assert mesh.area_faces.min() > 1e-8
    # Centred at the origin, which is the centre of mass (the torus's odd 35-fold grid is not
    # mirror symmetric in x, so its bounds are not symmetric, but its centroid is at the origin).
    np.testing.assert_allclose(mesh.vertices.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(mesh.center_mass, 0.0, atol=1e-12)


@pytest.mark.parametrize("name", ["box602", "icosphere642", "cylinder546"])
def test_convex_objects_have_outward_vertex_normals(
    objects: dict[str, trimesh.Trimesh], name: str
) -> None:
    mesh = objects[name]
    assert np.all(np.einsum("ij,ij->i", mesh.vertex_normals, mesh.vertices) > 0.0)
    assert mesh.euler_number == 2


def test_torus_vertex_normals_point_away_from_the_tube_axis(
    objects: dict[str, trimesh.Trimesh],
) -> None:
    mesh = objects["torus1225"]
    v = mesh.vertices
    ring = np.column_stack([v[:, :2], np.zeros(len(v))])
    ring *= 0.05 / np.linalg.norm(ring, axis=1, keepdims=True)  # nearest point of the centre line
    assert np.all(np.einsum("ij,ij->i", mesh.vertex_normals, v - ring) > 0.0)
    assert mesh.euler_number == 0


def test_volumes_match_the_analytic_shapes(objects: dict[str, trimesh.Trimesh]) -> None:
    assert objects["box602"].volume == pytest.approx(0.1**3, rel=1e-12)
    # Inscribed polyhedra: slightly smaller than the smooth shapes.
    smooth = {
        "torus1225": 2 * math.pi**2 * 0.05 * 0.02**2,
        "icosphere642": 4 / 3 * math.pi * 0.05**3,
        "cylinder546": math.pi * 0.03**2 * 0.1,
    }
    for name, volume in smooth.items():
        assert 0.98 * volume < objects[name].volume < volume, name


def test_box_vertices_form_the_11_grid() -> None:
    mesh = box602(size=0.2)
    coords = np.unique(np.round(mesh.vertices, 12))
    np.testing.assert_allclose(coords, np.linspace(-0.1, 0.1, 11), atol=1e-12)
    # Every vertex lies on the surface of the cube.
    assert np.all(np.isclose(np.abs(mesh.vertices).max(axis=1), 0.1))
    assert len(mesh.faces) == 1200


def test_torus_grid_radii() -> None:
    mesh = torus1225(major=0.1, minor=0.03)
    v = mesh.vertices
    tube = np.hypot(np.hypot(v[:, 0], v[:, 1]) - 0.1, v[:, 2])
    np.testing.assert_allclose(tube, 0.03, atol=1e-12)


def test_cylinder_vertex_count_formula() -> None:
    mesh = cylinder(segments=12, side_rings=4, cap_rings=2)
    assert len(mesh.vertices) == 12 * (4 + 2 * 2) + 2
    assert mesh.is_watertight and mesh.volume > 0.0
    bare = cylinder(segments=5, side_rings=2, cap_rings=0)
    assert len(bare.vertices) == 12 and bare.is_watertight and bare.volume > 0.0


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: box602(size=0.0), "size"),
        (lambda: torus1225(major=0.02, minor=0.05), "minor"),
        (lambda: icosphere642(radius=-1.0), "radius"),
        (lambda: cylinder(segments=2), "segments"),
        (lambda: cylinder(height=math.nan), "height"),
    ],
)
def test_invalid_sizes_raise(make: Callable[[], trimesh.Trimesh], field: str) -> None:
    with pytest.raises(InputError) as info:
        make()
    assert info.value.field == field


def test_scaled_objects_scale() -> None:
    small, big = icosphere642(radius=0.05), icosphere642(radius=0.5)
    np.testing.assert_allclose(big.vertices, 10.0 * small.vertices, rtol=1e-12)
