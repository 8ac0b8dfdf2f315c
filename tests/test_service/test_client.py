"""The Python client of the REST API (service/client.py) against a real ``grasp-planner serve``
(uvicorn, tests/live_server.py): the same answers as the library on the same input, problems
as typed exceptions, and the retries (the waits counted through an injected sleep, never
slept for real)."""

from __future__ import annotations

import ast
import asyncio
import contextlib
import json
import threading
import time
from collections.abc import Callable, Iterator
from email.utils import formatdate
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
import uvicorn
from live_server import LiveServer, free_port, shared_server
from pool_jobs import TABLE, Gate

import planner
from planner import (
    DEMO_HAND_FREE,
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    Contact,
    ContactForces,
    FingerModel,
    GraspEvaluation,
    HandPose,
    HandSynthesisResult,
    Load,
    MeshInfo,
    Plane,
    PlanParams,
    PlanResult,
    SynthesisResult,
    contact_forces,
    demo_hand,
    evaluate_grasp,
    grip_force,
    load_mesh,
    mesh_from_arrays,
    payload,
    plan,
    snap_contacts,
    synthesize,
)
from planner.geometry.objects import DEMO_CONTACT_VERTICES, DEMO_FINGER, box602, torus1225
from planner.hands import demo_hand_path
from service import client as client_module
from service.client import (
    PROBLEM_CLASSES,
    AsyncClient,
    Client,
    Conflict,
    ForcesAnswer,
    NotFound,
    Overloaded,
    RemoteHandPose,
    Retry,
    ServiceError,
    StoredHand,
    StoredMesh,
    TooManyRequests,
    TransportError,
    ValidationProblem,
    grasps_call,
    plan_document,
    retry_after_seconds,
)
from service.http.app import create_app
from service.models import CUBE_FACES, CUBE_VERTICES, GraspsRequest, PlanRequest
from service.problems import PROBLEM_TYPES, TYPE_BASE
from service.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
FOURTH = 1224  # a torus vertex that completes the demo contacts to force closure
#: the service's threads per plan: the epsilon ranking's work (``epsilon_hulls``) depends on it,
#: the grasps do not
THREADS = Settings().plan_threads
BOX_CONTACTS = [[-0.05, 0.01, 0.02], [0.05, -0.02, 0.01], [0.01, 0.03, -0.05]]


@pytest.fixture(scope="module")
def server() -> Iterator[LiveServer]:
    with shared_server() as live:
        yield live


@pytest.fixture(scope="module")
def api(server: LiveServer) -> Iterator[Client]:
    with Client(server.base_url) as c:
        yield c


@pytest.fixture(scope="module")
def demo() -> tuple[MeshInfo, list[Contact], dict[str, Any]]:
    """The service's demo mesh (id ``demo``: the torus cleaned as the service cleans it), its
    contacts, and the demo plan's finger and table."""
    tri = torus1225()
    v = np.asarray(tri.vertices)
    info = mesh_from_arrays(v, np.asarray(tri.faces), units="m")
    options = {
        "finger": FingerModel(*DEMO_FINGER),
        "obstacles": [Plane([0.0, 0.0, float(v[:, 2].min())], [0.0, 0.0, 1.0])],
    }
    return info, [Contact(v[i]) for i in DEMO_CONTACT_VERTICES], options


def _same(remote: dict[str, Any], local: dict[str, Any]) -> None:
    """Two plan or synthesis documents are equal but for the time each run took (the same
    stages, timed on different runs)."""
    a, b = dict(remote), dict(local)
    assert a.pop("timings_ms").keys() == b.pop("timings_ms").keys()
    assert a == b


# ------------------------------------------------------------------ against the live server


