"""Compiled kernels equal the numpy reference to round-off (skipped without numba), and
the backend switch validates its input."""

import numpy as np
import pytest

from cmpm import kernels
from cmpm.assembly import internal_force, stiffness
from cmpm.basis.base import BASES, Interactions, deform
from cmpm.grid.structured import StructuredGrid
from cmpm.kinematics import get_kinematics
from cmpm.points import MaterialPoints, domain_corners
from cmpm.solver.step import point_motion

needs_numba = pytest.mark.skipif(not kernels.numba_available(), reason="numba not installed")


def _setup(element, kin_name, basis="standard", seed=0, shuffle=False, tall=False):
    rng = np.random.default_rng(seed)
    # tall: more rows of cells than the parallel scatters' bands (4 rows: one band)
    nx, ny = (3, 27) if tall else (5, 4)
    g = StructuredGrid.rectangle(0.5, 2.5, 0.0, 2.0, nx, ny, element)
    kin = get_kinematics(kin_name)
    pts = MaterialPoints.fill(g, kin, per_cell=3)
    jog = 0.006 if tall else 0.05  # inside the cell sides from 3x3 Gauss positions
    x = pts.position + rng.uniform(-jog, jog, pts.position.shape)
    if shuffle:  # no longer cell by cell: a cell's points in many separate runs
        order = rng.permutation(pts.n)
        x, pts = x[order], pts.evolve(position=pts.position[order], volume=pts.volume[order])
    loc = g.locate(x)
    inter = BASES.get(basis).interactions(g, x, loc.cell, loc.local, pts.domain)
    du = rng.normal(size=(g.n_nodes, 2)) * 1e-3
    return g, kin, pts, x, inter, du, rng


def _both(fn):
    with kernels.use("numpy"):
        ref = fn()
    with kernels.use("numba"):
        got = fn()
    return ref, got


CASES = [("q4", "plane_strain"), ("q4", "axisymmetric"), ("q8", "plane_strain"),
         ("q8", "axisymmetric")]  # fmt: skip


@needs_numba
@pytest.mark.parametrize(("element", "kin_name"), CASES)
def test_point_kernels_equal_the_numpy_reference(element, kin_name):
    _, kin, _, x, inter, du, rng = _setup(element, kin_name)
    ref, got = _both(lambda: kin.strain_at(inter, du, x))
    assert np.allclose(got, ref, rtol=1e-12, atol=1e-15 * np.abs(ref).max())
    ref, got = _both(lambda: point_motion(inter, kin, du, x))
    assert ref.domain is None and got.domain is None
    for a, b in [(ref.position, got.position), (ref.det, got.det), (ref.grad, got.grad)]:
        assert a is not None and b is not None
        assert a.shape == b.shape and np.allclose(b, a, rtol=1e-12, atol=1e-15)
    grad = ref.grad
    assert grad is not None
    dom = rng.normal(size=(x.shape[0], 2, 2))
    ref, got = _both(lambda: deform(dom, grad))
    assert np.allclose(got, ref, rtol=1e-13, atol=1e-15)
    # the domains deformed in the motion's own pass: the same positions, det and ΔF r
    plain = point_motion(inter, kin, du, x)
    ref, got = _both(lambda: point_motion(inter, kin, du, x, dom))
    assert ref.grad is None and got.grad is None
    assert np.allclose(got.position, plain.position, rtol=1e-14, atol=1e-15)
    assert np.allclose(got.det, plain.det, rtol=1e-14, atol=1e-15)
    for a in (ref.domain, got.domain):
        assert a is not None and np.allclose(a, deform(dom, grad), rtol=1e-13, atol=1e-15)
    ref, got = _both(lambda: domain_corners(x, dom))
    assert np.allclose(got, ref, rtol=1e-14, atol=1e-15)


@needs_numba
@pytest.mark.parametrize(("element", "kin_name"), CASES)
@pytest.mark.parametrize(("per_point", "shuffle", "tall"),
                         [(False, False, False), (True, False, False), (True, True, False),
                          (True, False, True), (False, True, True)])  # fmt: skip
def test_stiffness_and_internal_force_kernels_equal_the_numpy_reference(
    element, kin_name, per_point, shuffle, tall
):
    g, kin, pts, x, inter, _, rng = _setup(element, kin_name, shuffle=shuffle, tall=tall)
    if shuffle:
        assert np.count_nonzero(np.diff(inter.cell)) > 0.8 * x.shape[0]  # short runs
    n = x.shape[0]
    D0 = rng.normal(size=(4, 4))
    D0 = D0 @ D0.T + 4 * np.eye(4)
    D = D0 + 0.1 * rng.normal(size=(n, 4, 4)) if per_point else D0  # per point: non-symmetric
    w = pts.volume * kin.weight(x)
    ref, got = _both(lambda: stiffness(inter, kin, x, D, w, g.n_dofs, g))
    scale = np.abs(ref.data).max()
    assert (ref.indptr == got.indptr).all() and (ref.indices == got.indices).all()
    assert np.allclose(got.data, ref.data, rtol=1e-12, atol=1e-13 * scale)
    coo = stiffness(inter, kin, x, D, w, g.n_dofs)  # the general path as a third opinion
    assert abs(coo - got).max() <= 1e-12 * scale
    sig = rng.normal(size=(n, 4)) * 100
    ref, got = _both(lambda: internal_force(inter, kin, x, sig, w, g.n_nodes))
    assert np.allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


