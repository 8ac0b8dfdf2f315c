"""Whole grasps of the demo hand (issue 25): time to 10 diverse grasps, grasps per second, the
median epsilon, beside the paper-style protocol at equal time.

On each benchmark object (``torus1225``, the demo object, then ``box602``, ``icosphere642``,
``cylinder546``) with a table at its lowest vertex, the demo hand (``planner.demo_hand()``),
friction 0.5, 8 cone edges, grasps pairwise more than 5% of the bounding-box diagonal apart:

* ``guided``: ``synthesize(mesh, hand=hand, count=10, strategy="guided")``, searching for
  ``--budget`` seconds (``attempts`` at its maximum, so it searches until the budget);
* ``random``: the paper-style protocol, ``strategy="random"``: seeded wrist poses from the same
  sampler, the fingers closed until they touch, no moves; a sample is kept when every finger
  touches, the hand is free and the contacts are force closure. The same budget;
* ``default``: the default guided call (``attempts`` = 2 x count, a 10 s budget): it ends on
  its own; its total time.

On the demo object, what the parts of ``guided`` are worth at the same budget: without the
moves (``SearchTuning(moves=False)``: the ranked starts, a missing finger still placed by the
query) and without the wrist refinement (``wrist_rounds=0``); and ``gated``, the motors' check
as the search's gate (``SearchTuning(hold_gate=True)``, a start's family up to
``spread_family``, 10), the 2 s search and the default call, simulated, side by side; and
``gated_before``, the same with the gate as session 14 left it (``hold_squeeze_friction=1``:
the squeeze's hold at the whole friction), for a before/after in one run.

Per method, medians over ``--seeds`` seeds: the time to 10 (when 10 pairwise-diverse grasps
were first held; "-" if never), grasps per second (10 / time to 10), how many are returned,
their median and best epsilon. "Survives simulation": the share of the returned grasps, over
the seeds, that hold in MuJoCo (``simulate=True``: ``planner.simulate_grasp`` with every
fingertip touching, a 100 g object, the request's friction 0.5, gravity along +-x, +-y, +-z,
holding when the object moves less than 2 cm and 10 degrees; the object's convex pieces made
once, CoACD for the torus). The simulation runs after the search and is not in the times.
On the demo object also ``filter``: the default call with ``simulate="filter"`` (only grasps
that hold are returned, the search resumed for more within the budget): its column is the
share that held before filtering (every returned grasp holds by construction).

``--candidates surface``: every method on seeded surface samples (face normals) instead of the
mesh's vertices (vertex normals, averaged over the faces at a box's edges and corners).

``--cpu-clock``: the budgets and the times in this process's CPU seconds
(``synthesize(..., clock=time.process_time)``): on a machine other work loads, about what a quiet
one does in wall seconds (the search runs on one thread).

Run: ``python bench/hand_synthesis.py [--budget 2] [--seeds 3] [--objects torus1225,...]
[--candidates vertices|surface] [--cpu-clock] [--no-simulate] [--hold-turn DEG] [--hold-grip N]
[--hold-slip-turn DEG] [--hold-squeeze-friction SHARE] [--methods M,M]``

``--hold-turn 0 --hold-grip 0``: every guided run without the grip's checks
(``SearchTuning(hold_turn=0, hold_grip=0)``: the motors' check as it was before them), for a
before/after side by side; ``--hold-slip-turn 0`` likewise without the turn with the contacts
slipping only.

Below the table, the gated methods' grasps returned (and holding in simulation) seed by seed;
the gated search's target line asks for 10 on every seed and 90 % holding over them.
``--methods gated,gated_before``: only those methods (the others' target lines left out).
"""

from __future__ import annotations

import argparse
import functools
import math
import os
import statistics
import sys
import time
from dataclasses import replace
from typing import Any

import numpy as np
from _targets import print_targets, write_json

from planner import Plane, SearchTuning, demo_hand, synthesize, warm_up
from planner.geometry.mesh import MeshInfo, as_mesh_info
from planner.geometry.objects import benchmark_objects
from planner.limits import SYNTH_ATTEMPTS
from planner.synthesis.tuning import DEFAULT_TUNING

COUNT, MU, M = 10, 0.5, 8
OBJECTS = ("torus1225", "box602", "icosphere642", "cylinder546")


def _table(info: MeshInfo) -> Plane:
    return Plane([0.0, 0.0, float(np.asarray(info.mesh.vertices)[:, 2].min())], [0.0, 0.0, 1.0])


