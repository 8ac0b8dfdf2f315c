"""Shared fixtures: the benchmark objects, built once per session; a check that an n-th finger
query is certified by ray shooting alone. The session's gate directory (``tests/pool_jobs.py``)."""

from __future__ import annotations

import importlib
import os
import shutil
import signal
import tempfile
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from planner.geometry.objects import box602, icosphere642, torus1225

#: the in-process apps are called through Starlette's TestClient, whose requests say
#: ``Host: testserver``: a name the service allows only when told (GRASP_ALLOWED_HOSTS,
#: service/http/guard.py). tests/live_server.py starts real servers without it (their default).
TEST_CLIENT_HOSTS = "testserver,localhost,127.0.0.1,::1"
os.environ.setdefault("GRASP_ALLOWED_HOSTS", TEST_CLIENT_HOSTS)
#: the request deadline of every app and server a test makes without choosing one: the default
#: 30 s is a statement about the machine's speed (a heavy documented example on a loaded 2-core
#: machine can take it), and no test may depend on that. The tests of deadlines choose theirs
#: (``deadline_s=...``, ``GRASP_DEADLINE_S``) and hold their jobs at gates past it.
os.environ.setdefault("GRASP_DEADLINE_S", "600")
_GATES = "GRASP_TEST_GATES"  # pool_jobs.GATES_ENV (not imported here: it imports the service)


def pytest_configure(config: pytest.Config) -> None:
    """A fresh gate directory for this session, in the environment before any worker, fork
    server, Ray or subprocess starts, so that all of them see it (and no other session's).

    And Ctrl-C as a terminal delivers it: a shell without job control starts a background
    command (``make test &``, ``nohup pytest &``, some CI runners) with SIGINT ignored, and
    every process started from it inherits that, so a test that sends SIGINT to a batch run
    would wait for an exit that never comes. Python's own handler here makes the children
    start with SIGINT at its default again (an exec keeps an ignored signal ignored, not a
    handler)."""
    os.environ[_GATES] = tempfile.mkdtemp(prefix="grasp-gates-")
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


#: tests slower than about 5 s on the 2-core machine (``--durations``), marked by name so that
#: ``-m "not slow"`` gives a quick loop; ``make test`` runs them all
SLOW = {
    "test_friction.py::test_epsilon_interval_brackets_a_finer_linearisation",
    "test_docker.py::test_fresh_venv_install",
    "test_schema.py::test_api_conforms_to_its_schema",
    "test_batch.py::test_ctrl_c_leaves_only_whole_files_and_the_rerun_goes_on",
    "test_batch.py::test_a_killed_run_leaves_whole_results_and_the_rerun_cleans_up",
    "test_batch.py::test_the_docs_batch_example_runs_as_shown",
    "test_store_server.py::test_sigkill_during_an_upload_loses_nothing_acknowledged",
    "test_access.py::test_a_live_server_logs_no_token",
    "test_friction.py::test_rest_and_cli_carry_the_model",
    "test_corpus.py::test_service_answers_every_upload_with_201_or_422",
}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The markers (pyproject.toml lists them), given by what a test uses, so that none is
    forgotten: ``browser`` for a module that drives Chromium (tests/browser.py), ``ray`` for a
    test on the ``ray_session`` fixture (and one pytest-xdist group for all of them: one Ray
    at a time on the machine), ``container`` for the lab container's files (test_docker.py),
    ``slow`` for the tests in :data:`SLOW`. Tests that share a node id are refused (pytest-xdist
    would run one of them)."""
    from browser import chromium

    seen: dict[str, int] = {}
    for item in items:
        _one_id_per_operation(item)
        seen[item.nodeid] = seen.get(item.nodeid, 0) + 1
        module = getattr(item, "module", None)
        if module is not None and getattr(module, "chromium", None) is chromium:
            item.add_marker(pytest.mark.browser)
        if "ray_session" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.ray)
            item.add_marker(pytest.mark.xdist_group("ray"))
        if item.path.name == "test_docker.py":
            item.add_marker(pytest.mark.container)
        name = f"{item.path.name}::{getattr(item, 'originalname', item.name)}"
        if name in SLOW:
            item.add_marker(pytest.mark.slow)
    twice = sorted(nodeid for nodeid, n in seen.items() if n > 1)
    if twice:  # pytest-xdist would run one test of each such id, quietly
        raise pytest.UsageError(f"tests share a node id: {twice}")


def _one_id_per_operation(item: pytest.Item) -> None:
    """Schemathesis names its test of each API operation ``test[POST /v1/plan]``, but under
    pytest 9 all of them get the one node id ``test`` (built from the function's name), and
    pytest-xdist then runs one operation of the API. The operation goes into the id."""
    label = getattr(item, "operation_label", None)
    node_id = getattr(item, "_id", None)
    if label and node_id is not None and getattr(node_id, "params", "") is None:
        item._id = node_id.with_params(label)


def pytest_unconfigure(config: pytest.Config) -> None:
    root = os.environ.pop(_GATES, None)
    if root:
        shutil.rmtree(root, ignore_errors=True)


def _arrays(mesh):  # type: ignore[no-untyped-def]
    v = np.asarray(mesh.vertices)
    n = np.asarray(mesh.vertex_normals)
    c = np.asarray(mesh.center_mass)
    rho = float(np.max(np.linalg.norm(v - c, axis=1)))
    return v, n, c, rho


@pytest.fixture(scope="session")
def sphere():  # type: ignore[no-untyped-def]
    return _arrays(icosphere642())


@pytest.fixture(scope="session")
def box():  # type: ignore[no-untyped-def]
    return _arrays(box602())


@pytest.fixture(scope="session")
def torus():  # type: ignore[no-untyped-def]
    return _arrays(torus1225())


@pytest.fixture
def ray_shooting_only(monkeypatch) -> Callable[..., Any]:  # type: ignore[no-untyped-def]
    """``check(obj, idx, friction, step=1)``: nth_finger with the fixed contacts at vertices
    ``idx`` of ``obj`` (a fixture's ``(v, n, c, rho)``), every vertex a candidate, m = 6; asserts
    that no feasible candidate needed the fallback of ray shooting (``nth_finger._certify``) and
    that every ``step``-th certificate passes :func:`planner.verify_certificate`; returns the
    result."""
    from planner import nth_finger, verify_certificate

    nf_module = importlib.import_module("planner.closure.nth_finger")  # (the package's function)
    calls: list[int] = []
    original = nf_module._certify

    def spy(g, *args):  # type: ignore[no-untyped-def]
        calls.append(len(g))
        return original(g, *args)

    monkeypatch.setattr(nf_module, "_certify", spy)

    def check(obj, idx, friction: float, step: int = 1):  # type: ignore[no-untyped-def]
        v, n, c, rho = obj
        args = {"friction": friction, "cone_edges": 6, "center": c, "torque_scale": rho}
        res = nth_finger(v[idx], n[idx], v, n, **args)
        assert res.uncertified == 0 and calls == []
        for i in list(res.certificates)[::step]:
            verdict = verify_certificate(res.certificates[i], v[idx], n[idx], v[i], n[i], **args)
            assert verdict.valid, (i, verdict.reasons)
        return res

    return check
