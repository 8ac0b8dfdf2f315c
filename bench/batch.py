"""Batch throughput: the local process pool at 1 and 2 workers, and Ray at 2 workers.

The manifest: 200 plan jobs over the four demo objects (``planner.objects.benchmark_objects``:
box602, torus1225, icosphere642, cylinder546, written as STL files and given by path), 50 per
object, each with 3 fixed fingertips at seeded random vertices, a random friction in [0.3, 0.9],
vertex candidates, the exact test, the demo finger (4 mm, 30 mm link, 1 mm clearance), a table
under the object, top 10 by epsilon. The jobs are the same for every engine, in the same order.

For each engine ``run_batch`` runs the whole manifest into a fresh directory (``--repeat`` times,
alternating the engines, the median reported). Two rates:

* end to end: jobs / wall time of ``run_batch`` (starting the planning pool or Ray included);
* steady: jobs finished per second from the 10th finished job to the last (from
  ``finished_at`` in results.parquet), i.e. without start-up.

Ratios (steady rates): Ray's overhead, local 2 workers / Ray 2 workers (goal <= 1.2), and the
scaling of the local pool, 2 workers / 1 worker (goal >= 1.8). The documents of the three runs
are compared (they must be equal up to timings).

Run: ``python bench/batch.py [--jobs 200] [--repeat 1]``
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from planner.objects import DEMO_FINGER, benchmark_objects
from service.batch import RESULTS, run_batch


def _manifest(root: Path, jobs: int, seed: int) -> Path:
    rng = np.random.default_rng(seed)
    objects = benchmark_objects()
    per = -(-jobs // len(objects))
    lines = [
        {
            "defaults": {
                "job": "plan",
                "finger": dict(zip(("radius", "length", "clearance"), DEMO_FINGER, strict=True)),
                "top_k": 10,
                "method": "exact",
            }
        }
    ]
    n = 0
    for name, mesh in objects.items():
        path = root / f"{name}.stl"
        mesh.export(path)
        v = np.asarray(mesh.vertices)
        zmin = float(v[:, 2].min())
        for _ in range(per):
            if n == jobs:
                break
            picks = rng.choice(len(v), size=3, replace=False)
            lines.append(
                {
                    "mesh": {"path": path.name},
                    "contacts": [{"position": v[i].tolist()} for i in picks],
                    "friction": round(float(rng.uniform(0.3, 0.9)), 3),
                    "obstacles": [
                        {"type": "plane", "point": [0.0, 0.0, zmin], "normal": [0.0, 0.0, 1.0]}
                    ],
                }
            )
            n += 1
    manifest = root / "manifest.jsonl"
    manifest.write_text("".join(json.dumps(x) + "\n" for x in lines))
    return manifest


def _steady(out: Path, skip: int = 10) -> float:
    done = sorted(r["finished_at"] for r in pq.read_table(out / RESULTS).to_pylist())
    if len(done) <= skip + 1:
        return float("nan")
    return (len(done) - skip) / (done[-1] - done[skip - 1])


def _docs(out: Path) -> dict[str, Any]:
    docs = {}
    for r in pq.read_table(out / RESULTS).to_pylist():
        doc = json.loads((out / r["result_file"]).read_bytes())
        doc.pop("timings_ms", None)
        docs[r["job_hash"]] = doc
    return docs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    logging.getLogger("ray").setLevel(logging.WARNING)

    engines: list[tuple[str, dict[str, Any]]] = [
        ("local, 1 worker", {"workers": 1}),
        ("local, 2 workers", {"workers": 2}),
        ("Ray, 2 workers", {"workers": 2, "ray": True}),
    ]
    results: dict[str, dict[str, list[float]]] = {
        name: {"e2e": [], "steady": [], "seconds": []} for name, _ in engines
    }
    with tempfile.TemporaryDirectory(prefix="grasp-bench-batch-") as tmp:
        root = Path(tmp)
        manifest = _manifest(root, args.jobs, args.seed)
        reference: dict[str, Any] | None = None
        failed = set()
        for rep in range(args.repeat):
            for name, kw in engines:
                out = root / f"out-{rep}-{name.replace(' ', '').replace(',', '-')}"
                t = time.perf_counter()
                report = run_batch(manifest, out, **kw)
                wall = time.perf_counter() - t
                assert report.ran == args.jobs, report
                results[name]["e2e"].append(report.ran / wall)
                results[name]["steady"].append(_steady(out))
                results[name]["seconds"].append(wall)
                failed.add(report.failed)
                docs = _docs(out)
                if reference is None:
                    reference = docs
                elif docs != reference:
                    raise SystemExit(f"{name}: the documents differ from the first run's")
        ok = sum(1 for d in (reference or {}).values() if "grasps" in d)

    print(
        f"\n{args.jobs} plan jobs over 4 demo objects (STL files), {ok} planned, "
        f"{args.jobs - ok} failed (recorded problems), on a machine with {os.cpu_count()} CPUs; "
        f"median of {args.repeat} run(s) per engine\n"
    )
    print("| engine | wall s | jobs/s end to end | jobs/s steady |")
    print("|---|---|---|---|")
    med = {n: {k: statistics.median(v) for k, v in r.items()} for n, r in results.items()}
    for name, _ in engines:
        m = med[name]
        print(f"| {name} | {m['seconds']:.1f} | {m['e2e']:.2f} | {m['steady']:.2f} |")
    local1, local2, ray2 = (med[n] for n, _ in engines)
    overhead = local2["steady"] / ray2["steady"]
    scaling = local2["steady"] / local1["steady"]
    print(
        f"\nRay overhead (local 2 / Ray 2, steady): {overhead:.2f}x "
        f"(end to end {local2['e2e'] / ray2['e2e']:.2f}x)"
    )
    print(
        f"scaling of the local pool (2 workers / 1, steady): {scaling:.2f}x "
        f"(end to end {local2['e2e'] / local1['e2e']:.2f}x)"
    )
    print("the three engines' documents are identical (up to timings)")
    print("\ntargets:")
    print(f"  {'PASS' if overhead <= 1.2 else 'FAIL'}  Ray overhead <= 1.2x at equal workers")
    print(f"  {'PASS' if scaling >= 1.8 else 'FAIL'}  scaling 2 vs 1 workers >= 1.8x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
