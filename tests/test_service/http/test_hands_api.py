"""The hand routes (``/v1/hands``) and ``hand`` in plans and whole grasps, through TestClient:
the shapes of a pose against the planner's own forward kinematics, uploads (URDF, MJCF, a
zip with a mesh), every hostile zip refused with nothing written outside the store, a hand
that survives a restart, and a plan over REST equal to ``planner.plan(hand=...)``."""

from __future__ import annotations

import io
import json
import stat
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
from fastapi.testclient import TestClient

from planner import (
    DEMO_HAND_FREE,
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    HandPose,
    Plane,
    demo_hand,
    evaluate_grasp,
    plan,
    posed_shapes,
    torus1225,
)
from planner.hands import demo_hand_path
from service.http.app import create_app
from service.models import FC_EXAMPLES, PLAN_EXAMPLES
from service.settings import Settings

WRIST = {"position": list(DEMO_HAND_WRIST[0]), "quaternion": list(DEMO_HAND_WRIST[1])}
IDENTITY = {"position": [0.0, 0.0, 0.0], "quaternion": [1.0, 0.0, 0.0, 0.0]}


def _client(**settings: Any) -> TestClient:
    return TestClient(create_app(Settings(pool_size=1, preload_demo=False, **settings)))


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    with _client() as c:
        yield c


def _problem(r: Any, status: int | None, field: str | None = None, kind: str | None = None) -> dict:
    assert status is None or r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json"), r.text
    body = r.json()
    if field is not None:  # "x" also matches a finer "x[3]" (pydantic's item)
        assert body["field"] == field or body["field"].startswith(field + "["), body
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


# ----------------------------------------------------------------------------------- uploads

DEMO_URDF = demo_hand_path("urdf").read_bytes()
DEMO_MJCF = demo_hand_path("mjcf").read_bytes()
PALM_BOX = b'<box size="0.024 0.09 0.1"/>'


def _palm_stl() -> bytes:
    """The demo palm's box (24 x 90 x 100 mm) as a binary STL, centred like the box."""
    box = trimesh.creation.box(extents=[0.024, 0.09, 0.1])
    return bytes(box.export(file_type="stl"))


def _zip(members: dict[str, bytes], links: dict[str, str] | None = None) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
        for name, target in (links or {}).items():
            info = zipfile.ZipInfo(name)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            zf.writestr(info, target)
    return buf.getvalue()


def _mesh_hand_zip(folder: str = "hand/") -> bytes:
    """The demo hand with its palm a mesh file (``meshes/palm.stl``) in a folder."""
    urdf = DEMO_URDF.replace(PALM_BOX, b'<mesh filename="meshes/palm.stl"/>')
    assert urdf != DEMO_URDF
    return _zip({f"{folder}demo_mesh_hand.urdf": urdf, f"{folder}meshes/palm.stl": _palm_stl()})


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.fixture
def stored(tmp_path: Path) -> Iterator[tuple[TestClient, Path]]:
    """A client with the durable store in ``tmp_path/store``, and that folder."""
    root = tmp_path / "store"
    with _client(store_dir=str(root)) as c:
        yield c, root


def test_upload_a_urdf_raw(stored: tuple[TestClient, Path]) -> None:
    c, root = stored
    r = c.post("/v1/hands", content=DEMO_URDF, headers={"content-type": "application/xml"})
    assert r.status_code == 201, r.text
    doc = r.json()
    demo = c.get("/v1/hands/demo-hand").json()
    assert {**doc, "id": "demo-hand", "built_in": True} == demo  # the same model, read again
    assert not doc["built_in"] and len(doc["id"]) == 32
    assert c.get(f"/v1/hands/{doc['id']}").json() == doc
    again = c.post("/v1/hands", files={"file": ("hand.urdf", DEMO_URDF)})
    assert again.status_code == 201 and again.json()["id"] == doc["id"]  # a content id
    assert (root / "hands" / doc["id"] / "files" / "model.urdf").read_bytes() == DEMO_URDF
    listed = c.get("/v1/hands").json()
    assert [h["id"] for h in listed["hands"]] == ["demo-hand", doc["id"]]
    assert listed["durable"] is True


