"""Real meshes from a public robotics package: every file loaded, a sample planned, every file
uploaded to a real service.

The corpus is the STL, OBJ, PLY, OFF and GLB files of an installed package, by default
``pybullet_data`` (shipped inside the ``pybullet`` wheel on PyPI, installed by the project's
``dev`` extra; zlib licence for Bullet, the assets' own licences in their folders), or of any
directory (``--dir``, for example an unpacked ``example-robot-data`` wheel). Nothing of it is
committed: the files are read where pip put them.

For each file (units taken as metres: the files carry none):

* **load**: ``planner.mesh.load_mesh(path)``: loaded, a typed error (``InputError``, by kind)
  or a crash (any other exception: a bug);
* **plan** (a seeded sample of the loaded meshes): three fixed fingertips at the vertices most
  extreme along three seeded directions, a fingertip sphere and link sized to the mesh
  (radius 2% of the largest extent, within 1-10 mm; link 8 radii), a table under the lowest
  point, vertex candidates, top 5 by epsilon: a result, a typed ``PlannerError`` or a crash;
* **upload** (``--http``): the file's bytes to ``POST /v1/meshes?format=...`` of a real
  ``grasp-planner serve`` on a free loopback port: 201 or 422 (or 413 past the limits) and
  nothing else, and 201 exactly when the library loaded it.

Prints the tables for the README and exits 1 if anything crashed or answered otherwise.

Run: ``python bench/corpus.py [--package pybullet_data | --dir DIR] [--plans 60] [--http]``
"""

from __future__ import annotations

import argparse
import http.client
import importlib.util
import json
import random
import re
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from planner.collision import FingerModel, Plane  # noqa: E402
from planner.errors import InputError, PlannerError  # noqa: E402
from planner.mesh import FILE_TYPES, MeshInfo, load_mesh  # noqa: E402
from planner.plan import Contact, plan  # noqa: E402

#: the package whose data files make the default corpus
DEFAULT_PACKAGE = "pybullet_data"


def package_dir(name: str = DEFAULT_PACKAGE) -> Path | None:
    """The directory of an installed package (found without importing it), or None."""
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


def corpus_files(root: Path) -> list[Path]:
    """Every mesh file under ``root`` that :func:`planner.mesh.load_mesh` reads, sorted."""
    return sorted(
        p for p in root.rglob("*") if p.is_file() and p.suffix.lower().lstrip(".") in FILE_TYPES
    )


def _traits(path: Path) -> set[str]:
    """What makes a file tricky, from its bytes (for the test sample)."""
    head = path.read_bytes()[:200_000]
    kind = path.suffix.lower().lstrip(".")
    traits = set()
    if kind == "obj":
        objects = len(re.findall(rb"^o\s", head, re.MULTILINE))
        if re.search(rb"^mtllib\s", head, re.MULTILINE) and objects > 1:
            traits.add("multi-object-mtllib")
        if re.search(rb"^f\s[^\n]*/", head, re.MULTILINE):
            traits.add("slashes")
        if re.search(rb"^f\s[^\n]*\s-\d", head, re.MULTILINE):
            traits.add("negative")
        if re.search(rb"^g\s", head, re.MULTILINE):
            traits.add("groups")
    if kind == "stl" and head[:5].lower() == b"solid" and b"\0" in head[:1000]:
        traits.add("binary-solid-header")
    return traits


def sample_files(files: list[Path], n: int, seed: int = 0) -> list[Path]:
    """A seeded sample of ``n`` files: up to two of each tricky trait first (half the sample at
    most), then one file per top-level folder in turn, so that no folder dominates (the 1,000
    generated objects of ``pybullet_data/random_urdfs`` would)."""
    rng = random.Random(seed)
    shuffled = list(files)
    rng.shuffle(shuffled)
    chosen: list[Path] = []
    per_trait: Counter[str] = Counter()
    for path in shuffled:
        if len(chosen) >= n // 2:
            break
        new = [t for t in _traits(path) if per_trait[t] < 2]
        if new:
            chosen.append(path)
            per_trait.update(new)
    root = Path(*_common_parts(files))
    groups: dict[str, list[Path]] = {}
    for path in shuffled:
        if path not in chosen:
            groups.setdefault(path.relative_to(root).parts[0], []).append(path)
    queues = [groups[k] for k in sorted(groups, key=lambda k: rng.random())]
    while len(chosen) < n and any(queues):
        for queue in queues:
            if queue and len(chosen) < n:
                chosen.append(queue.pop())
    return sorted(chosen)


def _common_parts(files: list[Path]) -> tuple[str, ...]:
    parts = files[0].parent.parts if files else ()
    for path in files[1:]:
        k = 0
        while k < min(len(parts), len(path.parent.parts)) and parts[k] == path.parent.parts[k]:
            k += 1
        parts = parts[:k]
    return tuple(parts)


