"""Whole grasps from nothing: n-finger force-closure synthesis on the exact n-th finger query.

The paper's algorithm places n-1 fingers at random and then finds every location of the n-th;
:func:`planner.nth_finger` answers the second half exactly. :func:`synthesize` builds whole
grasps on it. Every contact stands on a *candidate* (a mesh vertex, or a seeded surface sample)
that is collision-free on its own (the finger model against the object and the obstacles);
fingers of one grasp keep clear of each other.

Strategies
----------
``"random"``, the paper's protocol and our baseline: draw n-1 random fingers (collision-free,
clear of each other, not aligned), ask the exact n-th finger query where the last one can go,
and keep the best of its answers by Ferrari-Canny epsilon (one grasp per draw, none when no
location completes force closure).

``"guided"`` (default), ours:

1. *Promising starts.* Each candidate's friction cone has a support function ``h_c(u) = max_j
   u . w_cj`` over its primitive wrenches; the epsilon of a grasp ``S`` is ``min_u max_{c in S}
   h_c(u)`` over unit directions ``u`` (the distance from the origin to the boundary of the hull),
   so the same minimum over a fixed set of directions is an upper bound that costs a table
   look-up: a ``(candidates, directions)`` table of ``h`` (random directions, then facet
   normals of the hulls computed so far) makes thousands of random n-sets cheap to score. It
   rewards what one would ask for by hand (spread torque arms, opposing normals, rank 6 with
   room to spare) without weighting them. The best-scoring of 32 random sets is a start; it is
   then climbed on the bounds alone (each finger in turn to the candidate of the highest bound
   given the others, three rounds, no hull); a start that is not force closure then is
   repaired by one exact n-th finger query.
2. *Improvement moves, each an exact n-th finger query:* take finger ``i`` off and put it back at
   the best location the other n-1 allow (the exact query decides which candidates complete
   force closure, a branch-and-bound over the same support-function bounds finds the best of
   them by epsilon, exactly), moving only when epsilon rises. Fingers are visited in turn until
   none can improve: a local optimum in which every finger is where the others want it. Only
   candidates whose bound exceeds the current epsilon are asked, in decreasing order of the
   bound, so late moves are cheap. (With 3 fingers the other two never reach rank 6: the
   branch-and-bound over hulls alone, the classic test, answers instead.)
3. *Diversity:* grasps are kept pairwise more than ``min_separation`` apart (finger by finger,
   under the best matching of their contacts, :func:`grasp_distance`); when a grasp climbs to
   within that distance of a better one it is dropped. ``count`` grasps climb at a time, one
   move each in turn (once more than ``count`` are held, only those among the best ``count``
   keep climbing); a finished, dropped or outranked one makes room for the next start.

What each part is worth is measured by ``bench/synthesis.py`` (docs/benchmarks/synthesis.md).

What ends a search
------------------
Both strategies plan ``attempts`` draws or starts (default ``2 * count``). Given explicitly,
that is also the most they make. Not given, a search that holds fewer than ``count`` grasps
after them goes on with draws or starts never tried before (the guided ones taken as they are,
not climbed on the bounds, and climbed by exact moves only while they stay more than
``min_separation`` from every other held grasp, so each one that is force closure adds a grasp)
until it holds ``count``. When the free candidates make at most ``_ENUMERABLE`` sets of n (n-1
for random), those sets are listed (in a seeded order) and taken in turn, so a search can also
end because every set that could start it was tried: none is left (the same list is used when
random draws find no fingers clear of each other). Whatever the attempts, the search stops when
``time_budget_s`` runs out, read from ``clock`` (then with a warning: the answer depends on the
machine's speed, not only on the seed). :attr:`SynthesisResult.ended_by` says which of these
ended it, and a search that returns fewer than ``count`` grasps says why in a warning.

Each returned grasp carries its Ferrari-Canny L1 epsilon, the exact-test margin and a
certificate (:func:`planner.verify_certificate`) with one finger playing the n-th (any finger
of a force-closure grasp can, when the other n-1 reach rank 6), the smallest friction
coefficient at which the grasp still holds (the same at every finger), and its clearance.
"""

from __future__ import annotations

import itertools
import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
import trimesh
from scipy.optimize import linear_sum_assignment
from threadpoolctl import threadpool_limits

from planner._types import BoolArray, FloatArray, IntArray, readonly
from planner.closure.certificates import Certificate
from planner.closure.hull import JOGGLE_FIRST, convex_hull
from planner.closure.nth_finger import nth_finger
from planner.closure.quality import grasp_epsilons
from planner.closure.wrenches import primitive_wrenches
from planner.config import DEFAULT_TOLERANCES, Tolerances
from planner.errors import DegenerateContactsError, InputError
from planner.geometry.collision import (
    Box,
    FingerModel,
    Plane,
    check_fingers,
    finger_distances,
    obstacle_distances,
)
from planner.geometry.contacts import DUPLICATE_FRACTION
from planner.geometry.mesh import MeshInfo, as_mesh_info
from planner.limits import (
    CONE_EDGES,
    FRICTION,
    SAMPLES,
    SYNTH_ATTEMPTS,
    SYNTH_COUNT,
    SYNTH_FINGERS,
    SYNTH_TIME_BUDGET_S,
    THREADS,
)
from planner.pipeline.stopwatch import Progress, Stopwatch
from planner.validation import (
    bounded_float,
    bounded_int,
    checked_torsional_friction,
    choice,
    int_at_least,
    positive_float,
)

__all__ = [
    "FRICTION_MODELS",
    "GraspContact",
    "SynthesisResult",
    "SynthesizedGrasp",
    "grasp_distance",
    "synthesize",
]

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
#: random unit directions of the support-function table
_BASE_DIRECTIONS = 256
#: learned directions kept (facet normals of computed hulls), a ring buffer
_LEARNED_DIRECTIONS = 768
#: the table holds at most this many floats (it is (candidates, directions) float32)
_TABLE_FLOATS = 24_000_000
#: facet normals (nearest the origin) each hull teaches the search
_NEAREST_FACETS = 8
#: candidates next in line that receive carried-over facets after each hull
_TRANSPLANT_ROWS = 24
#: candidates per exact n-th finger query (a move asks them in decreasing order of the bound)
_QUERY_CHUNK = 4096
#: candidates next in line whose bounds along the others' facets are computed at once
_TIGHTEN_ROWS = 256
#: facets kept for carrying over within one branch-and-bound
_FACET_POOL = 64
#: climb only the grasps among the best ``count`` held
_FOCUS = True
#: rounds of climbing a start on the bounds alone
_PROXY_ROUNDS = 3
#: candidates a finger of a start may move to in one climbing step (a seeded sample beyond)
_PROXY_CANDIDATES = 2048
#: random sets scored per start
_SETS_PER_START = 32
#: starts made per batch
_START_BATCH = 16
#: significant digits kept when comparing epsilons (ties then break by candidate index)
_RANK_DIGITS = 12
#: relative rise of epsilon that counts as an improvement
_RISE = 1e-8
#: bisection steps of the minimum friction (precision friction / 2**steps)
_FRICTION_STEPS = 12
#: consecutive random sets whose fingers collide before the search gives up
_MAX_REJECTED = 20_000
#: seconds kept back from the budget per requested grasp for its details
_DETAIL_RESERVE_S = 0.02
#: the search beyond the planned attempts lists every set of free candidates (and can then say
#: when none is left) when there are at most this many
_ENUMERABLE = 400_000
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


@dataclass(frozen=True)
class SynthesizedGrasp:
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

    def to_dict(self) -> dict[str, Any]:
        return {
            "rank": self.rank,
            "contacts": [c.to_dict() for c in self.contacts],
            "epsilon": float(self.epsilon),
            "margin": float(self.margin),
            "min_friction": float(self.min_friction),
            "clearance": _finite_or_none(self.clearance),
            "collision_free": self.collision_free,
            "certificate": {"finger": self.certificate_finger, **self.certificate.to_dict()},
        }

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> SynthesizedGrasp:
        """The grasp of its :meth:`to_dict` document, whose ``to_dict`` is that document again
        (a null ``clearance`` is ``inf`` when checked, ``collision_free`` not null, and None
        otherwise; the certificate's ``candidate`` is its finger's candidate)."""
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
            from_json=True,
        )


def _finite_or_none(value: float | None) -> float | None:
    return float(value) if value is not None and math.isfinite(value) else None


# ----------------------------------------------------------------------------------------------
# distances between grasps


