"""The mesh routes: upload (``POST /v1/meshes``), describe, geometry, delete."""

from __future__ import annotations

import asyncio
from pathlib import PurePath

from fastapi import APIRouter, Depends, Request, Response
from fastapi.responses import JSONResponse

from service.http.access import require_write
from service.http.deps import (
    CacheDep,
    MeshIndexDep,
    MetricsDep,
    ResolverDep,
    SettingsDep,
    StoreDep,
)
from service.http.openapi import (
    BY_PATH,
    DAMAGED_BY_PATH,
    DELETING,
    LISTING,
    NOT_REGULAR,
)
from service.http.openapi import responses as problem_responses
from service.models import (
    MESH_LIST_EXAMPLE,
    MESH_OUT_EXAMPLE,
    UPLOAD_OBJ_EXAMPLE,
    MeshEntry,
    MeshGeometry,
    MeshList,
    MeshOut,
)
from service.problems import ProblemError, invalid_input, unknown_mesh

router = APIRouter()

#: raw upload content types
RAW_TYPES = {
    "model/stl": "stl",
    "application/sla": "stl",
    "application/vnd.ms-pki.stl": "stl",
    "model/obj": "obj",
    "application/ply": "ply",
    "model/ply": "ply",
    "model/gltf-binary": "glb",
    "application/off": "off",
    "application/octet-stream": None,
}
FORMATS = ("stl", "obj", "ply", "off", "glb")
UNITS = ("m", "cm", "mm")
#: the problems of reading one stored mesh (its id in the path)
_ONE_MESH = ("unknown-mesh", "mesh-damaged", "store-unavailable")
#: the problems of an upload
_UPLOAD = (
    "malformed-body",
    "request-timeout",
    "payload-too-large",
    "mesh-limit",
    "unsupported-media-type",
    "invalid-input",
    "overloaded",
    "worker-died",
    "store-unavailable",
    "not-ready",
    "deadline",
    "store-full",
)
#: the upload's example of a query parameter and a file name that disagree
_FORMAT_CLASH = {
    "detail": "format: the query parameter format says 'stl' but the file name "
    "'box.obj' says 'obj'; give one, or make them agree",
    "field": "format",
}