@needs_numba
@pytest.mark.parametrize(("element", "kin_name"), CASES)
@pytest.mark.parametrize(("shuffle", "tall"), [(False, False), (True, False), (True, True)])
def test_the_fused_bbar_stiffness_equals_point_part_plus_cell_blocks(
    element, kin_name, shuffle, tall
):
    """Σ B̄ᵀ D B̄ V formed per point (compiled) = Σ Bᵀ PᵀDP B V + the cells' rank-two blocks
    (numpy), and both equal B̄ formed by hand for one cell (points cell by cell, or
    shuffled: a cell's block summed from many separate runs; a tall grid: scattered by
    row bands in parallel)."""
    from cmpm.locking import CellAverage, bbar_stiffness

    g, kin, pts, x, inter, _, rng = _setup(element, kin_name, shuffle=shuffle, tall=tall)
    n = x.shape[0]
    D = rng.normal(size=(n, 4, 4)) + 4 * np.eye(4)  # per point, non-symmetric
    w = pts.volume * kin.weight(x) * rng.uniform(0.5, 1.5, n)
    avg = CellAverage.of(inter.cell, w)
    assert inter.cell_nodes  # so that the compiled path is the one taken
    ref, got = _both(lambda: bbar_stiffness(inter, inter, kin, x, D, w, avg, g.n_dofs, g))
    scale = np.abs(ref.data).max()
    assert abs(got - ref).max() <= 1e-12 * scale
    # by hand, the points of cell 0 alone: B̄_p = B_p + ⅓ m (b̄ − mᵀ B_p)
    p = np.flatnonzero(inter.cell == inter.cell[0])
    B = kin.b_matrix(inter.N[p], inter.dN[p], x[p])
    m = np.array([1.0, 1.0, 1.0, 0.0])
    b = np.einsum("i,pik,p->k", m, B, w[p]) / w[p].sum()
    Bb = B + m[None, :, None] * (b[None, None, :] - np.einsum("i,pik->pk", m, B)[:, None]) / 3
    Ke = np.einsum("pij,pjk,pkl,p->il", Bb.transpose(0, 2, 1), D[p], Bb, w[p])
    sub = Interactions(inter.node[p], inter.N[p], inter.dN[p], inter.cell[p], True)
    one = CellAverage.of(sub.cell, w[p])
    with kernels.use("numba"):
        K1 = bbar_stiffness(sub, sub, kin, x[p], D[p], w[p], one, g.n_dofs, g)
    dofs = sub.dofs()[0]
    assert np.allclose(K1[np.ix_(dofs, dofs)].toarray(), Ke, rtol=1e-12, atol=1e-12 * scale)


@needs_numba
@pytest.mark.parametrize("locking", [False, True])
def test_tangents_that_reuse_an_increments_bands_and_averages_are_unchanged(locking):
    """A Newton increment keeps the points' band order (and the B-bar cell averages) from
    its first tangent (``TangentReuse``): the later tangents, with other D, are bit for bit
    those assembled afresh."""
    from cmpm.assembly import TangentReuse
    from cmpm.locking import CellAverage, bbar_stiffness

    g, kin, pts, x, inter, _, rng = _setup("q4", "plane_strain", shuffle=True, tall=True)
    n = x.shape[0]
    w = pts.volume * kin.weight(x)
    avg = CellAverage.of(inter.cell, w)

    def tangent(D, reuse=None):
        if locking:
            return bbar_stiffness(inter, inter, kin, x, D, w, avg, g.n_dofs, g, reuse)
        return stiffness(inter, kin, x, D, w, g.n_dofs, g, reuse)

    reuse = TangentReuse()
    with kernels.use("numba"):
        for _ in range(3):
            D = rng.normal(size=(n, 4, 4)) + 4 * np.eye(4)
            kept, fresh = tangent(D, reuse), tangent(D)
            assert reuse.bands is not None and (reuse.bbar is not None) == locking
            assert np.array_equal(kept.data, fresh.data)
            assert np.array_equal(kept.indices, fresh.indices)


