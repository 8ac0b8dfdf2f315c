"""A compiled decision of the Coulomb margin program for hard fingers (numba).

The candidates the brackets of :mod:`planner.closure.bracket` leave open each need the sign of
the optimum ``t*`` of the margin program of :mod:`planner.closure.coulomb` (``t* > tol.conic``:
force closure). Here one compiled loop per candidate runs a small barrier method on that
program and stops as soon as the sign is *proved* either way:

* **the program.** The balanced forces with a unit total normal force are the affine space
  ``f = f0 + N z`` (``A f = e_7`` with ``A = [G; 1 1 ... 1 on the normal components]``, from the
  SVD of the 7 x 3K matrix ``A``; ``N`` its null space). The barrier method maximises ``t`` over
  ``(z, t)`` with the barrier ``-sum_i log((mu f_n,i - t)^2 - ||f_t,i||^2)`` of the cones
  ``||f_t,i|| <= mu f_n,i - t``, starting from ``z = 0`` and ``t`` ``_START_GAP`` below the
  least slack (strictly feasible: ``t`` is free), Newton steps with a backtracking line search
  (the cones' arguments are affine in ``(z, t)``: each trial updates them along the step), the
  barrier's weight ``_TAU0`` at first and ``_GROWTH`` times larger after each centering.
* **accept.** Every iterate is strictly feasible, so its forces have every slack
  ``mu f_n,i - ||f_t,i|| > t``; once the least slack exceeds ``tol.conic`` the forces are
  returned (the caller checks them as a certificate, like the conic program's: nothing is
  trusted).
* **reject.** For any ``y`` in R^6, with ``u_i = G_i^T y`` (the components along ``n_in``,
  ``t1``, ``t2`` of contact ``i``), every feasible point with ``t > 0`` has ``f_n,i >= 0`` and
  ``0 = y . G f = sum_i u_i . f_i <= sum_i f_n,i (u_n,i + mu ||u_t,i||) - t sum_i ||u_t,i||``,
  so ``t* <= S(y) / T(y)`` with ``S = max_i (u_n,i + mu ||u_t,i||)`` and ``T = sum_i
  ||u_t,i||``. After each centering ``y`` is read from the multipliers of ``A f = e_7``
  (least squares of the barrier's gradient on ``A^T``), and every ``_BOUND_EVERY`` Newton
  steps from the Newton step's own multipliers (the same least squares of the gradient
  predicted at the full step, :func:`_predicted_bound`), and both ``y`` and ``-y`` are
  tried: a bound ``<= tol.conic`` rejects (the bound is recomputed from ``G``, whatever the
  iterate's accuracy).
  The rejecting directions of the call's earlier candidates (the last ``_POOL``) are tried on
  each candidate first, with its own columns: neighbouring candidates are often rejected by
  the same one (on cylinder546 of bench/friction.py most are), at a few dot products each.
* **undecided.** Neither within the step budget (``t*`` within about ``1e-9`` of ``tol.conic``,
  or a rank-deficient ``A``): the caller runs clarabel's program for those.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from planner._types import FloatArray
from planner.closure._kernels import KernelSet, kernel_input

#: values of the ``status`` output
UNDECIDED, ACCEPT, REJECT = 0, 1, 2
#: values of :func:`circumscribed`'s ``status``: neither rejects, a facet separates, the
#: circumscribed polygon test rejects
OPEN, SEPARATED, POLYGON_REJECT = 0, 1, 2
#: Newton steps per candidate at most (all centerings together)
MAX_STEPS = 200
#: the barrier weight grows by this factor after each centering, and the weight of the first
#: centering: on the candidates the brackets leave in bench/friction.py (20 fixed-contact sets
#: on the four Table I objects) 1000 and 30 take 35% fewer Newton steps than 10 and 10, with
#: none undecided (larger still left some undecided, for clarabel); the verdicts are proved
#: either way, only the steps change
_GROWTH = 30.0
_TAU0 = 1000.0
#: the first iterate's ``t`` lies this far below its least slack (unit total normal force):
#: on the same candidates 0.1 takes about 10% less time than 1.0 (the first steps are less
#: damped), with the same verdicts and none undecided
_START_GAP = 0.1
#: the directions of this many earlier rejections (in the same call) are tried on each
#: candidate before its barrier method: neighbouring candidates are often rejected by the same
#: direction, each a proof like any other (the bound ``S(y) / T(y)`` from the candidate's
#: own columns)
_POOL = 16
#: every this many Newton steps the bound of the step's multipliers is tried too (not only
#: after a centering): a rejection is proved by any ``y``, and an early one saves the rest of
#: the centering
_BOUND_EVERY = 2

_WARM = [False]
_WARM_LOCK = threading.Lock()


def _bound(a_mat: FloatArray, y: FloatArray, n_c: int, friction: float, sign: float) -> float:
    """``S(s y) / T(s y)`` for the sign ``s`` (module docstring); inf when ``T = 0``."""
    top = -np.inf
    total = 0.0
    for i in range(n_c):
        u0, u1, u2 = 0.0, 0.0, 0.0
        for r in range(6):
            u0 += a_mat[r, 3 * i] * y[r]
            u1 += a_mat[r, 3 * i + 1] * y[r]
            u2 += a_mat[r, 3 * i + 2] * y[r]
        tang = math.sqrt(u1 * u1 + u2 * u2)
        top = max(top, sign * u0 + friction * tang)
        total += tang
    if not total > 0.0:
        return np.inf
    return top / total


def null_space(
    a_mat: FloatArray,
    qmat: FloatArray,
    rmat: FloatArray,
    work: FloatArray,
    f0: FloatArray,
    null: FloatArray,
) -> bool:
    """Householder QR ``A^T = Q R`` of ``a_mat`` (7, n): ``qmat`` (n, n) orthogonal, ``rmat``
    (7, 7) upper triangular; ``null`` (n, n - 7) the null space of ``A`` (the last columns of
    ``Q``) and ``f0`` (n,) the least-norm solution of ``A f = e_7``. False when ``A`` is
    (numerically) of rank < 7."""
    n = a_mat.shape[1]
    for q in range(n):
        for r in range(7):
            work[q, r] = a_mat[r, q]
        for r in range(n):
            qmat[q, r] = 1.0 if q == r else 0.0
    v = np.empty(n)
    big = 0.0
    for j in range(7):
        norm = 0.0
        for q in range(j, n):
            norm += work[q, j] * work[q, j]
        norm = math.sqrt(norm)
        if not norm > 0.0:
            return False
        alpha = -norm if work[j, j] >= 0.0 else norm
        vv = 0.0
        for q in range(j, n):
            v[q] = work[q, j]
        v[j] -= alpha
        for q in range(j, n):
            vv += v[q] * v[q]
        if vv > 0.0:
            for col in range(j, 7):
                dot = 0.0
                for q in range(j, n):
                    dot += v[q] * work[q, col]
                dot *= 2.0 / vv
                for q in range(j, n):
                    work[q, col] -= dot * v[q]
            for row in range(n):
                dot = 0.0
                for q in range(j, n):
                    dot += qmat[row, q] * v[q]
                dot *= 2.0 / vv
                for q in range(j, n):
                    qmat[row, q] -= dot * v[q]
        big = max(big, abs(work[j, j]))
    for j in range(7):
        for col in range(7):
            rmat[j, col] = work[j, col] if col >= j else 0.0
    for j in range(7):
        if not abs(rmat[j, j]) > 1e-12 * big:
            return False
    # f0 = Q_1 y with R^T y = e_7
    y = np.zeros(7)
    for j in range(7):
        acc = 1.0 if j == 6 else 0.0
        for q in range(j):
            acc -= rmat[q, j] * y[q]
        y[j] = acc / rmat[j, j]
    for q in range(n):
        acc = 0.0
        for j in range(7):
            acc += qmat[q, j] * y[j]
        f0[q] = acc
        for j in range(n - 7):
            null[q, j] = qmat[q, 7 + j]
    return True


def newton_step(hess: FloatArray, grad: FloatArray, chol: FloatArray, step: FloatArray) -> bool:
    """``step = -H^-1 grad`` by Cholesky (lower triangle of ``hess``), a growing ridge when it
    is not definite; False when even that fails."""
    p1 = grad.shape[0]
    ridge = 0.0
    ok = False
    for attempt in range(4):
        ok = True
        for j in range(p1):
            for q2 in range(j + 1):
                s = hess[j, q2] + (ridge if j == q2 else 0.0)
                for q in range(q2):
                    s -= chol[j, q] * chol[q2, q]
                if j == q2:
                    if not s > 0.0:
                        ok = False
                        break
                    chol[j, j] = math.sqrt(s)
                else:
                    chol[j, q2] = s / chol[q2, q2]
            if not ok:
                break
        if ok:
            break
        scale = 0.0
        for j in range(p1):
            scale = max(scale, abs(hess[j, j]))
        ridge = 1e-12 * scale * 10.0 ** (3 * attempt) + 1e-300
    if not ok:
        return False
    for j in range(p1):
        s = -grad[j]
        for q in range(j):
            s -= chol[j, q] * step[q]
        step[j] = s / chol[j, j]
    for j in range(p1 - 1, -1, -1):
        s = step[j]
        for q in range(j + 1, p1):
            s -= chol[q, j] * step[q]
        step[j] = s / chol[j, j]
    return True


def _decide_scan(
    fixed: FloatArray,
    cands: FloatArray,
    friction: float,
    level: float,
    max_steps: int,
    status: np.ndarray,
    value: FloatArray,
    forces: FloatArray,
    used: np.ndarray,
) -> None:
    """Decide each candidate (module docstring); outputs written in place.

    Parameters
    ----------
    fixed : (k, 3, 6) float
        The fixed contacts' wrench columns (unit forces along ``n_in``, ``t1``, ``t2``).
    cands : (U, 3, 6) float
        Each candidate's.
    friction : float
    level : float
        ``tol.conic``.
    max_steps : int
        Newton steps per candidate at most.
    status : (U,) int8
        ``ACCEPT``, ``REJECT`` or ``UNDECIDED``.
    value : (U,) float
        Accepted: the forces' least slack (a lower bound of ``t*``); rejected: the upper bound
        ``S / T`` of ``t*``; nan where undecided.
    forces : (U, k + 1, 3) float
        Accepted: the forces (fixed contacts first, unit total normal force); 0 elsewhere.
    used : (U,) int
        The Newton steps each candidate took (0: rejected by a pooled direction, or a
        rank-deficient ``A``).
    """
    # one piece: numba compiles the loop over candidates and Newton steps as a whole (the
    # affine basis, the barrier steps, the proofs); split, each piece is a call in the hot loop
    k = fixed.shape[0]
    n_c = k + 1
    n = 3 * n_c
    p = n - 7
    p1 = p + 1
    a_mat = np.zeros((7, n))
    for i in range(n_c):
        a_mat[6, 3 * i] = 1.0
    jac = np.zeros((n_c, 3, p1))
    const = np.zeros((n_c, 3))
    null = np.zeros((n, p))
    f0 = np.zeros(n)
    x = np.zeros(p1)
    grad = np.zeros(p1)
    hess = np.zeros((p1, p1))
    step = np.zeros(p1)
    chol = np.zeros((p1, p1))
    gf = np.zeros(n)
    nu = np.zeros(7)
    abx = np.zeros((n_c, 3))
    dab = np.zeros((n_c, 3))
    qmat = np.zeros((n, n))
    rmat = np.zeros((7, 7))
    work = np.zeros((n, 7))
    # directions of earlier rejections, the latest hit first, and their fixed part
    pool = np.zeros((_POOL, 8))
    n_pool = 0
    for c in range(cands.shape[0]):
        status[c] = UNDECIDED
        value[c] = np.nan
        used[c] = 0
        for i in range(n_c):
            for j in range(3):
                forces[c, i, j] = 0.0
        for i in range(n_c):
            for j in range(3):
                for r in range(6):
                    a_mat[r, 3 * i + j] = fixed[i, j, r] if i < k else cands[c, j, r]
        upper = _pooled_bound(a_mat, pool, n_pool, n_c, friction, level)
        if upper <= level:
            status[c] = REJECT
            value[c] = upper
            continue
        if not null_space(a_mat, qmat, rmat, work, f0, null):
            continue
        # contact i: a = mu f_n - t, b = f_t, as const + jac @ (z, t)
        for i in range(n_c):
            const[i, 0] = friction * f0[3 * i]
            const[i, 1] = f0[3 * i + 1]
            const[i, 2] = f0[3 * i + 2]
            for j in range(p):
                jac[i, 0, j] = friction * null[3 * i, j]
                jac[i, 1, j] = null[3 * i + 1, j]
                jac[i, 2, j] = null[3 * i + 2, j]
            jac[i, 0, p] = -1.0
            jac[i, 1, p] = 0.0
            jac[i, 2, p] = 0.0
        least = np.inf
        for i in range(n_c):
            least = min(least, const[i, 0] - math.sqrt(const[i, 1] ** 2 + const[i, 2] ** 2))
        for j in range(p):
            x[j] = 0.0
        x[p] = least - _START_GAP
        tau = _TAU0
        steps = 0
        done = False
        while steps < max_steps and not done:
            # centering: Newton steps on the barrier objective at weight tau
            while steps < max_steps:
                steps += 1
                for j in range(p1):
                    grad[j] = 0.0
                    for q2 in range(p1):
                        hess[j, q2] = 0.0
                grad[p] = -tau
                least = np.inf
                f_now = -tau * x[p]
                for i in range(n_c):
                    for r in range(3):
                        acc = const[i, r]
                        for j in range(p1):
                            acc += jac[i, r, j] * x[j]
                        abx[i, r] = acc
                    a, b1, b2 = abx[i, 0], abx[i, 1], abx[i, 2]
                    det = a * a - b1 * b1 - b2 * b2
                    f_now -= math.log(det)
                    least = min(least, a + x[p] - math.sqrt(b1 * b1 + b2 * b2))
                    # gradient and Hessian of -log(a^2 - |b|^2) in (a, b1, b2)
                    ga = -2.0 * a / det
                    g1 = 2.0 * b1 / det
                    g2 = 2.0 * b2 / det
                    ia = 2.0 / det
                    for j in range(p1):
                        ja0, ja1, ja2 = jac[i, 0, j], jac[i, 1, j], jac[i, 2, j]
                        grad[j] += ga * ja0 + g1 * ja1 + g2 * ja2
                        # H = -ia diag(1, -1, -1) + g g^T (the barrier's Hessian)
                        hj0 = -ia * ja0 + ga * (ga * ja0 + g1 * ja1 + g2 * ja2)
                        hj1 = ia * ja1 + g1 * (ga * ja0 + g1 * ja1 + g2 * ja2)
                        hj2 = ia * ja2 + g2 * (ga * ja0 + g1 * ja1 + g2 * ja2)
                        for q2 in range(j + 1):
                            hess[j, q2] += (
                                hj0 * jac[i, 0, q2] + hj1 * jac[i, 1, q2] + hj2 * jac[i, 2, q2]
                            )
                if least > level:
                    # an iterate strictly inside every cone, its least slack above the level
                    for i in range(n_c):
                        for j in range(3):
                            s = f0[3 * i + j]
                            for q2 in range(p):
                                s += null[3 * i + j, q2] * x[q2]
                            forces[c, i, j] = s
                    status[c] = ACCEPT
                    value[c] = least
                    done = True
                    break
                if not newton_step(hess, grad, chol, step):  # Cholesky, a ridge if needed
                    steps = max_steps
                    break
                decrement = 0.0
                for j in range(p1):
                    decrement -= grad[j] * step[j]
                if decrement < 1e-10:
                    break
                _step_arguments(jac, step, dab, n_c, p1)
                if steps % _BOUND_EVERY == 0:
                    # a bound from the multipliers of this Newton step (any y bounds t*)
                    upper = _predicted_bound(a_mat, qmat, rmat, abx, dab, gf, nu, n_c, friction)
                    if upper <= level:
                        status[c] = REJECT
                        value[c] = upper
                        n_pool = _remember(pool, n_pool, nu, a_mat, n_c, friction)
                        done = True
                        break
                alpha = _line_search(abx, step, dab, x[p], tau, f_now, decrement, n_c, p1)
                if not alpha > 0.0:
                    steps = max_steps
                    break
                for j in range(p1):
                    x[j] += alpha * step[j]
                if decrement < 1e-6:
                    break
            if done or steps >= max_steps:
                break
            upper = _dual_bound(a_mat, qmat, rmat, const, jac, x, gf, nu, n_c, friction)
            if upper <= level:
                status[c] = REJECT
                value[c] = upper
                n_pool = _remember(pool, n_pool, nu, a_mat, n_c, friction)
                done = True
                break
            tau *= _GROWTH
            if tau > 1e13:
                break
        used[c] = steps


def _pooled_bound(
    a_mat: FloatArray, pool: FloatArray, n_pool: int, n_c: int, friction: float, level: float
) -> float:
    """The first bound ``S(y) / T(y)`` (module docstring) at most ``level`` over the pooled
    directions ``pool[:n_pool]`` for the grasp whose columns are ``a_mat``'s first six rows,
    the direction that gave it moved to the front; ``inf`` when none is. Each row of
    ``pool`` (8,) holds the direction (6) and the fixed contacts' part of its bound, the
    largest ``u_n + mu ||u_t||`` and the sum of ``||u_t||`` over the first ``n_c - 1``
    contacts (the same for every candidate of the call, :func:`_remember`): only the
    candidate's contact is computed here, the same sums in the same order as
    :func:`_bound`'s."""
    k = n_c - 1
    for q in range(n_pool):
        u0, u1, u2 = 0.0, 0.0, 0.0
        for r in range(6):
            u0 += a_mat[r, 3 * k] * pool[q, r]
            u1 += a_mat[r, 3 * k + 1] * pool[q, r]
            u2 += a_mat[r, 3 * k + 2] * pool[q, r]
        tang = math.sqrt(u1 * u1 + u2 * u2)
        top = max(pool[q, 6], u0 + friction * tang)
        total = pool[q, 7] + tang
        upper = top / total if total > 0.0 else np.inf
        if upper <= level:
            for q2 in range(q, 0, -1):
                for r in range(8):
                    pool[q2, r], pool[q2 - 1, r] = pool[q2 - 1, r], pool[q2, r]
            return upper
    return np.inf


