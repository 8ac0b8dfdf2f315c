"""The exact move: the best location of one more finger given the others.

An exact n-th finger query (:func:`planner.nth_finger`) decides which candidates complete force
closure; a branch-and-bound over the support-function bounds (:mod:`planner.synthesis.bounds`)
finds the best of them by epsilon, exactly. With 3 fingers the other two never reach rank 6:
the branch-and-bound over hulls alone, the classic test, answers instead.
"""

from __future__ import annotations

import math

import numpy as np

from planner._types import BoolArray, FloatArray, IntArray
from planner.closure.hull import JOGGLE_FIRST, convex_hull
from planner.closure.nth_finger import nth_finger_of
from planner.closure.quality import grasp_epsilons
from planner.errors import DegenerateContactsError
from planner.synthesis.search import Search


def _hull(points: FloatArray) -> FloatArray | None:
    """(F, 7) float: the facets ``(unit normal, offset)`` of the hull of ``points`` (6D, joggled),
    ``normal . x + offset <= 0`` inside; None when qhull fails."""
    hull = convex_hull(points, JOGGLE_FIRST).result
    return None if hull is None else np.asarray(hull.equations)


def _front(alive: BoolArray, ub: FloatArray, ids: IntArray, k: int) -> IntArray:
    """The first ``k`` alive rows by bound (descending), ties by id: the same rows as a full
    sort gives (every row tied with the k-th is sorted too), without sorting the rest."""
    live = np.flatnonzero(alive)
    if len(live) > k:
        kth = np.partition(-ub[live], k - 1)[k - 1]
        live = live[-ub[live] <= kth]
    return np.asarray(live[np.lexsort((ids[live], -ub[live]))][:k], dtype=np.intp)


def _moving_only(facets: IntArray | None) -> IntArray:
    """The facets (f, 6) with at least one vertex of the finger being placed (id < 0)."""
    if facets is None or len(facets) == 0:
        return np.zeros((0, 6), dtype=np.intp)
    facets = np.asarray(facets, dtype=np.intp).reshape(-1, 6)
    return facets[(facets < 0).any(axis=1)]


