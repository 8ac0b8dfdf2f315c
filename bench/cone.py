"""The fixed cone: the compiled hull (planner.closure._cone_hull) against scipy's qhull paths.

Two parts, on the same seeded fixed sets in one run:

* ``check``: completeness on ``--sets`` fixed wrench sets of every kind (:func:`fixed_sets`:
  vertex contacts of the Table I objects, k = 3..4, m = 3..8, soft fingers; contacts on box
  faces and cylinder sides, which give half-spaces; opposed contacts, which give a lineality
  space; sets that are already force closure, C = R^6; synthetic cones with a lineality space of
  dimension 1..4). For each: the facets of
  :func:`planner.closure.cone.fixed_cone` against those of the 6D qhull path
  (``_origin_hull_cone``) as sets (each facet of one matched by a facet of the other,
  ``1 - cos < 1e-9``), the same ``full_space``, and ``--directions`` directions per set classified
  by the facets against an LP membership test (scipy's HiGHS). For half-spaces also how often
  the compiled hull gave their cells (else the joggled qhull did) and ``--directions`` random
  directions in the boundary hyperplane, each of which must lie in some cell's cone (NNLS).
  Prints the counts per kind, and how often each path answered.
* ``time``: ``fixed_cone`` (compiled first) against the qhull paths alone (the section hull,
  the half-space, else the 6D hull: ``fixed_cone`` before the compiled hull) on
  ``--timing-sets`` fixed sets per Table I object (bench/table1.py's pick_contacts: 3 vertex
  contacts, mu 0.5, m 6), on the same sets in turn; medians over all sets and per kind
  (pointed, half-space), for half-spaces also the compiled facets with the joggled qhull's
  cells (how ``fixed_cone`` answered them before its compiled hull gave their cells), and the
  load averages before and after.

Run: ``python bench/cone.py [--sets 3000] [--directions 8] [--seed 0] [--part check,time]
[--timing-sets 30]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections import Counter
from collections.abc import Iterator

os.environ["OPENBLAS_NUM_THREADS"] = os.environ.get("BENCH_BLAS_THREADS", "1")

import numpy as np
from scipy.optimize import linprog, nnls

from planner.closure import cone as cone_module
from planner.closure.cone import FixedCone, fixed_cone
from planner.closure.exact import warm_up
from planner.closure.wrenches import primitive_wrenches
from planner.config import DEFAULT_TOLERANCES
from planner.errors import SolverError
from planner.geometry.objects import benchmark_objects

KINDS = ("vertex", "soft", "face", "opposed", "closure", "lineality")


def _arrays(mesh):  # type: ignore[no-untyped-def]
    v = np.asarray(mesh.vertices)
    n = np.asarray(mesh.vertex_normals)
    c = np.asarray(mesh.center_mass)
    return v, n, c, float(np.max(np.linalg.norm(v - c, axis=1)))


def _pool(kind: str, name: str, v: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Vertex rows a kind draws its contacts from."""
    if kind == "face" and name.startswith("box"):
        return np.flatnonzero(np.abs(n).max(axis=1) > 1 - 1e-9)  # on a face, not an edge
    if kind == "face" and name.startswith("cylinder"):
        return np.flatnonzero(np.abs(n[:, 2]) < 1e-9)  # on the side
    return np.arange(len(v))


def _contacts(kind: str, name: str, v, n, rng):  # type: ignore[no-untyped-def]
    """Contact rows of one set of ``kind`` (see :func:`fixed_sets`)."""
    pool = _pool(kind, name, v, n)
    if kind == "opposed":  # an opposed pair (a pinch: a lineality space), and a contact near one
        i = int(rng.integers(len(v)))
        mirror = v[i] - ((v[i] - v) @ n[i]).max() * n[i]  # across the object along n_i
        j = int(np.argmin(np.linalg.norm(v - mirror, axis=1) + (n @ n[i] > -0.999)))
        near = np.flatnonzero((n @ n[i] > 0.7) & (n @ n[i] < 0.999))
        return np.array([i, j, int(rng.choice(near))])
    k = int(rng.integers(4, 7)) if kind == "closure" else int(rng.integers(3, 5))
    return rng.choice(pool, k, replace=False)


