"""The service's job table (:data:`JOBS`): the work done in the planning worker processes,
mesh parsing, planning, grasp evaluation and synthesis, and decoding large JSON bodies with the
request models.

Each job takes and returns plain picklable data (dicts of numbers, lists and numpy arrays). A
planner error raised in a job travels back as a :class:`service.runtime.workers.JobFailed`
(:func:`service.runtime.failures.typed`), and the caller rebuilds it as the planner's exception
(:func:`service.runtime.failures.rebuild`), which :mod:`service.problems` maps to its problem.
Each process keeps its last few meshes (as :class:`planner.MeshInfo`, with trimesh's caches and
the fcl BVH) by id, so repeated plans on one mesh do not rebuild them. Above the runtime, below
the faces: the HTTP layer and batch runs (which have their own table,
:data:`service.batch.worker.JOBS`) run these jobs.
"""

from __future__ import annotations

import json
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np
import trimesh
from pydantic import BaseModel, ValidationError

from planner import (
    Hand,
    HandPose,
    InputError,
    LimitError,
    MeshInfo,
    contact_forces,
    demo_hand,
    evaluate_grasp,
    grip_force,
    heatmap_document,
    load_hand,
    load_mesh,
    mesh_from_arrays,
    payload,
    posed_shapes,
    run_evaluation,
    run_synthesis,
    snap_contacts,
    warm_up,
)
from planner import run_plan as plan_of_params
from service.models import (
    ForceClosureRequest,
    ForcesParams,
    ForcesRequest,
    GraspsRequest,
    MeshArrays,
    PlanRequest,
)
from service.runtime.failures import typed

#: meshes kept per worker process
_KEEP = 8
_MESHES: OrderedDict[str, MeshInfo] = OrderedDict()
#: hands kept per worker process (reading a model with Pinocchio takes a while)
_KEEP_HANDS = 4
_HANDS: OrderedDict[str, Hand] = OrderedDict()
#: the id of the built-in demo hand (service.store.hands.DEMO_HAND_ID)
DEMO_HAND_ID = "demo-hand"


def _payload(info: MeshInfo) -> dict[str, Any]:
    return {
        "vertices": np.ascontiguousarray(info.mesh.vertices, dtype=np.float64),
        "faces": np.ascontiguousarray(info.mesh.faces, dtype=np.int64),
        "watertight": info.watertight,
        "winding_consistent": info.winding_consistent,
        "normals_fixed": info.normals_fixed,
        "volume": info.volume,
        "center_of_mass": np.asarray(info.center_of_mass, dtype=np.float64),
        "torque_scale": info.torque_scale,
        "extents": np.asarray(info.extents, dtype=np.float64),
        "warnings": list(info.warnings),
    }


def info_from_payload(data: dict[str, Any]) -> MeshInfo:
    """A MeshInfo from a cleaned mesh's payload, without cleaning it again."""
    mesh = trimesh.Trimesh(
        vertices=data["vertices"], faces=data["faces"], process=False, validate=False
    )
    return MeshInfo(
        mesh=mesh,
        watertight=bool(data["watertight"]),
        winding_consistent=bool(data["winding_consistent"]),
        normals_fixed=bool(data["normals_fixed"]),
        volume=data["volume"],
        center_of_mass=np.asarray(data["center_of_mass"]),
        torque_scale=float(data["torque_scale"]),
        extents=np.asarray(data["extents"]),
        warnings=tuple(data["warnings"]),
    )


def _mesh(mesh_id: str, data: dict[str, Any]) -> MeshInfo:
    info = _MESHES.get(mesh_id)
    if info is None:
        info = info_from_payload(data)
        _MESHES[mesh_id] = info
        while len(_MESHES) > _KEEP:
            _MESHES.popitem(last=False)
    else:
        _MESHES.move_to_end(mesh_id)
    return info


def parse_file(job: dict[str, Any]) -> dict[str, Any]:
    """Parse mesh bytes of an explicit format (``data``, ``format``, ``units``, ``max_faces``,
    optional ``field``).

    The planner names unparsable bytes ``source`` (its argument) and a refused whole mesh
    ``mesh``; over HTTP both are the field the bytes came in (``field``: ``mesh`` for a raw body
    or inline data, ``file`` for a multipart upload). Finer names (``mesh.faces``) stay.
    """
    try:
        info = load_mesh(
            job["data"], file_type=job["format"], units=job["units"], max_faces=job["max_faces"]
        )
    except LimitError:
        raise
    except InputError as exc:
        if exc.field not in ("source", "mesh"):
            raise
        raise InputError(job.get("field", "mesh"), exc.message) from None
    return _payload(info)


