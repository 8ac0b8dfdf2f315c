"""Who may call (service/http/access.py): bearer tokens on every /v1 route, read-only and read-write
tokens, open paths, the token file syntax, tokens kept out of logs and answers, CORS, the
per-client cap and the pool's fair sharing between clients.

The browser flows (the docs page's Authorize button, the viewer's token prompt) are in
``tests/test_service/http/test_access_browser.py``.
"""

from __future__ import annotations

import asyncio
import functools
import json
import logging
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx2
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from live_server import ROOT, LiveServer, start_server
from pool_jobs import TABLE, Gate
from starlette.websockets import WebSocket, WebSocketDisconnect

from planner.geometry.objects import box602
from service.http.access import (
    Access,
    AccessConfigError,
    AccessMetrics,
    read_tokens,
    write_operations,
)
from service.http.app import create_app
from service.http.metrics import Metrics
from service.http.openapi import operation_problems
from service.models import (
    DEMO_PLAN,
    FC_EXAMPLES,
    FORCES_EXAMPLES,
    MESH_OUT_EXAMPLE,
    UPLOAD_OBJ_EXAMPLE,
)
from service.problems import PROBLEM, PROBLEM_TYPES
from service.runtime.workers import JOB_OWNER, WorkerPool
from service.settings import Settings

RW = "rw-token-0123456789abcdef"
RO = "ro-token-fedcba9876543210"
WRONG = "not-a-token-of-this-service-42"
TOKENS = f"{RW} rw alice, {RO} ro viewer"
#: every secret a test sends; none may show up in a log or an answer
SECRETS = (RW, RO, WRONG)


@functools.cache
def _routes() -> tuple[Any, ...]:
    return tuple(create_app(Settings(preload_demo=False)).routes)


def requires_write(method: str, path: str) -> bool:
    """Whether the route of ``method path`` declares ``Depends(require_write)``."""
    return (method, path) in write_operations(_routes())


#: the operations that change the mesh store (an independent list, not requires_write)
WRITES = {("post", "/v1/meshes"), ("delete", "/v1/meshes/{mesh_id}")}
WRITES |= {("post", "/v1/hands"), ("delete", "/v1/hands/{hand_id}")}
#: operations known to be reads even before their routes exist here (synthesis, the store)
READS = {("post", "/v1/plan"), ("post", "/v1/force-closure"), ("post", "/v1/grasps")}
READS |= {("get", "/v1/meshes"), ("get", "/v1/meshes/{mesh_id}")}
READS |= {("get", "/v1/meshes/{mesh_id}/geometry")}
READS |= {("get", "/v1/hands"), ("get", "/v1/hands/{hand_id}")}
READS |= {("post", "/v1/hands/{hand_id}/shapes")}  # posing a hand changes nothing
READS |= {("post", "/v1/forces")}  # the forces that hold a load change nothing


def bearer(token: str) -> dict[str, str]:
    return {"authorization": f"Bearer {token}"}


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    settings = Settings(pool_size=1, api_tokens=TOKENS)  # type: ignore[arg-type]
    with TestClient(create_app(settings)) as c:
        yield c


@pytest.fixture(scope="module")
def operations(client: TestClient) -> list[tuple[str, str]]:
    doc = client.get("/openapi.json").json()
    ops = [(m, p) for p, item in doc["paths"].items() for m in item if p.startswith("/v1/")]
    assert len(ops) >= 6, ops
    return ops


def _request(c: TestClient, method: str, path: str, headers: dict[str, Any]) -> Any:
    """A request that the operation ``method path`` accepts (path ids: the demo mesh, or the
    cube of the upload example)."""
    url = path.replace("{mesh_id}", MESH_OUT_EXAMPLE["id"] if method == "delete" else "demo")
    if (method, path) == ("post", "/v1/plan"):
        return c.post(url, json=DEMO_PLAN, headers=headers)
    if (method, path) == ("post", "/v1/force-closure"):
        return c.post(url, json=FC_EXAMPLES["demo"]["value"], headers=headers)
    if (method, path) == ("post", "/v1/forces"):
        return c.post(url, json=FORCES_EXAMPLES["two-fingers"]["value"], headers=headers)
    if (method, path) == ("post", "/v1/meshes"):
        return c.post(
            url, content=UPLOAD_OBJ_EXAMPLE, headers={"content-type": "model/obj", **headers}
        )
    return c.request(method.upper(), url, headers=headers)


#: what a valid token gets from each known operation
SUCCESS = {
    ("post", "/v1/plan"): 200,
    ("post", "/v1/force-closure"): 200,
    ("post", "/v1/forces"): 200,
    ("post", "/v1/meshes"): 201,
    ("get", "/v1/meshes"): 200,
    ("get", "/v1/meshes/{mesh_id}"): 200,
    ("get", "/v1/meshes/{mesh_id}/geometry"): 200,
    ("delete", "/v1/meshes/{mesh_id}"): 204,
}


def _problem(r: Any, status: int, kind: str) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM), r.headers
    body: dict[str, Any] = r.json()
    p = PROBLEM_TYPES[kind]
    assert (body["type"], body["title"], body["status"]) == (p.uri, p.title, p.status), body
    for secret in SECRETS:
        assert secret not in r.text and secret not in str(r.headers), (secret, body)
    return body


# ------------------------------------------------------------------------ every /v1 route


def test_every_route_without_a_token_is_401(
    client: TestClient, operations: list[tuple[str, str]]
) -> None:
    for method, path in operations:
        r = _request(client, method, path, {})
        body = _problem(r, 401, "unauthorized")
        assert body == PROBLEM_TYPES["unauthorized"].example(), (method, path)
        assert r.headers["www-authenticate"] == 'Bearer realm="grasp-planner"'


