"""The true friction law: Coulomb cones and elliptic soft fingers, by second-order cone programs.

Each contact ``i`` pushes with a force ``f_i = f_n n_in + f_t1 t1 + f_t2 t2`` (its frame from
:func:`planner.closure.wrenches.contact_frames`) and, for a soft finger, a torsion ``tau_i``
about its normal. The *slack* of a contact is

* hard finger (``gamma = 0``): ``s_i = mu f_n - ||(f_t1, f_t2)||`` (the Coulomb cone
  ``||f_t|| <= mu f_n``),
* soft finger (``gamma > 0``, metres): ``s_i = mu f_n - ||(f_t1, f_t2, mu tau_i / gamma)||``
  (the elliptic soft contact ``||(f_t / mu, tau / gamma)|| <= f_n``),

positive exactly when the contact force is strictly inside its cone. Wrenches are normalised as
everywhere else (:mod:`planner.closure.wrenches`): ``(f, ((p - c) x f + tau n_in) / rho)``; the
programs work with ``tau' = tau / rho`` and ``gamma' = gamma / rho``.

**Force closure** (Murray, Li and Sastry, Prop. 5.2): the grasp map ``G`` (6 x d K, the wrenches
of each contact's unit force components) has rank 6 and some contact forces strictly inside their
cones balance, ``G f = 0``. Its margin is the optimum of

    maximise t  subject to  G f = 0,  sum_i f_n,i = 1,  s_i(f_i) >= t  for every contact,

and the grasp is force closure iff ``t* > tol.conic`` (a boundary grasp, ``|t*| <= tol.conic``,
counts as not force closure, as in every other test here). Solved with clarabel's Python API,
one solver per call whose matrix is updated in place for each candidate (same sparsity).

**Certificate** (:class:`CoulombCertificate`): the contact forces, each contact's slack, the
residual ``||G f||`` and the smallest singular value of ``G``. :func:`verify_coulomb_certificate`
rebuilds ``G`` from the raw contacts and checks: rank 6 (``sigma_min > tol.rank sigma_max``),
every slack ``> tol.strict``, and ``||G f|| L / sigma_min < min_i s_i`` with ``L`` the Lipschitz
constant of the slacks (``sqrt(1 + mu^2)``, soft: ``sqrt(1 + mu^2 + (mu / gamma')^2)``): the
least-norm correction ``-G^+ G f`` then makes ``G f`` exactly zero and keeps every force strictly
inside its cone. No solver is trusted.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp
from scipy.optimize import nnls

from planner._types import BoolArray, FloatArray, Normals, Points
from planner.closure import _conic_kernels
from planner.closure.certificates import Certificate
from planner.closure.wrenches import contact_frames, wrenches_of_forces
from planner.config import DEFAULT_TOLERANCES, Tolerances
from planner.errors import SolverError

__all__ = [
    "CoulombCertificate",
    "CoulombCheck",
    "coulomb_margins",
    "coulomb_min_friction",
    "grasp_map",
    "interior_forces",
    "slacks",
    "verify_coulomb_certificate",
]

_OK = ("Solved", "AlmostSolved")
_INFEASIBLE = ("PrimalInfeasible", "AlmostPrimalInfeasible")


def contact_basis(
    points: Points, normals: Normals, center: FloatArray, torque_scale: float, soft: bool
) -> FloatArray:
    """(n, d, 6) float: each contact's wrench columns, ``d = 3`` (unit forces along ``n_in``,
    ``t1``, ``t2``) or ``d = 4`` for soft fingers (and a unit normalised torsion ``(0, n_in)``)."""
    n_in, t1, t2 = contact_frames(normals)
    forces = np.stack([n_in, t1, t2], axis=1)
    cols = wrenches_of_forces(points, forces, center, torque_scale)
    if not soft:
        return cols
    torsion = np.concatenate([np.zeros_like(n_in), n_in], axis=1)[:, None, :]
    return np.concatenate([cols, torsion], axis=1)


def grasp_map(basis: FloatArray) -> FloatArray:
    """(6, n d) float: the grasp map of contacts with wrench columns ``basis`` (n, d, 6)."""
    return basis.reshape(-1, 6).T


def slacks(forces: FloatArray, friction: float, gamma: float) -> FloatArray:
    """(n,) float: each contact's slack (module docstring) for local forces (n, d) (columns
    ``f_n, f_t1, f_t2[, tau']``); ``gamma`` is the normalised torsion coefficient ``gamma'``."""
    tang = forces[:, 1:3]
    if forces.shape[1] == 4:
        tang = np.concatenate([tang, (friction / gamma) * forces[:, 3:4]], axis=1)
    return friction * forces[:, 0] - np.linalg.norm(tang, axis=1)


def _lipschitz(friction: float, gamma: float, soft: bool) -> float:
    extra = (friction / gamma) ** 2 if soft else 0.0
    return math.sqrt(1.0 + friction * friction + extra)


class _Program:
    """The margin program of a grasp "fixed contacts + one candidate", set up once; each
    :meth:`solve` puts a candidate's columns into the matrix and re-solves."""

    def __init__(self, fixed: FloatArray, friction: float, gamma: float, objective: str) -> None:
        k, d, _ = fixed.shape
        self.k, self.d = k, d
        n_c = k + 1
        self.n_var = n_var = n_c * d + 1
        t_col = n_var - 1
        rows: list[int] = []
        cols: list[int] = []
        vals: list[float] = []
        # G f = 0 (rows 0..5): every column of every contact, the candidate's as placeholders
        g = np.concatenate([fixed.reshape(-1, 6), np.ones((d, 6))], axis=0)  # (n_c d, 6)
        for j in range(n_c * d):
            for r in range(6):
                rows.append(r)
                cols.append(j)
                vals.append(float(g[j, r]) if j < k * d else 1.0)
        # normalisation (row 6): sum of the normal components = 1 ("margin"), or the
        # candidate's normal component = 1 ("min_friction")
        for i in range(n_c):
            if objective == "margin" or i == k:
                rows.append(6)
                cols.append(i * d)
                vals.append(1.0)
        row = 7
        b = [0.0] * 7
        b[6] = 1.0
        cones: list[object] = [clarabel.ZeroConeT(7)]
        # one second-order cone per contact: (mu f_n - t, f_t1, f_t2[, mu tau' / gamma'])
        for i in range(n_c):
            base = i * d
            minimum_friction = objective == "min_friction" and i == k
            if minimum_friction:
                # the candidate: (z, f_t1, f_t2) with z = t the objective's variable
                rows += [row]
                cols += [t_col]
                vals += [-1.0]
            else:
                rows += [row, row] if objective == "margin" else [row]
                cols += [base, t_col] if objective == "margin" else [base]
                vals += [-friction, 1.0] if objective == "margin" else [-friction]
            for a in range(1, d):
                rows.append(row + a)
                cols.append(base + a)
                vals.append(-(friction / gamma) if a == 3 else -1.0)
            b += [0.0] * d
            cones.append(clarabel.SecondOrderConeT(d))
            row += d
        self.a = sp.csc_matrix((vals, (rows, cols)), shape=(row, n_var))
        self.a.sort_indices()
        self.b = np.array(b)
        self.cones = cones
        # where the candidate's G entries sit in a.data (column-major, rows 0..5 first)
        self.slots = np.array(
            [self.a.indptr[j] + np.arange(6) for j in range(k * d, n_c * d)], dtype=np.intp
        )
        self.q = q = np.zeros(n_var)
        q[t_col] = -1.0 if objective == "margin" else 1.0
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.presolve_enable = False
        self.solver = clarabel.DefaultSolver(
            sp.csc_matrix((n_var, n_var)), q, self.a, self.b, cones, settings
        )

    def solve(self, cand: FloatArray) -> tuple[str, float, FloatArray]:
        """Status, optimum ``t*`` and local forces (k + 1, d) for a candidate's columns (d, 6)."""
        a = self.a
        a.data[self.slots] = cand  # in place: only the candidate's entries change
        self.solver.update(A=a)
        sol = self.solver.solve()
        if str(sol.status) not in _OK:
            # once more from scratch, more regularised and patient (a hard instance, not a
            # verdict: the caller raises if this fails too)
            settings = clarabel.DefaultSettings()
            settings.verbose = False
            settings.presolve_enable = False
            settings.max_iter = 500
            settings.static_regularization_constant = 1e-7
            settings.iterative_refinement_max_iter = 50
            n_var = a.shape[1]
            sol = clarabel.DefaultSolver(
                sp.csc_matrix((n_var, n_var)), self.q, a, self.b, self.cones, settings
            ).solve()
        x = np.array(sol.x)
        return str(sol.status), float(x[-1]), x[:-1].reshape(self.k + 1, self.d)


def coulomb_margins(
    fixed: FloatArray,
    candidates: FloatArray,
    friction: float,
    gamma: float,
) -> tuple[FloatArray, FloatArray]:
    """The margin program (module docstring) of "fixed contacts + each candidate".

    Parameters
    ----------
    fixed : (k, d, 6) float
        The fixed contacts' wrench columns (:func:`contact_basis`).
    candidates : (V, d, 6) float
        Each candidate's wrench columns.
    friction : float
        mu > 0.
    gamma : float
        Normalised torsion coefficient ``gamma' = gamma / rho`` (unused for ``d = 3``).

    Returns
    -------
    t : (V,) float
        The optimum ``t*`` (dimensionless: slack of a unit total normal force); ``-inf`` where
        no balanced forces have a positive total normal force (the program is infeasible:
        certainly not force closure).
    forces : (V, k + 1, d) float
        The optimal local forces, fixed contacts first.

    Raises
    ------
    SolverError
        clarabel did not reach an optimum (never disguised as "not force closure").
    """
    n = len(candidates)
    k, d, _ = fixed.shape
    t = np.zeros(n)
    forces = np.zeros((n, k + 1, d))
    if n == 0:
        return t, forces
    fixed, candidates = _scaled(fixed, gamma), _scaled(candidates, gamma)
    prog = _Program(fixed, friction, 1.0, "margin")
    for i in range(n):
        status, t[i], forces[i] = prog.solve(candidates[i])
        if status in _INFEASIBLE:
            # no balanced forces with a positive total normal force at all (clarabel's Farkas
            # certificate): certainly not force closure
            t[i], forces[i] = -np.inf, 0.0
        elif status not in _OK:
            raise SolverError(f"clarabel: the Coulomb margin program ended with {status}")
    if d == 4:
        forces[..., 3] *= gamma
    return t, forces


def _scaled(columns: FloatArray, gamma: float) -> FloatArray:
    """Soft fingers: the torsion column times ``gamma'``, so that the programs' variable is
    ``tau' / gamma'`` and their cones are ``||(f_t, mu tau' / gamma')|| <= mu f_n`` with
    coefficients of order 1 for any ``gamma'`` (the results are scaled back)."""
    if columns.shape[1] != 4:
        return columns
    out = columns.copy()
    out[:, 3] *= gamma
    return out


def coulomb_min_friction(
    fixed: FloatArray,
    candidates: FloatArray,
    friction: float,
    gamma: float,
) -> FloatArray:
    """(V,) float: the least friction coefficient of each candidate (the fixed contacts keep
    ``friction``) at which "fixed contacts + candidate" can balance, i.e. the infimum of the
    coefficients at which it is force closure: ``min ||(f_t, mu tau' / gamma')|| / f_n`` of the
    candidate over balanced forces with the fixed ones in their cones (one SOCP each, the
    candidate's normal force fixed at 1). Soft fingers keep the candidate's ellipse shape
    ``gamma / mu`` proportional. Callers pass only force-closure candidates."""
    n = len(candidates)
    out = np.zeros(n)
    if n == 0:
        return out
    prog = _Program(_scaled(fixed, gamma), friction, 1.0, "min_friction")
    candidates = _scaled(candidates, gamma)
    for i in range(n):
        status, out[i], _ = prog.solve(candidates[i])
        if status not in _OK:
            raise SolverError(f"clarabel: the minimum-friction program ended with {status}")
    return np.clip(out, 0.0, friction)


@dataclass(frozen=True)
class CoulombCertificate:
    """Force closure under the true friction law, checkable without a solver.

    Attributes
    ----------
    candidate : int
        Index of the candidate it certifies (-1 for a whole grasp).
    forces : (n, d) float
        Each contact's force in its frame ``(f_n, f_t1, f_t2)`` (unit forces; ``d = 4`` with the
        normalised torsion ``tau / rho`` for soft fingers), fixed contacts first, the candidate
        last; the total normal force is 1.
    slack : (n,) float
        Each contact's slack (> 0: strictly inside its cone).
    residual : float
        ``||G f||`` (normalised wrench units).
    sigma_min : float
        Smallest singular value of the grasp map ``G``.
    """

    candidate: int
    forces: FloatArray
    slack: FloatArray
    residual: float
    sigma_min: float

    def to_dict(self) -> dict[str, object]:
        """Plain-Python form (lists), the shape the JSON API uses."""
        return {
            "forces": self.forces.tolist(),
            "slack": self.slack.tolist(),
            "residual": float(self.residual),
            "sigma_min": float(self.sigma_min),
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], candidate: int = -1) -> CoulombCertificate:
        """The certificate of its :meth:`to_dict` document (``to_dict`` of the result gives the
        document back). The document does not carry ``candidate``: -1 unless given."""
        forces = np.array(doc["forces"], dtype=np.float64)
        return cls(
            candidate=int(candidate),
            forces=forces.reshape(len(forces), -1),
            slack=np.array(doc["slack"], dtype=np.float64).reshape(-1),
            residual=float(doc["residual"]),
            sigma_min=float(doc["sigma_min"]),
        )


