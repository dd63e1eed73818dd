"""Global stiffness and force vectors from an interaction table.

All functions take the padded :class:`~cmpm.basis.Interactions` of a set of integration
points (material points for knon, Gauss points for kconst) and never know which basis made
them.  Two assembly paths give the same matrix (tested):

* general: COO triplets (one 2k×2k block per point) → CSR, which sums duplicates;
* cell path, for interactions whose node set is the cell's own nodes (the standard basis):
  blocks are summed per cell (points sorted by cell, ``np.add.reduceat``) and added into
  the grid's fixed CSR pattern, one *colour* of non-touching cells at a time so that
  fancy-index addition never meets a duplicate.  This avoids sorting 64 triplets per point
  every step and is several times faster at 10⁶ points (benchmarks/step_timing.py).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from . import kernels
from ._types import FloatArray, IntArray
from .basis.base import Interactions
from .grid.structured import StructuredGrid
from .kinematics import Kinematics

_CHUNK = 1 << 15  # points per block of the element-matrix kernel (bounds temporary memory)


@dataclass
class TangentReuse:
    """What the compiled cell-block scatters keep across the tangents of one Newton
    increment, whose points, functions and volumes do not change within it: the points'
    order by row bands (``bands``: ``order``, ``start`` of :func:`cmpm._compiled.band_order`)
    and, for B-bar, the cells' averages b̄_e (``bbar``).  Filled by the first tangent;
    ~3.5 ms of a 10 ms B-bar tangent at 8.9·10⁴ points (the footing).  Only for one set of
    interactions: an increment holds its own."""

    bands: tuple[IntArray, IntArray] | None = None
    bbar: FloatArray | None = None


def point_bands(
    inter: Interactions, grid: StructuredGrid, reuse: TangentReuse | None = None
) -> tuple[IntArray, IntArray]:
    """The points' row-band order for the compiled scatters (kept in ``reuse``)."""
    if reuse is not None and reuse.bands is not None:
        return reuse.bands
    nb = kernels.compiled()
    assert nb is not None
    bands: tuple[IntArray, IntArray] = nb.band_order(inter.cell, grid.nx, grid.ny)
    if reuse is not None:
        reuse.bands = bands
    return bands


def _index_dtype(nnz: int) -> type[np.signedinteger]:  # type: ignore[type-arg]
    """int32 while the entries fit (what scipy.sparse would convert them to on every
    matrix it builds), else int64."""
    return np.int32 if nnz < 2**31 - 1 else np.int64


def csr_on_pattern(data: FloatArray, indices: IntArray, indptr: IntArray, n: int) -> sp.csr_matrix:
    """The (n, n) CSR matrix of ``data`` on a kept pattern whose indices are sorted within
    each row and free of duplicates (the cell, window and reduced patterns are built so):
    flagged as such, so scipy and the solvers do not scan its indices again (~10 ms a
    scan at 10⁶ points, several per step)."""
    A = sp.csr_matrix((data, indices, indptr), shape=(n, n))
    A.has_sorted_indices = True
    A.has_canonical_format = True
    return A


@dataclass(frozen=True)
class CellPattern:
    """The CSR pattern of all grid cells and where each cell block lands in it.

    Attributes
    ----------
    indptr, indices : CSR structure of the (n_dof, n_dof) matrix of all cells.
    block : (n_cells, n_en²) position in ``data`` of entry (2a, 2b) of each cell's node
        pair (a, b) in cell order; DOF 2b+1 follows it in the row.
    stride : (n_cells, n_en) the distance in ``data`` from row 2a to row 2a+1 of cell
        node a (twice the number of nodes it couples to), so that entry (2a+i, 2b+j)
        sits at ``block[c, a n_en + b] + i stride[c, a] + j`` (:meth:`slots`; under a
        third of the memory of every position stored: 44 MB less at 10⁶ Q4 points).
    colour : (n_cells,) in 0..3; cells of one colour share no node.
    """

    indptr: IntArray
    indices: IntArray
    block: IntArray
    stride: IntArray
    colour: IntArray
    n_dofs: int

    def slots(self, cells: IntArray) -> IntArray:
        """(len(cells), (2 n_en)²) position in ``data`` of every entry of each cell's block,
        in the cell-DOF order (a, i, b, j) of ``element_matrices``."""
        c = np.asarray(cells)
        k = self.stride.shape[1]
        base = self.block[c].reshape(-1, k, 1, k, 1)
        ii = np.arange(2).reshape(1, 1, 2, 1, 1)
        jj = np.arange(2).reshape(1, 1, 1, 1, 2)
        rows = ii * self.stride[c].reshape(-1, k, 1, 1, 1)
        return (base + rows + jj).reshape(c.size, 4 * k * k)  # type: ignore[no-any-return]


