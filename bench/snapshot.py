"""Behaviour snapshots: the documents a fixed set of requests produce, for before/after checks.

A restructuring (of the service's rooms, of the library's parameter objects) must not change a
single answer. This script runs a fixed, seeded set of requests through the public faces and
writes each answer's JSON document (timings removed: they are the only part that may change)
to ``OUT/NAME.json``:

* plans (``planner.plan``) on the demo torus and the benchmark box: exact and sufficient,
  linearised and Coulomb, hard and soft fingers, vertex and surface candidates, with a finger
  model and a table;
* syntheses (``planner.synthesize``) of both strategies, on a clock that never moves, so the
  budget never ends them and the documents depend on the seed only;
* evaluations (``planner.evaluate_grasp``) of force-closure and non-force-closure grasps;
* the CLI's ``plan --json`` and ``synthesize --json`` documents and a ``batch`` run's per-job
  documents over a small manifest (plans and grasps jobs, one failing job).

Run: ``python bench/snapshot.py OUT`` before and after a change, then
``python bench/snapshot.py --compare BEFORE AFTER`` (exit 1 and the differing names when any
document differs).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

import planner
from planner import Contact, FingerModel, Plane
from planner.geometry.objects import box602, torus1225

#: the demo problem's fixed fingertips on torus1225 (as the service's example)
TORUS_CONTACTS = [[0.07, 0.0, 0.0], [-0.035, 0.0606, 0.0], [-0.035, -0.0606, 0.0]]
BOX_CONTACTS = [[0.05, 0.0, 0.01], [-0.05, 0.012, 0.0], [0.0, 0.05, -0.02]]
FINGER = FingerModel(radius=0.004, length=0.03, clearance=0.001)


def _scrub(doc: Any) -> Any:
    """``doc`` without its timings (every ``timings_ms`` key, at any depth)."""
    if isinstance(doc, dict):
        return {k: _scrub(v) for k, v in doc.items() if k != "timings_ms"}
    if isinstance(doc, list):
        return [_scrub(v) for v in doc]
    return doc


def _still() -> float:
    return 0.0


def library_documents() -> dict[str, Any]:
    """NAME -> document of each library request."""
    torus = planner.mesh_from_arrays(torus1225().vertices, torus1225().faces)
    box = planner.mesh_from_arrays(box602().vertices, box602().faces)
    table = [Plane(point=[0.0, 0.0, float(torus.mesh.bounds[0][2])], normal=[0.0, 0.0, 1.0])]
    docs: dict[str, Any] = {}
    lin = {"friction_model": "linearized"}  # the names without "coulomb": the paper's polygons
    plans: dict[str, tuple[Any, list[list[float]], dict[str, Any]]] = {
        "plan_torus_exact": (torus, TORUS_CONTACTS, {"finger": FINGER, "obstacles": table, **lin}),
        "plan_torus_sufficient": (
            torus,
            TORUS_CONTACTS,
            {"method": "sufficient", "seed": 3, **lin},
        ),
        "plan_torus_coulomb": (torus, TORUS_CONTACTS, {"friction_model": "coulomb"}),
        "plan_torus_soft": (
            torus,
            TORUS_CONTACTS,
            {"torsional_friction": 0.005, "cone_edges": 6, **lin},
        ),
        "plan_torus_surface": (
            torus,
            TORUS_CONTACTS,
            {"candidates": "surface", "samples": 3000, "seed": 7, "rank_by": "margin", **lin},
        ),
        "plan_box_exact": (
            box,
            BOX_CONTACTS,
            {"friction": 0.4, "finger": FINGER, "top_k": 30, **lin},
        ),
        "plan_box_coulomb_soft": (
            box,
            BOX_CONTACTS,
            {"friction_model": "coulomb", "torsional_friction": 0.004},
        ),
    }
    for name, (mesh, contacts, options) in plans.items():
        result = planner.plan(mesh, [Contact(p) for p in contacts], **options)
        docs[name] = result.to_dict(include_feasible=True)
    for strategy in ("guided", "random"):
        for fingers in (3, 4):
            result = planner.synthesize(
                torus,
                fingers=fingers,
                count=4,
                strategy=strategy,
                seed=5,
                finger=FINGER,
                obstacles=table,
                clock=_still,
            )
            docs[f"synthesize_torus_{strategy}_{fingers}"] = result.to_dict()
    result = planner.synthesize(box, fingers=4, count=3, torsional_friction=0.004, clock=_still)
    docs["synthesize_box_soft"] = result.to_dict()
    best = docs["plan_torus_exact"]["grasps"][0]["position"]
    for name, contacts, options in (
        ("evaluate_torus_fc", [*TORUS_CONTACTS, best], lin),
        ("evaluate_torus_three", TORUS_CONTACTS, lin),
        ("evaluate_torus_coulomb", [*TORUS_CONTACTS, best], {"friction_model": "coulomb"}),
        ("evaluate_box_soft", BOX_CONTACTS, {"torsional_friction": 0.01, "friction": 0.8, **lin}),
    ):
        evaluation = planner.evaluate_grasp(
            torus if "torus" in name else box, [Contact(p) for p in contacts], **options
        )
        docs[name] = evaluation.to_dict()
    return docs


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "service.cli", *args], capture_output=True, text=True, check=False
    )


def face_documents(work: Path) -> dict[str, Any]:
    """NAME -> document of each CLI request (plan, synthesize, a batch run's jobs)."""
    torus = torus1225()
    torus.export(work / "torus.stl")
    box602().export(work / "box.obj")
    docs: dict[str, Any] = {}
    contacts = [arg for p in TORUS_CONTACTS for arg in ("--contact", ",".join(map(str, p)))]
    run = _cli("plan", str(work / "torus.stl"), *contacts, "--json", "--top", "8")
    docs["cli_plan"] = {"code": run.returncode, "doc": json.loads(run.stdout or "null")}
    run = _cli(
        "synthesize", str(work / "torus.stl"), "--count", "3", "--seed", "2",
        "--attempts", "6", "--json",
    )  # fmt: skip
    docs["cli_synthesize"] = {"code": run.returncode, "doc": json.loads(run.stdout or "null")}
    jobs = [
        {"mesh": {"path": "torus.stl"}, "contacts": [{"position": p} for p in TORUS_CONTACTS]},
        {"mesh": {"path": "*.obj"}, "contacts": [{"position": p} for p in BOX_CONTACTS]},
        {"job": "grasps", "mesh": {"path": "box.obj"}, "count": 2, "attempts": 4, "seed": 1},
        {"mesh": {"path": "missing.stl"}, "contacts": [{"position": p} for p in BOX_CONTACTS]},
    ]
    manifest = work / "jobs.jsonl"
    manifest.write_text("".join(json.dumps(j) + "\n" for j in jobs))
    run = _cli("batch", str(manifest), "--out", str(work / "out"), "--workers", "1")
    docs["cli_batch_code"] = run.returncode
    for path in sorted((work / "out").rglob("*.json")):
        key = path.relative_to(work / "out").with_suffix("").as_posix().replace("/", "_")
        docs[f"cli_batch_{key}"] = json.loads(path.read_text())
    return docs


def write(out: Path) -> int:
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        docs = {**library_documents(), **face_documents(Path(tmp))}
    for name, doc in docs.items():
        text = json.dumps(_scrub(doc), indent=1, sort_keys=True, default=_number)
        text = text.replace(tmp, "WORK")  # the batch run's error details name the folder
        (out / f"{name}.json").write_text(text + "\n")
    print(f"{len(docs)} documents written to {out}")
    return 0


def _number(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON: {type(value).__name__}")


def compare(before: Path, after: Path) -> int:
    names = sorted({p.name for p in before.glob("*.json")} | {p.name for p in after.glob("*.json")})
    differ = [
        n
        for n in names
        if not (before / n).exists()
        or not (after / n).exists()
        or (before / n).read_bytes() != (after / n).read_bytes()
    ]
    for name in differ:
        print(f"differs: {name}")
    print(f"{len(names) - len(differ)} of {len(names)} documents identical")
    return 1 if differ else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", nargs="?", type=Path, help="folder to write the documents to")
    parser.add_argument("--compare", nargs=2, type=Path, metavar=("BEFORE", "AFTER"))
    args = parser.parse_args()
    if args.compare:
        return compare(*args.compare)
    if args.out is None:
        parser.error("give OUT, or --compare BEFORE AFTER")
    return write(args.out)


if __name__ == "__main__":
    raise SystemExit(main())
