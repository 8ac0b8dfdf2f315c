"""The linearised soft-finger (prism) test: the compiled kernel against the numpy path with
every program in HiGHS and against the 6D hull test, boundary cases (box faces, symmetric
contacts), invariance (translation, contact and candidate order), the HiGHS fallback, and the
certificates of soft fingers (random prism witnesses, the covering bases when the fixed contacts
are already force closure)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from planner import NthFingerResult, verify_certificate
from planner import nth_finger as _nth_finger
from planner.closure import nth_finger as nth_finger_module
from planner.closure import prism
from planner.closure.bases import select_random
from planner.closure.classic import classic_nth_finger
from planner.closure.cone import fixed_cone
from planner.closure.coulomb import contact_basis
from planner.closure.prism import (
    covering_bases,
    prism_exact_test,
    prism_random_witnesses,
    prism_vertices,
    spanning_cover,
)
from planner.closure.wrenches import primitive_wrenches
from planner.config import DEFAULT_TOLERANCES
from planner.geometry.objects import box602

MU = 0.5
GAMMA = 0.005
TOL = DEFAULT_TOLERANCES.strict


def nth_finger(*args: Any, **kwargs: Any) -> NthFingerResult:
    """:func:`planner.nth_finger` on the linearised cones (the prism), this module's subject
    unless a test names another law (the library's default is Coulomb: test_friction.py)."""
    kwargs.setdefault("friction_model", "linearized")
    return _nth_finger(*args, **kwargs)


def _pick(v, n, c, rho, rng, gamma=GAMMA):  # type: ignore[no-untyped-def]
    """3 vertex contacts, rank 6, whose soft fixed cone is not the whole space."""
    while True:
        idx = rng.choice(len(v), 3, replace=False)
        w = primitive_wrenches(v[idx], n[idx], MU, 8, c, rho, gamma).reshape(-1, 6)
        sv = np.linalg.svd(w, compute_uv=False)
        if sv[-1] > 1e-6 * sv[0] and not fixed_cone(w).full_space:
            return idx, fixed_cone(w)


def _in_prism(y: np.ndarray, gp: float) -> np.ndarray:
    """(V,) bool: the points y (V, 3) lie in P = Q x [-gp, gp] (mu = MU, m = 8), to 1e-12."""
    theta = 2 * np.pi * np.arange(8) / 8 + np.pi / 8
    dirs = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    inside = (y[:, :2] @ dirs.T <= MU * np.cos(np.pi / 8) + 1e-12).all(axis=1)
    return inside & (np.abs(y[:, 2]) <= gp + 1e-12)


@pytest.mark.parametrize("name", ["box", "torus", "sphere"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_prism_test_is_the_numpy_one(request, name: str, seed: int) -> None:  # type: ignore[no-untyped-def]
    """The same verdict and decision code on every candidate; the same margin where a vertex
    or the centre decided; every accepted witness in P with its margin recomputed > tol."""
    v, n, c, rho = request.getfixturevalue(name)
    _, cone = _pick(v, n, c, rho, np.random.default_rng(seed))
    gp = GAMMA / rho
    fast = prism_exact_test(cone, v, n, MU, 8, gp, c, rho, kernel="compiled", reuse_witness=False)
    ref = prism_exact_test(cone, v, n, MU, 8, gp, c, rho, kernel="numpy")
    assert np.array_equal(fast.feasible, ref.feasible)
    assert np.array_equal(fast.decided_by, ref.decided_by)
    assert (np.isin(fast.decided_by, [3, -2])).sum() > 0  # the programs had work
    vertex = fast.decided_by == 2
    assert np.allclose(fast.margin[vertex], ref.margin[vertex], rtol=0, atol=1e-12)
    ok = np.flatnonzero(fast.feasible)
    assert _in_prism(fast.witness[ok], gp).all()
    basis = contact_basis(v[ok], n[ok], c, rho, soft=True)
    g = basis[:, 0] + np.einsum("uk,uki->ui", fast.witness[ok], basis[:, 1:])
    depth = cone.depth(-g)
    assert (depth > TOL).all()
    assert np.allclose(depth, fast.margin[ok], rtol=1e-9, atol=1e-12)
    clip = fast.decided_by[ok] == 3
    # the programs' optima: the compiled optimum is HiGHS's, to its accuracy
    assert np.allclose(fast.margin[ok][clip], ref.margin[ok][clip], rtol=0, atol=1e-7)


@pytest.mark.parametrize("name", ["box", "torus", "sphere"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_last_witness_first_keeps_every_verdict(request, name: str, seed: int) -> None:  # type: ignore[no-untyped-def]
    """The compiled kernel trying the last accepted witness first: the verdicts of the numpy
    path on every candidate; it accepts there (the fast path is taken: some accepted
    candidates' margins lie below the full vertex rules' best, a test that fails if it never
    is); only accept codes change (a program's or a vertex's acceptance becomes a sample's),
    every rejection keeps its code; every accepted witness lies in P and its margin is its
    depth in the fixed cone, recomputed from the cone's facets."""
    v, n, c, rho = request.getfixturevalue(name)
    _, cone = _pick(v, n, c, rho, np.random.default_rng(seed))
    gp = GAMMA / rho
    fast = prism_exact_test(cone, v, n, MU, 8, gp, c, rho, kernel="compiled")
    full = prism_exact_test(cone, v, n, MU, 8, gp, c, rho, kernel="compiled", reuse_witness=False)
    ref = prism_exact_test(cone, v, n, MU, 8, gp, c, rho, kernel="numpy")
    assert np.array_equal(fast.feasible, ref.feasible)
    rejected = ~fast.feasible
    assert np.array_equal(fast.decided_by[rejected], ref.decided_by[rejected])
    ok = np.flatnonzero(fast.feasible)
    assert np.isin(fast.decided_by[ok], [2, 3]).all()
    assert (fast.margin[ok] < full.margin[ok] - 1e-12).sum() > 0
    assert _in_prism(fast.witness[ok], gp).all()
    basis = contact_basis(v[ok], n[ok], c, rho, soft=True)
    g = basis[:, 0] + np.einsum("uk,uki->ui", fast.witness[ok], basis[:, 1:])
    depth = cone.depth(-g)
    assert (depth > TOL).all()
    assert np.allclose(depth, fast.margin[ok], rtol=1e-9, atol=1e-12)


def test_the_highs_fallback_decides_what_the_simplex_leaves(monkeypatch, torus) -> None:  # type: ignore[no-untyped-def]
    """With one pivot allowed, most programs go to HiGHS: the verdicts do not change."""
    v, n, c, rho = torus
    _, cone = _pick(v, n, c, rho, np.random.default_rng(3))
    gp = GAMMA / rho
    ref = prism_exact_test(cone, v, n, MU, 8, gp, c, rho, kernel="numpy")
    monkeypatch.setattr(prism, "_MAX_PIVOTS", 1)
    fast = prism_exact_test(cone, v, n, MU, 8, gp, c, rho, kernel="compiled")
    assert np.array_equal(fast.feasible, ref.feasible)
    assert np.array_equal(fast.decided_by, ref.decided_by)


@pytest.mark.parametrize("name", ["box", "sphere", "torus"])
def test_soft_nth_finger_matches_the_hull_test(request, name: str) -> None:  # type: ignore[no-untyped-def]
    """The whole soft n-th finger query (the compiled prism test) against the classic 6D hull
    test on the same soft wrenches (an independent LP-free oracle); its certificates verify."""
    v, n, c, rho = request.getfixturevalue(name)
    rng = np.random.default_rng(11)
    idx, _ = _pick(v, n, c, rho, rng)
    cand = rng.choice(len(v), 200, replace=False)
    res = nth_finger(
        v[idx], n[idx], v[cand], n[cand], center=c, torque_scale=rho, torsional_friction=GAMMA
    )
    fixed = primitive_wrenches(v[idx], n[idx], MU, 8, c, rho, GAMMA).reshape(-1, 6)
    hull = classic_nth_finger(fixed, primitive_wrenches(v[cand], n[cand], MU, 8, c, rho, GAMMA))
    assert np.array_equal(res.feasible, hull.feasible)
    assert res.uncertified == 0
    for i in np.flatnonzero(res.feasible)[::7]:
        cert = res.certificate(int(i))
        assert cert is not None
        check = verify_certificate(
            cert,
            v[idx],
            n[idx],
            v[cand[i]],
            n[cand[i]],
            friction=MU,
            cone_edges=8,
            center=c,
            torque_scale=rho,
            torsional_friction=GAMMA,
        )
        assert check.valid, check.reasons


def test_box_faces_and_symmetric_contacts() -> None:
    """Fixed soft fingers at the centres of three faces of a box (symmetric, every candidate
    normal on a face axis): the prism test, its numpy path and the hull test agree on every
    vertex of the box, flat faces included (values exactly at 0 count as not closure)."""
    mesh = box602()
    v = np.asarray(mesh.vertices)
    n = np.asarray(mesh.vertex_normals)
    c = np.asarray(mesh.center_mass)
    half = (v.max(axis=0) - v.min(axis=0)) / 2
    fp = c + np.array([[half[0], 0, 0], [-half[0], 0, 0], [0, half[1], 0]])
    fn = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0]])
    rho = float(np.max(np.linalg.norm(v - c, axis=1)))
    for gamma in (1e-4, GAMMA):
        res = nth_finger(fp, fn, v, n, center=c, torque_scale=rho, torsional_friction=gamma)
        fixed = primitive_wrenches(fp, fn, MU, 8, c, rho, gamma).reshape(-1, 6)
        hull = classic_nth_finger(fixed, primitive_wrenches(v, n, MU, 8, c, rho, gamma))
        assert np.array_equal(res.feasible, hull.feasible), gamma
        cone = fixed_cone(fixed)
        if not cone.full_space:
            ref = prism_exact_test(cone, v, n, MU, 8, gamma / rho, c, rho, kernel="numpy")
            assert np.array_equal(res.feasible, ref.feasible)
        assert res.uncertified == 0


def test_invariance_translation_contact_and_candidate_order(torus) -> None:  # type: ignore[no-untyped-def]
    """Translating the object (points and centre), reordering the fixed contacts and
    permuting the candidates leave every soft verdict unchanged (the linearised prism depends
    on the normals' tangent frames, so rotations are the Coulomb mode's invariance)."""
    v, n, c, rho = torus
    rng = np.random.default_rng(5)
    idx, _ = _pick(v, n, c, rho, rng)
    base = nth_finger(v[idx], n[idx], v, n, center=c, torque_scale=rho, torsional_friction=GAMMA)
    shift = np.array([0.3, -0.2, 0.7])
    moved = nth_finger(
        v[idx] + shift, n[idx], v + shift, n, center=c + shift, torque_scale=rho,
        torsional_friction=GAMMA,
    )  # fmt: skip
    assert np.array_equal(moved.feasible, base.feasible)
    order = idx[[2, 0, 1]]
    swapped = nth_finger(
        v[order], n[order], v, n, center=c, torque_scale=rho, torsional_friction=GAMMA
    )
    assert np.array_equal(swapped.feasible, base.feasible)
    perm = rng.permutation(len(v))
    shuffled = nth_finger(
        v[idx], n[idx], v[perm], n[perm], center=c, torque_scale=rho, torsional_friction=GAMMA
    )
    assert np.array_equal(shuffled.feasible, base.feasible[perm])


def test_soft_coulomb_rotation_invariance(sphere) -> None:  # type: ignore[no-untyped-def]
    """Soft Coulomb verdicts (whose circumscribed bracket is the compiled prism test) do not
    change under a rigid motion, off the conic boundary band."""
    from scipy.spatial.transform import Rotation

    v, n, c, rho = sphere
    rng = np.random.default_rng(2)
    idx, _ = _pick(v, n, c, rho, rng)
    cand = rng.choice(len(v), 120, replace=False)
    kw = {"torque_scale": rho, "torsional_friction": GAMMA, "friction_model": "coulomb"}
    base = nth_finger(v[idx], n[idx], v[cand], n[cand], center=c, **kw)
    rot = Rotation.random(random_state=4)
    shift = np.array([0.1, 0.0, -0.2])
    rv, rn, rc = rot.apply(v.copy()) + shift, rot.apply(n.copy()), rot.apply(c.copy()) + shift
    moved = nth_finger(rv[idx], rn[idx], rv[cand], rn[cand], center=rc, **kw)
    off = np.ones(len(cand), dtype=bool)
    for res in (base, moved):
        if res.conic_margin is not None:
            off &= ~(np.abs(np.nan_to_num(res.conic_margin, nan=1.0)) <= 1e-6)
    assert np.array_equal(moved.feasible[off], base.feasible[off])


def test_random_prism_witnesses_are_witnesses(box) -> None:  # type: ignore[no-untyped-def]
    """Each random witness is the wrench of a point of the candidate's prism, strictly inside
    ``-C``; with ``C = R^6`` a random point of the prism."""
    v, n, c, rho = box
    _, cone = _pick(v, n, c, rho, np.random.default_rng(0))
    gp = GAMMA / rho
    out = prism_exact_test(cone, v, n, MU, 8, gp, c, rho)
    ok = np.flatnonzero(out.feasible)
    basis = contact_basis(v[ok], n[ok], c, rho, soft=True)
    w = basis[:, 0] + np.einsum("uk,uki->ui", out.witness[ok], basis[:, 1:])
    rng = np.random.default_rng(1)
    g = prism_random_witnesses(cone, v[ok], n[ok], w, MU, 8, gp, c, rho, rng)
    assert (cone.depth(-g) > TOL).all()
    assert not np.allclose(g, w)  # moved off the first witnesses
    y = np.einsum("uij,uj->ui", np.linalg.pinv(basis[:, 1:].transpose(0, 2, 1)), g - basis[:, 0])
    assert np.allclose(basis[:, 0] + np.einsum("uk,uki->ui", y, basis[:, 1:]), g, atol=1e-12)
    assert _in_prism(y, gp).all()
    full = fixed_cone(np.vstack([np.eye(6), -np.eye(6)]))
    g_full = prism_random_witnesses(full, v[ok], n[ok], w, MU, 8, gp, c, rho, rng)
    y_full = np.einsum(
        "uij,uj->ui", np.linalg.pinv(basis[:, 1:].transpose(0, 2, 1)), g_full - basis[:, 0]
    )
    assert _in_prism(y_full, gp).all()
    assert len(prism_vertices(MU, 8, gp)) == 16


def test_covering_bases_cover_the_space() -> None:
    """The seven bases' cones cover R^6: every random direction lies in one of them."""
    rng = np.random.default_rng(0)
    flat = rng.normal(size=(40, 6))
    bases = covering_bases(flat, select_random(flat, 100, rng))
    assert bases is not None and len(bases) == 7
    x = rng.normal(size=(2000, 6))
    coef = np.einsum("bij,xj->xbi", bases.inverse, x)  # (X, 7, 6)
    assert (coef.min(axis=2) >= -1e-12).any(axis=1).all()
    # a pool whose every generator is a nonnegative combination of each basis: no cover
    half = np.abs(rng.normal(size=(12, 6)))
    assert covering_bases(half, select_random(half, 50, rng)) is None


def test_soft_fixed_force_closure_is_certified_by_the_cover() -> None:
    """Soft fixed contacts that are already force closure: every candidate feasible and
    certified (the covering bases, then random prism witnesses), every certificate valid."""
    mesh = box602()
    v = np.asarray(mesh.vertices)
    n = np.asarray(mesh.vertex_normals)
    c = np.asarray(mesh.center_mass)
    rho = float(np.max(np.linalg.norm(v - c, axis=1)))
    rng = np.random.default_rng(0)
    while True:
        idx = rng.choice(len(v), 3, replace=False)
        w = primitive_wrenches(v[idx], n[idx], MU, 8, c, rho, GAMMA).reshape(-1, 6)
        if np.linalg.matrix_rank(w) == 6 and fixed_cone(w).full_space:
            break
    res = nth_finger(v[idx], n[idx], v, n, center=c, torque_scale=rho, torsional_friction=GAMMA)
    assert res.fixed_force_closure and res.feasible.all()
    assert res.uncertified == 0
    for i in range(0, len(v), 37):
        cert = res.certificate(i)
        assert cert is not None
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
            torsional_friction=GAMMA,
        )
        assert check.valid, check.reasons


def test_one_compiled_specialisation_serves_warm_up_and_queries(torus) -> None:  # type: ignore[no-untyped-def]
    """The warm-up's call and a query's call share one machine-code specialisation (the
    container compiles it at build; a second one would compile at a request)."""
    from planner.closure import _prism_kernels
    from planner.closure.exact import warm_up

    warm_up()
    v, n, c, rho = torus
    idx, _ = _pick(v, n, c, rho, np.random.default_rng(8))
    nth_finger(v[idx], n[idx], v, n, center=c, torque_scale=rho, torsional_friction=GAMMA)
    assert len(_prism_kernels._kernel.compiled["_prism_scan"].signatures) == 1


def _box_sets(count: int) -> list[tuple[np.ndarray, bool]]:
    """The soft fixed wrenches (48, 6) of ``count`` seeded box602 contact triples of rank 6,
    with whether the 6D hull of ``{0} u W`` (:func:`fixed_cone`) finds them force closure."""
    mesh = box602()
    v, n = np.asarray(mesh.vertices), np.asarray(mesh.vertex_normals)
    c = np.asarray(mesh.center_mass)
    rho = float(np.max(np.linalg.norm(v - c, axis=1)))
    rng = np.random.default_rng(3)
    out = []
    while len(out) < count:
        idx = rng.choice(len(v), 3, replace=False)
        w = primitive_wrenches(v[idx], n[idx], MU, 8, c, rho, GAMMA).reshape(-1, 6)
        if np.linalg.matrix_rank(w) == 6:
            out.append((w, fixed_cone(w).full_space))
    return out


def test_spanning_cover_is_a_proof_and_agrees_with_the_hull() -> None:
    """On 40 box602 soft triples (both kinds occur): a cover exactly where the hull says
    R^6 (a None would only cost the hull; here none is missed), and each cover rechecked in
    numpy: its seven rows positively span R^6 (their dependency is strictly positive) and
    every random direction lies in one of the seven cones."""
    sets = _box_sets(40)
    kinds = {full for _, full in sets}
    assert kinds == {True, False}
    rng = np.random.default_rng(0)
    for w, full in sets:
        cover = spanning_cover(w)
        assert (cover is not None) == full
        if cover is None:
            continue
        seven = np.unique(cover.indices)
        assert len(cover) == 7 and len(seven) == 7
        null = np.linalg.svd(w[seven].T)[2][-1]  # the dependency of the seven rows
        null *= np.sign(null.sum())
        assert np.abs(w[seven].T @ null).max() < 1e-12 and null.min() > 1e-9
        x = rng.normal(size=(500, 6))
        sol = np.stack([np.linalg.solve(w[b].T, x.T).T for b in cover.indices], axis=1)
        assert (sol.min(axis=2) >= -1e-9).any(axis=1).all()


def test_spanning_cover_none_off_the_full_space() -> None:
    """A pointed cone, a half-space and a rank-deficient set have no spanning cover, and
    ``not_spanning`` says so of the first two (not of R^6's generators)."""
    rng = np.random.default_rng(1)
    assert spanning_cover(np.abs(rng.normal(size=(20, 6)))) is None
    half = rng.normal(size=(20, 6))
    half[:, 0] = -np.abs(half[:, 0])
    assert spanning_cover(half) is None
    flat = rng.normal(size=(20, 6))
    flat[:, 5] = 0.0
    assert spanning_cover(flat) is None
    # one least-squares solve proves the pointed cone and the half-space are not R^6
    assert prism.not_spanning(np.abs(rng.normal(size=(20, 6))))
    assert prism.not_spanning(half)
    assert not prism.not_spanning(np.vstack([np.eye(6), -np.eye(6)]))


def test_soft_force_closure_takes_the_cover_not_the_hull(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Soft fixed contacts already force closure: nth_finger proves it with the spanning
    cover (the hull is never built: it raises here) and certifies every candidate from the
    cover, each certificate rechecked: ``verify_certificate`` and, in numpy, ``B c = g`` with
    every ``c < 0`` for the basis's fixed wrenches ``B`` and the witness ``g``."""
    mesh = box602()
    v, n = np.asarray(mesh.vertices), np.asarray(mesh.vertex_normals)
    c = np.asarray(mesh.center_mass)
    rho = float(np.max(np.linalg.norm(v - c, axis=1)))
    rng = np.random.default_rng(0)
    while True:
        idx = rng.choice(len(v), 3, replace=False)
        w = primitive_wrenches(v[idx], n[idx], MU, 8, c, rho, GAMMA).reshape(-1, 6)
        if np.linalg.matrix_rank(w) == 6 and fixed_cone(w).full_space:
            break

    def no_hull(*args: object, **kwargs: object) -> None:
        raise AssertionError("the hull was built")

    monkeypatch.setattr(nth_finger_module, "cached_fixed_cone", no_hull)
    res = nth_finger(v[idx], n[idx], v, n, center=c, torque_scale=rho, torsional_friction=GAMMA)
    assert res.fixed_force_closure and res.feasible.all() and res.uncertified == 0
    flat = res.fixed_wrenches
    assert flat is not None and np.allclose(flat, w)
    for i in range(len(v)):
        cert = res.certificate(i)
        assert cert is not None
        rows = cert.basis[:, 0] * 16 + cert.basis[:, 1]
        coef = np.linalg.solve(flat[rows].T, cert.wrench)
        assert (coef < 0).all() and np.allclose(coef, cert.coefficients)
        if i % 29 == 0:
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
                torsional_friction=GAMMA,
            )
            assert check.valid, check.reasons
