"""Validation of public arguments, in one place. Every function raises
:class:`planner.errors.InputError` naming the field, what was expected and what was received."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from planner._rows import row_norms
from planner._types import FloatArray
from planner.closure import _frame_kernels
from planner.closure.contact_model import ContactModel
from planner.errors import InputError
from planner.limits import (
    CONE_EDGES,
    COORDINATE_MAX,
    FRICTION,
    FRICTION_MODELS,
    TORQUE_SCALE,
    TORSIONAL_FRICTION,
    TORSIONAL_FRICTION_MIN,
    Bound,
)

#: largest coordinate accepted, metres (:data:`planner.limits.COORDINATE_MAX`)
MAX_COORDINATE = COORDINATE_MAX
#: smallest torque scale accepted, metres (:data:`planner.limits.TORQUE_SCALE`)
MIN_TORQUE_SCALE = TORQUE_SCALE.lo


def as_rows(
    value: Any, field: str, width: int = 3, min_rows: int = 0, max_abs: float | None = None
) -> FloatArray:
    """Convert ``value`` to a finite float array of shape ``(n, width)`` with ``n >= min_rows``
    (and every ``|value| <= max_abs`` when given).

    A single row of shape ``(width,)`` is accepted as ``(1, width)``.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(
            field, f"expected an array of numbers with shape (n, {width}); {exc}"
        ) from exc
    if arr.ndim == 1 and arr.shape[0] == width:
        arr = arr.reshape(1, width)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise InputError(field, f"expected shape (n, {width}); got {arr.shape}")
    if arr.shape[0] < min_rows:
        raise InputError(
            field, f"expected shape (n, {width}) with n >= {min_rows}; got {arr.shape}"
        )
    if max_abs is not None and arr.size and float(np.abs(arr).max()) <= max_abs:
        return arr  # every value finite and in bounds (a nan or inf fails the comparison)
    if not np.all(np.isfinite(arr)):
        bad = int(np.argwhere(~np.isfinite(arr))[0, 0])
        raise InputError(field, f"expected finite values; row {bad} is {arr[bad].tolist()}")
    if max_abs is not None and arr.size and float(np.abs(arr).max()) > max_abs:
        bad = int(np.argwhere(np.abs(arr) > max_abs)[0, 0])
        raise InputError(
            field, f"expected |values| <= {max_abs:g}; row {bad} is {arr[bad].tolist()}"
        )
    return arr


def as_vector(value: Any, field: str, width: int = 3, max_abs: float | None = None) -> FloatArray:
    """Convert ``value`` to a finite float vector of shape ``(width,)`` (``|x| <= max_abs``)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(field, f"expected {width} numbers; {exc}") from exc
    if arr.shape != (width,):
        raise InputError(field, f"expected shape ({width},); got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(field, f"expected finite values; got {arr.tolist()}")
    if max_abs is not None and float(np.abs(arr).max()) > max_abs:
        raise InputError(field, f"expected |values| <= {max_abs:g}; got {arr.tolist()}")
    return arr


def unit_normals(value: Any, field: str, n_rows: int) -> FloatArray:
    """Normals of shape ``(n_rows, 3)``, normalised to unit length; zero rows are an error."""
    arr = as_rows(value, field)
    if arr.shape[0] != n_rows:
        raise InputError(field, f"expected {n_rows} rows to match the points; got {arr.shape[0]}")
    if arr.shape[0] and _frame_kernels.ready():
        fast = _frame_kernels.unit_rows(arr)  # the same bits in one compiled pass
        if fast is not None:
            return fast
    unit, length, scale = _scaled_rows(arr)
    norms = length * scale
    if arr.shape[0] and not np.all(norms > 1e-12):
        bad = int(np.argmin(norms))
        raise InputError(field, f"expected non-zero normals; row {bad} has length {norms[bad]:.3g}")
    unit /= length[:, None]
    out: FloatArray = unit
    return out


def normalised_rows(arr: FloatArray) -> FloatArray:
    """Trusted: (n, 3) finite rows, none zero (as :func:`unit_normals` checks them); each row
    divided by its length, with the same arithmetic (so the same bits) as :func:`unit_normals`."""
    if arr.shape[0] and _frame_kernels.ready():
        fast = _frame_kernels.unit_rows(arr)
        if fast is not None:
            return fast
    unit, length, _ = _scaled_rows(arr)
    unit /= length[:, None]
    return unit


def _scaled_rows(arr: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(n, 3) rows divided by their largest |entry| (zero rows kept), their lengths after that,
    and those largest entries: the norm of (1e300, 1e300, 0) would overflow unscaled."""
    mag = np.abs(arr)
    # the row maxima and lengths by columns: the same values (and bits) as ``max(axis=1)`` and
    # ``numpy.linalg.norm(axis=1)``, without numpy's slow reductions over a length-3 axis
    scale = np.maximum(np.maximum(mag[:, 0], mag[:, 1]), mag[:, 2])
    safe = np.where(scale > 0, scale, 1.0)
    unit: FloatArray = arr / safe[:, None]
    length = row_norms(unit)
    return unit, length, scale


