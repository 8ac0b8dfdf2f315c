"""One description of a request (planner.PlanParams, SynthesisParams, EvaluationParams): the
library's plan(), synthesize() and evaluate_grasp(), the REST requests and the command line map
to it and from it with one set of defaults. A field added to one and not to the others fails
here."""

from __future__ import annotations

import argparse
import inspect
import pickle
from dataclasses import fields
from typing import Any

import numpy as np
import pytest

from planner import (
    Box,
    Contact,
    EvaluationParams,
    FingerModel,
    HandPose,
    InputError,
    Load,
    Plane,
    PlanParams,
    SynthesisParams,
    evaluate_grasp,
    plan,
    run_evaluation,
    run_plan,
    run_synthesis,
    synthesize,
)
from planner.pipeline.params import DEFAULTS, EVALUATION_DEFAULTS
from planner.synthesis import SYNTHESIS_DEFAULTS
from service.cli import (
    CLI_FIELDS,
    SYNTHESIS_CLI_FIELDS,
    build_parser,
    params_from_args,
    synthesis_params_from_args,
)
from service.models import (
    EVALUATION_FIELDS,
    PLAN_FIELDS,
    SYNTHESIS_FIELDS,
    ForceClosureRequest,
    GraspsRequest,
    HandIn,
    PlanRequest,
)

FIELDS = {f.name for f in fields(PlanParams)}
CONTACTS = (
    Contact([0.01, 0.02, 0.03]),
    Contact([-0.01, 0.0, 0.02], normal=[0.0, -1.0, 0.0]),
    Contact([0.0, 0.01, -0.02]),
)

#: a value other than the default for every field
NON_DEFAULT: dict[str, Any] = {
    "contacts": CONTACTS,
    "friction": 0.7,
    "cone_edges": 6,
    "method": "sufficient",
    "bases": 50,
    "selection": "random",
    "candidates": "surface",
    "samples": 300,
    "seed": 7,
    "finger": FingerModel(radius=0.005, length=0.02, clearance=0.002),
    "obstacles": (Plane([0.0, 0.0, -0.04], [0.0, 0.0, 1.0]),),
    "top_k": 7,
    "rank_by": "margin",
    "snap_tolerance": 0.003,
    "friction_model": "linearized",
    "torsional_friction": 0.004,
    "load": Load(0.3),
    "max_force": 12.5,
}
#: a load the command line cannot say (--mass is under the default gravity): REST and library
HEAVY_LOAD = Load(0.4, gravity=(0.0, -9.81, 0.0), acceleration=(0.5, 0.0, 1.0))
#: what the faces hold beside the request (output and execution options)
REST_EXTRA = {"mesh", "return_feasible", "return_heatmap"}
CLI_EXTRA = {"mesh", "units", "json", "feasible", "export", "quiet", "heatmap", "viewer", "open"}
#: a hand is an input beside the request's options, as the contacts are (it replaces them):
#: plan()'s ``hand``, the REST requests' ``hand`` and the command line's hand group
#: (docs/library/hand-plan.md)
PLAN_INPUTS = {"hand"}
CLI_HAND = {"hand", "wrist", "joints", "finger", "touching", "srdf"}


def test_every_field_has_a_non_default_value() -> None:
    assert set(NON_DEFAULT) == FIELDS
    for name, value in NON_DEFAULT.items():
        if name != "contacts":
            assert value != DEFAULTS[name], name


def test_plan_takes_exactly_the_fields_with_the_same_defaults() -> None:
    sig = inspect.signature(plan).parameters
    assert set(sig) - {"mesh", "threads", "progress", "tol"} == FIELDS | PLAN_INPUTS
    for name in FIELDS - {"contacts"}:
        assert sig[name].default == DEFAULTS[name] or (
            name == "obstacles" and tuple(sig[name].default) == DEFAULTS[name]
        ), name


