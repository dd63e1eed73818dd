"""Large-deflection elastic cantilever under a dead tip load (finite strain), the beam
set-up of AMPLE (Coombs & Augarde 2020): docs/finite-strain.md.

A beam L × d = 10 m × 1 m, clamped at x = 0 (every node of the left grid edge with
material held in both directions), Hencky elasticity E = 12 MPa, ν = 0.2, a vertical load
P = 100 kN (per unit width) on its free end in equal steps, as a traction on markers
that follow the end face (a dead load: its direction stays vertical).  Plane strain, so
EI = E/(1 − ν²) d³/12 and α = P L² / EI = 9.6: the tip falls by about 0.81 L.  The
reference is the elastica (:mod:`cmpm.analytic.elastica`); the beam's shear and axial
strain, of relative order (d/L)² = 1 %, are not in it.

``cells`` is the number of cells across the depth (h = d / cells); the grid spans
x ∈ [0, L + h], y ∈ [−L, d + h] so the deflected beam stays in it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..analytic.elastica import cantilever_tip
from ..constraints import PrescribedDisplacement
from ..errors import require_int, require_positive
from ..grid.elements import gauss_1d
from ..grid.structured import StructuredGrid
from ..kinematics import get_kinematics
from ..loads import SurfaceTraction
from ..materials.linear_elastic import LinearElastic
from ..points import MaterialPoints
from ..problem import Problem, Settings
from ..solver.quasistatic import Result, run


@dataclass(frozen=True)
class CantileverCase:
    """Inputs of the cantilever benchmark (units m, kPa, kN per unit width)."""

    cells: int = 2
    per_cell: int = 6
    steps: int = 50
    L: float = 10.0
    depth: float = 1.0
    E: float = 12.0e3
    nu: float = 0.2
    P: float = 100.0
    basis: str = "gimp"
    recovery: str = "standard"

    def __post_init__(self) -> None:
        require_int("cells", self.cells, 1)
        require_int("per_cell", self.per_cell, 1)
        require_int("steps", self.steps, 1)
        for name in ("L", "depth", "P"):
            require_positive(name, getattr(self, name))
        LinearElastic(self.E, self.nu)

    @property
    def h(self) -> float:
        """Cell size [m]."""
        return self.depth / self.cells

    @property
    def alpha(self) -> float:
        """P L² / EI with the plane-strain bending stiffness."""
        EI = self.E / (1.0 - self.nu**2) * self.depth**3 / 12.0
        return self.P * self.L**2 / EI

    def settings(self) -> Settings:
        """Newton, knon, finite strain."""
        return Settings(
            "knon", basis=self.basis, recovery=self.recovery, strain="finite",
            residual_tolerance=1e-6,
        )  # fmt: skip


def build_cantilever(case: CantileverCase) -> Problem:
    """The plane-strain cantilever problem."""
    h = case.h
    n_x = round((case.L + h) / h)
    below = int(np.ceil(case.L / h))
    grid = StructuredGrid.rectangle(0.0, n_x * h, -below * h, case.depth + h, n_x,
                                    below + case.cells + 1, "q4")  # fmt: skip
    kin = get_kinematics("plane_strain")
    pts = MaterialPoints.fill(
        grid, kin, region=(0.0, case.L, 0.0, case.depth), per_cell=case.per_cell,
        placement="regular",
    )  # fmt: skip
    left = grid.nodes_on("left")
    clamp = left[(grid.nodes[left, 1] >= -1e-9) & (grid.nodes[left, 1] <= case.depth + 1e-9)]
    bcs = [PrescribedDisplacement(clamp, c, 0.0) for c in (0, 1)]
    g, w = gauss_1d(3)
    lo = np.arange(case.cells) * h  # the end face, 3 Gauss markers per cell edge
    y = (lo[:, None] + 0.5 * h * (1.0 + g[None, :])).ravel()
    # on the end column of points rather than the face: markers inside the material always
    # sit in cells whose nodes carry stiffness (a face marker leaving the material would
    # be extrapolated from a neighbouring cell, a poor load as the tip turns)
    markers = np.column_stack([np.full(y.size, case.L - 0.5 * h / case.per_cell), y])
    weights = np.tile(0.5 * h * w, case.cells)
    t = np.array([0.0, -case.P / case.depth / case.steps])  # traction per step [kPa]
    load = SurfaceTraction(markers, weights, t, follow=True)
    mat = LinearElastic(case.E, case.nu)
    return Problem(grid, pts, kin, mat, bcs, tractions=[load], n_steps=case.steps)


@dataclass
class CantileverRun:
    """A finished cantilever run: the tip (the mid-depth point of the end face) per step."""

    case: CantileverCase
    result: Result
    tip: np.ndarray  # (steps, 2) displacement of the tip marker per step [m]

    @property
    def deflection(self) -> float:
        """Final downward tip deflection over L."""
        return float(-self.tip[-1, 1] / self.case.L)

    @property
    def error(self) -> float:
        """|δ − δ_elastica| / δ_elastica at the final load."""
        ref = cantilever_tip(self.case.alpha).deflection
        return abs(self.deflection - ref) / ref


def run_cantilever(case: CantileverCase) -> CantileverRun:
    """Run the cantilever; the tip is the end-face marker pair around mid-depth, averaged."""
    problem = build_cantilever(case)
    markers = problem.tractions[0].markers
    mid = np.argsort(np.abs(markers[:, 1] - 0.5 * case.depth))[:2]
    tips = []

    def on_step(res, state):  # type: ignore[no-untyped-def]
        tips.append(state.traction_markers[0][mid].mean(axis=0) - markers[mid].mean(axis=0))

    result = run(problem, case.settings(), on_step=on_step)
    return CantileverRun(case, result, np.array(tips))
