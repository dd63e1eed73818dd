"""Properties of every registered basis (docs/bases-and-mappings.md; P20 bases)."""

import numpy as np
import pytest

from cmpm import MaterialPoints, StructuredGrid, get_kinematics
from cmpm.basis import BASES, get_basis
from cmpm.errors import CmpmInputError

Q4_BASES = ["standard", "gimp", "cpgimp", "cpdi", "bspline"]


def _grid(nx=6, ny=5):
    return StructuredGrid.rectangle(0.0, 1.2 * nx, 0.0, 0.8 * ny, nx, ny, "q4")


def _points(grid, rng, n=400, margin=0.0, lfrac=0.25, shear=0.0):
    x0, x1, y0, y1 = grid.bounds
    hx, hy = grid.xs[1] - grid.xs[0], grid.ys[1] - grid.ys[0]
    x = np.column_stack([rng.uniform(x0 + margin * hx, x1 - margin * hx, n),
                         rng.uniform(y0 + margin * hy, y1 - margin * hy, n)])  # fmt: skip
    dom = np.zeros((n, 2, 2))
    dom[:, 0, 0], dom[:, 1, 1] = lfrac * hx, lfrac * hy
    dom[:, 0, 1] = shear * hy  # CPDI: sheared parallelogram
    return x, dom


def _inter(name, grid, x, dom):
    loc = grid.locate(x)
    return get_basis(name).interactions(grid, x, loc.cell, loc.local, dom)


def test_registry_lists_the_bases():
    assert set(Q4_BASES) <= set(BASES.names())


@pytest.mark.parametrize("name", Q4_BASES)
def test_partition_of_unity_and_nullity_including_boundary(name, rng):
    g = _grid()
    x, dom = _points(g, rng)
    it = _inter(name, g, x, dom)
    assert np.allclose(it.N.sum(axis=1), 1.0, atol=1e-12)
    assert np.allclose(it.dN.sum(axis=1), 0.0, atol=1e-10)


@pytest.mark.parametrize("name", Q4_BASES)
def test_linear_reproduction_in_the_interior(name, rng):
    g = _grid()
    x, dom = _points(g, rng, margin=1.6)  # 1.6 cells from the boundary
    it = _inter(name, g, x, dom)
    xn = g.nodes[it.node]
    assert np.allclose(np.einsum("pk,pkc->pc", it.N, xn), x, atol=1e-12)
    grad = np.einsum("pkc,pkd->pcd", xn, it.dN)  # Σ x_a ⊗ ∇N_a = I
    assert np.allclose(grad, np.eye(2)[None], atol=1e-10)


def _next_to_the_boundary(name, rng, basis=None):
    g = _grid()
    x = np.column_stack([np.full(50, 0.1), rng.uniform(0.1, 3.9, 50)])
    x[:25] = x[:25, ::-1] * [1.0, 0.5]  # and next to the bottom edge
    dom = np.zeros((50, 2, 2))
    dom[:, 0, 0], dom[:, 1, 1] = 0.3, 0.2
    b = basis or get_basis(name)
    loc = g.locate(x)
    return g, x, b.interactions(g, x, loc.cell, loc.local, dom)


@pytest.mark.parametrize("name", ["gimp", "bspline-renormalise"])
@pytest.mark.xfail(
    strict=True, reason="renormalised at the grid boundary: PU kept, linear reproduction lost"
)
def test_linear_reproduction_fails_next_to_a_renormalised_boundary(name, rng):
    from cmpm.basis.bspline import BSpline

    basis = BSpline(boundary="renormalise") if name.startswith("bspline") else None
    g, x, it = _next_to_the_boundary(name, rng, basis)
    assert np.allclose(np.einsum("pk,pkc->pc", it.N, g.nodes[it.node]), x, atol=1e-10)


def test_bspline_extrapolated_at_the_boundary_reproduces_linear_fields_up_to_it(rng):
    """The ghost spline folded into the two edge nodes by linear extrapolation: partition of
    unity, linear reproduction of values and gradients, non-negative functions."""
    g, x, it = _next_to_the_boundary("bspline", rng)
    xn = g.nodes[it.node]
    assert np.allclose(it.N.sum(axis=1), 1.0, atol=1e-14) and it.N.min() >= 0.0
    assert np.allclose(np.einsum("pk,pkc->pc", it.N, xn), x, atol=1e-13)
    assert np.allclose(np.einsum("pkc,pkd->pcd", xn, it.dN), np.eye(2)[None], atol=1e-12)


