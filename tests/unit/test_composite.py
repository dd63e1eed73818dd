"""Properties of the CMPM composite functions (docs/recovery.md)."""

import numpy as np
import pytest

from cmpm import StructuredGrid
from cmpm.errors import CmpmInputError
from cmpm.grid import Location
from cmpm.recovery import get_recovery
from cmpm.recovery.composite import lagrange_1d, q4_extents

GRIDS = [(1, 1), (2, 3), (3, 1), (1, 4), (5, 4), (2, 2)]


def _grid(nx, ny, element):
    # non-square cells, graded in x
    xs = np.cumsum(np.r_[0.3, np.linspace(0.8, 1.2, nx)])
    ys = np.linspace(-1.0, 0.7 * ny - 1.0, ny + 1)
    return StructuredGrid.from_coordinates(xs, ys, element)


def _uniform(nx, ny, element):
    # uniform, non-square cells: the structured grids of docs/recovery.md
    return StructuredGrid.rectangle(0.2, 0.2 + 1.3 * nx, -1.0, -1.0 + 0.7 * ny, nx, ny, element)


def _random(grid, rng, n=300):
    x0, x1, y0, y1 = grid.bounds
    x = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])
    return x, grid.locate(x)


def _composite(grid, x, loc, layers=1, variant="lagrange", known=None):
    rec = (
        get_recovery("cmpm", layers=layers, variant=variant)
        if grid.element.name == "q4"
        else get_recovery("cmpm")
    )
    known = np.ones(grid.n_nodes, bool) if known is None else known
    return rec.interactions(grid, None, x, loc, known)


def _nodal_values(inter, n_nodes):
    """(n, n_nodes) value of every node's composite function at each point."""
    out = np.zeros((inter.n_points, n_nodes))
    rows = np.repeat(np.arange(inter.n_points), inter.node.shape[1])
    np.add.at(out, (rows, inter.node.ravel()), inter.N.ravel())
    return out


CASES = [("q4", 1, "lagrange"), ("q4", 2, "lagrange"), ("q4", 1, "blend"), ("q8", 1, "lagrange")]


@pytest.mark.parametrize("element,layers,variant", CASES)
@pytest.mark.parametrize("nx,ny", GRIDS)
def test_partition_of_unity_and_zero_gradient_sum(element, layers, variant, nx, ny, rng):
    g = _grid(nx, ny, element)
    x, loc = _random(g, rng)
    it = _composite(g, x, loc, layers, variant)
    assert np.allclose(it.N.sum(axis=1), 1.0, atol=1e-12)
    assert np.allclose(it.dN.sum(axis=1), 0.0, atol=1e-10)


@pytest.mark.parametrize("element,layers,variant", CASES)
@pytest.mark.parametrize("nx,ny", GRIDS)
def test_gradients_match_finite_differences(element, layers, variant, nx, ny, rng):
    g = _grid(nx, ny, element)
    x, loc = _random(g, rng, 100)
    h = 1e-6
    it = _composite(g, x, loc, layers, variant)
    for c in (0, 1):
        dx = np.zeros(2)
        dx[c] = h
        # same cell (node sets fixed), shifted evaluation point
        ip = _composite(g, x + dx, loc, layers, variant)
        im = _composite(g, x - dx, loc, layers, variant)
        assert np.array_equal(ip.node, it.node)
        assert np.allclose((ip.N - im.N) / (2 * h), it.dN[:, :, c], atol=1e-6)


def _cell_location(g, cells, local):
    return Location(cells, local, g.nx)


@pytest.mark.parametrize("layers,variant", [(1, "lagrange"), (2, "lagrange"), (1, "blend")])
@pytest.mark.parametrize("nx,ny", GRIDS)
def test_q4_kronecker_delta_at_own_nodes(layers, variant, nx, ny):
    g = _grid(nx, ny, "q4")
    cells = np.repeat(np.arange(g.n_cells), 4)
    local = np.tile(g.element.local_nodes, (g.n_cells, 1))
    x = g.nodes[g.cells].reshape(-1, 2)
    it = _composite(g, x, _cell_location(g, cells, local), layers, variant)
    vals = _nodal_values(it, g.n_nodes)
    assert np.allclose(vals, np.eye(g.n_nodes)[g.cells.ravel()], atol=1e-12)


