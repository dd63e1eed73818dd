"""cmpm run: outputs, VTU read-back, kill-and-resume, Ctrl-C, examples, plot."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cmpm import CmpmInputError, config
from cmpm.cli import main
from cmpm.runner import load_checkpoint

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted(p for p in (ROOT / "examples").glob("*.toml")
                  if not p.name.endswith(".sweep.toml"))  # fmt: skip


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_every_example_runs_and_meets_its_analytic_solution(path, tmp_path):
    out = tmp_path / path.stem
    assert main(["run", str(path), "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "complete"
    errors = summary["errors"]
    if not errors:  # no closed form declared: staged_column, checked below
        pass
    elif errors["solution"] == "lame_displacement":
        assert errors["steps"][0]["rms"] < 0.01  # step 1, CMPM
    elif errors["solution"] == "tresca_cylinder":  # CMPM strain, 18 cells (docs/verification)
        assert errors["rms_sigma_r"] < 0.1 and errors["rms_sigma_theta"] < 0.1
        assert abs(errors["plastic_radius"] - errors["plastic_radius_exact"]) < 0.6 / 18
    elif (
        errors["solution"] == "prandtl_footing"
        and config.load(path)["analysis"]["strain"] == "finite"
    ):  # pushed to 0.75 B on h = B/4 (docs/finite-strain): the curve scatters by ±0.5 su
        # from cell crossing (its values differ between round-off trajectories: kernel
        # backend, CPU), so check the whole curve: above 2 + π at every step, and higher
        # over the second half (embedding: 0.79-0.88 su higher in six trajectories)
        with open(out / "reactions.csv", newline="") as fh:
            rows = [r for r in csv.DictReader(fh) if r["type"] == "surface"]
        q = np.array([-float(r["Fy"]) for r in rows]) / 0.5 / 10.0  # / (B/2) / su
        n = config.load(path)["analysis"]["steps"]
        assert q.size == n and np.all(q > errors["prandtl"])
        assert q[n // 2 :].mean() > q[: n // 2].mean() + 0.5
    elif errors["solution"] == "prandtl_footing":  # uniform h = B/10, from above
        drained = "N_c" in errors["measure"]  # c N_c converges more slowly (docs/plasticity)
        assert 0.0 < errors["error"] < (0.3 if drained else 0.15)
    elif errors["solution"] == "surcharge":
        assert errors["rms"] < 1e-10  # kconst, load on the fixed boundary: exact
    elif errors["solution"] == "elastica":  # 2 cells across the beam: ~1.5 % (shear, h)
        assert 0.0 < errors["error"] < 0.03
    elif errors["solution"] == "element_test":  # homogeneous: the failure state exactly
        assert errors["max"] < 1e-9
    else:
        assert errors["rms"] < 0.02
    assert (out / "case.resolved.toml").exists()
    assert config.load(out / "case.resolved.toml") == config.load(path)


def test_vtu_reads_back_with_the_same_fields(tmp_path):
    meshio = pytest.importorskip("meshio")
    out = tmp_path / "col"
    assert (
        main(["run", str(ROOT / "examples" / "column.toml"), "--out", str(out), "--no-progress"])
        == 0
    )
    m = meshio.read(out / "points_00020.vtu")
    with open(out / "points_00020.csv") as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(out / "points_00020.csv", delimiter=",", skiprows=1)
    for name in ("sigma_yy", "sigma_xx", "eps_yy", "volume", "mass", "cell", "material"):
        assert np.allclose(m.point_data[name], data[:, header.index(name)], rtol=1e-10)
    assert np.allclose(m.points[:, 1], data[:, header.index("y")], rtol=1e-10)
    g = meshio.read(out / "grid_00020.vtu")
    assert g.cells[0].type == "quad" and g.point_data["du"].shape[1] == 3
    pvd = (out / "points.pvd").read_text()
    assert pvd.count("<DataSet") == 4 and "points_00005.vtu" in pvd


def _long_case(tmp_path, steps=60):
    text = (ROOT / "examples" / "column.toml").read_text()
    text = text.replace("steps = 20", f"steps = {steps}")
    text = text.replace("cells = [1, 32]", "cells = [1, 1500]")
    text = text.replace("checkpoint_every = 5", "checkpoint_every = 1")
    text = text.replace("\nevery = 5", "\nevery = 10")
    text = text.replace("[output]\n", "[output]\nmonitor = [[0.4, 10.0], [1.2, 40.0]]\n")
    text = text.replace('formats = ["csv", "vtu"]', 'formats = ["csv"]')
    text = text.replace('mode = "paper"', 'mode = "newton"')  # the load factor is run state
    p = tmp_path / "long.toml"
    p.write_text(text)
    return p


def _final(out):
    ck = load_checkpoint(out / "checkpoint.npz")
    return ck


def _wait_for_step(out, step, proc, timeout=120):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc.poll() is not None:
            return False
        ck = out / "checkpoint.npz"
        if ck.exists():
            try:
                if load_checkpoint(ck).step >= step:
                    return True
            except Exception:  # being replaced atomically right now
                pass
        time.sleep(0.02)
    return False


def _cmpm(*args):
    return [sys.executable, "-m", "cmpm.cli", *args]


def test_kill_and_resume_is_bit_for_bit(tmp_path):
    case = _long_case(tmp_path)
    ref = tmp_path / "ref"
    assert main(["run", str(case), "--out", str(ref), "--no-progress"]) == 0
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        _cmpm("run", str(case), "--out", str(out), "--no-progress"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    reached = _wait_for_step(out, 15, proc)
    proc.kill()
    proc.wait()
    assert reached, "the run finished before it could be killed"
    killed_at = load_checkpoint(out / "checkpoint.npz").step
    assert 15 <= killed_at < 60
    assert not (out / "summary.json").exists()  # a killed run does not look complete
    p = subprocess.run(
        _cmpm("run", "--resume", str(out), "--no-progress"), capture_output=True, text=True
    )
    assert p.returncode == 0, p.stderr
    a, b = _final(ref), _final(out)
    assert a.step == b.step == 60
    for name in ("position", "volume", "stress", "strain", "mass"):
        assert np.array_equal(getattr(a.points, name), getattr(b.points, name)), name
    assert (ref / "points_00060.csv").read_bytes() == (out / "points_00060.csv").read_bytes()
    assert json.loads((out / "summary.json").read_text())["resumed_from"] == killed_at
    assert (ref / "reactions.csv").read_bytes() == (out / "reactions.csv").read_bytes()
    assert (ref / "monitor.csv").read_bytes() == (out / "monitor.csv").read_bytes()


@pytest.mark.skipif(os.name != "posix", reason="SIGINT semantics")
def test_ctrl_c_stops_cleanly_and_resumes(tmp_path):
    case = _long_case(tmp_path)
    out = tmp_path / "int"
    proc = subprocess.Popen(
        _cmpm("run", str(case), "--out", str(out), "--no-progress"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # a shell's background job ignores SIGINT and its children inherit that (Python
        # then installs no KeyboardInterrupt handler): give the run the default, as a
        # terminal would
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    assert _wait_for_step(out, 5, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "--resume" in err
    status = json.loads((out / "status.json").read_text())
    assert status["status"] == "interrupted"
    assert load_checkpoint(out / "checkpoint.npz").step == status["completed_steps"]
    assert main(["run", "--resume", str(out), "--no-progress"]) == 0
    assert json.loads((out / "status.json").read_text())["status"] == "complete"


def test_existing_output_folder_is_not_overwritten(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    assert main(["run", str(ROOT / "examples" / "surcharge.toml"), "--out", str(out)]) == 2
    assert "--resume, --overwrite" in capsys.readouterr().err


def test_plot_profile_and_history(tmp_path):
    out = tmp_path / "s"
    assert (
        main(["run", str(ROOT / "examples" / "surcharge.toml"), "--out", str(out), "--no-progress"])
        == 0
    )
    assert main(["plot", str(out), "--field", "sigma_yy"]) == 0
    assert (out / "profile_sigma_yy_00010.png").stat().st_size > 5000
    assert main(["plot", str(out), "--field", "sigma_yy", "--history", "3"]) == 0
    assert (out / "history_sigma_yy_3.png").exists()
    assert main(["plot", str(out), "--field", "sigma_yz"]) == 2


def test_checkpoint_round_trips_every_point_field(tmp_path):
    from cmpm.runner import save_checkpoint
    from cmpm.solver.quasistatic import RunState

    case = config.load(ROOT / "examples" / "column_cpdi.toml")
    pts = config.build_problem(case).points
    pts.state["kappa"] = np.arange(pts.n, dtype=float)
    pts.domain[:, 0, 1] = 0.01  # sheared, as CPDI domains become
    st = RunState(3, pts, [np.ones((2, 2))], [])
    save_checkpoint(tmp_path / "c.npz", st)
    back = load_checkpoint(tmp_path / "c.npz")
    assert back.step == 3 and np.array_equal(back.surface_markers[0], np.ones((2, 2)))
    for name in ("position", "volume", "stress", "strain", "material", "mass", "domain"):
        assert np.array_equal(getattr(back.points, name), getattr(pts, name)), name
    # corners not stored (derived from the domains) are written as the derived ones
    assert np.array_equal(back.points.corner_positions(), pts.corner_positions())
    assert np.array_equal(back.points.state["kappa"], pts.state["kappa"])


def test_a_failing_run_is_marked_failed_and_never_looks_complete(tmp_path, capsys):
    text = (ROOT / "examples" / "surcharge.toml").read_text()
    # no supports at all: the stiffness is singular, the solve fails in step 1
    head, _, rest = text.partition("[[boundary]]")
    loads = rest[rest.index("[[loads]]") :]
    p = tmp_path / "free.toml"
    p.write_text(head + loads)
    out = tmp_path / "o"
    assert main(["run", str(p), "--out", str(out), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "solver failed" in err and "Traceback" not in err
    status = json.loads((out / "status.json").read_text())
    assert status["status"] == "failed" and "singular" in status["message"]
    assert not (out / "summary.json").exists()


def test_newton_run_writes_reactions_iterations_and_displacements(tmp_path):
    """Plane-strain column under gravity with two materials (a von Mises layer that stays
    elastic under its weight, a linear-elastic one): the base reaction is the weight."""
    text = (ROOT / "examples" / "column.toml").read_text()
    text = text.replace('mode = "paper"', 'mode = "newton"').replace("steps = 20", "steps = 4")
    text = text.replace('formats = ["csv", "vtu"]', 'formats = ["csv"]')
    text = text.replace(
        '[[bodies]]\nregion = [0.0, 1.5625, 0.0, 50.0]\nmaterial = "soil"',
        '[[materials]]\nname = "clay"\ntype = "von_mises"\nE = 1000.0\nnu = 0.0\n'
        "sigma_y = 1000.0\ndensity = 0.08\n\n"
        '[[bodies]]\nregion = [0.0, 1.5625, 25.0, 50.0]\nmaterial = "clay"\n'
        'points_per_cell = 2\nplacement = "regular"\n\n'
        '[[bodies]]\nregion = [0.0, 1.5625, 0.0, 25.0]\nmaterial = "soil"',
    )
    p = tmp_path / "two.toml"
    p.write_text(text)
    out = tmp_path / "o"
    assert main(["run", str(p), "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [s["iterations"] for s in summary["newton"]] == [1, 1, 1, 1]
    rows = [line.split(",") for line in (out / "reactions.csv").read_text().splitlines()]
    assert rows[0] == [
        "step", "stage", "boundary", "type", "where", "Fx", "Fy", "ux_mean", "uy_mean"
    ]  # fmt: skip
    bottom = [r for r in rows[1:] if r[4] == "bottom"]
    weight = 0.08 * 10.0 * 1.5625 * 50.0
    for k, r in enumerate(bottom, start=1):
        assert abs(float(r[6]) - weight * k / 4) < 1e-9 * weight
    left = [r for r in rows[1:] if r[4] == "left"]
    assert all(r[6] == "" for r in left)  # the left rollers prescribe x only
    header = (out / "points_00004.csv").read_text().splitlines()[0].split(",")
    assert header[3:5] == ["u_x", "u_y"] and "eps_q" in header and "eps_p_1" in header


def test_staged_example_k0_then_surcharge(tmp_path):
    """examples/staged_column.toml: K0 stage in equilibrium at once, then q adds to σ_yy."""
    out = tmp_path / "staged"
    assert main(["run", str(ROOT / "examples" / "staged_column.toml"), "--out", str(out),
                 "--no-progress"]) == 0  # fmt: skip
    newton = json.loads((out / "summary.json").read_text())["newton"]
    assert newton[0]["iterations"] == 0 and newton[0]["residuals"][0] < 1e-12
    case = config.load(ROOT / "examples" / "staged_column.toml")
    gamma = case["materials"][0]["density"] * 10.0
    q = case["stages"][1]["loads"][0]["pressure"]
    E = case["materials"][0]["E"]
    first = np.genfromtxt(out / "points_00001.csv", delimiter=",", names=True)
    last = np.genfromtxt(out / "points_00006.csv", delimiter=",", names=True)
    Y = first["y"]  # the K0 stage does not move the points
    assert np.allclose(first["sigma_yy"], -gamma * (10.0 - Y), rtol=1e-13)
    assert np.allclose(first["sigma_xx"], 0.5 * first["sigma_yy"], rtol=1e-13)
    scale = gamma * 10.0 + q
    assert np.allclose(last["sigma_yy"], -gamma * (10.0 - Y) - q, atol=scale * scale / E)
    rows = [r.split(",") for r in (out / "reactions.csv").read_text().splitlines()[1:]]
    base = [float(r[6]) for r in rows if r[4] == "bottom"]
    assert base[0] == pytest.approx(gamma * 10.0, rel=1e-12)
    assert base[-1] == pytest.approx(gamma * 10.0 + q, rel=1e-9)


def test_output_smoothing_adds_columns_and_never_feeds_back(tmp_path):
    text = (ROOT / "examples" / "column.toml").read_text().replace("steps = 20", "steps = 2")
    text = text.replace('formats = ["csv", "vtu"]', 'formats = ["csv"]')
    plain, smooth = tmp_path / "plain.toml", tmp_path / "smooth.toml"
    plain.write_text(text)
    smooth.write_text(text.replace("\nevery = 5", '\nevery = 5\nsmoothing = ["dm", "dm_cmpm"]'))
    for p in (plain, smooth):
        assert main(["run", str(p), "--out", str(tmp_path / p.stem), "--no-progress"]) == 0
    a = np.genfromtxt(tmp_path / "plain" / "points_00002.csv", delimiter=",", names=True)
    b = np.genfromtxt(tmp_path / "smooth" / "points_00002.csv", delimiter=",", names=True)
    assert set(b.dtype.names) - set(a.dtype.names) == {
        f"sigma_{c}_{s}" for c in ("xx", "yy", "zz", "xy") for s in ("dm", "dm_cmpm")
    }
    for name in a.dtype.names:  # the run itself is unchanged
        assert np.array_equal(a[name], b[name]), name
    # smoothing maps a field between the points: bounded by the point values' range
    lo, hi = a["sigma_yy"].min(), a["sigma_yy"].max()
    assert np.all((b["sigma_yy_dm"] >= lo - 1e-9) & (b["sigma_yy_dm"] <= hi + 1e-9))
    assert not np.array_equal(b["sigma_yy_dm"], a["sigma_yy"])


def test_interrupt_between_outputs_resumes_with_every_reaction_row(tmp_path, monkeypatch):
    """Points every 5 steps, checkpoints every step: an interrupt at step 7 must leave
    reactions.csv rows 1-7 for the resume, which then matches an uninterrupted run."""
    from cmpm import runner

    text = (ROOT / "examples" / "column.toml").read_text().replace("steps = 20", "steps = 12")
    text = text.replace('mode = "paper"', 'mode = "newton"')
    text = text.replace('formats = ["csv", "vtu"]', 'formats = ["csv"]')
    text = text.replace("checkpoint_every = 5", "checkpoint_every = 1")
    case = tmp_path / "c.toml"
    case.write_text(text)
    ref, out = tmp_path / "ref", tmp_path / "out"
    assert main(["run", str(case), "--out", str(ref), "--no-progress"]) == 0
    real = runner.steps

    def interrupted(*args, **kwargs):
        for k, item in enumerate(real(*args, **kwargs), start=1):
            yield item
            if k == 7:
                raise KeyboardInterrupt

    monkeypatch.setattr(runner, "steps", interrupted)
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 130
    monkeypatch.setattr(runner, "steps", real)
    assert load_checkpoint(out / "checkpoint.npz").step == 7
    assert main(["run", "--resume", str(out), "--no-progress"]) == 0
    assert (ref / "reactions.csv").read_bytes() == (out / "reactions.csv").read_bytes()
    assert (ref / "points_00012.csv").read_bytes() == (out / "points_00012.csv").read_bytes()


def _short_case(tmp_path, steps=6, checkpoint_every=2):
    """The Lamé cylinder example (a per-step analytic table) with a few steps."""
    text = (ROOT / "examples" / "cylinder.toml").read_text()
    case = config.loads(text)
    case["analysis"]["steps"] = steps
    case["output"].update(formats=["csv"], every=1, checkpoint_every=checkpoint_every)
    path = tmp_path / "short.toml"
    path.write_text(config.dumps(case))
    return path


def _interrupt_after(monkeypatch, k):
    from cmpm import runner

    real = runner.steps

    def interrupted(*args, **kwargs):
        for j, item in enumerate(real(*args, **kwargs), start=1):
            yield item
            if j == k:
                raise KeyboardInterrupt

    monkeypatch.setattr(runner, "steps", interrupted)
    return real


def _summary(out):
    return json.loads((out / "summary.json").read_text())


def test_a_run_killed_after_its_last_checkpoint_finishes_its_tail_on_resume(tmp_path):
    case = _short_case(tmp_path)
    out = tmp_path / "o"
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 0
    ref = _summary(out)
    # a kill between the last checkpoint and the commit: no summary, status still running
    (out / "summary.json").unlink()
    (out / "status.json").write_text(json.dumps({"status": "running", "completed_steps": 6}))
    assert main(["run", "--resume", str(out), "--no-progress"]) == 0
    got = _summary(out)
    assert json.loads((out / "status.json").read_text())["status"] == "complete"
    assert got["errors"] == ref["errors"] and got["newton"] == ref["newton"]
    assert [t["step"] for t in got["timings"]] == list(range(1, 7))
    # a committed run is complete: resuming it again does nothing
    assert main(["run", "--resume", str(out), "--no-progress"]) == 0
    assert _summary(out) == got


def test_the_summary_of_a_resumed_run_covers_every_step(tmp_path, monkeypatch):
    case = _short_case(tmp_path)
    ref, out = tmp_path / "ref", tmp_path / "out"
    assert main(["run", str(case), "--out", str(ref), "--no-progress"]) == 0
    real = _interrupt_after(monkeypatch, 3)  # checkpoint at 2: steps 3.. are redone
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 130
    monkeypatch.setattr("cmpm.runner.steps", real)
    assert main(["run", "--resume", str(out), "--no-progress"]) == 0
    a, b = _summary(ref), _summary(out)
    assert b["resumed_from"] == 2
    assert b["errors"] == a["errors"] and len(b["errors"]["steps"]) == 6  # per-step Lamé rows
    assert b["newton"] == a["newton"] and [t["step"] for t in b["timings"]] == list(range(1, 7))


def test_an_interrupt_before_the_first_checkpoint_restarts_on_resume(tmp_path, monkeypatch, capsys):
    case = _short_case(tmp_path, checkpoint_every=5)
    out = tmp_path / "o"
    real = _interrupt_after(monkeypatch, 1)
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 130
    err = capsys.readouterr().err
    assert "before the first checkpoint" in err and "from step 0" in err
    assert not (out / "checkpoint.npz").exists() and (out / "points_00001.csv").exists()
    monkeypatch.setattr("cmpm.runner.steps", real)
    assert main(["run", "--resume", str(out), "--no-progress"]) == 0
    assert "restarting from step 0" in capsys.readouterr().err
    s = _summary(out)
    assert s["resumed_from"] == 0 and len(s["errors"]["steps"]) == 6
    assert json.loads((out / "status.json").read_text())["status"] == "complete"


def test_progress_off_a_terminal_logs_plain_lines(capsys):
    from cmpm.runner import Progress

    p = Progress(50, None, interval=3600.0)  # stderr is captured: not a terminal
    for k in range(1, 51):
        p.update(k, 0.1, 100, 1e-10, 3)
    p.close()
    lines = capsys.readouterr().err.splitlines()
    assert lines[0].startswith("step 1/50: 3 iterations") and lines[1].startswith("step 50/50")
    assert len(lines) == 3 and "\r" not in "".join(lines) and lines[2].startswith("50 steps in")
    quiet = Progress(5, False)
    quiet.update(5, 0.1, 1, 0.0)
    quiet.close()
    assert capsys.readouterr().err == ""


def test_what_run_refuses_before_a_step_is_refused_by_check_and_writes_nothing(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # parquet output without pyarrow
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    text = (ROOT / "examples" / "column.toml").read_text()
    assert 'formats = ["csv", "vtu"]' in text
    case = tmp_path / "column.toml"
    case.write_text(text.replace('formats = ["csv", "vtu"]', 'formats = ["csv", "parquet"]'))
    assert main(["run", str(case), "--check"]) == 2
    assert "output.formats" in capsys.readouterr().err
    out = tmp_path / "never"
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 2
    assert not out.exists()  # nothing written: the retry is not blocked


def _resume_error(out, capsys):
    assert main(["run", "--resume", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    return err


def test_damaged_or_foreign_checkpoints_are_refused_with_one_line(tmp_path, monkeypatch, capsys):
    from cmpm.runner import _digest

    case = _short_case(tmp_path)
    out = tmp_path / "o"
    real = _interrupt_after(monkeypatch, 3)
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 130
    monkeypatch.setattr("cmpm.runner.steps", real)
    ck = out / "checkpoint.npz"
    good = ck.read_bytes()
    arrays = dict(np.load(ck))
    capsys.readouterr()

    ck.write_bytes(good[: len(good) // 2])  # truncated
    assert "not a readable checkpoint" in _resume_error(out, capsys)
    tampered = {**arrays, "stress": arrays["stress"] * 1.01}  # edited, old digest kept
    np.savez(ck, **tampered)
    assert "digest" in _resume_error(out, capsys)
    nan = {**arrays, "stress": np.where(arrays["stress"] != 0, np.nan, 0.0)}
    nan["digest"] = np.frombuffer(_digest(nan), dtype=np.uint8)  # consistent, but NaN
    np.savez(ck, **nan)
    assert "non-finite" in _resume_error(out, capsys)
    huge = {**arrays, "stress": np.zeros((arrays["stress"].shape[0] * 100, 4))}
    huge["digest"] = np.frombuffer(_digest(huge), dtype=np.uint8)
    np.savez(ck, **huge)  # declares far more than the case's points can hold
    assert "declares" in _resume_error(out, capsys)
    # a checkpoint of another case (other point count) in this folder
    other = tmp_path / "other"
    c2 = config.loads(case.read_text())
    c2["grid"]["cells"] = [c2["grid"]["cells"][0] * 2, c2["grid"]["cells"][1]]
    case2 = tmp_path / "c2.toml"
    case2.write_text(config.dumps(c2))
    _interrupt_after(monkeypatch, 3)
    assert main(["run", str(case2), "--out", str(other), "--no-progress"]) == 130
    monkeypatch.setattr("cmpm.runner.steps", real)
    ck.write_bytes((other / "checkpoint.npz").read_bytes())
    capsys.readouterr()
    assert "another case" in _resume_error(out, capsys)
    ck.write_bytes(good)  # the real one resumes
    assert main(["run", "--resume", str(out), "--no-progress"]) == 0


def test_a_non_finite_result_fails_the_run_and_is_not_written(tmp_path, monkeypatch, capsys):
    from cmpm import runner

    case = _short_case(tmp_path)
    out = tmp_path / "o"
    real = runner.steps

    def poisoned(*args, **kwargs):
        for k, (res, st) in enumerate(real(*args, **kwargs), start=1):
            if k == 2:
                st.points.stress[0, 0] = np.nan
            yield res, st

    monkeypatch.setattr(runner, "steps", poisoned)
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 1
    assert "non-finite stress" in capsys.readouterr().err
    assert json.loads((out / "status.json").read_text())["status"] == "failed"
    assert (out / "points_00001.csv").exists() and not (out / "points_00002.csv").exists()


def test_unusable_inputs_and_output_folders_get_one_line_and_exit_2(tmp_path, capsys):
    bad = {
        "nonutf8.toml": b"\xff\xfe[analysis]\n",
        "deep.toml": b"[analysis]\nx = " + b"[" * 3000 + b"]" * 3000 + b"\n",
        "bigint.toml": (ROOT / "examples" / "column.toml").read_bytes().replace(
            b"steps = 20", b"steps = " + b"9" * 400),
        "hugeint.toml": b"[analysis]\nsteps = " + b"9" * 5000 + b"\n",
    }  # fmt: skip
    expect = {"nonutf8.toml": "not UTF-8", "deep.toml": "too deeply",
              "bigint.toml": "analysis.steps", "hugeint.toml": "case file"}  # fmt: skip
    for name, data in bad.items():
        path = tmp_path / name
        path.write_bytes(data)
        assert main(["run", str(path), "--check"]) == 2, name
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and expect[name] in err, (name, err)
    case = str(ROOT / "examples" / "surcharge.toml")
    afile = tmp_path / "afile"
    afile.write_text("x")
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "missing")
    for out, why in ((afile, "is a file"), (dangling, "missing target"),
                     (tmp_path / ("a" * 300), "cannot be used")):  # fmt: skip
        assert main(["run", case, "--out", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and why in err, err
    assert afile.read_text() == "x"


def test_a_live_run_locks_its_folder(tmp_path, capsys):
    case = _long_case(tmp_path)
    out = tmp_path / "live"
    proc = subprocess.Popen(
        _cmpm("run", str(case), "--out", str(out), "--no-progress"),
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        assert _wait_for_step(out, 2, proc)
        for argv in (["run", str(case), "--out", str(out), "--overwrite", "--no-progress"],
                     ["run", "--resume", str(out), "--no-progress"]):  # fmt: skip
            assert main(argv) == 2
            err = capsys.readouterr().err
            assert "in use by a live run" in err and str(proc.pid) in err
    finally:
        proc.kill()
        proc.wait()
    # the killed run's lock died with it: the folder resumes
    assert main(["run", "--resume", str(out), "--no-progress"]) == 0
    assert not (out / ".lock").exists() and not list(out.glob(".*.tmp"))


def test_overwrite_removes_the_previous_run_and_files_follow_the_umask(tmp_path):
    case = _short_case(tmp_path)
    out = tmp_path / "o"
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 0
    assert (out / "points_00006.csv").exists()
    (out / ".points_00099.csv.abc.tmp").write_text("left by a kill")
    (out / "notes.txt").write_text("mine")
    short = config.loads(case.read_text())
    short["analysis"]["steps"] = 3
    case3 = tmp_path / "three.toml"
    case3.write_text(config.dumps(short))
    assert main(["run", str(case3), "--out", str(out), "--overwrite", "--no-progress"]) == 0
    assert not (out / "points_00006.csv").exists() and (out / "points_00003.csv").exists()
    assert (out / "notes.txt").read_text() == "mine"  # not a file the run wrote
    assert not list(out.glob(".*.tmp"))
    mask = os.umask(0)
    os.umask(mask)
    mode = (out / "summary.json").stat().st_mode & 0o777
    assert mode == 0o666 & ~mask


def test_a_grid_node_condition_the_points_left_is_a_loud_warning(tmp_path, caplog):
    # the knon cylinder with its inner displacement on the grid nodes: after the first step
    # the points have left the first node column and the prescribed motion acts on nothing
    case = config.loads((ROOT / "examples" / "cylinder.toml").read_text())
    inner = next(b for b in case["boundary"] if b["type"] == "surface")
    inner["type"] = "displacement"
    case["output"]["formats"] = ["csv"]
    path = tmp_path / "grid_bc.toml"
    path.write_text(config.dumps(case))
    out = tmp_path / "o"
    with caplog.at_level("WARNING"):
        assert main(["run", str(path), "--out", str(out), "--no-progress"]) == 0
    warnings = _summary(out)["warnings"]
    assert len(warnings) == 1 and "no longer carry material" in warnings[0]
    assert "no longer carry material" in caplog.text
    ok = tmp_path / "ok"  # with the surface condition nothing is lost
    assert main(["run", str(ROOT / "examples" / "cylinder.toml"), "--out", str(ok),
                 "--no-progress"]) == 0  # fmt: skip
    assert _summary(ok)["warnings"] == []


def test_plot_takes_one_line_of_a_2d_cloud_and_draws_maps(tmp_path, capsys, rng):
    from cmpm.plots import field_unit, profile_line

    # a 6×4 lattice of points, moved by a small random displacement
    x0, y0 = np.meshgrid(np.arange(6) * 0.5 + 0.25, np.arange(4) * 0.5 + 0.25)
    u = rng.normal(scale=1e-3, size=(2, 24))
    d = {"x": x0.ravel() + u[0], "y": y0.ravel() + u[1], "u_x": u[0], "u_y": u[1]}
    line, c, other, start, n = profile_line(d, ["x", "y"], "x", 0.8)
    assert (c, other, n) == ("x", "y", 4) and start == pytest.approx(0.75)
    assert line.sum() == 6 and np.allclose(y0.ravel()[line], 0.75)  # one row, not a zig-zag
    line, c, *_ = profile_line(d, ["x", "y"], None, None)
    assert c == "x" and line.sum() == 6  # the longer direction, the middle row
    with pytest.raises(CmpmInputError, match="--at"):
        profile_line(d, ["x", "y"], "x", 9.0)
    assert field_unit("sigma_yy") == "kPa" and field_unit("u_x") == "m"
    assert field_unit("eps_q") == "-"
    out = tmp_path / "s"
    assert main(["run", str(ROOT / "examples" / "surcharge.toml"), "--out", str(out),
                 "--no-progress"]) == 0  # fmt: skip
    assert main(["plot", str(out), "--field", "sigma_yy", "--map"]) == 0
    assert list(out.glob("map_sigma_yy_*.png"))
    assert main(["plot", str(out), "--field", "sigma_yy", "--along", "y", "--at", "99"]) == 2


def test_a_run_log_line_cut_short_by_a_kill_is_skipped_on_resume(tmp_path, monkeypatch):
    case = _short_case(tmp_path)
    out = tmp_path / "o"
    real = _interrupt_after(monkeypatch, 3)
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 130
    monkeypatch.setattr("cmpm.runner.steps", real)
    with open(out / "run_log.jsonl", "a") as fh:
        fh.write('{"step": 4, "iterations": ')  # the kill cut the line
    assert main(["run", "--resume", str(out), "--no-progress"]) == 0
    steps = [r["step"] for r in _summary(out)["newton"]]
    assert steps == list(range(1, 7))
    lines = (out / "run_log.jsonl").read_text().splitlines()
    assert [json.loads(x)["step"] for x in lines] == list(range(1, 7))


def test_plot_overlays_the_closed_form_where_the_case_has_one(tmp_path):
    import csv as csv_

    from cmpm.plots import _exact_profile

    out = tmp_path / "col"
    case = ROOT / "examples" / "column.toml"
    text = case.read_text().replace('formats = ["csv", "vtu"]', 'formats = ["csv"]')
    path = tmp_path / "col.toml"
    path.write_text(text)
    assert main(["run", str(path), "--out", str(out), "--no-progress"]) == 0
    last = sorted(out.glob("points_*.csv"))[-1]
    with open(last, newline="") as fh:
        rows = list(csv_.DictReader(fh))
    d = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    exact, solution = _exact_profile(out, d, ["x", "y"], "sigma_yy")
    assert solution == "column"
    c = config.load(path)
    rho, H = c["materials"][0]["density"], c["grid"]["y"][1]
    g = abs(next(ld for ld in c["loads"] if ld["type"] == "gravity")["g"][1])
    y0 = d["y"] - d["u_y"]
    assert np.allclose(exact, -rho * g * (H - y0), rtol=1e-12)  # σ_yy = −ρ g (H − Y)
    assert _exact_profile(out, d, ["x", "y"], "sigma_xx") is None  # no closed form given
    assert main(["plot", str(out), "--field", "sigma_yy"]) == 0


def test_a_finite_strain_run_that_inverts_points_fails_and_says_why(tmp_path, capsys):
    """The top of the finite-strain column pushed down by more than its height in one
    step: every cut-back still inverts points, so the run fails (exit 1, status failed)
    naming the inverted points, and writes no NaN."""
    text = (ROOT / "examples" / "column_finite.toml").read_text()
    text = text.replace("steps = 40", "steps = 1")
    text = text.replace(
        '[[loads]]\ntype = "gravity"',
        '[[boundary]]\ntype = "displacement"\nside = "top"\ncomponent = "y"\n'
        'value = -200.0\n\n[[loads]]\ntype = "gravity"',
    )
    text += "\n[solver]\nmax_cutbacks = 1\n"
    p = tmp_path / "crush.toml"
    p.write_text(text)
    out = tmp_path / "o"
    assert main(["run", str(p), "--out", str(out), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "invert" in err and "Traceback" not in err
    status = json.loads((out / "status.json").read_text())
    assert status["status"] == "failed" and "invert" in status["message"]
    assert not (out / "summary.json").exists()


def test_a_finite_strain_run_resumes_bit_for_bit(tmp_path):
    """F is part of the checkpointed point state: a run stopped after 10 of 40 steps and
    resumed from its checkpoint file ends with the uninterrupted run's stresses and F."""
    from cmpm.runner import save_checkpoint
    from cmpm.solver.quasistatic import run as run_all
    from cmpm.solver.quasistatic import steps

    case = config.load(ROOT / "examples" / "column_finite.toml")
    problem, settings = config.build_problem(case), config.settings(case)
    whole = run_all(problem, settings)
    state = next(st for res, st in steps(problem, settings) if res.step == 10)
    save_checkpoint(tmp_path / "c.npz", state)
    resumed = run_all(problem, settings, state=load_checkpoint(tmp_path / "c.npz", problem))
    for name in ("position", "volume", "stress", "strain"):
        assert np.array_equal(getattr(whole.points, name), getattr(resumed.points, name)), name
    assert np.array_equal(whole.points.state["F"], resumed.points.state["F"])


