"""The fast path: the contact-force programs in clarabel's own form, built once per shape.

A program is ``K`` independent blocks (one per external wrench or gravity direction), each with
the ``n d`` force variables ``x`` of :mod:`planner.forces.cones` and at most one extra variable
``e`` (the largest normal force ``t``, the 2-norm bound ``r`` or the held mass). In clarabel's
form ``min q . v  s.t.  A v + s = b,  s in K``, each block's rows are

* equilibrium (zero cone, 6): ``G x [+ a e] = b_eq`` (``G`` the wrench columns with torques
  divided by the torque scale; ``a`` the direction a mass pulls in);
* its cones: ``-sigma x + s = 0`` (a second-order cone per contact, or ``x >= 0``);
* bound sets (non-negative, n each): ``N x - e <= 0`` (the largest normal force) or
  ``N x <= u`` (``max_force``);
* the 2-norm (one second-order cone): ``(r, F x)``.

The sparsity depends only on the :class:`Shape`; the values are recomputed per call and put
into a cached solver with ``update`` (one per shape and thread), so that the KKT system's
symbolic analysis is done once. A primal infeasible answer comes with clarabel's certificate
``z in K*``, ``A^T z = 0``, ``b . z < 0`` (its equilibrium and ``max_force`` rows are the
:class:`planner.forces.results.ForceCertificate`, re-checked by the caller).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp

from planner._types import FloatArray, IntArray

OK = ("Solved", "AlmostSolved")
INFEASIBLE = ("PrimalInfeasible", "AlmostPrimalInfeasible")


@dataclass(frozen=True)
class Shape:
    """The structure of a program (and the key of its cached solver)."""

    n: int
    d: int
    soc: bool  # second-order cones per contact (else x >= 0)
    blocks: int
    extra: bool  # each block has an extra variable e
    eq_extra: bool  # e enters the equilibrium rows (a held mass)
    bounds: tuple[bool, ...]  # the bound sets: True "N x - e <= 0", False "N x <= u"
    norm2: bool  # the 2-norm cone (r, F x)
    max_iter: int


@dataclass(frozen=True)
class Data:
    """The values of a program of some :class:`Shape`."""

    wrench: FloatArray  # (n, d, 6): G's columns, or (K, n, d, 6): each block's own
    sigma: FloatArray  # (d,)
    normal: FloatArray  # (n, d)
    force: FloatArray  # (n, d, 3): F's columns (norm2)
    eq_rhs: FloatArray  # (K, 6)
    eq_col: FloatArray  # (K, 6): a (eq_extra)
    upper: FloatArray  # (n,): u
    q_x: FloatArray  # (n, d): the objective's weights of x in every block
    q_e: float  # the objective's weight of e in every block


@dataclass(frozen=True)
class Rows:
    """Where each block's parts sit: variables and rows (offsets of block 0 and strides)."""

    var_stride: int
    row_stride: int
    bound_rows: tuple[int, ...]  # each bound set's first row within a block


@dataclass(frozen=True)
class Solution:
    status: str
    x: FloatArray  # (K, n, d)
    e: FloatArray  # (K,)
    z_eq: FloatArray  # (K, 6)
    z_bounds: FloatArray  # (K, number of bound sets, n)
    iterations: int


def _block(
    shape: Shape, data: Data, k: int, vo: int, ro: int
) -> tuple[list[Any], list[Any], list[Any]]:
    """(rows, cols, vals) pieces of block ``k`` (variables from ``vo``, rows from ``ro``)."""
    n, d = shape.n, shape.d
    nd = n * d
    rows: list[Any] = []
    cols: list[Any] = []
    vals: list[Any] = []
    e_col = vo + nd
    rows.append(ro + np.tile(np.arange(6), nd))
    cols.append(vo + np.repeat(np.arange(nd), 6))
    vals.append((data.wrench if data.wrench.ndim == 3 else data.wrench[k]).reshape(nd * 6))
    if shape.eq_extra:
        rows.append(ro + np.arange(6))
        cols.append(np.full(6, e_col))
        vals.append(data.eq_col[k])
    r = ro + 6
    rows.append(r + np.arange(nd))
    cols.append(vo + np.arange(nd))
    vals.append(-np.tile(data.sigma, n))
    r += nd
    for with_e in shape.bounds:
        rows.append(r + np.repeat(np.arange(n), d))
        cols.append(vo + np.arange(nd))
        vals.append(data.normal.reshape(nd))
        if with_e:
            rows.append(r + np.arange(n))
            cols.append(np.full(n, e_col))
            vals.append(-np.ones(n))
        r += n
    if shape.norm2:
        rows.append(np.array([r]))
        cols.append(np.array([e_col]))
        vals.append(np.array([-1.0]))
        rows.append(r + 1 + (3 * np.arange(n)[:, None, None] + np.arange(3)).repeat(d, 1).ravel())
        cols.append(vo + np.repeat(np.arange(nd), 3))
        vals.append(-data.force.reshape(nd * 3))
    return rows, cols, vals


def layout(shape: Shape) -> Rows:
    """The variable and row strides of a block and its bound sets' rows."""
    nd = shape.n * shape.d
    first = 6 + nd
    bound_rows = tuple(first + j * shape.n for j in range(len(shape.bounds)))
    row_stride = first + len(shape.bounds) * shape.n + (1 + 3 * shape.n if shape.norm2 else 0)
    return Rows(nd + int(shape.extra), row_stride, bound_rows)


