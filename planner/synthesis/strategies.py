"""The two strategies: ``"random"`` (the paper's protocol) and ``"guided"`` (ours).

See :mod:`planner.synthesis` for what each does and what ends a search.
"""

from __future__ import annotations

import itertools
import math
from collections import deque

import numpy as np

from planner._types import IntArray
from planner.synthesis.completion import best_completion
from planner.synthesis.search import HeldGrasp, Search


def run_random(s: Search, count: int, attempts: int, keep_going: bool) -> list[str]:
    """The paper's protocol: random non-aligned n-1 fingers, then the exact n-th; beyond the
    ``attempts`` draws (``keep_going``) new sets of n-1 while fewer than ``count`` are held."""
    buffer = np.zeros((0, s.n - 1), dtype=np.intp)
    rejected = 0
    more: MoreStarts | None = None
    listed_only = False  # random draws found nothing clear: the sets come from the list
    while True:
        planned = s.made < attempts
        if not planned and not (keep_going and len(s.held) < count):
            return []
        s.tick()
        if len(buffer) == 0:
            if planned and not listed_only:
                buffer = s.random_sets(64, s.n - 1)
            else:
                more = more or MoreStarts(s, s.n - 1)
                buffer = more.take(64)
                if len(buffer) == 0 and more.exhaustive:
                    s.ended, s.listed = "exhausted", more.total
                    return []
        if len(buffer) and s.set_clear(buffer[0]):
            others, buffer = buffer[0], buffer[1:]
            rejected = 0
        else:
            buffer = buffer[1:]
            rejected += 1
            if rejected >= s.tuning.max_rejected:
                more = more or MoreStarts(s, s.n - 1)
                if not more.exhaustive:
                    s.ended = "crowded"
                    return [_crowded(s, s.n - 1)]
                listed_only, rejected = True, 0
            continue
        s.made += 1
        s.tried.add(set_key(others))
        found = best_completion(s, others, 0.0)
        if found is None:
            continue
        c, eps, facets = found
        s.hold(HeldGrasp(idx=np.append(others, c), eps=eps, last=s.n - 1, facets=facets))
        s.note_count(count)


def set_key(idx: IntArray) -> tuple[int, ...]:
    """A set of candidate rows as the key of :attr:`Search.tried` (sorted)."""
    return tuple(sorted(int(i) for i in idx))


def _clear_sets(s: Search, pool: IntArray, k: int) -> IntArray:
    """(U, k) int: every set of ``k`` rows of ``pool`` (ascending) whose contacts are pairwise
    at least the keep-out apart, each row sorted, in lexicographic order."""
    total = math.comb(len(pool), k)
    flat = itertools.chain.from_iterable(itertools.combinations(range(len(pool)), k))
    sets = pool[np.fromiter(flat, dtype=np.intp, count=total * k).reshape(total, k)]
    ok = np.ones(total, dtype=bool)
    for a in range(k):
        for b in range(a + 1, k):
            gap = np.linalg.norm(s.pts[sets[:, a]] - s.pts[sets[:, b]], axis=1)
            ok &= gap >= s.keep_out
    return np.asarray(sets[ok], dtype=np.intp)


class MoreStarts:
    """Sets of ``k`` candidates for the search beyond the planned attempts, none tried before.

    When the free candidates make at most ``tuning.enumerable`` sets of ``k``, every set whose
    contacts keep the keep-out apart is listed once (in a seeded order) and taken in turn: when
    the list is used up, every set that could start the search has been tried (the others have
    a finger that collides or contacts too close) and :attr:`exhaustive` lets the search say
    that none is left. With more, seeded random draws skip the sets already tried."""

    def __init__(self, s: Search, k: int) -> None:
        self.s, self.k = s, k
        self.listed: IntArray | None = None
        self.next = 0
        self.total = 0
        pool = np.sort(s.pool)
        if math.comb(len(pool), k) <= s.tuning.enumerable:
            sets = _clear_sets(s, pool, k)
            self.listed = sets[s.rng.permutation(len(sets))]
            self.total = len(sets)

    @property
    def exhaustive(self) -> bool:
        """Every set is listed (then an empty :meth:`take` means none is left)."""
        return self.listed is not None

    def take(self, size: int) -> IntArray:
        """Up to ``size`` sets (size, k) not tried yet."""
        s, k = self.s, self.k
        out: list[IntArray] = []
        if self.listed is not None:
            while self.next < len(self.listed) and len(out) < size:
                row = self.listed[self.next]
                self.next += 1
                if set_key(row) not in s.tried:
                    out.append(row)
        else:
            sets = s.random_sets(size * s.tuning.sets_per_start, k)
            if len(sets):
                sets = np.unique(np.sort(sets, axis=1), axis=0)
                sets = sets[s.rng.permutation(len(sets))]
                out = [row for row in sets if set_key(row) not in s.tried][:size]
        return np.asarray(out, dtype=np.intp).reshape(-1, k)


