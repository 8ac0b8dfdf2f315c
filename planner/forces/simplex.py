"""The payload's fast path: the compiled simplex of :mod:`planner.forces._simplex` over many
grasps and directions at once, its answers re-checked by compiled code that trusts no solver.

For each grasp and gravity direction ``e`` the kernel finds the smallest force scale ``s``
that holds a unit weight along ``e`` (``sum_i W_i x_i = -(e, 0)``, ``f_n,i <= u_i s``); the
largest mass held is ``1 / s`` in those units. Two checks that trust no solver follow:

* the forces: :func:`planner.forces.check.answer_failures`' tests (balance, cones, bounds)
  of the forces scaled to the payload, compiled
  (:func:`planner.forces.check.compiled_answer_failures`);
* the bound: the kernel's row duals ``c`` (the first six) bound every answer from above,
  ``t <= sum_i u_i max(0, h_i(c)) / (-c . e)`` with ``h_i(c)`` the largest ``c . W_i x`` over
  contact ``i``'s unit-normal forces (a pyramid: its generators; a quadratic cone: in closed
  form), compiled (:func:`planner.forces._checks.upper_bounds`); the answer stands when the
  bound is within the tolerance of it (an infeasible direction: a bound of 0, a Farkas
  certificate).

A grasp any of whose directions fails either check (or the kernel) is not answered here: the
caller solves it with clarabel.
"""

from __future__ import annotations

import itertools
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from planner._rows import distinct_slots
from planner._types import BoolArray, FloatArray, IntArray
from planner.closure.contact_model import ContactModel
from planner.forces import _checks, _simplex
from planner.forces.arguments import default_directions
from planner.forces.check import compiled_answer_failures
from planner.forces.cones import columns

#: simplex steps per direction allowed per interior-point iteration of ForceOptions.max_iter
STEPS_PER_ITERATION = 5
#: ``least_only``: a direction is bounded by combinations of those within this cosine of it
#: (its hemisphere)
NEAR_COSINE = 0.0
#: ``least_only``: a direction is skipped when its bound holds this much more (relative) than
#: the least so far (far above the simplex's rounding, so the full computation's least and
#: its direction are the same)
PRUNE_MARGIN = 1e-6


@dataclass(frozen=True)
class SimplexPayloads:
    """The payload programs of ``g`` grasps along ``k`` directions.

    Attributes
    ----------
    masses : (g, k) float, kg
        Each direction's largest mass held; where not ``solved``, a lower bound of it, above
        the least of the grasp's solved masses.
    forces : (g, k, n, 3) float, N: forces holding each mass (zero where not ``solved``)
    torsion : (g, k, n) float, N m
    ok : (g,) bool
        Every direction of the grasp solved (or skipped) and both checks passed (else its
        rows are meaningless).
    solved : (g, k) bool
        The directions solved (all of them, unless ``least_only``).
    """

    masses: FloatArray
    forces: FloatArray
    torsion: FloatArray
    ok: BoolArray
    solved: BoolArray


@dataclass(frozen=True)
class SimplexGrips:
    """The grip forces of ``g`` grasps for a load along ``k`` directions.

    Attributes
    ----------
    needed : (g, k) float, N
        The smallest normal-force limit (the same at every finger) holding the load along each
        direction; ``inf`` where no force does.
    forces : (g, k, n, 3) float, N; torsion : (g, k, n) float, N m
        Forces holding each direction's load within ``needed`` (zero where not held).
    ok : (g,) bool
        Every direction solved and re-checked (a direction not held: by its dual bound).
    """

    needed: FloatArray
    forces: FloatArray
    torsion: FloatArray
    ok: BoolArray


@dataclass(frozen=True)
class _Unit:
    """The kernel's answers, checked against their dual bounds: ``t`` (g, k) the heaviest
    weight held (in the bounds' unit), ``x`` (g, k, n, d) the variables holding a unit weight,
    ``held`` (g, k), ``ok`` (g,), the variables' forces ``force`` (g, n, d, 3) and torsions
    ``torsion`` (g, n, d) (None: hard fingers, no torsion), the torque scales ``rho`` (g,),
    the contacts' :func:`planner._rows.distinct_slots`; ``solved`` (g, k) (not solved: ``t``
    is a lower bound, ``x`` zero)."""

    t: FloatArray
    x: FloatArray
    held: BoolArray
    ok: BoolArray
    solved: BoolArray
    force: FloatArray
    torsion: FloatArray | None
    rho: FloatArray
    slots: tuple[IntArray, IntArray]


