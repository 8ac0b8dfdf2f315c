"""The force-closure engine: known answers, invariance, cross-checks, certificates, bad input."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from scipy.optimize import linprog

from planner import (
    DegenerateContactsError,
    InputError,
    NthFingerResult,
    verify_certificate,
)
from planner import nth_finger as _nth_finger
from planner.closure.certificates import Certificate
from planner.closure.classic import classic_nth_finger, hull_force_closure, lp_force_closure
from planner.closure.cone import fixed_cone
from planner.closure.wrenches import primitive_wrenches

MU, M = 0.5, 6


def nth_finger(*args: Any, **kwargs: Any) -> NthFingerResult:
    """:func:`planner.nth_finger` on the paper's linearised cones, this module's subject
    unless a test names another law (the library's default is Coulomb: test_friction.py)."""
    kwargs.setdefault("friction_model", "linearized")
    return _nth_finger(*args, **kwargs)


def _pick(v, n, c, rho, rng, k=3, mu=MU, m=M):  # type: ignore[no-untyped-def]
    """k random vertex contacts with rank-6 wrenches that are not force closure."""
    while True:
        idx = rng.choice(len(v), k, replace=False)
        w = primitive_wrenches(v[idx], n[idx], mu, m, c, rho).reshape(-1, 6)
        sv = np.linalg.svd(w, compute_uv=False)
        if sv[-1] > 1e-6 * sv[0] and not fixed_cone(w).full_space:
            return idx


def _run(v, n, c, rho, idx, cand=None, **kw):  # type: ignore[no-untyped-def]
    cand = np.arange(len(v)) if cand is None else cand
    kw.setdefault("friction", MU)
    kw.setdefault("cone_edges", M)
    return nth_finger(v[idx], n[idx], v[cand], n[cand], center=c, torque_scale=rho, **kw)


def _classic(v, n, c, rho, idx, cand, mu=MU, m=M):  # type: ignore[no-untyped-def]
    fixed = primitive_wrenches(v[idx], n[idx], mu, m, c, rho).reshape(-1, 6)
    return classic_nth_finger(fixed, primitive_wrenches(v[cand], n[cand], mu, m, c, rho)).feasible


# ---------------------------------------------------------------- known answers


def test_sphere_tetrahedral_contacts() -> None:
    """With mu = 0.3, three tetrahedral points of a sphere are not force closure (every force
    passes within mu of the centre and the three cones cannot cancel a push along the fourth
    direction), the fourth completes it; repeating a fixed contact adds no new wrench and cannot.
    With mu = 0.4 the three alone already are force closure (hull test agrees)."""
    tet = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float) / np.sqrt(3)
    pts = 0.05 * tet
    res = nth_finger(
        pts[:3], tet[:3], pts[[3, 0]], tet[[3, 0]], friction=0.3, cone_edges=8, center=np.zeros(3)
    )
    assert res.feasible.tolist() == [True, False]
    assert not res.fixed_force_closure
    assert res.margin[0] > 0 == res.margin[1]
    more = nth_finger(
        pts[:3], tet[:3], pts[3:], tet[3:], friction=0.4, cone_edges=8, center=np.zeros(3)
    )
    assert more.fixed_force_closure and more.feasible.all()


def test_cube_three_on_top_one_below() -> None:
    """Three fingertips on the top face of a cube: a finger on the bottom face under their
    triangle completes force closure; another finger on the top face cannot (nothing pushes up)."""
    h = 0.05
    fixed = np.array([[-0.03, -0.03, h], [0.03, -0.03, h], [0.0, 0.03, h]])
    up = np.tile([0.0, 0.0, 1.0], (3, 1))
    cand = np.array([[0.0, -0.01, -h], [0.0, 0.0, h]])
    cand_n = np.array([[0, 0, -1.0], [0, 0, 1.0]])
    res = nth_finger(fixed, up, cand, cand_n, friction=0.5, cone_edges=8, center=np.zeros(3))
    assert res.feasible.tolist() == [True, False]
    assert not res.fixed_force_closure
    w = primitive_wrenches(
        np.vstack([fixed, cand[:1]]),
        np.vstack([up, cand_n[:1]]),
        0.5,
        8,
        np.zeros(3),
        res.torque_scale,
    ).reshape(-1, 6)
    assert hull_force_closure(w).force_closure


