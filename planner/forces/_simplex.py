"""The compiled (numba) payload programs: a revised simplex per grasp and gravity direction,
with column generation on second-order cones.

Each problem (normalised units, :mod:`planner.forces.simplex`), with ``W_i`` (d, 6) the wrench
columns of contact ``i``'s variables, ``u_i`` its normal-force bound and ``e`` the unit
gravity direction: the smallest force scale ``s`` that holds a unit weight along ``e``::

    minimise s  subject to  sum_i W_i^T x_i = -(e, 0)        (6 rows)
                            f_n(x_i) - u_i s + sigma_i = 0   (n rows, slacks sigma_i >= 0)
                            x_i in its cone, s >= 0.

The largest mass held along ``e`` is ``1 / s`` (no ``s``: the direction is not held). The
cone's variables are weights of rays with a unit normal force: the pyramid's generators
(``kind == "rays"``: fixed columns), or any ray of the quadratic cone ``mu x_0 >= ||x'||``
with ``x_0 = 1`` (second-order: the most attractive ray of each contact is generated at every
step, ``x' = mu a' / ||a'||`` for the reduced costs ``a = W_i y``, so the method is the simplex
method on the cone's infinitely many rays).

A grasp's directions are solved in turn. The first (and any the last basis does not serve)
starts from the artificial variables of the six rows: phase 1 minimises their sum (a positive
optimum: the direction cannot be held), phase 2 minimises ``s`` with the artificials left at
zero (one leaves as soon as a step would move it); pricing by the most negative reduced cost
(the smallest index after ``BLAND_AFTER`` steps, against cycling). Only the right-hand side
changes from one direction to the next, so with fixed columns the last optimal basis is dual
feasible for the next: the dual simplex (its reduced costs updated by the pivot rows) brings it
back to a feasible, hence optimal, basis in a few steps. An ill-conditioned warm basis, or a
dual simplex that finds no entering column, starts afresh.

When only the least weight held is wanted (``prune``), the smallest force scale being a gauge
of the direction (convex, positively homogeneous: ``s(sum_j c_j e_j) <= sum_j c_j s(e_j)`` for
``c >= 0``), each direction solved bounds the ``s`` of those ahead on the path that are
non-negative combinations of directions already solved; a grasp stops once every direction
ahead is bounded to hold more than the least so far (they are :data:`SKIPPED`). Only the end of
the path is skipped: the directions solved take the same steps as without ``prune``.

The answer: ``s``, each contact's ``x_i`` (the sum of its basic rays) and the row duals ``y``
(6 + n: phase 2's, or phase 1's for a direction not held). ``y``'s first six entries bound the
answer from the other side without a solver (:mod:`planner.forces.simplex` re-checks both).

Compilation as :mod:`planner.hands._ik_kernel`: ``cache=True``, numba imported on first use.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from planner import _aot
from planner._types import FloatArray, IntArray

logger = logging.getLogger(__name__)

_COMPILED: dict[str, Callable[..., Any]] = {}
_WARM = [False]
_WARM_LOCK = threading.Lock()
_COMPILE_LOCK = threading.Lock()

#: statuses of :func:`solve` (SKIPPED: not solved, known to hold more than the least, with
#: ``prune``)
OPTIMAL, ITERATIONS, UNBOUNDED, INFEASIBLE, SKIPPED = 0, 1, 2, 3, 4
#: after this many steps a problem prices by the smallest index (Bland's rule)
BLAND_AFTER = 60
#: the smallest pivots accepted in the primal and the dual ratio tests (the columns are O(1))
PIVOT_TOL = 1e-11
DUAL_PIVOT_TOL = 1e-9
#: a warm start whose basic values exceed this (an ill-conditioned basis) starts afresh
WARM_LIMIT = 1e3

# the basis' kinds of column
_ART, _SLACK, _S, _RAY = 0, 1, 2, 3


def _invert(b: Any, out: Any, work: Any) -> bool:  # pragma: no cover - compiled
    """``out = b^-1`` by Gauss-Jordan with partial pivoting (``work``: (m, m) scratch);
    False when ``b`` is (numerically) singular."""
    m = b.shape[0]
    for r in range(m):
        for c in range(m):
            work[r, c] = b[r, c]
            out[r, c] = 1.0 if r == c else 0.0
    for c in range(m):
        p = c
        for r in range(c + 1, m):
            if abs(work[r, c]) > abs(work[p, c]):
                p = r
        if abs(work[p, c]) < 1e-12:
            return False
        if p != c:
            for j in range(m):
                work[c, j], work[p, j] = work[p, j], work[c, j]
                out[c, j], out[p, j] = out[p, j], out[c, j]
        f = 1.0 / work[c, c]
        for j in range(m):
            work[c, j] *= f
            out[c, j] *= f
        for r in range(m):
            if r != c and work[r, c] != 0.0:
                f = work[r, c]
                for j in range(m):
                    work[r, j] -= f * work[c, j]
                    out[r, j] -= f * out[c, j]
    return True


def _column(
    kind: int, i: int, xq: Any, wh: Any, normal: Any, bound: Any, gi: int, n: int, d: int, col: Any
) -> None:  # pragma: no cover - compiled
    """``col`` (6 + n): the column of an entering variable of the given kind (a slack or a
    ray ``xq`` (d,) of contact ``i``, or s; artificials never enter)."""
    for r in range(6 + n):
        col[r] = 0.0
    if kind == _SLACK:
        col[6 + i] = 1.0
    elif kind == _S:
        for c in range(n):
            col[6 + c] = -bound[gi, c]
    else:
        f_n = 0.0
        for p in range(d):
            f_n += xq[p] * normal[gi, i, p]
            for c in range(6):
                col[c] += xq[p] * wh[gi, i, p, c]
        col[6 + i] = f_n


def _entering(
    kind: int,
    i: int,
    xbest: Any,
    xq: Any,
    wh: Any,
    normal: Any,
    bound: Any,
    gi: int,
    n: int,
    d: int,
    col: Any,
    binv: Any,
    dv: Any,
) -> None:  # pragma: no cover - compiled
    """The entering variable (ray ``xbest`` of contact ``i``): ``xq``, its column ``col`` and
    ``dv = B^-1 col``."""
    for p in range(d):
        xq[p] = xbest[p]
    _column(kind, i, xq, wh, normal, bound, gi, n, d, col)
    m = 6 + n
    for r in range(m):
        dv[r] = 0.0
    for c in range(m):  # (column by column: independent sums, not one chain per row)
        f = col[c]
        if f != 0.0:
            for r in range(m):
                dv[r] += binv[r, c] * f


def _cold_start(
    rhs: Any, binv: Any, xb: Any, kind: Any, con: Any, cost: Any, m: int
) -> None:  # pragma: no cover - compiled
    """The starting basis: the six rows' artificials (signed to the right-hand side, phase 1's
    costs) and the bound rows' slacks."""
    for r in range(m):
        for c in range(m):
            binv[r, c] = 0.0
        if r < 6:
            sign = 1.0 if rhs[r] >= 0.0 else -1.0
            kind[r], con[r], xb[r], cost[r] = _ART, r, abs(rhs[r]), 1.0
        else:
            sign = 1.0
            kind[r], con[r], xb[r], cost[r] = _SLACK, r - 6, 0.0, 0.0
        binv[r, r] = sign


