"""A compiled decision of the Coulomb margin program for soft fingers (numba).

The soft-finger twin of :mod:`planner.closure._conic_kernels` (the hard fingers' decision): the
candidates the brackets of :mod:`planner.closure.bracket` leave open each need the sign of the
optimum ``t*`` of the margin program of :mod:`planner.closure.coulomb` with the elliptic soft
contact; one compiled loop per candidate runs a small barrier method on it and stops as soon as
the sign is *proved* either way. The same method, with ``d`` components per contact:

* **the program.** Each contact's columns are ``n_in``, ``t1``, ``t2`` and, soft, the torsion
  column times ``gamma'`` (:func:`planner.closure.coulomb._scaled`: its variable is
  ``w = tau' / gamma'``). A contact's cone is ``||b_i|| <= a_i`` with ``a_i = mu f_n - t`` and
  ``b_i = (f_t1, f_t2, mu w)`` (the elliptic contact ``||(f_t, mu tau' / gamma')|| <= mu f_n``
  shrunk by ``t``); hard fingers (``d = 3``) drop the last component. The balanced forces with a
  unit total normal force are ``f = f0 + N z`` (Householder QR of the 7 x d K matrix ``A = [G;
  1 on the normal components]``); the barrier ``-sum_i log(a_i^2 - ||b_i||^2)`` with the weight
  of ``-t`` ten times larger after each centering, Newton steps with a backtracking line search,
  from ``z = 0`` and ``t`` one below the least slack (strictly feasible).
* **accept.** Every iterate is strictly feasible: once its least slack exceeds ``tol.conic``
  its forces are returned (scaled back by the caller, then checked as a certificate like the
  conic program's: nothing is trusted).
* **reject.** For any ``y`` in R^6, with ``u_i = A_i^T y`` and ``v_i = (u_t1, u_t2, u_w / mu)``
  (hard: ``(u_t1, u_t2)``), every feasible point with ``t > 0`` has ``f_n,i > 0`` and
  ``u_i . f_i = u_n f_n + v_i . b_i <= f_n (u_n + mu ||v_i||) - t ||v_i||`` (Cauchy-Schwarz,
  ``||b_i|| <= mu f_n - t``), so ``0 = y . G f`` gives ``t* <= S(y) / T(y)`` with
  ``S = max_i (u_n,i + mu ||v_i||)`` and ``T = sum_i ||v_i||``. ``y`` is read from the
  multipliers of ``A f = e_7`` after each centering and, every :data:`_BOUND_EVERY` Newton
  steps, from the step's own (the barrier's gradient predicted at the full step,
  :func:`_predicted_bound`, as in the hard kernel), both ``y`` and ``-y`` tried: a bound
  ``<= tol.conic`` rejects (recomputed from ``A``, whatever the iterate's accuracy). On the
  candidates the brackets leave in ``bench/friction.py``'s five soft sets of an object, this and
  the start :data:`_START_GAP` below the least slack (was 1) take 5,233 Newton steps to 2,064
  on torus1225 (box602 3,242 to 1,278), the same verdicts.
* **remembered directions.** The bound holds for every ``y``: the ``y`` that proved each of
  the last :data:`MEMORY` rejections is tried on every next candidate before its barrier
  method, its bound recomputed from the candidate's own columns (a few dot products a
  direction; neighbouring candidates are mostly separated by the same ones: on the bench's
  torus1225 sets 24-67 of the 115-179 candidates that reach the decision).
* **warm start.** Each barrier method starts from the balanced forces nearest to the last
  accepted candidate's, ``z = N^T (f_prev - f0)`` (accepted iterates are checked as ever).
* **undecided.** Neither within the step budget (``t*`` within about ``1e-9`` of ``tol.conic``,
  or a rank-deficient ``A``): the caller runs clarabel's program for those.

The hard fingers keep their own kernel (tuned for ``d = 3``); this one is written for any
``d`` and tested against it on hard fingers too.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from planner._types import FloatArray
from planner.closure._conic_kernels import (  # its status values and step bound too
    ACCEPT,
    MAX_STEPS,
    REJECT,
    UNDECIDED,
    newton_step,
    null_space,
)
from planner.closure._kernels import KernelSet, kernel_input

#: the barrier weight grows by this factor after each centering
_GROWTH = 100.0
#: the barrier weight of the first centering
_TAU0 = 1000.0
#: the first iterate's ``t`` lies this far below its least slack (unit total normal force):
#: Newton steps on the bench's five torus1225 sets 2,064 at 0.03, 2,071 at 0.01, 2,325 at
#: 0.1, 2,776 at 0.3, 3,313 at 1 (with the step's bound every 2 steps), the same verdicts
_START_GAP = 0.03
#: every this many Newton steps the bound of the step's multipliers is tried too (not only
#: after a centering; :func:`_predicted_bound`): any ``y`` proves a rejection
_BOUND_EVERY = 2

_WARM = [False]
_WARM_LOCK = threading.Lock()


def _cone_point(
    jac: FloatArray, const: FloatArray, x: FloatArray, i: int, d: int, ab: FloatArray
) -> float:
    """Contact ``i``'s ``(a, b)`` at ``x`` into ``ab`` (d,); returns ``a^2 - ||b||^2``."""
    p1 = x.shape[0]
    det = 0.0
    for r in range(d):
        s = const[i, r]
        for j in range(p1):
            s += jac[i, r, j] * x[j]
        ab[r] = s
        det += s * s if r == 0 else -s * s
    return det


