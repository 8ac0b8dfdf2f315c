"""How verdicts were reached: one DecidedBy enum for the engine's codes and whole grasps."""

from __future__ import annotations

import numpy as np

from planner import Contact, DecidedBy, MeshInfo, evaluate_grasp, mesh_from_arrays, nth_finger
from planner.closure.verdict import DECIDED_BY
from planner.geometry.objects import DEMO_CONTACT_VERTICES, torus1225


def _demo() -> tuple[MeshInfo, np.ndarray, np.ndarray]:
    t = torus1225()
    info = mesh_from_arrays(np.asarray(t.vertices), np.asarray(t.faces))
    return info, np.asarray(t.vertices), np.asarray(t.vertex_normals)


def test_every_engine_code_is_described_and_the_hull_code_is_not_an_engine_code() -> None:
    assert set(DECIDED_BY) == {int(d) for d in DecidedBy} - {DecidedBy.HULL}


def test_nth_finger_codes_are_members() -> None:
    info, v, n = _demo()
    fixed = list(DEMO_CONTACT_VERTICES)
    for method in ("exact", "sufficient"):
        res = nth_finger(
            v[fixed],
            n[fixed],
            v,
            n,
            center=info.center_of_mass,
            method=method,
            friction_model="linearized",  # the engine's codes (Coulomb has its own two)
        )
        codes = {int(c) for c in np.unique(res.decided_by)}
        assert codes <= set(DECIDED_BY)
        accepted = {DecidedBy.SUFFICIENT_BASIS, DecidedBy.EXACT_VERTEX, DecidedBy.EXACT_CLIP}
        assert np.array_equal(res.feasible, np.isin(res.decided_by, list(accepted)))


def test_a_whole_grasp_says_how_it_was_decided() -> None:
    info, v, _ = _demo()
    four = [Contact(position=v[i]) for i in (*DEMO_CONTACT_VERTICES, 1224)]
    exact = evaluate_grasp(info, four, friction_model="linearized")
    assert exact.force_closure and exact.decided_by in (
        DecidedBy.EXACT_VERTEX,
        DecidedBy.EXACT_CLIP,
    )
    two = evaluate_grasp(info, four[:2], friction_model="linearized")  # the hull decides
    assert two.decided_by is DecidedBy.HULL and not two.force_closure
    coulomb = evaluate_grasp(info, four)  # the default law: one conic program
    assert coulomb.force_closure and coulomb.decided_by is DecidedBy.COULOMB_CONIC
