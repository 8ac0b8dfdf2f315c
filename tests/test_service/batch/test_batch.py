"""Batch runs (service/batch/): the local process pool and Ray give the documents single REST
calls give; resume skips finished jobs; a crashing job is recorded and the rest finish; an
interrupted run leaves only whole files; the manifest's rules; the CLI.

Ray runs in this process with ``ray.init(num_cpus=2)`` (the ``ray_session`` fixture).
"""

from __future__ import annotations

import base64
import io
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
from doc_pages import block_after, page
from fastapi.testclient import TestClient
from pool_jobs import HOLD_S, TABLE, environ, plan_gate

from planner.geometry.objects import box602, icosphere642
from planner.hands import demo_hand_path
from service.batch import (
    RESULTS,
    BatchInterrupted,
    engines,
    read_manifest,
    rest_bytes,
    run_batch,
    write_atomic,
)
from service.batch.manifest import job_types
from service.cli import main as cli_main
from service.http.app import create_app
from service.models import DEMO_PLAN, GRASPS_EXAMPLES, PLAN_EXAMPLES
from service.settings import Settings

#: the settings of batch runs with the test job table (tests/pool_jobs.py: plans held at gates)
TESTS = Settings(job_table=TABLE)

ROOT = Path(__file__).resolve().parents[3]
BOX_CONTACTS = [
    {"position": [-0.05, 0.01, 0.02]},
    {"position": [0.05, -0.02, 0.01]},
    {"position": [0.01, 0.03, -0.05]},
]
SPHERE = np.asarray(icosphere642().vertices)
SPHERE_CONTACTS = [{"position": SPHERE[i].tolist()} for i in (0, 200, 400)]
DEMO = {k: v for k, v in DEMO_PLAN.items() if k != "mesh"}
FORMATS = {".stl": "stl", ".obj": "obj", ".ply": "ply"}


