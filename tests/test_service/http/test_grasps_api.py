"""The faces of whole-grasp synthesis: ``POST /v1/grasps`` and ``grasp-planner synthesize``
(one document for both), their errors, and the request deadline."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
from fastapi.testclient import TestClient
from pool_jobs import STEPPED_TABLE

from planner.closure.classic import hull_force_closure
from planner.closure.wrenches import primitive_wrenches
from planner.geometry.mesh import load_mesh
from planner.geometry.objects import DEMO_FINGER, torus1225
from service.cli import main as cli_main
from service.http.app import create_app
from service.models import GRASPS_EXAMPLES, GraspsRequest, GraspsResponse
from service.settings import Settings

DEMO = GRASPS_EXAMPLES["demo"]["value"]
#: a quick request (few attempts): what the tests ask unless they say otherwise
QUICK: dict[str, Any] = {**DEMO, "count": 3, "attempts": 3, "cone_edges": 6, "seed": 5}


@pytest.fixture(scope="module")
def client() -> Any:
    with TestClient(create_app(Settings(pool_size=1))) as c:
        yield c


@pytest.fixture(scope="module")
def torus_stl(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("mesh") / "torus.stl"
    path.write_bytes(bytes(torus1225().export(file_type="stl")))
    return path


def _problem(r: Any, status: int, field: str, kind: str) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body: dict[str, Any] = r.json()
    assert body["field"] == field, body
    assert body["type"].endswith("/" + kind), body
    return body


def test_the_documented_example_answers_the_documented_model(client: TestClient) -> None:
    r = client.post("/v1/grasps", json=DEMO)
    assert r.status_code == 200, r.text
    doc = r.json()
    model = GraspsResponse.model_validate(doc)
    assert set(doc) == set(GraspsResponse.model_fields)
    assert len(model.grasps) == DEMO["count"] and doc["strategy"] == "guided"
    assert not any("time budget" in w for w in doc["warnings"]), doc["warnings"]
    # each grasp as the document gives it is force closure on the demo mesh
    mesh = torus1225()
    c = np.asarray(doc["center_of_mass"])
    for g in doc["grasps"]:
        p = np.array([x["position"] for x in g["contacts"]])
        n = np.array([x["normal"] for x in g["contacts"]])
        np.testing.assert_allclose(
            p, np.asarray(mesh.vertices)[[x["candidate"] for x in g["contacts"]]]
        )
        w = primitive_wrenches(p, n, DEMO["friction"], DEMO["cone_edges"], c, doc["torque_scale"])
        assert hull_force_closure(w.reshape(-1, 6)).force_closure
        assert g["collision_free"] is True and g["clearance"] >= DEMO_FINGER[2]
        assert 0 <= g["certificate"]["finger"] < DEMO["fingers"]


def test_rest_and_cli_give_the_same_document(
    client: TestClient, torus_stl: Path, capsys: Any
) -> None:
    """The CLI's --json is the REST document: the same mesh file uploaded and synthesised over
    HTTP, and given to ``grasp-planner synthesize``, with the same options."""
    up = client.post(
        "/v1/meshes", content=torus_stl.read_bytes(), headers={"content-type": "model/stl"}
    )
    assert up.status_code == 201, up.text
    table = float(np.asarray(load_mesh(torus_stl).mesh.vertices)[:, 2].min())
    body = {
        "mesh": {"id": up.json()["id"]},
        "fingers": 4,
        "count": 3,
        "friction": 0.5,
        "cone_edges": 6,
        "finger": {"radius": 0.004, "length": 0.03, "clearance": 0.001},
        "obstacles": [{"type": "plane", "point": [0, 0, table], "normal": [0, 0, 1]}],
        "min_separation": 0.012,
        "attempts": 3,
        "seed": 11,
    }
    rest = client.post("/v1/grasps", json=body)
    assert rest.status_code == 200, rest.text
    argv = [
        "synthesize",
        str(torus_stl),
        "--fingers", "4",
        "--count", "3",
        "--friction", "0.5",
        "--cone-edges", "6",
        "--finger-radius", "0.004",
        "--finger-length", "0.03",
        "--clearance", "0.001",
        "--table", repr(table),
        "--min-separation", "0.012",
        "--attempts", "3",
        "--seed", "11",
        "--json",
        "--quiet",
    ]  # fmt: skip
    assert cli_main(argv) == 0
    cli = json.loads(capsys.readouterr().out)
    assert set(cli) == set(rest.json()) == set(GraspsResponse.model_fields)
    a, b = dict(cli), dict(rest.json())
    assert a.pop("timings_ms").keys() == b.pop("timings_ms").keys()
    assert a == b and a["grasps"]


def test_the_cli_prints_a_table(torus_stl: Path, capsys: Any) -> None:
    argv = [str(torus_stl), "--fingers", "3", "--count", "2", "--attempts", "2", "--quiet"]
    assert cli_main(["synthesize", *argv]) == 0
    out = capsys.readouterr().out
    assert "grasps of 3 fingers (guided" in out
    assert "rank  epsilon   margin  min_mu clear_mm  candidates" in out
    rows = [line.split() for line in out.splitlines() if line.strip().startswith(("1 ", "2 "))]
    assert len(rows) == 2 and all(len(r) == 5 + 3 for r in rows)


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--fingers", "1"], "fingers: expected an integer >= 3"),
        (["--count", "0"], "count: expected an integer >= 1"),
        (["--table", "1.0", "--finger-radius", "0.004"], "clear of the obstacles"),
    ],
)
def test_the_cli_reports_bad_input(
    torus_stl: Path, capsys: Any, argv: list[str], says: str
) -> None:
    code = cli_main(["synthesize", str(torus_stl), "--quiet", *argv])
    out = capsys.readouterr()
    if "clear of the obstacles" in says:  # an impossible table is an answer, not an error
        assert code == 0 and "warning: only 0 of 1225 candidates are clear" in out.out
    else:
        assert code == 2 and f"grasp-planner: error: {says}" in out.err


@pytest.mark.parametrize(
    ("change", "status", "field", "kind"),
    [
        ({"fingers": 1}, 422, "fingers", "validation"),
        ({"fingers": 2}, 422, "fingers", "validation"),
        ({"fingers": 100}, 422, "fingers", "validation"),
        ({"count": 0}, 422, "count", "validation"),
        ({"count": 101}, 422, "count", "validation"),
        ({"friction": 0}, 422, "friction", "validation"),
        ({"cone_edges": 2}, 422, "cone_edges", "validation"),
        ({"strategy": "annealing"}, 422, "strategy", "validation"),
        ({"min_separation": -0.01}, 422, "min_separation", "validation"),
        ({"time_budget_s": 0}, 422, "time_budget_s", "validation"),
        ({"attempts": 0}, 422, "attempts", "validation"),
        ({"candidates": {"source": "faces"}}, 422, "candidates.source", "validation"),
        ({"contacts": []}, 422, "contacts", "validation"),
        ({"friction_model": "coulomb"}, 422, "friction_model", "invalid-input"),
        ({"torsional_friction": 1e-9}, 422, "torsional_friction", "invalid-input"),
        ({"mesh": {"id": "0123abcd"}}, 404, "mesh.id", "unknown-mesh"),
    ],
)
def test_bad_requests_name_their_field(
    client: TestClient, change: dict[str, Any], status: int, field: str, kind: str
) -> None:
    body = {**QUICK, **change}
    _problem(client.post("/v1/grasps", json=body), status, field, kind)


def test_a_flat_inline_mesh_is_invalid_input(client: TestClient) -> None:
    flat = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    mesh = {"vertices": [[x, y, 0.0] for x, y, _ in flat.vertices], "faces": flat.faces.tolist()}
    body = _problem(
        client.post("/v1/grasps", json={**QUICK, "mesh": mesh}), 422, "mesh", "invalid-input"
    )
    assert "flat" in body["detail"]


def test_an_impossible_table_is_200_with_no_grasp_and_a_warning(client: TestClient) -> None:
    body = copy.deepcopy(QUICK)
    body["obstacles"][0]["point"] = [0.0, 0.0, 1.0]  # a table above the whole torus
    r = client.post("/v1/grasps", json=body)
    assert r.status_code == 200, r.text
    assert r.json()["grasps"] == []
    assert any("clear of the obstacles" in w for w in r.json()["warnings"])
    assert r.json()["ended_by"] == "no_candidates"  # why, for a program as for a person


def test_the_budget_is_capped_to_fit_the_request_deadline() -> None:
    """A budget longer than the deadline would end in a 504 with nothing: it is cut to 80% of
    the deadline and the grasps found by then are answered, with warnings saying both. The
    worker's search reads a clock that advances 0.5 s a reading (pool_jobs.STEPPED_TABLE), so
    the 24 s run out after the same ~48 readings on any machine, long before the real 30 s."""
    app = create_app(Settings(pool_size=1, deadline_s=30.0), job_table=STEPPED_TABLE)
    with TestClient(app) as c:
        body = {**QUICK, "time_budget_s": 100.0, "attempts": 100_000, "count": 5}
        r = c.post("/v1/grasps", json=body)
    assert r.status_code == 200, r.text
    warnings = r.json()["warnings"]
    assert warnings[0].startswith("time_budget_s 100 s is capped at 24 s"), warnings
    assert any("time budget of 24 s ran out" in w for w in warnings), warnings
    assert r.json()["grasps"]


def test_the_request_model_example_is_the_demo() -> None:
    assert GraspsRequest.model_config["json_schema_extra"]["examples"][0] == DEMO  # type: ignore[index]
    assert GraspsRequest.model_validate(DEMO).fingers == 4
