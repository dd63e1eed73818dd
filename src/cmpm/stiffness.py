"""Stiffness strategies ``kconst`` and ``knon`` (P17 §4.2, docs/algorithm.md).

* ``kconst``: the FE stiffness from the 2×2 Gauss points (full for Q4, reduced for Q8,
  docs/algorithm.md) of the cells filled at the start, assembled once and reused every step.
* ``knon``: K = Σ_p B(x_p)ᵀ D_p B(x_p) V_p from the current material points, every step.

Both always use the *basis* functions, never the recovery's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Protocol

import numpy as np
import scipy.sparse as sp

from ._types import BoolArray, FloatArray, IntArray
from .assembly import assemble_cell_blocks, cell_pattern, element_matrices
from .assembly import stiffness as assemble_stiffness
from .basis.base import Basis, Interactions
from .basis.standard import StandardBasis
from .grid.elements import cell_points
from .grid.structured import Location, StructuredGrid
from .kinematics import Kinematics
from .materials.base import Material, MaterialSet, as_material_set
from .points import MaterialPoints
from .registry import Registry


class Stiffness(Protocol):
    """Gives the step's stiffness and which nodes / cells carry it."""

    name: str

    @property
    def fresh(self) -> bool:
        """Whether :meth:`matrix` builds a new matrix every step that nothing else holds,
        so that the step may spend its storage on the reduced matrix and let it go after
        the solve (knon); False for a matrix kept across steps (kconst).  A strategy that
        does not say is taken as keeping its matrix."""
        ...

    def prepare(
        self,
        grid: StructuredGrid,
        points: MaterialPoints,
        kinematics: Kinematics,
        materials: MaterialSet | Material,
        basis: Basis,
    ) -> None:
        """Called once before the first step with the initial points."""
        ...

    def matrix(
        self,
        grid: StructuredGrid,
        points: MaterialPoints,
        location: Location,
        inter: Interactions,
        kinematics: Kinematics,
        materials: MaterialSet | Material,
    ) -> tuple[sp.csr_matrix, BoolArray, BoolArray]:
        """(K, active_nodes (n_node,), active_cells (n_cell,)) for this step."""
        ...


STIFFNESS: Registry[Stiffness] = Registry("stiffness")


def cell_elastic_tangents(
    grid: StructuredGrid, cells: IntArray, points: MaterialPoints, materials: MaterialSet | Material
) -> FloatArray:
    """Elastic matrices for the FE-type stiffnesses: (4, 4) or (len(cells), 4, 4).

    With one material its D_e.  With several, each cell gets the volume average of the
    elastic matrices of the points it holds (exact for a cell of one material; a cell with
    no point gets the first material's).
    """
    materials = as_material_set(materials)
    if len(materials) == 1:
        return materials.elastic_tangents(points.material)
    D_p = materials.elastic_tangents(points.material)  # (n, 4, 4)
    cell = grid.locate(points.position).cell
    w = np.bincount(cell, weights=points.volume, minlength=grid.n_cells)
    D_c = np.zeros((grid.n_cells, 16))
    for k in range(16):  # the 16 entries of D, not the points
        D_c[:, k] = np.bincount(
            cell, weights=points.volume * D_p.reshape(-1, 16)[:, k], minlength=grid.n_cells
        )
    empty = w <= 0
    D_c[~empty] /= w[~empty, None]
    D_c[empty] = materials.materials[0].elastic_tangent().ravel()
    return D_c[cells].reshape(-1, 4, 4)


def gauss_interactions(
    grid: StructuredGrid, cells: np.ndarray, kinematics: Kinematics, n_gauss: int = 2
) -> tuple[Interactions, FloatArray, FloatArray]:
    """Basis interactions, positions (m, 2) and weights w det J (× r) (m,) at Gauss points."""
    local, w = cell_points(n_gauss, "gauss")
    q = local.shape[0]
    cell = np.repeat(cells, q)
    loc = np.tile(local, (cells.size, 1))
    h = grid.cell_size(cell)
    ex, ey = cell % grid.nx, cell // grid.nx
    pos = np.column_stack(
        [
            grid.xs[ex] + 0.5 * (loc[:, 0] + 1.0) * h[:, 0],
            grid.ys[ey] + 0.5 * (loc[:, 1] + 1.0) * h[:, 1],
        ]
    )
    weight = np.tile(w, cells.size) * 0.25 * h[:, 0] * h[:, 1] * kinematics.weight(pos)
    # FE functions at Gauss points whatever the basis: kconst/GM are FE-type stiffnesses
    return StandardBasis().interactions(grid, pos, cell, loc), pos, weight


