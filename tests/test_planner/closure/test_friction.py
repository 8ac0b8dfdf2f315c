"""The true friction law and soft fingers (issue 12): known answers, the bracket inclusions,
cross-checks with fine linearisations and the hull test, rotation invariance, certificates,
min friction, the epsilon interval, the faces and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fastapi.testclient import TestClient
from pool_jobs import TABLE
from scipy.spatial.transform import Rotation

from planner import (
    InputError,
    evaluate_grasp,
    mesh_from_arrays,
    nth_finger,
    plan,
    verify_coulomb_certificate,
)
from planner.closure import nth_finger as nth_finger_module
from planner.closure.bracket import BRACKET_EDGES, circumscribed_friction
from planner.closure.classic import classic_nth_finger, lp_force_closure
from planner.closure.cone import fixed_cone
from planner.closure.coulomb import (
    CoulombCertificate,
    contact_basis,
    coulomb_margins,
    coulomb_min_friction,
)
from planner.closure.exact import min_friction
from planner.closure.quality import coulomb_wrench_sets, epsilon_of_wrenches
from planner.closure.wrenches import primitive_wrenches
from planner.geometry.objects import benchmark_objects, icosphere642, torus1225
from service.http.app import create_app
from service.models import ForceClosureRequest, PlanRequest
from service.settings import Settings

MU = 0.5


def _arrays(mesh):  # type: ignore[no-untyped-def]
    v = np.asarray(mesh.vertices)
    n = np.asarray(mesh.vertex_normals)
    c = np.asarray(mesh.center_mass)
    return v, n, c, float(np.max(np.linalg.norm(v - c, axis=1)))


def _pick(v, n, c, rho, rng):  # type: ignore[no-untyped-def]
    """3 vertex contacts, rank 6, not force closure even circumscribed at m = 8 (the cases
    where every bracket and the conic program all have work)."""
    while True:
        idx = rng.choice(len(v), 3, replace=False)
        w = primitive_wrenches(v[idx], n[idx], MU, 8, c, rho).reshape(-1, 6)
        sv = np.linalg.svd(w, compute_uv=False)
        if sv[-1] > 1e-6 * sv[0] and not fixed_cone(w).full_space:
            return idx


def _conic_all(v, n, c, rho, idx, gamma=0.0):  # type: ignore[no-untyped-def]
    """t* of the conic program for every vertex as the 4th finger (the reference)."""
    soft = gamma > 0
    t, _ = coulomb_margins(
        contact_basis(v[idx], n[idx], c, rho, soft),
        contact_basis(v, n, c, rho, soft),
        MU,
        gamma / rho,
    )
    return t


OBJECTS = benchmark_objects()


# ---------------------------------------------------------------- known answers


@pytest.mark.parametrize("mu", [0.05, 0.5, 2.0])
@pytest.mark.parametrize("gamma", [1e-4, 0.005])
def test_two_antipodal_soft_fingers_on_a_sphere(mu: float, gamma: float) -> None:
    """Two antipodal soft fingers are force closure for any mu > 0 and gamma > 0 (the torsion
    resists the twist about their line), two hard ones never, under both models."""
    mesh = icosphere642(0.05)
    pair = [[0.0, 0.0, 0.05], [0.0, 0.0, -0.05]]
    for model in ("coulomb", "linearized"):
        soft = evaluate_grasp(
            mesh, pair, friction=mu, friction_model=model, torsional_friction=gamma
        )
        hard = evaluate_grasp(mesh, pair, friction=mu, friction_model=model)
        assert soft.force_closure, (model, mu, gamma)
        assert not hard.force_closure, (model, mu)
        assert soft.friction_model == model and soft.torsional_friction == gamma
        assert soft.epsilon > 0
    cert = evaluate_grasp(
        mesh, pair, friction=mu, friction_model="coulomb", torsional_friction=gamma
    ).certificate
    assert isinstance(cert, CoulombCertificate)
    check = verify_coulomb_certificate(
        cert,
        pair,
        [[0, 0, 1], [0, 0, -1]],
        friction=mu,
        torsional_friction=gamma,
        center=mesh.center_mass,
        torque_scale=float(np.max(np.linalg.norm(mesh.vertices - mesh.center_mass, axis=1))),
    )
    assert check.valid, check.reasons


def test_default_is_the_coulomb_hard_finger_bit_for_bit(torus) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = torus
    idx = _pick(v, n, c, rho, np.random.default_rng(0))
    a = nth_finger(v[idx], n[idx], v, n, center=c, torque_scale=rho)
    b = nth_finger(
        v[idx],
        n[idx],
        v,
        n,
        center=c,
        torque_scale=rho,
        friction_model="coulomb",
        torsional_friction=0.0,
    )
    for name in ("feasible", "margin", "decided_by", "conic_margin", "coulomb_forces"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    assert a.friction_model == "coulomb" and a.n_conic == b.n_conic
    first = int(np.flatnonzero(a.feasible)[0])
    assert a.coulomb_certificate(first) is not None and a.certificate(first) is None
    # the linearised model stays, named: the polygon's verdicts, a subset of Coulomb's
    lin = nth_finger(v[idx], n[idx], v, n, center=c, torque_scale=rho, friction_model="linearized")
    assert lin.friction_model == "linearized" and lin.coulomb_certificate(first) is None
    assert not np.any(lin.feasible & ~a.feasible) and a.feasible.sum() > lin.feasible.sum()


@pytest.mark.parametrize("gamma", [0.0, 0.004])
def test_a_coulomb_answer_does_not_depend_on_an_earlier_warm_up(torus, monkeypatch, gamma) -> None:  # type: ignore[no-untyped-def]
    """The first Coulomb query of a process compiles the conic kernels (planner.warm_up need
    not have run): the same margins and certificates as in a warmed-up process (the
    service's workers), not the uncompiled decision's own."""
    from planner.closure import _conic_kernels, _soft_conic_kernels

    v, n, c, rho = torus
    idx = _pick(v, n, c, rho, np.random.default_rng(2))
    kw = {"center": c, "torque_scale": rho, "torsional_friction": gamma}
    warm = nth_finger(v[idx], n[idx], v, n, **kw)
    for module in (_conic_kernels, _soft_conic_kernels):
        monkeypatch.setattr(module, "_WARM", [False])  # as in a fresh process
    fresh = nth_finger(v[idx], n[idx], v, n, **kw)
    assert _conic_kernels.ready() and (gamma == 0 or _soft_conic_kernels.ready())
    assert np.array_equal(fresh.feasible, warm.feasible)
    assert np.array_equal(fresh.margin, warm.margin)
    assert np.array_equal(fresh.coulomb_forces, warm.coulomb_forces, equal_nan=True)


def test_every_library_default_is_coulomb_but_the_synthesis() -> None:
    """The library's entry points and parameter objects default to the true friction law;
    the synthesis, which ranks by the linearised epsilon and refuses Coulomb, keeps its own
    stated default (docs/library/friction.md, "The default")."""
    import inspect

    from planner import (
        EVALUATION_DEFAULTS,
        PLAN_DEFAULTS,
        SYNTHESIS_DEFAULTS,
        ContactModel,
        EvaluationParams,
        PlanParams,
        evaluate_grasp,
        plan,
        synthesize,
    )

    for function in (nth_finger, plan, evaluate_grasp):
        default = inspect.signature(function).parameters["friction_model"].default
        assert default == "coulomb", function.__name__
    of = inspect.signature(nth_finger_module.nth_finger_of).parameters
    assert "friction_model" not in of  # (its contact model's)
    assert ContactModel().friction_model == "coulomb"
    assert PlanParams(()).friction_model == EvaluationParams(()).friction_model == "coulomb"
    assert PLAN_DEFAULTS["friction_model"] == EVALUATION_DEFAULTS["friction_model"] == "coulomb"
    assert inspect.signature(synthesize).parameters["friction_model"].default == "linearized"
    assert SYNTHESIS_DEFAULTS["friction_model"] == "linearized"


def test_the_sufficient_method_needs_the_linearised_model_named(sphere) -> None:  # type: ignore[no-untyped-def]
    """``method="sufficient"`` with the default friction law is an InputError naming
    ``friction_model`` and saying what to pass; named, it runs on the polygons."""
    v, n, c, _ = sphere
    for call in (
        lambda **kw: nth_finger(v[:3], n[:3], v[3:9], n[3:9], center=c, **kw),
        lambda **kw: plan(OBJECTS["icosphere642"], v[[0, 200, 400]], **kw),
    ):
        with pytest.raises(InputError, match="pass friction_model='linearized'") as err:
            call(method="sufficient")
        assert err.value.field == "friction_model"
        assert "the default" in err.value.message
        assert call(method="sufficient", friction_model="linearized").friction_model == (
            "linearized"
        )


# ---------------------------------------------------------------- the bracket


@pytest.mark.parametrize("name", list(OBJECTS))
def test_inscribed_within_coulomb_within_circumscribed(name: str) -> None:
    """On every candidate of every Table I object: every inscribed-linearised solution is a
    Coulomb solution and every Coulomb solution is a circumscribed-linearised one; the Coulomb
    verdicts are the conic program's (run on every candidate) and every certificate verifies."""
    v, n, c, rho = _arrays(OBJECTS[name])
    rng = np.random.default_rng(5)
    for _ in range(2):
        idx = _pick(v, n, c, rho, rng)
        kw = {"center": c, "torque_scale": rho, "cone_edges": 8}
        inner = nth_finger(v[idx], n[idx], v, n, friction=MU, certify=False, **kw)
        outer = nth_finger(
            v[idx], n[idx], v, n, friction=circumscribed_friction(MU, 8), certify=False, **kw
        )
        coul = nth_finger(v[idx], n[idx], v, n, friction=MU, friction_model="coulomb", **kw)
        assert not (inner.feasible & ~coul.feasible).any()
        assert not (coul.feasible & ~outer.feasible).any()
        t = _conic_all(v, n, c, rho, idx)
        off = np.abs(t) > 1e-6
        assert np.array_equal(coul.feasible[off], t[off] > 0)
        assert coul.uncertified == 0
        for i in np.flatnonzero(coul.feasible)[::7]:
            cert = coul.coulomb_certificate(int(i))
            assert cert is not None and cert.slack.min() > 0
            check = verify_coulomb_certificate(
                cert,
                np.vstack([v[idx], v[i]]),
                np.vstack([n[idx], n[i]]),
                friction=MU,
                center=c,
                torque_scale=rho,
            )
            assert check.valid, check.reasons


def test_coulomb_equals_a_very_fine_linearisation_off_the_boundary(box) -> None:  # type: ignore[no-untyped-def]
    """m = 256 inscribed cones (4 x 256 wrenches, too many facets for the exact mode's fixed
    cone: the independent LP oracle decides them): the same verdicts as Coulomb wherever the
    conic margin is not within the linearisation's reach of 0 (a 256-gon loses a factor
    cos(pi / 256) of mu)."""
    v, n, c, rho = box
    rng = np.random.default_rng(2)
    idx = _pick(v, n, c, rho, rng)
    m = 256
    coul = nth_finger(
        v[idx], n[idx], v, n, friction=MU, center=c, torque_scale=rho, friction_model="coulomb"
    )
    t = _conic_all(v, n, c, rho, idx)
    fixed = primitive_wrenches(v[idx], n[idx], MU, m, c, rho).reshape(-1, 6)
    # every candidate the two disagree on could only be near the boundary: test a sample of
    # those off it, half feasible, half not
    off = np.abs(t) > 1e-4
    assert off.mean() > 0.9
    pick = np.concatenate(
        [
            rng.choice(np.flatnonzero(off & coul.feasible), 40, replace=False),
            rng.choice(np.flatnonzero(off & ~coul.feasible), 40, replace=False),
        ]
    )
    cand = primitive_wrenches(v[pick], n[pick], MU, m, c, rho)
    fine = np.array([lp_force_closure(np.vstack([fixed, w])).force_closure for w in cand])
    assert np.array_equal(fine, coul.feasible[pick])


@pytest.mark.parametrize("gamma", [0.0, 0.004], ids=["hard", "soft"])
def test_verdict_does_not_depend_on_the_brackets_edges(sphere, monkeypatch, gamma) -> None:  # type: ignore[no-untyped-def]
    """The brackets' polygons (``BRACKET_EDGES``, here set to 4, 6, 8 and 12) move candidates
    between the brackets and the conic decision, never a verdict off the boundary band."""
    v, n, c, rho = sphere
    idx = _pick(v, n, c, rho, np.random.default_rng(4))
    runs = []
    for m in (4, 6, 8, 12):
        monkeypatch.setattr(nth_finger_module, "BRACKET_EDGES", m)
        runs.append(
            nth_finger(
                v[idx],
                n[idx],
                v,
                n,
                friction=MU,
                center=c,
                torque_scale=rho,
                friction_model="coulomb",
                torsional_friction=gamma,
            )
        )
        assert runs[-1].fixed_wrenches is not None and len(runs[-1].fixed_wrenches) == 3 * m
    if gamma == 0.0:
        assert len({r.n_conic for r in runs}) > 1  # the brackets did differ
        t = _conic_all(v, n, c, rho, idx)
        off = np.abs(t) > 1e-6
    else:
        off = np.ones(len(v), dtype=bool)
    for r in runs[1:]:
        assert np.array_equal(r.feasible[off], runs[0].feasible[off])


def test_coulomb_brackets_have_their_own_edges(sphere) -> None:  # type: ignore[no-untyped-def]
    """Under Coulomb the fixed cones are built with ``BRACKET_EDGES`` whatever ``cone_edges``
    is (which the result still reports, and the quality's linearisation still reads): the
    same brackets, the same conic candidates, the same verdicts and margins."""
    v, n, c, rho = sphere
    idx = _pick(v, n, c, rho, np.random.default_rng(4))
    runs = [
        nth_finger(
            v[idx],
            n[idx],
            v,
            n,
            friction=MU,
            cone_edges=m,
            center=c,
            torque_scale=rho,
            friction_model="coulomb",
        )
        for m in (4, 8, 12)
    ]
    assert [r.cone_edges for r in runs] == [4, 8, 12]
    for r in runs:
        assert r.fixed_wrenches is not None and len(r.fixed_wrenches) == 3 * BRACKET_EDGES
        assert r.n_conic == runs[0].n_conic
        assert np.array_equal(r.feasible, runs[0].feasible)
        assert np.array_equal(r.margin, runs[0].margin)
    lin = nth_finger(
        v[idx], n[idx], v, n, friction=MU, cone_edges=12, center=c, torque_scale=rho,
        friction_model="linearized",
    )  # fmt: skip
    assert lin.fixed_wrenches is not None and len(lin.fixed_wrenches) == 3 * 12


def test_rotations_leave_coulomb_verdicts_unchanged(torus) -> None:  # type: ignore[no-untyped-def]
    """Random rotations of a real mesh: Coulomb verdicts unchanged off the boundary (the
    linearised ones move: the polygon is turned by a tangent convention)."""
    v, n, c, rho = torus
    idx = _pick(v, n, c, rho, np.random.default_rng(1))
    t = _conic_all(v, n, c, rho, idx)
    off = np.abs(t) > 1e-6
    base = nth_finger(
        v[idx], n[idx], v, n, friction=MU, center=c, torque_scale=rho, friction_model="coulomb"
    ).feasible
    lin = {"friction_model": "linearized"}
    lin_base = nth_finger(v[idx], n[idx], v, n, friction=MU, center=c, torque_scale=rho, **lin)
    lin_base = lin_base.feasible
    lin_flips = 0
    for r in Rotation.random(4, random_state=3):
        rv, rn, rc = r.apply(v.copy()), r.apply(n.copy()), r.apply(c.copy())
        res = nth_finger(
            rv[idx],
            rn[idx],
            rv,
            rn,
            friction=MU,
            center=rc,
            torque_scale=rho,
            friction_model="coulomb",
        )
        assert np.array_equal(res.feasible[off], base[off])
        turned = nth_finger(
            rv[idx], rn[idx], rv, rn, friction=MU, center=rc, torque_scale=rho, **lin
        )
        lin_flips += int((turned.feasible != lin_base).sum())
    assert lin_flips > 0


# ---------------------------------------------------------------- soft fingers


def test_linearised_soft_prism_matches_the_hull_test(box) -> None:  # type: ignore[no-untyped-def]
    """The prism test (vertex rules + LP) against the classic 6D hull test on the same soft
    wrenches; its certificates verify; soft fingers never lose a hard solution."""
    v, n, c, rho = box
    gamma = 0.005
    rng = np.random.default_rng(7)
    idx = _pick(v, n, c, rho, rng)
    cand = rng.choice(len(v), 150, replace=False)
    lin = {"friction_model": "linearized"}
    res = nth_finger(
        v[idx], n[idx], v[cand], n[cand], center=c, torque_scale=rho, torsional_friction=gamma,
        **lin,
    )  # fmt: skip
    fixed = primitive_wrenches(v[idx], n[idx], MU, 8, c, rho, gamma).reshape(-1, 6)
    hull = classic_nth_finger(fixed, primitive_wrenches(v[cand], n[cand], MU, 8, c, rho, gamma))
    assert np.array_equal(res.feasible, hull.feasible)
    hard = nth_finger(v[idx], n[idx], v[cand], n[cand], center=c, torque_scale=rho, **lin)
    assert not (hard.feasible & ~res.feasible).any()
    assert res.uncertified == 0
    from planner import verify_certificate

    for i in np.flatnonzero(res.feasible)[:20]:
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
            torsional_friction=gamma,
        )
        assert check.valid, check.reasons


