"""The API's documentation, without a browser: the vendored Swagger UI, the /docs page's HTML,
the assets in an installed wheel, every problem type (its table, its examples, the code that
raises it) and every request example of the OpenAPI document, run against the service.

What the page looks like in a browser is tested in ``tests/test_service/http/test_docs_page.py``.
"""

from __future__ import annotations

import ast
import base64
import contextlib
import functools
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from doc_pages import page
from fastapi import FastAPI
from fastapi.testclient import TestClient
from pool_jobs import TABLE, Gate, plan_gate
from starlette.exceptions import HTTPException as StarletteHTTPException

from service.http.access import write_operations
from service.http.app import SWAGGER_DIR, create_app
from service.http.openapi import operation_problems, operations
from service.models import (
    DEMO_PLAN,
    FC_EXAMPLES,
    GRASPS_EXAMPLES,
    MESH_LIST_EXAMPLE,
    MESH_OUT_EXAMPLE,
    PLAN_EXAMPLES,
    UPLOAD_OBJ_EXAMPLE,
)
from service.problems import PROBLEM, PROBLEM_TYPES
from service.settings import Settings

ROOT = Path(__file__).resolve().parents[3]
#: the files the /docs page loads, and the licences that come with them
ASSETS = ["swagger-ui-bundle.js", "swagger-ui.css", "favicon-32x32.png"]
LICENCES = ["LICENSE", "NOTICE", "swagger-ui-bundle.js.LICENSE.txt"]


@pytest.fixture(scope="module")
def app() -> FastAPI:
    """An app that is not started: enough for the page, its assets and the document."""
    return create_app(Settings(preload_demo=False))


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    with TestClient(create_app(Settings(pool_size=1))) as c:
        yield c


# ------------------------------------------------------------------------ Swagger UI, vendored


def _pins() -> tuple[str, str]:
    script = (SWAGGER_DIR / "vendor.sh").read_text()
    version = re.search(r'VERSION="\$\{1:-([^}]+)\}"', script)
    integrity = re.search(r'INTEGRITY="\$\{2:-([^}]+)\}"', script)
    assert version and integrity, "vendor.sh lost its pins"
    return version.group(1), integrity.group(1)


def test_vendored_swagger_ui_is_the_pinned_v5() -> None:
    """The committed files are the version vendor.sh pins (>= 5, the first that reads the
    OpenAPI 3.1 FastAPI emits), and the bundle itself says so."""
    version, integrity = _pins()
    assert int(version.split(".")[0]) >= 5, version
    assert (SWAGGER_DIR / "VERSION").read_text().split() == ["swagger-ui-dist", version, integrity]
    bundle = (SWAGGER_DIR / "swagger-ui-bundle.js").read_text(encoding="utf-8")
    assert f'"{version}"' in bundle  # the version string compiled into the bundle
    assert "Apache License" in (SWAGGER_DIR / "LICENSE").read_text()
    for name in ASSETS + LICENCES:
        assert (SWAGGER_DIR / name).stat().st_size > 0, name


def test_docs_page_is_local_and_declares_its_charset(app: FastAPI) -> None:
    client = TestClient(app)
    r = client.get("/docs")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    html = r.text
    # the one absolute URL: the link to the documentation site (not loaded by the page)
    link = re.search(r'<p id="grasp-docs-link".*?</p>\n', html, re.S)
    assert link and '<a href="http://127.0.0.1:8001/">' in link.group(0), html
    html = html.replace(link.group(0), "")
    head = html[html.index("<head>") : html.index("</head>")]
    assert head[len("<head>") :].lstrip().startswith('<meta charset="utf-8">'), head
    assert "http://" not in html and "https://" not in html and "//cdn" not in html
    refs = re.findall(r'(?:src|href)="([^"]+)"', html)
    assert sorted(refs) == sorted(f"/static/swagger/{a}" for a in ASSETS), refs
    types = {".js": "javascript", ".css": "text/css", ".png": "image/png"}
    for ref in refs:
        asset = client.get(ref)
        assert asset.status_code == 200, ref
        assert types[Path(ref).suffix] in asset.headers["content-type"], asset.headers
        assert asset.content == (SWAGGER_DIR / Path(ref).name).read_bytes()
    assert '"url": "/openapi.json"' in html


