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


# -- progressive failure of a softening slope ------------------------------------------------
def _progressive(tmp_path, creep_steps=None):
    import tomllib

    from cmpm import config

    raw = tomllib.loads((ROOT / "examples" / "slope_progressive.toml").read_text())
    if creep_steps is not None:
        raw["stages"][1]["steps"] = creep_steps
    raw["output"]["every"] = 10
    path = tmp_path / "slope.toml"
    path.write_text(config.dumps(config.resolve(raw)))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    from cmpm.monitor import read

    return summary, read(out / "monitor.csv"), out


def _displacement(cols, k):
    sel = cols["monitor"] == k
    return cols["time"][sel], (cols["u_x"][sel] ** 2 + cols["u_y"][sel] ** 2) ** 0.5


def test_a_softening_slope_stands_under_gravity_then_fails(tmp_path):
    """The first 30 s of the example: the slope stands when gravity is applied (its peak
    factor of safety is ~1.1), then the softening failure forms and moves metres."""
    summary, cols, _ = _progressive(tmp_path, creep_steps=20)
    t, crest = _displacement(cols, 0)
    assert crest[t <= 10.0].max() < 0.05  # gravity stage: centimetres
    assert crest[-1] > 1.0 and _displacement(cols, 1)[1][-1] > 1.0  # a mechanism moves
    m = summary["motion"]
    assert m["mass_end"] == pytest.approx(m["mass_start"], rel=1e-14)
    assert m["failed_volume"] > 50.0 and m["runout"] > 1.0
    assert summary["time"] == 30.0


@pytest.mark.slow
def test_a_softening_slope_flows_through_many_cells_and_slows(tmp_path):
    """The whole example: the failed mass travels more than 5 cells, the velocity of the
    mid-slope point falls as the slope flattens, every stress stays finite, no mass is
    lost."""
    import numpy as np

    summary, cols, out = _progressive(tmp_path)
    t, mid = _displacement(cols, 1)
    assert mid[-1] > 5.0 and summary["motion"]["runout"] > 5.0  # h = 1 m cells
    assert np.all(np.diff(mid) > -1e-3)  # it keeps moving out, never back
    v = np.diff(mid) / np.diff(t)
    late = v[t[1:] > t[-1] - 50.0].mean()
    assert late < 0.8 * v.max()
    m = summary["motion"]
    assert m["mass_end"] == pytest.approx(m["mass_start"], rel=1e-14)
    last = sorted(out.glob("points_*.csv"))[-1]
    data = np.genfromtxt(last, delimiter=",", names=True)
    assert np.all(np.isfinite(data["sigma_xx"])) and np.all(np.isfinite(data["eps_q"]))
    assert data["eps_q"].max() > 0.005  # points at the residual strength


@pytest.mark.slow
def test_vertical_cut_stability_number_against_the_limit_analysis_bounds(tmp_path):
    """Strength reduction of the Tresca vertical cut: N = F γH/su converges from above
    towards the bounds 3.64 <= γH_c/su <= 3.83; at h = H/20 (3.99 measured) it must lie
    above the lower bound and within 5 % of the upper one."""
    out = tmp_path / "cut"
    assert main(["fos", str(ROOT / "examples" / "vertical_cut.toml"), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    N = summary["factor_of_safety"] * 20.0 * 10.0 / 60.0
    assert 3.64 < N < 1.05 * 3.83
