"""Quadratic B-spline basis on a uniform Q4 grid (Steffen, Kirby & Berzins 2008).

One quadratic B-spline per grid node, centred on it, support ±1.5 h:
N(ξ) = ¾ − ξ² for |ξ| ≤ ½ and ½ (3/2 − |ξ|)² for ½ < |ξ| ≤ 3/2 (ξ = (x − x_i)/h); C¹ and,
in the interior, partition of unity and linear reproduction.  Up to 3×3 nodes per point
(padded to 4×4 slots).

Boundary treatment: the splines of the nodes that would lie outside the grid are missing,
so the functions are renormalised, N_i ← N_i / Σ_j N_j (consistent gradient).  This keeps
the partition of unity at the grid boundary but not linear reproduction within 1.5 h of it
(pinned as an expected failure in the tests); boundary-modified splines would restore it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._types import FloatArray, IntArray
from ..grid.structured import StructuredGrid
from .base import BASES, DomainMixin, Interactions, deform
from .gimp import node_window, require_uniform_q4, tensor_table, uniform_spacing


def bspline2_1d(d: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
    """Quadratic B-spline value and derivative d/dx_p at distances d (any shape)."""
    xi = d / h
    a = np.abs(xi)
    N = np.where(a <= 0.5, 0.75 - xi * xi, np.where(a < 1.5, 0.5 * (1.5 - a) ** 2, 0.0))
    dN = np.where(a <= 0.5, -2.0 * xi, np.where(a < 1.5, -np.sign(xi) * (1.5 - a), 0.0)) / h
    return N, dN


@BASES.register("bspline")
@dataclass(frozen=True)
class BSpline(DomainMixin):
    """Quadratic B-splines on uniform Q4 grids, renormalised at the grid boundary."""

    name: str = "bspline"
    requires: tuple[str, ...] = ()  # point data the basis needs

    def supports(self, grid: StructuredGrid) -> None:
        """Uniform Q4 grids only (the splines live on the Q4 node lattice)."""
        require_uniform_q4(grid, "bspline")

    def interactions(
        self,
        grid: StructuredGrid,
        position: FloatArray,
        cell: IntArray,
        local: FloatArray,
        domain: FloatArray | None = None,
    ) -> Interactions:
        """N_i and ∇N_i of the nodes ex−1..ex+2 × ey−1..ey+2 (zero outside the grid)."""
        hx, hy = uniform_spacing(grid, "bspline")
        ix, iy, okx, oky, dx, dy = node_window(grid, cell, position)
        Sx, dSx = bspline2_1d(dx, hx)
        Sy, dSy = bspline2_1d(dy, hy)
        Sx, dSx, Sy, dSy = Sx * okx, dSx * okx, Sy * oky, dSy * oky
        return tensor_table(grid, cell, (Sx, dSx), (Sy, dSy), ix, iy, True)

    def update_domain(self, domain: FloatArray, grad: FloatArray) -> FloatArray:
        """Domains are not used; they deform with ΔF for output."""
        return deform(domain, grad)
