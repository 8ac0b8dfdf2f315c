"""Property-based tests of the live service against its own OpenAPI document (schemathesis 4).

Every operation of ``/openapi.json`` is exercised over real HTTP (``tests/live_server.py``) with
the schema's examples, deterministic coverage cases and a bounded number of generated requests,
positive and negative. Checked on every response: no 5xx, a documented status code, a documented
content type and a body that conforms to the documented schema.

Random bodies almost never name a mesh that exists, so a case hook (``flatmap_case``) swaps in,
for a good share of the generated requests, a *valid* mesh -- the built-in ``demo`` mesh, a box
uploaded beforehand, or a 0.1 m box given inline as arrays or as base64 STL -- with contacts on
that mesh: those requests reach the planner and must come back 200 or a documented 4xx. Uploads
get a valid box (binary STL raw, multipart or octet-stream with ``?format=stl``, OBJ, PLY, or an
STL mislabelled as OBJ) in a share of the cases, next to schemathesis's garbage bytes. The
planner's cost knobs (surface samples, bases, cone edges, top-k, contacts, obstacles, and the
synthesis's count, attempts and time budget) are capped at small values inside their valid
range, so the module runs in about 20 s on two cores.

The service bugs this run found (plain-JSON framework errors, a DELETE 409 documented without
problem+json, error bodies validated against no schema) are fixed and pinned by tests with the
exact request at the end of this module.
"""

from __future__ import annotations

import base64
import copy
import io
import json
import os
import zipfile
from collections import Counter
from collections.abc import Iterator
from typing import Any

import httpx2
import pytest
import schemathesis
import trimesh
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from live_server import LiveServer, shared_server
from schemathesis.checks import not_a_server_error
from schemathesis.core.result import Ok
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)
from schemathesis.transport.serialization import Binary

from planner import DEMO_HAND_FINGERS, DEMO_HAND_FREE, DEMO_HAND_JOINTS, DEMO_HAND_WRIST
from planner.geometry.objects import box602
from planner.hands import demo_hand_path
from service.http.app import create_app
from service.models import DEMO_FOURTH, DEMO_POSITIONS

# one pytest-xdist process, in file order: the last test reads what the fuzzing above saw
pytestmark = pytest.mark.xdist_group("test_schema")

PROBLEM = "application/problem+json"
CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
]
#: examples per operation (bench/fuzz.py raises it through the environment)
MAX_EXAMPLES = int(os.environ.get("GRASP_FUZZ_EXAMPLES", "40"))
SEED = 20240611

#: the raw upload media types the service accepts besides multipart; schemathesis only sends a
#: body whose media type has a serializer, so these get the binary (octet-stream) one
MESH_MEDIA_TYPES = ["model/stl", "model/obj", "application/ply"]
schemathesis.serializer.alias(MESH_MEDIA_TYPES, "application/octet-stream")
#: and the raw types of a hand upload (POST /v1/hands): a zip, or the URDF / MJCF file
HAND_MEDIA_TYPES = [
    "application/zip",
    "application/x-zip-compressed",
    "application/xml",
    "text/xml",
]
schemathesis.serializer.alias(HAND_MEDIA_TYPES, "application/octet-stream")

_BOX = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
BOX_VERTICES: list[list[float]] = [[float(x) for x in v] for v in _BOX.vertices]
BOX_FACES: list[list[int]] = [[int(i) for i in f] for f in _BOX.faces]


def _export(mesh: Any, file_type: str) -> bytes:
    data = mesh.export(file_type=file_type)
    return data.encode() if isinstance(data, str) else bytes(data)


#: the box as a small binary STL (12 triangles), OBJ text and binary PLY, and the 1200-triangle
#: STL of the box uploaded before the run
BOX_STL = _export(_BOX, "stl")
BOX_OBJ = _export(_BOX, "obj")
BOX_PLY = _export(_BOX, "ply")
BOX602_STL = _export(box602(), "stl")
#: points on four different faces of the 0.1 m cube centred at the origin
BOX_CONTACTS = [[-0.05, 0.01, 0.02], [0.05, -0.02, 0.01], [0.01, 0.03, -0.05], [-0.01, -0.05, 0.02]]

