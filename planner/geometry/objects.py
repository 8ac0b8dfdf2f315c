"""The benchmark and demo objects.

Every function returns a new watertight :class:`trimesh.Trimesh` in metres, centred at the origin
(which is also its centre of mass), with consistent winding and outward face normals (positive
volume). The vertex counts are exact and part of the contract, because the benchmark's candidate
contacts are the vertices. Vertex normals are trimesh's ``mesh.vertex_normals``, nothing special.

========================  ========  =========================================================
function                  vertices  construction
========================  ========  =========================================================
:func:`box602`            602       cube, each face an 11 x 11 vertex grid (shared edges)
:func:`torus1225`         1225      35 x 35 parametric grid
:func:`icosphere642`      642       ``trimesh.creation.icosphere(subdivisions=3)``
:func:`cylinder`          546       32 segments: 11 side rings, 3 inner rings + centre per cap
========================  ========  =========================================================
"""

from __future__ import annotations

import itertools

import numpy as np
import trimesh

from planner._types import FloatArray, IntArray
from planner.errors import InputError
from planner.validation import int_at_least, positive_float

__all__ = [
    "DEMO_CONTACT_VERTICES",
    "DEMO_FINGER",
    "benchmark_objects",
    "box602",
    "cylinder",
    "icosphere642",
    "torus",
    "torus1225",
]

_BOX_GRID = 11
_TORUS_GRID = 35


def _mesh(vertices: FloatArray, faces: IntArray) -> trimesh.Trimesh:
    """A Trimesh exactly as given (no merging, no reordering)."""
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)


def _grid_quads(rows: int, cols: int, wrap_rows: bool, wrap_cols: bool) -> IntArray:
    """Triangles of a ``rows x cols`` vertex grid indexed ``i * cols + j``.

    Each quad ``(i, j), (i+1, j), (i+1, j+1), (i, j+1)`` becomes two triangles wound
    counter-clockwise when the ``i`` direction is ``u`` and ``j`` is ``v`` with ``u x v`` the
    intended outward normal. Returns ``(2 * quads, 3)`` int.
    """
    n_i = rows if wrap_rows else rows - 1
    n_j = cols if wrap_cols else cols - 1
    gi, gj = np.meshgrid(np.arange(n_i), np.arange(n_j), indexing="ij")
    i, j = gi.ravel(), gj.ravel()
    i1 = (i + 1) % rows
    j1 = (j + 1) % cols
    a = i * cols + j
    b = i1 * cols + j
    c = i1 * cols + j1
    d = i * cols + j1
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.intp)


def box602(size: float = 0.1) -> trimesh.Trimesh:
    """Cube of side ``size`` whose six faces are 11 x 11 vertex grids.

    Parameters
    ----------
    size : float, metres
        Edge length; the cube is ``[-size/2, size/2]^3``.

    Returns
    -------
    trimesh.Trimesh
        602 vertices (``6 * 10^2 + 2`` lattice points on the surface), 1200 triangles.
    """
    side = positive_float(size, "size")
    n = _BOX_GRID - 1
    index: dict[tuple[int, int, int], int] = {}
    lattice: list[tuple[int, int, int]] = []
    faces: list[IntArray] = []
    for axis in range(3):
        u_axis, v_axis = (axis + 1) % 3, (axis + 2) % 3  # e_u x e_v = e_axis
        for level, sign in ((n, 1), (0, -1)):
            ids = np.empty((_BOX_GRID, _BOX_GRID), dtype=np.intp)
            for iu in range(_BOX_GRID):
                for iv in range(_BOX_GRID):
                    key = [0, 0, 0]
                    key[axis], key[u_axis], key[v_axis] = level, iu, iv
                    t = (key[0], key[1], key[2])
                    if t not in index:
                        index[t] = len(lattice)
                        lattice.append(t)
                    ids[iu, iv] = index[t]
            local = _grid_quads(_BOX_GRID, _BOX_GRID, False, False)
            tri = ids.ravel()[local]
            faces.append(tri if sign > 0 else tri[:, ::-1])
    vertices = (np.array(lattice, dtype=np.float64) / n - 0.5) * side
    return _mesh(vertices, np.concatenate(faces))


def torus(major: float = 0.05, minor: float = 0.02, grid: int = 35) -> trimesh.Trimesh:
    """Torus about the z axis on a ``grid x grid`` parametric grid.

    Parameters
    ----------
    major : float, metres
        Distance from the centre to the tube's centre line.
    minor : float, metres
        Tube radius, ``0 < minor < major``.
    grid : int
        Samples of each angle, 3..2000 (224 gives 100,352 faces, the large benchmark mesh).

    Returns
    -------
    trimesh.Trimesh
        ``grid**2`` vertices ``((R + r cos v) cos u, (R + r cos v) sin u, r sin v)`` for
        ``u, v = 2 pi k / grid``, ``2 grid**2`` triangles, wound outward.
    """
    big = positive_float(major, "major")
    small = positive_float(minor, "minor")
    if small >= big:
        raise InputError("minor", f"expected minor < major = {big}; got {small}")
    n = int_at_least(grid, "grid", 3, 2000)
    angles = 2.0 * np.pi * np.arange(n) / n
    u, v = np.meshgrid(angles, angles, indexing="ij")
    ring = big + small * np.cos(v)
    vertices = np.stack([ring * np.cos(u), ring * np.sin(u), small * np.sin(v)], -1).reshape(-1, 3)
    # d/du is along +phi and d/dv along the tube's circle, so (d/du) x (d/dv) points out of the
    # tube: the grid's triangles are wound outward as they are.
    faces = _grid_quads(n, n, True, True)
    return _mesh(vertices, faces)


