"""Liveness, readiness and Prometheus metrics."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse

from service.http.deps import CacheDep, MeshIndexDep, MetricsDep, PoolDep, SettingsDep, StoreDep
from service.models import Health

router = APIRouter(tags=["health"])


@router.get(
    "/healthz",
    response_model=Health,
    tags=["health"],
    summary="Liveness check",
    operation_id="healthz",
)
async def healthz() -> Health:
    """The process answers: 200 `{"status": "ok"}`."""
    return Health(status="ok")


@router.get(
    "/readyz",
    response_model=Health,
    tags=["health"],
    summary="Readiness check",
    operation_id="readyz",
    responses={
        200: {"content": {"application/json": {"example": {"status": "ready"}}}},
        503: {
            "model": Health,
            "description": "Starting or draining",
            "content": {"application/json": {"example": {"status": "starting"}}},
        },
    },
)
async def readyz(request: Request) -> Response:
    """200 once the planning workers have started (and, with the demo mesh preloaded, the
    default, each has run a warm-up demo plan); 503 `starting` before, 503 `draining` after
    SIGTERM (send traffic elsewhere)."""
    if request.app.state.draining:
        return JSONResponse({"status": "draining"}, status_code=503)
    if not request.app.state.ready:
        return JSONResponse({"status": "starting"}, status_code=503)
    return JSONResponse({"status": "ready"})


@router.get(
    "/metrics",
    tags=["health"],
    summary="Prometheus metrics",
    operation_id="metrics",
    response_class=Response,
    responses={
        200: {
            "description": "Prometheus text exposition format (`text/plain; version=...`)",
            "content": {
                "text/plain": {
                    "schema": {"type": "string"},
                    "example": (
                        "# HELP grasp_requests_total HTTP requests\n"
                        "# TYPE grasp_requests_total counter\n"
                        'grasp_requests_total{method="POST",route="/v1/plan",'
                        'status="200"} 1.0\n'
                    ),
                }
            },
        }
    },
)
async def prometheus(
    metrics: MetricsDep,
    pool: PoolDep,
    cache: CacheDep,
    store: StoreDep,
    meshes: MeshIndexDep,
    settings: SettingsDep,
) -> Response:
    """Requests by route and status, latencies, planner stage histograms, pool (busy,
    waiting, replaced workers) and mesh cache gauges (the store's gauges read within the
    request deadline: a hung store keeps their last values)."""
    metrics.pool(pool)
    metrics.cache(cache)
    if store is not None:
        deadline_s = settings.deadline_s
        await asyncio.to_thread(metrics.store, store, lambda: meshes.call(deadline_s, store.usage))
    body, content_type = metrics.render()
    return Response(body, media_type=content_type)
