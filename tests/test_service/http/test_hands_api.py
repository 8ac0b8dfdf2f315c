"""The hand routes (``/v1/hands``) and ``hand`` in plans and whole grasps, through TestClient:
the shapes of a pose against the planner's own forward kinematics, uploads (URDF, MJCF, a
zip with a mesh), every hostile zip refused with nothing written outside the store, a hand
that survives a restart, and a plan over REST equal to ``planner.plan(hand=...)``."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from planner import (
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    HandPose,
    demo_hand,
    posed_shapes,
)
from service.http.app import create_app
from service.settings import Settings

WRIST = {"position": list(DEMO_HAND_WRIST[0]), "quaternion": list(DEMO_HAND_WRIST[1])}
IDENTITY = {"position": [0.0, 0.0, 0.0], "quaternion": [1.0, 0.0, 0.0, 0.0]}


def _client(**settings: Any) -> TestClient:
    return TestClient(create_app(Settings(pool_size=1, preload_demo=False, **settings)))


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    with _client() as c:
        yield c


def _problem(r: Any, status: int, field: str | None = None, kind: str | None = None) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    if field is not None:
        assert body["field"] == field, body
    if kind is not None:
        assert body["type"].endswith("/" + kind), body
    return dict(body)


# ------------------------------------------------------------------------------------ shapes


def test_shapes_are_the_planners_posed_shapes(client: TestClient) -> None:
    r = client.post("/v1/hands/demo-hand/shapes", json={"wrist": WRIST, "joints": DEMO_HAND_JOINTS})
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["id"] == "demo-hand" and doc["frame_id"] == "object" and doc["units"] == "m"
    expected = posed_shapes(HandPose(demo_hand(), DEMO_HAND_WRIST, DEMO_HAND_JOINTS))
    assert [link["link"] for link in doc["links"]] == [name for name, _ in expected]
    for link, (_, shapes) in zip(doc["links"], expected, strict=True):
        assert len(link["shapes"]) == len(shapes)
        for got, (shape, matrix) in zip(link["shapes"], shapes, strict=True):
            assert got["kind"] == shape.kind
            np.testing.assert_allclose(got["transform"], matrix, atol=1e-12)
            if shape.kind == "box":
                assert got["half_extents"] == list(shape.size)
            elif shape.kind == "sphere":
                assert got["radius"] == shape.size[0]
            else:
                assert [got["radius"], got["length"]] == list(shape.size)


def test_shapes_without_joints_are_the_neutral_pose(client: TestClient) -> None:
    r = client.post("/v1/hands/demo-hand/shapes", json={"wrist": IDENTITY})
    assert r.status_code == 200, r.text
    hand = demo_hand()
    expected = posed_shapes(HandPose(hand, ((0, 0, 0), (1, 0, 0, 0)), {}))
    palm = r.json()["links"][0]["shapes"][0]
    np.testing.assert_allclose(palm["transform"], expected[0][1][0][1], atol=1e-12)


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"wrist": {**IDENTITY, "quaternion": [1.0, 0.0, 0.0, 0.5]}}, "wrist.quaternion"),
        ({"wrist": {**IDENTITY, "quaternion": [1.0, 0.0, 0.0]}}, "wrist.quaternion"),
        ({"wrist": {**IDENTITY, "position": [0.0, 0.0]}}, "wrist.position"),
        ({"wrist": IDENTITY, "joints": {"ff_1": 9.0}}, "joints.ff_1"),
        ({"wrist": IDENTITY, "joints": {"nope": 0.0}}, "joints"),
        ({"joints": {}}, "wrist"),
        ({"wrist": IDENTITY, "extra": 1}, "extra"),
    ],
    ids=["not-unit", "three", "position", "limit", "unknown-joint", "no-wrist", "unknown-field"],
)
def test_bad_shapes_requests_name_the_field(
    client: TestClient, body: dict[str, Any], field: str
) -> None:
    r = client.post("/v1/hands/demo-hand/shapes", json=body)
    _problem(r, 422, field)


def test_shapes_of_an_unknown_hand_is_404(client: TestClient) -> None:
    r = client.post("/v1/hands/0123abcd/shapes", json={"wrist": IDENTITY})
    _problem(r, 404, "hand_id", "unknown-hand")


def test_the_demo_hand_is_described_and_listed(client: TestClient) -> None:
    r = client.get("/v1/hands/demo-hand")
    assert r.status_code == 200, r.text
    doc = r.json()
    hand = demo_hand()
    assert doc["built_in"] and doc["dof"] == hand.dof and doc["palm"] == hand.palm
    assert [f["name"] for f in doc["fingers"]] == list(hand.finger_names)
    th = next(f for f in doc["fingers"] if f["name"] == "th")
    assert [j["name"] for j in th["joints"]] == list(hand.finger("th").joints)
    j0 = hand.joints[hand.joint_index(th["joints"][0]["name"])]
    assert (th["joints"][0]["lower"], th["joints"][0]["upper"]) == (j0.lower, j0.upper)
    assert th["tip"]["radius"] == hand.finger("th").tip.radius
    assert [link["name"] for link in doc["links"]] == [link.name for link in hand.links]
    listed = client.get("/v1/hands").json()
    assert listed["hands"][0] == {
        "id": "demo-hand",
        "name": hand.name,
        "dof": hand.dof,
        "fingers": list(hand.finger_names),
        "built_in": True,
    }
    _problem(client.delete("/v1/hands/demo-hand"), 409, "hand_id", "built-in")
