"""Whole-grasp synthesis (planner.synthesis): every returned grasp re-checked by
methods that share nothing with the search (the classic hull test, the LP oracle, a fresh hull, the
certificate checker, the collision checker), diversity, determinism, invariance, the seeded
comparison of the two strategies on one budget, and the bad-input catalogue."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

import planner
from planner import InputError, nth_finger, verify_certificate
from planner.closure.classic import hull_force_closure, lp_force_closure
from planner.closure.quality import ferrari_canny
from planner.closure.wrenches import primitive_wrenches
from planner.geometry.collision import Box, FingerModel, Plane, check_fingers
from planner.geometry.mesh import MeshInfo, mesh_from_arrays
from planner.geometry.objects import box602, torus1225
from planner.synthesis import SearchTuning, SynthesisResult, grasp_distance, synthesize

MU, M = 0.5, 6
FINGER = FingerModel(radius=0.004, length=0.03, clearance=0.001)


def frozen() -> float:
    """A clock that never moves: the time budget never runs out (the run ends on its own)."""
    return 0.0


class StepClock:
    """A clock that advances ``step`` seconds at each reading: the budget runs out after the
    same work on any machine, however fast or loaded."""

    def __init__(self, step: float) -> None:
        self.step, self.now = step, 0.0

    def __call__(self) -> float:
        self.now += self.step
        return self.now


def _info(mesh: trimesh.Trimesh) -> MeshInfo:
    return mesh_from_arrays(np.asarray(mesh.vertices), np.asarray(mesh.faces))


@pytest.fixture(scope="module")
def torus() -> MeshInfo:
    return _info(torus1225())


@pytest.fixture(scope="module")
def box() -> MeshInfo:
    return _info(box602())


def _table(info: MeshInfo, lift: float = 0.0) -> Plane:
    z = float(np.asarray(info.mesh.vertices)[:, 2].min())
    return Plane([0.0, 0.0, z + lift], [0.0, 0.0, 1.0])


def _run(info: MeshInfo, **kw: Any) -> SynthesisResult:
    args: dict[str, Any] = {
        "fingers": 4,
        "count": 6,
        "friction": MU,
        "cone_edges": M,
        "finger": FINGER,
        "obstacles": [_table(info)],
        "seed": 7,
        "time_budget_s": 120.0,
        # 1 us a reading: 120 s would take 10^8 readings, so these runs end on their own
        "clock": StepClock(1e-6),
        **kw,
    }
    return synthesize(info, **args)


@pytest.fixture(scope="module")
def results(torus: MeshInfo, box: MeshInfo) -> dict[str, SynthesisResult]:
    """Seeded runs that end on their own (never on the budget): 3, 4 and 6 fingers, both
    strategies, two objects."""
    out = {
        "torus-4-guided": _run(torus, attempts=6),
        "torus-4-random": _run(torus, strategy="random", attempts=30),
        "box-3-guided": _run(box, fingers=3, count=4, attempts=4),
        "box-6-random": _run(box, fingers=6, count=4, strategy="random", attempts=12),
        "torus-5-guided": _run(torus, fingers=5, count=3, attempts=3),
    }
    for name, r in out.items():
        assert not r.budget_exhausted, (name, r.warnings)
    return out


CASES = ["torus-4-guided", "torus-4-random", "box-3-guided", "box-6-random", "torus-5-guided"]


def _mesh_of(name: str, torus: MeshInfo, box: MeshInfo) -> MeshInfo:
    return torus if name.startswith("torus") else box


def _wrenches(info: MeshInfo, points: np.ndarray, normals: np.ndarray, mu: float = MU) -> Any:
    return primitive_wrenches(
        points, normals, mu, M, info.center_of_mass, info.torque_scale
    ).reshape(-1, 6)


# ------------------------------------------------------------------------------ what it returns


@pytest.mark.parametrize("name", CASES)
def test_grasps_are_found_best_first(name: str, results: dict[str, SynthesisResult]) -> None:
    r = results[name]
    n = int(name.split("-")[1])
    assert r.grasps, r.warnings
    assert [g.rank for g in r.grasps] == list(range(1, len(r.grasps) + 1))
    eps = [g.epsilon for g in r.grasps]
    assert eps == sorted(eps, reverse=True) and eps[-1] > 0
    for g in r.grasps:
        assert len(g.contacts) == n and len(set(g.candidates.tolist())) == n
    assert r.fingers == n and r.timings_ms["total"] > 0


@pytest.mark.parametrize("name", CASES)
def test_every_grasp_is_force_closure_by_the_classic_tests(
    name: str, results: dict[str, SynthesisResult], torus: MeshInfo, box: MeshInfo
) -> None:
    """The hull test (Miller & Allen) and the LP oracle, which share no code with the search."""
    info = _mesh_of(name, torus, box)
    for g in results[name].grasps:
        w = _wrenches(info, g.points, g.normals)
        assert hull_force_closure(w).force_closure, g
        assert lp_force_closure(w).force_closure, g


@pytest.mark.parametrize("name", CASES)
def test_contacts_stand_on_their_candidates(
    name: str, results: dict[str, SynthesisResult], torus: MeshInfo, box: MeshInfo
) -> None:
    """Vertex candidates: each contact is the vertex it names, with trimesh's vertex normal."""
    info = _mesh_of(name, torus, box)
    v, vn = np.asarray(info.mesh.vertices), np.asarray(info.mesh.vertex_normals)
    for g in results[name].grasps:
        np.testing.assert_array_equal(g.points, v[g.candidates])
        np.testing.assert_allclose(g.normals, vn[g.candidates], atol=1e-12)