def fixed_sets(seed: int, count: int) -> Iterator[tuple[str, str, np.ndarray]]:
    """``count`` seeded fixed wrench sets ``(kind, object, (N, 6) wrenches)``, kinds in turn:
    vertex contacts (k = 3..4, m = 3..8, mu 0.2..1), the same with soft fingers (torsional
    friction gamma 2-10 mm, 2 m wrenches per contact), contacts on box faces or cylinder sides
    (half-spaces), opposed contacts (a lineality space), 4-6 contacts (mostly C = R^6). Sets of
    rank < 6 are skipped (the caller of ``fixed_cone`` checks the rank)."""
    rng = np.random.default_rng(seed)
    objects = {name: _arrays(mesh) for name, mesh in benchmark_objects().items()}
    names = sorted(objects)
    made = 0
    while made < count:
        kind = KINDS[made % len(KINDS)]
        if kind == "lineality":
            made += 1
            yield kind, "synthetic", _lineality_set(rng)
            continue
        name = names[int(rng.integers(len(names)))]
        if kind in ("face", "opposed"):  # (objects with flat sides, exactly opposed normals)
            name = (("box602", "cylinder546"), ("icosphere642", "box602"))[kind == "opposed"][
                made // len(KINDS) % 2
            ]
        v, n, c, rho = objects[name]
        idx = _contacts(kind, name, v, n, rng)
        m = int(rng.integers(3, 9))
        mu = float(rng.choice([0.2, 0.5, 1.0] if kind != "opposed" else [0.1, 0.2, 0.3]))
        gamma = float(rng.uniform(0.002, 0.01)) if kind == "soft" else 0.0
        w = primitive_wrenches(v[idx], n[idx], mu, m, c, rho, gamma).reshape(-1, 6)
        sv = np.linalg.svd(w, compute_uv=False)
        if sv[-1] <= 1e-9 * sv[0]:
            continue
        made += 1
        yield kind, name, w


def _lineality_set(rng: np.random.Generator) -> np.ndarray:
    """(N, 6) generators of ``L + P``, rotated at random: ``L`` a random subspace of dimension
    1..4 (spanned by +-pairs of generators), ``P`` a pointed cone in its complement (a cone with
    a lineality space that is not a half-space, which no three contacts here gave)."""
    dim = int(rng.integers(1, 5))
    rot, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    lin = rng.normal(size=(dim, dim))
    pointed = np.abs(rng.normal(size=(int(rng.integers(7, 13)), 6 - dim))) + 0.1
    rows = [np.hstack([lin, np.zeros((dim, 6 - dim))])]
    rows.append(-rows[0])
    rows.append(np.hstack([np.zeros((len(pointed), dim)), pointed]))
    rows.append(np.hstack([rng.normal(size=(3, dim)), np.abs(rng.normal(size=(3, 6 - dim)))]))
    return np.vstack(rows) @ rot.T


