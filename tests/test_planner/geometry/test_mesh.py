"""Tests of planner.geometry.mesh: loading, cleaning, repairs, measurements and every error path."""

from __future__ import annotations

import dataclasses
import struct
from pathlib import Path

import numpy as np
import pytest
import trimesh

from planner.errors import InputError
from planner.geometry.mesh import FILE_TYPES, MeshInfo, load_mesh, mesh_from_arrays

# trimesh exporter name -> the file type load_mesh is given
EXPORTS = {
    "stl": "stl",
    "stl_ascii": "stl",
    "obj": "obj",
    "ply": "ply",
    "off": "off",
    "glb": "glb",
}


def _box(extents: tuple[float, float, float] = (0.1, 0.1, 0.1)) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=extents)


def _export(mesh: trimesh.Trimesh, exporter: str) -> bytes:
    data = mesh.export(file_type=exporter)
    return data.encode() if isinstance(data, str) else bytes(data)


def _tetra() -> tuple[np.ndarray, np.ndarray]:
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float) * 0.1
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return vertices, faces


# ----------------------------------------------------------------------------------------------
# round trips


@pytest.mark.parametrize("exporter", sorted(EXPORTS))
@pytest.mark.parametrize("shape", ["box", "icosphere"], ids=lambda s: s)
def test_format_round_trip(exporter: str, shape: str) -> None:
    mesh = _box() if shape == "box" else trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    info = load_mesh(_export(mesh, exporter), file_type=EXPORTS[exporter])
    assert info.mesh.vertices.shape == mesh.vertices.shape
    assert info.mesh.faces.shape == mesh.faces.shape
    assert info.watertight and info.winding_consistent and not info.normals_fixed
    assert info.volume == pytest.approx(mesh.volume, rel=1e-5)
    np.testing.assert_allclose(info.center_of_mass, mesh.center_mass, atol=1e-6)
    assert info.warnings == ()


@pytest.mark.parametrize("suffix", [".stl", ".STL", ".obj", ".ply", ".off", ".glb"])
def test_load_from_path_uses_suffix(tmp_path: Path, suffix: str) -> None:
    exporter = suffix.lower().lstrip(".")
    path = tmp_path / f"box{suffix}"
    path.write_bytes(_export(_box(), exporter))
    info = load_mesh(path)
    assert len(info.mesh.vertices) == 8 and len(info.mesh.faces) == 12
    assert load_mesh(str(path)).volume == pytest.approx(1e-3)


def test_explicit_file_type_overrides_suffix(tmp_path: Path) -> None:
    path = tmp_path / "box.dat"
    path.write_bytes(_export(_box(), "obj"))
    assert len(load_mesh(path, file_type="OBJ").mesh.faces) == 12
    assert len(load_mesh(path, file_type=".obj").mesh.faces) == 12


def test_bytearray_and_memoryview_accepted() -> None:
    data = _export(_box(), "stl")
    assert len(load_mesh(bytearray(data), file_type="stl").mesh.faces) == 12
    assert len(load_mesh(memoryview(data), file_type="stl").mesh.faces) == 12


def test_binary_stl_whose_header_starts_with_solid() -> None:
    data = bytearray(_export(_box(), "stl"))
    data[:5] = b"solid"
    assert len(load_mesh(bytes(data), file_type="stl").mesh.faces) == 12


def test_glb_scene_is_concatenated_with_transforms() -> None:
    scene = trimesh.Scene()
    scene.add_geometry(
        _box(), node_name="a", transform=trimesh.transformations.translation_matrix([0.3, 0, 0])
    )
    scene.add_geometry(_box(), node_name="b")
    info = load_mesh(bytes(scene.export(file_type="glb")), file_type="glb")
    assert len(info.mesh.faces) == 24
    assert info.volume == pytest.approx(2e-3)
    np.testing.assert_allclose(info.center_of_mass, [0.15, 0, 0], atol=1e-9)
    np.testing.assert_allclose(info.extents, [0.4, 0.1, 0.1], atol=1e-9)


# ----------------------------------------------------------------------------------------------
# units and measurements


