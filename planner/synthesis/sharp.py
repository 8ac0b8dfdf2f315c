"""A hand's candidates on sharp edges and corners: face normals, not averaged vertex normals.

The mesh's vertices are the synthesis's default candidates, each with trimesh's vertex normal:
the average of the normals of the faces around it. On a smooth surface that is the surface's
normal; on a sharp edge or corner it is no face's (45 degrees off both faces at a box's edge),
and a fingertip that presses there does not meet it: the first slip puts the sphere on one of
the faces, with that face's normal. A whole-hand grasp planned on such normals holds in the
planner's model and slips in the simulator (:mod:`planner.synthesis.hand_simulation`).

:func:`face_normal_candidates` replaces each *sharp* vertex (one with an incident face whose
normal is more than ``sharp_angle`` from the vertex normal) by one candidate per group of its
incident faces with like normals: the face's normal, at the point halfway from the vertex to
that face's centroid (on the face, off the edge). Smooth vertices are kept as they are. The
hand's synthesis uses it (:func:`planner.synthesis.hand_entry.run_hand_synthesis`); the
fingertip synthesis and the plans keep the vertices as they are.
"""

from __future__ import annotations

import numpy as np
import trimesh

from planner._types import FloatArray, IntArray


def face_normal_candidates(
    mesh: trimesh.Trimesh,
    ids: IntArray,
    pts: FloatArray,
    nrm: FloatArray,
    sharp_angle: float,
) -> tuple[IntArray, FloatArray, FloatArray]:
    """The vertex candidates with each sharp vertex split by its faces (module docstring).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The object whose vertices the candidates are (``ids`` its vertex indices).
    ids : (C,) int
    pts : (C, 3) float, metres
    nrm : (C, 3) float, unit outward normals
    sharp_angle : float, radians
        A vertex is sharp when an incident face's normal is more than this from ``nrm``; a
        face joins a group when its normal is within this of the group's first (largest)
        face's.

    Returns
    -------
    ids : (C',) int
        The vertex each candidate comes from (a split vertex's id repeated).
    pts : (C', 3) float, metres
    nrm : (C', 3) float, unit outward normals
        Rows in the order of the input, each split vertex's groups in place of its row.
    """
    faces = np.asarray(mesh.faces)
    if not len(ids) or not len(faces):
        return ids, pts, nrm
    face_normals = np.asarray(mesh.face_normals, dtype=np.float64)
    centroids = np.asarray(mesh.triangles_center, dtype=np.float64)
    area = np.asarray(mesh.area_faces, dtype=np.float64)
    incident = np.asarray(mesh.vertex_faces)  # (V, k), padded with -1
    cos_sharp = float(np.cos(sharp_angle))
    rows = incident[ids]
    valid = rows >= 0
    cosines = np.einsum("cki,ci->ck", face_normals[np.maximum(rows, 0)], nrm)
    sharp = (valid & (cosines < cos_sharp)).any(axis=1)
    if not sharp.any():
        return ids, pts, nrm
    out_ids: list[IntArray] = []
    out_pts: list[FloatArray] = []
    out_nrm: list[FloatArray] = []
    start = 0
    for c in np.flatnonzero(sharp):
        out_ids.append(ids[start:c])
        out_pts.append(pts[start:c])
        out_nrm.append(nrm[start:c])
        start = int(c) + 1
        around = rows[c][valid[c]]
        around = around[np.argsort(-area[around], kind="stable")]
        left = np.ones(len(around), dtype=bool)
        for j in range(len(around)):
            if not left[j]:
                continue
            f = int(around[j])
            group = left & (face_normals[around] @ face_normals[f] >= cos_sharp)
            left &= ~group
            out_ids.append(ids[c : c + 1])
            out_pts.append((0.5 * (pts[c] + centroids[f]))[None])
            out_nrm.append(face_normals[f][None])
    out_ids.append(ids[start:])
    out_pts.append(pts[start:])
    out_nrm.append(nrm[start:])
    return (
        np.concatenate(out_ids).astype(np.intp),
        np.vstack(out_pts),
        np.vstack(out_nrm),
    )
