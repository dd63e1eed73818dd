"""B-bar for material-point integration: the volumetric strain averaged over each cell.

Isochoric plastic flow (and ν → ½) locks Q4 with 2×2 points: the points' volumetric
strains over-constrain the displacement.  B-bar (Hughes 1980) replaces each point's
volumetric strain by the volume-weighted average over the points of its cell,

  B̄_p = B_p + ⅓ m (b̄_e − mᵀ B_p),   b̄_e = Σ_{q∈e} V_q mᵀ B_q / Σ_{q∈e} V_q,

m = [1, 1, 1, 0] (the hoop strain counts in axisymmetry).  The average follows the points
(the cells that hold them this step), so it works with moving points.  Everything is
expressed without forming B̄:

* strain: ε̄_p = ε_p + ⅓ m (ε̄_v,e − ε_v,p)  (the cell-average volumetric strain);
* internal force: Σ B̄_pᵀ σ_p V_p = Σ B_pᵀ [σ_p + m (p̄_e − p_p)] V_p with p = tr σ / 3
  (the cell-average mean stress);
* consistent tangent Σ B̄_pᵀ D_p B̄*_p V_p = Σ B_pᵀ Pᵀ D_p P B*_p V_p plus, per cell, the
  rank-two block u_e ⊗ b̄*_e + b̄_e ⊗ w_e + s_e b̄_e ⊗ b̄*_e (P = I − ⅓ m mᵀ), with B* the
  strain operator's own matrices (the basis, or CMPM's composite functions: then B̄* is
  built the same way from them).

It needs the same node set at every point of a cell (the standard basis, the composite
strain); GIMP, CPDI and B-spline points of one cell have different supports.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from . import kernels
from ._types import FloatArray, IntArray
from .basis.base import Interactions
from .errors import CmpmInputError
from .grid.structured import StructuredGrid
from .kinematics import Kinematics

if TYPE_CHECKING:
    from .assembly import TangentReuse

_M = np.array([1.0, 1.0, 1.0, 0.0])
_P = np.eye(4) - np.outer(_M, _M) / 3.0


@dataclass(frozen=True)
class CellAverage:
    """Volume-weighted averages over the points of each occupied cell.

    Attributes
    ----------
    group : (n,) index of each point's cell among the occupied ones.
    weight : (n,) V_p / Σ_{q∈e} V_q.
    first : (n_groups,) one point of each group.
    """

    group: IntArray
    weight: FloatArray
    first: IntArray

    @classmethod
    def of(cls, cell: IntArray, volume: FloatArray) -> CellAverage:
        """From the points' cells (n,) and volumes (n,)."""
        uniq, first, group = np.unique(cell, return_index=True, return_inverse=True)
        W = np.bincount(group, weights=volume, minlength=uniq.size)
        return cls(group.astype(np.intp), volume / W[group], first.astype(np.intp))

    @property
    def n_groups(self) -> int:
        """Number of occupied cells."""
        return int(self.first.size)

    def mean(self, values: FloatArray) -> FloatArray:
        """The cell average of ``values`` (n,) at every point (n,)."""
        sums = np.bincount(self.group, weights=self.weight * values, minlength=self.n_groups)
        return np.asarray(sums[self.group], dtype=float)

    def sum_rows(self, rows: FloatArray) -> FloatArray:
        """Σ over each cell of point rows (n, c) -> (n_groups, c)."""
        out = np.zeros((self.n_groups, rows.shape[1]))
        for j in range(rows.shape[1]):  # the few columns, not the points
            out[:, j] = np.bincount(self.group, weights=rows[:, j], minlength=self.n_groups)
        return out


def check_cell_node_sets(
    inter: Interactions, avg: CellAverage, what: str, locking: str = "bbar"
) -> None:
    """Refuse interactions whose node sets differ between points of one cell."""
    same = np.all(inter.node == inter.node[avg.first][avg.group], axis=1)
    if not same.all():
        raise CmpmInputError(
            "locking",
            locking,
            f"needs one node set per cell, but the {what} gives points of one cell different "
            "supports (GIMP, CPDI, B-spline); use the standard basis",
        )


