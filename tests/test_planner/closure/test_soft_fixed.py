"""Soft fixed contacts already force closure under the elliptic law: the proof (a spanning
cover of the inscribed prisms' corners) and the certificates of every candidate, against the
conic programs (clarabel) and rechecked from the raw contacts and in numpy."""

from __future__ import annotations

import numpy as np
import pytest

from planner import nth_finger, verify_coulomb_certificate
from planner.closure import nth_finger as nth_finger_module
from planner.closure.coulomb import contact_basis, coulomb_margins
from planner.closure.soft_fixed import (
    FINE_ANGLES,
    FINE_EDGES,
    _corner_proof,
    inscribed_corners,
    soft_fixed_proof,
)
from planner.config import DEFAULT_TOLERANCES
from planner.geometry.objects import box602

MU = 0.5
GAMMA = 0.005
LEVEL = DEFAULT_TOLERANCES.conic


@pytest.fixture(scope="module")
def box():  # type: ignore[no-untyped-def]
    mesh = box602()
    v, n = np.asarray(mesh.vertices), np.asarray(mesh.vertex_normals)
    c = np.asarray(mesh.center_mass)
    return v, n, c, float(np.max(np.linalg.norm(v - c, axis=1)))


def _triples(box, want: bool, count: int) -> list[np.ndarray]:  # type: ignore[no-untyped-def]
    """``count`` seeded box602 contact triples of rank 6 whose soft proof is (``want``) or is
    not found."""
    v, n, c, rho = box
    rng = np.random.default_rng(5)
    out: list[np.ndarray] = []
    while len(out) < count:
        idx = rng.choice(len(v), 3, replace=False)
        basis = contact_basis(v[idx], n[idx], c, rho, True)
        if np.linalg.matrix_rank(basis.reshape(-1, 6)) < 6:
            continue
        if (soft_fixed_proof(basis, MU, 8, GAMMA / rho, DEFAULT_TOLERANCES) is not None) == want:
            out.append(idx)
    return out


def test_corners_lie_on_the_ellipse() -> None:
    """Every corner has f_n = 1 and ||(f_t / mu, tau' / gamma')|| = 1."""
    gp = 0.05
    corners = inscribed_corners(MU, 8, gp)
    assert corners.shape == (48, 4) and np.all(corners[:, 0] == 1.0)
    radius = np.hypot(np.hypot(corners[:, 1], corners[:, 2]) / MU, corners[:, 3] / gp)
    assert np.allclose(radius, 1.0, atol=1e-12)


