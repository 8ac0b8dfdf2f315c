"""The hand store: uploaded hand models (a URDF or MJCF file, or a zip of its folder with its
meshes) on disk, by content id, beside the mesh store (``GRASP_STORE_DIR/hands``), or in a
temporary directory of the process when there is no store.

An upload is staged in a fresh directory under the store's own (``.tmp-<pid>-<random>``):
a zip's members are checked before anything is written (no ``..`` component, no absolute
name, no symbolic link or other special file, not encrypted, at most :data:`MAX_FILES`
members, at most :data:`MAX_BYTES` uncompressed in all, no member that expands more than
:data:`MAX_RATIO` times) and the bytes are counted again while they are written, so a
member whose header lies about its size is stopped at the limit. Every file is created with
``O_EXCL | O_NOFOLLOW`` under the staging directory and checked to lie inside it. The hand's
id is a hash of the model's name in the folder and of every file's name and bytes. Once the
planning worker has read the model (:func:`service.jobs.load_hand_model`), the description
is written beside the files (``hand.json``, fsynced) and the staging directory renamed to
``<id>``: a crash leaves either the whole hand or a staging directory, which the next start
removes.

Layout: ``<root>/<id>/hand.json`` (the description and the model's path in ``files/``) and
``<root>/<id>/files/...`` (the model and its meshes). No web framework here; every method
blocks (disk I/O): the service calls them in a thread.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import re
import secrets
import shutil
import stat
import tempfile
import threading
import time
import zipfile
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path, PurePosixPath
from typing import Any

logger = logging.getLogger(__name__)

#: the built-in demo hand (``planner.demo_hand()``), always available, never stored
DEMO_HAND_ID = "demo-hand"
#: the most members a zip may hold
MAX_FILES = 1000
#: the most bytes a zip's members may expand to, in all
MAX_BYTES = 256 * 1024 * 1024
#: the most a member may expand (uncompressed / compressed), for members over 1 MiB
MAX_RATIO = 200
_RATIO_FROM = 1024 * 1024
#: the model file's extensions (URDF, MJCF)
MODEL_SUFFIXES = (".urdf", ".xml", ".mjcf")
_ID = re.compile(r"^[0-9a-f]{32}$")
_TMP = ".tmp-"
_STALE_TMP_S = 600.0
_CHUNK = 1 << 16


class HandUploadError(Exception):
    """An upload refused before the model is read: ``kind`` is the problem type
    (``unsafe-archive``, ``archive-limit``, ``invalid-input``), ``field`` the input."""

    def __init__(self, kind: str, field: str, detail: str) -> None:
        super().__init__(detail)
        self.kind = kind
        self.field = field
        self.detail = detail


class HandMissing(Exception):
    """No hand with this id."""


@dataclass(frozen=True)
class Staged:
    """An upload written to its staging directory: its id and the model's path in it."""

    id: str
    folder: Path
    model: str

    @property
    def model_path(self) -> Path:
        return self.folder / "files" / self.model


@dataclass(frozen=True)
class StoredHand:
    """A hand the service can use: its id, its model file (None: the built-in demo hand) and
    its description (what ``GET /v1/hands/{id}`` answers)."""

    id: str
    model: Path | None
    description: dict[str, Any]

    def ref(self) -> dict[str, Any]:
        """What a worker job needs to find it (:func:`service.jobs.hand_of`)."""
        return {"id": self.id, "model": None if self.model is None else str(self.model)}


def _member_name(info: zipfile.ZipInfo) -> PurePosixPath | None:
    """The member's checked relative path (None for a directory entry); HandUploadError for
    a name that leaves the folder, an absolute one, a link or a special file."""
    raw = info.filename
    name = raw.replace("\\", "/")
    if "\x00" in name:
        raise HandUploadError("unsafe-archive", "body", f"member {raw!r}: a NUL in its name")
    if name.startswith("/") or re.match(r"^[A-Za-z]:", name):
        raise HandUploadError(
            "unsafe-archive", "body", f"member {raw!r}: an absolute path; names must be relative"
        )
    parts = [p for p in name.split("/") if p not in ("", ".")]
    if ".." in parts:
        raise HandUploadError(
            "unsafe-archive", "body", f"member {raw!r}: '..' would leave the model's folder"
        )
    mode = info.external_attr >> 16
    kind = stat.S_IFMT(mode)
    if stat.S_ISLNK(mode):
        raise HandUploadError(
            "unsafe-archive", "body", f"member {raw!r}: a symbolic link; send the file itself"
        )
    if kind and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        raise HandUploadError("unsafe-archive", "body", f"member {raw!r}: not a regular file")
    if info.flag_bits & 0x1:
        raise HandUploadError("unsafe-archive", "body", f"member {raw!r}: encrypted")
    if info.is_dir() or stat.S_ISDIR(mode):
        return None
    if not parts:
        raise HandUploadError("unsafe-archive", "body", f"member {raw!r}: no file name")
    return PurePosixPath(*parts)


