"""Where can the n-th finger go? The public entry point :func:`nth_finger`."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any, Literal, cast

import numpy as np
import numpy.typing as npt
from scipy.optimize import linprog

from planner._threads import blas_single_unless
from planner._types import BoolArray, FloatArray, IntArray
from planner.closure import _basis_kernels, _frame_kernels
from planner.closure.bases import (
    BasisSet,
    PullingCover,
    basis_margins,
    cover_apexes,
    exact_margins,
    pulling_certificates,
    pulling_cover,
    pulling_pool,
    select_all,
    select_lp_margin,
    select_random,
    triangulation_pool,
)
from planner.closure.bracket import (
    BRACKET_EDGES,
    CoulombOutcome,
    circumscribed_friction,
    coulomb_test,
)
from planner.closure.certificates import Certificate
from planner.closure.classic import wrench_rank
from planner.closure.cone import FixedCone, cached_fixed_cone, cone_derived, cone_key
from planner.closure.contact_model import ContactModel, FrictionModel
from planner.closure.coulomb import (
    CoulombCertificate,
    check_forces_candidates,
    contact_basis,
    make_certificate,
)
from planner.closure.exact import exact_test, polygon_vertices, section_basis_wrenches
from planner.closure.prism import (
    covering_bases,
    not_spanning,
    prism_exact_test,
    prism_random_witnesses,
    soft_basis,
    spanning_cover,
)
from planner.closure.soft_fixed import soft_fixed_forces, soft_fixed_proof
from planner.closure.sufficient import candidate_wrenches, sufficient_test
from planner.closure.verdict import DecidedBy
from planner.closure.wrenches import primitive_wrenches
from planner.config import DEFAULT_TOLERANCES, Tolerances
from planner.errors import DegenerateContactsError, InputError
from planner.limits import (
    BASES,
    CONE_EDGES,
    FRICTION,
    FRICTION_MODELS,
    SEED,
    TORQUE_SCALE,
)
from planner.validation import (
    MAX_COORDINATE,
    as_rows,
    as_vector,
    bounded_float,
    bounded_int,
    checked_torsional_friction,
    choice,
    unit_normals,
)

Method = Literal["exact", "sufficient"]
Selection = Literal["lp_margin", "random", "all"]

Certifier = Callable[[FloatArray], tuple[IntArray, FloatArray, FloatArray, BoolArray]]


#: candidates sampled as targets by the lp_margin selection
_TARGET_SAMPLE = 1024
#: fresh random witnesses tried for a candidate no basis certifies
_WITNESS_RETRIES = 3
#: up to this many wrenches left after the first pools go to the LP before the other pools
_LP_FIRST = 16
#: random bases tried for wrenches that no triangulation cell certifies
_FALLBACK_BASES = 4000
#: at most this many of their wrenches are scored (a seeded subsample beyond it)
_TARGET_WRENCHES = 2048
#: the fixed wrenches skip the SVD of wrench_rank when a lower bound of their singular value
#: ratio exceeds the rank threshold this many times (the SVD's own error, a few ulps of s_max,
#: and the bound's, are far smaller)
_RANK_MARGIN = 1000.0


@dataclass(frozen=True)
class NthFingerResult:
    """Verdict for every candidate location of the n-th finger.

    Attributes
    ----------
    feasible : (V,) bool
        The grasp (fixed contacts plus this candidate) is force closure. With
        ``method="sufficient"`` only the accepted candidates are True; the rest are unknown.
    margin : (V,) float
        Positive exactly where feasible. Exact method: the distance from ``-g`` to the boundary of
        the fixed cone ``C`` for the certificate wrench ``g`` (normalised wrench units, unit normal
        force). Sufficient method: the distance from ``-g`` to the boundary of the certificate
        basis's simplicial cone (a lower bound of the former), which is also
        what both methods report when the fixed contacts are already force closure (the depth
        in ``C = R^6`` is infinite). 0 where not feasible.
    certificate_basis : (V, 6, 2) int
        ``(contact, edge)`` pairs of each feasible candidate's basis; -1 elsewhere (and for
        every candidate when ``certify=False``).
    certificate_wrench : (V, 6) float
        The candidate's witness wrench ``g`` (unit normal force) where feasible; 0 elsewhere.
    certificate_coefficients : (V, 6) float
        ``B^-1 g`` (all negative where feasible); 0 elsewhere.
    decided_by : (V,) int8
        How each verdict was reached: a :class:`DecidedBy` code (``DECIDED_BY`` says each).
    fixed_force_closure : bool
        The fixed contacts alone are force closure (then every candidate is feasible).
    method, selection : str
    n_bases : int
        Bases used by the sufficient test (0 for the exact method).
    n_facets : int
        Facets of the fixed cone.
    uncertified : int
        Feasible candidates for which no certificate basis was found (expected 0; non-zero only
        when the whole feasible part of a candidate's cone lies on a wall between simplicial cones).
    friction, cone_edges, center, torque_scale
        The physics used (``center`` (3,) metres, ``torque_scale`` metres).
    timings_ms : mapping str -> float
        Wall time per stage.
    fixed_cone : FixedCone
        Facets of the fixed contacts' cone, for follow-up queries on the same fixed contacts
        (:func:`planner.closure.exact.min_friction`).
    fixed_wrenches : (k m, 6) float
        The fixed contacts' primitive wrenches (row ``contact * m + edge``; soft fingers
        linearised: ``contact * 2 m + edge``), the generators of ``fixed_cone`` (and the key of
        its cache, :func:`planner.closure.cone.cone_key`). Under Coulomb: the inscribed ones.
    friction_model : str
        ``"linearized"`` or ``"coulomb"`` (then ``certificate_*`` stay empty and
        :meth:`coulomb_certificate` holds the certificates; ``margin`` is the certificate's
        smallest contact slack, see :class:`planner.closure.bracket.CoulombOutcome`).
    torsional_friction : float, metres
        gamma (0: hard fingers).
    n_conic : int
        Candidates the Coulomb mode decided by a conic program (the rest: its two bracketing
        linearisations); 0 when linearised.
    conic_margin : (V,) float or None
        Coulomb: the conic optimum ``t*`` where the program ran, ``nan`` elsewhere.
    coulomb_forces : (V, k + 1, d) float or None
        Coulomb: each feasible candidate's certificate forces (fixed contacts first).
    fixed_points, fixed_normals : (k, 3) float or None
        The fixed contacts as checked (for certificates).
    """

    feasible: BoolArray
    margin: FloatArray
    certificate_basis: IntArray
    certificate_wrench: FloatArray
    certificate_coefficients: FloatArray
    decided_by: np.ndarray
    fixed_force_closure: bool
    method: str
    selection: str
    n_bases: int
    n_facets: int
    uncertified: int
    friction: float
    cone_edges: int
    center: FloatArray
    torque_scale: float
    timings_ms: MappingProxyType[str, float] = field(default_factory=lambda: MappingProxyType({}))
    fixed_cone: FixedCone | None = field(default=None, repr=False, compare=False)
    fixed_wrenches: FloatArray | None = field(default=None, repr=False, compare=False)
    friction_model: str = "linearized"
    torsional_friction: float = 0.0
    n_conic: int = 0
    conic_margin: FloatArray | None = field(default=None, repr=False, compare=False)
    coulomb_forces: FloatArray | None = field(default=None, repr=False, compare=False)
    fixed_points: FloatArray | None = field(default=None, repr=False, compare=False)
    fixed_normals: FloatArray | None = field(default=None, repr=False, compare=False)
    points: FloatArray | None = field(default=None, repr=False, compare=False)
    normals: FloatArray | None = field(default=None, repr=False, compare=False)

    @property
    def contact(self) -> ContactModel:
        """The contact model used, in its frame (``center``, ``torque_scale``)."""
        return ContactModel(
            self.friction,
            self.cone_edges,
            self.friction_model,  # type: ignore[arg-type]
            self.torsional_friction,
            self.center,
            self.torque_scale,
        )

    def coulomb_certificate(self, candidate: int) -> CoulombCertificate | None:
        """The Coulomb certificate of one candidate (``friction_model="coulomb"``), or None
        where it is not feasible or the model is linearised."""
        if self.coulomb_forces is None or not self.feasible[candidate]:
            return None
        assert self.fixed_points is not None and self.fixed_normals is not None
        assert self.points is not None and self.normals is not None
        soft = self.torsional_friction > 0
        basis = contact_basis(
            np.vstack([self.fixed_points, self.points[candidate : candidate + 1]]),
            np.vstack([self.fixed_normals, self.normals[candidate : candidate + 1]]),
            self.center,
            self.torque_scale,
            soft,
        )
        return make_certificate(
            candidate,
            basis,
            self.coulomb_forces[candidate],
            self.friction,
            self.torsional_friction / self.torque_scale,
        )

    def certificate(self, candidate: int) -> Certificate | None:
        """The certificate of one candidate, or None where it is not feasible."""
        if not self.feasible[candidate] or self.certificate_basis[candidate, 0, 0] < 0:
            return None
        return Certificate(
            candidate=int(candidate),
            basis=self.certificate_basis[candidate].copy(),
            wrench=self.certificate_wrench[candidate].copy(),
            coefficients=self.certificate_coefficients[candidate].copy(),
        )

    @property
    def certificates(self) -> dict[int, Certificate]:
        """A certificate for every feasible candidate, keyed by candidate index."""
        out: dict[int, Certificate] = {}
        for i in np.flatnonzero(self.feasible):
            cert = self.certificate(int(i))
            if cert is not None:
                out[int(i)] = cert
        return out


def _select(
    selection: str,
    flat: FloatArray,
    count: int,
    cand: FloatArray,
    cone: FixedCone,
    rng: np.random.Generator,
    tol: Tolerances,
) -> tuple[BasisSet, BasisSet | None]:
    """The selected bases, and the triangulation pool when it was built."""
    if selection == "random":
        return select_random(flat, count, rng, tol), None
    if selection == "all":
        return select_all(flat, rng, tol), None
    pool = triangulation_pool(flat, rng, tol)
    n_sample = min(len(cand), _TARGET_SAMPLE)
    sample = np.sort(rng.permutation(len(cand))[:n_sample])
    targets = cand[sample].reshape(-1, 6)
    groups = np.repeat(np.arange(n_sample), cand.shape[1])
    keep = np.flatnonzero(cone.depth(-targets) > tol.strict)
    if len(keep) > _TARGET_WRENCHES:
        keep = np.sort(rng.choice(keep, _TARGET_WRENCHES, replace=False))
    return select_lp_margin(pool, count, targets[keep], groups[keep], tol), pool


def _lp_basis(flat: FloatArray, g: FloatArray, tol: Tolerances) -> IntArray | None:
    """A basis B with B^-1 g < 0 from a vertex solution of ``W a = -g, a >= 0`` (HiGHS simplex)."""
    res = linprog(np.ones(len(flat)), A_eq=flat.T, b_eq=-g, bounds=(0, None), method="highs-ds")
    if res.status != 0 or res.x is None:
        return None
    support = np.flatnonzero(res.x > 1e-12 * max(float(res.x.max()), 1e-300))
    if len(support) != 6:
        return None
    return support


def _random_witnesses(
    cone: FixedCone,
    points: FloatArray,
    normals: FloatArray,
    mu: float,
    m: int,
    center: FloatArray,
    rho: float,
    tol: Tolerances,
    rng: np.random.Generator,
) -> FloatArray:
    """(U, 6) float: a random witness wrench in each (feasible) candidate's friction cone."""
    basis3 = section_basis_wrenches(points, normals, center, rho)
    if cone.full_space:
        weight = -np.log(rng.random((len(points), m)) + 1e-300)
        x = (weight / weight.sum(axis=1, keepdims=True)) @ polygon_vertices(mu, m)
    else:
        x = exact_test(cone, points, normals, mu, m, center, rho, tol, rng=rng).witness
    return basis3[:, 0] + x[:, 0:1] * basis3[:, 1] + x[:, 1:2] * basis3[:, 2]


