"""The hand-aware stages of :func:`planner.plan`: the fixed contacts from the placed
fingertips, and for each force-closure candidate whether the hand's own n-th finger reaches it
(inverse kinematics within the joint limits) with no link of the hand in the object, an
obstacle or another link.

A candidate contact ``p`` with outward normal ``n`` is reached when the n-th fingertip's centre
can be put at ``p + r n`` (``r`` its radius) within :data:`planner.hands.IK_TOLERANCE`; the hand
in that configuration is then checked whole (:func:`planner.hands.check_hand`): every placed
fingertip and the n-th one may touch the object at their contacts, nothing else may.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner._types import BoolArray, FloatArray
from planner.errors import InputError
from planner.geometry.collision import Box, Plane
from planner.geometry.contacts import SNAP_FRACTION, snap_contacts
from planner.geometry.mesh import MeshInfo
from planner.hands.collision import HandCollisionOptions, HandCollisionReport, check_hand
from planner.hands.kinematics import forward_kinematics, solve_ik
from planner.hands.pose import HandPose, link_shapes, skipped_pairs, touching_spheres


def hand_contacts(
    info: MeshInfo, pose: HandPose, nth: str, snap_tolerance: float | None
) -> FloatArray:
    """(k, 6) the fixed contacts (position; outward normal) under the fingertips placed when
    ``nth`` is planned (at least 3): :func:`fingertip_contacts`."""
    names = pose.placed(nth)
    if len(names) < 3:
        raise InputError(
            "hand.touching",
            f"expected at least 3 placed fingers besides {nth!r}; got {list(names)}",
        )
    return fingertip_contacts(info, pose, names, snap_tolerance)


def fingertip_contacts(
    info: MeshInfo, pose: HandPose, names: Sequence[str], snap_tolerance: float | None
) -> FloatArray:
    """(k, 6) the contacts (position; outward normal) under the named fingertips: each
    fingertip sphere's nearest surface point, which must lie a radius from its centre within
    the snap tolerance (an InputError on field ``hand.<finger>`` otherwise)."""
    centres, radii = pose.fingertips(names)
    diag = float(np.linalg.norm(info.extents))
    tol = SNAP_FRACTION * diag if snap_tolerance is None else float(snap_tolerance)
    reach = float(np.max(radii)) + tol
    snapped = snap_contacts(info, centres, tolerance=reach * 4.0, min_contacts=2)
    rows = []
    for name, c, r, fixed in zip(names, centres, radii, snapped, strict=True):
        gap = fixed.distance_moved - r
        inside = float((c - fixed.position) @ fixed.normal) < 0.0
        if inside or abs(gap) > tol:
            where = "inside the object" if inside else f"{gap:.4g} m from touching it"
            raise InputError(
                f"hand.{name}",
                f"expected the {name!r} fingertip (radius {r:.4g} m) touching the surface within "
                f"{tol:.4g} m; its centre is {fixed.distance_moved:.4g} m from the surface, "
                f"{where}",
            )
        rows.append(np.concatenate([fixed.position, fixed.normal]))
    return np.array(rows)


def check_pose(
    info: MeshInfo,
    pose: HandPose,
    q: FloatArray,
    touching: Sequence[str],
    obstacles: Sequence[Plane | Box] = (),
    colliding_clearance: bool = True,
) -> HandCollisionReport:
    """The whole hand at the wrist of ``pose`` in each configuration ``q`` (k, dof), the
    fingertips of the ``touching`` fingers allowed at their contacts
    (:func:`planner.hands.check_hand`, the link pairs of :func:`skipped_pairs` skipped;
    ``colliding_clearance`` as in :class:`planner.hands.HandCollisionOptions`)."""
    hand = pose.hand
    return check_hand(
        link_shapes(hand),
        forward_kinematics(hand, q, pose.wrist),
        info,
        obstacles,
        touching=touching_spheres(hand, touching),
        skip_pairs=skipped_pairs(hand),
        options=HandCollisionOptions(colliding_clearance=colliding_clearance),
    )


def hand_clear(
    info: MeshInfo, pose: HandPose, names: Sequence[str], obstacles: Sequence[Plane | Box] = ()
) -> tuple[bool, float]:
    """Whether the hand as ``pose`` places it is free (the named fingertips may touch the object
    at their contacts, nothing else may touch it, an obstacle or another link) and its
    clearance, metres (the smallest distance from a link not touching to the object)."""
    report = check_pose(info, pose, pose.q[None, :], names, obstacles)
    return bool(report.free[0]), float(report.clearance[0])


@dataclass(frozen=True, eq=False)
class HandReach:
    """The n-th finger over the feasible candidates (f of them): ``reached`` (f,) bool, its
    fingertip put there by inverse kinematics within the joint limits; ``free`` (f,) bool,
    reached with no link in collision; ``clearance`` (f,) metres (the smallest distance of a
    link that does not touch to the object where free; 0 where reached but colliding, not
    measured; ``inf`` where not reached); ``q`` (f, dof) the hand's configuration (the best
    found where not reached); ``joints`` the n-th finger's joint names."""

    joints: tuple[str, ...]
    reached: BoolArray
    free: BoolArray
    clearance: FloatArray
    q: FloatArray

    def finger_joints(self, row: int, pose: HandPose) -> dict[str, float]:
        """The n-th finger's joint values of feasible candidate ``row``, by name."""
        hand = pose.hand
        return {n: float(self.q[row, hand.joint_index(n)]) for n in self.joints}


def hand_reach(
    info: MeshInfo,
    pose: HandPose,
    nth: str,
    points: FloatArray,
    normals: FloatArray,
    obstacles: Sequence[Plane | Box],
    seed: int,
    warnings: list[str],
) -> HandReach:
    """Reach and whole-hand collisions of the n-th finger at (f, 3) ``points`` with outward
    unit ``normals`` (the feasible candidates), the other fingers as ``pose`` places them."""
    hand = pose.hand
    finger = hand.finger(nth)
    n = len(points)
    q = np.tile(pose.q, (n, 1))
    reached = np.zeros(n, dtype=bool)
    free = np.zeros(n, dtype=bool)
    clearance = np.full(n, np.inf)
    if n:
        targets = points + finger.tip.radius * normals
        ik = solve_ik(hand, nth, targets, base=pose.q, wrist=pose.wrist, rng_seed=seed)
        q, reached = np.array(ik.q), np.array(ik.converged)
    rows = np.flatnonzero(reached)
    if len(rows):
        # the clearance of a configuration that collides is not kept: not measured
        report = check_pose(info, pose, q[rows], (*pose.placed(nth), nth), obstacles, False)
        free[rows] = report.free
        clearance[rows] = report.clearance
    if n and not len(rows):
        warnings.append(f"finger {nth!r} reaches none of the {n} force-closure candidates")
    elif len(rows) < n:
        warnings.append(f"finger {nth!r} reaches {len(rows)} of the {n} force-closure candidates")
    if len(rows) and not free.any():
        warnings.append(f"the hand collides at every candidate finger {nth!r} reaches")
    return HandReach(finger.joints, reached, free, clearance, q)