#: the ablations on the demo object: label -> what they change in the tuning
ABLATIONS: dict[str, dict[str, Any]] = {
    "no_moves": {"moves": False},
    "no_wrist": {"wrist_rounds": 0},
}
#: the motors' check as the search's gate, for the same calls side by side, simulated
GATED: dict[str, Any] = {"hold_gate": True}
#: the gate as session 14 left it: the squeeze's hold at the whole friction
GATED_BEFORE: dict[str, Any] = {"hold_gate": True, "hold_squeeze_friction": 1.0}


def _run(
    info: MeshInfo,
    strategy: str,
    budget: float,
    seed: int,
    search_all: bool,
    tuning: SearchTuning | None = None,
    simulate: bool | str = False,
    candidates: str = "vertices",
    clock: Any = time.perf_counter,
    base: SearchTuning = DEFAULT_TUNING,
) -> dict:
    hand = demo_hand()
    start = clock()
    r = synthesize(
        info,
        hand=hand,
        count=COUNT,
        friction=MU,
        cone_edges=M,
        obstacles=[_table(info)],
        strategy=strategy,  # type: ignore[arg-type]
        seed=seed,
        time_budget_s=budget,
        attempts=int(SYNTH_ATTEMPTS.hi) if search_all else None,
        tuning=tuning or base,
        simulate=simulate,  # type: ignore[arg-type]
        candidates=candidates,  # type: ignore[arg-type]
        clock=clock,
    )
    total = clock() - start
    if simulate is True:  # the simulation after the search is not the search's time
        total -= r.timings_ms.get("simulate", 0.0) / 1e3
    eps = [g.epsilon for g in r.grasps]
    to = r.timings_ms.get("to_count")
    return {
        "to_count_s": None if to is None else to / 1e3,
        "total_s": total,
        "returned": len(eps),
        "median_eps": statistics.median(eps) if eps else None,
        "best_eps": max(eps) if eps else None,
        "samples": r.wrist_samples,
        "checks": r.hand_checks,
        "queries": r.exact_queries,
        "simulated": r.grasps_simulated,
        "holding": r.grasps_holding,
    }


def _median(values: list[Any]) -> float | None:
    known = [v for v in values if v is not None]
    return statistics.median(known) if len(known) * 2 > len(values) else None


def _summary(runs: list[dict]) -> dict[str, Any]:
    out = {k: _median([r[k] for r in runs]) for k in runs[0] if k not in ("simulated", "holding")}
    out["seeds_to_count"] = sum(r["returned"] >= COUNT for r in runs)
    simulated, holding = sum(r["simulated"] for r in runs), sum(r["holding"] for r in runs)
    out["simulated"], out["holding"] = simulated, holding
    out["survives"] = holding / simulated if simulated else None
    out["per_seed"] = [[r["returned"], r["holding"]] for r in runs]
    to = out["to_count_s"]
    out["grasps_per_s"] = COUNT / to if to else None
    return out


