"""CPDI (convected particle domain interpolation, Sadeghirad, Brannon & Burghardt 2011).

Each point carries a parallelogram domain with corners x_c = x_p ± r1 ± r2 (the half-side
vectors of ``MaterialPoints.domain``), convected with the deformation: r ← ΔF r every step.
With corners x1 = x_p − r1 − r2, x2 = x_p + r1 − r2, x3 = x_p + r1 + r2, x4 = x_p − r1 + r2
and V = 4 (r1 × r2):

  S_ip = ¼ Σ_c N_i(x_c),
  ∇S_ip = (1/V) { [N_i(x1) − N_i(x3)] (r1y − r2y, r2x − r1x)
                 + [N_i(x2) − N_i(x4)] (r1y + r2y, −r1x − r2x) },

with N_i the grid's Q4 functions: ∇S_ip is the average over the domain of the gradient
of the corner interpolant Σ_c N_i(x_c) M_c(x), M_c bilinear in the domain's own
coordinates (checked by quadrature in the tests).  Each corner contributes the 4 nodes of
its cell, so the table has 16 slots (nodes may repeat; every sum treats that correctly).
A corner outside the grid uses the nearest boundary cell's functions extrapolated, which
keeps the partition of unity and linear reproduction.  With an undeformed rectangular
domain inside one cell, CPDI equals GIMP and the standard functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._types import FloatArray, IntArray
from ..errors import CmpmInputError
from ..grid.structured import StructuredGrid
from .base import BASES, Interactions

_SIGNS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])  # corners 1..4


@BASES.register("cpdi")
@dataclass(frozen=True)
class CPDI:
    """CPDI1 with parallelogram domains on Q4 grids."""

    name: str = "cpdi"
    requires: tuple[str, ...] = ("domain",)  # point data the basis needs

    def supports(self, grid: StructuredGrid) -> None:
        """Q4 grids (graded allowed)."""
        if grid.element.name != "q4":
            raise CmpmInputError("basis", "cpdi", f"needs a Q4 grid, not {grid.element.name}")

    def interactions(
        self,
        grid: StructuredGrid,
        position: FloatArray,
        cell: IntArray,
        local: FloatArray,
        domain: FloatArray | None = None,
    ) -> Interactions:
        """S_ip and ∇S_ip of spec/CPDI over the nodes of the 4 corner cells."""
        if domain is None:
            raise CmpmInputError("basis", "cpdi", "needs point domains (MaterialPoints.domain)")
        r1, r2 = domain[:, 0], domain[:, 1]
        V = 4.0 * (r1[:, 0] * r2[:, 1] - r1[:, 1] * r2[:, 0])
        if np.any(V <= 0):
            raise CmpmInputError("point domains", f"{int(np.sum(V <= 0))} degenerate or inverted",
                                 "CPDI needs r1 × r2 > 0")  # fmt: skip
        n = position.shape[0]
        corners = (
            position[:, None, :]
            + _SIGNS[None, :, 0:1] * r1[:, None, :]
            + _SIGNS[None, :, 1:2] * r2[:, None, :]
        )
        c = corners.reshape(-1, 2)
        ex = np.clip(np.searchsorted(grid.xs, c[:, 0], side="right") - 1, 0, grid.nx - 1)
        ey = np.clip(np.searchsorted(grid.ys, c[:, 1], side="right") - 1, 0, grid.ny - 1)
        loc = grid.local_coordinates(c, ex, ey)  # may lie outside [-1, 1]: extrapolation
        Nc = grid.element.shape(loc[:, 0], loc[:, 1]).reshape(n, 4, 4)  # (n, corner, node)
        nodes = grid.cells[ey * grid.nx + ex].reshape(n, 4, 4)
        a = np.column_stack([r1[:, 1] - r2[:, 1], r2[:, 0] - r1[:, 0]]) / V[:, None]
        b = np.column_stack([r1[:, 1] + r2[:, 1], -r1[:, 0] - r2[:, 0]]) / V[:, None]
        w = np.stack([a, b, -a, -b], axis=1)  # (n, corner, 2)
        N = 0.25 * Nc
        dN = Nc[..., None] * w[:, :, None, :]  # (n, corner, node, 2)
        return Interactions(nodes.reshape(n, 16), N.reshape(n, 16), dN.reshape(n, 16, 2), cell)

    def update_domain(self, domain: FloatArray, grad: FloatArray) -> FloatArray:
        """r ← ΔF r with ΔF = I + ∇Δu at the point."""
        return np.einsum("pij,pkj->pki", np.eye(2)[None] + grad, domain)