def certificate_from_dict(
    doc: Mapping[str, Any] | None, candidate: int = -1
) -> Certificate | CoulombCertificate | None:
    """A linearised :class:`~planner.closure.certificates.Certificate` (a document with
    ``basis``) or a :class:`CoulombCertificate` (with ``forces``) from its ``to_dict``
    document; None for None."""
    if doc is None:
        return None
    if "forces" in doc:
        return CoulombCertificate.from_dict(doc, candidate)
    return Certificate.from_dict(doc, candidate)


def make_certificate(
    candidate: int, basis: FloatArray, forces: FloatArray, friction: float, gamma: float
) -> CoulombCertificate:
    """The certificate of local ``forces`` (n, d) on contacts with columns ``basis`` (n, d, 6),
    their total normal force scaled to 1."""
    total = float(forces[:, 0].sum())
    f = forces / total if total > 0 else forces
    g = grasp_map(basis)
    sv = np.linalg.svd(g, compute_uv=False)
    return CoulombCertificate(
        candidate=int(candidate),
        forces=f.copy(),
        slack=slacks(f, friction, gamma),
        residual=float(np.linalg.norm(g @ f.reshape(-1))),
        sigma_min=float(sv[5]) if len(sv) >= 6 else 0.0,
    )


@dataclass(frozen=True)
class CoulombCheck:
    """Outcome of :func:`verify_coulomb_certificate`.

    Attributes
    ----------
    valid : bool
    reasons : tuple of str
    slack : float
        The smallest slack, recomputed.
    """

    valid: bool
    reasons: tuple[str, ...]
    slack: float


