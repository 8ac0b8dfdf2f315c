"""A Python client of the REST API: :class:`Client` (blocking) and :class:`AsyncClient` (asyncio).

Both talk to a running ``grasp-planner serve`` over httpx (the ``client`` extra) and return the
library's own result types rebuilt from the JSON answers (:meth:`planner.PlanResult.from_dict`,
:meth:`planner.GraspEvaluation.from_dict`, :meth:`planner.SynthesisResult.from_dict`, with a
hand :meth:`planner.HandSynthesisResult.from_dict`, :meth:`planner.ContactForces.from_dict`),
with
the library's parameter names and defaults::

    with Client("http://127.0.0.1:8000", token=None) as api:
        mesh = api.upload("mug.stl", units="mm")
        result = api.plan(mesh, [[0.031, 0.002, 0.040], ...], friction=0.5, top_k=5)

One core, two transports: every method is first a :class:`Call` (the HTTP request and how to
read its answer) built by the functions below (``*_call``); :class:`Retry` decides after each
answer whether to try again and after how long; the two clients only send, sleep and repeat.

What a rebuilt result holds is what its JSON document carries (``from_json`` is True on it):
``result.to_dict()`` is the server's document, which is ``planner.plan(...).to_dict()`` of the
same request (timings aside, measured per run); a rebuilt :class:`planner.PlanResult` has no
per-candidate arrays (empty) and lists ``feasible`` only with ``include_feasible=True``.

Errors (a small tree, all :class:`ClientError`):

* :class:`ServiceError`: the service answered an error (RFC 9457 problem+json), with its
  ``status``, ``type``, ``kind`` (the type's last segment), ``title``, ``detail``, ``field``,
  ``errors`` and ``retry_after``; one subclass per family of problem types
  (:data:`PROBLEM_CLASSES`): :class:`BadRequest` (400), :class:`Unauthorized` (401),
  :class:`Forbidden` (403), :class:`NotFound` (404), :class:`Conflict` (409),
  :class:`TooLarge` (413), :class:`ValidationProblem` (422, also a ``ValueError``),
  :class:`InternalError` (500), :class:`Unavailable` (503) and its :class:`Overloaded` (503
  busy, and the 429 of :class:`TooManyRequests`), :class:`DeadlineExceeded` (504),
  :class:`StorageFull` (507).
* :class:`TransportError`: no answer (connection refused or broken, timeout); httpx's error
  is its ``__cause__``.
* :class:`ResponseError`: an answer that is not what the API documents.

Bad arguments that the client itself must read (a mesh file without a format, contacts of the
wrong shape) raise :class:`planner.InputError` naming the argument, as the library does.
"""

from __future__ import annotations

import asyncio
import email.utils
import inspect
import math
import os
import time
import urllib.parse
from collections.abc import Awaitable, Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from datetime import UTC
from pathlib import Path
from typing import Any, Generic, Literal, TypedDict, TypeVar, Unpack, overload

import httpx
import numpy as np

from planner import SYNTHESIS_DEFAULTS as SYNTHESIS_PARAMS_DEFAULTS
from planner import (
    Box,
    Contact,
    ContactForces,
    FingerModel,
    GraspEvaluation,
    HandSynthesisResult,
    InputError,
    Load,
    MeshInfo,
    Plane,
    PlanParams,
    PlanResult,
    SynthesisResult,
    contact_forces,
    evaluate_grasp,
    synthesize,
)

__all__ = [
    "PROBLEM_CLASSES",
    "STATUS_CLASSES",
    "TYPE_BASE",
    "AsyncClient",
    "BadRequest",
    "Call",
    "Client",
    "ClientError",
    "Conflict",
    "DeadlineExceeded",
    "EvaluateOptions",
    "Forbidden",
    "ForcesAnswer",
    "ForcesOptions",
    "InternalError",
    "Mesh",
    "MeshEntry",
    "MeshListing",
    "NotFound",
    "Overloaded",
    "PlanOptions",
    "RemoteHandPose",
    "ResponseError",
    "Retry",
    "ServiceError",
    "StorageFull",
    "StoredHand",
    "StoredMesh",
    "SynthesisOptions",
    "TooLarge",
    "TooManyRequests",
    "TransportError",
    "Unauthorized",
    "Unavailable",
    "ValidationProblem",
]

T = TypeVar("T")

#: the base of the service's problem ``type`` URIs (service/problems.py; a test keeps them equal)
TYPE_BASE = "https://grasp-planner.dev/problems/"


# ---------------------------------------------------------------------------------- errors


class ClientError(Exception):
    """Base of every error this client raises (besides :class:`planner.InputError` for its own
    arguments)."""


class TransportError(ClientError):
    """No answer: the connection was refused or broke, or the request timed out."""


class ResponseError(ClientError):
    """An answer the API does not document (not JSON, or without a documented field)."""