# -- hands -----------------------------------------------------------------------------------


def describe_hand(hand: Hand, hand_id: str) -> dict[str, Any]:
    """What ``GET /v1/hands/{id}`` answers (service.models.HandOut)."""
    names = hand.joint_names

    def joint(i: int) -> dict[str, Any]:
        j = hand.joints[i]
        return {
            "name": j.name,
            "kind": j.kind,
            "lower": float(j.lower),
            "upper": float(j.upper),
            "effort": None if j.effort is None else float(j.effort),
            "continuous": bool(j.continuous),
            "parent": None if j.parent < 0 else names[j.parent],
        }

    return {
        "id": hand_id,
        "name": hand.name,
        "built_in": hand_id == DEMO_HAND_ID,
        "dof": hand.dof,
        "palm": hand.palm,
        "fingers": [
            {
                "name": f.name,
                "joints": [joint(hand.joint_index(n)) for n in f.joints],
                "tip": {
                    "link": f.tip.link,
                    "offset": [float(x) for x in f.tip.offset],
                    "radius": float(f.tip.radius),
                },
            }
            for f in hand.fingers
        ],
        "joints": [joint(i) for i in range(hand.dof)],
        "links": [
            {
                "name": link.name,
                "parent": link.parent,
                "joint": None if link.joint < 0 else names[link.joint],
                "shapes": [s.kind for s in link.shapes],
            }
            for link in hand.links
        ],
    }


def _keep_hand(hand_id: str, hand: Hand) -> Hand:
    _HANDS[hand_id] = hand
    _HANDS.move_to_end(hand_id)
    while len(_HANDS) > _KEEP_HANDS:
        _HANDS.popitem(last=False)
    return hand


def hand_of(ref: dict[str, Any]) -> Hand:
    """The hand a job names (``id``, ``model``: its file in the hand store, None for the
    demo hand), from this process's cache or read again."""
    hand = _HANDS.get(ref["id"])
    if hand is not None:
        _HANDS.move_to_end(ref["id"])
        return hand
    loaded = demo_hand() if ref["model"] is None else load_hand(ref["model"])
    return _keep_hand(ref["id"], loaded)


def load_hand_model(job: dict[str, Any]) -> dict[str, Any]:
    """Read an uploaded model (``id``, ``model``: its path, ``folder``: the upload's folder)
    with Pinocchio; its description. The planner's errors keep their field, ``path`` (the
    file as a whole) becomes ``model``; the folder's absolute path is left out of messages."""
    try:
        hand = load_hand(job["model"])
    except InputError as exc:
        folder = str(job["folder"]).rstrip("/")
        message = exc.message.replace(folder + "/", "").replace(folder, "the model's folder")
        field = "model" if exc.field == "path" else exc.field
        raise InputError(field, message) from None
    _keep_hand(job["id"], hand)
    return describe_hand(hand, job["id"])


def describe_demo_hand(_: Any) -> dict[str, Any]:
    """The built-in demo hand's description."""
    return describe_hand(hand_of({"id": DEMO_HAND_ID, "model": None}), DEMO_HAND_ID)


def hand_pose(job: dict[str, Any], prefix: str = "") -> HandPose:
    """The :class:`planner.HandPose` of a job's ``hand`` (its ref: ``id``, ``model``),
    ``wrist``, ``joints`` and ``touching``; the planner's fields get ``prefix`` (``hand.``)
    unless they have it."""
    hand = hand_of(job["hand"])
    wrist = (tuple(job["wrist"]["position"]), tuple(job["wrist"]["quaternion"]))
    joints = dict(job.get("joints") or {})
    touching = None if job.get("touching") is None else tuple(job["touching"])
    unknown = [n for n in touching or () if n not in hand.finger_names]
    if unknown:
        raise InputError(
            prefix + "touching",
            f"expected fingers of {list(hand.finger_names)}; got {unknown[0]!r}",
        )
    try:
        return HandPose(hand, wrist, joints, touching)
    except InputError as exc:
        raise _prefixed(exc, prefix) from None