def _certify(
    wrenches: FloatArray,
    pools: list[BasisSet],
    flat: FloatArray,
    triangulation: BasisSet | None,
    rng: np.random.Generator,
    tol: Tolerances,
    fallbacks: bool = True,
) -> tuple[IntArray, FloatArray, FloatArray, BoolArray]:
    """Find, for each wrench ``g``, a basis with ``B^-1 g < 0`` strictly (``fallbacks=False``:
    in ``pools`` only, without the LPs, the triangulation and the large random pool).

    Returns
    -------
    indices : (U, 6) int
        Rows of ``flat`` forming each basis.
    coefficients : (U, 6) float
        ``B^-1 g``.
    margins : (U,) float
        The basis margin of ``g`` (see :func:`planner.closure.bases.basis_margins`).
    found : (U,) bool
    """
    n = len(wrenches)
    indices = np.zeros((n, 6), dtype=np.intp)
    coeffs = np.zeros((n, 6))
    found_margin = np.zeros(n)
    found = np.zeros(n, dtype=bool)

    def use(pool: BasisSet) -> None:
        todo = np.flatnonzero(~found)
        if len(todo) == 0 or len(pool) == 0:
            return
        for start in range(0, len(todo), 256):
            part = todo[start : start + 256]
            best = basis_margins(pool, wrenches[part]).argmax(axis=0)  # float32 screening
            value = exact_margins(pool, best, wrenches[part])
            ok = value > tol.strict
            hit = part[ok]
            found_margin[hit] = value[ok]
            indices[hit] = pool.indices[best[ok]]
            coeffs[hit] = np.einsum("uij,uj->ui", pool.inverse[best[ok]], wrenches[hit])
            found[hit] = True

    def lp() -> None:
        for i in np.flatnonzero(~found):
            support = _lp_basis(flat, wrenches[i], tol)
            if support is None:
                continue
            try:
                beta = np.linalg.solve(flat[support].T, wrenches[i])
            except np.linalg.LinAlgError:
                continue
            inv_rows = np.linalg.norm(np.linalg.inv(flat[support].T), axis=1)
            value = float(np.min(-beta / inv_rows))
            if value > tol.strict:
                indices[i], coeffs[i], found_margin[i], found[i] = support, beta, value, True

    for pool in pools:
        use(pool)
    if not fallbacks:
        return indices, coeffs, found_margin, found
    if 0 < (~found).sum() <= _LP_FIRST:
        # a few left: one LP each costs less than building the pools below
        lp()
    if not found.all():
        use(triangulation if triangulation is not None else triangulation_pool(flat, rng, tol))
    if not found.all():
        # wrenches on the walls of every cell so far: a large random pool is off those walls
        use(select_random(flat, _FALLBACK_BASES, rng, tol))
    lp()
    return indices, coeffs, found_margin, found


