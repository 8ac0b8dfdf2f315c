"""The compiled certificate bases and the component-formula frames, against their references.

* ``planner.closure._basis_kernels``: the 6 x 6 Gauss-Jordan inverse against ``numpy.linalg``
  (known answers, singular and ill-conditioned matrices); ``pulling_cover`` against
  ``pulling_cover_numpy`` (the same bases, groups and order, inverses to rounding) on seeded
  contacts of every benchmark object, on a half-space cone and on synthetic cells with singular
  and ill-conditioned bases; ``pulling_certificates`` against ray shooting in numpy
  (vectorised over the targets, its sums in the kernels' order: the same bits).
* ``planner._rows``: ``cross_rows`` and ``row_norms`` bit for bit against ``numpy.cross`` and
  ``numpy.linalg.norm``; ``planner.closure.wrenches``: the frames, edges and wrenches against the
  previous formulas, on seeded normals and on normals along the axes (where the frames switch
  their reference vector), and the compiled ones (``planner.closure._frame_kernels``) against
  them; ``planner.validation.unit_normals`` against the previous formulas.
"""

from __future__ import annotations

import numpy as np
import pytest

import planner.closure._basis_kernels as bk
import planner.closure._frame_kernels as fk
from planner._rows import cross_rows, row_norms
from planner.closure.bases import (
    PullingCover,
    cover_apexes,
    pulling_certificates,
    pulling_cover,
    pulling_cover_numpy,
)
from planner.closure.cone import fixed_cone
from planner.closure.exact import section_basis_wrenches
from planner.closure.wrenches import (
    cone_angles,
    contact_frames,
    friction_cone_edges,
    normal_wrenches,
    primitive_wrenches,
    wrenches_of_forces,
)
from planner.config import DEFAULT_TOLERANCES
from planner.errors import InputError
from planner.geometry.objects import benchmark_objects
from planner.validation import as_rows, normalised_rows, unit_normals

MU = 0.5
TOL = DEFAULT_TOLERANCES


@pytest.fixture(scope="module")
def objects():  # type: ignore[no-untyped-def]
    out = {}
    for name, mesh in benchmark_objects().items():
        v, n = np.asarray(mesh.vertices), np.asarray(mesh.vertex_normals)
        c = np.asarray(mesh.center_mass)
        out[name] = (v, n, c, float(np.max(np.linalg.norm(v - c, axis=1))))
    return out


def _pick(v, n, c, rho, rng):  # type: ignore[no-untyped-def]
    """3 random vertex contacts, rank 6, not force closure, and their (18, 6) wrenches."""
    while True:
        idx = rng.choice(len(v), 3, replace=False)
        w = primitive_wrenches(v[idx], n[idx], MU, 6, c, rho).reshape(-1, 6)
        sv = np.linalg.svd(w, compute_uv=False)
        if sv[-1] > 1e-6 * sv[0] and not fixed_cone(w).full_space:
            return idx, w


def _cones(objects, rng, per_object: int):  # type: ignore[no-untyped-def]
    """``per_object`` seeded fixed sets (:func:`_pick`) on each object: their (18, 6) wrenches
    and fixed cones, drawn lazily (the caller's own draws from ``rng`` come between)."""
    for v, n, c, rho in objects.values():
        for _ in range(per_object):
            _, w = _pick(v, n, c, rho, rng)
            yield w, fixed_cone(w)


def _assert_same_cover(new: PullingCover, ref: PullingCover) -> None:
    assert new.apex == ref.apex
    np.testing.assert_array_equal(new.bases.indices, ref.bases.indices)
    np.testing.assert_array_equal(new.start, ref.start)
    np.testing.assert_array_equal(new.members, ref.members)
    np.testing.assert_array_equal(new.apex_dot, ref.apex_dot)
    scale = np.abs(ref.bases.inverse).max(axis=(1, 2), keepdims=True)
    np.testing.assert_allclose(new.bases.inverse / scale, ref.bases.inverse / scale, atol=1e-10)
    np.testing.assert_allclose(new.bases.unit_rows, ref.bases.unit_rows, atol=1e-10)


# ----------------------------------------------------------------------------------------------
# the 6 x 6 inverse


