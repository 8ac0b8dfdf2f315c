"""The durable mesh store (service/store/durable.py): the file format and its checks, atomic writes,
quarantine, the size bound, a full disk, and the service on top of it (TestClient).

The fault tests against a real server (SIGKILL, several uvicorn workers) are in
tests/test_service/store/test_store_server.py.
"""

from __future__ import annotations

import contextlib
import errno
import multiprocessing as mp
import os
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from planner.geometry.objects import box602, icosphere642, torus1225
from service import jobs
from service.http.app import create_app
from service.models import PlanRequest
from service.settings import Settings
from service.store.cache import StoredMesh, stored
from service.store.durable import (
    MeshDamaged,
    MeshStore,
    MeshTooLarge,
    StoreFull,
    StoreUnavailable,
    decode,
    encode,
)

PLAN = PlanRequest.model_config["json_schema_extra"]["examples"][0]  # type: ignore[index]
BOX_CONTACTS = [
    {"position": [-0.05, 0.01, 0.02]},
    {"position": [0.05, -0.02, 0.01]},
    {"position": [0.01, 0.03, -0.05]},
]


def _mesh(obj: Any) -> StoredMesh:
    payload = jobs.parse_arrays(
        {
            "vertices": np.asarray(obj.vertices),
            "faces": np.asarray(obj.faces),
            "units": "m",
            "max_faces": 10**6,
        }
    )
    return stored(payload)


def _boxes(n: int) -> list[StoredMesh]:
    return [_mesh(box602(0.05 + 0.001 * i)) for i in range(n)]


