"""Convergence rates of every method on the analytic benchmarks (docs/verification.md).

One small subclass per benchmark × method states the rate it is expected to reach; the
rate is the least-squares slope of log(RMS error) on log(h) over the refinement levels.
Methods that are known *not* to converge are pinned with ``xfail(strict=True)``, so a
change in either direction shows.  The default run uses the three coarse levels
(``quick``); the ``slow`` marker runs the full four-level studies.
"""

import numpy as np
import pytest

from cmpm.experiments.verification import BENCHMARKS, Method, run_benchmark


class ConvergenceStudy:
    benchmark: str
    method: Method
    expected_rate: float
    tol: float = 0.1  # accepted shortfall of the fitted rate

    def _rows(self, quick):
        return run_benchmark(self.benchmark, [self.method], quick=quick)[0]

    def _check(self, quick):
        row = self._rows(quick)
        assert not row.diverged, f"{self.benchmark} {self.method.label} diverged"
        assert row.rate >= self.expected_rate - self.tol, (row.rate, [m.rms for m in row.measures])

    def test_rate_quick(self):
        self._check(quick=True)

    @pytest.mark.slow
    def test_rate_full(self):
        self._check(quick=False)


def M(el, st, rec):
    return Method(el, st, rec)


# -- cylinder, prescribed displacement, 5 steps ------------------------------------------------
class TestCylinderQ4KconstStandard(ConvergenceStudy):
    benchmark, method, expected_rate = "cylinder", M("q4", "kconst", "standard"), 1.0


class TestCylinderQ4KconstCmpm(ConvergenceStudy):
    benchmark, method, expected_rate = "cylinder", M("q4", "kconst", "cmpm"), 2.3


class TestCylinderQ8KconstStandard(ConvergenceStudy):
    benchmark, method, expected_rate = "cylinder", M("q8", "kconst", "standard"), 1.8


class TestCylinderQ8KconstCmpm(ConvergenceStudy):
    benchmark, method, expected_rate = "cylinder", M("q8", "kconst", "cmpm"), 1.9


class TestCylinderQ8KconstQuartic(ConvergenceStudy):
    benchmark, method, expected_rate = "cylinder", M("q8", "kconst", "cmpm-q17"), 3.5


@pytest.mark.xfail(strict=True, reason="knon: points leave the Gauss points; no convergence")
class TestCylinderQ4KnonStandard(ConvergenceStudy):
    benchmark, method, expected_rate = "cylinder", M("q4", "knon", "standard"), 1.0


@pytest.mark.xfail(strict=True, reason="CMPM cannot remove the knon stiffness error (P17 §4.3)")
class TestCylinderQ4KnonCmpm(ConvergenceStudy):
    benchmark, method, expected_rate = "cylinder", M("q4", "knon", "cmpm"), 1.0


# -- cylinder, internal pressure; plane-strain slab ---------------------------------------------
class TestPressureQ4Standard(ConvergenceStudy):
    benchmark, method, expected_rate = "cylinder_pressure", M("q4", "kconst", "standard"), 1.0


class TestPressureQ4Cmpm(ConvergenceStudy):
    benchmark, method, expected_rate = "cylinder_pressure", M("q4", "kconst", "cmpm"), 2.1


class TestPressureQ8Standard(ConvergenceStudy):
    benchmark, method, expected_rate = "cylinder_pressure", M("q8", "kconst", "standard"), 2.9


class TestPlaneQ4Standard(ConvergenceStudy):
    benchmark, method, expected_rate = "cylinder_plane", M("q4", "kconst", "standard"), 1.0


class TestPlaneQ4Cmpm(ConvergenceStudy):
    benchmark, method, expected_rate = "cylinder_plane", M("q4", "kconst", "cmpm"), 2.1


class TestPlaneQ8Standard(ConvergenceStudy):
    benchmark, method, expected_rate = "cylinder_plane", M("q8", "kconst", "standard"), 3.0


