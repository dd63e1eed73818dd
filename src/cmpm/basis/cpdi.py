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
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .._types import FloatArray, IntArray
from ..errors import CmpmInputError
from ..grid.structured import StructuredGrid
from .base import BASES, DomainMixin, Interactions, deform

if TYPE_CHECKING:
    from ..points import MaterialPoints

_SIGNS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])  # corners 1..4


@BASES.register("cpdi")
@dataclass(frozen=True)
class CPDI(DomainMixin):
    """CPDI1 with parallelogram domains on Q4 grids."""

    name: str = "cpdi"
    requires: tuple[str, ...] = ("domain",)  # point data the basis needs
    deforms_domain: ClassVar[bool] = True  # update_domain is deform(domain, grad)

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
            raise CmpmInputError(
                "point domains",
                f"{int(np.sum(V <= 0))} degenerate or inverted",
                "CPDI needs r1 × r2 > 0",
            )
        n = position.shape[0]
        corners = (
            position[:, None, :]
            + _SIGNS[None, :, 0:1] * r1[:, None, :]
            + _SIGNS[None, :, 1:2] * r2[:, None, :]
        )
        nodes, Nc = _corner_functions(grid, corners)  # (n, corner, node), extrapolated outside
        a = np.column_stack([r1[:, 1] - r2[:, 1], r2[:, 0] - r1[:, 0]]) / V[:, None]
        b = np.column_stack([r1[:, 1] + r2[:, 1], -r1[:, 0] - r2[:, 0]]) / V[:, None]
        w = np.stack([a, b, -a, -b], axis=1)  # (n, corner, 2)
        N = 0.25 * Nc
        dN = Nc[..., None] * w[:, :, None, :]  # (n, corner, node, 2)
        return Interactions(nodes.reshape(n, 16), N.reshape(n, 16), dN.reshape(n, 16, 2), cell)

    def update_domain(self, domain: FloatArray, grad: FloatArray) -> FloatArray:
        """r ← ΔF r with ΔF = I + ∇Δu at the point."""
        return deform(domain, grad)


def _corner_functions(grid: StructuredGrid, corners: FloatArray) -> tuple[IntArray, FloatArray]:
    """Grid FE values at the corners (n, 4) of each point: nodes (n, 4, n_en), N (n, 4, n_en).

    Corners outside the grid use the nearest boundary cell, extrapolated.
    """
    n = corners.shape[0]
    c = corners.reshape(-1, 2)
    ex = np.clip(np.searchsorted(grid.xs, c[:, 0], side="right") - 1, 0, grid.nx - 1)
    ey = np.clip(np.searchsorted(grid.ys, c[:, 1], side="right") - 1, 0, grid.ny - 1)
    loc = grid.local_coordinates(c, ex, ey)
    N = grid.element.shape(loc[:, 0], loc[:, 1]).reshape(n, 4, -1)
    return grid.cells[ey * grid.nx + ex].reshape(n, 4, -1), N