def _invert(mat):  # type: ignore[no-untyped-def]
    bk.warm_up()  # the helper is compiled with the kernels
    inv, work = np.zeros((6, 6)), np.zeros((6, 6))
    det = bk._invert6(np.ascontiguousarray(mat), inv, work)
    return det, inv


def test_invert6_known_answers() -> None:
    det, inv = _invert(np.eye(6))
    assert det == 1.0
    np.testing.assert_array_equal(inv, np.eye(6))
    perm = np.eye(6)[[1, 0, 2, 3, 4, 5]]  # one swap: det -1, its own inverse
    det, inv = _invert(perm)
    assert det == -1.0
    np.testing.assert_array_equal(inv, perm)
    diag = np.diag([2.0, 4.0, 0.5, 1.0, 8.0, 0.25])
    det, inv = _invert(diag)
    assert det == 8.0
    np.testing.assert_array_equal(inv, np.diag(1 / np.diag(diag)))


def test_invert6_matches_numpy_on_random_matrices() -> None:
    rng = np.random.default_rng(5)
    for _ in range(200):
        mat = rng.normal(size=(6, 6)) * rng.uniform(0.01, 100)
        mat_before = mat.copy()
        det, inv = _invert(mat)
        np.testing.assert_array_equal(mat, mat_before)  # the input is left alone
        assert det == pytest.approx(np.linalg.det(mat), rel=1e-9)
        ref = np.linalg.inv(mat)
        cond = np.linalg.cond(mat)
        np.testing.assert_allclose(inv, ref, rtol=0, atol=1e-13 * cond * np.abs(ref).max())


def test_invert6_singular_gives_zero_determinant() -> None:
    rng = np.random.default_rng(6)
    mat = rng.normal(size=(6, 6))
    mat[:, 3] = 0.0
    assert _invert(mat)[0] == 0.0
    mat[:, 3] = 2.0 * mat[:, 1]  # dependent columns: a pivot of (near) zero
    assert abs(_invert(mat)[0]) <= 1e-12


# ----------------------------------------------------------------------------------------------
# pulling covers


def test_pulling_cover_matches_numpy_on_every_object(objects) -> None:  # type: ignore[no-untyped-def]
    for w, cone in _cones(objects, np.random.default_rng(41), 8):
        for apex in cover_apexes(w, cone.facets):
            new = pulling_cover(w, cone.facets, cone.cells, apex, TOL)
            ref = pulling_cover_numpy(w, cone.facets, cone.cells, apex, TOL)
            assert len(new.bases) > 0
            _assert_same_cover(new, ref)


def test_pulling_cover_of_a_half_space_cone(objects) -> None:  # type: ignore[no-untyped-def]
    v, n, c, rho = objects["box602"]
    idx = np.array([382, 307, 510])  # a face: one facet, a 5-dimensional lineality space
    w = primitive_wrenches(v[idx], n[idx], MU, 6, c, rho).reshape(-1, 6)
    cone = fixed_cone(w)
    assert len(cone.facets) == 1
    for apex in cover_apexes(w, cone.facets):
        _assert_same_cover(
            pulling_cover(w, cone.facets, cone.cells, apex),
            pulling_cover_numpy(w, cone.facets, cone.cells, apex),
        )


def test_pulling_cover_rejects_the_same_singular_and_ill_conditioned_bases() -> None:
    """Synthetic generators with an exact duplicate (singular bases) and a near duplicate
    (condition ~ 1e13): both paths drop exactly those, keep the rest, and group them alike
    under random facets (any unit vectors: the grouping is by the least |facet . w|)."""
    rng = np.random.default_rng(7)
    w = rng.normal(size=(10, 6))
    w[8] = w[0]  # exact duplicate
    w[9] = w[1] + 1e-13 * rng.normal(size=6)  # near duplicate
    facets = rng.normal(size=(5, 6))
    facets /= np.linalg.norm(facets, axis=1, keepdims=True)
    cells = np.array([np.sort(rng.choice(np.arange(1, 10), 5, replace=False)) for _ in range(60)])
    cells = np.unique(cells, axis=0)
    new = pulling_cover(w, facets, cells, 0)
    ref = pulling_cover_numpy(w, facets, cells, 0)
    _assert_same_cover(new, ref)
    kept = {tuple(r) for r in new.bases.indices}
    dropped = [
        tuple(np.sort(np.r_[0, c])) for c in cells if tuple(np.sort(np.r_[0, c])) not in kept
    ]
    assert all(8 in d or (1 in d and 9 in d) for d in dropped)  # exactly the degenerate ones
    assert any(8 in d for d in dropped) and any(1 in d and 9 in d and 8 not in d for d in dropped)
    assert len(kept) > 0
    # every cell holding the apex is skipped; no cells or no facets: an empty cover
    assert len(pulling_cover(w, facets, np.r_[cells, [[0, 2, 3, 4, 5]]], 0).bases) == len(kept)
    empty = pulling_cover(w, facets, np.zeros((0, 5), dtype=np.intp), 0)
    assert len(empty.bases) == 0 and (empty.start == 0).all() and len(empty.start) == 6


