"""Heatmaps of a plan: the mesh with per-vertex colours by feasibility and quality.

The file opens in MeshLab or Blender (PLY with vertex colours). Each vertex takes the state of
its candidate (vertex candidates) or of the nearest candidate (surface samples):

============================  ===============  ==========================================
state                         ``status`` value colour
============================  ===============  ==========================================
fixed contact (marked)        4                blue (0, 90, 255)
ranked grasp (top k)          5                magenta (255, 0, 200)
excluded near a fixed finger  0                dark grey (70, 70, 70)
not force closure             1                light grey (180, 180, 180)
force closure, collides       2                red (220, 50, 30)
force closure, free           3                yellow (low margin) to green (high margin)
============================  ===============  ==========================================

The PLY also carries per-vertex scalar properties ``quality`` (the margin divided by the largest
feasible margin, in [0, 1]; 0 where not feasible) and ``status`` (the table above), which
MeshLab shows as a scalar field.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from planner._types import FloatArray, IntArray
from planner.errors import InputError
from planner.mesh import MeshInfo
from planner.plan import PlanResult

__all__ = ["STATUS_COLOURS", "export_heatmap", "heatmap"]

#: RGB of each status (3 is interpolated between LOW and HIGH)
STATUS_COLOURS = {
    0: (70, 70, 70),
    1: (180, 180, 180),
    2: (220, 50, 30),
    4: (0, 90, 255),
    5: (255, 0, 200),
}
LOW, HIGH = np.array([255, 220, 0]), np.array([0, 150, 60])


def heatmap(
    mesh: MeshInfo | trimesh.Trimesh, result: PlanResult, *, mark_radius: float | None = None
) -> trimesh.Trimesh:
    """A copy of the planned mesh coloured by the plan (see the module docstring).

    Parameters
    ----------
    mesh : MeshInfo or trimesh.Trimesh
        The mesh the plan ran on (metres; for vertex candidates, the same vertex order).
    result : PlanResult
    mark_radius : float, metres, optional
        Vertices this close to a fixed contact are marked; default 2% of the bounding-box
        diagonal (at least the nearest vertex is always marked).

    Returns
    -------
    trimesh.Trimesh
        With ``visual.vertex_colors`` (V, 4) uint8 and ``vertex_attributes`` ``quality`` (V,)
        float and ``status`` (V,) int.

    Raises
    ------
    InputError
        ``mesh`` does not match ``result`` (vertex candidates on a different vertex count).
    """
    tri = mesh.mesh if isinstance(mesh, MeshInfo) else mesh
    if not isinstance(tri, trimesh.Trimesh):
        raise InputError(
            "mesh", f"expected a MeshInfo or a trimesh.Trimesh; got {type(mesh).__name__}"
        )
    verts = np.asarray(tri.vertices, dtype=np.float64)
    n_vert = len(verts)
    if result.candidate_source == "vertices":
        if len(result.candidate_ids) != n_vert:
            raise InputError(
                "mesh",
                f"expected the mesh the plan ran on ({len(result.candidate_ids)} vertices); got "
                f"one with {n_vert}",
            )
        owner: IntArray = np.asarray(result.candidate_ids)
        which = np.empty(n_vert, dtype=np.intp)
        which[owner] = np.arange(len(owner))
    else:
        which = cKDTree(result.candidate_points).query(verts, k=1)[1].astype(np.intp)

    feasible = result.feasible_mask[which]
    free = result.collision_free[which]
    status = np.where(~result.tested[which], 0, np.where(~feasible, 1, np.where(free, 3, 2)))
    margins = result.margin[result.feasible_mask]
    top = float(margins.max()) if margins.size else 0.0
    quality: FloatArray = np.where(
        feasible & (top > 0), result.margin[which] / max(top, 1e-300), 0.0
    )
    quality = np.clip(quality, 0.0, 1.0)

    tree = cKDTree(verts)
    diag = float(np.linalg.norm(verts.max(axis=0) - verts.min(axis=0)))
    radius = 0.02 * diag if mark_radius is None else float(mark_radius)
    for g in result.grasps:
        status[tree.query(g.position, k=1)[1]] = 5
    for c in result.fixed_contacts:
        marked = tree.query_ball_point(c.position, radius)
        status[marked] = 4
        status[tree.query(c.position, k=1)[1]] = 4

    rgb = np.zeros((n_vert, 3))
    for value, colour in STATUS_COLOURS.items():
        rgb[status == value] = colour
    good = status == 3
    rgb[good] = LOW + quality[good, None] * (HIGH - LOW)
    colours = np.hstack([np.rint(rgb), np.full((n_vert, 1), 255)]).astype(np.uint8)

    out = trimesh.Trimesh(
        vertices=verts.copy(),
        faces=np.asarray(tri.faces).copy(),
        vertex_colors=colours,
        process=False,
        validate=False,
    )
    out.vertex_attributes["quality"] = quality.astype(np.float32)
    out.vertex_attributes["status"] = status.astype(np.int32)
    return out


def export_heatmap(
    path: str | os.PathLike[str],
    mesh: MeshInfo | trimesh.Trimesh,
    result: PlanResult,
    *,
    mark_radius: float | None = None,
) -> Path:
    """Write :func:`heatmap` to ``path`` (``.ply``: binary PLY with colours and scalars;
    ``.glb``: colours only). Returns the path written.

    Raises
    ------
    InputError
        ``path`` has another suffix, or its directory does not exist.
    """
    target = Path(os.fspath(path))
    suffix = target.suffix.lower()
    if suffix not in (".ply", ".glb"):
        raise InputError("export", f"expected a .ply or .glb file name; got {str(target)!r}")
    if not target.parent.is_dir():
        raise InputError("export", f"expected an existing directory; got {str(target.parent)!r}")
    coloured = heatmap(mesh, result, mark_radius=mark_radius)
    if suffix == ".ply":
        data = trimesh.exchange.ply.export_ply(coloured, encoding="binary", include_attributes=True)
    else:
        data = coloured.export(file_type="glb")
    target.write_bytes(data)
    return target
