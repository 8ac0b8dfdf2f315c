"""Imported by the planning pool's fork server (:mod:`service.workers`) before it forks any
worker: compiles the planner's numba kernels there once (or loads them from numba's cache), so
every worker inherits the machine code and no request pays for the JIT."""

import logging

from planner.closure.exact import warm_up

try:
    warm_up()
except Exception:  # the workers retry (and report a real failure on their first job)
    logging.getLogger(__name__).exception("compiling the planner's kernels failed")
