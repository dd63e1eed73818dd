"""Time writing one step's point output (CSV, VTU, Parquet) for 10⁴ … 10⁶ points.

Usage::

    python benchmarks/output_timing.py                 # 1e4 1e5 1e6 points
    python benchmarks/output_timing.py --points 1e6 --reference

The table is the runner's point table of a plane-strain block (position, displacement,
stress, strain, volume, mass, cell, material: 18 columns).  ``--reference`` also times
the csv.writer reference the fast CSV rows are tested against.  Files go to a temporary
folder; no timing is asserted anywhere.
"""

from __future__ import annotations

import argparse
import importlib.util
import tempfile
import time
from pathlib import Path


def main() -> None:
    import numpy as np

    from cmpm import MaterialPoints, StructuredGrid, get_kinematics
    from cmpm.io import write_atomic, write_csv
    from cmpm.kernels import backend
    from cmpm.runner import point_table, write_parquet_step
    from cmpm.textfmt import reference_rows
    from cmpm.vtk import VTK_VERTEX, write_vtu

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--points", nargs="+", type=float, default=[1e4, 1e5, 1e6])
    p.add_argument("--reference", action="store_true", help="time the csv.writer reference")
    args = p.parse_args()
    rng = np.random.default_rng(0)
    print(f"kernels: {backend()}")
    print(f"{'points':>9} {'csv s':>8} {'csv MB':>8} {'vtu s':>8} {'vtu MB':>8} "
          f"{'parquet s':>9} {'pq MB':>7} {'ref csv s':>9}")  # fmt: skip
    for n_req in args.points:
        n = max(1, round(np.sqrt(n_req / 4)))
        grid = StructuredGrid.rectangle(0.0, 1.0, 0.0, 1.0, n, n, "q4")
        pts = MaterialPoints.fill(grid, get_kinematics("plane_strain"))
        pts = pts.evolve(stress=rng.normal(size=(pts.n, 4)) * 100,
                         strain=rng.normal(size=(pts.n, 4)) * 1e-3)  # fmt: skip
        u = rng.normal(size=(pts.n, 2)) * 1e-3
        header, cols = point_table(pts, grid.locate(pts.position).cell, False, u)
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp)
            t0 = time.perf_counter()
            write_csv(out / "p.csv", header, cols)
            t1 = time.perf_counter()
            data = {h: c for h, c in zip(header, cols, strict=True) if h not in ("x", "y")}
            write_vtu(out / "p.vtu", pts.position, None, VTK_VERTEX, data)
            t2 = time.perf_counter()
            pq_s = pq_mb = float("nan")
            if importlib.util.find_spec("pyarrow") is not None:
                write_parquet_step(out, 1, header, cols)
                pq_s = time.perf_counter() - t2
                pq_mb = (out / "points_00001.parquet").stat().st_size / 1e6
            ref = float("nan")
            if args.reference:
                t3 = time.perf_counter()
                write_atomic(out / "r.csv", reference_rows(cols))
                ref = time.perf_counter() - t3
            mb = (out / "p.csv").stat().st_size / 1e6
            vmb = (out / "p.vtu").stat().st_size / 1e6
        print(f"{pts.n:>9d} {t1 - t0:>8.3f} {mb:>8.1f} {t2 - t1:>8.3f} {vmb:>8.1f} "
              f"{pq_s:>9.3f} {pq_mb:>7.1f} {ref:>9.3f}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
