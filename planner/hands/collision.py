"""Whole-hand collision checks: every link's shapes against the object, obstacles and each other.

The input is arrays, whatever loaded the hand: the links' collision shapes (link index,
:class:`~planner.hands.shapes.Shape`), the links' poses in the object frame for ``k`` hand
configurations (one row per candidate), the object mesh, obstacles (a table is a
:class:`~planner.geometry.collision.Plane`, a wall or bin a
:class:`~planner.geometry.collision.Box`), the fingertip spheres allowed to touch the object and
the link pairs excluded from self-collision. Units are metres in the object frame.

The rules (docs/library/hand-collisions.md)
-------------------------------------------
* **Object.** A shape collides with the object when it crosses the mesh surface (python-fcl,
  the shape against the object's BVH) or lies inside the solid (its nearest surface point seen
  from the inside, by the pseudonormal test; only for a watertight mesh).
* **Touching fingertips.** A link in ``touching`` has a fingertip sphere (centre ``c`` in the
  link frame, radius ``r``). Let ``d`` be the sphere's signed distance to the object (centre to
  surface minus ``r``; negative inside). The fingertip is *pushed in*, a collision, when
  ``d < -touch_tolerance * r``. Otherwise the whole link (its shapes and the fingertip sphere)
  is lifted along the contact normal (from the nearest surface point to ``c``) until the sphere
  is ``touch_tolerance * r`` clear of that point, and checked like any link: what is forgiven
  is only the object within the tolerance beneath the fingertip, as for
  :class:`~planner.geometry.collision.FingerModel`; a wall beside the tip, or the distal
  phalanx's capsule across an edge, still collides. A fingertip farther than the tolerance
  from the surface is not lifted (the gap is in ``tip_distances``).
* **Clearance.** The smallest signed distance from a shape of a link *not* in ``touching`` to
  the object: fcl's distance when apart (exact to rounding for spheres and boxes, to a few
  micrometres for capsules and cylinders: fcl's GJK). When a shape crosses the surface fcl
  gives no depth (its mesh distance returns -1 as a flag, and its contacts' depths are per
  triangle and not consistent between kinds), so: for a sphere, its signed distance (the
  object's signed distance at the centre, less the radius: exact); for a capsule, the smallest
  over 9 points along its axis (exact when the deepest point is one of them, else a little
  shallower); 0 for the other kinds. For a shape wholly inside the object, minus its
  distance to the surface (it is at least that deep). ``inf`` without such links.
* **Obstacles.** Signed distances to a plane from each shape's support function (exact, every
  kind); against a box, spheres and capsules by the exact capsule distances of
  :mod:`planner.geometry.collision`, the other kinds by fcl. Touching (distance 0) is free.
* **Self.** Every pair of shapes on different links, except the pairs in ``skip_pairs``
  (adjacent links, :func:`adjacent_pairs`, and the pairs the model excludes): spheres and
  capsules by exact segment distances (overlap when the distance is below zero), the other
  kinds by fcl. The fingertip spheres take part, as shapes of their links.

Cost: python-fcl is called per (configuration, shape) for the shapes near the object and per
(configuration, pair) for the pairs of non-capsule shapes near each other. With
``prefilter=True`` what cannot touch is skipped: shapes whose bounding sphere misses the
object's bounding box, boxes and pairs whose spheres do not meet, and shapes that a lower
bound of their distance to the surface (:func:`_surface_bounds`) keeps from it; such a shape
is outside when its anchor is outside the object's convex hull, else the pseudonormal test
decides. The clearance is then found by branch and bound (shapes in order of the lower
bound, stopping when it exceeds the best distance). A shape with the same pose in every
configuration (the fingers a plan holds still) is checked once and the answers copied.
Without the prefilter every shape goes to fcl; the verdicts and the clearance are the same,
bit for bit. ``colliding_clearance=False`` leaves the clearance of colliding configurations
unmeasured (0).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import fcl
import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError, cKDTree

from planner._types import BoolArray, FloatArray, IntArray, readonly
from planner.errors import InputError
from planner.geometry._meshcache import derived
from planner.geometry.collision import (
    Box,
    Plane,
    capsule_obstacle_distances,
    checked_mesh,
    checked_obstacles,
    inside_from_nearest,
    mesh_collision_object,
    segment_distances,
)
from planner.hands.shapes import Shape
from planner.validation import MAX_COORDINATE, as_vector, positive_float

logger = logging.getLogger(__name__)

#: rotations of link poses must be orthonormal to this (max |R^T R - I|)
ROTATION_TOLERANCE = 1e-6
#: radius, metres, of the sphere that stands for a point in fcl distance queries
_POINT = 1e-9
#: a point farther than this (metres) outside a facet of the object's convex hull is outside
_HULL_MARGIN = 1e-9


@dataclass(frozen=True)
class HandCollisionOptions:
    """How :func:`check_hand` checks.

    Attributes
    ----------
    touch_tolerance : float
        Fraction of a fingertip's radius in ``[0, 1)``: how far it may be pushed into the
        object at its contact, and how far its link is lifted for the check (module docstring).
    prefilter : bool
        Skip by bounds what cannot touch and check the shapes that keep their pose in every
        configuration once (the verdicts and the clearance do not change; only the time).
    colliding_clearance : bool
        Measure the clearance of configurations that collide too (how deep a crossing sphere
        or capsule goes: module docstring). False: a configuration that collides has
        clearance 0, not measured; the verdicts, the fingertips' distances and the clearance
        of the free configurations do not change (a plan keeps only the free ones).
    """

    touch_tolerance: float = 0.05
    prefilter: bool = True
    colliding_clearance: bool = True

    def __post_init__(self) -> None:
        tol = self.touch_tolerance
        if isinstance(tol, bool) or not isinstance(tol, int | float) or not 0 <= tol < 1:
            raise InputError(
                "options.touch_tolerance", f"expected a fraction in [0, 1); got {tol!r}"
            )
        object.__setattr__(self, "touch_tolerance", float(tol))
        for name in ("prefilter", "colliding_clearance"):
            value = getattr(self, name)
            if not isinstance(value, bool):
                raise InputError(f"options.{name}", f"expected a bool; got {value!r}")


@dataclass(frozen=True, eq=False)
class HandCollisionReport:
    """Result of :func:`check_hand` for k configurations of a hand of L links.

    Attributes
    ----------
    free : (k,) bool
        No link hits the object (beyond its fingertip's contact), an obstacle or another link.
    object_hits : (k, L) bool
        The link crosses into the object (for a touching link: is pushed in, or collides once
        lifted).
    obstacle_hits : (k, L) bool
        The link overlaps an obstacle.
    self_hits : (k, L, L) bool
        Symmetric: links ``a`` and ``b`` overlap (skipped pairs and the diagonal are False).
    clearance : (k,) float, metres
        Smallest signed distance from a link not in ``touching`` to the object (module
        docstring: what a negative number means); ``inf`` when every link touches or has no
        shape.
    touching_links : (T,) int
        The links of ``touching``, in increasing order.
    tip_distances : (k, T) float, metres
        Signed distance from each touching fingertip sphere to the object (negative: pushed
        in by that much).
    """

    free: BoolArray
    object_hits: BoolArray
    obstacle_hits: BoolArray
    self_hits: BoolArray
    clearance: FloatArray
    touching_links: IntArray
    tip_distances: FloatArray

    def self_pairs(self, row: int) -> list[tuple[int, int]]:
        """The colliding link pairs ``(a, b)``, ``a < b``, of configuration ``row``."""
        a, b = np.nonzero(np.triu(self.self_hits[row], 1))
        return [(int(i), int(j)) for i, j in zip(a, b, strict=True)]


def adjacent_pairs(parents: Any) -> tuple[tuple[int, int], ...]:
    """The (parent, child) link pairs of a kinematic tree, each as ``(min, max)``.

    Parameters
    ----------
    parents : (L,) int
        Parent link of each link, ``-1`` for a root.

    Returns
    -------
    tuple of (int, int)
        Sorted pairs, for ``skip_pairs`` of :func:`check_hand`.
    """
    arr = np.asarray(parents)
    if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise InputError("parents", f"expected (L,) integers; got {arr.dtype} {arr.shape}")
    n = len(arr)
    bad = np.flatnonzero((arr < -1) | (arr >= n) | (arr == np.arange(n)))
    if len(bad):
        i = int(bad[0])
        raise InputError("parents", f"link {i} has parent {int(arr[i])}; expected -1..{n - 1}")
    return tuple(sorted((min(int(p), c), max(int(p), c)) for c, p in enumerate(arr) if p >= 0))


def check_hand(
    shapes: Sequence[tuple[int, Shape]],
    link_poses: Any,
    mesh: Any,
    obstacles: Sequence[Plane | Box] | Plane | Box = (),
    touching: Mapping[int, tuple[Any, float]] | None = None,
    skip_pairs: Iterable[tuple[int, int]] = (),
    options: HandCollisionOptions | None = None,
) -> HandCollisionReport:
    """Check k configurations of a hand against the object, obstacles and itself.

    The rules are in the module docstring.

    Parameters
    ----------
    shapes : sequence of (int, Shape)
        Each collision shape with the index of its link.
    link_poses : (k, L, 4, 4) float
        Every link's pose in the object frame (metres), per configuration; rigid transforms.
    mesh : trimesh.Trimesh or MeshInfo
        The object (metres, object frame).
    obstacles : Plane, Box or a sequence of them
    touching : mapping int -> ((3,) float, float) or None
        Link index -> its fingertip sphere: centre in the link frame and radius, metres.
    skip_pairs : iterable of (int, int)
        Link pairs never checked against each other (adjacent links: :func:`adjacent_pairs`).
    options : HandCollisionOptions or None

    Returns
    -------
    HandCollisionReport

    Raises
    ------
    InputError
        ``shapes``, ``link_poses``, ``mesh``, ``obstacles``, ``touching``, ``skip_pairs`` or
        ``options`` is invalid (the error names it).
    """
    start = time.perf_counter()
    poses = _checked_poses(link_poses)
    k, n_links = poses.shape[:2]
    pairs = _checked_shapes(shapes, n_links)
    tri = checked_mesh(mesh)
    obs = checked_obstacles(obstacles)
    tips = _checked_touching(touching, n_links)
    skip = _checked_skip(skip_pairs, n_links)
    if options is None:
        options = HandCollisionOptions()
    if not isinstance(options, HandCollisionOptions):
        raise InputError(
            "options", f"expected a HandCollisionOptions; got {type(options).__name__}"
        )
    pieces = _Pieces.build(pairs, tips, twins=options.prefilter)
    world = _world(poses, pieces)
    obstacle_shape = _against_obstacles(world, pieces, obs, options.prefilter)
    self_hits = _against_self(world, pieces, skip, n_links, options.prefilter)
    obstacle_hits = _by_link(obstacle_shape, pieces.links, n_links)
    colliding = np.asarray(obstacle_hits.any(axis=1) | self_hits.any(axis=(1, 2)), dtype=bool)
    tip_d, object_shape, clearance = _against_object(tri, world, pieces, tips, options, colliding)
    object_hits = _by_link(object_shape, pieces.links, n_links)
    free = np.asarray(~object_hits.any(axis=1) & ~colliding, dtype=bool)
    if not options.colliding_clearance:
        clearance[~free] = 0.0
    logger.debug(
        "checked %d configurations of %d shapes against %d faces in %.3f s",
        k,
        len(pieces.links),
        len(tri.faces),
        time.perf_counter() - start,
    )
    touching_links = np.array(sorted(tips), dtype=np.intp)
    for arr in (free, object_hits, obstacle_hits, self_hits, touching_links):
        arr.setflags(write=False)
    return HandCollisionReport(
        free=free,
        object_hits=object_hits,
        obstacle_hits=obstacle_hits,
        self_hits=self_hits,
        clearance=readonly(clearance),
        touching_links=touching_links,
        tip_distances=readonly(tip_d),
    )


# ----------------------------------------------------------------------------------------------
# validation


def _checked_poses(value: Any) -> FloatArray:
    try:
        poses = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError("link_poses", f"expected a (k, L, 4, 4) array of numbers; {exc}") from exc
    if poses.ndim != 4 or poses.shape[2:] != (4, 4):
        raise InputError("link_poses", f"expected shape (k, L, 4, 4); got {poses.shape}")
    if not np.all(np.isfinite(poses)):
        i, j = (int(x) for x in np.argwhere(~np.isfinite(poses))[0, :2])
        raise InputError("link_poses", f"expected finite values; configuration {i} link {j}")
    if poses.size and float(np.abs(poses[..., :3, 3]).max()) > MAX_COORDINATE:
        raise InputError("link_poses", f"expected translations within {MAX_COORDINATE:g} m")
    rot = poses[..., :3, :3]
    gram = np.einsum("...ji,...jk->...ik", rot, rot) - np.eye(3)
    bottom = np.abs(poses[..., 3, :] - (0.0, 0.0, 0.0, 1.0)).max(axis=-1, initial=0.0)
    bad = (np.abs(gram).max(axis=(-2, -1), initial=0.0) > ROTATION_TOLERANCE) | (bottom > 0.0)
    bad |= np.linalg.det(rot) < 0.0
    if bad.any():
        i, j = (int(x) for x in np.argwhere(bad)[0])
        raise InputError(
            "link_poses",
            f"expected rigid transforms (orthonormal rotation within {ROTATION_TOLERANCE:g}, "
            f"last row 0 0 0 1); configuration {i} link {j} is {poses[i, j].tolist()}",
        )
    return poses


def _checked_shapes(shapes: Any, n_links: int) -> list[tuple[int, Shape]]:
    if isinstance(shapes, (str, bytes)) or not isinstance(shapes, Sequence):
        raise InputError(
            "shapes", f"expected a sequence of (link, Shape); got {type(shapes).__name__}"
        )
    out = []
    for i, item in enumerate(shapes):
        if not (isinstance(item, Sequence) and len(item) == 2 and isinstance(item[1], Shape)):
            raise InputError("shapes", f"expected (link index, Shape) items; item {i} is {item!r}")
        link = item[0]
        if isinstance(link, bool) or not isinstance(link, int | np.integer):
            raise InputError("shapes", f"item {i}: expected an integer link; got {link!r}")
        if not 0 <= int(link) < n_links:
            raise InputError(
                "shapes", f"item {i}: link {int(link)} out of range for {n_links} links"
            )
        out.append((int(link), item[1]))
    return out


def _checked_touching(touching: Any, n_links: int) -> dict[int, tuple[FloatArray, float]]:
    if touching is None:
        return {}
    if not isinstance(touching, Mapping):
        raise InputError(
            "touching",
            f"expected a mapping link -> (centre, radius); got {type(touching).__name__}",
        )
    out = {}
    for link, sphere in touching.items():
        if isinstance(link, bool) or not isinstance(link, int | np.integer):
            raise InputError("touching", f"expected integer links; got {link!r}")
        if not 0 <= int(link) < n_links:
            raise InputError("touching", f"link {int(link)} out of range for {n_links} links")
        if not (isinstance(sphere, Sequence) and len(sphere) == 2):
            raise InputError(
                "touching", f"link {int(link)}: expected (centre, radius); got {sphere!r}"
            )
        centre = as_vector(sphere[0], "touching", max_abs=MAX_COORDINATE)
        out[int(link)] = (centre, positive_float(sphere[1], "touching"))
    return out


def _checked_skip(skip_pairs: Any, n_links: int) -> set[tuple[int, int]]:
    try:
        items = list(skip_pairs)
    except TypeError as exc:
        raise InputError("skip_pairs", f"expected link index pairs; got {skip_pairs!r}") from exc
    out = set()
    for item in items:
        pair = tuple(item) if isinstance(item, Iterable) else ()
        ok = len(pair) == 2 and all(
            isinstance(x, int | np.integer) and not isinstance(x, bool) for x in pair
        )
        if not ok or not all(0 <= int(x) < n_links for x in pair):
            raise InputError(
                "skip_pairs", f"expected pairs of link indices below {n_links}; got {item!r}"
            )
        a, b = int(pair[0]), int(pair[1])
        out.add((min(a, b), max(a, b)))
    return out


# ----------------------------------------------------------------------------------------------
# the shapes as fcl geometries with bounding spheres


def _geometry(shape: Shape) -> Any:
    size = shape.size
    if shape.kind == "box":
        return fcl.Box(*(2.0 * s for s in size))
    if shape.kind == "sphere":
        return fcl.Sphere(size[0])
    if shape.kind == "cylinder":
        return fcl.Cylinder(size[0], size[1])
    if shape.kind == "capsule":
        return fcl.Capsule(size[0], size[1])
    assert shape.vertices is not None and shape.faces is not None
    bvh = fcl.BVHModel()
    bvh.beginModel(len(shape.vertices), len(shape.faces))
    bvh.addSubModel(
        np.ascontiguousarray(shape.vertices), np.ascontiguousarray(shape.faces, dtype=np.int64)
    )
    bvh.endModel()
    return bvh


def _bounds(shape: Shape) -> tuple[FloatArray, float]:
    """Bounding sphere in the shape's frame: centre (3,), radius."""
    size = shape.size
    if shape.kind == "mesh":
        assert shape.vertices is not None
        lo, hi = shape.vertices.min(axis=0), shape.vertices.max(axis=0)
        centre = 0.5 * (lo + hi)
        return centre, float(np.linalg.norm(shape.vertices - centre, axis=1).max())
    if shape.kind == "box":
        radius = math.hypot(*size)
    elif shape.kind == "sphere":
        radius = size[0]
    elif shape.kind == "cylinder":
        radius = math.hypot(size[0], 0.5 * size[1])
    else:
        radius = size[0] + 0.5 * size[1]
    return np.zeros(3), float(radius)


@dataclass(frozen=True, eq=False)
class _Pieces:
    """The S shapes of a call (the caller's, then one sphere per touching fingertip), as
    parallel arrays; fcl geometries built once per call."""

    shapes: tuple[Shape, ...]
    links: IntArray  # (S,)
    local: FloatArray  # (S, 4, 4) shape frame in the link frame
    centre: FloatArray  # (S, 3) bounding sphere centre, shape frame
    radius: FloatArray  # (S,) bounding sphere radius
    tip: BoolArray  # (S,) a touching fingertip sphere
    geometries: tuple[Any, ...]
    twin: IntArray  # (S,) an earlier shape the same in every way (link, kind, size, pose), or -1
    cover: tuple[tuple[FloatArray, FloatArray], ...]  # spheres (m, 3) centres, (m,) radii

    @classmethod
    def build(
        cls,
        pairs: list[tuple[int, Shape]],
        tips: dict[int, tuple[FloatArray, float]],
        twins: bool = True,
    ) -> _Pieces:
        items = list(pairs)
        for link in sorted(tips):
            pose = np.eye(4)
            pose[:3, 3] = tips[link][0]
            items.append((link, Shape("sphere", (tips[link][1],), pose)))
        bounds = [_bounds(s) for _, s in items]
        return cls(
            shapes=tuple(s for _, s in items),
            links=np.array([link for link, _ in items], dtype=np.intp),
            local=np.array([s.pose for _, s in items]).reshape(-1, 4, 4),
            centre=np.array([c for c, _ in bounds]).reshape(-1, 3),
            radius=np.array([r for _, r in bounds]),
            tip=np.arange(len(items)) >= len(pairs),
            geometries=tuple(_geometry(s) for _, s in items),
            twin=_twins(items) if twins else np.full(len(items), -1, dtype=np.intp),
            cover=tuple(_cover(s, c, r) for (_, s), (c, r) in zip(items, bounds, strict=True)),
        )

    def segment(self, s: int) -> tuple[FloatArray, FloatArray, float] | None:
        """A sphere's or capsule's axis ends (shape frame) and radius; None for other kinds."""
        shape = self.shapes[s]
        if shape.kind == "sphere":
            return np.zeros(3), np.zeros(3), shape.size[0]
        if shape.kind == "capsule":
            half = np.array([0.0, 0.0, 0.5 * shape.size[1]])
            return -half, half, shape.size[0]
        return None


def _cover(shape: Shape, centre: FloatArray, radius: float) -> tuple[FloatArray, FloatArray]:
    """Spheres whose union holds the shape (centres (m, 3) in its frame, radii (m,)): a
    capsule's axis sampled at most its radius ``r`` apart (spacing ``h``), each sphere of
    radius ``sqrt(r^2 + (h/2)^2)`` (a point of the capsule is within ``r`` of an axis point,
    which is within ``h/2`` of a sample, at right angles); any other shape its bounding
    sphere."""
    if shape.kind != "capsule":
        return centre.reshape(1, 3), np.array([radius])
    r, length = shape.size
    n = max(2, math.ceil(length / r) + 1)
    z = np.linspace(-0.5 * length, 0.5 * length, n)
    spacing = length / (n - 1)
    centres = np.stack([np.zeros(n), np.zeros(n), z], axis=1)
    return centres, np.full(n, math.hypot(r, 0.5 * spacing))


def _twins(items: list[tuple[int, Shape]]) -> IntArray:
    """(S,) for each shape an earlier one on the same link of the same kind, size and pose
    (a fingertip sphere that is also the link's collision shape), else -1: its answers are
    the earlier one's."""
    seen: dict[tuple[Any, ...], int] = {}
    out = np.full(len(items), -1, dtype=np.intp)
    for s, (link, shape) in enumerate(items):
        if shape.vertices is not None:
            continue
        key = (link, shape.kind, tuple(shape.size), np.asarray(shape.pose).tobytes())
        out[s] = seen.setdefault(key, s)
        if out[s] == s:
            out[s] = -1
    return out


def _world(poses: FloatArray, pieces: _Pieces) -> FloatArray:
    """(k, S, 4, 4) each shape's frame in the object frame."""
    return np.einsum("ksij,sjl->ksil", poses[:, pieces.links], pieces.local)


def _placed(obj: Any, frame: FloatArray) -> Any:
    obj.setTransform(fcl.Transform(frame[:3, :3], frame[:3, 3]))
    return obj


def _by_link(hits: BoolArray, links: IntArray, n_links: int) -> BoolArray:
    out = np.zeros((hits.shape[0], n_links), dtype=bool)
    for s, link in enumerate(links):
        out[:, link] |= hits[:, s]
    return out


def _points(frames: FloatArray, local: FloatArray) -> FloatArray:
    """One point (3,) of a shape's frame -> (k, 3) object frame, for frames (k, 4, 4)."""
    return np.asarray(frames[:, :3, :3] @ local + frames[:, :3, 3], dtype=np.float64)


# ----------------------------------------------------------------------------------------------
# against the object


def _against_object(
    tri: trimesh.Trimesh,
    world: FloatArray,
    pieces: _Pieces,
    tips: dict[int, tuple[FloatArray, float]],
    options: HandCollisionOptions,
    colliding: BoolArray,
) -> tuple[FloatArray, BoolArray, FloatArray]:
    """Fingertip distances (k, T), shape hits (k, S) and the clearance (k,). Without
    ``options.colliding_clearance`` the clearance of a configuration that collides (with the
    object, or ``colliding`` (k,) already) is not measured to the end."""
    mesh_object = mesh_collision_object(tri)
    tip_rows = np.flatnonzero(pieces.tip)
    tip_d, lift, pushed = _tip_lifts(tri, mesh_object, world, pieces, tip_rows, options)
    moved = world.copy()
    touching = np.zeros(len(pieces.links), dtype=bool)
    for t, s in enumerate(tip_rows):
        same = pieces.links == pieces.links[s]
        for column in np.flatnonzero(same):
            moved[:, column, :3, 3] += lift[:, t]
        touching |= same
    lower = _lower_bounds(tri, moved, pieces)
    if options.prefilter:
        near = lower <= 0.0
        still = _constant(moved)
        lower = np.maximum(lower, _surface_bounds(tri, moved, pieces, near, still))
        cross = lower <= 0.0
    else:
        near = cross = np.ones(lower.shape, dtype=bool)
        still = np.zeros(len(pieces.links), dtype=bool)
    hits, signed = _near_shapes(
        tri,
        mesh_object,
        moved,
        pieces,
        near,
        cross,
        ~touching,
        still,
        options.prefilter,
        options.colliding_clearance,
    )
    hits[:, tip_rows] |= pushed
    clearance = np.min(np.where(touching, np.inf, signed), axis=1, initial=np.inf)
    if options.prefilter:
        done = np.isfinite(signed) | touching
        if not options.colliding_clearance:
            done = done | (colliding | hits.any(axis=1))[:, None]
        _bound_clearance(mesh_object, moved, pieces, done, lower, clearance, still)
    return tip_d, hits, clearance


def _face_tree(tri: trimesh.Trimesh) -> tuple[cKDTree, float]:
    """A k-d tree of the faces' centroids and the largest distance from a face's centroid to
    its corners, metres (per mesh)."""
    corners = np.asarray(tri.triangles, dtype=np.float64)
    centroid = corners.mean(axis=1)
    spread = float(np.linalg.norm(corners - centroid[:, None], axis=2).max(initial=0.0))
    return cKDTree(centroid), spread


def _hull_planes(tri: trimesh.Trimesh) -> FloatArray | None:
    """(H, 4) the convex hull's facets ``n . x + d <= 0`` inside (per mesh), or None for a
    flat or degenerate mesh."""
    try:
        return np.asarray(ConvexHull(np.asarray(tri.vertices)).equations, dtype=np.float64)
    except (QhullError, ValueError):
        return None


def _surface_bounds(
    tri: trimesh.Trimesh, world: FloatArray, pieces: _Pieces, near: BoolArray, still: BoolArray
) -> FloatArray:
    """(k, S) a lower bound of each shape's distance to the surface where ``near`` (0
    elsewhere): over the spheres covering the shape (:attr:`_Pieces.cover`), the distance from
    a sphere's centre to the nearest face centroid, less the largest centroid-to-corner
    distance (a face's points are that close to its centroid) and the sphere's radius. A shape
    ``still`` (S,) is bounded once."""
    out = np.zeros(near.shape)
    if not len(tri.faces):
        return out
    tree, spread = derived(tri, "hand_face_tree", _face_tree)
    chunks, where = [], []
    for s in range(near.shape[1]):
        rows = np.flatnonzero(near[:, s])
        if not len(rows) or pieces.twin[s] >= 0:
            continue
        if still[s]:
            rows = rows[:1]
        centres, _ = pieces.cover[s]
        frames = world[rows, s]
        chunks.append(np.einsum("kij,mj->kmi", frames[:, :3, :3], centres) + frames[:, None, :3, 3])
        where.append((s, rows))
    if not chunks:
        return out
    points = np.concatenate([c.reshape(-1, 3) for c in chunks])
    dist = tree.query(points)[0]
    at = 0
    for (s, rows), chunk in zip(where, chunks, strict=True):
        n = chunk.shape[0] * chunk.shape[1]
        radii = pieces.cover[s][1]
        bound = (dist[at : at + n].reshape(chunk.shape[:2]) - spread - radii).min(axis=1)
        at += n
        bound = np.maximum(bound, 0.0)
        if still[s]:
            out[np.flatnonzero(near[:, s]), s] = bound[0]
        else:
            out[rows, s] = bound
    for t in np.flatnonzero(pieces.twin >= 0):
        out[:, t] = out[:, pieces.twin[t]]
    return out


def _constant(world: FloatArray) -> BoolArray:
    """(S,) whether each shape has the same pose (bit for bit) in every configuration: the
    links of the fingers a plan holds still. Such a shape is checked once and its answers
    copied to every configuration (fcl gives the same answer for the same input)."""
    if not len(world):
        return np.zeros(world.shape[1], dtype=bool)
    return np.asarray(np.all(world == world[:1], axis=(0, 2, 3)), dtype=bool)


def _distinct(points: FloatArray) -> tuple[IntArray, IntArray]:
    """The rows of ``points`` (n, m) that differ bit for bit: the index (u,) of the first of
    each and, for every row, which of them it equals (n,)."""
    rows = np.ascontiguousarray(points)
    keys = rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))).ravel()
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return np.asarray(first, dtype=np.intp), np.asarray(inverse, dtype=np.intp).ravel()


