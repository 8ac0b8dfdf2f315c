"""Every problem type the service answers with (RFC 9457 ``application/problem+json``).

One table, used three ways: the OpenAPI document lists, per operation and status code, a real
example body of each problem that operation can return; the API description on ``/docs``
shows the table; the tests check that the service's error sites use only these types, with
these statuses and titles, and that each example is what the service really answers.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import ClientDisconnect

from planner.errors import InputError, LimitError, PlannerError, SolverError
from service.disconnect import CLIENT_CLOSED
from service.jobs import JobCrashed, JobOutOfMemory
from service.metrics import METHODS
from service.store import MeshTooLarge, StoreFull, StoreUnavailable
from service.workers import DeadlineExceeded, PoolClosed, QueueFull, WorkerDied

logger = logging.getLogger(__name__)

#: the base of every problem ``type`` URI
TYPE_BASE = "https://grasp-planner.dev/problems/"
PROBLEM = "application/problem+json"
#: where the OpenAPI document keeps the Problem schema
SCHEMA_REF = "#/components/schemas/Problem"


@dataclass(frozen=True)
class ProblemType:
    """One problem type: ``kind`` (the last segment of its URI), HTTP status, title, when it
    happens, and an example body's ``detail`` and ``field`` (copied from a real answer)."""

    kind: str
    status: int
    title: str
    when: str
    detail: str
    field: str | None = None
    errors: tuple[dict[str, str], ...] | None = None

    @property
    def uri(self) -> str:
        return TYPE_BASE + self.kind

    def example(self, **override: Any) -> dict[str, Any]:
        body: dict[str, Any] = {
            "type": self.uri,
            "title": self.title,
            "status": self.status,
            "detail": self.detail,
            "field": self.field,
            **override,
        }
        if self.errors is not None:
            body["errors"] = [dict(e) for e in self.errors]
        return body


