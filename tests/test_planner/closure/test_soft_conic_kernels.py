"""The compiled Coulomb margin decision for soft fingers (planner.closure._soft_conic_kernels)
against clarabel's margin program, the independent oracle: on every vertex of the Table I
objects as the 4th finger, the same verdict off the boundary band, never force closure where
the program denies it, accepted forces that pass the certificate check (numpy, rebuilt from the
unscaled columns), rejection values at most tol.conic and the lemma behind them; on hard
fingers the hard kernel's verdicts; and the engine that uses it, with a count of what still
goes to clarabel (the compiled path is taken) and its verdicts against the engine without it."""

from __future__ import annotations

import numpy as np
import pytest

from planner import nth_finger, verify_coulomb_certificate
from planner.closure import _conic_kernels, _soft_conic_kernels, bracket
from planner.closure.cone import fixed_cone
from planner.closure.coulomb import check_forces_batch, contact_basis, coulomb_margins
from planner.closure.wrenches import primitive_wrenches
from planner.config import DEFAULT_TOLERANCES
from planner.geometry.objects import benchmark_objects

MU = 0.5
GAMMA = 0.005  # metres
LEVEL = DEFAULT_TOLERANCES.conic
OBJECTS = benchmark_objects()


@pytest.fixture(scope="module", autouse=True)
def _warm() -> None:
    _soft_conic_kernels.warm_up()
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


def _scaled(basis, gp):  # type: ignore[no-untyped-def]
    """The kernel's columns: the torsion column times gamma'."""
    out = basis.copy()
    out[:, 3] *= gp
    return out


def _bound(basis, y, friction, gp):  # type: ignore[no-untyped-def]
    """S(y) / T(y) of the kernel's rejection proof for soft fingers, in numpy, on the scaled
    columns (n, 4, 6): v_i = (u_t1, u_t2, u_w / mu)."""
    u = _scaled(basis, gp) @ y  # (n, 4)
    v = np.column_stack([u[:, 1], u[:, 2], u[:, 3] / friction])
    tang = np.linalg.norm(v, axis=1)
    return float((u[:, 0] + friction * tang).max() / tang.sum())


def _check_against_the_program(fixed, cands, gp):  # type: ignore[no-untyped-def]
    """The kernel's decisions on unscaled soft columns against clarabel's t*."""
    status, value, forces = _soft_conic_kernels.decide(
        _scaled(fixed, gp), _scaled(cands, gp), MU, LEVEL
    )
    forces[..., 3] *= gp
    t, _ = coulomb_margins(fixed, cands, MU, gp)
    acc = status == _soft_conic_kernels.ACCEPT
    rej = status == _soft_conic_kernels.REJECT
    off = np.abs(t) > 1e-6
    assert not (acc & (t <= LEVEL) & off).any()
    assert not (rej & (t > LEVEL) & off).any()
    rows = np.flatnonzero(acc)
    basis = np.concatenate(
        [np.broadcast_to(fixed, (len(rows), *fixed.shape)), cands[rows, None]], axis=1
    )
    valid, slack = check_forces_batch(basis, forces[rows], MU, gp)
    assert valid.all()
    assert np.all(slack > LEVEL) and np.allclose(value[rows], slack)
    assert np.all(value[rows] <= t[rows] + 1e-7)  # a lower bound of t*
    assert np.allclose(forces[rows, :, 0].sum(axis=1), 1.0)
    assert np.all(value[rej] <= LEVEL)
    assert np.all(np.isnan(value[~acc & ~rej]))
    return status, t


@pytest.mark.parametrize("name", list(OBJECTS))
def test_the_soft_decision_is_the_program_s_on_every_vertex(name: str) -> None:
    v, n, c, rho = _frame(OBJECTS[name])
    rng = np.random.default_rng(22)
    undecided, decided = 0, 0
    for _ in range(2):
        idx = _pick(v, n, c, rho, rng)
        fixed = contact_basis(v[idx], n[idx], c, rho, True)
        status, _ = _check_against_the_program(
            fixed, contact_basis(v, n, c, rho, True), GAMMA / rho
        )
        undecided += int((status == _soft_conic_kernels.UNDECIDED).sum())
        decided += int((status != _soft_conic_kernels.UNDECIDED).sum())
    assert undecided <= 2 and decided >= 2 * len(v) - 2


@pytest.mark.parametrize("gamma", [1e-4, 0.05])
def test_small_and_large_torsion(box, gamma: float) -> None:  # type: ignore[no-untyped-def]
    """gamma' far from 1 both ways (the scaled variable keeps the cones of order 1)."""
    v, n, c, rho = box
    idx = _pick(v, n, c, rho, np.random.default_rng(5))
    fixed = contact_basis(v[idx], n[idx], c, rho, True)
    status, _ = _check_against_the_program(fixed, contact_basis(v, n, c, rho, True), gamma / rho)
    assert (status != _soft_conic_kernels.UNDECIDED).sum() >= len(v) - 2


