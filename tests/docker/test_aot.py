"""The kernels compiled ahead of time (``docker/aot.py``, ``planner._aot``), as the image has them.

One kernel module (the contact frames', four small kernels) is compiled with numba's pycc into
a temporary directory; its functions must give the bits numba's run-time compilation gives, keep
the kernels' ``error_model="numpy"`` (a zero row gives nan, no ZeroDivisionError), and be what
the kernel wrappers return when numba cannot be imported. Skipped where pycc, a C compiler or
Python's headers are missing.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
import sysconfig
import warnings
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from planner import _aot
from planner.closure import _frame_kernels
from planner.closure._kernels import KernelSet

AOT = Path(__file__).resolve().parents[2] / "docker" / "aot.py"
FRAMES = "planner.closure._frame_kernels"


def _load(name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _can_build() -> str | None:
    """Why the ahead-of-time compiler cannot run here, or None."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if importlib.util.find_spec("numba.pycc") is None:
            return "numba.pycc is not installed"
    if shutil.which(os.environ.get("CC", "cc")) is None:
        return "no C compiler"
    if not (Path(sysconfig.get_paths()["include"]) / "Python.h").exists():
        return "no Python.h"
    return None


@pytest.fixture(scope="module")
def aot_script() -> ModuleType:
    return _load("docker_aot", AOT)


@pytest.fixture(scope="module")
def frames_module(aot_script: ModuleType, tmp_path_factory: pytest.TempPathFactory) -> ModuleType:
    """The frame kernels compiled ahead of time, loaded."""
    reason = _can_build()
    if reason:
        pytest.skip(reason)
    _frame_kernels.warm_up()
    entries = [e for e in aot_script.kernels() if e[0] == FRAMES]
    assert len(entries) == 4
    out = tmp_path_factory.mktemp("aot")
    path = aot_script.build(entries, out, name="_aot_frames_test")
    return _load("_aot_frames_test", path)


def _jit(name: str) -> Any:
    return _frame_kernels._kernel(name)


def test_symbol_names() -> None:
    assert _aot.symbol(FRAMES, "_unit_rows") == "closure_frame_kernels__unit_rows"
    assert _aot.symbol("planner.forces._simplex", "_solve_all") == "forces_simplex__solve_all"


def test_missing_kernel_names_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_aot, "_module", lambda: ModuleType("empty"))
    with pytest.raises(ImportError, match=r"_frame_kernels\._nothing needs numba"):
        _aot.compiled(FRAMES, "_nothing")


def test_one_signature_per_kernel(aot_script: ModuleType, tmp_path: Path) -> None:
    numba = pytest.importorskip("numba")

    @numba.njit
    def twice(x: Any) -> Any:
        return 2 * x

    twice(1)
    twice(1.0)
    with pytest.raises(SystemExit, match="compiled for 2 signatures, expected 1"):
        aot_script.build([("planner.toy", "twice", twice)], tmp_path, name="_aot_toy")


def test_same_bits_as_jit(frames_module: ModuleType) -> None:
    rng = np.random.default_rng(26)
    pts = rng.normal(size=(40, 3))
    nrm = rng.normal(size=(40, 3))
    center = rng.normal(size=3)
    angle = np.linspace(0.0, 2.0 * np.pi, 5, endpoint=False)
    edge_args = (pts, nrm, np.cos(angle), np.sin(angle), 0.4, 1.16**0.5, center, 0.05)
    for name, args, shape in (
        ("_edge_wrenches", edge_args, (40, 5, 6)),
        ("_section_wrenches", (pts, nrm, center, 0.05), (40, 3, 6)),
    ):
        want, got = np.empty(shape), np.empty(shape)
        _jit(name)(*args, want)
        getattr(frames_module, _aot.symbol(FRAMES, name))(*args, got)
        np.testing.assert_array_equal(got, want)


def test_numpy_error_model(frames_module: ModuleType) -> None:
    rows = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0]])
    want, got = np.empty((2, 3)), np.empty((2, 3))
    assert _jit("_unit_rows")(rows, want) is False
    unit_rows = getattr(frames_module, _aot.symbol(FRAMES, "_unit_rows"))
    assert unit_rows(rows, got) is False  # no ZeroDivisionError: numpy's error model
    np.testing.assert_array_equal(got, want)
    assert np.isnan(got[1]).all()
    np.testing.assert_array_equal(got[0], [0.6, 0.8, 0.0])


def test_wrappers_take_aot_without_numba(
    frames_module: ModuleType, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(_aot, "numba_available", lambda: False)
    monkeypatch.setattr(_aot, "_module", lambda: frames_module)
    kernels = KernelSet(vars(_frame_kernels), (), ("_unit_rows", "_section_wrenches"))
    unit_rows = kernels("_unit_rows")
    assert unit_rows is getattr(frames_module, _aot.symbol(FRAMES, "_unit_rows"))
    out = np.empty((1, 3))
    assert unit_rows(np.array([[0.0, 0.0, 2.0]]), out) is True
    np.testing.assert_array_equal(out, [[0.0, 0.0, 1.0]])


def test_the_build_finds_every_kernel_with_one_signature(aot_script: ModuleType) -> None:
    """What the image's build exports: after ``planner.warm_up()`` every ``KernelSet`` of the
    planner lives in a module the build lists, and every compiled kernel has exactly one
    signature (a second one fails the build, a kernel left out is an ImportError in the image
    when it is first called)."""
    pytest.importorskip("numba")
    import pkgutil

    import planner

    planner.warm_up()
    sets = set()
    for info in pkgutil.walk_packages(planner.__path__, "planner."):
        module = importlib.import_module(info.name)
        for value in vars(module).values():
            if isinstance(value, KernelSet):  # (or one imported from its module)
                sets.add(value._namespace["__name__"])
    assert sets <= set(aot_script.KERNEL_SET_MODULES), sets - set(aot_script.KERNEL_SET_MODULES)
    entries = list(aot_script.kernels())
    assert {m for m, _, _ in entries} >= sets
    for module, kernel, dispatcher in entries:
        assert len(dispatcher.nopython_signatures) == 1, (module, kernel)
