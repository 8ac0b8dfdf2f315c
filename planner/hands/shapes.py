"""The collision shapes of a hand's links: what the model loader gives and the whole-hand
collision check takes.

A shape is one primitive or mesh fixed to one link, with its pose in that link's frame. Units
are metres; poses are 4 x 4 homogeneous transforms (rotation and translation). Cylinders and
capsules lie along their own z axis, centred at their origin, as in URDF, MJCF and fcl.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from planner._types import FloatArray, IntArray
from planner.errors import InputError

ShapeKind = Literal["box", "sphere", "cylinder", "capsule", "mesh"]

#: how many numbers ``size`` holds for each kind
SIZES: dict[str, int] = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2, "mesh": 0}


@dataclass(frozen=True, eq=False)
class Shape:
    """One collision shape of a link.

    Attributes
    ----------
    kind
        ``"box"``, ``"sphere"``, ``"cylinder"``, ``"capsule"`` or ``"mesh"``.
    size
        Metres: a box's half extents ``(hx, hy, hz)``; a sphere's ``(radius,)``; a cylinder's
        or capsule's ``(radius, length)`` (the capsule's length is that of its axis segment,
        without the end caps); ``()`` for a mesh.
    pose
        (4, 4) the shape's frame in its link's frame.
    vertices, faces
        A mesh's (v, 3) vertices in the shape's frame (metres) and (f, 3) vertex indices;
        ``None`` for a primitive.
    """

    kind: ShapeKind
    size: tuple[float, ...]
    pose: FloatArray = field(default_factory=lambda: np.eye(4))
    vertices: FloatArray | None = None
    faces: IntArray | None = None

    def __post_init__(self) -> None:
        if self.kind not in SIZES:
            raise InputError("shape.kind", f"expected one of {sorted(SIZES)}; got {self.kind!r}")
        size = tuple(float(s) for s in self.size)
        if len(size) != SIZES[self.kind] or not all(np.isfinite(s) and s > 0 for s in size):
            raise InputError(
                "shape.size",
                f"expected {SIZES[self.kind]} positive finite numbers for a {self.kind}; "
                f"got {self.size!r}",
            )
        pose = np.array(self.pose, dtype=float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise InputError("shape.pose", f"expected a finite 4 x 4 transform; got {pose!r}")
        object.__setattr__(self, "size", size)
        pose.setflags(write=False)
        object.__setattr__(self, "pose", pose)
        if self.kind == "mesh":
            if self.vertices is None or self.faces is None:
                raise InputError("shape.vertices", "a mesh shape needs vertices and faces")
            v = np.array(self.vertices, dtype=float)
            f = np.array(self.faces, dtype=np.intp)
            if v.ndim != 2 or v.shape[1] != 3 or len(v) < 3 or not np.all(np.isfinite(v)):
                raise InputError("shape.vertices", f"expected (v >= 3, 3) finite; got {v.shape}")
            if f.ndim != 2 or f.shape[1] != 3 or len(f) < 1 or f.min() < 0 or f.max() >= len(v):
                raise InputError("shape.faces", f"expected (f, 3) indices below {len(v)}")
            v.setflags(write=False)
            f.setflags(write=False)
            object.__setattr__(self, "vertices", v)
            object.__setattr__(self, "faces", f)
        elif self.vertices is not None or self.faces is not None:
            raise InputError("shape.vertices", f"a {self.kind} has no vertices or faces")