def _remember(
    pool: FloatArray, n_pool: int, nu: FloatArray, a_mat: FloatArray, n_c: int, friction: float
) -> int:
    """Put the rejecting direction ``y = +-nu[:6]`` (the sign whose bound is the lesser) at the
    front of ``pool`` (the last of ``_POOL`` drops out), with the fixed contacts' part of its
    bound (:func:`_pooled_bound`); returns the new count."""
    sign = 1.0
    if _bound(a_mat, nu, n_c, friction, -1.0) < _bound(a_mat, nu, n_c, friction, 1.0):
        sign = -1.0
    count = min(n_pool + 1, pool.shape[0])
    for q in range(count - 1, 0, -1):
        for r in range(8):
            pool[q, r] = pool[q - 1, r]
    for r in range(6):
        pool[0, r] = sign * nu[r]
    top = -np.inf
    total = 0.0
    for i in range(n_c - 1):
        u0, u1, u2 = 0.0, 0.0, 0.0
        for r in range(6):
            u0 += a_mat[r, 3 * i] * pool[0, r]
            u1 += a_mat[r, 3 * i + 1] * pool[0, r]
            u2 += a_mat[r, 3 * i + 2] * pool[0, r]
        tang = math.sqrt(u1 * u1 + u2 * u2)
        top = max(top, u0 + friction * tang)
        total += tang
    pool[0, 6] = top
    pool[0, 7] = total
    return count