PROBLEM_TYPES: dict[str, ProblemType] = {
    p.kind: p
    for p in (
        ProblemType(
            "malformed-body",
            400,
            "Malformed body",
            "the body cannot be read: not JSON, not UTF-8, or a broken multipart form (no "
            "boundary, more than one file)",
            "body: not valid JSON (Expecting property name enclosed in double quotes at "
            "character 1)",
            "body",
        ),
        ProblemType(
            "unauthorized",
            401,
            "Unauthorized",
            "the service has `GRASP_API_TOKENS` set and the request under `/v1` has no "
            "`Authorization: Bearer` token, or one that is not listed; comes with "
            "`WWW-Authenticate: Bearer`",
            "this service needs a token: send the header `Authorization: Bearer <token>`",
            "authorization",
        ),
        ProblemType(
            "read-only-token",
            403,
            "Read-only token",
            "a read-only token on an operation that changes the mesh store (uploading or "
            "deleting a mesh): it needs a read-write token",
            "POST /v1/meshes changes the mesh store and needs a read-write token; the token "
            "'viewer' is read-only",
            "authorization",
        ),
        ProblemType(
            "cors-refused",
            403,
            "Cross-origin request refused",
            "a browser's preflight (`OPTIONS` with `Origin`) from an origin that is not in "
            "`GRASP_CORS_ORIGINS`, or asking for a method or header the API does not take; a "
            "`POST`, `PUT`, `PATCH` or `DELETE` whose `Origin` is another origin and not in "
            "`GRASP_CORS_ORIGINS`, or without `Origin` but with `Sec-Fetch-Site: cross-site` "
            "(or `same-site`): another site's page (a form post) cannot change anything",
            "the origin 'http://elsewhere.example:8888' is not allowed (GRASP_CORS_ORIGINS)",
            "origin",
        ),
        ProblemType(
            "unknown-mesh",
            404,
            "Unknown mesh",
            "`mesh.id` (or the path's `mesh_id`) names no stored mesh: upload it first",
            "no mesh with id '0123abcd' (upload it first)",
            "mesh.id",
        ),
        ProblemType(
            "mesh-damaged",
            404,
            "Damaged mesh",
            "the stored file of this mesh id failed its checksum (truncated or corrupted on "
            "disk): it was quarantined and is never served; upload the mesh again",
            "the stored file of mesh 'cc4765790235fa71a7311d5b0b551dfc' is damaged (body "
            "checksum mismatch) and was quarantined; upload the mesh again",
            "mesh.id",
        ),
        ProblemType(
            "not-found",
            404,
            "Not found",
            "no such path",
            "Not Found",
        ),
        ProblemType(
            "method-not-allowed",
            405,
            "Method not allowed",
            "the path exists, the method does not (e.g. `PUT /v1/plan`)",
            "Method Not Allowed",
        ),
        ProblemType(
            "request-timeout",
            408,
            "Request timeout",
            "the request's headers did not arrive within `GRASP_HEADER_TIMEOUT_S` of its first "
            "byte, or its body within `GRASP_BODY_TIMEOUT_S` of the headers; the connection is "
            "closed",
            "the request body did not arrive within 60 s (GRASP_BODY_TIMEOUT_S): 10 of 1000 "
            "bytes received",
            "body",
        ),
        ProblemType(
            "built-in",
            409,
            "Built in",
            "`DELETE /v1/meshes/demo`: the demo mesh cannot be deleted",
            "the demo mesh cannot be deleted",
            "mesh_id",
        ),
        ProblemType(
            "payload-too-large",
            413,
            "Payload too large",
            "the body is over `GRASP_MAX_BODY_BYTES` (a JSON body: over `GRASP_MAX_JSON_BYTES`), "
            "counted on the bytes received (chunked uploads included)",
            "the request body declares 70000000 bytes; the limit is 67108864 bytes "
            "(GRASP_MAX_BODY_BYTES)",
            "body",
        ),
        ProblemType(
            "mesh-limit",
            413,
            "Mesh too large",
            "the mesh has more faces than `GRASP_MAX_MESH_FACES`, parsing it needs more than "
            "the worker memory limit, or the cleaned mesh is bigger than the cache "
            "(`GRASP_CACHE_BYTES`) or the whole store (`GRASP_STORE_BYTES`)",
            "600000 faces; the limit is 500000 (GRASP_MAX_MESH_FACES)",
            "mesh.faces",
        ),
        ProblemType(
            "unsupported-media-type",
            415,
            "Unsupported media type",
            "an upload (`POST /v1/meshes`) whose `Content-Type` is none of the documented ones "
            "(`multipart/form-data`, or a mesh file's type, or `application/octet-stream`)",
            "the Content-Type 'text/plain' is not one of an upload's: send multipart/form-data "
            "(the file in a field named 'file') or the file's bytes as model/stl, "
            "application/sla, application/vnd.ms-pki.stl, model/obj, application/ply, "
            "model/ply, model/gltf-binary, application/off or application/octet-stream",
            "content-type",
        ),
        ProblemType(
            "host-not-allowed",
            421,
            "Misdirected request",
            "the `Host` header names none of `GRASP_ALLOWED_HOSTS` (default: the loopback "
            "names and the bind address): a DNS-rebinding page, or a name the operator has not "
            "listed; `/healthz` and `/readyz` answer whatever the `Host`",
            "the Host header 'evil.example:8000' is not a name of this service "
            "(GRASP_ALLOWED_HOSTS: localhost, 127.0.0.1, ::1)",
            "host",
        ),
        ProblemType(
            "validation",
            422,
            "Invalid request",
            "the request does not match its schema: a missing, unknown, mistyped or "
            "out-of-range field; `errors` lists every one",
            "friction: Input should be greater than 0",
            "friction",
            (
                {
                    "field": "friction",
                    "message": "Input should be greater than 0",
                    "type": "greater_than",
                },
            ),
        ),
        ProblemType(
            "invalid-input",
            422,
            "Invalid input",
            "the values fit the schema but cannot be used: a contact off the surface, "
            "degenerate contacts, a mesh file that does not parse, an unknown or conflicting "
            "`format` or `units`, bad base64",
            "contacts[1]: expected a point on the surface (within 0.002017 m); got one 0.4825 m "
            "from it (position [0.  0.  0.5])",
            "contacts[1]",
        ),
        ProblemType(
            "client-limit",
            429,
            "Too many requests",
            "this client (its token, or its address when the service is open) already has "
            "`GRASP_CLIENT_CONCURRENCY` requests waiting or running; comes with `Retry-After`",
            "the token 'robot-1' already has 4 requests waiting or running, the limit per "
            "client (GRASP_CLIENT_CONCURRENCY); retry when one has finished",
        ),
        ProblemType(
            "internal",
            500,
            "Internal error",
            "a bug or a solver failure; logged with its traceback (please report it)",
            "RuntimeError: the service failed",
        ),
        ProblemType(
            "overloaded",
            503,
            "Overloaded",
            "every planning worker is busy and `GRASP_QUEUE_SIZE` requests already wait; "
            "comes with `Retry-After`",
            "every planning worker is busy and the queue is full; retry later",
        ),
        ProblemType(
            "worker-died",
            503,
            "Worker died",
            "the planning process died during the request (it was replaced); comes with "
            "`Retry-After`",
            "the worker died (EOFError(), exit code -9); it was replaced, retry",
        ),
        ProblemType(
            "store-unavailable",
            503,
            "Store unavailable",
            "the mesh store (`GRASP_STORE_DIR`) cannot be read or written: a missing or "
            "read-only directory, permissions, an I/O error, a file under a mesh's name that is "
            "not a regular file (a FIFO), a disk that does not answer within "
            "`GRASP_DEADLINE_S` (a hung network file system); an upload is not acknowledged",
            "the mesh store cannot be written (Not a directory); the mesh was not stored",
        ),
        ProblemType(
            "not-ready",
            503,
            "Not ready",
            "the planning pool is shutting down",
            "the planning pool is not running",
        ),
        ProblemType(
            "deadline",
            504,
            "Deadline exceeded",
            "the request ran longer than `GRASP_DEADLINE_S`; its worker was killed and replaced",
            "the job ran past the 30 s deadline",
        ),
        ProblemType(
            "store-full",
            507,
            "Insufficient storage",
            "the disk under the mesh store is full: the upload was not stored (nothing "
            "acknowledged before is lost); free space or lower `GRASP_STORE_BYTES`",
            "the disk of the mesh store is full (No space left on device); the mesh was not "
            "stored: free space in GRASP_STORE_DIR or lower GRASP_STORE_BYTES",
        ),
        ProblemType(
            "http-error",
            0,
            "Error",
            "any other HTTP error the web framework raises, with its status (none is known "
            "to occur)",
            "",
        ),
    )
}

