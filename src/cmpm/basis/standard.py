"""Standard MPM basis: the FE shape functions of the cell that holds the point."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .. import kernels
from .._types import FloatArray, IntArray
from ..grid.structured import StructuredGrid
from .base import BASES, DomainMixin, Interactions, deform


@BASES.register("standard")
@dataclass(frozen=True)
class StandardBasis(DomainMixin):
    """N_a(ξ_p) of the Q4/Q8 cell that contains the point (docs/conventions.md).

    On a rectangular cell ∂N/∂x = (2/h_x) ∂N/∂ξ and ∂N/∂y = (2/h_y) ∂N/∂η (docs/conventions.md).
    Local coordinates outside [-1, 1] extrapolate the cell's polynomial.
    """

    name: str = "standard"
    requires: tuple[str, ...] = ()  # point data the basis needs
    deforms_domain: ClassVar[bool] = True  # update_domain is deform(domain, grad)

    def supports(self, grid: StructuredGrid) -> None:
        """Every structured Q4/Q8 grid is supported."""

    def interactions(
        self,
        grid: StructuredGrid,
        position: FloatArray,
        cell: IntArray,
        local: FloatArray,
        domain: FloatArray | None = None,
    ) -> Interactions:
        """Interactions of n points over the n_en nodes of their cells.

        Parameters
        ----------
        grid : StructuredGrid
        position : (n, 2) array (unused; the local coordinates carry the position)
        cell : (n,) int array
        local : (n, 2) array of (ξ, η)
        domain : ignored
        """
        nb = kernels.compiled()
        if nb is not None:
            k = grid.element.n_nodes
            n = len(cell)
            # allocated by numpy (huge pages), filled by the kernel: see cmpm._compiled
            cell = np.asarray(cell, dtype=np.intp)
            node, N, dN = nb.cell_functions(
                np.ascontiguousarray(local, dtype=float), cell, grid.cells, grid.xs, grid.ys,
                grid.element.name == "q8", np.empty((n, k), dtype=np.intp), np.empty((n, k)),
                np.empty((n, k, 2)),
            )  # fmt: skip
            return Interactions(node, N, dN, cell, cell_nodes=True)
        el = grid.element
        N = el.shape(local[:, 0], local[:, 1])
        dN = el.dshape(local[:, 0], local[:, 1]).copy()
        h = grid.cell_size(cell)
        dN[:, :, 0] *= 2.0 / h[:, 0:1]
        dN[:, :, 1] *= 2.0 / h[:, 1:2]
        return Interactions(grid.cells[cell], N, dN, cell, cell_nodes=True)

    def update_domain(self, domain: FloatArray, grad: FloatArray) -> FloatArray:
        """Domains deform with ΔF = I + ∇Δu (kept for output and for switching bases)."""
        return deform(domain, grad)