def test_mm_units_scale_vertices_and_keep_center_of_mass() -> None:
    mesh = _box((30.0, 20.0, 10.0))
    mesh.apply_translation([5.0, -7.0, 2.0])
    as_m = mesh_from_arrays(mesh.vertices, mesh.faces, units="m")
    as_mm = mesh_from_arrays(mesh.vertices, mesh.faces, units="mm")
    np.testing.assert_allclose(as_mm.mesh.vertices * 1000.0, as_m.mesh.vertices, rtol=1e-12)
    np.testing.assert_allclose(as_mm.center_of_mass * 1000.0, as_m.center_of_mass, rtol=1e-12)

    # the same object modelled in mm and in m has the same centre of mass in metres
    in_metres = mesh.copy()
    in_metres.apply_scale(1e-3)
    ref = load_mesh(_export(in_metres, "stl"), file_type="stl", units="m")
    mm = load_mesh(_export(mesh, "stl"), file_type="stl", units="mm")
    np.testing.assert_allclose(mm.center_of_mass, ref.center_of_mass, atol=1e-9)
    np.testing.assert_allclose(mm.center_of_mass, [0.005, -0.007, 0.002], atol=1e-9)
    np.testing.assert_allclose(mm.extents, [0.03, 0.02, 0.01], atol=1e-9)
    assert mm.volume == pytest.approx(6e-6)


def test_cm_units() -> None:
    info = mesh_from_arrays(_box((10.0, 10.0, 10.0)).vertices, _box().faces, units="cm")
    np.testing.assert_allclose(info.extents, [0.1, 0.1, 0.1])


def test_torque_scale_is_largest_vertex_distance() -> None:
    info = mesh_from_arrays(_box((0.2, 0.1, 0.1)).vertices, _box().faces)
    assert info.torque_scale == pytest.approx(np.sqrt(0.1**2 + 0.05**2 + 0.05**2))
    np.testing.assert_allclose(info.center_of_mass, 0.0, atol=1e-12)


