"""Force-closure planning of the n-th finger of a grasp.

Given n-1 fixed fingertip contacts on an object, decide where the n-th finger can go so that the
grasp is force closure: the paper's fast sufficient test, an exact complete mode, checkable
certificates and the Ferrari-Canny quality; and whole n-finger grasps synthesised from nothing
(:func:`synthesize`, imported on first use: it needs trimesh and python-fcl). Units are metres in
the object frame, normals point outward.
"""

from typing import TYPE_CHECKING, Any

from planner.certificate import Certificate, CertificateCheck, verify_certificate
from planner.config import DEFAULT_TOLERANCES, Tolerances
from planner.errors import (
    DegenerateContactsError,
    InputError,
    LimitError,
    PlannerError,
    PlannerWarning,
    SolverError,
)
from planner.nth_finger import NthFingerResult, nth_finger

if TYPE_CHECKING:
    from planner.synthesis import synthesize

__all__ = [
    "DEFAULT_TOLERANCES",
    "Certificate",
    "CertificateCheck",
    "DegenerateContactsError",
    "InputError",
    "LimitError",
    "NthFingerResult",
    "PlannerError",
    "PlannerWarning",
    "SolverError",
    "Tolerances",
    "nth_finger",
    "synthesize",
    "verify_certificate",
]


def __getattr__(name: str) -> Any:
    if name == "synthesize":
        from planner.synthesis import synthesize

        return synthesize
    raise AttributeError(f"module 'planner' has no attribute {name!r}")
