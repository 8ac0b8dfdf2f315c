"""The compiled Coulomb margin decision (planner.closure._conic_kernels) against clarabel's
margin program, the independent oracle: on every vertex of the Table I objects as the 4th
finger, the same verdict off the boundary band, never force closure where the program denies
it, accepted forces that pass the certificate check, rejection values at most tol.conic and
the lemma behind them; the boundary cases (flat faces of a box, symmetric contacts); and the
engine that uses it."""

from __future__ import annotations

import numpy as np
import pytest

from planner import nth_finger
from planner.closure import _conic_kernels
from planner.closure.cone import fixed_cone
from planner.closure.coulomb import check_forces_batch, contact_basis, coulomb_margins
from planner.closure.wrenches import primitive_wrenches
from planner.config import DEFAULT_TOLERANCES
from planner.geometry.objects import benchmark_objects

MU = 0.5
LEVEL = DEFAULT_TOLERANCES.conic
OBJECTS = benchmark_objects()


@pytest.fixture(scope="module", autouse=True)
def _warm() -> None:
    _conic_kernels.warm_up()


def _frame(mesh):  # type: ignore[no-untyped-def]
    v = np.asarray(mesh.vertices)
    n = np.asarray(mesh.vertex_normals)
    c = np.asarray(mesh.center_mass)
    return v, n, c, float(np.max(np.linalg.norm(v - c, axis=1)))


def _pick(v, n, c, rho, rng):  # type: ignore[no-untyped-def]
    while True:
        idx = rng.choice(len(v), 3, replace=False)
        w = primitive_wrenches(v[idx], n[idx], MU, 8, c, rho).reshape(-1, 6)
        sv = np.linalg.svd(w, compute_uv=False)
        if sv[-1] > 1e-6 * sv[0] and not fixed_cone(w).full_space:
            return idx


def _bound(basis, y, friction):  # type: ignore[no-untyped-def]
    """S(y) / T(y) of the kernel's rejection proof, recomputed in numpy: basis (n, 3, 6)."""
    u = basis @ y  # (n, 3)
    tang = np.linalg.norm(u[:, 1:], axis=1)
    return float((u[:, 0] + friction * tang).max() / tang.sum())


def _check_against_the_program(fixed, cands):  # type: ignore[no-untyped-def]
    status, value, forces = _conic_kernels.decide(fixed, cands, MU, LEVEL)
    t, _ = coulomb_margins(fixed, cands, MU, 0.0)
    acc = status == _conic_kernels.ACCEPT
    rej = status == _conic_kernels.REJECT
    off = np.abs(t) > 1e-6
    # never force closure where the program denies it, nor the reverse, off the band
    assert not (acc & (t <= LEVEL) & off).any()
    assert not (rej & (t > LEVEL) & off).any()
    # the accepted forces are certificates: the check of every Coulomb certificate
    rows = np.flatnonzero(acc)
    basis = np.concatenate(
        [np.broadcast_to(fixed, (len(rows), *fixed.shape)), cands[rows, None]], axis=1
    )
    valid, slack = check_forces_batch(basis, forces[rows], MU, 0.0)
    assert valid.all()
    assert np.all(slack > LEVEL) and np.allclose(value[rows], slack)
    assert np.all(value[rows] <= t[rows] + 1e-7)  # a lower bound of t*
    assert np.allclose(forces[rows, :, 0].sum(axis=1), 1.0)
    assert np.all(value[rej] <= LEVEL)
    assert np.all(np.isnan(value[~acc & ~rej]))
    return status, t


@pytest.mark.parametrize("name", list(OBJECTS))
def test_the_compiled_decision_is_the_program_s_on_every_vertex(name: str) -> None:
    v, n, c, rho = _frame(OBJECTS[name])
    rng = np.random.default_rng(21)
    undecided = 0
    for _ in range(2):
        idx = _pick(v, n, c, rho, rng)
        fixed = contact_basis(v[idx], n[idx], c, rho, False)
        status, _ = _check_against_the_program(fixed, contact_basis(v, n, c, rho, False))
        undecided += int((status == _conic_kernels.UNDECIDED).sum())
    assert undecided <= 2  # clarabel decides those; the kernel should leave almost none


