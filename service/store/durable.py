"""The durable mesh store: every uploaded mesh on disk, by content id (``GRASP_STORE_DIR``).

An upload is answered 201 only once its mesh is on disk: the file is written under a temporary
name, fsynced, renamed to ``<id>.mesh`` and the directory fsynced. A crash at any point leaves
either the whole file or none under that name (a temporary file is never listed nor read, and is
removed at the next start). Uploads of one mesh by several processes write the same bytes under
the same name (the id is a hash of the cleaned mesh), so they share one file; a reader never
sees a torn one.

Every read verifies two SHA-256 digests (the header's and the arrays') and that the arrays hash
to the file's id. A file that fails is never served: it is moved to ``quarantine/`` and its id
answers 404 ``mesh-damaged`` (upload the mesh again) until a good copy is uploaded.

The store is bounded in bytes (``GRASP_STORE_BYTES``): after a write, the least recently used
meshes (file modification time, refreshed when a mesh is used) are deleted until the total fits.

:class:`Meshes` puts the in-memory LRU (:class:`service.store.cache.MeshCache`) in front of the
store.
Every process (uvicorn worker) that opens the same directory serves every stored mesh: a miss in
memory falls through to the disk, and a hit in memory is checked against the disk, so a mesh
deleted or evicted by another process is gone everywhere. All methods block (disk I/O): the
service calls them in a thread.

File format (``<id>.mesh``, little-endian)::

    b"GRASPMSH" | u32 version (1) | u32 header length n | header: n bytes of UTF-8 JSON |
    32 bytes: SHA-256 of everything before | body: vertices (V, 3) <f8, faces (F, 3) <i8

The header holds the counts, the body's SHA-256 and the cleaned mesh's properties (the payload
of :func:`service.jobs.info_from_payload` without the arrays).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import logging
import os
import re
import secrets
import stat
import struct
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, TypeVar

import numpy as np

from service.store.cache import MeshCache, StoredMesh, mesh_id, stored

logger = logging.getLogger(__name__)
_T = TypeVar("_T")

MAGIC = b"GRASPMSH"
VERSION = 1
_PREFIX = struct.Struct("<8sII")
_DIGEST = 32
#: stored mesh ids are content ids (:func:`service.store.cache.mesh_id`); nothing else names a file
_ID = re.compile(r"^[0-9a-f]{32}$")
_TMP = ".tmp-"
#: a temporary file this old is a leftover even if its process id is alive again (seconds)
_STALE_TMP_S = 60.0
#: a used mesh's modification time is refreshed at most this often (seconds)
_TOUCH_S = 10.0
#: errors that mean the disk (or its quota) is full
_FULL = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG}
#: the payload's properties kept in the header (the arrays are the body)
_PROPERTIES = (
    "watertight",
    "winding_consistent",
    "normals_fixed",
    "volume",
    "center_of_mass",
    "torque_scale",
    "extents",
    "warnings",
)


class StoreError(Exception):
    """Base of the store's errors; ``str()`` says what happened, for a problem's detail."""


class StoreFull(StoreError):
    """The disk under the store is full (ENOSPC, EDQUOT): the mesh was not stored."""


class StoreUnavailable(StoreError):
    """The store cannot be read or written (permissions, a read-only or missing directory, an
    I/O error)."""


class NotRegular(StoreUnavailable):
    """A name in the store is not a regular file (a FIFO, a socket, a device, a directory):
    never read, so it cannot block a reader."""


class MeshTooLarge(StoreError):
    """One mesh file is larger than the store's whole bound."""


class MeshDamaged(StoreError):
    """The stored file of a mesh failed its checks; it was quarantined."""

    def __init__(self, key: str, why: str) -> None:
        super().__init__(
            f"the stored file of mesh {key!r} is damaged ({why}) and was quarantined; upload "
            "the mesh again"
        )
        self.key = key
        self.why = why


