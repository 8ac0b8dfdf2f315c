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
force closure, out of reach   6                teal (0, 170, 180)
============================  ===============  ==========================================

Status 6 is a hand's plan's only (``plan(..., hand=...)``, :attr:`PlanResult.reached`): a
force-closure candidate the hand's n-th finger cannot reach within its joint limits. There,
status 2 means reached but the hand collides. Without a hand, status 6 never occurs and the
legend of :func:`heatmap_document` does not list it.

The PLY also carries per-vertex scalar properties ``quality`` (the margin divided by the largest
feasible margin, in [0, 1]; 0 where not feasible) and ``status`` (the table above), which
MeshLab shows as a scalar field.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from planner._types import FloatArray, IntArray
from planner.errors import InputError
from planner.geometry.mesh import MeshInfo
from planner.pipeline.plan import PlanResult

__all__ = [
    "HAND_STATUSES",
    "HIGH",
    "LOW",
    "STATUS_COLOURS",
    "STATUS_LABELS",
    "VertexStates",
    "export_heatmap",
    "heatmap",
    "heatmap_document",
    "vertex_colours",
    "vertex_states",
]

#: RGB of each status (3 is interpolated between LOW and HIGH)
STATUS_COLOURS = {
    0: (70, 70, 70),
    1: (180, 180, 180),
    2: (220, 50, 30),
    4: (0, 90, 255),
    5: (255, 0, 200),
    6: (0, 170, 180),
}
#: RGB of status 3 at quality 0 (yellow) and quality 1 (green), interpolated linearly between
LOW, HIGH = np.array([255, 220, 0]), np.array([0, 150, 60])
#: what each status means (the legend of a heatmap)
STATUS_LABELS = {
    0: "excluded (near a fixed finger)",
    1: "not force closure",
    2: "force closure, collides",
    3: "force closure, free (low to high margin)",
    4: "fixed contact",
    5: "ranked grasp",
    6: "force closure, out of the finger's reach",
}
#: the statuses only a hand's plan has (:attr:`PlanResult.reached`)
HAND_STATUSES = frozenset({6})


@dataclass(frozen=True, eq=False)
class VertexStates:
    """The state of every mesh vertex in a plan (see the module docstring).

    Attributes
    ----------
    status : (V,) int
        The status code of each vertex (:data:`STATUS_LABELS`).
    quality : (V,) float in [0, 1]
        The margin of the vertex's candidate divided by the largest feasible margin; 0 where
        not feasible.
    margin : (V,) float
        The force-closure margin of the vertex's candidate (:class:`planner.NthFingerResult`);
        0 where not feasible or not tested.
    """

    status: IntArray
    quality: FloatArray
    margin: FloatArray


def vertex_states(
    mesh: MeshInfo | trimesh.Trimesh, result: PlanResult, *, mark_radius: float | None = None
) -> VertexStates:
    """The status, quality and margin of every vertex of the planned mesh.

    Each vertex takes the state of its candidate (vertex candidates) or of the nearest
    candidate (surface samples); the vertex nearest each ranked grasp is status 5, and the
    vertices within ``mark_radius`` of a fixed contact (at least the nearest) status 4. With a
    hand, a force-closure candidate out of the n-th finger's reach is status 6 and one reached
    where the hand collides status 2.

    Parameters
    ----------
    mesh : MeshInfo or trimesh.Trimesh
        The mesh the plan ran on (metres; for vertex candidates, the same vertex order).
    result : PlanResult
    mark_radius : float, metres, optional
        Vertices this close to a fixed contact are marked; default 2% of the bounding-box
        diagonal.

    Returns
    -------
    VertexStates
        Arrays of shape (V,), V the mesh's vertex count.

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
    collides = 2 if result.reached is None else np.where(result.reached[which], 2, 6)
    status = np.where(~result.tested[which], 0, np.where(~feasible, 1, np.where(free, 3, collides)))
    margins = result.margin[result.feasible_mask]
    top = float(margins.max()) if margins.size else 0.0
    margin: FloatArray = np.where(feasible, result.margin[which], 0.0)
    quality: FloatArray = np.where(feasible & (top > 0), margin / max(top, 1e-300), 0.0)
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
    return VertexStates(status=status.astype(np.int64), quality=quality, margin=margin)


def vertex_colours(status: IntArray, quality: FloatArray) -> IntArray:
    """RGBA colours of vertices from their status (V,) int and quality (V,) float in [0, 1]:
    :data:`STATUS_COLOURS`, and status 3 from :data:`LOW` to :data:`HIGH` by quality.

    Returns
    -------
    (V, 4) uint8
    """
    status = np.asarray(status)
    rgb = np.zeros((len(status), 3))
    for value, colour in STATUS_COLOURS.items():
        rgb[status == value] = colour
    good = status == 3
    rgb[good] = LOW + np.asarray(quality)[good, None] * (HIGH - LOW)
    return np.hstack([np.rint(rgb), np.full((len(status), 1), 255)]).astype(np.uint8)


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
    states = vertex_states(mesh, result, mark_radius=mark_radius)
    tri = mesh.mesh if isinstance(mesh, MeshInfo) else mesh
    out = trimesh.Trimesh(
        vertices=np.asarray(tri.vertices, dtype=np.float64).copy(),
        faces=np.asarray(tri.faces).copy(),
        vertex_colors=vertex_colours(states.status, states.quality),
        process=False,
        validate=False,
    )
    out.vertex_attributes["quality"] = states.quality.astype(np.float32)
    out.vertex_attributes["status"] = states.status.astype(np.int32)
    return out


def heatmap_document(
    mesh: MeshInfo | trimesh.Trimesh, result: PlanResult, *, mark_radius: float | None = None
) -> dict[str, Any]:
    """:func:`vertex_states` as a JSON-ready document, with the legend of the colours.

    Returns
    -------
    dict
        ``status`` (V,) int, ``quality`` (V,) float, ``margin`` (V,) float as lists, and
        ``legend``: per status its ``label`` and ``colours`` (sRGB 0-255; two for status 3,
        at quality 0 and 1); the statuses of :data:`HAND_STATUSES` only for a hand's plan.
        The REST API's ``heatmap`` (``return_heatmap``).
    """
    states = vertex_states(mesh, result, mark_radius=mark_radius)
    legend = []
    for code, label in STATUS_LABELS.items():
        if code in HAND_STATUSES and result.reached is None:
            continue
        colours = [LOW, HIGH] if code == 3 else [STATUS_COLOURS[code]]
        legend.append(
            {"status": code, "label": label, "colours": [[int(x) for x in c] for c in colours]}
        )
    return {
        "status": states.status.tolist(),
        "quality": states.quality.tolist(),
        "margin": states.margin.tolist(),
        "legend": legend,
    }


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