@STIFFNESS.register("kconst")
@dataclass
class KConst:
    """FE stiffness at the Gauss points of the initially filled cells, built once."""

    name: str = "kconst"
    fresh: ClassVar[bool] = False  # one matrix for the run
    n_gauss: int = 2
    _K: sp.csr_matrix | None = field(default=None, repr=False)
    _nodes: BoolArray | None = field(default=None, repr=False)
    _cells: BoolArray | None = field(default=None, repr=False)

    def prepare(
        self,
        grid: StructuredGrid,
        points: MaterialPoints,
        kinematics: Kinematics,
        materials: MaterialSet | Material,
        basis: Basis,
    ) -> None:
        """Assemble K_e = Σ_g Bᵀ D B w_g det J_g [r_g] over the cells holding points at t = 0."""
        cells = np.zeros(grid.n_cells, dtype=bool)
        cells[grid.locate(points.position).cell] = True  # a mask, not np.unique's sort/hash
        filled = np.flatnonzero(cells)
        inter, pos, weight = gauss_interactions(grid, filled, kinematics, self.n_gauss)
        D = cell_elastic_tangents(grid, filled, points, materials)
        if D.ndim == 3:
            D = np.repeat(D, self.n_gauss**2, axis=0)
        self._K = assemble_stiffness(inter, kinematics, pos, D, weight, grid.n_dofs, grid)
        self._nodes = inter.touched_nodes(grid.n_nodes)
        self._cells = cells

    def matrix(
        self,
        grid: StructuredGrid,
        points: MaterialPoints,
        location: Location,
        inter: Interactions,
        kinematics: Kinematics,
        materials: MaterialSet | Material,
    ) -> tuple[sp.csr_matrix, BoolArray, BoolArray]:
        """The stiffness assembled in :meth:`prepare`."""
        assert self._K is not None and self._nodes is not None and self._cells is not None
        return self._K, self._nodes, self._cells


@STIFFNESS.register("knon")
@dataclass
class KNon:
    """Stiffness integrated at the current material points, re-assembled every step."""

    name: str = "knon"
    fresh: ClassVar[bool] = True  # re-assembled every step

    def prepare(
        self,
        grid: StructuredGrid,
        points: MaterialPoints,
        kinematics: Kinematics,
        materials: MaterialSet | Material,
        basis: Basis,
    ) -> None:
        """Build the grid's CSR pattern once (the grid is fixed in space)."""
        cell_pattern(grid)

    def matrix(
        self,
        grid: StructuredGrid,
        points: MaterialPoints,
        location: Location,
        inter: Interactions,
        kinematics: Kinematics,
        materials: MaterialSet | Material,
    ) -> tuple[sp.csr_matrix, BoolArray, BoolArray]:
        """K = Σ_p B_pᵀ D_p B_p V_p; active nodes are those the points touch."""
        D = as_material_set(materials).elastic_tangents(points.material)
        K = assemble_stiffness(
            inter, kinematics, points.position, D, points.volume, grid.n_dofs, grid
        )
        cells = np.zeros(grid.n_cells, dtype=bool)
        cells[location.cell] = True
        return K, inter.touched_nodes(grid.n_nodes), cells


@STIFFNESS.register("knon_gauss")
@dataclass
class KNonGauss:
    """Gauss mapping (GM): K = Σ_e α_e K_e^FE over the cells holding points
    (docs/bases-and-mappings.md).

    K_e^FE is the element stiffness at the cell's 2×2 Gauss points (as kconst) and
    α_e = Σ_{p∈e} V_p / V_e the fill fraction of the cell this step (1 for a full cell,
    where K_e is exactly the kconst matrix).  The stiffness therefore follows the material
    like knon but is integrated by a quadrature rule, not by the moving points.  With a
    linear elastic material D_g is the material's D.  (The internal force of the
    ``equilibrium`` right-hand side is Gauss-mapped too: ``assembly.gauss_internal_force``.)
    """

    name: str = "knon_gauss"
    fresh: ClassVar[bool] = True  # Σ α_e K_e summed anew every step
    n_gauss: int = 2
    _blocks: FloatArray | None = field(default=None, repr=False)
    _cell_volume: FloatArray | None = field(default=None, repr=False)

    def prepare(
        self,
        grid: StructuredGrid,
        points: MaterialPoints,
        kinematics: Kinematics,
        materials: MaterialSet | Material,
        basis: Basis,
    ) -> None:
        """Element stiffness and volume (× r per radian) of every cell, once."""
        cells = np.arange(grid.n_cells)
        inter, pos, weight = gauss_interactions(grid, cells, kinematics, self.n_gauss)
        D = cell_elastic_tangents(grid, cells, points, materials)
        if D.ndim == 3:
            D = np.repeat(D, self.n_gauss**2, axis=0)
        Ke = element_matrices(inter, kinematics, pos, D, weight)  # (n_cells·q, m, m)
        q = self.n_gauss**2
        self._blocks = Ke.reshape(grid.n_cells, q, -1).sum(axis=1)
        self._cell_volume = weight.reshape(grid.n_cells, q).sum(axis=1)
        cell_pattern(grid)

    def matrix(
        self,
        grid: StructuredGrid,
        points: MaterialPoints,
        location: Location,
        inter: Interactions,
        kinematics: Kinematics,
        materials: MaterialSet | Material,
    ) -> tuple[sp.csr_matrix, BoolArray, BoolArray]:
        """K = Σ_e α_e K_e with this step's fill fractions."""
        assert self._blocks is not None and self._cell_volume is not None
        filled = np.bincount(location.cell, weights=points.volume, minlength=grid.n_cells)
        cells = np.flatnonzero(filled > 0)
        alpha = filled[cells] / self._cell_volume[cells]
        K = assemble_cell_blocks(grid, cells, self._blocks[cells] * alpha[:, None])
        active = np.zeros(grid.n_cells, dtype=bool)
        active[cells] = True
        return K, grid.cell_mask_to_node_mask(active), active


def get_stiffness(name: str) -> Stiffness:
    """Stiffness strategy by name (``kconst`` or ``knon``)."""
    return STIFFNESS.get(name)
