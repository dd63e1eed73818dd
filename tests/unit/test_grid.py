import numpy as np
import pytest

from cmpm.errors import CmpmInputError
from cmpm.grid import PointsOutsideGridError, StructuredGrid


@pytest.mark.parametrize("element", ["q4", "q8"])
def test_connectivity_matches_reference_nodes(element):
    g = StructuredGrid.rectangle(0.0, 3.0, 1.0, 3.0, 3, 4, element)
    n_en = 4 if element == "q4" else 8
    assert g.cells.shape == (12, n_en)
    if element == "q4":
        assert g.n_nodes == 4 * 5
    else:
        assert g.n_nodes == 4 * 5 + 5 * 3 + 4 * 4
    # every cell's nodes sit at the mapped local node positions
    centres = g.cell_centres()
    h = g.cell_size(np.arange(g.n_cells))
    expect = centres[:, None, :] + 0.5 * g.element.local_nodes[None] * h[:, None, :]
    assert np.allclose(g.nodes[g.cells], expect)
    assert len(np.unique(g.cells)) == g.n_nodes


def test_q4_node_numbering_follows_spec():
    g = StructuredGrid.rectangle(0.0, 2.0, 0.0, 1.0, 2, 1)
    # id = iy*(nx+1)+ix
    assert np.allclose(g.nodes[4], [1.0, 1.0])
    assert list(g.cells[1]) == [1, 2, 5, 4]


def test_locate_random_points(rng):
    g = StructuredGrid.from_coordinates([0.0, 0.5, 1.5, 2.0], [0.0, 1.0, 1.2], "q4")
    x = np.column_stack([rng.uniform(0, 2, 1000), rng.uniform(0, 1.2, 1000)])
    loc = g.locate(x)
    assert np.all(np.abs(loc.local) <= 1 + 1e-12)
    # mapping back from local coordinates reproduces the points
    N = g.element.shape(loc.local[:, 0], loc.local[:, 1])
    back = np.einsum("pa,pac->pc", N, g.nodes[g.cells[loc.cell]])
    assert np.allclose(back, x)


def test_locate_boundary_points_belong_to_grid():
    g = StructuredGrid.rectangle(0.0, 1.0, 0.0, 1.0, 4, 4)
    loc = g.locate(np.array([[1.0, 1.0], [0.0, 0.0], [0.5, 0.25]]))
    assert list(loc.cell) == [15, 0, 6]


def test_outside_points_error_lists_count_and_which():
    g = StructuredGrid.rectangle(0.0, 1.0, 0.0, 1.0, 2, 2)
    x = np.array([[0.5, 0.5], [1.5, 0.5], [0.2, -0.1], [0.1, 0.1]])
    with pytest.raises(PointsOutsideGridError) as err:
        g.locate(x)
    msg = str(err.value)
    assert "2 point(s) outside" in msg and "#1" in msg and "#2" in msg
    assert list(err.value.indices) == [1, 2]


@pytest.mark.parametrize("bad", [(np.nan, 0.5), (0.5, np.inf), (-np.inf, 0.2), (0.2, np.nan)])
def test_non_finite_positions_count_as_outside(bad):
    g = StructuredGrid.rectangle(0.0, 1.0, 0.0, 1.0, 2, 2)
    with pytest.raises(PointsOutsideGridError) as err:
        g.locate(np.array([[0.2, 0.2], bad, [0.7, 0.9]]))
    assert list(err.value.indices) == [1]


@pytest.mark.parametrize("element", ["q4", "q8"])
def test_cells_within_a_node_set_are_those_with_every_node_in_it(element):
    g = StructuredGrid.rectangle(0.0, 3.0, 0.0, 2.0, 3, 2, element)
    nodes = np.random.default_rng(1).random(g.n_nodes) > 0.2
    expected = [all(nodes[j] for j in row) for row in g.cells]
    assert g.cells_within(nodes).tolist() == expected
    assert g.cells_within(np.ones(g.n_nodes, bool)).all()
    assert not g.cells_within(np.zeros(g.n_nodes, bool)).any()


def test_neighbours():
    g = StructuredGrid.rectangle(0.0, 4.0, 0.0, 3.0, 4, 3)
    assert list(g.cell_neighbours(0)) == [0, 1, 4, 5]
    assert len(g.cell_neighbours(5)) == 9
    assert len(g.node_neighbours(5)) == 16
    assert len(g.node_neighbours(0)) == 9


def test_bad_grid_input():
    with pytest.raises(CmpmInputError, match="nx"):
        StructuredGrid.rectangle(0, 1, 0, 1, 0, 1)
    with pytest.raises(CmpmInputError, match="extent"):
        StructuredGrid.rectangle(1, 0, 0, 1, 1, 1)
    with pytest.raises(CmpmInputError, match="increasing"):
        StructuredGrid.from_coordinates([0, 1, 1], [0, 1])


def test_sides():
    g = StructuredGrid.rectangle(0.0, 2.0, 0.0, 1.0, 2, 1, "q8")
    assert np.allclose(g.nodes[g.nodes_on("left"), 0], 0.0)
    assert len(g.nodes_on("left")) == 3 and len(g.nodes_on("bottom")) == 5
