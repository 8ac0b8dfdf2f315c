"""Meshes as robot packages ship them: multi-object OBJ with materials, texture coordinates and
normals, groups, negative indices, STL whose binary header says ``solid``, several bodies that
overlap, implausible sizes; and parser failures as typed errors (library, CLI and HTTP)."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
import trimesh
from fastapi.testclient import TestClient

from planner import Contact, plan
from planner.errors import InputError
from planner.geometry.bodies import (
    body_index,
    buried,
    overlapping_pairs,
    split_bodies,
    winding_numbers,
)
from planner.geometry.mesh import load_mesh, mesh_from_arrays
from service.cli import main as cli_main
from service.http.app import create_app
from service.runtime.workers import JobFailed
from service.settings import Settings

# A unit cube as 8 corners and 12 triangles (outward), the OBJ way: 1-based.
CUBE_V = [(x, y, z) for x in (0, 1) for y in (0, 1) for z in (0, 1)]
CUBE_QUADS = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]


def _cube_lines(
    offset: tuple[float, float, float], scale: float, base: int, style: str
) -> list[str]:
    """OBJ lines of one cube: vertices (and vt/vn when ``style`` needs them) and 12 faces.

    ``style``: ``plain`` (f a b c), ``full`` (f a/b/c), ``normals`` (f a//c), ``uv`` (f a/b),
    ``negative`` (f -a -b -c, relative to the cube's own 8 vertices)."""
    lines = [
        f"v {offset[0] + scale * x:.6f} {offset[1] + scale * y:.6f} {offset[2] + scale * z:.6f}"
        for x, y, z in CUBE_V
    ]
    if style in ("full", "uv"):
        lines += ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1"]
    if style in ("full", "normals"):
        lines += ["vn 1 0 0", "vn 0 1 0", "vn 0 0 1"]
    for q in CUBE_QUADS:
        for tri, uvs in (((q[0], q[1], q[2]), (1, 2, 3)), ((q[0], q[2], q[3]), (1, 3, 4))):
            if style == "negative":
                lines.append("f " + " ".join(str(i - 9) for i in tri))
                continue
            idx = [base + i for i in tri]
            if style == "plain":
                lines.append("f " + " ".join(map(str, idx)))
            elif style == "full":
                lines.append("f " + " ".join(f"{i}/{u}/1" for i, u in zip(idx, uvs, strict=True)))
            elif style == "normals":
                lines.append("f " + " ".join(f"{i}//2" for i in idx))
            else:
                lines.append("f " + " ".join(f"{i}/{u}" for i, u in zip(idx, uvs, strict=True)))
    return lines


def blender_obj(
    offsets: list[tuple[float, float, float]], scale: float = 0.02, style: str = "full"
) -> bytes:
    """A Blender-style export: ``mtllib``, one ``o`` per cube with ``usemtl``, ``s off``."""
    lines = ["# Blender 3.6 OBJ File: 'link.blend'", "mtllib link.mtl"]
    for k, off in enumerate(offsets):
        lines += [f"o Part.{k:03d}"]
        cube = _cube_lines(off, scale, base=8 * k, style=style)
        verts = [ln for ln in cube if not ln.startswith("f ")]
        faces = [ln for ln in cube if ln.startswith("f ")]
        lines += [*verts, f"usemtl Material.{k:03d}", "s off", *faces]
    return ("\n".join(lines) + "\n").encode()


# ---------------------------------------------------------------- multi-object OBJ


def test_multi_object_obj_with_materials_and_missing_mtl() -> None:
    """The issue's crash: several objects with mtllib/usemtl and texture coordinates (the .mtl
    is not there: bytes have no neighbours) load as geometry, with a warning naming the
    bodies."""
    data = blender_obj([(0, 0, 0), (0.05, 0, 0), (0, 0.05, 0)])
    info = load_mesh(data, file_type="obj")
    assert len(info.mesh.faces) == 36 and len(info.mesh.vertices) == 24
    assert info.watertight and info.volume == pytest.approx(3 * 0.02**3, rel=1e-9)
    merged = [w for w in info.warnings if w.startswith("merged 3 bodies")]
    assert merged and "'Part.000', 'Part.001', 'Part.002'" in merged[0], info.warnings
    assert not any("overlap" in w for w in info.warnings)


def test_obj_from_a_path_with_an_mtl_and_a_missing_texture(tmp_path: Path) -> None:
    """Next to the OBJ: an .mtl naming a texture image that is not there. Geometry only."""
    (tmp_path / "link.mtl").write_text(
        "newmtl Material.000\nKd 0.8 0.1 0.1\nmap_Kd textures/missing.png\n"
        "newmtl Material.001\nKd 0.1 0.8 0.1\nmap_Kd broken.png\n"
    )
    (tmp_path / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\nnot really")
    path = tmp_path / "link.obj"
    path.write_bytes(blender_obj([(0, 0, 0), (0.05, 0, 0)]))
    info = load_mesh(path)
    assert len(info.mesh.faces) == 24 and info.watertight


def test_loading_never_touches_visuals(monkeypatch: pytest.MonkeyPatch) -> None:
    """Materials, textures and colours cannot break a load: with every visual copy and the
    scene flattening of trimesh made to fail, textured multi-object files still load."""

    def boom(*args: object, **kwargs: object) -> None:
        raise ModuleNotFoundError("No module named 'PIL'")

    monkeypatch.setattr(trimesh.visual.texture.TextureVisuals, "copy", boom)
    monkeypatch.setattr(trimesh.visual.color.ColorVisuals, "copy", boom)
    monkeypatch.setattr(trimesh.Scene, "dump", boom)
    monkeypatch.setattr(trimesh.Scene, "to_mesh", boom)
    info = load_mesh(blender_obj([(0, 0, 0), (0.05, 0, 0)]), file_type="obj")
    assert len(info.mesh.faces) == 24
    textured = trimesh.creation.box(extents=(0.03, 0.04, 0.05))
    textured.visual = trimesh.visual.ColorVisuals(textured, vertex_colors=[255, 0, 0, 255])
    for kind in ("ply", "glb"):
        assert len(load_mesh(textured.export(file_type=kind), file_type=kind).mesh.faces) == 12


# ---------------------------------------------------------------- OBJ face forms


@pytest.mark.parametrize("style", ["plain", "full", "normals", "uv", "negative"])
def test_obj_face_forms_give_the_same_mesh(style: str) -> None:
    """f a b c, f a/b/c, f a//c, f a/b and negative indices: the same cube, the same mesh."""
    reference = load_mesh(blender_obj([(0, 0, 0)], style="plain"), file_type="obj")
    info = load_mesh(blender_obj([(0, 0, 0)], style=style), file_type="obj")
    assert len(info.mesh.vertices) == 8 and len(info.mesh.faces) == 12
    assert info.watertight and info.volume == pytest.approx(0.02**3, rel=1e-9)
    np.testing.assert_allclose(info.center_of_mass, reference.center_of_mass, atol=1e-12)
    ref = {
        tuple(sorted(map(tuple, np.round(reference.mesh.vertices[f], 9))))
        for f in np.asarray(reference.mesh.faces)
    }
    got = {
        tuple(sorted(map(tuple, np.round(info.mesh.vertices[f], 9))))
        for f in np.asarray(info.mesh.faces)
    }
    assert got == ref


def test_negative_indices_in_a_multi_object_obj() -> None:
    """Relative indices refer to the vertices written so far, object after object."""
    lines = []
    for k in range(2):
        lines += [f"o Neg.{k}", *_cube_lines((0.05 * k, 0, 0), 0.02, 0, "negative")]
    info = load_mesh(("\n".join(lines) + "\n").encode(), file_type="obj")
    assert len(info.mesh.faces) == 24 and info.watertight
    assert info.volume == pytest.approx(2 * 0.02**3, rel=1e-9)
    np.testing.assert_allclose(info.extents, [0.07, 0.02, 0.02], atol=1e-12)


@pytest.mark.parametrize(
    "variant",
    ["bom", "crlf", "cr", "tabs", "bom-crlf-tabs"],
)
def test_obj_text_conventions(variant: str) -> None:
    """A UTF-8 byte order mark (it broke the first vertex), Windows and classic Mac line ends
    (CR alone failed), tabs as separators (no geometry was found): the same cube."""
    text = "\n".join(_cube_lines((0, 0, 0), 0.02, 0, "full")) + "\n"
    if "tabs" in variant:
        text = text.replace(" ", "\t")
    if "crlf" in variant:
        text = text.replace("\n", "\r\n")
    elif variant == "cr":
        text = text.replace("\n", "\r")
    data = ("\ufeff" if "bom" in variant else "").encode() + text.encode()
    info = load_mesh(data, file_type="obj")
    assert len(info.mesh.faces) == 12 and info.volume == pytest.approx(0.02**3, rel=1e-9)


def test_groups_and_smoothing_lines() -> None:
    """``g`` groups (one per side, as CAD exporters write), ``s 1`` and a usemtl per group make
    one connected body: no body warning."""
    cube = _cube_lines((0, 0, 0), 0.03, 0, "plain")
    verts = [ln for ln in cube if ln.startswith("v")]
    faces = [ln for ln in cube if ln.startswith("f ")]
    lines = ["mtllib part.mtl", *verts]
    for side in range(6):
        lines += [
            f"g side_{side}",
            f"usemtl steel_{side % 2}",
            "s 1",
            *faces[2 * side : 2 * side + 2],
        ]
    info = load_mesh(("\n".join(lines) + "\n").encode(), file_type="obj")
    assert len(info.mesh.faces) == 12 and len(info.mesh.vertices) == 8 and info.watertight
    assert info.volume == pytest.approx(0.03**3, rel=1e-9)
    assert not any("bodies" in w or "objects" in w for w in info.warnings), info.warnings


def test_objects_sharing_vertices_are_one_body() -> None:
    """Two ``o`` blocks that share vertices (a mesh split into objects): one body, a note."""
    cube = _cube_lines((0, 0, 0), 0.03, 0, "plain")
    verts = [ln for ln in cube if ln.startswith("v")]
    faces = [ln for ln in cube if ln.startswith("f ")]
    text = "\n".join([*verts, "o top", *faces[:6], "o bottom", *faces[6:]]) + "\n"
    info = load_mesh(text.encode(), file_type="obj")
    assert info.watertight and len(info.mesh.faces) == 12
    assert "merged the file's 2 objects ('top', 'bottom') into one mesh" in info.warnings


# ---------------------------------------------------------------- STL


def _binary_stl(triangles: np.ndarray, header: bytes) -> bytes:
    out = bytearray(header.ljust(80, b" ")[:80] + struct.pack("<I", len(triangles)))
    for tri in triangles:
        normal = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        out += np.asarray(normal, "<f4").tobytes() + np.asarray(tri, "<f4").tobytes() + b"\0\0"
    return bytes(out)


@pytest.mark.parametrize(
    "header",
    [b"solid part exported by SolidWorks", b"solid", b"SOLID ascii? no, binary", b"\0" * 80],
    ids=["solidworks", "bare", "upper", "zeros"],
)
def test_binary_stl_whose_header_says_solid(header: bytes) -> None:
    box = trimesh.creation.box(extents=(0.04, 0.05, 0.06))
    info = load_mesh(_binary_stl(np.asarray(box.triangles), header), file_type="stl")
    assert len(info.mesh.faces) == 12 and info.watertight
    assert info.volume == pytest.approx(0.04 * 0.05 * 0.06, rel=1e-6)


def test_ascii_stl_with_several_solids() -> None:
    solids = []
    for k in range(2):
        box = trimesh.creation.box(extents=(0.02, 0.02, 0.02))
        box.apply_translation([0.05 * k, 0, 0])
        text = box.export(file_type="stl_ascii")
        solids.append(
            text.replace("solid ", f"solid body{k} ", 1).replace("endsolid", f"endsolid body{k}", 1)
        )
    info = load_mesh("\n".join(solids).encode(), file_type="stl")
    assert len(info.mesh.faces) == 24 and info.watertight
    assert any(w.startswith("merged 2 bodies") for w in info.warnings), info.warnings


# ---------------------------------------------------------------- overlapping bodies


def _overlap_warnings(info) -> list[str]:  # type: ignore[no-untyped-def]
    return [w for w in info.warnings if "overlap or touch" in w]


def test_overlapping_cubes_are_reported_and_double_counted() -> None:
    """Two cubes overlapping by half: one warning naming bodies 0 and 1; the volume counts the
    overlap twice (2 * s^3, not 1.5 * s^3), as the warning says."""
    s = 0.02
    info = load_mesh(blender_obj([(0, 0, 0), (s / 2, 0, 0)], scale=s), file_type="obj")
    (warning,) = _overlap_warnings(info)
    assert warning.startswith("1 pair of bodies overlap or touch (bodies 0 and 1")
    assert "count the overlap twice" in warning
    assert info.volume == pytest.approx(2 * s**3, rel=1e-9)


def test_a_body_inside_another_is_an_overlap() -> None:
    """No surfaces meet, one body lies inside the other: found by the winding number."""
    outer = trimesh.creation.box(extents=(0.06, 0.06, 0.06))
    inner = trimesh.creation.icosphere(subdivisions=1, radius=0.01)
    both = trimesh.util.concatenate([outer, inner])
    info = mesh_from_arrays(both.vertices, both.faces)
    assert _overlap_warnings(info), info.warnings
    assert any(w.startswith("merged 2 bodies") for w in info.warnings)


def test_crossing_beams_overlap_without_a_vertex_inside() -> None:
    """A plus sign of two beams: no vertex of one lies inside the other, the surfaces cross."""
    a = trimesh.creation.box(extents=(0.1, 0.01, 0.01))
    b = trimesh.creation.box(extents=(0.01, 0.1, 0.01))
    both = trimesh.util.concatenate([a, b])
    bodies = split_bodies(np.asarray(both.faces), len(both.vertices))
    assert bodies.count == 2
    for body in range(2):
        other = np.asarray(both.triangles)[bodies.labels != body]
        mine = np.unique(np.asarray(both.faces)[bodies.labels == body])
        assert np.all(np.abs(winding_numbers(np.asarray(both.vertices)[mine], other)) < 0.5)
    assert overlapping_pairs(np.asarray(both.vertices), np.asarray(both.faces), bodies)[0] == [
        (0, 1)
    ]


def test_separate_bodies_do_not_overlap() -> None:
    info = load_mesh(blender_obj([(0, 0, 0), (0.021, 0.021, 0)], scale=0.02), file_type="obj")
    assert not _overlap_warnings(info) and any("merged 2 bodies" in w for w in info.warnings)


def test_winding_numbers_known_answers() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    points = np.array([[0, 0, 0], [0.5, 0.2, -0.1], [2, 0, 0], [0, -3, 1]], dtype=float)
    w = winding_numbers(points, np.asarray(sphere.triangles))
    np.testing.assert_allclose(w, [1, 1, 0, 0], atol=1e-9)
    flipped = np.asarray(sphere.triangles)[:, ::-1]
    np.testing.assert_allclose(winding_numbers(points, flipped), [-1, -1, 0, 0], atol=1e-9)


def _inside_box(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.all((points > lo + 1e-9) & (points < hi - 1e-9), axis=1)


@pytest.mark.parametrize("source", ["vertices", "surface"])
def test_plans_exclude_candidates_inside_another_body(source: str) -> None:
    """Cube B is cube A moved by half its side along x, y and z: one corner of each lies inside
    the other (vertex candidates: exactly 2 excluded), and no surface sample inside the other
    cube is offered (surface candidates: every sample checked against the boxes)."""
    s = 0.03
    info = load_mesh(blender_obj([(0, 0, 0), (s / 2, s / 2, s / 2)], scale=s), file_type="obj")
    assert _overlap_warnings(info)
    contacts = [
        Contact([0.0, 0.01, 0.01]),
        Contact([0.045, 0.03, 0.035]),
        Contact([0.01, 0.0, 0.02]),
    ]
    kw = {"candidates": source, "samples": 3000, "seed": 1} if source == "surface" else {}
    result = plan(info, contacts, friction=1.0, top_k=50, **kw)  # type: ignore[arg-type]
    excluded = [w for w in result.warnings if "inside another body" in w]
    if source == "vertices":
        assert excluded == [
            "excluded 2 candidates inside another body of the mesh (where its bodies overlap or "
            "touch)"
        ]
    else:
        n = int(excluded[0].split()[1])
        area_inside = 2 * 3 * (s / 2) ** 2  # of each cube, three half-size faces are inside
        assert n == pytest.approx(3000 * area_inside / (2 * 6 * s**2), rel=0.25)
    a_lo, b_lo = np.zeros(3), np.full(3, s / 2)
    positions = np.array([g.position for g in result.grasps])
    assert len(positions) > 0
    assert not np.any(
        _inside_box(positions, a_lo, a_lo + s) | _inside_box(positions, b_lo, b_lo + s)
    )


def test_no_body_no_exclusion() -> None:
    """A single body pays nothing and says nothing about bodies."""
    info = load_mesh(blender_obj([(0, 0, 0)], scale=0.03), file_type="obj")
    contacts = [
        Contact([0.0, 0.01, 0.01]),
        Contact([0.03, 0.02, 0.015]),
        Contact([0.01, 0.0, 0.02]),
    ]
    result = plan(info, contacts, friction=1.0, top_k=5)
    assert not any("bod" in w for w in result.warnings), result.warnings


# ---------------------------------------------------------------- implausible sizes


def _tetra(scale: float) -> bytes:
    return (
        f"v 0 0 0\nv {scale} 0 0\nv 0 {scale} 0\nv 0 0 {scale}\n"
        "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
    ).encode()


def test_tiny_part_in_mm_warns_about_units() -> None:
    """The issue's example: 0.28 mm with units=mm."""
    info = load_mesh(_tetra(0.28), file_type="obj", units="mm")
    (w,) = [w for w in info.warnings if w.startswith("implausible size")]
    assert "are the units right? got 0.28 mm; units=mm was given" in w
    assert "units=m would make it 280 mm" in w


def test_huge_part_in_metres_warns_and_suggests_mm() -> None:
    info = load_mesh(_tetra(42.0), file_type="obj", units="m")
    (w,) = [w for w in info.warnings if w.startswith("implausible size")]
    assert "largest extent 42 m, expected 5 mm to 5 m" in w
    assert "got 42 m; units=m was given (units=cm would make it 420 mm; units=mm would make" in w


def test_refused_extent_suggests_units() -> None:
    """Past max_extent (100 m) the mesh is refused; the message says which units would do."""
    with pytest.raises(
        InputError,
        match=r"\(wrong units\? units=cm would make it 1.37 m; units=mm would make it 137 mm\)",
    ):
        load_mesh(_tetra(137.0), file_type="obj", units="m")


@pytest.mark.parametrize(("scale", "units"), [(5.0, "mm"), (0.5, "cm"), (5.0, "m"), (0.3, "m")])
def test_plausible_sizes_do_not_warn(scale: float, units: str) -> None:
    info = load_mesh(_tetra(scale), file_type="obj", units=units)
    assert not any(w.startswith("implausible size") for w in info.warnings), info.warnings


def test_size_warning_from_arrays() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float) * 2e-3
    info = mesh_from_arrays(v, np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]))
    assert any("got 0.002 m; units=m was given" in w for w in info.warnings), info.warnings


def test_cli_prints_the_size_warning(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """In the table when the plan runs, and on stderr before the error when it fails
    (contacts in metres are off a mesh read in the wrong units)."""
    path = tmp_path / "link.obj"
    path.write_bytes(blender_obj([(0, 0, 0)], scale=0.02, style="full"))  # a 20 mm cube, metres
    contacts = ["--contact", "0,0.005,0.005", "--contact", "0.02,0.01,0.012"]
    contacts += ["--contact", "0.01,0,0.008"]
    assert cli_main(["plan", str(path), "--quiet", "--top", "3", *contacts]) == 0
    out = capsys.readouterr().out
    assert "implausible" not in out and "rank" in out
    path.write_bytes(blender_obj([(0, 0, 0)], scale=20.0, style="full"))  # the same in mm
    assert cli_main(["plan", str(path), "--quiet", "--top", "3", *contacts]) == 0
    out = capsys.readouterr().out
    assert "warning: implausible size for a grasp (largest extent 20 m" in out
    assert cli_main(["plan", str(path), "--units", "mm", "--quiet", *contacts]) == 0
    assert "implausible" not in capsys.readouterr().out
    path.write_bytes(blender_obj([(0, 0, 0)], scale=0.02, style="full"))
    assert cli_main(["plan", str(path), "--units", "mm", "--quiet", *contacts]) == 2
    err = capsys.readouterr().err
    assert "mesh warning: implausible size for a grasp (largest extent 0.02 mm" in err
    assert "got 0.02 mm; units=mm was given (units=m would make it 20 mm)" in err
    assert err.index("mesh warning") < err.index("error: contacts")


# ---------------------------------------------------------------- parser failures


class _Exploding(Exception):
    pass


@pytest.mark.parametrize(
    ("data", "kind", "cause"),
    [
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1/x 2 3\n", "obj", ValueError),
        (
            b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nend_header\n1 2\n",
            "ply",
            KeyError,
        ),
        (b"OFF\n3 1 0\n0 0 0\n1 0 0\n", "off", ValueError),
        (b"glTF\x02\x00\x00\x00\x10\x00\x00\x00abcd", "glb", ValueError),
    ],
    ids=["obj", "ply", "off", "glb"],
)
def test_parser_exceptions_are_typed(data: bytes, kind: str, cause: type) -> None:
    with pytest.raises(InputError, match=f"could not parse the data as {kind}: ") as info:
        load_mesh(data, file_type=kind)
    assert info.value.field == "source" and isinstance(info.value.__cause__, cause)


def test_any_parser_exception_is_typed(monkeypatch: pytest.MonkeyPatch) -> None:
    """Whatever trimesh raises (an exception type it does not document) becomes InputError."""

    def explode(*args: object, **kwargs: object) -> None:
        raise _Exploding("the parser gave up")

    monkeypatch.setattr(trimesh, "load", explode)
    with pytest.raises(InputError, match="_Exploding: the parser gave up") as info:
        load_mesh(_tetra(0.1), file_type="obj")
    assert info.value.field == "source"


@pytest.fixture(scope="module")
def client():  # type: ignore[no-untyped-def]
    with TestClient(create_app(Settings(pool_size=1))) as c:
        yield c


def test_upload_multi_object_obj_over_http(client) -> None:  # type: ignore[no-untyped-def]
    """The issue's 500: now 201 with the body warning, raw and multipart."""
    data = blender_obj([(0, 0, 0), (0.05, 0, 0)])
    raw = client.post("/v1/meshes", content=data, headers={"content-type": "model/obj"})
    assert raw.status_code == 201, raw.text
    body = raw.json()
    assert body["faces"] == 24 and body["watertight"] is True
    assert any(w.startswith("merged 2 bodies") for w in body["warnings"])
    multi = client.post("/v1/meshes", files={"file": ("link.obj", data)})
    assert multi.status_code == 201 and multi.json()["id"] == body["id"]


def test_size_warning_in_the_rest_documents(client) -> None:  # type: ignore[no-untyped-def]
    data = _tetra(0.28)
    r = client.post("/v1/meshes?units=mm", content=data, headers={"content-type": "model/obj"})
    assert r.status_code == 201, r.text
    assert any("got 0.28 mm; units=mm was given" in w for w in r.json()["warnings"])


BAD_OBJ = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1/x 2 3\n"
FLAT_OBJ = _tetra(0.1).replace(b"v 0 0 0.1", b"v 1 1 0")
FEW_OBJ = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"


@pytest.mark.parametrize(
    ("send", "field", "detail"),
    [
        (
            {"content": BAD_OBJ, "headers": {"content-type": "model/obj"}},
            "mesh",
            "mesh: could not parse the data as obj: ValueError: ",
        ),
        (
            {"files": {"file": ("bad.obj", BAD_OBJ)}},
            "file",
            "file: could not parse the data as obj: ValueError: ",
        ),
        ({"files": {"file": ("flat.obj", FLAT_OBJ)}}, "file", "file: expected a solid (3D) mesh"),
        (
            {"files": {"file": ("few.obj", FEW_OBJ)}},
            "mesh.faces",
            "mesh.faces: expected at least 4 non-degenerate faces",
        ),
    ],
    ids=["raw-parser", "multipart-parser", "multipart-flat", "multipart-finer-field"],
)
def test_parser_errors_over_http(client, send: dict, field: str, detail: str) -> None:  # type: ignore[no-untyped-def]
    r = client.post("/v1/meshes", **send)
    assert r.status_code == 422, r.text
    body = r.json()
    assert body["field"] == field and body["detail"].startswith(detail), body
    assert client.get("/healthz").status_code == 200


def test_a_bug_in_a_job_stays_internal(client) -> None:  # type: ignore[no-untyped-def]
    """Only planner errors are typed: an exception of our own code (here a job payload missing
    a key) is reported as internal (HTTP 500), not as the user's fault."""
    pool = client.app.state.pool
    with pytest.raises(JobFailed) as info:
        client.portal.call(pool.run, "parse_file", {"format": "obj"}, 10.0)
    assert info.value.kind == "internal" and "KeyError" in info.value.message


def test_candidates_without_a_normal_are_excluded_not_an_error() -> None:
    """Two triangles back to back at one vertex (a flap in a CAD export) cancel that vertex's
    normal. Before, the plan refused the whole mesh ("normals: expected non-zero normals"), a
    typed error the user could not fix; now that vertex is excluded with a warning."""
    box = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
    p = np.array([0.0, 0.0, 0.05])
    flap_v = p + np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0, -0.01, 0], [-0.01, 0, 0]])
    flap_f = np.array([[0, 1, 2], [0, 3, 4]]) + len(box.vertices)  # +z and -z, right angles at p
    info = mesh_from_arrays(np.vstack([box.vertices, flap_v]), np.vstack([box.faces, flap_f]))
    zero = np.flatnonzero(np.linalg.norm(info.mesh.vertex_normals, axis=1) < 0.5)
    assert len(zero) == 1 and np.allclose(info.mesh.vertices[zero[0]], p)
    contacts = [
        Contact([-0.02, 0.005, 0.0]),
        Contact([0.02, -0.005, 0.003]),
        Contact([0.004, 0.02, -0.01]),
    ]
    result = plan(info, contacts, friction=0.5, top_k=3)
    assert any("1 candidates whose surface normal is undefined" in w for w in result.warnings)
    assert all(g.candidate != zero[0] for g in result.grasps) and result.grasps
    # a fixed contact on that vertex takes the normal of the face it lands on
    result = plan(info, [*contacts[:2], Contact(p)], friction=0.5, top_k=3)
    assert np.linalg.norm(result.fixed_contacts[2].normal) == pytest.approx(1.0)


