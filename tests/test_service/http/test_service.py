"""The REST service through TestClient: every endpoint and every error status."""

from __future__ import annotations

import base64
import gc
import json

import numpy as np
import pytest
from fastapi.testclient import TestClient
from pool_jobs import TABLE, Gate, plan_gate

from planner.geometry.objects import box602, torus1225
from service.cli import main as cli_main
from service.http.app import create_app
from service.models import ForceClosureRequest, MeshOut, PlanRequest, PlanResponse
from service.settings import Settings

PLAN = PlanRequest.model_config["json_schema_extra"]["examples"][0]  # type: ignore[index]
FC = ForceClosureRequest.model_config["json_schema_extra"]["examples"][0]  # type: ignore[index]
BOX_CONTACTS = [
    {"position": [-0.05, 0.01, 0.02]},
    {"position": [0.05, -0.02, 0.01]},
    {"position": [0.01, 0.03, -0.05]},
]


def _client(**settings: object) -> TestClient:
    return TestClient(create_app(Settings(**settings), job_table=TABLE))  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def client():  # type: ignore[no-untyped-def]
    with _client(pool_size=2) as c:
        yield c


@pytest.fixture(scope="module")
def box_stl() -> bytes:
    return bytes(box602().export(file_type="stl"))


def _problem(r, status: int, field: str | None = None) -> dict:  # type: ignore[no-untyped-def]
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert body["status"] == status and body["title"] and body["detail"] and body["type"]
    if field is not None:  # "mesh" also matches "mesh.faces" (the planner's finer name)
        assert body["field"] == field or body["field"].startswith(field + "."), body
    return dict(body)


# ---------------------------------------------------------------- health, docs, metrics


def test_the_start_freezes_its_objects_for_the_collector_and_the_stop_thaws_them() -> None:
    """A full collection walked every object of the start (50-85 ms of a stalled event loop,
    docs/reliability.md): once ready they are frozen; after the stop nothing stays frozen."""
    before = gc.get_freeze_count()
    with _client(pool_size=1, preload_demo=False) as c:
        assert c.get("/readyz").status_code == 200
        frozen = gc.get_freeze_count()
        assert frozen > before + 10_000, (before, frozen)  # the imports and the app, at least
    assert gc.get_freeze_count() == 0


def test_health_ready_metrics(client) -> None:  # type: ignore[no-untyped-def]
    assert client.get("/healthz").json() == {"status": "ok"}
    assert client.get("/readyz").json() == {"status": "ready"}
    client.post("/v1/plan", json=PLAN)
    text = client.get("/metrics").text
    for name in (
        "grasp_requests_total",
        "grasp_request_seconds_bucket",
        'grasp_plan_stage_seconds_bucket{le="0.005",stage="force_closure"}',
        "grasp_pool_busy",
        "grasp_mesh_cache_bytes",
    ):
        assert name in text
    assert 'route="/v1/plan",status="200"' in text


def test_readyz_is_503_while_draining(client) -> None:  # type: ignore[no-untyped-def]
    app = client.app
    app.state.draining = True
    try:
        assert client.get("/readyz").status_code == 503
        assert client.get("/healthz").status_code == 200
        # a request that reached the app while draining still runs (uvicorn stops accepting)
        assert client.post("/v1/plan", json=PLAN).status_code == 200
    finally:
        app.state.draining = False
    assert client.get("/readyz").status_code == 200


def test_docs_are_served_locally_and_examples_are_in_the_schema(client) -> None:  # type: ignore[no-untyped-def]
    """The page's assets answer here; that the page renders is tested in a browser
    (tests/test_service/http/test_docs_page.py)."""
    html = client.get("/docs").text
    assert "/static/swagger/swagger-ui-bundle.js" in html and "cdn" not in html
    assert client.get("/static/swagger/swagger-ui-bundle.js").status_code == 200
    assert client.get("/static/swagger/swagger-ui.css").status_code == 200
    schema = client.get("/openapi.json").json()
    comps = schema["components"]["schemas"]
    assert comps["PlanRequest"]["examples"][0]["mesh"] == {"id": "demo"}
    assert comps["ForceClosureRequest"]["examples"][0]["mesh"] == {"id": "demo"}
    for path in ("/v1/plan", "/v1/force-closure"):
        responses = schema["paths"][path]["post"]["responses"]
        assert {"404", "413", "422", "503", "504"} <= set(responses)