#: the problems a JSON request that names a mesh and runs the planner can answer with
_PLANNING = (
    "malformed-body",
    "unknown-mesh",
    "mesh-damaged",
    "request-timeout",
    "payload-too-large",
    "mesh-limit",
    "validation",
    "invalid-input",
    "overloaded",
    "worker-died",
    "store-unavailable",
    "not-ready",
    "deadline",
)


def requires_write(method: str, path: str) -> bool:
    """Whether the request ``method path`` changes the mesh store, so that a read-only token
    may not make it (403 ``read-only-token``; enforced by :mod:`service.access`, documented
    here per operation): ``DELETE`` of anything under ``/v1``, and ``POST``, ``PUT`` or
    ``PATCH`` on ``/v1/meshes`` or below. Every other ``/v1`` request (a plan, a whole grasp,
    a force-closure check, every ``GET``) is a read. ``path`` is a request path or a path
    template (``/v1/meshes/{mesh_id}``)."""
    m = method.upper()
    if m == "DELETE":
        return True
    return m in ("POST", "PUT", "PATCH") and (
        path == "/v1/meshes" or path.startswith("/v1/meshes/")
    )


def _with_access(
    table: dict[tuple[str, str], tuple[str, ...]],
) -> dict[tuple[str, str], tuple[str, ...]]:
    """Every ``/v1`` operation can also answer 401 (no or a wrong token, when the service has
    tokens), 421 (a Host header that is not the service's) and 429 (the client's cap); one
    that changes the mesh store also 403 (read-only token), and one with a state-changing
    method 403 for another site's Origin (:mod:`service.guard`)."""
    out = {}
    for (method, path), kinds in table.items():
        if path.startswith("/v1/"):
            write = ("read-only-token",) if requires_write(method, path) else ()
            writes = ("POST", "PUT", "PATCH", "DELETE")
            cross = ("cors-refused",) if method.upper() in writes else ()
            kinds = (*kinds, "unauthorized", *write, *cross, "host-not-allowed", "client-limit")
        out[(method, path)] = kinds
    return out


#: per operation (method, path), the problem types it can return
OPERATION_PROBLEMS: dict[tuple[str, str], tuple[str, ...]] = _with_access(
    {
        ("post", "/v1/plan"): _PLANNING,
        ("post", "/v1/force-closure"): _PLANNING,
        ("post", "/v1/grasps"): _PLANNING,
        ("post", "/v1/meshes"): (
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
        ),
        ("get", "/v1/meshes"): ("store-unavailable",),
        ("get", "/v1/meshes/{mesh_id}"): ("unknown-mesh", "mesh-damaged", "store-unavailable"),
        ("get", "/v1/meshes/{mesh_id}/geometry"): (
            "unknown-mesh",
            "mesh-damaged",
            "store-unavailable",
        ),
        ("delete", "/v1/meshes/{mesh_id}"): ("unknown-mesh", "built-in", "store-unavailable"),
    }
)