def _row_times_columns(
    binv: Any, r: int, wt: Any, n: int, d: int, out: Any
) -> None:  # pragma: no cover - compiled
    """``out`` (n d): row ``r`` of ``B^-1`` times every variable's column (its wrench rows
    and its contact's bound row), from the transposed columns ``wt`` (7, n d)."""
    for i in range(n):
        f = binv[r, 6 + i]
        for p in range(d):
            out[i * d + p] = f * wt[6, i * d + p]
    for c in range(6):
        f = binv[r, c]
        for j in range(n * d):
            out[j] += f * wt[c, j]


def _wrench_prices(y: Any, wt: Any, nd: int, out: Any) -> None:  # pragma: no cover - compiled
    """``out`` (n d): the wrench rows' duals ``y[:6]`` times every variable's wrench."""
    for j in range(nd):
        out[j] = 0.0
    for c in range(6):
        f = y[c]
        for j in range(nd):
            out[j] += f * wt[c, j]


def _duals(cost: Any, binv: Any, m: int, y: Any) -> None:  # pragma: no cover - compiled
    """``y`` (m): the row duals ``c_B^T B^-1`` (row by row over the basic costs)."""
    for c in range(m):
        y[c] = 0.0
    for r in range(m):
        f = cost[r]
        if f != 0.0:
            for c in range(m):
                y[c] += f * binv[r, c]