# ---------------------------------------------------------------- meshes


def test_upload_raw_multipart_and_same_id(client, box_stl) -> None:  # type: ignore[no-untyped-def]
    raw = client.post("/v1/meshes", content=box_stl, headers={"content-type": "model/stl"})
    assert raw.status_code == 201, raw.text
    doc = MeshOut.model_validate(raw.json())
    assert doc.faces == 1200 and doc.watertight and abs(doc.volume - 1e-3) < 1e-9
    multi = client.post("/v1/meshes", files={"file": ("box.STL", box_stl)})
    assert multi.status_code == 201 and multi.json()["id"] == doc.id
    field = client.post("/v1/meshes", files={"file": ("blob", box_stl)}, data={"format": "stl"})
    assert field.status_code == 201 and field.json()["id"] == doc.id
    query = client.post(
        "/v1/meshes?format=stl",
        content=box_stl,
        headers={"content-type": "application/octet-stream"},
    )
    assert query.json()["id"] == doc.id
    # same mesh as an OBJ file: same cleaned arrays, same id
    obj = box602().export(file_type="obj")
    as_obj = client.post("/v1/meshes", content=obj, headers={"content-type": "model/obj"})
    assert as_obj.status_code == 201
    got = client.get(f"/v1/meshes/{doc.id}")
    assert got.status_code == 200 and got.json() == raw.json()
    mm = client.post("/v1/meshes?units=mm", content=box_stl, headers={"content-type": "model/stl"})
    assert mm.status_code == 201 and mm.json()["id"] != doc.id
    assert np.allclose(mm.json()["extents"], 1e-4, rtol=1e-6)


def test_upload_format_comes_from_the_file_name_unless_given(client, box_stl) -> None:  # type: ignore[no-untyped-def]
    """What a browser form sends: the file alone. Its name tells the format; nothing
    preselected overrides it (an OBJ once came back as "binary STL size mismatch")."""
    obj = box602().export(file_type="obj")
    raw = client.post("/v1/meshes", content=obj, headers={"content-type": "model/obj"}).json()
    for name in ("box.obj", "BOX.OBJ", "scans/box.v2.obj"):
        r = client.post("/v1/meshes", files={"file": (name, obj)})
        assert r.status_code == 201 and r.json()["id"] == raw["id"], r.text
    for explicit in ({"params": {"format": "obj"}}, {"data": {"format": "obj"}}):
        r = client.post("/v1/meshes", files={"file": ("box.obj", obj)}, **explicit)
        assert r.status_code == 201 and r.json()["id"] == raw["id"], r.text
    r = client.post("/v1/meshes", files={"file": ("scan.dat", obj)}, params={"format": "obj"})
    assert r.status_code == 201 and r.json()["id"] == raw["id"], r.text
    body = _problem(client.post("/v1/meshes", files={"file": ("blob", box_stl)}), 422, "format")
    assert "the file name 'blob'" in body["detail"] and "?format=" in body["detail"]


