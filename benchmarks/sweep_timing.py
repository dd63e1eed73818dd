"""Sweep overhead: a plain sequential loop over realisations against `cmpm sweep` on a
Dask LocalCluster with 1 and 2 workers, and the memory of each worker.

Usage::

    python benchmarks/sweep_timing.py                 # 16 realisations of a ~1 s run
    python benchmarks/sweep_timing.py --n 32 --cells 12 5

The realisation is `examples/slope_random.toml` on a coarser grid, analysis "run" (the
gravity steps; its random field generated per realisation).  The sequential loop calls
`cmpm.experiments.sweep.run_one` in this process (after one warm-up realisation, so
numba's compiled kernels are loaded); the Dask runs include starting the cluster.
Overhead per realisation = (1-worker time − sequential time) / n.  No timing is asserted
anywhere; the table is for the notes.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _sweep_files(folder: Path, n: int, cells: tuple[int, int]) -> Path:
    case = (ROOT / "examples" / "slope_random.toml").read_text()
    case = case.replace("cells = [30, 12]", f"cells = [{cells[0]}, {cells[1]}]")
    (folder / "case.toml").write_text(case)
    sweep = folder / "sweep.toml"
    sweep.write_text(f'[sweep]\ncase = "case.toml"\nanalysis = "run"\nrealisations = {n}\n'
                     "seed = 11\n")  # fmt: skip
    return sweep


def _worker_rss() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=16, help="realisations")
    p.add_argument("--cells", type=int, nargs=2, default=[20, 8], help="grid cells")
    args = p.parse_args()
    from cmpm.experiments import sweep as sw

    tmp = Path(tempfile.mkdtemp(prefix="cmpm-sweep-bench-"))
    try:
        s = sw.load(_sweep_files(tmp, args.n, tuple(args.cells)))
        sw.run_one(s, s.realisations[0], tmp / "warm")  # compiled kernels loaded
        t0 = time.perf_counter()
        rows = [sw.run_one(s, r, tmp / "seq") for r in s.realisations]
        seq = time.perf_counter() - t0
        per = seq / args.n
        print(f"{args.n} realisations of {per:.2f} s each (sequential, one process)")
        print(f"{'mode':>12} {'seconds':>8} {'speed-up':>8} {'overhead/realisation':>21} "
              f"{'worker MB':>9}")  # fmt: skip
        print(f"{'sequential':>12} {seq:>8.2f} {1.0:>8.2f} {'':>21} {'':>9}")
        for w in (1, 2):
            out = tmp / f"w{w}"
            t0 = time.perf_counter()
            got = sw.run_sweep(s, out, workers=w)
            dt = time.perf_counter() - t0
            assert [r["index"] for r in got] == [r["index"] for r in rows]
            client, cluster = sw._client(None, w, w)  # memory of a worker after a task
            try:
                client.submit(sw.run_one, s, s.realisations[0], tmp / "mem", pure=False).result()
                mb = max(client.run(_worker_rss).values())
            finally:
                client.close()
                cluster.close()
            over = (dt - seq) / args.n if w == 1 else float("nan")
            print(f"{f'dask {w} worker':>12} {dt:>8.2f} {seq / dt:>8.2f} "
                  f"{over:>15.3f} s ({100 * over / per:>3.0f} %) {mb:>9.0f}"
                  if w == 1 else
                  f"{f'dask {w} workers':>12} {dt:>8.2f} {seq / dt:>8.2f} {'':>21} {mb:>9.0f}",
                  flush=True)  # fmt: skip
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
