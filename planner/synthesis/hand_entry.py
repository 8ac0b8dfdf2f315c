""":func:`planner.synthesize` with a hand: check the arguments, build the search
(:mod:`planner.synthesis.hand_search`), run a strategy, detail the grasps it holds."""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import replace
from types import MappingProxyType
from typing import Literal

import numpy as np
import trimesh
from threadpoolctl import threadpool_limits

from planner._types import readonly
from planner.config import DEFAULT_TOLERANCES, Tolerances
from planner.errors import InputError
from planner.geometry.mesh import MeshInfo, as_mesh_info
from planner.hands.kinematics import quaternion
from planner.hands.model import Hand
from planner.hands.simulate import SimulationOptions
from planner.pipeline.holding import Holding, holding, holding_warnings, payload_pool
from planner.pipeline.ranking import rank_order_by
from planner.pipeline.stopwatch import Progress, Stopwatch
from planner.synthesis.arguments import Args, checked_args, separation
from planner.synthesis.details import certify, min_friction
from planner.synthesis.hand_hold import GripOptions, MotorCheck
from planner.synthesis.hand_results import HandContact, HandGrasp, HandSynthesisResult
from planner.synthesis.hand_search import HandHeld, HandSearch, run_hand_guided, run_hand_random
from planner.synthesis.hand_simulation import (
    GraspSimulation,
    checked_simulation,
    object_pieces,
    simulate_hand_grasp,
)
from planner.synthesis.params import SynthesisParams
from planner.synthesis.search import OutOfTime, Search, synthesis_candidates
from planner.synthesis.sharp import face_normal_candidates
from planner.synthesis.tuning import DEFAULT_TUNING, SearchTuning


def checked_hand(params: SynthesisParams, hand: object) -> Hand:
    """The hand of a synthesis, and the arguments that change meaning with it, checked."""
    if not isinstance(hand, Hand):
        raise InputError("hand", f"expected a planner.Hand; got {type(hand).__name__}")
    n = len(hand.fingers)
    if n < 3:
        raise InputError("hand", f"expected a hand of at least 3 fingers; {hand.name!r} has {n}")
    if params.fingers != n:
        raise InputError(
            "fingers",
            f"with a hand every finger touches: expected {n} (the fingers of {hand.name!r}); "
            f"got {params.fingers!r}",
        )
    if params.finger is not None:
        raise InputError(
            "finger", "with a hand the fingers are the hand's own links: leave the finger model out"
        )
    return hand


def run_hand_synthesis(
    mesh: MeshInfo | trimesh.Trimesh,
    params: SynthesisParams,
    hand: Hand,
    *,
    threads: int = 1,
    progress: Progress | None = None,
    tol: Tolerances = DEFAULT_TOLERANCES,
    clock: Callable[[], float] = time.perf_counter,
    tuning: SearchTuning = DEFAULT_TUNING,
    simulate: bool | Literal["filter"] = False,
    simulation: SimulationOptions | None = None,
) -> HandSynthesisResult:
    """:func:`planner.synthesize` with ``hand`` (see there): whole grasps of the hand."""
    a = checked_args(params, threads=threads, clock=clock)
    checked_hand(params, hand)
    sim = checked_simulation(
        simulate, simulation, a.contact.friction, float(a.contact.torsional_friction)
    )
    watch = Stopwatch(progress, a.clock)
    info = as_mesh_info(mesh)
    sep = separation(params.min_separation, float(np.linalg.norm(info.extents)))
    warnings = list(info.warnings)
    blas = threadpool_limits(limits=1, user_api="blas")
    try:
        h = _new_hand_search(info, a, hand, sep, watch.t0, tol, tuning)
        s = h.s
        motors = _motor_check(h, a)
        if motors is not None and tuning.hold_gate:  # only grasps whose motors hold are held
            h.gate = functools.partial(motors.holds, points=s.pts, normals=s.nrm)
            h.screen = functools.partial(motors.promising, points=s.pts)
        watch.stage("prepare")
        run = run_hand_guided if a.strategy == "guided" else run_hand_random
        try:
            warnings += run(h, a.count, a.attempts, a.keep_going)
        except OutOfTime:
            s.ended = "budget"
        if not s.ended:
            s.ended = "count" if s.made > a.attempts else "attempts"
        watch.stage("search")
        grasps, simulated = _returned(h, a, run, motors, sim, simulate == "filter", watch, warnings)
    finally:
        blas.restore_original_limits()
    warnings += _closing_warnings(h, a, len(grasps), sep)
    watch.finish()
    times = watch.times
    if s.to_count is not None:
        times["to_count"] = s.to_count
    return HandSynthesisResult(
        grasps=tuple(grasps),
        hand=hand.name,
        fingers=hand.finger_names,
        center_of_mass=readonly(info.center_of_mass),
        torque_scale=float(info.torque_scale),
        strategy=a.strategy,
        friction=a.contact.friction,
        cone_edges=a.contact.cone_edges,
        torsional_friction=float(a.contact.torsional_friction),
        min_separation=sep,
        candidate_source=a.source,
        candidates_total=len(s.pts),
        attempts=a.attempts,
        attempts_made=s.made,
        wrist_samples=h.samples,
        budget_exhausted=s.out_of_time,
        ended_by=s.ended,
        timings_ms=MappingProxyType(times),
        warnings=tuple(warnings),
        exact_queries=int(s.queries),
        epsilon_hulls=int(s.hulls),
        hand_checks=h.checks,
        grasps_simulated=simulated[0],
        grasps_holding=simulated[1],
    )