def _step_arguments(jac: FloatArray, step: FloatArray, dab: FloatArray, n_c: int, p1: int) -> None:
    """``dab = jac @ step`` (n_c, 3): the change of each contact's cone arguments
    ``(a, b1, b2)`` along the Newton step ``step`` (p1,)."""
    for i in range(n_c):
        for r in range(3):
            acc = 0.0
            for j in range(p1):
                acc += jac[i, r, j] * step[j]
            dab[i, r] = acc


def _predicted_bound(
    a_mat: FloatArray,
    qmat: FloatArray,
    rmat: FloatArray,
    abx: FloatArray,
    dab: FloatArray,
    gf: FloatArray,
    nu: FloatArray,
    n_c: int,
    friction: float,
) -> float:
    """:func:`_dual_bound` for the multipliers of the Newton step rather than of the iterate:
    the barrier's gradient in ``f`` predicted at the full step (per contact, the gradient
    plus the Hessian times ``dab`` in the cone arguments ``abx`` (n_c, 3)), then its least
    squares on ``A^T`` as there (``nu`` (7,), ``gf`` (3 n_c,) scratch). Near the central
    path these are the Newton system's own multipliers of ``A f = e_7``, closer to the
    optimum's than the iterate's (on the candidates the brackets leave in bench/friction.py,
    11-15% fewer Newton steps for the same verdicts); any ``y`` bounds ``t*``, and the bound
    is recomputed from the columns."""
    for i in range(n_c):
        a, b1, b2 = abx[i, 0], abx[i, 1], abx[i, 2]
        det = a * a - b1 * b1 - b2 * b2
        ga = -2.0 * a / det
        g1 = 2.0 * b1 / det
        g2 = 2.0 * b2 / det
        ia = 2.0 / det
        d0, d1, d2 = dab[i, 0], dab[i, 1], dab[i, 2]
        s = ga * d0 + g1 * d1 + g2 * d2  # H = -ia diag(1, -1, -1) + g g^T, as in the step
        gf[3 * i] = friction * (ga - ia * d0 + ga * s)
        gf[3 * i + 1] = g1 + ia * d1 + g1 * s
        gf[3 * i + 2] = g2 + ia * d2 + g2 * s
    return _multiplier_bound(a_mat, qmat, rmat, gf, nu, n_c, friction)


