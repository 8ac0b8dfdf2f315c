"""Compiled contact frames and wrenches (numba), bit for bit those of :mod:`.wrenches`.

:func:`planner.closure.wrenches.primitive_wrenches` and
:func:`planner.closure.exact.section_basis_wrenches` run on every n-th finger call (the fixed
contacts' edge wrenches; the feasible candidates' section bases). In numpy each is some thirty
ufunc calls on a few rows; here it is one loop per contact with the same floating-point
operations in the same order (negation, the cross products ``c_i = a_(i+1) b_(i+2) -
a_(i+2) b_(i+1)``, the length ``sqrt((x0^2 + x1^2) + x2^2)``, the edge
``(n_in + mu (cos t1 + sin t2)) / sqrt(1 + mu^2)`` and the torque ``(p - c) x f / rho``; the
cosines, sines and ``sqrt(1 + mu^2)`` come from numpy), and no contraction into fused
multiply-adds (numba does not allow it without ``fastmath``), so the results are the same bits;
the tests compare them on seeded input.

:func:`planner.validation.unit_normals` normalises the candidates' normals the same way, and
the exact n-th finger branch builds its feasible candidates' witness wrenches
``E0 + x1 E1 + x2 E2`` in place (:func:`_witness_wrenches`).

The numpy functions use these kernels only once :func:`warm_up` has compiled them (it runs in
:func:`planner.closure.exact.warm_up`), so a process that never warms the kernels up never loads
numba for them.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from planner._types import FloatArray, IntArray
from planner.closure._kernels import KernelSet, kernel_input

_WARM = [False]


def _frame(normals: FloatArray, i: int, frame: FloatArray) -> None:
    """Row ``i``'s frame into ``frame`` (3, 3): ``n_in``, ``t1``, ``t2`` (the convention of
    :func:`planner.closure.wrenches.contact_frames`)."""
    n0, n1, n2 = -normals[i, 0], -normals[i, 1], -normals[i, 2]
    use_y = abs(n0) >= 0.9
    a0 = 0.0 if use_y else 1.0
    a1 = 1.0 if use_y else 0.0
    a2 = 0.0
    c0 = n1 * a2 - n2 * a1
    c1 = n2 * a0 - n0 * a2
    c2 = n0 * a1 - n1 * a0
    length = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    c0, c1, c2 = c0 / length, c1 / length, c2 / length
    frame[0, 0], frame[0, 1], frame[0, 2] = n0, n1, n2
    frame[1, 0], frame[1, 1], frame[1, 2] = c0, c1, c2
    frame[2, 0] = n1 * c2 - n2 * c1
    frame[2, 1] = n2 * c0 - n0 * c2
    frame[2, 2] = n0 * c1 - n1 * c0


def _put_wrench(
    out: FloatArray, i: int, j: int, f0: float, f1: float, f2: float, arm: FloatArray, rho: float
) -> None:
    """``out[i, j] = (f, (arm x f) / rho)``."""
    out[i, j, 0], out[i, j, 1], out[i, j, 2] = f0, f1, f2
    out[i, j, 3] = (arm[1] * f2 - arm[2] * f1) / rho
    out[i, j, 4] = (arm[2] * f0 - arm[0] * f2) / rho
    out[i, j, 5] = (arm[0] * f1 - arm[1] * f0) / rho


def _edge_wrenches(
    points: FloatArray,
    normals: FloatArray,
    cos: FloatArray,
    sin: FloatArray,
    mu: float,
    denom: float,
    center: FloatArray,
    rho: float,
    out: FloatArray,
) -> None:
    """The hard-finger primitive wrenches into ``out`` (n, m, 6).

    Parameters
    ----------
    points : (n, 3) float, metres
    normals : (n, 3) float, outward unit normals
    cos, sin : (m,) float
        Of the edge angles (:func:`planner.closure.wrenches.cone_angles`).
    mu : float
    denom : float
        ``sqrt(1 + mu^2)``.
    center : (3,) float, metres
    rho : float, metres
    """
    frame = np.empty((3, 3))
    arm = np.empty(3)
    for i in range(points.shape[0]):
        _frame(normals, i, frame)
        for d in range(3):
            arm[d] = points[i, d] - center[d]
        for j in range(cos.shape[0]):
            e0 = (frame[0, 0] + mu * (cos[j] * frame[1, 0] + sin[j] * frame[2, 0])) / denom
            e1 = (frame[0, 1] + mu * (cos[j] * frame[1, 1] + sin[j] * frame[2, 1])) / denom
            e2 = (frame[0, 2] + mu * (cos[j] * frame[1, 2] + sin[j] * frame[2, 2])) / denom
            _put_wrench(out, i, j, e0, e1, e2, arm, rho)


def _section_wrenches(
    points: FloatArray, normals: FloatArray, center: FloatArray, rho: float, out: FloatArray
) -> None:
    """The wrenches of the unit forces ``n_in``, ``t1``, ``t2`` into ``out`` (n, 3, 6) (points
    (n, 3) metres, outward unit normals (n, 3), centre (3,) metres, ``rho`` metres)."""
    frame = np.empty((3, 3))
    arm = np.empty(3)
    for i in range(points.shape[0]):
        _frame(normals, i, frame)
        for d in range(3):
            arm[d] = points[i, d] - center[d]
        for k in range(3):
            _put_wrench(out, i, k, frame[k, 0], frame[k, 1], frame[k, 2], arm, rho)


def _witness_wrenches(
    points: FloatArray,
    normals: FloatArray,
    rows: IntArray,
    witness: FloatArray,
    center: FloatArray,
    rho: float,
    out: FloatArray,
) -> None:
    """``out[i] = E0 + x1 E1 + x2 E2`` for each ``i`` in ``rows``: the wrench of the force
    ``n_in + x1 t1 + x2 t2`` at candidate ``i`` (``E`` its section wrenches, ``x = witness[i]``),
    added as numpy adds ``E[:, 0] + x[:, 0:1] * E[:, 1] + x[:, 1:2] * E[:, 2]``.

    Parameters
    ----------
    points : (V, 3) float, metres
    normals : (V, 3) float, outward unit normals
    rows : (U,) int
    witness : (V, 2) float
        Section coordinates of each candidate's witness force.
    center : (3,) float, metres
    rho : float, metres
    out : (V, 6) float
        Written at ``rows`` only.
    """
    frame = np.empty((3, 3))
    arm = np.empty(3)
    basis = np.empty((1, 3, 6))
    for k in range(rows.shape[0]):
        i = rows[k]
        _frame(normals, i, frame)
        for d in range(3):
            arm[d] = points[i, d] - center[d]
        for j in range(3):
            _put_wrench(basis, 0, j, frame[j, 0], frame[j, 1], frame[j, 2], arm, rho)
        x1, x2 = witness[i, 0], witness[i, 1]
        for d in range(6):
            out[i, d] = basis[0, 0, d] + x1 * basis[0, 1, d] + x2 * basis[0, 2, d]


def _unit_rows(rows: FloatArray, out: FloatArray) -> bool:
    """Each (n, 3) row divided by its largest ``|entry|`` (if not 0), then by its length, into
    ``out`` (the arithmetic of :func:`planner.validation.unit_normals`); False when some row's
    length ``|row|`` is not above 1e-12 (the caller then reports it, ``out`` undefined)."""
    ok = True
    for i in range(rows.shape[0]):
        a0, a1, a2 = rows[i, 0], rows[i, 1], rows[i, 2]
        scale = max(max(abs(a0), abs(a1)), abs(a2))
        safe = scale if scale > 0 else 1.0
        u0, u1, u2 = a0 / safe, a1 / safe, a2 / safe
        length = np.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        if not length * scale > 1e-12:
            ok = False
        out[i, 0], out[i, 1], out[i, 2] = u0 / length, u1 / length, u2 / length
    return ok


_kernel = KernelSet(
    globals(),
    ("_frame", "_put_wrench"),
    ("_edge_wrenches", "_section_wrenches", "_unit_rows", "_witness_wrenches"),
)


def ready() -> bool:
    """The kernels are compiled (:func:`warm_up` has run in this process)."""
    return _WARM[0]


def _contacts(points: Any, normals: Any, center: Any) -> tuple[Any, Any, Any] | None:
    """The kernels' view of (n, 3) points, (n, 3) normals and a (3,) centre, or None when the
    shapes do not fit those (the kernels index without bounds checks; the numpy formulas then
    run, with their broadcasting and errors)."""
    pts, nrm, c = (
        kernel_input(points, np.float64),
        kernel_input(normals, np.float64),
        kernel_input(center, np.float64),
    )
    if pts.ndim != 2 or pts.shape[1] != 3 or nrm.shape != pts.shape or c.shape != (3,):
        return None
    return pts, nrm, c


def edge_wrenches(
    points: FloatArray,
    normals: FloatArray,
    cos: FloatArray,
    sin: FloatArray,
    mu: float,
    denom: float,
    center: FloatArray,
    rho: float,
) -> FloatArray | None:
    """(n, m, 6) float: compiled :func:`_edge_wrenches` (float64 copies made where needed), or
    None when the shapes do not fit (see :func:`_contacts`)."""
    args = _contacts(points, normals, center)
    cos_, sin_ = kernel_input(cos, np.float64), kernel_input(sin, np.float64)
    if args is None or cos_.ndim != 1 or sin_.shape != cos_.shape:
        return None
    pts, nrm, c = args
    out = np.empty((pts.shape[0], cos_.shape[0], 6))
    _kernel("_edge_wrenches")(pts, nrm, cos_, sin_, float(mu), float(denom), c, float(rho), out)
    return out


def section_wrenches(
    points: FloatArray, normals: FloatArray, center: FloatArray, rho: float
) -> FloatArray | None:
    """(n, 3, 6) float: compiled :func:`_section_wrenches`, or None when the shapes do not
    fit."""
    args = _contacts(points, normals, center)
    if args is None:
        return None
    pts, nrm, c = args
    out = np.empty((pts.shape[0], 3, 6))
    _kernel("_section_wrenches")(pts, nrm, c, float(rho), out)
    return out


def witness_wrenches(
    points: FloatArray,
    normals: FloatArray,
    rows: IntArray,
    witness: FloatArray,
    center: FloatArray,
    rho: float,
    out: FloatArray,
) -> None:
    """Compiled :func:`_witness_wrenches` (``out`` (V, 6) float64 C-contiguous, written in
    place). Raises ValueError where the shapes or ``rows`` do not fit."""
    args = _contacts(points, normals, center)
    idx, x = kernel_input(rows, np.intp), kernel_input(witness, np.float64)
    n = -1 if args is None else args[0].shape[0]
    if (
        args is None
        or x.shape != (n, 2)
        or out.shape != (n, 6)
        or out.dtype != np.float64
        or not out.flags.c_contiguous
        or not out.flags.writeable
        or idx.ndim != 1
        or (idx.size and (idx.min() < 0 or idx.max() >= n))
    ):
        raise ValueError("witness_wrenches: (V, 3) points and normals, (V, 2) witness, (V, 6) out")
    _kernel("_witness_wrenches")(args[0], args[1], idx, x, args[2], float(rho), out)


def unit_rows(rows: FloatArray) -> FloatArray | None:
    """(n, 3) float: compiled :func:`_unit_rows` of finite (n, 3) rows, or None when a row is
    (near) zero or the shape is not (n, 3)."""
    src = kernel_input(rows, np.float64)
    if src.ndim != 2 or src.shape[1] != 3:
        return None
    out = np.empty_like(src)
    return out if _kernel("_unit_rows")(src, out) else None


_WARM_LOCK = threading.Lock()


def warm_up() -> None:
    """Compile (or load from the cache) both kernels, once per process; then
    :func:`ready` is True."""
    if _WARM[0]:
        return
    with _WARM_LOCK:
        if _WARM[0]:
            return
        pts = np.array([[0.1, 0.0, 0.0], [0.0, -0.1, 0.0]])
        theta = 2.0 * np.pi * np.arange(3) / 3
        edge_wrenches(pts, pts * 10, np.cos(theta), np.sin(theta), 0.5, 1.25**0.5, pts[0], 0.1)
        section_wrenches(pts, pts * 10, pts[0], 0.1)
        unit_rows(pts)
        witness_wrenches(pts, pts * 10, np.arange(2), pts[:, :2], pts[0], 0.1, np.zeros((2, 6)))
        _WARM[0] = True
