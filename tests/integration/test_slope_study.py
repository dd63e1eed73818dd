"""`cmpm study slope`: every method's factor of safety and smoothness on one slope, the
table and its verdicts, refusals reported instead of dropped."""

import csv
import json

import numpy as np
import pytest

from cmpm import config
from cmpm.cli import main
from cmpm.experiments.methods import Method
from cmpm.experiments.slope_study import markdown, measurement_line, run_study, write
from tests.io.test_config import ROOT


def _coarse_case():
    raw = config.editable(config.load(ROOT / "examples" / "slope_griffiths_lane.toml"))
    raw["grid"]["cells"] = [20, 8]
    return config.resolve(raw)


def test_measurement_line_is_the_column_under_the_middle_of_the_top():
    x, y = np.meshgrid(np.arange(0.25, 12, 0.5), np.arange(0.25, 10, 0.5))
    pos = np.column_stack([x.ravel(), y.ravel()])
    line = measurement_line(pos, 0.5)
    assert np.allclose(pos[line, 0], pos[line[0], 0]) and line.size == 20
    assert abs(pos[line[0], 0] - 6.0) <= 0.25 and np.all(np.diff(pos[line, 1]) > 0)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    case = _coarse_case()
    methods = [
        Method("q4", "knon", "standard", locking="bbar", solution="newton"),
        Method("q4", "knon", "cmpm", locking="bbar", solution="newton"),
        Method("q4", "knon", "standard", solution="newton"),  # locks: F above the bracket
    ]
    outcomes = run_study(case, methods, lo=0.8, hi=2.0, tolerance=0.1)
    out = tmp_path_factory.mktemp("study")
    files = write(outcomes, out, config.build_problem(case), "GL coarse", 1.4)
    return outcomes, out, files


def test_every_method_gets_a_factor_or_its_refusal(study):
    outcomes, _, _ = study
    bbar, cmpm_bbar, plain = outcomes
    for o in (bbar, cmpm_bbar):
        assert 1.2 < o.factor < 1.8 and o.bracket[1] - o.bracket[0] <= 0.1 + 1e-12
        assert o.trials >= 3 and o.iterations > 0 and o.seconds > 0
        # σ_yy grows with depth under gravity: the oscillation is a fraction of the change
        for k in ("points", "dm", "dm_cmpm"):
            assert -1e-12 <= o.line_oscillation[k] < 1.0  # (monotone: 0 to round-off)
        assert np.isfinite(o.path_oscillation) and o.path_oscillation >= 0.0
        assert o.mechanism is not None and o.mechanism.state["eps_q"].max() > 0
    # plain Q4 with isochoric flow locks: stronger than the bracket, said, not dropped
    assert "above the bracket" in plain.message and plain.factor == np.inf


def test_the_table_names_the_smoothest_and_the_closest_and_what_cannot_run(study):
    outcomes, out, files = study
    md = (out / "study_slope.md").read_text()
    assert md == markdown(outcomes, "GL coarse", 1.4)
    assert "Smoothest stress field" in md and "closest to the reference 1.4" in md
    assert "Gauss mapping" in md and "| > 2 | stands at F = 2" in md
    with (out / "study_slope.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["method"] for r in rows] == [o.method.label for o in outcomes]
    assert json.loads((out / "summary.json").read_text())["reference"] == 1.4
    assert "study_slope.csv" in files


def test_an_unknown_method_label_is_refused_with_the_choices(capsys, tmp_path):
    assert main(["study", "slope", "--methods", "q4-knon-cmmp", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--methods" in err and "q4-knon-cmpm" in err and len(err.strip().splitlines()) == 1
