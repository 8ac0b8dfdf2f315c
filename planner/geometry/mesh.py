"""Mesh intake: load a triangle mesh from a file or from arrays, clean it and measure it.

Everything downstream of this module works in metres in the object frame with outward unit
normals (see :mod:`planner.closure.wrenches`). :func:`load_mesh` and :func:`mesh_from_arrays`
are the only places where other units are accepted; both return a :class:`MeshInfo` whose mesh is in
metres.

Processing, in order (the same for both entry points):

0. (files) parse the geometry only: no materials, textures or colours are read, each scene
   node's transform is applied to its vertices, OBJ relative indices count back from the
   vertices defined so far, and anything the parser raises is an :class:`InputError` on
   ``source``;
1. validate the raw arrays (shape, finite vertices, integer in-range face indices, face count
   at most ``max_faces``);
2. scale the vertices to metres (``units``);
3. merge duplicate vertices (trimesh's ``merge_vertices``: positions equal after rounding to
   ``trimesh.tol.merge`` = 1e-8 m), drop degenerate faces (a side of the face's 2D bounding box
   shorter than 1e-8 m: zero area) and duplicate faces (the same three vertices in any order),
   drop unreferenced vertices;
4. refuse meshes with fewer than 4 faces left, extents outside ``[min_extent, max_extent]`` and
   flat meshes (all vertices in a plane);
5. make the winding consistent (a breadth-first traversal of the face adjacency; in each
   connected part the orientation of the majority of faces is kept) and turn inside-out
   watertight bodies the right way out (``trimesh.repair.fix_inversion``);
6. measure: watertightness, volume and volumetric centre of mass when watertight, otherwise the
   area-weighted surface centroid (with a warning), and the torque scale.

Warnings (``MeshInfo.warnings``) also say how many bodies and file objects were merged, which
bodies overlap or touch (:mod:`planner.geometry.bodies`), and when the largest extent is
implausible for a grasp (outside :data:`PLAUSIBLE_EXTENT`: "are the units right?").
"""

from __future__ import annotations

import io
import logging
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order
from scipy.sparse.csgraph import connected_components as _components

from planner._types import BoolArray, FloatArray, IntArray, readonly
from planner.errors import InputError, LimitError
from planner.geometry.bodies import mesh_bodies
from planner.limits import MAX_FACES
from planner.validation import (
    MAX_COORDINATE,
    as_rows,
    checked_frame,
    choice,
    int_at_least,
    positive_float,
)

logger = logging.getLogger(__name__)

#: File types :func:`load_mesh` reads.
FILE_TYPES: tuple[str, ...] = ("stl", "obj", "ply", "off", "glb")

#: Metres per unit.
UNIT_SCALES: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001}

#: Default bounds on the largest extent of a mesh, metres (after unit conversion).
DEFAULT_MIN_EXTENT = 1e-6
DEFAULT_MAX_EXTENT = 100.0

#: A largest extent outside this range (metres) is implausible for a grasp: a warning asks
#: whether the units are right.
PLAUSIBLE_EXTENT = (0.005, 5.0)

#: A mesh whose smallest principal spread is below this fraction of its largest is flat.
_FLAT_RATIO = 1e-9

_STL_HEADER = 84
_STL_RECORD = 50


@dataclass(frozen=True, eq=False)
class MeshInfo:
    """A cleaned mesh in metres, with the quantities the planner needs.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        The cleaned mesh, metres, object frame. Treat it as read-only.
    watertight : bool
        Every edge is shared by exactly two faces.
    winding_consistent : bool
        Every shared edge is traversed in opposite directions by its two faces (after repair).
    normals_fixed : bool
        The winding or the orientation was repaired (some faces were flipped).
    volume : float or None
        Enclosed volume, cubic metres, when the mesh is watertight and consistently wound;
        ``None`` otherwise.
    center_of_mass : (3,) float, metres
        Volumetric centre of mass (uniform density) when ``volume`` is not ``None``, otherwise
        the area-weighted centroid of the surface (see ``warnings``).
    torque_scale : float, metres
        rho: the largest distance from ``center_of_mass`` to a vertex.
    extents : (3,) float, metres
        Size of the axis-aligned bounding box.
    warnings : tuple of str
        What a user should know: repairs made, faces dropped, approximations used.
    """

    mesh: trimesh.Trimesh
    watertight: bool
    winding_consistent: bool
    normals_fixed: bool
    volume: float | None
    center_of_mass: FloatArray
    torque_scale: float
    extents: FloatArray
    warnings: tuple[str, ...]


