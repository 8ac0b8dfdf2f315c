"""Hostile input to ``grasp-planner batch`` (service/batch/manifest.py, service/batch/): globs
over symlink loops, globs that match too much, manifest lines too long to hold.

A regression here would hang rather than fail, so what could hang runs in a subprocess with a
timeout: a hang fails the test instead of stopping CI.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from service.batch import manifest as batch_manifest
from service.batch import read_manifest, run_batch
from service.batch.manifest import LongLine, manifest_lines
from service.models import DEMO_PLAN
from service.settings import Settings

ROOT = Path(__file__).resolve().parents[3]
CONTACTS = [
    {"position": [0.05, 0.0, 0.0]},
    {"position": [-0.05, 0.0, 0.0]},
    {"position": [0.0, 0.05, 0.0]},
]
#: far longer than a correct run takes (a fraction of a second); only a hang reaches it
HANG_GUARD_S = 120.0

OBJ = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


def _line(path: str) -> str:
    return json.dumps({"job": "plan", "mesh": {"path": path}, "contacts": CONTACTS}) + "\n"


def _labels_in_subprocess(manifest: Path) -> list[Any]:
    """(line, label, problem field) of every job of ``manifest``, read in a child process that
    is killed after :data:`HANG_GUARD_S`."""
    code = (
        "import json, sys\n"
        "from service.batch import read_manifest\n"
        "from service.settings import Settings\n"
        "jobs = read_manifest(sys.argv[1], settings=Settings(store_dir=''))\n"
        "print(json.dumps([[j.line, j.label, j.problem and j.problem['field']] for j in jobs]))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    try:
        proc = subprocess.run(
            [sys.executable, "-c", code, str(manifest)],
            capture_output=True,
            text=True,
            timeout=HANG_GUARD_S,
            env=env,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"reading {manifest.name} did not finish in {HANG_GUARD_S:.0f} s (a hang)")
    assert proc.returncode == 0, proc.stderr
    rows: list[Any] = json.loads(proc.stdout)
    return rows


# ------------------------------------------------------------------------------------ globs


def test_a_glob_does_not_follow_directory_symlinks(tmp_path: Path) -> None:
    """``objs/**/*.obj`` over a tree with ``loop -> .`` and ``sub/up -> ..``: glob.glob walks
    ``loop/loop/...`` 40 deep with one loop (41 rows for one file) and, with two, forever."""
    objs = tmp_path / "objs"
    (objs / "sub").mkdir(parents=True)
    (objs / "a.obj").write_bytes(OBJ)
    (objs / "sub" / "b.obj").write_bytes(OBJ + b"\n")
    (objs / "loop").symlink_to(".")
    (objs / "sub" / "up").symlink_to("..")
    manifest = tmp_path / "m.jsonl"
    manifest.write_text(_line("objs/**/*.obj") + _line("objs/*/*.obj"))
    assert _labels_in_subprocess(manifest) == [
        [1, "objs/a.obj", None],
        [1, "objs/sub/b.obj", None],
        [2, "objs/sub/b.obj", None],
    ]


def test_glob_matches_are_one_per_file(tmp_path: Path) -> None:
    """Two names of one file (a symlinked file) are one job, under the first name."""
    objs = tmp_path / "objs"
    objs.mkdir()
    (objs / "a.obj").write_bytes(OBJ)
    (objs / "b.obj").symlink_to("a.obj")
    (objs / "c.obj").write_bytes(OBJ + b"\n")
    (tmp_path / "m.jsonl").write_text(_line("objs/*.obj"))
    jobs = read_manifest(tmp_path / "m.jsonl", settings=Settings(store_dir=""))
    assert [(j.label, j.problem) for j in jobs] == [("objs/a.obj", None), ("objs/c.obj", None)]


def test_a_glob_over_the_bound_is_an_error_naming_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(batch_manifest, "MAX_GLOB_MATCHES", 3)
    objs = tmp_path / "objs"
    objs.mkdir()
    for i in range(5):
        (objs / f"{i}.obj").write_bytes(OBJ + b"\n" * i)
    (tmp_path / "m.jsonl").write_text(_line("objs/*.obj") + _line("objs/[012].obj"))
    jobs = read_manifest(tmp_path / "m.jsonl", settings=Settings(store_dir=""))
    first, *rest = jobs
    assert first.line == 1 and first.problem is not None
    assert first.problem["status"] == 422 and first.problem["field"] == "mesh.path"
    assert first.problem["detail"] == (
        "mesh.path: 'objs/*.obj' matches more than 3 files (the bound of one glob, "
        "MAX_GLOB_MATCHES in service/batch/manifest.py); narrow it or split it over several "
        "lines"
    )
    assert [(j.line, j.label, j.problem) for j in rest] == [
        (2, f"objs/{i}.obj", None) for i in range(3)
    ]


def test_a_pattern_longer_than_a_path_is_an_error(tmp_path: Path) -> None:
    """A literal path past NAME_MAX/PATH_MAX raised ENAMETOOLONG out of read_manifest."""
    lines = [
        {"mesh": {"path": "a" * 300 + ".obj"}, "contacts": CONTACTS},
        {"mesh": {"path": "a/" * 2100 + "b.obj"}, "contacts": CONTACTS},
    ]
    jobs = read_manifest(lines, tmp_path, Settings(store_dir=""))
    assert [(j.problem or {}).get("field") for j in jobs] == ["mesh.path", "mesh.path"]
    assert "is not a file" in jobs[0].problem["detail"]  # type: ignore[index]
    assert jobs[1].problem["detail"] == (  # type: ignore[index]
        "mesh.path: expected a file name or a glob of at most 4096 characters; got 4205 characters"
    )
    assert len(jobs[1].label) < 1100


# ------------------------------------------------------------------------------ long lines


class _Spy(io.BytesIO):
    """A file that records the longest piece handed out."""

    longest = 0

    def readline(self, size: int | None = -1) -> bytes:
        line = super().readline(size)
        self.longest = max(self.longest, len(line))
        return line


def test_manifest_lines_never_hold_a_long_line() -> None:
    body = b"a" * 1000 + b"\n" + b"b" * 10_000_000 + b"\r\n" + b"c" * 1001 + b"\n" + b"d" * 999
    spy = _Spy(body)
    lines = list(manifest_lines(spy, 1000, chunk=4096))
    assert lines[0] == "a" * 1000 and lines[3] == "d" * 999
    assert lines[1] == LongLine(10_000_001, hashlib.sha256(b"b" * 10_000_000 + b"\r").hexdigest())
    assert lines[2] == LongLine(1001, hashlib.sha256(b"c" * 1001).hexdigest())
    assert spy.longest <= 4096
    bad = list(manifest_lines(io.BytesIO(b'{"a": 1}\n\xff\xfe\n'), 100))
    assert bad[0] == '{"a": 1}' and isinstance(bad[1], UnicodeDecodeError)


def _padded(entry: dict[str, Any], size: int) -> bytes:
    """``entry`` as one JSON line of exactly ``size`` bytes (spaces before the brace)."""
    text = json.dumps(entry).encode()
    return text[:-1] + b" " * (size - len(text)) + b"}"


def test_a_line_over_the_bound_is_a_failed_row_and_the_table_is_written(tmp_path: Path) -> None:
    """Lines are bounded as REST bodies (GRASP_MAX_BODY_BYTES, here 4096): one byte over is a
    413 row naming the line and its length; neither it nor a long broken line is copied into
    the table; the jobs around them run and results.parquet has every row."""
    limit = 4096
    demo = {"job": "plan", **DEMO_PLAN, "top_k": 2}
    lines = [
        _padded(demo, limit),  # exactly at the bound: runs
        _padded({**demo, "friction": 0.6}, limit + 1),
        b"not json " + b"x" * 3000,
        json.dumps({**demo, "friction": 0.7}).encode(),
    ]
    (tmp_path / "m.jsonl").write_bytes(b"\n".join(lines) + b"\n")
    cfg = Settings(store_dir="", max_body_bytes=limit)
    report = run_batch(tmp_path / "m.jsonl", tmp_path / "out", workers=1, settings=cfg)
    rows = {r["line"]: r for r in report.table().to_pylist()}
    assert sorted(rows) == [1, 2, 3, 4]
    assert [rows[n]["status"] for n in (1, 2, 3, 4)] == ["ok", "failed", "failed", "ok"]
    assert rows[2]["http_status"] == 413 and rows[2]["problem_type"].endswith("/payload-too-large")
    assert rows[2]["problem_detail"] == (
        "manifest line 2: 4097 bytes; the limit of a line is 4096 bytes (GRASP_MAX_BODY_BYTES, "
        "as for a REST body)"
    )
    assert rows[2]["problem_field"] == "body" and "friction" not in rows[2]["options"]
    assert rows[3]["problem_type"].endswith("/malformed-body")
    assert len(rows[3]["options"]) < 1100 and rows[3]["options"].endswith(" characters in all)")
    assert all(len(json.dumps(r)) < 6000 for r in rows.values())
    # the same manifest again: nothing new runs, the failed lines keep their hashes
    again = run_batch(tmp_path / "m.jsonl", tmp_path / "out", workers=1, settings=cfg)
    assert (again.ran, again.skipped) == (0, 4)