def _tip_lifts(
    tri: trimesh.Trimesh,
    mesh_object: Any,
    world: FloatArray,
    pieces: _Pieces,
    tip_rows: IntArray,
    options: HandCollisionOptions,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Each fingertip's signed distance (k, T), the lift of its link (k, T, 3) and whether it
    is pushed in beyond the tolerance (k, T)."""
    k, n_tips = world.shape[0], len(tip_rows)
    centres = world[:, tip_rows][:, :, :3, 3].reshape(-1, 3)  # (k, T, 3) row by row
    radius = np.tile(pieces.radius[tip_rows], k)
    signed, nearest = _signed_distances(tri, mesh_object, centres)
    d = signed - radius
    allowed = d >= -options.touch_tolerance * radius  # then the centre is outside, apart
    u = np.abs(signed)
    normal = (centres - nearest) / np.where(u > 0.0, u, 1.0)[:, None]
    height = np.where(allowed, np.maximum(0.0, options.touch_tolerance * radius - d), 0.0)
    lift = height[:, None] * normal
    return d.reshape(k, n_tips), lift.reshape(k, n_tips, 3), ~allowed.reshape(k, n_tips)


def _signed_distances(
    tri: trimesh.Trimesh, mesh_object: Any, points: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Signed distance (n,) from each point to the object (negative inside; the sign only for
    a watertight mesh) and its nearest surface point (n, 3): fcl's distance from a sphere of
    radius 1 nm to the mesh, the side by :func:`inside_from_nearest`; each distinct point
    once."""
    if len(points) > 1:
        first, inverse = _distinct(points)
        if len(first) < len(points):
            dist, nearest = _signed_distances(tri, mesh_object, points[first])
            return dist[inverse], nearest[inverse]
    probe = fcl.CollisionObject(fcl.Sphere(_POINT), fcl.Transform())
    request = fcl.DistanceRequest(enable_nearest_points=True)
    dist = np.zeros(len(points))
    nearest = points.copy()
    faces = np.zeros(len(points), dtype=np.intp)
    for i, p in enumerate(points):
        probe.setTransform(fcl.Transform(p))
        result = fcl.DistanceResult()
        d = fcl.distance(mesh_object, probe, request, result)
        if d > 0.0:  # python-fcl gives the mesh's point first (world frame), its face as b1
            dist[i] = d + _POINT
            nearest[i] = result.nearest_points[0]
            faces[i] = max(int(result.b1), 0)
    if tri.is_watertight and len(points):
        inside = inside_from_nearest(tri, points, nearest, faces)
        dist = np.where(inside, -dist, dist)
    return dist, nearest


def _lower_bounds(tri: trimesh.Trimesh, world: FloatArray, pieces: _Pieces) -> FloatArray:
    """(k, S) a lower bound of each shape's distance to the object: its bounding sphere to the
    object's bounding box (0 when they meet)."""
    lo, hi = np.asarray(tri.bounds, dtype=np.float64)
    centres = np.einsum("ksij,sj->ksi", world[..., :3, :3], pieces.centre) + world[..., :3, 3]
    gap = np.linalg.norm(np.maximum(np.maximum(lo - centres, centres - hi), 0.0), axis=-1)
    return np.asarray(np.maximum(gap - pieces.radius, 0.0), dtype=np.float64)


def _near_shapes(
    tri: trimesh.Trimesh,
    mesh_object: Any,
    world: FloatArray,
    pieces: _Pieces,
    near: BoolArray,
    cross: BoolArray,
    deep: BoolArray,
    still: BoolArray,
    certify: bool,
    measure: bool,
) -> tuple[BoolArray, FloatArray]:
    """For the (configuration, shape) entries in ``near`` (in the object's bounding box):
    whether the shape crosses the surface or lies inside (k, S), and, where ``deep[s]`` (the
    shapes of the clearance), its signed distance (k, S; for a crossing shape
    :func:`_depths`; ``inf`` where not measured: outside ``near``, and in ``near`` but not
    in ``cross``, the entries that cannot cross the surface, unless inside; without
    ``measure`` no depth and no distance of a shape inside, 0 and ``-inf``). Only the
    entries in ``cross`` go to fcl's collision test; a shape ``still`` (S,) is checked in
    its first configuration only, the answer copied. ``certify``: a point outside the
    object's convex hull is outside without a query."""
    k, n_shapes = near.shape
    hits = np.zeros((k, n_shapes), dtype=bool)
    signed = np.full((k, n_shapes), np.inf)
    plain = fcl.CollisionRequest()
    request = fcl.DistanceRequest()
    crossing: list[tuple[int, int]] = []
    apart: list[tuple[int, int]] = []
    copies: list[tuple[int, IntArray]] = []
    for s in range(n_shapes):
        rows = np.flatnonzero(near[:, s])
        if pieces.twin[s] >= 0:
            continue
        if still[s] and len(rows) > 1:
            copies.append((s, rows))
            rows = rows[:1]
        obj = fcl.CollisionObject(pieces.geometries[s], fcl.Transform())
        for i in rows:
            if not cross[i, s]:  # cannot cross the surface: apart, not measured yet
                apart.append((int(i), s))
                continue
            _placed(obj, world[i, s])
            if fcl.collide(obj, mesh_object, plain) > 0:
                hits[i, s] = True
                signed[i, s] = 0.0
                if deep[s]:
                    crossing.append((int(i), s))
                continue
            if deep[s]:  # a touching link's distance is not the clearance's
                d = fcl.distance(obj, mesh_object, request, fcl.DistanceResult())
                signed[i, s] = max(d, 0.0)
            apart.append((int(i), s))
    if crossing and measure:
        at = np.array(crossing)
        signed[at[:, 0], at[:, 1]] = _depths(tri, mesh_object, world, pieces, at)
    if apart and tri.is_watertight:
        # apart from the surface, a shape is wholly inside or wholly outside: one point of it
        # (its origin; a mesh's first vertex) decides, if it is in the object's bounding box
        at = np.array(apart)
        anchors = np.array([_anchor(world[i, s], pieces.shapes[s]) for i, s in at]).reshape(-1, 3)
        lo, hi = np.asarray(tri.bounds, dtype=np.float64)
        boxed = np.all((anchors >= lo) & (anchors <= hi), axis=1)
        planes = derived(tri, "hand_hull_planes", _hull_planes) if certify else None
        if planes is not None and boxed.any():  # outside the hull: outside the object
            height = anchors[boxed] @ planes[:, :3].T + planes[:, 3]
            boxed[boxed] = height.max(axis=1) <= _HULL_MARGIN
        inside = np.zeros(len(at), dtype=bool)
        if boxed.any():
            inside[boxed] = _signed_distances(tri, mesh_object, anchors[boxed])[0] < 0.0
        rows, cols = at[inside, 0], at[inside, 1]
        hits[rows, cols] = True
        for i, s in zip(rows, cols, strict=True):
            if measure and deep[s] and not np.isfinite(signed[i, s]):  # cannot cross
                obj = _placed(fcl.CollisionObject(pieces.geometries[s]), world[i, s])
                d = fcl.distance(obj, mesh_object, request, fcl.DistanceResult())
                signed[i, s] = max(d, 0.0)
        signed[rows, cols] = -signed[rows, cols]
    for s, rows in copies:
        hits[rows, s] = hits[rows[0], s]
        signed[rows, s] = signed[rows[0], s]
    for t in np.flatnonzero(pieces.twin >= 0):
        hits[:, t] = hits[:, pieces.twin[t]]
        signed[:, t] = signed[:, pieces.twin[t]]
    return hits, signed


def _anchor(frame: FloatArray, shape: Shape) -> FloatArray:
    """A point of the shape, object frame: its origin, or a mesh's first vertex."""
    local = np.zeros(3) if shape.vertices is None else shape.vertices[0]
    return np.asarray(frame[:3, :3] @ local + frame[:3, 3], dtype=np.float64)


def _depths(
    tri: trimesh.Trimesh, mesh_object: Any, world: FloatArray, pieces: _Pieces, at: IntArray
) -> FloatArray:
    """Minus the penetration depth of each crossing (configuration, shape) in ``at`` (n, 2): a
    sphere's or capsule's radius less the object's signed distance at its centre, or the
    smallest at 9 points along its axis; 0 for the other kinds (python-fcl's mesh distance
    gives no depth: it returns -1, and its contacts' depths are per triangle)."""
    axis = np.linspace(0.0, 1.0, 9)
    points, owner, radii = [], [], []
    for n, (i, s) in enumerate(at):
        segment = pieces.segment(int(s))
        if segment is None:
            continue
        a, b, r = segment
        frame = world[i, s]
        ts = axis if pieces.shapes[s].kind == "capsule" else axis[:1]
        points.append((a + ts[:, None] * (b - a)) @ frame[:3, :3].T + frame[:3, 3])
        owner.append(np.full(len(ts), n))
        radii.append(r)
    out = np.zeros(len(at))
    if points:  # all the points in one query
        signed = _signed_distances(tri, mesh_object, np.concatenate(points))[0]
        rows = np.concatenate(owner)
        depth = np.full(len(at), np.inf)
        np.minimum.at(depth, rows, signed)
        used = np.unique(rows)
        out[used] = np.minimum(depth[used] - np.asarray(radii), 0.0)
    return out


def _bound_clearance(
    mesh_object: Any,
    world: FloatArray,
    pieces: _Pieces,
    done: BoolArray,
    lower: FloatArray,
    clearance: FloatArray,
    still: BoolArray,
) -> None:
    """Lower ``clearance`` (k,) in place to the distances of the shapes not yet measured (not
    ``done``, (S,) or (k, S)), in order of their lower bound, while that bound is below it;
    a shape ``still`` (S,) measured once."""
    todo = ~np.broadcast_to(done, lower.shape)
    request = fcl.DistanceRequest()
    objects: dict[int, Any] = {}
    known: dict[int, float] = {}
    for i in np.flatnonzero(todo.any(axis=1)):
        cols = np.flatnonzero(todo[i])
        for s in cols[np.argsort(lower[i, cols], kind="stable")]:
            if lower[i, s] >= clearance[i]:
                break
            if s in known:
                clearance[i] = min(clearance[i], known[s])
                continue
            if s not in objects:
                objects[s] = fcl.CollisionObject(pieces.geometries[s], fcl.Transform())
            obj = _placed(objects[s], world[i, s])
            d = fcl.distance(obj, mesh_object, request, fcl.DistanceResult())
            if still[s]:
                known[int(s)] = d
            clearance[i] = min(clearance[i], d)


# ----------------------------------------------------------------------------------------------
# against obstacles


def _against_obstacles(
    world: FloatArray, pieces: _Pieces, obstacles: tuple[Plane | Box, ...], prefilter: bool
) -> BoolArray:
    """(k, S) whether each shape overlaps an obstacle (distance below 0)."""
    hits = np.zeros(world.shape[:2], dtype=bool)
    for ob in obstacles:
        if isinstance(ob, Plane):
            hits |= _plane_heights(world, pieces, ob) < 0.0
        else:
            hits |= _box_hits(world, pieces, ob, prefilter)
    return hits


def _plane_heights(world: FloatArray, pieces: _Pieces, plane: Plane) -> FloatArray:
    """(k, S) signed distance of each shape to the half-space below ``plane``: the height of
    its lowest point (its support function along ``-normal``)."""
    out = np.empty(world.shape[:2])
    for s, shape in enumerate(pieces.shapes):
        rot, origin = world[:, s, :3, :3], world[:, s, :3, 3]
        h0 = (origin - plane.point) @ plane.normal
        m = np.einsum("kji,j->ki", rot, plane.normal)  # the normal in the shape's frame
        size = shape.size
        if shape.kind == "sphere":
            out[:, s] = h0 - size[0]
        elif shape.kind == "capsule":
            out[:, s] = h0 - 0.5 * size[1] * np.abs(m[:, 2]) - size[0]
        elif shape.kind == "box":
            out[:, s] = h0 - np.abs(m) @ np.asarray(size)
        elif shape.kind == "cylinder":
            side = np.sqrt(np.maximum(0.0, 1.0 - m[:, 2] ** 2))
            out[:, s] = h0 - 0.5 * size[1] * np.abs(m[:, 2]) - size[0] * side
        else:
            assert shape.vertices is not None
            out[:, s] = h0 + (m @ shape.vertices.T).min(axis=1)
    return out


def _box_hits(world: FloatArray, pieces: _Pieces, box: Box, prefilter: bool) -> BoolArray:
    """(k, S) whether each shape overlaps ``box``."""
    k, n_shapes = world.shape[:2]
    hits = np.zeros((k, n_shapes), dtype=bool)
    solid = fcl.CollisionObject(fcl.Box(*box.extents), fcl.Transform(box.center))
    request = fcl.CollisionRequest()
    half = 0.5 * box.extents
    for s in range(n_shapes):
        segment = pieces.segment(s)
        frames = world[:, s]
        if segment is not None:
            a, b, r = segment
            d = capsule_obstacle_distances(_points(frames, a), _points(frames, b), r, (box,))
            hits[:, s] = d[:, 0] < 0.0
            continue
        rows = np.arange(k)
        if prefilter:
            centre = _points(frames, pieces.centre[s])
            gap = np.linalg.norm(np.maximum(np.abs(centre - box.center) - half, 0.0), axis=1)
            rows = np.flatnonzero(gap <= pieces.radius[s])
        obj = fcl.CollisionObject(pieces.geometries[s], fcl.Transform())
        for i in rows:
            hits[i, s] = fcl.collide(_placed(obj, frames[i]), solid, request) > 0
    return hits


# ----------------------------------------------------------------------------------------------
# against itself


def _against_self(
    world: FloatArray,
    pieces: _Pieces,
    skip: set[tuple[int, int]],
    n_links: int,
    prefilter: bool,
) -> BoolArray:
    """(k, L, L) symmetric: whether links overlap (a shape of one with a shape of the other).
    With ``prefilter`` a pair of shapes that both keep their pose in every configuration is
    checked in the first only."""
    k = world.shape[0]
    still = _constant(world) if prefilter else np.zeros(world.shape[1], dtype=bool)
    out = np.zeros((k, n_links, n_links), dtype=bool)
    links = pieces.links
    pairs = [
        (a, b)
        for a in range(len(links))
        for b in range(a + 1, len(links))
        if links[a] != links[b]
        and (min(links[a], links[b]), max(links[a], links[b])) not in skip
        and pieces.twin[a] < 0
        and pieces.twin[b] < 0  # a twin's pairs are its original's
    ]
    segments = [pieces.segment(s) for s in range(len(links))]
    analytic = [(a, b) for a, b in pairs if segments[a] is not None and segments[b] is not None]
    general = [(a, b) for a, b in pairs if segments[a] is None or segments[b] is None]
    fixed = [(a, b) for a, b in analytic if still[a] and still[b]]
    moving = [(a, b) for a, b in analytic if not (still[a] and still[b])]
    hits = np.zeros((k, len(pairs)), dtype=bool)
    if fixed and k:
        hits[:, : len(fixed)] = _segment_hits(world[:1], segments, fixed)
    if moving:
        hits[:, len(fixed) : len(analytic)] = _segment_hits(world, segments, moving)
    if general:
        hits[:, len(analytic) :] = _fcl_pair_hits(world, pieces, general, prefilter, still)
    for p, (a, b) in enumerate(fixed + moving + general):
        out[:, links[a], links[b]] |= hits[:, p]
        out[:, links[b], links[a]] |= hits[:, p]
    return out


def _segment_hits(
    world: FloatArray,
    segments: list[tuple[FloatArray, FloatArray, float] | None],
    pairs: list[tuple[int, int]],
) -> BoolArray:
    """(k, P) whether the spheres and capsules of each pair overlap (exact segment distance
    below the sum of the radii)."""
    ends0 = np.empty((*world.shape[:2], 3))
    ends1 = np.empty((*world.shape[:2], 3))
    radius = np.zeros(world.shape[1])
    for s, segment in enumerate(segments):
        if segment is not None:
            ends0[:, s] = _points(world[:, s], segment[0])
            ends1[:, s] = _points(world[:, s], segment[1])
            radius[s] = segment[2]
    a = np.array([p[0] for p in pairs])
    b = np.array([p[1] for p in pairs])
    d = segment_distances(ends0[:, a], ends1[:, a], ends0[:, b], ends1[:, b])
    return np.asarray(d - radius[a] - radius[b] < 0.0, dtype=bool)


def _fcl_pair_hits(
    world: FloatArray,
    pieces: _Pieces,
    pairs: list[tuple[int, int]],
    prefilter: bool,
    still: BoolArray,
) -> BoolArray:
    """(k, P) whether the shapes of each pair overlap, by fcl (bounding spheres first; a pair
    of shapes ``still`` (S,) in its first configuration only, the answer copied)."""
    k = world.shape[0]
    hits = np.zeros((k, len(pairs)), dtype=bool)
    centres = np.einsum("ksij,sj->ksi", world[..., :3, :3], pieces.centre) + world[..., :3, 3]
    objects = [fcl.CollisionObject(g, fcl.Transform()) for g in pieces.geometries]
    request = fcl.CollisionRequest()
    for p, (a, b) in enumerate(pairs):
        rows = np.arange(k)
        if prefilter:
            gap = np.linalg.norm(centres[:, a] - centres[:, b], axis=1)
            rows = np.flatnonzero(gap <= pieces.radius[a] + pieces.radius[b])
        for i in rows[:1] if still[a] and still[b] else rows:
            oa = _placed(objects[a], world[i, a])
            ob = _placed(objects[b], world[i, b])
            hits[i, p] = fcl.collide(oa, ob, request) > 0
        if still[a] and still[b] and len(rows):
            hits[rows, p] = hits[rows[0], p]
    return hits