@pytest.mark.parametrize("name", CASES)
def test_epsilon_recomputed_independently(
    name: str, results: dict[str, SynthesisResult], torus: MeshInfo, box: MeshInfo
) -> None:
    """The reported epsilon is the Ferrari-Canny L1 epsilon: the same from
    :func:`planner.closure.quality.ferrari_canny` and from a fresh exact (not joggled) hull."""
    info = _mesh_of(name, torus, box)
    for g in results[name].grasps:
        e = ferrari_canny(
            g.points,
            g.normals,
            friction=MU,
            cone_edges=M,
            center=info.center_of_mass,
            torque_scale=info.torque_scale,
        )
        assert e.force_closure and e.value == pytest.approx(g.epsilon, abs=1e-8)
        hull = ConvexHull(_wrenches(info, g.points, g.normals))
        assert -float(hull.equations[:, -1].max()) == pytest.approx(g.epsilon, abs=1e-8)


@pytest.mark.parametrize("name", CASES)
def test_certificates_verify(
    name: str, results: dict[str, SynthesisResult], torus: MeshInfo, box: MeshInfo
) -> None:
    """Each certificate passes :func:`planner.verify_certificate` from the raw contacts; from
    4 fingers on it is the paper's form (the basis leaves the n-th finger out); a tampered one
    fails."""
    info = _mesh_of(name, torus, box)
    n = int(name.split("-")[1])
    kw = {
        "friction": MU,
        "cone_edges": M,
        "center": info.center_of_mass,
        "torque_scale": info.torque_scale,
    }
    for g in results[name].grasps:
        j = g.certificate_finger
        cert = g.certificate
        assert cert.candidate == g.contacts[j].candidate
        check = verify_certificate(cert, g.points, g.normals, g.points[j], g.normals[j], **kw)
        assert check.valid, check.reasons
        if n >= 4:
            assert j not in cert.basis[:, 0]
        # the same certificate for a finger 1 cm aside (along the surface) is refused
        side = np.cross(g.normals[j], [0.3, 0.5, 0.8])
        moved = g.points[j] + 0.01 * side / np.linalg.norm(side)
        bad = verify_certificate(cert, g.points, g.normals, moved, g.normals[j], **kw)
        assert not bad.valid


@pytest.mark.parametrize("name", ["torus-4-guided", "torus-4-random", "box-6-random"])
def test_any_finger_can_play_the_nth(
    name: str, results: dict[str, SynthesisResult], torus: MeshInfo, box: MeshInfo
) -> None:
    """With 4 or more fingers, each finger in turn is a feasible n-th finger for the others
    (whose wrenches reach rank 6), with a certificate that verifies."""
    info = _mesh_of(name, torus, box)
    kw = {
        "friction": MU,
        "cone_edges": M,
        "center": info.center_of_mass,
        "torque_scale": info.torque_scale,
    }
    for g in results[name].grasps[:3]:
        for j in range(len(g.contacts)):
            o = [k for k in range(len(g.contacts)) if k != j]
            res = nth_finger(
                g.points[o], g.normals[o], g.points[j : j + 1], g.normals[j : j + 1], **kw,
                friction_model="linearized",  # the synthesis' own law
            )  # fmt: skip
            assert res.feasible[0]
            cert = res.certificate(0)
            assert cert is not None
            assert verify_certificate(
                cert, g.points[o], g.normals[o], g.points[j], g.normals[j], **kw
            ).valid


