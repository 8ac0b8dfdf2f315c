"""Contacts on a mesh: the :class:`Contact` a user gives, snapping it to the surface
(:func:`snap_contacts`: the closest surface point, the landing normal, the checks that the
contacts make a usable grasp) and the candidate locations of the n-th finger
(:func:`candidate_points`: mesh vertices or seeded surface samples, with those inside another
body of the mesh marked).

Positions are metres in the object frame; normals are unit and point outward.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh

from planner._types import BoolArray, FloatArray, IntArray, readonly
from planner.errors import InputError
from planner.geometry._meshcache import derived
from planner.geometry.bodies import buried, mesh_bodies
from planner.geometry.mesh import MeshInfo, as_mesh_info
from planner.validation import MAX_COORDINATE, as_rows, as_vector, positive_float

__all__ = [
    "DUPLICATE_FRACTION",
    "SNAP_FRACTION",
    "Contact",
    "FixedContact",
    "candidate_points",
    "snap_contacts",
]

#: snap tolerance as a fraction of the bounding-box diagonal
SNAP_FRACTION = 0.01
#: contacts closer than this fraction of the diagonal are the same contact
DUPLICATE_FRACTION = 1e-6
#: a barycentric coordinate within this of 0 puts a snapped point on an edge (of 1: a vertex)
_EDGE_BARY = 1e-6
_CORNER_BARY = 1.0 - _EDGE_BARY


@dataclass(frozen=True)
class Contact:
    """A fingertip contact as a user gives it.

    Attributes
    ----------
    position : (3,) float, metres, object frame
    normal : (3,) float or None
        Outward surface normal; None: the normal of the face the contact snaps to.
    """

    position: Any
    normal: Any = None


@dataclass(frozen=True)
class FixedContact:
    """A fixed contact after snapping.

    Attributes
    ----------
    position : (3,) float, metres
        The closest surface point to the given position.
    normal : (3,) float
        Unit outward normal: the given one (normalised) or the face normal.
    distance_moved : float, metres
        How far snapping moved it.
    face : int
        The face it landed on.
    normal_given : bool
    """

    position: FloatArray
    normal: FloatArray
    distance_moved: float
    face: int
    normal_given: bool

    def to_dict(self) -> dict[str, Any]:
        return {
            "position": self.position.tolist(),
            "normal": self.normal.tolist(),
            "distance_moved": float(self.distance_moved),
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], normal_given: bool = False) -> FixedContact:
        """The contact of its :meth:`to_dict` document. The document carries neither the face
        (``face`` is -1) nor whether the normal was given (``normal_given``, False unless
        told)."""
        return cls(
            position=readonly(np.reshape(doc["position"], 3)),
            normal=readonly(np.reshape(doc["normal"], 3)),
            distance_moved=float(doc["distance_moved"]),
            face=-1,
            normal_given=bool(normal_given),
        )


def _as_contacts(contacts: Any) -> tuple[FloatArray, list[FloatArray | None]]:
    """Positions (k, 3) and optional normals from Contacts, (k, 3) or (k, 6) arrays."""
    if isinstance(contacts, (list, tuple)) and contacts and isinstance(contacts[0], Contact):
        positions, normals = [], []
        for i, c in enumerate(contacts):
            if not isinstance(c, Contact):
                raise InputError(f"contacts[{i}]", f"expected a Contact; got {type(c).__name__}")
            positions.append(
                as_vector(c.position, f"contacts[{i}].position", max_abs=MAX_COORDINATE)
            )
            normals.append(
                None if c.normal is None else as_vector(c.normal, f"contacts[{i}].normal")
            )
        return np.array(positions).reshape(-1, 3), normals
    arr = np.asarray(contacts, dtype=object)
    if arr.ndim != 2 or arr.shape[1] not in (3, 6):
        raise InputError(
            "contacts",
            "expected a list of Contact or a (k, 3) / (k, 6) array of positions [and normals]; "
            f"got shape {arr.shape}",
        )
    rows = as_rows(np.asarray(contacts), "contacts", width=arr.shape[1], max_abs=MAX_COORDINATE)
    if rows.shape[1] == 3:
        return rows, [None] * len(rows)
    return rows[:, :3].copy(), [r for r in rows[:, 3:].copy()]


def _face_bounds(mesh: trimesh.Trimesh) -> tuple[FloatArray, FloatArray]:
    """(F, 3) centroids and (F,) circumradii about them (30 ms for 100,000 faces: per mesh)."""
    tri = np.asarray(mesh.triangles)
    centroid = tri.mean(axis=1)
    return centroid, np.linalg.norm(tri - centroid[:, None, :], axis=2).max(axis=1)


def _closest_points(
    mesh: trimesh.Trimesh, queries: FloatArray
) -> tuple[FloatArray, FloatArray, IntArray]:
    """Closest surface point, distance and face for each query point (brute force, pruned).

    A face can only beat the nearest vertex if its centroid is within (that distance + the
    face's circumradius about the centroid), so only those faces are measured exactly.
    """
    tri = np.asarray(mesh.triangles)
    centroid, radius = derived(mesh, "face_bounds", _face_bounds)
    verts = np.asarray(mesh.vertices)
    points = np.zeros_like(queries)
    dist = np.zeros(len(queries))
    faces = np.zeros(len(queries), dtype=np.intp)
    for i, q in enumerate(queries):
        bound = float(np.sqrt(((verts - q) ** 2).sum(axis=1).min()))
        near = np.flatnonzero(np.linalg.norm(centroid - q, axis=1) - radius <= bound * (1 + 1e-9))
        cp = trimesh.triangles.closest_point(tri[near], np.repeat(q[None], len(near), axis=0))
        d = np.linalg.norm(cp - q, axis=1)
        j = int(np.argmin(d))
        points[i], dist[i], faces[i] = cp[j], d[j], near[j]
    return points, dist, faces


def closest_points(
    mesh: trimesh.Trimesh, queries: FloatArray
) -> tuple[FloatArray, FloatArray, IntArray]:
    """Each query point's closest surface point (q, 3) metres, its distance (q,) metres and
    its face (q,) on ``mesh`` (the snap's search, brute force pruned by face bounds; trimesh's
    own needs rtree)."""
    return _closest_points(mesh, np.asarray(queries, dtype=float).reshape(-1, 3))


def _landing_normal(mesh: trimesh.Trimesh, face: int, point: FloatArray) -> FloatArray:
    """The outward normal where ``point`` lands on ``face``: the face normal inside the face;
    on an edge, the mean of the normals of the faces sharing it; on a vertex, trimesh's vertex
    normal. (Which of the faces around an edge or vertex wins the closest-point search is
    decided by rounding, so the face normal alone would make the answer depend on it.)"""
    corners = np.asarray(mesh.vertices)[mesh.faces[face]]
    bary = trimesh.triangles.points_to_barycentric(corners[None], point[None])[0]
    on = np.flatnonzero(bary > _CORNER_BARY)
    if len(on) == 1:
        normal = np.asarray(mesh.vertex_normals[mesh.faces[face][on[0]]], dtype=np.float64)
        if np.all(np.isfinite(normal)) and float(np.linalg.norm(normal)) > 0.5:
            return normal
        # trimesh gives a zero normal where its angle weights fail (slivers): the face's
        return np.asarray(mesh.face_normals[face], dtype=np.float64)
    small = np.flatnonzero(np.abs(bary) < _EDGE_BARY)
    if len(small) == 1:
        a, b = (int(v) for v in np.delete(mesh.faces[face], small[0]))
        faces = np.asarray(mesh.faces)
        sharing = np.flatnonzero(((faces == a).any(axis=1)) & ((faces == b).any(axis=1)))
        mean = np.asarray(mesh.face_normals)[sharing].sum(axis=0)
        length = float(np.linalg.norm(mean))
        if length > 1e-12:
            return mean / length
    return np.asarray(mesh.face_normals[face], dtype=np.float64)


def snap_contacts(
    mesh: MeshInfo | trimesh.Trimesh,
    contacts: Sequence[Contact] | Any,
    *,
    tolerance: float | None = None,
    min_contacts: int = 3,
) -> tuple[FixedContact, ...]:
    """Snap fixed contacts to the surface and check that they make a usable grasp.

    Parameters
    ----------
    mesh : MeshInfo or trimesh.Trimesh
        Metres, object frame.
    contacts : sequence of Contact, or (k, 3) / (k, 6) float
        Positions (metres), optionally with outward normals; k >= 3.
    tolerance : float, metres, optional
        Largest distance a contact may be moved; default 1% of the bounding-box diagonal.
    min_contacts : int
        Fewest contacts accepted (3 for the n-1 fixed fingers of :func:`plan`; 2 for a whole
        grasp, :func:`planner.evaluate_grasp`).

    Returns
    -------
    tuple of FixedContact

    Raises
    ------
    InputError
        ``contacts`` (fewer than 3, duplicated or all aligned), ``contacts[i]`` (farther than
        the tolerance from the surface, naming the distance), ``contacts[i].normal`` (zero or
        not finite) or ``snap_tolerance``.
    """
    info = as_mesh_info(mesh)
    tri = info.mesh
    positions, normals = _as_contacts(contacts)
    if len(positions) < min_contacts:
        raise InputError(
            "contacts", f"expected at least {min_contacts} contacts; got {len(positions)}"
        )
    diag = float(np.linalg.norm(info.extents))
    tol = SNAP_FRACTION * diag if tolerance is None else positive_float(tolerance, "snap_tolerance")
    snapped, dist, faces = _closest_points(tri, positions)
    out = []
    for i in range(len(positions)):
        if dist[i] > tol:
            raise InputError(
                f"contacts[{i}]",
                f"expected a point on the surface (within {tol:.4g} m); got one {dist[i]:.4g} m "
                f"from it (position {np.array2string(positions[i], precision=5)})",
            )
        given = normals[i]
        if given is None:
            normal = _landing_normal(tri, int(faces[i]), snapped[i])
        else:
            length = float(np.linalg.norm(given))
            if not length > 1e-12:
                raise InputError(
                    f"contacts[{i}].normal", f"expected a non-zero vector; got {given.tolist()}"
                )
            normal = given / length
        out.append(
            FixedContact(
                position=readonly(snapped[i]),
                normal=readonly(normal),
                distance_moved=float(dist[i]),
                face=int(faces[i]),
                normal_given=given is not None,
            )
        )
    pts = np.array([c.position for c in out])
    gap = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    np.fill_diagonal(gap, np.inf)
    first, second = (int(x) for x in np.unravel_index(int(np.argmin(gap)), gap.shape))
    if gap[first, second] <= DUPLICATE_FRACTION * diag:
        a, b = sorted((first, second))
        raise InputError(
            "contacts",
            f"expected distinct contacts; got contacts[{a}] and contacts[{b}] at the same point "
            f"({gap[a, b]:.3g} m apart after snapping)",
        )
    spread = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
    if len(pts) >= 3 and spread[1] <= DUPLICATE_FRACTION * diag:
        raise InputError(
            "contacts",
            "expected contacts that are not all aligned; got all of them on one line (their "
            "forces could not balance a torque about it)",
        )
    return tuple(out)


# ----------------------------------------------------------------------------------------------
# candidates of the n-th finger


def candidate_points(
    mesh: trimesh.Trimesh, source: str, samples: int, seed: int
) -> tuple[IntArray, FloatArray, FloatArray, BoolArray, int]:
    """ids, points, normals, and which candidates lie inside another body of the mesh (with
    the number left unchecked)."""
    index = mesh_bodies(mesh)
    if source == "vertices":
        pts = np.asarray(mesh.vertices, dtype=np.float64)
        nrm = np.asarray(mesh.vertex_normals, dtype=np.float64)
        inside, unchecked = derived(mesh, "buried_vertices", _buried_vertices)
        return np.arange(len(pts)), pts, nrm, inside, unchecked
    pts, face = trimesh.sample.sample_surface(mesh, samples, seed=seed)
    pts = np.asarray(pts, dtype=np.float64)
    nrm = np.asarray(mesh.face_normals, dtype=np.float64)[face]
    owner = index.bodies.labels[face]
    inside, unchecked = buried(index, np.asarray(mesh.triangles), pts, owner)
    return np.arange(len(pts)), pts, nrm, inside, unchecked


def _buried_vertices(mesh: trimesh.Trimesh) -> tuple[BoolArray, int]:
    index = mesh_bodies(mesh)
    return buried(index, np.asarray(mesh.triangles), np.asarray(mesh.vertices), index.vertex_body)