#: how each generated plan / force-closure body is used: as generated, or with a valid mesh and
#: contacts on it, or the demo hand placed on the demo mesh (the other fields stay as generated)
BODY_VARIANTS = ["generated", "generated", "demo", "demo", "uploaded", "arrays", "data", "hand"]
#: the demo hand's pose on the demo mesh (POST /v1/hands/{id}/shapes, ``hand`` of a plan)
DEMO_WRIST = {"position": list(DEMO_HAND_WRIST[0]), "quaternion": list(DEMO_HAND_WRIST[1])}
DEMO_URDF = demo_hand_path("urdf").read_bytes()
#: uploads of POST /v1/hands: as generated, the demo hand's URDF raw or multipart, or zipped
HAND_UPLOAD_VARIANTS = ["generated", "generated", "urdf-raw", "urdf-multipart", "zip"]
UPLOAD_VARIANTS = [
    "generated",
    "generated",
    "generated",
    "stl-raw",
    "stl-multipart",
    "stl-octet-stream",
    "obj-raw",
    "ply-raw",
    "stl-as-obj",
]

#: (generated responses, per operation label and status) of the schemathesis run, checked below
OUTCOMES: Counter[tuple[str, int]] = Counter()
#: the first request (as curl) that got each (operation, status), for failure messages
FIRST_REQUEST: dict[tuple[str, int], str] = {}

#: cheap upper bounds for the planner's cost knobs (each value stays inside its valid range)
_COST_CAPS = {
    "top_k": (1000, 10),
    "cone_edges": (64, 12),
    "count": (100, 2),
    "attempts": (100_000, 2),
}
#: knobs that take any number, capped whether integral or not
_FLOAT_CAPS = {"time_budget_s": (3600.0, 0.1)}
_NESTED_CAPS = {"candidates": ("count", 200_000, 300), "bases": ("count", 100_000, 40)}


def _capped(value: object, limit: int, cap: int) -> object:
    """``cap`` (of the same type) for an integral ``value`` in ``(cap, limit]`` (pydantic takes
    ``53.0`` for an int), else ``value`` unchanged."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return value
    if float(value).is_integer() and cap < value <= limit:
        return type(value)(cap)
    return value


#: what a generated synthesis body gets when it leaves these out (their defaults take seconds)
_GRASPS_DEFAULTS = {"count": 2, "attempts": 2, "time_budget_s": 0.1}


def bounded_cost(body: Any, path: str = "") -> Any:
    """``body`` with the planner's cost knobs capped, leaving invalid values (the negative
    cases) untouched so they stay invalid. (``cone_edges`` 53 alone takes 31 s on the demo
    mesh: past the default 30 s deadline.)"""
    if not isinstance(body, dict):
        return body
    out = dict(body)
    if path == "/v1/grasps":
        out = {**_GRASPS_DEFAULTS, **out}
    for key, (limit, cap) in _COST_CAPS.items():
        if key in out:
            out[key] = _capped(out[key], limit, cap)
    for key, (flimit, fcap) in _FLOAT_CAPS.items():
        value = out.get(key)
        if (
            isinstance(value, int | float)
            and not isinstance(value, bool)
            and fcap < value <= flimit
        ):
            out[key] = fcap
    for key, (inner, limit, cap) in _NESTED_CAPS.items():
        sub = out.get(key)
        if isinstance(sub, dict) and inner in sub:
            out[key] = {**sub, inner: _capped(sub[inner], limit, cap)}
    contacts = out.get("contacts")
    if isinstance(contacts, list) and 8 < len(contacts) <= 64:
        out["contacts"] = contacts[:8]
    obstacles = out.get("obstacles")
    if isinstance(obstacles, list) and 4 < len(obstacles) <= 64:
        out["obstacles"] = obstacles[:4]
    directions = out.get("directions")  # (POST /v1/forces: a payload block each)
    if isinstance(directions, list) and 26 < len(directions) <= 1000:
        out["directions"] = directions[:26]
    return out


def with_valid_mesh(body: Any, variant: str, path: str, uploaded_id: str) -> Any:
    """``body`` with a valid mesh and contacts on it (``variant``), or as is."""
    if variant == "generated" or not isinstance(body, dict):
        return body
    out = copy.deepcopy(body)
    fourth = path in ("/v1/force-closure", "/v1/forces")
    if path == "/v1/forces" and variant == "hand":  # (contacts only: the demo mesh's)
        variant = "demo"
    if path == "/v1/grasps":  # no contacts: the mesh alone, or the demo hand's on the demo
        if variant == "hand":
            out["mesh"] = {"id": "demo"}
            out["hand"] = {"id": "demo-hand"}
            out.pop("finger", None)  # (the links are the fingers, and their number the hand's)
            out.pop("fingers", None)
            return out
        out["mesh"] = {
            "demo": {"id": "demo"},
            "uploaded": {"id": uploaded_id},
            "arrays": {"vertices": BOX_VERTICES, "faces": BOX_FACES, "units": "m"},
            "data": {"data": base64.b64encode(BOX_STL).decode(), "format": "stl"},
        }[variant]
        return out
    if variant == "hand":
        out["mesh"] = {"id": "demo"}
        out.pop("contacts", None)
        out.pop("finger", None)
        hand: dict[str, Any] = {"id": "demo-hand", "wrist": DEMO_WRIST, "joints": DEMO_HAND_JOINTS}
        if fourth:
            hand["touching"] = list(DEMO_HAND_FINGERS)
        else:
            hand["finger"] = DEMO_HAND_FREE
        out["hand"] = hand
        return out
    if variant == "demo":
        out["mesh"] = {"id": "demo"}
        positions = [*DEMO_POSITIONS, DEMO_FOURTH] if fourth else list(DEMO_POSITIONS)
    else:
        if variant == "uploaded":
            out["mesh"] = {"id": uploaded_id}
        elif variant == "arrays":
            out["mesh"] = {"vertices": BOX_VERTICES, "faces": BOX_FACES, "units": "m"}
        else:
            out["mesh"] = {"data": base64.b64encode(BOX_STL).decode(), "format": "stl"}
        positions = BOX_CONTACTS if fourth else BOX_CONTACTS[:3]
    out["contacts"] = [{"position": list(p)} for p in positions]
    if path == "/v1/forces" and out.get("load") is None and out.get("wrench") is None:
        out["load"] = {"mass_kg": 0.3}  # (exactly one of them: without, only 422s)
    return out


def _demo_zip() -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("hand/demo_hand.urdf", DEMO_URDF)
    return buf.getvalue()


def with_hand_upload(case: schemathesis.Case, variant: str) -> schemathesis.Case:
    """The demo hand's URDF (raw, multipart) or a zip of it, or the generated case as is."""
    if variant == "generated":
        return case
    case.query = {}
    if variant == "urdf-raw":
        case.media_type, case.body = "application/xml", Binary(DEMO_URDF)
    elif variant == "zip":
        case.media_type, case.body = "application/zip", Binary(_demo_zip())
    else:
        case.media_type = "multipart/form-data"
        case.body = {"file": Binary(DEMO_URDF)}
    return case


