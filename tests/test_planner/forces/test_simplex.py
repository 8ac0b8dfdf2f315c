"""The payload's compiled simplex (planner.forces.simplex): its answers against the cvxpy
reference under every contact model, warm starts against cold ones, a batch against one grasp
at a time, the frictionless pair by hand, and its two re-checks catching a wrong kernel (the
payload then comes from clarabel, still right)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from planner import ForceOptions, ForceStatus, payload
from planner.closure.contact_model import ContactModel
from planner.forces import _simplex
from planner.forces import simplex as fast
from planner.forces.arguments import default_directions

G = 9.81
CVXPY = ForceOptions(backend="cvxpy")
MODELS = [
    {"friction_model": "linearized"},
    {"friction_model": "linearized", "torsional_friction": 0.004, "cone_edges": 6},
    {"friction_model": "coulomb"},
    {"friction_model": "coulomb", "torsional_friction": 0.004},
    {"friction_model": "coulomb", "friction": 0.0},
]
IDS = ["pyramid", "pyramid-soft", "coulomb", "coulomb-soft", "frictionless"]


def grasps(count: int, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``count`` seeded grasps of ``n`` fingers on a 5 cm sphere about a centre off the
    origin: points and normals (count, n, 3), the centre (3,)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(count, n, 3))
    u /= np.linalg.norm(u, axis=2, keepdims=True)
    c = np.array([0.01, -0.02, 0.005])
    return c + 0.05 * u, u, c


def model_of(physics: dict[str, Any]) -> ContactModel:
    return ContactModel(
        physics.get("friction", 0.5),
        physics.get("cone_edges", 8),
        physics["friction_model"],
        physics.get("torsional_friction", 0.0),
    )


@pytest.mark.parametrize("physics", MODELS, ids=IDS)
@pytest.mark.parametrize("n", [3, 4, 5])
def test_the_simplex_payloads_are_the_reference_s(physics: dict[str, Any], n: int) -> None:
    pts, nrm, c = grasps(4, n, seed=n)
    limits = np.linspace(8.0, 12.0, n)
    out = fast.simplex_payloads(
        pts, nrm, model_of(physics), c, limits, default_directions(), G, 1e-6
    )
    assert out.ok.all()
    for j in range(len(pts)):
        ref = payload(pts[j], nrm[j], max_force=limits, center=c, options=CVXPY, **physics)
        assert ref.status is ForceStatus.OPTIMAL
        top = max(float(ref.masses_kg.max()), 1e-3)
        np.testing.assert_allclose(out.masses[j], ref.masses_kg, rtol=1e-4, atol=1e-4 * top)


def test_the_frictionless_pair_holds_along_its_axis_only() -> None:
    pts = np.array([[[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0]]])
    nrm = np.array([[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]])
    dirs = default_directions()
    model = ContactModel(0.0, 8, "coulomb", 0.0)
    out = fast.simplex_payloads(pts, nrm, model, np.zeros(3), np.full(2, 10.0), dirs, G, 1e-6)
    assert out.ok.all()
    along = np.abs(dirs[:, 0]) == 1.0
    np.testing.assert_allclose(out.masses[0][along], 10.0 / G, rtol=1e-9)
    np.testing.assert_array_equal(out.masses[0][~along], 0.0)


@pytest.mark.parametrize("physics", MODELS[:2], ids=IDS[:2])
def test_a_warm_start_gives_each_direction_s_cold_answer(physics: dict[str, Any]) -> None:
    """The dual simplex from the last direction's basis ends where a fresh start ends."""
    pts, nrm, c = grasps(6, 4, seed=1)
    model = model_of(physics)
    from planner.forces.cones import columns

    cols = columns(pts.reshape(-1, 3), nrm.reshape(-1, 3), model, c)
    d = cols.shape[1]
    wh = cols.wrench.reshape(6, 4, d, 6).copy()
    wh[..., 3:] /= 0.07
    args = (wh, cols.normal.reshape(6, 4, d), np.ones((6, 4)), default_directions(), False, 0.5)
    s_warm, _, _, st_warm, _ = _simplex.solve(*args, warm=True)
    s_cold, _, _, st_cold, _ = _simplex.solve(*args, warm=False)
    np.testing.assert_array_equal(st_warm, st_cold)
    held = st_cold == _simplex.OPTIMAL
    assert held.any() and (~held).any()  # (random grasps: some directions are not held)
    np.testing.assert_allclose(s_warm[held], s_cold[held], rtol=1e-9)


