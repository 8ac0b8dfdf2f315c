"""The search's state: candidates, their wrenches and bounds, collisions, the grasps it holds.

The strategies (:mod:`planner.synthesis.strategies`) drive it; the exact moves are in
:mod:`planner.synthesis.completion`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import trimesh

from planner._types import BoolArray, FloatArray, IntArray
from planner.closure.contact_model import ContactModel
from planner.closure.quality import grasp_epsilons
from planner.config import Tolerances
from planner.geometry.collision import FingerModel, check_fingers, finger_distances
from planner.synthesis.bounds import BoundTable
from planner.synthesis.distance import bottleneck_within
from planner.synthesis.tuning import SearchTuning


def synthesis_candidates(
    mesh: trimesh.Trimesh, source: str, samples: int, seed: int
) -> tuple[IntArray, FloatArray, FloatArray]:
    """The candidates of a synthesis: ids (C,), points (C, 3) metres and outward normals
    (C, 3): the mesh's vertices with trimesh's vertex normals (``source="vertices"``), or
    ``samples`` seeded area-weighted surface samples with their face normals."""
    if source == "vertices":
        pts = np.asarray(mesh.vertices, dtype=np.float64)
        nrm = np.asarray(mesh.vertex_normals, dtype=np.float64)
        return np.arange(len(pts)), pts, nrm
    pts, face = trimesh.sample.sample_surface(mesh, samples, seed=seed)
    nrm = np.asarray(mesh.face_normals, dtype=np.float64)[face]
    return np.arange(len(pts)), np.asarray(pts, dtype=np.float64), nrm


def row_ids(sets: IntArray, facets: IntArray, m: int) -> IntArray:
    """Facets (U, k, 6) of hulls of whole sets (U, n) as flat wrench ids (``row * m + edge``)."""
    safe = np.maximum(facets, 0)
    rows = np.take_along_axis(sets[:, None, :], (safe // m).reshape(len(sets), 1, -1), axis=2)
    return np.asarray(rows.reshape(facets.shape) * m + safe % m, dtype=np.intp)


def rank_key(value: float, digits: int) -> float:
    """``value`` rounded to ``digits`` significant digits (how epsilons are compared)."""
    if not math.isfinite(value) or value == 0.0:
        return value
    mag = math.floor(math.log10(abs(value)))
    scale = 10.0 ** (digits - 1 - mag)
    return round(value * scale) / scale


@dataclass(eq=False)
class HeldGrasp:
    """A force-closure grasp held by the search (mutable: moves change it)."""

    idx: IntArray  # (n,) candidate positions (rows of the search's arrays)
    eps: float
    stable: set[int] = field(default_factory=set)  # fingers no move can improve
    turn: int = 0  # the next finger to try
    last: int = -1  # the finger placed last
    alive: bool = True
    facets: IntArray = field(default_factory=lambda: np.zeros((0, 6), dtype=np.intp))
    # a move that would bring it within the separation of another held grasp is not made (the
    # grasps started beyond the planned attempts: each stays a grasp of its own)
    keep_apart: bool = False


class OutOfTime(Exception):
    """The search's deadline passed (raised by :meth:`Search.tick`)."""