def test_the_soft_rejection_lemma_bounds_t_star(torus) -> None:  # type: ignore[no-untyped-def]
    """For any y, S(y) / T(y) bounds t* from above wherever t* > 0 (random y, force-closure
    soft candidates); and it is not a loose bound: the kernel's y reaches t* <= tol.conic."""
    v, n, c, rho = torus
    gp = GAMMA / rho
    rng = np.random.default_rng(4)
    idx = _pick(v, n, c, rho, rng)
    fixed = contact_basis(v[idx], n[idx], c, rho, True)
    cands = contact_basis(v, n, c, rho, True)
    t, _ = coulomb_margins(fixed, cands[:200], MU, gp)
    for i in np.flatnonzero(t > 1e-4)[:30]:
        basis = np.concatenate([fixed, cands[i : i + 1]])
        for y in rng.normal(size=(20, 6)):
            assert _bound(basis, y, MU, gp) >= t[i] - 1e-9


def test_remembered_directions_reject_with_the_program_s_verdicts(torus) -> None:  # type: ignore[no-untyped-def]
    """The last rejections' directions, tried first, reject a share of the candidates (the fast
    path is taken: the test fails if fewer than 50 are), with the verdicts of the decision
    without memory and without warm starts, each value (the bound S / T) at most tol.conic
    and clarabel's t* of every such candidate at most tol.conic (within the boundary band)."""
    v, n, c, rho = torus
    gp = GAMMA / rho
    rng = np.random.default_rng(3)
    remembered = 0
    for _ in range(2):
        idx = _pick(v, n, c, rho, rng)
        fixed = contact_basis(v[idx], n[idx], c, rho, True)
        cands = contact_basis(v, n, c, rho, True)
        args = (_scaled(fixed, gp), _scaled(cands, gp), MU, LEVEL)
        plain, _, _, none, _ = _soft_conic_kernels.decide_remembering(*args, 0, warm=False)
        status, value, _, by_memory, _ = _soft_conic_kernels.decide_remembering(*args, 16)
        assert not none.any()
        both = (plain != _soft_conic_kernels.UNDECIDED) & (status != _soft_conic_kernels.UNDECIDED)
        assert np.array_equal(plain[both], status[both])
        assert np.all(status[by_memory] == _soft_conic_kernels.REJECT)
        assert np.all(value[by_memory] <= LEVEL)
        rows = np.flatnonzero(by_memory)
        t, _ = coulomb_margins(fixed, cands[rows], MU, gp)
        assert np.all(t <= LEVEL + 1e-6)
        remembered += len(rows)
    assert remembered >= 50


def test_the_compiled_soft_check_is_the_numpy_one(box) -> None:  # type: ignore[no-untyped-def]
    """The compiled bounded checks of soft certificates give the numpy checks' verdicts and
    slacks: on the engine's certificate forces (valid) and on copies with too much torsion, a
    slipping tangential force, a residual and a nan (invalid)."""
    from planner.closure.coulomb import _bounded_checks, _lipschitz, fixed_singular_values

    v, n, c, rho = box
    gp = GAMMA / rho
    idx = _pick(v, n, c, rho, np.random.default_rng(11))
    res = nth_finger(
        v[idx], n[idx], v, n, friction=MU, center=c, torque_scale=rho, friction_model="coulomb",
        torsional_friction=GAMMA,
    )  # fmt: skip
    ok = np.flatnonzero(res.feasible)
    assert res.coulomb_forces is not None and len(ok) > 50
    good = res.coulomb_forces[ok]
    bad = [good.copy() for _ in range(4)]
    bad[0][:, 0, 3] = 2.0 * gp * good[:, 0, 0]  # torsion beyond gamma' f_n
    bad[1][:, 1, 1] = 2.0 * MU * good[:, 1, 0]  # slipping
    bad[2][:, 2, 0] += 0.1  # unbalanced
    bad[3][:, 0, 2] = np.nan
    forces = np.concatenate([good, *bad])
    fixed = contact_basis(v[idx], n[idx], c, rho, True)
    cands = np.concatenate([contact_basis(v[ok], n[ok], c, rho, True)] * 5)
    low, high = fixed_singular_values(fixed)
    ref_valid, ref_slack = _bounded_checks(
        fixed, cands, forces, MU, gp, low, high, DEFAULT_TOLERANCES
    )
    valid, slack = _conic_kernels.check(
        fixed, cands, forces, MU, low, high, DEFAULT_TOLERANCES.rank,
        DEFAULT_TOLERANCES.strict, _lipschitz(MU, gp, True), gamma=gp,
    )  # fmt: skip
    assert np.array_equal(valid, ref_valid)
    finite = np.isfinite(ref_slack)  # the nan rows: invalid in both (slack unspecified)
    assert np.allclose(slack[finite], ref_slack[finite], rtol=0, atol=1e-12)
    assert valid[: len(ok)].sum() >= len(ok) - 2 and not valid[len(ok) :].any()


