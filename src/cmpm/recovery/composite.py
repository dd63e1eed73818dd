"""CMPM: composite shape functions for stress recovery (P17 §3, docs/recovery.md).

The stiffness keeps the cell's FE functions; only the recovery Δε_p = B*(x_p) Δu* uses
functions over an enlarged node set of neighbouring cells:

* **Q4 grids** (docs/recovery.md): 1-D Lagrange interpolation on the cell's two nodes plus
  ``layers`` neighbour nodes on each side (C^n, P17 uses n = 1), truncated at the grid
  ends and at nodes whose Δu is unknown this step; the 2-D functions are tensor products
  N_(α,β)(x, y) = L_α(x) M_β(y).  ``variant="blend"`` replaces the middle-cell cubic by
  the partition-of-unity blend N_j^lin Q_IJ + N_k^lin Q_JK of two quadratics (docs/recovery.md,
  the C¹ reading; ``layers = 1`` only).
* **Q8 grids** (docs/recovery.md, P17 §3.2 and eq. 6): the 8-node serendipity functions on every
  2×2-cell sub-region that contains the point's cell (2×1 where the grid is one cell
  across), the strain averaged over the S sub-regions: ε = (1/S) Σ_s B_s a_s.  The average
  is represented as one interaction table with S·8 slots weighted 1/S.

Everything is vectorised over points with padded slots (zero function, zero gradient).
Node sets follow each point's current cell, so after a cell crossing they shift.

Truncation at unknown nodes (docs/recovery.md, §4.6): a neighbour layer is dropped when any of
its nodes on the cell's own rows (columns) has no known Δu; a remaining unknown node in a
corner block then drops the y-layer (x-layer for Q8 sub-regions: the whole sub-region) on
that side.  The cell's own nodes are always used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._types import BoolArray, FloatArray, IntArray
from ..basis.base import Interactions
from ..errors import CmpmInputError
from ..grid.elements import get_element
from ..grid.structured import Location, StructuredGrid
from .base import RECOVERIES, RecoveryContext, interaction_strain

VARIANTS = ("lagrange", "blend")
Q8_FORMS = ("serendipity8", "quartic17")


def lagrange_1d(
    nodes: FloatArray, valid: BoolArray, x: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Lagrange polynomials on per-point node sets, and their derivatives.

    Parameters
    ----------
    nodes : (n, m) node coordinates per point (invalid slots: any value).
    valid : (n, m) which slots are nodes.
    x : (n,) evaluation points.

    Returns
    -------
    L, dL : (n, m) values and d/dx; zero in invalid slots.
    """
    n, m = nodes.shape
    L = np.ones((n, m))
    dL = np.zeros((n, m))
    for a in range(m):
        for b in range(m):
            if b == a:
                continue
            use = valid[:, b] & valid[:, a]
            den = np.where(use, nodes[:, a] - nodes[:, b], 1.0)
            fac = np.where(use, (x - nodes[:, b]) / den, 1.0)
            dfac = np.where(use, 1.0 / den, 0.0)
            dL[:, a] = dL[:, a] * fac + L[:, a] * dfac  # product rule, one factor at a time
            L[:, a] *= fac
    L *= valid
    dL *= valid
    return L, dL