@needs_numba
def test_the_point_sums_in_parts_equal_numpy_and_do_not_depend_on_the_threads(monkeypatch):
    """The internal force and the B-bar cell sums split into two runs of points (parts
    made small here): the numpy sums to round-off, and the same bits on one thread as on
    two (the parts are fixed by the points, not by the threads)."""
    import numba

    from cmpm import _compiled
    from cmpm.locking import CellAverage, bbar_strain

    monkeypatch.setattr(_compiled, "PART_POINTS", 50)
    g, kin, pts, x, inter, _, rng = _setup("q4", "axisymmetric", shuffle=True)
    n = x.shape[0]
    assert _compiled.sum_parts(n) == 2
    sig = rng.normal(size=(n, 4)) * 100
    w = pts.volume * kin.weight(x)
    avg = CellAverage.of(inter.cell, w)
    rows = rng.normal(size=(n, 4))
    ref = _both(lambda: internal_force(inter, kin, x, sig, w, g.n_nodes))[0]
    ref_b = _both(lambda: bbar_strain(rows, avg))[0]
    threads = numba.get_num_threads()
    outs = []
    try:
        for t in sorted({1, threads}):
            numba.set_num_threads(t)
            with kernels.use("numba"):
                f = internal_force(inter, kin, x, sig, w, g.n_nodes)
                outs.append((f, bbar_strain(rows, avg)))
    finally:
        numba.set_num_threads(threads)
    for f, b in outs:
        assert np.allclose(f, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
        assert np.allclose(b, ref_b, rtol=0, atol=1e-14)
        assert np.array_equal(f, outs[0][0]) and np.array_equal(b, outs[0][1])


@needs_numba
def test_the_bbar_trace_average_kernel_equals_the_numpy_reference():
    """ε̄ and σ̄ of B-bar: each point's trace replaced by its cell's volume-weighted mean
    (cells in any order, one point alone in its cell), the shear and the deviatoric part
    untouched."""
    from cmpm.locking import CellAverage, bbar_strain, bbar_stress

    rng = np.random.default_rng(3)
    n = 500
    cell = rng.integers(0, 40, n)
    cell[0] = 99  # a cell of one point
    avg = CellAverage.of(cell, rng.uniform(0.5, 2.0, n))
    rows = rng.normal(size=(n, 4))
    for fn in (bbar_strain, bbar_stress):
        ref, got = _both(lambda: fn(rows, avg))  # noqa: B023
        assert np.allclose(got, ref, rtol=0, atol=1e-14)
        tr = got[:, :3].sum(axis=1)
        assert np.allclose(tr, avg.mean(rows[:, :3].sum(axis=1)), rtol=0, atol=1e-14)
        assert np.array_equal(got[:, 3], rows[:, 3])
        dev = got[:, :3] - tr[:, None] / 3
        assert np.allclose(dev, rows[:, :3] - rows[:, :3].mean(axis=1, keepdims=True),
                           rtol=0, atol=1e-14)  # fmt: skip
        assert np.isclose(got[0, :3].sum(), rows[0, :3].sum(), rtol=0, atol=1e-14)


@needs_numba
@pytest.mark.parametrize("rows", [1, 7, 8, 9, 40])
def test_row_bands_are_contiguous_balanced_and_a_row_apart(rows):
    """Bands of the parallel scatters: consecutive rows, every band at least one row (so
    that two bands of one parity share no cell node), about equal numbers of points even
    when most points sit in a few rows; one band when there are fewer rows than bands."""
    from cmpm import _compiled

    rng = np.random.default_rng(rows)
    cols, bands = 5, _compiled.BANDS
    weights = np.exp(3 * rng.normal(size=rows))  # uneven rows
    row = rng.choice(rows, size=20000, p=weights / weights.sum())
    cell = row * cols + rng.integers(0, cols, row.size)
    band = _compiled.row_bands(cell, cols, rows, bands)
    if rows < bands:
        assert np.all(band == 0)
        return
    assert band[0] == 0 and band[-1] == bands - 1
    assert set(np.diff(band)) <= {0, 1}  # contiguous, none skipped: each >= one row
    counts = np.bincount(band[row], minlength=bands)
    heavy = np.bincount(row, minlength=rows).max()  # a band cannot split a row
    assert counts.max() <= row.size / bands + heavy


@needs_numba
@pytest.mark.parametrize("rows", [1, 7, 8, 9, 40])
def test_band_order_is_a_stable_sort_of_the_points_by_their_row_band(rows):
    """``band_order`` (counted by cell) groups the points by ``row_bands``'s band of their
    row, each band's points in their own order: numpy's stable argsort by band."""
    from cmpm import _compiled

    rng = np.random.default_rng(10 + rows)
    cols = 6
    weights = np.exp(2 * rng.normal(size=rows))
    row = rng.choice(rows, size=5000, p=weights / weights.sum())
    cell = row * cols + rng.integers(0, cols, row.size)  # shuffled: points not by cell
    order, start = _compiled.band_order(cell, cols, rows)
    band = _compiled.row_bands(cell, cols, rows, _compiled.BANDS)[row]
    np.testing.assert_array_equal(order, np.argsort(band, kind="stable"))
    np.testing.assert_array_equal(start, np.r_[0, np.cumsum(np.bincount(band))])


@needs_numba
def test_kernels_take_wide_node_windows():
    """GIMP points carry 16 slots (padded): the point kernels do not assume a cell's nodes."""
    g, kin, pts, x, inter, du, _ = _setup("q4", "plane_strain", basis="gimp")
    assert inter.node.shape[1] == 16
    ref, got = _both(lambda: kin.strain_at(inter, du, x))
    assert np.allclose(got, ref, rtol=1e-12, atol=1e-15)
    ref, got = _both(lambda: internal_force(inter, kin, x, np.ones((x.shape[0], 4)),
                                            pts.volume, g.n_nodes))  # fmt: skip
    assert np.allclose(got, ref, rtol=1e-12, atol=1e-14)


@needs_numba
@pytest.mark.parametrize("basis", ["standard", "gimp", "bspline"])
def test_the_touched_nodes_kernel_equals_the_numpy_reference(basis):
    """Nodes a point reaches only by round-off are dropped by both paths alike."""
    g, *_, inter, _, _ = _setup("q4", "plane_strain", basis=basis)
    ref, got = _both(lambda: inter.touched_nodes(g.n_nodes))
    assert ref.dtype == got.dtype == bool and np.array_equal(ref, got) and ref.any()
    # hand-made rows: a round-off tail (dropped), a zero point (touches nothing), a node
    # reached by its gradient alone (kept)
    node = np.array([[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10, 11]])
    N = np.array([[1.0, 1e-17, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.0, 0.0]])
    dN = np.zeros((3, 4, 2))
    dN[0, 0] = [1.0, -1.0]
    dN[2, :, 1] = [1.0, -1.0, 0.0, 0.3]
    tail = Interactions(node, N, dN, np.zeros(3, dtype=np.intp))
    ref, got = _both(lambda: tail.touched_nodes(12))
    assert np.array_equal(ref, got)
    assert np.array_equal(np.flatnonzero(got), [0, 8, 9, 11])


def test_the_backend_switch_validates_and_restores(monkeypatch):
    with pytest.raises(kernels.CmpmInputError, match=r"kernels.*numpy"):
        kernels.set_backend("fortran")
    before = kernels.backend()
    with kernels.use("numpy") as name:
        assert name == "numpy" and kernels.compiled() is None
    assert kernels.backend() == before
    monkeypatch.setattr(kernels, "_state", {})
    monkeypatch.setenv("CMPM_KERNELS", "gpu")
    with pytest.raises(kernels.CmpmInputError, match="CMPM_KERNELS"):
        kernels.backend()
    monkeypatch.setenv("CMPM_KERNELS", "numpy")
    assert kernels.backend() == "numpy"
    monkeypatch.setattr(kernels, "numba_available", lambda: False)
    monkeypatch.setattr(kernels, "_state", {})
    monkeypatch.setenv("CMPM_KERNELS", "auto")
    assert kernels.backend() == "numpy"  # auto without numba: the reference
    with pytest.raises(kernels.CmpmInputError, match="not installed"):
        kernels.set_backend("numba")


@needs_numba
@pytest.mark.parametrize("element", ["q4", "q8"])
def test_location_and_cell_functions_equal_the_numpy_reference(element):
    rng = np.random.default_rng(5)
    xs = np.cumsum(np.r_[0.3, rng.uniform(0.2, 1.0, 7)])  # a graded grid
    ys = np.cumsum(np.r_[-1.0, rng.uniform(0.2, 1.0, 5)])
    g = StructuredGrid.from_coordinates(xs, ys, element)
    x = np.column_stack([rng.uniform(xs[0], xs[-1], 500), rng.uniform(ys[0], ys[-1], 500)])
    x[:3] = [[xs[0], ys[0]], [xs[-1], ys[-1]], [xs[2], ys[3]]]  # corners and grid lines
    ref, got = _both(lambda: g.locate(x))
    for name in ("cell", "ex", "ey"):
        assert (getattr(ref, name) == getattr(got, name)).all(), name
    assert np.allclose(got.local, ref.local, rtol=1e-14, atol=1e-14)
    basis = BASES.get("standard")
    ref, got = _both(lambda: basis.interactions(g, x, ref.cell, ref.local))
    assert (ref.node == got.node).all() and got.cell_nodes
    assert np.allclose(got.N, ref.N, rtol=1e-13, atol=1e-15)
    assert np.allclose(got.dN, ref.dN, rtol=1e-13, atol=1e-14)


@needs_numba
def test_location_on_an_evenly_spaced_grid_equals_the_binary_search():
    # the spacing's guess with its correction must land where searchsorted does, on the
    # grid lines themselves (round-off of linspace) and at the far boundaries
    rng = np.random.default_rng(6)
    g = StructuredGrid.rectangle(-0.3, 0.4, 0.1, 0.8, 7, 9)
    on_lines = np.array([[x, y] for x in g.xs for y in g.ys[::2]])
    inside = np.column_stack([rng.uniform(-0.3, 0.4, 400), rng.uniform(0.1, 0.8, 400)])
    below, above = np.nextafter(on_lines, -np.inf), np.nextafter(on_lines, np.inf)
    x = np.vstack([on_lines, inside, below, above])
    x = np.clip(x, [-0.3, 0.1], [0.4, 0.8])
    ref, got = _both(lambda: g.locate(x))
    for name in ("cell", "ex", "ey"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))
    np.testing.assert_allclose(got.local, ref.local, rtol=1e-13, atol=1e-13)


