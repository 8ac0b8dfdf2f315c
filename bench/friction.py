"""The true friction law against its linearisation, and soft fingers (issue 12).

Protocol (the paper's, as bench/table1.py): for each Table I object, ``--runs`` random sets of 3
non-aligned fixed contacts at vertices that are not force closure (mu = 0.5; here not even with
the 8-edge cones circumscribed about the Coulomb cones, so that every method has work); every
vertex is a candidate for the 4th finger. Every method runs on the same contacts in the same
process, BLAS on one thread, the fixed-cone cache cleared before every timed call (each pays
for its fixed cones, as a first query on new contacts does), the compiled kernels loaded first.

Reported, per object:

* ``found m=4/6/8``: the share of the Coulomb solutions that the linearised exact test finds
  with 4, 6, 8 edges (the paper's first cause of missed solutions, measured; the linearised
  cones are inscribed, so they never find more);
* ``time ratio``: the median over the runs of (Coulomb mode time / linearised exact time at
  m = 8), both with certificates; ``cpu``: the same with this process's CPU time (on a machine
  shared with other work the wall time also counts the waits for a core, which a call of a
  few milliseconds may or may not meet); ``conic``: the share of candidates that needed a conic
  program (the compiled decision or clarabel);
* ``flips lin / coul``: verdicts that change under ``--rotations`` random rotations of the
  object (summed over rotations and runs): the linearised exact test at m = 8, and Coulomb off
  the boundary (``|t*| > 1e-6``, ``t*`` the conic margin of every candidate, computed once per
  run); ``near``: candidates within that band;
* soft fingers (gamma = ``--gamma`` m): the solutions gained over hard fingers, linearised
  (m = 8 prism) and Coulomb (elliptic), and the time ratios soft / hard of each (medians over
  the runs), wall and CPU (the targets: CPU soft / hard <= 2x in both models).

Run: ``python bench/friction.py [--runs 5] [--rotations 20] [--seed 0] [--gamma 0.005]
[--repeat 1] [--bracket-edges M]`` (``--repeat r``: each timed call is the least of r calls,
cache cleared before each, against the scheduler's noise on a loaded machine; the counts do not
change; ``--bracket-edges M``: the Coulomb calls' brackets, hard and soft, with M edges
(``planner.closure.nth_finger.BRACKET_EDGES`` set for the run; default the engine's,
``planner.closure.bracket.BRACKET_EDGES``), which move no verdict; every call is made with
``cone_edges=8``)
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

os.environ["OPENBLAS_NUM_THREADS"] = os.environ.get("BENCH_BLAS_THREADS", "1")

import numpy as np
from _targets import print_targets
from scipy.spatial.transform import Rotation

from planner import nth_finger
from planner.closure import nth_finger as nth_finger_module
from planner.closure.bracket import BRACKET_EDGES, circumscribed_friction
from planner.closure.cone import clear_cache, fixed_cone
from planner.closure.coulomb import contact_basis, coulomb_margins
from planner.closure.exact import warm_up
from planner.closure.wrenches import primitive_wrenches
from planner.geometry.objects import benchmark_objects

MU = 0.5
BAND = 1e-6


def pick_contacts(v, n, c, rho, rng):  # type: ignore[no-untyped-def]
    """3 vertex indices, rank 6, not force closure even with circumscribed 8-edge cones."""
    mu_out = circumscribed_friction(MU, 8)
    while True:
        idx = rng.choice(len(v), 3, replace=False)
        w = primitive_wrenches(v[idx], n[idx], MU, 6, c, rho).reshape(-1, 6)
        sv = np.linalg.svd(w, compute_uv=False)
        if sv[-1] <= 1e-9 * sv[0]:
            continue
        if not fixed_cone(
            primitive_wrenches(v[idx], n[idx], mu_out, 8, c, rho).reshape(-1, 6)
        ).full_space:
            return idx


REPEAT = [1]


def timed(fn):  # type: ignore[no-untyped-def]
    """``fn()``, its wall time and its CPU time (this process's; BLAS on one thread and the
    kernels single-threaded, so on a machine shared with other work the CPU time is the
    call's own cost while the wall time also counts the waits for a core): each the least of
    ``--repeat`` calls, the cone cache cleared before each (on a loaded machine a single
    call's time is mostly the scheduler's)."""
    best, best_cpu = float("inf"), float("inf")
    for _ in range(REPEAT[0]):
        clear_cache()
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t)
        best_cpu = min(best_cpu, time.process_time() - c)
    return out, best, best_cpu


def run_object(mesh, runs: int, rotations: int, gamma: float, seed: int) -> dict[str, float]:  # type: ignore[no-untyped-def]
    v = np.asarray(mesh.vertices)
    n = np.asarray(mesh.vertex_normals)
    c = np.asarray(mesh.center_mass)
    rho = float(np.max(np.linalg.norm(v - c, axis=1)))
    rng = np.random.default_rng(seed)
    acc = {
        k: 0.0
        for k in (
            "coul",
            "lin4",
            "lin6",
            "lin8",
            "conic",
            "cand",
            "flip_lin",
            "flip_coul",
            "near",
            "soft_lin",
            "hard_lin",
            "soft_coul",
        )
    }
    ratios, cpu_ratios, soft_lin_r, soft_coul_r = [], [], [], []
    soft_lin_cpu, soft_coul_cpu = [], []
    for _ in range(runs):
        idx = pick_contacts(v, n, c, rho, rng)

        def call(pts=v, nrm=n, ctr=c, idx=idx, **kw):  # type: ignore[no-untyped-def]
            kw.setdefault("cone_edges", 8)
            kw.setdefault("friction_model", "linearized")  # the baseline (not the default)
            return nth_finger(
                pts[idx], nrm[idx], pts, nrm, friction=MU, center=ctr, torque_scale=rho, **kw
            )

        lin8, t_lin, c_lin = timed(lambda: call())
        coul, t_coul, c_coul = timed(lambda: call(friction_model="coulomb"))
        ratios.append(t_coul / t_lin)
        cpu_ratios.append(c_coul / c_lin)
        acc["coul"] += coul.feasible.sum()
        acc["conic"] += coul.n_conic
        acc["cand"] += len(v)
        acc["lin8"] += (lin8.feasible & coul.feasible).sum()
        for m in (4, 6):
            acc[f"lin{m}"] += (call(cone_edges=m).feasible & coul.feasible).sum()
        t_star, _ = coulomb_margins(
            contact_basis(v[idx], n[idx], c, rho, False),
            contact_basis(v, n, c, rho, False),
            MU,
            0.0,
        )
        off = np.abs(t_star) > BAND
        acc["near"] += (~off).sum()
        for r in Rotation.random(rotations, random_state=int(rng.integers(2**31))):
            rv, rn, rc = r.apply(v.copy()), r.apply(n.copy()), r.apply(c.copy())
            acc["flip_lin"] += (call(rv, rn, rc).feasible != lin8.feasible).sum()
            rot = call(rv, rn, rc, friction_model="coulomb", certify=False)
            acc["flip_coul"] += (rot.feasible[off] != coul.feasible[off]).sum()
        soft_l, t_sl, c_sl = timed(lambda: call(torsional_friction=gamma))
        soft_c, t_sc, c_sc = timed(lambda: call(torsional_friction=gamma, friction_model="coulomb"))
        acc["hard_lin"] += lin8.feasible.sum()
        acc["soft_lin"] += soft_l.feasible.sum()
        acc["soft_coul"] += soft_c.feasible.sum()
        soft_lin_r.append(t_sl / t_lin)
        soft_coul_r.append(t_sc / t_coul)
        soft_lin_cpu.append(c_sl / c_lin)
        soft_coul_cpu.append(c_sc / c_coul)
        print(
            f"  run: coulomb {int(coul.feasible.sum())}, linearised m=8 "
            f"{int(lin8.feasible.sum())}, conic {coul.n_conic}, "
            f"{t_lin * 1e3:.1f} / {t_coul * 1e3:.1f} ms",
            file=sys.stderr,
        )
    acc["ratio"] = statistics.median(ratios)
    acc["cpu_ratio"] = statistics.median(cpu_ratios)
    acc["t_lin"] = t_lin
    acc["soft_lin_ratio"] = statistics.median(soft_lin_r)
    acc["soft_coul_ratio"] = statistics.median(soft_coul_r)
    acc["soft_lin_cpu"] = statistics.median(soft_lin_cpu)
    acc["soft_coul_cpu"] = statistics.median(soft_coul_cpu)
    return acc


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--rotations", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--gamma", type=float, default=0.005)
    parser.add_argument("--objects", nargs="*", default=None)
    parser.add_argument(
        "--repeat", type=int, default=1, help="time each call as the least of this many"
    )
    parser.add_argument(
        "--bracket-edges",
        type=int,
        default=BRACKET_EDGES,
        help="edges of the Coulomb calls' brackets (the engine's BRACKET_EDGES by default)",
    )
    args = parser.parse_args(argv)
    REPEAT[0] = max(1, args.repeat)
    nth_finger_module.BRACKET_EDGES = args.bracket_edges  # read at each Coulomb call
    warm_up()
    objects = benchmark_objects()
    names = args.objects or list(objects)
    rows = [
        (name, run_object(objects[name], args.runs, args.rotations, args.gamma, args.seed))
        for name in names
    ]
    print(
        f"\nmu = {MU}, {args.runs} runs per object, {args.rotations} rotations per run, "
        f"seed {args.seed}, soft gamma = {args.gamma} m; times: medians over the runs"
        f" (each the least of {REPEAT[0]} calls); Coulomb brackets of "
        f"{nth_finger_module.BRACKET_EDGES} edges\n"
    )
    print(
        "| object | Coulomb sol. | found m=4 | m=6 | m=8 | time coul/lin m=8 | cpu coul/lin | "
        "conic | flips lin | flips coul (off band) | near band | soft gain lin | soft gain coul | "
        "soft/hard time lin | soft/hard time coul | soft/hard cpu lin | soft/hard cpu coul |"
    )
    print("|" + "---|" * 17)
    checks: list[tuple[str, bool]] = []
    for name, a in rows:
        coul = a["coul"]
        gain_l = (a["soft_lin"] - a["hard_lin"]) / max(a["hard_lin"], 1)
        gain_c = (a["soft_coul"] - coul) / max(coul, 1)
        print(
            f"| {name} | {coul / args.runs:.1f} | {a['lin4'] / coul:.1%} | {a['lin6'] / coul:.1%} "
            f"| {a['lin8'] / coul:.1%} | {a['ratio']:.2f}x | {a['cpu_ratio']:.2f}x | "
            f"{a['conic'] / a['cand']:.1%} | "
            f"{int(a['flip_lin'])} | {int(a['flip_coul'])} | {int(a['near'])} | {gain_l:+.1%} | "
            f"{gain_c:+.1%} | {a['soft_lin_ratio']:.2f}x | {a['soft_coul_ratio']:.2f}x | "
            f"{a['soft_lin_cpu']:.2f}x | {a['soft_coul_cpu']:.2f}x |"
        )
        checks.append(
            (f"{name}: Coulomb / linearised exact time <= 1.5x at m = 8", a["ratio"] <= 1.5)
        )
        checks.append((f"{name}: 0 Coulomb flips off the boundary", a["flip_coul"] == 0))
        checks.append((f"{name}: linearised finds <= 100% of Coulomb", a["lin8"] <= coul))
        for model in ("lin", "coul"):
            checks.append(
                (
                    f"{name}: soft / hard time <= 2x, {model} (cpu)",
                    a[f"soft_{model}_cpu"] <= 2.0,
                )
            )
    print_targets(checks)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
