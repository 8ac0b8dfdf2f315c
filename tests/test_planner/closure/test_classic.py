"""Tests of the classic hull test, the LP oracle and the classic n-th finger loop."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.spatial import QhullError

import planner.closure.hull as hull
from planner.closure.classic import (
    LP_TOLERANCE,
    HullStatus,
    LPStatus,
    classic_nth_finger,
    hull_force_closure,
    lp_force_closure,
    wrench_rank,
)
from planner.closure.wrenches import primitive_wrenches
from planner.errors import InputError
from planner.geometry.objects import box602, icosphere642

ORIGIN = np.zeros(3)
TETRAHEDRON = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / math.sqrt(3.0)


def grasp_wrenches(
    points: np.ndarray, normals: np.ndarray, mu: float, m: int = 6, rho: float = 0.05
) -> np.ndarray:
    return primitive_wrenches(points, normals, mu, m, ORIGIN, rho).reshape(-1, 6)


def hypercube() -> np.ndarray:
    """(64, 6): the vertices of [-1, 1]^6."""
    return np.array(list(itertools.product([-1.0, 1.0], repeat=6)))


# --- known answers -------------------------------------------------------------------------------


def test_hypercube_distance_is_one() -> None:
    test = hull_force_closure(hypercube())
    assert test.status is HullStatus.OK
    assert test.force_closure
    assert test.distance == pytest.approx(1.0, abs=1e-12)


def test_cross_polytope_distance() -> None:
    cross = np.vstack([np.eye(6), -np.eye(6)])
    test = hull_force_closure(cross)
    assert test.force_closure
    assert test.distance == pytest.approx(1.0 / math.sqrt(6.0), abs=1e-12)
    lp = lp_force_closure(cross)
    assert lp.force_closure
    assert lp.t == pytest.approx(1.0 / 12.0)  # the uniform combination is optimal


def test_shifted_hypercube_is_outside_by_two() -> None:
    shifted = hypercube() + np.array([3.0, 0, 0, 0, 0, 0])
    test = hull_force_closure(shifted)
    assert test.status is HullStatus.OK
    assert not test.force_closure
    assert test.distance == pytest.approx(-2.0, abs=1e-12)
    lp = lp_force_closure(shifted)
    assert lp.status is LPStatus.OK
    assert not lp.force_closure
    assert lp.t == -math.inf


def test_origin_on_the_boundary_is_not_force_closure() -> None:
    shifted = hypercube() + np.array([1.0, 0, 0, 0, 0, 0])  # origin on the facet x1 = 0
    test = hull_force_closure(shifted)
    assert test.status is HullStatus.OK
    assert abs(test.distance) < 1e-12
    assert not test.force_closure
    assert not lp_force_closure(shifted).force_closure


def test_tetrahedral_sphere_grasp_is_force_closure() -> None:
    w = grasp_wrenches(0.05 * TETRAHEDRON, TETRAHEDRON, mu=0.5)
    test = hull_force_closure(w)
    lp = lp_force_closure(w)
    assert test.status is HullStatus.OK and test.force_closure
    assert test.distance > 0.1
    assert lp.status is LPStatus.OK and lp.force_closure
    assert 0.0 < lp.t <= 1.0 / w.shape[0] + 1e-12


def test_box_pinch_is_rank_deficient() -> None:
    mesh = box602()
    # The centres of the faces x = +-0.05: both contacts on the x axis through the centre.
    centres = np.array([[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0]])
    idx = [int(np.argmin(np.linalg.norm(mesh.vertices - c, axis=1))) for c in centres]
    points = mesh.vertices[idx]
    np.testing.assert_allclose(points, centres, atol=1e-15)
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])  # face normals (exact)
    w = grasp_wrenches(points, normals, mu=0.5)
    assert wrench_rank(w) == 5  # no torque about the x axis
    test = hull_force_closure(w)
    assert test.status is HullStatus.RANK_DEFICIENT
    assert not test.force_closure
    assert test.distance == 0.0
    assert "rank 5" in test.message
    lp = lp_force_closure(w)
    assert lp.status is LPStatus.RANK_DEFICIENT and not lp.force_closure


def test_three_contacts_on_one_face_are_not_force_closure() -> None:
    points = np.array([[0.01, 0.0, 0.05], [-0.01, 0.01, 0.05], [0.0, -0.02, 0.05]])
    normals = np.tile([0.0, 0.0, 1.0], (3, 1))
    w = grasp_wrenches(points, normals, mu=0.5)
    test = hull_force_closure(w)
    assert test.status is HullStatus.OK
    assert not test.force_closure
    # Every force has the same z component -1 / sqrt(1 + mu^2): the wrenches lie in an affine
    # hyperplane at that distance from the origin (qhull needs QJ for this flat input).
    assert test.distance == pytest.approx(-1.0 / math.sqrt(1.25), rel=1e-6)
    lp = lp_force_closure(w)
    assert lp.status is LPStatus.OK and not lp.force_closure


# --- degenerate input: typed statuses, never exceptions ------------------------------------------


@pytest.mark.parametrize("n", [0, 1, 3, 5])
def test_fewer_than_six_wrenches_are_rank_deficient(n: int) -> None:
    w = np.random.default_rng(n).normal(size=(n, 6))
    test = hull_force_closure(w)
    assert test.status is HullStatus.RANK_DEFICIENT and not test.force_closure
    assert lp_force_closure(w).status is LPStatus.RANK_DEFICIENT


def test_six_independent_wrenches_are_not_force_closure() -> None:
    w = np.eye(6)
    test = hull_force_closure(w)
    assert test.status is HullStatus.OK
    assert not test.force_closure
    assert test.distance == pytest.approx(-1.0 / math.sqrt(6.0))  # plane sum(x) = 1
    lp = lp_force_closure(w)
    assert lp.status is LPStatus.OK and not lp.force_closure


def test_flat_full_rank_input_is_handled() -> None:
    w = np.random.default_rng(1).normal(size=(12, 6))
    w[:, 0] = 1.0  # affine hyperplane x1 = 1, linear rank 6
    test = hull_force_closure(w)
    assert test.status is HullStatus.OK
    assert not test.force_closure
    assert test.distance == pytest.approx(-1.0, abs=1e-6)
    assert "QJ" in test.message


def test_subspace_input_is_rank_deficient() -> None:
    rng = np.random.default_rng(2)
    w = rng.normal(size=(20, 5)) @ rng.normal(size=(5, 6))
    assert wrench_rank(w) == 5
    assert hull_force_closure(w).status is HullStatus.RANK_DEFICIENT
    assert lp_force_closure(w).status is LPStatus.RANK_DEFICIENT


def test_duplicated_wrenches() -> None:
    w = grasp_wrenches(0.05 * TETRAHEDRON, TETRAHEDRON, mu=0.5)
    doubled = np.vstack([w, w, w])
    single, triple = hull_force_closure(w), hull_force_closure(doubled)
    assert triple.status is HullStatus.OK and triple.force_closure
    assert triple.distance == pytest.approx(single.distance, rel=1e-9)
    assert lp_force_closure(doubled).force_closure


def test_zero_wrenches() -> None:
    test = hull_force_closure(np.zeros((10, 6)))
    assert test.status is HullStatus.RANK_DEFICIENT


def test_qhull_failing_twice_gives_qhull_error(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str | None] = []

    def broken(points: np.ndarray, qhull_options: str | None = None) -> None:
        calls.append(qhull_options)
        raise QhullError("QH6271 qhull topology error (simulated dupridge)")

    monkeypatch.setattr(hull, "ConvexHull", broken)
    test = hull_force_closure(hypercube())
    assert calls == [None, "QJ"]
    assert test.status is HullStatus.QHULL_ERROR
    assert not test.force_closure
    assert math.isnan(test.distance)
    assert "QH6271" in test.message


def test_qhull_failing_once_is_retried_with_joggle(monkeypatch: pytest.MonkeyPatch) -> None:
    real = hull.ConvexHull

    def flaky(points: np.ndarray, qhull_options: str | None = None) -> object:
        if qhull_options is None:
            raise QhullError("QH6154 simulated flat simplex")
        return real(points, qhull_options=qhull_options)

    monkeypatch.setattr(hull, "ConvexHull", flaky)
    test = hull_force_closure(hypercube())
    assert test.status is HullStatus.OK and test.force_closure
    assert test.distance == pytest.approx(1.0, abs=1e-6)
    assert "QJ" in test.message


@pytest.mark.parametrize(
    "bad",
    [np.zeros((7, 5)), np.zeros((2, 7, 6)), np.full((8, 6), np.nan), [["a"] * 6] * 8],
)
def test_invalid_wrenches_raise_input_error(bad: object) -> None:
    with pytest.raises(InputError) as info:
        hull_force_closure(bad)  # type: ignore[arg-type]
    assert info.value.field == "wrenches"
    with pytest.raises(InputError):
        lp_force_closure(bad)  # type: ignore[arg-type]


# --- hull and LP agree --------------------------------------------------------------------------


def test_hull_and_lp_agree_on_random_icosphere_grasps() -> None:
    mesh = icosphere642()
    vertices, normals = mesh.vertices, mesh.vertex_normals
    rng = np.random.default_rng(20240611)
    verdicts = []
    for k in range(30):
        mu = (0.3, 0.5, 1.0)[k % 3]
        idx = rng.choice(len(vertices), size=4, replace=False)
        w = grasp_wrenches(vertices[idx], normals[idx], mu=mu)
        hull, lp = hull_force_closure(w), lp_force_closure(w)
        assert hull.status is HullStatus.OK
        assert lp.status is LPStatus.OK
        if abs(hull.distance) > 1e-6:  # away from the boundary the two must agree
            assert hull.force_closure == lp.force_closure, (k, hull, lp)
        verdicts.append(hull.force_closure)
    # The sample exercises both answers.
    assert any(verdicts) and not all(verdicts)


def test_lp_threshold_is_relative_to_uniform_weight() -> None:
    w = grasp_wrenches(0.05 * TETRAHEDRON, TETRAHEDRON, mu=0.5)
    lp = lp_force_closure(w)
    assert lp.t * w.shape[0] > LP_TOLERANCE
    assert lp.t * w.shape[0] <= 1.0 + 1e-9


# --- the classic n-th finger loop ---------------------------------------------------------------


def test_classic_nth_finger_matches_per_candidate_tests() -> None:
    mesh = icosphere642()
    vertices, normals = mesh.vertices, mesh.vertex_normals
    rng = np.random.default_rng(7)
    fixed_idx = rng.choice(len(vertices), size=3, replace=False)
    fixed = grasp_wrenches(vertices[fixed_idx], normals[fixed_idx], mu=0.5)
    cand_idx = rng.choice(len(vertices), size=25, replace=False)
    cand = primitive_wrenches(vertices[cand_idx], normals[cand_idx], 0.5, 6, ORIGIN, 0.05)
    result = classic_nth_finger(fixed, cand)
    assert result.feasible.shape == (25,) and result.feasible.dtype == np.bool_
    assert result.distance.shape == (25,) and result.distance.dtype == np.float64
    assert result.status.shape == (25,)
    for v in range(25):
        single = hull_force_closure(np.vstack([fixed, cand[v]]))
        assert result.feasible[v] == single.force_closure
        assert result.distance[v] == pytest.approx(single.distance, rel=1e-9, abs=1e-12)
        assert result.status[v] is single.status
        if abs(single.distance) > 1e-6:
            assert (
                lp_force_closure(np.vstack([fixed, cand[v]])).force_closure == single.force_closure
            )
    assert result.feasible.any()
    with pytest.raises(ValueError):
        result.feasible[0] = not result.feasible[0]


def test_classic_nth_finger_with_no_candidates() -> None:
    fixed = grasp_wrenches(0.05 * TETRAHEDRON[:3], TETRAHEDRON[:3], mu=0.5)
    result = classic_nth_finger(fixed, np.zeros((0, 6, 6)))
    assert result.feasible.shape == (0,)


def test_classic_nth_finger_validates_shapes() -> None:
    fixed = np.zeros((12, 6))
    with pytest.raises(InputError) as info:
        classic_nth_finger(fixed, np.zeros((4, 6)))
    assert info.value.field == "candidate_wrenches"
    with pytest.raises(InputError) as info:
        classic_nth_finger(np.zeros((12, 5)), np.zeros((4, 6, 6)))
    assert info.value.field == "fixed_wrenches"
    cand = np.zeros((4, 6, 6))
    cand[2, 1, 3] = np.inf
    with pytest.raises(InputError, match="candidate 2"):
        classic_nth_finger(fixed, cand)
