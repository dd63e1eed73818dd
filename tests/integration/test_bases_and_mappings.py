"""Bases, double mapping and Gauss mapping in the solver: patch tests, DM properties, GM,
and the generated comparison of every combination (docs/combinations.md)."""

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
from cmpm.basis import get_basis
from cmpm.experiments.study import compare, markdown, study_method
from cmpm.recovery.base import RecoveryContext
from cmpm.recovery.double_mapping import forward_map
from cmpm.stiffness import get_stiffness

MAT = LinearElastic(1000.0, 0.3)


@pytest.mark.parametrize("basis", ["standard", "gimp", "cpdi", "cpdi2", "bspline"])
@pytest.mark.parametrize(
    ("recovery", "solution"),
    [("standard", "paper"), ("cmpm", "paper"), ("dm", "paper"), ("dm_cmpm", "paper"),
     ("standard", "newton"), ("cmpm", "newton")],
)  # fmt: skip
@pytest.mark.parametrize("kin_name", ["plane_strain", "axisymmetric"])
def test_patch_linear_field_every_basis_and_recovery(basis, recovery, solution, kin_name, rng):
    """Linear field at every node; points ≥ 1.6 cells from the grid boundary, where every
    basis reproduces linear fields (the renormalised boundary does not)."""
    kin = get_kinematics(kin_name)
    grid = StructuredGrid.rectangle(1.0, 9.0, 0.0, 8.0, 8, 8, "q4")
    x = np.column_stack([rng.uniform(2.7, 7.3, 60), rng.uniform(1.7, 6.3, 60)])
    dom = np.zeros((60, 2, 2))
    dom[:, 0, 0], dom[:, 1, 1] = 0.25, 0.25
    pts = MaterialPoints(x, 0.25 * kin.weight(x), domain=dom)
    a = np.array([1e-3, 2e-4]) if kin.axisymmetric else np.array([1e-3, -2e-3])
    G = np.diag([3e-3, -1e-3]) if kin.axisymmetric else np.array([[3e-3, 1e-3], [-2e-3, 5e-4]])
    u = a + grid.nodes @ G.T
    nodes = np.arange(grid.n_nodes)
    bcs = [PrescribedDisplacement(nodes, 0, u[:, 0]), PrescribedDisplacement(nodes, 1, u[:, 1])]
    res = run(
        Problem(grid, pts, kin, MAT, bcs),
        Settings("knon", basis=basis, recovery=recovery, solution=solution),
    )
    s = res.steps[0]
    ux = a[0] + x @ G[0]
    exact = np.column_stack([np.full(60, G[0, 0]), np.full(60, G[1, 1]),
                             ux / x[:, 0] if kin.axisymmetric else np.zeros(60),
                             np.full(60, G[0, 1] + G[1, 0])])  # fmt: skip
    if recovery.startswith("dm") and kin.axisymmetric:
        # DM maps the hoop strain u_r/r, which is not linear: exact only for the rest
        exact, got = exact[:, [0, 1, 3]], s.dstrain[:, [0, 1, 3]]
    else:
        got = s.dstrain
    assert np.allclose(got, exact, atol=1e-12)


def _ctx(grid, x, vol):
    kin = get_kinematics("plane_strain")
    loc = grid.locate(x)
    inter = get_basis("standard").interactions(grid, x, loc.cell, loc.local)
    return RecoveryContext(grid, kin, inter, x, vol, loc, np.ones(grid.n_nodes, bool),
                           np.zeros((grid.n_nodes, 2)))  # fmt: skip


def test_dm_forward_map_exact_for_constants_and_interior_linear_biased_at_boundary():
    grid = StructuredGrid.rectangle(0.0, 6.0, 0.0, 1.0, 6, 1, "q4")
    pts = MaterialPoints.fill(grid, get_kinematics("plane_strain"))  # symmetric Gauss layout
    ctx = _ctx(grid, pts.position, pts.volume)
    const, valid = forward_map(ctx, np.full((pts.n, 1), 7.0))
    assert valid.all() and np.allclose(const, 7.0)
    lin, _ = forward_map(ctx, pts.position[:, :1].copy())
    xn = grid.nodes[:, 0]
    interior = (xn > 0) & (xn < 6)
    assert np.allclose(lin[interior, 0], xn[interior], atol=1e-12)
    bias = np.abs(lin[~interior, 0] - xn[~interior])
    assert np.all(bias > 0.1)  # pinned: boundary nodes biased inwards (bases-and-mappings)


