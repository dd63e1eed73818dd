"""What every step shares, whatever the solution mode: the resolved method, the set-up of
a step (locate, interactions, loads, conditions) and the commit of its result.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from .. import finite, kernels
from .._types import BoolArray, FloatArray, IntArray
from ..assembly import body_force
from ..basis.base import BASES, Basis, Interactions, deform
from ..basis.standard import StandardBasis
from ..constraints import SurfaceDisplacement
from ..errors import CmpmInputError, SolverError
from ..grid.structured import Location, PointsOutsideGridError, StructuredGrid
from ..kinematics import Kinematics
from ..loads import SurfaceTraction
from ..materials.base import MaterialSet
from ..points import MaterialPoints
from ..problem import Problem, Settings, Stage
from ..recovery.base import RECOVERIES, InteractionRecovery, Recovery
from ..stiffness import STIFFNESS, Stiffness
from .linear import LinearSolver


@dataclass
class Method:
    """The strategies of a run, resolved and checked once before the first step."""

    settings: Settings
    basis: Basis
    recovery: Recovery
    stiffness: Stiffness
    materials: MaterialSet
    linear: LinearSolver = field(default_factory=LinearSolver)
    cache: dict[str, object] = field(default_factory=dict)

    @classmethod
    def prepare(cls, problem: Problem, settings: Settings) -> Method:
        """Resolve the names of ``settings`` for ``problem`` and refuse what cannot run."""
        grid = problem.grid
        basis = BASES.get(settings.basis)
        basis.supports(grid)
        if "domain" in basis.requires and not np.all(
            np.abs(np.linalg.det(problem.points.domain)) > 0
        ):
            raise CmpmInputError(
                "basis",
                settings.basis,
                "needs point domains (MaterialPoints.domain): create the points with "
                "MaterialPoints.fill or pass domain=(n, 2, 2) half-side vectors",
            )
        materials = problem.materials
        if settings.solution == "paper" and not materials.linear:
            names = sorted({m.name for m in materials.materials if not m.linear})
            raise CmpmInputError(
                "solution",
                "paper",
                "one linear solve per step is exact only for linear elasticity; material(s) "
                f"{', '.join(names)} need solution = 'newton'",
            )
        layers = settings.recovery_options.get("layers")
        most = max(grid.nx, grid.ny)
        if isinstance(layers, int) and not isinstance(layers, bool) and layers > most:
            raise CmpmInputError(
                "cmpm layers", layers,
                f"must be at most {most} (the cells across the grid): more layers than cells "
                "have no effect",
            )  # fmt: skip
        method = cls(
            settings,
            basis,
            RECOVERIES.get(settings.recovery, **settings.recovery_options),
            STIFFNESS.get(settings.stiffness_strategy),
            materials,
            LinearSolver(settings.solver, settings.tolerance),
        )
        method.stiffness.prepare(grid, problem.points, problem.kinematics, materials, basis)
        return method

    @property
    def strain_operator(self) -> InteractionRecovery:
        """The recovery whose functions give the strain that drives the material (Newton)."""
        return self.recovery  # type: ignore[return-value]


@dataclass
class StepSetup:
    """The configuration a step starts from (fixed during its iterations).

    ``held`` are the load patterns of the earlier stages with their final factors and
    their traction markers (moved with the material like the current ones).
    """

    location: Location
    basis: Interactions
    surfaces: list[SurfaceDisplacement]
    tractions: list[SurfaceTraction]
    held: list[tuple[Stage, float, list[SurfaceTraction]]]


def _tractions(stage: Stage, markers: list[FloatArray]) -> list[SurfaceTraction]:
    return [
        SurfaceTraction(m.copy(), t.weights.copy(), t.traction.copy(), t.follow)
        for t, m in zip(stage.tractions, markers, strict=True)
    ]


def point_functions(
    problem: Problem, method: Method, points: MaterialPoints, step: int
) -> tuple[Location, Interactions]:
    """The points' cells and local coordinates and their basis functions (steps 1-2);
    a point outside the grid or a domain the basis cannot represent fails the step."""
    grid = problem.grid
    try:
        loc = grid.locate(points.position)
    except PointsOutsideGridError as exc:
        if step == 1:
            raise  # the user's initial points: an input error
        raise SolverError(
            f"step {step}: {len(exc.indices)} material point(s) left the grid (first #"
            f"{exc.indices[0]}); enlarge the grid, or check the supports (a body without "
            "enough supports has a singular stiffness)"
        ) from None
    try:
        inter = method.basis.interactions(
            grid, points.position, loc.cell, loc.local, method.basis.geometry(points)
        )
    except CmpmInputError as exc:
        if step == 1:
            raise  # the user's initial points
        # the points' own evolution (a cpGIMP domain stretched past half a cell): the run
        # fails, it is not an input error
        raise SolverError(
            f"step {step}: the {method.settings.basis!r} basis cannot represent the deformed "
            f"points: {exc.field} {exc.value}: {exc.allowed}"
        ) from None
    return loc, inter


def begin_step(
    problem: Problem,
    stage: Stage,
    method: Method,
    points: MaterialPoints,
    surface_markers: list[FloatArray],
    traction_markers: list[FloatArray],
    step: int,
    held: list[tuple[Stage, float, list[FloatArray]]] | None = None,
) -> StepSetup:
    """Locate the points and form their basis interactions (steps 1-2)."""
    loc, inter = point_functions(problem, method, points, step)
    surfaces = [
        SurfaceDisplacement(m.copy(), s.component, s.increment, s.slides)
        for s, m in zip(stage.surfaces, surface_markers, strict=True)
    ]
    held_t = [(st, lam, _tractions(st, mk)) for st, lam, mk in (held or [])]
    return StepSetup(loc, inter, surfaces, _tractions(stage, traction_markers), held_t)


def new_points(
    method: Method,
    grid: StructuredGrid,
    points: MaterialPoints,
    motion: Motion,
    du: FloatArray,
    dstrain: FloatArray,
    stress: FloatArray,
    state: dict[str, FloatArray],
    step: int,
) -> MaterialPoints:
    """The points after a step with nodal increments ``du`` (n_node, 2) (steps 7-9), whose
    ``motion`` at the points is :func:`point_motion`'s.

    Positions move with the basis functions (docs/algorithm.md), volumes by det ΔF or 1 + tr Δε,
    domains with ΔF, CPDI2 corners with the nodal motion.  The caller computes the motion
    and can let the step's basis functions go first: this is where a run's memory peaks.
    """
    det = motion.det
    if method.settings.strain == "finite":  # V = det F V0 with the stress's own F
        F_n = finite.deformation_gradient(points.state, points.n)
        det = finite.det5(state[finite.DEFORMATION]) / finite.det5(F_n)
    ratio = volume_ratio(method.settings, dstrain, step, det)
    if motion.domain is not None:
        domain = motion.domain
    else:
        assert motion.grad is not None
        domain = method.basis.update_domain(points.domain, motion.grad)
    new = points.evolve(
        position=motion.position,
        volume=points.volume * ratio,
        stress=np.asarray(stress, dtype=float),
        strain=points.strain + dstrain,
        state=state,
        domain=domain,
    )
    return method.basis.advect(grid, new, du, points)  # CPDI2: corners move, x_p re-centred


def move_markers(
    surfaces: list[SurfaceDisplacement],
    rows: list[Interactions],
    du: FloatArray,
) -> tuple[list[FloatArray], list[FloatArray]]:
    """Surface-condition markers follow the material (along their component only when
    they slide): their start positions, increments."""
    incr = [r.interpolate(du) for r in rows]
    for m, d in zip(surfaces, incr, strict=True):
        if m.slides:
            d[:, 1 - m.component] = 0.0
    return [m.markers.copy() for m in surfaces], incr


def move_tractions(
    tractions: list[tuple[SurfaceTraction, Interactions]], du: FloatArray
) -> list[FloatArray]:
    """New traction marker positions: they follow the material unless fixed."""
    return [
        t.markers + tint.interpolate(du) if t.follow else t.markers.copy() for t, tint in tractions
    ]


class Motion(NamedTuple):
    """What a step's nodal increments do at the points (:func:`point_motion`)."""

    position: FloatArray  #: (n, 2) x + Σ_a N_a Δu_a
    det: FloatArray  #: (n,) det ΔF, with the hoop stretch 1 + Δu_r / r in axisymmetry
    grad: FloatArray | None  #: (n, 2, 2) ∂Δu_i/∂x_j; None when ``domain`` is given
    domain: FloatArray | None  #: (n, 2, 2) ΔF r_k of the domains asked for, else None