def test_docs_page_links_to_the_documentation_site(monkeypatch: pytest.MonkeyPatch) -> None:
    """GRASP_DOCS_URL is the link above Swagger UI (escaped); empty: no link; anything but an
    http(s) URL stops the settings with a message naming it."""
    monkeypatch.setenv("GRASP_DOCS_URL", "http://lab-pc:8001/grasp/?v=1&x=<b>")
    html = TestClient(create_app(Settings(preload_demo=False))).get("/docs").text
    assert '<a href="http://lab-pc:8001/grasp/?v=1&amp;x=&lt;b&gt;">' in html, html
    assert "x=<b>" not in html
    html = TestClient(create_app(Settings(preload_demo=False, docs_url=""))).get("/docs").text
    assert "grasp-docs-link" not in html and "http://" not in html
    for bad in ("ftp://lab-pc/docs", "127.0.0.1:8001", "docs/"):
        with pytest.raises(ValueError, match=r"docs_url: expected an http or https URL"):
            Settings(docs_url=bad)


def test_every_setting_is_in_the_settings_page() -> None:
    """docs/service/settings.md has a row for every field of service.settings.Settings."""
    table = page("service/settings.md")
    for name in Settings.model_fields:
        assert f"`GRASP_{name.upper()}`" in table, f"docs/service/settings.md lacks GRASP_{name}"


def test_docs_page_follows_the_root_path(app: FastAPI) -> None:
    """Behind a proxy that mounts the service under a prefix, the page asks for its assets and
    its document under that prefix."""
    html = TestClient(app, root_path="/grasp").get("/docs").text
    assert 'src="/grasp/static/swagger/swagger-ui-bundle.js"' in html
    assert '"url": "/grasp/openapi.json"' in html


def test_an_installed_wheel_serves_the_docs_assets(tmp_path: Path) -> None:
    """A regular (non-editable) install carries the static files: build the wheel from a copy
    of the sources, install it into a directory, and serve /docs from there."""
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "planner", "service"):
        if (ROOT / name).is_dir():
            shutil.copytree(
                ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc")
            )
        else:
            shutil.copy2(ROOT / name, src / name)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(
        [*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp_path / "dist"), "."],
        cwd=src,
        check=True,
        timeout=300,
    )
    (wheel,) = (tmp_path / "dist").glob("grasp_planner-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for name in ASSETS + LICENCES:
        assert f"service/static/swagger/{name}" in names, sorted(names)
    assert "service/static/swagger/vendor.sh" not in names
    site = tmp_path / "site"
    subprocess.run(
        [*pip, "install", "--no-deps", "--target", str(site), str(wheel)], check=True, timeout=300
    )
    check = (
        "import service.http.app as a, sys\n"
        f"assert a.__file__.startswith({str(site)!r}), a.__file__\n"
        "from fastapi.testclient import TestClient\n"
        "from service.settings import Settings\n"
        "c = TestClient(a.create_app(Settings(preload_demo=False)))\n"
        "assert c.get('/docs').status_code == 200\n"
        "for f in ('swagger-ui-bundle.js', 'swagger-ui.css', 'favicon-32x32.png'):\n"
        "    r = c.get('/static/swagger/' + f)\n"
        "    assert r.status_code == 200 and len(r.content) > 500, (f, r.status_code)\n"
        "print('served from', a.__file__)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = subprocess.run(
        [sys.executable, "-c", check],
        cwd=tmp_path,  # not the repository: the installed copy must be the one imported
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert str(site) in out.stdout


# ------------------------------------------------------------------------------ problem types


def _problem_sites() -> list[tuple[str, int | None, str, str]]:
    """Every problem the service's code can build: (file:line, status or None when computed,
    title, kind), from the calls of ``ProblemError`` in every module of service/."""
    sites = []
    for path in sorted((ROOT / "service").rglob("*.py")):
        sites += _problem_sites_in(path)
    return sites


def _problem_sites_in(path: Path) -> list[tuple[str, int | None, str, str]]:
    sites = []
    where = path.relative_to(ROOT)
    for node in ast.walk(ast.parse(path.read_text())):
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)):
            continue
        if node.func.id not in ("ProblemError", "problem") or len(node.args) < 2:
            continue
        status_node, title_node = node.args[0], node.args[1]
        if not isinstance(title_node, ast.Constant):
            continue  # re-raising a ProblemError's own title and kind
        title = str(title_node.value)
        kind = title.lower().replace(" ", "-")
        for kw in node.keywords:
            if kw.arg == "kind" and isinstance(kw.value, ast.Constant):
                kind = str(kw.value.value)
        status = status_node.value if isinstance(status_node, ast.Constant) else None
        sites.append((f"{where}:{node.lineno}", status, title, kind))
    return sites