def cell_pattern(grid: StructuredGrid) -> CellPattern:
    """The (cached) :class:`CellPattern` of ``grid``."""
    cached = grid.cache.get("cell_pattern")
    if isinstance(cached, CellPattern):
        return cached
    # the node-to-node pattern first (4x fewer pairs than DOF pairs), then each node pair
    # (a, b) becomes the 2x2 DOF block of rows 2a, 2a+1 and columns 2b, 2b+1
    cells = grid.cells.astype(np.int64)
    nc, k = cells.shape
    nn = grid.n_nodes
    nb = kernels.compiled()
    if nb is not None:  # through each node's cells, no global sort (3x faster at 10⁶)
        nptr, pcol, pair = nb.node_pairs(cells, nn)
        deg = np.diff(nptr)
        it = _index_dtype(4 * pcol.size)
        indices = np.empty(4 * pcol.size, dtype=it)
        block = np.empty((nc, k * k), dtype=it)
        stride = np.empty((nc, k), dtype=it)
        nb.fill_cell_blocks(cells, nptr, pcol, pair, indices, block, stride)
    else:
        key = (cells[:, :, None] * nn + cells[:, None, :]).ravel()  # (nc k k) pairs (a, b)
        srt = np.sort(key)  # by row node, then column node (np.unique hashes: 5x slower)
        pairs = srt[np.r_[True, srt[1:] != srt[:-1]]]
        prow, pcol = pairs // nn, pairs % nn
        nptr = np.zeros(nn + 1, dtype=np.int64)
        np.cumsum(np.bincount(prow, minlength=nn), out=nptr[1:])
        deg = np.diff(nptr)
        # DOF row 2a+i holds 2 deg(a) entries 2b, 2b+1 for the nodes b of node row a
        indices = np.empty(4 * pairs.size, dtype=np.int64)
        base = 4 * nptr[prow] + 2 * (np.arange(pairs.size) - nptr[prow])
        for i in range(2):
            for j in range(2):
                indices[base + 2 * i * deg[prow] + j] = 2 * pcol + j
        pos = np.searchsorted(pairs, key).reshape(nc, k, k)  # pair index of (a, b)
        start = nptr[cells].reshape(nc, k, 1)
        block = (4 * start + 2 * (pos - start)).reshape(nc, k * k)
        stride = 2 * deg[cells]
    indptr = np.empty(2 * nn + 1, dtype=np.int64)
    indptr[0:-1:2] = 4 * nptr[:-1]
    indptr[1::2] = 4 * nptr[:-1] + 2 * deg
    indptr[-1] = 4 * nptr[-1]
    ex, ey = np.arange(nc) % grid.nx, np.arange(nc) // grid.nx
    pattern = CellPattern(
        indptr.astype(_index_dtype(indices.size)),
        indices.astype(_index_dtype(indices.size), copy=False),
        block.astype(_index_dtype(indices.size), copy=False),
        stride.astype(_index_dtype(indices.size), copy=False),
        (ex % 2 + 2 * (ey % 2)).astype(np.intp),
        grid.n_dofs,
    )  # fmt: skip
    grid.cache["cell_pattern"] = pattern
    return pattern


@dataclass(frozen=True)
class WindowPattern:
    """The CSR pattern of a Q4 node lattice where every node couples to the nodes within
    ``reach`` lattice steps in x and in y (reach 3: the 4×4 node windows of GIMP, CPDI
    and quadratic B-splines).  ``nptr`` (n_node + 1) starts each node's neighbour block;
    the DOF rows 2a, 2a+1 of node a hold its 2·deg(a) entries."""

    indptr: IntArray
    indices: IntArray
    nptr: IntArray
    reach: int
    n_dofs: int