def test_mesh_info_is_frozen_and_arrays_read_only() -> None:
    info = mesh_from_arrays(_box().vertices, _box().faces)
    assert isinstance(info, MeshInfo)
    with pytest.raises(dataclasses.FrozenInstanceError):
        info.volume = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        info.center_of_mass[0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        info.extents[0] = 1.0


# ----------------------------------------------------------------------------------------------
# cleaning and repairs


def test_stl_soup_vertices_are_merged() -> None:
    info = load_mesh(_export(_box(), "stl"), file_type="stl")
    assert len(info.mesh.vertices) == 8
    assert info.watertight


def test_degenerate_and_duplicate_faces_are_dropped() -> None:
    box = _box()
    faces = np.vstack([box.faces, box.faces[:2], box.faces[3][::-1], [[0, 0, 1], [1, 2, 2]]])
    info = mesh_from_arrays(box.vertices, faces)
    assert len(info.mesh.faces) == 12
    assert info.watertight
    assert any("2 degenerate" in w for w in info.warnings)
    assert any("3 duplicate" in w for w in info.warnings)


def test_collinear_face_is_degenerate() -> None:
    box = _box()
    vertices = np.vstack([box.vertices, [[0.0, 0.0, 0.0]]])
    a, b = box.vertices[0], box.vertices[7]  # opposite corners: the centre is on the diagonal
    assert np.allclose((a + b) / 2, 0.0)
    faces = np.vstack([box.faces, [[0, 7, 8]]])
    info = mesh_from_arrays(vertices, faces)
    assert len(info.mesh.faces) == 12 and len(info.mesh.vertices) == 8


def test_non_watertight_mesh_uses_surface_centroid() -> None:
    box = _box()
    info = mesh_from_arrays(box.vertices, box.faces[:-1])
    assert not info.watertight
    assert info.volume is None
    assert any("surface centroid" in w for w in info.warnings)
    mesh = info.mesh
    expected = (mesh.area_faces[:, None] * mesh.triangles_center).sum(0) / mesh.area_faces.sum()
    np.testing.assert_allclose(info.center_of_mass, expected, atol=1e-12)
    assert info.torque_scale == pytest.approx(
        np.max(np.linalg.norm(mesh.vertices - expected, axis=1))
    )


def test_inverted_mesh_is_fixed() -> None:
    box = _box()
    box.invert()
    assert box.volume < 0
    info = mesh_from_arrays(box.vertices, box.faces)
    assert info.normals_fixed
    assert info.volume == pytest.approx(1e-3)
    outward = np.einsum(
        "ij,ij->i", info.mesh.triangles_center - info.center_of_mass, info.mesh.face_normals
    )
    assert np.all(outward > 0)
    assert any("inside-out" in w for w in info.warnings)


def test_inconsistent_winding_is_fixed() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    rng = np.random.default_rng(7)
    faces = sphere.faces.copy()
    flip = rng.random(len(faces)) < 0.4
    faces[flip] = faces[flip][:, ::-1]
    info = mesh_from_arrays(sphere.vertices, faces)
    assert info.normals_fixed and info.winding_consistent and info.watertight
    assert info.volume == pytest.approx(sphere.volume, rel=1e-9)
    outward = np.einsum("ij,ij->i", info.mesh.triangles_center, info.mesh.face_normals)
    assert np.all(outward > 0)


def test_inverted_body_among_two_is_fixed() -> None:
    a = _box()
    b = _box()
    b.apply_translation([0.5, 0.0, 0.0])
    b.invert()
    both = trimesh.util.concatenate([a, b])
    assert isinstance(both, trimesh.Trimesh)
    info = mesh_from_arrays(both.vertices, both.faces)
    assert info.normals_fixed
    assert info.volume == pytest.approx(2e-3)
    np.testing.assert_allclose(info.center_of_mass, [0.25, 0, 0], atol=1e-12)


# ----------------------------------------------------------------------------------------------
# errors: load_mesh


def test_bytes_need_file_type() -> None:
    with pytest.raises(
        InputError, match=r"^file_type: expected one of .* when the source is bytes; got None"
    ):
        load_mesh(_export(_box(), "stl"))


@pytest.mark.parametrize("bad", ["xyz", "gltf", 3])
def test_unsupported_file_type(bad: object) -> None:
    with pytest.raises(InputError, match=r"^file_type: expected one of \['stl', 'obj'") as info:
        load_mesh(b"data", file_type=bad)  # type: ignore[arg-type]
    assert info.value.field == "file_type"


def test_unknown_suffix(tmp_path: Path) -> None:
    path = tmp_path / "box.step"
    path.write_bytes(b"x")
    with pytest.raises(InputError, match=r"^file_type: expected one of .*; got '\.step'"):
        load_mesh(path)


def test_no_suffix(tmp_path: Path) -> None:
    path = tmp_path / "box"
    path.write_bytes(b"x")
    with pytest.raises(InputError, match=r"^file_type: cannot infer the type of .*no suffix"):
        load_mesh(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(
        InputError, match=r"^source: expected an existing mesh file; got '.*nope\.stl'"
    ):
        load_mesh(tmp_path / "nope.stl")


def test_directory_is_not_a_file(tmp_path: Path) -> None:
    folder = tmp_path / "dir.stl"
    folder.mkdir()
    with pytest.raises(InputError, match=r"^source: expected an existing mesh file"):
        load_mesh(folder)


def test_wrong_source_type() -> None:
    with pytest.raises(InputError, match=r"^source: expected a path .* or bytes; got int"):
        load_mesh(12)  # type: ignore[arg-type]


def test_binary_stl_wrong_size() -> None:
    data = _export(_box(), "stl")
    with pytest.raises(
        InputError,
        match=r"^mesh: binary STL size mismatch: the header declares 12 triangles, so the file "
        r"must be 84 \+ 50 \* 12 = 684 bytes; got 683 bytes",
    ):
        load_mesh(data[:-1], file_type="stl")
    with pytest.raises(InputError, match=r"got 700 bytes"):
        load_mesh(data + b"\0" * 16, file_type="stl")


def test_binary_stl_too_short() -> None:
    with pytest.raises(
        InputError, match=r"^mesh: expected a binary STL of at least 84 bytes .*; got 10 bytes"
    ):
        load_mesh(b"\x00" * 10, file_type="stl")


def test_binary_stl_face_count_checked_before_parsing() -> None:
    data = bytearray(_export(_box(), "stl"))
    with pytest.raises(
        InputError,
        match=r"^mesh.faces: expected at most max_faces = 10 faces; the binary STL header "
        r"declares 12",
    ):
        load_mesh(bytes(data), file_type="stl", max_faces=10)
    # a huge declared count with a matching size is refused without parsing
    header = b"\0" * 80 + struct.pack("<I", 1000)
    with pytest.raises(InputError, match=r"declares 1000"):
        load_mesh(header + b"\0" * 50_000, file_type="stl", max_faces=999)


def test_empty_binary_stl() -> None:
    header = b"\0" * 80 + struct.pack("<I", 0)
    with pytest.raises(
        InputError, match=r"^mesh.faces: expected a triangle mesh with at least one face"
    ):
        load_mesh(header, file_type="stl")


@pytest.mark.parametrize("kind", ["ply", "off", "glb"])
def test_unparsable_data(kind: str) -> None:
    with pytest.raises(InputError, match=rf"^source: could not parse the data as {kind}: "):
        load_mesh(b"certainly not a mesh\n", file_type=kind)


def test_point_cloud_has_no_faces() -> None:
    with pytest.raises(
        InputError,
        match=r"^mesh.faces: expected a triangle mesh .* found only PointCloud without faces",
    ):
        load_mesh(b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", file_type="obj")


def test_empty_obj() -> None:
    with pytest.raises(InputError, match=r"^mesh.faces: .*found no geometry"):
        load_mesh(b"", file_type="obj")


@pytest.mark.parametrize("bad", ["inch", "M", None])
def test_bad_units(bad: object) -> None:
    with pytest.raises(InputError, match=r"^units: expected one of \['m', 'cm', 'mm'\]; got "):
        load_mesh(_export(_box(), "stl"), file_type="stl", units=bad)  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"^units: "):
        mesh_from_arrays(*_tetra(), units=bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [3, 0, True, 4.5])
def test_bad_max_faces(bad: object) -> None:
    with pytest.raises(InputError, match=r"^max_faces: expected an integer >= 4"):
        mesh_from_arrays(*_tetra(), max_faces=bad)  # type: ignore[arg-type]


def test_bad_extent_limits() -> None:
    with pytest.raises(InputError, match=r"^min_extent: expected a finite number > 0"):
        mesh_from_arrays(*_tetra(), min_extent=0.0)
    with pytest.raises(InputError, match=r"^max_extent: expected a finite number > 0"):
        mesh_from_arrays(*_tetra(), max_extent=float("inf"))
    with pytest.raises(
        InputError, match=r"^max_extent: expected a value > min_extent = 1; got 0.5"
    ):
        mesh_from_arrays(*_tetra(), min_extent=1.0, max_extent=0.5)


# ----------------------------------------------------------------------------------------------
# errors: mesh content


def test_file_types_constant() -> None:
    assert FILE_TYPES == ("stl", "obj", "ply", "off", "glb")


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_vertices(bad: float) -> None:
    vertices, faces = _tetra()
    vertices[2, 1] = bad
    with pytest.raises(InputError, match=r"^mesh.vertices: expected finite values; row 2 is"):
        mesh_from_arrays(vertices, faces)


def test_non_finite_vertices_in_a_file() -> None:
    data = b"v 0 0 0\nv 1 0 0\nv 0 nan 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
    with pytest.raises(InputError, match=r"^mesh.vertices: expected finite values"):
        load_mesh(data, file_type="obj")


def test_vertices_wrong_shape() -> None:
    with pytest.raises(InputError, match=r"^mesh.vertices: expected shape \(n, 3\); got \(4, 2\)"):
        mesh_from_arrays(np.zeros((4, 2)), _tetra()[1])


def test_no_vertices() -> None:
    with pytest.raises(
        InputError, match=r"^mesh.vertices: expected a non-empty mesh; got 0 vertices"
    ):
        mesh_from_arrays(np.zeros((0, 3)), _tetra()[1])


def test_float_faces_refused() -> None:
    vertices, faces = _tetra()
    with pytest.raises(
        InputError,
        match=r"^mesh.faces: expected an integer array of vertex indices; got dtype float64",
    ):
        mesh_from_arrays(vertices, faces.astype(float))


def test_faces_wrong_shape() -> None:
    vertices, faces = _tetra()
    with pytest.raises(InputError, match=r"^mesh.faces: expected shape \(F, 3\); got \(4, 4\)"):
        mesh_from_arrays(vertices, np.hstack([faces, faces[:, :1]]))


def test_no_faces() -> None:
    with pytest.raises(InputError, match=r"^mesh.faces: expected a non-empty mesh; got 0 faces"):
        mesh_from_arrays(_tetra()[0], np.zeros((0, 3), dtype=int))


@pytest.mark.parametrize("index", [4, -1])
def test_face_index_out_of_range(index: int) -> None:
    vertices, faces = _tetra()
    faces[3, 2] = index
    with pytest.raises(
        InputError,
        match=rf"^mesh.faces: expected vertex indices in \[0, 4\); row 3 is \[1, 2, {index}\]",
    ):
        mesh_from_arrays(vertices, faces)


def test_too_many_faces() -> None:
    box = _box()
    with pytest.raises(
        InputError, match=r"^mesh.faces: expected at most max_faces = 10 faces; got 12"
    ):
        mesh_from_arrays(box.vertices, box.faces, max_faces=10)
    with pytest.raises(
        InputError, match=r"^mesh.faces: expected at most max_faces = 10 faces; got 12"
    ):
        load_mesh(_export(box, "obj"), file_type="obj", max_faces=10)


def test_fewer_than_four_faces() -> None:
    vertices, faces = _tetra()
    with pytest.raises(
        InputError,
        match=r"^mesh.faces: expected at least 4 non-degenerate faces .*; got 3 after dropping 0 "
        r"degenerate and 0 duplicate faces",
    ):
        mesh_from_arrays(vertices, faces[:3])


def test_fewer_than_four_faces_after_cleaning() -> None:
    vertices, faces = _tetra()
    faces = np.vstack([faces[:3], faces[:1][:, ::-1], [[0, 1, 1]]])
    with pytest.raises(
        InputError, match=r"got 3 after dropping 1 degenerate and 1 duplicate faces"
    ):
        mesh_from_arrays(vertices, faces)


def _grid() -> tuple[np.ndarray, np.ndarray]:
    """A 3 x 3 grid of vertices in the plane z = 0, 8 triangles."""
    xs, ys = np.meshgrid(np.linspace(0, 0.1, 3), np.linspace(0, 0.1, 3))
    vertices = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(9)])
    faces = []
    for i in range(2):
        for j in range(2):
            a = 3 * i + j
            faces += [[a, a + 1, a + 4], [a, a + 4, a + 3]]
    return vertices, np.array(faces)


