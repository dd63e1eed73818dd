"""The paper's cylinder made plastic: Tresca, internal pressure to 0.9 of the limit,
outer surface free, axisymmetric plane strain, against the closed form of Hill (1950)."""

import numpy as np
import pytest

from cmpm.analytic.plastic_cylinder import TrescaCylinder
from cmpm.problems.plastic_cylinder import run_plastic_cylinder

RI, RE, SU = 0.5, 1.1, 10.0


def test_closed_form_is_in_equilibrium_on_the_yield_surface_and_continuous():
    ana = TrescaCylinder(RI, RE, SU)
    assert ana.pressure(RE) == pytest.approx(ana.limit_pressure, rel=1e-14)
    assert ana.pressure(RI) == pytest.approx(ana.first_yield_pressure, rel=1e-14)
    p = 0.9 * ana.limit_pressure
    c = ana.plastic_radius(p)
    assert RI < c < RE and ana.pressure(c) == pytest.approx(p, rel=1e-12)
    r = np.linspace(RI, RE, 20001)
    s = ana.stress(r, p)
    assert s[0, 0] == pytest.approx(-p, rel=1e-12) and abs(s[-1, 0]) < 1e-12 * p
    # equilibrium dσ_r/dr = (σ_θ − σ_r)/r, both zones
    dsr = np.gradient(s[:, 0], r)
    assert np.abs(dsr - (s[:, 2] - s[:, 0]) / r)[1:-1].max() < 1e-5 * p / RI
    # yield inside c, elastic (below yield) outside, continuous at c
    plastic = r < c
    assert np.allclose(s[plastic, 2] - s[plastic, 0], 2 * SU)
    assert np.all(s[~plastic, 2] - s[~plastic, 0] <= 2 * SU * (1 + 1e-12))
    assert np.abs(np.diff(s[:, 0])).max() < 1e-3 * p


def test_cmpm_strain_removes_most_of_the_plastic_stress_error_on_q4():
    """Isochoric flow with ν = 0.49 makes Q4 with 2×2 points oscillate (rms ≈ 1 su at 18
    cells); the CMPM composite strain driving the material brings it to ≈ 0.06 su."""
    std, cm = run_plastic_cylinder(18, "q4", "standard"), run_plastic_cylinder(18, "q4", "cmpm")
    for r in (std, cm):
        assert all(s.history[-1] < 1e-9 for s in r.result.steps)
        assert abs(r.plastic_radius - r.plastic_radius_exact) < r.cell_size  # within a cell
    assert cm.rms_sigma_r < 0.1 and std.rms_sigma_r > 0.5
    assert std.rms_sigma_r > 8 * cm.rms_sigma_r and std.rms_sigma_theta > 8 * cm.rms_sigma_theta


@pytest.mark.slow
def test_cmpm_plastic_error_decreases_with_refinement():
    errors = [run_plastic_cylinder(cells, "q4", "cmpm").rms_sigma_r for cells in (9, 18, 36)]
    assert errors[0] > errors[1] > errors[2]


@pytest.mark.parametrize("recovery", ["standard", "cmpm"])
def test_bbar_removes_the_q4_locking(recovery):
    """B-bar (the cell-average volumetric strain) takes standard Q4 from ≈ 1 su to ≈ 0.04 su
    at 18 cells; with CMPM it improves the coarse grids further."""
    plain = run_plastic_cylinder(18, "q4", recovery)
    bbar = run_plastic_cylinder(18, "q4", recovery, locking="bbar")
    assert bbar.rms_sigma_r < 0.05 and bbar.rms_sigma_theta < 0.05
    assert bbar.rms_sigma_r < plain.rms_sigma_r
    assert abs(bbar.plastic_radius - bbar.plastic_radius_exact) < bbar.cell_size