#: where an operation's example differs from the type's (the mesh id is in the path there)
_BY_PATH = {"detail": "no mesh with id '0123abcd'", "field": "mesh_id"}
_DAMAGED_BY_PATH = {"field": "mesh_id"}
_LISTING = {"detail": "the mesh store cannot be read (Not a directory)"}
_NOT_REGULAR = {
    "detail": "the mesh store cannot be read (the file of this mesh is a FIFO, not a regular file)"
}
_DELETING = {"detail": "the mesh store cannot be written (Not a directory)"}
EXAMPLE_OVERRIDES: dict[tuple[str, str], dict[str, dict[str, Any]]] = {
    ("get", "/v1/meshes"): {"store-unavailable": _LISTING},
    ("get", "/v1/meshes/{mesh_id}"): {
        "unknown-mesh": _BY_PATH,
        "mesh-damaged": _DAMAGED_BY_PATH,
        "store-unavailable": _NOT_REGULAR,
    },
    ("get", "/v1/meshes/{mesh_id}/geometry"): {
        "unknown-mesh": _BY_PATH,
        "mesh-damaged": _DAMAGED_BY_PATH,
        "store-unavailable": _LISTING,
    },
    ("delete", "/v1/meshes/{mesh_id}"): {"unknown-mesh": _BY_PATH, "store-unavailable": _DELETING},
    ("post", "/v1/plan"): {"store-unavailable": _LISTING},
    ("post", "/v1/force-closure"): {"store-unavailable": _LISTING},
    ("post", "/v1/meshes"): {
        "invalid-input": {
            "detail": "format: the query parameter format says 'stl' but the file name "
            "'box.obj' says 'obj'; give one, or make them agree",
            "field": "format",
        }
    },
}

#: what each status code means, as the response description
_STATUS_TEXT = {
    400: "Malformed body: not JSON, not UTF-8, or a broken multipart form",
    401: "No token, or not one of this service's (only when `GRASP_API_TOKENS` is set)",
    403: "A read-only token on an operation that needs a read-write one, or another site's "
    "page (its `Origin` is not allowed)",
    404: "Unknown mesh id, or its stored file was damaged (upload it again)",
    408: "The body did not arrive within `GRASP_BODY_TIMEOUT_S` (the connection is closed)",
    409: "The built-in demo mesh cannot be deleted",
    413: "Body or mesh over the configured limits",
    415: "An upload's Content-Type is none of the documented ones",
    421: "The Host header is not a name of this service (`GRASP_ALLOWED_HOSTS`)",
    422: "Invalid values (the problem's `field` names the offending one)",
    429: "This client already has `GRASP_CLIENT_CONCURRENCY` requests waiting or running "
    "(retry after `Retry-After`)",
    503: "Overloaded, a worker died, shutting down (retry after `Retry-After`), or the mesh "
    "store is unavailable",
    504: "Past the request deadline",
    507: "The mesh store's disk is full: the mesh was not stored",
}


def responses(
    method: str, path: str, schema_ref: str, kinds: tuple[str, ...] | None = None
) -> dict[int | str, dict[str, Any]]:
    """OpenAPI responses of the problems operation ``method path`` can return (``kinds``, by
    default its entry in ``OPERATION_PROBLEMS``): one entry per status code, whose problem+json
    content refers to ``schema_ref`` and carries one named example per problem type."""
    out: dict[int | str, dict[str, Any]] = {}
    overrides = EXAMPLE_OVERRIDES.get((method, path), {})
    for kind in OPERATION_PROBLEMS[(method, path)] if kinds is None else kinds:
        p = PROBLEM_TYPES[kind]
        entry = out.setdefault(
            p.status,
            {
                "description": _STATUS_TEXT.get(p.status, p.title),
                "content": {PROBLEM: {"schema": {"$ref": schema_ref}, "examples": {}}},
            },
        )
        entry["content"][PROBLEM]["examples"][kind] = {
            "summary": p.title,
            "description": p.when,
            "value": p.example(**overrides.get(kind, {})),
        }
    return out


