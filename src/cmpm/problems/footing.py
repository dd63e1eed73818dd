"""Rigid strip footing on weightless Tresca clay (Prandtl): half model, graded grid.

The footing (width B, half B/2 modelled) is pushed down by a prescribed settlement through
a surface condition on the material (markers at the base nodes that follow the soil, so the
load stays on the soil as the top cells empty); smooth (vertical only) or rough (also
u_x = 0).  Symmetry rollers at x = 0, rollers at x = W, base fixed.  The grid is refined to
``h`` over [0, B] × [−B, 0] and grows geometrically (ratio ``growth``) to W × D; two rows of
empty cells above the ground take the heave.  The limit pressure is the footing's reaction
(the sum of the surface multipliers) / (B/2), against (2 + π) su.

``python -m cmpm.problems.footing`` prints the refinement table of ``docs/plasticity.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._types import FloatArray
from ..constraints import PrescribedDisplacement, SurfaceDisplacement
from ..errors import CmpmInputError
from ..grid.structured import StructuredGrid
from ..io import write_csv
from ..kinematics import get_kinematics
from ..materials.base import Material
from ..materials.mohr_coulomb import Tresca
from ..points import MaterialPoints
from ..problem import Problem, Settings
from ..solver.quasistatic import Result, run

PRANDTL = 2.0 + np.pi


def bearing_factor_nc(phi: float) -> float:
    """Prandtl–Reissner N_c = (N_q − 1) cot φ, N_q = e^{π tan φ} tan²(45° + φ/2) (φ in
    degrees; φ → 0 gives 2 + π)."""
    if phi == 0.0:
        return PRANDTL
    t = np.tan(np.radians(phi))
    nq = np.exp(np.pi * t) * np.tan(np.radians(45.0 + 0.5 * phi)) ** 2
    return float((nq - 1.0) / t)


def prandtl_extent(phi: float, B: float = 1.0) -> tuple[float, float]:
    """(x, depth) reached by Prandtl's mechanism under a strip of width B on weightless
    soil (φ in degrees), measured from the footing centre: the active wedge under the
    footing, the log spiral r = r0 e^{θ tan φ} over 90°, the passive wedge to the surface."""
    f = np.radians(phi)
    a = np.pi / 4 + f / 2  # active wedge side at 45° + φ/2 to the horizontal
    r0 = 0.5 * B / np.cos(a)
    theta = np.linspace(0.0, np.pi / 2, 2001)
    r = r0 * np.exp(theta * np.tan(f))
    ang = a + theta  # spiral rays from the footing edge, measured below the horizontal
    depth = float(np.max(r * np.sin(ang)))  # the deepest point of the spiral
    x = 0.5 * B + 2.0 * r[-1] * np.cos(np.pi / 4 - f / 2)
    return float(x), depth


BASES = ("points", "nodes")


def footing_base(
    grid: StructuredGrid, x: FloatArray, half_width: float, kind: str = "points"
) -> FloatArray:
    """Marker positions (m, 2) of the footing base, from the grid (ground at y = 0) and the
    points' positions x (n, 2).

    ``nodes``: the ground nodes y = 0, 0 <= x <= B/2.  ``points``: the top layer of
    material points with x < B/2.  The markers follow the soil either way; the difference
    is where they sit in their cell.  Ground-node markers end up above the points of their
    cell once the settlement is a good part of h: the top nodes then carry almost no
    stiffness, the constraint is met by moving them, and the footing loses its grip on the
    soil (the pressure drops once the settlement passes ~0.7 h).  Markers on points stay
    where the soil is; the price is an embedment of the top point layer, ~0.2 h with 2×2
    Gauss points, which vanishes with h.
    """
    if kind not in BASES:
        raise CmpmInputError("base", kind, f"must be one of {', '.join(BASES)}")
    span = np.ptp(grid.nodes[:, 1])
    if kind == "nodes":
        ground = grid.nodes[np.abs(grid.nodes[:, 1]) < 1e-9 * span, 0]
        xb = np.unique(ground[ground <= half_width * (1 + 1e-12)])
        return np.column_stack([xb, np.zeros(xb.size)])
    sel = (x[:, 1] > x[:, 1].max() - 1e-9 * span) & (x[:, 0] < half_width)
    return x[sel].copy()


def graded(fine: float, h: float, total: float, growth: float) -> FloatArray:
    """Edge coordinates 0 .. total: uniform h up to ``fine``, then growing by ``growth``."""
    n = max(1, round(fine / h))
    xs = list(np.linspace(0.0, fine, n + 1))
    step = fine / n
    while xs[-1] < total - 1e-12:
        step *= growth
        xs.append(min(xs[-1] + step, total))
    if total - xs[-2] < 0.5 * (xs[-2] - xs[-3]):  # no sliver at the far end
        xs.pop(-2)
    return np.asarray(xs)


@dataclass(frozen=True)
class FootingRun:
    """Load–settlement curve and the limit pressure of one footing run."""

    result: Result
    settlement: FloatArray  # (steps,) [m]
    pressure: FloatArray  # (steps,) mean footing pressure [kPa]
    su: float
    n_points: int

    @property
    def limit(self) -> float:
        """The last (plateau) pressure / su."""
        return float(self.pressure[-1] / self.su)

    @property
    def peak(self) -> float:
        """The largest pressure / su of the curve."""
        return float(self.pressure.max() / self.su)


def run_footing(
    h: float = 1.0 / 16.0,
    element: str = "q4",
    recovery: str = "standard",
    locking: str = "bbar",
    rough: bool = False,
    su: float = 10.0,
    E: float = 50000.0,
    nu: float = 0.49,
    B: float = 1.0,
    width: float = 5.0,
    depth: float = 5.0,
    settlement: float = 0.006,
    steps: int = 30,
    growth: float = 1.25,
    material: Material | None = None,
    fine: tuple[float, float] | None = None,
    base: str = "nodes",
    solver: str = "superlu",
    strain: str = "small",
    headroom: float | None = None,
    residual_tolerance: float = 1e-9,
    time_step: float | None = None,
    per_cell: int | None = None,
) -> FootingRun:
    """One footing run (defaults: Tresca, E/su = 5000, ν = 0.49, Q4 + B-bar, h = B/16).

    ``fine``: (width, depth) of the uniformly refined region (default B × B, which holds
    the Tresca mechanism); ``material`` replaces the Tresca soil, ``su`` is then the
    strength the pressure is divided by (c for Mohr–Coulomb).  ``base``: where the
    footing's settlement is imposed, ``nodes`` (the ground nodes, default) or ``points``
    (the top layer of material points under the footing), see :func:`footing_base`.
    ``solver``: the linear solver (``superlu``, ``auto``, ``pardiso``, ...); ``strain``:
    ``small`` or ``finite`` (docs/finite-strain.md); ``headroom``: the height of the
    empty cells above the ground that take the heave (default two cells, 2 h);
    ``residual_tolerance``: Newton's (docs/plasticity.md: non-associated flow);
    ``time_step``: each step's duration [s], for a viscoplastic ``material``;
    ``per_cell``: points per cell and direction, default 2 for Q4 (the 2×2 Gauss points)
    and 3 for Q8 (2×2 is Q8's reduced integration, which forms spurious mechanisms once the
    points move, docs/plasticity.md).
    """
    fx, fy = fine or (B, B)
    xs = graded(fx, h, width, growth)
    ys_down = graded(fy, h, depth, growth)
    above = 2 if headroom is None else max(2, int(np.ceil(headroom / h)))
    ys = np.concatenate([-ys_down[::-1], h * np.arange(1, above + 1)]).astype(np.float64)
    grid = StructuredGrid.from_coordinates(xs, ys, element)
    kin = get_kinematics("plane_strain")
    if per_cell is None:
        per_cell = 3 if element == "q8" else 2
    pts = MaterialPoints.fill(grid, kin, region=(0.0, width, -depth, 0.0), per_cell=per_cell)
    bcs = [
        PrescribedDisplacement(grid.nodes_on("left"), 0),
        PrescribedDisplacement(grid.nodes_on("right"), 0),
        PrescribedDisplacement(grid.nodes_on("bottom"), 0),
        PrescribedDisplacement(grid.nodes_on("bottom"), 1),
    ]
    markers = footing_base(grid, pts.position, 0.5 * B, base)
    # smooth: the soil slides under a base of fixed width; rough: u_x = 0 holds it anyway
    surfaces = [SurfaceDisplacement(markers, 1, -settlement / steps, slides=not rough)]
    if rough:  # a marker on the symmetry line already has u_x = 0
        surfaces.append(SurfaceDisplacement(markers[markers[:, 0] > 0], 0, 0.0))
    mat = material or Tresca(E, nu, su)
    prob = Problem(grid, pts, kin, mat, bcs, surfaces, n_steps=steps, time_step=time_step)
    opts: dict[str, object] = {"q8": "quartic17"} if element == "q8" and recovery == "cmpm" else {}
    settings = Settings(
        "knon", recovery=recovery, recovery_options=opts, locking=locking, solver=solver,
        strain=strain, residual_tolerance=residual_tolerance,
    )  # fmt: skip
    res = run(prob, settings)
    assert all(s.surface_reactions is not None for s in res.steps)
    force = np.array([-float(np.sum(s.surface_reactions[0])) for s in res.steps])  # type: ignore[index]
    return FootingRun(
        res, settlement * np.arange(1, steps + 1) / steps, force / (0.5 * B), su, pts.n
    )


def drained_footing(
    h: float,
    phi: float,
    psi: float,
    element: str = "q4",
    recovery: str = "standard",
    locking: str = "bbar",
    rough: bool = False,
    c: float = 10.0,
    E: float = 1.0e5,
    nu: float = 0.3,
    settlement: float = 0.012,
    steps: int = 24,
    base: str = "nodes",
    residual_tolerance: float = 1e-9,
    relaxation_time: float | None = None,
    per_cell: int | None = None,
    solver: str = "superlu",
) -> FootingRun:
    """The strip footing on weightless Mohr–Coulomb soil (c, φ, ψ in degrees): the grid is
    refined over Prandtl's mechanism (:func:`prandtl_extent`, with a margin) and the domain
    reaches 1.6× its width and 3× its depth (at least 5 B); the pressure is divided by c,
    to compare with :func:`bearing_factor_nc`.  The default 12 mm (1.2 % of B, E/c = 10⁴)
    reaches the flat part of the curve while ground-node markers keep their grip at
    h = B/32; with associated flow the curve still rises slowly there.
    ``relaxation_time`` [s]: the soil is viscoplastic (Duvaut–Lions), each step lasting
    1 s (docs/plasticity.md); ``per_cell``, ``solver``: as for :func:`run_footing`.
    """
    from ..materials.mohr_coulomb import MohrCoulomb

    x, d = prandtl_extent(phi)
    return run_footing(
        h, element, recovery, locking, rough, su=c, width=max(5.0, 1.6 * x),
        depth=max(5.0, 3.0 * d), settlement=settlement, steps=steps,
        material=MohrCoulomb(E, nu, c, phi, psi, relaxation_time=relaxation_time),
        fine=(1.15 * x, 1.25 * d), base=base, residual_tolerance=residual_tolerance,
        time_step=None if relaxation_time is None else 1.0, per_cell=per_cell, solver=solver,
    )  # fmt: skip


def main(out: Path = Path("cmpm-out/footing")) -> None:
    """Print the refinement table of docs/plasticity.md; write the load–settlement curves
    (``footing.csv``, and ``footing.png`` with matplotlib) into ``out``."""
    print(f"q_lim / su (Prandtl {PRANDTL:.4f}); graded grids")
    curves: dict[str, FootingRun] = {}
    for element, locking, hs in (("q4", "bbar", (1 / 8, 1 / 16, 1 / 32)),
                                 ("q8", "none", (1 / 8, 1 / 16, 1 / 32))):  # fmt: skip
        for rough in (False, True):
            runs = [run_footing(h, element, locking=locking, rough=rough) for h in hs]
            label = f"{element} {locking} {'rough' if rough else 'smooth'}"
            cells = ", ".join(
                f"h=B/{round(1 / h)}: {r.limit:.4f} ({100 * (r.limit / PRANDTL - 1):+.1f} %)"
                for h, r in zip(hs, runs, strict=True)
            )
            print(f"{label}: {cells}", flush=True)
            curves[f"{label} h=B/{round(1 / hs[-1])}"] = runs[-1]
    header = ["settlement", *curves]
    cols = [next(iter(curves.values())).settlement] + [r.pressure / r.su for r in curves.values()]
    write_csv(out / "footing.csv", header, cols)
    from ..plots import _pyplot, have_matplotlib, save_figure

    if have_matplotlib():
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(6, 4))
        for name, r in curves.items():
            ax.plot(r.settlement, r.pressure / r.su, label=name)
        ax.axhline(PRANDTL, color="k", ls="--", lw=0.8, label="2 + π")
        ax.set_xlabel("settlement [m]")
        ax.set_ylabel("q / su")
        ax.legend(fontsize=7)
        fig.tight_layout()
        save_figure(fig, out / "footing.png")
    print(f"wrote {out / 'footing.csv'}")


if __name__ == "__main__":
    main()
