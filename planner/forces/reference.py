"""The reference: the same programs written in cvxpy, compiled once per shape with DPP
parameters (the grasp map, the wrench, the bounds) and solved by clarabel through cvxpy.

Slower than :mod:`planner.forces.conic` on the hot path, and independent of it (cvxpy does its
own canonicalisation): the tests compare the two. On an infeasible answer the certificate is
found by a second program, the theorem of the alternative written out: ``c`` and ``z >= 0``
(and joint multipliers ``v = v_+ - v_-``, ``v_+- >= 0``, with a hand's torque limits
``|T x| <= e``) with every ``W_i^T c + z_i normal_i + T_i^T v`` in the dual cone and
``c . (-w) + z . u + (v_+ + v_-) . e = -1``.
"""

from __future__ import annotations

import threading
import warnings
from functools import lru_cache
from typing import Any

import cvxpy as cp
import numpy as np

from planner._types import FloatArray
from planner.forces.cones import Columns
from planner.forces.results import Objective

_LOCK = threading.Lock()  # cvxpy's compiled problems are not shared between threads
#: a certificate: c_hat (6,), z (n,), the limited joints' multipliers (m,)
Cert = tuple[FloatArray, FloatArray, FloatArray]
#: the torque rows of a program: T (m, n, d) and e (m,), in its units
TorqueRows = tuple[FloatArray, FloatArray]


def _solve(prob: cp.Problem, max_iter: int) -> None:
    """Solve by clarabel; cvxpy's "may be inaccurate" warning is dropped: the status says it,
    and every answer is re-checked in numpy anyway."""
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message="Solution may be inaccurate", category=UserWarning
        )
        prob.solve(solver=cp.CLARABEL, max_iter=max_iter)


def _torque_limits(p: dict[str, Any], flat: cp.Expression, nd: int, m: int) -> list[cp.Constraint]:
    """``|T x| <= e`` (parameters ``T`` (m, n d) and ``e`` (m,)); none for ``m == 0``."""
    if not m:
        return []
    p["T"] = cp.Parameter((m, nd))
    p["e"] = cp.Parameter(m, nonneg=True)
    return [cp.abs(p["T"] @ flat) <= p["e"]]


def _set_torques(p: dict[str, Any], t_hat: TorqueRows | None) -> None:
    if t_hat is not None:
        p["T"].value = t_hat[0].reshape(len(t_hat[1]), -1)
        p["e"].value = t_hat[1]


@lru_cache(maxsize=32)
def _model(
    n: int, d: int, soc: bool, objective: str, bounded: bool, m: int = 0
) -> tuple[cp.Problem, dict[str, Any], cp.Variable]:
    x = cp.Variable((n, d))
    p: dict[str, Any] = {
        "G": cp.Parameter((6, n * d)),
        "w": cp.Parameter(6),
        "normal": cp.Parameter((n, d)),
        "F": cp.Parameter((3 * n, n * d)),
        "mu": cp.Parameter(nonneg=True),
        "u": cp.Parameter(n, nonneg=True),
    }
    flat = cp.reshape(x, (n * d,), order="C")
    f_n = cp.sum(cp.multiply(p["normal"], x), axis=1)
    cons = [p["G"] @ flat + p["w"] == 0, *_torque_limits(p, flat, n * d, m)]
    if soc:
        cons += [cp.SOC(p["mu"] * x[i, 0], x[i, 1:]) for i in range(n)]
    else:
        cons.append(x >= 0)
    if bounded:
        cons.append(f_n <= p["u"])
    goal = {
        "max_normal": cp.max(f_n),
        "sum": cp.sum(f_n),
        "norm2": cp.norm(p["F"] @ flat, 2),
    }[objective]
    return cp.Problem(cp.Minimize(goal), cons), p, x


def solve(
    cols: Columns,
    g_hat: FloatArray,
    w_hat: FloatArray,
    u_hat: FloatArray | None,
    objective: Objective,
    max_iter: int,
    t_hat: TorqueRows | None = None,
) -> tuple[str, FloatArray, Cert | None, str]:
    """As :func:`planner.forces.solve._fast`: status, x (n, d), certificate, message."""
    n, d = cols.shape
    m = 0 if t_hat is None else len(t_hat[1])
    with _LOCK:
        prob, p, x = _model(n, d, cols.kind == "soc", objective, u_hat is not None, m)
        _set_torques(p, t_hat)
        p["G"].value = g_hat.reshape(n * d, 6).T
        p["w"].value = w_hat
        p["normal"].value = cols.normal
        force = np.zeros((3 * n, n * d))
        for i in range(n):
            force[3 * i : 3 * i + 3, i * d : (i + 1) * d] = cols.force[i].T
        p["F"].value = force
        p["mu"].value = float(cols.sigma[0])
        p["u"].value = np.zeros(n) if u_hat is None else u_hat
        try:
            _solve(prob, max_iter)
        except cp.error.SolverError as exc:
            return "error", np.zeros((n, d)), None, f"cvxpy: {exc}"
        status = prob.status
        xv = None if x.value is None else np.array(x.value)
    if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and xv is not None:
        return "optimal", xv, None, ""
    if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        cert = _alternative(cols, g_hat, w_hat, u_hat, t_hat)
        if cert is None:
            return "error", np.zeros((n, d)), None, "cvxpy: infeasible, but no certificate found"
        return "infeasible", np.zeros((n, d)), cert, ""
    return "error", np.zeros((n, d)), None, f"cvxpy ended with {status}"


