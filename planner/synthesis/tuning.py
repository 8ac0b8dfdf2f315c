"""The search's tuning: sizes, rounds and thresholds, in one frozen object passed explicitly.

None of these changes what a grasp is (force closure, its epsilon, its certificate are exact):
they set how much work the search spends where, and so which grasps it finds within a budget.
``bench/synthesis.py`` measures the parts they switch (``proxy_rounds=0``,
``sets_per_start=1``, ``moves=False``).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SearchTuning:
    """How :func:`planner.synthesize` spends its work (defaults: the measured ones).

    Attributes
    ----------
    base_directions : int
        Random unit directions of the support-function table.
    learned_directions : int
        Learned directions kept (facet normals of computed hulls), a ring buffer.
    table_floats : int
        The table holds at most this many floats (it is (candidates, directions) float32).
    nearest_facets : int
        Facet normals (nearest the origin) each hull teaches the search.
    transplant_rows : int
        Candidates next in line that receive carried-over facets after each hull.
    query_chunk : int
        Candidates per exact n-th finger query (a move asks them in decreasing order of the
        bound).
    tighten_rows : int
        Candidates next in line whose bounds along the others' facets are computed at once.
    facet_pool : int
        Facets kept for carrying over within one branch-and-bound.
    focus : bool
        Climb only the grasps among the best ``count`` held.
    proxy_rounds : int
        Rounds of climbing a start on the bounds alone (0: starts are not climbed).
    proxy_candidates : int
        Candidates a finger of a start may move to in one climbing step (a seeded sample
        beyond).
    sets_per_start : int
        Random sets scored per start (1: random starts).
    start_batch : int
        Starts made per batch.
    moves : bool
        Improvement moves (False: the ranked starts only, an ablation).
    spread : bool
        A grasp among the best ``count`` that no move can improve spreads: for each finger,
        the best grasp with that finger moved beyond the separation from every held grasp
        joins the climb (False: it ends there, an ablation).
    rank_digits : int
        Significant digits kept when comparing epsilons (ties then break by candidate index).
    rise : float
        Relative rise of epsilon that counts as an improvement.
    friction_steps : int
        Bisection steps of the minimum friction (precision ``friction / 2**steps``).
    max_rejected : int
        Consecutive random sets whose fingers collide before the search gives up.
    detail_reserve_s : float, seconds
        Kept back from the budget per requested grasp for its details.
    enumerable : int
        The search beyond the planned attempts lists every set of free candidates (and can
        then say when none is left) when there are at most this many.

    With a hand (``synthesize(mesh, hand=...)``, :mod:`planner.synthesis.hand_search`):

    wrist_batch : int
        Wrist poses sampled, pre-shaped and closed at once.
    closing_steps : int
        Positions along each finger's closing path where its tip is tested for touching.
    max_depth : float, metres
        The grasp centre of a wrist sample lies at most this deep inside the surface.
    reach_samples : int
        Configurations of each finger (uniform within its limits) whose fingertip centres
        pre-select the candidates its inverse kinematics is asked for.
    reach_radius : float, metres
        A candidate's tip centre farther than this from every such fingertip centre is taken
        as out of the finger's reach without asking the inverse kinematics.
    ik_seeds : int
        Seeds per target of the search's inverse kinematics (:func:`planner.solve_ik`).
    move_tries : int
        Best locations one move tries (each whole-hand check that fails excludes one).
    wrist_rounds : int
        Wrist refinements per grasp, each once no finger can improve.
    hold_gate : bool
        With a hand: the motors' check (``hold_mass``) as the search's gate (only grasps that
        pass are held and climb), the work depth first, and a grasp done climbing spreads
        (``spread_family``; ``start_turn``, ``pending_steps``, ``early_spread``). Off by
        default: with few ``attempts`` it returns fewer grasps (the starts it screens or that
        fail the check count as attempts), and within 2 s it does not return 10 on every seed
        of the demo torus (session 15, its squeeze's hold at 0.7 of the friction,
        ``hold_squeeze_friction``: seeds 0 and 4 of 0 to 11 none or one, 10 by 2.1 and 3.4
        CPU s; its grasps held 89 of 91 in simulation, session 14's 93 of 104); with it the
        2 s search returns 10 on most seeds of the demo torus (3 without) and on every seed
        0 to 2 of the box602 (none before session 14), see docs/synthesis.md.
    spread_family : int
        With ``hold_gate``, a grasp done climbing spreads (``spread``) at its wrist: each finger
        moved to the best location it reaches beyond the separation from every held grasp;
        the grasps of one start (its own and its spread's) spread while fewer than this many
        of them are held (10: one start may fill a count of 10; fewer, the grasps returned
        come from more wrist poses, and fewer are found in a budget).
    early_spread : bool
        With ``hold_gate`` (and ``spread``), a grasp held while fewer than the ``count`` asked
        for are held spreads at once, before it climbs (and again once done climbing, while
        its family has room): the count fills from a passing start's wrist before the climb's
        moves (about 20 ms each, with the gate's check) improve its epsilon. True (session
        14): on the demo torus's gated 2 s search, seeds 0 to 11, it returned 10 on 10, 7 and
        8 seeds in three runs where without it 7 did, at a lower epsilon, 89 to 92 % of the
        grasps holding in simulation against 100 % (docs/synthesis.md, "The starts' screen,
        their pending steps and the early spread"); False: spread only when done climbing.
    pending_steps : int
        With ``hold_gate``, a start whose contacts are force closure but whose grasp fails the
        gate (``hold_mass``: the motors, the grip's turn, the squeeze) climbs this many steps
        unheld; held once a step makes it pass, dropped if none does (0: dropped at once).
        3 (session 14; was 0): on the demo torus's gated search (seeds 0 to 11, 5 CPU s each,
        no spread) 1.8x as many starts passed per CPU second, and on the box602 15 where none
        did (docs/synthesis.md, "The starts' screen, their pending steps and the early
        spread").
    wrist_perturbations : int
        Wrist poses tried per refinement.
    wrist_shift, wrist_turn : float, metres and radians
        Standard deviations of a refinement's translation and rotation about the contacts'
        centroid.
    max_empty_batches : int
        Consecutive wrist batches without a usable start before the search gives up
        (``"crowded"``).
    hand_detail_reserve_s : float, seconds
        Kept back from the budget per requested grasp of a hand for its details.
    touch_tolerance : float
        The whole-hand checks' :attr:`planner.hands.HandCollisionOptions.touch_tolerance`: how
        far (a fraction of its radius) a touching fingertip may be pushed in, and its link is
        lifted for the check. Stricter than the check's default (5 %), so that no link of a
        returned grasp reaches deeper into the object than a fraction of a millimetre (2 % of
        the demo hand's 12 mm: 0.24 mm).
    sharp_angle : float, radians
        With vertex candidates: a vertex with an incident face whose normal is more than this
        from its vertex normal is on a sharp edge or corner, and stands as one candidate per
        face group with the face's normal (:mod:`planner.synthesis.sharp`); 0 turns it off.
    hold_mass : float, kg
        The object's mass for the check that the hand's motors hold it before a grasp is
        returned, when the request gives no ``load`` (then the load's mass); 0 turns the
        check off (:mod:`planner.synthesis.hand_hold`).
    hold_margin : float
        The check asks the motors to hold ``hold_margin`` times that mass with gravity along
        each of +-x, +-y, +-z (>= 1).
    hold_friction : float
        The share of the request's friction the check allows (1: all of it).
    hold_turn : float, radians
        The check also asks the grip to be stiff: the object turns by at most this much under
        the load's mass (gravity along each of +-x, +-y, +-z; the fingers' joints springs of
        ``hold_stiffness``, the contacts sticking: :func:`planner.synthesis.hand_hold.grip_turn`);
        0 turns that part off. 0.8 degrees: chosen on the grasps of the demo torus's gated
        2 s search and of the default call on the four benchmark objects, where it put 10 of
        the 12 slips in simulation above it and 8 of the 168 holders (docs/synthesis.md, "Why
        the grip turned"; a measured choice, not a bound).
    hold_stiffness : float, N m / rad
        The revolute joints' position gain the grip's turn is computed with (the simulator's,
        :attr:`planner.SimulationOptions.stiffness`).
    hold_linear_stiffness : float, N / m
        The prismatic joints' gain, likewise.
    hold_grip : float, newtons
        And the check asks the fingers to hold the load's mass (1 x, every direction) pressing
        no harder than the hand's squeeze does: the balanced squeeze of the simulator
        (:func:`planner.hands.simulate.balanced_squeeze`: contact forces of zero net wrench,
        each normal part at least this, the least in total, scaled within 80 % of the motors).
        A finger the squeeze barely presses then adds nothing, so a grasp whose squeeze is a
        pinch of two fingers fails (:func:`planner.synthesis.hand_hold.squeeze_mass`); 0 turns
        that part off (and the next).
    hold_slip_turn : float, radians
        And the object held by that squeeze must turn by at most this much under the load's
        mass with the contacts slipping (:func:`planner.synthesis.hand_hold.slip_turn`: the
        fingertips springs as for ``hold_turn``, pressed by the squeeze; a contact whose force
        leaves its friction cone slides, one whose normal force vanishes lets go); 0 turns
        that part off. 1.5 degrees: chosen on the grasps of the demo torus's gated 2 s search
        (4 slips in simulation at 1.9 to 10.9 degrees, 55 of 56 holders at most 1 degree;
        docs/synthesis.md, "Why the pinch slipped"; a measured choice, not a bound).
    hold_squeeze_friction : float or None
        The share of the request's friction the squeeze's hold (``hold_grip``) allows: the
        load held with each finger's normal force at most the squeeze's, in Coulomb cones of
        this share of the friction (the squeeze itself made with the whole, as the
        simulator's is). None (the default): 0.7 with ``hold_gate`` (session 15), 1 without
        (as before). 0.7: on the 103 grasps of the demo torus's gated 2 s search, seeds 0 to
        11 (session 14's gate), it put 8 of the 10 that slipped in MuJoCo below the load and
        11 of the 93 that held (a measured choice, not a bound); with it the gated 2 s search's
        grasps held 89 of 91 (98 %) against 93 of 104 side by side. The gated search fills its
        count from few wrists (a family spreads up to 10), so one wrist's slip costs many of
        its grasps; without the gate the default call's grasps held 27 of 28 at 1, and at 0.7
        its 10 CPU s returned fewer on the box602 (18 against 23 over seeds 0 to 2, one run,
        load about 10): docs/synthesis.md, "Why the squeeze's families slipped".
    start_turn : float, radians
        With ``hold_gate`` (and ``hold_mass``): a start whose own touching contacts' grip
        turns the object by more than this under the load's mass (as for ``hold_turn``) is
        passed over before its moves (:meth:`planner.synthesis.hand_hold.MotorCheck.promising`);
        0 turns the screen off. A predictor, not a bound (a start's moves change a contact):
        0.8 degrees, chosen on the starts of the demo torus's gated search, seeds 0 to 5, where
        it kept 120 of 335 starts and 22 of the 31 that passed the gate (docs/synthesis.md,
        "The starts' screen, their pending steps and the early spread"). The starts it passes
        over count as attempts made.
    """

    base_directions: int = 256
    learned_directions: int = 768
    table_floats: int = 24_000_000
    nearest_facets: int = 8
    transplant_rows: int = 24
    query_chunk: int = 4096
    tighten_rows: int = 256
    facet_pool: int = 64
    focus: bool = True
    proxy_rounds: int = 3
    proxy_candidates: int = 2048
    sets_per_start: int = 32
    start_batch: int = 16
    moves: bool = True
    spread: bool = True
    rank_digits: int = 12
    rise: float = 1e-8
    friction_steps: int = 12
    max_rejected: int = 20_000
    detail_reserve_s: float = 0.02
    enumerable: int = 400_000
    wrist_batch: int = 64
    closing_steps: int = 24
    max_depth: float = 0.025
    reach_samples: int = 8192
    reach_radius: float = 0.015
    ik_seeds: int = 3
    move_tries: int = 4
    wrist_rounds: int = 1
    hold_gate: bool = False
    spread_family: int = 10
    pending_steps: int = 3
    early_spread: bool = True
    wrist_perturbations: int = 16
    wrist_shift: float = 0.003
    wrist_turn: float = 0.06
    max_empty_batches: int = 50
    hand_detail_reserve_s: float = 0.05
    touch_tolerance: float = 0.02
    sharp_angle: float = 0.35  # 20 degrees
    hold_mass: float = 0.1
    hold_margin: float = 3.0
    hold_friction: float = 1.0
    hold_turn: float = 0.014  # 0.8 degrees
    hold_stiffness: float = 5.0
    hold_linear_stiffness: float = 200.0
    hold_grip: float = 2.0
    hold_slip_turn: float = 0.026  # 1.5 degrees
    start_turn: float = 0.014  # 0.8 degrees
    hold_squeeze_friction: float | None = None


#: the measured defaults
DEFAULT_TUNING = SearchTuning()
