"""The planning pipeline: from a mesh and n-1 fingertips to ranked, collision-free n-th fingers.

Stages (each timed in :attr:`PlanResult.timings_ms`):

1. ``snap``: every fixed contact moves to the closest point of the surface (an error when it is
   farther than the snap tolerance); without a given normal it takes the normal of the face it
   lands on.
2. ``candidates``: the mesh's vertices (the paper's choice, with trimesh's vertex normals) or a
   seeded area-weighted sample of the surface (with face normals); candidates closer to a fixed
   contact than two fingertip radii are excluded (fingers cannot overlap).
3. ``force_closure``: :func:`planner.nth_finger` (exact by default), with certificates.
4. ``collisions``: the finger model against the object, the fixed fingers and the obstacles,
   for the force-closure candidates only (:func:`planner.geometry.collision.check_fingers`).
5. ``ranking``: the Ferrari-Canny L1 epsilon of "fixed contacts + candidate" (default) or the
   exact-test margin. The epsilon needs one 6D hull per candidate, so it is computed
   branch-and-bound: every candidate's epsilon is bounded above by ``min_u max(h_W(u), h_c(u))``
   over a set of unit directions ``u`` (``h`` the support functions of the fixed and the
   candidate's wrenches: a ball of radius eps inside the hull has ``h(u) >= eps`` for every
   unit ``u``); hulls are computed in decreasing order of the bound, each adding its nearest
   facet's normal to the directions, until the k-th best epsilon found is at least every
   remaining bound. The top k are then exactly the top k by epsilon.
6. ``details`` for the ranked grasps: ``min_friction``
   (:func:`planner.closure.exact.min_friction`) and ``robustness`` (distance to the nearest
   tested candidate that is not force closure).

Ties break by candidate index, on values rounded to 12 significant digits, so the same request
gives the same answer.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal, cast

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from planner._threads import single_threaded_blas
from planner._types import BoolArray, FloatArray, IntArray, readonly
from planner.closure.bracket import coulomb_min_friction_of
from planner.closure.certificates import Certificate
from planner.closure.contact_model import ContactModel
from planner.closure.coulomb import CoulombCertificate, certificate_from_dict
from planner.closure.exact import min_friction as _min_friction
from planner.closure.nth_finger import (
    NthFingerQuery,
    NthFingerResult,
    checked_options,
    decide,
)
from planner.closure.prism import prism_min_friction
from planner.closure.quality import coulomb_wrench_sets, grasp_epsilons
from planner.config import DEFAULT_TOLERANCES, Tolerances
from planner.errors import DegenerateContactsError, InputError
from planner.forces.results import Load
from planner.geometry.collision import (
    Box,
    FingerModel,
    Plane,
    capsule_obstacle_distances,
    check_fingers,
    checked_obstacles,
)
from planner.geometry.contacts import (
    DUPLICATE_FRACTION,
    Contact,
    FixedContact,
    candidate_points,
    snap_contacts,
)
from planner.geometry.mesh import MeshInfo, as_mesh_info
from planner.hands.pose import HandPose
from planner.limits import DOCUMENT_FRICTION_MODEL, SAMPLES, SEED, THREADS, TOP_K
from planner.pipeline.hand import hand_contacts, hand_reach
from planner.pipeline.holding import (
    Holding,
    checked_load_option,
    checked_max_force_option,
    checked_rank_by_payload,
    holding_doc,
    holding_of_doc,
    holding_warnings,
    holdings,
    payload_pool,
)
from planner.pipeline.params import PlanParams
from planner.pipeline.ranking import epsilon_executor, rank_order, rank_order_by, top_by_epsilon
from planner.pipeline.stopwatch import Progress, Stopwatch
from planner.validation import bounded_int, choice, normalised_rows

__all__ = ["Grasp", "PlanResult", "plan", "run_plan"]


@dataclass(frozen=True)
class Grasp:
    """One ranked location of the n-th finger.

    Attributes
    ----------
    rank : int
        1 is best.
    candidate : int
        The candidate's index: the vertex index for ``candidates="vertices"``, the sample index
        for ``"surface"``.
    position : (3,) float, metres
    normal : (3,) float, outward unit normal
    epsilon : float
        Ferrari-Canny L1 epsilon of the whole grasp (normalised wrench units; ``nan`` when qhull
        failed on it).
    margin : float
        The force-closure margin of :class:`planner.NthFingerResult`.
    min_friction : float
        The smallest friction coefficient of this finger (the fixed contacts keeping the
        request's) at which it still completes force closure; 0 when a frictionless push does.
        Under Coulomb exact (a second-order cone program per grasp).
    robustness : float, metres
        Distance to the nearest tested candidate that does not complete force closure: how far
        the finger can be misplaced and stay force closure, at the candidates' resolution
        (``inf`` when every tested candidate is force closure).
    certificate : Certificate, CoulombCertificate or None
        Linearised: a basis with ``B^-1 g < 0`` (see :func:`planner.verify_certificate`).
        Coulomb: contact forces strictly inside their cones with ``G f = 0``
        (:func:`planner.verify_coulomb_certificate`).
    epsilon_upper : float or None
        Coulomb: an upper bound of the true epsilon (``epsilon`` is then a lower bound, see
        :func:`planner.closure.quality.coulomb_wrench_sets`); None when linearised.
    collision_free : bool or None
        None when no finger model was given (no collision check).
    clearance : float or None, metres
        Smallest distance to a fixed finger or an obstacle (``inf`` when there are none); with
        a hand, the smallest distance from a link that does not touch to the object.
    joints : mapping str -> float, or None
        With a hand (``plan(..., hand=...)``): the n-th finger's joint values that reach this
        contact, by joint name (radians, metres for a prismatic joint); None without one.
    grip_force : float or None, newtons
        With ``plan(..., load=...)``: the smallest normal-force limit, the same at every
        finger, that holds the load whichever of the 26 directions gravity points in
        (:func:`planner.grip_force` on the fixed contacts and this one, about the centre of
        mass); ``inf`` when no force does, ``nan`` when the program failed (both null in JSON,
        with a warning); None without a load.
    payload : float or None, kilograms
        With ``plan(..., max_force=...)``: the heaviest mass held with every normal force
        within ``max_force``, gravity in any of the 26 directions (:func:`planner.payload`;
        0.0 when some direction cannot be held, ``nan`` when the program failed); None
        without ``max_force``.
    payload_direction : (3,) float or None
        The worst gravity direction of ``payload`` (unit).
    """

    rank: int
    candidate: int
    position: FloatArray
    normal: FloatArray
    epsilon: float
    margin: float
    min_friction: float
    robustness: float
    certificate: Certificate | CoulombCertificate | None
    collision_free: bool | None
    clearance: float | None
    epsilon_upper: float | None = None
    joints: Mapping[str, float] | None = None
    grip_force: float | None = None
    payload: float | None = None
    payload_direction: FloatArray | None = None

    def to_dict(self) -> dict[str, Any]:
        cert = None if self.certificate is None else self.certificate.to_dict()
        doc: dict[str, Any] = {
            "rank": self.rank,
            "candidate": self.candidate,
            "position": self.position.tolist(),
            "normal": self.normal.tolist(),
            "epsilon": _finite_or_none(self.epsilon),
            "margin": float(self.margin),
            "min_friction": float(self.min_friction),
            "robustness": _finite_or_none(self.robustness),
            "certificate": cert,
            "collision_free": self.collision_free,
            "clearance": None if self.clearance is None else _finite_or_none(self.clearance),
            "epsilon_upper": None
            if self.epsilon_upper is None
            else _finite_or_none(self.epsilon_upper),
        }
        if self.joints is not None:  # (a hand's plan only: other documents stay as they were)
            doc["joints"] = {name: float(v) for name, v in self.joints.items()}
        holding_doc(doc, self.grip_force, self.payload, self.payload_direction)  # (when asked)
        return doc

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], friction_model: str = "linearized") -> Grasp:
        """The grasp of its :meth:`to_dict` document, whose ``to_dict`` is that document again.
        JSON has no ``nan`` or ``inf``: a null ``epsilon`` is ``nan`` (qhull failed), a null
        ``robustness`` ``inf``, a null ``clearance`` ``inf`` when checked (``collision_free``
        not null) and None otherwise, a null ``epsilon_upper`` ``nan`` under
        ``friction_model="coulomb"`` and None otherwise, a null ``grip_force`` ``inf`` and a
        null ``payload`` ``nan`` (a warning of the plan says which). The certificate's
        ``candidate`` (an index among the plan's tested candidates) is not in the document:
        -1."""
        held = holding_of_doc(doc)
        checked = doc["collision_free"] is not None
        clearance = doc["clearance"]
        upper = doc.get("epsilon_upper")
        return cls(
            rank=int(doc["rank"]),
            candidate=int(doc["candidate"]),
            position=readonly(np.reshape(doc["position"], 3)),
            normal=readonly(np.reshape(doc["normal"], 3)),
            epsilon=math.nan if doc["epsilon"] is None else float(doc["epsilon"]),
            margin=float(doc["margin"]),
            min_friction=float(doc["min_friction"]),
            robustness=math.inf if doc["robustness"] is None else float(doc["robustness"]),
            certificate=certificate_from_dict(doc["certificate"]),
            collision_free=None if not checked else bool(doc["collision_free"]),
            clearance=(math.inf if clearance is None else float(clearance)) if checked else None,
            epsilon_upper=float(upper)
            if upper is not None
            else (math.nan if friction_model == "coulomb" else None),
            joints=None
            if doc.get("joints") is None
            else MappingProxyType({str(k): float(v) for k, v in doc["joints"].items()}),
            grip_force=held.grip_force,
            payload=held.payload,
            payload_direction=held.payload_direction,
        )


@dataclass(frozen=True, eq=False)
class PlanResult:
    """Everything :func:`plan` found.

    Attributes
    ----------
    fixed_contacts : tuple of FixedContact
    fixed_force_closure : bool
        The fixed contacts alone are already force closure.
    candidates_tested : int
        Candidates given to the force-closure test (after the exclusion near fixed contacts).
    feasible_count : int
        Tested candidates that complete force closure.
    collision_free_count : int or None
        Feasible candidates that are also collision-free (None without a finger model).
    feasible : (f,) int
        Candidate indices (see :attr:`Grasp.candidate`) of the feasible candidates, ascending.
    grasps : tuple of Grasp
        The top ``top_k`` feasible (and collision-free) candidates, best first.
    center_of_mass : (3,) float, metres
    torque_scale : float, metres
    friction, cone_edges, method, rank_by, candidate_source
        The request's settings.
    friction_model : str
        ``"linearized"`` or ``"coulomb"``: the friction law that produced the verdicts.
    torsional_friction : float, metres
        gamma (0: hard fingers).
    n_conic : int
        Candidates decided by a conic program (Coulomb).
    candidate_ids : (C,) int
        Index of every candidate generated (vertex or sample index).
    candidate_points, candidate_normals : (C, 3) float
    tested : (C,) bool
        Not excluded near a fixed contact.
    feasible_mask : (C,) bool
    margin : (C,) float
    collision_free : (C,) bool
        True where collision-free or not checked (checked only for feasible candidates).
    reached : (C,) bool or None
        With a hand (``plan(..., hand=...)``): the force-closure candidates the n-th finger
        reaches by inverse kinematics within its joint limits, colliding or not (False
        elsewhere, so ``feasible_mask & ~reached`` are out of the finger's reach and
        ``reached & ~collision_free`` reached but colliding); None without a hand.
    epsilon_hulls : int
        6D hulls the epsilon ranking computed (the branch-and-bound prunes the rest).
    timings_ms : mapping str -> float
    warnings : tuple of str
    from_json : bool
        True for a result rebuilt by :meth:`from_dict` from its JSON document (what the Python
        client, :mod:`service.client`, returns): ``to_dict()`` gives that document back, but the
        document carries none of the per-candidate arrays, so ``candidate_ids``,
        ``candidate_points``, ``candidate_normals``, ``tested``, ``feasible_mask``, ``margin``
        and ``collision_free`` are empty (length 0), ``reached`` is None, ``n_conic`` is 0,
        and ``feasible`` is
        empty unless the document lists it (``include_feasible``; REST ``return_feasible``).
    """

    fixed_contacts: tuple[FixedContact, ...]
    fixed_force_closure: bool
    candidates_tested: int
    feasible_count: int
    collision_free_count: int | None
    feasible: IntArray
    grasps: tuple[Grasp, ...]
    center_of_mass: FloatArray
    torque_scale: float
    friction: float
    cone_edges: int
    method: str
    rank_by: str
    candidate_source: str
    candidate_ids: IntArray
    candidate_points: FloatArray
    candidate_normals: FloatArray
    tested: BoolArray
    feasible_mask: BoolArray
    margin: FloatArray
    collision_free: BoolArray
    epsilon_hulls: int = 0
    timings_ms: MappingProxyType[str, float] = field(default_factory=lambda: MappingProxyType({}))
    warnings: tuple[str, ...] = ()
    friction_model: str = "linearized"
    torsional_friction: float = 0.0
    n_conic: int = 0
    reached: BoolArray | None = None
    from_json: bool = False

    def to_dict(self, include_feasible: bool = False) -> dict[str, Any]:
        """The JSON document the CLI prints and the REST API returns (one schema)."""
        return {
            "frame_id": "object",
            "units": "m",
            "friction_model": self.friction_model,
            "torsional_friction": float(self.torsional_friction),
            "fingers": len(self.fixed_contacts) + 1,
            "center_of_mass": self.center_of_mass.tolist(),
            "torque_scale": float(self.torque_scale),
            "fixed_contacts": [c.to_dict() for c in self.fixed_contacts],
            "fixed_force_closure": bool(self.fixed_force_closure),
            "candidates_tested": int(self.candidates_tested),
            "feasible_count": int(self.feasible_count),
            "collision_free_count": self.collision_free_count,
            "feasible": self.feasible.tolist() if include_feasible else None,
            "grasps": [g.to_dict() for g in self.grasps],
            "epsilon_hulls": int(self.epsilon_hulls),
            "timings_ms": {k: round(float(v), 3) for k, v in self.timings_ms.items()},
            "warnings": list(self.warnings),
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], params: PlanParams) -> PlanResult:
        """The result of its :meth:`to_dict` document (``from_json`` True: see there for what
        it does not hold), for the request ``params`` that produced it: the settings
        (``friction``, ``cone_edges``, ``method``, ``rank_by``, ``candidate_source``) and which
        contacts had a normal (``FixedContact.normal_given``) come from ``params``, the rest
        from the document. ``to_dict(include_feasible=...)`` gives the document back, with
        ``include_feasible`` True when it listed ``feasible``. A document without
        ``friction_model`` (and ``torsional_friction``) is an older one: linearised, hard
        fingers (:data:`planner.limits.DOCUMENT_FRICTION_MODEL`), whatever ``params`` says."""
        model = str(doc.get("friction_model", DOCUMENT_FRICTION_MODEL))
        fixed = tuple(
            FixedContact.from_dict(c, normal_given=given.normal is not None)
            for c, given in zip(doc["fixed_contacts"], params.contacts, strict=True)
        )
        empty3 = np.zeros((0, 3))
        return cls(
            fixed_contacts=fixed,
            fixed_force_closure=bool(doc["fixed_force_closure"]),
            candidates_tested=int(doc["candidates_tested"]),
            feasible_count=int(doc["feasible_count"]),
            collision_free_count=doc["collision_free_count"],
            feasible=np.array(doc.get("feasible") or [], dtype=np.intp),
            grasps=tuple(Grasp.from_dict(g, model) for g in doc["grasps"]),
            center_of_mass=readonly(np.reshape(doc["center_of_mass"], 3)),
            torque_scale=float(doc["torque_scale"]),
            friction=float(params.friction),
            cone_edges=int(params.cone_edges),
            method=str(params.method),
            rank_by=str(params.rank_by),
            candidate_source=str(params.candidates),
            candidate_ids=np.zeros(0, dtype=np.intp),
            candidate_points=empty3,
            candidate_normals=empty3,
            tested=np.zeros(0, dtype=bool),
            feasible_mask=np.zeros(0, dtype=bool),
            margin=np.zeros(0),
            collision_free=np.zeros(0, dtype=bool),
            epsilon_hulls=int(doc["epsilon_hulls"]),
            timings_ms=MappingProxyType({str(k): float(v) for k, v in doc["timings_ms"].items()}),
            warnings=tuple(str(w) for w in doc["warnings"]),
            friction_model=model,
            torsional_friction=float(doc.get("torsional_friction", 0.0)),
            from_json=True,
        )


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


# ----------------------------------------------------------------------------------------------
# the pipeline


def plan(
    mesh: MeshInfo | trimesh.Trimesh,
    contacts: Sequence[Contact] | Any = None,
    *,
    friction: float = 0.5,
    cone_edges: int = 8,
    method: Literal["exact", "sufficient"] = "exact",
    bases: int = 100,
    selection: Literal["lp_margin", "random"] = "lp_margin",
    candidates: Literal["vertices", "surface"] = "vertices",
    samples: int = 2000,
    seed: int = 0,
    finger: FingerModel | str | None = None,
    obstacles: Sequence[Plane | Box] = (),
    hand: HandPose | None = None,
    top_k: int = 20,
    rank_by: Literal["epsilon", "margin", "payload"] = "epsilon",
    snap_tolerance: float | None = None,
    friction_model: Literal["linearized", "coulomb"] = "coulomb",
    torsional_friction: float = 0.0,
    load: Load | float | None = None,
    max_force: float | Sequence[float] | None = None,
    threads: int | None = None,
    progress: Progress | None = None,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> PlanResult:
    """Where can the n-th finger go? Ranked, collision-checked locations (see the module doc).

    The keyword form of :func:`run_plan`: ``contacts`` and the options are the fields of
    :class:`planner.PlanParams`.

    Parameters
    ----------
    mesh : MeshInfo or trimesh.Trimesh
        The object, metres (a Trimesh is cleaned with
        :func:`planner.geometry.mesh.mesh_from_arrays`).
    contacts : sequence of Contact, or (k, 3) / (k, 6) float
        The n-1 fixed fingertips (k >= 3), metres, object frame, optionally with normals.
        Not given with ``hand``: the placed fingertips are the fixed contacts.
    friction : float
        Coulomb coefficient, 0 < mu <= 100 (:data:`planner.limits.FRICTION`).
    cone_edges : int
        Edges of each linearised friction cone, 3..64 (:data:`planner.limits.CONE_EDGES`).
    method : "exact" or "sufficient"
    bases, selection
        Bases of the sufficient method.
    candidates : "vertices" or "surface"
    samples : int
        Number of surface samples (``candidates="surface"``), 1..1,000,000.
    seed : int
        Seeds the surface samples, the bases and the bound directions.
    finger : FingerModel or str, optional
        Finger geometry; None: no collision check (and only exact duplicates of a fixed contact
        are excluded from the candidates). With ``hand``: the name of the hand's n-th finger
        (:attr:`planner.Hand.finger_names`).
    obstacles : sequence of Plane or Box
        A table, walls, bins. Without ``finger`` the candidate contact points themselves must
        lie outside them.
    hand : HandPose, optional
        A real hand (docs/library/hands.md): the fixed contacts are its placed fingertips
        (each must touch the surface within the snap tolerance), and a candidate is kept only
        where the n-th finger reaches it within its joint limits with no link of the hand in
        the object, an obstacle or another link; each grasp then carries ``joints``.
    top_k : int
        Number of grasps returned, 1..10,000.
    rank_by : "epsilon", "margin" or "payload"
        ``"payload"`` (needs ``max_force``): the best ``max(4 top_k, 20)`` collision-free
        force-closure candidates by epsilon, ranked by their payload (ties by epsilon, then
        candidate index).
    snap_tolerance : float, metres, optional
        Default 1% of the bounding-box diagonal.
    friction_model : "coulomb" (default) or "linearized"
        As for :func:`planner.nth_finger` (``method="sufficient"`` needs ``"linearized"``:
        an :class:`InputError` naming ``friction_model`` otherwise). Under ``"coulomb"`` the
        ranking epsilon is the
        lower bound of an interval (``Grasp.epsilon`` .. ``Grasp.epsilon_upper``) and
        ``min_friction`` is exact.
    torsional_friction : float, metres
        gamma >= 0, soft fingers (:func:`planner.nth_finger`).
    load : Load or float, optional
        A load (a bare number is a mass in kg, ``Load(mass)``): each grasp reports its
        ``grip_force`` (docs/library/forces.md, "In a plan").
    max_force : float or (n,) float, newtons, optional
        Each finger's largest normal force (one number, or one per contact: the fixed ones,
        then the n-th): each grasp reports its ``payload`` and ``payload_direction``.
    threads : int, optional
        Threads for the epsilon hulls; default ``min(4, os.cpu_count())``.
    progress : callable (stage: str, elapsed_ms: float) -> None, optional
        Called after each stage.

    Returns
    -------
    PlanResult

    Raises
    ------
    InputError
        A malformed argument, naming it (``contacts[i]`` for a contact off the surface).
    DegenerateContactsError
        The fixed contacts' wrenches have rank < 6 (field ``contacts``).
    """
    options: dict[str, Any] = dict(
        friction=friction,
        cone_edges=cone_edges,
        method=method,
        bases=bases,
        selection=selection,
        candidates=candidates,
        samples=samples,
        seed=seed,
        obstacles=cast(tuple[Plane | Box, ...], obstacles),  # checked as given
        top_k=top_k,
        rank_by=rank_by,
        snap_tolerance=snap_tolerance,
        friction_model=friction_model,
        torsional_friction=torsional_friction,
        load=load,
        max_force=cast(Any, max_force),  # checked by the plan
    )
    if hand is not None:
        return _hand_plan(mesh, contacts, hand, finger, options, (threads, progress, tol))
    if isinstance(finger, str):
        raise InputError("finger", f"a finger's name needs a hand (hand=...); got {finger!r}")
    if contacts is None:
        raise InputError("contacts", "expected the n-1 fixed contacts (or a hand=...)")
    contacts = cast(tuple[Contact, ...], contacts)  # snapped as given
    params = PlanParams(contacts=contacts, finger=finger, **options)
    return run_plan(mesh, params, threads=threads, progress=progress, tol=tol)


def _hand_plan(
    mesh: MeshInfo | trimesh.Trimesh,
    contacts: Any,
    hand: HandPose,
    finger: Any,
    options: dict[str, Any],
    run: tuple[int | None, Progress | None, Tolerances],
) -> PlanResult:
    """:func:`plan` with a hand: the checks of the arguments that change meaning with it."""
    if not isinstance(hand, HandPose):
        raise InputError("hand", f"expected a planner.HandPose; got {type(hand).__name__}")
    if not isinstance(finger, str):
        raise InputError(
            "finger", f"expected the name of the hand's n-th finger with a hand; got {finger!r}"
        )
    hand.hand.finger(finger)
    if contacts is not None:
        raise InputError("contacts", "with a hand the placed fingertips are the fixed contacts")
    params = PlanParams(contacts=(), **options)
    threads, progress, tol = run
    return run_plan(
        mesh, params, hand=hand, hand_finger=finger, threads=threads, progress=progress, tol=tol
    )


# ----------------------------------------------------------------------------------------------
# the stages of plan()


@dataclass(frozen=True)
class _Options:
    """plan()'s options checked (candidate source, counts, ranking, execution, obstacles)."""

    source: str
    n_samples: int
    k: int
    rank_by: str
    seed: int
    n_threads: int
    finger: FingerModel | None
    obs: tuple[Plane | Box, ...]


def _checked_options(
    candidates: Any,
    samples: Any,
    top_k: Any,
    rank_by: Any,
    seed: Any,
    threads: Any,
    finger: Any,
    obstacles: Any,
) -> _Options:
    source = choice(candidates, "candidates", ("vertices", "surface"))
    n_samples = bounded_int(samples, "samples", SAMPLES)
    k = bounded_int(top_k, "top_k", TOP_K)
    rank_by = choice(rank_by, "rank_by", ("epsilon", "margin", "payload"))
    seed = bounded_int(seed, "seed", SEED)
    n_threads = (
        min(4, os.cpu_count() or 1) if threads is None else bounded_int(threads, "threads", THREADS)
    )
    if finger is not None and not isinstance(finger, FingerModel):
        raise InputError("finger", f"expected a FingerModel or None; got {type(finger).__name__}")
    obs = checked_obstacles(obstacles)
    return _Options(source, n_samples, k, rank_by, seed, n_threads, finger, obs)


def _snap_stage(
    info: MeshInfo, contacts: Any, snap_tolerance: float | None, warnings: list[str]
) -> tuple[FixedContact, ...]:
    """The fixed contacts on the surface, with a warning for each given normal that points
    into the object."""
    fixed = snap_contacts(info, contacts, tolerance=snap_tolerance)
    for i, c in enumerate(fixed):
        if c.normal_given and float(c.normal @ info.mesh.face_normals[c.face]) < 0.0:
            warnings.append(
                f"contacts[{i}].normal points into the object (against the face normal); "
                "normals must point outward"
            )
    return fixed


@dataclass(frozen=True)
class _Candidates:
    """Every candidate (ids, (C, 3) points and normals) and which are tested (mask, indices)."""

    ids: IntArray
    pts: FloatArray
    nrm: FloatArray
    tested: BoolArray
    t_idx: IntArray


def _candidate_stage(
    info: MeshInfo, fp: FloatArray, req: _Options, warnings: list[str]
) -> _Candidates:
    """The candidates, less those too near a fixed contact, without a normal or inside another
    body (each exclusion with a warning)."""
    ids, pts, nrm, inside, unchecked = candidate_points(
        info.mesh, req.source, req.n_samples, req.seed
    )
    diag = float(np.linalg.norm(info.extents))
    finger = req.finger
    keep_out = 2.0 * finger.radius if finger is not None else DUPLICATE_FRACTION * diag
    near = cKDTree(fp).query(pts, k=1)[0] if len(pts) else np.zeros(0)
    tested = near >= keep_out
    n_excluded = int((~tested).sum())
    if n_excluded and finger is not None:
        warnings.append(
            f"excluded {n_excluded} candidates closer than 2 finger radii ({keep_out:.4g} m) to a "
            "fixed contact"
        )
    # trimesh's normals are unit or zero (a vertex whose faces cancel, or sliver faces whose
    # angle weights fail): a candidate without a direction cannot be tested
    undefined = ~(np.linalg.norm(nrm, axis=1) > 0.5) if len(nrm) else np.zeros(0, dtype=bool)
    if np.any(undefined & tested):
        warnings.append(
            f"excluded {int(np.count_nonzero(undefined & tested))} candidates whose surface "
            "normal is undefined (opposite or degenerate faces meet there)"
        )
        tested &= ~undefined
    # where bodies overlap, part of the merged surface is inside the object: no finger gets there
    if np.any(inside & tested):
        warnings.append(
            f"excluded {int(np.count_nonzero(inside & tested))} candidates inside another body "
            "of the mesh (where its bodies overlap or touch)"
        )
        tested &= ~inside
    if unchecked:
        warnings.append(
            f"{unchecked} candidates near overlapping bodies were not checked for lying inside "
            "one (over the work budget)"
        )
    return _Candidates(ids, pts, nrm, tested, np.flatnonzero(tested))


@dataclass(frozen=True)
class _Closure:
    """The engine's verdicts spread over every candidate: feasible (C,) and margin (C,)."""

    feasible_mask: BoolArray
    margin: FloatArray
    warnings: tuple[str, ...]


def _closure_stage(
    info: MeshInfo,
    fp: FloatArray,
    fn: FloatArray,
    cand: _Candidates,
    contact: ContactModel,
    engine: tuple[Any, ...],
    seed: int,
    tol: Tolerances,
) -> tuple[NthFingerResult, _Closure]:
    """nth_finger on the tested candidates (its field ``fixed_points`` is the plan's
    ``contacts``); ``contact`` (the contact model, no frame) and ``engine`` (method, bases,
    selection), unchecked: checked here, once (:func:`checked_options`, nth_finger's own
    checks), and the arrays, already checked (snapped contacts, the mesh's candidates, centre
    and torque scale), go to nth_finger's trusted core."""
    method, bases, selection = engine
    opts = checked_options(contact, method=method, bases=bases, selection=selection)
    t_idx = cand.t_idx
    query = NthFingerQuery.of(
        fp,
        normalised_rows(fn),
        cand.pts[t_idx],
        normalised_rows(cand.nrm[t_idx]),
        info.center_of_mass,
        info.torque_scale,
        seed,
        opts,
    )
    try:
        fc = decide(query, tol=tol)
    except DegenerateContactsError as exc:
        raise DegenerateContactsError("contacts", exc.message, exc.rank) from exc
    feasible_mask = np.zeros(len(cand.pts), dtype=bool)
    feasible_mask[t_idx] = fc.feasible
    margin = np.zeros(len(cand.pts))
    margin[t_idx] = fc.margin
    warnings = []
    if fc.fixed_force_closure:
        warnings.append(
            "the fixed contacts are already force closure: every candidate completes it"
        )
    if fc.uncertified and fc.friction_model == "coulomb":
        warnings.append(
            f"{fc.uncertified} candidates with a positive conic margin failed the certificate "
            "check and count as not force closure"
        )
    elif fc.uncertified:
        warnings.append(f"{fc.uncertified} feasible candidates have no certificate basis")
    return fc, _Closure(feasible_mask, margin, tuple(warnings))


@dataclass(frozen=True)
class _Collisions:
    """Feasible candidates ``feas``, and of them the collision-free ``pool``; per candidate
    (C,) collision_free and clearance (metres); ``checked``: a finger or an obstacle given;
    with a hand, ``reached`` (C,): the feasible candidates the n-th finger reaches."""

    feas: IntArray
    pool: IntArray
    collision_free: BoolArray
    clearance: FloatArray
    checked: bool
    reached: BoolArray | None = None


def _collision_stage(
    tri: trimesh.Trimesh,
    fp: FloatArray,
    fn: FloatArray,
    cand: _Candidates,
    feasible_mask: BoolArray,
    req: _Options,
    warnings: list[str],
) -> _Collisions:
    """The finger model (or, without one, the contact points) against the object, the fixed
    fingers and the obstacles, for the feasible candidates only."""
    pts, nrm, finger, obs = cand.pts, cand.nrm, req.finger, req.obs
    feas = np.flatnonzero(feasible_mask)
    collision_free = np.ones(len(pts), dtype=bool)
    clearance = np.full(len(pts), np.inf)
    checked = finger is not None or bool(obs)
    if finger is not None and len(feas):
        report = check_fingers(tri, fp, fn, pts[feas], nrm[feas], finger, obs)
        collision_free[feas] = report.collision_free
        clearance[feas] = report.clearance
        warnings.extend(report.warnings)
    elif obs and len(feas):
        d = capsule_obstacle_distances(pts[feas], pts[feas], 0.0, obs)
        nearest = np.min(d, axis=1, initial=np.inf)
        collision_free[feas] = nearest >= 0.0
        clearance[feas] = nearest
    pool = feas[collision_free[feas]]
    return _Collisions(feas, pool, collision_free, clearance, checked)


def _hand_stage(
    info: MeshInfo,
    cand: _Candidates,
    feasible_mask: BoolArray,
    hand: HandPose,
    nth: str,
    req: _Options,
    warnings: list[str],
) -> tuple[_Collisions, dict[int, dict[str, float]]]:
    """The hand's n-th finger at the feasible candidates (:func:`planner.pipeline.hand.
    hand_reach`): collision free where reached and clear; the joints of each."""
    feas = np.flatnonzero(feasible_mask)
    reach = hand_reach(info, hand, nth, cand.pts[feas], cand.nrm[feas], req.obs, req.seed, warnings)
    collision_free = np.zeros(len(cand.pts), dtype=bool)
    reached = np.zeros(len(cand.pts), dtype=bool)
    clearance = np.full(len(cand.pts), np.inf)
    collision_free[feas] = reach.free
    reached[feas] = reach.reached
    clearance[feas] = reach.clearance
    joints = {
        int(i): reach.finger_joints(row, hand) for row, i in enumerate(feas) if reach.free[row]
    }
    pool = feas[reach.free]
    return _Collisions(feas, pool, collision_free, clearance, True, reached), joints


@dataclass(frozen=True)
class _Hold:
    """What the grasps must report they hold: the checked ``load`` and ``max_force`` (n,) N,
    the load acting at ``center`` (the mesh's centre of mass)."""

    load: Load | None
    max_force: FloatArray | None
    center: FloatArray

    @classmethod
    def checked(cls, load: Any, max_force: Any, rank_by: str, n: int, center: FloatArray) -> _Hold:
        """The plan's ``load`` and ``max_force`` for ``n`` contacts checked, and that
        ``rank_by="payload"`` has a ``max_force``."""
        checked_rank_by_payload(rank_by, max_force)
        return cls(checked_load_option(load), checked_max_force_option(max_force, n), center)

    @property
    def asked(self) -> bool:
        return self.load is not None or self.max_force is not None

    def of(
        self,
        fc: NthFingerResult,
        pts: FloatArray,
        nrm: FloatArray,
        load: bool,
        payload: bool,
        threads: int = 1,
    ) -> list[Holding]:
        """The grip force (``load``) and payload (``payload``) of each grasp of contacts
        ``pts`` (g, n, 3) with normals ``nrm`` (g, n, 3), under the plan's contact model (the
        payloads of all of them in one pass: :func:`planner.pipeline.holding.holdings`)."""
        contact = ContactModel(
            fc.friction,
            fc.cone_edges,
            fc.friction_model,  # type: ignore[arg-type]
            fc.torsional_friction,
        )
        unit = normalised_rows(nrm.reshape(-1, 3)).reshape(nrm.shape)  # (planner.payload's bits)
        return holdings(
            pts,
            unit,
            contact,
            self.center,
            self.load if load else None,
            self.max_force if payload else None,
            threads,
        )


def _grasps_of(fixed: FloatArray, nth: FloatArray) -> FloatArray:
    """(g, n, 3): the fixed contacts' rows (n - 1, 3) and each grasp's own (g, 3) after them."""
    g = len(nth)
    return np.concatenate([np.broadcast_to(fixed, (g, *fixed.shape)), nth[:, None, :]], axis=1)


def _ranking_stage(
    fp: FloatArray,
    fn: FloatArray,
    fc: NthFingerResult,
    cand: _Candidates,
    col: _Collisions,
    margin: FloatArray,
    req: _Options,
    warnings: list[str],
    tol: Tolerances,
    hold: _Hold,
) -> tuple[IntArray, FloatArray, FloatArray | None, int, list[Holding] | None]:
    """The top ``k`` of the collision-free feasible candidates by epsilon (branch-and-bound),
    by margin, or by payload (of the best :func:`payload_pool` by epsilon): their candidate
    positions, epsilons (Coulomb: the lower bounds, and the upper bounds; None when
    linearised), the number of hulls computed and, by payload, each one's payload."""
    pool, ids, k, n_threads = col.pool, cand.ids, req.k, req.n_threads
    if len(col.feas) == 0:
        warnings.append("no candidate completes force closure with the fixed contacts")
    elif len(pool) == 0:
        warnings.append("every force-closure candidate collides")
    rng = np.random.default_rng(req.seed)
    coulomb = fc.friction_model == "coulomb"
    gamma = fc.torsional_friction
    outer_fixed = outer_cand = None
    if coulomb:
        fixed_w, outer_fixed = coulomb_wrench_sets(
            fp, fn, fc.friction, fc.cone_edges, gamma, fc.center, fc.torque_scale
        )
        fixed_w, outer_fixed = fixed_w.reshape(-1, 6), outer_fixed.reshape(-1, 6)
    elif fc.fixed_wrenches is not None:
        fixed_w = fc.fixed_wrenches
    else:
        fixed_w = fc.contact.wrenches(fp, fn).reshape(-1, 6)
    if not len(pool):
        return np.zeros(0, dtype=np.intp), np.zeros(0), None, 0, None
    if coulomb:
        cand_w, outer_cand = coulomb_wrench_sets(
            cand.pts[pool],
            cand.nrm[pool],
            fc.friction,
            fc.cone_edges,
            gamma,
            fc.center,
            fc.torque_scale,
        )
    else:
        cand_w = fc.contact.wrenches(cand.pts[pool], cand.nrm[pool])
    cone_facets = (
        fc.fixed_cone.facets if fc.fixed_cone is not None and not coulomb else np.zeros((0, 6))
    )
    # OpenBLAS worker threads spin for a while after each product and would compete with
    # the qhull threads for the cores: keep BLAS single-threaded while ranking.
    held: list[Holding] | None = None
    with single_threaded_blas():
        if req.rank_by in ("epsilon", "payload"):
            depth = k if req.rank_by == "epsilon" else payload_pool(k)
            chosen, eps, n_hulls = top_by_epsilon(
                fixed_w, cone_facets, cand_w, ids[pool], depth, rng, n_threads, tol
            )
            if req.rank_by == "payload":
                at = pool[chosen]
                held = hold.of(
                    fc, _grasps_of(fp, cand.pts[at]), _grasps_of(fn, cand.nrm[at]), False, True
                )
                mass = np.array([h.payload for h in held], dtype=np.float64)
                order = rank_order_by(mass, eps, ids[at])[:k]
                chosen, eps, held = chosen[order], eps[order], [held[i] for i in order]
        else:
            chosen = rank_order(margin[pool], ids[pool])[:k]
            eps, _, _ = grasp_epsilons(
                fixed_w, cand_w[chosen], n_threads, executor=epsilon_executor(n_threads)
            )
            n_hulls = len(chosen)
        eps_up = None
        if outer_fixed is not None and outer_cand is not None:
            eps_up, _, _ = grasp_epsilons(
                outer_fixed, outer_cand[chosen], n_threads, executor=epsilon_executor(n_threads)
            )
            n_hulls += len(chosen)
    return pool[chosen], eps, eps_up, n_hulls, held


def _forces_stage(
    fp: FloatArray,
    fn: FloatArray,
    fc: NthFingerResult,
    cand: _Candidates,
    top: IntArray,
    hold: _Hold,
    held: list[Holding] | None,
    warnings: list[str],
    clock: Stopwatch,
    threads: int = 1,
) -> list[Holding] | None:
    """What each ranked candidate ``top`` holds: its grip force (with a load) and payload
    (with ``max_force``; already computed when ranked by it), the fixed contacts and the
    grasp's own together (the stage ``forces``, only when asked: other plans' timings keep
    their stages); None when neither is asked. :func:`_details_stage` puts them in the
    grasps (each built once)."""
    if not hold.asked:
        return None
    pts = _grasps_of(fp, cand.pts[top])
    nrm = _grasps_of(fn, cand.nrm[top])
    hs = hold.of(fc, pts, nrm, True, held is None, threads)
    if held is not None:
        hs = [
            Holding(h.grip_force, ranked.payload, ranked.payload_direction)
            for h, ranked in zip(hs, held, strict=True)
        ]
    warnings += holding_warnings("the grasps of", list(range(1, len(hs) + 1)), hs)
    clock.stage("forces")
    return hs


def _min_frictions(
    fc: NthFingerResult, pts: FloatArray, nrm: FloatArray, top: IntArray, tol: Tolerances
) -> FloatArray:
    """(len(top),) the smallest friction at which each ranked candidate completes force
    closure, under the request's friction law."""
    gamma = fc.torsional_friction
    if fc.friction_model == "coulomb" and len(top):
        assert fc.fixed_points is not None and fc.fixed_normals is not None
        mf = coulomb_min_friction_of(
            fc.fixed_points,
            fc.fixed_normals,
            pts[top],
            nrm[top],
            fc.friction,
            gamma,
            fc.center,
            fc.torque_scale,
            np.ones(len(top), dtype=bool),
        )
    elif fc.fixed_cone is not None and gamma > 0 and len(top):
        mf = prism_min_friction(
            fc.fixed_cone,
            pts[top],
            nrm[top],
            fc.friction,
            fc.cone_edges,
            gamma / fc.torque_scale,
            fc.center,
            fc.torque_scale,
            tol,
        )
    elif fc.fixed_cone is not None and len(top):
        mf = _min_friction(
            fc.fixed_cone,
            pts[top],
            nrm[top],
            fc.friction,
            fc.cone_edges,
            fc.center,
            fc.torque_scale,
            tol,
        )
    else:
        mf = np.zeros(len(top))
    return np.asarray(mf, dtype=np.float64)


_NOT_ASKED = Holding()


def _details_stage(
    fc: NthFingerResult,
    cand: _Candidates,
    col: _Collisions,
    margin: FloatArray,
    top: IntArray,
    eps: FloatArray,
    eps_up: FloatArray | None,
    tol: Tolerances,
    joints: Mapping[int, Mapping[str, float]] | None,
    warnings: list[str],
    holds: list[Holding] | None = None,
) -> list[Grasp]:
    """The ranked grasps: min friction, robustness (distance to the nearest tested
    non-feasible candidate, metres) and the certificate of each (a warning when the epsilon
    of some is null); what each holds from ``holds`` (:func:`_forces_stage`), if given."""
    ids, pts, nrm, t_idx = cand.ids, cand.pts, cand.nrm, cand.t_idx
    # position of each top candidate among the tested ones (the engine's arrays)
    where = np.searchsorted(t_idx, top)
    mf = _min_frictions(fc, pts, nrm, top, tol)
    bad = t_idx[~fc.feasible]
    if len(bad) and len(top):
        robust = cKDTree(pts[bad]).query(pts[top], k=1)[0]
    else:
        robust = np.full(len(top), np.inf)
    checked, joints = col.checked, joints or {}
    hs = holds if holds is not None else [_NOT_ASKED] * len(top)
    grasps = [
        Grasp(
            rank=r + 1,
            candidate=int(ids[i]),
            position=readonly(pts[i]),
            normal=readonly(nrm[i]),
            epsilon=max(float(eps[r]), 0.0) if math.isfinite(eps[r]) else math.nan,
            margin=float(margin[i]),
            min_friction=float(mf[r]),
            robustness=float(robust[r]),
            certificate=fc.coulomb_certificate(int(w))
            if fc.friction_model == "coulomb"
            else fc.certificate(int(w)),
            collision_free=bool(col.collision_free[i]) if checked else None,
            clearance=float(col.clearance[i]) if checked else None,
            epsilon_upper=None
            if eps_up is None
            else (max(float(eps_up[r]), 0.0) if math.isfinite(eps_up[r]) else math.nan),
            joints=MappingProxyType(dict(joints[int(i)])) if joints else None,
            grip_force=h.grip_force,
            payload=h.payload,
            payload_direction=h.payload_direction,
        )
        for r, (i, w, h) in enumerate(zip(top, where, hs, strict=True))
    ]
    if any(not math.isfinite(g.epsilon) for g in grasps):
        warnings.append("qhull failed on the hull of some ranked grasps: their epsilon is null")
    return grasps


def run_plan(
    mesh: MeshInfo | trimesh.Trimesh,
    params: PlanParams,
    *,
    hand: HandPose | None = None,
    hand_finger: str | None = None,
    threads: int | None = None,
    progress: Progress | None = None,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> PlanResult:
    """:func:`plan` of a request described as :class:`planner.PlanParams` (what the CLI, the
    REST service and its workers build); same result, same errors. With ``hand`` and
    ``hand_finger`` (the n-th finger's name) the params' contacts are not used: the hand's
    placed fingertips are the fixed contacts (``plan(..., hand=...)``)."""
    if not isinstance(params, PlanParams):
        raise InputError("params", f"expected a planner.PlanParams; got {type(params).__name__}")
    if (hand is None) != (hand_finger is None):
        raise InputError("hand_finger", "expected the n-th finger's name with a hand, only then")
    clock = Stopwatch(progress)
    info = as_mesh_info(mesh)
    clock.stage("mesh")
    p = params
    req = _checked_options(
        p.candidates, p.samples, p.top_k, p.rank_by, p.seed, threads, p.finger, p.obstacles
    )
    warnings = list(info.warnings)
    nth = str(hand_finger)
    given = p.contacts if hand is None else hand_contacts(info, hand, nth, p.snap_tolerance)
    fixed = _snap_stage(info, given, p.snap_tolerance, warnings)
    fp = np.array([c.position for c in fixed])
    fn = np.array([c.normal for c in fixed])
    hold = _Hold.checked(p.load, p.max_force, req.rank_by, len(fixed) + 1, info.center_of_mass)
    clock.stage("snap")
    cand = _candidate_stage(info, fp, req, warnings)
    clock.stage("candidates")
    engine = (p.method, p.bases, p.selection)
    fc, closure = _closure_stage(info, fp, fn, cand, p.contact, engine, req.seed, tol)
    warnings += closure.warnings
    clock.stage("force_closure")
    feasible, joints = closure.feasible_mask, dict[int, dict[str, float]]()
    if hand is None:
        col = _collision_stage(info.mesh, fp, fn, cand, feasible, req, warnings)
    else:
        col, joints = _hand_stage(info, cand, feasible, hand, nth, req, warnings)
    clock.stage("collisions")
    top, eps, eps_up, n_hulls, held = _ranking_stage(
        fp, fn, fc, cand, col, closure.margin, req, warnings, tol, hold
    )
    clock.stage("ranking")
    holds = _forces_stage(fp, fn, fc, cand, top, hold, held, warnings, clock, req.n_threads)
    ranked = (fc, cand, col, closure.margin, top, eps, eps_up, tol, joints, warnings)
    grasps = _details_stage(*ranked, holds)
    clock.stage("details")
    clock.finish()
    return PlanResult(
        fixed_contacts=fixed,
        fixed_force_closure=fc.fixed_force_closure,
        candidates_tested=len(cand.t_idx),
        feasible_count=len(col.feas),
        collision_free_count=len(col.pool) if col.checked else None,
        feasible=cand.ids[col.feas],
        grasps=tuple(grasps),
        center_of_mass=readonly(info.center_of_mass),
        torque_scale=float(info.torque_scale),
        friction=fc.friction,
        cone_edges=fc.cone_edges,
        method=fc.method,
        rank_by=req.rank_by,
        candidate_source=req.source,
        candidate_ids=cand.ids,
        candidate_points=cand.pts,
        candidate_normals=cand.nrm,
        tested=cand.tested,
        feasible_mask=closure.feasible_mask,
        margin=closure.margin,
        collision_free=col.collision_free,
        epsilon_hulls=n_hulls,
        timings_ms=MappingProxyType(clock.times),
        warnings=tuple(warnings),
        friction_model=fc.friction_model,
        torsional_friction=fc.torsional_friction,
        n_conic=fc.n_conic,
        reached=col.reached,
    )
