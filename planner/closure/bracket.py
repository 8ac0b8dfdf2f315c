"""The n-th finger test under the true friction law, bracketed by two exact polyhedral tests.

With ``m`` edges, the linearised cone of friction ``mu`` is *inscribed* in the Coulomb cone and
the one of friction ``mu / cos(pi / m)`` is *circumscribed* about it (its polygon's edges touch
the circle). Cones are monotone in force closure, so

* a candidate the inscribed test accepts (every finger inscribed) is a Coulomb solution;
* a candidate the circumscribed test rejects (every finger circumscribed) is none;

(for hard fingers with the compiled kernels the circumscribed cone's facets, refitted from the
inscribed cone's cells, are first tried as separating directions against each candidate's own
Coulomb cone, :func:`separating_bounds`, each rejection a proved bound of ``t*``), and only the
candidates between the two need the second-order cone program of
:mod:`planner.closure.coulomb`: its compiled, proved decision first
(:mod:`planner.closure._conic_kernels` for hard fingers,
:mod:`planner.closure._soft_conic_kernels` for soft ones), clarabel for what that leaves; without
the compiled kernels soft fingers first refine the candidate's polygon (``REFINED_EDGES``), then
try the candidate's inscribed prisms, then clarabel. For soft fingers (the elliptic contact)
the inscribed bracket is the hard-finger polygon (torsion 0 lies inside the ellipse), then
(without the compiled kernels) for the candidates it leaves their prism
"polygon x [-gamma', gamma']" scaled onto the ellipse (``SOFT_INSCRIBED_ANGLES``; the fixed
contacts keep their hard polygons), and the circumscribed one the prism "circumscribed polygon
x [-gamma', gamma']" (:mod:`planner.closure.prism`), which contains the ellipse; with the
compiled soft decision there is no circumscribed bracket (:func:`_soft_brackets`: the
decision's remembered directions reject those candidates for less than the prisms' hull and
test). The verdict
does not depend on ``m``: ``m`` only moves candidates between the bracket and the conic program.

Every accepted candidate gets a :class:`planner.closure.coulomb.CoulombCertificate`: from the
conic solution, or for an inscribed acceptance from its linearised witness made strictly interior
(:func:`planner.closure.coulomb.interior_forces`); each is checked
(:func:`planner.closure.coulomb.check_forces`) before it is kept, and a candidate whose
construction does not verify is decided by the conic program instead.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import nnls

from planner._types import BoolArray, FloatArray, IntArray
from planner.closure import _conic_kernels, _soft_conic_kernels
from planner.closure.cone import FixedCone, cached_fixed_cone
from planner.closure.coulomb import (
    check_forces_candidates,
    contact_basis,
    coulomb_margins,
    coulomb_min_friction,
    fixed_singular_values,
)
from planner.closure.exact import exact_test, polygon_vertices, section_basis_wrenches
from planner.closure.prism import prism_exact_test, soft_basis
from planner.closure.verdict import DecidedBy
from planner.closure.wrenches import cone_angles, primitive_wrenches
from planner.config import Tolerances

#: values of ``CoulombOutcome.decided_by``
INSCRIBED_ACCEPT = int(DecidedBy.COULOMB_INSCRIBED)
CONIC_ACCEPT = int(DecidedBy.COULOMB_CONIC)
CIRCUMSCRIBED_REJECT = int(DecidedBy.COULOMB_CIRCUMSCRIBED_REJECT)
CONIC_REJECT = int(DecidedBy.COULOMB_CONIC_REJECT)
FIXED_CLOSURE = int(DecidedBy.FIXED_FORCE_CLOSURE)


#: edges of the brackets' polygons under Coulomb (:func:`planner.nth_finger` builds the fixed
#: contacts' cones with these, whatever ``cone_edges`` is: the brackets move no verdict, only
#: time). Fewer edges make the fixed cone and the exact scans cheaper and send more candidates
#: to the compiled conic decision; ``python bench/friction.py --runs 5 --rotations 20
#: --bracket-edges M`` (session 14, quiet, load 0.4-1.0) gave the hard Coulomb call's CPU time
#: against the linearised call at m = 8 on the four Table I objects: 0.87-1.32x at 5 edges,
#: 0.93-1.49x at 6, 1.28-1.64x at 8, the same verdicts at each (docs/benchmarks/friction.md);
#: the soft Coulomb call is about 5-10% quicker at 6 than at 5
BRACKET_EDGES = 5

#: edges of the candidate's polygon in the second round of the brackets (the fixed cones keep
#: ``cone_edges``: refining only the candidate costs no new fixed cone); soft fingers, and hard
#: ones when the compiled decision is not loaded
REFINED_EDGES = 64
#: soft fingers: the candidate's inscribed prisms, tried in turn on the candidates the hard
#: polygon leaves: at elevation ``a`` the polygon of friction ``cos(a) mu`` times the torsion
#: interval ``[-sin(a) gamma', sin(a) gamma']`` (its corners on the ellipse)
SOFT_INSCRIBED_ANGLES = (math.pi / 4, math.pi / 6, math.pi / 3)


def circumscribed_friction(friction: float, cone_edges: int) -> float:
    """The friction of the ``m``-edge polygon circumscribed about the circle of radius mu."""
    return friction / math.cos(math.pi / cone_edges)


@dataclass(frozen=True)
class CoulombOutcome:
    """Per candidate (V rows) under the true friction law.

    Attributes
    ----------
    feasible : (V,) bool
    margin : (V,) float
        The certificate's smallest slack (a lower bound of the conic margin ``t*``, equal to it
        where the conic program decided); 0 where not feasible.
    conic : (V,) float
        Where the conic program decided: ``t*`` (clarabel) or, where a compiled decision did
        (:mod:`planner.closure._conic_kernels`, ``_soft_conic_kernels``), a number on ``t*``'s
        side of ``tol.conic``: the accepted forces' least slack (``<= t*``), or a value
        ``<= tol.conic`` that proves ``t* <= tol.conic``; ``nan`` elsewhere.
    forces : (V, k + 1, d) float
        The certificate's local forces where feasible (fixed contacts first), 0 elsewhere.
    decided_by : (V,) int8
        ``INSCRIBED_ACCEPT``, ``CONIC_ACCEPT``, ``CIRCUMSCRIBED_REJECT``, ``CONIC_REJECT`` or
        ``FIXED_CLOSURE``.
    n_conic : int
        Candidates decided by the conic program.
    uncertified : int
        Candidates whose conic optimum exceeded ``tol.conic`` but whose solution did not pass
        the certificate check (counted as not force closure; expected 0, reported so that it
        never passes unseen).
    fixed_cone : FixedCone
        The inscribed fixed cone.
    fixed_wrenches : (k m, 6) float
        Its generators.
    n_separated : int
        Hard fingers: candidates the inscribed test did not accept that a separating
        direction rejected (:func:`separating_bounds`: a facet of the circumscribed fixed cone
        against the candidate's own Coulomb cone) before the circumscribed polygon test;
        counted under ``CIRCUMSCRIBED_REJECT``.
    """

    feasible: BoolArray
    margin: FloatArray
    conic: FloatArray
    forces: FloatArray
    decided_by: npt.NDArray[np.int8]
    n_conic: int
    uncertified: int
    fixed_cone: FixedCone
    fixed_wrenches: FloatArray
    n_separated: int = 0


def coulomb_test(
    fp: FloatArray,
    fn: FloatArray,
    cp: FloatArray,
    cn: FloatArray,
    friction: float,
    cone_edges: int,
    gamma: float,
    center: FloatArray,
    torque_scale: float,
    tol: Tolerances,
    certifier: Certifier | None = None,
    fixed_wrenches: FloatArray | None = None,
    fixed_cone: FixedCone | None = None,
) -> CoulombOutcome:
    """Decide every candidate under Coulomb friction (module docstring).

    Parameters
    ----------
    fp, fn : (k, 3) float
        Fixed contacts (metres) and outward unit normals; their wrenches have rank 6.
    cp, cn : (V, 3) float
        Candidates.
    friction : float
    cone_edges : int
        Edges of the bracketing linearisations.
    gamma : float, metres
        Torsional friction (0: hard fingers).
    center : (3,) float, metres
    torque_scale : float, metres
    certifier : callable, optional
        Finds, for wrenches ``g`` (U, 6) with ``-g`` inside the inscribed fixed cone, bases of
        fixed generators (the exact mode's ray shooting); returns (indices (U, 6), ``B^-1 g``
        (U, 6), margins, found (U,)). Without it (or where it finds none) a non-negative least
        squares per candidate.
    fixed_wrenches : (k m, 6) float, optional
        The fixed contacts' inscribed primitive wrenches, when the caller has them.
    fixed_cone : FixedCone, optional
        Their cone (:func:`planner.closure.cone.cached_fixed_cone` of ``fixed_wrenches``),
        when the caller has it.

    Returns
    -------
    CoulombOutcome
    """
    soft = gamma > 0
    gp = gamma / torque_scale
    k = len(fp)
    flat_in = (
        primitive_wrenches(fp, fn, friction, cone_edges, center, torque_scale).reshape(-1, 6)
        if fixed_wrenches is None
        else fixed_wrenches
    )
    cone_in = cached_fixed_cone(flat_in, tol) if fixed_cone is None else fixed_cone
    fixed_basis, cand_basis = (
        _columns(p, n, center, torque_scale, soft) for p, n in ((fp, fn), (cp, cn))
    )
    out = _Work(fixed_basis, cand_basis, friction, gp, tol)
    # hard fingers with the compiled conic decision: no refined round, the decision is cheaper
    compiled = not soft and _conic_kernels.ready()
    # soft fingers with theirs: neither the refined round nor the inscribed prisms either
    soft_compiled = soft and _soft_conic_kernels.ready()

    # 1. inscribed: a solution there is a Coulomb solution; 2. circumscribed: no solution
    # there means none under Coulomb
    n_separated = 0
    if compiled:
        inside, witness, depth, rejected, n_separated = _hard_brackets(
            out, cone_in, fp, fn, cp, cn, cone_edges, center, torque_scale
        )
    elif soft_compiled:
        inside, witness, depth, rejected = _soft_brackets(
            cone_in, cp, cn, friction, cone_edges, center, torque_scale, tol
        )
    else:
        inside, witness, depth, rejected = _brackets(
            cone_in, fp, fn, cp, cn, friction, cone_edges, gamma, center, torque_scale, tol
        )  # fmt: skip
    out.decided[rejected] = CIRCUMSCRIBED_REJECT
    maybe = ~inside & ~rejected

    # certificates of the inscribed acceptances (strictly interior linearised witnesses)
    acc = np.flatnonzero(inside)
    if len(acc):
        f_acc = _interior_certificates(
            flat_in, cand_basis[acc], witness[acc], depth[acc], k, cone_edges, friction, out.d,
            certifier,
        )  # fmt: skip
        valid = out.accept(acc, f_acc, FIXED_CLOSURE if cone_in.full_space else INSCRIBED_ACCEPT)
        maybe[acc[~valid]] = True

    # 3. the conic program for the rest: hard fingers by the compiled decision first, clarabel
    # for what it leaves undecided (or whose forces fail the check)
    gap = np.flatnonzero(maybe)
    rest = _compiled_conic(out, gap) if compiled else gap
    if soft_compiled:
        rest = _compiled_soft_conic(out, rest)
    uncertified = _clarabel_conic(out, rest, fixed_basis, cand_basis, friction, gp, tol)
    return CoulombOutcome(
        out.feasible,
        out.margin,
        out.conic,
        out.forces,
        out.decided,
        int(np.count_nonzero(maybe)),
        uncertified,
        cone_in,
        flat_in,
        n_separated,
    )


def _columns(
    points: FloatArray, normals: FloatArray, center: FloatArray, torque_scale: float, soft: bool
) -> FloatArray:
    """(n, d, 6) float: :func:`planner.closure.coulomb.contact_basis` from the compiled section
    wrenches (the same columns once the kernels are warm; soft: :func:`soft_basis`)."""
    if soft:
        return soft_basis(points, normals, center, torque_scale)
    return section_basis_wrenches(points, normals, center, torque_scale)


def _clarabel_conic(
    out: _Work,
    gap: IntArray,
    fixed_basis: FloatArray,
    cand_basis: FloatArray,
    friction: float,
    gp: float,
    tol: Tolerances,
) -> int:
    """Decide the candidates ``gap`` by the conic program (clarabel, one solve each): accepted
    where ``t* > tol.conic`` and its forces pass the check, rejected otherwise. Returns how many
    had ``t*`` above the level but forces that failed the check (rejected: uncertified)."""
    if len(gap) == 0:
        return 0
    t, sol = coulomb_margins(fixed_basis, cand_basis[gap], friction, gp)
    out.conic[gap] = t
    above = t > tol.conic
    valid = out.accept(gap[above], sol[above], CONIC_ACCEPT)
    out.decided[gap[~above]] = CONIC_REJECT
    out.decided[gap[above][~valid]] = CONIC_REJECT
    return int((~valid).sum())


def separating_bounds(
    fixed: FloatArray, candidates: FloatArray, directions: FloatArray, friction: float
) -> tuple[FloatArray, IntArray]:
    """Upper bounds of each candidate's conic margin ``t*`` from separating directions.

    For a direction ``y`` (6,) and a contact with wrench columns ``B`` (3, 6), let ``u = B y``
    (its components along ``n_in``, ``t1``, ``t2``), ``q = u_n + mu ||u_t||`` (the largest
    ``y . w`` over the contact's Coulomb cone per unit normal force) and ``r = ||u_t||``.
    Every balanced force set with unit total normal force and every slack ``>= t > 0`` has
    ``f_n >= 0`` and ``0 = y . G f <= sum_i f_n,i q_i - t sum_i r_i``, so ``t* <= max_i q_i /
    sum_i r_i`` (the bound of the compiled decision, :mod:`planner.closure._conic_kernels`);
    a bound ``<= tol.conic`` proves the grasp is not force closure.

    Parameters
    ----------
    fixed : (k, 3, 6) float
        The fixed contacts' wrench columns (:func:`planner.closure.coulomb.contact_basis`).
    candidates : (U, 3, 6) float
    directions : (D, 6) float
        Candidate separating directions (any scale: the bound does not depend on it).
    friction : float

    Returns
    -------
    bound : (U,) float
        The least bound over the directions (``-inf`` where a direction has ``q < 0`` at
        every contact and ``r = 0`` at every one, ``inf`` with no directions).
    best : (U,) int
        The direction that gave it (-1 with no directions).
    """
    u = len(candidates)
    if len(directions) == 0 or u == 0:
        return np.full(u, np.inf), np.full(u, -1, dtype=np.intp)
    fixed_q, fixed_r = _support(fixed, directions, friction)  # (k, D)
    cand_q, cand_r = _support(candidates, directions, friction)  # (U, D)
    top = np.maximum(fixed_q.max(axis=0)[None, :], cand_q)
    spread = fixed_r.sum(axis=0)[None, :] + cand_r
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where(spread > 0, top / spread, np.where(top < 0, -np.inf, np.inf))
    best = np.argmin(bound, axis=1)
    return bound[np.arange(u), best], best


def _support(
    basis: FloatArray, directions: FloatArray, friction: float
) -> tuple[FloatArray, FloatArray]:
    """``q`` and ``r`` of :func:`separating_bounds` for contacts ``basis`` (n, 3, 6) and
    ``directions`` (D, 6): two (n, D) arrays."""
    comp = basis @ directions.T  # (n, 3, D)
    r = np.sqrt(comp[:, 1] ** 2 + comp[:, 2] ** 2)
    return comp[:, 0] + friction * r, r


#: relative slack of a generator on the supporting side of a refitted facet
#: (:func:`_circumscribed_facets`)
REFIT_SLACK = 1e-10


def _circumscribed_facets(
    cone_in: FixedCone,
    fp: FloatArray,
    fn: FloatArray,
    friction: float,
    cone_edges: int,
    center: FloatArray,
    torque_scale: float,
    tol: Tolerances,
) -> FloatArray:
    """(F, 6) float: facets of the hard fixed contacts' circumscribed cone, refitted from the
    inscribed cone's cells (:func:`planner.closure._conic_kernels.refit_facets`: the
    hyperplane through the same five generators of the circumscribed polygons, kept where
    it supports the circumscribed cone; no hull). Where the two cones' faces differ some
    facets are missing: the cone they bound contains the circumscribed one, so what they
    reject stays rejected, the rest goes on to the conic decision."""
    mu_out = circumscribed_friction(friction, cone_edges)
    flat_out = primitive_wrenches(fp, fn, mu_out, cone_edges, center, torque_scale).reshape(-1, 6)
    if len(cone_in.cells) == 0:  # no cells to refit (another lineality space): the hull's
        cone_out = cached_fixed_cone(flat_out, tol)
        return np.zeros((0, 6)) if cone_out.full_space else cone_out.facets
    return _conic_kernels.refit_facets(flat_out, cone_in.cells, REFIT_SLACK, tol.facet_dedupe)


def _hard_brackets(
    out: _Work,
    cone_in: FixedCone,
    fp: FloatArray,
    fn: FloatArray,
    cp: FloatArray,
    cn: FloatArray,
    cone_edges: int,
    center: FloatArray,
    torque_scale: float,
) -> tuple[BoolArray, FloatArray, FloatArray, BoolArray, int]:
    """The brackets of hard fingers with the compiled kernels: the inscribed test, then for
    the candidates it does not accept the facets of the circumscribed fixed cone as
    separating directions against each candidate's own Coulomb cone (compiled,
    :func:`separating_bounds`: most rejections cost a few dot products, and the true cone is
    smaller than the circumscribed polygon), then the circumscribed polygon test for the
    rest on the facet values the directions computed (one compiled scan,
    :func:`planner.closure._conic_kernels.circumscribed`; its rejections are the exact
    test's). Returns accepted (V,), witness (V, 2), margin (V,), rejected (V,) and how many
    the directions rejected."""
    tol, friction = out.tol, out.friction
    inside, witness, depth = _inscribed(
        cone_in, cp, cn, friction, cone_edges, center, torque_scale, tol
    )
    rejected = np.zeros(len(cp), dtype=bool)
    todo = np.flatnonzero(~inside)
    if len(todo) == 0:
        return inside, witness, depth, rejected, 0
    facets = _circumscribed_facets(cone_in, fp, fn, friction, cone_edges, center, torque_scale, tol)
    if len(facets) == 0:
        return inside, witness, depth, rejected, 0
    verts = _circumscribed_vertices(friction, cone_edges).copy()  # the kernels' writable input
    status = _conic_kernels.circumscribed(
        out.fixed_basis, out.cand_basis, todo, facets, friction, tol.conic, verts, tol.strict
    )
    rejected[todo] = status != _conic_kernels.OPEN
    separated = int(np.count_nonzero(status == _conic_kernels.SEPARATED))
    return inside, witness, depth, rejected, separated


@functools.lru_cache(maxsize=64)
def _circumscribed_vertices(friction: float, cone_edges: int) -> FloatArray:
    """(m, 2) float, read-only: the circumscribed polygon's vertices
    (:func:`planner.closure.exact.polygon_vertices` of :func:`circumscribed_friction`), made
    once per ``(friction, m)``."""
    verts = polygon_vertices(circumscribed_friction(friction, cone_edges), cone_edges)
    verts.flags.writeable = False
    return verts


def _compiled_conic(out: _Work, gap: IntArray) -> IntArray:
    """Decide the candidates ``gap`` by the compiled margin decision
    (:mod:`planner.closure._conic_kernels`, hard fingers): its accepted forces are checked
    like every certificate, its rejections carry their proof (an upper bound of ``t*`` at most
    ``tol.conic``). Returns the candidates left for clarabel (undecided, or forces that failed
    the check)."""
    if len(gap) == 0:
        return gap
    status, value, forces = _conic_kernels.decide(
        out.fixed_basis, out.cand_basis[gap], out.friction, out.tol.conic
    )
    return _take_conic(out, gap, status, value, forces)


def _compiled_soft_conic(out: _Work, gap: IntArray) -> IntArray:
    """Decide the soft candidates ``gap`` by the compiled margin decision
    (:mod:`planner.closure._soft_conic_kernels`) on the columns with the torsion times
    ``gamma'``: its accepted forces, scaled back, are checked like every certificate, its
    rejections carry their proof (an upper bound of ``t*`` at most ``tol.conic``). Returns the
    candidates left for clarabel (undecided, or forces that failed the check)."""
    if len(gap) == 0:
        return gap
    fixed, cands = out.fixed_basis.copy(), out.cand_basis[gap]
    fixed[:, 3] *= out.gp
    cands[:, 3] *= out.gp
    status, value, forces = _soft_conic_kernels.decide(fixed, cands, out.friction, out.tol.conic)
    forces[..., 3] *= out.gp  # the torsion tau' / rho from the kernel's tau' / gamma'
    return _take_conic(out, gap, status, value, forces)


def _take_conic(
    out: _Work, gap: IntArray, status: IntArray, value: FloatArray, forces: FloatArray
) -> IntArray:
    """Record a compiled conic decision of the candidates ``gap`` (the hard or the soft
    kernel's, one status code set): every margin, the accepted forces checked as certificates,
    the rejections; returns the candidates left for clarabel (undecided, or forces that failed
    the check)."""
    out.conic[gap] = value
    acc = status == _conic_kernels.ACCEPT
    valid = out.accept(gap[acc], forces[acc], CONIC_ACCEPT)
    rej = status == _conic_kernels.REJECT
    out.decided[gap[rej]] = CONIC_REJECT
    left = ~rej
    left[np.flatnonzero(acc)[valid]] = False
    return gap[left]


def _brackets(
    cone_in: FixedCone,
    fp: FloatArray,
    fn: FloatArray,
    cp: FloatArray,
    cn: FloatArray,
    friction: float,
    cone_edges: int,
    gamma: float,
    center: FloatArray,
    torque_scale: float,
    tol: Tolerances,
) -> tuple[BoolArray, FloatArray, FloatArray, BoolArray]:
    """The brackets without the compiled kernels: the inscribed and circumscribed tests, then
    both again with only the candidate's polygon refined to ``REFINED_EDGES`` (the fixed cones
    unchanged) for the candidates still open, and for soft fingers their inscribed prisms:
    accepted (V,), witness (V, 2) (soft: (V, 3), the torsion last), margin (V,), rejected
    (V,)."""
    inside, witness, depth = _inscribed(
        cone_in, cp, cn, friction, cone_edges, center, torque_scale, tol
    )
    rejected = np.zeros(len(cp), dtype=bool)
    for cand_edges in (cone_edges, REFINED_EDGES):
        if cand_edges > cone_edges and not cone_in.full_space:
            sub = np.flatnonzero(~inside & ~rejected)
            res = exact_test(
                cone_in, cp[sub], cn[sub], friction, cand_edges, center, torque_scale, tol
            )
            ok = res.feasible
            inside[sub[ok]], witness[sub[ok]], depth[sub[ok]] = (
                True,
                res.witness[ok],
                res.margin[ok],
            )
        sub = np.flatnonzero(~inside & ~rejected)
        out = _circumscribed_rejects(
            fp,
            fn,
            cp[sub],
            cn[sub],
            friction,
            cone_edges,
            cand_edges,
            gamma,
            center,
            torque_scale,
            tol,
        )
        rejected[sub[out]] = True
    if gamma > 0 and not cone_in.full_space:
        witness = np.hstack([witness, np.zeros((len(cp), 1))])
        for angle in SOFT_INSCRIBED_ANGLES:
            sub = np.flatnonzero(~inside & ~rejected)
            res = prism_exact_test(
                cone_in,
                cp[sub],
                cn[sub],
                math.cos(angle) * friction,
                cone_edges,
                math.sin(angle) * gamma / torque_scale,
                center,
                torque_scale,
                tol,
            )
            ok = res.feasible
            inside[sub[ok]], witness[sub[ok]], depth[sub[ok]] = (
                True,
                res.witness[ok],
                res.margin[ok],
            )
    return inside, witness, depth, rejected


def _soft_brackets(
    cone_in: FixedCone,
    cp: FloatArray,
    cn: FloatArray,
    friction: float,
    cone_edges: int,
    center: FloatArray,
    torque_scale: float,
    tol: Tolerances,
) -> tuple[BoolArray, FloatArray, FloatArray, BoolArray]:
    """The brackets of soft fingers with the compiled soft decision: the inscribed test (the
    hard polygons) only, no circumscribed prism test. Every candidate it does not accept goes
    to :func:`planner.closure._soft_conic_kernels.decide`, whose remembered directions reject
    most of them in a few dot products each (on ``bench/friction.py``'s torus1225 sets 734-963
    of the 829-1093 it leaves): cheaper than the circumscribed prisms' hull and prism test,
    which reject the same candidates (both are proofs of ``t* <= 0``; what either leaves
    undecided goes to clarabel). Returns accepted (V,), witness (V, 2), margin (V,) and
    rejected (V,; all False)."""
    inside, witness, depth = _inscribed(
        cone_in, cp, cn, friction, cone_edges, center, torque_scale, tol
    )
    return inside, witness, depth, np.zeros(len(cp), dtype=bool)


def _inscribed(
    cone: FixedCone,
    cp: FloatArray,
    cn: FloatArray,
    friction: float,
    cone_edges: int,
    center: FloatArray,
    torque_scale: float,
    tol: Tolerances,
) -> tuple[BoolArray, FloatArray, FloatArray]:
    """The inscribed exact test: accepted (V,), witness (V, 2), margin (V,; inf when the fixed
    contacts are already force closure)."""
    if cone.full_space:
        return np.ones(len(cp), dtype=bool), np.zeros((len(cp), 2)), np.full(len(cp), np.inf)
    res = exact_test(cone, cp, cn, friction, cone_edges, center, torque_scale, tol)
    return res.feasible, res.witness, res.margin


class _Work:
    """The per-candidate arrays of :func:`coulomb_test`, filled as candidates are decided."""

    def __init__(
        self,
        fixed_basis: FloatArray,
        cand_basis: FloatArray,
        friction: float,
        gp: float,
        tol: Tolerances,
    ) -> None:
        n_cand, k, d = len(cand_basis), len(fixed_basis), fixed_basis.shape[1]
        self.fixed_basis, self.cand_basis = fixed_basis, cand_basis
        self.friction, self.gp, self.tol = friction, gp, tol
        self.d = d
        self.fixed_sv: tuple[float, float] | None = None
        self.feasible = np.zeros(n_cand, dtype=bool)
        self.decided = np.zeros(n_cand, dtype=np.int8)
        self.margin = np.zeros(n_cand)
        self.conic = np.full(n_cand, np.nan)
        self.forces = np.zeros((n_cand, k + 1, d))

    def accept(self, rows: IntArray, forces: FloatArray, code: int) -> BoolArray:
        """Check the certificates ``forces`` (U, k + 1, d) of candidates ``rows`` and accept
        those that pass (with ``code``); returns which passed."""
        if len(rows) == 0:
            return np.zeros(0, dtype=bool)
        if self.fixed_sv is None:
            self.fixed_sv = fixed_singular_values(self.fixed_basis)
        valid, slack = check_forces_candidates(
            self.fixed_basis,
            self.cand_basis[rows],
            forces,
            self.friction,
            self.gp,
            self.tol,
            self.fixed_sv,
        )
        ok = rows
        if not valid.all():  # the usual case needs no second gather
            ok, forces, slack = rows[valid], forces[valid], slack[valid]
        self.feasible[ok] = True
        self.forces[ok] = forces
        self.margin[ok] = slack
        self.decided[ok] = code
        return valid


def _circumscribed_rejects(
    fp: FloatArray,
    fn: FloatArray,
    cp: FloatArray,
    cn: FloatArray,
    friction: float,
    cone_edges: int,
    cand_edges: int,
    gamma: float,
    center: FloatArray,
    torque_scale: float,
    tol: Tolerances,
) -> BoolArray:
    """(U,) bool: the candidates the circumscribed linearisation rejects (the fixed contacts'
    polygons of friction ``mu / cos(pi / m)``, the candidate's of ``cand_edges`` edges
    circumscribed too; soft fingers: their prisms with ``+-gamma'``)."""
    mu_out = circumscribed_friction(friction, cone_edges)
    mu_cand = circumscribed_friction(friction, cand_edges)
    flat_out = primitive_wrenches(fp, fn, mu_out, cone_edges, center, torque_scale, gamma).reshape(
        -1, 6
    )
    cone_out = cached_fixed_cone(flat_out, tol)
    if cone_out.full_space or len(cp) == 0:
        return np.zeros(len(cp), dtype=bool)
    if gamma > 0:
        res = prism_exact_test(
            cone_out, cp, cn, mu_cand, cand_edges, gamma / torque_scale, center, torque_scale, tol
        )
    else:
        res = exact_test(cone_out, cp, cn, mu_cand, cand_edges, center, torque_scale, tol)
    return ~res.feasible


Certifier = Callable[[FloatArray], tuple[IntArray, FloatArray, FloatArray, BoolArray]]


def _interior_certificates(
    flat: FloatArray,
    cand_basis: FloatArray,
    witness: FloatArray,
    depth: FloatArray,
    k: int,
    m: int,
    friction: float,
    d: int,
    certifier: Certifier | None,
) -> FloatArray:
    """(U, k + 1, d) local forces strictly inside the inscribed cones balancing each accepted
    candidate's witness (U, 2) ``(x1, x2)``, or (U, 3) ``(x1, x2, s)`` for soft fingers
    (:func:`planner.closure.coulomb.interior_forces`, vectorised: the
    shifted targets go to ``certifier`` first); rows left at 0 where none was found (they
    then fail the check)."""
    n = len(cand_basis)
    dims = witness.shape[1]  # 2, or 3 for soft (the torsion of a prism witness)
    compiled = d == 3 and dims == 2 and _conic_kernels.ready()
    if compiled:  # the same sums in one compiled loop
        target, e = _conic_kernels.interior_targets(cand_basis, witness, depth, flat.sum(axis=0))
    else:
        g = cand_basis[:, 0] + np.einsum("uj,uji->ui", witness, cand_basis[:, 1 : dims + 1])
        total = flat.sum(axis=0) + cand_basis[:, 0]  # (U, 6): S + g_n
        norm = np.maximum(np.sqrt(np.einsum("ui,ui->u", total, total)), 1e-300)
        e = 0.25 * np.where(np.isfinite(depth), depth, 2.0 * norm) / norm
        target = g + e[:, None] * total  # -target is inside the fixed cone
    idx = np.zeros((n, 6), dtype=np.intp)
    coef = np.zeros((n, 6))
    found = np.zeros(n, dtype=bool)
    if certifier is not None:
        idx[:], coef[:], _, found[:] = certifier(target)
        coef *= -1.0  # the weights -B^-1 target
    weights, solved = _nnls_weights(flat, target, found)  # where the certifier found none
    local_edges = _local_edges(m, friction).copy()  # the kernels' writable input
    if compiled:  # the same sums in one compiled loop
        return _conic_kernels.interior_forces(
            idx, coef, weights, ~found, found | solved, e, witness, local_edges, k
        )
    rows = np.flatnonzero(found)
    weights[rows[:, None], idx[rows]] = coef[rows]
    weights += e[:, None]
    f = np.zeros((n, k + 1, d))
    f[:, :k, :3] = (weights.reshape(n * k, m) @ local_edges).reshape(n, k, 3)
    f[:, k, 0] = 1.0 + e
    f[:, k, 1 : dims + 1] = witness
    f /= f[:, :, 0].sum(axis=1)[:, None, None]
    f[~(found | solved)] = 0.0
    return f


@functools.lru_cache(maxsize=64)
def _local_edges(m: int, friction: float) -> FloatArray:
    """(m, 3) float, read-only: ``(f_n, f_t1, f_t2)`` of each unit edge of the ``m``-edge
    inscribed cone of ``friction`` (made once per ``(m, friction)``)."""
    theta = cone_angles(m)
    edges = np.stack(
        [np.ones(m), friction * np.cos(theta), friction * np.sin(theta)], axis=1
    ) / math.sqrt(1.0 + friction * friction)
    edges.flags.writeable = False
    return edges


def _nnls_weights(
    flat: FloatArray, target: FloatArray, found: BoolArray
) -> tuple[FloatArray, BoolArray]:
    """For each row of ``target`` (U, 6) not ``found``: non-negative weights of the fixed
    generators ``flat`` (N, 6) with ``flat^T a = -target`` (non-negative least squares, kept
    where its residual is small). Returns the weights (U, N; 0 elsewhere) and where they were
    kept (U,) bool."""
    out = np.zeros((len(target), len(flat)))
    solved = np.zeros(len(target), dtype=bool)
    for i in np.flatnonzero(~found):
        a, residual = nnls(flat.T, -target[i])
        if residual <= 1e-9 * max(float(np.linalg.norm(target[i])), 1e-300):
            out[i], solved[i] = a, True
    return out, solved


def coulomb_min_friction_of(
    fp: FloatArray,
    fn: FloatArray,
    cp: FloatArray,
    cn: FloatArray,
    friction: float,
    gamma: float,
    center: FloatArray,
    torque_scale: float,
    feasible: BoolArray,
) -> FloatArray:
    """(V,) float: :func:`planner.closure.coulomb.coulomb_min_friction` of the feasible
    candidates, ``nan`` for the others."""
    soft = gamma > 0
    out = np.full(len(cp), np.nan)
    ok = np.flatnonzero(feasible)
    if len(ok):
        out[ok] = coulomb_min_friction(
            contact_basis(fp, fn, center, torque_scale, soft),
            contact_basis(cp[ok], cn[ok], center, torque_scale, soft),
            friction,
            gamma / torque_scale,
        )
    return out
