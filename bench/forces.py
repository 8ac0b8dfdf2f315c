"""Contact forces, payload and grip force (issue 24): milliseconds, fast path vs reference.

Protocol: ``--grasps`` seeded random 4-finger grasps on a 5 cm sphere (centre off the
origin), a 300 g load; every call through the public API (``planner.contact_forces``,
``planner.payload`` over the 26 default directions, ``planner.grip_force``), each grasp once
untimed first (warm: the clarabel solver of that shape is built, cvxpy has compiled its DPP
model), then timed; medians over the grasps. Rows: the fast path (clarabel's API, the
program built once per shape and updated in place), the same with the solver rebuilt on every
call (bench-only switch, to show what the update buys), and the cvxpy reference (DPP
parameters; payload and grip one direction at a time). The payload's and the grip force's default is
the compiled simplex (:mod:`planner.forces.simplex`, the first row); the clarabel rows switch
it off (bench-only) and measure the block programs. BLAS on one thread.

The payload ranking of a plan (issue 24, item 5): ``plan(demo, top_k=20)`` against
``plan(demo, top_k=20, max_force=10)`` (the demo torus, its 3 fixed contacts, finger model and
table, as ``grasp-planner demo``), alternated in one run after a warm-up, ``--plans`` times
each; medians, the difference (the 20 grasps' payloads, 26 directions each) and its ratio to
the plan's own time (goal <= 10%). Under each friction model named (``friction_model=
"linearized"``, the pyramid of 8 edges, and ``"coulomb"``), never the library's default, so a
change of default does not change what a row means.

Each plan is timed on the wall and in CPU time (``time.process_time``, all threads): on a
loaded machine the wall's difference is mostly other programs' time, the CPU's much less.

The payloads alone (``--holdings``): the call the plan makes for them
(``planner.pipeline.holding.holdings``) on the linearised demo plan's 20 grasps, with the
kernel on one thread and shared by two, only the directions that can be a grasp's least (the
plan's ``least_only``) and every direction (a bench-only switch), alternated call by call,
``--calls`` times each: medians and minima, wall and CPU, and the CPU ratio of the two
(the median of the pairs' ratios).

Run: ``python bench/forces.py [--grasps 50] [--plans 15] [--seed 0] [--json PATH]
[--ranking-only] [--holdings [--calls 400]]``
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import os
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

os.environ["OPENBLAS_NUM_THREADS"] = os.environ.get("BENCH_BLAS_THREADS", "1")

import numpy as np
from _targets import print_targets, write_json

import planner.forces.conic as conic
from planner import (
    DEMO_CONTACT_VERTICES,
    DEMO_FINGER,
    Contact,
    FingerModel,
    ForceOptions,
    Load,
    Plane,
    contact_forces,
    grip_force,
    mesh_from_arrays,
    payload,
    plan,
    torus1225,
)
from planner.closure.contact_model import ContactModel
from planner.pipeline import holding as holding_module
from planner.pipeline.holding import holdings
from planner.validation import normalised_rows

LOAD = Load(0.3)


def grasps(count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        u = rng.normal(size=(4, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        c = rng.normal(scale=0.01, size=3)
        out.append((c + 0.05 * u, u, c))
    return out


def median_ms(fn: Callable[[Any], object], items: list[Any], repeat: int = 1) -> float:
    times = []
    for item in items:
        fn(item)  # warm
        t = time.perf_counter()
        for _ in range(repeat):
            fn(item)
        times.append((time.perf_counter() - t) / repeat * 1e3)
    return statistics.median(times)


def rebuilt(shape: Any, data: Any, reuse: bool = True) -> Any:
    return _SOLVE(shape, data, reuse=False)


_SOLVE = conic.solve
payload_module = importlib.import_module("planner.forces.payload")  # (planner.forces.payload
# is also the function's name)
_SIMPLEX = payload_module.simplex_payloads
_SIMPLEX_GRIP = payload_module.simplex_grip_forces


def without_simplex(points: Any, *args: Any, **kwargs: Any) -> Any:
    """The payload's simplex switched off: no grasp answered, each goes to clarabel."""
    out = _SIMPLEX(points, *args, **kwargs)
    return dataclasses.replace(out, ok=np.zeros_like(out.ok))


def without_simplex_grip(points: Any, *args: Any, **kwargs: Any) -> Any:
    """The grip force's simplex switched off."""
    out = _SIMPLEX_GRIP(points, *args, **kwargs)
    return dataclasses.replace(out, ok=np.zeros_like(out.ok))


FRICTION_MODELS = ("linearized", "coulomb")