def _returned(
    h: HandSearch,
    a: Args,
    run: Callable[[HandSearch, int, int, bool], list[str]],
    motors: MotorCheck | None,
    sim: SimulationOptions | None,
    keep_holding: bool,
    watch: Stopwatch,
    warnings: list[str],
) -> tuple[list[HandGrasp], tuple[int, int]]:
    """The grasps returned (detailed; those whose motors hold the load, :class:`MotorCheck`,
    unless ``tuning.hold_mass`` is 0 and no load is given; simulated with ``sim``, only those
    that hold with ``keep_holding``) and how many were simulated and held."""
    sieve = _Sieve(h.info, h.hand, sim) if sim is not None and keep_holding else None
    if motors is None and sieve is None:
        grasps = _details(h, a, warnings)
    else:
        grasps = _filtered(h, a, run, motors, sieve, warnings)
    if sieve is not None:
        watch.stage("simulate")  # the details, the simulations and any resumed search
        return grasps, (sieve.tried, sieve.holding)
    watch.stage("details")
    if sim is None:
        return grasps, (0, 0)
    grasps = _simulated(h.info, h.hand, grasps, sim, warnings)
    watch.stage("simulate")
    return grasps, (len(grasps), sum(g.simulated is not None and g.simulated.holds for g in grasps))


def _motor_check(h: HandSearch, a: Args) -> MotorCheck | None:
    """The check that the hand's grip turns the object by at most ``tuning.hold_turn`` under
    the load (0: not checked) and its motors hold ``tuning.hold_margin`` times it (the
    request's load, else ``tuning.hold_mass``); None when ``tuning.hold_mass`` is 0, and for the
    random protocol (the baseline keeps what closed, as the papers' protocol does)."""
    t = h.tuning
    if not t.hold_mass > 0.0 or a.strategy != "guided":
        return None
    mass = t.hold_mass if a.load is None else float(a.load.mass_kg)
    options = GripOptions(
        mass=mass,
        margin=t.hold_margin,
        friction=t.hold_friction * a.contact.friction,
        torsional_friction=float(a.contact.torsional_friction),
        max_turn=t.hold_turn if t.hold_turn > 0.0 else math.inf,
        stiffness=t.hold_stiffness,
        linear_stiffness=t.hold_linear_stiffness,
        grip=t.hold_grip,
        max_slip_turn=t.hold_slip_turn if t.hold_slip_turn > 0.0 else math.inf,
        start_turn=t.start_turn if t.start_turn > 0.0 else math.inf,
        squeeze_friction=squeeze_share(t) * a.contact.friction,
    )
    return MotorCheck(h.hand, np.asarray(h.info.center_of_mass, dtype=np.float64), options)


#: the share of the friction the squeeze's hold allows with the gate when the tuning leaves it
#: open (``SearchTuning.hold_squeeze_friction=None``): docs/synthesis.md, "Why the squeeze's
#: families slipped"
GATED_SQUEEZE_FRICTION = 0.7


def squeeze_share(tuning: SearchTuning) -> float:
    """The share of the request's friction the squeeze's hold allows under ``tuning``: its
    ``hold_squeeze_friction``, else :data:`GATED_SQUEEZE_FRICTION` with ``hold_gate`` and 1
    without."""
    if tuning.hold_squeeze_friction is not None:
        return float(tuning.hold_squeeze_friction)
    return GATED_SQUEEZE_FRICTION if tuning.hold_gate else 1.0