def with_upload(case: schemathesis.Case, variant: str) -> schemathesis.Case:
    """A valid box upload (STL raw, multipart or octet-stream with ``?format=``, OBJ, PLY), an
    STL sent as OBJ, or the generated case as is."""
    if variant == "generated":
        return case
    query = {k: v for k, v in (case.query or {}).items() if k != "format"}
    raw = {
        "stl-raw": ("model/stl", BOX_STL),
        "obj-raw": ("model/obj", BOX_OBJ),
        "ply-raw": ("application/ply", BOX_PLY),
        "stl-as-obj": ("model/obj", BOX_STL),  # a lying content type: a 4xx, never a 5xx
    }
    if variant in raw:
        case.media_type, data = raw[variant]
        case.body = Binary(data)
    elif variant == "stl-octet-stream":
        case.media_type = "application/octet-stream"
        case.body = Binary(BOX_STL)
        query["format"] = "stl"
    else:
        case.media_type = "multipart/form-data"
        case.body = {"file": Binary(BOX_STL), "format": "stl"}
    query.pop("units", None)  # mm or cm would shrink the box below the planner's tolerances
    case.query = query
    return case


#: set by the ``uploaded_id`` fixture before any case is drawn (the hooks read it): the box602
#: mesh the plans use, and a small box that DELETE may remove
STATE: dict[str, str] = {
    "uploaded_id": "not-uploaded",
    "scratch_id": "not-uploaded",
    "hand_id": "not-uploaded",
}