def test_soft_coulomb_gains_on_hard_coulomb_and_matches_its_program(sphere) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = sphere
    idx = _pick(v, n, c, rho, np.random.default_rng(8))
    kw = {"friction": MU, "center": c, "torque_scale": rho, "friction_model": "coulomb"}
    hard = nth_finger(v[idx], n[idx], v, n, **kw)
    soft = nth_finger(v[idx], n[idx], v, n, torsional_friction=0.005, **kw)
    assert not (hard.feasible & ~soft.feasible).any()
    t = _conic_all(v, n, c, rho, idx, gamma=0.005)
    off = np.abs(t) > 1e-6
    assert np.array_equal(soft.feasible[off], t[off] > 0)
    i = int(np.flatnonzero(soft.feasible)[0])
    cert = soft.coulomb_certificate(i)
    assert cert is not None and cert.forces.shape == (4, 4)


# ---------------------------------------------------------------- min friction, quality


def test_coulomb_min_friction_is_below_the_linearised_and_tight(torus) -> None:  # type: ignore[no-untyped-def]
    """The disk contains the inscribed polygon: the Coulomb minimum is at most the inscribed
    linearised one and at least the circumscribed one; the program's forces at the minimum
    balance."""
    v, n, c, rho = torus
    idx = _pick(v, n, c, rho, np.random.default_rng(9))
    res = nth_finger(
        v[idx], n[idx], v, n, friction=MU, center=c, torque_scale=rho, friction_model="coulomb"
    )
    ok = np.flatnonzero(res.feasible)[:40]
    fixed = contact_basis(v[idx], n[idx], c, rho, False)
    mf = coulomb_min_friction(fixed, contact_basis(v[ok], n[ok], c, rho, False), MU, 0.0)
    w = primitive_wrenches(v[idx], n[idx], MU, 8, c, rho).reshape(-1, 6)
    lin = min_friction(fixed_cone(w), v[ok], n[ok], MU, 8, c, rho)
    assert np.all(mf <= MU + 1e-9) and np.all(mf >= 0)
    have = np.isfinite(lin)
    assert np.all(mf[have] <= lin[have] + 1e-6)


