"""The one check of the contact-force functions' arguments (:mod:`planner.validation`'s
helpers; each :class:`planner.errors.InputError` names its field)."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from planner._types import FloatArray, IntArray
from planner.closure.contact_model import ContactModel
from planner.errors import InputError
from planner.forces.results import DEFAULT_FORCE_OPTIONS, ForceOptions, Load, Objective
from planner.limits import (
    CONE_EDGES,
    EFFORT,
    FORCE_CONTACTS,
    FORCE_DIRECTIONS,
    FORCE_FRICTION,
    FORCE_JOINTS,
    FORCE_MAX_ITER,
    FORCE_TOLERANCE,
    FRICTION_MODELS,
    MASS_KG,
    MAX_FORCE,
)
from planner.validation import (
    MAX_COORDINATE,
    as_rows,
    as_vector,
    bounded_float,
    bounded_int,
    checked_torsional_friction,
    choice,
    nonnegative_float,
    unit_normals,
)

OBJECTIVES = ("max_normal", "sum", "norm2")
BACKENDS = ("clarabel", "cvxpy")
#: largest |gravity| or |acceleration| accepted, m/s^2 (a thousand g is already a crash)
MAX_ACCELERATION = 1e4


@dataclass(frozen=True)
class Torques:
    """Checked contact Jacobians and effort limits: ``tau = sum_i J_i^T f_i``."""

    jacobians: FloatArray  # (n, 3, dof) metres (per radian, or per metre)
    effort: FloatArray  # (dof,) N m or N; inf for a joint without a limit

    @property
    def limited(self) -> IntArray:
        """The joints with a finite effort limit."""
        return np.flatnonzero(np.isfinite(self.effort))

    def of(self, forces: FloatArray) -> FloatArray:
        """(..., dof) the joint torques of forces (..., n, 3) N on the object."""
        return np.asarray(np.einsum("...ic,icj->...j", forces, self.jacobians))

    @property
    def lever(self) -> float:
        """Metres: the longest Jacobian column (the torque a 1 N force can make)."""
        return max(float(np.linalg.norm(self.jacobians, axis=1).max(initial=0.0)), 1e-300)


@dataclass(frozen=True)
class Contacts:
    """Checked contacts and their physics: ``model`` carries the centre and torque scale."""

    points: FloatArray  # (n, 3) metres
    normals: FloatArray  # (n, 3) unit, outward
    model: ContactModel
    max_force: FloatArray | None  # (n,) newtons
    options: ForceOptions
    torques: Torques | None = None

    @property
    def center(self) -> FloatArray:
        return self.model.frame[0]

    @property
    def torque_scale(self) -> float:
        return self.model.frame[1]

    @property
    def joints_limited(self) -> bool:
        """Some joint's torque is bounded (the programs carry torque rows)."""
        return self.torques is not None and bool(len(self.torques.limited))


def checked_contacts(
    points: Any,
    normals: Any,
    *,
    friction: Any,
    friction_model: Any,
    cone_edges: Any,
    torsional_friction: Any,
    center: Any,
    max_force: Any,
    options: Any,
    jacobians: Any = None,
    effort: Any = None,
) -> Contacts:
    """Every argument but the load, checked in signature order."""
    pts = as_rows(points, "points", min_rows=1, max_abs=MAX_COORDINATE)
    if len(pts) > FORCE_CONTACTS.hi:
        raise InputError("points", f"expected at most {FORCE_CONTACTS.hi:g} contacts")
    nrm = unit_normals(normals, "normals", len(pts))
    mu = nonnegative_float(friction, "friction", FORCE_FRICTION)
    law = choice(friction_model, "friction_model", FRICTION_MODELS)
    m = bounded_int(cone_edges, "cone_edges", CONE_EDGES)
    gamma = checked_torsional_friction(torsional_friction)
    if center is None:
        c = pts.mean(axis=0)
    else:
        c = as_vector(center, "center", max_abs=MAX_COORDINATE)
    rho = max(float(np.max(np.linalg.norm(pts - c, axis=1))), 1e-9)
    model = ContactModel(mu, m, law, gamma).framed(c, rho)  # type: ignore[arg-type]
    return Contacts(
        pts,
        nrm,
        model,
        checked_max_force(max_force, len(pts)),
        checked_options(options),
        checked_torques(jacobians, effort, len(pts)),
    )


