"""Every Python example of the documentation runs as written: the README's and those of every
page of the site (docs/**/*.md), each in a temp dir with a small ``mug.stl`` (and, for the
batch examples, the dataset the batch page makes; the client's against a real server, on its
address). A few are also checked for what their comments say."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
from doc_pages import DOCS, README, ROOT, block_after, page, pages, python_block, python_blocks
from live_server import shared_server

from planner import load_mesh, plan

BLOCKS = [(path, line, code) for path in pages() for line, code in python_blocks(path)]


def _mug(path: Path) -> None:
    """A mug-sized closed cylinder in millimetres, standing on z = 0 (radius 31.6, height 90),
    so that the plan example's contacts lie on its surface."""
    mug = trimesh.creation.cylinder(radius=31.6, height=90.0, sections=64)
    mug.apply_translation([0.0, 0.0, 45.0])
    mug.export(path)


def _dataset(where: Path) -> None:
    """The batch page's example dataset (objs/ and dataset.jsonl), made by its own shell lines
    up to the manifest (not the batch run itself)."""
    script = block_after(page("batch.md"), "<!-- batch-example", "```sh\n")
    setup = script[: script.index("EOF\n", script.index("<<'EOF'")) + len("EOF\n")]
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    subprocess.run(["bash", "-c", setup], cwd=where, env=env, check=True, timeout=120)


def _run(code: str, where: Path, monkeypatch: pytest.MonkeyPatch, name: str) -> dict[str, Any]:
    monkeypatch.chdir(where)
    _mug(where / "mug.stl")
    if "dataset.jsonl" in code:
        _dataset(where)
    namespace: dict[str, Any] = {"__name__": "__readme__"}
    if "service.client" not in code:
        exec(compile(code, name, "exec"), namespace)
        return namespace
    url = "http://127.0.0.1:8000"  # the client's examples call `make run`'s service
    assert code.count(url) == 1
    with shared_server() as server:
        exec(compile(code.replace(url, server.base_url), name, "exec"), namespace)
    return namespace


def test_the_docs_have_their_examples() -> None:
    assert len(python_blocks(README)) >= 1
    assert len(BLOCKS) >= 6
    for path, line, code in BLOCKS:
        ast.parse(code, filename=f"{path}:{line}")  # each block is valid Python on its own


@pytest.mark.parametrize(
    "path, code",
    [(path, code) for path, _, code in BLOCKS],
    ids=[f"{path.relative_to(ROOT)}:{line}" for path, line, _ in BLOCKS],
)
def test_every_python_example_runs(
    path: Path, code: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ns = _run(code, tmp_path, monkeypatch, str(path.relative_to(ROOT)))
    # an example whose last line is an expression marked "# True" states what it gives
    last = ast.parse(code).body[-1]
    marked = code.rstrip().splitlines()[-1].rstrip().endswith("# True")
    if marked:
        assert isinstance(last, ast.Expr)
        assert eval(compile(ast.Expression(last.value), str(path), "eval"), ns) is True


@pytest.mark.parametrize("path", [README, DOCS / "library" / "planning.md"], ids=lambda p: p.name)
def test_the_planning_example(path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    code = python_block(path, "export_heatmap(")
    ns = _run(code, tmp_path, monkeypatch, path.name)
    result = ns["result"]
    assert len(result.grasps) == 20  # top_k=20: the mug has more feasible, collision-free spots
    assert [g.rank for g in result.grasps] == list(range(1, len(result.grasps) + 1))
    assert all(g.epsilon > 0 for g in result.grasps)
    assert (tmp_path / "heatmap.ply").stat().st_size > 0


def test_the_engine_example(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    code = python_block(DOCS / "library" / "engine.md", "nth_finger(")
    ns = _run(code, tmp_path, monkeypatch, "engine.md")
    res = ns["res"]
    assert res.feasible.any() and np.array_equal(res.margin > 0, res.feasible)
    last = ast.parse(code).body[-1]
    assert isinstance(last, ast.Expr)
    assert eval(compile(ast.Expression(last.value), "engine.md", "eval"), ns) is True


def test_the_contact_model_example(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The ContactModel example gives the engine example's verdicts and margins."""
    engine = python_block(DOCS / "library" / "engine.md", "nth_finger(")
    code = python_block(DOCS / "library" / "engine.md", "nth_finger_of(")
    by_keywords = _run(engine, tmp_path, monkeypatch, "engine.md")["res"]
    by_model = _run(code, tmp_path, monkeypatch, "engine.md")["res"]
    assert np.array_equal(by_model.feasible, by_keywords.feasible)
    assert np.array_equal(by_model.margin, by_keywords.margin)


def test_the_batch_example_from_python(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    code = python_block(DOCS / "batch.md", "run_batch(")
    ns = _run(code, tmp_path, monkeypatch, "batch.md")
    report = ns["report"]
    assert report.total == 5 and report.failed >= 1  # the 120 mm box fails
    assert ns["table"].num_rows == 5
    assert (tmp_path / "results" / "results.parquet").stat().st_size > 0


def test_the_client_example(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    code = python_block(DOCS / "service" / "client.md", "service.client")
    ns = _run(code, tmp_path, monkeypatch, "client.md")
    result, mug = ns["result"], ns["mug"]
    assert result.from_json and len(result.grasps) == 5
    local = plan(
        load_mesh(tmp_path / "mug.stl", units="mm"),
        ns["contacts"],
        finger=ns["FingerModel"](radius=0.004, length=0.03, clearance=0.001),
        obstacles=[ns["Plane"](point=[0, 0, 0], normal=[0, 0, 1])],
        top_k=5,
    )
    remote, here = result.to_dict(), local.to_dict()
    for doc in (remote, here):
        doc.pop("timings_ms"), doc.pop("epsilon_hulls")
    assert remote == here
    out = capsys.readouterr().out
    assert "422 friction friction:" in out and mug.id in out
