"""Material points as a struct of arrays, and their generators (docs/algorithm.md)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from . import kernels
from ._types import BoolArray, FloatArray, IntArray
from .errors import CmpmInputError, require_int
from .geometry import contains, rectangle_integrals, validate_polygon
from .grid.elements import cell_points
from .grid.structured import StructuredGrid
from .kinematics import Kinematics
from .limits import check_memory


def domain_corners(position: FloatArray, domain: FloatArray) -> FloatArray:
    """(n, 4, 2) corners x_p ± r1 ± r2 in the order (−,−), (+,−), (+,+), (−,+) of the
    positions (n, 2) and domain vectors (n, 2, 2) [m]."""
    nb = kernels.compiled()
    if nb is not None:
        return nb.corners(  # type: ignore[no-any-return]
            np.ascontiguousarray(position, dtype=float),
            np.ascontiguousarray(domain, dtype=float),
            np.empty((position.shape[0], 4, 2)),
        )
    r1, r2 = domain[:, 0], domain[:, 1]
    out = np.empty((position.shape[0], 4, 2))
    out[:, 0] = position - r1 - r2
    out[:, 1] = position + r1 - r2
    out[:, 2] = position + r1 + r2
    out[:, 3] = position - r1 + r2
    return out


@dataclass
class MaterialPoints:
    """State carried by the material points.

    Attributes
    ----------
    position : (n_mp, 2) array
        x, y (plane strain) or r, z (axisymmetric) [m].
    volume : (n_mp,) array
        Plane strain: area per unit thickness [m²]; axisymmetric: volume per radian
        V_p = r_p A_p [m³/rad].
    stress : (n_mp, 4) array
        Total stress [kPa], order of :mod:`cmpm.voigt`, tension positive.
    strain : (n_mp, 4) array
        Accumulated small-strain increments, engineering shear.
    material : (n_mp,) int array
        Material id (index into the problem's material list).
    state : dict of str -> (n_mp, ...) arrays
        Extra history variables of the material models.
    mass : (n_mp,) array
        Mass [t] (per radian in axisymmetry), constant in time; gravity acts on it.
    domain : (n_mp, 2, 2) array
        The point's domain as two half-side vectors ``domain[p, 0] = r1`` and
        ``domain[p, 1] = r2`` [m] (corners x_p ± r1 ± r2): GIMP uses their lengths as
        half-widths, CPDI the parallelogram.  Zero when unknown (standard basis only).
    corners : (n_mp, 4, 2) array
        The domain corners [m]: state of their own for CPDI2 (they move with the grid).
        When not given they stay empty (0, 4, 2), and the solver leaves them so between
        steps for the other bases, as they follow from the positions and domains (64 bytes
        a point not stored): read them with :meth:`corner_positions`.
    """

    position: FloatArray
    volume: FloatArray
    stress: FloatArray = field(default_factory=lambda: np.zeros((0, 4)))
    strain: FloatArray = field(default_factory=lambda: np.zeros((0, 4)))
    material: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    state: dict[str, FloatArray] = field(default_factory=dict)
    mass: FloatArray = field(default_factory=lambda: np.zeros(0))
    domain: FloatArray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    corners: FloatArray = field(default_factory=lambda: np.zeros((0, 4, 2)))

    def __post_init__(self) -> None:
        self.position = np.array(self.position, dtype=float).reshape(-1, 2)
        n = self.position.shape[0]
        self.volume = np.array(self.volume, dtype=float).reshape(-1)
        if self.volume.shape != (n,):
            raise CmpmInputError("volume", f"shape {self.volume.shape}", f"need shape ({n},)")
        if not np.all(self.volume > 0):
            raise CmpmInputError("volume", "non-positive entries", "every volume must be > 0")
        if not np.all(np.isfinite(self.position)):
            raise CmpmInputError("position", "non-finite entries", "positions must be finite")
        for name in ("stress", "strain"):
            a = np.asarray(getattr(self, name), dtype=float)
            a = np.zeros((n, 4)) if a.size == 0 else np.array(a, dtype=float).reshape(-1, 4)
            if a.shape != (n, 4):
                raise CmpmInputError(name, f"shape {a.shape}", f"need shape ({n}, 4)")
            setattr(self, name, a)
        m = np.asarray(self.material, dtype=np.intp)
        self.material = np.zeros(n, dtype=np.intp) if m.size == 0 else m.reshape(n).copy()
        mass = np.asarray(self.mass, dtype=float)
        self.mass = np.zeros(n) if mass.size == 0 else mass.reshape(n).copy()
        if self.mass.shape != (n,) or np.any(self.mass < 0) or not np.all(np.isfinite(self.mass)):
            raise CmpmInputError("mass", f"shape {self.mass.shape}", f"need ({n},) finite >= 0")
        dom = np.asarray(self.domain, dtype=float)
        self.domain = np.zeros((n, 2, 2)) if dom.size == 0 else np.array(dom).reshape(n, 2, 2)
        cor = np.asarray(self.corners, dtype=float)
        # not given: left to be derived from the positions and domains when asked
        # (:meth:`corner_positions`), as the solver leaves them between steps
        self.corners = np.zeros((0, 4, 2)) if cor.size == 0 else np.array(cor).reshape(n, 4, 2)

    @property
    def n(self) -> int:
        """Number of material points."""
        return int(self.position.shape[0])

    def corner_positions(self) -> FloatArray:
        """(n, 4, 2) domain corners: :attr:`corners` when they are state of their own (CPDI2
        moves them), else x_p ± r1 ± r2 of the current positions and domains (the solver
        leaves :attr:`corners` empty between steps for the bases that derive them)."""
        if self.corners.shape[0] == self.n:
            return self.corners
        return domain_corners(self.position, self.domain)

    def evolve(self, **changes: object) -> MaterialPoints:
        """These points with some fields replaced, without the checks and copies of the
        constructor: for the solver's own update, whose arrays are new, of the right
        shape and dtype, and not shared with the caller.  Unchanged fields are shared."""
        new = object.__new__(MaterialPoints)
        new.__dict__.update(self.__dict__)
        new.__dict__.update(changes)
        return new

    def copy(self) -> MaterialPoints:
        """Deep copy (arrays and state), checked again as the constructor checks; the
        constructor copies every array itself, so each is copied once."""
        return replace(self, state={k: v.copy() for k, v in self.state.items()})

    @classmethod
    def fill(
        cls,
        grid: StructuredGrid,
        kinematics: Kinematics,
        region: tuple[float, float, float, float] | None = None,
        per_cell: int = 2,
        placement: str = "gauss",
        cells: BoolArray | IntArray | None = None,
        material: int = 0,
        density: float = 0.0,
    ) -> MaterialPoints:
        """Put ``per_cell × per_cell`` points in every cell whose centre lies in ``region``.

        Parameters
        ----------
        grid : StructuredGrid
        kinematics : Kinematics
            Sets the volume weight (×r per radian in axisymmetry).
        region : (x0, x1, y0, y1), optional
            Cells with centres inside are filled; default the whole grid.
        per_cell : int
            Points per direction (2 gives the 2×2 Gauss points of docs/algorithm.md).
        placement : {"gauss", "regular"}
            Gauss points (V_p = w_g det J) or the centres of equal sub-cells.
        cells : optional
            Explicit cell ids or a (n_cells,) mask instead of ``region``.
        material : int
            Material id given to the points.
        density : float
            Mass density [t/m³]; mass = density × volume (per radian in axisymmetry).

        Returns
        -------
        MaterialPoints with points ordered cell by cell, then ξ fastest within a cell.
        """
        per_cell = require_int("points per cell", per_cell, 1)
        if cells is not None:
            c = np.asarray(cells)
            cell_ids = np.flatnonzero(c) if c.dtype == bool else c.astype(np.intp).ravel()
        else:
            centres = grid.cell_centres()
            if region is None:
                inside = np.ones(grid.n_cells, dtype=bool)
            else:
                x0, x1, y0, y1 = region
                inside = (
                    (centres[:, 0] > x0)
                    & (centres[:, 0] < x1)
                    & (centres[:, 1] > y0)
                    & (centres[:, 1] < y1)
                )
            cell_ids = np.flatnonzero(inside)
        if cell_ids.size == 0:
            raise CmpmInputError("region", region, "must contain at least one cell centre")
        check_memory(
            cell_ids.size * per_cell**2, grid.n_nodes, "points per cell", per_cell,
            "use fewer points per cell or fewer cells", grid.element.name,
        )  # fmt: skip
        local, w = cell_points(per_cell, placement)
        h = grid.cell_size(cell_ids)  # (n_c, 2)
        ex, ey = cell_ids % grid.nx, cell_ids // grid.nx
        lo = np.column_stack([grid.xs[ex], grid.ys[ey]])
        pos = lo[:, None, :] + 0.5 * (local[None, :, :] + 1.0) * h[:, None, :]  # (n_c, q, 2)
        pos = pos.reshape(-1, 2)
        area = (w[None, :] * 0.25 * h[:, 0:1] * h[:, 1:2]).ravel()
        kinematics.check_positions(pos)
        vol = area * kinematics.weight(pos)
        if not (np.isfinite(density) and density >= 0):
            raise CmpmInputError("density", density, "must be a finite number >= 0")
        dom = np.zeros((pos.shape[0], 2, 2))
        half = np.repeat(h, local.shape[0], axis=0) / (2.0 * per_cell)  # sub-cell half-sizes
        dom[:, 0, 0], dom[:, 1, 1] = half[:, 0], half[:, 1]
        return cls(
            pos, vol, material=np.full(pos.shape[0], material, dtype=np.intp), mass=density * vol,
            domain=dom,
        )  # fmt: skip

    @classmethod
    def fill_polygon(
        cls,
        grid: StructuredGrid,
        kinematics: Kinematics,
        vertices: FloatArray,
        per_cell: int = 2,
        placement: str = "gauss",
        material: int = 0,
        density: float = 0.0,
    ) -> MaterialPoints:
        """Points of a body with a polygonal outline (vertices (m, 2), counter-clockwise).

        ``per_cell × per_cell`` points are generated in every cell the polygon overlaps
        and kept where they fall inside it.  A cell wholly inside keeps the volumes of
        :meth:`fill`; in a cut cell the kept points share the exact area of cell ∩
        polygon (:mod:`cmpm.geometry`) in proportion to the area of their own sub-cell
        inside the polygon; a cut cell with area but no point inside gets one point at
        the centroid of the largest sub-cell piece, carrying the whole area.  So the
        total area is the polygon's to round-off.  Domains (GIMP, CPDI) are the sub-cell
        half-sizes scaled to the point's area.  Volumes are area × the kinematics
        weight at the point (×r per radian in axisymmetry).
        """
        V = validate_polygon(vertices)
        per_cell = require_int("points per cell", per_cell, 1)
        (vx0, vy0), (vx1, vy1) = V.min(axis=0), V.max(axis=0)
        x0, x1, y0, y1 = grid.bounds
        scale = max(x1 - x0, y1 - y0)
        tol = 1e-12 * scale
        if vx0 < x0 - tol or vx1 > x1 + tol or vy0 < y0 - tol or vy1 > y1 + tol:
            raise CmpmInputError(
                "polygon", V.tolist()[:4], f"must lie inside the grid [{x0:g}, {x1:g}] x "
                f"[{y0:g}, {y1:g}]",
            )  # fmt: skip
        ex = np.flatnonzero((grid.xs[1:] > vx0) & (grid.xs[:-1] < vx1))
        ey = np.flatnonzero((grid.ys[1:] > vy0) & (grid.ys[:-1] < vy1))
        cand = (ey[:, None] * grid.nx + ex[None, :]).ravel()
        check_memory(
            cand.size * per_cell**2, grid.n_nodes, "points per cell", per_cell,
            "use fewer points per cell or fewer cells", grid.element.name,
        )  # fmt: skip
        full = cls.fill(grid, kinematics, per_cell=per_cell, placement=placement,
                        cells=cand, material=material, density=density)  # fmt: skip
        q = per_cell**2
        n_c = cand.size
        cx, cy = cand % grid.nx, cand // grid.nx
        h = grid.cell_size(cand)
        # each point's own sub-cell of the equal per_cell × per_cell subdivision
        local, _ = cell_points(per_cell, placement)
        sub = np.clip(np.floor(0.5 * (local + 1.0) * per_cell), 0, per_cell - 1)  # (q, 2)
        lo = np.column_stack([grid.xs[cx], grid.ys[cy]])[:, None, :] + sub[None] * (
            h[:, None, :] / per_cell
        )
        hi = lo + h[:, None, :] / per_cell
        lo, hi = lo.reshape(-1, 2), hi.reshape(-1, 2)
        area, mx, my = rectangle_integrals(V, lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1])
        area = np.maximum(area, 0.0)  # round-off below zero on pieces of zero area
        owner = np.repeat(np.arange(n_c), q)
        cell_area = np.bincount(owner, weights=area, minlength=n_c)
        # the pieces come from differences of polygon-sized quadrant integrals, so their
        # areas carry an absolute round-off of a few eps × the polygon's extent²: a cell
        # touched by the outline within that noise is not cut (nor a sliver)
        noise = 1e3 * np.finfo(float).eps * (vx1 - vx0) * (vy1 - vy0)
        a_cell = h[:, 0] * h[:, 1]
        whole = np.abs(cell_area - a_cell) <= np.maximum(1e-12 * a_cell, noise)
        pos = full.position.copy()
        keep = contains(V, pos)
        kept_area = np.bincount(owner, weights=np.where(keep, area, 0.0), minlength=n_c)
        # a cut cell with area but no point inside: its largest piece's centroid (inside
        # that piece's sub-cell: the moments' round-off is divided by a small area)
        sliver = (cell_area > np.maximum(1e-12 * a_cell, noise)) & ~(kept_area > 0)
        if sliver.any():
            c = np.flatnonzero(sliver)
            best = c * q + np.argmax(area.reshape(n_c, q)[c], axis=1)
            centroid = np.column_stack([mx[best], my[best]]) / area[best][:, None]
            pos[best] = np.clip(centroid, lo[best], hi[best])
            keep[best] = True
            kept_area[c] = area[best]
        ratio = cell_area / np.where(kept_area > 0, kept_area, 1.0)
        cut_area = np.where(keep, area, 0.0) * ratio[owner]  # the kept points' shares
        kinematics.check_positions(pos)
        vol = np.where(whole[owner], full.volume, cut_area * kinematics.weight(pos))
        sub_area = (h[:, 0] * h[:, 1] / q)[owner]
        stretch = np.sqrt(np.where(whole[owner], 1.0, cut_area / sub_area))
        dom = full.domain * stretch[:, None, None]
        keep &= vol > 0
        return cls(
            pos[keep], vol[keep], material=full.material[keep], mass=density * vol[keep],
            domain=dom[keep],
        )  # fmt: skip
