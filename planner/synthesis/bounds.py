"""Upper bounds of epsilon from support functions: the table the search scores sets with.

Each candidate's friction cone has a support function ``h_c(u) = max_j u . w_cj`` over its
primitive wrenches; the epsilon of a grasp ``S`` is ``min_u max_{c in S} h_c(u)`` over unit
directions ``u``, so the same minimum over a fixed set of directions is an upper bound. The
table holds ``h`` for every candidate along random directions and, as the search computes
hulls, along their facet normals (a ring buffer).
"""

from __future__ import annotations

import numpy as np

from planner._types import FloatArray, IntArray
from planner.synthesis.tuning import SearchTuning


class BoundTable:
    """The ``(candidates, directions)`` float32 table of support values of ``wrenches``.

    Parameters
    ----------
    wrenches : (C, g, 6) float
        Each candidate's primitive wrenches (normalised wrench units).
    rng : numpy Generator
        Draws the random base directions (``tuning.base_directions`` of them, at once).
    tuning : SearchTuning
    """

    def __init__(
        self, wrenches: FloatArray, rng: np.random.Generator, tuning: SearchTuning
    ) -> None:
        self.wrenches = wrenches
        self.base = base_n = tuning.base_directions
        # generators per candidate: m, or 2 m for soft fingers (the wrenches' rows)
        self.g = wrenches.shape[1]
        scale = max(1.0, float(np.abs(wrenches).max(initial=0.0)))
        # bounds from the float32 table are padded by far more than its rounding; bounds in
        # float64 by more than qhull's joggle (~1e-11) but less than an improvement (rise)
        self.slack32, self.slack64 = 1e-5 * scale, 1e-10 * scale
        n_cand = len(wrenches)
        width = base_n + tuning.learned_directions
        width = max(base_n, min(width, tuning.table_floats // max(n_cand, 1)))
        self.dirs = np.zeros((width, 6))
        base = rng.standard_normal((base_n, 6))
        self.dirs[:base_n] = base / np.linalg.norm(base, axis=1, keepdims=True)
        self.table = np.zeros((n_cand, width), dtype=np.float32)
        self.table[:, :base_n] = self._support(self.dirs[:base_n])
        self.n_dirs = base_n
        self.next_slot = base_n
        self.pending: list[FloatArray] = []

    def _support(self, dirs: FloatArray) -> FloatArray:
        """(C, len(dirs)) float: ``max_j w_cj . u`` per candidate and direction."""
        n_cand = len(self.wrenches)
        out = np.empty((n_cand, len(dirs)))
        step = max(1, 2_000_000 // max(1, self.g * len(dirs)))
        for s in range(0, n_cand, step):
            part = self.wrenches[s : s + step]
            prod = part.reshape(-1, 6) @ dirs.T  # one 2D product: (rows * m, d)
            out[s : s + len(part)] = prod.reshape(len(part), self.g, -1).max(axis=1)
        return out

    def learn(self, normals: FloatArray) -> None:
        """Queue unit directions (facet normals of computed hulls) for the table; they enter it
        (a ring buffer after the random base directions) at the next :meth:`flush`."""
        if len(self.dirs) > self.base and len(normals):
            self.pending.extend(np.asarray(normals, dtype=np.float64))

    def flush(self) -> None:
        """Put the queued directions into the table: one pass over every candidate's wrenches
        for all of them (a pass per hull costs ~10 ms with 50,000 candidates)."""
        width = len(self.dirs)
        room = width - self.base
        queued = self.pending[-room:] if room > 0 else []
        self.pending = []
        if not queued:
            return
        cols = []
        for u in queued:
            slot = self.next_slot
            self.dirs[slot] = u
            cols.append(slot)
            self.next_slot = slot + 1 if slot + 1 < width else self.base
            self.n_dirs = max(self.n_dirs, slot + 1)
        cols_arr = np.array(cols)
        self.table[:, cols_arr] = self._support(self.dirs[cols_arr])

    def set_bounds(self, sets: IntArray, base_only: bool = False) -> FloatArray:
        """(U,) float: upper bounds of the epsilon of whole sets of candidates (U, n)."""
        if not base_only:
            self.flush()
        nd = self.base if base_only else self.n_dirs
        out = np.empty(len(sets))
        step = max(1, 4_000_000 // max(1, sets.shape[1] * nd))
        for s in range(0, len(sets), step):
            part = sets[s : s + step]
            out[s : s + len(part)] = self.table[part, :nd].max(axis=1).min(axis=1)
        return out + self.slack32

    def completion_bounds(self, others: IntArray, cands: IntArray, ceiling: float) -> FloatArray:
        """(len(cands),) float: upper bounds of the epsilon of ``others`` plus each candidate,
        from the table's directions along which ``others`` reach at most ``ceiling`` (``inf``
        where no direction is left)."""
        self.flush()
        nd = self.n_dirs
        h_others = self.table[others, :nd].max(axis=0)
        low = h_others <= ceiling
        if not low.any():
            return np.full(len(cands), np.inf)
        out = np.empty(len(cands))
        step = max(1, 4_000_000 // nd)
        for s in range(0, len(cands), step):
            part = cands[s : s + step]
            rows = self.table[part, :nd]
            if not low.all():
                rows = rows[:, low]
            out[s : s + len(part)] = np.maximum(rows, h_others[low]).min(axis=1)
        return out + self.slack32

    def along(
        self, fixed_w: FloatArray, cands: IntArray, dirs: FloatArray, ceiling: float
    ) -> FloatArray:
        """Bounds of ``fixed + c`` along extra unit directions ``dirs`` (d, 6), those along which
        the fixed wrenches reach at most ``ceiling`` (the others cannot lower a bound that is
        already below it; ``inf`` where none is left)."""
        dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
        h_fixed = (fixed_w @ dirs.T).max(axis=0)
        low = h_fixed <= ceiling
        dirs, h_fixed = dirs[low], h_fixed[low]
        if len(dirs) == 0:
            return np.full(len(cands), np.inf)
        out = np.empty(len(cands))
        step = max(1, 2_000_000 // max(1, self.g * len(dirs)))
        for s in range(0, len(cands), step):
            part = cands[s : s + step]
            prod = self.wrenches[part].reshape(-1, 6) @ dirs.T
            h = prod.reshape(len(part), self.g, -1).max(axis=1)
            out[s : s + len(part)] = np.maximum(h, h_fixed).min(axis=1)
        return out + self.slack64

    def transplanted(self, fixed_w: FloatArray, cands: IntArray, facets: IntArray) -> FloatArray:
        """Bounds of ``fixed + c`` from known facets (f, 6) carried over to each candidate.

        A facet of another hull through some fixed wrenches and the placed finger's edge
        wrenches ``j`` (ids ``-1 - j``) becomes, for candidate ``c``, the hyperplane through the
        same fixed wrenches and ``c``'s edge wrenches ``j``: for neighbouring candidates nearly
        the facet that limits them, so its support value is a tight bound (any unit direction
        gives a valid one)."""
        out = np.full(len(cands), np.inf)
        if len(facets) == 0 or len(cands) == 0:
            return out
        flat_w = self.wrenches.reshape(-1, 6)
        moving = facets < 0
        fixed_part = flat_w[np.where(moving, 0, facets)]  # (f, 6, 6)
        edge = np.where(moving, -facets - 1, 0)
        own = self.wrenches[cands][:, edge]  # (r, f, 6, 6)
        pts = np.where(moving[None, :, :, None], own, fixed_part[None])
        # the hyperplane through the 6 points: pts . x = 1 (a tiny ridge for the systems of
        # coplanar points, 4 edges of one cone; a system still singular gives no bound)
        ridge = 1e-12 * max(1.0, float(np.abs(pts).max())) * np.eye(6)
        ones = np.ones(6)
        with np.errstate(all="ignore"):
            try:
                normal = np.linalg.solve(pts + ridge, ones[..., None])[..., 0]
            except np.linalg.LinAlgError:
                normal = np.full(pts.shape[:3], np.nan)
                for r, f in np.ndindex(*pts.shape[:2]):
                    try:
                        normal[r, f] = np.linalg.solve(pts[r, f] + ridge, ones)
                    except np.linalg.LinAlgError:
                        continue
        length = np.linalg.norm(normal, axis=2, keepdims=True)
        ok = np.isfinite(length[..., 0]) & (length[..., 0] > 0)
        u = np.where(ok[..., None], normal / np.where(ok[..., None], length, 1.0), 0.0)
        h_fixed = np.einsum("rfd,nd->rfn", u, fixed_w).max(axis=2)
        h_cand = np.einsum("rfd,rjd->rfj", u, self.wrenches[cands]).max(axis=2)
        value = np.where(ok, np.maximum(h_fixed, h_cand), np.inf).min(axis=1)
        return np.asarray(value + self.slack64, dtype=np.float64)
