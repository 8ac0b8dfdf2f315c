"""Prometheus metrics of one app instance (its own registry, so test apps do not collide)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    generate_latest,
)

if TYPE_CHECKING:
    from service.cache import MeshCache
    from service.workers import WorkerPool

_LATENCY = (0.005, 0.01, 0.025, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0)


class Metrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        r = self.registry
        self.requests = Counter(
            "grasp_requests", "HTTP requests", ["method", "route", "status"], registry=r
        )
        self.latency = Histogram(
            "grasp_request_seconds",
            "HTTP request latency",
            ["route"],
            buckets=_LATENCY,
            registry=r,
        )
        self.stage = Histogram(
            "grasp_plan_stage_seconds",
            "Planner stage wall time",
            ["stage"],
            buckets=_LATENCY,
            registry=r,
        )
        self.shed_total = Counter("grasp_shed", "Requests refused: queue full", registry=r)
        self.busy = Gauge("grasp_pool_busy", "Planning workers busy", registry=r)
        self.waiting = Gauge("grasp_pool_waiting", "Requests waiting for a worker", registry=r)
        self.replaced = Gauge(
            "grasp_pool_workers_replaced", "Workers replaced (deadline or death)", registry=r
        )
        self.cache_bytes = Gauge("grasp_mesh_cache_bytes", "Bytes in the mesh cache", registry=r)
        self.cache_items = Gauge("grasp_mesh_cache_items", "Meshes in the cache", registry=r)

    def request(self, method: str, route: str, status: int, seconds: float) -> None:
        self.requests.labels(method, route, str(status)).inc()
        self.latency.labels(route).observe(seconds)

    def stages(self, timings_ms: Mapping[str, float]) -> None:
        for stage, ms in timings_ms.items():
            if stage != "epsilon_hulls":
                self.stage.labels(stage).observe(float(ms) / 1e3)

    def shed(self) -> None:
        self.shed_total.inc()

    def pool(self, pool: WorkerPool) -> None:
        self.busy.set(pool.busy)
        self.waiting.set(pool.waiting)
        self.replaced.set(pool.replaced)

    def cache(self, cache: MeshCache) -> None:
        self.cache_bytes.set(cache.nbytes)
        self.cache_items.set(len(cache))

    def render(self) -> tuple[bytes, str]:
        return generate_latest(self.registry), CONTENT_TYPE_LATEST
