"""Time per phase against the number of material points, with peak memory and fitted
exponents: a kconst elastic run of 20 steps and a knon step (plane-strain Q4 block).

Usage::

    python benchmarks/scaling.py                              # 1e4 … 1e6 points, auto solver
    python benchmarks/scaling.py --points 1e4 1e5 --solver superlu --plot scaling.png
    python benchmarks/scaling.py --points 1e6 --cases knon --memory low   # Settings.memory

Each (size, case) runs in a fresh subprocess so the peak resident memory (ru_maxrss) is
that case's alone.  The block: 2×2 points per cell, base fixed, top pushed down in 20
equal steps, linear elastic.  Reported per case:

* ``kconst``: the whole run (set-up included), its phases summed over the steps, and the
  ratio of the run to (one factorisation + 20 back-substitutions) measured inside it;
* ``knon``: the *second* step of a knon run (the ordering of the first is reused), its
  phases, and the share of the step that is not the numerical factorisation.

No timing is asserted anywhere; the table and plot are for the notes and CHANGELOG.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

PHASES = ["setup", "locate", "basis", "assembly", "loads", "constrain", "analyse", "factorize",
          "substitute", "recovery_update"]  # fmt: skip


def one_case(
    n_points: int, case: str, solver: str, basis: str = "standard", memory: str = "fast"
) -> dict[str, float]:
    from step_timing import block_problem  # the benchmark script beside this one

    from cmpm import Settings
    from cmpm.solver.quasistatic import steps

    t0 = time.perf_counter()
    n_steps = 20 if case == "kconst" else 2
    problem = block_problem(n_points, n_steps, 1e-5)  # small: no point leaves the grid
    grid, pts = problem.grid, problem.points
    settings = Settings(stiffness=case, solver=solver, solution="paper", basis=basis, memory=memory)
    gen = steps(problem, settings)
    out: dict[str, float] = dict.fromkeys(PHASES, 0.0)
    t_first = None
    for res, _ in gen:  # the set-up (Method.prepare, kconst assembly) runs inside step 1
        if t_first is None:
            t_first = time.perf_counter()
        if case == "kconst" or res.step == n_steps:
            _add_phases(out, res.timings, res.linear)
        del res  # as the CLI runner does: a step's result is not held into the next step
    total = time.perf_counter() - t0
    out["total"] = total if case == "kconst" else sum(out[k] for k in PHASES)
    rest = sum(out[k] for k in PHASES if k != "setup")
    out["setup"] = total - rest if case == "kconst" else 0.0
    out["n_points"] = pts.n
    out["n_dofs"] = grid.n_dofs
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def _add_phases(out: dict[str, float], t: dict[str, float], lin: dict[str, float]) -> None:
    """Add one step's phases (``StepResult.timings``, ``.linear``) to ``out``."""
    for k in ("locate", "basis", "assembly", "loads", "recovery_update"):
        out[k] += t.get(k, 0.0)
    out["analyse"] += lin["analyse_s"]
    out["factorize"] += lin["factorize_s"]
    out["substitute"] += lin["substitute_s"]
    out["constrain"] += (
        t.get("solve", 0.0) - lin["analyse_s"] - lin["factorize_s"] - lin["substitute_s"]
    )


def fit_exponent(n: list[float], t: list[float]) -> float:
    """Slope of log t against log n (least squares), NaN with fewer than two positive t."""
    import numpy as np

    x, y = np.log(np.asarray(n, float)), np.asarray(t, float)
    ok = y > 1e-4
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(x[ok], np.log(y[ok]), 1)[0])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--points", nargs="+", type=float, default=[1e4, 1e5, 1e6])
    p.add_argument("--cases", nargs="+", default=["kconst", "knon"], choices=["kconst", "knon"])
    p.add_argument("--solver", default="auto")
    p.add_argument("--basis", default="standard", help="standard, gimp, cpdi, bspline, ...")
    p.add_argument("--memory", default="fast", choices=["fast", "low"], help="Settings.memory")
    p.add_argument("--plot", help="save a log-log plot of time per phase to this PNG")
    p.add_argument("--json", help="save the measurements to this JSON file")
    p.add_argument("--case", nargs=5, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.case:
        n, case, solver, basis, memory = args.case
        print(json.dumps(one_case(int(float(n)), case, solver, basis, memory)))
        return
    rows: dict[str, list[dict[str, float]]] = {c: [] for c in args.cases}
    short = [h[:9] for h in PHASES]
    for case in args.cases:
        print(f"\n{case} ({'20-step run' if case == 'kconst' else 'second step'}), "
              f"solver {args.solver}, basis {args.basis}, memory {args.memory}")  # fmt: skip
        extra = "  run/(f+20s)" if case == "kconst" else "  non-factor"
        print(f"{'points':>9} {'dofs':>8} " + " ".join(f"{h:>9}" for h in short)
              + f" {'total':>8} {'peak MB':>8}{extra}")  # fmt: skip
        for n in args.points:
            out = subprocess.run(
                [sys.executable, __file__, "--case", str(n), case, args.solver, args.basis,
                 args.memory],
                capture_output=True, text=True, check=True,
            )  # fmt: skip
            t = json.loads(out.stdout.strip().splitlines()[-1])
            rows[case].append(t)
            if case == "kconst":
                ratio = t["total"] / max(t["factorize"] + t["analyse"] + t["substitute"], 1e-12)
                tail = f"{ratio:>13.2f}"
            else:
                tail = f"{1 - t['factorize'] / t['total']:>11.0%}"
            cols = " ".join(f"{t[h]:>9.3f}" for h in PHASES)
            print(f"{t['n_points']:>9d} {t['n_dofs']:>8d} {cols} {t['total']:>8.2f} "
                  f"{t['peak_rss_mb']:>8.0f}{tail}", flush=True)  # fmt: skip
        if len(rows[case]) >= 2:
            ns = [r["n_points"] for r in rows[case]]
            exps = {h: fit_exponent(ns, [r[h] for r in rows[case]]) for h in [*PHASES, "total"]}
            print("exponent          " + " ".join(f"{exps[h]:>9.2f}" for h in PHASES)
                  + f" {exps['total']:>8.2f}")  # fmt: skip
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(rows), figsize=(6 * len(rows), 4.5), squeeze=False)
        for ax, (case, rs) in zip(axes[0], rows.items(), strict=True):
            ns = [r["n_points"] for r in rs]
            for h in [*PHASES, "total"]:
                ts = [r[h] for r in rs]
                if max(ts) > 1e-4:
                    ax.loglog(ns, ts, "o-" if h != "total" else "k--", label=h)
            ax.set_xlabel("material points")
            ax.set_ylabel("seconds")
            ax.set_title(f"{case} ({'20 steps' if case == 'kconst' else 'one step'})")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"plot: {args.plot}")


if __name__ == "__main__":
    main()
