"""The hard Coulomb brackets' rejections by separating directions (planner.closure.bracket:
the circumscribed cone's facets refitted from the inscribed cone's cells, checked in closed
form against each candidate's own Coulomb cone) against independent references: clarabel's
margin program for the verdicts on the four Table I objects, every separating direction's
bound recomputed in numpy from the raw contact columns, the refitted facets against the
circumscribed cone's hull, and the compiled kernels against their numpy twins."""

from __future__ import annotations

import numpy as np
import pytest

from planner.closure import _conic_kernels, bracket
from planner.closure.bracket import (
    CIRCUMSCRIBED_REJECT,
    REFIT_SLACK,
    circumscribed_friction,
    coulomb_test,
    separating_bounds,
)
from planner.closure.cone import FixedCone, fixed_cone
from planner.closure.coulomb import contact_basis, coulomb_margins
from planner.closure.exact import exact_test, polygon_vertices, section_basis_wrenches, warm_up
from planner.closure.nth_finger import _exact_certifier
from planner.closure.wrenches import primitive_wrenches
from planner.config import DEFAULT_TOLERANCES
from planner.geometry.objects import benchmark_objects

MU = 0.5
M = 8
TOL = DEFAULT_TOLERANCES
LEVEL = TOL.conic
BAND = 1e-6
OBJECTS = benchmark_objects()


@pytest.fixture(scope="module", autouse=True)
def _warm() -> None:
    warm_up()


def _frame(mesh):  # type: ignore[no-untyped-def]
    v = np.asarray(mesh.vertices)
    n = np.asarray(mesh.vertex_normals)
    c = np.asarray(mesh.center_mass)
    return v, n, c, float(np.max(np.linalg.norm(v - c, axis=1)))


def _pick(v, n, c, rho, rng):  # type: ignore[no-untyped-def]
    """3 vertices of rank 6, not force closure even with the circumscribed cones (the bench's
    protocol, bench/friction.py)."""
    while True:
        idx = rng.choice(len(v), 3, replace=False)
        w = primitive_wrenches(v[idx], n[idx], MU, 6, c, rho).reshape(-1, 6)
        sv = np.linalg.svd(w, compute_uv=False)
        out = primitive_wrenches(v[idx], n[idx], circumscribed_friction(MU, M), M, c, rho)
        if sv[-1] > 1e-9 * sv[0] and not fixed_cone(out.reshape(-1, 6)).full_space:
            return idx


def _numpy_bound(basis, y):  # type: ignore[no-untyped-def]
    """max_i (u_n + mu |u_t|) / sum_i |u_t| with u = B_i y, from the columns (n, 3, 6)."""
    u = basis @ y
    tang = np.hypot(u[:, 1], u[:, 2])
    top = float((u[:, 0] + MU * tang).max())
    return top / float(tang.sum()) if tang.sum() > 0 else (-np.inf if top < 0 else np.inf)


def _refit(v, n, c, rho, idx):  # type: ignore[no-untyped-def]
    flat_in = primitive_wrenches(v[idx], n[idx], MU, M, c, rho).reshape(-1, 6)
    flat_out = primitive_wrenches(v[idx], n[idx], circumscribed_friction(MU, M), M, c, rho)
    flat_out = flat_out.reshape(-1, 6)
    cone_in = fixed_cone(flat_in)
    return (
        flat_in,
        flat_out,
        cone_in,
        _conic_kernels.refit_facets(flat_out, cone_in.cells, REFIT_SLACK, TOL.facet_dedupe),
    )


@pytest.mark.parametrize("name", list(OBJECTS))
def test_the_verdicts_are_the_program_s_and_the_path_is_taken(name: str) -> None:
    """coulomb_test with the separating directions: clarabel's verdict off the boundary band,
    every certificate checked, and the directions reject candidates on every object (a
    test that fails if the path is never taken)."""
    v, n, c, rho = _frame(OBJECTS[name])
    rng = np.random.default_rng(5)
    separated = 0
    for _ in range(2):
        idx = _pick(v, n, c, rho, rng)
        out = coulomb_test(v[idx], n[idx], v, n, MU, M, 0.0, c, rho, TOL)
        t, _ = coulomb_margins(
            contact_basis(v[idx], n[idx], c, rho, False), contact_basis(v, n, c, rho, False),
            MU, 0.0,
        )  # fmt: skip
        off = np.abs(t) > BAND
        assert np.array_equal(out.feasible[off], t[off] > LEVEL)
        assert out.uncertified == 0
        rejected = out.decided_by == CIRCUMSCRIBED_REJECT
        assert not (rejected & (t > LEVEL)).any()
        assert out.n_separated <= rejected.sum()
        separated += out.n_separated
    assert separated > 0


