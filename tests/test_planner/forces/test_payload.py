"""Payload and grip force (issue 24): the antipodal pair by hand, the fast block programs
against the one-direction-at-a-time references, the default directions, bad input."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest

from planner import ForceOptions, ForceStatus, InputError, Load, grip_force, payload, verify_forces

MU = 0.5
G = 9.81
U = 10.0
PAIR = np.array([[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0]])
PAIR_N = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
CVXPY = ForceOptions(backend="cvxpy")


def pair_payload(d: np.ndarray) -> float:
    """The antipodal pair along x (Coulomb): gravity along unit ``d`` is held by the lower
    finger pushing ``m g |d_x|`` more than the other, and the tangential ``m g |d_perp|``
    shared equally (the torques force it), each within ``mu`` times the smaller normal force:
    ``m = U / (g (|d_x| + |d_perp| / (2 mu)))``."""
    dx, dp = abs(d[0]), math.hypot(d[1], d[2])
    return U / (G * (dx + dp / (2 * MU)))


@pytest.mark.parametrize("options", [None, CVXPY], ids=["clarabel", "cvxpy"])
def test_the_antipodal_pair_holds_by_hand(options: Any) -> None:
    along, across = [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]
    p = payload(PAIR, PAIR_N, max_force=U, directions=[along, across], options=options)
    assert p.status is ForceStatus.OPTIMAL
    np.testing.assert_allclose(p.masses_kg, [U / G, 2 * MU * U / G], rtol=1e-6)
    assert p.worst == 0 and p.mass_kg == p.masses_kg[0]


def test_the_default_directions_are_the_cube_s_26_and_the_worst_is_an_edge() -> None:
    p = payload(PAIR, PAIR_N, max_force=U)
    cube = [d for d in itertools.product((-1, 0, 1), repeat=3) if any(d)]
    np.testing.assert_allclose(p.directions, np.array(cube) / np.linalg.norm(cube, axis=1)[:, None])
    np.testing.assert_allclose(p.masses_kg, [pair_payload(d) for d in p.directions], rtol=1e-6)
    # the minimum, U / (sqrt(2) g), is at the edges with an x component
    np.testing.assert_allclose(p.mass_kg, U / (math.sqrt(2) * G), rtol=1e-6)
    assert abs(p.worst_direction[0]) == pytest.approx(math.sqrt(0.5))
    # each direction's forces hold its mass within the bound (the numpy re-check)
    for j in (0, p.worst, 25):
        np.testing.assert_array_less(-(p.forces[j] * PAIR_N).sum(axis=1), U * (1 + 1e-6))
        assert np.allclose(
            p.forces[j].sum(axis=0), -p.masses_kg[j] * G * p.directions[j], atol=1e-7
        )


@pytest.mark.parametrize("model", ["coulomb", "linearized"])
def test_payload_fast_blocks_agree_with_the_reference(model: str) -> None:
    rng = np.random.default_rng(7)
    u = rng.normal(size=(4, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    kw: dict[str, Any] = {
        "max_force": [8.0, 10.0, 12.0, 9.0],
        "friction_model": model,
        "center": [0.0, 0.0, 0.0],
    }
    fast = payload(0.05 * u, u, **kw)
    ref = payload(0.05 * u, u, options=CVXPY, **kw)
    assert fast.status is ref.status is ForceStatus.OPTIMAL
    # (zero payloads come back as ~1e-8 kg from either solver)
    np.testing.assert_allclose(fast.masses_kg, ref.masses_kg, rtol=1e-5, atol=1e-6)
    assert 0 < fast.masses_kg.max() and fast.mass_kg <= 1e-6


@pytest.mark.parametrize("options", [None, CVXPY], ids=["clarabel", "cvxpy"])
def test_the_grip_force_of_the_pair_by_hand(options: Any) -> None:
    m = 0.3
    g = grip_force(PAIR, PAIR_N, load=Load(m), options=options)
    assert g.feasible and g.status is ForceStatus.OPTIMAL
    # per direction: the lower finger presses m g (|d_x| + |d_perp| / (2 mu))
    expect = [m * G * U / (G * pair_payload(d)) for d in g.directions]
    np.testing.assert_allclose(g.needed, expect, rtol=1e-6)
    assert g.force == pytest.approx(math.sqrt(2) * m * G, rel=1e-6)
    # the grip force is the least max_force with which the payload is at least m
    p = payload(PAIR, PAIR_N, max_force=g.force)
    assert p.mass_kg == pytest.approx(m, rel=1e-5)


def test_a_direction_that_cannot_be_held_is_named_with_its_certificate() -> None:
    g = grip_force(PAIR, PAIR_N, load=Load(0.3), friction=0.0)
    assert not g.feasible and g.status is ForceStatus.INFEASIBLE and g.force is None
    # frictionless fingers along x hold only gravity along x
    np.testing.assert_array_equal(g.holds, np.abs(g.directions[:, 0]) == 1.0)
    j = int(np.argmin(g.holds))
    cert = g.certificates[j]
    assert cert is not None and cert.gap < 0
    # the certificate is that direction's contact_forces one, and it verifies
    from planner import contact_forces

    load = Load(0.3, gravity=tuple(G * g.directions[j]))
    r = contact_forces(PAIR, PAIR_N, load=load, friction=0.0)
    assert verify_forces(PAIR, PAIR_N, r, load=load, friction=0.0).valid
    np.testing.assert_allclose(r.certificate.direction, cert.direction)  # type: ignore[union-attr]


def test_a_solver_stopped_early_is_a_solver_error() -> None:
    p = payload(PAIR, PAIR_N, max_force=U, options=ForceOptions(max_iter=1))
    assert p.status is ForceStatus.SOLVER_ERROR and p.message
    g = grip_force(PAIR, PAIR_N, load=Load(0.3), options=ForceOptions(max_iter=1))
    assert g.status is ForceStatus.SOLVER_ERROR and not g.feasible and g.force is None


def test_the_documents_are_plain() -> None:
    import json

    json.dumps(payload(PAIR, PAIR_N, max_force=U).to_dict(), allow_nan=False)
    json.dumps(grip_force(PAIR, PAIR_N, load=Load(0.3)).to_dict(), allow_nan=False)


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"max_force": None}, "max_force"),
        ({"max_force": 0.0}, "max_force"),
        ({"directions": [[0.0, 0.0, 0.0]]}, "directions"),
        ({"directions": [[1.0, 0.0]]}, "directions"),
        ({"gravity": -9.81}, "gravity"),
    ],
)
def test_bad_payload_input_names_the_field(kw: dict[str, Any], field: str) -> None:
    with pytest.raises(InputError, match=f"^{field}: expected"):
        payload(PAIR, PAIR_N, **{"max_force": U, **kw})


def test_bad_grip_input_names_the_field() -> None:
    with pytest.raises(InputError, match=r"^load: expected"):
        grip_force(PAIR, PAIR_N, load=3.0)  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"^directions: expected"):
        grip_force(PAIR, PAIR_N, load=Load(1.0), directions=[[np.nan, 0.0, 1.0]])


@pytest.mark.parametrize(
    "physics",
    [
        {"friction_model": "coulomb"},
        {"friction_model": "linearized", "torsional_friction": 0.003},
        {"friction_model": "coulomb", "torsional_friction": 0.003},
    ],
)
def test_the_re_check_of_all_directions_at_once_is_the_one_by_one_check(physics: Any) -> None:
    """``check_answers`` (every direction of a payload in one pass) flags exactly the answers
    ``check_answer`` flags, on seeded corruptions of a solved payload's forces."""
    from planner.forces.arguments import checked_contacts
    from planner.forces.check import check_answer, check_answers

    rng = np.random.default_rng(3)
    u = rng.normal(size=(4, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    pts, nrm = 0.05 * u, u
    p = payload(pts, nrm, max_force=U, **physics)
    assert p.status is ForceStatus.OPTIMAL
    contacts = checked_contacts(
        pts,
        nrm,
        friction=0.5,
        friction_model=physics["friction_model"],
        cone_edges=8,
        torsional_friction=physics.get("torsional_friction", 0.0),
        center=None,
        max_force=U,
        options=None,
    )
    w = np.concatenate([p.masses_kg[:, None] * G * p.directions, np.zeros((26, 3))], axis=1)
    assert check_answers(contacts, w, p.forces, p.torsion, floor=U) == (-1, ())
    for trial in range(12):
        forces, torsion = p.forces.copy(), p.torsion.copy()
        j = int(rng.integers(26))
        kind = trial % 4
        if kind == 0:
            forces[j, 0] += 0.5  # out of balance
        elif kind == 1:
            forces[j] *= 1.5  # over max_force, and out of balance
        elif kind == 2:
            torsion[j] += 1e-3  # a torsion (hard) or out of balance (soft)
        else:
            forces[j, 1] -= 3.0 * forces[j, 1] + 2.0 * nrm[1]  # outside its cone
        first, reasons = check_answers(contacts, w, forces, torsion, floor=U)
        one = [check_answer(contacts, w[i], forces[i], torsion[i], floor=U) for i in range(26)]
        flagged = [i for i, c in enumerate(one) if not c.valid]
        assert flagged == [j] and first == j and reasons, (trial, flagged, first)