@pytest.mark.parametrize(
    ("header", "detail", "error"),
    [
        (
            f"Bearer {WRONG}",
            "the bearer token is not one of this service's tokens",
            "invalid_token",
        ),
        (
            f"bearer   {WRONG}  ",
            "the bearer token is not one of this service's tokens",
            "invalid_token",
        ),
        (f"Bearer {RW}x", "the bearer token is not one of this service's tokens", "invalid_token"),
        (f"Basic {RW}", "does not hold a bearer token", "invalid_request"),
        (RW, "does not hold a bearer token", "invalid_request"),  # the token as the scheme
        ("Bearer", "does not hold a bearer token", "invalid_request"),
        (
            "Bearer \u00e9t\u00e9-\u00e9t\u00e9-\u00e9t\u00e9-\u00e9t\u00e9".encode("latin-1"),
            "not one of",
            "invalid_token",
        ),
    ],
)
def test_every_route_with_a_wrong_token_is_401(
    client: TestClient,
    operations: list[tuple[str, str]],
    header: str | bytes,
    detail: str,
    error: str,
) -> None:
    for method, path in operations:
        r = _request(client, method, path, {"authorization": header})
        body = _problem(r, 401, "unauthorized")
        assert detail in body["detail"] and body["field"] == "authorization", body
        assert f'error="{error}"' in r.headers["www-authenticate"]
        assert r.headers["www-authenticate"].startswith('Bearer realm="grasp-planner"')


def test_two_authorization_headers_are_refused(client: TestClient) -> None:
    r = client.get(
        "/v1/meshes/demo", headers=[("authorization", f"Bearer {RW}"), ("authorization", "x")]
    )
    assert "more than one" in _problem(r, 401, "unauthorized")["detail"]


def test_every_operation_is_classified_as_expected(operations: list[tuple[str, str]]) -> None:
    """Uploads and deletes are writes, everything else is a read (the synthesis and store
    routes of other branches included, once they exist)."""
    for method, path in operations:
        if (method, path) in WRITES | READS:
            assert requires_write(method, path) == ((method, path) in WRITES), (method, path)
        # a new route under /v1 is a read unless it touches the store (meshes, hands)
        upload = path in ("/v1/meshes", "/v1/hands") and method == "post"
        assert requires_write(method, path) == (method == "delete" or upload)


def test_a_read_only_token_on_a_write_route_is_403(
    client: TestClient, operations: list[tuple[str, str]]
) -> None:
    writes = [op for op in operations if requires_write(*op)]
    assert set(writes) >= WRITES
    for method, path in writes:
        r = _request(client, method, path, bearer(RO))
        body = _problem(r, 403, "read-only-token")
        concrete = path.replace("{mesh_id}", MESH_OUT_EXAMPLE["id"])
        assert body["detail"] == (
            f"{method.upper()} {concrete} changes the mesh store and needs a read-write "
            "token; the token 'viewer' is read-only"
        )
        assert r.headers["www-authenticate"] == (
            'Bearer realm="grasp-planner", error="insufficient_scope", scope="rw"'
        )
    assert (
        _request(client, "post", "/v1/meshes", bearer(RO)).json()
        == PROBLEM_TYPES["read-only-token"].example()
    )


def test_valid_tokens_pass(client: TestClient, operations: list[tuple[str, str]]) -> None:
    """Reads with either token, writes with the read-write one: the operation's own answer
    (for an operation this test does not know, at least not a refusal of access)."""
    order = sorted(operations, key=lambda op: op[0] == "delete")  # upload before delete
    for method, path in order:
        tokens = [RW] if requires_write(method, path) else [RO, RW]
        for token in tokens:
            r = _request(client, method, path, bearer(token))
            expected = SUCCESS.get((method, path))
            if expected is None:
                assert r.status_code not in (401, 403, 429), (method, path, r.text)
                continue
            assert r.status_code == expected, (method, path, token[:2], r.text)
            if (method, path) == ("delete", "/v1/meshes/{mesh_id}"):  # upload it again
                _request(client, "post", "/v1/meshes", bearer(RW))


def test_open_paths_need_no_token(client: TestClient) -> None:
    for path in (
        "/healthz",
        "/readyz",
        "/docs",
        "/openapi.json",
        "/metrics",
        "/viewer",
        "/static/swagger/swagger-ui.css",
        "/static/viewer/viewer.js",
        "/static/vendor/three/build/three.module.min.js",
    ):
        assert client.get(path).status_code == 200, path
    assert client.get("/viewer/demo", follow_redirects=False).status_code == 307


def test_any_path_under_v1_needs_a_token(client: TestClient) -> None:
    """Unknown paths and methods under /v1 are refused before routing (no 404 nor 405 that
    would tell what exists); outside /v1 they are the usual problems."""
    for method, path in [
        ("GET", "/v1/nothing"),
        ("PUT", "/v1/plan"),
        ("GET", "/v1"),
        ("GET", "/v1/plan/"),
    ]:
        _problem(client.request(method, path), 401, "unauthorized")
    _problem(client.request("PUT", "/v1/plan", headers=bearer(RO)), 405, "method-not-allowed")
    _problem(client.get("/nothing"), 404, "not-found")


