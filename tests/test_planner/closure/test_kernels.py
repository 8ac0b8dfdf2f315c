"""The compiled kernels and the cheaper fixed work, cross-checked against the numpy paths.

* ``planner.closure._kernels.exact_scan`` (the exact test per candidate) against
  ``planner.closure.exact._exact_test_numpy`` and the classic hull test, on seeded contacts of every
  benchmark object, on box faces (exact boundary cases), on the screened path (>= 2,000
  candidates) and on random facet sets;
* the fixed cone from its 5D section against the 6D hull through the origin;
* certificates by ray shooting (``planner.closure.bases.pulling_certificates``), including
half-space
  cones, against ``verify_certificate``;
* the cache of fixed cones.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import planner.closure._kernels as kernels
import planner.closure.exact as exact
from planner import nth_finger
from planner.closure.bases import cover_apexes, pulling_certificates, pulling_cover
from planner.closure.classic import classic_nth_finger
from planner.closure.cone import (
    FixedCone,
    _origin_hull_cone,
    _section_cone,
    cached_fixed_cone,
    clear_cache,
    cone_derived,
    cone_key,
    fixed_cone,
)
from planner.closure.wrenches import primitive_wrenches
from planner.config import DEFAULT_TOLERANCES
from planner.geometry.objects import benchmark_objects, torus1225

MU = 0.5
TOL = DEFAULT_TOLERANCES


def _pick(v, n, c, rho, rng, k=3, m=6, mu=MU):  # type: ignore[no-untyped-def]
    """k random vertex contacts, rank 6, not force closure."""
    while True:
        idx = rng.choice(len(v), k, replace=False)
        w = primitive_wrenches(v[idx], n[idx], mu, m, c, rho).reshape(-1, 6)
        sv = np.linalg.svd(w, compute_uv=False)
        if sv[-1] > 1e-6 * sv[0] and not fixed_cone(w).full_space:
            return idx, w


def _both(cone, pts, nrm, m, c, rho, mu=MU):  # type: ignore[no-untyped-def]
    compiled = exact.exact_test(cone, pts, nrm, mu, m, c, rho, kernel="compiled")
    numpy = exact.exact_test(cone, pts, nrm, mu, m, c, rho, kernel="numpy")
    return compiled, numpy


def _assert_same(compiled, numpy, cone, pts, nrm, m, c, rho, mu=MU) -> None:  # type: ignore[no-untyped-def]
    """Same verdicts and decision paths, margins to rounding, and witnesses that achieve the
    margin inside the friction polygon (two samples may tie to rounding, so the witnesses
    themselves may differ)."""
    np.testing.assert_array_equal(compiled.feasible, numpy.feasible)
    np.testing.assert_array_equal(compiled.decided_by, numpy.decided_by)
    np.testing.assert_allclose(compiled.margin, numpy.margin, rtol=0, atol=1e-12)
    ok = np.flatnonzero(compiled.feasible)
    basis = exact.section_basis_wrenches(pts[ok], nrm[ok], c, rho)
    w = compiled.witness[ok]
    g = basis[:, 0] + w[:, 0:1] * basis[:, 1] + w[:, 1:2] * basis[:, 2]
    np.testing.assert_allclose(cone.depth(-g), compiled.margin[ok], rtol=0, atol=1e-12)
    # inside Q: the gauge of the regular m-gon of circumradius mu is at most 1
    theta = 2 * np.pi * (np.arange(m) + 0.5) / m
    sides = np.stack([np.cos(theta), np.sin(theta)], axis=1) / (mu * np.cos(np.pi / m))
    assert (w @ sides.T).max(initial=0.0) <= 1 + 1e-9
    same = np.all(np.abs(compiled.witness - numpy.witness) <= 1e-9, axis=1)
    assert same.mean() >= 0.99


@pytest.mark.parametrize("m", [4, 6, 8])
@pytest.mark.parametrize("obj", ["sphere", "torus", "box"])
def test_compiled_exact_matches_numpy_on_vertex_candidates(obj, m, request) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = request.getfixturevalue(obj)
    rng = np.random.default_rng(100 + m)
    for _ in range(3):
        _, w = _pick(v, n, c, rho, rng, m=m)
        cone = fixed_cone(w)
        compiled, numpy = _both(cone, v, n, m, c, rho)
        _assert_same(compiled, numpy, cone, v, n, m, c, rho)
        # every decision path occurs somewhere across the runs; at least two here
        assert len(set(compiled.decided_by.tolist())) >= 2


def test_compiled_exact_on_box_faces_matches_numpy_and_classic(box) -> None:  # type: ignore[no-untyped-def]
    """Symmetric contacts on the top face of box602: bottom vertices right under the edges of
    their triangle are exact boundary cases (h_f exactly 0 in exact arithmetic)."""
    v, n, c, rho = box
    h = 0.05
    targets = np.array([[-0.03, -0.03, h], [0.03, -0.03, h], [0.0, 0.03, h]])
    idx = np.array([int(np.argmin(np.linalg.norm(v - t, axis=1))) for t in targets])
    for m in (4, 6, 8):
        w = primitive_wrenches(v[idx], n[idx], MU, m, c, rho).reshape(-1, 6)
        cone = fixed_cone(w)
        compiled, numpy = _both(cone, v, n, m, c, rho)
        _assert_same(compiled, numpy, cone, v, n, m, c, rho)
        classic = classic_nth_finger(w, primitive_wrenches(v, n, MU, m, c, rho)).feasible
        np.testing.assert_array_equal(compiled.feasible, classic)
        assert 0 < compiled.feasible.sum() < len(v)


def test_compiled_exact_on_many_surface_candidates_uses_the_screen(torus, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """From 2,000 candidates the kernel tries the screened facets first; verdicts and
    decisions equal the numpy path's (screened or not), and classic's on a subsample."""
    v, n, c, rho = torus
    mesh = torus1225()
    pts, face = trimesh.sample.sample_surface(mesh, 5000, seed=4)
    nrm = np.asarray(mesh.face_normals)[face]
    _, w = _pick(v, n, c, rho, np.random.default_rng(6), m=8)
    cone = fixed_cone(w)
    orders: list[np.ndarray] = []
    original = exact._screen_order

    def spy(*args):  # type: ignore[no-untyped-def]
        out = original(*args)
        orders.append(out)
        return out

    monkeypatch.setattr(exact, "_screen_order", spy)
    compiled, numpy = _both(cone, pts, nrm, 8, c, rho)
    assert orders and sorted(orders[0].tolist()) == list(range(len(cone.facets)))
    assert not np.array_equal(orders[0], np.arange(len(cone.facets)))  # screened facets first
    _assert_same(compiled, numpy, cone, pts, nrm, 8, c, rho)
    sub = np.arange(0, 5000, 50)
    classic = classic_nth_finger(w, primitive_wrenches(pts[sub], nrm[sub], MU, 8, c, rho))
    np.testing.assert_array_equal(classic.feasible, compiled.feasible[sub])


@pytest.mark.parametrize("seed", range(4))
def test_compiled_exact_matches_numpy_on_random_facets(seed) -> None:
    """Arbitrary facet sets (not from a cone), normals along the axes (the frame's y-axis
    branch) and friction from small to large: the kernel follows the numpy rules exactly."""
    rng = np.random.default_rng(seed)
    n_pts = 400
    pts = rng.normal(size=(n_pts, 3)) * 0.05
    nrm = rng.normal(size=(n_pts, 3))
    nrm[:40] = np.eye(3)[rng.integers(0, 3, 40)] * rng.choice([-1.0, 1.0], (40, 1))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    facets = rng.normal(size=(int(rng.integers(1, 40)), 6))
    facets[:, :3] += 2.0 * rng.normal(size=3)  # mostly rejecting, some mixed
    facets /= np.linalg.norm(facets, axis=1, keepdims=True)
    cone = FixedCone(facets=facets, full_space=False)
    c = np.zeros(3)
    for mu, m in ((0.2, 3), (0.5, 6), (1.5, 8), (0.8, 13)):
        compiled, numpy = _both(cone, pts, nrm, m, c, 0.07, mu=mu)
        _assert_same(compiled, numpy, cone, pts, nrm, m, c, 0.07, mu=mu)


def _clip_by_full_rescans(h: np.ndarray, verts: np.ndarray, level: float) -> np.ndarray:
    """The clip as it was specified: the rows not satisfied at every vertex of Q, sorted stably
    by their minimum there; each round every unused row evaluated on the current polygon and
    the first of the least picked (Sutherland-Hodgman), until every row holds."""
    low_q = np.array(
        [min(h[0, f] + x * h[1, f] + y * h[2, f] for x, y in verts) for f in range(h.shape[1])]
    )
    rows = [int(f) for f in np.argsort(low_q, kind="stable") if low_q[f] < level]
    poly = [tuple(p) for p in verts]
    used: set[int] = set()
    for _ in range(len(rows)):
        pick, pick_val = -1, np.inf
        for f in rows:
            if f in used:
                continue
            low = min(h[0, f] + x * h[1, f] + y * h[2, f] for x, y in poly)
            if low < pick_val:
                pick, pick_val = f, low
        if pick < 0 or pick_val >= level:
            break
        used.add(pick)
        out = []
        for j, (x0, y0) in enumerate(poly):
            x1, y1 = poly[(j + 1) % len(poly)]
            s0 = h[0, pick] + x0 * h[1, pick] + y0 * h[2, pick] - level
            s1 = h[0, pick] + x1 * h[1, pick] + y1 * h[2, pick] - level
            if s0 >= 0.0:
                out.append((x0, y0))
            if (s0 >= 0.0) != (s1 >= 0.0):
                t = s0 / (s0 - s1)
                out.append((x0 + t * (x1 - x0), y0 + t * (y1 - y0)))
        poly = out
        if not poly:
            break
    return np.array(poly, dtype=float).reshape(-1, 2)


@pytest.mark.parametrize("seed", range(3))
def test_compiled_clip_equals_the_sorted_full_rescan(seed) -> None:
    """The compiled clip skips the sort, the first round's evaluations and the rows that hold
    with room to spare: the polygon must be the one of the full rescans, bit for bit, also with
    exact ties (repeated rows, integer-valued rows, rows that tie at Q's vertices)."""
    kernels._kernel("_exact_scan")  # wraps the helpers
    rng = np.random.default_rng(seed)
    for trial in range(600):
        # m = 4: the square's vertices are exact binary fractions, so grid-valued rows tie
        verts = exact.polygon_vertices(0.5, 4 if trial % 2 else 6)
        verts[np.abs(verts) < 1e-12] = 0.0
        n_fac = int(rng.integers(1, 40))
        h = rng.normal(size=(3, n_fac))
        h[0] += 0.3
        if trial % 3 == 1:
            h = np.round(h * 2) / 4  # exact ties between rows, at Q's vertices and after cuts
        if trial % 3 == 2:
            h = np.concatenate([h, h[:, : n_fac // 2]], axis=1)  # repeated rows
        h = np.ascontiguousarray(h)
        n = h.shape[1]
        vmin = np.empty(n)
        kernels._vertex_min(h, verts, vmin)
        poly, nxt = np.empty((6 + n + 2, 2)), np.empty((6 + n + 2, 2))
        rows, row_min = np.empty(n, dtype=np.int64), np.empty(n)
        count = kernels._clip_poly(h, verts, 1e-9, poly, nxt, rows, row_min, vmin)
        want = _clip_by_full_rescans(h, verts, 1e-9)
        np.testing.assert_array_equal(poly[:count], want)


def test_compiled_exact_takes_read_only_and_strided_input(torus) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = torus
    _, w = _pick(v, n, c, rho, np.random.default_rng(2))
    cone = fixed_cone(w)
    plain = exact.exact_test(cone, v, n, MU, 6, c, rho, kernel="compiled")
    ro_v, ro_n = v.copy(), n.copy()
    ro_v.setflags(write=False)
    ro_n.setflags(write=False)
    wide = np.hstack([v, n])  # strided column views
    for pts, nrm in ((ro_v, ro_n), (wide[:, :3], wide[:, 3:])):
        out = exact.exact_test(cone, pts, nrm, MU, 6, c, rho, kernel="compiled")
        np.testing.assert_array_equal(out.feasible, plain.feasible)
        np.testing.assert_array_equal(out.margin, plain.margin)


def test_compiled_kernel_refuses_rng(torus) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = torus
    _, w = _pick(v, n, c, rho, np.random.default_rng(2))
    with pytest.raises(ValueError, match="rng"):
        exact.exact_test(
            fixed_cone(w), v, n, MU, 6, c, rho, rng=np.random.default_rng(0), kernel="compiled"
        )


def test_jit_falls_back_to_no_cache(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Where numba finds no writable cache directory, the kernels compile without a cache."""
    import numba

    seen: list[bool] = []
    real = numba.njit

    def njit(*args, **kw):  # type: ignore[no-untyped-def]
        if args:  # numba's own lazily imported modules decorate with @njit (run alone)
            return real(*args, **kw)
        seen.append(kw["cache"])
        if kw["cache"]:
            raise RuntimeError("cannot cache function 'f': no locator available for file 'x'")
        return real(**kw)

    monkeypatch.setattr(numba, "njit", njit)

    def add_one(x):  # type: ignore[no-untyped-def]
        return x + 1.0

    assert kernels._jit(add_one)(1.0) == 2.0
    assert seen == [True, False]


def test_warm_up_is_idempotent() -> None:
    exact.warm_up()
    exact.warm_up()
    assert kernels._WARM[0]


# ----------------------------------------------------------------------------------------------
# the fixed cone


def test_section_cone_equals_the_origin_hull() -> None:
    """Facet sets from the 5D section and from the 6D hull through the origin agree (up to
    facets closer than 1e-6, which qhull may or may not merge), over seeded contact sets with
    3 and 4 contacts and 4, 6 and 8 edges; the section is used on most pointed cones."""
    rng = np.random.default_rng(17)
    used = 0
    objects = benchmark_objects()
    for mesh in (objects["torus1225"], objects["box602"], objects["cylinder546"]):
        v, n = np.asarray(mesh.vertices), np.asarray(mesh.vertex_normals)
        c = np.asarray(mesh.center_mass)
        rho = float(np.max(np.linalg.norm(v - c, axis=1)))
        for trial in range(24):
            k, m = (3, 4)[trial % 2], (4, 6, 8)[trial % 3]
            idx = rng.choice(len(v), k, replace=False)
            w = primitive_wrenches(v[idx], n[idx], MU, m, c, rho).reshape(-1, 6)
            sv = np.linalg.svd(w, compute_uv=False)
            if sv[-1] <= 1e-9 * sv[0]:
                continue
            ref = _origin_hull_cone(w, TOL)
            sec = _section_cone(w, TOL)
            if sec is None:
                continue
            used += 1
            assert not ref.full_space
            close = np.abs(ref.facets @ sec.facets.T - 1.0) < 1e-9
            assert close.any(axis=1).all() and close.any(axis=0).all()
            assert (w @ sec.facets.T).max() <= 1e-9
            assert sec.cells.shape[1] == 5 and len(sec.cells) >= len(sec.facets)
    assert used >= 30


def test_cones_without_the_6d_hull_equal_it() -> None:
    """fixed_cone (section hull, half-space recognition, else the 6D hull) against the 6D hull
    through the origin on seeded contact sets of every benchmark object: the same facets, and
    the same verdict on "already force closure"; half-spaces occur and are recognised."""
    rng = np.random.default_rng(5)
    half = 0
    for mesh in benchmark_objects().values():
        v, n = np.asarray(mesh.vertices), np.asarray(mesh.vertex_normals)
        c = np.asarray(mesh.center_mass)
        rho = float(np.max(np.linalg.norm(v - c, axis=1)))
        for trial in range(60):
            k, m = (4, 3, 3)[trial % 3], (6, 8, 4)[trial % 3]
            idx = rng.choice(len(v), k, replace=False)
            w = primitive_wrenches(v[idx], n[idx], MU, m, c, rho).reshape(-1, 6)
            sv = np.linalg.svd(w, compute_uv=False)
            if sv[-1] <= 1e-9 * sv[0]:
                continue
            ref = _origin_hull_cone(w, TOL)
            got = fixed_cone(w, TOL)
            assert got.full_space == ref.full_space
            if ref.full_space:
                continue
            close = np.abs(ref.facets @ got.facets.T - 1.0) < 1e-9
            assert close.any(axis=1).all() and close.any(axis=0).all()
            if len(ref.facets) == 1 and _section_cone(w, TOL) is not None:
                half += 1
                assert len(got.cells) > 0
    assert half >= 2


def test_cached_fixed_cone_keys_by_the_wrenches(torus) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = torus
    clear_cache()
    _, w = _pick(v, n, c, rho, np.random.default_rng(9))
    first = cached_fixed_cone(w)
    assert cached_fixed_cone(w.copy()) is first
    moved = w.copy()
    moved[0, 0] += 1e-12
    assert cached_fixed_cone(moved) is not first
    key = cone_key(w)
    calls: list[int] = []
    assert cone_derived(key, "x", lambda: calls.append(1) or 5) == 5
    assert cone_derived(key, "x", lambda: calls.append(1) or 6) == 5
    assert calls == [1]
    clear_cache()
    assert cached_fixed_cone(w) is not first
    np.testing.assert_array_equal(cached_fixed_cone(w).facets, first.facets)


# ----------------------------------------------------------------------------------------------
# certificates by ray shooting


def _targets(cone, w, rng, count=400):  # type: ignore[no-untyped-def]
    """Wrenches g with -g strictly inside C: positive combinations of the generators."""
    g = -(rng.random((count, len(w))) ** 4) @ w
    return g[cone.depth(-g) > 1e-6]


@pytest.mark.parametrize("obj", ["torus", "box"])
def test_pulling_certificates_are_valid(obj, request) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = request.getfixturevalue(obj)
    rng = np.random.default_rng(31)
    for _ in range(3):
        _, w = _pick(v, n, c, rho, rng)
        cone = fixed_cone(w)
        covers = [
            pulling_cover(w, cone.facets, cone.cells, a) for a in cover_apexes(w, cone.facets)
        ]
        g = _targets(cone, w, rng)
        index, coef, margin, found = pulling_certificates(
            covers, cone.facets, g, float(np.linalg.norm(w, axis=1).max())
        )
        assert found.mean() >= 0.99
        for i in np.flatnonzero(found):
            basis = w[index[i]].T
            np.testing.assert_allclose(basis @ coef[i], g[i], atol=1e-9)
            assert (coef[i] < 0).all() and margin[i] > 1e-9


def test_half_space_cones_have_cells_and_certified_candidates(box, ray_shooting_only) -> None:  # type: ignore[no-untyped-def]
    """Contacts on faces of box602 whose cone is a half-space (one facet, a 5-dimensional
    lineality space): boundary cells come from the generators in its hyperplane, and every
    feasible candidate gets a certificate from the ray shooting alone (no fallback)."""
    v, n, c, rho = box
    idx = np.array([382, 307, 510])
    w = primitive_wrenches(v[idx], n[idx], MU, 6, c, rho).reshape(-1, 6)
    cone = fixed_cone(w)
    assert len(cone.facets) == 1 and len(cone.cells) > 0
    res = ray_shooting_only(box, idx, MU)
    assert res.feasible.sum() > 100


@pytest.mark.parametrize("obj", ["torus", "box"])
def test_compiled_min_friction_matches_numpy(obj, request) -> None:  # type: ignore[no-untyped-def]
    """The least friction per candidate: compiled and numpy agree (nan where infeasible, 0
    where the normal force alone closes), on vertex candidates at m = 4, 6, 8."""
    v, n, c, rho = request.getfixturevalue(obj)
    rng = np.random.default_rng(41)
    for m in (4, 6, 8):
        _, w = _pick(v, n, c, rho, rng, m=m)
        cone = fixed_cone(w)
        compiled = exact.min_friction(cone, v, n, MU, m, c, rho, kernel="compiled")
        numpy = exact.min_friction(cone, v, n, MU, m, c, rho, kernel="numpy")
        np.testing.assert_array_equal(np.isnan(compiled), np.isnan(numpy))
        ok = ~np.isnan(numpy)
        np.testing.assert_allclose(compiled[ok], numpy[ok], rtol=0, atol=1e-12)
        feasible = exact.exact_test(cone, v, n, MU, m, c, rho).feasible
        assert ok[feasible].all() and ok.sum() >= feasible.sum()


def test_compiled_transplanted_bounds_match_numpy_and_bound_epsilon() -> None:
    """The transplanted facets' bounds: compiled and numpy agree where the facet's system is well
    conditioned (nearly coplanar points make the direction depend on the tiny ridge and the
    pivoting; any direction is a valid bound), and every bound of both is at least the
    candidate's epsilon (a hull per candidate)."""
    from planner.closure.quality import grasp_epsilons
    from planner.pipeline.ranking import _transplanted_bounds

    mesh = torus1225()
    v, n = np.asarray(mesh.vertices), np.asarray(mesh.vertex_normals)
    c = np.asarray(mesh.center_mass)
    rho = float(np.max(np.linalg.norm(v - c, axis=1)))
    idx = np.array([400, 10, 800])
    fixed = primitive_wrenches(v[idx], n[idx], MU, 8, c, rho).reshape(-1, 6)
    res = nth_finger(v[idx], n[idx], v, n, friction=MU, cone_edges=8, center=c, torque_scale=rho)
    feas = np.flatnonzero(res.feasible)[:60]
    assert len(feas) >= 30
    cand = primitive_wrenches(v[feas], n[feas], MU, 8, c, rho)
    _, _, facets = grasp_epsilons(fixed, cand[:4], nearest=8)
    rows = np.arange(4, len(feas))
    compiled = _transplanted_bounds(fixed, cand, rows, facets, len(fixed))
    numpy = _transplanted_bounds(fixed, cand, rows, facets, len(fixed), compiled=False)
    assert np.isfinite(compiled).all()
    assert np.isclose(compiled, numpy, rtol=1e-9, atol=1e-12).mean() >= 0.8
    np.testing.assert_allclose(compiled, numpy, rtol=1e-2)
    truth, _, _ = grasp_epsilons(fixed, cand[rows])
    # (the hulls are joggled: epsilon to about 1e-11)
    assert (compiled >= truth - 1e-9).all() and (numpy >= truth - 1e-9).all()
