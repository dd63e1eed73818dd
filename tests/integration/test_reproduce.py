import csv

import numpy as np

from cmpm.cli import main


def test_reproduce_writes_every_figure_table_and_report(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["reproduce", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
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
