"""1-D oedometric column under self-weight or a surcharge (plane strain), docs/cylinder.md.

Column of height H, one square cell wide, lateral rollers, fixed base.  Self-weight:
gravity ramped in equal load steps on the point masses; surcharge: a pressure on the top
surface ramped the same way.  With M = E(1−ν)/((1+ν)(1−2ν)):

* self-weight: σ_yy = −ρ g (H − Y), σ_xx = σ_zz = ν/(1−ν) σ_yy, u_y = −(ρ g/M)(H Y − Y²/2);
* surcharge q: σ_yy = −q, u_y = −q Y / M,

with Y the point's *initial* height: the weight above a point of the laterally confined
column does not change as it compacts, so the stress at a material point is exact at any
deformation.  The displacement formula above is small-strain; with ``strain = "finite"``
(Hencky elasticity: τ_yy = M ln λ for the laterally confined column, σ_yy = τ_yy / λ) the
stretch λ(Y) = ∂y/∂Y solves M ln λ / λ = −ρ g (H − Y), so λ = W0(q)/q with
q = ρ g (H − Y)/M (W0 the principal Lambert W), and since ∫ W(q)/q dq = W + W²/2
(substitute q = W e^W),

    u_y(Y) = [W(q_0) + W(q_0)²/2 − W(q_Y) − W(q_Y)²/2] M / (ρ g) − Y,   q_0 = ρ g H / M.

Errors are measured after the last step and normalised by ρ g H (or q).

Defaults are the case other implicit MPM codes publish (H = 50 m, E = 1 MPa, ν = 0,
ρ = 80 kg/m³, g = 10 m/s², 20 load steps, 2×2 points at the quarter points); ``load``
``"small"`` (E = 100 MPa: points barely move) and ``"large"`` (E = 10 kPa, 40 steps:
points cross many cells) are the two variants.  Units: m, kPa, t (t/m³ · m/s² = kN/m³).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.special import lambertw

from .._types import FloatArray
from ..constraints import PrescribedDisplacement
from ..errors import CmpmInputError, require_int, require_positive
from ..grid.structured import StructuredGrid
from ..kinematics import get_kinematics
from ..loads import SurfaceTraction
from ..materials.linear_elastic import LinearElastic
from ..measures import ErrorSummary, summarise
from ..points import MaterialPoints
from ..problem import Problem, Settings
from ..solver.quasistatic import Result, run

LOADS = {"default": (1000.0, 20), "small": (1.0e5, 20), "large": (10.0, 40)}
KINDS = ("self_weight", "surcharge")


@dataclass(frozen=True)
class ColumnCase:
    """Inputs of the column benchmark."""

    cells: int = 16
    H: float = 50.0
    load: str = "default"
    kind: str = "self_weight"
    nu: float = 0.0
    density: float = 0.08  # t/m³ (80 kg/m³)
    g: float = 10.0
    q: float = 40.0  # surcharge [kPa] (= ρ g H of the default column)
    element: str = "q4"
    stiffness: str = "knon"
    recovery: str = "standard"
    cmpm_q8: str = "serendipity8"
    placement: str = "regular"
    rhs: str = "incremental"
    basis: str = "standard"
    integration: str = "mp"
    follow: bool = True  # surcharge markers move with the material (False: fixed at y = H)
    strain: str = "small"  # "finite": updated-Lagrangian Newton, Hencky elasticity

    def __post_init__(self) -> None:
        require_int("cells", self.cells, 1)
        require_positive("H", self.H)
        require_positive("density", self.density)
        require_positive("g", self.g)
        if self.load not in LOADS:
            raise CmpmInputError("load", self.load, f"must be one of {', '.join(LOADS)}")
        if self.kind not in KINDS:
            raise CmpmInputError("kind", self.kind, f"must be one of {', '.join(KINDS)}")
        LinearElastic(self.E, self.nu)
        if self.strain not in ("small", "finite"):
            raise CmpmInputError("strain", self.strain, "must be small or finite")
        if self.strain == "finite" and self.kind != "self_weight":
            raise CmpmInputError(
                "strain", "finite", "the finite-strain column has its closed form for self-weight"
            )
        self.settings()

    @property
    def E(self) -> float:
        """Young's modulus of the load case [kPa]."""
        return LOADS[self.load][0]

    @property
    def steps(self) -> int:
        """Load steps of the load case."""
        return LOADS[self.load][1]

    @property
    def h(self) -> float:
        """Cell size [m]."""
        return self.H / self.cells

    @property
    def M(self) -> float:
        """Constrained modulus [kPa]."""
        nu = self.nu
        return self.E * (1 - nu) / ((1 + nu) * (1 - 2 * nu))

    @property
    def stress_scale(self) -> float:
        """ρ g H (self-weight) or q (surcharge) [kPa]."""
        return self.density * self.g * self.H if self.kind == "self_weight" else self.q

    def settings(self) -> Settings:
        """Method settings."""
        opts: dict[str, object] = (
            {"q8": self.cmpm_q8} if self.recovery in ("cmpm", "dm_cmpm") else {}
        )
        paper = self.strain == "small"  # the paper's one-solve step; finite: Newton
        return Settings(
            stiffness=self.stiffness,
            basis=self.basis,
            recovery=self.recovery,
            recovery_options=opts,
            rhs=self.rhs if paper else "incremental",
            integration=self.integration,
            solution="paper" if paper else "newton",
            strain=self.strain,
        )