def test_the_rest_request_maps_every_field() -> None:
    # snap_tolerance has no REST field: exposing it over HTTP changes the public contract
    assert set(PLAN_FIELDS) | {"snap_tolerance"} == FIELDS
    top = {where.split(".")[0] for where in PLAN_FIELDS.values()}
    assert set(PlanRequest.model_fields) == top | REST_EXTRA | PLAN_INPUTS


def test_the_rest_hand_is_the_libraries_and_the_command_lines() -> None:
    """REST ``hand``: a HandPose's fields (the model by its id), and the finger to plan; the
    same names as the command line's hand group (``--hand`` takes the model's file)."""
    pose = {f.name for f in fields(HandPose)}
    assert set(HandIn.model_fields) == (pose - {"hand"}) | {"id", "finger"}
    # --srdf: the command line reads an SRDF beside the model; the service has none (yet)
    assert {"hand" if n == "id" else n for n in HandIn.model_fields} == CLI_HAND - {"srdf"}
    assert "hand" in inspect.signature(run_plan).parameters  # what the worker calls
    assert "hand_finger" in inspect.signature(run_plan).parameters


def test_rest_round_trip() -> None:
    given = PlanParams(**{**NON_DEFAULT, "snap_tolerance": None})
    back = PlanRequest.from_params(given, {"id": "demo"}).to_params()
    assert back.describe() == given.describe()
    boxed = PlanParams(CONTACTS, obstacles=(Box([0.0, 0.0, -1.0], [1.0, 1.0, 0.5]),))
    assert PlanRequest.from_params(boxed, {"id": "x"}).to_params().describe() == boxed.describe()
    # a load with its own gravity and acceleration, one limit per contact (4: the n-th last)
    forces = PlanParams(CONTACTS, load=HEAVY_LOAD, max_force=(5.0, 6.0, 7.0, 8.0))
    back = PlanRequest.from_params(forces, {"id": "x"}).to_params()
    assert back.describe() == forces.describe() and back.load == HEAVY_LOAD
    # a bare mass is Load(mass)
    assert (
        PlanParams(CONTACTS, load=0.3).describe() == PlanParams(CONTACTS, load=Load(0.3)).describe()
    )


def _dests(parser: argparse.ArgumentParser, command: str) -> set[str]:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {a.dest for a in sub.choices[command]._actions if a.dest != "help"}


@pytest.mark.parametrize("command", ["plan", "demo"])
def test_the_command_line_maps_every_field(command: str) -> None:
    assert set(CLI_FIELDS) == FIELDS
    mapped = {d for dests in CLI_FIELDS.values() for d in dests}
    # demo has no mesh file and its own contacts
    extra = CLI_EXTRA - ({"mesh", "units"} if command == "demo" else set())
    extra |= CLI_HAND if command == "plan" else set()
    assert _dests(build_parser(), command) | {"contact"} == mapped | extra


def _argv(p: PlanParams) -> list[str]:
    """The command line of ``p`` (a horizontal +z plane is a --table)."""
    argv = ["plan", "mesh.stl"]
    for c in p.contacts:
        values = [*c.position, *([] if c.normal is None else c.normal)]
        argv.append("--contact=" + ",".join(str(float(v)) for v in values))
    for name in (
        "friction",
        "cone_edges",
        "method",
        "bases",
        "selection",
        "candidates",
        "samples",
        "seed",
        "rank_by",
        "snap_tolerance",
        "friction_model",
        "torsional_friction",
        "max_force",
    ):
        value = getattr(p, name)
        if value is not None:
            argv += ["--" + name.replace("_", "-"), str(value)]
    argv += ["--top", str(p.top_k)]
    if p.load is not None:
        assert isinstance(p.load, Load) and p.load == Load(p.load.mass_kg)  # --mass: gravity -z
        argv += ["--mass", str(p.load.mass_kg)]
    if p.finger is not None:
        argv += ["--finger-radius", str(p.finger.radius), "--finger-length", str(p.finger.length)]
        argv += ["--clearance", str(p.finger.clearance)]
    for o in p.obstacles:
        assert isinstance(o, Plane) and list(o.normal) == [0.0, 0.0, 1.0]
        argv.append(f"--table={float(o.point[2])}")
    return argv