def markdown_table(full_uris: bool = True) -> str:
    """The problem types as a Markdown table: the service page's (docs/service/index.md, full
    ``type`` URIs), the API description's (``full_uris=False``: the last segment, after a
    sentence naming the base)."""
    rows = ["| type | status | when |", "|---|---|---|"]
    rows += [
        f"| `{p.uri if full_uris else p.kind}` | {p.status or 'any'} | {p.when} |"
        for p in PROBLEM_TYPES.values()
    ]
    return "\n".join(rows)


class ProblemError(HTTPException):
    """An error answered as problem+json: ``status``, ``title``, ``detail``, the offending
    ``field`` and the problem ``kind`` (a key of :data:`PROBLEM_TYPES`; by default the title in
    lower case with dashes)."""

    def __init__(
        self,
        status: int,
        title: str,
        detail: str,
        field: str | None = None,
        kind: str | None = None,
        errors: list[dict[str, Any]] | None = None,
        headers: Mapping[str, str] | None = None,
    ) -> None:
        super().__init__(
            status_code=status, detail=detail, headers=dict(headers) if headers else None
        )
        self.title = title
        self.field = field
        self.kind = kind or title.lower().replace(" ", "-")
        self.errors = errors

    def response(self) -> JSONResponse:
        """The problem+json answer (also an ASGI app: middleware can ``await`` it)."""
        return JSONResponse(
            self.document(), status_code=self.status_code, media_type=PROBLEM, headers=self.headers
        )

    def document(self) -> dict[str, Any]:
        """The problem+json body."""
        body: dict[str, Any] = {
            "type": TYPE_BASE + self.kind,
            "title": self.title,
            "status": self.status_code,
            "detail": str(self.detail),
            "field": self.field,
        }
        if self.errors is not None:
            body["errors"] = self.errors
        return body


def invalid_input(field: str, detail: str) -> ProblemError:
    """422 ``invalid-input`` naming ``field``; the detail reads ``"field: detail"``."""
    return ProblemError(
        422, "Invalid input", f"{field}: {detail}", field=field, kind="invalid-input"
    )


def unknown_mesh(mesh_id: str, field: str, hint: str = "") -> ProblemError:
    """404 ``unknown-mesh``: no stored mesh has id ``mesh_id`` (given as ``field``)."""
    return ProblemError(
        404, "Unknown mesh", f"no mesh with id {mesh_id!r}{hint}", field=field, kind="unknown-mesh"
    )


# -- from exceptions to problems ---------------------------------------------------------------

_RETRY = {"Retry-After": "1"}

#: The one table from an exception raised while answering a request to its problem. Job errors
#: come back from the worker pool rebuilt as the planner's own exceptions (service.jobs.rebuild),
#: so a planner error maps to the same problem whether it was raised here or in a worker. Each
#: type gets its own handler, so Starlette picks the most derived one (LimitError before
#: InputError); no bare ValueError here (pydantic and Starlette raise it).
EXCEPTION_PROBLEMS: tuple[tuple[type[Exception], Any], ...] = (
    (
        LimitError,
        lambda e: ProblemError(
            413, "Mesh too large", e.message, e.field or "mesh", kind="mesh-limit"
        ),
    ),
    (
        JobOutOfMemory,
        lambda e: ProblemError(413, "Mesh too large", str(e), "mesh", kind="mesh-limit"),
    ),
    (
        InputError,
        lambda e: ProblemError(422, "Invalid input", str(e), e.field, kind="invalid-input"),
    ),
    (SolverError, lambda e: ProblemError(500, "Internal error", str(e), kind="internal")),
    (JobCrashed, lambda e: ProblemError(500, "Internal error", str(e), kind="internal")),
    (PlannerError, lambda e: ProblemError(500, "Internal error", str(e), kind="internal")),
    (QueueFull, lambda e: ProblemError(503, "Overloaded", str(e), headers=_RETRY)),
    (
        DeadlineExceeded,
        lambda e: ProblemError(504, "Deadline exceeded", str(e), kind="deadline"),
    ),
    (
        WorkerDied,
        lambda e: ProblemError(503, "Worker died", f"{e}; it was replaced, retry", headers=_RETRY),
    ),
    (PoolClosed, lambda e: ProblemError(503, "Not ready", str(e))),
    (
        MeshTooLarge,
        lambda e: ProblemError(413, "Mesh too large", str(e), "mesh", kind="mesh-limit"),
    ),
    (StoreFull, lambda e: ProblemError(507, "Insufficient storage", str(e), kind="store-full")),
    (
        StoreUnavailable,
        lambda e: ProblemError(503, "Store unavailable", str(e), kind="store-unavailable"),
    ),
)


