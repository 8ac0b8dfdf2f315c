"""The public API: ``planner`` itself exports what a caller needs, and ``__all__`` says so."""

from __future__ import annotations

from types import ModuleType

import planner

#: what the library's users call (issue 10): the entry points, the inputs, the errors
REQUIRED = {
    "nth_finger",
    "plan",
    "load_mesh",
    "mesh_from_arrays",
    "Contact",
    "FingerModel",
    "Plane",
    "Box",
    "evaluate_grasp",
    "verify_certificate",
    "ferrari_canny",
    "export_heatmap",
    "PlannerError",
    "InputError",
    "LimitError",
    "DegenerateContactsError",
    "SolverError",
}


def _public_names() -> set[str]:
    return {
        name
        for name, value in vars(planner).items()
        if not name.startswith("_") and not isinstance(value, ModuleType)
    }


def test_all_is_exactly_the_public_names() -> None:
    assert len(planner.__all__) == len(set(planner.__all__)), "a name is listed twice"
    assert sorted(planner.__all__) == sorted(_public_names())


def test_the_entry_points_are_exported() -> None:
    assert set(planner.__all__) >= REQUIRED, REQUIRED - set(planner.__all__)


def test_every_export_is_the_planner_s_own() -> None:
    for name in planner.__all__:
        obj = getattr(planner, name)
        module = getattr(obj, "__module__", None)
        if module is None:  # a constant (a dict, a tuple): defined in a module of the planner
            module = next(m.__name__ for m in _modules() if any(v is obj for v in vars(m).values()))
        assert module.startswith("planner."), (name, module)


def _modules() -> list[ModuleType]:
    import sys

    return [m for n, m in sorted(sys.modules.items()) if n.startswith("planner.")]


def test_star_import_gives_the_api() -> None:
    namespace: dict[str, object] = {}
    exec("from planner import *", namespace)
    assert REQUIRED <= set(namespace)