def test_upload_an_stl_then_plan_on_it(api: Client, tmp_path: Path) -> None:
    stl = bytes(box602().export(file_type="stl"))
    (tmp_path / "box.stl").write_bytes(stl)
    mesh = api.upload(tmp_path / "box.stl")  # the format from the file name
    assert isinstance(mesh, StoredMesh) and mesh.faces == 1200 and mesh.watertight
    assert api.upload(stl, format="stl").id == mesh.id  # bytes: the same mesh, the same id
    remote = api.plan(mesh, BOX_CONTACTS, top_k=3, include_feasible=True)
    local = plan(load_mesh(stl, file_type="stl"), BOX_CONTACTS, top_k=3, threads=THREADS)
    assert isinstance(remote, PlanResult) and remote.from_json and len(remote.grasps) == 3
    _same(remote.to_dict(include_feasible=True), local.to_dict(include_feasible=True))
    assert np.array_equal(remote.feasible, local.feasible)
    assert api.plan(mesh.id, BOX_CONTACTS, top_k=3).feasible.shape == (0,)  # not asked for


def test_a_mesh_info_goes_inline(api: Client) -> None:
    """A MeshInfo is sent as its cleaned vertices and faces (POST /v1/plan's inline arrays)."""
    info = load_mesh(bytes(box602().export(file_type="stl")), file_type="stl")
    remote = api.plan(info, BOX_CONTACTS, top_k=2)
    _same(remote.to_dict(), plan(info, BOX_CONTACTS, top_k=2, threads=THREADS).to_dict())
    with pytest.raises(planner.InputError, match="mesh"):
        api.delete(info)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "options",
    [
        {"top_k": 5},
        {"top_k": 5, "friction_model": "linearized"},
        {"top_k": 3, "torsional_friction": 0.005},
        {"candidates": "surface", "samples": 400, "seed": 3, "rank_by": "margin", "top_k": 4},
    ],
    ids=["default", "linearized", "coulomb-soft", "surface-margin"],
)
def test_plan_equals_the_library(api: Client, demo, options) -> None:  # type: ignore[no-untyped-def]
    info, contacts, extra = demo
    remote = api.plan("demo", contacts, **extra, **options)
    local = plan(info, contacts, **extra, **options, threads=THREADS)
    assert remote.grasps
    assert remote.friction_model == options.get("friction_model", "coulomb")  # the default
    _same(remote.to_dict(), local.to_dict())


def test_force_closure_equals_evaluate_grasp(api: Client, demo) -> None:  # type: ignore[no-untyped-def]
    info, contacts, _ = demo
    grasp = [*contacts, Contact(np.asarray(info.mesh.vertices)[FOURTH])]
    for options in ({}, {"friction_model": "linearized"}, {"friction": 0.3, "cone_edges": 6}):
        remote = api.force_closure("demo", grasp, **options)  # type: ignore[arg-type]
        local = evaluate_grasp(info, grasp, **options)  # type: ignore[arg-type]
        assert isinstance(remote, GraspEvaluation) and remote.from_json
        assert remote.to_dict() == local.to_dict()
    # rows instead of Contact objects, as the library takes them
    rows = np.array([c.position for c in grasp])
    assert api.force_closure("demo", rows).to_dict() == evaluate_grasp(info, rows).to_dict()


def test_forces_equal_contact_forces(api: Client, demo) -> None:  # type: ignore[no-untyped-def]
    """POST /v1/forces through the client: contact_forces, payload and grip_force of the
    library on the snapped contacts about the mesh's centre of mass."""
    info, contacts, _ = demo
    grasp = [*contacts, Contact(np.asarray(info.mesh.vertices)[FOURTH])]
    remote = api.forces("demo", grasp, load=0.3, max_force=10.0, payload=True, grip=True)
    snapped = snap_contacts(info, grasp, min_contacts=1)
    pts = np.array([c.position for c in snapped])
    nrm = np.array([c.normal for c in snapped])
    center = info.center_of_mass
    local = contact_forces(pts, nrm, load=Load(0.3), max_force=10.0, center=center)
    assert isinstance(remote, ForcesAnswer) and isinstance(remote.forces, ContactForces)
    assert remote.forces.to_dict() == local.to_dict()
    np.testing.assert_array_equal(remote.points, pts)
    np.testing.assert_array_equal(remote.normals, nrm)
    assert remote.payload == payload(pts, nrm, max_force=10.0, center=center).to_dict()
    assert remote.grip == grip_force(pts, nrm, load=Load(0.3), center=center).to_dict()
    # a wrench, other cones and a list of bounds; payload and grip not asked for
    options: dict[str, Any] = {"friction_model": "linearized", "cone_edges": 6, "objective": "sum"}
    wrench = [0.0, 0.0, -2.0, 0.0, 0.01, 0.0]
    other = api.forces("demo", grasp, wrench=wrench, max_force=[9.0] * 4, **options)
    mine = contact_forces(pts, nrm, wrench=wrench, max_force=[9.0] * 4, center=center, **options)
    assert other.forces.to_dict() == mine.to_dict() and other.payload is other.grip is None


