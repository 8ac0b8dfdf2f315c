"""Request and response models of the REST API (JSON field names are the public contract).

Every request model carries a worked example that runs against the built-in demo mesh (id
``demo``), so "Try it out" on ``/docs`` works as is. Unknown fields are refused (422 naming
them); numbers must be finite.
"""

from __future__ import annotations

import base64
import math
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    RootModel,
    Tag,
    field_validator,
    model_serializer,
)

from planner import (
    DEMO_CONTACT_VERTICES,
    DEMO_FINGER,
    DEMO_HAND_FINGERS,
    DEMO_HAND_FREE,
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    EVALUATION_DEFAULTS,
    FINGER_DEFAULTS,
    PLAN_DEFAULTS,
    SYNTHESIS_DEFAULTS,
    SYNTHESIS_ENDINGS,
    Box,
    Contact,
    EvaluationParams,
    FingerModel,
    InputError,
    Load,
    Plane,
    PlanParams,
    SynthesisParams,
    limits,
    torus1225,
)


def _within(bound: limits.Bound) -> dict[str, Any]:
    """pydantic ``Field`` bounds of a number from :mod:`planner.limits` (the HTTP maximum)."""
    out: dict[str, Any] = {"gt" if bound.lo_open else "ge": bound.lo}
    if not math.isinf(bound.http_max):
        out["le"] = bound.http_max
    return out


def _items(bound: limits.Bound) -> dict[str, Any]:
    """pydantic ``Field`` bounds of a list's length from :mod:`planner.limits`."""
    out: dict[str, Any] = {"min_length": int(bound.lo)} if bound.lo > 0 else {}
    if not math.isinf(bound.http_max):
        out["max_length"] = int(bound.http_max)
    return out


Finite = Annotated[float, Field(allow_inf_nan=False)]
Vec3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Vec6 = Annotated[list[float], Field(min_length=6, max_length=6)]
Units = Literal["m", "cm", "mm"]
MeshFormat = Literal["stl", "obj", "ply", "off", "glb"]


#: a vertex of torus1225 that completes the demo contacts to a force-closure grasp
DEMO_FOURTH_VERTEX = 1224


def _demo() -> tuple[list[list[float]], float, list[float]]:
    mesh = torus1225()
    v = np.asarray(mesh.vertices)
    positions = [[float(x) for x in v[i]] for i in DEMO_CONTACT_VERTICES]
    return positions, float(v[:, 2].min()), [float(x) for x in v[DEMO_FOURTH_VERTEX]]


DEMO_POSITIONS, DEMO_TABLE_Z, DEMO_FOURTH = _demo()

#: the inline-mesh examples: a 0.1 m cube centred at the origin (8 vertices, 12 outward faces)
CUBE_VERTICES = [
    [-0.05, -0.05, -0.05],
    [-0.05, -0.05, 0.05],
    [-0.05, 0.05, -0.05],
    [-0.05, 0.05, 0.05],
    [0.05, -0.05, -0.05],
    [0.05, -0.05, 0.05],
    [0.05, 0.05, -0.05],
    [0.05, 0.05, 0.05],
]
CUBE_FACES = [
    [1, 3, 0],
    [4, 1, 0],
    [0, 3, 2],
    [2, 4, 0],
    [1, 7, 3],
    [5, 1, 4],
    [5, 7, 1],
    [3, 7, 2],
    [6, 4, 2],
    [2, 7, 6],
    [6, 5, 4],
    [7, 5, 6],
]
#: the cube as an OBJ file (the raw upload example) and as base64 of a binary STL
UPLOAD_OBJ_EXAMPLE = (
    "# a 0.1 m cube\n"
    + "".join(f"v {x:g} {y:g} {z:g}\n" for x, y, z in CUBE_VERTICES)
    + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in CUBE_FACES)
)


