"""Property-based tests at the library boundary: arbitrary arrays (finite or not, any shape)
give a typed error or a valid result, never a crash or a NaN in the output."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from planner import PlannerError, nth_finger, plan
from planner.closure.quality import QualityStatus, ferrari_canny
from planner.geometry.mesh import mesh_from_arrays
from planner.geometry.objects import DEMO_CONTACT_VERTICES, torus1225

# one pytest-xdist process, in file order: the last test reads what the properties above saw
pytestmark = pytest.mark.xdist_group("test_properties")

SETTINGS = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

#: valid results seen per property (the last test checks each property reached some)
RESULTS: dict[str, int] = {}

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
tame = st.floats(min_value=-0.2, max_value=0.2, allow_nan=False, allow_infinity=False)


def any_array(max_rows: int = 6, max_cols: int = 7, elements=floats):  # type: ignore[no-untyped-def]
    shapes = st.one_of(
        st.tuples(st.integers(0, max_rows)),
        st.tuples(st.integers(0, max_rows), st.integers(0, max_cols)),
        st.tuples(st.integers(0, 3), st.integers(0, 3), st.integers(0, 3)),
    )
    return shapes.flatmap(lambda s: arrays(np.float64, s, elements=elements))


def rows3(min_rows: int, max_rows: int, elements=tame):  # type: ignore[no-untyped-def]
    return st.integers(min_rows, max_rows).flatmap(
        lambda n: arrays(np.float64, (n, 3), elements=elements)
    )


def _finite(*values) -> None:  # type: ignore[no-untyped-def]
    for v in values:
        assert np.all(np.isfinite(np.asarray(v, dtype=float))), v


def _pair(n_min: int, n_max: int):  # type: ignore[no-untyped-def]
    """Points and normals of one length (often valid), or two arbitrary arrays."""
    same = st.integers(n_min, n_max).flatmap(
        lambda n: st.tuples(
            arrays(np.float64, (n, 3), elements=tame),
            arrays(np.float64, (n, 3), elements=st.floats(-1, 1)),
        )
    )

    def seeded(args: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        n, seed = args
        rng = np.random.default_rng(seed)
        return rng.uniform(-0.1, 0.1, (n, 3)), rng.normal(size=(n, 3))

    # hypothesis drifts towards simple values (zeros); seeded draws stay generic
    generic = st.tuples(st.integers(n_min, n_max), st.integers(0, 2**32 - 1)).map(seeded)
    return st.one_of(generic, generic, same, st.tuples(any_array(), any_array()))


@SETTINGS
@given(
    fixed=_pair(2, 5),
    cand=_pair(0, 8),
    mu=st.one_of(st.floats(0.05, 2.0), st.floats(0.05, 2.0), floats),
    m=st.one_of(st.integers(3, 12), st.integers(-2, 70)),
)
def test_nth_finger_typed_error_or_finite_result(fixed, cand, mu, m) -> None:  # type: ignore[no-untyped-def]
    (fp, fn), (cp, cn) = fixed, cand
    try:
        res = nth_finger(fp, fn, cp, cn, friction=mu, cone_edges=m, center=np.zeros(3))
    except PlannerError:
        event("typed error")
        return
    event("result")
    _finite(res.margin, res.certificate_wrench, res.certificate_coefficients, res.torque_scale)
    assert res.feasible.shape == (len(cp),)
    assert np.all(res.margin[res.feasible] > 0) and np.all(res.margin[~res.feasible] == 0)
    RESULTS["nth_finger"] = RESULTS.get("nth_finger", 0) + 1


@SETTINGS
@given(
    contacts=_pair(2, 5),
    mu=st.one_of(st.floats(0.05, 2.0), floats),
    rho=st.one_of(st.floats(0.01, 1.0), floats),
)
def test_ferrari_canny_typed_error_or_valid_epsilon(contacts, mu, rho) -> None:  # type: ignore[no-untyped-def]
    pts, nrm = contacts
    try:
        eps = ferrari_canny(
            pts, nrm, friction=mu, cone_edges=6, center=np.zeros(3), torque_scale=rho
        )
    except PlannerError:
        event("typed error")
        return
    event("result")
    if eps.status is QualityStatus.QHULL_ERROR:
        assert math.isnan(eps.value) and not eps.force_closure and eps.message
    else:
        assert math.isfinite(eps.value) and eps.value >= 0
        assert eps.force_closure == (eps.value > 0)
    RESULTS["ferrari_canny"] = RESULTS.get("ferrari_canny", 0) + 1


def _seeded_mesh(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 40))
    vertices = rng.uniform(-0.1, 0.1, (n, 3))
    if rng.random() < 0.5:  # a valid closed mesh: the convex hull of the points
        import trimesh

        hull = trimesh.convex.convex_hull(vertices)
        return np.asarray(hull.vertices), np.asarray(hull.faces)
    return vertices, rng.integers(-1, n + 1, (int(rng.integers(1, 30)), 3))


@SETTINGS
@given(
    mesh=st.integers(0, 2**32 - 1).map(_seeded_mesh),
    vertices=st.one_of(any_array(12, 4), rows3(4, 12, st.floats(-1, 1))),
    faces=st.one_of(
        arrays(
            np.int64, st.tuples(st.integers(0, 12), st.integers(0, 4)), elements=st.integers(-3, 15)
        ),
        any_array(12, 4),
    ),
)
def test_mesh_from_arrays_typed_error_or_valid_mesh(mesh, vertices, faces) -> None:  # type: ignore[no-untyped-def]
    if faces.size % 2 == 0:  # half the time the seeded (mostly valid) mesh
        vertices, faces = mesh
    try:
        info = mesh_from_arrays(vertices, faces)
    except PlannerError:
        event("typed error")
        return
    event("result")
    RESULTS["mesh_from_arrays"] = RESULTS.get("mesh_from_arrays", 0) + 1
    _finite(info.center_of_mass, info.torque_scale, info.extents, np.asarray(info.mesh.vertices))
    assert len(info.mesh.faces) >= 4
    assert info.volume is None or (math.isfinite(info.volume) and info.volume > 0)


@pytest.fixture(scope="module")
def torus_info():  # type: ignore[no-untyped-def]
    t = torus1225()
    return mesh_from_arrays(np.asarray(t.vertices), np.asarray(t.faces))


@settings(max_examples=50, deadline=None, derandomize=True)
@given(data=st.data())
def test_plan_typed_error_or_json_without_nan(torus_info, data) -> None:  # type: ignore[no-untyped-def]
    v = np.asarray(torus_info.mesh.vertices)
    base = v[list(DEMO_CONTACT_VERTICES)]
    contacts = data.draw(
        st.one_of(
            any_array(5, 7),
            st.just(base),
            arrays(np.float64, (3, 3), elements=st.floats(-1e-3, 1e-3)).map(lambda d: base + d),
            st.lists(st.sampled_from(range(len(v))), min_size=3, max_size=5).map(lambda i: v[i]),
        )
    )
    friction = data.draw(st.one_of(st.floats(0.05, 1.5), floats))
    top_k = data.draw(st.integers(-1, 30))
    try:
        result = plan(torus_info, contacts, friction=friction, top_k=top_k, cone_edges=6)
    except PlannerError:
        event("typed error")
        return
    event("result")
    RESULTS["plan"] = RESULTS.get("plan", 0) + 1
    doc = result.to_dict(include_feasible=True)
    json.dumps(doc, allow_nan=False)  # raises on NaN or inf
    for g in result.grasps:
        assert g.margin > 0 and 0 <= g.min_friction <= friction


def test_every_property_reached_valid_results() -> None:
    """The strategies are not all garbage: each property saw some valid results (this test
    runs after the properties above, in file order)."""
    for name in ("nth_finger", "ferrari_canny", "mesh_from_arrays", "plan"):
        assert RESULTS.get(name, 0) >= 3, (name, RESULTS)