def test_cli_round_trip() -> None:
    given = PlanParams(**NON_DEFAULT)
    args = build_parser().parse_args(_argv(given))
    assert params_from_args(args, args.contact).describe() == given.describe()


def test_one_set_of_defaults() -> None:
    library = PlanParams(CONTACTS).describe()
    rest = PlanRequest.model_validate(
        {
            "mesh": {"id": "demo"},
            "contacts": [{"position": list(c.position), "normal": c.normal} for c in CONTACTS],
        }
    ).to_params()
    args = build_parser().parse_args(_argv(PlanParams(CONTACTS))[:5])  # the contacts only
    cli = params_from_args(args, args.contact)
    assert rest.describe() == library
    assert cli.describe() == library
    finger = {"radius": 0.004}
    rest_finger = PlanRequest.model_validate(
        {
            "mesh": {"id": "demo"},
            "contacts": [{"position": list(c.position)} for c in CONTACTS],
            "finger": finger,
        }
    ).to_params()
    assert rest_finger.finger is not None
    assert (
        rest_finger.describe()["finger"]
        == PlanParams(CONTACTS, finger=FingerModel(radius=0.004)).describe()["finger"]
    )


def test_a_pickled_request_is_the_same_request() -> None:
    given = PlanParams(**NON_DEFAULT)
    assert pickle.loads(pickle.dumps(given)).describe() == given.describe()


# ----------------------------------------------------------------------------------------------
# synthesis (planner.SynthesisParams) and evaluation (planner.EvaluationParams)

SYNTH_FIELDS = {f.name for f in fields(SynthesisParams)}
EVAL_FIELDS = {f.name for f in fields(EvaluationParams)}

#: a value other than the default for every synthesis field
SYNTH_NON_DEFAULT: dict[str, Any] = {
    "fingers": 3,
    "count": 4,
    "friction": 0.7,
    "cone_edges": 6,
    "friction_model": "coulomb",
    "torsional_friction": 0.004,
    "finger": FingerModel(radius=0.005, length=0.02, clearance=0.002),
    "obstacles": (Plane([0.0, 0.0, -0.04], [0.0, 0.0, 1.0]),),
    "candidates": "surface",
    "samples": 300,
    "min_separation": 0.01,
    "strategy": "random",
    "attempts": 12,
    "seed": 7,
    "time_budget_s": 3.5,
    "rank_by": "payload",
    "load": Load(0.3),
    "max_force": 12.5,
}
EVAL_NON_DEFAULT: dict[str, Any] = {
    "contacts": CONTACTS,
    "friction": 0.7,
    "cone_edges": 6,
    "snap_tolerance": 0.003,
    "friction_model": "linearized",
    "torsional_friction": 0.004,
    "load": Load(0.3),
    "max_force": 12.5,
}
SYNTH_CLI_EXTRA = {"mesh", "units", "json", "quiet", "hand", "srdf", "simulate"}


def test_every_synthesis_and_evaluation_field_has_a_non_default_value() -> None:
    assert set(SYNTH_NON_DEFAULT) == SYNTH_FIELDS
    assert set(EVAL_NON_DEFAULT) == EVAL_FIELDS
    for name, value in SYNTH_NON_DEFAULT.items():
        assert value != SYNTHESIS_DEFAULTS[name], name
    for name, value in EVAL_NON_DEFAULT.items():
        if name != "contacts":
            assert value != EVALUATION_DEFAULTS[name], name