@needs_numba
@pytest.mark.parametrize("graded", [False, True])
def test_the_compiled_outside_check_refuses_the_same_points(graded):
    # the kernel counts the points outside the grid widened by its tolerance in its own
    # pass; the error must name the same points as numpy's check, and a point within the
    # tolerance must be placed in the boundary cell as numpy places it
    from cmpm.grid import PointsOutsideGridError

    xs = np.array([0.0, 0.1, 0.5, 1.0]) if graded else np.linspace(0.0, 1.0, 4)
    g = StructuredGrid.from_coordinates(xs, np.linspace(0.0, 2.0, 3), "q4")
    tol = 1e-10
    just_in, just_out = 0.5 * tol, 2.0 * tol
    ok = np.array([[-just_in, 0.5], [1.0 + just_in, 2.0 + 2 * just_in], [0.3, -2 * just_in]])
    ref, got = _both(lambda: g.locate(ok, tol))
    for name in ("cell", "ex", "ey"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))
    np.testing.assert_array_equal(got.local, ref.local)
    bad = np.vstack([ok, [[-just_out, 0.5], [0.5, np.nan], [0.2, 2.0 + 4 * just_out],
                          [np.inf, 1.0]]])  # fmt: skip
    for backend in ("numpy", "numba"):
        with kernels.use(backend), pytest.raises(PointsOutsideGridError) as err:
            g.locate(bad, tol)
        assert list(err.value.indices) == [3, 4, 5, 6], backend