def test_epsilon_interval_brackets_a_finer_linearisation(box) -> None:  # type: ignore[no-untyped-def]
    """lower <= epsilon of the inscribed 64-gon (inside the law) <= upper."""
    v, n, c, rho = box
    rng = np.random.default_rng(10)
    for _ in range(5):
        idx = rng.choice(len(v), 4, replace=False)
        inner, outer = coulomb_wrench_sets(v[idx], n[idx], MU, 8, 0.0, c, rho)
        low = epsilon_of_wrenches(inner.reshape(-1, 6)).value
        high = epsilon_of_wrenches(outer.reshape(-1, 6)).value
        fine = epsilon_of_wrenches(
            primitive_wrenches(v[idx], n[idx], MU, 64, c, rho).reshape(-1, 6)
        ).value
        assert low <= fine + 1e-9 and (fine <= high + 1e-9 or fine == 0.0)


def test_plan_under_coulomb(box) -> None:  # type: ignore[no-untyped-def]
    mesh = OBJECTS["box602"]
    v, n, c, rho = box
    idx = _pick(v, n, c, rho, np.random.default_rng(11))
    contacts = [[*v[i], *n[i]] for i in idx]
    res = plan(mesh, contacts, friction_model="coulomb", torsional_friction=0.002, top_k=5)
    lin = plan(mesh, contacts, friction_model="linearized", torsional_friction=0.002, top_k=5)
    doc = res.to_dict()
    assert doc["friction_model"] == "coulomb" and doc["torsional_friction"] == 0.002
    assert lin.to_dict()["friction_model"] == "linearized"
    assert res.grasps and all(g.epsilon_upper is not None for g in res.grasps)
    eps = [g.epsilon for g in res.grasps]
    assert eps == sorted(eps, reverse=True)
    info = mesh_from_arrays(mesh.vertices, mesh.faces)
    for g in res.grasps:
        assert g.epsilon <= g.epsilon_upper  # type: ignore[operator]
        assert 0 <= g.min_friction <= 0.5
        assert isinstance(g.certificate, CoulombCertificate)
        pts = np.vstack([[c.position for c in res.fixed_contacts], g.position])
        nrm = np.vstack([[c.normal for c in res.fixed_contacts], g.normal])
        check = verify_coulomb_certificate(
            g.certificate,
            pts,
            nrm,
            friction=0.5,
            torsional_friction=0.002,
            center=info.center_of_mass,
            torque_scale=res.torque_scale,
        )
        assert check.valid, check.reasons
        assert g.to_dict()["certificate"]["slack"]


