"""The fixed cone from the compiled hull of ``{0} u W`` (planner.closure._cone_hull) against
scipy's qhull paths, an LP membership test and the certificates built on its cells."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog, nnls

import planner.closure.cone as cone_module
from planner.closure import _cone_hull
from planner.closure.cone import _compiled_cone, _origin_hull_cone, fixed_cone
from planner.closure.wrenches import primitive_wrenches
from planner.config import DEFAULT_TOLERANCES

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

from bench.cone import fixed_sets, lp_disagreements, same_facets

TOL = DEFAULT_TOLERANCES


@pytest.fixture(scope="module")
def sets() -> list[tuple[str, str, np.ndarray]]:
    return list(fixed_sets(3, 240))


def test_facets_equal_the_6d_qhull_on_every_kind(sets) -> None:  # type: ignore[no-untyped-def]
    """Same facet sets (each facet of one matched by one of the other) and the same
    ``full_space`` as qhull's hull of ``{0} u W``, on seeded sets of every kind; the compiled
    hull answers the pointed cones, the half-spaces and ``R^6`` (each kind occurs), the qhull
    paths the other cones with a lineality space (and the rare sets whose checks fail)."""
    answered: dict[str, int] = {"fallback": 0}
    for kind, name, w in sets:
        ref = _origin_hull_cone(w, TOL)
        got = fixed_cone(w, TOL)
        assert got.full_space == ref.full_space, (kind, name)
        assert same_facets(got.facets, ref.facets), (kind, name)
        compiled = _compiled_cone(w, TOL)
        if compiled is None:
            # a lineality space, or a refused check (e.g. a hull facet nearly through the
            # origin without a simplex at it): rare outside the synthetic lineality sets
            answered["fallback"] += int(kind != "lineality")
            continue
        assert same_facets(compiled.facets, ref.facets)
        what = "R^6" if compiled.full_space else "half" if len(compiled.facets) == 1 else "pointed"
        answered[what] = answered.get(what, 0) + 1
        assert compiled.cells.shape[1] == 5 and compiled.cells.dtype == np.intp
    assert answered["R^6"] >= 20 and answered["half"] >= 5 and answered["pointed"] >= 80
    assert answered["fallback"] <= 3


def test_directions_agree_with_an_lp(sets) -> None:  # type: ignore[no-untyped-def]
    """Directions on both sides of the boundary classified by the facets and by an LP agree
    (a dropped facet would make the cone look larger)."""
    rng = np.random.default_rng(4)
    tested = 0
    for _, _, w in sets[::4]:
        n, bad = lp_disagreements(fixed_cone(w, TOL), w, rng, 6)
        tested += n
        assert bad == 0
    assert tested >= 250


def test_cells_lie_on_facets_and_cover_the_boundary(sets) -> None:  # type: ignore[no-untyped-def]
    """Pointed cones: each cell's 5 generators on one facet, its wrenches independent, and
    points of every facet (positive combinations of the generators on it) in some cell's
    cone."""
    rng = np.random.default_rng(8)
    checked = 0
    for kind, _, w in sets:
        cone = _compiled_cone(w, TOL)
        if cone is None or cone.full_space or len(cone.facets) < 2 or kind == "lineality":
            continue
        scale = float(np.linalg.norm(w, axis=1).max())
        on = np.abs(w @ cone.facets.T) <= 1e-9 * scale  # (N, F)
        cell_facet = on[cone.cells].all(axis=1)  # (S, F)
        assert cell_facet.any(axis=1).all()
        for f in range(len(cone.facets)):
            gens = np.flatnonzero(on[:, f])
            point = rng.random(len(gens)) @ w[gens]
            res = [nnls(w[c].T, point)[1] for c in cone.cells[cell_facet[:, f]]]
            assert min(res) <= 1e-9 * np.linalg.norm(point)
        checked += 1
        if checked == 25:
            break
    assert checked == 25


def test_soft_finger_and_large_sets_match_qhull() -> None:
    """Soft fingers (2 m wrenches per contact) and 4 contacts at m = 8 (32 generators): the
    same facets as qhull, from the compiled hull."""
    rng = np.random.default_rng(2)
    from planner.geometry.objects import torus1225

    mesh = torus1225()
    v, n = np.asarray(mesh.vertices), np.asarray(mesh.vertex_normals)
    c = np.asarray(mesh.center_mass)
    rho = float(np.max(np.linalg.norm(v - c, axis=1)))
    done = 0
    while done < 8:
        idx = rng.choice(len(v), 4 if done % 2 else 3, replace=False)
        gamma = 0.005 if done % 2 == 0 else 0.0
        w = primitive_wrenches(v[idx], n[idx], 0.4, 8, c, rho, gamma).reshape(-1, 6)
        compiled = _compiled_cone(w, TOL)
        assert compiled is not None
        ref = _origin_hull_cone(w, TOL)
        assert compiled.full_space == ref.full_space
        assert same_facets(compiled.facets, ref.facets)
        done += 1


def test_failed_checks_fall_back_on_qhull(monkeypatch, sets) -> None:  # type: ignore[no-untyped-def]
    """Any status but OK (a failed check) gives the qhull paths' cone, unchanged."""
    w = next(w for kind, _, w in sets if kind == "vertex")
    ref = fixed_cone(w, TOL)
    for status in (_cone_hull.OPEN_SURFACE, _cone_hull.NOT_SUPPORTING, _cone_hull.OVERFLOW):
        monkeypatch.setattr(
            cone_module,
            "cone_facets",
            lambda *_a, s=status: (s, np.zeros((0, 6)), np.zeros((0, 5), np.int64), True, True),
        )
        assert _compiled_cone(w, TOL) is None
        got = fixed_cone(w, TOL)
        assert same_facets(got.facets, ref.facets) and got.full_space == ref.full_space


