"""What a plan's, an evaluation's and a synthesis' grasps hold (issue 24, item 4): the grip
force for ``load=`` and the payload for ``max_force=``, equal to planner.grip_force /
planner.payload called directly on the grasp's contacts about the mesh's centre of mass;
``rank_by="payload"``; bad input naming its field; documents without them as before."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from planner import (
    DEMO_CONTACT_VERTICES,
    DEMO_FINGER,
    Contact,
    FingerModel,
    InputError,
    Load,
    MeshInfo,
    Plane,
    evaluate_grasp,
    grip_force,
    mesh_from_arrays,
    payload,
    plan,
    synthesize,
    torus1225,
)
from planner.pipeline.holding import payload_pool


@pytest.fixture(scope="module")
def demo() -> tuple[MeshInfo, list[Contact], dict[str, Any]]:
    t = torus1225()
    info = mesh_from_arrays(np.asarray(t.vertices), np.asarray(t.faces))
    v = np.asarray(info.mesh.vertices)
    contacts = [Contact(v[i]) for i in DEMO_CONTACT_VERTICES]
    table = Plane([0.0, 0.0, float(v[:, 2].min())], [0.0, 0.0, 1.0])
    return info, contacts, {"finger": FingerModel(*DEMO_FINGER), "obstacles": (table,)}


def _contacts_of(result: Any, g: Any) -> tuple[np.ndarray, np.ndarray]:
    fp = np.array([c.position for c in result.fixed_contacts])
    fn = np.array([c.normal for c in result.fixed_contacts])
    return np.vstack([fp, g.position]), np.vstack([fn, g.normal])


@pytest.mark.parametrize(
    "physics",
    [
        {"friction_model": "linearized"},
        {"friction": 0.6},  # the default law, Coulomb
        {"torsional_friction": 0.004, "cone_edges": 6, "friction_model": "linearized"},
    ],
)
def test_a_plans_grip_force_and_payload_are_the_librarys(demo, physics) -> None:  # type: ignore[no-untyped-def]
    info, contacts, extra = demo
    load = Load(0.3, gravity=(0.0, -9.81, 0.0), acceleration=(0.0, 0.0, 1.0))
    limits = [8.0, 9.0, 10.0, 12.0]  # the fixed fingers, then the n-th
    result = plan(info, contacts, top_k=3, load=load, max_force=limits, **extra, **physics)
    assert len(result.grasps) == 3 and "forces" in result.timings_ms
    same = {
        "friction": physics.get("friction", 0.5),
        "friction_model": physics.get("friction_model", "coulomb"),
        "cone_edges": physics.get("cone_edges", 8),
        "torsional_friction": physics.get("torsional_friction", 0.0),
        "center": info.center_of_mass,
    }
    for g in result.grasps:
        pts, nrm = _contacts_of(result, g)
        grip = grip_force(pts, nrm, load=load, **same)
        held = payload(pts, nrm, max_force=limits, **same)
        assert g.grip_force == pytest.approx(grip.force, rel=1e-9)
        assert g.payload == pytest.approx(held.mass_kg, rel=1e-9)
        assert g.payload_direction is not None
        np.testing.assert_allclose(g.payload_direction, held.worst_direction)
        doc = g.to_dict()
        assert doc["grip_force"] == g.grip_force and doc["payload"] == g.payload
        assert doc["payload_direction"] == list(g.payload_direction)


def test_a_bare_mass_is_a_load(demo) -> None:  # type: ignore[no-untyped-def]
    info, contacts, extra = demo
    a = plan(info, contacts, top_k=2, load=0.3, **extra)
    b = plan(info, contacts, top_k=2, load=Load(0.3), **extra)
    assert [g.grip_force for g in a.grasps] == [g.grip_force for g in b.grasps]
    assert all(g.payload is None and "payload" not in g.to_dict() for g in a.grasps)


def test_without_load_or_max_force_the_plan_is_as_before(demo) -> None:  # type: ignore[no-untyped-def]
    info, contacts, extra = demo
    plain = plan(info, contacts, top_k=4, **extra)
    held = plan(info, contacts, top_k=4, load=0.2, max_force=10.0, **extra)
    assert "forces" not in plain.timings_ms
    for g, h in zip(plain.grasps, held.grasps, strict=True):
        doc = g.to_dict()
        assert not {"grip_force", "payload", "payload_direction"} & set(doc)
        assert g.grip_force is None and g.payload is None and g.payload_direction is None
        extra_keys = {k: v for k, v in h.to_dict().items() if k not in doc}
        assert set(extra_keys) == {"grip_force", "payload", "payload_direction"}
        assert {k: v for k, v in h.to_dict().items() if k in doc} == doc
    a, b = plain.to_dict(), held.to_dict()
    for d in (a, b):
        d.pop("timings_ms"), d.pop("grasps")
    assert a == b


def test_rank_by_payload_ranks_the_epsilon_pool_by_payload(demo) -> None:  # type: ignore[no-untyped-def]
    info, contacts, extra = demo
    k = 3
    ranked = plan(info, contacts, top_k=k, rank_by="payload", max_force=10.0, **extra)
    pool = plan(info, contacts, top_k=payload_pool(k), max_force=10.0, **extra)
    assert ranked.rank_by == "payload" and len(pool.grasps) == payload_pool(k) == 20
    masses = [g.payload for g in ranked.grasps]
    assert masses == sorted(masses, reverse=True)
    best = max(pool.grasps, key=lambda g: (g.payload, g.epsilon))
    assert ranked.grasps[0].candidate == best.candidate
    assert ranked.grasps[0].payload == pytest.approx(best.payload, rel=1e-12)
    by_candidate = {g.candidate: g.payload for g in pool.grasps}
    top = sorted(by_candidate.values(), reverse=True)[:k]
    assert masses == pytest.approx(top, rel=1e-12)
    assert all(by_candidate[g.candidate] == pytest.approx(g.payload) for g in ranked.grasps)
    # by epsilon, the first is not the heaviest holder (the ranking does change the answer)
    assert pool.grasps[0].candidate != ranked.grasps[0].candidate


def test_evaluate_grasp_reports_grip_force_and_payload(demo) -> None:  # type: ignore[no-untyped-def]
    info, contacts, _ = demo
    v = np.asarray(info.mesh.vertices)
    grasp = [*contacts, Contact(v[1224])]
    e = evaluate_grasp(info, grasp, load=0.3, max_force=10.0, friction_model="linearized")
    pts = np.array([c.position for c in e.contacts])
    nrm = np.array([c.normal for c in e.contacts])
    direct = grip_force(
        pts, nrm, load=Load(0.3), friction_model="linearized", center=info.center_of_mass
    )
    assert e.force_closure and e.grip_force == pytest.approx(direct.force, rel=1e-9)
    held = payload(
        pts, nrm, max_force=10.0, friction_model="linearized", center=info.center_of_mass
    )
    assert e.payload == pytest.approx(held.mass_kg, rel=1e-9)
    assert "grip_force" not in evaluate_grasp(info, grasp).to_dict()


def test_a_grasp_that_cannot_hold_says_so_plainly(demo) -> None:  # type: ignore[no-untyped-def]
    """Two hard fingers: no force holds the load against every gravity direction (a torque
    about the line through them); the grip force is inf (JSON null), the payload 0.0."""
    info, contacts, _ = demo
    e = evaluate_grasp(info, contacts[:2], load=0.3, max_force=10.0)
    assert not e.force_closure
    assert e.grip_force == math.inf and e.payload == 0.0
    doc = e.to_dict()
    assert doc["grip_force"] is None and doc["payload"] == 0.0
    back = type(e).from_dict(doc)
    assert back.grip_force == math.inf and back.to_dict() == doc


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"load": -0.3}, "load.mass_kg"),
        ({"load": Load(-1.0)}, "load.mass_kg"),
        ({"load": Load(0.3, gravity=(0.0, math.nan, 0.0))}, "load.gravity"),
        ({"load": "heavy"}, "load"),
        ({"max_force": 0.0}, "max_force"),
        ({"max_force": -2.0}, "max_force"),
        ({"max_force": [10.0, 10.0]}, "max_force"),
        ({"max_force": [10.0, 10.0, 0.0, 10.0]}, "max_force[2]"),
        ({"rank_by": "payload"}, "rank_by"),
        ({"rank_by": "payload", "load": 0.3}, "rank_by"),
    ],
)
def test_bad_forces_input_names_the_field(demo, options, field) -> None:  # type: ignore[no-untyped-def]
    info, contacts, _ = demo
    with pytest.raises(InputError) as err:
        plan(info, contacts, top_k=2, **options)
    assert err.value.field == field


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"load": -0.3}, "load.mass_kg"),
        ({"max_force": 0.0}, "max_force"),
        ({"max_force": [1.0, 2.0, 3.0, 4.0, 5.0]}, "max_force"),
        ({"rank_by": "payload"}, "rank_by"),
        ({"rank_by": "margin"}, "rank_by"),
    ],
)
def test_bad_synthesis_forces_input_names_the_field(demo, options, field) -> None:  # type: ignore[no-untyped-def]
    info = demo[0]
    with pytest.raises(InputError) as err:
        synthesize(info, fingers=4, count=2, attempts=2, clock=lambda: 0.0, **options)
    assert err.value.field == field
    if "rank_by" not in options:  # (an evaluation ranks nothing)
        with pytest.raises(InputError) as e2:
            evaluate_grasp(info, demo[1], **options)
        assert e2.value.field == field


def test_synthesis_reports_and_ranks_by_payload(demo) -> None:  # type: ignore[no-untyped-def]
    info = demo[0]
    common: dict[str, Any] = {"fingers": 4, "count": 3, "attempts": 8, "clock": lambda: 0.0}
    plain = synthesize(info, **common)
    held = synthesize(info, **common, load=0.3, max_force=10.0)
    ranked = synthesize(info, **common, rank_by="payload", max_force=10.0)
    assert [g.epsilon for g in plain.grasps] == [g.epsilon for g in held.grasps]
    assert all("payload" not in g.to_dict() for g in plain.grasps)
    for g in held.grasps:
        same = {"friction_model": "linearized", "center": info.center_of_mass}
        assert g.grip_force == pytest.approx(
            grip_force(g.points, g.normals, load=Load(0.3), **same).force, rel=1e-9
        )
        assert g.payload == pytest.approx(
            payload(g.points, g.normals, max_force=10.0, **same).mass_kg, rel=1e-9
        )
    masses = [g.payload for g in ranked.grasps]
    assert masses == sorted(masses, reverse=True) and masses[0] >= max(
        g.payload for g in held.grasps
    )
    assert [g.rank for g in ranked.grasps] == list(range(1, len(ranked.grasps) + 1))


def _plan_answers(result: Any) -> list[tuple[Any, ...]]:
    return [
        (g.candidate, g.epsilon, g.payload, tuple(np.asarray(g.payload_direction).tolist()))
        for g in result.grasps
    ]


@pytest.mark.parametrize("rank_by", ["epsilon", "payload"])
@pytest.mark.parametrize(
    ("mesh", "physics"),
    [
        ("torus", {"friction_model": "linearized"}),
        ("torus", {"friction_model": "coulomb", "friction": 0.6}),
        ("box", {"friction_model": "linearized"}),
        ("box", {"friction_model": "coulomb"}),
    ],
)
def test_a_plan_s_pruned_payloads_are_the_full_computation_s(
    demo, rank_by, mesh, physics, monkeypatch
) -> None:  # type: ignore[no-untyped-def]
    """The plan computes only the directions that can be a grasp's least (``least_only``):
    its grasps, their order, payloads and worst directions are those of every direction
    solved, bit for bit (the box: flat faces, antipodal pairs, ties between directions), and
    fewer directions are solved."""
    from planner.forces import simplex as fast
    from planner.geometry.objects import box602
    from planner.pipeline import holding as holding_module

    info, contacts, extra = demo
    if mesh == "box":
        box = box602()
        info = mesh_from_arrays(np.asarray(box.vertices), np.asarray(box.faces))
        v = np.asarray(info.mesh.vertices)
        contacts = [Contact(v[i]) for i in np.random.default_rng(0).choice(len(v), 3, False)]
        extra = {}
    solved: dict[bool, list[int]] = {True: [], False: []}
    real = fast.simplex_payloads

    def counted(*args: Any, least_only: bool = False, **kwargs: Any) -> Any:
        out = real(*args, least_only=least_only and not full[0], **kwargs)
        solved[not full[0]].append(int(out.solved.sum()))
        return out

    full = [False]
    monkeypatch.setattr(holding_module, "simplex_payloads", counted)
    kw = {"top_k": 5, "max_force": [8.0, 9.0, 10.0, 12.0], "rank_by": rank_by, **extra}
    pruned = plan(info, contacts, **kw, **physics)
    full[0] = True
    every = plan(info, contacts, **kw, **physics)
    assert len(pruned.grasps) == 5
    assert _plan_answers(pruned) == _plan_answers(every)
    assert pruned.warnings == every.warnings
    assert sum(solved[True]) < sum(solved[False])  # (the pruning was taken)
