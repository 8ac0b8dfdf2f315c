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
import json
import logging
import time
from collections.abc import AsyncIterator, Mapping
from contextlib import asynccontextmanager
from pathlib import Path, PurePath
from typing import Annotated, Any

import numpy as np
from fastapi import Body, FastAPI, HTTPException, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from planner.objects import torus1225
from service import access, jobs, viewer
from service.cache import MeshCache, StoredMesh, stored
from service.disconnect import CLIENT_CLOSED, CancelOnDisconnect
from service.grasps_route import add_routes as add_grasps_route
from service.metrics import Metrics
from service.models import (
    DEMO_PLAN,
    FC_EXAMPLES,
    MESH_LIST_EXAMPLE,
    MESH_OUT_EXAMPLE,
    PLAN_EXAMPLES,
    UPLOAD_OBJ_EXAMPLE,
    ForceClosureRequest,
    ForceClosureResponse,
    Health,
    MeshArrays,
    MeshById,
    MeshData,
    MeshEntry,
    MeshGeometry,
    MeshList,
    MeshOut,
    PlanRequest,
    PlanResponse,
    Problem,
)
from service.problems import OPERATION_PROBLEMS, TYPE_BASE, markdown_table
from service.problems import responses as problem_responses
from service.settings import Settings
from service.store import (
    Meshes,
    MeshMissing,
    MeshTooLarge,
    StoreFull,
    StoreUnavailable,
    open_store,
)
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
_TYPES = TYPE_BASE
#: Swagger UI (npm swagger-ui-dist, vendored by ``vendor.sh`` there): the /docs page's assets
SWAGGER_DIR = Path(__file__).resolve().parent / "static" / "swagger"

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
UNITS = ("m", "cm", "mm")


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
    {"name": "planning", "description": "Where can the n-th finger go; is a grasp force closure"},
    {"name": "meshes", "description": "Upload meshes once, refer to them by id"},
    {"name": "health", "description": "Liveness, readiness and Prometheus metrics"},
]


def _responses(method: str, path: str) -> dict[int | str, dict[str, Any]]:
    """The documented error responses of one operation, with an example of each problem."""
    return problem_responses(method, path, "#/components/schemas/Problem")


def _swagger_page(root: str, openapi_url: str) -> str:
    """The /docs page: Swagger UI 5 from this service's own static files (no CDN)."""
    assets = f"{root}/static/swagger"
    config = {
        "url": openapi_url,
        "dom_id": "#swagger-ui",
        "layout": "BaseLayout",
        "deepLinking": True,
        "docExpansion": "list",
        "defaultModelsExpandDepth": 0,
        "displayRequestDuration": True,
        "showExtensions": True,
        "showCommonExtensions": True,
        "validatorUrl": None,
    }
    settings = json.dumps(config).replace("<", "\\u003c")
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>grasp-planner API</title>
<link rel="stylesheet" href="{assets}/swagger-ui.css">
<link rel="icon" type="image/png" href="{assets}/favicon-32x32.png">
<style>.swagger-ui .renderedMarkdown th {{ padding-right: 1em; }}</style>
</head>
<body>
<div id="swagger-ui"></div>
<script src="{assets}/swagger-ui-bundle.js" charset="utf-8"></script>
<script>
window.ui = SwaggerUIBundle(Object.assign({settings},
  {{presets: [SwaggerUIBundle.presets.apis]}}));