def test_two_fingers_on_an_inline_cube_press_m_g_over_2_mu(api: Client) -> None:
    cube = mesh_from_arrays(*_cube_arrays())
    rows = [[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0]]
    answer = api.forces(cube, rows, load=Load(0.3), friction=0.5)
    np.testing.assert_allclose(answer.forces.normal_forces, [0.3 * 9.81 / 1.0] * 2, rtol=1e-6)
    with pytest.raises(ValidationProblem) as caught:
        api.forces(cube, rows, load=0.3, max_force=[5.0, -1.0])
    assert caught.value.field == "max_force[1]"


def _cube_arrays() -> tuple[np.ndarray, np.ndarray]:
    return np.array(CUBE_VERTICES, dtype=np.float64), np.array(CUBE_FACES)


def test_grasps_equal_synthesize(api: Client, demo) -> None:  # type: ignore[no-untyped-def]
    """A small seeded synthesis whose attempts end it (the time budget never does)."""
    info, _, extra = demo
    options: dict[str, Any] = {"fingers": 3, "count": 2, "seed": 1, "attempts": 4}
    remote = api.grasps("demo", **options, **extra, time_budget_s=300.0)
    local = synthesize(info, **options, **extra, time_budget_s=300.0)
    assert isinstance(remote, SynthesisResult) and remote.grasps and not local.budget_exhausted
    _same(remote.to_dict(), local.to_dict())
    assert (remote.fingers, remote.attempts, remote.friction) == (3, 4, 0.5)