def _agreed(name: str, sources: list[tuple[str, str | None]]) -> str | None:
    """The one value the named ``sources`` give for option ``name`` (None if none gives one);
    a 422 naming both when two disagree."""
    given = [(where, value) for where, value in sources if value is not None]
    for where, value in given[1:]:
        if value != given[0][1]:
            first_where, first = given[0]
            raise invalid_input(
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
        raise invalid_input(name, f"expected one of {list(allowed)}; {where} is {value!r}")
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
        raise invalid_input(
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


async def _read_multipart(
    request: Request,
) -> tuple[bytes, str | None, tuple[str | None, str | None]]:
    """A multipart upload's file bytes, file name and (format, units) form fields; 422 for a
    form without a file field named ``file`` or with an unknown field."""
    form = await request.form(max_files=1, max_fields=8)
    try:
        upload_file = form.get("file")
        if upload_file is None or isinstance(upload_file, str):
            raise invalid_input("file", "expected a file field named 'file'")
        extra = sorted(set(form.keys()) - {"file", "format", "units"})
        if extra:
            raise invalid_input(
                extra[0],
                "unknown form field; the form takes 'file', and optionally 'format' and "
                "'units' (also query parameters)",
            )
        data = await upload_file.read()
        raw_fmt, raw_units = form.get("format"), form.get("units")
        form_fmt = raw_fmt if isinstance(raw_fmt, str) else None
        form_units = raw_units if isinstance(raw_units, str) else None
        return data, upload_file.filename, (form_fmt, form_units)
    finally:
        await form.close()


@router.post(
    "/v1/meshes",
    status_code=201,
    response_model=MeshOut,
    tags=["meshes"],
    summary="Upload a mesh",
    operation_id="uploadMesh",
    dependencies=[Depends(require_write)],
    responses={
        201: {"content": {"application/json": {"example": MESH_OUT_EXAMPLE}}},
        **problem_responses(_UPLOAD, {"invalid-input": _FORMAT_CLASH}),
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
async def upload(request: Request, meshes: ResolverDep) -> MeshOut:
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
    if content_type and content_type != "multipart/form-data" and content_type not in RAW_TYPES:
        # not a mesh's type; text/plain and form-urlencoded are what other sites' pages can
        # send without asking (service.http.guard refuses those pages' writes too)
        raise ProblemError(
            415,
            "Unsupported media type",
            f"the Content-Type {content_type!r} is not one of an upload's: send "
            "multipart/form-data (the file in a field named 'file') or the file's bytes as "
            + ", ".join(list(RAW_TYPES)[:-1])
            + f" or {list(RAW_TYPES)[-1]}",
            field="content-type",
            kind="unsupported-media-type",
        )
    query = (request.query_params.get("format"), request.query_params.get("units"))
    if content_type == "multipart/form-data":
        data, filename, form = await _read_multipart(request)
        field = "file"
    else:
        data, filename, form = await request.body(), None, (None, None)
        field = "body"
    fmt, units = _upload_options(content_type, filename, query, form)
    if not data:
        raise invalid_input(field, "expected mesh bytes; got an empty body")
    field = "file" if field == "file" else "mesh"
    mesh = await meshes.parse_bytes(data, fmt, units, field, durable=True)
    return MeshOut(**mesh.summary())


@router.get(
    "/v1/meshes",
    response_model=MeshList,
    tags=["meshes"],
    summary="List the stored meshes",
    operation_id="listMeshes",
    responses={
        200: {"content": {"application/json": {"example": MESH_LIST_EXAMPLE}}},
        **problem_responses(("store-unavailable",), {"store-unavailable": LISTING}),
    },
)
async def list_meshes(
    meshes: MeshIndexDep, store: StoreDep, cache: CacheDep, settings: SettingsDep
) -> MeshList:
    """Every mesh this service can plan on by id: the built-in `demo`, then the meshes of
    the durable store (`GRASP_STORE_DIR`), most recently used first, with their file sizes.
    Without a store, the meshes in this process's memory."""
    entries = await asyncio.to_thread(meshes.entries, settings.deadline_s)
    stored_bytes = sum(e["bytes"] or 0 for e in entries)
    bound = store.max_bytes if store is not None else cache.max_bytes
    return MeshList(
        meshes=[MeshEntry(**e) for e in entries],
        count=len(entries),
        stored_bytes=stored_bytes,
        max_bytes=bound,
        durable=store is not None,
    )


@router.get(
    "/v1/meshes/{mesh_id}",
    response_model=MeshOut,
    tags=["meshes"],
    summary="Describe a stored mesh",
    operation_id="getMesh",
    responses={
        200: {"content": {"application/json": {"example": MESH_OUT_EXAMPLE}}},
        **problem_responses(
            _ONE_MESH,
            {
                "unknown-mesh": BY_PATH,
                "mesh-damaged": DAMAGED_BY_PATH,
                "store-unavailable": NOT_REGULAR,
            },
        ),
    },
)
async def get_mesh(mesh_id: str, meshes: ResolverDep) -> MeshOut:
    """The summary of a mesh uploaded before (or of `demo`), as the upload answered it."""
    mesh = await meshes.lookup(mesh_id, "mesh_id")
    return MeshOut(**mesh.summary())


@router.get(
    "/v1/meshes/{mesh_id}/geometry",
    response_model=MeshGeometry,
    tags=["meshes"],
    summary="A stored mesh's vertices and faces",
    operation_id="getMeshGeometry",
    responses=problem_responses(
        _ONE_MESH,
        {"unknown-mesh": BY_PATH, "mesh-damaged": DAMAGED_BY_PATH, "store-unavailable": LISTING},
    ),
)
async def get_geometry(mesh_id: str, meshes: ResolverDep) -> Response:
    """A stored mesh's cleaned vertices and faces (what the planner and the viewer use)."""
    mesh = await meshes.lookup(mesh_id, "mesh_id")
    body = {
        "id": mesh.id,
        "units": "m",
        "vertices": mesh.payload["vertices"].tolist(),
        "faces": mesh.payload["faces"].tolist(),
    }
    return JSONResponse(body)  # plain lists: no per-element validation on large meshes


@router.delete(
    "/v1/meshes/{mesh_id}",
    status_code=204,
    tags=["meshes"],
    summary="Forget a stored mesh",
    operation_id="deleteMesh",
    responses=problem_responses(
        ("unknown-mesh", "built-in", "store-unavailable"),
        {"unknown-mesh": BY_PATH, "store-unavailable": DELETING},
    ),
    dependencies=[Depends(require_write)],
)
async def delete_mesh(
    mesh_id: str,
    meshes: MeshIndexDep,
    cache: CacheDep,
    metrics: MetricsDep,
    settings: SettingsDep,
) -> Response:
    """Remove a mesh from memory and from the durable store, for every worker (the store
    and the cache also forget the least recently used meshes when full). The built-in
    `demo` mesh stays."""
    if mesh_id == "demo":
        raise ProblemError(
            409, "Built in", "the demo mesh cannot be deleted", field="mesh_id", kind="built-in"
        )
    if not await asyncio.to_thread(meshes.delete, mesh_id, settings.deadline_s):
        raise unknown_mesh(mesh_id, "mesh_id")
    metrics.cache(cache)
    return Response(status_code=204)