def _pivot(binv: Any, xb: Any, dv: Any, leave: int, m: int) -> None:  # pragma: no cover
    """Bring the column with ``dv = B^-1 A_q`` into the basis at row ``leave``."""
    theta = xb[leave] / dv[leave]
    for r in range(m):
        if r != leave:
            xb[r] -= theta * dv[r]
    xb[leave] = theta
    piv = dv[leave]
    for c in range(m):
        binv[leave, c] /= piv
    for r in range(m):
        if r != leave and dv[r] != 0.0:
            f = dv[r]
            for c in range(m):
                binv[r, c] -= f * binv[leave, c]


def _pruned(
    step: int,
    kj: int,
    status: int,
    s_val: float,
    combos: Any,
    s_seen: Any,
    s_up: Any,
) -> bool:  # pragma: no cover - compiled
    """(pruning) Direction ``kj``, at ``step`` of the path, is solved: record its ``s`` and
    tighten the bound ``s_up`` of each later direction ``e = sum_j c_j e_j`` (``c >= 0``)
    whose combination's last member it is, ``s(e) <= sum_j c_j s_j`` (the smallest force
    scale is a gauge: convex and positively homogeneous). ``combos``: the combinations
    (:func:`solve`'s ``prune``). False when the direction is neither held nor infeasible:
    that grasp is not pruned further (it will not be answered by the simplex anyway)."""
    c_at, c_target, c_members, c_coef = combos
    if status == OPTIMAL and s_val > 0.0:
        s_seen[kj] = s_val
    elif status != INFEASIBLE:
        return False
    for ci in range(c_at[step], c_at[step + 1]):
        v = 0.0
        for r in range(3):
            if c_coef[ci, r] > 0.0:
                v += c_coef[ci, r] * s_seen[c_members[ci, r]]  # (inf: a member not held)
        t = c_target[ci]
        if v < s_up[t]:
            s_up[t] = v
    return True


def _skip_rest(
    gi: int,
    step: int,
    order: Any,
    margin: float,
    s_most: float,
    s_up: Any,
    s_out: Any,
    status_out: Any,
) -> bool:  # pragma: no cover - compiled
    """(pruning) When every direction after ``step`` on the path ``order`` is bounded below
    the largest ``s`` solved (so holds more than the least weight, by the relative
    ``margin``), mark them :data:`SKIPPED` with their bounds in ``s_out``; True if so."""
    k = order.shape[0]
    if step + 1 >= k:
        return False
    for q in range(step + 1, k):
        if not s_up[order[q]] * (1.0 + margin) < s_most:
            return False
    for q in range(step + 1, k):
        j = order[q]
        s_out[gi, j] = s_up[j]
        status_out[gi, j] = SKIPPED
    return True


