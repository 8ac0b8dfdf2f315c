"""Every bound on the planner's inputs, once.

The library's validation (:mod:`planner.validation`) checks ``lo`` and ``hi``; the REST models
(``service/models.py``) derive their pydantic ``Field`` bounds from the same objects. Where HTTP
accepts less than the library (``http_hi``), ``why`` says why: the service must answer within its
deadline, and a single request must not take the worker's memory. ``http_hi`` is never above
``hi`` (tests/test_planner/test_limits.py), so the library never refuses what the REST schema
accepted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Bound:
    """``lo <= value <= hi`` (``lo < value`` with ``lo_open``) in the library; ``http_hi``
    (default ``hi``) over HTTP, with the reason in ``why``."""

    lo: float
    hi: float
    lo_open: bool = False
    http_hi: float | None = None
    why: str = ""

    @property
    def http_max(self) -> float:
        return self.hi if self.http_hi is None else self.http_hi


#: Coulomb friction coefficient (no material comes near 100: a larger value is a unit error)
FRICTION = Bound(0, 100, lo_open=True)
#: torsional friction gamma of a soft finger, metres (|tau_n| <= gamma f_n; 0: hard finger). A
#: fingertip's contact patch is millimetres to centimetres: a metre is already a unit error, and
#: a positive value below a micrometre (TORSIONAL_FRICTION_MIN) is refused: its torsion is below
#: the wrenches' rounding, and the elliptic cone's axis ratio mu / gamma would overflow
TORSIONAL_FRICTION = Bound(0, 1.0)
TORSIONAL_FRICTION_MIN = 1e-6
#: the friction models
FRICTION_MODELS = ("linearized", "coulomb")
#: the friction law of a stored plan or evaluation document that has no ``friction_model``
#: (written before the field existed, when every verdict was linearised): ``from_dict`` reads
#: such a document as linearised, whatever the default of a new request is ("coulomb")
DOCUMENT_FRICTION_MODEL = "linearized"
#: edges of each linearised friction cone
CONE_EDGES = Bound(
    3,
    64,
    http_hi=32,
    why="the fixed cone's facets grow fast with the edges: the demo plan takes 0.13 s at 8 "
    "edges, 1 s at 16, 6 s at 32 and 31 s at 53, past the 30 s GRASP_DEADLINE_S",
)
#: random bases of the sufficient test
BASES = Bound(
    1,
    1_000_000,
    http_hi=100_000,
    why="each basis is a 6x6 solve against every candidate: 100,000 bases on the demo mesh "
    "already take seconds and hundreds of MB in the worker",
)
#: surface samples (candidates="surface")
SAMPLES = Bound(
    1,
    1_000_000,
    http_hi=200_000,
    why="200,000 samples on the demo mesh run past the 30 s deadline already",
)
#: fingers of a synthesised grasp (two hard fingers are never force closure)
SYNTH_FINGERS = Bound(3, 10)
#: grasps a synthesis returns
SYNTH_COUNT = Bound(
    1,
    1000,
    http_hi=100,
    why="every grasp needs a search of its own, and the request must end within its deadline",
)
#: starts (guided) or draws (random) of a synthesis
SYNTH_ATTEMPTS = Bound(
    1,
    100_000_000,
    http_hi=100_000,
    why="each attempt is at least one exact n-th finger query; the request has a deadline",
)
#: seconds a synthesis may search
SYNTH_TIME_BUDGET_S = Bound(
    0,
    86_400,
    lo_open=True,
    http_hi=3600,
    why="the service caps the budget at 80% of GRASP_DEADLINE_S anyway",
)
#: grasps reported (one ~2 ms 6D hull per reported epsilon)
TOP_K = Bound(1, 10_000, http_hi=1000, why="1000 epsilons take about 2 s of the 30 s deadline")
#: random seed
SEED = Bound(
    0,
    math.inf,
    http_hi=2**32 - 1,
    why="a 32-bit seed is exact in every JSON client (beyond 2**53 numbers round)",
)
#: threads of one plan's ranking
THREADS = Bound(1, 64)
#: fixed contacts of a plan (the n-1 fingers) and of a whole grasp
PLAN_CONTACTS = Bound(
    3, math.inf, http_hi=64, why="the fixed cone's qhull grows with contacts x cone edges"
)
GRASP_CONTACTS = Bound(
    2, math.inf, http_hi=64, why="the grasp's hull grows with contacts x cone edges"
)
#: obstacles of a plan
OBSTACLES = Bound(0, math.inf, http_hi=64, why="each obstacle is a distance query per candidate")
#: largest |coordinate|, metres (beyond, products of coordinates overflow; a kilometre-scale
#: object is already not a grasp problem). Library only: the REST Vec3 stays unbounded on
#: purpose, so that an out-of-range position is the planner's InputError naming the contact.
COORDINATE_MAX = 1e6
#: torque scale, metres
TORQUE_SCALE = Bound(1e-9, COORDINATE_MAX)
#: faces of a mesh (load_mesh / mesh_from_arrays default; GRASP_MAX_MESH_FACES default)
MAX_FACES = 500_000
#: contacts of a contact-force problem (planner.contact_forces, payload, grip_force)
FORCE_CONTACTS = Bound(
    1, math.inf, http_hi=64, why="each contact adds a cone to the program; a hand has 5 fingers"
)
#: the friction coefficient of a contact-force problem: 0 (frictionless fingers) allowed
FORCE_FRICTION = Bound(0, 100)
#: a load's mass, kilograms
MASS_KG = Bound(0, 1e6, lo_open=True)
#: a finger's largest normal force, newtons
MAX_FORCE = Bound(0, 1e9, lo_open=True)
#: a joint's effort limit in a contact-force problem, N m (revolute) or N (prismatic)
EFFORT = Bound(0, 1e9)
#: joints (columns of the contact Jacobians) of a contact-force problem with a hand
FORCE_JOINTS = Bound(
    1, math.inf, http_hi=64, why="each limited joint adds two rows per block of the program"
)
#: gravity directions of a payload or grip-force query
FORCE_DIRECTIONS = Bound(
    1, 10_000, http_hi=1000, why="each direction is a block of the program, solved at once"
)
#: interior-point iterations of a contact-force program
FORCE_MAX_ITER = Bound(1, 10_000)
#: relative tolerance of the numpy re-check of a contact-force answer
FORCE_TOLERANCE = Bound(0, 1e-2, lo_open=True)