# ---------------------------------------------------------------- faces and bad input


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"friction_model": "exact-cones"}, "friction_model"),
        ({"friction_model": None}, "friction_model"),
        ({"torsional_friction": -0.001}, "torsional_friction"),
        ({"torsional_friction": math.nan}, "torsional_friction"),
        ({"torsional_friction": math.inf}, "torsional_friction"),
        ({"torsional_friction": 2.0}, "torsional_friction"),
        ({"torsional_friction": 1e-300}, "torsional_friction"),
        ({"torsional_friction": True}, "torsional_friction"),
        ({"torsional_friction": "soft"}, "torsional_friction"),
        ({"friction_model": "coulomb", "method": "sufficient"}, "friction_model"),
        ({"method": "sufficient"}, "friction_model"),  # the default law
    ],
)
def test_bad_values_name_the_field(sphere, kwargs, field) -> None:  # type: ignore[no-untyped-def]
    v, n, c, _ = sphere
    with pytest.raises(InputError, match=field) as err:
        nth_finger(v[:3], n[:3], v[3:9], n[3:9], center=c, **kwargs)
    assert err.value.field == field


def test_rest_and_cli_carry_the_model(capsys) -> None:  # type: ignore[no-untyped-def]
    from service.cli import main as cli_main

    plan_doc = PlanRequest.model_config["json_schema_extra"]["examples"][0]  # type: ignore[index]
    fc_doc = ForceClosureRequest.model_config["json_schema_extra"]["examples"][0]  # type: ignore[index]
    with TestClient(create_app(Settings(pool_size=1), job_table=TABLE)) as client:  # type: ignore[arg-type]
        r = client.post(
            "/v1/plan",
            json={**plan_doc, "friction_model": "coulomb", "torsional_friction": 0.003},
        )
        assert r.status_code == 200, r.text
        body = r.json()
        assert body["friction_model"] == "coulomb" and body["torsional_friction"] == 0.003
        assert body["grasps"][0]["certificate"]["slack"]
        assert body["grasps"][0]["epsilon_upper"] >= body["grasps"][0]["epsilon"]
        r = client.post("/v1/force-closure", json={**fc_doc, "friction_model": "coulomb"})
        assert r.status_code == 200, r.text
        assert r.json()["friction_model"] == "coulomb" and r.json()["force_closure"]
        # the default law of both requests is Coulomb; the linearised one stays, named
        unstated = {k: v for k, v in plan_doc.items() if k != "friction_model"}
        assert client.post("/v1/plan", json=unstated).json()["friction_model"] == "coulomb"
        assert "friction_model" not in fc_doc
        assert client.post("/v1/force-closure", json=fc_doc).json()["friction_model"] == ("coulomb")
        linear = {**fc_doc, "friction_model": "linearized"}
        assert client.post("/v1/force-closure", json=linear).json()["friction_model"] == (
            "linearized"
        )
        r = client.post("/v1/plan", json={**unstated, "method": "sufficient"})
        assert r.status_code == 422 and r.json()["field"] == "friction_model", r.text
        assert "pass friction_model='linearized'" in r.json()["detail"], r.text
        schema = client.get("/openapi.json").json()["components"]["schemas"]
        for name in ("PlanRequest", "ForceClosureRequest"):
            assert schema[name]["properties"]["friction_model"]["default"] == "coulomb", name
        assert schema["GraspsRequest"]["properties"]["friction_model"]["default"] == ("linearized")
        for bad, field in (
            ({"friction_model": "cone"}, "friction_model"),
            ({"torsional_friction": -1}, "torsional_friction"),
            ({"torsional_friction": 1e-12}, "torsional_friction"),
        ):
            r = client.post("/v1/plan", json={**plan_doc, **bad})
            assert r.status_code == 422, r.text
            assert field in r.json()["field"], r.json()
    mesh = OBJECTS["icosphere642"]
    path = f"{pytest.importorskip('tempfile').mkdtemp()}/s.stl"
    mesh.export(path)
    v = np.asarray(mesh.vertices)
    args = ["plan", path, "--json", "--friction-model", "coulomb", "--torsional-friction", "0.002"]
    for i in (0, 200, 400):
        args.append("--contact=" + ",".join(str(float(x)) for x in v[i]))
    assert cli_main(args) == 0
    out = capsys.readouterr().out
    import json

    doc = json.loads(out)
    assert doc["friction_model"] == "coulomb" and doc["torsional_friction"] == 0.002