@pytest.mark.parametrize(
    ("request_kwargs", "field", "names"),
    [
        (
            {"params": {"format": "stl"}, "files": {"file": ("box.obj", b"v 0 0 0\n")}},
            "format",
            ["the query parameter format says 'stl'", "the file name 'box.obj' says 'obj'"],
        ),
        (
            {"data": {"format": "ply"}, "files": {"file": ("box.stl", b"x")}},
            "format",
            ["the form field format says 'ply'", "the file name 'box.stl' says 'stl'"],
        ),
        (
            {
                "params": {"format": "obj"},
                "data": {"format": "stl"},
                "files": {"file": ("b", b"x")},
            },
            "format",
            ["the query parameter format says 'obj'", "the form field format says 'stl'"],
        ),
        (
            {"params": {"units": "mm"}, "data": {"units": "m"}, "files": {"file": ("b.stl", b"x")}},
            "units",
            ["the query parameter units says 'mm'", "the form field units says 'm'"],
        ),
        (
            {
                "params": {"format": "obj"},
                "content": b"x",
                "headers": {"content-type": "model/stl"},
            },
            "format",
            ["the query parameter format says 'obj'", "the Content-Type 'model/stl' says 'stl'"],
        ),
    ],
    ids=["query-vs-name", "form-vs-name", "query-vs-form", "units-query-vs-form", "query-vs-type"],
)
def test_upload_options_given_twice_must_agree(client, request_kwargs, field, names) -> None:  # type: ignore[no-untyped-def]
    body = _problem(client.post("/v1/meshes", **request_kwargs), 422, field)
    for name in names:
        assert name in body["detail"], body["detail"]


def test_upload_units_from_the_query_or_the_form(client, box_stl) -> None:  # type: ignore[no-untyped-def]
    """`?units=mm` applies to a multipart upload (it was once overridden by a form default)."""
    metres = client.post("/v1/meshes", files={"file": ("box.stl", box_stl)}).json()
    assert np.allclose(metres["extents"], 0.1, rtol=1e-6)
    by_query = client.post("/v1/meshes?units=mm", files={"file": ("box.stl", box_stl)})
    by_form = client.post("/v1/meshes", files={"file": ("box.stl", box_stl)}, data={"units": "mm"})
    both = client.post(
        "/v1/meshes?units=mm", files={"file": ("box.stl", box_stl)}, data={"units": "MM"}
    )
    for r in (by_query, by_form, both):
        assert r.status_code == 201, r.text
        assert np.allclose(r.json()["extents"], 1e-4, rtol=1e-6)
        assert r.json()["id"] == by_query.json()["id"] != metres["id"]
    _problem(client.post("/v1/meshes?units=km", files={"file": ("box.stl", box_stl)}), 422, "units")
    r = client.post("/v1/meshes", files={"file": ("box.stl", box_stl)}, data={"unit": "mm"})
    assert "unknown form field" in _problem(r, 422, "unit")["detail"]


def test_delete_mesh(client, box_stl) -> None:  # type: ignore[no-untyped-def]
    mesh_id = client.post(
        "/v1/meshes?units=cm", content=box_stl, headers={"content-type": "model/stl"}
    ).json()["id"]
    assert client.delete(f"/v1/meshes/{mesh_id}").status_code == 204
    _problem(client.get(f"/v1/meshes/{mesh_id}"), 404, "mesh_id")
    _problem(client.delete(f"/v1/meshes/{mesh_id}"), 404, "mesh_id")
    _problem(client.delete("/v1/meshes/demo"), 409, "mesh_id")
    assert client.get("/v1/meshes/demo").json()["vertices"] == 1225


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"content": b"", "headers": {"content-type": "model/stl"}}, "body"),
        ({"content": b"solid x\nnot numbers\n", "headers": {"content-type": "model/stl"}}, "mesh"),
        ({"content": b"\x00" * 300, "headers": {"content-type": "model/stl"}}, "mesh"),
        ({"content": b"abc", "headers": {"content-type": "application/octet-stream"}}, "format"),
        (
            {
                "content": b"abc",
                "headers": {"content-type": "model/stl"},
                "params": {"format": "x"},
            },
            "format",
        ),
        (
            {
                "content": b"abc",
                "headers": {"content-type": "model/stl"},
                "params": {"units": "in"},
            },
            "units",
        ),
        ({"files": {"other": ("a.stl", b"abc")}}, "file"),
    ],
)
def test_bad_uploads_are_422_naming_the_field(client, kwargs, field) -> None:  # type: ignore[no-untyped-def]
    _problem(client.post("/v1/meshes", **kwargs), 422, field)


