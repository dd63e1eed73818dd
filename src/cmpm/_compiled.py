"""numba kernels for the hot point loops (see :mod:`cmpm.kernels`).

Every function here has a numpy reference elsewhere that defines it; the docstrings name
it.  Array shapes: n points, k function slots per point, m nodes.  Point-wise kernels run
in parallel over points; points of neighbouring cells add into the same entries, so the
stiffness scatters run by bands of cell rows that share no node (:func:`row_bands`) and
the internal force and the B-bar cell sums by fixed runs of points, each into its own
copy of the sums (:func:`sum_parts`).

The outputs of the point-wise kernels of a step (location, Q4/Q8 and uGIMP functions,
strain, elastic update, motion, domains, corners, the B-bar trace average), of the cell,
B-bar, finite-strain and node-window stiffness scatters and of the principal-space and
von Mises returns are allocated by the numpy callers and written here: numpy marks its
allocations of 4 MB and more for transparent huge pages and numba's allocator does not,
and fresh 4 KB pages are slow to touch on a virtual machine (a fresh 64 MB array filled
in 41 ms from numba, 13 ms from numpy, on the 2-core machine of benchmarks/RESULTS.md).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange, uint64  # type: ignore[import-not-found]

from ._compiled_finite import (  # noqa: F401  (re-exported kernels)
    finite_cell_stiffness,
    finite_internal_force,
)
from ._compiled_plastic import principal_update  # noqa: F401  (re-exported kernel)
from ._types import BoolArray, FloatArray, IntArray


@njit(parallel=True, cache=True)
def strain_at(
    node: IntArray, N: FloatArray, dN: FloatArray, du: FloatArray, x: FloatArray, axisym: bool,
    eps: FloatArray,
) -> FloatArray:  # fmt: skip
    """Δε (n, 4) = B Δu from nodal increments du (m, 2), into ``eps``: ``Kinematics.strain``
    of the gathered values."""
    n, k = N.shape
    for p in prange(n):
        gxx = gxy = gyx = gyy = ur = 0.0
        for a in range(k):
            j = node[p, a]
            ux = du[j, 0]
            uy = du[j, 1]
            gxx += ux * dN[p, a, 0]
            gxy += ux * dN[p, a, 1]
            gyx += uy * dN[p, a, 0]
            gyy += uy * dN[p, a, 1]
            ur += N[p, a] * ux
        eps[p, 0] = gxx
        eps[p, 1] = gyy
        eps[p, 2] = ur / x[p, 0] if axisym else 0.0
        eps[p, 3] = gxy + gyx
    return eps


@njit(parallel=True, cache=True)
def elastic_update(
    stress: FloatArray, dstrain: FloatArray, D: FloatArray, out: FloatArray
) -> FloatArray:
    """σ + Δε Dᵀ (n, 4) for one (4, 4) D, into ``out``: ``LinearElastic.update``.  numpy's
    matmul of a (n, 4) by a (4, 4) goes to a threaded BLAS that, next to numba's and
    MKL's thread pools, ran 4-5x slower than one thread (0.25 s at 10⁶ points)."""
    n = stress.shape[0]
    for p in prange(n):
        for i in range(4):
            acc = stress[p, i]
            for j in range(4):
                acc += D[i, j] * dstrain[p, j]
            out[p, i] = acc
    return out


@njit(cache=True, inline="always")
def _motion_sums(
    node: IntArray, N: FloatArray, dN: FloatArray, du: FloatArray, p: int
) -> tuple[float, float, float, float, float, float]:
    """Point p's Σ N Δu (x, y) and ∂Δu_i/∂x_j (xx, xy, yx, yy) from nodal increments du."""
    dx = dy = gxx = gxy = gyx = gyy = 0.0
    for a in range(N.shape[1]):
        j = node[p, a]
        ux = du[j, 0]
        uy = du[j, 1]
        dx += N[p, a] * ux
        dy += N[p, a] * uy
        gxx += ux * dN[p, a, 0]
        gxy += ux * dN[p, a, 1]
        gyx += uy * dN[p, a, 0]
        gyy += uy * dN[p, a, 1]
    return dx, dy, gxx, gxy, gyx, gyy


@njit(cache=True, inline="always")
def _det_increment(
    gxx: float, gxy: float, gyx: float, gyy: float, dx: float, r: float, axisym: bool
) -> float:
    """det ΔF of ∂Δu/∂x, times the hoop stretch 1 + Δu_r / r in axisymmetry."""
    d = (1.0 + gxx) * (1.0 + gyy) - gxy * gyx
    return d * (1.0 + dx / r) if axisym else d


@njit(cache=True, inline="always")
def _deform_point(
    out: FloatArray, domain: FloatArray, p: int, gxx: float, gxy: float, gyx: float, gyy: float
) -> None:
    """Point p's domain vectors r_k ← (I + ∇Δu) r_k into ``out``."""
    for q in range(2):
        rx = domain[p, q, 0]
        ry = domain[p, q, 1]
        out[p, q, 0] = (1.0 + gxx) * rx + gxy * ry
        out[p, q, 1] = gyx * rx + (1.0 + gyy) * ry


