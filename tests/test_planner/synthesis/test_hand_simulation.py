"""``synthesize(mesh, hand=..., simulate=True)``: every returned grasp carries its MuJoCo
verdict, the same as :func:`planner.simulate_grasp` gives for that grasp; the documents
round-trip (and stay as they were without the simulation); without MuJoCo the typed error,
before any search; the object's pieces made once per object; ``simulate="filter"`` never
returns a grasp that failed.

The torus's collision model is the simulator tests' 16 angular sectors (a stand-in for CoACD,
seconds on the torus); the searches run on a clock that never moves (the same work on any
machine).
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
import trimesh

from planner import (
    GraspSimulation,
    HandSynthesisResult,
    InputError,
    MissingDependencyError,
    Plane,
    SimulationOptions,
    demo_hand,
    simulate_grasp,
    synthesize,
)
from planner.geometry.mesh import MeshInfo, as_mesh_info
from planner.geometry.objects import torus1225
from planner.hands import Hand
from planner.hands.sim_scene import ConvexPieces
from planner.synthesis import hand_entry, hand_simulation

pytest.importorskip("mujoco")

MU, M = 0.5, 8
TABLE = Plane((0.0, 0.0, -0.02), (0.0, 0.0, 1.0))


def frozen() -> float:
    return 0.0


def torus_sectors(mesh: trimesh.Trimesh, n: int = 16) -> ConvexPieces:
    """The torus (axis z) as n overlapping angular sectors (as tests/test_planner/hands/
    test_simulate.py's): a stand-in for CoACD."""
    v = np.asarray(mesh.vertices)
    angle = np.arctan2(v[:, 1], v[:, 0])
    width = 2 * np.pi / n
    pieces = []
    for k in range(n):
        lo = -np.pi + k * width
        pick = ((angle - lo) % (2 * np.pi) <= width + 1e-3) | ((lo - angle) % (2 * np.pi) < 0.2)
        pieces.append(v[pick])
    return ConvexPieces(tuple(pieces), "coacd")


@pytest.fixture(scope="module")
def hand() -> Hand:
    return demo_hand()


@pytest.fixture(scope="module")
def torus() -> MeshInfo:
    return as_mesh_info(torus1225())


@pytest.fixture(scope="module")
def sectors(torus: MeshInfo) -> ConvexPieces:
    return torus_sectors(torus.mesh)


def _search(hand: Hand, torus: MeshInfo, **kwargs: Any) -> HandSynthesisResult:
    return synthesize(
        torus, hand=hand, count=3, friction=MU, cone_edges=M, obstacles=[TABLE], seed=0,
        clock=frozen, **kwargs,
    )  # fmt: skip


@pytest.fixture(scope="module")
def simulated(hand: Hand, torus: MeshInfo, sectors: ConvexPieces) -> HandSynthesisResult:
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(hand_entry, "object_pieces", lambda mesh, method: sectors)
        return _search(hand, torus, simulate=True)


def test_every_grasp_carries_the_verdict_simulate_grasp_gives(
    simulated: HandSynthesisResult, hand: Hand, torus: MeshInfo, sectors: ConvexPieces
) -> None:
    assert simulated.grasps
    options = SimulationOptions(friction=MU)  # the request's friction by default
    for g in simulated.grasps:
        assert isinstance(g.simulated, GraspSimulation)
        direct = simulate_grasp(
            torus, hand, g.wrist, g.joints, hand.finger_names, options, pieces=sectors
        )
        s = g.simulated
        assert s.holds == direct.holds
        np.testing.assert_array_equal(s.held, direct.held)
        np.testing.assert_array_equal(s.translation, direct.translation)
        np.testing.assert_array_equal(s.rotation, direct.rotation)
        np.testing.assert_array_equal(s.directions, direct.directions)
        assert s.mass == direct.mass and s.collision_model == "coacd"
        assert s.success_rate == direct.success_rate
    assert "simulate" in simulated.timings_ms


def test_the_simulation_does_not_change_the_grasps(
    simulated: HandSynthesisResult, hand: Hand, torus: MeshInfo
) -> None:
    plain = _search(hand, torus)
    assert all(g.simulated is None for g in plain.grasps)
    assert [replace(g, simulated=None).to_dict() for g in simulated.grasps] == [
        g.to_dict() for g in plain.grasps
    ]
    assert all("simulated" not in g.to_dict() for g in plain.grasps)


def test_the_document_round_trips(simulated: HandSynthesisResult) -> None:
    doc = json.loads(json.dumps(simulated.to_dict()))
    assert all(set(g["simulated"]) >= {"holds", "held", "translation"} for g in doc["grasps"])
    back = HandSynthesisResult.from_dict(doc, friction=MU, cone_edges=M)
    assert back.to_dict() == doc
    for a, b in zip(back.grasps, simulated.grasps, strict=True):
        assert a.simulated is not None and b.simulated is not None
        assert a.simulated.holds == b.simulated.holds
        np.testing.assert_array_equal(a.simulated.held, b.simulated.held)
        np.testing.assert_array_equal(a.simulated.rotation, b.simulated.rotation)


def test_the_options_given_are_the_ones_simulated(
    hand: Hand, torus: MeshInfo, sectors: ConvexPieces, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(hand_entry, "object_pieces", lambda mesh, method: sectors)
    options = SimulationOptions(mass=0.05, directions=[(0.0, 0.0, -1.0)], friction=0.8)
    # attempts not given: the search resumes until a grasp passes the hold check (the first
    # start's grasp turns more than SearchTuning.hold_turn)
    r = synthesize(
        torus, hand=hand, count=1, friction=MU, cone_edges=M, obstacles=[TABLE],
        clock=frozen, simulate=True, simulation=options,
    )  # fmt: skip
    (g,) = r.grasps
    direct = simulate_grasp(
        torus, hand, g.wrist, g.joints, hand.finger_names, options, pieces=sectors
    )
    assert g.simulated is not None and g.simulated.mass == 0.05
    assert g.simulated.held.shape == (1,)
    np.testing.assert_array_equal(g.simulated.translation, direct.translation)


def test_without_mujoco_the_typed_error_names_simulate_before_any_search(
    hand: Hand, torus: MeshInfo, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now raises ImportError
    stages: list[str] = []
    with pytest.raises(MissingDependencyError, match=r"simulate=True.*grasp-planner\[sim\]") as e:
        _search(hand, torus, simulate=True, progress=lambda stage, ms: stages.append(stage))
    assert e.value.package == "mujoco" and isinstance(e.value, ImportError)
    assert stages == []


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"simulate": "yes"}, "simulate"),
        ({"simulate": 1}, "simulate"),
        ({"simulate": True, "simulation": {"mass": 0.1}}, "simulation"),
        ({"simulation": SimulationOptions()}, "simulation"),
    ],
)
def test_bad_simulation_arguments_name_their_field(
    kwargs: dict[str, Any], field: str, hand: Hand, torus: MeshInfo
) -> None:
    with pytest.raises(InputError) as info:
        _search(hand, torus, **kwargs)
    assert info.value.field == field