@pytest.mark.parametrize("name", ["box602", "torus1225", "cylinder546"])
def test_each_separating_direction_rechecked_in_numpy(name: str) -> None:
    """The compiled separation on every vertex: the numpy bounds' decisions, and for each
    candidate it rejects, the bound of the direction it names recomputed from the raw
    columns (at most tol.conic) and clarabel's t* on the same side."""
    v, n, c, rho = _frame(OBJECTS[name])
    rng = np.random.default_rng(9)
    idx = _pick(v, n, c, rho, rng)
    _, _, _, directions = _refit(v, n, c, rho, idx)
    fixed = contact_basis(v[idx], n[idx], c, rho, False)
    cands = contact_basis(v, n, c, rho, False)
    bound, best = _conic_kernels.separation(fixed, cands, directions, MU, LEVEL)
    reference, _ = separating_bounds(fixed, cands, directions, MU)
    assert np.array_equal(bound <= LEVEL, reference <= LEVEL)
    assert np.all(bound >= reference - 1e-12)  # the kernel's bound is one of the directions'
    hit = np.flatnonzero(bound <= LEVEL)
    assert len(hit) > 0
    t, _ = coulomb_margins(fixed, cands[hit], MU, 0.0)
    assert np.all(t <= LEVEL + BAND)
    for i in hit:
        assert _numpy_bound(np.concatenate([fixed, cands[i : i + 1]]), directions[best[i]]) <= LEVEL


@pytest.mark.parametrize("name", list(OBJECTS))
def test_refitted_facets_are_facets_of_the_circumscribed_hull(name: str) -> None:
    """Every refitted normal is a unit outward facet normal of the circumscribed cone's hull
    (planner.closure.cone.fixed_cone, an independent construction), with every generator on
    its side; no repeats."""
    v, n, c, rho = _frame(OBJECTS[name])
    rng = np.random.default_rng(2)
    for _ in range(3):
        idx = _pick(v, n, c, rho, rng)
        _, flat_out, _, refit = _refit(v, n, c, rho, idx)
        hull = fixed_cone(flat_out).facets
        assert len(refit) > 0
        assert np.allclose(np.linalg.norm(refit, axis=1), 1.0)
        assert np.all(flat_out @ refit.T <= 1e-9)
        assert np.all(np.max(refit @ hull.T, axis=1) > 1.0 - 1e-7)
        gram = refit @ refit.T
        assert np.all(2.0 - 2.0 * gram[np.triu_indices(len(refit), 1)] > TOL.facet_dedupe**2)


def test_refit_drops_rank_deficient_and_non_supporting_cells() -> None:
    """Random generators in general position: the kept normals are exactly the distinct
    supporting hyperplanes among all 5-subsets (brute force by SVD); a cell with a repeated
    row is dropped."""
    from itertools import combinations

    rng = np.random.default_rng(0)
    w = rng.normal(size=(9, 6)) + np.array([3.0, 0, 0, 0, 0, 0])  # a pointed cone
    cells = np.array(list(combinations(range(9), 5)), dtype=np.intp)
    refit = _conic_kernels.refit_facets(w, cells, REFIT_SLACK, TOL.facet_dedupe)
    expected = []
    for cell in cells:
        y = np.linalg.svd(w[cell])[2][-1]
        side = w @ y
        if side.max() <= 1e-9:
            expected.append(y)
        elif side.min() >= -1e-9:
            expected.append(-y)
    assert len(refit) == len(expected) > 0
    assert np.all(np.max(refit @ np.array(expected).T, axis=1) > 1.0 - 1e-9)
    repeated = np.array([[0, 0, 1, 2, 3]], dtype=np.intp)
    assert len(_conic_kernels.refit_facets(w, repeated, REFIT_SLACK, TOL.facet_dedupe)) == 0