def test_a_websocket_under_v1_needs_a_token_too() -> None:
    app = create_app(Settings(pool_size=1, preload_demo=False, api_tokens=TOKENS))  # type: ignore[arg-type]

    @app.websocket("/v1/echo")
    async def echo(ws: WebSocket) -> None:
        await ws.accept()
        await ws.send_text("hello")
        await ws.close()

    c = TestClient(app)
    with pytest.raises(WebSocketDisconnect) as refused:
        with c.websocket_connect("/v1/echo") as ws:
            ws.receive_text()
    assert refused.value.code == 1008 and not refused.value.reason
    with c.websocket_connect("/v1/echo", headers=bearer(RO)) as ws:
        assert ws.receive_text() == "hello"


def test_metrics_can_require_a_token() -> None:
    settings = Settings(pool_size=1, preload_demo=False, api_tokens=TOKENS, metrics_public=False)  # type: ignore[arg-type]
    with TestClient(create_app(settings)) as c:
        _problem(c.get("/metrics"), 401, "unauthorized")
        _problem(c.get("/metrics", headers=bearer(WRONG)), 401, "unauthorized")
        r = c.get("/metrics", headers=bearer(RO))
        assert r.status_code == 200 and "grasp_auth_refused_total" in r.text
        assert c.get("/healthz").status_code == 200
        doc = c.get("/openapi.json").json()
        assert doc["paths"]["/metrics"]["get"]["security"] == [{"bearer": []}]


def test_refusals_are_counted(client: TestClient) -> None:
    client.post("/v1/plan", json=DEMO_PLAN)
    client.post("/v1/plan", json=DEMO_PLAN, headers=bearer(WRONG))
    client.delete("/v1/meshes/abc", headers=bearer(RO))
    text = client.get("/metrics").text
    for reason in ("missing", "invalid", "read-only"):
        assert f'grasp_auth_refused_total{{reason="{reason}"}}' in text
    # filed under the route they were for, not as unmatched
    assert 'grasp_requests_total{method="POST",route="/v1/plan",status="401"}' in text
    assert 'grasp_requests_total{method="DELETE",route="/v1/meshes/{mesh_id}",status="403"}' in text
    for secret in SECRETS:
        assert secret not in text


# ----------------------------------------------------------------------- the document


def test_the_document_declares_the_bearer_scheme(client: TestClient) -> None:
    doc = client.get("/openapi.json").json()
    assert doc["components"]["securitySchemes"] == {
        "bearer": {
            "type": "http",
            "scheme": "bearer",
            "description": "a token of GRASP_API_TOKENS (ask the service's operator)",
        }
    }
    for path, item in doc["paths"].items():
        for method, op in item.items():
            if path.startswith("/v1/"):
                assert op["security"] == [{"bearer": []}], (method, path)
                assert ("Needs a read-write token." in op["description"]) == requires_write(
                    method, path
                )
                statuses = set(op["responses"])
                assert {"401", "429"} <= statuses, (method, path)
                forbidden = op["responses"].get("403", {}).get("content", {})
                examples = next(iter(forbidden.values()), {}).get("examples", {})
                assert ("read-only-token" in examples) == requires_write(method, path)
            else:
                assert "security" not in op, (method, path)
    assert "### Access" in doc["info"]["description"]
    assert "press **Authorize**" in doc["info"]["description"]


def test_an_open_service_declares_no_scheme() -> None:
    doc = create_app(Settings(preload_demo=False)).openapi()
    assert "securitySchemes" not in doc.get("components", {})
    assert not any("security" in op for item in doc["paths"].values() for op in item.values())
    assert "This service is **open**" in doc["info"]["description"]


def test_access_problems_are_documented_for_every_v1_operation() -> None:
    for (method, path), kinds in operation_problems(_routes(), write_operations(_routes())).items():
        if not path.startswith("/v1/"):
            continue
        assert "unauthorized" in kinds and "client-limit" in kinds, (method, path)
        assert ("read-only-token" in kinds) == requires_write(method, path), (method, path)


# --------------------------------------------------------------------------- open mode


def test_an_open_service_says_so_and_ignores_tokens(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO, logger="service.http.access"):
        app = create_app(Settings(pool_size=1))
    (record,) = [r for r in caplog.records if r.name == "service.http.access"]
    assert record.levelno == logging.WARNING
    assert "access: open: GRASP_API_TOKENS is not set" in record.getMessage()
    with TestClient(app) as c:
        assert c.get("/v1/meshes/demo").status_code == 200
        assert c.get("/v1/meshes/demo", headers=bearer(WRONG)).status_code == 200
        assert c.delete("/v1/meshes/nope").status_code == 404


# ----------------------------------------------------------------------- token syntax