def plan_ranking(plans: int, friction_model: str) -> dict[str, float]:
    """Median ms of the demo plan (top 20) under ``friction_model`` without and with
    ``max_force=10`` (alternated)."""
    t = torus1225()
    info = mesh_from_arrays(np.asarray(t.vertices), np.asarray(t.faces))
    v = np.asarray(info.mesh.vertices)
    contacts = [Contact(v[i]) for i in DEMO_CONTACT_VERTICES]
    table = Plane([0.0, 0.0, float(v[:, 2].min())], [0.0, 0.0, 1.0])
    demo: dict[str, Any] = {
        "finger": FingerModel(*DEMO_FINGER),
        "obstacles": (table,),
        "top_k": 20,
        "friction_model": friction_model,
    }
    plain: list[tuple[float, float]] = []
    held: list[tuple[float, float]] = []
    for i in range(plans + 1):
        for out, extra in ((plain, {}), (held, {"max_force": 10.0})):
            t0, c0 = time.perf_counter(), time.process_time()
            result = plan(info, contacts, **demo, **extra)
            if i:  # (the first round warms up)
                out.append(((time.perf_counter() - t0) * 1e3, (time.process_time() - c0) * 1e3))
            assert len(result.grasps) == 20
    base, with_payload = (statistics.median(w for w, _ in x) for x in (plain, held))
    base_cpu, with_cpu = (statistics.median(c for _, c in x) for x in (plain, held))
    return {
        "plan_ms": base,
        "plan_max_force_ms": with_payload,
        "payload_ranking_ms": with_payload - base,
        "ratio": (with_payload - base) / base,
        # the same in CPU time (all threads; less sensitive to a loaded machine than the wall)
        "plan_cpu_ms": base_cpu,
        "payload_ranking_cpu_ms": with_cpu - base_cpu,
        "cpu_ratio": (with_cpu - base_cpu) / base_cpu,
    }


def demo_plan(friction_model: str, **extra: Any) -> Any:
    """``plan(demo, top_k=20)`` (the demo torus, its fixed contacts, finger and table)."""
    t = torus1225()
    info = mesh_from_arrays(np.asarray(t.vertices), np.asarray(t.faces))
    v = np.asarray(info.mesh.vertices)
    contacts = [Contact(v[i]) for i in DEMO_CONTACT_VERTICES]
    table = Plane([0.0, 0.0, float(v[:, 2].min())], [0.0, 0.0, 1.0])
    finger = FingerModel(*DEMO_FINGER)
    return plan(
        info,
        contacts,
        finger=finger,
        obstacles=(table,),
        top_k=20,
        friction_model=friction_model,
        **extra,
    )


def every_direction(*args: Any, least_only: bool = False, **kwargs: Any) -> Any:
    """The payload's simplex solving every direction (bench-only: no ``least_only``)."""
    return _SIMPLEX(*args, **kwargs)


def print_holdings(calls: int) -> None:
    """The linearised demo plan's 20 payloads alone, the kernel on 1 and on 2 threads, only
    the directions that can be the least (the default) and every direction."""
    result = demo_plan("linearized", max_force=10.0)
    fixed = [(c.position, c.normal) for c in result.fixed_contacts]
    pts = np.array([[p for p, _ in fixed] + [g.position] for g in result.grasps])
    nrm = np.array([[n for _, n in fixed] + [g.normal] for g in result.grasps])
    nrm = normalised_rows(nrm.reshape(-1, 3)).reshape(nrm.shape)  # (as the plan does)
    model = ContactModel(result.friction, result.cone_edges, "linearized", 0.0)
    limit = np.full(pts.shape[1], 10.0)
    com = np.asarray(result.center_of_mass)
    rows = [(threads, least) for least in (True, False) for threads in (1, 2)]
    times: dict[tuple[int, bool], list[tuple[float, float]]] = {row: [] for row in rows}
    for i in range(calls + 1):
        for (threads, least), out in times.items():
            holding_module.simplex_payloads = _SIMPLEX if least else every_direction
            try:
                t0, c0 = time.perf_counter(), time.process_time()
                held = holdings(pts, nrm, model, com, None, limit, threads)
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            finally:
                holding_module.simplex_payloads = _SIMPLEX
            if i:
                out.append((wall * 1e3, cpu * 1e3))
            assert [h.payload for h in held] == [g.payload for g in result.grasps]
    print(f"\nthe linearised demo plan's 20 payloads alone ({calls} calls each, alternated), ms:")
    heads = ("wall median", "wall min", "CPU median", "CPU min")
    print(f"{'directions':14s}{'threads':>8s}" + "".join(f"{h:>14s}" for h in heads))
    for (threads, least), got in times.items():
        wall, cpu = [w for w, _ in got], [c for _, c in got]
        print(
            f"{'least only' if least else 'every one':14s}{threads:8d}"
            f"{statistics.median(wall):14.3f}{min(wall):14.3f}"
            f"{statistics.median(cpu):14.3f}{min(cpu):14.3f}"
        )
    for threads in (1, 2):
        pairs = zip(times[(threads, True)], times[(threads, False)], strict=True)
        ratio = statistics.median(a[1] / b[1] for a, b in pairs)
        print(f"least only / every one, {threads} thread(s), CPU (median of pairs): {ratio:.2f}")