def _along(
    at: FloatArray, ds: FloatArray, alpha: float, t_now: float, t_step: float, tau: float
) -> float:
    """The barrier objective ``-tau t - sum_i log(a_i^2 - ||b_i||^2)`` at ``x + alpha step``
    from each contact's ``(a, b)`` at ``x`` (``at`` (n_c, d)) and its change along ``step``
    (``ds`` (n_c, d)); inf outside the cones."""
    value = -tau * (t_now + alpha * t_step)
    d = at.shape[1]
    for i in range(at.shape[0]):
        a = at[i, 0] + alpha * ds[i, 0]
        det = a * a
        for r in range(1, d):
            b = at[i, r] + alpha * ds[i, r]
            det -= b * b
        if not (a > 0.0 and det > 0.0):
            return np.inf
        value -= math.log(det)
    return value


def _directions(
    jac: FloatArray, const: FloatArray, x: FloatArray, step: FloatArray, at: FloatArray,
    ds: FloatArray,
) -> None:  # fmt: skip
    """Each contact's ``(a, b)`` at ``x`` into ``at`` and ``jac @ step`` into ``ds``."""
    p1 = x.shape[0]
    for i in range(at.shape[0]):
        for r in range(at.shape[1]):
            s = const[i, r]
            g = 0.0
            for j in range(p1):
                s += jac[i, r, j] * x[j]
                g += jac[i, r, j] * step[j]
            at[i, r] = s
            ds[i, r] = g


def _assemble(
    jac: FloatArray,
    const: FloatArray,
    x: FloatArray,
    d: int,
    tau: float,
    grad: FloatArray,
    hess: FloatArray,
    ab: FloatArray,
    hj: FloatArray,
) -> float:
    """Gradient (p1,) and lower-triangle Hessian (p1, p1) of the barrier objective at ``x``,
    in place (``hj`` (d, p1) scratch); returns the iterate's least slack
    ``min_i (a_i + t - ||b_i||)``."""
    p1 = x.shape[0]
    for j in range(p1):
        grad[j] = 0.0
        for q in range(p1):
            hess[j, q] = 0.0
    grad[p1 - 1] = -tau
    least = np.inf
    for i in range(const.shape[0]):
        det = _cone_point(jac, const, x, i, d, ab)
        norm = 0.0
        for r in range(1, d):
            norm += ab[r] * ab[r]
        least = min(least, ab[0] + x[p1 - 1] - math.sqrt(norm))
        # -log(a^2 - |b|^2): gradient g = (-2a, 2b) / det, Hessian diag(-2, 2, ..) / det + g g^T;
        # hj = H J (d, p1), then J^T hj
        ia = 2.0 / det
        for j in range(p1):
            gj = 0.0
            for r in range(d):
                gj += (-ia if r == 0 else ia) * ab[r] * jac[i, r, j]
            grad[j] += gj
            for r in range(d):
                g_r = (-ia if r == 0 else ia) * ab[r]
                hj[r, j] = (-ia if r == 0 else ia) * jac[i, r, j] + g_r * gj
        for j in range(p1):
            for q in range(j + 1):
                s = 0.0
                for r in range(d):
                    s += hj[r, j] * jac[i, r, q]
                hess[j, q] += s
    return least


