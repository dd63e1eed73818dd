"""The thick-walled cylinder of P17 §4.2 (docs/cylinder.md): prescribed inner displacement.

Axisymmetric section ri ≤ r ≤ re, ``cells_z`` rows of square cells, rollers (Δu_z = 0)
on top and bottom, Δu_r = 0 at r = re and Δu_r = δ per step at the inner surface, either
on the grid nodes at r = ri (``bc="grid"``) or at the current material surface
r_b = ri + (n−1)δ (``bc="surface"``, docs/algorithm.md).

Error measure (docs/cylinder.md): at step n the increment Δσ_r of every point is compared with
the Lamé increment at its start-of-step radius, for the fixed geometry (``bc="grid"``)
or the updated geometry with inner radius r_b (``bc="surface"``), normalised by
|Δσ_r^Lamé(r_b)|.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from .._types import FloatArray
from ..analytic.lame import LameCylinder
from ..constraints import PrescribedDisplacement, SurfaceDisplacement
from ..errors import CmpmInputError, require_int, require_positive
from ..grid.structured import StructuredGrid
from ..kinematics import get_kinematics
from ..materials.linear_elastic import LinearElastic
from ..points import MaterialPoints
from ..problem import Problem, Settings
from ..solver.quasistatic import Result, StepResult, run

BCS = ("grid", "surface")


@dataclass(frozen=True)
class CylinderCase:
    """Inputs of the cylinder benchmark; defaults are the paper's (P17 §4.2, docs/cylinder.md)."""

    ri: float = 0.5
    re: float = 1.1
    cells_r: int = 9
    cells_z: int = 1
    element: str = "q4"
    E: float = 2500.0
    nu: float = 0.35
    delta: float = 0.02
    steps: int = 5
    per_cell: int = 2
    stiffness: str = "kconst"
    recovery: str = "standard"
    cmpm_layers: int = 1
    cmpm_variant: str = "lagrange"
    cmpm_q8: str = "serendipity8"
    bc: str = "grid"
    solver: str = "superlu"
    solution: str = "paper"
    basis: str = "standard"
    integration: str = "mp"

    def __post_init__(self) -> None:
        require_positive("ri", self.ri)
        if not float(self.re) > float(self.ri):
            raise CmpmInputError("re", self.re, f"must be greater than ri = {self.ri}")
        require_int("cells-r", self.cells_r, 1)
        require_int("cells-z", self.cells_z, 1)
        require_int("steps", self.steps, 1)
        require_int("points per cell", self.per_cell, 1)
        LinearElastic(self.E, self.nu)  # validates E and nu
        if not np.isfinite(self.delta) or self.delta == 0:
            raise CmpmInputError("delta", self.delta, "must be a finite non-zero displacement")
        if self.bc not in BCS:
            raise CmpmInputError("bc", self.bc, f"must be one of {', '.join(BCS)}")
        self.settings()  # validates the method names and recovery options
        from ..basis.base import BASES

        g = StructuredGrid.rectangle(
            self.ri, self.re, 0.0, 1.0, self.cells_r, self.cells_z, self.element
        )
        BASES.get(self.basis).supports(g)
        if self.delta * (self.steps - 1) >= self.re - self.ri:
            raise CmpmInputError(
                "steps",
                self.steps,
                "the inner surface would pass the outer radius; use fewer steps",
            )

    @property
    def h(self) -> float:
        """Cell size (square cells) [m]."""
        return (self.re - self.ri) / self.cells_r

    def settings(self) -> Settings:
        """Method settings of this case."""
        options: dict[str, object] = {}
        if self.recovery in ("cmpm", "dm_cmpm"):
            options = {"layers": self.cmpm_layers, "variant": self.cmpm_variant, "q8": self.cmpm_q8}
        return Settings(
            stiffness=self.stiffness,
            basis=self.basis,
            recovery=self.recovery,
            recovery_options=options,
            solver=self.solver,
            integration=self.integration,
            solution=self.solution,
        )


def build_cylinder(case: CylinderCase) -> Problem:
    """The axisymmetric problem of ``case``."""
    kin = get_kinematics("axisymmetric")
    height = case.cells_z * case.h
    grid = StructuredGrid.rectangle(
        case.ri, case.re, 0.0, height, case.cells_r, case.cells_z, case.element
    )
    points = MaterialPoints.fill(grid, kin, per_cell=case.per_cell)
    disp = [
        PrescribedDisplacement(grid.nodes_on("bottom"), 1, 0.0),
        PrescribedDisplacement(grid.nodes_on("top"), 1, 0.0),
        PrescribedDisplacement(grid.nodes_on("right"), 0, 0.0),
    ]
    surfaces = []
    if case.bc == "grid":
        disp.append(PrescribedDisplacement(grid.nodes_on("left"), 0, case.delta))
    else:
        z = np.unique(grid.nodes[grid.nodes_on("left"), 1])
        surfaces.append(
            SurfaceDisplacement(np.column_stack([np.full(z.size, case.ri), z]), 0, case.delta)
        )
    return Problem(
        grid, points, kin, LinearElastic(case.E, case.nu), disp, surfaces, n_steps=case.steps
    )