def test_flat_mesh() -> None:
    vertices, faces = _grid()
    with pytest.raises(InputError, match=r"^mesh: expected a solid \(3D\) mesh; got a flat one"):
        mesh_from_arrays(vertices, faces)


def test_flat_tilted_mesh() -> None:
    vertices, faces = _grid()
    vertices[:, 2] = vertices[:, 0] + 2.0 * vertices[:, 1]  # all in a tilted plane
    with pytest.raises(InputError, match=r"^mesh: expected a solid \(3D\) mesh; got a flat one"):
        mesh_from_arrays(vertices, faces)


def test_too_large() -> None:
    box = _box((200.0, 1.0, 1.0))
    with pytest.raises(
        InputError,
        match=r"^mesh: expected a largest extent <= max_extent = 100 m; got 200 m with units='m' "
        r"\(wrong units\? units=cm would make it 2 m; units=mm would make it 200 mm\)$",
    ):
        mesh_from_arrays(box.vertices, box.faces)
    # the same numbers in mm are fine
    assert mesh_from_arrays(box.vertices, box.faces, units="mm").extents[0] == pytest.approx(0.2)


def test_too_small() -> None:
    box = _box((5e-4, 5e-4, 5e-4))
    with pytest.raises(
        InputError,
        match=r"^mesh: expected a largest extent >= min_extent = 1e-06 m; got 5e-07 m with "
        r"units='mm'",
    ):
        mesh_from_arrays(box.vertices, box.faces, units="mm")


def test_configurable_extent_limits() -> None:
    box = _box((2.0, 2.0, 2.0))
    with pytest.raises(InputError, match=r"max_extent = 1 m; got 2 m"):
        mesh_from_arrays(box.vertices, box.faces, max_extent=1.0)
    with pytest.raises(InputError, match=r"min_extent = 3 m; got 2 m"):
        mesh_from_arrays(box.vertices, box.faces, min_extent=3.0)


def test_error_carries_field() -> None:
    vertices, faces = _tetra()
    with pytest.raises(InputError) as info:
        mesh_from_arrays(vertices, faces[:3])
    assert info.value.field == "mesh.faces"
    assert isinstance(info.value, ValueError)


def test_glb_scene_with_a_point_cloud_keeps_the_mesh_and_says_so() -> None:
    scene = trimesh.Scene()
    scene.add_geometry(_box(), node_name="box")
    scene.add_geometry(trimesh.PointCloud(np.random.default_rng(0).random((5, 3))), node_name="pc")
    info = load_mesh(bytes(scene.export(file_type="glb")), file_type="glb")
    assert len(info.mesh.faces) == 12
    assert any("ignored 1 geometries without triangles (PointCloud)" in w for w in info.warnings)