def load_mesh(
    source: str | os.PathLike[str] | bytes | bytearray | memoryview,
    *,
    file_type: str | None = None,
    units: str = "m",
    max_faces: int = MAX_FACES,
    min_extent: float = DEFAULT_MIN_EXTENT,
    max_extent: float = DEFAULT_MAX_EXTENT,
) -> MeshInfo:
    """Load a triangle mesh from a file or from bytes, clean it and measure it.

    Parameters
    ----------
    source : str, os.PathLike or bytes
        A path to a mesh file, or the file's content (``bytes``, ``bytearray`` or
        ``memoryview``).
    file_type : str or None
        One of ``"stl"`` (binary or ASCII), ``"obj"``, ``"ply"``, ``"off"``, ``"glb"``
        (case-insensitive, a leading dot allowed). Required for bytes; for a path it defaults to
        the file's suffix.
    units : str
        Unit of the file's coordinates: ``"m"``, ``"cm"`` or ``"mm"``. The result is in metres.
    max_faces : int
        Refuse meshes with more faces than this (checked on the raw data, before cleaning; for a
        binary STL before parsing).
    min_extent, max_extent : float, metres
        Refuse meshes whose largest extent (after unit conversion) is outside this range; a
        value out of range usually means wrong ``units``.

    Returns
    -------
    MeshInfo
        The cleaned mesh (metres) and its measurements. Scene files (GLB with several nodes)
        are flattened into one mesh, node transforms applied.

    Raises
    ------
    InputError
        ``source`` (not a path or bytes, missing file, unparsable data), ``file_type``
        (missing or unsupported), ``units``, ``max_faces``, ``min_extent``, ``max_extent``,
        ``mesh`` (binary STL of the wrong size, flat mesh, absurd extents, no triangle mesh in
        the file), ``mesh.vertices`` (non-finite) or ``mesh.faces`` (none, fewer than 4 after
        cleaning, more than ``max_faces``).
    """
    unit = choice(units, "units", tuple(UNIT_SCALES))
    limit = int_at_least(max_faces, "max_faces", 4)
    lo, hi = _extent_limits(min_extent, max_extent)

    if isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
        if file_type is None:
            raise InputError(
                "file_type",
                f"expected one of {list(FILE_TYPES)} when the source is bytes; got None",
            )
        kind = _file_type(file_type, "file_type")
        origin = f"{len(data)} bytes of {kind}"
    elif isinstance(source, (str, os.PathLike)):
        path = Path(os.fspath(source))
        if file_type is None:
            if not path.suffix:
                raise InputError(
                    "file_type",
                    f"cannot infer the type of {str(path)!r} (no suffix); pass file_type, one "
                    f"of {list(FILE_TYPES)}",
                )
            kind = _file_type(path.suffix, "file_type")
        else:
            kind = _file_type(file_type, "file_type")
        if not path.is_file():
            raise InputError("source", f"expected an existing mesh file; got {str(path)!r}")
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise InputError("source", f"cannot read {str(path)!r}: {exc}") from exc
        origin = str(path)
    else:
        raise InputError(
            "source", f"expected a path (str or os.PathLike) or bytes; got {type(source).__name__}"
        )

    if kind == "stl":
        _check_stl(data, limit)
    if kind == "obj":
        data = _absolute_obj_indices(_normal_obj_text(data))
    vertices, faces, notes, objects = _parse(data, kind)
    logger.debug("parsed %s: %d vertices, %d faces", origin, len(vertices), len(faces))
    return _build(vertices, faces, unit, limit, lo, hi, notes, objects)


