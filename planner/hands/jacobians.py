"""Contact Jacobians of a placed hand: how a point fixed to a finger moves with the joints.

For a point ``p`` fixed to finger ``i``'s tip link, the linear Jacobian ``J_i`` (3, dof) in
the object frame has one column per joint of the whole hand (:attr:`Hand.joints` order): a
joint that carries the tip link (the finger's own joints and any joint they hang from, a
wrist) gives ``a x (p - o)`` when revolute (``a`` its unit axis, ``o`` its origin, both in the
object frame) and ``a`` when prismatic; every other joint gives a zero column. The joint
torques that press with forces ``f_i`` on the object (and hold the object's reaction
``-f_i``) are ``tau = sum_i J_i^T f_i`` (:func:`planner.contact_forces`' ``jacobians``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner._types import BoolArray, FloatArray, Points, readonly
from planner.errors import InputError
from planner.hands.kinematics import joint_frames, wrist_matrix
from planner.hands.model import Hand
from planner.hands.pose import HandPose


def carried_by(hand: Hand, link: str) -> BoolArray:
    """(dof,) bool: the joints that move ``link`` (its joint and that joint's ancestors)."""
    out = np.zeros(hand.dof, dtype=bool)
    j = hand.links[hand.link_index(link)].joint
    while j >= 0:
        out[j] = True
        j = hand.joints[j].parent
    return out


def _points(points: object, n: int) -> Points:
    try:
        pts = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError("points", f"expected ({n}, 3) numbers; {exc}") from exc
    if pts.shape != (n, 3):
        raise InputError("points", f"expected shape ({n}, 3), one per finger; got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InputError("points", f"expected finite values; got {pts.tolist()}")
    return pts


def contact_jacobians(pose: HandPose, fingers: Sequence[str], points: object) -> FloatArray:
    """The linear Jacobians of contact points fixed to the named fingers (module docstring).

    Parameters
    ----------
    pose : HandPose
        The hand, its wrist pose and its configuration (:attr:`HandPose.q`).
    fingers : sequence of str, length n
        The finger each point is fixed to (its fingertip's link), by name.
    points : (n, 3) float, metres, object frame
        The contact points (a point on each fingertip's surface, where it touches).

    Returns
    -------
    (n, 3, dof) float, metres per radian (revolute) or metres per metre (prismatic)
        ``out[i]`` is ``d p_i / d q`` in the object frame; zero columns for the joints that do
        not move finger ``i``'s tip link.
    """
    if not isinstance(pose, HandPose):
        raise InputError("hand", f"expected a planner.HandPose; got {type(pose).__name__}")
    if isinstance(fingers, str) or not isinstance(fingers, Sequence):
        raise InputError("fingers", f"expected a sequence of finger names; got {fingers!r}")
    hand = pose.hand
    names = [hand.finger(str(name)).name for name in fingers]
    pts = _points(points, len(names))
    carried = np.array([carried_by(hand, hand.finger(n).tip.link) for n in names])
    carried = carried.reshape(len(names), hand.dof)
    rot, trans = joint_frames(hand, pose.q)
    w = wrist_matrix(pose.wrist)
    axes = np.array([j.axis for j in hand.joints]).reshape(hand.dof, 3)
    axis = np.einsum("ab,jbc,jc->ja", w[:3, :3], rot[0], axes)  # (dof, 3), object frame
    origin = trans[0] @ w[:3, :3].T + w[:3, 3]  # (dof, 3)
    revolute = np.array([j.kind == "revolute" for j in hand.joints], dtype=bool)
    arm = pts[:, None, :] - origin[None, :, :]  # (n, dof, 3)
    cols = np.where(
        revolute[None, :, None], np.cross(np.broadcast_to(axis, arm.shape), arm), axis[None]
    )
    cols = cols * carried[:, :, None]
    return readonly(np.transpose(cols, (0, 2, 1)))
