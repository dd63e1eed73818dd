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


def test_version_and_one_line_argument_errors(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.startswith("cmpm ")
    for argv in (["run", "--bogus"], ["verfy"], ["cylinder", "--element", "q9"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        err = capsys.readouterr().err
        assert exc.value.code == 2
        assert len(err.strip().splitlines()) == 1 and "--help" in err and "usage:" not in err


def test_input_strings_are_echoed_without_terminal_escapes(capsys, tmp_path):
    bad = tmp_path / "\x1b[31mred\x07.toml"
    assert main(["run", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "\x1b" not in err and "\x07" not in err and "\\x1b" in err
    case = tmp_path / "esc.toml"  # a key name from the file, echoed in the key path
    case.write_text('[analysis]\ntitle = "a"\n"\\u001b[2Jbad" = 1\n')
    assert main(["run", str(case)]) == 2
    err = capsys.readouterr().err
    assert "analysis." in err and "\x1b" not in err and "\\x1b[2Jbad" in err


def test_output_piped_into_a_closed_reader_stops_without_a_traceback():
    # a command whose output (10 MB) cannot fit in the pipe: the reader leaves after a line
    script = (
        "import sys, cmpm.cli as c\n"
        "def chatty(argv):\n"
        "    for _ in range(100000):\n"
        "        print('x' * 100)\n"
        "    return 0\n"
        "c._main = chatty\n"
        "sys.exit(c.main([]))\n"
    )
    p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)  # fmt: skip
    assert p.stdout is not None and p.stderr is not None
    p.stdout.readline()
    p.stdout.close()  # the reader goes away (``| head -1``)
    err = p.stderr.read().decode()
    p.stderr.close()
    assert p.wait(timeout=60) == 1
    assert "Traceback" not in err and "BrokenPipe" not in err


def test_the_verbose_flag_is_accepted_before_and_after_the_subcommand():
    from cmpm.cli import build_parser

    p = build_parser()
    assert p.parse_args(["-v", "run", "x.toml"]).verbose
    assert p.parse_args(["run", "x.toml", "-v"]).verbose
    assert not p.parse_args(["run", "x.toml"]).verbose


def test_cylinder_command_does_not_mix_its_files_with_another_runs(tmp_path, capsys):
    from pathlib import Path

    out = tmp_path / "shared"
    case = Path(__file__).resolve().parents[2] / "examples" / "surcharge.toml"
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 0
    before = sorted(p.name for p in out.iterdir())
    assert main(["cylinder", "--steps", "1", "--out", str(out), "--no-plot"]) == 2
    assert "holds files of another run" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == before  # nothing replaced
    from cmpm.cli import build_parser

    cyl = build_parser().parse_args(["cylinder"]).out
    assert cyl != Path("cmpm-out") / "cylinder"  # not `cmpm run examples/cylinder.toml`'s


def test_cmpm_options_that_would_do_nothing_are_refused(tmp_path, capsys):
    out = str(tmp_path / "o")
    for argv, why in (
        (["--cmpm-q8", "quartic17"], "with --recovery standard"),
        (["--recovery", "cmpm", "--cmpm-q8", "quartic17"], "on a q4 grid"),
        (["--recovery", "cmpm", "--element", "q8", "--cmpm-layers", "2"], "on a q8 grid"),
        (["--recovery", "dm", "--cmpm-variant", "blend"], "with --recovery dm"),
    ):
        assert main(["cylinder", *argv, "--no-plot", "--out", out]) == 2
        assert why in capsys.readouterr().err


def test_examples_are_copied_out_of_the_installed_package(tmp_path, capsys):
    from pathlib import Path

    from cmpm import config

    repo = Path(__file__).resolve().parents[2] / "examples"
    target = tmp_path / "ex"
    assert main(["examples", str(target)]) == 0
    names = sorted(p.name for p in target.glob("*.toml"))
    assert names == sorted(p.name for p in repo.glob("*.toml")) and len(names) >= 9
    for n in names:
        assert (target / n).read_text() == (repo / n).read_text()
        if n.endswith(".sweep.toml"):  # a sweep file: valid with its case beside it
            pytest.importorskip("distributed")
            from cmpm.experiments import sweep

            sweep.load(target / n)
            continue
        config.load(target / n)  # each is a valid case as shipped
    capsys.readouterr()
    assert main(["examples", str(target)]) == 2  # never over a user's edited copies
    assert "--overwrite" in capsys.readouterr().err
    assert main(["examples", str(target), "--overwrite"]) == 0