# ---------------------------------------------------------------- plan


def test_plan_the_documented_example(client) -> None:  # type: ignore[no-untyped-def]
    r = client.post("/v1/plan", json=PLAN)
    assert r.status_code == 200, r.text
    doc = PlanResponse.model_validate(r.json())
    assert doc.fingers == 4 and doc.frame_id == "object" and doc.units == "m"
    assert len(doc.grasps) == PLAN["top_k"] and doc.feasible is None
    assert all(g.collision_free and g.certificate is not None for g in doc.grasps)
    assert [g.rank for g in doc.grasps] == list(range(1, PLAN["top_k"] + 1))
    # when candidates are vertices, candidate is the vertex index
    v = np.asarray(torus1225().vertices)
    for g in doc.grasps:
        assert np.allclose(g.position, v[g.candidate])
    # deterministic
    again = client.post("/v1/plan", json=PLAN).json()
    first = r.json()
    first.pop("timings_ms"), again.pop("timings_ms")
    assert first == again


def test_plan_inline_meshes_and_feasible_list(client, box_stl) -> None:  # type: ignore[no-untyped-def]
    box = box602()
    arrays = {
        "vertices": np.asarray(box.vertices).tolist(),
        "faces": np.asarray(box.faces).tolist(),
        "units": "m",
    }
    body = {"mesh": arrays, "contacts": BOX_CONTACTS, "top_k": 3, "return_feasible": True}
    a = client.post("/v1/plan", json=body)
    assert a.status_code == 200, a.text
    assert len(a.json()["feasible"]) == a.json()["feasible_count"] > 0
    data = {"data": base64.b64encode(box_stl).decode(), "format": "stl"}
    b = client.post("/v1/plan", json={**body, "mesh": data})
    assert b.status_code == 200, b.text
    assert b.json()["feasible_count"] == a.json()["feasible_count"]


def test_plan_no_solution_is_200_with_a_warning(client) -> None:  # type: ignore[no-untyped-def]
    ceiling = {"type": "plane", "point": [0, 0, 0.05], "normal": [0, 0, 1]}
    r = client.post("/v1/plan", json={**PLAN, "obstacles": [ceiling]})
    assert r.status_code == 200 and r.json()["grasps"] == []
    assert any("collides" in w for w in r.json()["warnings"])


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"friction": 0}, "friction"),
        ({"cone_edges": 2}, "cone_edges"),
        ({"cone_edges": 10**6}, "cone_edges"),
        ({"top_k": 0}, "top_k"),
        ({"top_k": 10**7}, "top_k"),
        ({"method": "guess"}, "method"),
        ({"rank_by": "luck"}, "rank_by"),
        ({"bogus": 1}, "bogus"),
        ({"contacts": PLAN["contacts"][:2]}, "contacts"),
        ({"contacts": [{"position": [0, 0]}] * 3}, "contacts[0].position"),
        ({"contacts": [{"position": [0, 0, 0], "extra": 1}] * 3}, "contacts[0].extra"),
        ({"finger": {"radius": -1}}, "finger.radius"),
        ({"candidates": {"source": "faces"}}, "candidates.source"),
        ({"obstacles": [{"type": "cone"}]}, "obstacles[0]"),
        ({"mesh": {"data": "!!!", "format": "stl"}}, "mesh.data"),
        ({"mesh": {"vertices": [[0, 0, 0]] * 3, "faces": [[0, 1, 2]]}}, "mesh.faces"),
        ({"load": {"mass_kg": -0.3}}, "load.mass_kg"),
        ({"load": {"mass_kg": 0.3, "gravity": [0, 0]}}, "load.gravity"),
        ({"load": 0.3}, "load"),
        ({"max_force": 0}, "max_force"),
        ({"max_force": -1.0}, "max_force"),
        ({"max_force": [10.0, 10.0]}, "max_force"),
        ({"rank_by": "payload"}, "rank_by"),
    ],
)
def test_plan_invalid_values_are_422_naming_the_field(client, change, field) -> None:  # type: ignore[no-untyped-def]
    _problem(client.post("/v1/plan", json={**PLAN, **change}), 422, field)