def test_every_problem_the_code_raises_is_documented() -> None:
    sites = _problem_sites()
    assert len(sites) > 20
    for line, status, title, kind in sites:
        assert kind in PROBLEM_TYPES, f"{line}: {kind!r} is not in the table"
        documented = PROBLEM_TYPES[kind]
        assert title == documented.title, f"{line}: {title!r} vs {documented}"
        if status is not None:
            assert status == documented.status, f"{line}: {status} vs {documented}"
    assert {kind for *_, kind in sites} == set(PROBLEM_TYPES), "a documented type is never used"


def test_the_service_page_lists_every_problem_type() -> None:
    text = page("service/index.md")
    for p in PROBLEM_TYPES.values():
        row = f"| `{p.uri}` | {p.status or 'any'} | {p.when} |"
        assert row in text, f"docs/service/index.md lacks the row\n{row}"


def test_the_api_description_lists_every_problem_type(app: FastAPI) -> None:
    description = app.openapi()["info"]["description"]
    for p in PROBLEM_TYPES.values():
        assert f"| `{p.kind}` | {p.status or 'any'} |" in description, p.kind


def test_every_operation_documents_an_example_of_each_of_its_problems(app: FastAPI) -> None:
    doc = app.openapi()
    writes = write_operations(app.routes)
    for (method, path), kinds in operation_problems(app.routes, writes).items():
        responses = doc["paths"][path][method]["responses"]
        for kind in kinds:
            p = PROBLEM_TYPES[kind]
            content = responses[str(p.status)]["content"][PROBLEM]
            assert content["schema"] == {"$ref": "#/components/schemas/Problem"}
            example = content["examples"][kind]["value"]
            assert example["type"] == p.uri and example["status"] == p.status
            assert example["title"] == p.title and example["detail"]
        statuses = {PROBLEM_TYPES[k].status for k in kinds}
        documented = {int(c) for c in responses if int(c) >= 400}
        assert documented == statuses, f"{method} {path}: {documented} vs {statuses}"


def _same_problem(got: Any, example: dict[str, Any], exact: bool = True) -> None:
    """``got`` (a response) answers the documented ``example``: the same body, or with
    ``exact=False`` the same body up to the numbers in ``detail`` (limits, timings)."""
    assert got.headers["content-type"].startswith(PROBLEM), got.headers
    body = got.json()
    assert got.status_code == example["status"], body
    if exact:
        assert body == example
        return
    assert {k: v for k, v in body.items() if k != "detail"} == {
        k: v for k, v in example.items() if k != "detail"
    }
    number = r"-?\d+(?:\.\d+)?"
    pattern = number.join(re.escape(part) for part in re.split(number, example["detail"]))
    assert re.fullmatch(pattern, body["detail"]), (body["detail"], example["detail"])


@functools.cache
def _routes() -> tuple[Any, ...]:
    return tuple(create_app(Settings(preload_demo=False)).routes)


def _example(kind: str, method: str = "post", path: str = "/v1/plan") -> dict[str, Any]:
    """The example of ``kind`` the route of ``method path`` declares (those of access: the
    type's own)."""
    for entry in operations(_routes())[(method, path)].responses.values():
        examples = entry.get("content", {}).get(PROBLEM, {}).get("examples", {})
        if kind in examples:
            return dict(examples[kind]["value"])
    return PROBLEM_TYPES[kind].example()


def _wait(predicate: Any, timeout: float = 10.0) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.01)


