"""What :func:`planner.synthesize` returns with a hand: each grasp's wrist, joints and
touching fingertips, and how the search went."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from planner._types import FloatArray, readonly
from planner.closure.certificates import Certificate
from planner.pipeline.holding import holding_doc, holding_of_doc
from planner.synthesis.hand_simulation import GraspSimulation
from planner.synthesis.results import ContactRows


@dataclass(frozen=True)
class HandContact:
    """One touching fingertip of a hand's grasp.

    Attributes
    ----------
    finger : str
        The finger's name (:attr:`planner.Hand.finger_names`).
    link : str
        The link that carries its fingertip sphere.
    position : (3,) float, metres, object frame
        The contact: the candidate the fingertip stands on (its centre is ``position +
        radius * normal`` within :data:`planner.hands.IK_TOLERANCE`).
    normal : (3,) float
        Outward unit normal there.
    candidate : int
        The candidate's index (vertex, or surface sample).
    """

    finger: str
    link: str
    position: FloatArray
    normal: FloatArray
    candidate: int

    def to_dict(self) -> dict[str, Any]:
        return {
            "finger": self.finger,
            "link": self.link,
            "position": self.position.tolist(),
            "normal": self.normal.tolist(),
            "candidate": int(self.candidate),
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> HandContact:
        """The contact of its :meth:`to_dict` document."""
        return cls(
            finger=str(doc["finger"]),
            link=str(doc["link"]),
            position=readonly(np.reshape(doc["position"], 3)),
            normal=readonly(np.reshape(doc["normal"], 3)),
            candidate=int(doc["candidate"]),
        )


@dataclass(frozen=True)
class HandGrasp(ContactRows):
    """A whole grasp of the hand: force closure, collision free, within the joint limits.

    Attributes
    ----------
    rank : int
        1 is best (highest epsilon).
    wrist : (position (3,) metres, quaternion (4,) w x y z)
        The model's root frame in the object frame (as :class:`planner.HandPose` takes it).
    joints : mapping str -> float
        Every joint of the model, radians (metres for a prismatic joint), within its limits.
    contacts : tuple of HandContact
        The touching fingertips, one per finger, in the hand's finger order.
    epsilon, margin, min_friction, certificate, certificate_finger
        As :class:`planner.SynthesizedGrasp`'s, for the contacts (the certificate's basis
        numbers them).
    clearance : float, metres
        The smallest distance from a link that does not touch the object to the object
        (``inf`` when every link touches).
    grip_force, payload, payload_direction
        With ``load`` / ``max_force``, as :class:`planner.SynthesizedGrasp`'s (None when not
        asked).
    simulated : GraspSimulation, optional
        With ``simulate=True``: the grasp simulated in MuJoCo, every fingertip touching
        (:func:`planner.simulate_grasp`; None when not asked).
    """

    rank: int
    wrist: tuple[tuple[float, float, float], tuple[float, float, float, float]]
    joints: Mapping[str, float]
    contacts: tuple[HandContact, ...]
    epsilon: float
    margin: float
    min_friction: float
    clearance: float
    certificate: Certificate
    certificate_finger: int
    grip_force: float | None = None
    payload: float | None = None
    payload_direction: FloatArray | None = None
    simulated: GraspSimulation | None = None

    def to_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = {
            "rank": self.rank,
            "wrist": {"position": list(self.wrist[0]), "quaternion": list(self.wrist[1])},
            "joints": {k: float(v) for k, v in self.joints.items()},
            "contacts": [c.to_dict() for c in self.contacts],
            "epsilon": float(self.epsilon),
            "margin": float(self.margin),
            "min_friction": float(self.min_friction),
            "clearance": float(self.clearance) if math.isfinite(self.clearance) else None,
            "collision_free": True,
            "certificate": {"finger": self.certificate_finger, **self.certificate.to_dict()},
        }
        holding_doc(doc, self.grip_force, self.payload, self.payload_direction)
        if self.simulated is not None:
            doc["simulated"] = self.simulated.to_dict()
        return doc

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> HandGrasp:
        """The grasp of its :meth:`to_dict` document, whose ``to_dict`` is that document again
        (a null ``clearance`` is ``inf``; the certificate's ``candidate`` is its finger's)."""
        held = holding_of_doc(doc)
        sim = doc.get("simulated")
        contacts = tuple(HandContact.from_dict(c) for c in doc["contacts"])
        cert = dict(doc["certificate"])
        finger = int(cert.pop("finger"))
        wrist = doc["wrist"]
        position = tuple(float(v) for v in wrist["position"])
        quaternion = tuple(float(v) for v in wrist["quaternion"])
        return cls(
            rank=int(doc["rank"]),
            wrist=(position, quaternion),  # type: ignore[arg-type]
            joints=MappingProxyType({str(k): float(v) for k, v in doc["joints"].items()}),
            contacts=contacts,
            epsilon=float(doc["epsilon"]),
            margin=float(doc["margin"]),
            min_friction=float(doc["min_friction"]),
            clearance=math.inf if doc["clearance"] is None else float(doc["clearance"]),
            certificate=Certificate.from_dict(cert, contacts[finger].candidate),
            certificate_finger=finger,
            grip_force=held.grip_force,
            payload=held.payload,
            payload_direction=held.payload_direction,
            simulated=None if sim is None else GraspSimulation.from_dict(sim),
        )


@dataclass(frozen=True, eq=False)
class HandSynthesisResult:
    """What :func:`planner.synthesize` found with a hand.

    Attributes
    ----------
    grasps : tuple of HandGrasp
        Up to ``count`` grasps, best first, pairwise more than ``min_separation`` apart
        (:func:`planner.synthesis.grasp_distance` of their contacts).
    hand : str
        The model's name.
    fingers : tuple of str
        The touching fingers, in order (every finger of the hand).
    center_of_mass : (3,) float, metres
    torque_scale : float, metres
    strategy : str
        ``"guided"`` or ``"random"`` (the paper-style protocol: wrists sampled, fingers
        closed, no moves).
    friction, cone_edges, torsional_friction
        The request's contact model.
    min_separation : float, metres
    candidate_source : str
    candidates_total : int
    attempts, attempts_made : int
        Starts planned and made (guided: closed samples that start a grasp; random: wrist
        samples).
    wrist_samples : int
        Wrist poses sampled and closed.
    budget_exhausted : bool
    ended_by : str
        One of :data:`planner.synthesis.ENDINGS` (``"crowded"``: no wrist sample closed the
        hand on the object free of collisions for ``tuning.max_empty_batches`` batches).
    timings_ms : mapping str -> float
        ``prepare``, ``search``, ``details``, ``total``; ``simulate`` with ``simulate=True``;
        ``to_count`` when ``count`` diverse grasps were first held.
    warnings : tuple of str
    exact_queries, epsilon_hulls : int
    hand_checks : int
        Configurations checked whole against the object, the obstacles and themselves.
    grasps_simulated, grasps_holding : int
        With ``simulate``: the grasps simulated and how many of them held. With
        ``simulate=True`` these are the returned grasps; with ``simulate="filter"`` every grasp
        simulated before the failures were left out (the share that held before filtering).
    """

    grasps: tuple[HandGrasp, ...]
    hand: str
    fingers: tuple[str, ...]
    center_of_mass: FloatArray
    torque_scale: float
    strategy: str
    friction: float
    cone_edges: int
    torsional_friction: float
    min_separation: float
    candidate_source: str
    candidates_total: int
    attempts: int
    attempts_made: int
    wrist_samples: int
    budget_exhausted: bool
    ended_by: str
    timings_ms: MappingProxyType[str, float] = field(default_factory=lambda: MappingProxyType({}))
    warnings: tuple[str, ...] = ()
    exact_queries: int = 0
    epsilon_hulls: int = 0
    hand_checks: int = 0
    grasps_simulated: int = 0
    grasps_holding: int = 0

    def to_dict(self) -> dict[str, Any]:
        """The JSON document (what the faces pass through)."""
        doc = {
            "friction_model": "linearized",
            "torsional_friction": float(self.torsional_friction),
            "hand": self.hand,
            "fingers": list(self.fingers),
            "grasps": [g.to_dict() for g in self.grasps],
            "center_of_mass": self.center_of_mass.tolist(),
            "torque_scale": float(self.torque_scale),
            "strategy": self.strategy,
            "exact_queries": int(self.exact_queries),
            "epsilon_hulls": int(self.epsilon_hulls),
            "hand_checks": int(self.hand_checks),
            "wrist_samples": int(self.wrist_samples),
            "ended_by": self.ended_by,
            "timings_ms": {k: round(float(v), 3) for k, v in self.timings_ms.items()},
            "warnings": list(self.warnings),
        }
        if self.grasps_simulated:
            doc["simulated"] = {"grasps": self.grasps_simulated, "holding": self.grasps_holding}
        return doc

    @classmethod
    def from_dict(
        cls,
        doc: Mapping[str, Any],
        *,
        friction: float,
        cone_edges: int,
        candidate_source: str = "vertices",
        min_separation: float = math.nan,
        attempts: int = 0,
    ) -> HandSynthesisResult:
        """The result of its :meth:`to_dict` document (what a client of the faces rebuilds),
        with the request's settings the document does not carry; ``to_dict()`` gives the
        document back. What neither carries: ``candidates_total`` = ``attempts_made`` = 0,
        ``budget_exhausted`` False (a search cut short says so in ``warnings``)."""
        return cls(
            grasps=tuple(HandGrasp.from_dict(g) for g in doc["grasps"]),
            hand=str(doc["hand"]),
            fingers=tuple(str(f) for f in doc["fingers"]),
            center_of_mass=readonly(np.reshape(doc["center_of_mass"], 3)),
            torque_scale=float(doc["torque_scale"]),
            strategy=str(doc["strategy"]),
            friction=float(friction),
            cone_edges=int(cone_edges),
            torsional_friction=float(doc["torsional_friction"]),
            min_separation=float(min_separation),
            candidate_source=str(candidate_source),
            candidates_total=0,
            attempts=int(attempts),
            attempts_made=0,
            wrist_samples=int(doc["wrist_samples"]),
            budget_exhausted=False,
            ended_by=str(doc["ended_by"]),
            timings_ms=MappingProxyType({str(k): float(v) for k, v in doc["timings_ms"].items()}),
            warnings=tuple(str(w) for w in doc["warnings"]),
            exact_queries=int(doc["exact_queries"]),
            epsilon_hulls=int(doc["epsilon_hulls"]),
            hand_checks=int(doc["hand_checks"]),
            grasps_simulated=int(doc.get("simulated", {}).get("grasps", 0)),
            grasps_holding=int(doc.get("simulated", {}).get("holding", 0)),
        )