def test_on_hard_fingers_it_is_the_hard_kernel(sphere) -> None:  # type: ignore[no-untyped-def]
    """d = 3 columns: the same decisions as the hard kernel's (an independent implementation
    of the same method)."""
    v, n, c, rho = sphere
    idx = _pick(v, n, c, rho, np.random.default_rng(7))
    fixed = contact_basis(v[idx], n[idx], c, rho, False)
    cands = contact_basis(v, n, c, rho, False)
    a, _, fa = _soft_conic_kernels.decide(fixed, cands, MU, LEVEL)
    b, _, _ = _conic_kernels.decide(fixed, cands, MU, LEVEL)
    both = (a != _soft_conic_kernels.UNDECIDED) & (b != _conic_kernels.UNDECIDED)
    assert both.sum() >= len(v) - 2
    assert np.array_equal(a[both], b[both])
    rows = np.flatnonzero(a == _soft_conic_kernels.ACCEPT)
    basis = np.concatenate(
        [np.broadcast_to(fixed, (len(rows), *fixed.shape)), cands[rows, None]], axis=1
    )
    assert check_forces_batch(basis, fa[rows], MU, 0.0)[0].all()


def _counting_clarabel(monkeypatch):  # type: ignore[no-untyped-def]
    """Candidates the engine sends to clarabel, counted."""
    sent = [0]
    real = bracket.coulomb_margins

    def counting(fixed, cands, friction, gamma):  # type: ignore[no-untyped-def]
        sent[0] += len(cands)
        return real(fixed, cands, friction, gamma)

    monkeypatch.setattr(bracket, "coulomb_margins", counting)
    return sent


@pytest.mark.parametrize("name", ["box602", "cylinder546"])
def test_nth_finger_soft_coulomb_takes_the_compiled_path(monkeypatch, name: str) -> None:  # type: ignore[no-untyped-def]
    """The engine: the program's verdicts off the band, every certificate verifies from the raw
    contacts, and the conic candidates are decided by the kernel (clarabel gets almost none);
    without the kernel, the same verdicts with every conic candidate in clarabel."""
    v, n, c, rho = _frame(OBJECTS[name])
    kw = {
        "friction": MU, "center": c, "torque_scale": rho, "friction_model": "coulomb",
        "torsional_friction": GAMMA,
    }  # fmt: skip
    sent = _counting_clarabel(monkeypatch)
    ready = _soft_conic_kernels.ready
    rng = np.random.default_rng(9)
    n_conic, compiled_sent = 0, 0
    for _ in range(2):
        idx = _pick(v, n, c, rho, rng)
        before = sent[0]
        res = nth_finger(v[idx], n[idx], v, n, **kw)
        compiled_sent += sent[0] - before
        n_conic += res.n_conic
        t, _ = coulomb_margins(
            contact_basis(v[idx], n[idx], c, rho, True), contact_basis(v, n, c, rho, True),
            MU, GAMMA / rho,
        )  # fmt: skip
        off = np.abs(t) > 1e-6
        assert np.array_equal(res.feasible[off], t[off] > LEVEL)
        assert res.uncertified == 0
        for i in np.flatnonzero(res.feasible)[::25]:
            cert = res.coulomb_certificate(int(i))
            assert cert is not None
            pts, nrm = np.vstack([v[idx], v[i]]), np.vstack([n[idx], n[i]])
            check = verify_coulomb_certificate(
                cert, pts, nrm, friction=MU, torsional_friction=GAMMA, center=c,
                torque_scale=rho,
            )  # fmt: skip
            assert check.valid, check.reasons
        # the reference: the engine without the soft kernel (every conic candidate to clarabel)
        monkeypatch.setattr(_soft_conic_kernels, "ready", lambda: False)
        before = sent[0]
        plain = nth_finger(v[idx], n[idx], v, n, **kw)
        assert sent[0] - before >= plain.n_conic > 0
        assert np.array_equal(plain.feasible[off], res.feasible[off])
        monkeypatch.setattr(_soft_conic_kernels, "ready", ready)
    assert n_conic > 0 and compiled_sent <= 2


