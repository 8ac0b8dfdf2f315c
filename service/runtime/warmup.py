"""Imported by the planning pool's fork server (:mod:`service.runtime.workers`) before it forks any
worker: compiles the planner's numba kernels there once (or loads them from numba's cache), so
every worker inherits the machine code and no request pays for the JIT.

In the container the cache directory (``NUMBA_CACHE_DIR``, on the ``/tmp`` tmpfs) starts empty
at every start; the image carries the kernels compiled at build time in a read-only directory
named by ``PLANNER_KERNEL_CACHE_SEED`` (numba only uses a cache directory it can write), which
:func:`seed_numba_cache` copies in first. Where the running CPU differs from the build
machine's, numba finds no matching entry and compiles as before.
"""

import logging
import os
import shutil
from pathlib import Path

from planner import warm_up

logger = logging.getLogger(__name__)


def seed_numba_cache(seed: str | None, cache: str | None) -> int:
    """Copy the files under ``seed`` into ``cache`` (same relative paths) where ``cache`` has no
    file of that name yet; returns how many were copied (0 when either is unset or ``seed`` is
    not a directory). Never raises: a cache that cannot be seeded is compiled into instead."""
    if not seed or not cache or not os.path.isdir(seed):
        return 0
    copied = 0
    try:
        for src in Path(seed).rglob("*"):
            if not src.is_file():
                continue
            dst = Path(cache) / src.relative_to(seed)
            if dst.exists():
                continue
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
            copied += 1
    except OSError as exc:
        logger.warning("seeding numba's cache from %s failed: %s", seed, exc)
    return copied


seed_numba_cache(os.environ.get("PLANNER_KERNEL_CACHE_SEED"), os.environ.get("NUMBA_CACHE_DIR"))
try:
    warm_up()
except Exception:  # the workers retry (and report a real failure on their first job)
    logger.exception("compiling the planner's kernels failed")