def test_three_aligned_contacts_are_rejected() -> None:
    pts = np.array([[0.03, 0.0, -0.02], [0.03, 0.0, 0.0], [0.03, 0.0, 0.02]])
    nrm = np.array([[1.0, 0, 0]] * 3)
    with pytest.raises(DegenerateContactsError, match=r"rank [0-5] < 6") as info:
        nth_finger(pts, nrm, pts, nrm, friction=0.5, cone_edges=6, center=np.zeros(3))
    assert info.value.field == "fixed_points"
    assert info.value.rank < 6


def test_fixed_contacts_already_force_closure(sphere) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = sphere
    tet = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float) / np.sqrt(3)
    res = nth_finger(
        0.05 * tet, tet, v[:50], n[:50], friction=0.5, cone_edges=6, center=c, torque_scale=rho
    )
    assert res.fixed_force_closure
    assert res.feasible.all() and (res.margin > 0).all()
    assert len(res.certificates) == 50
    for i, cert in res.certificates.items():
        check = verify_certificate(
            cert,
            0.05 * tet,
            tet,
            v[i],
            n[i],
            friction=0.5,
            cone_edges=6,
            center=c,
            torque_scale=res.torque_scale,
        )
        assert check.valid, check.reasons


# ---------------------------------------------------------------- cross-checks


@pytest.mark.parametrize("seed", range(4))
def test_exact_equals_classic_and_sufficient_implies_exact(sphere, seed) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = sphere
    rng = np.random.default_rng(seed)
    idx = _pick(v, n, c, rho, rng)
    cand = rng.choice(len(v), 200, replace=False)
    exact = _run(v, n, c, rho, idx, cand, seed=seed)
    classic = _classic(v, n, c, rho, idx, cand)
    np.testing.assert_array_equal(exact.feasible, classic)
    np.testing.assert_array_equal(exact.margin > 0, exact.feasible)
    for selection in ("lp_margin", "random"):
        for tw in ("cone", "normal"):
            suff = _run(
                v,
                n,
                c,
                rho,
                idx,
                cand,
                method="sufficient",
                selection=selection,
                test_wrenches=tw,
                seed=seed,
            )
            assert not (suff.feasible & ~exact.feasible).any(), (
                "sufficient claimed a false positive"
            )
            np.testing.assert_array_equal(suff.margin > 0, suff.feasible)


def test_exact_equals_lp_oracle_four_fixed_contacts(torus) -> None:  # type: ignore[no-untyped-def]
    """k = 4 fixed contacts, m = 8: exact agrees with the independent LP test."""
    v, n, c, rho = torus
    rng = np.random.default_rng(7)
    idx = _pick(v, n, c, rho, rng, k=4, m=8)
    cand = rng.choice(len(v), 60, replace=False)
    exact = _run(v, n, c, rho, idx, cand, cone_edges=8)
    for j, i in enumerate(cand):
        w = primitive_wrenches(v[np.r_[idx, i]], n[np.r_[idx, i]], MU, 8, c, rho).reshape(-1, 6)
        assert lp_force_closure(w).force_closure == exact.feasible[j], f"candidate {i}"


def test_box_boundary_cases_match_classic(box) -> None:  # type: ignore[no-untyped-def]
    """Symmetric contacts on a flat face of box602: every vertex, exact vs classic. Bottom
    vertices right under the triangle's edges are exact boundary cases."""
    v, n, c, rho = box
    h = 0.05
    targets = np.array([[-0.03, -0.03, h], [0.03, -0.03, h], [0.0, 0.03, h]])
    idx = np.array([int(np.argmin(np.linalg.norm(v - t, axis=1))) for t in targets])
    cand = np.arange(len(v))
    exact = _run(v, n, c, rho, idx, cand)
    classic = _classic(v, n, c, rho, idx, cand)
    np.testing.assert_array_equal(exact.feasible, classic)
    assert 0 < exact.feasible.sum() < len(v)


