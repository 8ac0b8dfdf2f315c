"""What the viewer needs from the service, without a browser: the page and its vendored files,
a stored mesh's geometry, the plan's per-vertex heatmap (the PLY export's colours), the demo link.
The page itself is tested in Chromium in ``tests/test_service/http/test_viewer.py``."""

from __future__ import annotations

import hashlib
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import numpy as np
import pytest
from fastapi.testclient import TestClient

from planner import DEMO_HAND_FREE, DEMO_HAND_JOINTS, DEMO_HAND_WRIST, Contact, plan
from planner.geometry.collision import FingerModel, Plane
from planner.geometry.mesh import load_mesh, mesh_from_arrays
from planner.geometry.objects import DEMO_FINGER, box602, torus1225
from planner.pipeline.export import (
    HAND_STATUSES,
    STATUS_COLOURS,
    heatmap,
    heatmap_document,
    vertex_states,
)
from service.http.app import create_app
from service.http.viewer import STATIC, THREE_DIR, VIEWER_DIR, viewer_query
from service.models import DEMO_PLAN, DEMO_POSITIONS, DEMO_TABLE_Z, MeshGeometry, PlanResponse
from service.settings import Settings

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def client():  # type: ignore[no-untyped-def]
    with TestClient(create_app(Settings(pool_size=1))) as c:  # type: ignore[call-arg]
        yield c


@pytest.fixture(scope="module")
def demo_mesh():  # type: ignore[no-untyped-def]
    t = torus1225()
    return mesh_from_arrays(np.asarray(t.vertices), np.asarray(t.faces))


@pytest.fixture(scope="module")
def demo_result(demo_mesh):  # type: ignore[no-untyped-def]
    """The documented demo plan, run with the library."""
    return plan(
        demo_mesh,
        [Contact(position=p) for p in DEMO_POSITIONS],
        friction=0.5,
        cone_edges=8,
        finger=FingerModel(*DEMO_FINGER),
        obstacles=[Plane([0.0, 0.0, DEMO_TABLE_Z], [0.0, 0.0, 1.0])],
        top_k=DEMO_PLAN["top_k"],
    )


# ---------------------------------------------------------------- the page and its files


def test_three_is_vendored_pinned_and_checksummed() -> None:
    version = (THREE_DIR / "VERSION").read_text().strip()
    assert re.fullmatch(r"0\.\d+\.\d+", version)
    sums = (THREE_DIR / "SHA256SUMS").read_text().split("\n")
    listed = {}
    for line in filter(None, sums):
        digest, name = line.split()
        listed[name] = digest
    assert {
        "LICENSE",
        "build/three.module.min.js",
        "build/three.core.min.js",
        "examples/jsm/controls/OrbitControls.js",
    } == set(listed)
    for name, digest in listed.items():
        assert hashlib.sha256((THREE_DIR / name).read_bytes()).hexdigest() == digest, name
    core = (THREE_DIR / "build/three.core.min.js").read_text(encoding="utf-8")
    assert f'="{version.split(".")[1]}"' in core  # three's REVISION, e.g. "185"
    assert "MIT License" in (THREE_DIR / "LICENSE").read_text()


def test_page_loads_nothing_remote_and_declares_its_charset() -> None:
    html = (VIEWER_DIR / "index.html").read_text(encoding="utf-8")
    assert '<meta charset="utf-8">' in html.lower()
    assert '"three": "./static/vendor/three/build/three.module.min.js"' in html
    for f in VIEWER_DIR.iterdir():
        text = f.read_text(encoding="utf-8")
        assert not re.search(r"(src|href)=[\"']?(https?:)?//", text), f.name
        assert "cdn" not in text.lower(), f.name
        assert not re.search(r"from\s+[\"']https?:", text), f.name