def mesh_from_arrays(
    vertices: Any,
    faces: Any,
    *,
    units: str = "m",
    max_faces: int = MAX_FACES,
    min_extent: float = DEFAULT_MIN_EXTENT,
    max_extent: float = DEFAULT_MAX_EXTENT,
) -> MeshInfo:
    """Build a cleaned, measured mesh from vertex and face arrays.

    Parameters
    ----------
    vertices : (V, 3) float, in ``units``
        Vertex positions; all finite.
    faces : (F, 3) int
        Vertex indices of each triangle, in ``[0, V)``; an integer dtype is required.
    units : str
        ``"m"``, ``"cm"`` or ``"mm"``; the result is in metres.
    max_faces : int
        Refuse more faces than this.
    min_extent, max_extent : float, metres
        Accepted range of the largest extent after unit conversion.

    Returns
    -------
    MeshInfo

    Raises
    ------
    InputError
        Same fields as :func:`load_mesh`.
    """
    unit = choice(units, "units", tuple(UNIT_SCALES))
    limit = int_at_least(max_faces, "max_faces", 4)
    lo, hi = _extent_limits(min_extent, max_extent)
    return _build(vertices, faces, unit, limit, lo, hi)


# ----------------------------------------------------------------------------------------------
# parsing


def _extent_limits(min_extent: Any, max_extent: Any) -> tuple[float, float]:
    lo = positive_float(min_extent, "min_extent")
    hi = positive_float(max_extent, "max_extent")
    if hi <= lo:
        raise InputError("max_extent", f"expected a value > min_extent = {lo:g}; got {hi:g}")
    return lo, hi


def _file_type(value: Any, field: str) -> str:
    if not isinstance(value, str):
        raise InputError(field, f"expected one of {list(FILE_TYPES)}; got {value!r}")
    kind = value.strip().lower().lstrip(".")
    if kind not in FILE_TYPES:
        raise InputError(field, f"expected one of {list(FILE_TYPES)}; got {value!r}")
    return kind


def _check_stl(data: bytes, max_faces: int) -> None:
    """Binary STL must be exactly ``84 + 50 n`` bytes; anything else must be ASCII STL."""
    size = len(data)
    if size >= _STL_HEADER:
        count = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
        if size == _STL_HEADER + _STL_RECORD * count:
            if count > max_faces:
                raise LimitError(
                    "mesh.faces",
                    f"expected at most max_faces = {max_faces} faces; the binary STL header "
                    f"declares {count}",
                )
            return
    if _looks_like_ascii_stl(data):
        return
    if size < _STL_HEADER:
        raise InputError(
            "mesh",
            f"expected a binary STL of at least {_STL_HEADER} bytes (80-byte header and a "
            f"triangle count) or an ASCII STL starting with 'solid'; got {size} bytes",
        )
    raise InputError(
        "mesh",
        f"binary STL size mismatch: the header declares {count} triangles, so the file must be "
        f"{_STL_HEADER} + {_STL_RECORD} * {count} = {_STL_HEADER + _STL_RECORD * count} bytes; "
        f"got {size} bytes (truncated or not an STL file; it is not ASCII STL either, which "
        "starts with 'solid')",
    )


def _looks_like_ascii_stl(data: bytes) -> bool:
    """ASCII STL starts with ``solid`` and is text (binary headers may start with it too)."""
    head = data[:1024]
    if head.lstrip()[:5].lower() != b"solid":
        return False
    text = set(range(32, 127)) | set(b"\t\n\r\f\v")
    return all(byte in text for byte in head)


#: Keyword arguments of trimesh's loaders: geometry only. Materials, textures and colours are
#: never read (they are not needed to plan, and reading them could fail on a missing ``.mtl``,
#: a broken image or an optional image library); OBJ objects stay separate so they can be
#: counted.
_LOAD_OPTIONS: dict[str, dict[str, Any]] = {
    "obj": {"skip_materials": True, "split_objects": True, "group_material": False},
    "ply": {"skip_materials": True},
    "glb": {"skip_materials": True},
}


