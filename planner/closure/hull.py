"""The one qhull wrapper: every convex hull and Delaunay triangulation in wrench space.

One rule for every caller: try the option sets of the caller's *order*, in turn; an attempt fails
on ``QhullError`` or ``ValueError`` (degenerate or too few points) or when the caller's
``accept`` refuses its result, and the next one runs; when all fail the caller gets ``None`` and
every failure (:class:`QhullRun`) and decides (a typed error, a status, a fallback). Never
``Qbb``/``QbB``: with them qhull reports the equations of the *rescaled* points, whose offsets no
longer say which facets pass through the origin (seen with scipy 1.17); callers scale their
input themselves. ``None`` is scipy's default options (in 5D and up ``Qx``; ``Qt`` always).

The orders, and which callers take which:

* :data:`EXACT_FIRST` ``(None, "QJ")``, the exact hull, then joggled input: everything a verdict
  rests on (the fixed cone's facets through the origin at ``1e3 * strict``, the classic hull
  test's sign, the fixed cone's triangulation).
* :data:`JOGGLE_FIRST` ``("QJ", None)``: values and directions that tolerate a joggle (it moves
  them by ~1e-11 of the wrench scale) where the exact hull of these very degenerate points (each
  contact's edges in a plane) costs about twice as much: Ferrari-Canny epsilons, the ranking's
  and the synthesis's bound directions, a half-space cone's boundary cells. Measured on the demo
  plan: ranking 200 ms joggled first against 416 ms exact first.
* :data:`EXACT_ONLY` ``(None,)``: the 5D section of a pointed fixed cone, whose failure falls back
  to the cone from the hull of the origin and the wrenches (:data:`EXACT_FIRST`), not to a
  joggled section.

Tests patch :data:`ConvexHull` and :data:`Delaunay` here (the names this module calls).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Final, Generic, TypeVar

import numpy as np
import numpy.typing as npt
from scipy.spatial import ConvexHull, Delaunay, QhullError

try:  # the class ConvexHull wraps: the facets without their areas and the volume
    from scipy.spatial._qhull import _Qhull as _QHULL
except ImportError:  # pragma: no cover - scipy without the private class
    _QHULL = None

T = TypeVar("T")
Order = Sequence[str | None]

EXACT_FIRST: Final[tuple[str | None, ...]] = (None, "QJ")
JOGGLE_FIRST: Final[tuple[str | None, ...]] = ("QJ", None)
EXACT_ONLY: Final[tuple[str | None, ...]] = (None,)


@dataclass(frozen=True)
class QhullRun(Generic[T]):
    """What one wrapped qhull call gave.

    Attributes
    ----------
    result : the hull (or triangulation, or facets), or None when every attempt failed
    options : the option set of the attempt that succeeded (None: scipy's default)
    failures : ``(options label, first line of the error)`` of each failed attempt, in order
        (an attempt refused by ``accept`` has the message ``"refused"``)
    """

    result: T | None
    options: str | None
    failures: tuple[tuple[str, str], ...]


def first_line(exc: BaseException) -> str:
    """The first line of qhull's message (``QH6154 ...``), or the exception's type name."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def label(options: str | None, ndim: int) -> str:
    """The option set as qhull runs it: ``None`` is ``Qx`` in 5D and up, else ``default``."""
    if options is not None:
        return options
    return "Qx" if ndim >= 5 else "default"


def _run(
    build: Callable[[str | None], T],
    order: Order,
    ndim: int,
    accept: Callable[[T], bool] | None,
) -> QhullRun[T]:
    failures: list[tuple[str, str]] = []
    for options in order:
        try:
            result = build(options)
        except (QhullError, ValueError) as exc:
            failures.append((label(options, ndim), first_line(exc)))
            continue
        if accept is not None and not accept(result):
            failures.append((label(options, ndim), "refused"))
            continue
        return QhullRun(result, options, tuple(failures))
    return QhullRun(None, None, tuple(failures))


def convex_hull(
    points: npt.ArrayLike,
    order: Order = EXACT_FIRST,
    accept: Callable[[ConvexHull], bool] | None = None,
) -> QhullRun[ConvexHull]:
    """The convex hull of ``points`` ((N, d) float, d >= 2), by the rule of the module."""
    ndim = int(np.shape(points)[-1]) if np.ndim(points) else 0
    return _run(lambda o: ConvexHull(points, qhull_options=o), order, ndim, accept)


def delaunay(
    points: npt.ArrayLike,
    order: Order = EXACT_FIRST,
    accept: Callable[[Delaunay], bool] | None = None,
) -> QhullRun[Delaunay]:
    """The Delaunay triangulation of ``points`` ((N, d) float), by the rule of the module."""
    ndim = int(np.shape(points)[-1]) if np.ndim(points) else 0
    return _run(lambda o: Delaunay(points, qhull_options=o), order, ndim, accept)


Facets = tuple[npt.NDArray[np.float64], npt.NDArray[np.intp]]


def hull_facets(points: npt.NDArray[np.float64], order: Order = JOGGLE_FIRST) -> QhullRun[Facets]:
    """Facet equations ``(F, d + 1)`` and vertex indices ``(F, d)`` of the (triangulated) hull,
    by the rule of the module: the same qhull call as :class:`scipy.spatial.ConvexHull` with
    ``Qt``, made through the class it wraps so as to skip what an epsilon does not use (facet
    areas and the volume, computed for every facet: about a quarter of the time for 32 points in
    6D); ``ConvexHull`` itself where that class is not available. Here ``None`` passes no
    options at all (no ``Qx``), as the epsilons always have."""
    ndim = int(points.shape[1]) if points.ndim == 2 else 0
    return _run(lambda o: _facets(points, o), order, ndim, None)


def _facets(points: npt.NDArray[np.float64], options: str | None) -> Facets:
    if _QHULL is None:
        hull = ConvexHull(points, qhull_options=options)
        return hull.equations, hull.simplices
    pts = np.ascontiguousarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] < pts.shape[1] + 1:
        raise ValueError(f"a hull in {pts.shape[1]}D needs at least {pts.shape[1] + 1} points")
    qhull = _QHULL(b"i", pts, None if options is None else options.encode(), b"Qt")
    try:
        simplices, _neighbors, equations, _coplanar, _good = qhull.get_simplex_facet_array()
    finally:
        qhull.close()
    return equations, simplices
