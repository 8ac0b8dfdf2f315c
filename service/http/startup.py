"""The service's life cycle: start the worker pool, preload the demo mesh and warm up every
worker with one demo plan (ready only after), stop the pool at shutdown."""

from __future__ import annotations

import asyncio
import gc
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

import numpy as np
from fastapi import FastAPI

from planner import torus1225
from service import jobs
from service.models import DEMO_PLAN, PlanRequest
from service.runtime.workers import WorkerPool
from service.settings import Settings
from service.store.cache import MeshCache, StoredMesh, stored

logger = logging.getLogger(__name__)


async def _preload_demo(cache: MeshCache) -> StoredMesh:
    """Clean the built-in torus (here, not in a worker: the pool may run test jobs only) and
    pin it in the cache as ``demo``."""
    demo = torus1225()
    payload = await asyncio.get_running_loop().run_in_executor(
        None,
        jobs.parse_arrays,
        {
            "vertices": np.asarray(demo.vertices),
            "faces": np.asarray(demo.faces),
            "units": "m",
            "max_faces": len(demo.faces),  # built in: not subject to the upload limit
        },
    )
    demo_mesh = stored(payload, "demo")
    cache.pin(demo_mesh)
    return demo_mesh


async def _warm_up(pool: WorkerPool, cfg: Settings, demo: StoredMesh) -> None:
    """One demo plan per worker (imports, trimesh caches, the BVH), at once so that each
    worker takes one."""
    request = PlanRequest.model_validate(DEMO_PLAN)
    job = jobs.plan_job(request, "demo", demo.payload, threads=1)
    await asyncio.gather(
        *(pool.run("plan", job, max(cfg.deadline_s, 60.0)) for _ in range(cfg.pool_size))
    )


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Start ``app.state.pool`` (and with ``preload_demo``, the demo mesh and the warm-up);
    ``app.state.ready`` is True from then until shutdown."""
    cfg: Settings = app.state.settings
    pool: WorkerPool = app.state.pool
    await pool.start()
    await asyncio.to_thread(app.state.hands.open)  # what crashed uploads left, removed
    if cfg.preload_demo:
        demo = await _preload_demo(app.state.cache)
        await _warm_up(pool, cfg, demo)
    # Every object the start made (the imports, the app and its schemas, the demo mesh) leaves
    # the cycle collector's reach: a full collection walked them all, 50-85 ms during which the
    # event loop answered nothing (a health check waited that long; docs/reliability.md).
    gc.collect()
    gc.freeze()
    app.state.ready = True
    logger.info("grasp-planner ready: %d planning workers", cfg.pool_size)
    try:
        yield
    finally:
        gc.unfreeze()  # an app made and stopped in a process that goes on (tests) leaks nothing
        app.state.ready = False
        await pool.close()
        app.state.hands.close()  # the temporary directory without a store
