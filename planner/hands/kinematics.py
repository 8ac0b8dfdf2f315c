"""Forward and inverse kinematics of a :class:`~planner.hands.model.Hand`: numpy, with the
loops compiled by numba (:mod:`planner.hands._ik_kernel`); no Pinocchio.

Forward kinematics is vectorised over ``k`` configurations: every link's pose at once. Inverse
kinematics places one finger's fingertip centre (position only: the tip is a sphere, so the
contact normal follows from where it touches) at ``m`` targets at once, with damped least
squares on the analytic Jacobian, the joint limits enforced at every step, and several seeds
per target (docs/library/hands.md).

Frames: a configuration ``q`` has one entry per :attr:`Hand.joints` (radians or metres). Poses
are in the hand's root frame, or in the object frame when a ``wrist`` is given: the pose of the
root frame in the object frame, ``(position (3,) metres, quaternion (4,) w x y z)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from planner._types import BoolArray, FloatArray, IntArray, Points, readonly
from planner.errors import InputError
from planner.hands._ik_kernel import descend, frames
from planner.hands.model import Finger, Hand

IK_TOLERANCE = 1e-4
"""Metres: a fingertip centre within this distance of its target is placed (0.1 mm)."""
IK_SEEDS = 8
"""Seeds tried per target, at most: the configurations whose fingertips are the target's
nearest in a seeded sample of the finger's workspace (``IK_SAMPLES`` configurations uniform
within the limits, drawn once per call from ``rng_seed``), nearest first, each for at most
``IK_ITERATIONS`` steps (fewer once its error stops shrinking); the next seed of a target is
tried only when the previous one did not place it. A target beyond the chain's reach from its
first joint is not searched."""
#: how many configurations of the finger are sampled to seed the search
IK_SAMPLES = 4096
#: damped least-squares steps from each seed at most
IK_ITERATIONS = 40
#: the damping (metres): the step is ``J^T (J J^T + damping^2 I)^-1 e``
IK_DAMPING = 2e-3
#: the largest change of one joint in one step (radians or metres)
IK_MAX_STEP = 0.4

Wrist = tuple[Sequence[float], Sequence[float]]


@dataclass(frozen=True, eq=False)
class IKResult:
    """Inverse kinematics of one finger over ``m`` targets.

    Attributes
    ----------
    finger
        The finger's name.
    q
        (m, dof) float: the whole hand's configuration for each target, the finger's joints
        solved (within their limits always), the others as given in ``base``. Where a target
        was not reached, the best configuration found.
    converged
        (m,) bool: the fingertip centre is within ``tolerance`` of the target.
    error
        (m,) float, metres: the distance from the fingertip centre to the target.
    tolerance
        Metres, the tolerance used.
    """

    finger: str
    q: FloatArray
    converged: BoolArray
    error: FloatArray
    tolerance: float


def quaternion(rot: FloatArray) -> tuple[float, float, float, float]:
    """The unit quaternion ``(w, x, y, z)`` of a rotation matrix (3, 3), ``w >= 0``."""
    m = np.asarray(rot, dtype=np.float64)
    tr = float(np.trace(m))
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = np.array(
            [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
        )
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + m[i, i] - m[j, j] - m[k, k], 1e-300))
        q = np.zeros(4)
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q /= np.linalg.norm(q)
    if q[0] < 0.0:
        q = -q
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def wrist_matrix(wrist: Wrist | None) -> FloatArray:
    """(4, 4) the root frame's pose in the object frame from ``(position, quaternion wxyz)``;
    the identity for ``None``. The quaternion is normalised; a zero one is an InputError."""
    if wrist is None:
        return np.eye(4)
    try:
        position, quaternion = wrist
        t = np.asarray(position, dtype=float)
        quat = np.asarray(quaternion, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError("wrist", f"expected (position, quaternion wxyz); got {wrist!r}") from exc
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise InputError("wrist.position", f"expected 3 finite numbers; got {t.tolist()}")
    norm = float(np.linalg.norm(quat)) if quat.shape == (4,) else 0.0
    if not np.isfinite(norm) or norm < 1e-9:
        raise InputError("wrist.quaternion", f"expected a non-zero w x y z; got {quat.tolist()}")
    w, x, y, z = quat / norm
    out = np.eye(4)
    out[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    out[:3, 3] = t
    return out


def _configurations(hand: Hand, q: object, field: str = "q") -> FloatArray:
    arr = np.asarray(q, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != hand.dof or not np.all(np.isfinite(arr)):
        raise InputError(field, f"expected finite (k, {hand.dof}) joint values; got {arr.shape}")
    return arr


def _motion(hand: Hand, index: int, value: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(k, 3, 3), (k, 3): joint ``index``'s placement times its motion by ``value`` (k,).

    A revolute joint's rotation is Rodrigues' ``I + sin(q) K + (1 - cos(q)) K^2`` (``K`` the
    axis's cross-product matrix), premultiplied by the placement's rotation term by term."""
    joint = hand.joints[index]
    rot0 = joint.placement[:3, :3]
    t0 = joint.placement[:3, 3]
    if joint.kind == "revolute":
        x, y, z = joint.axis
        skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
        a, b = rot0 @ skew, rot0 @ skew @ skew
        s = np.sin(value)[:, None, None]
        c = (1.0 - np.cos(value))[:, None, None]
        return rot0 + s * a + c * b, np.broadcast_to(t0, (len(value), 3))
    moved = t0 + value[:, None] * (rot0 @ joint.axis)
    return np.broadcast_to(rot0, (len(value), 3, 3)), moved