def quad_weights(corners: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """CPDI2 corner weights of quadrilaterals (n, 4, 2), counter-clockwise.

    Returns w_f (n, 4) = ∫ M_c dA / V, w_g (n, 4, 2) = ∫ ∇M_c dA / V and the area V (n,),
    with M_c the bilinear functions of the quadrilateral; 2×2 Gauss is exact here (the
    integrands are at most quadratic per direction).
    """
    signs = _SIGNS
    g = 1.0 / np.sqrt(3.0)
    n = corners.shape[0]
    wf = np.zeros((n, 4))
    wg = np.zeros((n, 4, 2))
    V = np.zeros(n)
    for s in (-g, g):
        for t in (-g, g):
            M = 0.25 * (1 + signs[:, 0] * s) * (1 + signs[:, 1] * t)  # (4,)
            dM = 0.25 * np.column_stack(
                [signs[:, 0] * (1 + signs[:, 1] * t), signs[:, 1] * (1 + signs[:, 0] * s)]
            )  # (4, 2) d/ds, d/dt
            J = np.einsum("pci,cj->pij", corners, dM)  # (n, 2, 2): ∂x_i/∂(s, t)_j
            det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
            # ∇_x M = J^{-T} ∇_st M; times det J: adj(J)^T ∇_st M
            adjT = np.stack(
                [np.stack([J[:, 1, 1], -J[:, 1, 0]], -1), np.stack([-J[:, 0, 1], J[:, 0, 0]], -1)],
                1,
            )  # (n, 2, 2)
            wf += M[None, :] * det[:, None]
            wg += np.einsum("pij,cj->pci", adjT, dM)
            V += det
    return wf / V[:, None], wg / V[:, None, None], V


@BASES.register("cpdi2")
@dataclass(frozen=True)
class CPDI2(DomainMixin):
    """CPDI2 (Sadeghirad, Brannon & Guilkey 2013): quadrilateral domains whose corners move
    with the grid displacement field.

    S_ip = Σ_c w_f,c N_i(x_c), ∇S_ip = Σ_c w_g,c N_i(x_c) with the weights of
    :func:`quad_weights`; the point sits at the domain's centroid Σ_c w_f,c x_c, which makes
    linear fields exact for any (convex) quadrilateral.  After each step the corners are
    moved with the FE interpolation of Δu and the point is re-centred.
    """

    name: str = "cpdi2"
    requires: tuple[str, ...] = ("corners",)  # point data the basis needs
    deforms_domain: ClassVar[bool] = True  # update_domain is deform(domain, grad)

    def supports(self, grid: StructuredGrid) -> None:
        """Q4 grids (graded allowed)."""
        if grid.element.name != "q4":
            raise CmpmInputError("basis", "cpdi2", f"needs a Q4 grid, not {grid.element.name}")

    def geometry(self, points: "MaterialPoints") -> FloatArray:  # noqa: UP037
        """The corner positions (n, 4, 2)."""
        return points.corner_positions()

    def interactions(
        self,
        grid: StructuredGrid,
        position: FloatArray,
        cell: IntArray,
        local: FloatArray,
        domain: FloatArray | None = None,
    ) -> Interactions:
        """16 slots: the 4 nodes of each corner's cell."""
        if domain is None or domain.shape[1:] != (4, 2):
            raise CmpmInputError(
                "basis", "cpdi2", "needs corner positions (MaterialPoints.corners)"
            )
        wf, wg, V = quad_weights(domain)
        if np.any(V <= 0):
            raise CmpmInputError(
                "point domains", f"{int(np.sum(V <= 0))} inverted", "CPDI2 needs area > 0"
            )
        nodes, Nc = _corner_functions(grid, domain)
        n = position.shape[0]
        N = wf[:, :, None] * Nc
        dN = wg[:, :, None, :] * Nc[..., None]
        return Interactions(nodes.reshape(n, 16), N.reshape(n, 16), dN.reshape(n, 16, 2), cell)

    def update_domain(self, domain: FloatArray, grad: FloatArray) -> FloatArray:
        """The parallelogram vectors deform with ΔF (kept for output)."""
        return deform(domain, grad)

    def advect(
        self,
        grid: StructuredGrid,
        points: MaterialPoints,
        du: FloatArray,
        start: MaterialPoints | None = None,
    ) -> "MaterialPoints":  # noqa: UP037
        """The corners of ``start`` (the points at the start of the step; their stored
        corners, or x_p ± r1 ± r2 where none are stored: the first CPDI2 step of a run or
        stage) move with the FE interpolation of Δu; x_p becomes their centroid."""
        from dataclasses import replace

        before = (points if start is None else start).corner_positions()
        nodes, Nc = _corner_functions(grid, before)
        corners = before + np.einsum("pcn,pcnk->pck", Nc, du[nodes])
        wf, _, _ = quad_weights(corners)
        return replace(points, corners=corners, position=np.einsum("pc,pck->pk", wf, corners))
