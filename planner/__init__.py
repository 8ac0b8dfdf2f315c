"""Force-closure planning of the n-th finger of a grasp.

Given n-1 fixed fingertip contacts on an object, decide where the n-th finger can go so that the
grasp is force closure: the paper's fast sufficient test, an exact complete mode, checkable
certificates and the Ferrari-Canny quality. Units are metres in the object frame, normals point
outward.
"""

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
    "verify_certificate",
]
