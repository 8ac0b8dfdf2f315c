"""Force-closure planning of the n-th finger of a grasp.

Given n-1 fixed fingertip contacts on an object, decide where the n-th finger can go so that the
grasp is force closure: the paper's fast sufficient test, an exact complete mode, checkable
certificates and the Ferrari-Canny quality; and whole n-finger grasps synthesised from nothing
(:func:`synthesize`); the contact forces that hold a load, the payload and the grip force of a
grasp (:func:`contact_forces`, :func:`payload`, :func:`grip_force`). Units are metres in the
object frame, normals point outward.

This module is the public API: everything a caller needs is importable from ``planner``
itself (and :mod:`planner.limits`, the bounds on every input, for the faces' schemas). The
layout behind it (docs/layout.md): ``planner.closure`` is wrench-space
mathematics, ``planner.geometry`` meshes and space, the pipeline composes both.
"""

from planner import limits as limits  # the bounds on every input, for the faces
from planner.closure.certificates import Certificate, CertificateCheck, verify_certificate
from planner.closure.contact_model import ContactModel
from planner.closure.coulomb import CoulombCertificate, CoulombCheck, verify_coulomb_certificate
from planner.closure.nth_finger import NthFingerResult, nth_finger
from planner.closure.quality import Epsilon, ferrari_canny
from planner.closure.verdict import DecidedBy
from planner.config import DEFAULT_TOLERANCES, Tolerances
from planner.errors import (
    DegenerateContactsError,
    InputError,
    LimitError,
    MissingDependencyError,
    PlannerError,
    SolverError,
)
from planner.forces import (
    ContactForces,
    ForceCertificate,
    ForceCheck,
    ForceOptions,
    ForceStatus,
    GripForce,
    Load,
    Payload,
    contact_forces,
    grip_force,
    payload,
    verify_forces,
)
from planner.geometry.collision import Box, FingerModel, Plane
from planner.geometry.contacts import Contact, FixedContact, snap_contacts
from planner.geometry.mesh import MeshInfo, load_mesh, mesh_from_arrays
from planner.geometry.objects import DEMO_CONTACT_VERTICES, DEMO_FINGER, torus1225
from planner.hands import (
    DEMO_HAND_FINGERS,
    DEMO_HAND_FREE,
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    IK_SEEDS,
    IK_TOLERANCE,
    ConvexPieces,
    Finger,
    Fingertip,
    Hand,
    HandCollisionOptions,
    HandCollisionReport,
    HandPose,
    IKResult,
    Joint,
    Link,
    Shape,
    SimulationOptions,
    SimulationResult,
    check_hand,
    contact_jacobians,
    convex_pieces,
    demo_hand,
    fingertip_centres,
    forward_kinematics,
    load_hand,
    posed_shapes,
    simulate_grasp,
    solve_ik,
)
from planner.pipeline.export import export_heatmap, heatmap_document
from planner.pipeline.grasp import GraspEvaluation, evaluate_grasp, run_evaluation
from planner.pipeline.hand_forces import hand_forces
from planner.pipeline.params import DEFAULTS as PLAN_DEFAULTS
from planner.pipeline.params import (
    EVALUATION_DEFAULTS,
    FINGER_DEFAULTS,
    EvaluationParams,
    PlanParams,
)
from planner.pipeline.plan import Grasp, PlanResult, plan, run_plan
from planner.pipeline.warm import warm_up
from planner.synthesis import ENDINGS as SYNTHESIS_ENDINGS
from planner.synthesis import (
    SYNTHESIS_DEFAULTS,
    GraspSimulation,
    HandContact,
    HandGrasp,
    HandSynthesisResult,
    SearchTuning,
    SynthesisParams,
    SynthesisResult,
    SynthesizedGrasp,
    run_hand_synthesis,
    run_synthesis,
    synthesize,
)

__all__ = [
    "DEFAULT_TOLERANCES",
    "DEMO_CONTACT_VERTICES",
    "DEMO_FINGER",
    "DEMO_HAND_FINGERS",
    "DEMO_HAND_FREE",
    "DEMO_HAND_JOINTS",
    "DEMO_HAND_WRIST",
    "EVALUATION_DEFAULTS",
    "FINGER_DEFAULTS",
    "IK_SEEDS",
    "IK_TOLERANCE",
    "PLAN_DEFAULTS",
    "SYNTHESIS_DEFAULTS",
    "SYNTHESIS_ENDINGS",
    "Box",
    "Certificate",
    "CertificateCheck",
    "Contact",
    "ContactForces",
    "ContactModel",
    "ConvexPieces",
    "CoulombCertificate",
    "CoulombCheck",
    "DecidedBy",
    "DegenerateContactsError",
    "Epsilon",
    "EvaluationParams",
    "Finger",
    "FingerModel",
    "Fingertip",
    "FixedContact",
    "ForceCertificate",
    "ForceCheck",
    "ForceOptions",
    "ForceStatus",
    "Grasp",
    "GraspEvaluation",
    "GraspSimulation",
    "GripForce",
    "Hand",
    "HandCollisionOptions",
    "HandCollisionReport",
    "HandContact",
    "HandGrasp",
    "HandPose",
    "HandSynthesisResult",
    "IKResult",
    "InputError",
    "Joint",
    "LimitError",
    "Link",
    "Load",
    "MeshInfo",
    "MissingDependencyError",
    "NthFingerResult",
    "Payload",
    "PlanParams",
    "PlanResult",
    "Plane",
    "PlannerError",
    "SearchTuning",
    "Shape",
    "SimulationOptions",
    "SimulationResult",
    "SolverError",
    "SynthesisParams",
    "SynthesisResult",
    "SynthesizedGrasp",
    "Tolerances",
    "check_hand",
    "contact_forces",
    "contact_jacobians",
    "convex_pieces",
    "demo_hand",
    "evaluate_grasp",
    "export_heatmap",
    "ferrari_canny",
    "fingertip_centres",
    "forward_kinematics",
    "grip_force",
    "hand_forces",
    "heatmap_document",
    "load_hand",
    "load_mesh",
    "mesh_from_arrays",
    "nth_finger",
    "payload",
    "plan",
    "posed_shapes",
    "run_evaluation",
    "run_hand_synthesis",
    "run_plan",
    "run_synthesis",
    "simulate_grasp",
    "snap_contacts",
    "solve_ik",
    "synthesize",
    "torus1225",
    "verify_certificate",
    "verify_coulomb_certificate",
    "verify_forces",
    "warm_up",
]
