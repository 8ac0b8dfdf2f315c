"""Bad input catalogue: hostile or broken requests get the exact 4xx naming the field, and the
service keeps answering (a health check follows every case)."""

from __future__ import annotations

import base64
import json
import struct

import numpy as np
import pytest
from fastapi.testclient import TestClient

from planner.geometry.objects import box602
from service.http.app import create_app
from service.models import PlanRequest
from service.settings import Settings

PLAN = PlanRequest.model_config["json_schema_extra"]["examples"][0]  # type: ignore[index]
LIMIT_BODY = 512 * 1024
LIMIT_FACES = 5000


@pytest.fixture(scope="module")
def client():  # type: ignore[no-untyped-def]
    settings = Settings(pool_size=2, max_body_bytes=LIMIT_BODY, max_mesh_faces=LIMIT_FACES)
    with TestClient(create_app(settings)) as c:
        yield c


# ---------------------------------------------------------------- hostile files


def _binary_stl(triangles: np.ndarray, declared: int | None = None) -> bytes:
    n = len(triangles) if declared is None else declared
    out = bytearray(b"\0" * 80 + struct.pack("<I", n))
    for tri in triangles:
        out += struct.pack("<3f", 0, 0, 0) + np.asarray(tri, "<f4").tobytes() + b"\0\0"
    return bytes(out)


BOX_TRIS = np.asarray(box602().triangles)
GOOD_STL = _binary_stl(BOX_TRIS)


def _obj(vertices: list[str], faces: list[str]) -> bytes:
    return ("\n".join([*(f"v {v}" for v in vertices), *(f"f {f}" for f in faces)]) + "\n").encode()


TETRA_V = ["0 0 0", "0.1 0 0", "0 0.1 0", "0 0 0.1"]
TETRA_F = ["1 3 2", "1 2 4", "1 4 3", "2 3 4"]


def _glb(json_doc: dict, binary: bytes = b"") -> bytes:
    text = json.dumps(json_doc).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    chunks = struct.pack("<I4s", len(text), b"JSON") + text
    if binary:
        chunks += struct.pack("<I4s", len(binary), b"BIN\0") + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


GLB_BOMB = _glb(
    {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": 10**12}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 10**12}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 10**11, "type": "VEC3"},
            {"bufferView": 0, "componentType": 5125, "count": 3 * 10**11, "type": "SCALAR"},
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    },
    b"\0" * 64,
)

PLY_LIAR = (
    b"ply\nformat ascii 1.0\nelement vertex 1000\nproperty float x\nproperty float y\n"
    b"property float z\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n"
    b"0 0 0\n0.1 0 0\n0 0.1 0\n3 0 1 2\n"
)