def _binary_stl(vertices: list[list[float]], faces: list[list[int]]) -> bytes:
    v = np.asarray(vertices, dtype=np.float64)
    tris = v[np.asarray(faces)]
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    records = np.zeros(len(faces), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    records["n"], records["v"] = normals, tris
    header = b"grasp-planner example: a 0.1 m cube".ljust(80, b" ")
    return header + np.uint32(len(faces)).astype("<u4").tobytes() + records.tobytes()


_CUBE_ARRAYS: Any = {"vertices": CUBE_VERTICES, "faces": CUBE_FACES, "units": "m"}
CUBE_STL_BASE64 = base64.b64encode(_binary_stl(CUBE_VERTICES, CUBE_FACES)).decode()
#: contacts on the cube: an opposed pair (-x, +x) and one on +y (not force closure: the plan
#: puts the n-th finger on -y), and a fourth on -y for a whole grasp
CUBE_CONTACTS = [[-0.05, 0.01, 0.02], [0.05, 0.01, 0.02], [0.01, 0.05, 0.0]]
CUBE_FOURTH = [0.01, -0.05, 0.0]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


# ---------------------------------------------------------------------------------- requests


class MeshById(Strict):
    """A mesh uploaded before (``POST /v1/meshes``), or ``demo``."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"id": "demo"}]})

    id: Annotated[str, Field(min_length=1, max_length=128, pattern=r"^[A-Za-z0-9_.-]+$")]


#: the most faces and vertices of an inline mesh (the schema's bounds, checked before any
#: element: a body of 4.4 million vertices and 4 faces is refused at once). Every face with its
#: own three vertices (a triangle soup) fits; GRASP_MAX_MESH_FACES may lower the faces (413),
#: and a larger mesh goes by upload (POST /v1/meshes), then by id.
INLINE_FACES = limits.MAX_FACES
INLINE_VERTICES = 3 * limits.MAX_FACES


class MeshArrays(Strict):
    """A mesh given inline as vertex and face arrays (rows are items: vertices (V, 3) in
    ``units``, faces (F, 3) vertex indices, counter-clockwise seen from outside; at most
    :data:`INLINE_VERTICES` and :data:`INLINE_FACES`)."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [_CUBE_ARRAYS]})

    vertices: Annotated[list[Vec3], Field(min_length=3, max_length=INLINE_VERTICES)]
    faces: Annotated[
        list[
            Annotated[
                list[Annotated[int, Field(ge=0, lt=2**31)]], Field(min_length=3, max_length=3)
            ]
        ],
        Field(min_length=1, max_length=INLINE_FACES),
    ]
    units: Units = "m"


class MeshData(Strict):
    """A mesh file given inline, base64-encoded, with its format."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={"examples": [{"data": CUBE_STL_BASE64, "format": "stl", "units": "m"}]},
    )

    data: Annotated[str, Field(min_length=1, description="base64 of the file's bytes")]
    format: MeshFormat
    units: Units = "m"


def _mesh_kind(value: Any) -> str | None:
    """Which mesh form a request uses, from its keys (so errors name that form's fields)."""
    if isinstance(value, dict):
        keys = set(value)
    else:
        keys = {k for k in ("id", "vertices", "faces", "data") if hasattr(value, k)}
    if "id" in keys:
        return "by-id"
    if keys & {"vertices", "faces"}:
        return "arrays"
    if "data" in keys:
        return "file-data"
    return None


MeshRef = Annotated[
    Annotated[MeshById, Tag("by-id")]
    | Annotated[MeshArrays, Tag("arrays")]
    | Annotated[MeshData, Tag("file-data")],
    Discriminator(
        _mesh_kind,
        custom_error_type="mesh_form",
        custom_error_message="expected {'id'}, {'vertices', 'faces'} or {'data', 'format'}",
    ),
]


class ContactIn(Strict):
    """A fingertip contact: position (metres, object frame) and optional outward normal."""

    position: Vec3
    normal: Vec3 | None = None


class BasesIn(Strict):
    count: Annotated[int, Field(**_within(limits.BASES))] = PLAN_DEFAULTS["bases"]
    selection: Literal["lp_margin", "random"] = PLAN_DEFAULTS["selection"]


class CandidatesIn(Strict):
    source: Literal["vertices", "surface"] = PLAN_DEFAULTS["candidates"]
    count: Annotated[int, Field(**_within(limits.SAMPLES), description="surface samples")] = (
        PLAN_DEFAULTS["samples"]
    )
    seed: Annotated[int, Field(**_within(limits.SEED))] = PLAN_DEFAULTS["seed"]


class FingerIn(Strict):
    """Fingertip sphere and link capsule of radius ``radius``, link ``length`` (metres)."""

    radius: Annotated[float, Field(gt=0, le=1.0, allow_inf_nan=False)]
    length: Annotated[float, Field(ge=0, le=10.0, allow_inf_nan=False)] = FINGER_DEFAULTS["length"]
    clearance: Annotated[float, Field(ge=0, le=1.0, allow_inf_nan=False)] = FINGER_DEFAULTS[
        "clearance"
    ]


class PlaneIn(Strict):
    """A table: the half-space below the plane (opposite ``normal``) is solid."""

    type: Literal["plane"]
    point: Vec3
    normal: Vec3


class BoxIn(Strict):
    """A solid axis-aligned box (``extents`` are full side lengths, metres)."""

    type: Literal["box"]
    center: Vec3
    extents: Vec3


Obstacle = Annotated[PlaneIn | BoxIn, Field(discriminator="type")]

#: how far from 1 a wrist quaternion's norm may be (the planner normalises it)
QUATERNION_TOLERANCE = 1e-3
#: the id of the built-in demo hand (service/store/hands.py)
DEMO_HAND = "demo-hand"
JointName = Annotated[str, Field(min_length=1, max_length=256)]
#: a stored hand's id (POST /v1/hands answers it), or demo-hand
HandId = Annotated[str, Field(min_length=1, max_length=128, pattern=r"^[A-Za-z0-9_.-]+$")]
FingerName = Annotated[str, Field(min_length=1, max_length=256)]


class WristIn(Strict):
    """The pose of the hand model's root frame (URDF root link, MJCF world body) in the object
    frame: ``position`` metres, ``quaternion`` w x y z (a unit quaternion)."""

    position: Vec3
    quaternion: Annotated[list[Finite], Field(min_length=4, max_length=4)]

    @field_validator("quaternion")
    @classmethod
    def _unit(cls, value: list[float]) -> list[float]:
        norm = math.sqrt(sum(v * v for v in value))
        if abs(norm - 1.0) > QUATERNION_TOLERANCE:
            raise ValueError(
                f"expected a unit quaternion w x y z (norm within {QUATERNION_TOLERANCE:g} of "
                f"1); got norm {norm:.6g}"
            )
        return value


_DEMO_WRIST: Any = {
    "position": list(DEMO_HAND_WRIST[0]),
    "quaternion": list(DEMO_HAND_WRIST[1]),
}
_HAND_JOINTS = Annotated[
    dict[JointName, Finite],
    Field(
        max_length=1024,
        description="joint values by the model's joint names (radians; metres for a prismatic "
        "joint); a joint not given is at 0, or at its nearer limit",
    ),
]


class HandIn(Strict):
    """A stored hand (``POST /v1/hands``, or ``demo-hand``) placed on the object: the wrist
    pose, the joints of the fingers already placed, and (plans) the finger to plan."""

    id: HandId
    wrist: WristIn
    joints: _HAND_JOINTS = {}
    finger: FingerName | None = Field(
        default=None,
        description="plans: the n-th finger's name (as GET /v1/hands/{id} lists them); "
        "required there, not used for force closure",
    )
    touching: Annotated[list[FingerName], Field(min_length=1, max_length=64)] | None = Field(
        default=None,
        description="the fingers whose tips touch the object (the fixed contacts of a plan, the "
        "contacts of a whole grasp); default: every finger (but the planned one)",
    )


_DEMO_HAND_IN: Any = {
    "id": DEMO_HAND,
    "wrist": _DEMO_WRIST,
    "joints": dict(DEMO_HAND_JOINTS),
    "finger": DEMO_HAND_FREE,
}


class HandShapesRequest(Strict):
    """A hand's pose: where to put every link's collision shapes."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={"examples": [{"wrist": _DEMO_WRIST, "joints": dict(DEMO_HAND_JOINTS)}]},
    )

    wrist: WristIn
    joints: _HAND_JOINTS = {}


#: the request examples of ``POST /v1/hands/{hand_id}/shapes``
HAND_SHAPES_EXAMPLES: dict[str, Any] = {
    "demo": {
        "summary": "The demo hand on the demo torus (its demo wrist and joints)",
        "value": {"wrist": _DEMO_WRIST, "joints": dict(DEMO_HAND_JOINTS)},
    },
    "neutral": {
        "summary": "The hand at the object's origin, every joint at 0",
        "value": {"wrist": {"position": [0.0, 0.0, 0.0], "quaternion": [1.0, 0.0, 0.0, 0.0]}},
    },
}


_PLAN_EXAMPLE: Any = {
    "mesh": {"id": "demo"},
    "contacts": [{"position": p} for p in DEMO_POSITIONS],
    "friction": 0.5,
    "cone_edges": 8,
    "method": "exact",
    "bases": {"count": 100, "selection": "lp_margin"},
    "candidates": {"source": "vertices", "count": 2000, "seed": 0},
    "finger": {"radius": DEMO_FINGER[0], "length": DEMO_FINGER[1], "clearance": DEMO_FINGER[2]},
    "obstacles": [{"type": "plane", "point": [0.0, 0.0, DEMO_TABLE_Z], "normal": [0.0, 0.0, 1.0]}],
    "top_k": 5,
    "rank_by": "epsilon",
    "friction_model": "coulomb",
    "return_feasible": False,
}


#: the documented plan example (also the service's warm-up request)
DEMO_PLAN = _PLAN_EXAMPLE

_CUBE_PLAN: Any = {
    "contacts": [{"position": p} for p in CUBE_CONTACTS],
    "friction": 0.5,
    "candidates": {"source": "surface", "count": 300, "seed": 0},
    "finger": {"radius": 0.005, "length": 0.03, "clearance": 0.001},
    "obstacles": [{"type": "plane", "point": [0.0, 0.0, -0.05], "normal": [0.0, 0.0, 1.0]}],
    "top_k": 5,
}

#: the request examples of ``POST /v1/plan`` (the first is what "Try it out" fills in)
PLAN_EXAMPLES: dict[str, Any] = {
    "demo": {
        "summary": "The demo torus by id, 3 fingertips, a finger model and a table",
        "value": _PLAN_EXAMPLE,
    },
    "inline-arrays": {
        "summary": "A 0.1 m cube given inline as vertices and faces, on a table",
        "description": "300 seeded surface samples as candidates (a cube has only 8 vertices).",
        "value": {"mesh": {"vertices": CUBE_VERTICES, "faces": CUBE_FACES}, **_CUBE_PLAN},
    },
    "inline-file": {
        "summary": "The same cube as a base64 binary STL file",
        "value": {"mesh": {"data": CUBE_STL_BASE64, "format": "stl"}, **_CUBE_PLAN},
    },
    "demo-hand": {
        "summary": "The demo hand on the demo torus: where can its thumb go?",
        "description": "The fixed contacts are the placed fingertips of ff, mf and rf; each "
        "grasp carries the thumb's joints.",
        "value": {
            "mesh": {"id": "demo"},
            "hand": _DEMO_HAND_IN,
            "obstacles": _PLAN_EXAMPLE["obstacles"],
            "top_k": 5,
        },
    },
    "coulomb-soft": {
        "summary": "The demo plan under the true friction law, with soft fingertips",
        "description": "Coulomb cones (the default: verdicts exact for them, certificates "
        "are contact forces) and a torsional friction of 5 mm.",
        "value": {**_PLAN_EXAMPLE, "friction_model": "coulomb", "torsional_friction": 0.005},
    },
    "linearized": {
        "summary": "The demo plan on the paper's linearised cones",
        "description": "Every cone the `cone_edges`-edge polygon inscribed in the Coulomb "
        "cone (the default of earlier versions): verdicts exact for the polygons, "
        "certificates are bases.",
        "value": {**_PLAN_EXAMPLE, "friction_model": "linearized"},
    },
    "sufficient": {
        "summary": "The paper's sufficient test (linearised cones only)",
        "description": "`method: sufficient` needs `friction_model: linearized` (the test "
        "exists only on the polygons; with the default `coulomb` the answer is a 422 naming "
        "`friction_model`).",
        "value": {**_PLAN_EXAMPLE, "method": "sufficient", "friction_model": "linearized"},
    },
    "hold-a-load": {
        "summary": "The demo plan ranked by payload, with the grip force for 300 g",
        "description": "10 N fingers: each grasp reports its `payload` (kg, whichever way "
        "gravity points) and `payload_direction`; the 300 g load adds `grip_force` (N). "
        "`rank_by: payload` ranks the best max(4 top_k, 20) by epsilon by their payload.",
        "value": {
            **_PLAN_EXAMPLE,
            "rank_by": "payload",
            "load": {"mass_kg": 0.3},
            "max_force": 10.0,
        },
    },
}


FrictionModelField = Annotated[
    Literal["linearized", "coulomb"],
    Field(
        description="`coulomb` (the default): the true cones, decided exactly (the verdict "
        "does not depend on `cone_edges`), certificates are contact forces; `linearized`: "
        "every cone is the `cone_edges`-edge polygon inscribed in the Coulomb cone (the "
        "paper's model, the default of earlier versions; the only one of `method: "
        "sufficient`)"
    ),
]
TorsionalFrictionField = Annotated[
    float,
    Field(
        ge=limits.TORSIONAL_FRICTION.lo,
        le=limits.TORSIONAL_FRICTION.http_max,
        allow_inf_nan=False,
        description="metres: soft fingers resist a torsion |tau_n| <= gamma f_n about their "
        "normal; 0 is the hard finger",
    ),
]


class LoadIn(Strict):
    """A rigid load at the mesh's centre of mass: its weight and inertia (planner.Load)."""

    mass_kg: Annotated[float, Field(**_within(limits.MASS_KG), allow_inf_nan=False)]
    gravity: Vec3 = Field(default=[0.0, 0.0, -9.81], description="m/s^2, object frame")
    acceleration: Vec3 = Field(
        default=[0.0, 0.0, 0.0], description="m/s^2, object frame: the object's own"
    )

    def to_load(self) -> Load:
        g, a = self.gravity, self.acceleration
        return Load(self.mass_kg, (g[0], g[1], g[2]), (a[0], a[1], a[2]))


MaxForce = Annotated[float, Field(**_within(limits.MAX_FORCE), allow_inf_nan=False)]
LoadField = Annotated[
    LoadIn | None,
    Field(
        description="a load: each grasp reports `grip_force`, the smallest normal-force limit "
        "(N, the same at every finger) that holds it whichever of 26 directions gravity points "
        "in (null when none does, with a warning)"
    ),
]
MaxForceField = Annotated[
    MaxForce | Annotated[list[Finite], Field(**_items(limits.FORCE_CONTACTS))] | None,
    Field(
        description="newtons: each finger's largest normal force (one number, or one per "
        "contact, the n-th last; a bad one is named `max_force[i]`): each grasp reports "
        "`payload` (kg, the heaviest mass held "
        "whichever of 26 directions gravity points in) and `payload_direction` (the worst)"
    ),
]


def _load_of(load: LoadIn | None) -> Load | None:
    return None if load is None else load.to_load()


def _max_force_of(value: float | list[float] | None) -> float | tuple[float, ...] | None:
    return tuple(value) if isinstance(value, list) else value


def load_doc(load: Any) -> dict[str, Any] | None:
    """The REST ``load`` of a :class:`planner.Load` (or a mass in kg), None as None."""
    if load is None:
        return None
    if not isinstance(load, Load):
        load = Load(load)
    return {
        "mass_kg": load.mass_kg,
        "gravity": list(load.gravity),
        "acceleration": list(load.acceleration),
    }


def max_force_doc(value: Any) -> Any:
    """The REST ``max_force``: None, a number or a list (newtons)."""
    if value is None or np.ndim(value) == 0:
        return value
    return [float(v) for v in value]


def _contacts_of(contacts: list[ContactIn] | None) -> tuple[Contact, ...]:
    return tuple(Contact(position=c.position, normal=c.normal) for c in contacts or ())


class _ContactsOrHand(Strict):
    contacts: list[ContactIn] | None
    hand: HandIn | None

    def check_contacts_or_hand(self) -> None:
        """Exactly one of ``contacts`` and ``hand`` (an InputError naming ``contacts``)."""
        if self.contacts is not None and self.hand is not None:
            raise InputError("contacts", "with a hand the fingertips are the contacts: send one")
        if self.contacts is None and self.hand is None:
            raise InputError("contacts", "expected the contacts, or a hand")


class PlanRequest(_ContactsOrHand):
    """Where can the n-th finger go, given n-1 fixed fingertips?"""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [_PLAN_EXAMPLE]})

    mesh: MeshRef
    contacts: Annotated[
        list[ContactIn] | None,
        Field(
            **_items(limits.PLAN_CONTACTS),
            description="the n-1 fixed fingertips; not with `hand` (its placed fingertips are)",
        ),
    ] = None
    hand: HandIn | None = Field(
        default=None,
        description="a real hand (POST /v1/hands, or demo-hand): the fixed contacts are its "
        "placed fingertips and `hand.finger` is planned (docs/library/hand-plan.md); each "
        "grasp then carries the finger's `joints`",
    )
    friction: Annotated[float, Field(**_within(limits.FRICTION), allow_inf_nan=False)] = (
        PLAN_DEFAULTS["friction"]
    )
    cone_edges: Annotated[
        int,
        Field(
            **_within(limits.CONE_EDGES),
            description="edges per linearised cone; the fixed cone's facets grow fast with it",
        ),
    ] = PLAN_DEFAULTS["cone_edges"]
    method: Literal["exact", "sufficient"] = PLAN_DEFAULTS["method"]
    bases: BasesIn = BasesIn()
    candidates: CandidatesIn = CandidatesIn()
    finger: FingerIn | None = None
    obstacles: Annotated[list[Obstacle], Field(**_items(limits.OBSTACLES))] = []
    top_k: Annotated[int, Field(**_within(limits.TOP_K))] = PLAN_DEFAULTS["top_k"]
    rank_by: Annotated[
        Literal["epsilon", "margin", "payload"],
        Field(
            description="`payload` (needs `max_force`): the best max(4 top_k, 20) by epsilon, "
            "ranked by their payload"
        ),
    ] = PLAN_DEFAULTS["rank_by"]
    friction_model: FrictionModelField = PLAN_DEFAULTS["friction_model"]
    torsional_friction: TorsionalFrictionField = PLAN_DEFAULTS["torsional_friction"]
    load: LoadField = None
    max_force: MaxForceField = None
    return_feasible: bool = False
    return_heatmap: bool = Field(
        default=False,
        description=(
            "also return `heatmap`: the status, quality and margin of every vertex of the mesh "
            "(the colours of the PLY export, planner/pipeline/export.py), for viewers"
        ),
    )

    def to_params(self) -> PlanParams:
        """The request as the planner's :class:`planner.pipeline.params.PlanParams` (its mapping is
        :data:`PLAN_FIELDS`). An obstacle the planner refuses is an InputError naming it
        (``obstacles[1].normal``)."""
        finger = None
        if self.finger is not None:
            f = self.finger
            finger = FingerModel(radius=f.radius, length=f.length, clearance=f.clearance)
        self.check_contacts_or_hand()
        if self.hand is not None and self.hand.finger is None:
            raise InputError("hand.finger", "expected the name of the hand's finger to plan")
        if self.hand is not None and self.finger is not None:
            raise InputError(
                "finger", "a finger model is for free fingertips; with a hand its links are checked"
            )
        return PlanParams(
            contacts=_contacts_of(self.contacts),
            friction=self.friction,
            cone_edges=self.cone_edges,
            method=self.method,
            bases=self.bases.count,
            selection=self.bases.selection,
            candidates=self.candidates.source,
            samples=self.candidates.count,
            seed=self.candidates.seed,
            finger=finger,
            obstacles=tuple(_obstacle(i, o) for i, o in enumerate(self.obstacles)),
            top_k=self.top_k,
            rank_by=self.rank_by,
            friction_model=self.friction_model,
            torsional_friction=self.torsional_friction,
            load=_load_of(self.load),
            max_force=_max_force_of(self.max_force),
        )

    @classmethod
    def from_params(cls, params: PlanParams, mesh: dict[str, Any]) -> PlanRequest:
        """The request for ``params`` on ``mesh`` (``{"id": ...}``, arrays or data); the
        planner's ``snap_tolerance`` has no REST field (the default only)."""
        if params.snap_tolerance is not None:
            raise ValueError("snap_tolerance is not part of the REST request")
        f = params.finger
        doc: dict[str, Any] = {
            "mesh": mesh,
            "contacts": [_contact_doc(c) for c in params.contacts],
            "friction": params.friction,
            "cone_edges": params.cone_edges,
            "method": params.method,
            "bases": {"count": params.bases, "selection": params.selection},
            "candidates": {
                "source": params.candidates,
                "count": params.samples,
                "seed": params.seed,
            },
            "finger": None
            if f is None
            else {"radius": f.radius, "length": f.length, "clearance": f.clearance},
            "obstacles": [_obstacle_doc(o) for o in params.obstacles],
            "top_k": params.top_k,
            "rank_by": params.rank_by,
            "friction_model": params.friction_model,
            "torsional_friction": params.torsional_friction,
            "load": load_doc(params.load),
            "max_force": max_force_doc(params.max_force),
        }
        return cls.model_validate(doc)