def check_forces(
    basis: FloatArray,
    forces: FloatArray,
    friction: float,
    gamma: float,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> CoulombCheck:
    """The checks of :func:`verify_coulomb_certificate` on wrench columns ``basis`` (n, d, 6)
    and local forces (n, d), trusting nothing else."""
    n, d, _ = basis.shape
    if forces.shape != (n, d):
        return CoulombCheck(False, (f"forces must have shape ({n}, {d})",), math.nan)
    if not np.all(np.isfinite(forces)):
        return CoulombCheck(False, ("forces must be finite",), math.nan)
    reasons: list[str] = []
    g = grasp_map(basis)
    sv = np.linalg.svd(g, compute_uv=False)
    sigma_min = float(sv[5]) if len(sv) >= 6 else 0.0
    if not sigma_min > tol.rank * float(sv[0]):
        reasons.append(f"the grasp map has rank < 6 (sigma_min {sigma_min:.3g})")
    s = slacks(forces, friction, gamma)
    s_min = float(s.min())
    if not s_min > tol.strict * max(float(forces[:, 0].sum()), 1e-300):
        reasons.append(f"a contact force is not strictly inside its cone (slack {s_min:.3g})")
    residual = float(np.linalg.norm(g @ forces.reshape(-1)))
    lip = _lipschitz(friction, gamma, d == 4)
    if sigma_min > 0 and not residual * lip / sigma_min < s_min:
        reasons.append(
            f"G f = {residual:.3g} is not small enough for the slack {s_min:.3g} "
            f"(needs ||G f|| L / sigma_min < slack)"
        )
    return CoulombCheck(not reasons, tuple(reasons), s_min)


def check_forces_batch(
    basis: FloatArray,
    forces: FloatArray,
    friction: float,
    gamma: float,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> tuple[BoolArray, FloatArray]:
    """:func:`check_forces` for U grasps at once: ``basis`` (U, n, d, 6), ``forces`` (U, n, d);
    returns valid (U,) bool and the smallest slack (U,) float."""
    u, n, d, _ = basis.shape
    g = basis.reshape(u, n * d, 6).transpose(0, 2, 1)  # (U, 6, n d)
    sv = np.linalg.svd(g, compute_uv=False)  # (U, 6)
    sigma_min = sv[:, 5]
    s = slacks(forces.reshape(u * n, d), friction, gamma).reshape(u, n).min(axis=1)
    residual = np.linalg.norm(np.einsum("uij,uj->ui", g, forces.reshape(u, n * d)), axis=1)
    lip = _lipschitz(friction, gamma, d == 4)
    total = np.maximum(forces[:, :, 0].sum(axis=1), 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        valid = (
            np.isfinite(forces).all(axis=(1, 2))
            & (sigma_min > tol.rank * sv[:, 0])
            & (s > tol.strict * total)
            & (residual * lip / sigma_min < s)
        )
    return valid, s


def check_forces_candidates(
    fixed: FloatArray,
    candidates: FloatArray,
    forces: FloatArray,
    friction: float,
    gamma: float,
    tol: Tolerances = DEFAULT_TOLERANCES,
    fixed_sv: tuple[float, float] | None = None,
) -> tuple[BoolArray, FloatArray]:
    """:func:`check_forces_batch` of the grasps "fixed contacts + candidate ``u``", the same
    verdicts at a fraction of the cost: ``fixed`` (k, d, 6), ``candidates`` (U, d, 6),
    ``forces`` (U, k + 1, d) (fixed contacts first); returns valid (U,) bool and the smallest
    slack (U,) float. ``fixed_sv``: the fixed contacts' least and largest singular values, when
    the caller has them (:func:`fixed_singular_values`).

    Adding columns to a matrix does not lower its singular values (``G G^T = G_F G_F^T +
    G_c G_c^T``), so the fixed contacts' ``sigma_min`` (one SVD) bounds every grasp's from
    below, and ``sqrt(sigma_max_F^2 + ||G_c||_F^2)`` its ``sigma_max`` from above: a grasp that
    passes the checks with those bounds passes them with its own singular values. The few that
    do not are checked by :func:`check_forces_batch` (their own SVD)."""
    u = len(candidates)
    k, d, _ = fixed.shape
    if u == 0:
        return np.zeros(0, dtype=bool), np.zeros(0)
    low, high = fixed_singular_values(fixed) if fixed_sv is None else fixed_sv
    lip = _lipschitz(friction, gamma, d == 4)
    if _conic_kernels.ready():
        valid, s = _conic_kernels.check(
            fixed, candidates, forces, friction, low, high, tol.rank, tol.strict, lip,
            gamma if d == 4 else None,
        )  # fmt: skip
    else:
        valid, s = _bounded_checks(fixed, candidates, forces, friction, gamma, low, high, tol)
    rest = np.flatnonzero(~valid)
    if len(rest):
        basis = np.concatenate(
            [np.broadcast_to(fixed, (len(rest), k, d, 6)), candidates[rest, None]], axis=1
        )
        valid[rest], s[rest] = check_forces_batch(basis, forces[rest], friction, gamma, tol)
    return valid, s


def fixed_singular_values(fixed: FloatArray) -> tuple[float, float]:
    """The least and largest singular values of the wrench columns ``fixed`` (k, d, 6) (the
    least is 0 below rank 6)."""
    sv = np.linalg.svd(fixed.reshape(-1, 6), compute_uv=False)
    return (float(sv[5]) if len(sv) >= 6 else 0.0), float(sv[0])


def _bounded_checks(
    fixed: FloatArray,
    candidates: FloatArray,
    forces: FloatArray,
    friction: float,
    gamma: float,
    low: float,
    high0: float,
    tol: Tolerances,
) -> tuple[BoolArray, FloatArray]:
    """The checks of :func:`check_forces_candidates` with the fixed contacts' least and
    largest singular values ``low``, ``high0`` as bounds, in numpy: valid (U,), least slack
    (U,)."""
    u = len(candidates)
    k, d, _ = fixed.shape
    high = np.sqrt(high0**2 + np.einsum("uij,uij->u", candidates, candidates))
    s = slacks(forces.reshape(u * (k + 1), d), friction, gamma).reshape(u, k + 1).min(axis=1)
    net = forces[:, :k].reshape(u, k * d) @ fixed.reshape(k * d, 6)
    net += np.einsum("ud,udi->ui", forces[:, k], candidates)
    residual = np.linalg.norm(net, axis=1)
    lip = _lipschitz(friction, gamma, d == 4)
    total = np.maximum(forces[:, :, 0].sum(axis=1), 1e-300)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        valid = (
            np.isfinite(forces).all(axis=(1, 2))
            & (low > tol.rank * high)
            & (s > tol.strict * total)
            & (residual * lip / low < s)
        )
    return valid, s


def verify_coulomb_certificate(
    certificate: CoulombCertificate,
    points: object,
    normals: object,
    *,
    friction: float,
    torsional_friction: float = 0.0,
    center: object,
    torque_scale: float,
    tol: Tolerances = DEFAULT_TOLERANCES,
) -> CoulombCheck:
    """Re-check a Coulomb certificate from the raw contacts.

    Parameters
    ----------
    certificate : CoulombCertificate
    points : (n, 3) float, metres
        Every contact of the grasp, in the certificate's order (for an n-th finger query: the
        fixed contacts, then the candidate).
    normals : (n, 3) float, outward normals
    friction : float
    torsional_friction : float, metres
        gamma (0: hard fingers).
    center : (3,) float, metres
    torque_scale : float, metres

    Returns
    -------
    CoulombCheck
    """
    from planner.limits import FRICTION
    from planner.validation import (
        MAX_COORDINATE,
        as_rows,
        bounded_float,
        checked_frame,
        checked_torsional_friction,
        unit_normals,
    )

    pts = as_rows(points, "points", min_rows=2, max_abs=MAX_COORDINATE)
    nrm = unit_normals(normals, "normals", len(pts))
    mu = bounded_float(friction, "friction", FRICTION)
    gamma = checked_torsional_friction(torsional_friction)
    c, rho = checked_frame(center, torque_scale)
    basis = contact_basis(pts, nrm, c, rho, gamma > 0)
    forces = np.asarray(certificate.forces, dtype=np.float64)
    return check_forces(basis, forces, mu, gamma / rho, tol)


def interior_forces(
    fixed_generators: FloatArray,
    cand_wrench: FloatArray,
    cand_normal: FloatArray,
    depth: float,
) -> FloatArray | None:
    """Strictly positive weights of the fixed generators balancing a linearised witness.

    A candidate accepted by the inscribed linearisation has a witness ``g`` (its wrench of a unit
    normal force in its inscribed cone) with ``-g`` at distance ``depth`` inside the cone of the
    fixed generators. Then ``-(g + e (S + g_n))`` (``S`` the sum of all fixed generators, ``g_n``
    the candidate's normal wrench) is still inside for ``e ||S + g_n|| < depth``, so it is
    ``W^T a`` with ``a >= 0`` (non-negative least squares), and ``a + e`` balances
    ``g + e g_n``: every weight strictly positive, so every fixed force strictly inside its
    inscribed (hence Coulomb) cone, and the candidate's force ``f + e n_in`` too.

    Parameters
    ----------
    fixed_generators : (N, 6) float
        The fixed generators' wrenches (rows).
    cand_wrench, cand_normal : (6,) float
        ``g`` and ``g_n``.
    depth : float
        The witness's margin.

    Returns
    -------
    weights : (N + 1,) float or None
        The generators' weights, then ``e`` (the candidate's extra normal force); None when the
        least-squares residual is not small.
    """
    total = fixed_generators.sum(axis=0) + cand_normal
    e = 0.25 * depth / max(float(np.linalg.norm(total)), 1e-300)
    target = -(cand_wrench + e * total)
    a, residual = nnls(fixed_generators.T, target)
    if not residual <= 1e-9 * max(float(np.linalg.norm(target)), 1e-300):
        return None
    return np.concatenate([a + e, [e]])