def window_pattern(grid: StructuredGrid, reach: int = 3) -> WindowPattern:
    """The (cached) :class:`WindowPattern` of a Q4 ``grid``."""
    key = f"window_pattern_{reach}"
    cached = grid.cache.get(key)
    if isinstance(cached, WindowPattern):
        return cached
    nx1, nn = grid.nx + 1, grid.n_nodes
    a = np.arange(nn, dtype=np.int64)
    ix, iy = a % nx1, a // nx1
    lox, loy = np.maximum(ix - reach, 0), np.maximum(iy - reach, 0)
    w = np.minimum(ix + reach, grid.nx) - lox + 1
    h = np.minimum(iy + reach, grid.ny) - loy + 1
    deg = w * h
    nptr = np.zeros(nn + 1, dtype=np.int64)
    np.cumsum(deg, out=nptr[1:])
    row = np.repeat(a, deg)  # node-level entries, row-major, columns ascending
    t = np.arange(nptr[-1]) - nptr[row]
    col = (loy[row] + t // w[row]) * nx1 + lox[row] + t % w[row]
    indptr = np.empty(2 * nn + 1, dtype=np.int64)
    indptr[0:-1:2] = 4 * nptr[:-1]
    indptr[1::2] = 4 * nptr[:-1] + 2 * deg
    indptr[-1] = 4 * nptr[-1]
    indices = np.empty(4 * nptr[-1], dtype=np.int64)
    base = 4 * nptr[row] + 2 * t
    for i in range(2):
        for j in range(2):
            indices[base + 2 * i * deg[row] + j] = 2 * col + j
    it = _index_dtype(indices.size)
    pattern = WindowPattern(indptr.astype(it), indices.astype(it), nptr, reach, grid.n_dofs)
    grid.cache[key] = pattern
    return pattern


def element_matrices(
    inter: Interactions,
    kinematics: Kinematics,
    position: FloatArray,
    D: FloatArray,
    weight: FloatArray,
) -> FloatArray:
    """Point blocks B_pᵀ D_p B_p w_p, shape (n, 2k, 2k) [kN/m]."""
    B = kinematics.b_matrix(inter.N, inter.dN, position)  # (n, 4, 2k)
    spec = "pik,ij,pjl->pkl" if D.ndim == 2 else "pik,pij,pjl->pkl"
    Ke = np.einsum(spec, B, D, B, optimize=True)  # (n, 2k, 2k) = Bᵀ D B
    Ke *= weight[:, None, None]
    return Ke


def stiffness(
    inter: Interactions,
    kinematics: Kinematics,
    position: FloatArray,
    D: FloatArray,
    weight: FloatArray,
    n_dofs: int,
    grid: StructuredGrid | None = None,
    reuse: TangentReuse | None = None,
) -> sp.csr_matrix:
    """K = Σ_p B_pᵀ D_p B_p w_p (docs/algorithm.md).

    Parameters
    ----------
    inter : Interactions with n points and k slots.
    kinematics : plane strain or axisymmetric (hoop row N/r).
    position : (n, 2) point positions (r for the hoop row) [m].
    D : (4, 4) shared or (n, 4, 4) per-point tangent [kPa].
    weight : (n,) integration weights: V_p, or w_g det J_g (× r_g) [m² or m³/rad].
    n_dofs : size of the global system.
    grid : when given and ``inter.cell_nodes`` holds, the cell path is used.
    reuse : what a Newton increment keeps across its tangents (:class:`TangentReuse`).

    Returns
    -------
    (n_dofs, n_dofs) CSR matrix [kN/m] (per unit thickness or per radian).
    """
    if grid is not None and inter.cell_nodes and inter.n_points > 0:
        return _stiffness_cells(inter, kinematics, position, D, weight, grid, reuse)
    nb = kernels.compiled()
    if nb is not None and grid is not None and grid.element.name == "q4" and inter.n_points:
        pat = window_pattern(grid)
        data, ok = nb.window_stiffness(
            inter.node, inter.N, inter.dN, np.ascontiguousarray(position, dtype=float),
            np.ascontiguousarray(D, dtype=float).reshape(-1, 4, 4),
            np.ascontiguousarray(weight, dtype=float), pat.nptr, grid.nx, grid.ny, pat.reach,
            np.zeros(pat.indices.size), kinematics.axisymmetric,
        )  # fmt: skip
        if ok:  # else a point's nodes span more than the window: the general path
            return csr_on_pattern(data, pat.indices, pat.indptr, n_dofs)
    return _stiffness_coo(inter, kinematics, position, D, weight, n_dofs)


def _stiffness_coo(
    inter: Interactions,
    kinematics: Kinematics,
    position: FloatArray,
    D: FloatArray,
    weight: FloatArray,
    n_dofs: int,
) -> sp.csr_matrix:
    # in chunks of points, so the triplets of 16-node windows (1024 per point) stay small:
    # each chunk's duplicates are summed at once, the compact chunks once at the end
    # (adding CSR matrices chunk by chunk would copy the growing matrix every time)
    parts: list[sp.coo_matrix] = []
    m = 2 * inter.node.shape[1]
    chunk = max(1, (_CHUNK * 64) // (m * m))
    for s in range(0, max(inter.n_points, 1), chunk):
        p = np.arange(s, min(s + chunk, inter.n_points))
        sub = Interactions(inter.node[p], inter.N[p], inter.dN[p], inter.cell[p])
        Dp = D if D.ndim == 2 else D[p]
        Ke = element_matrices(sub, kinematics, position[p], Dp, weight[p])
        dofs = sub.dofs()  # (n, 2k)
        rows = np.broadcast_to(dofs[:, :, None], (p.size, m, m)).ravel()
        cols = np.broadcast_to(dofs[:, None, :], (p.size, m, m)).ravel()
        # COO -> CSR sums the duplicate (row, col) pairs of points sharing nodes
        parts.append(
            sp.coo_matrix((Ke.ravel(), (rows, cols)), shape=(n_dofs, n_dofs)).tocsr().tocoo()
        )
    if not parts:
        return sp.csr_matrix((n_dofs, n_dofs))
    K = sp.coo_matrix(
        (
            np.concatenate([q.data for q in parts]),
            (np.concatenate([q.row for q in parts]), np.concatenate([q.col for q in parts])),
        ),
        shape=(n_dofs, n_dofs),
    ).tocsr()
    K.sum_duplicates()
    return K


def _stiffness_cells(
    inter: Interactions,
    kinematics: Kinematics,
    position: FloatArray,
    D: FloatArray,
    weight: FloatArray,
    grid: StructuredGrid,
    reuse: TangentReuse | None = None,
) -> sp.csr_matrix:
    pat = cell_pattern(grid)  # build (and cache) the pattern before the timed scatter
    nb = kernels.compiled()
    if nb is not None:  # blocks summed straight into the CSR data, no per-point blocks
        # (the data allocated by numpy, for its huge pages: see cmpm._compiled)
        data = nb.cell_stiffness(
            inter.cell, inter.N, inter.dN, np.ascontiguousarray(position, dtype=float),
            np.ascontiguousarray(D, dtype=float).reshape(-1, 4, 4),
            np.ascontiguousarray(weight, dtype=float), pat.block, pat.stride,
            np.zeros(pat.indices.size),
            kinematics.axisymmetric, *point_bands(inter, grid, reuse),
        )  # fmt: skip
        return csr_on_pattern(data, pat.indices, pat.indptr, pat.n_dofs)
    order = np.argsort(inter.cell, kind="stable")
    cell_sorted = inter.cell[order]
    starts = np.flatnonzero(np.r_[True, cell_sorted[1:] != cell_sorted[:-1]])
    cells = cell_sorted[starts]  # (n_c,) cells holding points, ascending
    m = 2 * inter.node.shape[1]
    Kc = np.empty((cells.size, m * m))
    # chunks end on cell boundaries so each cell is summed in one piece
    bounds = np.append(starts, order.size)
    i = 0
    while i < cells.size:
        j = int(np.searchsorted(bounds, bounds[i] + _CHUNK, side="right")) - 1
        j = min(max(j, i + 1), cells.size)
        p = order[bounds[i] : bounds[j]]
        sub = Interactions(inter.node[p], inter.N[p], inter.dN[p], inter.cell[p], True)
        Dp = D if D.ndim == 2 else D[p]
        Ke = element_matrices(sub, kinematics, position[p], Dp, weight[p]).reshape(p.size, -1)
        Kc[i:j] = np.add.reduceat(Ke, bounds[i:j] - bounds[i], axis=0)
        i = j
    return assemble_cell_blocks(grid, cells, Kc)


def assemble_cell_blocks(
    grid: StructuredGrid, cells: IntArray, blocks: FloatArray
) -> sp.csr_matrix:
    """CSR matrix from per-cell blocks (n_c, (2 n_en)²) of distinct ``cells`` in cell-DOF order."""
    pat = cell_pattern(grid)
    data = np.zeros(pat.indices.size)
    colour = pat.colour[cells]
    for c in range(4):  # cells of one colour share no DOF: no duplicate in the fancy add
        sel = colour == c
        data[pat.slots(cells[sel])] += blocks[sel]
    return csr_on_pattern(data, pat.indices, pat.indptr, pat.n_dofs)


def internal_force(
    inter: Interactions,
    kinematics: Kinematics,
    position: FloatArray,
    stress: FloatArray,
    weight: FloatArray,
    n_nodes: int,
) -> FloatArray:
    """f_int = Σ_p B_pᵀ σ_p w_p as nodal vectors (n_node, 2) [kN]."""
    nb = kernels.compiled()
    if nb is not None:
        parts = np.zeros((nb.sum_parts(inter.n_points), n_nodes, 2))
        return nb.internal_force(  # type: ignore[no-any-return]
            inter.node, inter.N, inter.dN, np.ascontiguousarray(position, dtype=float),
            np.ascontiguousarray(stress, dtype=float), np.ascontiguousarray(weight, dtype=float),
            kinematics.axisymmetric, parts,
        )  # fmt: skip
    B = kinematics.b_matrix(inter.N, inter.dN, position)  # (n, 4, 2k)
    fe = np.einsum("pik,pi->pk", B, stress) * weight[:, None]  # (n, 2k)
    dofs = inter.dofs().ravel()
    f = np.bincount(dofs, weights=fe.ravel(), minlength=2 * n_nodes).astype(float)
    return f.reshape(n_nodes, 2)


def body_force(
    inter: Interactions, force_density: FloatArray, weight: FloatArray, n_nodes: int
) -> FloatArray:
    """Consistent nodal forces Σ_p N_a b V_p (n_node, 2) [kN] of a body force b [kN/m³].

    ``force_density`` is (2,) shared or (n, 2) per point.
    """
    b = np.broadcast_to(np.asarray(force_density, float), (inter.n_points, 2))
    return inter.scatter(b * weight[:, None], n_nodes)


def gauss_internal_force(
    grid: StructuredGrid,
    kinematics: Kinematics,
    inter: Interactions,
    cell: IntArray,
    stress: FloatArray,
    volume: FloatArray,
    n_gauss: int = 2,
) -> FloatArray:
    """Gauss-mapped internal force: f_int,e = α_e Σ_g B_gᵀ σ_g w_g det J_g [r_g]
    (docs/bases-and-mappings.md).

    σ_g = Σ_i N_i(ξ_g) σ_i interpolates the nodal stresses σ_i = Σ_p S_ip V_p σ_p / Σ_p S_ip V_p
    mapped from the points (volume-weighted, as the double mapping); α_e is the cell's fill
    fraction.  Returns nodal vectors (n_node, 2).
    """
    from .stiffness import gauss_interactions  # local: stiffness imports this module

    w = inter.scatter(volume[:, None], grid.n_nodes)[:, 0]
    sig_nodes = inter.scatter(stress * volume[:, None], grid.n_nodes)
    ok = w > 1e-12 * max(float(w.max()), 1e-300)
    sig_nodes[ok] /= w[ok, None]
    sig_nodes[~ok] = 0.0
    filled = np.bincount(cell, weights=volume, minlength=grid.n_cells)
    cells = np.flatnonzero(filled > 0)
    gi, pos, weight = gauss_interactions(grid, cells, kinematics, n_gauss)
    q = n_gauss**2
    cell_vol = weight.reshape(cells.size, q).sum(axis=1)
    alpha = np.repeat(filled[cells] / cell_vol, q)
    sig_g = np.einsum("pk,pkc->pc", gi.N, sig_nodes[gi.node])
    return internal_force(gi, kinematics, pos, sig_g, weight * alpha, grid.n_nodes)


def petrov_galerkin_stiffness(
    test: Interactions,
    trial: Interactions,
    kinematics: Kinematics,
    position: FloatArray,
    D: FloatArray,
    weight: FloatArray,
    n_dofs: int,
) -> sp.csr_matrix:
    """K = Σ_p B_pᵀ D_p B*_p w_p with different test (B) and trial (B*) functions.

    The tangent of f_int = Σ_p B_pᵀ σ_p(B*_p Δu) w_p when the strain that drives the
    material comes from other functions than the basis (CMPM's composite strain): a
    Petrov–Galerkin matrix, not symmetric in general.

    Parameters
    ----------
    test : basis interactions (n points, k slots): the rows.
    trial : strain-operator interactions (n points, k* slots): the columns.
    kinematics, position, weight : as :func:`stiffness`.
    D : (4, 4) or (n, 4, 4) tangent.
    n_dofs : size of the global system.

    Returns
    -------
    (n_dofs, n_dofs) CSR matrix.
    """
    spec = "pik,ij,pjl->pkl" if D.ndim == 2 else "pik,pij,pjl->pkl"

    def blocks(p: IntArray) -> FloatArray:
        B = kinematics.b_matrix(test.N[p], test.dN[p], position[p])
        Bs = kinematics.b_matrix(trial.N[p], trial.dN[p], position[p])
        Dp = D if D.ndim == 2 else D[p]
        return np.einsum(spec, B, Dp, Bs, optimize=True) * weight[p, None, None]  # type: ignore[no-any-return]

    return block_stiffness(test, trial, blocks, n_dofs)


def block_stiffness(
    test: Interactions,
    trial: Interactions,
    blocks: Callable[[IntArray], FloatArray],
    n_dofs: int,
    grid: StructuredGrid | None = None,
) -> sp.csr_matrix:
    """K = Σ_p K_p from point blocks K_p (2k × 2k*) that ``blocks(p)`` returns for an index
    array p of points, shape (len(p), 2k, 2k*) — rows in the DOF order of ``test``, columns
    of ``trial`` (:meth:`Interactions.dofs`).

    Whatever operator formed the blocks (the finite-strain G ᵀ a G*), the scatter is the
    one of :func:`stiffness`: per cell into the grid's pattern when test and trial are the
    same cell-node table, else COO triplets in chunks of points.
    """
    n = test.n_points
    m, ms = 2 * test.node.shape[1], 2 * trial.node.shape[1]
    chunk = max(1, (_CHUNK * 64) // (m * ms))
    if grid is not None and trial is test and test.cell_nodes and n > 0:
        order = np.argsort(test.cell, kind="stable")
        cell_sorted = test.cell[order]
        starts = np.flatnonzero(np.r_[True, cell_sorted[1:] != cell_sorted[:-1]])
        cells = cell_sorted[starts]
        bounds = np.append(starts, order.size)
        Kc = np.empty((cells.size, m * m))
        i = 0
        while i < cells.size:  # chunks end on cell boundaries: each cell summed in one piece
            j = int(np.searchsorted(bounds, bounds[i] + chunk, side="right")) - 1
            j = min(max(j, i + 1), cells.size)
            p = order[bounds[i] : bounds[j]]
            Ke = blocks(p).reshape(p.size, -1)
            Kc[i:j] = np.add.reduceat(Ke, bounds[i:j] - bounds[i], axis=0)
            i = j
        return assemble_cell_blocks(grid, cells, Kc)
    data, rows, cols = [], [], []
    for a in range(0, n, chunk):
        p = np.arange(a, min(a + chunk, n))
        Ke = blocks(p)
        rd, cd = _dofs(test, p), _dofs(trial, p)
        nz = Ke != 0.0  # padded slots carry zeros
        data.append(Ke[nz])
        rows.append(np.broadcast_to(rd[:, :, None], Ke.shape)[nz])
        cols.append(np.broadcast_to(cd[:, None, :], Ke.shape)[nz])
    if not data:
        return sp.csr_matrix((n_dofs, n_dofs))
    K = sp.coo_matrix(
        (np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))),
        shape=(n_dofs, n_dofs),
    ).tocsr()
    K.sum_duplicates()
    return K


def _dofs(inter: Interactions, p: IntArray) -> IntArray:
    """(len(p), 2k) global DOFs of points p in B-column order."""
    return (2 * inter.node[p, :, None] + np.array([0, 1])).reshape(p.size, -1)
