"""Distances between grasps: a bottleneck matching of their contacts."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from planner._types import FloatArray
from planner.errors import InputError


def bottleneck_within(a: FloatArray, b: FloatArray, distance: float) -> bool:
    """Whether some matching of the contacts ``a`` (n, 3) to ``b`` (n, 3) moves every contact by
    at most ``distance`` metres (a perfect matching in the graph of pairs within it)."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    far = (d > distance).astype(np.float64)
    rows, cols = linear_sum_assignment(far)
    return bool(far[rows, cols].sum() == 0.0)


def grasp_distance(a: Any, b: Any) -> float:
    """Distance between two grasps of n contacts: the smallest, over the matchings of their
    contacts, of the largest distance between matched contacts (a bottleneck matching).

    Parameters
    ----------
    a, b : (n, 3) float, metres
        Contact positions (their order does not matter).

    Returns
    -------
    float, metres
        ``grasp_distance(a, b) <= d`` iff every contact of ``a`` can be paired with its own
        contact of ``b`` at most ``d`` away.
    """
    pa = np.asarray(a, dtype=np.float64)
    pb = np.asarray(b, dtype=np.float64)
    if pa.ndim != 2 or pa.shape[1] != 3 or pa.shape != pb.shape:
        raise InputError("grasps", f"expected two (n, 3) arrays; got {pa.shape} and {pb.shape}")
    d = np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2)
    values = np.unique(d)
    lo, hi = 0, len(values) - 1  # the answer is one of the pairwise distances
    while lo < hi:
        mid = (lo + hi) // 2
        if bottleneck_within(pa, pb, float(values[mid])):
            hi = mid
        else:
            lo = mid + 1
    return float(values[lo])
