"""Every bound once (planner/limits.py): the REST schema's bounds are the limits' HTTP maxima,
HTTP never accepts what the library refuses, and every library boundary applies the same bound."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from planner import InputError, ferrari_canny, limits, nth_finger, verify_certificate
from planner.geometry.objects import box602
from service.models import ForceClosureRequest, GraspsRequest, PlanRequest

BOUNDS = {name: value for name, value in vars(limits).items() if isinstance(value, limits.Bound)}


def _schema(model: Any) -> dict[str, Any]:
    doc: dict[str, Any] = model.model_json_schema()
    return doc


def _prop(doc: dict[str, Any], *path: str) -> dict[str, Any]:
    node = doc
    for key in path:
        node = node["properties"][key]
        if "$ref" in node:
            node = doc["$defs"][node["$ref"].rsplit("/", 1)[-1]]
        elif "anyOf" in node:  # optional: the non-null member
            (ref,) = [m for m in node["anyOf"] if "$ref" in m]
            node = doc["$defs"][ref["$ref"].rsplit("/", 1)[-1]]
    return node


def _number(doc: dict[str, Any], *path: str) -> dict[str, Any]:
    *parents, last = path
    node: dict[str, Any] = (_prop(doc, *parents) if parents else doc)["properties"][last]
    if "anyOf" in node:  # optional (null: the default, e.g. a hand's own finger count)
        (node,) = [m for m in node["anyOf"] if m.get("type") != "null"]
    return node


def test_http_never_accepts_more_than_the_library() -> None:
    assert len(BOUNDS) >= 10
    for name, b in BOUNDS.items():
        assert b.http_max <= b.hi, name
        assert (b.http_hi is None) or b.why, f"{name}: a tighter HTTP bound needs its reason"


@pytest.mark.parametrize(
    ("model", "path", "bound"),
    [
        (PlanRequest, ("friction",), limits.FRICTION),
        (PlanRequest, ("cone_edges",), limits.CONE_EDGES),
        (PlanRequest, ("top_k",), limits.TOP_K),
        (PlanRequest, ("bases", "count"), limits.BASES),
        (PlanRequest, ("candidates", "count"), limits.SAMPLES),
        (PlanRequest, ("candidates", "seed"), limits.SEED),
        (ForceClosureRequest, ("friction",), limits.FRICTION),
        (ForceClosureRequest, ("cone_edges",), limits.CONE_EDGES),
        (GraspsRequest, ("fingers",), limits.SYNTH_FINGERS),
        (GraspsRequest, ("count",), limits.SYNTH_COUNT),
        (GraspsRequest, ("friction",), limits.FRICTION),
        (GraspsRequest, ("cone_edges",), limits.CONE_EDGES),
        (GraspsRequest, ("time_budget_s",), limits.SYNTH_TIME_BUDGET_S),
        (GraspsRequest, ("candidates", "count"), limits.SAMPLES),
    ],
)
def test_the_schema_bounds_are_the_limits(model: Any, path: tuple[str, ...], bound: Any) -> None:
    field = _number(_schema(model), *path)
    low = "exclusiveMinimum" if bound.lo_open else "minimum"
    assert field[low] == bound.lo
    assert field["maximum"] == bound.http_max


@pytest.mark.parametrize(
    ("model", "bound"),
    [(PlanRequest, limits.PLAN_CONTACTS), (ForceClosureRequest, limits.GRASP_CONTACTS)],
)
def test_the_contact_counts_are_the_limits(model: Any, bound: Any) -> None:
    field = _schema(model)["properties"]["contacts"]
    # optional since a hand's fingertips may be the contacts: the array among anyOf's schemas
    arrays = [s for s in field.get("anyOf", [field]) if s.get("type") == "array"]
    assert len(arrays) == 1, field
    assert (arrays[0]["minItems"], arrays[0]["maxItems"]) == (bound.lo, bound.http_max)
    assert _schema(PlanRequest)["properties"]["obstacles"]["maxItems"] == limits.OBSTACLES.http_max


def _boundaries() -> dict[str, Callable[..., Any]]:
    mesh = box602()
    v, n = np.asarray(mesh.vertices), np.asarray(mesh.vertex_normals)
    fixed = [0, 300, 500]
    center = mesh.center_mass
    res = nth_finger(
        v[fixed], n[fixed], v[:50], n[:50], friction=0.5, cone_edges=4, center=center,
        friction_model="linearized",  # (a basis certificate for verify_certificate)
    )  # fmt: skip
    feasible = np.flatnonzero(res.feasible)
    cert = res.certificate(int(feasible[0])) if len(feasible) else None

    def nth(**kw: Any) -> Any:
        return nth_finger(v[fixed], n[fixed], v[:5], n[:5], center=center, **kw)

    def quality(**kw: Any) -> Any:
        return ferrari_canny(
            v[[*fixed, 7]], n[[*fixed, 7]], center=center, torque_scale=res.torque_scale, **kw
        )

    def verify(**kw: Any) -> Any:
        assert cert is not None
        return verify_certificate(
            cert,
            v[fixed],
            n[fixed],
            v[cert.candidate],
            n[cert.candidate],
            center=center,
            torque_scale=res.torque_scale,
            **kw,
        )

    return {"nth_finger": nth, "ferrari_canny": quality, "verify_certificate": verify}


@pytest.mark.parametrize("boundary", ["nth_finger", "ferrari_canny", "verify_certificate"])
def test_every_library_boundary_applies_the_same_bounds(boundary: str) -> None:
    call = _boundaries()[boundary]
    ok = {"friction": 0.5, "cone_edges": 4}
    call(**{**ok, "friction": limits.FRICTION.hi})  # the bound itself is accepted
    for field, bad in (
        ("friction", math.nextafter(limits.FRICTION.hi, math.inf)),
        ("friction", limits.FRICTION.lo),
        ("cone_edges", int(limits.CONE_EDGES.hi) + 1),
        ("cone_edges", int(limits.CONE_EDGES.lo) - 1),
    ):
        with pytest.raises(InputError) as info:
            call(**{**ok, field: bad})
        assert info.value.field == field, (boundary, field, bad)


def test_bounds_are_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        limits.FRICTION.hi = 1.0  # type: ignore[misc]
