"""The paper's Table I, reproduced and beaten.

Protocol (the paper's): for each object, random sets of 3 non-aligned fixed contacts at vertices
that are not force closure; every vertex is a candidate for the 4th finger; mu = 0.5, m = 6.
Every method runs on the same contacts in the same process, so times are compared side by side:
each is given as a share of the classic 6D convex-hull test's time on the same runs.

Methods: classic (one qhull hull per candidate), paper (100 random bases, normal wrench only),
sufficient with 100 random bases, sufficient with 100 lp_margin bases, sufficient with all bases,
and the exact mode. "found" is the share of the classic solutions found; "FP" counts candidates
a method accepts that the classic test rejects (must be 0), and for the exact mode "diff" counts
any disagreement with classic at all (must be 0). The cache of fixed cones
(:func:`planner.closure.cone.cached_fixed_cone`) is cleared before every call, so each method pays
for its fixed cone as a first query on new contacts does; the compiled kernels are loaded before
the first run (``planner.closure.exact.warm_up``, as the service does at start-up).

Order: classic over all runs, then each method over all runs, back to back (each call follows
one of its own kind, as in a service under load). On this machine a millisecond call that follows
seconds of other work runs 2-3 times slower (its CPU caches were refilled meanwhile: thread CPU
time grows, with no page faults or context switches), so the exact call is also timed right
after classic's call on the same contacts and that share is printed beside the table.

Then, on torus1225: the median time per call and its split by stage over ``--calls`` seeded
fixed-contact sets, cold (new fixed contacts) and warm (the same fixed contacts again: the fixed
cone and its certificate bases cached), the difference being the fixed work per call, and the
same cold calls after ``--pause`` seconds idle; and the exact mode on ``--large`` surface samples
of the torus, for each of ``--large-seeds``.

BLAS runs on one thread (``BENCH_BLAS_THREADS`` changes it), like every other method here.
Beside the wall-clock shares, the same shares in CPU time of this process
(``time.process_time``), which other load on a shared machine moves far less, and the load
averages before and after.

Run: ``python bench/table1.py [--runs 10] [--seed 0] [--large 100000] [--large-seeds 0,11]
[--calls 30] [--pause 0.2]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from typing import Any

# Every method on one core, BLAS included (classic's qhull is single-threaded anyway): OpenBLAS's
# worker threads spin after each threaded product and, on a shared 2-core machine, turned the
# millisecond calls that follow one into tens of milliseconds. Set before numpy loads OpenBLAS;
# ``BENCH_BLAS_THREADS`` overrides it.
os.environ["OPENBLAS_NUM_THREADS"] = os.environ.get("BENCH_BLAS_THREADS", "1")

import numpy as np
import trimesh
from _targets import print_targets, write_json

from planner import NthFingerResult, nth_finger
from planner.closure.classic import classic_nth_finger
from planner.closure.cone import clear_cache, fixed_cone
from planner.closure.exact import warm_up
from planner.closure.wrenches import primitive_wrenches
from planner.geometry.objects import benchmark_objects

MU, M = 0.5, 6
METHODS = {
    "paper": {"method": "sufficient", "selection": "random", "test_wrenches": "normal"},
    "random-100": {"method": "sufficient", "selection": "random"},
    "lp_margin-100": {"method": "sufficient", "selection": "lp_margin"},
    "all bases": {"method": "sufficient", "selection": "all"},
    "exact": {"method": "exact", "selection": "lp_margin"},
}


def object_frame(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The (V, 3) vertices (metres), their (V, 3) outward normals, the (3,) centre of mass
    (metres) and the torque scale rho (metres: the largest distance of a vertex from it)."""
    vertices = np.asarray(mesh.vertices)
    center = np.asarray(mesh.center_mass)
    rho = float(np.max(np.linalg.norm(vertices - center, axis=1)))
    return vertices, np.asarray(mesh.vertex_normals), center, rho


def nth_call(
    frame: tuple[np.ndarray, np.ndarray, np.ndarray, float],
    idx: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    **kwargs: object,
) -> NthFingerResult:
    """:func:`planner.nth_finger` with the fixed contacts at vertices ``idx`` of ``frame``
    (:func:`object_frame`) and the (V, 3) candidates ``points`` and ``normals``, at mu = 0.5,
    m = 6, linearised (the paper's model, not the library's default); ``kwargs`` as
    nth_finger's."""
    vertices, vertex_normals, center, rho = frame
    return nth_finger(
        vertices[idx],
        vertex_normals[idx],
        points,
        normals,
        friction=MU,
        cone_edges=M,
        center=center,
        torque_scale=rho,
        friction_model="linearized",  # the paper's Table I: its cones are the polygons
        **kwargs,  # type: ignore[arg-type]
    )