def _exact_certifier(
    flat: FloatArray,
    cone: FixedCone,
    pools: list[BasisSet],
    triangulation: BasisSet | None,
    rng: np.random.Generator,
    tol: Tolerances,
) -> tuple[Certifier, Certifier]:
    """Two functions finding certificate bases for wrenches ``g`` with ``-g`` in ``int(C)``.

    ``quick``: ray shooting in the pulling triangulations of ``C``
    (:func:`planner.closure.bases.pulling_certificates`, their bases cached per fixed wrench set);
    for
    ``C = R^6`` (no facets), :func:`_certify` with ``pools``. ``thorough``: ``quick``, then
    :func:`_certify` and its fallbacks (the pulling pool, a Delaunay triangulation, random bases,
    an LP) for what it leaves. Wrenches on the walls between cells are left by ``quick``; a
    random witness of the same candidate usually is not on a wall, so callers retry with those
    before paying for ``thorough``.
    """
    covers: list[Callable[[], PullingCover]] = []
    scale = float(np.linalg.norm(flat, axis=1).max())
    if not cone.full_space and len(cone.cells):
        key = cone_key(flat, tol)
        apexes = cone_derived(
            key, "pulling_apexes", lambda: cover_apexes(flat, cone.facets, scale=scale)
        )
        for apex in apexes:

            def build(a: int = apex) -> PullingCover:
                return pulling_cover(flat, cone.facets, cone.cells, a, tol)

            covers.append(
                lambda a=apex, b=build: cone_derived(key, f"pulling_cover_{a}", b)  # type: ignore[misc]
            )
    fallback = list(pools)

    def quick(g: FloatArray) -> tuple[IntArray, FloatArray, FloatArray, BoolArray]:
        if cone.full_space:
            return _certify(g, pools, flat, triangulation, rng, tol)
        return pulling_certificates(covers, cone.facets, g, scale, tol)

    def thorough(g: FloatArray) -> tuple[IntArray, FloatArray, FloatArray, BoolArray]:
        indices, coeffs, margins, found = quick(g)
        rest = np.flatnonzero(~found)
        if len(rest) and not cone.full_space:
            if not fallback:
                fallback.append(pulling_pool(flat, cone.cells, tol=tol))
            idx2, coef2, marg2, found2 = _certify(g[rest], fallback, flat, triangulation, rng, tol)
            indices[rest], coeffs[rest], margins[rest] = idx2, coef2, marg2
            found[rest] = found2
        return indices, coeffs, margins, found

    return quick, thorough


