"""The details of each returned grasp: its certificate and margin, the smallest friction at
which it still holds, and its clearance."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from planner._types import FloatArray, IntArray, readonly
from planner.closure.certificates import Certificate
from planner.closure.contact_model import ContactModel
from planner.closure.nth_finger import nth_finger_of
from planner.closure.quality import grasp_epsilons
from planner.config import Tolerances
from planner.errors import DegenerateContactsError
from planner.geometry.collision import Box, Plane, finger_distances, obstacle_distances
from planner.pipeline.holding import Holding, holding, holding_warnings, payload_pool
from planner.pipeline.ranking import rank_order_by
from planner.synthesis.arguments import Args
from planner.synthesis.results import GraspContact, SynthesizedGrasp
from planner.synthesis.search import Search


def details(s: Search, a: Args, warnings: list[str]) -> list[SynthesizedGrasp]:
    """The best ``a.count`` held grasps, ranked (by epsilon, or by the payload of the best
    :func:`planner.pipeline.holding.payload_pool` by epsilon), each with its certificate,
    margin, min friction and clearance, and its grip force and payload when asked; one held
    without a certificate is left out (a warning)."""
    n, ids, pts, nrm = a.fingers, s.ids, s.pts, s.nrm
    chosen = sorted(s.held, key=lambda g: (-s.rank_key(g.eps), sorted(ids[g.idx])))
    center = np.asarray(s.contact.frame[0], dtype=np.float64)
    held: dict[int, Holding] = {}
    if a.rank_by == "payload":
        chosen = chosen[: payload_pool(a.count)]
        for g in chosen:
            held[id(g)] = holding(pts[g.idx], nrm[g.idx], s.contact, center, None, a.max_force)
        mass = np.array([held[id(g)].payload for g in chosen], dtype=np.float64)
        order = rank_order_by(
            mass, np.array([g.eps for g in chosen]), np.arange(len(chosen), dtype=np.intp)
        )
        chosen = [chosen[i] for i in order]
    grasps: list[SynthesizedGrasp] = []
    checked = a.finger is not None or bool(a.obstacles)
    for g in chosen:
        if len(grasps) == a.count:
            break
        cert = certify(s, g.idx, g.last if g.last >= 0 else n - 1)
        if cert is None:
            warnings.append(
                f"a grasp of epsilon {g.eps:.3g} has no certificate (the exact test puts it "
                "on the force-closure boundary): left out"
            )
            continue
        j, certificate, margin = cert
        p, q = pts[g.idx], nrm[g.idx]
        mf = min_friction(p, q, s.contact, s.tol, s.tuning.friction_steps)
        clear = clearance(s, g.idx, a.obstacles) if checked else None
        h = Holding()
        if a.load is not None or a.max_force is not None:
            before = held.get(id(g))
            h = holding(p, q, s.contact, center, a.load, None if before else a.max_force)
            if before is not None:
                h = replace(h, payload=before.payload, payload_direction=before.payload_direction)
        grasps.append(
            SynthesizedGrasp(
                rank=len(grasps) + 1,
                contacts=tuple(
                    GraspContact(readonly(p[i]), readonly(q[i]), int(ids[g.idx[i]]))
                    for i in range(n)
                ),
                epsilon=max(float(g.eps), 0.0),
                margin=margin,
                min_friction=mf,
                clearance=clear,
                collision_free=True if checked else None,
                certificate=certificate,
                certificate_finger=j,
                grip_force=h.grip_force,
                payload=h.payload,
                payload_direction=h.payload_direction,
            )
        )
    warnings += holding_warnings("the grasps of", [g.rank for g in grasps], grasps)
    return grasps


def min_friction(
    pts: FloatArray,
    nrm: FloatArray,
    contact: ContactModel,
    tol: Tolerances,
    steps: int = 12,
) -> float:
    """Smallest friction coefficient (the same at every contact) at which the grasp of
    contacts ``pts`` (n, 3) metres with unit normals ``nrm`` (n, 3) is force closure under
    ``contact`` (linearised, in its frame; its friction the upper end), to within
    ``friction / 2**steps``.

    Force closure is monotone in it (the linearised cones grow with it and hold their
    normals), and so is the signed distance ``d(s)`` from the origin to the boundary of the
    wrenches' hull, so its root is bracketed and found by regula falsi with the Illinois
    correction (steps kept at least half the precision inside the bracket, so each one
    shrinks it; about 6 hulls instead of 12 for bisection).
    """
    mu = contact.friction
    zero = np.zeros((0, 6))

    def distance(s: float) -> float:
        w = replace(contact, friction=s).wrenches(pts, nrm).reshape(1, -1, 6)
        return float(grasp_epsilons(zero, w)[0][0])

    width = mu / 2.0**steps
    lo, hi = 0.0, mu
    d_lo, d_hi = math.nan, distance(mu)
    side = 0
    for _ in range(4 * steps):
        if hi - lo <= width:
            break
        if math.isfinite(d_lo) and math.isfinite(d_hi) and d_hi > d_lo:
            s = hi - d_hi * (hi - lo) / (d_hi - d_lo)
        else:
            s = 0.5 * (lo + hi)
        s = min(max(s, lo + 0.5 * width), hi - 0.5 * width)
        d = distance(s)
        if math.isfinite(d) and d > tol.strict:
            hi, d_hi = s, d
            if side > 0:
                d_lo *= 0.5
            side = 1
        else:
            lo, d_lo = s, d
            if side < 0:
                d_hi *= 0.5
            side = -1
    return hi


def certify(s: Search, idx: IntArray, prefer: int) -> tuple[int, Certificate, float] | None:
    """A certificate of the grasp on candidates ``idx`` (n,), its basis numbered over the
    grasp's contacts, and the margin.

    The paper's form first: one contact ``j`` (``prefer`` first) as the n-th finger, the basis
    from the other n-1 (which must reach rank 6), and the exact-test margin of ``j``. When no
    contact's others reach rank 6 (always so with 3 fingers), the basis is taken from all the
    contacts' wrenches and ``g`` from ``j``'s cone (the 7 still positively span R^6), with the
    certificate basis's margin.
    """
    n = len(idx)
    order = [prefer, *[k for k in range(n) if k != prefer]]
    for j in [*order, -1]:
        fixed = np.delete(np.arange(n), j) if j >= 0 else np.arange(n)
        finger = j if j >= 0 else prefer
        try:
            res = nth_finger_of(
                s.contact,
                s.pts[idx[fixed]],
                s.nrm[idx[fixed]],
                s.pts[idx[finger] : idx[finger] + 1],
                s.nrm[idx[finger] : idx[finger] + 1],
                tol=s.tol,
            )
        except DegenerateContactsError:
            continue
        cert = res.certificate(0)
        if cert is None:
            continue
        basis = cert.basis.copy()
        basis[:, 0] = fixed[basis[:, 0]]
        out = Certificate(
            candidate=int(s.ids[idx[finger]]),
            basis=basis,
            wrench=cert.wrench,
            coefficients=cert.coefficients,
        )
        return finger, out, float(res.margin[0])
    return None


def clearance(s: Search, idx: IntArray, obstacles: tuple[Plane | Box, ...]) -> float:
    pts, nrm = s.pts[idx], s.nrm[idx]
    values = [math.inf]
    if s.finger is not None:
        d = finger_distances(pts, nrm, pts, nrm, s.finger)
        np.fill_diagonal(d, np.inf)
        values.append(float(d.min()))
    if obstacles:
        values.append(float(obstacle_distances(pts, nrm, s.finger, obstacles).min()))
    return min(values)