def _line_search(
    abx: FloatArray,
    step: FloatArray,
    dab: FloatArray,
    t_now: float,
    tau: float,
    f_now: float,
    decrement: float,
    n_c: int,
    p1: int,
) -> float:
    """The backtracking step length along ``step`` from the iterate whose cone arguments
    ``(a, b1, b2)`` per contact are ``abx`` (n_c, 3) and whose ``t`` is ``t_now``: the first
    of 1, 1/2, 1/4, ... (60 at most) that keeps every cone strictly feasible and lowers the
    barrier objective (value ``f_now``) by at least a quarter of ``alpha`` times the Newton
    decrement (Armijo); 0 when none does. The arguments are affine in the iterate, so each
    trial costs one update of ``abx`` by ``alpha dab`` (``dab = jac @ step``,
    :func:`_step_arguments`)."""
    alpha = 1.0
    for _ in range(60):
        value = -tau * (t_now + alpha * step[p1 - 1])
        inside = True
        for i in range(n_c):
            a = abx[i, 0] + alpha * dab[i, 0]
            b1 = abx[i, 1] + alpha * dab[i, 1]
            b2 = abx[i, 2] + alpha * dab[i, 2]
            det = a * a - b1 * b1 - b2 * b2
            if not (a > 0.0 and det > 0.0):
                inside = False
                break
            value -= math.log(det)
        if inside and value <= f_now - 0.25 * alpha * decrement:
            return alpha
        alpha *= 0.5
    return 0.0


def _dual_bound(
    a_mat: FloatArray,
    qmat: FloatArray,
    rmat: FloatArray,
    const: FloatArray,
    jac: FloatArray,
    x: FloatArray,
    gf: FloatArray,
    nu: FloatArray,
    n_c: int,
    friction: float,
) -> float:
    """The least of ``S(y) / T(y)`` and ``S(-y) / T(-y)`` (module docstring) for ``y`` the
    multipliers of ``A f = e_7`` at the iterate ``x``: the least squares solution ``nu`` (7,)
    of ``A^T nu = `` the barrier's gradient in ``f`` (``gf``, scratch), from ``A^T = Q_1 R``;
    ``y`` is its first six entries (``_bound`` reads those). Any ``y`` gives an upper bound of
    ``t*``: a centred iterate's is close to the optimum, an earlier one's may already prove
    ``t* <= level``."""
    p1 = x.shape[0]
    for i in range(n_c):
        a = const[i, 0]
        b1 = const[i, 1]
        b2 = const[i, 2]
        for j in range(p1):
            a += jac[i, 0, j] * x[j]
            b1 += jac[i, 1, j] * x[j]
            b2 += jac[i, 2, j] * x[j]
        det = a * a - b1 * b1 - b2 * b2
        gf[3 * i] = -2.0 * friction * a / det
        gf[3 * i + 1] = 2.0 * b1 / det
        gf[3 * i + 2] = 2.0 * b2 / det
    return _multiplier_bound(a_mat, qmat, rmat, gf, nu, n_c, friction)


def _multiplier_bound(
    a_mat: FloatArray,
    qmat: FloatArray,
    rmat: FloatArray,
    gf: FloatArray,
    nu: FloatArray,
    n_c: int,
    friction: float,
) -> float:
    """The bound of :func:`_dual_bound` for the barrier's gradient ``gf`` (3 n_c,): its least
    squares ``nu = R^-1 Q_1^T gf`` (7,) on ``A^T = Q_1 R``, then the least of ``S(y) / T(y)``
    and ``S(-y) / T(-y)`` for ``y`` its first six entries."""
    n = 3 * n_c
    for r in range(6, -1, -1):
        acc = 0.0
        for q in range(n):
            acc += qmat[q, r] * gf[q]
        for q in range(r + 1, 7):
            acc -= rmat[r, q] * nu[q]
        nu[r] = acc / rmat[r, r]
    return min(_bound(a_mat, nu, n_c, friction, 1.0), _bound(a_mat, nu, n_c, friction, -1.0))


def _check_scan(
    fixed: FloatArray,
    cands: FloatArray,
    forces: FloatArray,
    friction: float,
    ratio: float,
    low: float,
    high0: float,
    rank_tol: float,
    strict: float,
    lip: float,
    valid: np.ndarray,
    slack: FloatArray,
) -> None:
    """The bounded certificate checks of
    :func:`planner.closure.coulomb.check_forces_candidates`, one loop per grasp (``valid``
    (U,) bool and ``slack`` (U,) float written in place): columns ``fixed`` (k, d, 6) and
    ``cands`` (U, d, 6) unscaled, ``forces`` (U, k + 1, d); each contact's slack
    ``mu f_n - ||(f_t1, f_t2)||`` for hard fingers (d = 3), ``mu f_n - ||(f_t1, f_t2,
    ratio tau')||`` with the torsion ``tau'`` for soft ones (d = 4, ``ratio = mu / gamma'``);
    ``low`` the fixed contacts' ``sigma_min``, ``high0`` their ``sigma_max``."""
    k, d = fixed.shape[0], fixed.shape[1]
    net = np.empty(6)
    for u in range(cands.shape[0]):
        finite = True
        least = np.inf
        total = 0.0
        for r in range(6):
            net[r] = 0.0
        norm2 = 0.0
        for i in range(k + 1):
            tang = 0.0
            for j in range(d):
                f = forces[u, i, j]
                if not np.isfinite(f):
                    finite = False
                if j == 1 or j == 2:
                    tang += f * f
                elif j == 3:
                    tang += (ratio * f) ** 2
                for r in range(6):
                    col = fixed[i, j, r] if i < k else cands[u, j, r]
                    net[r] += f * col
                    if i == k:
                        norm2 += col * col
            least = min(least, friction * forces[u, i, 0] - math.sqrt(tang))
            total += forces[u, i, 0]
        residual = 0.0
        for r in range(6):
            residual += net[r] * net[r]
        residual = math.sqrt(residual)
        high = math.sqrt(high0 * high0 + norm2)
        slack[u] = least
        valid[u] = (
            finite
            and low > rank_tol * high
            and least > strict * max(total, 1e-300)
            and residual * lip / low < least
        )


