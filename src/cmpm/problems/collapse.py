"""Elasto-plastic collapse of a block under its own weight (finite strain), the third
set-up of AMPLE (Coombs & Augarde 2020): docs/finite-strain.md.

An 8 m × 8 m block modelled by its right half (x ∈ [0, 4] m, y ∈ [0, 8] m; the symmetry
plane x = 0 on rollers, the base y = 0 on rollers: smooth), von Mises E = 1 MPa, ν = 0.3,
σ_y = 20 kPa, ρ = 1 t/m³, g = 10 m/s² applied in 40 equal steps, a 16 × 8 grid of 1 m
cells, 6 × 6 points per cell, GIMP with domains that follow the stretch (cpGIMP).
ρ g H = 80 kPa is twice what the block can carry (about 2 σ_y/√3 … 4 σ_y/√3 for an
unconfined column), so it slumps and spreads.  No closed
form: the outputs are the final shape, the displacement of the top corner (x, y) = (4, 8)
and the total base reaction per step (which must equal the weight times the load
factor: mass is conserved and the motion is quasi-static), tabulated so that other codes
can be compared.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..constraints import PrescribedDisplacement
from ..errors import require_int
from ..grid.structured import StructuredGrid
from ..kinematics import get_kinematics
from ..materials.von_mises import VonMises
from ..points import MaterialPoints
from ..problem import Problem, Settings
from ..solver.quasistatic import Result, run


@dataclass(frozen=True)
class CollapseCase:
    """Inputs of the collapse set-up (units m, kPa, t)."""

    per_cell: int = 6
    steps: int = 40
    cell: float = 1.0
    basis: str = "cpgimp"
    recovery: str = "standard"
    E: float = 1.0e3
    nu: float = 0.3
    sigma_y: float = 20.0
    density: float = 1.0
    g: float = 10.0

    def __post_init__(self) -> None:
        require_int("per_cell", self.per_cell, 1)
        require_int("steps", self.steps, 1)
        VonMises(self.E, self.nu, self.sigma_y)

    @property
    def weight(self) -> float:
        """Weight of the half block [kN per m]."""
        return self.density * self.g * 4.0 * 8.0

    def settings(self) -> Settings:
        """Newton, knon, finite strain."""
        return Settings("knon", basis=self.basis, recovery=self.recovery, strain="finite")


def build_collapse(case: CollapseCase) -> Problem:
    """The plane-strain half block on its 16 × 8 grid."""
    h = case.cell
    grid = StructuredGrid.rectangle(0.0, 16.0, 0.0, 8.0, int(16 / h), int(8 / h), "q4")
    kin = get_kinematics("plane_strain")
    pts = MaterialPoints.fill(
        grid, kin, region=(0.0, 4.0, 0.0, 8.0), per_cell=case.per_cell, placement="regular",
        density=case.density,
    )  # fmt: skip
    bcs = [
        PrescribedDisplacement(grid.nodes_on("left"), 0, 0.0),
        PrescribedDisplacement(grid.nodes_on("bottom"), 1, 0.0),
    ]
    mat = VonMises(case.E, case.nu, case.sigma_y)
    gravity = np.array([0.0, -case.g / case.steps])
    return Problem(grid, pts, kin, mat, bcs, gravity=gravity, n_steps=case.steps)


@dataclass
class CollapseRun:
    """A finished collapse: per step the top-corner displacement and the base reaction."""

    case: CollapseCase
    result: Result
    corner: np.ndarray  # (steps, 2) displacement of the point nearest (4, 8) [m]
    reaction: np.ndarray  # (steps,) total vertical base reaction [kN/m]
    load_factor: np.ndarray  # (steps,)

    def table(self) -> list[dict[str, float]]:
        """One row per step: λ, the corner's u_x, u_y, the base reaction and the weight."""
        return [
            {
                "step": k + 1,
                "load_factor": float(lam),
                "corner_ux": float(u[0]),
                "corner_uy": float(u[1]),
                "base_reaction": float(r),
                "weight": float(lam * self.case.weight / self.case.steps),
            }
            for k, (lam, u, r) in enumerate(
                zip(self.load_factor, self.corner, self.reaction, strict=True)
            )
        ]


def run_collapse(case: CollapseCase) -> CollapseRun:
    """Run the collapse, following the material point nearest the top corner."""
    problem = build_collapse(case)
    x0 = problem.points.position
    corner = int(np.argmin(np.hypot(x0[:, 0] - 4.0, x0[:, 1] - 8.0)))
    bottom = problem.grid.nodes_on("bottom")
    rows: list[tuple[np.ndarray, float, float]] = []

    def on_step(res, state):  # type: ignore[no-untyped-def]
        u = state.points.position[corner] - x0[corner]
        R = 0.0 if res.reactions is None else float(res.reactions[bottom, 1].sum())
        rows.append((u, R, res.load_factor))

    result = run(problem, case.settings(), on_step=on_step)
    return CollapseRun(
        case,
        result,
        np.array([r[0] for r in rows]),
        np.array([r[1] for r in rows]),
        np.array([r[2] for r in rows]),
    )
