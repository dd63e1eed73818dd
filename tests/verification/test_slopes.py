"""The Griffiths & Lane (1999) slope: factor of safety by strength reduction against
their published value (~1.4; Bishop-Morgenstern charts 1.38)."""

import json

import pytest

from cmpm.cli import main

from ..io.test_run import ROOT


@pytest.mark.slow
def test_griffiths_lane_slope_factor_of_safety(tmp_path):
    out = tmp_path / "fos"
    case = ROOT / "examples" / "slope_griffiths_lane.toml"
    assert main(["fos", str(case), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    # h = H/10 gives 1.438 (+2.7 % of 1.4); a coarse grid stands a little too long, and a
    # borderline trial may go either way between the two kernel backends: 5 %
    assert abs(s["factor_of_safety"] - 1.4) <= 0.05 * 1.4
    assert s["bracket"][1] - s["bracket"][0] <= 0.02