@dataclass(frozen=True)
class Entry:
    """One stored mesh as listed: id, counts, file size (bytes) and last use (Unix time, s)."""

    id: str
    vertices: int
    faces: int
    bytes: int
    last_used: float


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return [float(x) for x in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    return value


def encode(mesh: StoredMesh) -> bytes:
    """The file bytes of ``mesh`` (see the module's file format)."""
    p = mesh.payload
    vertices = np.ascontiguousarray(p["vertices"], dtype="<f8")
    faces = np.ascontiguousarray(p["faces"], dtype="<i8")
    body = vertices.tobytes() + faces.tobytes()
    header = {
        "id": mesh.id,
        "vertices": len(vertices),
        "faces": len(faces),
        "body_sha256": hashlib.sha256(body).hexdigest(),
        "stored_at": int(time.time()),  # whole seconds: a file of fixed size
        "payload": {k: _jsonable(p[k]) for k in _PROPERTIES},
    }
    text = json.dumps(header, allow_nan=False, sort_keys=True).encode()
    head = _PREFIX.pack(MAGIC, VERSION, len(text)) + text
    return head + hashlib.sha256(head).digest() + body


def _header(data: bytes) -> tuple[dict[str, Any], int]:
    """The verified header of file bytes ``data`` and where the body starts; ValueError saying
    what is wrong otherwise."""
    if len(data) < _PREFIX.size + _DIGEST:
        raise ValueError(f"truncated: {len(data)} bytes")
    magic, version, n = _PREFIX.unpack_from(data)
    if magic != MAGIC:
        raise ValueError("not a mesh file (bad magic)")
    if version != VERSION:
        raise ValueError(f"unknown format version {version}")
    end = _PREFIX.size + n
    if len(data) < end + _DIGEST:
        raise ValueError(f"truncated in the header: {len(data)} bytes")
    if hashlib.sha256(data[:end]).digest() != data[end : end + _DIGEST]:
        raise ValueError("header checksum mismatch")
    header = json.loads(data[_PREFIX.size : end])
    if not isinstance(header, dict):
        raise ValueError("header is not an object")
    return header, end + _DIGEST


def decode(data: bytes, key: str) -> StoredMesh:
    """The mesh stored as ``data`` under id ``key``, verified; ValueError saying what is wrong."""
    header, start = _header(data)
    v, f = int(header["vertices"]), int(header["faces"])
    size = start + 24 * (v + f)
    if len(data) != size:
        raise ValueError(f"{len(data)} bytes where {size} were written")
    body = memoryview(data)[start:]
    if hashlib.sha256(body).hexdigest() != header["body_sha256"]:
        raise ValueError("body checksum mismatch")
    vertices = np.frombuffer(body, dtype="<f8", count=3 * v).reshape(v, 3).astype(np.float64)
    faces = np.frombuffer(body, dtype="<i8", offset=24 * v).reshape(f, 3).astype(np.int64)
    if header["id"] != key or mesh_id(vertices, faces) != key:
        raise ValueError("the arrays do not hash to the file's id")
    props = header["payload"]
    payload: dict[str, Any] = {"vertices": vertices, "faces": faces}
    for name in _PROPERTIES:
        payload[name] = props[name]
    payload["center_of_mass"] = np.asarray(props["center_of_mass"], dtype=np.float64)
    payload["extents"] = np.asarray(props["extents"], dtype=np.float64)
    payload["warnings"] = list(props["warnings"])
    return stored(payload, key)


_KINDS = (
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISDIR, "a directory"),
)


def open_regular(path: Path) -> BinaryIO:
    """``path`` opened for reading if it is a regular file. It is opened with ``O_NONBLOCK``
    (opening a FIFO with no writer would block forever) and checked with ``fstat`` on the
    opened descriptor (no race with a rename).

    Raises
    ------
    NotRegular
        It is something else.
    OSError
        It cannot be opened (FileNotFoundError when it is not there).
    """
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = next((name for test, name in _KINDS if test(mode)), "not a regular file")
            raise NotRegular(
                f"the mesh store cannot be read (the file of this mesh is {kind}, not a "
                "regular file)"
            )
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