@pytest.mark.parametrize("element", ["q4", "q8"])
def test_the_cell_pattern_is_the_assembled_pattern_of_all_cells(element):
    """Every cell block lands where a COO assembly of all cells would put it."""
    import scipy.sparse as sp

    from cmpm.assembly import cell_pattern

    g = StructuredGrid.rectangle(0.0, 3.0, 0.0, 2.0, 4, 3, element)
    pat = cell_pattern(g)
    dofs = (2 * g.cells[:, :, None] + np.array([0, 1])).reshape(g.n_cells, -1)
    m = dofs.shape[1]
    rows = np.broadcast_to(dofs[:, :, None], (g.n_cells, m, m)).ravel()
    cols = np.broadcast_to(dofs[:, None, :], (g.n_cells, m, m)).ravel()
    vals = np.random.default_rng(0).normal(size=rows.size)
    ref = sp.coo_matrix((vals, (rows, cols)), shape=(g.n_dofs,) * 2).tocsr()
    ref.sum_duplicates()
    ref.sort_indices()
    assert (pat.indptr == ref.indptr).all() and (pat.indices == ref.indices).all()
    data = np.zeros(pat.indices.size)
    np.add.at(data, pat.slots(np.arange(g.n_cells)).ravel(), vals)
    assert np.allclose(data, ref.data, rtol=1e-14, atol=1e-14)


@needs_numba
@pytest.mark.parametrize("element", ["q4", "q8"])
def test_the_cell_pattern_kernel_equals_the_sort_based_reference(element):
    from cmpm.assembly import cell_pattern

    def build():
        g = StructuredGrid.rectangle(0.0, 3.0, 0.0, 2.0, 5, 3, element)
        return cell_pattern(g)  # a fresh grid: nothing cached

    ref, got = _both(build)
    for name in ("indptr", "indices", "block", "stride", "colour"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))


@needs_numba
def test_the_reduction_map_kernel_equals_the_numpy_reference():
    import scipy.sparse as sp

    from cmpm.solver.linear import _reduction_map

    rng = np.random.default_rng(2)
    K = sp.random(60, 60, density=0.2, random_state=rng, format="csr")
    K.sort_indices()
    free = np.sort(rng.choice(60, 41, replace=False))
    ref, got = _both(lambda: _reduction_map(K, free))
    for a, b in zip(ref, got, strict=True):
        assert (np.asarray(a) == np.asarray(b)).all()
    R = sp.csr_matrix((K.data[got[0]], got[2], got[1]), shape=(41, 41))
    assert abs(R - K[free][:, free]).max() == 0.0


@needs_numba
@pytest.mark.parametrize("basis", ["gimp", "cpdi", "bspline"])
@pytest.mark.parametrize("kin_name", ["plane_strain", "axisymmetric"])
def test_window_stiffness_equals_the_triplet_assembly(basis, kin_name):
    """Wide bases go through the node-window pattern when numba is in use; the matrix is
    the reference triplet (COO) assembly, explicit zeros aside."""
    g = StructuredGrid.rectangle(0.5, 4.5, 0.0, 3.0, 8, 6, "q4")
    kin = get_kinematics(kin_name)
    pts = MaterialPoints.fill(g, kin, region=(0.5, 3.5, 0.0, 2.5), per_cell=2)
    loc = g.locate(pts.position)
    b = BASES.get(basis)
    inter = b.interactions(g, pts.position, loc.cell, loc.local, b.geometry(pts))
    rng = np.random.default_rng(0)
    D = rng.normal(size=(pts.n, 4, 4)) + 4 * np.eye(4)
    w = pts.volume * kin.weight(pts.position)
    ref, got = _both(lambda: stiffness(inter, kin, pts.position, D, w, g.n_dofs, g))
    assert got.nnz > ref.nnz  # the window pattern (with zeros), not the COO result
    assert abs(ref - got).max() <= 1e-13 * abs(ref).max()


@needs_numba
def test_window_stiffness_falls_back_when_nodes_lie_beyond_the_window():
    from cmpm.basis.base import Interactions

    g = StructuredGrid.rectangle(0.0, 10.0, 0.0, 1.0, 10, 1, "q4")
    kin = get_kinematics("plane_strain")
    node = np.array([[0, 9, 1, 2]])  # nodes 0 and 9: nine lattice steps apart
    rng = np.random.default_rng(1)
    inter = Interactions(node, rng.uniform(size=(1, 4)), rng.normal(size=(1, 4, 2)),
                         np.array([0]))  # fmt: skip
    x, D, w = np.array([[0.5, 0.5]]), np.eye(4), np.ones(1)
    ref, got = _both(lambda: stiffness(inter, kin, x, D, w, g.n_dofs, g))
    assert abs(ref - got).max() <= 1e-14 and got[0, 18] != 0.0