def _solve_all(
    wh: Any,
    normal: Any,
    bound: Any,
    dirs: Any,
    order: Any,
    soc: bool,
    mu: float,
    tolerance: float,
    max_iter: int,
    warm: bool,
    prune: bool,
    margin: float,
    c_at: Any,
    c_target: Any,
    c_members: Any,
    c_coef: Any,
    s_out: Any,
    x_out: Any,
    y_out: Any,
    status_out: Any,
    iters_out: Any,
) -> None:  # pragma: no cover - compiled (its Python twin is not run)
    # one piece: numba compiles the loop over grasps, directions and steps as a whole (the
    # basis' state lives in its local arrays); the dual and the primal steps share that state
    g_count, n, d, _ = wh.shape
    k_count = dirs.shape[0]
    m = 6 + n
    binv = np.empty((m, m))
    xb = np.empty(m)
    rhs = np.zeros(m)
    kind = np.empty(m, dtype=np.int64)
    con = np.empty(m, dtype=np.int64)
    bx = np.zeros((m, d))
    cost = np.zeros(m)  # the basic variables' costs
    y = np.empty(m)
    col = np.empty(m)
    dv = np.empty(m)
    a = np.empty(n * d)
    alph = np.empty(n * d)
    dred = np.zeros(n * d)
    # the grasp's columns transposed (row c: every variable's wrench component c; row 6: its
    # normal force), so that a row of B^-1 times every column is six vector updates
    wt = np.empty((7, n * d))
    d_sl = np.zeros(n)
    d_s = 0.0
    xq = np.empty(d)
    xbest = np.empty(d)
    basic_slack = np.empty(n, dtype=np.bool_)
    s_seen = np.empty(k_count)  # (pruning) each solved direction's s
    s_up = np.empty(k_count)  # (pruning) an upper bound on each direction's s
    combos = (c_at, c_target, c_members, c_coef)
    for gi in range(g_count):
        pruning = prune
        s_most = 0.0  # the largest s solved (the least weight held is 1 / s_most)
        for j in range(k_count):
            s_seen[j] = np.inf
            s_up[j] = np.inf
        for i in range(n):
            for p in range(d):
                for c in range(6):
                    wt[c, i * d + p] = wh[gi, i, p, c]
                wt[6, i * d + p] = normal[gi, i, p]
        ready = False  # the basis is optimal for the last direction (dual feasible here)
        for step in range(k_count):
            kj = order[step]  # (the directions in the caller's order, answers in their own)
            for r in range(3):
                rhs[r] = -dirs[kj, r]
            it = 0
            status = ITERATIONS
            phase = 2
            if ready:
                for r in range(m):
                    s = 0.0
                    for c in range(3):
                        s += binv[r, c] * rhs[c]
                    xb[r] = s
                    if abs(s) > WARM_LIMIT:
                        ready = False
            if not ready:
                phase = 1
                _cold_start(rhs, binv, xb, kind, con, cost, m)
            for i in range(n):
                basic_slack[i] = False
            s_row = -1
            for r in range(m):
                if kind[r] == _SLACK:
                    basic_slack[con[r]] = True
                elif kind[r] == _S:
                    s_row = r
            # the dual simplex over s, the slacks and the rays (fixed columns: their reduced
            # costs ``dred``, ``d_s``, ``d_sl`` kept from the last direction's optimum, which
            # do not depend on the right-hand side), back to a feasible basis
            while ready and it < max_iter:
                leave = -1
                worst = 1e-12
                for r in range(m):
                    v = -xb[r] if kind[r] != _ART else abs(xb[r])
                    if v > worst:
                        leave, worst = r, v
                if leave < 0:
                    break
                up = kind[leave] == _ART and xb[leave] > 0.0  # leaves down to 0 from above
                best = np.inf
                q_kind = -1
                q_con = -1
                q_ray = -1
                sign = -1.0 if up else 1.0
                tol_pivot = DUAL_PIVOT_TOL * max(1.0, abs(xb[leave]))
                a_s = 0.0
                for c in range(n):
                    a_s -= binv[leave, 6 + c] * bound[gi, c]
                if s_row < 0 and sign * a_s < -tol_pivot:  # s: cost 1, column -u
                    best, q_kind = max(d_s, 0.0) / -(sign * a_s), _S
                for i in range(n):
                    alpha = sign * binv[leave, 6 + i]
                    if not basic_slack[i] and alpha < -tol_pivot:
                        ratio = max(d_sl[i], 0.0) / -alpha
                        if ratio < best:
                            best, q_kind, q_con = ratio, _SLACK, i
                _row_times_columns(binv, leave, wt, n, d, alph)
                for i in range(n):
                    for p in range(d):
                        alpha = sign * alph[i * d + p]
                        if alpha < -tol_pivot:
                            ratio = max(dred[i * d + p], 0.0) / -alpha
                            if ratio < best:
                                best, q_kind, q_con, q_ray = ratio, _RAY, i, p
                if q_kind >= 0:  # the reduced costs after the step
                    if q_kind == _S:
                        theta_d = d_s / a_s
                    elif q_kind == _SLACK:
                        theta_d = d_sl[q_con] / binv[leave, 6 + q_con]
                    else:
                        theta_d = dred[q_con * d + q_ray] / alph[q_con * d + q_ray]
                    d_s -= theta_d * a_s
                    for i in range(n):
                        d_sl[i] -= theta_d * binv[leave, 6 + i]
                    for j in range(n * d):
                        dred[j] -= theta_d * alph[j]
                    if q_kind == _RAY:
                        for p in range(d):
                            xbest[p] = 0.0
                        xbest[q_ray] = 1.0
                if q_kind < 0:  # not feasible with these columns: start afresh
                    ready = False
                    break
                _entering(q_kind, q_con, xbest, xq, wh, normal, bound, gi, n, d, col, binv, dv)
                if kind[leave] == _SLACK:
                    basic_slack[con[leave]] = False
                if kind[leave] == _S:
                    s_row = -1
                _pivot(binv, xb, dv, leave, m)
                kind[leave], con[leave], cost[leave] = q_kind, q_con, 1.0 if q_kind == _S else 0.0
                if q_kind == _S:
                    s_row = leave
                elif q_kind == _SLACK:
                    basic_slack[q_con] = True
                else:
                    for p in range(d):
                        bx[leave, p] = xq[p]
                it += 1
            if ready:
                for r in range(m):
                    v = -xb[r] if kind[r] != _ART else abs(xb[r])
                    if v > 1e-12:  # (out of steps)
                        ready = False
            if not ready and phase == 2:  # the dual simplex gave up: start afresh
                phase = 1
                _cold_start(rhs, binv, xb, kind, con, cost, m)
                s_row = -1
                for i in range(n):
                    basic_slack[i] = True
            # the primal simplex: phase 1 (the artificials' sum), then phase 2 (s); after the
            # dual simplex of fixed columns the basis is optimal already (its reduced costs
            # stayed >= 0: the caller's dual bound checks it), a cone's rays are generated
            if ready and not soc:
                status = OPTIMAL
            while status != OPTIMAL and it < max_iter:
                _duals(cost, binv, m, y)
                bland = it >= BLAND_AFTER and not soc
                best = -tolerance
                q_kind = -1
                q_con = -1
                if s_row < 0:
                    dj = 1.0 if phase == 2 else 0.0
                    for c in range(n):
                        dj += y[6 + c] * bound[gi, c]
                    if dj < best:
                        best, q_kind = dj, _S
                for i in range(n):
                    if bland and q_kind >= 0:
                        break
                    if not basic_slack[i] and -y[6 + i] < best:
                        best, q_kind, q_con = -y[6 + i], _SLACK, i
                _wrench_prices(y, wt, n * d, a)
                for i in range(n):
                    if bland and q_kind >= 0:
                        break
                    if soc:
                        norm = 0.0
                        for p in range(1, d):
                            norm += a[i * d + p] * a[i * d + p]
                        norm = math.sqrt(norm)
                        dj = -(a[i * d] + y[6 + i]) - mu * norm
                        if dj < best:
                            best, q_kind, q_con = dj, _RAY, i
                            xbest[0] = 1.0
                            for p in range(1, d):
                                xbest[p] = mu * a[i * d + p] / norm if norm > 0.0 else 0.0
                    else:
                        for p in range(d):
                            dj = -(a[i * d + p] + y[6 + i] * wt[6, i * d + p])
                            if dj < best:
                                best, q_kind, q_con = dj, _RAY, i
                                for c in range(d):
                                    xbest[c] = 0.0
                                xbest[p] = 1.0
                                if bland:
                                    break
                if q_kind < 0:  # optimal in this phase
                    if phase == 2:
                        status = OPTIMAL
                        break
                    total = 0.0
                    for r in range(m):
                        if kind[r] == _ART:
                            total += xb[r]
                    if total > 1e-10:  # this direction cannot be held
                        status = INFEASIBLE
                        break
                    phase = 2
                    for r in range(m):
                        cost[r] = 1.0 if kind[r] == _S else 0.0
                    continue
                _entering(q_kind, q_con, xbest, xq, wh, normal, bound, gi, n, d, col, binv, dv)
                # the ratio test (in phase 2 an artificial leaves as soon as a step moves it)
                leave = -1
                theta = np.inf
                size = 0.0
                if phase == 2:
                    for r in range(m):
                        if kind[r] == _ART and abs(dv[r]) > max(DUAL_PIVOT_TOL, size):
                            leave, theta, size = r, 0.0, abs(dv[r])
                if leave < 0:
                    for r in range(m):
                        if dv[r] > PIVOT_TOL and (kind[r] != _ART or phase == 1):
                            ratio = max(xb[r], 0.0) / dv[r]
                            if ratio < theta * (1 - 1e-12) or (
                                ratio <= theta * (1 + 1e-12) and dv[r] > size
                            ):
                                leave, theta, size = r, ratio, dv[r]
                if leave < 0:
                    status = UNBOUNDED
                    break
                if kind[leave] == _SLACK:
                    basic_slack[con[leave]] = False
                if kind[leave] == _S:
                    s_row = -1
                if kind[leave] == _ART and xb[leave] != 0.0 and phase == 2:
                    xb[leave] = 0.0  # (moved by the step: it is held at zero)
                _pivot(binv, xb, dv, leave, m)
                kind[leave], con[leave] = q_kind, q_con
                cost[leave] = 1.0 if (q_kind == _S and phase == 2) else 0.0
                if q_kind == _S:
                    s_row = leave
                elif q_kind == _SLACK:
                    basic_slack[q_con] = True
                else:
                    for p in range(d):
                        bx[leave, p] = xq[p]
                it += 1
            # the answer: the smallest force scale s holding the unit load, its forces
            for i in range(n):
                for p in range(d):
                    x_out[gi, kj, i, p] = 0.0
            s_val = np.inf
            if status == OPTIMAL:
                s_val = xb[s_row] if s_row >= 0 else 0.0
                for r in range(m):
                    if kind[r] == _RAY:
                        v = max(xb[r], 0.0)
                        for p in range(d):
                            x_out[gi, kj, con[r], p] += v * bx[r, p]
            s_out[gi, kj] = s_val
            _duals(cost, binv, m, y)
            for c in range(m):
                y_out[gi, kj, c] = y[c]
            status_out[gi, kj] = status
            iters_out[gi, kj] = it
            if pruning:  # (the rest of the path, if every direction left holds more)
                s_most = max(s_most, s_val)  # (inf: not held)
                pruning = _pruned(step, kj, status, s_val, combos, s_seen, s_up)
                if pruning and _skip_rest(gi, step, order, margin, s_most, s_up, s_out, status_out):
                    break
            ready = warm and status == OPTIMAL and not soc
            if ready:  # the fixed columns' reduced costs, for the next direction's dual simplex
                d_s = 1.0
                for c in range(n):
                    d_s += binv[s_row, 6 + c] * bound[gi, c] if s_row >= 0 else 0.0
                for i in range(n):
                    d_sl[i] = -binv[s_row, 6 + i] if s_row >= 0 else 0.0
                if s_row >= 0:
                    _row_times_columns(binv, s_row, wt, n, d, dred)
                    for j in range(n * d):
                        dred[j] = -dred[j]
                else:
                    for j in range(n * d):
                        dred[j] = 0.0


