"""The per-point block scatter shared by the compiled stiffness kernels (:mod:`cmpm.kernels`)."""

from __future__ import annotations

from numba import njit  # type: ignore[import-not-found]

from ._types import FloatArray, IntArray


@njit(cache=True)
def add_block(data: FloatArray, row: IntArray, B: FloatArray, DB: FloatArray, w: float) -> None:
    """data[row] += Bᵀ (D B) w for one point, B and DB (r, m) (r = 4 strain rows, or the 5
    gradient rows of the finite-strain operator), row the (m²,) CSR slots."""
    m, nr = B.shape[1], B.shape[0]
    for r in range(m):
        for c in range(m):
            s = 0.0
            for i in range(nr):
                s += B[i, r] * DB[i, c]
            data[row[r * m + c]] += s * w