_FC_EXAMPLE: Any = {
    "mesh": {"id": "demo"},
    "contacts": [{"position": p} for p in DEMO_POSITIONS] + [{"position": DEMO_FOURTH}],
    "friction": 0.5,
    "cone_edges": 8,
}


#: the request examples of ``POST /v1/force-closure``
FC_EXAMPLES: dict[str, Any] = {
    "demo": {
        "summary": "Four fingertips on the demo torus (force closure)",
        "value": _FC_EXAMPLE,
    },
    "inline-arrays": {
        "summary": "Four fingertips on a 0.1 m cube given inline (force closure)",
        "value": {
            "mesh": _CUBE_ARRAYS,
            "contacts": [{"position": p} for p in [*CUBE_CONTACTS, CUBE_FOURTH]],
            "friction": 0.5,
            "cone_edges": 8,
        },
    },
    "two-fingers": {
        "summary": "Two fingertips on the demo torus (not force closure: 200, false)",
        "value": {**_FC_EXAMPLE, "contacts": _FC_EXAMPLE["contacts"][:2]},
    },
    "demo-hand": {
        "summary": "The demo hand's three placed fingertips as a whole grasp (not force "
        "closure: 200, false)",
        "description": "The contacts are the fingertips of `touching`; the answer adds the "
        "hand's `collision_free` and `clearance`. Close the thumb on a grasp of the "
        "`demo-hand` plan example (its `joints`) and leave out `touching` for a force-closure "
        "grasp of all four.",
        "value": {
            "mesh": {"id": "demo"},
            "hand": {
                "id": DEMO_HAND,
                "wrist": _DEMO_WRIST,
                "joints": dict(DEMO_HAND_JOINTS),
                "touching": list(DEMO_HAND_FINGERS),
            },
        },
    },
    "coulomb": {
        "summary": "The four demo fingertips under the true friction law (force closure)",
        "description": "The epsilon comes as an interval (`epsilon`, `epsilon_upper`) and "
        "the certificate as contact forces.",
        "value": {**_FC_EXAMPLE, "friction_model": "coulomb"},
    },
}