def torus1225(major: float = 0.05, minor: float = 0.02) -> trimesh.Trimesh:
    """The paper-sized torus: :func:`torus` on a 35 x 35 grid (1225 vertices, 2450 triangles)."""
    return torus(major, minor, _TORUS_GRID)


def icosphere642(radius: float = 0.05) -> trimesh.Trimesh:
    """Icosphere of three subdivisions.

    Parameters
    ----------
    radius : float, metres
        Radius of the circumscribed sphere (all vertices lie on it).

    Returns
    -------
    trimesh.Trimesh
        642 vertices, 1280 triangles.
    """
    r = positive_float(radius, "radius")
    return trimesh.creation.icosphere(subdivisions=3, radius=r)


def cylinder(
    radius: float = 0.03,
    height: float = 0.1,
    *,
    segments: int = 32,
    side_rings: int = 11,
    cap_rings: int = 3,
) -> trimesh.Trimesh:
    """Cylinder about the z axis with vertices spread over its side and caps.

    The side is ``side_rings`` rings of ``segments`` vertices, evenly spaced from ``z = -h/2`` to
    ``z = h/2`` (the first and last are the caps' rims). Each cap adds ``cap_rings`` concentric
    inner rings of ``segments`` vertices at radii ``radius * k / (cap_rings + 1)`` and a centre
    vertex, so every vertex is a possible contact on the side, a rim or a cap.

    Parameters
    ----------
    radius : float, metres
        Radius of the side (its vertices lie on the circle).
    height : float, metres
        Length along z; the cylinder spans ``[-height/2, height/2]``.
    segments : int
        Vertices per ring, >= 3.
    side_rings : int
        Rings on the side including both rims, >= 2.
    cap_rings : int
        Inner rings per cap, >= 0.

    Returns
    -------
    trimesh.Trimesh
        ``segments * (side_rings + 2 * cap_rings) + 2`` vertices: 546 with the defaults.
    """
    r = positive_float(radius, "radius")
    h = positive_float(height, "height")
    seg = int_at_least(segments, "segments", 3)
    n_side = int_at_least(side_rings, "side_rings", 2)
    n_cap = int_at_least(cap_rings, "cap_rings", 0)
    phi = 2.0 * np.pi * np.arange(seg) / seg
    circle = np.stack([np.cos(phi), np.sin(phi)], -1)  # (seg, 2)

    # Side: ring i at z_i, index i * seg + j. u = ring (up), v = around: (+z) x (+phi) points
    # inward, so the grid's triangles are reversed.
    z = np.linspace(-h / 2.0, h / 2.0, n_side)
    side = np.concatenate([np.column_stack([r * circle, np.full(seg, zi)]) for zi in z], axis=0)
    faces = [_grid_quads(n_side, seg, False, True)[:, ::-1]]
    vertices = [side]
    count = side.shape[0]

    radii = r * np.arange(n_cap, 0, -1) / (n_cap + 1)  # inner rings, outermost first
    for rim_ring, sign in ((n_side - 1, 1.0), (0, -1.0)):
        zc = sign * h / 2.0
        # Rings from the rim inwards: the rim (already on the side), then the inner rings.
        ring_ids = [rim_ring * seg + np.arange(seg)]
        for rk in radii:
            vertices.append(np.column_stack([rk * circle, np.full(seg, zc)]))
            ring_ids.append(count + np.arange(seg))
            count += seg
        vertices.append(np.array([[0.0, 0.0, zc]]))
        centre = count
        count += 1
        cap: list[IntArray] = []
        for outer, inner in itertools.pairwise(ring_ids):
            nxt_o, nxt_i = np.roll(outer, -1), np.roll(inner, -1)
            # Counter-clockwise seen from +z: outer_j, outer_{j+1}, inner_{j+1} and so on.
            cap.append(np.stack([outer, nxt_o, nxt_i], 1))
            cap.append(np.stack([outer, nxt_i, inner], 1))
        last = ring_ids[-1]
        cap.append(np.stack([last, np.roll(last, -1), np.full(seg, centre)], 1))
        tri = np.concatenate(cap).astype(np.intp)
        faces.append(tri if sign > 0 else tri[:, ::-1])
    return _mesh(np.concatenate(vertices), np.concatenate(faces))


DEMO_CONTACT_VERTICES = (464, 562, 924)
"""The demo problem: three fixed fingertips at these vertices of :func:`torus1225` (not force
closure, above a table at the torus's lowest point), and a finger :data:`DEMO_FINGER`."""
DEMO_FINGER = (0.004, 0.03, 0.001)
"""The demo's finger: radius 4 mm, link 30 mm, clearance 1 mm (metres)."""


def benchmark_objects() -> dict[str, trimesh.Trimesh]:
    """The benchmark objects with default sizes, in a fixed order.

    Returns
    -------
    dict[str, trimesh.Trimesh]
        ``box602``, ``torus1225``, ``icosphere642``, ``cylinder546``, in that order.
    """
    return {
        "box602": box602(),
        "torus1225": torus1225(),
        "icosphere642": icosphere642(),
        "cylinder546": cylinder(),
    }