def print_ranking(plans: int) -> dict[str, dict[str, float]]:
    """The payload ranking under each friction model, printed (wall and CPU time)."""
    ranking = {law: plan_ranking(plans, law) for law in FRICTION_MODELS}
    print(f"\npayload ranking of the demo plan's top 20 ({plans} plans each, medians):")
    heads = ("plan ms", "max_force ms", "payloads ms", "ratio", "CPU: plan", "payloads", "ratio")
    print(f"{'friction model':16s}" + "".join(f"{h:>13s}" for h in heads))
    for law, r in ranking.items():
        print(
            f"{law:16s}{r['plan_ms']:13.1f}{r['plan_max_force_ms']:13.1f}"
            f"{r['payload_ranking_ms']:13.2f}{100 * r['ratio']:12.1f}%"
            f"{r['plan_cpu_ms']:13.1f}{r['payload_ranking_cpu_ms']:13.2f}"
            f"{100 * r['cpu_ratio']:12.1f}%"
        )
    return ranking


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--grasps", type=int, default=50)
    ap.add_argument("--plans", type=int, default=15)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    ap.add_argument("--ranking-only", action="store_true", help="only the plans' payload ranking")
    ap.add_argument("--holdings", action="store_true", help="only the demo plan's payloads")
    ap.add_argument("--calls", type=int, default=400)
    args = ap.parse_args(argv)
    if args.holdings:
        print_holdings(args.calls)
        return
    if args.ranking_only:
        print_ranking(args.plans)
        return
    items = grasps(args.grasps, args.seed)
    ref = ForceOptions(backend="cvxpy")
    rows: dict[str, dict[str, float]] = {}

    def table(options: ForceOptions | None) -> dict[str, float]:
        return {
            "forces_ms": median_ms(
                lambda g: contact_forces(g[0], g[1], load=LOAD, center=g[2], options=options),
                items,
                repeat=5,
            ),
            "forces_soft_ms": median_ms(
                lambda g: contact_forces(
                    g[0], g[1], load=LOAD, center=g[2], torsional_friction=0.005, options=options
                ),
                items,
                repeat=5,
            ),
            "payload26_ms": median_ms(
                lambda g: payload(g[0], g[1], max_force=10.0, center=g[2], options=options), items
            ),
            "grip26_ms": median_ms(
                lambda g: grip_force(g[0], g[1], load=LOAD, center=g[2], options=options), items
            ),
        }

    rows["default (the simplex)"] = table(None)
    payload_module.simplex_payloads = without_simplex  # bench-only switches
    payload_module.simplex_grip_forces = without_simplex_grip
    try:
        rows["clarabel, built once"] = table(None)
        conic.solve = rebuilt  # type: ignore[assignment]  # the bench-only switch
        try:
            rows["clarabel, rebuilt"] = table(None)
        finally:
            conic.solve = _SOLVE
    finally:
        payload_module.simplex_payloads = _SIMPLEX
        payload_module.simplex_grip_forces = _SIMPLEX_GRIP
    rows["cvxpy reference"] = table(ref)
    cols = ["forces_ms", "forces_soft_ms", "payload26_ms", "grip26_ms"]
    print(f"{args.grasps} random 4-finger grasps, 300 g, Coulomb; median ms per call\n")
    print(f"{'path':28s}" + "".join(f"{c:>16s}" for c in cols))
    for name, row in rows.items():
        print(f"{name:28s}" + "".join(f"{row[c]:16.3f}" for c in cols))
    fast = rows["default (the simplex)"]
    ranking = print_ranking(args.plans)
    print_targets(
        [
            (
                f"4-finger force problem <= 2 ms warm ({fast['forces_ms']:.3f} ms)",
                fast["forces_ms"] <= 2,
            ),
            (
                f"payload over 26 directions <= 30 ms ({fast['payload26_ms']:.2f} ms)",
                fast["payload26_ms"] <= 30,
            ),
        ]
        + [
            (
                f"payload ranking of the demo plan's top 20 <= 10% of the plan's time, {law} "
                f"({100 * r['ratio']:.1f}%)",
                r["ratio"] <= 0.10,
            )
            for law, r in ranking.items()
        ]
    )
    if args.json:
        doc = {"grasps": args.grasps, "rows": rows, "plan_ranking": ranking}
        write_json(args.json, "forces.py", argv, doc)


if __name__ == "__main__":
    main(sys.argv[1:])