@dataclass
class StepError:
    """Errors of Δσ_r at one step (normalised by |Δσ_r^Lamé(r_b)|)."""

    step: int
    inner_radius: float
    rms: float
    max: float
    norm: float


@dataclass
class CylinderRun:
    """A finished cylinder run with its analytic comparison."""

    case: CylinderCase
    result: Result
    exact: list[FloatArray]  # per step, (n_mp, 4) Lamé increments at start-of-step radii
    errors: list[StepError] = field(default_factory=list)

    def summary(self) -> dict[str, object]:
        """JSON-ready summary: case, error table, timings."""
        return {
            "case": asdict(self.case),
            "errors": [asdict(e) for e in self.errors],
            "timings": [s.timings for s in self.result.steps],
            "n_points": int(self.result.points.n),
        }


def reference_inner_radius(case: CylinderCase, step: int) -> float:
    """Inner radius of the analytic reference at ``step`` (docs/cylinder.md)."""
    return case.ri + (step - 1) * case.delta if case.bc == "surface" else case.ri


def step_error(case: CylinderCase, s: StepResult) -> tuple[FloatArray, StepError]:
    """Lamé increments at the points and the normalised errors of one step."""
    rb = reference_inner_radius(case, s.step)
    lame = LameCylinder(rb, case.re, case.E, case.nu)
    exact = lame.stress_displacement_driven(s.position[:, 0], case.delta)
    norm = abs(float(lame.stress_displacement_driven(np.array([rb]), case.delta)[0, 0]))
    err = (s.dstress[:, 0] - exact[:, 0]) / norm
    return exact, StepError(
        s.step, rb, float(np.sqrt(np.mean(err**2))), float(np.max(np.abs(err))), norm
    )


def run_cylinder(case: CylinderCase, on_step=None) -> CylinderRun:  # type: ignore[no-untyped-def]
    """Build, run and compare with Lamé."""
    result = run(build_cylinder(case), case.settings(), on_step)
    out = CylinderRun(case, result, [])
    for s in result.steps:
        exact, e = step_error(case, s)
        out.exact.append(exact)
        out.errors.append(e)
    return out


CSV_COLUMNS_AXI = (
    "step", "point", "r", "z", "dsigma_r", "dsigma_z", "dsigma_theta", "dtau_rz",
    "sigma_r", "sigma_z", "sigma_theta", "tau_rz", "dsigma_r_exact",
)  # fmt: skip


def csv_columns(run_: CylinderRun) -> tuple[tuple[str, ...], list[FloatArray]]:
    """Header and columns of the per-step, per-point table (stresses in kPa)."""
    steps = run_.result.steps
    n = run_.result.points.n
    cols: list[FloatArray] = [
        np.repeat([s.step for s in steps], n),
        np.tile(np.arange(n), len(steps)),
    ]
    pos = np.vstack([s.position for s in steps])
    ds = np.vstack([s.dstress for s in steps])
    st = np.vstack([s.stress for s in steps])
    ex = np.concatenate([e[:, 0] for e in run_.exact])
    cols += [pos[:, 0], pos[:, 1], *ds.T, *st.T, ex]
    return CSV_COLUMNS_AXI, cols


def mp_a_index(case: CylinderCase) -> int:
    """Index of MP-A (docs/cylinder.md, A13): the inner radial Gauss point of element 2, bottom row.

    With the default data it starts at r = 0.5808 m and is the only point that crosses a
    cell boundary in step 4 (element 2 → 3), so its step-5 stress is the first one
    recovered in the new cell (P17 Fig. 9: "after step 4").
    """
    problem = build_cylinder(case)
    grid = problem.grid
    loc = grid.locate(problem.points.position)
    cand = np.flatnonzero((loc.ex == min(1, grid.nx - 1)) & (loc.ey == 0))
    pos = problem.points.position[cand]
    order = np.lexsort((pos[:, 1], pos[:, 0]))
    return int(cand[order[0]])


@dataclass
class CrossingJump:
    """Change of Δσ_r of one point across its first cell crossing, minus the analytic change.

    ``jump`` is normalised like the step errors; ``step`` is the first step recovered in the
    new cell (None when the point never crosses).
    """

    point: int
    step: int | None
    jump: float


def crossing_jump(run_: CylinderRun, point: int) -> CrossingJump:
    """The crossing jump of ``point`` (docs/cylinder.md)."""
    steps = run_.result.steps
    for k in range(1, len(steps)):
        if steps[k].cell[point] != steps[k - 1].cell[point]:
            num = steps[k].dstress[point, 0] - steps[k - 1].dstress[point, 0]
            ana = run_.exact[k][point, 0] - run_.exact[k - 1][point, 0]
            return CrossingJump(point, steps[k].step, float((num - ana) / run_.errors[k].norm))
    return CrossingJump(point, None, float("nan"))