def problem_of(exc: BaseException) -> ProblemError | None:
    """The problem :data:`EXCEPTION_PROBLEMS` gives ``exc`` (its most derived listed type), or
    None if it lists none of its types."""
    makers = dict(EXCEPTION_PROBLEMS)
    for cls in type(exc).__mro__:
        if cls in makers:
            found: ProblemError = makers[cls](exc)
            return found
    return None


def field_of(loc: tuple[Any, ...]) -> str:
    """The problem ``field`` of a pydantic error location (``contacts[1].position``)."""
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


async def _validation(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    for e in exc.errors():
        if e.get("type") == "json_invalid":  # not a value problem: the body is unreadable
            ctx = e.get("ctx") or {}
            loc = tuple(e.get("loc", ()))
            where = f" at character {loc[1]}" if len(loc) == 2 else ""
            return ProblemError(
                400,
                "Malformed body",
                f"body: not valid JSON ({ctx.get('error', 'JSON decode error')}{where})",
                field="body",
                kind="malformed-body",
            ).response()
    return validation_problem(exc.errors()).response()


def validation_problem(pydantic_errors: Sequence[Any]) -> ProblemError:
    """The 422 ``validation`` problem of a request's pydantic errors (their locations start
    with ``body``, ``query`` or ``path``, as FastAPI gives them)."""
    errors = [
        {
            "field": field_of(tuple(e.get("loc", ()))),
            "message": str(e.get("msg", "")),
            "type": str(e.get("type", "")),
        }
        for e in pydantic_errors
    ]
    first = errors[0] if errors else {"field": "body", "message": "invalid request"}
    return ProblemError(
        422,
        "Invalid request",
        f"{first['field']}: {first['message']}",
        field=first["field"],
        kind="validation",
        errors=errors,
    )


async def _http_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, StarletteHTTPException)
    if isinstance(exc, ProblemError):
        return exc.response()
    if isinstance(exc.__cause__, ClientDisconnect):  # FastAPI's 400 for a JSON body cut short
        return await _client_closed(request, exc.__cause__)
    headers = getattr(exc, "headers", None)
    if exc.status_code == 400:  # the framework could not read the body (JSON or multipart)
        cause = exc.__cause__
        why = f"{type(cause).__name__}: {cause}" if cause is not None else str(exc.detail)
        return ProblemError(
            400,
            "Malformed body",
            f"body: cannot be read ({why})",
            field="body",
            kind="malformed-body",
            headers=headers,
        ).response()
    if exc.status_code == 404:
        return ProblemError(
            404, "Not found", str(exc.detail), kind="not-found", headers=headers
        ).response()
    if exc.status_code == 405:
        return ProblemError(
            405, "Method not allowed", str(exc.detail), kind="method-not-allowed", headers=headers
        ).response()
    return ProblemError(
        exc.status_code, "Error", str(exc.detail), kind="http-error", headers=headers
    ).response()


async def _client_closed(request: Request, exc: Exception) -> Response:
    """A client that hung up before its body was complete: one log line, status 499
    (:data:`service.disconnect.CLIENT_CLOSED`; not a 500 with a traceback: nothing failed but
    the client's connection). The answer goes nowhere; the request counter records it."""
    logger.info(
        "%s %s: the client closed the connection before its body was complete (status %d)",
        request.method if request.method in METHODS else "other",
        request.url.path,
        CLIENT_CLOSED,
    )
    return Response(status_code=CLIENT_CLOSED)


async def _mapped(request: Request, exc: Exception) -> JSONResponse:
    found = problem_of(exc)
    assert found is not None  # registered only for the types of EXCEPTION_PROBLEMS
    return found.response()


async def _crashed(request: Request, exc: Exception) -> JSONResponse:
    logger.exception("unhandled error on %s", request.url.path)
    return ProblemError(
        500, "Internal error", f"{type(exc).__name__}: the service failed", kind="internal"
    ).response()


def install(app: FastAPI) -> None:
    """Answer every error of ``app`` as problem+json: request validation, HTTP errors (and
    :class:`ProblemError`), the exceptions of :data:`EXCEPTION_PROBLEMS`, and any other
    exception as a logged 500; a client that hung up mid-body is a 499 (one log line)."""
    app.add_exception_handler(RequestValidationError, _validation)
    app.add_exception_handler(ClientDisconnect, _client_closed)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    for cls, _ in EXCEPTION_PROBLEMS:
        app.add_exception_handler(cls, _mapped)
    app.add_exception_handler(Exception, _crashed)