def test_a_hand_uploaded_then_planned_and_closed_equals_the_library(api: Client, demo) -> None:  # type: ignore[no-untyped-def]
    """upload_hand, hand, plan(hand=...) and force_closure(hand=...) against a live server: the
    library's answers on the same hand (the demo hand's URDF, uploaded as a file)."""
    info, _, extra = demo
    stored = api.upload_hand(demo_hand_path("urdf"))
    assert isinstance(stored, StoredHand) and not stored.built_in
    assert stored.finger_names == demo_hand().finger_names
    assert api.hand(stored.id) == stored
    assert api.hand("demo-hand").built_in
    pose = RemoteHandPose(stored, DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
    table = extra["obstacles"]
    remote = api.plan("demo", hand=pose, finger=DEMO_HAND_FREE, obstacles=table, top_k=3)
    local_pose = HandPose(demo_hand(), DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
    local = plan(
        info, hand=local_pose, finger=DEMO_HAND_FREE, obstacles=table, top_k=3, threads=THREADS
    )
    assert remote.grasps and remote.grasps[0].joints is not None
    _same(remote.to_dict(), local.to_dict())
    closed = {**DEMO_HAND_JOINTS, **dict(local.grasps[0].joints or {})}
    whole = api.force_closure("demo", hand=RemoteHandPose("demo-hand", DEMO_HAND_WRIST, closed))
    expected = evaluate_grasp(info, hand=HandPose(demo_hand(), DEMO_HAND_WRIST, closed))
    assert whole.to_dict() == expected.to_dict() and whole.collision_free is True
    with pytest.raises(NotFound) as err:
        api.hand("0123abcd")
    assert err.value.kind == "unknown-hand"
    with pytest.raises(planner.InputError, match="finger"):
        api.plan("demo", hand=pose, obstacles=table)  # no finger named


def test_hand_grasps_equal_synthesize_with_the_hand(api: Client, demo) -> None:  # type: ignore[no-untyped-def]
    """grasps(..., hand=...) with the demo hand and with an uploaded copy of its URDF: the
    library's HandSynthesisResult, and each grasp closes as a whole grasp."""
    info, _, extra = demo
    table = extra["obstacles"]
    # the attempts end it, never the budget (the default 10 s of a loaded machine's clock could)
    options: dict[str, Any] = {
        "count": 2,
        "attempts": 2,
        "seed": 3,
        "cone_edges": 6,
        "time_budget_s": 300.0,
    }
    local = synthesize(info, hand=demo_hand(), obstacles=table, **options)
    assert local.grasps and not local.budget_exhausted
    remote = api.grasps("demo", hand="demo-hand", obstacles=table, **options)
    assert isinstance(remote, HandSynthesisResult) and remote.grasps
    _same(remote.to_dict(), local.to_dict())
    assert (remote.friction, remote.cone_edges, remote.attempts) == (0.5, 6, 2)
    stored = api.upload_hand(demo_hand_path("urdf"))
    again = api.grasps("demo", hand=stored, obstacles=table, fingers=4, **options)
    _same(again.to_dict(), local.to_dict())
    g = remote.grasps[0]
    whole = api.force_closure("demo", hand=RemoteHandPose(stored, g.wrist, g.joints))
    assert whole.force_closure and whole.collision_free is True
    with pytest.raises(ValidationProblem) as caught:
        api.grasps("demo", hand="demo-hand", fingers=3, **options)
    assert caught.value.field == "fingers"
    with pytest.raises(NotFound) as missing:
        api.grasps("demo", hand="0123abcd", **options)
    assert (missing.value.kind, missing.value.field) == ("unknown-hand", "hand.id")


def test_meshes_lists_and_delete_removes(api: Client) -> None:
    box = box602()
    box.apply_scale(1.5)  # a mesh of its own: other tests keep theirs
    mesh = api.upload(bytes(box.export(file_type="obj").encode()), format="obj", units="m")
    listing = api.meshes()
    assert listing.ids[0] == "demo" and mesh.id in listing.ids
    assert listing.count == len(listing.meshes) and listing.durable
    entry = next(m for m in listing.meshes if m.id == mesh.id)
    assert entry.faces == mesh.faces and not entry.built_in and entry.bytes
    api.delete(mesh)
    assert mesh.id not in api.meshes().ids
    with pytest.raises(NotFound) as gone:
        api.delete(mesh.id)
    assert (gone.value.status, gone.value.kind, gone.value.field) == (
        404,
        "unknown-mesh",
        "mesh_id",
    )
    with pytest.raises(Conflict) as built_in:
        api.delete("demo")
    assert built_in.value.kind == "built-in"


@pytest.mark.parametrize(
    ("call", "cls", "kind", "field"),
    [
        (
            lambda c, k: c.plan("demo", k, friction=-1.0),
            ValidationProblem,
            "validation",
            "friction",
        ),
        (lambda c, k: c.plan("no-such-mesh", k), NotFound, "unknown-mesh", "mesh.id"),
        (
            lambda c, k: c.plan("demo", [*k[:1], Contact([0.0, 0.0, 0.5]), *k[2:]]),
            ValidationProblem,
            "invalid-input",
            "contacts[1]",
        ),
        (
            lambda c, k: c.force_closure("demo", k, cone_edges=2),
            ValidationProblem,
            None,
            "cone_edges",
        ),
        (lambda c, k: c.grasps("demo", fingers=2), ValidationProblem, None, "fingers"),
    ],
    ids=["friction", "unknown-mesh", "contact-off-surface", "cone-edges", "two-fingers"],
)
def test_problems_are_typed_exceptions_naming_the_field(api, demo, call, cls, kind, field) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(cls) as caught:
        call(api, demo[1])
    err = caught.value
    assert err.field == field and err.detail and err.title and err.type.startswith(TYPE_BASE)
    assert err.status == PROBLEM_TYPES[err.kind].status and (kind is None or err.kind == kind)
    assert isinstance(err, ValueError) == (cls is ValidationProblem)  # as InputError is
    assert err.document["field"] == field


def test_the_async_twin_gives_the_same_answers(server: LiveServer, api: Client, demo) -> None:  # type: ignore[no-untyped-def]
    info, contacts, extra = demo
    grasp = [*contacts, Contact(np.asarray(info.mesh.vertices)[FOURTH])]

    async def calls() -> tuple[PlanResult, GraspEvaluation, list[str]]:
        async with AsyncClient(server.base_url) as aapi:
            planned, evaluated = await asyncio.gather(
                aapi.plan("demo", contacts, top_k=4, **extra), aapi.force_closure("demo", grasp)
            )
            with pytest.raises(ValidationProblem) as caught:
                await aapi.plan("demo", contacts, friction=-1.0)
            assert caught.value.field == "friction"
            held = await aapi.forces("demo", grasp, load=0.3)
            assert held.to_dict() == api.forces("demo", grasp, load=0.3).to_dict()
            return planned, evaluated, (await aapi.meshes()).ids

    planned, evaluated, ids = asyncio.run(calls())
    _same(planned.to_dict(), plan(info, contacts, top_k=4, **extra, threads=THREADS).to_dict())
    assert evaluated.to_dict() == evaluate_grasp(info, grasp).to_dict()
    assert "demo" in ids


def test_no_server_is_a_transport_error() -> None:
    with Client(f"http://127.0.0.1:{free_port()}", timeout=5.0) as nobody:
        with pytest.raises(TransportError) as caught:
            nobody.meshes()
    assert isinstance(caught.value.__cause__, httpx.TransportError)


# ------------------------------------------------------------------------ the retry logic


def _mock(
    answers: list[tuple[int, dict[str, str]]], seen: list[httpx.Request]
) -> httpx.MockTransport:
    """A transport that answers each request with the next (status, headers) of ``answers``
    (a problem document for an error status, the demo listing for 200), recording them."""
    listing = {"meshes": [], "count": 0, "stored_bytes": 0, "max_bytes": 1, "durable": False}

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request)
        status, headers = answers[min(len(seen), len(answers)) - 1]
        if status == 200:
            return httpx.Response(200, json=listing)
        kind = "client-limit" if status == 429 else "overloaded"
        problem = PROBLEM_TYPES[kind].example()
        return httpx.Response(
            status, json=problem, headers={"content-type": "application/problem+json", **headers}
        )

    return httpx.MockTransport(handler)


def test_503_and_429_are_retried_honouring_retry_after() -> None:
    seen: list[httpx.Request] = []
    waits: list[float] = []
    answers = [(503, {"Retry-After": "2"}), (429, {"Retry-After": "3"}), (200, {})]
    transport = _mock(answers, seen)
    with Client("http://api.test", "tok", transport=transport, sleep=waits.append) as c:
        assert c.meshes().count == 0
    assert len(seen) == 3 and waits == [2.0, 3.0]
    assert all(r.headers["authorization"] == "Bearer tok" for r in seen)


def test_without_retry_after_the_waits_double_and_the_attempts_are_bounded() -> None:
    seen: list[httpx.Request] = []
    waits: list[float] = []
    retry = Retry(attempts=4, backoff_s=0.25, max_wait_s=0.75)
    with Client(
        "http://api.test", transport=_mock([(503, {})], seen), retry=retry, sleep=waits.append
    ) as c:
        with pytest.raises(Overloaded) as caught:
            c.meshes()
    assert len(seen) == 4 and waits == [0.25, 0.5, 0.75]  # the last capped at max_wait_s
    assert caught.value.kind == "overloaded" and caught.value.retry_after is None
    # a long Retry-After is capped too, and one attempt means no retry
    seen.clear(), waits.clear()
    with Client(
        "http://api.test",
        transport=_mock([(429, {"Retry-After": "3600"})], seen),
        sleep=waits.append,
    ) as c:
        with pytest.raises(TooManyRequests) as limited:
            c.meshes()
    assert len(seen) == Retry().attempts and waits == [Retry().max_wait_s] * (len(seen) - 1)
    assert limited.value.retry_after == 3600.0 and limited.value.status == 429
    seen.clear()
    with Client(
        "http://api.test", transport=_mock([(503, {})], seen), retry=Retry(attempts=1)
    ) as c:
        with pytest.raises(Overloaded):
            c.meshes()
    assert len(seen) == 1


def test_other_errors_are_not_retried() -> None:
    seen: list[httpx.Request] = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request)
        return httpx.Response(422, json=PROBLEM_TYPES["validation"].example())

    with Client("http://api.test", transport=httpx.MockTransport(handler), sleep=pytest.fail) as c:
        with pytest.raises(ValidationProblem) as caught:
            c.meshes()
    assert len(seen) == 1 and caught.value.field == "friction"
    assert caught.value.errors == [dict(e) for e in PROBLEM_TYPES["validation"].errors or ()]