@pytest.mark.parametrize("name", CASES)
def test_collisions_rechecked(
    name: str, results: dict[str, SynthesisResult], torus: MeshInfo, box: MeshInfo
) -> None:
    """Each finger, checked as the new one against the other fingers, the object and the
    table, is free; the reported clearance is the smallest finger-finger or finger-table
    distance, recomputed."""
    info = _mesh_of(name, torus, box)
    table = _table(info)
    for g in results[name].grasps:
        assert g.collision_free is True
        least = math.inf
        for i in range(len(g.contacts)):
            o = [k for k in range(len(g.contacts)) if k != i]
            rep = check_fingers(
                info,
                g.points[o],
                g.normals[o],
                g.points[i : i + 1],
                g.normals[i : i + 1],
                FINGER,
                [table],
            )
            assert rep.collision_free[0], (g.candidates, i)
            least = min(least, float(rep.clearance[0]))
        assert g.clearance == pytest.approx(least, abs=1e-12)
        assert g.clearance >= FINGER.clearance


@pytest.mark.parametrize("name", CASES)
def test_grasps_are_diverse(name: str, results: dict[str, SynthesisResult]) -> None:
    r = results[name]
    assert r.min_separation > 0
    for a, b in itertools.combinations(r.grasps, 2):
        assert grasp_distance(a.points, b.points) > r.min_separation


@pytest.mark.parametrize("name", CASES)
def test_min_friction_is_where_force_closure_starts(
    name: str, results: dict[str, SynthesisResult], torus: MeshInfo, box: MeshInfo
) -> None:
    """Force closure at the reported friction (the same at every finger), not below it by
    more than the stated precision (friction / 4096)."""
    info = _mesh_of(name, torus, box)
    width = MU / 4096
    for g in results[name].grasps:
        assert 0 < g.min_friction <= MU
        at = hull_force_closure(_wrenches(info, g.points, g.normals, g.min_friction))
        assert at.force_closure
        if g.min_friction > 1.5 * width:
            below = _wrenches(info, g.points, g.normals, g.min_friction - width)
            assert not hull_force_closure(below).force_closure


def test_the_json_document(results: dict[str, SynthesisResult]) -> None:
    doc = results["torus-4-guided"].to_dict()
    assert set(doc) == {
        "friction_model",
        "torsional_friction",
        "grasps",
        "center_of_mass",
        "torque_scale",
        "strategy",
        "exact_queries",
        "epsilon_hulls",
        "ended_by",
        "timings_ms",
        "warnings",
    }
    assert doc["ended_by"] == results["torus-4-guided"].ended_by
    g = doc["grasps"][0]
    assert set(g) == {
        "rank",
        "contacts",
        "epsilon",
        "margin",
        "min_friction",
        "clearance",
        "collision_free",
        "certificate",
    }
    assert set(g["contacts"][0]) == {"position", "normal", "candidate"}
    assert set(g["certificate"]) == {"finger", "basis", "wrench", "coefficients"}
    assert doc["strategy"] == "guided"
    assert doc["friction_model"] == "linearized" and doc["torsional_friction"] == 0.0
    assert {"prepare", "search", "details", "total", "to_count"} <= set(doc["timings_ms"])
    # times only: the counts are top-level keys
    assert not {"exact_queries", "epsilon_hulls"} & set(doc["timings_ms"])
    assert doc["exact_queries"] > 0 and doc["epsilon_hulls"] >= 0


# ------------------------------------------------------------------------- distances, seeds


def test_grasp_distance_known_answers() -> None:
    a = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert grasp_distance(a, a[::-1]) == 0.0  # the order of contacts does not matter
    b = a.copy()
    b[2] += [0.0, 0.0, 0.25]
    assert grasp_distance(a, b[[1, 2, 0]]) == pytest.approx(0.25)
    # the best matching, not the nearest neighbour: both of c's contacts are nearest a[0]
    c = np.array([[0.1, 0, 0], [-0.1, 0, 0], [0, 1, 0]])
    assert grasp_distance(a, c) == pytest.approx(0.9)
    with pytest.raises(InputError, match="grasps"):
        grasp_distance(a, a[:2])


def test_same_seed_same_answer_other_seed_other_answer(torus: MeshInfo) -> None:
    one = _run(torus, count=3, attempts=3).to_dict()
    two = _run(torus, count=3, attempts=3).to_dict()
    other = _run(torus, count=3, attempts=3, seed=8).to_dict()
    for d in (one, two, other):
        d.pop("timings_ms")
    assert one == two
    assert one != other


