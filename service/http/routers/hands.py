"""The hand routes: upload a model (``POST /v1/hands``), list, describe, delete, and every
link's collision shapes in a pose (``POST /v1/hands/{hand_id}/shapes``, what the viewer
draws). The model is read by a planning worker (:func:`service.jobs.load_hand_model`), never
here; the archive is checked and written by :mod:`service.store.hands` in a thread."""

from __future__ import annotations

import asyncio
from pathlib import PurePath
from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends, Request, Response
from fastapi.responses import JSONResponse

from service.http.access import require_write
from service.http.bodies import ThreadedBodyRoute
from service.http.deps import HandResolverDep, HandsDep, RunnerDep
from service.http.openapi import responses as problem_responses
from service.models import (
    HAND_SHAPES_EXAMPLES,
    HandEntry,
    HandList,
    HandOut,
    HandShapesOut,
    HandShapesRequest,
)
from service.problems import ProblemError, invalid_input
from service.store.hands import DEMO_HAND_ID, HandMissing, HandUploadError, Staged

router = APIRouter(route_class=ThreadedBodyRoute)  # the shapes body validated off the loop

#: raw upload content types: a zip of the model's folder, or the model file itself
RAW_TYPES = (
    "application/zip",
    "application/x-zip-compressed",
    "application/xml",
    "text/xml",
    "application/octet-stream",
)
#: the problems of one hand by id in the path
_ONE_HAND = ("unknown-hand",)
_BY_PATH = {"detail": "no hand with id '0123abcd'", "field": "hand_id"}
_UPLOAD = (
    "malformed-body",
    "request-timeout",
    "payload-too-large",
    "archive-limit",
    "unsupported-media-type",
    "unsafe-archive",
    "invalid-input",
    "overloaded",
    "worker-died",
    "not-ready",
    "deadline",
)
_MISSING_MESH = {
    "detail": "link 'palm': mesh file 'meshes/palm.stl' not found in the model's folder",
    "field": "mesh",
}
_HAND_MEDIA = {
    "detail": "the Content-Type 'text/plain' is not one of a hand upload's: send "
    "multipart/form-data (the file in a field named 'file') or the bytes as "
    + ", ".join(RAW_TYPES),
}


def _is_zip(data: bytes, name: str | None, content_type: str) -> bool:
    """A zip archive (by its content type, its file name or its first bytes), else a model."""
    if content_type in ("application/zip", "application/x-zip-compressed"):
        return True
    if name and PurePath(name).suffix.lower() == ".zip":
        return True
    return data[:4] in (b"PK\x03\x04", b"PK\x05\x06")


async def _read_multipart(request: Request) -> tuple[bytes, str | None, str | None]:
    """A multipart upload's file bytes, file name and ``model`` form field."""
    form = await request.form(max_files=1, max_fields=4)
    try:
        upload_file = form.get("file")
        if upload_file is None or isinstance(upload_file, str):
            raise invalid_input("file", "expected a file field named 'file'")
        extra = sorted(set(form.keys()) - {"file", "model"})
        if extra:
            raise invalid_input(
                extra[0], "unknown form field; the form takes 'file' and optionally 'model'"
            )
        model = form.get("model")
        return (
            await upload_file.read(),
            upload_file.filename,
            model if isinstance(model, str) else None,
        )
    finally:
        await form.close()


def _problem(exc: HandUploadError) -> ProblemError:
    """The problem of an upload the hand store refused."""
    if exc.kind == "unsafe-archive":
        return ProblemError(422, "Unsafe archive", exc.detail, exc.field, kind="unsafe-archive")
    if exc.kind == "archive-limit":
        return ProblemError(413, "Archive too large", exc.detail, exc.field, kind="archive-limit")
    return invalid_input(exc.field, exc.detail)


