"""Fast CSV rows: the bytes of ``csv.writer`` with floats as ``f"{v:.12g}"`` and integers
as ``str(v)``, formatted by compiled kernels (numba) instead of a Python call per value.

Each float is split into a 12-digit integer mantissa and a decimal exponent by float
arithmetic; where that arithmetic cannot decide the rounding (within 1e-3 of a half unit
of the 12th digit, about 0.2 % of random values), and for non-finite values and
magnitudes beyond 1e±290, Python formats the value itself (zeros are written "0" or "-0"
by their sign bit, as Python does), so the bytes are exactly
those of the reference writer (tested on random and edge values).  Without numba,
:func:`format_rows` is the reference writer itself.  Tables are formatted
:data:`CHUNK_ROWS` rows at a time (:func:`row_chunks`), so writing one holds a piece.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from . import kernels


def reference_rows(columns: Sequence[Any]) -> bytes:
    """CSV rows through ``csv.writer`` (the reference; one Python call per value)."""
    cols = [np.asarray(c) for c in columns]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    fmt = [(lambda v: f"{v:.12g}") if c.dtype.kind == "f" else str for c in cols]
    for i in range(len(cols[0]) if cols else 0):
        w.writerow([f(c[i]) for f, c in zip(fmt, cols, strict=True)])
    return buf.getvalue().encode("utf-8")


#: rows formatted at a time: the kernels' arrays of a chunk (~40 MB for 18 columns) instead
#: of the whole table's (~0.6 GB at 10⁶ points, on top of the run's own peak)
CHUNK_ROWS = 1 << 16


def format_rows(columns: Sequence[Any]) -> bytes:
    """The CSV rows (no header, each ending in ``\\n``) of equal-length columns: floats as
    ``f"{v:.12g}"``, integers and booleans as ``str``; other kinds (text) take the
    reference writer.  All of it at once: :func:`row_chunks` for a file."""
    return b"".join(row_chunks(columns))


def row_chunks(columns: Sequence[Any], rows: int = CHUNK_ROWS) -> Iterator[bytes | memoryview]:
    """:func:`format_rows` in consecutive pieces of ``rows`` rows (their bytes joined are
    the whole text), so that writing a large table holds one piece at a time."""
    cols = [np.asarray(c) for c in columns]
    n = len(cols[0]) if cols else 0
    for s in range(0, n, rows):
        yield _rows([c[s : s + rows] for c in cols])


def _rows(cols: list[np.ndarray]) -> bytes | memoryview:
    """The rows of one piece of at least one row (see :func:`format_rows`)."""
    nb = kernels.compiled()
    if nb is None or any(c.dtype.kind not in "fiub" for c in cols):
        return reference_rows(cols)
    c, n = len(cols), len(cols[0])
    # booleans go as text ("True"/"False", like str) through the Python-text slots
    is_bool = np.array([col.dtype.kind == "b" for col in cols])
    is_float = np.array([col.dtype.kind == "f" for col in cols])
    # by rows (n, c): the kernels read a row's fields side by side (~15 % faster)
    F = np.zeros((n, c))
    for k, col in enumerate(cols):
        if is_float[k]:
            F[:, k] = col
    # M: the 12-digit mantissa of a float, an integer's value, or (where ok is False) the
    # index of Python's text for the value in ``extra``
    M, X, ok = nb.g12_parts(F, is_float)
    for k, col in enumerate(cols):
        if not is_float[k] and not is_bool[k]:
            M[:, k] = col
            ok[:, k] = True
    rr, kk = np.nonzero(~ok)
    texts = [
        str(bool(cols[k][r])).encode() if is_bool[k] else f"{F[r, k]:.12g}".encode()
        for r, k in zip(rr.tolist(), kk.tolist(), strict=True)
    ]
    lens = np.array([len(t) for t in texts], dtype=np.int64)
    M[rr, kk] = np.arange(len(texts))
    extra = np.frombuffer(b"".join(texts), dtype=np.uint8) if texts else np.zeros(0, np.uint8)
    off = np.cumsum(lens) - lens
    out = nb.csv_rows(is_float, F, M, X, ok, extra, off, lens)
    return memoryview(out)  # type: ignore[return-value]
