"""Sweep overhead: a plain sequential loop over realisations against `cmpm sweep` on a
Dask LocalCluster with 1 and 2 workers, and the memory of each worker.

Usage::

    python benchmarks/sweep_timing.py                 # 16 realisations of a ~1 s run
    python benchmarks/sweep_timing.py --n 32 --cells 12 5

The realisation is `examples/slope_random.toml` on a coarser grid, analysis "run" (the
gravity steps; its random field generated per realisation).  The sequential loop calls
`cmpm.experiments.sweep.run_one` in this process (after one warm-up realisation, so
numba's compiled kernels are loaded); the Dask runs include starting the cluster.
The Dask runs are timed on a started cluster whose workers have each run one
realisation (start-up, imports and compiled kernels: the "start" column, paid once per
sweep).  Dask workers run single-threaded (numba, MKL, OpenMP: one thread each), so the
overhead per realisation, (1-worker time − sequential time) / n, is taken against the
sequential loop run single-threaded as well (a subprocess with one thread each); the
default-threads loop is shown too.  No timing is asserted anywhere; the table is for the
notes.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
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
    p.add_argument("--sequential", type=Path, help=argparse.SUPPRESS)
    args = p.parse_args()
    from cmpm.experiments import sweep as sw

    if args.sequential:  # the loop alone (in a subprocess with one thread each)
        s = sw.load(args.sequential)
        sw.run_one(s, s.realisations[0], args.sequential.parent / "warm1")
        t0 = time.perf_counter()
        for r in s.realisations:
            sw.run_one(s, r, args.sequential.parent / "seq1")
        print(json.dumps({"seconds": time.perf_counter() - t0}))
        return
    tmp = Path(tempfile.mkdtemp(prefix="cmpm-sweep-bench-"))
    try:
        path = _sweep_files(tmp, args.n, tuple(args.cells))
        s = sw.load(path)
        sw.run_one(s, s.realisations[0], tmp / "warm")  # compiled kernels loaded
        t0 = time.perf_counter()
        rows = [sw.run_one(s, r, tmp / "seq") for r in s.realisations]
        many = time.perf_counter() - t0
        one_thread = {k: "1" for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS",
                                       "NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS")}  # fmt: skip
        out = subprocess.run([sys.executable, __file__, "--sequential", str(path)],
                             capture_output=True, text=True, check=True,
                             env={**os.environ, **one_thread})  # fmt: skip
        seq = json.loads(out.stdout.strip().splitlines()[-1])["seconds"]
        per = seq / args.n
        print(f"{args.n} realisations of {per:.2f} s each (sequential, one thread)")
        print(f"{'mode':>14} {'seconds':>8} {'speed-up':>8} {'overhead/realisation':>21} "
              f"{'start s':>8} {'worker MB':>9}")  # fmt: skip
        notes: list[str] = []
        print(f"{'seq, threads':>14} {many:>8.2f} {seq / many:>8.2f}")
        print(f"{'seq, 1 thread':>14} {seq:>8.2f} {1.0:>8.2f}")
        for w in (1, 2):
            t0 = time.perf_counter()
            client, cluster = sw._client(None, w, w)
            try:  # start-up: the cluster, then one realisation per worker (imports, kernels)
                warm = [client.submit(sw.run_one, s, s.realisations[0], tmp / f"warm{w}{k}",
                                      pure=False, workers=[a]) for k, a in
                        enumerate(client.scheduler_info()["workers"])]  # fmt: skip
                client.gather(warm)
                start = time.perf_counter() - t0
                t0 = time.perf_counter()
                got = sw.run_sweep(s, tmp / f"w{w}", scheduler=cluster.scheduler_address)
                dt = time.perf_counter() - t0
                mb = max(client.run(_worker_rss).values())
            finally:
                client.close()
                cluster.close()
            assert [r["index"] for r in got] == [r["index"] for r in rows]
            over = (dt - seq) / args.n if w == 1 else float("nan")
            if w == 1:  # Dask's own share: the wall time beyond the realisations' own
                inside = sum(r["seconds"] for r in got)
                alone = sum(json.loads((tmp / "seq1" / r.folder / "row.json").read_text())
                            ["seconds"] for r in s.realisations)  # fmt: skip
                notes.append(f"one worker: Dask's own overhead {(dt - inside) / args.n:.3f} s "
                             f"per realisation ({100 * (dt - inside) / inside:.1f} %); the "
                             f"realisations themselves take {inside:.2f} s in the worker "
                             f"against {alone:.2f} s in a single-threaded process")  # fmt: skip
            print(f"{f'dask {w} worker' + ('s' if w > 1 else ''):>14} {dt:>8.2f} {seq / dt:>8.2f} "
                  f"{over:>9.3f} s ({100 * over / per:>4.0f} %) {start:>8.1f} {mb:>9.0f}",
                  flush=True)  # fmt: skip
        for line in notes:
            print(line)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