def _bound(a_mat: FloatArray, y: FloatArray, d: int, scale: FloatArray, sign: float) -> float:
    """``S(s y) / T(s y)`` for the sign ``s`` (module docstring); inf when ``T = 0``.
    ``scale`` (d,): ``(mu, 1, 1[, mu])``, the factor of each component in ``(a + t, b)``."""
    top = -np.inf
    total = 0.0
    for i in range(a_mat.shape[1] // d):
        u_n = 0.0
        tang = 0.0
        for j in range(d):
            u = 0.0
            for r in range(6):
                u += a_mat[r, d * i + j] * y[r]
            if j == 0:
                u_n = sign * u
            else:
                tang += (u / scale[j]) ** 2
        tang = math.sqrt(tang)
        top = max(top, u_n + scale[0] * tang)
        total += tang
    if not total > 0.0:
        return np.inf
    return top / total


def _support(cols: FloatArray, y: FloatArray, scale: FloatArray) -> tuple[float, float]:
    """``(q, r)`` of one contact with columns ``cols`` (d, 6) along ``y`` (6,): ``r = ||v||``
    and ``q = u_n + mu r``, the contact's terms of ``S(y)`` and ``T(y)`` (module docstring;
    ``q`` is the largest ``y . w`` over the contact's cone per unit normal force)."""
    u_n = 0.0
    tang = 0.0
    for j in range(cols.shape[0]):
        u = 0.0
        for r in range(6):
            u += cols[j, r] * y[r]
        if j == 0:
            u_n = u
        else:
            tang += (u / scale[j]) ** 2
    tang = math.sqrt(tang)
    return u_n + scale[0] * tang, tang


def _fixed_support(fixed: FloatArray, y: FloatArray, scale: FloatArray) -> tuple[float, float]:
    """The fixed contacts' part of ``S(y)`` and ``T(y)``: ``max_i q_i`` and ``sum_i r_i``."""
    top, spread = -np.inf, 0.0
    for i in range(fixed.shape[0]):
        q, r = _support(fixed[i], y, scale)
        top = max(top, q)
        spread += r
    return top, spread


def _ratio(top: float, spread: float) -> float:
    """``S / T`` (``-inf`` when ``T = 0`` and ``S < 0``, ``inf`` when ``T = 0`` otherwise)."""
    if spread > 0.0:
        return top / spread
    return -np.inf if top < 0.0 else np.inf


def _remembered(
    memory: FloatArray,
    mem_fixed: FloatArray,
    n_mem: int,
    newest: int,
    cand: FloatArray,
    scale: FloatArray,
    level: float,
) -> float:
    """The first bound ``S / T <= level`` of the candidate with columns ``cand`` (d, 6) over
    the ``n_mem`` remembered directions of the ring ``memory`` (R, 6) (newest first; their
    fixed contacts' ``(max q, sum r)`` in ``mem_fixed`` (R, 2)), else inf."""
    size = memory.shape[0]
    for q in range(n_mem):
        j = newest - q
        if j < 0:
            j += size
        qc, rc = _support(cand, memory[j], scale)
        value = _ratio(max(mem_fixed[j, 0], qc), mem_fixed[j, 1] + rc)
        if value <= level:
            return value
    return np.inf


def _setup(
    fixed: FloatArray,
    cand: FloatArray,
    scale: FloatArray,
    a_mat: FloatArray,
    qr: tuple[FloatArray, FloatArray, FloatArray],
    f0: FloatArray,
    null: FloatArray,
    jac: FloatArray,
    const: FloatArray,
) -> bool:
    """The affine parametrisation of one grasp "fixed + cand": ``A``, its null space and the
    cones' ``(a, b) = const + jac @ (z, t)``; False when ``A`` has rank < 7."""
    k, d = fixed.shape[0], fixed.shape[1]
    p = null.shape[1]
    for i in range(k + 1):
        a_mat[6, d * i] = 1.0
        for j in range(d):
            for r in range(6):
                a_mat[r, d * i + j] = fixed[i, j, r] if i < k else cand[j, r]
    if not null_space(a_mat, qr[0], qr[1], qr[2], f0, null):
        return False
    for i in range(k + 1):
        for r in range(d):
            const[i, r] = scale[r] * f0[d * i + r]
            for j in range(p):
                jac[i, r, j] = scale[r] * null[d * i + r, j]
            jac[i, r, p] = -1.0 if r == 0 else 0.0
    return True


def _dual_bound(
    a_mat: FloatArray,
    qr: tuple[FloatArray, FloatArray, FloatArray],
    jac: FloatArray,
    const: FloatArray,
    x: FloatArray,
    scale: FloatArray,
    gf: FloatArray,
    nu: FloatArray,
    ab: FloatArray,
) -> float:
    """The least of ``S / T`` at ``y`` and ``-y``, ``y`` the multipliers of ``A f = e_7`` at a
    centred ``x`` (least squares of ``A^T nu = grad_f`` of the barrier, ``A^T = Q_1 R``)."""
    d = scale.shape[0]
    for i in range(const.shape[0]):
        det = _cone_point(jac, const, x, i, d, ab)
        for r in range(d):
            gf[d * i + r] = (-2.0 if r == 0 else 2.0) * scale[r] * ab[r] / det
    return _multiplier_bound(a_mat, qr, gf, nu, scale)


def _predicted_bound(
    a_mat: FloatArray,
    qr: tuple[FloatArray, FloatArray, FloatArray],
    at: FloatArray,
    ds: FloatArray,
    scale: FloatArray,
    gf: FloatArray,
    nu: FloatArray,
) -> float:
    """:func:`_dual_bound` for the multipliers of the Newton step rather than of the iterate:
    the barrier's gradient in ``f`` predicted at the full step (per contact, the gradient plus
    the Hessian times ``ds`` in the cone arguments ``at`` (n_c, d); the hard kernel's
    :func:`planner.closure._conic_kernels._predicted_bound` for any ``d``), then its least
    squares on ``A^T``. Any ``y`` bounds ``t*``, and the bound is recomputed from the
    columns."""
    d = scale.shape[0]
    for i in range(at.shape[0]):
        det = at[i, 0] * at[i, 0]
        for r in range(1, d):
            det -= at[i, r] * at[i, r]
        ia = 2.0 / det
        s = 0.0  # g . ds, g = (-2 a, 2 b) / det the gradient in (a, b)
        for r in range(d):
            s += (-ia if r == 0 else ia) * at[i, r] * ds[i, r]
        for r in range(d):
            sign = -ia if r == 0 else ia  # H = diag(-ia, ia, ..) + g g^T
            gf[d * i + r] = scale[r] * (sign * at[i, r] + sign * ds[i, r] + sign * at[i, r] * s)
    return _multiplier_bound(a_mat, qr, gf, nu, scale)


def _multiplier_bound(
    a_mat: FloatArray,
    qr: tuple[FloatArray, FloatArray, FloatArray],
    gf: FloatArray,
    nu: FloatArray,
    scale: FloatArray,
) -> float:
    """The bound for the barrier's gradient ``gf`` (n,) in ``f``: its least squares ``nu =
    R^-1 Q_1^T gf`` (7,) on ``A^T = Q_1 R``, then the least of ``S / T`` at ``y`` and ``-y``
    for ``y`` its first six entries."""
    qmat, rmat = qr[0], qr[1]
    d = scale.shape[0]
    n = a_mat.shape[1]
    for r in range(6, -1, -1):
        acc = 0.0
        for q in range(n):
            acc += qmat[q, r] * gf[q]
        for q in range(r + 1, 7):
            acc -= rmat[r, q] * nu[q]
        nu[r] = acc / rmat[r, r]
    return min(_bound(a_mat, nu, d, scale, 1.0), _bound(a_mat, nu, d, scale, -1.0))


def _centre(
    jac: FloatArray,
    const: FloatArray,
    x: FloatArray,
    d: int,
    tau: float,
    level: float,
    budget: int,
    work: tuple[FloatArray, ...],
    prove: tuple[FloatArray, tuple[FloatArray, FloatArray, FloatArray], FloatArray],
    gf: FloatArray,
    nu: FloatArray,
) -> tuple[int, int, float]:
    """Newton steps on the barrier objective at weight ``tau`` from ``x`` (updated in place),
    at most ``budget``: returns (steps taken, outcome, value) with outcome 1 when an
    iterate's least slack exceeds ``level`` (``x`` that iterate, the value its least slack),
    2 when every :data:`_BOUND_EVERY` steps the bound of a step's multipliers
    (:func:`_predicted_bound` with ``prove`` = ``(A, its QR, scale)``, ``gf`` and ``nu``
    scratch; ``nu`` left holding ``y``) proves ``t* <= level`` (the value that bound), 0 when
    centred, -1 when stuck (no descent, or no definite Hessian)."""
    grad, hess, chol, step, trial, ab, hj, at, ds = work
    p1 = x.shape[0]
    steps = 0
    while steps < budget:
        steps += 1
        least = _assemble(jac, const, x, d, tau, grad, hess, ab, hj)
        if least > level:
            return steps, 1, least
        if not newton_step(hess, grad, chol, step):
            return steps, -1, least
        decrement = 0.0
        for j in range(p1):
            decrement -= grad[j] * step[j]
        if decrement < 1e-10:
            return steps, 0, least
        _directions(jac, const, x, step, at, ds)
        if steps % _BOUND_EVERY == 0:
            upper = _predicted_bound(prove[0], prove[1], at, ds, prove[2], gf, nu)
            if upper <= level:
                return steps, 2, upper
        t_now, t_step = x[p1 - 1], step[p1 - 1]
        f_now = _along(at, ds, 0.0, t_now, t_step, tau)
        alpha = 1.0
        moved = False
        for _ in range(60):
            if _along(at, ds, alpha, t_now, t_step, tau) <= f_now - 0.25 * alpha * decrement:
                moved = True
                break
            alpha *= 0.5
        for j in range(p1):
            trial[j] = x[j] + alpha * step[j]
        if not moved:
            return steps, -1, least
        for j in range(p1):
            x[j] = trial[j]
        if decrement < 1e-6:
            return steps, 0, least
    return steps, -1, -np.inf


def _barrier(
    a_mat: FloatArray,
    qr: tuple[FloatArray, FloatArray, FloatArray],
    f0: FloatArray,
    null: FloatArray,
    jac: FloatArray,
    const: FloatArray,
    scale: FloatArray,
    level: float,
    max_steps: int,
    scratch: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    work: tuple[FloatArray, ...],
    forces: FloatArray,
    start: FloatArray,
    warm: bool,
) -> tuple[int, float, int]:
    """The barrier method on one grasp set up by :func:`_setup` (module docstring): returns
    (status, value, Newton steps) with the accepted forces (k + 1, d) written to ``forces``
    and a rejection's ``y`` (the sign that proves it) left in ``scratch[2]`` (``nu``).
    ``warm``: start from the balanced forces nearest to ``start`` (n,) (``z = N^T (start -
    f0)``), else from ``f0``."""
    x, gf, nu, ab = scratch
    k1, d = const.shape[0], const.shape[1]
    n, p1 = d * k1, x.shape[0]
    x[:] = 0.0
    if warm:
        for j in range(p1 - 1):
            s = 0.0
            for q in range(n):
                s += null[q, j] * (start[q] - f0[q])
            x[j] = s
    least = np.inf
    for i in range(k1):
        _cone_point(jac, const, x, i, d, ab)
        least = min(least, ab[0] - math.sqrt(max(0.0, np.sum(ab[1:] ** 2))))
    x[p1 - 1] = least - _START_GAP
    tau = _TAU0
    steps = 0
    prove = (a_mat, qr, scale)
    while steps < max_steps and tau <= 1e13:
        taken, outcome, least = _centre(
            jac, const, x, d, tau, level, max_steps - steps, work, prove, gf, nu
        )
        steps += taken
        if outcome == 2:
            if not _bound(a_mat, nu, d, scale, 1.0) <= level:
                nu *= -1.0  # the sign whose bound proves it
            return REJECT, least, steps
        if outcome == 1:
            for q in range(n):
                s = f0[q]
                for j in range(p1 - 1):
                    s += null[q, j] * x[j]
                forces[q // d, q % d] = s
            return ACCEPT, least, steps
        if outcome < 0:
            break
        upper = _dual_bound(a_mat, qr, jac, const, x, scale, gf, nu, ab)
        if upper <= level:
            if not _bound(a_mat, nu, d, scale, 1.0) <= level:
                nu *= -1.0  # the sign whose bound proves it
            return REJECT, upper, steps
        tau *= _GROWTH
    return UNDECIDED, np.nan, steps


def _soft_decide_scan(
    fixed: FloatArray,
    cands: FloatArray,
    friction: float,
    level: float,
    max_steps: int,
    memory: FloatArray,
    warm: bool,
    status: np.ndarray,
    value: FloatArray,
    forces: FloatArray,
    by_memory: np.ndarray,
    used: np.ndarray,
) -> None:
    """Decide each candidate (module docstring); outputs written in place.

    Parameters
    ----------
    fixed : (k, d, 6) float
        The fixed contacts' wrench columns, ``d = 4`` soft (the torsion column times
        ``gamma'``) or 3.
    cands : (U, d, 6) float
    friction : float
    level : float
        ``tol.conic``.
    max_steps : int
        Newton steps per candidate at most.
    memory : (R, 6) float
        Scratch: the ring of the last ``R`` rejections' directions, tried on each candidate
        before its barrier method (``R = 0``: none).
    warm : bool
        Start each barrier method from the balanced forces nearest to the last accepted
        candidate's (else from the least-norm ``f0``).
    status : (U,) int8
        ``ACCEPT``, ``REJECT`` or ``UNDECIDED``.
    value : (U,) float
        Accepted: the forces' least slack; rejected: the proved upper bound of ``t*``; nan
        where undecided.
    forces : (U, k + 1, d) float
        Accepted: the forces in the scaled variables (unit total normal force); 0 elsewhere.
    by_memory : (U,) int8
        1 where a remembered direction rejected the candidate, else 0.
    used : (U,) int64
        The Newton steps each candidate's barrier method took (0 where a remembered direction
        rejected it, or ``A`` is rank-deficient).
    """
    k, d = fixed.shape[0], fixed.shape[1]
    n = d * (k + 1)
    p1 = n - 6
    scale = np.ones(d)
    scale[0] = friction
    if d == 4:
        scale[3] = friction
    a_mat = np.zeros((7, n))
    qr = (np.zeros((n, n)), np.zeros((7, 7)), np.zeros((n, 7)))
    f0, null = np.zeros(n), np.zeros((n, p1 - 1))
    jac, const = np.zeros((k + 1, d, p1)), np.zeros((k + 1, d))
    ab = np.zeros(d)
    scratch = (np.zeros(p1), np.zeros(n), np.zeros(7), ab)
    work = (
        np.zeros(p1), np.zeros((p1, p1)), np.zeros((p1, p1)), np.zeros(p1), np.zeros(p1), ab,
        np.zeros((d, p1)), np.zeros((k + 1, d)), np.zeros((k + 1, d)),
    )  # fmt: skip
    size = memory.shape[0]
    mem_fixed = np.zeros((size, 2))
    n_mem, newest = 0, -1
    last = np.zeros(n)  # the last accepted forces (the scaled variables), a warm start
    have_last = False
    for c in range(cands.shape[0]):
        status[c], value[c], by_memory[c], used[c] = UNDECIDED, np.nan, 0, 0
        forces[c] = 0.0
        upper = _remembered(memory, mem_fixed, n_mem, newest, cands[c], scale, level)
        if upper <= level:
            status[c], value[c], by_memory[c] = REJECT, upper, 1
            continue
        if not _setup(fixed, cands[c], scale, a_mat, qr, f0, null, jac, const):
            continue
        status[c], value[c], used[c] = _barrier(
            a_mat, qr, f0, null, jac, const, scale, level, max_steps, scratch, work, forces[c],
            last, warm and have_last,
        )  # fmt: skip
        if status[c] == ACCEPT:
            for q in range(n):
                last[q] = forces[c, q // d, q % d]
            have_last = True
        if status[c] == REJECT and size > 0:
            newest = (newest + 1) % size
            memory[newest] = scratch[2][:6]
            mem_fixed[newest, 0], mem_fixed[newest, 1] = _fixed_support(
                fixed, memory[newest], scale
            )
            n_mem = min(n_mem + 1, size)


_kernel = KernelSet(
    globals(),
    (
        "_cone_point",
        "_along",
        "_directions",
        "_assemble",
        "newton_step",
        "null_space",
        "_bound",
        "_setup",
        "_multiplier_bound",
        "_dual_bound",
        "_predicted_bound",
        "_centre",
        "_support",
        "_fixed_support",
        "_ratio",
        "_remembered",
        "_barrier",
    ),
    ("_soft_decide_scan",),
)


def ready() -> bool:
    """The kernel is compiled, by :func:`warm_up` on the first call in a process, as the hard
    kernel's :func:`planner.closure._conic_kernels.ready` (why: there)."""
    if not _WARM[0]:
        warm_up()
    return _WARM[0]


#: rejections' directions the decision remembers (tried on each next candidate first)
MEMORY = 16


def decide(
    fixed: FloatArray, candidates: FloatArray, friction: float, level: float
) -> tuple[np.ndarray, FloatArray, FloatArray]:
    """The compiled decision (module docstring) of "fixed contacts + each candidate", with the
    last :data:`MEMORY` rejections' directions tried on each candidate first
    (:func:`decide_remembering`)."""
    status, value, forces, _, _ = decide_remembering(fixed, candidates, friction, level, MEMORY)
    return status, value, forces


def decide_remembering(
    fixed: FloatArray,
    candidates: FloatArray,
    friction: float,
    level: float,
    memory: int,
    warm: bool = True,
) -> tuple[np.ndarray, FloatArray, FloatArray, np.ndarray, np.ndarray]:
    """The compiled decision (module docstring) of "fixed contacts + each candidate": before a
    candidate's barrier method, the directions ``y`` that proved the last ``memory``
    rejections (neighbouring candidates are mostly separated by the same ones) are tried as
    its proof, ``S(y) / T(y) <= level`` (a few dot products a direction against a barrier
    method of tens of Newton steps).

    Parameters
    ----------
    fixed : (k, d, 6) float
        The fixed contacts' wrench columns (:func:`planner.closure.coulomb.contact_basis`, soft
        ones with the torsion column times ``gamma'``).
    candidates : (U, d, 6) float
    friction : float
    level : float
        ``tol.conic``.
    memory : int
        Directions remembered (0: none, every candidate's own barrier method).
    warm : bool
        Start each barrier method from the balanced forces nearest to the last accepted
        candidate's (neighbouring candidates' forces are close; an accepted iterate is
        checked like any other), else from the least-norm balanced forces.

    Returns
    -------
    status : (U,) int8
        ``ACCEPT``, ``REJECT`` or ``UNDECIDED``.
    value : (U,) float
        The least slack of the accepted forces; the proved upper bound of ``t*`` of the
        rejected; nan where undecided.
    forces : (U, k + 1, d) float
        The accepted forces (unit total normal force, the scaled variables), fixed contacts
        first; 0 elsewhere.
    by_memory : (U,) bool
        Rejected by a remembered direction.
    steps : (U,) int
        The Newton steps of each candidate's barrier method (0 where a remembered direction
        rejected it, or ``A`` is rank-deficient).
    """
    u = len(candidates)
    status = np.zeros(u, dtype=np.int8)
    value = np.full(u, np.nan)
    forces = np.zeros((u, len(fixed) + 1, fixed.shape[1]))
    by_memory = np.zeros(u, dtype=np.int8)
    used = np.zeros(u, dtype=np.int64)
    if u:
        _kernel("_soft_decide_scan")(
            kernel_input(fixed),
            kernel_input(candidates),
            float(friction),
            float(level),
            MAX_STEPS,
            np.zeros((max(0, int(memory)), 6)),
            bool(warm),
            status,
            value,
            forces,
            by_memory,
            used,
        )
    return status, value, forces, by_memory.astype(bool), used


def warm_up() -> None:
    """Compile (or load from the cache) the kernel, once per process."""
    if _WARM[0]:
        return
    with _WARM_LOCK:
        if _WARM[0]:
            return
        rng = np.random.default_rng(0)
        decide(rng.normal(size=(3, 4, 6)), rng.normal(size=(2, 4, 6)), 0.5, 1e-7)
        _WARM[0] = True
