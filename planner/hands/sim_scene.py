"""The scene a grasp is simulated in (:func:`planner.simulate_grasp`): the object's convex
pieces and the MuJoCo model (MJCF text) of the hand holding it.

The object's collision model (:class:`ConvexPieces`): MuJoCo collides a mesh geom as its convex
hull, so a nonconvex object needs a convex decomposition. ``"auto"`` takes the object's own hull
when the object is convex, a CoACD decomposition (the optional ``coacd`` package, seeded)
otherwise, and falls back to the hull, saying so, when CoACD is not installed.

The MJCF (:func:`scene_mjcf`): the world frame is the object frame (metres). The object is a
free body at the identity with the mass properties of the mesh (uniform density); the hand's
root body is fixed in the world at the wrist pose, and each movable joint of the hand is one body
(its placement in its parent joint's body, Pinocchio's convention, :mod:`planner.hands.model`)
carrying the collision shapes of the links it moves, a hinge or slide joint and a position
actuator. Hand geoms collide with the object only, never with each other (models overlap
neighbouring links by design); the hand's bodies are gravity-compensated (the arm and the
motors hold the hand: gravity acts on the object). No randomness: the text depends on the
inputs only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import trimesh

from planner._types import FloatArray
from planner.errors import InputError, MissingDependencyError
from planner.hands.model import Hand
from planner.hands.shapes import Shape

Decomposition = Literal["auto", "hull", "coacd"]
#: what ``pip install`` adds the simulator's packages
SIM_INSTALL = "pip install 'grasp-planner[sim]'"

#: the hand's bodies: a nominal mass (kg) and inertia (kg m^2) each; position control and
#: gravity compensation make the fingers' own dynamics a detail (docs/library/hands.md)
_LINK_MASS = 0.01
_LINK_INERTIA = 1e-6
#: the hand's joints: reflected motor inertia (kg m^2) and viscous damping (N m s / rad)
_ARMATURE = 0.001
_DAMPING = 0.1


@dataclass(frozen=True, eq=False)
class ConvexPieces:
    """The object's collision model: convex pieces whose union approximates it.

    Attributes
    ----------
    vertices
        Each piece's (v, 3) float vertices, metres, object frame (MuJoCo takes their hull).
    method
        ``"hull"`` (one piece: the object's convex hull) or ``"coacd"``.
    warnings
        What a user should know (a nonconvex object simulated as its hull).
    """

    vertices: tuple[FloatArray, ...]
    method: Literal["hull", "coacd"]
    warnings: tuple[str, ...] = ()


def _coacd() -> Any | None:
    try:
        import coacd
    except ImportError:
        return None
    return coacd


def convex_pieces(
    mesh: trimesh.Trimesh, method: Decomposition = "auto", *, seed: int = 0, threshold: float = 0.05
) -> ConvexPieces:
    """The object's convex pieces for the simulation (module docstring).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The object, metres, object frame.
    method : "auto", "hull" or "coacd"
        ``"auto"``: the hull when the mesh is convex, else CoACD when installed, else the hull
        (with a warning). ``"coacd"`` without the package is a :class:`MissingDependencyError`.
    seed : int
        CoACD's random seed (the decomposition is deterministic for a given seed).
    threshold : float
        CoACD's concavity threshold, 0.01..1 (smaller: more, tighter pieces, slower).

    Returns
    -------
    ConvexPieces
    """
    if method not in ("auto", "hull", "coacd"):
        raise InputError("decomposition", f"expected 'auto', 'hull' or 'coacd'; got {method!r}")
    if not (isinstance(threshold, int | float) and 0.01 <= float(threshold) <= 1.0):
        raise InputError("threshold", f"expected a number in [0.01, 1]; got {threshold!r}")
    vertices = np.asarray(mesh.vertices, dtype=float)
    if method == "hull" or (method == "auto" and bool(mesh.is_convex)):
        return ConvexPieces((vertices,), "hull")
    coacd = _coacd()
    if coacd is None:
        if method == "coacd":
            raise MissingDependencyError("coacd", f"CoACD is not installed: {SIM_INSTALL}")
        note = (
            "the object is not convex and CoACD is not installed: simulated as its convex hull "
            f"(a coarser object than the real one; {SIM_INSTALL})"
        )
        return ConvexPieces((vertices,), "hull", (note,))
    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(vertices, np.asarray(mesh.faces, dtype=np.int64)),
        threshold=float(threshold),
        seed=int(seed),
    )
    pieces = tuple(np.array(v, dtype=float) for v, _ in parts if len(v) >= 4)
    if not pieces:  # pragma: no cover - CoACD returns at least the hull
        return ConvexPieces(
            (vertices,), "hull", ("CoACD returned no piece: simulated as the hull",)
        )
    return ConvexPieces(pieces, "coacd")


@dataclass(frozen=True)
class SceneParams:
    """What :func:`scene_mjcf` needs beyond the geometry (all validated by the caller)."""

    mass: float  # kg
    center: FloatArray  # (3,) metres, object frame
    inertia: FloatArray  # (3, 3) kg m^2 about ``center``
    friction: float
    torsional_friction: float  # metres
    stiffness: float  # N m / rad, revolute joints
    linear_stiffness: float  # N / m, prismatic joints
    timestep: float  # s


def _f(values: Sequence[float] | FloatArray) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.ravel(values))


def _quat(rot: FloatArray) -> FloatArray:
    """(4,) w x y z of a rotation matrix (3, 3) (Shepperd's method)."""
    m = np.asarray(rot, dtype=float)
    tr = float(np.trace(m))
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + m[i, i] - m[j, j] - m[k, k], 1e-300))
        q = [0.0] * 4
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    out = np.array(q)
    return np.asarray(out / np.linalg.norm(out))