def test_every_documented_problem_example_is_what_the_service_answers() -> None:
    """Each example in the table, provoked for real (the numbers of limits and timings may
    differ: these run with small limits and a short deadline)."""
    limits = Settings(pool_size=1, queue_size=0, deadline_s=1.5, max_body_bytes=256 * 1024)
    with TestClient(
        create_app(limits.model_copy(update={"max_mesh_faces": 500}), job_table=TABLE)
    ) as c:
        far = [dict(x) for x in DEMO_PLAN["contacts"]]
        far[1] = {"position": [0.0, 0.0, 0.5]}
        json_type = {"content-type": "application/json"}
        _same_problem(
            c.post("/v1/plan", content=b"{not json", headers=json_type), _example("malformed-body")
        )
        _same_problem(
            c.post("/v1/plan", json={**DEMO_PLAN, "mesh": {"id": "0123abcd"}}),
            _example("unknown-mesh"),
        )
        for method in ("get", "delete"):
            _same_problem(
                c.request(method.upper(), "/v1/meshes/0123abcd"),
                _example("unknown-mesh", method, "/v1/meshes/{mesh_id}"),
            )
        _same_problem(c.get("/no/such/path"), _example("not-found"))
        _same_problem(c.put("/v1/plan"), _example("method-not-allowed"))
        _same_problem(c.delete("/v1/meshes/demo"), _example("built-in"))
        _same_problem(
            c.post("/v1/meshes", content=b"\0" * 300_000, headers={"content-type": "model/stl"}),
            _example("payload-too-large"),
            exact=False,
        )
        faces = [[0, 1, 2]] * 600
        arrays = {"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": faces}
        _same_problem(
            c.post("/v1/plan", json={**DEMO_PLAN, "mesh": arrays}), _example("mesh-limit"), False
        )
        _same_problem(
            c.post("/v1/plan", json={**DEMO_PLAN, "friction": -1}), _example("validation")
        )
        _same_problem(
            c.post("/v1/plan", json={**DEMO_PLAN, "contacts": far}), _example("invalid-input")
        )
        _same_problem(
            c.post(
                "/v1/meshes",
                params={"format": "stl"},
                files={"file": ("box.obj", UPLOAD_OBJ_EXAMPLE.encode())},
            ),
            _example("invalid-input", "post", "/v1/meshes"),
        )
        pool = c.app.state.pool
        # overloaded: the only worker busy (on a job that waits until the gate opens), no room
        # to wait
        with Gate("docs-busy") as gate:
            busy = c.portal.start_task_soon(pool.run, "block", {"gate": gate.name}, 60.0)
            gate.wait_arrived()
            _same_problem(c.post("/v1/plan", json=DEMO_PLAN), _example("overloaded"))
        busy.result(timeout=60)
        # deadline: a plan held at its gate far beyond the 1.5 s deadline
        held = {**DEMO_PLAN, "candidates": {**DEMO_PLAN["candidates"], "seed": 3}}
        with plan_gate(3, hold_s=60.0) as gate:
            _same_problem(c.post("/v1/plan", json=held), _example("deadline"), exact=False)
            assert gate.arrived == 1  # it was running (not refused before it started)
    # worker-died: the worker is killed while it runs the (held) plan; a deadline that cannot
    # come first, however long the replacement worker above takes to start
    patient = limits.model_copy(update={"deadline_s": 120.0})
    with TestClient(create_app(patient, job_table=TABLE)) as c:
        pool = c.app.state.pool
        answers: list[Any] = []
        with plan_gate(3) as gate:
            request = threading.Thread(target=lambda: answers.append(c.post("/v1/plan", json=held)))
            request.start()
            gate.wait_arrived()  # the job has reached the worker
            for pid in pool.pids:
                os.kill(pid, signal.SIGKILL)
            request.join(timeout=60)
        (died,) = answers
        assert died.status_code == 503 and died.headers["retry-after"] == "1", died.text
        assert died.json()["detail"].startswith("the worker died (")
        assert died.json()["detail"].endswith("); it was replaced, retry")
        assert {k: v for k, v in died.json().items() if k != "detail"} == {
            k: v for k, v in _example("worker-died").items() if k != "detail"
        }
    # not-ready: the pool has stopped with the app's lifespan
    with TestClient(create_app(Settings(pool_size=1, preload_demo=False))) as stopped:
        pass
    _same_problem(
        stopped.post(
            "/v1/meshes", content=UPLOAD_OBJ_EXAMPLE, headers={"content-type": "model/obj"}
        ),
        _example("not-ready"),
    )


