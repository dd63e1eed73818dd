"""Fast CSV rows: the bytes of ``csv.writer`` with floats as ``f"{v:.12g}"`` and integers
as ``str(v)``, formatted by compiled kernels (numba) instead of a Python call per value.

Each float is split into a 12-digit integer mantissa and a decimal exponent by float
arithmetic; where that arithmetic cannot decide the rounding (within 1e-3 of a half unit
of the 12th digit, about 0.2 % of random values), and for zeros' signs, non-finite values
and magnitudes beyond 1e±290, Python formats the value itself, so the bytes are exactly
those of the reference writer (tested on random and edge values).  Without numba,
:func:`format_rows` is the reference writer itself.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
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


def format_rows(columns: Sequence[Any]) -> bytes | memoryview:
    """The CSV rows (no header, each ending in ``\\n``) of equal-length columns: floats as
    ``f"{v:.12g}"``, integers and booleans as ``str``; other kinds (text) take the
    reference writer."""
    cols = [np.asarray(c) for c in columns]
    nb = kernels.compiled()
    if nb is None or not cols or any(c.dtype.kind not in "fiub" for c in cols):
        return reference_rows(cols)
    n = len(cols[0])
    if n == 0:
        return b""
    c = len(cols)
    # booleans go as text ("True"/"False", like str) through the Python-text slots
    is_bool = np.array([col.dtype.kind == "b" for col in cols])
    is_float = np.array([col.dtype.kind == "f" for col in cols])
    F = np.zeros((c, n))
    for k, col in enumerate(cols):
        if is_float[k]:
            F[k] = col
    # M: the 12-digit mantissa of a float, an integer's value, or (where ok is False) the
    # index of Python's text for the value in ``extra``
    M, X, ok = nb.g12_parts(F, is_float)
    for k, col in enumerate(cols):
        if not is_float[k] and not is_bool[k]:
            M[k] = col
            ok[k] = True
    kk, rr = np.nonzero(~ok)
    texts = [
        str(bool(cols[k][r])).encode() if is_bool[k] else f"{F[k, r]:.12g}".encode()
        for k, r in zip(kk.tolist(), rr.tolist(), strict=True)
    ]
    lens = np.array([len(t) for t in texts], dtype=np.int64)
    M[kk, rr] = np.arange(len(texts))
    extra = np.frombuffer(b"".join(texts), dtype=np.uint8) if texts else np.zeros(0, np.uint8)
    off = np.cumsum(lens) - lens
    out = nb.csv_rows(is_float, F, M, X, ok, extra, off, lens)
    return memoryview(out)  # type: ignore[return-value]