def _checked_members(zf: zipfile.ZipFile) -> list[tuple[zipfile.ZipInfo, PurePosixPath]]:
    """The archive's files with their checked names, from the declared sizes (before
    anything is written)."""
    infos = zf.infolist()
    if len(infos) > MAX_FILES:
        raise HandUploadError(
            "archive-limit", "body", f"the zip has {len(infos)} members; the limit is {MAX_FILES}"
        )
    out: list[tuple[zipfile.ZipInfo, PurePosixPath]] = []
    seen: set[str] = set()
    total = 0
    for info in infos:
        name = _member_name(info)
        if name is None:
            continue
        key = str(name).lower()
        if key in seen:
            raise HandUploadError("unsafe-archive", "body", f"member {str(name)!r}: twice")
        seen.add(key)
        total += info.file_size
        if total > MAX_BYTES:
            raise HandUploadError(
                "archive-limit",
                "body",
                f"the zip's members expand to more than {MAX_BYTES} bytes (declared sizes)",
            )
        if info.file_size > _RATIO_FROM and info.file_size > MAX_RATIO * max(info.compress_size, 1):
            raise HandUploadError(
                "archive-limit",
                "body",
                f"member {str(name)!r} expands {info.file_size} bytes from "
                f"{info.compress_size}: more than {MAX_RATIO} times (a zip bomb?)",
            )
        out.append((info, name))
    if not out:
        raise HandUploadError("invalid-input", "body", "the zip holds no files")
    return out


def _write_new(root: Path, name: PurePosixPath) -> int:
    """A new file ``root/name`` (its folders made), opened for writing; never through a link
    and never outside ``root``."""
    path = root.joinpath(*name.parts)
    parent = path.parent
    parent.mkdir(parents=True, exist_ok=True)
    real_root = os.path.realpath(root)
    if os.path.commonpath([os.path.realpath(parent), real_root]) != real_root:
        raise HandUploadError("unsafe-archive", "body", f"member {str(name)!r} leaves the folder")
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
    return os.open(path, flags, 0o644)


def _extract(zf: zipfile.ZipFile, root: Path) -> list[tuple[str, str]]:
    """Write the checked members under ``root``, counting the bytes as they come; (name,
    sha256) of each file."""
    members = _checked_members(zf)
    total = 0
    digests = []
    for info, name in members:
        fd = _write_new(root, name)
        h = hashlib.sha256()
        written = 0
        try:
            with zf.open(info) as src:
                while chunk := src.read(_CHUNK):
                    written += len(chunk)
                    total += len(chunk)
                    if written > info.file_size:
                        raise HandUploadError(
                            "archive-limit",
                            "body",
                            f"member {str(name)!r} expands past its declared "
                            f"{info.file_size} bytes",
                        )
                    if total > MAX_BYTES:
                        raise HandUploadError(
                            "archive-limit",
                            "body",
                            f"the zip's members expand to more than {MAX_BYTES} bytes",
                        )
                    h.update(chunk)
                    os.write(fd, chunk)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, NotImplementedError) as exc:
            raise HandUploadError(
                "invalid-input", "body", f"member {str(name)!r} cannot be read: {exc}"
            ) from None
        finally:
            os.close(fd)
        digests.append((str(name), h.hexdigest()))
    return digests


