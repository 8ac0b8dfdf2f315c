"""The service's shared state as typed FastAPI dependencies.

Everything lives on ``app.state`` (set by :func:`service.http.app.create_app`), so each app, a test
client's included, has its own: settings, mesh cache, metrics, the worker pool; and two small
services over them, :class:`Runner` (a job in the pool, within the request deadline) and
:class:`MeshResolver` (a request's mesh: by id, inline arrays or inline file bytes), over the
durable store's :class:`service.store.durable.Meshes` (memory and disk).

Every dependency here is an ``async def``: FastAPI runs a plain ``def`` dependency in a thread
of its pool, and a request of ``POST /v1/plan`` resolves ten of them, so under load each
request made ten round trips through that pool (a hand-off, a wake-up and the GIL back each
time) for work of a microsecond; on the event loop they cost nothing and never block it.
"""

from __future__ import annotations

import asyncio
import base64
import binascii
from typing import Annotated, Any

import numpy as np
from fastapi import Depends, Request

from service.http.metrics import Metrics
from service.models import MeshArrays, MeshById, MeshData
from service.problems import ProblemError, invalid_input, unknown_hand, unknown_mesh
from service.runtime.failures import rebuild
from service.runtime.workers import JobFailed, QueueFull, WorkerPool
from service.settings import Settings
from service.store.cache import MeshCache, StoredMesh, stored
from service.store.durable import Meshes, MeshMissing, MeshStore
from service.store.hands import DEMO_HAND_ID, HandMissing, Hands, StoredHand


async def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


async def get_cache(request: Request) -> MeshCache:
    cache: MeshCache = request.app.state.cache
    return cache


async def get_metrics(request: Request) -> Metrics:
    metrics: Metrics = request.app.state.metrics
    return metrics


async def get_pool(request: Request) -> WorkerPool:
    pool: WorkerPool = request.app.state.pool
    return pool


async def get_store(request: Request) -> MeshStore | None:
    store: MeshStore | None = request.app.state.store
    return store


async def get_mesh_index(request: Request) -> Meshes:
    meshes: Meshes = request.app.state.meshes
    return meshes


async def get_hands(request: Request) -> Hands:
    hands: Hands = request.app.state.hands
    return hands


SettingsDep = Annotated[Settings, Depends(get_settings)]
CacheDep = Annotated[MeshCache, Depends(get_cache)]
MetricsDep = Annotated[Metrics, Depends(get_metrics)]
PoolDep = Annotated[WorkerPool, Depends(get_pool)]
#: the durable mesh store (None: meshes in memory only) and memory + store together
StoreDep = Annotated[MeshStore | None, Depends(get_store)]
MeshIndexDep = Annotated[Meshes, Depends(get_mesh_index)]
HandsDep = Annotated[Hands, Depends(get_hands)]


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
            raise rebuild(exc) from None


async def get_runner(pool: PoolDep, metrics: MetricsDep, settings: SettingsDep) -> Runner:
    return Runner(pool, metrics, settings.deadline_s)


RunnerDep = Annotated[Runner, Depends(get_runner)]


