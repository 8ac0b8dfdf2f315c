"""Prometheus metrics of one app instance (its own registry, so test apps do not collide)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    generate_latest,
)

from service.store.durable import StoreError

if TYPE_CHECKING:
    from service.runtime.workers import WorkerPool
    from service.store.cache import MeshCache
    from service.store.durable import MeshStore

#: the methods the request counter names; any other is counted as ``other`` (a label per method
#: a client invents would grow /metrics without bound)
METHODS = frozenset({"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"})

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
        self.workers = Gauge("grasp_pool_workers", "Planning worker processes", registry=r)
        self.started = Gauge(
            "grasp_pool_jobs_started", "Jobs sent to a planning worker", registry=r
        )
        self.replaced = Gauge(
            "grasp_pool_workers_replaced", "Workers replaced (deadline or death)", registry=r
        )
        self.cache_bytes = Gauge("grasp_mesh_cache_bytes", "Bytes in the mesh cache", registry=r)
        self.cache_items = Gauge("grasp_mesh_cache_items", "Meshes in the cache", registry=r)
        self.store_bytes = Gauge(
            "grasp_store_bytes", "Bytes of mesh files in the durable store", registry=r
        )
        self.store_meshes = Gauge("grasp_store_meshes", "Meshes in the durable store", registry=r)
        self.store_max_bytes = Gauge(
            "grasp_store_max_bytes", "Bound of the durable store (GRASP_STORE_BYTES)", registry=r
        )
        self.store_evictions = Counter(
            "grasp_store_evictions",
            "Meshes evicted from the store, least recently used first (this process)",
            registry=r,
        )
        self.store_quarantined = Counter(
            "grasp_store_quarantined",
            "Damaged store files quarantined (this process)",
            registry=r,
        )
        self.store_write_errors = Counter(
            "grasp_store_write_errors",
            "Uploads the store could not write: disk full or unavailable (this process)",
            registry=r,
        )
        self._store_seen = (0, 0, 0)

    def request(self, method: str, route: str, status: int, seconds: float) -> None:
        """Count a request. ``route`` is a route's path template or ``unmatched`` (never the
        request's path), ``method`` is filed as ``other`` unless it is one of
        :data:`METHODS`: every label takes a bounded set of values."""
        method = method if method in METHODS else "other"
        self.requests.labels(method, route, str(status)).inc()
        self.latency.labels(route).observe(seconds)

    def stages(self, timings_ms: Mapping[str, float]) -> None:
        for stage, ms in timings_ms.items():
            self.stage.labels(stage).observe(float(ms) / 1e3)

    def shed(self) -> None:
        self.shed_total.inc()

    def pool(self, pool: WorkerPool) -> None:
        self.busy.set(pool.busy)
        self.waiting.set(pool.waiting)
        self.replaced.set(pool.replaced)
        self.started.set(pool.started)
        self.workers.set(pool.size)

    def cache(self, cache: MeshCache) -> None:
        self.cache_bytes.set(cache.nbytes)
        self.cache_items.set(len(cache))

    def store(self, store: MeshStore, usage: Callable[[], tuple[int, int]] | None = None) -> None:
        """Gauges from the store's directory (every process sees the same; read by ``usage``,
        default ``store.usage``), counters of this process's evictions, quarantines and failed
        writes."""
        try:
            count, nbytes = (usage or store.usage)()
            self.store_meshes.set(count)
            self.store_bytes.set(nbytes)
        except (OSError, StoreError):
            pass  # the store is unavailable: requests say so, the gauges keep their last value
        self.store_max_bytes.set(store.max_bytes)
        now = (store.evictions, store.quarantined, store.write_errors)
        for counter, new, old in zip(
            (self.store_evictions, self.store_quarantined, self.store_write_errors),
            now,
            self._store_seen,
            strict=True,
        ):
            if new > old:
                counter.inc(new - old)
        self._store_seen = now

    def render(self) -> tuple[bytes, str]:
        return generate_latest(self.registry), CONTENT_TYPE_LATEST
