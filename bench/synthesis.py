"""Whole-grasp synthesis: time to 10 diverse force-closure grasps, and how good they are.

Four cases: torus1225 and box602 with their vertices as candidates, and torus100k (100,352
faces, ``planner.geometry.objects.torus(grid=224)``) twice: with its 50,176 vertices as
candidates (every
exact query then decides tens of thousands of candidates: three times the budget) and with 5,000
seeded surface samples. Every run: 4 fingers, friction 0.5, 6 cone edges, a finger of radius
4 mm, link 30 mm, clearance 1 mm, a table at the object's lowest point, grasps pairwise more
than 5% of the bounding-box diagonal apart (finger by finger under the best matching of their
contacts: ``planner.synthesis``'s default).

Three methods, each given the case's wall-clock budget (``--budget`` seconds) in this process:

* ``guided``: ``synthesize(strategy="guided")``, searching until the budget runs out;
* ``random``: ``synthesize(strategy="random")``, the paper's protocol (random n-1 fingers, the
  exact n-th), the same way;
* ``sampler``: what GraspIt!-style samplers do: n random candidates, the classic hull test
  (``planner.closure.classic.hull_force_closure``), then the finger collision checks for those that
  are force closure (the object and table check cached per candidate), held under the same
  diversity rule (a better grasp replaces the worse ones within the separation).

Per method: the time to 10 (when 10 pairwise-diverse collision-free force-closure grasps were
first held), how many are returned, and the best and median epsilon of the 10 returned; each
the median over ``--seeds`` seeds. Then the ratios: guided's median epsilon over random's
(target >= 1.5), the sampler's time to 10 over guided's, and the target of 10 grasps on
torus1225 in under 1 s (guided).

Then, on torus1225 at the same budget, what each part of ``guided`` is worth: without climbing
its starts on the bounds, without ranking them either (random starts, climbed by the same exact
moves), without the moves (the ranked and bound-climbed starts alone), and ``random``; and the
default call (``attempts`` = 2 x count, no budget pressure): its total time and epsilons.

Run: ``python bench/synthesis.py [--budget 2] [--seeds 3]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
from _targets import write_json

from planner.closure.classic import hull_force_closure
from planner.closure.wrenches import primitive_wrenches
from planner.geometry.collision import FingerModel, Plane, check_fingers, finger_distances
from planner.geometry.mesh import MeshInfo, mesh_from_arrays
from planner.geometry.objects import DEMO_FINGER, box602, torus, torus1225
from planner.synthesis import SEPARATION_FRACTION, SearchTuning, grasp_distance, synthesize

FINGERS, COUNT, MU, M = 4, 10, 0.5, 6
FINGER = FingerModel(*DEMO_FINGER)


@dataclass
class Outcome:
    """One method's run: time to COUNT grasps (s; None: never), the epsilons it returns."""

    to_count: float | None
    eps: list[float]
    tried: int  # attempts (synthesis) or samples (sampler)


def _table(info: MeshInfo) -> Plane:
    return Plane([0.0, 0.0, float(np.asarray(info.mesh.vertices)[:, 2].min())], [0.0, 0.0, 1.0])


