"""What a planned, evaluated or synthesised grasp holds (docs/library/forces.md, "In a plan"):
its grip force for a load (:func:`planner.grip_force`) and its payload with fingers of a given
strength (:func:`planner.payload`), over the default 26 gravity directions, under the request's
contact model, about the mesh's centre of mass.

The options ``load`` (a :class:`planner.Load`, or a mass in kg) and ``max_force`` (newtons, a
number or one per contact) are checked here, once, for every face (plan, evaluate_grasp,
synthesize).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner._types import FloatArray, readonly
from planner.closure.contact_model import ContactModel
from planner.errors import InputError
from planner.forces import ForceStatus, Load, grip_force, payload
from planner.forces.arguments import checked_load, checked_max_force, default_directions
from planner.forces.results import DEFAULT_FORCE_OPTIONS
from planner.forces.simplex import (
    SimplexGrips,
    SimplexPayloads,
    simplex_grip_forces,
    simplex_payloads,
)
from planner.limits import MASS_KG
from planner.pipeline.ranking import epsilon_executor
from planner.validation import bounded_float

#: the rank_by values that need ``max_force``
PAYLOAD = "payload"
#: m/s^2, the gravity of the payloads a plan reports (planner.payload's default)
DEFAULT_GRAVITY = 9.81
#: grasps whose payload ``rank_by="payload"`` computes: the best ``max(4 top_k, 20)`` by epsilon
POOL_FACTOR, POOL_MIN = 4, 20


def payload_pool(k: int) -> int:
    """How many of the best grasps by epsilon ``rank_by="payload"`` ranks by payload."""
    return max(POOL_FACTOR * k, POOL_MIN)


def checked_load_option(value: Any) -> Load | None:
    """``load``: None, a mass in kg (``Load(mass)``) or a :class:`planner.Load`, checked
    (errors name ``load`` or ``load.mass_kg``, ``load.gravity``, ``load.acceleration``)."""
    if value is None:
        return None
    if isinstance(value, Load):
        checked_load(value)
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(
            "load", f"expected a planner.Load or a mass in kg; got {type(value).__name__}"
        )
    return Load(bounded_float(value, "load.mass_kg", MASS_KG))


def checked_max_force_option(value: Any, n: int) -> FloatArray | None:
    """``max_force``: None, or (n,) newtons from a number or one per contact."""
    return checked_max_force(value, n)


def checked_rank_by_payload(rank_by: str, max_force: Any) -> None:
    """``rank_by="payload"`` needs ``max_force`` (an error naming ``rank_by``)."""
    if rank_by == PAYLOAD and max_force is None:
        raise InputError(
            "rank_by", "rank_by='payload' needs max_force (the fingers' strength, newtons)"
        )


@dataclass(frozen=True)
class Holding:
    """What one grasp holds.

    Attributes
    ----------
    grip_force : float or None, newtons
        The smallest normal-force limit (the same at every finger) that holds the load whichever
        of the 26 directions gravity points in; ``inf`` when no force does (some direction
        cannot be held), ``nan`` when the program failed; None without a load.
    payload : float or None, kilograms
        The heaviest mass held with every normal force within ``max_force``, gravity in any of
        the 26 directions (0.0 when some direction cannot be held); ``nan`` when the program
        failed; None without ``max_force``.
    payload_direction : (3,) float or None
        The worst gravity direction (unit); None with ``payload`` None or ``nan``.
    """

    grip_force: float | None = None
    payload: float | None = None
    payload_direction: FloatArray | None = None


def holding(
    points: FloatArray,
    normals: FloatArray,
    contact: ContactModel,
    center: FloatArray,
    load: Load | None,
    max_force: FloatArray | None,
) -> Holding:
    """The grip force (with ``load``) and the payload (with ``max_force`` (n,) N) of the grasp
    of contacts ``points`` (n, 3) metres with outward unit ``normals``, under ``contact``'s
    friction model, friction, cone edges and torsional friction, the load at ``center``."""
    physics: dict[str, Any] = {
        "friction": contact.friction,
        "friction_model": contact.friction_model,
        "cone_edges": contact.cone_edges,
        "torsional_friction": contact.torsional_friction,
        "center": center,
    }
    grip: float | None = None
    mass: float | None = None
    worst: FloatArray | None = None
    if load is not None:
        g = grip_force(points, normals, load=load, **physics)
        if g.feasible and g.force is not None:
            grip = float(g.force)
        else:
            grip = math.inf if g.status is ForceStatus.INFEASIBLE else math.nan
    if max_force is not None:
        p = payload(points, normals, max_force=max_force, **physics)
        if p.status is ForceStatus.OPTIMAL:
            mass, worst = float(p.mass_kg), readonly(np.array(p.worst_direction))
        else:
            mass = math.nan
    return Holding(grip, mass, worst)


_DIRECTIONS = readonly(default_directions())
_UNIT_DIRECTIONS = tuple(readonly(d) for d in _DIRECTIONS)


def holdings(
    points: FloatArray,
    normals: FloatArray,
    contact: ContactModel,
    center: FloatArray,
    load: Load | None,
    max_force: FloatArray | None,
    threads: int = 1,
) -> list[Holding]:
    """:func:`holding` of ``g`` grasps (contacts ``points`` (g, n, 3) metres, outward unit
    ``normals`` (g, n, 3)): the grip forces and the payloads of all of them in one compiled
    pass each (:mod:`planner.forces.simplex`, re-checked; the kernel shares the grasps among
    ``threads`` threads; of the payload's directions only those that can be a grasp's least,
    ``least_only``); a grasp it does not answer one at a time by
    :func:`planner.grip_force` / :func:`planner.payload`."""
    g = len(points)
    executor = epsilon_executor(threads) if threads > 1 else None
    opts = DEFAULT_FORCE_OPTIONS
    grips: SimplexGrips | None = None
    if load is not None and g:
        kg, g_vec, acc = checked_load(load)
        loads = kg * (float(np.linalg.norm(g_vec)) * _DIRECTIONS - acc)
        grips = simplex_grip_forces(
            points,
            normals,
            contact,
            center,
            loads,
            opts.tolerance,
            opts.max_iter,
            executor,
            threads,
        )
    fast: SimplexPayloads | None = None
    if max_force is not None and g:
        fast = simplex_payloads(
            points,
            normals,
            contact,
            center,
            max_force,
            _DIRECTIONS,
            DEFAULT_GRAVITY,
            opts.tolerance,
            opts.max_iter,
            executor,
            threads,
            least_only=True,
        )
    grip_ok = [False] * g if grips is None else grips.ok.tolist()  # (lists: cheap to index)
    mass_ok = [False] * g if fast is None else fast.ok.tolist()
    needed = [] if grips is None else grips.needed.max(axis=1).tolist()  # (inf: not held)
    # (the directions not solved hold more than the least: left out, the same least and worst)
    masses = None if fast is None else np.where(fast.solved, fast.masses, np.inf)
    worst = [] if masses is None else np.argmin(masses, axis=1).tolist()
    least = [] if masses is None else np.maximum(masses.min(axis=1), 0.0).tolist()
    out = []
    for j in range(g):
        grip: float | None = None
        mass: float | None = None
        direction: FloatArray | None = None
        if (load is not None and not grip_ok[j]) or (max_force is not None and not mass_ok[j]):
            slow = holding(
                points[j],
                normals[j],
                contact,
                center,
                None if grip_ok[j] else load,
                None if mass_ok[j] else max_force,
            )
            grip, mass, direction = slow.grip_force, slow.payload, slow.payload_direction
        if grip_ok[j]:
            grip = needed[j]
        if mass_ok[j]:
            mass, direction = least[j], _UNIT_DIRECTIONS[worst[j]]
        out.append(Holding(grip, mass, direction))
    return out


def holding_warnings(what: str, ranks: Sequence[int], held: Sequence[Any]) -> list[str]:
    """Warnings for the grasps (``ranks``; ``held``: anything with ``grip_force`` and
    ``payload``, a :class:`Holding` or a grasp) whose grip force or payload is not a number."""
    out = []
    unheld = [r for r, h in zip(ranks, held, strict=True) if h.grip_force == math.inf]
    failed = [
        r
        for r, h in zip(ranks, held, strict=True)
        if (h.grip_force is not None and math.isnan(h.grip_force))
        or (h.payload is not None and math.isnan(h.payload))
    ]
    if unheld:
        out.append(
            f"no finger force holds the load in every gravity direction for {what} "
            f"{_ranks(unheld)}: their grip_force is null"
        )
    if failed:
        out.append(
            f"the force program failed for {what} {_ranks(failed)}: their grip_force or "
            "payload is null"
        )
    return out


def _ranks(ranks: Sequence[int]) -> str:
    return "rank " + ", ".join(str(r) for r in ranks)


def finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def holding_doc(doc: dict[str, Any], grip: float | None, mass: float | None, d: Any) -> None:
    """Add ``grip_force`` / ``payload`` and ``payload_direction`` to a grasp's document, each
    only when it was asked for (other documents stay as they were)."""
    if grip is not None:
        doc["grip_force"] = finite_or_none(grip)
    if mass is not None:
        doc["payload"] = finite_or_none(mass)
        doc["payload_direction"] = None if d is None else [float(x) for x in d]


def holding_of_doc(doc: Any) -> Holding:
    """The :class:`Holding` of a grasp's document (a null ``grip_force`` is ``inf``, a null
    ``payload`` ``nan``: JSON has neither, and a warning of the document says which)."""
    grip = mass = direction = None
    if "grip_force" in doc:
        grip = math.inf if doc["grip_force"] is None else float(doc["grip_force"])
    if "payload" in doc:
        mass = math.nan if doc["payload"] is None else float(doc["payload"])
        d = doc.get("payload_direction")
        direction = None if d is None else readonly(np.reshape(np.asarray(d, float), 3))
    return Holding(grip, mass, direction)
