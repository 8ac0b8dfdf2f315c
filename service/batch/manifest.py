"""The manifest of a batch run (:mod:`service.batch`): JSON Lines, one job a line.

::

    {"defaults": {"friction": 0.5, "finger": {"radius": 0.004}}}        optional, first line only
    {"job": "plan", "mesh": {"path": "objects/*.stl", "units": "mm"}, "contacts": [...]}
    {"job": "plan", "mesh": {"id": "demo"}, "contacts": [...], "friction": 0.3}

A ``plan`` line is a ``POST /v1/plan`` body (:class:`service.models.PlanRequest`), a ``grasps``
line a ``POST /v1/grasps`` body (whole-grasp synthesis, where this version has it), plus
``"job"``. ``mesh`` may also be ``{"path": FILE or GLOB, "units": "m", "format": ...}``: a glob
makes one job per file; relative paths are relative to the manifest's directory; the format
comes from the extension unless given. Defaults are merged into every line whose job type
takes them (a key of its request model: ``top_k`` into ``plan`` lines, not into ``grasps``
lines), dictionaries key by key (``{"finger": {"radius": 0.004}}`` and a line's ``{"finger":
{"length": 0.02}}`` give both); a default that no job of the manifest takes is one warning for
the run (:attr:`Manifest.warnings`), not a failure of every job.

Every line becomes one or more :class:`Job`: validated as the REST API validates its body, with
a content hash of the job type, the mesh's content (a file's bytes, an inline mesh's arrays, a
stored mesh's content id) and the validated options with their defaults filled in, so the same
job spelled another way has the same hash, and a changed file a new one. A line that cannot
become a runnable job (not JSON, a schema error, no file matches) is a :class:`Job` whose
``problem`` is the problem+json document the REST API would answer (or the nearest one).

Hostile manifests are bounded: a line is read with a bound (:func:`manifest_lines`; a longer
one is a 413 job, never held whole), a failed line's text is kept as an excerpt
(:data:`EXCERPT_CHARS`), and a glob never follows a symlinked directory, counts a file once and
matches at most :data:`MAX_GLOB_MATCHES` files (:func:`expand_glob`).
"""

from __future__ import annotations

import base64
import binascii
import fnmatch
import glob
import hashlib
import json
import os
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from pydantic import BaseModel, ValidationError

from planner import SYNTHESIS_DEFAULTS
from service import jobs, models
from service.problems import PROBLEM_TYPES, ProblemError, field_of
from service.store.durable import MeshDamaged, MeshStore
from service.store.hands import DEMO_HAND_ID, HandMissing, Hands

#: bump when the meaning of a job's options changes (it is part of every job hash)
HASH_VERSION = 1
#: options added since, by job type, with their defaults: left out of a job's hash while at
#: the default, so a job that does not use them keeps its hash (and a run its result files)
LATER_OPTIONS: dict[str, dict[str, Any]] = {
    "plan": {"load": None, "max_force": None},
    "grasps": {"rank_by": "epsilon", "load": None, "max_force": None, "hand": None},
}
FORMATS = {".stl": "stl", ".obj": "obj", ".ply": "ply", ".off": "off", ".glb": "glb"}
_PATH_KEYS = {"path", "units", "format"}
#: a failed line's text kept in its job (``options``, the table's column), in characters
EXCERPT_CHARS = 1000
#: the most files one glob of a manifest may match: beyond it, the line is an error naming it
MAX_GLOB_MATCHES = 100_000
#: the longest ``mesh.path`` (characters): Linux's PATH_MAX
_PATH_MAX = 4096


@dataclass(frozen=True)
class LongLine:
    """A manifest line longer than the bound: skipped without being held, its ``length`` in
    bytes (without the newline) and the SHA-256 of its bytes (a changed line, a new hash)."""

    length: int
    sha256: str