@dataclass
class Case:
    """An object, where fingers may stand, and the budget each method gets."""

    name: str
    info: MeshInfo
    budget: float
    samples: int = 0  # 0: the vertices; else this many seeded surface samples

    @property
    def options(self) -> dict[str, Any]:
        if self.samples:
            return {"candidates": "surface", "samples": self.samples}
        return {"candidates": "vertices"}

    def candidates(self, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """(C, 3) points and normals, as synthesize makes them for ``seed``."""
        mesh = self.info.mesh
        if not self.samples:
            return np.asarray(mesh.vertices), np.asarray(mesh.vertex_normals)
        pts, face = trimesh.sample.sample_surface(mesh, self.samples, seed=seed)
        return np.asarray(pts), np.asarray(mesh.face_normals)[face]

    @property
    def label(self) -> str:
        n = self.samples or len(self.info.mesh.vertices)
        return f"{n} {'surface samples' if self.samples else 'vertices'}"


def _synthesis(info: MeshInfo, strategy: str, budget: float, seed: int, **kw: Any) -> Outcome:
    r = synthesize(
        info,
        fingers=FINGERS,
        count=COUNT,
        friction=MU,
        cone_edges=M,
        finger=FINGER,
        obstacles=[_table(info)],
        strategy=strategy,  # type: ignore[arg-type]
        seed=seed,
        time_budget_s=budget,
        **{"attempts": 10**8, **kw},
    )
    to = r.timings_ms.get("to_count")
    return Outcome(None if to is None else to / 1e3, [g.epsilon for g in r.grasps], r.attempts_made)


def _sampler(case: Case, seed: int) -> Outcome:
    """n random candidates, the classic hull test, then collisions; diverse as synthesize."""
    info, budget = case.info, case.budget
    t0 = time.perf_counter()
    v, vn = case.candidates(seed)
    c, rho = np.asarray(info.center_of_mass), float(info.torque_scale)
    sep = SEPARATION_FRACTION * float(np.linalg.norm(info.extents))
    table = _table(info)
    rng = np.random.default_rng(seed)
    state = np.full(len(v), -1, dtype=np.int8)  # finger vs object and table: 1 free, 0 not
    held: list[tuple[np.ndarray, float]] = []
    to_count: float | None = None
    samples = 0
    while time.perf_counter() - t0 < budget:
        idx = rng.choice(len(v), FINGERS, replace=False)
        samples += 1
        p, q = v[idx], vn[idx]
        gap = np.linalg.norm(p[:, None] - p[None], axis=2)
        np.fill_diagonal(gap, np.inf)
        if gap.min() < 2.0 * FINGER.radius:
            continue
        test = hull_force_closure(primitive_wrenches(p, q, MU, M, c, rho).reshape(-1, 6))
        if not test.force_closure:
            continue
        todo = idx[state[idx] < 0]
        if len(todo):
            rep = check_fingers(
                info, np.zeros((0, 3)), np.zeros((0, 3)), v[todo], vn[todo], FINGER, [table]
            )
            state[todo] = rep.collision_free
        if not (state[idx] == 1).all():
            continue
        d = finger_distances(p, q, p, q, FINGER)
        np.fill_diagonal(d, np.inf)
        if d.min() < FINGER.clearance:
            continue
        near = [h for h in held if grasp_distance(v[h[0]], p) <= sep]
        if any(h[1] >= test.distance for h in near):
            continue
        held = [h for h in held if not any(h is x for x in near)] + [(idx, test.distance)]
        if to_count is None and len(held) >= COUNT:
            to_count = time.perf_counter() - t0
    eps = sorted((e for _, e in held), reverse=True)[:COUNT]
    return Outcome(to_count, eps, samples)


def _median(values: list[float | None]) -> float | None:
    known = [x for x in values if x is not None]
    return statistics.median(known) if len(known) == len(values) else None


def _summary(runs: list[Outcome]) -> dict[str, Any]:
    return {
        "to_count": _median([r.to_count for r in runs]),
        "never": sum(r.to_count is None for r in runs),
        "returned": statistics.median(len(r.eps) for r in runs),
        "best": statistics.median(max(r.eps, default=0.0) for r in runs),
        "median": statistics.median(statistics.median(r.eps) if r.eps else 0.0 for r in runs),
        "tried": statistics.median(r.tried for r in runs),
    }


def _run_doc(r: Outcome) -> dict[str, Any]:
    """One seed's run as JSON: the time to COUNT (s, None: never), the epsilons returned."""
    return {"to_count": r.to_count, "epsilons": r.eps, "tried": r.tried}


def _fmt_time(s: dict[str, Any], runs: int) -> str:
    if s["to_count"] is None:
        return f"not in {s['never']} of {runs}"
    return f"{s['to_count']:.2f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=float, default=2.0, help="seconds per run (2)")
    parser.add_argument("--seeds", type=int, default=3, help="seeds per method (3)")
    parser.add_argument("--json", metavar="PATH", help="also write the tables as JSON to PATH")
    args = parser.parse_args(argv)
    seeds = list(range(args.seeds))
    b = args.budget
    small, box, big = (
        mesh_from_arrays(np.asarray(m.vertices), np.asarray(m.faces))
        for m in (torus1225(), box602(), torus(grid=224))
    )
    cases = [
        Case("torus1225", small, b),
        Case("box602", box, b),
        Case("torus100k", big, 3 * b),
        Case("torus100k", big, b, samples=5000),
    ]
    for info in (small, box, big):  # build each mesh's fcl BVH before any timed run
        v, vn = np.asarray(info.mesh.vertices)[:1], np.asarray(info.mesh.vertex_normals)[:1]
        check_fingers(info, np.zeros((0, 3)), np.zeros((0, 3)), v, vn, FINGER)

    print(
        f"\n{FINGERS} fingers, friction {MU}, {M} cone edges, finger {FINGER.radius * 1e3:g} mm / "
        f"{FINGER.length * 1e3:g} mm / clearance {FINGER.clearance * 1e3:g} mm, a table; "
        f"{COUNT} grasps; medians over {args.seeds} seeds\n"
    )
    print(
        "| object | candidates | budget s | method | time to 10 (s) | returned | best epsilon | "
        "median epsilon | attempts or samples |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    table: dict[tuple[int, str], dict[str, Any]] = {}
    doc_cases: list[dict[str, Any]] = [
        {"object": c.name, "candidates": c.label, "budget_s": c.budget, "methods": {}}
        for c in cases
    ]
    for i, case in enumerate(cases):
        for method in ("guided", "random", "sampler"):
            runs = [
                _sampler(case, seed)
                if method == "sampler"
                else _synthesis(case.info, method, case.budget, seed, **case.options)
                for seed in seeds
            ]
            s = _summary(runs)
            table[(i, method)] = s
            doc_cases[i]["methods"][method] = {**s, "runs": [_run_doc(r) for r in runs]}
            print(
                f"| {case.name} | {case.label} | {case.budget:g} | {method} | "
                f"{_fmt_time(s, len(runs))} | {s['returned']:g} | {s['best']:.4f} | "
                f"{s['median']:.4f} | {s['tried']:g} |"
            )

    print("\nratios (same object, same budget):")
    checks = []
    for i, case in enumerate(cases):
        g, r, smp = table[(i, "guided")], table[(i, "random")], table[(i, "sampler")]
        some = g["returned"] > 0 and r["returned"] > 0
        ratio = g["median"] / r["median"] if some else float("nan")
        where = f"{case.name} ({case.label})"
        print(f"  {where}: guided median epsilon / random's = {ratio:.2f}", end="")
        if g["returned"] < COUNT or r["returned"] < COUNT:
            print(f" (of the {g['returned']:g} and {r['returned']:g} they returned)", end="")
        if g["to_count"] and smp["to_count"]:
            print(f"; sampler time to 10 / guided's = {smp['to_count'] / g['to_count']:.1f}")
        elif g["to_count"]:
            print(
                f"; the sampler did not reach 10 in {case.budget:g} s (in "
                f"{smp['never']} of {len(seeds)} seeds; ratio > "
                f"{case.budget / g['to_count']:.1f})"
            )
        else:
            print()
        ok = bool(ratio >= 1.5) and g["returned"] >= r["returned"]
        checks.append((f"{where}: guided median epsilon >= 1.5 x random's", ok))
    t = table[(0, "guided")]["to_count"]
    checks.append(("torus1225: 10 grasps in under 1 s (guided)", t is not None and t < 1.0))

    print(f"\nwhat guided's parts are worth (torus1225, {b:g} s, medians over the seeds):\n")
    print("| variant | time to 10 (s) | best epsilon | median epsilon | starts or draws |")
    print("|---|---|---|---|---|")
    variants: list[tuple[str, SearchTuning | None]] = [
        ("guided", SearchTuning()),
        ("guided, starts not climbed on the bounds", SearchTuning(proxy_rounds=0)),
        ("guided, random starts", SearchTuning(sets_per_start=1, proxy_rounds=0)),
        ("guided, no moves (ranked starts only)", SearchTuning(moves=False)),
        ("random (the paper's protocol)", None),
    ]
    doc_variants: list[dict[str, Any]] = []
    for label, tuning in variants:
        if tuning is None:
            s = table[(0, "random")]
        else:
            runs = [_synthesis(small, "guided", b, x, tuning=tuning) for x in seeds]
            s = _summary(runs)
        print(
            f"| {label} | {_fmt_time(s, len(seeds))} | {s['best']:.4f} | {s['median']:.4f} | "
            f"{s['tried']:g} |"
        )
        doc_variants.append({"variant": label, **s})

    print("\nthe default call (attempts 2 x count, seed 0; time budget 60 s, not reached):\n")
    print("| object | strategy | total s | returned | best epsilon | median epsilon |")
    print("|---|---|---|---|---|---|")
    doc_default: list[dict[str, Any]] = []
    for name, info in (("torus1225", small), ("box602", box)):
        for strategy in ("guided", "random"):
            t0 = time.perf_counter()
            res = synthesize(
                info,
                fingers=FINGERS,
                count=COUNT,
                friction=MU,
                cone_edges=M,
                finger=FINGER,
                obstacles=[_table(info)],
                strategy=strategy,
                time_budget_s=60.0,
            )
            eps = [g.epsilon for g in res.grasps]
            doc_default.append(
                {"object": name, "strategy": strategy, "total_s": time.perf_counter() - t0}
                | {"epsilons": eps}
            )
            print(
                f"| {name} | {strategy} | {time.perf_counter() - t0:.2f} | {len(eps)} | "
                f"{max(eps, default=0):.4f} | {statistics.median(eps) if eps else 0:.4f} |"
            )

    print("\ntargets:")
    for label, ok in checks:
        print(f"  {'PASS' if ok else 'FAIL'}  {label}")
    if args.json:
        doc = {
            "fingers": FINGERS,
            "count": COUNT,
            "friction": MU,
            "cone_edges": M,
            "budget_s": b,
            "seeds": seeds,
            "cases": doc_cases,
            "variants": doc_variants,
            "default_call": doc_default,
            "targets": [{"target": label, "met": ok} for label, ok in checks],
        }
        write_json(args.json, "synthesis.py", sys.argv[1:] if argv is None else argv, doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
