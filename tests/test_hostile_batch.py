"""Hostile input to ``grasp-planner batch`` (service/batch_manifest.py, service/batch.py): globs
over symlink loops, globs that match too much, manifest lines too long to hold.

A regression here would hang rather than fail, so what could hang runs in a subprocess with a
timeout: a hang fails the test instead of stopping CI.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from service import batch_manifest
from service.batch import read_manifest
from service.settings import Settings

ROOT = Path(__file__).resolve().parents[1]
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
        "MAX_GLOB_MATCHES in service/batch_manifest.py); narrow it or split it over several "
        "lines"
    )
    assert [(j.line, j.label, j.problem) for j in rest] == [
        (2, f"objs/{i}.obj", None) for i in range(3)
    ]