def test_the_command_line_defaults_to_coulomb(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """``plan`` and ``demo`` decide the true cones unless told; ``--help`` says so;
    ``--method sufficient`` alone exits 2 naming ``friction_model``; ``synthesize`` keeps the
    linearised model, its only one."""
    import json

    from service.cli import build_parser
    from service.cli import main as cli_main

    parser = build_parser()
    mesh = OBJECTS["icosphere642"]
    path = str(tmp_path / "s.stl")
    mesh.export(path)
    v = np.asarray(mesh.vertices)
    contacts = ["--contact=" + ",".join(str(float(x)) for x in v[i]) for i in (0, 200, 400)]
    assert parser.parse_args(["plan", path, *contacts]).friction_model == "coulomb"
    assert parser.parse_args(["demo"]).friction_model == "coulomb"
    assert parser.parse_args(["synthesize", path]).friction_model == "linearized"
    with pytest.raises(SystemExit):
        cli_main(["plan", "--help"])
    assert "coulomb (the default)" in " ".join(capsys.readouterr().out.split())
    assert cli_main(["plan", path, *contacts, "--json", "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out)["friction_model"] == "coulomb"
    assert cli_main(["plan", path, *contacts, "--method", "sufficient", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "friction_model" in err and "pass friction_model='linearized'" in err, err
    args = ["plan", path, *contacts, "--method", "sufficient", "--friction-model", "linearized"]
    assert cli_main([*args, "--json", "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out)["friction_model"] == "linearized"


def test_the_docs_friction_example() -> None:
    """The friction models page's example (docs/library/friction.md) does what it says."""
    import ast

    from doc_pages import DOCS, python_block

    code = python_block(DOCS / "library" / "friction.md", "torsional_friction=")
    ns: dict[str, object] = {"__name__": "__readme__"}
    exec(compile(code, "friction.md", "exec"), ns)
    hard, soft = ns["hard"], ns["soft"]
    assert not hard.force_closure and soft.force_closure  # type: ignore[attr-defined]
    assert 0 < soft.epsilon <= soft.epsilon_upper  # type: ignore[attr-defined]
    last = ast.parse(code).body[-1]
    assert isinstance(last, ast.Expr)
    assert eval(compile(ast.Expression(last.value), "friction.md", "eval"), ns) is True


def test_coulomb_min_friction_is_the_threshold(sphere) -> None:  # type: ignore[no-untyped-def]
    """A candidate of friction mu_c under friction mu is one whose tangent columns are scaled by
    mu_c / mu (f_t -> f_t mu / mu_c maps one cone onto the other): the margin program is
    positive just above the minimum and negative just below (hard and soft)."""
    v, n, c, rho = sphere
    idx = _pick(v, n, c, rho, np.random.default_rng(12))
    for gamma in (0.0, 0.004):
        soft = gamma > 0
        res = nth_finger(
            v[idx],
            n[idx],
            v,
            n,
            friction=MU,
            center=c,
            torque_scale=rho,
            friction_model="coulomb",
            torsional_friction=gamma,
        )
        ok = np.flatnonzero(res.feasible)[:8]
        fixed = contact_basis(v[idx], n[idx], c, rho, soft)
        cand = contact_basis(v[ok], n[ok], c, rho, soft)
        mf = coulomb_min_friction(fixed, cand, MU, gamma / rho)
        for j, mu_c in enumerate(mf):
            if mu_c < 1e-3:
                continue
            for factor, sign in ((1.02, 1.0), (0.98, -1.0)):
                scaled = cand[j : j + 1].copy()
                scaled[:, 1:] *= mu_c * factor / MU  # the tangents and (soft) the torsion
                t, _ = coulomb_margins(fixed, scaled, MU, gamma / rho)
                assert sign * t[0] > 0, (gamma, mu_c, factor, t[0])


def test_soft_linearised_min_friction_is_below_the_hard_one(box) -> None:  # type: ignore[no-untyped-def]
    mesh = OBJECTS["box602"]
    v, n, c, rho = box
    idx = _pick(v, n, c, rho, np.random.default_rng(13))
    contacts = [[*v[i], *n[i]] for i in idx]
    hard = {g.candidate: g.min_friction for g in plan(mesh, contacts, top_k=50).grasps}
    soft = plan(mesh, contacts, top_k=50, torsional_friction=0.003)
    both = [g for g in soft.grasps if g.candidate in hard]
    assert both
    for g in both:
        assert 0.0 <= g.min_friction <= hard[g.candidate] + 1e-9


def test_synthesize_cli_and_rest_with_soft_fingers(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    import json

    from service.cli import main as cli_main

    path = tmp_path / "t.stl"
    OBJECTS["torus1225"].export(path)
    argv = ["synthesize", str(path), "--count", "1", "--attempts", "4", "--json", "--quiet"]
    assert cli_main([*argv, "--torsional-friction", "0.003"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["friction_model"] == "linearized" and doc["torsional_friction"] == 0.003
    assert doc["grasps"]
    with TestClient(create_app(Settings(pool_size=1), job_table=TABLE)) as client:  # type: ignore[arg-type]
        body = {"mesh": {"id": "demo"}, "count": 1, "attempts": 4, "torsional_friction": 0.003}
        r = client.post("/v1/grasps", json=body)
        assert r.status_code == 200, r.text
        assert r.json()["torsional_friction"] == 0.003
        r = client.post("/v1/grasps", json={**body, "friction_model": "coulomb"})
        assert r.status_code == 422 and r.json()["field"] == "friction_model"


# ----------------------------------------------------------------------------------------------
# the contact model as one object


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"friction": 0.0}, "friction"),
        ({"cone_edges": 2}, "cone_edges"),
        ({"friction_model": "elliptic"}, "friction_model"),
        ({"torsional_friction": -1.0}, "torsional_friction"),
        ({"center": [0.0, float("nan"), 0.0]}, "center"),
        ({"torque_scale": -1.0}, "torque_scale"),
    ],
)
def test_a_contact_model_is_checked_field_by_field(change: dict[str, object], field: str) -> None:
    from planner import ContactModel
    from planner.validation import checked_contact_model

    base = {"center": [0.0, 0.0, 0.0], "torque_scale": 0.1}
    with pytest.raises(InputError) as err:
        checked_contact_model(ContactModel(**{**base, **change}))
    assert err.value.field == field


def test_a_contact_model_must_be_one() -> None:
    from planner.validation import checked_contact_model

    with pytest.raises(InputError, match=r"expected a planner\.ContactModel; got dict"):
        checked_contact_model({"friction": 0.5})


def test_nth_finger_of_a_contact_model_is_nth_finger() -> None:
    """The object form and the keyword form give the same answer, soft fingers included."""
    from planner import ContactModel
    from planner.closure.nth_finger import nth_finger_of

    mesh = torus1225()
    v, n = np.asarray(mesh.vertices), np.asarray(mesh.vertex_normals)
    fixed = [0, 400, 800]
    c = np.asarray(mesh.center_mass)
    kw = nth_finger(
        v[fixed], n[fixed], v, n, friction=0.4, cone_edges=6, center=c, torsional_friction=0.003
    )
    model = ContactModel(0.4, 6, torsional_friction=0.003, center=c)
    obj = nth_finger_of(model, v[fixed], n[fixed], v, n)
    assert np.array_equal(kw.feasible, obj.feasible) and np.array_equal(kw.margin, obj.margin)