def test_token_list_and_file(tmp_path: Path) -> None:
    table = read_tokens(TOKENS)
    assert table is not None
    assert [(t.name, t.write) for t in table.tokens] == [("alice", True), ("viewer", False)]
    assert table.match(RW.encode()) is table.tokens[0]
    assert table.match(RO.encode()) is table.tokens[1]
    assert table.match(WRONG.encode()) is None and table.match(b"") is None
    assert table.describe() == (
        "2 tokens (1 read-write, 1 read-only) from the list in GRASP_API_TOKENS"
    )
    assert RW not in repr(table) and RO not in repr(table)  # only digests are kept
    f = tmp_path / "tokens"
    f.write_text(
        f"# lab tokens\n{RW}\n\n   {RO} ro   # the viewer's\nAbCdEfGhIjKlMnOp+/== rw robot-1@lab\n"
    )
    f.chmod(0o600)
    table = read_tokens(str(f))
    assert table is not None and table.warning is None
    assert [(t.name, t.write) for t in table.tokens] == [
        ("token-2", True),
        ("token-4", False),
        ("robot-1@lab", True),
    ]
    assert table.source == f"the file {f}"
    f.chmod(0o644)
    table = read_tokens(str(f))
    assert table is not None and table.warning and "chmod 600" in table.warning
    assert read_tokens(None) is None and read_tokens("  ") is None


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("short", r"entry 1: a token must be at least 16 characters .* this one has 5"),
        (f"{RW}, x{RW[1:]}!", r"entry 2: a token must be .* and others"),
        (f"{RW} admin", r"entry 1: expected the scope 'ro' or 'rw' .*; got a value of 5 "),
        (f"{RW} ro a b", r"entry 1: expected 'TOKEN \[ro\|rw\] \[NAME\]'; got 4 fields"),
        (f"{RW} rw a, {RO} ro a", r"entry 2: the name is taken by entry 1"),
        (f"{RW} rw a, {RW} ro b", r"entry 2: the same token as an earlier entry"),
        (f"{RW} rw na/me", r"entry 1: a name is 1 to 64 letters"),
        (" , ,", r"lists no token \(unset it to run an open service\)"),
        ("tokens.txt", r"a value starting with / \. or ~ is read as a file's path"),
        ("/no/such/file", r"names the file '/no/such/file', which cannot be read"),
        ("./no-such-file", r"which cannot be read"),
    ],
)
def test_bad_token_settings_name_the_entry_and_never_the_token(value: str, message: str) -> None:
    with pytest.raises(AccessConfigError, match=message) as info:
        read_tokens(value)
    for secret in (RW, RO, RW[1:]):
        assert secret not in str(info.value)


def test_a_bad_token_file_line_is_named(tmp_path: Path) -> None:
    f = tmp_path / "tokens"
    f.write_text(f"{RW}\n# comment\n{RO} r0\n")
    with pytest.raises(AccessConfigError, match=r"GRASP_API_TOKENS line 3: .* got a value of 2 "):
        read_tokens(str(f))
    f.write_text("# nothing yet\n")
    with pytest.raises(AccessConfigError, match=rf"the file {f} lists no token"):
        read_tokens(str(f))


def test_settings_read_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GRASP_API_TOKENS", TOKENS)
    monkeypatch.setenv("GRASP_CORS_ORIGINS", "http://Lab-PC:8888/, https://notebooks.lab")
    monkeypatch.setenv("GRASP_CLIENT_CONCURRENCY", "8")
    monkeypatch.setenv("GRASP_METRICS_PUBLIC", "false")
    s = Settings()
    assert s.api_tokens is not None and s.api_tokens.get_secret_value() == TOKENS
    assert RW not in repr(s) and RW not in str(s.model_dump())
    assert s.cors_origins == ("http://lab-pc:8888", "https://notebooks.lab")
    assert s.client_concurrency == 8 and s.metrics_public is False


