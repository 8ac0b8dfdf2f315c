"""Cross products and lengths of 3-vectors stored as rows, with numpy's own arithmetic.

``numpy.cross`` and ``numpy.linalg.norm(x, axis=1)`` cost tens of microseconds on the few rows of
a grasp (argument handling, ``moveaxis``, a reduction over a length-3 axis); these do the same
floating-point operations in the same order, so they give the same bits, in a few ufunc calls.
"""

from __future__ import annotations

import numpy as np

from planner._types import FloatArray, IntArray

#: ``x[..., _NEXT]`` and ``x[..., _AFTER]``: the components ``(i + 1) % 3`` and ``(i + 2) % 3``
_NEXT = np.array([1, 2, 0])
_AFTER = np.array([2, 0, 1])


def cross_rows(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a x b`` over the last axis (length 3; leading axes broadcast), with the products and
    differences of ``numpy.cross`` (``c_i = a_(i+1) b_(i+2) - a_(i+2) b_(i+1)``), so the same bits,
    in four gathers and three ufunc calls instead of its dozen Python-level steps."""
    out: FloatArray = a[..., _NEXT] * b[..., _AFTER] - a[..., _AFTER] * b[..., _NEXT]
    return out


def row_norms(x: FloatArray) -> FloatArray:
    """(n,) float: the length of each row of a C-contiguous (n, 3) array, with the additions of
    ``numpy.linalg.norm(x, axis=1)`` on it (``(x0^2 + x1^2) + x2^2``), so the same bits."""
    sq = x * x
    out: FloatArray = np.sqrt(sq[:, 0] + sq[:, 1] + sq[:, 2])
    return out


def distinct_slots(*arrays: FloatArray) -> tuple[IntArray, IntArray]:
    """The rows of ``g`` grasps' contacts (each array (g, n, 3)) worth computing once: a slot
    ``j`` whose rows are the same in every grasp (a plan's fixed contacts) once, the others per
    grasp. Returns ``pick`` (u,), the flat rows (of ``a.reshape(-1, 3)``) to compute, and
    ``index`` (g, n), where each grasp's contact lies among them: ``f(rows[pick])[index]`` is
    ``f(rows).reshape(g, n, ...)`` for a row-wise ``f``."""
    g, n = arrays[0].shape[:2]
    shared = np.ones(n, dtype=bool)
    for a in arrays:
        shared &= (a == a[:1]).all(axis=(0, 2))
    once, each = np.flatnonzero(shared), np.flatnonzero(~shared)
    pick = np.concatenate([once, (n * np.arange(g)[:, None] + each).ravel()])
    index = np.empty((g, n), dtype=np.intp)
    index[:, once] = np.arange(len(once))
    index[:, each] = len(once) + np.arange(g * len(each)).reshape(g, len(each))
    return pick, index


def dots(a: FloatArray, b: FloatArray) -> FloatArray:
    """``(a * b).sum(axis=-1)`` over a last axis of length 3 (leading axes broadcast), in the
    same order (``(a0 b0 + a1 b1) + a2 b2``), without numpy's slow reduction over a short
    last axis."""
    out: FloatArray = a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]
    return out


def along(ufunc: np.ufunc, a: FloatArray, axis: int) -> FloatArray:
    """``ufunc.reduce(a, axis)`` for a short ``axis`` (a few contacts, a cone's few edges),
    one whole-array ``ufunc`` call per entry along it (numpy's reduction over a short axis
    costs far more per element). The same operations in the same order for ``np.maximum``
    and ``np.minimum``; for ``np.add`` left to right."""
    parts = np.moveaxis(a, axis, 0)
    out: FloatArray = parts[0].copy()
    for part in parts[1:]:
        ufunc(out, part, out=out)
    return out