def point_motion(
    inter: Interactions,
    kin: Kinematics,
    du: FloatArray,
    position: FloatArray,
    domain: FloatArray | None = None,
) -> Motion:
    """What the basis carries to the points from nodal increments du (n_node, 2): the new
    positions, det ΔF and either the gradient of Δu or, for ``domain`` (n, 2, 2) given,
    the domains deformed by ΔF = I + ∇Δu (``basis.base.deform``; compiled in one pass,
    without storing the gradient, when numba is in use)."""
    nb = kernels.compiled()
    x = np.ascontiguousarray(position, dtype=float)
    n = x.shape[0]  # the kernels' outputs from numpy (huge pages: see cmpm._compiled)
    if nb is not None:
        dun = np.ascontiguousarray(du, dtype=float)
        if domain is not None:
            pos, det, dom = nb.moved_points(
                inter.node, inter.N, inter.dN, dun, x, np.ascontiguousarray(domain, dtype=float),
                kin.axisymmetric, np.empty((n, 2)), np.empty(n), np.empty((n, 2, 2)),
            )  # fmt: skip
            return Motion(pos, det, None, dom)
        disp, grad, det = nb.point_motion(
            inter.node, inter.N, inter.dN, dun, x, kin.axisymmetric, np.empty((n, 2)),
            np.empty((n, 2, 2)), np.empty(n),
        )  # fmt: skip
        return Motion(x + disp, det, grad, None)
    du_p = inter.gather(du)
    grad = inter.gradient(du_p)
    det = kin.det_from_gradient(grad, inter.N, du_p, position)
    pos = position + inter.interpolate(du)
    if domain is not None:
        return Motion(pos, det, None, deform(domain, grad))
    return Motion(pos, det, grad, None)