def _cones(shape: Shape) -> list[object]:
    one: list[object] = [clarabel.ZeroConeT(6)]
    if shape.soc:
        one += [clarabel.SecondOrderConeT(shape.d) for _ in range(shape.n)]
    else:
        one.append(clarabel.NonnegativeConeT(shape.n * shape.d))
    one += [clarabel.NonnegativeConeT(shape.n) for _ in shape.bounds]
    if shape.norm2:
        one.append(clarabel.SecondOrderConeT(1 + 3 * shape.n))
    return one * shape.blocks


def _assemble(
    shape: Shape, data: Data
) -> tuple[IntArray, IntArray, FloatArray, FloatArray, FloatArray]:
    """rows, cols, vals of ``A`` (COO, fixed order for the shape: block by block, each as
    :func:`_block` lays it out), ``b`` and ``q``. The blocks differ only in their offsets, their
    wrench columns (when ``data.wrench`` has one per block) and their ``eq_col``: block 0 is
    laid out once and repeated."""
    lay = layout(shape)
    k_all, nd = shape.blocks, shape.n * shape.d
    r0, c0, v0 = (np.concatenate(part) for part in _block(shape, data, 0, 0, 0))
    rows = (r0[None, :] + lay.row_stride * np.arange(k_all)[:, None]).ravel()
    cols = (c0[None, :] + lay.var_stride * np.arange(k_all)[:, None]).ravel()
    vals = np.tile(v0, (k_all, 1))
    if data.wrench.ndim == 4:
        vals[:, : nd * 6] = data.wrench.reshape(k_all, nd * 6)
    if shape.eq_extra:
        vals[:, nd * 6 : nd * 6 + 6] = data.eq_col
    b = np.zeros((k_all, lay.row_stride))
    b[:, :6] = data.eq_rhs
    for start, with_e in zip(lay.bound_rows, shape.bounds, strict=True):
        if not with_e:
            b[:, start : start + shape.n] = data.upper
    q = np.zeros((k_all, lay.var_stride))
    q[:, :nd] = data.q_x.reshape(nd)
    if shape.extra:
        q[:, nd] = data.q_e
    return rows.astype(np.intp), cols.astype(np.intp), vals.ravel(), b.ravel(), q.ravel()


class _Cached:
    """A solver of one shape: the CSC pattern of ``A`` (and the order of its COO values)."""

    def __init__(
        self, shape: Shape, rows: IntArray, cols: IntArray, n_rows: int, n_var: int
    ) -> None:
        order = sp.csc_matrix(
            (np.arange(1, len(rows) + 1, dtype=np.float64), (rows, cols)), shape=(n_rows, n_var)
        )
        order.sort_indices()
        self.perm = order.data.astype(np.intp) - 1
        self.indices, self.indptr = order.indices, order.indptr
        self.shape = (n_rows, n_var)
        self.cones = _cones(shape)
        self.max_iter = shape.max_iter
        self.solver: clarabel.DefaultSolver | None = None

    def matrix(self, vals: FloatArray) -> sp.csc_matrix:
        return sp.csc_matrix((vals[self.perm], self.indices, self.indptr), shape=self.shape)

    def settings(self) -> clarabel.DefaultSettings:
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.presolve_enable = False
        settings.input_sparse_dropzeros = False
        settings.max_iter = self.max_iter
        return settings


_LOCAL = threading.local()
#: cached shapes per thread (a plan's threads each keep their own solvers)
_MAX_CACHED = 64


def _cached(shape: Shape, rows: IntArray, cols: IntArray, n_rows: int, n_var: int) -> _Cached:
    cache: dict[Shape, _Cached] | None = getattr(_LOCAL, "cache", None)
    if cache is None:
        cache = _LOCAL.cache = {}
    entry = cache.get(shape)
    if entry is None:
        if len(cache) >= _MAX_CACHED:
            cache.pop(next(iter(cache)))
        entry = cache[shape] = _Cached(shape, rows, cols, n_rows, n_var)
    return entry


def solve(shape: Shape, data: Data, reuse: bool = True) -> Solution:
    """Solve the program; ``reuse`` False builds a new solver (the benchmark's comparison)."""
    rows, cols, vals, b, q = _assemble(shape, data)
    lay = layout(shape)
    n_var, n_rows = len(q), len(b)
    entry = _cached(shape, rows, cols, n_rows, n_var)
    a = entry.matrix(vals)
    if entry.solver is None or not reuse:
        p = sp.csc_matrix((n_var, n_var))
        solver = clarabel.DefaultSolver(p, q, a, b, entry.cones, entry.settings())
        if reuse:
            entry.solver = solver
    else:
        solver = entry.solver
        solver.update(A=a, b=b, q=q)
    sol = solver.solve()
    x = np.asarray(sol.x, dtype=np.float64).reshape(shape.blocks, lay.var_stride)
    z = np.asarray(sol.z, dtype=np.float64).reshape(shape.blocks, lay.row_stride)
    nd = shape.n * shape.d
    z_b = (
        np.stack([z[:, s : s + shape.n] for s in lay.bound_rows], axis=1)
        if shape.bounds
        else np.zeros((shape.blocks, 0, shape.n))
    )
    return Solution(
        status=str(sol.status),
        x=x[:, :nd].reshape(shape.blocks, shape.n, shape.d),
        e=x[:, nd] if shape.extra else np.zeros(shape.blocks),
        z_eq=z[:, :6],
        z_bounds=z_b,
        iterations=int(sol.iterations),
    )
