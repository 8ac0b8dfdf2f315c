"""Real hands: a URDF or MJCF model's links, joints, limits and collision shapes; the fingers
found in its kinematic tree; their kinematics; whole-hand collision checks.

A room of the library (docs/layout.md): it may use ``planner.geometry`` (meshes, the object's
collision structures) but not ``closure``, ``pipeline`` or ``synthesis``; the pipeline
composes it with the force-closure engine.
"""

from planner.hands.shapes import Shape

__all__ = ["Shape"]

from planner.hands.collision import (
    HandCollisionOptions,
    HandCollisionReport,
    adjacent_pairs,
    check_hand,
)

__all__ += ["HandCollisionOptions", "HandCollisionReport", "adjacent_pairs", "check_hand"]
