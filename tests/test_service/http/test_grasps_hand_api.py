"""``POST /v1/grasps`` with a hand: the demo hand and an uploaded URDF give the library's
document (:meth:`planner.HandSynthesisResult.to_dict`), each grasp replays as a whole grasp
over ``/v1/force-closure``, and bad or hostile ``hand`` input is a problem naming the field."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from pool_jobs import STEPPED_TABLE

from planner import Plane, demo_hand, run_synthesis, torus1225
from planner.hands import demo_hand_path
from service.http.app import create_app
from service.models import GRASPS_EXAMPLES, GraspsRequest, HandGraspsResponse
from service.settings import Settings

#: the documented example: three grasps of the demo hand above a table
#: the documented example, with a budget its count ends long before (its 10 s default is wall
#: time, which a loaded machine can use up: the answer would then depend on the machine)
EXAMPLE: dict[str, Any] = {**GRASPS_EXAMPLES["demo-hand"]["value"], "time_budget_s": 300.0}
#: a quicker one for the error tests (they fail before any search)
QUICK: dict[str, Any] = {**EXAMPLE, "count": 1, "attempts": 1}


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    with TestClient(create_app(Settings(pool_size=1))) as c:
        yield c


@pytest.fixture(scope="module")
def answer(client: TestClient) -> dict[str, Any]:
    r = client.post("/v1/grasps", json=EXAMPLE)
    assert r.status_code == 200, r.text
    return dict(r.json())


def _problem(r: Any, status: int, field: str, kind: str) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json"), r.text
    body: dict[str, Any] = r.json()
    assert body["field"] == field, body
    assert body["type"].endswith("/" + kind), body
    return body


def _library_document() -> dict[str, Any]:
    """What the library answers for the example, as JSON."""
    request = GraspsRequest.model_validate(EXAMPLE)
    hand = demo_hand()
    params = request.to_params(hand_fingers=len(hand.fingers))
    result = run_synthesis(torus1225(), params, hand=hand)
    return dict(json.loads(json.dumps(result.to_dict())))


def _without_times(doc: dict[str, Any]) -> dict[str, Any]:
    out = dict(doc)
    assert out.pop("timings_ms").keys() >= {"prepare", "search", "details", "total"}
    return out


def test_the_demo_hand_answers_the_librarys_document(answer: dict[str, Any]) -> None:
    assert set(answer) == set(HandGraspsResponse.model_fields)
    model = HandGraspsResponse.model_validate(answer)
    assert len(model.grasps) == EXAMPLE["count"], answer["warnings"]
    assert answer["fingers"] == list(demo_hand().finger_names)
    assert not any("time budget" in w for w in answer["warnings"]), answer["warnings"]
    assert _without_times(answer) == _without_times(_library_document())
    for g in answer["grasps"]:
        assert set(g["joints"]) == set(demo_hand().joint_names)
        assert [c["finger"] for c in g["contacts"]] == answer["fingers"]
        assert g["collision_free"] is True and "payload" not in g


def test_each_grasp_replays_as_a_whole_grasp(client: TestClient, answer: dict[str, Any]) -> None:
    """The wrist and joints of each grasp, sent back as ``hand`` of ``/v1/force-closure``
    (its own snapping of the fingertips and whole-hand check), are force closure and
    collision free, with the grasp's clearance."""
    for g in answer["grasps"]:
        hand = {"id": "demo-hand", "wrist": g["wrist"], "joints": g["joints"]}
        r = client.post("/v1/force-closure", json={"mesh": {"id": "demo"}, "hand": hand})
        assert r.status_code == 200, r.text
        doc = r.json()
        assert doc["force_closure"] is True and doc["collision_free"] is True, doc
        assert doc["clearance"] == pytest.approx(g["clearance"], abs=1e-5)


def test_an_uploaded_urdf_gives_the_grasps_of_the_same_model(
    client: TestClient, answer: dict[str, Any]
) -> None:
    up = client.post(
        "/v1/hands",
        content=demo_hand_path("urdf").read_bytes(),
        headers={"content-type": "application/xml"},
    )
    assert up.status_code == 201, up.text
    r = client.post("/v1/grasps", json={**EXAMPLE, "hand": {"id": up.json()["id"]}})
    assert r.status_code == 200, r.text
    assert _without_times(r.json()) == _without_times(answer)


def test_a_load_adds_the_payload(client: TestClient) -> None:
    body = {**EXAMPLE, "count": 1, "load": {"mass_kg": 0.1}, "max_force": 10.0}
    r = client.post("/v1/grasps", json=body)
    assert r.status_code == 200, r.text
    assert r.json()["grasps"], r.json()["warnings"]
    for g in r.json()["grasps"]:
        assert {"grip_force", "payload", "payload_direction"} <= set(g)


def test_the_schema_documents_both_answers(client: TestClient) -> None:
    doc = client.get("/openapi.json").json()
    ok = doc["paths"]["/v1/grasps"]["post"]["responses"]["200"]["content"]["application/json"]
    refs = {s["$ref"].rsplit("/", 1)[-1] for s in ok["schema"]["oneOf"]}
    assert refs == {"GraspsResponse", "HandGraspsResponse"}
    hand_grasp = doc["components"]["schemas"]["HandGraspOut"]["properties"]
    assert {"wrist", "joints", "contacts", "certificate", "clearance"} <= set(hand_grasp)
    assert "hand" in doc["components"]["schemas"]["GraspsRequest"]["properties"]


