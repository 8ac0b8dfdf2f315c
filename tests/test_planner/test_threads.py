"""planner._threads: BLAS limited to one thread inside the engine's calls, restored after, and
left alone where it already runs one thread."""

from __future__ import annotations

from contextlib import nullcontext

from planner._threads import _controller, single_threaded_blas


def _blas_threads() -> list[int]:
    return [lib.num_threads for lib in _controller().lib_controllers if lib.user_api == "blas"]


def test_single_threaded_blas_limits_and_restores() -> None:
    with _controller().limit(limits=2, user_api="blas"):
        before = _blas_threads()
        with single_threaded_blas():
            assert all(n == 1 for n in _blas_threads())
        assert _blas_threads() == before


def test_single_threaded_blas_changes_nothing_when_already_single() -> None:
    with _controller().limit(limits=1, user_api="blas"):
        context = single_threaded_blas()
        assert isinstance(context, nullcontext)
        with context:
            assert all(n == 1 for n in _blas_threads())
        assert all(n == 1 for n in _blas_threads())