def volume_ratio(settings: Settings, dstrain: FloatArray, step: int, det: FloatArray) -> FloatArray:
    """V^{n+1}/V^n: det ΔF (with the hoop stretch, from :func:`point_motion`) or
    1 + tr Δε (docs/algorithm.md); (n,)."""
    if settings.volume_update == "det_f":
        ratio = det
    else:
        ratio = 1.0 + dstrain[:, 0] + dstrain[:, 1] + dstrain[:, 2]
    if not np.all(ratio > 0):
        bad = int(np.count_nonzero(~(ratio > 0)))
        raise PointsInvertedError(
            f"step {step}: {bad} material point(s) inverted (det ΔF <= 0); the step is too "
            "large for the discretisation or the stiffness is near-singular"
        )
    return ratio


class PointsInvertedError(SolverError):
    """A step would turn material points inside out (det ΔF <= 0)."""


class Clock:
    """Seconds per named phase of a step."""

    def __init__(self) -> None:
        self.t = time.perf_counter()
        self.laps: dict[str, float] = {}

    def lap(self, name: str) -> None:
        """Add the time since the last lap to ``name``."""
        now = time.perf_counter()
        self.laps[name] = self.laps.get(name, 0.0) + now - self.t
        self.t = now


def external_force(
    stage: Stage,
    kinematics: Kinematics,
    n_nodes: int,
    inter: Interactions,
    points: MaterialPoints,
    tractions: list[tuple[SurfaceTraction, Interactions]],
) -> FloatArray:
    """The stage's unscaled load pattern (n_dof,): body force, gravity, nodal loads,
    tractions, on the current configuration."""
    f = np.zeros((n_nodes, 2))
    if np.any(stage.body_force):
        f += body_force(inter, stage.body_force, points.volume, n_nodes)
    if np.any(stage.gravity):
        f += body_force(inter, stage.gravity, points.mass, n_nodes)  # m_p g, mass conserved
    for load in stage.loads:
        np.add.at(f[:, load.component], np.asarray(load.nodes, dtype=np.intp), load.increment)
    for trac, tint in tractions:
        w = trac.weights * kinematics.weight(trac.markers)  # × r per radian
        f += tint.scatter(np.outer(w, trac.traction), n_nodes)
    return f.ravel()


