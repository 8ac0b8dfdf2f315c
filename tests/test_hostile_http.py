"""Hostile clients at the HTTP layer (issue 21): what each did to the service, and that it no
longer does it. Each test provokes the behaviour with a mechanism it controls (an event, a
socket it writes by hand), never with a body big enough or a machine slow enough."""

from __future__ import annotations

import subprocess
import sys

import pytest

from service.access import AccessConfigError, read_tokens
from tests.live_server import ROOT

SECRET1 = "pB3x0l0XnmQ2rJzOqfK1s7c3n7PjY3hWm2v3cq9Jb0U"
SECRET2 = "Qm1hV2t0cXc5Tm5Yd2RkZ1lKc2VhQ1dqR0tOZ3ZqUlE"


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
