"""Every problem type the service answers with (RFC 9457 ``application/problem+json``).

One table, used three ways: the OpenAPI document lists, per operation and status code, a real
example body of each problem that operation can return; the API description on ``/docs``
shows the table; the tests check that the service's error sites use only these types, with
these statuses and titles, and that each example is what the service really answers.

Plain data, below every face: :class:`ProblemError` is an ordinary exception, and the table of
:data:`EXCEPTION_PROBLEMS` maps the planner's, the worker pool's and the store's exceptions to
problems. No web framework here: the HTTP layer (:mod:`service.http.handlers`) turns a problem
into a response, and a batch run (:mod:`service.batch`) writes its document.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from planner import InputError, LimitError, PlannerError, SolverError
from service.runtime.failures import JobCrashed, JobOutOfMemory
from service.runtime.workers import DeadlineExceeded, PoolClosed, QueueFull, WorkerDied
from service.store.durable import MeshTooLarge, StoreFull, StoreUnavailable
from service.store.hands import MAX_BYTES, MAX_FILES, MAX_RATIO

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
            "unknown-hand",
            404,
            "Unknown hand",
            "`hand.id` (or the path's `hand_id`) names no stored hand: upload it first "
            "(`POST /v1/hands`); the built-in demo hand is `demo-hand`",
            "no hand with id '0123abcd' (upload it first)",
            "hand.id",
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
            "`DELETE /v1/meshes/demo` or `DELETE /v1/hands/demo-hand`: the built-in demo mesh "
            "and demo hand cannot be deleted",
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
            "archive-limit",
            413,
            "Archive too large",
            f"a hand's zip (`POST /v1/hands`) has more than {MAX_FILES} members, its members "
            f"expand to more than {MAX_BYTES} bytes in all (declared, or counted while they "
            f"are written), or one expands more than {MAX_RATIO} times: a zip bomb",
            "member 'meshes/palm.stl' expands 1073741824 bytes from 1042069: more than 200 "
            "times (a zip bomb?)",
            "body",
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
            "unsafe-archive",
            422,
            "Unsafe archive",
            "a hand's zip (`POST /v1/hands`) has a member that would be written outside the "
            "model's folder (a `..` component, an absolute path), a symbolic link or another "
            "special file, an encrypted member, or two members of one name: nothing of it is "
            "written",
            "member '../../etc/cron.d/x': '..' would leave the model's folder",
            "body",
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


class ProblemError(Exception):
    """An error answered as problem+json: ``status``, ``title``, ``detail``, the offending
    ``field``, the problem ``kind`` (a key of :data:`PROBLEM_TYPES`; by default the title in
    lower case with dashes), pydantic's ``errors`` for a ``validation`` problem and the
    ``headers`` of its answer (``Retry-After``, ``WWW-Authenticate``). Plain data: the HTTP layer
    (:mod:`service.http.handlers`) turns it into a response, a batch run into its document."""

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
        super().__init__(detail)
        self.status = status
        self.title = title
        self.detail = detail
        self.field = field
        self.kind = kind or title.lower().replace(" ", "-")
        self.errors = errors
        self.headers = dict(headers) if headers else None

    def document(self) -> dict[str, Any]:
        """The problem+json body."""
        body: dict[str, Any] = {
            "type": TYPE_BASE + self.kind,
            "title": self.title,
            "status": self.status,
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


def unknown_hand(hand_id: str, field: str, hint: str = "") -> ProblemError:
    """404 ``unknown-hand``: no stored hand has id ``hand_id`` (given as ``field``)."""
    return ProblemError(
        404, "Unknown hand", f"no hand with id {hand_id!r}{hint}", field=field, kind="unknown-hand"
    )


def unknown_mesh(mesh_id: str, field: str, hint: str = "") -> ProblemError:
    """404 ``unknown-mesh``: no stored mesh has id ``mesh_id`` (given as ``field``)."""
    return ProblemError(
        404, "Unknown mesh", f"no mesh with id {mesh_id!r}{hint}", field=field, kind="unknown-mesh"
    )


# -- from exceptions to problems ---------------------------------------------------------------

_RETRY = {"Retry-After": "1"}

#: The one table from an exception raised while answering a request to its problem. Job errors
#: come back from the worker pool rebuilt as the planner's own exceptions
#: (service.runtime.failures.rebuild), so a planner error maps to the same problem whether it
#: was raised here or in a worker. The HTTP layer gives each type its own handler, so Starlette
#: picks the most derived one (LimitError before InputError); no bare ValueError here (pydantic
#: and Starlette raise it).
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
