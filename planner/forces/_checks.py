"""The payload's two solver-free re-checks compiled (numba): one loop over the answers instead
of some forty numpy calls on small arrays.

* :func:`failures`: the tests of :func:`planner.forces.check.answer_failures` (balance, cones,
  a hard finger's torsion, the normal-force limits) of ``k`` answers on each of ``g`` grasps,
  the same formulas on the same scale and tolerances, each answer's sums in its own order (so
  an answer within a few ulps of a threshold may be judged the other way: it is then within the
  tolerance either way);
* :func:`upper_bounds`: the bound of the kernel's duals on each answer (the module docstring of
  :mod:`planner.forces.simplex`).

Nothing here comes from the simplex (:mod:`planner.forces._simplex`): the checks see only its
answers, its duals and the grasps' own columns. The tests compare both with their numpy
formulas on the same inputs, good answers and broken ones. Compiled on first use (or loaded from
numba's cache); :func:`planner.warm_up` compiles them with the kernel.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from planner._types import FloatArray
from planner.closure._kernels import KernelSet, kernel_input

#: the cone of :func:`_margin`: frictionless, Coulomb (second order), the pyramid's facets
FRICTIONLESS, COULOMB, PYRAMID = 0, 1, 2


def _margin(
    mode: int, mu: float, gamma: float, facets: Any, f_n: float, u1: float, u2: float, tau: float
) -> float:  # pragma: no cover - compiled
    """:func:`planner.forces.cones.margins_of_local` of one force (N, in its contact frame)
    and torsion (N m)."""
    if mode == COULOMB:
        t = math.hypot(u1, u2)
        if gamma > 0:
            t = math.hypot(t, mu * tau / gamma)
        return (mu * f_n - t) / math.sqrt(1.0 + mu * mu)
    if mode == FRICTIONLESS:
        out = min(f_n, -math.hypot(u1, u2))
    else:
        out = np.inf
        for j in range(facets.shape[0]):
            v = facets[j, 0] * f_n + facets[j, 1] * u1 + facets[j, 2] * u2
            out = min(out, v)
    if gamma > 0:
        out = min(out, (gamma * f_n - abs(tau)) / gamma)
    return out


def _frame(normals: Any, gi: int, i: int, fr: Any) -> None:  # pragma: no cover - compiled
    """``fr`` (3, 3): the frame ``n_in``, ``t1``, ``t2`` of contact ``i`` of grasp ``gi``, the
    operations of :func:`planner.closure.wrenches.contact_frames` (so the same bits)."""
    n0, n1, n2 = -normals[gi, i, 0], -normals[gi, i, 1], -normals[gi, i, 2]
    use_y = abs(n0) >= 0.9
    a0 = 0.0 if use_y else 1.0
    a1 = 1.0 if use_y else 0.0
    c0 = n1 * 0.0 - n2 * a1
    c1 = n2 * a0 - n0 * 0.0
    c2 = n0 * a1 - n1 * a0
    length = math.sqrt((c0 * c0 + c1 * c1) + c2 * c2)
    c0, c1, c2 = c0 / length, c1 / length, c2 / length
    fr[0, 0], fr[0, 1], fr[0, 2] = n0, n1, n2
    fr[1, 0], fr[1, 1], fr[1, 2] = c0, c1, c2
    fr[2, 0] = n1 * c2 - n2 * c1
    fr[2, 1] = n2 * c0 - n0 * c2
    fr[2, 2] = n0 * c1 - n1 * c0


def _failures(
    arm: Any,
    normals: Any,
    rho: Any,
    limit: Any,
    tol: float,
    floor: float,
    wrench: Any,
    forces: Any,
    torsion: Any,
    mode: int,
    mu: float,
    gamma: float,
    facets: Any,
    out: Any,
) -> None:  # pragma: no cover - compiled
    """``out`` (4, g, k) bool: each answer fails the balance, its cones, a hard finger's
    torsion, the limits ``limit`` (N; 3-d, broadcast against (g, k, n)) (``answer_failures``'
    tests, in its order). ``arm`` (g, n, 3) the contacts about the centre, ``normals``
    (g, n, 3) their outward unit normals."""
    g_count, k_count, n, _ = forces.shape
    lg, lk, ln = limit.shape
    frames = np.empty((n, 3, 3))
    for gi in range(g_count):
        rg = rho[gi]
        for i in range(n):
            _frame(normals, gi, i, frames[i])
        for kj in range(k_count):
            w = wrench[gi, kj]
            w_scale = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
            w_scale += math.sqrt(w[3] * w[3] + w[4] * w[4] + w[5] * w[5]) / rg
            biggest = 0.0
            r0, r1, r2, r3, r4, r5 = w[0], w[1], w[2], w[3], w[4], w[5]
            cone = np.inf
            twist = 0.0
            over = -np.inf
            for i in range(n):
                f0, f1, f2 = forces[gi, kj, i, 0], forces[gi, kj, i, 1], forces[gi, kj, i, 2]
                a0, a1, a2 = arm[gi, i, 0], arm[gi, i, 1], arm[gi, i, 2]
                fr = frames[i]
                tau = torsion[gi, kj, i]
                biggest = max(biggest, abs(f0), abs(f1), abs(f2))
                r0, r1, r2 = r0 + f0, r1 + f1, r2 + f2
                r3 += a1 * f2 - a2 * f1 + tau * fr[0, 0]
                r4 += a2 * f0 - a0 * f2 + tau * fr[0, 1]
                r5 += a0 * f1 - a1 * f0 + tau * fr[0, 2]
                f_n = fr[0, 0] * f0 + fr[0, 1] * f1 + fr[0, 2] * f2
                u1 = fr[1, 0] * f0 + fr[1, 1] * f1 + fr[1, 2] * f2
                u2 = fr[2, 0] * f0 + fr[2, 1] * f1 + fr[2, 2] * f2
                cone = min(cone, _margin(mode, mu, gamma, facets, f_n, u1, u2, tau))
                twist = max(twist, abs(tau))
                u = limit[gi if lg > 1 else 0, kj if lk > 1 else 0, i if ln > 1 else 0]
                over = max(over, f_n - u)
            scale = max(max(w_scale, biggest), max(floor, 1e-300))
            force_sq = r0 * r0 + r1 * r1 + r2 * r2
            torque_sq = r3 * r3 + r4 * r4 + r5 * r5
            residual = math.sqrt(force_sq + torque_sq / (rg * rg))
            out[0, gi, kj] = not residual / scale <= tol
            out[1, gi, kj] = not cone >= -tol * scale
            out[2, gi, kj] = not twist <= tol * scale * rg
            out[3, gi, kj] = not over <= tol * scale


def _upper_bounds(
    y: Any, wh: Any, bound: Any, dirs: Any, soc: bool, mu: float, out: Any
) -> None:  # pragma: no cover - compiled
    """``out`` (g, k): the duals' bound ``sum_i u_i max(0, h_i(c)) / (-c . e)`` on each answer
    (``inf`` where ``-c . e <= 0``), ``c = y[..., :6]``."""
    g_count, k_count = out.shape
    n, d = wh.shape[1], wh.shape[2]
    h = np.empty(d)
    for gi in range(g_count):
        for kj in range(k_count):
            c = y[gi, kj]
            reach = 0.0
            for i in range(n):
                for p in range(d):
                    v = 0.0
                    for j in range(6):
                        v += c[j] * wh[gi, i, p, j]
                    h[p] = v
                if soc:
                    sq = 0.0
                    for p in range(1, d):
                        sq += h[p] * h[p]
                    top = h[0] + mu * math.sqrt(sq)
                else:
                    top = h[0]
                    for p in range(1, d):
                        top = max(top, h[p])
                reach += max(top, 0.0) * bound[gi, i]
            lift = -(c[0] * dirs[kj, 0] + c[1] * dirs[kj, 1] + c[2] * dirs[kj, 2])
            out[gi, kj] = reach / lift if lift > 0 else np.inf


_kernel = KernelSet(globals(), ("_margin", "_frame"), ("_failures", "_upper_bounds"))


def failures(
    arm: FloatArray,
    normals: FloatArray,
    rho: FloatArray,
    limit: FloatArray,
    tol: float,
    floor: float,
    wrench: FloatArray,
    forces: FloatArray,
    torsion: FloatArray,
    cone: tuple[int, float, float, FloatArray],
) -> np.ndarray:
    """(4, g, k) bool: the failures of :func:`_failures`. ``cone``: the mode
    (:data:`FRICTIONLESS`, :data:`COULOMB` or :data:`PYRAMID`), the friction, the torsional
    friction (m) and the pyramid's inward unit facet normals (f, 3) in the contact frame."""
    g, k = forces.shape[:2]
    out = np.empty((4, g, k), dtype=np.bool_)
    mode, mu, gamma, facets = cone
    arrays = (arm, normals, rho, limit)
    answers = (wrench, forces, torsion)
    _kernel("_failures")(
        *(kernel_input(a) for a in arrays),
        float(tol),
        float(floor),
        *(kernel_input(a) for a in answers),
        int(mode),
        float(mu),
        float(gamma),
        kernel_input(facets),
        out,
    )
    return out