def test_synthesize_takes_exactly_the_fields_with_the_same_defaults() -> None:
    sig = inspect.signature(synthesize).parameters
    # a hand, as for plan (then fingers defaults to its number of fingers, else to 4)
    runs = {"mesh", "threads", "progress", "tol", "clock", "tuning"}
    runs |= {"simulate", "simulation"}  # with a hand: the MuJoCo check, a run option
    assert set(sig) - runs == SYNTH_FIELDS | PLAN_INPUTS
    assert sig["fingers"].default is None and SYNTHESIS_DEFAULTS["fingers"] == 4
    for name in SYNTH_FIELDS - {"fingers"}:
        assert sig[name].default == SYNTHESIS_DEFAULTS[name] or (
            name == "obstacles" and tuple(sig[name].default) == SYNTHESIS_DEFAULTS[name]
        ), name
    run = inspect.signature(run_synthesis).parameters
    assert set(run) == {"mesh", "params"} | (set(sig) - SYNTH_FIELDS - {"mesh"})


def test_evaluate_grasp_takes_exactly_the_fields_with_the_same_defaults() -> None:
    sig = inspect.signature(evaluate_grasp).parameters
    # a hand, as for plan, and the obstacles its links must stay out of (only with a hand)
    assert set(sig) - {"mesh", "tol"} == EVAL_FIELDS | PLAN_INPUTS | {"obstacles"}
    for name in EVAL_FIELDS - {"contacts"}:
        assert sig[name].default == EVALUATION_DEFAULTS[name], name
    assert set(inspect.signature(run_evaluation).parameters) == {"mesh", "params", "tol"}


def test_the_grasps_request_maps_every_synthesis_field_with_its_defaults() -> None:
    assert set(SYNTHESIS_FIELDS) == SYNTH_FIELDS
    top = {where.split(".")[0] for where in SYNTHESIS_FIELDS.values()}
    assert set(GraspsRequest.model_fields) == top | {"mesh"} | PLAN_INPUTS
    rest = GraspsRequest.model_validate({"mesh": {"id": "demo"}}).to_params()
    assert rest.describe() == SynthesisParams().describe()
    # with a hand, fingers not given is the hand's number of fingers, as for synthesize
    by_hand = GraspsRequest.model_validate({"mesh": {"id": "demo"}, "hand": {"id": "demo-hand"}})
    assert by_hand.to_params(hand_fingers=5).fingers == 5


def test_the_force_closure_request_maps_every_evaluation_field_with_its_defaults() -> None:
    # snap_tolerance has no REST field, as for plans
    assert set(EVALUATION_FIELDS) | {"snap_tolerance"} == EVAL_FIELDS
    assert set(ForceClosureRequest.model_fields) == set(EVALUATION_FIELDS) | {"mesh"} | PLAN_INPUTS
    doc = {"mesh": {"id": "demo"}, "contacts": [{"position": list(c.position)} for c in CONTACTS]}
    rest = ForceClosureRequest.model_validate(doc).to_params()
    assert (
        rest.describe() == EvaluationParams(tuple(Contact(c.position) for c in CONTACTS)).describe()
    )


def test_synthesis_and_evaluation_rest_round_trips() -> None:
    given = SynthesisParams(**SYNTH_NON_DEFAULT)
    back = GraspsRequest.from_params(given, {"id": "demo"}).to_params()
    assert back.describe() == given.describe()
    boxed = SynthesisParams(obstacles=(Box([0.0, 0.0, -1.0], [1.0, 1.0, 0.5]),), attempts=None)
    assert GraspsRequest.from_params(boxed, {"id": "x"}).to_params().describe() == boxed.describe()
    evaluation = EvaluationParams(**{**EVAL_NON_DEFAULT, "snap_tolerance": None})
    back_e = ForceClosureRequest.from_params(evaluation, {"id": "demo"}).to_params()
    assert back_e.describe() == evaluation.describe()
    heavy = SynthesisParams(load=HEAVY_LOAD, max_force=(1.0, 2.0, 3.0, 4.0))
    assert GraspsRequest.from_params(heavy, {"id": "x"}).to_params().describe() == heavy.describe()
    heavy_e = EvaluationParams(CONTACTS, load=HEAVY_LOAD, max_force=(1.0, 2.0, 3.0))
    back_h = ForceClosureRequest.from_params(heavy_e, {"id": "x"}).to_params()
    assert back_h.describe() == heavy_e.describe()
    with pytest.raises(ValueError, match="snap_tolerance"):
        ForceClosureRequest.from_params(EvaluationParams(**EVAL_NON_DEFAULT), {"id": "demo"})


