"""Finger collision checks: candidate fingers against the object, the fixed fingers and obstacles.

The finger model
----------------
A finger touching the surface at contact ``p`` with outward unit normal ``n`` is a fingertip
sphere of radius ``r`` centred at ``c0 = p + r n`` plus a link capsule of radius ``r`` whose axis
runs from ``c0`` to ``c1 = c0 + L a`` along the approach direction ``a`` (the outward normal by
default). The capsule's end cap at ``c0`` *is* the fingertip sphere, so the whole finger is the
capsule ``{x : dist(x, [c0, c1]) <= r}``, and every distance below is a distance between segments
(or a segment and an obstacle) minus the radii. Units are metres in the object frame.

Against the object
------------------
The finger touches the object at ``p`` by design, so a plain intersection test would always
report a collision. Instead the finger is *lifted* along the contact normal by
``delta = touch_tolerance * r`` (``FingerModel.touch_tolerance``, default 5 %) and the lifted
capsule is tested for intersection with the mesh surface (python-fcl, a BVH of the mesh against
an ``fcl.Capsule``). Consequences:

* a finger on a flat face, or on a convex part of the surface, is free: the lifted capsule is
  ``delta`` away from the surface (the tolerance also absorbs normals tilted by up to
  ``acos(1 / (1 + touch_tolerance))`` from the true face normal, 17.8 degrees at 5 %);
* a finger in a concave corner (a wall closer than ``r`` to the fingertip's centre), a link that
  passes through another part of the object (a thin wall, an overhang) or a concave curvature
  tighter than the fingertip collide: lifting by ``delta`` along ``n`` moves the finger away only
  from what lies just beneath the contact, never from what lies beside it or above it;
* what is forgiven is only geometry within ``delta`` beneath the fingertip, along ``n``.

The test is against the mesh *surface*: with outward normals the lifted finger starts outside
the object, so it can only be inside by crossing the surface, which is detected. Inward normals
are a caller error and are not detected when the whole finger ends up inside the object.

Against fixed fingers and obstacles
-----------------------------------
Exact signed distances, computed analytically and vectorised over candidates: capsule to
capsule (segment to segment distance minus ``2 r``), capsule to a :class:`Plane` (the half-space
below the plane is solid; python-fcl 0.7's ``distance`` crashes on ``Plane`` and ``Halfspace``,
so they are not used), capsule to a :class:`Box` (the minimum over the axis of the box's signed
distance function, a convex function minimised by golden-section search, minus ``r``). A
negative distance is an overlap. A candidate passes when each distance is at least
``FingerModel.clearance``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import fcl
import numpy as np
import numpy.typing as npt
import trimesh

from planner._types import BoolArray, FloatArray, IntArray, readonly
from planner.errors import InputError
from planner.geometry._meshcache import derived
from planner.geometry.mesh import MeshInfo
from planner.validation import MAX_COORDINATE, as_rows, as_vector, positive_float, unit_normals

logger = logging.getLogger(__name__)

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
_GOLDEN_STEPS = 64  # interval 0.618**64 ~ 4e-14 of the axis length


def _non_negative(value: Any, field: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(field, f"expected a number >= 0; got {value!r}") from exc
    if not math.isfinite(out) or out < 0.0:
        raise InputError(field, f"expected a finite number >= 0; got {value!r}")
    return out


@dataclass(frozen=True)
class FingerModel:
    """Geometry of one finger (all fingers of a hand share it).

    Attributes
    ----------
    radius : float, metres
        r > 0: radius of the fingertip sphere and of the link capsule.
    length : float, metres
        L >= 0: length of the link's axis, from the fingertip centre along the approach
        direction (0: a bare sphere; default 0.03, a fingertip's link).
    clearance : float, metres
        Required minimum distance (>= 0) between fingers, and between a finger and an obstacle.
    touch_tolerance : float
        Fraction of ``radius`` in ``[0, 1)`` by which the finger is lifted along the contact
        normal for the test against the object (see the module docstring).
    """

    radius: float
    length: float = 0.03
    clearance: float = 0.0
    touch_tolerance: float = 0.05

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", positive_float(self.radius, "finger.radius"))
        object.__setattr__(self, "length", _non_negative(self.length, "finger.length"))
        object.__setattr__(self, "clearance", _non_negative(self.clearance, "finger.clearance"))
        tol = _non_negative(self.touch_tolerance, "finger.touch_tolerance")
        if tol >= 1.0:
            raise InputError(
                "finger.touch_tolerance", f"expected a fraction in [0, 1); got {tol!r}"
            )
        object.__setattr__(self, "touch_tolerance", tol)


@dataclass(frozen=True, eq=False, init=False)
class Plane:
    """A table: the half-space below the plane (opposite its normal) is solid.

    Parameters and attributes
    -------------------------
    point : (3,) float, metres
        A point of the plane, object frame.
    normal : (3,) float
        Normal pointing to the free side; stored normalised (unit length).
    """

    point: FloatArray
    normal: FloatArray

    def __init__(self, point: npt.ArrayLike, normal: npt.ArrayLike) -> None:
        p = as_vector(point, "plane.point", max_abs=MAX_COORDINATE)
        n = as_vector(normal, "plane.normal")
        length = float(np.linalg.norm(n))
        if length <= 1e-12:
            raise InputError("plane.normal", f"expected a non-zero vector; got {n.tolist()}")
        object.__setattr__(self, "point", readonly(p))
        object.__setattr__(self, "normal", readonly(n / length))


@dataclass(frozen=True, eq=False, init=False)
class Box:
    """A solid box, axis-aligned in the object frame.

    Parameters and attributes
    -------------------------
    center : (3,) float, metres
        Centre of the box.
    extents : (3,) float, metres
        Full side lengths along x, y, z, each > 0.
    """

    center: FloatArray
    extents: FloatArray

    def __init__(self, center: npt.ArrayLike, extents: npt.ArrayLike) -> None:
        c = as_vector(center, "box.center", max_abs=MAX_COORDINATE)
        e = as_vector(extents, "box.extents", max_abs=MAX_COORDINATE)
        if not np.all(e > 0.0):
            raise InputError("box.extents", f"expected side lengths > 0; got {e.tolist()}")
        object.__setattr__(self, "center", readonly(c))
        object.__setattr__(self, "extents", readonly(e))


@dataclass(frozen=True, eq=False)
class CollisionReport:
    """Result of :func:`check_fingers` for V candidates, k fixed fingers and m obstacles.

    Attributes
    ----------
    collision_free : (V,) bool
        ``object_ok & fingers_ok & obstacles_ok``.
    clearance : (V,) float, metres
        Smallest signed distance from the candidate finger to a fixed finger or an obstacle
        (``inf`` when there are none); negative is an overlap. The object is not included (the
        finger touches it by design; see ``object_ok``).
    object_ok : (V,) bool
        The finger does not penetrate the object except at its contact.
    fingers_ok : (V,) bool
        Distance to every fixed finger >= ``finger.clearance``.
    obstacles_ok : (V,) bool
        Distance to every obstacle >= ``finger.clearance``.
    fixed_ok : (k,) bool
        The fixed finger is clear of the object (except at its contact), of the obstacles and
        of the other fixed fingers.
    finger_distances : (V, k) float, metres
        Signed distance from each candidate finger to each fixed finger.
    obstacle_distances : (V, m) float, metres
        Signed distance from each candidate finger to each obstacle.
    fixed_clearance : (k,) float, metres
        Smallest signed distance from each fixed finger to an obstacle or another fixed finger
        (``inf`` when there are none).
    warnings : tuple of str
        One line per fixed finger that is not clear, saying why.
    """

    collision_free: BoolArray
    clearance: FloatArray
    object_ok: BoolArray
    fingers_ok: BoolArray
    obstacles_ok: BoolArray
    fixed_ok: BoolArray
    finger_distances: FloatArray
    obstacle_distances: FloatArray
    fixed_clearance: FloatArray
    warnings: tuple[str, ...]


def check_fingers(
    mesh: trimesh.Trimesh | MeshInfo,
    fixed_points: Any,
    fixed_normals: Any,
    candidate_points: Any,
    candidate_normals: Any,
    finger: FingerModel,
    obstacles: Sequence[Plane | Box] = (),
    *,
    fixed_approach: Any = None,
    candidate_approach: Any = None,
) -> CollisionReport:
    """Check candidate fingers for collisions with the object, the fixed fingers and obstacles.

    See the module docstring for the finger model and how each test works.

    Parameters
    ----------
    mesh : trimesh.Trimesh or MeshInfo
        The object, metres, object frame.
    fixed_points : (k, 3) float, metres
        Contacts of the fixed fingers (k may be 0).
    fixed_normals : (k, 3) float
        Outward normals at the fixed contacts (normalised here).
    candidate_points : (V, 3) float, metres
        Candidate contacts of the new finger.
    candidate_normals : (V, 3) float
        Outward normals at the candidates (normalised here).
    finger : FingerModel
        Radius, link length, required clearance, touch tolerance.
    obstacles : sequence of Plane or Box
        Solid obstacles (a table, a wall, a bin).
    fixed_approach : (k, 3) float or None
        Approach (link) direction of each fixed finger; default the normals.
    candidate_approach : (V, 3) float or None
        Approach (link) direction of each candidate; default the normals.

    Returns
    -------
    CollisionReport

    Raises
    ------
    InputError
        ``mesh``, ``fixed_points``, ``fixed_normals``, ``candidate_points``,
        ``candidate_normals``, ``finger``, ``obstacles``, ``fixed_approach`` or
        ``candidate_approach`` is invalid.
    """
    start = time.perf_counter()
    tri = checked_mesh(mesh)
    if not isinstance(finger, FingerModel):
        raise InputError("finger", f"expected a FingerModel; got {type(finger).__name__}")
    obs = checked_obstacles(obstacles)
    fp = _rows(fixed_points, "fixed_points")
    fn = _normals(fixed_normals, "fixed_normals", len(fp))
    cp = _rows(candidate_points, "candidate_points")
    cn = _normals(candidate_normals, "candidate_normals", len(cp))
    fa = fn if fixed_approach is None else _normals(fixed_approach, "fixed_approach", len(fp))
    ca = (
        cn
        if candidate_approach is None
        else _normals(candidate_approach, "candidate_approach", len(cp))
    )
    return finger_report(tri, fp, fn, cp, cn, finger, obs, fa, ca, start)


def finger_report(
    tri: trimesh.Trimesh,
    fp: FloatArray,
    fn: FloatArray,
    cp: FloatArray,
    cn: FloatArray,
    finger: FingerModel,
    obs: tuple[Plane | Box, ...],
    fa: FloatArray | None = None,
    ca: FloatArray | None = None,
    start: float | None = None,
) -> CollisionReport:
    """Trusted core of :func:`check_fingers`: arguments as it validates them (a non-empty
    mesh, (k, 3) / (V, 3) float64 points with unit normals and approach directions, the
    approach defaulting to the normals)."""
    start = time.perf_counter() if start is None else start
    fa = fn if fa is None else fa
    ca = cn if ca is None else ca
    r, clear = finger.radius, finger.clearance

    f0, f1 = _axis(fp, fn, fa, finger)
    c0, c1 = _axis(cp, cn, ca, finger)

    mesh_object = mesh_collision_object(tri)
    lift = finger.touch_tolerance * r
    object_ok = ~_hits_object(mesh_object, c0 + lift * cn, ca, finger)
    fixed_object_ok = ~_hits_object(mesh_object, f0 + lift * fn, fa, finger)

    finger_d = segment_distances(c0[:, None], c1[:, None], f0[None], f1[None]) - 2.0 * r
    obstacle_d = capsule_obstacle_distances(c0, c1, r, obs)
    fixed_obstacle_d = capsule_obstacle_distances(f0, f1, r, obs)
    mutual = segment_distances(f0[:, None], f1[:, None], f0[None], f1[None]) - 2.0 * r
    np.fill_diagonal(mutual, np.inf)

    nearest_finger = np.min(finger_d, axis=1, initial=np.inf)
    nearest_obstacle = np.min(obstacle_d, axis=1, initial=np.inf)
    fingers_ok = nearest_finger >= clear
    obstacles_ok = nearest_obstacle >= clear
    fixed_obstacle_min = np.min(fixed_obstacle_d, axis=1, initial=np.inf)
    fixed_mutual_min = np.min(mutual, axis=1, initial=np.inf)
    fixed_ok = fixed_object_ok & (fixed_obstacle_min >= clear) & (fixed_mutual_min >= clear)

    notes = _fixed_notes(fixed_object_ok, fixed_obstacle_d, mutual, obs, clear)
    logger.debug(
        "checked %d candidates against %d faces, %d fixed fingers, %d obstacles in %.3f s",
        len(cp),
        len(tri.faces),
        len(fp),
        len(obs),
        time.perf_counter() - start,
    )
    return CollisionReport(
        collision_free=object_ok & fingers_ok & obstacles_ok,
        clearance=np.minimum(nearest_finger, nearest_obstacle),
        object_ok=object_ok,
        fingers_ok=fingers_ok,
        obstacles_ok=obstacles_ok,
        fixed_ok=fixed_ok,
        finger_distances=finger_d,
        obstacle_distances=obstacle_d,
        fixed_clearance=np.minimum(fixed_obstacle_min, fixed_mutual_min),
        warnings=tuple(notes),
    )


def finger_distances(
    points_a: Any, normals_a: Any, points_b: Any, normals_b: Any, finger: FingerModel
) -> FloatArray:
    """Signed distances between fingers of the same model, each approaching along its normal.

    The finger-to-finger part of :func:`check_fingers` on its own (no object, no obstacles),
    for callers that place several fingers at once (:mod:`planner.synthesis`).

    Parameters
    ----------
    points_a, normals_a : (A, 3) float, metres / outward normals
    points_b, normals_b : (B, 3) float, metres / outward normals
    finger : FingerModel

    Returns
    -------
    (A, B) float, metres
        Distance between the capsules of finger ``a`` and finger ``b``; negative is an overlap.
    """
    if not isinstance(finger, FingerModel):
        raise InputError("finger", f"expected a FingerModel; got {type(finger).__name__}")
    pa = _rows(points_a, "points_a")
    na = _normals(normals_a, "normals_a", len(pa))
    pb = _rows(points_b, "points_b")
    nb = _normals(normals_b, "normals_b", len(pb))
    a0, a1 = _axis(pa, na, na, finger)
    b0, b1 = _axis(pb, nb, nb, finger)
    return segment_distances(a0[:, None], a1[:, None], b0[None], b1[None]) - 2.0 * finger.radius


def obstacle_distances(
    points: Any, normals: Any, finger: FingerModel | None, obstacles: Sequence[Plane | Box]
) -> FloatArray:
    """Signed distances from fingers (or, without a finger model, from bare contact points) to
    each obstacle: the obstacle part of :func:`check_fingers` on its own.

    Parameters
    ----------
    points, normals : (V, 3) float, metres / outward normals
    finger : FingerModel or None
        None: the contact points themselves (radius 0, no link).
    obstacles : sequence of Plane or Box

    Returns
    -------
    (V, m) float, metres
        Negative is an overlap (a point inside the obstacle).
    """
    obs = checked_obstacles(obstacles)
    p = _rows(points, "points")
    n = _normals(normals, "normals", len(p))
    if finger is None:
        return capsule_obstacle_distances(p, p, 0.0, obs)
    c0, c1 = _axis(p, n, n, finger)
    return capsule_obstacle_distances(c0, c1, finger.radius, obs)


# ----------------------------------------------------------------------------------------------
# validation


def checked_mesh(mesh: Any) -> trimesh.Trimesh:
    """``mesh`` as a non-empty trimesh (a :class:`MeshInfo` gives its mesh); else an
    :class:`InputError` naming ``mesh``."""
    if isinstance(mesh, MeshInfo):
        mesh = mesh.mesh
    if not isinstance(mesh, trimesh.Trimesh):
        raise InputError(
            "mesh", f"expected a trimesh.Trimesh or a MeshInfo; got {type(mesh).__name__}"
        )
    if len(mesh.faces) == 0:
        raise InputError("mesh", "expected a mesh with faces; got an empty mesh")
    return mesh


def checked_obstacles(obstacles: Any) -> tuple[Plane | Box, ...]:
    """``obstacles`` (None, one Plane or Box, or a sequence of them) as a tuple; else an
    :class:`InputError` naming ``obstacles`` (or ``obstacles[i]``, the item that is neither)."""
    if obstacles is None:
        return ()
    if isinstance(obstacles, (Plane, Box)):
        return (obstacles,)
    if isinstance(obstacles, (str, bytes)) or not isinstance(obstacles, Iterable):
        raise InputError(
            "obstacles",
            f"expected a sequence of Plane or Box; got {type(obstacles).__name__}",
        )
    obs = tuple(obstacles)
    for i, item in enumerate(obs):
        if not isinstance(item, (Plane, Box)):
            raise InputError(
                f"obstacles[{i}]", f"expected a Plane or a Box; got {type(item).__name__}"
            )
    return obs


def _is_empty(value: Any) -> bool:
    try:
        return bool(np.size(value) == 0)
    except (TypeError, ValueError):
        return False


def _rows(value: Any, field: str) -> FloatArray:
    if _is_empty(value):
        return np.zeros((0, 3))
    return as_rows(value, field, max_abs=MAX_COORDINATE)


def _normals(value: Any, field: str, n_rows: int) -> FloatArray:
    if n_rows == 0 and _is_empty(value):
        return np.zeros((0, 3))
    return unit_normals(value, field, n_rows)


# ----------------------------------------------------------------------------------------------
# geometry


def _axis(
    points: FloatArray, normals: FloatArray, approach: FloatArray, finger: FingerModel
) -> tuple[FloatArray, FloatArray]:
    """Ends ``c0 = p + r n`` and ``c1 = c0 + L a`` of each finger's axis, (n, 3) each."""
    c0 = points + finger.radius * normals
    return c0, c0 + finger.length * approach


def mesh_collision_object(mesh: trimesh.Trimesh) -> fcl.CollisionObject:
    """The mesh's fcl BVH (OBBRSS) as a collision object, built once per mesh.

    Building costs about 3 us per face (0.3 s for 100,000 faces), far more than checking a
    thousand fingers, so the model is kept for as long as the mesh object lives
    (:func:`planner.geometry._meshcache.derived`; a mesh edited in place gets a new model).
    """
    return derived(mesh, "fcl_bvh", _build_mesh_object)


def inside_from_nearest(
    mesh: trimesh.Trimesh, points: FloatArray, nearest: FloatArray, faces: IntArray
) -> BoolArray:
    """Whether each point lies inside the solid that ``mesh`` bounds, from its nearest surface
    point and that point's face.

    The angle-weighted pseudonormal test (Baerentzen and Aanaes, 2005): the point is inside
    when ``point - nearest`` points against the pseudonormal of the feature ``nearest`` lies
    on (the face's normal inside a face; the sum of the two faces' normals on an edge; the
    angle-weighted vertex normal at a corner). Exact for a closed, consistently wound mesh
    when ``nearest`` is the point's true nearest surface point; a point on the surface is not
    inside. Without a closed surface "inside" has no meaning and the answer is only local.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    points, nearest : (n, 3) float, metres
        Query points and their nearest surface points.
    faces : (n,) int
        The face each nearest point lies on.

    Returns
    -------
    (n,) bool
    """
    face_n, edge_n, vertex_n = derived(mesh, "pseudonormals", _pseudonormals)
    faces = np.asarray(faces, dtype=np.intp)
    corners = np.asarray(mesh.vertices)[np.asarray(mesh.faces)[faces]]
    bary = trimesh.triangles.points_to_barycentric(corners, nearest)
    normal = face_n[faces].copy()
    small = bary < 1e-7  # on the edge opposite that corner
    n_small = small.sum(axis=1)
    edge = n_small == 1
    normal[edge] = edge_n[faces[edge], np.argmax(small[edge], axis=1)]
    corner = n_small >= 2
    at = np.asarray(mesh.faces)[faces[corner], np.argmax(bary[corner], axis=1)]
    normal[corner] = vertex_n[at]
    side = np.einsum("ij,ij->i", np.asarray(points) - nearest, normal)
    return np.asarray(side < 0.0, dtype=bool)


def _unit(rows: FloatArray, fallback: FloatArray) -> FloatArray:
    length = np.linalg.norm(rows, axis=-1, keepdims=True)
    ok = length > 1e-12
    return np.where(ok, rows / np.where(ok, length, 1.0), fallback)


def _pseudonormals(mesh: trimesh.Trimesh) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(F, 3) face normals, (F, 3, 3) normals of the edge opposite each corner, (V, 3)
    angle-weighted vertex normals; unit length."""
    faces = np.asarray(mesh.faces, dtype=np.intp)
    fn = np.asarray(mesh.face_normals, dtype=np.float64)
    ends = np.stack([faces[:, [1, 2, 0]], faces[:, [2, 0, 1]]], axis=-1).reshape(-1, 2)
    _, inverse = np.unique(np.sort(ends, axis=1), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((int(inverse.max()) + 1, 3))
    np.add.at(sums, inverse, np.repeat(fn, 3, axis=0))
    edge = _unit(sums[inverse], np.repeat(fn, 3, axis=0)).reshape(-1, 3, 3)
    angles = np.asarray(mesh.face_angles, dtype=np.float64)
    vertex = np.zeros((len(mesh.vertices), 3))
    for j in range(3):
        np.add.at(vertex, faces[:, j], fn * angles[:, j : j + 1])
    fallback = np.zeros_like(vertex)
    fallback[faces[:, 0]] = fn  # a vertex whose weights cancel: one of its faces' normals
    return fn, edge, _unit(vertex, fallback)


def _build_mesh_object(mesh: trimesh.Trimesh) -> fcl.CollisionObject:
    vertices = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    bvh = fcl.BVHModel()
    bvh.beginModel(len(vertices), len(faces))
    bvh.addSubModel(vertices, faces)
    bvh.endModel()
    return fcl.CollisionObject(bvh, fcl.Transform())


def _quaternions(directions: FloatArray) -> FloatArray:
    """(n, 4) unit quaternions (w, x, y, z) rotating +z onto each unit direction."""
    a = directions
    q = np.stack([1.0 + a[:, 2], -a[:, 1], a[:, 0], np.zeros(len(a))], axis=1)
    norm = np.linalg.norm(q, axis=1)
    opposite = norm < 1e-9  # a = -z: half a turn about x
    q[opposite] = (0.0, 1.0, 0.0, 0.0)
    norm[opposite] = 1.0
    return q / norm[:, None]


def _hits_object(
    mesh_object: fcl.CollisionObject, starts: FloatArray, approach: FloatArray, finger: FingerModel
) -> BoolArray:
    """Whether each capsule ``[start, start + L a]`` of radius r intersects the mesh surface.

    One fcl geometry is shared by all fingers and one collision object is moved from finger to
    finger; the mesh's BVH does the culling (a broad-phase manager brings nothing with a single
    mesh object, and python-fcl's manager callbacks do not say which finger was hit).
    """
    hits = np.zeros(len(starts), dtype=bool)
    if len(starts) == 0:
        return hits
    if finger.length > 0.0:
        geometry = fcl.Capsule(finger.radius, finger.length)
    else:
        geometry = fcl.Sphere(finger.radius)
    centres = starts + 0.5 * finger.length * approach
    quats = _quaternions(approach)
    moving = fcl.CollisionObject(geometry, fcl.Transform())
    request = fcl.CollisionRequest()
    for i in range(len(starts)):
        moving.setTransform(fcl.Transform(quats[i], centres[i]))
        hits[i] = fcl.collide(moving, mesh_object, request) > 0
    return hits


def segment_distances(p1: FloatArray, q1: FloatArray, p2: FloatArray, q2: FloatArray) -> FloatArray:
    """Distance between segments ``[p1, q1]`` and ``[p2, q2]``, broadcast over leading axes.

    Parameters
    ----------
    p1, q1, p2, q2 : (..., 3) float, metres
        Segment ends (a segment may be a point).

    Returns
    -------
    distance : (...) float, metres
    """
    d1 = q1 - p1
    d2 = q2 - p2
    w = p1 - p2
    a = np.sum(d1 * d1, axis=-1)
    e = np.sum(d2 * d2, axis=-1)
    b = np.sum(d1 * d2, axis=-1)
    c = np.sum(d1 * w, axis=-1)
    f = np.sum(d2 * w, axis=-1)
    a, e, b, c, f = np.broadcast_arrays(a, e, b, c, f)
    tiny = 1e-300
    point1 = a <= tiny
    point2 = e <= tiny
    safe_a = np.where(point1, 1.0, a)
    safe_e = np.where(point2, 1.0, e)
    denom = a * e - b * b
    parallel = denom <= 1e-12 * np.maximum(a * e, tiny)
    s = np.where(parallel, 0.0, np.clip((b * f - c * e) / np.where(parallel, 1.0, denom), 0, 1))
    t = (b * s + f) / safe_e
    # t out of range: clamp it and recompute s
    s = np.where(t < 0.0, np.clip(-c / safe_a, 0.0, 1.0), s)
    s = np.where(t > 1.0, np.clip((b - c) / safe_a, 0.0, 1.0), s)
    t = np.clip(t, 0.0, 1.0)
    # degenerate segments
    s = np.where(point1, 0.0, s)
    t = np.where(point1, np.clip(f / safe_e, 0.0, 1.0), t)
    s = np.where(point2 & ~point1, np.clip(-c / safe_a, 0.0, 1.0), s)
    t = np.where(point2, 0.0, t)
    closest1 = p1 + s[..., None] * d1
    closest2 = p2 + t[..., None] * d2
    return np.asarray(np.linalg.norm(closest1 - closest2, axis=-1), dtype=np.float64)


def _box_sdf(x: FloatArray, center: FloatArray, half: FloatArray) -> FloatArray:
    """Signed distance from points (..., 3) to a solid axis-aligned box (negative inside)."""
    q = np.abs(x - center) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(np.max(q, axis=-1), 0.0)
    return np.asarray(outside + inside, dtype=np.float64)


def _segment_box_distance(c0: FloatArray, c1: FloatArray, box: Box) -> FloatArray:
    """Minimum over each segment ``[c0, c1]`` (n, 3) of the box's signed distance, (n,).

    The signed distance function of a convex set is convex, so its restriction to a segment is
    a convex function of the parameter, minimised by golden-section search.
    """
    half = 0.5 * box.extents

    def f(t: FloatArray) -> FloatArray:
        return _box_sdf(c0 + t[:, None] * (c1 - c0), box.center, half)

    n = len(c0)
    lo = np.zeros(n)
    hi = np.ones(n)
    x1 = hi - _GOLDEN * (hi - lo)
    x2 = lo + _GOLDEN * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(_GOLDEN_STEPS):
        left = f1 < f2  # the minimum is in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        # one new probe per step: the inner point of the side that was kept
        probe = np.where(left, hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo))
        f_probe = f(probe)
        x1, x2 = np.where(left, probe, x2), np.where(left, x1, probe)
        f1, f2 = np.where(left, f_probe, f2), np.where(left, f1, f_probe)
    ends = np.minimum(f(np.zeros(n)), f(np.ones(n)))
    return np.asarray(np.minimum(np.minimum(f1, f2), ends), dtype=np.float64)


def capsule_obstacle_distances(
    c0: FloatArray, c1: FloatArray, radius: float, obstacles: tuple[Plane | Box, ...]
) -> FloatArray:
    """(n, m) signed distances, metres, from capsules ``[c0, c1]`` ((n, 3) each) of radius
    ``radius`` to each obstacle (trusted: obstacles as FingerModel/Plane/Box built them)."""
    out = np.empty((len(c0), len(obstacles)))
    for j, ob in enumerate(obstacles):
        if isinstance(ob, Plane):
            height = np.minimum((c0 - ob.point) @ ob.normal, (c1 - ob.point) @ ob.normal)
        else:
            height = _segment_box_distance(c0, c1, ob) if len(c0) else np.zeros(0)
        out[:, j] = height - radius
    return out


def _fixed_notes(
    object_ok: BoolArray,
    obstacle_d: FloatArray,
    mutual: FloatArray,
    obstacles: tuple[Plane | Box, ...],
    clearance: float,
) -> list[str]:
    notes = []
    for i in range(len(object_ok)):
        if not object_ok[i]:
            notes.append(f"fixed finger {i} penetrates the object away from its contact")
        for j, ob in enumerate(obstacles):
            if obstacle_d[i, j] < clearance:
                notes.append(
                    f"fixed finger {i} is {obstacle_d[i, j]:.4g} m from obstacle {j} "
                    f"({type(ob).__name__}); the clearance is {clearance:g} m"
                )
        for j in range(i + 1, len(object_ok)):
            if mutual[i, j] < clearance:
                notes.append(
                    f"fixed fingers {i} and {j} are {mutual[i, j]:.4g} m apart; the clearance "
                    f"is {clearance:g} m"
                )
    return notes