def pick_contacts(
    vertices: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    rho: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """3 vertex indices whose wrenches have rank 6 and are not force closure."""
    while True:
        idx = rng.choice(len(vertices), 3, replace=False)
        w = primitive_wrenches(vertices[idx], normals[idx], MU, M, center, rho).reshape(-1, 6)
        sv = np.linalg.svd(w, compute_uv=False)
        if sv[-1] <= 1e-9 * sv[0]:
            continue
        if not fixed_cone(w).full_space:
            return idx


def run_object(
    name: str, mesh: trimesh.Trimesh, runs: int, seed: int
) -> dict[str, dict[str, float]]:
    frame = object_frame(mesh)
    vertices, normals, center, rho = frame
    rng = np.random.default_rng(seed)
    stats: dict[str, dict[str, float]] = {
        k: {"found": 0, "fp": 0, "diff": 0, "time": 0.0, "cpu": 0.0}
        for k in ["classic", *METHODS, "exact after classic"]
    }
    cand = primitive_wrenches(vertices, normals, MU, M, center, rho)
    sets = [pick_contacts(vertices, normals, center, rho, rng) for _ in range(runs)]

    def call(kwargs: dict[str, str], run: int) -> NthFingerResult:
        return nth_call(frame, sets[run], vertices, normals, bases=100, seed=seed + run, **kwargs)

    def timed(key: str, kwargs: dict[str, str], run: int) -> object:
        clear_cache()
        t, cpu = time.perf_counter(), time.process_time()
        res = call(kwargs, run)
        stats[key]["time"] += time.perf_counter() - t
        stats[key]["cpu"] += time.process_time() - cpu
        return res

    classic: list[np.ndarray] = []
    for run, idx in enumerate(sets):
        t, cpu = time.perf_counter(), time.process_time()
        classic.append(classic_nth_finger(cand[idx].reshape(-1, 6), cand).feasible)
        stats["classic"]["time"] += time.perf_counter() - t
        stats["classic"]["cpu"] += time.process_time() - cpu
        stats["classic"]["found"] += int(classic[-1].sum())
        # the exact call in the CPU caches classic's seconds of qhull left: timed, not scored
        timed("exact after classic", METHODS["exact"], run)
        print(
            f"  {name} run {run + 1}/{runs}: classic {int(classic[-1].sum())} solutions",
            file=sys.stderr,
        )
    for key, kwargs in METHODS.items():
        for run in range(runs):
            res = timed(key, kwargs, run)
            ok = classic[run]
            stats[key]["found"] += int((res.feasible & ok).sum())  # type: ignore[attr-defined]
            stats[key]["fp"] += int((res.feasible & ~ok).sum())  # type: ignore[attr-defined]
            stats[key]["diff"] += int((res.feasible != ok).sum())  # type: ignore[attr-defined]
            del res  # all bases: large arrays, freed before the next call
    return stats


def call_split(n_sets: int, seed: int, pause: float) -> dict[str, list[dict[str, float]]]:
    """Per-call stage times of the exact mode on torus1225 for ``n_sets`` seeded fixed-contact
    sets: each set cold (cone cache cleared), then warm (the same contacts 3 times: cone and
    certificate bases cached), back to back; then each set cold again after ``pause`` seconds
    idle (the CPU caches other processes refilled meanwhile). Rows: ``timings_ms`` plus wall and
    CPU ms."""
    frame = object_frame(benchmark_objects()["torus1225"])
    vertices, normals, center, rho = frame
    rng = np.random.default_rng(seed + 1000)
    sets = [pick_contacts(vertices, normals, center, rho, rng) for _ in range(n_sets)]
    calls: dict[str, list[dict[str, float]]] = {"cold": [], "warm": [], "idle": []}

    def one(idx: np.ndarray, kind: str) -> None:
        t, cpu = time.perf_counter(), time.process_time()
        res = nth_call(frame, idx, vertices, normals, method="exact")
        wall, cpu_ms = (time.perf_counter() - t) * 1e3, (time.process_time() - cpu) * 1e3
        calls[kind].append({**res.timings_ms, "wall": wall, "cpu": cpu_ms})

    for idx in sets:
        clear_cache()
        one(idx, "cold")
        for _ in range(3):
            one(idx, "warm")
    for idx in sets:
        clear_cache()
        time.sleep(pause)
        one(idx, "idle")
    return calls


def large_surface(n: int, repeats: int, seed: int) -> tuple[float, int, int, dict[str, float]]:
    """Median seconds to decide n surface samples of the torus exactly (cold cone cache), the
    feasible count, n, and the median ms per stage."""
    mesh = benchmark_objects()["torus1225"]
    points, faces = trimesh.sample.sample_surface(mesh, n, seed=seed)
    normals = mesh.face_normals[faces]
    frame = object_frame(mesh)
    vertices, vn, center, rho = frame
    rng = np.random.default_rng(seed)
    idx = pick_contacts(vertices, vn, center, rho, rng)
    times = []
    stages: list[dict[str, float]] = []
    feasible = 0
    for _ in range(repeats):
        clear_cache()
        t = time.perf_counter()
        res = nth_call(frame, idx, points, normals, method="exact")
        times.append(time.perf_counter() - t)
        stages.append(dict(res.timings_ms))
        feasible = int(res.feasible.sum())
    split = {k: statistics.median(s[k] for s in stages) for k in stages[0]}
    return statistics.median(times), feasible, n, split


def _split(rows: list[dict[str, float]]) -> str:
    keys = ("validate", "fixed_cone", "exact", "certificates")
    med = {k: statistics.median(r.get(k, 0.0) for r in rows) for k in (*keys, "wall")}
    parts = ", ".join(f"{k} {med[k]:.2f}" for k in keys)
    return f"{med['wall']:.2f} ms ({parts})"


def _doc(rows: list[tuple[str, dict[str, Any]]], args: argparse.Namespace) -> dict[str, Any]:
    """The table as JSON: per object, classic's solutions (mean per run) and seconds, and per
    method the share of classic's solutions found, the false positives (for exact: any
    disagreement) and the time as a share of classic's."""
    objects = []
    for name, s in rows:
        c = s["classic"]
        methods = {
            k: {
                "found_share": s[k]["found"] / c["found"] if c["found"] else None,
                "false_positives": int(s[k]["diff"] if k == "exact" else s[k]["fp"]),
                "time_share": s[k]["time"] / c["time"],
            }
            for k in METHODS
        }
        objects.append(
            {
                "object": name,
                "classic_solutions": c["found"] / args.runs,
                "classic_s": c["time"],
                "methods": methods,
            }
        )
    return {"mu": MU, "cone_edges": M, "runs": args.runs, "seed": args.seed, "objects": objects}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--large", type=int, default=100_000, help="surface candidates (0: skip)")
    parser.add_argument(
        "--large-seeds", default="0,11", help="comma-separated seeds of the large case"
    )
    parser.add_argument("--objects", nargs="*", default=None)
    parser.add_argument(
        "--calls", type=int, default=30, help="fixed sets for the torus1225 call split (0: skip)"
    )
    parser.add_argument(
        "--pause", type=float, default=0.2, help="idle seconds before each call of the idle split"
    )
    parser.add_argument("--json", metavar="PATH", help="also write the table as JSON to PATH")
    args = parser.parse_args(argv)
    load_before = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    t = time.perf_counter()
    warm_up()
    print(f"kernels compiled or loaded in {time.perf_counter() - t:.2f} s", file=sys.stderr)
    objects = benchmark_objects()
    names = args.objects or list(objects)
    rows = []
    checks: list[tuple[str, bool]] = []
    for name in names:
        stats = run_object(name, objects[name], args.runs, args.seed)
        rows.append((name, stats))
    head = "| object | classic sol. | classic s |" + "".join(
        f" {k} found | {k} FP | {k} time |" for k in METHODS
    )
    print(
        f"\nmu = {MU}, m = {M}, {args.runs} runs per object, seed {args.seed}; "
        "found and time as a share of classic on the same runs\n"
    )
    print(head)
    print("|" + "---|" * (3 + 3 * len(METHODS)))
    for name, s in rows:
        c = s["classic"]
        line = f"| {name} | {c['found'] / args.runs:.1f} | {c['time']:.2f} |"
        for k in METHODS:
            share = s[k]["found"] / c["found"] if c["found"] else float("nan")
            fp = s[k]["diff"] if k == "exact" else s[k]["fp"]
            line += f" {share:.1%} | {int(fp)} | {s[k]['time'] / c['time']:.2%} |"
        print(line)
    print(
        "\nCPU time (time.process_time: this process only, so less moved by other load on a "
        "shared machine) as a share of classic's, same runs:"
    )
    for name, s in rows:
        c = s["classic"]
        shares = ", ".join(f"{k} {s[k]['cpu'] / c['cpu']:.2%}" for k in METHODS)
        print(f"  {name}: classic {c['cpu']:.2f} s; {shares}")
    for name, s in rows:
        c = s["classic"]
        ex = s["exact"]
        checks.append((f"{name}: exact identical to classic", ex["diff"] == 0))
        checks.append((f"{name}: exact time <= 0.2% of classic", ex["time"] <= 0.002 * c["time"]))
        for k in ("paper", "random-100", "lp_margin-100", "all bases"):
            checks.append((f"{name}: {k} zero false positives", s[k]["fp"] == 0))
        lp, rnd, al = s["lp_margin-100"], s["random-100"], s["all bases"]
        checks.append(
            (f"{name}: lp_margin-100 >= 90% of all bases", lp["found"] >= 0.9 * al["found"])
        )
        checks.append((f"{name}: lp_margin-100 > random-100", lp["found"] > rnd["found"]))
        checks.append(
            (f"{name}: lp_margin-100 time <= 1% of classic", lp["time"] <= 0.01 * c["time"])
        )
    print(
        "\nexact timed right after classic's call on the same contacts (the CPU caches as "
        "seconds of qhull left them), as a share of classic:"
    )
    for name, s in rows:
        c, late = s["classic"], s["exact after classic"]
        print(
            f"  {name}: {late['time'] / c['time']:.2%} (CPU {late['cpu'] / c['cpu']:.2%}), "
            f"back to back {s['exact']['time'] / c['time']:.2%}"
        )
    if args.calls:
        calls = call_split(args.calls, args.seed, args.pause)
        cold = [r["wall"] for r in calls["cold"]]
        warm = [r["wall"] for r in calls["warm"]]
        fixed_work = statistics.median(cold) - statistics.median(warm)
        fixed_cpu = statistics.median(r["cpu"] for r in calls["cold"]) - statistics.median(
            r["cpu"] for r in calls["warm"]
        )
        print(
            f"\ntorus1225, exact, one call ({len(cold)} fixed sets cold, {len(warm)} warm, back to "
            f"back; then each set cold after {args.pause:g} s idle):"
        )
        print(f"  cold (new fixed contacts): median {_split(calls['cold'])}")
        print(
            f"  warm (same fixed contacts, cone and bases cached): median {_split(calls['warm'])}"
        )
        print(f"  fixed work per call (cold - warm medians): {fixed_work:.2f} ms")
        print(
            "  CPU time per call, medians: cold "
            f"{statistics.median(r['cpu'] for r in calls['cold']):.2f} ms, warm "
            f"{statistics.median(r['cpu'] for r in calls['warm']):.2f} ms, fixed work "
            f"{fixed_cpu:.2f} ms"
        )
        print(f"  cold after {args.pause:g} s idle: median {_split(calls['idle'])}")
        checks.append(("torus1225: exact call (cold) median <= 3 ms", statistics.median(cold) <= 3))
        checks.append(("torus1225: fixed work per call < 1 ms", fixed_work < 1.0))
    if args.large:
        for seed in (int(x) for x in args.large_seeds.split(",")):
            med, feas, n, split = large_surface(args.large, 3, seed)
            parts = ", ".join(
                f"{k} {split.get(k, 0.0):.1f}"
                for k in ("validate", "fixed_cone", "exact", "certificates")
            )
            print(
                f"\nexact mode, {n} surface candidates on torus1225, seed {seed}: median "
                f"{med:.3f} s over 3 runs ({feas} feasible; ms: {parts})"
            )
            checks.append((f"{n} surface candidates exact <= 0.15 s (seed {seed})", med <= 0.15))
    load_after = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"\nload averages (1, 5, 15 min): before {load_before}, after {load_after}")
    print_targets(checks)
    if args.json:
        write_json(args.json, "table1.py", sys.argv[1:] if argv is None else argv, _doc(rows, args))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