def _synth_argv(p: SynthesisParams) -> list[str]:
    """The ``synthesize`` command line of ``p`` (a horizontal +z plane is a --table)."""
    argv = ["synthesize", "mesh.stl"]
    for name, dests in SYNTHESIS_CLI_FIELDS.items():
        value = getattr(p, name)
        if name in ("finger", "obstacles") or value is None:
            continue
        if name == "load":  # --mass: a load under the default gravity
            assert isinstance(value, Load) and value == Load(value.mass_kg)
            value = value.mass_kg
        argv += ["--" + dests[0].replace("_", "-"), str(value)]
    if p.finger is not None:
        argv += ["--finger-radius", str(p.finger.radius), "--finger-length", str(p.finger.length)]
        argv += ["--clearance", str(p.finger.clearance)]
    for o in p.obstacles:
        assert isinstance(o, Plane) and list(o.normal) == [0.0, 0.0, 1.0]
        argv.append(f"--table={float(o.point[2])}")
    return argv


def test_the_synthesize_command_maps_every_field_with_its_defaults() -> None:
    assert set(SYNTHESIS_CLI_FIELDS) == SYNTH_FIELDS
    mapped = {d for dests in SYNTHESIS_CLI_FIELDS.values() for d in dests}
    assert _dests(build_parser(), "synthesize") == mapped | SYNTH_CLI_EXTRA
    args = build_parser().parse_args(["synthesize", "mesh.stl"])
    assert synthesis_params_from_args(args).describe() == SynthesisParams().describe()


def test_synthesize_cli_round_trip() -> None:
    given = SynthesisParams(**SYNTH_NON_DEFAULT)
    args = build_parser().parse_args(_synth_argv(given))
    assert synthesis_params_from_args(args).describe() == given.describe()


def test_the_keyword_forms_are_the_object_forms() -> None:
    """synthesize / evaluate_grasp are built on run_synthesis / run_evaluation: the same
    documents (timings aside), and a wrong object is an InputError naming ``params``."""
    from planner.geometry.mesh import mesh_from_arrays
    from planner.geometry.objects import DEMO_CONTACT_VERTICES, torus1225

    t = torus1225()
    info = mesh_from_arrays(t.vertices, t.faces)
    options = {"fingers": 3, "count": 2, "attempts": 2, "friction": 0.6, "seed": 3}
    kw = synthesize(info, **options, clock=lambda: 0.0).to_dict()
    obj = run_synthesis(info, SynthesisParams(**options), clock=lambda: 0.0).to_dict()
    assert {**kw, "timings_ms": {}} == {**obj, "timings_ms": {}}
    contacts = [Contact(p) for p in np.asarray(t.vertices)[list(DEMO_CONTACT_VERTICES)]]
    e_kw = evaluate_grasp(info, contacts, friction=0.6).to_dict()
    e_obj = run_evaluation(info, EvaluationParams(tuple(contacts), friction=0.6)).to_dict()
    assert e_kw == e_obj
    for run, wrong in ((run_synthesis, PlanParams(CONTACTS)), (run_evaluation, {}), (run_plan, {})):
        with pytest.raises(InputError) as err:
            run(info, wrong)  # type: ignore[operator]
        assert err.value.field == "params"
