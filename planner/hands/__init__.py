"""Real hands: a URDF or MJCF model's links, joints, limits and collision shapes; the fingers
found in its kinematic tree; their kinematics; whole-hand collision checks; a grasp simulated
in MuJoCo (:func:`simulate_grasp`, the optional ``sim`` extra, imported only when it runs).

A room of the library (docs/layout.md): it may use ``planner.geometry`` (meshes, the object's
collision structures) but not ``closure``, ``pipeline`` or ``synthesis``; the pipeline
composes it with the force-closure engine. docs/library/hands.md has the rules (finger names,
fingertips, IK seeds and tolerance).
"""

from planner.hands.collision import (
    HandCollisionOptions,
    HandCollisionReport,
    adjacent_pairs,
    check_hand,
)
from planner.hands.demo import (
    DEMO_HAND_FINGERS,
    DEMO_HAND_FREE,
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    DemoHandSizes,
    demo_hand,
    demo_hand_mjcf,
    demo_hand_path,
    demo_hand_urdf,
)
from planner.hands.jacobians import contact_jacobians
from planner.hands.kinematics import (
    IK_SEEDS,
    IK_TOLERANCE,
    IKResult,
    IKWorkspace,
    fingertip_centres,
    forward_kinematics,
    ik_workspace,
    solve_ik,
)
from planner.hands.load import load_hand
from planner.hands.model import Finger, Fingertip, Hand, Joint, Link
from planner.hands.pose import HandPose, posed_shapes
from planner.hands.shapes import Shape
from planner.hands.sim_scene import ConvexPieces, convex_pieces
from planner.hands.simulate import SimulationOptions, SimulationResult, simulate_grasp

__all__ = [
    "DEMO_HAND_FINGERS",
    "DEMO_HAND_FREE",
    "DEMO_HAND_JOINTS",
    "DEMO_HAND_WRIST",
    "IK_SEEDS",
    "IK_TOLERANCE",
    "ConvexPieces",
    "DemoHandSizes",
    "Finger",
    "Fingertip",
    "Hand",
    "HandCollisionOptions",
    "HandCollisionReport",
    "HandPose",
    "IKResult",
    "IKWorkspace",
    "Joint",
    "Link",
    "Shape",
    "SimulationOptions",
    "SimulationResult",
    "adjacent_pairs",
    "check_hand",
    "contact_jacobians",
    "convex_pieces",
    "demo_hand",
    "demo_hand_mjcf",
    "demo_hand_path",
    "demo_hand_urdf",
    "fingertip_centres",
    "forward_kinematics",
    "ik_workspace",
    "load_hand",
    "posed_shapes",
    "simulate_grasp",
    "solve_ik",
]
