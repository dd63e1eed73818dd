"""Newton cost on the Prandtl footing (Tresca, Q4 + B-bar): iterations per step and
seconds per iteration by phase.

Usage::

    python benchmarks/footing_timing.py                 # h = B/32 and B/64 (≈ 9e3, 2.7e4 points)
    python benchmarks/footing_timing.py --h 32 64 128   # B/128: ≈ 1e5 points
    python benchmarks/footing_timing.py --h 128 --steps 3   # its cost per iteration only

Each size runs in a fresh subprocess (peak resident memory of that case alone).  Phases
(``StepResult.timings``): ``newton_residual`` = material return maps + internal force (and
the line search), ``newton_tangent`` = assembly, ``newton_factorize`` (the reduction of
the tangent to the free DOFs and the factorisation), ``newton_solve``.  ``linear`` = the
linear solver's own seconds (numerical factorisation, ordering and substitutions,
``StepResult.linear``) per iteration, and ``it/lin`` the iteration against it.
No timing is asserted anywhere; the table is for the notes.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys


def one_case(n: int, recovery: str, steps: int = 15, solver: str = "superlu") -> dict[str, float]:
    from cmpm.problems.footing import run_footing

    # the increments of the 15-step run (6 mm in all); fewer steps stop short of the limit
    r = run_footing(
        h=1.0 / n, recovery=recovery, steps=steps, settlement=0.006 * steps / 15, solver=solver
    )
    steps = r.result.steps
    its = sum(s.iterations for s in steps)
    out = {"n_points": r.n_points, "iterations": its, "steps": len(steps), "limit": r.limit}
    for k in ("newton_residual", "newton_tangent", "newton_factorize", "newton_solve"):
        out[k] = sum(s.timings.get(k, 0.0) for s in steps) / its
    lin = ("analyse_s", "factorize_s", "substitute_s")
    out["linear"] = sum(s.linear.get(k, 0.0) for s in steps for k in lin) / its
    out["step_total"] = sum(sum(v for k, v in s.timings.items() if not k.startswith("newton_"))
                            for s in steps) / len(steps)  # fmt: skip
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--h", nargs="+", type=int, default=[32, 64], help="B/h of the fine zone")
    p.add_argument("--recovery", default="standard", choices=["standard", "cmpm"])
    p.add_argument("--steps", type=int, default=15,
                   help="steps of the 15-step increments to run (fewer: the cost per "
                        "iteration only; q/su is then not the limit)")  # fmt: skip
    p.add_argument("--solver", default="superlu")
    p.add_argument("--case", nargs=4, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.case:
        n, rec, steps, solver = args.case
        print(json.dumps(one_case(int(n), rec, int(steps), solver)))
        return
    print(f"recovery: {args.recovery}; seconds per Newton iteration by phase")
    print(f"{'B/h':>5} {'points':>7} {'it/step':>7} {'return+f':>9} {'assembly':>9} "
          f"{'factorize':>9} {'solve':>7} {'linear':>7} {'it/lin':>6} {'s/step':>7} "
          f"{'peak MB':>8} {'q/su':>7}")  # fmt: skip
    for n in args.h:
        case = [str(n), args.recovery, str(args.steps), args.solver]
        out = subprocess.run([sys.executable, __file__, "--case", *case],
                             capture_output=True, text=True, check=True)  # fmt: skip
        t = json.loads(out.stdout.strip().splitlines()[-1])
        it = sum(t[k] for k in ("newton_residual", "newton_tangent", "newton_factorize",
                                "newton_solve"))  # fmt: skip
        print(f"{n:>5} {t['n_points']:>7d} {t['iterations'] / t['steps']:>7.1f} "
              f"{t['newton_residual']:>9.3f} {t['newton_tangent']:>9.3f} "
              f"{t['newton_factorize']:>9.3f} {t['newton_solve']:>7.3f} "
              f"{t['linear']:>7.3f} {it / max(t['linear'], 1e-12):>6.2f} "
              f"{t['step_total']:>7.2f} {t['peak_rss_mb']:>8.0f} {t['limit']:>7.3f}",
              flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
