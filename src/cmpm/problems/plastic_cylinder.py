"""The paper's cylinder made plastic: Tresca tube under internal pressure (Hill 1950).

``python -m cmpm.problems.plastic_cylinder`` prints the refinement table of
``docs/plasticity.md`` (Q4 standard and CMPM strain, Q8 standard; three E/su ratios).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..analytic.plastic_cylinder import TrescaCylinder
from ..constraints import PrescribedDisplacement
from ..grid.structured import StructuredGrid
from ..kinematics import get_kinematics
from ..loads import SurfaceTraction
from ..materials.mohr_coulomb import Tresca
from ..measures import rms
from ..points import MaterialPoints
from ..problem import Problem, Settings
from ..solver.quasistatic import Result, run


@dataclass(frozen=True)
class PlasticCylinderRun:
    """Errors of one run against the closed form (after the last step)."""

    result: Result
    rms_sigma_r: float  # RMS of σ_r error / su
    rms_sigma_theta: float
    plastic_radius: float  # largest r of a point with plastic strain [m]
    plastic_radius_exact: float
    cell_size: float


def run_plastic_cylinder(
    cells: int = 18,
    element: str = "q4",
    recovery: str = "standard",
    E: float = 5000.0,
    nu: float = 0.49,
    su: float = 10.0,
    ri: float = 0.5,
    re: float = 1.1,
    fraction: float = 0.9,
    steps: int = 10,
    locking: str = "none",
    tangent: str = "consistent",
    max_iterations: int = 25,
) -> PlasticCylinderRun:
    """Pressure ramped to ``fraction`` × p_lim in ``steps``; knon, Newton, 2×2 points.

    One cell high (three for Q8 with the CMPM strain, which needs ``quartic17``).
    ``tangent = "elastic"``: the initial-stiffness iteration (same equilibrium tolerance,
    linear convergence; raise ``max_iterations``).
    """
    ana = TrescaCylinder(ri, re, su)
    p = fraction * ana.limit_pressure
    h = (re - ri) / cells
    rows = 3 if element == "q8" and recovery == "cmpm" else 1
    grid = StructuredGrid.rectangle(ri, re, 0.0, rows * h, cells, rows, element)
    kin = get_kinematics("axisymmetric")
    pts = MaterialPoints.fill(grid, kin)
    bcs = [PrescribedDisplacement(grid.nodes_on(s), 1) for s in ("bottom", "top")]
    load = SurfaceTraction.on_side(grid, "left", pressure=p / steps)
    prob = Problem(grid, pts, kin, Tresca(E, nu, su), bcs, tractions=[load], n_steps=steps)
    opts: dict[str, object] = {"q8": "quartic17"} if element == "q8" and recovery == "cmpm" else {}
    settings = Settings(
        "knon", recovery=recovery, recovery_options=opts, locking=locking, tangent=tangent,
        max_iterations=max_iterations,
    )  # fmt: skip
    res = run(prob, settings)
    r = res.points.position[:, 0]
    err = (res.points.stress[:, [0, 2]] - ana.stress(r, p)[:, [0, 2]]) / su
    plastic = res.points.state["eps_q"] > 0
    return PlasticCylinderRun(
        res, rms(err[:, 0]), rms(err[:, 1]), float(r[plastic].max()) if plastic.any() else ri,
        ana.plastic_radius(p), h,
    )  # fmt: skip


def main() -> None:
    """Print the refinement table of docs/plasticity.md."""
    cols = [("q4", "standard", "none"), ("q4", "standard", "bbar"), ("q4", "cmpm", "none"),
            ("q4", "cmpm", "bbar"), ("q8", "standard", "none")]  # fmt: skip
    print("RMS(sigma_r error) / su after the last step; cells 9 / 18 / 36")
    print("| E/su | " + " | ".join(f"{e} {r} {lk}" for e, r, lk in cols) + " |")
    for E in (5000.0, 50000.0, 500000.0):
        row = [
            " / ".join(
                f"{run_plastic_cylinder(n, e, r, E, locking=lk).rms_sigma_r:.4g}"
                for n in (9, 18, 36)
            )
            for e, r, lk in cols
        ]
        print(f"| {E / 10.0:g} | " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
