"""The rooms of service/ (docs/layout.md): every module imports only downwards, with no import
cycle, deferred or not; the worker runtime, the store, the problem catalogue and batch runs load
no web framework; the faces use only what ``planner`` exports.

Every import counts: at module level, inside functions, and under ``if TYPE_CHECKING`` (a
type-only import is still a door between rooms). A package's ``__init__`` that re-exports its
modules is a facade: importing ``service.batch.worker`` is an edge to that module only, not to
the ``service.batch`` package that Python also initialises on the way.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import planner

ROOT = Path(__file__).resolve().parents[2]
SERVICE = ROOT / "service"

#: each room of service/, by module name prefix (the longest match wins)
ROOMS = {
    "service.settings": "settings",
    "service.problems": "problems",
    "service.runtime": "runtime",
    "service.store": "store",
    "service.models": "models",
    "service.jobs": "jobs",
    "service.batch": "batch",
    "service.http": "http",
    "service.cli": "faces",
    "service.server": "faces",
    "service.client": "client",
}
#: the rooms each room may import (itself always): only downwards
DOWN = {
    "settings": set(),
    "runtime": set(),
    "store": set(),
    "problems": {"runtime", "store"},
    "models": set(),
    "jobs": {"models", "runtime", "store", "problems", "settings"},
    "batch": {"jobs", "models", "runtime", "store", "problems", "settings"},
    "http": {"jobs", "models", "runtime", "store", "problems", "settings"},
    "faces": {"http", "batch", "jobs", "models", "runtime", "store", "problems", "settings"},
    "client": set(),
}
#: the third-party packages a room may not import
BANNED = {
    "settings": {"fastapi", "starlette", "uvicorn"},
    "runtime": {"fastapi", "starlette", "uvicorn", "pydantic"},
    "store": {"fastapi", "starlette", "uvicorn", "pydantic"},
    "problems": {"fastapi", "starlette", "uvicorn", "pydantic"},
    "models": {"fastapi", "starlette", "uvicorn"},
    "jobs": {"fastapi", "starlette", "uvicorn"},
    "batch": {"fastapi", "starlette", "uvicorn"},
    "http": set(),
    "faces": set(),
    "client": {"fastapi", "starlette", "uvicorn", "pydantic"},
}
#: what ``import X`` must leave out of ``sys.modules``
LIGHT = ("service.problems", "service.runtime", "service.store", "service.batch", "service.jobs")


def _name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_name(p): p for p in sorted(SERVICE.rglob("*.py"))}


def _room(module: str) -> str | None:
    best = max(
        (p for p in ROOMS if module == p or module.startswith(p + ".")), key=len, default=None
    )
    return ROOMS[best] if best else None


def _imports(module: str) -> list[tuple[int, str, list[str]]]:
    """(line, imported module, names) of every import of ``module`` (anywhere in it), with
    relative imports made absolute."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, base] if base else up)
            out.append((node.lineno, base, [a.name for a in node.names]))
    return out


def _edges(module: str) -> list[tuple[int, str]]:
    """(line, service module) of each service module that ``module`` imports: ``from a import
    b`` is an edge to ``a.b`` when that is a module, else to ``a``."""
    out = []
    for line, target, names in _imports(module):
        if target != "service" and not target.startswith("service."):
            continue
        subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in MODULES]
        out += [(line, s) for s in subs]
        if len(subs) < len(names) or not names:
            out.append((line, target))
    return [(line, t) for line, t in out if t != module and t != "service"]


GRAPH = {m: sorted({t for _, t in _edges(m)}) for m in MODULES}


def _cycle() -> list[str] | None:
    """An import cycle among the modules of service/, or None."""
    state: dict[str, int] = {}  # 1: on the path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for t in GRAPH.get(m, []):
            if state.get(t) == 1:
                return [*path[path.index(t) :], t]
            if t not in state and (found := visit(t)):
                return found
        path.pop()
        state[m] = 2
        return None

    for m in MODULES:
        if m not in state and (found := visit(m)):
            return found
    return None


def test_there_is_no_import_cycle() -> None:
    cycle = _cycle()
    print("import graph of service/:")
    for m, targets in GRAPH.items():
        print(f"  {m} -> {', '.join(targets) or '-'}")
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_every_module_is_in_a_room() -> None:
    homeless = [m for m in MODULES if m != "service" and _room(m) is None]
    assert not homeless, f"modules in no room of ROOMS: {homeless}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m != "service"))
def test_imports_go_only_downwards(module: str) -> None:
    room = _room(module)
    assert room is not None, f"{module} is in no room of ROOMS"
    wrong = []
    for line, target in _edges(module):
        other = _room(target)
        if other != room and other not in DOWN[room]:
            wrong.append(f"line {line}: {target} (room {other})")
    for line, target, _ in _imports(module):
        if target.split(".")[0] in BANNED[room]:
            wrong.append(f"line {line}: {target} (not in room {room})")
    assert not wrong, f"{module} (room {room}) imports upwards or across: {wrong}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_the_faces_use_the_public_api(module: str) -> None:
    """``from planner import NAME`` with NAME in ``planner.__all__`` (or the public module
    :mod:`planner.limits`), nothing deeper."""
    wrong = []
    for line, target, names in _imports(module):
        if target == "planner":
            extra = [n for n in names if n not in planner.__all__ and n != "limits"]
            wrong += [f"line {line}: planner.{n} is not exported" for n in extra]
        elif target.startswith("planner.") or (target == "planner" and not names):
            wrong.append(f"line {line}: {target}")
    assert not wrong, f"{module} reaches past planner's public API: {wrong}"


@pytest.mark.parametrize("module", LIGHT)
def test_importing_loads_no_web_framework(module: str) -> None:
    probe = (
        f"import sys, {module}\n"
        "web = sorted({m.split('.')[0] for m in sys.modules} & {'fastapi', 'starlette'})\n"
        "assert not web, web\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, timeout=300
    )
    assert proc.returncode == 0, f"import {module} loads {proc.stderr.strip().splitlines()[-1:]}"