#: PlanParams field <- where the REST request holds it (the one rename: candidates.count)
PLAN_FIELDS: dict[str, str] = {
    "contacts": "contacts",
    "friction": "friction",
    "cone_edges": "cone_edges",
    "method": "method",
    "bases": "bases.count",
    "selection": "bases.selection",
    "candidates": "candidates.source",
    "samples": "candidates.count",
    "seed": "candidates.seed",
    "finger": "finger",
    "obstacles": "obstacles",
    "top_k": "top_k",
    "rank_by": "rank_by",
    "friction_model": "friction_model",
    "torsional_friction": "torsional_friction",
    "load": "load",
    "max_force": "max_force",
}


def _obstacle(i: int, o: PlaneIn | BoxIn) -> Plane | Box:
    try:
        if isinstance(o, PlaneIn):
            return Plane(o.point, o.normal)
        return Box(o.center, o.extents)
    except InputError as exc:  # "plane.normal" -> "obstacles[1].normal"
        attr = exc.field.split(".", 1)[-1]
        raise InputError(f"obstacles[{i}].{attr}", exc.message) from None


def _contact_doc(c: Contact) -> dict[str, Any]:
    normal = None if c.normal is None else [float(x) for x in c.normal]
    return {"position": [float(x) for x in c.position], "normal": normal}


def _obstacle_doc(o: Plane | Box) -> dict[str, Any]:
    if isinstance(o, Plane):
        return {"type": "plane", "point": o.point.tolist(), "normal": o.normal.tolist()}
    return {"type": "box", "center": o.center.tolist(), "extents": o.extents.tolist()}


class ForceClosureRequest(_ContactsOrHand):
    """Is this whole grasp force closure, and how good is it?"""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [_FC_EXAMPLE]})

    mesh: MeshRef
    contacts: Annotated[
        list[ContactIn] | None,
        Field(
            **_items(limits.GRASP_CONTACTS),
            description="the grasp's contacts; not with `hand` (its fingertips are)",
        ),
    ] = None
    hand: HandIn | None = Field(
        default=None,
        description="a real hand: the contacts are the fingertips of `hand.touching` (default: "
        "every finger), each touching the surface; the answer adds `collision_free` and "
        "`clearance` of the whole hand",
    )
    friction: Annotated[float, Field(**_within(limits.FRICTION), allow_inf_nan=False)] = 0.5
    cone_edges: Annotated[int, Field(**_within(limits.CONE_EDGES))] = 8
    friction_model: FrictionModelField = EVALUATION_DEFAULTS["friction_model"]
    torsional_friction: TorsionalFrictionField = 0.0
    load: LoadField = None
    max_force: MaxForceField = None

    def to_params(self) -> EvaluationParams:
        """The request as the planner's :class:`planner.EvaluationParams` (its mapping is
        :data:`EVALUATION_FIELDS`)."""
        self.check_contacts_or_hand()
        if self.hand is not None and self.hand.finger is not None:
            raise InputError(
                "hand.finger",
                "a whole grasp plans no finger: name the fingers that touch in hand.touching",
            )
        return EvaluationParams(
            contacts=_contacts_of(self.contacts),
            friction=self.friction,
            cone_edges=self.cone_edges,
            friction_model=self.friction_model,
            torsional_friction=self.torsional_friction,
            load=_load_of(self.load),
            max_force=_max_force_of(self.max_force),
        )

    @classmethod
    def from_params(cls, params: EvaluationParams, mesh: dict[str, Any]) -> ForceClosureRequest:
        """The request for ``params`` on ``mesh``; the planner's ``snap_tolerance`` has no REST
        field (the default only)."""
        if params.snap_tolerance is not None:
            raise ValueError("snap_tolerance is not part of the REST request")
        doc = {k: getattr(params, k) for k in EVALUATION_FIELDS if k != "contacts"}
        doc |= {"load": load_doc(params.load), "max_force": max_force_doc(params.max_force)}
        contacts = [_contact_doc(c) for c in params.contacts]
        return cls.model_validate(doc | {"mesh": mesh, "contacts": contacts})


#: EvaluationParams field <- where the REST request holds it (snap_tolerance: none)
EVALUATION_FIELDS: dict[str, str] = {
    "contacts": "contacts",
    "friction": "friction",
    "cone_edges": "cone_edges",
    "friction_model": "friction_model",
    "torsional_friction": "torsional_friction",
    "load": "load",
    "max_force": "max_force",
}


class GraspCandidatesIn(Strict):
    """Where fingers may stand: the mesh's vertices, or ``count`` seeded surface samples."""

    source: Literal["vertices", "surface"] = "vertices"
    count: Annotated[int, Field(**_within(limits.SAMPLES), description="surface samples")] = 2000


_GRASPS_EXAMPLE: Any = {
    "mesh": {"id": "demo"},
    "fingers": 4,
    "count": 5,
    "friction": 0.5,
    "cone_edges": 8,
    "finger": {"radius": DEMO_FINGER[0], "length": DEMO_FINGER[1], "clearance": DEMO_FINGER[2]},
    "obstacles": [{"type": "plane", "point": [0.0, 0.0, DEMO_TABLE_Z], "normal": [0.0, 0.0, 1.0]}],
    "strategy": "guided",
    "seed": 0,
    "time_budget_s": 10.0,
}