def _prefixed(exc: InputError, prefix: str) -> InputError:
    field = exc.field or ""
    if not prefix or field.startswith(prefix):
        return exc
    return InputError(prefix + (field or "hand").removeprefix("hand."), exc.message)


def _shape_doc(shape: Any, transform: Any) -> dict[str, Any]:
    doc: dict[str, Any] = {"kind": shape.kind, "transform": np.asarray(transform).tolist()}
    size = [float(x) for x in shape.size]
    if shape.kind == "box":
        doc["half_extents"] = size
    elif shape.kind == "sphere":
        doc["radius"] = size[0]
    elif shape.kind in ("cylinder", "capsule"):
        doc["radius"], doc["length"] = size
    else:
        doc["vertices"] = np.asarray(shape.vertices, dtype=float).tolist()
        doc["faces"] = np.asarray(shape.faces, dtype=np.int64).tolist()
    return doc


def hand_shapes(job: dict[str, Any]) -> dict[str, Any]:
    """``POST /v1/hands/{id}/shapes``: every link's collision shapes in the object frame
    (``hand``, ``wrist``, ``joints``; :func:`planner.posed_shapes`)."""
    pose = hand_pose(job)
    return {
        "id": job["hand"]["id"],
        "frame_id": "object",
        "units": "m",
        "links": [
            {"link": name, "shapes": [_shape_doc(s, m) for s, m in shapes]}
            for name, shapes in posed_shapes(pose)
        ],
    }


def parse_arrays(job: dict[str, Any]) -> dict[str, Any]:
    """Clean vertex and face arrays (``vertices``, ``faces``, ``units``, ``max_faces``)."""
    info = mesh_from_arrays(
        np.asarray(job["vertices"], dtype=np.float64),
        np.asarray(job["faces"], dtype=np.int64),
        units=job["units"],
        max_faces=job["max_faces"],
    )
    return _payload(info)


def run_plan(job: dict[str, Any]) -> dict[str, Any]:
    """``job``: ``mesh_id``, ``mesh`` (payload), ``params`` (a :class:`planner.PlanParams` built
    by the server from the request), ``threads``, ``return_feasible``, ``return_heatmap``, and
    with a hand ``hand`` (:func:`hand_pose`'s ``hand``, ``wrist``, ``joints``, ``touching``, and
    ``finger``). Returns the response document."""
    info = _mesh(job["mesh_id"], job["mesh"])
    threads = job.get("threads", 1)
    hand = job.get("hand")
    if hand is None:
        result = plan_of_params(info, job["params"], threads=threads)
    else:
        pose = hand_pose(hand, "hand.")
        try:
            result = plan_of_params(
                info, job["params"], hand=pose, hand_finger=hand["finger"], threads=threads
            )
        except InputError as exc:
            if exc.field in ("finger", "touching"):  # the hand's fields, as the request has them
                raise InputError("hand." + exc.field, exc.message) from None
            raise
    out = result.to_dict(include_feasible=bool(job.get("return_feasible")))
    if job.get("return_heatmap"):
        out["heatmap"] = heatmap_document(info, result)
    return out


def run_force_closure(job: dict[str, Any]) -> dict[str, Any]:
    """``job``: ``mesh_id``, ``mesh`` (payload), ``params`` (a :class:`planner.EvaluationParams`
    built by the server from a ForceClosureRequest)."""
    info = _mesh(job["mesh_id"], job["mesh"])
    hand = job.get("hand")
    if hand is None:
        return run_evaluation(info, job["params"]).to_dict()
    p = job["params"]
    evaluation = evaluate_grasp(
        info,
        hand=hand_pose(hand, "hand."),
        friction=p.friction,
        cone_edges=p.cone_edges,
        snap_tolerance=p.snap_tolerance,
        friction_model=p.friction_model,
        torsional_friction=p.torsional_friction,
        load=p.load,
        max_force=p.max_force,
    )
    return evaluation.to_dict()