def _frame(pose: FloatArray) -> str:
    return f'pos="{_f(pose[:3, 3])}" quat="{_f(_quat(pose[:3, :3]))}"'


def _geom(shape: Shape, pose: FloatArray, name: str, assets: list[str]) -> str:
    """One hand shape as an MJCF geom posed by ``pose`` (4, 4) in its body."""
    common = f'name="{name}" {_frame(pose)} contype="1" conaffinity="0"'
    if shape.kind == "mesh":
        assert shape.vertices is not None and shape.faces is not None
        faces = " ".join(str(int(i)) for i in np.ravel(shape.faces))
        assets.append(f'<mesh name="{name}" vertex="{_f(shape.vertices)}" face="{faces}"/>')
        return f'<geom type="mesh" mesh="{name}" {common}/>'
    size: tuple[float, ...] = shape.size
    if shape.kind in ("cylinder", "capsule"):
        size = (shape.size[0], shape.size[1] / 2.0)  # MJCF: radius, half-length
    return f'<geom type="{shape.kind}" size="{_f(size)}" {common}/>'


def _link_geoms(hand: Hand, joint: int, assets: list[str]) -> list[str]:
    out = []
    for li, link in enumerate(hand.links):
        if link.joint != joint:
            continue
        for si, shape in enumerate(link.shapes):
            out.append(_geom(shape, link.placement @ shape.pose, f"L{li}_{si}", assets))
    return out


def _body(hand: Hand, j: int, assets: list[str], depth: int) -> list[str]:
    """Joint ``j``'s body and its children's, as MJCF lines."""
    joint = hand.joints[j]
    pad = "  " * depth
    kind = "hinge" if joint.kind == "revolute" else "slide"
    lines = [
        f'{pad}<body name="J{j}" {_frame(joint.placement)} gravcomp="1">',
        f'{pad}  <inertial pos="0 0 0" mass="{_LINK_MASS}" '
        f'diaginertia="{_f([_LINK_INERTIA] * 3)}"/>',
        f'{pad}  <joint name="J{j}" type="{kind}" axis="{_f(joint.axis)}" '
        f'range="{_f([joint.lower, joint.upper])}" armature="{_ARMATURE}" damping="{_DAMPING}"/>',
    ]
    lines += [pad + "  " + g for g in _link_geoms(hand, j, assets)]
    for c, child in enumerate(hand.joints):
        if child.parent == j:
            lines += _body(hand, c, assets, depth + 1)
    lines.append(f"{pad}</body>")
    return lines