def test_every_store_problem_example_is_what_the_service_answers(tmp_path: Path) -> None:
    """The mesh store's problems (service/store/durable.py), provoked for real: a damaged file, a
    store directory that became a file, and a full disk (ENOSPC raised by the write)."""
    import errno

    root = tmp_path / "meshes"
    settings = Settings(pool_size=1, store_dir=str(root))
    obj = {"content-type": "model/obj"}
    with TestClient(create_app(settings)) as c:
        assert c.post("/v1/meshes", content=UPLOAD_OBJ_EXAMPLE, headers=obj).status_code == 201
    cube = MESH_OUT_EXAMPLE["id"]
    data = bytearray((root / f"{cube}.mesh").read_bytes())
    data[-5] ^= 0x01
    (root / f"{cube}.mesh").write_bytes(bytes(data))
    with TestClient(create_app(settings)) as c:
        plan = {**DEMO_PLAN, "mesh": {"id": cube}}
        _same_problem(c.post("/v1/plan", json=plan), _example("mesh-damaged"))
        for path in ("/v1/meshes/{mesh_id}", "/v1/meshes/{mesh_id}/geometry"):
            _same_problem(c.get(path.format(mesh_id=cube)), _example("mesh-damaged", "get", path))
        store = c.app.state.store

        def full(target: Path, data: bytes) -> None:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        store._write = full
        _same_problem(
            c.post("/v1/meshes", content=UPLOAD_OBJ_EXAMPLE, headers=obj),
            _example("store-full", "post", "/v1/meshes"),
        )
        del store._write
        shutil.rmtree(root)
        root.write_text("the store's directory is a file now")
        _same_problem(
            c.post("/v1/meshes", content=UPLOAD_OBJ_EXAMPLE, headers=obj),
            _example("store-unavailable", "post", "/v1/meshes"),
        )
        _same_problem(c.post("/v1/plan", json=plan), _example("store-unavailable"))
        grasp = {**FC_EXAMPLES["demo"]["value"], "mesh": plan["mesh"]}
        _same_problem(
            c.post("/v1/force-closure", json=grasp),
            _example("store-unavailable", "post", "/v1/force-closure"),
        )
        _same_problem(c.get("/v1/meshes"), _example("store-unavailable", "get", "/v1/meshes"))
        for method, path in (
            ("get", "/v1/meshes/{mesh_id}/geometry"),
            ("delete", "/v1/meshes/{mesh_id}"),
        ):
            _same_problem(
                c.request(method.upper(), path.format(mesh_id=cube)),
                _example("store-unavailable", method, path),
            )
        # a FIFO under the mesh's name (its open would block until a writer came): refused
        root.unlink()
    with TestClient(create_app(settings)) as c:
        os.mkfifo(root / f"{cube}.mesh")
        path = "/v1/meshes/{mesh_id}"
        _same_problem(
            _unblocked(root / f"{cube}.mesh", lambda: c.get(path.format(mesh_id=cube))),
            _example("store-unavailable", "get", path),
        )


def _unblocked(fifo: Path, fn: Any) -> Any:
    """``fn()`` in a thread; if it still runs after 30 s (blocked opening ``fifo``), the FIFO
    is opened for writing to release it and the test fails instead of hanging."""
    out: list[Any] = []
    t = threading.Thread(target=lambda: out.append(fn()), daemon=True)
    t.start()
    t.join(30.0)
    if t.is_alive():
        with contextlib.suppress(OSError):
            os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        t.join(10.0)
        pytest.fail(f"blocked on the FIFO {fifo.name} for 30 s")
    return out[0]


def test_a_new_operation_documents_its_422_as_a_problem() -> None:
    """A route added without problems of its own declared still documents the 422 it can
    answer as problem+json (not FastAPI's plain-JSON default), and answers it so."""
    app = create_app(Settings(preload_demo=False))

    @app.get("/v1/echo")
    async def echo(n: int) -> dict[str, int]:
        return {"n": n}

    response = app.openapi()["paths"]["/v1/echo"]["get"]["responses"]["422"]
    assert list(response["content"]) == [PROBLEM]
    assert response["content"][PROBLEM]["examples"]["validation"]["value"]["status"] == 422
    assert "HTTPValidationError" not in app.openapi()["components"]["schemas"]
    r = TestClient(app).get("/v1/echo?n=x")
    assert r.status_code == 422 and r.json()["type"] == PROBLEM_TYPES["validation"].uri


def test_internal_and_other_framework_errors_are_typed() -> None:
    app = create_app(Settings(preload_demo=False))

    @app.get("/boom")
    async def boom() -> None:
        raise RuntimeError("a bug")

    @app.get("/teapot")
    async def teapot() -> None:
        raise StarletteHTTPException(418, "short and stout")

    c = TestClient(app, raise_server_exceptions=False)
    _same_problem(c.get("/boom"), _example("internal"))
    r = c.get("/teapot")
    assert r.status_code == 418 and r.json()["type"] == PROBLEM_TYPES["http-error"].uri


# ------------------------------------------------------------------------- request examples


