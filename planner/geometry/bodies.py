"""The bodies of a mesh: its connected parts, and which of them overlap.

Robot links exported from CAD or Blender often hold several bodies in one file (a housing and
its screws, a finger pad glued on a link, primitives stacked into a shape). The planner treats
the merged mesh as one rigid object; :mod:`planner.geometry.mesh` uses this module to say how many
bodies were merged and which of them overlap or touch, because then the merged surface is not the
object's boundary: part of it lies inside the object, the enclosed volume counts the overlap
twice and the centre of mass is weighted towards it.

Two bodies overlap when their surfaces meet (an fcl BVH collision test of the two triangle sets)
or when one lies inside the other (the generalised winding number of its vertices with respect
to the other body's triangles is at least 1/2 in magnitude). Only pairs whose axis-aligned
bounding boxes intersect are tested.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import fcl
import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError

from planner._types import BoolArray, FloatArray, IntArray
from planner.geometry._meshcache import derived

#: At most this many bounding-box-overlapping pairs are tested (the rest are reported untested).
MAX_PAIRS = 2000

#: Vertices of a body tested for lying inside another one.
_PROBES = 8

#: Point-triangle pairs per block of :func:`winding_numbers` (about 25 arrays of 8 bytes each).
_BLOCK = 100_000

#: Point-triangle pairs :func:`buried` evaluates at most per call (about 60 ns each).
BURIED_BUDGET = 5_000_000

#: A point whose winding number with respect to another body is at least this is inside that
#: body or on its surface (1/2 on the surface: sandwiched between touching bodies).
_INSIDE = 0.5 - 1e-6


@dataclass(frozen=True)
class Bodies:
    """The connected parts of a triangle mesh.

    Attributes
    ----------
    count : int
        Number of bodies (sets of faces connected through shared vertices).
    labels : (F,) int
        Body index of each face, in ``[0, count)``; bodies are numbered by their first face.
    """

    count: int
    labels: IntArray


def split_bodies(faces: IntArray, n_vertices: int) -> Bodies:
    """The bodies of a mesh: faces connected through shared vertices.

    Parameters
    ----------
    faces : (F, 3) int
        Vertex indices of each triangle, in ``[0, n_vertices)``.
    n_vertices : int
        Number of vertices.

    Returns
    -------
    Bodies
    """
    f = np.asarray(faces, dtype=np.intp)
    rows = np.concatenate([f[:, 0], f[:, 1]])
    cols = np.concatenate([f[:, 1], f[:, 2]])
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_vertices, n_vertices))
    _, vertex_labels = connected_components(graph, directed=False)
    raw = vertex_labels[f[:, 0]]
    # number the bodies by their first face, so the numbering follows the file
    _, first = np.unique(raw, return_index=True)
    order = np.argsort(first)
    renumber = np.empty(len(order), dtype=np.intp)
    renumber[np.unique(raw)[order]] = np.arange(len(order))
    return Bodies(count=len(order), labels=renumber[raw])


def winding_numbers(points: FloatArray, triangles: FloatArray) -> FloatArray:
    """Generalised winding numbers of ``points`` with respect to a triangle set.

    The sum of the signed solid angles of the triangles seen from each point, over 4 pi
    (van Oosterom and Strackee's formula): +-1 inside a closed, consistently wound surface, 0
    outside, +-1/2 on the surface, in between near holes. Vectorised over blocks of points and
    triangles.

    Parameters
    ----------
    points : (n, 3) float, metres
    triangles : (T, 3, 3) float, metres

    Returns
    -------
    (n,) float
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    out = np.zeros(len(pts), dtype=np.float64)
    if len(tri) == 0:
        return out
    # coordinates as separate (T,) arrays: plain elementwise arithmetic on (b, T) blocks small
    # enough to stay in cache is several times faster than einsum over 3-vectors
    ax0, ay0, az0, bx0, by0, bz0, cx0, cy0, cz0 = (
        np.ascontiguousarray(tri[:, k, d]) for k in range(3) for d in range(3)
    )
    block = max(1, _BLOCK // len(tri))
    for start in range(0, len(pts), block):
        p = pts[start : start + block]
        px, py, pz = p[:, 0:1], p[:, 1:2], p[:, 2:3]
        ax, ay, az = ax0 - px, ay0 - py, az0 - pz
        bx, by, bz = bx0 - px, by0 - py, bz0 - pz
        cx, cy, cz = cx0 - px, cy0 - py, cz0 - pz
        la = np.sqrt(ax * ax + ay * ay + az * az)
        lb = np.sqrt(bx * bx + by * by + bz * bz)
        lc = np.sqrt(cx * cx + cy * cy + cz * cz)
        det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
        den = (
            la * lb * lc
            + (ax * bx + ay * by + az * bz) * lc
            + (ax * cx + ay * cy + az * cz) * lb
            + (bx * cx + by * cy + bz * cz) * la
        )
        out[start : start + block] = np.arctan2(det, den).sum(axis=1) / (2.0 * np.pi)
    return out


def overlapping_pairs(
    vertices: FloatArray, faces: IntArray, bodies: Bodies
) -> tuple[list[tuple[int, int]], int]:
    """Pairs of bodies that overlap or touch.

    Parameters
    ----------
    vertices : (V, 3) float, metres
    faces : (F, 3) int
    bodies : Bodies
        The bodies of ``faces`` (:func:`split_bodies`).

    Returns
    -------
    pairs : list of (int, int)
        Body indices ``(i, j)``, ``i < j``, of the pairs found to overlap or touch.
    untested : int
        Pairs with intersecting bounding boxes left untested (beyond :data:`MAX_PAIRS`).
    """
    if bodies.count < 2:
        return [], 0
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.intp)
    order = np.argsort(bodies.labels, kind="stable")
    starts = np.searchsorted(bodies.labels[order], np.arange(bodies.count + 1))
    members = [order[starts[k] : starts[k + 1]] for k in range(bodies.count)]
    points = v[f]  # (F, 3, 3)
    lo = np.array([points[m].reshape(-1, 3).min(axis=0) for m in members])
    hi = np.array([points[m].reshape(-1, 3).max(axis=0) for m in members])
    boxes_meet = np.all(
        (lo[:, None, :] <= hi[None, :, :]) & (lo[None, :, :] <= hi[:, None, :]), axis=2
    )
    i_idx, j_idx = np.nonzero(np.triu(boxes_meet, k=1))
    untested = max(0, len(i_idx) - MAX_PAIRS)
    objects: dict[int, fcl.CollisionObject] = {}

    def collision_object(k: int) -> fcl.CollisionObject:
        if k not in objects:
            tri = f[members[k]]
            used, local = np.unique(tri, return_inverse=True)
            bvh = fcl.BVHModel()
            bvh.beginModel(len(used), len(tri))
            bvh.addSubModel(np.ascontiguousarray(v[used]), local.reshape(-1, 3).astype(np.int64))
            bvh.endModel()
            objects[k] = fcl.CollisionObject(bvh, fcl.Transform())
        return objects[k]

    def inside(a: int, b: int) -> bool:
        corners = np.unique(f[members[a]])
        probes = v[
            corners[np.linspace(0, len(corners) - 1, min(_PROBES, len(corners))).astype(int)]
        ]
        w = np.abs(winding_numbers(probes, points[members[b]]))
        return bool(np.count_nonzero(w >= 0.5) * 2 > len(probes))

    found = []
    request = fcl.CollisionRequest()
    for i, j in zip(i_idx[:MAX_PAIRS].tolist(), j_idx[:MAX_PAIRS].tolist(), strict=True):
        result = fcl.CollisionResult()
        meet = fcl.collide(collision_object(i), collision_object(j), request, result) > 0
        if meet or inside(i, j) or inside(j, i):
            found.append((i, j))
    return found, untested


@dataclass(frozen=True)
class BodyIndex:
    """The bodies of a mesh and which of them overlap (built once per mesh by the planner).

    Attributes
    ----------
    bodies : Bodies
    vertex_body : (V,) int
        Body of each vertex.
    pairs : tuple of (int, int)
        Bodies that overlap or touch (:func:`overlapping_pairs`).
    untested : int
        Pairs with intersecting bounding boxes left untested.
    hulls : dict of int to (H, 4) float
        For each body in a pair: the facet planes of its convex hull (unit outward normal and
        offset, ``n . x + d <= 0`` inside); missing where qhull fails (a flat body).
    convex : frozenset of int
        Bodies in a pair that are closed and fill their hull (volume within 1e-6 of it): inside
        the hull is inside the body.
    """

    bodies: Bodies
    vertex_body: IntArray
    pairs: tuple[tuple[int, int], ...]
    untested: int
    hulls: dict[int, FloatArray] = field(default_factory=dict)
    convex: frozenset[int] = frozenset()


def body_index(vertices: FloatArray, faces: IntArray) -> BodyIndex:
    """:class:`BodyIndex` of a mesh: ``vertices`` (V, 3) metres, ``faces`` (F, 3) int."""
    f = np.asarray(faces, dtype=np.intp)
    parts = split_bodies(f, len(vertices))
    vertex_body = np.zeros(len(vertices), dtype=np.intp)
    vertex_body[f.ravel()] = np.repeat(parts.labels, 3)
    pairs, untested = overlapping_pairs(vertices, f, parts)
    v = np.asarray(vertices, dtype=np.float64)
    hulls: dict[int, FloatArray] = {}
    convex = set()
    for k in sorted({b for pair in pairs for b in pair}):
        tri = f[parts.labels == k]
        # the one qhull call outside wrench space (geometry may not import planner.closure,
        # where the wrapper of every wrench hull lives): the exact 3D hull of a body's vertices;
        # a body qhull cannot hull is left out of the convexity test
        try:
            hull = ConvexHull(v[np.unique(tri)])
        except (QhullError, ValueError):
            continue
        hulls[k] = np.asarray(hull.equations, dtype=np.float64)
        edges = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        corners = v[tri]
        volume = abs(
            float(
                np.einsum("ij,ij->i", corners[:, 0], np.cross(corners[:, 1], corners[:, 2])).sum()
            )
            / 6.0
        )
        if np.all(counts == 2) and volume >= (1.0 - 1e-6) * float(hull.volume):
            convex.add(k)
    return BodyIndex(parts, vertex_body, tuple(pairs), untested, hulls, frozenset(convex))


def mesh_bodies(mesh: trimesh.Trimesh) -> BodyIndex:
    """:func:`body_index` of a trimesh mesh, computed once per mesh content (the loader's
    warnings and every plan on the mesh share it)."""
    return derived(
        mesh, "bodies", lambda m: body_index(np.asarray(m.vertices), np.asarray(m.faces))
    )


def buried(
    index: BodyIndex,
    triangles: FloatArray,
    points: FloatArray,
    owner: IntArray,
    budget: int = BURIED_BUDGET,
) -> tuple[BoolArray, int]:
    """Which surface points lie inside (or on the surface of) another body of the mesh.

    Such a point is part of the merged surface but not of the object's boundary: a finger
    cannot touch it. Only bodies that overlap the point's own body are asked, and only for
    points inside their bounding box.

    Parameters
    ----------
    index : BodyIndex
    triangles : (F, 3, 3) float, metres
        The mesh's triangles, in the order of ``index.bodies.labels``.
    points : (n, 3) float, metres
        Points on the surface.
    owner : (n,) int
        The body each point lies on.
    budget : int
        Point-triangle pairs to evaluate at most; points past it are left unchecked.

    Returns
    -------
    mask : (n,) bool
        True where the point is inside or on another body.
    unchecked : int
        Points that needed a check the budget did not allow (counted as not buried).
    """
    pts = np.asarray(points, dtype=np.float64)
    mask = np.zeros(len(pts), dtype=bool)
    if not index.pairs or len(pts) == 0:
        return mask, 0
    tri = np.asarray(triangles, dtype=np.float64)
    labels = index.bodies.labels
    unchecked = np.zeros(len(pts), dtype=bool)
    spent = 0
    for i, j in index.pairs:
        for mine, other in ((i, j), (j, i)):
            theirs = tri[labels == other]
            lo = theirs.reshape(-1, 3).min(axis=0)
            hi = theirs.reshape(-1, 3).max(axis=0)
            pad = 1e-9 * max(1.0, float(np.abs(hi - lo).max()))
            ask = np.flatnonzero(
                (owner == mine) & ~mask & np.all((pts >= lo - pad) & (pts <= hi + pad), axis=1)
            )
            planes = index.hulls.get(other)
            if planes is not None and len(ask):
                # outside the other body's hull is outside the body; inside the hull of a
                # convex body is inside it (on its surface included)
                height = (pts[ask] @ planes[:, :3].T + planes[:, 3]).max(axis=1)
                in_hull = height <= pad
                if other in index.convex:
                    mask[ask[in_hull]] = True
                    continue
                ask = ask[in_hull]
            if len(ask) == 0:
                continue
            affordable = max(0, (budget - spent) // len(theirs))
            if affordable < len(ask):
                unchecked[ask[affordable:]] = True
                ask = ask[:affordable]
            spent += len(ask) * len(theirs)
            if len(ask):
                w = np.abs(winding_numbers(pts[ask], theirs))
                mask[ask[w >= _INSIDE]] = True
    return mask, int(np.count_nonzero(unchecked & ~mask))