def error_kind(exc: PlannerError) -> str:
    """A short label of a typed error: the field and the first clause, numbers elided."""
    field_name = getattr(exc, "field", "?")
    cause = exc.__cause__
    if cause is not None:
        return f"{type(exc).__name__} {field_name}: parser {type(cause).__name__}"
    message = str(getattr(exc, "message", exc))
    clause = re.split(r";| got |\(wrong", message, maxsplit=1)[0]
    clause = re.sub(r"(?<![\w.])-?\d[\d.e+-]*(?![\w])", "N", clause).strip()
    return f"{type(exc).__name__} {field_name}: {clause[:60]}"


def plan_problem(info: MeshInfo, seed: int) -> dict[str, Any]:
    """Keyword arguments of :func:`planner.plan.plan` for a corpus mesh (see the module doc)."""
    v = np.asarray(info.mesh.vertices)
    rng = np.random.default_rng(seed)
    picks: list[int] = []
    for _ in range(50):
        d = rng.normal(size=3)
        i = int(np.argmax(v @ (d / np.linalg.norm(d))))
        if i not in picks:
            picks.append(i)
        if len(picks) == 3:
            a, b, c = v[picks]
            if np.linalg.norm(np.cross(b - a, c - a)) > 1e-6 * float(info.extents.max()) ** 2:
                break
            picks.pop()
    radius = float(np.clip(0.02 * float(info.extents.max()), 0.001, 0.01))
    return {
        "contacts": [Contact(v[i]) for i in picks],
        "finger": FingerModel(radius=radius, length=8 * radius, clearance=0.0),
        "obstacles": [Plane([0.0, 0.0, float(v[:, 2].min())], [0.0, 0.0, 1.0])],
        "top_k": 5,
    }


@dataclass
class Outcome:
    path: str
    status: str  # "loaded", "typed", "crash"
    kind: str = ""
    ms: float = 0.0
    faces: int = 0
    warnings: tuple[str, ...] = ()
    plan: str = ""  # "", "ok", "typed", "crash"
    plan_kind: str = ""
    plan_ms: float = 0.0
    grasps: int = 0
    http: int | None = None
    detail: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


def load_one(path: Path) -> tuple[Outcome, MeshInfo | None]:
    start = time.perf_counter()
    try:
        info = load_mesh(path)
    except InputError as exc:
        ms = (time.perf_counter() - start) * 1e3
        return Outcome(str(path), "typed", error_kind(exc), ms, detail=str(exc)[:300]), None
    except Exception as exc:  # a crash: what this benchmark looks for
        ms = (time.perf_counter() - start) * 1e3
        kind = f"{type(exc).__name__}: {str(exc)[:80]}"
        return Outcome(str(path), "crash", kind, ms, detail=repr(exc)[:300]), None
    ms = (time.perf_counter() - start) * 1e3
    return Outcome(str(path), "loaded", "", ms, len(info.mesh.faces), info.warnings), info


def plan_one(outcome: Outcome, info: MeshInfo, seed: int) -> None:
    start = time.perf_counter()
    try:
        result = plan(info, **plan_problem(info, seed))
    except PlannerError as exc:
        outcome.plan, outcome.plan_kind = "typed", error_kind(exc)
    except Exception as exc:  # a crash
        outcome.plan, outcome.plan_kind = "crash", f"{type(exc).__name__}: {str(exc)[:80]}"
    else:
        outcome.plan, outcome.grasps = "ok", len(result.grasps)
        for w in result.warnings:
            if "inside another body" in w:
                outcome.extra["buried"] = int(w.split()[1])
            if "not checked for lying inside" in w:
                outcome.extra["unchecked"] = int(w.split()[0])
        json.dumps(result.to_dict(), allow_nan=False)  # the REST document must serialise
    outcome.plan_ms = (time.perf_counter() - start) * 1e3


def upload(port: int, path: Path, timeout: float = 120.0) -> tuple[int, dict[str, Any]]:
    """POST the file's bytes to /v1/meshes; the status and the JSON body."""
    kind = path.suffix.lower().lstrip(".")
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    try:
        conn.request(
            "POST",
            f"/v1/meshes?format={kind}",
            body=path.read_bytes(),
            headers={"content-type": "application/octet-stream"},
        )
        response = conn.getresponse()
        raw = response.read()
    finally:
        conn.close()
    try:
        body = json.loads(raw)
    except ValueError:
        body = {"raw": raw[:200].decode(errors="replace")}
    return response.status, body


def _ms(values: list[float]) -> str:
    if not values:
        return "- | - | -"
    q = np.percentile(values, [50, 95])
    return f"{q[0]:.1f} | {q[1]:.1f} | {max(values):.1f}"