#: the request examples of ``POST /v1/grasps`` (the first is what "Try it out" fills in)
GRASPS_EXAMPLES: dict[str, Any] = {
    "demo": {
        "summary": "Five 4-finger grasps of the demo torus, a finger model and a table",
        "value": _GRASPS_EXAMPLE,
    },
    "three-fingers-cube": {
        "summary": "Three fingers on a 0.1 m cube given inline, resting on a table",
        "description": "300 seeded surface samples as candidates (a cube has only 8 vertices).",
        "value": {
            "mesh": _CUBE_ARRAYS,
            "fingers": 3,
            "count": 3,
            "finger": {"radius": 0.005, "length": 0.03, "clearance": 0.001},
            "obstacles": [{"type": "plane", "point": [0.0, 0.0, -0.05], "normal": [0.0, 0.0, 1.0]}],
            "candidates": {"source": "surface", "count": 300},
        },
    },
    "random": {
        "summary": "The paper's protocol (random n-1 fingers, the exact n-th) as a baseline",
        "value": {**_GRASPS_EXAMPLE, "strategy": "random"},
    },
    "demo-hand": {
        "summary": "Three whole grasps of the demo hand on the demo torus, above a table",
        "description": "Each grasp is a wrist pose and every joint angle, every fingertip "
        "touching (`fingers` is the hand's, 4); no finger model: the links are the fingers.",
        "value": {
            "mesh": {"id": "demo"},
            "hand": {"id": DEMO_HAND},
            "count": 3,
            "obstacles": _GRASPS_EXAMPLE["obstacles"],
            "seed": 0,
        },
    },
}


class GraspsHandIn(Strict):
    """The hand whose whole grasps to synthesise: a stored hand (``POST /v1/hands``) or
    ``demo-hand``; the search chooses its wrist and joints."""

    id: HandId


class GraspsRequest(Strict):
    """Whole n-finger force-closure grasps of an object, from nothing."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [_GRASPS_EXAMPLE]})

    mesh: MeshRef
    hand: GraspsHandIn | None = Field(
        default=None,
        description="a real hand (POST /v1/hands, or demo-hand): whole grasps of it, each a "
        "wrist pose and every joint angle with every fingertip touching (docs/synthesis.md, "
        "'With a hand'); `fingers` is then its number of fingers, and `finger` is left out",
    )
    fingers: Annotated[
        int | None,
        Field(
            **_within(limits.SYNTH_FINGERS),
            description="n fingers per grasp; default 4, with a hand its number of fingers "
            "(the only value it takes)",
        ),
    ] = None
    count: Annotated[int, Field(**_within(limits.SYNTH_COUNT), description="grasps wanted")] = 10
    friction: Annotated[float, Field(**_within(limits.FRICTION), allow_inf_nan=False)] = 0.5
    cone_edges: Annotated[int, Field(**_within(limits.CONE_EDGES))] = 8
    friction_model: Annotated[
        Literal["linearized", "coulomb"],
        Field(
            description="only 'linearized': the search ranks by the linearised epsilon "
            "(422 otherwise)"
        ),
    ] = "linearized"
    torsional_friction: TorsionalFrictionField = 0.0
    finger: FingerIn | None = None
    obstacles: Annotated[list[Obstacle], Field(**_items(limits.OBSTACLES))] = []
    candidates: GraspCandidatesIn = GraspCandidatesIn()
    min_separation: Annotated[
        float | None,
        Field(
            ge=0,
            le=100,
            allow_inf_nan=False,
            description="metres between any two grasps, finger by finger under the best "
            "matching of their contacts; default 5% of the bounding-box diagonal",
        ),
    ] = None
    strategy: Literal["guided", "random"] = "guided"
    attempts: Annotated[
        int | None,
        Field(
            **_within(limits.SYNTH_ATTEMPTS),
            description="starts (guided) or draws (random), at most this many; default 2 x count, "
            "and more while fewer than count grasps are held",
        ),
    ] = None
    seed: Annotated[int, Field(**_within(limits.SEED))] = 0
    time_budget_s: Annotated[
        float,
        Field(
            **_within(limits.SYNTH_TIME_BUDGET_S),
            allow_inf_nan=False,
            description="seconds; capped at 80% of the request deadline (GRASP_DEADLINE_S)",
        ),
    ] = 10.0
    rank_by: Annotated[
        Literal["epsilon", "payload"],
        Field(
            description="`payload` (needs `max_force`): the best max(4 count, 20) grasps held "
            "by epsilon, ranked by their payload"
        ),
    ] = "epsilon"
    load: LoadField = None
    max_force: MaxForceField = None

    def to_params(self, hand_fingers: int | None = None) -> SynthesisParams:
        """The request as the planner's :class:`planner.SynthesisParams` (its mapping is
        :data:`SYNTHESIS_FIELDS`): the finger as a FingerModel, the obstacles as Plane/Box (an
        obstacle the planner refuses is an InputError naming it: ``obstacles[1].normal``);
        ``fingers`` not given is ``hand_fingers`` (the request's hand's), else the default."""
        finger = None if self.finger is None else FingerModel(**self.finger.model_dump())
        fingers = self.fingers
        if fingers is None:
            fingers = SYNTHESIS_DEFAULTS["fingers"] if hand_fingers is None else hand_fingers
        return SynthesisParams(
            fingers=fingers,
            count=self.count,
            friction=self.friction,
            cone_edges=self.cone_edges,
            friction_model=self.friction_model,
            torsional_friction=self.torsional_friction,
            finger=finger,
            obstacles=tuple(_obstacle(i, o) for i, o in enumerate(self.obstacles)),
            candidates=self.candidates.source,
            samples=self.candidates.count,
            min_separation=self.min_separation,
            strategy=self.strategy,
            attempts=self.attempts,
            seed=self.seed,
            time_budget_s=self.time_budget_s,
            rank_by=self.rank_by,
            load=_load_of(self.load),
            max_force=_max_force_of(self.max_force),
        )

    @classmethod
    def from_params(cls, params: SynthesisParams, mesh: dict[str, Any]) -> GraspsRequest:
        """The request for ``params`` on ``mesh`` (``{"id": ...}``, arrays or data)."""
        f = params.finger
        doc = {k: getattr(params, k) for k, where in SYNTHESIS_FIELDS.items() if "." not in where}
        doc |= {
            "mesh": mesh,
            "finger": None
            if f is None
            else {"radius": f.radius, "length": f.length, "clearance": f.clearance},
            "obstacles": [_obstacle_doc(o) for o in params.obstacles],
            "candidates": {"source": params.candidates, "count": params.samples},
            "load": load_doc(params.load),
            "max_force": max_force_doc(params.max_force),
        }
        return cls.model_validate(doc)


#: SynthesisParams field <- where the REST request holds it (candidates.source and .count)
SYNTHESIS_FIELDS: dict[str, str] = {
    "fingers": "fingers",
    "count": "count",
    "friction": "friction",
    "cone_edges": "cone_edges",
    "friction_model": "friction_model",
    "torsional_friction": "torsional_friction",
    "finger": "finger",
    "obstacles": "obstacles",
    "candidates": "candidates.source",
    "samples": "candidates.count",
    "min_separation": "min_separation",
    "strategy": "strategy",
    "attempts": "attempts",
    "seed": "seed",
    "time_budget_s": "time_budget_s",
    "rank_by": "rank_by",
    "load": "load",
    "max_force": "max_force",
}


class WrenchIn(Strict):
    """An external wrench on the object about its centre of mass."""

    force: Vec3 = Field(description="newtons, object frame")
    torque: Vec3 = Field(description="newton metres, about the centre of mass")


@dataclass(frozen=True)
class ForcesParams:
    """A contact-force request as plain data (what ``POST /v1/forces`` and ``grasp-planner
    forces`` ask :func:`service.jobs.forces_document`): the keywords of
    :func:`planner.contact_forces`, the contacts to snap, and whether to add
    :func:`planner.payload` and :func:`planner.grip_force` (over ``directions``)."""

    contacts: tuple[Contact, ...]
    load: Load | None = None
    wrench: tuple[float, ...] | None = None  # (6,) newtons then newton metres
    friction: float = 0.5
    friction_model: str = "coulomb"
    cone_edges: int = 8
    torsional_friction: float = 0.0
    max_force: float | tuple[float, ...] | None = None
    objective: str = "max_normal"
    directions: tuple[tuple[float, float, float], ...] | None = None
    payload: bool = False
    grip: bool = False


#: the two-finger box of docs/library/forces.md: a 0.1 m cube pinched along x, 300 g
_FORCES_BOX: Any = {
    "mesh": _CUBE_ARRAYS,
    "contacts": [{"position": [0.05, 0.0, 0.0]}, {"position": [-0.05, 0.0, 0.0]}],
    "load": {"mass_kg": 0.3},
    "friction": 0.5,
}

#: the request examples of ``POST /v1/forces``
FORCES_EXAMPLES: dict[str, Any] = {
    "two-fingers": {
        "summary": "Two fingers pinch a 0.1 m cube holding 300 g: each presses m g / (2 mu)",
        "value": _FORCES_BOX,
    },
    "demo-payload": {
        "summary": "Four fingertips on the demo torus, 10 N fingers: forces, payload, grip",
        "description": "The payload is the largest mass held with gravity along each of 26 "
        "directions; the grip force the smallest finger force holding 300 g in all of them.",
        "value": {
            "mesh": {"id": "demo"},
            "contacts": _FC_EXAMPLE["contacts"],
            "load": {"mass_kg": 0.3},
            "max_force": 10.0,
            "payload": True,
            "grip": True,
        },
    },
    "frictionless": {
        "summary": "The same pinch without friction: infeasible, with a Farkas certificate",
        "value": {**_FORCES_BOX, "friction": 0.0},
    },
    "wrench": {
        "summary": "A given wrench instead of a load, linearised cones, the least sum of forces",
        "value": {
            **{k: v for k, v in _FORCES_BOX.items() if k != "load"},
            "wrench": {"force": [0.0, 0.0, -2.0], "torque": [0.0, 0.01, 0.0]},
            "friction_model": "linearized",
            "objective": "sum",
        },
    },
}


class ForcesRequest(Strict):
    """The contact forces that hold a load (or a wrench) at the given contacts."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [_FORCES_BOX]})

    mesh: MeshRef
    contacts: Annotated[
        list[ContactIn],
        Field(
            **_items(limits.FORCE_CONTACTS),
            description="the fingertips, snapped to the surface (normal: the surface's unless "
            "given)",
        ),
    ]
    load: LoadIn | None = Field(
        default=None, description="a mass at the mesh's centre of mass; or `wrench`"
    )
    wrench: WrenchIn | None = Field(default=None, description="or a wrench instead of `load`")
    friction: Annotated[float, Field(**_within(limits.FORCE_FRICTION), allow_inf_nan=False)] = 0.5
    friction_model: Annotated[
        Literal["coulomb", "linearized"],
        Field(
            description="`coulomb`: the exact cones ||f_t|| <= mu f_n; `linearized`: the "
            "`cone_edges`-edge pyramid inscribed in them"
        ),
    ] = "coulomb"
    cone_edges: Annotated[int, Field(**_within(limits.CONE_EDGES))] = 8
    torsional_friction: TorsionalFrictionField = 0.0
    max_force: Annotated[
        MaxForce | Annotated[list[Finite], Field(**_items(limits.FORCE_CONTACTS))] | None,
        Field(
            description="newtons: each finger's largest normal force, > 0 (one number, or one "
            "per contact: a bad one is named `max_force[i]`)"
        ),
    ] = None
    objective: Annotated[
        Literal["max_normal", "sum", "norm2"],
        Field(
            description="minimise the largest normal force, their sum, or the 2-norm of the "
            "stacked forces"
        ),
    ] = "max_normal"
    directions: Annotated[
        list[Vec3] | None,
        Field(
            **_items(limits.FORCE_DIRECTIONS),
            description="gravity directions of `payload` and `grip` (default: the 26 to the "
            "faces, edges and corners of a cube)",
        ),
    ] = None
    payload: bool = Field(
        default=False,
        description="also return `payload`: the largest mass held along each direction "
        "(needs `max_force`)",
    )
    grip: bool = Field(
        default=False,
        description="also return `grip`: the smallest finger force that holds `load` whichever "
        "way gravity points (needs `load`)",
    )

    def to_params(self) -> ForcesParams:
        """The request as :class:`ForcesParams`."""
        wrench = None
        if self.wrench is not None:
            wrench = (*self.wrench.force, *self.wrench.torque)
        max_force = self.max_force
        return ForcesParams(
            contacts=_contacts_of(self.contacts),
            load=None if self.load is None else self.load.to_load(),
            wrench=wrench,
            friction=self.friction,
            friction_model=self.friction_model,
            cone_edges=self.cone_edges,
            torsional_friction=self.torsional_friction,
            max_force=tuple(max_force) if isinstance(max_force, list) else max_force,
            objective=self.objective,
            directions=None
            if self.directions is None
            else tuple((d[0], d[1], d[2]) for d in self.directions),
            payload=self.payload,
            grip=self.grip,
        )


