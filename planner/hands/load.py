"""Reading a URDF or MJCF hand model with Pinocchio into a :class:`~planner.hands.model.Hand`.

Pinocchio (``pin`` on PyPI, the ``hands`` extra) parses the file and its collision geometry;
nothing of it is kept: the joints' placements, axes and limits, the links and their shapes are
copied into numpy, and the kinematics (:mod:`planner.hands.kinematics`) is the planner's own.
Pinocchio is imported only here, when a model is read.

Joints: revolute and prismatic joints (any axis) are the hand's joints; a URDF ``continuous``
joint (and an MJCF hinge without a range) is revolute with limits ``[-pi, pi]``; fixed joints
are folded into the links' placements. Any other joint (floating, planar, spherical, helical)
is an :class:`~planner.errors.InputError`: the wrist pose places the model's root.
"""

from __future__ import annotations

import math
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from planner.errors import InputError
from planner.hands.fingers import find_fingers
from planner.hands.model import Hand, Joint, JointKind, Link
from planner.hands.paths import rewrite_mjcf, rewrite_urdf
from planner.hands.shapes import Shape

_INSTALL = "load_hand needs Pinocchio: pip install 'grasp-planner[hands]'"


def _pinocchio() -> Any:
    try:
        import pinocchio
    except ImportError as exc:  # pragma: no cover - the dev extra installs it
        raise ImportError(_INSTALL) from exc
    return pinocchio


def _read(path: Path) -> tuple[ET.Element, str]:
    """The model's XML tree and its format, ``"urdf"`` or ``"mjcf"``."""
    if not path.is_file():
        raise InputError("path", f"expected a URDF or MJCF file; {str(path)!r} is not a file")
    try:
        root = ET.fromstring(path.read_bytes())
    except ET.ParseError as exc:
        raise InputError("path", f"{path.name} is not a URDF or MJCF file: {exc}") from exc
    if root.tag == "robot":
        return root, "urdf"
    if root.tag == "mujoco":
        return root, "mjcf"
    raise InputError(
        "path", f"expected a URDF (<robot>) or MJCF (<mujoco>) file; {path.name} has <{root.tag}>"
    )


def _build(
    pin: Any, root: ET.Element, kind: str, folder: Path, name: str
) -> tuple[Any, Any, dict[str, list[str]]]:
    """Pinocchio's model and collision geometry of the rewritten tree, and (URDF) the kinds of
    each link's collision geometries in the file."""
    kinds = (rewrite_urdf if kind == "urdf" else rewrite_mjcf)(root, folder)
    collision = pin.GeometryType.COLLISION
    with tempfile.TemporaryDirectory(prefix="grasp-hand-") as tmp:
        file = Path(tmp) / ("model.urdf" if kind == "urdf" else "model.xml")
        file.write_bytes(ET.tostring(root))
        try:
            if kind == "urdf":
                model = pin.buildModelFromUrdf(str(file))
                geometry = pin.buildGeomFromUrdf(model, str(file), collision, package_dirs=[tmp])
            else:
                model = pin.buildModelFromMJCF(str(file))
                geometry = pin.buildGeomFromMJCF(model, str(file), collision)
        except Exception as exc:  # the parser's own errors: RuntimeError, ValueError, ...
            raise InputError("path", f"{name} does not load as {kind.upper()}: {exc}") from exc
    return model, geometry, kinds


def _joint(pin: Any, model: Any, data: Any, jid: int) -> Joint:
    jm = model.joints[jid]
    name = str(model.names[jid])
    if jm.nv != 1:
        raise InputError(
            "path",
            f"joint {name!r} is {jm.shortname()} with {jm.nv} degrees of freedom: a hand's "
            f"joints must be revolute, continuous or prismatic (the wrist pose places the root)",
        )
    motion = np.asarray(data.joints[jid].S, dtype=float).reshape(6)
    linear, angular = motion[:3], motion[3:]
    kind: JointKind
    if np.linalg.norm(linear) < 1e-9 < np.linalg.norm(angular):
        kind, axis = "revolute", angular
    elif np.linalg.norm(angular) < 1e-9 < np.linalg.norm(linear):
        kind, axis = "prismatic", linear
    else:
        raise InputError("path", f"joint {name!r} ({jm.shortname()}) is not supported")
    lower = float(model.lowerPositionLimit[jm.idx_q])
    upper = float(model.upperPositionLimit[jm.idx_q])
    continuous = jm.nq == 2 or not (math.isfinite(lower) and math.isfinite(upper))
    continuous = continuous or abs(lower) > 1e10 or abs(upper) > 1e10
    if continuous:
        if kind == "prismatic":
            raise InputError("path", f"prismatic joint {name!r} has no limits")
        lower, upper = -math.pi, math.pi
    effort = float(model.effortLimit[jm.idx_v])
    parent = int(model.parents[jid]) - 1
    placement = np.asarray(model.jointPlacements[jid].homogeneous, dtype=float)
    good_effort = effort if math.isfinite(effort) and 0 < effort < 1e10 else None
    return Joint(name, kind, parent, placement, axis, lower, upper, good_effort, continuous)