class TestPlaneQ8Cmpm(ConvergenceStudy):
    benchmark, method, expected_rate = "cylinder_plane", M("q8", "kconst", "cmpm"), 2.4


# -- columns --------------------------------------------------------------------------------------
class TestColumnSmallQ4KnonStandard(ConvergenceStudy):
    benchmark, method, expected_rate = "column_small", M("q4", "knon", "standard"), 1.0


class TestColumnLargeQ4KconstCmpm(ConvergenceStudy):
    benchmark, method, expected_rate = "column_large", M("q4", "kconst", "cmpm"), 1.1


@pytest.mark.xfail(strict=True, reason="standard MPM stops converging once points cross cells")
class TestColumnQ4KnonStandard(ConvergenceStudy):
    benchmark, method, expected_rate = "column", M("q4", "knon", "standard"), 1.0


@pytest.mark.xfail(strict=True, reason="knon column: error floor O(strain) of the incremental RHS")
class TestColumnQ4KnonCmpm(ConvergenceStudy):
    benchmark, method, expected_rate = "column", M("q4", "knon", "cmpm"), 1.0


@pytest.mark.xfail(
    strict=True, reason="Q8 knon: 2×2 points per cell give mechanisms once cells empty"
)
class TestColumnQ8KnonStandard(ConvergenceStudy):
    benchmark, method, expected_rate = "column", M("q8", "knon", "standard"), 1.0


# -- quadratic patch -------------------------------------------------------------------------------
class TestPatchQuadraticQ4Standard(ConvergenceStudy):
    benchmark, method, expected_rate = "patch_quadratic", M("q4", "kconst", "standard"), 1.0


@pytest.mark.parametrize(
    "method",
    [
        M("q4", "kconst", "cmpm"),
        M("q8", "kconst", "cmpm"),
        M("q8", "kconst", "standard"),
        M("q8", "kconst", "cmpm-q17"),
    ],
)
def test_quadratic_field_is_exact_for_composite_and_q8(method):
    row = run_benchmark("patch_quadratic", [method], quick=True)[0]
    assert max(m.max for m in row.measures) < 1e-12


def test_cmpm_reduces_error_and_oscillation_where_it_should():
    """CMPM's advantage as numbers: on the kconst cylinder and the small-load column the
    error and the oscillation measure fall by at least 10x."""
    for bench, st in (
        ("cylinder", "kconst"),
        ("column_small", "knon"),
        ("cylinder_plane", "kconst"),
    ):
        std, cm = run_benchmark(bench, [M("q4", st, "standard"), M("q4", st, "cmpm")], quick=True)
        assert std.measures[-1].rms > 10 * cm.measures[-1].rms, bench
        assert std.measures[-1].oscillation > 10 * cm.measures[-1].oscillation, bench


def test_every_benchmark_registered_has_levels():
    for b in BENCHMARKS.values():
        assert len(b.levels) >= 3 and len(b.quick_levels) >= 3
        assert np.all(np.diff(b.levels) > 0)


def test_plastic_patch_is_exact_for_every_q4_method_and_runs_its_own_methods():
    rows = run_benchmark("plastic_patch", quick=True)
    labels = [r.method.label for r in rows]
    assert labels == ["q4-knon-standard", "q4-knon-standard-bbar", "q4-knon-cmpm",
                      "q4-knon-cmpm-bbar"]  # fmt: skip
    for r in rows:  # a homogeneous plastic state: every point at the failure stress
        assert max(m.max for m in r.measures) < 1e-12, r.method.label


def test_q8_loses_the_plastic_patch_as_its_points_leave_the_gauss_positions():
    (row,) = run_benchmark("plastic_patch", [Method("q8", "knon", "standard", solution="newton")])
    # the 2×2 points no longer integrate the quadratic gradients once they move: the
    # error is of the order of the strain (~1 %) amplified by the plastic redistribution
    assert 1e-3 < row.measures[0].max < row.measures[-1].max < 0.5