def _kernel_interrupt():
    """What a Ctrl-C inside a numba parallel kernel looks like to its caller."""
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as ki:
        try:
            raise SystemError("CPUDispatcher(...) returned a result with an exception set") from ki
        except SystemError as exc:
            return exc


def test_interrupted_follows_the_exception_chain():
    from cmpm.errors import interrupted

    assert interrupted(KeyboardInterrupt())
    assert interrupted(_kernel_interrupt())
    assert not interrupted(SystemError("a real one"))
    try:
        try:
            raise ValueError("first")
        except ValueError:
            raise RuntimeError("second")  # noqa: B904 - the implicit __context__ is the point
    except RuntimeError as exc:
        assert not interrupted(exc)


def test_ctrl_c_inside_a_compiled_kernel_stops_cleanly(tmp_path, monkeypatch, capsys):
    """The CI saw a SIGINT land in a numba prange kernel: SystemError from KeyboardInterrupt.
    It must be an interruption (130, status, resume hint), not a failed run."""
    import cmpm.runner as runner

    real = runner.steps

    def steps(*args, **kwargs):
        for s, st in real(*args, **kwargs):
            yield s, st
            if s.step == 3:
                raise _kernel_interrupt()

    monkeypatch.setattr(runner, "steps", steps)
    case = _long_case(tmp_path, steps=6)
    out = tmp_path / "int"
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 130
    err = capsys.readouterr().err
    assert "Traceback" not in err and f"cmpm run --resume {out}" in err
    status = json.loads((out / "status.json").read_text())
    assert status == {"status": "interrupted", "completed_steps": 3}
    assert load_checkpoint(out / "checkpoint.npz").step == 3
    monkeypatch.setattr(runner, "steps", real)
    assert main(["run", "--resume", str(out), "--no-progress"]) == 0
    assert json.loads((out / "status.json").read_text())["status"] == "complete"


def test_a_wrapped_ctrl_c_outside_the_run_loop_exits_130(monkeypatch, capsys):
    import cmpm.cli as cli

    def boom(args):
        raise _kernel_interrupt()

    monkeypatch.setattr(cli, "_cmd_cylinder", boom)
    assert main(["cylinder"]) == 130
    assert "interrupted" in capsys.readouterr().err
    monkeypatch.setattr(cli, "_cmd_cylinder", lambda args: (_ for _ in ()).throw(SystemError("x")))
    with pytest.raises(SystemError):
        main(["cylinder"])
