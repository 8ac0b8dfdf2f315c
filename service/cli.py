"""Command-line face of the planner: ``grasp-planner plan``, ``demo``, ``synthesize``, ``forces``,
``serve``.

Like the HTTP layer, it only converts arguments to planner calls and results to text or JSON
(the same documents as the REST API: :meth:`planner.pipeline.plan.PlanResult.to_dict`,
:meth:`planner.synthesis.SynthesisResult.to_dict`, :func:`service.jobs.forces_document`).
"""

from __future__ import annotations

import argparse
import io
import json
import math
import os
import sys
import urllib.error
import urllib.parse
import urllib.request
import webbrowser
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from planner import (
    DEMO_CONTACT_VERTICES,
    DEMO_FINGER,
    FINGER_DEFAULTS,
    PLAN_DEFAULTS,
    SYNTHESIS_DEFAULTS,
    Contact,
    FingerModel,
    Hand,
    HandPose,
    HandSynthesisResult,
    InputError,
    Load,
    MeshInfo,
    Plane,
    PlannerError,
    PlanParams,
    PlanResult,
    SynthesisParams,
    SynthesisResult,
    export_heatmap,
    heatmap_document,
    load_hand,
    load_mesh,
    mesh_from_arrays,
    run_plan,
    run_synthesis,
    torus1225,
)
from service.jobs import forces_document
from service.models import ForcesParams

#: options whose value may start with a minus sign (a coordinate)
_VALUE_OPTIONS = ("--contact", "--table", "--wrist", "--gravity", "--wrench")


def _join_values(argv: Sequence[str]) -> list[str]:
    """``--contact -0.02,0.01,0.03`` -> ``--contact=-0.02,0.01,0.03``.

    argparse takes a token starting with ``-`` for an option unless it looks like one negative
    number, which a comma-separated triple does not.
    """
    out: list[str] = []
    it = iter(range(len(argv)))
    for i in it:
        token = argv[i]
        if token in _VALUE_OPTIONS and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            nxt = argv[i + 1]
            if len(nxt) > 1 and (nxt[1].isdigit() or nxt[1] == "."):
                out.append(f"{token}={nxt}")
                next(it, None)
                continue
        out.append(token)
    return out


def _contact(text: str) -> Contact:
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected X,Y,Z or X,Y,Z,NX,NY,NZ (numbers, metres); got {text!r}"
        ) from None
    if len(values) not in (3, 6):
        raise argparse.ArgumentTypeError(
            f"expected 3 numbers (position) or 6 (position and normal); got {len(values)} in "
            f"{text!r}"
        )
    if not all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f"expected finite numbers; got {text!r}")
    return Contact(position=values[:3], normal=values[3:] if len(values) == 6 else None)