def _new_hand_search(
    info: MeshInfo,
    a: Args,
    hand: Hand,
    sep: float,
    t0: float,
    tol: Tolerances,
    tuning: SearchTuning,
) -> HandSearch:
    """The search state over the candidates (those with a normal), its deadline the budget
    from ``t0`` less the reserve for the details."""
    ids, pts, nrm = synthesis_candidates(info.mesh, a.source, a.samples, a.seed)
    if a.source == "vertices" and tuning.sharp_angle > 0.0:
        ids, pts, nrm = face_normal_candidates(info.mesh, ids, pts, nrm, tuning.sharp_angle)
    good = np.linalg.norm(nrm, axis=1) > 0.5  # a candidate without a normal cannot be touched
    reserve = min(0.25 * a.budget, tuning.hand_detail_reserve_s * a.count)
    s = Search(
        pts,
        nrm,
        ids,
        good,
        info.mesh,
        fingers=a.fingers,
        contact=a.contact.framed(
            np.asarray(info.center_of_mass, dtype=np.float64), float(info.torque_scale)
        ),
        finger=None,
        keep_out=float(max(f.tip.radius for f in hand.fingers)),
        separation=sep,
        rng=np.random.default_rng(a.seed),
        threads=a.threads,
        executor=None,
        deadline=t0 + a.budget - reserve,
        tol=tol,
        tuning=tuning,
        clock=a.clock,
    )
    s.t0 = t0
    return HandSearch(s, hand, info, a.obstacles, a.seed)


def _details(
    h: HandSearch,
    a: Args,
    warnings: list[str],
    accept: Callable[[HandHeld, HandGrasp], HandGrasp | None] | None = None,
) -> list[HandGrasp]:
    """The best ``a.count`` held grasps (by epsilon, or by the payload of the best
    :func:`planner.pipeline.holding.payload_pool` by epsilon), each with its certificate,
    margin, minimum friction, and grip force and payload when asked; one without a
    certificate is left out, and so is one ``accept`` turns down (None; else the grasp it
    gives is kept)."""
    s, hand = h.s, h.hand
    held = [g for g in s.held if isinstance(g, HandHeld)]
    chosen = sorted(held, key=lambda g: (-s.rank_key(g.eps), sorted(s.ids[g.idx])))
    center = np.asarray(s.contact.frame[0], dtype=np.float64)
    if a.rank_by == "payload":
        chosen = chosen[: payload_pool(a.count)]
        mass = np.array(
            [
                holding(s.pts[g.idx], s.nrm[g.idx], s.contact, center, None, a.max_force).payload
                for g in chosen
            ],
            dtype=np.float64,
        )
        eps = np.array([g.eps for g in chosen])
        order = rank_order_by(mass, eps, np.arange(len(chosen), dtype=np.intp))
        chosen = [chosen[i] for i in order]
    out: list[HandGrasp] = []
    for g in chosen:
        if len(out) == a.count:
            break
        cert = certify(s, g.idx, g.last if g.last >= 0 else h.n - 1)
        if cert is None:
            warnings.append(
                f"a grasp of epsilon {g.eps:.3g} has no certificate (the exact test puts it "
                "on the force-closure boundary): left out"
            )
            continue
        j, certificate, margin = cert
        p, q = s.pts[g.idx], s.nrm[g.idx]
        hold = Holding()
        if a.load is not None or a.max_force is not None:
            hold = holding(p, q, s.contact, center, a.load, a.max_force)
        contacts = tuple(
            HandContact(
                finger=f.name,
                link=f.tip.link,
                position=readonly(p[i]),
                normal=readonly(q[i]),
                candidate=int(s.ids[g.idx[i]]),
            )
            for i, f in enumerate(hand.fingers)
        )
        joints = MappingProxyType({name: float(g.q[i]) for i, name in enumerate(hand.joint_names)})
        wrist = (
            (float(g.wrist[0, 3]), float(g.wrist[1, 3]), float(g.wrist[2, 3])),
            quaternion(g.wrist[:3, :3]),
        )
        grasp = HandGrasp(
            rank=len(out) + 1,
            wrist=wrist,
            joints=joints,
            contacts=contacts,
            epsilon=max(float(g.eps), 0.0),
            margin=margin,
            min_friction=min_friction(p, q, s.contact, s.tol, s.tuning.friction_steps),
            clearance=float(g.clearance),
            certificate=certificate,
            certificate_finger=j,
            grip_force=hold.grip_force,
            payload=hold.payload,
            payload_direction=hold.payload_direction,
        )
        if accept is not None:
            kept = accept(g, grasp)
            if kept is None:
                continue
            grasp = kept
        out.append(grasp)
    if a.load is not None or a.max_force is not None:
        warnings += holding_warnings("the grasps of", [g.rank for g in out], out)
    return out


#: with ``simulate="filter"``: how many times the search resumes for more grasps at most
FILTER_ROUNDS = 8


