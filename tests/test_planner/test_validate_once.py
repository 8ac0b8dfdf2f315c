"""Each input is checked once, at the public boundary: plan() and evaluate_grasp check their
physics arguments themselves, once, and call nth_finger's trusted core (``decide``), which
gives bit for bit the answer of the public nth_finger."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import planner.closure.nth_finger as nf
import planner.closure.quality as quality
import planner.pipeline.grasp as grasp
import planner.pipeline.plan as plan_module
import planner.validation as validation
from planner import InputError, evaluate_grasp, nth_finger, plan
from planner.geometry.mesh import MeshInfo, mesh_from_arrays
from planner.geometry.objects import DEMO_CONTACT_VERTICES, torus1225


@pytest.fixture(scope="module")
def torus() -> MeshInfo:
    t = torus1225()
    return mesh_from_arrays(np.asarray(t.vertices), np.asarray(t.faces))


def _counting(monkeypatch: pytest.MonkeyPatch, module: Any, name: str, calls: Counter[str]) -> None:
    """Wrap ``module.name`` so that every call is counted under the checked field's name (its
    second argument) or, for functions without one, under ``name``."""
    real: Callable[..., Any] = getattr(module, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        field = args[1] if len(args) > 1 and isinstance(args[1], str) else name
        calls[field] += 1
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, wrapper)


def test_plan_enters_nth_fingers_checks_once(
    torus: MeshInfo, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: Counter[str] = Counter()
    for name in ("checked_query", "checked_options", "unit_normals", "as_rows", "bounded_float"):
        _counting(monkeypatch, nf, name, calls)
    _counting(monkeypatch, plan_module, "checked_options", calls)  # plan's own reference
    contacts = np.asarray(torus.mesh.vertices)[list(DEMO_CONTACT_VERTICES)]
    res = plan(torus, contacts, friction=0.6, cone_edges=6, torsional_friction=0.002)
    assert calls["checked_options"] == 1
    assert calls["friction"] == 1  # in checked_options, nowhere else in nth_finger
    assert calls["checked_query"] == 0  # the arrays are the plan's own, already checked
    assert calls["fixed_points"] == calls["points"] == calls["torque_scale"] == 0
    assert calls["fixed_normals"] == calls["normals"] == 0
    assert res.friction == 0.6 and res.cone_edges == 6 and res.torsional_friction == 0.002
    # the errors still name the field, from the one check
    with pytest.raises(InputError) as err:
        plan(torus, contacts, friction=0.0)
    assert err.value.field == "friction"
    assert calls["checked_options"] == 2


def test_evaluate_grasp_checks_friction_and_cone_edges_once(
    torus: MeshInfo, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: Counter[str] = Counter()
    for module in (nf, quality, grasp, validation):
        for name in ("bounded_float", "bounded_int"):
            if hasattr(module, name):
                _counting(monkeypatch, module, name, calls)
    for name in ("checked_query", "checked_options", "unit_normals"):
        _counting(monkeypatch, nf, name, calls)
    contacts = np.asarray(torus.mesh.vertices)[list(DEMO_CONTACT_VERTICES)]
    out = evaluate_grasp(torus, contacts[:3], friction=0.8, cone_edges=8)
    assert calls["friction"] == 1 and calls["cone_edges"] == 1
    assert calls["checked_query"] == calls["checked_options"] == calls["normals"] == 0
    assert out.force_closure in (True, False) and out.torque_scale == torus.torque_scale


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"friction": 0.3, "cone_edges": 5},
        {"torsional_friction": 0.003},
        {"method": "sufficient", "bases": 40, "friction_model": "linearized"},
        {"friction_model": "linearized"},
    ],
)
def test_the_trusted_core_answers_as_the_public_nth_finger(
    torus: MeshInfo, kw: dict[str, Any]
) -> None:
    """plan() goes through the trusted core; the public nth_finger on the same arrays (the
    snapped contacts, the tested candidates) gives the same verdicts and margins, bit for bit."""
    contacts = np.asarray(torus.mesh.vertices)[list(DEMO_CONTACT_VERTICES)]
    res = plan(torus, contacts, top_k=3, **kw)
    fp = np.array([c.position for c in res.fixed_contacts])
    fn = np.array([c.normal for c in res.fixed_contacts])
    t = res.tested
    engine = {k: v for k, v in kw.items() if k != "candidates"}
    ref = nth_finger(
        fp,
        fn,
        res.candidate_points[t],
        res.candidate_normals[t],
        center=torus.center_of_mass,
        torque_scale=torus.torque_scale,
        **engine,
    )
    assert np.array_equal(res.feasible_mask[t], ref.feasible)
    assert res.margin[t].tobytes() == ref.margin.tobytes()


def test_normalised_rows_is_unit_normals_arithmetic() -> None:
    rng = np.random.default_rng(7)
    rows = rng.normal(size=(500, 3)) * rng.uniform(1e-6, 1e6, size=(500, 1))
    rows[0] = (1e300, 1e300, 0.0)  # the scaling keeps the norm from overflowing
    out = validation.normalised_rows(rows)
    assert out.tobytes() == validation.unit_normals(rows, "n", len(rows)).tobytes()
    assert np.allclose(np.linalg.norm(out, axis=1), 1.0)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("center_of_mass", np.array([np.nan, 0.0, 0.0])),
        ("center_of_mass", np.array([0.0, 0.0])),
        ("torque_scale", float("inf")),
        ("torque_scale", 0.0),
    ],
)
def test_a_hand_built_mesh_info_is_checked_at_the_boundary(
    torus: MeshInfo, field: str, value: Any
) -> None:
    """plan and evaluate_grasp trust a MeshInfo's centre and torque scale inside: a MeshInfo
    built by hand with bad ones is refused at the door, naming the field, never a silent NaN."""
    import dataclasses

    bad = dataclasses.replace(torus, **{field: value})
    name = "center" if field == "center_of_mass" else "torque_scale"
    v = np.asarray(torus.mesh.vertices)
    contacts = v[list(DEMO_CONTACT_VERTICES)]
    with pytest.raises(InputError) as plan_error:
        plan(bad, contacts, friction=0.5, top_k=3)
    assert plan_error.value.field == name
    with pytest.raises(InputError) as grasp_error:
        evaluate_grasp(bad, np.vstack([contacts, v[:1]]), friction=0.5)
    assert grasp_error.value.field == name
