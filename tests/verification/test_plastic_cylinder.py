"""The paper's cylinder made plastic: Tresca, internal pressure to 0.9 of the limit,
outer surface free, axisymmetric plane strain, against the closed form of Hill (1950)."""

import numpy as np
import pytest

from cmpm import (
    MaterialPoints,
    PrescribedDisplacement,
    Problem,
    Settings,
    StructuredGrid,
    SurfaceTraction,
    Tresca,
    get_kinematics,
    run,
)
from cmpm.analytic.plastic_cylinder import TrescaCylinder

RI, RE, SU, E, NU = 0.5, 1.1, 10.0, 5000.0, 0.49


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


def _run(recovery, cells=18, steps=10):
    ana = TrescaCylinder(RI, RE, SU)
    p = 0.9 * ana.limit_pressure
    h = (RE - RI) / cells
    grid = StructuredGrid.rectangle(RI, RE, 0.0, h, cells, 1, "q4")
    kin = get_kinematics("axisymmetric")
    pts = MaterialPoints.fill(grid, kin)
    bcs = [PrescribedDisplacement(grid.nodes_on(s), 1) for s in ("bottom", "top")]
    load = SurfaceTraction.on_side(grid, "left", pressure=p / steps)
    prob = Problem(grid, pts, kin, Tresca(E, NU, SU), bcs, tractions=[load], n_steps=steps)
    res = run(prob, Settings("knon", recovery=recovery))
    r = res.points.position[:, 0]
    exact = ana.stress(r, p)
    err = (res.points.stress[:, [0, 2]] - exact[:, [0, 2]]) / SU
    c_num = r[res.points.state["eps_q"] > 0].max()
    return res, float(np.sqrt(np.mean(err**2))), c_num, ana.plastic_radius(p), h


def test_cmpm_strain_removes_most_of_the_plastic_stress_error_on_q4():
    """Isochoric flow with ν = 0.49 makes Q4 with 2×2 points oscillate (rms ≈ 1 su at 18
    cells); the CMPM composite strain driving the material brings it to ≈ 0.06 su."""
    std, e_std, c_std, c, h = _run("standard")
    cm, e_cm, c_cm, _, _ = _run("cmpm")
    for res in (std, cm):
        assert all(s.history[-1] < 1e-9 for s in res.steps)
    assert e_cm < 0.1 and e_std > 0.5 and e_std > 8 * e_cm
    for c_num in (c_std, c_cm):  # the plastic radius to within a cell
        assert abs(c_num - c) < h


@pytest.mark.slow
def test_cmpm_plastic_error_decreases_with_refinement():
    errors = [_run("cmpm", cells)[1] for cells in (9, 18, 36)]
    assert errors[0] > errors[1] > errors[2]
