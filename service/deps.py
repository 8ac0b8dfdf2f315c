"""The service's shared state as typed FastAPI dependencies.

Everything lives on ``app.state`` (set by :func:`service.app.create_app`), so each app, a test
client's included, has its own: settings, mesh cache, metrics, the worker pool; and two small
services over them, :class:`Runner` (a job in the pool, within the request deadline) and
:class:`Meshes` (a request's mesh: by id, inline arrays or inline file bytes).
"""

from __future__ import annotations

import base64
import binascii
from typing import Annotated, Any

import numpy as np
from fastapi import Depends, Request

from service import jobs
from service.cache import MeshCache, StoredMesh, stored
from service.metrics import Metrics
from service.models import MeshArrays, MeshById, MeshData
from service.problems import ProblemError, invalid_input, unknown_mesh
from service.settings import Settings
from service.workers import JobFailed, QueueFull, WorkerPool


def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


def get_cache(request: Request) -> MeshCache:
    cache: MeshCache = request.app.state.cache
    return cache


def get_metrics(request: Request) -> Metrics:
    metrics: Metrics = request.app.state.metrics
    return metrics


def get_pool(request: Request) -> WorkerPool:
    pool: WorkerPool = request.app.state.pool
    return pool


SettingsDep = Annotated[Settings, Depends(get_settings)]
CacheDep = Annotated[MeshCache, Depends(get_cache)]
MetricsDep = Annotated[Metrics, Depends(get_metrics)]
PoolDep = Annotated[WorkerPool, Depends(get_pool)]


class Runner:
    """Runs a job of :data:`service.jobs.JOBS` in the pool within the request deadline; the
    pool's errors and a failed job's rebuilt planner error propagate to the problem handlers
    (:data:`service.problems.EXCEPTION_PROBLEMS`). While draining, requests already received
    still run: uvicorn has stopped accepting connections and /readyz says 503."""

    def __init__(self, pool: WorkerPool, metrics: Metrics, deadline_s: float) -> None:
        self.pool = pool
        self.metrics = metrics
        self.deadline_s = deadline_s

    async def __call__(self, name: str, payload: Any) -> Any:
        try:
            return await self.pool.run(name, payload, self.deadline_s)
        except QueueFull:
            self.metrics.shed()
            raise
        except JobFailed as exc:
            raise jobs.rebuild(exc) from None


def get_runner(pool: PoolDep, metrics: MetricsDep, settings: SettingsDep) -> Runner:
    return Runner(pool, metrics, settings.deadline_s)


RunnerDep = Annotated[Runner, Depends(get_runner)]


class Meshes:
    """A request's mesh, stored in the cache: by id, or cleaned in a worker from inline arrays
    or file bytes (and then cached under its content id)."""

    def __init__(self, cache: MeshCache, metrics: Metrics, run: Runner, settings: Settings) -> None:
        self.cache = cache
        self.metrics = metrics
        self.run = run
        self.max_faces = settings.max_mesh_faces

    async def store(self, payload: dict[str, Any]) -> StoredMesh:
        mesh = stored(payload)
        if not self.cache.put(mesh):
            raise ProblemError(
                413,
                "Mesh too large",
                f"the cleaned mesh takes {mesh.nbytes} bytes, more than the cache's "
                f"{self.cache.max_bytes} (GRASP_CACHE_BYTES)",
                field="mesh",
                kind="mesh-limit",
            )
        self.metrics.cache(self.cache)
        return self.cache.get(mesh.id) or mesh

    async def parse_bytes(
        self, data: bytes, fmt: str, units: str, field: str = "mesh"
    ) -> StoredMesh:
        """Clean a mesh file's bytes of format ``fmt`` (errors name ``field``) and store it."""
        job = {
            "data": data,
            "format": fmt,
            "units": units,
            "max_faces": self.max_faces,
            "field": field,
        }
        return await self.store(await self.run("parse_file", job))

    async def resolve(self, ref: MeshById | MeshArrays | MeshData) -> StoredMesh:
        """The stored mesh a request's ``mesh`` names (404 for an unknown id)."""
        if isinstance(ref, MeshById):
            mesh = self.cache.get(ref.id)
            if mesh is None:
                raise unknown_mesh(ref.id, "mesh.id", " (upload it first)")
            return mesh
        if isinstance(ref, MeshArrays):
            if len(ref.faces) > self.max_faces:
                raise ProblemError(
                    413,
                    "Mesh too large",
                    f"{len(ref.faces)} faces; the limit is {self.max_faces} (GRASP_MAX_MESH_FACES)",
                    field="mesh.faces",
                    kind="mesh-limit",
                )
            job = {
                "vertices": np.asarray(ref.vertices, dtype=np.float64),
                "faces": np.asarray(ref.faces, dtype=np.int64),
                "units": ref.units,
                "max_faces": self.max_faces,
            }
            return await self.store(await self.run("parse_arrays", job))
        try:
            data = base64.b64decode(ref.data, validate=True)
        except (binascii.Error, ValueError) as exc:
            raise invalid_input("mesh.data", f"expected base64; {exc}") from None
        return await self.parse_bytes(data, ref.format, ref.units)


def get_meshes(
    cache: CacheDep, metrics: MetricsDep, run: RunnerDep, settings: SettingsDep
) -> Meshes:
    return Meshes(cache, metrics, run, settings)


MeshesDep = Annotated[Meshes, Depends(get_meshes)]