def _apply(rot: FloatArray, vec: FloatArray) -> FloatArray:
    """(k, 3): ``rot`` (k, 3, 3) times ``vec`` (k, 3) or (3,)."""
    if vec.ndim == 1:
        return np.asarray(rot @ vec)
    return np.asarray((rot @ vec[:, :, None])[:, :, 0])


def joint_frames(hand: Hand, q: object) -> tuple[FloatArray, FloatArray]:
    """Every joint's frame in the root frame.

    Parameters
    ----------
    q : (k, dof) or (dof,) float
        Configurations, radians or metres.

    Returns
    -------
    rotations : (k, dof, 3, 3) float
    translations : (k, dof, 3) float, metres
    """
    qs = _configurations(hand, q)
    arrays = (
        np.array([j.parent for j in hand.joints], dtype=np.intp),
        np.array([j.placement[:3, :3] for j in hand.joints]).reshape(-1, 3, 3),
        np.array([j.placement[:3, 3] for j in hand.joints]).reshape(-1, 3),
        np.array([j.axis for j in hand.joints]).reshape(-1, 3),
        np.array([j.kind == "revolute" for j in hand.joints], dtype=bool),
    )
    return frames(qs, arrays)


def forward_kinematics(hand: Hand, q: object, wrist: Wrist | None = None) -> FloatArray:
    """Every link's pose for ``k`` configurations.

    Parameters
    ----------
    hand : Hand
    q : (k, dof) or (dof,) float
        Configurations (radians or metres), one entry per :attr:`Hand.joints`.
    wrist : (position (3,), quaternion (4,) w x y z), optional
        The root frame's pose in the object frame; poses are in the root frame without it.

    Returns
    -------
    (k, L, 4, 4) float
        ``out[c, l]`` is link ``hand.links[l]``'s frame for configuration ``c``.
    """
    rot, trans = joint_frames(hand, q)
    k = rot.shape[0]
    out = np.zeros((k, len(hand.links), 4, 4))
    out[:, :, 3, 3] = 1.0
    for n, link in enumerate(hand.links):
        r0, t0 = link.placement[:3, :3], link.placement[:3, 3]
        if link.joint < 0:
            out[:, n, :3, :3], out[:, n, :3, 3] = r0, t0
        elif np.array_equal(link.placement, np.eye(4)):  # a URDF link is its joint's frame
            out[:, n, :3, :3], out[:, n, :3, 3] = rot[:, link.joint], trans[:, link.joint]
        else:
            jr, jt = rot[:, link.joint], trans[:, link.joint]
            out[:, n, :3, :3] = jr @ r0
            out[:, n, :3, 3] = jr @ t0 + jt
    return out if wrist is None else np.asarray(wrist_matrix(wrist) @ out)


def fingertip_centres(hand: Hand, finger: str, q: object, wrist: Wrist | None = None) -> FloatArray:
    """(k, 3) float, metres: ``finger``'s fingertip centre for each configuration ``q``
    ((k, dof) or (dof,)), in the root frame or, with ``wrist``, the object frame."""
    tip = hand.finger(finger).tip
    link = hand.links[hand.link_index(tip.link)]
    local = link.placement[:3, :3] @ np.asarray(tip.offset) + link.placement[:3, 3]
    qs = _configurations(hand, q)
    if link.joint < 0:
        points = np.broadcast_to(local, (len(qs), 3))
    else:
        rot, trans = joint_frames(hand, qs)
        points = rot[:, link.joint] @ local + trans[:, link.joint]
    w = wrist_matrix(wrist)
    return np.asarray(points @ w[:3, :3].T + w[:3, 3])


@dataclass(frozen=True)
class _Chain:
    """A finger's moving chain: the fixed frame it hangs from, its joints, the tip point."""

    columns: IntArray  # (n,) the chain's joints' indices in the configuration
    base_rot: FloatArray  # (3, 3) the first joint's parent frame in the root frame
    base_trans: FloatArray  # (3,)
    local: FloatArray  # (3,) the fingertip centre in the last chain joint's frame
    lower: FloatArray  # (n,)
    upper: FloatArray  # (n,)