def test_kernel_statuses_on_bad_hulls() -> None:
    """Points spanning less than 6D are RANK_DEFICIENT; an inconsistent or non-pointed answer
    is refused by the caller (a pointed cone needs its cells on every facet)."""
    rng = np.random.default_rng(0)
    flat = np.hstack([np.abs(rng.normal(size=(12, 5))), np.zeros((12, 1))])
    assert _cone_hull.cone_facets(flat, 1e-9, 1e-7)[0] == _cone_hull.RANK_DEFICIENT
    w = np.abs(rng.normal(size=(12, 6))) + 0.1  # inside the positive orthant: pointed
    status, facets, _, consistent, pointed = _cone_hull.cone_facets(w, 1e-9, 1e-7)
    assert status == _cone_hull.OK and consistent and pointed
    # every generator below every facet, and each facet through 5 of them
    assert (w @ facets.T).max() <= 1e-12
    assert ((np.abs(w @ facets.T) <= 1e-12).sum(axis=0) >= 5).all()
    for x in rng.normal(size=(40, 6)):
        lp = linprog(np.zeros(len(w)), A_eq=w.T, b_eq=x, bounds=(0, None), method="highs")
        assert (lp.status == 0) == bool((facets @ x).max() < 0)


def test_star_of_the_origin_equals_the_whole_hull(sets) -> None:  # type: ignore[no-untyped-def]
    """The star of the origin (tried first) and the whole hull of ``{0} u W`` give the same
    facets and pointedness on every set, and qhull's facets. The whole hull may be
    inconsistent where the star is not (a far facet passing within ``1e3 * strict`` of the
    origin counts as one through it, without a simplex at the origin: seen once here)."""
    star_kept = only_star = 0
    for _, _, w in sets:
        a = _cone_hull.cone_facets(w, TOL.strict, TOL.facet_dedupe, star=True)
        b = _cone_hull.cone_facets(w, TOL.strict, TOL.facet_dedupe, star=False)
        assert a[0] == b[0] == _cone_hull.OK
        assert same_facets(a[1], b[1]) and a[4] == b[4] and a[3] >= b[3]
        only_star += int(a[3] and not b[3])
        if a[4] and a[3]:  # pointed, consistent: answered by the compiled hull
            assert same_facets(a[1], _origin_hull_cone(w, TOL).facets)
            star_kept += 1
    assert star_kept >= 80 and only_star <= 2


def _h_coverage(w: np.ndarray, normal: np.ndarray, cells: np.ndarray, rng) -> float:  # type: ignore[no-untyped-def]
    """Worst relative NNLS residual, over 60 random directions in the hyperplane ``normal . x =
    0``, of the direction in its best cell's cone (0 when every direction is in some cell)."""
    q, _ = np.linalg.qr(np.column_stack([normal, np.eye(6)]))
    worst = 0.0
    for x in rng.normal(size=(60, 5)) @ q[:, 1:6].T:
        worst = max(worst, min(nnls(w[c].T, x)[1] for c in cells) / float(np.linalg.norm(x)))
    return worst