@needs_numba
@pytest.mark.parametrize("H", [0.0, 300.0])
def test_von_mises_kernel_equals_the_numpy_return(H):
    from cmpm.materials import VonMises

    rng = np.random.default_rng(4)
    mat = VonMises(1e4, 0.3, 20.0, H)
    n = 2000
    stress = rng.normal(size=(n, 4)) * 10
    dstrain = rng.normal(size=(n, 4)) * 2e-3  # most points yield, some stay elastic
    state = {"eps_p": rng.normal(size=(n, 4)) * 1e-3, "eps_q": rng.uniform(0, 1e-2, n)}
    ref, got = _both(lambda: mat.update(stress, dstrain, state))
    plastic = ref[1]["eps_q"] > state["eps_q"]
    assert 0.2 < plastic.mean() < 0.98
    assert np.allclose(got[0], ref[0], rtol=1e-12, atol=1e-11)
    for k in ("eps_p", "eps_q"):
        assert np.allclose(got[1][k], ref[1][k], rtol=1e-12, atol=1e-15)
    assert np.allclose(got[2], ref[2], rtol=1e-11, atol=1e-8)


def _principal_models():
    from cmpm.materials import DruckerPrager, MohrCoulomb, Tresca

    soft = {"c": 2.0, "phi": 20.0, "psi": 0.0, "start": 0.0, "end": 0.02}
    return {
        "tresca": Tresca(1e4, 0.3, su=20.0),
        "mc": MohrCoulomb(1e4, 0.3, c=10.0, phi=30.0, psi=10.0),
        "mc-assoc": MohrCoulomb(1e4, 0.3, c=5.0, phi=25.0, psi=25.0),
        "mc-cohesionless": MohrCoulomb(1e4, 0.3, c=0.0, phi=35.0, psi=5.0),
        "mc-softening": MohrCoulomb(1e4, 0.3, c=10.0, phi=30.0, psi=10.0, softening=soft),
        "mc-cutoff": MohrCoulomb(1e4, 0.3, c=10.0, phi=30.0, psi=10.0, tension_cutoff=5.0),
        "mc-cutoff-softening": MohrCoulomb(
            1e4,
            0.3,
            c=10.0,
            phi=30.0,
            psi=10.0,
            tension_cutoff=2.0,
            softening={**soft, "c": 4.0, "phi": 25.0},
        ),
        "dp-outer": DruckerPrager(1e4, 0.3, c=10.0, phi=30.0, psi=10.0, match="outer"),
        "dp-plane-strain": DruckerPrager(1e4, 0.3, c=10.0, phi=30.0, psi=30.0),
    }


@needs_numba
@pytest.mark.parametrize("name", list(_principal_models()))
def test_principal_return_kernel_equals_the_numpy_return(name):
    """Random states reach every return region (plane, both edges, apex, the cut-off
    planes): the compiled update equals the numpy one to round-off, NaN for NaN."""
    from cmpm.materials import principal

    mat = _principal_models()[name]
    rng = np.random.default_rng(11)
    n = 4000
    stress = rng.normal(size=(n, 4)) * 20 - np.array([30.0, 30.0, 30.0, 0.0])
    stress[:200] = rng.uniform(20, 60, (200, 1)) * [1.0, 1.0, 1.0, 0.0]  # beyond the apex
    dstrain = rng.normal(size=(n, 4)) * 3e-3
    state = {"eps_p": rng.normal(size=(n, 4)) * 1e-3, "eps_q": rng.uniform(0, 3e-2, n)}
    ref, got = _both(lambda: mat.update(stress, dstrain, state))
    vals = np.sort(principal.decompose(ref[0])[0], axis=1)
    scale = np.abs(vals).max()
    plastic = np.abs(ref[1]["eps_p"] - state["eps_p"]).max(axis=1) > 0
    double = plastic & ((vals[:, 1] - vals[:, 0] < 1e-9 * scale) |
                        (vals[:, 2] - vals[:, 1] < 1e-9 * scale))  # fmt: skip
    assert 0.3 < plastic.mean() < 0.98 and double.sum() > 50  # planes and edges/apex met
    if getattr(mat, "tension_cutoff", None) is not None:  # and the cut-off planes
        assert np.sum(np.abs(vals[:, 2] - mat.tension_cutoff) < 1e-9 * scale) > 50
    assert np.array_equal(np.isnan(got[0]), np.isnan(ref[0]))
    assert np.allclose(got[0], ref[0], rtol=0, atol=1e-12 * scale, equal_nan=True)
    for k in ("eps_p", "eps_q"):
        assert np.allclose(got[1][k], ref[1][k], rtol=0, atol=1e-14)
    assert np.allclose(got[2], ref[2], rtol=0, atol=1e-12 * 1e4, equal_nan=True)