def test_viewer_route_and_static_files(client) -> None:  # type: ignore[no-untyped-def]
    r = client.get("/viewer")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert r.text == (VIEWER_DIR / "index.html").read_text(encoding="utf-8")
    for path in (
        "/static/viewer/viewer.js",
        "/static/viewer/viewer.css",
        "/static/vendor/three/build/three.module.min.js",
        "/static/vendor/three/build/three.core.min.js",
        "/static/vendor/three/examples/jsm/controls/OrbitControls.js",
    ):
        got = client.get(path)
        assert got.status_code == 200, path
        assert got.headers["content-type"].split(";")[0] in ("text/javascript", "text/css"), path
    # the re-vendor script is not served
    assert client.get("/static/vendor/revendor-three.sh").status_code == 404
    assert "/viewer" not in client.get("/openapi.json").json()["paths"]


def test_demo_link_reproduces_the_documented_plan_exactly(client) -> None:  # type: ignore[no-untyped-def]
    r = client.get("/viewer/demo", follow_redirects=False)
    assert r.status_code == 307
    url = urlsplit(r.headers["location"])
    assert url.path == "/viewer"
    q = parse_qs(url.query)
    assert q["mesh"] == ["demo"]
    contacts = [[float(x) for x in c.split(",")] for c in q["contact"]]
    assert contacts == DEMO_POSITIONS  # bit for bit: the link plans the same contacts
    assert float(q["table"][0]) == DEMO_TABLE_Z
    assert float(q["finger_radius"][0]) == DEMO_FINGER[0]
    assert q["top_k"] == [str(DEMO_PLAN["top_k"])]


def test_viewer_query_of_normals_and_no_finger() -> None:
    query = viewer_query(
        {
            "mesh": {"id": "abc"},
            "contacts": [{"position": [0.1, 0, 0], "normal": [1, 0, 0]}],
            "friction": 0.3,
        }
    )
    assert query == "mesh=abc&contact=0.1,0.0,0.0,1.0,0.0,0.0&friction=0.3"


def test_viewer_query_carries_the_friction_law() -> None:
    """The plan's friction law is the Plan panel's control (its default, Coulomb, too: the CLI's
    ``--viewer`` link opens the plan it printed)."""
    for law in ("linearized", "coulomb"):
        query = viewer_query({"mesh": {"id": "abc"}, "method": "exact", "friction_model": law})
        assert query == f"mesh=abc&method=exact&friction_model={law}"


def test_viewer_query_of_a_load() -> None:
    """A load under the default gravity is the Load panel's ``mass``; ``max_force`` one number or
    one per contact; a load the panel cannot show (another gravity) is left out."""
    plan = {"mesh": {"id": "abc"}, "load": {"mass_kg": 0.3, "gravity": [0.0, 0.0, -9.81]}}
    assert viewer_query({**plan, "max_force": 10.0}) == "mesh=abc&mass=0.3&max_force=10.0"
    assert viewer_query({**plan, "max_force": [5, 6.5]}).endswith("&max_force=5.0,6.5")
    sideways = {"mass_kg": 0.3, "gravity": [9.81, 0.0, 0.0]}
    assert viewer_query({**plan, "load": sideways}) == "mesh=abc"
    lifted = {"mass_kg": 0.3, "acceleration": [0.0, 0.0, 2.0]}
    assert viewer_query({**plan, "load": lifted}) == "mesh=abc"