def manifest_lines(
    f: BinaryIO, max_bytes: int, chunk: int = 1 << 20
) -> Iterator[str | LongLine | UnicodeDecodeError]:
    """The lines of JSON Lines file ``f`` (binary), without their newline: text, or a
    :class:`LongLine` for one over ``max_bytes`` bytes, read past in ``chunk``-byte pieces
    (never more than ``max_bytes + 1`` bytes of one line in memory), or the
    ``UnicodeDecodeError`` of a line that is not UTF-8."""
    while True:
        line = f.readline(max_bytes + 1)
        if not line:
            return
        if line.endswith(b"\n") or len(line) <= max_bytes:
            try:
                yield line.rstrip(b"\r\n").decode("utf-8")
            except UnicodeDecodeError as exc:
                yield exc
            continue
        h = hashlib.sha256(line)
        length = len(line)
        while not line.endswith(b"\n"):
            line = f.readline(chunk)
            piece = line[:-1] if line.endswith(b"\n") else line
            h.update(piece)
            length += len(piece)
            if not line:
                break
        yield LongLine(length, h.hexdigest())


def problem_doc(
    kind: str,
    detail: str,
    field: str | None = None,
    errors: list[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """A problem+json document of a type of :data:`service.problems.PROBLEM_TYPES`, as the
    service answers it (:meth:`service.problems.ProblemError.document`)."""
    p = PROBLEM_TYPES[kind]
    return ProblemError(p.status, p.title, detail, field, kind, errors).document()


def validation_doc(exc: ValidationError, prefix: str = "") -> dict[str, Any]:
    """The 422 ``validation`` document of a schema violation, field names as the REST API gives
    them (``contacts[1].position``)."""
    errors = []
    for e in exc.errors():
        name = field_of(tuple(e.get("loc", ())))
        if prefix:
            name = prefix if name == "body" else f"{prefix}.{name}"
        errors.append({"field": name, "message": str(e.get("msg", "")), "type": str(e["type"])})
    first = errors[0]
    return problem_doc(
        "validation", f"{first['field']}: {first['message']}", first["field"], errors
    )


@dataclass(frozen=True)
class JobType:
    """A kind of job: its request model (the REST body), response model (the REST document),
    and the job of :data:`service.jobs.JOBS` that runs it in a worker."""

    name: str
    request: type[BaseModel]
    response: type[BaseModel]
    worker_job: str


def job_types() -> dict[str, JobType | str]:
    """The job types of this installation; a type that is not available maps to why."""
    types: dict[str, JobType | str] = {
        "plan": JobType("plan", models.PlanRequest, models.PlanResponse, "plan"),
    }
    # Whole-grasp synthesis (POST /v1/grasps) plugs in here once its request and response
    # models and its worker job exist (names tried in order).
    request = _first_attr(models, ("GraspsRequest", "SynthesisRequest", "SynthesizeRequest"))
    response = _first_attr(models, ("GraspsAnswerDoc", "GraspsResponse", "SynthesisResponse"))
    worker = next((n for n in ("grasps", "synthesize", "synthesis") if n in jobs.JOBS), None)
    if request is not None and response is not None and worker is not None:
        types["grasps"] = JobType("grasps", request, response, worker)
    else:
        types["grasps"] = (
            "job type 'grasps' (whole-grasp synthesis, POST /v1/grasps) is not available in "
            "this version of grasp-planner; this version runs 'plan' jobs"
        )
    return types


def _first_attr(module: Any, names: Iterable[str]) -> Any:
    for name in names:
        value = getattr(module, name, None)
        if isinstance(value, type) and issubclass(value, BaseModel):
            return value
    return None


@dataclass
class Job:
    """One job of a manifest.

    ``mesh`` says where the worker gets the mesh (see :mod:`service.batch.worker`); ``request`` is
    the validated request without its mesh (``model_dump``); ``problem`` is set when the job
    fails before it runs (then ``mesh`` and ``request`` may be None).
    """

    index: int
    line: int
    kind: str
    label: str
    hash: str
    mesh_key: str
    mesh: dict[str, Any] | None = None
    request: dict[str, Any] | None = None
    problem: dict[str, Any] | None = None
    options: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    #: a grasps job with a hand: where the worker finds it (``id``, ``model``:
    #: :func:`service.jobs.hand_of`'s ref)
    hand: dict[str, Any] | None = None


def _digest(*parts: Any) -> str:
    text = json.dumps(parts, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


class Manifest:
    """Reads manifest lines into jobs.

    Parameters
    ----------
    base_dir : Path
        What relative mesh paths are relative to (the manifest's directory).
    max_faces : int
        The REST API's face limit (``GRASP_MAX_MESH_FACES``) for inline meshes.
    store_dir : str or None
        The service's mesh store (``GRASP_STORE_DIR``), where ``{"id": ...}`` meshes other than
        ``demo`` are looked up.
    """

    def __init__(self, base_dir: Path, max_faces: int, store_dir: str | None) -> None:
        self.base_dir = base_dir
        self.max_faces = max_faces
        self.store_dir = store_dir
        self.types = job_types()
        self.jobs: list[Job] = []
        self._defaults: dict[str, Any] = {}
        self._defaults_line = 0
        self._taken: set[str] = set()  # default keys some job took
        self._hashes: dict[str, str] = {}  # file path -> sha256 (a file globbed twice)

    # -- reading ------------------------------------------------------------------------------

    def read_lines(
        self, lines: Iterable[str | LongLine | UnicodeDecodeError], max_bytes: int = 0
    ) -> list[Job]:
        """Jobs from JSON Lines text (blank lines are skipped), as :func:`manifest_lines`
        gives it: a :class:`LongLine` (over ``max_bytes``) or a line that is not UTF-8 is a
        failed job."""
        first = True
        for number, text in enumerate(lines, start=1):
            if isinstance(text, LongLine | UnicodeDecodeError):
                self._unreadable(number, text, max_bytes)
                first = False
                continue
            if not text.strip():
                continue
            try:
                value = json.loads(text)
            except ValueError as exc:
                self._fail(
                    number,
                    {"raw": text},
                    problem_doc(
                        "malformed-body", f"manifest line {number}: not valid JSON ({exc})", "body"
                    ),
                )
                first = False
                continue
            self.add(value, number, first)
            first = False
        return self.jobs

    def add(self, value: Any, number: int, first: bool = False) -> None:
        """One manifest entry (a parsed line) at line ``number``."""
        if isinstance(value, dict) and set(value) == {"defaults"}:
            if not first:
                self._fail(
                    number,
                    value,
                    problem_doc(
                        "invalid-input",
                        "defaults: only the first line of a manifest may give defaults",
                        "defaults",
                    ),
                )
            elif not isinstance(value["defaults"], dict):
                self._fail(
                    number,
                    value,
                    problem_doc(
                        "invalid-input",
                        f"defaults: expected an object; got {type(value['defaults']).__name__}",
                        "defaults",
                    ),
                )
            else:
                self._defaults = value["defaults"]
                self._defaults_line = number
            return
        if not isinstance(value, dict):
            self._fail(
                number,
                {"raw": value},
                problem_doc(
                    "malformed-body",
                    f"manifest line {number}: expected a JSON object; got {type(value).__name__}",
                    "body",
                ),
            )
            return
        kind = value.get("job", self._defaults.get("job", "plan"))
        jt = self.types.get(kind) if isinstance(kind, str) else None
        if not isinstance(jt, JobType):
            why = (
                jt if isinstance(jt, str) else f"expected one of {sorted(self.types)}; got {kind!r}"
            )
            entry = {k: v for k, v in value.items() if k != "job"}
            self._fail(number, entry, problem_doc("invalid-input", f"job: {why}", "job"), kind)
            return
        entry = _merge(self._defaults_for(jt), value)
        entry.pop("job", None)
        mesh = entry.get("mesh")
        if isinstance(mesh, dict) and "path" in mesh:
            self._add_paths(jt, entry, mesh, number)
        else:
            self._add_one(jt, entry, number)

    def _defaults_for(self, jt: JobType) -> dict[str, Any]:
        """The defaults that ``jt`` takes (the keys of its request model), noted as taken."""
        fields = set(jt.request.model_fields)
        mine = {k: v for k, v in self._defaults.items() if k in fields}
        self._taken.update(mine)
        return mine

    @property
    def warnings(self) -> list[str]:
        """What the run should say once: the defaults that no job of the manifest took."""
        unused = sorted(set(self._defaults) - self._taken - {"job"})
        if not unused:
            return []
        takes = "; ".join(
            f"{name} takes {', '.join(sorted(t.request.model_fields))}"
            for name, t in sorted(self.types.items())
            if isinstance(t, JobType)
        )
        return [
            f"defaults (line {self._defaults_line}): {', '.join(unused)} taken by no job of "
            f"this manifest, ignored ({takes})"
        ]

    # -- one job ------------------------------------------------------------------------------

    def _add_one(self, jt: JobType, entry: dict[str, Any], number: int) -> None:
        try:
            req = jt.request.model_validate(entry)
        except ValidationError as exc:
            self._fail(number, entry, validation_doc(exc), jt.name)
            return
        ref = req.mesh  # type: ignore[attr-defined]
        request = req.model_dump(exclude={"mesh"})
        hand, hand_problem = self._hand_of(jt, request)
        if hasattr(ref, "id"):
            key = f"id:{ref.id}"
            label = f"id:{ref.id}"
            mesh, problem = self._by_id(ref.id)
        elif hasattr(ref, "vertices"):
            arrays = {"vertices": ref.vertices, "faces": ref.faces, "units": ref.units}
            key = "arrays:" + _digest(arrays)
            label = "inline"
            mesh, problem = {"source": "arrays", **arrays}, None
            if len(ref.faces) > self.max_faces:
                problem = problem_doc(
                    "mesh-limit",
                    f"{len(ref.faces)} faces; the limit is {self.max_faces} (GRASP_MAX_MESH_FACES)",
                    "mesh.faces",
                )
        else:
            label = "inline"
            try:
                data = base64.b64decode(ref.data, validate=True)
            except (binascii.Error, ValueError) as exc:
                key = "data:" + _digest(ref.data, ref.format, ref.units)
                mesh = None
                problem = problem_doc(
                    "invalid-input", f"mesh.data: expected base64; {exc}", "mesh.data"
                )
            else:
                sha = hashlib.sha256(data).hexdigest()
                key = f"data:{sha}:{ref.format}:{ref.units}"
                mesh = {"source": "data", "data": data, "format": ref.format, "units": ref.units}
                problem = None
        self._append(jt.name, number, label, key, mesh, request, problem or hand_problem, hand)

    def _hand_of(
        self, jt: JobType, request: dict[str, Any]
    ) -> tuple[dict[str, Any] | None, dict[str, Any] | None]:
        """A grasps job's hand (its ref, or the problem of an unknown one); without a hand,
        ``fingers`` left out is filled in (4), so the job's hash is that of before hands."""
        if jt.name != "grasps":
            return None, None
        hand = request.get("hand")
        if hand is None:
            if request.get("fingers") is None:
                request["fingers"] = SYNTHESIS_DEFAULTS["fingers"]
            return None, None
        return self._hand_by_id(str(hand["id"]))

    def _hand_by_id(self, key: str) -> tuple[dict[str, Any] | None, dict[str, Any] | None]:
        """Where a hand given by id comes from (:func:`service.jobs.hand_of`'s ref): the
        built-in demo hand, or the service's store (``GRASP_STORE_DIR/hands``)."""
        if key == DEMO_HAND_ID:
            return {"id": DEMO_HAND_ID, "model": None}, None
        missing = problem_doc(
            "unknown-hand", f"no hand with id {key!r} (upload it first)", "hand.id"
        )
        if not self.store_dir:
            return None, missing
        root = MeshStore(self.store_dir, 1, writable=False).root / "hands"
        if not root.is_dir():
            return None, missing
        try:
            return Hands(root).get(key).ref(), None
        except HandMissing:
            return None, missing

    def _by_id(self, key: str) -> tuple[dict[str, Any] | None, dict[str, Any] | None]:
        """Where a mesh given by id comes from: the built-in demo, or the service's store."""
        if key == "demo":
            return {"source": "demo"}, None
        missing = problem_doc(
            "unknown-mesh", f"no mesh with id {key!r} (upload it first)", "mesh.id"
        )
        if not self.store_dir:
            return None, missing
        store = MeshStore(self.store_dir, 1, writable=False)
        path = store.path(key)
        if path is None or not path.is_file():
            try:
                store.raise_if_quarantined(key)
            except MeshDamaged as exc:
                return None, problem_doc("mesh-damaged", str(exc), "mesh.id")
            except OSError:
                pass
            return None, missing
        return {"source": "store", "path": str(path), "id": key}, None

    def _add_paths(
        self, jt: JobType, entry: dict[str, Any], mesh: dict[str, Any], number: int
    ) -> None:
        extra = sorted(set(mesh) - _PATH_KEYS)
        units = mesh.get("units", "m")
        fmt = mesh.get("format")
        pattern = mesh.get("path")
        bad: tuple[str, str] | None = None
        if extra:
            bad = (f"mesh.{extra[0]}", "unknown field; a path mesh takes path, units, format")
        elif not isinstance(pattern, str) or not pattern:
            bad = ("mesh.path", f"expected a file name or a glob; got {pattern!r}")
        elif len(pattern) > _PATH_MAX:
            bad = (
                "mesh.path",
                f"expected a file name or a glob of at most {_PATH_MAX} characters; got "
                f"{len(pattern)} characters",
            )
        elif units not in ("m", "cm", "mm"):
            bad = ("mesh.units", f"expected one of ['cm', 'm', 'mm']; got {units!r}")
        elif fmt is not None and fmt not in FORMATS.values():
            bad = ("mesh.format", f"expected one of {sorted(FORMATS.values())}; got {fmt!r}")
        if bad is not None:
            self._fail(number, entry, problem_doc("invalid-input", f"{bad[0]}: {bad[1]}", bad[0]))
            return
        # the rest of the line, validated as the REST API would (with a stand-in mesh)
        try:
            req = jt.request.model_validate({**entry, "mesh": {"id": "demo"}})
        except ValidationError as exc:
            self._fail(number, entry, validation_doc(exc), jt.name)
            return
        request = req.model_dump(exclude={"mesh"})
        hand, hand_problem = self._hand_of(jt, request)
        if hand_problem is not None:
            self._fail(number, entry, hand_problem, jt.name)
            return
        assert isinstance(pattern, str)
        paths = self._matches(pattern)
        if isinstance(paths, str):
            self._fail(number, entry, problem_doc("invalid-input", paths, "mesh.path"), jt.name)
            return
        for path in paths:
            label = _relative(path, self.base_dir)
            file_fmt = fmt or FORMATS.get(path.suffix.lower())
            if file_fmt is None:
                problem = problem_doc(
                    "invalid-input",
                    f"mesh.path: cannot tell the format of {label!r} from its extension; give "
                    f"mesh.format, one of {sorted(FORMATS.values())}",
                    "mesh.format",
                )
                self._append(jt.name, number, label, "path:" + label, None, request, problem)
                continue
            resolved = str(path.resolve())
            try:
                sha = self._hashes.get(resolved) or file_sha256(path)
            except OSError as exc:
                problem = problem_doc(
                    "invalid-input", f"mesh.path: cannot read {label!r} ({exc})", "mesh.path"
                )
                self._append(jt.name, number, label, "path:" + label, None, request, problem)
                continue
            self._hashes[resolved] = sha
            spec = {
                "source": "file",
                "path": resolved,
                "format": file_fmt,
                "units": units,
                "sha256": sha,
            }
            key = f"file:{sha}:{file_fmt}:{units}"
            self._append(jt.name, number, label, key, spec, request, None, hand)

    def _unreadable(self, number: int, line: LongLine | UnicodeDecodeError, max_bytes: int) -> None:
        """A line too long to read, or not UTF-8: a failed job that says so."""
        if isinstance(line, LongLine):
            said = f"line {number}: {line.length} bytes, sha256 {line.sha256}"
            problem = problem_doc(
                "payload-too-large",
                f"manifest line {number}: {line.length} bytes; the limit of a line is "
                f"{max_bytes} bytes (GRASP_MAX_BODY_BYTES, as for a REST body)",
                "body",
            )
        else:
            said = f"line {number}: not UTF-8 at byte {line.start}"
            problem = problem_doc(
                "malformed-body",
                f"manifest line {number}: not UTF-8 ({line.reason} at byte {line.start})",
                "body",
            )
        self._fail(number, {"raw": said}, problem)

    def _matches(self, pattern: str) -> list[Path] | str:
        """The files ``mesh.path`` (a file name or a glob) names, or why there are none."""
        full = Path(os.path.expanduser(pattern))
        if not full.is_absolute():
            full = self.base_dir / full
        where = f"(relative to {self.base_dir})"
        if not glob.has_magic(str(full)):
            return [full] if _is_file(full) else f"mesh.path: {pattern!r} is not a file {where}"
        try:
            paths = expand_glob(full, MAX_GLOB_MATCHES)
        except GlobTooBroad as exc:
            return (
                f"mesh.path: {pattern!r} matches more than {exc.bound} files (the bound of one "
                "glob, MAX_GLOB_MATCHES in service/batch/manifest.py); narrow it or split it "
                "over several lines"
            )
        return paths or f"mesh.path: {pattern!r} matches no file {where}"

    # -- bookkeeping --------------------------------------------------------------------------

    def _append(
        self,
        kind: str,
        number: int,
        label: str,
        key: str,
        mesh: dict[str, Any] | None,
        request: dict[str, Any],
        problem: dict[str, Any] | None,
        hand: dict[str, Any] | None = None,
    ) -> None:
        options = json.dumps(request, sort_keys=True, separators=(",", ":"), allow_nan=False)
        later = LATER_OPTIONS.get(kind, {})
        hashed = {k: v for k, v in request.items() if k not in later or v != later[k]}
        digest = _digest(HASH_VERSION, kind, key, hashed)[:32]
        self.jobs.append(
            Job(
                index=len(self.jobs),
                line=number,
                kind=kind,
                label=label,
                hash=digest,
                mesh_key=key,
                mesh=mesh if problem is None else None,
                request=request,
                problem=problem,
                options=options,
                hand=hand if problem is None else None,
            )
        )

    def _fail(self, number: int, entry: Any, problem: dict[str, Any], kind: Any = "plan") -> None:
        """A line that cannot run: hashed on what it says (a fix changes the hash)."""
        try:
            said = json.dumps(entry, sort_keys=True, default=str)
        except ValueError:
            said = repr(entry)
        digest = _digest(HASH_VERSION, "unrunnable", said)[:32]
        said = _excerpt(said)  # what the table keeps of a failed line
        self.jobs.append(
            Job(
                index=len(self.jobs),
                line=number,
                kind=str(kind),
                label=_label_of(entry, self.base_dir),
                hash=digest,
                mesh_key="none:" + digest,
                problem=problem,
                options=said,
            )
        )


class GlobTooBroad(Exception):
    """A glob matched more than ``bound`` files."""

    def __init__(self, bound: int) -> None:
        super().__init__(f"more than {bound} files match")
        self.bound = bound


def expand_glob(pattern: Path, bound: int) -> list[Path]:
    """The files ``pattern`` matches (``*``, ``?``, ``[...]`` within a name, ``**`` for any
    depth; names starting with a dot only where the pattern's part does), sorted, one path per
    file: matches that resolve to the same file count once (the first name kept).

    Unlike :func:`glob.glob`, a wildcard never descends into a symlinked directory (a
    ``loop -> .`` link would otherwise make ``**`` walk ``loop/loop/...`` 40 deep, or forever
    with two), so the walk is finite; a literal directory of the pattern may be a symlink.

    Raises
    ------
    GlobTooBroad
        More than ``bound`` distinct files match (the walk stops there).
    """
    parts = pattern.parts
    first_magic = next(i for i, part in enumerate(parts) if glob.has_magic(part))
    root = Path(*parts[:first_magic]) if first_magic else Path(".")
    found: dict[str, Path] = {}

    def add(path: Path) -> None:
        try:
            if not _is_file(path):
                return
            key = str(path.resolve())
        except OSError:
            return
        if key not in found:
            if len(found) >= bound:
                raise GlobTooBroad(bound)
            found[key] = path

    def real_dirs(directory: Path) -> list[os.DirEntry[str]]:
        try:
            with os.scandir(directory) as it:
                return sorted(
                    (e for e in it if e.is_dir(follow_symlinks=False)), key=lambda e: e.name
                )
        except OSError:
            return []

    def walk(directory: Path, rest: tuple[str, ...]) -> None:
        head, tail = rest[0], rest[1:]
        if head == "**":
            if tail:
                walk(directory, tail)
            else:  # a trailing ** matches the files below, at every depth
                for name in _names(directory, "*"):
                    add(directory / name)
            for sub in real_dirs(directory):
                if not sub.name.startswith("."):
                    walk(directory / sub.name, rest)
        elif glob.has_magic(head):
            if not tail:
                for name in _names(directory, head):
                    add(directory / name)
                return
            for sub in real_dirs(directory):
                if fnmatch.fnmatchcase(sub.name, head) and _visible(sub.name, head):
                    walk(directory / sub.name, tail)
        elif not tail:
            add(directory / head)
        elif _is_dir(directory / head):  # named in the pattern: followed even if a link
            walk(directory / head, tail)

    walk(root, parts[first_magic:])
    return sorted(found.values())


def _is_file(path: Path) -> bool:
    """Whether ``path`` is a regular file (False when it cannot be looked at: a name too
    long, a component that is not a directory, no permission)."""
    try:
        return path.is_file()
    except OSError:
        return False


def _is_dir(path: Path) -> bool:
    try:
        return path.is_dir()
    except OSError:
        return False


def _visible(name: str, part: str) -> bool:
    """Hidden names match only a pattern part that starts with a dot (as :mod:`glob`)."""
    return not name.startswith(".") or part.startswith(".")


def _names(directory: Path, part: str) -> list[str]:
    """The names in ``directory`` matching the one-name pattern ``part``."""
    try:
        with os.scandir(directory) as it:
            names = [e.name for e in it]
    except OSError:
        return []
    return sorted(n for n in names if fnmatch.fnmatchcase(n, part) and _visible(n, part))


def _excerpt(text: str) -> str:
    """``text``, or its first :data:`EXCERPT_CHARS` characters and its length."""
    if len(text) <= EXCERPT_CHARS:
        return text
    return f"{text[:EXCERPT_CHARS]}... ({len(text)} characters in all)"


def _relative(path: Path, base: Path) -> str:
    """``path`` as the manifest names it: relative to its directory when under it."""
    rel = os.path.relpath(path, base)
    return str(path) if rel.startswith("..") else rel


def _label_of(entry: Any, base: Path) -> str:
    mesh = entry.get("mesh") if isinstance(entry, dict) else None
    if isinstance(mesh, dict):
        if isinstance(mesh.get("path"), str):
            return _excerpt(mesh["path"])
        if isinstance(mesh.get("id"), str):
            return f"id:{mesh['id']}"
        return "inline"
    return ""