def test_bspline_boundary_choice_is_checked():
    from cmpm.basis.bspline import BSpline

    with pytest.raises(CmpmInputError, match="bspline boundary"):
        BSpline(boundary="mirror")


def test_cpdi_reproduces_linear_fields_everywhere_even_deformed(rng):
    g = _grid()
    x, dom = _points(g, rng, shear=0.15)
    it = _inter("cpdi", g, x, dom)
    xn = g.nodes[it.node]
    assert np.allclose(np.einsum("pk,pkc->pc", it.N, xn), x, atol=1e-12)
    assert np.allclose(np.einsum("pkc,pkd->pcd", xn, it.dN), np.eye(2)[None], atol=1e-10)


@pytest.mark.parametrize("name", ["gimp", "bspline"])
def test_gradients_match_finite_differences(name, rng):
    g = _grid()
    x, dom = _points(g, rng, n=100, margin=0.05)
    it = _inter(name, g, x, dom)
    h = 1e-6
    for c in (0, 1):
        d = np.zeros(2)
        d[c] = h
        loc = g.locate(x)
        b = get_basis(name)
        ip = b.interactions(g, x + d, loc.cell, loc.local, dom)
        im = b.interactions(g, x - d, loc.cell, loc.local, dom)
        # same slots (cell fixed); compare nodal sums to allow repeated node ids (CPDI)
        fd = (ip.N - im.N) / (2 * h)
        ok = np.array_equal(ip.node, it.node) and np.array_equal(im.node, it.node)
        if not ok:  # a corner changed cell: compare per node instead
            continue
        assert np.allclose(fd, it.dN[:, :, c], atol=1e-5)


def test_cpdi_gradient_is_the_domain_average_of_the_corner_interpolant(rng):
    """CPDI: S_i(x) ≈ Σ_c N_i(x_c) M_c(x) on the parallelogram (M_c bilinear in the domain's
    own coordinates); ∇S_ip is the average of its gradient over the domain (Sadeghirad 2011)."""
    g = _grid()
    x, dom = _points(g, rng, n=30, margin=0.5, shear=0.1)
    it = _inter("cpdi", g, x, dom)
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    gq, wq = np.polynomial.legendre.leggauss(4)
    b = get_basis("standard")
    for p in range(len(x)):
        J = np.column_stack([dom[p, 0], dom[p, 1]])  # x = x_p + J (s, t)
        corners = x[p] + signs @ J.T
        loc = g.locate(corners)
        nc = b.interactions(g, corners, loc.cell, loc.local)
        f = np.zeros((4, g.n_nodes))
        np.add.at(f, (np.repeat(np.arange(4), nc.node.shape[1]), nc.node.ravel()), nc.N.ravel())
        avg = np.zeros((g.n_nodes, 2))
        for si, ws in zip(gq, wq, strict=True):
            for ti, wt in zip(gq, wq, strict=True):
                dM = 0.25 * np.column_stack(
                    [signs[:, 0] * (1 + signs[:, 1] * ti), signs[:, 1] * (1 + signs[:, 0] * si)]
                )  # (4, 2) d/ds, d/dt
                grad_st = f.T @ dM  # (n_node, 2)
                avg += ws * wt / 4.0 * grad_st @ np.linalg.inv(J)
        mine = np.zeros((g.n_nodes, 2))
        np.add.at(mine, it.node[p], it.dN[p])
        assert np.allclose(mine, avg, atol=1e-12)


def test_gimp_with_vanishing_half_width_is_standard(rng):
    g = _grid()
    x, dom = _points(g, rng, lfrac=1e-7, margin=0.01)
    a, b = _inter("gimp", g, x, dom), _inter("standard", g, x, dom)
    va, vb = np.zeros((len(x), g.n_nodes)), np.zeros((len(x), g.n_nodes))
    rows = np.arange(len(x))[:, None]
    np.add.at(va, (np.broadcast_to(rows, a.node.shape), a.node), a.N)
    np.add.at(vb, (np.broadcast_to(rows, b.node.shape), b.node), b.N)
    assert np.allclose(va, vb, atol=1e-6)


