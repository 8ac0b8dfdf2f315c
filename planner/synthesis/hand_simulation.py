"""``synthesize(mesh, hand=..., simulate=True)``: each returned grasp simulated in MuJoCo
(:func:`planner.simulate_grasp`, the optional ``sim`` extra) and its verdict attached as a
:class:`GraspSimulation` (``simulate="filter"``: only those that hold are returned,
:mod:`planner.synthesis.hand_entry`).

The object's convex pieces (:func:`planner.hands.sim_scene.convex_pieces`; CoACD takes seconds
on a nonconvex object) are made once per call, and kept for the process in a small cache keyed
by the mesh's vertices and faces and the decomposition (:func:`object_pieces`): the same object
synthesised twice is decomposed once. The cache only memoises a deterministic function of its
key (CoACD is seeded), so it never changes an answer.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh

from planner._types import BoolArray, FloatArray, readonly
from planner.errors import InputError, MissingDependencyError
from planner.geometry.mesh import MeshInfo
from planner.hands.model import Hand
from planner.hands.sim_scene import SIM_INSTALL, ConvexPieces, Decomposition, convex_pieces
from planner.hands.simulate import SimulationOptions, SimulationResult, simulate_grasp

#: how many objects' convex pieces the process keeps (least recently used first out)
PIECES_CACHE_SIZE = 8
_PIECES: OrderedDict[tuple[str, str], ConvexPieces] = OrderedDict()


@dataclass(frozen=True, eq=False)
class GraspSimulation:
    """A returned grasp's simulation: :class:`planner.SimulationResult`'s verdict, compact.

    Attributes
    ----------
    holds : bool
        The grasp holds in every direction (the object moved less than ``max_translation``
        and turned less than ``max_rotation`` throughout each run).
    directions : (d, 3) float
        Gravity's directions, unit, object frame.
    held : (d,) bool
        Per direction: it held.
    translation : (d,) float, metres
        Per direction: the largest move of the object's centre of mass from its place at grip
        (a failing run stops once past the threshold).
    rotation : (d,) float, radians
        Per direction: the largest turn of the object, likewise.
    mass : float, kg
        The object's simulated mass.
    collision_model : "hull" or "coacd"
        The object's collision model.
    """

    holds: bool
    directions: FloatArray
    held: BoolArray
    translation: FloatArray
    rotation: FloatArray
    mass: float
    collision_model: str

    @classmethod
    def of(cls, result: SimulationResult) -> GraspSimulation:
        """The summary of a :func:`planner.simulate_grasp` result."""
        return cls(
            holds=bool(result.holds),
            directions=readonly(result.directions),
            held=_mask(result.held),
            translation=readonly(result.translation),
            rotation=readonly(result.rotation),
            mass=float(result.mass),
            collision_model=str(result.collision_model),
        )

    @property
    def success_rate(self) -> float:
        """The share of directions in which the grasp holds, 0..1."""
        return float(np.mean(self.held))

    def to_dict(self) -> dict[str, Any]:
        return {
            "holds": self.holds,
            "directions": self.directions.tolist(),
            "held": [bool(h) for h in self.held],
            "translation": self.translation.tolist(),
            "rotation": self.rotation.tolist(),
            "mass": float(self.mass),
            "collision_model": self.collision_model,
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> GraspSimulation:
        """The summary of its :meth:`to_dict` document."""
        return cls(
            holds=bool(doc["holds"]),
            directions=readonly(np.reshape(np.asarray(doc["directions"], dtype=float), (-1, 3))),
            held=_mask(doc["held"]),
            translation=readonly(np.asarray(doc["translation"], dtype=float)),
            rotation=readonly(np.asarray(doc["rotation"], dtype=float)),
            mass=float(doc["mass"]),
            collision_model=str(doc["collision_model"]),
        )


def _mask(values: Any) -> BoolArray:
    out = np.array(values, dtype=bool)
    out.setflags(write=False)
    return out


def checked_simulation(
    simulate: object, simulation: object, friction: float, torsional_friction: float
) -> SimulationOptions | None:
    """The simulation of a synthesis (None: not asked), checked before any work: ``simulate``
    is True, False or ``"filter"``, and with it MuJoCo must import. Not given, the options are
    the defaults with the request's friction and torsional friction (the contact model the
    grasps were found under)."""
    if not (simulate is True or simulate is False or simulate == "filter"):
        raise InputError("simulate", f"expected True, False or 'filter'; got {simulate!r}")
    if simulation is not None and not isinstance(simulation, SimulationOptions):
        raise InputError(
            "simulation", f"expected a planner.SimulationOptions; got {type(simulation).__name__}"
        )
    if not simulate:
        if simulation is not None:
            raise InputError("simulation", "simulation options without simulate=True")
        return None
    try:
        import mujoco  # noqa: F401
    except ImportError as exc:
        raise MissingDependencyError(
            "mujoco", f"synthesize(simulate={simulate!r}) needs MuJoCo: {SIM_INSTALL}"
        ) from exc
    if simulation is None:
        return SimulationOptions(friction=friction, torsional_friction=torsional_friction)
    return simulation


def _key(mesh: trimesh.Trimesh) -> str:
    digest = hashlib.sha256()
    for array in (np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)):
        digest.update(str(array.shape).encode())
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()


def object_pieces(mesh: trimesh.Trimesh, method: Decomposition) -> ConvexPieces:
    """The object's convex pieces (:func:`planner.hands.sim_scene.convex_pieces`), made once
    per object and decomposition in the process (module docstring)."""
    key = (_key(mesh), str(method))
    pieces = _PIECES.get(key)
    if pieces is None:
        pieces = convex_pieces(mesh, method)
        _PIECES[key] = pieces
        while len(_PIECES) > PIECES_CACHE_SIZE:
            _PIECES.popitem(last=False)
    else:
        _PIECES.move_to_end(key)
    return pieces


def simulate_hand_grasp(
    info: MeshInfo,
    hand: Hand,
    wrist: tuple[tuple[float, float, float], tuple[float, float, float, float]],
    joints: Mapping[str, float],
    options: SimulationOptions,
    pieces: ConvexPieces,
) -> tuple[GraspSimulation, tuple[str, ...]]:
    """One grasp of the hand, every fingertip touching, simulated: its summary and the
    simulation's warnings."""
    result = simulate_grasp(info, hand, wrist, joints, hand.finger_names, options, pieces=pieces)
    return GraspSimulation.of(result), tuple(result.warnings)
