"""The incremental epsilon hulls (planner.closure._incremental_hull) against qhull's exact hull,
on seeded grasps of real objects, degenerate sets and the fallbacks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from planner.closure import _incremental_hull as incremental
from planner.closure.quality import epsilon_fixed_hull, grasp_epsilons
from planner.closure.wrenches import primitive_wrenches
from planner.geometry.mesh import mesh_from_arrays
from planner.geometry.objects import icosphere642, torus1225


def _exact(points: np.ndarray) -> float:
    """Smallest facet offset of qhull's exact (merged, not joggled) hull."""
    return float((-ConvexHull(points).equations[:, -1]).min())


def _grasps(obj, m: int, mu: float, seed: int, n: int = 40):  # type: ignore[no-untyped-def]
    info = mesh_from_arrays(np.asarray(obj.vertices), np.asarray(obj.faces))
    v = np.asarray(info.mesh.vertices)
    nrm = np.asarray(info.mesh.vertex_normals)
    rng = np.random.default_rng(seed)
    fi = rng.choice(len(v), 3, replace=False)
    ci = rng.choice(len(v), n, replace=False)
    c, rho = info.center_of_mass, info.torque_scale
    fixed = primitive_wrenches(v[fi], nrm[fi], mu, m, c, rho).reshape(-1, 6)
    cand = primitive_wrenches(v[ci], nrm[ci], mu, m, c, rho)
    return fixed, cand


@pytest.mark.parametrize(
    ("obj", "m", "mu", "seed"),
    [
        (torus1225, 8, 0.5, 0),
        (torus1225, 4, 0.3, 1),
        (icosphere642, 6, 1.0, 2),
        (icosphere642, 12, 0.5, 3),
        (torus1225, 8, 0.2, 4),
    ],
)
def test_inserted_hulls_equal_qhulls_exact_hull(obj, m, mu, seed) -> None:  # type: ignore[no-untyped-def]
    fixed, cand = _grasps(obj(), m, mu, seed)
    hull = epsilon_fixed_hull(fixed)
    assert hull.status == incremental.OK
    status, values, normals, facets = incremental.insert_candidates(hull, fixed, cand, 5)
    assert (status == incremental.OK).all()
    scale = max(np.abs(fixed).max(), np.abs(cand).max())
    for u in range(len(cand)):
        pts = np.vstack([fixed, cand[u]])
        exact = _exact(pts)
        assert values[u] == pytest.approx(exact, abs=1e-12 * scale)
        # the nearest facets: unit normals through their 6 vertices, supporting every point
        for q in range(5):
            n, f = normals[u, q], facets[u, q]
            assert np.linalg.norm(n) == pytest.approx(1.0)
            b = float(pts[f[0]] @ n)
            assert np.allclose(pts[f] @ n, b, atol=1e-12 * scale)
            assert (pts @ n <= b + 1e-12 * scale).all()
        assert float(pts[facets[u, 0, 0]] @ normals[u, 0]) == pytest.approx(values[u])
    # (force-closure grasps, value > 0, and others, value <= 0, alike)


def test_grasp_epsilons_agree_with_the_qhull_path_and_keep_its_shapes() -> None:
    fixed, cand = _grasps(torus1225(), 8, 0.5, 5, n=12)
    values, normals, facets = grasp_epsilons(fixed, cand, nearest=3)
    assert values.shape == (12,) and normals.shape == (12, 3, 6) and facets.shape == (12, 3, 6)
    qhull = [_exact(np.vstack([fixed, c])) for c in cand]
    np.testing.assert_allclose(values, qhull, rtol=1e-9, atol=1e-12)
    # threads split the candidates; same answer
    two, _, _ = grasp_epsilons(fixed, cand, threads=2, nearest=3)
    np.testing.assert_array_equal(two, values)
    empty = grasp_epsilons(fixed, cand[:0], nearest=3)
    assert [a.shape for a in empty] == [(0,), (0, 3, 6), (0, 3, 6)]


def test_order_of_the_candidates_wrenches_does_not_matter() -> None:
    fixed, cand = _grasps(icosphere642(), 8, 0.5, 6, n=10)
    hull = epsilon_fixed_hull(fixed)
    _, a, _, _ = incremental.insert_candidates(hull, fixed, cand, 1)
    rng = np.random.default_rng(0)
    shuffled = np.stack([c[rng.permutation(len(c))] for c in cand])
    _, b, _, _ = incremental.insert_candidates(hull, fixed, shuffled, 1)
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


def test_candidates_inside_or_on_the_fixed_hull_leave_it_as_it_is() -> None:
    fixed, _ = _grasps(torus1225(), 8, 0.5, 7)
    hull = epsilon_fixed_hull(fixed)
    inside = (0.5 * (fixed[:8] + fixed[8:16]))[None]  # midpoints: inside or on the hull
    on = fixed[8:16][None]  # the fixed wrenches themselves: every point on the hull
    status, values, _, _ = incremental.insert_candidates(hull, fixed, np.vstack([inside, on]), 1)
    assert (status == incremental.OK).all()
    np.testing.assert_allclose(values, _exact(fixed), rtol=1e-12)


def test_fixed_wrenches_spanning_less_than_6d_fall_back_on_qhull() -> None:
    fixed, cand = _grasps(torus1225(), 8, 0.5, 8, n=6)
    flat = fixed.copy()
    flat[:, 5] = 0.0  # a 5D set: no fixed hull
    hull = epsilon_fixed_hull(flat)
    assert hull.status == incremental.RANK_DEFICIENT
    values, _, _ = grasp_epsilons(flat, cand)
    qhull = [_exact(np.vstack([flat, c])) for c in cand]
    np.testing.assert_allclose(values, qhull, rtol=1e-8, atol=1e-10)
    assert epsilon_fixed_hull(fixed[:5]).status == incremental.RANK_DEFICIENT  # too few points