def positive_float(
    value: Any, field: str, minimum: float = 0.0, maximum: float = math.inf
) -> float:
    """A finite float ``> 0`` (and in ``[minimum, maximum]`` when given)."""
    try:
        out = float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(field, f"expected a number > 0; got {value!r}") from exc
    if not math.isfinite(out) or out <= 0.0:
        raise InputError(field, f"expected a finite number > 0; got {value!r}")
    if out < minimum or out > maximum:
        raise InputError(field, f"expected a number in [{minimum:g}, {maximum:g}]; got {value!r}")
    return out


def bounded_int(value: Any, field: str, bound: Bound) -> int:
    """An integer within ``bound`` (:mod:`planner.limits`; closed at both ends)."""
    hi = None if math.isinf(bound.hi) else int(bound.hi)
    return int_at_least(value, field, int(bound.lo), hi)


def bounded_float(value: Any, field: str, bound: Bound) -> float:
    """A finite float ``> 0`` within ``bound`` (:mod:`planner.limits`; ``bound.lo >= 0``)."""
    return positive_float(value, field, bound.lo, bound.hi)


def nonnegative_float(value: Any, field: str, bound: Bound, min_positive: float = 0.0) -> float:
    """A finite float ``>= 0`` within ``bound`` (``bound.lo == 0``, closed): 0, or at least
    ``min_positive``."""
    if isinstance(value, bool):
        raise InputError(field, f"expected a number >= 0; got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(field, f"expected a number >= 0; got {value!r}") from exc
    if not math.isfinite(out) or out < 0.0 or out > bound.hi:
        raise InputError(field, f"expected a number in [0, {bound.hi:g}]; got {value!r}")
    if 0.0 < out < min_positive:
        raise InputError(field, f"expected 0 or a number >= {min_positive:g}; got {value!r}")
    return out


def int_at_least(value: Any, field: str, minimum: int, maximum: int | None = None) -> int:
    """An integer in ``[minimum, maximum]`` (bools are refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputError(field, f"expected an integer >= {minimum}; got {value!r}")
    out = int(value)
    if out < minimum or (maximum is not None and out > maximum):
        upper = f" and <= {maximum}" if maximum is not None else ""
        raise InputError(field, f"expected an integer >= {minimum}{upper}; got {out}")
    return out


def choice(value: Any, field: str, options: tuple[str, ...]) -> str:
    """One of a fixed set of strings."""
    if value not in options:
        raise InputError(field, f"expected one of {list(options)}; got {value!r}")
    return str(value)


def checked_torsional_friction(value: Any, field: str = "torsional_friction") -> float:
    """gamma, metres: 0 (hard fingers) or in ``[TORSIONAL_FRICTION_MIN, TORSIONAL_FRICTION.hi]``
    (:mod:`planner.limits`)."""
    return nonnegative_float(value, field, TORSIONAL_FRICTION, TORSIONAL_FRICTION_MIN)


def checked_frame(center: Any, torque_scale: Any) -> tuple[FloatArray, float]:
    """The torque frame: ``center`` (3,) metres and ``torque_scale`` metres, checked in that
    order (each :class:`InputError` names its argument)."""
    c = as_vector(center, "center", max_abs=MAX_COORDINATE)
    return c, bounded_float(torque_scale, "torque_scale", TORQUE_SCALE)


def checked_physics(
    friction: Any, cone_edges: Any, center: Any, torque_scale: Any, torsional_friction: Any
) -> ContactModel:
    """friction, cone_edges, center, torque_scale and torsional_friction checked in that order
    (:mod:`planner.limits`; each :class:`InputError` names its argument): a linearised
    :class:`ContactModel` in its frame."""
    mu = bounded_float(friction, "friction", FRICTION)
    m = bounded_int(cone_edges, "cone_edges", CONE_EDGES)
    c, rho = checked_frame(center, torque_scale)
    gamma = checked_torsional_friction(torsional_friction)
    return ContactModel(mu, m, "linearized", gamma, c, rho)


def checked_contact_model(
    model: Any, friction_models: tuple[str, ...] = FRICTION_MODELS, why: str = ""
) -> ContactModel:
    """``model`` checked: a :class:`ContactModel` whose friction, cone edges, friction model
    (one of ``friction_models``; ``why`` is added to the error when it is not) and torsional
    friction are in :mod:`planner.limits`, in that order (each :class:`InputError` names its
    field); its frame, when set, checked too (``center``, ``torque_scale``). The check of the
    public boundaries, once."""
    if not isinstance(model, ContactModel):
        raise InputError("contact", f"expected a planner.ContactModel; got {type(model).__name__}")
    mu = bounded_float(model.friction, "friction", FRICTION)
    m = bounded_int(model.cone_edges, "cone_edges", CONE_EDGES)
    if model.friction_model not in friction_models:
        raise InputError(
            "friction_model",
            f"expected one of {list(friction_models)}{why}; got {model.friction_model!r}",
        )
    law = str(model.friction_model)
    gamma = checked_torsional_friction(model.torsional_friction)
    out = ContactModel(mu, m, law, gamma)  # type: ignore[arg-type]
    if model.center is None and model.torque_scale is None:
        return out
    return out.framed(*checked_frame(model.center, model.torque_scale))
