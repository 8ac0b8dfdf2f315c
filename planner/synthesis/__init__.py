"""Whole grasps from nothing: n-finger force-closure synthesis on the exact n-th finger query.

The paper's algorithm places n-1 fingers at random and then finds every location of the n-th;
:func:`planner.nth_finger` answers the second half exactly. :func:`synthesize` builds whole
grasps on it. Every contact stands on a *candidate* (a mesh vertex, or a seeded surface sample)
that is collision-free on its own (the finger model against the object and the obstacles);
fingers of one grasp keep clear of each other.

Strategies
----------
``"random"``, the paper's protocol and our baseline: draw n-1 random fingers (collision-free,
clear of each other, not aligned), ask the exact n-th finger query where the last one can go,
and keep the best of its answers by Ferrari-Canny epsilon (one grasp per draw, none when no
location completes force closure).

``"guided"`` (default), ours:

1. *Promising starts.* Each candidate's friction cone has a support function ``h_c(u) = max_j
   u . w_cj`` over its primitive wrenches; the epsilon of a grasp ``S`` is ``min_u max_{c in S}
   h_c(u)`` over unit directions ``u`` (the distance from the origin to the boundary of the hull),
   so the same minimum over a fixed set of directions is an upper bound that costs a table
   look-up: a ``(candidates, directions)`` table of ``h`` (random directions, then facet
   normals of the hulls computed so far) makes thousands of random n-sets cheap to score. It
   rewards what one would ask for by hand (spread torque arms, opposing normals, rank 6 with
   room to spare) without weighting them. The best-scoring of 32 random sets is a start; it is
   then climbed on the bounds alone (each finger in turn to the candidate of the highest bound
   given the others, three rounds, no hull); a start that is not force closure then is
   repaired by one exact n-th finger query.
2. *Improvement moves, each an exact n-th finger query:* take finger ``i`` off and put it back at
   the best location the other n-1 allow (the exact query decides which candidates complete
   force closure, a branch-and-bound over the same support-function bounds finds the best of
   them by epsilon, exactly), moving only when epsilon rises. Fingers are visited in turn until
   none can improve: a local optimum in which every finger is where the others want it. Only
   candidates whose bound exceeds the current epsilon are asked, in decreasing order of the
   bound, so late moves are cheap. (With 3 fingers the other two never reach rank 6: the
   branch-and-bound over hulls alone, the classic test, answers instead.)
3. *Diversity:* grasps are kept pairwise more than ``min_separation`` apart (finger by finger,
   under the best matching of their contacts, :func:`grasp_distance`); when a grasp climbs to
   within that distance of a better one it is dropped. ``count`` grasps climb at a time, one
   move each in turn (once more than ``count`` are held, only those among the best ``count``
   keep climbing); a finished, dropped or outranked one makes room for the next start.
4. *Spreading:* a grasp among the best ``count`` that no move can improve (while planned
   starts remain) spreads to its neighbours one finger away: for each finger, the best
   location of it (an exact move, above the ``count``-th best epsilon held) that puts the
   grasp more than ``min_separation`` from every held grasp. Each one found is held and
   climbs, only where it stays apart. Where many grasps are nearly as good as the best (the
   flat faces of a box) these are the next best diverse grasps, which random starts rarely
   reach (``SearchTuning(spread=False)`` switches it off).

What each part is worth is measured by ``bench/synthesis.py`` (docs/benchmarks/synthesis.md).

What ends a search
------------------
Both strategies plan ``attempts`` draws or starts (default ``2 * count``). Given explicitly,
that is also the most they make. Not given, a search that holds fewer than ``count`` grasps
after them goes on with draws or starts never tried before (the guided ones taken as they are,
not climbed on the bounds, and climbed by exact moves only to locations that keep them more
than ``min_separation`` from every other held grasp, so each one that is force closure adds a
grasp)
until it holds ``count``. When the free candidates make at most ``tuning.enumerable`` sets of n (n-1
for random), those sets are listed (in a seeded order) and taken in turn, so a search can also
end because every set that could start it was tried: none is left (the same list is used when
random draws find no fingers clear of each other). Whatever the attempts, the search stops when
``time_budget_s`` runs out, read from ``clock`` (then with a warning: the answer depends on the
machine's speed, not only on the seed). :attr:`SynthesisResult.ended_by` says which of these
ended it, and a search that returns fewer than ``count`` grasps says why in a warning.

Each returned grasp carries its Ferrari-Canny L1 epsilon, the exact-test margin and a
certificate (:func:`planner.verify_certificate`) with one finger playing the n-th (any finger
of a force-closure grasp can, when the other n-1 reach rank 6), the smallest friction
coefficient at which the grasp still holds (the same at every finger), and its clearance.

The package, by what the code is: :mod:`~planner.synthesis.params` (:class:`SynthesisParams`,
the one description of a request), :mod:`~planner.synthesis.results` (what it returns),
:mod:`~planner.synthesis.arguments` (their one check), :mod:`~planner.synthesis.tuning` (how
the search spends its work), :mod:`~planner.synthesis.bounds` (the support-function table),
:mod:`~planner.synthesis.search` (the state), :mod:`~planner.synthesis.completion` (the exact
move), :mod:`~planner.synthesis.strategies`, :mod:`~planner.synthesis.details` (certificates,
minimum friction, clearance), :mod:`~planner.synthesis.distance` and
:mod:`~planner.synthesis.entry` (:func:`synthesize`).
"""

from planner.synthesis.arguments import FRICTION_MODELS, SEPARATION_FRACTION
from planner.synthesis.distance import grasp_distance
from planner.synthesis.entry import run_synthesis, synthesize
from planner.synthesis.hand_entry import run_hand_synthesis
from planner.synthesis.hand_results import HandContact, HandGrasp, HandSynthesisResult
from planner.synthesis.hand_simulation import GraspSimulation
from planner.synthesis.params import SYNTHESIS_DEFAULTS, SynthesisParams
from planner.synthesis.results import ENDINGS, GraspContact, SynthesisResult, SynthesizedGrasp
from planner.synthesis.tuning import DEFAULT_TUNING, SearchTuning

__all__ = [
    "DEFAULT_TUNING",
    "ENDINGS",
    "FRICTION_MODELS",
    "SEPARATION_FRACTION",
    "SYNTHESIS_DEFAULTS",
    "GraspContact",
    "GraspSimulation",
    "HandContact",
    "HandGrasp",
    "HandSynthesisResult",
    "SearchTuning",
    "SynthesisParams",
    "SynthesisResult",
    "SynthesizedGrasp",
    "grasp_distance",
    "run_hand_synthesis",
    "run_synthesis",
    "synthesize",
]