def _crowded(s: Search, k: int) -> str:
    return (
        f"could not find {k} fingers clear of each other in {s.tuning.max_rejected} random draws "
        f"({len(s.pool)} collision-free candidates): the fingers may be too large for the object"
    )


def _starts(s: Search, batch: int) -> IntArray:
    """Up to ``batch`` starts: the best-bounded clear sets among ``tuning.sets_per_start`` random
    n-sets each (bounds on the random base directions only, so the starts do not depend on what
    the search has learned)."""
    sets = s.random_sets(batch * s.tuning.sets_per_start, s.n)
    if len(sets) == 0:
        return sets
    sets = np.unique(np.sort(sets, axis=1), axis=0)
    score = s.bounds.set_bounds(sets, base_only=True)
    order = np.lexsort((s.ids[sets].min(axis=1), -score))
    out = []
    for row in order:
        if s.set_clear(sets[row]):
            out.append(sets[row])
            if len(out) == batch:
                break
    return np.asarray(out, dtype=np.intp).reshape(-1, s.n)


def _proxy_climb(s: Search, idx: IntArray) -> IntArray:
    """The start climbed on the bounds alone: each finger in turn moved to the candidate of the
    highest bound given the others (table look-ups, no hull), while the bound rises."""
    idx = idx.copy()
    current = float(s.bounds.set_bounds(idx[None])[0])
    for _ in range(s.tuning.proxy_rounds):
        moved = False
        for i in range(s.n):
            others = np.delete(idx, i)
            cands = np.flatnonzero(s.allowed(others))
            if len(cands) == 0:
                continue
            if len(cands) > s.tuning.proxy_candidates:  # a seeded sample: each look-up is O(C x D)
                cands = np.sort(s.rng.choice(cands, s.tuning.proxy_candidates, replace=False))
            ub = s.bounds.completion_bounds(others, cands, math.inf)
            for j in np.argsort(-ub, kind="stable")[:8]:
                if ub[j] <= current * (1.0 + 1e-6):
                    break
                c = cands[j : j + 1]
                if s.object_free(c)[0] and s.clear_of(others, c)[0]:
                    idx[i], current, moved = int(c[0]), float(ub[j]), True
                    break
        if not moved:
            break
    return idx


def _realize(s: Search, idx: IntArray, climb: bool = True) -> HeldGrasp | None:
    """A force-closure grasp from a start (climbed on the bounds first when ``climb``): the
    start itself when it is force closure, otherwise the best repair of one finger by an exact
    n-th finger query (fingers tried in turn)."""
    if not s.set_clear(idx):
        return None
    if s.tuning.proxy_rounds and climb:
        idx = _proxy_climb(s, idx)
    values, facets = s.epsilons(idx[None])
    eps = float(values[0])
    if math.isfinite(eps) and eps > s.tol.strict:
        return HeldGrasp(idx=idx.copy(), eps=eps, facets=facets[0][(facets[0] >= 0).all(axis=1)])
    for i in range(s.n):
        others = np.delete(idx, i)
        found = best_completion(s, others, 0.0)
        if found is not None:
            c, e, f = found
            out = idx.copy()
            out[i] = c
            return HeldGrasp(idx=out, eps=e, stable={i}, turn=(i + 1) % s.n, last=i, facets=f)
    return None