class ServiceError(ClientError):
    """The service answered an error: the problem document's fields (RFC 9457).

    Attributes
    ----------
    status : int
        HTTP status.
    type : str
        The problem type URI (``https://grasp-planner.dev/problems/validation``).
    kind : str
        Its last segment (``validation``): a key of :data:`PROBLEM_CLASSES`.
    title, detail : str
    field : str or None
        The offending field (``friction``, ``contacts[1]``, ``mesh.id``).
    errors : list of dict or None
        Every schema error (``validation``: ``field``, ``message``, ``type``).
    retry_after : float or None
        Seconds, from the ``Retry-After`` header.
    document : dict
        The whole problem document.
    """

    def __init__(
        self,
        status: int,
        type: str,
        title: str,
        detail: str,
        field: str | None = None,
        errors: list[dict[str, Any]] | None = None,
        retry_after: float | None = None,
        document: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__(f"{status} {type.rsplit('/', 1)[-1]}: {detail}")
        self.status = status
        self.type = type
        self.kind = type.rsplit("/", 1)[-1]
        self.title = title
        self.detail = detail
        self.field = field
        self.errors = errors
        self.retry_after = retry_after
        self.document = dict(document or {})


class BadRequest(ServiceError):
    """400: the body could not be read."""


class Unauthorized(ServiceError):
    """401: no token, or one the service does not know."""


class Forbidden(ServiceError):
    """403: a read-only token on a write, or a refused cross-origin request."""


class NotFound(ServiceError):
    """404: an unknown (or damaged) mesh id, or no such path."""


class Conflict(ServiceError):
    """409: the built-in demo mesh cannot be deleted."""


class TooLarge(ServiceError):
    """413: the body or the mesh is over the service's limits."""


class ValidationProblem(ServiceError, ValueError):
    """422: a request field is invalid (``field`` names it)."""


class InternalError(ServiceError):
    """500: a bug or a solver failure in the service."""


class Unavailable(ServiceError):
    """503: the service cannot answer now (the mesh store, or see :class:`Overloaded`)."""


class Overloaded(Unavailable):
    """503: every worker is busy and the queue full, a worker died, or the pool stops; retried
    by :class:`Retry` (honouring ``Retry-After``)."""


class TooManyRequests(Overloaded):
    """429: this client already has as many requests running as the service allows it."""


class DeadlineExceeded(ServiceError):
    """504: the request ran past the service's deadline."""


class StorageFull(ServiceError):
    """507: the mesh store's disk is full; the mesh was not stored."""


#: the exception of each problem ``kind`` of the service's catalogue (service/problems.py)
PROBLEM_CLASSES: dict[str, type[ServiceError]] = {
    "malformed-body": BadRequest,
    "unauthorized": Unauthorized,
    "read-only-token": Forbidden,
    "cors-refused": Forbidden,
    "unknown-mesh": NotFound,
    "unknown-hand": NotFound,
    "mesh-damaged": NotFound,
    "not-found": NotFound,
    "method-not-allowed": ServiceError,
    "request-timeout": ServiceError,
    "built-in": Conflict,
    "payload-too-large": TooLarge,
    "mesh-limit": TooLarge,
    "archive-limit": TooLarge,
    "unsupported-media-type": ServiceError,
    "host-not-allowed": ServiceError,
    "validation": ValidationProblem,
    "invalid-input": ValidationProblem,
    "unsafe-archive": ValidationProblem,
    "client-limit": TooManyRequests,
    "internal": InternalError,
    "overloaded": Overloaded,
    "worker-died": Overloaded,
    "store-unavailable": Unavailable,
    "not-ready": Overloaded,
    "deadline": DeadlineExceeded,
    "store-full": StorageFull,
    "http-error": ServiceError,
}

#: the exception of an error answer of an unknown type, by status
STATUS_CLASSES: dict[int, type[ServiceError]] = {
    400: BadRequest,
    401: Unauthorized,
    403: Forbidden,
    404: NotFound,
    409: Conflict,
    413: TooLarge,
    422: ValidationProblem,
    429: TooManyRequests,
    500: InternalError,
    503: Unavailable,
    504: DeadlineExceeded,
    507: StorageFull,
}


def retry_after_seconds(value: str | None, now: Callable[[], float] = time.time) -> float | None:
    """Seconds of a ``Retry-After`` header (delta-seconds or an HTTP date, RFC 9110), at least
    0; None when absent or unreadable."""
    if value is None or not value.strip():
        return None
    text = value.strip()
    try:
        seconds = float(text)
    except ValueError:
        try:
            when = email.utils.parsedate_to_datetime(text)
        except (TypeError, ValueError, IndexError):
            return None
        if when.tzinfo is None:
            when = when.replace(tzinfo=UTC)
        seconds = when.timestamp() - now()
    return max(0.0, seconds) if math.isfinite(seconds) else None


def problem_of(response: httpx.Response) -> ServiceError:
    """The exception of an error answer: its problem document's type decides the class
    (:data:`PROBLEM_CLASSES`; an unknown type by its status)."""
    try:
        doc = response.json()
    except ValueError:
        doc = None
    if not isinstance(doc, dict):
        doc = {}
    status = response.status_code
    kind_uri = str(doc.get("type") or "about:blank")
    known = kind_uri.startswith(TYPE_BASE)
    cls = (
        PROBLEM_CLASSES.get(kind_uri[len(TYPE_BASE) :]) if known else None
    ) or STATUS_CLASSES.get(status, ServiceError)
    errors = doc.get("errors")
    return cls(
        status,
        kind_uri,
        str(doc.get("title") or response.reason_phrase),
        str(doc.get("detail") or response.text[:1000]),
        field=doc.get("field") if isinstance(doc.get("field"), str) else None,
        errors=errors if isinstance(errors, list) else None,
        retry_after=retry_after_seconds(response.headers.get("retry-after")),
        document=doc,
    )


# ------------------------------------------------------------------------------ the retries


@dataclass(frozen=True)
class Retry:
    """When to send a request again: on an answer whose status is in ``statuses`` (429 and 503:
    busy, a worker died, the store briefly unavailable), at most ``attempts`` tries in all,
    waiting the answer's ``Retry-After`` or else ``backoff_s`` doubled at each retry, never
    more than ``max_wait_s`` (seconds). ``Retry(attempts=1)`` never retries. A request that got
    no answer (:class:`TransportError`) is not retried: it may have been received."""

    attempts: int = 4
    backoff_s: float = 0.5
    max_wait_s: float = 30.0
    statuses: tuple[int, ...] = (429, 503)

    def __post_init__(self) -> None:
        if isinstance(self.attempts, bool) or not isinstance(self.attempts, int):
            raise InputError("attempts", f"expected an int >= 1; got {self.attempts!r}")
        if self.attempts < 1:
            raise InputError("attempts", f"expected an int >= 1; got {self.attempts}")
        for name in ("backoff_s", "max_wait_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise InputError(name, f"expected a finite number >= 0 (seconds); got {value!r}")

    def wait(self, response: httpx.Response, attempt: int) -> float | None:
        """Seconds to wait before trying again after ``response`` to try number ``attempt``
        (1 is the first), or None: the answer is final."""
        if response.status_code not in self.statuses or attempt >= self.attempts:
            return None
        after = retry_after_seconds(response.headers.get("retry-after"))
        wait = after if after is not None else self.backoff_s * 2.0 ** (attempt - 1)
        return min(wait, self.max_wait_s)


# ----------------------------------------------------------------------------- mesh records


@dataclass(frozen=True)
class StoredMesh:
    """An uploaded mesh as the service describes it (``POST /v1/meshes``): its ``id`` (a hash of
    the cleaned mesh) to plan on, its size, and what cleaning found. Metres."""

    id: str
    vertices: int
    faces: int
    watertight: bool
    volume: float | None
    center_of_mass: tuple[float, ...]
    extents: tuple[float, ...]
    warnings: tuple[str, ...]

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> StoredMesh:
        volume = doc["volume"]
        return cls(
            id=str(doc["id"]),
            vertices=int(doc["vertices"]),
            faces=int(doc["faces"]),
            watertight=bool(doc["watertight"]),
            volume=None if volume is None else float(volume),
            center_of_mass=tuple(float(x) for x in doc["center_of_mass"]),
            extents=tuple(float(x) for x in doc["extents"]),
            warnings=tuple(str(w) for w in doc["warnings"]),
        )


@dataclass(frozen=True)
class MeshEntry:
    """One mesh of ``GET /v1/meshes``: ``bytes`` of its stored file and ``last_used`` (Unix
    time, s) are None for the built-in demo mesh."""

    id: str
    vertices: int
    faces: int
    bytes: int | None
    last_used: float | None
    built_in: bool

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> MeshEntry:
        size, used = doc["bytes"], doc["last_used"]
        return cls(
            id=str(doc["id"]),
            vertices=int(doc["vertices"]),
            faces=int(doc["faces"]),
            bytes=None if size is None else int(size),
            last_used=None if used is None else float(used),
            built_in=bool(doc["built_in"]),
        )


@dataclass(frozen=True)
class MeshListing:
    """``GET /v1/meshes``: the meshes (built-in first, then most recently used), the stored
    bytes, the store's bound, and whether the store is durable."""

    meshes: tuple[MeshEntry, ...]
    count: int
    stored_bytes: int
    max_bytes: int
    durable: bool

    @property
    def ids(self) -> list[str]:
        return [m.id for m in self.meshes]

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> MeshListing:
        return cls(
            meshes=tuple(MeshEntry.from_dict(m) for m in doc["meshes"]),
            count=int(doc["count"]),
            stored_bytes=int(doc["stored_bytes"]),
            max_bytes=int(doc["max_bytes"]),
            durable=bool(doc["durable"]),
        )


@dataclass(frozen=True)
class StoredHand:
    """A hand model as the service describes it (``POST /v1/hands``, ``GET /v1/hands/{id}``):
    its ``id`` (a hash of the uploaded files; ``demo-hand`` for the built-in one), its name,
    its finger names and the whole ``description`` (fingers with their joints, limits and
    fingertips, joints, links: the JSON document)."""

    id: str
    name: str
    built_in: bool
    finger_names: tuple[str, ...]
    description: Mapping[str, Any]

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> StoredHand:
        return cls(
            id=str(doc["id"]),
            name=str(doc["name"]),
            built_in=bool(doc["built_in"]),
            finger_names=tuple(str(f["name"]) for f in doc["fingers"]),
            description=dict(doc),
        )


@dataclass(frozen=True)
class RemoteHandPose:
    """A stored hand placed on the object, as :class:`planner.HandPose` places a loaded one:
    ``hand`` (its id, or a :class:`StoredHand`), ``wrist`` ``(position (3,) m, quaternion (4,)
    w x y z)`` of its root frame in the object frame, ``joints`` by name (radians) and the
    ``touching`` fingers (default: every finger but the planned one)."""

    hand: str | StoredHand
    wrist: tuple[Sequence[float], Sequence[float]]
    joints: Mapping[str, float] = field(default_factory=dict)
    touching: Sequence[str] | None = None

    def document(self, finger: str | None = None) -> dict[str, Any]:
        """The REST ``hand`` of this pose (``finger``: the finger a plan plans)."""
        hand_id = self.hand.id if isinstance(self.hand, StoredHand) else self.hand
        if not isinstance(hand_id, str):
            raise InputError("hand", f"expected a hand id or a StoredHand; got {self.hand!r}")
        try:
            position, quaternion = self.wrist
            wrist = {
                "position": [float(_number(v)) for v in position],
                "quaternion": [float(_number(v)) for v in quaternion],
            }
        except (TypeError, ValueError):
            raise InputError(
                "hand.wrist", f"expected (position, quaternion wxyz); got {self.wrist!r}"
            ) from None
        doc: dict[str, Any] = {
            "id": hand_id,
            "wrist": wrist,
            "joints": {str(k): float(_number(v)) for k, v in self.joints.items()},
        }
        if finger is not None:
            doc["finger"] = finger
        if self.touching is not None:
            doc["touching"] = [str(n) for n in self.touching]
        return doc


#: what names a mesh: its id, an uploaded or listed mesh, or a MeshInfo (sent inline)
Mesh = str | StoredMesh | MeshEntry | MeshInfo


# ------------------------------------------------------------------ the options, by library


class PlanOptions(TypedDict, total=False):
    """The keyword options of :meth:`Client.plan`: :func:`planner.plan`'s (the fields of
    :class:`planner.PlanParams`, with its defaults) less ``snap_tolerance``, which the REST
    request does not have."""

    friction: float
    cone_edges: int
    method: Literal["exact", "sufficient"]
    bases: int
    selection: Literal["lp_margin", "random"]
    candidates: Literal["vertices", "surface"]
    samples: int
    seed: int
    finger: FingerModel | None
    obstacles: Sequence[Plane | Box]
    top_k: int
    rank_by: Literal["epsilon", "margin", "payload"]
    friction_model: Literal["linearized", "coulomb"]
    torsional_friction: float
    load: Load | float | None
    max_force: float | Sequence[float] | None


class EvaluateOptions(TypedDict, total=False):
    """The keyword options of :meth:`Client.force_closure`: :func:`planner.evaluate_grasp`'s
    (with its defaults)."""

    friction: float
    cone_edges: int
    friction_model: Literal["linearized", "coulomb"]
    torsional_friction: float
    load: Load | float | None
    max_force: float | Sequence[float] | None


class SynthesisOptions(TypedDict, total=False):
    """The keyword options of :meth:`Client.grasps`: :func:`planner.synthesize`'s (with its
    defaults) less ``threads`` (the service's)."""

    fingers: int
    count: int
    friction: float
    cone_edges: int
    friction_model: Literal["linearized"]
    torsional_friction: float
    finger: FingerModel | None
    obstacles: Sequence[Plane | Box]
    candidates: Literal["vertices", "surface"]
    samples: int
    min_separation: float | None
    strategy: Literal["guided", "random"]
    attempts: int | None
    seed: int
    time_budget_s: float
    rank_by: Literal["epsilon", "payload"]
    load: Load | float | None
    max_force: float | Sequence[float] | None


class ForcesOptions(TypedDict, total=False):
    """The keyword options of :meth:`Client.forces`: :func:`planner.contact_forces`'s (with its
    defaults; ``center`` is the mesh's centre of mass), ``load`` also a mass in kg, and
    ``directions``, ``payload`` and ``grip`` of ``POST /v1/forces``."""

    load: Load | float | None
    wrench: Any
    friction: float
    friction_model: Literal["coulomb", "linearized"]
    cone_edges: int
    torsional_friction: float
    max_force: float | Sequence[float] | None
    objective: Literal["max_normal", "sum", "norm2"]
    directions: Any
    payload: bool
    grip: bool


def _defaults(function: Callable[..., Any], names: Any) -> dict[str, Any]:
    """The library's default of each of ``names`` (its keyword parameters)."""
    params = inspect.signature(function).parameters
    return {name: params[name].default for name in names}


#: the library's defaults, read from its signatures (the client repeats none)
EVALUATE_DEFAULTS = _defaults(evaluate_grasp, EvaluateOptions.__annotations__)
SYNTHESIS_DEFAULTS = {
    **_defaults(synthesize, SynthesisOptions.__annotations__),
    # synthesize's ``fingers`` is None (4, or with a hand its fingers): the request's default
    "fingers": SYNTHESIS_PARAMS_DEFAULTS["fingers"],
}
#: contact_forces' defaults of the options ``POST /v1/forces`` shares with it
FORCES_DEFAULTS = _defaults(
    contact_forces,
    ("friction", "friction_model", "cone_edges", "torsional_friction", "max_force", "objective"),
)
#: FingerModel fields the REST ``finger`` has (the touch tolerance keeps its default)
_FINGER_FIELDS = ("radius", "length", "clearance")
_TOUCH_TOLERANCE = next(f.default for f in fields(FingerModel) if f.name == "touch_tolerance")
#: mesh file formats the service reads, by file name extension
FORMATS = ("stl", "obj", "ply", "off", "glb")


# ------------------------------------------------------------------------- the calls (core)


@dataclass(frozen=True)
class Call(Generic[T]):
    """One request of the API and how to read its answer: ``read`` turns the JSON document of
    a 2xx answer (None when it has no body) into the method's result."""

    method: str
    path: str
    read: Callable[[Any], T]
    json: Any = None
    content: bytes | None = None
    params: Mapping[str, str] | None = None
    headers: Mapping[str, str] | None = None

    def request_options(self) -> dict[str, Any]:
        """The keyword arguments of ``httpx.Client.request`` for this call."""
        out: dict[str, Any] = {}
        for name in ("json", "content", "params", "headers"):
            value = getattr(self, name)
            if value is not None:
                out[name] = dict(value) if isinstance(value, Mapping) and name != "json" else value
        return out

    def outcome(self, response: httpx.Response) -> T:
        """The result of a final answer, or the error it stands for."""
        if not response.is_success:
            raise problem_of(response)
        try:
            doc = response.json() if response.content else None
            return self.read(doc)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ResponseError(
                f"{self.method} {self.path}: an answer the API does not document "
                f"({type(exc).__name__}: {exc}); status {response.status_code}, "
                f"body {response.text[:200]!r}"
            ) from exc


def _mesh_ref(mesh: Any) -> dict[str, Any]:
    """The REST ``mesh`` of a mesh id, an uploaded mesh (anything with an ``id``) or a
    :class:`planner.MeshInfo` (sent inline as its cleaned vertices and faces, metres)."""
    if isinstance(mesh, str):
        return {"id": mesh}
    if isinstance(mesh, MeshInfo):
        tri = mesh.mesh
        return {
            "vertices": np.asarray(tri.vertices, dtype=np.float64).tolist(),
            "faces": np.asarray(tri.faces, dtype=np.int64).tolist(),
            "units": "m",
        }
    mesh_id = getattr(mesh, "id", None)
    if isinstance(mesh_id, str):
        return {"id": mesh_id}
    raise InputError(
        "mesh",
        f"expected a mesh id (str), an uploaded mesh or a MeshInfo; got {type(mesh).__name__}",
    )


def _mesh_id(mesh: Any) -> str:
    ref = _mesh_ref(mesh)
    if "id" not in ref:
        raise InputError("mesh", "expected a mesh id (str) or an uploaded mesh; got a MeshInfo")
    return str(ref["id"])


def _contacts(contacts: Any) -> tuple[Contact, ...]:
    """Contacts as the library takes them: Contact objects, or (k, 3) / (k, 6) rows."""
    if isinstance(contacts, Sequence) and contacts and isinstance(contacts[0], Contact):
        for i, c in enumerate(contacts):
            if not isinstance(c, Contact):
                raise InputError(f"contacts[{i}]", f"expected a Contact; got {type(c).__name__}")
        return tuple(contacts)
    try:
        rows = np.asarray(contacts, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(
            "contacts", "expected a list of Contact or a (k, 3) / (k, 6) array of numbers"
        ) from None
    if rows.ndim != 2 or rows.shape[1] not in (3, 6):
        raise InputError(
            "contacts",
            "expected a list of Contact or a (k, 3) / (k, 6) array of positions [and normals]; "
            f"got shape {rows.shape}",
        )
    return tuple(Contact(r[:3], r[3:] if len(r) == 6 else None) for r in rows)


def _contact_doc(c: Contact) -> dict[str, Any]:
    position = [float(x) for x in np.ravel(c.position)]
    normal = None if c.normal is None else [float(x) for x in np.ravel(c.normal)]
    return {"position": position, "normal": normal}


def _finger_doc(finger: FingerModel | None) -> dict[str, float] | None:
    if finger is None:
        return None
    if not isinstance(finger, FingerModel):
        raise InputError("finger", f"expected a FingerModel or None; got {type(finger).__name__}")
    if finger.touch_tolerance != _TOUCH_TOLERANCE:
        raise InputError(
            "finger.touch_tolerance",
            f"the REST request has no touch tolerance (the service uses {_TOUCH_TOLERANCE:g}); "
            f"got {finger.touch_tolerance:g}",
        )
    return {name: float(getattr(finger, name)) for name in _FINGER_FIELDS}


def _obstacle_docs(obstacles: Sequence[Plane | Box]) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for i, o in enumerate(obstacles):
        if isinstance(o, Plane):
            out.append({"type": "plane", "point": o.point.tolist(), "normal": o.normal.tolist()})
        elif isinstance(o, Box):
            out.append({"type": "box", "center": o.center.tolist(), "extents": o.extents.tolist()})
        else:
            raise InputError(
                f"obstacles[{i}]", f"expected a Plane or a Box; got {type(o).__name__}"
            )
    return out


def _number(value: Any) -> Any:
    """numpy scalars as Python numbers (JSON); anything else as it is (the service checks)."""
    return value.item() if isinstance(value, np.generic) else value


def _load_doc(load: Any) -> dict[str, Any] | None:
    """The REST ``load`` of a :class:`planner.Load` or a mass in kg (None: none)."""
    if load is None:
        return None
    if not isinstance(load, Load):
        if isinstance(load, bool) or not isinstance(load, (int, float, np.integer, np.floating)):
            raise InputError(
                "load", f"expected a planner.Load or a mass in kg; got {type(load).__name__}"
            )
        load = Load(float(load))
    return {
        "mass_kg": _number(load.mass_kg),
        "gravity": _floats(load.gravity, "load.gravity"),
        "acceleration": _floats(load.acceleration, "load.acceleration"),
    }


def _max_force_doc(value: Any) -> Any:
    """The REST ``max_force``: None, a number or a list (newtons; the service checks them)."""
    if value is None or np.ndim(value) == 0:
        return _number(value)
    return [_number(v) for v in np.asarray(value).ravel()]


def _forces_docs(opts: dict[str, Any]) -> dict[str, Any]:
    """``load`` and ``max_force`` of ``opts`` as the REST request holds them."""
    return {
        "load": _load_doc(opts.get("load")),
        "max_force": _max_force_doc(opts.get("max_force")),
    }


def plan_document(mesh: Any, params: PlanParams, include_feasible: bool = False) -> dict[str, Any]:
    """The ``POST /v1/plan`` body of ``params`` on ``mesh`` (see :func:`_mesh_ref`)."""
    if params.snap_tolerance is not None:
        raise InputError("snap_tolerance", "the REST request has no snap tolerance")
    return {
        "mesh": _mesh_ref(mesh),
        "contacts": [_contact_doc(c) for c in params.contacts],
        "friction": _number(params.friction),
        "cone_edges": _number(params.cone_edges),
        "method": params.method,
        "bases": {"count": _number(params.bases), "selection": params.selection},
        "candidates": {
            "source": params.candidates,
            "count": _number(params.samples),
            "seed": _number(params.seed),
        },
        "finger": _finger_doc(params.finger),
        "obstacles": _obstacle_docs(params.obstacles),
        "top_k": _number(params.top_k),
        "rank_by": params.rank_by,
        "friction_model": params.friction_model,
        "torsional_friction": _number(params.torsional_friction),
        **_forces_docs({"load": params.load, "max_force": params.max_force}),
        "return_feasible": bool(include_feasible),
    }


def _checked_hand(hand: Any, contacts: Any) -> RemoteHandPose:
    if not isinstance(hand, RemoteHandPose):
        raise InputError("hand", f"expected a RemoteHandPose; got {type(hand).__name__}")
    if contacts is not None:
        raise InputError("contacts", "with a hand the fingertips are the contacts")
    return hand


def plan_call(
    mesh: Any,
    contacts: Any,
    include_feasible: bool,
    options: PlanOptions,
    hand: RemoteHandPose | None = None,
) -> Call[PlanResult]:
    """``POST /v1/plan``: :func:`planner.plan` of ``contacts`` and ``options`` on ``mesh``; with
    ``hand``, of its placed fingertips and the finger named by ``options["finger"]`` (a str,
    as :func:`planner.plan` takes it with a hand)."""
    opts: dict[str, Any] = dict(options)
    opts["obstacles"] = tuple(opts.get("obstacles", ()))
    if hand is None:
        params = PlanParams(contacts=_contacts(contacts), **opts)
        body = plan_document(mesh, params, include_feasible)
    else:
        pose = _checked_hand(hand, contacts)
        finger = opts.pop("finger", None)
        if not isinstance(finger, str):
            raise InputError("finger", f"expected the name of the finger to plan; got {finger!r}")
        params = PlanParams(contacts=(), **opts)
        body = plan_document(mesh, params, include_feasible)
        del body["contacts"]
        body["hand"] = pose.document(finger)

        def read(doc: Any) -> PlanResult:
            # the fixed contacts are the placed fingertips' (normals given by the surface)
            placed = tuple(Contact(c["position"], c["normal"]) for c in doc["fixed_contacts"])
            return PlanResult.from_dict(doc, replace(params, contacts=placed))

        return Call("POST", "/v1/plan", read, json=body)
    return Call("POST", "/v1/plan", lambda doc: PlanResult.from_dict(doc, params), json=body)


def force_closure_call(
    mesh: Any, contacts: Any, options: EvaluateOptions, hand: RemoteHandPose | None = None
) -> Call[GraspEvaluation]:
    """``POST /v1/force-closure``: :func:`planner.evaluate_grasp` of ``contacts`` (or of the
    ``hand``'s fingertips) on ``mesh``."""
    opts = {**EVALUATE_DEFAULTS, **options}
    body: dict[str, Any] = {"mesh": _mesh_ref(mesh)}
    if hand is None:
        body["contacts"] = [_contact_doc(c) for c in _contacts(contacts)]
    else:
        body["hand"] = _checked_hand(hand, contacts).document()
    body.update({name: _number(value) for name, value in opts.items()})
    body.update(_forces_docs(dict(opts)))
    return Call("POST", "/v1/force-closure", GraspEvaluation.from_dict, json=body)


@dataclass(frozen=True)
class ForcesAnswer:
    """The answer of :meth:`Client.forces`.

    Attributes
    ----------
    forces : planner.ContactForces
        Rebuilt from the document (:meth:`planner.ContactForces.from_dict`).
    points, normals : (n, 3) float
        The contacts as the service snapped them (metres; unit outward normals): where
        :func:`planner.contact_forces` was asked, about the mesh's centre of mass.
    payload, grip : dict or None
        The documents of :meth:`planner.Payload.to_dict` and :meth:`planner.GripForce.to_dict`
        when asked.
    document : dict
        The whole answer (``POST /v1/forces``'s JSON).
    """

    forces: ContactForces
    points: Any
    normals: Any
    payload: dict[str, Any] | None
    grip: dict[str, Any] | None
    document: dict[str, Any]

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> ForcesAnswer:
        contacts = doc["contacts"]
        return cls(
            forces=ContactForces.from_dict(doc),
            points=np.array([c["position"] for c in contacts], dtype=np.float64).reshape(-1, 3),
            normals=np.array([c["normal"] for c in contacts], dtype=np.float64).reshape(-1, 3),
            payload=doc.get("payload"),
            grip=doc.get("grip"),
            document=dict(doc),
        )

    def to_dict(self) -> dict[str, Any]:
        """The service's document (``POST /v1/forces``'s JSON)."""
        return dict(self.document)


def _floats(value: Any, field: str) -> list[float] | None:
    if value is None:
        return None
    try:
        return [float(x) for x in np.ravel(np.asarray(value, dtype=np.float64))]
    except (TypeError, ValueError):
        raise InputError(field, f"expected numbers; got {value!r}") from None


def forces_document(mesh: Any, contacts: Any, options: ForcesOptions) -> dict[str, Any]:
    """The ``POST /v1/forces`` body of ``contacts`` and ``options`` on ``mesh``."""
    opts: dict[str, Any] = {**FORCES_DEFAULTS, **options}
    body: dict[str, Any] = {
        "mesh": _mesh_ref(mesh),
        "contacts": [_contact_doc(c) for c in _contacts(contacts)],
    }
    load = opts.pop("load", None)
    if load is not None:
        body["load"] = _load_doc(load)
    wrench = _floats(opts.pop("wrench", None), "wrench")
    if wrench is not None:
        if len(wrench) != 6:
            raise InputError("wrench", f"expected 6 numbers (force, torque); got {len(wrench)}")
        body["wrench"] = {"force": wrench[:3], "torque": wrench[3:]}
    max_force = opts.pop("max_force", None)
    if max_force is not None and np.ndim(max_force) > 0:
        max_force = _floats(max_force, "max_force")
    body["max_force"] = _number(max_force)
    directions = opts.pop("directions", None)
    if directions is not None:
        body["directions"] = np.asarray(directions, dtype=np.float64).reshape(-1, 3).tolist()
    body.update({name: _number(value) for name, value in opts.items()})
    return body


def forces_call(mesh: Any, contacts: Any, options: ForcesOptions) -> Call[ForcesAnswer]:
    """``POST /v1/forces``: :func:`planner.contact_forces` of ``contacts`` (snapped to
    ``mesh``) about the mesh's centre of mass, and payload / grip force when asked."""
    body = forces_document(mesh, contacts, options)
    return Call("POST", "/v1/forces", ForcesAnswer.from_dict, json=body)


def upload_hand_call(
    source: bytes | str | os.PathLike[str], model: str | None = None
) -> Call[StoredHand]:
    """``POST /v1/hands``: a URDF or MJCF file, or a zip of the model's folder (bytes, or the
    file at a path; a zip by its ``.zip`` name or its first bytes), ``model`` the model file's
    path in a zip."""
    if isinstance(source, bytes | bytearray | memoryview):
        data, name = bytes(source), ""
    elif isinstance(source, str | os.PathLike):
        path = Path(source)
        data, name = path.read_bytes(), path.name.lower()
    else:
        raise InputError(
            "source", f"expected the file's bytes or a path; got {type(source).__name__}"
        )
    is_zip = name.endswith(".zip") or data[:4] in (b"PK\x03\x04", b"PK\x05\x06")
    return Call(
        "POST",
        "/v1/hands",
        StoredHand.from_dict,
        content=data,
        params=None if model is None else {"model": model},
        headers={"content-type": "application/zip" if is_zip else "application/xml"},
    )


def hand_call(hand: str | StoredHand) -> Call[StoredHand]:
    """``GET /v1/hands/{id}``."""
    hand_id = hand.id if isinstance(hand, StoredHand) else hand
    return Call(
        "GET", "/v1/hands/" + urllib.parse.quote(str(hand_id), safe=""), StoredHand.from_dict
    )


def _hand_id(hand: Any) -> str:
    """The id of a hand given as its id or a :class:`StoredHand`."""
    hand_id = hand.id if isinstance(hand, StoredHand) else hand
    if not isinstance(hand_id, str):
        raise InputError("hand", f"expected a hand id or a StoredHand; got {hand!r}")
    return hand_id


def _grasps_body(mesh: Any, opts: dict[str, Any]) -> dict[str, Any]:
    return {
        "mesh": _mesh_ref(mesh),
        **{
            name: _number(value)
            for name, value in opts.items()
            if name not in ("finger", "obstacles", "candidates", "samples", "load", "max_force")
        },
        **_forces_docs(opts),
        "finger": _finger_doc(opts["finger"]),
        "obstacles": _obstacle_docs(opts["obstacles"]),
        "candidates": {"source": opts["candidates"], "count": _number(opts["samples"])},
    }


def _synthesis_request_fields(opts: dict[str, Any]) -> dict[str, Any]:
    """What a synthesis result records of its request that the answer does not carry (both
    kinds, fingertips and hand): from the options sent."""
    sep, attempts = opts["min_separation"], opts["attempts"]
    return {
        "friction": float(opts["friction"]),
        "cone_edges": int(opts["cone_edges"]),
        "candidate_source": str(opts["candidates"]),
        "min_separation": math.nan if sep is None else float(sep),
        "attempts": 0 if attempts is None else int(attempts),
    }


def grasps_call(mesh: Any, options: SynthesisOptions) -> Call[SynthesisResult]:
    """``POST /v1/grasps``: :func:`planner.synthesize` with ``options`` on ``mesh``."""
    opts: dict[str, Any] = {**SYNTHESIS_DEFAULTS, **options}
    body = _grasps_body(mesh, opts)

    def read(doc: Any) -> SynthesisResult:
        return SynthesisResult.from_dict(
            doc, fingers=int(opts["fingers"]), **_synthesis_request_fields(opts)
        )

    return Call("POST", "/v1/grasps", read, json=body)


def hand_grasps_call(
    mesh: Any, hand: str | StoredHand, options: SynthesisOptions
) -> Call[HandSynthesisResult]:
    """``POST /v1/grasps`` with ``hand`` (its id or a :class:`StoredHand`):
    :func:`planner.synthesize` with ``hand=`` on ``mesh``. ``fingers`` is sent only when
    given (the service's default is the hand's number of fingers)."""
    opts: dict[str, Any] = {**SYNTHESIS_DEFAULTS, **options}
    body = {**_grasps_body(mesh, opts), "hand": {"id": _hand_id(hand)}}
    if "fingers" not in options:
        del body["fingers"]

    def read(doc: Any) -> HandSynthesisResult:
        return HandSynthesisResult.from_dict(doc, **_synthesis_request_fields(opts))

    return Call("POST", "/v1/grasps", read, json=body)


def upload_call(
    source: bytes | str | os.PathLike[str], units: str = "m", format: str | None = None
) -> Call[StoredMesh]:
    """``POST /v1/meshes``: a mesh file's bytes (or the file at a path) as the raw body; the
    format is ``format`` or the path's extension, the units ``units`` (m, cm, mm)."""
    if isinstance(source, bytes | bytearray | memoryview):
        data, suffix = bytes(source), None
    elif isinstance(source, str | os.PathLike):
        path = Path(source)
        data, suffix = path.read_bytes(), path.suffix.lstrip(".").lower() or None
    else:
        raise InputError(
            "source", f"expected the file's bytes or a path; got {type(source).__name__}"
        )
    fmt = format if format is not None else suffix
    if fmt is None:
        raise InputError("format", f"cannot tell the mesh format: give format= one of {FORMATS}")
    return Call(
        "POST",
        "/v1/meshes",
        StoredMesh.from_dict,
        content=data,
        params={"format": str(fmt), "units": str(units)},
        headers={"content-type": "application/octet-stream"},
    )


def meshes_call() -> Call[MeshListing]:
    """``GET /v1/meshes``."""
    return Call("GET", "/v1/meshes", MeshListing.from_dict)


def delete_call(mesh: Any) -> Call[None]:
    """``DELETE /v1/meshes/{id}`` (204, no body)."""
    path = "/v1/meshes/" + urllib.parse.quote(_mesh_id(mesh), safe="")
    return Call("DELETE", path, lambda doc: None)


def _headers(token: str | None) -> dict[str, str]:
    return {"authorization": f"Bearer {token}"} if token else {}


# ---------------------------------------------------------------------- the two transports


class Client:
    """The REST API of ``base_url`` (``http://127.0.0.1:8000``), blocking.

    Parameters
    ----------
    base_url : str
    token : str, optional
        Sent as ``Authorization: Bearer <token>`` (services with ``GRASP_API_TOKENS``).
    timeout : float
        Seconds per request (connect, read, write), httpx's timeout.
    retry : Retry
        When to retry (429, 503), with the waits.
    transport : httpx.BaseTransport, optional
        httpx's transport (tests give an ``httpx.MockTransport``).
    sleep : callable (seconds) -> None
        How to wait between attempts (``time.sleep``; tests count the waits).
    """

    def __init__(
        self,
        base_url: str,
        token: str | None = None,
        *,
        timeout: float = 60.0,
        retry: Retry | None = None,
        transport: httpx.BaseTransport | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.retry = retry if retry is not None else Retry()
        self._sleep = sleep
        self._http = httpx.Client(
            base_url=base_url, headers=_headers(token), timeout=timeout, transport=transport
        )

    def send(self, call: Call[T]) -> T:
        """Send ``call``, retrying as :attr:`retry` says; its result, or the error."""
        attempt = 1
        while True:
            try:
                response = self._http.request(call.method, call.path, **call.request_options())
            except httpx.TransportError as exc:
                raise TransportError(f"{call.method} {call.path}: {exc!r}") from exc
            wait = self.retry.wait(response, attempt)
            if wait is None:
                return call.outcome(response)
            self._sleep(wait)
            attempt += 1

    def upload(
        self,
        source: bytes | str | os.PathLike[str],
        units: str = "m",
        format: str | None = None,
    ) -> StoredMesh:
        """Upload a mesh file (bytes, or a path); its id and description."""
        return self.send(upload_call(source, units, format))

    def upload_hand(
        self, source: bytes | str | os.PathLike[str], model: str | None = None
    ) -> StoredHand:
        """Upload a hand model (a URDF or MJCF file, or a zip of its folder with its meshes;
        bytes or a path; ``model``: the model file's path in a zip); its id and description."""
        return self.send(upload_hand_call(source, model))

    def hand(self, hand: str | StoredHand) -> StoredHand:
        """A stored hand's description (``demo-hand``: the built-in one)."""
        return self.send(hand_call(hand))

    def plan(
        self,
        mesh: Mesh,
        contacts: Any = None,
        *,
        hand: RemoteHandPose | None = None,
        include_feasible: bool = False,
        **options: Unpack[PlanOptions],
    ) -> PlanResult:
        """:func:`planner.plan` on the service (``mesh``: an id, an uploaded mesh or a
        MeshInfo); ``include_feasible`` also fetches ``feasible``. With ``hand`` (a stored
        hand placed) instead of ``contacts``, ``finger=`` names the finger to plan, as
        :func:`planner.plan` takes it."""
        return self.send(plan_call(mesh, contacts, include_feasible, options, hand))

    def force_closure(
        self,
        mesh: Mesh,
        contacts: Any = None,
        *,
        hand: RemoteHandPose | None = None,
        **options: Unpack[EvaluateOptions],
    ) -> GraspEvaluation:
        """:func:`planner.evaluate_grasp` on the service (``hand``: a stored hand placed,
        instead of ``contacts``)."""
        return self.send(force_closure_call(mesh, contacts, options, hand))

    @overload
    def grasps(
        self, mesh: Mesh, *, hand: None = None, **options: Unpack[SynthesisOptions]
    ) -> SynthesisResult: ...

    @overload
    def grasps(
        self, mesh: Mesh, *, hand: str | StoredHand, **options: Unpack[SynthesisOptions]
    ) -> HandSynthesisResult: ...

    def grasps(
        self,
        mesh: Mesh,
        *,
        hand: str | StoredHand | None = None,
        **options: Unpack[SynthesisOptions],
    ) -> SynthesisResult | HandSynthesisResult:
        """:func:`planner.synthesize` on the service; with ``hand`` (a stored hand's id, or
        the :class:`StoredHand` of :meth:`upload_hand`) whole grasps of that hand, as
        ``synthesize(mesh, hand=...)``: a :class:`planner.HandSynthesisResult`."""
        if hand is not None:
            return self.send(hand_grasps_call(mesh, hand, options))
        return self.send(grasps_call(mesh, options))

    def forces(self, mesh: Mesh, contacts: Any, **options: Unpack[ForcesOptions]) -> ForcesAnswer:
        """:func:`planner.contact_forces` on the service: the contacts snapped to ``mesh``, the
        load at its centre of mass (``load=``: a :class:`planner.Load` or a mass in kg; or
        ``wrench=``), and ``payload=True`` / ``grip=True`` for those documents."""
        return self.send(forces_call(mesh, contacts, options))

    def meshes(self) -> MeshListing:
        """The meshes the service holds."""
        return self.send(meshes_call())

    def delete(self, mesh: str | StoredMesh | MeshEntry) -> None:
        """Delete a stored mesh (an id or an uploaded mesh)."""
        self.send(delete_call(mesh))

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class AsyncClient:
    """The REST API of ``base_url``, for asyncio: :class:`Client`'s methods as coroutines
    (the same parameters; ``transport`` an ``httpx.AsyncBaseTransport``, ``sleep`` a coroutine
    function, ``asyncio.sleep`` by default)."""

    def __init__(
        self,
        base_url: str,
        token: str | None = None,
        *,
        timeout: float = 60.0,
        retry: Retry | None = None,
        transport: httpx.AsyncBaseTransport | None = None,
        sleep: Callable[[float], Awaitable[None]] = asyncio.sleep,
    ) -> None:
        self.retry = retry if retry is not None else Retry()
        self._sleep = sleep
        self._http = httpx.AsyncClient(
            base_url=base_url, headers=_headers(token), timeout=timeout, transport=transport
        )

    async def send(self, call: Call[T]) -> T:
        """Send ``call``, retrying as :attr:`retry` says; its result, or the error."""
        attempt = 1
        while True:
            try:
                response = await self._http.request(
                    call.method, call.path, **call.request_options()
                )
            except httpx.TransportError as exc:
                raise TransportError(f"{call.method} {call.path}: {exc!r}") from exc
            wait = self.retry.wait(response, attempt)
            if wait is None:
                return call.outcome(response)
            await self._sleep(wait)
            attempt += 1

    async def upload(
        self,
        source: bytes | str | os.PathLike[str],
        units: str = "m",
        format: str | None = None,
    ) -> StoredMesh:
        return await self.send(upload_call(source, units, format))

    async def upload_hand(
        self, source: bytes | str | os.PathLike[str], model: str | None = None
    ) -> StoredHand:
        return await self.send(upload_hand_call(source, model))

    async def hand(self, hand: str | StoredHand) -> StoredHand:
        return await self.send(hand_call(hand))

    async def plan(
        self,
        mesh: Mesh,
        contacts: Any = None,
        *,
        hand: RemoteHandPose | None = None,
        include_feasible: bool = False,
        **options: Unpack[PlanOptions],
    ) -> PlanResult:
        return await self.send(plan_call(mesh, contacts, include_feasible, options, hand))

    async def force_closure(
        self,
        mesh: Mesh,
        contacts: Any = None,
        *,
        hand: RemoteHandPose | None = None,
        **options: Unpack[EvaluateOptions],
    ) -> GraspEvaluation:
        return await self.send(force_closure_call(mesh, contacts, options, hand))

    @overload
    async def grasps(
        self, mesh: Mesh, *, hand: None = None, **options: Unpack[SynthesisOptions]
    ) -> SynthesisResult: ...

    @overload
    async def grasps(
        self, mesh: Mesh, *, hand: str | StoredHand, **options: Unpack[SynthesisOptions]
    ) -> HandSynthesisResult: ...

    async def grasps(
        self,
        mesh: Mesh,
        *,
        hand: str | StoredHand | None = None,
        **options: Unpack[SynthesisOptions],
    ) -> SynthesisResult | HandSynthesisResult:
        if hand is not None:
            return await self.send(hand_grasps_call(mesh, hand, options))
        return await self.send(grasps_call(mesh, options))

    async def forces(
        self, mesh: Mesh, contacts: Any, **options: Unpack[ForcesOptions]
    ) -> ForcesAnswer:
        return await self.send(forces_call(mesh, contacts, options))

    async def meshes(self) -> MeshListing:
        return await self.send(meshes_call())

    async def delete(self, mesh: str | StoredMesh | MeshEntry) -> None:
        await self.send(delete_call(mesh))

    async def aclose(self) -> None:
        await self._http.aclose()

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()