def test_every_request_example_runs(client: TestClient) -> None:
    """Every example of the plan, force-closure and grasps bodies runs as documented: plans
    find grasps, whole grasps get the verdict their summary states, syntheses return as many
    grasps as they ask for (within their time budget)."""
    doc = client.app.openapi()  # type: ignore[attr-defined]
    for path, examples in [
        ("/v1/plan", PLAN_EXAMPLES),
        ("/v1/force-closure", FC_EXAMPLES),
        ("/v1/grasps", GRASPS_EXAMPLES),
    ]:
        documented = doc["paths"][path]["post"]["requestBody"]["content"]["application/json"]
        assert documented["examples"] == examples
        for name, example in examples.items():
            r = client.post(path, json=example["value"])
            assert r.status_code == 200, (path, name, r.text)
            if path == "/v1/plan":
                assert r.json()["grasps"], (name, r.json()["warnings"])
            elif path == "/v1/grasps":
                assert len(r.json()["grasps"]) == example["value"]["count"], (name, r.json())
                assert not any("time budget" in w for w in r.json()["warnings"]), r.json()
            else:
                expected = "not force closure" not in example["summary"]
                assert r.json()["force_closure"] is expected, (name, r.json())
    assert next(iter(PLAN_EXAMPLES.values()))["value"] == DEMO_PLAN  # what "Try it out" fills in


def test_the_inline_mesh_forms_agree(client: TestClient) -> None:
    """The arrays example and the base64 STL example are the same cube: same plan."""
    by_arrays = client.post("/v1/plan", json=PLAN_EXAMPLES["inline-arrays"]["value"]).json()
    by_file = client.post("/v1/plan", json=PLAN_EXAMPLES["inline-file"]["value"]).json()
    assert [g["candidate"] for g in by_arrays["grasps"]] == [
        g["candidate"] for g in by_file["grasps"]
    ]
    doc = client.app.openapi()  # type: ignore[attr-defined]
    schemas = doc["components"]["schemas"]
    arrays = schemas["MeshArrays"]["examples"][0]
    data = schemas["MeshData"]["examples"][0]
    assert arrays == PLAN_EXAMPLES["inline-arrays"]["value"]["mesh"] | {"units": "m"}
    assert base64.b64decode(data["data"], validate=True)[80:84] == (12).to_bytes(4, "little")


def test_the_upload_example_answers_what_is_documented(client: TestClient) -> None:
    doc = client.app.openapi()  # type: ignore[attr-defined]
    op = doc["paths"]["/v1/meshes"]["post"]
    assert op["requestBody"]["content"]["model/obj"]["example"] == UPLOAD_OBJ_EXAMPLE
    documented = op["responses"]["201"]["content"]["application/json"]["example"]
    assert documented == MESH_OUT_EXAMPLE
    r = client.post("/v1/meshes", content=UPLOAD_OBJ_EXAMPLE, headers={"content-type": "model/obj"})
    assert r.status_code == 201 and r.json() == MESH_OUT_EXAMPLE
    multipart = client.post("/v1/meshes", files={"file": ("cube.obj", UPLOAD_OBJ_EXAMPLE)})
    assert multipart.status_code == 201 and multipart.json() == MESH_OUT_EXAMPLE
    got = client.get(f"/v1/meshes/{MESH_OUT_EXAMPLE['id']}")
    assert got.json() == MESH_OUT_EXAMPLE


def test_the_listing_example_is_what_the_service_answers(tmp_path: Path) -> None:
    """``GET /v1/meshes``'s documented example: the cube example uploaded to a store."""
    settings = Settings(pool_size=1, store_dir=str(tmp_path))
    with TestClient(create_app(settings)) as c:
        obj = {"content-type": "model/obj"}
        assert c.post("/v1/meshes", content=UPLOAD_OBJ_EXAMPLE, headers=obj).status_code == 201
        got = c.get("/v1/meshes").json()
    example = json.loads(json.dumps(MESH_LIST_EXAMPLE))
    assert got["meshes"][1].pop("last_used") > 1.7e9
    example["meshes"][1].pop("last_used")
    assert got == example


def test_metrics_declare_the_content_type_they_answer_with(client: TestClient) -> None:
    doc = client.app.openapi()  # type: ignore[attr-defined]
    declared = doc["paths"]["/metrics"]["get"]["responses"]["200"]["content"]
    r = client.get("/metrics")
    assert list(declared) == ["text/plain"]
    assert r.headers["content-type"].split(";")[0] == "text/plain"
    assert "# TYPE grasp_requests_total counter" in r.text


def test_every_operation_has_a_human_summary(app: FastAPI) -> None:
    doc = app.openapi()
    seen = set()
    for item in doc["paths"].values():
        for op in item.values():
            summary = op["summary"]
            assert summary[0].isupper() and " " in summary, summary
            assert not summary.endswith(" Route") and summary not in seen, summary
            assert op["description"], summary
            seen.add(summary)
    assert len(seen) >= 8
