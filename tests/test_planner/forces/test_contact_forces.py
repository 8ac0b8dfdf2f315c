"""Contact forces (issue 24): answers a person can check by hand, the numpy re-check, the
pyramid against the Coulomb cone, invariances, the fast path against the cvxpy reference,
certificates, bad input and solver trouble."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import planner.forces.solve as solve_module
from planner import (
    ContactForces,
    ForceCertificate,
    ForceOptions,
    ForceStatus,
    InputError,
    Load,
    contact_forces,
    verify_forces,
)

MU = 0.5
MASS = 0.3
G = 9.81
#: two fingers squeezing a 10 cm box along x
PAIR = np.array([[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0]])
PAIR_N = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
CVXPY = ForceOptions(backend="cvxpy")


def random_grasp(seed: int, n: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n contacts on a 5 cm sphere (outward normals) around a centre off the origin."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    c = rng.normal(scale=0.01, size=3)
    return c + 0.05 * u, u, c


@pytest.mark.parametrize("options", [None, CVXPY], ids=["clarabel", "cvxpy"])
@pytest.mark.parametrize("objective", ["max_normal", "sum", "norm2"])
def test_two_fingers_squeezing_a_box_press_m_g_over_2_mu(options: Any, objective: str) -> None:
    r = contact_forces(PAIR, PAIR_N, load=Load(MASS), objective=objective, options=options)
    assert r.status is ForceStatus.OPTIMAL and r.feasible
    np.testing.assert_allclose(r.normal_forces, MASS * G / (2 * MU), rtol=1e-6)
    # the fingers push inwards and carry half the weight each
    np.testing.assert_allclose(r.forces[:, 2], MASS * G / 2, rtol=1e-6)
    assert verify_forces(PAIR, PAIR_N, r, load=Load(MASS)).valid


def test_the_pyramid_with_an_edge_along_gravity_gives_the_same() -> None:
    # 8 edges: the contact frames put edge 4 (finger 1) and edge 0 (finger 2) straight up
    r = contact_forces(PAIR, PAIR_N, load=Load(MASS), friction_model="linearized", cone_edges=8)
    np.testing.assert_allclose(r.normal_forces, MASS * G / (2 * MU), rtol=1e-6)


def test_the_pyramid_misaligned_presses_by_its_inscribed_radius() -> None:
    """Gravity 10 degrees off an edge: each finger's tangential force (half the weight) must
    reach the 8-gon's side, at ``cos(pi / 8) / cos(pi / 8 - 10 deg)`` of the circle's radius."""
    a = math.radians(10.0)
    load = Load(MASS, gravity=(0.0, -G * math.sin(a), -G * math.cos(a)))
    coulomb = contact_forces(PAIR, PAIR_N, load=load)
    pyramid = contact_forces(PAIR, PAIR_N, load=load, friction_model="linearized", cone_edges=8)
    ratio = math.cos(math.pi / 8) / math.cos(math.pi / 8 - a)
    np.testing.assert_allclose(coulomb.normal_forces, MASS * G / (2 * MU), rtol=1e-6)
    np.testing.assert_allclose(pyramid.normal_forces, MASS * G / (2 * MU * ratio), rtol=1e-6)
    assert pyramid.objective is not None and coulomb.objective is not None
    assert pyramid.objective > coulomb.objective * 1.05


@pytest.mark.parametrize("model", ["coulomb", "linearized"])
def test_soft_fingers_hold_a_twist_about_their_axis_and_hard_ones_cannot(model: str) -> None:
    gamma, twist = 0.005, 0.02  # 5 mm, 0.02 N m about the fingers' axis
    w = [0.0, 0.0, 0.0, twist, 0.0, 0.0]
    soft = contact_forces(PAIR, PAIR_N, wrench=w, torsional_friction=gamma, friction_model=model)
    np.testing.assert_allclose(soft.normal_forces, twist / (2 * gamma), rtol=1e-6)
    # each resists half the twist about x (torsion is about its own inward normal, -+x)
    np.testing.assert_allclose(soft.torsion * -PAIR_N[:, 0], -twist / 2, rtol=1e-6)
    hard = contact_forces(PAIR, PAIR_N, wrench=w, friction_model=model)
    assert hard.status is ForceStatus.INFEASIBLE
    assert verify_forces(PAIR, PAIR_N, hard, wrench=w, friction_model=model).valid


@pytest.mark.parametrize("options", [None, CVXPY], ids=["clarabel", "cvxpy"])
@pytest.mark.parametrize("model", ["coulomb", "linearized"])
def test_a_frictionless_grasp_cannot_hold_and_its_certificate_verifies(
    options: Any, model: str
) -> None:
    kw: dict[str, Any] = {"load": Load(MASS), "friction": 0.0, "friction_model": model}
    r = contact_forces(PAIR, PAIR_N, options=options, **kw)
    assert r.status is ForceStatus.INFEASIBLE and not r.feasible and r.objective is None
    cert = r.certificate
    assert cert is not None and cert.gap < 0
    assert verify_forces(PAIR, PAIR_N, r, **kw).valid
    # the same certificate does not prove a grasp with friction infeasible
    assert not verify_forces(PAIR, PAIR_N, r, **{**kw, "friction": MU}).valid
    # nor does it survive being turned around
    flipped = ForceCertificate(-cert.direction, cert.bound_multipliers, -cert.gap)
    bad = ContactForces(**{**r.__dict__, "certificate": flipped})
    assert not verify_forces(PAIR, PAIR_N, bad, **kw).valid


@pytest.mark.parametrize("model", ["coulomb", "linearized"])
def test_too_weak_fingers_are_infeasible_with_a_bound_certificate(model: str) -> None:
    need = MASS * G / (2 * MU)
    kw: dict[str, Any] = {"load": Load(MASS), "friction_model": model, "max_force": 0.9 * need}
    r = contact_forces(PAIR, PAIR_N, **kw)
    assert r.status is ForceStatus.INFEASIBLE
    assert r.certificate is not None and r.certificate.bound_multipliers.max() > 0
    assert verify_forces(PAIR, PAIR_N, r, **kw).valid
    # with stronger fingers it holds, within the bound
    ok = contact_forces(PAIR, PAIR_N, **{**kw, "max_force": [need * 1.01, need * 1.5]})
    assert ok.feasible and ok.normal_forces.max() <= need * 1.01 * (1 + 1e-9)


def _coulomb_check(
    points: np.ndarray, normals: np.ndarray, r: ContactForces, w: np.ndarray, c: np.ndarray
) -> None:
    """The equilibrium and the cones, recomputed here from the raw numbers."""
    f = r.forces
    net_f = f.sum(axis=0) + w[:3]
    net_t = np.cross(points - c, f).sum(axis=0) + w[3:]
    assert np.linalg.norm(net_f) <= 1e-6 * np.linalg.norm(w[:3])
    assert np.linalg.norm(net_t) <= 1e-6 * np.linalg.norm(w[:3]) * 0.06
    f_n = -(f * normals).sum(axis=1)
    f_t = np.linalg.norm(f + f_n[:, None] * normals, axis=1)
    np.testing.assert_allclose(r.normal_forces, f_n, atol=1e-12)
    assert np.all(MU * f_n - f_t >= -1e-6 * f_n.max())
    np.testing.assert_allclose(r.cone_margins, (MU * f_n - f_t) / math.sqrt(1 + MU**2), atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_the_equilibrium_and_the_cones_recomputed_in_numpy(seed: int) -> None:
    p, n, c = random_grasp(seed)
    r = contact_forces(p, n, load=Load(MASS), center=c)
    if r.status is ForceStatus.INFEASIBLE:  # a random grasp may not hold: then its proof does
        assert verify_forces(p, n, r, load=Load(MASS), center=c).valid
        return
    _coulomb_check(p, n, r, np.array([0, 0, -MASS * G, 0, 0, 0]), c)
    np.testing.assert_allclose(r.residual, 0.0, atol=1e-8)


def test_the_pyramid_tends_to_the_coulomb_cone_from_above() -> None:
    p, n, c = random_grasp(3, 5)
    coul = contact_forces(p, n, load=Load(MASS), center=c)
    assert coul.objective is not None
    values = []
    for m in (4, 8, 16, 32, 64):
        r = contact_forces(
            p, n, load=Load(MASS), center=c, friction_model="linearized", cone_edges=m
        )
        assert r.objective is not None
        values.append(r.objective)
    # inscribed pyramids need at least the Coulomb forces, and tend to them
    assert min(values) >= coul.objective * (1 - 1e-6)
    assert values[-1] <= coul.objective * (1 + 5e-3)
    assert values[-1] < values[0]


def test_scaled_objects_need_the_same_forces_and_torques_scale() -> None:
    # four fingers at a tetrahedron's corners on a 5 cm sphere: they hold any wrench
    n = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]])
    n /= math.sqrt(3.0)
    c = np.array([0.01, -0.02, 0.005])
    p = c + 0.05 * n
    w = np.array([0.3, -0.2, -2.0, 0.01, 0.02, -0.015])
    s = 7.0
    kw: dict[str, Any] = {"torsional_friction": 0.004, "objective": "norm2"}
    a = contact_forces(p, n, wrench=w, center=c, **kw)
    w_s = np.concatenate([w[:3], s * w[3:]])
    b = contact_forces(
        s * p, n, wrench=w_s, center=s * c, **{**kw, "torsional_friction": 0.004 * s}
    )
    assert a.feasible and b.feasible
    np.testing.assert_allclose(b.forces, a.forces, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(b.torsion, s * a.torsion, rtol=1e-5, atol=1e-8)


@pytest.mark.parametrize("seed", range(3))
def test_a_rigid_motion_of_everything_keeps_the_normal_forces(seed: int) -> None:
    p, n, c = random_grasp(10 + seed, 4)
    rot = Rotation.random(random_state=seed).as_matrix()
    shift = np.array([0.3, -0.1, 0.2])
    load = Load(MASS, gravity=(0.0, 0.0, -G))
    moved = Load(MASS, gravity=tuple(rot @ np.array([0.0, 0.0, -G])))
    for objective in ("norm2", "max_normal"):
        a = contact_forces(p, n, load=load, center=c, objective=objective)
        b = contact_forces(
            p @ rot.T + shift, n @ rot.T, load=moved, center=rot @ c + shift, objective=objective
        )
        assert a.status is b.status
        if not a.feasible:
            continue
        assert a.objective is not None and b.objective is not None
        np.testing.assert_allclose(b.objective, a.objective, rtol=1e-6)
        if objective == "norm2":  # the unique minimiser: the same forces, rotated
            np.testing.assert_allclose(b.normal_forces, a.normal_forces, rtol=1e-5, atol=1e-7)
            np.testing.assert_allclose(b.forces, a.forces @ rot.T, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("model", ["coulomb", "linearized"])
@pytest.mark.parametrize("objective", ["max_normal", "sum", "norm2"])
@pytest.mark.parametrize("gamma", [0.0, 0.003])
def test_the_fast_path_agrees_with_the_cvxpy_reference(
    model: str, objective: str, gamma: float
) -> None:
    for seed in range(6):
        p, n, c = random_grasp(100 + seed, 3 + seed % 3)
        kw: dict[str, Any] = {
            "load": Load(MASS, acceleration=(0.5, 0.0, 1.0)),
            "center": c,
            "friction_model": model,
            "objective": objective,
            "torsional_friction": gamma,
            "max_force": 8.0 if seed % 2 else None,
        }
        fast = contact_forces(p, n, **kw)
        ref = contact_forces(p, n, options=CVXPY, **kw)
        assert fast.status is ref.status, (seed, fast.message, ref.message)
        assert fast.backend == "clarabel" and ref.backend == "cvxpy"
        for r in (fast, ref):
            assert verify_forces(p, n, r, **{k: v for k, v in kw.items() if k != "objective"}).valid
        if fast.feasible:
            assert fast.objective is not None and ref.objective is not None
            np.testing.assert_allclose(fast.objective, ref.objective, rtol=1e-5)


def test_the_document_round_trips() -> None:
    for kw in ({"load": Load(MASS)}, {"load": Load(MASS), "friction": 0.0}):
        r = contact_forces(PAIR, PAIR_N, **kw)
        doc = r.to_dict()
        back = ContactForces.from_dict(doc)
        assert back.to_dict() == doc
        assert verify_forces(PAIR, PAIR_N, back, **kw).valid


def test_the_centre_defaults_to_the_contacts_centroid() -> None:
    p = PAIR + np.array([0.0, 0.0, 0.02])
    a = contact_forces(p, PAIR_N, load=Load(MASS))
    b = contact_forces(p, PAIR_N, load=Load(MASS), center=[0.0, 0.0, 0.02])
    np.testing.assert_array_equal(a.center, [0.0, 0.0, 0.02])
    np.testing.assert_allclose(a.forces, b.forces)


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"points": [[0.0, 0.0]]}, "points"),
        ({"points": [[0.0, 0.0, np.nan], [1.0, 0.0, 0.0]]}, "points"),
        ({"normals": [[1.0, 0.0, 0.0]]}, "normals"),
        ({"normals": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]}, "normals"),
        ({"friction": -0.1}, "friction"),
        ({"friction_model": "viscous"}, "friction_model"),
        ({"cone_edges": 2}, "cone_edges"),
        ({"torsional_friction": 1e-9}, "torsional_friction"),
        ({"center": [0.0, 0.0]}, "center"),
        ({"max_force": -1.0}, "max_force"),
        ({"max_force": [1.0, 2.0, 3.0]}, "max_force"),
        ({"max_force": [1.0, 0.0]}, r"max_force\[1\]"),
        ({"objective": "min_energy"}, "objective"),
        ({"wrench": [0.0] * 6}, "wrench"),
        ({"load": None}, "wrench"),
        ({"load": None, "wrench": [0.0] * 5}, "wrench"),
        ({"load": Load(0.0)}, "load.mass_kg"),
        ({"load": Load(1.0, gravity=(0.0, 0.0, math.inf))}, "load.gravity"),
        ({"load": 0.3}, "load"),
        ({"options": ForceOptions(max_iter=0)}, "options.max_iter"),
        ({"options": ForceOptions(backend="scs")}, "options.backend"),  # type: ignore[arg-type]
    ],
)
def test_bad_input_names_the_field(kw: dict[str, Any], field: str) -> None:
    args: dict[str, Any] = {"points": PAIR, "normals": PAIR_N, "load": Load(MASS), **kw}
    with pytest.raises(InputError, match=f"^{field}: expected"):
        contact_forces(args.pop("points"), args.pop("normals"), **args)


@pytest.mark.parametrize(
    "options", [ForceOptions(max_iter=1), ForceOptions(backend="cvxpy", max_iter=1)]
)
@pytest.mark.parametrize("friction", [MU, 0.0], ids=["feasible", "infeasible"])
def test_a_solver_stopped_early_is_a_solver_error_not_infeasible(
    options: ForceOptions, friction: float
) -> None:
    r = contact_forces(PAIR, PAIR_N, load=Load(MASS), friction=friction, options=options)
    assert r.status is ForceStatus.SOLVER_ERROR and not r.feasible
    assert r.certificate is None and r.message
    assert not verify_forces(PAIR, PAIR_N, r, load=Load(MASS), friction=friction).valid


def test_a_certificate_that_fails_its_check_is_a_solver_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A solver that calls a feasible grasp infeasible, with a made-up certificate."""

    def lying(cols: Any, *args: Any) -> Any:
        n, d = cols.shape
        cert = (np.array([0.0, 0.0, 1.0, 0, 0, 0]), np.zeros(n), np.zeros(0))
        return "infeasible", np.zeros((n, d)), cert, ""

    monkeypatch.setattr(solve_module, "_fast", lying)
    r = contact_forces(PAIR, PAIR_N, load=Load(MASS))
    assert r.status is ForceStatus.SOLVER_ERROR and r.certificate is None
    assert "certificate failed the re-check" in r.message