class MeshResolver:
    """A request's mesh: by id (from memory, else from the durable store), or cleaned in a
    worker from inline arrays or file bytes (then kept under its content id; an upload on disk
    first). The store's own failures (full, unavailable, too large) are answered by the
    exception table of :mod:`service.problems`."""

    def __init__(
        self,
        cache: MeshCache,
        meshes: Meshes,
        store: MeshStore | None,
        metrics: Metrics,
        run: Runner,
        settings: Settings,
    ) -> None:
        self.cache = cache
        self.meshes = meshes
        self.durable_store = store
        self.metrics = metrics
        self.run = run
        self.max_faces = settings.max_mesh_faces
        #: how long a request waits for the store's disk (a hung one: 503 store-unavailable)
        self.store_deadline_s = settings.deadline_s

    async def store(self, payload: dict[str, Any], durable: bool = False) -> StoredMesh:
        """Keep a parsed mesh in memory; ``durable`` (an upload): on disk first, if a store is
        configured (service/store/durable.py)."""
        kept = await asyncio.to_thread(
            self.meshes.add, stored(payload), durable, self.store_deadline_s
        )
        self.metrics.cache(self.cache)
        return kept

    async def lookup(self, key: str, field: str, hint: str = "") -> StoredMesh:
        """A mesh by id: from memory, else from the store (verified); 404 naming ``field``."""
        try:
            if self.durable_store is None:
                return self.meshes.get(key)
            return await asyncio.to_thread(self.meshes.get, key, self.store_deadline_s)
        except MeshMissing as exc:
            if exc.damaged is not None:
                raise ProblemError(
                    404, "Damaged mesh", str(exc.damaged), field=field, kind="mesh-damaged"
                ) from None
            raise unknown_mesh(key, field, hint) from None

    async def parse_bytes(
        self, data: bytes, fmt: str, units: str, field: str = "mesh", durable: bool = False
    ) -> StoredMesh:
        """Clean a mesh file's bytes of format ``fmt`` (errors name ``field``) and store it."""
        job = {
            "data": data,
            "format": fmt,
            "units": units,
            "max_faces": self.max_faces,
            "field": field,
        }
        return await self.store(await self.run("parse_file", job), durable)

    async def resolve(self, ref: MeshById | MeshArrays | MeshData) -> StoredMesh:
        """The stored mesh a request's ``mesh`` names (404 for an unknown id)."""
        if isinstance(ref, MeshById):
            return await self.lookup(ref.id, "mesh.id", " (upload it first)")
        if isinstance(ref, MeshArrays):
            if len(ref.faces) > self.max_faces:
                raise ProblemError(
                    413,
                    "Mesh too large",
                    f"{len(ref.faces)} faces; the limit is {self.max_faces} (GRASP_MAX_MESH_FACES)",
                    field="mesh.faces",
                    kind="mesh-limit",
                )
            job = await asyncio.to_thread(_arrays_job, ref, self.max_faces)  # off the loop
            return await self.store(await self.run("parse_arrays", job))
        try:
            data = await asyncio.to_thread(base64.b64decode, ref.data, validate=True)
        except (binascii.Error, ValueError) as exc:
            raise invalid_input("mesh.data", f"expected base64; {exc}") from None
        return await self.parse_bytes(data, ref.format, ref.units)


def _arrays_job(ref: MeshArrays, max_faces: int) -> dict[str, Any]:
    """The ``parse_arrays`` job of an inline mesh (its lists as arrays)."""
    return {
        "vertices": np.asarray(ref.vertices, dtype=np.float64),
        "faces": np.asarray(ref.faces, dtype=np.int64),
        "units": ref.units,
        "max_faces": max_faces,
    }


async def get_resolver(
    cache: CacheDep,
    meshes: MeshIndexDep,
    store: StoreDep,
    metrics: MetricsDep,
    run: RunnerDep,
    settings: SettingsDep,
) -> MeshResolver:
    return MeshResolver(cache, meshes, store, metrics, run, settings)


ResolverDep = Annotated[MeshResolver, Depends(get_resolver)]


class HandResolver:
    """A request's hand by id: the built-in demo hand (``demo-hand``, described by a worker once)
    or one of the hand store (service/store/hands.py); 404 ``unknown-hand`` naming the field."""

    def __init__(self, hands: Hands, run: Runner) -> None:
        self.hands = hands
        self.run = run

    async def lookup(self, key: str, field: str, hint: str = "") -> StoredHand:
        """The hand ``key`` with its description."""
        if key == DEMO_HAND_ID:
            if self.hands.demo is None:
                self.hands.demo = dict(await self.run("demo_hand", None))
            return StoredHand(DEMO_HAND_ID, None, self.hands.demo)
        try:
            return await asyncio.to_thread(self.hands.get, key)
        except HandMissing:
            raise unknown_hand(key, field, hint) from None

    async def ref(self, key: str, field: str, hint: str = "") -> dict[str, Any]:
        """What a worker job needs to find hand ``key`` (no description needed for the demo)."""
        if key == DEMO_HAND_ID:
            return {"id": DEMO_HAND_ID, "model": None}
        return (await self.lookup(key, field, hint)).ref()


async def get_hand_resolver(hands: HandsDep, run: RunnerDep) -> HandResolver:
    return HandResolver(hands, run)


HandResolverDep = Annotated[HandResolver, Depends(get_hand_resolver)]
