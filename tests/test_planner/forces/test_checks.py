"""The payload's compiled re-checks (planner.forces._checks) against their numpy formulas on the
same inputs: the simplex's own answers and broken copies of them, under every contact model,
with limits per finger, per answer and none; the duals' bound on the kernel's real duals."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from planner._rows import along, distinct_slots, dots
from planner.closure.contact_model import ContactModel
from planner.closure.wrenches import contact_frames
from planner.forces import _checks, _simplex
from planner.forces import simplex as fast
from planner.forces.arguments import default_directions
from planner.forces.check import answer_failures, compiled_answer_failures
from planner.forces.cones import columns

G = 9.81
MODELS = [
    ContactModel(0.5, 8, "linearized", 0.0),
    ContactModel(0.5, 6, "linearized", 0.004),
    ContactModel(0.5, 8, "coulomb", 0.0),
    ContactModel(0.5, 8, "coulomb", 0.004),
    ContactModel(0.0, 8, "coulomb", 0.0),
]
IDS = ["pyramid", "pyramid-soft", "coulomb", "coulomb-soft", "frictionless"]


def grasps(count: int, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``count`` seeded grasps of ``n`` fingers on a 5 cm sphere, the first three contacts
    shared (as a plan's): points and normals (count, n, 3), the centre (3,)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(count, n, 3))
    u /= np.linalg.norm(u, axis=2, keepdims=True)
    u[:, :3] = u[0, :3]
    c = np.array([0.01, -0.02, 0.005])
    return c + 0.05 * u, u, c


def broken(
    nrm: np.ndarray, forces: np.ndarray, torsion: np.ndarray, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Copies of the answers, each broken one way at random (or left alone): scaled by 1.01,
    a tangential push past the cone at one finger, a torsion, a finger pushing 1% harder."""
    rng = np.random.default_rng(seed)
    f, t = forces.copy(), torsion.copy()
    g, k, n = f.shape[:3]
    how = rng.integers(0, 5, size=(g, k))
    finger = rng.integers(0, n, size=(g, k))
    _, t1, _ = contact_frames(nrm.reshape(-1, 3))
    t1 = t1.reshape(g, n, 3)
    for gi in range(g):
        for kj in range(k):
            i = finger[gi, kj]
            size = 1.0 + np.abs(f[gi, kj]).max()
            if how[gi, kj] == 1:
                f[gi, kj] *= 1.01
            elif how[gi, kj] == 2:
                f[gi, kj, i] += 2.0 * size * t1[gi, i]
            elif how[gi, kj] == 3:
                t[gi, kj, i] += 1e-3 * size
            elif how[gi, kj] == 4:
                f[gi, kj, i] -= 0.01 * size * nrm[gi, i]  # (inward: along -normal)
    return f, t


@pytest.mark.parametrize("model", MODELS, ids=IDS)
@pytest.mark.parametrize("limits", ["per-finger", "per-answer", "none"])
def test_the_compiled_checks_judge_every_answer_as_numpy_does(
    model: ContactModel, limits: str
) -> None:
    pts, nrm, c = grasps(5, 4, seed=3)
    dirs = default_directions()
    max_force = np.linspace(8.0, 12.0, 4)
    out = fast.simplex_payloads(pts, nrm, model, c, max_force, dirs, G, 1e-6)
    assert out.ok.any()
    rho = np.maximum(np.linalg.norm(pts - c, axis=2).max(axis=1), 1e-9)
    wrench = np.zeros((*out.masses.shape, 6))
    wrench[..., :3] = (out.masses * G)[..., None] * dirs
    bound: Any = {
        "per-finger": max_force,
        "per-answer": np.linspace(9.0, 11.0, out.masses.size).reshape(*out.masses.shape, 1),
        "none": None,
    }[limits]
    f, t = broken(nrm, out.forces, out.torsion, seed=7)
    slots = distinct_slots(pts, nrm)
    for forces, torsion in ((out.forces, out.torsion), (f, t)):
        args = (pts, nrm, model, c, rho, bound, 1e-6, wrench, forces, torsion, 10.0)
        ref = answer_failures(*args)
        got = compiled_answer_failures(*args, slots)
        assert [why for _, why in got] == [why for _, why in ref]
        for (mask, _), (want, _) in zip(got, ref, strict=True):
            np.testing.assert_array_equal(mask, want)
    # the broken answers fail every test somewhere and pass it elsewhere
    assert all(want.any() and not want.all() for want, _ in ref)
    # the simplex's own answers pass them all where it says so (under its own limits)
    if limits != "per-answer":
        own = answer_failures(*args[:8], out.forces, out.torsion, 10.0)
        assert not any(want[out.ok].any() for want, _ in own)


def test_a_non_finite_answer_is_judged_by_numpy() -> None:
    pts, nrm, c = grasps(2, 4, seed=1)
    model = MODELS[0]
    forces = np.zeros((2, 3, 4, 3))
    forces[1, 2, 0, 0] = np.nan
    torsion = np.zeros((2, 3, 4))
    wrench = np.zeros((2, 3, 6))
    args = (pts, nrm, model, c, np.full(2, 0.05), np.full(4, 10.0), 1e-6, wrench, forces, torsion)
    got = compiled_answer_failures(*args)
    assert [why for _, why in got] == ["forces and torsion must be finite"]
    np.testing.assert_array_equal(got[0][0], [[False] * 3, [False, False, True]])


@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_the_compiled_dual_bound_is_its_numpy_formula(model: ContactModel) -> None:
    """The bound ``sum_i u_i max(0, h_i(c)) / (-c . e)`` (module docstring of
    planner.forces.simplex) of the kernel's real duals, held and unheld directions."""
    pts, nrm, c = grasps(4, 4, seed=5)
    g, n = pts.shape[:2]
    cols = columns(pts.reshape(-1, 3), nrm.reshape(-1, 3), model, c)
    d = cols.shape[1]
    wh = cols.wrench.reshape(g, n, d, 6).copy()
    wh[..., 3:] /= 0.07
    bounds = np.tile(np.linspace(0.8, 1.0, n), (g, 1))
    dirs = default_directions()
    soc = cols.kind == "soc"
    _, _, y, status, _ = _simplex.solve(
        wh, cols.normal.reshape(g, n, d), bounds, dirs, soc, model.friction
    )
    assert (status == _simplex.OPTIMAL).any()
    cy = y[..., :6]
    h = (cy @ wh.reshape(g, n * d, 6).transpose(0, 2, 1)).reshape(g, -1, n, d)
    if soc:
        top = h[..., 0] + model.friction * np.sqrt(along(np.add, h[..., 1:] ** 2, 3))
    else:
        top = along(np.maximum, h, 3)
    lift = -dots(cy[..., :3], dirs)
    reach = (np.maximum(top, 0.0) @ bounds[..., None])[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        want = np.where(lift > 0, reach / lift, np.inf)
    got = _checks.upper_bounds(y, wh, bounds, dirs, soc, model.friction)
    np.testing.assert_array_equal(np.isinf(got), np.isinf(want))
    finite = np.isfinite(want)
    np.testing.assert_allclose(got[finite], want[finite], rtol=1e-12, atol=1e-15)