def _actuators(hand: Hand, params: SceneParams) -> list[str]:
    out = []
    for j, joint in enumerate(hand.joints):
        stiffness = params.stiffness if joint.kind == "revolute" else params.linear_stiffness
        force = "" if joint.effort is None else f' forcerange="{_f([-joint.effort, joint.effort])}"'
        out.append(
            f'<position name="J{j}" joint="J{j}" kp="{stiffness:.17g}" '
            f'ctrlrange="{_f([joint.lower, joint.upper])}"{force}/>'
        )
    return out


def scene_mjcf(hand: Hand, wrist: FloatArray, pieces: ConvexPieces, params: SceneParams) -> str:
    """The MJCF text of the hand at ``wrist`` ((4, 4), the root frame in the object frame)
    holding the object made of ``pieces`` (module docstring). Geom names: ``O<i>`` the object's
    pieces, ``L<link>_<shape>`` the hand's shapes (indices in :attr:`Hand.links`); joint and
    actuator ``J<j>`` is :attr:`Hand.joints` ``[j]``; the equality ``hold`` welds the object
    to the world (active at the start: the fingers close on an object held in place)."""
    mu, gamma = params.friction, params.torsional_friction
    condim = 1 if mu == 0 else (4 if gamma > 0 else 3)
    # contacts as stiff as the time step allows (MuJoCo: a time constant of at least two
    # steps), so that their softness does not eat the fingers' squeeze
    contact = (
        f'condim="{condim}" friction="{mu:.17g} {gamma:.17g} 0" '
        f'solref="{2 * params.timestep:.17g} 1"'
    )
    assets = [f'<mesh name="O{i}" vertex="{_f(v)}"/>' for i, v in enumerate(pieces.vertices)]
    inertia = params.inertia
    full = [
        inertia[0, 0],
        inertia[1, 1],
        inertia[2, 2],
        inertia[0, 1],
        inertia[0, 2],
        inertia[1, 2],
    ]
    world = [
        '<body name="object">',
        '  <freejoint name="object"/>',
        f'  <inertial pos="{_f(params.center)}" mass="{params.mass:.17g}" '
        f'fullinertia="{_f(full)}"/>',
    ]
    world += [
        f'  <geom name="O{i}" type="mesh" mesh="O{i}" contype="0" conaffinity="1"/>'
        for i in range(len(pieces.vertices))
    ]
    world += ["</body>", f'<body name="root" {_frame(wrist)} gravcomp="1">']
    world += ["  " + g for g in _link_geoms(hand, -1, assets)]
    for j, joint in enumerate(hand.joints):
        if joint.parent < 0:
            world += _body(hand, j, assets, 1)
    world.append("</body>")
    return "\n".join(
        [
            '<mujoco model="grasp">',
            '  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>',
            f'  <option timestep="{params.timestep:.17g}" gravity="0 0 0" cone="elliptic" '
            'impratio="10" integrator="implicitfast"/>',
            f"  <default><geom {contact}/></default>",
            "  <asset>",
            *("    " + a for a in assets),
            "  </asset>",
            "  <worldbody>",
            *("    " + w for w in world),
            "  </worldbody>",
            '  <equality><weld name="hold" body1="object"/></equality>',
            "  <actuator>",
            *("    " + a for a in _actuators(hand, params)),
            "  </actuator>",
            "</mujoco>",
            "",
        ]
    )
