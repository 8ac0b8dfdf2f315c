"""Hostile clients at the HTTP layer (issue 21): what each did to the service, and that it no
longer does it. Each test provokes the behaviour with a mechanism it controls (an event, a
socket it writes by hand), never with a body big enough or a machine slow enough."""

from __future__ import annotations

import json
import random
import re
import socket
import string
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from live_server import ROOT, LiveServer, start_server

from planner.limits import MAX_FACES
from service.http import bodies
from service.http.access import AccessConfigError, read_tokens
from service.http.app import create_app
from service.http.connections import proxy_options
from service.http.guard import allowed_hosts
from service.models import (
    DEMO_PLAN,
    INLINE_FACES,
    INLINE_VERTICES,
    PLAN_EXAMPLES,
    UPLOAD_OBJ_EXAMPLE,
)
from service.problems import PROBLEM_TYPES
from service.runtime.workers import DeadlineExceeded, QueueFull, WorkerDied
from service.settings import Settings

SECRET1 = "pB3x0l0XnmQ2rJzOqfK1s7c3n7PjY3hWm2v3cq9Jb0U"
SECRET2 = "Qm1hV2t0cXc5Tm5Yd2RkZ1lKc2VhQ1dqR0tOZ3ZqUlE"
#: how long a test waits for something that should happen (a bound, not a measurement)
WAIT_S = 30.0


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    with TestClient(create_app(Settings(pool_size=1))) as c:
        yield c


# -- 8: configuration errors never echo a token ------------------------------------------------


@pytest.mark.parametrize(
    "value",
    [
        f"{SECRET1} {SECRET2}",  # a space where the comma belongs: SECRET2 reads as the scope
        f"{SECRET1} rw {SECRET2}!",  # ... or as the name (one that is not a valid name)
        f"{SECRET1} ro a, {SECRET2} rw a",  # a taken name
        f"{SECRET1} ro {SECRET2}x!",
    ],
)
def test_token_configuration_errors_never_show_a_field(value: str) -> None:
    with pytest.raises(AccessConfigError) as info:
        read_tokens(value)
    message = str(info.value)
    assert "entry 1" in message or "entry 2" in message
    for secret in (SECRET1, SECRET2, SECRET2[:12], "'a'"):
        assert secret not in message, message