def held_force(
    setup: StepSetup,
    kinematics: Kinematics,
    grid: StructuredGrid,
    points: MaterialPoints,
    active_cells: BoolArray,
) -> tuple[FloatArray, list[list[tuple[SurfaceTraction, Interactions]]]]:
    """Σ_j λ_j f_j of the earlier stages' loads (n_dof,) and their traction interactions."""
    f = np.zeros(grid.n_dofs)
    pairs = []
    for stage, lam, tracs in setup.held:
        tp = [(t, marker_interactions(grid, t.markers, active_cells)) for t in tracs]
        pairs.append(tp)
        if lam != 0.0:
            f += lam * external_force(stage, kinematics, grid.n_nodes, setup.basis, points, tp)
    return f, pairs


def prescribed(stage: Stage, s: float) -> tuple[IntArray, FloatArray]:
    """Prescribed DOFs and their increments for a step of factor ``s``."""
    dofs, vals = [], []
    for bc in stage.displacements:
        nodes = np.asarray(bc.nodes, dtype=np.intp)
        dofs.append(2 * nodes + bc.component)
        vals.append(s * bc.values())
    if not dofs:
        return np.zeros(0, dtype=np.intp), np.zeros(0)
    return np.concatenate(dofs), np.concatenate(vals)


def marker_interactions(
    grid: StructuredGrid, markers: FloatArray, active_cells: BoolArray
) -> Interactions:
    """Basis functions at surface markers (docs/algorithm.md).

    The functions are those of the cell holding the marker when all of its nodes carry
    stiffness, else of the nearest such cell in the same cell row or column, extrapolated to
    the marker (a material surface moving off the nodes where it was loaded).
    """
    act = active_cells.reshape(grid.ny, grid.nx)
    loc = grid.locate(markers)
    dist_x = np.abs(np.arange(grid.nx)[None, :] - loc.ex[:, None]).astype(float)
    dist_x[~act[loc.ey]] = np.inf  # (m, nx) along the marker's row
    dist_y = np.abs(np.arange(grid.ny)[None, :] - loc.ey[:, None]).astype(float)
    dist_y[~act[:, loc.ex].T] = np.inf  # (m, ny) along the marker's column
    bx, by = np.argmin(dist_x, axis=1), np.argmin(dist_y, axis=1)
    dx, dy = dist_x[np.arange(len(bx)), bx], dist_y[np.arange(len(by)), by]
    if np.any(~np.isfinite(np.minimum(dx, dy))):
        raise SolverError(
            "a surface marker has no cell with material in its row or column; "
            "the loaded surface has left the material"
        )
    use_row = dx <= dy
    ex = np.where(use_row, bx, loc.ex)
    ey = np.where(use_row, loc.ey, by)
    local = grid.local_coordinates(markers, ex, ey)
    # markers carry no domain: the surface is interpolated with the cells' FE functions
    return StandardBasis().interactions(grid, markers, ey * grid.nx + ex, local)


def surface_constraints(
    grid: StructuredGrid,
    surfaces: list[SurfaceDisplacement],
    active_cells: BoolArray,
    s: float,
) -> tuple[sp.csr_matrix | None, FloatArray | None, list[Interactions]]:
    """Rows Σ_a N_a(x_m) Δu_{c,a} = δ for every surface marker (docs/algorithm.md)."""
    if not surfaces:
        return None, None, []
    blocks, g, inters = [], [], []
    for surf in surfaces:
        inter = marker_interactions(grid, surf.markers, active_cells)
        m = surf.markers.shape[0]
        rows = np.repeat(np.arange(m), inter.node.shape[1])
        cols = (2 * inter.node + surf.component).ravel()
        blocks.append(sp.csr_matrix((inter.N.ravel(), (rows, cols)), shape=(m, grid.n_dofs)))
        g.append(np.full(m, s * surf.increment))
        inters.append(inter)
    return sp.vstack(blocks).tocsr(), np.concatenate(g), inters