@pytest.mark.parametrize(
    ("change", "status", "field", "kind"),
    [
        ({"hand": {"id": "0123abcd"}}, 404, "hand.id", "unknown-hand"),
        ({"hand": {"id": "bad id!"}}, 422, "hand.id", "validation"),
        ({"hand": {"id": "x" * 129}}, 422, "hand.id", "validation"),
        ({"hand": {"id": "../../etc"}}, 422, "hand.id", "validation"),
        ({"hand": {"id": ".."}}, 404, "hand.id", "unknown-hand"),
        ({"hand": {"id": None}}, 422, "hand.id", "validation"),
        ({"hand": {}}, 422, "hand.id", "validation"),
        ({"hand": "demo-hand"}, 422, "hand", "validation"),
        ({"hand": [{"id": "demo-hand"}]}, 422, "hand", "validation"),
        ({"hand": {"id": "demo-hand", "wrist": EXAMPLE}}, 422, "hand.wrist", "validation"),
        ({"fingers": 3}, 422, "fingers", "invalid-input"),
        ({"fingers": 5}, 422, "fingers", "invalid-input"),
        ({"finger": {"radius": 0.004}}, 422, "finger", "invalid-input"),
        ({"max_force": [1.0, 2.0, 3.0]}, 422, "max_force", "invalid-input"),
        ({"mesh": {"id": "0123abcd"}}, 404, "mesh.id", "unknown-mesh"),
    ],
    ids=[
        "unknown",
        "bad-id",
        "long-id",
        "path",
        "dots",
        "null-id",
        "no-id",
        "string",
        "list",
        "pose",
        "three-fingers",
        "five-fingers",
        "finger-model",
        "max-force-length",
        "unknown-mesh",
    ],
)
def test_bad_hand_requests_name_their_field(
    client: TestClient, change: dict[str, Any], status: int, field: str, kind: str
) -> None:
    _problem(client.post("/v1/grasps", json={**QUICK, **change}), status, field, kind)


def test_a_hostile_body_is_a_problem_never_a_500(client: TestClient) -> None:
    """Not JSON, NaN where a number goes, a hand id that is a huge string, a body nested
    deep: each is a 4xx problem naming what it can, and the service answers after them."""
    sent = [
        (b'{"mesh": {"id": "demo"}, "hand": {"id": "demo-hand"', 400, None),
        (
            b'{"mesh": {"id": "demo"}, "hand": {"id": "demo-hand"}, "friction": NaN}',
            422,
            "friction",
        ),
        (json.dumps({**QUICK, "hand": {"id": "a" * 100_000}}).encode(), 422, "hand.id"),
        (b'{"mesh": {"id": "demo"}, "hand": ' + b"[" * 5000 + b"]" * 5000 + b"}", None, None),
    ]
    for body, status, field in sent:
        r = client.post("/v1/grasps", content=body, headers={"content-type": "application/json"})
        assert 400 <= r.status_code < 500, (body[:80], r.status_code, r.text[:300])
        assert r.headers["content-type"].startswith("application/problem+json"), r.text[:300]
        assert status is None or r.status_code == status, r.text[:300]
        assert field is None or r.json()["field"] == field, r.text[:300]
    assert client.post("/v1/grasps", json={**QUICK, "fingers": 3}).status_code == 422
    assert client.get("/healthz").status_code == 200


def test_an_impossible_table_is_200_with_no_grasp_and_a_warning(client: TestClient) -> None:
    table = Plane((0.0, 0.0, 1.0), (0.0, 0.0, 1.0))  # above the whole torus
    obstacles = [{"type": "plane", "point": list(table.point), "normal": list(table.normal)}]
    r = client.post("/v1/grasps", json={**QUICK, "obstacles": obstacles})
    assert r.status_code == 200, r.text
    assert r.json()["grasps"] == [] and r.json()["warnings"], r.json()


def test_the_budget_is_capped_to_fit_the_request_deadline() -> None:
    """As without a hand: a budget past the deadline is cut to 80% of it, and what the search
    held by then is answered with both warnings. The worker's search reads a clock that
    advances 0.5 s a reading (pool_jobs.STEPPED_TABLE), so the 24 s run out after the same
    readings on any machine, long before the real 30 s."""
    app = create_app(Settings(pool_size=1, deadline_s=30.0), job_table=STEPPED_TABLE)
    with TestClient(app) as c:
        body = {**EXAMPLE, "time_budget_s": 100.0, "attempts": 100_000, "count": 5}
        r = c.post("/v1/grasps", json=body)
    assert r.status_code == 200, r.text
    warnings = r.json()["warnings"]
    assert warnings[0].startswith("time_budget_s 100 s is capped at 24 s"), warnings
    assert any("time budget of 24 s ran out" in w for w in warnings), warnings
    assert r.json()["ended_by"] == "budget" and r.json()["hand"] == "demo_hand"