def _alternative(
    cols: Columns,
    g_hat: FloatArray,
    w_hat: FloatArray,
    u_hat: FloatArray | None,
    t_hat: TorqueRows | None = None,
) -> Cert | None:
    """``(c, z, v)`` of the theorem of the alternative (module docstring), or None."""
    n = cols.shape[0]
    m = 0 if t_hat is None else len(t_hat[1])
    c = cp.Variable(6)
    z = cp.Variable(n, nonneg=True)
    v_plus, v_minus = cp.Variable(m, nonneg=True), cp.Variable(m, nonneg=True)
    cons: list[cp.Constraint] = []
    for i in range(n):
        y = g_hat[i] @ c + z[i] * cols.normal[i]
        if t_hat is not None:
            y = y + t_hat[0][:, i, :].T @ (v_plus - v_minus)
        if cols.kind == "soc":
            s = y / cols.sigma
            cons.append(cp.SOC(s[0], s[1:]))
        else:
            cons.append(y >= 0)
    upper = np.zeros(n) if u_hat is None else u_hat
    gap = c @ -w_hat + z @ upper
    if t_hat is not None:
        gap = gap + (v_plus + v_minus) @ t_hat[1]
    cons.append(gap == -1)
    if u_hat is None:
        cons.append(z == 0)
    goal = cp.norm(c, 2) + cp.sum(z) + (cp.sum(v_plus + v_minus) if m else 0)
    prob = cp.Problem(cp.Minimize(goal), cons)
    try:
        _solve(prob, 200)
    except cp.error.SolverError:
        return None
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or c.value is None:
        return None
    v = np.zeros(m) if not m else np.array(v_plus.value) - np.array(v_minus.value)
    return np.array(c.value), np.array(z.value), v


@lru_cache(maxsize=32)
def _payload_model(
    n: int, d: int, soc: bool, m: int = 0
) -> tuple[cp.Problem, dict[str, Any], cp.Variable, cp.Variable]:
    x = cp.Variable((n, d))
    mass = cp.Variable()
    p: dict[str, Any] = {
        "G": cp.Parameter((6, n * d)),
        "a": cp.Parameter(6),
        "normal": cp.Parameter((n, d)),
        "mu": cp.Parameter(nonneg=True),
        "u": cp.Parameter(n, nonneg=True),
    }
    flat = cp.reshape(x, (n * d,), order="C")
    f_n = cp.sum(cp.multiply(p["normal"], x), axis=1)
    cons = [p["G"] @ flat + mass * p["a"] == 0, f_n <= p["u"], *_torque_limits(p, flat, n * d, m)]
    if soc:
        cons += [cp.SOC(p["mu"] * x[i, 0], x[i, 1:]) for i in range(n)]
    else:
        cons.append(x >= 0)
    return cp.Problem(cp.Maximize(mass), cons), p, x, mass


def payload(
    cols: Columns,
    g_hat: FloatArray,
    directions: FloatArray,
    u_hat: FloatArray,
    max_iter: int,
    t_hat: TorqueRows | None = None,
) -> tuple[str, FloatArray, FloatArray, str]:
    """Per direction (one cvxpy solve each): maximise ``m`` with ``G x + m (d, 0) = 0``,
    ``f_n <= u`` (and ``|T x| <= e``); status, the masses (k,) and x (k, n, d) in the
    program's units, message."""
    n, d = cols.shape
    k = len(directions)
    masses, xs = np.zeros(k), np.zeros((k, n, d))
    with _LOCK:
        prob, p, x, m = _payload_model(
            n, d, cols.kind == "soc", 0 if t_hat is None else len(t_hat[1])
        )
        _set_torques(p, t_hat)
        p["G"].value = g_hat.reshape(n * d, 6).T
        p["normal"].value = cols.normal
        p["mu"].value = float(cols.sigma[0])
        p["u"].value = u_hat
        for j in range(k):
            p["a"].value = np.concatenate([directions[j], np.zeros(3)])
            try:
                _solve(prob, max_iter)
            except cp.error.SolverError as exc:
                return "error", masses, xs, f"cvxpy: {exc}"
            if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or x.value is None:
                return "error", masses, xs, f"cvxpy ended with {prob.status}"
            masses[j], xs[j] = float(np.asarray(m.value)), np.array(x.value)
    return "optimal", masses, xs, ""
