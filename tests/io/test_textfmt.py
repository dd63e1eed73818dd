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


@pytest.mark.skipif(not kernels.numba_available(), reason="numba not installed")
def test_decades_and_binades_equal_the_reference_writer():
    """Powers of ten and the doubles either side of them, and the bottom, top and random
    values of every binade over the range the kernel formats: its decimal exponent comes
    from the binary one, one below the true exponent in part of each binade, and is
    corrected once; these are where that correction is taken or not."""
    k = np.arange(-289, 290)
    p10 = 10.0**k
    p2 = 2.0 ** np.arange(-960, 960)
    rng = np.random.default_rng(4)
    tops = np.nextafter(2.0 * p2, 0.0)
    inside = p2 * rng.uniform(1.0, 2.0, p2.size)
    v = np.concatenate([p10, np.nextafter(p10, 0.0), np.nextafter(p10, np.inf), p2, tops, inside])
    cols = [v, -v[::-1]]
    with kernels.use("numba"):
        assert bytes(format_rows(cols)) == reference_rows(cols)


def test_text_columns_take_the_reference_writer():
    cols = [np.array(["a", 'b,"c"', "d"]), np.array([1.5, 2.0, 1e-7])]
    assert bytes(format_rows(cols)) == b'a,1.5\n"b,""c""",2\nd,1e-07\n' == reference_rows(cols)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_rows_in_pieces_join_to_the_whole_table(backend):
    """``row_chunks`` (what ``write_csv`` writes, a piece at a time) joins to the rows of
    the reference writer, for pieces that do not divide the table too."""
    from cmpm.textfmt import row_chunks

    if backend == "numba" and not kernels.numba_available():
        pytest.skip("numba not installed")
    cols = _columns(500, seed=2)
    with kernels.use(backend):
        pieces = [bytes(p) for p in row_chunks(cols, rows=37)]
    assert len(pieces) == -(-len(cols[0]) // 37)
    assert b"".join(pieces) == reference_rows(cols)


def test_a_write_that_fails_midway_leaves_the_old_file_and_no_temporary(tmp_path):
    """``write_atomic`` of chunks that fail while they are made: the earlier file stays
    as it was and the temporary file goes."""
    from cmpm.io import write_atomic, write_csv

    path = tmp_path / "points.csv"
    write_csv(path, ["a"], [np.arange(3.0)])
    before = path.read_bytes()

    def chunks():
        yield b"a\n"
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError, match="disk on fire"):
        write_atomic(path, chunks())
    assert path.read_bytes() == before == b"a\n0\n1\n2\n"
    assert [p.name for p in tmp_path.iterdir()] == ["points.csv"]