def test_gauss_mapping_equals_kconst_for_full_cells():
    grid = StructuredGrid.rectangle(0.5, 2.0, 0.0, 1.0, 5, 3, "q4")
    kin = get_kinematics("axisymmetric")
    pts = MaterialPoints.fill(grid, kin)
    kc, kg = get_stiffness("kconst"), get_stiffness("knon_gauss")
    basis = get_basis("standard")
    for s in (kc, kg):
        s.prepare(grid, pts, kin, MAT, basis)
    loc = grid.locate(pts.position)
    inter = basis.interactions(grid, pts.position, loc.cell, loc.local)
    Ka = kc.matrix(grid, pts, loc, inter, kin, MAT)[0]
    Kb = kg.matrix(grid, pts, loc, inter, kin, MAT)[0]
    assert abs(Ka - Kb).max() < 1e-10 * abs(Ka).max()


def test_comparison_table_names_the_best_and_checks_p20():
    combos = [study_method("standard", "standard", "mp"), study_method("gimp", "dm_cmpm", "gauss"),
              study_method("cpdi", "cmpm", "mp")]  # fmt: skip
    outcomes = compare(steps=3, combos=combos)
    md = markdown(outcomes)
    assert "Best on cylinder nu=0.35" in md and "P20's claim" in md and "Verdict:" in md
    by = {(o.benchmark, o.combo.label): o for o in outcomes}
    # the modifications reduce the oscillation of standard MPM on the knon cylinder
    for nu in ("0.35", "0.49"):
        std = by[(f"cylinder nu={nu}", combos[0].label)].mean_oscillation
        mod = by[(f"cylinder nu={nu}", combos[1].label)].mean_oscillation
        assert mod < std / 2


def test_gauss_mapped_internal_force_of_a_uniform_stress_is_k_times_u(rng):
    from cmpm.assembly import gauss_internal_force

    grid = StructuredGrid.rectangle(0.5, 2.0, 0.0, 1.0, 5, 3, "q4")
    kin = get_kinematics("axisymmetric")
    pts = MaterialPoints.fill(grid, kin)
    u = np.column_stack([2e-3 * grid.nodes[:, 0], -1e-3 * grid.nodes[:, 1]])  # homogeneous
    eps = np.array([2e-3, -1e-3, 2e-3, 0.0])
    stress = np.tile(eps @ MAT.D.T, (pts.n, 1))
    loc = grid.locate(pts.position)
    inter = get_basis("standard").interactions(grid, pts.position, loc.cell, loc.local)
    f = gauss_internal_force(grid, kin, inter, loc.cell, stress, pts.volume)
    kc = get_stiffness("kconst")
    kc.prepare(grid, pts, kin, MAT, get_basis("standard"))
    K = kc.matrix(grid, pts, loc, inter, kin, MAT)[0]
    assert np.allclose(f.ravel(), K @ u.ravel(), atol=1e-10 * np.abs(K @ u.ravel()).max())


def test_equilibrium_rhs_with_gauss_mapping_on_the_small_load_column():
    """Pinned: the Gauss-mapped f_int interpolates nodal stresses whose volume-weighted map is
    biased at the boundary nodes (docs/bases-and-mappings.md), so the equilibrium correction
    costs accuracy: 0.7 % against 0.02 % with material-point f_int."""
    from cmpm.problems.column import ColumnCase, run_column

    kw = {
        "cells": 16,
        "load": "small",
        "stiffness": "knon",
        "rhs": "equilibrium",
        "recovery": "cmpm",
    }
    gm = run_column(ColumnCase(integration="gauss", **kw)).summary.rms
    mp = run_column(ColumnCase(integration="mp", **kw)).summary.rms
    assert mp < 5e-4 and 1e-3 < gm < 1e-2