# ----------------------------------------------------------------------------------------------
# ray shooting


def _ordered_dot(a, b):  # type: ignore[no-untyped-def]
    """``sum_d a[..., d] b[..., d]`` (broadcast), added from 0.0 in the order d = 0, 1, ...: the
    kernels' order, so the sums are theirs to the bit."""
    total = np.zeros(np.broadcast_shapes(a.shape[:-1], b.shape[:-1]))
    for d in range(a.shape[-1]):
        total = total + a[..., d] * b[..., d]
    return total


def _numpy_certificates(covers, facets, targets, scale):  # type: ignore[no-untyped-def]
    """Ray shooting in numpy, vectorised over the targets: per cover, the exit facet is the least
    ``t_f = (a_f . -g) / (a_f . a)`` over the facets with ``a_f . a < -1e-9 scale``, then the
    basis of that facet's cells with the largest margin ``min_i -(unit_rows @ g)_i`` (the first
    on a tie), taken when the margin is above ``tol.strict``; ``B^-1 g`` of the bases taken."""
    n = len(targets)
    indices, coeffs = np.zeros((n, 6), dtype=np.intp), np.zeros((n, 6))
    margins, found = np.zeros(n), np.zeros(n, dtype=bool)
    todo = np.arange(n)
    for cover in covers:
        exits = np.flatnonzero(cover.apex_dot < -1e-9 * scale)
        if len(todo) == 0 or len(exits) == 0:
            continue
        g = targets[todo]
        t = -_ordered_dot(g[:, None, :], facets[exits][None]) / cover.apex_dot[exits]
        exit_facet = exits[np.argmin(t, axis=1)]
        best, value = np.full(len(todo), -1), np.full(len(todo), -np.inf)
        for f in np.unique(exit_facet):
            rows = np.flatnonzero(exit_facet == f)
            members = cover.members[cover.start[f] : cover.start[f + 1]]
            if len(members) == 0:
                continue
            s = _ordered_dot(cover.bases.unit_rows[members][None], g[rows][:, None, None, :])
            margin = (-s).min(axis=2)  # (rows, bases)
            k = np.argmax(margin, axis=1)
            best[rows], value[rows] = members[k], margin[np.arange(len(rows)), k]
        ok = (best >= 0) & (value > TOL.strict)
        hit = todo[ok]
        indices[hit] = cover.bases.indices[best[ok]]
        coeffs[hit] = _ordered_dot(cover.bases.inverse[best[ok]], g[ok][:, None, :])
        margins[hit], found[hit] = value[ok], True
        todo = todo[~ok]
    return indices, coeffs, margins, found


def test_ray_certificates_match_numpy(objects) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(43)
    for w, cone in _cones(objects, rng, 4):
        covers = [
            pulling_cover(w, cone.facets, cone.cells, a) for a in cover_apexes(w, cone.facets)
        ]
        g = -(rng.random((300, len(w))) ** 4) @ w
        g = g[cone.depth(-g) > 1e-6]
        scale = float(np.linalg.norm(w, axis=1).max())
        new = pulling_certificates(covers, cone.facets, g, scale)
        ref = _numpy_certificates(covers, cone.facets, g, scale)
        np.testing.assert_array_equal(new[3], ref[3])
        np.testing.assert_array_equal(new[0], ref[0])
        np.testing.assert_array_equal(new[1], ref[1])
        np.testing.assert_array_equal(new[2], ref[2])
        ok = np.flatnonzero(new[3])
        assert len(ok) >= 0.99 * len(g)
        basis = w[new[0][ok]].transpose(0, 2, 1)
        np.testing.assert_allclose(np.einsum("uij,uj->ui", basis, new[1][ok]), g[ok], atol=1e-9)
        assert (new[1][ok] < 0).all()


