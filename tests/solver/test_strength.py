"""Strength reduction against a closed form: the Tresca thick cylinder under a fixed
internal pressure p fails when su/F reaches the su of its limit pressure (Hill):
p_lim = 2 su ln(b / a), so the factor of safety is exactly p_lim(su) / p."""

import math

import pytest

from cmpm import (
    CmpmInputError,
    MaterialPoints,
    PrescribedDisplacement,
    Problem,
    Settings,
    StructuredGrid,
    SurfaceTraction,
    get_kinematics,
)
from cmpm.materials import MohrCoulomb, Tresca, VonMises
from cmpm.strength import factor_of_safety, reduced


def _cylinder(p, su=10.0, cells=12):
    a, b = 0.5, 1.1
    grid = StructuredGrid.rectangle(a, b, 0.0, (b - a) / cells, cells, 1, "q4")
    kin = get_kinematics("axisymmetric")
    pts = MaterialPoints.fill(grid, kin)
    bcs = [PrescribedDisplacement(grid.nodes_on(s), 1) for s in ("bottom", "top")]
    load = SurfaceTraction.on_side(grid, "left", pressure=p / 4)
    return Problem(grid, pts, kin, Tresca(5000.0, 0.49, su), bcs, tractions=[load], n_steps=4)


def test_the_factor_of_safety_of_the_tresca_cylinder_is_hills():
    su, a, b = 10.0, 0.5, 1.1
    p = 0.8 * 2.0 * su * math.log(b / a)  # exact factor of safety 1.25
    fos = factor_of_safety(_cylinder(p), Settings("knon", locking="bbar", max_cutbacks=2),
                           lo=1.0, hi=1.6, tolerance=0.01)  # fmt: skip
    assert abs(fos.factor - 1.25) < 0.03 and fos.bracket[1] - fos.bracket[0] <= 0.01
    assert fos.trials[0].converged and not fos.trials[1].converged
    assert fos.result is not None and fos.result.points.state["eps_q"].max() > 0


def test_the_bracket_is_checked():
    p = 0.8 * 2.0 * 10.0 * math.log(1.1 / 0.5)
    with pytest.raises(CmpmInputError, match="lo"):
        factor_of_safety(
            _cylinder(p), Settings("knon", locking="bbar", max_cutbacks=1), lo=2.0, hi=3.0
        )
    with pytest.raises(CmpmInputError, match="hi"):
        factor_of_safety(
            _cylinder(p), Settings("knon", locking="bbar", max_cutbacks=1), lo=0.5, hi=0.9
        )


def test_reduction_divides_c_and_the_tangents():
    mc = reduced(MohrCoulomb(1e4, 0.3, 10.0, 30.0, 10.0), 2.0)
    assert mc.c == 5.0 and math.isclose(math.tan(math.radians(mc.phi)),
                                        math.tan(math.radians(30.0)) / 2)  # fmt: skip
    assert math.isclose(math.tan(math.radians(mc.psi)), math.tan(math.radians(10.0)) / 2)
    assert reduced(Tresca(1e4, 0.3, 8.0), 4.0).su == 2.0
    assert reduced(VonMises(1e4, 0.3, 8.0), 2.0).sigma_y == 4.0


def test_cmpm_fos_on_the_plastic_cylinder_example(tmp_path, capsys):
    """The example's pressure is 0.9 of Hill's limit: the factor of safety is 1/0.9 (its
    Q4 points without B-bar at ν = 0.49 lock a little: ~2 % above)."""
    import json

    from cmpm.cli import main

    from ..io.test_run import ROOT

    out = tmp_path / "fos"
    argv = ["fos", str(ROOT / "examples" / "plastic_cylinder.toml"), "--lo", "0.9", "--hi",
            "1.4", "--tolerance", "0.01", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    s = json.loads((out / "summary.json").read_text())
    assert 1 / 0.9 - 0.01 < s["factor_of_safety"] < 1.04 / 0.9
    assert (out / "fos_trials.csv").exists() and (out / "points_mechanism.csv").exists()
    assert "factor of safety" in capsys.readouterr().out
    assert main(["fos", str(ROOT / "examples" / "plastic_cylinder.toml"), "--lo", "3",
                 "--hi", "4", "--out", str(tmp_path / "x")]) == 2  # fmt: skip


def test_the_case_section_sets_the_bracket_and_run_says_it_does_not_use_it(tmp_path, caplog):
    import json
    import logging

    from cmpm.cli import main

    from ..io.test_run import ROOT

    text = (ROOT / "examples" / "plastic_cylinder.toml").read_text()
    case = tmp_path / "c.toml"
    case.write_text(text + "\n[strength_reduction]\nlo = 1.0\nhi = 1.3\ntolerance = 0.02\n")
    out = tmp_path / "fos"
    assert main(["fos", str(case), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["trials"][0]["factor"] == 1.0 and s["trials"][1]["factor"] == 1.3
    assert s["tolerance"] == 0.02
    with caplog.at_level(logging.WARNING):
        assert main(["run", str(case), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    assert "cmpm fos" in caplog.text


def test_a_strength_reduction_stage_after_the_loading_stage_finds_hills_factor():
    """Stage 1 applies the pressure at full strength (elastic: 0.8 of the limit); the
    strength-reduction stage then ramps F over its steps from that state: the same exact
    factor 1.25, the displacement measured from the end of stage 1, and the loading stage
    run once (not per trial)."""
    from dataclasses import replace

    from cmpm.problem import Stage
    from cmpm.solver import quasistatic

    su, a, b = 10.0, 0.5, 1.1
    p = 0.8 * 2.0 * su * math.log(b / a)
    one = _cylinder(p)
    srm = Stage(n_steps=4, displacements=one.displacements, strength_reduction=True)
    staged = replace(one, stages=[srm])
    calls = []
    orig = quasistatic.run

    def counting(problem, *args, **kw):
        calls.append(len(problem.all_stages))
        return orig(problem, *args, **kw)

    quasistatic.run = counting
    try:
        fos = factor_of_safety(staged, Settings("knon", locking="bbar", max_cutbacks=2),
                               lo=1.0, hi=1.6, tolerance=0.01)  # fmt: skip
    finally:
        quasistatic.run = orig
    assert calls == [1]  # the loading stage alone, once
    assert abs(fos.factor - 1.25) < 0.03 and fos.bracket[1] - fos.bracket[0] <= 0.01
    assert fos.result is not None and len(fos.result.steps) >= 4
    assert all(s.stage == 1 for s in fos.result.steps)
    stable = [t for t in fos.trials if t.converged]
    assert stable and all(t.max_displacement < 0.05 for t in stable)


def test_a_strength_reduction_stage_is_the_last_of_several():
    from cmpm import config
    from tests.io.test_config import _raw

    raw = _raw("staged_column")
    raw["stages"][-1]["type"] = "strength_reduction"
    with pytest.raises(CmpmInputError, match="has no loads"):
        config.resolve(raw)
    raw["stages"][-1].pop("loads")
    case = config.resolve(raw)  # a reduction stage after the K0 stage: accepted
    assert config.build_problem(case).all_stages[-1].strength_reduction
    raw = _raw("staged_column")
    raw["stages"].insert(0, {**raw["stages"][-1], "type": "strength_reduction"})
    raw["stages"][0].pop("loads")
    with pytest.raises(CmpmInputError, match="must be the last stage"):
        config.resolve(raw)