# --------------------------------------------------------------------------------- responses


class MeshOut(BaseModel):
    id: str
    vertices: int
    faces: int
    watertight: bool
    volume: float | None
    center_of_mass: list[float]
    extents: list[float]
    warnings: list[str]


class MeshEntry(BaseModel):
    """One mesh of ``GET /v1/meshes``."""

    id: str
    vertices: int
    faces: int
    bytes: int | None = Field(description="size of its stored file (memory without a store)")
    last_used: float | None = Field(description="Unix time (s) it was last stored or used")
    built_in: bool = Field(description="the demo mesh: not stored, cannot be deleted")


class MeshList(BaseModel):
    """The meshes every worker of this service can use: built-in ones first, then the stored
    ones, most recently used first."""

    meshes: list[MeshEntry]
    count: int = Field(description="meshes listed")
    stored_bytes: int = Field(description="bytes of the listed meshes' files")
    max_bytes: int = Field(description="the store's bound (GRASP_STORE_BYTES), or the cache's")
    durable: bool = Field(description="backed by the durable store (GRASP_STORE_DIR)")


class CertificateOut(BaseModel):
    basis: Annotated[
        list[Annotated[list[int], Field(min_length=2, max_length=2)]],
        Field(min_length=6, max_length=6, description="(contact, edge) of each basis wrench"),
    ]
    wrench: Vec6
    coefficients: Vec6


class CoulombCertificateOut(BaseModel):
    """Force closure under the true friction law (``friction_model="coulomb"``)."""

    forces: list[list[float]] = Field(
        description="(n, 3) or soft (n, 4): each contact's (f_n, f_t1, f_t2[, tau / rho]) in its "
        "frame, the total normal force 1"
    )
    slack: list[float] = Field(description="(n,) > 0: each force strictly inside its cone")
    residual: float = Field(description="||G f||")
    sigma_min: float = Field(description="smallest singular value of the grasp map G")


class FixedContactOut(BaseModel):
    position: list[float]
    normal: list[float]
    distance_moved: float


GRIP_FORCE_OUT = Field(
    default=None,
    description="with `load`: newtons, the smallest normal-force limit (the same at every "
    "finger) that holds it whichever of 26 directions gravity points in; null without a load, "
    "or when no force holds it or the program failed (a warning says which)",
)
PAYLOAD_OUT = Field(
    default=None,
    description="with `max_force`: kg, the heaviest mass held with every normal force within "
    "it, gravity in any of 26 directions (0.0 when some direction cannot be held); null "
    "without, or when the program failed (a warning says so)",
)
PAYLOAD_DIRECTION_OUT = Field(
    default=None, description="with `max_force`: the worst gravity direction (unit)"
)


class HoldingOut(BaseModel):
    """``grip_force``, ``payload`` and ``payload_direction`` of a grasp, each in the answer only
    when asked for (``load``, ``max_force``): a null is then an answer (no force holds the
    load, or the program failed; a warning says which), never "not asked"."""

    #: the fields in the answer only when the planner gave them
    WHEN_ASKED: ClassVar[tuple[str, ...]] = ("grip_force", "payload", "payload_direction")

    grip_force: float | None = GRIP_FORCE_OUT
    payload: float | None = PAYLOAD_OUT
    payload_direction: list[float] | None = PAYLOAD_DIRECTION_OUT

    @model_serializer(mode="wrap")
    def _when_asked(self, handler):  # (no return type: the schema stays the model's)
        doc = handler(self)
        for name in self.WHEN_ASKED:
            if name not in self.model_fields_set:
                doc.pop(name, None)
        return doc


