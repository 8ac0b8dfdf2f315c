"""Work done in the planning worker processes: mesh parsing, planning, grasp evaluation and
synthesis.

Each job takes and returns plain picklable data (dicts of numbers, lists and numpy arrays). A
planner error is raised as is and reported by :mod:`service.workers` as a typed error dict.
Each process keeps its last few meshes (as :class:`planner.mesh.MeshInfo`, with trimesh's caches
and the fcl BVH) by id, so repeated plans on one mesh do not rebuild them.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import numpy as np
import trimesh

from planner.collision import Box, FingerModel, Plane
from planner.errors import InputError, LimitError
from planner.export import heatmap_document
from planner.grasp import evaluate_grasp
from planner.mesh import MeshInfo, load_mesh, mesh_from_arrays
from planner.plan import Contact, plan
from planner.synthesis import synthesize

#: meshes kept per worker process
_KEEP = 8
_MESHES: OrderedDict[str, MeshInfo] = OrderedDict()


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


def parse_arrays(job: dict[str, Any]) -> dict[str, Any]:
    """Clean vertex and face arrays (``vertices``, ``faces``, ``units``, ``max_faces``)."""
    info = mesh_from_arrays(
        np.asarray(job["vertices"], dtype=np.float64),
        np.asarray(job["faces"], dtype=np.int64),
        units=job["units"],
        max_faces=job["max_faces"],
    )
    return _payload(info)


def _contacts(items: list[dict[str, Any]]) -> list[Contact]:
    return [Contact(position=c["position"], normal=c.get("normal")) for c in items]


def run_plan(job: dict[str, Any]) -> dict[str, Any]:
    """``job``: ``mesh_id``, ``mesh`` (payload), ``request`` (a validated PlanRequest dict),
    ``threads``. Returns the response document."""
    info = _mesh(job["mesh_id"], job["mesh"])
    req = job["request"]
    finger = None
    if req.get("finger") is not None:
        f = req["finger"]
        finger = FingerModel(radius=f["radius"], length=f["length"], clearance=f["clearance"])
    obstacles: list[Plane | Box] = []
    for i, o in enumerate(req.get("obstacles", [])):
        try:
            if o["type"] == "plane":
                obstacles.append(Plane(o["point"], o["normal"]))
            else:
                obstacles.append(Box(o["center"], o["extents"]))
        except InputError as exc:  # "plane.normal" -> "obstacles[1].normal"
            attr = exc.field.split(".", 1)[-1]
            raise InputError(f"obstacles[{i}].{attr}", exc.message) from None
    result = plan(
        info,
        _contacts(req["contacts"]),
        friction=req["friction"],
        cone_edges=req["cone_edges"],
        method=req["method"],
        bases=req["bases"]["count"],
        selection=req["bases"]["selection"],
        candidates=req["candidates"]["source"],
        samples=req["candidates"]["count"],
        seed=req["candidates"]["seed"],
        finger=finger,
        obstacles=obstacles,
        top_k=req["top_k"],
        rank_by=req["rank_by"],
        threads=job.get("threads", 1),
    )
    out = result.to_dict(include_feasible=bool(req.get("return_feasible")))
    if req.get("return_heatmap"):
        out["heatmap"] = heatmap_document(info, result)
    return out


def run_force_closure(job: dict[str, Any]) -> dict[str, Any]:
    """``job``: ``mesh_id``, ``mesh`` (payload), ``request`` (a ForceClosureRequest dict)."""
    info = _mesh(job["mesh_id"], job["mesh"])
    req = job["request"]
    out = evaluate_grasp(
        info, _contacts(req["contacts"]), friction=req["friction"], cone_edges=req["cone_edges"]
    )
    return out.to_dict()


def run_grasps(job: dict[str, Any]) -> dict[str, Any]:
    """``job``: ``mesh_id``, ``mesh`` (payload), ``request`` (a validated GraspsRequest dict,
    its ``time_budget_s`` already capped by the service), ``threads``. Returns the document of
    :meth:`planner.synthesis.SynthesisResult.to_dict`."""
    info = _mesh(job["mesh_id"], job["mesh"])
    req = job["request"]
    finger = None
    if req.get("finger") is not None:
        f = req["finger"]
        finger = FingerModel(radius=f["radius"], length=f["length"], clearance=f["clearance"])
    obstacles: list[Plane | Box] = []
    for i, o in enumerate(req.get("obstacles", [])):
        try:
            if o["type"] == "plane":
                obstacles.append(Plane(o["point"], o["normal"]))
            else:
                obstacles.append(Box(o["center"], o["extents"]))
        except InputError as exc:  # "plane.normal" -> "obstacles[1].normal"
            attr = exc.field.split(".", 1)[-1]
            raise InputError(f"obstacles[{i}].{attr}", exc.message) from None
    result = synthesize(
        info,
        fingers=req["fingers"],
        count=req["count"],
        friction=req["friction"],
        cone_edges=req["cone_edges"],
        friction_model=req["friction_model"],
        torsional_friction=req["torsional_friction"],
        finger=finger,
        obstacles=obstacles,
        candidates=req["candidates"]["source"],
        samples=req["candidates"]["count"],
        min_separation=req["min_separation"],
        strategy=req["strategy"],
        attempts=req["attempts"],
        seed=req["seed"],
        time_budget_s=req["time_budget_s"],
        threads=job.get("threads", 1),
    )
    return result.to_dict()


def sleep(job: dict[str, Any]) -> dict[str, Any]:
    """Sleep ``seconds`` (for tests of deadlines and worker replacement)."""
    import time

    time.sleep(float(job["seconds"]))
    return {"slept": float(job["seconds"])}


def allocate(job: dict[str, Any]) -> dict[str, Any]:
    """Allocate and touch ``bytes`` bytes (for tests of the workers' memory limit)."""
    block = np.ones(int(job["bytes"]), dtype=np.uint8)
    return {"allocated": int(block.sum())}


def pid(job: dict[str, Any]) -> dict[str, Any]:
    """The worker's process id (for tests)."""
    import os

    return {"pid": os.getpid()}


def batch(job: dict[str, Any]) -> dict[str, Any]:
    """One job of ``grasp-planner batch`` (:func:`service.batch_run.execute`)."""
    from service.batch_run import execute

    return execute(job)


JOBS = {
    "batch": batch,
    "parse_file": parse_file,
    "parse_arrays": parse_arrays,
    "plan": run_plan,
    "force_closure": run_force_closure,
    "grasps": run_grasps,
    "sleep": sleep,
    "pid": pid,
    "allocate": allocate,
}
