"""The README's Python examples run as written (in a temp dir, with a small ``mug.stl``)."""

from __future__ import annotations

import ast
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"^```python\n(.*?)^```", README.read_text(), flags=re.S | re.M)


def _mug(path: Path) -> None:
    """A mug-sized closed cylinder in millimetres, standing on z = 0 (radius 31.6, height 90),
    so that the plan example's contacts lie on its surface."""
    mug = trimesh.creation.cylinder(radius=31.6, height=90.0, sections=64)
    mug.apply_translation([0.0, 0.0, 45.0])
    mug.export(path)


def _run(code: str, where: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    monkeypatch.chdir(where)
    namespace: dict[str, Any] = {"__name__": "__readme__"}
    exec(compile(code, "README.md", "exec"), namespace)
    return namespace


def test_the_readme_has_its_examples() -> None:
    assert len(BLOCKS) >= 2
    for code in BLOCKS:
        ast.parse(code)  # each block is valid Python on its own


def test_the_planning_example(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (code,) = [b for b in BLOCKS if "load_mesh(" in b and "plan(" in b]
    _mug(tmp_path / "mug.stl")
    ns = _run(code, tmp_path, monkeypatch)
    result = ns["result"]
    assert len(result.grasps) == 20  # top_k=20: the mug has more feasible, collision-free spots
    assert [g.rank for g in result.grasps] == list(range(1, len(result.grasps) + 1))
    assert all(g.epsilon > 0 for g in result.grasps)
    assert (tmp_path / "heatmap.ply").stat().st_size > 0


def test_the_engine_example(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (code,) = [b for b in BLOCKS if "nth_finger(" in b]
    ns = _run(code, tmp_path, monkeypatch)
    res = ns["res"]
    assert res.feasible.any() and np.array_equal(res.margin > 0, res.feasible)
    # the block's last line, marked "# True", is an expression: evaluate it
    last = ast.parse(code).body[-1]
    assert isinstance(last, ast.Expr)
    assert eval(compile(ast.Expression(last.value), "README.md", "eval"), ns) is True


def test_the_contact_model_example(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The ContactModel block continues the engine example: the same verdicts."""
    (engine,) = [b for b in BLOCKS if "nth_finger(" in b]
    (code,) = [b for b in BLOCKS if "nth_finger_of(" in b]
    ns = _run(engine + code, tmp_path, monkeypatch)
    assert np.array_equal(ns["same"].margin, ns["res"].margin)
    last = ast.parse(code).body[-1]
    assert isinstance(last, ast.Expr)
    assert eval(compile(ast.Expression(last.value), "README.md", "eval"), ns) is True