def same_facets(a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> bool:
    """Each unit row of ``a`` matched by one of ``b`` (``1 - cos < tol``) and the reverse."""
    if len(a) == 0 or len(b) == 0:
        return len(a) == len(b)
    close = np.abs(a @ b.T - 1.0) < tol
    return bool(close.any(axis=1).all() and close.any(axis=0).all())


def lp_disagreements(cone: FixedCone, w: np.ndarray, rng, count: int) -> tuple[int, int]:  # type: ignore[no-untyped-def]
    """(directions tested, disagreements): ``count`` directions (positive combinations of the
    generators plus noise, so both sides of the boundary) classified by the facets and by an
    LP (``x = W^T a, a >= 0``), those within 1e-7 of the boundary (relative) left out."""
    scale = float(np.linalg.norm(w, axis=1).max())
    x = (rng.random((count, len(w))) ** 3) @ w + 0.3 * scale * rng.normal(size=(count, 6))
    depth = np.ones(count) if cone.full_space else cone.depth(x)
    tested = bad = 0
    for xi, d in zip(x, depth, strict=True):
        if abs(d) < 1e-7 * np.linalg.norm(xi):
            continue
        lp = linprog(np.zeros(len(w)), A_eq=w.T, b_eq=xi, bounds=(0, None), method="highs")
        tested += 1
        bad += int((lp.status == 0) != (d > 0))
    return tested, bad


def h_gaps(cone: FixedCone, w: np.ndarray, rng, count: int) -> tuple[int, int]:  # type: ignore[no-untyped-def]
    """(directions tested, gaps) for a half-space cone: ``count`` random directions in its
    boundary hyperplane ``H``, a gap where none lies in a cell's cone (relative NNLS residual
    above 1e-9): the cells must cover ``H``."""
    if cone.full_space or len(cone.facets) != 1 or count == 0:
        return 0, 0
    q, _ = np.linalg.qr(np.column_stack([cone.facets[0], np.eye(6)]))
    gaps = 0
    for x in rng.normal(size=(count, 5)) @ q[:, 1:6].T:
        residual = min(nnls(w[c].T, x)[1] for c in cone.cells) if len(cone.cells) else 1.0
        gaps += int(residual > 1e-9 * float(np.linalg.norm(x)))
    return count, gaps


def check(seed: int, count: int, directions: int) -> None:
    """The ``check`` part (module docstring)."""
    tol = DEFAULT_TOLERANCES
    rng = np.random.default_rng(seed + 1)
    rows: dict[str, Counter[str]] = {k: Counter() for k in KINDS}
    for kind, _name, w in fixed_sets(seed, count):
        row = rows[kind]
        row["sets"] += 1
        got = fixed_cone(w, tol)
        row["compiled"] += int(cone_module._compiled_cone(w, tol) is not None)
        row["full_space"] += int(got.full_space)
        row["half_space"] += int(len(got.facets) == 1)
        if len(got.facets) == 1:
            kernel = cone_module.cone_facets(w, tol.strict, tol.facet_dedupe)
            row["compiled cells"] += int(kernel[0] == 0 and kernel[3])
            tested, gaps = h_gaps(got, w, rng, directions)
            row["H directions"] += tested
            row["H gaps"] += gaps
        try:
            ref = cone_module._origin_hull_cone(w, tol)
        except SolverError:
            row["qhull failed"] += 1
            continue
        ok = got.full_space == ref.full_space and same_facets(got.facets, ref.facets)
        row["facet sets differ"] += int(not ok)
        tested, bad = lp_disagreements(got, w, rng, directions)
        row["directions"] += tested
        row["LP disagreements"] += bad
    keys = ["sets", "compiled", "full_space", "half_space", "compiled cells", "H directions"]
    keys += ["H gaps", "qhull failed", "facet sets differ", "directions", "LP disagreements"]
    print("kind".ljust(9) + "".join(k.rjust(max(len(k) + 2, 7)) for k in keys))
    for kind in KINDS:
        print(kind.ljust(9) + "".join(str(rows[kind][k]).rjust(max(len(k) + 2, 7)) for k in keys))


def _qhull_cone(w: np.ndarray) -> FixedCone:
    """``fixed_cone`` without the compiled hull (as it was before it)."""
    tol = DEFAULT_TOLERANCES
    section = cone_module._section_cone(w, tol)
    return section if section is not None else cone_module._origin_hull_cone(w, tol)


def _joggled_cells_cone(w: np.ndarray) -> FixedCone:
    """A half-space's cone as ``fixed_cone`` gave it before the compiled hull's own cells: the
    compiled facets, the joggled qhull's cells (``_half_space_cells``)."""
    tol = DEFAULT_TOLERANCES
    _, facets, _, _, _ = cone_module.cone_facets(w, tol.strict, tol.facet_dedupe)
    cells = cone_module._half_space_cells(w, facets[0], tol)
    return FixedCone(facets=facets, full_space=False, cells=cells)


def _time_object(ws: list[np.ndarray]) -> dict[tuple[str, str], list[float]]:
    """Times (ms) per (kind, variant) of the sets ``ws``: kind ``pointed`` or ``half-space``;
    variants ``compiled`` (``fixed_cone``), ``qhull`` (``_qhull_cone``) and, for half-spaces,
    ``joggled cells`` (:func:`_joggled_cells_cone`); 3 rounds, the variants in turn per set."""
    variants = {"compiled": fixed_cone, "qhull": _qhull_cone, "joggled cells": _joggled_cells_cone}
    kinds = ["half-space" if len(fixed_cone(w).facets) == 1 else "pointed" for w in ws]
    times: dict[tuple[str, str], list[float]] = {}
    for _ in range(3):
        for w, kind in zip(ws, kinds, strict=True):
            for label, fn in variants.items():
                if label == "joggled cells" and kind != "half-space":
                    continue
                t = time.perf_counter()
                fn(w)
                times.setdefault((kind, label), []).append((time.perf_counter() - t) * 1e3)
    return times


def timing(seed: int, count: int) -> None:
    """The ``time`` part (module docstring), on ``count`` sets per object."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from table1 import MU, M, pick_contacts

    print(f"load average before: {os.getloadavg()}")
    head = f"{'object':14}{'kind':12}{'sets':>6}{'compiled ms':>13}{'qhull ms':>10}{'ratio':>7}"
    print(head + f"{'joggled cells ms':>18}{'compiled used':>15}")
    for name, mesh in benchmark_objects().items():
        v, n, c, rho = _arrays(mesh)
        rng = np.random.default_rng(seed)
        sets = [pick_contacts(v, n, c, rho, rng) for _ in range(count)]
        ws = [primitive_wrenches(v[i], n[i], MU, M, c, rho).reshape(-1, 6) for i in sets]
        times = _time_object(ws)
        used = sum(cone_module._compiled_cone(w, DEFAULT_TOLERANCES) is not None for w in ws)
        for kind in ("all", "pointed", "half-space"):
            rows: dict[str, list[float]] = {}
            for (k, lab), t in times.items():
                if kind in ("all", k):
                    rows.setdefault(lab, []).extend(t)
            if not rows:
                continue
            a, b = statistics.median(rows["compiled"]), statistics.median(rows["qhull"])
            jog = rows.get("joggled cells") if kind == "half-space" else None
            line = f"{name:14}{kind:12}{len(rows['compiled']) // 3:6d}{a:13.3f}{b:10.3f}"
            line += f"{a / b:7.3f}" + (f"{statistics.median(jog):18.3f}" if jog else " " * 18)
            print(line + (f"{used:>12}/{count}" if kind == "all" else ""))
    print(f"load average after: {os.getloadavg()}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", type=int, default=3000)
    parser.add_argument("--directions", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--part", default="check,time")
    parser.add_argument("--timing-sets", type=int, default=30, help="sets per object (time)")
    args = parser.parse_args()
    warm_up()
    parts = args.part.split(",")
    if "check" in parts:
        check(args.seed, args.sets, args.directions)
    if "time" in parts:
        timing(args.seed, args.timing_sets)


if __name__ == "__main__":
    main()
