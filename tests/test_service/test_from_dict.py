"""The results rebuilt from their JSON documents (``from_dict``, what the Python client returns):
``to_dict`` gives the document back exactly, what the document does not carry is empty and
flagged (``from_json``), and the rebuilt certificates still verify."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from planner import (
    Certificate,
    Contact,
    CoulombCertificate,
    DecidedBy,
    FingerModel,
    GraspEvaluation,
    MeshInfo,
    Plane,
    PlanParams,
    PlanResult,
    SynthesisResult,
    evaluate_grasp,
    mesh_from_arrays,
    plan,
    synthesize,
    verify_certificate,
)
from planner.geometry.objects import DEMO_CONTACT_VERTICES, DEMO_FINGER, torus1225

FOURTH = 1224  # a torus vertex that completes the demo contacts to force closure


def _json(doc: dict[str, Any]) -> dict[str, Any]:
    """The document as it comes over the wire."""
    out: dict[str, Any] = json.loads(json.dumps(doc, allow_nan=False))
    return out


@pytest.fixture(scope="module")
def demo() -> tuple[MeshInfo, list[Contact], float]:
    tri = torus1225()
    v = np.asarray(tri.vertices)
    info = mesh_from_arrays(v, np.asarray(tri.faces))
    return info, [Contact(v[i]) for i in DEMO_CONTACT_VERTICES], float(v[:, 2].min())


def _params(demo: tuple[MeshInfo, list[Contact], float], **options: Any) -> PlanParams:
    _, contacts, table = demo
    return PlanParams(
        contacts=(*contacts[:2], Contact(contacts[2].position, normal=[0.0, 0.0, 1.0])),
        finger=FingerModel(*DEMO_FINGER),
        obstacles=(Plane([0.0, 0.0, table], [0.0, 0.0, 1.0]),),
        top_k=5,
        **options,
    )


@pytest.mark.parametrize(
    "options",
    [{"friction_model": "linearized"}, {"torsional_friction": 0.005}],
    ids=["linearized", "coulomb-soft"],
)
def test_a_rebuilt_plan_gives_its_document_back(demo, options) -> None:  # type: ignore[no-untyped-def]
    info = demo[0]
    params = _params(demo, **options)
    result = plan(info, list(params.contacts), **params.options())
    assert result.grasps and not result.from_json
    for include in (False, True):
        doc = _json(result.to_dict(include_feasible=include))
        back = PlanResult.from_dict(doc, params)
        assert back.from_json
        assert back.to_dict(include_feasible=include) == doc
        assert np.array_equal(back.feasible, result.feasible if include else [])
    # what the document does not carry is empty; the settings come from the request
    for name in ("candidate_ids", "tested", "feasible_mask", "margin", "collision_free"):
        assert getattr(back, name).shape == (0,), name
    assert back.candidate_points.shape == back.candidate_normals.shape == (0, 3)
    assert (back.friction, back.cone_edges, back.method, back.rank_by, back.candidate_source) == (
        result.friction,
        result.cone_edges,
        result.method,
        result.rank_by,
        result.candidate_source,
    )
    assert [c.normal_given for c in back.fixed_contacts] == [False, False, True]
    assert [c.face for c in back.fixed_contacts] == [-1, -1, -1]
    # every rebuilt number is the library's, bit for bit
    for g, h in zip(result.grasps, back.grasps, strict=True):
        assert np.array_equal(g.position, h.position) and g.epsilon == h.epsilon
        assert g.epsilon_upper == h.epsilon_upper and g.robustness == h.robustness
        assert type(g.certificate) is type(h.certificate)


def test_a_rebuilt_certificate_still_verifies(demo) -> None:  # type: ignore[no-untyped-def]
    info = demo[0]
    params = _params(demo, friction_model="linearized")  # (bases: the polygons' certificates)
    doc = _json(plan(info, list(params.contacts), **params.options()).to_dict())
    back = PlanResult.from_dict(doc, params)
    fp = np.array([c.position for c in back.fixed_contacts])
    fn = np.array([c.normal for c in back.fixed_contacts])
    for g in back.grasps:
        assert isinstance(g.certificate, Certificate) and g.certificate.candidate == -1
        check = verify_certificate(
            g.certificate,
            fp,
            fn,
            g.position,
            g.normal,
            friction=back.friction,
            cone_edges=back.cone_edges,
            center=back.center_of_mass,
            torque_scale=back.torque_scale,
        )
        assert check.valid, check.reasons


def test_null_numbers_come_back_as_what_they_stood_for() -> None:
    """JSON has no nan or inf: a null epsilon is nan (qhull failed), a null robustness inf,
    a null clearance inf when checked and None when not."""
    grasp = {
        "rank": 1,
        "candidate": 7,
        "position": [0.0, 0.0, 0.0],
        "normal": [0.0, 0.0, 1.0],
        "epsilon": None,
        "margin": 0.5,
        "min_friction": 0.1,
        "robustness": None,
        "certificate": None,
        "collision_free": True,
        "clearance": None,
        "epsilon_upper": None,
    }
    from planner.pipeline.plan import Grasp

    g = Grasp.from_dict(grasp)
    assert math.isnan(g.epsilon) and g.robustness == math.inf and g.clearance == math.inf
    assert g.epsilon_upper is None and g.to_dict() == grasp
    unchecked = Grasp.from_dict({**grasp, "collision_free": None}, friction_model="coulomb")
    assert unchecked.clearance is None and unchecked.epsilon_upper is not None
    assert math.isnan(unchecked.epsilon_upper)
    assert unchecked.to_dict() == {**grasp, "collision_free": None}


@pytest.mark.parametrize("model", ["linearized", "coulomb"])
def test_a_rebuilt_evaluation_gives_its_document_back(demo, model) -> None:  # type: ignore[no-untyped-def]
    info, contacts, _ = demo
    grasp = [*contacts, Contact(np.asarray(info.mesh.vertices)[FOURTH])]
    ev = evaluate_grasp(info, grasp, friction_model=model)
    assert ev.force_closure
    doc = _json(ev.to_dict())
    back = GraspEvaluation.from_dict(doc)
    assert back.to_dict() == doc and back.from_json and back.contacts == ()
    if model == "coulomb":
        assert isinstance(back.certificate, CoulombCertificate)
        assert back.decided_by is ev.decided_by is DecidedBy.COULOMB_CONIC
        assert np.array_equal(back.certificate.forces, ev.certificate.forces)  # type: ignore[union-attr]
    else:
        assert isinstance(back.certificate, Certificate) and back.certificate.candidate == 0
        assert back.decided_by is DecidedBy.NOT_DECIDED  # not in the document
    # two contacts: not force closure, no certificate
    two = GraspEvaluation.from_dict(_json(evaluate_grasp(info, contacts[:2]).to_dict()))
    assert not two.force_closure and two.certificate is None


def test_a_document_without_a_friction_model_is_linearised(demo) -> None:  # type: ignore[no-untyped-def]
    """A plan or evaluation document written before ``friction_model`` and
    ``torsional_friction`` existed (every verdict linearised, hard fingers) is read as
    linearised, whatever the default of a new request is: its certificates are bases."""
    info, contacts, _ = demo
    params = _params(demo, friction_model="linearized")
    doc = _json(plan(info, list(params.contacts), **params.options()).to_dict())
    old = {k: v for k, v in doc.items() if k not in ("friction_model", "torsional_friction")}
    old["grasps"] = [{k: v for k, v in g.items() if k != "epsilon_upper"} for g in doc["grasps"]]
    back = PlanResult.from_dict(old, replace(params, friction_model="coulomb"))
    assert back.friction_model == "linearized" and back.torsional_friction == 0.0
    assert back.grasps and all(isinstance(g.certificate, Certificate) for g in back.grasps)
    assert all(g.epsilon_upper is None for g in back.grasps)
    assert back.to_dict() == doc  # the fields it lacked, as they were
    grasp = [*contacts, Contact(np.asarray(info.mesh.vertices)[FOURTH])]
    ev = _json(evaluate_grasp(info, grasp, friction_model="linearized").to_dict())
    gone = ("friction_model", "torsional_friction", "epsilon_upper")
    old_ev = GraspEvaluation.from_dict({k: v for k, v in ev.items() if k not in gone})
    assert old_ev.friction_model == "linearized" and old_ev.torsional_friction == 0.0
    assert isinstance(old_ev.certificate, Certificate) and old_ev.epsilon_upper is None
    assert old_ev.to_dict() == ev


def test_a_rebuilt_synthesis_gives_its_document_back(demo) -> None:  # type: ignore[no-untyped-def]
    info = demo[0]
    result = synthesize(info, fingers=3, count=2, seed=1, attempts=4, time_budget_s=60.0)
    assert result.grasps and not result.budget_exhausted
    doc = _json(result.to_dict())
    back = SynthesisResult.from_dict(doc, fingers=3, friction=0.5, cone_edges=8, attempts=4)
    assert back.to_dict() == doc and back.from_json
    assert (back.fingers, back.attempts, back.candidates_total) == (3, 4, 0)
    assert math.isnan(back.min_separation)
    for g, h in zip(result.grasps, back.grasps, strict=True):
        assert h.certificate.candidate == g.certificate.candidate  # its finger's candidate
        assert np.array_equal(h.points, g.points) and h.epsilon == g.epsilon
