"""The search for whole grasps of a real hand: wrist poses, fingers closed onto the object,
then each finger moved by the reachable exact n-th finger query, and the wrist refined.

It runs on the fingertip search's state (:class:`planner.synthesis.search.Search`: the
candidates, their wrenches and bounds, the held grasps and their diversity) and adds what a
hand needs: where each finger reaches from a wrist pose (inverse kinematics,
:func:`planner.solve_ik`), and whether the whole hand is free (:func:`planner.hands.check_hand`,
with the link pairs and touching fingertips of the hand-aware plan).

``"guided"``:

1. *Starts.* Batches of seeded wrist poses (:mod:`planner.synthesis.approach`), pre-shaped and
   closed until the fingertips touch; each touching tip is put exactly on its candidate
   (centre at ``p + r n``) by inverse kinematics. A start has every finger touching, or all
   but one (that one is then placed by the query of step 2), with the whole hand free. The
   starts of a batch are taken in decreasing order of the support-function bound of their
   contacts (:class:`planner.synthesis.bounds.BoundTable`).
2. *Moves.* Finger ``i`` of a held grasp is taken off and put back at the best location the
   other fingers allow *among those it reaches from this wrist* (the reachable exact n-th
   finger query: :func:`planner.synthesis.completion.best_completion` restricted to the
   candidates the finger's inverse kinematics places within the joint limits), moving only
   when epsilon rises and the whole hand there is free (else the next best, up to
   ``tuning.move_tries``). Fingers in turn until none improves.
3. *Wrist refinement.* Then the wrist is perturbed about the contacts' centroid (seeded); where
   every finger still reaches its contact and the whole hand is free with more clearance, the
   grasp moves there, and the moves start again from the new wrist (``tuning.wrist_rounds``).
4. *Diversity* as without a hand: grasps pairwise more than ``min_separation`` apart by the
   bottleneck distance of their contacts; ``count`` grasps climb at a time. With
   ``tuning.hold_gate``, depth first instead: a new start is made only when no grasp held
   has a step left, and steps 5 and 6 apply.
5. *Spread.* A grasp done climbing spreads at its wrist (:meth:`HandSearch.spread`): each
   finger moved to the best location it reaches beyond the separation from every held
   grasp; the grasps of one start spread while fewer than ``tuning.spread_family`` are held.
   With ``tuning.early_spread``, a grasp held while fewer than ``count`` are held also spreads
   at once, before it climbs.
6. *The gate* (:attr:`HandSearch.gate`, the motors' check of
   :mod:`planner.synthesis.hand_hold`): a start whose grasp fails it is not held (or climbs
   ``tuning.pending_steps`` steps unheld, held once it passes), a step of a held grasp that
   would fail it is undone, a spread grasp that fails it is not kept: every grasp held passes.
   Before its whole-hand check, a start passes the gate's screen (:attr:`HandSearch.screen`,
   ``tuning.start_turn``: the grip of its own touching fingers) or is passed over.

``"random"``, the paper-style protocol and the baseline: seeded wrist poses, the fingers closed,
no moves: a sample is kept when every finger touches, the whole hand is free and the contacts
are force closure.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from planner._types import BoolArray, FloatArray, IntArray
from planner.geometry.collision import Box, Plane
from planner.geometry.mesh import MeshInfo
from planner.hands.collision import HandCollisionOptions, check_hand
from planner.hands.kinematics import (
    fingertip_centres,
    forward_kinematics,
    ik_workspace,
    solve_ik,
)
from planner.hands.model import Hand
from planner.hands.pose import link_shapes, skipped_pairs, touching_spheres
from planner.synthesis.approach import (
    Closing,
    clear_wrists,
    close_fingers,
    hand_closing,
    preshapes,
    rotations_about,
    rough_signed_distance,
    wrist_samples,
)
from planner.synthesis.completion import best_completion
from planner.synthesis.search import HeldGrasp, Search


@dataclass(eq=False)
class HandHeld(HeldGrasp):
    """A held grasp of the hand: ``idx`` (n,) the candidate of each finger, in the hand's
    finger order; the wrist (4, 4) in the object frame; the whole configuration ``q`` (dof,)."""

    wrist: FloatArray = field(default_factory=lambda: np.eye(4))
    q: FloatArray = field(default_factory=lambda: np.zeros(0))
    clearance: float = math.inf
    refined: int = 0
    spread: bool = False  # its neighbours one finger away were looked for
    early: bool = False  # ... and before it climbed (while fewer than count were held)
    family: int = 0  # the start it came from (its number), shared by its spread
    # climbing but not held: it does not pass the search's gate yet (held once it does);
    # the steps it made so (at most tuning.pending_steps)
    pending: bool = False
    pending_steps: int = 0
    # finger -> (reach mask (C,), the finger's joint values (C, j)) from this wrist
    reach: dict[int, tuple[BoolArray, FloatArray]] = field(default_factory=dict)


@dataclass(frozen=True)
class _Start:
    """A closed sample: wrist (4, 4), configuration (dof,), candidate per finger (n,), -1 for
    the one finger that does not touch (at most one)."""

    wrist: FloatArray
    q: FloatArray
    rows: IntArray
    clearance: float


class HandSearch:
    """The hand's part of the search state (module docstring): ``s`` the fingertip search's
    state over the candidates, ``hand`` the model, ``info`` the object, ``obstacles``, ``seed``
    (the inverse kinematics' workspace samples)."""

    def __init__(
        self,
        s: Search,
        hand: Hand,
        info: MeshInfo,
        obstacles: tuple[Plane | Box, ...],
        seed: int,
    ) -> None:
        self.s, self.hand, self.info, self.obstacles, self.seed = s, hand, info, obstacles, seed
        self.tuning = s.tuning
        self.n = len(hand.fingers)
        self.names = hand.finger_names
        self.radii = np.array([f.tip.radius for f in hand.fingers])
        self.cols = [np.array([hand.joint_index(j) for j in f.joints]) for f in hand.fingers]
        self.closing: Closing = hand_closing(hand)
        self.tree = cKDTree(s.pts)
        # each finger's tip centre on each candidate (n, C, 3)
        self.targets = s.pts[None] + self.radii[:, None, None] * s.nrm[None]
        self.tip_trees = [cKDTree(t) for t in self.targets]
        # where no fingertip may stand: below a plane, or a candidate without a normal
        self.below = self._below_planes() | ~s.clear_of_obstacles[None, :]
        self.shapes = link_shapes(hand)
        self.skip = skipped_pairs(hand)
        self.touch = touching_spheres(hand, self.names)
        self.clouds = self._reach_clouds()
        self.workspaces = [ik_workspace(hand, name, seed) for name in self.names]
        self.probes = [self._finger_probes(fi) for fi in range(self.n)]
        self.checks = 0
        self.samples = 0
        self.empty_batches = 0
        # what a grasp must pass to be held, besides force closure and a free hand (the
        # motors' check, :class:`planner.synthesis.hand_hold.MotorCheck`); None: nothing
        self.gate: Callable[[HandHeld], bool] | None = None
        # with the gate, what a start must pass before its whole-hand check and its moves: a
        # cheap predictor of the gate on the start's own contacts (wrist (4, 4), configuration
        # (dof,), candidate per finger (n,), -1 where one does not touch); None: no screen
        self.screen: Callable[[FloatArray, FloatArray, IntArray], bool] | None = None
        self.screened = 0  # the starts passed over by :attr:`screen`

    def passes(self, g: HandHeld) -> bool:
        """``g`` passes :attr:`gate` (True without one)."""
        return self.gate is None or self.gate(g)

    # -- reach and collisions ---------------------------------------------------------------

    def _below_planes(self) -> BoolArray:
        """(n, C) bool: the finger's tip centre on the candidate is less than a radius above a
        plane obstacle (it cannot touch there)."""
        out = np.zeros(self.targets.shape[:2], dtype=bool)
        for o in self.obstacles:
            if isinstance(o, Plane):
                h = (self.targets - np.asarray(o.point)) @ np.asarray(o.normal)
                out |= h < self.radii[:, None]
        return out

    def _reach_clouds(self) -> list[cKDTree]:
        """Per finger, a k-d tree of its fingertip centres (root frame) over a seeded sample of
        its configurations within the limits (the others at neutral)."""
        rng = np.random.default_rng(self.seed)
        hand = self.hand
        out = []
        for fi, f in enumerate(hand.fingers):
            q = np.tile(hand.neutral(), (self.tuning.reach_samples, 1))
            cols = self.cols[fi]
            q[:, cols] = rng.uniform(hand.lower[cols], hand.upper[cols], (len(q), len(cols)))
            out.append(cKDTree(fingertip_centres(hand, f.name, q)))
        return out

    def _finger_probes(self, fi: int) -> tuple[IntArray, FloatArray, FloatArray]:
        """Points covering finger ``fi``'s links but its fingertip sphere: their links (p,),
        positions in the link frames (p, 3) and radii (p,) (capsule and cylinder axes at five
        points, sphere centres, box centres with their inner radius)."""
        hand = self.hand
        cols = set(self.cols[fi].tolist())
        tip = hand.fingers[fi].tip
        links, local, radii = [], [], []
        for li, link in enumerate(hand.links):
            if link.joint not in cols:
                continue
            for shape in link.shapes:
                centre = shape.pose[:3, 3]
                if shape.kind == "sphere":
                    if link.name == tip.link and np.allclose(centre, tip.offset):
                        continue  # the fingertip: it touches
                    pts, r = centre[None], np.full(1, shape.size[0])
                elif shape.kind in ("capsule", "cylinder"):
                    z = np.linspace(-0.5, 0.5, 5) * shape.size[1]
                    axis = np.stack([np.zeros(5), np.zeros(5), z], -1)
                    pts, r = axis @ shape.pose[:3, :3].T + centre, np.full(5, shape.size[0])
                elif shape.kind == "box":
                    pts, r = centre[None], np.full(1, float(np.min(shape.size)))
                else:
                    continue
                links += [li] * len(pts)
                local.append(pts)
                radii.append(r)
        if not links:
            return np.zeros(0, dtype=np.intp), np.zeros((0, 3)), np.zeros(0)
        return np.array(links, dtype=np.intp), np.vstack(local), np.concatenate(radii)

    def _finger_clear(self, fi: int, q: FloatArray, wrist: FloatArray) -> BoolArray:
        """(k,) bool: finger ``fi``'s links (but its fingertip) in configurations ``q`` (k, dof)
        at ``wrist`` (4, 4) are not clearly in the object: no probe point's rough distance
        (:func:`planner.synthesis.approach.rough_signed_distance`, never less than the true
        one) is below its radius. A quick filter; the whole hand is checked exactly later."""
        links, local, radii = self.probes[fi]
        if not len(links) or not len(q):
            return np.ones(len(q), dtype=bool)
        frames = wrist @ forward_kinematics(self.hand, q)[:, links]  # (k, p, 4, 4)
        world = np.einsum("kpij,pj->kpi", frames[:, :, :3, :3], local) + frames[:, :, :3, 3]
        sd, _ = rough_signed_distance(self.tree, self.s.pts, self.s.nrm, world.reshape(-1, 3))
        return np.asarray((sd.reshape(len(q), -1) >= radii).all(axis=1), dtype=bool)

    def check(self, q: FloatArray, wrists: FloatArray, touching: tuple[str, ...] | None = None):
        """The whole hand in configurations ``q`` (k, dof) at ``wrists`` (k, 4, 4): free (k,)
        and clearance (k,) metres (:func:`planner.hands.check_hand`, the touching fingertips
        allowed at their contacts: every finger's by default)."""
        self.s.tick()
        poses = wrists[:, None] @ forward_kinematics(self.hand, q)
        touch = self.touch if touching is None else touching_spheres(self.hand, touching)
        report = check_hand(
            self.shapes,
            poses,
            self.info,
            self.obstacles,
            touching=touch,
            skip_pairs=self.skip,
            options=HandCollisionOptions(
                touch_tolerance=self.tuning.touch_tolerance, colliding_clearance=False
            ),
        )
        self.checks += len(q)
        return np.asarray(report.free), np.asarray(report.clearance)

    def _root_targets(self, fi: int, rows: IntArray, wrist: FloatArray) -> FloatArray:
        """(len(rows), 3) finger ``fi``'s tip centres on candidates ``rows`` in the root frame
        of ``wrist`` (4, 4)."""
        return np.asarray((self.targets[fi, rows] - wrist[:3, 3]) @ wrist[:3, :3])

    def reach(self, g: HandHeld, fi: int) -> tuple[BoolArray, FloatArray]:
        """Where finger ``fi`` of ``g`` reaches from its wrist: (C,) bool and its joint values
        (C, j) (inverse kinematics on the candidates near its workspace sample), cached per
        wrist."""
        if fi in g.reach:
            return g.reach[fi]
        self.s.tick()
        s = self.s
        c = len(s.pts)
        rows = np.flatnonzero(~self.below[fi])
        local = self._root_targets(fi, rows, g.wrist)
        d, _ = self.clouds[fi].query(local, distance_upper_bound=self.tuning.reach_radius)
        near = np.isfinite(d)
        rows, local = rows[near], local[near]
        mask = np.zeros(c, dtype=bool)
        values = np.zeros((c, len(self.cols[fi])))
        if len(rows):
            ik = solve_ik(
                self.hand,
                self.names[fi],
                local,
                base=g.q,
                seeds=self.tuning.ik_seeds,
                rng_seed=self.seed,
                workspace=self.workspaces[fi],
            )
            ok = np.array(ik.converged)
            solved = np.asarray(ik.q)
            good = np.flatnonzero(ok)
            ok[good] = self._finger_clear(fi, solved[good], g.wrist)
            mask[rows[ok]] = True
            values[rows] = solved[:, self.cols[fi]]
        g.reach[fi] = (mask, values)
        return mask, values

    # -- starts -----------------------------------------------------------------------------

    def starts(self, full_only: bool) -> list[_Start]:
        """One batch of ``tuning.wrist_batch`` wrist samples closed onto the object: those with
        every finger touching (or all but one unless ``full_only``), the tips placed exactly,
        and the whole hand free."""
        s, hand, t = self.s, self.hand, self.tuning
        s.tick()
        k = t.wrist_batch
        self.samples += k
        pool = np.flatnonzero(~self.below.all(axis=0))
        if len(pool) == 0:
            return []
        wrists, _ = wrist_samples(self.closing, s.pts, s.nrm, pool, s.rng, k, t.max_depth)
        opened, shut = preshapes(hand, self.closing, s.rng, k)
        keep = clear_wrists(self.closing, wrists, self.tree, s.pts, s.nrm, self.obstacles)
        wrists, opened, shut = wrists[keep], opened[keep], shut[keep]
        if not len(wrists):
            return []
        q, rows = close_fingers(
            hand, wrists, opened, shut, self.tree, s.pts, s.nrm, self.tip_trees, t.closing_steps
        )
        need = self.n if full_only else self.n - 1
        for fi in range(self.n):
            hit = np.flatnonzero((rows[:, fi] >= 0) & ((rows >= 0).sum(axis=1) >= need))
            if not len(hit):
                continue
            hit = hit[~self.below[fi, rows[hit, fi]]]
            rows[np.flatnonzero(self.below[fi, np.maximum(rows[:, fi], 0)]), fi] = -1
            if not len(hit):
                continue
            local = np.einsum(
                "kji,kj->ki",
                wrists[hit, :3, :3],
                self.targets[fi, rows[hit, fi]] - wrists[hit, :3, 3],
            )
            ik = solve_ik(
                hand,
                self.names[fi],
                local,
                base=hand.neutral(),
                seeds=t.ik_seeds,
                rng_seed=self.seed,
                workspace=self.workspaces[fi],
            )
            ok = np.asarray(ik.converged)
            cols = self.cols[fi]
            q[np.ix_(hit[ok], cols)] = np.asarray(ik.q)[ok][:, cols]
            rows[hit[~ok], fi] = -1
        touching = (rows >= 0).sum(axis=1)
        out: list[_Start] = []
        # one check of every usable sample, every fingertip allowed at the surface (one that
        # closed without touching is checked like any link: it is not near the surface)
        sel = self._screened(np.flatnonzero(touching >= need), wrists, q, rows)
        if len(sel):
            free, clear = self.check(q[sel], wrists[sel])
            for j in np.flatnonzero(free):
                row = sel[j]
                out.append(_Start(wrists[row], q[row].copy(), rows[row].copy(), float(clear[j])))
        return out

    def _screened(
        self, sel: IntArray, wrists: FloatArray, q: FloatArray, rows: IntArray
    ) -> IntArray:
        """The samples ``sel`` of a batch (wrists (k, 4, 4), configurations (k, dof), candidate
        per finger (k, n)) that pass :attr:`screen` (all without one); those that do not are
        counted in :attr:`screened`."""
        if self.screen is None or not len(sel):
            return sel
        keep = np.array([self.screen(wrists[i], q[i], rows[i]) for i in sel], dtype=bool)
        self.screened += int((~keep).sum())
        return sel[keep]

    def ranked(self, starts: list[_Start]) -> list[_Start]:
        """The starts in decreasing order of the bound of their touching contacts (those with
        every finger first)."""
        if not starts:
            return starts
        full = [st for st in starts if (st.rows >= 0).all()]
        part = [st for st in starts if not (st.rows >= 0).all()]
        out: list[_Start] = []
        for group in (full, part):
            if not group:
                continue
            sets = np.array([np.where(st.rows >= 0, st.rows, st.rows.max()) for st in group])
            score = self.s.bounds.set_bounds(sets, base_only=True)
            out += [group[i] for i in np.argsort(-score, kind="stable")]
        return out

    # -- grasps -----------------------------------------------------------------------------

    def held_of(self, st: _Start, require_closure: bool) -> HandHeld | None:
        """A held grasp from a start: as it closed when its contacts are force closure, else
        (unless ``require_closure``) the finger missing, or each in turn, placed by a move."""
        s = self.s
        g = HandHeld(idx=st.rows.copy(), eps=0.0, wrist=st.wrist, q=st.q, clearance=st.clearance)
        missing = np.flatnonzero(st.rows < 0)
        if not len(missing):
            values, facets = s.epsilons(st.rows[None])
            eps = float(values[0])
            if math.isfinite(eps) and eps > s.tol.strict:
                g.eps = eps
                g.facets = facets[0][(facets[0] >= 0).all(axis=1)]
                return g
            if require_closure:
                return None
            order = list(range(self.n))
        else:
            if require_closure:
                return None
            order = [int(missing[0])]
        for fi in order:
            if self.move(g, fi, 0.0):
                return g
        return None

    def move(self, g: HandHeld, fi: int, incumbent: float) -> bool:
        """Finger ``fi`` of ``g`` to the best location above ``incumbent`` the other fingers
        allow among those it reaches, the whole hand free there (up to ``tuning.move_tries``
        locations); ``g`` changed in place. False when none."""
        s = self.s
        mask, values = self.reach(g, fi)
        mask = mask.copy()
        others = np.delete(g.idx, fi)
        if (others < 0).any():
            return False
        seed = None
        if g.idx[fi] >= 0 and len(g.facets):
            f = g.facets
            seed = np.where(f // s.g == g.idx[fi], -1 - f % s.g, f)
        for _ in range(self.tuning.move_tries):
            found = best_completion(s, others, incumbent, seed, allowed=mask)
            if found is None:
                return False
            c, eps, facets = found
            q = g.q.copy()
            q[self.cols[fi]] = values[c]
            free, clear = self.check(q[None], g.wrist[None])
            if not free[0]:
                mask[c] = False
                continue
            g.idx = g.idx.copy()
            g.idx[fi] = c
            g.eps, g.facets, g.q, g.clearance = eps, facets, q, float(clear[0])
            g.last = fi
            # the other fingers' reach does not change (their chains do not carry this one)
            return True
        return False

    def refine_wrist(self, g: HandHeld) -> bool:
        """Seeded perturbations of ``g``'s wrist about its contacts' centroid: the one where
        every finger still reaches its contact and the whole hand is free with the most
        clearance, when more than now; ``g`` moved there (its reach forgotten)."""
        s, t = self.s, self.tuning
        m = t.wrist_perturbations
        s.tick()
        axes = s.rng.standard_normal((m, 3))
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        turn = rotations_about(axes, s.rng.normal(0.0, t.wrist_turn, m))
        shift = s.rng.normal(0.0, t.wrist_shift, (m, 3))
        pivot = s.pts[g.idx].mean(axis=0)
        wrists = np.repeat(g.wrist[None], m, axis=0)
        wrists[:, :3, :3] = turn @ g.wrist[:3, :3]
        wrists[:, :3, 3] = (turn @ (g.wrist[:3, 3] - pivot)) + pivot + shift
        q = np.repeat(g.q[None], m, axis=0)
        ok = np.ones(m, dtype=bool)
        for fi in range(self.n):
            local = np.einsum(
                "kji,kj->ki", wrists[:, :3, :3], self.targets[fi, g.idx[fi]] - wrists[:, :3, 3]
            )
            ik = solve_ik(
                self.hand,
                self.names[fi],
                local,
                base=g.q,
                seeds=t.ik_seeds,
                rng_seed=self.seed,
                workspace=self.workspaces[fi],
            )
            ok &= np.asarray(ik.converged)
            q[:, self.cols[fi]] = np.asarray(ik.q)[:, self.cols[fi]]
        rows = np.flatnonzero(ok)
        if not len(rows):
            return False
        free, clear = self.check(q[rows], wrists[rows])
        if not free.any():
            return False
        best = int(np.argmax(np.where(free, clear, -np.inf)))
        if not clear[best] > g.clearance + 1e-4:
            return False
        r = rows[best]
        g.wrist, g.q, g.clearance = wrists[r], q[r], float(clear[best])
        g.reach = {}
        return True

    def spread(self, g: HandHeld, floor: float, count: int) -> list[HandHeld]:
        """The grasps one finger away from ``g`` (done climbing), at its wrist: for each
        finger, the best location above ``floor`` it reaches that puts the grasp more than the
        separation from every held grasp (:meth:`Search.apart_from`), the whole hand free
        there (up to ``tuning.move_tries`` locations) and passing :attr:`gate`. Each one found
        is held, done climbing (its other fingers are where ``g``'s were best). A family
        (``g``'s start's grasps) grows to at most ``tuning.spread_family`` grasps, and never
        beyond the ``count`` asked for."""
        s = self.s
        out: list[HandHeld] = []
        kin = sum(isinstance(x, HandHeld) and x.family == g.family for x in s.held)
        room = min(self.tuning.spread_family, count) - kin
        for fi in range(self.n):
            if len(out) >= room:
                break
            mask, values = self.reach(g, fi)
            others = np.delete(g.idx, fi)
            allowed = mask & s.apart_from(others, s.held)
            f = g.facets
            seed = np.where(f // s.g == g.idx[fi], -1 - f % s.g, f) if len(f) else None
            for _ in range(self.tuning.move_tries):
                found = best_completion(s, others, floor, seed, allowed=allowed)
                if found is None:
                    break
                c, eps, facets = found
                q = g.q.copy()
                q[self.cols[fi]] = values[c]
                free, clear = self.check(q[None], g.wrist[None])
                if not free[0]:
                    allowed[c] = False
                    continue
                idx = g.idx.copy()
                idx[fi] = c
                child = HandHeld(
                    idx=idx, eps=eps, stable=set(range(self.n)), last=fi, facets=facets,
                    keep_apart=True, wrist=g.wrist, q=q, clearance=float(clear[0]),
                    refined=self.tuning.wrist_rounds, reach=g.reach, family=g.family,
                )  # fmt: skip
                if self.passes(child) and s.hold(child):
                    out.append(child)
                break
        return out


def run_hand_guided(h: HandSearch, count: int, attempts: int, keep_going: bool) -> list[str]:
    """The guided search (module docstring): ranked starts, moves, wrist refinement, ``count``
    grasps climbing at a time; beyond the ``attempts`` starts (``keep_going``) more while fewer
    than ``count`` are held."""
    s = h.s
    active: deque[HandHeld] = deque()
    buffer: list[_Start] = []
    while True:
        planned = s.made < attempts
        beyond = keep_going and not planned and len(s.held) < count
        depth_first = s.tuning.hold_gate
        if (not active if depth_first else len(active) < count) and (planned or beyond):
            if not buffer:
                screened = h.screened
                buffer = h.ranked(h.starts(full_only=False))
                s.made += h.screened - screened  # the screen's rejects are attempts too
                if not buffer and h.screened == screened:
                    h.empty_batches += 1
                    if h.empty_batches >= s.tuning.max_empty_batches:
                        s.ended = "crowded"
                        return [_crowded(h)]
                    continue
                h.empty_batches = 0
                if not buffer:
                    continue
            st = buffer.pop(0)
            s.made += 1
            g = h.held_of(st, require_closure=False)
            if g is None:
                continue
            g.family, g.pending = s.made, not h.passes(g)
            if g.pending or s.hold(g):
                active.append(g)
                s.note_count(count)
            continue
        if not active:
            return []
        g = active.popleft()
        if not g.alive:
            continue
        if s.tuning.focus and len(s.held) > count:
            kth = sorted((x.eps for x in s.held), reverse=True)[count - 1]
            if g.eps < kth:
                continue
        if len(g.stable) >= h.n and g.refined >= s.tuning.wrist_rounds:
            if (
                s.tuning.hold_gate and s.tuning.spread and not g.spread and not g.pending
            ):  # done climbing: its neighbours
                g.spread = True
                active.extend(h.spread(g, _floor(s, count), count))
                s.note_count(count)
            continue
        if (
            s.tuning.hold_gate and s.tuning.spread and s.tuning.early_spread
            and not g.early and not g.pending and len(s.held) < count
        ):  # fmt: skip
            g.early = True
            active.extend(h.spread(g, _floor(s, count), count))
            s.note_count(count)
        if g.pending:
            if g.pending_steps >= s.tuning.pending_steps:
                continue  # dropped: its motors do not hold, and its steps did not change that
            g.pending_steps += 1
        _climb(h, g)
        s.note_count(count)
        done = len(g.stable) >= h.n and g.refined >= s.tuning.wrist_rounds
        if g.alive and (depth_first or not done):  # a done grasp stays only to spread
            active.append(g)


def _climb(h: HandSearch, g: HandHeld) -> None:
    """One step of ``g``: the next finger's move, or once none improves, a wrist refinement.
    A held grasp's step whose grasp does not pass the gate (:meth:`HandSearch.passes`) is
    undone; a pending grasp's is kept, and the grasp is held once it passes."""
    s = h.s
    before = (g.idx, g.eps, g.facets, g.q, g.clearance, g.last, g.wrist, g.reach)
    if len(g.stable) >= h.n:
        g.refined += 1
        if not h.refine_wrist(g):
            return
        if not _kept(h, g):
            _undo(g, before)
            return
        g.stable = set()
        if not g.pending:
            s.hold(g)
        return
    while g.turn in g.stable:
        g.turn = (g.turn + 1) % h.n
    fi = g.turn
    g.turn = (fi + 1) % h.n
    if s.tuning.moves and h.move(g, fi, g.eps):
        if _kept(h, g):
            g.stable = {fi}
            if not g.pending:
                s.hold(g)
            return
        _undo(g, before)
    g.stable.add(fi)


def _kept(h: HandSearch, g: HandHeld) -> bool:
    """Whether the step just made on ``g`` stays: it passes the gate (a pending grasp then
    is held from now on), or ``g`` is pending."""
    if h.passes(g):
        g.pending = False
        return True
    return g.pending


def _undo(g: HandHeld, before: tuple) -> None:
    """``g`` back to the state ``before`` (idx, eps, facets, q, clearance, last, wrist,
    reach) a step changed."""
    g.idx, g.eps, g.facets, g.q, g.clearance, g.last, g.wrist, g.reach = before


def _floor(s: Search, count: int) -> float:
    """The epsilon a new grasp must beat to matter: the ``count``-th best held one's, 0 while
    fewer are held."""
    if len(s.held) < count:
        return 0.0
    return sorted((x.eps for x in s.held), reverse=True)[count - 1]


def run_hand_random(h: HandSearch, count: int, attempts: int, keep_going: bool) -> list[str]:
    """The paper-style protocol: wrist samples closed as they are, kept when every finger
    touches, the hand is free and the contacts are force closure (an attempt per sample)."""
    s = h.s
    buffer: list[_Start] = []
    while True:
        planned = s.made < attempts
        if not planned and not (keep_going and len(s.held) < count):
            return []
        if not buffer:
            before = h.samples
            buffer = h.starts(full_only=True)
            s.made += h.samples - before - len(buffer)  # the samples that closed into nothing
            if not buffer:
                h.empty_batches += 1
                if h.empty_batches >= s.tuning.max_empty_batches:
                    s.ended = "crowded"
                    return [_crowded(h)]
                continue
            h.empty_batches = 0
        st = buffer.pop(0)
        s.made += 1
        g = h.held_of(st, require_closure=True)
        if g is not None:
            s.hold(g)
            s.note_count(count)


def _crowded(h: HandSearch) -> str:
    return (
        f"no wrist pose of the last {h.tuning.max_empty_batches * h.tuning.wrist_batch} samples "
        "closed the hand on the object with its fingertips touching and no link in collision"
    )
