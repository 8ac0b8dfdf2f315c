"""The REST service: FastAPI app factory, routes, errors as RFC 9457 problem+json.

The HTTP layer holds no numerics: it validates requests (:mod:`service.models`), resolves meshes
from the cache (:mod:`service.cache`), runs planner calls in the worker pool
(:mod:`service.workers`, :mod:`service.jobs`) and converts the answers back.

Run it with ``grasp-planner serve`` (or ``uvicorn --factory service.app:create_app``).
"""

from __future__ import annotations

import asyncio
import base64
import binascii
import logging
import time
from collections.abc import AsyncIterator, Mapping
from contextlib import asynccontextmanager
from pathlib import PurePath
from typing import Any

import numpy as np
import swagger_ui_bundle
from fastapi import FastAPI, HTTPException, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from planner.objects import torus1225
from service import jobs
from service.cache import MeshCache, StoredMesh, stored
from service.metrics import Metrics
from service.models import (
    DEMO_PLAN,
    ForceClosureRequest,
    ForceClosureResponse,
    Health,
    MeshArrays,
    MeshById,
    MeshData,
    MeshOut,
    PlanRequest,
    PlanResponse,
    Problem,
)
from service.settings import Settings
from service.workers import (
    DeadlineExceeded,
    JobFailed,
    PoolClosed,
    QueueFull,
    WorkerDied,
    WorkerPool,
)

logger = logging.getLogger(__name__)

PROBLEM = "application/problem+json"
_TYPES = "https://grasp-planner.dev/problems/"

#: raw upload content types
RAW_TYPES = {
    "model/stl": "stl",
    "application/sla": "stl",
    "application/vnd.ms-pki.stl": "stl",
    "model/obj": "obj",
    "text/plain": None,
    "application/ply": "ply",
    "model/ply": "ply",
    "model/gltf-binary": "glb",
    "application/off": "off",
    "application/octet-stream": None,
}
FORMATS = ("stl", "obj", "ply", "off", "glb")


class ProblemError(HTTPException):
    """An error answered as problem+json."""

    def __init__(
        self,
        status: int,
        title: str,
        detail: str,
        field: str | None = None,
        kind: str | None = None,
        errors: list[dict[str, Any]] | None = None,
        headers: dict[str, str] | None = None,
    ) -> None:
        super().__init__(status_code=status, detail=detail, headers=headers)
        self.title = title
        self.field = field
        self.kind = kind or title.lower().replace(" ", "-")
        self.errors = errors


def problem(
    status: int,
    title: str,
    detail: str,
    field: str | None = None,
    kind: str | None = None,
    errors: list[dict[str, Any]] | None = None,
    headers: Mapping[str, str] | None = None,
) -> JSONResponse:
    body: dict[str, Any] = {
        "type": _TYPES + (kind or title.lower().replace(" ", "-")),
        "title": title,
        "status": status,
        "detail": detail,
        "field": field,
    }
    if errors is not None:
        body["errors"] = errors
    return JSONResponse(body, status_code=status, media_type=PROBLEM, headers=headers)


def _problem_response(text: str) -> dict[str, Any]:
    return {
        "description": text,
        "content": {PROBLEM: {"schema": {"$ref": "#/components/schemas/Problem"}}},
    }


_RESPONSES: dict[int | str, dict[str, Any]] = {
    code: _problem_response(text)
    for code, text in {
        400: "Unreadable body (not decodable, malformed multipart)",
        404: "Unknown mesh id",
        413: "Body or mesh over the configured limits",
        422: "Invalid values (the problem's `field` names the offending one)",
        503: "Too many requests waiting, or a worker died (retry)",
        504: "Past the request deadline",
    }.items()
}