def test_boundary_cases_flat_faces_and_symmetric_contacts(box) -> None:  # type: ignore[no-untyped-def]
    """Three contacts on two opposite faces of the box and candidates on the faces: many
    grasps lie exactly on the boundary (t* = 0 in exact arithmetic), where the verdict is
    "not force closure"; the kernel never accepts one of those."""
    v, n, c, rho = box
    top = np.flatnonzero(n[:, 2] > 0.99)
    bottom = np.flatnonzero(n[:, 2] < -0.99)
    side = np.flatnonzero(n[:, 0] > 0.99)
    rng = np.random.default_rng(3)
    for _ in range(3):
        idx = np.array([rng.choice(top), rng.choice(bottom), rng.choice(side)])
        fixed = contact_basis(v[idx], n[idx], c, rho, False)
        status, t = _check_against_the_program(fixed, contact_basis(v, n, c, rho, False))
        near = np.abs(t) <= 1e-6
        assert not (status[near & (t <= LEVEL)] == _conic_kernels.ACCEPT).any()
    # symmetric: two antipodal contacts and a third on the axis's mirror plane; candidates
    # mirrored across it get the same verdict
    pair = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    pts = np.array([[0.0, 0.0, 0.05], [0.0, 0.0, -0.05], [0.05, 0.0, 0.0]])
    nrm = np.vstack([pair, [[1.0, 0.0, 0.0]]])
    fixed = contact_basis(pts, nrm, np.zeros(3), 0.05, False)
    ys = np.linspace(-0.04, 0.04, 9)
    cp = np.array([[-0.05, y, z] for y in ys for z in ys])
    cn = np.tile([-1.0, 0.0, 0.0], (len(cp), 1))
    mirrored = cp * np.array([1.0, -1.0, 1.0])
    a, _ = _check_against_the_program(fixed, contact_basis(cp, cn, np.zeros(3), 0.05, False))
    b, _ = _check_against_the_program(fixed, contact_basis(mirrored, cn, np.zeros(3), 0.05, False))
    decided = (a != _conic_kernels.UNDECIDED) & (b != _conic_kernels.UNDECIDED)
    assert np.array_equal(a[decided], b[decided])


def test_the_rejection_lemma_bounds_t_star(torus) -> None:  # type: ignore[no-untyped-def]
    """The lemma behind the kernel's rejections: for any y, S(y) / T(y) bounds t* from above
    wherever t* > 0 (random y, force-closure candidates)."""
    v, n, c, rho = torus
    rng = np.random.default_rng(4)
    idx = _pick(v, n, c, rho, rng)
    fixed = contact_basis(v[idx], n[idx], c, rho, False)
    cands = contact_basis(v, n, c, rho, False)
    t, _ = coulomb_margins(fixed, cands[:200], MU, 0.0)
    for i in np.flatnonzero(t > 1e-4)[:30]:
        basis = np.concatenate([fixed, cands[i : i + 1]])
        for y in rng.normal(size=(20, 6)):
            assert _bound(basis, y, MU) >= t[i] - 1e-9


def test_nth_finger_coulomb_decides_as_the_program(box) -> None:  # type: ignore[no-untyped-def]
    """The engine with the compiled decision: the program's verdict off the band, conic
    values on t*'s side of tol.conic, and every certificate verifies."""
    v, n, c, rho = box
    rng = np.random.default_rng(8)
    for _ in range(2):
        idx = _pick(v, n, c, rho, rng)
        res = nth_finger(
            v[idx], n[idx], v, n, friction=MU, center=c, torque_scale=rho,
            friction_model="coulomb",
        )  # fmt: skip
        t, _ = coulomb_margins(
            contact_basis(v[idx], n[idx], c, rho, False), contact_basis(v, n, c, rho, False),
            MU, 0.0,
        )  # fmt: skip
        off = np.abs(t) > 1e-6
        assert np.array_equal(res.feasible[off], t[off] > LEVEL)
        assert res.uncertified == 0
        ran = np.isfinite(res.conic_margin)  # type: ignore[arg-type]
        assert np.array_equal(res.conic_margin[ran] > LEVEL, res.feasible[ran])  # type: ignore[index]


def test_the_compiled_certificate_check_is_the_numpy_one(sphere) -> None:  # type: ignore[no-untyped-def]
    """check_forces_candidates with and without the compiled kernel: the same verdicts on
    forces that pass, forces off balance, outside a cone, and not finite."""
    from planner.closure import coulomb

    v, n, c, rho = sphere
    rng = np.random.default_rng(6)
    idx = _pick(v, n, c, rho, rng)
    fixed = contact_basis(v[idx], n[idx], c, rho, False)
    cands = contact_basis(v, n, c, rho, False)
    status, _, forces = _conic_kernels.decide(fixed, cands, MU, LEVEL)
    rows = np.flatnonzero(status == _conic_kernels.ACCEPT)[:60]
    f = forces[rows].copy()
    f[1::4, 0, 1] += 1e-3  # off balance
    f[2::4, 1, 2] += 10.0  # outside its cone
    f[3::8, 2, 0] = np.nan
    sv = np.linalg.svd(fixed.reshape(-1, 6), compute_uv=False)
    low, high = float(sv[5]), float(sv[0])
    tol = DEFAULT_TOLERANCES
    lip = float(np.sqrt(1 + MU * MU))
    compiled = _conic_kernels.check(fixed, cands[rows], f, MU, low, high, tol.rank, tol.strict, lip)
    plain = coulomb._bounded_checks(fixed, cands[rows], f, MU, 0.0, low, high, tol)
    assert np.array_equal(compiled[0], plain[0])
    assert 0 < compiled[0].sum() < len(rows)
    ok = np.isfinite(plain[1])
    assert np.allclose(compiled[1][ok], plain[1][ok])
    # and the whole check (bounds, then an SVD for the rows they miss) accepts what either does
    whole = coulomb.check_forces_candidates(fixed, cands[rows], f, MU, 0.0)[0]
    assert not (compiled[0] & ~whole).any()