def test_every_certificate_verifies(torus) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = torus
    rng = np.random.default_rng(3)
    for method in ("exact", "sufficient"):
        idx = _pick(v, n, c, rho, rng)
        res = _run(v, n, c, rho, idx, method=method, cone_edges=8)
        assert res.uncertified == 0
        certs = res.certificates
        assert set(certs) == set(np.flatnonzero(res.feasible).tolist())
        for i, cert in certs.items():
            assert np.all(cert.coefficients < 0)
            check = verify_certificate(
                cert,
                v[idx],
                n[idx],
                v[i],
                n[i],
                friction=MU,
                cone_edges=8,
                center=c,
                torque_scale=rho,
            )
            assert check.valid, (i, check.reasons)


def _verify_all(res, v, n, c, rho, idx, m):  # type: ignore[no-untyped-def]
    for i, cert in res.certificates.items():
        check = verify_certificate(
            cert, v[idx], n[idx], v[i], n[i], friction=MU, cone_edges=m, center=c, torque_scale=rho
        )
        assert check.valid, (i, check.reasons)


def test_symmetric_box_witnesses_are_certified(box) -> None:  # type: ignore[no-untyped-def]
    """On the box the first witness found (a cone edge) can lie on the walls between every
    simplicial cone of the fixed wrenches; a random witness in the feasible polygon must then be
    certified instead (these contacts left one candidate uncertified before that retry)."""
    v, n, c, rho = box
    idx = np.array([307, 283, 454])
    res = _run(v, n, c, rho, idx, cone_edges=8)
    assert res.feasible.sum() > 100
    assert res.uncertified == 0
    assert set(res.certificates) == set(np.flatnonzero(res.feasible).tolist())
    _verify_all(res, v, n, c, rho, idx, 8)


def test_full_space_certificates_verify(sphere) -> None:  # type: ignore[no-untyped-def]
    """Fixed contacts already force closure: every candidate is feasible, each with a valid
    certificate (C = R^6 has no facets, so no pulling cells: random bases and retries)."""
    v, n, c, rho = sphere
    rng = np.random.default_rng(11)
    for _ in range(20):
        idx = rng.choice(len(v), 3, replace=False)
        w = primitive_wrenches(v[idx], n[idx], MU, 8, c, rho).reshape(-1, 6)
        if fixed_cone(w).full_space:
            break
    else:
        pytest.skip("no force-closure triple drawn")
    res = _run(v, n, c, rho, idx, cone_edges=8)
    assert res.fixed_force_closure and res.feasible.all() and res.uncertified == 0
    assert (res.margin > 0).all()
    _verify_all(res, v, n, c, rho, idx, 8)


def test_certify_false_keeps_verdicts_and_witnesses(torus) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = torus
    idx = _pick(v, n, c, rho, np.random.default_rng(5))
    full = _run(v, n, c, rho, idx)
    bare = _run(v, n, c, rho, idx, certify=False)
    assert np.array_equal(full.feasible, bare.feasible)
    assert np.array_equal(full.margin, bare.margin)
    assert (bare.certificate_basis == -1).all() and bare.certificates == {}
    feasible = full.feasible
    assert np.allclose(bare.certificate_wrench[feasible], full.certificate_wrench[feasible])
    assert np.all(np.abs(bare.certificate_wrench[~feasible]) == 0)


