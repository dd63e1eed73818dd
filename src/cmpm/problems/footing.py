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
from ..grid.structured import StructuredGrid
from ..io import write_csv
from ..kinematics import get_kinematics
from ..materials.base import Material
from ..materials.mohr_coulomb import Tresca
from ..points import MaterialPoints
from ..problem import Problem, Settings
from ..solver.quasistatic import Result, run

PRANDTL = 2.0 + np.pi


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
) -> FootingRun:
    """One footing run (defaults: Tresca, E/su = 5000, ν = 0.49, Q4 + B-bar, h = B/16)."""
    xs = graded(B, h, width, growth)
    ys_down = graded(B, h, depth, growth)
    ys = np.concatenate([-ys_down[::-1], [h, 2 * h]])
    grid = StructuredGrid.from_coordinates(xs, ys, element)
    kin = get_kinematics("plane_strain")
    pts = MaterialPoints.fill(grid, kin, region=(0.0, width, -depth, 0.0))
    bcs = [
        PrescribedDisplacement(grid.nodes_on("left"), 0),
        PrescribedDisplacement(grid.nodes_on("right"), 0),
        PrescribedDisplacement(grid.nodes_on("bottom"), 0),
        PrescribedDisplacement(grid.nodes_on("bottom"), 1),
    ]
    ground = grid.nodes[np.abs(grid.nodes[:, 1]) < 1e-9 * h, 0]
    xb = np.unique(ground[ground <= 0.5 * B + 1e-9 * h])
    base = np.column_stack([xb, np.zeros(xb.size)])
    surfaces = [SurfaceDisplacement(base, 1, -settlement / steps)]
    if rough:  # the symmetry node already has u_x = 0
        surfaces.append(SurfaceDisplacement(base[1:], 0, 0.0))
    mat = material or Tresca(E, nu, su)
    prob = Problem(grid, pts, kin, mat, bcs, surfaces, n_steps=steps)
    opts: dict[str, object] = {"q8": "quartic17"} if element == "q8" and recovery == "cmpm" else {}
    res = run(prob, Settings("knon", recovery=recovery, recovery_options=opts, locking=locking))
    assert all(s.surface_reactions is not None for s in res.steps)
    force = np.array([-float(np.sum(s.surface_reactions[0])) for s in res.steps])  # type: ignore[index]
    return FootingRun(
        res, settlement * np.arange(1, steps + 1) / steps, force / (0.5 * B), su, pts.n
    )


def main(out: Path = Path("cmpm-out/footing")) -> None:
    """Print the refinement table of docs/plasticity.md; write the load–settlement curves
    (``footing.csv``, and ``footing.png`` with matplotlib) into ``out``."""
    print(f"q_lim / su (Prandtl {PRANDTL:.4f}); graded grids")
    curves: dict[str, FootingRun] = {}
    for element, locking, hs in (("q4", "bbar", (1 / 8, 1 / 16, 1 / 32)),
                                 ("q8", "none", (1 / 8, 1 / 16))):  # fmt: skip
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