def test_plan_planner_errors_are_422_naming_the_field(client) -> None:  # type: ignore[no-untyped-def]
    far = [dict(c) for c in PLAN["contacts"]]
    far[1] = {"position": [0.0, 0.0, 0.5]}
    body = _problem(client.post("/v1/plan", json={**PLAN, "contacts": far}), 422, "contacts[1]")
    assert "from it" in body["detail"]
    dup = [PLAN["contacts"][0]] * 3
    _problem(client.post("/v1/plan", json={**PLAN, "contacts": dup}), 422, "contacts")


def test_plan_unknown_mesh_is_404(client) -> None:  # type: ignore[no-untyped-def]
    _problem(client.post("/v1/plan", json={**PLAN, "mesh": {"id": "0123abcd"}}), 404, "mesh.id")


@pytest.mark.parametrize(
    ("body", "says"),
    [
        (b"{not json", "not valid JSON (Expecting property name enclosed in double quotes at"),
        (b'{"mesh": {"id": "demo"}, ', "not valid JSON (Expecting property name enclosed"),
        (b"\xa0v", "cannot be read (UnicodeDecodeError: 'utf-8' codec can't decode byte 0xa0"),
    ],
    ids=["not-json", "truncated", "not-utf8"],
)
def test_unreadable_json_is_400_malformed_body(client, body: bytes, says: str) -> None:  # type: ignore[no-untyped-def]
    """A body that is not JSON at all is a 400 (the request cannot be read), as documented;
    JSON with wrong values stays a 422."""
    for path in ("/v1/plan", "/v1/force-closure"):
        r = client.post(path, content=body, headers={"content-type": "application/json"})
        doc = _problem(r, 400, "body")
        assert doc["type"] == "https://grasp-planner.dev/problems/malformed-body", doc
        assert doc["detail"].startswith("body: " + says), doc["detail"]
    valid_json = client.post("/v1/plan", json={**PLAN, "friction": -1})
    assert _problem(valid_json, 422, "friction")["type"].endswith("/validation")


def test_framework_errors_are_problem_json(client) -> None:  # type: ignore[no-untyped-def]
    _problem(client.get("/no/such/path"), 404)
    _problem(client.put("/v1/plan", json=PLAN), 405)
    r = client.post("/v1/meshes", content=b"x", headers={"content-type": "multipart/form-data"})
    assert _problem(r, 400, "body")["type"].endswith("/malformed-body")


def test_obstacle_errors_name_the_obstacle(client) -> None:  # type: ignore[no-untyped-def]
    bad = {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 0]}
    table = PLAN["obstacles"][0]
    r = client.post("/v1/plan", json={**PLAN, "obstacles": [table, bad]})
    _problem(r, 422, "obstacles[1].normal")


# ---------------------------------------------------------------- force closure


def _without_timings(doc: dict) -> dict:  # type: ignore[type-arg]
    return {k: v for k, v in doc.items() if k != "timings_ms"}


def test_plan_with_a_load_and_max_force_over_http_is_the_librarys(client) -> None:  # type: ignore[no-untyped-def]
    from planner import mesh_from_arrays, run_plan

    body = {**PLAN, "load": {"mass_kg": 0.3}, "max_force": 10.0, "rank_by": "payload"}
    r = client.post("/v1/plan", json=body)
    assert r.status_code == 200, r.text
    t = torus1225()
    info = mesh_from_arrays(np.asarray(t.vertices), np.asarray(t.faces))
    local = run_plan(info, PlanRequest.model_validate(body).to_params()).to_dict()
    remote = r.json()
    assert remote["timings_ms"].keys() == local["timings_ms"].keys()
    for g in remote["grasps"]:  # the response model's null joints (no hand)
        assert g.pop("joints") is None
    assert remote.pop("heatmap") is None
    # (the hulls the ranking computed depend on the threads: the service's are its own)
    remote.pop("epsilon_hulls"), local.pop("epsilon_hulls")
    assert _without_timings(remote) == _without_timings(local)
    assert all(g["payload"] > 0 and g["grip_force"] > 0 for g in remote["grasps"])
    plain = client.post("/v1/plan", json=PLAN).json()
    assert not {"grip_force", "payload", "payload_direction"} & set(plain["grasps"][0])