def test_reject_screening_on_many_candidates_changes_nothing(torus, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """From 2,000 candidates the exact test first rejects with a few facets found on a sample;
    the verdicts must equal the unscreened test's, and the classic test's on a subsample."""
    import trimesh

    import planner.closure.exact as exact
    from planner.geometry.objects import torus1225

    v, n, c, rho = torus
    mesh = torus1225()
    pts, face = trimesh.sample.sample_surface(mesh, 6000, seed=2)
    nrm = np.asarray(mesh.face_normals)[face]
    idx = _pick(v, n, c, rho, np.random.default_rng(8), m=8)
    kw = {"friction": MU, "cone_edges": 8, "center": c, "torque_scale": rho, "certify": False}
    found: list[int] = []
    original = exact._rejecting_facets

    def spy(*args):  # type: ignore[no-untyped-def]
        out = original(*args)
        found.append(len(out))
        return out

    monkeypatch.setattr(exact, "_rejecting_facets", spy)
    screened = nth_finger(v[idx], n[idx], pts, nrm, **kw)
    assert found and found[0] > 0  # the screen ran with some facets
    assert (screened.decided_by == -1).mean() > 0.3
    monkeypatch.setattr(exact, "_SCREEN_MIN_CANDIDATES", 10**9)
    plain = nth_finger(v[idx], n[idx], pts, nrm, **kw)
    assert np.array_equal(screened.feasible, plain.feasible)
    assert np.array_equal(screened.decided_by, plain.decided_by)
    sub = np.arange(0, 6000, 40)
    fixed = primitive_wrenches(v[idx], n[idx], MU, 8, c, rho).reshape(-1, 6)
    cand = primitive_wrenches(pts[sub], nrm[sub], MU, 8, c, rho)
    assert np.array_equal(classic_nth_finger(fixed, cand).feasible, screened.feasible[sub])


def test_tampered_certificates_fail(sphere) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = sphere
    idx = _pick(v, n, c, rho, np.random.default_rng(1))
    res = _run(v, n, c, rho, idx)
    i, cert = next(iter(res.certificates.items()))
    kw = dict(friction=MU, cone_edges=M, center=c, torque_scale=rho)
    assert verify_certificate(cert, v[idx], n[idx], v[i], n[i], **kw).valid
    flipped = Certificate(i, cert.basis, -cert.wrench, -cert.coefficients)
    assert not verify_certificate(flipped, v[idx], n[idx], v[i], n[i], **kw).valid
    other = int(np.argmax(np.linalg.norm(v - v[i], axis=1)))
    assert not verify_certificate(cert, v[idx], n[idx], v[other], n[other], **kw).valid
    swapped = cert.basis.copy()
    swapped[0] = swapped[1]
    dup = Certificate(i, swapped, cert.wrench, cert.coefficients)
    assert "repeats" in verify_certificate(dup, v[idx], n[idx], v[i], n[i], **kw).reasons[0]


def test_fixed_cone_facets_are_complete(torus) -> None:  # type: ignore[no-untyped-def]
    """Directions classified by the facets and by an LP membership test agree (a dropped facet
    would make the cone look larger), including a cone with a lineality space."""
    v, n, c, rho = torus
    rng = np.random.default_rng(11)
    sets = [
        primitive_wrenches(
            v[_pick(v, n, c, rho, rng)], n[_pick(v, n, c, rho, rng)], MU, M, c, rho
        ).reshape(-1, 6)
    ]
    h = 0.05
    pinch = np.array([[0, 0, h], [0, 0, -h], [h, 0, 0]])
    sets.append(primitive_wrenches(pinch, pinch / h, 0.2, 6, np.zeros(3), h).reshape(-1, 6))
    for w in sets:
        cone = fixed_cone(w)
        x = rng.normal(size=(150, 6))
        depth = cone.depth(x) if not cone.full_space else np.ones(150)
        for xi, d in zip(x, depth, strict=True):
            if abs(d) < 1e-7:
                continue
            lp = linprog(np.zeros(len(w)), A_eq=w.T, b_eq=xi, bounds=(0, None), method="highs")
            assert (lp.status == 0) == (d > 0)


# ---------------------------------------------------------------- invariance


def test_contact_and_candidate_order_do_not_matter(sphere) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = sphere
    rng = np.random.default_rng(5)
    idx = _pick(v, n, c, rho, rng)
    base = _run(v, n, c, rho, idx)
    perm_fixed = _run(v, n, c, rho, idx[::-1].copy())
    np.testing.assert_array_equal(base.feasible, perm_fixed.feasible)
    order = rng.permutation(len(v))
    perm_cand = _run(v, n, c, rho, idx, order)
    np.testing.assert_array_equal(base.feasible[order], perm_cand.feasible)
    np.testing.assert_allclose(base.margin[order], perm_cand.margin, atol=1e-12)


def test_scale_and_rigid_motion_invariance(torus) -> None:  # type: ignore[no-untyped-def]
    """Uniform scale (with the torque scale) and a rigid motion leave verdict and margin unchanged.
    The rotation is about the x axis, which the cone-edge convention (tangents from the x axis)
    maps onto itself, so the linearised cones move with the object exactly."""
    v, n, c, rho = torus
    rng = np.random.default_rng(9)
    idx = _pick(v, n, c, rho, rng)
    base = _run(v, n, c, rho, idx)
    scaled = _run(3.0 * v, n, 3.0 * c, 3.0 * rho, idx)
    np.testing.assert_array_equal(base.feasible, scaled.feasible)
    np.testing.assert_allclose(base.margin, scaled.margin, atol=1e-9)
    a = 0.7
    rot = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    shift = np.array([0.3, -0.1, 0.2])
    moved = _run(v @ rot.T + shift, n @ rot.T, rot @ c + shift, rho, idx)
    np.testing.assert_array_equal(base.feasible, moved.feasible)
    np.testing.assert_allclose(base.margin, moved.margin, atol=1e-9)


def test_deterministic(sphere) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = sphere
    idx = _pick(v, n, c, rho, np.random.default_rng(2))
    for method in ("exact", "sufficient"):
        a = _run(v, n, c, rho, idx, method=method, seed=4)
        b = _run(v, n, c, rho, idx, method=method, seed=4)
        np.testing.assert_array_equal(a.feasible, b.feasible)
        np.testing.assert_array_equal(a.margin, b.margin)
        np.testing.assert_array_equal(a.certificate_basis, b.certificate_basis)


def test_lp_margin_beats_random_selection(sphere) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = sphere
    rng = np.random.default_rng(21)
    found = {"lp_margin": 0, "random": 0, "all": 0}
    for seed in range(4):
        idx = _pick(v, n, c, rho, rng)
        for sel in found:
            found[sel] += int(
                _run(
                    v, n, c, rho, idx, method="sufficient", selection=sel, seed=seed
                ).feasible.sum()
            )
    assert found["lp_margin"] > found["random"]
    assert found["lp_margin"] >= 0.9 * found["all"]


# ---------------------------------------------------------------- bad input

GOOD = dict(
    fixed_points=np.array([[0.05, 0, 0], [-0.05, 0, 0], [0, 0.05, 0]]),
    fixed_normals=np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0]]),
    points=np.array([[0, -0.05, 0]]),
    normals=np.array([[0, -1.0, 0]]),
)