def _wrist(text: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    try:
        values = [float(p) for p in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 7 or not all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(
            f"expected X,Y,Z,QW,QX,QY,QZ (metres; a quaternion w x y z); got {text!r}"
        )
    return tuple(values[:3]), tuple(values[3:])


def _load(mass: float | None) -> Load | None:
    """``--mass KG``: a load under the default gravity (-z), at the centre of mass."""
    return None if mass is None else Load(mass)


def _force_options(p: argparse.ArgumentParser, ranked: str) -> None:
    """``--mass`` and ``--max-force`` (grip force and payload per grasp)."""
    p.add_argument(
        "--mass",
        type=float,
        default=None,
        metavar="KG",
        help="a load under gravity -z: each grasp reports its grip force (N)",
    )
    p.add_argument(
        "--max-force",
        type=_max_force,
        default=None,
        metavar="N[,N...]",
        help="each finger's largest normal force (newtons; one, or one per contact): each "
        f"grasp reports its payload (kg); needed by --rank-by payload ({ranked})",
    )


def _joint_values(text: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        name, eq, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            eq = ""
        if not eq or not name.strip():
            raise argparse.ArgumentTypeError(
                f"expected NAME=VALUE[,NAME=VALUE...] (radians); got {item!r}"
            )
    return out


def _progress(quiet: bool) -> Any:
    if quiet:
        return None

    def report(stage: str, elapsed_ms: float) -> None:
        print(f"[plan] {stage:<14} {elapsed_ms:9.1f} ms", file=sys.stderr, flush=True)

    return report


def _print_table(result: PlanResult, name: str) -> None:
    kind = "vertex" if result.candidate_source == "vertices" else "sample"
    print(
        f"{name}: {result.candidates_tested} candidates ({result.candidate_source}) tested, "
        f"{len(result.fixed_contacts)} fixed contacts (n = {len(result.fixed_contacts) + 1})"
    )
    for i, c in enumerate(result.fixed_contacts):
        p, n = c.position, c.normal
        print(
            f"  contact {i}: ({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) normal ({n[0]:.3f}, {n[1]:.3f}, "
            f"{n[2]:.3f}), moved {c.distance_moved * 1e3:.3f} mm"
        )
    print(f"fixed contacts already force closure: {result.fixed_force_closure}")
    free = (
        ""
        if result.collision_free_count is None
        else f", {result.collision_free_count} collision-free"
    )
    model = result.friction_model
    if result.torsional_friction > 0:
        model += f", soft fingers gamma {result.torsional_friction:g} m"
    print(
        f"force closure: {result.feasible_count}{free} ({result.method}, {model}, friction "
        f"{result.friction:g}, {result.cone_edges} cone edges, torque scale "
        f"{result.torque_scale:.4f} m, {result.timings_ms['total']:.1f} ms)"
    )
    for w in result.warnings:
        print(f"warning: {w}")
    if not result.grasps:
        print("no grasp to rank")
        return
    print(
        f"{'rank':>4} {kind:>7} {'x':>8} {'y':>8} {'z':>8} {'epsilon':>8} {'margin':>8} "
        f"{'min_mu':>7} {'robust_mm':>9} {'clear_mm':>8}"
    )
    for g in result.grasps:
        x, y, z = g.position
        robust = "inf" if not np.isfinite(g.robustness) else f"{g.robustness * 1e3:.2f}"
        if g.clearance is None:
            clear = "-"
        else:
            clear = "inf" if not np.isfinite(g.clearance) else f"{g.clearance * 1e3:.2f}"
        print(
            f"{g.rank:>4} {g.candidate:>7} {x:8.4f} {y:8.4f} {z:8.4f} {g.epsilon:8.5f} "
            f"{g.margin:8.5f} {g.min_friction:7.4f} {robust:>9} {clear:>8}"
        )
        if g.joints is not None:
            print("     joints " + ", ".join(f"{k}={v:.4f}" for k, v in g.joints.items()))
        _print_holding(g)


def _print_holding(g: Any) -> None:
    """A grasp's grip force and payload, when asked (``--mass``, ``--max-force``)."""
    parts = []
    if g.grip_force is not None:
        grip = g.grip_force
        parts.append(f"grip force {grip:.3f} N" if np.isfinite(grip) else "grip force -")
    if g.payload is not None:
        mass, d = g.payload, g.payload_direction
        worst = "" if d is None else f" (worst gravity {d[0]:.3f},{d[1]:.3f},{d[2]:.3f})"
        parts.append(f"payload {mass:.4f} kg{worst}" if np.isfinite(mass) else "payload -")
    if parts:
        print("     " + ", ".join(parts))


#: where ``--viewer`` and ``--open`` look without a URL (``make run``'s address)
DEFAULT_SERVICE = "http://127.0.0.1:8000"


def _upload(base: str, path: str, units: str) -> str:
    """Upload a mesh file to the service at ``base``; its id. A service with tokens takes the
    read-write token in ``GRASP_TOKEN``."""
    data = Path(path).read_bytes()
    fmt = Path(path).suffix.lstrip(".").lower()
    query = urllib.parse.urlencode({"format": fmt, "units": units})
    doc = _post(f"{base}/v1/meshes?{query}", data, "application/octet-stream", "mesh")
    return str(doc["id"])


def _upload_hand(base: str, pose: HandPose) -> str:
    """Upload ``pose``'s hand model to the service at ``base``; its id. A model with mesh
    files goes as a zip of its folder (``?model=`` names the file in it), one without as the
    file itself."""
    model = Path(pose.hand.source)
    meshes = any(s.kind == "mesh" for link in pose.hand.links for s in link.shapes)
    query, data, kind = "", model.read_bytes(), "application/xml"
    if meshes:
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as zf:
            for file in sorted(model.parent.rglob("*")):
                if file.is_file() and not file.is_symlink():
                    zf.write(file, file.relative_to(model.parent).as_posix())
        query = "?" + urllib.parse.urlencode({"model": model.name})
        data, kind = buffer.getvalue(), "application/zip"
    doc = _post(f"{base}/v1/hands{query}", data, kind, "hand")
    return str(doc["id"])


def _post(url: str, data: bytes, content_type: str, what: str) -> dict[str, Any]:
    """POST ``data`` to the service; its JSON answer. A service with tokens takes the
    read-write token in ``GRASP_TOKEN``; a refusal is an InputError on ``viewer``."""
    headers = {"content-type": content_type}
    token = os.environ.get("GRASP_TOKEN", "").strip()
    if token:
        headers["authorization"] = f"Bearer {token}"
    request = urllib.request.Request(url, data=data, headers=headers, method="POST")
    base = url.split("/v1/")[0]
    try:
        with urllib.request.urlopen(request, timeout=120) as response:
            out: dict[str, Any] = json.loads(response.read())
            return out
    except urllib.error.HTTPError as exc:
        try:
            detail = json.loads(exc.read()).get("detail", exc.reason)
        except ValueError:
            detail = exc.reason
        if exc.code == 401:
            detail += " (put a read-write token in GRASP_TOKEN)"
        raise InputError("viewer", f"the service at {base} refused the {what}: {detail}") from None
    except (urllib.error.URLError, OSError) as exc:
        raise InputError("viewer", f"cannot reach the service at {base}: {exc}") from None


def _viewer_link(
    args: argparse.Namespace,
    mesh_id: str,
    contacts: list[Contact],
    hand: tuple[str, HandPose] | None = None,
) -> str:
    """The viewer's address that replans this plan on the service (``/viewer?mesh=...``;
    ``hand``: the service's id of the hand and its pose, ``&hand=...``)."""
    from service.http.viewer import viewer_query

    doc: dict[str, Any] = {
        "mesh": {"id": mesh_id},
        "contacts": [
            {
                "position": [float(x) for x in c.position],
                "normal": None if c.normal is None else [float(x) for x in c.normal],
            }
            for c in contacts
        ],
        "friction": args.friction,
        "cone_edges": args.cone_edges,
        "friction_model": args.friction_model,
        "torsional_friction": args.torsional_friction,
        "top_k": args.top,
        "method": args.method,
        "rank_by": args.rank_by,
        "candidates": {"source": args.candidates, "count": args.samples, "seed": args.seed},
        "obstacles": []
        if args.table is None
        else [{"type": "plane", "point": [0.0, 0.0, args.table], "normal": [0.0, 0.0, 1.0]}],
    }
    if args.mass is not None:
        doc["load"] = {"mass_kg": args.mass}
    if args.max_force is not None:
        doc["max_force"] = args.max_force
    if args.finger_radius is not None:
        doc["finger"] = {
            "radius": args.finger_radius,
            "length": args.finger_length,
            "clearance": args.clearance,
        }
    if hand is not None:
        position, quaternion = hand[1].wrist
        doc["hand"] = {
            "id": hand[0],
            "wrist": {"position": position, "quaternion": quaternion},
            "joints": dict(hand[1].joints),
            "finger": args.finger,
        }
    return f"{args.viewer.rstrip('/')}/viewer?{viewer_query(doc)}"


def _show(
    args: argparse.Namespace,
    mesh_id: str | None,
    contacts: list[Contact],
    pose: HandPose | None = None,
) -> None:
    """``--viewer`` / ``--open``: print (and open) the viewer link of this plan (with ``pose``,
    of the hand's plan: the hand is uploaded too)."""
    if args.viewer is None and not args.open:
        return
    args.viewer = (args.viewer or DEFAULT_SERVICE).rstrip("/")
    if mesh_id is None:
        mesh_id = _upload(args.viewer, args.mesh, args.units)
    hand = None if pose is None else (_upload_hand(args.viewer, pose), pose)
    link = _viewer_link(args, mesh_id, contacts, hand)
    print(f"[plan] viewer: {link}", file=sys.stderr, flush=True)
    if args.open:
        webbrowser.open(link)


def params_from_args(args: argparse.Namespace, contacts: list[Contact]) -> PlanParams:
    """The plan request the command line describes (its mapping is :data:`CLI_FIELDS`; a
    ``--table Z`` is the plane z = Z with normal +z)."""
    finger = None
    if args.finger_radius is not None:
        finger = FingerModel(
            radius=args.finger_radius, length=args.finger_length, clearance=args.clearance
        )
    obstacles = () if args.table is None else (Plane([0.0, 0.0, args.table], [0.0, 0.0, 1.0]),)
    return PlanParams(
        contacts=tuple(contacts),
        friction=args.friction,
        cone_edges=args.cone_edges,
        method=args.method,
        bases=args.bases,
        selection=args.selection,
        candidates=args.candidates,
        samples=args.samples,
        seed=args.seed,
        finger=finger,
        obstacles=obstacles,
        top_k=args.top,
        rank_by=args.rank_by,
        snap_tolerance=args.snap_tolerance,
        friction_model=args.friction_model,
        torsional_friction=args.torsional_friction,
        load=_load(args.mass),
        max_force=args.max_force,
    )


#: PlanParams field <- the argparse destinations that give it
CLI_FIELDS: dict[str, tuple[str, ...]] = {
    "contacts": ("contact",),
    "friction": ("friction",),
    "cone_edges": ("cone_edges",),
    "method": ("method",),
    "bases": ("bases",),
    "selection": ("selection",),
    "candidates": ("candidates",),
    "samples": ("samples",),
    "seed": ("seed",),
    "finger": ("finger_radius", "finger_length", "clearance"),
    "obstacles": ("table",),
    "top_k": ("top",),
    "rank_by": ("rank_by",),
    "snap_tolerance": ("snap_tolerance",),
    "friction_model": ("friction_model",),
    "torsional_friction": ("torsional_friction",),
    "load": ("mass",),
    "max_force": ("max_force",),
}


def _run(args: argparse.Namespace, mesh: MeshInfo, contacts: list[Contact], name: str) -> int:
    result = run_plan(mesh, params_from_args(args, contacts), progress=_progress(args.quiet))
    return _output(args, mesh, result, name)


def _output(args: argparse.Namespace, mesh: MeshInfo, result: PlanResult, name: str) -> int:
    if args.export:
        path = export_heatmap(args.export, mesh, result)
        print(f"[plan] heatmap written to {path}", file=sys.stderr)
    if args.json:
        doc = result.to_dict(include_feasible=args.feasible)
        doc["heatmap"] = heatmap_document(mesh, result) if args.heatmap else None
        print(json.dumps(doc, allow_nan=False))
    else:
        _print_table(result, name)
    return 0


def _hand_pose(args: argparse.Namespace) -> HandPose:
    """The hand of ``--hand``, ``--wrist``, ``--joints`` and ``--touching``."""
    if args.contact:
        raise InputError("contact", "with --hand the placed fingertips are the fixed contacts")
    hand = load_hand(args.hand, srdf=args.srdf)
    if args.finger is None:
        raise InputError("finger", f"expected --finger NAME with --hand: {list(hand.finger_names)}")
    if args.wrist is None:
        raise InputError("wrist", "expected --wrist X,Y,Z,QW,QX,QY,QZ with --hand")
    joints = {k: v for group in args.joints for k, v in group.items()}
    touching = None if args.touching is None else tuple(args.touching.split(","))
    return HandPose(hand, args.wrist, joints, touching=touching)


def _hand_plan(args: argparse.Namespace, mesh: MeshInfo) -> int:
    pose = _hand_pose(args)
    if (args.viewer is not None or args.open) and (args.srdf or pose.touching):
        option = "--srdf" if args.srdf else "--touching"
        raise InputError(
            "viewer", f"the viewer's hand panel takes no {option}: drop it or --viewer/--open"
        )
    params = params_from_args(args, [])
    progress = _progress(args.quiet)
    result = run_plan(mesh, params, hand=pose, hand_finger=args.finger, progress=progress)
    code = _output(args, mesh, result, str(args.mesh))
    _show(args, None, [], pose)
    return code


def _plan(args: argparse.Namespace) -> int:
    mesh = load_mesh(args.mesh, units=args.units)
    if args.hand is not None:
        return _hand_plan(args, mesh)
    if args.finger is not None:
        raise InputError("finger", "--finger names a finger of --hand; give --hand too")
    try:
        if len(args.contact) < 3:
            raise InputError(
                "contacts", f"expected at least 3 --contact options; got {len(args.contact)}"
            )
        code = _run(args, mesh, args.contact, str(args.mesh))
    except PlannerError:
        # the plan's warnings are not printed when it fails, but the mesh's may explain why
        # (wrong units put every contact off the surface)
        for w in mesh.warnings:
            print(f"grasp-planner: mesh warning: {w}", file=sys.stderr)
        raise
    _show(args, None, args.contact)
    return code


def _demo(args: argparse.Namespace) -> int:
    torus = torus1225()
    mesh = mesh_from_arrays(np.asarray(torus.vertices), np.asarray(torus.faces))
    vertices = np.asarray(mesh.mesh.vertices)
    contacts = [Contact(position=vertices[i]) for i in DEMO_CONTACT_VERTICES]
    if args.finger_radius is None:
        args.finger_radius, args.finger_length, args.clearance = DEMO_FINGER
    if args.table is None:
        args.table = float(vertices[:, 2].min())
    code = _run(args, mesh, contacts, "torus1225 (demo)")
    _show(args, "demo", contacts)
    return code


def synthesis_params_from_args(
    args: argparse.Namespace, hand: Hand | None = None
) -> SynthesisParams:
    """The synthesis request the command line describes (its mapping is
    :data:`SYNTHESIS_CLI_FIELDS`; a ``--table Z`` is the plane z = Z with normal +z; without
    ``--fingers``, the fingers of ``hand`` when given, else the default)."""
    finger = None
    if args.finger_radius is not None:
        finger = FingerModel(
            radius=args.finger_radius, length=args.finger_length, clearance=args.clearance
        )
    obstacles = () if args.table is None else (Plane([0.0, 0.0, args.table], [0.0, 0.0, 1.0]),)
    fingers = args.fingers
    if fingers is None:
        fingers = len(hand.fingers) if hand is not None else SYNTHESIS_DEFAULTS["fingers"]
    return SynthesisParams(
        fingers=fingers,
        count=args.count,
        friction=args.friction,
        cone_edges=args.cone_edges,
        friction_model=args.friction_model,
        torsional_friction=args.torsional_friction,
        finger=finger,
        obstacles=obstacles,
        candidates=args.candidates,
        samples=args.samples,
        min_separation=args.min_separation,
        strategy=args.strategy,
        attempts=args.attempts,
        seed=args.seed,
        time_budget_s=args.time_budget,
        rank_by=args.rank_by,
        load=_load(args.mass),
        max_force=args.max_force,
    )


#: SynthesisParams field <- the argparse destinations of ``synthesize`` that give it
SYNTHESIS_CLI_FIELDS: dict[str, tuple[str, ...]] = {
    "fingers": ("fingers",),
    "count": ("count",),
    "friction": ("friction",),
    "cone_edges": ("cone_edges",),
    "friction_model": ("friction_model",),
    "torsional_friction": ("torsional_friction",),
    "finger": ("finger_radius", "finger_length", "clearance"),
    "obstacles": ("table",),
    "candidates": ("candidates",),
    "samples": ("samples",),
    "min_separation": ("min_separation",),
    "strategy": ("strategy",),
    "attempts": ("attempts",),
    "seed": ("seed",),
    "time_budget_s": ("time_budget",),
    "rank_by": ("rank_by",),
    "load": ("mass",),
    "max_force": ("max_force",),
}


def _synthesize(args: argparse.Namespace) -> int:
    mesh = load_mesh(args.mesh, units=args.units)
    hand = None if args.hand is None else load_hand(args.hand, srdf=args.srdf)
    if hand is None and args.srdf is not None:
        raise InputError("srdf", "an SRDF needs a hand model: --hand MODEL")
    params = synthesis_params_from_args(args, hand)
    progress = None
    if not args.quiet:

        def progress(stage: str, elapsed_ms: float) -> None:
            print(f"[synthesize] {stage:<8} {elapsed_ms:9.1f} ms", file=sys.stderr, flush=True)

    result: SynthesisResult | HandSynthesisResult
    if hand is not None:
        result = run_synthesis(mesh, params, hand=hand, progress=progress, simulate=args.simulate)
    elif args.simulate:
        raise InputError("simulate", "--simulate checks a hand's grasps: give --hand MODEL")
    else:
        result = run_synthesis(mesh, params, progress=progress)
    if args.json:
        print(json.dumps(result.to_dict(), allow_nan=False))
    elif isinstance(result, HandSynthesisResult):
        _print_hand_grasps(result, str(args.mesh))
    else:
        _print_grasps(result, str(args.mesh))
    return 0


def _print_hand_grasps(result: HandSynthesisResult, name: str) -> None:
    kind = "vertex" if result.candidate_source == "vertices" else "surface"
    print(
        f"{name}: {len(result.grasps)} grasps of hand {result.hand} ({', '.join(result.fingers)}; "
        f"{result.strategy}, friction {result.friction:g}, {result.cone_edges} cone edges, "
        f"{result.candidates_total} {kind} candidates, {result.wrist_samples} wrist samples, "
        f"{result.timings_ms['total'] / 1e3:.2f} s)"
    )
    print(f"pairwise more than {result.min_separation * 1e3:.1f} mm apart")
    for w in result.warnings:
        print(f"warning: {w}")
    if not result.grasps:
        return
    print(
        f"{'rank':>4} {'epsilon':>8} {'margin':>8} {'min_mu':>7} {'clear_mm':>8}  wrist x,y,z (m)"
    )
    for g in result.grasps:
        clear = "-" if not math.isfinite(g.clearance) else f"{g.clearance * 1e3:.2f}"
        where = ",".join(f"{v:.4f}" for v in g.wrist[0])
        print(
            f"{g.rank:>4} {g.epsilon:8.5f} {g.margin:8.5f} {g.min_friction:7.4f} {clear:>8}  "
            f"{where}"
        )
        _print_holding(g)
        if g.simulated is not None:
            held = "".join("1" if h else "0" for h in g.simulated.held)
            print(f"     simulated: {'holds' if g.simulated.holds else 'fails'} ({held})")


def _print_grasps(result: SynthesisResult, name: str) -> None:
    kind = "vertex" if result.candidate_source == "vertices" else "surface"
    print(
        f"{name}: {len(result.grasps)} grasps of {result.fingers} fingers ({result.strategy}, "
        f"friction {result.friction:g}, {result.cone_edges} cone edges, "
        f"{result.candidates_total} {kind} candidates, {result.attempts_made} attempts, "
        f"{result.timings_ms['total'] / 1e3:.2f} s)"
    )
    print(
        f"pairwise more than {result.min_separation * 1e3:.1f} mm apart; torque scale "
        f"{result.torque_scale:.4f} m"
    )
    for w in result.warnings:
        print(f"warning: {w}")
    if not result.grasps:
        return
    print(f"{'rank':>4} {'epsilon':>8} {'margin':>8} {'min_mu':>7} {'clear_mm':>8}  candidates")
    for g in result.grasps:
        clear = "-" if g.clearance is None else f"{g.clearance * 1e3:.2f}"
        print(
            f"{g.rank:>4} {g.epsilon:8.5f} {g.margin:8.5f} {g.min_friction:7.4f} {clear:>8}  "
            + " ".join(str(c) for c in g.candidates)
        )
        _print_holding(g)


def _numbers(count: int, what: str) -> Any:
    """An argparse type: ``count`` comma-separated finite numbers (``what`` names them)."""

    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(p) for p in text.split(","))
        except ValueError:
            values = ()
        if len(values) != count or not all(np.isfinite(values)):
            raise argparse.ArgumentTypeError(f"expected {what}; got {text!r}")
        return values

    return parse


def _max_force(text: str) -> float | tuple[float, ...]:
    """``--max-force N`` or ``N1,N2,...`` (newtons, one per contact; the planner checks them
    and names ``max_force``)."""
    try:
        values = tuple(float(p) for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected N or N1,N2,... (newtons, one per contact); got {text!r}"
        ) from None
    return values[0] if len(values) == 1 else values


def forces_params_from_args(args: argparse.Namespace) -> ForcesParams:
    """The contact-force request the command line describes (``--mass`` with ``--gravity``
    is the REST ``load``; ``--wrench`` its ``wrench``)."""
    load = None
    if args.mass is not None:
        gravity = args.gravity if args.gravity is not None else Load(args.mass).gravity
        load = Load(args.mass, gravity)
    elif args.gravity is not None:
        raise InputError("gravity", "--gravity is the load's: give --mass too")
    return ForcesParams(
        contacts=tuple(args.contact),
        load=load,
        wrench=args.wrench,
        friction=args.friction,
        friction_model=args.friction_model,
        cone_edges=args.cone_edges,
        torsional_friction=args.torsional_friction,
        max_force=args.max_force,
        objective=args.objective,
        payload=args.payload,
        grip=args.grip,
    )


def _forces(args: argparse.Namespace) -> int:
    mesh = load_mesh(args.mesh, units=args.units)
    if not args.contact:
        raise InputError("contacts", "expected at least one --contact X,Y,Z")
    doc = forces_document(mesh, forces_params_from_args(args))
    if args.json:
        print(json.dumps(doc, allow_nan=False))
    else:
        _print_forces(doc, str(args.mesh))
    return 0


def _print_forces(doc: dict[str, Any], name: str) -> None:
    """A table per contact: normal and tangential force, torsion and cone margin."""
    held = "" if doc["objective"] is None else f", {doc['objective_kind']} {doc['objective']:.4g}"
    w = doc["wrench"]
    print(
        f"{name}: {len(doc['contacts'])} contacts, {doc['friction_model']} friction, wrench "
        f"({w[0]:.4g}, {w[1]:.4g}, {w[2]:.4g}) N, ({w[3]:.4g}, {w[4]:.4g}, {w[5]:.4g}) N m "
        f"about the centre of mass: {doc['status']}{held}"
    )
    if doc["message"]:
        print(f"solver: {doc['message']}")
    if doc["feasible"]:
        print(f"{'contact':>7} {'normal_N':>9} {'tangent_N':>9} {'torsion_Nm':>10} {'margin_N':>9}")
        for i, c in enumerate(doc["contacts"]):
            f = np.asarray(doc["forces"][i])
            n = np.asarray(c["normal"])
            tangent = float(np.linalg.norm(f - (f @ n) * n))
            print(
                f"{i:>7} {doc['normal_forces'][i]:9.4f} {tangent:9.4f} "
                f"{doc['torsion'][i]:10.5f} {doc['cone_margins'][i]:9.4f}"
            )
    elif doc["certificate"] is not None:
        c = doc["certificate"]["direction"]
        print(
            "no forces hold it: certificate direction ("
            + ", ".join(f"{x:.4g}" for x in c)
            + f"), gap {doc['certificate']['gap']:.4g} N"
        )
    most = doc["payload"]
    if most is not None:
        d = most["worst_direction"]
        print(
            f"payload: {most['mass_kg']:.4g} kg ({most['status']}; worst gravity direction "
            f"({d[0]:.3f}, {d[1]:.3f}, {d[2]:.3f}) of {len(most['directions'])})"
        )
    grip = doc["grip"]
    if grip is not None:
        if grip["force"] is None:
            lost = sum(1 for h in grip["holds"] if not h)
            print(f"grip force: none ({grip['status']}; {lost} directions cannot be held)")
        else:
            d = grip["worst_direction"]
            print(
                f"grip force: {grip['force']:.4g} N per finger ({grip['status']}; worst "
                f"direction ({d[0]:.3f}, {d[1]:.3f}, {d[2]:.3f}) of {len(grip['directions'])})"
            )


def _forces_parser(sub: Any) -> None:
    """``grasp-planner forces``: the options of ``POST /v1/forces`` (its defaults)."""
    f = sub.add_parser("forces", help="the contact forces that hold a load at given contacts")
    f.add_argument("mesh", help="mesh file: .stl .obj .ply .off .glb")
    f.add_argument("--units", choices=["m", "cm", "mm"], default="m", help="mesh file units")
    f.add_argument(
        "--contact",
        type=_contact,
        action="append",
        default=[],
        metavar="X,Y,Z[,NX,NY,NZ]",
        help="a fingertip (metres, object frame), snapped to the surface; one or more",
    )
    f.add_argument("--mass", type=float, default=None, help="kg held at the centre of mass")
    f.add_argument(
        "--gravity",
        type=_numbers(3, "GX,GY,GZ (m/s^2)"),
        default=None,
        metavar="GX,GY,GZ",
        help="m/s^2, object frame (default 0,0,-9.81)",
    )
    f.add_argument(
        "--wrench",
        type=_numbers(6, "FX,FY,FZ,TX,TY,TZ (N, N m)"),
        default=None,
        metavar="FX,FY,FZ,TX,TY,TZ",
        help="an external wrench about the centre of mass instead of --mass",
    )
    f.add_argument(
        "--max-force",
        type=_max_force,
        default=None,
        metavar="N[,N...]",
        help="newtons: each finger's largest normal force (one, or one per contact)",
    )
    f.add_argument("--friction", type=float, default=0.5, help="Coulomb coefficient (0.5)")
    f.add_argument("--friction-model", choices=["coulomb", "linearized"], default="coulomb")
    f.add_argument("--cone-edges", type=int, default=8, help="pyramid edges (linearized)")
    f.add_argument(
        "--torsional-friction", type=float, default=0.0, help="metres: soft fingers (0: hard)"
    )
    f.add_argument("--objective", choices=["max_normal", "sum", "norm2"], default="max_normal")
    f.add_argument(
        "--payload", action="store_true", help="also the payload over 26 gravity directions"
    )
    f.add_argument("--grip", action="store_true", help="also the grip force (needs --mass)")
    f.add_argument("--json", action="store_true", help="print the REST API's JSON document")
    f.set_defaults(func=_forces)


def _serve(args: argparse.Namespace) -> int:
    from service.server import serve

    return serve(host=args.host, port=args.port, workers=args.workers)


def _common(p: argparse.ArgumentParser) -> None:
    """The plan options (defaults: :data:`planner.pipeline.params.PLAN_DEFAULTS`, as in the library
    and the REST request)."""
    d = PLAN_DEFAULTS
    finger_length = FINGER_DEFAULTS["length"]
    p.add_argument("--friction", type=float, default=d["friction"], help="Coulomb coefficient")
    p.add_argument("--cone-edges", type=int, default=d["cone_edges"], help="edges per cone")
    p.add_argument(
        "--friction-model",
        choices=["coulomb", "linearized"],
        default=d["friction_model"],
        help="coulomb (the default): the true cones, decided exactly; linearized: the "
        "inscribed cone_edges-edge polygon (the paper's model; --method sufficient needs it)",
    )
    p.add_argument(
        "--torsional-friction",
        type=float,
        default=d["torsional_friction"],
        help="metres: soft fingers, |tau_n| <= gamma f_n (0: hard fingers)",
    )
    p.add_argument("--method", choices=["exact", "sufficient"], default=d["method"])
    p.add_argument("--bases", type=int, default=d["bases"], help="bases of the sufficient method")
    p.add_argument(
        "--selection",
        choices=["lp_margin", "random"],
        default=d["selection"],
        help="how the sufficient method picks its bases",
    )
    p.add_argument("--candidates", choices=["vertices", "surface"], default=d["candidates"])
    p.add_argument("--samples", type=int, default=d["samples"], help="surface samples")
    p.add_argument("--seed", type=int, default=d["seed"])
    p.add_argument("--finger-radius", type=float, default=None, help="metres; enables collisions")
    p.add_argument("--finger-length", type=float, default=finger_length, help="link length, metres")
    p.add_argument(
        "--clearance",
        type=float,
        default=FINGER_DEFAULTS["clearance"],
        help="metres between fingers",
    )
    p.add_argument("--table", type=float, default=None, help="table plane z = Z (metres)")
    p.add_argument(
        "--snap-tolerance",
        type=float,
        default=d["snap_tolerance"],
        help="metres a contact may move onto the surface (default 1%% of the diagonal)",
    )
    p.add_argument("--top", type=int, default=d["top_k"], help="grasps to list")
    p.add_argument(
        "--rank-by",
        choices=["epsilon", "margin", "payload"],
        default=d["rank_by"],
        help="payload: the best max(4 top, 20) by epsilon, ranked by payload",
    )
    _force_options(p, "the best max(4 top, 20) by epsilon")
    p.add_argument("--json", action="store_true", help="print the REST API's JSON document")
    p.add_argument("--feasible", action="store_true", help="include feasible indices in --json")
    p.add_argument(
        "--heatmap", action="store_true", help="include per-vertex states in --json (heatmap)"
    )
    p.add_argument("--export", metavar="FILE", help="write a heatmap mesh (.ply or .glb)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument(
        "--viewer",
        nargs="?",
        const=DEFAULT_SERVICE,
        metavar="URL",
        help="print a link that opens this plan in the viewer of the service at URL "
        f"(default {DEFAULT_SERVICE}; a mesh file is uploaded there first)",
    )
    p.add_argument("--open", action="store_true", help="open the --viewer link in a web browser")


def _synthesize_parser(sub: Any) -> None:
    """``grasp-planner synthesize``: its arguments (those of :class:`planner.SynthesisParams`,
    their defaults read from there)."""
    SD = SYNTHESIS_DEFAULTS
    g = sub.add_parser("synthesize", help="synthesise whole n-finger grasps of a mesh file")
    g.add_argument("mesh", help="mesh file: .stl .obj .ply .off .glb")
    g.add_argument("--units", choices=["m", "cm", "mm"], default="m", help="mesh file units")
    g.add_argument(
        "--fingers",
        type=int,
        default=None,
        help="fingers per grasp, 3..10 (4; with --hand, its fingers)",
    )
    g.add_argument(
        "--hand",
        metavar="MODEL",
        help="a URDF or MJCF hand: whole grasps of it (wrist, joints, touching fingertips)",
    )
    _srdf_option(g)
    g.add_argument("--count", type=int, default=SD["count"], help="grasps wanted (10)")
    g.add_argument(
        "--friction", type=float, default=SD["friction"], help="Coulomb coefficient (0.5)"
    )
    g.add_argument(
        "--cone-edges", type=int, default=SD["cone_edges"], help="edges per friction cone (8)"
    )
    g.add_argument(
        "--friction-model",
        choices=["linearized", "coulomb"],
        default=SD["friction_model"],
        help="only linearized: the search ranks by the linearised epsilon",
    )
    g.add_argument(
        "--torsional-friction",
        type=float,
        default=SD["torsional_friction"],
        help="metres: soft fingers, linearised |tau_n| <= gamma f_n (0: hard fingers)",
    )
    g.add_argument("--finger-radius", type=float, default=None, help="metres; enables collisions")
    g.add_argument("--finger-length", type=float, default=0.03, help="link length, metres")
    g.add_argument("--clearance", type=float, default=0.0, help="metres between fingers")
    g.add_argument("--table", type=float, default=None, help="table plane z = Z (metres)")
    g.add_argument(
        "--min-separation",
        type=float,
        default=None,
        metavar="D",
        help="metres between grasps (default 5%% of the bounding-box diagonal)",
    )
    g.add_argument("--strategy", choices=["guided", "random"], default=SD["strategy"])
    g.add_argument(
        "--attempts",
        type=int,
        default=None,
        help="starts or draws, at most (default: 2 x count, more while fewer than count are held)",
    )
    g.add_argument("--candidates", choices=["vertices", "surface"], default=SD["candidates"])
    g.add_argument("--samples", type=int, default=SD["samples"], help="surface samples (2000)")
    g.add_argument("--seed", type=int, default=SD["seed"])
    g.add_argument("--time-budget", type=float, default=SD["time_budget_s"], help="seconds (10)")
    g.add_argument(
        "--rank-by",
        choices=["epsilon", "payload"],
        default=SD["rank_by"],
        help="payload: the best max(4 count, 20) held grasps by epsilon, ranked by payload",
    )
    _force_options(g, "the best max(4 count, 20) by epsilon")
    g.add_argument(
        "--simulate",
        nargs="?",
        const=True,
        default=False,
        choices=["filter"],
        help="with --hand: each grasp simulated in MuJoCo (the sim extra); =filter: only those "
        "that hold",
    )
    g.add_argument("--json", action="store_true", help="print the REST API's JSON document")
    g.add_argument("--quiet", action="store_true", help="no progress on stderr")
    g.set_defaults(func=_synthesize)


def _hand_options(p: argparse.ArgumentParser) -> None:
    """``plan --hand``: the hand's own n-th finger (docs/library/hand-plan.md)."""
    p.add_argument("--hand", metavar="MODEL", help="a URDF or MJCF hand: plan its --finger")
    p.add_argument(
        "--wrist",
        type=_wrist,
        metavar="X,Y,Z,QW,QX,QY,QZ",
        help="the hand's root frame in the object frame (metres, quaternion w x y z)",
    )
    p.add_argument(
        "--joints",
        type=_joint_values,
        action="append",
        default=[],
        metavar="NAME=VALUE,...",
        help="joint values of the placed fingers, radians (others at 0 or their nearer limit)",
    )
    p.add_argument("--finger", metavar="NAME", help="the hand's finger to plan (see: hand MODEL)")
    _srdf_option(p)
    p.add_argument(
        "--touching",
        metavar="NAME,...",
        help="the fingers placed on the object (default: every finger but --finger)",
    )


def _srdf_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--srdf",
        metavar="FILE",
        help="an SRDF whose <disable_collisions> link pairs the self-collision check skips",
    )


def _hand(args: argparse.Namespace) -> int:
    """``grasp-planner hand MODEL``: its fingers (joints, fingertip), joints (limits) and the
    link pairs excluded from self-collision."""
    hand: Hand = load_hand(args.model, srdf=args.srdf)
    doc = {
        "name": hand.name,
        "palm": hand.palm,
        "fingers": [
            {
                "name": f.name,
                "joints": list(f.joints),
                "tip": {"link": f.tip.link, "offset": list(f.tip.offset), "radius": f.tip.radius},
            }
            for f in hand.fingers
        ],
        "joints": [
            {"name": j.name, "kind": j.kind, "lower": j.lower, "upper": j.upper}
            for j in hand.joints
        ],
        "excluded": [list(pair) for pair in hand.excluded],
    }
    if args.json:
        print(json.dumps(doc, allow_nan=False))
        return 0
    print(f"{hand.name}: {len(hand.fingers)} fingers from {hand.palm!r}, {hand.dof} joints")
    for f in hand.fingers:
        tip = f.tip
        print(f"  finger {f.name}: {', '.join(f.joints)}; tip on {tip.link}, r {tip.radius:g} m")
    for j in hand.joints:
        print(f"  joint {j.name}: {j.kind} [{j.lower:.4f}, {j.upper:.4f}]")
    for a, b in hand.excluded:
        print(f"  excluded from self-collision: {a} - {b}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="grasp-planner", description="Force-closure planning of the n-th finger."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plan", help="plan the n-th finger on a mesh file")
    p.add_argument("mesh", help="mesh file: .stl .obj .ply .off .glb")
    p.add_argument(
        "--contact",
        type=_contact,
        action="append",
        default=[],
        metavar="X,Y,Z[,NX,NY,NZ]",
        help="a fixed fingertip (metres, object frame), at least 3",
    )
    p.add_argument("--units", choices=["m", "cm", "mm"], default="m", help="mesh file units")
    _hand_options(p)
    _common(p)
    p.set_defaults(func=_plan)
    h = sub.add_parser("hand", help="list a hand model's fingers and joints (URDF or MJCF)")
    h.add_argument("model", help="a URDF or MJCF file")
    h.add_argument("--json", action="store_true", help="print them as JSON")
    _srdf_option(h)
    h.set_defaults(func=_hand)
    d = sub.add_parser("demo", help="run on the built-in torus with built-in contacts")
    _common(d)
    d.set_defaults(func=_demo)
    _synthesize_parser(sub)
    _forces_parser(sub)
    s = sub.add_parser("serve", help="run the REST service (docs at /docs)")
    s.add_argument("--host", default=None, help="default GRASP_HOST or 127.0.0.1")
    s.add_argument("--port", type=int, default=None, help="default GRASP_PORT or 8000")
    s.add_argument("--workers", type=int, default=None, help="uvicorn processes (GRASP_WORKERS)")
    s.set_defaults(func=_serve)
    from service.batch import configure_parser

    b = sub.add_parser(
        "batch", help="run a manifest of jobs over a dataset (local processes or Ray)"
    )
    configure_parser(b)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``grasp-planner`` console script."""
    parser = build_parser()
    args = parser.parse_args(_join_values(list(sys.argv[1:] if argv is None else argv)))
    try:
        return int(args.func(args))
    except PlannerError as exc:
        print(f"grasp-planner: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