def test_the_simulation_needs_a_hand(torus: MeshInfo) -> None:
    with pytest.raises(InputError, match="give hand=") as info:
        synthesize(torus, simulate=True)
    assert info.value.field == "simulate"


def test_the_pieces_are_made_once_per_object(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []
    real = hand_simulation.convex_pieces

    def counted(mesh: trimesh.Trimesh, method: Any = "auto") -> ConvexPieces:
        calls.append(method)
        return real(mesh, method)

    monkeypatch.setattr(hand_simulation, "convex_pieces", counted)
    monkeypatch.setattr(hand_simulation, "_PIECES", type(hand_simulation._PIECES)())
    box = trimesh.creation.box((0.04, 0.05, 0.06))
    first = hand_simulation.object_pieces(box, "auto")
    again = hand_simulation.object_pieces(trimesh.creation.box((0.04, 0.05, 0.06)), "auto")
    other = hand_simulation.object_pieces(trimesh.creation.box((0.04, 0.05, 0.07)), "auto")
    assert again is first and other is not first
    assert calls == ["auto", "auto"]
    hand_simulation.object_pieces(box, "hull")
    assert len(calls) == 3


#: a stricter rule than the default (2 mm, 1.5 degrees), so that some of the torus's grasps
#: fail and the filter has something to leave out
STRICT = SimulationOptions(friction=MU, max_translation=0.002, max_rotation=math.radians(1.5))


@pytest.fixture(scope="module")
def filtered(hand: Hand, torus: MeshInfo, sectors: ConvexPieces) -> HandSynthesisResult:
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(hand_entry, "object_pieces", lambda mesh, method: sectors)
        return _search(hand, torus, simulate="filter", simulation=STRICT)


def test_the_filter_never_returns_a_grasp_that_failed(
    filtered: HandSynthesisResult, hand: Hand, torus: MeshInfo, sectors: ConvexPieces
) -> None:
    assert filtered.grasps
    for g in filtered.grasps:
        assert g.simulated is not None and g.simulated.holds
        direct = simulate_grasp(
            torus, hand, g.wrist, g.joints, hand.finger_names, STRICT, pieces=sectors
        )
        assert direct.holds
        np.testing.assert_array_equal(g.simulated.translation, direct.translation)
    assert [g.rank for g in filtered.grasps] == list(range(1, len(filtered.grasps) + 1))
    # some failed and were left out, and the result says how many were tried
    assert filtered.grasps_simulated > filtered.grasps_holding >= len(filtered.grasps)
    assert any("did not hold in simulation" in w for w in filtered.warnings)
    doc = filtered.to_dict()
    assert doc["simulated"] == {
        "grasps": filtered.grasps_simulated,
        "holding": filtered.grasps_holding,
    }
    assert HandSynthesisResult.from_dict(doc, friction=MU, cone_edges=M).to_dict() == doc


def test_the_filter_keeps_what_holds_of_what_simulate_true_returns(
    hand: Hand, torus: MeshInfo, sectors: ConvexPieces, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With ``attempts`` given the search does not resume: the filter returns exactly the
    grasps ``simulate=True`` marks as holding, in the same order."""
    monkeypatch.setattr(hand_entry, "object_pieces", lambda mesh, method: sectors)
    every = _search(hand, torus, attempts=6, simulate=True, simulation=STRICT)
    kept = _search(hand, torus, attempts=6, simulate="filter", simulation=STRICT)
    holding = [g for g in every.grasps if g.simulated is not None and g.simulated.holds]
    assert len(holding) < len(every.grasps)  # the rule is strict enough to leave some out
    assert [g.contacts[0].candidate for g in kept.grasps][: len(holding)] == [
        g.contacts[0].candidate for g in holding
    ]
