"""Shared fixtures: the benchmark objects, built once per session; a check that an n-th finger
query is certified by ray shooting alone. The session's gate directory (``tests/pool_jobs.py``)."""

from __future__ import annotations

import importlib
import os
import shutil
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
_GATES = "GRASP_TEST_GATES"  # pool_jobs.GATES_ENV (not imported here: it imports the service)


def pytest_configure(config: pytest.Config) -> None:
    """A fresh gate directory for this session, in the environment before any worker, fork
    server, Ray or subprocess starts, so that all of them see it (and no other session's)."""
    os.environ[_GATES] = tempfile.mkdtemp(prefix="grasp-gates-")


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