def test_upload_an_mjcf_and_its_shapes(client: TestClient) -> None:
    r = client.post("/v1/hands", content=DEMO_MJCF, headers={"content-type": "text/xml"})
    assert r.status_code == 201, r.text
    hand_id = r.json()["id"]
    assert [f["name"] for f in r.json()["fingers"]] == ["ff", "mf", "rf", "th"]
    body = {"wrist": WRIST, "joints": DEMO_HAND_JOINTS}
    mine = client.post(f"/v1/hands/{hand_id}/shapes", json=body).json()
    demo = client.post("/v1/hands/demo-hand/shapes", json=body).json()
    # the MJCF and the URDF demo hand move alike (their links are named alike)
    by_link = {link["link"]: link["shapes"] for link in mine["links"]}
    for link in demo["links"]:
        for a, b in zip(link["shapes"], by_link[link["link"]], strict=True):
            np.testing.assert_allclose(a["transform"], b["transform"], atol=1e-9)


def test_upload_a_zip_with_a_mesh(client: TestClient) -> None:
    r = client.post(
        "/v1/hands", content=_mesh_hand_zip(), headers={"content-type": "application/zip"}
    )
    assert r.status_code == 201, r.text
    doc = r.json()
    assert doc["links"][0] == {"name": "palm", "parent": None, "joint": None, "shapes": ["mesh"]}
    shapes = client.post(f"/v1/hands/{doc['id']}/shapes", json={"wrist": IDENTITY}).json()
    palm = shapes["links"][0]["shapes"][0]
    assert palm["kind"] == "mesh" and len(palm["faces"]) == 12
    corners = np.asarray(palm["vertices"]) @ np.asarray(palm["transform"])[:3, :3].T
    corners += np.asarray(palm["transform"])[:3, 3]
    # the box the demo URDF has there: 24 x 90 x 100 mm, its origin 50 mm up
    np.testing.assert_allclose(corners.min(axis=0), [-0.012, -0.045, 0.0], atol=1e-7)
    np.testing.assert_allclose(corners.max(axis=0), [0.012, 0.045, 0.1], atol=1e-7)
    # ?model= names the model; a multipart form names it in its field
    named = client.post(
        "/v1/hands?model=hand/demo_mesh_hand.urdf",
        content=_mesh_hand_zip(),
        headers={"content-type": "application/zip"},
    )
    assert named.status_code == 201 and named.json()["id"] == doc["id"]
    form = client.post(
        "/v1/hands",
        files={"file": ("hand.zip", _mesh_hand_zip())},
        data={"model": "hand/demo_mesh_hand.urdf"},
    )
    assert form.status_code == 201 and form.json()["id"] == doc["id"]


def test_a_missing_mesh_names_the_mesh(stored: tuple[TestClient, Path]) -> None:
    c, root = stored
    urdf = DEMO_URDF.replace(PALM_BOX, b'<mesh filename="meshes/palm.stl"/>')
    r = c.post(
        "/v1/hands", content=_zip({"h.urdf": urdf}), headers={"content-type": "application/zip"}
    )
    body = _problem(r, 422, "mesh", "invalid-input")
    assert "palm.stl" in body["detail"] and str(root) not in body["detail"]
    assert _files(root / "hands") == set()  # the staging folder is gone


@pytest.mark.parametrize(
    ("body", "field"),
    [
        (b"<robot name='x'><link name='a'/></robot>", "model"),  # no fingers
        (b"<html/>", "model"),
        (b"not xml at all", "model"),
    ],
    ids=["no-fingers", "not-a-model", "not-xml"],
)
def test_a_model_load_hand_refuses_names_the_field(
    client: TestClient, body: bytes, field: str
) -> None:
    r = client.post("/v1/hands", content=body, headers={"content-type": "application/xml"})
    _problem(r, 422, field, "invalid-input")