def run_grasps(job: dict[str, Any]) -> dict[str, Any]:
    """``job``: ``mesh_id``, ``mesh`` (payload), ``params`` (the
    :class:`planner.SynthesisParams` the server built from a GraspsRequest, its
    ``time_budget_s`` already capped), ``threads``, and with a hand ``hand`` (the stored
    hand's ref: ``id``, ``model``). Returns the document of
    :meth:`planner.synthesis.SynthesisResult.to_dict`, or with a hand of
    :meth:`planner.HandSynthesisResult.to_dict`."""
    info = _mesh(job["mesh_id"], job["mesh"])
    threads = job.get("threads", 1)
    ref = job.get("hand")
    if ref is None:
        return run_synthesis(info, job["params"], threads=threads).to_dict()
    try:
        result = run_synthesis(info, job["params"], hand=hand_of(ref), threads=threads)
    except InputError as exc:
        if exc.field == "hand":  # (the model itself, as the request names it)
            raise InputError("hand.id", exc.message) from None
        raise
    return result.to_dict()


def forces_document(info: MeshInfo, params: ForcesParams) -> dict[str, Any]:
    """The document of ``POST /v1/forces`` (and of ``grasp-planner forces --json``): the
    contacts snapped to ``info``'s surface, :func:`planner.contact_forces` there about the
    mesh's centre of mass (its ``to_dict``), the snapped ``contacts``, and ``payload`` /
    ``grip`` (:func:`planner.payload`, :func:`planner.grip_force`, their ``to_dict``) when
    asked, else None. Errors are the planner's InputErrors, named as the request names them
    (``contacts[1]``, ``load.mass_kg``, ``max_force[0]``, ``grip``)."""
    snapped = snap_contacts(info, params.contacts, min_contacts=1)
    points = np.array([c.position for c in snapped])
    normals = np.array([c.normal for c in snapped])
    physics: dict[str, Any] = {
        "friction": params.friction,
        "friction_model": params.friction_model,
        "cone_edges": params.cone_edges,
        "torsional_friction": params.torsional_friction,
        "center": info.center_of_mass,
    }
    held = contact_forces(
        points,
        normals,
        wrench=params.wrench,
        load=params.load,
        max_force=params.max_force,
        objective=params.objective,
        **physics,
    )
    doc = held.to_dict()
    doc["contacts"] = [
        {
            "position": c.position.tolist(),
            "normal": c.normal.tolist(),
            "distance_moved": c.distance_moved,
        }
        for c in snapped
    ]
    doc["payload"] = doc["grip"] = None
    if params.payload:
        g = 9.81 if params.load is None else float(np.linalg.norm(params.load.gravity))
        try:
            most = payload(
                points,
                normals,
                max_force=params.max_force,
                directions=params.directions,
                gravity=g,
                **physics,
            )
        except InputError as exc:
            if exc.field == "gravity":  # (the load's, as the request has it)
                raise InputError("load.gravity", exc.message) from None
            raise
        doc["payload"] = most.to_dict()
    if params.grip:
        if params.load is None:
            raise InputError("grip", "expected a load to hold (the grip force holds a mass)")
        grip = grip_force(
            points, normals, load=params.load, directions=params.directions, **physics
        )
        doc["grip"] = grip.to_dict()
    return doc


def run_forces(job: dict[str, Any]) -> dict[str, Any]:
    """``job``: ``mesh_id``, ``mesh`` (payload), ``params`` (a :class:`ForcesParams` built by
    the server from a ForcesRequest). Returns :func:`forces_document`."""
    return forces_document(_mesh(job["mesh_id"], job["mesh"]), job["params"])


def forces_job(request: ForcesRequest, mesh_id: str, mesh: dict[str, Any]) -> dict[str, Any]:
    """The ``forces`` job of a validated request on a stored mesh (its id and payload)."""
    return {"mesh_id": mesh_id, "mesh": mesh, "params": request.to_params()}


def _hand_job(request: PlanRequest | ForceClosureRequest, ref: dict[str, Any] | None) -> Any:
    """A request's ``hand`` for a job (:func:`hand_pose`), with the stored hand's ``ref``."""
    hand = request.hand
    if hand is None or ref is None:
        return None
    return {
        "hand": ref,
        "wrist": hand.wrist.model_dump(),
        "joints": dict(hand.joints),
        "touching": hand.touching,
        "finger": hand.finger,
    }