def test_translation_and_scale_leave_the_grasps_unchanged(torus: MeshInfo) -> None:
    """Moving the object, the table and the finger together changes nothing but positions;
    scaling them (finger and separation too) changes nothing but positions and lengths: the
    wrenches are normalised by the torque scale."""
    base = _run(torus, count=3, attempts=3)
    v, f = np.asarray(torus.mesh.vertices), np.asarray(torus.mesh.faces)
    shift = np.array([0.3, -0.2, 0.1])
    moved = mesh_from_arrays(v + shift, f)
    r = synthesize(
        moved,
        fingers=4,
        count=3,
        friction=MU,
        cone_edges=M,
        finger=FINGER,
        obstacles=[Plane(_table(torus).point + shift, [0, 0, 1])],
        seed=7,
        attempts=3,
        time_budget_s=120.0,
        clock=frozen,
    )
    assert [g.candidates.tolist() for g in r.grasps] == [g.candidates.tolist() for g in base.grasps]
    for a, b in zip(r.grasps, base.grasps, strict=True):
        assert a.epsilon == pytest.approx(b.epsilon, rel=1e-9)
        np.testing.assert_allclose(a.points, b.points + shift, atol=1e-12)
    k = 2.0
    big = mesh_from_arrays(v * k, f)
    r = synthesize(
        big,
        fingers=4,
        count=3,
        friction=MU,
        cone_edges=M,
        finger=FingerModel(FINGER.radius * k, FINGER.length * k, FINGER.clearance * k),
        obstacles=[Plane(_table(torus).point * k, [0, 0, 1])],
        seed=7,
        attempts=3,
        time_budget_s=120.0,
        clock=frozen,
    )
    assert [g.candidates.tolist() for g in r.grasps] == [g.candidates.tolist() for g in base.grasps]
    for a, b in zip(r.grasps, base.grasps, strict=True):
        assert a.epsilon == pytest.approx(b.epsilon, rel=1e-9)
        assert a.clearance == pytest.approx(k * b.clearance, rel=1e-9)


# ----------------------------------------------------------------------- the two strategies


@pytest.mark.parametrize("mesh", ["torus", "box"])
def test_guided_never_fewer_or_worse_than_random_on_one_budget(
    mesh: str, torus: MeshInfo, box: MeshInfo
) -> None:
    """Seeded, the same time budget, both searching until it runs out: guided returns at least
    as many grasps as random, and at every rank one at least as good. The budget is read from
    a clock that advances 4 ms per reading (about 500 readings), the same on any machine."""
    info = torus if mesh == "torus" else box
    out = {}
    for strategy in ("random", "guided"):
        out[strategy] = _run(
            info,
            count=5,
            strategy=strategy,
            attempts=100_000,
            time_budget_s=2.0,
            seed=3,
            clock=StepClock(0.004),
        )
        assert out[strategy].budget_exhausted
        assert any("time budget" in w for w in out[strategy].warnings)
    guided = [g.epsilon for g in out["guided"].grasps]
    random = [g.epsilon for g in out["random"].grasps]
    assert len(guided) >= len(random) >= 1
    assert all(a >= b for a, b in zip(guided, random, strict=False)), (guided, random)


def test_strategies_are_named(results: dict[str, SynthesisResult]) -> None:
    assert results["torus-4-guided"].strategy == "guided"
    assert results["torus-4-random"].strategy == "random"
    assert planner.synthesize is synthesize


# ------------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"fingers": 1}, "fingers"),
        ({"fingers": 2}, "fingers"),
        ({"fingers": 100}, "fingers"),
        ({"count": 0}, "count"),
        ({"count": 10**6}, "count"),
        ({"friction": 0.0}, "friction"),
        ({"friction": math.nan}, "friction"),
        ({"cone_edges": 2}, "cone_edges"),
        ({"friction_model": "coulomb"}, "friction_model"),
        ({"friction_model": "elliptic"}, "friction_model"),
        ({"torsional_friction": -0.01}, "torsional_friction"),
        ({"torsional_friction": 1e-9}, "torsional_friction"),
        ({"torsional_friction": "x"}, "torsional_friction"),
        ({"strategy": "annealing"}, "strategy"),
        ({"candidates": "faces"}, "candidates"),
        ({"samples": 0}, "samples"),
        ({"min_separation": -0.01}, "min_separation"),
        ({"min_separation": math.inf}, "min_separation"),
        ({"attempts": 0}, "attempts"),
        ({"seed": -1}, "seed"),
        ({"time_budget_s": 0.0}, "time_budget_s"),
        ({"time_budget_s": math.nan}, "time_budget_s"),
        ({"threads": 0}, "threads"),
        ({"clock": "now"}, "clock"),
        ({"finger": "thick"}, "finger"),
        ({"obstacles": ["table"]}, "obstacles[0]"),
        ({"obstacles": 5}, "obstacles"),
        ({"mesh": "torus.stl"}, "mesh"),
    ],
)
def test_bad_arguments_name_their_field(torus: MeshInfo, kw: dict[str, Any], field: str) -> None:
    args = {"fingers": 4, "count": 2, **kw}
    mesh = args.pop("mesh", torus)
    with pytest.raises(InputError) as err:
        synthesize(mesh, **args)
    assert err.value.field == field, err.value