def build_column(case: ColumnCase) -> Problem:
    """The plane-strain column problem."""
    kin = get_kinematics("plane_strain")
    grid = StructuredGrid.rectangle(0.0, case.h, 0.0, case.H, 1, case.cells, case.element)
    pts = MaterialPoints.fill(grid, kin, per_cell=2, placement=case.placement, density=case.density)
    bcs = [
        PrescribedDisplacement(grid.nodes_on("left"), 0, 0.0),
        PrescribedDisplacement(grid.nodes_on("right"), 0, 0.0),
        PrescribedDisplacement(grid.nodes_on("bottom"), 1, 0.0),
    ]
    gravity = np.array([0.0, -case.g / case.steps]) if case.kind == "self_weight" else np.zeros(2)
    tractions = (
        [SurfaceTraction.on_side(grid, "top", pressure=case.q / case.steps, follow=case.follow)]
        if case.kind == "surcharge"
        else []
    )
    mat = LinearElastic(case.E, case.nu)
    return Problem(
        grid, pts, kin, mat, bcs, tractions=tractions, gravity=gravity, n_steps=case.steps
    )


def exact_stress(case: ColumnCase, Y: FloatArray) -> FloatArray:
    """(n, 4) analytic stress at points of initial height Y [kPa]."""
    Y = np.asarray(Y, float)
    syy = (
        -case.density * case.g * (case.H - Y)
        if case.kind == "self_weight"
        else np.full(Y.shape, -case.q)
    )
    s = np.zeros((*Y.shape, 4))
    k = case.nu / (1 - case.nu)
    s[..., 0] = k * syy
    s[..., 1] = syy
    s[..., 2] = k * syy
    return s


def exact_displacement(case: ColumnCase, Y: FloatArray) -> FloatArray:
    """(n,) vertical displacement at initial height Y [m]: small-strain, or Hencky's with
    the Lambert W closed form when ``case.strain == "finite"``."""
    Y = np.asarray(Y, float)
    if case.strain == "finite":
        a = case.density * case.g / case.M
        w0, wy = np.real(lambertw(a * case.H)), np.real(lambertw(a * (case.H - Y)))
        return (w0 + 0.5 * w0**2 - wy - 0.5 * wy**2) / a - Y
    if case.kind == "self_weight":
        return -(case.density * case.g / case.M) * (case.H * Y - 0.5 * Y**2)
    return -case.q * Y / case.M


@dataclass
class ColumnRun:
    """A finished column run and its errors after the last step."""

    case: ColumnCase
    result: Result
    initial_y: FloatArray
    error: FloatArray  # (n,) relative σ_yy error at the points
    summary: ErrorSummary

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary."""
        return {"case": asdict(self.case), "errors": self.summary.as_dict()}


def run_column(case: ColumnCase) -> ColumnRun:
    """Run the column and measure σ_yy against the analytic solution after the last step."""
    problem = build_column(case)
    Y = problem.points.position[:, 1].copy()
    res = run(problem, case.settings())
    err = (res.points.stress[:, 1] - exact_stress(case, Y)[:, 1]) / case.stress_scale
    disp = res.points.position[:, 1] - Y
    u_err = float(np.max(np.abs(disp - exact_displacement(case, Y)))) / max(
        float(np.max(np.abs(exact_displacement(case, Y)))), 1e-300
    )
    line = res.points.position[:, 0] < 0.5 * case.h  # one column of points
    summ = summarise(err, res.points.volume, Y, line, u_err)
    return ColumnRun(case, res, Y, err, summ)
