"""Where a hand's search starts: wrist poses from approach directions around the object,
pre-shapes that open the hand, and the fingers closed until their tips touch (GraspIt!'s
"auto grasp").

Everything here is vectorised over ``k`` wrist samples and reads the hand only through its
joints' limits and :func:`planner.fingertip_centres`, so it applies to any model:

* **The hand's closing.** A joint whose neutral value (:meth:`Hand.neutral`) lies within a
  quarter of its range from a limit is a *flexion*: the hand closes by moving it to the other
  limit. Any other joint (an abduction, centred at neutral) is a *spread*: it keeps the value
  the pre-shape gives it while the hand closes.
* **Grasp centre and approach axis** (the hand's root frame): the centroid of the fingertips
  with every flexion half way, and the direction from the centroid of the shapes fixed to the
  root (the palm) to it. A wrist sample puts the approach axis along the inward normal of a
  seeded surface candidate, turned by a random roll about it, with the grasp centre a random
  depth inside the surface there.
* **Pre-shape.** Each sample opens the flexions to at most a fifth of their closing travel and
  sets each spread within +-15 % of its range about neutral; the closing goes to between 70 %
  and 100 % of each flexion's travel (seeded).
* **Closing.** Each finger moves along the straight line in joint space from the pre-shape to
  the closed shape; its tip stops at the first of ``steps`` positions whose (rough) signed
  distance to the surface is below its radius: the nearest candidate's point and normal
  decide the side. The touching candidate is then the one whose tip centre (point plus radius
  times normal) is nearest, and the search places the tip there exactly by inverse
  kinematics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from planner._types import BoolArray, FloatArray, IntArray
from planner.geometry.collision import Box, Plane
from planner.hands.kinematics import fingertip_centres, forward_kinematics
from planner.hands.model import Hand

#: a joint within this fraction of its range from a limit at neutral is a flexion
FLEXION_FRACTION = 0.25
#: how far the pre-shape opens a flexion (fraction of its travel from neutral), at most
OPEN_FRACTION = 0.2
#: the spread joints' pre-shape: within this fraction of their range about neutral
SPREAD_FRACTION = 0.15
#: the closed shape: between this fraction and all of each flexion's travel
CLOSE_FRACTION = 0.7


@dataclass(frozen=True, eq=False)
class Closing:
    """How a hand opens and closes (root frame, metres, radians).

    Attributes
    ----------
    flexion : (dof,) bool
        The joints that close the hand.
    closed : (dof,) float
        Each flexion's closing limit (neutral for a spread).
    centre : (3,) float
        The grasp centre in the root frame.
    axis : (3,) float
        The unit approach axis in the root frame.
    palm : (p, 3) float
        Points on the shapes fixed to the root (a box's corners, centre and face centres; a
        sphere's, capsule's or cylinder's centre and axis ends), root frame.
    """

    flexion: BoolArray
    closed: FloatArray
    centre: FloatArray
    axis: FloatArray
    palm: FloatArray


def hand_closing(hand: Hand) -> Closing:
    """The :class:`Closing` of ``hand`` (module docstring)."""
    lo, hi, neutral = hand.lower, hand.upper, hand.neutral()
    span = np.maximum(hi - lo, 1e-12)
    near_lo = (neutral - lo) <= FLEXION_FRACTION * span
    near_hi = (hi - neutral) <= FLEXION_FRACTION * span
    flexion = np.asarray(near_lo | near_hi, dtype=bool)
    closed = np.where(flexion, np.where(neutral - lo <= hi - neutral, hi, lo), neutral)
    half = np.where(flexion, 0.5 * (neutral + closed), neutral)
    tips = np.array([fingertip_centres(hand, f.name, half)[0] for f in hand.fingers])
    centre = tips.mean(axis=0)
    palm = _root_points(hand)
    base = palm.mean(axis=0) if len(palm) else np.zeros(3)
    axis = centre - base
    norm = float(np.linalg.norm(axis))
    axis = axis / norm if norm > 1e-9 else np.array([0.0, 0.0, 1.0])
    return Closing(flexion, closed, centre, axis, palm)


def _root_points(hand: Hand) -> FloatArray:
    """(p, 3) points on the collision shapes of the links fixed to the root, root frame."""
    frames = forward_kinematics(hand, hand.neutral()[None, :])[0]
    out: list[FloatArray] = []
    for i, link in enumerate(hand.links):
        if link.joint >= 0:
            continue
        for shape in link.shapes:
            pose = frames[i] @ shape.pose
            if shape.kind == "box":
                grid = np.stack(
                    np.meshgrid(*[(-h, 0.0, h) for h in shape.size], indexing="ij"), -1
                ).reshape(-1, 3)
                local = grid
            elif shape.kind in ("capsule", "cylinder"):
                half = 0.5 * float(shape.size[1])
                local = np.array([[0.0, 0.0, -half], [0.0, 0.0, 0.0], [0.0, 0.0, half]])
            else:
                local = np.zeros((1, 3))
            out.append(local @ pose[:3, :3].T + pose[:3, 3])
    return np.vstack(out) if out else np.zeros((0, 3))


def _rotation_between(a: FloatArray, b: FloatArray) -> FloatArray:
    """(k, 3, 3) rotations taking the unit vector ``a`` (3,) to each unit row of ``b`` (k, 3)."""
    v = np.cross(a, b)
    c = b @ a
    k = len(b)
    skew = np.zeros((k, 3, 3))
    skew[:, 0, 1], skew[:, 0, 2] = -v[:, 2], v[:, 1]
    skew[:, 1, 0], skew[:, 1, 2] = v[:, 2], -v[:, 0]
    skew[:, 2, 0], skew[:, 2, 1] = -v[:, 1], v[:, 0]
    out = np.eye(3) + skew + (skew @ skew) / np.maximum(1.0 + c, 1e-12)[:, None, None]
    flip = c < -1.0 + 1e-9  # opposite: a half turn about any axis normal to a
    if flip.any():
        perp = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(a, [0.0, 1.0, 0.0])
        perp /= np.linalg.norm(perp)
        out[flip] = 2.0 * np.outer(perp, perp) - np.eye(3)
    return out


def rotations_about(axes: FloatArray, angles: FloatArray) -> FloatArray:
    """(k, 3, 3) rotations by ``angles`` (k,) radians about unit ``axes`` (k, 3)."""
    k = len(axes)
    skew = np.zeros((k, 3, 3))
    x, y, z = axes[:, 0], axes[:, 1], axes[:, 2]
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -z, y, -x
    skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = z, -y, x
    s = np.sin(angles)[:, None, None]
    c = (1.0 - np.cos(angles))[:, None, None]
    return np.asarray(np.eye(3) + s * skew + c * (skew @ skew))


def wrist_samples(
    closing: Closing,
    pts: FloatArray,
    nrm: FloatArray,
    pool: IntArray,
    rng: np.random.Generator,
    k: int,
    depth: float,
) -> tuple[FloatArray, IntArray]:
    """``k`` seeded wrist poses (k, 4, 4), object frame: each aims the approach axis along the
    inward normal of a candidate drawn from ``pool`` (its row is returned, (k,)), with a
    random roll about it and the grasp centre at a random depth in ``[0, depth]`` metres
    inside the surface."""
    aim = pool[rng.integers(0, len(pool), k)]
    inward = -nrm[aim]
    rot = rotations_about(inward, rng.uniform(0.0, 2.0 * np.pi, k)) @ _rotation_between(
        closing.axis, inward
    )
    centre = pts[aim] + inward * rng.uniform(0.0, depth, k)[:, None]
    out = np.zeros((k, 4, 4))
    out[:, :3, :3] = rot
    out[:, :3, 3] = centre - rot @ closing.centre
    out[:, 3, 3] = 1.0
    return out, np.asarray(aim, dtype=np.intp)


def preshapes(
    hand: Hand, closing: Closing, rng: np.random.Generator, k: int
) -> tuple[FloatArray, FloatArray]:
    """``k`` seeded pre-shapes (k, dof) and closed shapes (k, dof), radians (module
    docstring), within the joints' limits."""
    lo, hi, neutral = hand.lower, hand.upper, hand.neutral()
    travel = closing.closed - neutral
    u = rng.uniform(size=(k, hand.dof))
    v = rng.uniform(size=(k, hand.dof))
    spread = neutral + SPREAD_FRACTION * (2.0 * u - 1.0) * (hi - lo)
    opened = np.where(closing.flexion, neutral + OPEN_FRACTION * u * travel, spread)
    shut = np.where(
        closing.flexion, neutral + (CLOSE_FRACTION + (1 - CLOSE_FRACTION) * v) * travel, spread
    )
    return np.clip(opened, lo, hi), np.clip(shut, lo, hi)


def rough_signed_distance(
    tree: cKDTree, pts: FloatArray, nrm: FloatArray, x: FloatArray
) -> tuple[FloatArray, IntArray]:
    """(n,) the distance from each point ``x`` (n, 3) to its nearest candidate, negative when
    it lies behind that candidate's normal (a rough signed distance to the surface, metres),
    and that candidate (n,)."""
    d, j = tree.query(x)
    j = np.asarray(j, dtype=np.intp)
    side = np.einsum("ij,ij->i", x - pts[j], nrm[j])
    return np.where(side >= 0.0, d, -d), j


def clear_wrists(
    closing: Closing,
    wrists: FloatArray,
    tree: cKDTree,
    pts: FloatArray,
    nrm: FloatArray,
    obstacles: tuple[Plane | Box, ...],
) -> BoolArray:
    """(k,) bool: the palm (the shapes fixed to the root) of each wrist (k, 4, 4) is outside the
    object (rough signed distance of its points) and above every plane (a quick filter before
    the fingers close; the whole hand is checked later)."""
    if not len(closing.palm):
        return np.ones(len(wrists), dtype=bool)
    world = np.einsum("kij,pj->kpi", wrists[:, :3, :3], closing.palm) + wrists[:, None, :3, 3]
    flat = world.reshape(-1, 3)
    sd, _ = rough_signed_distance(tree, pts, nrm, flat)
    ok = (sd.reshape(len(wrists), -1) > 0.0).all(axis=1)
    for o in obstacles:
        if isinstance(o, Plane):
            height = (world - np.asarray(o.point)) @ np.asarray(o.normal)
            ok &= (height > 0.0).all(axis=1)
    return np.asarray(ok, dtype=bool)


def close_fingers(
    hand: Hand,
    wrists: FloatArray,
    opened: FloatArray,
    shut: FloatArray,
    tree: cKDTree,
    pts: FloatArray,
    nrm: FloatArray,
    tip_trees: list[cKDTree],
    steps: int,
) -> tuple[FloatArray, IntArray]:
    """Close every finger of each of ``k`` samples (wrists (k, 4, 4), pre-shapes and closed
    shapes (k, dof)) until its tip touches the surface. ``tree``: the candidates' points
    ``pts`` (C, 3) with normals ``nrm`` (C, 3); ``tip_trees``: per finger, their tip centres
    (``pts + radius * nrm``).

    Returns
    -------
    q : (k, dof) float
        Each finger where it stopped (at its first touching step, or closed).
    rows : (k, n_fingers) int
        The candidate nearest the touching tip's centre (by point + radius * normal), -1 for a
        finger that closed without touching (or touched already in the pre-shape).
    """
    k = len(wrists)
    t = np.linspace(0.0, 1.0, steps)
    path = opened[:, None, :] + t[None, :, None] * (shut - opened)[:, None, :]  # (k, T, dof)
    q = shut.copy()
    rows = np.full((k, len(hand.fingers)), -1, dtype=np.intp)
    for fi, finger in enumerate(hand.fingers):
        r = finger.tip.radius
        centres = fingertip_centres(hand, finger.name, path.reshape(-1, hand.dof))
        world = (
            np.einsum("kij,ktj->kti", wrists[:, :3, :3], centres.reshape(k, steps, 3))
            + wrists[:, None, :3, 3]
        )
        sd, _ = rough_signed_distance(tree, pts, nrm, world.reshape(-1, 3))
        hit = (sd.reshape(k, steps) - r) <= 0.0
        first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
        touched = np.flatnonzero(first > 0)
        cols = np.array([hand.joint_index(n) for n in finger.joints], dtype=np.intp)
        q[np.ix_(touched, cols)] = path[touched, first[touched]][:, cols]
        if len(touched):
            tips = world[touched, first[touched]]
            _, near = tip_trees[fi].query(tips)
            rows[touched, fi] = near
    return q, rows