@pytest.mark.parametrize("k", [2, 4, 5])
def test_other_numbers_of_fixed_contacts(box, k: int) -> None:  # type: ignore[no-untyped-def]
    """2, 4 and 5 fixed contacts (null spaces of dimension 2, 8 and 11): the program's
    verdicts; what the kernel cannot decide (a rank-deficient balance, t* = -inf) it leaves to
    clarabel."""
    v, n, c, rho = box
    idx = np.random.default_rng(1).choice(len(v), k, replace=False)
    fixed = contact_basis(v[idx], n[idx], c, rho, False)
    _check_against_the_program(fixed, contact_basis(v, n, c, rho, False))


@pytest.mark.parametrize("name", ["cylinder546", "torus1225"])
def test_pooled_directions_reject_as_the_program(name: str) -> None:
    """The directions of earlier rejections, tried first on each candidate: on every vertex
    they reject many without a Newton step (a test that fails if the path is never taken),
    each such candidate has clarabel's t* at most tol.conic (off the band), and deciding the
    candidates one call each (no pool) gives the same verdicts."""
    v, n, c, rho = _frame(OBJECTS[name])
    idx = _pick(v, n, c, rho, np.random.default_rng(23))
    fixed = contact_basis(v[idx], n[idx], c, rho, False)
    cands = contact_basis(v, n, c, rho, False)
    status, value, _, used = _conic_kernels.decide_steps(fixed, cands, MU, LEVEL)
    pooled = np.flatnonzero((status == _conic_kernels.REJECT) & (used == 0))
    assert len(pooled) > 10
    assert np.all(value[pooled] <= LEVEL)
    t, _ = coulomb_margins(fixed, cands[pooled], MU, 0.0)
    assert np.all(t <= LEVEL + 1e-6)
    sample = np.random.default_rng(0).choice(len(cands), 60, replace=False)
    alone = np.array(
        [int(_conic_kernels.decide(fixed, cands[i : i + 1], MU, LEVEL)[0][0]) for i in sample]
    )
    both = (status[sample] != _conic_kernels.UNDECIDED) & (alone != _conic_kernels.UNDECIDED)
    assert both.sum() > 50
    assert np.array_equal(alone[both], status[sample][both])


def test_the_newton_step_s_multipliers_are_their_numpy_formula(torus) -> None:  # type: ignore[no-untyped-def]
    """The compiled bound from the Newton step's multipliers (the barrier's gradient in f
    predicted at the full step, its least squares on A^T, then the better of y and -y)
    against the same formula in numpy on a torus grasp, at random strictly feasible cone
    arguments and steps; and the barrier rejections it serves agree with clarabel."""
    v, n, c, rho = torus
    idx = _pick(v, n, c, rho, np.random.default_rng(29))
    fixed = contact_basis(v[idx], n[idx], c, rho, False)
    cand = contact_basis(v[:1], n[:1], c, rho, False)
    cols = np.concatenate([fixed, cand])  # (4, 3, 6)
    a_mat = np.zeros((7, 12))
    a_mat[:6] = cols.transpose(2, 0, 1).reshape(6, 12)
    a_mat[6, 0::3] = 1.0
    qmat, rmat, work = np.zeros((12, 12)), np.zeros((7, 7)), np.zeros((12, 7))
    f0, null = np.zeros(12), np.zeros((12, 5))
    assert _conic_kernels.null_space(a_mat, qmat, rmat, work, f0, null)
    rng = np.random.default_rng(31)
    for _ in range(5):
        b = rng.normal(size=(4, 2))
        a = np.linalg.norm(b, axis=1) + rng.uniform(0.1, 1.0, 4)
        abx = np.column_stack([a, b])
        dab = 0.1 * rng.normal(size=(4, 3))
        gf, nu = np.zeros(12), np.zeros(7)
        got = _conic_kernels._predicted_bound(a_mat, qmat, rmat, abx, dab, gf, nu, 4, MU)
        det = abx[:, 0] ** 2 - (abx[:, 1:] ** 2).sum(axis=1)
        g = 2.0 * abx / det[:, None] * np.array([-1.0, 1.0, 1.0])
        pred = np.array(
            [g[i] + (-2.0 / det[i] * np.diag([1.0, -1.0, -1.0]) + np.outer(g[i], g[i])) @ dab[i]
             for i in range(4)]
        )  # fmt: skip
        pred[:, 0] *= MU
        y = np.linalg.lstsq(a_mat.T, pred.reshape(-1), rcond=None)[0][:6]
        want = min(_bound(cols, y, MU), _bound(cols, -y, MU))
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12)
    cands = contact_basis(v, n, c, rho, False)
    status, value, _, used = _conic_kernels.decide_steps(fixed, cands, MU, LEVEL)
    barrier = np.flatnonzero((status == _conic_kernels.REJECT) & (used > 0))
    assert len(barrier) > 0
    assert np.all(value[barrier] <= LEVEL)
    t, _ = coulomb_margins(fixed, cands[barrier], MU, 0.0)
    assert np.all(t <= LEVEL + 1e-6)
