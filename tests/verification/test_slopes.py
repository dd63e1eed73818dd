"""The Griffiths & Lane (1999) slope: factor of safety by strength reduction against
their published value (~1.4; Bishop-Morgenstern charts 1.38) and against Bishop's
simplified method on the same geometry computed by pyslope (an independent
limit-equilibrium code, run here, not a stored number)."""

import json

import pytest

from cmpm.cli import main

from ..io.test_run import ROOT


@pytest.fixture(scope="module")
def griffiths_lane(tmp_path_factory):
    out = tmp_path_factory.mktemp("fos") / "fos"
    case = ROOT / "examples" / "slope_griffiths_lane.toml"
    assert main(["fos", str(case), "--out", str(out)]) == 0
    return json.loads((out / "summary.json").read_text())


@pytest.mark.slow
def test_griffiths_lane_slope_factor_of_safety(griffiths_lane):
    # h = H/10 gives 1.438 (+2.7 % of 1.4; h = H/20 gives 1.400); a coarse grid stands a
    # little too long, and a borderline trial may go either way between backends: 5 %
    assert abs(griffiths_lane["factor_of_safety"] - 1.4) <= 0.05 * 1.4
    assert griffiths_lane["bracket"][1] - griffiths_lane["bracket"][0] <= 0.02


@pytest.mark.slow
def test_griffiths_lane_slope_against_bishops_method(griffiths_lane):
    pyslope = pytest.importorskip("pyslope")
    slope = pyslope.Slope(height=10, angle=None, length=20)  # 2:1, H = 10 m
    slope.set_materials(pyslope.Material(unit_weight=20, friction_angle=20, cohesion=10,
                                         depth_to_bottom=10))  # fmt: skip
    slope.update_analysis_options(slices=50, iterations=2500)
    slope.analyse_slope()
    bishop = slope.get_min_FOS()
    assert 1.3 < bishop < 1.45  # Bishop-Morgenstern charts: 1.38
    assert abs(griffiths_lane["factor_of_safety"] - bishop) <= 0.05 * bishop
