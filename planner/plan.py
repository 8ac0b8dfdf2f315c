"""The planning pipeline: from a mesh and n-1 fingertips to ranked, collision-free n-th fingers.

Stages (each timed in :attr:`PlanResult.timings_ms`):

1. ``snap``: every fixed contact moves to the closest point of the surface (an error when it is
   farther than the snap tolerance); without a given normal it takes the normal of the face it
   lands on.
2. ``candidates``: the mesh's vertices (the paper's choice, with trimesh's vertex normals) or a
   seeded area-weighted sample of the surface (with face normals); candidates closer to a fixed
   contact than two fingertip radii are excluded (fingers cannot overlap).
3. ``force_closure``: :func:`planner.nth_finger` (exact by default), with certificates.
4. ``collisions``: the finger model against the object, the fixed fingers and the obstacles,
   for the force-closure candidates only (:func:`planner.collision.check_fingers`).
5. ``ranking``: the Ferrari-Canny L1 epsilon of "fixed contacts + candidate" (default) or the
   exact-test margin. The epsilon needs one 6D hull per candidate, so it is computed
   branch-and-bound: every candidate's epsilon is bounded above by ``min_u max(h_W(u), h_c(u))``
   over a set of unit directions ``u`` (``h`` the support functions of the fixed and the
   candidate's wrenches: a ball of radius eps inside the hull has ``h(u) >= eps`` for every
   unit ``u``); hulls are computed in decreasing order of the bound, each adding its nearest
   facet's normal to the directions, until the k-th best epsilon found is at least every
   remaining bound. The top k are then exactly the top k by epsilon.
6. ``details`` for the ranked grasps: ``min_friction`` (:func:`planner.exact.min_friction`) and
   ``robustness`` (distance to the nearest tested candidate that is not force closure).

Ties break by candidate index, on values rounded to 12 significant digits, so the same request
gives the same answer.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError, cKDTree
from threadpoolctl import threadpool_limits

from planner._meshcache import derived
from planner._types import BoolArray, FloatArray, IntArray
from planner.bodies import buried, mesh_bodies
from planner.certificate import Certificate
from planner.collision import Box, FingerModel, Plane, _obstacle_distances, check_fingers
from planner.config import DEFAULT_TOLERANCES, Tolerances
from planner.errors import DegenerateContactsError, InputError
from planner.exact import min_friction as _min_friction
from planner.mesh import MeshInfo, mesh_from_arrays
from planner.nth_finger import nth_finger
from planner.quality import grasp_epsilons
from planner.validation import (
    MAX_COORDINATE,
    as_rows,
    as_vector,
    choice,
    int_at_least,
    positive_float,
)
from planner.wrenches import primitive_wrenches

__all__ = ["Contact", "FixedContact", "Grasp", "PlanResult", "plan", "snap_contacts"]

#: snap tolerance as a fraction of the bounding-box diagonal
SNAP_FRACTION = 0.01
#: contacts closer than this fraction of the diagonal are the same contact
DUPLICATE_FRACTION = 1e-6
#: a barycentric coordinate within this of 0 puts a snapped point on an edge (of 1: a vertex)
_EDGE_BARY = 1e-6
_CORNER_BARY = 1.0 - _EDGE_BARY
#: random unit directions seeding the epsilon upper bounds
_BOUND_DIRECTIONS = 256
#: facet normals (nearest the origin) each computed hull adds to the bound directions
_LEARNED_FACETS = 8
#: candidates (highest bounds first) that receive transplanted facets after each batch
_TRANSPLANT_ROWS = 24
#: significant digits kept for ranking (ties then break by candidate index)
_RANK_DIGITS = 12

Progress = Callable[[str, float], None]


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


@dataclass(frozen=True)
class Grasp:
    """One ranked location of the n-th finger.

    Attributes
    ----------
    rank : int
        1 is best.
    candidate : int
        The candidate's index: the vertex index for ``candidates="vertices"``, the sample index
        for ``"surface"``.
    position : (3,) float, metres
    normal : (3,) float, outward unit normal
    epsilon : float
        Ferrari-Canny L1 epsilon of the whole grasp (normalised wrench units; ``nan`` when qhull
        failed on it).
    margin : float
        The force-closure margin of :class:`planner.NthFingerResult`.
    min_friction : float
        The smallest friction coefficient of this finger (the fixed contacts keeping the
        request's) at which it still completes force closure; 0 when a frictionless push does.
    robustness : float, metres
        Distance to the nearest tested candidate that does not complete force closure: how far
        the finger can be misplaced and stay force closure, at the candidates' resolution
        (``inf`` when every tested candidate is force closure).
    certificate : Certificate or None
        A basis with ``B^-1 g < 0`` (see :func:`planner.verify_certificate`).
    collision_free : bool or None
        None when no finger model was given (no collision check).
    clearance : float or None, metres
        Smallest distance to a fixed finger or an obstacle (``inf`` when there are none).
    """

    rank: int
    candidate: int
    position: FloatArray
    normal: FloatArray
    epsilon: float
    margin: float
    min_friction: float
    robustness: float
    certificate: Certificate | None
    collision_free: bool | None
    clearance: float | None

    def to_dict(self) -> dict[str, Any]:
        cert = None if self.certificate is None else self.certificate.to_dict()
        return {
            "rank": self.rank,
            "candidate": self.candidate,
            "position": self.position.tolist(),
            "normal": self.normal.tolist(),
            "epsilon": _finite_or_none(self.epsilon),
            "margin": float(self.margin),
            "min_friction": float(self.min_friction),
            "robustness": _finite_or_none(self.robustness),
            "certificate": cert,
            "collision_free": self.collision_free,
            "clearance": None if self.clearance is None else _finite_or_none(self.clearance),
        }


@dataclass(frozen=True, eq=False)
class PlanResult:
    """Everything :func:`plan` found.

    Attributes
    ----------
    fixed_contacts : tuple of FixedContact
    fixed_force_closure : bool
        The fixed contacts alone are already force closure.
    candidates_tested : int
        Candidates given to the force-closure test (after the exclusion near fixed contacts).
    feasible_count : int
        Tested candidates that complete force closure.
    collision_free_count : int or None
        Feasible candidates that are also collision-free (None without a finger model).
    feasible : (f,) int
        Candidate indices (see :attr:`Grasp.candidate`) of the feasible candidates, ascending.
    grasps : tuple of Grasp
        The top ``top_k`` feasible (and collision-free) candidates, best first.
    center_of_mass : (3,) float, metres
    torque_scale : float, metres
    friction, cone_edges, method, rank_by, candidate_source
        The request's settings.
    candidate_ids : (C,) int
        Index of every candidate generated (vertex or sample index).
    candidate_points, candidate_normals : (C, 3) float
    tested : (C,) bool
        Not excluded near a fixed contact.
    feasible_mask : (C,) bool
    margin : (C,) float
    collision_free : (C,) bool
        True where collision-free or not checked (checked only for feasible candidates).
    timings_ms : mapping str -> float
    warnings : tuple of str
    """

    fixed_contacts: tuple[FixedContact, ...]
    fixed_force_closure: bool
    candidates_tested: int
    feasible_count: int
    collision_free_count: int | None
    feasible: IntArray
    grasps: tuple[Grasp, ...]
    center_of_mass: FloatArray
    torque_scale: float
    friction: float
    cone_edges: int
    method: str
    rank_by: str
    candidate_source: str
    candidate_ids: IntArray
    candidate_points: FloatArray
    candidate_normals: FloatArray
    tested: BoolArray
    feasible_mask: BoolArray
    margin: FloatArray
    collision_free: BoolArray
    timings_ms: MappingProxyType[str, float] = field(default_factory=lambda: MappingProxyType({}))
    warnings: tuple[str, ...] = ()

    def to_dict(self, include_feasible: bool = False) -> dict[str, Any]:
        """The JSON document the CLI prints and the REST API returns (one schema)."""
        return {
            "frame_id": "object",
            "units": "m",
            "fingers": len(self.fixed_contacts) + 1,
            "center_of_mass": self.center_of_mass.tolist(),
            "torque_scale": float(self.torque_scale),
            "fixed_contacts": [c.to_dict() for c in self.fixed_contacts],
            "fixed_force_closure": bool(self.fixed_force_closure),
            "candidates_tested": int(self.candidates_tested),
            "feasible_count": int(self.feasible_count),
            "collision_free_count": self.collision_free_count,
            "feasible": self.feasible.tolist() if include_feasible else None,
            "grasps": [g.to_dict() for g in self.grasps],
            "timings_ms": {k: round(float(v), 3) for k, v in self.timings_ms.items()},
            "warnings": list(self.warnings),
        }


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


# ----------------------------------------------------------------------------------------------
# snapping


def _as_mesh(mesh: Any) -> MeshInfo:
    if isinstance(mesh, MeshInfo):
        return mesh
    if isinstance(mesh, trimesh.Trimesh):
        return mesh_from_arrays(np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int64))
    raise InputError("mesh", f"expected a MeshInfo or a trimesh.Trimesh; got {type(mesh).__name__}")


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
        grasp, :func:`planner.grasp.evaluate_grasp`).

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
    info = _as_mesh(mesh)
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
                position=_frozen(snapped[i]),
                normal=_frozen(normal),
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


def _frozen(arr: FloatArray) -> FloatArray:
    out = np.array(arr, dtype=np.float64)
    out.setflags(write=False)
    return out


# ----------------------------------------------------------------------------------------------
# candidates


def _candidates(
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


# ----------------------------------------------------------------------------------------------
# ranking


def _rank_key(values: FloatArray) -> FloatArray:
    """Values rounded to ``_RANK_DIGITS`` significant digits (nan -> -inf: ranked last)."""
    v = np.where(np.isfinite(values), values, -np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        mag = np.where(np.isfinite(v) & (v != 0), np.floor(np.log10(np.abs(v))), 0.0)
    scale = 10.0 ** (_RANK_DIGITS - 1 - mag)
    return np.where(np.isfinite(v), np.round(v * scale) / scale, v)


def _order(values: FloatArray, ids: IntArray) -> IntArray:
    """Positions sorted by value descending, ties by id ascending."""
    return np.lexsort((ids, -_rank_key(values)))


def _hull_normals(points: FloatArray) -> FloatArray:
    """(F, 6) float: facet normals of the hull of ``points`` (none when qhull fails)."""
    try:
        return np.asarray(ConvexHull(points, qhull_options="QJ").equations[:, :-1])
    except (QhullError, ValueError):
        return np.zeros((0, points.shape[1]))


def _transplanted_bounds(
    fixed: FloatArray, cand: FloatArray, rows: IntArray, facets: IntArray, n_fixed: int
) -> FloatArray:
    """Epsilon bounds for candidates ``rows`` from other candidates' nearest facets.

    A facet of another candidate's hull with vertices among the fixed wrenches and that
    candidate's wrenches ``j`` becomes, for candidate ``c``, the hyperplane through the same
    fixed wrenches and ``c``'s wrenches ``j``: for neighbouring candidates it is nearly the facet
    that limits ``c``, so its support value ``max(h_W(u), h_c(u))`` is a tight upper bound.
    """
    f = facets.reshape(-1, 6)
    f = f[(f >= 0).all(axis=1) & (f >= n_fixed).any(axis=1)]  # facets that involve the candidate
    if len(f) == 0 or len(rows) == 0:
        return np.full(len(rows), np.inf)
    f = np.unique(f, axis=0)
    out = np.full(len(rows), np.inf)
    chunk = max(1, 20_000 // len(f))
    safe = np.where(f < n_fixed, f, 0)
    fixed_part = fixed[safe]  # (F, 6, 6)
    for start in range(0, len(rows), chunk):
        part = rows[start : start + chunk]
        own = cand[part][:, np.where(f >= n_fixed, f - n_fixed, 0)]  # (r, F, 6, 6)
        pts = np.where((f >= n_fixed)[None, :, :, None], own, fixed_part[None])
        # Any unit direction gives a valid bound, so the hyperplane need not be exact: a tiny
        # ridge keeps the systems of coplanar points (4 edges of one cone) from being singular.
        ridge = 1e-12 * float(np.abs(pts).max()) * np.eye(6)
        with np.errstate(all="ignore"):
            normal = np.linalg.solve(pts + ridge, np.ones((*pts.shape[:3], 1)))[..., 0]
        length = np.linalg.norm(normal, axis=2, keepdims=True)
        ok = np.isfinite(length[..., 0]) & (length[..., 0] > 0)
        u = np.where(ok[..., None], normal / np.where(ok[..., None], length, 1.0), 0.0)
        hf = np.einsum("rfd,nd->rfn", u, fixed).max(axis=2)
        hc = np.einsum("rfd,rjd->rfj", u, cand[part]).max(axis=2)
        value = np.where(ok, np.maximum(hf, hc), np.inf)
        out[start : start + len(part)] = value.min(axis=1)
    return out


_EXECUTORS: dict[int, ThreadPoolExecutor] = {}
_EXECUTORS_LOCK = threading.Lock()


def _executor(threads: int) -> ThreadPoolExecutor:
    """A process-wide pool of ``threads`` workers for the epsilon hulls (warm threads: a fresh
    pool per request costs about as much as a hull)."""
    with _EXECUTORS_LOCK:
        pool = _EXECUTORS.get(threads)
        if pool is None:
            pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="epsilon")
            _EXECUTORS[threads] = pool
        return pool


def _top_by_epsilon(
    fixed: FloatArray,
    extra: FloatArray,
    cand: FloatArray,
    ids: IntArray,
    k: int,
    rng: np.random.Generator,
    threads: int,
) -> tuple[IntArray, FloatArray, int]:
    """Exact top-k of ``cand`` by epsilon, branch-and-bound (see the module docstring).

    Returns the chosen positions (best first), their epsilons, and the number of hulls computed.
    """
    n = len(cand)
    random_dirs = rng.standard_normal((_BOUND_DIRECTIONS, 6))
    dirs = np.vstack([_hull_normals(fixed), extra, random_dirs])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    fixed32 = fixed.astype(np.float32)
    cand32 = cand.astype(np.float32)
    # float32 products: pad the bound by far more than their rounding (wrenches are O(1))
    slack = 1e-5 * max(1.0, float(np.abs(cand).max()), float(np.abs(fixed).max()))

    def bounds(u: FloatArray, rows: IntArray) -> FloatArray:
        u32 = u.astype(np.float32).T
        hf = (fixed32 @ u32).max(axis=0)  # (D,)
        hc = (cand32[rows] @ u32).max(axis=1)  # (r, D)
        return np.maximum(hc, hf[None, :]).min(axis=1).astype(np.float64) + slack

    ub = bounds(dirs, np.arange(n))
    eps = np.full(n, np.nan)
    done = np.zeros(n, dtype=bool)
    batch = 2 * threads
    n_fixed = len(fixed)
    executor = _executor(threads)
    while True:
        todo = np.flatnonzero(~done)
        if len(todo) == 0:
            break
        kth = -np.inf
        if done.sum() >= k:
            best = np.sort(np.where(np.isfinite(eps[done]), eps[done], -np.inf))[::-1]
            kth = best[k - 1]
            if kth >= ub[todo].max():
                break
        pick = todo[_order(ub[todo], ids[todo])[:batch]]
        values, normals, facets = grasp_epsilons(
            fixed, cand[pick], threads, _LEARNED_FACETS, executor=executor
        )
        eps[pick] = values
        done[pick] = True
        rest = np.flatnonzero(~done & (ub > kth))
        if len(rest) == 0:
            continue
        normals = normals.reshape(-1, 6)
        new = normals[np.linalg.norm(normals, axis=1) > 0]
        ub[rest] = np.minimum(ub[rest], bounds(new, rest))
        # transplanting facets costs a 6 x 6 solve per (candidate, facet): only for the
        # candidates next in line
        nxt = rest[_order(ub[rest], ids[rest])[:_TRANSPLANT_ROWS]]
        ub[nxt] = np.minimum(ub[nxt], _transplanted_bounds(fixed, cand, nxt, facets, n_fixed))
    chosen = np.flatnonzero(done)
    chosen = chosen[_order(eps[chosen], ids[chosen])][:k]
    return chosen, eps[chosen], int(done.sum())


# ----------------------------------------------------------------------------------------------
# the pipeline


def plan(
    mesh: MeshInfo | trimesh.Trimesh,
    contacts: Sequence[Contact] | Any,
    *,
    friction: float = 0.5,
    cone_edges: int = 8,
    method: Literal["exact", "sufficient"] = "exact",
    bases: int = 100,
    selection: Literal["lp_margin", "random"] = "lp_margin",
    candidates: Literal["vertices", "surface"] = "vertices",
    samples: int = 2000,
    seed: int = 0,
    finger: FingerModel | None = None,
    obstacles: Sequence[Plane | Box] = (),
    top_k: int = 20,
    rank_by: Literal["epsilon", "margin"] = "epsilon",
    snap_tolerance: float | None = None,
    threads: int | None = None,
    progress: Progress | None = None,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> PlanResult:
    """Where can the n-th finger go? Ranked, collision-checked locations (see the module doc).

    Parameters
    ----------
    mesh : MeshInfo or trimesh.Trimesh
        The object, metres (a Trimesh is cleaned with :func:`planner.mesh.mesh_from_arrays`).
    contacts : sequence of Contact, or (k, 3) / (k, 6) float
        The n-1 fixed fingertips (k >= 3), metres, object frame, optionally with normals.
    friction : float
        Coulomb coefficient, 0 < mu <= 100.
    cone_edges : int
        Edges of each linearised friction cone, 3..64.
    method : "exact" or "sufficient"
    bases, selection
        Bases of the sufficient method.
    candidates : "vertices" or "surface"
    samples : int
        Number of surface samples (``candidates="surface"``), 1..1,000,000.
    seed : int
        Seeds the surface samples, the bases and the bound directions.
    finger : FingerModel, optional
        Finger geometry; None: no collision check (and only exact duplicates of a fixed contact
        are excluded from the candidates).
    obstacles : sequence of Plane or Box
        A table, walls, bins. Without ``finger`` the candidate contact points themselves must
        lie outside them.
    top_k : int
        Number of grasps returned, 1..10,000.
    rank_by : "epsilon" or "margin"
    snap_tolerance : float, metres, optional
        Default 1% of the bounding-box diagonal.
    threads : int, optional
        Threads for the epsilon hulls; default ``min(4, os.cpu_count())``.
    progress : callable (stage: str, elapsed_ms: float) -> None, optional
        Called after each stage.

    Returns
    -------
    PlanResult

    Raises
    ------
    InputError
        A malformed argument, naming it (``contacts[i]`` for a contact off the surface).
    DegenerateContactsError
        The fixed contacts' wrenches have rank < 6 (field ``contacts``).
    """
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    last = [t0]

    def stage(name: str) -> None:
        now = time.perf_counter()
        times[name] = (now - last[0]) * 1e3
        last[0] = now
        if progress is not None:
            progress(name, times[name])

    info = _as_mesh(mesh)
    tri = info.mesh
    stage("mesh")
    source = choice(candidates, "candidates", ("vertices", "surface"))
    n_samples = int_at_least(samples, "samples", 1, 1_000_000)
    k = int_at_least(top_k, "top_k", 1, 10_000)
    rank_by = choice(rank_by, "rank_by", ("epsilon", "margin"))  # type: ignore[assignment]
    seed = int_at_least(seed, "seed", 0)
    n_threads = (
        min(4, os.cpu_count() or 1) if threads is None else int_at_least(threads, "threads", 1, 64)
    )
    if finger is not None and not isinstance(finger, FingerModel):
        raise InputError("finger", f"expected a FingerModel or None; got {type(finger).__name__}")
    obs = tuple(obstacles)
    for i, o in enumerate(obs):
        if not isinstance(o, (Plane, Box)):
            raise InputError(
                f"obstacles[{i}]", f"expected a Plane or a Box; got {type(o).__name__}"
            )
    warnings = list(info.warnings)

    fixed = snap_contacts(info, contacts, tolerance=snap_tolerance)
    fp = np.array([c.position for c in fixed])
    fn = np.array([c.normal for c in fixed])
    for i, c in enumerate(fixed):
        if c.normal_given and float(c.normal @ tri.face_normals[c.face]) < 0.0:
            warnings.append(
                f"contacts[{i}].normal points into the object (against the face normal); "
                "normals must point outward"
            )
    stage("snap")

    ids, pts, nrm, inside, unchecked = _candidates(tri, source, n_samples, seed)
    diag = float(np.linalg.norm(info.extents))
    keep_out = 2.0 * finger.radius if finger is not None else DUPLICATE_FRACTION * diag
    near = cKDTree(fp).query(pts, k=1)[0] if len(pts) else np.zeros(0)
    tested = near >= keep_out
    n_excluded = int((~tested).sum())
    if n_excluded and finger is not None:
        warnings.append(
            f"excluded {n_excluded} candidates closer than 2 finger radii ({keep_out:.4g} m) to a "
            "fixed contact"
        )
    # trimesh's normals are unit or zero (a vertex whose faces cancel, or sliver faces whose
    # angle weights fail): a candidate without a direction cannot be tested
    undefined = ~(np.linalg.norm(nrm, axis=1) > 0.5) if len(nrm) else np.zeros(0, dtype=bool)
    if np.any(undefined & tested):
        warnings.append(
            f"excluded {int(np.count_nonzero(undefined & tested))} candidates whose surface "
            "normal is undefined (opposite or degenerate faces meet there)"
        )
        tested &= ~undefined
    # where bodies overlap, part of the merged surface is inside the object: no finger gets there
    if np.any(inside & tested):
        warnings.append(
            f"excluded {int(np.count_nonzero(inside & tested))} candidates inside another body "
            "of the mesh (where its bodies overlap or touch)"
        )
        tested &= ~inside
    if unchecked:
        warnings.append(
            f"{unchecked} candidates near overlapping bodies were not checked for lying inside "
            "one (over the work budget)"
        )
    t_idx = np.flatnonzero(tested)
    stage("candidates")

    try:
        fc = nth_finger(
            fp,
            fn,
            pts[t_idx],
            nrm[t_idx],
            friction=friction,
            cone_edges=cone_edges,
            center=info.center_of_mass,
            torque_scale=info.torque_scale,
            method=method,
            bases=bases,
            selection=selection,
            seed=seed,
            tol=tol,
        )
    except DegenerateContactsError as exc:
        raise DegenerateContactsError("contacts", exc.message, exc.rank) from exc
    feasible_mask = np.zeros(len(pts), dtype=bool)
    feasible_mask[t_idx] = fc.feasible
    margin = np.zeros(len(pts))
    margin[t_idx] = fc.margin
    if fc.fixed_force_closure:
        warnings.append(
            "the fixed contacts are already force closure: every candidate completes it"
        )
    if fc.uncertified:
        warnings.append(f"{fc.uncertified} feasible candidates have no certificate basis")
    stage("force_closure")

    feas = np.flatnonzero(feasible_mask)
    collision_free = np.ones(len(pts), dtype=bool)
    clearance = np.full(len(pts), np.inf)
    checked = finger is not None or bool(obs)
    if finger is not None and len(feas):
        report = check_fingers(tri, fp, fn, pts[feas], nrm[feas], finger, obs)
        collision_free[feas] = report.collision_free
        clearance[feas] = report.clearance
        warnings.extend(report.warnings)
    elif obs and len(feas):
        d = _obstacle_distances(pts[feas], pts[feas], 0.0, obs)
        nearest = np.min(d, axis=1, initial=np.inf)
        collision_free[feas] = nearest >= 0.0
        clearance[feas] = nearest
    stage("collisions")

    pool = feas[collision_free[feas]]
    if len(feas) == 0:
        warnings.append("no candidate completes force closure with the fixed contacts")
    elif len(pool) == 0:
        warnings.append("every force-closure candidate collides")
    rng = np.random.default_rng(seed)
    fixed_w = primitive_wrenches(fp, fn, fc.friction, fc.cone_edges, fc.center, fc.torque_scale)
    fixed_w = fixed_w.reshape(-1, 6)
    if len(pool):
        cand_w = primitive_wrenches(
            pts[pool], nrm[pool], fc.friction, fc.cone_edges, fc.center, fc.torque_scale
        )
        cone_facets = fc.fixed_cone.facets if fc.fixed_cone is not None else np.zeros((0, 6))
        # OpenBLAS worker threads spin for a while after each product and would compete with
        # the qhull threads for the cores: keep BLAS single-threaded while ranking.
        with threadpool_limits(limits=1, user_api="blas"):
            if rank_by == "epsilon":
                chosen, eps, n_hulls = _top_by_epsilon(
                    fixed_w, cone_facets, cand_w, ids[pool], k, rng, n_threads
                )
            else:
                chosen = _order(margin[pool], ids[pool])[:k]
                eps, _, _ = grasp_epsilons(
                    fixed_w, cand_w[chosen], n_threads, executor=_executor(n_threads)
                )
                n_hulls = len(chosen)
        top = pool[chosen]
    else:
        top, eps, n_hulls = np.zeros(0, dtype=np.intp), np.zeros(0), 0
    stage("ranking")

    # position of each top candidate among the tested ones (the engine's arrays)
    where = np.searchsorted(t_idx, top)
    if fc.fixed_cone is not None and len(top):
        mf = _min_friction(
            fc.fixed_cone,
            pts[top],
            nrm[top],
            fc.friction,
            fc.cone_edges,
            fc.center,
            fc.torque_scale,
            tol,
        )
    else:
        mf = np.zeros(len(top))
    bad = t_idx[~fc.feasible]
    if len(bad) and len(top):
        robust = cKDTree(pts[bad]).query(pts[top], k=1)[0]
    else:
        robust = np.full(len(top), np.inf)
    grasps = []
    for r, (i, w) in enumerate(zip(top, where, strict=True)):
        grasps.append(
            Grasp(
                rank=r + 1,
                candidate=int(ids[i]),
                position=_frozen(pts[i]),
                normal=_frozen(nrm[i]),
                epsilon=max(float(eps[r]), 0.0) if math.isfinite(eps[r]) else math.nan,
                margin=float(margin[i]),
                min_friction=float(mf[r]),
                robustness=float(robust[r]),
                certificate=fc.certificate(int(w)),
                collision_free=bool(collision_free[i]) if checked else None,
                clearance=float(clearance[i]) if checked else None,
            )
        )
    if any(not math.isfinite(g.epsilon) for g in grasps):
        warnings.append("qhull failed on the hull of some ranked grasps: their epsilon is null")
    stage("details")
    times["epsilon_hulls"] = float(n_hulls)
    times["total"] = (time.perf_counter() - t0) * 1e3

    return PlanResult(
        fixed_contacts=fixed,
        fixed_force_closure=fc.fixed_force_closure,
        candidates_tested=len(t_idx),
        feasible_count=len(feas),
        collision_free_count=len(pool) if checked else None,
        feasible=ids[feas],
        grasps=tuple(grasps),
        center_of_mass=_frozen(info.center_of_mass),
        torque_scale=float(info.torque_scale),
        friction=fc.friction,
        cone_edges=fc.cone_edges,
        method=fc.method,
        rank_by=rank_by,
        candidate_source=source,
        candidate_ids=ids,
        candidate_points=pts,
        candidate_normals=nrm,
        tested=tested,
        feasible_mask=feasible_mask,
        margin=margin,
        collision_free=collision_free,
        timings_ms=MappingProxyType(times),
        warnings=tuple(warnings),
    )