def test_ray_certificates_with_nothing_to_do() -> None:
    cover = pulling_cover(np.eye(6), np.zeros((0, 6)), np.zeros((0, 5), dtype=np.intp), 0)
    out = pulling_certificates([cover], np.zeros((0, 6)), np.zeros((0, 6)), 1.0)
    assert [len(x) for x in out] == [0, 0, 0, 0]
    out = pulling_certificates([cover], np.zeros((0, 6)), -np.ones((3, 6)), 1.0)
    assert not out[3].any() and (out[1] == 0).all()


# ----------------------------------------------------------------------------------------------
# frames and wrenches by component formulas


def _old_frames(normals):  # type: ignore[no-untyped-def]
    n_in = -np.asarray(normals, dtype=np.float64)
    axis = np.zeros_like(n_in)
    use_y = np.abs(n_in[:, 0]) >= 0.9
    axis[~use_y, 0] = 1.0
    axis[use_y, 1] = 1.0
    t1 = np.cross(n_in, axis)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return n_in, t1, np.cross(n_in, t1)


def _normals(rng, count):  # type: ignore[no-untyped-def]
    """Seeded unit normals, with the axes, their negatives and the 0.9 switch of the frames."""
    n = rng.normal(size=(count, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    special = np.vstack([np.eye(3), -np.eye(3)])
    switch = np.array([[0.9, np.sqrt(1 - 0.81), 0.0], [-0.9, 0.0, np.sqrt(1 - 0.81)]])
    below = np.array([[np.nextafter(0.9, 0), np.sqrt(1 - 0.81), 0.0]])
    return np.vstack([special, switch, below, n])


def test_cross_and_norm_are_numpys_bits() -> None:
    rng = np.random.default_rng(8)
    a = rng.normal(size=(5000, 3)) * rng.uniform(1e-6, 1e6, size=(5000, 1))
    b = rng.normal(size=(5000, 3))
    np.testing.assert_array_equal(cross_rows(a, b), np.cross(a, b))
    arm, forces = a[:50, None, :], rng.normal(size=(50, 7, 3))
    np.testing.assert_array_equal(cross_rows(arm, forces), np.cross(arm, forces))
    np.testing.assert_array_equal(row_norms(a), np.linalg.norm(a, axis=1))
    np.testing.assert_array_equal(cross_rows(np.eye(3), np.eye(3)[[1, 2, 0]]), np.eye(3)[[2, 0, 1]])
    assert row_norms(np.array([[3.0, 4.0, 12.0]]))[0] == 13.0


def test_frames_and_wrenches_are_the_previous_bits(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(fk, "_WARM", [False])  # the numpy path, warm kernels or not
    rng = np.random.default_rng(9)
    normals = _normals(rng, 500)
    points = rng.normal(size=(len(normals), 3))
    center, rho = np.array([0.01, -0.02, 0.03]), 0.7
    for new, old in zip(contact_frames(normals), _old_frames(normals), strict=True):
        np.testing.assert_array_equal(new, old)
    n_in, t1, t2 = contact_frames(normals)
    np.testing.assert_allclose(np.einsum("ij,ij->i", t1, n_in), 0, atol=1e-15)
    np.testing.assert_allclose(cross_rows(t1, t2), n_in, atol=1e-15)  # right-handed (t1, t2, n_in)
    for mu, m in ((0.5, 6), (0.3, 8), (1.2, 3)):
        edges = friction_cone_edges(normals, mu, m)
        arm = points - center
        old = np.concatenate([edges, np.cross(arm[:, None, :], edges) / rho], axis=-1)
        np.testing.assert_array_equal(primitive_wrenches(points, normals, mu, m, center, rho), old)
    forces = np.stack([n_in, t1, t2], axis=1)
    old_e = np.concatenate([forces, np.cross((points - center)[:, None, :], forces) / rho], axis=-1)
    np.testing.assert_array_equal(section_basis_wrenches(points, normals, center, rho), old_e)
    old_n = np.concatenate([n_in, np.cross(points - center, n_in) / rho], axis=-1)
    np.testing.assert_array_equal(normal_wrenches(points, normals, center, rho), old_n)


def _old_unit_normals(arr):  # type: ignore[no-untyped-def]
    scale = np.abs(arr).max(axis=1) if arr.shape[0] else np.zeros(0)
    safe = np.where(scale > 0, scale, 1.0)
    unit = arr / safe[:, None]
    length = np.linalg.norm(unit, axis=1)
    return unit / length[:, None], length * scale


@pytest.mark.parametrize("compiled", [False, True])
def test_unit_normals_are_the_previous_bits(compiled, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    if compiled:
        fk.warm_up()
    else:
        monkeypatch.setattr(fk, "_WARM", [False])
    rng = np.random.default_rng(10)
    rows = rng.normal(size=(300, 3)) * np.exp(rng.uniform(-20, 20, size=(300, 1)))
    rows[:6] = np.vstack([np.eye(3), -np.eye(3)]) * 1e300
    rows[6] = [1e-11, 0.0, -3e-12]  # tiny but above the zero-length threshold
    for arr in (rows, np.asfortranarray(rows), rows[::2], rows[:1], rows[:0]):
        ref, _ = _old_unit_normals(np.asarray(arr))
        np.testing.assert_array_equal(unit_normals(arr, "normals", len(arr)), ref)
        np.testing.assert_array_equal(normalised_rows(np.asarray(arr)), ref)


@pytest.mark.parametrize("compiled", [False, True])
def test_zero_normals_are_reported_alike(compiled, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A (near) zero normal is the same error, naming the same row, on either path."""
    if compiled:
        fk.warm_up()
    else:
        monkeypatch.setattr(fk, "_WARM", [False])
    rows = np.array([[0.0, 1.0, 0.0], [1e-13, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    with pytest.raises(InputError, match=r"normals: expected non-zero normals; row 2 has length 0"):
        unit_normals(rows, "normals", 4)
    with pytest.raises(InputError, match=r"row 1 has length 1e-13"):
        unit_normals(rows[:2], "normals", 2)
    np.testing.assert_array_equal(unit_normals(rows[[0, 3]], "normals", 2)[0], [0.0, 1.0, 0.0])


def test_as_rows_checks_in_the_same_order() -> None:
    """The in-bounds shortcut changes nothing: a nan or inf is reported as not finite even
    beside an out-of-bounds value, and an out-of-bounds value names its row."""
    pts = np.zeros((4, 3))
    np.testing.assert_array_equal(as_rows(pts, "points", max_abs=10.0), pts)
    for bad in (np.nan, np.inf, -np.inf):
        arr = pts.copy()
        arr[1, 0] = 1e9
        arr[2, 2] = bad
        with pytest.raises(InputError, match=r"expected finite values; row 2 is"):
            as_rows(arr, "points", max_abs=10.0)
    arr = pts.copy()
    arr[3, 1] = -11.0
    with pytest.raises(
        InputError, match=r"expected \|values\| <= 10; row 3 is \[0.0, -11.0, 0.0\]"
    ):
        as_rows(arr, "points", max_abs=10.0)
    assert as_rows(np.zeros((0, 3)), "points", max_abs=10.0).shape == (0, 3)
    with pytest.raises(InputError, match="non-zero normals; row 1"):
        unit_normals(np.array([[1.0, 0, 0], [0, 0, 0]]), "normals", 2)


def test_compiled_frames_are_the_numpy_bits(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The compiled edge and section wrenches (used once warm) against the numpy formulas, on
    seeded contacts with normals along the axes and at the frames' 0.9 switch, and odd layouts
    (a Fortran-ordered and a strided input)."""
    fk.warm_up()
    assert fk.ready()
    rng = np.random.default_rng(11)
    normals = _normals(rng, 700)
    points = rng.normal(size=(len(normals), 3)) * 0.1
    center, rho = np.array([0.003, -0.02, 0.01]), 0.13
    for pts, nrm in (
        (points, normals),
        (np.asfortranarray(points), np.hstack([normals, normals])[:, :3]),
    ):
        for mu, m in ((0.5, 6), (0.25, 8), (1.3, 3), (0.7, 17)):
            theta = cone_angles(m)
            new = fk.edge_wrenches(
                pts, nrm, np.cos(theta), np.sin(theta), mu, np.sqrt(1 + mu * mu), center, rho
            )
            old = wrenches_of_forces(pts, friction_cone_edges(nrm, mu, m), center, rho)
            np.testing.assert_array_equal(new, old)
            np.testing.assert_array_equal(primitive_wrenches(pts, nrm, mu, m, center, rho), old)
        n_in, t1, t2 = contact_frames(nrm)
        old_s = wrenches_of_forces(pts, np.stack([n_in, t1, t2], axis=1), center, rho)
        np.testing.assert_array_equal(fk.section_wrenches(pts, nrm, center, rho), old_s)
        np.testing.assert_array_equal(section_basis_wrenches(pts, nrm, center, rho), old_s)
    soft = primitive_wrenches(points, normals, 0.5, 6, center, rho, 0.01)
    hard = wrenches_of_forces(points, friction_cone_edges(normals, 0.5, 6), center, rho)
    np.testing.assert_array_equal(soft[:, :6, :3], hard[..., :3])
    with monkeypatch.context() as patch:
        patch.setattr(fk, "_WARM", [False])
        assert not fk.ready()
        numpy_soft = primitive_wrenches(points, normals, 0.5, 6, center, rho, 0.01)
    np.testing.assert_array_equal(soft, numpy_soft)
    assert fk.edge_wrenches(
        points[:0], normals[:0], np.ones(3), np.ones(3), 0.5, 1.1, center, rho
    ).shape == (0, 3, 6)


def test_lazy_generator_is_the_seeded_stream() -> None:
    from planner.closure.nth_finger import _LazyGenerator

    lazy, eager = _LazyGenerator(17), np.random.default_rng(17)
    np.testing.assert_array_equal(lazy.random(5), eager.random(5))
    np.testing.assert_array_equal(lazy.permutation(40), eager.permutation(40))
    np.testing.assert_array_equal(
        lazy.choice(100, 7, replace=False), eager.choice(100, 7, replace=False)
    )


@pytest.mark.parametrize("gamma", [0.0, 0.01])
def test_result_basis_pairs_are_the_divmod_of_the_rows(objects, gamma) -> None:  # type: ignore[no-untyped-def]
    """(contact, edge) pairs by table lookup: the divmod of each basis row by the generators
    per contact (2 m for soft fingers), -1 on rows without a basis."""
    import planner.closure.nth_finger as nf
    from planner.closure.contact_model import ContactModel

    v, n, c, rho = objects["torus1225"]
    rng = np.random.default_rng(12)
    idx, _ = _pick(v, n, c, rho, rng)
    q = nf.checked_query(
        v[idx],
        n[idx],
        v[:50],
        n[:50],
        ContactModel(MU, 6, "linearized", gamma, c, rho),
        "exact",
        100,
        "lp_margin",
        "cone",
        0,
    )
    flat = nf._fixed_wrenches(q, TOL)
    cone = fixed_cone(flat)
    verdicts = nf._Verdicts.empty(50)
    rows = rng.integers(0, len(flat), size=(50, 6))
    has = rng.random(50) < 0.5
    verdicts.cert_idx[has] = rows[has]
    out = nf._result(q, flat, cone, verdicts, 0, 0, {}).certificate_basis
    per = 12 if gamma else 6
    np.testing.assert_array_equal(out[has, :, 0], rows[has] // per)
    np.testing.assert_array_equal(out[has, :, 1], rows[has] % per)
    assert (out[~has] == -1).all() and out.dtype == np.intp and out.shape == (50, 6, 2)


def test_compiled_witness_wrenches_are_the_numpy_bits() -> None:
    fk.warm_up()
    rng = np.random.default_rng(13)
    normals = _normals(rng, 400)
    points = rng.normal(size=(len(normals), 3)) * 0.05
    center, rho = np.array([0.001, 0.002, -0.004]), 0.09
    witness = rng.normal(size=(len(normals), 2)) * 0.3
    rows = np.sort(rng.choice(len(normals), 150, replace=False))
    out = np.zeros((len(normals), 6))
    fk.witness_wrenches(points, normals, rows, witness, center, rho, out)
    b3 = section_basis_wrenches(points[rows], normals[rows], center, rho)
    w = witness[rows]
    np.testing.assert_array_equal(out[rows], b3[:, 0] + w[:, 0:1] * b3[:, 1] + w[:, 1:2] * b3[:, 2])
    rest = np.setdiff1d(np.arange(len(normals)), rows)
    assert (out[rest] == 0).all()  # only the given rows are written


def test_read_only_and_strided_input_needs_no_new_compilation(objects) -> None:  # type: ignore[no-untyped-def]
    """Inputs are made C-contiguous and writeable before the kernels see them, so read-only or
    strided arrays (frozen results, views of a mesh) reuse the warmed-up signatures instead of
    compiling anew in a request."""
    from planner.closure.exact import warm_up

    warm_up()
    before = {
        k: len(d.signatures)
        for k, d in (*bk._kernel.compiled.items(), *fk._kernel.compiled.items())
    }

    def frozen(x):  # type: ignore[no-untyped-def]
        out = np.array(x)
        out.setflags(write=False)
        return out

    v, n, c, rho = objects["torus1225"]
    rng = np.random.default_rng(14)
    idx, w = _pick(v, n, c, rho, rng)
    cone = fixed_cone(w)
    pts, nrm = frozen(v[idx]), np.hstack([n[idx], n[idx]])[:, :3]
    wrenches = primitive_wrenches(pts, nrm, MU, 6, frozen(c), rho).reshape(-1, 6)
    np.testing.assert_array_equal(wrenches, w)
    cover = pulling_cover(frozen(w), frozen(cone.facets), frozen(cone.cells), 0)
    g = -(rng.random((50, len(w))) ** 4) @ w
    pulling_certificates([cover], frozen(cone.facets), frozen(g), 1.0)
    section_basis_wrenches(frozen(v[:20]), frozen(n[:20]), c, rho)
    unit_normals(frozen(n[:20]), "normals", 20)
    fk.witness_wrenches(
        frozen(v), frozen(n), frozen(np.arange(5)), frozen(v[:, :2]), c, rho, np.zeros((len(v), 6))
    )
    after = {
        k: len(d.signatures)
        for k, d in (*bk._kernel.compiled.items(), *fk._kernel.compiled.items())
    }
    assert after == before


def test_shapes_the_kernels_cannot_take_go_to_numpy(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The kernels index without bounds checks, so shapes other than (n, 3) points with (n, 3)
    normals run the numpy formulas (with their broadcasting), and the in-place witness kernel
    refuses rows out of range."""
    fk.warm_up()
    rng = np.random.default_rng(15)
    normals = _normals(rng, 10)
    point = rng.normal(size=(1, 3))  # one point for every normal: numpy broadcasts it
    center = np.zeros(3)
    assert fk.edge_wrenches(point, normals, np.ones(3), np.ones(3), 0.5, 1.1, center, 1.0) is None
    assert fk.section_wrenches(point, normals, center, 1.0) is None
    assert fk.unit_rows(np.ones((4, 2))) is None
    warm = primitive_wrenches(point, normals, MU, 6, center, 0.5)
    warm_s = section_basis_wrenches(point, normals, center, 0.5)
    with monkeypatch.context() as patch:
        patch.setattr(fk, "_WARM", [False])
        np.testing.assert_array_equal(warm, primitive_wrenches(point, normals, MU, 6, center, 0.5))
        np.testing.assert_array_equal(warm_s, section_basis_wrenches(point, normals, center, 0.5))
    pts = rng.normal(size=(len(normals), 3))
    out = np.zeros((len(normals), 6))
    for rows in (np.array([0, len(normals)]), np.array([-1])):
        with pytest.raises(ValueError, match="witness_wrenches"):
            fk.witness_wrenches(pts, normals, rows, np.zeros((len(normals), 2)), center, 1.0, out)
    with pytest.raises(ValueError, match="witness_wrenches"):
        fk.witness_wrenches(pts, normals, np.array([0]), np.zeros((3, 2)), center, 1.0, out)


def test_pulling_cover_refuses_rows_out_of_range() -> None:
    w = np.random.default_rng(16).normal(size=(8, 6))
    facets = np.eye(6)[:2]
    with pytest.raises(ValueError, match="cells must be"):
        pulling_cover(w, facets, np.array([[1, 2, 3, 4, 8]]), 0)
    with pytest.raises(ValueError, match="cells must be"):
        pulling_cover(w, facets, np.array([[1, 2, 3, 4]]), 0)
    with pytest.raises(ValueError, match="apex"):
        pulling_cover(w, facets, np.array([[1, 2, 3, 4, 5]]), 8)


def test_rank_bound_is_a_lower_bound_of_the_singular_value_ratio() -> None:
    """On seeded matrices from well conditioned to singular: never above ``s_min / s_max``, and
    within a modest factor of it where the conditioning allows a bound at all."""
    bk.warm_up()
    rng = np.random.default_rng(17)
    for trial in range(300):
        n = int(rng.integers(6, 40))
        w = (
            rng.normal(size=(n, 6))
            @ np.diag(np.exp(rng.uniform(-8, 0, 6)))
            * rng.uniform(1e-3, 1e3)
        )
        if trial % 5 == 0:
            w[:, 5] = w[:, :5] @ rng.normal(size=5)  # exactly rank 5
        s = np.linalg.svd(w, compute_uv=False)
        bound = bk.rank_bound(w)
        assert 0.0 <= bound <= s[-1] / s[0] * (1 + 1e-9)
        if trial % 5 == 0:
            assert bound < 1e-6  # below any threshold the caller trusts
    assert bk.rank_bound(np.zeros((18, 6))) == 0.0
    assert bk.rank_bound(np.ones((5, 6))) == 0.0  # fewer than 6 rows
    assert bk.rank_bound(np.full((8, 6), np.nan)) == 0.0


def test_rank_shortcut_never_disagrees_with_wrench_rank(objects) -> None:  # type: ignore[no-untyped-def]
    """The SVD is skipped only where wrench_rank says 6 too: on seeded vertex contacts of every
    object (3 and 4 contacts: all take the shortcut; 2 contacts: rank 5, none), and three
    aligned contacts (rank 5, never)."""
    import planner.closure.nth_finger as nf
    from planner.closure.classic import wrench_rank

    bk.warm_up()
    limit = nf._RANK_MARGIN * TOL.rank
    rng = np.random.default_rng(18)
    for v, n, c, rho in objects.values():
        for k in (2, 3, 4):
            taken = 0
            for _ in range(40):
                idx = rng.choice(len(v), k, replace=False)
                w = primitive_wrenches(v[idx], n[idx], MU, 6, c, rho).reshape(-1, 6)
                if bk.rank_bound(w) > limit:
                    taken += 1
                    assert wrench_rank(w, TOL) == 6
            assert taken == (0 if k == 2 else 40)
    # three contacts on one line (forces meeting one line): rank 5, no shortcut
    pts = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.1, 0.0, 0.0]])
    nrm = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
    w = primitive_wrenches(pts, nrm, MU, 6, np.array([0.05, 0.02, 0.0]), 0.1).reshape(-1, 6)
    assert wrench_rank(w, TOL) < 6 and bk.rank_bound(w) <= limit


def test_short_axis_reductions_are_numpy_s() -> None:
    """planner._rows.dots and along (the payload's re-checks): numpy's sums, maxima and
    minima over a short axis, the same bits (the sums to rounding: left to right)."""
    from planner._rows import along, dots

    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(4, 5, 6, 3)), rng.normal(size=(6, 3))
    np.testing.assert_array_equal(dots(a, b), (a * b).sum(axis=-1))
    for axis in (0, 2, 3, -1):
        np.testing.assert_array_equal(along(np.maximum, a, axis), a.max(axis=axis))
        np.testing.assert_array_equal(along(np.minimum, a, axis), a.min(axis=axis))
        np.testing.assert_allclose(along(np.add, a, axis), a.sum(axis=axis), rtol=1e-12)