@pytest.mark.parametrize("with_certifier", [True, False])
def test_compiled_interior_forces_are_the_numpy_ones(
    box, monkeypatch, with_certifier: bool
) -> None:  # type: ignore[no-untyped-def]
    """bracket._interior_certificates with the compiled assembly and with numpy's: the same
    local forces, from certificate bases and from least squares."""
    v, n, c, rho = box
    idx = _pick(v, n, c, rho, np.random.default_rng(4))
    flat, _, cone, _ = _refit(v, n, c, rho, idx)
    res = exact_test(cone, v, n, MU, M, c, rho, TOL)
    acc = np.flatnonzero(res.feasible)
    assert len(acc) > 0
    basis = section_basis_wrenches(v[acc], n[acc], c, rho)
    certifier = None
    if with_certifier:
        certifier, _ = _exact_certifier(flat, cone, [], None, np.random.default_rng(0), TOL)
    args = (flat, basis, res.witness[acc], res.margin[acc], 3, M, MU, 3, certifier)
    compiled = bracket._interior_certificates(*args)
    monkeypatch.setattr(_conic_kernels, "ready", lambda: False)
    plain = bracket._interior_certificates(*args)
    assert np.allclose(compiled, plain, rtol=1e-12, atol=1e-15)
    assert np.any(compiled[:, :, 0] > 0)


def test_without_cells_the_circumscribed_facets_are_the_hull_s(torus) -> None:  # type: ignore[no-untyped-def]
    """An inscribed cone without cells (qhull's, under another lineality space) has nothing
    to refit: the circumscribed facets are then the hull's."""
    from dataclasses import replace

    v, n, c, rho = torus
    idx = _pick(v, n, c, rho, np.random.default_rng(3))
    _, flat_out, cone_in, _ = _refit(v, n, c, rho, idx)
    bare = replace(cone_in, cells=np.zeros((0, 5), dtype=np.intp))
    facets = bracket._circumscribed_facets(bare, v[idx], n[idx], MU, M, c, rho, TOL)
    assert np.array_equal(facets, fixed_cone(flat_out).facets)


@pytest.mark.parametrize("name", list(OBJECTS))
def test_one_circumscribed_scan_is_the_directions_then_the_polygon_test(name: str) -> None:
    """The compiled circumscribed scan (the facets as separating directions, then the
    circumscribed polygon test on the values they leave) against its two independent parts:
    SEPARATED exactly where the separation's bound is at most tol.conic, POLYGON_REJECT
    exactly where the exact test (planner.closure.exact, its own frames and clipping order)
    rejects the others with the circumscribed cones, and clarabel's t* at most tol.conic on
    every rejection; the polygon path is taken on every object over the sets."""
    v, n, c, rho = _frame(OBJECTS[name])
    rng = np.random.default_rng(11)
    verts = polygon_vertices(circumscribed_friction(MU, M), M)
    by_polygon = 0
    for _ in range(3):
        idx = _pick(v, n, c, rho, rng)
        _, _, cone_in, facets = _refit(v, n, c, rho, idx)
        fixed = contact_basis(v[idx], n[idx], c, rho, False)
        cands = contact_basis(v, n, c, rho, False)
        todo = np.flatnonzero(~exact_test(cone_in, v, n, MU, M, c, rho, TOL).feasible)
        status = _conic_kernels.circumscribed(
            fixed, cands, todo, facets, MU, LEVEL, verts, TOL.strict
        )
        bound, _ = separating_bounds(fixed, cands[todo], facets, MU)
        assert np.array_equal(status == _conic_kernels.SEPARATED, bound <= LEVEL)
        rest = todo[bound > LEVEL]
        poly = exact_test(
            FixedCone(facets, False), v[rest], n[rest], circumscribed_friction(MU, M), M, c, rho,
            TOL,
        )  # fmt: skip
        assert np.array_equal(
            status[bound > LEVEL] == _conic_kernels.POLYGON_REJECT, ~poly.feasible
        )
        hit = todo[status != _conic_kernels.OPEN]
        t, _ = coulomb_margins(fixed, cands[hit], MU, 0.0)
        assert np.all(t <= LEVEL + BAND)
        by_polygon += int(np.count_nonzero(status == _conic_kernels.POLYGON_REJECT))
    assert by_polygon > 0
