import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from cmpm import LinearElastic, MaterialPoints, Problem, StructuredGrid, get_kinematics
from cmpm.cli import main
from cmpm.errors import CmpmInputError
from cmpm.grid import PointsOutsideGridError


@pytest.mark.parametrize(
    "argv,field,allowed",
    [
        (["--E", "0"], "E", "> 0"),
        (["--E", "-5"], "E", "> 0"),
        (["--nu", "0.5"], "nu", "-1 < nu < 0.5"),
        (["--nu", "-1"], "nu", "-1 < nu < 0.5"),
        (["--cells-r", "0"], "cells-r", ">= 1"),
        (["--cells-z", "0"], "cells-z", ">= 1"),
        (["--steps", "0"], "steps", ">= 1"),
        (["--steps", "40"], "steps", "outer radius"),
    ],
)
def test_bad_values_exit_2_with_field_value_and_allowed(argv, field, allowed, capsys, tmp_path):
    assert main(["cylinder", "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err
    assert f"invalid {field} = " in err and argv[1] in err and allowed in err
    assert "Traceback" not in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "argv,text",
    [
        (["--bogus"], "unrecognized arguments: --bogus"),
        (["--element", "q9"], "invalid choice: 'q9'"),
        (["--stiffness", "kvar"], "choose from"),
        (["--steps", "two"], "--steps must be an integer"),
    ],
)
def test_unknown_options_exit_2(argv, text, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["cylinder", *argv])
    assert exc.value.code == 2
    assert text in capsys.readouterr().err


def test_console_script_prints_no_traceback(tmp_path):
    p = subprocess.run(
        [sys.executable, "-m", "cmpm.cli", "cylinder", "--nu", "0.7", "--out", str(tmp_path)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert p.returncode == 2
    assert "Traceback" not in p.stderr and "invalid nu = 0.7" in p.stderr


def test_cylinder_run_writes_table_and_summary(tmp_path, capsys):
    out = tmp_path / "cyl"
    assert main(["cylinder", "--steps", "2", "--out", str(out), "--no-plot"]) == 0
    printed = capsys.readouterr().out
    assert "RMS" in printed
    with open(out / "points.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 36
    assert list(rows[0]) == [
        "step", "point", "r", "z", "dsigma_r", "dsigma_z", "dsigma_theta", "dtau_rz",
        "sigma_r", "sigma_z", "sigma_theta", "tau_rz", "dsigma_r_exact",
    ]  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert [e["step"] for e in summary["errors"]] == [1, 2]
    # the CSV and the summary agree on the step-1 error
    s1 = [r for r in rows if r["step"] == "1"]
    d = np.array([float(r["dsigma_r"]) - float(r["dsigma_r_exact"]) for r in s1])
    norm = summary["errors"][0]["norm"]
    assert np.sqrt(np.mean(d**2)) / norm == pytest.approx(summary["errors"][0]["rms"], rel=1e-9)
    # stress totals are the sums of the increments
    s2 = {r["point"]: r for r in rows if r["step"] == "2"}
    for r in s1[:5]:
        tot = float(r["dsigma_r"]) + float(s2[r["point"]]["dsigma_r"])
        assert float(s2[r["point"]]["sigma_r"]) == pytest.approx(tot, rel=1e-9)
    assert not list(out.glob(".*tmp"))


def test_points_outside_grid_rejected_by_problem():
    g = StructuredGrid.rectangle(0, 1, 0, 1, 2, 2)
    pts = MaterialPoints(np.array([[0.5, 0.5], [2.0, 0.5]]), np.ones(2))
    with pytest.raises(PointsOutsideGridError, match="1 point"):
        Problem(g, pts, get_kinematics("plane_strain"), LinearElastic(1, 0.3))


def test_zero_steps_rejected_by_problem():
    g = StructuredGrid.rectangle(0, 1, 0, 1, 2, 2)
    kin = get_kinematics("plane_strain")
    with pytest.raises(CmpmInputError, match="steps"):
        Problem(g, MaterialPoints.fill(g, kin), kin, LinearElastic(1, 0.3), n_steps=0)


def test_verify_quick_writes_tables_and_plots(tmp_path, capsys):
    out = tmp_path / "v"
    assert main(["verify", "cylinder_plane", "patch_quadratic", "--quick", "--out", str(out)]) == 0
    md = (out / "verification.md").read_text()
    assert "### cylinder_plane" in md and "q4-kconst-cmpm" in md
    assert (out / "convergence_cylinder_plane.png").stat().st_size > 5000
    with open(out / "verification.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["benchmark"] for r in rows} == {"cylinder_plane", "patch_quadratic"}


def test_verify_unknown_benchmark_exit_2(capsys):
    assert main(["verify", "colum"]) == 2
    assert "did you mean 'column'" in capsys.readouterr().err


def test_cylinder_method_flags_reach_the_run(tmp_path):
    out = tmp_path / "c"
    argv = ["cylinder", "--basis", "cpdi", "--recovery", "dm_cmpm", "--integration", "gauss",
            "--stiffness", "knon", "--bc", "surface", "--cmpm-layers", "2", "--steps", "2",
            "--out", str(out), "--no-plot"]  # fmt: skip
    assert main(argv) == 0
    case = json.loads((out / "summary.json").read_text())["case"]
    assert (case["basis"], case["recovery"], case["integration"], case["cmpm_layers"]) == (
        "cpdi", "dm_cmpm", "gauss", 2)  # fmt: skip
    from cmpm import CylinderCase

    s = CylinderCase(**case).settings()
    assert s.stiffness_strategy == "knon_gauss" and s.recovery_options["layers"] == 2
    default = tmp_path / "d"
    assert main(["cylinder", "--stiffness", "knon", "--bc", "surface", "--steps", "2",
                 "--out", str(default), "--no-plot"]) == 0  # fmt: skip
    e1 = json.loads((out / "summary.json").read_text())["errors"][1]["rms"]
    e0 = json.loads((default / "summary.json").read_text())["errors"][1]["rms"]
    assert e1 != e0