def blend_1d(nodes: FloatArray, valid: BoolArray, x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """PU-blended quadratics N_j^lin Q_IJ + N_k^lin Q_JK on slots [i, j, k, l] (docs/recovery.md).

    A missing outer node (i or l invalid) replaces its quadratic by the other one, which
    gives the plain quadratic of a boundary cell; both missing gives the linear function.
    """
    xj, xk = nodes[:, 1], nodes[:, 2]
    h = xk - xj
    nj, nk = (xk - x) / h, (x - xj) / h  # linear FE functions of the cell
    dnj, dnk = -1.0 / h, 1.0 / h
    v_left = valid.copy()
    v_left[:, 3] = False
    v_right = valid.copy()
    v_right[:, 0] = False
    QL, dQL = lagrange_1d(nodes, v_left, x)
    QR, dQR = lagrange_1d(nodes, v_right, x)
    no_i, no_l = ~valid[:, 0], ~valid[:, 3]
    QL = np.where(no_i[:, None], QR, QL)
    dQL = np.where(no_i[:, None], dQR, dQL)
    QR = np.where(no_l[:, None], QL, QR)
    dQR = np.where(no_l[:, None], dQL, dQR)
    L = nj[:, None] * QL + nk[:, None] * QR
    dL = dnj[:, None] * QL + nj[:, None] * dQL + dnk[:, None] * QR + nk[:, None] * dQR
    return L, dL


def _count(S: IntArray, i0: IntArray, i1: IntArray, j0: IntArray, j1: IntArray) -> IntArray:
    """Entries of the summed-area table S in the inclusive lattice box [i0,i1]×[j0,j1]."""
    ok = (i1 >= i0) & (j1 >= j0)
    i0c, j0c = np.clip(i0, 0, None), np.clip(j0, 0, None)
    i1c, j1c = np.maximum(i1, i0c - 1), np.maximum(j1, j0c - 1)
    c = S[j1c + 1, i1c + 1] - S[j0c, i1c + 1] - S[j1c + 1, i0c] + S[j0c, i0c]
    return np.where(ok, c, 0)


def _summed_unknown(unknown: BoolArray) -> IntArray:
    S = np.zeros((unknown.shape[0] + 1, unknown.shape[1] + 1), dtype=np.intp)
    S[1:, 1:] = np.cumsum(np.cumsum(unknown, axis=0), axis=1)
    return S


@dataclass(frozen=True)
class NodeExtents:
    """Neighbour layers used on each side of each point's cell (Q4 composite)."""

    left: IntArray
    right: IntArray
    bottom: IntArray
    top: IntArray


def q4_extents(
    grid: StructuredGrid, ex: IntArray, ey: IntArray, known: BoolArray, layers: int
) -> NodeExtents:
    """Layers per side after truncation at grid ends and unknown nodes (Q4 lattice)."""
    nx, ny = grid.nx, grid.ny
    nL, nR = np.minimum(layers, ex), np.minimum(layers, nx - 1 - ex)
    nB, nT = np.minimum(layers, ey), np.minimum(layers, ny - 1 - ey)
    S = _summed_unknown(~known[grid.lattice])
    # side strips on the cell's own rows/columns (the 1-D truncation of docs/recovery.md)
    for _ in range(layers):
        nL = nL - ((nL > 0) & (_count(S, ex - nL, ex - 1, ey, ey + 1) > 0))
        nR = nR - ((nR > 0) & (_count(S, ex + 2, ex + 1 + nR, ey, ey + 1) > 0))
        nB = nB - ((nB > 0) & (_count(S, ex, ex + 1, ey - nB, ey - 1) > 0))
        nT = nT - ((nT > 0) & (_count(S, ex, ex + 1, ey + 2, ey + 1 + nT) > 0))
    # corner blocks: drop y-layers until they are clean
    for _ in range(layers):
        lo = (
            _count(S, ex - nL, ex - 1, ey - nB, ey - 1)
            + _count(S, ex + 2, ex + 1 + nR, ey - nB, ey - 1)
        ) > 0
        hi = (
            _count(S, ex - nL, ex - 1, ey + 2, ey + 1 + nT)
            + _count(S, ex + 2, ex + 1 + nR, ey + 2, ey + 1 + nT)
        ) > 0
        nB = nB - (lo & (nB > 0))
        nT = nT - (hi & (nT > 0))
    return NodeExtents(nL, nR, nB, nT)


def _axis_functions(
    coords: FloatArray,
    cell: IntArray,
    lo: IntArray,
    hi: IntArray,
    layers: int,
    x: FloatArray,
    variant: str,
) -> tuple[IntArray, FloatArray, FloatArray]:
    """Lattice indices (n, m), values and derivatives of the 1-D composite functions."""
    m = 2 + 2 * layers
    idx = cell[:, None] - layers + np.arange(m)[None, :]  # fixed layout: [i.., j, k, ..l]
    valid = (idx >= (cell - lo)[:, None]) & (idx <= (cell + 1 + hi)[:, None])
    idx_c = np.clip(idx, 0, coords.size - 1)
    xn = coords[idx_c]
    fn = blend_1d if variant == "blend" else lagrange_1d
    L, dL = fn(xn, valid, x)
    return idx_c, L, dL


def q4_composite(
    grid: StructuredGrid,
    location: Location,
    position: FloatArray,
    known: BoolArray,
    layers: int = 1,
    variant: str = "lagrange",
) -> Interactions:
    """Composite interactions of points on a Q4 grid (tensor-product C^n, docs/recovery.md)."""
    ext = q4_extents(grid, location.ex, location.ey, known, layers)
    ix, Lx, dLx = _axis_functions(
        grid.xs, location.ex, ext.left, ext.right, layers, position[:, 0], variant
    )
    iy, Ly, dLy = _axis_functions(
        grid.ys, location.ey, ext.bottom, ext.top, layers, position[:, 1], variant
    )
    n = position.shape[0]
    node = grid.lattice[iy[:, None, :], ix[:, :, None]].reshape(n, -1)  # slot (a, b) -> a*m + b
    N = (Lx[:, :, None] * Ly[:, None, :]).reshape(n, -1)
    dN = np.stack(
        [
            (dLx[:, :, None] * Ly[:, None, :]).reshape(n, -1),
            (Lx[:, :, None] * dLy[:, None, :]).reshape(n, -1),
        ],
        axis=-1,
    )
    return Interactions(node, N, dN, location.cell)


# Q8 sub-regions ----------------------------------------------------------------------------
def _q8_axis_candidates(ncell: int, c: IntArray) -> tuple[IntArray, IntArray, BoolArray]:
    """Two candidate spans (first cell, number of cells) per point along one axis."""
    if ncell == 1:
        first = np.stack([c, c], axis=1)
        span = np.ones_like(first)
        ok = np.stack([np.ones(c.size, bool), np.zeros(c.size, bool)], axis=1)
    else:
        first = np.stack([c - 1, c], axis=1)
        span = np.full_like(first, 2)
        ok = np.stack([c >= 1, c <= ncell - 2], axis=1)
    return np.clip(first, 0, ncell - span), span, ok  # invalid candidates stay in range


_Q8 = get_element("q8")
# lattice offsets of the 8 serendipity nodes: (0 = low end, 1 = middle, 2 = high end)
_Q8_OFFSETS = (_Q8.local_nodes + 1.0).astype(np.intp)  # (8, 2) in {0, 1, 2}


def q8_subregions(
    grid: StructuredGrid, location: Location, position: FloatArray, known: BoolArray
) -> Interactions:
    """Composite interactions of points on a Q8 grid: sub-region average, P17 eq. (6)."""
    n = position.shape[0]
    lx = grid.nodes[grid.lattice[0, :], 0]  # lattice x coordinates (corners and mid-sides)
    ly = grid.nodes[grid.lattice[:, 0], 1]
    fx, sx, okx = _q8_axis_candidates(grid.nx, location.ex)
    fy, sy, oky = _q8_axis_candidates(grid.ny, location.ey)
    # 4 candidate sub-regions (a, b) plus the point's own cell as fallback (slot 4)
    F_x = np.column_stack([fx[:, 0], fx[:, 1], fx[:, 0], fx[:, 1], location.ex])
    S_x = np.column_stack([sx[:, 0], sx[:, 1], sx[:, 0], sx[:, 1], np.ones(n, np.intp)])
    F_y = np.column_stack([fy[:, 0], fy[:, 0], fy[:, 1], fy[:, 1], location.ey])
    S_y = np.column_stack([sy[:, 0], sy[:, 0], sy[:, 1], sy[:, 1], np.ones(n, np.intp)])
    ok = np.column_stack(
        [okx[:, 0] & oky[:, 0], okx[:, 1] & oky[:, 0], okx[:, 0] & oky[:, 1], okx[:, 1] & oky[:, 1]]
    )
    L, R = 2 * F_x, 2 * (F_x + S_x)  # lattice index range (n, 5)
    B, T = 2 * F_y, 2 * (F_y + S_y)
    ii = L[:, :, None] + (_Q8_OFFSETS[None, None, :, 0] * (R - L)[:, :, None]) // 2  # (n, 5, 8)
    jj = B[:, :, None] + (_Q8_OFFSETS[None, None, :, 1] * (T - B)[:, :, None]) // 2
    node = grid.lattice[jj, ii]  # (n, 5, 8)
    ok = ok & np.all(known[node[:, :4]], axis=2)
    S = ok.sum(axis=1)
    weight = np.column_stack([ok, S == 0]) / np.maximum(S, 1)[:, None]  # (n, 5)
    xi, dxi = _inverse_quadratic_map(lx[L], lx[(L + R) // 2], lx[R], position[:, 0:1])
    eta, deta = _inverse_quadratic_map(ly[B], ly[(B + T) // 2], ly[T], position[:, 1:2])
    N = _Q8.shape(xi, eta) * weight[:, :, None]  # (n, 5, 8)
    dN = _Q8.dshape(xi, eta)
    dN[..., 0] *= (dxi * weight)[:, :, None]
    dN[..., 1] *= (deta * weight)[:, :, None]
    return Interactions(node.reshape(n, 40), N.reshape(n, 40), dN.reshape(n, 40, 2), location.cell)


# 17-node quartic serendipity on a 2×2-cell Q8 patch (docs/recovery.md): the 16 boundary nodes at
# ξ, η ∈ {-1, -½, 0, ½, 1} and the centre node; space {x^a y^b, a+b <= 4} + {x⁴y, xy⁴}
_Q17_OFFSETS = np.array(
    [(i, j) for i in range(5) for j in range(5) if i in (0, 4) or j in (0, 4)] + [(2, 2)],
    dtype=np.intp,
)
_Q17_MONO = [(a, b) for a in range(5) for b in range(5) if a + b <= 4] + [(4, 1), (1, 4)]
_Q17_COEF = np.linalg.inv(
    np.array(
        [[(o[0] / 2 - 1) ** a * (o[1] / 2 - 1) ** b for a, b in _Q17_MONO] for o in _Q17_OFFSETS]
    )
)  # N_i(ξ, η) = Σ_k m_k(ξ, η) C[k, i]


def _q17_functions(xi: FloatArray, eta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Values and local derivatives (..., 17) of the quartic serendipity functions."""
    m = np.stack([xi**a * eta**b for a, b in _Q17_MONO], axis=-1)
    mx = np.stack([a * xi ** max(a - 1, 0) * eta**b for a, b in _Q17_MONO], axis=-1)
    my = np.stack([b * xi**a * eta ** max(b - 1, 0) for a, b in _Q17_MONO], axis=-1)
    return m @ _Q17_COEF, mx @ _Q17_COEF, my @ _Q17_COEF


def _half_linear_map(
    X0: FloatArray, Xm: FloatArray, X1: FloatArray, x: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """ξ(x) piecewise linear on the two cells of a span (exact cell mid-points at ξ = ±½)."""
    left = x <= Xm
    xi = np.where(left, -1.0 + (x - X0) / (Xm - X0), (x - Xm) / (X1 - Xm))
    return xi, np.where(left, 1.0 / (Xm - X0), 1.0 / (X1 - Xm))


def q8_quartic(
    grid: StructuredGrid, location: Location, position: FloatArray, known: BoolArray
) -> Interactions:
    """Sub-region average with 17-node quartic serendipity on 2×2-cell patches (docs/recovery.md).

    Needs at least two cells in both directions; the sub-regions are those of
    :func:`q8_subregions` and are skipped when one of their 17 nodes is unknown (then the
    point falls back to its own cell).
    """
    n = position.shape[0]
    lx = grid.nodes[grid.lattice[0, :], 0]
    ly = grid.nodes[grid.lattice[:, 0], 1]
    fx, _, okx = _q8_axis_candidates(grid.nx, location.ex)
    fy, _, oky = _q8_axis_candidates(grid.ny, location.ey)
    F_x = np.column_stack([fx[:, 0], fx[:, 1], fx[:, 0], fx[:, 1]])
    F_y = np.column_stack([fy[:, 0], fy[:, 0], fy[:, 1], fy[:, 1]])
    ok = np.column_stack(
        [okx[:, 0] & oky[:, 0], okx[:, 1] & oky[:, 0], okx[:, 0] & oky[:, 1], okx[:, 1] & oky[:, 1]]
    )
    L, B = 2 * F_x, 2 * F_y  # (n, 4) lattice origin of each 2×2 patch
    ii = L[:, :, None] + _Q17_OFFSETS[None, None, :, 0]  # (n, 4, 17)
    jj = B[:, :, None] + _Q17_OFFSETS[None, None, :, 1]
    node = grid.lattice[jj, ii]
    ok = ok & np.all(known[node], axis=2)
    S = ok.sum(axis=1)
    weight = ok / np.maximum(S, 1)[:, None]  # (n, 4)
    xi, dxi = _half_linear_map(lx[L], lx[L + 2], lx[L + 4], position[:, 0:1])
    eta, deta = _half_linear_map(ly[B], ly[B + 2], ly[B + 4], position[:, 1:2])
    N, Nx, Ny = _q17_functions(xi, eta)  # (n, 4, 17)
    N = N * weight[:, :, None]
    dN = np.stack([Nx * (dxi * weight)[:, :, None], Ny * (deta * weight)[:, :, None]], axis=-1)
    own = q8_subregions(grid, location, position, np.zeros_like(known))  # own cell only
    fallback = (S == 0)[:, None]
    node_all = np.concatenate([node.reshape(n, 68), own.node], axis=1)
    N_all = np.concatenate([N.reshape(n, 68), own.N * fallback], axis=1)
    dN_all = np.concatenate([dN.reshape(n, 68, 2), own.dN * fallback[:, :, None]], axis=1)
    return Interactions(node_all, N_all, dN_all, location.cell)


def _inverse_quadratic_map(
    X0: FloatArray, Xm: FloatArray, X1: FloatArray, x: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """ξ(x) and dξ/dx of the 1-D quadratic (isoparametric) map through X0, Xm, X1 at -1, 0, 1.

    On uniform grids Xm is the mid-point and the map is linear; on graded grids the shared
    corner node of a 2-cell span is off-centre and the sub-region is isoparametric.
    """
    a = 0.5 * (X0 + X1) - Xm
    b = 0.5 * (X1 - X0)
    d = x - Xm
    # stable root of a ξ² + b ξ − d = 0 that lies in [-1, 1]
    xi = 2.0 * d / (b + np.sqrt(np.maximum(b * b + 4.0 * a * d, 0.0)))
    return xi, 1.0 / (b + 2.0 * a * xi)


@RECOVERIES.register("cmpm")
@dataclass(frozen=True)
class CompositeRecovery:
    """CMPM recovery: composite functions over neighbouring cells (docs/recovery.md).

    Parameters
    ----------
    layers : int
        Neighbour node layers per side for Q4 grids (C^n, default 1).
    variant : ``"lagrange"`` (default, docs/recovery.md) or ``"blend"`` (Q4, layers = 1).
    q8 : ``"serendipity8"`` (default: P17 §3.2 as read) or ``"quartic17"`` (docs/recovery.md, on
        grids with at least two cells in both directions; else serendipity8 is used).
    """

    layers: int = 1
    variant: str = "lagrange"
    q8: str = "serendipity8"
    name: str = "cmpm"

    def __post_init__(self) -> None:
        if isinstance(self.layers, bool) or not isinstance(self.layers, int) or self.layers < 0:
            raise CmpmInputError("cmpm layers", self.layers, "must be an integer >= 0")
        if self.variant not in VARIANTS:
            raise CmpmInputError(
                "cmpm variant", self.variant, f"must be one of {', '.join(VARIANTS)}"
            )
        if self.q8 not in Q8_FORMS:
            raise CmpmInputError("cmpm q8", self.q8, f"must be one of {', '.join(Q8_FORMS)}")
        if self.variant == "blend" and self.layers != 1:
            raise CmpmInputError("cmpm layers", self.layers, "the blend variant needs layers = 1")

    def strain(self, ctx: RecoveryContext) -> FloatArray:
        """Δε = B*(x_p) Δu* with this recovery's functions."""
        return interaction_strain(self, ctx)

    def interactions(
        self,
        grid: StructuredGrid,
        basis: Interactions,
        position: FloatArray,
        location: Location,
        known_nodes: BoolArray,
    ) -> Interactions:
        """Composite node sets, values and gradients at every point."""
        if grid.element.name == "q4":
            return q4_composite(grid, location, position, known_nodes, self.layers, self.variant)
        if self.q8 == "quartic17" and grid.nx >= 2 and grid.ny >= 2:
            return q8_quartic(grid, location, position, known_nodes)
        return q8_subregions(grid, location, position, known_nodes)