def _model_in(names: list[str], model: str | None) -> str:
    """The model file among the archive's ``names``: ``model`` (``?model=``) if given, else the
    one URDF or MJCF file at the top (of the archive, or of its one top folder)."""
    if model is not None:
        wanted = str(PurePosixPath(*[p for p in model.replace("\\", "/").split("/") if p]))
        if wanted not in names:
            raise HandUploadError(
                "invalid-input", "model", f"the zip has no file {model!r}; it has {names[:10]}"
            )
        return wanted
    models = [n for n in names if n.lower().endswith(MODEL_SUFFIXES)]
    top = [n for n in models if "/" not in n]
    if not top:
        folders = {n.split("/", 1)[0] for n in names}
        if len(folders) == 1:
            top = [n for n in models if n.count("/") == 1]
    if len(top) != 1:
        found = "none" if not top else sorted(top)
        raise HandUploadError(
            "invalid-input",
            "model",
            f"expected one URDF or MJCF file (.urdf, .xml) at the top of the zip; found "
            f"{found}: name it with ?model=path/in/zip.urdf",
        )
    return top[0]


def _hand_id(model: str, digests: list[tuple[str, str]]) -> str:
    h = hashlib.sha256(b"grasp-planner hand 1\n" + model.encode() + b"\n")
    for name, digest in sorted(digests):
        h.update(name.encode() + b"\0" + digest.encode() + b"\n")
    return h.hexdigest()[:32]


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _folder_bytes(folder: Path) -> int:
    """The bytes of the regular files under ``folder`` (links not followed)."""
    total = 0
    for dirpath, _, files in os.walk(folder):
        for name in files:
            with contextlib.suppress(OSError):
                st = os.lstat(os.path.join(dirpath, name))
                if stat.S_ISREG(st.st_mode):
                    total += st.st_size
    return total