def test_serve_with_a_space_between_tokens_does_not_print_them() -> None:
    env = {"GRASP_API_TOKENS": f"{SECRET1} {SECRET2}", "PATH": "/usr/bin:/bin"}
    proc = subprocess.run(
        [sys.executable, "-m", "service.cli", "serve", "--port", "1"],
        cwd=ROOT,
        env={**env, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert "GRASP_API_TOKENS entry 1: expected the scope 'ro' or 'rw'" in proc.stderr
    assert SECRET1 not in proc.stderr + proc.stdout
    assert SECRET2 not in proc.stderr + proc.stdout


# -- 2: every metrics label takes a bounded set of values ---------------------------------------


def test_random_methods_and_paths_do_not_grow_the_metrics(client: TestClient) -> None:
    """200 requests with random 60 KB method names and random paths: /metrics stays the size
    it was after one of each (unknown methods are ``other``, unknown paths ``unmatched``)."""
    rng = random.Random(21)

    def junk(n: int) -> str:
        return "".join(rng.choice(string.ascii_uppercase) for _ in range(n))

    client.request(junk(60_000), "/healthz")
    client.get("/" + junk(200).lower())
    before = len(client.get("/metrics").content)
    for _ in range(200):
        client.request(junk(60_000), "/healthz")
        client.get("/" + junk(200).lower())
    text = client.get("/metrics").text
    assert len(text) < before + 2_000, (before, len(text))  # the counts grow, not the labels
    methods = set(re.findall(r'grasp_requests_total\{method="([^"]*)"', text))
    assert methods <= {"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS", "other"}
    assert 'method="other",route="/healthz",status="405"} 201.0' in text
    assert 'route="unmatched",status="404"} 201.0' in text


# -- live servers: timeouts (6), the access log (9), hang-ups (10), forwarded headers (11) ------


@pytest.fixture(scope="module", params=["httptools", "h11"])
def quick(request: pytest.FixtureRequest) -> Iterator[LiveServer]:
    """A real server with short timeouts: headers 1 s, bodies 1 s; once with each HTTP parser
    (httptools, the default, and h11, the fallback: each has its own header timer)."""
    server = start_server(
        env={
            "GRASP_HEADER_TIMEOUT_S": "1",
            "GRASP_BODY_TIMEOUT_S": "1",
            "GRASP_POOL_SIZE": "1",
            "GRASP_PRELOAD_DEMO": "false",
            "GRASP_HTTP_PARSER": request.param,
        }
    )
    assert f"HTTP parser {request.param}," in server.stderr(10**6)
    yield server
    server.stop()


def _connect(server: LiveServer) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", server.port), timeout=WAIT_S)
    sock.settimeout(WAIT_S)
    return sock


def _read_all(sock: socket.socket) -> bytes:
    """Everything the server sends until it closes the connection (``WAIT_S`` at most: a
    connection still open then raises TimeoutError)."""
    chunks = []
    while chunk := sock.recv(65536):
        chunks.append(chunk)
    return b"".join(chunks)


def _metric(server: LiveServer, line_start: str) -> float | None:
    with urllib.request.urlopen(server.base_url + "/metrics", timeout=WAIT_S) as r:
        for line in r.read().decode().splitlines():
            if line.startswith(line_start):
                return float(line.rsplit(" ", 1)[1])
    return None


def _eventually(predicate: Callable[[], Any], what: str) -> Any:
    end = time.monotonic() + WAIT_S
    while not (value := predicate()):
        assert time.monotonic() < end, f"not within {WAIT_S} s: {what}"
        time.sleep(0.05)
    return value


def test_half_sent_headers_are_answered_408_and_closed(quick: LiveServer) -> None:
    """60 connections that send half a request line and headers, and one that sends nothing:
    each is closed by the server (408 problem for the ones that started a request)."""
    half = [_connect(quick) for _ in range(60)]
    for sock in half:
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
    silent = _connect(quick)
    answers = [_read_all(sock) for sock in half]
    assert _read_all(silent) == b""
    for answer in answers:
        head, _, body = answer.partition(b"\r\n\r\n")
        assert head.startswith(b"HTTP/1.1 408 "), answer
        assert b"content-type: application/problem+json" in head.lower()
        problem = json.loads(body)
        assert problem["type"].endswith("/request-timeout") and problem["status"] == 408
        assert "GRASP_HEADER_TIMEOUT_S" in problem["detail"]
    for sock in [*half, silent]:
        sock.close()
    # a keep-alive connection: the second request's half header is timed too
    sock = _connect(quick)
    sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    first = b""
    while b'{"status":"ok"}' not in first:
        first += sock.recv(65536)
    assert first.startswith(b"HTTP/1.1 200 ")
    sock.sendall(b"GET /healthz HTTP/1.1\r\nHo")
    assert _read_all(sock).startswith(b"HTTP/1.1 408 ")
    sock.close()


def test_a_slow_body_is_answered_408_and_frees_its_slot(quick: LiveServer) -> None:
    sock = _connect(quick)
    sock.sendall(
        b"POST /v1/meshes HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: model/stl\r\n"
        b"Content-Length: 1000\r\n\r\n" + b"x" * 10
    )
    answer = _read_all(sock)  # the server closes the connection after its answer
    sock.close()
    head, _, body = answer.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 408 "), answer
    problem = json.loads(body)
    assert problem == {
        **PROBLEM_TYPES["request-timeout"].example(),
        "detail": "the request body did not arrive within 1 s (GRASP_BODY_TIMEOUT_S): 10 of "
        "1000 bytes received",
    }
    assert _metric(quick, "grasp_client_requests_in_flight ") == 0


def test_a_token_in_the_query_string_is_not_logged(quick: LiveServer) -> None:
    secret = "qs" + SECRET1
    url = f"{quick.base_url}/v1/meshes/nothing-here?access_token={secret}&x=1"
    with pytest.raises(urllib.error.HTTPError) as info:
        urllib.request.urlopen(url, timeout=WAIT_S)
    assert info.value.code == 404
    info.value.close()
    line = _eventually(
        lambda: [ln for ln in quick.stdout_path.read_text().splitlines() if "nothing-here" in ln],
        "the access log line",
    )
    assert '"GET /v1/meshes/nothing-here?... HTTP/1.1" 404' in line[0], line
    assert secret not in quick.stdout_path.read_text() + quick.stderr(10**7)


@pytest.mark.parametrize(
    ("path", "content_type"),
    [("/v1/meshes", "model/stl"), ("/v1/plan", "application/json")],
)
def test_a_client_that_hangs_up_mid_body_is_a_499_and_one_line(
    quick: LiveServer, path: str, content_type: str
) -> None:
    counted = f'grasp_requests_total{{method="POST",route="{path}",status="499"}}'
    before = _metric(quick, counted) or 0.0
    sock = _connect(quick)
    sock.sendall(
        f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: {content_type}\r\n"
        "Content-Length: 100000\r\n\r\n".encode()
        + b"{" * 1000
    )
    time.sleep(0.2)  # (not needed for the outcome: the body is incomplete either way)
    sock.close()
    _eventually(lambda: (_metric(quick, counted) or 0.0) > before, f"{counted} counted")
    # (the log line is written by the server's log thread: it may follow the count)
    lines = _eventually(
        lambda: [
            ln for ln in quick.stderr(10**7).splitlines() if f"POST {path}: the client closed" in ln
        ],
        "the hang-up's log line",
    )
    log = quick.stderr(10**7)
    assert "Traceback" not in log and "unhandled error" not in log, log
    assert len(lines) == 1, log
    for status in ("500", "400"):
        assert _metric(quick, counted.replace("499", status)) is None


@pytest.fixture(scope="module")
def capped() -> Iterator[LiveServer]:
    """A real open server with a cap of one request per client."""
    server = start_server(
        env={"GRASP_CLIENT_CONCURRENCY": "1", "GRASP_POOL_SIZE": "1", "GRASP_PRELOAD_DEMO": "0"}
    )
    yield server
    server.stop()


def test_a_made_up_forwarded_for_does_not_make_a_new_client(capped: LiveServer) -> None:
    """A local client holds its one slot (a body it does not finish); a second request with
    ``X-Forwarded-For`` naming another address is the same client: 429."""
    hold = _connect(capped)
    hold.sendall(
        b"POST /v1/meshes HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: model/stl\r\n"
        b"Content-Length: 1000\r\n\r\n"
    )
    _eventually(lambda: _metric(capped, "grasp_client_requests_in_flight ") == 1, "the hold")
    request = urllib.request.Request(
        capped.base_url + "/v1/meshes", headers={"X-Forwarded-For": "203.0.113.9"}
    )
    with pytest.raises(urllib.error.HTTPError) as info:
        urllib.request.urlopen(request, timeout=WAIT_S)
    hold.close()
    with info.value as refused:
        assert refused.code == 429
        detail = json.loads(refused.read())["detail"]
    assert "the address 127.0.0.1 already has 1 request" in detail


def test_forwarded_headers_are_read_only_from_the_trusted_proxies() -> None:
    assert proxy_options(Settings()) == {"proxy_headers": False, "forwarded_allow_ips": ""}
    trusted = Settings(trusted_proxies=" 127.0.0.1, 10.0.0.0/8 ")
    assert proxy_options(trusted) == {
        "proxy_headers": True,
        "forwarded_allow_ips": "127.0.0.1,10.0.0.0/8",
    }
    with pytest.raises(ValueError, match="trusted_proxies: expected IP addresses"):
        Settings(trusted_proxies="proxy.lan")


# -- 1: large JSON bodies: bounded, and never decoded or validated on the event loop -----------


def test_inline_arrays_have_length_bounds_in_the_schema(client: TestClient) -> None:
    schema = client.get("/openapi.json").json()["components"]["schemas"]["MeshArrays"]
    assert schema["properties"]["vertices"]["maxItems"] == INLINE_VERTICES == 3 * MAX_FACES
    assert schema["properties"]["faces"]["maxItems"] == INLINE_FACES == MAX_FACES


def test_too_many_inline_vertices_are_refused_by_the_schema() -> None:
    """One vertex over the bound and 4 faces (the issue's body, within the JSON limit)."""
    vertices = b",".join([b"[0,0,0]"] * (INLINE_VERTICES + 1))
    body = (
        b'{"mesh": {"vertices": [' + vertices + b'], "faces": [[0,1,2],[0,2,3],[0,3,1],[1,3,2]]},'
        b' "contacts": [{"position": [0,0,0]}, {"position": [1,0,0]}, {"position": [0,1,0]}]}'
    )
    assert len(body) < Settings().max_json_bytes
    with TestClient(create_app(Settings(pool_size=1, preload_demo=False))) as c:
        r = c.post("/v1/plan", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    problem = r.json()
    assert problem["field"] == "mesh.vertices" and problem["errors"][0]["type"] == "too_long"


@pytest.mark.parametrize("chunked", [False, True])
def test_json_bodies_have_their_own_size_limit(chunked: bool) -> None:
    settings = Settings(pool_size=1, preload_demo=False, max_json_bytes=64 * 1024)
    assert settings.max_json_bytes < settings.max_body_bytes
    body = json.dumps({**DEMO_PLAN, "padding": "x" * 100_000}).encode()
    content: Any = iter([body[:50_000], body[50_000:]]) if chunked else body
    with TestClient(create_app(settings)) as c:
        r = c.post("/v1/plan", content=content, headers={"content-type": "application/json"})
        # a mesh file of the same size is an upload: the body limit, not the JSON one
        stl = c.post("/v1/meshes", content=b"\0" * 100_000, headers={"content-type": "model/stl"})
    assert r.status_code == 413, r.text
    what = "sent more than 65536 bytes" if chunked else f"declares {len(body)} bytes"
    assert r.json() == {
        **PROBLEM_TYPES["payload-too-large"].example(),
        "detail": f"the JSON body {what}; the limit is 65536 bytes (GRASP_MAX_JSON_BYTES)",
    }
    assert stl.status_code == 422, stl.text  # parsed (and refused) as an STL file


def test_health_answers_while_a_json_body_is_being_parsed(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The body's decoding and validation is held on an event the test controls: /healthz is
    answered meanwhile, so it does not run on the event loop; released, the body gets its
    answer (a 422: the friction is negative)."""
    entered, release = threading.Event(), threading.Event()
    threads: list[threading.Thread] = []
    original = bodies.parse_and_validate

    def held(body: bytes, field: Any) -> Any:
        threads.append(threading.current_thread())
        entered.set()
        assert release.wait(WAIT_S), "never released"
        return original(body, field)

    monkeypatch.setattr(bodies, "parse_and_validate", held)
    plan = {**DEMO_PLAN, "friction": -1}
    answers: list[Any] = []
    post = threading.Thread(target=lambda: answers.append(client.post("/v1/plan", json=plan)))
    post.start()
    try:
        assert entered.wait(WAIT_S), "the body was never parsed"
        health: list[int] = []
        probe = threading.Thread(target=lambda: health.append(client.get("/healthz").status_code))
        probe.start()
        probe.join(WAIT_S)
        assert health == [200], "/healthz was not answered while the body was being parsed"
        assert not answers and post.is_alive()  # the body is still held
    finally:
        release.set()
        post.join(WAIT_S)
    assert threads and threads[0] is not threading.main_thread()
    (answer,) = answers
    assert answer.status_code == 422 and answer.json()["field"] == "friction"


# -- 3: other sites' pages: cross-site writes, DNS rebinding, content types --------------------

EVIL = "http://evil.example"


@pytest.fixture(scope="module")
def default_hosts() -> Iterator[TestClient]:
    """The app with the default GRASP_ALLOWED_HOSTS (not the suite's TestClient name), called
    as http://127.0.0.1:8000."""
    app = create_app(Settings(pool_size=1, allowed_hosts=()))
    with TestClient(app, base_url="http://127.0.0.1:8000") as c:
        yield c


def _upload(c: TestClient, **headers: str) -> Any:
    return c.post(
        "/v1/meshes", files={"file": ("cube.obj", UPLOAD_OBJ_EXAMPLE.encode())}, headers=headers
    )


def test_a_host_that_is_not_the_services_is_refused(default_hosts: TestClient) -> None:
    c = default_hosts
    r = c.get("/v1/meshes/demo", headers={"host": "evil.example:8000"})
    assert r.status_code == 421 and r.json() == PROBLEM_TYPES["host-not-allowed"].example()
    for path in ("/docs", "/openapi.json", "/viewer", "/metrics", "/v1/meshes"):
        assert c.get(path, headers={"host": "evil.example"}).status_code == 421, path
    assert _upload(c, host="evil.example:8000").status_code == 421
    for path in ("/healthz", "/readyz"):  # probes may use any name
        assert c.get(path, headers={"host": "10.1.2.3:8000"}).status_code == 200
    for host in ("127.0.0.1:8000", "localhost:8000", "LOCALHOST", "[::1]:8000", "localhost."):
        assert c.get("/v1/meshes/demo", headers={"host": host}).status_code == 200, host


def test_the_allowed_hosts_default_and_setting() -> None:
    assert allowed_hosts((), "127.0.0.1") == ("localhost", "127.0.0.1", "::1")
    assert allowed_hosts((), "192.168.1.20") == ("localhost", "127.0.0.1", "::1", "192.168.1.20")
    assert allowed_hosts((), "0.0.0.0") == ("localhost", "127.0.0.1", "::1")
    assert Settings(allowed_hosts="Lab-PC, [::1]").allowed_hosts == ("lab-pc", "::1")
    for bad in ("http://lab-pc", "lab-pc:8000", "a b"):
        with pytest.raises(ValueError, match="allowed_hosts: expected host names"):
            Settings(allowed_hosts=bad)
    app = create_app(Settings(pool_size=1, preload_demo=False, allowed_hosts="lab-pc"))
    with TestClient(app, base_url="http://lab-pc:8000") as c:
        assert c.get("/v1/meshes").status_code == 200
        assert c.get("/v1/meshes", headers={"host": "127.0.0.1"}).status_code == 421
    with TestClient(create_app(Settings(pool_size=1, preload_demo=False, allowed_hosts="*"))) as c:
        assert c.get("/v1/meshes", headers={"host": "anything.example"}).status_code == 200


def test_another_sites_page_cannot_write(default_hosts: TestClient) -> None:
    """A form post from another site (multipart needs no preflight) is refused, whether the
    browser says so by ``Origin`` or only by ``Sec-Fetch-Site``; the service's own pages
    (same origin) and programs (no such header) may write."""
    c = default_hosts
    refused = _upload(c, origin=EVIL)
    assert refused.status_code == 403, refused.text
    assert refused.json() == {
        **PROBLEM_TYPES["cors-refused"].example(),
        "detail": f"the origin {EVIL!r} is not allowed (GRASP_CORS_ORIGINS)",
    }
    site = _upload(c, **{"sec-fetch-site": "cross-site"})
    assert site.status_code == 403 and site.json()["field"] == "sec-fetch-site", site.text
    assert _upload(c, **{"sec-fetch-site": "same-site"}).status_code == 403
    assert _upload(c, origin="null").status_code == 403
    assert _upload(c, origin="http://127.0.0.1:8001").status_code == 403  # another port
    assert c.delete("/v1/meshes/demo", headers={"origin": EVIL}).status_code == 403
    assert c.post("/v1/plan", json=DEMO_PLAN, headers={"origin": EVIL}).status_code == 403
    # reads stay readable (the browser hides the answer from the page unless CORS allows it)
    assert c.get("/v1/meshes/demo", headers={"origin": EVIL}).status_code == 200
    own = {"origin": "http://127.0.0.1:8000", "sec-fetch-site": "same-origin"}
    assert _upload(c, **own).status_code == 201
    assert _upload(c, **{"sec-fetch-site": "none"}).status_code == 201  # typed into the bar
    assert _upload(c).status_code == 201  # curl, Python, the CLI
    allowed = Settings(pool_size=1, preload_demo=False, allowed_hosts=(), cors_origins=EVIL)
    with TestClient(create_app(allowed), base_url="http://127.0.0.1:8000") as lab:
        assert _upload(lab, origin=EVIL).status_code == 201


@pytest.mark.parametrize(
    "content_type", ["text/plain", "application/x-www-form-urlencoded", "text/html"]
)
def test_an_upload_takes_only_the_documented_content_types(
    default_hosts: TestClient, content_type: str
) -> None:
    r = default_hosts.post(
        "/v1/meshes", content=UPLOAD_OBJ_EXAMPLE, headers={"content-type": content_type}
    )
    assert r.status_code == 415, r.text
    example = PROBLEM_TYPES["unsupported-media-type"].example()
    assert r.json() == {**example, "detail": example["detail"].replace("text/plain", content_type)}
    for ok in ("model/obj", "application/octet-stream"):
        r = default_hosts.post(
            "/v1/meshes?format=obj", content=UPLOAD_OBJ_EXAMPLE, headers={"content-type": ok}
        )
        assert r.status_code == 201, r.text


def test_a_large_body_decoded_by_a_worker_gets_the_same_answers(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Bodies over WORKER_BODY_BYTES are decoded and validated in a planning worker: with the
    threshold at 0 every body goes there, and each answer is the one the thread gives."""
    cube = PLAN_EXAMPLES["inline-arrays"]["value"]
    cases = [
        ("application/json", json.dumps(cube).encode()),
        ("application/json", json.dumps({**cube, "friction": -1}).encode()),
        ("application/json", json.dumps({**DEMO_PLAN, "contacts": [], "extra": 1}).encode()),
        ("application/json", b'{"mesh": {"id": "demo"}, "contacts": [1, 2'),
        ("application/json", b"\xff\xfe not utf-8"),
    ]

    def answers() -> list[tuple[int, Any]]:
        out = []
        for content_type, body in cases:
            r = client.post("/v1/plan", content=body, headers={"content-type": content_type})
            doc = r.json()
            doc.pop("timings_ms", None)
            out.append((r.status_code, doc))
        return out

    in_thread = answers()
    started = client.app.state.pool.started  # type: ignore[attr-defined]
    monkeypatch.setattr(bodies, "WORKER_BODY_BYTES", 0)
    in_worker = answers()
    assert client.app.state.pool.started - started >= len(cases)  # type: ignore[attr-defined]
    assert [s for s, _ in in_thread] == [200, 422, 422, 400, 400]
    assert in_worker == in_thread


@pytest.mark.parametrize(
    ("error", "status", "kind"),
    [
        (DeadlineExceeded("the request ran out of time"), 504, "deadline"),
        (QueueFull("16 requests are waiting"), 503, "overloaded"),
        (WorkerDied("the worker died"), 503, "worker-died"),
    ],
)
def test_the_pools_answer_while_a_worker_decodes_a_body_is_its_own_problem(
    client: TestClient,
    monkeypatch: pytest.MonkeyPatch,
    error: Exception,
    status: int,
    kind: str,
) -> None:
    """A large body goes to a planning worker (WORKER_BODY_BYTES); when the pool answers with a
    deadline, a full queue or a dead worker instead, that is the client's answer, not the 400
    ``malformed-body`` of a body that cannot be read (FastAPI wraps whatever reading the body
    raises in a 400)."""

    class Refusing:
        def __init__(self, *args: Any) -> None:
            pass

        async def __call__(self, job: str, payload: Any) -> Any:
            assert job == "decode_body"
            raise error

    monkeypatch.setattr(bodies, "WORKER_BODY_BYTES", 0)
    monkeypatch.setattr(bodies, "Runner", Refusing)
    r = client.post("/v1/plan", json=DEMO_PLAN)
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == "application/problem+json"
    doc = r.json()
    assert doc["status"] == status and doc["type"].endswith("/" + kind), doc
    assert "cannot be read" not in doc["detail"]