def _interior_scan(
    idx: np.ndarray,
    coef: FloatArray,
    dense: FloatArray,
    use_dense: np.ndarray,
    ok: np.ndarray,
    extra: FloatArray,
    witness: FloatArray,
    local_edges: FloatArray,
    forces: FloatArray,
) -> None:
    """The local forces of :func:`planner.closure.bracket._interior_certificates` from the
    generators' weights, one loop per candidate (``forces`` (U, k + 1, 3) written in place).

    Row ``u`` weighs the fixed generators ``coef[u]`` at ``idx[u]`` (a certificate basis)
    or, where ``use_dense[u]``, ``dense[u]`` (non-negative least squares), each plus
    ``extra[u]``; contact ``c``'s force is ``sum_j w[c m + j] local_edges[j]``, the
    candidate's ``(1 + extra, witness)``, all divided by their total normal force; 0 where
    not ``ok[u]``. ``local_edges`` (m, 3): the unit edges ``(f_n, f_t1, f_t2)``."""
    n_cand = idx.shape[0]
    m = local_edges.shape[0]
    k = forces.shape[1] - 1
    weights = np.empty(k * m)
    for u in range(n_cand):
        for c in range(k + 1):
            for d in range(3):
                forces[u, c, d] = 0.0
        if not ok[u]:
            continue
        if use_dense[u]:
            for j in range(k * m):
                weights[j] = dense[u, j]
        else:
            for j in range(k * m):
                weights[j] = 0.0
            for b in range(idx.shape[1]):
                weights[idx[u, b]] = coef[u, b]
        e = extra[u]
        for c in range(k):
            for j in range(m):
                w = weights[c * m + j] + e
                for d in range(3):
                    forces[u, c, d] += w * local_edges[j, d]
        forces[u, k, 0] = 1.0 + e
        forces[u, k, 1] = witness[u, 0]
        forces[u, k, 2] = witness[u, 1]
        total = 0.0
        for c in range(k + 1):
            total += forces[u, c, 0]
        for c in range(k + 1):
            for d in range(3):
                forces[u, c, d] /= total


def _target_scan(
    cands: FloatArray,
    witness: FloatArray,
    depth: FloatArray,
    fixed_sum: FloatArray,
    target: FloatArray,
    extra: FloatArray,
) -> None:
    """The shifted targets of :func:`planner.closure.bracket._interior_certificates` for hard
    fingers, one loop per candidate (``target`` (U, 6) and ``extra`` (U,) written in place):
    ``g = c_n + x1 c_1 + x2 c_2`` (``cands`` (U, 3, 6), ``witness`` (U, 2)), ``total = S + c_n``
    (``fixed_sum`` (6,): ``S``), ``e = depth / (4 ||total||)`` (``2 ||total||`` for an
    infinite ``depth``, over the same) and ``target = g + e total``."""
    for u in range(cands.shape[0]):
        norm2 = 0.0
        for r in range(6):
            t = fixed_sum[r] + cands[u, 0, r]
            norm2 += t * t
        norm = max(math.sqrt(norm2), 1e-300)
        d = depth[u]
        e = 0.25 * (d if np.isfinite(d) else 2.0 * norm) / norm
        extra[u] = e
        for r in range(6):
            g = cands[u, 0, r] + (witness[u, 0] * cands[u, 1, r] + witness[u, 1] * cands[u, 2, r])
            target[u, r] = g + e * (fixed_sum[r] + cands[u, 0, r])


def _separation_scan(
    fixed: FloatArray,
    cands: FloatArray,
    rows: np.ndarray,
    directions: FloatArray,
    friction: float,
    level: float,
    bound: FloatArray,
    best: np.ndarray,
) -> None:
    """The bounds of :func:`planner.closure.bracket.separating_bounds`, one loop per
    candidate ``cands[rows[u]]`` (``bound`` (U,) float and ``best`` (U,) int written in place,
    U = ``len(rows)``): the first direction whose bound is at most ``level``, else the least
    bound (``best`` -1 and ``bound`` inf without directions). The directions are tried in an
    adaptive order, the last one that separated first: neighbouring candidates are mostly
    separated by the same one (as in the exact test's facet order,
    :mod:`planner.closure._kernels`)."""
    n_dir = directions.shape[0]
    top_fixed = np.empty(n_dir)
    spread_fixed = np.empty(n_dir)
    _fixed_support(fixed, directions, friction, top_fixed, spread_fixed)
    order = np.arange(n_dir)  # the last direction that separated first (move to front)
    h = np.empty((n_dir, 3))
    for c in range(rows.shape[0]):
        bound[c], best[c] = _separate(
            cands, rows[c], directions, friction, level, top_fixed, spread_fixed, order, h
        )


def _fixed_support(
    fixed: FloatArray,
    directions: FloatArray,
    friction: float,
    top_fixed: FloatArray,
    spread_fixed: FloatArray,
) -> None:
    """Per direction (D,): the fixed contacts' largest ``q`` and their sum of ``r``
    (:func:`planner.closure.bracket.separating_bounds`), written to ``top_fixed`` and
    ``spread_fixed``."""
    k = fixed.shape[0]
    for j in range(directions.shape[0]):
        top, spread = -np.inf, 0.0
        for i in range(k):
            un, u1, u2 = 0.0, 0.0, 0.0
            for r in range(6):
                un += fixed[i, 0, r] * directions[j, r]
                u1 += fixed[i, 1, r] * directions[j, r]
                u2 += fixed[i, 2, r] * directions[j, r]
            tang = math.sqrt(u1 * u1 + u2 * u2)
            top = max(top, un + friction * tang)
            spread += tang
        top_fixed[j] = top
        spread_fixed[j] = spread


