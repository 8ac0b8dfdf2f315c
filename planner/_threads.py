"""BLAS threads: one for the engine's many small products.

OpenBLAS's worker threads spin for a while after each threaded product and compete with the
thread that goes on computing (and with qhull's threads); the engine's products are small
(6 x 6 to a few thousand x 6), where extra threads never pay. :func:`single_threaded_blas`
limits BLAS to one thread for a block, through one process-wide threadpoolctl controller
(building one scans every loaded library: about a millisecond with numba's LLVM loaded; entering
and leaving the limit costs about 10 us).
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from typing import Any, ParamSpec, TypeVar

from threadpoolctl import ThreadpoolController

P = ParamSpec("P")
R = TypeVar("R")

_LOCK = threading.Lock()
_CONTROLLER: list[ThreadpoolController] = []


def _controller() -> ThreadpoolController:
    with _LOCK:
        if not _CONTROLLER:
            _CONTROLLER.append(ThreadpoolController())
        return _CONTROLLER[0]


def single_threaded_blas() -> AbstractContextManager[Any]:
    """A context in which BLAS uses one thread (restored on exit). Where every BLAS library
    already runs one thread (``OPENBLAS_NUM_THREADS=1``, as the service and the benchmarks set
    it), nothing is changed: asking costs about 1 us, a limit about 10."""
    controller = _controller()
    if all(lib.num_threads == 1 for lib in controller.lib_controllers if lib.user_api == "blas"):
        return nullcontext()
    return controller.limit(limits=1, user_api="blas")


def blas_single_unless(keyword: str, value: object) -> Callable[[Callable[P, R]], Callable[P, R]]:
    """Decorator: run the function with :func:`single_threaded_blas` unless its keyword argument
    ``keyword`` equals ``value``."""

    def decorate(func: Callable[P, R]) -> Callable[P, R]:
        @functools.wraps(func)
        def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
            if kwargs.get(keyword) == value:
                return func(*args, **kwargs)
            with single_threaded_blas():
                return func(*args, **kwargs)

        return wrapper

    return decorate
