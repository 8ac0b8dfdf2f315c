"""A hand placed on the object: the model, its wrist pose and the joint angles of the fingers
already placed (what a hand-aware :func:`planner.plan` takes), and what follows from it: the
placed fingertips, every link's collision shape and the link pairs a self-collision check
skips.

Frames: the wrist is the pose of the model's root frame in the object frame,
``(position (3,) metres, quaternion (4,) w x y z)``; joint values by name, radians (metres for
a prismatic joint).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from planner._types import FloatArray, readonly
from planner.errors import InputError
from planner.hands.collision import adjacent_pairs
from planner.hands.kinematics import fingertip_centres, forward_kinematics, wrist_matrix
from planner.hands.model import Hand
from planner.hands.shapes import Shape


@dataclass(frozen=True, eq=False)
class HandPose:
    """A hand at a wrist pose with some joints set.

    Attributes
    ----------
    hand : Hand
        The model (:func:`planner.load_hand`, :func:`planner.demo_hand`).
    wrist : (position (3,), quaternion (4,) w x y z)
        The root frame's pose in the object frame, metres.
    joints : mapping str -> float
        Joint values by name (the model file's names); a joint not given is at
        :meth:`Hand.neutral`. Each within its limits.
    touching : tuple of str, optional
        The fingers placed on the object: their fingertips are the fixed contacts. Default:
        every finger but the one being planned.
    """

    hand: Hand
    wrist: tuple[Sequence[float], Sequence[float]]
    joints: Mapping[str, float] = field(default_factory=dict)
    touching: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.hand, Hand):
            raise InputError("hand", f"expected a planner.Hand; got {type(self.hand).__name__}")
        matrix = wrist_matrix(self.wrist)  # checks it
        position = tuple(float(v) for v in matrix[:3, 3])
        quaternion = tuple(float(v) for v in np.asarray(self.wrist[1], dtype=float))
        object.__setattr__(self, "wrist", (position, quaternion))
        if not isinstance(self.joints, Mapping):
            raise InputError("hand.joints", "expected a mapping of joint names to values")
        self.hand.configuration(self.joints)  # names and limits checked
        object.__setattr__(self, "joints", MappingProxyType(dict(self.joints)))
        if self.touching is not None:
            names = tuple(self.touching)
            for name in names:
                self.hand.finger(name)
            object.__setattr__(self, "touching", names)

    @property
    def q(self) -> FloatArray:
        """(dof,) the configuration: the given joints, the others at their neutral values."""
        return self.hand.configuration(self.joints)

    def placed(self, nth: str) -> tuple[str, ...]:
        """The fingers whose tips are the fixed contacts when ``nth`` is planned."""
        self.hand.finger(nth)
        if self.touching is None:
            return tuple(n for n in self.hand.finger_names if n != nth)
        if nth in self.touching:
            raise InputError(
                "finger", f"{nth!r} is the finger planned: it cannot also be placed (touching)"
            )
        return self.touching

    def fingertips(self, names: Sequence[str]) -> tuple[FloatArray, FloatArray]:
        """Centres (len(names), 3), object frame, metres, and radii (len(names),) of the named
        fingers' tips in this pose."""
        q = self.q
        centres = [fingertip_centres(self.hand, n, q, self.wrist)[0] for n in names]
        radii = [self.hand.finger(n).tip.radius for n in names]
        return readonly(np.reshape(centres, (-1, 3))), readonly(radii)


def posed_shapes(pose: HandPose) -> tuple[tuple[str, tuple[tuple[Shape, FloatArray], ...]], ...]:
    """Every link's collision shapes with the hand as ``pose`` places it, in the object frame
    (what a viewer draws).

    Parameters
    ----------
    pose : HandPose
        The model, its wrist pose and its joint values (the others at :meth:`Hand.neutral`).

    Returns
    -------
    tuple of (link name, tuple of (Shape, (4, 4) float))
        One entry per :attr:`Hand.links`, in that order (a link without shapes has none):
        each shape with its frame in the object frame, metres (the link's frame from
        :func:`planner.forward_kinematics` times the shape's pose in the link). A mesh's
        vertices and a primitive's axis (cylinders and capsules along z) are in that frame.
    """
    if not isinstance(pose, HandPose):
        raise InputError("hand", f"expected a planner.HandPose; got {type(pose).__name__}")
    frames = forward_kinematics(pose.hand, pose.q[None, :], pose.wrist)[0]
    return tuple(
        (link.name, tuple((s, readonly(frames[i] @ s.pose)) for s in link.shapes))
        for i, link in enumerate(pose.hand.links)
    )


def link_shapes(hand: Hand) -> list[tuple[int, Shape]]:
    """Every collision shape of the hand with the index of its link (for
    :func:`planner.hands.check_hand`)."""
    return [(i, s) for i, link in enumerate(hand.links) for s in link.shapes]


def skipped_pairs(hand: Hand) -> tuple[tuple[int, int], ...]:
    """The link pairs a self-collision check skips: a link and the link it hangs from, a
    link and that link's parent (two apart in the tree), and the pairs the model excludes
    (:attr:`Hand.excluded`). Models overlap the shapes of links joined by a short one (a
    thumb's base between the palm and its proximal phalanx, the knuckle links of most research
    hands) by design; MoveIt's setup disables such pairs too."""
    index = {link.name: i for i, link in enumerate(hand.links)}
    parents = np.array(
        [index[link.parent] if link.parent is not None else -1 for link in hand.links],
        dtype=np.intp,
    )
    grand = np.where(parents >= 0, parents[np.maximum(parents, 0)], -1)
    two_apart = {(int(min(c, g)), int(max(c, g))) for c, g in enumerate(grand) if g >= 0}
    ex = {tuple(sorted((index[a], index[b]))) for a, b in hand.excluded}
    return tuple(sorted(set(adjacent_pairs(parents)) | two_apart | ex))  # type: ignore[arg-type]


def touching_spheres(hand: Hand, names: Sequence[str]) -> dict[int, tuple[FloatArray, float]]:
    """Link index -> (centre in the link frame, radius) of the named fingers' tips."""
    out: dict[int, tuple[FloatArray, float]] = {}
    for name in names:
        tip = hand.finger(name).tip
        out[hand.link_index(tip.link)] = (readonly(tip.offset), float(tip.radius))
    return out
