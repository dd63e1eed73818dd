"""Patch tests: a linear displacement field imposed on the boundary is reproduced exactly.

Exact constant strain (plane strain) or the exact strain of u_r = a + b r (axisymmetry)
at every material point, to round-off.  Where interior nodes are free, the discrete
equilibrium must reproduce the field: that holds for the FE stiffness (kconst) and for
MP integration only when the points integrate the gradients exactly (Gauss points). For
randomly placed points with free interior nodes MP integration is inconsistent (the
integration error of P20): pinned as an expected failure.
"""

import numpy as np
import pytest

from cmpm import (
    LinearElastic,
    MaterialPoints,
    PrescribedDisplacement,
    Problem,
    Settings,
    StructuredGrid,
    get_kinematics,
    run,
)

MAT = LinearElastic(1000.0, 0.3)


def _random_points(grid, kin, rng, per_cell=3):
    cells = np.repeat(np.arange(grid.n_cells), per_cell)
    local = rng.uniform(-0.95, 0.95, (cells.size, 2))
    h = grid.cell_size(cells)
    ex, ey = cells % grid.nx, cells // grid.nx
    pos = np.column_stack(
        [
            grid.xs[ex] + 0.5 * (local[:, 0] + 1) * h[:, 0],
            grid.ys[ey] + 0.5 * (local[:, 1] + 1) * h[:, 1],
        ]
    )
    area = h[:, 0] * h[:, 1] / per_cell
    return MaterialPoints(pos, area * kin.weight(pos))


def _field(kin_name, rng, homogeneous):
    if kin_name == "plane_strain":
        a, G = rng.normal(size=2) * 1e-3, rng.normal(size=(2, 2)) * 1e-3
    else:  # u_r = a + b r, u_z = c + d z (no shear coupling with the hoop term)
        a = np.array([0.0 if homogeneous else 1e-3, 2e-4])
        G = np.diag([3e-3, -1e-3])
    return a, G


def _run_patch(
    element, kin_name, stiffness, points, rng, nx, ny, homogeneous, prescribe="boundary",
    recovery="standard", solution="paper",
):  # fmt: skip
    kin = get_kinematics(kin_name)
    grid = StructuredGrid.rectangle(0.5, 2.0, 0.0, 1.2, nx, ny, element)  # non-square cells
    pts = points(grid, kin, rng)
    a, G = _field(kin_name, rng, homogeneous)
    u = a + grid.nodes @ G.T
    if prescribe == "boundary":
        nodes = np.unique(
            np.concatenate([grid.nodes_on(s) for s in ("left", "right", "bottom", "top")])
        )
    else:
        nodes = np.arange(grid.n_nodes)
    bcs = [PrescribedDisplacement(np.array([i]), c, u[i, c]) for i in nodes for c in (0, 1)]
    problem = Problem(grid, pts, kin, MAT, bcs, n_steps=1)
    # under Newton the Q8 composite strain must use every node (quartic17)
    opts = {"q8": "quartic17"} if recovery == "cmpm" and solution == "newton" else {}
    res = run(problem, Settings(stiffness, recovery=recovery, recovery_options=opts,
                                solution=solution))  # fmt: skip
    s = res.steps[0]
    x = s.position
    ux = a[0] + x @ G[0]
    expect = np.column_stack(
        [
            np.full(len(x), G[0, 0]),
            np.full(len(x), G[1, 1]),
            ux / x[:, 0] if kin.axisymmetric else np.zeros(len(x)),
            np.full(len(x), G[0, 1] + G[1, 0]),
        ]
    )
    scale = np.abs(expect).max()
    assert np.allclose(s.dstrain, expect, rtol=0, atol=1e-10 * scale)
    assert np.allclose(s.dstress, expect @ MAT.D.T, rtol=0, atol=1e-10 * scale * MAT.E)
    # positions move with the exact field
    assert np.allclose(res.points.position - x, a + x @ G.T, atol=1e-12)


def _gauss(grid, kin, rng):
    return MaterialPoints.fill(grid, kin)


ELEMENTS = ["q4", "q8"]
KINS = ["plane_strain", "axisymmetric"]


RECOVERIES = ["standard", "cmpm"]
SOLUTIONS = ["paper", "newton"]


@pytest.mark.parametrize("recovery", RECOVERIES)
@pytest.mark.parametrize("element", ELEMENTS)
@pytest.mark.parametrize("kin", KINS)
@pytest.mark.parametrize("stiffness", ["kconst", "knon"])
@pytest.mark.parametrize("solution", SOLUTIONS)
def test_single_cell_patch_random_points(element, kin, stiffness, recovery, solution, rng):
    """1×1 grid: every node is a boundary node; MPs anywhere inside the cell."""
    _run_patch(element, kin, stiffness, _random_points, rng, 1, 1, False, recovery=recovery,
               solution=solution)  # fmt: skip


@pytest.mark.parametrize("recovery", RECOVERIES)
@pytest.mark.parametrize("element", ELEMENTS)
@pytest.mark.parametrize("kin", KINS)
@pytest.mark.parametrize("stiffness", ["kconst", "knon"])
@pytest.mark.parametrize("solution", SOLUTIONS)
def test_multi_cell_field_on_all_nodes_random_points(
    element, kin, stiffness, recovery, solution, rng
):
    _run_patch(element, kin, stiffness, _random_points, rng, 3, 2, False, "all", recovery,
               solution)  # fmt: skip


@pytest.mark.parametrize("recovery", RECOVERIES)
@pytest.mark.parametrize("element", ELEMENTS)
@pytest.mark.parametrize("kin", KINS)
def test_kconst_free_interior_random_points(element, kin, recovery, rng):
    """FE stiffness: interior nodes solve to the exact field, MPs anywhere (paper mode:
    under Newton the equilibrium is the material-point-integrated one, kconst only its
    tangent, and MP integration with random points fails the patch test, see below).

    Axisymmetric: the homogeneous field u_r = b r (u_r = a + b r with a != 0 is not an
    elastic equilibrium state, so interior nodes would rightly not reproduce it).
    """
    _run_patch(element, kin, "kconst", _random_points, rng, 4, 3, True, recovery=recovery)


@pytest.mark.parametrize("recovery", RECOVERIES)
@pytest.mark.parametrize("element", ELEMENTS)
@pytest.mark.parametrize("kin", KINS)
@pytest.mark.parametrize("solution", SOLUTIONS)
def test_knon_free_interior_gauss_points(element, kin, recovery, solution, rng):
    _run_patch(element, kin, "knon", _gauss, rng, 4, 3, True, recovery=recovery,
               solution=solution)  # fmt: skip


@pytest.mark.xfail(strict=True, reason="MP integration with random points is inconsistent (P20)")
@pytest.mark.parametrize("element", ELEMENTS)
def test_knon_free_interior_random_points_fails(element, rng):
    _run_patch(element, "plane_strain", "knon", _random_points, rng, 3, 3, homogeneous=True,
               solution="newton")  # fmt: skip