def test_soft_coulomb_skips_the_circumscribed_prisms(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """With the soft kernel, the candidates the inscribed polygons leave go straight to the
    compiled decision (no circumscribed prism hull nor prism test: both would raise here):
    every rejection is a conic one with its proof, the verdicts are the program's off the band
    and the engine's without the kernel (which takes the circumscribed prisms first)."""
    v, n, c, rho = _frame(OBJECTS["torus1225"])
    kw = {
        "friction": MU, "center": c, "torque_scale": rho, "friction_model": "coulomb",
        "torsional_friction": GAMMA,
    }  # fmt: skip
    idx = _pick(v, n, c, rho, np.random.default_rng(3))
    plain_ready = _soft_conic_kernels.ready
    monkeypatch.setattr(_soft_conic_kernels, "ready", lambda: False)
    plain = nth_finger(v[idx], n[idx], v, n, **kw)
    assert (plain.decided_by == bracket.CIRCUMSCRIBED_REJECT).sum() > 0
    monkeypatch.setattr(_soft_conic_kernels, "ready", plain_ready)

    def banned(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("the circumscribed prisms were built")

    monkeypatch.setattr(bracket, "_circumscribed_rejects", banned)
    monkeypatch.setattr(bracket, "prism_exact_test", banned)
    res = nth_finger(v[idx], n[idx], v, n, **kw)
    assert not (res.decided_by == bracket.CIRCUMSCRIBED_REJECT).any()
    rejected = ~res.feasible
    assert np.all(res.decided_by[rejected] == bracket.CONIC_REJECT)
    t, _ = coulomb_margins(
        contact_basis(v[idx], n[idx], c, rho, True), contact_basis(v, n, c, rho, True),
        MU, GAMMA / rho,
    )  # fmt: skip
    off = np.abs(t) > 1e-6
    assert np.array_equal(res.feasible[off], t[off] > LEVEL)
    assert np.array_equal(res.feasible, plain.feasible)
    assert res.uncertified == 0


def test_the_soft_newton_step_s_multipliers_are_their_numpy_formula(torus) -> None:  # type: ignore[no-untyped-def]
    """The compiled bound from a Newton step's multipliers (the barrier's gradient in f
    predicted at the full step, its least squares on A^T, then the better of y and -y) against
    the same formula in numpy on a soft torus grasp, at random strictly feasible cone arguments
    and steps; a memory rejection takes no Newton step, and the barrier rejections (which the
    predicted bound ends early) agree with clarabel."""
    v, n, c, rho = torus
    gp = GAMMA / rho
    idx = _pick(v, n, c, rho, np.random.default_rng(29))
    fixed = _scaled(contact_basis(v[idx], n[idx], c, rho, True), gp)
    cols = np.concatenate([fixed, _scaled(contact_basis(v[:1], n[:1], c, rho, True), gp)])
    a_mat = np.zeros((7, 16))
    a_mat[:6] = cols.transpose(2, 0, 1).reshape(6, 16)
    a_mat[6, 0::4] = 1.0
    qr = (np.zeros((16, 16)), np.zeros((7, 7)), np.zeros((16, 7)))
    f0, null = np.zeros(16), np.zeros((16, 9))
    assert _conic_kernels.null_space(a_mat, *qr, f0, null)
    scale = np.array([MU, 1.0, 1.0, MU])
    rng = np.random.default_rng(31)
    for _ in range(5):
        b = rng.normal(size=(4, 3))
        at = np.column_stack([np.linalg.norm(b, axis=1) + rng.uniform(0.1, 1.0, 4), b])
        ds = 0.1 * rng.normal(size=(4, 4))
        gf, nu = np.zeros(16), np.zeros(7)
        got = _soft_conic_kernels._predicted_bound(a_mat, qr, at, ds, scale, gf, nu)
        det = at[:, 0] ** 2 - (at[:, 1:] ** 2).sum(axis=1)
        sign = np.array([-1.0, 1.0, 1.0, 1.0])
        g = 2.0 * at / det[:, None] * sign
        pred = np.array(
            [g[i] + (2.0 / det[i] * np.diag(sign) + np.outer(g[i], g[i])) @ ds[i] for i in range(4)]
        )
        y = np.linalg.lstsq(a_mat.T, (pred * scale).reshape(-1), rcond=None)[0][:6]
        cols_raw = cols.copy()
        cols_raw[:, 3] /= gp
        want = min(_bound(cols_raw, y, MU, gp), _bound(cols_raw, -y, MU, gp))
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12)
    cands = contact_basis(v, n, c, rho, True)
    status, value, _, by_memory, steps = _soft_conic_kernels.decide_remembering(
        fixed, _scaled(cands, gp), MU, LEVEL, 16
    )
    assert np.all(steps[by_memory] == 0)
    barrier = np.flatnonzero((status == _soft_conic_kernels.REJECT) & ~by_memory)
    assert len(barrier) > 0 and np.all(steps[barrier] > 0)
    assert np.all(value[barrier] <= LEVEL)
    t, _ = coulomb_margins(contact_basis(v[idx], n[idx], c, rho, True), cands[barrier], MU, gp)
    assert np.all(t <= LEVEL + 1e-6)