def test_glb_nested_rotated_and_instanced_nodes() -> None:
    """Node transforms compose down the hierarchy and one geometry used by two nodes counts
    twice: the flattened vertices are those of trimesh's own (visual-copying) flattening."""
    tf = trimesh.transformations
    scene = trimesh.Scene()
    link = trimesh.creation.box(extents=(0.04, 0.02, 0.01))
    pad = trimesh.creation.icosphere(subdivisions=1, radius=0.006)
    scene.add_geometry(
        link, node_name="link", geom_name="link", transform=tf.rotation_matrix(0.7, [0, 0, 1])
    )
    scene.add_geometry(
        pad,
        node_name="pad_a",
        geom_name="pad",
        parent_node_name="link",
        transform=tf.translation_matrix([0.02, 0, 0]),
    )
    scene.add_geometry(
        pad,
        node_name="pad_b",
        geom_name="pad",
        parent_node_name="link",
        transform=tf.concatenate_matrices(
            tf.translation_matrix([-0.02, 0, 0]), tf.rotation_matrix(1.1, [1, 0, 0])
        ),
    )
    data = bytes(scene.export(file_type="glb"))
    expected = trimesh.load(trimesh.util.wrap_as_stream(data), file_type="glb").to_mesh()
    info = load_mesh(data, file_type="glb")
    assert len(info.mesh.faces) == len(expected.faces) == 12 + 2 * 80
    got = np.unique(np.round(info.mesh.vertices, 9), axis=0)
    want = np.unique(np.round(expected.vertices, 9), axis=0)
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert any(w.startswith("merged 3 bodies") for w in info.warnings), info.warnings


def test_buried_inside_a_non_convex_body_and_the_work_budget() -> None:
    """A bead inside the tube of a torus (not convex: the winding number decides, not the
    hull): every bead vertex is buried; with no work budget none is checked, and says so."""
    torus = trimesh.creation.torus(major_radius=0.05, minor_radius=0.015)
    bead = trimesh.creation.icosphere(subdivisions=1, radius=0.005)
    bead.apply_translation([0.05, 0.0, 0.0])
    both = trimesh.util.concatenate([torus, bead])
    index = body_index(np.asarray(both.vertices), np.asarray(both.faces))
    assert index.bodies.count == 2 and index.pairs == ((0, 1),) and index.convex == {1}
    owner = index.vertex_body
    mask, unchecked = buried(index, np.asarray(both.triangles), np.asarray(both.vertices), owner)
    assert unchecked == 0 and np.array_equal(mask, owner == 1)
    mask, unchecked = buried(
        index, np.asarray(both.triangles), np.asarray(both.vertices), owner, budget=0
    )
    assert not mask.any() and unchecked == len(bead.vertices)
