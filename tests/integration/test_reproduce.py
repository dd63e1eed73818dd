import contextlib
import csv
import gzip
import hashlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from cmpm.cli import main


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    """One `cmpm reproduce` run for the module: (output folder, printed text)."""
    out = tmp_path_factory.mktemp("reproduce") / "rep"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["reproduce", "--out", str(out)]) == 0
    return out, buf.getvalue()


def test_reproduce_writes_every_figure_table_and_report(reproduced):
    out, printed = reproduced
    assert "[30/30]" in printed
    for name in ("fig2_in_cell_stress", "fig8_q4_radial_stress", "fig9_mpa_q4", "fig10_q8"):
        png = (out / f"{name}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    report = (out / "report.md").read_text()
    assert "MP-A" in report and "| q4 | kconst | grid | cmpm | 0.35 |" in report
    with open(out / "errors.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 30 * 5
    # the table agrees with the property the tests assert: Q4 kconst CMPM >= 5x better
    get = {
        (r["element"], r["stiffness"], r["bc"], r["recovery"], r["nu"], r["step"]): float(r["rms"])
        for r in rows
    }
    for step in "12345":
        for nu in ("0.35", "0.49"):
            std = get[("q4", "kconst", "grid", "standard", nu, step)]
            cm = get[("q4", "kconst", "grid", "cmpm", nu, step)]
            assert std >= 5 * cm
    assert np.isfinite(list(get.values())).all()
    assert not list(out.glob(".*"))  # no temporary files left


def test_paper_mode_reproduces_the_pre_newton_tables(reproduced):
    """The paper's one-solve-per-step mode survived the Newton rewrite and the performance
    work unchanged: every CSV of `cmpm reproduce` equals the one the code wrote before
    Newton existed (commit daf32fc, stored gzipped; each is checked against its recorded
    sha256 first, so the reference cannot drift).  Text fields must be identical and
    numbers equal to 1e-9 of the largest magnitude in their column (a column of small
    differences amplifies round-off): only a reordered sum may differ, never a number of
    the paper.  Exempt: the B-spline rows of the method comparison (not a method of the
    paper), which changed on purpose when the ghost spline beyond a grid edge became a
    linear extrapolation (linear reproduction up to the edge; its own tests in
    tests/unit/test_bases.py)."""
    data = Path(__file__).parents[1] / "data"
    ref = json.loads((data / "reproduce_before_newton.json").read_text())
    out, _ = reproduced
    for name, digest in ref["files"].items():
        old = gzip.decompress((data / "reproduce_before_newton" / f"{name}.gz").read_bytes())
        assert hashlib.sha256(old).hexdigest() == digest, name
        new = (out / name).read_bytes()
        if new == old:
            continue
        a, b = old.decode().splitlines(), new.decode().splitlines()
        assert len(a) == len(b) and a[0] == b[0], name
        rows_a = [r.split(",") for r in a[1:]]
        rows_b = [r.split(",") for r in b[1:]]
        scale = [max((_num(r[c]) for r in rows_a), default=0.0) for c in range(len(rows_a[0]))]
        for ra, rb in zip(rows_a, rows_b, strict=True):
            assert len(ra) == len(rb), (name, ra, rb)
            if name == "compare.csv" and ra[1] == "bspline":
                assert ra[:5] == rb[:5] and np.isfinite(float(rb[5])), (ra, rb)
                continue
            for c, (x, y) in enumerate(zip(ra, rb, strict=True)):
                if x != y:  # a differing field must be a number, equal to 1e-9 of its column
                    assert abs(float(x) - float(y)) <= 1e-9 * scale[c], (name, ra, rb)


def _num(field: str) -> float:
    try:
        return abs(float(field))
    except ValueError:
        return 0.0