def test_the_async_twin_retries_the_same_way() -> None:
    seen: list[httpx.Request] = []
    waits: list[float] = []

    async def sleep(seconds: float) -> None:
        waits.append(seconds)

    async def run() -> int:
        transport = _mock([(503, {"Retry-After": "1"}), (503, {}), (200, {})], seen)
        async with AsyncClient("http://api.test", transport=transport, sleep=sleep) as c:
            return (await c.meshes()).count

    assert asyncio.run(run()) == 0
    assert len(seen) == 3 and waits == [1.0, 1.0]  # Retry-After, then backoff_s * 2


def test_retry_after_as_seconds_or_a_date() -> None:
    now = 1_800_000_000.0
    assert retry_after_seconds("7", lambda: now) == 7.0
    assert retry_after_seconds(formatdate(now + 30, usegmt=True), lambda: now) == 30.0
    assert retry_after_seconds(formatdate(now - 30, usegmt=True), lambda: now) == 0.0
    for bad in (None, "", "soon", "inf", "nan"):
        assert retry_after_seconds(bad, lambda: now) is None
    with pytest.raises(ValueError, match="attempts"):
        Retry(attempts=0)
    with pytest.raises(ValueError, match="backoff_s"):
        Retry(backoff_s=-1.0)


@contextlib.contextmanager
def _threaded_server(settings: Settings) -> Iterator[tuple[str, Any, asyncio.AbstractEventLoop]]:
    """uvicorn serving ``create_app(settings)`` (with the test jobs) from a thread: its base
    URL, the app and the server's event loop (to put jobs on its pool)."""
    app = create_app(settings, job_table=TABLE)
    loops: list[asyncio.AbstractEventLoop] = []

    async def asgi(scope: Any, receive: Any, send: Any) -> None:
        if not loops:
            loops.append(asyncio.get_running_loop())
        await app(scope, receive, send)

    port = free_port()
    config = uvicorn.Config(asgi, host="127.0.0.1", port=port, log_level="warning", ws="none")
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    end = time.monotonic() + 120
    while not (server.started and app.state.ready):
        assert thread.is_alive() and time.monotonic() < end, "the server did not start"
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}", app, loops[0]
    finally:
        server.should_exit = True
        thread.join(timeout=60)


