"""What :func:`planner.synthesize` returns: the grasps, their contacts, and how the search went."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from planner._types import FloatArray, IntArray, readonly
from planner.closure.certificates import Certificate
from planner.pipeline.holding import holding_doc, holding_of_doc

#: how a search ended (:attr:`SynthesisResult.ended_by`)
ENDINGS = ("attempts", "count", "budget", "exhausted", "crowded", "no_candidates")


@dataclass(frozen=True)
class GraspContact:
    """One fingertip of a synthesised grasp.

    Attributes
    ----------
    position : (3,) float, metres, object frame
    normal : (3,) float, outward unit normal
    candidate : int
        The candidate it stands on: the vertex index (``candidates="vertices"``) or the sample
        index (``"surface"``).
    """

    position: FloatArray
    normal: FloatArray
    candidate: int

    def to_dict(self) -> dict[str, Any]:
        return {
            "position": self.position.tolist(),
            "normal": self.normal.tolist(),
            "candidate": int(self.candidate),
        }

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> GraspContact:
        """The contact of its :meth:`to_dict` document."""
        return cls(
            position=readonly(np.reshape(doc["position"], 3)),
            normal=readonly(np.reshape(doc["normal"], 3)),
            candidate=int(doc["candidate"]),
        )


class ContactRows:
    """The contacts of a grasp as arrays (a grasp class with ``contacts``, each with
    ``position``, ``normal`` and ``candidate``, mixes this in)."""

    contacts: tuple[Any, ...]

    @property
    def points(self) -> FloatArray:
        """(n, 3) float, metres: the contact positions."""
        return np.array([c.position for c in self.contacts])

    @property
    def normals(self) -> FloatArray:
        """(n, 3) float: the outward normals."""
        return np.array([c.normal for c in self.contacts])

    @property
    def candidates(self) -> IntArray:
        """(n,) int: the candidate indices."""
        return np.array([c.candidate for c in self.contacts], dtype=np.intp)


@dataclass(frozen=True)
class SynthesizedGrasp(ContactRows):
    """A whole force-closure grasp.

    Attributes
    ----------
    rank : int
        1 is best (highest epsilon).
    contacts : tuple of GraspContact
        The n fingertips.
    epsilon : float
        Ferrari-Canny L1 epsilon of all n contacts (normalised wrench units, > 0).
    margin : float
        Exact-test margin of ``contacts[certificate_finger]`` as the n-th finger given the
        others (see :class:`planner.NthFingerResult`); for a certificate whose basis needs all
        the contacts (3 fingers), that basis's margin.
    min_friction : float
        The smallest friction coefficient, the same at every finger, at which the grasp is still
        force closure, to within ``friction / 4096`` (a value that small: it holds with almost
        no friction).
    clearance : float or None, metres
        Smallest distance between two fingers or between a finger and an obstacle; None when
        nothing was checked (no finger model and no obstacles).
    collision_free : bool or None
        True when checked (every returned grasp is collision-free against the object, each
        other and the obstacles); None when nothing was checked.
    certificate : Certificate
        Its ``basis`` names ``(contact, edge)`` pairs of this grasp's ``contacts`` and its
        ``wrench`` lies in the cone of ``contacts[certificate_finger]``: check it with
        :func:`planner.verify_certificate` (``fixed_points`` = all the contacts, ``point`` = that
        one). In the paper's form, the basis leaves that finger out (the other n-1 reach rank 6
        and it completes them); with 3 fingers no two contacts reach rank 6 (nothing they push
        makes a torque about the line through them), so the basis comes from all three.
    certificate_finger : int
        Which contact the certificate treats as the n-th finger.
    grip_force, payload, payload_direction
        With ``load`` / ``max_force``: as :class:`planner.Grasp`'s, for the n contacts (None
        when not asked).
    """

    rank: int
    contacts: tuple[GraspContact, ...]
    epsilon: float
    margin: float
    min_friction: float
    clearance: float | None
    collision_free: bool | None
    certificate: Certificate
    certificate_finger: int
    grip_force: float | None = None
    payload: float | None = None
    payload_direction: FloatArray | None = None

    def to_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = {
            "rank": self.rank,
            "contacts": [c.to_dict() for c in self.contacts],
            "epsilon": float(self.epsilon),
            "margin": float(self.margin),
            "min_friction": float(self.min_friction),
            "clearance": _finite_or_none(self.clearance),
            "collision_free": self.collision_free,
            "certificate": {"finger": self.certificate_finger, **self.certificate.to_dict()},
        }
        holding_doc(doc, self.grip_force, self.payload, self.payload_direction)  # (when asked)
        return doc

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> SynthesizedGrasp:
        """The grasp of its :meth:`to_dict` document, whose ``to_dict`` is that document again
        (a null ``clearance`` is ``inf`` when checked, ``collision_free`` not null, and None
        otherwise; the certificate's ``candidate`` is its finger's candidate; a null
        ``grip_force`` is ``inf``, a null ``payload`` ``nan``)."""
        held = holding_of_doc(doc)
        contacts = tuple(GraspContact.from_dict(c) for c in doc["contacts"])
        cert = dict(doc["certificate"])
        finger = int(cert.pop("finger"))
        checked = doc["collision_free"] is not None
        clearance = doc["clearance"]
        return cls(
            rank=int(doc["rank"]),
            contacts=contacts,
            epsilon=float(doc["epsilon"]),
            margin=float(doc["margin"]),
            min_friction=float(doc["min_friction"]),
            clearance=(math.inf if clearance is None else float(clearance)) if checked else None,
            collision_free=bool(doc["collision_free"]) if checked else None,
            certificate=Certificate.from_dict(cert, contacts[finger].candidate),
            certificate_finger=finger,
            grip_force=held.grip_force,
            payload=held.payload,
            payload_direction=held.payload_direction,
        )


@dataclass(frozen=True, eq=False)
class SynthesisResult:
    """What :func:`synthesize` found.

    Attributes
    ----------
    grasps : tuple of SynthesizedGrasp
        Up to ``count`` grasps, best first, pairwise more than ``min_separation`` apart.
    center_of_mass : (3,) float, metres
    torque_scale : float, metres
    strategy : str
    fingers, friction, cone_edges
        The request's settings.
    min_separation : float, metres
        The separation used (the default, when none was given).
    candidate_source : str
        ``"vertices"`` or ``"surface"``.
    candidates_total, candidates_clear : int
        Candidates generated, and those on which a finger is clear of the obstacles (the finger
        against the object is checked for the candidates the search considers).
    attempts, attempts_made : int
        Draws or starts planned (``attempts``, or ``2 * count`` by default), and made: more
        than planned when ``attempts`` was not given and fewer than ``count`` grasps were held
        after them (the search goes on).
    budget_exhausted : bool
        The time budget ended the search (the answer then depends on the machine's speed).
    ended_by : str
        What ended the search, one of :data:`ENDINGS`: ``"attempts"`` (the planned attempts
        were made and, unless ``attempts`` was given, ``count`` grasps were held), ``"count"``
        (``count`` grasps held after going on beyond the planned attempts), ``"budget"``,
        ``"exhausted"`` (every set of candidates that could start the search was tried: none
        is left), ``"crowded"`` (no fingers clear of each other could be drawn),
        ``"no_candidates"`` (fewer candidates clear of the obstacles than fingers).
    timings_ms : mapping str -> float
        ``prepare`` (validation, candidates, obstacles, the bound table), ``search``,
        ``details``, ``total``; ``to_count``: when ``count`` diverse grasps were first held
        (absent if never). Times only: the counts are the two fields below.
    warnings : tuple of str
    torsional_friction : float, metres
        gamma of the (linearised) soft fingers; 0 for hard ones. The model is always
        ``"linearized"`` here (``to_dict`` says so).
    exact_queries, epsilon_hulls : int
        n-th finger queries the search made, and 6D hulls its epsilons computed.
    from_json : bool
        True for a result rebuilt by :meth:`from_dict` from its JSON document (what the Python
        client, :mod:`service.client`, returns): ``to_dict()`` gives that document back; the
        request's settings come from the caller, and what neither carries is
        ``candidates_total`` = ``candidates_clear`` = ``attempts_made`` = 0 and
        ``budget_exhausted`` False (a search cut short says so in ``warnings``).
    """

    grasps: tuple[SynthesizedGrasp, ...]
    center_of_mass: FloatArray
    torque_scale: float
    strategy: str
    fingers: int
    friction: float
    cone_edges: int
    min_separation: float
    candidate_source: str
    candidates_total: int
    candidates_clear: int
    attempts: int
    attempts_made: int
    budget_exhausted: bool
    timings_ms: MappingProxyType[str, float] = field(default_factory=lambda: MappingProxyType({}))
    warnings: tuple[str, ...] = ()
    torsional_friction: float = 0.0
    exact_queries: int = 0
    epsilon_hulls: int = 0
    ended_by: str = "attempts"
    from_json: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The JSON document the CLI prints (``--json``) and ``POST /v1/grasps`` returns."""
        return {
            "friction_model": "linearized",
            "torsional_friction": float(self.torsional_friction),
            "grasps": [g.to_dict() for g in self.grasps],
            "center_of_mass": self.center_of_mass.tolist(),
            "torque_scale": float(self.torque_scale),
            "strategy": self.strategy,
            "exact_queries": int(self.exact_queries),
            "epsilon_hulls": int(self.epsilon_hulls),
            "ended_by": self.ended_by,
            "timings_ms": {k: round(float(v), 3) for k, v in self.timings_ms.items()},
            "warnings": list(self.warnings),
        }

    @classmethod
    def from_dict(
        cls,
        doc: dict[str, Any],
        *,
        fingers: int,
        friction: float,
        cone_edges: int,
        candidate_source: str = "vertices",
        min_separation: float = math.nan,
        attempts: int = 0,
    ) -> SynthesisResult:
        """The result of its :meth:`to_dict` document (``from_json`` True: see there), with the
        request's settings the document does not carry: ``fingers``, ``friction``,
        ``cone_edges``, ``candidate_source``, ``min_separation`` (metres; ``nan`` when the
        request left the default, which depends on the mesh) and ``attempts`` (0 when not
        known)."""
        return cls(
            grasps=tuple(SynthesizedGrasp.from_dict(g) for g in doc["grasps"]),
            center_of_mass=readonly(np.reshape(doc["center_of_mass"], 3)),
            torque_scale=float(doc["torque_scale"]),
            strategy=str(doc["strategy"]),
            fingers=int(fingers),
            friction=float(friction),
            cone_edges=int(cone_edges),
            min_separation=float(min_separation),
            candidate_source=str(candidate_source),
            candidates_total=0,
            candidates_clear=0,
            attempts=int(attempts),
            attempts_made=0,
            budget_exhausted=False,
            timings_ms=MappingProxyType({str(k): float(v) for k, v in doc["timings_ms"].items()}),
            warnings=tuple(str(w) for w in doc["warnings"]),
            torsional_friction=float(doc["torsional_friction"]),
            exact_queries=int(doc["exact_queries"]),
            epsilon_hulls=int(doc["epsilon_hulls"]),
            ended_by=str(doc["ended_by"]),
            from_json=True,
        )


def _finite_or_none(value: float | None) -> float | None:
    return float(value) if value is not None and math.isfinite(value) else None
