"""External loads: nodal forces, gravity on the point masses, tractions on material surfaces.

All loads are *increments per step* (scaled by ``Problem.scale``).  Tractions act on marker
points placed on a material surface (at the Gauss points of the loaded boundary segments,
so the initial nodal forces are the consistent ones ∫ N_a t dS, × r per radian in
axisymmetry); the markers move with the material like those of
:class:`~cmpm.constraints.SurfaceDisplacement`, so the load follows the surface when it
leaves the grid nodes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._types import FloatArray, IntArray
from .errors import CmpmInputError
from .grid.elements import gauss_1d
from .grid.structured import StructuredGrid


@dataclass(frozen=True)
class NodalLoad:
    """A force increment per step on grid nodes (component 0 = x/r, 1 = y/z) [kN, or kN/rad]."""

    nodes: IntArray
    component: int
    increment: float

    def __post_init__(self) -> None:
        if self.component not in (0, 1):
            raise CmpmInputError("component", self.component, "must be 0 (x/r) or 1 (y/z)")


@dataclass
class SurfaceTraction:
    """A traction increment per step [kPa] on a material surface, through marker points.

    Attributes
    ----------
    markers : (m, 2) current marker positions [m].
    weights : (m,) surface measure per marker [m] (length per unit thickness; the factor r
        of axisymmetry is applied at the current marker radius).
    traction : (2,) traction vector increment per step [kPa] (t = −p n for a pressure p on a
        surface with outward normal n).
    follow : bool
        True: the markers move with the material (the load follows the surface).  False: they
        stay where they were placed (a load on the fixed grid boundary; exact for kconst,
        and consistent with material-point integration while the material fills the loaded
        cells).  A marker whose cell carries no stiffness is extrapolated from the nearest
        active cell in its row or column in both cases.
    """

    markers: FloatArray
    weights: FloatArray
    traction: FloatArray
    follow: bool = True

    def __post_init__(self) -> None:
        self.markers = np.array(self.markers, dtype=float).reshape(-1, 2)
        self.weights = np.array(self.weights, dtype=float).reshape(-1)
        self.traction = np.array(self.traction, dtype=float).reshape(2)
        if self.weights.shape != (self.markers.shape[0],) or np.any(self.weights < 0):
            raise CmpmInputError(
                "traction weights", self.weights.shape, "one weight >= 0 per marker"
            )

    @classmethod
    def on_segment(
        cls,
        grid: StructuredGrid,
        a: FloatArray,
        b: FloatArray,
        traction: FloatArray | None = None,
        pressure: float | None = None,
        n_gauss: int = 3,
        follow: bool = True,
    ) -> SurfaceTraction:
        """Markers at the Gauss points of a straight segment a → b (2,) inside the grid: a
        material surface that is not a grid side (the free end of a beam, a loaded strip on
        a body that does not fill the grid).

        The segment is split into pieces no longer than the smallest cell size, each with
        ``n_gauss`` markers.  ``pressure`` pushes towards the left of a → b (the body's side
        when its boundary is walked counter-clockwise): t = −p n with the outward normal
        n = (b_y − a_y, a_x − b_x) / |b − a|.  Markers on a material surface get the
        function values of the cells they fall in; markers just inside the material (by a
        fraction of a point spacing) always sit in cells that carry stiffness.
        """
        a, b = np.asarray(a, dtype=float).reshape(2), np.asarray(b, dtype=float).reshape(2)
        d = b - a
        length = float(np.hypot(*d))
        if not (np.all(np.isfinite(d)) and length > 0):
            raise CmpmInputError(
                "segment", [a.tolist(), b.tolist()], "must join two distinct points"
            )
        if (traction is None) == (pressure is None):
            raise CmpmInputError("traction", traction, "give exactly one of traction or pressure")
        normal = np.array([d[1], -d[0]]) / length
        t = -float(pressure) * normal if pressure is not None else np.asarray(traction, float)
        h = min(float(np.min(np.diff(grid.xs))), float(np.min(np.diff(grid.ys))))
        pieces = max(1, int(np.ceil(length / h - 1e-9)))
        g, w = gauss_1d(n_gauss)
        s = ((np.arange(pieces)[:, None] + 0.5 * (1.0 + g[None, :])) / pieces).ravel()
        pos = a[None, :] + s[:, None] * d[None, :]
        weights = np.tile(0.5 * w * length / pieces, pieces)
        return cls(pos, weights, t, follow)

    @classmethod
    def on_side(
        cls,
        grid: StructuredGrid,
        side: str,
        traction: FloatArray | None = None,
        pressure: float | None = None,
        extent: tuple[float, float] | None = None,
        n_gauss: int = 3,
        follow: bool = True,
    ) -> SurfaceTraction:
        """Markers at the Gauss points of the cell edges on a grid side.

        Parameters
        ----------
        side : ``left``, ``right``, ``bottom`` or ``top``.
        traction : (2,) traction vector, or
        pressure : a pressure (positive pushes into the body: t = −p n).
        extent : (a, b) part of the side to load (coordinate along the side), default all.
        n_gauss : points per edge (3 integrates Q8 edge functions times r exactly).
        follow : whether the markers move with the material (see the class).
        """
        normals = {
            "left": (-1.0, 0.0),
            "right": (1.0, 0.0),
            "bottom": (0.0, -1.0),
            "top": (0.0, 1.0),
        }
        if side not in normals:
            raise CmpmInputError("side", side, "must be one of left, right, bottom, top")
        if (traction is None) == (pressure is None):
            raise CmpmInputError("traction", traction, "give exactly one of traction or pressure")
        t = (
            -float(pressure) * np.array(normals[side])
            if pressure is not None
            else np.asarray(traction, float)
        )
        along_x = side in ("bottom", "top")
        edges = grid.xs if along_x else grid.ys
        a, b = (edges[0], edges[-1]) if extent is None else extent
        tol = 1e-9 * float(edges[-1] - edges[0])
        if not (edges[0] - tol <= a < b <= edges[-1] + tol):
            # a part of the extent off the side would be dropped without a word
            raise CmpmInputError(
                "extent", list(extent or ()),
                f"must be [a, b] with {edges[0]:g} <= a < b <= {edges[-1]:g} (the {side} side)",
            )  # fmt: skip
        g, w = gauss_1d(n_gauss)
        lo, hi = np.maximum(edges[:-1], a), np.minimum(edges[1:], b)
        keep = hi > lo
        lo, hi = lo[keep], hi[keep]
        s = (0.5 * (lo + hi))[:, None] + 0.5 * (hi - lo)[:, None] * g[None, :]
        wt = (0.5 * (hi - lo))[:, None] * w[None, :]
        fixed = {
            "left": grid.xs[0],
            "right": grid.xs[-1],
            "bottom": grid.ys[0],
            "top": grid.ys[-1],
        }[side]
        other = np.full(s.size, fixed)
        pos = np.column_stack([s.ravel(), other] if along_x else [other, s.ravel()])
        return cls(pos, wt.ravel(), t, follow)