#: store calls from the service that may wait for the disk at once (more would each hold a
#: thread on a hung file system); :meth:`Meshes.call` answers StoreUnavailable beyond them
STORE_CALLS = 8


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class MeshStore:
    """Meshes on disk under ``root``, at most ``max_bytes`` bytes of mesh files in all.

    Opening creates ``root`` (and ``root/quarantine``), checks that it can be written (a probe
    file, written and fsynced) and removes temporary files that crashed writes left; with
    ``writable=False`` (to read another process's store) it does none of that.

    Raises
    ------
    StoreUnavailable
        ``root`` cannot be created or written.
    """

    def __init__(self, root: str | os.PathLike[str], max_bytes: int, writable: bool = True) -> None:
        self.root = Path(root).expanduser().resolve()
        self.quarantine_dir = self.root / "quarantine"
        self.max_bytes = int(max_bytes)
        self.evictions = 0
        self.quarantined = 0
        self.write_errors = 0
        self.removed_temporaries = 0
        self._lock = threading.Lock()
        if not writable:  # a reader (grasp-planner batch): no directory made, nothing removed
            return
        try:
            self.quarantine_dir.mkdir(parents=True, exist_ok=True)
            probe = self.root / f"{_TMP}probe-{os.getpid()}-{secrets.token_hex(4)}"
            fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            try:
                os.write(fd, b"probe")
                os.fsync(fd)
            finally:
                os.close(fd)
                probe.unlink()
        except OSError as exc:
            raise StoreUnavailable(
                f"the mesh store {str(self.root)!r} (GRASP_STORE_DIR) cannot be written: "
                f"{exc.strerror or exc}"
            ) from exc
        self.removed_temporaries = self.clean_temporaries()

    # -- paths --------------------------------------------------------------------------------

    def path(self, key: str) -> Path | None:
        """The file of mesh ``key``, or None when ``key`` is not a content id (it cannot be
        stored: ``demo``, or anything with a path separator)."""
        return self.root / f"{key}.mesh" if _ID.fullmatch(key) else None

    def clean_temporaries(self) -> int:
        """Remove temporary files of writes that did not finish (their process is gone, or they
        are older than a minute); how many."""
        removed = 0
        now = time.time()
        with os.scandir(self.root) as it:
            temporaries = [entry for entry in it if entry.name.startswith(_TMP)]
        for entry in temporaries:
            if not entry.name.startswith(_TMP):
                continue
            parts = entry.name.split("-")
            pid = int(parts[2]) if len(parts) > 2 and parts[2].isdigit() else -1
            try:
                old = now - entry.stat().st_mtime > _STALE_TMP_S
                if old or pid < 0 or not _pid_alive(pid):
                    os.unlink(entry.path)
                    removed += 1
            except FileNotFoundError:
                continue
        if removed:
            logger.warning("mesh store: removed %d unfinished temporary files", removed)
        return removed

    # -- writing ------------------------------------------------------------------------------

    def put(self, mesh: StoredMesh) -> bool:
        """Make ``mesh`` durable: on return its file is on disk (written, fsynced, renamed,
        directory fsynced). True if it was written now, False if a good copy was there already
        (then only its last use is refreshed). Then evicts least recently used meshes beyond
        the bound.

        Raises
        ------
        MeshTooLarge, StoreFull, StoreUnavailable
        """
        target = self.path(mesh.id)
        if target is None:
            raise ValueError(f"not a content id: {mesh.id!r}")
        try:
            if target.exists():
                try:
                    self._read(mesh.id, target)
                    self._touch(target, force=True)
                    return False
                except MeshDamaged:
                    pass  # quarantined: write a good copy below
                except FileNotFoundError:
                    pass
            data = encode(mesh)
            if len(data) > self.max_bytes:
                raise MeshTooLarge(
                    f"the mesh's file takes {len(data)} bytes, more than the whole store's "
                    f"{self.max_bytes} (GRASP_STORE_BYTES)"
                )
            self._write(target, data)
        except OSError as exc:
            with self._lock:
                self.write_errors += 1
            if exc.errno in _FULL:
                raise StoreFull(
                    f"the disk of the mesh store is full ({exc.strerror}); the mesh was not "
                    "stored: free space in GRASP_STORE_DIR or lower GRASP_STORE_BYTES"
                ) from exc
            raise StoreUnavailable(
                f"the mesh store cannot be written ({exc.strerror or exc}); the mesh was not stored"
            ) from exc
        self.evict(keep=mesh.id)
        return True

    def _write(self, target: Path, data: bytes) -> None:
        tmp = self.root / f"{_TMP}{target.stem}-{os.getpid()}-{secrets.token_hex(6)}"
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        try:
            try:
                view = memoryview(data)
                while view:
                    written = os.write(fd, view)
                    view = view[written:]
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, target)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
        self._fsync_dir()

    def _fsync_dir(self) -> None:
        fd = os.open(self.root, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)

    def evict(self, keep: str | None = None) -> list[str]:
        """Delete least recently used meshes (never ``keep``) until the files fit the bound;
        the ids deleted."""
        files = self._files()
        total = sum(size for _, size, _ in files)
        gone: list[str] = []
        for key, size, _ in sorted(files, key=lambda item: item[2]):
            if total <= self.max_bytes:
                break
            if key == keep:
                continue
            path = self.path(key)
            assert path is not None
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                gone.append(key)
            total -= size
        if gone:
            with self._lock:
                self.evictions += len(gone)
            logger.info("mesh store: evicted %d least recently used meshes", len(gone))
        return gone

    # -- reading ------------------------------------------------------------------------------

    def get(self, key: str) -> StoredMesh | None:
        """The verified mesh ``key``, or None if it is not stored.

        Raises
        ------
        MeshDamaged
            Its file failed a check (it is quarantined now), or was quarantined before.
        StoreUnavailable
            The file cannot be read.
        """
        path = self.path(key)
        if path is None:
            return None
        try:
            mesh = self._read(key, path)
        except FileNotFoundError:
            mesh = None
        except OSError as exc:
            raise StoreUnavailable(f"the mesh store cannot be read ({exc.strerror})") from exc
        if mesh is None:
            try:
                self.raise_if_quarantined(key)
            except OSError as exc:
                raise StoreUnavailable(f"the mesh store cannot be read ({exc.strerror})") from exc
            return None
        self._touch(path)
        return mesh

    def _read(self, key: str, path: Path) -> StoredMesh:
        with open_regular(path) as f:
            before = os.fstat(f.fileno())
            data = f.read()
        try:
            return decode(data, key)
        except (ValueError, KeyError, TypeError, struct.error) as exc:
            why = str(exc) if isinstance(exc, ValueError) else f"bad header: {exc!r}"
            self._quarantine(key, path, before, why)
            raise MeshDamaged(key, why) from None

    def _quarantine(self, key: str, path: Path, seen: os.stat_result, why: str) -> None:
        """Move the damaged file away, unless another process replaced it meanwhile."""
        try:
            now = os.stat(path)
        except FileNotFoundError:
            return
        if (now.st_ino, now.st_dev) != (seen.st_ino, seen.st_dev):
            return  # a fresh upload replaced the file since it was read
        stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())
        dest = self.quarantine_dir / f"{key}.{stamp}.{os.getpid()}.mesh"
        with contextlib.suppress(OSError):  # why, for the next requests (and a person)
            dest.with_suffix(".why").write_text(why + "\n")
        with contextlib.suppress(FileNotFoundError):
            os.replace(path, dest)
            with self._lock:
                self.quarantined += 1
            logger.error("mesh store: %s is damaged (%s); moved to %s", path.name, why, dest)
            with contextlib.suppress(OSError):
                self._fsync_dir()

    def raise_if_quarantined(self, key: str) -> None:
        """MeshDamaged if a damaged file of ``key`` was quarantined (and no good copy exists)."""
        if not _ID.fullmatch(key):
            return
        with os.scandir(self.quarantine_dir) as entries:
            names = sorted(e.name for e in entries if e.name.startswith(key + "."))
        if not names:
            return
        why = "it failed its checks earlier"
        for name in reversed(names):  # the latest reason
            if name.endswith(".why"):
                with contextlib.suppress(OSError, UnicodeDecodeError, NotRegular):
                    with open_regular(self.quarantine_dir / name) as f:
                        why = f.read(4096).decode().strip() or why
                break
        raise MeshDamaged(key, why)

    def contains(self, key: str) -> bool:
        """Whether ``key`` has a file (not verified: :meth:`get` verifies); refreshes its use."""
        path = self.path(key)
        if path is None:
            return False
        return self._touch(path)

    def _touch(self, path: Path, force: bool = False) -> bool:
        """Refresh the file's last use (its mtime, at most every few seconds); False if gone."""
        try:
            st = os.stat(path)
            now = time.time()
            if force or now - st.st_mtime > _TOUCH_S:
                os.utime(path, (now, now))
        except FileNotFoundError:
            return False
        except OSError:
            pass  # a read-only store still serves
        return True

    def delete(self, key: str) -> bool:
        """Forget mesh ``key`` (and any quarantined copy); whether a file was there."""
        path = self.path(key)
        if path is None:
            return False
        found = False
        try:
            path.unlink()
            found = True
        except FileNotFoundError:
            pass
        except OSError as exc:
            raise StoreUnavailable(f"the mesh store cannot be written ({exc.strerror})") from exc
        try:
            with os.scandir(self.quarantine_dir) as entries:
                doomed = [entry.path for entry in entries if entry.name.startswith(key + ".")]
            for name in doomed:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(name)
                found = True
        except OSError as exc:
            raise StoreUnavailable(f"the mesh store cannot be written ({exc.strerror})") from exc
        if found:
            with contextlib.suppress(OSError):
                self._fsync_dir()
        return found

    # -- listing ------------------------------------------------------------------------------

    def _files(self) -> list[tuple[str, int, float]]:
        """(id, size, mtime) of every mesh file."""
        out = []
        with os.scandir(self.root) as it:
            found = list(it)
        for entry in found:
            name = entry.name
            if not name.endswith(".mesh") or not _ID.fullmatch(name[:-5]):
                continue
            try:
                st = entry.stat()
            except FileNotFoundError:
                continue
            if not stat.S_ISREG(st.st_mode):  # a FIFO or a directory is no mesh: left alone
                continue
            out.append((name[:-5], st.st_size, st.st_mtime))
        return out

    def usage(self) -> tuple[int, int]:
        """(meshes, bytes) stored."""
        files = self._files()
        return len(files), sum(size for _, size, _ in files)

    def entries(self) -> list[Entry]:
        """Every stored mesh, least recently used last; a file whose header fails its checksum
        is quarantined and left out (its body is checked when the mesh is read).

        Raises
        ------
        StoreUnavailable
        """
        try:
            return self._entries()
        except OSError as exc:
            raise StoreUnavailable(f"the mesh store cannot be read ({exc.strerror})") from exc

    def _entries(self) -> list[Entry]:
        out = []
        for key, size, mtime in self._files():
            path = self.path(key)
            assert path is not None
            try:
                with open_regular(path) as f:
                    seen = os.fstat(f.fileno())
                    head = f.read(_PREFIX.size)
                    n = _PREFIX.unpack(head)[2] if len(head) == _PREFIX.size else 0
                    data = head + f.read(min(n, 1 << 20) + _DIGEST)
            except (FileNotFoundError, NotRegular):  # gone, or replaced by a FIFO since listed
                continue
            try:
                header, _ = _header(data)
                out.append(Entry(key, int(header["vertices"]), int(header["faces"]), size, mtime))
            except (ValueError, KeyError, TypeError, struct.error) as exc:
                self._quarantine(key, path, seen, str(exc))
        out.sort(key=lambda e: -e.last_used)
        return out