class GraspOut(HoldingOut):
    rank: int
    candidate: int
    position: list[float]
    normal: list[float]
    epsilon: float | None
    margin: float
    min_friction: float
    robustness: float | None = Field(description="metres; null when no candidate is infeasible")
    certificate: CertificateOut | CoulombCertificateOut | None
    collision_free: bool | None
    clearance: float | None
    epsilon_upper: float | None = Field(
        default=None, description="coulomb: an upper bound of the epsilon (epsilon: a lower one)"
    )
    joints: dict[str, float] | None = Field(
        default=None,
        description="with a hand: the planned finger's joint values that reach this contact "
        "(radians, metres for a prismatic joint), by name; null without",
    )


class LegendEntry(BaseModel):
    status: int
    label: str
    colours: list[Annotated[list[int], Field(min_length=3, max_length=3)]] = Field(
        description="sRGB 0-255: one colour, or two (quality 0 and 1, interpolated linearly)"
    )


class HeatmapOut(BaseModel):
    """Per-vertex states of a plan, in the order of the mesh's vertices
    (``GET /v1/meshes/{id}/geometry``); colour a vertex by its status's legend entry."""

    status: list[int] = Field(description="(V,) status code of each vertex (see `legend`)")
    quality: list[float] = Field(description="(V,) margin / largest feasible margin, in [0, 1]")
    margin: list[float] = Field(description="(V,) force-closure margin, 0 where not feasible")
    legend: list[LegendEntry]


class MeshGeometry(BaseModel):
    """A stored mesh's cleaned arrays: the vertices and faces the planner uses (vertex
    candidates and heatmaps are indexed by these vertices)."""

    id: str
    units: Literal["m"]
    vertices: list[list[float]] = Field(description="(V, 3) metres, object frame")
    faces: list[list[int]] = Field(description="(F, 3) vertex indices, counter-clockwise outside")


class GraspContactOut(BaseModel):
    position: list[float]
    normal: list[float]
    candidate: int = Field(description="the vertex (or surface sample) the finger stands on")


class GraspCertificateOut(CertificateOut):
    finger: int = Field(
        description="the contact whose cone holds `wrench`; `basis` names (contact, edge) "
        "pairs of this grasp's contacts"
    )


class SynthesizedGraspOut(HoldingOut):
    rank: int
    contacts: list[GraspContactOut]
    epsilon: float
    margin: float
    min_friction: float
    clearance: float | None = Field(description="metres; null when nothing was checked")
    collision_free: bool | None
    certificate: GraspCertificateOut


class GraspsResponse(BaseModel):
    # the answer without a hand: it never has `hand` (so that a hand's answer, which has every
    # field of this one, matches exactly one of the operation's two answers)
    model_config = ConfigDict(json_schema_extra={"not": {"required": ["hand"]}})

    friction_model: Literal["linearized"]
    torsional_friction: float
    grasps: list[SynthesizedGraspOut]
    center_of_mass: list[float]
    torque_scale: float
    strategy: Literal["guided", "random"]
    exact_queries: int = Field(description="n-th finger queries the search made")
    epsilon_hulls: int = Field(description="6D hulls the search's epsilons computed")
    ended_by: Literal[SYNTHESIS_ENDINGS] = Field(  # type: ignore[valid-type]
        description="what ended the search: the planned attempts, `count` grasps held after "
        "going on, the time budget, no start left (`exhausted`), no fingers clear of each "
        "other (`crowded`), too few candidates (`no_candidates`)"
    )
    timings_ms: dict[str, float]
    warnings: list[str]


class WristOut(BaseModel):
    position: list[float] = Field(description="(3,) metres, object frame")
    quaternion: list[float] = Field(description="(4,) w x y z, unit")


class HandGraspContactOut(GraspContactOut):
    finger: str = Field(description="the finger's name (GET /v1/hands/{id})")
    link: str = Field(description="the link that carries its fingertip sphere")


class HandGraspOut(HoldingOut):
    rank: int
    wrist: WristOut = Field(
        description="the model's root frame in the object frame (what `hand.wrist` of "
        "/v1/plan, /v1/force-closure and /v1/hands/{id}/shapes takes)"
    )
    joints: dict[str, float] = Field(
        description="every joint of the model by name, radians (metres for a prismatic joint)"
    )
    contacts: list[HandGraspContactOut] = Field(
        description="one touching fingertip per finger, in the hand's finger order"
    )
    epsilon: float
    margin: float
    min_friction: float
    clearance: float | None = Field(
        description="metres from the nearest link that does not touch to the object; null "
        "when every link touches"
    )
    collision_free: bool | None
    certificate: GraspCertificateOut


class HandGraspsResponse(BaseModel):
    """Whole grasps of a hand (``planner.HandSynthesisResult.to_dict()``)."""

    friction_model: Literal["linearized"]
    torsional_friction: float
    hand: str = Field(description="the model's name")
    fingers: list[str] = Field(description="the touching fingers, in order (all of them)")
    grasps: list[HandGraspOut]
    center_of_mass: list[float]
    torque_scale: float
    strategy: Literal["guided", "random"]
    exact_queries: int = Field(description="n-th finger queries the search made")
    epsilon_hulls: int = Field(description="6D hulls the search's epsilons computed")
    hand_checks: int = Field(
        description="configurations checked whole against the object, "
        "the obstacles and the hand itself"
    )
    wrist_samples: int = Field(description="wrist poses sampled and closed")
    ended_by: Literal[SYNTHESIS_ENDINGS] = Field(  # type: ignore[valid-type]
        description="what ended the search: the planned attempts, `count` grasps held after "
        "going on, the time budget, no wrist sample that closed the hand free (`crowded`)"
    )
    timings_ms: dict[str, float]
    warnings: list[str]


def _grasps_kind(value: Any) -> str:
    """Which answer of ``POST /v1/grasps`` a document is: with a hand, or of fingertips."""
    hand = "hand" in value if isinstance(value, dict) else isinstance(value, HandGraspsResponse)
    return "hand" if hand else "fingertips"


#: what ``POST /v1/grasps`` answers: fingertip grasps, or with ``hand`` the hand's grasps
GraspsAnswer = Annotated[
    Annotated[GraspsResponse, Tag("fingertips")] | Annotated[HandGraspsResponse, Tag("hand")],
    Discriminator(_grasps_kind),
]


class GraspsAnswerDoc(RootModel[GraspsAnswer]):
    """:data:`GraspsAnswer` as one model (what a batch run checks a grasps job's document
    with, as the REST API checks its answer)."""


class ForceCertificateOut(BaseModel):
    """A Farkas certificate that no forces hold the load (docs/library/forces.md)."""

    direction: Vec6 = Field(description="c: a wrench direction (force part, torque part 1/m)")
    bound_multipliers: list[float] = Field(description="(n,) z >= 0 of the max_force bounds")
    gap: float = Field(description="newtons: c . (-w) + z . max_force < 0")
    torque_multipliers: list[float] | None = Field(
        default=None, description="(dof,) v >= 0 of the joint-torque limits (with a hand only)"
    )


class SnappedContactOut(BaseModel):
    position: list[float] = Field(description="metres: the closest surface point")
    normal: list[float] = Field(description="unit, outward")
    distance_moved: float = Field(description="metres snapping moved it")


class PayloadOut(BaseModel):
    """planner.Payload: the largest mass held with gravity along each direction."""

    status: Literal["optimal", "infeasible", "solver_error"]
    mass_kg: float = Field(description="the smallest over the directions")
    worst: int
    worst_direction: list[float]
    masses_kg: list[float] = Field(description="(k,) per direction")
    directions: list[list[float]] = Field(description="(k, 3) unit gravity directions")
    forces: list[list[list[float]]] = Field(description="(k, n, 3) newtons")
    torsion: list[list[float]] = Field(description="(k, n) newton metres")
    max_force: list[float] = Field(description="(n,) newtons")
    gravity: float = Field(description="m/s^2")
    message: str
    torques: list[list[float]] | None = Field(
        default=None, description="(k, dof) newton metres: the joint torques (with a hand only)"
    )


class GripOut(BaseModel):
    """planner.GripForce: the smallest finger force holding the load in every direction."""

    feasible: bool
    status: Literal["optimal", "infeasible", "solver_error"]
    force: float | None = Field(description="newtons; null when some direction cannot hold")
    worst: int
    worst_direction: list[float]
    needed: list[float] = Field(description="(k,) newtons per direction")
    holds: list[bool] = Field(description="(k,) whether each direction can be held at all")
    directions: list[list[float]]
    forces: list[list[list[float]]] = Field(description="(k, n, 3) newtons")
    torsion: list[list[float]] = Field(description="(k, n) newton metres")
    message: str


