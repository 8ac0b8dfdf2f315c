"""The planner's kernels compiled ahead of time, for a runtime without numba.

Where numba is installed (every development and test environment) the kernels are compiled
by numba at run time, as always: numba's ``njit`` with ``cache=True``. The container image
does not ship numba and its LLVM (llvmlite, 177 MB of the image): its build compiles every
kernel, for the signatures the planner calls it with, into one extension module,
``planner._aot_kernels`` (``docker/aot.py``, with numba's ahead-of-time compiler ``numba.pycc``),
and the kernel wrappers (:class:`planner.closure._kernels.KernelSet`, the hand's and the
payload's ``_kernel``) take the function of that module by its name here when numba cannot
be imported.

An ahead-of-time function checks the number of dimensions of an array argument, not its
dtype or layout: its callers pass C-contiguous writable arrays of the dtype it was compiled
for (:func:`planner.closure._kernels.kernel_input`), as they do for numba's compiled code (a
different type would compile a new specialisation there).
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
from collections.abc import Callable
from typing import Any

#: the extension module the container image's build writes (``docker/aot.py``)
AOT_MODULE = "planner._aot_kernels"


def symbol(module: str, kernel: str) -> str:
    """The name of ``kernel`` of the planner module ``module`` in :data:`AOT_MODULE`, e.g.
    ``symbol("planner.closure._kernels", "_exact_scan") == "closure_kernels__exact_scan"``."""
    path = module.removeprefix("planner.").split(".")
    return "_".join(part.strip("_") for part in path) + "__" + kernel.strip("_")


@functools.cache
def numba_available() -> bool:
    """numba can be imported here (without importing it: that loads LLVM)."""
    try:
        return importlib.util.find_spec("numba") is not None
    except (ImportError, ValueError):
        return False


@functools.cache
def _module() -> Any:
    return importlib.import_module(AOT_MODULE)


def compiled(module: str, kernel: str) -> Callable[..., Any]:
    """The ahead-of-time compiled ``kernel`` of ``module``.

    Raises
    ------
    ImportError
        When neither numba nor the ahead-of-time module (or that kernel in it) is installed.
    """
    try:
        kernel_function: Callable[..., Any] = getattr(_module(), symbol(module, kernel))
        return kernel_function
    except (ImportError, AttributeError) as exc:
        raise ImportError(
            f"the planner's kernel {module}.{kernel} needs numba, or {AOT_MODULE} built with "
            f"it (docker/aot.py); neither is installed: {exc}"
        ) from exc