def _bottleneck_within(a: FloatArray, b: FloatArray, distance: float) -> bool:
    """Whether some matching of the contacts ``a`` (n, 3) to ``b`` (n, 3) moves every contact by
    at most ``distance`` metres (a perfect matching in the graph of pairs within it)."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    far = (d > distance).astype(np.float64)
    rows, cols = linear_sum_assignment(far)
    return bool(far[rows, cols].sum() == 0.0)


def grasp_distance(a: Any, b: Any) -> float:
    """Distance between two grasps of n contacts: the smallest, over the matchings of their
    contacts, of the largest distance between matched contacts (a bottleneck matching).

    Parameters
    ----------
    a, b : (n, 3) float, metres
        Contact positions (their order does not matter).

    Returns
    -------
    float, metres
        ``grasp_distance(a, b) <= d`` iff every contact of ``a`` can be paired with its own
        contact of ``b`` at most ``d`` away.
    """
    pa = np.asarray(a, dtype=np.float64)
    pb = np.asarray(b, dtype=np.float64)
    if pa.ndim != 2 or pa.shape[1] != 3 or pa.shape != pb.shape:
        raise InputError("grasps", f"expected two (n, 3) arrays; got {pa.shape} and {pb.shape}")
    d = np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2)
    values = np.unique(d)
    lo, hi = 0, len(values) - 1  # the answer is one of the pairwise distances
    while lo < hi:
        mid = (lo + hi) // 2
        if _bottleneck_within(pa, pb, float(values[mid])):
            hi = mid
        else:
            lo = mid + 1
    return float(values[lo])


# ----------------------------------------------------------------------------------------------
# the search


def _hull(points: FloatArray) -> FloatArray | None:
    """(F, 7) float: the facets ``(unit normal, offset)`` of the hull of ``points`` (6D, joggled),
    ``normal . x + offset <= 0`` inside; None when qhull fails."""
    hull = convex_hull(points, JOGGLE_FIRST).result
    return None if hull is None else np.asarray(hull.equations)


def _front(alive: BoolArray, ub: FloatArray, ids: IntArray, k: int) -> IntArray:
    """The first ``k`` alive rows by bound (descending), ties by id: the same rows as a full
    sort gives (every row tied with the k-th is sorted too), without sorting the rest."""
    live = np.flatnonzero(alive)
    if len(live) > k:
        kth = np.partition(-ub[live], k - 1)[k - 1]
        live = live[-ub[live] <= kth]
    return np.asarray(live[np.lexsort((ids[live], -ub[live]))][:k], dtype=np.intp)


def _moving_only(facets: IntArray | None) -> IntArray:
    """The facets (f, 6) with at least one vertex of the finger being placed (id < 0)."""
    if facets is None or len(facets) == 0:
        return np.zeros((0, 6), dtype=np.intp)
    facets = np.asarray(facets, dtype=np.intp).reshape(-1, 6)
    return facets[(facets < 0).any(axis=1)]


def _stacked_ids(facets: IntArray, others: IntArray, cand: int, m: int) -> IntArray:
    """Facets (k, 6) of a hull of ``(others' wrenches, cand's wrenches)`` as flat wrench ids
    (``row * m + edge``); padding rows dropped."""
    f = facets[(facets >= 0).all(axis=1)]
    n_fixed = len(others) * m
    rows = np.where(f < n_fixed, others[np.minimum(f, n_fixed - 1) // m], cand)
    edges = np.where(f < n_fixed, f % m, f - n_fixed)
    return np.asarray(rows * m + edges, dtype=np.intp)


def _row_ids(sets: IntArray, facets: IntArray, m: int) -> IntArray:
    """Facets (U, k, 6) of hulls of whole sets (U, n) as flat wrench ids (``row * m + edge``)."""
    safe = np.maximum(facets, 0)
    rows = np.take_along_axis(sets[:, None, :], (safe // m).reshape(len(sets), 1, -1), axis=2)
    return np.asarray(rows.reshape(facets.shape) * m + safe % m, dtype=np.intp)


def _rank_key(value: float) -> float:
    """``value`` rounded to ``_RANK_DIGITS`` significant digits."""
    if not math.isfinite(value) or value == 0.0:
        return value
    mag = math.floor(math.log10(abs(value)))
    scale = 10.0 ** (_RANK_DIGITS - 1 - mag)
    return round(value * scale) / scale


@dataclass(eq=False)
class _Grasp:
    """A force-closure grasp held by the search (mutable: moves change it)."""

    idx: IntArray  # (n,) candidate positions (rows of the search's arrays)
    eps: float
    stable: set[int] = field(default_factory=set)  # fingers no move can improve
    turn: int = 0  # the next finger to try
    last: int = -1  # the finger placed last
    alive: bool = True
    facets: IntArray = field(default_factory=lambda: np.zeros((0, 6), dtype=np.intp))
    # a move that would bring it within the separation of another held grasp is not made (the
    # grasps started beyond the planned attempts: each stays a grasp of its own)
    keep_apart: bool = False


class _OutOfTime(Exception):
    pass


class _Search:
    """State shared by the strategies: candidates, their wrenches, the support-function table
    of the bounds, collision data, the clock and the counters."""

    def __init__(
        self,
        pts: FloatArray,
        nrm: FloatArray,
        ids: IntArray,
        clear_of_obstacles: BoolArray,
        mesh: trimesh.Trimesh,
        *,
        fingers: int,
        friction: float,
        cone_edges: int,
        center: FloatArray,
        torque_scale: float,
        finger: FingerModel | None,
        keep_out: float,
        separation: float,
        rng: np.random.Generator,
        threads: int,
        executor: ThreadPoolExecutor | None,
        deadline: float,
        tol: Tolerances,
        model: dict[str, Any],
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.pts, self.nrm, self.ids = pts, nrm, ids
        self.mesh = mesh
        self.clear_of_obstacles = clear_of_obstacles
        # the finger against the object, checked when first needed (fcl, ~20 us a candidate):
        # 1 free, 0 collides, -1 not checked yet
        self.object_state = np.full(len(pts), 1 if finger is None else -1, dtype=np.int8)
        self.n = fingers
        self.mu, self.m = friction, cone_edges
        self.center, self.rho = center, torque_scale
        self.finger, self.keep_out, self.sep = finger, keep_out, separation
        self.rng, self.threads, self.executor = rng, threads, executor
        self.deadline, self.tol, self.model = deadline, tol, model
        self.clock = clock
        self.out_of_time = False
        self.queries = 0
        self.hulls = 0
        self.wrenches = primitive_wrenches(
            pts, nrm, friction, cone_edges, center, torque_scale, model["torsional_friction"]
        )
        # generators per candidate: m, or 2 m for soft fingers (the wrenches' rows)
        self.g = self.wrenches.shape[1]
        scale = max(1.0, float(np.abs(self.wrenches).max(initial=0.0)))
        # bounds from the float32 table are padded by far more than its rounding; bounds in
        # float64 by more than qhull's joggle (~1e-11) but less than an improvement (_RISE)
        self.slack32, self.slack64 = 1e-5 * scale, 1e-10 * scale
        n_cand = len(pts)
        width = _BASE_DIRECTIONS + _LEARNED_DIRECTIONS
        width = max(_BASE_DIRECTIONS, min(width, _TABLE_FLOATS // max(n_cand, 1)))
        self.dirs = np.zeros((width, 6))
        base = rng.standard_normal((_BASE_DIRECTIONS, 6))
        self.dirs[:_BASE_DIRECTIONS] = base / np.linalg.norm(base, axis=1, keepdims=True)
        self.table = np.zeros((n_cand, width), dtype=np.float32)
        self.table[:, :_BASE_DIRECTIONS] = self._support(self.dirs[:_BASE_DIRECTIONS])
        self.n_dirs = _BASE_DIRECTIONS
        self.next_slot = _BASE_DIRECTIONS
        self.pending: list[FloatArray] = []
        self.held: list[_Grasp] = []
        self.made = 0
        # the start sets (sorted rows) tried so far, so that the search beyond the planned
        # attempts never repeats one
        self.tried: set[tuple[int, ...]] = set()
        # set by the search when it can say why it ended early ("crowded", "exhausted"), and
        # then how many sets it listed (for "exhausted")
        self.ended = ""
        self.listed = 0
        self.t0 = clock()
        self.to_count: float | None = None

    # -- clock ----------------------------------------------------------------------------------

    def tick(self) -> None:
        if self.clock() > self.deadline:
            self.out_of_time = True
            raise _OutOfTime

    # -- bounds ---------------------------------------------------------------------------------

    def _support(self, dirs: FloatArray) -> FloatArray:
        """(C, len(dirs)) float: ``max_j w_cj . u`` per candidate and direction."""
        n_cand = len(self.wrenches)
        out = np.empty((n_cand, len(dirs)))
        step = max(1, 2_000_000 // max(1, self.g * len(dirs)))
        for s in range(0, n_cand, step):
            part = self.wrenches[s : s + step]
            prod = part.reshape(-1, 6) @ dirs.T  # one 2D product: (rows * m, d)
            out[s : s + len(part)] = prod.reshape(len(part), self.g, -1).max(axis=1)
        return out

    def learn(self, normals: FloatArray) -> None:
        """Queue unit directions (facet normals of computed hulls) for the table; they enter it
        (a ring buffer after the random base directions) at the next :meth:`flush`."""
        if len(self.dirs) > _BASE_DIRECTIONS and len(normals):
            self.pending.extend(np.asarray(normals, dtype=np.float64))

    def flush(self) -> None:
        """Put the queued directions into the table: one pass over every candidate's wrenches
        for all of them (a pass per hull costs ~10 ms with 50,000 candidates)."""
        width = len(self.dirs)
        room = width - _BASE_DIRECTIONS
        queued = self.pending[-room:] if room > 0 else []
        self.pending = []
        if not queued:
            return
        cols = []
        for u in queued:
            slot = self.next_slot
            self.dirs[slot] = u
            cols.append(slot)
            self.next_slot = slot + 1 if slot + 1 < width else _BASE_DIRECTIONS
            self.n_dirs = max(self.n_dirs, slot + 1)
        cols_arr = np.array(cols)
        self.table[:, cols_arr] = self._support(self.dirs[cols_arr])

    def set_bounds(self, sets: IntArray, base_only: bool = False) -> FloatArray:
        """(U,) float: upper bounds of the epsilon of whole sets of candidates (U, n)."""
        if not base_only:
            self.flush()
        nd = _BASE_DIRECTIONS if base_only else self.n_dirs
        out = np.empty(len(sets))
        step = max(1, 4_000_000 // max(1, sets.shape[1] * nd))
        for s in range(0, len(sets), step):
            part = sets[s : s + step]
            out[s : s + len(part)] = self.table[part, :nd].max(axis=1).min(axis=1)
        return out + self.slack32

    def completion_bounds(self, others: IntArray, cands: IntArray, ceiling: float) -> FloatArray:
        """(len(cands),) float: upper bounds of the epsilon of ``others`` plus each candidate,
        from the table's directions along which ``others`` reach at most ``ceiling`` (``inf``
        where no direction is left)."""
        self.flush()
        nd = self.n_dirs
        h_others = self.table[others, :nd].max(axis=0)
        low = h_others <= ceiling
        if not low.any():
            return np.full(len(cands), np.inf)
        out = np.empty(len(cands))
        step = max(1, 4_000_000 // nd)
        for s in range(0, len(cands), step):
            part = cands[s : s + step]
            rows = self.table[part, :nd]
            if not low.all():
                rows = rows[:, low]
            out[s : s + len(part)] = np.maximum(rows, h_others[low]).min(axis=1)
        return out + self.slack32

    # -- collisions -----------------------------------------------------------------------------

    @property
    def free(self) -> BoolArray:
        """(C,) bool: candidates where a finger may be free on its own (clear of the obstacles,
        and not known to collide with the object)."""
        return np.asarray(self.clear_of_obstacles & (self.object_state != 0))

    @property
    def pool(self) -> IntArray:
        return np.flatnonzero(self.free)

    def object_free(self, rows: IntArray) -> BoolArray:
        """(len(rows),) bool: the finger on each candidate is clear of the object (apart from its
        contact); checked once per candidate."""
        rows = np.asarray(rows, dtype=np.intp)
        todo = np.unique(rows[self.object_state[rows] < 0])
        if len(todo):
            assert self.finger is not None
            report = check_fingers(
                self.mesh,
                np.zeros((0, 3)),
                np.zeros((0, 3)),
                self.pts[todo],
                self.nrm[todo],
                self.finger,
            )
            self.object_state[todo] = report.object_ok.astype(np.int8)
        return np.asarray(self.object_state[rows] == 1)

    def allowed(self, others: IntArray) -> BoolArray:
        """(C,) bool: candidates where a finger may be free on its own and whose contact is far
        enough from ``others``' contacts (see :meth:`clear_of` for their fingers)."""
        mask = self.free.copy()
        for o in others:
            mask &= np.linalg.norm(self.pts - self.pts[o], axis=1) >= self.keep_out
        return mask

    def clear_of(self, others: IntArray, cands: IntArray) -> BoolArray:
        """(len(cands),) bool: the finger on each candidate is clear of ``others``' fingers."""
        if self.finger is None or len(cands) == 0:
            return np.ones(len(cands), dtype=bool)
        d = finger_distances(
            self.pts[cands], self.nrm[cands], self.pts[others], self.nrm[others], self.finger
        )
        return np.asarray(d.min(axis=1) >= self.finger.clearance)

    def set_clear(self, idx: IntArray) -> bool:
        """The fingers of one set are each free on their own, their contacts far enough apart
        and the fingers clear of each other."""
        if not self.object_free(idx).all():
            return False
        p = self.pts[idx]
        gap = np.linalg.norm(p[:, None] - p[None], axis=2)
        np.fill_diagonal(gap, np.inf)
        if gap.min() < self.keep_out:
            return False
        if self.finger is not None:
            d = finger_distances(p, self.nrm[idx], p, self.nrm[idx], self.finger)
            np.fill_diagonal(d, np.inf)
            return bool(d.min() >= self.finger.clearance)
        return True

    # -- exact pieces ---------------------------------------------------------------------------

    def epsilons(self, sets: IntArray) -> tuple[FloatArray, IntArray]:
        """Epsilon of whole sets (U, n) of candidates (one hull each; learns directions).

        Returns the (U,) epsilons and the (U, k, 6) flat wrench ids (``row * m + edge``) of each
        hull's facets nearest the origin (-1 as padding)."""
        self.tick()
        w = self.wrenches[sets].reshape(len(sets), -1, 6)
        eps, normals, facets = grasp_epsilons(
            np.zeros((0, 6)), w, self.threads, _NEAREST_FACETS, executor=self.executor
        )
        self.hulls += len(sets)
        self._learn_from(normals)
        return eps, np.where(facets >= 0, _row_ids(sets, facets, self.g), -1)

    def _learn_from(self, normals: FloatArray) -> FloatArray:
        """The valid facet normals among ``normals`` (U, k, 6); the two nearest of each hull go
        into the shared table."""
        flat = normals.reshape(-1, 6)
        flat = flat[np.linalg.norm(flat, axis=1) > 0.5]
        nearest = normals[:, :2].reshape(-1, 6)
        self.learn(nearest[np.linalg.norm(nearest, axis=1) > 0.5])
        return flat

    def best_completion(
        self, others: IntArray, incumbent: float, seed_facets: IntArray | None = None
    ) -> tuple[int, float, IntArray] | None:
        """The best location, by epsilon, of one more finger given ``others`` (k,): an exact
        n-th finger query over the allowed candidates that could beat ``incumbent``, then a
        branch-and-bound over the feasible ones. ``seed_facets`` (f, 6): facets of a known hull
        (flat wrench ids, ``-1 - edge`` for the finger being placed) that tighten the bounds of
        its neighbours. Returns the candidate, its epsilon and its hull's nearest facets (flat
        ids), or None when no candidate beats ``incumbent``."""
        self.tick()
        mask = self.allowed(others)
        cands = np.flatnonzero(mask)
        if len(cands) == 0:
            return None
        threshold = incumbent + max(_RISE * abs(incumbent), self.tol.strict)
        ub = self.completion_bounds(others, cands, math.inf)
        keep = ub > threshold
        cands, ub = cands[keep], ub[keep]
        keep = self.clear_of(others, cands)
        cands, ub = cands[keep], ub[keep]
        if len(cands) == 0:
            return None
        self.queries += 1
        fixed_w = self.wrenches[others].reshape(-1, 6)
        hull = _hull(fixed_w)
        own = np.zeros((0, 6)) if hull is None else hull[:, :-1]
        if hull is not None and float(hull[:, -1].max()) < -self.tol.strict:
            # the others are force closure already: every candidate completes it (the exact
            # query would say so after certifying every one of them)
            return self._top1(others, cands, ub, threshold, seed_facets, own)
        # the exact query in chunks, in decreasing order of the bound: a chunk whose bounds
        # cannot beat the best found so far ends it (with many candidates, most are never
        # asked); each chunk's feasible candidates go through the branch-and-bound
        order = np.lexsort((self.ids[cands], -ub))
        cands, ub = cands[order], ub[order]
        best: tuple[int, float, IntArray] | None = None
        floor = threshold
        extra: FloatArray | None = None
        for start in range(0, len(cands), _QUERY_CHUNK):
            if ub[start] <= floor:
                break
            self.tick()
            part = cands[start : start + _QUERY_CHUNK]
            try:
                res = nth_finger(
                    self.pts[others],
                    self.nrm[others],
                    self.pts[part],
                    self.nrm[part],
                    friction=self.mu,
                    cone_edges=self.m,
                    center=self.center,
                    torque_scale=self.rho,
                    certify=False,
                    tol=self.tol,
                    **self.model,
                )
            except DegenerateContactsError:
                # the others do not reach rank 6 (always so for two contacts: nothing they
                # push makes a torque about the line through them), so the engine cannot
                # answer; the branch-and-bound over hulls alone (the classic test) still finds
                # the best exactly
                self.queries -= 1
                return self._top1(others, cands, ub, threshold, seed_facets, own)
            if extra is None:
                cone = res.fixed_cone
                extra = own if cone is None else np.vstack([own, cone.facets])
            feas = res.feasible
            if not feas.any():
                continue
            part_ub = ub[start : start + _QUERY_CHUNK][feas]
            found = self._top1(others, part[feas], part_ub, floor, seed_facets, extra)
            if found is not None:
                best, floor = found, found[1]
        return best

    def _bounds_along(
        self, fixed_w: FloatArray, cands: IntArray, dirs: FloatArray, ceiling: float
    ) -> FloatArray:
        """Bounds of ``fixed + c`` along extra unit directions ``dirs`` (d, 6), those along which
        the fixed wrenches reach at most ``ceiling`` (the others cannot lower a bound that is
        already below it; ``inf`` where none is left)."""
        dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
        h_fixed = (fixed_w @ dirs.T).max(axis=0)
        low = h_fixed <= ceiling
        dirs, h_fixed = dirs[low], h_fixed[low]
        if len(dirs) == 0:
            return np.full(len(cands), np.inf)
        out = np.empty(len(cands))
        step = max(1, 2_000_000 // max(1, self.g * len(dirs)))
        for s in range(0, len(cands), step):
            part = cands[s : s + step]
            prod = self.wrenches[part].reshape(-1, 6) @ dirs.T
            h = prod.reshape(len(part), self.g, -1).max(axis=1)
            out[s : s + len(part)] = np.maximum(h, h_fixed).min(axis=1)
        return out + self.slack64

    def _transplanted(self, fixed_w: FloatArray, cands: IntArray, facets: IntArray) -> FloatArray:
        """Bounds of ``fixed + c`` from known facets (f, 6) carried over to each candidate.

        A facet of another hull through some fixed wrenches and the placed finger's edge
        wrenches ``j`` (ids ``-1 - j``) becomes, for candidate ``c``, the hyperplane through the
        same fixed wrenches and ``c``'s edge wrenches ``j``: for neighbouring candidates nearly
        the facet that limits them, so its support value is a tight bound (any unit direction
        gives a valid one)."""
        out = np.full(len(cands), np.inf)
        if len(facets) == 0 or len(cands) == 0:
            return out
        flat_w = self.wrenches.reshape(-1, 6)
        moving = facets < 0
        fixed_part = flat_w[np.where(moving, 0, facets)]  # (f, 6, 6)
        edge = np.where(moving, -facets - 1, 0)
        own = self.wrenches[cands][:, edge]  # (r, f, 6, 6)
        pts = np.where(moving[None, :, :, None], own, fixed_part[None])
        # the hyperplane through the 6 points: pts . x = 1 (a tiny ridge for the systems of
        # coplanar points, 4 edges of one cone; a system still singular gives no bound)
        ridge = 1e-12 * max(1.0, float(np.abs(pts).max())) * np.eye(6)
        ones = np.ones(6)
        with np.errstate(all="ignore"):
            try:
                normal = np.linalg.solve(pts + ridge, ones[..., None])[..., 0]
            except np.linalg.LinAlgError:
                normal = np.full(pts.shape[:3], np.nan)
                for r, f in np.ndindex(*pts.shape[:2]):
                    try:
                        normal[r, f] = np.linalg.solve(pts[r, f] + ridge, ones)
                    except np.linalg.LinAlgError:
                        continue
        length = np.linalg.norm(normal, axis=2, keepdims=True)
        ok = np.isfinite(length[..., 0]) & (length[..., 0] > 0)
        u = np.where(ok[..., None], normal / np.where(ok[..., None], length, 1.0), 0.0)
        h_fixed = np.einsum("rfd,nd->rfn", u, fixed_w).max(axis=2)
        h_cand = np.einsum("rfd,rjd->rfj", u, self.wrenches[cands]).max(axis=2)
        value = np.where(ok, np.maximum(h_fixed, h_cand), np.inf).min(axis=1)
        return np.asarray(value + self.slack64, dtype=np.float64)

    def _top1(
        self,
        others: IntArray,
        cands: IntArray,
        ub: FloatArray,
        threshold: float,
        seed_facets: IntArray | None,
        extra: FloatArray,
    ) -> tuple[int, float, IntArray] | None:
        """The candidate of highest epsilon above ``threshold`` (ties: lowest id), exactly:
        hulls in decreasing order of the bound, each teaching its facets to the bounds (as
        directions, and carried over to the candidates next in line), until the best found is
        at least every remaining bound. The bounds along ``extra`` directions (the facets of
        the others' hull and cone) are applied to the candidates as they come near the front
        (with many candidates most never do)."""
        fixed_w = self.wrenches[others].reshape(-1, 6)
        n_fixed = len(fixed_w)
        ids = self.ids[cands]
        best_eps, best_key, best = -math.inf, -math.inf, -1
        best_facets = np.zeros((0, 6), dtype=np.intp)
        pool = _moving_only(seed_facets)
        given = np.zeros(len(cands), dtype=np.intp)  # facets of the pool each row has had
        tight = np.zeros(len(cands), dtype=bool)  # bounded along ``extra`` already
        alive = ub > threshold
        batch = self.threads if self.executor is not None else 1
        while alive.any():
            self.tick()
            order = _front(alive, ub, ids, _TIGHTEN_ROWS)
            # the rows next in line: their fingers checked against the object (once per
            # candidate, only for those that come this far), and the facets they have not had
            rows = order[:_TRANSPLANT_ROWS]
            hit = ~self.object_free(cands[rows])
            if hit.any():
                alive[rows[hit]] = False
                continue
            if not tight[rows].all():
                near = order[:_TIGHTEN_ROWS]
                near = near[~tight[near]]
                bound = self._bounds_along(fixed_w, cands[near], extra, float(ub[near].max()))
                ub[near] = np.minimum(ub[near], bound)
                tight[near] = True
                alive &= ub > max(threshold, best_eps)
                continue
            for start in np.unique(given[rows]):
                if start >= len(pool):
                    continue
                part = rows[given[rows] == start]
                ub[part] = np.minimum(
                    ub[part], self._transplanted(fixed_w, cands[part], pool[start:])
                )
                given[part] = len(pool)
            alive &= ub > max(threshold, best_eps)
            pick = _front(alive, ub, ids, batch)
            if len(pick) == 0:
                break
            if given[pick].min() < len(pool) or not tight[pick].all():
                continue  # a row moved up without its bounds: give them first
            eps, normals, facets = grasp_epsilons(
                fixed_w,
                self.wrenches[cands[pick]],
                self.threads,
                _NEAREST_FACETS,
                executor=self.executor,
            )
            self.hulls += len(pick)
            alive[pick] = False
            for p, e, f in zip(pick, eps, facets, strict=True):
                if not (math.isfinite(e) and e > threshold):
                    continue
                key = _rank_key(float(e))
                if key > best_key or (key == best_key and ids[p] < ids[best]):
                    best_eps, best_key, best = float(e), key, int(p)
                    best_facets = _stacked_ids(f, others, int(cands[p]), self.g)
            learned = self._learn_from(normals)
            live = np.flatnonzero(alive)
            if len(live) and len(learned):
                bound = self._bounds_along(fixed_w, cands[live], learned, float(ub[live].max()))
                ub[live] = np.minimum(ub[live], bound)
            new = self._facet_ids(facets, others, n_fixed)
            pool = np.vstack([pool, _moving_only(new)])[-_FACET_POOL:]
            given = np.minimum(given, len(pool))
            alive &= ub > max(threshold, best_eps)
        if best < 0:
            return None
        return int(cands[best]), best_eps, best_facets

    def _facet_ids(self, facets: IntArray, others: IntArray, n_fixed: int) -> IntArray:
        """Hull facets ((h, F, 6) row indices into the fixed rows, then the candidate's) as
        ids of the pool: a fixed row as ``finger * m + edge``, a candidate's row ``j`` as
        ``-1 - j``; facets padded with -1 are dropped."""
        f = facets.reshape(-1, 6)
        f = f[(f >= 0).all(axis=1)]
        safe = np.minimum(f, n_fixed - 1)
        return np.asarray(
            np.where(
                f < n_fixed, others[safe // self.g] * self.g + safe % self.g, -1 - (f - n_fixed)
            ),
            dtype=np.intp,
        )

    # -- held grasps ----------------------------------------------------------------------------

    def close(self, a: IntArray, b: IntArray) -> bool:
        pa, pb = self.pts[a], self.pts[b]
        if np.linalg.norm(pa.mean(axis=0) - pb.mean(axis=0)) > self.sep:
            return False  # matched contacts within sep have centroids within sep
        return _bottleneck_within(pa, pb, self.sep)

    def hold(self, g: _Grasp) -> bool:
        """Keep ``g`` unless a better held grasp is within the separation; drop the worse ones
        within it. Held grasps stay pairwise more than the separation apart."""
        key = _rank_key(g.eps)
        near = [h for h in self.held if h is not g and self.close(g.idx, h.idx)]
        for h in near:
            if _rank_key(h.eps) >= key:
                g.alive = False
                if g in self.held:
                    self.held.remove(g)
                return False
        for h in near:
            h.alive = False
            self.held.remove(h)
        if g not in self.held:
            self.held.append(g)
        g.alive = True
        return True

    def note_count(self, count: int) -> None:
        if self.to_count is None and len(self.held) >= count:
            self.to_count = (self.clock() - self.t0) * 1e3

    # -- sampling -------------------------------------------------------------------------------

    def random_sets(self, size: int, k: int) -> IntArray:
        """Up to ``size`` random sets of ``k`` distinct free candidates whose contacts are at
        least the keep-out apart (finger clearance is checked later, per set)."""
        pool = self.pool
        if len(pool) < k:
            return np.zeros((0, k), dtype=np.intp)
        draw = pool[
            np.argsort(self.rng.random((size, len(pool))), axis=1)[:, :k]
            if len(pool) <= 4 * k
            else self.rng.integers(0, len(pool), (size, k))
        ]
        ok = np.ones(len(draw), dtype=bool)
        for a in range(k):
            for b in range(a + 1, k):
                gap = np.linalg.norm(self.pts[draw[:, a]] - self.pts[draw[:, b]], axis=1)
                ok &= (draw[:, a] != draw[:, b]) & (gap >= self.keep_out)
        return np.asarray(draw[ok], dtype=np.intp)


# ----------------------------------------------------------------------------------------------
# strategies


def _run_random(s: _Search, count: int, attempts: int, keep_going: bool) -> list[str]:
    """The paper's protocol: random non-aligned n-1 fingers, then the exact n-th; beyond the
    ``attempts`` draws (``keep_going``) new sets of n-1 while fewer than ``count`` are held."""
    buffer = np.zeros((0, s.n - 1), dtype=np.intp)
    rejected = 0
    more: _MoreStarts | None = None
    listed_only = False  # random draws found nothing clear: the sets come from the list
    while True:
        planned = s.made < attempts
        if not planned and not (keep_going and len(s.held) < count):
            return []
        s.tick()
        if len(buffer) == 0:
            if planned and not listed_only:
                buffer = s.random_sets(64, s.n - 1)
            else:
                more = more or _MoreStarts(s, s.n - 1)
                buffer = more.take(64)
                if len(buffer) == 0 and more.exhaustive:
                    s.ended, s.listed = "exhausted", more.total
                    return []
        if len(buffer) and s.set_clear(buffer[0]):
            others, buffer = buffer[0], buffer[1:]
            rejected = 0
        else:
            buffer = buffer[1:]
            rejected += 1
            if rejected >= _MAX_REJECTED:
                more = more or _MoreStarts(s, s.n - 1)
                if not more.exhaustive:
                    s.ended = "crowded"
                    return [_crowded(s, s.n - 1)]
                listed_only, rejected = True, 0
            continue
        s.made += 1
        s.tried.add(_key(others))
        found = s.best_completion(others, 0.0)
        if found is None:
            continue
        c, eps, facets = found
        s.hold(_Grasp(idx=np.append(others, c), eps=eps, last=s.n - 1, facets=facets))
        s.note_count(count)


def _key(idx: IntArray) -> tuple[int, ...]:
    """A set of candidate rows as the key of :attr:`_Search.tried` (sorted)."""
    return tuple(sorted(int(i) for i in idx))


def _clear_sets(s: _Search, pool: IntArray, k: int) -> IntArray:
    """(U, k) int: every set of ``k`` rows of ``pool`` (ascending) whose contacts are pairwise
    at least the keep-out apart, each row sorted, in lexicographic order."""
    total = math.comb(len(pool), k)
    flat = itertools.chain.from_iterable(itertools.combinations(range(len(pool)), k))
    sets = pool[np.fromiter(flat, dtype=np.intp, count=total * k).reshape(total, k)]
    ok = np.ones(total, dtype=bool)
    for a in range(k):
        for b in range(a + 1, k):
            gap = np.linalg.norm(s.pts[sets[:, a]] - s.pts[sets[:, b]], axis=1)
            ok &= gap >= s.keep_out
    return np.asarray(sets[ok], dtype=np.intp)


class _MoreStarts:
    """Sets of ``k`` candidates for the search beyond the planned attempts, none tried before.

    When the free candidates make at most :data:`_ENUMERABLE` sets of ``k``, every set whose
    contacts keep the keep-out apart is listed once (in a seeded order) and taken in turn: when
    the list is used up, every set that could start the search has been tried (the others have
    a finger that collides or contacts too close) and :attr:`exhaustive` lets the search say
    that none is left. With more, seeded random draws skip the sets already tried."""

    def __init__(self, s: _Search, k: int) -> None:
        self.s, self.k = s, k
        self.listed: IntArray | None = None
        self.next = 0
        self.total = 0
        pool = np.sort(s.pool)
        if math.comb(len(pool), k) <= _ENUMERABLE:
            sets = _clear_sets(s, pool, k)
            self.listed = sets[s.rng.permutation(len(sets))]
            self.total = len(sets)

    @property
    def exhaustive(self) -> bool:
        """Every set is listed (then an empty :meth:`take` means none is left)."""
        return self.listed is not None

    def take(self, size: int) -> IntArray:
        """Up to ``size`` sets (size, k) not tried yet."""
        s, k = self.s, self.k
        out: list[IntArray] = []
        if self.listed is not None:
            while self.next < len(self.listed) and len(out) < size:
                row = self.listed[self.next]
                self.next += 1
                if _key(row) not in s.tried:
                    out.append(row)
        else:
            sets = s.random_sets(size * _SETS_PER_START, k)
            if len(sets):
                sets = np.unique(np.sort(sets, axis=1), axis=0)
                sets = sets[s.rng.permutation(len(sets))]
                out = [row for row in sets if _key(row) not in s.tried][:size]
        return np.asarray(out, dtype=np.intp).reshape(-1, k)


def _crowded(s: _Search, k: int) -> str:
    return (
        f"could not find {k} fingers clear of each other in {_MAX_REJECTED} random draws "
        f"({len(s.pool)} collision-free candidates): the fingers may be too large for the object"
    )


def _starts(s: _Search, batch: int) -> IntArray:
    """Up to ``batch`` starts: the best-bounded clear sets among ``_SETS_PER_START`` random
    n-sets each (bounds on the random base directions only, so the starts do not depend on what
    the search has learned)."""
    sets = s.random_sets(batch * _SETS_PER_START, s.n)
    if len(sets) == 0:
        return sets
    sets = np.unique(np.sort(sets, axis=1), axis=0)
    score = s.set_bounds(sets, base_only=True)
    order = np.lexsort((s.ids[sets].min(axis=1), -score))
    out = []
    for row in order:
        if s.set_clear(sets[row]):
            out.append(sets[row])
            if len(out) == batch:
                break
    return np.asarray(out, dtype=np.intp).reshape(-1, s.n)


def _proxy_climb(s: _Search, idx: IntArray) -> IntArray:
    """The start climbed on the bounds alone: each finger in turn moved to the candidate of the
    highest bound given the others (table look-ups, no hull), while the bound rises."""
    idx = idx.copy()
    current = float(s.set_bounds(idx[None])[0])
    for _ in range(_PROXY_ROUNDS):
        moved = False
        for i in range(s.n):
            others = np.delete(idx, i)
            cands = np.flatnonzero(s.allowed(others))
            if len(cands) == 0:
                continue
            if len(cands) > _PROXY_CANDIDATES:  # a seeded sample: each look-up is O(C x D)
                cands = np.sort(s.rng.choice(cands, _PROXY_CANDIDATES, replace=False))
            ub = s.completion_bounds(others, cands, math.inf)
            for j in np.argsort(-ub, kind="stable")[:8]:
                if ub[j] <= current * (1.0 + 1e-6):
                    break
                c = cands[j : j + 1]
                if s.object_free(c)[0] and s.clear_of(others, c)[0]:
                    idx[i], current, moved = int(c[0]), float(ub[j]), True
                    break
        if not moved:
            break
    return idx


def _realize(s: _Search, idx: IntArray, climb: bool = True) -> _Grasp | None:
    """A force-closure grasp from a start (climbed on the bounds first when ``climb``): the
    start itself when it is force closure, otherwise the best repair of one finger by an exact
    n-th finger query (fingers tried in turn)."""
    if not s.set_clear(idx):
        return None
    if _PROXY_ROUNDS and climb:
        idx = _proxy_climb(s, idx)
    values, facets = s.epsilons(idx[None])
    eps = float(values[0])
    if math.isfinite(eps) and eps > s.tol.strict:
        return _Grasp(idx=idx.copy(), eps=eps, facets=facets[0][(facets[0] >= 0).all(axis=1)])
    for i in range(s.n):
        others = np.delete(idx, i)
        found = s.best_completion(others, 0.0)
        if found is not None:
            c, e, f = found
            out = idx.copy()
            out[i] = c
            return _Grasp(idx=out, eps=e, stable={i}, turn=(i + 1) % s.n, last=i, facets=f)
    return None


def _improve(s: _Search, g: _Grasp) -> None:
    """One move: the next finger not known to be stable is taken off and put back where the
    others allow the highest epsilon (a new location only when epsilon rises; for a grasp that
    keeps apart, only when it stays more than the separation from every other held grasp)."""
    while g.turn in g.stable:
        g.turn = (g.turn + 1) % s.n
    i = g.turn
    g.turn = (i + 1) % s.n
    others = np.delete(g.idx, i)
    f = g.facets
    seed = np.where(f // s.g == g.idx[i], -1 - f % s.g, f)
    found = s.best_completion(others, g.eps, seed)
    if found is None:
        g.stable.add(i)
        return
    c, eps, facets = found
    idx = g.idx.copy()
    idx[i] = c
    if g.keep_apart and any(h is not g and s.close(idx, h.idx) for h in s.held):
        g.stable.add(i)
        return
    g.idx = idx
    g.eps = eps
    g.facets = facets
    g.stable = {i}
    g.last = i
    s.hold(g)


def _run_guided(s: _Search, count: int, attempts: int, keep_going: bool) -> list[str]:
    """Promising starts, each climbed by exact n-th finger moves until no finger can improve
    or it falls out of the best ``count`` (see the module docstring); ``count`` grasps are in
    flight at a time. Beyond the ``attempts`` starts (``keep_going``), while fewer than
    ``count`` are held: starts never tried before (:class:`_MoreStarts`), taken as they are
    and climbed only where they stay apart from the held grasps, until ``count`` are held or
    none is left. When random draws find no set of fingers clear of each other and the sets
    can be listed, the starts come from the list from then on (planned or not)."""
    active: deque[_Grasp] = deque()
    starts = np.zeros((0, s.n), dtype=np.intp)
    empty = 0
    more: _MoreStarts | None = None
    none_left = False
    listed_only = False  # random draws found nothing clear: the starts come from the list
    while True:
        planned = s.made < attempts
        beyond = keep_going and not planned and len(s.held) < count
        if len(active) < count and (planned or beyond) and not none_left:
            if len(starts) == 0:
                if planned and not listed_only:
                    starts = _starts(s, _START_BATCH)
                else:
                    more = more or _MoreStarts(s, s.n)
                    starts = more.take(_START_BATCH)
                    if len(starts) == 0 and more.exhaustive:
                        none_left = True
                        s.listed = more.total
                        continue
                if len(starts) == 0:
                    empty += 1
                    if empty * _START_BATCH * _SETS_PER_START >= _MAX_REJECTED:
                        more = more or _MoreStarts(s, s.n)
                        if not more.exhaustive:
                            s.ended = "crowded"
                            return [_crowded(s, s.n)]
                        listed_only, empty = True, 0
                    continue
            start, starts = starts[0], starts[1:]
            if (listed_only or not planned) and _key(start) in s.tried:
                continue
            s.made += 1
            s.tried.add(_key(start))
            listing = listed_only or not planned
            g = _realize(s, start, climb=not listing)
            if g is not None:
                g.keep_apart = listing
                if s.hold(g):
                    active.append(g)
                    s.note_count(count)
            continue
        if not active:
            if none_left and len(s.held) < count:
                s.ended = "exhausted"
            return []
        g = active.popleft()
        if not g.alive:
            continue
        if _FOCUS and len(s.held) > count:
            kth = sorted((h.eps for h in s.held), reverse=True)[count - 1]
            if g.eps < kth:
                continue  # not among the best `count`: it stays held, it stops climbing
        _improve(s, g)
        s.note_count(count)
        if g.alive and len(g.stable) < s.n:
            active.append(g)


# ----------------------------------------------------------------------------------------------
# details of the returned grasps


def _min_friction(
    pts: FloatArray,
    nrm: FloatArray,
    mu: float,
    m: int,
    c: FloatArray,
    rho: float,
    tol: Tolerances,
    gamma: float = 0.0,
) -> float:
    """Smallest friction coefficient (the same at every contact) at which the grasp is force
    closure, to within ``mu / 2**_FRICTION_STEPS``.

    Force closure is monotone in it (the linearised cones grow with it and hold their
    normals), and so is the signed distance ``d(s)`` from the origin to the boundary of the
    wrenches' hull, so its root is bracketed and found by regula falsi with the Illinois
    correction (steps kept at least half the precision inside the bracket, so each one
    shrinks it; about 6 hulls instead of 12 for bisection).
    """
    zero = np.zeros((0, 6))

    def distance(s: float) -> float:
        w = primitive_wrenches(pts, nrm, s, m, c, rho, gamma).reshape(1, -1, 6)
        return float(grasp_epsilons(zero, w)[0][0])

    width = mu / 2.0**_FRICTION_STEPS
    lo, hi = 0.0, mu
    d_lo, d_hi = math.nan, distance(mu)
    side = 0
    for _ in range(4 * _FRICTION_STEPS):
        if hi - lo <= width:
            break
        if math.isfinite(d_lo) and math.isfinite(d_hi) and d_hi > d_lo:
            s = hi - d_hi * (hi - lo) / (d_hi - d_lo)
        else:
            s = 0.5 * (lo + hi)
        s = min(max(s, lo + 0.5 * width), hi - 0.5 * width)
        d = distance(s)
        if math.isfinite(d) and d > tol.strict:
            hi, d_hi = s, d
            if side > 0:
                d_lo *= 0.5
            side = 1
        else:
            lo, d_lo = s, d
            if side < 0:
                d_hi *= 0.5
            side = -1
    return hi


def _certify(s: _Search, idx: IntArray, prefer: int) -> tuple[int, Certificate, float] | None:
    """A certificate of the grasp on candidates ``idx`` (n,), its basis numbered over the
    grasp's contacts, and the margin.

    The paper's form first: one contact ``j`` (``prefer`` first) as the n-th finger, the basis
    from the other n-1 (which must reach rank 6), and the exact-test margin of ``j``. When no
    contact's others reach rank 6 (always so with 3 fingers), the basis is taken from all the
    contacts' wrenches and ``g`` from ``j``'s cone (the 7 still positively span R^6), with the
    certificate basis's margin.
    """
    n = len(idx)
    order = [prefer, *[k for k in range(n) if k != prefer]]
    for j in [*order, -1]:
        fixed = np.delete(np.arange(n), j) if j >= 0 else np.arange(n)
        finger = j if j >= 0 else prefer
        try:
            res = nth_finger(
                s.pts[idx[fixed]],
                s.nrm[idx[fixed]],
                s.pts[idx[finger] : idx[finger] + 1],
                s.nrm[idx[finger] : idx[finger] + 1],
                friction=s.mu,
                cone_edges=s.m,
                center=s.center,
                torque_scale=s.rho,
                tol=s.tol,
                **s.model,
            )
        except DegenerateContactsError:
            continue
        cert = res.certificate(0)
        if cert is None:
            continue
        basis = cert.basis.copy()
        basis[:, 0] = fixed[basis[:, 0]]
        out = Certificate(
            candidate=int(s.ids[idx[finger]]),
            basis=basis,
            wrench=cert.wrench,
            coefficients=cert.coefficients,
        )
        return finger, out, float(res.margin[0])
    return None


def _clearance(s: _Search, idx: IntArray, obstacles: tuple[Plane | Box, ...]) -> float:
    pts, nrm = s.pts[idx], s.nrm[idx]
    values = [math.inf]
    if s.finger is not None:
        d = finger_distances(pts, nrm, pts, nrm, s.finger)
        np.fill_diagonal(d, np.inf)
        values.append(float(d.min()))
    if obstacles:
        values.append(float(obstacle_distances(pts, nrm, s.finger, obstacles).min()))
    return min(values)


# ----------------------------------------------------------------------------------------------
# the entry point


def _models(friction_model: Any, torsional_friction: Any) -> dict[str, Any]:
    """The contact-model options for :func:`planner.nth_finger`, passed through to every exact
    query and certificate (``**self.model``) and to the search's wrenches: the linearised cone,
    hard or soft fingers (``torsional_friction``, linearised as in
    :func:`planner.closure.wrenches.primitive_wrenches`). The Coulomb cone is refused here: the
    search's bounds and epsilons are those of the linearised wrenches."""
    if friction_model not in FRICTION_MODELS:
        raise InputError(
            "friction_model",
            f"expected one of {list(FRICTION_MODELS)} (the search ranks by the linearised "
            f"wrenches' epsilon: 'coulomb' is for nth_finger, plan and evaluate_grasp); got "
            f"{friction_model!r}",
        )
    return {"torsional_friction": checked_torsional_friction(torsional_friction)}


def _candidates(
    mesh: trimesh.Trimesh, source: str, samples: int, seed: int
) -> tuple[IntArray, FloatArray, FloatArray]:
    if source == "vertices":
        pts = np.asarray(mesh.vertices, dtype=np.float64)
        nrm = np.asarray(mesh.vertex_normals, dtype=np.float64)
        return np.arange(len(pts)), pts, nrm
    pts, face = trimesh.sample.sample_surface(mesh, samples, seed=seed)
    nrm = np.asarray(mesh.face_normals, dtype=np.float64)[face]
    return np.arange(len(pts)), np.asarray(pts, dtype=np.float64), nrm


def synthesize(
    mesh: MeshInfo | trimesh.Trimesh,
    *,
    fingers: int = 4,
    count: int = 10,
    friction: float = 0.5,
    cone_edges: int = 8,
    friction_model: str = "linearized",
    torsional_friction: float = 0.0,
    finger: FingerModel | None = None,
    obstacles: Sequence[Plane | Box] = (),
    candidates: Literal["vertices", "surface"] = "vertices",
    samples: int = 2000,
    min_separation: float | None = None,
    strategy: Strategy = "guided",
    attempts: int | None = None,
    seed: int = 0,
    time_budget_s: float = 10.0,
    threads: int = 1,
    progress: Progress | None = None,
    tol: Tolerances = DEFAULT_TOLERANCES,
    clock: Callable[[], float] = time.perf_counter,
) -> SynthesisResult:
    """Synthesise up to ``count`` whole n-finger force-closure grasps, best first.

    See the module docstring for the strategies.

    Parameters
    ----------
    mesh : MeshInfo or trimesh.Trimesh
        The object, metres (a Trimesh is cleaned with
        :func:`planner.geometry.mesh.mesh_from_arrays`).
    fingers : int
        n, 3..10.
    count : int
        Grasps wanted, 1..1000.
    friction : float
        Coulomb coefficient of every finger, 0 < mu <= 100.
    cone_edges : int
        Edges of each linearised friction cone, 3..64.
    friction_model : "linearized"
        The contact model (the search ranks by the linearised wrenches' epsilon; the Coulomb
        cone is for :func:`planner.nth_finger`, :func:`planner.plan` and
        :func:`planner.evaluate_grasp`).
    torsional_friction : float, metres
        gamma: 0.0 (hard fingers) or soft fingers (>= 1e-6 m), linearised: each edge with
        ``+-gamma`` torsions (:func:`planner.closure.wrenches.primitive_wrenches`).
    finger : FingerModel, optional
        Finger geometry for the collision checks; None: contacts are points (only distinct
        contacts are required, and with obstacles the points must lie outside them).
    obstacles : sequence of Plane or Box
        A table, walls, bins.
    candidates : "vertices" or "surface"
        Where fingers may stand: the mesh vertices (with trimesh's vertex normals) or
        ``samples`` seeded area-weighted surface samples (with their face normals).
    samples : int
        Surface samples, 1..1,000,000.
    min_separation : float, metres, optional
        Returned grasps are pairwise more than this apart (:func:`grasp_distance`); default
        5% of the bounding-box diagonal; 0 allows any two grasps that differ.
    strategy : "guided" or "random"
    attempts : int, optional
        Starts (guided) or draws of n-1 fingers (random). Given, the search makes at most that
        many (it bounds the work). Not given, ``2 * count`` are planned, and while fewer than
        ``count`` grasps are held after them the search goes on with starts or draws never
        tried before, until ``count`` are held, the time budget runs out, or every set of
        candidates that could start it has been tried (with few candidates it lists them all).
        A warning says which of these ended a search that returns fewer than ``count``.
    seed : int
        Seeds the samples, the draws and the bound directions: the same call gives the same
        answer (unless the time budget cuts it short).
    time_budget_s : float
        Seconds for the whole call, > 0, read from ``clock``. When it runs out the search
        stops, what was found is returned, and a warning says so.
    threads : int
        Threads for the epsilon hulls, 1..64 (the branch-and-bound of a move rarely needs more
        than two hulls, so more threads mostly compute hulls it would have pruned).
    progress : callable (stage: str, elapsed_ms: float) -> None, optional
        Called after ``prepare``, ``search`` and ``details``.
    clock : callable () -> float, seconds
        The clock the time budget and the timings are read from (default
        :func:`time.perf_counter`). A seam for tests: a fake clock that advances a fixed step
        per reading makes the budget run out after the same work on any machine (and a
        frozen one never), so a run that hits the budget is reproducible too.

    Returns
    -------
    SynthesisResult

    Raises
    ------
    InputError
        A malformed argument, naming it (``fingers``, ``count``, ``friction``, ``mesh``, ...).
    """
    a = _checked_args(
        fingers=fingers,
        count=count,
        friction=friction,
        cone_edges=cone_edges,
        friction_model=friction_model,
        torsional_friction=torsional_friction,
        finger=finger,
        obstacles=obstacles,
        candidates=candidates,
        samples=samples,
        strategy=strategy,
        attempts=attempts,
        seed=seed,
        time_budget_s=time_budget_s,
        threads=threads,
        clock=clock,
    )
    watch = Stopwatch(progress, a.clock)
    info = as_mesh_info(mesh)
    sep = _separation(min_separation, float(np.linalg.norm(info.extents)))
    warnings = list(info.warnings)

    rows = _candidate_rows(info, a)
    n_clear = int(rows[3].sum())
    executor = ThreadPoolExecutor(a.threads, "synthesis") if a.threads > 1 else None
    # OpenBLAS worker threads spin after each product and fight the qhull threads (and each
    # other) for the cores: small products run ten times slower on a busy machine
    blas = threadpool_limits(limits=1, user_api="blas")
    try:
        search = _new_search(info, a, rows, sep, watch.t0, executor, tol)
        watch.stage("prepare")
        warnings += _search(search, a, n_clear)
        watch.stage("search")
        grasps = _details(search, a, warnings)
        watch.stage("details")
    finally:
        blas.restore_original_limits()
        if executor is not None:
            executor.shutdown(wait=True)

    warnings += _closing_warnings(search, a, len(grasps), sep)
    watch.finish()
    return _result(search, a, info, grasps, warnings, watch.times, n_clear, sep)


@dataclass(frozen=True)
class _Args:
    """The checked scalar arguments of :func:`synthesize` (see there)."""

    fingers: int
    count: int
    friction: float
    cone_edges: int
    model: dict[str, Any]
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


def _checked_args(
    *,
    fingers: Any,
    count: Any,
    friction: Any,
    cone_edges: Any,
    friction_model: Any,
    torsional_friction: Any,
    finger: Any,
    obstacles: Any,
    candidates: Any,
    samples: Any,
    strategy: Any,
    attempts: Any,
    seed: Any,
    time_budget_s: Any,
    threads: Any,
    clock: Any,
) -> _Args:
    """The one validation of :func:`synthesize`'s arguments (the mesh and ``min_separation``
    aside), in the order the fields are named in errors."""
    if isinstance(fingers, (int, np.integer)) and not isinstance(fingers, bool) and fingers == 2:
        raise InputError(
            "fingers",
            f"expected {MIN_FINGERS} to {MAX_FINGERS}; got 2 (two hard fingers are never force "
            "closure: nothing they push makes a torque about the line through them)",
        )
    n = int_at_least(fingers, "fingers", MIN_FINGERS, MAX_FINGERS)
    k = int_at_least(count, "count", int(SYNTH_COUNT.lo), MAX_COUNT)
    mu = bounded_float(friction, "friction", FRICTION)
    m = bounded_int(cone_edges, "cone_edges", CONE_EDGES)
    model = _models(friction_model, torsional_friction)
    source = choice(candidates, "candidates", ("vertices", "surface"))
    n_samples = int_at_least(samples, "samples", int(SAMPLES.lo), int(SAMPLES.hi))
    strategy = choice(strategy, "strategy", ("guided", "random"))
    n_attempts = (
        ATTEMPTS_PER_GRASP * k
        if attempts is None
        else int_at_least(attempts, "attempts", int(SYNTH_ATTEMPTS.lo), int(SYNTH_ATTEMPTS.hi))
    )
    seed = int_at_least(seed, "seed", 0)
    budget = positive_float(time_budget_s, "time_budget_s", maximum=float(SYNTH_TIME_BUDGET_S.hi))
    n_threads = int_at_least(threads, "threads", int(THREADS.lo), int(THREADS.hi))
    if finger is not None and not isinstance(finger, FingerModel):
        raise InputError("finger", f"expected a FingerModel or None; got {type(finger).__name__}")
    obs = tuple(obstacles)
    for i, o in enumerate(obs):
        if not isinstance(o, (Plane, Box)):
            raise InputError(
                f"obstacles[{i}]", f"expected a Plane or a Box; got {type(o).__name__}"
            )
    if not callable(clock):
        raise InputError("clock", f"expected a callable returning seconds; got {clock!r}")
    return _Args(
        n, k, mu, m, model, source, n_samples, strategy, n_attempts, attempts is None, seed,
        budget, n_threads, finger, obs, clock,
    )  # fmt: skip


def _separation(min_separation: Any, diag: float) -> float:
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


def _candidate_rows(info: MeshInfo, a: _Args) -> tuple[IntArray, FloatArray, FloatArray, BoolArray]:
    """The candidates' ids, points (C, 3) and normals (C, 3), metres, and which of them are
    clear of the obstacles (the finger model's clearance, or the bare point outside)."""
    ids, pts, nrm = _candidates(info.mesh, a.source, a.samples, a.seed)
    if not a.obstacles:
        return ids, pts, nrm, np.ones(len(pts), dtype=bool)
    least = obstacle_distances(pts, nrm, a.finger, a.obstacles).min(axis=1)
    return ids, pts, nrm, least >= (a.finger.clearance if a.finger is not None else 0.0)


def _new_search(
    info: MeshInfo,
    a: _Args,
    rows: tuple[IntArray, FloatArray, FloatArray, BoolArray],
    sep: float,
    t0: float,
    executor: ThreadPoolExecutor | None,
    tol: Tolerances,
) -> _Search:
    """The search state over the candidate ``rows`` (:func:`_candidate_rows`), its deadline
    the budget from ``t0`` less the reserve for the details."""
    ids, pts, nrm, clear_of_obstacles = rows
    diag = float(np.linalg.norm(info.extents))
    reserve = min(0.25 * a.budget, _DETAIL_RESERVE_S * a.count)
    rng = np.random.default_rng(a.seed)
    search = _Search(
        pts,
        nrm,
        ids,
        clear_of_obstacles,
        info.mesh,
        fingers=a.fingers,
        friction=a.friction,
        cone_edges=a.cone_edges,
        center=np.asarray(info.center_of_mass, dtype=np.float64),
        torque_scale=float(info.torque_scale),
        finger=a.finger,
        keep_out=2.0 * a.finger.radius if a.finger is not None else DUPLICATE_FRACTION * diag,
        separation=sep,
        rng=rng,
        threads=a.threads,
        executor=executor,
        deadline=t0 + a.budget - reserve,
        tol=tol,
        model=a.model,
        clock=a.clock,
    )
    search.t0 = t0
    return search


def _search(s: _Search, a: _Args, n_clear: int) -> list[str]:
    """Run the strategy (unless too few candidates are clear of the obstacles) until it ends
    (``s.ended`` says how: one of :data:`ENDINGS`); its warnings."""
    if n_clear < a.fingers:
        s.ended = "no_candidates"
        return [
            f"only {n_clear} of {len(s.pts)} candidates are clear of the obstacles; "
            f"{a.fingers} fingers need at least {a.fingers}"
        ]
    run = _run_guided if a.strategy == "guided" else _run_random
    out: list[str] = []
    try:
        out.extend(run(s, a.count, a.attempts, a.keep_going))
    except _OutOfTime:
        s.ended = "budget"
    if not s.ended:
        s.ended = "count" if s.made > a.attempts else "attempts"
    return out


def _details(s: _Search, a: _Args, warnings: list[str]) -> list[SynthesizedGrasp]:
    """The best ``a.count`` held grasps, ranked, each with its certificate, margin, min
    friction and clearance; one held without a certificate is left out (a warning)."""
    n, ids, pts, nrm = a.fingers, s.ids, s.pts, s.nrm
    chosen = sorted(s.held, key=lambda g: (-_rank_key(g.eps), sorted(ids[g.idx])))
    grasps: list[SynthesizedGrasp] = []
    checked = a.finger is not None or bool(a.obstacles)
    for g in chosen:
        if len(grasps) == a.count:
            break
        cert = _certify(s, g.idx, g.last if g.last >= 0 else n - 1)
        if cert is None:
            warnings.append(
                f"a grasp of epsilon {g.eps:.3g} has no certificate (the exact test puts it "
                "on the force-closure boundary): left out"
            )
            continue
        j, certificate, margin = cert
        p, q = pts[g.idx], nrm[g.idx]
        mf = _min_friction(
            p, q, a.friction, a.cone_edges, s.center, s.rho, s.tol, s.model["torsional_friction"]
        )
        clear = _clearance(s, g.idx, a.obstacles) if checked else None
        grasps.append(
            SynthesizedGrasp(
                rank=len(grasps) + 1,
                contacts=tuple(
                    GraspContact(readonly(p[i]), readonly(q[i]), int(ids[g.idx[i]]))
                    for i in range(n)
                ),
                epsilon=max(float(g.eps), 0.0),
                margin=margin,
                min_friction=mf,
                clearance=clear,
                collision_free=True if checked else None,
                certificate=certificate,
                certificate_finger=j,
            )
        )
    return grasps


def _closing_warnings(s: _Search, a: _Args, found: int, sep: float) -> list[str]:
    """What the caller should know about how the search ended (``s.ended``)."""
    out = []
    if s.out_of_time:
        made = (
            f"{s.made} of {a.attempts} attempts"
            if s.made <= a.attempts
            else f"{s.made} attempts ({a.attempts} planned, then more while fewer than "
            f"{a.count} grasps were held)"
        )
        out.append(
            f"the time budget of {a.budget:g} s ran out after {made}: returning the "
            f"{found} grasps found so far (the answer now depends on the machine's speed)"
        )
    if found >= a.count or s.ended in ("no_candidates", "crowded"):
        return out  # those two have said why already
    ended = "count" if a.keep_going and s.ended == "attempts" else s.ended
    k = a.fingers if a.strategy == "guided" else a.fingers - 1
    listed = (
        f"all {s.listed} sets of {k} candidates with contacts at least {s.keep_out:.3g} m apart "
        "were tried: none is left"
        if s.listed
        else f"no {k} candidates have contacts at least {s.keep_out:.3g} m apart: none is left"
    )
    why = {
        "budget": "the time budget ran out first",
        "attempts": f"the {a.attempts} attempts asked for were made (more may find more)",
        "exhausted": listed,
        "count": f"{a.count} were held, but not all of them could be certified",
    }[ended]
    if not found:
        what = f"no force-closure grasp of {a.fingers} collision-free fingers was found"
        out.append(f"{what}: {why}")
    else:
        out.append(
            f"found {found} of the {a.count} grasps asked for, pairwise more than "
            f"{sep:.4g} m apart: {why}"
        )
    return out


def _result(
    s: _Search,
    a: _Args,
    info: MeshInfo,
    grasps: list[SynthesizedGrasp],
    warnings: list[str],
    times: dict[str, float],
    n_clear: int,
    sep: float,
) -> SynthesisResult:
    """The frozen result (``times``: the stages' times, and when ``count`` was reached)."""
    if s.to_count is not None:
        times["to_count"] = s.to_count
    return SynthesisResult(
        grasps=tuple(grasps),
        center_of_mass=readonly(info.center_of_mass),
        torque_scale=float(info.torque_scale),
        strategy=a.strategy,
        fingers=a.fingers,
        friction=a.friction,
        cone_edges=a.cone_edges,
        min_separation=sep,
        candidate_source=a.source,
        candidates_total=len(s.pts),
        candidates_clear=n_clear,
        attempts=a.attempts,
        attempts_made=s.made,
        budget_exhausted=s.out_of_time,
        timings_ms=MappingProxyType(times),
        warnings=tuple(warnings),
        torsional_friction=float(s.model["torsional_friction"]),
        exact_queries=int(s.queries),
        epsilon_hulls=int(s.hulls),
        ended_by=s.ended,
    )