@needs_numba
@pytest.mark.parametrize("name", list(_principal_models()))
def test_principal_kernel_tells_elastic_from_plastic_at_the_surface_as_numpy(name):
    """Trial stresses a tenth of the return tolerance inside and outside the numpy
    reference's elastic limit (found by bisection along rays from a hydrostatic state,
    softening strains included): the compiled kernel's early elastic test gives the same
    answer at every point, and exactly the predictor and the elastic D inside."""
    mat = _principal_models()[name]
    rng = np.random.default_rng(5)
    n = 400
    start = np.array([-10.0, -10.0, -10.0, 0.0])
    ray = rng.normal(size=(n, 4)) * 20
    state = {"eps_p": rng.normal(size=(n, 4)) * 1e-3, "eps_q": rng.uniform(0, 3e-2, n)}
    De = mat.elastic_tangent()

    def update(lam, backend):
        with kernels.use(backend):
            out = mat.update(start + lam[:, None] * ray, np.zeros((lam.size, 4)), state)
        return np.any(out[2] != De, axis=(1, 2)), out

    exits = update(np.full(n, 50.0), "numpy")[0]  # rays that leave the surface
    ray, state = ray[exits], {k: v[exits] for k, v in state.items()}
    n = int(exits.sum())
    assert n > 200
    lo, hi = np.zeros(n), np.full(n, 50.0)
    for _ in range(200):  # to adjacent doubles
        mid = 0.5 * (lo + hi)
        out = update(mid, "numpy")[0]
        hi, lo = np.where(out, mid, hi), np.where(out, lo, mid)
    for lam, expect in ((lo * (1 - 1e-13), False), (hi * (1 + 1e-13), True)):
        ref_plastic, ref = update(lam, "numpy")
        got_plastic, got = update(lam, "numba")
        assert np.all(ref_plastic == expect)
        assert np.array_equal(got_plastic, ref_plastic)
    ref, got = update(lo * (1 - 1e-13), "numpy")[1], update(lo * (1 - 1e-13), "numba")[1]
    for a, b in zip(
        (ref[0], *ref[1].values(), ref[2]), (got[0], *got[1].values(), got[2]), strict=True
    ):
        assert np.array_equal(a, b)


@needs_numba
@pytest.mark.parametrize("renormalise", [True, False])
def test_gimp_functions_kernel_equals_the_numpy_reference(renormalise):
    from cmpm.basis.gimp import GIMP

    g = StructuredGrid.rectangle(0.0, 3.0, -1.0, 1.0, 6, 4, "q4")
    kin = get_kinematics("plane_strain")
    pts = MaterialPoints.fill(g, kin, per_cell=3)  # points next to every boundary
    rng = np.random.default_rng(7)
    x = np.clip(pts.position + rng.uniform(-0.1, 0.1, pts.position.shape), [0, -1], [3, 1])
    dom = pts.domain * rng.uniform(0.5, 1.0, (pts.n, 1, 1))
    loc = g.locate(x)
    basis = GIMP(renormalise=renormalise)
    ref, got = _both(lambda: basis.interactions(g, x, loc.cell, loc.local, dom))
    assert (ref.node == got.node).all() and (ref.cell == got.cell).all()
    assert np.allclose(got.N, ref.N, rtol=1e-13, atol=1e-15)
    assert np.allclose(got.dN, ref.dN, rtol=1e-12, atol=1e-12)


def _finite_system(element, kin_name, basis, material, prestress=None):
    """A finite-strain increment system on the points of :func:`_setup` (and its rng)."""
    from cmpm import PrescribedDisplacement, Problem, Settings
    from cmpm.solver.finite import FiniteIncrementSystem
    from cmpm.solver.quasistatic import RunState
    from cmpm.solver.step import Method, begin_step

    g, kin, pts, _, _, _, rng = _setup(element, kin_name, basis)
    if prestress is not None:
        pts.stress[:] = prestress
    prob = Problem(g, pts, kin, material, [PrescribedDisplacement(g.nodes_on("bottom"), 1)])
    method = Method.prepare(prob, Settings("knon", basis=basis, strain="finite"))
    st = RunState.initial(prob)
    setup = begin_step(prob, prob.all_stages[0], method, st.points, [], [], 1)
    system = FiniteIncrementSystem(
        g, kin, method, st.points, setup.basis, setup.basis, np.zeros(g.n_dofs)
    )
    return system, rng