class Search:
    """State shared by the strategies: candidates (rows: ``pts`` (C, 3) metres, unit ``nrm``
    (C, 3), ``ids`` (C,)), their wrenches under ``contact`` (the contact model in the object's
    frame), the support-function table of the bounds (:attr:`bounds`), collision data, the
    clock and the counters."""

    def __init__(
        self,
        pts: FloatArray,
        nrm: FloatArray,
        ids: IntArray,
        clear_of_obstacles: BoolArray,
        mesh: trimesh.Trimesh,
        *,
        fingers: int,
        contact: ContactModel,
        finger: FingerModel | None,
        keep_out: float,
        separation: float,
        rng: np.random.Generator,
        threads: int,
        executor: ThreadPoolExecutor | None,
        deadline: float,
        tol: Tolerances,
        tuning: SearchTuning,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.pts, self.nrm, self.ids = pts, nrm, ids
        self.mesh = mesh
        self.clear_of_obstacles = clear_of_obstacles
        # the finger against the object, checked when first needed (fcl, ~20 us a candidate):
        # 1 free, 0 collides, -1 not checked yet
        self.object_state = np.full(len(pts), 1 if finger is None else -1, dtype=np.int8)
        self.n = fingers
        self.contact = contact  # in the object's frame
        self.finger, self.keep_out, self.sep = finger, keep_out, separation
        self.rng, self.threads, self.executor = rng, threads, executor
        self.deadline, self.tol = deadline, tol
        self.tuning = tuning
        self.clock = clock
        self.out_of_time = False
        self.queries = 0
        self.hulls = 0
        self.wrenches = contact.wrenches(pts, nrm)
        self.bounds = BoundTable(self.wrenches, rng, tuning)
        # generators per candidate: m, or 2 m for soft fingers (the wrenches' rows)
        self.g = self.bounds.g
        self.held: list[HeldGrasp] = []
        self.made = 0
        # the start sets (sorted rows) tried so far, so that the search beyond the planned
        # attempts never repeats one
        self.tried: set[tuple[int, ...]] = set()
        # set by the search when it can say why it ended early ("crowded", "exhausted"), and
        # then how many sets it listed (for "exhausted")
        self.ended = ""
        self.listed = 0
        self.t0 = clock()
        self.to_count: float | None = None

    def rank_key(self, value: float) -> float:
        """``value`` as epsilons are compared (:func:`rank_key`)."""
        return rank_key(value, self.tuning.rank_digits)

    # -- clock ----------------------------------------------------------------------------------

    def tick(self) -> None:
        if self.clock() > self.deadline:
            self.out_of_time = True
            raise OutOfTime

    # -- collisions -----------------------------------------------------------------------------

    @property
    def free(self) -> BoolArray:
        """(C,) bool: candidates where a finger may be free on its own (clear of the obstacles,
        and not known to collide with the object)."""
        return np.asarray(self.clear_of_obstacles & (self.object_state != 0))

    @property
    def pool(self) -> IntArray:
        return np.flatnonzero(self.free)

    def object_free(self, rows: IntArray) -> BoolArray:
        """(len(rows),) bool: the finger on each candidate is clear of the object (apart from its
        contact); checked once per candidate."""
        rows = np.asarray(rows, dtype=np.intp)
        todo = np.unique(rows[self.object_state[rows] < 0])
        if len(todo):
            assert self.finger is not None
            report = check_fingers(
                self.mesh,
                np.zeros((0, 3)),
                np.zeros((0, 3)),
                self.pts[todo],
                self.nrm[todo],
                self.finger,
            )
            self.object_state[todo] = report.object_ok.astype(np.int8)
        return np.asarray(self.object_state[rows] == 1)

    def allowed(self, others: IntArray) -> BoolArray:
        """(C,) bool: candidates where a finger may be free on its own and whose contact is far
        enough from ``others``' contacts (see :meth:`clear_of` for their fingers)."""
        mask = self.free.copy()
        for o in others:
            mask &= np.linalg.norm(self.pts - self.pts[o], axis=1) >= self.keep_out
        return mask

    def clear_of(self, others: IntArray, cands: IntArray) -> BoolArray:
        """(len(cands),) bool: the finger on each candidate is clear of ``others``' fingers."""
        if self.finger is None or len(cands) == 0:
            return np.ones(len(cands), dtype=bool)
        d = finger_distances(
            self.pts[cands], self.nrm[cands], self.pts[others], self.nrm[others], self.finger
        )
        return np.asarray(d.min(axis=1) >= self.finger.clearance)

    def set_clear(self, idx: IntArray) -> bool:
        """The fingers of one set are each free on their own, their contacts far enough apart
        and the fingers clear of each other."""
        if not self.object_free(idx).all():
            return False
        p = self.pts[idx]
        gap = np.linalg.norm(p[:, None] - p[None], axis=2)
        np.fill_diagonal(gap, np.inf)
        if gap.min() < self.keep_out:
            return False
        if self.finger is not None:
            d = finger_distances(p, self.nrm[idx], p, self.nrm[idx], self.finger)
            np.fill_diagonal(d, np.inf)
            return bool(d.min() >= self.finger.clearance)
        return True

    # -- exact pieces ---------------------------------------------------------------------------

    def epsilons(self, sets: IntArray) -> tuple[FloatArray, IntArray]:
        """Epsilon of whole sets (U, n) of candidates (one hull each; learns directions).

        Returns the (U,) epsilons and the (U, k, 6) flat wrench ids (``row * m + edge``) of each
        hull's facets nearest the origin (-1 as padding)."""
        self.tick()
        w = self.wrenches[sets].reshape(len(sets), -1, 6)
        eps, normals, facets = grasp_epsilons(
            np.zeros((0, 6)), w, self.threads, self.tuning.nearest_facets, executor=self.executor
        )
        self.hulls += len(sets)
        self.learn_from(normals)
        return eps, np.where(facets >= 0, row_ids(sets, facets, self.g), -1)

    def learn_from(self, normals: FloatArray) -> FloatArray:
        """The valid facet normals among ``normals`` (U, k, 6); the two nearest of each hull go
        into the shared table."""
        flat = normals.reshape(-1, 6)
        flat = flat[np.linalg.norm(flat, axis=1) > 0.5]
        nearest = normals[:, :2].reshape(-1, 6)
        self.bounds.learn(nearest[np.linalg.norm(nearest, axis=1) > 0.5])
        return flat

    # -- held grasps ----------------------------------------------------------------------------

    def close(self, a: IntArray, b: IntArray) -> bool:
        pa, pb = self.pts[a], self.pts[b]
        if np.linalg.norm(pa.mean(axis=0) - pb.mean(axis=0)) > self.sep:
            return False  # matched contacts within sep have centroids within sep
        return bottleneck_within(pa, pb, self.sep)

    def apart_from(self, others: IntArray, grasps: list[HeldGrasp]) -> BoolArray:
        """(C,) bool: the candidates ``c`` for which ``others`` (n-1,) plus ``c`` is more than
        the separation from every grasp of ``grasps`` (exactly :meth:`close`'s rule: ``c``
        is within it of ``h`` iff some contact ``h_j`` is within the separation of ``c`` and
        ``others`` match the rest of ``h`` within it)."""
        mask = np.ones(len(self.pts), dtype=bool)
        if not grasps:
            return mask
        p = self.pts[others]  # (n-1, 3)
        held = self.pts[np.stack([h.idx for h in grasps])]  # (H, n, 3)
        near = np.linalg.norm(p[None, :, None] - held[:, None], axis=3) <= self.sep
        # only grasps each of whose n-1 others has a contact within the separation can be met
        for k in np.flatnonzero(near.any(axis=2).all(axis=1)):
            for j in range(held.shape[1]):
                rest = np.delete(held[k], j, axis=0)
                if near[k][:, np.arange(held.shape[1]) != j].any(axis=0).all() and (
                    bottleneck_within(p, rest, self.sep)
                ):
                    mask &= np.linalg.norm(self.pts - held[k, j], axis=1) > self.sep
        return mask

    def hold(self, g: HeldGrasp) -> bool:
        """Keep ``g`` unless a better held grasp is within the separation; drop the worse ones
        within it. Held grasps stay pairwise more than the separation apart."""
        key = self.rank_key(g.eps)
        near = [h for h in self.held if h is not g and self.close(g.idx, h.idx)]
        for h in near:
            if self.rank_key(h.eps) >= key:
                g.alive = False
                if g in self.held:
                    self.held.remove(g)
                return False
        for h in near:
            h.alive = False
            self.held.remove(h)
        if g not in self.held:
            self.held.append(g)
        g.alive = True
        return True

    def note_count(self, count: int) -> None:
        if self.to_count is None and len(self.held) >= count:
            self.to_count = (self.clock() - self.t0) * 1e3

    # -- sampling -------------------------------------------------------------------------------

    def random_sets(self, size: int, k: int) -> IntArray:
        """Up to ``size`` random sets of ``k`` distinct free candidates whose contacts are at
        least the keep-out apart (finger clearance is checked later, per set)."""
        pool = self.pool
        if len(pool) < k:
            return np.zeros((0, k), dtype=np.intp)
        draw = pool[
            np.argsort(self.rng.random((size, len(pool))), axis=1)[:, :k]
            if len(pool) <= 4 * k
            else self.rng.integers(0, len(pool), (size, k))
        ]
        ok = np.ones(len(draw), dtype=bool)
        for a in range(k):
            for b in range(a + 1, k):
                gap = np.linalg.norm(self.pts[draw[:, a]] - self.pts[draw[:, b]], axis=1)
                ok &= (draw[:, a] != draw[:, b]) & (gap >= self.keep_out)
        return np.asarray(draw[ok], dtype=np.intp)