@router.post(
    "/v1/hands",
    status_code=201,
    response_model=HandOut,
    tags=["hands"],
    summary="Upload a hand model",
    operation_id="uploadHand",
    dependencies=[Depends(require_write)],
    responses=problem_responses(
        _UPLOAD,
        {"invalid-input": _MISSING_MESH, "unsupported-media-type": _HAND_MEDIA},
    ),
    openapi_extra={
        "parameters": [
            {
                "name": "model",
                "in": "query",
                "required": False,
                "description": "a zip upload: the model file's path in the zip (default: the "
                "one .urdf or .xml file at its top, or in its one top folder)",
                "schema": {"type": "string", "maxLength": 1024},
            }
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
                                "description": "the URDF or MJCF file, or a zip of its folder",
                            },
                            "model": {"type": "string", "description": "as ?model="},
                        },
                    }
                },
                **{t: {"schema": {"type": "string", "format": "binary"}} for t in RAW_TYPES},
            },
        },
    },
)
async def upload(request: Request, hands: HandsDep, run: RunnerDep) -> HandOut:
    """A hand model: a URDF or MJCF file (raw body, or multipart field `file`), or a zip of
    the model's folder with its meshes (`application/zip`; `?model=` names the model file in
    it, else the one `.urdf` or `.xml` at its top). A zip is checked before anything is
    written: no member outside the folder (`..`, an absolute path), no symbolic link or
    special file, at most 1000 members, at most 256 MiB uncompressed, no member expanding
    more than 200 times (422 `unsafe-archive`, 413 `archive-limit`). A planning worker then
    reads the model (Pinocchio): a model it refuses is a 422 naming the field (`model`,
    `mesh` for a missing mesh file). The `id` is a hash of the files: the same upload twice
    has one id. With the durable store (`GRASP_STORE_DIR`) the hand is kept in its `hands/`
    folder and survives a restart.

    ```
    curl --data-binary @allegro.zip -H 'content-type: application/zip' \\
      'http://127.0.0.1:8000/v1/hands?model=allegro/allegro_right.urdf'
    curl -F file=@my_hand.urdf http://127.0.0.1:8000/v1/hands
    ```"""
    content_type = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if content_type and content_type != "multipart/form-data" and content_type not in RAW_TYPES:
        raise ProblemError(
            415,
            "Unsupported media type",
            f"the Content-Type {content_type!r} is not one of a hand upload's: send "
            "multipart/form-data (the file in a field named 'file') or the bytes as "
            + ", ".join(RAW_TYPES),
            field="content-type",
            kind="unsupported-media-type",
        )
    model = request.query_params.get("model")
    if content_type == "multipart/form-data":
        data, filename, form_model = await _read_multipart(request)
        if form_model is not None and model is not None and form_model != model:
            raise invalid_input(
                "model", f"the query says {model!r} but the form field says {form_model!r}"
            )
        model = model or form_model
        field = "file"
    else:
        data, filename, field = await request.body(), None, "body"
    if not data:
        raise invalid_input(field, "expected a URDF or MJCF file, or a zip; got an empty body")
    kind = "zip" if _is_zip(data, filename, content_type) else "model"
    try:
        staged: Staged = await asyncio.to_thread(hands.stage, data, kind, model)
    except HandUploadError as exc:
        raise _problem(exc) from None
    try:
        try:
            known = await asyncio.to_thread(hands.get, staged.id)
        except HandMissing:  # not stored yet: the worker reads it
            job = {
                "id": staged.id,
                "model": str(staged.model_path),
                "folder": str(staged.folder / "files"),
            }
            description = await run("load_hand", job)
            known = await asyncio.to_thread(hands.commit, staged, description)
    finally:
        await asyncio.to_thread(hands.discard, staged)  # (gone already once committed)
    return HandOut(**known.description)