def _f(v: float | None, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def _per_seed(rows: dict[str, dict[str, Any]]) -> None:
    """The gated methods' grasps returned and holding in simulation, seed by seed."""
    for name, table in rows.items():
        for method, row in table.items():
            if method.startswith("gated"):
                seeds = " ".join(f"{n}" + (f"({h})" if row["simulated"] else "")
                                 for n, h in row["per_seed"])  # fmt: skip
                print(f"  {name} {method}: returned (holding) per seed from 0: {seeds}")


def _checks(rows: dict[str, dict[str, Any]], budget: float, seeds: int) -> list[tuple[str, bool]]:
    """The issue's targets, for the methods that ran."""
    checks = []
    demo = rows.get("torus1225", {})
    if "guided" in demo and "random" in demo:
        g, r = demo["guided"], demo["random"]
        to = g["to_count_s"]
        checks.append((f"10 diverse grasps on the demo object within 2 s (10 held at "
                       f"{_f(to, '.2f')} s, {_f(g['returned'], '.0f')} returned)",
                       to is not None and to <= 2.0 and (g["returned"] or 0) >= COUNT))  # fmt: skip
        ratio = g["median_eps"] / r["median_eps"] if g["median_eps"] and r["median_eps"] else None
        checks.append((f"median epsilon >= 2x the random protocol's ({_f(ratio, '.2f')}x)",
                       ratio is not None and ratio >= 2.0))  # fmt: skip
    for method, label in (("guided", f"the {budget:g} s runs"), ("default", "the default call")):
        d = demo.get(method)
        if d and d["survives"] is not None:  # the grasps returned
            what = f"{d['holding']}/{d['simulated']} = {d['survives']:.0%}, {label}"
            checks.append((f"at least 90% of returned grasps hold in simulation ({what})",
                           d["survives"] >= 0.9))  # fmt: skip
    gate = demo.get("gated")
    if gate and gate["survives"] is not None:  # the goal together, on the gated search
        what = (f"10 returned on {gate['seeds_to_count']} of {seeds} seeds, {gate['holding']}/"
                f"{gate['simulated']} = {gate['survives']:.0%} holding")  # fmt: skip
        met = gate["seeds_to_count"] == seeds and gate["survives"] >= 0.9
        checks.append((f"the gated {budget:g} s search: 10 grasps on every seed and at least "
                       f"90% holding ({what})", met))  # fmt: skip
    box = rows.get("box602", {})
    if "default" in box and box["default"]["survives"] is not None:
        d = box["default"]
        what = f"{d['holding']}/{d['simulated']} = {d['survives']:.0%}"
        checks.append((f"the box's default-call grasps hold in simulation ({what}; goal 90%)",
                       d["survives"] >= 0.9))  # fmt: skip
    return checks


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=float, default=2.0, help="seconds per run (2)")
    parser.add_argument("--seeds", type=int, default=3, help="seeds per method (3)")
    parser.add_argument("--objects", default=",".join(OBJECTS))
    parser.add_argument("--json", metavar="PATH", help="also write the tables as JSON to PATH")
    parser.add_argument(
        "--no-simulate", action="store_true", help="leave out the MuJoCo check (no sim extra)"
    )
    parser.add_argument("--candidates", choices=("vertices", "surface"), default="vertices")
    parser.add_argument(
        "--methods",
        metavar="M,M",
        help="only these methods (e.g. gated,gated_before; default: every one); the target "
        "lines of a method left out are not printed",
    )
    parser.add_argument(
        "--cpu-clock",
        action="store_true",
        help="budgets and times in this process's CPU seconds (time.process_time), not wall "
        "seconds: on a machine loaded by others, what a quiet one does in wall time",
    )
    parser.add_argument(
        "--hold-turn",
        type=float,
        metavar="DEG",
        help="SearchTuning.hold_turn in degrees for every guided run (0: the grip's turn not "
        "checked, the check before it; default: the tuning's)",
    )
    parser.add_argument(
        "--hold-grip",
        type=float,
        metavar="N",
        help="SearchTuning.hold_grip in newtons for every guided run (0: the squeeze not "
        "checked; default: the tuning's)",
    )
    parser.add_argument(
        "--hold-slip-turn",
        type=float,
        metavar="DEG",
        help="SearchTuning.hold_slip_turn in degrees for every guided run (0: the turn with "
        "the contacts slipping not checked; default: the tuning's)",
    )
    parser.add_argument(
        "--hold-squeeze-friction",
        type=float,
        metavar="SHARE",
        help="SearchTuning.hold_squeeze_friction for every guided run (1: the squeeze's hold "
        "at the whole friction, as before session 15; default: the tuning's, 0.7 with the "
        "gate and 1 without)",
    )
    args = parser.parse_args(argv)
    sim = not args.no_simulate
    base = SearchTuning()
    if args.hold_turn is not None:
        base = replace(base, hold_turn=math.radians(args.hold_turn))
    if args.hold_grip is not None:
        base = replace(base, hold_grip=args.hold_grip)
    if args.hold_slip_turn is not None:
        base = replace(base, hold_slip_turn=math.radians(args.hold_slip_turn))
    if args.hold_squeeze_friction is not None:
        base = replace(base, hold_squeeze_friction=args.hold_squeeze_friction)
    gated = replace(base, **GATED)
    before = replace(base, **GATED_BEFORE)
    ablations = {k: replace(base, **v) for k, v in ABLATIONS.items()}
    load_before = os.getloadavg()
    warm_up()
    meshes = benchmark_objects()
    rows: dict[str, dict[str, Any]] = {}
    clock = time.process_time if args.cpu_clock else time.perf_counter
    run = functools.partial(_run, candidates=args.candidates, clock=clock, base=base)
    for name in args.objects.split(","):
        info = as_mesh_info(meshes[name])
        run(info, "guided", 0.5, 99, False)  # warm: the object's caches (BVH, k-d trees)
        table: dict[str, Any] = {}
        methods = ["guided", "random", "default"]
        if name == "torus1225":
            methods += ["gated", "gated_before", "gated_default", "gated_default_before"]
            methods += [*ABLATIONS] + (["filter"] if sim else [])
        if args.methods:
            methods = [m for m in methods if m in args.methods.split(",")]
        for method in methods:
            runs = []
            for seed in range(args.seeds):
                if method == "default":
                    runs.append(run(info, "guided", 10.0, seed, False, simulate=sim))
                elif method == "filter":
                    runs.append(run(info, "guided", 10.0, seed, False, simulate="filter"))
                elif method == "gated_default":
                    runs.append(run(info, "guided", 10.0, seed, False, gated, sim))
                elif method == "gated_default_before":
                    runs.append(run(info, "guided", 10.0, seed, False, before, sim))
                elif method == "gated":
                    runs.append(run(info, "guided", args.budget, seed, True, gated, sim))
                elif method == "gated_before":
                    runs.append(run(info, "guided", args.budget, seed, True, before, sim))
                elif method in ablations:
                    runs.append(run(info, "guided", args.budget, seed, True, ablations[method]))
                else:
                    runs.append(run(info, method, args.budget, seed, True, simulate=sim))
            table[method] = _summary(runs)
            print(f"{name} {method}: {table[method]}", file=sys.stderr)
        rows[name] = table
    load_after = os.getloadavg()
    print(
        f"\ndemo hand, {COUNT} grasps, friction {MU}, {M} cone edges, {args.candidates} "
        "candidates, a table under each object, "
        f"{'CPU' if args.cpu_clock else 'wall'}-clock "
        f"budget {args.budget:g} s, hold_turn {math.degrees(base.hold_turn):.2g} degrees, "
        f"hold_grip {base.hold_grip:g} N, "
        f"hold_slip_turn {math.degrees(base.hold_slip_turn):.2g} degrees, "
        f"hold_squeeze_friction {base.hold_squeeze_friction} (None: 0.7 gated, 1 not), "
        f"medians of {args.seeds} seeds; load average "
        f"{load_before[0]:.2f} before, {load_after[0]:.2f} after ({os.cpu_count()} cpus)\n"
    )
    print(
        "| object | method | time to 10 (s) | grasps/s | returned | median epsilon | best epsilon "
        "| wrist samples | hand checks | survives simulation |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---|")
    for name, table in rows.items():
        for method, s in table.items():
            label = {
                "guided": f"guided, {args.budget:g} s",
                "random": f"random protocol, {args.budget:g} s",
                "default": "guided, default call",
                "gated": f"guided with the gate (hold_gate=True), {args.budget:g} s",
                "gated_before": f"the gate as in session 14 (the squeeze's hold at the "
                f"whole friction), {args.budget:g} s",
                "gated_default": "guided with the gate, default call",
                "gated_default_before": "the gate as in session 14, default call",
                "no_moves": f"guided without the moves, {args.budget:g} s",
                "no_wrist": f"guided without the wrist refinement, {args.budget:g} s",
                "filter": "guided, default call, simulate='filter'",
            }[method]
            survives = "not measured"
            if s["survives"] is not None:
                survives = f"{s['holding']}/{s['simulated']} ({s['survives']:.0%})"
                if method == "filter":
                    survives += " before filtering"
            print(
                f"| {name} | {label} | {_f(s['to_count_s'], '.2f')} | "
                f"{_f(s['grasps_per_s'], '.1f')} | {_f(s['returned'], '.0f')} | "
                f"{_f(s['median_eps'], '.4f')} | {_f(s['best_eps'], '.4f')} | "
                f"{_f(s['samples'], '.0f')} | {_f(s['checks'], '.0f')} | {survives} |"
            )
    _per_seed(rows)
    checks = _checks(rows, args.budget, args.seeds)
    print_targets(checks)
    if not sim:
        print("  (not measured)  at least 90% of returned grasps hold in simulation")
    if args.json:
        write_json(
            args.json,
            "hand_synthesis.py",
            argv if argv is not None else sys.argv[1:],
            {"load_average_before": [round(x, 2) for x in load_before], "objects": rows},
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
