"""`cmpm sweep`: validation before any worker, the realisations of parameter grids and
Latin hypercubes, a Dask run that skips finished realisations on a restart, a
realisation re-run alone reproducing its row, and the probability of failure."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cmpm import CmpmInputError
from cmpm.cli import main

pytest.importorskip("gstools")
pytest.importorskip("distributed")

from cmpm.experiments import sweep as sw

ROOT = Path(__file__).resolve().parents[2]


def _files(tmp_path, sweep_text, steps=2):
    case = (ROOT / "examples" / "slope_random.toml").read_text()
    case = case.replace("cells = [30, 12]", "cells = [10, 4]")
    case = case.replace("steps = 5", f"steps = {steps}")
    (tmp_path / "small.toml").write_text(case)
    (tmp_path / "sweep.toml").write_text(sweep_text)
    return tmp_path / "sweep.toml"


RUN = '[sweep]\ncase = "small.toml"\nanalysis = "run"\nrealisations = 4\nseed = 7\n'


@pytest.mark.parametrize(("text", "key"), [
    ('[sweep]\ncase = "small.toml"\nrealisatons = 3\n', "sweep.realisatons"),
    ('[sweep]\ncase = "nope.toml"\nrealisations = 3\n', "sweep.case"),
    ('[sweep]\ncase = "small.toml"\nanalysis = "dance"\nrealisations = 3\n', "sweep.analysis"),
    ('[sweep]\ncase = "small.toml"\n', "sweep"),
    ('[sweep]\ncase = "small.toml"\nrealisations = 3\nmoved = 0\n', "sweep.moved"),
    ('[sweep]\ncase = "small.toml"\n[[sweep.parameters]]\nkey = "materials[0].sv"\n'
     'values = [1.0]\n', "sweep.parameters.key"),
    ('[sweep]\ncase = "small.toml"\n[[sweep.parameters]]\nkey = "materials[0].su"\n'
     'range = [30.0, 20.0]\nsamples = 3\n', "sweep.parameters[0].range"),
    ('[sweep]\ncase = "small.toml"\n[[sweep.parameters]]\nkey = "materials[0].su"\n'
     'values = [-5.0]\n', "sweep"),
])  # fmt: skip
def test_bad_sweeps_are_refused_before_any_worker_with_the_key(tmp_path, capsys, text, key):
    path = _files(tmp_path, text)
    with pytest.raises(CmpmInputError) as exc:
        sw.load(path)
    assert f"invalid {key}" in str(exc.value)
    assert main(["sweep", str(path), "--out", str(tmp_path / "o")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_parameter_grids_and_latin_hypercubes_give_their_realisations(tmp_path):
    text = ('[sweep]\ncase = "small.toml"\nanalysis = "run"\n'
            '[[sweep.parameters]]\nkey = "materials[0].E"\nvalues = [1e4, 2e4]\n'
            '[[sweep.parameters]]\nkey = "materials[0].su"\nrange = [20.0, 30.0]\n'
            'samples = 5\n')  # fmt: skip
    s = sw.load(_files(tmp_path, text))
    assert len(s.realisations) == 10 and all(r.seed is None for r in s.realisations)
    su = np.array([r.values["materials[0].su"] for r in s.realisations[:5]])
    # one sample in each fifth of the range (Latin hypercube)
    assert sorted(np.floor((su - 20.0) / 2.0).astype(int)) == [0, 1, 2, 3, 4]
    assert {r.values["materials[0].E"] for r in s.realisations} == {1e4, 2e4}
    case = sw.case_of(s, s.realisations[7])
    assert case["materials"][0]["E"] == 2e4


def test_a_sweep_skips_finished_realisations_and_one_reruns_alone_bit_for_bit(tmp_path):
    path = _files(tmp_path, RUN)
    out = tmp_path / "out"
    s = sw.load(path)
    seen = []
    rows = sw.run_sweep(s, out, workers=2, progress=lambda d, t, r: seen.append(r["index"]))
    assert sorted(seen) == [0, 1, 2, 3] and [r["index"] for r in rows] == [0, 1, 2, 3]
    assert all(r["status"] == "complete" and r["max_displacement"] > 0 for r in rows)
    # a slope under its weight moves millimetres: no point reaches the 0.1 m of the failed mass
    assert all(r["runout"] == 0.0 and r["failed_volume"] == 0.0 for r in rows)
    assert len({r["seed"] for r in rows}) == 4
    # a stopped sweep: two rows lost; the restart runs exactly those
    for i in (1, 3):
        (out / f"r{i:05d}" / "row.json").unlink()
    seen.clear()
    again = sw.run_sweep(s, out, workers=2, progress=lambda d, t, r: seen.append(r["index"]))
    assert sorted(seen) == [1, 3]

    def strip(rs):
        return [{k: v for k, v in r.items() if k != "seconds"} for r in rs]

    assert strip(rows) == strip(again)
    # one realisation alone, in this process, reproduces its row
    alone = sw.run_one(s, s.realisations[2], tmp_path / "alone")
    assert strip([alone]) == strip(rows)[2:3]
    files = sw.write_results(s, again, out)
    assert "sweep.csv" in files
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] == 4 and summary["probability_of_failure"] == 0.0


def test_the_wilson_interval():
    lo, hi = sw.wilson(5, 10)
    assert abs(lo - 0.2366) < 1e-4 and abs(hi - 0.7634) < 1e-4
    assert sw.wilson(0, 8)[0] == 0.0 and abs(sw.wilson(0, 8)[1] - 0.3244) < 1e-4
    assert all(math.isnan(x) for x in sw.wilson(0, 0))


def test_the_example_sweeps_are_valid():
    for path in sorted((ROOT / "examples").glob("*.sweep.toml")):
        s = sw.load(path)
        assert len(s.realisations) >= 100 and s.analysis == "fos"
        assert main(["sweep", str(path), "--check"]) == 0


def test_cmpm_plot_draws_a_sweep_folder(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "out"
    for i, f in enumerate([1.2, 0.9, 1.5]):
        d = out / f"r{i:05d}"
        d.mkdir(parents=True)
        (d / "row.json").write_text(json.dumps({"index": i, "status": "complete",
                                                "factor": f, "failed": f < 1}))  # fmt: skip
    (out / "sweep.csv").write_text("index\n")
    assert main(["plot", str(out)]) == 0
    assert (out / "sweep.png").stat().st_size > 1000
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "sweep.csv").write_text("index\n")
    assert main(["plot", str(empty)]) == 2


def test_a_failing_realisation_is_recorded_and_the_sweep_goes_on(tmp_path):
    text = ('[sweep]\ncase = "small.toml"\nanalysis = "run"\n[[sweep.parameters]]\n'
            'key = "materials[0].su"\nvalues = [20.0, -1.0, 30.0]\n')  # fmt: skip
    s = sw.load(_files(tmp_path, text))  # the first and last are valid: accepted
    rows = sw.run_sweep(s, tmp_path / "out", workers=1)
    assert [r["status"] for r in rows] == ["complete", "failed", "complete"]
    assert "su" in rows[1]["message"] and rows[1]["materials[0].su"] == -1.0
    sw.write_results(s, rows, tmp_path / "out")
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["complete"] == 2 and summary["failed_runs"] == 1


def test_local_workers_keep_single_threaded_blas_but_not_dasks_malloc_trim():
    """Dask's default MALLOC_TRIM_THRESHOLD_=65536 made the realisations ~40 % slower
    (freed numpy buffers handed back to the system each time): the sweep's workers run
    without it, single-threaded."""
    import os

    client, cluster = sw._client(None, 1, 1)
    try:
        env = list(client.run(lambda: (os.environ.get("MALLOC_TRIM_THRESHOLD_"),
                                       os.environ.get("OMP_NUM_THREADS"))).values())  # fmt: skip
    finally:
        client.close()
        cluster.close()
    assert env == [(None, "1")]


def test_the_failed_mass_is_the_points_that_moved_more_than_the_threshold():
    from cmpm.measures import failed_mass

    u = np.array([[0.05, 0.0], [-0.3, -0.4], [0.2, -0.05], [0.0, -0.09]])
    vol = np.array([1.0, 2.0, 3.0, 4.0])
    assert failed_mass(u, vol, 0.1) == (0.3, 5.0)  # |u| = 0.5 and 0.206: run-out |u_x| 0.3
    assert failed_mass(u, vol, 1.0) == (0.0, 0.0)
