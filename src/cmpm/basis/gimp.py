"""uGIMP and contiguous GIMP (Bardenhagen & Kober 2004; docs/bases-and-mappings.md).

1-D weighting functions S(d) of the distance d = x_p − x_i for a point of half-width l
(0 < l ≤ h/2) on a uniform grid of spacing h (the table of docs/bases-and-mappings.md,
cross-checked with AMPLE's SvpGIMP), tensor products in 2-D, up to 3×3 nodes per point
(padded to 4×4 slots).
The half-widths are the lengths of the point's domain vectors (``MaterialPoints.domain``;
l = h/4 for 2×2 points per cell).

Boundary treatment (docs/bases-and-mappings.md): the domains of points next to the grid
boundary stick out of it, so Σ_i S_ip < 1 there; the functions are renormalised,
S_ip ← S_ip / Σ_j S_jp (with the consistent gradient), which keeps the partition of unity
but not linear reproduction within l of the boundary.

``contiguous=True`` (cpGIMP) updates the half-widths with the stretch of each step,
l ← l (1 + Δε_xx) and likewise in y; uGIMP keeps them constant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .. import kernels
from .._types import BoolArray, FloatArray, IntArray
from ..errors import CmpmInputError
from ..grid.structured import StructuredGrid
from .base import BASES, DomainMixin, Interactions


def uniform_spacing(grid: StructuredGrid, what: str) -> tuple[float, float]:
    """(h_x, h_y) of a uniform grid; other grids raise CmpmInputError."""
    hx, hy = np.diff(grid.xs), np.diff(grid.ys)
    if not (np.allclose(hx, hx[0], rtol=1e-9) and np.allclose(hy, hy[0], rtol=1e-9)):
        raise CmpmInputError("basis", what, "needs a uniform grid (equal cells in each direction)")
    return float(hx[0]), float(hy[0])


def require_uniform_q4(grid: StructuredGrid, name: str) -> tuple[float, float]:
    """(h_x, h_y) of a uniform Q4 grid; any other grid raises CmpmInputError naming ``name``."""
    if grid.element.name != "q4":
        raise CmpmInputError("basis", name, f"needs a Q4 grid, not {grid.element.name}")
    return uniform_spacing(grid, name)


def node_window(
    grid: StructuredGrid, cell: IntArray, position: FloatArray
) -> tuple[IntArray, IntArray, BoolArray, BoolArray, FloatArray, FloatArray]:
    """The 4×4 node window ex−1..ex+2 × ey−1..ey+2 of each point's cell.

    Returns node columns ix and rows iy (n, 4), masks of those inside the grid, and the
    distances dx = x_p − x_i, dy = y_p − y_j (n, 4) (clipped indices where outside).
    """
    ex, ey = cell % grid.nx, cell // grid.nx
    off = np.arange(-1, 3)
    ix, iy = ex[:, None] + off, ey[:, None] + off
    okx, oky = (ix >= 0) & (ix <= grid.nx), (iy >= 0) & (iy <= grid.ny)
    dx = position[:, 0:1] - grid.xs[np.clip(ix, 0, grid.nx)]
    dy = position[:, 1:2] - grid.ys[np.clip(iy, 0, grid.ny)]
    return ix, iy, okx, oky, dx, dy


def gimp_1d(d: FloatArray, h: float, lp: FloatArray) -> tuple[FloatArray, FloatArray]:
    """uGIMP S(d) and dS/dx_p for distances d (n, m) and half-widths lp (n, 1)."""
    ad = np.abs(d)
    S = np.zeros_like(d)
    dS = np.zeros_like(d)
    inner = ad <= lp  # domain covers the node
    mid = (ad > lp) & (ad <= h - lp)
    outer = (ad > h - lp) & (ad < h + lp)
    S = np.where(inner, 1.0 - (d * d + lp * lp) / (2.0 * h * lp), S)
    dS = np.where(inner, -d / (h * lp), dS)
    S = np.where(mid, 1.0 - ad / h, S)
    dS = np.where(mid, -np.sign(d) / h, dS)
    S = np.where(outer, (h + lp - ad) ** 2 / (4.0 * h * lp), S)
    dS = np.where(outer, -np.sign(d) * (h + lp - ad) / (2.0 * h * lp), dS)
    return S, dS


def tensor_table(
    grid: StructuredGrid,
    cell: IntArray,
    fx: tuple[FloatArray, FloatArray],
    fy: tuple[FloatArray, FloatArray],
    ix: IntArray,
    iy: IntArray,
    renormalise: bool,
) -> Interactions:
    """2-D interactions from 1-D functions on node columns ix (n, m) and rows iy (n, m)."""
    (Sx, dSx), (Sy, dSy) = fx, fy
    n = Sx.shape[0]
    N = (Sx[:, :, None] * Sy[:, None, :]).reshape(n, -1)
    dNx = (dSx[:, :, None] * Sy[:, None, :]).reshape(n, -1)
    dNy = (Sx[:, :, None] * dSy[:, None, :]).reshape(n, -1)
    if renormalise:  # S / ΣS and its gradient (∇S ΣS − S ∇ΣS) / (ΣS)²
        tot = N.sum(axis=1, keepdims=True)
        gx, gy = dNx.sum(axis=1, keepdims=True), dNy.sum(axis=1, keepdims=True)
        dNx = (dNx * tot - N * gx) / tot**2
        dNy = (dNy * tot - N * gy) / tot**2
        N = N / tot
    node = grid.lattice[np.clip(iy, 0, grid.ny)[:, None, :], np.clip(ix, 0, grid.nx)[:, :, None]]
    return Interactions(node.reshape(n, -1), N, np.stack([dNx, dNy], axis=-1), cell)


@BASES.register("gimp")
@dataclass(frozen=True)
class GIMP(DomainMixin):
    """uGIMP (default) or contiguous GIMP on uniform Q4 grids."""

    contiguous: bool = False
    renormalise: bool = True
    name: str = "gimp"
    requires: tuple[str, ...] = ("domain",)  # point data the basis needs
    deforms_domain: ClassVar[bool] = False  # update_domain stretches or keeps them

    def supports(self, grid: StructuredGrid) -> None:
        """Q4 grids with uniform spacing."""
        require_uniform_q4(grid, "gimp")

    def interactions(
        self,
        grid: StructuredGrid,
        position: FloatArray,
        cell: IntArray,
        local: FloatArray,
        domain: FloatArray | None = None,
    ) -> Interactions:
        """S_ip and ∇S_ip over the 4×4 nodes around each point's cell (padded with zeros)."""
        hx, hy = uniform_spacing(grid, "gimp")
        if domain is None:
            raise CmpmInputError("basis", "gimp", "needs point domains (MaterialPoints.domain)")
        lx = np.linalg.norm(domain[:, 0], axis=1)[:, None]
        ly = np.linalg.norm(domain[:, 1], axis=1)[:, None]
        if (
            np.any(lx <= 0)
            or np.any(ly <= 0)
            or np.any(lx > hx / 2 + 1e-12)
            or np.any(ly > hy / 2 + 1e-12)
        ):
            raise CmpmInputError("point half-widths", "outside (0, h/2]", "GIMP needs 0 < l <= h/2")
        nb = kernels.compiled()
        if nb is not None and grid.element.name == "q4":
            node, N, dN = nb.gimp_functions(
                np.asarray(cell, dtype=np.intp), np.ascontiguousarray(position, dtype=float),
                np.ascontiguousarray(lx[:, 0]), np.ascontiguousarray(ly[:, 0]), grid.xs,
                grid.ys, self.renormalise, np.empty((cell.size, 16), dtype=np.int64),
                np.empty((cell.size, 16)), np.empty((cell.size, 16, 2)),
            )  # fmt: skip
            return Interactions(node, N, dN, cell)
        ix, iy, okx, oky, dx, dy = node_window(grid, cell, position)
        Sx, dSx = gimp_1d(dx, hx, lx)
        Sy, dSy = gimp_1d(dy, hy, ly)
        Sx, dSx, Sy, dSy = Sx * okx, dSx * okx, Sy * oky, dSy * oky
        return tensor_table(grid, cell, (Sx, dSx), (Sy, dSy), ix, iy, self.renormalise)

    def update_domain(self, domain: FloatArray, grad: FloatArray) -> FloatArray:
        """uGIMP: unchanged; contiguous GIMP: stretched by (1 + Δε_xx), (1 + Δε_yy)."""
        if not self.contiguous:
            return domain.copy()
        out = domain.copy()
        out[:, 0] *= (1.0 + grad[:, 0, 0])[:, None]
        out[:, 1] *= (1.0 + grad[:, 1, 1])[:, None]
        return out


def _contiguous_gimp(**kwargs: object) -> GIMP:
    return GIMP(contiguous=True, name="cpgimp", **kwargs)  # type: ignore[arg-type]


#: contiguous GIMP: the point domains stretch with the normal strains of every step
BASES.register("cpgimp")(_contiguous_gimp)