@router.get(
    "/v1/hands",
    response_model=HandList,
    tags=["hands"],
    summary="List the hands",
    operation_id="listHands",
)
async def list_hands(hands: HandsDep, resolver: HandResolverDep) -> HandList:
    """The built-in `demo-hand`, then the uploaded hands, most recently stored first."""
    demo = await resolver.lookup(DEMO_HAND_ID, "hand_id")
    stored = await asyncio.to_thread(hands.entries)
    entries = [
        HandEntry(
            id=h.id,
            name=h.description["name"],
            dof=h.description["dof"],
            fingers=[f["name"] for f in h.description["fingers"]],
            built_in=h.id == DEMO_HAND_ID,
        )
        for h in [demo, *stored]
    ]
    return HandList(hands=entries, count=len(entries), durable=hands.durable)


@router.get(
    "/v1/hands/{hand_id}",
    response_model=HandOut,
    tags=["hands"],
    summary="Describe a hand",
    operation_id="getHand",
    responses=problem_responses(_ONE_HAND, {"unknown-hand": _BY_PATH}),
)
async def get_hand(hand_id: str, resolver: HandResolverDep) -> HandOut:
    """A hand's fingers (their joints with limits and fingertip spheres), joints and links,
    as the upload answered it (or the built-in `demo-hand`)."""
    found = await resolver.lookup(hand_id, "hand_id")
    return HandOut(**found.description)


@router.delete(
    "/v1/hands/{hand_id}",
    status_code=204,
    tags=["hands"],
    summary="Forget a hand",
    operation_id="deleteHand",
    dependencies=[Depends(require_write)],
    responses=problem_responses(
        ("unknown-hand", "built-in"),
        {
            "unknown-hand": _BY_PATH,
            "built-in": {"detail": "the demo hand cannot be deleted", "field": "hand_id"},
        },
    ),
)
async def delete_hand(hand_id: str, hands: HandsDep) -> Response:
    """Remove an uploaded hand (its model and meshes) from the store. The built-in
    `demo-hand` stays."""
    if hand_id == DEMO_HAND_ID:
        raise ProblemError(
            409, "Built in", "the demo hand cannot be deleted", field="hand_id", kind="built-in"
        )
    if not await asyncio.to_thread(hands.delete, hand_id):
        raise ProblemError(
            404,
            "Unknown hand",
            f"no hand with id {hand_id!r}",
            field="hand_id",
            kind="unknown-hand",
        )
    return Response(status_code=204)


_SHAPES = (
    "malformed-body",
    "unknown-hand",
    "request-timeout",
    "payload-too-large",
    "validation",
    "invalid-input",
    "overloaded",
    "worker-died",
    "not-ready",
    "deadline",
)


@router.post(
    "/v1/hands/{hand_id}/shapes",
    response_model=HandShapesOut,
    tags=["hands"],
    summary="A hand's collision shapes in a pose",
    operation_id="handShapes",
    responses=problem_responses(
        _SHAPES,
        {
            "unknown-hand": _BY_PATH,
            "invalid-input": {
                "detail": "joints.ff_1: expected a value in [-0.26, 1.6]; got 2.0",
                "field": "joints.ff_1",
            },
        },
    ),
)
async def shapes(
    hand_id: str,
    body: Annotated[HandShapesRequest, Body(openapi_examples=HAND_SHAPES_EXAMPLES)],
    resolver: HandResolverDep,
    run: RunnerDep,
) -> Response:
    """Every link's collision shapes with the hand at `wrist` (the pose of the model's root
    frame in the object frame; quaternion w x y z) and `joints` (by name, radians; a joint
    not given at 0 or its nearer limit), in the object frame, metres: each shape's `kind`,
    its size (`half_extents` of a box; `radius`; `length` of a cylinder or of a capsule's
    axis segment, caps excluded; `vertices` and `faces` of a mesh, in the shape's frame) and
    `transform`, the 4 x 4 row-major pose of the shape's frame (cylinders and capsules along
    its z axis, centred). What the viewer draws."""
    ref = await resolver.ref(hand_id, "hand_id")
    job: dict[str, Any] = {"hand": ref, "wrist": body.wrist.model_dump(), "joints": body.joints}
    out = await run("hand_shapes", job)
    return JSONResponse(out)  # plain lists: no per-element validation of mesh shapes
