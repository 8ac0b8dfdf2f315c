"""``POST /v1/forces``: the contact forces of a grasp over HTTP equal the library's on the
snapped contacts about the mesh's centre of mass; infeasible answers carry a certificate that
checks; solver trouble is a 200; bad values are 422s naming the field."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from pool_jobs import STARVED_TABLE

from planner import (
    ContactForces,
    Load,
    contact_forces,
    grip_force,
    limits,
    payload,
    snap_contacts,
    torus1225,
    verify_forces,
)
from planner.geometry.mesh import mesh_from_arrays
from service.cli import main as cli_main
from service.http.app import create_app
from service.models import (
    CUBE_FACES,
    CUBE_VERTICES,
    FORCES_EXAMPLES,
    ForcesRequest,
    ForcesResponse,
)
from service.settings import Settings

BOX = FORCES_EXAMPLES["two-fingers"]["value"]
DEMO = FORCES_EXAMPLES["demo-payload"]["value"]
G = 9.81


@pytest.fixture(scope="module")
def client() -> Any:
    with TestClient(create_app(Settings(pool_size=1))) as c:
        yield c


def _problem(r: Any, status: int, field: str, kind: str) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body: dict[str, Any] = r.json()
    assert body["field"] == field, body
    assert body["type"].endswith("/" + kind), body
    return body


def _snapped(mesh: Any, contacts: list[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
    rows = [c["position"] + (c.get("normal") or []) for c in contacts]
    snapped = snap_contacts(mesh, np.array(rows), min_contacts=1)
    return np.array([c.position for c in snapped]), np.array([c.normal for c in snapped])


def _cube() -> Any:
    return mesh_from_arrays(np.array(CUBE_VERTICES, float), np.array(CUBE_FACES))


def _demo() -> Any:
    t = torus1225()
    return mesh_from_arrays(np.asarray(t.vertices), np.asarray(t.faces))


def test_two_fingers_press_m_g_over_2_mu_as_the_library_says(client: TestClient) -> None:
    r = client.post("/v1/forces", json=BOX)
    assert r.status_code == 200, r.text
    doc = r.json()
    ForcesResponse.model_validate(doc)
    assert doc["status"] == "optimal" and doc["feasible"]
    mass, mu = BOX["load"]["mass_kg"], BOX["friction"]
    np.testing.assert_allclose(doc["normal_forces"], [mass * G / (2 * mu)] * 2, rtol=1e-6)
    cube = _cube()
    points, normals = _snapped(cube, BOX["contacts"])
    local = contact_forces(
        points, normals, load=Load(mass), friction=mu, center=cube.center_of_mass
    )
    extra = {"contacts", "payload", "grip"}
    assert {k: v for k, v in doc.items() if k not in extra} == local.to_dict()
    assert doc["payload"] is None and doc["grip"] is None
    np.testing.assert_allclose([c["position"] for c in doc["contacts"]], points)
    np.testing.assert_allclose([c["normal"] for c in doc["contacts"]], normals)


def test_payload_and_grip_are_the_librarys(client: TestClient) -> None:
    r = client.post("/v1/forces", json=DEMO)
    assert r.status_code == 200, r.text
    doc = r.json()
    mesh = _demo()
    points, normals = _snapped(mesh, DEMO["contacts"])
    center = mesh.center_of_mass
    most = payload(points, normals, max_force=DEMO["max_force"], center=center)
    grip = grip_force(points, normals, load=Load(DEMO["load"]["mass_kg"]), center=center)
    assert doc["payload"] == most.to_dict()
    assert doc["grip"] == grip.to_dict()
    assert doc["payload"]["mass_kg"] > 0 and doc["grip"]["feasible"]


def test_directions_reach_payload_and_grip(client: TestClient) -> None:
    up = [[0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]
    doc = client.post("/v1/forces", json={**DEMO, "directions": up}).json()
    assert np.shape(doc["payload"]["directions"]) == (2, 3)
    assert np.shape(doc["grip"]["needed"]) == (2,)


def test_frictionless_fingers_are_infeasible_with_a_certificate_that_checks(
    client: TestClient,
) -> None:
    body = FORCES_EXAMPLES["frictionless"]["value"]
    r = client.post("/v1/forces", json=body)
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["status"] == "infeasible" and not doc["feasible"] and doc["objective"] is None
    assert doc["certificate"]["gap"] < 0
    cube = _cube()
    points, normals = _snapped(cube, body["contacts"])
    result = ContactForces.from_dict(doc)
    check = verify_forces(
        points,
        normals,
        result,
        load=Load(body["load"]["mass_kg"]),
        friction=0.0,
        center=cube.center_of_mass,
    )
    assert check.valid, check.reasons


def test_solver_trouble_is_a_200_solver_error() -> None:
    """One interior-point iteration (pool_jobs.forces_in_one_iteration): the solver stops."""
    with TestClient(create_app(Settings(pool_size=1), job_table=STARVED_TABLE)) as c:
        r = c.post("/v1/forces", json=DEMO)
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["status"] == "solver_error" and not doc["feasible"], doc
    assert doc["certificate"] is None and doc["message"]


def test_every_example_runs_as_its_summary_says(client: TestClient) -> None:
    doc = client.app.openapi()  # type: ignore[attr-defined]
    documented = doc["paths"]["/v1/forces"]["post"]["requestBody"]["content"]["application/json"]
    assert documented["examples"] == FORCES_EXAMPLES
    for name, example in FORCES_EXAMPLES.items():
        r = client.post("/v1/forces", json=example["value"])
        assert r.status_code == 200, (name, r.text)
        expected = "infeasible" if "infeasible" in example["summary"] else "optimal"
        assert r.json()["status"] == expected, (name, r.json())


WRENCH = {"force": [0.0, 0.0, -1.0], "torque": [0.0, 0.0, 0.0]}


@pytest.mark.parametrize(
    ("change", "field", "kind", "detail"),
    [
        ({"load": {"mass_kg": -1.0}}, "load.mass_kg", "validation", "greater than 0"),
        ({"load": {"mass_kg": 0.3, "gravity": [0, 0, 1e5]}}, "load.gravity", "invalid-input", ""),
        ({"load": {"mass_kg": 0.3, "spin": 1}}, "load.spin", "validation", ""),
        ({"max_force": [5.0, -2.0]}, "max_force[1]", "invalid-input", "got -2.0"),
        ({"max_force": [5.0, 5.0, 5.0]}, "max_force", "invalid-input", "shape (2,)"),
        ({"max_force": 0.0}, "max_force", "validation", ""),
        ({"load": None}, "wrench", "invalid-input", "neither"),
        ({"wrench": WRENCH}, "wrench", "invalid-input", "both"),
        ({"wrench": {"force": [0, 0, 1]}}, "wrench.torque", "validation", ""),
        ({"payload": True}, "max_force", "invalid-input", ""),
        ({"grip": True, "load": None, "wrench": WRENCH}, "grip", "invalid-input", "load"),
        ({"friction": -0.1}, "friction", "validation", ""),
        ({"friction_model": "pyramid"}, "friction_model", "validation", ""),
        ({"objective": "min"}, "objective", "validation", ""),
        ({"contacts": []}, "contacts", "validation", ""),
        ({"contacts": [{"position": [0.2, 0.0, 0.0]}]}, "contacts[0]", "invalid-input", "0.15"),
        (
            {"directions": [[0.0, 0.0, 0.0]], "payload": True, "max_force": 9.0},
            "directions",
            "invalid-input",
            "",
        ),
    ],
)
def test_bad_input_names_the_field(
    client: TestClient, change: dict[str, Any], field: str, kind: str, detail: str
) -> None:
    body = {**copy.deepcopy(BOX), **change}
    got = _problem(client.post("/v1/forces", json=body), 422, field, kind)
    assert detail in got["detail"], got


def test_the_http_caps_are_the_libraries() -> None:
    props = ForcesRequest.model_json_schema()["properties"]
    assert props["contacts"]["maxItems"] == limits.FORCE_CONTACTS.http_max
    directions = next(s for s in props["directions"]["anyOf"] if s.get("type") == "array")
    assert directions["maxItems"] == limits.FORCE_DIRECTIONS.http_max


def test_an_unknown_mesh_is_a_404(client: TestClient) -> None:
    _problem(
        client.post("/v1/forces", json={**BOX, "mesh": {"id": "nope"}}),
        404,
        "mesh.id",
        "unknown-mesh",
    )


# ------------------------------------------------------------------------------------ the CLI

CLI_ARGS = ["--contact", "0.05,0,0", "--contact", "-0.05,0.0,0.0", "--mass", "0.3"]
CLI_ARGS += ["--max-force", "10", "--payload", "--grip"]


@pytest.fixture(scope="module")
def cube_stl(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("mesh") / "cube.stl"
    path.write_bytes(bytes(_cube().mesh.export(file_type="stl")))
    return path


def test_cli_json_is_the_rest_document(
    client: TestClient, cube_stl: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    up = client.post(
        "/v1/meshes", content=cube_stl.read_bytes(), headers={"content-type": "model/stl"}
    )
    assert up.status_code == 201, up.text
    body = {
        "mesh": {"id": up.json()["id"]},
        "contacts": [{"position": [0.05, 0, 0]}, {"position": [-0.05, 0, 0]}],
        "load": {"mass_kg": 0.3},
        "max_force": 10.0,
        "payload": True,
        "grip": True,
    }
    rest = client.post("/v1/forces", json=body).json()
    assert cli_main(["forces", str(cube_stl), *CLI_ARGS, "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == rest


def test_cli_table_lists_each_contact(cube_stl: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["forces", str(cube_stl), *CLI_ARGS]) == 0
    out = capsys.readouterr().out
    assert ": optimal, max_normal 2.943" in out, out
    rows = [line.split() for line in out.splitlines() if line.strip()[:1].isdigit()]
    assert [r[:3] for r in rows] == [["0", "2.9430", "1.4715"], ["1", "2.9430", "1.4715"]], out
    assert "payload: 0.7208 kg" in out and "grip force: 4.162 N per finger" in out, out


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--mass", "-1"], "load.mass_kg"),
        (["--mass", "0.3", "--max-force", "1,2,3"], "max_force"),
        (["--gravity", "0,0,-9.81"], "gravity"),
        (["--mass", "0.3", "--grip", "--wrench", "0,0,-1,0,0,0"], "wrench"),
    ],
)
def test_cli_bad_input_names_the_field(
    cube_stl: Path, capsys: pytest.CaptureFixture[str], args: list[str], field: str
) -> None:
    contacts = ["--contact", "0.05,0,0", "--contact", "-0.05,0,0"]
    assert cli_main(["forces", str(cube_stl), *contacts, *args]) == 2
    assert f"error: {field}:" in capsys.readouterr().err
