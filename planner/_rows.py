"""Cross products and lengths of 3-vectors stored as rows, with numpy's own arithmetic.

``numpy.cross`` and ``numpy.linalg.norm(x, axis=1)`` cost tens of microseconds on the few rows of
a grasp (argument handling, ``moveaxis``, a reduction over a length-3 axis); these do the same
floating-point operations in the same order, so they give the same bits, in a few ufunc calls.
"""

from __future__ import annotations

import numpy as np

from planner._types import FloatArray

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