def _separate(
    cands: FloatArray,
    row: int,
    directions: FloatArray,
    friction: float,
    level: float,
    top_fixed: FloatArray,
    spread_fixed: FloatArray,
    order: np.ndarray,
    h: FloatArray,
) -> tuple[float, int]:
    """One candidate ``cands[row]`` of :func:`_separation_scan`: ``(bound, direction)``, the
    directions tried in ``order`` (updated: a separating one moves to the front) until one's
    bound is at most ``level``; ``h[j]`` (D, 3) gets ``cands[row] @ directions[j]`` for every
    direction tried (all of them when none separates)."""
    least = np.inf
    pick = -1
    for q in range(directions.shape[0]):
        j = order[q]
        un, u1, u2 = 0.0, 0.0, 0.0
        for r in range(6):
            un += cands[row, 0, r] * directions[j, r]
            u1 += cands[row, 1, r] * directions[j, r]
            u2 += cands[row, 2, r] * directions[j, r]
        h[j, 0], h[j, 1], h[j, 2] = un, u1, u2
        tang = math.sqrt(u1 * u1 + u2 * u2)
        top = max(top_fixed[j], un + friction * tang)
        spread = spread_fixed[j] + tang
        if spread > 0.0:
            value = top / spread
        elif top < 0.0:
            value = -np.inf
        else:
            value = np.inf
        if value < least or pick < 0:
            least = value
            pick = j
        if least <= level:
            if q > 0:
                order[q] = order[0]
                order[0] = j
            break
    return least, pick


def _circumscribed_scan(
    fixed: FloatArray,
    cands: FloatArray,
    rows: np.ndarray,
    facets: FloatArray,
    friction: float,
    level: float,
    verts: FloatArray,
    strict: float,
    status: np.ndarray,
) -> None:
    """Both circumscribed rejections of :func:`planner.closure.bracket._hard_brackets`, one
    loop per candidate ``cands[rows[u]]`` (``status`` (U,) int8 written in place:
    ``SEPARATED``, ``POLYGON_REJECT`` or ``OPEN``): first the facets as separating directions
    (:func:`_separate`, a bound of ``t*`` at most ``level``), then, for a candidate none
    separates, the circumscribed polygon test on the values ``h`` the directions left
    (:func:`_polygon_rejects`: ``verts`` (m, 2) the circumscribed polygon's vertices,
    ``strict`` ``tol.strict``)."""
    n_dir = facets.shape[0]
    top_fixed = np.empty(n_dir)
    spread_fixed = np.empty(n_dir)
    _fixed_support(fixed, facets, friction, top_fixed, spread_fixed)
    order = np.arange(n_dir)
    h = np.empty((n_dir, 3))
    cap = verts.shape[0] + n_dir + 2
    poly = np.empty((cap, 2))
    nxt = np.empty((cap, 2))
    vmin = np.empty(n_dir)
    for c in range(rows.shape[0]):
        bound, pick = _separate(
            cands, rows[c], facets, friction, level, top_fixed, spread_fixed, order, h
        )
        if bound <= level:
            status[c] = SEPARATED
        elif _polygon_rejects(h, verts, strict, 2.0 * strict, poly, nxt, vmin, pick):
            status[c] = POLYGON_REJECT
        else:
            status[c] = OPEN


def _polygon_rejects(
    h: FloatArray,
    verts: FloatArray,
    strict: float,
    clip: float,
    poly: FloatArray,
    nxt: FloatArray,
    vmin: FloatArray,
    first: int,
) -> bool:
    """The rejection of the exact test (:mod:`planner.closure.exact`) for one candidate
    whose facet values are ``h`` (F, 3) (``h_f(x) = h[f, 0] + x1 h[f, 1] + x2 h[f, 2]``) on
    the polygon ``verts`` (m, 2): a facet at most ``strict`` at every vertex and the centre
    rejects; a vertex or the centre with every ``h_f > strict`` does not; otherwise the
    polygon clipped by ``h_f >= clip`` for every facet (Sutherland-Hodgman, facet ``first``
    first, the separation's least bound, then in facet order: only emptiness is asked, which
    the order does not change) rejects when it is empty. ``poly``, ``nxt`` (m + F + 2, 2) and
    ``vmin`` (F,) are scratch."""
    n_fac = h.shape[0]
    m = verts.shape[0]
    centre = np.inf
    any_low = False
    for f in range(n_fac):
        top, low = -np.inf, np.inf
        for j in range(m):
            v = h[f, 0] + verts[j, 0] * h[f, 1] + verts[j, 1] * h[f, 2]
            top = max(top, v)
            low = min(low, v)
        vmin[f] = low
        if top <= strict:
            if h[f, 0] <= strict:
                return True
            any_low = True
        centre = min(centre, h[f, 0])
    if centre > strict:
        return False
    for j in range(m):
        worst = np.inf
        for f in range(n_fac):
            worst = min(worst, h[f, 0] + verts[j, 0] * h[f, 1] + verts[j, 1] * h[f, 2])
            if worst <= strict:
                break
        if worst > strict:
            return False
    if any_low:
        return True
    count = m
    for j in range(m):
        poly[j, 0] = verts[j, 0]
        poly[j, 1] = verts[j, 1]
    if first >= 0 and vmin[first] < clip:  # the nearest separating direction cuts most
        count = _cut_row(h, first, clip, poly, nxt, count)
        if count == 0:
            return True
    for f in range(n_fac):
        if vmin[f] < clip and f != first:
            count = _cut_row(h, f, clip, poly, nxt, count)
            if count == 0:
                return True
    return False


def _cut_row(
    h: FloatArray, f: int, level: float, poly: FloatArray, nxt: FloatArray, count: int
) -> int:
    """Clip ``poly[:count]`` (counter-clockwise) by ``h[f, 0] + h[f, 1] x1 + h[f, 2] x2 >=
    level`` in place (Sutherland-Hodgman, ``nxt`` scratch); returns the new count."""
    new_count = 0
    for j in range(count):
        jn = j + 1 if j + 1 < count else 0
        s0 = h[f, 0] + poly[j, 0] * h[f, 1] + poly[j, 1] * h[f, 2] - level
        s1 = h[f, 0] + poly[jn, 0] * h[f, 1] + poly[jn, 1] * h[f, 2] - level
        inside = s0 >= 0.0
        if inside:
            nxt[new_count, 0] = poly[j, 0]
            nxt[new_count, 1] = poly[j, 1]
            new_count += 1
        if inside != (s1 >= 0.0):
            t = s0 / (s0 - s1)
            nxt[new_count, 0] = poly[j, 0] + t * (poly[jn, 0] - poly[j, 0])
            nxt[new_count, 1] = poly[j, 1] + t * (poly[jn, 1] - poly[j, 1])
            new_count += 1
    for j in range(new_count):
        poly[j, 0] = nxt[j, 0]
        poly[j, 1] = nxt[j, 1]
    return new_count