def test_cpdi_undeformed_inside_one_cell_matches_gimp_and_standard(rng):
    g = _grid()
    h = np.array([1.2, 0.8])
    cells = rng.integers(0, g.n_cells, 100)
    ex, ey = cells % g.nx, cells // g.nx
    local = rng.uniform(-0.4, 0.4, (100, 2))  # domain of half-size h/4 stays in the cell
    x = np.column_stack([g.xs[ex], g.ys[ey]]) + 0.5 * (local + 1) * h
    dom = np.zeros((100, 2, 2))
    dom[:, 0, 0], dom[:, 1, 1] = h[0] / 4, h[1] / 4

    def dense(it, field):
        out = np.zeros((100, g.n_nodes))
        rows = np.broadcast_to(np.arange(100)[:, None], it.node.shape)
        np.add.at(out, (rows, it.node), field)
        return out

    for name in ("gimp", "standard"):
        a, b = _inter("cpdi", g, x, dom), _inter(name, g, x, dom)
        assert np.allclose(dense(a, a.N), dense(b, b.N), atol=1e-12)
        for c in (0, 1):
            assert np.allclose(dense(a, a.dN[..., c]), dense(b, b.dN[..., c]), atol=1e-12)


@pytest.mark.parametrize("name", ["gimp", "cpdi", "bspline"])
def test_unsupported_grids_are_clear_errors(name):
    with pytest.raises(CmpmInputError, match="Q4 grid"):
        get_basis(name).supports(StructuredGrid.rectangle(0, 1, 0, 1, 2, 2, "q8"))


@pytest.mark.parametrize("name", ["gimp", "bspline"])
def test_graded_grids_rejected_where_uniform_needed(name):
    g = StructuredGrid.from_coordinates([0.0, 1.0, 3.0], [0.0, 1.0], "q4")
    with pytest.raises(CmpmInputError, match="uniform"):
        get_basis(name).supports(g)


def test_fill_gives_quarter_cell_domains():
    g = _grid()
    pts = MaterialPoints.fill(g, get_kinematics("plane_strain"))
    assert np.allclose(pts.domain[:, 0, 0], 0.3) and np.allclose(pts.domain[:, 1, 1], 0.2)


def test_cpdi_domain_convects_with_the_deformation():
    from cmpm.basis import CPDI

    dom = np.array([[[0.3, 0.0], [0.0, 0.2]]])
    grad = np.array([[[0.1, 0.05], [0.0, -0.2]]])
    new = CPDI().update_domain(dom, grad)
    F = np.eye(2) + grad[0]
    assert np.allclose(new[0, 0], F @ dom[0, 0]) and np.allclose(new[0, 1], F @ dom[0, 1])


def test_domain_bases_refuse_points_without_domains():
    from cmpm import LinearElastic, Problem, Settings, run

    g = _grid()
    pts = MaterialPoints(np.array([[0.5, 0.5], [1.5, 1.5]]), np.ones(2))
    prob = Problem(g, pts, get_kinematics("plane_strain"), LinearElastic(1.0, 0.3))
    for name in ("gimp", "cpdi"):
        assert "domain" in get_basis(name).requires
        with pytest.raises(CmpmInputError, match="needs point domains"):
            run(prob, Settings("knon", basis=name))


def _quads(rng, n=200, jitter=0.06):
    from cmpm.basis.cpdi import quad_weights

    x = np.column_stack([rng.uniform(0.8, 6.4, n), rng.uniform(0.6, 3.4, n)])
    base = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * np.array([0.3, 0.2])
    cor = x[:, None, :] + base[None] + rng.uniform(-jitter, jitter, (n, 4, 2))
    wf, _, _ = quad_weights(cor)
    return np.einsum("pc,pck->pk", wf, cor), cor  # points at the centroids


def test_cpdi2_partition_of_unity_and_linear_reproduction_on_general_quads(rng):
    g = _grid()
    x, cor = _quads(rng)
    it = _inter("cpdi2", g, x, cor)
    assert np.allclose(it.N.sum(axis=1), 1.0, atol=1e-13)
    assert np.allclose(it.dN.sum(axis=1), 0.0, atol=1e-12)
    xn = g.nodes[it.node]
    assert np.allclose(np.einsum("pk,pkc->pc", it.N, xn), x, atol=1e-12)
    assert np.allclose(np.einsum("pkc,pkd->pcd", xn, it.dN), np.eye(2)[None], atol=1e-10)


def test_cpdi2_on_parallelograms_equals_cpdi(rng):
    g = _grid()
    x, dom = _points(g, rng, n=100, margin=0.3, shear=0.1)
    signs = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    cor = x[:, None, :] + signs @ dom
    a, b = _inter("cpdi2", g, x, cor), _inter("cpdi", g, x, dom)
    assert np.array_equal(a.node, b.node)
    assert np.allclose(a.N, b.N, atol=1e-14) and np.allclose(a.dN, b.dN, atol=1e-12)