class MeshMissing(Exception):
    """No mesh with this id: ``damaged`` if its stored file was quarantined (upload it again)."""

    def __init__(self, key: str, damaged: MeshDamaged | None = None) -> None:
        super().__init__(str(damaged) if damaged else f"no mesh with id {key!r}")
        self.key = key
        self.damaged = damaged


class Meshes:
    """The meshes a service process can use: the in-memory LRU ``cache`` in front of the
    durable ``store`` (None: memory only, as without ``GRASP_STORE_DIR``).

    Each method takes a ``deadline_s``: the store's part of the call (disk I/O) runs in a
    thread of its own and is waited for at most that long; past it, or when
    :data:`STORE_CALLS` earlier calls are still stuck on the disk, StoreUnavailable. A hung
    disk or network file system then costs a request its deadline, not the thread that
    serves it (the stuck call finishes, or not, on its own). None: called directly.
    """

    def __init__(self, cache: MeshCache, store: MeshStore | None) -> None:
        self.cache = cache
        self.store = store
        #: ids held in memory that were never meant for the store (inline meshes of a request)
        self._memory_only: set[str] = set()
        self._lock = threading.Lock()
        self._slots = threading.BoundedSemaphore(STORE_CALLS)

    def call(self, deadline_s: float | None, fn: Callable[..., _T], *args: Any) -> _T:
        """``fn(*args)`` (a store method), within ``deadline_s`` (see the class)."""
        if deadline_s is None:
            return fn(*args)
        start = time.monotonic()
        if not self._slots.acquire(timeout=deadline_s):
            raise StoreUnavailable(
                f"the mesh store did not answer within {deadline_s:g} s ({STORE_CALLS} calls "
                "to it are still waiting: a hung disk or network file system?)"
            )
        result: Future[_T] = Future()

        def run() -> None:
            try:
                result.set_result(fn(*args))
            except BaseException as exc:
                result.set_exception(exc)
            finally:
                self._slots.release()

        threading.Thread(target=run, name="mesh-store", daemon=True).start()
        try:
            return result.result(timeout=max(0.0, deadline_s - (time.monotonic() - start)))
        except FutureTimeout:
            raise StoreUnavailable(
                f"the mesh store did not answer within {deadline_s:g} s (a hung disk or "
                "network file system?)"
            ) from None

    def get(self, key: str, deadline_s: float | None = None) -> StoredMesh:
        """The mesh ``key`` from memory, else from the store (then kept in memory too).

        Raises
        ------
        MeshMissing, StoreUnavailable
        """
        mesh = self.cache.get(key)
        if mesh is not None:
            pinned = key in self.cache.pinned
            with self._lock:
                memory_only = key in self._memory_only
            if self.store is None or pinned or memory_only:
                return mesh
            if self.call(deadline_s, self.store.contains, key):
                return mesh
            self.cache.delete(key)  # deleted, evicted or quarantined by another process
        if self.store is None:
            raise MeshMissing(key)
        try:
            mesh = self.call(deadline_s, self.store.get, key)
        except MeshDamaged as exc:
            raise MeshMissing(key, exc) from None
        if mesh is None:
            raise MeshMissing(key)
        self.cache.put(mesh)
        return self.cache.get(key) or mesh

    def add(self, mesh: StoredMesh, durable: bool, deadline_s: float | None = None) -> StoredMesh:
        """Keep ``mesh``: in memory, and with ``durable`` (an upload) in the store first, so
        that it survives a restart. Returns the mesh as kept.

        Raises
        ------
        MeshTooLarge
            It does not fit the cache (or the store's bound).
        StoreFull, StoreUnavailable
            The store could not write it (it is not kept in memory either).
        """
        if mesh.nbytes > self.cache.max_bytes:
            raise MeshTooLarge(
                f"the cleaned mesh takes {mesh.nbytes} bytes, more than the cache's "
                f"{self.cache.max_bytes} (GRASP_CACHE_BYTES)"
            )
        if durable and self.store is not None:
            self.call(deadline_s, self.store.put, mesh)
            self.cache.delete(mesh.id)  # a memory-only copy becomes the stored one
        memory_only = (
            not durable
            and self.store is not None
            and not self.call(deadline_s, self.store.contains, mesh.id)
        )
        if not self.cache.put(mesh):
            raise MeshTooLarge(
                f"the cleaned mesh takes {mesh.nbytes} bytes, more than the cache's "
                f"{self.cache.max_bytes} (GRASP_CACHE_BYTES)"
            )
        with self._lock:
            if memory_only:
                self._memory_only.add(mesh.id)
                if len(self._memory_only) > 2 * len(self.cache) + 64:  # forget evicted ids
                    self._memory_only &= {m.id for m in self.cache.items()}
            else:
                self._memory_only.discard(mesh.id)
        return self.cache.get(mesh.id) or mesh

    def delete(self, key: str, deadline_s: float | None = None) -> bool:
        """Forget ``key`` in memory and in the store; whether either had it."""
        in_memory = self.cache.delete(key)
        with self._lock:
            self._memory_only.discard(key)
        on_disk = self.store is not None and self.call(deadline_s, self.store.delete, key)
        return in_memory or on_disk

    def entries(self, deadline_s: float | None = None) -> list[dict[str, Any]]:
        """Every mesh the process can serve: the built-in ones, then the stored ones (most
        recently used first; without a store, the meshes in memory)."""
        out: list[dict[str, Any]] = []
        for mesh in self.cache.pinned.values():
            s = mesh.summary()
            out.append(
                {
                    "id": mesh.id,
                    "vertices": s["vertices"],
                    "faces": s["faces"],
                    "bytes": None,
                    "last_used": None,
                    "built_in": True,
                }
            )
        if self.store is not None:
            for e in self.call(deadline_s, self.store.entries):
                out.append(
                    {
                        "id": e.id,
                        "vertices": e.vertices,
                        "faces": e.faces,
                        "bytes": e.bytes,
                        "last_used": e.last_used,
                        "built_in": False,
                    }
                )
            return out
        for mesh in reversed(self.cache.items()):
            s = mesh.summary()
            out.append(
                {
                    "id": mesh.id,
                    "vertices": s["vertices"],
                    "faces": s["faces"],
                    "bytes": mesh.nbytes,
                    "last_used": None,
                    "built_in": False,
                }
            )
        return out


def default_store_dir() -> Path:
    """Where ``grasp-planner serve`` keeps meshes when ``GRASP_STORE_DIR`` is not set:
    ``$XDG_DATA_HOME/grasp-planner/meshes`` (``~/.local/share/grasp-planner/meshes``)."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "grasp-planner" / "meshes"


def open_store(store_dir: str | None, max_bytes: int) -> MeshStore | None:
    """The store of the settings (None without a directory: ``GRASP_STORE_DIR`` unset or
    empty)."""
    if not store_dir:
        return None
    return MeshStore(store_dir, max_bytes)