def test_a_batch_is_each_grasp_alone_and_threads_change_nothing() -> None:
    from concurrent.futures import ThreadPoolExecutor

    pts, nrm, c = grasps(7, 4, seed=5)
    model = ContactModel(0.5, 8, "linearized", 0.0)
    limits = np.full(4, 10.0)
    dirs = default_directions()
    batch = fast.simplex_payloads(pts, nrm, model, c, limits, dirs, G, 1e-6)
    with ThreadPoolExecutor(2) as pool:
        shared = fast.simplex_payloads(
            pts, nrm, model, c, limits, dirs, G, 1e-6, executor=pool, threads=2
        )
    np.testing.assert_array_equal(batch.masses, shared.masses)
    for j in range(len(pts)):
        one = fast.simplex_payloads(pts[j : j + 1], nrm[j : j + 1], model, c, limits, dirs, G, 1e-6)
        np.testing.assert_array_equal(one.masses[0], batch.masses[j])
        np.testing.assert_array_equal(one.forces[0], batch.forces[j])


@pytest.mark.parametrize("corrupt", ["scale", "duals"])
def test_a_wrong_kernel_is_caught_and_clarabel_answers(
    corrupt: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A kernel that claims 10% more (its forces then break the bounds) or returns useless
    duals (no bound on the answer) fails the re-checks; planner.payload then solves the grasp
    with clarabel and is right."""
    pts, nrm, c = grasps(1, 4, seed=2)
    honest = payload(pts[0], nrm[0], max_force=10.0, center=c)
    solve = _simplex.solve

    def wrong(*args: Any, **kwargs: Any) -> Any:
        s, x, y, status, steps = solve(*args, **kwargs)
        if corrupt == "scale":
            s = s / 1.1
        else:
            y = np.zeros_like(y)
        return s, x, y, status, steps

    monkeypatch.setattr(_simplex, "solve", wrong)
    model = ContactModel(0.5, 8, "coulomb", 0.0)
    out = fast.simplex_payloads(pts, nrm, model, c, np.full(4, 10.0), default_directions(), G, 1e-6)
    assert not out.ok.any()
    again = payload(pts[0], nrm[0], max_force=10.0, center=c)
    assert again.status is ForceStatus.OPTIMAL
    np.testing.assert_allclose(again.masses_kg, honest.masses_kg, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("physics", MODELS[:4], ids=IDS[:4])
def test_the_simplex_grip_forces_are_the_reference_s(physics: dict[str, Any]) -> None:
    """Force-closure grasps (six fingers spread on the sphere hold every direction): the
    simplex's grip force (planner.grip_force's default) is the cvxpy reference's."""
    from planner import Load, grip_force

    six = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    rng = np.random.default_rng(9)
    for _ in range(2):
        u = six + rng.normal(scale=0.15, size=(6, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        load = Load(0.3, acceleration=(0.5, 0.0, 1.0))
        quick = grip_force(0.05 * u, u, load=load, center=[0.0, 0.0, 0.0], **physics)
        ref = grip_force(0.05 * u, u, load=load, center=[0.0, 0.0, 0.0], options=CVXPY, **physics)
        assert quick.feasible and ref.feasible and quick.force is not None
        np.testing.assert_allclose(quick.needed, ref.needed, rtol=1e-4)
        assert quick.worst == ref.worst


def test_a_lying_kernel_s_grip_force_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    pts, nrm, c = grasps(1, 6, seed=4)
    model = ContactModel(0.5, 8, "coulomb", 0.0)
    loads = 0.3 * G * default_directions()
    honest = fast.simplex_grip_forces(pts, nrm, model, c, loads, 1e-6)
    assert honest.ok.all()
    solve = _simplex.solve

    def wrong(*args: Any, **kwargs: Any) -> Any:
        s, x, y, status, steps = solve(*args, **kwargs)
        return s * 0.9, x, y, status, steps  # claims 10% less force than its forces need

    monkeypatch.setattr(_simplex, "solve", wrong)
    assert not fast.simplex_grip_forces(pts, nrm, model, c, loads, 1e-6).ok.any()


@pytest.mark.parametrize("law", ["linearized", "coulomb"])
def test_a_box_s_flat_faces_the_common_case(law: str) -> None:
    """Grasps a plan finds on box602 (coplanar contacts, antipodal pairs: degenerate programs):
    planner.payload (the simplex, clarabel where it does not answer) is the reference's."""
    from planner import Contact, mesh_from_arrays, plan
    from planner.geometry.objects import box602

    box = box602()
    info = mesh_from_arrays(np.asarray(box.vertices), np.asarray(box.faces))
    v = np.asarray(info.mesh.vertices)
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(3):
        fixed = [Contact(v[i]) for i in rng.choice(len(v), 3, replace=False)]
        r = plan(info, fixed, top_k=6, friction_model=law)
        fp = np.array([c.position for c in r.fixed_contacts])
        fn = np.array([c.normal for c in r.fixed_contacts])
        for g in r.grasps[::3]:
            pts, nrm = np.vstack([fp, g.position]), np.vstack([fn, g.normal])
            kw: dict[str, Any] = {"max_force": 10.0, "center": info.center_of_mass}
            got = payload(pts, nrm, friction_model=law, **kw)
            ref = payload(pts, nrm, friction_model=law, options=CVXPY, **kw)
            assert got.status is ref.status is ForceStatus.OPTIMAL
            top = max(float(ref.masses_kg.max()), 1e-3)
            np.testing.assert_allclose(got.masses_kg, ref.masses_kg, rtol=1e-5, atol=1e-5 * top)
            checked += 1
    assert checked >= 4


def test_threads_asking_for_the_kernel_at_once_compile_it_once() -> None:
    """The first call from two threads at once (a plan's payload threads, no warm-up):
    both get the one compiled kernel (a race once jitted a jitted function and raised)."""
    import subprocess
    import sys

    probe = (
        "import numpy as np\n"
        "from concurrent.futures import ThreadPoolExecutor\n"
        "from planner.forces import _simplex\n"
        "wh = np.zeros((1, 2, 3, 6)); wh[0, 0, :, :3] = np.eye(3); wh[0, 1, :, :3] = -np.eye(3)\n"
        "nm = np.tile([1.0, 0.0, 0.0], (1, 2, 1))\n"
        "go = lambda _: _simplex.solve(wh, nm, np.ones((1, 2)), np.eye(3)[:1], True, 0.5)[0]\n"
        "with ThreadPoolExecutor(4) as pool:\n"
        "    print(sorted(float(s[0, 0]) for s in pool.map(go, range(4))))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[1.0, 1.0, 1.0, 1.0]"


def test_a_plan_s_shared_contacts_are_built_once_and_answer_as_each_grasp_alone() -> None:
    """Grasps sharing their first three contacts (a plan's fixed ones; their columns and
    frames are built once, planner._rows.distinct_slots): the batch's answers are each grasp's
    own, bit for bit, and the reference's."""
    from planner._rows import distinct_slots

    pts, nrm, c = grasps(6, 4, seed=11)
    pts[:, :3], nrm[:, :3] = pts[0, :3], nrm[0, :3]
    pick, index = distinct_slots(pts, nrm)
    assert len(pick) == 3 + 6
    np.testing.assert_array_equal(pts.reshape(-1, 3)[pick][index], pts)
    for physics in (MODELS[0], MODELS[2]):
        model = model_of(physics)
        limits = np.full(4, 10.0)
        dirs = default_directions()
        batch = fast.simplex_payloads(pts, nrm, model, c, limits, dirs, G, 1e-6)
        assert batch.ok.any()
        for j in range(len(pts)):
            one = fast.simplex_payloads(
                pts[j : j + 1], nrm[j : j + 1], model, c, limits, dirs, G, 1e-6
            )
            assert one.ok[0] == batch.ok[j]
            np.testing.assert_array_equal(one.masses[0], batch.masses[j])
            np.testing.assert_array_equal(one.forces[0], batch.forces[j])
        j = int(np.argmax(batch.ok))
        ref = payload(pts[j], nrm[j], max_force=limits, center=c, options=CVXPY, **physics)
        top = max(float(ref.masses_kg.max()), 1e-3)
        np.testing.assert_allclose(batch.masses[j], ref.masses_kg, rtol=1e-4, atol=1e-4 * top)


def test_a_solving_order_changes_the_path_not_the_answers() -> None:
    """The kernel solves the directions in ``order`` (the warm path) and answers in the
    caller's order: the same as solving the reordered directions and undoing the order."""
    pts, nrm, c = grasps(3, 4, seed=3)
    from planner.forces.cones import columns

    cols = columns(pts.reshape(-1, 3), nrm.reshape(-1, 3), model_of(MODELS[0]), c)
    d = cols.shape[1]
    wh = cols.wrench.reshape(3, 4, d, 6).copy()
    wh[..., 3:] /= 0.07
    dirs = default_directions()
    order = fast._path(dirs)
    assert not np.array_equal(order, np.arange(len(dirs)))
    args = (wh, cols.normal.reshape(3, 4, d), np.ones((3, 4)))
    s_path, x_path, y_path, st_path, _ = _simplex.solve(*args, dirs, False, 0.5, order=order)
    s_ref, x_ref, y_ref, st_ref, _ = _simplex.solve(*args, dirs[order], False, 0.5)
    back = np.argsort(order)
    np.testing.assert_array_equal(st_path, st_ref[:, back])
    np.testing.assert_array_equal(s_path, s_ref[:, back])
    np.testing.assert_array_equal(x_path, x_ref[:, back])
    np.testing.assert_array_equal(y_path, y_ref[:, back])