def _without_timings(doc: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in doc.items() if k != "timings_ms"}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Mesh files in a dataset directory: two boxes (one in mm), a sphere, a corrupt file."""
    root = tmp_path_factory.mktemp("dataset")
    (root / "objs").mkdir()
    box602().export(root / "objs" / "box.stl")
    big = box602()
    big.apply_scale(1000.0)  # the same 0.1 m box, in millimetres
    big.export(root / "objs" / "box_mm.obj")
    icosphere642().export(root / "objs" / "sphere.ply")
    (root / "objs" / "broken.stl").write_bytes(b"solid broken\nfacet normal nonsense\n")
    return root


def _entries() -> list[dict[str, Any]]:
    """The manifest (after its defaults line): each kind of mesh, and failures of each kind."""
    demo = {"job": "plan", "mesh": {"id": "demo"}, **DEMO}
    off = [dict(c) for c in DEMO["contacts"]]
    off[1] = {"position": [0.0, 0.0, 0.5]}
    return [
        {**demo, "friction": 0.5},
        {**demo, "friction": 0.8, "candidates": {"source": "surface", "count": 400}},
        {"job": "plan", "mesh": {"path": "objs/box*.stl"}, "contacts": BOX_CONTACTS},
        {
            "job": "plan",
            "mesh": {"path": "objs/box_mm.obj", "units": "mm"},
            "contacts": BOX_CONTACTS,
        },
        {"job": "plan", "mesh": {"path": "objs/sphere.ply"}, "contacts": SPHERE_CONTACTS},
        {"job": "plan", **PLAN_EXAMPLES["inline-arrays"]["value"]},
        {"job": "plan", **PLAN_EXAMPLES["inline-file"]["value"]},
        {"job": "plan", "mesh": {"path": "objs/broken.stl"}, "contacts": BOX_CONTACTS},
        {**demo, "friction": -1},
        {**demo, "contacts": off},
        {"job": "grasps", "mesh": {"id": "demo"}, "fingers": 4, "count": 3},
    ]


DEFAULTS = {"defaults": {"top_k": 3, "cone_edges": 6, "obstacles": []}}


def _write_manifest(root: Path, name: str = "manifest.jsonl") -> Path:
    path = root / name
    with path.open("w") as f:
        for entry in [DEFAULTS, *_entries()]:
            f.write(json.dumps(entry) + "\n")
    return path


def _rest_body(entry: dict[str, Any], root: Path) -> dict[str, Any]:
    """The REST body of a manifest entry: the defaults its job type takes merged (``top_k``
    into a plan, not into grasps), a file mesh sent as base64 data."""
    jt = job_types()[entry["job"]]
    assert not isinstance(jt, str)
    taken = {k: v for k, v in DEFAULTS["defaults"].items() if k in jt.request.model_fields}
    body = {**taken, **entry}
    body.pop("job")
    mesh = body["mesh"]
    if "path" in mesh:
        (path,) = sorted((root / "objs").glob(Path(mesh["path"]).name))
        body["mesh"] = {
            "data": base64.b64encode(path.read_bytes()).decode(),
            "format": FORMATS[path.suffix],
            "units": mesh.get("units", "m"),
        }
    return body


@pytest.fixture(scope="module")
def rest_docs(dataset: Path) -> dict[int, dict[str, Any]]:
    """What single REST calls answer, by manifest line (2 is the first job line)."""
    out = {}
    with TestClient(create_app(Settings(pool_size=1))) as c:
        for line, entry in enumerate(_entries(), start=2):
            path = "/v1/grasps" if entry["job"] == "grasps" else "/v1/plan"
            out[line] = c.post(path, json=_rest_body(entry, dataset)).json()
    return out


@pytest.fixture(scope="module")
def local_run(dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Any:
    out = tmp_path_factory.mktemp("local")
    report = run_batch(_write_manifest(dataset), out, workers=2)
    return report, out


def _docs_by_line(out: Path) -> dict[int, dict[str, Any]]:
    rows = pq.read_table(out / RESULTS).to_pylist()
    return {r["line"]: json.loads((out / r["result_file"]).read_bytes()) for r in rows}


def test_local_batch_gives_the_documents_of_single_rest_calls(
    local_run: Any, rest_docs: dict[int, dict[str, Any]]
) -> None:
    report, out = local_run
    # every job runs but the three that fail validation (the grasps job too: before, the plan
    # option top_k of the defaults line failed it)
    assert report.total == 11 and report.ran == 10 and report.skipped == 0
    docs = _docs_by_line(out)
    assert set(docs) == set(rest_docs)
    for line, expected in rest_docs.items():
        if line == 12 and isinstance(job_types()["grasps"], str):
            continue  # no synthesis yet: checked below
        assert _without_timings(docs[line]) == _without_timings(expected), line
    assert docs[2]["grasps"] and docs[5]["grasps"]  # real plans, not empty documents
    # the result files hold the REST API's bytes, not just an equal document
    for r in pq.read_table(out / RESULTS).to_pylist():
        raw = (out / r["result_file"]).read_bytes()
        assert raw == rest_bytes(json.loads(raw))


def test_failures_are_their_problem_documents(local_run: Any) -> None:
    report, out = local_run
    docs = _docs_by_line(out)
    broken, negative, off, grasps = docs[9], docs[10], docs[11], docs[12]
    assert broken["status"] == 422 and broken["type"].endswith("/invalid-input")
    assert negative["type"].endswith("/validation") and negative["field"] == "friction"
    assert off["field"] == "contacts[1]"
    if isinstance(job_types()["grasps"], str):
        assert grasps["status"] == 422 and grasps["field"] == "job"
        assert "'grasps'" in grasps["detail"] and "not available" in grasps["detail"]
    else:  # the defaults' top_k is a plan option: the grasps job runs without it
        assert "type" not in grasps and len(grasps["grasps"]) == 3, grasps
    assert report.failed == sum(1 for d in docs.values() if "type" in d and "status" in d)
    assert report.failed >= 3


def test_the_results_table(local_run: Any) -> None:
    _, out = local_run
    rows = pq.read_table(out / RESULTS).to_pylist()
    assert [r["line"] for r in rows] == list(range(2, 13))
    by_line = {r["line"]: r for r in rows}
    for r in rows:
        doc = json.loads((out / r["result_file"]).read_bytes())
        assert r["result_file"] == f"{r['job_hash']}.json"
        if r["status"] == "ok":
            assert r["http_status"] == 200 and r["problem_type"] is None
            assert r["grasps"] == len(doc["grasps"])
            assert r["candidates_tested"] == doc.get("candidates_tested")  # None: synthesis
            assert r["feasible_count"] == doc.get("feasible_count")
            eps = [g["epsilon"] for g in doc["grasps"] if g["epsilon"] is not None]
            assert r["best_epsilon"] == (max(eps) if eps else None)
            assert r["planner_ms"] == doc["timings_ms"]["total"]
            assert r["job_ms"] > 0 and r["wall_ms"] >= r["job_ms"] and r["worker"]
        else:
            assert r["http_status"] == doc["status"] and r["problem_type"] == doc["type"]
            assert r["problem_detail"] == doc["detail"]
    assert by_line[2]["mesh"] == "id:demo" and by_line[4]["mesh"] == "objs/box.stl"
    assert by_line[5]["mesh"] == "objs/box_mm.obj" and by_line[7]["mesh"] == "inline"
    assert by_line[2]["friction"] == 0.5 and by_line[3]["friction"] == 0.8
    box_options = json.loads(by_line[4]["options"])  # the defaults line applied
    assert box_options["top_k"] == 3 and box_options["cone_edges"] == 6
    assert json.loads(by_line[2]["options"])["top_k"] == 5  # a line's own value wins


def _loads_per_worker(out: Path, *, fresh: bool = True) -> None:
    """Each mesh is parsed at most once per worker process (``mesh_ms`` > 0 only there), and
    in workers started for this run (``fresh``: the local pool's) once. Ray's workers outlive
    a run: on a session an earlier run used, a worker may have parsed every mesh already."""
    rows = [r for r in pq.read_table(out / RESULTS).to_pylist() if r["worker"]]
    loads: dict[tuple[str, str], int] = {}
    for r in rows:
        key = (r["worker"], r["mesh_key"])
        loads[key] = loads.get(key, 0) + int((r["mesh_ms"] or 0) > 0)
    assert loads and max(loads.values()) <= 1, loads
    if fresh:
        assert max(loads.values()) == 1, loads


def test_each_mesh_is_loaded_once_per_worker(
    dataset: Path, tmp_path: Path, rest_docs: dict[int, dict[str, Any]]
) -> None:
    """Twelve jobs on two meshes, two workers: each worker parses each mesh once at most."""
    entries = [
        {"job": "plan", "mesh": {"id": "demo"}, **DEMO, "friction": 0.3 + 0.05 * i, "top_k": 1}
        for i in range(6)
    ] + [
        {"job": "plan", "mesh": {"path": str(dataset / "objs/box.stl")}, "top_k": 1}
        | {"contacts": BOX_CONTACTS, "friction": 0.3 + 0.05 * i}
        for i in range(6)
    ]
    report = run_batch(entries, tmp_path, workers=2)
    assert report.ran == 12 and report.failed == 0
    _loads_per_worker(tmp_path)


# ----------------------------------------------------------------------------------------- Ray


@pytest.fixture(scope="module")
def ray_session() -> Iterator[Any]:
    ray = pytest.importorskip("ray")  # in the dev extra: installed by `make test`
    with pytest.MonkeyPatch.context() as mp:  # Ray's workers import the test job table
        mp.setenv("PYTHONPATH", environ()["PYTHONPATH"])
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield ray
    finally:
        ray.shutdown()


def test_ray_gives_the_documents_of_the_local_run(
    ray_session: Any, dataset: Path, local_run: Any, tmp_path: Path
) -> None:
    _, local_out = local_run
    report = run_batch(_write_manifest(dataset), tmp_path, ray=True)
    assert report.engine == "ray" and report.workers == 2
    assert report.total == 11 and report.ran == 10
    local, remote = _docs_by_line(local_out), _docs_by_line(tmp_path)
    assert set(local) == set(remote)
    for line in local:
        assert _without_timings(remote[line]) == _without_timings(local[line]), line
    rows = pq.read_table(tmp_path / RESULTS).to_pylist()
    assert {r["worker"] for r in rows if r["worker"]} and all(
        r["job_ms"] > 0 for r in rows if r["worker"]
    )
    _loads_per_worker(tmp_path, fresh=False)


def test_ray_tasks_of_several_jobs_give_the_same_documents(
    ray_session: Any, dataset: Path, local_run: Any, tmp_path: Path, monkeypatch: Any
) -> None:
    """Every task as long as :data:`~service.batch.engines.TASK_JOBS` allows (a run of 10
    jobs would otherwise take one job a task): the documents are the local run's, each job
    gets its own row, and each worker still parses each mesh once (a task fetches the mesh's
    bytes only when its worker has not parsed it)."""
    sizes: list[int] = []

    def chunked(queue: list[Any], workers: int) -> list[Any]:
        chunk = [queue.pop()]
        while queue and len(chunk) < engines.TASK_JOBS:
            if queue[-1][0].mesh_key != chunk[0][0].mesh_key:
                break
            chunk.append(queue.pop())
        sizes.append(len(chunk))
        return chunk

    monkeypatch.setattr(engines, "_next_task", chunked)
    _, local_out = local_run
    report = run_batch(_write_manifest(dataset), tmp_path, ray=True)
    assert report.ran == 10 and sum(sizes) == 10 and max(sizes) > 1, sizes
    local, remote = _docs_by_line(local_out), _docs_by_line(tmp_path)
    assert set(local) == set(remote)
    for line in local:
        assert _without_timings(remote[line]) == _without_timings(local[line]), line
    _loads_per_worker(tmp_path, fresh=False)


def test_ray_tasks_take_jobs_of_one_mesh_fewer_near_the_end() -> None:
    """``_next_task``: consecutive jobs of one mesh, at most TASK_JOBS, and one job a task
    once fewer than 8 per worker are left (the last tasks keep both workers busy)."""

    def job(key: str) -> Any:
        return (SimpleNamespace(mesh_key=key), {})

    queue = list(reversed([job("a")] * 30 + [job("b")] * 3 + [job("c")] * 7))
    sizes, keys = [], []
    while queue:
        chunk = engines._next_task(queue, 2)
        sizes.append(len(chunk))
        keys.append({j.mesh_key for j, _ in chunk})
    assert all(len(k) == 1 for k in keys)
    assert max(sizes) == engines.TASK_JOBS and sum(sizes) == 40
    # 40 jobs left: 4 a task; 28 left: 3; 22 left: 2; 14 left: 1 (b and c each one a task)
    assert sizes == [4, 4, 4, 3, 3, 2, 2, 2, 2] + [1] * 14


def _held(seed: int) -> dict[str, Any]:
    """A demo plan job that waits at ``plan_gate(seed)`` (with the test job table)."""
    return {
        "job": "plan",
        "mesh": {"id": "demo"},
        **DEMO,
        "candidates": {**DEMO["candidates"], "seed": seed},
    }


def test_ray_records_a_job_past_its_deadline(ray_session: Any, tmp_path: Path) -> None:
    light = {"job": "plan", "mesh": {"id": "demo"}, **DEMO, "top_k": 1}
    # a deadline the light job meets even in a cold Ray worker on a loaded machine (it took
    # 1.8 s there once: imports, the demo mesh, the kernels), and a held job far past it
    with plan_gate(11, hold_s=120.0) as gate:
        report = run_batch([_held(11), light], tmp_path, ray=True, deadline_s=10.0, settings=TESTS)
        assert gate.arrived == 1
    docs = {r["line"]: r for r in pq.read_table(tmp_path / RESULTS).to_pylist()}
    assert docs[1]["http_status"] == 504 and docs[1]["problem_type"].endswith("/deadline")
    assert docs[2]["status"] == "ok" and report.failed == 1, docs[2]


# -------------------------------------------------------------------------------------- resume


def test_resume_skips_finished_jobs(dataset: Path, tmp_path: Path) -> None:
    root = tmp_path / "data"
    (root / "objs").mkdir(parents=True)
    for name in ("box.stl", "sphere.ply"):
        (root / "objs" / name).write_bytes((dataset / "objs" / name).read_bytes())
    entries = [
        {"defaults": {"top_k": 2, "obstacles": []}},
        {"job": "plan", "mesh": {"path": "objs/box.stl"}, "contacts": BOX_CONTACTS},
        {"job": "plan", "mesh": {"path": "objs/sphere.ply"}, "contacts": SPHERE_CONTACTS},
        {"job": "plan", "mesh": {"id": "demo"}, **DEMO, "top_k": 2},
        {"job": "plan", "mesh": {"id": "demo"}, **DEMO, "friction": -1},
    ]
    manifest = root / "m.jsonl"
    manifest.write_text("".join(json.dumps(e) + "\n" for e in entries))
    out = tmp_path / "out"
    first = run_batch(manifest, out, workers=2)
    assert (first.ran, first.skipped, first.failed, first.total) == (3, 0, 1, 4)
    files = {p.name: p.stat().st_mtime_ns for p in out.glob("*.json")}
    assert len(files) == 4

    again = run_batch(manifest, out, workers=2)
    assert (again.ran, again.skipped, again.failed) == (0, 4, 1)
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.json")} == files
    rows = pq.read_table(out / RESULTS).to_pylist()
    assert all(r["from_previous_run"] for r in rows) and all(
        r["job_ms"] for r in rows if r["status"] == "ok"
    )  # the first run's measurements are kept

    # the same job written differently (a default spelled out) is the same job
    spelled = [*entries[:3], {**entries[3], "friction": 0.5, "cone_edges": 8}, entries[4]]
    manifest.write_text("".join(json.dumps(e) + "\n" for e in spelled))
    assert run_batch(manifest, out, workers=2).ran == 0

    # a file rewritten with the same bytes is the same job; a changed file is a new job; a
    # deleted result is run again; a 5xx result is retried
    box = root / "objs" / "box.stl"
    box.write_bytes(box.read_bytes())
    assert run_batch(manifest, out, workers=2).ran == 0
    changed = box602()
    changed.apply_translation([0.001, 0.0, 0.0])
    changed.export(box)
    by_line = {r["line"]: r for r in rows}
    assert by_line[4]["mesh"] == "id:demo" and by_line[4]["status"] == "ok"
    (out / by_line[4]["result_file"]).unlink()
    sphere_file = out / by_line[3]["result_file"]
    sphere_file.write_bytes(
        rest_bytes(
            {
                "type": "https://grasp-planner.dev/problems/worker-died",
                "title": "Worker died",
                "status": 503,
                "detail": "planted by the test",
                "field": None,
            }
        )
    )
    third = run_batch(manifest, out, workers=2)
    assert third.ran == 3 and third.skipped == 1  # box (changed), demo (deleted), sphere (503)
    assert json.loads(sphere_file.read_bytes()).get("grasps") is not None
    # a 4xx result stays, unless asked
    assert run_batch(manifest, out, workers=2).ran == 0
    invalid = out / by_line[5]["result_file"]
    before = invalid.stat().st_mtime_ns
    retried = run_batch(manifest, out, workers=2, retry_failed=True)
    assert (retried.ran, retried.skipped, retried.failed) == (0, 3, 1)  # recorded again
    assert invalid.stat().st_mtime_ns != before


# ---------------------------------------------------------------------------- faults, Ctrl-C


def test_a_crashing_job_is_recorded_and_the_rest_finish(dataset: Path, tmp_path: Path) -> None:
    """A corrupt mesh file, and a job killed at its deadline (its worker replaced): both
    recorded with their problems; every other job finishes."""
    entries = [
        {
            "job": "plan",
            "mesh": {"path": str(dataset / "objs/broken.stl")},
            "contacts": BOX_CONTACTS,
        },
        _held(12),
        *[{"job": "plan", "mesh": {"id": "demo"}, **DEMO, "friction": f} for f in (0.4, 0.6, 0.7)],
        {"job": "plan", "mesh": {"path": str(dataset / "objs/box.stl")}, "contacts": BOX_CONTACTS},
    ]
    with plan_gate(12, hold_s=60.0) as gate:  # held far beyond the 4 s deadline
        report = run_batch(entries, tmp_path, workers=2, deadline_s=4.0, settings=TESTS)
        assert gate.arrived == 1
    rows = {r["line"]: r for r in pq.read_table(tmp_path / RESULTS).to_pylist()}
    assert rows[1]["http_status"] == 422 and "stl" in rows[1]["problem_detail"]
    assert rows[2]["http_status"] == 504 and rows[2]["problem_type"].endswith("/deadline")
    assert [rows[i]["status"] for i in range(3, 7)] == ["ok"] * 4
    assert report.failed == 2 and report.ran == 6


def test_write_atomic_leaves_the_old_file_or_the_new(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ctrl-C when the temporary file is written but not yet renamed: the old result stays,
    the temporary file goes."""
    target = tmp_path / "r.json"
    write_atomic(target, b'{"old": true}')

    def interrupted(src: Any, dst: Any) -> None:
        assert Path(src).read_bytes() == b'{"new": true}' and Path(src).name.startswith(".tmp-")
        raise KeyboardInterrupt

    monkeypatch.setattr("service.batch.report.os.replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_atomic(target, b'{"new": true}')
    monkeypatch.undo()
    assert target.read_bytes() == b'{"old": true}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]
    write_atomic(target, b'{"new": true}')
    assert target.read_bytes() == b'{"new": true}'


def _results(out: Path) -> list[Path]:
    """The job documents in ``out`` (pathlib's ``*`` also matches the writer's temporaries,
    ``.tmp-*.json``, which a SIGKILL may leave half written)."""
    return [p for p in out.glob("*.json") if not p.name.startswith(".")]


def _interrupt_run(tmp_path: Path, sig: int) -> tuple[int, str, Path, Path]:
    """``python -m service.batch`` on 30 demo jobs, stopped by ``sig`` once 3 results exist and
    other jobs are running: the first 3 run freely, the other 27 wait at a gate that opens only
    once the run has ended (the rerun does not wait)."""
    manifest = tmp_path / "m.jsonl"
    jobs = [
        {
            "job": "plan",
            "mesh": {"id": "demo"},
            **DEMO,
            "friction": 0.3 + 0.01 * i,
            "top_k": 3,
            "candidates": {**DEMO["candidates"], "seed": 0 if i < 3 else 13},
        }
        for i in range(30)
    ]
    manifest.write_text("".join(json.dumps(j) + "\n" for j in jobs))
    out = tmp_path / "out"
    with plan_gate(13) as gate:
        proc = subprocess.Popen(
            [sys.executable, "-m", "service.batch", str(manifest), "--out", str(out), "--quiet"],
            cwd=ROOT,
            env=environ(),
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 120
        while len(_results(out)) < 3 or gate.arrived < 1:
            assert proc.poll() is None and time.monotonic() < deadline, "the batch did not start"
            time.sleep(0.02)
        proc.send_signal(sig)
        try:
            proc.wait(timeout=60)  # with the gate closed: the held jobs cannot finish meanwhile
        except subprocess.TimeoutExpired:
            proc.kill()  # (its pipe read, so that no later test meets it as a ResourceWarning)
            proc.communicate(timeout=HOLD_S + 60)
            raise
    # (after a SIGKILL the orphaned workers hold the stderr pipe until their jobs pass the gate)
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err, manifest, out


def test_the_suite_s_children_take_ctrl_c_however_the_suite_was_started() -> None:
    """A shell without job control starts a background command (``make test &``) with SIGINT
    ignored, and its children inherit that: a batch run would then never see the Ctrl-C the
    tests send. tests/conftest.py puts Python's handler back, so children start with the
    default (run this file as ``bash -c 'pytest tests/test_service/batch/test_batch.py & wait'``
    to see it)."""
    probe = "import signal; print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)"
    got = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert got.stdout.strip() == "True"


def _only_whole_files(out: Path) -> int:
    names = [p.name for p in out.iterdir()]
    assert not [n for n in names if n.startswith(".tmp-")], names
    results = _results(out)
    for p in results:
        json.loads(p.read_bytes())  # every result parses
    return len(results)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_leaves_only_whole_files_and_the_rerun_goes_on(
    tmp_path: Path, sig: int, code: int
) -> None:
    """Ctrl-C (SIGINT) and a scheduler's SIGTERM both stop the run with whole files only, the
    table written, and the next run goes on."""
    got, err, manifest, out = _interrupt_run(tmp_path, sig)
    assert got == code, err
    assert ("interrupted" if sig == signal.SIGINT else "stopped by SIGTERM") in err, err
    assert "run the same command again" in err
    done = _only_whole_files(out)
    assert 3 <= done < 30
    rows = pq.read_table(out / RESULTS).to_pylist()
    assert len(rows) == done and {r["status"] for r in rows} == {"ok"}
    again = run_batch(manifest, out, workers=2)
    assert again.skipped == done and again.ran == 30 - done and again.failed == 0
    assert _only_whole_files(out) == 30


def test_a_killed_run_leaves_whole_results_and_the_rerun_cleans_up(tmp_path: Path) -> None:
    code, _, manifest, out = _interrupt_run(tmp_path, signal.SIGKILL)
    assert code == -signal.SIGKILL
    for p in _results(out):
        json.loads(p.read_bytes())  # whole, even after a SIGKILL (temporaries aside)
    again = run_batch(manifest, out, workers=2)
    assert again.skipped + again.ran == 30
    assert _only_whole_files(out) == 30


# ------------------------------------------------------------------------------------ manifest


def test_manifest_rules(tmp_path: Path, dataset: Path) -> None:
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "objs").symlink_to(dataset / "objs")
    lines = [
        {"defaults": {"finger": {"radius": 0.004}, "top_k": 2}},
        {"mesh": {"path": "objs/*"}, "contacts": BOX_CONTACTS, "finger": {"length": 0.02}},
        {"job": "plan", "mesh": {"path": "objs/missing.stl"}, "contacts": BOX_CONTACTS},
        {"job": "plan", "mesh": {"path": "objs/*.dae"}, "contacts": BOX_CONTACTS},
        {"job": "plan", "mesh": {"path": "objs/box.stl", "units": "km"}, "contacts": BOX_CONTACTS},
        {"job": "plan", "mesh": {"path": "objs/box.stl", "size": 1}, "contacts": BOX_CONTACTS},
        {"job": "nope", "mesh": {"id": "demo"}},
        {"defaults": {"top_k": 1}},
        [1, 2],
        {"job": "plan", "mesh": {"id": "not-stored"}, **DEMO},
    ]
    manifest = sub / "m.jsonl"
    manifest.write_text("".join(json.dumps(x) + "\n" for x in lines) + "\n{broken\n")
    jobs = read_manifest(manifest, settings=Settings(store_dir=""))
    by_line: dict[int, list[Any]] = {}
    for j in jobs:
        by_line.setdefault(j.line, []).append(j)
    # a glob: one job per file (relative to the manifest), defaults merged key by key
    glob_jobs = by_line[2]
    assert [j.label for j in glob_jobs] == [
        "objs/box.stl",
        "objs/box_mm.obj",
        "objs/broken.stl",
        "objs/sphere.ply",
    ]
    assert all(j.problem is None for j in glob_jobs)
    assert glob_jobs[0].request["finger"] == {"radius": 0.004, "length": 0.02, "clearance": 0.0}
    assert glob_jobs[0].request["top_k"] == 2 and glob_jobs[0].kind == "plan"
    problems = {line: js[0].problem for line, js in by_line.items() if line != 2}
    assert problems[3]["field"] == "mesh.path" and "is not a file" in problems[3]["detail"]
    assert "matches no file" in problems[4]["detail"]
    assert problems[5]["field"] == "mesh.units"
    assert problems[6]["field"] == "mesh.size"
    assert problems[7]["field"] == "job" and "'plan'" in problems[7]["detail"]
    assert problems[8]["field"] == "defaults"
    assert problems[9]["type"].endswith("/malformed-body")
    assert problems[10]["type"].endswith("/unknown-mesh") and problems[10]["field"] == "mesh.id"
    assert problems[12]["type"].endswith("/malformed-body") and "line 12" in problems[12]["detail"]
    # hashes: by content and validated options
    hashes = {j.hash for j in jobs}
    assert len(hashes) == len(jobs)


def test_job_hashes_follow_content_and_options(tmp_path: Path, dataset: Path) -> None:
    copy = tmp_path / "copy.stl"
    copy.write_bytes((dataset / "objs" / "box.stl").read_bytes())
    base = {"job": "plan", "contacts": BOX_CONTACTS}
    jobs = read_manifest(
        [
            {**base, "mesh": {"path": str(dataset / "objs" / "box.stl")}},
            {**base, "mesh": {"path": str(copy)}},  # the same bytes elsewhere: the same job
            {**base, "mesh": {"path": str(copy)}, "friction": 0.5, "method": "exact"},
            {**base, "mesh": {"path": str(copy)}, "friction": 0.6},
            {**base, "mesh": {"path": str(copy), "units": "mm"}},
            {**base, "mesh": {"path": str(dataset / "objs" / "box_mm.obj"), "units": "mm"}},
        ]
    )
    h = [j.hash for j in jobs]
    assert h[0] == h[1] == h[2]
    assert len({h[0], h[3], h[4], h[5]}) == 4


def test_options_added_later_keep_the_hash_of_a_job_that_does_not_use_them() -> None:
    """A job's hash (and so its result file, which a resumed run skips) is that of the version
    before load / max_force / the synthesis' rank_by while it leaves them at their defaults
    (the hashes below are main's before they were added); using them changes it. The plan
    line names the linearised friction law, the default when those hashes were made (see
    the next test)."""
    plan = {
        "job": "plan",
        "mesh": {"id": "demo"},
        "contacts": BOX_CONTACTS,
        "top_k": 3,
        "friction_model": "linearized",
    }
    grasps = {"job": "grasps", "mesh": {"id": "demo"}, "fingers": 3, "count": 2}
    lines = [plan, grasps, {**plan, "load": None}, {**plan, "max_force": 10.0}]
    lines += [{**grasps, "rank_by": "payload", "max_force": 10.0}, {**plan, "load": {"mass_kg": 1}}]
    h = [j.hash for j in read_manifest(lines, settings=Settings(store_dir=""))]
    assert h[:3] == [
        "8fb7e7a74b675fb9208ddff9757a712c",
        "7cc2b0aadb625c5281488b1288b3c310",
        "8fb7e7a74b675fb9208ddff9757a712c",
    ]
    assert len(set(h[2:])) == 4


def test_a_changed_default_is_a_new_job() -> None:
    """A plan line without ``friction_model`` was linearised and is Coulomb now: its hash is
    that of the line naming ``"coulomb"``, not main's linearised one, so a resumed run never
    reads a linearised result file for it; a line naming ``"linearized"`` keeps its hash."""
    plan = {"job": "plan", "mesh": {"id": "demo"}, "contacts": BOX_CONTACTS, "top_k": 3}
    lines = [plan, {**plan, "friction_model": "coulomb"}, {**plan, "friction_model": "linearized"}]
    jobs = read_manifest(lines, settings=Settings(store_dir=""))
    assert jobs[0].request["friction_model"] == "coulomb"
    unstated, coulomb, linear = (j.hash for j in jobs)
    assert unstated == coulomb != linear
    assert linear == "8fb7e7a74b675fb9208ddff9757a712c"  # main's, before the default changed


def test_meshes_by_id_come_from_the_service_store(tmp_path: Path) -> None:
    store = tmp_path / "meshes"
    with TestClient(create_app(Settings(pool_size=1, store_dir=str(store)))) as c:
        r = c.post(
            "/v1/meshes",
            content=bytes(box602().export(file_type="stl")),
            headers={"content-type": "model/stl"},
        )
        mesh_id = r.json()["id"]
        body = {"mesh": {"id": mesh_id}, "contacts": BOX_CONTACTS, "top_k": 3}
        expected = c.post("/v1/plan", json=body).json()
    report = run_batch(
        [{"job": "plan", **body}], tmp_path / "out", settings=Settings(store_dir=str(store))
    )
    assert report.failed == 0
    (row,) = pq.read_table(tmp_path / "out" / RESULTS).to_pylist()
    doc = json.loads((tmp_path / "out" / row["result_file"]).read_bytes())
    assert _without_timings(doc) == _without_timings(expected)


def test_grasps_jobs_with_a_hand_give_the_rest_documents(tmp_path: Path) -> None:
    """A grasps job with ``hand`` (the demo hand, a hand uploaded to the service's store, on
    the demo mesh and on a mesh file): the document of the same ``POST /v1/grasps``; an
    unknown hand is the REST API's 404 naming ``hand.id``, and the other jobs still run."""
    store = tmp_path / "store"
    (tmp_path / "objs").mkdir()
    (tmp_path / "objs" / "box.stl").write_bytes(bytes(box602().export(file_type="stl")))
    body = {**GRASPS_EXAMPLES["demo-hand"]["value"], "count": 1}
    with TestClient(create_app(Settings(pool_size=1, store_dir=str(store)))) as c:
        up = c.post(
            "/v1/hands",
            content=demo_hand_path("urdf").read_bytes(),
            headers={"content-type": "application/xml"},
        )
        assert up.status_code == 201, up.text
        stored = {**body, "hand": {"id": up.json()["id"]}}
        expected = [c.post("/v1/grasps", json=b).json() for b in (body, stored)]
    assert expected[0]["grasps"] and expected[0]["hand"] == "demo_hand"
    lines = [
        {"job": "grasps", **body},
        {"job": "grasps", **stored},
        {"job": "grasps", **body, "hand": {"id": "0123abcd"}},
        {"job": "grasps", **body, "mesh": {"path": "objs/*.stl"}},
    ]
    manifest = tmp_path / "m.jsonl"
    manifest.write_text("".join(json.dumps(x) + "\n" for x in lines))
    report = run_batch(manifest, tmp_path / "out", settings=Settings(store_dir=str(store)))
    assert report.total == 4 and report.failed == 1, report
    docs = _docs_by_line(tmp_path / "out")
    assert _without_timings(docs[1]) == _without_timings(expected[0])
    assert _without_timings(docs[2]) == _without_timings(expected[1])
    assert docs[3]["status"] == 404 and docs[3]["field"] == "hand.id", docs[3]
    assert docs[3]["type"].endswith("/unknown-hand")
    assert docs[4]["hand"] == "demo_hand" and "grasps" in docs[4], docs[4]


# ------------------------------------------------------------------------------------------ CLI


def test_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    manifest = tmp_path / "m.jsonl"
    demo = {"job": "plan", "mesh": {"id": "demo"}, **DEMO, "top_k": 2}
    manifest.write_text(json.dumps(demo) + "\n" + json.dumps({**demo, "friction": 0.7}) + "\n")
    assert cli_main(["batch", str(manifest), "--out", str(tmp_path / "a"), "--workers", "1"]) == 0
    err = capsys.readouterr().err
    assert "2/2 jobs" in err and "jobs/s" in err and "ETA" in err
    assert "2 jobs: 2 run, 0 done before, 0 failed" in err
    args = ["batch", str(manifest), "--out", str(tmp_path / "a"), "--quiet"]
    assert cli_main(args) == 0
    assert capsys.readouterr().err == ""
    manifest.write_text(json.dumps({**demo, "friction": -1}) + "\n")
    assert cli_main(["batch", str(manifest), "--out", str(tmp_path / "b"), "--quiet"]) == 1
    missing = ["batch", str(tmp_path / "none.jsonl"), "--out", str(tmp_path / "c")]
    assert cli_main(missing) == 2
    assert "manifest: cannot read" in capsys.readouterr().err
    assert cli_main(["batch", str(manifest), "--out", str(tmp_path / "d"), "--workers", "0"]) == 2


def test_a_run_needs_its_directory_for_itself(tmp_path: Path) -> None:
    import fcntl

    out = tmp_path / "out"
    out.mkdir()
    with (out / ".lock").open("w") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        from planner.errors import InputError

        with pytest.raises(InputError, match="another batch run"):
            run_batch([{"job": "plan", "mesh": {"id": "demo"}, **DEMO}], out)


def test_interrupted_is_a_keyboard_interrupt() -> None:
    """A notebook's Ctrl-C handling sees a KeyboardInterrupt (with the report attached)."""
    assert issubclass(BatchInterrupted, KeyboardInterrupt)


# --------------------------------------------------------------------- the docs' batch page


def _readme_block(after: str, fence: str) -> str:
    """A block of the batch page (docs/batch.md)."""
    return block_after(page("batch.md"), after, fence)


def test_the_docs_batch_example_runs_as_shown(tmp_path: Path) -> None:
    script = _readme_block("<!-- batch-example", "```sh\n")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    proc = subprocess.run(
        ["bash", "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 1, proc.stderr  # a job fails, as the page says
    shown = _readme_block("and `results/` then holds", "```\n").splitlines()
    snippet = "\n".join(shown[:3]).removeprefix("$ python -c '").removesuffix("'")
    printed = subprocess.run(
        [sys.executable, "-c", snippet], cwd=tmp_path, capture_output=True, text=True, check=True
    )
    expected = shown[3:]
    printed_rows = printed.stdout.splitlines()
    assert not isinstance(job_types()["grasps"], str)  # synthesis exists
    # the grasps job ran with the defaults it takes (its best epsilon is the search's, which a
    # time budget could cut on a slow machine: only the columns before it are compared)
    assert "5 jobs: 5 run, 0 done before, 1 failed" in proc.stderr
    assert printed_rows[:-1] == expected[:-1]
    assert printed_rows[-1].split()[:6] == expected[-1].split()[:6]
    again = subprocess.run(
        ["grasp-planner", "batch", "dataset.jsonl", "--out", "results"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert "5 jobs: 0 run, 5 done before" in again.stderr, again.stderr


def test_defaults_go_to_the_jobs_that_take_them(tmp_path: Path) -> None:
    """A defaults line with a plan option (``top_k``) and one both take (``cone_edges``): the
    plan job gets both, the grasps job only what it takes and runs; a default that no job
    takes is one warning for the run, not a failure per job."""
    lines = [
        {"defaults": {"top_k": 2, "cone_edges": 6, "frobnicate": 1}},
        {"job": "plan", "mesh": {"id": "demo"}, "contacts": DEMO["contacts"]},
        {"job": "grasps", "mesh": {"id": "demo"}, "fingers": 4, "count": 2, "attempts": 2},
        {"job": "grasps", "mesh": {"id": "demo"}, "fingers": 3, "count": 1, "attempts": 1},
    ]
    manifest = tmp_path / "m.jsonl"
    manifest.write_text("".join(json.dumps(x) + "\n" for x in lines))
    plan, *grasps = read_manifest(manifest, settings=Settings(store_dir=""))
    assert plan.problem is None and plan.request is not None
    assert plan.request["top_k"] == 2 and plan.request["cone_edges"] == 6
    for job in grasps:
        assert job.kind == "grasps" and job.problem is None, job.problem
        assert job.request is not None and job.request["cone_edges"] == 6
        assert "top_k" not in job.request
    stream = io.StringIO()
    report = run_batch(
        manifest, tmp_path / "out", workers=1, progress_stream=stream, settings=Settings()
    )
    assert report.failed == 0 and report.ran == 3
    assert len(report.warnings) == 1
    assert "frobnicate" in report.warnings[0] and "top_k" not in report.warnings[0].split("(")[0]
    assert stream.getvalue().count("[batch] warning: defaults (line 1): frobnicate") == 1
