"""One description of a synthesis request: :class:`SynthesisParams`.

:func:`planner.synthesis.run_synthesis` takes it (and :func:`planner.synthesize` its fields as
keyword arguments, built on it); the REST model (``service/models.py``:
``GraspsRequest.to_params`` / ``from_params``) and the CLI (``service/cli.py``:
``synthesis_params_from_args``) map to it; the defaults are written here only.
``tests/test_service/test_params.py`` fails when a field is added to one of them and not to
the others.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Literal

from planner.forces.results import Load
from planner.geometry.collision import Box, FingerModel, Plane
from planner.pipeline.params import RequestParams


@dataclass(frozen=True, eq=False)
class SynthesisParams(RequestParams):
    """What to synthesise: every option of :func:`planner.synthesize` (see there for units and
    meaning; metres, seconds, object frame). Not here: how to run it (``threads``,
    ``progress``, ``tol``, ``clock``, ``tuning``). Values are checked by the synthesis itself,
    once."""

    fingers: int = 4
    count: int = 10
    friction: float = 0.5
    cone_edges: int = 8
    friction_model: Literal["linearized", "coulomb"] = "linearized"  # only linearized is accepted
    torsional_friction: float = 0.0
    finger: FingerModel | None = None
    obstacles: tuple[Plane | Box, ...] = ()
    candidates: Literal["vertices", "surface"] = "vertices"
    samples: int = 2000
    min_separation: float | None = None
    strategy: Literal["guided", "random"] = "guided"
    attempts: int | None = None
    seed: int = 0
    time_budget_s: float = 10.0
    rank_by: Literal["epsilon", "payload"] = "epsilon"
    load: Load | float | None = None
    max_force: float | tuple[float, ...] | None = None


SYNTHESIS_DEFAULTS: dict[str, Any] = {f.name: f.default for f in fields(SynthesisParams)}
"""The defaults of :class:`SynthesisParams`, by field (the faces read theirs from here)."""