def checked_torques(jacobians: Any, effort: Any, n: int) -> Torques | None:
    """None without ``jacobians``; else the (n, 3, dof) Jacobians and the (dof,) efforts, each
    a number in :data:`planner.limits.EFFORT` or None (or inf) for a joint without a limit
    (``effort=None``: no joint limited)."""
    if jacobians is None:
        if effort is not None:
            raise InputError("effort", "expected jacobians with it (the torques are J^T f)")
        return None
    try:
        jac = np.asarray(jacobians, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError("jacobians", f"expected ({n}, 3, dof) numbers; {exc}") from exc
    if jac.ndim != 3 or jac.shape[:2] != (n, 3) or jac.shape[2] < FORCE_JOINTS.lo:
        raise InputError(
            "jacobians", f"expected shape ({n}, 3, dof), one per contact; got {jac.shape}"
        )
    if jac.shape[2] > FORCE_JOINTS.hi:
        raise InputError("jacobians", f"expected at most {FORCE_JOINTS.hi:g} joints")
    if not (np.isfinite(jac).all() and float(np.abs(jac).max()) <= MAX_COORDINATE):
        raise InputError("jacobians", f"expected finite values, |values| <= {MAX_COORDINATE:g}")
    dof = jac.shape[2]
    if effort is None:
        return Torques(jac, np.full(dof, np.inf))
    values = list(effort) if np.ndim(effort) == 1 else None
    if values is None or len(values) != dof:
        got = np.shape(effort) if values is None else (len(values),)
        raise InputError("effort", f"expected ({dof},) values, one per joint; got shape {got}")
    out = np.full(dof, np.inf)
    for j, v in enumerate(values):
        if v is None or (isinstance(v, float | int | np.number) and v == math.inf):
            continue
        try:
            out[j] = nonnegative_float(v, f"effort[{j}]", EFFORT)
        except InputError as exc:
            raise InputError(
                f"effort[{j}]",
                f"expected a number in [0, {EFFORT.hi:g}] (N m or N), or None for a joint "
                f"without a limit; got {v!r}",
            ) from exc
    return Torques(jac, out)


def checked_max_force(value: Any, n: int, required: bool = False) -> FloatArray | None:
    """None, a number or (n,) numbers, each in :data:`planner.limits.MAX_FORCE` (newtons)."""
    if value is None:
        if required:
            raise InputError("max_force", "expected a number > 0 or one per contact; got None")
        return None
    if np.ndim(value) == 0:
        return np.full(n, bounded_float(value, "max_force", MAX_FORCE))
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError("max_force", f"expected a number or {n} numbers; {exc}") from exc
    if arr.shape != (n,):
        raise InputError("max_force", f"expected a number or shape ({n},); got {arr.shape}")
    return np.array(
        [bounded_float(v, f"max_force[{i}]", MAX_FORCE) for i, v in enumerate(arr.tolist())]
    )


def checked_options(value: Any) -> ForceOptions:
    if value is None:
        return DEFAULT_FORCE_OPTIONS
    if not isinstance(value, ForceOptions):
        raise InputError("options", f"expected a planner.ForceOptions; got {type(value).__name__}")
    choice(value.backend, "options.backend", BACKENDS)
    bounded_int(value.max_iter, "options.max_iter", FORCE_MAX_ITER)
    bounded_float(value.tolerance, "options.tolerance", FORCE_TOLERANCE)
    return value


def checked_objective(value: Any) -> Objective:
    return choice(value, "objective", OBJECTIVES)  # type: ignore[return-value]


def checked_load(load: Any, field: str = "load") -> tuple[float, FloatArray, FloatArray]:
    """A :class:`Load`'s mass (kg), gravity and acceleration (3,) m/s^2."""
    if not isinstance(load, Load):
        raise InputError(field, f"expected a planner.Load; got {type(load).__name__}")
    mass = bounded_float(load.mass_kg, f"{field}.mass_kg", MASS_KG)
    g = as_vector(load.gravity, f"{field}.gravity", max_abs=MAX_ACCELERATION)
    a = as_vector(load.acceleration, f"{field}.acceleration", max_abs=MAX_ACCELERATION)
    return mass, g, a


def external_wrench(wrench: Any, load: Any) -> FloatArray:
    """(6,) float, N and N m: the wrench on the object about the centre, from exactly one of
    ``wrench`` (6,) and ``load``."""
    if (wrench is None) == (load is None):
        got = "both" if wrench is not None else "neither"
        raise InputError("wrench", f"expected exactly one of wrench and load; got {got}")
    if wrench is not None:
        return as_vector(wrench, "wrench", width=6, max_abs=1e12)
    mass, g, a = checked_load(load)
    return np.concatenate([mass * (g - a), np.zeros(3)])


def default_directions() -> FloatArray:
    """(26, 3) float: the unit vectors to the cube's 6 faces, 12 edges and 8 corners, in
    ``itertools.product((-1, 0, 1), repeat=3)`` order (the zero vector left out)."""
    dirs = np.array([d for d in itertools.product((-1.0, 0.0, 1.0), repeat=3) if any(d)])
    return np.asarray(dirs / np.linalg.norm(dirs, axis=1, keepdims=True))


def checked_directions(value: Any) -> FloatArray:
    """(k, 3) unit directions (None: :func:`default_directions`)."""
    if value is None:
        return default_directions()
    arr = as_rows(value, "directions", min_rows=1)
    if len(arr) > FORCE_DIRECTIONS.hi:
        raise InputError(
            "directions", f"expected at most {FORCE_DIRECTIONS.hi:g} rows; got {len(arr)}"
        )
    return unit_normals(arr, "directions", len(arr))


def checked_gravity(value: Any) -> float:
    """|g|, m/s^2."""
    out = bounded_float(value, "gravity", MASS_KG)
    if out > MAX_ACCELERATION or not math.isfinite(out):
        raise InputError(
            "gravity", f"expected a number in (0, {MAX_ACCELERATION:g}]; got {value!r}"
        )
    return out


def reference_backend() -> ModuleType:
    """:mod:`planner.forces.reference`, imported when first asked for: cvxpy is loaded only for
    ``ForceOptions(backend="cvxpy")`` (the service's container carries no cvxpy); without it an
    :class:`InputError` on ``options.backend``."""
    try:
        from planner.forces import reference
    except ImportError as exc:
        raise InputError(
            "options.backend",
            f"the cvxpy reference needs cvxpy (pip install cvxpy): {exc}; "
            "backend='clarabel' needs nothing more",
        ) from None
    return reference