def test_a_full_pool_is_retried_until_it_has_room(tmp_path: Path, demo) -> None:  # type: ignore[no-untyped-def]
    """The live 503: one worker, no queue, held busy by a job that waits at a gate; the
    client's first plan is a 503 ``overloaded`` with Retry-After, its injected sleep opens the
    gate (and waits until the worker is free), and the retry plans."""
    info, contacts, extra = demo
    settings = Settings(pool_size=1, queue_size=0, client_concurrency=0, store_dir=None)
    gate = Gate("client-retry").close()
    with _threaded_server(settings) as (url, app, loop):
        pool = app.state.pool
        busy = asyncio.run_coroutine_threadsafe(pool.run("block", {"gate": gate.name}, 60.0), loop)
        gate.wait_arrived()
        waits: list[float] = []

        def sleep(seconds: float) -> None:
            waits.append(seconds)
            gate.open()
            assert busy.result(timeout=60) == {"gate": gate.name}

        with Client(url, sleep=sleep) as c:
            result = c.plan("demo", contacts, top_k=3, **extra)
    assert waits == [1.0]  # one 503 with Retry-After: 1, then the plan
    local = plan(info, contacts, top_k=3, **extra, threads=settings.plan_threads)
    _same(result.to_dict(), local.to_dict())


# --------------------------------------------------------------------- one contract, checked