class Intake:
    """Refuse bodies over ``max_bytes``, counted on the bytes actually received (a lying or
    absent Content-Length, chunked transfer) as well as on the declared length. Also sheds
    work requests with 503 before reading their bodies when the planning pool is saturated
    (``overloaded()``), so overload is answered in constant time."""

    def __init__(
        self, app: ASGIApp, max_bytes: int, overloaded: Any = None, on_shed: Any = None
    ) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.overloaded = overloaded
        self.on_shed = on_shed

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        if (
            self.overloaded is not None
            and scope.get("method") == "POST"
            and str(scope.get("path", "")).startswith("/v1/")
            and self.overloaded()
        ):
            if self.on_shed is not None:
                self.on_shed()
            response = problem(
                503,
                "Overloaded",
                "every planning worker is busy and the queue is full; retry later",
                kind="overloaded",
                headers={"Retry-After": "1"},
            )
            await response(scope, receive, send)
            return
        declared = dict(scope.get("headers") or []).get(b"content-length")
        if declared is not None:
            try:
                size = int(declared)
            except ValueError:
                size = -1
            if size > self.max_bytes:
                await _send_problem(send, 413, self._detail(f"declares {size} bytes"))
                return
        received = 0
        limit = self.max_bytes

        async def counted() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise ProblemError(
                        413,
                        "Payload too large",
                        self._detail(f"sent more than {limit} bytes"),
                        field="body",
                    )
            return message

        await self.app(scope, counted, send)

    def _detail(self, what: str) -> str:
        return (
            f"the request body {what}; the limit is {self.max_bytes} bytes (GRASP_MAX_BODY_BYTES)"
        )


async def _send_problem(send: Send, status: int, detail: str) -> None:
    response = problem(status, "Payload too large", detail, field="body")
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [(k.encode(), v.encode()) for k, v in response.headers.items()],
        }
    )
    await send({"type": "http.response.body", "body": response.body})


def _field_of(loc: tuple[Any, ...]) -> str:
    if len(loc) == 2 and loc[0] == "body" and isinstance(loc[1], int):
        return "body"  # a JSON decode error: loc[1] is the character offset
    parts = [str(p) for p in loc if p not in ("body", "query", "path")]
    out = ""
    for p in parts:
        if p.isdigit():
            out += f"[{p}]"
        elif p in ("by-id", "arrays", "file-data", "plane", "box"):
            continue
        elif "[" in p or "-" in p:  # union member tags like "function-after[...]"
            continue
        else:
            out += ("." if out else "") + p
    return out or "body"