@blas_single_unless("method", "sufficient")  # the sufficient test's large products may thread
def nth_finger(
    fixed_points: object,
    fixed_normals: object,
    points: object,
    normals: object,
    *,
    friction: float = 0.5,
    cone_edges: int = 8,
    center: object,
    torque_scale: float | None = None,
    method: Method = "exact",
    bases: int = 100,
    selection: Selection = "lp_margin",
    seed: int = 0,
    test_wrenches: Literal["cone", "normal"] = "cone",
    certify: bool = True,
    friction_model: FrictionModel = "coulomb",
    torsional_friction: float = 0.0,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> NthFingerResult:
    """Decide, for every candidate location of the n-th finger, whether the grasp is force closure.

    Parameters
    ----------
    fixed_points : (k, 3) float, metres, object frame
        The n-1 fixed fingertip contacts, k >= 2 (usually k >= 3: two contacts reach rank 6 only
        in general position, and three aligned contacts never do).
    fixed_normals : (k, 3) float
        Their outward surface normals (normalised here).
    points : (V, 3) float, metres
        Candidate contact points of the n-th finger.
    normals : (V, 3) float
        Their outward normals.
    friction : float
        Coulomb coefficient mu > 0.
    cone_edges : int
        Edges m >= 3 of each linearised friction cone.
    center : (3,) float, metres
        Centre of mass (torque reference point).
    torque_scale : float, metres, optional
        rho; torques are divided by it. Default: the largest distance from ``center`` to a fixed or
        candidate point (for vertex candidates, the conventional largest distance to a vertex).
        The verdict does not depend on it; margins do.
    method : "exact" or "sufficient"
        ``"sufficient"``: the paper's test with ``bases`` bases (fast, incomplete, no false
        positives). ``"exact"``: the same verdict as the classic convex-hull test, decided on the
        friction polygon against the fixed cone's facets (:mod:`planner.closure.exact`); ``bases``,
        ``selection`` and ``test_wrenches`` do not apply to it.
    bases : int
        Number of bases for the sufficient test (>= 1).
    selection : "lp_margin", "random" or "all"
        How bases are chosen (see :mod:`planner.closure.bases`).
    seed : int
        Seeds every random choice; the same call gives the same answer.
    test_wrenches : "cone" or "normal"
        Candidate wrenches tried by the sufficient test: the normal and the m edges, or the normal
        only (the paper's protocol).
    certify : bool
        Exact method: find a certificate basis for every feasible candidate (the witness wrench
        is stored either way, ``certificate_wrench``; without a basis,
        :meth:`NthFingerResult.certificate` returns None for it). The sufficient method always
        has its certificates.
    friction_model : "coulomb" (default) or "linearized"
        ``"coulomb"``: the true cones
        ``||f_t|| <= mu f_n``, decided exactly by two bracketing linearisations and a conic
        program for the candidates between them (:mod:`planner.closure.bracket`, with
        :data:`planner.closure.bracket.BRACKET_EDGES` edges whatever ``cone_edges`` is; the
        result's ``fixed_cone`` and ``fixed_wrenches`` are the brackets'); the verdict
        depends neither on the brackets' edges nor on any tangent convention. Needs
        ``method="exact"``: ``method="sufficient"`` with it is an :class:`InputError`
        naming ``friction_model`` (the paper's test exists only on the polygons).
        ``"linearized"``: every finger's cone is the ``cone_edges``-edge polygon inscribed in
        the Coulomb cone (the paper's model, the default of earlier versions).
    torsional_friction : float, metres
        gamma >= 0: soft fingers resisting a torsion ``|tau_n| <= gamma f_n`` about their normal
        (every finger, fixed ones included); 0 is the hard finger. Linearised: each edge gains
        a ``+-gamma`` torsion generator (a prism, :mod:`planner.closure.prism`); Coulomb: the
        elliptic contact ``||(f_t / mu, tau_n / gamma)|| <= f_n``.

    Returns
    -------
    NthFingerResult

    Raises
    ------
    InputError
        A malformed argument, naming it.
    DegenerateContactsError
        The fixed wrenches have rank < 6 (for example three aligned contacts).
    SolverError
        qhull failed on the fixed cone even with joggled input.
    """
    contact = ContactModel(
        friction,
        cone_edges,
        friction_model,
        torsional_friction,
        center,  # type: ignore[arg-type]
        torque_scale,
    )
    return nth_finger_of(
        contact,
        fixed_points,
        fixed_normals,
        points,
        normals,
        method=method,
        bases=bases,
        selection=selection,
        seed=seed,
        test_wrenches=test_wrenches,
        certify=certify,
        tol=tol,
    )


def nth_finger_of(
    contact: ContactModel,
    fixed_points: object,
    fixed_normals: object,
    points: object,
    normals: object,
    *,
    method: Method = "exact",
    bases: int = 100,
    selection: Selection = "lp_margin",
    seed: int = 0,
    test_wrenches: Literal["cone", "normal"] = "cone",
    certify: bool = True,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> NthFingerResult:
    """:func:`nth_finger` with its contact model as one object: ``contact`` (a
    :class:`ContactModel` whose ``center`` must be set; ``torque_scale`` None: the default of
    :func:`nth_finger`), checked here like nth_finger's arguments; the rest as there."""
    t0 = time.perf_counter()
    q = checked_query(
        fixed_points,
        fixed_normals,
        points,
        normals,
        contact,
        method,
        bases,
        selection,
        test_wrenches,
        seed,
    )
    return decide(q, certify=certify, tol=tol, started=t0)


def _bracketed(q: NthFingerQuery) -> NthFingerQuery:
    """``q`` with the Coulomb brackets' edges (:data:`planner.closure.bracket.BRACKET_EDGES`)
    for its ``cone_edges`` under Coulomb (they set only the brackets there, never a verdict);
    ``q`` itself under the linearised model."""
    if q.model != "coulomb" or q.m == BRACKET_EDGES:
        return q
    return replace(q, contact=replace(q.contact, cone_edges=BRACKET_EDGES))


def decide(
    q: NthFingerQuery,
    *,
    certify: bool = True,
    tol: Tolerances = DEFAULT_TOLERANCES,
    started: float | None = None,
) -> NthFingerResult:
    """Trusted: arguments as returned by :func:`checked_query` (or built by a caller that
    checked every field itself, :meth:`NthFingerQuery.of`). The decision of :func:`nth_finger`,
    whose docstring gives the meaning of ``certify``, the result and the errors raised
    (``DegenerateContactsError``, ``SolverError``; never ``InputError``). ``started``: the
    ``perf_counter`` time the caller's validation began (counted in ``timings_ms``)."""
    times: dict[str, float] = {}
    t0 = time.perf_counter() if started is None else started
    rng = cast(np.random.Generator, _LazyGenerator(q.seed))
    user, q = q, _bracketed(q)  # (the result reports the caller's cone_edges)
    flat = _fixed_wrenches(q, tol)
    times["validate"] = (time.perf_counter() - t0) * 1e3

    t = time.perf_counter()
    cone, cover = _soft_fixed_cone(q, flat, tol)
    times["fixed_cone"] = (time.perf_counter() - t) * 1e3

    v = _Verdicts.empty(len(q.cp))
    v.cover = cover
    n_uncertified = 0
    n_used_bases = 0
    if q.model == "coulomb":
        t = time.perf_counter()
        pools = [select_random(flat, q.n_bases, rng, tol)] if cone.full_space else []
        quick, _ = _exact_certifier(flat, cone, pools, None, rng, tol)
        soft_closure = _soft_coulomb_closure(q, flat, cone, tol) if q.gamma > 0 else None
        out = soft_closure or coulomb_test(
            q.fp,
            q.fn,
            q.cp,
            q.cn,
            q.mu,
            q.m,
            q.gamma,
            q.c,
            q.rho,
            tol,
            quick if certify else None,
            fixed_wrenches=flat,
            fixed_cone=cone,
        )
        times["coulomb"] = (time.perf_counter() - t) * 1e3
        times["total"] = (time.perf_counter() - t0) * 1e3
        v.feasible, v.margin, v.decided = out.feasible, out.margin, out.decided_by
        res = _result(user, flat, cone, v, 0, out.uncertified, times)
        return replace(
            res,
            fixed_force_closure=res.fixed_force_closure or soft_closure is not None,
            n_conic=out.n_conic,
            conic_margin=out.conic,
            coulomb_forces=out.forces,
        )
    if q.method == "sufficient":
        n_used_bases = _sufficient_branch(q, flat, cone, rng, tol, v, times)
    else:
        t = time.perf_counter()
        _exact_branch(q, cone, tol, v)
        times["exact"] = (time.perf_counter() - t) * 1e3
        if certify or cone.full_space:
            t = time.perf_counter()
            n_uncertified = _certify_feasible(q, flat, cone, rng, tol, v)
            times["certificates"] = (time.perf_counter() - t) * 1e3

    times["total"] = (time.perf_counter() - t0) * 1e3
    return _result(q, flat, cone, v, n_used_bases, n_uncertified, times)


class _LazyGenerator:
    """``numpy.random.default_rng(seed)``, made at the first use of one of its methods: most
    exact calls draw nothing, and making a generator costs about 10 us. The same stream as a
    generator made at once (nothing is drawn before the first use)."""

    __slots__ = ("_generator", "_seed")

    def __init__(self, seed: int) -> None:
        self._seed = seed
        self._generator: np.random.Generator | None = None

    def __getattr__(self, name: str) -> Any:
        if self._generator is None:
            self._generator = np.random.default_rng(self._seed)
        return getattr(self._generator, name)


def _result(
    q: NthFingerQuery,
    flat: FloatArray,
    cone: FixedCone,
    v: _Verdicts,
    n_used_bases: int,
    n_uncertified: int,
    times: dict[str, float],
) -> NthFingerResult:
    m = q.m * (2 if q.gamma > 0 else 1)
    # (contact, edge) of every fixed wrench row, and (-1, -1) last for the -1 of no basis
    n_rows = max(len(flat), int(v.cert_idx.max(initial=-1)) + 1)
    pair_of = np.full((n_rows + 1, 2), -1, dtype=np.intp)
    pair_of[:n_rows, 0], pair_of[:n_rows, 1] = np.divmod(np.arange(n_rows), m)
    basis_pairs = np.take(pair_of, v.cert_idx, axis=0)  # (V, 6, 2); rows are set whole
    return NthFingerResult(
        feasible=v.feasible,
        margin=v.margin,
        certificate_basis=basis_pairs,
        certificate_wrench=v.cert_wrench,
        certificate_coefficients=v.cert_coef,
        decided_by=v.decided,
        fixed_force_closure=cone.full_space,
        method=q.method,
        selection=q.selection,
        n_bases=n_used_bases,
        n_facets=len(cone.facets),
        uncertified=n_uncertified,
        friction=q.mu,
        cone_edges=q.m,
        center=q.c,
        torque_scale=q.rho,
        timings_ms=MappingProxyType(times),
        fixed_cone=cone,
        fixed_wrenches=flat,
        friction_model=q.model,
        torsional_friction=q.gamma,
        fixed_points=q.fp,
        fixed_normals=q.fn,
        points=q.cp,
        normals=q.cn,
    )


@dataclass(frozen=True)
class NthFingerOptions:
    """nth_finger's contact model and method, checked (by :func:`checked_options`): the
    contact model (friction, cone edges, friction law, torsional friction; no frame yet), the
    number of bases, method, selection and test wrenches."""

    contact: ContactModel
    n_bases: int = 100
    method: Method = "exact"
    selection: Selection = "lp_margin"
    test_wrenches: str = "cone"


def checked_options(
    contact: ContactModel,
    method: object = "exact",
    bases: object = 100,
    selection: object = "lp_margin",
    test_wrenches: object = "cone",
) -> NthFingerOptions:
    """The checks of :func:`nth_finger`'s scalar options (each :class:`InputError` names its
    argument), in the order nth_finger has always made them: friction, cone edges, bases,
    method, selection, test wrenches, friction model, torsional friction. ``contact``'s frame
    is not looked at (:func:`checked_query` checks the centre and the torque scale)."""
    mu = bounded_float(contact.friction, "friction", FRICTION)
    m = bounded_int(contact.cone_edges, "cone_edges", CONE_EDGES)
    n_bases = bounded_int(bases, "bases", BASES)
    checked_method = choice(method, "method", ("exact", "sufficient"))
    checked_selection = choice(selection, "selection", ("lp_margin", "random", "all"))
    checked_test = choice(test_wrenches, "test_wrenches", ("cone", "normal"))
    model = choice(contact.friction_model, "friction_model", FRICTION_MODELS)
    gamma = checked_torsional_friction(contact.torsional_friction)
    if model == "coulomb" and checked_method != "exact":
        raise InputError(
            "friction_model",
            f"'coulomb' (the default) needs method='exact': the sufficient test is "
            f"linearised, pass friction_model='linearized' with it; got method "
            f"{checked_method!r}",
        )
    return NthFingerOptions(
        ContactModel(mu, m, model, gamma),  # type: ignore[arg-type]
        n_bases,
        checked_method,  # type: ignore[arg-type]
        checked_selection,  # type: ignore[arg-type]
        checked_test,
    )


@dataclass(frozen=True)
class NthFingerQuery:
    """nth_finger's arguments, checked: (k, 3) fixed and (V, 3) candidate points (metres) with
    unit normals, the contact model in its frame (centre (3,), torque scale, metres), the
    method's options and the seed. ``mu``, ``m``, ``c``, ``rho``, ``model`` and ``gamma`` read
    the contact model (the engine's shorthand)."""

    fp: FloatArray
    fn: FloatArray
    cp: FloatArray
    cn: FloatArray
    contact: ContactModel
    n_bases: int
    method: Method
    selection: Selection
    test_wrenches: str
    seed: int

    @property
    def mu(self) -> float:
        return self.contact.friction

    @property
    def m(self) -> int:
        return self.contact.cone_edges

    @property
    def c(self) -> FloatArray:
        return self.contact.frame[0]

    @property
    def rho(self) -> float:
        return self.contact.frame[1]

    @property
    def model(self) -> FrictionModel:
        return self.contact.friction_model

    @property
    def gamma(self) -> float:
        return self.contact.torsional_friction

    @classmethod
    def of(
        cls,
        fixed_points: FloatArray,
        fixed_normals: FloatArray,
        points: FloatArray,
        normals: FloatArray,
        center: FloatArray,
        torque_scale: float,
        seed: int,
        opts: NthFingerOptions,
    ) -> NthFingerQuery:
        """Trusted: (k, 3) fixed points (k >= 2) and unit normals, (V, 3) candidate points and
        unit normals (finite, metres, ``|x| <= MAX_COORDINATE``), the centre (3,), the torque
        scale (metres, in ``TORQUE_SCALE``), a seed in ``SEED`` and checked options; nothing is
        checked here."""
        return cls(
            fixed_points,
            fixed_normals,
            points,
            normals,
            opts.contact.framed(center, torque_scale),
            opts.n_bases,
            opts.method,
            opts.selection,
            opts.test_wrenches,
            seed,
        )


def checked_query(
    fixed_points: object,
    fixed_normals: object,
    points: object,
    normals: object,
    contact: ContactModel,
    method: object,
    bases: object,
    selection: object,
    test_wrenches: object,
    seed: object,
) -> NthFingerQuery:
    """The one validation of :func:`nth_finger` (the default torque scale: the farthest point
    from the centre); ``contact``'s fields as given by the caller, unchecked."""
    fp = as_rows(fixed_points, "fixed_points", min_rows=2, max_abs=MAX_COORDINATE)
    fn = unit_normals(fixed_normals, "fixed_normals", len(fp))
    cp = as_rows(points, "points", max_abs=MAX_COORDINATE)
    cn = unit_normals(normals, "normals", len(cp))
    opts = checked_options(
        contact, method=method, bases=bases, selection=selection, test_wrenches=test_wrenches
    )
    c = as_vector(contact.center, "center", max_abs=MAX_COORDINATE)
    checked_seed = bounded_int(seed, "seed", SEED)
    if contact.torque_scale is None:
        dist = np.linalg.norm(np.vstack([fp, cp]) - c, axis=1)
        rho = float(dist.max())
        if not rho > 0:
            raise InputError("torque_scale", "cannot default it: every point is at the centre")
    else:
        rho = bounded_float(contact.torque_scale, "torque_scale", TORQUE_SCALE)
    return NthFingerQuery.of(fp, fn, cp, cn, c, rho, checked_seed, opts)


def _fixed_wrenches(q: NthFingerQuery, tol: Tolerances) -> FloatArray:
    """(k m, 6) primitive wrenches of the fixed contacts; rank < 6 is an error."""
    gamma = q.gamma if q.model == "linearized" else 0.0  # Coulomb: the inscribed hard cone
    fixed = primitive_wrenches(q.fp, q.fn, q.mu, q.m, q.c, q.rho, gamma)
    flat: FloatArray = fixed.reshape(-1, 6)
    if _basis_kernels.ready() and _basis_kernels.rank_bound(flat) > _RANK_MARGIN * tol.rank:
        return flat  # certainly rank 6 by wrench_rank's definition, without its SVD
    rank = wrench_rank(flat, tol)
    if rank < 6:
        raise DegenerateContactsError(
            "fixed_points",
            f"the fixed contacts' wrenches have rank {rank} < 6, so no n-th finger can complete "
            "force closure; three aligned contacts do this (their forces all meet one line)",
            rank,
        )
    return flat


@dataclass
class _Verdicts:
    """Per candidate (V rows): feasible, decided_by code, certificate basis indices (V, 6),
    wrench (V, 6) and coefficients (V, 6), margin; filled in place by the branches."""

    feasible: BoolArray
    decided: npt.NDArray[np.int8]
    cert_idx: IntArray
    cert_wrench: FloatArray
    cert_coef: FloatArray
    margin: FloatArray
    tri_pool: BasisSet | None = None
    cover: BasisSet | None = None

    @classmethod
    def empty(cls, n_cand: int) -> _Verdicts:
        return cls(
            feasible=np.zeros(n_cand, dtype=bool),
            decided=np.zeros(n_cand, dtype=np.int8),
            cert_idx=np.full((n_cand, 6), -1, dtype=np.intp),
            cert_wrench=np.zeros((n_cand, 6)),
            cert_coef=np.zeros((n_cand, 6)),
            margin=np.zeros(n_cand),
        )


def _soft_fixed_cone(
    q: NthFingerQuery, flat: FloatArray, tol: Tolerances
) -> tuple[FixedCone, BasisSet | None]:
    """The fixed cone, and for linearised soft fingers (exact method) whose fixed wrenches
    are already force closure the seven covering bases that prove it
    (:func:`planner.closure.prism.spanning_cover`), which then stand in for the hull: ``C =
    R^6`` has no facets to compute. Otherwise (no cover found, hard fingers, Coulomb, the
    sufficient method) the cached hull and None."""
    if q.gamma > 0 and q.model == "linearized" and q.method == "exact":
        cover = spanning_cover(flat, tol)
        if cover is not None:
            return FixedCone(facets=np.zeros((0, 6)), full_space=True), cover
    return cached_fixed_cone(flat, tol), None


def _soft_coulomb_closure(
    q: NthFingerQuery, flat: FloatArray, cone: FixedCone, tol: Tolerances
) -> CoulombOutcome | None:
    """Soft fingers under Coulomb whose fixed contacts are already force closure
    (:mod:`planner.closure.soft_fixed`): every candidate feasible, each with its checked
    certificate forces (``FIXED_FORCE_CLOSURE``); None when the proof is not found or a
    certificate fails its check (then :func:`coulomb_test` decides them all). ``flat`` and
    ``cone``: the inscribed hard fixed wrenches and cone, reported as coulomb_test does."""
    gp = q.gamma / q.rho
    # the elliptic cones lie inside the circumscribed prisms: when those are not force closure
    # (one least-squares try, about 40 us) neither are they
    outer = primitive_wrenches(
        q.fp, q.fn, circumscribed_friction(q.mu, q.m), q.m, q.c, q.rho, q.gamma
    ).reshape(-1, 6)
    if not_spanning(outer):
        return None
    fixed_basis = contact_basis(q.fp, q.fn, q.c, q.rho, True)
    proof = soft_fixed_proof(fixed_basis, q.mu, q.m, gp, tol)
    if proof is None:
        return None
    cand_basis = contact_basis(q.cp, q.cn, q.c, q.rho, True)
    forces = soft_fixed_forces(proof, cand_basis)
    valid, slack = check_forces_candidates(fixed_basis, cand_basis, forces, q.mu, gp, tol)
    if not valid.all():
        return None
    n = len(q.cp)
    return CoulombOutcome(
        feasible=np.ones(n, dtype=bool),
        margin=slack,
        conic=np.full(n, np.nan),
        forces=forces,
        decided_by=np.full(n, DecidedBy.FIXED_FORCE_CLOSURE, dtype=np.int8),
        n_conic=0,
        uncertified=0,
        fixed_cone=cone,
        fixed_wrenches=flat,
    )


def _sufficient_branch(
    q: NthFingerQuery,
    flat: FloatArray,
    cone: FixedCone,
    rng: np.random.Generator,
    tol: Tolerances,
    v: _Verdicts,
    times: dict[str, float],
) -> int:
    """The paper's sufficient test over the selected bases; returns how many were used."""
    cand = candidate_wrenches(
        q.cp, q.cn, q.mu, q.m, q.c, q.rho, include_edges=q.test_wrenches == "cone"
    )
    t = time.perf_counter()
    basis_set, v.tri_pool = _select(q.selection, flat, q.n_bases, cand, cone, rng, tol)
    times["select_bases"] = (time.perf_counter() - t) * 1e3
    t = time.perf_counter()
    suff = sufficient_test(basis_set, cand, tol)
    times["sufficient"] = (time.perf_counter() - t) * 1e3
    v.feasible = suff.accepted.copy()
    accepted, undecided = DecidedBy.SUFFICIENT_BASIS, DecidedBy.NOT_DECIDED
    v.decided = np.where(v.feasible, accepted, undecided).astype(np.int8)
    acc = np.flatnonzero(suff.accepted)
    if len(acc):
        v.cert_idx[acc] = basis_set.indices[suff.basis[acc]]
        v.cert_wrench[acc] = cand[acc, suff.wrench[acc]]
        v.cert_coef[acc] = np.einsum(
            "uij,uj->ui", basis_set.inverse[suff.basis[acc]], v.cert_wrench[acc]
        )
    v.margin[acc] = suff.margin[acc]
    return len(basis_set)


def _exact_branch(q: NthFingerQuery, cone: FixedCone, tol: Tolerances, v: _Verdicts) -> None:
    """The exact test (every candidate when the fixed contacts are already force closure), with
    each feasible candidate's witness wrench."""
    if cone.full_space:
        v.feasible[:] = True
        v.decided[:] = DecidedBy.FIXED_FORCE_CLOSURE
        v.cert_wrench[:] = section_basis_wrenches(q.cp, q.cn, q.c, q.rho)[:, 0, :]
        return
    if q.gamma > 0:
        out = prism_exact_test(cone, q.cp, q.cn, q.mu, q.m, q.gamma / q.rho, q.c, q.rho, tol)
        v.feasible, v.margin = out.feasible, out.margin
        v.decided = out.decided_by.astype(np.int8)
        ok = np.flatnonzero(v.feasible)
        b4 = soft_basis(q.cp[ok], q.cn[ok], q.c, q.rho)  # compiled columns
        v.cert_wrench[ok] = b4[:, 0] + np.einsum("uk,uki->ui", out.witness[ok], b4[:, 1:])
        return
    out = exact_test(cone, q.cp, q.cn, q.mu, q.m, q.c, q.rho, tol)
    v.feasible = out.feasible
    v.margin = out.margin
    v.decided = out.decided_by.astype(np.int8)  # the exact test writes DecidedBy codes
    ok = np.flatnonzero(v.feasible)
    if _frame_kernels.ready():  # the same bits, without the gathers and temporaries
        _frame_kernels.witness_wrenches(q.cp, q.cn, ok, out.witness, q.c, q.rho, v.cert_wrench)
        return
    w = out.witness[ok]
    b3 = section_basis_wrenches(q.cp[ok], q.cn[ok], q.c, q.rho)
    v.cert_wrench[ok] = b3[:, 0] + w[:, 0:1] * b3[:, 1] + w[:, 1:2] * b3[:, 2]


def _certify_feasible(
    q: NthFingerQuery,
    flat: FloatArray,
    cone: FixedCone,
    rng: np.random.Generator,
    tol: Tolerances,
    v: _Verdicts,
) -> int:
    """A certificate basis for every feasible candidate (retrying with random witnesses off
    the cells' shared walls); returns how many stay uncertified."""
    newly = np.flatnonzero(v.feasible)
    if not len(newly):
        return 0
    if v.cover is not None:
        quick, thorough = _cover_certifiers(q, flat, v.cover, rng, tol)
        return _certify_retries(q, cone, rng, tol, v, newly, quick, thorough)
    pools: list[BasisSet] = []
    if cone.full_space:
        # every basis's cone lies in C = R^6: random bases (the paper's pool) and
        # then the triangulation's
        pools = [select_random(flat, q.n_bases, rng, tol)]
    quick, thorough = _exact_certifier(flat, cone, pools, v.tri_pool, rng, tol)
    if cone.full_space and q.gamma > 0:
        # soft fingers' fixed wrenches (2 m per contact) make the fallbacks' triangulation
        # costly: the random pool first, with random witnesses of the prisms, then the rest

        cover = covering_bases(flat, pools[0], tol)
        first = pools if cover is None else [cover, *pools]

        def pooled(g: FloatArray) -> tuple[IntArray, FloatArray, FloatArray, BoolArray]:
            return _certify(g, first, flat, v.tri_pool, rng, tol, fallbacks=False)

        quick = pooled
    return _certify_retries(q, cone, rng, tol, v, newly, quick, thorough)


def _cover_certifiers(
    q: NthFingerQuery, flat: FloatArray, cover: BasisSet, rng: np.random.Generator, tol: Tolerances
) -> tuple[Certifier, Certifier]:
    """``quick`` and ``thorough`` certifiers of soft fixed contacts proved force closure by
    ``cover`` (seven bases covering ``R^6``): ``quick`` tries the cover alone (every wrench
    lies in one of its closed cones; only those on a wall between two are left), ``thorough``
    adds the random pool of ``q.n_bases`` bases, built only then, and :func:`_certify`'s
    fallbacks."""

    def quick(g: FloatArray) -> tuple[IntArray, FloatArray, FloatArray, BoolArray]:
        return _certify(g, [cover], flat, None, rng, tol, fallbacks=False)

    def thorough(g: FloatArray) -> tuple[IntArray, FloatArray, FloatArray, BoolArray]:
        pools = [cover, select_random(flat, q.n_bases, rng, tol)]
        return _certify(g, pools, flat, None, rng, tol)

    return quick, thorough


def _certify_retries(
    q: NthFingerQuery,
    cone: FixedCone,
    rng: np.random.Generator,
    tol: Tolerances,
    v: _Verdicts,
    newly: IntArray,
    quick: Certifier,
    thorough: Certifier,
) -> int:
    """Certify the feasible candidates ``newly`` with ``quick``, retrying the ones left with
    random witnesses (``thorough`` on the last try); returns how many stay uncertified."""
    idx, coef, cmargin, found = quick(v.cert_wrench[newly])
    v.cert_idx[newly[found]] = idx[found]
    v.cert_coef[newly] = coef
    if cone.full_space:
        v.margin[newly] = cmargin
    for attempt in range(_WITNESS_RETRIES + 1):
        if found.all():
            break
        redo = newly[~found]
        # the witness lies on walls between cells (symmetry): a random one does
        # not; the last try takes the thorough search
        if q.gamma > 0:
            g = prism_random_witnesses(
                cone,
                q.cp[redo],
                q.cn[redo],
                v.cert_wrench[redo],
                q.mu,
                q.m,
                q.gamma / q.rho,
                q.c,
                q.rho,
                rng,
                tol,
            )
        else:
            g = _random_witnesses(cone, q.cp[redo], q.cn[redo], q.mu, q.m, q.c, q.rho, tol, rng)
        search = quick if attempt < _WITNESS_RETRIES else thorough
        idx2, coef2, cmargin2, found2 = search(g)
        hit = redo[found2]
        v.cert_idx[hit], v.cert_coef[hit], v.cert_wrench[hit] = (
            idx2[found2],
            coef2[found2],
            g[found2],
        )
        v.margin[hit] = cmargin2[found2] if cone.full_space else cone.depth(-g[found2])
        found[np.flatnonzero(~found)[found2]] = True
    return int((~found).sum())
