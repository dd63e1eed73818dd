"""The thick-walled cylinder (P17 §4.2) against Lamé."""

import numpy as np
import pytest

from cmpm import CylinderCase, LameCylinder, LinearElastic, get_kinematics, run_cylinder
from cmpm.basis import get_basis
from cmpm.problems.cylinder import build_cylinder


def _cell_centre_stress(case):
    run = run_cylinder(case)
    grid = build_cylinder(case).grid
    kin = get_kinematics("axisymmetric")
    xc = grid.cell_centres()
    loc = grid.locate(xc)
    inter = get_basis("standard").interactions(grid, xc, loc.cell, loc.local)
    eps = kin.strain(inter.N, inter.dN, inter.gather(run.result.steps[0].du), xc)
    sig = eps @ LinearElastic(case.E, case.nu).D.T
    exact = LameCylinder(case.ri, case.re, case.E, case.nu).stress_displacement_driven(
        xc[:, 0], case.delta
    )
    return run, sig, exact


def test_step1_q4_cell_centre_stress_within_0p2_percent():
    run, sig, exact = _cell_centre_stress(CylinderCase(steps=1, nu=0.35))
    assert np.max(np.abs(sig[:, 0] / exact[:, 0] - 1)) < 2e-3
    # at the Gauss-point MPs the error is larger than at the cell centres
    centre_err = np.max(np.abs(sig[:, 0] - exact[:, 0])) / abs(exact[:, 0]).max()
    assert run.errors[0].max > 5 * centre_err


def test_step1_gauss_point_error_grows_with_nu():
    e35 = run_cylinder(CylinderCase(steps=1, nu=0.35)).errors[0]
    e49 = run_cylinder(CylinderCase(steps=1, nu=0.49)).errors[0]
    assert e49.rms > e35.rms and e49.max > e35.max


def test_step1_q8_reduced_gauss_points_nearly_exact():
    # P17 §4.2: Q8 stresses are almost exact at the reduced Gauss points
    q4 = run_cylinder(CylinderCase(steps=1, element="q8", cells_z=2)).errors[0]
    assert q4.rms < 1e-3


def test_step1_is_the_same_for_kconst_and_knon():
    a = run_cylinder(CylinderCase(steps=1, stiffness="kconst")).result.steps[0]
    b = run_cylinder(CylinderCase(steps=1, stiffness="knon")).result.steps[0]
    assert np.allclose(a.du, b.du, atol=1e-14)


def test_refinement_rate_at_least_one():
    cells = np.array([9, 18, 36, 72])
    err = [run_cylinder(CylinderCase(steps=1, cells_r=int(n))).errors[0].rms for n in cells]
    rate = np.polyfit(np.log(1.0 / cells), np.log(err), 1)[0]
    # first order, approached from below: error ratios 1.989, 1.997, 1.999 (fitted 0.997)
    assert rate > 0.95, (rate, err)
    ratios = np.array(err[:-1]) / np.array(err[1:])
    assert np.all(ratios > 1.98) and np.all(np.diff(ratios) > 0), ratios


@pytest.mark.parametrize("nu", [0.35, 0.49])
@pytest.mark.parametrize("element,cells_z", [("q4", 1), ("q8", 2)])
def test_knon_surface_condition_follows_the_material(nu, element, cells_z):
    case = CylinderCase(stiffness="knon", bc="surface", nu=nu, element=element, cells_z=cells_z)
    run = run_cylinder(case)
    first_column_empty = False
    for s in run.result.steps:
        rb = case.ri + (s.step - 1) * case.delta
        assert np.allclose(s.surfaces[0][:, 0], rb, rtol=0, atol=1e-12)
        assert np.allclose(s.surface_du[0][:, 0], case.delta, rtol=1e-10)
        first_column_empty |= bool(np.all(s.cell % case.cells_r != 0))
    assert first_column_empty, "test must cover steps after MPs left the first cell column"


def test_knon_grid_condition_loses_the_load_once_column_one_is_empty():
    """The documented failure of the grid-node condition with knon (docs/algorithm.md)."""
    run = run_cylinder(CylinderCase(stiffness="knon", bc="grid", nu=0.49))
    last = run.result.steps[-1]
    assert np.all(last.cell % 9 != 0) and last.ignored_prescribed > 0
    assert run.errors[-1].rms > 0.5
