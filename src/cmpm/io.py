"""Atomic output: every file is written to a temporary name, then renamed into place.

A crashed run therefore never leaves a truncated file that looks complete; the
``summary.json`` of a run is written last and marks it as finished.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import os
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .textfmt import row_chunks


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()


def write_atomic(
    path: str | os.PathLike[str], data: str | bytes | memoryview | Iterable[bytes | memoryview]
) -> Path:
    """Write ``data`` (text, bytes, or byte chunks written in order as they come: a
    generator is not held whole) to ``path`` through a temporary file in the same folder
    and rename; the temporary file goes if anything fails, a chunk's making too."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp makes 0600; results follow the umask
        if not isinstance(data, str):
            chunks = [data] if isinstance(data, bytes | memoryview) else data
            with os.fdopen(fd, "wb") as fb:
                for chunk in chunks:
                    fb.write(chunk)
                fb.flush()
                os.fsync(fb.fileno())
        else:
            with os.fdopen(fd, "w", encoding="utf-8", newline="") as ft:
                ft.write(data)
                ft.flush()
                os.fsync(ft.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_csv(path: str | os.PathLike[str], header: Sequence[str], columns: Sequence[Any]) -> Path:
    """Write equal-length columns as CSV (floats with 12 significant digits, ``%.12g``),
    atomically; numeric columns are formatted by :func:`cmpm.textfmt.format_rows`."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(header)
    return write_atomic(path, itertools.chain([buf.getvalue().encode("utf-8")],
                                              row_chunks(columns)))  # fmt: skip


def write_json(path: str | os.PathLike[str], obj: Any) -> Path:
    """Write ``obj`` as indented JSON, atomically."""
    return write_atomic(path, json.dumps(obj, indent=2, sort_keys=False, default=_default) + "\n")


def _default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")
