"""One description of a plan request (:class:`PlanParams`) and of an evaluation
(:class:`EvaluationParams`; :func:`planner.run_evaluation`, the REST model's
``ForceClosureRequest.to_params`` / ``from_params``).

:func:`planner.run_plan` takes a :class:`PlanParams` (and :func:`planner.plan` its fields as
keyword arguments, built on it), the REST model
(``service/models.py``: ``PlanRequest.to_params`` / ``from_params``) and the CLI
(``service/cli.py``: ``params_from_args`` / ``args_from_params``) map to and from it, and the
worker job carries it; the defaults are written here only.
``tests/test_service/test_params.py`` fails when a field is added to one of them and not to
the others.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import MISSING, Field, asdict, dataclass, fields
from typing import Any, Literal

import numpy as np

from planner.closure.contact_model import ContactModel
from planner.forces.results import Load
from planner.geometry.collision import Box, FingerModel, Plane
from planner.geometry.contacts import Contact


class RequestParams:
    """What :class:`PlanParams`, :class:`EvaluationParams` and
    :class:`planner.synthesis.SynthesisParams` share (each a frozen dataclass with the four
    friction fields): their contact model, the keyword arguments of their function and a
    JSON-able description."""

    friction: float
    cone_edges: int
    friction_model: Literal["linearized", "coulomb"]
    torsional_friction: float

    @property
    def contact(self) -> ContactModel:
        """The contact model (unchecked; no frame: the mesh sets it)."""
        return ContactModel(
            self.friction, self.cone_edges, self.friction_model, self.torsional_friction
        )

    def options(self) -> dict[str, Any]:
        """The keyword arguments of the request's function (every field but ``contacts``)."""
        return {f.name: getattr(self, f.name) for f in _fields(self) if f.name != "contacts"}

    def describe(self) -> dict[str, Any]:
        """A JSON-able dict of every field (for equality in tests and logs)."""
        out = asdict(self)  # type: ignore[call-overload]
        for f in _fields(self):
            if f.name in _DESCRIBE:
                out[f.name] = _DESCRIBE[f.name](getattr(self, f.name))
        return out


def _fields(params: RequestParams) -> tuple[Field[Any], ...]:
    return fields(params)  # type: ignore[arg-type]


@dataclass(frozen=True, eq=False)
class PlanParams(RequestParams):
    """What to plan: the fixed contacts and every option of :func:`planner.plan` (see there for
    units and meaning; metres, object frame). Not here: how to run it (``threads``,
    ``progress``, ``tol``) and what to output (the faces' options). Values are checked by the
    plan itself, once."""

    contacts: tuple[Contact, ...]
    friction: float = 0.5
    cone_edges: int = 8
    method: Literal["exact", "sufficient"] = "exact"
    bases: int = 100
    selection: Literal["lp_margin", "random"] = "lp_margin"
    candidates: Literal["vertices", "surface"] = "vertices"
    samples: int = 2000
    seed: int = 0
    finger: FingerModel | None = None
    obstacles: tuple[Plane | Box, ...] = ()
    top_k: int = 20
    rank_by: Literal["epsilon", "margin", "payload"] = "epsilon"
    snap_tolerance: float | None = None
    friction_model: Literal["linearized", "coulomb"] = "coulomb"
    torsional_friction: float = 0.0
    load: Load | float | None = None
    max_force: float | tuple[float, ...] | None = None


@dataclass(frozen=True, eq=False)
class EvaluationParams(RequestParams):
    """What to evaluate: the whole grasp's contacts and every option of
    :func:`planner.evaluate_grasp` (see there; metres, object frame). Not here: ``tol``.
    Values are checked by the evaluation itself, once."""

    contacts: tuple[Contact, ...]
    friction: float = 0.5
    cone_edges: int = 8
    snap_tolerance: float | None = None
    friction_model: Literal["linearized", "coulomb"] = "coulomb"
    torsional_friction: float = 0.0
    load: Load | float | None = None
    max_force: float | tuple[float, ...] | None = None


DEFAULTS: dict[str, Any] = {f.name: f.default for f in fields(PlanParams) if f.name != "contacts"}
"""The defaults of :class:`PlanParams`, by field (``planner.PLAN_DEFAULTS``; the faces, CLI and
REST, read theirs from here)."""
FINGER_DEFAULTS: dict[str, Any] = {
    f.name: f.default for f in fields(FingerModel) if f.default is not MISSING
}
"""The finger model's defaults, by field: ``length``, ``clearance``, ``touch_tolerance``."""


EVALUATION_DEFAULTS: dict[str, Any] = {
    f.name: f.default for f in fields(EvaluationParams) if f.name != "contacts"
}
"""The defaults of :class:`EvaluationParams`, by field (``planner.EVALUATION_DEFAULTS``; the
REST request ``POST /v1/force-closure`` reads its own from here)."""


def describe_contact(c: Contact) -> dict[str, Any]:
    """A contact as a JSON-able dict (metres; the normal None when not given)."""
    return {
        "position": [float(x) for x in c.position],
        "normal": None if c.normal is None else [float(x) for x in c.normal],
    }


def describe_finger(f: FingerModel) -> dict[str, float]:
    """The finger model as a JSON-able dict (metres)."""
    return {
        "radius": float(f.radius),
        "length": float(f.length),
        "clearance": float(f.clearance),
        "touch_tolerance": float(f.touch_tolerance),
    }


def describe_obstacle(o: Plane | Box) -> dict[str, Any]:
    """An obstacle as a JSON-able dict (metres)."""
    if isinstance(o, Plane):
        return {"type": "plane", "point": o.point.tolist(), "normal": o.normal.tolist()}
    return {"type": "box", "center": o.center.tolist(), "extents": o.extents.tolist()}


def describe_load(load: Any) -> dict[str, Any] | None:
    """A load as a JSON-able dict (kg, m/s^2; a bare mass is ``Load(mass)``); None as None."""
    if load is None:
        return None
    if not isinstance(load, Load):
        load = Load(load)
    return {
        "mass_kg": load.mass_kg,
        "gravity": list(load.gravity),
        "acceleration": list(load.acceleration),
    }


def describe_max_force(value: Any) -> Any:
    """``max_force`` as JSON: None, a number or a list (newtons)."""
    if value is None or np.ndim(value) == 0:
        return value if value is None else float(value)
    return [float(v) for v in value]


#: how :meth:`RequestParams.describe` turns the fields that are objects into JSON
_DESCRIBE: dict[str, Callable[[Any], Any]] = {
    "contacts": lambda contacts: [describe_contact(c) for c in contacts],
    "finger": lambda finger: None if finger is None else describe_finger(finger),
    "obstacles": lambda obstacles: [describe_obstacle(o) for o in obstacles],
    "load": describe_load,
    "max_force": describe_max_force,
}