def _improve(s: Search, g: HeldGrasp) -> None:
    """One move: the next finger not known to be stable is taken off and put back where the
    others allow the highest epsilon (a new location only when epsilon rises; for a grasp that
    keeps apart, the best location that keeps it more than the separation from every other
    held grasp)."""
    while g.turn in g.stable:
        g.turn = (g.turn + 1) % s.n
    i = g.turn
    g.turn = (i + 1) % s.n
    others = np.delete(g.idx, i)
    f = g.facets
    seed = np.where(f // s.g == g.idx[i], -1 - f % s.g, f)
    apart = s.apart_from(others, [h for h in s.held if h is not g]) if g.keep_apart else None
    found = best_completion(s, others, g.eps, seed, apart)
    if found is None:
        g.stable.add(i)
        return
    c, eps, facets = found
    g.idx = g.idx.copy()
    g.idx[i] = c
    g.eps = eps
    g.facets = facets
    g.stable = {i}
    g.last = i
    s.hold(g)


def _spread(s: Search, g: HeldGrasp, count: int) -> list[HeldGrasp]:
    """The grasps one finger away from ``g`` (a local optimum): for each finger in turn, the
    best location of it that puts the grasp more than the separation from every held grasp
    (an exact move). Each one found is held (it keeps apart: it climbs only where it stays a
    grasp of its own). On a box, whose flat faces give many grasps nearly as good as the best
    one, these are the next best grasps; the best ``count`` random starts rarely reach them."""
    out = []
    for i in range(s.n):
        others = np.delete(g.idx, i)
        f = g.facets
        seed = np.where(f // s.g == g.idx[i], -1 - f % s.g, f)
        # only a grasp that would be among the best count is worth finding (the bound of
        # most candidates is below the count-th epsilon: they are never asked)
        floor = _kth(s, count)
        found = best_completion(s, others, floor, seed, s.apart_from(others, s.held))
        if found is None:
            continue
        c, eps, facets = found
        idx = g.idx.copy()
        idx[i] = c
        child = HeldGrasp(idx=idx, eps=eps, stable={i}, turn=(i + 1) % s.n, last=i, facets=facets)
        child.keep_apart = True
        if s.hold(child):
            out.append(child)
    return out


def _kth(s: Search, count: int) -> float:
    """The epsilon of the ``count``-th best held grasp (``count`` are held)."""
    return sorted((h.eps for h in s.held), reverse=True)[count - 1]


def run_guided(s: Search, count: int, attempts: int, keep_going: bool) -> list[str]:
    """Promising starts, each climbed by exact n-th finger moves until no finger can improve
    or it falls out of the best ``count`` (see the module docstring); ``count`` grasps are in
    flight at a time. Beyond the ``attempts`` starts (``keep_going``), while fewer than
    ``count`` are held: starts never tried before (:class:`MoreStarts`), taken as they are
    and climbed only where they stay apart from the held grasps, until ``count`` are held or
    none is left. When random draws find no set of fingers clear of each other and the sets
    can be listed, the starts come from the list from then on (planned or not)."""
    active: deque[HeldGrasp] = deque()
    starts = np.zeros((0, s.n), dtype=np.intp)
    empty = 0
    more: MoreStarts | None = None
    none_left = False
    listed_only = False  # random draws found nothing clear: the starts come from the list
    while True:
        planned = s.made < attempts
        beyond = keep_going and not planned and len(s.held) < count
        if len(active) < count and (planned or beyond) and not none_left:
            if len(starts) == 0:
                if planned and not listed_only:
                    starts = _starts(s, s.tuning.start_batch)
                else:
                    more = more or MoreStarts(s, s.n)
                    starts = more.take(s.tuning.start_batch)
                    if len(starts) == 0 and more.exhaustive:
                        none_left = True
                        s.listed = more.total
                        continue
                if len(starts) == 0:
                    empty += 1
                    if (
                        empty * s.tuning.start_batch * s.tuning.sets_per_start
                        >= s.tuning.max_rejected
                    ):
                        more = more or MoreStarts(s, s.n)
                        if not more.exhaustive:
                            s.ended = "crowded"
                            return [_crowded(s, s.n)]
                        listed_only, empty = True, 0
                    continue
            start, starts = starts[0], starts[1:]
            if (listed_only or not planned) and set_key(start) in s.tried:
                continue
            s.made += 1
            s.tried.add(set_key(start))
            listing = listed_only or not planned
            g = _realize(s, start, climb=not listing)
            if g is not None:
                g.keep_apart = listing
                if s.hold(g):
                    active.append(g)
                    s.note_count(count)
            continue
        if not active:
            if none_left and len(s.held) < count:
                s.ended = "exhausted"
            return []
        g = active.popleft()
        if not g.alive:
            continue
        if s.tuning.focus and len(s.held) > count:
            kth = sorted((h.eps for h in s.held), reverse=True)[count - 1]
            if g.eps < kth:
                continue  # not among the best `count`: it stays held, it stops climbing
        if s.tuning.moves:
            _improve(s, g)
        else:
            g.stable.update(range(s.n))  # an ablation: every finger where the others want it
        s.note_count(count)
        if g.alive and len(g.stable) < s.n:
            active.append(g)
        elif (
            g.alive
            and s.tuning.spread
            and s.made < attempts
            and len(s.held) >= count
            and g.eps >= _kth(s, count)
        ):
            for child in _spread(s, g, count):
                active.append(child)
                s.note_count(count)
