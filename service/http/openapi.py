"""The OpenAPI ``responses`` of the problems each operation can answer, built from the problem
catalogue's data (:data:`service.problems.PROBLEM_TYPES`): one entry per status code, with a
real example body of each problem type.
"""

from __future__ import annotations

from typing import Any

from service.problems import PROBLEM, PROBLEM_TYPES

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
    may not make it (403 ``read-only-token``; enforced by :mod:`service.http.access`, documented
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
    method 403 for another site's Origin (:mod:`service.http.guard`)."""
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