def test_q4_lagrange_kronecker_delta_also_at_neighbour_nodes():
    g = _grid(5, 4, "q4")
    cell = np.array([g.nx + 2])  # interior cell (2, 1): its 4×4 node set
    nodes = g.node_neighbours(int(cell[0]))
    cells = np.repeat(cell, nodes.size)
    loc = _cell_location(g, cells, g.local_coordinates(g.nodes[nodes], cells % g.nx, cells // g.nx))
    vals = _nodal_values(_composite(g, g.nodes[nodes], loc), g.n_nodes)
    assert np.allclose(vals[:, nodes], np.eye(nodes.size), atol=1e-12)


@pytest.mark.parametrize("nx,ny", [(5, 4), (3, 3), (4, 1)])
def test_q8_documented_values_at_own_nodes(nx, ny):
    g = _uniform(nx, ny, "q8")
    cells = np.repeat(np.arange(g.n_cells), 8)
    local = np.tile(g.element.local_nodes, (g.n_cells, 1))
    x = g.nodes[g.cells].reshape(-1, 2)
    vals = _nodal_values(_composite(g, x, _cell_location(g, cells, local)), g.n_nodes)
    own = vals[np.arange(len(x)), g.cells.ravel()]
    allowed = np.array([0.0, 0.5, 0.75, 1.0])
    assert np.all(np.min(np.abs(own[:, None] - allowed), axis=1) < 1e-12)
    if nx >= 3 and ny >= 3:  # an interior cell: corners 3/4, own mid-sides 0 (docs/recovery.md)
        c = g.nx + 1
        assert np.allclose(own[8 * c : 8 * c + 4], 0.75)
        assert np.allclose(own[8 * c + 4 : 8 * c + 8], 0.0)
    assert np.allclose(vals.sum(axis=1), 1.0)


def _reproduction_error(it, g, x, f, grad):
    v = np.einsum("pk,pk->p", it.N, f(g.nodes[it.node][..., 0], g.nodes[it.node][..., 1]))
    fx = g.nodes[it.node]
    d = np.einsum("pkc,pk->pc", it.dN, f(fx[..., 0], fx[..., 1]))
    return np.abs(v - f(x[:, 0], x[:, 1])), np.abs(d - grad(x[:, 0], x[:, 1])).max(axis=1)


def _mono(a, b):
    f = lambda X, Y: X**a * Y**b  # noqa: E731
    grad = lambda X, Y: np.column_stack(  # noqa: E731
        [
            a * X ** max(a - 1, 0) * Y**b if a else 0 * X,
            b * X**a * Y ** max(b - 1, 0) if b else 0 * Y,
        ]
    )
    return f, grad


@pytest.mark.parametrize("layers", [1, 2])
@pytest.mark.parametrize("nx,ny", [(5, 4), (2, 3), (3, 1), (1, 1)])
def test_q4_lagrange_reproduces_its_tensor_space_and_fails_above(layers, nx, ny, rng):
    g = _grid(nx, ny, "q4")
    x, loc = _random(g, rng, 400)
    it = _composite(g, x, loc, layers)
    ext = q4_extents(g, loc.ex, loc.ey, np.ones(g.n_nodes, bool), layers)
    px = 1 + ext.left + ext.right
    py = 1 + ext.bottom + ext.top
    for a in range(0, 2 * layers + 3):
        for b in range(0, 2 * layers + 3):
            ev, eg = _reproduction_error(it, g, x, *_mono(a, b))
            exact = (a <= px) & (b <= py)
            assert np.all(ev[exact] < 1e-9) and np.all(eg[exact] < 1e-8), (a, b)
            # one degree above in x (or y): pinned failure (points off the node lines)
            if b <= py.min():
                above = a == px + 1
                assert np.all(ev[above] + eg[above] > 1e-8), (a, b)


def test_q4_blend_reproduces_quadratics_not_cubics(rng):
    g = _grid(5, 4, "q4")
    x, loc = _random(g, rng, 400)
    it = _composite(g, x, loc, 1, "blend")
    for a, b in [(0, 0), (1, 0), (2, 0), (1, 1), (0, 2), (2, 2)]:
        ev, eg = _reproduction_error(it, g, x, *_mono(a, b))
        assert ev.max() < 1e-9 and eg.max() < 1e-8, (a, b)
    interior = (loc.ex > 0) & (loc.ex < g.nx - 1)
    ev, _ = _reproduction_error(it, g, x, *_mono(3, 0))
    assert np.all(ev[interior] > 1e-8)


SERENDIPITY_8 = [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2), (2, 1), (1, 2)]


@pytest.mark.parametrize("nx,ny", GRIDS)
def test_q8_reproduces_serendipity_space(nx, ny, rng):
    g = _uniform(nx, ny, "q8")
    x, loc = _random(g, rng, 400)
    it = _composite(g, x, loc)
    for a, b in SERENDIPITY_8:
        ev, eg = _reproduction_error(it, g, x, *_mono(a, b))
        assert ev.max() < 1e-9 and eg.max() < 1e-8, (a, b)


@pytest.mark.parametrize("nx,ny", GRIDS)
def test_q8_graded_grid_is_isoparametric_and_reproduces_linear_fields(nx, ny, rng):
    g = _grid(nx, ny, "q8")
    x, loc = _random(g, rng, 400)
    it = _composite(g, x, loc)
    for a, b in [(0, 0), (1, 0), (0, 1), (1, 1)]:
        ev, eg = _reproduction_error(it, g, x, *_mono(a, b))
        assert ev.max() < 1e-9 and eg.max() < 1e-8, (a, b)


@pytest.mark.parametrize("a,b", [(3, 0), (0, 3), (2, 2)])
def test_q8_fails_one_degree_above(a, b, rng):
    g = _grid(4, 4, "q8")
    x, loc = _random(g, rng, 400)
    ev, eg = _reproduction_error(_composite(g, x, loc), g, x, *_mono(a, b))
    assert np.median(ev + eg) > 1e-6


@pytest.mark.parametrize(
    "nx,ny,cell,count",
    [
        (5, 4, (2, 1), 16),  # interior
        (5, 4, (0, 1), 12),  # edge
        (5, 4, (2, 0), 12),
        (5, 4, (0, 0), 9),  # corner
        (5, 1, (2, 0), 8),  # one row, interior in x
        (5, 1, (0, 0), 6),  # one row, end
        (2, 2, (0, 0), 9),  # n_x = 2: 3 nodes per row
        (1, 1, (0, 0), 4),  # plain Q4
    ],
)
def test_q4_node_counts_per_cell_position(nx, ny, cell, count):
    g = _grid(nx, ny, "q4")
    c = np.array([cell[1] * nx + cell[0]])
    loc = _cell_location(g, c, np.array([[0.1, -0.2]]))
    x = g.cell_centres()[c] + 0.01
    it = _composite(g, x, loc)
    assert np.count_nonzero(np.abs(it.N[0]) > 0) == count


def test_truncation_at_unknown_nodes():
    g = _grid(5, 1, "q4")
    known = np.ones(g.n_nodes, bool)
    known[g.nodes_on("left")] = False  # column 0 inactive (e.g. emptied cells in knon)
    ext = q4_extents(g, np.array([1, 2]), np.array([0, 0]), known, 1)
    assert list(ext.left) == [0, 1] and list(ext.right) == [1, 1]
    x = g.cell_centres()[[1]]
    it = _composite(g, x, g.locate(x), known=known)
    assert not np.any(np.isin(it.node[np.abs(it.N) > 0], g.nodes_on("left")))


def test_node_set_follows_the_cell():
    g = _grid(5, 1, "q4")
    x = np.array([[g.xs[2] - 1e-6, -0.5], [g.xs[2] + 1e-6, -0.5]])
    it = _composite(g, x, g.locate(x))
    a = set(it.node[0][np.abs(it.N[0]) > 0])
    b = set(it.node[1][np.abs(it.N[1]) > 0])
    assert a != b and len(a ^ b) == 4  # shifted by one node column (two rows)


def test_lagrange_1d_closed_forms():
    # docs/recovery.md: middle element on ξ nodes -3, -1, 1, 3
    xi = np.linspace(-1, 1, 7)
    nodes = np.tile([-3.0, -1.0, 1.0, 3.0], (7, 1))
    L, _ = lagrange_1d(nodes, np.ones_like(nodes, bool), xi)
    assert np.allclose(L[:, 0], -(xi + 1) * (xi - 1) * (xi - 3) / 48)
    assert np.allclose(L[:, 1], (xi + 3) * (xi - 1) * (xi - 3) / 16)


def test_bad_options():
    with pytest.raises(CmpmInputError, match="layers"):
        get_recovery("cmpm", layers=-1)
    with pytest.raises(CmpmInputError, match="variant"):
        get_recovery("cmpm", variant="spline")
    with pytest.raises(CmpmInputError, match="blend"):
        get_recovery("cmpm", layers=2, variant="blend")


QUARTIC_17 = [(a, b) for a in range(5) for b in range(5) if a + b <= 4] + [(4, 1), (1, 4)]


@pytest.mark.parametrize("nx,ny", [(2, 2), (3, 2), (5, 4)])
def test_q8_quartic17_partition_of_unity_and_quartic_space(nx, ny, rng):
    g = _uniform(nx, ny, "q8")
    x, loc = _random(g, rng, 300)
    it = get_recovery("cmpm", q8="quartic17").interactions(
        g, None, x, loc, np.ones(g.n_nodes, bool)
    )
    assert np.allclose(it.N.sum(axis=1), 1.0) and np.allclose(it.dN.sum(axis=1), 0.0, atol=1e-9)
    scale = max(abs(v) for v in g.bounds) ** 5
    for a, b in QUARTIC_17:
        ev, eg = _reproduction_error(it, g, x, *_mono(a, b))
        assert ev.max() < 1e-9 * scale and eg.max() < 1e-8 * scale, (a, b)
    ev, eg = _reproduction_error(it, g, x, *_mono(5, 0))
    assert np.median(ev + eg) > 1e-6  # one degree above: pinned failure


def test_q8_quartic17_falls_back_to_serendipity8_on_one_row_grids(rng):
    g = _uniform(4, 1, "q8")
    x, loc = _random(g, rng, 50)
    known = np.ones(g.n_nodes, bool)
    a = get_recovery("cmpm", q8="quartic17").interactions(g, None, x, loc, known)
    b = get_recovery("cmpm").interactions(g, None, x, loc, known)
    assert np.array_equal(a.node, b.node) and np.allclose(a.N, b.N)
