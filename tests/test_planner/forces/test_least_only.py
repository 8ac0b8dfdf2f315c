"""The payload's ``least_only`` pruning (planner.forces.simplex, the kernel's ``prune``): a
grasp's directions are solved along the warm path until every one left is bounded to hold
more than the least so far; the least, its direction (ties included) and every direction
solved are the full computation's, bit for bit; a skipped direction's mass is a lower bound
above the least; and the pruning is taken (fewer directions solved) on a plan's grasps."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from planner.closure.contact_model import ContactModel
from planner.forces import _simplex
from planner.forces import simplex as fast
from planner.forces.arguments import default_directions

G = 9.81
MODELS = [
    ContactModel(0.5, 8, "linearized", 0.0),
    ContactModel(0.4, 6, "linearized", 0.004),
    ContactModel(0.5, 8, "coulomb", 0.0),
    ContactModel(0.6, 8, "coulomb", 0.004),
]
IDS = ["pyramid", "pyramid-soft", "coulomb", "coulomb-soft"]


def sphere_grasps(count: int, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``count`` seeded grasps of ``n`` fingers on a 5 cm sphere, the centre off the origin."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(count, n, 3))
    u /= np.linalg.norm(u, axis=2, keepdims=True)
    c = np.array([0.01, -0.02, 0.005])
    return c + 0.05 * u, u, c


def symmetric_grasps() -> list[tuple[np.ndarray, np.ndarray]]:
    """Ties: six fingers on a cube's face centres, four on a regular tetrahedron, four on a
    square's sides (each grasp holds several of the 26 directions equally)."""
    six = np.vstack([np.eye(3), -np.eye(3)])
    tetra = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / np.sqrt(3)
    square = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]])
    return [(0.04 * u[None], u[None]) for u in (six, tetra, square)]


def both(
    pts: np.ndarray, nrm: np.ndarray, c: np.ndarray, model: ContactModel, limits: Any
) -> tuple[fast.SimplexPayloads, fast.SimplexPayloads]:
    dirs = default_directions()
    limits = np.broadcast_to(np.asarray(limits, float), pts.shape[1]).copy()
    full = fast.simplex_payloads(pts, nrm, model, c, limits, dirs, G, 1e-6)
    least = fast.simplex_payloads(pts, nrm, model, c, limits, dirs, G, 1e-6, least_only=True)
    return full, least


def assert_the_same_least(full: fast.SimplexPayloads, least: fast.SimplexPayloads) -> None:
    assert full.solved.all()
    np.testing.assert_array_equal(least.ok, full.ok)
    ok = full.ok
    masses = np.where(least.solved, least.masses, np.inf)
    np.testing.assert_array_equal(masses.min(axis=1)[ok], full.masses.min(axis=1)[ok])
    np.testing.assert_array_equal(masses.argmin(axis=1)[ok], full.masses.argmin(axis=1)[ok])
    # the directions solved are solved as in the full computation (the same path, bits)
    solved = least.solved & ok[:, None]
    np.testing.assert_array_equal(least.masses[solved], full.masses[solved])
    np.testing.assert_array_equal(least.forces[solved], full.forces[solved])
    # a skipped direction: a lower bound of its mass, above the least by the margin
    skipped = ~least.solved & ok[:, None]
    assert (least.masses[skipped] <= full.masses[skipped] * (1 + 1e-12)).all()
    lowest = np.broadcast_to(full.masses.min(axis=1)[:, None], skipped.shape)[skipped]
    assert (least.masses[skipped] > lowest * (1 + fast.PRUNE_MARGIN)).all()
    assert not least.forces[~least.solved].any()