def test_a_flat_mesh_is_an_error() -> None:
    flat = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    flat.vertices[:, 2] = 0.0
    with pytest.raises(InputError) as err:
        synthesize(flat, fingers=4, count=2)
    assert err.value.field == "mesh" and "flat" in err.value.message


def test_an_open_mesh_is_used_with_a_warning() -> None:
    """A hemisphere shell (no volume: the centre of mass is the surface centroid) still gets
    grasps, each re-checked, and the warning says what was approximated."""
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    keep = sphere.triangles_center[:, 2] > -0.01
    shell = mesh_from_arrays(sphere.vertices, sphere.faces[keep])
    assert not shell.watertight
    r = synthesize(shell, fingers=4, count=3, friction=MU, cone_edges=M, attempts=3, seed=1)
    assert any("watertight" in w or "centroid" in w for w in r.warnings), r.warnings
    for g in r.grasps:
        w = _wrenches(shell, g.points, g.normals)
        assert hull_force_closure(w).force_closure


def test_an_impossible_table_gives_an_empty_list_and_a_warning(torus: MeshInfo) -> None:
    """A table above the whole object: no finger can stand anywhere."""
    r = _run(torus, obstacles=[_table(torus, lift=0.5)], count=3)
    assert r.grasps == ()
    assert r.candidates_clear == 0
    assert any("clear of the obstacles" in w for w in r.warnings), r.warnings


def test_fingers_too_large_for_the_object_end_with_a_warning(torus: MeshInfo) -> None:
    """Fingers 10 cm thick on a 14 cm torus collide with it or with each other everywhere:
    the search gives up with a warning instead of drawing forever."""
    fat = FingerModel(radius=0.1, length=0.03)
    r = _run(torus, finger=fat, count=2, attempts=1000, time_budget_s=60.0)
    assert r.grasps == ()
    assert r.warnings and not r.budget_exhausted, r.warnings


def test_a_box_obstacle_is_respected(box: MeshInfo) -> None:
    """A wall against the box's +x face: no finger on that face."""
    wall = Box(center=[0.08, 0.0, 0.0], extents=[0.04, 0.3, 0.3])
    r = _run(box, obstacles=[_table(box), wall], count=3, attempts=3)
    assert r.grasps
    for g in r.grasps:
        assert (g.points[:, 0] < 0.05 - 1e-9).all()


def test_a_tiny_budget_returns_at_once_with_a_warning(torus: MeshInfo) -> None:
    """0.05 s on a clock that moves 10 ms a reading: out of time after a few readings."""
    r = _run(torus, count=5, attempts=100_000, time_budget_s=0.05, clock=StepClock(0.01))
    assert r.budget_exhausted
    assert any("time budget of 0.05 s ran out" in w for w in r.warnings), r.warnings
    for g in r.grasps:
        assert hull_force_closure(_wrenches(torus, g.points, g.normals)).force_closure


def test_without_a_finger_model_contacts_are_points(box: MeshInfo) -> None:
    r = synthesize(box, fingers=4, count=3, friction=MU, cone_edges=M, attempts=3, seed=2)
    assert r.grasps
    for g in r.grasps:
        assert g.collision_free is None and g.clearance is None
        assert len(set(g.candidates.tolist())) == 4
        assert hull_force_closure(_wrenches(box, g.points, g.normals)).force_closure


def test_surface_candidates(torus: MeshInfo) -> None:
    """Seeded surface samples as candidates: contacts on the surface with face normals."""
    r = _run(torus, candidates="surface", samples=800, count=3, attempts=3)
    assert r.grasps and r.candidate_source == "surface" and r.candidates_total == 800
    samples, faces = trimesh.sample.sample_surface(torus.mesh, 800, seed=7)
    for g in r.grasps:
        np.testing.assert_allclose(g.points, samples[g.candidates])
        np.testing.assert_allclose(g.normals, torus.mesh.face_normals[faces[g.candidates]])


