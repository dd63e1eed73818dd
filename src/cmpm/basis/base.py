"""The padded point-node interaction table that every basis and recovery produces.

Assembly, transfers and recoveries only see :class:`Interactions`, never the basis that
made it, so adding a basis touches no core file.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from .. import kernels
from .._types import FloatArray, IntArray
from ..grid.structured import StructuredGrid
from ..registry import Registry

if TYPE_CHECKING:
    from ..points import MaterialPoints


#: relative size below which a point's function or gradient does not make a node active
TOUCH = 1e-10


@dataclass(frozen=True)
class Interactions:
    """Functions of each point over its (padded) node set.

    Attributes
    ----------
    node : (n, k) int array
        Node ids; padded slots hold a valid id with zero N and dN.
    N : (n, k) array
        Function values at the points.
    dN : (n, k, 2) array
        Physical gradients [1/m].
    cell : (n,) int array
        The cell that holds each point.
    cell_nodes : bool
        True when ``node[p]`` is exactly ``grid.cells[cell[p]]`` (standard basis); lets
        assembly sum per cell and scatter into the grid's fixed sparsity pattern.
    """

    node: IntArray
    N: FloatArray
    dN: FloatArray
    cell: IntArray
    cell_nodes: bool = False

    @property
    def n_points(self) -> int:
        """Number of points."""
        return int(self.node.shape[0])

    def dofs(self) -> IntArray:
        """(n, 2k) global DOFs in B-column order (x of node 0, y of node 0, x of node 1...)."""
        return (2 * self.node[:, :, None] + np.array([0, 1])).reshape(self.node.shape[0], -1)

    def gather(self, du: FloatArray) -> FloatArray:
        """Nodal vectors (n_node, 2) -> per-point local values (n, k, 2)."""
        return np.take(du, self.node, axis=0)  # ~3x faster than du[node] for large n

    def interpolate(self, du: FloatArray) -> FloatArray:
        """Σ_a N_a u_a at each point: (n_node, 2) -> (n, 2)."""
        return np.einsum("pk,pkc->pc", self.N, np.take(du, self.node, axis=0))

    def gradient(self, du_p: FloatArray) -> FloatArray:
        """∂Δu_i/∂x_j = Σ_a Δu_ai ∂N_a/∂x_j from gathered values (n, k, 2): (n, 2, 2)."""
        return np.matmul(du_p.transpose(0, 2, 1), self.dN)

    def scatter(self, values: FloatArray, n_nodes: int) -> FloatArray:
        """Σ_p N_ap q_p: per-point vectors (n, 2) -> nodal vectors (n_node, 2)."""
        out = np.empty((n_nodes, values.shape[1]))
        for c in range(values.shape[1]):
            out[:, c] = np.bincount(
                self.node.ravel(),
                weights=(self.N * values[:, c : c + 1]).ravel(),
                minlength=n_nodes,
            )
        return out

    def touched_nodes(self, n_nodes: int) -> np.ndarray:
        """(n_node,) bool: nodes with a function value or gradient at some point above
        :data:`TOUCH` of that point's largest.

        The relative floor drops nodes a point reaches only by round-off (a GIMP support
        ending exactly at a node, h + l − |d| ≈ 1e-16 h): such a node would carry a
        stiffness ~1e-30 of its neighbours' and leave the system singular in practice.
        A node dropped this way keeps Δu = 0, an error of at most that fraction.
        """
        nb = kernels.compiled()
        if nb is not None and self.N.size and self.dN.shape[:2] == self.N.shape:
            return nb.touched_nodes(  # type: ignore[no-any-return]
                self.node, self.N, self.dN, n_nodes, TOUCH
            )
        a = np.abs(self.N)
        # the two gradient components compared directly: a max() over the length-2 axis
        # is numpy's slow short-axis reduction (~0.3 s at 10⁶ points)
        g = (
            np.maximum(np.abs(self.dN[..., 0]), np.abs(self.dN[..., 1]))
            if self.dN.size
            else np.zeros_like(a)
        )
        nonzero = (a > TOUCH * a.max(axis=1, keepdims=True, initial=0.0)) | (
            g > TOUCH * g.max(axis=1, keepdims=True, initial=0.0)
        )
        mask = np.zeros(n_nodes, dtype=bool)
        mask[self.node[nonzero]] = True
        return mask


class Basis(Protocol):
    """A basis maps point data to interactions on a grid.

    ``requires`` names the point data it needs beyond positions (``"domain"``: the point
    domains of :class:`~cmpm.points.MaterialPoints`); ``supports`` rejects grids it cannot
    use.  Both are checked before the first step.
    """

    @property
    def name(self) -> str:
        """Registry name."""
        ...

    @property
    def requires(self) -> tuple[str, ...]:
        """Point data needed beyond positions."""
        ...

    def supports(self, grid: StructuredGrid) -> None:
        """Raise CmpmInputError if this basis cannot be used on ``grid``."""
        ...

    def interactions(
        self,
        grid: StructuredGrid,
        position: FloatArray,
        cell: IntArray,
        local: FloatArray,
        domain: FloatArray | None = None,
    ) -> Interactions:
        """Interactions of points at ``position`` located in ``cell`` at ``local`` (ξ, η),
        with point domains (n, 2, 2) for the bases that need them."""
        ...

    def update_domain(self, domain: FloatArray, grad: FloatArray) -> FloatArray:
        """Domains after a step with displacement-increment gradients grad (n, 2, 2)."""
        ...

    @property
    def deforms_domain(self) -> bool:
        """Whether :meth:`update_domain` is ΔF r (:func:`deform`), which the step then
        forms in the same pass as the points' motion (``solver.step.point_motion``)."""
        ...

    def geometry(self, points: MaterialPoints) -> FloatArray:
        """The point data passed as ``domain`` to :meth:`interactions`."""
        ...

    def advect(
        self,
        grid: StructuredGrid,
        points: MaterialPoints,
        du: FloatArray,
        start: MaterialPoints | None = None,
    ) -> MaterialPoints:
        """Final say on the updated ``points`` (CPDI2 moves the corners of ``start``, the
        points at the start of the step, default ``points``, and re-centres)."""
        ...


def deform(domain: FloatArray, grad: FloatArray) -> FloatArray:
    """Domain vectors after ΔF = I + ∇Δu: r_k ← ΔF r_k for (n, 2, 2) ``domain[p, k]``."""
    nb = kernels.compiled()
    if nb is not None:
        return nb.deform(  # type: ignore[no-any-return]
            np.ascontiguousarray(domain), np.ascontiguousarray(grad), np.empty(domain.shape)
        )
    F = np.eye(2)[None] + grad
    return np.matmul(domain, F.transpose(0, 2, 1))


class DomainMixin:
    """Default hooks: the domain vectors are the geometry, and the points are final."""

    def geometry(self, points: MaterialPoints) -> FloatArray:
        """``points.domain`` (n, 2, 2)."""
        return points.domain

    def advect(
        self,
        grid: StructuredGrid,
        points: MaterialPoints,
        du: FloatArray,
        start: MaterialPoints | None = None,
    ) -> MaterialPoints:
        """The points with their corners left to be derived from the domain, x_p ± r1 ± r2
        (:meth:`~cmpm.points.MaterialPoints.corner_positions`; 64 MB a step at 10⁶ points
        that no derived-corner basis reads)."""
        return points.evolve(corners=_DERIVED)


#: empty corners: derive them from the positions and domains when asked
_DERIVED = np.zeros((0, 4, 2))
BASES: Registry[Basis] = Registry("basis")


def get_basis(name: str) -> Basis:
    """Basis by registry name."""
    return BASES.get(name)
