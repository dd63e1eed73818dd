"""Structured background grid of Q4 or Q8 cells over a rectangle.

Numbering (docs/conventions.md)
-------------------
* Corner node ``(ix, iy)``, ``ix = 0..nx``, ``iy = 0..ny``: id ``iy*(nx+1) + ix``.
* Q8 only, after all corners: mid-side nodes of the horizontal edges
  ``(ix+½, iy)``: id ``n_corner + iy*nx + ix``; then those of the vertical edges
  ``(ix, iy+½)``: id ``n_corner + (ny+1)*nx + iy*(nx+1) + ix``.
* Cell ``(ex, ey)``: id ``ey*nx + ex``.
* DOFs of node ``i``: ``2*i`` (x or r) and ``2*i+1`` (y or z).

The grid is a tensor product of two sorted coordinate vectors, so cells are rectangles
(uniform by default, graded if the user passes coordinates).  The *node lattice* of shape
(2ny+1, 2nx+1) for Q8 or (ny+1, nx+1) for Q4 maps lattice positions to node ids (-1 at
Q8 cell centres); composite recoveries use it to find neighbouring nodes.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from .. import kernels
from .._types import BoolArray, FloatArray, IntArray
from ..errors import CmpmInputError, require_int
from ..limits import check_memory
from .elements import ReferenceElement, get_element


class PointsOutsideGridError(CmpmInputError):
    """Some points lie outside the grid."""

    def __init__(self, indices: IntArray, positions: FloatArray, bounds: tuple[float, ...]) -> None:
        shown = ", ".join(
            f"#{i} at ({x:.6g}, {y:.6g})"
            for i, (x, y) in zip(indices[:10], positions[:10], strict=True)
        )
        more = f" and {len(indices) - 10} more" if len(indices) > 10 else ""
        self.indices = indices
        super().__init__(
            "material point position",
            f"{len(indices)} point(s) outside the grid: {shown}{more}",
            "all points must lie in [{:.6g}, {:.6g}] x [{:.6g}, {:.6g}]".format(*bounds),
        )


@dataclass(frozen=True)
class Location:
    """Cell and local coordinates of a set of points.

    Attributes
    ----------
    cell : (n,) int array
        Cell id ``ey*nx + ex``.
    local : (n, 2) array
        Local coordinates (ξ, η) in [-1, 1]².
    nx : int
        Cells per grid row.
    ex, ey : (n,) int arrays
        Cell column and row, formed from ``cell`` when first asked for (the composite
        recovery and the surface markers ask; the standard path does not: 16 MB less at
        the peak of a 10⁶-point step).
    """

    cell: IntArray
    local: FloatArray
    nx: int

    @functools.cached_property
    def ex(self) -> IntArray:
        """(n,) cell column."""
        return self.cell % self.nx  # type: ignore[no-any-return]

    @functools.cached_property
    def ey(self) -> IntArray:
        """(n,) cell row."""
        return self.cell // self.nx  # type: ignore[no-any-return]


@dataclass(frozen=True)
class StructuredGrid:
    """A rectangular grid of ``nx × ny`` Q4 or Q8 cells.

    Build with :meth:`rectangle` (uniform) or :meth:`from_coordinates` (graded).

    Attributes
    ----------
    xs : (nx+1,) array
        Sorted x (or r) coordinates of the cell edges [m].
    ys : (ny+1,) array
        Sorted y (or z) coordinates of the cell edges [m].
    element : ReferenceElement
        The cell type.
    """

    xs: FloatArray
    ys: FloatArray
    element: ReferenceElement
    nodes: FloatArray = field(init=False, repr=False)
    cells: IntArray = field(init=False, repr=False)
    lattice: IntArray = field(init=False, repr=False)
    node_lattice: IntArray = field(init=False, repr=False)
    cache: dict[str, object] = field(init=False, repr=False, compare=False, default_factory=dict)

    # -- construction -------------------------------------------------------------------
    @classmethod
    def rectangle(
        cls,
        x0: float,
        x1: float,
        y0: float,
        y1: float,
        nx: int,
        ny: int,
        element: str = "q4",
    ) -> StructuredGrid:
        """Uniform grid over [x0, x1] × [y0, y1] with nx × ny cells of type ``element``."""
        nx = require_int("cells in x (nx)", nx, 1)
        ny = require_int("cells in y (ny)", ny, 1)
        # 2×2 points per cell is the least a run uses: refuse what cannot fit before allocating
        check_memory(
            4 * nx * ny, (nx + 1) * (ny + 1), "grid cells", (nx, ny), "use fewer cells",
            str(element),
        )  # fmt: skip
        for name, a, b in (("x", x0, x1), ("y", y0, y1)):
            if not (np.isfinite(a) and np.isfinite(b) and b > a):
                raise CmpmInputError(
                    f"grid {name} extent", (a, b), f"need finite {name}0 < {name}1"
                )
        return cls(np.linspace(x0, x1, nx + 1), np.linspace(y0, y1, ny + 1), get_element(element))

    @classmethod
    def from_coordinates(
        cls, xs: FloatArray, ys: FloatArray, element: str = "q4"
    ) -> StructuredGrid:
        """Grid from strictly increasing edge coordinates (at least two per direction)."""
        xs = np.asarray(xs, float)
        ys = np.asarray(ys, float)
        for name, c in (("xs", xs), ("ys", ys)):
            if c.ndim != 1 or c.size < 2 or not np.all(np.isfinite(c)) or np.any(np.diff(c) <= 0):
                raise CmpmInputError(
                    f"grid {name}", c.tolist()[:5], "must be >= 2 strictly increasing numbers"
                )
        return cls(xs, ys, get_element(element))

    def __post_init__(self) -> None:
        nx, ny = self.nx, self.ny
        if self.element.name == "q4":
            lat = np.arange((ny + 1) * (nx + 1)).reshape(ny + 1, nx + 1)
            lx, ly = self.xs, self.ys
            step = 1
        else:
            lat = -np.ones((2 * ny + 1, 2 * nx + 1), dtype=np.intp)
            nc = (nx + 1) * (ny + 1)
            lat[0::2, 0::2] = np.arange(nc).reshape(ny + 1, nx + 1)
            nh = (ny + 1) * nx
            lat[0::2, 1::2] = nc + np.arange(nh).reshape(ny + 1, nx)
            lat[1::2, 0::2] = nc + nh + np.arange(ny * (nx + 1)).reshape(ny, nx + 1)
            lx = _with_midpoints(self.xs)
            ly = _with_midpoints(self.ys)
            step = 2
        lat = lat.astype(np.intp)
        n_node = int(lat.max()) + 1
        node_lattice = np.empty((n_node, 2), dtype=np.intp)
        jj, ii = np.nonzero(lat >= 0)
        node_lattice[lat[jj, ii]] = np.column_stack([ii, jj])
        nodes = np.column_stack([lx[node_lattice[:, 0]], ly[node_lattice[:, 1]]])
        # cell connectivity from the lattice offsets of the element's local nodes
        EX, EY = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
        ex, ey = EX.ravel(), EY.ravel()
        off = ((self.element.local_nodes + 1.0) / 2.0 * step).astype(np.intp)  # (n_en, 2)
        ci = step * ex[:, None] + off[None, :, 0]
        cj = step * ey[:, None] + off[None, :, 1]
        cells = lat[cj, ci]
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "cells", cells)
        object.__setattr__(self, "lattice", lat)
        object.__setattr__(self, "node_lattice", node_lattice)

    # -- sizes ----------------------------------------------------------------------------
    @property
    def nx(self) -> int:
        """Cells in x."""
        return int(self.xs.size - 1)

    @property
    def ny(self) -> int:
        """Cells in y."""
        return int(self.ys.size - 1)

    @property
    def n_cells(self) -> int:
        """Number of cells."""
        return self.nx * self.ny

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return int(self.nodes.shape[0])

    @property
    def n_dofs(self) -> int:
        """Number of DOFs (2 per node)."""
        return 2 * self.n_nodes

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1)."""
        return float(self.xs[0]), float(self.xs[-1]), float(self.ys[0]), float(self.ys[-1])

    def cells_within(self, nodes: BoolArray) -> BoolArray:
        """(n_cell,) bool: the cells all of whose nodes are marked in ``nodes`` (n_node,).

        Column by column (numpy's row-wise ``all`` over 4-8 columns took twice as long:
        8 ms against 4 ms for 2.5·10⁵ cells)."""
        nodes = np.asarray(nodes, dtype=bool)
        inside = nodes[self.cells[:, 0]]
        for a in range(1, self.cells.shape[1]):
            inside &= nodes[self.cells[:, a]]
        return inside

    def cell_size(self, cell: IntArray) -> FloatArray:
        """(n, 2) cell sizes (h_x, h_y) of the given cells."""
        cell = np.asarray(cell, dtype=np.intp)
        ex, ey = cell % self.nx, cell // self.nx
        return np.column_stack([np.diff(self.xs)[ex], np.diff(self.ys)[ey]])

    # -- point location -------------------------------------------------------------------
    def locate(self, x: FloatArray, tol: float = 1e-10) -> Location:
        """Cell id and local coordinates of each point.

        Parameters
        ----------
        x : (n, 2) array
            Positions [m].
        tol : float
            Relative tolerance on the grid extent; points this close outside the grid are
            taken as on its boundary (round-off of updated positions).

        Raises
        ------
        PointsOutsideGridError
            Listing how many points are outside and which.
        """
        x = np.asarray(x, dtype=float).reshape(-1, 2)
        x0, x1, y0, y1 = self.bounds
        ax, ay = tol * (x1 - x0), tol * (y1 - y0)
        box = np.array([x0 - ax, x1 + ax, y0 - ay, y1 + ay])
        nb = kernels.compiled()
        if nb is not None:  # the outside check in the same pass (numpy's: 10 ms at 10⁶)
            n = x.shape[0]  # the outputs from numpy (huge pages: see cmpm._compiled)
            cell, local = np.empty(n, dtype=np.intp), np.empty((n, 2))
            if nb.locate(self.xs, self.ys, np.ascontiguousarray(x), box, cell, local) == 0:
                return Location(cell, local, self.nx)
        # a NaN fails every comparison, an infinity one of them: both count as outside
        # (no separate isfinite pass: its row-wise all() cost 50 ms at 10⁶ points)
        outside = ~(
            (x[:, 0] >= box[0]) & (x[:, 0] <= box[1]) & (x[:, 1] >= box[2]) & (x[:, 1] <= box[3])
        )
        if outside.any():
            idx = np.flatnonzero(outside)
            raise PointsOutsideGridError(idx, x[idx], self.bounds)
        ex = np.clip(np.searchsorted(self.xs, x[:, 0], side="right") - 1, 0, self.nx - 1)
        ey = np.clip(np.searchsorted(self.ys, x[:, 1], side="right") - 1, 0, self.ny - 1)
        return Location(ey * self.nx + ex, self.local_coordinates(x, ex, ey), self.nx)

    def local_coordinates(self, x: FloatArray, ex: IntArray, ey: IntArray) -> FloatArray:
        """(n, 2) local coordinates of points ``x`` in cells (ex, ey); may lie outside [-1,1]."""
        xc = 0.5 * (self.xs[ex] + self.xs[ex + 1])
        yc = 0.5 * (self.ys[ey] + self.ys[ey + 1])
        hx = self.xs[ex + 1] - self.xs[ex]
        hy = self.ys[ey + 1] - self.ys[ey]
        return np.column_stack([2.0 * (x[:, 0] - xc) / hx, 2.0 * (x[:, 1] - yc) / hy])

    def cell_centres(self) -> FloatArray:
        """(n_cells, 2) cell-centre coordinates."""
        xc = 0.5 * (self.xs[:-1] + self.xs[1:])
        yc = 0.5 * (self.ys[:-1] + self.ys[1:])
        X, Y = np.meshgrid(xc, yc, indexing="xy")
        return np.column_stack([X.ravel(), Y.ravel()])

    # -- neighbourhoods -------------------------------------------------------------------
    def cell_neighbours(self, cell: int, layers: int = 1) -> IntArray:
        """Cells within ``layers`` rows/columns of ``cell`` (including itself), sorted."""
        ex, ey = cell % self.nx, cell // self.nx
        ix = np.arange(max(ex - layers, 0), min(ex + layers, self.nx - 1) + 1)
        iy = np.arange(max(ey - layers, 0), min(ey + layers, self.ny - 1) + 1)
        return np.sort((iy[:, None] * self.nx + ix[None, :]).ravel())

    def node_neighbours(self, cell: int, layers: int = 1) -> IntArray:
        """Nodes of the cells within ``layers`` of ``cell``, sorted and unique."""
        return np.unique(self.cells[self.cell_neighbours(cell, layers)])

    def nodes_on(self, side: str) -> IntArray:
        """Node ids on a grid side: ``left``, ``right``, ``bottom`` or ``top``."""
        sides = {
            "left": self.lattice[:, 0],
            "right": self.lattice[:, -1],
            "bottom": self.lattice[0, :],
            "top": self.lattice[-1, :],
        }
        if side not in sides:
            raise CmpmInputError("side", side, "must be one of left, right, bottom, top")
        ids = sides[side]
        return np.asarray(ids[ids >= 0], dtype=np.intp)

    def cell_mask_to_node_mask(self, cell_mask: BoolArray) -> BoolArray:
        """(n_nodes,) True for nodes of any cell where ``cell_mask`` is True."""
        mask = np.zeros(self.n_nodes, dtype=bool)
        mask[self.cells[np.asarray(cell_mask, dtype=bool)].ravel()] = True
        return mask


def _with_midpoints(c: FloatArray) -> FloatArray:
    out = np.empty(2 * c.size - 1)
    out[0::2] = c
    out[1::2] = 0.5 * (c[:-1] + c[1:])
    return out


__all__ = ["Location", "PointsOutsideGridError", "StructuredGrid"]