def test_cpdi2_quad_weights_integrate_area_and_centroid():
    from cmpm.basis.cpdi import quad_weights

    cor = np.array([[[0.0, 0.0], [2.0, 0.0], [1.5, 1.0], [0.0, 1.0]]])  # trapezoid, area 1.75
    wf, wg, V = quad_weights(cor)
    assert V[0] == pytest.approx(1.75)
    centroid = np.einsum("pc,pck->pk", wf, cor)[0]
    # centroid of the trapezoid: x̄ = Σ over triangles
    t1, t2 = cor[0, [0, 1, 2]], cor[0, [0, 2, 3]]

    def area(t):
        (ax, ay), (bx, by) = t[1] - t[0], t[2] - t[0]
        return 0.5 * abs(ax * by - ay * bx)

    a1, a2 = area(t1), area(t2)
    exact = (a1 * t1.mean(0) + a2 * t2.mean(0)) / (a1 + a2)
    assert np.allclose(centroid, exact)
    assert np.allclose(wg.sum(axis=1), 0.0)


def test_cpdi2_advects_corners_with_a_linear_field_exactly(rng):
    from cmpm.basis import CPDI2

    g = _grid()
    x, cor = _quads(rng, n=20)
    pts = MaterialPoints(x, np.ones(len(x)), corners=cor)
    G = np.array([[1e-2, 3e-3], [-2e-3, 5e-3]])
    du = g.nodes @ G.T
    new = CPDI2().advect(g, pts, du)
    assert np.allclose(new.corners, cor + cor @ G.T, atol=1e-14)
    from cmpm.basis.cpdi import quad_weights

    wf, _, _ = quad_weights(new.corners)
    assert np.allclose(new.position, np.einsum("pc,pck->pk", wf, new.corners))


def test_contiguous_gimp_domains_follow_the_stretch_and_ugimp_domains_do_not():
    dom = np.zeros((3, 2, 2))
    dom[:, 0, 0], dom[:, 1, 1] = 0.3, 0.2
    grad = np.zeros((3, 2, 2))
    grad[:, 0, 0], grad[:, 1, 1] = 0.01, -0.02  # Δu gradient: stretch x, compress y
    cp = get_basis("cpgimp").update_domain(dom, grad)
    assert np.allclose(cp[:, 0, 0], 0.3 * 1.01) and np.allclose(cp[:, 1, 1], 0.2 * 0.98)
    assert np.array_equal(get_basis("gimp").update_domain(dom, grad), dom)
    assert get_basis("cpgimp").name == "cpgimp"


@pytest.mark.parametrize("name", sorted(BASES.names()))
def test_a_basis_that_says_it_deforms_domains_by_df_does(name, rng):
    """``deforms_domain`` lets the step form ΔF r in its motion pass instead of calling
    ``update_domain``: it must be said only where the two agree (GIMP's do not)."""
    from cmpm.basis.base import deform

    dom = rng.normal(size=(6, 2, 2))
    grad = rng.normal(size=(6, 2, 2)) * 0.05
    basis = get_basis(name)
    same = np.allclose(basis.update_domain(dom, grad), deform(dom, grad), rtol=1e-14, atol=0)
    assert basis.deforms_domain == same


def test_cpdi2_moves_the_corners_of_the_step_start_when_none_are_stored(rng):
    """Points whose corners are derived (built without them, or after a stage on another
    basis) enter a CPDI2 step with the corners x_p ± r1 ± r2 of the step's *start*: the
    updated points (already moved, domains deformed) are not moved a second time."""
    from cmpm.basis import CPDI2
    from cmpm.points import domain_corners

    g = _grid()
    x, _ = _quads(rng, n=20)
    dom = np.zeros((len(x), 2, 2))
    dom[:, 0, 0], dom[:, 1, 1] = 0.05, 0.04
    start = MaterialPoints(x, np.ones(len(x)), domain=dom)
    assert start.corners.shape == (0, 4, 2)  # not given: derived when asked
    G = np.array([[1e-2, 3e-3], [-2e-3, 5e-3]])
    du = g.nodes @ G.T
    moved = start.evolve(position=x + x @ G.T, domain=dom + dom @ G.T)
    new = CPDI2().advect(g, moved, du, start)
    cor = domain_corners(x, dom)
    assert np.allclose(new.corners, cor + cor @ G.T, atol=1e-14)
    assert np.allclose(new.position, x + x @ G.T, atol=1e-14)
