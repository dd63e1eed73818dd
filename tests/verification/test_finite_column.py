"""The finite-strain (Hencky) compaction column against its Lambert W closed form."""

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from cmpm.experiments.verification import Method, run_benchmark
from cmpm.problems.column import ColumnCase, exact_displacement, run_column


@pytest.mark.parametrize("load", ["default", "large"])
def test_lambert_w_displacement_is_the_integral_of_the_hencky_stretch(load):
    """u_y(Y) = ∫0^Y (λ − 1) dY' with λ the root of M ln λ / λ = −ρ g (H − Y), solved by
    bracketing (independent of the Lambert W form)."""
    case = ColumnCase(load=load, strain="finite", nu=0.2)
    a = case.density * case.g / case.M

    def stretch(y):
        q = a * (case.H - y)
        return brentq(lambda lam: np.log(lam) / lam + q, 1e-3, 1.0) if q > 0 else 1.0

    Y = np.array([0.0, 7.0, 25.0, 43.0, 50.0])
    u = [quad(lambda y: stretch(y) - 1.0, 0.0, yy, epsabs=1e-12)[0] for yy in Y]
    assert np.allclose(exact_displacement(case, Y), u, rtol=1e-8, atol=1e-10)


def test_the_column_compacts_to_about_half_its_height_and_cpdi_converges():
    """E = 10 kPa in 40 steps: the top falls by ~26 m of 50 (the small-strain answer would
    be 100 m, through the base); CPDI's stress and displacement errors fall with h."""
    r16 = run_column(ColumnCase(cells=16, load="large", basis="cpdi", strain="finite"))
    top = r16.result.points.position[:, 1].max()
    assert 0.45 * 50 < top < 0.55 * 50
    rows = run_benchmark(
        "column_finite",
        [Method("q4", "knon", rec, basis="cpdi", solution="newton", strain="finite")
         for rec in ("standard", "cmpm")],
        quick=True,
    )  # fmt: skip
    for row in rows:
        assert not row.diverged and row.rate > 1.2, (row.method.label, row.rate)
        disp = [m.displacement for m in row.measures]
        assert disp[-1] < 0.3 * disp[0], disp  # about second order


def test_every_basis_runs_the_large_compaction_through_the_fixed_base():
    """B-splines with the edge extrapolation, GIMP and CPDI keep every point in the grid
    while the column halves; no NaN, the stresses stay within 4 % of ρ g H."""
    for basis in ("gimp", "cpgimp", "cpdi", "cpdi2", "bspline"):
        r = run_column(ColumnCase(cells=16, load="large", basis=basis, strain="finite"))
        assert np.all(np.isfinite(r.result.points.stress)), basis
        assert r.result.points.position[:, 1].min() > 0.0, basis
        if basis != "gimp":  # uGIMP keeps its domains while the points close up (docs)
            assert r.summary.max < 0.04, (basis, r.summary.max)
