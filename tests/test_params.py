"""One description of a plan request (planner.PlanParams): the library's plan(), the REST
request and the command line map to it and from it with one set of defaults. A field added to one
and not to the others fails here."""

from __future__ import annotations

import argparse
import inspect
import pickle
from dataclasses import fields
from typing import Any

import pytest

from planner import Box, Contact, FingerModel, Plane, PlanParams, plan
from planner.pipeline.params import DEFAULTS
from service.cli import CLI_FIELDS, build_parser, params_from_args
from service.models import PLAN_FIELDS, PlanRequest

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
    "friction_model": "coulomb",
    "torsional_friction": 0.004,
}
#: what the faces hold beside the request (output and execution options)
REST_EXTRA = {"mesh", "return_feasible", "return_heatmap"}
CLI_EXTRA = {"mesh", "units", "json", "feasible", "export", "quiet", "heatmap", "viewer", "open"}


def test_every_field_has_a_non_default_value() -> None:
    assert set(NON_DEFAULT) == FIELDS
    for name, value in NON_DEFAULT.items():
        if name != "contacts":
            assert value != DEFAULTS[name], name


def test_plan_takes_exactly_the_fields_with_the_same_defaults() -> None:
    sig = inspect.signature(plan).parameters
    assert set(sig) - {"mesh", "threads", "progress", "tol"} == FIELDS
    for name in FIELDS - {"contacts"}:
        assert sig[name].default == DEFAULTS[name] or (
            name == "obstacles" and tuple(sig[name].default) == DEFAULTS[name]
        ), name


def test_the_rest_request_maps_every_field() -> None:
    # snap_tolerance has no REST field: exposing it over HTTP changes the public contract
    assert set(PLAN_FIELDS) | {"snap_tolerance"} == FIELDS
    top = {where.split(".")[0] for where in PLAN_FIELDS.values()}
    assert set(PlanRequest.model_fields) == top | REST_EXTRA


def test_rest_round_trip() -> None:
    given = PlanParams(**{**NON_DEFAULT, "snap_tolerance": None})
    back = PlanRequest.from_params(given, {"id": "demo"}).to_params()
    assert back.describe() == given.describe()
    boxed = PlanParams(CONTACTS, obstacles=(Box([0.0, 0.0, -1.0], [1.0, 1.0, 0.5]),))
    assert PlanRequest.from_params(boxed, {"id": "x"}).to_params().describe() == boxed.describe()


def _dests(parser: argparse.ArgumentParser, command: str) -> set[str]:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {a.dest for a in sub.choices[command]._actions if a.dest != "help"}


@pytest.mark.parametrize("command", ["plan", "demo"])
def test_the_command_line_maps_every_field(command: str) -> None:
    assert set(CLI_FIELDS) == FIELDS
    mapped = {d for dests in CLI_FIELDS.values() for d in dests}
    # demo has no mesh file and its own contacts
    extra = CLI_EXTRA - ({"mesh", "units"} if command == "demo" else set())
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
    ):
        value = getattr(p, name)
        if value is not None:
            argv += ["--" + name.replace("_", "-"), str(value)]
    argv += ["--top", str(p.top_k)]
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
