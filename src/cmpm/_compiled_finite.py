"""numba kernel of the finite-strain tangent (see :mod:`cmpm.kernels`).

The numpy reference is ``FiniteIncrementSystem.tangent`` with
:func:`cmpm.finite.gradient_operator`, :func:`~cmpm.finite.log_strain_derivative`,
:func:`~cmpm.finite.spatial_tangent` and the cell scatter of
:func:`cmpm.assembly.block_stiffness`; this kernel forms the same per-point block
Gᵀ a G V0 in place and adds it straight into the CSR data (standard basis, the same
functions for test and trial, no F-bar).
"""

from __future__ import annotations

import numpy as np
from numba import njit  # type: ignore[import-not-found]

from ._compiled_blocks import add_cell_block
from ._types import FloatArray, IntArray

# the gradient pairs (i, j) of the 5 slots and the Voigt slot of each
_PI = np.array([0, 0, 1, 1, 2])
_PJ = np.array([0, 1, 0, 1, 2])
_SYM = np.array([0, 3, 3, 1, 2])


@njit(cache=True)
def _log_dd(l1: float, l2: float) -> float:
    """(ln l1 − ln l2) / (l1 − l2), l1 ≥ l2 > 0 (:func:`cmpm.finite._log_divided_difference`)."""
    s = l1 + l2
    t = (l1 - l2) / s
    if t < 1e-4:
        return (2.0 / s) * (1.0 + t * t / 3.0)
    return 2.0 * np.arctanh(t) / (t * s)


@njit(cache=True, inline="always")
def _log_derivative(b: FloatArray, M: FloatArray) -> None:
    """M (4, 5) = ∂(½ ln b)/∂l of one b (4,) (:func:`cmpm.finite.log_strain_derivative`)."""
    a, bb, c = b[0], b[1], b[3]
    mean, half = 0.5 * (a + bb), 0.5 * (a - bb)
    rad = np.hypot(half, c)
    th = 0.5 * np.arctan2(c, half)
    cs, sn = np.cos(th), np.sin(th)
    l1, l2 = mean + rad, mean - rad
    f12 = _log_dd(l1, l2)
    bm = np.empty((2, 2))
    bm[0, 0], bm[1, 1], bm[0, 1], bm[1, 0] = a, bb, c, c
    n1 = (cs, sn)
    n2 = (-sn, cs)
    db = np.empty((2, 2))
    for col in range(5):
        for r in range(4):
            M[r, col] = 0.0
    for col in range(4):
        k, m = _PI[col], _PJ[col]
        for i in range(2):
            for j in range(2):
                db[i, j] = 0.0
        for j in range(2):
            db[k, j] += bm[m, j]
            db[j, k] += bm[j, m]
        x11 = x22 = x12 = 0.0
        for i in range(2):
            for j in range(2):
                x11 += n1[i] * db[i, j] * n1[j]
                x22 += n2[i] * db[i, j] * n2[j]
                x12 += n1[i] * db[i, j] * n2[j]
        d1, d2, off = x11 / l1, x22 / l2, f12 * x12
        M[0, col] = 0.5 * (d1 * cs * cs + d2 * sn * sn - 2.0 * off * cs * sn)
        M[1, col] = 0.5 * (d1 * sn * sn + d2 * cs * cs + 2.0 * off * cs * sn)
        M[3, col] = (d1 - d2) * cs * sn + off * (cs * cs - sn * sn)
    M[2, 4] = 1.0