def test_force_closure_and_grasps_with_a_load(client) -> None:  # type: ignore[no-untyped-def]
    r = client.post("/v1/force-closure", json={**FC, "load": {"mass_kg": 0.3}, "max_force": 10})
    assert r.status_code == 200, r.text
    assert r.json()["grip_force"] > 0 and r.json()["payload"] > 0
    assert "grip_force" not in client.post("/v1/force-closure", json=FC).json()
    two = {**FC, "contacts": FC["contacts"][:2], "load": {"mass_kg": 0.3}, "max_force": 10}
    held = client.post("/v1/force-closure", json=two).json()
    assert held["grip_force"] is None and held["payload"] == 0.0  # no force holds it
    body = {"mesh": {"id": "demo"}, "fingers": 4, "count": 2, "attempts": 4}
    g = client.post("/v1/grasps", json={**body, "rank_by": "payload", "max_force": 10.0})
    assert g.status_code == 200, g.text
    masses = [x["payload"] for x in g.json()["grasps"]]
    assert masses and masses == sorted(masses, reverse=True)
    _problem(client.post("/v1/grasps", json={**body, "rank_by": "payload"}), 422, "rank_by")
    _problem(client.post("/v1/grasps", json={**body, "load": {"mass_kg": 0}}), 422, "load.mass_kg")


def test_force_closure(client) -> None:  # type: ignore[no-untyped-def]
    r = client.post("/v1/force-closure", json={**FC, "friction_model": "linearized"})
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["force_closure"] and doc["epsilon"] > 0 and doc["margin"] > 0
    assert len(doc["certificate"]["basis"]) == 6 and max(doc["certificate"]["coefficients"]) < 0
    coulomb = client.post("/v1/force-closure", json=FC).json()  # the default law
    assert coulomb["friction_model"] == "coulomb" and coulomb["force_closure"]
    assert min(coulomb["certificate"]["slack"]) > 0 and coulomb["epsilon_upper"] >= doc["epsilon"]
    two = client.post("/v1/force-closure", json={**FC, "contacts": FC["contacts"][:2]})
    assert two.status_code == 200 and two.json()["force_closure"] is False
    assert two.json()["certificate"] is None
    _problem(client.post("/v1/force-closure", json={**FC, "contacts": FC["contacts"][:1]}), 422)


# ---------------------------------------------------------------- limits, overload, deadline


def test_limits_are_413() -> None:
    with _client(pool_size=1, max_body_bytes=64 * 1024, max_mesh_faces=500) as c:
        big = bytes(torus1225().export(file_type="stl"))  # 2450 faces, 122 kB
        r = c.post("/v1/meshes", content=big, headers={"content-type": "model/stl"})
        _problem(r, 413, "body")

        def chunks():  # type: ignore[no-untyped-def]
            for i in range(0, len(big), 8192):
                yield big[i : i + 8192]

        # no Content-Length: counted on the bytes received
        r = c.post("/v1/meshes", content=chunks(), headers={"content-type": "model/stl"})
        assert "content-length" not in {k.lower() for k in r.request.headers}
        _problem(r, 413, "body")
        box = bytes(box602().export(file_type="stl"))  # 1200 faces > 500, 60 kB < 64 kB
        _problem(c.post("/v1/meshes", content=box, headers={"content-type": "model/stl"}), 413)
        arrays = {"vertices": np.asarray(box602().vertices).tolist(), "faces": [[0, 1, 2]] * 501}
        r = c.post("/v1/plan", json={**PLAN, "mesh": arrays})
        _problem(r, 413, "mesh.faces")
        assert c.get("/healthz").status_code == 200