class ForcesResponse(BaseModel):
    """planner.ContactForces (its ``to_dict``), the snapped contacts, and payload/grip when
    asked. Newtons, newton metres, the object frame; rows are the contacts."""

    feasible: bool
    status: Literal["optimal", "infeasible", "solver_error"] = Field(
        description="`solver_error`: the solver stopped or its answer failed the re-check "
        "(never reported as infeasible)"
    )
    forces: list[list[float]] = Field(description="(n, 3) newtons: each contact's force")
    normal_forces: list[float] = Field(description="(n,) newtons, along the inward normal")
    torsion: list[float] = Field(description="(n,) newton metres: soft fingers' moments")
    objective: float | None
    objective_kind: Literal["max_normal", "sum", "norm2"]
    residual: Vec6 = Field(description="the equilibrium's error (the wrench when infeasible)")
    cone_margins: list[float] = Field(description="(n,) newtons: >= 0 inside the cone")
    wrench: Vec6 = Field(description="the external wrench about `center`")
    center: list[float] = Field(description="metres: the mesh's centre of mass")
    friction_model: Literal["coulomb", "linearized"]
    certificate: ForceCertificateOut | None = Field(description="when infeasible")
    backend: Literal["clarabel", "cvxpy"]
    message: str
    torques: list[float] | None = Field(
        default=None,
        description="(dof,) newton metres: the joint torques J^T f (with a hand only; the "
        "REST route takes no hand, so null)",
    )
    contacts: list[SnappedContactOut]
    payload: PayloadOut | None = Field(default=None, description="with `payload`")
    grip: GripOut | None = Field(default=None, description="with `grip`")


class PlanResponse(BaseModel):
    frame_id: Literal["object"]
    units: Literal["m"]
    friction_model: Literal["linearized", "coulomb"]
    torsional_friction: float
    fingers: int
    center_of_mass: list[float]
    torque_scale: float
    fixed_contacts: list[FixedContactOut]
    fixed_force_closure: bool
    candidates_tested: int
    feasible_count: int
    collision_free_count: int | None
    feasible: list[int] | None
    grasps: list[GraspOut]
    epsilon_hulls: int = Field(description="6D hulls the epsilon ranking computed")
    timings_ms: dict[str, float]
    warnings: list[str]
    heatmap: HeatmapOut | None = Field(default=None, description="with `return_heatmap`")


class ForceClosureResponse(HoldingOut):
    WHEN_ASKED: ClassVar[tuple[str, ...]] = (*HoldingOut.WHEN_ASKED, "motors_hold", "torques")

    friction_model: Literal["linearized", "coulomb"]
    torsional_friction: float
    force_closure: bool
    epsilon: float | None
    epsilon_upper: float | None
    margin: float
    certificate: CertificateOut | CoulombCertificateOut | None
    torque_scale: float
    collision_free: bool | None = Field(
        default=None,
        description="with a hand: no link but the touching fingertips is in the object or in "
        "another link; null without",
    )
    clearance: float | None = Field(
        default=None,
        description="with a hand: metres from the nearest link that does not touch to the "
        "object; null without",
    )
    motors_hold: bool | None = Field(
        default=None,
        description="with a hand and a load only: forces within the cones (and `max_force`) "
        "whose joint torques stay within the model's effort limits hold it; null when the "
        "program failed",
    )
    torques: dict[str, float] | None = Field(
        default=None,
        description="with a hand and a load held: the joint torques J^T f, N m, by joint name",
    )


class HandJointOut(BaseModel):
    name: str
    kind: Literal["revolute", "prismatic"]
    lower: float = Field(description="radians (metres for a prismatic joint)")
    upper: float = Field(description="radians (metres for a prismatic joint)")
    effort: float | None = Field(description="the model's effort limit (N m or N), if any")
    continuous: bool = Field(description="no limits in the file: [-pi, pi] is used")
    parent: str | None = Field(description="the joint it hangs from; null on the root")


class FingertipOut(BaseModel):
    link: str
    offset: list[float] = Field(description="(3,) the sphere's centre in the link's frame, m")
    radius: float = Field(description="metres")


class HandFingerOut(BaseModel):
    name: str = Field(description="what `hand.finger` and `hand.touching` take")
    joints: list[HandJointOut] = Field(description="its joints, from the palm out")
    tip: FingertipOut = Field(description="its fingertip contact sphere")


class HandLinkOut(BaseModel):
    name: str
    parent: str | None = Field(description="the link it hangs from; null for the root")
    joint: str | None = Field(description="the movable joint that carries it")
    shapes: list[Literal["box", "sphere", "cylinder", "capsule", "mesh"]]


class HandOut(BaseModel):
    """A hand model as the planner reads it (``planner.load_hand``)."""

    id: str
    name: str = Field(description="the model's name (URDF robot, MJCF model)")
    built_in: bool = Field(description="the demo hand: not stored, cannot be deleted")
    dof: int = Field(description="movable joints")
    palm: str = Field(description="the link the fingers branch from")
    fingers: list[HandFingerOut]
    joints: list[HandJointOut] = Field(description="every movable joint, parents first")
    links: list[HandLinkOut]


class HandEntry(BaseModel):
    """One hand of ``GET /v1/hands``."""

    id: str
    name: str
    dof: int
    fingers: list[str]
    built_in: bool


class HandList(BaseModel):
    hands: list[HandEntry]
    count: int
    durable: bool = Field(description="backed by the durable store (GRASP_STORE_DIR)")


class HandShapeOut(BaseModel):
    """One collision shape in the object frame: ``transform`` places the shape's own frame
    (cylinders and capsules along its z axis, centred at its origin)."""

    kind: Literal["box", "sphere", "cylinder", "capsule", "mesh"]
    transform: Annotated[
        list[Annotated[list[float], Field(min_length=4, max_length=4)]],
        Field(min_length=4, max_length=4, description="4 x 4, row-major, metres"),
    ]
    half_extents: list[float] | None = Field(default=None, description="box: (3,) metres")
    radius: float | None = Field(default=None, description="sphere, cylinder, capsule: metres")
    length: float | None = Field(
        default=None,
        description="cylinder: its height; capsule: its axis segment, caps excluded; metres",
    )
    vertices: list[list[float]] | None = Field(
        default=None, description="mesh: (V, 3) metres in the shape's frame"
    )
    faces: list[list[int]] | None = Field(default=None, description="mesh: (F, 3) indices")


class HandLinkShapesOut(BaseModel):
    link: str
    shapes: list[HandShapeOut]


class HandShapesOut(BaseModel):
    """Every link's collision shapes with the hand in the given pose, in the object frame."""

    id: str
    frame_id: Literal["object"]
    units: Literal["m"]
    links: list[HandLinkShapesOut]


class Problem(BaseModel):
    """RFC 9457 problem details (``application/problem+json``)."""

    type: str
    title: str
    status: int
    detail: str
    field: str | None = None
    errors: list[dict[str, object]] | None = None


class Health(BaseModel):
    status: str


#: what uploading the cube example answers (``UPLOAD_OBJ_EXAMPLE``, or its STL)
MESH_OUT_EXAMPLE: dict[str, Any] = {
    "id": "cc4765790235fa71a7311d5b0b551dfc",
    "vertices": 8,
    "faces": 12,
    "watertight": True,
    "volume": 0.0010000000000000002,
    "center_of_mass": [0.0, 0.0, 0.0],
    "extents": [0.1, 0.1, 0.1],
    "warnings": [],
}

#: what ``GET /v1/meshes`` answers after the cube example was uploaded (with a store)
MESH_LIST_EXAMPLE: dict[str, Any] = {
    "meshes": [
        {
            "id": "demo",
            "vertices": 1225,
            "faces": 2450,
            "bytes": None,
            "last_used": None,
            "built_in": True,
        },
        {
            "id": "cc4765790235fa71a7311d5b0b551dfc",
            "vertices": 8,
            "faces": 12,
            "bytes": 940,
            "last_used": 1765760400.0,
            "built_in": False,
        },
    ],
    "count": 2,
    "stored_bytes": 940,
    "max_bytes": 10737418240,
    "durable": True,
}