def create_app(settings: Settings | None = None) -> FastAPI:
    """The service as an ASGI app (a factory: settings from ``GRASP_*`` environment variables
    unless given)."""
    cfg = settings or Settings()
    metrics = Metrics()
    cache = MeshCache(cfg.cache_bytes)
    pool = WorkerPool(cfg.pool_size, cfg.queue_size, cfg.worker_memory_bytes)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        await pool.start()
        if cfg.preload_demo:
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
            # warm up: one demo plan per worker (imports, trimesh caches, the BVH), at once so
            # that each worker takes one; ready only after
            request = PlanRequest.model_validate(DEMO_PLAN).model_dump(exclude={"mesh"})
            job = {"mesh_id": "demo", "mesh": demo_mesh.payload, "request": request}
            await asyncio.gather(
                *(pool.run("plan", job, max(cfg.deadline_s, 60.0)) for _ in range(cfg.pool_size))
            )
        app.state.ready = True
        logger.info("grasp-planner ready: %d planning workers", cfg.pool_size)
        try:
            yield
        finally:
            app.state.ready = False
            await pool.close()

    app = FastAPI(
        title="grasp-planner",
        version="0.1.0",
        summary="Force-closure planning of the n-th finger of a grasp.",
        description=(
            "POST a mesh and n-1 fingertip contacts, get ranked, collision-checked locations "
            "for the n-th finger with certificates. Units are metres in the object frame; "
            "normals point outward. The built-in demo mesh has id `demo` (the examples use it)."
        ),
        docs_url=None,
        redoc_url=None,
        lifespan=lifespan,
    )
    app.state.ready = False
    app.state.draining = False
    app.state.settings = cfg
    app.state.cache = cache
    app.state.pool = pool
    app.state.metrics = metrics

    app.mount(
        "/static/swagger", StaticFiles(directory=swagger_ui_bundle.swagger_ui_path), name="swagger"
    )
    app.add_middleware(
        Intake,
        max_bytes=cfg.max_body_bytes,
        overloaded=lambda: pool.saturated,
        on_shed=metrics.shed,
    )

    @app.middleware("http")
    async def count(request: Request, call_next: Any) -> Response:
        start = time.perf_counter()
        status = 500
        try:
            response = await call_next(request)
            status = response.status_code
            return response
        finally:
            route = request.scope.get("route")
            path = getattr(route, "path", None) or "unmatched"
            metrics.request(request.method, path, status, time.perf_counter() - start)

    # -- errors -------------------------------------------------------------------------------

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = []
        for e in exc.errors():
            errors.append(
                {
                    "field": _field_of(tuple(e.get("loc", ()))),
                    "message": str(e.get("msg", "")),
                    "type": str(e.get("type", "")),
                }
            )
        first = errors[0] if errors else {"field": "body", "message": "invalid request"}
        return problem(
            422,
            "Invalid request",
            f"{first['field']}: {first['message']}",
            field=first["field"],
            kind="validation",
            errors=errors,
        )

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        if isinstance(exc, ProblemError):
            return problem(
                exc.status_code,
                exc.title,
                str(exc.detail),
                exc.field,
                exc.kind,
                exc.errors,
                headers=exc.headers,
            )
        titles = {404: "Not found", 405: "Method not allowed", 400: "Bad request"}
        return problem(
            exc.status_code,
            titles.get(exc.status_code, "Error"),
            str(exc.detail),
            headers=getattr(exc, "headers", None),
        )

    @app.exception_handler(Exception)
    async def crashed(request: Request, exc: Exception) -> JSONResponse:
        logger.exception("unhandled error on %s", request.url.path)
        return problem(500, "Internal error", f"{type(exc).__name__}: the service failed")

    async def run(name: str, payload: Any) -> Any:
        # While draining, requests already received still run: uvicorn has stopped accepting
        # connections and /readyz says 503, so no new work arrives.
        try:
            return await pool.run(name, payload, cfg.deadline_s)
        except QueueFull as exc:
            metrics.shed()
            raise ProblemError(
                503, "Overloaded", str(exc), kind="overloaded", headers={"Retry-After": "1"}
            ) from None
        except DeadlineExceeded as exc:
            raise ProblemError(504, "Deadline exceeded", str(exc), kind="deadline") from None
        except WorkerDied as exc:
            raise ProblemError(
                503,
                "Worker died",
                f"{exc}; it was replaced, retry",
                kind="worker-died",
                headers={"Retry-After": "1"},
            ) from None
        except PoolClosed as exc:
            raise ProblemError(503, "Not ready", str(exc), kind="not-ready") from None
        except JobFailed as exc:
            if exc.kind in ("input", "degenerate"):
                raise ProblemError(
                    422,
                    "Invalid input",
                    f"{exc.field}: {exc.message}",
                    field=exc.field,
                    kind="invalid-input",
                ) from None
            if exc.kind in ("limit", "memory"):
                raise ProblemError(
                    413, "Mesh too large", exc.message, field=exc.field or "mesh", kind="mesh-limit"
                ) from None
            raise ProblemError(500, "Internal error", exc.message, kind="internal") from None

    async def store(payload: dict[str, Any]) -> StoredMesh:
        mesh = stored(payload)
        if not cache.put(mesh):
            raise ProblemError(
                413,
                "Mesh too large",
                f"the cleaned mesh takes {mesh.nbytes} bytes, more than the cache's "
                f"{cache.max_bytes} (GRASP_CACHE_BYTES)",
                field="mesh",
                kind="mesh-limit",
            )
        metrics.cache(cache)
        return cache.get(mesh.id) or mesh

    async def parse_bytes(data: bytes, fmt: str, units: str, field: str = "mesh") -> StoredMesh:
        payload = await run(
            "parse_file",
            {
                "data": data,
                "format": fmt,
                "units": units,
                "max_faces": cfg.max_mesh_faces,
                "field": field,
            },
        )
        return await store(payload)

    async def resolve(ref: MeshById | MeshArrays | MeshData) -> StoredMesh:
        if isinstance(ref, MeshById):
            mesh = cache.get(ref.id)
            if mesh is None:
                raise ProblemError(
                    404,
                    "Unknown mesh",
                    f"no mesh with id {ref.id!r} (upload it first)",
                    field="mesh.id",
                    kind="unknown-mesh",
                )
            return mesh
        if isinstance(ref, MeshArrays):
            if len(ref.faces) > cfg.max_mesh_faces:
                raise ProblemError(
                    413,
                    "Mesh too large",
                    f"{len(ref.faces)} faces; the limit is {cfg.max_mesh_faces} "
                    "(GRASP_MAX_MESH_FACES)",
                    field="mesh.faces",
                    kind="mesh-limit",
                )
            payload = await run(
                "parse_arrays",
                {
                    "vertices": np.asarray(ref.vertices, dtype=np.float64),
                    "faces": np.asarray(ref.faces, dtype=np.int64),
                    "units": ref.units,
                    "max_faces": cfg.max_mesh_faces,
                },
            )
            return await store(payload)
        try:
            data = base64.b64decode(ref.data, validate=True)
        except (binascii.Error, ValueError) as exc:
            raise ProblemError(
                422,
                "Invalid input",
                f"mesh.data: expected base64; {exc}",
                field="mesh.data",
                kind="invalid-input",
            ) from None
        return await parse_bytes(data, ref.format, ref.units)

    # -- routes -------------------------------------------------------------------------------

    @app.get("/docs", include_in_schema=False)
    async def docs() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=app.openapi_url or "/openapi.json",
            title="grasp-planner API",
            swagger_js_url="/static/swagger/swagger-ui-bundle.js",
            swagger_css_url="/static/swagger/swagger-ui.css",
            swagger_favicon_url="/static/swagger/favicon-32x32.png",
        )

    @app.get("/healthz", response_model=Health, tags=["health"])
    async def healthz() -> Health:
        """Liveness: the process answers."""
        return Health(status="ok")

    @app.get(
        "/readyz",
        response_model=Health,
        tags=["health"],
        responses={503: {"model": Health, "description": "Starting or draining"}},
    )
    async def readyz() -> Response:
        """Readiness: workers started and demo mesh loaded; 503 while draining."""
        if app.state.draining:
            return JSONResponse({"status": "draining"}, status_code=503)
        if not app.state.ready:
            return JSONResponse({"status": "starting"}, status_code=503)
        return JSONResponse({"status": "ready"})

    @app.get("/metrics", tags=["health"], response_class=Response)
    async def prometheus() -> Response:
        """Prometheus metrics: requests, latencies, planner stages, pool and cache."""
        metrics.pool(pool)
        metrics.cache(cache)
        body, content_type = metrics.render()
        return Response(body, media_type=content_type)

    @app.post(
        "/v1/meshes",
        status_code=201,
        response_model=MeshOut,
        tags=["meshes"],
        responses={k: v for k, v in _RESPONSES.items() if k != 404},
        openapi_extra={
            "parameters": [
                {
                    "name": "format",
                    "in": "query",
                    "required": False,
                    "schema": {"type": "string", "enum": list(FORMATS)},
                },
                {
                    "name": "units",
                    "in": "query",
                    "required": False,
                    "schema": {"type": "string", "enum": ["m", "cm", "mm"], "default": "m"},
                },
            ],
            "requestBody": {
                "required": True,
                "content": {
                    "multipart/form-data": {
                        "schema": {
                            "type": "object",
                            "required": ["file"],
                            "properties": {
                                "file": {"type": "string", "format": "binary"},
                                "format": {"type": "string", "enum": list(FORMATS)},
                                "units": {"type": "string", "enum": ["m", "cm", "mm"]},
                            },
                        }
                    },
                    **{
                        t: {"schema": {"type": "string", "format": "binary"}}
                        for t in (
                            "model/stl",
                            "model/obj",
                            "application/ply",
                            "application/octet-stream",
                        )
                    },
                },
            },
        },
    )
    async def upload(request: Request) -> MeshOut:
        """Upload a mesh: multipart (field `file`; format from the file name or a `format`
        field) or a raw body (`Content-Type` model/stl, model/obj, application/ply, or
        `?format=`). The id is a content hash: the same mesh uploaded twice has one id."""
        content_type = request.headers.get("content-type", "").split(";")[0].strip().lower()
        fmt = request.query_params.get("format")
        units = request.query_params.get("units", "m")
        field = "body"
        if content_type == "multipart/form-data":
            form = await request.form(max_files=1, max_fields=8)
            try:
                upload_file = form.get("file")
                if upload_file is None or isinstance(upload_file, str):
                    raise ProblemError(
                        422,
                        "Invalid input",
                        "file: expected a file field named 'file'",
                        field="file",
                        kind="invalid-input",
                    )
                data = await upload_file.read()
                raw_fmt = form.get("format")
                fmt = raw_fmt if isinstance(raw_fmt, str) else fmt
                raw_units = form.get("units")
                units = raw_units if isinstance(raw_units, str) else units
                if fmt is None and upload_file.filename:
                    fmt = PurePath(upload_file.filename).suffix.lstrip(".").lower() or None
            finally:
                await form.close()
            field = "file"
        else:
            data = await request.body()
            if fmt is None:
                fmt = RAW_TYPES.get(content_type)
        if fmt is None:
            raise ProblemError(
                422,
                "Invalid input",
                f"format: cannot tell the mesh format from content type {content_type!r}; give "
                f"?format= one of {list(FORMATS)}",
                field="format",
                kind="invalid-input",
            )
        fmt = fmt.lower().lstrip(".")
        if fmt not in FORMATS:
            raise ProblemError(
                422,
                "Invalid input",
                f"format: expected one of {list(FORMATS)}; got {fmt!r}",
                field="format",
                kind="invalid-input",
            )
        if units not in ("m", "cm", "mm"):
            raise ProblemError(
                422,
                "Invalid input",
                f"units: expected m, cm or mm; got {units!r}",
                field="units",
                kind="invalid-input",
            )
        if not data:
            raise ProblemError(
                422,
                "Invalid input",
                f"{field}: expected mesh bytes; got an empty body",
                field=field,
                kind="invalid-input",
            )
        mesh = await parse_bytes(data, fmt, units, "file" if field == "file" else "mesh")
        return MeshOut(**mesh.summary())

    @app.get(
        "/v1/meshes/{mesh_id}",
        response_model=MeshOut,
        tags=["meshes"],
        responses={404: _RESPONSES[404], 422: _RESPONSES[422]},
    )
    async def get_mesh(mesh_id: str) -> MeshOut:
        """A stored mesh's summary."""
        mesh = cache.get(mesh_id)
        if mesh is None:
            raise ProblemError(
                404,
                "Unknown mesh",
                f"no mesh with id {mesh_id!r}",
                field="mesh_id",
                kind="unknown-mesh",
            )
        return MeshOut(**mesh.summary())

    @app.delete(
        "/v1/meshes/{mesh_id}",
        status_code=204,
        tags=["meshes"],
        responses={
            404: _RESPONSES[404],
            409: _problem_response("The built-in demo mesh cannot be deleted"),
            422: _RESPONSES[422],
        },
    )
    async def delete_mesh(mesh_id: str) -> Response:
        """Forget a stored mesh."""
        if mesh_id == "demo":
            raise ProblemError(
                409, "Built in", "the demo mesh cannot be deleted", field="mesh_id", kind="built-in"
            )
        if not cache.delete(mesh_id):
            raise ProblemError(
                404,
                "Unknown mesh",
                f"no mesh with id {mesh_id!r}",
                field="mesh_id",
                kind="unknown-mesh",
            )
        metrics.cache(cache)
        return Response(status_code=204)

    @app.post("/v1/plan", response_model=PlanResponse, tags=["planning"], responses=_RESPONSES)
    async def plan_route(body: PlanRequest) -> dict[str, Any]:
        """Ranked, collision-checked locations of the n-th finger. No solution is a 200 with
        an empty `grasps` list and a warning."""
        mesh = await resolve(body.mesh)
        out = await run(
            "plan",
            {
                "mesh_id": mesh.id,
                "mesh": mesh.payload,
                "request": body.model_dump(exclude={"mesh"}),
                "threads": cfg.plan_threads,
            },
        )
        metrics.stages(out.get("timings_ms", {}))
        return dict(out)

    @app.post(
        "/v1/force-closure",
        response_model=ForceClosureResponse,
        tags=["planning"],
        responses=_RESPONSES,
    )
    async def force_closure_route(body: ForceClosureRequest) -> dict[str, Any]:
        """Evaluate a whole grasp: force closure (exact), epsilon, margin and a certificate
        (the last contact plays the n-th finger)."""
        mesh = await resolve(body.mesh)
        out = await run(
            "force_closure",
            {
                "mesh_id": mesh.id,
                "mesh": mesh.payload,
                "request": body.model_dump(exclude={"mesh"}),
            },
        )
        return dict(out)

    def openapi() -> dict[str, Any]:
        """The generated document, with the Problem schema the error responses refer to."""
        if app.openapi_schema is None:
            from fastapi.openapi.utils import get_openapi

            doc = get_openapi(
                title=app.title,
                version=app.version,
                summary=app.summary,
                description=app.description,
                routes=app.routes,
            )
            schemas = doc.setdefault("components", {}).setdefault("schemas", {})
            schemas["Problem"] = Problem.model_json_schema(
                ref_template="#/components/schemas/{model}"
            )
            app.openapi_schema = doc
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app
