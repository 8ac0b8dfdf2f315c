"""End-to-end planning time by stage.

Two cases, each run ``--runs`` times in this process after one warm-up run (the mesh is loaded
once, as a lab or the service does, so ``mesh`` is not part of the plan time):

* ``torus1225``: the demo problem (3 fixed fingertips, vertex candidates, exact, finger radius
  4 mm / link 30 mm / clearance 1 mm, a table at the lowest point, top 20 by epsilon);
* ``torus100k``: the same problem on a torus of 100,352 faces (``planner.geometry.objects.torus``
  with a 224 x 224 grid) with 20,000 seeded surface candidates.

Both linearised (``friction_model="linearized"``, as the figures of docs/benchmarks/planning.md
were measured); the demo problem then runs again, warm and cold, under the library's default
``"coulomb"``, and the Coulomb / linearised ratios of its median total and CPU time are printed.

The demo problem runs twice: with the caches a service has after its first request on these
fixed contacts (the fixed cone, its certificate bases and the fixed hull's bound directions,
kept per fixed wrench set by ``planner.closure.cone.cached_fixed_cone``), and cold (those caches
cleared before every plan, as for new fixed contacts). The compiled kernels are loaded first
(``planner.closure.exact.warm_up``, as the service does at start-up).

Prints the median of each stage (ms), of the time inside the epsilon hulls (part of
``ranking``: measured around ``planner.closure.quality.grasp_epsilons``), the total's median
and spread, the median CPU time of the process per plan (``time.process_time``: all threads;
less sensitive than wall time to other load on a shared machine), the number of epsilon hulls
computed, the ``uptime`` load averages before and after, and PASS/FAIL against the targets:
torus1225 median under 50 ms (warm and cold), the large mesh under 1 s.

Run: ``python bench/plan.py [--runs 15] [--threads N]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from typing import Any

import numpy as np
from _targets import print_targets

import planner.pipeline.plan as plan_module
import planner.pipeline.ranking as ranking_module
from planner.closure.cone import clear_cache
from planner.closure.exact import warm_up
from planner.geometry.collision import FingerModel, Plane
from planner.geometry.mesh import MeshInfo, mesh_from_arrays
from planner.geometry.objects import DEMO_CONTACT_VERTICES, DEMO_FINGER, torus, torus1225
from planner.pipeline.plan import plan

STAGES = ("snap", "candidates", "force_closure", "collisions", "ranking", "details", "total")

#: wall ms spent inside grasp_epsilons during the current plan
_HULL_MS = [0.0]
_grasp_epsilons = plan_module.grasp_epsilons


def _timed_epsilons(*args: Any, **kwargs: Any) -> Any:
    t = time.perf_counter()
    try:
        return _grasp_epsilons(*args, **kwargs)
    finally:
        _HULL_MS[0] += (time.perf_counter() - t) * 1e3


# the top-k ranking's hulls (planner.pipeline.ranking) and the Coulomb plans' upper bounds
# (planner.pipeline.plan) each call it through their own module's name
plan_module.grasp_epsilons = _timed_epsilons  # type: ignore[assignment]
ranking_module.grasp_epsilons = _timed_epsilons  # type: ignore[assignment]


def _plan(
    mesh: MeshInfo, contacts: np.ndarray, cold: bool, **args: Any
) -> tuple[Any, float, float]:
    if cold:
        clear_cache()
    _HULL_MS[0] = 0.0
    cpu = time.process_time()
    result = plan(mesh, contacts, **args)
    return result, _HULL_MS[0], (time.process_time() - cpu) * 1e3


def _case(  # type: ignore[no-untyped-def]
    mesh: MeshInfo,
    contacts: np.ndarray,
    runs: int,
    threads: int | None,
    cold: bool = False,
    **kw: object,
):
    zmin = float(np.asarray(mesh.mesh.vertices)[:, 2].min())
    args = {
        "finger": FingerModel(*DEMO_FINGER),
        "obstacles": [Plane([0.0, 0.0, zmin], [0.0, 0.0, 1.0])],
        "top_k": 20,
        "threads": threads,
        "friction_model": "linearized",  # the documented figures' (the default is "coulomb")
        **kw,
    }
    _plan(mesh, contacts, cold, **args)  # warm-up
    return [_plan(mesh, contacts, cold, **args) for _ in range(runs)]


def _row(name: str, runs) -> tuple[str, float, float]:  # type: ignore[no-untyped-def]
    results = [r for r, _, _ in runs]
    med = {s: statistics.median(r.timings_ms[s] for r in results) for s in STAGES}
    hulls = statistics.median(h for _, h, _ in runs)
    cpu = statistics.median(c for _, _, c in runs)
    totals = [r.timings_ms["total"] for r in results]
    r0 = results[0]
    cells = " | ".join(
        f"{med[s]:.1f}" + (f" ({hulls:.1f})" if s == "ranking" else "") for s in STAGES
    )
    line = (
        f"| {name} | {len(r0.candidate_ids)} | {r0.feasible_count} | {r0.collision_free_count} | "
        f"{r0.epsilon_hulls} | {cells} | {min(totals):.1f}-{max(totals):.1f} | {cpu:.1f} |"
    )
    return line, med["total"], cpu


def _load() -> str:
    """The 1, 5 and 15 minute load averages (what ``uptime`` shows)."""
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args(argv)
    load_before = _load()
    warm_up()

    small = torus1225()
    small_info = mesh_from_arrays(np.asarray(small.vertices), np.asarray(small.faces))
    contacts = np.asarray(small_info.mesh.vertices)[list(DEMO_CONTACT_VERTICES)]
    big = torus(grid=224)
    big_info = mesh_from_arrays(np.asarray(big.vertices), np.asarray(big.faces))

    rows = []
    small_runs = _case(small_info, contacts, args.runs, args.threads)
    rows.append(_row("torus1225 (vertices)", small_runs))
    cold_runs = _case(small_info, contacts, args.runs, args.threads, cold=True)
    rows.append(_row("torus1225 (vertices), cold caches", cold_runs))
    big_runs = _case(
        big_info,
        contacts,
        max(3, args.runs // 3),
        args.threads,
        candidates="surface",
        samples=20_000,
    )
    rows.append(_row(f"torus100k ({len(big_info.mesh.faces)} faces, 20k surface)", big_runs))
    # the library's default friction law on the demo problem, beside the linearised rows
    coulomb = {"friction_model": "coulomb"}
    coul_runs = _case(small_info, contacts, args.runs, args.threads, **coulomb)
    rows.append(_row("torus1225 (vertices), Coulomb", coul_runs))
    coul_cold = _case(small_info, contacts, args.runs, args.threads, cold=True, **coulomb)
    rows.append(_row("torus1225 (vertices), cold caches, Coulomb", coul_cold))

    print(
        f"\nplan(): exact, finger collisions + table, top 20 by epsilon; median ms per stage over "
        f"{args.runs} runs (torus1225) and {max(3, args.runs // 3)} runs (torus100k)\n"
    )
    print(
        "| case | candidates | feasible | collision-free | eps hulls | "
        + " | ".join(s if s != "ranking" else "ranking (in hulls)" for s in STAGES)
        + " | total range | CPU ms |"
    )
    print("|" + "---|" * (7 + len(STAGES)))
    for line, _, _ in rows:
        print(line)
    checks = [
        ("torus1225 median total < 50 ms", rows[0][1] < 50.0),
        ("torus1225 cold caches median total < 50 ms", rows[1][1] < 50.0),
        ("torus100k median total < 1000 ms", rows[2][1] < 1000.0),
    ]
    print(f"\nratio torus100k / torus1225 median total: {rows[2][1] / rows[0][1]:.1f}")
    print(
        "Coulomb / linearised, torus1225 median total (CPU): "
        f"warm {rows[3][1] / rows[0][1]:.2f}x ({rows[3][2] / rows[0][2]:.2f}x), "
        f"cold {rows[4][1] / rows[1][1]:.2f}x ({rows[4][2] / rows[1][2]:.2f}x)"
    )
    print(f"load averages (1, 5, 15 min): before {load_before}, after {_load()}")
    print_targets(checks)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
