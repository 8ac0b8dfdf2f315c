"""The project's own demo hand: a palm, three fingers and an opposed thumb, four revolute joints
each, sized like the Allegro and LEAP hands, with primitive collision geometry.

:func:`demo_hand_urdf` and :func:`demo_hand_mjcf` write the same hand as URDF and MJCF from
:class:`DemoHandSizes`; the files under ``planner/hands/data/`` are their output with the default
sizes (a test keeps them equal). :func:`demo_hand` loads the URDF.

The palm's frame (the root) is at the wrist: the palm spans ``z`` from 0 to its length, the
fingers stand on its top along ``+z`` and flex towards ``+x`` (the palm's inner side); the
thumb stands on the inner side near the wrist, at ``-y``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from planner.hands.load import load_hand
from planner.hands.model import Hand

#: the fingers on the palm's top: name and offset along y (metres)
_FINGERS = (("ff", -0.03), ("mf", 0.0), ("rf", 0.03))


@dataclass(frozen=True)
class DemoHandSizes:
    """The demo hand's dimensions (metres, radians).

    Attributes
    ----------
    palm
        The palm box's full extents (thickness x, width y, length z).
    knuckle, proximal, middle, distal
        Link lengths from joint to joint (``distal``: to the fingertip sphere's centre).
    thumb_proximal
        The thumb's proximal length (its other links are the fingers').
    link_radius
        The capsules' radius.
    tip_radius
        The fingertip spheres' radius.
    """

    palm: tuple[float, float, float] = (0.024, 0.09, 0.1)
    knuckle: float = 0.016
    proximal: float = 0.054
    middle: float = 0.04
    distal: float = 0.03
    thumb_proximal: float = 0.05
    link_radius: float = 0.01
    tip_radius: float = 0.012


#: each finger's joints: suffix, axis, lower, upper (radians)
_FINGER_JOINTS = (
    ("0", "1 0 0", -0.47, 0.47),
    ("1", "0 1 0", -0.2, 1.6),
    ("2", "0 1 0", 0.0, 1.7),
    ("3", "0 1 0", 0.0, 1.7),
)
_THUMB_JOINTS = (
    ("0", "0 0 1", -0.5, 1.8),
    ("1", "0 1 0", -0.3, 1.6),
    ("2", "0 1 0", 0.0, 1.7),
    ("3", "0 1 0", 0.0, 1.7),
)
_LINKS = ("base", "proximal", "middle", "distal")
#: the thumb's base: on the palm's inner side, turned 45 degrees about x (out to -y and up)
_THUMB_TILT = math.pi / 4


DEMO_HAND_WRIST = (
    (-0.0414, -0.145998, 0.058993),
    (0.562536, -0.491102, 0.457055, 0.483189),
)
"""The demo hand's wrist on the demo object (:func:`planner.torus1225`): the palm frame's
position (metres) and quaternion (w x y z) in the object frame. Found by
``python bench/demo_hand_pose.py`` with the planner's IK: of 20,000 seeded wrist samples and
every assignment of three fingers to the demo contacts, the pose whose other parts stay
farthest (9.97 mm) from the torus, the table under it and each other; the fingertips then
refined onto the contacts to 0.1 micrometre."""

DEMO_HAND_JOINTS = {
    "ff_0": -0.03278379,
    "ff_1": 0.451165189,
    "ff_2": 1.53376709,
    "ff_3": 1.298368034,
    "mf_0": -0.05653416,
    "mf_1": -0.039159002,
    "mf_2": 0.765657197,
    "mf_3": 1.67093798,
    "rf_0": -0.308873636,
    "rf_1": -0.172047828,
    "rf_2": 1.650422882,
    "rf_3": 0.424721938,
    "th_0": 0.0,
    "th_1": 0.0,
    "th_2": 0.0,
    "th_3": 0.0,
}
"""The demo hand's joint angles (radians) in :data:`DEMO_HAND_WRIST`: ``mf``, ``rf`` and ``ff``
touch the demo contacts (:data:`planner.DEMO_CONTACT_VERTICES`, in that order), the thumb is
free (straight): it is the n-th finger."""

DEMO_HAND_FINGERS = ("mf", "rf", "ff")
"""The demo hand's fingers on :data:`planner.DEMO_CONTACT_VERTICES`, in order."""

DEMO_HAND_FREE = "th"
"""The demo hand's free finger (the n-th)."""


def _chains(s: DemoHandSizes) -> list[tuple[str, tuple[float, float, float], float, tuple]]:
    """(finger, base position, base roll about x, joints) and per-link lengths."""
    x, _, z = s.palm
    out: list[tuple[str, tuple[float, float, float], float, tuple]] = [
        (name, (0.0, y, z), 0.0, _FINGER_JOINTS) for name, y in _FINGERS
    ]
    out.append(("th", (x / 2.0, -0.035, 0.3 * z), _THUMB_TILT, _THUMB_JOINTS))
    return out


def _lengths(s: DemoHandSizes, finger: str) -> tuple[float, float, float, float]:
    proximal = s.thumb_proximal if finger == "th" else s.proximal
    return (s.knuckle, proximal, s.middle, s.distal)


