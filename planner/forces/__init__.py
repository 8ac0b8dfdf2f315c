"""Contact forces (docs/library/forces.md): the forces that hold a load inside the friction
cones (second-order cone programs), the payload of a grasp and its grip force, each answer
re-checked in numpy and every infeasible one with a Farkas certificate. Pure numpy, cvxpy
and clarabel; the room imports planner.closure's contact frames and nothing above it."""

from planner.forces.payload import grip_force, payload
from planner.forces.results import (
    ContactForces,
    ForceCertificate,
    ForceCheck,
    ForceOptions,
    ForceStatus,
    GripForce,
    Load,
    Payload,
)
from planner.forces.solve import contact_forces, verify_forces

__all__ = [
    "ContactForces",
    "ForceCertificate",
    "ForceCheck",
    "ForceOptions",
    "ForceStatus",
    "GripForce",
    "Load",
    "Payload",
    "contact_forces",
    "grip_force",
    "payload",
    "verify_forces",
]