def test_queue_full_is_503_and_deadline_is_504() -> None:
    with _client(pool_size=1, queue_size=0, deadline_s=1.5) as c:
        pool = c.app.state.pool
        short = c.app.state.settings
        # the plans that must pass get a deadline no machine misses (a fresh worker on a
        # loaded machine can take over 1.5 s); the held job meets the short one
        c.app.state.settings = short.model_copy(update={"deadline_s": 120.0})
        # occupy the only worker until the gate opens, from the app's own event loop
        with Gate("busy") as gate:
            busy = c.portal.start_task_soon(pool.run, "block", {"gate": gate.name}, 60.0)
            gate.wait_arrived()
            body = _problem(c.post("/v1/plan", json=PLAN), 503)
            assert body["type"].endswith("overloaded")
        assert busy.result(timeout=60) == {"gate": "busy"}
        assert c.post("/v1/plan", json=PLAN).status_code == 200
        # a job past the deadline: 504, and its worker is replaced
        before = set(pool.pids)
        held = {**PLAN, "candidates": {**PLAN["candidates"], "seed": 1}}
        c.app.state.settings = short
        with plan_gate(1, hold_s=60.0):  # held far past the deadline
            _problem(c.post("/v1/plan", json=held), 504)
        c.app.state.settings = short.model_copy(update={"deadline_s": 120.0})
        assert c.post("/v1/plan", json=PLAN).status_code == 200
        assert pool.replaced >= 1 and set(pool.pids) != before
        assert c.get("/healthz").status_code == 200


# ---------------------------------------------------------------- one schema for CLI and API


def test_cli_json_is_the_api_response_model(capsys) -> None:  # type: ignore[no-untyped-def]
    assert cli_main(["demo", "--json", "--quiet", "--top", "4"]) == 0
    doc = json.loads(capsys.readouterr().out)
    model = PlanResponse.model_validate(doc)
    assert len(model.grasps) == 4
    assert set(doc) == set(PlanResponse.model_fields)


def test_cli_json_with_mass_and_max_force_is_the_librarys(capsys) -> None:  # type: ignore[no-untyped-def]
    from planner import (
        DEMO_CONTACT_VERTICES,
        DEMO_FINGER,
        Contact,
        FingerModel,
        Load,
        Plane,
        mesh_from_arrays,
        plan,
    )

    argv = ["demo", "--json", "--quiet", "--top", "3", "--mass", "0.25", "--max-force", "9"]
    assert cli_main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    t = torus1225()
    info = mesh_from_arrays(np.asarray(t.vertices), np.asarray(t.faces))
    v = np.asarray(info.mesh.vertices)
    table = Plane([0.0, 0.0, float(v[:, 2].min())], [0.0, 0.0, 1.0])
    local = plan(
        info,
        [Contact(v[i]) for i in DEMO_CONTACT_VERTICES],
        finger=FingerModel(*DEMO_FINGER),
        obstacles=(table,),
        top_k=3,
        load=Load(0.25),
        max_force=9.0,
    ).to_dict()
    assert doc.pop("heatmap") is None
    assert _without_timings(doc) == _without_timings(local)
    assert all("grip_force" in g and "payload" in g for g in doc["grasps"])
    PlanResponse.model_validate(doc)


def test_the_job_table_setting_names_a_module_and_an_attribute() -> None:
    """GRASP_JOB_TABLE (what the workers run) is ``module:attr``; anything else is refused at
    start-up, naming the setting (pydantic-settings would drop an unknown one silently)."""
    from pydantic import ValidationError

    assert Settings().job_table == "service.jobs:JOBS"
    assert Settings(job_table=TABLE).job_table == "pool_jobs:JOBS"
    for bad in ("service.jobs.JOBS", "service.jobs:", ":JOBS", "service jobs:JOBS"):
        with pytest.raises(ValidationError, match="job_table"):
            Settings(job_table=bad)