def test_forces_that_fail_their_check_are_a_solver_error(monkeypatch: pytest.MonkeyPatch) -> None:
    """A solver that answers "optimal" with forces that do not balance the load."""

    def wrong(cols: Any, *args: Any) -> Any:
        n, d = cols.shape
        return "optimal", np.ones((n, d)), None, ""

    monkeypatch.setattr(solve_module, "_fast", wrong)
    r = contact_forces(PAIR, PAIR_N, load=Load(MASS))
    assert r.status is ForceStatus.SOLVER_ERROR and "do not balance" in r.message


def test_the_fast_path_needs_no_cvxpy_and_the_reference_says_what_it_needs(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The container has no cvxpy: the clarabel path answers without it, and the cvxpy
    reference is an InputError on options.backend naming the package, not an ImportError
    from deep inside."""
    import sys

    monkeypatch.setitem(sys.modules, "cvxpy", None)  # `import cvxpy` raises ImportError
    import planner.forces

    monkeypatch.delitem(sys.modules, "planner.forces.reference", raising=False)
    monkeypatch.delattr(planner.forces, "reference", raising=False)
    points, normals = [[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0]], [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]
    held = contact_forces(points, normals, load=Load(0.3), center=[0.0, 0.0, 0.0])
    assert held.feasible
    with pytest.raises(InputError, match="pip install cvxpy") as info:
        contact_forces(points, normals, load=Load(0.3), center=[0, 0, 0], options=CVXPY)
    assert info.value.field == "options.backend"