def _stacked_ids(facets: IntArray, others: IntArray, cand: int, m: int) -> IntArray:
    """Facets (k, 6) of a hull of ``(others' wrenches, cand's wrenches)`` as flat wrench ids
    (``row * m + edge``); padding rows dropped."""
    f = facets[(facets >= 0).all(axis=1)]
    n_fixed = len(others) * m
    rows = np.where(f < n_fixed, others[np.minimum(f, n_fixed - 1) // m], cand)
    edges = np.where(f < n_fixed, f % m, f - n_fixed)
    return np.asarray(rows * m + edges, dtype=np.intp)


def best_completion(
    s: Search,
    others: IntArray,
    incumbent: float,
    seed_facets: IntArray | None = None,
    allowed: BoolArray | None = None,
) -> tuple[int, float, IntArray] | None:
    """The best location, by epsilon, of one more finger given ``others`` (k,): an exact
    n-th finger query over the allowed candidates that could beat ``incumbent``, then a
    branch-and-bound over the feasible ones. ``seed_facets`` (f, 6): facets of a known hull
    (flat wrench ids, ``-1 - edge`` for the finger being placed) that tighten the bounds of
    its neighbours. ``allowed`` (C,) bool: only these candidates may take the finger (a hand's
    finger: where it reaches). Returns the candidate, its epsilon and its hull's nearest facets
    (flat ids), or None when no candidate beats ``incumbent``."""
    s.tick()
    mask = s.allowed(others)
    if allowed is not None:
        mask &= allowed
    cands = np.flatnonzero(mask)
    if len(cands) == 0:
        return None
    threshold = incumbent + max(s.tuning.rise * abs(incumbent), s.tol.strict)
    ub = s.bounds.completion_bounds(others, cands, math.inf)
    keep = ub > threshold
    cands, ub = cands[keep], ub[keep]
    keep = s.clear_of(others, cands)
    cands, ub = cands[keep], ub[keep]
    if len(cands) == 0:
        return None
    s.queries += 1
    fixed_w = s.wrenches[others].reshape(-1, 6)
    hull = _hull(fixed_w)
    own = np.zeros((0, 6)) if hull is None else hull[:, :-1]
    if hull is not None and float(hull[:, -1].max()) < -s.tol.strict:
        # the others are force closure already: every candidate completes it (the exact
        # query would say so after certifying every one of them)
        return _top1(s, others, cands, ub, threshold, seed_facets, own)
    # the exact query in chunks, in decreasing order of the bound: a chunk whose bounds
    # cannot beat the best found so far ends it (with many candidates, most are never
    # asked); each chunk's feasible candidates go through the branch-and-bound
    order = np.lexsort((s.ids[cands], -ub))
    cands, ub = cands[order], ub[order]
    best: tuple[int, float, IntArray] | None = None
    floor = threshold
    extra: FloatArray | None = None
    for start in range(0, len(cands), s.tuning.query_chunk):
        if ub[start] <= floor:
            break
        s.tick()
        part = cands[start : start + s.tuning.query_chunk]
        try:
            res = nth_finger_of(
                s.contact,
                s.pts[others],
                s.nrm[others],
                s.pts[part],
                s.nrm[part],
                certify=False,
                tol=s.tol,
            )
        except DegenerateContactsError:
            # the others do not reach rank 6 (always so for two contacts: nothing they
            # push makes a torque about the line through them), so the engine cannot
            # answer; the branch-and-bound over hulls alone (the classic test) still finds
            # the best exactly
            s.queries -= 1
            return _top1(s, others, cands, ub, threshold, seed_facets, own)
        if extra is None:
            cone = res.fixed_cone
            extra = own if cone is None else np.vstack([own, cone.facets])
        feas = res.feasible
        if not feas.any():
            continue
        part_ub = ub[start : start + s.tuning.query_chunk][feas]
        found = _top1(s, others, part[feas], part_ub, floor, seed_facets, extra)
        if found is not None:
            best, floor = found, found[1]
    return best


def _top1(
    s: Search,
    others: IntArray,
    cands: IntArray,
    ub: FloatArray,
    threshold: float,
    seed_facets: IntArray | None,
    extra: FloatArray,
) -> tuple[int, float, IntArray] | None:
    """The candidate of highest epsilon above ``threshold`` (ties: lowest id), exactly:
    hulls in decreasing order of the bound, each teaching its facets to the bounds (as
    directions, and carried over to the candidates next in line), until the best found is
    at least every remaining bound. The bounds along ``extra`` directions (the facets of
    the others' hull and cone) are applied to the candidates as they come near the front
    (with many candidates most never do)."""
    fixed_w = s.wrenches[others].reshape(-1, 6)
    n_fixed = len(fixed_w)
    ids = s.ids[cands]
    best_eps, best_key, best = -math.inf, -math.inf, -1
    best_facets = np.zeros((0, 6), dtype=np.intp)
    pool = _moving_only(seed_facets)
    given = np.zeros(len(cands), dtype=np.intp)  # facets of the pool each row has had
    tight = np.zeros(len(cands), dtype=bool)  # bounded along ``extra`` already
    alive = ub > threshold
    batch = s.threads if s.executor is not None else 1
    while alive.any():
        s.tick()
        order = _front(alive, ub, ids, s.tuning.tighten_rows)
        # the rows next in line: their fingers checked against the object (once per
        # candidate, only for those that come this far), and the facets they have not had
        rows = order[: s.tuning.transplant_rows]
        hit = ~s.object_free(cands[rows])
        if hit.any():
            alive[rows[hit]] = False
            continue
        if not tight[rows].all():
            near = order[: s.tuning.tighten_rows]
            near = near[~tight[near]]
            bound = s.bounds.along(fixed_w, cands[near], extra, float(ub[near].max()))
            ub[near] = np.minimum(ub[near], bound)
            tight[near] = True
            alive &= ub > max(threshold, best_eps)
            continue
        for start in np.unique(given[rows]):
            if start >= len(pool):
                continue
            part = rows[given[rows] == start]
            ub[part] = np.minimum(
                ub[part], s.bounds.transplanted(fixed_w, cands[part], pool[start:])
            )
            given[part] = len(pool)
        alive &= ub > max(threshold, best_eps)
        pick = _front(alive, ub, ids, batch)
        if len(pick) == 0:
            break
        if given[pick].min() < len(pool) or not tight[pick].all():
            continue  # a row moved up without its bounds: give them first
        eps, normals, facets = grasp_epsilons(
            fixed_w,
            s.wrenches[cands[pick]],
            s.threads,
            s.tuning.nearest_facets,
            executor=s.executor,
        )
        s.hulls += len(pick)
        alive[pick] = False
        for p, e, f in zip(pick, eps, facets, strict=True):
            if not (math.isfinite(e) and e > threshold):
                continue
            key = s.rank_key(float(e))
            if key > best_key or (key == best_key and ids[p] < ids[best]):
                best_eps, best_key, best = float(e), key, int(p)
                best_facets = _stacked_ids(f, others, int(cands[p]), s.g)
        learned = s.learn_from(normals)
        live = np.flatnonzero(alive)
        if len(live) and len(learned):
            bound = s.bounds.along(fixed_w, cands[live], learned, float(ub[live].max()))
            ub[live] = np.minimum(ub[live], bound)
        new = _facet_ids(s, facets, others, n_fixed)
        pool = np.vstack([pool, _moving_only(new)])[-s.tuning.facet_pool :]
        given = np.minimum(given, len(pool))
        alive &= ub > max(threshold, best_eps)
    if best < 0:
        return None
    return int(cands[best]), best_eps, best_facets


def _facet_ids(s: Search, facets: IntArray, others: IntArray, n_fixed: int) -> IntArray:
    """Hull facets ((h, F, 6) row indices into the fixed rows, then the candidate's) as
    ids of the pool: a fixed row as ``finger * m + edge``, a candidate's row ``j`` as
    ``-1 - j``; facets padded with -1 are dropped."""
    f = facets.reshape(-1, 6)
    f = f[(f >= 0).all(axis=1)]
    safe = np.minimum(f, n_fixed - 1)
    return np.asarray(
        np.where(f < n_fixed, others[safe // s.g] * s.g + safe % s.g, -1 - (f - n_fixed)),
        dtype=np.intp,
    )
