"""The planning pipeline: snapping, candidates, collisions, ranking, details, export, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from planner import (
    Contact,
    DegenerateContactsError,
    InputError,
    plan,
    snap_contacts,
    verify_certificate,
)
from planner.closure.quality import ferrari_canny
from planner.closure.wrenches import primitive_wrenches
from planner.geometry.collision import FingerModel, Plane
from planner.geometry.mesh import load_mesh, mesh_from_arrays
from planner.geometry.objects import DEMO_CONTACT_VERTICES, box602, icosphere642, torus1225
from planner.pipeline.export import STATUS_COLOURS, export_heatmap
from service.cli import main

FINGER = FingerModel(radius=0.004, length=0.03, clearance=0.001)


@pytest.fixture(scope="module")
def torus():  # type: ignore[no-untyped-def]
    t = torus1225()
    return mesh_from_arrays(np.asarray(t.vertices), np.asarray(t.faces))


@pytest.fixture(scope="module")
def demo_contacts(torus):  # type: ignore[no-untyped-def]
    return np.asarray(torus.mesh.vertices)[list(DEMO_CONTACT_VERTICES)]


@pytest.fixture(scope="module")
def demo_plan(torus, demo_contacts):  # type: ignore[no-untyped-def]
    """The demo plan on the linearised cones: its known answers (basis certificates, the hull
    test's friction threshold) are the polygons'."""
    zmin = float(torus.mesh.vertices[:, 2].min())
    table = [Plane([0, 0, zmin], [0, 0, 1])]
    return plan(torus, demo_contacts, finger=FINGER, obstacles=table, friction_model="linearized")


def _key(result):  # type: ignore[no-untyped-def]
    doc = result.to_dict(include_feasible=True)
    doc.pop("timings_ms")
    return doc


# ---------------------------------------------------------------- snapping


def test_snap_moves_contacts_to_the_surface_and_takes_face_normals(torus) -> None:  # type: ignore[no-untyped-def]
    faces = [10, 900, 1700]
    centres = np.asarray(torus.mesh.triangles_center)[faces]
    off = centres + 0.0005 * np.asarray(torus.mesh.face_normals)[faces]  # 0.5 mm outside
    snapped = snap_contacts(torus, off)
    for c, p, f in zip(snapped, off, faces, strict=True):
        assert 0.0002 < c.distance_moved <= 0.0005 + 1e-12
        assert np.isclose(np.linalg.norm(c.position - p), c.distance_moved)
        _, dist, _ = trimesh.proximity.closest_point_naive(torus.mesh, p[None])
        assert np.isclose(dist[0], c.distance_moved, atol=1e-12)
        assert c.face == f and np.allclose(torus.mesh.face_normals[f], c.normal)
        assert not c.normal_given


def test_contacts_on_vertices_and_edges_take_the_feature_normal(torus) -> None:  # type: ignore[no-untyped-def]
    """Which face around a vertex wins the closest-point search is rounding; the normal must
    not depend on it (a mm file and a m file once gave different answers that way)."""
    v = np.asarray(torus.mesh.vertices)
    idx = list(DEMO_CONTACT_VERTICES)
    for c, i in zip(snap_contacts(torus, v[idx] + 1e-13), idx, strict=True):
        assert np.allclose(c.normal, torus.mesh.vertex_normals[i])
    a, b = torus.mesh.faces[5][:2]
    mid = 0.5 * (v[a] + v[b])
    sharing = [f for f, face in enumerate(torus.mesh.faces) if a in face and b in face]
    expected = torus.mesh.face_normals[sharing].sum(axis=0)
    expected /= np.linalg.norm(expected)
    contacts = np.vstack([mid, v[idx[1:]]])
    assert np.allclose(snap_contacts(torus, contacts)[0].normal, expected)


def test_snap_keeps_given_normals(torus, demo_contacts) -> None:  # type: ignore[no-untyped-def]
    given = [Contact(p, normal=[0.0, 0.0, 2.0]) for p in demo_contacts]
    snapped = snap_contacts(torus, given)
    assert all(np.allclose(c.normal, [0, 0, 1]) and c.normal_given for c in snapped)
    six = np.hstack([demo_contacts, np.tile([0.0, 0.0, 2.0], (3, 1))])
    assert all(np.allclose(c.normal, [0, 0, 1]) for c in snap_contacts(torus, six))


def test_contact_off_the_surface_names_it_and_its_distance(torus, demo_contacts) -> None:  # type: ignore[no-untyped-def]
    far = demo_contacts.copy()
    far[1] = far[1] + np.array([0.0, 0.0, 0.05])
    with pytest.raises(InputError) as info:
        snap_contacts(torus, far)
    assert info.value.field == "contacts[1]"
    assert "m from it" in info.value.message and "within" in info.value.message
    # a looser tolerance accepts it
    assert len(snap_contacts(torus, far, tolerance=0.1)) == 3


@pytest.mark.parametrize(
    ("contacts", "field", "words"),
    [
        ("two", "contacts", "at least 3 contacts"),
        ("duplicate", "contacts", "same point"),
        ("aligned", "contacts", "aligned"),
        ("zero_normal", "contacts[0].normal", "non-zero"),
        ("nan", "contacts", "finite"),
        ("shape", "contacts", "(k, 3)"),
    ],
)
def test_contact_errors(torus, demo_contacts, contacts, field, words) -> None:  # type: ignore[no-untyped-def]
    box = mesh_from_arrays(np.asarray(box602().vertices), np.asarray(box602().faces))
    mesh = torus
    if contacts == "two":
        value = demo_contacts[:2]
    elif contacts == "duplicate":
        value = np.vstack([demo_contacts, demo_contacts[:1]])
    elif contacts == "aligned":
        # three points on one edge of the box
        mesh = box
        value = np.array([[-0.05, -0.05, z] for z in (-0.03, 0.0, 0.03)])
    elif contacts == "zero_normal":
        value = [Contact(p, normal=[0, 0, 0]) for p in demo_contacts]
    elif contacts == "nan":
        value = demo_contacts.copy()
        value[0, 0] = np.nan
    else:
        value = np.zeros((3, 4))
    with pytest.raises(InputError) as info:
        plan(mesh, value)
    assert info.value.field == field
    assert words in info.value.message


def test_rank_deficient_contacts_name_the_contacts(torus) -> None:  # type: ignore[no-untyped-def]
    """Four contacts on the torus's top circle with normals all straight up: every force is
    vertical and every torque horizontal, so the wrenches span at most 4 dimensions."""
    top = np.array([[0.05 * np.cos(a), 0.05 * np.sin(a), 0.02] for a in (0.0, 1.5, 3.0, 4.5)])
    with pytest.raises(DegenerateContactsError) as info:
        plan(torus, [Contact(p, normal=[0, 0, 1]) for p in top], friction=1e-9)
    assert info.value.field == "contacts"


def test_no_obstacles_may_be_none(torus, demo_contacts) -> None:  # type: ignore[no-untyped-def]
    """``obstacles=None`` is no obstacle (it used to raise a TypeError from ``tuple(None)``)."""
    none = plan(torus, demo_contacts, obstacles=None, top_k=3)
    empty = plan(torus, demo_contacts, obstacles=(), top_k=3)
    assert [g.candidate for g in none.grasps] == [g.candidate for g in empty.grasps]


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"candidates": "faces"}, "candidates"),
        ({"samples": 0}, "samples"),
        ({"top_k": 0}, "top_k"),
        ({"top_k": 10**9}, "top_k"),
        ({"rank_by": "luck"}, "rank_by"),
        ({"finger": 0.004}, "finger"),
        ({"obstacles": ["table"]}, "obstacles[0]"),
        ({"obstacles": 5}, "obstacles"),
        ({"friction": float("nan")}, "friction"),
        ({"friction": -1.0}, "friction"),
        ({"cone_edges": 2}, "cone_edges"),
        ({"snap_tolerance": 0.0}, "snap_tolerance"),
        ({"threads": 0}, "threads"),
    ],
)
def test_bad_arguments_name_the_field(torus, demo_contacts, kw, field) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InputError) as info:
        plan(torus, demo_contacts, **kw)
    assert info.value.field == field


# ---------------------------------------------------------------- the result


def test_demo_plan_result(demo_plan, torus) -> None:  # type: ignore[no-untyped-def]
    r = demo_plan
    assert not r.fixed_force_closure
    assert r.candidates_tested == int(r.tested.sum()) < len(torus.mesh.vertices)
    assert r.feasible_count == len(r.feasible) == int(r.feasible_mask.sum()) > 0
    assert 0 < r.collision_free_count <= r.feasible_count
    assert len(r.grasps) == 20
    assert [g.rank for g in r.grasps] == list(range(1, 21))
    eps = [g.epsilon for g in r.grasps]
    assert eps == sorted(eps, reverse=True) and eps[-1] > 0
    v = np.asarray(torus.mesh.vertices)
    for g in r.grasps:
        assert g.collision_free is True and g.clearance >= FINGER.clearance
        assert np.allclose(g.position, v[g.candidate])  # vertex candidates: vertex index
        assert g.margin > 0 and 0.0 <= g.min_friction <= 0.5 and g.robustness > 0
        assert g.certificate is not None
        check = verify_certificate(
            g.certificate,
            [c.position for c in r.fixed_contacts],
            [c.normal for c in r.fixed_contacts],
            g.position,
            g.normal,
            friction=0.5,
            cone_edges=8,
            center=r.center_of_mass,
            torque_scale=r.torque_scale,
        )
        assert check.valid, check.reasons
    doc = r.to_dict()
    assert json.loads(json.dumps(doc, allow_nan=False)) == doc
    assert doc["fingers"] == 4 and doc["frame_id"] == "object" and doc["units"] == "m"
    assert doc["feasible"] is None
    assert set(doc["timings_ms"]) >= {"snap", "force_closure", "collisions", "ranking", "total"}


def test_epsilons_match_ferrari_canny_and_the_top_k_is_exact() -> None:
    """Branch-and-bound top-k equals the brute-force top-k over every ranked candidate."""
    s = icosphere642()
    mesh = mesh_from_arrays(np.asarray(s.vertices), np.asarray(s.faces))
    v = np.asarray(mesh.mesh.vertices)
    contacts = v[[59, 289, 521]]
    r = plan(mesh, contacts, top_k=6, cone_edges=6, friction=0.3, friction_model="linearized")
    assert not r.fixed_force_closure and r.feasible_count > 20
    fp = np.array([c.position for c in r.fixed_contacts])
    fn = np.array([c.normal for c in r.fixed_contacts])
    brute = []
    for i in r.feasible:
        e = ferrari_canny(
            np.vstack([fp, v[i]]),
            np.vstack([fn, r.candidate_normals[i]]),
            friction=0.3,
            cone_edges=6,
            center=r.center_of_mass,
            torque_scale=r.torque_scale,
        )
        brute.append((e.value, int(i)))
    brute.sort(key=lambda t: (-round(t[0], 9), t[1]))
    best = {i for _, i in brute[:6]}
    assert {g.candidate for g in r.grasps} == best
    for g in r.grasps:
        exact = dict((i, e) for e, i in brute)[g.candidate]
        assert g.epsilon == pytest.approx(exact, rel=1e-7, abs=1e-9)


def test_rank_by_margin(torus, demo_contacts) -> None:  # type: ignore[no-untyped-def]
    r = plan(torus, demo_contacts, rank_by="margin", top_k=10)
    margins = [g.margin for g in r.grasps]
    assert margins == sorted(margins, reverse=True)
    assert np.isclose(margins[0], r.margin[r.feasible_mask].max())
    assert all(g.epsilon > 0 for g in r.grasps)


def test_min_friction_is_the_threshold_of_the_hull_test(demo_plan) -> None:  # type: ignore[no-untyped-def]
    from planner.closure.classic import hull_force_closure

    r = demo_plan
    fp = np.array([c.position for c in r.fixed_contacts])
    fn = np.array([c.normal for c in r.fixed_contacts])
    fixed = primitive_wrenches(fp, fn, 0.5, 8, r.center_of_mass, r.torque_scale).reshape(-1, 6)
    seen_positive = False
    for g in r.grasps:

        def closes(mu: float, g=g) -> bool:  # type: ignore[no-untyped-def]
            w = primitive_wrenches(
                g.position[None], g.normal[None], mu, 8, r.center_of_mass, r.torque_scale
            ).reshape(-1, 6)
            return hull_force_closure(np.vstack([fixed, w])).force_closure

        assert closes(g.min_friction * (1 + 1e-3) + 1e-6)
        if g.min_friction > 1e-3:
            seen_positive = True
            assert not closes(g.min_friction * (1 - 1e-2))
    assert seen_positive


def test_robustness_is_the_distance_to_the_nearest_infeasible_candidate(demo_plan) -> None:  # type: ignore[no-untyped-def]
    r = demo_plan
    bad = r.candidate_points[r.tested & ~r.feasible_mask]
    for g in r.grasps:
        assert np.isclose(g.robustness, np.linalg.norm(bad - g.position, axis=1).min())


def test_deterministic_and_contact_order_invariant(torus, demo_contacts) -> None:  # type: ignore[no-untyped-def]
    a = plan(torus, demo_contacts, finger=FINGER, top_k=8)
    b = plan(torus, demo_contacts, finger=FINGER, top_k=8)
    assert _key(a) == _key(b)
    c = plan(torus, demo_contacts[[2, 0, 1]], finger=FINGER, top_k=8)
    assert [g.candidate for g in c.grasps] == [g.candidate for g in a.grasps]
    assert np.allclose([g.epsilon for g in c.grasps], [g.epsilon for g in a.grasps], rtol=1e-8)
    assert np.array_equal(a.feasible, c.feasible)


def test_surface_candidates_are_seeded(torus, demo_contacts) -> None:  # type: ignore[no-untyped-def]
    a = plan(torus, demo_contacts, candidates="surface", samples=1500, seed=3, top_k=5)
    b = plan(torus, demo_contacts, candidates="surface", samples=1500, seed=3, top_k=5)
    c = plan(torus, demo_contacts, candidates="surface", samples=1500, seed=4, top_k=5)
    assert _key(a) == _key(b)
    assert not np.allclose(a.candidate_points, c.candidate_points)
    assert len(a.candidate_points) == 1500
    # samples lie on the surface with their face normals
    _, dist, _ = trimesh.proximity.closest_point_naive(torus.mesh, a.candidate_points[:50])
    assert np.all(dist < 1e-9)
    assert a.feasible_count > 0 and all(0 <= g.candidate < 1500 for g in a.grasps)


def test_candidates_near_fixed_contacts_are_excluded(torus, demo_contacts) -> None:  # type: ignore[no-untyped-def]
    r = plan(torus, demo_contacts, finger=FINGER, top_k=3)
    fp = np.array([c.position for c in r.fixed_contacts])
    d = np.linalg.norm(r.candidate_points[:, None] - fp[None], axis=2).min(axis=1)
    assert np.array_equal(r.tested, d >= 2 * FINGER.radius)
    assert (~r.tested).sum() > 0
    # without a finger model only coincident candidates are excluded
    bare = plan(torus, demo_contacts, top_k=3)
    assert bare.candidates_tested == len(torus.mesh.vertices) - 3


def test_fingers_that_would_collide_with_a_fixed_finger_are_rejected(torus, demo_contacts) -> None:  # type: ignore[no-untyped-def]
    wide = FingerModel(radius=0.004, length=0.03, clearance=0.03)
    r = plan(torus, demo_contacts, finger=wide, top_k=5)
    tips = np.array([c.position + wide.radius * c.normal for c in r.fixed_contacts])
    cand_tips = r.candidate_points + wide.radius * r.candidate_normals
    gap = np.linalg.norm(cand_tips[:, None] - tips[None], axis=2).min(axis=1) - 2 * wide.radius
    # fingertip spheres closer than the clearance: the fingers cannot be clear
    close = r.feasible_mask & (gap < wide.clearance)
    assert close.sum() > 0
    assert not r.collision_free[close].any()
    assert all(g.clearance >= wide.clearance for g in r.grasps)
    # with no clearance required some of them are fine
    tight = plan(torus, demo_contacts, finger=FingerModel(0.004, 0.03, 0.0), top_k=5)
    assert tight.collision_free[close].any()


def test_table_removes_every_candidate_under_it(torus, demo_contacts) -> None:  # type: ignore[no-untyped-def]
    z0 = -0.005
    table = Plane([0.0, 0.0, z0], [0.0, 0.0, 1.0])
    # fixed contacts are above the table; fingers there point up or sideways
    r = plan(torus, demo_contacts, finger=FINGER, obstacles=[table], top_k=50)
    below = r.feasible_mask & (r.candidate_points[:, 2] < z0)
    assert below.sum() > 0
    assert not r.collision_free[below].any()
    assert all(g.position[2] > z0 for g in r.grasps)
    # the point-contact check without a finger model removes them too
    bare = plan(torus, demo_contacts, obstacles=[table], top_k=50)
    assert not bare.collision_free[bare.feasible_mask & (bare.candidate_points[:, 2] < z0)].any()
    assert all(g.collision_free for g in bare.grasps)


def test_no_solution_is_an_empty_list_with_a_warning(torus, demo_contacts) -> None:  # type: ignore[no-untyped-def]
    ceiling = Plane([0.0, 0.0, 0.05], [0.0, 0.0, 1.0])  # everything below z = 0.05 is solid
    r = plan(torus, demo_contacts, finger=FINGER, obstacles=[ceiling])
    assert r.feasible_count > 0 and r.collision_free_count == 0 and r.grasps == ()
    assert any("collides" in w for w in r.warnings)


def test_non_watertight_mesh_plans_with_a_warning() -> None:
    t = torus1225()
    faces = np.asarray(t.faces)[10:]  # a hole
    mesh = mesh_from_arrays(np.asarray(t.vertices), faces)
    assert not mesh.watertight
    v = np.asarray(mesh.mesh.vertices)
    r = plan(mesh, v[list(DEMO_CONTACT_VERTICES)], top_k=5)
    assert any("centroid" in w for w in r.warnings)
    assert r.feasible_count > 0 and len(r.grasps) == 5


def test_millimetre_input_gives_the_metre_answer(tmp_path) -> None:  # type: ignore[no-untyped-def]
    t = torus1225()
    (tmp_path / "m.stl").write_bytes(t.export(file_type="stl"))
    scaled = t.copy()
    scaled.apply_scale(1000.0)
    (tmp_path / "mm.stl").write_bytes(scaled.export(file_type="stl"))
    in_m = load_mesh(tmp_path / "m.stl")
    in_mm = load_mesh(tmp_path / "mm.stl", units="mm")
    assert np.allclose(in_m.mesh.vertices, in_mm.mesh.vertices, atol=1e-8)
    contacts = np.asarray(in_m.mesh.vertices)[[5, 300, 700]]
    a = plan(in_m, contacts, finger=FINGER, top_k=8)
    b = plan(in_mm, contacts, finger=FINGER, top_k=8)
    assert a.feasible_count == b.feasible_count
    assert [g.candidate for g in a.grasps] == [g.candidate for g in b.grasps]
    assert np.allclose([g.epsilon for g in a.grasps], [g.epsilon for g in b.grasps], rtol=1e-5)


# ---------------------------------------------------------------- heatmap


def test_heatmap_file_reloads_with_colours_and_scalars(tmp_path, torus, demo_plan) -> None:  # type: ignore[no-untyped-def]
    path = export_heatmap(tmp_path / "heat.ply", torus, demo_plan)
    back = trimesh.load(path, process=False)
    assert len(back.vertices) == len(torus.mesh.vertices)
    assert np.allclose(back.vertices, torus.mesh.vertices, atol=1e-6)  # float32 in the file
    colours = np.asarray(back.visual.vertex_colors)[:, :3]
    raw = back.metadata["_ply_raw"]["vertex"]["data"]
    status = np.asarray(raw["status"]).ravel()
    quality = np.asarray(raw["quality"]).ravel()
    for c in demo_plan.fixed_contacts:
        nearest = int(np.argmin(np.linalg.norm(back.vertices - c.position, axis=1)))
        assert status[nearest] == 4 and tuple(colours[nearest]) == STATUS_COLOURS[4]
    for g in demo_plan.grasps:
        assert status[g.candidate] == 5
    bad = np.flatnonzero(demo_plan.tested & ~demo_plan.feasible_mask & (status == 1))
    assert len(bad) and (colours[bad] == STATUS_COLOURS[1]).all() and (quality[bad] == 0).all()
    good = status == 3
    assert good.any() and (quality[good] > 0).all()
    with pytest.raises(InputError) as info:
        export_heatmap(tmp_path / "heat.txt", torus, demo_plan)
    assert info.value.field == "export"


# ---------------------------------------------------------------- CLI


def _write_box(tmp_path):  # type: ignore[no-untyped-def]
    path = tmp_path / "box.stl"
    path.write_bytes(box602().export(file_type="stl"))
    return path


def test_cli_plan_on_a_mesh_file_with_negative_coordinates(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    path = _write_box(tmp_path)
    heat = tmp_path / "heat.ply"
    code = main(
        [
            "plan",
            str(path),
            "--contact",
            "-0.05,0.01,0.02",
            "--contact",
            "0.05,-0.02,0.01",
            "--contact",
            "0.01,0.03,-0.05,0,0,-1",
            "--finger-radius",
            "0.004",
            "--table",
            "-0.05",
            "--top",
            "5",
            "--json",
            "--export",
            str(heat),
        ]
    )
    out = capsys.readouterr()
    assert code == 0
    doc = json.loads(out.out)
    assert doc["fingers"] == 4 and len(doc["fixed_contacts"]) == 3
    assert doc["fixed_contacts"][2]["normal"] == [0.0, 0.0, -1.0]
    assert np.isclose(doc["fixed_contacts"][0]["position"][0], -0.05)
    assert len(doc["grasps"]) == 5 and doc["grasps"][0]["rank"] == 1
    assert "[plan] force_closure" in out.err  # progress on stderr
    assert heat.is_file() and len(trimesh.load(heat, process=False).vertices) > 0


def test_cli_table_output_and_errors(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    path = _write_box(tmp_path)
    ok = ["plan", str(path), "--contact", "-0.05,0.01,0.02", "--contact", "0.05,-0.02,0.01"]
    assert main([*ok, "--contact", "0.01,0.03,-0.05", "--quiet"]) == 0
    out = capsys.readouterr()
    assert "rank" in out.out and out.err == ""
    # off the surface: exit 2, the message names the contact
    assert main([*ok, "--contact", "0.01,0.03,-0.2", "--quiet"]) == 2
    assert "contacts[2]" in capsys.readouterr().err
    # only two contacts
    assert main([*ok, "--quiet"]) == 2
    assert "at least 3" in capsys.readouterr().err
    # not numbers: argparse usage error
    with pytest.raises(SystemExit) as info:
        main([*ok, "--contact", "a,b,c"])
    assert info.value.code == 2
    assert "X,Y,Z" in capsys.readouterr().err


def test_cli_demo(capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["demo", "--top", "3", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "torus1225 (demo)" in out and "collision-free" in out
    assert main(["demo", "--top", "3", "--json", "--quiet"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["grasps"]) == 3 and doc["collision_free_count"] > 0


def test_per_mesh_derived_data_follows_edits() -> None:
    """Face bounds (and the fcl BVH) are built once per mesh and rebuilt after an edit."""
    from planner.geometry._meshcache import derived

    mesh = box602()
    calls: list[int] = []

    def build(m):  # type: ignore[no-untyped-def]
        calls.append(1)
        return float(np.asarray(m.vertices)[:, 0].max())

    assert derived(mesh, "xmax", build) == pytest.approx(0.05)
    assert derived(mesh, "xmax", build) == pytest.approx(0.05) and len(calls) == 1
    mesh.vertices = np.asarray(mesh.vertices) * 2.0
    assert derived(mesh, "xmax", build) == pytest.approx(0.1) and len(calls) == 2
    # snapping on the edited mesh uses the new geometry
    info = mesh_from_arrays(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    first = snap_contacts(info, BOX_CONTACTS_2X)
    assert all(c.distance_moved < 1e-9 for c in first)


BOX_CONTACTS_2X = np.array([[-0.1, 0.02, 0.04], [0.1, -0.04, 0.02], [0.02, 0.06, -0.1]])