def _normal_obj_text(data: bytes) -> bytes:
    """OBJ bytes without what trimesh's reader trips on: a UTF-8 byte order mark (it breaks
    the first line), carriage returns alone as line ends (classic Mac), tabs as separators."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    if b"\r" in data:
        data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    if b"\t" in data:
        data = data.replace(b"\t", b" ")
    return data


#: a face or line element with a minus sign (after :func:`_normal_obj_text`: no tabs, no CR)
_NEGATIVE_INDEX = re.compile(rb"\n[ ]*[fl] [^\n-]*-")
_OBJ_COUNTED = {b"v": 0, b"vt": 1, b"vn": 2}


def _absolute_obj_indices(data: bytes) -> bytes:
    """OBJ text with negative (relative) face and line indices made absolute.

    A negative index counts back from the last vertex (texture coordinate, normal) defined
    before the line that uses it, so ``f -3 -2 -1`` is the last three vertices so far. trimesh
    counts back from the end of the whole file instead, which is the same only when every
    vertex comes before every face; with several objects each using ``-1``.. it turns every
    object into the last one. Text without negative indices is returned as is.
    """
    if _NEGATIVE_INDEX.search(b"\n" + data) is None:
        return data
    lines = data.replace(b"\r\n", b"\n").replace(b"\\\n", b"").split(b"\n")
    counts = [0, 0, 0]
    out = []
    for number, line in enumerate(lines, start=1):
        words = line.split()
        if not words:
            out.append(line)
            continue
        head = words[0]
        slot = _OBJ_COUNTED.get(head)
        if slot is not None:
            counts[slot] += 1
        elif head in (b"f", b"l") and b"-" in line:
            tokens = []
            for word in words[1:]:
                parts = word.split(b"/")
                for k, part in enumerate(parts[:3]):
                    if part.startswith(b"-") and part[1:].isdigit():
                        index = counts[k] + 1 + int(part)
                        if index < 1:
                            what = ("vertices", "texture coordinates", "normals")[k]
                            raise InputError(
                                "mesh",
                                f"OBJ line {number}: relative index {part.decode()} refers "
                                f"before the first of the {counts[k]} {what} defined so far",
                            )
                        parts[k] = str(index).encode()
                tokens.append(b"/".join(parts))
            line = b" ".join([head, *tokens])
        out.append(line)
    return b"\n".join(out)


def _parse(data: bytes, kind: str) -> tuple[FloatArray, IntArray, list[str], list[str]]:
    """Parse with trimesh and flatten its scene into one (vertices, faces) pair.

    Only geometry is taken: every geometry instance of the scene graph (an OBJ object, a glTF
    mesh node, an STL solid) has its node transform applied to its vertices; visuals are never
    touched (``Scene.dump`` would copy them, and copying a texture needs Pillow). Anything the
    parser raises on the bytes is an :class:`InputError` on ``source``.

    Returns the vertices, the faces, notes on geometry that was ignored (points, lines) and the
    names of the file's objects (scene nodes) that were merged.
    """
    try:
        scene = trimesh.load(
            io.BytesIO(data),
            file_type=kind,
            force="scene",
            process=False,
            **_LOAD_OPTIONS.get(kind, {}),
        )
        if not isinstance(scene, trimesh.Scene):
            scene = trimesh.Scene(scene)
        instances = [(node, scene.graph[node]) for node in scene.graph.nodes_geometry]
        parts = [
            (node, name, np.asarray(transform, dtype=np.float64), scene.geometry[name])
            for node, (transform, name) in instances
        ]
    except MemoryError:
        raise  # over the memory limit: not the bytes' fault alone (the service says 413)
    except Exception as exc:  # trimesh raises many types on malformed input
        raise InputError(
            "source", f"could not parse the data as {kind}: {type(exc).__name__}: {exc}"
        ) from exc
    if kind == "obj":
        parts.reverse()  # trimesh's OBJ reader emits the objects last first

    meshes = []
    ignored: list[str] = []
    for node, _name, transform, geometry in parts:
        if isinstance(geometry, trimesh.Trimesh) and len(geometry.faces) > 0:
            meshes.append((str(node), transform, geometry))
        else:
            ignored.append(type(geometry).__name__)
    if not meshes:
        found = sorted(set(ignored))
        what = f"only {', '.join(found)} without faces" if found else "no geometry"
        raise InputError(
            "mesh.faces",
            f"expected a triangle mesh with at least one face in the {kind} data; found {what} "
            "(empty, a point cloud or unparsable)",
        )
    notes = []
    if ignored:
        names = ", ".join(sorted(set(ignored)))
        notes.append(f"ignored {len(ignored)} geometries without triangles ({names})")
    vertices = []
    faces = []
    offset = 0
    for _node, transform, geometry in meshes:
        v = _transformed(np.asarray(geometry.vertices, dtype=np.float64), transform)
        f = np.asarray(geometry.faces)
        vertices.append(v)
        faces.append(f.astype(np.intp) + offset if f.dtype.kind in "iu" else f)
        offset += len(v)
    objects = [node for node, _, _ in meshes]
    return np.concatenate(vertices, axis=0), np.concatenate(faces, axis=0), notes, objects


def _transformed(points: FloatArray, transform: FloatArray) -> FloatArray:
    """``points`` (n, 3) moved by the homogeneous ``transform`` (4, 4); the identity is exact."""
    if transform.shape != (4, 4):
        raise InputError("mesh", f"expected 4 x 4 node transforms; got shape {transform.shape}")
    if np.array_equal(transform, np.eye(4)):
        return points
    with np.errstate(all="ignore"):  # non-finite results are refused by validation
        return points @ transform[:3, :3].T + transform[:3, 3]


# ----------------------------------------------------------------------------------------------
# cleaning and measuring


def _validate_faces(faces: Any, n_vertices: int, max_faces: int) -> IntArray:
    arr = np.asarray(faces)
    if arr.dtype == object or arr.dtype.kind not in "iu":
        raise InputError(
            "mesh.faces", f"expected an integer array of vertex indices; got dtype {arr.dtype}"
        )
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError("mesh.faces", f"expected shape (F, 3); got {arr.shape}")
    if arr.shape[0] == 0:
        raise InputError("mesh.faces", "expected a non-empty mesh; got 0 faces")
    if arr.shape[0] > max_faces:
        raise LimitError(
            "mesh.faces", f"expected at most max_faces = {max_faces} faces; got {arr.shape[0]}"
        )
    bad = (arr < 0) | (arr >= n_vertices)
    if np.any(bad):
        row = int(np.argwhere(bad)[0, 0])
        raise InputError(
            "mesh.faces",
            f"expected vertex indices in [0, {n_vertices}); row {row} is {arr[row].tolist()}",
        )
    return arr.astype(np.intp)


def _build(
    vertices: Any,
    faces: Any,
    units: str,
    max_faces: int,
    min_extent: float,
    max_extent: float,
    notes: list[str] | None = None,
    objects: list[str] | None = None,
) -> MeshInfo:
    """Validate, clean, check, orient and measure a mesh (vertices in ``units``)."""
    verts = as_rows(vertices, "mesh.vertices", 3, max_abs=MAX_COORDINATE / UNIT_SCALES[units])
    if verts.shape[0] == 0:
        raise InputError("mesh.vertices", "expected a non-empty mesh; got 0 vertices")
    tris = _validate_faces(faces, verts.shape[0], max_faces)
    verts = verts * UNIT_SCALES[units]
    notes = list(notes or [])
    mesh = _clean(verts, tris, notes)
    points = np.asarray(mesh.vertices, dtype=np.float64)
    extents = points.max(axis=0) - points.min(axis=0)
    largest = float(extents.max())
    _check_size_and_shape(points, extents, units, min_extent, max_extent)
    normals_fixed = _orient(mesh, notes)
    notes.extend(_body_notes(mesh, objects or []))
    size_note = _size_note(largest, units)
    if size_note:
        notes.append(size_note)
    volume, center = _mass_properties(mesh, notes)
    torque_scale = float(np.max(np.linalg.norm(points - center, axis=1)))
    for note in notes:
        logger.info("%s", note)
    return MeshInfo(
        mesh=mesh,
        watertight=bool(mesh.is_watertight),
        winding_consistent=bool(mesh.is_winding_consistent),
        normals_fixed=normals_fixed,
        volume=volume,
        center_of_mass=readonly(center),
        torque_scale=torque_scale,
        extents=readonly(extents),
        warnings=tuple(notes),
    )


def _clean(verts: FloatArray, tris: IntArray, notes: list[str]) -> trimesh.Trimesh:
    """Merge duplicate vertices, drop degenerate and duplicate faces and unused vertices
    (noting what was dropped); at least 4 faces must remain."""
    mesh = trimesh.Trimesh(vertices=verts, faces=tris, process=False, validate=False)
    n_vertices_raw = len(mesh.vertices)
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    n_degenerate = len(tris) - len(mesh.faces)
    n_after_degenerate = len(mesh.faces)
    mesh.update_faces(mesh.unique_faces())
    n_duplicate = n_after_degenerate - len(mesh.faces)
    mesh.remove_unreferenced_vertices()
    logger.debug(
        "cleaned mesh: %d -> %d vertices, dropped %d degenerate and %d duplicate faces",
        n_vertices_raw,
        len(mesh.vertices),
        n_degenerate,
        n_duplicate,
    )
    if n_degenerate:
        notes.append(f"dropped {n_degenerate} degenerate (zero-area) faces")
    if n_duplicate:
        notes.append(f"dropped {n_duplicate} duplicate faces")
    if len(mesh.faces) < 4:
        raise InputError(
            "mesh.faces",
            f"expected at least 4 non-degenerate faces (a closed solid has at least 4); got "
            f"{len(mesh.faces)} after dropping {n_degenerate} degenerate and {n_duplicate} "
            "duplicate faces",
        )
    return mesh


def _check_size_and_shape(
    points: FloatArray, extents: FloatArray, units: str, min_extent: float, max_extent: float
) -> None:
    """The largest extent within [min_extent, max_extent] metres, and not flat."""
    largest = float(extents.max())
    if largest > max_extent:
        raise InputError(
            "mesh",
            f"expected a largest extent <= max_extent = {max_extent:g} m; got {largest:.6g} m "
            f"with units={units!r} (wrong units?{_unit_hint(largest, units, ' ')})",
        )
    if largest < min_extent:
        raise InputError(
            "mesh",
            f"expected a largest extent >= min_extent = {min_extent:g} m; got {largest:.6g} m "
            f"with units={units!r} (wrong units?{_unit_hint(largest, units, ' ')})",
        )
    spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    if spread[-1] <= _FLAT_RATIO * spread[0]:
        raise InputError(
            "mesh",
            "expected a solid (3D) mesh; got a flat one: all vertices lie in a plane (extents "
            f"{np.array2string(extents, precision=4)} m)",
        )


def _orient(mesh: trimesh.Trimesh, notes: list[str]) -> bool:
    """Make the winding consistent and watertight bodies face outward; True if any face was
    turned."""
    flipped = _fix_winding(mesh)
    if flipped:
        notes.append(f"made the winding consistent by flipping {flipped} faces")
    before = mesh.faces.copy()
    with np.errstate(divide="ignore", invalid="ignore"):  # a flat body: 0 / 0 centre, kept
        trimesh.repair.fix_inversion(mesh, multibody=True)
    inverted = int(np.count_nonzero(np.any(before != mesh.faces, axis=1)))
    if inverted:
        notes.append(f"turned {inverted} inside-out faces (watertight bodies) the right way out")
    return bool(flipped or inverted)


def _mass_properties(mesh: trimesh.Trimesh, notes: list[str]) -> tuple[float | None, FloatArray]:
    """Volume (m^3, None when undefined) and centre of mass (3,) metres: volumetric for a
    closed, consistently wound, positive-volume mesh, else the area-weighted surface centroid
    (noting why)."""
    watertight = bool(mesh.is_watertight)
    winding = bool(mesh.is_winding_consistent)
    if watertight and winding and float(mesh.volume) > 0.0:
        return float(mesh.volume), np.asarray(mesh.center_mass, dtype=np.float64)
    areas = np.asarray(mesh.area_faces, dtype=np.float64)
    center = (areas[:, None] * np.asarray(mesh.triangles_center)).sum(axis=0) / areas.sum()
    if not watertight:
        boundary = _boundary_edge_count(mesh)
        reason = f"the mesh is not watertight ({boundary} boundary or non-manifold edges)"
    elif not winding:
        reason = "the mesh's winding could not be made consistent (non-orientable surface)"
    else:
        reason = f"the mesh encloses a non-positive volume ({float(mesh.volume):.3g} m^3)"
    notes.append(
        f"{reason}: volume is undefined and the centre of mass is the area-weighted surface "
        "centroid, not the volumetric one"
    )
    if not watertight:
        notes.append("the outward orientation of the normals of an open mesh is not verified")
    return None, np.asarray(center, dtype=np.float64)


def _length(metres: float) -> str:
    """A length for a person: millimetres under a metre, metres above."""
    return f"{metres * 1e3:.3g} mm" if metres < 1.0 else f"{metres:.3g} m"


def _size_note(largest: float, units: str) -> str | None:
    """A warning when the largest extent (metres) is implausible for a grasp, else None."""
    lo, hi = PLAUSIBLE_EXTENT
    if lo <= largest <= hi:
        return None
    given = largest / UNIT_SCALES[units]
    hint = _unit_hint(largest, units, " (")
    return (
        f"implausible size for a grasp (largest extent {_length(largest)}, expected "
        f"{_length(lo)} to {_length(hi)}): are the units right? got {given:.3g} {units}; "
        f"units={units} was given{hint}{')' if hint else ''}"
    )


def _unit_hint(largest: float, units: str, lead: str) -> str:
    """``lead`` and the other units that would make the size plausible, or ``""``."""
    lo, hi = PLAUSIBLE_EXTENT
    given = largest / UNIT_SCALES[units]
    plausible = [
        f"units={u} would make it {_length(given * UNIT_SCALES[u])}"
        for u in UNIT_SCALES
        if u != units and lo <= given * UNIT_SCALES[u] <= hi
    ]
    return lead + "; ".join(plausible) if plausible else ""


def _names(names: list[str], show: int = 5) -> str:
    cut = [repr(n if len(n) <= 40 else n[:37] + "...") for n in names[:show]]
    return ", ".join(cut) + (f", ... ({len(names) - show} more)" if len(names) > show else "")


def _body_notes(mesh: trimesh.Trimesh, objects: list[str]) -> list[str]:
    """Warnings on a mesh of several bodies or objects: how many were merged, which overlap.

    ``objects`` are the names of the file's objects (scene nodes), empty for arrays.
    """
    index = mesh_bodies(mesh)
    parts = index.bodies
    source = f" (the file's {len(objects)} objects: {_names(objects)})" if len(objects) > 1 else ""
    if parts.count < 2:
        if len(objects) < 2:
            return []
        return [f"merged the file's {len(objects)} objects ({_names(objects)}) into one mesh"]
    notes = [
        f"merged {parts.count} bodies (disconnected parts) into one object, planned as one "
        f"rigid body{source}"
    ]
    pairs, untested = index.pairs, index.untested
    if pairs:
        shown = ", ".join(f"{i} and {j}" for i, j in pairs[:5]) + (
            ", ..." if len(pairs) > 5 else ""
        )
        notes.append(
            f"{len(pairs)} {'pair' if len(pairs) == 1 else 'pairs'} of bodies overlap or touch "
            f"(bodies {shown}, numbered in file order): part of the surface lies inside the "
            "object (plans exclude candidates there), and the volume and centre of mass count "
            "the overlap twice"
        )
    if untested:
        notes.append(
            f"{untested} pairs of bodies with intersecting bounding boxes were not "
            "checked for overlap"
        )
    return notes


def _boundary_edge_count(mesh: trimesh.Trimesh) -> int:
    """Number of distinct edges not shared by exactly two faces."""
    edges = np.sort(np.asarray(mesh.edges), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return int(np.count_nonzero(counts != 2))


def _fix_winding(mesh: trimesh.Trimesh) -> int:
    """Make adjacent faces traverse their shared edge in opposite directions, in place.

    A breadth-first spanning forest of the face adjacency decides, for every face, whether it
    must be flipped relative to its component's root; the parity is propagated by pointer
    jumping (vectorised). In each connected component the orientation of the majority of the
    faces is kept. (``trimesh.repair.fix_winding`` needs networkx, which is not a dependency.)

    Returns
    -------
    flipped : int
        Number of faces flipped.
    """
    if mesh.is_winding_consistent:
        return 0
    faces = np.asarray(mesh.faces, dtype=np.intp).copy()
    n = len(faces)
    pairs = np.asarray(mesh.face_adjacency, dtype=np.intp)
    shared = np.asarray(mesh.face_adjacency_edges, dtype=np.intp)
    if len(pairs) == 0:
        return 0

    def runs_forward(index: IntArray) -> BoolArray:
        f = faces[index]
        u, v = shared[:, 0:1], shared[:, 1:2]
        nxt = np.roll(f, -1, axis=1)
        return np.any((f == u) & (nxt == v), axis=1)

    # a pair is inconsistent when both faces run the shared edge the same way
    inconsistent = runs_forward(pairs[:, 0]) == runs_forward(pairs[:, 1])

    # a virtual root (node n) linked to one face of every component gives one traversal
    n_comp, labels = _components(
        coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)),
        directed=False,
    )
    firsts = np.unique(labels, return_index=True)[1]
    rows = np.concatenate([pairs[:, 0], np.full(n_comp, n)])
    cols = np.concatenate([pairs[:, 1], firsts])
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n + 1, n + 1)).tocsr()
    _, parent = breadth_first_order(graph, n, directed=False, return_predecessors=True)
    parent[n] = n
    # relation of each node to its parent: look the tree edge up among the adjacency pairs
    keys = np.minimum(pairs[:, 0], pairs[:, 1]) * (n + 1) + np.maximum(pairs[:, 0], pairs[:, 1])
    order = np.argsort(keys)
    child = np.arange(n + 1)
    tree_keys = np.minimum(parent, child) * (n + 1) + np.maximum(parent, child)
    slot = np.clip(np.searchsorted(keys[order], tree_keys), 0, len(keys) - 1)
    found = keys[order][slot] == tree_keys
    parity = found & inconsistent[order][slot]
    parity[parent == n] = False
    # pointer jumping: parity to the root
    while np.any(parent != n):
        parity = parity ^ parity[parent]
        parent = parent[parent]
    flip = parity[:n]
    # keep the majority orientation of each component
    flipped_per = np.bincount(labels, weights=flip.astype(np.float64), minlength=n_comp)
    sizes = np.bincount(labels, minlength=n_comp)
    flip = flip ^ (flipped_per > sizes / 2.0)[labels]
    count = int(np.count_nonzero(flip))
    if count:
        faces[flip] = faces[flip][:, ::-1]
        mesh.faces = faces
    return count


def as_mesh_info(mesh: Any) -> MeshInfo:
    """``mesh`` as a MeshInfo: a MeshInfo as is, a trimesh.Trimesh cleaned by
    :func:`mesh_from_arrays` (metres)."""
    if isinstance(mesh, MeshInfo):
        # the two numbers the planner's trusted cores take from it unchecked (a MeshInfo made
        # by hand, not by load_mesh or mesh_from_arrays, may hold anything)
        checked_frame(mesh.center_of_mass, mesh.torque_scale)
        return mesh
    if isinstance(mesh, trimesh.Trimesh):
        return mesh_from_arrays(np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int64))
    raise InputError("mesh", f"expected a MeshInfo or a trimesh.Trimesh; got {type(mesh).__name__}")
