"""VTK XML unstructured-grid files (``.vtu``) with raw binary appended data.

Written directly from numpy arrays (no per-value formatting, no external package): the
XML header lists the arrays with their byte offsets into one ``<AppendedData
encoding="raw">`` block, each array preceded by its byte count as UInt64
(``header_type="UInt64"``), little-endian.  ParaView, VTK and meshio read it.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ._types import FloatArray, IntArray
from .io import write_atomic

#: VTK cell type ids
VTK_VERTEX, VTK_QUAD, VTK_QUADRATIC_QUAD = 1, 9, 23
_TYPES = {"f8": "Float64", "i8": "Int64", "u1": "UInt8"}


def vtu_chunks(
    points: FloatArray,
    cells: IntArray | None,
    cell_type: int,
    point_data: Mapping[str, FloatArray],
) -> list[bytes | memoryview]:
    """The bytes of a ``.vtu`` file, as chunks to write in order.

    Parameters
    ----------
    points : (n, 2) or (n, 3) coordinates [m] (z = 0 when 2-D).
    cells : (n_cells, k) node ids, or None for one vertex cell per point.
    cell_type : VTK cell type of every cell (:data:`VTK_VERTEX`, :data:`VTK_QUAD`, ...).
    point_data : name → (n,) or (n, c) values per point (stored as Float64).
    """
    pts = np.asarray(points, dtype="<f8")
    n = pts.shape[0]
    if pts.shape[1] == 2:
        pts = np.column_stack([pts, np.zeros(n)])
    if cells is None:
        conn = np.arange(n, dtype="<i8")
        offsets = np.arange(1, n + 1, dtype="<i8")
    else:
        cells = np.asarray(cells, dtype="<i8")
        conn = cells.ravel()
        offsets = np.arange(1, cells.shape[0] + 1, dtype="<i8") * cells.shape[1]
    n_cells = offsets.size
    types = np.full(n_cells, cell_type, dtype="u1")
    arrays: list[tuple[str, str, int, np.ndarray]] = []  # (section, name, components, data)
    arrays.append(("Points", "Points", 3, np.ascontiguousarray(pts, dtype="<f8")))
    arrays += [("Cells", "connectivity", 1, conn), ("Cells", "offsets", 1, offsets),
               ("Cells", "types", 1, types)]  # fmt: skip
    for name, v in point_data.items():
        a = np.asarray(v, dtype="<f8")
        comps = 1 if a.ndim == 1 else int(a.shape[1])
        arrays.append(("PointData", name, comps, np.ascontiguousarray(a)))
    head = [
        '<?xml version="1.0"?>',
        '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" '
        'header_type="UInt64">',
        "<UnstructuredGrid>",
        f'<Piece NumberOfPoints="{n}" NumberOfCells="{n_cells}">',
    ]
    offset = 0
    for section in ("Points", "Cells", "PointData"):
        head.append(f"<{section}>")
        for sec, name, comps, a in arrays:
            if sec != section:
                continue
            kind = _TYPES[a.dtype.str.lstrip("<|=")]
            # a scalar field leaves NumberOfComponents to its default (1), so readers
            # give (n,) arrays back
            nc = f' NumberOfComponents="{comps}"' if a.ndim == 2 else ""
            head.append(
                f"<DataArray type={quoteattr(kind)} Name={quoteattr(name)}{nc} "
                f'format="appended" offset="{offset}"/>'
            )
            offset += 8 + a.nbytes
        head.append(f"</{section}>")
    head += ["</Piece>", "</UnstructuredGrid>", '<AppendedData encoding="raw">', "_"]
    chunks: list[bytes | memoryview] = ["\n".join(head).encode("ascii")]
    for *_, a in arrays:
        chunks.append(np.array([a.nbytes], dtype="<u8").tobytes())
        chunks.append(memoryview(a).cast("B"))  # type: ignore[arg-type]
    chunks.append(b"\n</AppendedData>\n</VTKFile>\n")
    return chunks


def write_vtu(
    path: str | os.PathLike[str],
    points: FloatArray,
    cells: IntArray | None,
    cell_type: int,
    point_data: Mapping[str, FloatArray],
) -> Path:
    """Write a ``.vtu`` atomically (see :func:`vtu_chunks`)."""
    return write_atomic(path, vtu_chunks(points, cells, cell_type, point_data))