class Hands:
    """The hands of a service process: the directory ``root`` (``GRASP_STORE_DIR/hands``),
    or, with ``root=None``, a temporary directory made at the first upload and removed by
    :meth:`close`. Every process that opens the same directory serves every stored hand."""

    def __init__(self, root: str | os.PathLike[str] | None, max_bytes: int | None = None) -> None:
        self.durable = root is not None
        self._root = None if root is None else Path(root).expanduser().resolve()
        #: at most this many bytes of stored hand files in all (None: no bound); the hands
        #: stored longest ago go first (:meth:`evict`)
        self.max_bytes = None if max_bytes is None else int(max_bytes)
        self._lock = threading.Lock()
        #: the built-in demo hand's description, once a worker gave it
        self.demo: dict[str, Any] | None = None

    @property
    def root(self) -> Path:
        """The directory (made when first needed)."""
        with self._lock:
            if self._root is None:
                self._root = Path(tempfile.mkdtemp(prefix="grasp-hands-")).resolve()
            root = self._root
        root.mkdir(parents=True, exist_ok=True)
        return root

    def open(self) -> None:
        """Make the directory and remove what crashed uploads left (a durable store only)."""
        if not self.durable:
            return
        root = self.root
        now = time.time()
        with os.scandir(root) as it:
            leftovers = [e for e in it if e.name.startswith(_TMP)]
        for entry in leftovers:
            parts = entry.name.split("-")
            pid = int(parts[2]) if len(parts) > 2 and parts[2].isdigit() else -1
            with contextlib.suppress(OSError):
                if now - entry.stat().st_mtime > _STALE_TMP_S or pid < 0 or not _pid_alive(pid):
                    shutil.rmtree(entry.path, ignore_errors=True)

    def close(self) -> None:
        """Remove the temporary directory (nothing, for a durable store)."""
        if not self.durable and self._root is not None:
            shutil.rmtree(self._root, ignore_errors=True)
            self._root = None

    # -- uploads ------------------------------------------------------------------------------

    def stage(self, data: bytes, kind: str, model: str | None = None) -> Staged:
        """Write an upload to a fresh staging directory: ``kind`` ``"zip"`` (its members, the
        model named by ``model`` or found at the top) or ``"model"`` (the file itself, kept as
        ``model.xml`` when it looks like MJCF, else ``model.urdf``).

        Raises
        ------
        HandUploadError
            Also ``archive-limit`` when the files alone are larger than :attr:`max_bytes`.
        """
        folder = self.root / f"{_TMP}{os.getpid()}-{secrets.token_hex(8)}"
        files = folder / "files"
        files.mkdir(parents=True)
        try:
            if kind == "zip":
                try:
                    with zipfile.ZipFile(BytesIO(data)) as zf:
                        digests = _extract(zf, files)
                except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError) as exc:
                    raise HandUploadError(
                        "invalid-input", "body", f"not a readable zip archive: {exc}"
                    ) from None
                chosen = _model_in([n for n, _ in digests], model)
            else:
                if model is not None:
                    raise HandUploadError(
                        "invalid-input", "model", "?model= names a file inside a zip upload"
                    )
                mjcf = b"<mujoco" in data[:65536]  # (the planner tells them apart for real)
                chosen = "model.xml" if mjcf else "model.urdf"
                fd = _write_new(files, PurePosixPath(chosen))
                try:
                    os.write(fd, data)
                finally:
                    os.close(fd)
                digests = [(chosen, hashlib.sha256(data).hexdigest())]
            size = _folder_bytes(files)
            if self.max_bytes is not None and size > self.max_bytes:
                raise HandUploadError(
                    "archive-limit",
                    "body",
                    f"the hand's files take {size} bytes, more than the whole store's "
                    f"{self.max_bytes} (GRASP_STORE_BYTES)",
                )
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise
        return Staged(_hand_id(chosen, digests), folder, chosen)

    def discard(self, staged: Staged) -> None:
        shutil.rmtree(staged.folder, ignore_errors=True)

    def commit(self, staged: Staged, description: dict[str, Any]) -> StoredHand:
        """Keep a staged upload whose model the worker read: its description written and
        fsynced, the directory renamed to the id (a hand stored before is kept as it was);
        then the hands stored longest ago are removed while the store is over its bound."""
        final = self.root / staged.id
        if (final / "hand.json").is_file():
            self.discard(staged)
            os.utime(final)  # stored again: the newest
            return self.get(staged.id)

        record = {"id": staged.id, "model": staged.model, "description": description}
        path = staged.folder / "hand.json"
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        try:
            os.write(fd, json.dumps(record).encode())
            os.fsync(fd)
        finally:
            os.close(fd)
        try:
            os.rename(staged.folder, final)
        except OSError:  # another process stored it meanwhile
            self.discard(staged)
            return self.get(staged.id)
        with contextlib.suppress(OSError):
            dir_fd = os.open(self.root, os.O_RDONLY)
            try:
                os.fsync(dir_fd)
            finally:
                os.close(dir_fd)
        self.evict(keep=staged.id)
        return self.get(staged.id)

    def evict(self, keep: str | None = None) -> list[str]:
        """Remove the hands stored longest ago (never ``keep``) until the stored files fit
        :attr:`max_bytes`; the ids removed."""
        if self.max_bytes is None:
            return []
        with os.scandir(self.root) as it:
            found = [(e.name, e.stat().st_mtime) for e in it if _ID.fullmatch(e.name)]
        sizes = {name: _folder_bytes(self.root / name) for name, _ in found}
        total = sum(sizes.values())
        gone = []
        for name, _ in sorted(found, key=lambda item: item[1]):
            if total <= self.max_bytes:
                break
            if name != keep and self.delete(name):
                gone.append(name)
                total -= sizes[name]
        return gone

    # -- reading ------------------------------------------------------------------------------

    def get(self, key: str) -> StoredHand:
        """The stored hand ``key`` (not the demo hand: the service answers that itself).

        Raises
        ------
        HandMissing
        """
        if not _ID.fullmatch(key):
            raise HandMissing(key)
        folder = self.root / key
        try:
            with open(folder / "hand.json", "rb") as f:
                record = json.loads(f.read(1 << 24))
            model = folder / "files" / str(record["model"])
            description = dict(record["description"])
        except (OSError, ValueError, KeyError, TypeError):
            raise HandMissing(key) from None
        return StoredHand(key, model, description)

    def entries(self) -> list[StoredHand]:
        """Every stored hand, most recently stored first."""
        out = []
        with os.scandir(self.root) as it:
            names = [(e.name, e.stat().st_mtime) for e in it if _ID.fullmatch(e.name)]
        for name, _ in sorted(names, key=lambda n: -n[1]):
            with contextlib.suppress(HandMissing):
                out.append(self.get(name))
        return out

    def delete(self, key: str) -> bool:
        """Forget hand ``key`` (its whole folder); whether it was there."""
        if not _ID.fullmatch(key):
            return False
        folder = self.root / key
        doomed = self.root / f"{_TMP}{os.getpid()}-{secrets.token_hex(8)}-deleted"
        try:
            os.rename(folder, doomed)  # gone for every reader at once
        except FileNotFoundError:
            return False
        shutil.rmtree(doomed, ignore_errors=True)
        return True
