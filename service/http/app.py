"""The REST service: FastAPI app factory, routes, errors as RFC 9457 problem+json.

This module only builds the app. The HTTP layer holds no numerics: routes
(:mod:`service.http.routers`) validate requests (:mod:`service.models`), get the shared state as
typed dependencies (:mod:`service.http.deps`: settings, mesh cache, metrics, the worker pool of
:mod:`service.runtime.workers` running :mod:`service.jobs`) and convert the answers back; every
error becomes problem+json through one table (:mod:`service.problems`, answered by
:mod:`service.http.handlers`); body limits, shedding and request metrics are middleware
(:mod:`service.http.middleware`); start-up and shutdown are :mod:`service.http.startup`.

Run it with ``grasp-planner serve`` (or ``uvicorn --factory service.http.app:create_app``).
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles

from service.http import access, handlers, middleware, openapi, startup, viewer
from service.http.disconnect import CancelOnDisconnect
from service.http.guard import BrowserGuard, allowed_hosts
from service.http.metrics import Metrics
from service.http.routers import docs, forces, grasps, hands, health, meshes, planning
from service.models import DEMO_PLAN, Problem
from service.problems import TYPE_BASE, markdown_table
from service.runtime.workers import WorkerPool
from service.settings import Settings
from service.store.cache import MeshCache
from service.store.durable import Meshes, open_store
from service.store.hands import Hands

#: Swagger UI (npm swagger-ui-dist, vendored by ``vendor.sh`` there): the /docs page's assets
SWAGGER_DIR = Path(__file__).resolve().parent.parent / "static" / "swagger"

DESCRIPTION = f"""POST a mesh and n-1 fingertip contacts, get ranked, collision-checked \
locations for the n-th finger, each with a certificate that anyone can re-check.

* Units are metres in the object frame; normals point outward.
* The built-in demo mesh (a torus, 1225 vertices) has id `demo`; every example runs against it \
as is: open an operation, **Try it out**, **Execute**.
* Meshes come by id (`POST /v1/meshes` first), inline as `vertices`/`faces`, or inline as a \
base64 file (`data`, `format`); see the examples of `POST /v1/plan`.

### Errors

Every error is `application/problem+json` (RFC 9457): `type`, `title`, `status`, `detail`, and \
`field`, which names the offending input (`contacts[1]`, `friction`, `mesh.data`, `format`). \
Each `type` is `{TYPE_BASE}` followed by one of these names:

{markdown_table(full_uris=False)}
"""

TAGS = [
    {
        "name": "planning",
        "description": "The n-th finger; is a grasp force closure; which forces hold a load",
    },
    {"name": "meshes", "description": "Upload meshes once, refer to them by id"},
    {"name": "hands", "description": "Upload a hand model (URDF, MJCF), pose it, plan with it"},
    {"name": "health", "description": "Liveness, readiness and Prometheus metrics"},
]


def create_app(settings: Settings | None = None, *, job_table: str | None = None) -> FastAPI:
    """The service as an ASGI app (a factory: settings from ``GRASP_*`` environment variables
    unless given). ``job_table`` (``"module:attr"``) is what the worker pool runs (default:
    the settings' ``job_table``, ``GRASP_JOB_TABLE``); tests give one with test-only jobs."""
    cfg = settings or Settings()
    if job_table is not None:
        cfg = cfg.model_copy(update={"job_table": job_table})
    metrics = Metrics()
    cache = MeshCache(cfg.cache_bytes)
    mesh_store = open_store(cfg.store_dir, cfg.store_bytes)  # durable meshes (GRASP_STORE_DIR)
    pool = WorkerPool(
        cfg.pool_size,
        cfg.queue_size,
        cfg.worker_memory_bytes,
        cfg.job_table,
        ("service.jobs", "service.runtime.warmup"),  # warmup compiles the planner's kernels, once
    )
    app = FastAPI(
        title="grasp-planner",
        version="0.1.0",
        summary="Force-closure planning of the n-th finger of a grasp.",
        description=DESCRIPTION,
        openapi_tags=TAGS,
        docs_url=None,
        redoc_url=None,
        lifespan=startup.lifespan,
    )
    app.state.ready = False
    app.state.draining = False
    app.state.settings = cfg
    app.state.cache = cache
    app.state.store = mesh_store
    app.state.meshes = Meshes(cache, mesh_store)
    # hands beside the meshes in the store, else in a temporary directory of this process;
    # their files bounded like the meshes' (GRASP_STORE_BYTES, a bound of their own)
    hands_dir = None if mesh_store is None else mesh_store.root / "hands"
    app.state.hands = Hands(hands_dir, cfg.store_bytes)
    app.state.pool = pool
    # work requests under way: at most what the workers and their queue hold (Intake)
    admission = app.state.admission = middleware.Admission(cfg.pool_size + cfg.queue_size)
    app.state.metrics = metrics
    app.mount("/static/swagger", StaticFiles(directory=SWAGGER_DIR), name="swagger")
    app.add_middleware(
        middleware.Intake,
        max_bytes=cfg.max_body_bytes,
        max_json_bytes=cfg.max_json_bytes,
        overloaded=lambda: pool.saturated,
        on_shed=metrics.shed,
        admission=admission,
        body_timeout_s=cfg.body_timeout_s,
    )
    access.install(app, cfg, metrics)  # who may call: wraps Intake, inside the request counter
    # outside CORS and access: the Host check (DNS rebinding) and other sites' writes
    app.add_middleware(
        BrowserGuard,
        hosts=allowed_hosts(cfg.allowed_hosts, cfg.host),
        cors_origins=cfg.cors_origins,
    )
    app.add_middleware(middleware.Count, metrics=metrics)
    # a client that hangs up before its answer starts cancels the request's work
    app.add_middleware(CancelOnDisconnect)
    # outermost: work that arrives while the pool is full is refused before anything else runs
    # (the httptools protocol refuses the same requests before any ASGI task: app.state.refusal)
    refusal = app.state.refusal = middleware.Refusal(
        overloaded=lambda: pool.saturated,
        admission=admission,
        metrics=metrics,
        cors_origins=cfg.cors_origins,
        cors_expose=access.CORS_EXPOSE,
    )
    app.add_middleware(middleware.Shed, refusal=refusal)
    handlers.install(app)
    for module in (docs, health, meshes, hands, planning, grasps, forces):
        app.include_router(module.router)
    app.openapi = functools.partial(_openapi, app)  # type: ignore[method-assign]
    viewer.install(app, DEMO_PLAN)
    return app


def _openapi(app: FastAPI) -> dict[str, Any]:
    """The generated document, with the Problem schema the error responses refer to."""
    if app.openapi_schema is None:
        from fastapi.openapi.utils import get_openapi

        doc = get_openapi(
            title=app.title,
            version=app.version,
            summary=app.summary,
            description=app.description,
            routes=app.routes,
            tags=app.openapi_tags,
        )
        writes = access.write_operations(app.routes)
        openapi.document(doc, app.routes, writes)  # problem+json 422s, the problems of access
        schemas = doc.setdefault("components", {}).setdefault("schemas", {})
        if "HTTPValidationError" not in json.dumps(doc["paths"]):
            schemas.pop("HTTPValidationError", None)
            schemas.pop("ValidationError", None)
        schemas["Problem"] = Problem.model_json_schema(ref_template="#/components/schemas/{model}")
        access.document(doc, app.state.settings, app.state.access_tokens, writes)
        app.openapi_schema = doc
    return app.openapi_schema