def register_hooks(schema: Any) -> None:
    """Schema-scoped hooks (they do not touch other schemathesis users in the process)."""

    @schema.hook
    def flatmap_case(context: schemathesis.HookContext, case: schemathesis.Case) -> Any:
        op = context.operation
        path = op.path if op is not None else ""
        method = op.method.upper() if op is not None else ""
        uploaded_id = STATE["uploaded_id"]
        if path in ("/v1/plan", "/v1/force-closure", "/v1/grasps", "/v1/forces"):

            def body_variant(variant: str) -> schemathesis.Case:
                case.body = with_valid_mesh(case.body, variant, path, uploaded_id)
                return case

            return st.sampled_from(BODY_VARIANTS).map(body_variant)
        if path == "/v1/meshes" and method == "POST":
            return st.sampled_from(UPLOAD_VARIANTS).map(lambda v: with_upload(case, v))
        if path == "/v1/hands" and method == "POST":
            return st.sampled_from(HAND_UPLOAD_VARIANTS).map(lambda v: with_hand_upload(case, v))
        if path in ("/v1/hands/{hand_id}", "/v1/hands/{hand_id}/shapes"):
            hand_ids = ["generated", "demo-hand", "demo-hand", STATE["hand_id"]]

            def hand_variant(choice: str) -> schemathesis.Case:
                if choice != "generated":
                    case.path_parameters = {**(case.path_parameters or {}), "hand_id": choice}
                    if path.endswith("/shapes") and isinstance(case.body, dict):
                        case.body = {**case.body, "wrist": DEMO_WRIST}
                return case

            return st.sampled_from(hand_ids).map(hand_variant)
        if path in ("/v1/meshes/{mesh_id}", "/v1/meshes/{mesh_id}/geometry"):
            # an existing mesh now and then (DELETE removes the scratch mesh, not the planned one)
            ids = ["generated", "generated", "demo", STATE["scratch_id"]]
            if method == "GET":
                ids.append(uploaded_id)

            def path_variant(choice: str) -> schemathesis.Case:
                if choice != "generated":
                    case.path_parameters = {**(case.path_parameters or {}), "mesh_id": choice}
                return case

            return st.sampled_from(ids).map(path_variant)
        return st.just(case)


def _config() -> schemathesis.Config:
    return schemathesis.Config.from_dict(
        {
            "seed": SEED,
            "request-timeout": 60,
            "generation": {
                "mode": "all",
                "max-examples": MAX_EXAMPLES,
                "deterministic": True,
                "database": "none",
            },
            "phases": {
                "examples": {"enabled": True},
                "coverage": {"enabled": True},
                "fuzzing": {"enabled": True},
                "stateful": {"enabled": False},
            },
        }
    )


#: the document the app serves, built in-process (no server is needed to collect the tests);
#: ``test_live_document_is_the_one_tested`` checks the live server serves the same one
DOCUMENT: dict[str, Any] = create_app().openapi()
schema = schemathesis.openapi.from_dict(copy.deepcopy(DOCUMENT), config=_config())
register_hooks(schema)


# ------------------------------------------------------------------------------------ fixtures


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with shared_server(log_dir=tmp_path_factory.mktemp("server")) as live:
        yield live


def _upload(server: LiveServer, stl: bytes) -> str:
    r = httpx2.post(
        server.base_url + "/v1/meshes",
        content=stl,
        headers={"content-type": "model/stl"},
        timeout=60.0,
    )
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


@pytest.fixture(scope="module")
def uploaded_id(server: LiveServer) -> str:
    STATE["scratch_id"] = _upload(server, BOX_STL)
    STATE["uploaded_id"] = _upload(server, BOX602_STL)
    r = httpx2.post(
        server.base_url + "/v1/hands",
        content=DEMO_URDF,
        headers={"content-type": "application/xml"},
        timeout=60.0,
    )
    assert r.status_code == 201, r.text
    STATE["hand_id"] = str(r.json()["id"])
    return STATE["uploaded_id"]


@pytest.fixture(scope="module")
def api_schema(server: LiveServer) -> Any:
    """The live server's document, loaded by schemathesis over HTTP."""
    return schemathesis.openapi.from_url(server.base_url + "/openapi.json", config=_config())


@pytest.fixture(scope="module")
def openapi(server: LiveServer) -> dict[str, Any]:
    r = httpx2.get(server.base_url + "/openapi.json", timeout=30.0)
    assert r.status_code == 200
    document: dict[str, Any] = r.json()
    return document


# --------------------------------------------------------------------------- the property test