def _shape(pin: Any, obj: Any, pose: np.ndarray, link: str) -> Shape:
    """A :class:`Shape` from a coal (hpp-fcl) collision object."""
    geom = obj.geometry
    kind = type(geom).__name__
    if kind == "Box":
        return Shape("box", tuple(np.asarray(geom.halfSide, dtype=float)), pose)
    if kind == "Sphere":
        return Shape("sphere", (float(geom.radius),), pose)
    if kind in ("Cylinder", "Capsule"):
        size = (float(geom.radius), 2.0 * float(geom.halfLength))
        return Shape("cylinder" if kind == "Cylinder" else "capsule", size, pose)
    if kind.startswith(("BVHModel", "Convex")) and obj.meshPath:
        try:
            mesh = trimesh.load_mesh(obj.meshPath)
            vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
        except Exception as exc:  # trimesh's loaders raise many kinds
            raise InputError("mesh", f"link {link!r}: {obj.meshPath} does not load: {exc}") from exc
        scale = np.asarray(obj.meshScale, dtype=float).reshape(3)
        return Shape("mesh", (), pose, vertices * scale, faces)
    raise InputError("path", f"link {link!r}: collision geometry {kind} is not supported")


def _body_of(pin: Any, model: Any, fid: int) -> int:
    """The BODY frame ``fid`` is (or hangs from); -1 when none."""
    seen = set()
    while fid not in seen:
        seen.add(fid)
        if model.frames[fid].type == pin.FrameType.BODY:
            return fid
        fid = int(model.frames[fid].parentFrame)
    return -1


def _check_kinds(shapes: dict[int, list[Shape]], model: Any, kinds: dict[str, list[str]]) -> None:
    """Every URDF collision element was read (urdfdom skips the ones it cannot parse, with a
    message on stderr only), and the capsules handed over as cylinders are capsules again."""
    if not kinds:
        return
    for fid, found in shapes.items():
        name = str(model.frames[fid].name)
        wanted = kinds.get(name, [])
        if len(wanted) != len(found):
            raise InputError(
                "path",
                f"link {name!r}: {len(wanted)} collision elements ({wanted}) but {len(found)} "
                f"could be read: supported are box, sphere, cylinder, capsule and mesh",
            )
        for i, (kind, shape) in enumerate(zip(wanted, found, strict=True)):
            if kind == "capsule" and shape.kind == "cylinder":
                found[i] = Shape("capsule", shape.size, shape.pose)


def _links(pin: Any, model: Any, geometry: Any, kinds: dict[str, list[str]]) -> tuple[Link, ...]:
    bodies = [f for f in range(len(model.frames)) if model.frames[f].type == pin.FrameType.BODY]
    shapes: dict[int, list[Shape]] = {f: [] for f in bodies}
    for obj in geometry.geometryObjects:
        fid = _body_of(pin, model, int(obj.parentFrame))
        if fid < 0:  # geometry on the world itself: a link of its own
            fid = 0
            shapes.setdefault(0, [])
            bodies = bodies if 0 in bodies else [0, *bodies]
        frame = model.frames[fid]
        pose = np.linalg.inv(frame.placement.homogeneous) @ obj.placement.homogeneous
        shapes[fid].append(_shape(pin, obj, pose, str(frame.name)))
    _check_kinds(shapes, model, kinds)
    out = []
    for fid in bodies:
        frame = model.frames[fid]
        up = _body_of(pin, model, int(frame.parentFrame)) if fid else -1
        parent = str(model.frames[up].name) if up >= 0 and up != fid else None
        joint = int(frame.parentJoint) - 1
        placement = np.asarray(frame.placement.homogeneous, dtype=float)
        out.append(Link(str(frame.name), joint, placement, tuple(shapes[fid]), parent))
    return tuple(out)