def _f(v: float) -> str:
    return f"{v:.15g}"


def demo_hand_urdf(sizes: DemoHandSizes | None = None) -> str:
    """The demo hand as URDF text (capsules as ``<capsule radius length>``, the extension
    :func:`planner.load_hand` reads, docs/library/hands.md)."""
    s = sizes or DemoHandSizes()
    px, py, pz = s.palm
    lines = [
        '<?xml version="1.0"?>',
        "<!-- written by planner.hands.demo.demo_hand_urdf: do not edit -->",
        '<robot name="demo_hand">',
        '  <link name="palm">',
        f'    <collision><origin xyz="0 0 {_f(pz / 2)}"/>'
        f'<geometry><box size="{_f(px)} {_f(py)} {_f(pz)}"/></geometry></collision>',
        "  </link>",
    ]
    for finger, (bx, by, bz), roll, joints in _chains(s):
        parent = "palm"
        origin = f'xyz="{_f(bx)} {_f(by)} {_f(bz)}" rpy="{_f(roll)} 0 0"'
        for (suffix, axis, lo, hi), link, length in zip(
            joints, _LINKS, _lengths(s, finger), strict=True
        ):
            child = f"{finger}_{link}"
            lines += [
                f'  <joint name="{finger}_{suffix}" type="revolute">',
                f'    <parent link="{parent}"/><child link="{child}"/>',
                f'    <origin {origin}/><axis xyz="{axis}"/>',
                f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="0.7" velocity="6"/>',
                "  </joint>",
                f'  <link name="{child}">',
            ]
            body = length if link != "distal" else length - s.tip_radius
            lines.append(
                f'    <collision><origin xyz="0 0 {_f(body / 2)}"/><geometry><capsule '
                f'radius="{_f(s.link_radius)}" length="{_f(body)}"/></geometry></collision>'
            )
            if link == "distal":
                lines.append(
                    f'    <collision><origin xyz="0 0 {_f(length)}"/><geometry><sphere '
                    f'radius="{_f(s.tip_radius)}"/></geometry></collision>'
                )
            lines.append("  </link>")
            parent, origin = child, f'xyz="0 0 {_f(length)}" rpy="0 0 0"'
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def demo_hand_mjcf(sizes: DemoHandSizes | None = None) -> str:
    """The demo hand as MJCF text: the same bodies, joints, limits and geometry as the URDF."""
    s = sizes or DemoHandSizes()
    px, py, pz = s.palm
    lines = [
        "<!-- written by planner.hands.demo.demo_hand_mjcf: do not edit -->",
        '<mujoco model="demo_hand">',
        '  <compiler angle="radian" autolimits="true"/>',
        "  <worldbody>",
        '    <body name="palm">',
        f'      <geom type="box" size="{_f(px / 2)} {_f(py / 2)} {_f(pz / 2)}" '
        f'pos="0 0 {_f(pz / 2)}"/>',
    ]
    for finger, (bx, by, bz), roll, joints in _chains(s):
        depth = 0
        pos = f"{_f(bx)} {_f(by)} {_f(bz)}"
        quat = f"{_f(math.cos(roll / 2))} {_f(math.sin(roll / 2))} 0 0"
        for (suffix, axis, lo, hi), link, length in zip(
            joints, _LINKS, _lengths(s, finger), strict=True
        ):
            pad = "  " * (3 + depth)
            body = length if link != "distal" else length - s.tip_radius
            lines += [
                f'{pad}<body name="{finger}_{link}" pos="{pos}" quat="{quat}">',
                f'{pad}  <joint name="{finger}_{suffix}" type="hinge" axis="{axis}" '
                f'range="{_f(lo)} {_f(hi)}" limited="true" actuatorfrcrange="-0.7 0.7"/>',
                f'{pad}  <geom type="capsule" size="{_f(s.link_radius)} {_f(body / 2)}" '
                f'pos="0 0 {_f(body / 2)}"/>',
            ]
            if link == "distal":
                lines.append(
                    f'{pad}  <geom type="sphere" size="{_f(s.tip_radius)}" pos="0 0 {_f(length)}"/>'
                )
            depth += 1
            pos, quat = f"0 0 {_f(length)}", "1 0 0 0"
        lines += ["  " * (2 + d) + "</body>" for d in range(depth, 0, -1)]
    lines += ["    </body>", "  </worldbody>", "</mujoco>"]
    return "\n".join(lines) + "\n"


def demo_hand_path(kind: str = "urdf") -> Path:
    """The committed demo hand file: ``"urdf"`` (``demo_hand.urdf``) or ``"mjcf"``
    (``demo_hand.xml``)."""
    name = "demo_hand.urdf" if kind == "urdf" else "demo_hand.xml"
    return Path(str(resources.files("planner.hands") / "data" / name))


def demo_hand() -> Hand:
    """The demo hand, loaded from its URDF (needs Pinocchio, like :func:`planner.load_hand`)."""
    return load_hand(demo_hand_path("urdf"))
