"""Quadratic B-spline basis on a uniform Q4 grid (Steffen, Kirby & Berzins 2008).

One quadratic B-spline per grid node, centred on it, support ±1.5 h:
N(ξ) = ¾ − ξ² for |ξ| ≤ ½ and ½ (3/2 − |ξ|)² for ½ < |ξ| ≤ 3/2 (ξ = (x − x_i)/h); C¹ and,
in the interior, partition of unity and linear reproduction.  Up to 3×3 nodes per point
(padded to 4×4 slots).

Boundary treatment: the spline of the ghost node one spacing beyond a grid edge reaches
0.5 h into the grid.  By default (``boundary = "extrapolate"``) its value is extrapolated
linearly from the two nodes inside, u_{-1} = 2 u_0 − u_1, which folds its function into
theirs: N_0 ← N_0 + 2 N_{-1}, N_1 ← N_1 − N_{-1}.  Within 0.5 h of the edge the
functions become the linear pair (1 − t, t) (t = distance / h), non-negative and C¹ where
they join the interior splines, and the basis keeps the partition of unity *and* linear
reproduction up to the edge.  A fixed edge (u_0 = 0) then holds the material exactly at
the edge: the mirror condition u_{-1} = −u_1 of a ghost layer, without the ghost layer.
``boundary = "renormalise"`` drops the missing spline and renormalises,
N_i ← N_i / Σ_j N_j: partition of unity only (points next to a fixed edge can be carried
through it, e.g. the compacting column of docs/finite-strain.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .._types import FloatArray, IntArray
from ..errors import CmpmInputError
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


BOUNDARIES = ("extrapolate", "renormalise")


def fold_ghosts(
    S: FloatArray, dS: FloatArray, i: IntArray, last: int
) -> tuple[FloatArray, FloatArray]:
    """1-D functions (n, 4) of the window nodes i (n, 4) = e−1..e+2 with the ghost nodes
    −1 and last + 1 folded into the two nodes inside by linear extrapolation
    (u_{-1} = 2 u_0 − u_1); the ghost slots end with zero functions."""
    S, dS = S.copy(), dS.copy()
    for ghost, edge, inner in ((0, 1, 2), (3, 2, 1)):  # window slots: left, right edge
        out = (i[:, ghost] == -1) | (i[:, ghost] == last + 1)
        for f in (S, dS):
            g = np.where(out, f[:, ghost], 0.0)
            f[:, edge] += 2.0 * g
            f[:, inner] -= g
            f[:, ghost] -= g
    return S, dS


@BASES.register("bspline")
@dataclass(frozen=True)
class BSpline(DomainMixin):
    """Quadratic B-splines on uniform Q4 grids; ``boundary``: how the splines of the ghost
    nodes beyond a grid edge are treated (``extrapolate``, default, or ``renormalise``)."""

    boundary: str = "extrapolate"
    name: str = "bspline"
    requires: tuple[str, ...] = ()  # point data the basis needs
    deforms_domain: ClassVar[bool] = True  # update_domain is deform(domain, grad)

    def __post_init__(self) -> None:
        if self.boundary not in BOUNDARIES:
            raise CmpmInputError("bspline boundary", self.boundary, f"one of {BOUNDARIES}")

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
        if self.boundary == "renormalise":
            Sx, dSx = bspline2_1d(dx, hx)
            Sy, dSy = bspline2_1d(dy, hy)
            Sx, dSx, Sy, dSy = Sx * okx, dSx * okx, Sy * oky, dSy * oky
            return tensor_table(grid, cell, (Sx, dSx), (Sy, dSy), ix, iy, True)
        # distances to the ghost nodes too (the window's clipped ones are to the edge node)
        Sx, dSx = bspline2_1d(position[:, 0:1] - (grid.xs[0] + ix * hx), hx)
        Sy, dSy = bspline2_1d(position[:, 1:2] - (grid.ys[0] + iy * hy), hy)
        Sx, dSx = fold_ghosts(Sx, dSx, ix, grid.nx)
        Sy, dSy = fold_ghosts(Sy, dSy, iy, grid.ny)
        return tensor_table(grid, cell, (Sx, dSx), (Sy, dSy), ix, iy, False)

    def update_domain(self, domain: FloatArray, grad: FloatArray) -> FloatArray:
        """Domains are not used; they deform with ΔF for output."""
        return deform(domain, grad)
