"""A hand model as the planner holds it: joints, links, collision shapes and fingers.

What :func:`planner.load_hand` returns and the kinematics (:mod:`planner.hands.kinematics`)
and the collision check take. Frozen, numpy only: no Pinocchio object is kept, so a
:class:`Hand` can be pickled, sent to a worker process or built by hand.

Frames: every pose is a 4 x 4 homogeneous transform in metres. The *root frame* is the
model's root: the URDF root link or the MJCF world body. A joint's frame at ``q = 0`` is
``placement`` in its parent joint's frame (the root frame for a joint on the root); at ``q`` it
is turned about (revolute) or moved along (prismatic) ``axis`` by ``q``. A link's frame is
``placement`` in its joint's frame. This is Pinocchio's convention
(``oMi = oMparent * jointPlacement * motion(q)``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np

from planner._types import FloatArray, readonly
from planner.errors import InputError
from planner.hands.shapes import Shape

JointKind = Literal["revolute", "prismatic"]


@dataclass(frozen=True, eq=False)
class Joint:
    """One movable joint (one degree of freedom).

    Attributes
    ----------
    name
        As in the model file.
    kind
        ``"revolute"`` (``q`` in radians) or ``"prismatic"`` (``q`` in metres). A URDF
        ``continuous`` joint is revolute with limits ``[-pi, pi]`` and ``continuous=True``.
    parent
        Index in :attr:`Hand.joints` of the parent joint; -1 for a joint on the root frame.
        Parents come before their children.
    placement
        (4, 4) the joint's frame at ``q = 0`` in the parent joint's frame.
    axis
        (3,) unit axis in the joint's own frame.
    lower, upper
        The joint's limits (radians or metres), ``lower <= upper``.
    effort
        The model's effort limit (N m or N), ``None`` when the file gives none.
    continuous
        True for a joint without limits in the file (a full turn is allowed).
    """

    name: str
    kind: JointKind
    parent: int
    placement: FloatArray
    axis: FloatArray
    lower: float
    upper: float
    effort: float | None = None
    continuous: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "placement", readonly(self.placement))
        axis = np.array(self.axis, dtype=float)
        norm = float(np.linalg.norm(axis))
        if axis.shape != (3,) or not np.isfinite(norm) or norm < 1e-12:
            raise InputError(
                f"joints.{self.name}.axis", f"expected a non-zero 3-vector; got {axis}"
            )
        object.__setattr__(self, "axis", readonly(axis / norm))
        if not (np.isfinite(self.lower) and np.isfinite(self.upper) and self.lower <= self.upper):
            raise InputError(
                f"joints.{self.name}.limits",
                f"expected finite lower <= upper; got [{self.lower}, {self.upper}]",
            )


@dataclass(frozen=True, eq=False)
class Link:
    """One rigid body of the hand.

    Attributes
    ----------
    name
        As in the model file (URDF link, MJCF body).
    joint
        Index in :attr:`Hand.joints` of the movable joint that carries it; -1 for a link fixed
        to the root frame (the palm of a hand without wrist joints).
    placement
        (4, 4) the link's frame in that joint's frame (fixed joints folded in).
    shapes
        Its collision shapes, each posed in the link's frame.
    parent
        The name of the link it hangs from (through a movable or a fixed joint); ``None`` for
        the root link.
    """

    name: str
    joint: int
    placement: FloatArray
    shapes: tuple[Shape, ...] = ()
    parent: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "placement", readonly(self.placement))


@dataclass(frozen=True)
class Fingertip:
    """A finger's contact sphere, fixed to one link.

    Attributes
    ----------
    link
        The link that carries it.
    offset
        Its centre in that link's frame, metres.
    radius
        Metres, > 0.
    """

    link: str
    offset: tuple[float, float, float]
    radius: float


@dataclass(frozen=True)
class Finger:
    """A chain of movable joints from the palm to a tip, and its contact sphere.

    Attributes
    ----------
    name
        How :func:`planner.load_hand` names it (docs/library/hands.md: the common prefix of
        its joints' names, else its tip link's name).
    joints
        Its joints' names, from the palm out.
    tip
        The contact sphere.
    """

    name: str
    joints: tuple[str, ...]
    tip: Fingertip


@dataclass(frozen=True, eq=False)
class Hand:
    """A hand model: what :func:`planner.load_hand` returns.

    Attributes
    ----------
    name
        The model's name (URDF ``robot name``, MJCF ``model``), or the file's stem.
    source
        The file it was read from (``""`` for a hand built in memory).
    joints
        The movable joints, parents before children; the configuration vector ``q`` has one
        entry per joint in this order (:attr:`dof` entries).
    links
        Every link, with its collision shapes.
    fingers
        The fingers, in the order of their first joint.
    palm
        The link the fingers branch from (the last link that several chains share).
    excluded
        The link pairs the model excludes from self-collision, by name: an MJCF file's
        ``<contact><exclude body1= body2=/>``, an SRDF's ``<disable_collisions link1= link2=/>``
        (:func:`planner.load_hand`'s ``srdf``). Each pair sorted, the pairs sorted.
    """

    name: str
    source: str
    joints: tuple[Joint, ...]
    links: tuple[Link, ...]
    fingers: tuple[Finger, ...]
    palm: str
    excluded: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        names = {link.name for link in self.links}
        pairs = set()
        for pair in self.excluded:
            a, b = (str(n) for n in pair)
            for n in (a, b):
                if n not in names:
                    raise InputError(
                        "excluded", f"no link {n!r} in hand {self.name!r} (excluded pair {pair})"
                    )
            if a != b:
                pairs.add((min(a, b), max(a, b)))
        object.__setattr__(self, "excluded", tuple(sorted(pairs)))

    @property
    def dof(self) -> int:
        """The number of movable joints (the length of a configuration)."""
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints' names in configuration order."""
        return tuple(j.name for j in self.joints)

    @property
    def lower(self) -> FloatArray:
        """(dof,) the joints' lower limits."""
        return readonly([j.lower for j in self.joints])

    @property
    def upper(self) -> FloatArray:
        """(dof,) the joints' upper limits."""
        return readonly([j.upper for j in self.joints])

    @property
    def finger_names(self) -> tuple[str, ...]:
        """The fingers' names."""
        return tuple(f.name for f in self.fingers)

    def finger(self, name: str) -> Finger:
        """The finger called ``name`` (an :class:`InputError` on field ``finger`` otherwise)."""
        for f in self.fingers:
            if f.name == name:
                return f
        raise InputError("finger", f"expected one of {list(self.finger_names)}; got {name!r}")

    def joint_index(self, name: str) -> int:
        """The index of joint ``name`` in the configuration vector."""
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        raise InputError("joints", f"no joint {name!r}; the hand has {list(self.joint_names)}")

    def link_index(self, name: str) -> int:
        """The index of link ``name`` in :attr:`links`."""
        for i, link in enumerate(self.links):
            if link.name == name:
                return i
        raise InputError("link", f"no link {name!r} in hand {self.name!r}")

    def neutral(self) -> FloatArray:
        """(dof,) a configuration within the limits: 0 where allowed, else the nearer limit."""
        return readonly(np.clip(0.0, self.lower, self.upper))

    def configuration(self, joints: Mapping[str, float] | None = None) -> FloatArray:
        """(dof,) the configuration with the given joints (by name, radians or metres) and the
        others at :meth:`neutral`; a value outside its joint's limits is an InputError."""
        q = np.array(self.neutral())
        for name, value in (joints or {}).items():
            i = self.joint_index(name)
            v = float(value)
            j = self.joints[i]
            if not np.isfinite(v) or not j.lower <= v <= j.upper:
                raise InputError(
                    f"joints.{name}", f"expected a value in [{j.lower}, {j.upper}]; got {value!r}"
                )
            q[i] = v
        return readonly(q)
