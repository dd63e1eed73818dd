"""One cell in plane-strain compression: the element test through the whole MPM step.

A unit square (one Q4 cell, 2×2 material points) on rollers at the bottom and on the left
(symmetry), its top pushed down by the grid nodes, its right side free: plane-strain
unconfined compression (σ_xx = 0, ε_zz = 0, ε_yy driven), the ``biaxial`` path of
:mod:`cmpm.lab` from p0 = 0.  The field is homogeneous, so every point must follow the
single-point path exactly (the points move, but the bilinear cell reproduces the
homogeneous increment wherever they are); the Newton iterations per step show the
convergence of the consistent tangent.  The body may widen past the grid's right edge:
only the points must stay inside (they do up to 33 % lateral strain).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..constraints import PrescribedDisplacement
from ..errors import require_int, require_positive
from ..grid.structured import StructuredGrid
from ..kinematics import get_kinematics
from ..materials.base import Material
from ..points import MaterialPoints
from ..problem import Problem, Settings
from ..solver.quasistatic import Result, run


@dataclass(frozen=True)
class CellCompression:
    """The run and its driven strain per step."""

    result: Result
    strain_step: float


def run_cell_compression(
    material: Material, strain: float, steps: int, settings: Settings | None = None,
    cells: int = 1, element: str = "q4", time_step: float | None = None,
) -> CellCompression:  # fmt: skip
    """Compress the square to an axial strain ``strain`` (> 0, magnitude) in ``steps``
    equal steps (default settings: Newton, knon, the standard strain); ``cells`` × ``cells``
    cells of ``element`` (the homogeneous field then holds while no point crosses into
    another cell); ``time_step`` [s]: each step's duration (a viscoplastic material)."""
    strain = require_positive("strain", strain)
    steps = require_int("steps", steps, 1)
    cells = require_int("cells", cells, 1)
    grid = StructuredGrid.rectangle(0.0, 1.0, 0.0, 1.0, cells, cells, element)
    kin = get_kinematics("plane_strain")
    pts = MaterialPoints.fill(grid, kin)
    bcs = [
        PrescribedDisplacement(grid.nodes_on("left"), 0),
        PrescribedDisplacement(grid.nodes_on("bottom"), 1),
        PrescribedDisplacement(grid.nodes_on("top"), 1, -strain / steps),
    ]
    prob = Problem(grid, pts, kin, material, bcs, n_steps=steps, time_step=time_step)
    return CellCompression(run(prob, settings or Settings("knon")), strain / steps)
