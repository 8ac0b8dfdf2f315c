"""Compile the planner's numba kernels ahead of time into ``planner._aot_kernels`` (a build step).

The container image ships no numba and no llvmlite (177 MB): its builder stage, which has
them, runs this script. It compiles every kernel with numba at run time (``planner.warm_up``:
the signatures the planner calls them with), reads each one's compiled signatures and exports
them with numba's ahead-of-time compiler (``numba.pycc``, which needs a C compiler and Python's
headers) into one extension module next to the installed ``planner`` package; without numba
the kernel wrappers take its functions (:mod:`planner._aot`).

pycc compiles with numba's default error model, "python" (a division by zero raises); the
kernels are written for ``error_model="numpy"`` (inf or nan, as their ``njit`` says), so the
script gives pycc's compilation that model. A kernel compiled for more than one signature
fails the build: its callers should pass one dtype and layout (:func:`kernel_input`).

Usage: ``python docker/aot.py [OUTPUT_DIR] [--cpu NAME]``; the output directory is the
installed ``planner`` package's by default, the CPU the generic one of the architecture (the
image may run on another machine than the build's).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

#: the modules whose kernels the wrappers hold in a ``KernelSet`` (attribute ``_kernel`` or
#: ``kernel``)
KERNEL_SET_MODULES = (
    "planner.closure._kernels",
    "planner.closure._basis_kernels",
    "planner.closure._conic_kernels",
    "planner.closure._frame_kernels",
    "planner.closure._hull_kernels",
    "planner.closure._prism_kernels",
    "planner.closure._soft_conic_kernels",
    "planner.forces._checks",
)


def kernels() -> Iterator[tuple[str, str, Any]]:
    """(module, kernel name, numba dispatcher) of every kernel compiled in this process (all
    of them after ``planner.warm_up()``; the image's build then checks, with numba gone, that
    the warm-up finds every one in the module)."""
    from planner.closure._kernels import KernelSet
    from planner.forces import _simplex
    from planner.hands import _ik_kernel

    for name in KERNEL_SET_MODULES:
        module = importlib.import_module(name)
        for value in vars(module).values():
            if isinstance(value, KernelSet):
                for kernel, dispatcher in value.compiled.items():
                    yield name, kernel, dispatcher
    if "solve" in _simplex._COMPILED:
        yield _simplex.__name__, "_solve_all", _simplex._COMPILED["solve"]
    for short, kernel in _ik_kernel._KERNELS.items():
        if short in _ik_kernel._COMPILED:
            yield _ik_kernel.__name__, kernel, _ik_kernel._COMPILED[short]


def numpy_error_model() -> None:
    """Make pycc compile with ``error_model="numpy"``, the kernels' (see the docstring)."""
    import numba.pycc.compiler as pycc_compiler
    from numba.core.compiler import Flags

    class NumpyModelFlags(Flags):  # type: ignore[misc]
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self.error_model = "numpy"

    pycc_compiler.Flags = NumpyModelFlags


def build(
    entries: list[tuple[str, str, Any]], output_dir: Path, cpu: str = "", name: str = "_aot_kernels"
) -> Path:
    """Compile ``entries`` (module, kernel, dispatcher) into the extension ``name`` in
    ``output_dir``; returns its path."""
    from planner import _aot

    with warnings.catch_warnings():  # "The 'pycc' module is pending deprecation"
        warnings.simplefilter("ignore")
        from numba.pycc import CC
    numpy_error_model()
    cc = CC(name)
    cc.output_dir = str(output_dir)
    cc.target_cpu = cpu
    for module, kernel, dispatcher in entries:
        signatures = dispatcher.nopython_signatures
        if len(signatures) != 1:
            raise SystemExit(
                f"{module}.{kernel} is compiled for {len(signatures)} signatures, "
                f"expected 1: {[str(s) for s in signatures]}"
            )
        cc.export(_aot.symbol(module, kernel), signatures[0])(dispatcher.py_func)
    cc.compile()
    return output_dir / cc.output_file  # (a file name: the extension's, with its suffix)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output_dir", nargs="?", type=Path)
    parser.add_argument("--cpu", default="", help="LLVM CPU name; default: generic")
    args = parser.parse_args(argv)
    import planner

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from numba.pycc.platform import Toolchain
    Toolchain()  # no compiler: fail now, not after compiling every kernel with numba
    start = time.perf_counter()
    planner.warm_up()
    entries = list(kernels())
    output_dir = args.output_dir or Path(planner.__file__).parent
    path = build(entries, output_dir, args.cpu)
    print(f"{len(entries)} kernels -> {path} in {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
