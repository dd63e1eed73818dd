"""The quasi-static implicit MPM step (spec §2.4), readable on one page.

Each step: locate points → basis interactions → stiffness (kconst cached | knon) → loads
and constraints → one constrained sparse solve → recovery functions → strain increment
and stress update at the points → position and volume update with the basis functions.
The grid keeps no state between steps.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .._types import BoolArray, FloatArray, IntArray
from ..assembly import body_force, gauss_internal_force, internal_force
from ..basis.base import BASES, Basis, Interactions
from ..basis.standard import StandardBasis
from ..constraints import SurfaceDisplacement, solve_constrained
from ..errors import CmpmInputError, SolverError
from ..grid.structured import PointsOutsideGridError, StructuredGrid
from ..kinematics import Kinematics
from ..loads import SurfaceTraction
from ..points import MaterialPoints
from ..problem import Problem, Settings
from ..recovery.base import RECOVERIES, RecoveryContext
from ..stiffness import STIFFNESS


@dataclass
class StepResult:
    """What one step produced (arrays refer to the points in their input order).

    Attributes
    ----------
    step : 1-based step number.
    position : (n_mp, 2) positions at the start of the step [m].
    cell : (n_mp,) cell of each point at the start of the step.
    dstrain, dstress : (n_mp, 4) increments of the step.
    stress : (n_mp, 4) stress at the end of the step [kPa].
    du : (n_node, 2) nodal displacement increments [m]; known : (n_node,) bool.
    surfaces : per SurfaceDisplacement, (m, 2) marker positions at the start of the step,
        and ``surface_du`` the interpolated increments there.
    timings : seconds per phase.
    """

    step: int
    position: FloatArray
    cell: IntArray
    dstrain: FloatArray
    dstress: FloatArray
    stress: FloatArray
    du: FloatArray
    known: BoolArray
    n_unknowns: int
    residual: float
    ignored_prescribed: int
    surfaces: list[FloatArray] = field(default_factory=list)
    surface_du: list[FloatArray] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)


@dataclass
class Result:
    """All steps of a run and the final material points."""

    steps: list[StepResult]
    points: MaterialPoints
    settings: Settings
    state: RunState | None = None


@dataclass
class RunState:
    """Everything that evolves between steps: enough to checkpoint and resume a run.

    Attributes
    ----------
    step : number of completed steps.
    points : the material points after that step.
    surface_markers, traction_markers : current marker positions (m_i, 2) of the problem's
        surface conditions and tractions, in order.
    """

    step: int
    points: MaterialPoints
    surface_markers: list[FloatArray]
    traction_markers: list[FloatArray]

    @classmethod
    def initial(cls, problem: Problem) -> RunState:
        """The state before the first step."""
        return cls(
            0,
            problem.points.copy(),
            [s.markers.copy() for s in problem.surfaces],
            [t.markers.copy() for t in problem.tractions],
        )


def run(
    problem: Problem,
    settings: Settings | None = None,
    on_step: Callable[[StepResult, RunState], None] | None = None,
    state: RunState | None = None,
) -> Result:
    """Run the steps of ``problem`` (from ``state`` when resuming).

    ``on_step(result, state)`` is called after each committed step with the state reached,
    so a caller can write output and checkpoints.  kconst is always assembled from the
    problem's *initial* points, so a resumed run is bit-for-bit the uninterrupted one.
    """
    settings = settings or Settings()
    grid, kin, material = problem.grid, problem.kinematics, problem.material
    basis = BASES.get(settings.basis)
    basis.supports(grid)
    if "domain" in basis.requires and not np.all(np.abs(np.linalg.det(problem.points.domain)) > 0):
        raise CmpmInputError(
            "basis",
            settings.basis,
            "needs point domains (MaterialPoints.domain): create the points with "
            "MaterialPoints.fill or pass domain=(n, 2, 2) half-side vectors",
        )
    recovery = RECOVERIES.get(settings.recovery, **settings.recovery_options)
    stiffness = STIFFNESS.get(settings.stiffness_strategy)
    state = state or RunState.initial(problem)
    points = state.points.copy()
    surfaces = [
        SurfaceDisplacement(m.copy(), s.component, s.increment)
        for s, m in zip(problem.surfaces, state.surface_markers, strict=True)
    ]
    tractions = [
        SurfaceTraction(m.copy(), t.weights.copy(), t.traction.copy(), t.follow)
        for t, m in zip(problem.tractions, state.traction_markers, strict=True)
    ]
    stiffness.prepare(grid, problem.points, kin, material, basis)
    assert problem.scale is not None
    results = []
    for n in range(state.step + 1, problem.n_steps + 1):
        clock = _Clock()
        try:
            loc = grid.locate(points.position)  # 1. locate
        except PointsOutsideGridError as exc:
            if n == 1:
                raise  # the user's initial points: an input error
            raise SolverError(
                f"step {n}: {len(exc.indices)} material point(s) left the grid (first #"
                f"{exc.indices[0]}); enlarge the grid, or check the supports (a body without "
                "enough supports has a singular stiffness)"
            ) from None
        clock.lap("locate")
        inter = basis.interactions(
            grid, points.position, loc.cell, loc.local, basis.geometry(points)
        )
        clock.lap("basis")
        K, active_nodes, _ = stiffness.matrix(grid, points, loc, inter, kin, material)
        # markers use the FE functions of a cell only if all its nodes carry stiffness
        active_cells = np.all(active_nodes[grid.cells], axis=1)
        clock.lap("assembly")
        s = problem.scale[n - 1]  # 4. loads and boundary conditions
        trac = [(t, _marker_interactions(grid, t.markers, active_cells, basis)) for t in tractions]
        f_unit = _external_force(problem, inter, points, trac)
        f = s * f_unit
        if settings.rhs == "equilibrium":  # r = f_ext^{n+1} − f_int^n
            if settings.integration == "gauss":
                f_int = gauss_internal_force(
                    grid, kin, inter, loc.cell, points.stress, points.volume
                )
            else:
                f_int = internal_force(
                    inter, kin, points.position, points.stress, points.volume, grid.n_nodes
                )
            f = f + float(np.sum(problem.scale[: n - 1])) * f_unit - f_int.ravel()
        fixed, values = _prescribed(problem, s)
        C, g, rows = _surface_constraints(grid, surfaces, active_cells, basis, s)
        clock.lap("loads")
        sol = solve_constrained(
            K, f, fixed, values, active_nodes, C, g, settings.solver, grid.nodes, settings.tolerance
        )
        clock.lap("solve")
        ctx = RecoveryContext(
            grid, kin, inter, points.position, points.volume, loc, sol.known, sol.du
        )
        dstrain = recovery.strain(ctx)  # 5. recovery
        stress, mat_state = material.update(points.stress, dstrain, points.state)  # 6. stress
        du_p = inter.gather(sol.du)
        ratio = _volume_ratio(settings, kin, inter, du_p, points.position, dstrain, n)  # 8.
        start = points.position
        new = MaterialPoints(
            start + inter.interpolate(sol.du),  # 7. position, basis functions (spec A11)
            points.volume * ratio,
            stress,
            points.strain + dstrain,
            points.material,
            mat_state,
            points.mass,
            basis.update_domain(points.domain, np.einsum("pki,pkj->pij", du_p, inter.dN)),
            points.corners,
        )
        new = basis.advect(grid, new, sol.du)  # CPDI2: corners move, x_p is their centroid
        marker_start = [m.markers.copy() for m in surfaces]
        marker_du = [r.interpolate(sol.du) for r in rows]
        for m, d in zip(surfaces, marker_du, strict=True):
            m.markers = m.markers + d
        for t, tint in trac:  # traction markers follow the material too (unless fixed)
            if t.follow:
                t.markers = t.markers + tint.interpolate(sol.du)
        clock.lap("recovery_update")
        res = StepResult(
            n,
            start,
            loc.cell,
            dstrain,
            stress - points.stress,
            stress,
            sol.du,
            sol.known,
            sol.n_unknowns,
            sol.residual,
            sol.ignored_prescribed,
            marker_start,
            marker_du,
            clock.laps,
        )
        points = new  # commit
        results.append(res)
        state = RunState(
            n, points, [m.markers.copy() for m in surfaces], [t.markers.copy() for t in tractions]
        )
        if on_step is not None:
            on_step(res, state)
    return Result(results, points, settings, state)


# -- helpers ------------------------------------------------------------------------------
def _volume_ratio(
    settings: Settings,
    kin: Kinematics,
    inter: Interactions,
    du_p: FloatArray,
    position: FloatArray,
    dstrain: FloatArray,
    step: int,
) -> FloatArray:
    """V^{n+1}/V^n: det ΔF (with the hoop stretch) or 1 + tr Δε (spec A12); (n,)."""
    if settings.volume_update == "det_f":
        ratio = kin.det_increment_gradient(inter.N, inter.dN, du_p, position)
    else:
        ratio = 1.0 + dstrain[:, 0] + dstrain[:, 1] + dstrain[:, 2]
    if not np.all(ratio > 0):
        bad = int(np.count_nonzero(~(ratio > 0)))
        raise SolverError(
            f"step {step}: {bad} material point(s) inverted (det ΔF <= 0); the step is too "
            "large for the discretisation or the stiffness is near-singular"
        )
    return ratio


class _Clock:
    def __init__(self) -> None:
        self.t = time.perf_counter()
        self.laps: dict[str, float] = {}

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.laps[name] = self.laps.get(name, 0.0) + now - self.t
        self.t = now


def _external_force(
    problem: Problem,
    inter: Interactions,
    points: MaterialPoints,
    tractions: list[tuple[SurfaceTraction, Interactions]],
) -> FloatArray:
    """Unscaled load increment (n_dof,): body force, gravity, nodal loads, tractions."""
    n_nodes = problem.grid.n_nodes
    f = np.zeros((n_nodes, 2))
    if np.any(problem.body_force):
        f += body_force(inter, problem.body_force, points.volume, n_nodes)
    if np.any(problem.gravity):
        f += body_force(inter, problem.gravity, points.mass, n_nodes)  # m_p g, mass conserved
    for load in problem.loads:
        np.add.at(f[:, load.component], np.asarray(load.nodes, dtype=np.intp), load.increment)
    for trac, tint in tractions:
        w = trac.weights * problem.kinematics.weight(trac.markers)  # × r per radian
        f += tint.scatter(np.outer(w, trac.traction), n_nodes)
    return f.ravel()


def _prescribed(problem: Problem, s: float) -> tuple[IntArray, FloatArray]:
    dofs, vals = [], []
    for bc in problem.displacements:
        nodes = np.asarray(bc.nodes, dtype=np.intp)
        dofs.append(2 * nodes + bc.component)
        vals.append(s * bc.values())
    if not dofs:
        return np.zeros(0, dtype=np.intp), np.zeros(0)
    return np.concatenate(dofs), np.concatenate(vals)


def _marker_interactions(
    grid: StructuredGrid, markers: FloatArray, active_cells: BoolArray, basis: Basis
) -> Interactions:
    """Basis functions at surface markers (spec §2.5).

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


def _surface_constraints(
    grid: StructuredGrid,
    surfaces: list[SurfaceDisplacement],
    active_cells: BoolArray,
    basis: Basis,
    s: float,
) -> tuple[sp.csr_matrix | None, FloatArray | None, list[Interactions]]:
    """Rows Σ_a N_a(x_m) Δu_{c,a} = δ for every surface marker (spec §2.5)."""
    if not surfaces:
        return None, None, []
    blocks, g, inters = [], [], []
    for surf in surfaces:
        inter = _marker_interactions(grid, surf.markers, active_cells, basis)
        m = surf.markers.shape[0]
        rows = np.repeat(np.arange(m), inter.node.shape[1])
        cols = (2 * inter.node + surf.component).ravel()
        blocks.append(sp.csr_matrix((inter.N.ravel(), (rows, cols)), shape=(m, grid.n_dofs)))
        g.append(np.full(m, s * surf.increment))
        inters.append(inter)
    return sp.vstack(blocks).tocsr(), np.concatenate(g), inters