def test_proof_and_certificates_match_the_conic_programs(box, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Where the proof is found: nth_finger takes the shortcut (coulomb_test raises here),
    every candidate feasible with FIXED_FORCE_CLOSURE, as clarabel's margins say (t* > level
    off the band); every certificate rechecked in numpy (G f = 0 to 1e-12, every slack > 0,
    total normal force 1) and one in 25 by verify_coulomb_certificate."""
    v, n, c, rho = box
    gp = GAMMA / rho

    def no_test(*args: object, **kwargs: object) -> None:
        raise AssertionError("coulomb_test ran")

    monkeypatch.setattr(nth_finger_module, "coulomb_test", no_test)
    kw = {"center": c, "torque_scale": rho, "torsional_friction": GAMMA}
    for idx in _triples(box, True, 2):
        res = nth_finger(v[idx], n[idx], v, n, friction_model="coulomb", **kw)
        assert res.feasible.all() and res.fixed_force_closure and res.uncertified == 0
        assert np.all(res.decided_by == 4)  # DecidedBy.FIXED_FORCE_CLOSURE
        t, _ = coulomb_margins(
            contact_basis(v[idx], n[idx], c, rho, True), contact_basis(v, n, c, rho, True),
            MU, gp,
        )  # fmt: skip
        assert np.all(t[np.abs(t) > 1e-6] > LEVEL)
        forces = res.coulomb_forces
        assert forces is not None
        fixed = contact_basis(v[idx], n[idx], c, rho, True)
        cand = contact_basis(v, n, c, rho, True)
        net = np.einsum("ukd,kdi->ui", forces[:, :3], fixed)
        net += np.einsum("ud,udi->ui", forces[:, 3], cand)
        assert np.abs(net).max() < 1e-12
        tang = np.concatenate([forces[..., 1:3], (MU / gp) * forces[..., 3:4]], axis=2)
        assert (MU * forces[..., 0] - np.linalg.norm(tang, axis=2)).min() > 0
        assert np.allclose(forces[..., 0].sum(axis=1), 1.0)
        for i in range(0, len(v), 25):
            cert = res.coulomb_certificate(i)
            assert cert is not None
            pts, nrm = np.vstack([v[idx], v[i]]), np.vstack([n[idx], n[i]])
            check = verify_coulomb_certificate(
                cert, pts, nrm, friction=MU, torsional_friction=GAMMA, center=c,
                torque_scale=rho,
            )  # fmt: skip
            assert check.valid, check.reasons


def test_the_finer_corners_prove_what_the_first_miss(box, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Triples whose first corners give no proof but the finer ones do: the proof holds the
    fine corners (on the ellipse too), and nth_finger takes the shortcut (coulomb_test raises
    here) with every candidate feasible as clarabel's margins say and every certificate's
    forces rechecked in numpy (balanced to 1e-12, every slack > 0)."""
    v, n, c, rho = box
    gp = GAMMA / rho
    rng = np.random.default_rng(5)
    found: list[np.ndarray] = []
    for _ in range(300):  # 2 in the first 38 of this seed
        if len(found) == 2:
            break
        idx = rng.choice(len(v), 3, replace=False)
        basis = contact_basis(v[idx], n[idx], c, rho, True)
        if np.linalg.matrix_rank(basis.reshape(-1, 6)) < 6:
            continue
        if _corner_proof(basis, inscribed_corners(MU, 8, gp), DEFAULT_TOLERANCES) is not None:
            continue
        proof = soft_fixed_proof(basis, MU, 8, gp, DEFAULT_TOLERANCES)
        if proof is not None:
            assert proof.corners.shape == (2 * FINE_EDGES * len(FINE_ANGLES), 4)
            radius = np.hypot(np.hypot(proof.corners[:, 1], proof.corners[:, 2]) / MU,
                              proof.corners[:, 3] / gp)  # fmt: skip
            assert np.allclose(radius, 1.0, atol=1e-12)
            found.append(idx)
    assert len(found) == 2

    def no_test(*args: object, **kwargs: object) -> None:
        raise AssertionError("coulomb_test ran")

    monkeypatch.setattr(nth_finger_module, "coulomb_test", no_test)
    cand = contact_basis(v, n, c, rho, True)
    for idx in found:
        res = nth_finger(
            v[idx], n[idx], v, n, center=c, torque_scale=rho, torsional_friction=GAMMA,
            friction_model="coulomb",
        )  # fmt: skip
        assert res.feasible.all() and np.all(res.decided_by == 4)
        fixed = contact_basis(v[idx], n[idx], c, rho, True)
        t, _ = coulomb_margins(fixed, cand[::7], MU, gp)
        assert np.all(t[np.abs(t) > 1e-6] > LEVEL)
        forces = res.coulomb_forces
        assert forces is not None
        net = np.einsum("ukd,kdi->ui", forces[:, :3], fixed)
        net += np.einsum("ud,udi->ui", forces[:, 3], cand)
        assert np.abs(net).max() < 1e-12
        tang = np.concatenate([forces[..., 1:3], (MU / gp) * forces[..., 3:4]], axis=2)
        assert (MU * forces[..., 0] - np.linalg.norm(tang, axis=2)).min() > 0


def test_no_proof_takes_the_usual_test(box) -> None:  # type: ignore[no-untyped-def]
    """Where the proof is not found, the usual test decides (no FIXED_FORCE_CLOSURE code)."""
    v, n, c, rho = box
    for idx in _triples(box, False, 2):
        res = nth_finger(
            v[idx], n[idx], v, n, center=c, torque_scale=rho, torsional_friction=GAMMA,
            friction_model="coulomb",
        )  # fmt: skip
        assert not np.any(res.decided_by == 4)