def test_half_space_cells_come_from_the_compiled_hull_and_cover_h(monkeypatch, sets) -> None:  # type: ignore[no-untyped-def]
    """Half-spaces get their cells from the compiled hull (qhull's joggled cells are not asked
    for): each cell's 5 generators lie in the boundary hyperplane ``H`` and are independent,
    the cells form a closed surface (each 4 of their generators in exactly two cells, the
    boundary of the hull of the generators in ``H``) and random directions in ``H`` each lie
    in some cell's cone."""

    def no_qhull(*_args):  # type: ignore[no-untyped-def]
        raise AssertionError("qhull's half-space cells were asked for")

    monkeypatch.setattr(cone_module, "_half_space_cells", no_qhull)
    rng = np.random.default_rng(5)
    checked = 0
    for _, _, w in sets:
        cone = _compiled_cone(w, TOL)
        if cone is None or cone.full_space or len(cone.facets) != 1:
            continue
        normal = cone.facets[0]
        scale = float(np.linalg.norm(w, axis=1).max())
        assert np.abs(w[cone.cells] @ normal).max() <= 1e-9 * scale
        assert (np.linalg.svd(w[cone.cells], compute_uv=False)[:, 4] > 1e-6 * scale).all()
        assert len(np.unique(cone.cells, axis=0)) == len(cone.cells)
        assert (np.diff(cone.cells, axis=1) > 0).all()
        faces = np.vstack([np.delete(cone.cells, k, axis=1) for k in range(5)])
        _, counts = np.unique(faces, axis=0, return_counts=True)
        assert (counts == 2).all()
        assert _h_coverage(w, normal, cone.cells, rng) <= 1e-9
        checked += 1
    assert checked >= 5


def test_half_space_cells_known_answer() -> None:
    """``H = span(e1..e5)`` positively spanned by ``+-e_i``, the generators off it below:
    the hull of those in ``H`` is the cross-polytope, whose 32 facets each take one of
    ``+e_i, -e_i`` for every ``i``; the cone is the half-space ``x_6 <= 0``; rotated at
    random."""
    rng = np.random.default_rng(0)
    rot, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    below = -np.eye(6)[5] + 0.3 * np.hstack([rng.normal(size=(4, 5)), np.zeros((4, 1))])
    w = np.vstack([np.eye(6)[:5], -np.eye(6)[:5], below]) @ rot.T
    cone = _compiled_cone(w, TOL)
    assert cone is not None and not cone.full_space
    assert np.allclose(cone.facets, rot[:, 5][None, :], atol=1e-12)
    expected = [sorted(i + 5 * s for i, s in enumerate(signs)) for signs in np.ndindex(*[2] * 5)]
    assert cone.cells.tolist() == sorted(expected)


def test_half_space_falls_back_on_qhull_cells(monkeypatch, sets) -> None:  # type: ignore[no-untyped-def]
    """When the compiled hull's half-space cells fail their checks (no cells, not consistent),
    the joggled qhull's cells are taken; they cover ``H`` too."""
    w = next(w for _, _, w in sets if len(fixed_cone(w, TOL).facets) == 1)
    status, facets, _, _, pointed = _cone_hull.cone_facets(w, TOL.strict, TOL.facet_dedupe)
    monkeypatch.setattr(
        cone_module,
        "cone_facets",
        lambda *_a: (status, facets, np.zeros((0, 5), np.int64), False, pointed),
    )
    cone = _compiled_cone(w, TOL)
    assert cone is not None and len(cone.cells) > 0
    assert _h_coverage(w, facets[0], cone.cells, np.random.default_rng(6)) <= 1e-9


def test_half_space_apexes_off_h_certify_by_ray_shooting(box, ray_shooting_only) -> None:  # type: ignore[no-untyped-def]
    """box602 contacts 17, 3, 241: the pinch of 3 and 241 spans the half-space's hyperplane
    ``H`` and holds two of the default apexes (rows 6 and 12); the apexes are topped up with
    generators off ``H``, and every feasible candidate is certified by ray shooting alone (with
    row 0 alone, one candidate's witnesses stayed on its cells' walls and took the LP)."""
    from planner.closure.bases import cover_apexes

    v, n, c, rho = box
    idx = np.array([17, 3, 241])
    w = primitive_wrenches(v[idx], n[idx], 0.5, 6, c, rho).reshape(-1, 6)
    cone = fixed_cone(w, TOL)
    assert len(cone.facets) == 1
    apexes = cover_apexes(w, cone.facets)
    assert apexes[0] == 0 and len(set(apexes)) == 3
    assert (-(w[apexes] @ cone.facets[0]) > 1e-3 * np.linalg.norm(w, axis=1).max()).all()
    res = ray_shooting_only(box, idx, 0.5, step=7)
    assert res.feasible.sum() > 400