@pytest.mark.parametrize(
    ("members", "links", "query", "status", "kind", "field"),
    [
        ({"../evil.urdf": DEMO_URDF}, None, "", 422, "unsafe-archive", "body"),
        ({"hand/../../evil.urdf": DEMO_URDF}, None, "", 422, "unsafe-archive", "body"),
        ({"/tmp/evil.urdf": DEMO_URDF}, None, "", 422, "unsafe-archive", "body"),
        ({"C:/evil.urdf": DEMO_URDF}, None, "", 422, "unsafe-archive", "body"),
        ({"h.urdf": DEMO_URDF}, {"meshes": "/etc"}, "", 422, "unsafe-archive", "body"),
        ({"a.urdf": DEMO_URDF, "b.urdf": DEMO_URDF}, None, "", 422, "invalid-input", "model"),
        ({"a.urdf": DEMO_URDF}, None, "?model=nope.urdf", 422, "invalid-input", "model"),
        ({"meshes/x.stl": b"x"}, None, "", 422, "invalid-input", "model"),
    ],
    ids=[
        "slip",
        "slip-nested",
        "absolute",
        "drive",
        "symlink",
        "two-models",
        "no-such-model",
        "no-model",
    ],
)
def test_a_hostile_or_unclear_zip_is_refused_and_nothing_is_written(
    stored: tuple[TestClient, Path],
    tmp_path: Path,
    members: dict[str, bytes],
    links: dict[str, str] | None,
    query: str,
    status: int,
    kind: str,
    field: str,
) -> None:
    c, _ = stored
    before = _files(tmp_path)
    r = c.post(
        "/v1/hands" + query,
        content=_zip(members, links),
        headers={"content-type": "application/zip"},
    )
    _problem(r, status, field, kind)
    assert _files(tmp_path) == before  # nothing outside, and nothing left inside
    assert not (tmp_path / "evil.urdf").exists() and not Path("/tmp/evil.urdf").exists()