def _chain(hand: Hand, finger: Finger, base: FloatArray) -> _Chain:
    """The joints that move ``finger``'s tip (its own joints up to the tip's link)."""
    link = hand.links[hand.link_index(finger.tip.link)]
    local = link.placement[:3, :3] @ np.asarray(finger.tip.offset) + link.placement[:3, 3]
    own = {hand.joint_index(name) for name in finger.joints}
    path: list[int] = []
    j = link.joint
    while j >= 0 and j in own:
        path.append(j)
        j = hand.joints[j].parent
    path.reverse()
    if not path:
        raise InputError("finger", f"finger {finger.name!r}: no joint of it moves its tip")
    if j < 0:
        base_rot, base_trans = np.eye(3), np.zeros(3)
    else:
        rot, trans = joint_frames(hand, base)
        base_rot, base_trans = rot[0, j], trans[0, j]
    cols = np.array(path, dtype=np.intp)
    return _Chain(cols, base_rot, base_trans, local, hand.lower[cols], hand.upper[cols])


def _chain_jacobian(hand: Hand, chain: _Chain, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Tip centres (m, 3) and position Jacobians (m, 3, n) of the chain at ``q`` (m, n)."""
    m = len(q)
    rot: FloatArray = np.broadcast_to(chain.base_rot, (m, 3, 3))
    trans: FloatArray = np.broadcast_to(chain.base_trans, (m, 3))
    frames = []
    for c, col in enumerate(chain.columns):
        joint = hand.joints[col]
        r, t = _motion(hand, int(col), q[:, c])
        trans = _apply(rot, t if joint.kind == "prismatic" else t[0]) + trans
        rot = rot @ r
        frames.append((rot @ joint.axis, trans))
    tip = rot @ chain.local + trans
    jac = np.empty((m, 3, len(chain.columns)))
    for c, col in enumerate(chain.columns):
        axis, origin = frames[c]
        if hand.joints[col].kind == "revolute":
            d = tip - origin  # the axis crossed with the lever arm
            jac[:, 0, c] = axis[:, 1] * d[:, 2] - axis[:, 2] * d[:, 1]
            jac[:, 1, c] = axis[:, 2] * d[:, 0] - axis[:, 0] * d[:, 2]
            jac[:, 2, c] = axis[:, 0] * d[:, 1] - axis[:, 1] * d[:, 0]
        else:
            jac[:, :, c] = axis
    return tip, jac


def _within_reach(arrays: tuple[FloatArray, ...], pts: Points, tolerance: float) -> BoolArray:
    """(m,) whether each target is within the chain's reach: the distance from its first
    joint's origin to the tip is at most the lengths of the later placements and of the tip's
    offset, plus every prismatic joint's largest travel (rotations keep lengths)."""
    base_rot, base_trans, _, t0, _, revolute, local, lower, upper = arrays
    origin = base_rot @ t0[0] + base_trans
    travel = np.where(revolute, 0.0, np.maximum(np.abs(lower), np.abs(upper)))
    reach = np.linalg.norm(t0[1:], axis=1).sum() + np.linalg.norm(local) + travel.sum()
    return np.asarray(np.linalg.norm(pts - origin, axis=1) <= reach + tolerance)


def _targets(targets: object, wrist: Wrist | None) -> Points:
    pts = np.asarray(targets, dtype=float)
    if pts.ndim == 1:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
        raise InputError("targets", f"expected finite (m, 3) points; got {pts.shape}")
    w = wrist_matrix(wrist)
    return np.asarray((pts - w[:3, 3]) @ w[:3, :3])  # into the root frame


@dataclass(frozen=True, eq=False)
class IKWorkspace:
    """A finger's seeded workspace sample for :func:`solve_ik`, built once by
    :func:`ik_workspace` and reused by calls that solve the same finger many times (a search):
    the ``IK_SAMPLES`` configurations of the finger's chain (uniform within its limits, drawn
    from ``rng_seed``), their fingertip centres (S, 3) in the frame the chain hangs from, and a
    k-d tree over them. Valid whatever the other joints (``base``) are."""

    hand: Hand
    finger: str
    rng_seed: int
    sample: FloatArray
    tips: FloatArray
    tree: cKDTree


def ik_workspace(hand: Hand, finger: str, rng_seed: int = 0) -> IKWorkspace:
    """The workspace sample :func:`solve_ik` draws for ``finger`` from ``rng_seed``, to pass as
    its ``workspace`` (the same seeds, without drawing and moving the sample at every call)."""
    f = hand.finger(finger)
    chain = _chain(hand, f, hand.neutral()[None, :])
    local = _Chain(chain.columns, np.eye(3), np.zeros(3), chain.local, chain.lower, chain.upper)
    rng = np.random.default_rng(rng_seed)
    sample = rng.uniform(chain.lower, chain.upper, (IK_SAMPLES, len(chain.columns)))
    tips, _ = _chain_jacobian(hand, local, sample)
    return IKWorkspace(hand, f.name, int(rng_seed), sample, tips, cKDTree(tips))


def solve_ik(
    hand: Hand,
    finger: str,
    targets: object,
    *,
    base: object = None,
    wrist: Wrist | None = None,
    seeds: int = IK_SEEDS,
    rng_seed: int = 0,
    tolerance: float = IK_TOLERANCE,
    workspace: IKWorkspace | None = None,
) -> IKResult:
    """Joint angles that put ``finger``'s fingertip centre at each target.

    Parameters
    ----------
    hand : Hand
    finger : str
        The finger's name (:attr:`Hand.finger_names`).
    targets : (m, 3) float, metres
        Fingertip centres wanted, in the object frame with ``wrist``, else the root frame.
    base : (dof,) float, optional
        The configuration of every other joint (held fixed); :meth:`Hand.neutral` by default.
    wrist : (position (3,), quaternion (4,) w x y z), optional
        The root frame's pose in the object frame.
    seeds : int
        Seeds tried per target at most (:data:`IK_SEEDS`); a target is unreachable only when
        none converges.
    rng_seed : int
        Seed of the workspace sample the seeds come from.
    tolerance : float, metres
        Converged when the centre is within it (:data:`IK_TOLERANCE`, 0.1 mm).
    workspace : IKWorkspace, optional
        The finger's workspace sample from :func:`ik_workspace` (its ``rng_seed`` then gives
        the seeds): many calls for one finger draw and move it once.

    Returns
    -------
    IKResult
    """
    f = hand.finger(finger)
    q0 = hand.neutral() if base is None else _configurations(hand, base, "base")[0]
    if np.any(q0 < hand.lower) or np.any(q0 > hand.upper):
        raise InputError("base", "expected joint values within the hand's limits")
    if not isinstance(seeds, int) or seeds < 1:
        raise InputError("seeds", f"expected an integer >= 1; got {seeds!r}")
    if not (np.isfinite(tolerance) and tolerance > 0):
        raise InputError("tolerance", f"expected a positive number of metres; got {tolerance!r}")
    pts = _targets(targets, wrist)
    chain = _chain(hand, f, q0[None, :])
    n_seeds = min(seeds, IK_SAMPLES)
    if workspace is None:
        rng = np.random.default_rng(rng_seed)
        sample = rng.uniform(chain.lower, chain.upper, (IK_SAMPLES, len(chain.columns)))
        tips, _ = _chain_jacobian(hand, chain, sample)
        _, nearest = cKDTree(tips).query(pts, k=n_seeds)
    else:
        if workspace.hand is not hand or workspace.finger != f.name:
            raise InputError(
                "workspace", f"expected the workspace of finger {f.name!r} of this hand"
            )
        sample = workspace.sample
        # the targets in the frame the chain hangs from, where the sample's tips are
        _, nearest = workspace.tree.query((pts - chain.base_trans) @ chain.base_rot, k=n_seeds)
        tips = workspace.tips @ chain.base_rot.T + chain.base_trans
    nearest = np.asarray(nearest).reshape(len(pts), n_seeds)
    starts = sample[nearest]  # (m, seeds, n)
    joints = [hand.joints[c] for c in chain.columns]
    arrays = (
        chain.base_rot,
        chain.base_trans,
        np.array([j.placement[:3, :3] for j in joints]),
        np.array([j.placement[:3, 3] for j in joints]),
        np.array([j.axis for j in joints]),
        np.array([j.kind == "revolute" for j in joints]),
        chain.local,
        chain.lower,
        chain.upper,
    )
    # a target beyond the chain's reach from its first joint needs no search
    best_q = starts[:, 0].copy()
    best_err = np.linalg.norm(tips[nearest[:, 0]] - pts, axis=1)
    near = np.flatnonzero(_within_reach(arrays, pts, tolerance))
    best_q[near], best_err[near] = descend(
        pts[near], starts[near], arrays, float(tolerance), IK_ITERATIONS, IK_DAMPING, IK_MAX_STEP
    )
    full = np.repeat(q0[None, :], len(pts), axis=0)
    full[:, chain.columns] = best_q
    converged = best_err <= tolerance
    converged.setflags(write=False)
    return IKResult(f.name, readonly(full), converged, readonly(best_err), float(tolerance))