def upper_bounds(
    y: FloatArray, wh: FloatArray, bound: FloatArray, dirs: FloatArray, soc: bool, mu: float
) -> FloatArray:
    """(g, k) float: :func:`_upper_bounds` of the duals ``y`` (g, k, >= 6), the variables'
    wrenches ``wh`` (g, n, d, 6), the bounds ``bound`` (g, n) and unit directions (k, 3)."""
    out = np.empty(y.shape[:2])
    args = (kernel_input(a) for a in (y, wh, bound, dirs))
    _kernel("_upper_bounds")(*args, bool(soc), float(mu), out)
    return out


def warm_up() -> None:
    """Compile (or load) both checks: one answer of a two-finger grasp."""
    arm = np.zeros((1, 2, 3))
    normals = np.tile(np.eye(3)[0], (1, 2, 1))
    answers = (np.zeros((1, 1, 6)), np.zeros((1, 1, 2, 3)), np.zeros((1, 1, 2)))
    failures(
        arm,
        normals,
        np.ones(1),
        np.ones((1, 1, 2)),
        1e-6,
        1.0,
        *answers,
        (COULOMB, 0.5, 0.0, np.zeros((1, 3))),
    )
    upper_bounds(
        np.zeros((1, 1, 8)), np.zeros((1, 2, 3, 6)), np.ones((1, 2)), np.eye(3)[:1], True, 0.5
    )
