"""Shared fixtures: the benchmark objects, built once per session."""

from __future__ import annotations

import numpy as np
import pytest

from planner.geometry.objects import box602, icosphere642, torus1225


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