def _same_payload(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert set(a) == set(b)
    for key in a:
        if isinstance(a[key], np.ndarray):
            assert a[key].dtype == b[key].dtype and np.array_equal(a[key], b[key]), key
        else:
            assert a[key] == b[key] and type(a[key]) is type(b[key]), key


def _files(root: Path) -> list[str]:
    return sorted(p.name for p in root.iterdir() if p.is_file())


# ---------------------------------------------------------------------------- format, checks


def test_a_stored_mesh_reads_back_exactly(tmp_path: Path) -> None:
    store = MeshStore(tmp_path, 10**8)
    mesh = _mesh(torus1225())
    assert store.put(mesh) is True
    assert _files(tmp_path) == [f"{mesh.id}.mesh"]
    again = store.get(mesh.id)
    assert again is not None and again.id == mesh.id and again.nbytes == mesh.nbytes
    _same_payload(again.payload, mesh.payload)
    assert again.summary() == mesh.summary()
    # the planner's view of it is the same mesh (info_from_payload: no cleaning again)
    a, b = jobs.info_from_payload(mesh.payload), jobs.info_from_payload(again.payload)
    assert a.torque_scale == b.torque_scale and a.volume == b.volume
    assert store.put(mesh) is False  # a good copy is there: not written again
    assert _files(tmp_path) == [f"{mesh.id}.mesh"]


def test_a_reopened_store_serves_what_was_put(tmp_path: Path) -> None:
    meshes = _boxes(3)
    store = MeshStore(tmp_path, 10**8)
    for m in meshes:
        store.put(m)
    reopened = MeshStore(tmp_path, 10**8)
    for m in meshes:
        got = reopened.get(m.id)
        assert got is not None
        _same_payload(got.payload, m.payload)
    assert {e.id for e in reopened.entries()} == {m.id for m in meshes}
    assert reopened.usage() == (3, sum((tmp_path / f"{m.id}.mesh").stat().st_size for m in meshes))


@pytest.mark.parametrize("key", ["demo", "../../etc/passwd", "0" * 31, "A" * 32, "x.mesh", ""])
def test_only_content_ids_name_files(tmp_path: Path, key: str) -> None:
    store = MeshStore(tmp_path, 10**8)
    assert store.path(key) is None
    assert store.get(key) is None
    assert store.delete(key) is False
    assert not store.contains(key)


def _damage(path: Path, how: str) -> None:
    data = bytearray(path.read_bytes())
    if how == "truncated-body":
        data = data[:-100]
    elif how == "truncated-header":
        data = data[:30]
    elif how == "empty":
        data = bytearray()
    elif how == "flip-last-byte":
        data[-1] ^= 0x01
    elif how == "flip-body":
        data[len(data) // 2] ^= 0x10
    elif how == "flip-header":
        data[20] ^= 0x04
    elif how == "flip-digest":
        n = int.from_bytes(data[12:16], "little")
        data[16 + n + 3] ^= 0x80
    elif how == "flip-magic":
        data[0] ^= 0x20
    elif how == "appended":
        data += b"\0"
    path.write_bytes(bytes(data))


DAMAGES = [
    "truncated-body",
    "truncated-header",
    "empty",
    "flip-last-byte",
    "flip-body",
    "flip-header",
    "flip-digest",
    "flip-magic",
    "appended",
]


@pytest.mark.parametrize("how", DAMAGES)
def test_a_damaged_file_is_detected_and_quarantined(tmp_path: Path, how: str) -> None:
    store = MeshStore(tmp_path, 10**8)
    mesh = _mesh(box602())
    store.put(mesh)
    path = tmp_path / f"{mesh.id}.mesh"
    _damage(path, how)
    with pytest.raises(MeshDamaged, match="upload the mesh again"):
        store.get(mesh.id)
    assert not path.exists()
    assert len(list((tmp_path / "quarantine").glob("*.mesh"))) == 1
    assert len(list((tmp_path / "quarantine").glob("*.why"))) == 1
    assert store.quarantined == 1
    with pytest.raises(MeshDamaged):  # still answered as damaged, also by a restarted store
        MeshStore(tmp_path, 10**8).get(mesh.id)
    assert mesh.id not in {e.id for e in store.entries()}
    store.put(mesh)  # uploaded again: served again
    got = store.get(mesh.id)
    assert got is not None
    _same_payload(got.payload, mesh.payload)


def test_the_arrays_must_hash_to_the_file_name(tmp_path: Path) -> None:
    """A whole, self-consistent file under another mesh's name is not served as that mesh."""
    store = MeshStore(tmp_path, 10**8)
    a, b = _boxes(2)
    store.put(a)
    os.replace(tmp_path / f"{a.id}.mesh", tmp_path / f"{b.id}.mesh")
    with pytest.raises(MeshDamaged, match="do not hash"):
        store.get(b.id)


def test_decode_rejects_what_encode_did_not_make() -> None:
    mesh = _mesh(box602())
    data = encode(mesh)
    _same_payload(decode(data, mesh.id).payload, mesh.payload)
    for bad in (b"", b"GRASPMSH", data[:-1], data + b"x", b"X" + data[1:]):
        with pytest.raises(ValueError):
            decode(bad, mesh.id)


def test_a_header_damaged_file_is_quarantined_by_the_listing(tmp_path: Path) -> None:
    store = MeshStore(tmp_path, 10**8)
    a, b = _boxes(2)
    store.put(a)
    store.put(b)
    _damage(tmp_path / f"{a.id}.mesh", "flip-header")
    assert [e.id for e in store.entries()] == [b.id]
    with pytest.raises(MeshDamaged):
        store.get(a.id)


# ------------------------------------------------------------------------ writes, temporaries


def _put_in_process(root: str, index: int, go: Any) -> None:
    mesh = _mesh(icosphere642())
    store = MeshStore(root, 10**8)
    go.wait()
    store.put(mesh)


def test_concurrent_writers_of_one_mesh_share_one_whole_file(tmp_path: Path) -> None:
    """Eight processes store the same mesh at once: one file, whole, and no temporary left."""
    ctx = mp.get_context("fork")
    go = ctx.Event()
    procs = [ctx.Process(target=_put_in_process, args=(str(tmp_path), i, go)) for i in range(8)]
    for p in procs:
        p.start()
    time.sleep(0.5)
    go.set()
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    mesh = _mesh(icosphere642())
    assert _files(tmp_path) == [f"{mesh.id}.mesh"]
    got = MeshStore(tmp_path, 10**8).get(mesh.id)
    assert got is not None
    _same_payload(got.payload, mesh.payload)


def test_leftover_temporaries_are_removed_at_open(tmp_path: Path) -> None:
    MeshStore(tmp_path, 10**8)
    dead = subprocess.run(["true"], check=True)  # a pid that has exited
    del dead
    gone_pid = 2**22 + 12345  # above the default pid_max: never a live process
    stale = tmp_path / f".tmp-{'a' * 32}-{gone_pid}-0011"
    stale.write_bytes(b"GRASPMSH partial")
    live = tmp_path / f".tmp-{'b' * 32}-{os.getpid()}-0022"
    live.write_bytes(b"GRASPMSH being written")
    old = tmp_path / f".tmp-{'c' * 32}-{os.getpid()}-0033"
    old.write_bytes(b"GRASPMSH left long ago")
    os.utime(old, (time.time() - 3600, time.time() - 3600))
    store = MeshStore(tmp_path, 10**8)
    assert store.removed_temporaries == 2
    assert _files(tmp_path) == [live.name]  # a write in progress in a live process stays
    assert store.entries() == []  # and is never listed


def test_a_failed_write_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    store = MeshStore(tmp_path, 10**8)
    kept = _mesh(box602())
    store.put(kept)
    real_write = os.write
    calls = {"n": 0}

    def full_after_a_while(fd: int, data: Any) -> int:
        calls["n"] += 1
        if calls["n"] > 1:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(fd, bytes(data)[:4096])  # a short write first, then the disk fills

    monkeypatch.setattr("service.store.durable.os.write", full_after_a_while)
    big = _mesh(torus1225())
    with pytest.raises(StoreFull, match="full"):
        store.put(big)
    monkeypatch.undo()
    assert _files(tmp_path) == [f"{kept.id}.mesh"]
    assert store.get(big.id) is None
    assert store.get(kept.id) is not None
    assert store.write_errors == 1


def test_a_store_that_cannot_be_written_is_refused_at_open(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(StoreUnavailable, match="cannot be written"):
        MeshStore(blocker / "meshes", 10**8)


# ---------------------------------------------------------------------------------- the bound


def test_the_store_evicts_the_least_recently_used_beyond_its_bound(tmp_path: Path) -> None:
    meshes = _boxes(4)
    size = len(encode(meshes[0]))
    store = MeshStore(tmp_path, 3 * size + size // 2)  # room for three
    t = time.time()
    for i, m in enumerate(meshes[:3]):
        store.put(m)
        os.utime(tmp_path / f"{m.id}.mesh", (t - 300 + i, t - 300 + i))  # stored in order
    # the first is used again (reads refresh the last use once it is older than a few s)
    assert store.get(meshes[0].id) is not None
    store.put(meshes[3])
    ids = {e.id for e in store.entries()}
    assert ids == {meshes[0].id, meshes[2].id, meshes[3].id}  # meshes[1]: least recently used
    assert store.evictions == 1
    assert store.usage()[1] <= store.max_bytes
    with pytest.raises(MeshTooLarge, match="GRASP_STORE_BYTES"):
        MeshStore(tmp_path, size - 1).put(_mesh(torus1225()))


# --------------------------------------------------------------------------- a real full disk


@contextlib.contextmanager
def _tmpfs(path: Path, size: str) -> Iterator[Path]:
    path.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({proc.stderr.strip()}); ENOSPC is injected above")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def test_a_full_tmpfs_refuses_the_upload_and_keeps_the_rest(tmp_path: Path) -> None:
    """A 256 KiB tmpfs: meshes are stored until the disk is full; then StoreFull, no partial
    file, and every mesh stored before is still whole."""
    with _tmpfs(tmp_path / "disk", "256k") as disk:
        store = MeshStore(disk / "meshes", 10**9)
        ok: list[StoredMesh] = []
        with pytest.raises(StoreFull, match="No space left on device"):
            for m in _boxes(40):  # about 29 kB each
                store.put(m)
                ok.append(m)
        assert 3 <= len(ok) < 40
        assert not [n for n in os.listdir(disk / "meshes") if n.startswith(".tmp-")]
        reopened = MeshStore(disk / "meshes", 10**9)
        for m in ok:
            got = reopened.get(m.id)
            assert got is not None
            _same_payload(got.payload, m.payload)


# ------------------------------------------------------------------ the service over a store


def _app(root: Path, **kw: Any) -> TestClient:
    settings = Settings(pool_size=1, store_dir=str(root), **kw)
    return TestClient(create_app(settings))


def _upload(c: TestClient, obj: Any) -> str:
    r = c.post(
        "/v1/meshes",
        content=bytes(obj.export(file_type="stl")),
        headers={"content-type": "model/stl"},
    )
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def _box_plan(mesh_id: str) -> dict[str, Any]:
    return {**PLAN, "mesh": {"id": mesh_id}, "contacts": BOX_CONTACTS, "obstacles": []}


def _without_timings(doc: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in doc.items() if k != "timings_ms"}


def test_an_acknowledged_upload_is_on_disk_and_survives_a_restart(tmp_path: Path) -> None:
    with _app(tmp_path) as c:
        mesh_id = _upload(c, box602())
        # on disk when the 201 came, whole
        assert (tmp_path / f"{mesh_id}.mesh").is_file()
        assert MeshStore(tmp_path, 10**9).get(mesh_id) is not None
        before = c.post("/v1/plan", json=_box_plan(mesh_id)).json()
        summary = c.get(f"/v1/meshes/{mesh_id}").json()
    with _app(tmp_path) as restarted:  # a new process's memory: only the store knows it
        assert restarted.get(f"/v1/meshes/{mesh_id}").json() == summary
        after = restarted.post("/v1/plan", json=_box_plan(mesh_id)).json()
        assert _without_timings(after) == _without_timings(before)
        assert before["grasps"]


def test_two_workers_on_one_store_see_the_same_meshes(tmp_path: Path) -> None:
    """Two app instances on one directory stand for two uvicorn workers: an upload to one is
    served by the other; a delete by one is seen by the other, which held it in memory."""
    with _app(tmp_path) as a, _app(tmp_path) as b:
        mesh_id = _upload(a, box602())
        assert b.get(f"/v1/meshes/{mesh_id}").status_code == 200
        assert b.post("/v1/plan", json=_box_plan(mesh_id)).status_code == 200
        listed = [m["id"] for m in b.get("/v1/meshes").json()["meshes"]]
        assert listed == ["demo", mesh_id]
        assert a.delete(f"/v1/meshes/{mesh_id}").status_code == 204
        r = b.get(f"/v1/meshes/{mesh_id}")  # b had it in memory; the store says it is gone
        assert r.status_code == 404 and r.json()["type"].endswith("/unknown-mesh")
        assert b.post("/v1/plan", json=_box_plan(mesh_id)).status_code == 404
        assert b.delete(f"/v1/meshes/{mesh_id}").status_code == 404


def test_the_listing(tmp_path: Path) -> None:
    with _app(tmp_path) as c:
        empty = c.get("/v1/meshes").json()
        assert empty["count"] == 1 and empty["meshes"][0]["id"] == "demo"
        assert empty["meshes"][0]["built_in"] is True and empty["durable"] is True
        first = _upload(c, box602())
        second = _upload(c, icosphere642())
        doc = c.get("/v1/meshes").json()
        assert [m["id"] for m in doc["meshes"]] == ["demo", second, first]  # recent first
        sizes = {m["id"]: m["bytes"] for m in doc["meshes"][1:]}
        assert sizes == {k: (tmp_path / f"{k}.mesh").stat().st_size for k in (first, second)}
        assert doc["stored_bytes"] == sum(sizes.values()) and doc["count"] == 3
        by_id = {m["id"]: m for m in doc["meshes"]}
        assert by_id[first]["faces"] == len(box602().faces)
        # inline meshes of a plan are not stored, nor listed
        inline = {
            **_box_plan("x"),
            "mesh": {"vertices": box602().vertices.tolist(), "faces": box602().faces.tolist()},
        }
        assert c.post("/v1/plan", json=inline).status_code == 200
        assert c.get("/v1/meshes").json()["count"] == 3
    with TestClient(create_app(Settings(pool_size=1))) as memory:  # no store: memory
        mesh_id = _upload(memory, box602())
        doc = memory.get("/v1/meshes").json()
        assert doc["durable"] is False and [m["id"] for m in doc["meshes"]] == ["demo", mesh_id]


def test_a_damaged_file_answers_404_upload_again(tmp_path: Path) -> None:
    with _app(tmp_path) as c:
        mesh_id = _upload(c, box602())
    _damage(tmp_path / f"{mesh_id}.mesh", "flip-body")
    with _app(tmp_path) as c:
        for r in (
            c.get(f"/v1/meshes/{mesh_id}"),
            c.get(f"/v1/meshes/{mesh_id}/geometry"),
            c.post("/v1/plan", json=_box_plan(mesh_id)),
        ):
            assert r.status_code == 404, r.text
            body = r.json()
            assert body["type"].endswith("/mesh-damaged") and body["title"] == "Damaged mesh"
            assert "upload the mesh again" in body["detail"]
        assert "grasp_store_quarantined_total 1.0" in c.get("/metrics").text
        assert _upload(c, box602()) == mesh_id  # uploaded again: served again
        assert c.post("/v1/plan", json=_box_plan(mesh_id)).status_code == 200


def test_eviction_and_store_size_are_in_the_metrics(tmp_path: Path) -> None:
    size = len(encode(_boxes(1)[0]))
    with _app(tmp_path, store_bytes=max(2 * size + 100, 1024 * 1024)) as c:
        ids = [_upload(c, box602(0.05 + 0.001 * i)) for i in range(40)]
        text = c.get("/metrics").text
        metrics = {
            line.split()[0]: float(line.split()[1])
            for line in text.splitlines()
            if line.startswith("grasp_store")
        }
        assert metrics["grasp_store_max_bytes"] == 1024 * 1024
        assert 0 < metrics["grasp_store_bytes"] <= 1024 * 1024
        assert metrics["grasp_store_evictions_total"] == 40 - metrics["grasp_store_meshes"]
        assert metrics["grasp_store_evictions_total"] > 0
        assert c.get(f"/v1/meshes/{ids[-1]}").status_code == 200


def test_a_full_disk_is_507_and_loses_nothing_acknowledged(tmp_path: Path) -> None:
    with _tmpfs(tmp_path / "disk", "256k") as disk:
        root = disk / "meshes"
        with _app(root) as c:
            acknowledged = []
            codes = []
            for i in range(20):
                stl = bytes(box602(0.05 + 0.001 * i).export(file_type="stl"))
                r = c.post("/v1/meshes", content=stl, headers={"content-type": "model/stl"})
                codes.append(r.status_code)
                if r.status_code == 201:
                    acknowledged.append(r.json()["id"])
                else:
                    assert r.status_code == 507, r.text
                    body = r.json()
                    assert body["type"].endswith("/store-full") and "full" in body["detail"]
            assert 201 in codes and 507 in codes and 500 not in codes
            assert "grasp_store_write_errors_total" in c.get("/metrics").text
        with _app(root) as restarted:
            for mesh_id in acknowledged:
                assert restarted.get(f"/v1/meshes/{mesh_id}").status_code == 200
            assert restarted.get("/v1/meshes").json()["count"] == len(acknowledged) + 1


def test_an_unavailable_store_is_503_never_500(tmp_path: Path) -> None:
    root = tmp_path / "meshes"
    with _app(root) as c:
        mesh_id = _upload(c, box602())
        c.app.state.cache.delete(mesh_id)  # not in memory: the store must be read
        moved = tmp_path / "moved"
        root.rename(moved)
        root.write_text("the store's directory is a file now")
        for r in (
            c.post(
                "/v1/meshes",
                content=bytes(icosphere642().export(file_type="stl")),
                headers={"content-type": "model/stl"},
            ),
            c.get(f"/v1/meshes/{mesh_id}"),
            c.get("/v1/meshes"),
            c.delete(f"/v1/meshes/{mesh_id}"),
        ):
            assert r.status_code == 503, r.text
            assert r.json()["type"].endswith("/store-unavailable")
        assert c.get("/metrics").status_code == 200
        assert c.post("/v1/plan", json=PLAN).status_code == 200  # the demo needs no store


def test_serve_refuses_several_workers_without_a_store(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from service.server import serve

    monkeypatch.setenv("GRASP_STORE_DIR", "")
    assert serve(port=1, workers=2) == 2
    err = capsys.readouterr().err
    assert "--workers 2 needs the durable mesh store" in err and "GRASP_STORE_DIR" in err


def test_serve_refuses_a_store_it_cannot_write(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from service.server import serve

    blocker = tmp_path / "file"
    blocker.write_text("x")
    monkeypatch.setenv("GRASP_STORE_DIR", str(blocker / "meshes"))
    assert serve(port=1) == 2
    assert "cannot be written" in capsys.readouterr().err


# ------------------------------------------------------------------ hostile files, a hung disk

#: a reader blocked on a FIFO is released (and the test failed) after this long
_HANG_GUARD_S = 30.0


def _unblocked(fifos: list[Path], fn: Any) -> Any:
    """``fn()`` in a thread; if it is still running after :data:`_HANG_GUARD_S` (blocked
    opening one of ``fifos``), the FIFOs are opened for writing to release it and the test
    fails instead of hanging."""
    import threading

    out: list[Any] = []

    def run() -> None:
        try:
            out.append(fn())
        except BaseException as exc:
            out.append(exc)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(_HANG_GUARD_S)
    if t.is_alive():
        for fifo in fifos:
            with contextlib.suppress(OSError):
                os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        t.join(10)
        pytest.fail(f"the store blocked on a FIFO for {_HANG_GUARD_S:.0f} s")
    return out[0]


def test_non_regular_files_in_the_store_are_refused_not_read(tmp_path: Path) -> None:
    """A FIFO (whose open blocks until a writer comes) or a directory under a mesh's name is
    answered StoreUnavailable at once and left out of the listing; a FIFO as a quarantine
    note does not block either."""
    store = MeshStore(tmp_path, 10**8)
    good = _mesh(box602())
    store.put(good)
    fifo, folder, noted = "a" * 32, "b" * 32, "c" * 32
    os.mkfifo(tmp_path / f"{fifo}.mesh")
    (tmp_path / f"{folder}.mesh").mkdir()
    note = store.quarantine_dir / f"{noted}.20260101T000000.1.why"
    os.mkfifo(note)
    (store.quarantine_dir / f"{noted}.20260101T000000.1.mesh").write_bytes(b"damaged")
    fifos = [tmp_path / f"{fifo}.mesh", note]
    got = _unblocked(fifos, lambda: store.get(fifo))
    assert isinstance(got, StoreUnavailable), got
    assert str(got) == (
        "the mesh store cannot be read (the file of this mesh is a FIFO, not a regular file)"
    )
    got = _unblocked(fifos, lambda: store.get(folder))
    assert isinstance(got, StoreUnavailable) and "is a directory, not a regular file" in str(got)
    got = _unblocked(fifos, lambda: store.get(noted))
    assert isinstance(got, MeshDamaged) and got.why == "it failed its checks earlier"
    listed = _unblocked(fifos, store.entries)
    assert [e.id for e in listed] == [good.id]
    assert store.usage() == (1, (tmp_path / f"{good.id}.mesh").stat().st_size)
    assert (tmp_path / f"{fifo}.mesh").exists()  # left for a person to look at


def test_store_calls_have_a_deadline_and_a_bound() -> None:
    """A store call stuck on the disk (here: on an event the test holds) answers
    StoreUnavailable at the deadline; once STORE_CALLS of them are stuck, the next waits its
    deadline for a free slot and says so; when the disk comes back, calls succeed."""
    import threading

    from service.store.cache import MeshCache
    from service.store.durable import STORE_CALLS, Meshes

    meshes = Meshes(MeshCache(10**8), None)
    disk = threading.Event()
    try:
        for _ in range(STORE_CALLS):
            with pytest.raises(StoreUnavailable, match=r"did not answer within 0\.2 s \(a hung"):
                meshes.call(0.2, disk.wait)
        with pytest.raises(StoreUnavailable, match=f"{STORE_CALLS} calls to it are still waiting"):
            meshes.call(0.2, lambda: 42)
    finally:
        disk.set()
    assert meshes.call(10.0, lambda: 42) == 42
    assert meshes.call(None, lambda: 43) == 43


def test_a_hung_store_read_is_503_at_the_request_deadline(tmp_path: Path) -> None:
    """GET /v1/meshes/{id} whose store read blocks (on an event, released by a guard after
    30 s) answers 503 store-unavailable at GRASP_DEADLINE_S (1 s here); the service keeps
    answering, and once the read is released the mesh is served."""
    import threading

    root = tmp_path / "meshes"
    with _app(root, deadline_s=1.0) as c:
        mesh_id = _upload(c, box602())
        c.app.state.cache.delete(mesh_id)  # not in memory: the store must be read
        store = c.app.state.store
        disk = threading.Event()
        guard = threading.Timer(_HANG_GUARD_S, disk.set)
        guard.start()
        read = store._read
        store._read = lambda key, path: (disk.wait(), read(key, path))[1]
        try:
            r = c.get(f"/v1/meshes/{mesh_id}")
            assert r.status_code == 503, r.text
            assert r.json()["type"].endswith("/store-unavailable")
            assert r.json()["detail"] == (
                "the mesh store did not answer within 1 s (a hung disk or network file system?)"
            )
            assert c.get("/healthz").status_code == 200
            assert c.post("/v1/plan", json=PLAN).status_code == 200  # the demo needs no store
        finally:
            disk.set()
            guard.cancel()
        assert c.get(f"/v1/meshes/{mesh_id}").status_code == 200


def test_metrics_answer_while_the_store_hangs(tmp_path: Path) -> None:
    """/metrics reads the store's gauges within GRASP_DEADLINE_S (1 s here): with the store's
    listing blocked on an event, it still answers 200 (the gauges keep their last values), and
    once the disk is back the gauges are read again."""
    import threading

    root = tmp_path / "meshes"
    with _app(root, deadline_s=1.0) as c:
        _upload(c, box602())
        store = c.app.state.store
        assert "grasp_store_meshes 1.0" in c.get("/metrics").text
        disk = threading.Event()
        guard = threading.Timer(_HANG_GUARD_S, disk.set)
        guard.start()
        usage = store.usage
        store.usage = lambda: (disk.wait(), usage())[1]
        try:
            r = c.get("/metrics")
            assert r.status_code == 200 and "grasp_store_meshes 1.0" in r.text
            assert not disk.is_set()  # answered while the listing still hangs
        finally:
            disk.set()
            guard.cancel()
        store.usage = usage
        _upload(c, torus1225())
        assert "grasp_store_meshes 2.0" in c.get("/metrics").text