def _jit(
    func: Callable[..., Any], inline: Literal["never", "always"] = "never"
) -> Callable[..., Any]:
    import numba  # imported on first use

    try:
        return numba.njit(cache=True, nogil=True, error_model="numpy", inline=inline)(func)
    except RuntimeError as exc:  # "cannot cache function ...: no locator available"
        logger.info("numba cache unavailable (%s); compiling without a cache", exc)
        return numba.njit(cache=False, nogil=True, error_model="numpy", inline=inline)(func)


def _kernel() -> Callable[..., Any]:
    with _COMPILE_LOCK:  # (a plan's threads may ask at once, the first time)
        if "solve" not in _COMPILED and not _aot.numba_available():
            _COMPILED["solve"] = _aot.compiled(__name__, "_solve_all")  # the container image
        if "solve" not in _COMPILED:
            global _column, _pivot, _cold_start, _entering, _row_times_columns, _wrench_prices
            global _duals, _pruned, _skip_rest
            _duals = _COMPILED["duals"] = _jit(_duals, "always")
            _pruned = _COMPILED["pruned"] = _jit(_pruned, "always")
            _skip_rest = _COMPILED["skip"] = _jit(_skip_rest, "always")
            _column = _COMPILED["column"] = _jit(_column, "always")
            _row_times_columns = _COMPILED["row"] = _jit(_row_times_columns, "always")
            _wrench_prices = _COMPILED["prices"] = _jit(_wrench_prices, "always")
            _entering = _COMPILED["entering"] = _jit(_entering, "always")
            _cold_start = _COMPILED["cold"] = _jit(_cold_start, "always")
            _pivot = _COMPILED["pivot"] = _jit(_pivot, "always")
            _COMPILED["solve"] = _jit(_solve_all)
        return _COMPILED["solve"]


