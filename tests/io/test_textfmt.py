"""The fast CSV rows are byte for byte those of csv.writer with %.12g floats."""

import numpy as np
import pytest

from cmpm import kernels
from cmpm.textfmt import format_rows, reference_rows

EDGES = [0.0, -0.0, 1.0, -1.0, 0.1, 1e-5, 1e-4, 9.99999999999e-5, 9.99999999999e11,
         999999999999.5, 1e12, 123456789012.0, 1e100, -1e-100, 5e-324, 2.2e-308,
         1.7976931348623157e308, np.inf, -np.inf, np.nan, 0.5, 2.5, 1e16, 1e-290, 1e290,
         12345678901234567.0, -1e-5, -123.0, 0.000123456789012345, 100.0, 1e11, 99.5]  # fmt: skip


def _columns(n, seed):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=n) * 10.0 ** rng.integers(-30, 30, n)
    rounded = np.concatenate([np.round(v, 3), EDGES])  # many exact zeros and short numbers
    v = np.concatenate([v, EDGES])
    ints = rng.integers(-(10**15), 10**15, v.size)
    ints[:4] = [0, -1, 9, 10]
    zeros = np.where(rng.random(v.size) < 0.5, 0.0, -0.0)  # written by the kernel, sign too
    return [v, ints, rounded, v > 0, ints.astype(np.int32) % 7, zeros]


@pytest.mark.skipif(not kernels.numba_available(), reason="numba not installed")
def test_rows_equal_the_reference_writer():
    """The compiled rows against csv.writer (the numpy backend is csv.writer itself)."""
    cols = _columns(20_000, seed=1)
    with kernels.use("numba"):
        assert bytes(format_rows(cols)) == reference_rows(cols)
        assert bytes(format_rows([c[:0] for c in cols])) == b""


def test_text_columns_take_the_reference_writer():
    cols = [np.array(["a", 'b,"c"', "d"]), np.array([1.5, 2.0, 1e-7])]
    assert bytes(format_rows(cols)) == b'a,1.5\n"b,""c""",2\nd,1e-07\n' == reference_rows(cols)