def test_the_docs_example_runs() -> None:
    """The synthesis page's example (docs/synthesis.md), run as it is written, does what its
    comments say."""
    from doc_pages import DOCS, python_block

    lines = python_block(DOCS / "synthesis.md", "mesh, fingers=4, count=10").splitlines()
    # the expression statements whose value the comments state become assertions
    source = "\n".join(lines).replace(
        "torque_scale=result.torque_scale).valid     # True",
        "torque_scale=result.torque_scale).valid; assert _valid",
    )
    source = source.replace(
        "verify_certificate(g.certificate", "_valid = verify_certificate(g.certificate"
    )
    scope: dict[str, Any] = {}
    exec(compile(source, "synthesis.md", "exec"), scope)
    assert len(scope["result"].grasps) == 10
    assert scope["_valid"] is True


def test_soft_fingers_synthesize_and_certify() -> None:
    """Soft fingers (linearised): the synthesised grasps are force closure with the soft
    wrenches, their certificates verify with the torsional friction, and the epsilon is that
    of the larger wrench set (at least the hard one's on the same contacts)."""
    from planner import synthesize, verify_certificate
    from planner.closure.quality import ferrari_canny
    from planner.geometry.objects import torus1225

    mesh = torus1225()
    res = synthesize(mesh, fingers=4, count=2, seed=0, torsional_friction=0.004, attempts=40)
    assert res.grasps
    c = np.asarray(mesh.center_mass)
    for g in res.grasps:
        pts, nrm = g.points, g.normals
        j = g.certificate_finger
        check = verify_certificate(
            g.certificate,
            pts,
            nrm,
            pts[j],
            nrm[j],
            friction=0.5,
            cone_edges=8,
            center=c,
            torque_scale=res.torque_scale,
            torsional_friction=0.004,
        )
        assert check.valid, check.reasons
        soft = ferrari_canny(
            pts,
            nrm,
            friction=0.5,
            cone_edges=8,
            center=c,
            torque_scale=res.torque_scale,
            torsional_friction=0.004,
        )
        hard = ferrari_canny(
            pts, nrm, friction=0.5, cone_edges=8, center=c, torque_scale=res.torque_scale
        )
        assert soft.force_closure and soft.value >= hard.value
        assert abs(g.epsilon - soft.value) < 1e-9


# ------------------------------------------------------------- a search that keeps looking


def _loaf() -> MeshInfo:
    """A bread roll 18 x 12 x 9 mm of 54 vertices: two poles and 4 rings of 13 points on
    superellipse sections (exponent 3), the bottom flattened and the top domed."""
    rings, seg, ext, p = 6, 13, np.array([0.075, 0.048, 0.04]) * 0.25, 3.0

    def f(x: np.ndarray) -> np.ndarray:
        return np.asarray(np.sign(x) * np.abs(x) ** (2 / p))

    th = np.linspace(0, np.pi, rings)[1:-1]
    ph = np.linspace(0, 2 * np.pi, seg, endpoint=False)
    t, q = np.repeat(th, seg), np.tile(ph, len(th))
    ring = np.column_stack([f(np.sin(t)) * f(np.cos(q)), f(np.sin(t)) * f(np.sin(q)), f(np.cos(t))])
    v = np.vstack([[0.0, 0.0, 1.0], ring, [0.0, 0.0, -1.0]])
    v[:, 2] = np.where(v[:, 2] > 0, 1.1 * v[:, 2], np.maximum(v[:, 2], -0.7))
    faces = [[0, 1 + j, 1 + (j + 1) % seg] for j in range(seg)]
    for r in range(rings - 3):
        a, b = 1 + r * seg, 1 + (r + 1) * seg
        for j in range(seg):
            faces += [
                [a + j, b + j, b + (j + 1) % seg],
                [a + j, b + (j + 1) % seg, a + (j + 1) % seg],
            ]
    last, a = len(v) - 1, 1 + (rings - 3) * seg
    faces += [[last, a + (j + 1) % seg, a + j] for j in range(seg)]
    mesh = trimesh.Trimesh(v * ext / 2, np.array(faces), process=False)
    trimesh.repair.fix_normals(mesh)
    return _info(mesh)


