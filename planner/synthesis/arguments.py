"""The one check of :func:`planner.synthesize`'s arguments, into :class:`Args`."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, cast

import numpy as np

from planner._types import FloatArray
from planner.closure.contact_model import ContactModel
from planner.errors import InputError
from planner.forces.results import Load
from planner.geometry.collision import Box, FingerModel, Plane, checked_obstacles
from planner.limits import (
    SAMPLES,
    SYNTH_ATTEMPTS,
    SYNTH_COUNT,
    SYNTH_FINGERS,
    SYNTH_TIME_BUDGET_S,
    THREADS,
)
from planner.pipeline.holding import (
    checked_load_option,
    checked_max_force_option,
    checked_rank_by_payload,
)
from planner.synthesis.params import SynthesisParams
from planner.validation import (
    checked_contact_model,
    choice,
    int_at_least,
    positive_float,
)

Strategy = Literal["guided", "random"]

#: fingers accepted (with hard fingers and friction, 3 can be force closure; 2 never are)
MIN_FINGERS, MAX_FINGERS = int(SYNTH_FINGERS.lo), int(SYNTH_FINGERS.hi)
MAX_COUNT = int(SYNTH_COUNT.hi)
#: friction models :func:`synthesize` accepts today (not yet the Coulomb cone)
FRICTION_MODELS = ("linearized",)
#: default ``min_separation`` as a fraction of the bounding-box diagonal
SEPARATION_FRACTION = 0.05
#: default attempts per requested grasp
ATTEMPTS_PER_GRASP = 2


def checked_contact(contact: Any) -> ContactModel:
    """The contact model of a synthesis, checked (:func:`planner.validation.checked_contact_model`):
    the linearised cone, hard or soft fingers (``torsional_friction``, linearised as in
    :func:`planner.closure.wrenches.primitive_wrenches`). The Coulomb cone is refused here: the
    search's bounds and epsilons are those of the linearised wrenches."""
    why = (
        " (the search ranks by the linearised wrenches' epsilon: 'coulomb' is for nth_finger, "
        "plan and evaluate_grasp)"
    )
    return checked_contact_model(contact, FRICTION_MODELS, why)


@dataclass(frozen=True)
class Args:
    """The checked scalar arguments of :func:`synthesize` (see there)."""

    fingers: int
    count: int
    contact: ContactModel  # no frame: the mesh sets it
    source: str
    samples: int
    strategy: Strategy
    attempts: int
    keep_going: bool  # attempts not given: go on while fewer than count are held
    seed: int
    budget: float
    threads: int
    finger: FingerModel | None
    obstacles: tuple[Plane | Box, ...]
    clock: Callable[[], float]
    rank_by: str = "epsilon"
    load: Load | None = None
    max_force: FloatArray | None = None  # (fingers,) newtons


def checked_args(params: SynthesisParams, *, threads: Any, clock: Any) -> Args:
    """The one validation of :func:`synthesize`'s arguments (the mesh and ``min_separation``
    aside), in the order the fields are named in errors."""
    if not isinstance(params, SynthesisParams):
        raise InputError(
            "params", f"expected a planner.SynthesisParams; got {type(params).__name__}"
        )
    p = params
    fingers, count, attempts, obstacles = p.fingers, p.count, p.attempts, p.obstacles
    if isinstance(fingers, (int, np.integer)) and not isinstance(fingers, bool) and fingers == 2:
        raise InputError(
            "fingers",
            f"expected {MIN_FINGERS} to {MAX_FINGERS}; got 2 (two hard fingers are never force "
            "closure: nothing they push makes a torque about the line through them)",
        )
    n = int_at_least(fingers, "fingers", MIN_FINGERS, MAX_FINGERS)
    k = int_at_least(count, "count", int(SYNTH_COUNT.lo), MAX_COUNT)
    model = checked_contact(p.contact)
    source = choice(p.candidates, "candidates", ("vertices", "surface"))
    n_samples = int_at_least(p.samples, "samples", int(SAMPLES.lo), int(SAMPLES.hi))
    strategy = cast(Strategy, choice(p.strategy, "strategy", ("guided", "random")))
    n_attempts = (
        ATTEMPTS_PER_GRASP * k
        if attempts is None
        else int_at_least(attempts, "attempts", int(SYNTH_ATTEMPTS.lo), int(SYNTH_ATTEMPTS.hi))
    )
    seed = int_at_least(p.seed, "seed", 0)
    budget = positive_float(p.time_budget_s, "time_budget_s", maximum=float(SYNTH_TIME_BUDGET_S.hi))
    n_threads = int_at_least(threads, "threads", int(THREADS.lo), int(THREADS.hi))
    finger = p.finger
    if finger is not None and not isinstance(finger, FingerModel):
        raise InputError("finger", f"expected a FingerModel or None; got {type(finger).__name__}")
    obs = checked_obstacles(obstacles)
    if not callable(clock):
        raise InputError("clock", f"expected a callable returning seconds; got {clock!r}")
    rank_by = choice(p.rank_by, "rank_by", ("epsilon", "payload"))
    checked_rank_by_payload(rank_by, p.max_force)
    load = checked_load_option(p.load)
    max_force = checked_max_force_option(p.max_force, n)
    return Args(
        n, k, model, source, n_samples, strategy, n_attempts, attempts is None, seed,
        budget, n_threads, finger, obs, clock, rank_by, load, max_force,
    )  # fmt: skip


def separation(min_separation: Any, diag: float) -> float:
    """``min_separation`` checked, metres; None: :data:`SEPARATION_FRACTION` of ``diag``."""
    if min_separation is None:
        return SEPARATION_FRACTION * diag
    try:
        sep = float(min_separation)
    except (TypeError, ValueError):
        raise InputError(
            "min_separation", f"expected a number >= 0 (metres); got {min_separation!r}"
        ) from None
    if not (math.isfinite(sep) and sep >= 0.0):
        raise InputError(
            "min_separation", f"expected a finite number >= 0 (metres); got {min_separation!r}"
        )
    return sep
