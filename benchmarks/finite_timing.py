"""Finite against small strain: seconds per Newton iteration by phase.

Usage::

    python benchmarks/finite_timing.py                   # 1e4 and 1e5 points
    python benchmarks/finite_timing.py --points 10000    # one size

A plane-strain von Mises block under gravity (Q4, 2×2 points per cell, the standard
basis and recovery, rollers and a fixed base) is loaded by 3 steps; for each strain the
run's own timings give the seconds per iteration of the residual (return maps + internal
force, and the line search), the tangent assembly, the factorisation and the solve.  The
finite-strain step adds the Hencky kinematics (two 2×2 eigen-decompositions per point and
evaluation) and the 5×5 spatial tangent; the solve is the same size.  Each case runs in a
fresh subprocess; no timing is asserted anywhere.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys


def one_case(n_points: int, strain: str, solver: str) -> dict[str, float]:
    import numpy as np

    from cmpm import (
        MaterialPoints,
        PrescribedDisplacement,
        Problem,
        Settings,
        StructuredGrid,
        get_kinematics,
        run,
    )
    from cmpm.materials import VonMises

    side = round(float(np.sqrt(n_points / 4)))
    kin = get_kinematics("plane_strain")
    grid = StructuredGrid.rectangle(0.0, 10.0, 0.0, 10.0, side, side, "q4")
    pts = MaterialPoints.fill(grid, kin, density=2.0)
    bcs = [PrescribedDisplacement(grid.nodes_on(s), 0) for s in ("left", "right")]
    bcs += [PrescribedDisplacement(grid.nodes_on("bottom"), c) for c in (0, 1)]
    mat = VonMises(1.0e4, 0.3, 60.0)  # yields near the base under 3 steps of 30 m/s²
    prob = Problem(grid, pts, kin, mat, bcs, gravity=[0.0, -30.0], n_steps=3)
    res = run(prob, Settings("knon", strain=strain, solver=solver))
    its = sum(s.iterations for s in res.steps)
    out: dict[str, float] = {"n_points": pts.n, "iterations": its}
    for k in ("newton_residual", "newton_tangent", "newton_factorize", "newton_solve"):
        out[k] = sum(s.timings.get(k, 0.0) for s in res.steps) / its
    out["plastic"] = float(np.mean(res.points.state["eps_q"] > 0))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, nargs="+", default=[10_000, 100_000])
    ap.add_argument("--solver", default="auto")
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(one_case(int(a.child[0]), a.child[1], a.solver)))
        return
    print(f"{'points':>8} {'strain':>7} {'its':>4} {'residual':>9} {'tangent':>8} "
          f"{'factor':>8} {'solve':>7} {'total':>7}  [s per iteration]")  # fmt: skip
    for n in a.points:
        rows = {}
        for strain in ("small", "finite"):
            cmd = [sys.executable, __file__, "--child", str(n), strain, "--solver", a.solver]
            r = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)
            keys = ("newton_residual", "newton_tangent", "newton_factorize", "newton_solve")
            r["total"] = sum(r[k] for k in keys)
            rows[strain] = r
            print(f"{r['n_points']:>8} {strain:>7} {r['iterations']:>4} "
                  + " ".join(f"{r[k]:>8.3f}" for k in (*keys, "total")), flush=True)  # fmt: skip
        ratio = rows["finite"]["total"] / rows["small"]["total"]
        pts = [rows[k]["newton_residual"] + rows[k]["newton_tangent"] for k in ("finite", "small")]
        print(f"{'':>8} finite / small per iteration: {ratio:.2f} (residual + tangent: "
              f"{pts[0] / pts[1]:.2f}; the factorisation column spreads the first, "
              "ordering one over each run's own iteration count)")  # fmt: skip


if __name__ == "__main__":
    main()