def test_viewer_files_ship_in_the_wheel(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Built from the committed files (as CI's clean clone is), the wheel has every file the page
    loads."""
    src = tmp_path / "src"
    tracked = subprocess.run(
        ["git", "ls-files", "-z"], cwd=ROOT, check=True, capture_output=True
    ).stdout.split(b"\0")
    for name in filter(None, tracked):
        path = Path(name.decode())
        if not (ROOT / path).is_file():
            continue
        (src / path).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / path, src / path)
    out = tmp_path / "wheel"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(src)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    (wheel,) = out.glob("*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    needed = [VIEWER_DIR / n for n in ("index.html", "viewer.js", "viewer.css")]
    needed += [p for p in THREE_DIR.rglob("*") if p.is_file()]
    for p in needed:
        assert f"service/{p.relative_to(STATIC.parent).as_posix()}" in names, p
    assert not any(n.endswith("revendor-three.sh") for n in names)


# ---------------------------------------------------------------- geometry


def test_geometry_of_the_demo_and_of_an_upload(client) -> None:  # type: ignore[no-untyped-def]
    r = client.get("/v1/meshes/demo/geometry")
    assert r.status_code == 200
    doc = MeshGeometry.model_validate(r.json())
    t = torus1225()
    assert doc.id == "demo" and doc.units == "m"
    assert np.array_equal(doc.vertices, np.asarray(t.vertices))  # exact: floats round-trip
    assert np.array_equal(doc.faces, np.asarray(t.faces))

    stl = bytes(box602().export(file_type="stl"))
    up = client.post("/v1/meshes?units=mm", content=stl, headers={"content-type": "model/stl"})
    assert up.status_code == 201, up.text
    geo = client.get(f"/v1/meshes/{up.json()['id']}/geometry").json()
    cleaned = load_mesh(stl, file_type="stl", units="mm").mesh
    assert np.array_equal(geo["vertices"], np.asarray(cleaned.vertices))
    assert np.array_equal(geo["faces"], np.asarray(cleaned.faces))
    assert len(geo["vertices"]) == up.json()["vertices"]


def test_geometry_of_an_unknown_mesh_is_a_404_problem(client) -> None:  # type: ignore[no-untyped-def]
    r = client.get("/v1/meshes/nope/geometry")
    assert r.status_code == 404
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["field"] == "mesh_id" and "nope" in r.json()["detail"]


def test_geometry_is_documented(client) -> None:  # type: ignore[no-untyped-def]
    doc = client.get("/openapi.json").json()
    op = doc["paths"]["/v1/meshes/{mesh_id}/geometry"]["get"]
    ok = op["responses"]["200"]["content"]["application/json"]["schema"]
    assert ok == {"$ref": "#/components/schemas/MeshGeometry"}
    assert "404" in op["responses"]
    plan_props = doc["components"]["schemas"]["PlanRequest"]["properties"]
    assert plan_props["return_heatmap"]["default"] is False
    assert "HeatmapOut" in doc["components"]["schemas"]


# ---------------------------------------------------------------- the heatmap


def test_plan_heatmap_is_the_ply_exports(client, demo_mesh, demo_result) -> None:  # type: ignore[no-untyped-def]
    r = client.post("/v1/plan", json={**DEMO_PLAN, "return_heatmap": True})
    assert r.status_code == 200, r.text
    doc = PlanResponse.model_validate(r.json())
    assert doc.heatmap is not None
    h = doc.heatmap
    ply = heatmap(demo_mesh, demo_result)
    assert np.array_equal(h.status, ply.vertex_attributes["status"])
    assert np.allclose(h.quality, ply.vertex_attributes["quality"], atol=1e-6)
    # the legend rebuilds the export's colours exactly
    legend = {e.status: np.array(e.colours) for e in h.legend}
    # (a plan without a hand: the hand-only statuses are not listed)
    plain = {s: c for s, c in STATUS_COLOURS.items() if s not in HAND_STATUSES}
    assert {s: tuple(c[0]) for s, c in legend.items() if s != 3} == plain
    status, quality = np.array(h.status), np.array(h.quality)
    rgb = np.zeros((len(status), 3))
    for s, colours in legend.items():
        if len(colours) == 1:
            rgb[status == s] = colours[0]
    good = status == 3
    rgb[good] = legend[3][0] + quality[good, None] * (legend[3][1] - legend[3][0])
    assert np.array_equal(np.rint(rgb), ply.visual.vertex_colors[:, :3])
    # every status occurs on the demo plan; ranked grasps are at their vertices
    assert set(status.tolist()) == {0, 1, 2, 3, 4, 5}
    assert all(status[g.candidate] == 5 for g in doc.grasps)
    # margins: the library's where feasible (and not marked), 0 elsewhere
    margin = np.array(h.margin)
    free = status == 3
    assert np.array_equal(margin[free], demo_result.margin[free])
    assert np.all(margin[status == 1] == 0.0) and np.all(margin[free] > 0)
    # not asked: not sent
    plain = client.post("/v1/plan", json=DEMO_PLAN).json()
    assert plain["heatmap"] is None


def test_heatmap_of_surface_samples_takes_the_nearest_candidate(demo_mesh) -> None:  # type: ignore[no-untyped-def]
    result = plan(
        demo_mesh,
        [Contact(position=p) for p in DEMO_POSITIONS],
        candidates="surface",
        samples=3000,
        seed=3,
        top_k=3,
    )
    states = vertex_states(demo_mesh, result)
    assert states.status.shape == (len(demo_mesh.mesh.vertices),)
    doc = heatmap_document(demo_mesh, result)
    assert doc["status"] == states.status.tolist()
    assert np.count_nonzero(states.status == 3) > 0
    assert np.all((states.quality >= 0) & (states.quality <= 1))


def test_inspecting_a_vertex_agrees_with_its_heatmap_margin(client) -> None:  # type: ignore[no-untyped-def]
    """The viewer asks /v1/force-closure for a clicked vertex (the snapped fixed contacts plus
    the vertex) under the plan's friction law: the same verdict as the plan's heatmap, and
    linearised the same margin (under Coulomb the whole grasp's conic margin is another
    number than the n-th finger test's certificate slack)."""
    v = np.asarray(torus1225().vertices)
    for law in ("linearized", "coulomb"):
        plan = {**DEMO_PLAN, "return_heatmap": True, "friction_model": law}
        doc = client.post("/v1/plan", json=plan).json()
        h = doc["heatmap"]
        fixed = [{"position": c["position"], "normal": c["normal"]} for c in doc["fixed_contacts"]]
        status = np.array(h["status"])
        picks = [int(np.flatnonzero(status == s)[k]) for s in (1, 2, 3) for k in (0, 7)]
        for i in picks:
            body = {
                "mesh": {"id": "demo"},
                "contacts": [*fixed, {"position": v[i].tolist()}],
                "friction": 0.5,
                "cone_edges": 8,
                "friction_model": law,
            }
            fc = client.post("/v1/force-closure", json=body).json()
            assert fc["force_closure"] == (status[i] in (2, 3)), (law, i)
            if law == "linearized":
                assert fc["margin"] == pytest.approx(h["margin"][i], rel=1e-9, abs=1e-12), i


# ---------------------------------------------------------------- the hand panel


def test_the_demo_hand_s_pose_comes_from_the_library(client) -> None:  # type: ignore[no-untyped-def]
    """The hand panel starts from GET /viewer/demo-hand: the library's demo pose, in the
    shape of a plan's ``hand``, for a hand the service knows."""
    doc = client.get("/viewer/demo-hand").json()
    assert doc == {
        "id": "demo-hand",
        "wrist": {
            "position": list(DEMO_HAND_WRIST[0]),
            "quaternion": list(DEMO_HAND_WRIST[1]),
        },
        "joints": DEMO_HAND_JOINTS,
        "finger": DEMO_HAND_FREE,
    }
    hand = client.get(f"/v1/hands/{doc['id']}").json()
    assert doc["finger"] in [f["name"] for f in hand["fingers"]]
    shapes = client.post(
        f"/v1/hands/{doc['id']}/shapes", json={"wrist": doc["wrist"], "joints": doc["joints"]}
    )
    assert shapes.status_code == 200, shapes.text
    assert len(shapes.json()["links"]) == len(hand["links"])