@needs_numba
@pytest.mark.parametrize("kin_name", ["plane_strain", "axisymmetric"])
@pytest.mark.parametrize("element", ["q4", "q8"])
def test_finite_strain_tangent_kernel_equals_numpy(element, kin_name):
    """The compiled Gᵀ a G V0 scatter of the finite-strain tangent against the numpy
    blocks, at a plastic trial state with 5-10 % strains and a prestress."""
    from cmpm.materials import VonMises

    system, rng = _finite_system(
        element, kin_name, "standard", VonMises(2500.0, 0.3, 5.0), [-3.0, -5.0, -4.0, 1.0]
    )
    trial = system.evaluate(rng.normal(size=system.grid.n_dofs) * 0.02)
    assert np.any(trial.state["eps_q"] > 0)
    ref, got = _both(lambda: system.tangent(trial).toarray())
    assert np.allclose(got, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


@needs_numba
@pytest.mark.parametrize("kin_name", ["plane_strain", "axisymmetric"])
@pytest.mark.parametrize("basis", ["standard", "gimp"])
def test_finite_strain_internal_force_kernel_equals_numpy(basis, kin_name):
    from cmpm import LinearElastic

    system, rng = _finite_system("q4", kin_name, basis, LinearElastic(2500.0, 0.3))
    u = rng.normal(size=system.grid.n_dofs) * 0.02
    ref, got = _both(lambda: system.evaluate(u).f_int)
    assert np.allclose(got, ref, rtol=0, atol=1e-11 * np.abs(ref).max())


@needs_numba
def test_the_elastic_update_kernel_equals_the_numpy_reference():
    from cmpm.materials import LinearElastic

    rng = np.random.default_rng(7)
    mat = LinearElastic(2.5e4, 0.3)
    stress, dstrain = rng.normal(size=(1000, 4)) * 10, rng.normal(size=(1000, 4)) * 1e-3
    ref, got = _both(lambda: mat.update(stress, dstrain, {}))
    np.testing.assert_allclose(got[0], ref[0], rtol=1e-14, atol=1e-12)
    assert not np.shares_memory(got[0], stress)
    empty = mat.update(np.zeros((0, 4)), np.zeros((0, 4)), {})[0]
    assert empty.shape == (0, 4)


@needs_numba
@pytest.mark.parametrize("n", [1, 3, 57])
def test_the_upper_triangle_product_kernel_equals_scipy(n):
    """``SymmetricUpper @ u`` compiled (one pass over the triangle, fixed row blocks) is
    U u + Uᵀ u − d u, for fewer rows than blocks too, with int32 and int64 indices."""
    import scipy.sparse as sp

    from cmpm.solver.linear import SymmetricUpper

    rng = np.random.default_rng(n)
    R = sp.random(n, n, density=0.2, random_state=rng) + sp.eye(n)
    U = sp.csr_matrix(sp.triu(R + R.T))
    U.sort_indices()
    u = rng.normal(size=n)
    for dtype in (np.int32, np.int64):
        U.indices, U.indptr = U.indices.astype(dtype), U.indptr.astype(dtype)
        ref, got = _both(lambda: SymmetricUpper(U) @ u)
        full = (U + sp.triu(U, 1).T) @ u
        assert np.allclose(ref, full, rtol=1e-14, atol=1e-14)
        assert np.allclose(got, ref, rtol=1e-13, atol=1e-14 * abs(ref).max())


@needs_numba
@pytest.mark.parametrize("shape", [(1, 1), (40, 57), (300, 300)])
def test_the_parallel_csr_product_equals_scipy(shape):
    """``linear.matvec``: a CSR matrix's rows in parallel equal scipy's product to the bit
    (empty rows, unsorted and duplicate entries, int32 and int64 indices); a matrix of
    another format, a block of vectors and a vector of the wrong length go to scipy."""
    import scipy.sparse as sp

    from cmpm.solver.linear import matvec

    rng = np.random.default_rng(shape[1])
    m = shape[0] * shape[1] // 10 + 1
    rows = np.sort(rng.integers(0, shape[0], m))  # some rows empty
    cols = rng.integers(0, shape[1], m)  # unsorted within a row, some repeated
    indptr = np.r_[0, np.cumsum(np.bincount(rows, minlength=shape[0]))]
    K = sp.csr_matrix((rng.normal(size=m), cols, indptr), shape=shape)
    u = rng.normal(size=shape[1])
    ref = K.toarray() @ u
    for dtype in (np.int32, np.int64):
        K.indices, K.indptr = K.indices.astype(dtype), K.indptr.astype(dtype)
        for fmt in (K, K.tocsc()):
            with kernels.use("numba"):
                got = matvec(fmt, u)
            assert np.allclose(got, ref, rtol=1e-13, atol=1e-14)
        with kernels.use("numba"):  # each row summed in its entries' order, as scipy's
            assert np.array_equal(matvec(K, u), K @ u)
    with kernels.use("numba"):
        block = matvec(K, np.stack([u, 2 * u], axis=1))
    assert np.allclose(block, np.stack([ref, 2 * ref], axis=1), rtol=1e-13, atol=1e-14)
    with kernels.use("numba"), pytest.raises(ValueError):  # the wrong length: scipy refuses
        matvec(K, np.ones(shape[1] + 1))


@needs_numba
def test_the_upper_pattern_kernel_equals_the_numpy_reference():
    """The upper triangle of a CSR pattern (rows with and without entries left of the
    diagonal, an empty row, a row without its diagonal) is numpy's, entry for entry."""
    import scipy.sparse as sp

    from cmpm.solver.linear import _upper_of

    rng = np.random.default_rng(3)
    A = sp.random(40, 40, density=0.15, random_state=rng, format="lil")
    A[5, :] = 0.0
    A = sp.csr_matrix(A)
    A.eliminate_zeros()
    A.sort_indices()
    for dtype in (np.int32, np.int64):
        ptr, idx = A.indptr.astype(dtype), A.indices.astype(dtype)
        ref, got = _both(lambda ptr=ptr, idx=idx: _upper_of(ptr, idx))
        for a, b in zip(ref, got, strict=True):
            assert a.dtype == b.dtype and np.array_equal(a, b)
        assert got[0][6] == got[0][5]  # the empty row


@needs_numba
def test_the_parallel_gather_is_fancy_indexing():
    """``linear._take`` (the reduced matrices' values from K's) is ``data[index]``, and
    ``linear._place`` is ``out[dst] = data[src]``."""
    from cmpm.solver.linear import _place, _take

    rng = np.random.default_rng(5)
    data = rng.normal(size=1000)
    for dtype in (np.int32, np.int64):
        index = rng.integers(0, data.size, 777).astype(dtype)
        ref, got = _both(lambda index=index: _take(data, index))
        assert np.array_equal(ref, got) and np.array_equal(got, data[index])
    assert _take(data, np.zeros(0, dtype=np.int64)).size == 0
    dst = rng.permutation(data.size)[:300]
    src = rng.integers(0, data.size, 300)
    ref, got = _both(lambda: _place(np.zeros(data.size), dst, data, src))
    expect = np.zeros(data.size)
    expect[dst] = data[src]
    assert np.array_equal(ref, expect) and np.array_equal(got, expect)