class _Sieve:
    """``simulate="filter"``'s accept: each held grasp simulated once (its verdict kept by its
    contacts, wrist and joints, which a resumed search may not change), kept when it holds."""

    def __init__(self, info: MeshInfo, hand: Hand, options: SimulationOptions) -> None:
        self.info, self.hand, self.options = info, hand, options
        self.pieces = object_pieces(info.mesh, options.decomposition)
        self.seen: dict[bytes, tuple[GraspSimulation, tuple[str, ...]]] = {}
        self.tried = self.holding = 0
        self.notes: list[str] = []

    def __call__(self, held: HandHeld, grasp: HandGrasp) -> HandGrasp | None:
        key = b"".join(np.ascontiguousarray(x).tobytes() for x in (held.idx, held.wrist, held.q))
        if key not in self.seen:
            self.seen[key] = simulate_hand_grasp(
                self.info, self.hand, grasp.wrist, grasp.joints, self.options, self.pieces
            )
            self.tried += 1
            self.holding += int(self.seen[key][0].holds)
        summary, _ = self.seen[key]
        return replace(grasp, simulated=summary) if summary.holds else None


def _filtered(
    h: HandSearch,
    a: Args,
    run: Callable[[HandSearch, int, int, bool], list[str]],
    motors: MotorCheck | None,
    sieve: _Sieve | None,
    warnings: list[str],
) -> list[HandGrasp]:
    """The held grasps, best first, those the motors hold (``motors``) and, of them, those
    that hold in simulation (``sieve``, ``simulate="filter"``) kept; while fewer than
    ``count`` are kept and the search may go on (``attempts`` not given, time left, at most
    :data:`FILTER_ROUNDS` times), the search resumes for as many more."""
    s = h.s
    if sieve is not None:
        warnings += [f"simulation: {note}" for note in sieve.pieces.warnings]

    def accept(held: HandHeld, grasp: HandGrasp) -> HandGrasp | None:
        kept: HandGrasp | None = grasp
        if motors is not None:
            kept = motors(held, grasp)
        if kept is not None and sieve is not None:
            kept = sieve(held, kept)
        return kept

    for round_ in range(FILTER_ROUNDS + 1):
        notes: list[str] = []
        grasps = _details(h, a, notes, accept)
        missing = a.count - len(grasps)
        done = missing <= 0 or round_ == FILTER_ROUNDS or not a.keep_going
        if done or s.out_of_time or s.ended == "crowded":
            break
        before = (len(s.held), s.made)
        try:
            warnings += run(h, len(s.held) + missing, s.made + 2 * missing, True)
        except OutOfTime:
            s.ended = "budget"
        if (len(s.held), s.made) == before:
            break
    warnings += notes
    if motors is not None:
        warnings += motors.notes(h.tuning.hold_friction)
    if sieve is not None and sieve.tried > sieve.holding:
        warnings.append(
            f"{sieve.tried - sieve.holding} of the {sieve.tried} grasps simulated did not hold "
            "in simulation: left out (simulate='filter')"
        )
    return grasps


def _simulated(
    info: MeshInfo,
    hand: Hand,
    grasps: list[HandGrasp],
    options: SimulationOptions,
    warnings: list[str],
) -> list[HandGrasp]:
    """Each grasp with its simulation attached (the object's pieces made once), and the
    simulations' warnings (the collision model's once, each grasp's with its rank)."""
    if not grasps:
        return grasps
    pieces = object_pieces(info.mesh, options.decomposition)
    warnings += [f"simulation: {note}" for note in pieces.warnings]
    out = []
    for g in grasps:
        summary, notes = simulate_hand_grasp(info, hand, g.wrist, g.joints, options, pieces)
        out.append(replace(g, simulated=summary))
        warnings += [
            f"the simulation of grasp {g.rank}: {note}"
            for note in notes
            if note not in pieces.warnings
        ]
    return out


def _closing_warnings(h: HandSearch, a: Args, found: int, sep: float) -> list[str]:
    """What the caller should know about how the search ended."""
    s = h.s
    out = []
    if s.out_of_time:
        out.append(
            f"the time budget of {a.budget:g} s ran out after {s.made} attempts "
            f"({h.samples} wrist samples): returning the {found} grasps found so far (the "
            "answer now depends on the machine's speed)"
        )
    if found >= a.count or s.ended == "crowded":
        return out
    why = {
        "budget": "the time budget ran out first",
        "attempts": f"the {a.attempts} attempts asked for were made (more may find more)",
        "count": f"{a.count} were held, but not all of them could be certified",
    }.get(s.ended, s.ended)
    if not found:
        out.append(f"no force-closure grasp of hand {h.hand.name!r} was found: {why}")
    else:
        out.append(
            f"found {found} of the {a.count} grasps asked for, pairwise more than "
            f"{sep:.4g} m apart: {why}"
        )
    return out