def test_every_problem_type_has_its_exception() -> None:
    assert client_module.TYPE_BASE == TYPE_BASE
    assert set(PROBLEM_CLASSES) == set(PROBLEM_TYPES)
    for kind, p in PROBLEM_TYPES.items():
        cls = PROBLEM_CLASSES[kind]
        assert issubclass(cls, ServiceError)
        if p.status:  # the class of the kind is the class of its status, or more precise
            assert issubclass(cls, client_module.STATUS_CLASSES.get(p.status, ServiceError)) or (
                p.status == 429 and cls is TooManyRequests
            ), (kind, cls)
        response = httpx.Response(p.status or 418, json=p.example())
        err = client_module.problem_of(response)
        assert type(err) is cls and err.kind == kind and err.field == p.field


def test_the_plan_document_is_the_rest_request_of_the_same_params(demo) -> None:  # type: ignore[no-untyped-def]
    """The client's body is what service/models.py reads back to the same PlanParams, for
    every field (no drift between the client and the REST model)."""
    _, contacts, extra = demo
    params = PlanParams(
        contacts=(*contacts[:2], Contact(contacts[2].position, normal=[0.0, 0.0, 1.0])),
        friction=0.7,
        cone_edges=6,
        method="sufficient",
        bases=50,
        selection="random",
        candidates="surface",
        samples=123,
        seed=9,
        finger=extra["finger"],
        obstacles=tuple(extra["obstacles"]),
        top_k=7,
        rank_by="margin",
        friction_model="coulomb",
        torsional_friction=0.002,
    )
    doc = json.loads(json.dumps(plan_document("demo", params, include_feasible=True)))
    request = PlanRequest.model_validate(doc)
    assert request.to_params().describe() == params.describe() and request.return_feasible
    expected = PlanRequest.from_params(params, {"id": "demo"}).model_dump(mode="json")
    assert expected.pop("return_heatmap") is False  # the client has no heatmap (a viewer's)
    assert expected.pop("hand") is None  # contacts: no hand (sent only with hand=...)
    assert doc == expected | {"return_feasible": True}
    assert set(client_module.PlanOptions.__annotations__) == set(params.options()) - {
        "snap_tolerance"
    }


def test_the_grasps_document_is_synthesize_s_arguments(demo) -> None:  # type: ignore[no-untyped-def]
    _, _, extra = demo
    options: dict[str, Any] = {"fingers": 3, "count": 2, "seed": 4, "samples": 50, **extra}
    call = grasps_call("demo", options)  # type: ignore[arg-type]
    kwargs = GraspsRequest.model_validate(call.json).to_params().options()
    expected = {**client_module.SYNTHESIS_DEFAULTS, **options}
    assert kwargs.keys() == expected.keys()
    for name, value in expected.items():
        got = kwargs[name]
        if name == "finger":
            assert (got.radius, got.length, got.clearance) == DEMO_FINGER
        elif name == "obstacles":
            assert [(o.point.tolist(), o.normal.tolist()) for o in got] == [
                (o.point.tolist(), o.normal.tolist()) for o in value
            ]
        else:
            assert got == value, name


def test_the_client_uses_only_what_planner_exports() -> None:
    tree = ast.parse((ROOT / "service" / "client.py").read_text())
    used: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("planner"):
            assert node.module == "planner", node.module
            used |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("service"):
            pytest.fail(f"the client imports {node.module}: it is a face of its own")
    assert used and used <= set(planner.__all__), used - set(planner.__all__)


def test_client_arguments_are_checked_before_sending(demo) -> None:  # type: ignore[no-untyped-def]
    fail: Callable[[httpx.Request], httpx.Response] = lambda r: pytest.fail("sent")  # noqa: E731
    with Client("http://api.test", transport=httpx.MockTransport(fail)) as c:
        with pytest.raises(planner.InputError, match="format"):
            c.upload(b"solid x")
        with pytest.raises(planner.InputError, match=r"contacts: .*got shape \(3, 2\)"):
            c.plan("demo", np.zeros((3, 2)))
        with pytest.raises(planner.InputError, match="mesh"):
            c.plan(3.0, demo[1])
        with pytest.raises(planner.InputError, match="touch_tolerance"):
            c.plan("demo", demo[1], finger=FingerModel(0.004, touch_tolerance=0.1))