@pytest.mark.parametrize(
    ("origins", "message"),
    [
        ("*, http://a.lab", "'\\*' allows every origin; give it alone"),
        ("http://a.lab/viewer", "no path"),
        ("a.lab:8888", "expected origins like"),
        ("ftp://a.lab", "expected origins like"),
        ("null", "expected origins like"),
    ],
)
def test_bad_cors_origins_are_refused(origins: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Settings(cors_origins=origins)  # type: ignore[arg-type]


def test_serve_refuses_bad_tokens_with_a_message() -> None:
    env = {**os.environ, "GRASP_API_TOKENS": f"{RW}, short-{RO[:4]}"}
    out = subprocess.run(
        [sys.executable, "-m", "service.cli", "serve", "--port", "1"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2, out.stderr
    assert out.stderr.startswith("grasp-planner: error: GRASP_API_TOKENS entry 2: a token must")
    assert RW not in out.stderr + out.stdout and RO[:4] not in out.stderr
    assert "Traceback" not in out.stderr


# ----------------------------------------------------------------------------- no leaks


def test_tokens_never_reach_the_logs(caplog: pytest.LogCaptureFixture) -> None:
    """Every log record of every logger, at DEBUG, while the app starts and answers good,
    bad and refused requests (and one that crashes)."""
    caplog.set_level(logging.DEBUG)
    app = create_app(Settings(pool_size=1, api_tokens=TOKENS, client_concurrency=1))  # type: ignore[arg-type]

    @app.get("/v1/boom")
    async def boom() -> None:
        raise RuntimeError("a bug")

    with TestClient(app, raise_server_exceptions=False) as c:
        for token in SECRETS:
            for h in (bearer(token), {"authorization": token}, {"authorization": f"Basic {token}"}):
                c.post("/v1/plan", json=DEMO_PLAN, headers=h)
                c.delete("/v1/meshes/nope", headers=h)
                c.get("/v1/boom", headers=h)
    text = "\n".join(f"{r.name} {r.getMessage()} {r.exc_text or ''}" for r in caplog.records)
    assert "unhandled error on /v1/boom" in text  # the records were captured
    assert "access: bearer tokens required on /v1: 2 tokens" in text
    for secret in SECRETS:
        assert secret not in text


def _logged(server: Any, text: str, timeout: float = 30.0) -> str:
    """The server's stderr and stdout once ``text`` is in them (a server process writes its
    logs from a thread of its own, so a line may follow the answer it logs by a moment)."""
    end = time.monotonic() + timeout
    while True:
        log = str(server.stderr(tail=10**6)) + server.stdout_path.read_text()
        if text in log:
            return log
        assert time.monotonic() < end, f"{text!r} not logged within {timeout:g} s"
        time.sleep(0.05)


def _cli_uploads_with_grasp_token(base: str, tmp_path: Path) -> None:
    """``grasp-planner plan --viewer URL`` uploads with ``GRASP_TOKEN``, and says what is
    missing without it."""
    path = tmp_path / "cube.stl"
    path.write_bytes(bytes(box602().export(file_type="stl")))
    argv = ["plan", str(path), "--contact", "-0.05,0.01,0.02", "--contact", "0.05,-0.02,0.01"]
    argv += ["--contact", "0.01,0.03,-0.05", "--top", "2", "--quiet", "--viewer", base]
    env = {k: v for k, v in os.environ.items() if k != "GRASP_TOKEN"}
    run = [sys.executable, "-m", "service.cli", *argv]
    out = subprocess.run(run, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert "needs a token" in out.stderr and "put a read-write token in GRASP_TOKEN" in out.stderr
    for token, code in ((RO, 2), (RW, 0)):
        out = subprocess.run(
            run,
            cwd=ROOT,
            env={**env, "GRASP_TOKEN": token},
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert out.returncode == code, out.stderr
        assert token not in out.stderr + out.stdout
    assert f"viewer: {base}/viewer?mesh=" in out.stderr


def test_a_live_server_logs_no_token(tmp_path: Path) -> None:
    """A real ``grasp-planner serve`` with a token file and uvicorn's access log: every line it
    writes, while clients use good and bad tokens, holds none of them."""
    tokens = tmp_path / "tokens"
    tokens.write_text(f"{RW} rw alice\n{RO} ro viewer\n")
    tokens.chmod(0o600)
    server = start_server(
        env={"GRASP_API_TOKENS": str(tokens), "GRASP_POOL_SIZE": "1"}, log_dir=tmp_path / "log"
    )
    try:
        with httpx2.Client(base_url=server.base_url, timeout=60.0) as c:
            assert c.post("/v1/plan", json=DEMO_PLAN, headers=bearer(RO)).status_code == 200
            obj = {"content-type": "model/obj"}
            r = c.post("/v1/meshes", content=UPLOAD_OBJ_EXAMPLE, headers={**obj, **bearer(RO)})
            _problem(r, 403, "read-only-token")
            r = c.post("/v1/meshes", content=UPLOAD_OBJ_EXAMPLE, headers={**obj, **bearer(RW)})
            assert r.status_code == 201
            for h in (bearer(WRONG), {"authorization": RW}, {}):
                _problem(c.get("/v1/meshes/demo", headers=h), 401, "unauthorized")
            _cli_uploads_with_grasp_token(server.base_url, tmp_path)
            broken = {"content-type": "application/json", **bearer(RW)}
            _problem(c.post("/v1/plan", content=b"{", headers=broken), 400, "malformed-body")
        log = _logged(server, '"POST /v1/meshes HTTP/1.1" 403')  # uvicorn's access log is on
        assert f"2 tokens (1 read-write, 1 read-only) from the file {tokens}" in log
        for secret in SECRETS:
            assert secret not in log
    finally:
        server.stop()


# --------------------------------------------------------------------------------- CORS


LAB = "http://lab-pc:8888"


@pytest.fixture(scope="module")
def cors() -> Iterator[TestClient]:
    settings = Settings(pool_size=1, api_tokens=TOKENS, cors_origins=(LAB,))  # type: ignore[arg-type]
    with TestClient(create_app(settings)) as c:
        yield c


def _preflight(
    c: TestClient, origin: str, method: str = "POST", headers: str = "authorization, content-type"
) -> Any:
    return c.options(
        "/v1/plan",
        headers={
            "origin": origin,
            "access-control-request-method": method,
            "access-control-request-headers": headers,
        },
    )


def test_a_listed_origin_may_call(cors: TestClient) -> None:
    r = _preflight(cors, LAB)
    assert r.status_code == 200
    assert r.headers["access-control-allow-origin"] == LAB
    allowed = {h.strip().lower() for h in r.headers["access-control-allow-headers"].split(",")}
    assert {"authorization", "content-type"} <= allowed
    assert set(r.headers["access-control-allow-methods"].split(", ")) == {"GET", "POST", "DELETE"}
    assert "access-control-allow-credentials" not in r.headers
    # the calls themselves: the answer is readable there, refusals and their headers too
    ok = cors.post("/v1/plan", json=DEMO_PLAN, headers={"origin": LAB, **bearer(RO)})
    assert ok.status_code == 200 and ok.headers["access-control-allow-origin"] == LAB
    refused = cors.post("/v1/plan", json=DEMO_PLAN, headers={"origin": LAB})
    assert refused.status_code == 401 and refused.headers["access-control-allow-origin"] == LAB
    exposed = refused.headers["access-control-expose-headers"].lower()
    assert "www-authenticate" in exposed and "retry-after" in exposed
    assert "access-control-allow-credentials" not in refused.headers


@pytest.mark.parametrize(
    ("origin", "method", "headers", "detail", "field"),
    [
        (
            "http://elsewhere.example:8888",
            "POST",
            "content-type",
            "the origin 'http://elsewhere.example:8888' is not allowed (GRASP_CORS_ORIGINS)",
            "origin",
        ),
        (
            "http://lab-pc:8889",
            "POST",
            "content-type",
            "the origin 'http://lab-pc:8889' is not allowed",
            "origin",
        ),
        (
            LAB,
            "PUT",
            "content-type",
            "the method 'PUT' is not allowed from another origin",
            "access-control-request-method",
        ),
        (
            LAB,
            "POST",
            "authorization, x-secret",
            "the headers ['x-secret'] are not allowed",
            "access-control-request-headers",
        ),
    ],
)
def test_other_preflights_are_refused(
    cors: TestClient, origin: str, method: str, headers: str, detail: str, field: str
) -> None:
    r = _preflight(cors, origin, method, headers)
    body = _problem(r, 403, "cors-refused")
    assert body["detail"].startswith(detail) and body["field"] == field, body
    assert not [h for h in r.headers if h.startswith("access-control-allow")], r.headers
    if origin != LAB:  # a page of another origin cannot read an answer either
        other = cors.get("/v1/meshes/demo", headers={"origin": origin, **bearer(RO)})
        assert other.status_code == 200 and "access-control-allow-origin" not in other.headers


def test_the_documented_cors_example(cors: TestClient) -> None:
    r = _preflight(cors, "http://elsewhere.example:8888", headers="content-type")
    assert r.json() == PROBLEM_TYPES["cors-refused"].example()
    assert "grasp_cors_refused_total 1.0" in cors.get("/metrics").text or (
        "grasp_cors_refused_total" in cors.get("/metrics").text
    )


def test_no_cors_by_default(client: TestClient) -> None:
    r = _preflight(client, LAB)
    assert "access-control-allow-origin" not in r.headers and r.status_code in (401, 405)
    r = client.get("/v1/meshes/demo", headers={"origin": LAB, **bearer(RO)})
    assert r.status_code == 200 and "access-control-allow-origin" not in r.headers


def test_any_origin_never_with_credentials() -> None:
    settings = Settings(pool_size=1, preload_demo=False, cors_origins="*")  # type: ignore[arg-type]
    with TestClient(create_app(settings)) as c:
        r = _preflight(c, "http://anywhere.example")
        assert r.status_code == 200 and r.headers["access-control-allow-origin"] == "*"
        assert "access-control-allow-credentials" not in r.headers
        r = c.get("/healthz", headers={"origin": "http://anywhere.example"})
        assert r.headers["access-control-allow-origin"] == "*"
        assert "access-control-allow-credentials" not in r.headers


# ------------------------------------------------------------------- the per-client cap


class Held:
    """An ASGI app whose requests stay in flight until released; each records the pool owner
    (``JOB_OWNER``) it ran under."""

    def __init__(self) -> None:
        self.release = asyncio.Event()
        self.started = 0
        self.owners: list[str | None] = []

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        self.started += 1
        self.owners.append(JOB_OWNER.get())
        await self.release.wait()
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"done"})


def _scope(path: str, headers: dict[str, str], client: str = "10.0.0.1") -> dict[str, Any]:
    return {
        "type": "http",
        "method": "GET",
        "path": path,
        "root_path": "",
        "headers": [(k.encode(), v.encode()) for k, v in headers.items()],
        "client": (client, 5000),
    }


async def _call(app: Any, scope: dict[str, Any]) -> tuple[int, dict[str, str], bytes]:
    sent: list[Any] = []

    async def receive() -> dict[str, Any]:
        return {"type": "http.request", "body": b"", "more_body": False}

    async def send(message: Any) -> None:
        sent.append(message)

    await app(scope, receive, send)
    start = sent[0]
    headers = {k.decode(): v.decode() for k, v in start["headers"]}
    return start["status"], headers, b"".join(m.get("body", b"") for m in sent[1:])


def _access(tokens: str | None, cap: int) -> tuple[Access, Held, Metrics]:
    held, metrics = Held(), Metrics()
    app = Access(held, read_tokens(tokens), cap, True, AccessMetrics(metrics), refuse_pause_s=0.01)
    return app, held, metrics


def test_a_client_over_its_cap_gets_429_and_others_do_not() -> None:
    tokens = f"{RW} rw robot-1, {RO} ro viewer"

    async def scenario() -> None:
        app, held, metrics = _access(tokens, cap=4)
        robot = _scope("/v1/plan", bearer(RW))
        running = [asyncio.create_task(_call(app, robot)) for _ in range(4)]
        while held.started < 4:
            await asyncio.sleep(0)
        status, headers, body = await _call(app, robot)
        assert status == 429 and headers["retry-after"] == "1", body
        assert headers["content-type"].startswith(PROBLEM)
        assert json.loads(body) == PROBLEM_TYPES["client-limit"].example()  # the documented one
        # another client is not affected, the same client from another address is
        other = asyncio.create_task(_call(app, _scope("/v1/plan", bearer(RO))))
        while held.started < 5:
            await asyncio.sleep(0)
        status, *_ = await _call(app, _scope("/v1/plan", bearer(RW), client="10.9.9.9"))
        assert status == 429
        # outside /v1 nothing is counted
        health = asyncio.create_task(_call(app, _scope("/healthz", {})))
        while held.started < 6:
            await asyncio.sleep(0)
        text = metrics.render()[0].decode()
        assert 'grasp_client_limited_total{client="robot-1"} 2.0' in text
        assert "grasp_clients_active 2.0" in text
        assert "grasp_client_requests_in_flight 5.0" in text
        held.release.set()
        results = await asyncio.gather(*running, other, health)
        assert [r[0] for r in results] == [200] * 6
        assert held.owners[:5] == ["token:robot-1"] * 4 + ["token:viewer"]
        assert held.owners[5] is None  # /healthz: no owner
        assert app.in_flight == {}
        # freed: the client may send again
        held.release = asyncio.Event()
        held.release.set()
        assert (await _call(app, robot))[0] == 200
        assert "grasp_clients_active 0.0" in metrics.render()[0].decode()

    asyncio.run(scenario())


def test_an_open_service_caps_by_address() -> None:
    async def scenario() -> None:
        app, held, _ = _access(None, cap=2)
        first = [asyncio.create_task(_call(app, _scope("/v1/plan", {}))) for _ in range(2)]
        while held.started < 2:
            await asyncio.sleep(0)
        status, _, body = await _call(app, _scope("/v1/plan", {}))
        assert status == 429
        assert json.loads(body)["detail"] == (
            "the address 10.0.0.1 already has 2 requests waiting or running, the limit per "
            "client (GRASP_CLIENT_CONCURRENCY); retry when one has finished"
        )
        other = asyncio.create_task(_call(app, _scope("/v1/plan", {}, client="10.0.0.2")))
        while held.started < 3:
            await asyncio.sleep(0)
        assert held.owners == ["address:10.0.0.1"] * 2 + ["address:10.0.0.2"]
        held.release.set()
        assert [r[0] for r in await asyncio.gather(*first, other)] == [200] * 3

    asyncio.run(scenario())


def test_no_cap_when_zero() -> None:
    async def scenario() -> None:
        app, held, _ = _access(None, cap=0)
        tasks = [asyncio.create_task(_call(app, _scope("/v1/plan", {}))) for _ in range(50)]
        while held.started < 50:
            await asyncio.sleep(0)
        held.release.set()
        assert {r[0] for r in await asyncio.gather(*tasks)} == {200}

    asyncio.run(scenario())


def _half_sent(port: int, token: str) -> socket.socket:
    """A connection whose upload is in flight: headers and part of the body sent."""
    s = socket.create_connection(("127.0.0.1", port), timeout=30)
    s.sendall(
        b"POST /v1/meshes HTTP/1.1\r\nhost: 127.0.0.1\r\ncontent-type: model/obj\r\n"
        + f"authorization: Bearer {token}\r\ncontent-length: 100000\r\n\r\nv 0 0 0\n".encode()
    )
    return s


def test_a_live_server_caps_a_client_and_counts_it(tmp_path: Path) -> None:
    server: LiveServer = start_server(
        env={
            "GRASP_API_TOKENS": f"{RW} rw robot-1, {RO} ro viewer",
            "GRASP_CLIENT_CONCURRENCY": "2",
            "GRASP_POOL_SIZE": "1",
        },
        log_dir=tmp_path,
    )
    try:
        held = [_half_sent(server.port, RW) for _ in range(2)]
        with httpx2.Client(base_url=server.base_url, timeout=60.0) as c:
            deadline = time.monotonic() + 20
            while "grasp_client_requests_in_flight 2.0" not in c.get("/metrics").text:
                assert time.monotonic() < deadline, c.get("/metrics").text
                time.sleep(0.05)
            r = c.get("/v1/meshes/demo", headers=bearer(RW))
            body = _problem(r, 429, "client-limit")
            assert r.headers["retry-after"] == "1"
            assert body["detail"].startswith("the token 'robot-1' already has 2 requests")
            assert c.get("/v1/meshes/demo", headers=bearer(RO)).status_code == 200  # another
            assert c.post("/v1/plan", json=DEMO_PLAN, headers=bearer(RO)).status_code == 200
            for s in held:
                s.close()
            deadline = time.monotonic() + 20
            refused = 1
            while (status := c.get("/v1/meshes/demo", headers=bearer(RW)).status_code) != 200:
                assert status == 429 and time.monotonic() < deadline  # until it sees them go
                refused += 1
                time.sleep(0.05)
            text = c.get("/metrics").text
            assert f'grasp_client_limited_total{{client="robot-1"}} {refused}.0' in text
            assert (
                'grasp_requests_total{method="GET",route="/v1/meshes/{mesh_id}",status="429"} '
                f"{refused}.0" in text
            )
        _logged(server, "the token 'robot-1' is over its cap of 2 requests")
    finally:
        server.stop()


# --------------------------------------------------------------------- the fair pool


def test_the_pool_serves_waiting_clients_fairly() -> None:
    """One worker; client A queues four jobs, then client B one: B's job runs second (after
    the job of A's that was running), not fifth as first come, first served would have it.
    A's first job holds the worker until everybody waits (its gate opens then)."""

    async def scenario() -> list[str]:
        pool = WorkerPool(1, 16, job_table=TABLE)
        await pool.start()
        order: list[str] = []
        try:
            with Gate("fair-first") as first:

                async def job(owner: str, tag: str) -> None:
                    JOB_OWNER.set(owner)
                    if tag == "A0":
                        await pool.run("block", {"gate": first.name}, 60.0)
                    else:
                        await pool.run("sleep", {"seconds": 0.15}, 30.0)
                    order.append(tag)

                tasks = [asyncio.create_task(job("A", f"A{i}")) for i in range(4)]
                while pool.waiting < 3:
                    await asyncio.sleep(0.005)
                tasks.append(asyncio.create_task(job("B", "B0")))
                while pool.waiting < 4:
                    await asyncio.sleep(0.005)
            await asyncio.gather(*tasks)
        finally:
            await pool.close()
        return order

    order = asyncio.run(scenario())
    assert order == ["A0", "B0", "A1", "A2", "A3"], order


def test_the_pool_alternates_between_busy_clients() -> None:
    """Two clients that each keep three jobs waiting share one worker turn by turn (A's first
    job holds the worker until all the others wait)."""

    async def scenario() -> list[str]:
        pool = WorkerPool(1, 16, job_table=TABLE)
        await pool.start()
        order: list[str] = []
        try:
            with Gate("alternate-first") as first:

                async def job(owner: str, tag: str) -> None:
                    JOB_OWNER.set(owner)
                    if tag == "A0":
                        await pool.run("block", {"gate": first.name}, 60.0)
                    else:
                        await pool.run("sleep", {"seconds": 0.1}, 30.0)
                    order.append(tag)

                tasks = [asyncio.create_task(job("A", f"A{i}")) for i in range(3)]
                while pool.waiting < 2:
                    await asyncio.sleep(0.005)
                tasks += [asyncio.create_task(job("B", f"B{i}")) for i in range(3)]
                while pool.waiting < 5:
                    await asyncio.sleep(0.005)
            await asyncio.gather(*tasks)
        finally:
            await pool.close()
        return order

    order = asyncio.run(scenario())
    assert order == ["A0", "B0", "A1", "B1", "A2", "B2"], order


def test_a_freed_worker_is_kept_a_moment_for_a_client_that_comes_back() -> None:
    """Two workers. F keeps one busy and more jobs waiting; P runs one job at a time. When P's
    job ends, its worker is kept for P's next job (sent at once) instead of going to F's next
    one, which would make P wait for F's long job. If P does not come back, F gets the worker
    once the moment is over and nothing is lost.

    F's long job and P's first one wait at gates: P's opens once F's jobs wait, F's once F's
    other jobs are done. P comes back at once, within a moment of 2 s (40 times the default
    50 ms, which a loaded machine's event loop could overrun; after p2 the worker is kept
    for P once more, so F waits that long); when P does not, the default moment passes."""

    async def scenario(p_returns: bool) -> list[str]:
        pool = WorkerPool(2, 16, job_table=TABLE, anticipate_s=2.0 if p_returns else 0.05)
        await pool.start()
        order: list[str] = []
        try:
            with Gate("long-f1") as long, Gate("polite-p1") as polite_first:

                async def job(
                    owner: str, tag: str, seconds: float, gate: Gate | None = None
                ) -> None:
                    JOB_OWNER.set(owner)
                    if gate is not None:
                        await pool.run("block", {"gate": gate.name}, 60.0)
                    else:
                        await pool.run("sleep", {"seconds": seconds}, 30.0)
                    order.append(tag)

                async def polite() -> None:
                    await job("P", "p1", 0.0, polite_first)
                    if p_returns:
                        await job("P", "p2", 0.1)

                f1 = asyncio.create_task(job("F", "f1", 0.0, long))
                while pool.busy < 1:
                    await asyncio.sleep(0.005)
                p = asyncio.create_task(polite())
                while pool.busy < 2:
                    await asyncio.sleep(0.005)
                rest = [asyncio.create_task(job("F", f"f{i}", 0.3)) for i in (2, 3)]
                while pool.waiting < 2:
                    await asyncio.sleep(0.005)
                polite_first.open()
                await asyncio.wait_for(asyncio.gather(*rest), 30.0)
                long.open()  # f1 ends last, whatever the machine's speed
                await asyncio.wait_for(asyncio.gather(f1, p), 30.0)
            assert pool.busy == 0 and pool.waiting == 0 and pool._held is None
        finally:
            await pool.close()
        return order

    # P came back: its second job ran at once (without the moment: p1, f2, p2, f3, f1)
    assert asyncio.run(scenario(True)) == ["p1", "p2", "f2", "f3", "f1"]
    # P did not: F's next jobs took the worker after the moment, long before f1 ended
    assert asyncio.run(scenario(False)) == ["p1", "f2", "f3", "f1"]


def test_a_waiter_that_gives_up_hands_its_worker_on() -> None:
    """A waiting job whose request is cancelled, or whose deadline passes, leaves the queue;
    the worker goes to the next one and the pool's counts return to zero."""

    async def scenario() -> None:
        pool = WorkerPool(1, 16, job_table=TABLE)
        await pool.start()
        try:
            with Gate("give-up-busy") as gate:  # the worker is busy until both have given up
                busy = asyncio.create_task(pool.run("block", {"gate": gate.name}, 60.0))
                while pool.busy < 1:
                    await asyncio.sleep(0.005)
                cancelled = asyncio.create_task(pool.run("pid", {}, 30.0))
                timed_out = asyncio.create_task(pool.run("pid", {}, 0.05))
                last = asyncio.create_task(pool.run("pid", {}, 30.0))
                while pool.waiting < 3:
                    await asyncio.sleep(0.005)
                cancelled.cancel()
                await asyncio.wait({cancelled, timed_out}, timeout=30.0)
            results = await asyncio.gather(busy, cancelled, timed_out, last, return_exceptions=True)
            assert isinstance(results[1], asyncio.CancelledError)
            assert type(results[2]).__name__ == "DeadlineExceeded"
            assert isinstance(results[3], dict) and "pid" in results[3]
            assert pool.busy == 0 and pool.waiting == 0 and not pool._running
            assert await pool.run("pid", {}, 5.0)  # still serves
        finally:
            await pool.close()

    asyncio.run(scenario())


def test_the_fair_pool_keeps_the_app_s_jobs_apart(client: TestClient) -> None:
    """Through the app: a request's jobs run under its token's name."""
    app: FastAPI = client.app  # type: ignore[assignment]
    seen: list[str | None] = []
    pool = app.state.pool
    original = pool.run

    async def spy(name: str, payload: Any, timeout: float) -> Any:
        seen.append(JOB_OWNER.get())
        return await original(name, payload, timeout)

    pool.run = spy
    try:
        assert client.post("/v1/plan", json=DEMO_PLAN, headers=bearer(RO)).status_code == 200
    finally:
        pool.run = original
    assert seen == ["token:viewer"]