@pytest.mark.parametrize("model", MODELS, ids=IDS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_least_and_its_direction_are_the_full_computation_s(
    model: ContactModel, seed: int
) -> None:
    pts, nrm, c = sphere_grasps(12, 4, seed)
    full, least = both(pts, nrm, c, model, np.array([8.0, 9.0, 10.0, 12.0]))
    assert full.ok.sum() >= 10
    assert_the_same_least(full, least)
    assert not least.solved.all()  # (the pruning is taken on some grasp)


@pytest.mark.parametrize("model", MODELS, ids=IDS)
@pytest.mark.parametrize("shape", [0, 1, 2], ids=["cube", "tetrahedron", "square"])
def test_ties_of_symmetric_grasps_keep_the_first_direction(model: ContactModel, shape: int) -> None:
    pts, nrm = symmetric_grasps()[shape]
    full, least = both(pts, nrm, np.zeros(3), model, 10.0)
    assert_the_same_least(full, least)
    if full.ok[0]:
        lowest = full.masses.min()
        assert (full.masses <= lowest * (1 + 1e-9)).sum() >= 2  # (a tie at the least)
        # no direction tied (to the margin) with the least is skipped
        assert least.solved[full.masses <= lowest * (1 + fast.PRUNE_MARGIN)].all()


def test_a_grasp_that_cannot_hold_some_direction_stops_at_it() -> None:
    """Two frictionless antipodal pairs in a plane: no force holds gravity along the plane's
    normal, so the payload is 0 at its first such direction (ties at 0), also pruned."""
    u = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]])
    model = ContactModel(0.0, 8, "linearized", 0.0)
    full, least = both(0.04 * u[None], u[None], np.zeros(3), model, 10.0)
    assert full.ok.all() and full.masses.min() == 0.0 and (full.masses == 0).sum() >= 2
    assert_the_same_least(full, least)


def test_the_kernel_skips_the_rest_of_the_path_only() -> None:
    """The kernel's SKIPPED directions are a suffix of its path, their s an upper bound."""
    pts, nrm, c = sphere_grasps(10, 4, seed=3)
    model = MODELS[0]
    dirs = default_directions()
    order = fast._path(dirs)
    args = _unit_arrays(pts, nrm, c, model)
    s_all, _, _, status_all, steps_all = _simplex.solve(*args, dirs, False, 0.5, order=order)
    prune = fast._combinations(dirs, order)
    s, _, _, st, steps = _simplex.solve(*args, dirs, False, 0.5, order=order, prune=prune)
    skipped = st == _simplex.SKIPPED
    assert skipped.any() and not skipped.all(axis=1).any()
    along = skipped[:, order]
    assert (np.diff(along.astype(int), axis=1) >= 0).all()  # (once skipped, the rest too)
    np.testing.assert_array_equal(s[~skipped], s_all[~skipped])
    assert (steps[skipped] == 0).all() and steps.sum() < steps_all.sum()
    assert (status_all != _simplex.SKIPPED).all()  # (without prune: every direction)
    assert (s[skipped] >= s_all[skipped] * (1 - 1e-12)).all()


def _unit_arrays(
    pts: np.ndarray, nrm: np.ndarray, c: np.ndarray, model: ContactModel
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from planner.forces.cones import columns

    g, n = pts.shape[:2]
    cols = columns(pts.reshape(-1, 3), nrm.reshape(-1, 3), model, c)
    d = cols.wrench.shape[1]
    rho = np.linalg.norm(pts - c, axis=2).max(axis=1)
    wh = cols.wrench.reshape(g, n, d, 6).copy()
    wh[..., 3:] /= rho[:, None, None, None]
    return wh, cols.normal.reshape(g, n, d), np.ones((g, n))


def test_every_combination_is_exact_and_before_its_target() -> None:
    dirs = default_directions()
    order = fast._path(dirs)
    combos = fast._combinations(dirs, order)
    position = np.empty(len(dirs), dtype=int)
    position[order] = np.arange(len(dirs))
    assert len(combos.target) > 100 and combos.at[-1] == len(combos.target)
    for p in range(len(dirs)):
        for ci in range(combos.at[p], combos.at[p + 1]):
            members, coef = combos.members[ci], combos.coef[ci]
            assert (coef >= 0).all() and (coef > 0).sum() >= 2
            np.testing.assert_allclose(coef @ dirs[members], dirs[combos.target[ci]], atol=1e-12)
            assert position[members].max() == p < position[combos.target[ci]]