@pytest.fixture(scope="module")
def loaf() -> MeshInfo:
    info = _loaf()
    assert len(info.mesh.vertices) == 54 and info.mesh.is_watertight
    return info


LOAF = {"fingers": 4, "count": 10, "friction": 0.6, "cone_edges": 6, "seed": 0}
LOAF_FINGER = FingerModel(radius=0.004, length=0.03)


def test_the_search_goes_on_until_it_holds_count(loaf: MeshInfo) -> None:
    """Issue 21: the 20 planned starts give 5 distinct grasps 5.5 mm apart of the 10 asked
    for (what the search returned before, with most of its budget left: the same run with
    ``attempts=20`` shows it); without ``attempts`` it goes on with new starts until it holds
    10."""
    kw = {**LOAF, "finger": LOAF_FINGER, "min_separation": 0.0055, "clock": frozen}
    planned = synthesize(loaf, **kw, attempts=20)
    assert len(planned.grasps) == 5 and planned.ended_by == "attempts"
    assert planned.warnings == (
        "found 5 of the 10 grasps asked for, pairwise more than 0.0055 m apart: the 20 "
        "attempts asked for were made (more may find more)",
    )
    r = synthesize(loaf, **kw)
    assert len(r.grasps) == 10 and r.ended_by == "count" and r.warnings == ()
    assert r.attempts == 20 and r.attempts_made > 20
    for a, b in itertools.combinations(r.grasps, 2):
        assert grasp_distance(a.points, b.points) > 0.0055
    for g in r.grasps:
        w = primitive_wrenches(g.points, g.normals, 0.6, 6, loaf.center_of_mass, loaf.torque_scale)
        assert hull_force_closure(w.reshape(-1, 6)).force_closure
    # seeded: the same call gives the same grasps
    again = synthesize(loaf, **kw)
    assert [g.candidates.tolist() for g in again.grasps] == [
        g.candidates.tolist() for g in r.grasps
    ]


@pytest.mark.parametrize("strategy", ["guided", "random"])
def test_a_search_with_nothing_left_says_so(loaf: MeshInfo, strategy: str) -> None:
    """Fingers 5.5 mm thick on the roll: contacts must be 11 mm apart, so few sets of
    candidates can start a search; the search tries every one and says that none is left.
    A brute force over all 316,251 sets of 4 vertices (the contacts apart, the fingers clear
    of each other and of the object, the hull test) finds exactly the grasps returned."""
    finger = FingerModel(radius=0.0055, length=0.03)
    r = synthesize(loaf, **{**LOAF, "count": 100}, finger=finger, strategy=strategy, clock=frozen)
    assert r.ended_by == "exhausted" and not r.budget_exhausted
    k = 4 if strategy == "guided" else 3
    v = np.asarray(loaf.mesh.vertices)
    vn = np.asarray(loaf.mesh.vertex_normals)

    def apart(k: int) -> list[tuple[int, ...]]:
        return [
            c
            for c in itertools.combinations(range(len(v)), k)
            if all(np.linalg.norm(v[i] - v[j]) >= 0.011 for i, j in itertools.combinations(c, 2))
        ]

    assert len(r.warnings) == 1, r.warnings
    assert r.warnings[0].endswith(
        f"all {len(apart(k))} sets of {k} candidates with contacts at least 0.011 m apart were "
        "tried: none is left"
    )
    truth = set()
    for c in apart(4):
        idx = list(c)
        w = primitive_wrenches(v[idx], vn[idx], 0.6, 6, loaf.center_of_mass, loaf.torque_scale)
        if not hull_force_closure(w.reshape(-1, 6)).force_closure:
            continue
        free = all(
            check_fingers(
                loaf, v[[j for j in idx if j != i]], vn[[j for j in idx if j != i]],
                v[i : i + 1], vn[i : i + 1], finger,
            ).collision_free[0]
            for i in idx
        )  # fmt: skip
        if free:
            truth.add(tuple(sorted(idx)))
    assert 0 < len(truth) < 100
    assert {tuple(sorted(g.candidates.tolist())) for g in r.grasps} == truth


def test_the_docs_params_example_runs() -> None:
    """The synthesis page's SynthesisParams example finds what the keyword call with the same
    fields finds."""
    from doc_pages import DOCS, python_block

    code = python_block(DOCS / "synthesis.md", "run_synthesis(")
    scope: dict[str, Any] = {}
    exec(compile(code, "synthesis.md", "exec"), scope)
    keywords = synthesize(scope["mesh"], **scope["params"].options())
    assert [g.epsilon for g in scope["same"].grasps] == [g.epsilon for g in keywords.grasps]
    assert scope["same"].grasps


