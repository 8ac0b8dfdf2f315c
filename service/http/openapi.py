"""The OpenAPI ``responses`` of the problems each operation can answer, built from the problem
catalogue's data (:data:`service.problems.PROBLEM_TYPES`): one entry per status code, with a
real example body of each problem type.

Each route declares its own problems where it is declared (``responses=responses(kinds,
overrides)``); the problems of access control (a token, the Host header, the client's cap, a
read-only token on a route that declares :func:`service.http.access.require_write`) are added
to every ``/v1`` operation by :func:`document`, so no path is written twice.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from typing import Any

from fastapi.encoders import jsonable_encoder
from fastapi.routing import APIRoute

from service.problems import PROBLEM, PROBLEM_TYPES, SCHEMA_REF

#: the problems a JSON request that names a mesh and runs the planner can answer with
PLANNING = (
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
#: methods that may change something: another site's page may not send them (service.http.guard)
UNSAFE_METHODS = ("POST", "PUT", "PATCH", "DELETE")

#: where an operation's example differs from the type's (the mesh id is in the path there)
BY_PATH = {"detail": "no mesh with id '0123abcd'", "field": "mesh_id"}
DAMAGED_BY_PATH = {"field": "mesh_id"}
LISTING = {"detail": "the mesh store cannot be read (Not a directory)"}
NOT_REGULAR = {
    "detail": "the mesh store cannot be read (the file of this mesh is a FIFO, not a regular file)"
}
DELETING = {"detail": "the mesh store cannot be written (Not a directory)"}

#: what each status code means, as the response description
_STATUS_TEXT = {
    400: "Malformed body: not JSON, not UTF-8, or a broken multipart form",
    401: "No token, or not one of this service's (only when `GRASP_API_TOKENS` is set)",
    403: "A read-only token on an operation that needs a read-write one, or another site's "
    "page (its `Origin` is not allowed)",
    404: "Unknown mesh or hand id, or a mesh's stored file was damaged (upload it again)",
    408: "The body did not arrive within `GRASP_BODY_TIMEOUT_S` (the connection is closed)",
    409: "The built-in demo mesh or demo hand cannot be deleted",
    413: "Body, mesh or hand archive over the configured limits",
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
    kinds: Iterable[str],
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
    schema_ref: str = SCHEMA_REF,
) -> dict[int | str, dict[str, Any]]:
    """OpenAPI responses of the problem types ``kinds``: one entry per status code, whose
    problem+json content refers to ``schema_ref`` and carries one named example per problem
    type (the type's own, updated by ``overrides[kind]`` where the operation's differs)."""
    out: dict[int | str, dict[str, Any]] = {}
    for kind in kinds:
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
            "value": p.example(**(overrides or {}).get(kind, {})),
        }
    return out


def declared_kinds(route: APIRoute) -> tuple[str, ...]:
    """The problem types ``route`` declares in its ``responses`` (by :func:`responses`)."""
    out: list[str] = []
    for entry in route.responses.values():
        out += entry.get("content", {}).get(PROBLEM, {}).get("examples", {})
    return tuple(out)


def access_kinds(method: str, path: str, write: bool) -> tuple[str, ...]:
    """The problems of access control an operation can answer: every ``/v1`` operation 401 (no
    or a wrong token, when the service has tokens), 421 (a Host header that is not the
    service's) and 429 (the client's cap); one that changes the mesh store (``write``) also 403
    (read-only token), and one with a state-changing method 403 for another site's Origin
    (:mod:`service.http.guard`)."""
    if not path.startswith("/v1/"):
        return ()
    read_only = ("read-only-token",) if write else ()
    cross = ("cors-refused",) if method.upper() in UNSAFE_METHODS else ()
    return ("unauthorized", *read_only, *cross, "host-not-allowed", "client-limit")


def api_routes(routes: Iterable[Any]) -> Iterator[APIRoute]:
    """The API routes of ``routes``, those of included routers too (the app includes its
    routers as they are, without a prefix or dependencies of its own)."""
    for route in routes:
        inner = getattr(route, "original_router", None)  # an included APIRouter
        if inner is not None:
            yield from api_routes(inner.routes)
        elif isinstance(route, APIRoute):
            yield route


def operations(routes: Iterable[Any]) -> dict[tuple[str, str], APIRoute]:
    """Every documented operation of ``routes`` (lower-case method, path template): its
    route."""
    return {
        (method.lower(), route.path): route
        for route in api_routes(routes)
        if route.include_in_schema
        for method in sorted(route.methods or ())
    }


def document(doc: dict[str, Any], routes: Iterable[Any], writes: set[tuple[str, str]]) -> None:
    """Complete the generated document ``doc`` of ``routes``: FastAPI's plain-JSON 422 becomes
    the ``validation`` problem on an operation that declares no problems of its own (one that
    does lists what it can answer: the mesh routes' string ids cannot fail validation), and
    every ``/v1`` operation gets the problems of access (:func:`access_kinds`; ``writes``: the
    operations that need a read-write token)."""
    for (method, path), route in operations(routes).items():
        op = doc["paths"][path][method]
        default = op.get("responses", {}).get("422", {})
        if default.get("description") == "Validation Error":
            if declared_kinds(route):
                del op["responses"]["422"]
            else:
                op["responses"]["422"] = responses(("validation",))[422]
        # as FastAPI writes a route's own responses into the document: without None values
        extra = jsonable_encoder(
            responses(access_kinds(method, path, (method, path) in writes)), exclude_none=True
        )
        for status, entry in extra.items():
            known = op["responses"].setdefault(str(status), entry)
            if known is not entry:  # the operation's own problems of that status, and these
                known["content"][PROBLEM]["examples"].update(entry["content"][PROBLEM]["examples"])


def operation_problems(
    routes: Iterable[Any], writes: set[tuple[str, str]]
) -> dict[tuple[str, str], tuple[str, ...]]:
    """Per operation of ``routes`` that declares problems, every problem type it documents:
    its own, then those of access."""
    return {
        (method, path): (*kinds, *access_kinds(method, path, (method, path) in writes))
        for (method, path), route in operations(routes).items()
        if (kinds := declared_kinds(route))
    }