def _cell_normal(
    wrenches: FloatArray, cell: np.ndarray, basis: FloatArray, normal: FloatArray
) -> bool:
    """A unit normal (6,) of the hyperplane through the 5 generators ``wrenches[cell]``,
    written to ``normal`` (Gram-Schmidt on the rows in ``basis`` (5, 6), then the unit vector
    least in their span made orthogonal to them); False where the rows have rank < 5."""
    scale = 0.0
    for i in range(5):
        norm2 = 0.0
        for d in range(6):
            basis[i, d] = wrenches[cell[i], d]
            norm2 += basis[i, d] * basis[i, d]
        scale = max(scale, math.sqrt(norm2))
    for i in range(5):  # modified Gram-Schmidt
        for j in range(i):
            dot = 0.0
            for d in range(6):
                dot += basis[i, d] * basis[j, d]
            for d in range(6):
                basis[i, d] -= dot * basis[j, d]
        norm = 0.0
        for d in range(6):
            norm += basis[i, d] * basis[i, d]
        norm = math.sqrt(norm)
        if norm <= 1e-9 * scale:
            return False
        for d in range(6):
            basis[i, d] /= norm
    best, best_part = 0, -1.0
    for e in range(6):  # the unit vector with the largest part outside the span
        part = 1.0
        for i in range(5):
            part -= basis[i, e] * basis[i, e]
        if part > best_part:
            best_part, best = part, e
    for d in range(6):
        normal[d] = 0.0
    normal[best] = 1.0
    for i in range(5):
        dot = basis[i, best]
        for d in range(6):
            normal[d] -= dot * basis[i, d]
    norm = 0.0
    for d in range(6):
        norm += normal[d] * normal[d]
    norm = math.sqrt(norm)
    for d in range(6):
        normal[d] /= norm
    return True


def _refit_scan(
    wrenches: FloatArray, cells: np.ndarray, eps: float, same: float, normals: FloatArray
) -> int:
    """The hyperplanes through the generators ``wrenches[cells[s]]`` (5 rows each) that
    support ``cone(wrenches)``, one loop per cell: each cell's unit normal
    (:func:`_cell_normal`), oriented so that every generator has ``normal . w <= eps ||w||``;
    cells whose hyperplane does not support the cone that way (generators on both sides) or
    whose rows have rank < 5 are dropped, and so are repeats (a kept normal within Euclidean
    distance ``same``, as the hull's ``tol.facet_dedupe``). The kept normals are written to
    ``normals[:count]``; returns ``count``."""
    n_gen = wrenches.shape[0]
    basis = np.empty((5, 6))
    cand = np.empty(6)
    inverse = np.empty(n_gen)  # 1 / ||w||, once for every cell
    for g in range(n_gen):
        norm2 = 0.0
        for d in range(6):
            norm2 += wrenches[g, d] * wrenches[g, d]
        inverse[g] = 1.0 / max(math.sqrt(norm2), 1e-300)
    count = 0
    for s in range(cells.shape[0]):
        if not _cell_normal(wrenches, cells[s], basis, cand):
            continue
        lo, hi = 0.0, 0.0  # the generators' extreme values, relative to their norms
        for g in range(n_gen):
            dot = 0.0
            for d in range(6):
                dot += cand[d] * wrenches[g, d]
            rel = dot * inverse[g]
            lo = min(lo, rel)
            hi = max(hi, rel)
            if hi > eps and lo < -eps:
                break
        if hi > eps and lo < -eps:
            continue  # generators on both sides: not a supporting hyperplane
        if hi > eps:
            for d in range(6):
                cand[d] = -cand[d]
        repeat = False
        for j in range(count):
            dist2 = 0.0
            for d in range(6):
                gap = normals[j, d] - cand[d]
                dist2 += gap * gap
                if dist2 > same * same:
                    break
            if dist2 <= same * same:
                repeat = True
                break
        if not repeat:
            for d in range(6):
                normals[count, d] = cand[d]
            count += 1
    return count


_kernel = KernelSet(
    globals(),
    (
        "_bound",
        "null_space",
        "newton_step",
        "_cell_normal",
        "_line_search",
        "_step_arguments",
        "_multiplier_bound",
        "_predicted_bound",
        "_dual_bound",
        "_pooled_bound",
        "_remember",
        "_fixed_support",
        "_separate",
        "_polygon_rejects",
        "_cut_row",
    ),
    (
        "_decide_scan",
        "_check_scan",
        "_interior_scan",
        "_target_scan",
        "_separation_scan",
        "_circumscribed_scan",
        "_refit_scan",
    ),
)


def ready() -> bool:
    """The kernel is compiled: :func:`warm_up` runs on the first call in a process (or loads
    it from numba's cache), so that every process decides Coulomb queries the same way. The
    compiled and the uncompiled decisions give the same verdicts but each its own
    certificates, hence margins and epsilons: with the compilation left to ``warm_up`` alone,
    a process that never called it (a script, a Ray worker) answered otherwise than one that
    did (the service's workers). Only Coulomb queries ask, so the linearised model never
    pays for it."""
    if not _WARM[0]:
        warm_up()
    return _WARM[0]


def decide(
    fixed: FloatArray, candidates: FloatArray, friction: float, level: float
) -> tuple[np.ndarray, FloatArray, FloatArray]:
    """The compiled decision (module docstring) of "fixed contacts + each candidate".

    Parameters
    ----------
    fixed : (k, 3, 6) float
        The fixed contacts' wrench columns (:func:`planner.closure.coulomb.contact_basis`).
    candidates : (U, 3, 6) float
    friction : float
    level : float
        ``tol.conic``.

    Returns
    -------
    status : (U,) int8
        ``ACCEPT``, ``REJECT`` or ``UNDECIDED``.
    value : (U,) float
        The least slack of the accepted forces; the proved upper bound of ``t*`` of the
        rejected; nan where undecided.
    forces : (U, k + 1, 3) float
        The accepted forces (unit total normal force), fixed contacts first; 0 elsewhere.
    """
    status, value, forces, _ = decide_steps(fixed, candidates, friction, level)
    return status, value, forces


def decide_steps(
    fixed: FloatArray, candidates: FloatArray, friction: float, level: float
) -> tuple[np.ndarray, FloatArray, FloatArray, np.ndarray]:
    """:func:`decide`, and the Newton steps each candidate took (U,) int (0 where a pooled
    direction of an earlier rejection rejected it, or ``A`` is rank-deficient)."""
    u = len(candidates)
    status = np.zeros(u, dtype=np.int8)
    value = np.full(u, np.nan)
    forces = np.zeros((u, len(fixed) + 1, 3))
    used = np.zeros(u, dtype=np.int64)
    if u:
        _kernel("_decide_scan")(
            kernel_input(fixed),
            kernel_input(candidates),
            float(friction),
            float(level),
            MAX_STEPS,
            status,
            value,
            forces,
            used,
        )
    return status, value, forces, used


