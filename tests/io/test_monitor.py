"""Monitored stress paths: the nearest points, their stresses every step, p and q."""

import json

import numpy as np
import pytest

from cmpm.cli import main
from cmpm.monitor import nearest_points, p_q, read

from .test_run import ROOT


def test_p_and_q_of_known_states():
    s = np.array([[-100.0, -100.0, -100.0, 0.0],  # isotropic compression
                  [-100.0, -300.0, -100.0, 0.0],  # triaxial compression, σ1 − σ3 = 200
                  [0.0, 0.0, 0.0, 50.0]])  # simple shear τ = 50: q = √3 τ  # fmt: skip
    p, q = p_q(s)
    assert np.allclose(p, [100.0, 500.0 / 3.0, 0.0])
    assert np.allclose(q, [0.0, 200.0, np.sqrt(3.0) * 50.0])


def test_nearest_points():
    x = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    assert nearest_points(x, [[0.9, 0.2], [0.1, 0.8]]).tolist() == [1, 2]
    assert nearest_points(x, []).size == 0


def test_monitored_rows_are_the_points_of_the_written_steps(tmp_path):
    text = (ROOT / "examples" / "column.toml").read_text()
    assert "checkpoint_every = 5" in text
    case = tmp_path / "col.toml"
    watch = "checkpoint_every = 5\nmonitor = [[0.5, 5.0], [1.0, 45.0]]"
    case.write_text(text.replace("checkpoint_every = 5", watch))
    out = tmp_path / "out"
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 0
    cols = read(out / "monitor.csv")
    assert cols["step"].size == 2 * 20 and set(cols["monitor"]) == {0.0, 1.0}
    for step in (5, 20):  # the point tables of the written steps hold the same numbers
        lines = (out / f"points_{step:05d}.csv").read_text().splitlines()
        head = lines[0].split(",")
        rows = [ln.split(",") for ln in lines[1:]]
        for k in (0, 1):
            sel = (cols["step"] == step) & (cols["monitor"] == k)
            pid = int(cols["point"][sel][0])
            row = rows[pid]
            for name in ("sigma_xx", "sigma_yy", "x", "y"):
                assert float(row[head.index(name)]) == cols[name][sel][0]
            for name in ("u_x", "u_y"):  # the displacement since the start of the run
                assert float(row[head.index(name)]) == pytest.approx(cols[name][sel][0], abs=1e-12)
    summary = json.loads((out / "summary.json").read_text())["monitor"]
    assert [m["monitor"] for m in summary] == [0, 1]
    for m in summary:
        sel = cols["monitor"] == m["monitor"]
        u = np.hypot(cols["u_x"][sel], cols["u_y"][sel])
        assert m["max_displacement"] == pytest.approx(u.max()) and u.max() > 0
    # self-weight grows linearly: monotone paths do not oscillate
    assert all(abs(v) < 1e-9 * 1e3 for m in summary for v in m["oscillation"].values())
    if __import__("importlib.util").util.find_spec("matplotlib"):
        assert main(["plot", str(out), "--paths"]) == 0
        assert (out / "stress_paths.png").stat().st_size > 10_000