</script>
</body>
</html>
"""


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


def _invalid(field: str, detail: str) -> ProblemError:
    return ProblemError(
        422, "Invalid input", f"{field}: {detail}", field=field, kind="invalid-input"
    )


def _agreed(name: str, sources: list[tuple[str, str | None]]) -> str | None:
    """The one value the named ``sources`` give for option ``name`` (None if none gives one);
    a 422 naming both when two disagree."""
    given = [(where, value) for where, value in sources if value is not None]
    for where, value in given[1:]:
        if value != given[0][1]:
            first_where, first = given[0]
            raise _invalid(
                name,
                f"{first_where} says {first!r} but {where} says {value!r}; give one, or make "
                "them agree",
            )
    return given[0][1] if given else None


def _checked(name: str, where: str, value: str | None, allowed: tuple[str, ...]) -> str | None:
    if value is None:
        return None
    clean = value.strip().lower().lstrip(".")
    if clean not in allowed:
        raise _invalid(name, f"expected one of {list(allowed)}; {where} is {value!r}")
    return clean


def _upload_options(
    content_type: str,
    filename: str | None,
    query: tuple[str | None, str | None],
    form: tuple[str | None, str | None] = (None, None),
) -> tuple[str, str]:
    """The (format, units) of an upload, from every place that can say them: ``query`` and
    ``form`` (``?format=``, ``?units=`` and the multipart form fields of the same names), the
    file name's extension when it is a known format (multipart) or the Content-Type (raw body).
    A place that is not set says nothing (no default overrides the file name); two places that
    disagree are a 422 naming both."""
    multipart = content_type == "multipart/form-data"
    q = "the query parameter"
    f = "the form field"
    formats = [
        (f"{q} format", _checked("format", f"{q} format", query[0], FORMATS)),
        (f"{f} format", _checked("format", f"{f} format", form[0], FORMATS)),
    ]
    if multipart:
        told = f"the file name {filename!r}"
        ext = PurePath(filename or "").suffix.lstrip(".").lower()
        if ext in FORMATS:
            formats.append((told, ext))
    else:
        told = f"the Content-Type {content_type!r}"
        if RAW_TYPES.get(content_type):
            formats.append((told, RAW_TYPES[content_type]))
    fmt = _agreed("format", formats)
    if fmt is None:
        raise _invalid(
            "format",
            f"cannot tell the mesh format from {told}; give ?format= one of {list(FORMATS)}",
        )
    units = _agreed(
        "units",
        [
            (f"{q} units", _checked("units", f"{q} units", query[1], UNITS)),
            (f"{f} units", _checked("units", f"{f} units", form[1], UNITS)),
        ],
    )
    return fmt, units or "m"


def create_app(settings: Settings | None = None) -> FastAPI:
    """The service as an ASGI app (a factory: settings from ``GRASP_*`` environment variables
    unless given)."""
    cfg = settings or Settings()
    metrics = Metrics()
    cache = MeshCache(cfg.cache_bytes)
    mesh_store = open_store(cfg.store_dir, cfg.store_bytes)  # durable meshes (GRASP_STORE_DIR)
    meshes = Meshes(cache, mesh_store)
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
        description=DESCRIPTION,
        openapi_tags=TAGS,
        docs_url=None,
        redoc_url=None,
        lifespan=lifespan,
    )
    app.state.ready = False
    app.state.draining = False
    app.state.settings = cfg
    app.state.cache = cache
    app.state.store = mesh_store
    app.state.meshes = meshes
    app.state.pool = pool
    app.state.metrics = metrics

    app.mount("/static/swagger", StaticFiles(directory=SWAGGER_DIR), name="swagger")
    app.add_middleware(
        Intake,
        max_bytes=cfg.max_body_bytes,
        overloaded=lambda: pool.saturated,
        on_shed=metrics.shed,
    )
    access.install(app, cfg, metrics)  # who may call: wraps Intake, inside the request counter

    @app.middleware("http")
    async def count(request: Request, call_next: Any) -> Response:
        start = time.perf_counter()
        status = 500
        try:
            response = await call_next(request)
            status = response.status_code
            return response
        except asyncio.CancelledError:  # the client hung up first (service.disconnect)
            status = CLIENT_CLOSED
            raise
        finally:
            route = request.scope.get("route")
            path = getattr(route, "path", None) or "unmatched"
            metrics.request(request.method, path, status, time.perf_counter() - start)

    # outermost: a client that hangs up before its answer starts cancels the request's work
    app.add_middleware(CancelOnDisconnect)

    # -- errors -------------------------------------------------------------------------------

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        for e in exc.errors():
            if e.get("type") == "json_invalid":  # not a value problem: the body is unreadable
                ctx = e.get("ctx") or {}
                loc = tuple(e.get("loc", ()))
                where = f" at character {loc[1]}" if len(loc) == 2 else ""
                return problem(
                    400,
                    "Malformed body",
                    f"body: not valid JSON ({ctx.get('error', 'JSON decode error')}{where})",
                    field="body",
                    kind="malformed-body",
                )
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
        headers = getattr(exc, "headers", None)
        if exc.status_code == 400:  # the framework could not read the body (JSON or multipart)
            cause = exc.__cause__
            why = f"{type(cause).__name__}: {cause}" if cause is not None else str(exc.detail)
            return problem(
                400,
                "Malformed body",
                f"body: cannot be read ({why})",
                field="body",
                kind="malformed-body",
                headers=headers,
            )
        if exc.status_code == 404:
            return problem(404, "Not found", str(exc.detail), kind="not-found", headers=headers)
        if exc.status_code == 405:
            return problem(
                405,
                "Method not allowed",
                str(exc.detail),
                kind="method-not-allowed",
                headers=headers,
            )
        return problem(
            exc.status_code, "Error", str(exc.detail), kind="http-error", headers=headers
        )

    @app.exception_handler(Exception)
    async def crashed(request: Request, exc: Exception) -> JSONResponse:
        logger.exception("unhandled error on %s", request.url.path)
        return problem(
            500, "Internal error", f"{type(exc).__name__}: the service failed", kind="internal"
        )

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

    async def store(payload: dict[str, Any], durable: bool = False) -> StoredMesh:
        """Keep a parsed mesh in memory; ``durable`` (an upload): on disk first, if a store is
        configured (service/store.py)."""
        mesh = stored(payload)
        try:
            kept = await asyncio.to_thread(meshes.add, mesh, durable)
        except MeshTooLarge as exc:
            raise ProblemError(
                413, "Mesh too large", str(exc), field="mesh", kind="mesh-limit"
            ) from None
        except StoreFull as exc:
            raise ProblemError(507, "Insufficient storage", str(exc), kind="store-full") from None
        except StoreUnavailable as exc:
            raise ProblemError(
                503, "Store unavailable", str(exc), kind="store-unavailable"
            ) from None
        metrics.cache(cache)
        return kept

    async def lookup(key: str, field: str, hint: str = "") -> StoredMesh:
        """A mesh by id: from memory, else from the store (verified)."""
        try:
            if mesh_store is None:
                return meshes.get(key)
            return await asyncio.to_thread(meshes.get, key)
        except MeshMissing as exc:
            if exc.damaged is not None:
                raise ProblemError(
                    404, "Damaged mesh", str(exc.damaged), field=field, kind="mesh-damaged"
                ) from None
            raise ProblemError(
                404,
                "Unknown mesh",
                f"no mesh with id {key!r}{hint}",
                field=field,
                kind="unknown-mesh",
            ) from None
        except StoreUnavailable as exc:
            raise ProblemError(
                503, "Store unavailable", str(exc), kind="store-unavailable"
            ) from None

    async def parse_bytes(
        data: bytes, fmt: str, units: str, field: str = "mesh", durable: bool = False
    ) -> StoredMesh:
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
        return await store(payload, durable)

    async def resolve(ref: MeshById | MeshArrays | MeshData) -> StoredMesh:
        if isinstance(ref, MeshById):
            return await lookup(ref.id, "mesh.id", " (upload it first)")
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
    async def docs(request: Request) -> HTMLResponse:
        root = str(request.scope.get("root_path", "")).rstrip("/")
        return HTMLResponse(_swagger_page(root, root + (app.openapi_url or "/openapi.json")))

    @app.get(
        "/healthz",
        response_model=Health,
        tags=["health"],
        summary="Liveness check",
        operation_id="healthz",
    )
    async def healthz() -> Health:
        """The process answers: 200 `{"status": "ok"}`."""
        return Health(status="ok")

    @app.get(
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
    async def readyz() -> Response:
        """200 once the planning workers have started (and, with the demo mesh preloaded, the
        default, each has run a warm-up demo plan); 503 `starting` before, 503 `draining` after
        SIGTERM (send traffic elsewhere)."""
        if app.state.draining:
            return JSONResponse({"status": "draining"}, status_code=503)
        if not app.state.ready:
            return JSONResponse({"status": "starting"}, status_code=503)
        return JSONResponse({"status": "ready"})

    @app.get(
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
    async def prometheus() -> Response:
        """Requests by route and status, latencies, planner stage histograms, pool (busy,
        waiting, replaced workers) and mesh cache gauges."""
        metrics.pool(pool)
        metrics.cache(cache)
        if mesh_store is not None:
            await asyncio.to_thread(metrics.store, mesh_store)
        body, content_type = metrics.render()
        return Response(body, media_type=content_type)

    @app.post(
        "/v1/meshes",
        status_code=201,
        response_model=MeshOut,
        tags=["meshes"],
        summary="Upload a mesh",
        operation_id="uploadMesh",
        responses={
            201: {"content": {"application/json": {"example": MESH_OUT_EXAMPLE}}},
            **_responses("post", "/v1/meshes"),
        },
        openapi_extra={
            "parameters": [
                {
                    "name": "format",
                    "in": "query",
                    "required": False,
                    "description": "the file format; only needed when neither the file name "
                    "(multipart) nor the Content-Type (raw body) tells it. If given, it must "
                    "agree with them.",
                    "schema": {"type": "string", "enum": list(FORMATS)},
                },
                {
                    "name": "units",
                    "in": "query",
                    "required": False,
                    "description": "the file's length unit; the stored mesh is in metres",
                    "schema": {"type": "string", "enum": list(UNITS), "default": "m"},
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
                                "file": {
                                    "type": "string",
                                    "format": "binary",
                                    "description": "the mesh file; its extension (.stl, .obj, "
                                    ".ply, .off, .glb) gives the format",
                                },
                            },
                        }
                    },
                    "model/obj": {
                        "schema": {"type": "string"},
                        "example": UPLOAD_OBJ_EXAMPLE,
                    },
                    **{
                        t: {"schema": {"type": "string", "format": "binary"}}
                        for t in ("model/stl", "application/ply", "application/octet-stream")
                    },
                },
            },
        },
    )
    async def upload(request: Request) -> MeshOut:
        """A mesh file, as a multipart form (field `file`) or as the raw body. The format comes
        from the file name (multipart) or the Content-Type (`model/stl`, `model/obj`,
        `application/ply`, `model/gltf-binary`, `application/off`), else from `?format=`;
        units from `?units=` (m, cm or mm; default m). A `format` or `units` form field
        (`curl -F units=mm`) is read too; values given in two places must agree, otherwise
        422 naming both. The answer's `id` is a hash of the cleaned mesh: the same mesh
        uploaded twice, even as another format, has one id. With the durable store
        (`GRASP_STORE_DIR`) the 201 comes only once the mesh is on disk (written, fsynced,
        renamed): it survives a restart and every worker process serves it; a full disk is a
        507 and nothing is acknowledged.

        ```
        curl -F file=@mug.stl 'http://127.0.0.1:8000/v1/meshes?units=mm'
        curl --data-binary @mug.stl -H 'content-type: model/stl' http://127.0.0.1:8000/v1/meshes
        ```"""
        content_type = request.headers.get("content-type", "").split(";")[0].strip().lower()
        query_fmt = request.query_params.get("format")
        query_units = request.query_params.get("units")
        form_fmt = form_units = filename = None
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
                extra = sorted(set(form.keys()) - {"file", "format", "units"})
                if extra:
                    raise ProblemError(
                        422,
                        "Invalid input",
                        f"{extra[0]}: unknown form field; the form takes 'file', and "
                        "optionally 'format' and 'units' (also query parameters)",
                        field=extra[0],
                        kind="invalid-input",
                    )
                data = await upload_file.read()
                raw_fmt, raw_units = form.get("format"), form.get("units")
                form_fmt = raw_fmt if isinstance(raw_fmt, str) else None
                form_units = raw_units if isinstance(raw_units, str) else None
                filename = upload_file.filename
            finally:
                await form.close()
            field = "file"
        else:
            data = await request.body()
        fmt, units = _upload_options(
            content_type, filename, (query_fmt, query_units), (form_fmt, form_units)
        )
        if not data:
            raise ProblemError(
                422,
                "Invalid input",
                f"{field}: expected mesh bytes; got an empty body",
                field=field,
                kind="invalid-input",
            )
        field = "file" if field == "file" else "mesh"
        mesh = await parse_bytes(data, fmt, units, field, durable=True)
        return MeshOut(**mesh.summary())

    @app.get(
        "/v1/meshes",
        response_model=MeshList,
        tags=["meshes"],
        summary="List the stored meshes",
        operation_id="listMeshes",
        responses={
            200: {"content": {"application/json": {"example": MESH_LIST_EXAMPLE}}},
            **_responses("get", "/v1/meshes"),
        },
    )
    async def list_meshes() -> MeshList:
        """Every mesh this service can plan on by id: the built-in `demo`, then the meshes of
        the durable store (`GRASP_STORE_DIR`), most recently used first, with their file sizes.
        Without a store, the meshes in this process's memory."""
        try:
            entries = await asyncio.to_thread(meshes.entries)
        except StoreUnavailable as exc:
            raise ProblemError(
                503, "Store unavailable", str(exc), kind="store-unavailable"
            ) from None
        stored_bytes = sum(e["bytes"] or 0 for e in entries)
        bound = mesh_store.max_bytes if mesh_store is not None else cache.max_bytes
        return MeshList(
            meshes=[MeshEntry(**e) for e in entries],
            count=len(entries),
            stored_bytes=stored_bytes,
            max_bytes=bound,
            durable=mesh_store is not None,
        )

    @app.get(
        "/v1/meshes/{mesh_id}",
        response_model=MeshOut,
        tags=["meshes"],
        summary="Describe a stored mesh",
        operation_id="getMesh",
        responses={
            200: {"content": {"application/json": {"example": MESH_OUT_EXAMPLE}}},
            **_responses("get", "/v1/meshes/{mesh_id}"),
        },
    )
    async def get_mesh(mesh_id: str) -> MeshOut:
        """The summary of a mesh uploaded before (or of `demo`), as the upload answered it."""
        mesh = await lookup(mesh_id, "mesh_id")
        return MeshOut(**mesh.summary())

    @app.get(
        "/v1/meshes/{mesh_id}/geometry",
        response_model=MeshGeometry,
        tags=["meshes"],
        summary="A stored mesh's vertices and faces",
        operation_id="getMeshGeometry",
        responses=_responses("get", "/v1/meshes/{mesh_id}/geometry"),
    )
    async def get_geometry(mesh_id: str) -> Response:
        """A stored mesh's cleaned vertices and faces (what the planner and the viewer use)."""
        mesh = await lookup(mesh_id, "mesh_id")
        body = {
            "id": mesh.id,
            "units": "m",
            "vertices": mesh.payload["vertices"].tolist(),
            "faces": mesh.payload["faces"].tolist(),
        }
        return JSONResponse(body)  # plain lists: no per-element validation on large meshes

    @app.delete(
        "/v1/meshes/{mesh_id}",
        status_code=204,
        tags=["meshes"],
        summary="Forget a stored mesh",
        operation_id="deleteMesh",
        responses=_responses("delete", "/v1/meshes/{mesh_id}"),
    )
    async def delete_mesh(mesh_id: str) -> Response:
        """Remove a mesh from memory and from the durable store, for every worker (the store
        and the cache also forget the least recently used meshes when full). The built-in
        `demo` mesh stays."""
        if mesh_id == "demo":
            raise ProblemError(
                409, "Built in", "the demo mesh cannot be deleted", field="mesh_id", kind="built-in"
            )
        try:
            found = await asyncio.to_thread(meshes.delete, mesh_id)
        except StoreUnavailable as exc:
            raise ProblemError(
                503, "Store unavailable", str(exc), kind="store-unavailable"
            ) from None
        if not found:
            raise ProblemError(
                404,
                "Unknown mesh",
                f"no mesh with id {mesh_id!r}",
                field="mesh_id",
                kind="unknown-mesh",
            )
        metrics.cache(cache)
        return Response(status_code=204)

    @app.post(
        "/v1/plan",
        response_model=PlanResponse,
        tags=["planning"],
        summary="Plan the n-th finger",
        operation_id="plan",
        responses=_responses("post", "/v1/plan"),
    )
    async def plan_route(
        body: Annotated[PlanRequest, Body(openapi_examples=PLAN_EXAMPLES)],
    ) -> dict[str, Any]:
        """Given a mesh and the n-1 fixed fingertips, every candidate location of the n-th
        finger is tested for force closure; the feasible ones are checked for collisions of the
        finger model with the object, the other fingers and the obstacles, and the best `top_k`
        are ranked by Ferrari-Canny epsilon (or margin), each with a certificate,
        `min_friction` and `robustness`. No solution is a 200 with an empty `grasps` list and a
        warning. Positions are metres in the object frame; normals point outward."""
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
        summary="Evaluate a whole grasp",
        operation_id="forceClosure",
        responses=_responses("post", "/v1/force-closure"),
    )
    async def force_closure_route(
        body: Annotated[ForceClosureRequest, Body(openapi_examples=FC_EXAMPLES)],
    ) -> dict[str, Any]:
        """Is this grasp force closure (exact test), and how good is it: Ferrari-Canny epsilon,
        margin and a certificate anyone can re-check. The last contact plays the n-th finger
        for the margin and the certificate."""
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

    add_grasps_route(
        app, resolve=resolve, run=run, deadline_s=cfg.deadline_s, threads=cfg.plan_threads
    )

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
                tags=app.openapi_tags,
            )
            # FastAPI documents a plain-JSON 422 on every operation with parameters. The
            # operations of OPERATION_PROBLEMS declare what they can answer (the mesh routes'
            # string ids cannot fail validation); any other answers its 422 as problem+json.
            for path, item in doc["paths"].items():
                for method, op in item.items():
                    default = op.get("responses", {}).get("422", {})
                    if default.get("description") != "Validation Error":
                        continue
                    if (method, path) in OPERATION_PROBLEMS:
                        del op["responses"]["422"]
                    else:
                        op["responses"]["422"] = problem_responses(
                            method, path, "#/components/schemas/Problem", ("validation",)
                        )[422]
            schemas = doc.setdefault("components", {}).setdefault("schemas", {})
            if "HTTPValidationError" not in json.dumps(doc["paths"]):
                schemas.pop("HTTPValidationError", None)
                schemas.pop("ValidationError", None)
            schemas["Problem"] = Problem.model_json_schema(
                ref_template="#/components/schemas/{model}"
            )
            access.document(doc, cfg, app.state.access_tokens)
            app.openapi_schema = doc
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    viewer.install(app, DEMO_PLAN)
    return app