def bbar_strain(strain: FloatArray, avg: CellAverage) -> FloatArray:
    """ε̄ (n, 4): each point's volumetric strain replaced by its cell's average."""
    nb = kernels.compiled()
    if nb is not None:
        rows = np.ascontiguousarray(strain, dtype=float)
        sums = np.zeros((nb.sum_parts(rows.shape[0]), avg.n_groups))
        return nb.cell_trace_average(  # type: ignore[no-any-return]
            rows, avg.group, avg.weight, sums, np.empty_like(rows)
        )
    vol = strain[:, 0] + strain[:, 1] + strain[:, 2]  # not numpy's slow short-axis sum
    out = strain.copy()
    out[:, :3] += ((avg.mean(vol) - vol) / 3.0)[:, None]
    return out


def bbar_stress(stress: FloatArray, avg: CellAverage) -> FloatArray:
    """σ with its mean stress replaced by the cell average: Σ Bᵀ (this) V = Σ B̄ᵀ σ V."""
    nb = kernels.compiled()
    if nb is not None:  # the average of tr σ over 3: the same shift
        rows = np.ascontiguousarray(stress, dtype=float)
        sums = np.zeros((nb.sum_parts(rows.shape[0]), avg.n_groups))
        return nb.cell_trace_average(  # type: ignore[no-any-return]
            rows, avg.group, avg.weight, sums, np.empty_like(rows)
        )
    p = (stress[:, 0] + stress[:, 1] + stress[:, 2]) / 3.0
    out = stress.copy()
    out[:, :3] += (avg.mean(p) - p)[:, None]
    return out


def _volumetric_rows(inter: Interactions, kin: Kinematics, x: FloatArray) -> FloatArray:
    """mᵀ B_p (n, 2k): the volumetric strain per nodal DOF."""
    n, k = inter.N.shape
    rows = np.zeros((n, 2 * k))
    rows[:, 0::2] = inter.dN[:, :, 0]
    rows[:, 1::2] = inter.dN[:, :, 1]
    if kin.axisymmetric:
        rows[:, 0::2] += inter.N / x[:, 0:1]
    return rows


def _bt_times(inter: Interactions, kin: Kinematics, x: FloatArray, v: FloatArray) -> FloatArray:
    """B_pᵀ v_p (n, 2k) for point vectors v (n, 4) without forming B (columns in B order:
    x then y of each node)."""
    n, k = inter.N.shape
    out = np.empty((n, 2 * k))
    dx, dy = inter.dN[:, :, 0], inter.dN[:, :, 1]
    out[:, 0::2] = dx * v[:, 0:1] + dy * v[:, 3:4]
    if kin.axisymmetric:
        out[:, 0::2] += inter.N / x[:, 0:1] * v[:, 2:3]
    out[:, 1::2] = dy * v[:, 1:2] + dx * v[:, 3:4]
    return out


def bbar_tangent_correction(
    test: Interactions,
    trial: Interactions,
    kin: Kinematics,
    x: FloatArray,
    D: FloatArray,
    volume: FloatArray,
    avg: CellAverage,
    n_dofs: int,
    grid: StructuredGrid | None = None,
) -> sp.csr_matrix:
    """The per-cell blocks of Σ B̄ᵀ D B̄* V beyond the point part Σ Bᵀ PᵀDP B* V.

    D : (4, 4) or (n, 4, 4) tangent; volume : (n,) V_p.  With ``grid`` and both node sets
    the cells' own (the standard basis), the blocks go into the grid's cell pattern
    (:func:`~cmpm.assembly.assemble_cell_blocks`) instead of triplets.
    """
    n = test.n_points
    Dp = np.broadcast_to(D, (n, 4, 4))
    vt, vs = _volumetric_rows(test, kin, x), _volumetric_rows(trial, kin, x)
    b_test = avg.sum_rows(vt * avg.weight[:, None])  # (g, 2k)
    b_trial = avg.sum_rows(vs * avg.weight[:, None])  # (g, 2k*)
    Dm = Dp[:, :, :3].sum(axis=2)  # D m (n, 4)
    mD = Dp[:, :3, :].sum(axis=1)  # mᵀ D (n, 4)
    PDm = (Dm @ _P) / 3.0  # Pᵀ D m / 3 (P is symmetric)
    mDP = (mD @ _P) / 3.0  # mᵀ D P / 3
    u = avg.sum_rows(_bt_times(test, kin, x, PDm) * volume[:, None])
    w = avg.sum_rows(_bt_times(trial, kin, x, mDP) * volume[:, None])
    s = np.bincount(avg.group, weights=Dm[:, :3].sum(axis=1) * volume / 9.0,
                    minlength=avg.n_groups)  # fmt: skip
    blocks = (
        u[:, :, None] * b_trial[:, None, :]
        + b_test[:, :, None] * w[:, None, :]
        + s[:, None, None] * b_test[:, :, None] * b_trial[:, None, :]
    )
    cells = test.cell[avg.first]
    if grid is not None and test.cell_nodes and trial.cell_nodes and trial is test:
        from .assembly import assemble_cell_blocks

        order = np.argsort(cells)  # one block per occupied cell, cells ascending
        return assemble_cell_blocks(grid, cells[order], blocks[order].reshape(cells.size, -1))
    rd = (2 * test.node[avg.first][:, :, None] + np.array([0, 1])).reshape(avg.n_groups, -1)
    cd = (2 * trial.node[avg.first][:, :, None] + np.array([0, 1])).reshape(avg.n_groups, -1)
    rows = np.broadcast_to(rd[:, :, None], blocks.shape).ravel()
    cols = np.broadcast_to(cd[:, None, :], blocks.shape).ravel()
    K = sp.coo_matrix((blocks.ravel(), (rows, cols)), shape=(n_dofs, n_dofs)).tocsr()
    K.sum_duplicates()
    return K