UPLOADS = [
    # (id, body, content type, query, status, field)
    ("truncated-binary-stl", GOOD_STL[: len(GOOD_STL) // 2], "model/stl", {}, 422, "mesh"),
    ("garbage-stl", b"\x8f\x01garbage" * 40, "model/stl", {}, 422, "mesh"),
    ("stl-header-lies", _binary_stl(BOX_TRIS[:10], declared=10**9), "model/stl", {}, 422, "mesh"),
    (
        "ascii-stl-text-numbers",
        b"solid t\nfacet normal 0 0 1\nouter loop\nvertex a b c\nvertex 1 0 0\nvertex 0 1 0\n"
        b"endloop\nendfacet\nendsolid t\n",
        "model/stl",
        {},
        422,
        "mesh",
    ),
    (
        "obj-index-out-of-range",
        _obj(TETRA_V, ["1 2 99", *TETRA_F[1:]]),
        "model/obj",
        {},
        422,
        "mesh",
    ),
    (
        "obj-negative-index",
        _obj(TETRA_V, ["-1 -2 -99", *TETRA_F[1:]]),
        "model/obj",
        {},
        422,
        "mesh",
    ),
    ("ply-lying-header", PLY_LIAR, "application/ply", {}, 422, "mesh"),
    ("glb-declared-buffer-bomb", GLB_BOMB, "model/gltf-binary", {}, 422, "mesh"),
    ("label-mismatch-obj-as-stl", _obj(TETRA_V, TETRA_F), "model/stl", {}, 422, "mesh"),
    ("label-mismatch-stl-as-ply", GOOD_STL, "application/ply", {}, 422, "mesh"),
    ("empty-body", b"", "model/stl", {}, 422, "body"),
    ("one-face", _obj(TETRA_V[:3], ["1 2 3"]), "model/obj", {}, 422, "mesh"),
    ("nan-coordinates", _obj(["nan 0 0", *TETRA_V[1:]], TETRA_F), "model/obj", {}, 422, "mesh"),
    ("inf-coordinates", _obj(["inf 0 0", *TETRA_V[1:]], TETRA_F), "model/obj", {}, 422, "mesh"),
    ("huge-coordinates", _obj(["1e300 0 0", *TETRA_V[1:]], TETRA_F), "model/obj", {}, 422, "mesh"),
    ("all-vertices-coincident", _obj(["0 0 0"] * 4, TETRA_F), "model/obj", {}, 422, "mesh"),
    (
        "flat-mesh",
        _obj(["0 0 0", "0.1 0 0", "0 0.1 0", "0.1 0.1 0"], ["1 2 3", "2 4 3", "1 3 2", "2 3 4"]),
        "model/obj",
        {},
        422,
        "mesh",
    ),
    ("over-face-limit", _binary_stl(np.repeat(BOX_TRIS, 5, axis=0)), "model/stl", {}, 413, "mesh"),
    ("unknown-content-type", GOOD_STL, "image/png", {}, 415, "content-type"),
    ("untyped-octet-stream", GOOD_STL, "application/octet-stream", {}, 422, "format"),
    ("unknown-format", GOOD_STL, "model/stl", {"format": "dwg"}, 422, "format"),
    ("unknown-units", GOOD_STL, "model/stl", {"units": "inch"}, 422, "units"),
    ("body-over-limit", b"solid x\n" + b" " * LIMIT_BODY, "model/stl", {}, 413, "body"),
]


@pytest.mark.parametrize(
    ("body", "ctype", "query", "status", "field"),
    [u[1:] for u in UPLOADS],
    ids=[u[0] for u in UPLOADS],
)
def test_hostile_uploads(client, body, ctype, query, status, field) -> None:  # type: ignore[no-untyped-def]
    r = client.post("/v1/meshes", content=body, headers={"content-type": ctype}, params=query)
    _check(r, status, field)
    assert client.get("/healthz").status_code == 200


def test_body_over_limit_sent_chunked_without_content_length(client) -> None:  # type: ignore[no-untyped-def]
    def chunks():  # type: ignore[no-untyped-def]
        for _ in range(LIMIT_BODY // 4096 + 2):
            yield b" " * 4096

    r = client.post("/v1/meshes", content=chunks(), headers={"content-type": "model/stl"})
    assert "content-length" not in {k.lower() for k in r.request.headers}
    _check(r, 413, "body")
    assert client.get("/healthz").status_code == 200


# ---------------------------------------------------------------- bad plan requests


def _contacts(*rows):  # type: ignore[no-untyped-def]
    return [{"position": list(r)} for r in rows]


P = PLAN["contacts"]
BOX = box602()
ARRAYS = {"vertices": np.asarray(BOX.vertices).tolist(), "faces": np.asarray(BOX.faces).tolist()}

PLANS = [
    ("invalid-base64", {"mesh": {"data": "not base64!", "format": "stl"}}, 422, "mesh.data"),
    (
        "base64-of-garbage",
        {"mesh": {"data": base64.b64encode(b"\x01" * 500).decode(), "format": "stl"}},
        422,
        "mesh",
    ),
    (
        "nan-vertex-inline",
        {"mesh": {**ARRAYS, "vertices": [[float("nan"), 0, 0], *ARRAYS["vertices"][1:]]}},
        422,
        "mesh.vertices[0][0]",
    ),
    (
        "vertex-index-out-of-range",
        {"mesh": {**ARRAYS, "faces": [[0, 1, 10**6], *ARRAYS["faces"][1:]]}},
        422,
        "mesh.faces",
    ),
    (
        "face-index-overflows-int64",
        {"mesh": {**ARRAYS, "faces": [[0, 1, 2**100], *ARRAYS["faces"][1:]]}},
        422,
        "mesh.faces[0][2]",
    ),
    (
        "negative-face-index",
        {"mesh": {**ARRAYS, "faces": [[0, 1, -1], *ARRAYS["faces"][1:]]}},
        422,
        "mesh.faces[0][2]",
    ),
    (
        "inline-over-face-limit",
        {"mesh": {**ARRAYS, "faces": ARRAYS["faces"] * 5}},
        413,
        "mesh.faces",
    ),
    ("mesh-id-and-data", {"mesh": {"id": "demo", "data": "AAAA", "format": "stl"}}, 422, "mesh"),
    ("unknown-mesh-id", {"mesh": {"id": "feedfacefeedface"}}, 404, "mesh.id"),
    (
        "contact-off-surface",
        {"contacts": [P[0], {"position": [0, 0, 0.3]}, P[2]]},
        422,
        "contacts[1]",
    ),
    ("duplicated-contacts", {"contacts": [P[0], P[1], P[0]]}, 422, "contacts"),
    (
        "aligned-contacts",
        {
            "mesh": {"id": "demo"},
            "contacts": _contacts(*[[0.07 * np.cos(a), 0.07 * np.sin(a), 0] for a in (0, 0, 0)]),
        },
        422,
        "contacts",
    ),
    ("two-contacts", {"contacts": P[:2]}, 422, "contacts"),
    (
        "zero-normal",
        {"contacts": [{**P[0], "normal": [0, 0, 0]}, P[1], P[2]]},
        422,
        "contacts[0].normal",
    ),
    (
        "contact-wrong-length",
        {"contacts": [{"position": [0, 0]}, P[1], P[2]]},
        422,
        "contacts[0].position",
    ),
    ("contacts-wrong-type", {"contacts": "three please"}, 422, "contacts"),
    ("friction-zero", {"friction": 0}, 422, "friction"),
    ("friction-negative", {"friction": -0.5}, 422, "friction"),
    ("friction-nan", {"friction": float("nan")}, 422, "friction"),
    ("friction-inf", {"friction": float("inf")}, 422, "friction"),
    ("friction-string", {"friction": "slippery"}, 422, "friction"),
    ("cone-edges-two", {"cone_edges": 2}, 422, "cone_edges"),
    ("cone-edges-absurd", {"cone_edges": 10**9}, 422, "cone_edges"),
    ("top-k-zero", {"top_k": 0}, 422, "top_k"),
    ("top-k-huge", {"top_k": 10**9}, 422, "top_k"),
    ("unknown-field", {"colour": "red"}, 422, "colour"),
    ("finger-radius-zero", {"finger": {"radius": 0}}, 422, "finger.radius"),
    (
        "obstacle-unknown-type",
        {"obstacles": [{"type": "sphere", "center": [0, 0, 0]}]},
        422,
        "obstacles[0]",
    ),
    (
        "candidates-count-zero",
        {"candidates": {"source": "surface", "count": 0}},
        422,
        "candidates.count",
    ),
]


@pytest.mark.parametrize(
    ("change", "status", "field"), [p[1:] for p in PLANS], ids=[p[0] for p in PLANS]
)
def test_bad_plan_requests(client, change, status, field) -> None:  # type: ignore[no-untyped-def]
    body = json.dumps({**PLAN, **change})  # json allows NaN and Infinity literals: sent as is
    r = client.post("/v1/plan", content=body, headers={"content-type": "application/json"})
    _check(r, status, field)
    assert client.get("/healthz").status_code == 200


def test_not_json_at_all(client) -> None:  # type: ignore[no-untyped-def]
    r = client.post("/v1/plan", content=b"\xff\xfe{{", headers={"content-type": "application/json"})
    _check(r, 400, "body")
    assert client.get("/healthz").status_code == 200


# ---------------------------------------------------------------- the mesh and grasps routes

#: hostile mesh ids in the path (percent-encoded as sent): every one is a 404, never a file
MESH_IDS = [
    ("nul", "%00", "mesh_id"),
    ("10k-chars", "a" * 10_000, "mesh_id"),
    ("right-to-left-override", "%E2%80%AE", "mesh_id"),
    ("not-utf-8", "%ff%fe", "mesh_id"),
    ("upper-case-demo", "DEMO", "mesh_id"),
    ("file-name", "demo.mesh", "mesh_id"),
    ("content-id-not-stored", "0" * 32, "mesh_id"),
    ("encoded-slash", "f" * 32 + "%2F", None),  # a route of its own, or none
    ("encoded-traversal", "..%2F..%2Fetc%2Fpasswd", None),
    ("dot-dot", "..", None),
]


@pytest.mark.parametrize(
    ("mesh_id", "field"), [m[1:] for m in MESH_IDS], ids=[m[0] for m in MESH_IDS]
)
@pytest.mark.parametrize("suffix", ["", "/geometry"])
def test_hostile_mesh_ids(client, mesh_id, field, suffix) -> None:  # type: ignore[no-untyped-def]
    _check(client.get(f"/v1/meshes/{mesh_id}{suffix}"), 404, field)
    assert client.get("/healthz").status_code == 200


@pytest.mark.parametrize("query", ["?limit=-1", "?x=" + "a" * 5000, "?%ff=1", "?meshes=1&meshes=2"])
def test_the_listing_ignores_any_query(client, query) -> None:  # type: ignore[no-untyped-def]
    r = client.get("/v1/meshes" + query)
    assert r.status_code == 200 and r.json()["meshes"][0]["id"] == "demo", r.text


GRASPS = {"mesh": {"id": "demo"}, "fingers": 4, "count": 2, "time_budget_s": 0.2}
GRASPS_BAD = [
    ("fingers-two", {"fingers": 2}, 422, "fingers"),
    ("fingers-absurd", {"fingers": 10**9}, 422, "fingers"),
    ("fingers-string", {"fingers": "four"}, 422, "fingers"),
    ("count-zero", {"count": 0}, 422, "count"),
    ("time-budget-nan", {"time_budget_s": float("nan")}, 422, "time_budget_s"),
    ("seed-negative", {"seed": -1}, 422, "seed"),
    ("seed-overflows", {"seed": 2**80}, 422, "seed"),
    ("strategy-unknown", {"strategy": "magic"}, 422, "strategy"),
    ("attempts-zero", {"attempts": 0}, 422, "attempts"),
    ("min-separation-negative", {"min_separation": -1}, 422, "min_separation"),
    ("friction-model-unknown", {"friction_model": "exact"}, 422, "friction_model"),
    ("torsional-friction-inf", {"torsional_friction": float("inf")}, 422, "torsional_friction"),
    (
        "candidates-absurd",
        {"candidates": {"source": "surface", "count": 10**9}},
        422,
        "candidates.count",
    ),
    ("mesh-null", {"mesh": None}, 422, "mesh"),
    ("mesh-unknown-id", {"mesh": {"id": "nope"}}, 404, "mesh.id"),
    ("mesh-invalid-base64", {"mesh": {"data": "not base64!", "format": "stl"}}, 422, "mesh.data"),
    ("unknown-field", {"colour": 1}, 422, "colour"),
]


@pytest.mark.parametrize(
    ("change", "status", "field"), [g[1:] for g in GRASPS_BAD], ids=[g[0] for g in GRASPS_BAD]
)
def test_bad_grasps_requests(client, change, status, field) -> None:  # type: ignore[no-untyped-def]
    body = json.dumps({**GRASPS, **change})
    r = client.post("/v1/grasps", content=body, headers={"content-type": "application/json"})
    _check(r, status, field)
    assert client.get("/healthz").status_code == 200


def test_hostile_files_in_the_store(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Names in the store that are not mesh files: a FIFO, a directory, a link to /dev/null, a
    garbage file. Each is answered at once (503, or 404 damaged for the garbage), never read
    forever; the listing leaves them out."""
    import os
    import threading

    root = tmp_path / "meshes"
    with TestClient(create_app(Settings(pool_size=1, store_dir=str(root)))) as c:
        ids = {kind: f"{i:x}" * 32 for i, kind in enumerate(["fifo", "dir", "null", "junk"], 1)}
        os.mkfifo(root / f"{ids['fifo']}.mesh")
        (root / f"{ids['dir']}.mesh").mkdir()
        (root / f"{ids['null']}.mesh").symlink_to("/dev/null")
        (root / f"{ids['junk']}.mesh").write_bytes(b"GRASPMSH" + b"\xff" * 100)
        answers: dict[str, object] = {}

        def ask() -> None:
            for kind, mesh_id in ids.items():
                answers[kind] = c.get(f"/v1/meshes/{mesh_id}")
            answers["list"] = c.get("/v1/meshes")

        t = threading.Thread(target=ask, daemon=True)
        t.start()
        t.join(30.0)
        if t.is_alive():  # release a reader blocked on the FIFO, then fail
            os.close(os.open(root / f"{ids['fifo']}.mesh", os.O_WRONLY | os.O_NONBLOCK))
            t.join(10.0)
            pytest.fail("a store read blocked for 30 s")
        for kind in ("fifo", "dir", "null"):
            _check(answers[kind], 503, None)
            assert "not a regular file" in answers[kind].json()["detail"]  # type: ignore[attr-defined]
        _check(answers["junk"], 404, "mesh_id")
        listed = answers["list"]
        assert listed.status_code == 200 and listed.json()["count"] == 1, listed.text  # type: ignore[attr-defined]
        assert c.get("/healthz").status_code == 200


def test_catalogue_size() -> None:
    assert len(UPLOADS) + len(PLANS) + len(MESH_IDS) + len(GRASPS_BAD) + 2 >= 60


def _check(r, status: int, field: str | None) -> None:  # type: ignore[no-untyped-def]
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json"), r.headers
    doc = r.json()
    assert doc["status"] == status and doc["title"] and doc["detail"]
    if field is not None:
        assert doc["field"] == field or doc["field"].startswith(field + "."), doc