def check(
    fixed: FloatArray,
    candidates: FloatArray,
    forces: FloatArray,
    friction: float,
    low: float,
    high: float,
    rank_tol: float,
    strict: float,
    lip: float,
    gamma: float | None = None,
) -> tuple[np.ndarray, FloatArray]:
    """Compiled bounded checks (:func:`_check_scan`) of hard grasps (d = 3) or, with the soft
    fingers' ``gamma`` (gamma'), of soft ones (d = 4): valid (U,) bool, least slack (U,)."""
    u = len(candidates)
    valid = np.zeros(u, dtype=np.bool_)
    slack = np.zeros(u)
    if u:
        _kernel("_check_scan")(
            kernel_input(fixed),
            kernel_input(candidates),
            kernel_input(forces),
            float(friction),
            0.0 if gamma is None else float(friction) / float(gamma),
            float(low),
            float(high),
            float(rank_tol),
            float(strict),
            float(lip),
            valid,
            slack,
        )
    return valid, slack


def interior_forces(
    idx: np.ndarray,
    coef: FloatArray,
    dense: FloatArray,
    use_dense: np.ndarray,
    ok: np.ndarray,
    extra: FloatArray,
    witness: FloatArray,
    local_edges: FloatArray,
    n_fixed: int,
) -> FloatArray:
    """(U, k + 1, 3) float: the compiled assembly of the interior certificates'
    local forces (:func:`_interior_scan`): ``idx`` (U, 6) int and ``coef`` (U, 6) the
    certificate bases and their weights, ``dense`` (U, k m) the least-squares
    weights used where ``use_dense`` (U,) bool, ``ok`` (U,) bool the rows with weights,
    ``extra`` (U,) the added weight ``e``, ``witness`` (U, 2), ``local_edges`` (m, 3)."""
    forces = np.zeros((len(idx), n_fixed + 1, 3))
    if len(idx):
        _kernel("_interior_scan")(
            kernel_input(idx, np.intp),
            kernel_input(coef),
            kernel_input(dense),
            kernel_input(use_dense, np.bool_),
            kernel_input(ok, np.bool_),
            kernel_input(extra),
            kernel_input(witness),
            kernel_input(local_edges),
            forces,
        )
    return forces


def interior_targets(
    candidates: FloatArray, witness: FloatArray, depth: FloatArray, fixed_sum: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Compiled :func:`_target_scan`: ``candidates`` (U, 3, 6) wrench columns, ``witness``
    (U, 2), ``depth`` (U,), ``fixed_sum`` (6,); returns target (U, 6) and the added weight
    ``e`` (U,)."""
    u = len(candidates)
    target = np.zeros((u, 6))
    extra = np.zeros(u)
    if u:
        _kernel("_target_scan")(
            kernel_input(candidates),
            kernel_input(witness),
            kernel_input(depth),
            kernel_input(fixed_sum),
            target,
            extra,
        )
    return target, extra


def separation(
    fixed: FloatArray, candidates: FloatArray, directions: FloatArray, friction: float, level: float
) -> tuple[FloatArray, np.ndarray]:
    """Compiled :func:`_separation_scan` on every candidate: ``fixed`` (k, 3, 6),
    ``candidates`` (U, 3, 6) wrench columns, ``directions`` (D, 6); returns bound (U,) float
    and best (U,) int (the engine uses :func:`circumscribed`, which starts with the same
    separation)."""
    rows = np.arange(len(candidates))
    u = len(rows)
    bound = np.full(u, np.inf)
    best = np.full(u, -1, dtype=np.intp)
    if u and len(directions):
        _kernel("_separation_scan")(
            kernel_input(fixed),
            kernel_input(candidates),
            kernel_input(rows, np.intp),
            kernel_input(directions),
            float(friction),
            float(level),
            bound,
            best,
        )
    return bound, best


def circumscribed(
    fixed: FloatArray,
    candidates: FloatArray,
    rows: np.ndarray,
    facets: FloatArray,
    friction: float,
    level: float,
    verts: FloatArray,
    strict: float,
) -> np.ndarray:
    """Compiled :func:`_circumscribed_scan`: ``fixed`` (k, 3, 6) and ``candidates`` (V, 3, 6)
    wrench columns, ``rows`` (U,) int the candidates to test, ``facets`` (F, 6) the
    circumscribed fixed cone's, ``verts`` (m, 2) the circumscribed polygon's vertices;
    returns status (U,) int8: ``OPEN``, ``SEPARATED`` or ``POLYGON_REJECT``."""
    status = np.zeros(len(rows), dtype=np.int8)
    if len(rows) and len(facets):
        _kernel("_circumscribed_scan")(
            kernel_input(fixed),
            kernel_input(candidates),
            kernel_input(rows, np.intp),
            kernel_input(facets),
            float(friction),
            float(level),
            kernel_input(verts),
            float(strict),
            status,
        )
    return status


def refit_facets(wrenches: FloatArray, cells: np.ndarray, eps: float, same: float) -> FloatArray:
    """(F, 6) float: the distinct supporting hyperplanes of ``cone(wrenches)`` ((N, 6)
    generators) through the generator rows ``cells`` (S, 5) int, as unit outward normals
    (compiled :func:`_refit_scan`; ``eps``: the relative slack a generator may have,
    ``same``: normals closer than this are one)."""
    normals = np.zeros((len(cells), 6))
    count = 0
    if len(cells):
        count = _kernel("_refit_scan")(
            kernel_input(wrenches), kernel_input(cells, np.intp), float(eps), float(same), normals
        )
    return normals[:count]


def warm_up() -> None:
    """Compile (or load from the cache) the kernel, once per process."""
    if _WARM[0]:
        return
    with _WARM_LOCK:
        if _WARM[0]:
            return
        rng = np.random.default_rng(0)
        fixed, cands = rng.normal(size=(3, 3, 6)), rng.normal(size=(2, 3, 6))
        decide(fixed, cands, 0.5, 1e-7)
        check(fixed, cands, np.ones((2, 4, 3)), 0.5, 1.0, 2.0, 1e-9, 1e-9, 1.2)
        separation(fixed, cands, rng.normal(size=(2, 6)), 0.5, 1e-7)
        square = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
        circumscribed(fixed, cands, np.arange(2), rng.normal(size=(3, 6)), 0.5, 1e-7, square, 1e-9)
        interior_targets(cands, np.ones((2, 2)), np.array([1.0, np.inf]), np.ones(6))
        refit_facets(rng.normal(size=(7, 6)), np.arange(10).reshape(2, 5) % 7, 1e-10, 1e-7)
        flags = np.array([True, False])
        interior_forces(
            np.zeros((2, 6), dtype=np.intp),
            np.ones((2, 6)),
            np.ones((2, 24)),
            flags,
            flags,
            np.ones(2),
            np.ones((2, 2)),
            np.ones((8, 3)),
            3,
        )
        _WARM[0] = True