@njit(cache=True)
def finite_cell_stiffness(
    cell: IntArray,
    N: FloatArray,
    dN: FloatArray,
    x: FloatArray,
    dF: FloatArray,
    b_trial: FloatArray,
    tau: FloatArray,
    D: FloatArray,
    V0: FloatArray,
    block: IntArray,
    stride: IntArray,
    data: FloatArray,
    axisym: bool,
) -> FloatArray:
    """CSR data of K = Σ_p G_pᵀ a_p G_p V0_p, added to ``data`` (nnz,) (zeros from the
    caller: numpy's huge pages, see :mod:`cmpm._compiled`), for points whose k functions
    are their cell's nodes in cell order (``block[c]``, ``stride[c]`` place cell c's
    block: ``assembly.CellPattern``); D is (1, 4, 4) shared or (n, 4, 4) per point."""
    n, k = N.shape
    m = 2 * k
    G = np.zeros((5, m))
    aG = np.empty((5, m))
    M = np.empty((4, 5))
    a = np.empty((5, 5))
    full = np.zeros((3, 3))
    shared = D.shape[0] == 1
    for p in range(n):
        f11, f12, f21, f22, f33 = dF[p, 0], dF[p, 1], dF[p, 2], dF[p, 3], dF[p, 4]
        det = f11 * f22 - f12 * f21
        i11, i12, i21, i22 = f22 / det, -f12 / det, -f21 / det, f11 / det
        for r in range(5):
            for c in range(m):
                G[r, c] = 0.0
        for q in range(k):
            gx = dN[p, q, 0] * i11 + dN[p, q, 1] * i21
            gy = dN[p, q, 0] * i12 + dN[p, q, 1] * i22
            G[0, 2 * q] = gx
            G[1, 2 * q] = gy
            G[2, 2 * q + 1] = gx
            G[3, 2 * q + 1] = gy
            if axisym:
                G[4, 2 * q] = N[p, q] / (x[p, 0] * f33)
        _log_derivative(b_trial[p], M)
        dp = 0 if shared else p
        full[0, 0], full[1, 1], full[2, 2] = tau[p, 0], tau[p, 1], tau[p, 2]
        full[0, 1] = full[1, 0] = tau[p, 3]
        for r in range(5):
            sr = _SYM[r]
            for c in range(5):
                s = 0.0
                for v in range(4):
                    s += D[dp, sr, v] * M[v, c]
                if _PJ[r] == _PI[c]:
                    s -= full[_PI[r], _PJ[c]]
                a[r, c] = s
        for r in range(5):
            for c in range(m):
                s = 0.0
                for v in range(5):
                    s += a[r, v] * G[v, c]
                aG[r, c] = s
        add_cell_block(data, block[cell[p]], stride[cell[p]], G, aG, V0[p])
    return data


@njit(cache=True)
def finite_internal_force(
    node: IntArray,
    N: FloatArray,
    dN: FloatArray,
    x: FloatArray,
    dF: FloatArray,
    tau: FloatArray,
    V0: FloatArray,
    n_nodes: int,
    axisym: bool,
) -> FloatArray:
    """f_int (n_nodes, 2) = Σ_p G_pᵀ τ_p V0_p, the test gradients pushed to x_{n+1} by the
    point's ΔF (``FiniteIncrementSystem.evaluate``)."""
    n, k = N.shape
    f = np.zeros((n_nodes, 2))
    for p in range(n):
        f11, f12, f21, f22, f33 = dF[p, 0], dF[p, 1], dF[p, 2], dF[p, 3], dF[p, 4]
        det = f11 * f22 - f12 * f21
        i11, i12, i21, i22 = f22 / det, -f12 / det, -f21 / det, f11 / det
        t11, t22, t33, t12 = tau[p, 0], tau[p, 1], tau[p, 2], tau[p, 3]
        w = V0[p]
        for q in range(k):
            gx = dN[p, q, 0] * i11 + dN[p, q, 1] * i21
            gy = dN[p, q, 0] * i12 + dN[p, q, 1] * i22
            fx = t11 * gx + t12 * gy
            if axisym:
                fx += t33 * N[p, q] / (x[p, 0] * f33)
            j = node[p, q]
            f[j, 0] += fx * w
            f[j, 1] += (t12 * gx + t22 * gy) * w
    return f