@pytest.mark.parametrize(
    ("change", "field", "message"),
    [
        ({"fixed_points": np.zeros((1, 3))}, "fixed_points", r"n >= 2; got \(1, 3\)"),
        ({"fixed_points": np.zeros((3, 2))}, "fixed_points", r"shape \(n, 3\); got \(3, 2\)"),
        ({"fixed_normals": np.ones((2, 3))}, "fixed_normals", "expected 3 rows"),
        ({"fixed_normals": np.zeros((3, 3))}, "fixed_normals", "non-zero normals"),
        ({"points": np.array([[np.nan, 0, 0]])}, "points", "finite"),
        ({"normals": np.array([[np.inf, 0, 0]])}, "normals", "finite"),
        ({"normals": np.ones((2, 3))}, "normals", "expected 1 rows"),
        ({"friction": 0.0}, "friction", "> 0"),
        ({"friction": float("nan")}, "friction", "> 0"),
        ({"friction": "lots"}, "friction", "> 0"),
        ({"cone_edges": 2}, "cone_edges", ">= 3"),
        ({"cone_edges": 6.0}, "cone_edges", "integer"),
        ({"method": "fast"}, "method", "one of"),
        ({"selection": "best"}, "selection", "one of"),
        ({"bases": 0}, "bases", ">= 1"),
        ({"center": [0, 0]}, "center", r"shape \(3,\)"),
        ({"torque_scale": -1.0}, "torque_scale", "> 0"),
    ],
)
def test_bad_input_names_the_field(change, field, message) -> None:  # type: ignore[no-untyped-def]
    kwargs = {**GOOD, "friction": 0.5, "cone_edges": 6, "center": np.zeros(3), **change}
    with pytest.raises(InputError, match=message) as info:
        nth_finger(
            kwargs.pop("fixed_points"),
            kwargs.pop("fixed_normals"),
            kwargs.pop("points"),
            kwargs.pop("normals"),
            **kwargs,
        )
    assert info.value.field == field


def test_no_candidates_is_an_empty_result() -> None:
    res = nth_finger(
        GOOD["fixed_points"],
        GOOD["fixed_normals"],
        np.zeros((0, 3)),
        np.zeros((0, 3)),
        center=np.zeros(3),
        torque_scale=0.05,
    )
    assert res.feasible.shape == (0,) and res.margin.shape == (0,)
