"""The layout shows the architecture (docs/layout.md): one-way doors between the rooms of
planner/, no private name crossing a module, and no function over 80 lines (docstring aside)
unless a ``# one piece:`` comment in it says why."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: longest function body in planner/ and service/, in lines without its docstring
MAX_LINES = 80
#: planner/<room>/ may not import these rooms
DOORS = {
    "closure": ("geometry", "hands", "pipeline", "synthesis"),
    "geometry": ("closure", "hands", "pipeline", "synthesis"),
    "hands": ("closure", "pipeline", "synthesis"),
    "pipeline": ("synthesis",),
    "forces": ("geometry", "hands", "pipeline", "synthesis"),
}


def _modules(*roots: str) -> list[Path]:
    return sorted(p for root in roots for p in (ROOT / root).rglob("*.py"))


def _imports(path: Path) -> list[tuple[int, str, list[str]]]:
    """(line, module, names) of every absolute import in ``path``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module, [a.name for a in node.names]))
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name, []) for a in node.names]
    return out


def _where(path: Path, line: int) -> str:
    return f"{path.relative_to(ROOT)}:{line}"


def test_the_planner_never_imports_the_service() -> None:
    for path in _modules("planner"):
        for line, module, _ in _imports(path):
            assert not module.startswith("service"), _where(path, line)


def test_the_rooms_have_one_way_doors() -> None:
    for room, closed in DOORS.items():
        if not (ROOT / "planner" / room).is_dir():
            continue
        for path in _modules(f"planner/{room}"):
            for line, module, _ in _imports(path):
                for other in closed:
                    assert not module.startswith(f"planner.{other}"), _where(path, line)


def test_no_private_name_crosses_a_module() -> None:
    for path in _modules("planner", "service"):
        for line, module, names in _imports(path):
            if module.startswith(("planner", "service")):
                package = ROOT / module.replace(".", "/")
                private = [
                    n
                    for n in names
                    if n.startswith("_")
                    and not n.startswith("__")
                    and not (package / f"{n}.py").exists()  # a private module of the package
                ]
                assert not private, f"{_where(path, line)}: {private} from {module}"


def _long_functions() -> list[str]:
    found = []
    for path in _modules("planner", "service"):
        source = path.read_text().splitlines()
        for node in ast.walk(ast.parse("\n".join(source))):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            assert node.end_lineno is not None
            lines = node.end_lineno - node.lineno + 1
            body0 = node.body[0]
            if isinstance(body0, ast.Expr) and isinstance(body0.value, ast.Constant):
                assert body0.end_lineno is not None
                lines -= body0.end_lineno - body0.lineno + 1
            text = "\n".join(source[node.lineno - 1 : node.end_lineno])
            if lines > MAX_LINES and "# one piece:" not in text:
                found.append(f"{_where(path, node.lineno)} {node.name}: {lines} lines")
    return found


def test_no_function_is_over_80_lines_without_a_reason() -> None:
    assert _long_functions() == []


@pytest.mark.parametrize("name", ["planner", "service"])
def test_every_module_has_a_docstring(name: str) -> None:
    for path in _modules(name):
        if path.name == "__init__.py" and not path.read_text().strip():
            continue
        assert ast.get_docstring(ast.parse(path.read_text())), path.relative_to(ROOT)


def test_no_test_folder_hides_a_package() -> None:
    """pytest puts tests/ (and each test file's folder) on sys.path; a folder there named like
    a package that an editable install provides (through a finder after the path's, not a
    folder on the path) is imported as an empty namespace package in its place:
    ``No module named 'planner.geometry'`` in every test."""
    hidden = {"planner", "service"}
    found = [p for p in (ROOT / "tests").rglob("*") if p.is_dir() and p.name in hidden]
    assert not found, found
