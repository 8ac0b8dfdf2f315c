"""Joint torques within the effort limits (issue 24, item 3): a one-joint finger a person can
check by hand, its infeasibility certificate, the payload the motor allows, the fast path
against the cvxpy reference, joints without a limit, the re-check, and bad input."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from planner import (
    ContactForces,
    Finger,
    Fingertip,
    ForceOptions,
    ForceStatus,
    Hand,
    HandPose,
    InputError,
    Joint,
    Link,
    Load,
    contact_forces,
    contact_jacobians,
    payload,
    verify_forces,
)

G = 9.81
CVXPY = ForceOptions(backend="cvxpy")
BACKENDS = pytest.mark.parametrize("options", [None, CVXPY], ids=["clarabel", "cvxpy"])
#: the lever arm, metres, and the mass held, kilograms: the finger presses with m g
L, MASS = 0.08, 0.2
#: one contact under the object (outward normal -z): the finger pushes up, gravity is -z
POINT, NORMAL, CENTER = np.zeros((1, 3)), np.array([[0.0, 0.0, -1.0]]), np.zeros(3)


def _one_joint_jacobian() -> np.ndarray:
    """(1, 3, 1): a fingertip at the origin on a revolute joint at (-L, 0, 0) about -y, from
    contact_jacobians on a one-finger hand built in memory: J = (-y) x (L, 0, 0) = (0, 0, L),
    so pushing up with f takes the torque f L."""
    place = np.eye(4)
    place[:3, 3] = (-L, 0.0, 0.0)
    joint = Joint("j", "revolute", -1, place, np.array([0.0, -1.0, 0.0]), -1.0, 1.0, 0.5)
    links = (Link("palm", -1, np.eye(4)), Link("tip", 0, np.eye(4), parent="palm"))
    finger = Finger("f", ("j",), Fingertip("tip", (L, 0.0, 0.0), 0.01))
    hand = Hand("one", "", (joint,), links, (finger,), "palm")
    jac = contact_jacobians(HandPose(hand, ((0, 0, 0), (1, 0, 0, 0))), ["f"], POINT)
    np.testing.assert_allclose(jac, [[[0.0], [0.0], [L]]], atol=1e-15)
    return np.array(jac)


def _one(effort: Any, options: ForceOptions | None = None, mass: float = MASS) -> ContactForces:
    return contact_forces(
        POINT,
        NORMAL,
        load=Load(mass),
        center=CENTER,
        jacobians=_one_joint_jacobian(),
        effort=effort,
        options=options,
    )


def _verify(result: ContactForces, effort: Any, jacobians: Any = None, mass: float = MASS) -> Any:
    return verify_forces(
        POINT,
        NORMAL,
        result,
        load=Load(mass),
        center=CENTER,
        jacobians=_one_joint_jacobian() if jacobians is None else jacobians,
        effort=effort,
    )


@BACKENDS
def test_a_one_joint_finger_takes_f_times_l(options: Any) -> None:
    f = MASS * G
    r = _one([f * L * 1.01], options)
    assert r.status is ForceStatus.OPTIMAL
    np.testing.assert_allclose(r.forces, [[0.0, 0.0, f]], atol=1e-9)
    assert r.torques is not None and r.torques.shape == (1,)
    assert math.isclose(r.torques[0], f * L, rel_tol=1e-7)
    assert _verify(r, [f * L * 1.01]).valid
    # the re-check holds the effort: the same forces against a weaker motor fail it
    weak = _verify(r, [f * L * 0.99])
    assert not weak.valid and "exceeds its effort" in weak.reasons[0]


@BACKENDS
def test_below_f_times_l_the_load_is_infeasible_and_the_certificate_verifies(options: Any) -> None:
    f = MASS * G
    r = _one([f * L * 0.99], options)
    assert r.status is ForceStatus.INFEASIBLE and r.certificate is not None
    assert r.torques is not None and not r.torques.any()
    cert = r.certificate
    assert cert.torque_multipliers is not None and cert.torque_multipliers[0] != 0
    assert cert.gap < 0
    assert _verify(r, [f * L * 0.99]).valid
    # it certifies nothing against a motor strong enough, nor without its joint multiplier
    assert not _verify(r, [f * L * 1.01]).valid
    stripped = ContactForces.from_dict(
        {**r.to_dict(), "certificate": {**cert.to_dict(), "torque_multipliers": [0.0]}}
    )
    assert not _verify(stripped, [f * L * 0.99]).valid


def test_without_the_effort_limit_the_same_load_holds() -> None:
    f = MASS * G
    for effort in (None, [None], [math.inf]):
        r = _one(effort)
        assert r.status is ForceStatus.OPTIMAL and r.torques is not None
        assert math.isclose(r.torques[0], f * L, rel_tol=1e-7)
        assert _verify(r, effort).valid
    # and without jacobians there are no torques, as before
    plain = contact_forces(POINT, NORMAL, load=Load(MASS), center=CENTER)
    assert plain.torques is None and plain.to_dict()["torques"] is None


@BACKENDS
def test_the_payload_is_the_effort_over_g_l(options: Any) -> None:
    effort = 0.5
    p = payload(
        POINT,
        NORMAL,
        max_force=100.0,
        directions=[[0.0, 0.0, -1.0]],
        center=CENTER,
        jacobians=_one_joint_jacobian(),
        effort=[effort],
        options=options,
    )
    assert p.status is ForceStatus.OPTIMAL
    assert math.isclose(p.mass_kg, effort / (G * L), rel_tol=1e-6)
    assert p.torques is not None and p.torques.shape == (1, 1)
    assert math.isclose(p.torques[0, 0], effort, rel_tol=1e-6)
    free = payload(POINT, NORMAL, max_force=100.0, directions=[[0.0, 0.0, -1.0]], center=CENTER)
    assert math.isclose(free.mass_kg, 100.0 / G, rel_tol=1e-6) and free.torques is None


def _random_problem(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """4 tetrahedral contacts on a 5 cm sphere (force closure at mu 0.8), turned by a seeded
    rotation, and random (4, 3, 6) Jacobians (contacts 0-1 moved by joints 0-2, 2-3 by joints
    3-5, like two fingers of three joints)."""
    rng = np.random.default_rng(seed)
    u = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / math.sqrt(3)
    u = u @ Rotation.random(random_state=seed).as_matrix().T
    jac = rng.normal(scale=0.05, size=(4, 3, 6))
    jac[:2, :, 3:] = 0.0
    jac[2:, :, :3] = 0.0
    return 0.05 * u, u, np.zeros(3), jac


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("friction_model", ["coulomb", "linearized"])
def test_the_fast_path_equals_the_cvxpy_reference(seed: int, friction_model: str) -> None:
    points, normals, center, jac = _random_problem(seed)
    kw: dict[str, Any] = dict(
        load=Load(0.3), center=center, friction=0.8, friction_model=friction_model
    )
    free = contact_forces(points, normals, jacobians=jac, **kw)
    assert free.feasible and free.torques is not None and free.objective is not None
    # limits that bind: 80 % of the unlimited optimum's torques, joint 0 without a limit
    effort: list[float | None] = list(np.abs(free.torques) * 0.8 + 1e-3)
    effort[0] = None
    fast = contact_forces(points, normals, jacobians=jac, effort=effort, **kw)
    ref = contact_forces(points, normals, jacobians=jac, effort=effort, options=CVXPY, **kw)
    assert fast.status is ref.status
    for r in (fast, ref):
        check = verify_forces(points, normals, r, jacobians=jac, effort=effort, **kw)
        assert check.valid, check.reasons
    if fast.feasible:
        assert fast.objective is not None and ref.objective is not None
        assert math.isclose(fast.objective, ref.objective, rel_tol=1e-5)
        assert fast.objective >= free.objective * (1 - 1e-6)  # limits cost force, never save it
        assert fast.torques is not None
        np.testing.assert_allclose(fast.torques, np.einsum("ic,icj->j", fast.forces, jac))
        assert (np.abs(fast.torques[1:]) <= np.array(effort[1:], dtype=float) + 1e-6).all()


def test_a_joint_without_a_limit_is_unconstrained() -> None:
    """The least-norm forces are unique: a limit at half the largest of their torques makes
    the optimum larger; every joint limited but that one, with None, leaves it as it is."""
    points, normals, center, jac = _random_problem(1)
    kw: dict[str, Any] = dict(load=Load(0.3), center=center, friction=0.8, objective="norm2")
    free = contact_forces(points, normals, jacobians=jac, **kw)
    assert free.feasible and free.torques is not None and free.objective is not None
    big = 10 * float(np.abs(free.torques).max())
    j = int(np.argmax(np.abs(free.torques)))
    tight = [big] * 6
    tight[j] = 0.5 * abs(float(free.torques[j]))
    limited = contact_forces(points, normals, jacobians=jac, effort=tight, **kw)
    assert limited.objective is None or limited.objective > free.objective * (1 + 1e-4)
    loose: list[float | None] = list(tight)
    loose[j] = None
    unlimited = contact_forces(points, normals, jacobians=jac, effort=loose, **kw)
    assert unlimited.objective is not None
    assert math.isclose(unlimited.objective, free.objective, rel_tol=1e-6)


def test_a_forged_torque_fails_the_re_check() -> None:
    f = MASS * G
    r = _one([1.0])
    forged = ContactForces.from_dict({**r.to_dict(), "torques": [f * L * 0.5]})
    check = _verify(forged, [1.0])
    assert not check.valid and "J^T f" in check.reasons[0]
    assert not _verify(r, [1.0], jacobians=2 * _one_joint_jacobian()).valid


@pytest.mark.parametrize(
    ("jacobians", "effort", "field", "match"),
    [
        (np.zeros((2, 3, 1)), None, "jacobians", r"shape \(1, 3, dof\), one per contact"),
        (np.zeros((1, 3)), None, "jacobians", r"shape \(1, 3, dof\)"),
        (np.zeros((1, 3, 0)), None, "jacobians", r"shape \(1, 3, dof\)"),
        (np.full((1, 3, 1), np.nan), None, "jacobians", "finite"),
        (np.zeros((1, 3, 2)), [1.0], "effort", r"\(2,\) values, one per joint"),
        (np.zeros((1, 3, 2)), 1.0, "effort", r"\(2,\) values"),
        (np.zeros((1, 3, 1)), [-0.1], "effort[0]", r"in \[0, 1e\+09\].*None for a joint"),
        (np.zeros((1, 3, 1)), [math.nan], "effort[0]", "expected a number"),
        (np.zeros((1, 3, 1)), ["x"], "effort[0]", "expected a number"),
        (None, [1.0], "effort", "expected jacobians with it"),
    ],
)
def test_bad_input_names_the_field(jacobians: Any, effort: Any, field: str, match: str) -> None:
    for call in (contact_forces, payload):
        kw: dict[str, Any] = {"max_force": 5.0} if call is payload else {"load": Load(MASS)}
        with pytest.raises(InputError, match=match) as info:
            call(POINT, NORMAL, jacobians=jacobians, effort=effort, **kw)  # type: ignore[operator]
        assert info.value.field == field


def test_the_all_directions_re_check_holds_the_joint_torques() -> None:
    """``check_answers`` (a payload's directions in one pass) flags a joint torque over its
    effort as ``check_answer`` does: the payload's answer scaled by 1.2 still balances its
    (1.2 times heavier) load, but its joint pushes 1.2 times the effort."""
    from planner.forces.arguments import checked_contacts
    from planner.forces.check import check_answer, check_answers

    effort = 0.5
    jac = _one_joint_jacobian()
    kw: dict[str, Any] = {
        "max_force": 100.0,
        "center": CENTER,
        "jacobians": jac,
        "effort": [effort],
    }
    p = payload(POINT, NORMAL, directions=[[0.0, 0.0, -1.0]], **kw)
    contacts = checked_contacts(
        POINT,
        NORMAL,
        friction=0.5,
        friction_model="coulomb",
        cone_edges=8,
        torsional_friction=0.0,
        options=None,
        **kw,
    )
    w = np.concatenate([p.masses_kg[:, None] * G * p.directions, np.zeros((1, 3))], axis=1)
    assert check_answers(contacts, w, p.forces, p.torsion, floor=100.0) == (-1, ())
    first, reasons = check_answers(contacts, 1.2 * w, 1.2 * p.forces, p.torsion, floor=100.0)
    one = check_answer(contacts, 1.2 * w[0], 1.2 * p.forces[0], p.torsion[0], floor=100.0)
    assert first == 0 and reasons == ("a joint's torque exceeds its effort",)
    assert not one.valid and "effort" in one.reasons[0]