# ------------------------------------------------------------------ spreading a local optimum


def test_spreading_fills_issue_21s_case_within_the_planned_starts(loaf: MeshInfo) -> None:
    """The loaf of issue 21, grasps 4.87 mm apart: the 20 planned starts alone gave 9 of the
    10 grasps asked for; each of the best grasps spreading to its neighbours one finger away
    (``SearchTuning.spread``) gives all 10 from the same starts, pairwise apart, each force
    closure, and at every rank at least as good."""
    kw = {**LOAF, "finger": LOAF_FINGER, "min_separation": 0.00487, "clock": frozen}
    alone = synthesize(loaf, **kw, attempts=20, tuning=SearchTuning(spread=False))
    spread = synthesize(loaf, **kw, attempts=20)
    assert len(alone.grasps) == 9 and alone.ended_by == "attempts"
    assert len(spread.grasps) == 10 and spread.warnings == ()
    assert spread.attempts_made == alone.attempts_made == 20
    for a, b in itertools.combinations(spread.grasps, 2):
        assert grasp_distance(a.points, b.points) > 0.00487
    for g in spread.grasps:
        w = primitive_wrenches(g.points, g.normals, 0.6, 6, loaf.center_of_mass, loaf.torque_scale)
        assert hull_force_closure(w.reshape(-1, 6)).force_closure
    assert all(
        a.epsilon >= b.epsilon - 1e-12 for a, b in zip(spread.grasps, alone.grasps, strict=False)
    )


def test_spreading_raises_the_median_on_the_box_at_one_budget(box: MeshInfo) -> None:
    """box602's flat faces: many grasps nearly as good as the best differ from it by one
    finger. On one budget (a clock of 4 ms a reading, 750 readings: the same work on any
    machine), the search that spreads its best grasps returns 10 whose median epsilon is
    higher than the search without it (0.258 against 0.243 when written)."""
    out = {}
    for spread in (False, True):
        out[spread] = _run(
            box,
            count=10,
            attempts=100_000,
            time_budget_s=3.0,
            seed=3,
            clock=StepClock(0.004),
            tuning=SearchTuning(spread=spread),
        )
        assert out[spread].budget_exhausted and len(out[spread].grasps) == 10
    on = [g.epsilon for g in out[True].grasps]
    off = [g.epsilon for g in out[False].grasps]
    assert np.median(on) > np.median(off), (on, off)


def test_apart_from_is_the_separation_rule_of_close(box: MeshInfo) -> None:
    """``Search.apart_from(others, held)`` marks exactly the candidates ``c`` for which
    ``others + c`` is more than the separation from every held grasp under
    :meth:`Search.close` (seeded random grasps of the box, some one finger from a held one)."""
    from planner.closure.contact_model import ContactModel
    from planner.config import DEFAULT_TOLERANCES
    from planner.synthesis.search import HeldGrasp, Search
    from planner.synthesis.tuning import DEFAULT_TUNING

    pts = np.asarray(box.mesh.vertices, dtype=np.float64)
    nrm = np.asarray(box.mesh.vertex_normals, dtype=np.float64)
    rng = np.random.default_rng(5)
    s = Search(
        pts,
        nrm,
        np.arange(len(pts)),
        np.ones(len(pts), dtype=bool),
        box.mesh,
        fingers=4,
        contact=ContactModel(MU, M, "linearized").framed(
            np.asarray(box.center_of_mass), box.torque_scale
        ),
        finger=None,
        keep_out=0.0,
        separation=0.05 * float(np.linalg.norm(box.extents)),
        rng=rng,
        threads=1,
        executor=None,
        deadline=math.inf,
        tol=DEFAULT_TOLERANCES,
        tuning=DEFAULT_TUNING,
    )
    held = [HeldGrasp(idx=rng.choice(len(pts), 4, replace=False), eps=0.1) for _ in range(6)]
    some_close = 0
    for trial in range(12):
        base = held[trial % len(held)].idx
        # three of a held grasp's fingers (then some c complete it within the separation) or
        # three random ones
        others = np.delete(base, trial % 4) if trial < 8 else rng.choice(len(pts), 3)
        mask = s.apart_from(others, held)
        expect = np.array(
            [not any(s.close(np.append(others, c), h.idx) for h in held) for c in range(len(pts))]
        )
        assert np.array_equal(mask, expect)
        some_close += int((~mask).any())
    assert some_close >= 8
    assert s.apart_from(others, []).all()
