"""The compiled (numba) loops of the hand's kinematics: every joint's frame for many
configurations, and the fingertip IK's damped least squares per target, its seeds in turn, in
plain scalar arithmetic (a 4-joint chain is a few hundred flops per step, which numpy's
per-array overhead would dominate).

The arithmetic is :mod:`planner.hands.kinematics`' (placements times Rodrigues rotations, the
analytic Jacobian ``a x (p - o)`` of a revolute joint and ``a`` of a prismatic one, the step
``J^T (J J^T + d^2 I)^-1 e`` clipped per joint and the joints clipped to their limits); the
tests re-check every result with the numpy forward kinematics.

Compilation: ``cache=True`` (machine code next to this file, or in ``NUMBA_CACHE_DIR``), or
without a cache where no directory is writable; numba is imported on the first solve only.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from planner import _aot
from planner._types import FloatArray

logger = logging.getLogger(__name__)

_COMPILED: dict[str, Callable[..., Any]] = {}
_WARM = [False]
_WARM_LOCK = threading.Lock()
_COMPILE_LOCK = threading.Lock()

#: a start is abandoned after this many steps in a row that each shrank the error by less than
#: ``STALL_GAIN`` (relative)
STALL_STEPS = 5
STALL_GAIN = 1e-3


def _joint_motion(
    rot0: Any, t0: Any, axis: Any, revolute: Any, j: int, value: float, motion: Any
) -> tuple[float, float, float]:
    """Joint ``j`` at ``value``, in its parent's frame: writes the rotation into ``motion``
    (3, 3) and returns the translation. Revolute: ``rot0[j]`` times the turn about ``axis[j]``
    (Rodrigues: I + sin K + (1 - cos) K^2) at ``t0[j]``; prismatic: ``rot0[j]`` at ``t0[j]``
    moved along its rotated axis."""
    x, y, z = axis[j, 0], axis[j, 1], axis[j, 2]
    if revolute[j]:
        sn, cs = math.sin(value), 1.0 - math.cos(value)
        r00 = 1.0 - cs * (y * y + z * z)
        r11 = 1.0 - cs * (x * x + z * z)
        r22 = 1.0 - cs * (x * x + y * y)
        r01, r10 = cs * x * y - sn * z, cs * x * y + sn * z
        r02, r20 = cs * x * z + sn * y, cs * x * z - sn * y
        r12, r21 = cs * y * z - sn * x, cs * y * z + sn * x
        for a in range(3):
            p0, p1, p2 = rot0[j, a, 0], rot0[j, a, 1], rot0[j, a, 2]
            motion[a, 0] = p0 * r00 + p1 * r10 + p2 * r20
            motion[a, 1] = p0 * r01 + p1 * r11 + p2 * r21
            motion[a, 2] = p0 * r02 + p1 * r12 + p2 * r22
        return t0[j, 0], t0[j, 1], t0[j, 2]
    for a in range(3):
        for b in range(3):
            motion[a, b] = rot0[j, a, b]
    return (
        t0[j, 0] + value * (motion[0, 0] * x + motion[0, 1] * y + motion[0, 2] * z),
        t0[j, 1] + value * (motion[1, 0] * x + motion[1, 1] * y + motion[1, 2] * z),
        t0[j, 2] + value * (motion[2, 0] * x + motion[2, 1] * y + motion[2, 2] * z),
    )


def _descend_all(
    targets: Any,
    starts: Any,
    base_rot: Any,
    base_trans: Any,
    rot0: Any,
    t0: Any,
    axis: Any,
    revolute: Any,
    local: Any,
    lower: Any,
    upper: Any,
    tolerance: float,
    iterations: int,
    damping2: float,
    max_step: float,
    q_out: Any,
    err_out: Any,
) -> None:
    # one piece: numba compiles this loop as a whole; splitting it costs calls in the hot path
    m, n_seeds, n = starts.shape
    q = np.empty(n)
    best = np.empty(n)
    axes = np.empty((n, 3))
    origins = np.empty((n, 3))
    jac = np.empty((3, n))
    rot = np.empty((3, 3))
    new = np.empty((3, 3))
    motion = np.empty((3, 3))
    for i in range(m):
        best_err = np.inf
        for s in range(n_seeds):
            for c in range(n):
                q[c] = starts[i, s, c]
            err = np.inf
            previous = np.inf
            stalled = 0
            for _ in range(iterations + 1):
                # the chain's frames
                for a in range(3):
                    for b in range(3):
                        rot[a, b] = base_rot[a, b]
                tx, ty, tz = base_trans[0], base_trans[1], base_trans[2]
                for c in range(n):
                    x, y, z = axis[c, 0], axis[c, 1], axis[c, 2]
                    mx, my, mz = _joint_motion(rot0, t0, axis, revolute, c, q[c], motion)
                    nx = rot[0, 0] * mx + rot[0, 1] * my + rot[0, 2] * mz + tx
                    ny = rot[1, 0] * mx + rot[1, 1] * my + rot[1, 2] * mz + ty
                    nz = rot[2, 0] * mx + rot[2, 1] * my + rot[2, 2] * mz + tz
                    tx, ty, tz = nx, ny, nz
                    for a in range(3):
                        for b in range(3):
                            new[a, b] = (
                                rot[a, 0] * motion[0, b]
                                + rot[a, 1] * motion[1, b]
                                + rot[a, 2] * motion[2, b]
                            )
                    for a in range(3):
                        for b in range(3):
                            rot[a, b] = new[a, b]
                        axes[c, a] = rot[a, 0] * x + rot[a, 1] * y + rot[a, 2] * z
                    origins[c, 0], origins[c, 1], origins[c, 2] = tx, ty, tz
                px = rot[0, 0] * local[0] + rot[0, 1] * local[1] + rot[0, 2] * local[2] + tx
                py = rot[1, 0] * local[0] + rot[1, 1] * local[1] + rot[1, 2] * local[2] + ty
                pz = rot[2, 0] * local[0] + rot[2, 1] * local[1] + rot[2, 2] * local[2] + tz
                ex, ey, ez = targets[i, 0] - px, targets[i, 1] - py, targets[i, 2] - pz
                err = math.sqrt(ex * ex + ey * ey + ez * ez)
                if err < best_err:
                    best_err = err
                    for c in range(n):
                        best[c] = q[c]
                if err <= tolerance:
                    break
                # a start that stopped closing in (a limit, a local minimum) gives way to the next
                stalled = stalled + 1 if err > previous * (1.0 - STALL_GAIN) else 0
                if stalled >= STALL_STEPS:
                    break
                previous = err
                # the Jacobian and the damped step
                for c in range(n):
                    ax, ay, az = axes[c, 0], axes[c, 1], axes[c, 2]
                    if revolute[c]:
                        dx, dy, dz = px - origins[c, 0], py - origins[c, 1], pz - origins[c, 2]
                        jac[0, c] = ay * dz - az * dy
                        jac[1, c] = az * dx - ax * dz
                        jac[2, c] = ax * dy - ay * dx
                    else:
                        jac[0, c], jac[1, c], jac[2, c] = ax, ay, az
                a00 = damping2
                a11 = damping2
                a22 = damping2
                a01 = 0.0
                a02 = 0.0
                a12 = 0.0
                for c in range(n):
                    a00 += jac[0, c] * jac[0, c]
                    a11 += jac[1, c] * jac[1, c]
                    a22 += jac[2, c] * jac[2, c]
                    a01 += jac[0, c] * jac[1, c]
                    a02 += jac[0, c] * jac[2, c]
                    a12 += jac[1, c] * jac[2, c]
                # the symmetric 3 x 3 system by its adjugate (positive definite: damping > 0)
                c00 = a11 * a22 - a12 * a12
                c01 = a02 * a12 - a01 * a22
                c02 = a01 * a12 - a02 * a11
                c11 = a00 * a22 - a02 * a02
                c12 = a01 * a02 - a00 * a12
                c22 = a00 * a11 - a01 * a01
                det = a00 * c00 + a01 * c01 + a02 * c02
                wx = (c00 * ex + c01 * ey + c02 * ez) / det
                wy = (c01 * ex + c11 * ey + c12 * ez) / det
                wz = (c02 * ex + c12 * ey + c22 * ez) / det
                for c in range(n):
                    step = jac[0, c] * wx + jac[1, c] * wy + jac[2, c] * wz
                    step = min(max(step, -max_step), max_step)
                    q[c] = min(max(q[c] + step, lower[c]), upper[c])
            if best_err <= tolerance:
                break
        for c in range(n):
            q_out[i, c] = best[c]
        err_out[i] = best_err


def _frames_all(
    q: Any, parent: Any, rot0: Any, t0: Any, axis: Any, revolute: Any, rot: Any, trans: Any
) -> None:
    k, dof = q.shape
    motion = np.empty((3, 3))
    for i in range(k):
        for j in range(dof):
            mx, my, mz = _joint_motion(rot0, t0, axis, revolute, j, q[i, j], motion)
            p = parent[j]
            if p < 0:
                for a in range(3):
                    for b in range(3):
                        rot[i, j, a, b] = motion[a, b]
                trans[i, j, 0], trans[i, j, 1], trans[i, j, 2] = mx, my, mz
                continue
            for a in range(3):
                trans[i, j, a] = (
                    rot[i, p, a, 0] * mx + rot[i, p, a, 1] * my + rot[i, p, a, 2] * mz
                ) + trans[i, p, a]
                for b in range(3):
                    rot[i, j, a, b] = (
                        rot[i, p, a, 0] * motion[0, b]
                        + rot[i, p, a, 1] * motion[1, b]
                        + rot[i, p, a, 2] * motion[2, b]
                    )


def _jit(func: Callable[..., Any], **options: Any) -> Callable[..., Any]:
    import numba  # imported on first use: a process that never moves a hand loads no LLVM

    try:
        return numba.njit(cache=True, nogil=True, error_model="numpy", **options)(func)
    except RuntimeError as exc:  # "cannot cache function ...: no locator available"
        logger.info("numba cache unavailable (%s); compiling without a cache", exc)
        return numba.njit(cache=False, nogil=True, error_model="numpy", **options)(func)


#: the kernels by the names :func:`_kernel` takes
_KERNELS = {"descend": "_descend_all", "frames": "_frames_all"}


def _kernel(name: str = "descend") -> Callable[..., Any]:
    with _COMPILE_LOCK:  # (threads may ask at once, the first time)
        if name not in _COMPILED and not _aot.numba_available():  # the container image
            _COMPILED[name] = _aot.compiled(__name__, _KERNELS[name])
        if name not in _COMPILED:
            if "motion" not in _COMPILED:
                # both kernels call it: compiled first and put in its name's place (numba
                # types a kernel's globals when it compiles it), inlined into each
                global _joint_motion
                _joint_motion = _COMPILED["motion"] = _jit(_joint_motion, inline="always")
            _COMPILED[name] = _jit(globals()[_KERNELS[name]])
        return _COMPILED[name]


def frames(q: FloatArray, chain: tuple[Any, ...]) -> tuple[FloatArray, FloatArray]:
    """Every joint's frame in the root frame for each configuration.

    Parameters
    ----------
    q : (k, dof) float
    chain : (parent (dof,) int, rot0 (dof, 3, 3), t0 (dof, 3), axis (dof, 3), revolute (dof,))

    Returns
    -------
    rotations (k, dof, 3, 3), translations (k, dof, 3)
    """
    k, dof = q.shape
    rot = np.empty((k, dof, 3, 3))
    trans = np.empty((k, dof, 3))
    args = [np.require(a, requirements=["C", "W"]) for a in (q, *chain)]
    _kernel("frames")(*args, rot, trans)
    return rot, trans


def descend(
    targets: FloatArray,
    starts: FloatArray,
    chain: tuple[FloatArray, ...],
    tolerance: float,
    iterations: int,
    damping: float,
    max_step: float,
) -> tuple[FloatArray, FloatArray]:
    """Per target, damped least squares from each of its starts in turn until one is within
    ``tolerance``.

    Parameters
    ----------
    targets : (m, 3) float, metres, in the chain's root frame
    starts : (m, s, n) float, the seeds of each target, in order
    chain : (base_rot (3, 3), base_trans (3,), rot0 (n, 3, 3), t0 (n, 3), axis (n, 3),
        revolute (n,) bool, local (3,), lower (n,), upper (n,))
    tolerance, iterations, damping, max_step
        The convergence distance (metres), steps per start, damping (metres), the largest
        step of one joint.

    Returns
    -------
    q : (m, n) float, the best configuration of each target (within the limits)
    error : (m,) float, metres, its distance to the target
    """
    m, _, n = starts.shape
    q_out = np.empty((m, n))
    err_out = np.empty(m)
    args = [np.require(a, requirements=["C", "W"]) for a in (targets, starts, *chain)]
    _kernel()(*args, tolerance, iterations, damping * damping, max_step, q_out, err_out)
    return q_out, err_out


def warm_up() -> None:
    """Compile (or load from the cache) both kernels for the argument types
    :mod:`planner.hands.kinematics` passes, once per process: a one-joint chain moved and
    solved. Then :func:`ready` is True."""
    if _WARM[0]:
        return
    with _WARM_LOCK:
        if _WARM[0]:
            return
        rot0, t0 = np.eye(3)[None], np.zeros((1, 3))
        axis, revolute = np.array([[0.0, 0.0, 1.0]]), np.ones(1, dtype=bool)
        frames(np.zeros((1, 1)), (np.array([-1], dtype=np.intp), rot0, t0, axis, revolute))
        arm = np.array([0.1, 0.0, 0.0])
        chain = (np.eye(3), np.zeros(3), rot0, t0, axis, revolute, arm, -np.ones(1), np.ones(1))
        descend(arm[None], np.zeros((1, 1, 1)), chain, 1e-4, 2, 2e-3, 0.4)
        _WARM[0] = True


def ready() -> bool:
    """Both kernels are compiled (:func:`warm_up` has run in this process)."""
    return _WARM[0]