def plan_job(
    request: PlanRequest,
    mesh_id: str,
    mesh: dict[str, Any],
    threads: int,
    hand: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The ``plan`` job of a validated request on a stored mesh (its id and payload): the
    request as :class:`planner.pipeline.params.PlanParams` and its output options; with a
    hand, ``hand`` is the stored hand's ref (``id``, ``model``). An obstacle the planner
    refuses is an InputError naming it."""
    return {
        "mesh_id": mesh_id,
        "mesh": mesh,
        "params": request.to_params(),
        "threads": threads,
        "return_feasible": request.return_feasible,
        "return_heatmap": request.return_heatmap,
        "hand": _hand_job(request, hand),
    }


def grasps_job(
    request: GraspsRequest,
    mesh_id: str,
    mesh: dict[str, Any],
    threads: int,
    hand: dict[str, Any] | None = None,
    hand_fingers: int | None = None,
) -> dict[str, Any]:
    """The ``grasps`` job of a validated request on a stored mesh (its id and payload): the
    request as a :class:`planner.SynthesisParams`; with a hand, ``hand`` is the stored hand's
    ref (``id``, ``model``) and ``hand_fingers`` its number of fingers (``fingers`` when the
    request leaves it out). An obstacle the planner refuses is an InputError naming it."""
    return {
        "mesh_id": mesh_id,
        "mesh": mesh,
        "params": request.to_params(hand_fingers),
        "threads": threads,
        "hand": hand,
    }


def force_closure_job(
    request: ForceClosureRequest,
    mesh_id: str,
    mesh: dict[str, Any],
    hand: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The ``force_closure`` job of a validated request on a stored mesh (its id and payload):
    the request as a :class:`planner.EvaluationParams`; with a hand, ``hand`` is the stored
    hand's ref."""
    return {
        "mesh_id": mesh_id,
        "mesh": mesh,
        "params": request.to_params(),
        "hand": _hand_job(request, hand),
    }


#: the request models whose large JSON bodies a worker may decode (service/http/bodies.py), by name
BODY_MODELS: dict[str, type[BaseModel]] = {
    m.__name__: m for m in (PlanRequest, ForceClosureRequest, GraspsRequest, ForcesRequest)
}


def decode_body(job: dict[str, Any]) -> dict[str, Any]:
    """Decode and validate a large JSON body (``body``, bytes) as the request model named
    ``model`` (a key of :data:`BODY_MODELS`), here rather than in the server, where decoding
    a million inline vertices would hold the GIL, and so the event loop, for seconds. Returns
    ``request`` (the model, its inline mesh arrays as numpy arrays: they travel back as one
    buffer each), or ``json_error`` (``msg``, ``pos``), or ``errors`` (pydantic's ``loc``,
    ``msg``, ``type``)."""
    model = BODY_MODELS[job["model"]]
    try:
        value = json.loads(job["body"])
    except json.JSONDecodeError as exc:
        return {"json_error": {"msg": exc.msg, "pos": exc.pos}}
    except UnicodeDecodeError as exc:
        return {"json_error": {"msg": str(exc), "pos": 0}}
    try:
        request = model.model_validate(value)
    except ValidationError as exc:
        errors = exc.errors(include_url=False, include_input=False, include_context=False)
        return {"errors": [{"loc": e["loc"], "msg": e["msg"], "type": e["type"]} for e in errors]}
    mesh = getattr(request, "mesh", None)
    if isinstance(mesh, MeshArrays):  # (checked above: the arrays are the validated lists)
        # numpy arrays in place of the validated lists (the resolver takes either)
        fields: dict[str, Any] = {
            "vertices": np.asarray(mesh.vertices, dtype=np.float64),
            "faces": np.asarray(mesh.faces, dtype=np.int64),
            "units": mesh.units,
        }
        arrays = MeshArrays.model_construct(**fields)
        request = request.model_copy(update={"mesh": arrays})
    return {"request": request}


def _start(_: Any) -> None:
    """The workers' start hook: the planner's compiled kernels (a no-op when inherited from
    the fork server, which imported :mod:`service.runtime.warmup`)."""
    warm_up()


#: the production job table (``service.jobs:JOBS``, the pool's default)
JOBS: dict[str, Callable[[Any], Any]] = {
    "__start__": _start,
    **{
        name: typed(job)
        for name, job in (
            ("decode_body", decode_body),
            ("parse_file", parse_file),
            ("parse_arrays", parse_arrays),
            ("plan", run_plan),
            ("force_closure", run_force_closure),
            ("grasps", run_grasps),
            ("forces", run_forces),
            ("load_hand", load_hand_model),
            ("demo_hand", describe_demo_hand),
            ("hand_shapes", hand_shapes),
        )
    },
}