@settings(
    max_examples=MAX_EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@schema.parametrize()
def test_api_conforms_to_its_schema(
    case: schemathesis.Case, server: LiveServer, uploaded_id: str
) -> None:
    case.body = bounded_cost(case.body, case.operation.path)
    response = case.call_and_validate(base_url=server.base_url, checks=CHECKS)
    key = (case.operation.label, response.status_code)
    OUTCOMES[key] += 1
    FIRST_REQUEST.setdefault(key, case.as_curl_command(base_url=server.base_url))


def test_generated_requests_reached_the_planner() -> None:
    """The hooks work: generated plan and force-closure requests got 200s (they reached the
    planner with a valid mesh), uploads got 201s and a stored mesh was found."""
    if not OUTCOMES:
        pytest.skip("the schemathesis run did not run in this session")
    report = os.environ.get("GRASP_FUZZ_REPORT")
    if report:  # for bench/fuzz.py
        rows = [[label, status, n] for (label, status), n in sorted(OUTCOMES.items())]
        with open(report, "w") as f:
            json.dump(rows, f)
    for label, ok in [
        ("POST /v1/plan", 200),
        ("POST /v1/force-closure", 200),
        ("POST /v1/grasps", 200),
        ("POST /v1/forces", 200),
        ("POST /v1/meshes", 201),
        ("GET /v1/meshes/{mesh_id}", 200),
        ("GET /v1/meshes/{mesh_id}/geometry", 200),
        ("POST /v1/hands", 201),
        ("GET /v1/hands/{hand_id}", 200),
        ("POST /v1/hands/{hand_id}/shapes", 200),
    ]:
        got = {status: n for (lab, status), n in OUTCOMES.items() if lab == label}
        assert got.get(ok, 0) >= 1, f"{label}: no {ok} among {got}"
        assert any(400 <= s < 500 for s in got), f"{label}: no 4xx among {got}"
    listed = {status: n for (lab, status), n in OUTCOMES.items() if lab == "GET /v1/meshes"}
    assert listed.get(200, 0) >= 1, f"GET /v1/meshes: no 200 among {listed}"


# ------------------------------------------------------------------------- the document itself


def test_openapi_document_loads(api_schema: Any) -> None:
    """schemathesis loads the document, and every operation in it builds without errors."""
    api_schema.validate()
    errors, labels = [], []
    for result in api_schema.get_all_operations():
        if isinstance(result, Ok):
            labels.append(result.ok().label)
        else:
            errors.append(repr(result.err()))
    assert not errors, errors
    assert set(labels) >= {
        "GET /healthz",
        "GET /readyz",
        "GET /metrics",
        "POST /v1/meshes",
        "GET /v1/meshes",
        "GET /v1/meshes/{mesh_id}",
        "GET /v1/meshes/{mesh_id}/geometry",
        "DELETE /v1/meshes/{mesh_id}",
        "POST /v1/plan",
        "POST /v1/force-closure",
        "POST /v1/grasps",
        "POST /v1/forces",
        "POST /v1/hands",
        "GET /v1/hands",
        "GET /v1/hands/{hand_id}",
        "DELETE /v1/hands/{hand_id}",
        "POST /v1/hands/{hand_id}/shapes",
    }, labels


#: the 4xx answers each operation that takes input can give (service/http/app.py)
EXPECTED_4XX: dict[tuple[str, str], set[int]] = {
    ("post", "/v1/meshes"): {400, 413, 422},
    ("get", "/v1/meshes/{mesh_id}"): {404},
    ("get", "/v1/meshes/{mesh_id}/geometry"): {404},
    ("delete", "/v1/meshes/{mesh_id}"): {404, 409},
    ("post", "/v1/plan"): {400, 404, 413, 422},
    ("post", "/v1/force-closure"): {400, 404, 413, 422},
    ("post", "/v1/grasps"): {400, 404, 413, 422},
    ("post", "/v1/forces"): {400, 404, 413, 422},
    ("post", "/v1/hands"): {400, 413, 415, 422},
    ("get", "/v1/hands/{hand_id}"): {404},
    ("delete", "/v1/hands/{hand_id}"): {404, 409},
    ("post", "/v1/hands/{hand_id}/shapes"): {400, 404, 413, 422},
}


def _operations(document: dict[str, Any]) -> Iterator[tuple[str, str, dict[str, Any]]]:
    for path, item in document["paths"].items():
        for method, op in item.items():
            if method in ("get", "put", "post", "delete", "patch", "head", "options"):
                yield method, path, op


def test_every_operation_with_input_is_listed(openapi: dict[str, Any]) -> None:
    with_input = {
        (m, p) for m, p, op in _operations(openapi) if op.get("parameters") or op.get("requestBody")
    }
    assert with_input == set(EXPECTED_4XX)


@pytest.mark.parametrize(("method", "path"), sorted(EXPECTED_4XX))
def test_operation_declares_its_4xx_problems(
    openapi: dict[str, Any], method: str, path: str
) -> None:
    responses = openapi["paths"][path][method]["responses"]
    declared = {int(code) for code in responses if code.isdigit() and 400 <= int(code) < 500}
    assert EXPECTED_4XX[(method, path)] <= declared, (
        f"{method.upper()} {path}: missing {EXPECTED_4XX[(method, path)] - declared}"
    )
    if openapi["paths"][path][method].get("requestBody"):
        assert {"503", "504"} <= set(responses), f"{method.upper()} {path}: {sorted(responses)}"


@pytest.mark.parametrize(
    ("method", "path"),
    [pytest.param(m, p) for m, p in sorted(EXPECTED_4XX)],
)
def test_error_responses_are_documented_as_problem_json(
    openapi: dict[str, Any], method: str, path: str
) -> None:
    """Every 4xx and 5xx the operation documents lists application/problem+json, the media type
    the service answers errors with."""
    responses = openapi["paths"][path][method]["responses"]
    missing = [
        code
        for code, spec in responses.items()
        if code.isdigit() and int(code) >= 400 and PROBLEM not in spec.get("content", {})
    ]
    assert not missing, f"{method.upper()} {path}: {missing} lack {PROBLEM}"


def test_problem_json_declares_the_problem_schema(openapi: dict[str, Any]) -> None:
    ref = "#/components/schemas/Problem"
    bare = [
        f"{method.upper()} {path} {code}"
        for method, path, op in _operations(openapi)
        for code, spec in op["responses"].items()
        if PROBLEM in spec.get("content", {})
        and spec["content"][PROBLEM].get("schema", {}).get("$ref") != ref
    ]
    assert not bare, bare


def test_delete_demo_conforms(api_schema: Any) -> None:
    """The exact failing request: ``DELETE /v1/meshes/demo`` (409, application/problem+json)."""
    case = api_schema["/v1/meshes/{mesh_id}"]["DELETE"].Case(path_parameters={"mesh_id": "demo"})
    case.call_and_validate(checks=CHECKS)


def test_live_document_is_the_one_tested(openapi: dict[str, Any]) -> None:
    assert openapi == DOCUMENT


@pytest.mark.parametrize("path", ["/v1/plan", "/v1/force-closure", "/v1/grasps", "/v1/forces"])
def test_undecodable_json_body_is_a_documented_problem(server: LiveServer, path: str) -> None:
    """The exact request schemathesis found: ``curl -X POST -H 'Content-Type: application/json'
    --data-binary $'\\xa0v' {base}/v1/plan`` answers 400 {"detail": "There was an error parsing
    the body"} (application/json)."""
    r = httpx2.post(
        server.base_url + path,
        content=b"\xa0v",
        headers={"content-type": "application/json"},
        timeout=30.0,
    )
    documented = {int(c) for c in DOCUMENT["paths"][path]["post"]["responses"] if c.isdigit()}
    assert r.status_code in documented, f"{r.status_code} {r.text}"
    assert r.headers["content-type"].startswith(PROBLEM), r.headers["content-type"]


@pytest.mark.parametrize(
    ("method", "path", "content_type", "content"),
    [
        ("GET", "/no-such-path", None, b""),
        ("PUT", "/v1/plan", None, b""),
        # request.form() refusing the body (starlette's HTTPException 400, undocumented)
        ("POST", "/v1/meshes?format=stl", "multipart/form-data", b""),
        (
            "POST",
            "/v1/meshes",
            "multipart/form-data; boundary=xyz",
            b"".join(
                b'--xyz\r\nContent-Disposition: form-data; name="file"; filename="%d.stl"\r\n\r\n'
                b"x\r\n" % i
                for i in range(2)
            )
            + b"--xyz--\r\n",
        ),
    ],
    ids=["unknown-path", "wrong-method", "multipart-no-boundary", "multipart-two-files"],
)
def test_framework_errors_are_problem_json(
    server: LiveServer, method: str, path: str, content_type: str | None, content: bytes
) -> None:
    headers = {"content-type": content_type} if content_type else {}
    r = httpx2.request(
        method, server.base_url + path, content=content, headers=headers, timeout=30.0
    )
    assert 400 <= r.status_code < 500, r.text
    assert r.headers["content-type"].startswith(PROBLEM), f"{r.headers['content-type']} {r.text}"
    op = DOCUMENT["paths"].get(path.split("?")[0], {}).get(method.lower())
    if op is not None:
        assert str(r.status_code) in op["responses"], f"{r.status_code} undocumented: {r.text}"
