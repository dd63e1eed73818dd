"""The per-point block scatter shared by the compiled stiffness kernels (:mod:`cmpm.kernels`)."""

from __future__ import annotations

from numba import njit  # type: ignore[import-not-found]

from ._types import FloatArray, IntArray


@njit(cache=True)
def add_cell_block(
    data: FloatArray, block: IntArray, stride: IntArray, B: FloatArray, DB: FloatArray, w: float
) -> None:
    """data += Bᵀ (D B) w for one point, B and DB (r, m) (r = 4 strain rows, or the 5
    gradient rows of the finite-strain operator), at its cell's block of
    ``assembly.CellPattern`` (the cell's ``block`` (k²,) and ``stride`` (k,)): entry
    (2a+i, 2b+j) at block[a k + b] + i stride[a] + j."""
    m, nr = B.shape[1], B.shape[0]
    k = stride.size
    for r in range(m):
        a, i = r // 2, r % 2
        for c in range(m):
            s = 0.0
            for v in range(nr):
                s += B[v, r] * DB[v, c]
            data[block[a * k + c // 2] + i * stride[a] + c % 2] += s * w
