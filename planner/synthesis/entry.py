"""The entry point :func:`synthesize`: check the arguments, build the search, run a strategy,
detail the grasps it holds."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from types import MappingProxyType
from typing import Any, Literal, cast, overload

import numpy as np
import trimesh

from planner._threads import single_threaded_blas
from planner._types import BoolArray, FloatArray, IntArray, readonly
from planner.config import DEFAULT_TOLERANCES, Tolerances
from planner.errors import InputError
from planner.forces.results import Load
from planner.geometry.collision import Box, FingerModel, Plane, obstacle_distances
from planner.geometry.contacts import DUPLICATE_FRACTION
from planner.geometry.mesh import MeshInfo, as_mesh_info
from planner.hands.model import Hand
from planner.hands.simulate import SimulationOptions
from planner.pipeline.stopwatch import Progress, Stopwatch
from planner.synthesis.arguments import Args, Strategy, checked_args, separation
from planner.synthesis.details import details
from planner.synthesis.hand_entry import run_hand_synthesis
from planner.synthesis.hand_results import HandSynthesisResult
from planner.synthesis.params import SynthesisParams
from planner.synthesis.results import SynthesisResult, SynthesizedGrasp
from planner.synthesis.search import OutOfTime, Search, synthesis_candidates
from planner.synthesis.strategies import run_guided, run_random
from planner.synthesis.tuning import DEFAULT_TUNING, SearchTuning


@overload
def synthesize(
    mesh: MeshInfo | trimesh.Trimesh,
    *,
    hand: None = None,
    fingers: int | None = None,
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
    rank_by: Literal["epsilon", "payload"] = "epsilon",
    load: Load | float | None = None,
    max_force: float | Sequence[float] | None = None,
    threads: int = 1,
    progress: Progress | None = None,
    tol: Tolerances = ...,
    clock: Callable[[], float] = ...,
    tuning: SearchTuning = ...,
    simulate: bool | Literal["filter"] = False,
    simulation: SimulationOptions | None = None,
) -> SynthesisResult: ...


@overload
def synthesize(
    mesh: MeshInfo | trimesh.Trimesh,
    *,
    hand: Hand,
    fingers: int | None = None,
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
    rank_by: Literal["epsilon", "payload"] = "epsilon",
    load: Load | float | None = None,
    max_force: float | Sequence[float] | None = None,
    threads: int = 1,
    progress: Progress | None = None,
    tol: Tolerances = ...,
    clock: Callable[[], float] = ...,
    tuning: SearchTuning = ...,
    simulate: bool | Literal["filter"] = False,
    simulation: SimulationOptions | None = None,
) -> HandSynthesisResult: ...


def synthesize(
    mesh: MeshInfo | trimesh.Trimesh,
    *,
    hand: Hand | None = None,
    fingers: int | None = None,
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
    rank_by: Literal["epsilon", "payload"] = "epsilon",
    load: Load | float | None = None,
    max_force: float | Sequence[float] | None = None,
    threads: int = 1,
    progress: Progress | None = None,
    tol: Tolerances = DEFAULT_TOLERANCES,
    clock: Callable[[], float] = time.perf_counter,
    tuning: SearchTuning = DEFAULT_TUNING,
    simulate: bool | Literal["filter"] = False,
    simulation: SimulationOptions | None = None,
) -> SynthesisResult | HandSynthesisResult:
    """Synthesise up to ``count`` whole n-finger force-closure grasps, best first.

    See the module docstring for the strategies. The keyword form of
    :func:`run_synthesis`: the options are the fields of :class:`planner.SynthesisParams`.

    Parameters
    ----------
    mesh : MeshInfo or trimesh.Trimesh
        The object, metres (a Trimesh is cleaned with
        :func:`planner.geometry.mesh.mesh_from_arrays`).
    hand : Hand, optional
        A real hand (:func:`planner.load_hand`, :func:`planner.demo_hand`): the grasps are the
        hand's own, each a wrist pose and every joint angle with every fingertip touching
        (:mod:`planner.synthesis.hand_search`; the result is a
        :class:`planner.synthesis.HandSynthesisResult`). ``finger`` must then be left out;
        ``strategy="random"`` is the paper-style protocol (wrists sampled, fingers closed, no
        moves).
    fingers : int, optional
        n, 3..10; default 4, and with a hand the number of its fingers (which is then the
        only value accepted: every finger touches).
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
    rank_by : "epsilon" or "payload"
        ``"payload"`` (needs ``max_force``): the best ``max(4 count, 20)`` held grasps by
        epsilon are ranked by their payload (ties by epsilon); the search itself still climbs
        by epsilon.
    load : Load or float, optional
        A load (a number: a mass in kg): each grasp reports its ``grip_force``
        (docs/library/forces.md, "In a plan").
    max_force : float or (fingers,) float, newtons, optional
        The fingers' largest normal forces: each grasp reports ``payload`` and
        ``payload_direction``.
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
    tuning : SearchTuning
        How the search spends its work (:class:`planner.synthesis.SearchTuning`; the defaults
        are the measured ones). It changes which grasps a budget finds, never what a grasp is.
    simulate : bool
        With a hand only: each returned grasp is simulated in MuJoCo, every fingertip
        touching (:func:`planner.simulate_grasp`; the optional ``sim`` extra), and carries the
        verdict as ``simulated`` (:class:`planner.synthesis.GraspSimulation`). The object's
        convex pieces are made once (CoACD: seconds on a nonconvex object; kept for the
        process). The simulations run after the search, outside ``time_budget_s``
        (``timings_ms["simulate"]``); they do not change which grasps are returned.
        ``"filter"``: only grasps that hold in simulation are returned. The held grasps are
        simulated best first; while fewer than ``count`` hold and ``attempts`` was not given,
        the search resumes for more within ``time_budget_s`` (simulations outside it). The
        returned share that holds is then 1 by construction; the result's
        ``grasps_simulated`` and ``grasps_holding`` give the share before filtering.
    simulation : SimulationOptions, optional
        With ``simulate=True``: how (mass, directions, thresholds, squeeze, ...); default
        :class:`planner.SimulationOptions` with this call's ``friction`` and
        ``torsional_friction``.

    Returns
    -------
    SynthesisResult, or HandSynthesisResult with a hand

    Raises
    ------
    InputError
        A malformed argument, naming it (``fingers``, ``count``, ``friction``, ``mesh``, ...).
    MissingDependencyError
        ``simulate=True`` without MuJoCo installed (before any search).
    """
    if fingers is None:
        fingers = len(hand.fingers) if isinstance(hand, Hand) else 4
    params = SynthesisParams(
        fingers=fingers,
        count=count,
        friction=friction,
        cone_edges=cone_edges,
        friction_model=friction_model,  # type: ignore[arg-type]
        torsional_friction=torsional_friction,
        finger=finger,
        obstacles=cast(tuple[Plane | Box, ...], obstacles),  # checked as given
        candidates=candidates,
        samples=samples,
        min_separation=min_separation,
        strategy=strategy,
        attempts=attempts,
        seed=seed,
        time_budget_s=time_budget_s,
        rank_by=rank_by,
        load=load,
        max_force=cast(Any, max_force),  # checked by the synthesis
    )
    return run_synthesis(
        mesh, params, hand=hand, threads=threads, progress=progress, tol=tol, clock=clock,
        tuning=tuning, simulate=simulate, simulation=simulation,
    )  # fmt: skip


@overload
def run_synthesis(
    mesh: MeshInfo | trimesh.Trimesh,
    params: SynthesisParams,
    *,
    hand: None = None,
    threads: int = 1,
    progress: Progress | None = None,
    tol: Tolerances = ...,
    clock: Callable[[], float] = ...,
    tuning: SearchTuning = ...,
    simulate: bool | Literal["filter"] = False,
    simulation: SimulationOptions | None = None,
) -> SynthesisResult: ...


@overload
def run_synthesis(
    mesh: MeshInfo | trimesh.Trimesh,
    params: SynthesisParams,
    *,
    hand: Hand,
    threads: int = 1,
    progress: Progress | None = None,
    tol: Tolerances = ...,
    clock: Callable[[], float] = ...,
    tuning: SearchTuning = ...,
    simulate: bool | Literal["filter"] = False,
    simulation: SimulationOptions | None = None,
) -> HandSynthesisResult: ...


def run_synthesis(
    mesh: MeshInfo | trimesh.Trimesh,
    params: SynthesisParams,
    *,
    hand: Hand | None = None,
    threads: int = 1,
    progress: Progress | None = None,
    tol: Tolerances = DEFAULT_TOLERANCES,
    clock: Callable[[], float] = time.perf_counter,
    tuning: SearchTuning = DEFAULT_TUNING,
    simulate: bool | Literal["filter"] = False,
    simulation: SimulationOptions | None = None,
) -> SynthesisResult | HandSynthesisResult:
    """:func:`synthesize` of a request described as :class:`planner.SynthesisParams` (what
    the CLI, the REST service and its workers build); ``hand``, ``threads``, ``progress``,
    ``tol``, ``clock``, ``tuning``, ``simulate`` and ``simulation`` as there. Same result,
    same errors. With ``hand``, ``params.fingers`` must be the number of its fingers."""
    if hand is not None:
        return run_hand_synthesis(
            mesh, params, hand, threads=threads, progress=progress, tol=tol, clock=clock,
            tuning=tuning, simulate=simulate, simulation=simulation,
        )  # fmt: skip
    if simulate is not False or simulation is not None:
        raise InputError(
            "simulate", "the simulation checks a hand's grasps: give hand=... (or leave it out)"
        )
    a = checked_args(params, threads=threads, clock=clock)
    watch = Stopwatch(progress, a.clock)
    info = as_mesh_info(mesh)
    sep = separation(params.min_separation, float(np.linalg.norm(info.extents)))
    warnings = list(info.warnings)

    rows = _candidate_rows(info, a)
    n_clear = int(rows[3].sum())
    executor = ThreadPoolExecutor(a.threads, "synthesis") if a.threads > 1 else None
    # OpenBLAS worker threads spin after each product and fight the qhull threads (and each
    # other) for the cores: small products run ten times slower on a busy machine (through
    # the process's one controller: threadpool_limits looks the libraries up again, ~10 ms)
    try:
        with single_threaded_blas():
            search = _new_search(info, a, rows, sep, watch.t0, executor, tol, tuning)
            watch.stage("prepare")
            warnings += _search(search, a, n_clear)
            watch.stage("search")
            grasps = details(search, a, warnings)
            watch.stage("details")
    finally:
        if executor is not None:
            executor.shutdown(wait=True)

    warnings += _closing_warnings(search, a, len(grasps), sep)
    watch.finish()
    return _result(search, a, info, grasps, warnings, watch.times, n_clear, sep)


def _candidate_rows(info: MeshInfo, a: Args) -> tuple[IntArray, FloatArray, FloatArray, BoolArray]:
    """The candidates' ids, points (C, 3) and normals (C, 3), metres, and which of them are
    clear of the obstacles (the finger model's clearance, or the bare point outside)."""
    ids, pts, nrm = synthesis_candidates(info.mesh, a.source, a.samples, a.seed)
    if not a.obstacles:
        return ids, pts, nrm, np.ones(len(pts), dtype=bool)
    least = obstacle_distances(pts, nrm, a.finger, a.obstacles).min(axis=1)
    return ids, pts, nrm, least >= (a.finger.clearance if a.finger is not None else 0.0)


def _new_search(
    info: MeshInfo,
    a: Args,
    rows: tuple[IntArray, FloatArray, FloatArray, BoolArray],
    sep: float,
    t0: float,
    executor: ThreadPoolExecutor | None,
    tol: Tolerances,
    tuning: SearchTuning,
) -> Search:
    """The search state over the candidate ``rows`` (:func:`_candidate_rows`), its deadline
    the budget from ``t0`` less the reserve for the details."""
    ids, pts, nrm, clear_of_obstacles = rows
    diag = float(np.linalg.norm(info.extents))
    reserve = min(0.25 * a.budget, tuning.detail_reserve_s * a.count)
    rng = np.random.default_rng(a.seed)
    search = Search(
        pts,
        nrm,
        ids,
        clear_of_obstacles,
        info.mesh,
        fingers=a.fingers,
        contact=a.contact.framed(
            np.asarray(info.center_of_mass, dtype=np.float64), float(info.torque_scale)
        ),
        finger=a.finger,
        keep_out=2.0 * a.finger.radius if a.finger is not None else DUPLICATE_FRACTION * diag,
        separation=sep,
        rng=rng,
        threads=a.threads,
        executor=executor,
        deadline=t0 + a.budget - reserve,
        tol=tol,
        tuning=tuning,
        clock=a.clock,
    )
    search.t0 = t0
    return search


def _search(s: Search, a: Args, n_clear: int) -> list[str]:
    """Run the strategy (unless too few candidates are clear of the obstacles) until it ends
    (``s.ended`` says how: one of :data:`ENDINGS`); its warnings."""
    if n_clear < a.fingers:
        s.ended = "no_candidates"
        return [
            f"only {n_clear} of {len(s.pts)} candidates are clear of the obstacles; "
            f"{a.fingers} fingers need at least {a.fingers}"
        ]
    run = run_guided if a.strategy == "guided" else run_random
    out: list[str] = []
    try:
        out.extend(run(s, a.count, a.attempts, a.keep_going))
    except OutOfTime:
        s.ended = "budget"
    if not s.ended:
        s.ended = "count" if s.made > a.attempts else "attempts"
    return out


def _closing_warnings(s: Search, a: Args, found: int, sep: float) -> list[str]:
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
    s: Search,
    a: Args,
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
        friction=a.contact.friction,
        cone_edges=a.contact.cone_edges,
        min_separation=sep,
        candidate_source=a.source,
        candidates_total=len(s.pts),
        candidates_clear=n_clear,
        attempts=a.attempts,
        attempts_made=s.made,
        budget_exhausted=s.out_of_time,
        timings_ms=MappingProxyType(times),
        warnings=tuple(warnings),
        torsional_friction=float(a.contact.torsional_friction),
        exact_queries=int(s.queries),
        epsilon_hulls=int(s.hulls),
        ended_by=s.ended,
    )
