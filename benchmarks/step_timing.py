"""Time one quasi-static step phase by phase on plane-strain Q4 grids.

Usage::

    python benchmarks/step_timing.py                    # 1e4, 1e5, 1e6 points, kconst + knon
    python benchmarks/step_timing.py --points 1e4 1e5 --solver auto

Each (size, stiffness) runs in a fresh subprocess so that the reported peak resident
memory (ru_maxrss) belongs to that case alone.  The problem: a square block of
2×2 Gauss points per cell, base fixed, top pushed down by a prescribed displacement,
linear elastic.  No timing is asserted anywhere; the table is for the CHANGELOG / notes.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from typing import Any


def block_problem(n_points: int, n_steps: int, top: float) -> Any:
    """The benchmark block: a unit square of about ``n_points`` points (2×2 per Q4 cell),
    plane strain, linear elastic, base fixed, top pushed down by ``top`` per step [m]."""
    import numpy as np

    from cmpm import (
        LinearElastic,
        MaterialPoints,
        PrescribedDisplacement,
        Problem,
        StructuredGrid,
        get_kinematics,
    )

    n = max(1, round(np.sqrt(n_points / 4)))
    grid = StructuredGrid.rectangle(0.0, 1.0, 0.0, 1.0, n, n, "q4")
    kin = get_kinematics("plane_strain")
    pts = MaterialPoints.fill(grid, kin)
    bcs = [
        PrescribedDisplacement(grid.nodes_on("bottom"), 0, 0.0),
        PrescribedDisplacement(grid.nodes_on("bottom"), 1, 0.0),
        PrescribedDisplacement(grid.nodes_on("top"), 1, -top),
    ]
    return Problem(grid, pts, kin, LinearElastic(1e4, 0.3), bcs, n_steps=n_steps)


def one_case(n_points: int, stiffness: str, solver: str, solution: str) -> dict[str, float]:
    from cmpm import Settings, run

    problem = block_problem(n_points, 1, 1e-3)
    grid, pts = problem.grid, problem.points
    t0 = time.perf_counter()
    settings = Settings(stiffness=stiffness, solver=solver, solution=solution)
    result = run(problem, settings)
    total = time.perf_counter() - t0
    timings = dict(result.steps[0].timings)
    timings["total_incl_setup"] = total
    timings["step"] = sum(
        v for k, v in result.steps[0].timings.items() if not k.startswith("newton_")
    )
    timings["iterations"] = result.steps[0].iterations
    timings["n_points"] = pts.n
    timings["n_dofs"] = grid.n_dofs
    timings["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return timings


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--points", nargs="+", type=float, default=[1e4, 1e5, 1e6])
    p.add_argument("--stiffness", nargs="+", default=["kconst", "knon"])
    p.add_argument("--solver", default="superlu")
    p.add_argument(
        "--solution", default="paper", choices=["paper", "newton"],
        help="one solve per step (paper) or Newton iterations (one for this elastic block)",
    )  # fmt: skip
    p.add_argument("--case", nargs=4, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.case:
        n, st, solver, solution = args.case
        print(json.dumps(one_case(int(float(n)), st, solver, solution)))
        return
    phases = (
        ["locate", "basis", "assembly", "loads", "solve", "recovery_update"]
        if args.solution == "paper"
        else ["basis", "loads", "newton_tangent", "newton_factorize", "newton_solve",
              "newton_residual", "update"]
    )  # fmt: skip
    short = [h.replace("newton_", "n_")[:9] for h in phases]
    head = f"{'points':>9} {'dofs':>9} {'stiffness':>9} " + " ".join(f"{h:>9}" for h in short)
    print(f"solver: {args.solver}")
    print(head + f" {'step':>8} {'total':>8} {'peak MB':>8} {'iter':>4}")
    for n in args.points:
        for st in args.stiffness:
            out = subprocess.run(
                [sys.executable, __file__, "--case", str(n), st, args.solver, args.solution],
                capture_output=True, text=True, check=True,
            )  # fmt: skip
            t = json.loads(out.stdout.strip().splitlines()[-1])
            cols = " ".join(f"{t.get(h, 0.0):>9.3f}" for h in phases)
            print(
                f"{t['n_points']:>9d} {t['n_dofs']:>9d} {st:>9} {cols} {t['step']:>8.2f} "
                f"{t['total_incl_setup']:>8.2f} {t['peak_rss_mb']:>8.0f} {t['iterations']:>4d}",
                flush=True,
            )


if __name__ == "__main__":
    main()