def _unit_weights(
    points: FloatArray,
    normals: FloatArray,
    model: ContactModel,
    center: FloatArray,
    bound: FloatArray,
    directions: FloatArray,
    tolerance: float,
    max_iter: int,
    executor: Executor | None,
    threads: int,
    least_only: bool = False,
) -> _Unit:
    """Solve the kernel for every grasp and direction (bounds ``bound`` (n,), the largest 1)
    and check each answer against the bound of its duals (module docstring); with
    ``least_only``, only the directions needed for the least weight held
    (:func:`planner.forces._simplex.solve`'s ``prune``)."""
    g, n = points.shape[:2]
    pick, index = distinct_slots(points, normals)  # (a plan's fixed contacts: once)
    cols = columns(points.reshape(-1, 3)[pick], normals.reshape(-1, 3)[pick], model, center)
    rho = np.maximum(np.linalg.norm(points - center, axis=2).max(axis=1), 1e-9)  # (g,)
    wh = cols.wrench[index]  # (g, n, d, 6)
    wh[..., 3:] /= rho[:, None, None, None]
    normal = cols.normal[index]
    bounds = np.broadcast_to(bound, (g, n))
    soc = cols.kind == "soc"
    order = _path(directions)
    prune = _combinations(directions, order) if least_only else None

    def solve(part: slice) -> tuple[FloatArray, FloatArray, FloatArray, IntArray, IntArray]:
        return _simplex.solve(
            wh[part],
            normal[part],
            bounds[part],
            directions,
            soc,
            model.friction,
            max_iter=STEPS_PER_ITERATION * max_iter,
            warm=not soc,
            order=order,
            prune=prune,
        )

    parts = min(threads, g) if executor is not None else 1
    if parts > 1 and executor is not None:  # (the kernel releases the GIL)
        cuts = [g * j // parts for j in range(parts + 1)]
        answers = list(executor.map(solve, [slice(a, b) for a, b in itertools.pairwise(cuts)]))
        s, x, y, status, _ = (np.concatenate(a) for a in zip(*answers, strict=True))
    else:
        s, x, y, status, _ = solve(slice(0, g))
    optimal = status == _simplex.OPTIMAL
    solved = status != _simplex.SKIPPED
    held = optimal & (s > 0)
    ok = (optimal | ~solved | (status == _simplex.INFEASIBLE)).all(axis=1)
    ok &= ~(optimal & ~held).any(axis=1)
    weighed = held | ~solved  # (skipped: 1 / s bounds the weight from below)
    t = np.where(weighed, 1.0 / np.where(weighed, s, 1.0), 0.0)
    x[~held] = 0.0
    # the bound of the duals (compiled; the tests hold it to its numpy formula)
    upper = _checks.upper_bounds(y, wh, bounds, directions, soc, model.friction)
    ok &= ((upper <= t + tolerance * np.maximum(t, 1.0)) | ~solved).all(axis=1)
    torsion = cols.torsion[index] if cols.torsion.any() else None
    return _Unit(t, x, held, ok, solved, cols.force[index], torsion, rho, (pick, index))


def _newtons(unit: _Unit, weights: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The forces (g, k, n, 3) N and torsions (g, k, n) N m of the unit-weight answers times
    ``weights`` (g, k) N."""
    x = (unit.x * weights[..., None, None]).transpose(0, 2, 1, 3)  # (g, n, k, d)
    forces = np.ascontiguousarray((x @ unit.force).transpose(0, 2, 1, 3))
    if unit.torsion is None:
        return forces, np.zeros(forces.shape[:3])
    torsion = np.ascontiguousarray((x @ unit.torsion[..., None])[..., 0].transpose(0, 2, 1))
    return forces, torsion


def simplex_payloads(
    points: FloatArray,
    normals: FloatArray,
    model: ContactModel,
    center: FloatArray,
    max_force: FloatArray,
    directions: FloatArray,
    gravity: float,
    tolerance: float,
    max_iter: int = 200,
    executor: Executor | None = None,
    threads: int = 1,
    least_only: bool = False,
) -> SimplexPayloads:
    """The payloads of ``g`` grasps of ``n`` contacts each.

    Parameters
    ----------
    points, normals : (g, n, 3) float
        The contacts (metres, object frame) and their outward unit normals.
    model : ContactModel
        The friction law, friction, cone edges, torsional friction (its frame is not used).
    center : (3,) float, metres
        Where the mass acts.
    max_force : (n,) float, N
        Each finger's largest normal force (> 0).
    directions : (k, 3) float
        Unit gravity directions.
    gravity : float, m/s^2
    tolerance, max_iter : float, int
        :class:`planner.ForceOptions`' re-check tolerance and iterations: each direction may
        take ``STEPS_PER_ITERATION max_iter`` simplex steps.
    executor, threads : optional
        Threads to share the grasps among (the compiled kernel runs without the GIL).
    least_only : bool
        Only each grasp's least mass and its direction are wanted: the directions that
        cannot be the least are not solved (``solved``; :func:`_combinations`). The least
        and the first direction reaching it are those of the full computation, bit for bit.
    """
    scale = float(max_force.max())
    unit = _unit_weights(
        points,
        normals,
        model,
        center,
        max_force / scale,
        directions,
        tolerance,
        max_iter,
        executor,
        threads,
        least_only,
    )
    weights = unit.t * scale  # N: each direction's heaviest weight
    masses = weights / gravity
    forces, torsion = _newtons(unit, weights)
    wrench = np.zeros((*masses.shape, 6))
    wrench[..., :3] = np.where(unit.solved, weights, 0.0)[..., None] * directions
    fails = compiled_answer_failures(
        points,
        normals,
        model,
        center,
        unit.rho,
        max_force,
        tolerance,
        wrench,
        forces,
        torsion,
        scale,
        unit.slots,
    )
    ok = unit.ok.copy()
    for mask, _ in fails:
        ok &= ~mask.any(axis=1)
    return SimplexPayloads(masses, forces, torsion, ok, unit.solved)


def simplex_grip_forces(
    points: FloatArray,
    normals: FloatArray,
    model: ContactModel,
    center: FloatArray,
    loads: FloatArray,
    tolerance: float,
    max_iter: int = 200,
    executor: Executor | None = None,
    threads: int = 1,
) -> SimplexGrips:
    """The grip forces of ``g`` grasps (points and normals (g, n, 3)) for a load whose force
    on the object is ``loads`` (k, 3) N along each direction (its weight and inertia, acting at
    ``center``): per direction the kernel's smallest force scale for a unit weight, times the
    load's size. The other arguments as :func:`simplex_payloads`."""
    _g, n = points.shape[:2]
    size = np.linalg.norm(loads, axis=1)
    some = size > 0
    dirs = np.where(some[:, None], loads / np.where(some, size, 1.0)[:, None], [0.0, 0.0, 1.0])
    unit = _unit_weights(
        points, normals, model, center, np.ones(n), dirs, tolerance, max_iter, executor, threads
    )
    weights = np.broadcast_to(size, unit.t.shape)
    with np.errstate(divide="ignore"):
        needed = np.where(unit.held, weights / np.where(unit.held, unit.t, 1.0), np.inf)
    needed = np.where(some, needed, 0.0)
    held = unit.held | ~some
    forces, torsion = _newtons(unit, np.where(unit.held & some, weights, 0.0))
    wrench = np.zeros((*needed.shape, 6))
    wrench[..., :3] = np.where(held[..., None], loads, 0.0)  # (not held: its dual bound)
    limit = np.where(held, needed, 0.0)[..., None]
    fails = compiled_answer_failures(
        points,
        normals,
        model,
        center,
        unit.rho,
        limit,
        tolerance,
        wrench,
        forces,
        torsion,
        slots=unit.slots,
    )
    ok = unit.ok.copy()
    for mask, _ in fails:
        ok &= ~mask.any(axis=1)
    return SimplexGrips(needed, forces, torsion, ok)


def _path(directions: FloatArray) -> IntArray:
    """An order of the directions in which each is near the last (greedy nearest neighbour
    from the first): the kernel starts each from the last one's basis."""
    key = directions.tobytes()
    if key not in _PATHS:
        if len(_PATHS) > 64:
            _PATHS.clear()
        _PATHS[key] = _nearest_path(directions)
    return _PATHS[key]


_PATHS: dict[bytes, IntArray] = {}


def _nearest_path(directions: FloatArray) -> IntArray:
    k = len(directions)
    order = [0]
    left = np.ones(k, dtype=bool)
    left[0] = False
    near = directions @ directions.T
    for _ in range(k - 1):
        cand = np.where(left, near[order[-1]], -np.inf)
        j = int(np.argmax(cand))
        order.append(j)
        left[j] = False
    out = np.array(order, dtype=np.intp)
    out.setflags(write=False)
    return out


def _combinations(directions: FloatArray, order: IntArray) -> _simplex.Combinations:
    """Each direction as non-negative combinations of two or three directions within
    :data:`NEAR_COSINE` of it solved before it on the path ``order`` (cached per direction
    set and path)."""
    key = directions.tobytes() + order.tobytes()
    if key not in _COMBINATIONS:
        if len(_COMBINATIONS) > 64:
            _COMBINATIONS.clear()
        _COMBINATIONS[key] = _path_combinations(directions, order)
    return _COMBINATIONS[key]


_COMBINATIONS: dict[bytes, _simplex.Combinations] = {}


def warm_up() -> None:
    """Build the combinations of the default 26 directions now (about 10 ms), so that the
    first plan ranked with ``max_force`` does not (:func:`planner.warm_up` calls this)."""
    directions = default_directions()
    _combinations(directions, _path(directions))


def _path_combinations(directions: FloatArray, order: IntArray) -> _simplex.Combinations:
    k = len(directions)
    position = np.empty(k, dtype=np.intp)
    position[order] = np.arange(k)
    rows: list[tuple[IntArray, IntArray, FloatArray]] = []  # (targets, members, coefficients)
    for target in range(k):
        e = directions[target]
        near = np.flatnonzero(
            (position < position[target]) & (directions @ e >= NEAR_COSINE - 1e-9)
        ).tolist()
        for size in (2, 3):
            members = np.array(list(itertools.combinations(near, size)), dtype=np.int64)
            if len(members):
                keep, coef = _nonnegative_combinations(directions[members], e)
                pad = np.repeat(members[keep, :1], 3 - size, axis=1)  # (a coefficient 0)
                full = np.concatenate([members[keep], pad], axis=1)
                c = np.concatenate([coef[keep], np.zeros((len(full), 3 - size))], axis=1)
                rows.append((np.full(len(full), target, dtype=np.int64), full, c))
    targets = np.concatenate([r[0] for r in rows]) if rows else np.zeros(0, dtype=np.int64)
    members_out = np.concatenate([r[1] for r in rows]) if rows else np.zeros((0, 3), np.int64)
    coef_out = np.concatenate([r[2] for r in rows]) if rows else np.zeros((0, 3))
    last = position[members_out].max(axis=1) if len(targets) else np.zeros(0, dtype=np.intp)
    by = np.argsort(last, kind="stable")
    targets, members_out, coef_out = targets[by], members_out[by], coef_out[by]
    at = np.searchsorted(last[by], np.arange(k + 1), side="left").astype(np.int64)
    arrays = (at, np.ascontiguousarray(targets), np.ascontiguousarray(members_out))
    for a in (*arrays, coef_out):
        a.setflags(write=False)
    return _simplex.Combinations(*arrays, np.ascontiguousarray(coef_out), PRUNE_MARGIN)


def _nonnegative_combinations(members: FloatArray, e: FloatArray) -> tuple[BoolArray, FloatArray]:
    """For ``members`` (c, m, 3) (m = 2 or 3 directions each) the ``c`` (c, m) with
    ``c_i @ members_i == e`` (to 1e-12) and which of them are all positive."""
    a = members.transpose(0, 2, 1)  # (c, 3, m)
    if members.shape[1] == 3:
        usable = np.abs(np.linalg.det(a)) >= 1e-9
        coef = np.zeros(members.shape[:2])
        rhs = np.broadcast_to(e, (int(usable.sum()), 3))[..., None]
        coef[usable] = np.linalg.solve(a[usable], rhs)[..., 0]
    else:  # (the least squares of the pair, by its normal equations)
        gram = members @ a  # (c, 2, 2)
        usable = np.abs(np.linalg.det(gram)) >= 1e-9
        coef = np.zeros(members.shape[:2])
        coef[usable] = np.linalg.solve(gram[usable], (members[usable] @ e)[..., None])[..., 0]
    exact = np.abs(np.einsum("cij,cj->ci", a, coef) - e).max(axis=1) <= 1e-12
    return usable & exact & (coef > 1e-12).all(axis=1), coef
