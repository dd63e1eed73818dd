"""The binary VTU writer: meshio reads back every array exactly."""

import numpy as np
import pytest

from cmpm.grid.structured import StructuredGrid
from cmpm.vtk import VTK_QUAD, VTK_QUADRATIC_QUAD, VTK_VERTEX, write_vtu

meshio = pytest.importorskip("meshio")


CELLS = [("q4", VTK_QUAD, "quad"), ("q8", VTK_QUADRATIC_QUAD, "quad8")]


@pytest.mark.parametrize(("element", "kind", "name"), CELLS)
def test_grid_and_fields_read_back_exactly(tmp_path, element, kind, name):
    g = StructuredGrid.rectangle(0.0, 2.0, -1.0, 1.0, 3, 2, element)
    rng = np.random.default_rng(0)
    du = rng.normal(size=(g.n_nodes, 3))
    odd = 'a "quoted" & <odd> name'
    path = write_vtu(tmp_path / "g.vtu", g.nodes, g.cells, kind, {"du": du, odd: du[:, 0]})
    m = meshio.read(path)
    assert np.array_equal(m.points[:, :2], g.nodes) and np.all(m.points[:, 2] == 0)
    assert m.cells[0].type == name and np.array_equal(m.cells[0].data, g.cells)
    assert np.array_equal(m.point_data["du"], du)
    assert np.array_equal(m.point_data[odd], du[:, 0])


def test_points_as_vertices(tmp_path):
    rng = np.random.default_rng(1)
    x = rng.normal(size=(50, 2))
    s = rng.normal(size=50)
    path = write_vtu(tmp_path / "p.vtu", x, None, VTK_VERTEX, {"s": s})
    m = meshio.read(path)
    assert m.cells[0].type == "vertex" and np.array_equal(m.cells[0].data.ravel(), np.arange(50))
    assert np.array_equal(m.points[:, :2], x) and np.array_equal(m.point_data["s"], s)
    assert not list(tmp_path.glob(".*"))  # written atomically: no temporary left


def test_parquet_output_holds_the_point_table(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    from cmpm.runner import write_parquet_step

    cols = [np.arange(4.0), np.array([1, 2, 3, 4])]
    name = write_parquet_step(tmp_path, 7, ["a", "cell"], cols)
    t = pq.read_table(tmp_path / name)
    assert t.column_names == ["a", "cell"]
    assert np.array_equal(t["a"].to_numpy(), cols[0]) and t["cell"].to_pylist() == [1, 2, 3, 4]