@dataclass(frozen=True)
class Combinations:
    """Directions as non-negative combinations of directions solved before them on a path
    (for :func:`solve`'s ``prune``): combination ``c`` is ``e[target[c]] = sum_r coef[c, r]
    e[members[c, r]]`` (``coef >= 0``; a pair has a third coefficient 0), listed by the path
    position of its last member: those of position ``p`` are ``at[p]:at[p + 1]``.

    Attributes
    ----------
    at : (k + 1,) int64
    target : (C,) int64
    members : (C, 3) int64
    coef : (C, 3) float64
    margin : float
        A direction is skipped only when its bound holds more than the least weight so far
        times ``1 + margin``.
    """

    at: IntArray
    target: IntArray
    members: IntArray
    coef: FloatArray
    margin: float


_NO_COMBINATIONS = Combinations(
    np.zeros(1, dtype=np.int64),
    np.zeros(0, dtype=np.int64),
    np.zeros((0, 3), dtype=np.int64),
    np.zeros((0, 3)),
    0.0,
)


def solve(
    wh: FloatArray,
    normal: FloatArray,
    bound: FloatArray,
    dirs: FloatArray,
    soc: bool,
    mu: float,
    tolerance: float = 1e-10,
    max_iter: int = 500,
    warm: bool = True,
    order: IntArray | None = None,
    prune: Combinations | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, IntArray, IntArray]:
    """The payload programs of ``g`` grasps along ``k`` directions (module docstring).

    Parameters
    ----------
    wh : (g, n, d, 6) float
        Each contact's variables' wrenches, torques over the torque scale.
    normal : (g, n, d) float
        Each variable's normal force.
    bound : (g, n) float
        The normal-force bounds ``u_i`` (the largest 1).
    dirs : (k, 3) float
        Unit gravity directions.
    soc, mu
        Second-order cones ``mu x_0 >= ||x'||`` (else the variables are rays, ``x >= 0``).
    tolerance, max_iter
        The largest reduced cost at an optimum; the steps allowed per problem.
    warm, order
        Start each direction from the last one's optimal basis (fixed columns only); the
        order (k,) in which the directions are solved (default as given; the answers are
        always in the order of ``dirs``).
    prune : Combinations, optional
        Only the least weight held is wanted (its direction and value): a grasp's directions
        are solved along ``order`` until every one left on it is bounded to hold more than
        the least so far (by ``prune.margin``, relative), from the combinations ``prune``
        of directions solved before it (:class:`Combinations`); those are :data:`SKIPPED`,
        their ``s`` the bound (an upper bound: ``1 / s`` is a lower bound of the weight).
        The directions solved are solved exactly as without ``prune`` (the same steps, the
        same bits): only a suffix of the path is skipped.

    Returns
    -------
    s : (g, k) float
        The smallest force scale holding a unit weight (``inf`` where not solved).
    x : (g, k, n, d) float
    y : (g, k, 6 + n) float, the row duals
    status : (g, k) int, :data:`OPTIMAL`, :data:`INFEASIBLE` (not held), :data:`ITERATIONS`,
        :data:`UNBOUNDED` or (with ``prune``) :data:`SKIPPED`
    steps : (g, k) int
    """
    g, n, d, _ = wh.shape
    k = len(dirs)
    s = np.zeros((g, k))
    x = np.zeros((g, k, n, d))
    y = np.zeros((g, k, 6 + n))
    status = np.zeros((g, k), dtype=np.int64)
    steps = np.zeros((g, k), dtype=np.int64)
    args = [np.require(v, np.float64, ["C", "W"]) for v in (wh, normal, bound, dirs)]
    path = (
        np.arange(k, dtype=np.int64) if order is None else np.require(order, np.int64, ["C", "W"])
    )
    combos = _NO_COMBINATIONS if prune is None else prune
    table = (combos.at, combos.target, combos.members, combos.coef)
    _kernel()(
        *args,
        path,
        bool(soc),
        float(mu),
        float(tolerance),
        int(max_iter),
        bool(warm),
        prune is not None,
        float(combos.margin),
        *(np.require(a, a.dtype, ["C", "W"]) for a in table),  # (writable: one signature)
        s,
        x,
        y,
        status,
        steps,
    )
    return s, x, y, status, steps


def warm_up() -> None:
    """Compile (or load from the cache) the kernel once per process: a two-finger squeeze."""
    if _WARM[0]:
        return
    with _WARM_LOCK:
        if _WARM[0]:
            return
        wh = np.zeros((1, 2, 3, 6))
        wh[0, 0, :, :3] = np.eye(3)
        wh[0, 1, :, :3] = -np.eye(3)
        normal = np.tile([1.0, 0.0, 0.0], (1, 2, 1))
        solve(wh, normal, np.ones((1, 2)), np.eye(3)[:1], True, 0.5)
        solve(wh, np.ones((1, 2, 3)), np.ones((1, 2)), np.eye(3)[:1], False, 0.5)
        _WARM[0] = True


def ready() -> bool:
    """The kernel is compiled (:func:`warm_up` has run in this process)."""
    return _WARM[0]