def _mjcf_excluded(root: ET.Element) -> list[tuple[str, str]]:
    """The body pairs of an MJCF file's ``<contact><exclude body1= body2=/>``."""
    out = []
    for ex in root.iter("exclude"):
        a, b = ex.get("body1"), ex.get("body2")
        if not a or not b:
            raise InputError("path", "an MJCF <exclude> needs body1 and body2")
        out.append((a, b))
    return out


def _srdf_excluded(srdf: str | Path) -> list[tuple[str, str]]:
    """The link pairs of an SRDF file's ``<disable_collisions link1= link2=/>`` (MoveIt's
    setup assistant writes them: adjacent links, pairs never or always in collision)."""
    file = Path(srdf)
    if not file.is_file():
        raise InputError("srdf", f"expected an SRDF file; {str(file)!r} is not a file")
    try:
        root = ET.fromstring(file.read_bytes())
    except ET.ParseError as exc:
        raise InputError("srdf", f"{file.name} is not an SRDF file: {exc}") from exc
    if root.tag != "robot":
        raise InputError("srdf", f"expected an SRDF (<robot>) file; {file.name} has <{root.tag}>")
    out = []
    for dc in root.iter("disable_collisions"):
        a, b = dc.get("link1"), dc.get("link2")
        if not a or not b:
            raise InputError("srdf", f"{file.name}: a <disable_collisions> needs link1 and link2")
        out.append((a, b))
    return out


def _excluded(
    hand: Hand, pairs: list[tuple[str, str]], field: str, where: str
) -> tuple[tuple[str, str], ...]:
    names = {link.name for link in hand.links}
    for a, b in pairs:
        for n in (a, b):
            if n not in names:
                raise InputError(
                    field, f"{where} excludes {(a, b)} but the model has no link {n!r}"
                )
    return tuple(pairs)


def load_hand(
    path: str | Path,
    fingertips: Mapping[str, object] | None = None,
    *,
    srdf: str | Path | None = None,
) -> Hand:
    """Read a hand model: a URDF or MJCF file, with its meshes in its folder.

    Parameters
    ----------
    path
        The model file (``.urdf``, MJCF ``.xml``), told apart by its root element.
    fingertips
        Contact spheres given instead of derived, by finger name:
        ``{"th": {"link": "th_distal", "offset": [0, 0, 0.03], "radius": 0.012}}`` (``link``
        defaults to the finger's tip link; ``offset`` in metres in that link's frame).
    srdf
        An SRDF file (MoveIt's semantic description) whose ``<disable_collisions>`` pairs the
        self-collision check skips, beside the pairs an MJCF file's ``<contact><exclude>``
        names (read from the model itself) and the links near each other in the tree
        (:func:`planner.hands.pose.skipped_pairs`).

    Returns
    -------
    Hand
        Joints, links with their collision shapes, fingers (named and tipped by the rules
        of :mod:`planner.hands.fingers`).

    Raises
    ------
    InputError
        Field ``path`` (not a URDF/MJCF file, does not parse, unsupported joints, no fingers),
        ``mesh`` (a mesh file missing or outside the model's folder), ``fingertips...``,
        ``srdf`` (not a file, or naming a link the model does not have).
    ImportError
        Pinocchio is not installed (``pip install 'grasp-planner[hands]'``).
    """
    file = Path(path)
    root, kind = _read(file)
    pin = _pinocchio()
    model, geometry, kinds = _build(pin, root, kind, file.resolve().parent, file.name)
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    joints = tuple(_joint(pin, model, data, jid) for jid in range(1, model.njoints))
    links = _links(pin, model, geometry, kinds)
    fingers, palm = find_fingers(joints, links, fingertips)
    name = root.get("name") if kind == "urdf" else root.get("model")
    hand = Hand(name or file.stem, str(file), joints, links, fingers, palm)
    pairs = _excluded(hand, _mjcf_excluded(root) if kind == "mjcf" else [], "path", file.name)
    if srdf is not None:
        pairs += _excluded(hand, _srdf_excluded(srdf), "srdf", Path(srdf).name)
    return replace(hand, excluded=pairs)