def bbar_stiffness(
    test: Interactions,
    trial: Interactions,
    kin: Kinematics,
    x: FloatArray,
    D: FloatArray,
    volume: FloatArray,
    avg: CellAverage,
    n_dofs: int,
    grid: StructuredGrid | None = None,
    reuse: TangentReuse | None = None,
) -> sp.csr_matrix:
    """K = Σ_p B̄_pᵀ D_p B̄*_p V_p (the B-bar tangent; B̄* from the trial functions).

    The reference: the point part Σ Bᵀ PᵀDP B* V (:func:`~cmpm.assembly.stiffness` or the
    Petrov–Galerkin assembly) plus :func:`bbar_tangent_correction`.  With compiled kernels,
    one cell node set (the standard basis) and B* = B, B̄_p is formed per point and summed
    straight into the grid's cell pattern instead; ``reuse`` keeps the points' band order
    and the cells' averages b̄_e across the tangents of one increment (same points, same
    functions, same volumes).
    """
    from .assembly import (
        cell_pattern,
        csr_on_pattern,
        petrov_galerkin_stiffness,
        point_bands,
        stiffness,
    )

    nb = kernels.compiled()
    if nb is not None and grid is not None and trial is test and test.cell_nodes:
        pat = cell_pattern(grid)  # the data from numpy (huge pages: see cmpm._compiled)
        xs = np.ascontiguousarray(x, dtype=float)
        bbar = reuse.bbar if reuse is not None else None
        if bbar is None:
            bbar = nb.bbar_averages(avg.group, avg.weight, avg.n_groups, test.N, test.dN, xs,
                                    kin.axisymmetric)  # fmt: skip
            if reuse is not None:
                reuse.bbar = bbar
        data = nb.bbar_cell_stiffness(
            test.cell, avg.group, bbar, test.N, test.dN, xs,
            np.ascontiguousarray(D, dtype=float).reshape(-1, 4, 4),
            np.ascontiguousarray(volume, dtype=float), pat.block, pat.stride,
            np.zeros(pat.indices.size),
            kin.axisymmetric, *point_bands(test, grid, reuse),
        )  # fmt: skip
        return csr_on_pattern(data, pat.indices, pat.indptr, pat.n_dofs)
    D_point = deviatoric_projection(D)
    if trial is not test:
        K = petrov_galerkin_stiffness(test, trial, kin, x, D_point, volume, n_dofs)
    else:
        K = stiffness(test, kin, x, D_point, volume, n_dofs, grid, reuse)
    return K + bbar_tangent_correction(test, trial, kin, x, D, volume, avg, n_dofs, grid)


def deviatoric_projection(D: FloatArray) -> FloatArray:
    """Pᵀ D P for a (4, 4) or (n, 4, 4) tangent."""
    return _P.T @ D @ _P
