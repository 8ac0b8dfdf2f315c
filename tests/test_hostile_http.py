"""Hostile clients at the HTTP layer (issue 21): what each did to the service, and that it no
longer does it. Each test provokes the behaviour with a mechanism it controls (an event, a
socket it writes by hand), never with a body big enough or a machine slow enough."""

from __future__ import annotations

import random
import re
import string
import subprocess
import sys
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from service.access import AccessConfigError, read_tokens
from service.app import create_app
from service.settings import Settings
from tests.live_server import ROOT

SECRET1 = "pB3x0l0XnmQ2rJzOqfK1s7c3n7PjY3hWm2v3cq9Jb0U"
SECRET2 = "Qm1hV2t0cXc5Tm5Yd2RkZ1lKc2VhQ1dqR0tOZ3ZqUlE"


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