def report(outcomes: list[Outcome], root: Path, http_checked: bool) -> int:
    """Print the tables; the number of failures (crashes, unexpected statuses)."""
    status = Counter(o.status for o in outcomes)
    suffixes = Counter(Path(o.path).suffix.lower() for o in outcomes)
    print(
        f"corpus: {root} ({len(outcomes)} files: "
        + ", ".join(f"{n} {s}" for s, n in sorted(suffixes.items()))
        + "), units m\n"
    )
    print("| files | loaded | typed error | crash | load ms p50 | p95 | max |")
    print("|---|---|---|---|---|---|---|")
    print(
        f"| {len(outcomes)} | {status['loaded']} | {status['typed']} | {status['crash']} | "
        f"{_ms([o.ms for o in outcomes])} |"
    )
    typed = Counter(o.kind for o in outcomes if o.status == "typed")
    if typed:
        print("\n| typed error | files | example |")
        print("|---|---|---|")
        for kind, n in typed.most_common():
            example = next(o.path for o in outcomes if o.kind == kind)
            print(f"| {kind} | {n} | {Path(example).relative_to(root)} |")
    loaded = [o for o in outcomes if o.status == "loaded"]
    notes: Counter[str] = Counter()
    for o in loaded:
        seen = set()
        for w in o.warnings:
            for label, pattern in (
                ("several bodies merged", "merged "),
                ("bodies overlap or touch", "of bodies overlap or touch"),
                ("implausible size (units?)", "implausible size"),
                ("not watertight", "not watertight"),
                ("winding repaired", "made the winding consistent"),
                ("degenerate or duplicate faces dropped", "dropped "),
            ):
                if pattern in w and label not in seen:
                    seen.add(label)
                    notes[label] += 1
    if notes:
        print("\n| warning on a loaded mesh | files |")
        print("|---|---|")
        for label, n in notes.most_common():
            print(f"| {label} | {n} |")
    planned = [o for o in outcomes if o.plan]
    if planned:
        p = Counter(o.plan for o in planned)
        ok = [o for o in planned if o.plan == "ok"]
        print("\n| plans | result | with grasps | typed error | crash | plan ms p50 | p95 | max |")
        print("|---|---|---|---|---|---|---|---|")
        print(
            f"| {len(planned)} | {p['ok']} | {sum(1 for o in ok if o.grasps)} | {p['typed']} | "
            f"{p['crash']} | {_ms([o.plan_ms for o in planned])} |"
        )
        buried = [o.extra["buried"] for o in planned if "buried" in o.extra]
        unchecked = [o.extra["unchecked"] for o in planned if "unchecked" in o.extra]
        print(
            f"  candidates inside another body excluded: in {len(buried)} plans "
            f"({sum(buried)} candidates); left unchecked (work budget): in {len(unchecked)} "
            f"plans ({sum(unchecked)} candidates)"
        )
        typed_plans = Counter(o.plan_kind for o in planned if o.plan == "typed")
        for kind, n in typed_plans.most_common():
            print(f"  plan typed error: {kind}: {n}")
    failures = status["crash"] + sum(1 for o in planned if o.plan == "crash")
    if http_checked:
        codes = Counter(o.http for o in outcomes)
        mismatch = [
            o
            for o in outcomes
            if o.http not in (201, 413, 422) or (o.http == 201) != (o.status == "loaded")
        ]
        print("\n| uploads | 201 | 422 | 413 | other | differ from the library |")
        print("|---|---|---|---|---|---|")
        other = sum(n for c, n in codes.items() if c not in (201, 413, 422))
        print(
            f"| {len(outcomes)} | {codes[201]} | {codes[422]} | {codes[413]} | {other} | "
            f"{len(mismatch)} |"
        )
        for o in mismatch[:20]:
            print(f"  upload {o.http} (library: {o.status}) {o.path}: {o.extra.get('body')}")
        failures += len(mismatch)
    for o in outcomes:
        if o.status == "crash" or o.plan == "crash":
            print(f"  CRASH {o.path}: {o.kind or o.plan_kind} {o.detail}")
    return failures


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--package", default=DEFAULT_PACKAGE, help="installed package's files")
    parser.add_argument("--dir", type=Path, default=None, help="a directory instead")
    parser.add_argument("--plans", type=int, default=60, help="loaded meshes to plan on (60)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--http", action="store_true", help="upload every file to a server")
    parser.add_argument("--limit", type=int, default=0, help="only the first N files (0: all)")
    args = parser.parse_args()

    root = args.dir or package_dir(args.package)
    if root is None:
        print(f"package {args.package!r} is not installed (pip install -e '.[dev]')")
        return 2
    files = corpus_files(root)
    if args.limit:
        files = files[: args.limit]
    outcomes: list[Outcome] = []
    infos: dict[int, MeshInfo] = {}
    for k, path in enumerate(files):
        outcome, info = load_one(path)
        outcomes.append(outcome)
        if info is not None:
            infos[k] = info
    rng = random.Random(args.seed)
    for k in sorted(rng.sample(sorted(infos), min(args.plans, len(infos)))):
        plan_one(outcomes[k], infos[k], args.seed + k)
    infos.clear()
    if args.http:
        from tests.live_server import start_server

        server = start_server(env={"GRASP_POOL_SIZE": "2"})
        try:
            for path, outcome in zip(files, outcomes, strict=True):
                code, body = upload(server.port, path)
                outcome.http = code
                if code != 201:
                    outcome.extra["body"] = {k: body.get(k) for k in ("field", "detail")}
        finally:
            server.stop()
    print(f"`python bench/corpus.py {' '.join(sys.argv[1:])}`\n")
    failures = report(outcomes, root, args.http)
    print(f"\n{failures} failures (crashes, or uploads answered otherwise than the library)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
