"""How each verdict was reached: one enum for the engine's ``decided_by`` codes.

The values are the int8 codes of :attr:`planner.NthFingerResult.decided_by` (the exact test,
:mod:`planner.closure.exact` and its compiled kernel, writes its own four directly);
:attr:`planner.GraspEvaluation.decided_by` is a member too (:attr:`DecidedBy.HULL` when the
hull test alone decided the grasp).
"""

from __future__ import annotations

import enum


class DecidedBy(enum.IntEnum):
    """How a verdict was reached (the int8 codes of ``NthFingerResult.decided_by``)."""

    NOT_DECIDED = 0
    SUFFICIENT_BASIS = 1
    EXACT_VERTEX = 2
    EXACT_CLIP = 3
    FIXED_FORCE_CLOSURE = 4
    FACET_REJECT = -1
    CLIP_REJECT = -2
    HULL = 5
    #: friction_model="coulomb" (planner.closure.bracket): the inscribed linearisation
    #: accepts, the conic program accepts, the circumscribed linearisation rejects, the conic
    #: program rejects
    COULOMB_INSCRIBED = 6
    COULOMB_CONIC = 7
    COULOMB_CIRCUMSCRIBED_REJECT = -3
    COULOMB_CONIC_REJECT = -4


#: what each code of :attr:`planner.NthFingerResult.decided_by` means
DECIDED_BY = {
    DecidedBy.NOT_DECIDED.value: "not decided (sufficient test did not accept)",
    DecidedBy.SUFFICIENT_BASIS.value: "sufficient test: basis",
    DecidedBy.EXACT_VERTEX.value: "exact: vertex or normal of the friction polygon",
    DecidedBy.EXACT_CLIP.value: "exact: clipped friction polygon",
    DecidedBy.FIXED_FORCE_CLOSURE.value: "fixed contacts already force closure",
    DecidedBy.FACET_REJECT.value: "exact: a single facet of the fixed cone separates",
    DecidedBy.CLIP_REJECT.value: "exact: clipped friction polygon is empty",
    DecidedBy.COULOMB_INSCRIBED.value: "coulomb: the inscribed linearisation accepts",
    DecidedBy.COULOMB_CONIC.value: "coulomb: the conic program accepts",
    DecidedBy.COULOMB_CIRCUMSCRIBED_REJECT.value: "coulomb: the circumscribed linearisation "
    "rejects",
    DecidedBy.COULOMB_CONIC_REJECT.value: "coulomb: the conic program rejects",
}