def _bomb(size: int, zip64: bool = True) -> bytes:
    """A zip of the demo URDF and ``size`` bytes of zeros (deflated about 1000 times)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("h.urdf", DEMO_URDF)
        with zf.open("meshes/zeros.stl", "w", force_zip64=zip64) as f:
            chunk = bytes(1 << 20)
            for _ in range(size >> 20):
                f.write(chunk)
    return buf.getvalue()


def _lying_sizes(data: bytes, member: str, declared: int) -> bytes:
    """``data`` (a zip without zip64) with ``member``'s uncompressed size written as
    ``declared`` in its local header and in the central directory."""
    out = bytearray(data)
    name = member.encode()
    for signature, size_at, name_at in ((b"PK\x03\x04", 22, 30), (b"PK\x01\x02", 24, 46)):
        i = out.find(signature)
        while i >= 0:
            if out[i + name_at : i + name_at + len(name)] == name:
                out[i + size_at : i + size_at + 4] = declared.to_bytes(4, "little")
            i = out.find(signature, i + 4)
    return bytes(out)


def test_a_zip_bomb_is_refused(stored: tuple[TestClient, Path], tmp_path: Path) -> None:
    c, _ = stored
    before = _files(tmp_path)
    bomb = _bomb(300 << 20)  # 300 MiB of zeros in about 300 kB
    assert len(bomb) < 1 << 20
    r = c.post("/v1/hands", content=bomb, headers={"content-type": "application/zip"})
    _problem(r, 413, "body", "archive-limit")
    assert _files(tmp_path) == before


def test_a_bomb_that_lies_about_its_size_is_stopped_while_written(
    stored: tuple[TestClient, Path], tmp_path: Path
) -> None:
    """The declared sizes pass (4 kB); no more than they say is ever written (the bytes are
    counted while written, and the reader stops at the declared size, where the CRC fails):
    a problem, and nothing is left."""
    c, _ = stored
    before = _files(tmp_path)
    bomb = _lying_sizes(_bomb(8 << 20, zip64=False), "meshes/zeros.stl", 4096)
    with zipfile.ZipFile(io.BytesIO(bomb)) as zf:  # the lie is what a reader sees
        assert zf.getinfo("meshes/zeros.stl").file_size == 4096
    r = c.post("/v1/hands", content=bomb, headers={"content-type": "application/zip"})
    body = _problem(r, None, "body")
    assert body["status"] in (413, 422), body
    assert _files(tmp_path) == before


def test_a_member_that_expands_too_much_is_refused(stored: tuple[TestClient, Path]) -> None:
    c, root = stored
    r = c.post("/v1/hands", content=_bomb(16 << 20), headers={"content-type": "application/zip"})
    body = _problem(r, 413, "body", "archive-limit")
    assert "times" in body["detail"]  # the ratio, not the total
    assert _files(root / "hands") == set()


def test_too_many_members_are_refused(stored: tuple[TestClient, Path]) -> None:
    c, root = stored
    members = {"h.urdf": DEMO_URDF, **{f"m/{i}.txt": b"" for i in range(1000)}}
    r = c.post("/v1/hands", content=_zip(members), headers={"content-type": "application/zip"})
    body = _problem(r, 413, "body", "archive-limit")
    assert "1001 members" in body["detail"]
    assert _files(root / "hands") == set()


def test_a_body_over_the_limit_is_413(tmp_path: Path) -> None:
    with _client(max_body_bytes=4096) as c:
        r = c.post("/v1/hands", content=DEMO_URDF, headers={"content-type": "application/xml"})
        _problem(r, 413, "body", "payload-too-large")


def test_an_unknown_content_type_is_415(client: TestClient) -> None:
    r = client.post("/v1/hands", content=DEMO_URDF, headers={"content-type": "text/plain"})
    _problem(r, 415, "content-type", "unsupported-media-type")
    _problem(
        client.post("/v1/hands", content=b"", headers={"content-type": "application/xml"}),
        422,
        "body",
    )


def test_a_hand_survives_a_restart_and_delete_forgets_it(tmp_path: Path) -> None:
    root = tmp_path / "store"
    with _client(store_dir=str(root)) as c:
        r = c.post(
            "/v1/hands", content=_mesh_hand_zip(), headers={"content-type": "application/zip"}
        )
        assert r.status_code == 201, r.text
        doc = r.json()
        body = {"wrist": WRIST, "joints": DEMO_HAND_JOINTS}
        shapes = c.post(f"/v1/hands/{doc['id']}/shapes", json=body).json()
    with _client(store_dir=str(root)) as restarted:  # new worker processes: read from disk
        assert restarted.get(f"/v1/hands/{doc['id']}").json() == doc
        assert [h["id"] for h in restarted.get("/v1/hands").json()["hands"]][1:] == [doc["id"]]
        again = restarted.post(f"/v1/hands/{doc['id']}/shapes", json=body)
        assert again.json() == shapes
        assert restarted.delete(f"/v1/hands/{doc['id']}").status_code == 204
        _problem(restarted.get(f"/v1/hands/{doc['id']}"), 404, "hand_id", "unknown-hand")
        _problem(restarted.delete(f"/v1/hands/{doc['id']}"), 404, "hand_id", "unknown-hand")
        assert _files(root / "hands") == set()


# ------------------------------------------------------------------ plans and whole grasps

TABLE = Plane((0.0, 0.0, -0.02), (0.0, 0.0, 1.0))
#: the demo wrist 1 cm higher: the placed fingertips lift off the torus
LIFTED = [DEMO_HAND_WRIST[0][0], DEMO_HAND_WRIST[0][1], DEMO_HAND_WRIST[0][2] + 0.01]
HAND = {"id": "demo-hand", "wrist": WRIST, "joints": DEMO_HAND_JOINTS, "finger": DEMO_HAND_FREE}


def _plan_body(**hand: Any) -> dict[str, Any]:
    return {
        "mesh": {"id": "demo"},
        "hand": {**HAND, **hand},
        "obstacles": [{"type": "plane", "point": [0.0, 0.0, -0.02], "normal": [0.0, 0.0, 1.0]}],
        "top_k": 5,
    }


@pytest.fixture(scope="module")
def planning() -> Iterator[TestClient]:
    """A client with the demo mesh (``preload_demo``)."""
    with TestClient(create_app(Settings(pool_size=1))) as c:
        yield c


def test_a_plan_with_the_demo_hand_is_the_libraries(planning: TestClient) -> None:
    r = planning.post("/v1/plan", json=_plan_body())
    assert r.status_code == 200, r.text
    doc = r.json()
    pose = HandPose(demo_hand(), DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
    local = plan(torus1225(), hand=pose, finger=DEMO_HAND_FREE, obstacles=[TABLE], top_k=5)
    expected = json.loads(json.dumps(local.to_dict()))
    assert doc["grasps"], doc["warnings"]
    assert [g["candidate"] for g in doc["grasps"]] == [g["candidate"] for g in expected["grasps"]]
    for got, want in zip(doc["grasps"], expected["grasps"], strict=True):
        assert got["epsilon"] == pytest.approx(want["epsilon"], rel=1e-9)
        assert got["joints"] == pytest.approx(want["joints"], abs=1e-12)
        assert set(got["joints"]) == set(demo_hand().finger(DEMO_HAND_FREE).joints)
    assert doc["fixed_contacts"] == expected["fixed_contacts"]
    assert doc["collision_free_count"] == expected["collision_free_count"]
    assert doc["warnings"] == expected["warnings"]


def test_a_whole_grasp_with_the_demo_hand(planning: TestClient) -> None:
    best = planning.post("/v1/plan", json=_plan_body()).json()["grasps"][0]
    joints = {**DEMO_HAND_JOINTS, **best["joints"]}
    body = {"mesh": {"id": "demo"}, "hand": {"id": "demo-hand", "wrist": WRIST, "joints": joints}}
    r = planning.post("/v1/force-closure", json=body)
    assert r.status_code == 200, r.text
    doc = r.json()
    closed = HandPose(demo_hand(), DEMO_HAND_WRIST, joints)
    local = json.loads(json.dumps(evaluate_grasp(torus1225(), hand=closed).to_dict()))
    assert doc == local
    assert doc["force_closure"] and doc["collision_free"] is True
    assert doc["epsilon"] == pytest.approx(best["epsilon"], rel=1e-6)
    # without a hand the answers keep their fields, null
    plain = planning.post("/v1/force-closure", json=FC_EXAMPLES["demo"]["value"]).json()
    assert plain["collision_free"] is None and plain["clearance"] is None


def test_the_documented_hand_examples_run(planning: TestClient) -> None:
    r = planning.post("/v1/plan", json=PLAN_EXAMPLES["demo-hand"]["value"])
    assert r.status_code == 200 and r.json()["grasps"], r.text
    r = planning.post("/v1/force-closure", json=FC_EXAMPLES["demo-hand"]["value"])
    assert r.status_code == 200, r.text
    assert r.json()["collision_free"] is not None


def test_an_unknown_hand_is_404(planning: TestClient) -> None:
    r = planning.post("/v1/plan", json=_plan_body(id="0123abcd"))
    _problem(r, 404, "hand.id", "unknown-hand")
    body = {"mesh": {"id": "demo"}, "hand": {**HAND, "id": "0123abcd", "finger": None}}
    _problem(planning.post("/v1/force-closure", json=body), 404, "hand.id", "unknown-hand")


@pytest.mark.parametrize(
    ("hand", "field", "kind"),
    [
        ({"wrist": {**WRIST, "quaternion": [1.0, 0.0, 0.0, 0.5]}}, "hand.wrist.quaternion", None),
        ({"wrist": {**WRIST, "quaternion": [1.0, 0.0, 0.0]}}, "hand.wrist.quaternion", None),
        ({"wrist": {**WRIST, "quaternion": [1.0, 0.0, 0.0, "NaN"]}}, "hand.wrist.quaternion", None),
        ({"wrist": {**WRIST, "position": LIFTED}}, "hand.ff", "invalid-input"),
        ({"joints": {**DEMO_HAND_JOINTS, "ff_1": 9.0}}, "hand.joints.ff_1", "invalid-input"),
        ({"joints": {"nope": 0.0}}, "hand.joints", "invalid-input"),
        ({"finger": "pinky"}, "hand.finger", "invalid-input"),
        ({"finger": None}, "hand.finger", "invalid-input"),
        ({"touching": ["ff", "mf"]}, "hand.touching", "invalid-input"),
        ({"touching": ["ff", "mf", "zz"]}, "hand.touching", "invalid-input"),
        ({"id": "bad id!"}, "hand.id", "validation"),
    ],
    ids=[
        "not-unit",
        "three",
        "nan",
        "lifted",
        "limit",
        "unknown-joint",
        "unknown-finger",
        "no-finger",
        "two-touching",
        "unknown-touching",
        "id",
    ],
)
def test_a_bad_hand_field_is_422_naming_it(
    planning: TestClient, hand: dict[str, Any], field: str, kind: str | None
) -> None:
    r = planning.post(
        "/v1/plan",
        content=json.dumps(_plan_body(**hand)).replace('"NaN"', "NaN"),
        headers={"content-type": "application/json"},
    )
    _problem(r, 422, field, kind or "validation")


def test_contacts_and_a_hand_are_one_or_the_other(planning: TestClient) -> None:
    both = {**_plan_body(), "contacts": PLAN_EXAMPLES["demo"]["value"]["contacts"]}
    _problem(planning.post("/v1/plan", json=both), 422, "contacts", "invalid-input")
    neither = {"mesh": {"id": "demo"}}
    _problem(planning.post("/v1/plan", json=neither), 422, "contacts", "invalid-input")
    finger = {**_plan_body(), "finger": {"radius": 0.01}}
    _problem(planning.post("/v1/plan", json=finger), 422, "finger", "invalid-input")
    fc = {"mesh": {"id": "demo"}, "hand": HAND}  # a whole grasp plans no finger
    _problem(planning.post("/v1/force-closure", json=fc), 422, "hand.finger", "invalid-input")


def test_the_hands_are_bounded_like_the_meshes(tmp_path: Path) -> None:
    """Hand files in all stay within GRASP_STORE_BYTES: storing one more removes the hands
    stored longest ago; a hand larger than the whole bound is refused (413), naming it."""
    pad = np.random.default_rng(0).bytes(600_000)  # incompressible: no ratio limit
    first = _zip({"hand/demo.urdf": DEMO_URDF, "hand/notes.bin": pad})
    second = _zip({"hand/demo.urdf": DEMO_URDF, "hand/notes.bin": pad[::-1]})
    root = tmp_path / "store"
    with _client(store_dir=str(root), store_bytes=1024 * 1024) as c:
        a = c.post("/v1/hands", content=first, headers={"content-type": "application/zip"})
        assert a.status_code == 201, a.text
        b = c.post("/v1/hands", content=second, headers={"content-type": "application/zip"})
        assert b.status_code == 201, b.text
        assert a.json()["id"] != b.json()["id"]
        _problem(c.get(f"/v1/hands/{a.json()['id']}"), 404, "hand_id", "unknown-hand")
        assert c.get(f"/v1/hands/{b.json()['id']}").status_code == 200
        listed = [h["id"] for h in c.get("/v1/hands").json()["hands"]]
        assert a.json()["id"] not in listed and b.json()["id"] in listed
        big = _zip({"hand/demo.urdf": DEMO_URDF, "hand/notes.bin": pad + pad})
        r = c.post("/v1/hands", content=big, headers={"content-type": "application/zip"})
        body = _problem(r, 413, "body", "archive-limit")
        assert "GRASP_STORE_BYTES" in body["detail"]
        assert c.get(f"/v1/hands/{b.json()['id']}").status_code == 200  # nothing else went
        assert {p.name for p in (root / "hands").iterdir()} == {b.json()["id"]}


def test_a_whole_grasp_with_a_load_says_whether_the_motors_hold_it(planning: TestClient) -> None:
    best = planning.post("/v1/plan", json=_plan_body()).json()["grasps"][0]
    joints = {**DEMO_HAND_JOINTS, **best["joints"]}
    hand = {"id": "demo-hand", "wrist": WRIST, "joints": joints}
    closed = HandPose(demo_hand(), DEMO_HAND_WRIST, joints)
    for mass, held in ((0.05, True), (1.0, False)):
        body = {"mesh": {"id": "demo"}, "hand": hand, "load": {"mass_kg": mass}}
        r = planning.post("/v1/force-closure", json=body)
        assert r.status_code == 200, r.text
        doc = r.json()
        local = evaluate_grasp(torus1225(), hand=closed, load=mass).to_dict()
        assert doc["motors_hold"] is held and local["motors_hold"] is held
        if held:
            assert doc["torques"] == pytest.approx(local["torques"], abs=1e-9)
        else:
            assert doc["torques"] is None