@njit(parallel=True, cache=True)
def point_motion(
    node: IntArray, N: FloatArray, dN: FloatArray, du: FloatArray, x: FloatArray, axisym: bool,
    disp: FloatArray, grad: FloatArray, det: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:  # fmt: skip
    """(Σ N Δu (n, 2), ∂Δu_i/∂x_j (n, 2, 2), det ΔF (n,)) into ``disp``, ``grad``, ``det``:
    ``Interactions.interpolate``, ``Interactions.gradient`` and
    ``Kinematics.det_from_gradient`` in one pass."""
    n = N.shape[0]
    for p in prange(n):
        dx, dy, gxx, gxy, gyx, gyy = _motion_sums(node, N, dN, du, p)
        disp[p, 0] = dx
        disp[p, 1] = dy
        grad[p, 0, 0] = gxx
        grad[p, 0, 1] = gxy
        grad[p, 1, 0] = gyx
        grad[p, 1, 1] = gyy
        det[p] = _det_increment(gxx, gxy, gyx, gyy, dx, x[p, 0], axisym)
    return disp, grad, det


@njit(parallel=True, cache=True)
def moved_points(
    node: IntArray, N: FloatArray, dN: FloatArray, du: FloatArray, x: FloatArray,
    domain: FloatArray, axisym: bool, pos: FloatArray, det: FloatArray, out: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:  # fmt: skip
    """(x + Σ N Δu (n, 2), det ΔF (n,), ΔF r_k (n, 2, 2)) into ``pos``, ``det``, ``out``:
    :func:`point_motion`'s three with the position, and the domains deformed by
    ``basis.base.deform``, in the same pass; the gradient is never stored (48 MB and a
    pass over it less at 10⁶ points)."""
    n = N.shape[0]
    for p in prange(n):
        dx, dy, gxx, gxy, gyx, gyy = _motion_sums(node, N, dN, du, p)
        pos[p, 0] = x[p, 0] + dx
        pos[p, 1] = x[p, 1] + dy
        det[p] = _det_increment(gxx, gxy, gyx, gyy, dx, x[p, 0], axisym)
        _deform_point(out, domain, p, gxx, gxy, gyx, gyy)
    return pos, det, out


@njit(parallel=True, cache=True)
def deform(domain: FloatArray, grad: FloatArray, out: FloatArray) -> FloatArray:
    """r_k ← (I + ∇Δu) r_k for domains (n, 2, 2), into ``out``: ``basis.base.deform``."""
    n = domain.shape[0]
    for p in prange(n):
        _deform_point(out, domain, p, grad[p, 0, 0], grad[p, 0, 1], grad[p, 1, 0], grad[p, 1, 1])
    return out


@njit(parallel=True, cache=True)
def corners(position: FloatArray, domain: FloatArray, out: FloatArray) -> FloatArray:
    """(n, 4, 2) corners x ± r1 ± r2, into ``out``: ``points.domain_corners``."""
    n = position.shape[0]
    for p in prange(n):
        for c in range(2):
            x = position[p, c]
            r1 = domain[p, 0, c]
            r2 = domain[p, 1, c]
            out[p, 0, c] = x - r1 - r2
            out[p, 1, c] = x + r1 - r2
            out[p, 2, c] = x + r1 + r2
            out[p, 3, c] = x - r1 + r2
    return out


@njit(cache=True, inline="always")
def _b_and_db(
    B: FloatArray, DB: FloatArray, N: FloatArray, dN: FloatArray, x: FloatArray,
    D: FloatArray, p: int, q: int, axisym: bool,
) -> None:  # fmt: skip
    """Point p's strain-displacement matrix into B (4, 2k) (``Kinematics.b_matrix``) and
    D_q B into DB."""
    k = N.shape[1]
    for a in range(k):
        B[0, 2 * a] = dN[p, a, 0]
        B[1, 2 * a + 1] = dN[p, a, 1]
        B[2, 2 * a] = N[p, a] / x[p, 0] if axisym else 0.0
        B[3, 2 * a] = dN[p, a, 1]
        B[3, 2 * a + 1] = dN[p, a, 0]
    for i in range(4):
        for c in range(2 * k):
            s = 0.0
            for j in range(4):
                s += D[q, i, j] * B[j, c]
            DB[i, c] = s


#: row bands of the parallel cell scatters: fixed, so that the order of every sum, and so
#: the result, does not depend on the number of threads
BANDS = 8


@njit(cache=True)
def row_bands(cell: IntArray, n_cols: int, n_rows: int, bands: int) -> IntArray:
    """The band (n_rows,) of each row of cells: ``bands`` runs of consecutive rows holding
    about equal numbers of points, each at least one row wide, so that two bands of one
    parity (both even or both odd) are a row apart and share no node of a cell; all rows
    in band 0 when there are fewer rows than bands."""
    counts = np.zeros(n_rows + 1, dtype=np.int64)
    for p in range(cell.size):
        counts[cell[p] // n_cols + 1] += 1
    return _bands_of_rows(counts, cell.size, n_rows, bands)


@njit(cache=True)
def _bands_of_rows(counts: IntArray, n: int, n_rows: int, bands: int) -> IntArray:
    """:func:`row_bands` from ``counts`` (n_rows + 1,), counts[r + 1] the points of row r
    (made cumulative here), for n points in all."""
    band = np.zeros(n_rows, dtype=np.int64)
    if n_rows < bands or bands < 2:
        return band
    for r in range(n_rows):
        counts[r + 1] += counts[r]  # points in the rows before row r + 1
    edge = np.zeros(bands + 1, dtype=np.int64)
    edge[bands] = n_rows
    r = 0
    for b in range(1, bands):  # the first row with b/bands of the points before it
        while r < n_rows and counts[r] * bands < b * n:
            r += 1
        edge[b] = max(r, edge[b - 1] + 1)
    for b in range(bands - 1, 0, -1):
        edge[b] = min(edge[b], n_rows - (bands - b))
    for b in range(bands):
        for r in range(edge[b], edge[b + 1]):
            band[r] = b
    return band


@njit(cache=True)
def band_order(cell: IntArray, n_cols: int, n_rows: int) -> tuple[IntArray, IntArray]:
    """The points grouped by their :func:`row_bands` band, in their own order within each
    (a counting sort): ``order`` (n,) and ``start`` (bands + 1,), band b's points
    order[start[b]:start[b+1]], for points in cells ``cell`` (n,) of a grid of ``n_rows``
    rows of ``n_cols`` cells, numbered row by row.  What the two cell-block scatters
    run by; kept by a Newton increment across its tangents (``assembly.TangentReuse``).

    Counted by cell and looked up by cell, so that no pass over the points divides
    (three divisions a point had taken 20 ms at 10⁶ points)."""
    n_cells = n_cols * n_rows
    per_cell = np.zeros(n_cells, dtype=np.int64)
    for p in range(cell.size):
        per_cell[cell[p]] += 1
    counts = np.zeros(n_rows + 1, dtype=np.int64)
    for r in range(n_rows):
        for c in range(r * n_cols, (r + 1) * n_cols):
            counts[r + 1] += per_cell[c]
    band = _bands_of_rows(counts, cell.size, n_rows, BANDS)
    nb = band.max() + 1 if band.size else 1
    of_cell = np.empty(n_cells, dtype=np.int64)
    start = np.zeros(nb + 1, dtype=np.int64)
    for r in range(n_rows):
        for c in range(r * n_cols, (r + 1) * n_cols):
            of_cell[c] = band[r]
            start[band[r] + 1] += per_cell[c]
    for b in range(nb):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    order: IntArray = np.empty(cell.size, dtype=np.int32)
    for p in range(cell.size):
        b = of_cell[cell[p]]
        order[fill[b]] = p
        fill[b] += 1
    return order, start


@njit(cache=True, inline="always")
def _flush(data: FloatArray, block: IntArray, stride: IntArray, acc: FloatArray) -> None:
    """data += acc at a cell's block (``assembly.CellPattern``: ``block`` (k²,) and
    ``stride`` (k,) of the cell), and acc back to zero: one cell's summed block
    (2k, 2k) in cell-DOF order scattered."""
    k = stride.size
    m = 2 * k
    for a in range(k):
        for i in range(2):
            o = (2 * a + i) * m
            r = i * stride[a]
            for b in range(k):
                s = block[a * k + b] + r
                data[s] += acc[o + 2 * b]
                data[s + 1] += acc[o + 2 * b + 1]
                acc[o + 2 * b] = 0.0
                acc[o + 2 * b + 1] = 0.0


@njit(cache=True)
def _cell_band(
    data: FloatArray, points: IntArray, cell: IntArray, N: FloatArray, dN: FloatArray,
    x: FloatArray, D: FloatArray, weight: FloatArray, block: IntArray, stride: IntArray,
    axisym: bool,
) -> None:  # fmt: skip
    """:func:`cell_stiffness` of the points ``points`` (one band's, in order)."""
    k = N.shape[1]
    m = 2 * k
    acc = np.zeros(m * m)  # the block of the current run of points in one cell
    DB = np.empty((m, 4))  # row c: D times column c of B, times w
    shared = D.shape[0] == 1
    current = -1
    for t in range(points.size):
        p = points[t]
        if cell[p] != current:
            if current >= 0:
                _flush(data, block[current], stride[current], acc)
            current = cell[p]
        q = 0 if shared else p
        w = weight[p]
        for c in range(k):
            gx, gy = dN[p, c, 0], dN[p, c, 1]
            hb = N[p, c] / x[p, 0] if axisym else 0.0
            for i in range(4):
                DB[2 * c, i] = (D[q, i, 0] * gx + D[q, i, 2] * hb + D[q, i, 3] * gy) * w
                DB[2 * c + 1, i] = (D[q, i, 1] * gy + D[q, i, 3] * gx) * w
        for a in range(k):
            gx, gy = dN[p, a, 0], dN[p, a, 1]
            ha = N[p, a] / x[p, 0] if axisym else 0.0
            r0 = 2 * a * m
            r1 = r0 + m
            for cc in range(m):
                acc[r0 + cc] += gx * DB[cc, 0] + ha * DB[cc, 2] + gy * DB[cc, 3]
                acc[r1 + cc] += gy * DB[cc, 1] + gx * DB[cc, 3]
    if current >= 0:
        _flush(data, block[current], stride[current], acc)


@njit(parallel=True, cache=True)
def cell_stiffness(
    cell: IntArray,
    N: FloatArray,
    dN: FloatArray,
    x: FloatArray,
    D: FloatArray,
    weight: FloatArray,
    block: IntArray,
    stride: IntArray,
    data: FloatArray,
    axisym: bool,
    order: IntArray,
    start: IntArray,
) -> FloatArray:
    """CSR data of K = Σ_p B_pᵀ D_p B_p w_p, added to ``data`` (nnz,) (zeros from the
    caller: see the module docstring), for points whose k functions are their cell's
    nodes in cell order; ``block`` (n_cells, k²) and ``stride`` (n_cells, k) place cell
    c's block (``assembly.CellPattern``): the cell path of ``assembly.stiffness``.  D is
    (1, 4, 4) shared or (n, 4, 4) per point; ``order``, ``start`` the points'
    :func:`band_order`.

    B's columns have two or three non-zeros ([∂N/∂x, 0, N/r, ∂N/∂y] and [0, ∂N/∂y, 0,
    ∂N/∂x]), so D B and Bᵀ(D B) are formed from those alone (240 multiply-adds a Q4
    point instead of 384), and a run of points in one cell (points are generated cell by
    cell and mostly stay so) is summed into one block before it is scattered: 2.7x the
    speed of the dense per-point scatter at 10⁶ points (benchmarks/RESULTS.md).  The
    points are scattered by :func:`row_bands` in two passes, the even bands in parallel,
    then the odd ones: no two threads write one entry at a time."""
    nb = start.size - 1
    for parity in range(2):
        for h in prange((nb + 1 - parity) // 2):
            b = parity + 2 * h
            _cell_band(data, order[start[b]:start[b + 1]], cell, N, dN, x, D, weight, block,
                       stride, axisym)  # fmt: skip
    return data


_THIRD = 1.0 / 3.0


@njit(cache=True)
def _bbar_band(
    data: FloatArray, points: IntArray, cell: IntArray, group: IntArray, bbar: FloatArray,
    N: FloatArray, dN: FloatArray, x: FloatArray, D: FloatArray, volume: FloatArray,
    block: IntArray, stride: IntArray, axisym: bool,
) -> None:  # fmt: skip
    """:func:`bbar_cell_stiffness` of the points ``points`` (one band's, in order)."""
    k = N.shape[1]
    m = 2 * k
    B = np.zeros((4, m))
    DB = np.empty((4, m))
    acc = np.zeros(m * m)
    shared = D.shape[0] == 1
    current = -1
    for t in range(points.size):
        p = points[t]
        if cell[p] != current:
            if current >= 0:
                _flush(data, block[current], stride[current], acc)
            current = cell[p]
        g = group[p]
        for a in range(k):
            hoop = N[p, a] / x[p, 0] if axisym else 0.0
            cx = (bbar[g, 2 * a] - dN[p, a, 0] - hoop) * _THIRD  # no division a slot
            cy = (bbar[g, 2 * a + 1] - dN[p, a, 1]) * _THIRD
            B[0, 2 * a] = dN[p, a, 0] + cx
            B[1, 2 * a] = cx
            B[2, 2 * a] = hoop + cx
            B[3, 2 * a] = dN[p, a, 1]
            B[0, 2 * a + 1] = cy
            B[1, 2 * a + 1] = dN[p, a, 1] + cy
            B[2, 2 * a + 1] = cy
            B[3, 2 * a + 1] = dN[p, a, 0]
        q = 0 if shared else p
        w = volume[p]
        # the four-term sums written out, so that the loops over c carry no reduction and
        # compile to vector code (1.6x the speed of the j and i loops innermost)
        for i in range(4):
            d0, d1, d2, d3 = D[q, i, 0] * w, D[q, i, 1] * w, D[q, i, 2] * w, D[q, i, 3] * w
            for c in range(m):
                DB[i, c] = d0 * B[0, c] + d1 * B[1, c] + d2 * B[2, c] + d3 * B[3, c]
        for r in range(m):
            b0, b1, b2, b3 = B[0, r], B[1, r], B[2, r], B[3, r]
            o = r * m
            for c in range(m):
                acc[o + c] += b0 * DB[0, c] + b1 * DB[1, c] + b2 * DB[2, c] + b3 * DB[3, c]
    if current >= 0:
        _flush(data, block[current], stride[current], acc)


@njit(cache=True)
def bbar_averages(
    group: IntArray, share: FloatArray, n_groups: int, N: FloatArray, dN: FloatArray,
    x: FloatArray, axisym: bool,
) -> FloatArray:  # fmt: skip
    """b̄_e (n_groups, 2k): each occupied cell's volume-weighted average of mᵀ B
    (``share`` = V_p / Σ_{q∈e} V_q, ``group`` the point's occupied cell), in point order
    (``locking.bbar_tangent_correction``'s averages); kept by a Newton increment across
    its tangents (``assembly.TangentReuse``)."""
    n, k = N.shape
    bbar = np.zeros((n_groups, 2 * k))
    for p in range(n):
        for a in range(k):
            vx = dN[p, a, 0] + (N[p, a] / x[p, 0] if axisym else 0.0)
            bbar[group[p], 2 * a] += share[p] * vx
            bbar[group[p], 2 * a + 1] += share[p] * dN[p, a, 1]
    return bbar


@njit(parallel=True, cache=True)
def bbar_cell_stiffness(
    cell: IntArray,
    group: IntArray,
    bbar: FloatArray,
    N: FloatArray,
    dN: FloatArray,
    x: FloatArray,
    D: FloatArray,
    volume: FloatArray,
    block: IntArray,
    stride: IntArray,
    data: FloatArray,
    axisym: bool,
    order: IntArray,
    start: IntArray,
) -> FloatArray:
    """CSR data, added to ``data`` (nnz,) (zeros from the caller), of
    K = Σ_p B̄_pᵀ D_p B̄_p V_p with B̄_p = B_p + ⅓ m (b̄_e − mᵀ B_p), ``bbar`` the cells'
    :func:`bbar_averages` b̄_e and ``group`` the point's occupied cell:
    ``locking.bbar_stiffness`` on the cell path, the B̄ formed per point instead of the
    point part plus the cells' rank-two blocks, a run of points in one cell summed into
    one block before it is scattered, by row bands in two parallel passes (``order``,
    ``start``: the points' :func:`band_order`, as :func:`cell_stiffness`)."""
    nb = start.size - 1
    for parity in range(2):
        for h in prange((nb + 1 - parity) // 2):
            b = parity + 2 * h
            _bbar_band(data, order[start[b]:start[b + 1]], cell, group, bbar, N, dN, x, D,
                       volume, block, stride, axisym)  # fmt: skip
    return data


@njit(parallel=True, cache=True)
def gather(data: FloatArray, index: IntArray, out: FloatArray) -> FloatArray:
    """data[index] into ``out`` (m,) (from the caller), in parallel: the gathers of a
    reduced matrix's values from K's (numpy's one-thread fancy indexing: 4x the time for
    the footing's 4·10⁵-entry triangle)."""
    for k in prange(index.size):
        out[k] = data[index[k]]
    return out


@njit(parallel=True, cache=True)
def place(out: FloatArray, dst: IntArray, data: FloatArray, src: IntArray) -> FloatArray:
    """out[dst] = data[src] for distinct ``dst``, in parallel (a product plan's plain
    entries placed among the spread ones)."""
    for k in prange(src.size):
        out[dst[k]] = data[src[k]]
    return out


@njit(cache=True)
def compact(data: FloatArray, sel: IntArray) -> FloatArray:
    """data[sel] written over the front of ``data`` itself, returned as data[:m], for an
    ascending ``sel`` (m,) (then sel[i] >= i: each value is read before it is
    overwritten): the gather of K_ff from a matrix that is not used again."""
    m = sel.size
    for i in range(m):
        data[i] = data[sel[i]]
    return data[:m]


@njit(parallel=True, cache=True)
def csr_matvec(
    indptr: IntArray, indices: IntArray, data: FloatArray, u: FloatArray, out: FloatArray
) -> FloatArray:
    """A u for a CSR matrix A into ``out`` (n,), rows in parallel, each row's sum in its
    entries' order, as scipy's (its one-thread product: 8.4 ms for the 10⁶-point block's
    K_ff, the residual check of every step; this one 4.5 ms)."""
    for i in prange(indptr.size - 1):
        s = 0.0
        # unsigned: no wrap-around test of a negative index per entry (2x the speed)
        for k in range(uint64(indptr[i]), uint64(indptr[i + 1])):
            s += data[k] * u[uint64(indices[k])]
        out[i] = s
    return out


@njit(parallel=True, cache=True)
def upper_matvec(
    indptr: IntArray, indices: IntArray, data: FloatArray, u: FloatArray, out: FloatArray,
    tail: FloatArray,
) -> FloatArray:  # fmt: skip
    """A u for the symmetric A = U + Uᵀ − diag(U) held by its upper triangle U (CSR,
    sorted, the diagonal first in every row), into ``out`` (n,): ``SymmetricUpper @ u``
    (U u + Uᵀ u − d u, two sparse products in scipy) in one pass over U's entries.

    Two row blocks run at once, each adding its rows' own products and their transposed
    parts (Uᵀ: into rows at or after the row): the first block into ``out``, the second,
    whose transposed parts all land in the second half, into ``tail`` (n − n//2,)
    (zeros from the caller), added to ``out`` at the end.  The order of every sum, and so
    the result, does not depend on the number of threads."""
    n = indptr.size - 1
    h = n // 2
    for i in prange(n):
        out[i] = 0.0
    for c in prange(2):
        b = out if c == 0 else tail
        shift = uint64(0) if c == 0 else uint64(h)  # unsigned, as the indices j
        for i in range(c * h, h if c == 0 else n):
            k0, ui = indptr[i], u[i]
            s = data[k0] * ui
            for k in range(k0 + 1, indptr[i + 1]):
                j = uint64(indices[k])  # unsigned: no wrap-around test (20 % faster)
                s += data[k] * u[j]
                b[j - shift] += data[k] * ui
            b[uint64(i) - shift] += s  # i >= shift: unsigned like j - shift
    for i in prange(n - h):
        out[h + i] += tail[i]
    return out


@njit(cache=True)
def upper_pattern(
    indptr: IntArray, indices: IntArray, mask: BoolArray, uptr: IntArray, uidx: IntArray
) -> int:
    """The upper triangle of a square CSR pattern with sorted indices: ``mask`` (nnz,)
    whether each entry is on or above the diagonal, ``uptr`` (n + 1,) and ``uidx`` (at
    least its nnz) the triangle's pattern, filled in place; returns its nnz
    (``solver.linear._upper_of``: the repeat of row numbers, the compare and the count in
    one pass)."""
    n = indptr.size - 1
    uptr[0] = 0
    t = 0
    for i in range(n):
        for k in range(indptr[i], indptr[i + 1]):
            j = indices[k]
            up = j >= i
            mask[k] = up
            if up:
                uidx[t] = j
                t += 1
        uptr[i + 1] = t
    return t


@njit(cache=True)
def plan_count(
    ptr: IntArray, idx: IntArray, simple: BoolArray, col: IntArray, nk: int
) -> tuple[int, IntArray, bool]:
    """Of a reduced K_ff's pattern (``ptr``, ``idx``: its gather map's, see
    ``solver.linear._reduction_map``): how many entries have a simple row and column of T
    (the plain ones), the positions ``eb`` of the others, and whether the plain keys
    ``col[row] * nk + col[column]`` strictly rise; ``_ProductPlan``'s repeat, compare and
    selection, reading only."""
    nf = ptr.size - 1
    n_a = 0
    rising = True
    last = -1
    for r in range(nf):
        if simple[r]:
            base = col[r] * nk
            for e in range(ptr[r], ptr[r + 1]):
                c = idx[e]
                if simple[c]:
                    n_a += 1
                    key = base + col[c]
                    if key <= last:
                        rising = False
                    last = key
    eb = np.empty(ptr[nf] - ptr[0] - n_a, dtype=np.int64)
    ib = 0
    for r in range(nf):
        sr = simple[r]
        for e in range(ptr[r], ptr[r + 1]):
            if not (sr and simple[idx[e]]):
                eb[ib] = e
                ib += 1
    return n_a, eb, rising


@njit(cache=True)
def plan_fill(
    sel: IntArray, ptr: IntArray, idx: IntArray, simple: BoolArray, col: IntArray, nk: int,
    extra: IntArray, a_src: IntArray, a_dst: IntArray, cols: IntArray, indptr: IntArray,
) -> int:  # fmt: skip
    """The plain entries (rising keys, :func:`plan_count`) merged with the rising,
    distinct ``extra`` keys, those that are plain keys too left out: each plain entry's
    source ``a_src`` and place ``a_dst``, the merged columns ``cols`` and the row pointer
    ``indptr`` (nk + 1, zeros) filled in place; returns the merged count.
    ``_ProductPlan``'s selections, its three inserts, the shift of the plain entries and
    the row count in one pass."""
    nf = ptr.size - 1
    n_e = extra.size
    i = j = o = 0
    for r in range(nf):
        if not simple[r]:
            continue
        cr = col[r]
        for e in range(ptr[r], ptr[r + 1]):
            c = idx[e]
            if not simple[c]:
                continue
            k = cr * nk + col[c]
            while j < n_e and extra[j] < k:  # the extra keys before this one
                _put_key(extra[j], nk, cols, indptr, o)
                o += 1
                j += 1
            if j < n_e and extra[j] == k:
                j += 1  # a plain key already
            a_src[i] = sel[e]
            a_dst[i] = o
            cols[o] = col[c]
            indptr[cr + 1] += 1
            i += 1
            o += 1
    while j < n_e:
        _put_key(extra[j], nk, cols, indptr, o)
        o += 1
        j += 1
    for r in range(nk):
        indptr[r + 1] += indptr[r]
    return o


@njit(cache=True, inline="always")
def _put_key(key: int, nk: int, cols: IntArray, indptr: IntArray, o: int) -> None:
    """Entry o of :func:`plan_fill`'s merge from its key row * nk + column: its column,
    and one more entry counted in its row."""
    q = key // nk
    cols[o] = key - q * nk
    indptr[q + 1] += 1


@njit(cache=True)
def row_positions(indptr: IntArray, cols: IntArray, rows: IntArray, at: IntArray,
                  out: IntArray) -> IntArray:  # fmt: skip
    """Where entry (``rows[i]``, ``at[i]``) is stored in a CSR pattern with sorted
    columns, into ``out`` (a binary search in its row; ``np.searchsorted`` of its key
    among the pattern's keys)."""
    for i in range(rows.size):
        lo = indptr[rows[i]]
        hi = indptr[rows[i] + 1]
        while lo < hi:
            mid = (lo + hi) // 2
            if cols[mid] < at[i]:
                lo = mid + 1
            else:
                hi = mid
        out[i] = lo
    return out


@njit(cache=True)
def kept_upper_count(mask: BoolArray, dst: IntArray) -> int:
    """How many of the entries ``dst`` the upper-triangle ``mask`` keeps."""
    m = 0
    for i in range(dst.size):
        if mask[dst[i]]:
            m += 1
    return m


@njit(cache=True)
def kept_upper(mask: BoolArray, src: IntArray, dst: IntArray, out_src: IntArray,
               out_dst: IntArray) -> None:  # fmt: skip
    """``src[keep]`` and ``pos[dst[keep]]`` into ``out_src``, ``out_dst`` for the rising
    entries ``dst`` of a pattern that its upper-triangle ``mask`` keeps, ``pos`` an
    entry's place in the triangle (``_ProductPlan._upper_part``'s prefix count and
    selections, the count kept as ``dst`` rises)."""
    t = 0  # mask's True entries before k
    k = 0
    m = 0
    for i in range(dst.size):
        d = dst[i]
        while k < d:
            t += mask[k]
            k += 1
        if mask[d]:
            out_src[m] = src[i]
            out_dst[m] = t
            m += 1


@njit(cache=True)
def touched_nodes(
    node: IntArray, N: FloatArray, dN: FloatArray, n_nodes: int, floor: float
) -> BoolArray:
    """(n_nodes,) bool: ``Interactions.touched_nodes`` — the nodes whose function value or
    gradient component at some point exceeds ``floor`` times that point's largest."""
    n, k = N.shape
    mask = np.zeros(n_nodes, dtype=np.bool_)
    for p in range(n):
        amax = 0.0
        gmax = 0.0
        for a in range(k):
            amax = max(amax, abs(N[p, a]))
            gmax = max(gmax, abs(dN[p, a, 0]), abs(dN[p, a, 1]))
        for a in range(k):
            g = max(abs(dN[p, a, 0]), abs(dN[p, a, 1]))
            if abs(N[p, a]) > floor * amax or g > floor * gmax:
                mask[node[p, a]] = True
    return mask


@njit(parallel=True, cache=True)
def cell_trace_average(rows: FloatArray, group: IntArray, weight: FloatArray,
                       sums: FloatArray, out: FloatArray) -> FloatArray:  # fmt: skip
    """``rows`` (n, 4) with the trace of each point replaced by its cell's weighted
    average, spread over the three normal components, into ``out`` (n, 4)
    (``locking.bbar_strain`` and ``bbar_stress``: tr ε̄ = mean of tr ε, p̄ = mean of p).
    ``sums`` (P, n_groups) zeros from the caller (P = :func:`sum_parts`): the cells' sums
    by runs of points in parallel, each in point order, added in order (as
    :func:`internal_force`); then the points' new rows in parallel."""
    n = rows.shape[0]
    P = sums.shape[0]
    size = (n + P - 1) // P
    for c in prange(P):
        for p in range(c * size, min(n, (c + 1) * size)):
            sums[c, group[p]] += weight[p] * (rows[p, 0] + rows[p, 1] + rows[p, 2])
    total = sums[0]
    for c in range(1, P):
        for g in range(total.size):
            total[g] += sums[c, g]
    for p in prange(n):
        shift = (total[group[p]] - (rows[p, 0] + rows[p, 1] + rows[p, 2])) / 3.0
        out[p, 0] = rows[p, 0] + shift
        out[p, 1] = rows[p, 1] + shift
        out[p, 2] = rows[p, 2] + shift
        out[p, 3] = rows[p, 3]
    return out


#: points a part of a parallel point sum holds at least (fewer points: one part)
PART_POINTS = 20_000


def sum_parts(n: int) -> int:
    """The parts of a parallel sum over n points (:func:`internal_force`,
    :func:`cell_trace_average`): fixed by n alone, never by the number of threads, so that
    the order of every sum, and so the result, is the same on any machine: two parts
    (this machine's cores) once each holds :data:`PART_POINTS` points."""
    return 2 if n >= 2 * PART_POINTS else 1


@njit(parallel=True, cache=True)
def internal_force(
    node: IntArray,
    N: FloatArray,
    dN: FloatArray,
    x: FloatArray,
    stress: FloatArray,
    weight: FloatArray,
    axisym: bool,
    parts: FloatArray,
) -> FloatArray:
    """f_int = Σ_p B_pᵀ σ_p w_p (n_nodes, 2): ``assembly.internal_force``.  ``parts``
    (P, n_nodes, 2) zeros from the caller (P = :func:`sum_parts`): the points in P runs of
    consecutive points, each summed in point order into its own part in parallel, then the
    parts added in order per node (also in parallel); parts[0] is returned."""
    n, k = N.shape
    P = parts.shape[0]
    size = (n + P - 1) // P
    for c in prange(P):
        f = parts[c]
        for p in range(c * size, min(n, (c + 1) * size)):
            w = weight[p]
            sxx = stress[p, 0] * w
            syy = stress[p, 1] * w
            szz = stress[p, 2] * w / x[p, 0] if axisym else 0.0
            sxy = stress[p, 3] * w
            for a in range(k):
                j = node[p, a]
                f[j, 0] += dN[p, a, 0] * sxx + dN[p, a, 1] * sxy + N[p, a] * szz
                f[j, 1] += dN[p, a, 1] * syy + dN[p, a, 0] * sxy
    if P > 1:
        for j in prange(parts.shape[1]):
            for c in range(1, P):
                parts[0, j, 0] += parts[c, j, 0]
                parts[0, j, 1] += parts[c, j, 1]
    return parts[0]


@njit(cache=True)
def _evenly_spaced(xs: FloatArray) -> bool:
    h = (xs[-1] - xs[0]) / (xs.size - 1)
    for i in range(xs.size - 1):  # noqa: SIM110 (a plain loop for numba)
        if abs(xs[i + 1] - xs[i] - h) > 1e-9 * h:
            return False
    return True


@njit(cache=True, inline="always")
def _even_index(xs: FloatArray, v: float, scale: float) -> int:
    """The cell column of coordinate v on evenly spaced lines xs (``scale`` = cells per unit
    length): the guess from the spacing, corrected for round-off to the binary search's
    answer (``np.searchsorted(xs, v, side="right") - 1`` clipped to the cells)."""
    m = xs.size - 1
    e = min(max(int((v - xs[0]) * scale), 0), m - 1)
    while e > 0 and v < xs[e]:
        e -= 1
    while e < m - 1 and v >= xs[e + 1]:
        e += 1
    return e


@njit(cache=True, inline="always")
def _searched_index(xs: FloatArray, v: float) -> int:
    """The cell column of coordinate v on any lines xs (binary search, clipped)."""
    return min(max(int(np.searchsorted(xs, v, side="right")) - 1, 0), xs.size - 2)


@njit(cache=True, inline="always")
def _place(
    xs: FloatArray, ys: FloatArray, x: FloatArray, p: int, ex: int, ey: int,
    cell: IntArray, local: FloatArray,
) -> None:  # fmt: skip
    """Point p's cell and local coordinates in column ex, row ey
    (``StructuredGrid.local_coordinates``)."""
    cell[p] = ey * (xs.size - 1) + ex
    local[p, 0] = 2.0 * (x[p, 0] - 0.5 * (xs[ex] + xs[ex + 1])) / (xs[ex + 1] - xs[ex])
    local[p, 1] = 2.0 * (x[p, 1] - 0.5 * (ys[ey] + ys[ey + 1])) / (ys[ey + 1] - ys[ey])


@njit(cache=True, inline="always")
def _outside(x: FloatArray, p: int, box: FloatArray) -> bool:
    """Whether point p lies outside box (x0, x1, y0, y1); NaN fails every comparison."""
    return not (box[0] <= x[p, 0] <= box[1] and box[2] <= x[p, 1] <= box[3])


@njit(parallel=True, cache=True)
def locate(
    xs: FloatArray, ys: FloatArray, x: FloatArray, box: FloatArray, cell: IntArray,
    local: FloatArray,
) -> int:  # fmt: skip
    """The cell and local coordinates (n, 2) of points x (n, 2) on the grid lines xs, ys,
    into ``cell`` (intp) and ``local``: ``StructuredGrid.locate``.  Returns how many
    points lie outside ``box`` (x0, x1, y0, y1: the grid widened by its tolerance); their
    outputs are left unset.

    Evenly spaced lines (a rectangle grid) take the cell from the spacing, corrected to
    the binary search's index (one loop per case so that neither carries the other's
    branch: 15 ms against 35 ms at 10⁶ points)."""
    n = x.shape[0]
    outside = 0
    if _evenly_spaced(xs) and _evenly_spaced(ys):
        sx = (xs.size - 1) / (xs[-1] - xs[0])
        sy = (ys.size - 1) / (ys[-1] - ys[0])
        for p in prange(n):
            if _outside(x, p, box):
                outside += 1
            else:
                ex = _even_index(xs, x[p, 0], sx)
                ey = _even_index(ys, x[p, 1], sy)
                _place(xs, ys, x, p, ex, ey, cell, local)
    else:
        for p in prange(n):
            if _outside(x, p, box):
                outside += 1
            else:
                ex = _searched_index(xs, x[p, 0])
                ey = _searched_index(ys, x[p, 1])
                _place(xs, ys, x, p, ex, ey, cell, local)
    return outside


@njit(parallel=True, cache=True)
def cell_functions(
    local: FloatArray, cell: IntArray, cells: IntArray, xs: FloatArray, ys: FloatArray,
    q8: bool, node: IntArray, N: FloatArray, dN: FloatArray,
) -> tuple[IntArray, FloatArray, FloatArray]:  # fmt: skip
    """The nodes (n, k) of the points' cells (rows of ``cells`` (n_cell, k)), and their Q4
    (bilinear) or Q8 (serendipity) N (n, k) and physical ∇N (n, k, 2) at local coordinates,
    written into ``node``, ``N`` and ``dN`` (from the caller: see the module docstring):
    ``StandardBasis.interactions`` (node order of ``grid.elements``: corners
    counter-clockwise from (−1, −1), then mid-sides (0, −1), (1, 0), (0, 1), (−1, 0)).
    The node gather shares the pass (numpy's ``take`` was another 11 ms at 10⁶ points)."""
    n = local.shape[0]
    nx = xs.size - 1
    k = cells.shape[1]
    xa = np.array([-1.0, 1.0, 1.0, -1.0, 0.0, 1.0, 0.0, -1.0])
    ea = np.array([-1.0, -1.0, 1.0, 1.0, -1.0, 0.0, 1.0, 0.0])
    for p in prange(n):
        c = cell[p]
        xi = local[p, 0]
        eta = local[p, 1]
        ey = c // nx
        ex = c - ey * nx
        sx = 2.0 / (xs[ex + 1] - xs[ex])
        sy = 2.0 / (ys[ey + 1] - ys[ey])
        for a in range(k):
            node[p, a] = cells[c, a]
        if not q8:
            for a in range(4):
                bx = 1.0 + xi * xa[a]
                by = 1.0 + eta * ea[a]
                N[p, a] = 0.25 * bx * by
                dN[p, a, 0] = 0.25 * xa[a] * by * sx
                dN[p, a, 1] = 0.25 * ea[a] * bx * sy
            continue
        for a in range(4):
            bx = 1.0 + xi * xa[a]
            by = 1.0 + eta * ea[a]
            t = xi * xa[a] + eta * ea[a] - 1.0
            N[p, a] = 0.25 * bx * by * t
            dN[p, a, 0] = 0.25 * xa[a] * by * (2.0 * xi * xa[a] + eta * ea[a]) * sx
            dN[p, a, 1] = 0.25 * ea[a] * bx * (xi * xa[a] + 2.0 * eta * ea[a]) * sy
        for a in (4, 6):
            N[p, a] = 0.5 * (1.0 - xi * xi) * (1.0 + eta * ea[a])
            dN[p, a, 0] = -xi * (1.0 + eta * ea[a]) * sx
            dN[p, a, 1] = 0.5 * ea[a] * (1.0 - xi * xi) * sy
        for a in (5, 7):
            N[p, a] = 0.5 * (1.0 + xi * xa[a]) * (1.0 - eta * eta)
            dN[p, a, 0] = 0.5 * xa[a] * (1.0 - eta * eta) * sx
            dN[p, a, 1] = -eta * (1.0 + xi * xa[a]) * sy
    return node, N, dN


@njit(cache=True)
def reduction_count(indptr: IntArray, indices: IntArray, new: IntArray) -> int:
    """The number of entries of K[free][:, free] for a CSR pattern; ``new[i]`` is DOF i's
    reduced index or −1 (the first pass of ``solver.linear._reduction_map``)."""
    total = 0
    for i in range(indptr.size - 1):
        if new[i] >= 0:
            for e in range(indptr[i], indptr[i + 1]):
                if new[indices[e]] >= 0:
                    total += 1
    return total


@njit(cache=True)
def reduction_fill(
    indptr: IntArray,
    indices: IntArray,
    new: IntArray,
    sel: IntArray,
    out_ptr: IntArray,
    out_idx: IntArray,
) -> None:
    """(data selection, indptr, indices) of K[free][:, free] into arrays sized by
    :func:`reduction_count` (32-bit while the entries fit: no conversion afterwards)."""
    q = 0
    for i in range(indptr.size - 1):
        r = new[i]
        if r < 0:
            continue
        for e in range(indptr[i], indptr[i + 1]):
            c = new[indices[e]]
            if c >= 0:
                sel[q] = e
                out_idx[q] = c
                q += 1
        out_ptr[r + 1] = q


@njit(cache=True)
def node_pairs(cells: IntArray, n_nodes: int) -> tuple[IntArray, IntArray, IntArray]:
    """The node-to-node pattern of all cells (n_cells, k): (nptr (n_node + 1), pcol
    (n_pairs,) sorted within each node's row, pos (n_cells, k, k) the pair index of every
    (a, b) of every cell): the sort-based pairs of ``assembly.cell_pattern`` without the
    global sort, through each node's cells."""
    nc, k = cells.shape
    cptr = np.zeros(n_nodes + 1, dtype=np.int64)
    for c in range(nc):
        for a in range(k):
            cptr[cells[c, a] + 1] += 1
    for i in range(n_nodes):
        cptr[i + 1] += cptr[i]
    fill = cptr[:-1].copy()
    ncell = np.empty(cptr[-1], dtype=np.int64)
    for c in range(nc):
        for a in range(k):
            n = cells[c, a]
            ncell[fill[n]] = c
            fill[n] += 1
    seen = np.full(n_nodes, -1, dtype=np.int64)
    nptr = np.zeros(n_nodes + 1, dtype=np.int64)
    for i in range(n_nodes):  # count each node's distinct neighbours
        d = 0
        for e in range(cptr[i], cptr[i + 1]):
            for b in range(k):
                j = cells[ncell[e], b]
                if seen[j] != i:
                    seen[j] = i
                    d += 1
        nptr[i + 1] = nptr[i] + d
    pcol = np.empty(nptr[-1], dtype=np.int64)
    seen[:] = -1
    for i in range(n_nodes):  # collect, then insertion-sort the short row
        q = nptr[i]
        for e in range(cptr[i], cptr[i + 1]):
            for b in range(k):
                j = cells[ncell[e], b]
                if seen[j] != i:
                    seen[j] = i
                    pcol[q] = j
                    q += 1
        for u in range(nptr[i] + 1, nptr[i + 1]):
            v = pcol[u]
            w = u - 1
            while w >= nptr[i] and pcol[w] > v:
                pcol[w + 1] = pcol[w]
                w -= 1
            pcol[w + 1] = v
    pos = np.empty((nc, k, k), dtype=np.int64)
    for c in range(nc):
        for a in range(k):
            r = cells[c, a]
            for b in range(k):
                j = cells[c, b]
                for u in range(nptr[r], nptr[r + 1]):
                    if pcol[u] == j:
                        pos[c, a, b] = u
                        break
    return nptr, pcol, pos


@njit(cache=True)
def fill_cell_blocks(
    cells: IntArray, nptr: IntArray, pcol: IntArray, pos: IntArray, indices: IntArray,
    block: IntArray, stride: IntArray,
) -> None:  # fmt: skip
    """The node pairs of :func:`node_pairs` expanded to the 2×2 DOF blocks of
    ``assembly.cell_pattern``, written into ``indices`` (4 n_pairs), ``block`` (n_cells,
    k²) and ``stride`` (n_cells, k) of the caller's index type: DOF row 2a+i holds the
    2 deg(a) columns 2b, 2b+1 of node a's neighbours b; ``block[c, a k + b]`` is the
    position of entry (2a, 2b) of cell c's nodes a, b and ``stride[c, a]`` = 2 deg(a)."""
    nc, k = cells.shape
    for a in range(nptr.size - 1):
        d = nptr[a + 1] - nptr[a]
        for u in range(nptr[a], nptr[a + 1]):
            t = u - nptr[a]
            for i in range(2):
                for j in range(2):
                    indices[4 * nptr[a] + 2 * i * d + 2 * t + j] = 2 * pcol[u] + j
    for c in range(nc):
        for a in range(k):
            r = cells[c, a]
            stride[c, a] = 2 * (nptr[r + 1] - nptr[r])
            for b in range(k):
                block[c, a * k + b] = 4 * nptr[r] + 2 * (pos[c, a, b] - nptr[r])


# -- CSV text (textfmt.format_rows): %.12g floats and decimal integers --------------------
#: 10.0 ** k for k = -300 … 304 (index k + 300): g12_parts's scalings by table, not pow
_POW10 = 10.0 ** np.arange(-300, 305)
#: floor(log10 2^(b − 1)) for frexp exponents b = -1100 … 1100 (index b + 1100): for v
#: in [2^(b−1), 2^b), floor(log10 v) is this or one more.  (b − 1) log10 2 is 0 at b = 1
#: and otherwise never within 4·10⁻⁴ of an integer here, far above the product's
#: rounding, so the table is exact (checked against 40-digit arithmetic)
_LOG10_OF_BINARY = np.floor((np.arange(-1100, 1101) - 1) * np.log10(2.0)).astype(np.int64)
#: the two-digit strings "00" … "99" as bytes, for _digits
_PAIRS = np.frombuffer("".join(f"{i:02d}" for i in range(100)).encode(), dtype=np.uint8).copy()


@njit(parallel=True, cache=True)
def g12_parts(F: FloatArray, is_float: np.ndarray) -> tuple[IntArray, IntArray, np.ndarray]:
    """(mantissa, exponent, decided), each (n, c) like the rows F (n, c), of every float
    with |v| ≈ m 10^(X − 11), m of 12 digits rounded half-even, and m = X = 0 for a zero
    (written "0" or "-0" by its sign bit); ``decided`` is False where Python must format
    the value (near a rounding tie, non-finite, beyond 1e±290).  By rows, so that
    :func:`csv_rows` reads each row's fields side by side."""
    n, c = F.shape
    M = np.zeros((n, c), dtype=np.int64)
    X = np.zeros((n, c), dtype=np.int64)
    ok = np.zeros((n, c), dtype=np.bool_)
    lo_m = 1e11
    hi_m = 1e12
    for p in prange(n):
        for k in range(c):
            if is_float[k]:
                _g12_field(F, M, X, ok, p, k, lo_m, hi_m)
    return M, X, ok


@njit(cache=True, inline="always")
def _g12_field(
    F: FloatArray, M: IntArray, X: IntArray, ok: np.ndarray, p: int, k: int, lo_m: float,
    hi_m: float,
) -> None:  # fmt: skip
    """:func:`g12_parts` of the float F[p, k]."""
    v = abs(F[p, k])
    if v == 0.0:  # m = X = 0: "0" (a zero stress, an unset mass: whole columns of them)
        ok[p, k] = True
        return
    if not (v > 1e-290 and v < 1e290):  # tiny, huge, inf, nan
        return
    # the decimal exponent from the binary one (a table, not log10: ~25 % of the pass)
    e = _LOG10_OF_BINARY[math.frexp(v)[1] + 1100]
    x = v * _POW10[311 - e]
    if x < lo_m:
        e -= 1
        x = v * _POW10[311 - e]
    elif x >= hi_m:
        e += 1
        x = v * _POW10[311 - e]
    fr = x - np.floor(x)
    if abs(fr - 0.5) <= 1e-3:
        return
    m = np.int64(np.floor(x + 0.5))
    if m >= 1000000000000:
        m //= 10
        e += 1
    M[p, k] = m
    X[p, k] = e
    ok[p, k] = True


@njit(cache=True, inline="always")
def _digits(out: np.ndarray, t: int, keep: int, at: int, gap: int) -> None:
    """The ``keep`` decimal digits of t, most significant first, at out[at + k], one place
    further on from digit ``gap`` on (a decimal point before it); right to left, two at a
    time by divisions by the constant 100 (:data:`_PAIRS`)."""
    k = keep - 1
    while k >= 1:
        r = 2 * (t % 100)
        t //= 100
        out[at + k + (1 if k >= gap else 0)] = _PAIRS[r + 1]
        out[at + k - 1 + (1 if k - 1 >= gap else 0)] = _PAIRS[r]
        k -= 2
    if k == 0:
        out[at + (1 if gap <= 0 else 0)] = 48 + t % 10


@njit(cache=True, inline="always")
def _float_field(out: np.ndarray, at: int, m: int, X: int, neg: bool, write: bool) -> int:
    """Write (or only measure) f"{v:.12g}" from mantissa m and exponent X at out[at]."""
    keep = 12
    t = m  # m without its trailing zeros: the keep significant digits
    while keep > 1 and t % 10 == 0:
        t //= 10
        keep -= 1
    q = at
    if neg:
        if write:
            out[q] = 45
        q += 1
    if -4 <= X < 12:
        if X >= 0:
            n_int = X + 1
            n_frac = keep - n_int if keep > n_int else 0
            if write:
                _digits(out, t, keep, q, n_int)
                for k in range(keep, n_int):  # the integer part's trailing zeros
                    out[q + k] = 48
                if n_frac:
                    out[q + n_int] = 46
            q += n_int + (1 + n_frac if n_frac else 0)
        else:
            z = -X - 1
            if write:
                out[q] = 48
                out[q + 1] = 46
                for k in range(z):
                    out[q + 2 + k] = 48
                _digits(out, t, keep, q + 2 + z, keep)
            q += 2 + z + keep
    else:
        a = abs(X)
        nd = 3 if a >= 100 else 2
        if write:
            _digits(out, t, keep, q, 1)
            r = q + 1
            if keep > 1:
                out[r] = 46
                r += keep
            out[r] = 101
            out[r + 1] = 45 if X < 0 else 43
            for k in range(nd - 1, -1, -1):
                out[r + 2 + k] = 48 + a % 10
                a //= 10
        q += 1 + (keep if keep > 1 else 0) + 2 + nd
    return q - at


@njit(cache=True, inline="always")
def _negative(v: float) -> bool:
    """Whether the sign bit of v is set (-0.0 too: Python writes it "-0")."""
    return math.copysign(1.0, v) < 0.0


@njit(cache=True, inline="always")
def _int_field(out: np.ndarray, at: int, v: int, write: bool) -> int:
    """Write (or only measure) str(v) of an int64 at out[at]."""
    q = at
    if v < 0:
        if write:
            out[q] = 45
        q += 1
        v = -v
    nd = 1
    t = v
    while t >= 10:
        t //= 10
        nd += 1
    if write:
        for k in range(nd - 1, -1, -1):
            out[q + k] = 48 + v % 10
            v //= 10
    return q + nd - at


@njit(parallel=True, cache=True)
def csv_rows(
    is_float: np.ndarray,
    F: FloatArray,
    M: IntArray,
    X: IntArray,
    ok: np.ndarray,
    extra: np.ndarray,
    ext_off: IntArray,
    ext_len: IntArray,
) -> np.ndarray:
    """All rows as one byte array: fields joined by ',' and rows ended by '\\n'; F, M, X
    and ok are (n, c), by rows (:func:`g12_parts`).  An ok float is written from (M, X),
    an ok integer column holds its value in M; where ok is False, M indexes Python's text
    in ``extra`` (``ext_off``, ``ext_len``)."""
    n, c = F.shape
    dummy = np.empty(0, dtype=np.uint8)
    length = np.empty(n, dtype=np.int64)
    for p in prange(n):
        s = c  # c − 1 commas and the newline
        for k in range(c):
            if not ok[p, k]:
                s += ext_len[M[p, k]]
            elif is_float[k]:
                s += _float_field(dummy, 0, M[p, k], X[p, k], _negative(F[p, k]), False)
            else:
                s += _int_field(dummy, 0, M[p, k], False)
        length[p] = s
    start = np.zeros(n + 1, dtype=np.int64)
    for p in range(n):
        start[p + 1] = start[p] + length[p]
    out = np.empty(start[n], dtype=np.uint8)
    for p in prange(n):
        q = start[p]
        for k in range(c):
            if k:
                out[q] = 44
                q += 1
            if not ok[p, k]:
                i = M[p, k]
                o = ext_off[i]
                for j in range(ext_len[i]):
                    out[q + j] = extra[o + j]
                q += ext_len[i]
            elif is_float[k]:
                q += _float_field(out, q, M[p, k], X[p, k], _negative(F[p, k]), True)
            else:
                q += _int_field(out, q, M[p, k], True)
        out[q] = 10
    return out


@njit(cache=True)
def window_stiffness(
    node: IntArray,
    N: FloatArray,
    dN: FloatArray,
    x: FloatArray,
    D: FloatArray,
    weight: FloatArray,
    nptr: IntArray,
    nx: int,
    ny: int,
    reach: int,
    data: FloatArray,
    axisym: bool,
) -> tuple[FloatArray, bool]:
    """CSR data of K = Σ_p B_pᵀ D_p B_p w_p on the node-window pattern of a Q4 lattice
    (``assembly.window_pattern``: node a couples to every node within ``reach`` lattice
    steps), for any basis (GIMP, CPDI, B-spline windows), added into ``data`` (nnz,
    zeros).  Returns (data, ok); ok is False if some pair of a point's nodes lies beyond
    the reach (the caller then takes the general path).  D is (1, 4, 4) shared or
    (n, 4, 4) per point."""
    n, k = N.shape
    m = 2 * k
    nx1 = nx + 1
    B = np.zeros((4, m))
    DB = np.empty((4, m))
    used = np.empty(k, dtype=np.bool_)
    shared = D.shape[0] == 1
    for p in range(n):
        for a in range(k):
            used[a] = N[p, a] != 0.0 or dN[p, a, 0] != 0.0 or dN[p, a, 1] != 0.0
        _b_and_db(B, DB, N, dN, x, D, p, 0 if shared else p, axisym)
        w = weight[p]
        for a in range(k):
            if not used[a]:
                continue
            na = node[p, a]
            xa, ya = na % nx1, na // nx1
            lox, loy = max(xa - reach, 0), max(ya - reach, 0)
            wa = min(xa + reach, nx) - lox + 1
            deg = wa * (min(ya + reach, ny) - loy + 1)
            base = 4 * nptr[na]
            for b in range(k):
                if not used[b]:
                    continue
                nb = node[p, b]
                dx, dy = nb % nx1 - lox, nb // nx1 - loy
                if dx < 0 or dx >= wa or dy < 0 or abs(nb // nx1 - ya) > reach:
                    return data, False
                t = dy * wa + dx
                for i in range(2):
                    r = 2 * a + i
                    for j in range(2):
                        c = 2 * b + j
                        s = 0.0
                        for e in range(4):
                            s += B[e, r] * DB[e, c]
                        data[base + 2 * i * deg + 2 * t + j] += s * w
    return data, True


@njit(parallel=True, cache=True)
def von_mises_update(
    stress: FloatArray,
    dstrain: FloatArray,
    eps_p: FloatArray,
    eps_q: FloatArray,
    De: FloatArray,
    K: float,
    G: float,
    sigma_y: float,
    H: float,
    tol: float,
    out: FloatArray,
    ep: FloatArray,
    eq: FloatArray,
    D: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Elastic predictor and radial return with its consistent tangent, per point:
    ``VonMises.update``, into stress ``out`` (n, 4), eps_p ``ep`` (n, 4), eps_q ``eq``
    (n,) and D (n, 4, 4) (returned)."""
    n = stress.shape[0]
    one = np.array([1.0, 1.0, 1.0, 0.0])
    idev = np.zeros((4, 4))
    for i in range(4):
        for j in range(4):
            idev[i, j] = -one[i] * one[j] / 3.0
    for i in range(3):
        idev[i, i] += 1.0
    idev[3, 3] = 0.5
    for p in prange(n):
        t = np.empty(4)
        for i in range(4):
            s = stress[p, i]
            for j in range(4):
                s += De[i, j] * dstrain[p, j]
            t[i] = s
        pm = (t[0] + t[1] + t[2]) / 3.0
        s0, s1, s2, s3 = t[0] - pm, t[1] - pm, t[2] - pm, t[3]
        norm = np.sqrt(s0 * s0 + s1 * s1 + s2 * s2 + 2.0 * s3 * s3)
        q = np.sqrt(1.5) * norm
        f = q - (sigma_y + H * eps_q[p])
        for i in range(4):
            ep[p, i] = eps_p[p, i]
        eq[p] = eps_q[p]
        if not f > tol * sigma_y:
            for i in range(4):
                out[p, i] = t[i]
                for j in range(4):
                    D[p, i, j] = De[i, j]
            continue
        dg = f / (3.0 * G + H)
        scale = 1.0 - 3.0 * G * dg / q
        dev = (s0, s1, s2, s3)
        for i in range(4):
            out[p, i] = pm * one[i] + scale * dev[i]
            fl = 1.5 * dev[i] / q * (2.0 if i == 3 else 1.0)
            ep[p, i] = eps_p[p, i] + dg * fl
        eq[p] = eps_q[p] + dg
        a = 2.0 * G * scale
        b = 6.0 * G * G * (dg / q - 1.0 / (3.0 * G + H))
        for i in range(4):
            for j in range(4):
                D[p, i, j] = (
                    a * idev[i, j] + b * dev[i] * dev[j] / (norm * norm) + K * one[i] * one[j]
                )
    return out, ep, eq, D


@njit(cache=True)
def _gimp_1d(d: float, h: float, lp: float) -> tuple[float, float]:
    """uGIMP S(d) and dS/dx_p (``basis.gimp.gimp_1d``)."""
    ad = abs(d)
    sg = 1.0 if d > 0 else (-1.0 if d < 0 else 0.0)
    if ad <= lp:
        return 1.0 - (d * d + lp * lp) / (2.0 * h * lp), -d / (h * lp)
    if ad <= h - lp:
        return 1.0 - ad / h, -sg / h
    if ad < h + lp:
        r = h + lp - ad
        return r * r / (4.0 * h * lp), -sg * r / (2.0 * h * lp)
    return 0.0, 0.0


@njit(parallel=True, cache=True)
def gimp_functions(
    cell: IntArray,
    position: FloatArray,
    lx: FloatArray,
    ly: FloatArray,
    xs: FloatArray,
    ys: FloatArray,
    renormalise: bool,
    node: IntArray,
    N: FloatArray,
    dN: FloatArray,
) -> tuple[IntArray, FloatArray, FloatArray]:
    """uGIMP node ids (n, 16), S (n, 16) and ∇S (n, 16, 2) over the 4×4 node window
    of each point's cell on a uniform Q4 grid, into ``node``, ``N``, ``dN`` (returned):
    ``GIMP.interactions`` (slot a = 4 i + j for window column i and row j; nodes outside
    the grid padded, clipped, with zero S)."""
    n = cell.size
    nx, ny = xs.size - 1, ys.size - 1
    hx, hy = xs[1] - xs[0], ys[1] - ys[0]
    for p in prange(n):
        ex, ey = cell[p] % nx, cell[p] // nx
        sx = np.empty(4)
        dsx = np.empty(4)
        sy = np.empty(4)
        dsy = np.empty(4)
        cx = np.empty(4, dtype=np.int64)
        cy = np.empty(4, dtype=np.int64)
        for i in range(4):
            ix = ex - 1 + i
            c = min(max(ix, 0), nx)
            cx[i] = c
            if 0 <= ix <= nx:
                sx[i], dsx[i] = _gimp_1d(position[p, 0] - xs[c], hx, lx[p])
            else:
                sx[i], dsx[i] = 0.0, 0.0
            iy = ey - 1 + i
            c = min(max(iy, 0), ny)
            cy[i] = c
            if 0 <= iy <= ny:
                sy[i], dsy[i] = _gimp_1d(position[p, 1] - ys[c], hy, ly[p])
            else:
                sy[i], dsy[i] = 0.0, 0.0
        tot = gx = gy = 0.0
        for i in range(4):
            for j in range(4):
                a = 4 * i + j
                node[p, a] = cy[j] * (nx + 1) + cx[i]
                N[p, a] = sx[i] * sy[j]
                dN[p, a, 0] = dsx[i] * sy[j]
                dN[p, a, 1] = sx[i] * dsy[j]
                tot += N[p, a]
                gx += dN[p, a, 0]
                gy += dN[p, a, 1]
        if renormalise:
            for a in range(16):
                dN[p, a, 0] = (dN[p, a, 0] * tot - N[p, a] * gx) / (tot * tot)
                dN[p, a, 1] = (dN[p, a, 1] * tot - N[p, a] * gy) / (tot * tot)
                N[p, a] = N[p, a] / tot
    return node, N, dN
