"""The quasi-static implicit MPM driver, readable on one page.

For each step n (a load or displacement increment, factor s = ``problem.scale[n-1]``),
from the committed state:

1. locate the points, form the basis interactions and the strain operator's;
2. the external force at load factor λ + s, the prescribed increments, the surface
   conditions, eliminated by one :class:`~cmpm.constraints.StepConstraints`;
3. Newton (:mod:`cmpm.solver.newton`): r = f_ext − f_int, tangent, solve, line search,
   until the residual is small; without convergence the increment is halved and redone
   from the committed state (``max_cutbacks`` times), then the run fails;
4. commit: positions, volumes, domains, markers, stresses, state, λ.

``Settings(solution="paper")`` replaces 2-3 by one linear solve per step on the
incremental right-hand side (González Acosta et al. 2017), for linear elasticity only.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Generator
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp

from .. import heap
from .._types import BoolArray, FloatArray, IntArray
from ..assembly import gauss_internal_force, internal_force
from ..basis.base import Interactions
from ..constraints import StepConstraints, reduced_system, solve_reduced
from ..errors import CmpmInputError, SolverError
from ..loads import SurfaceTraction
from ..locking import CellAverage, check_cell_node_sets
from ..points import MaterialPoints
from ..problem import Problem, Settings, Stage
from ..recovery.base import RecoveryContext
from ..threads import vector_blas
from .finite import FiniteIncrementSystem
from .newton import IncrementSystem, NotConverged, solve_increment
from .step import (
    Clock,
    Method,
    PointsInvertedError,
    StepSetup,
    begin_step,
    external_force,
    held_force,
    marker_interactions,
    move_markers,
    move_tractions,
    new_points,
    point_functions,
    point_motion,
    prescribed,
    surface_constraints,
)

log = logging.getLogger(__name__)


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
    n_unknowns : free DOFs of the (last) system; residual : Newton's final relative
        residual (paper mode: the linear solve's).
    surfaces : per SurfaceDisplacement, (m, 2) marker positions at the start of the step,
        and ``surface_du`` the interpolated increments there.
    load_factor : λ reached (Σ of the step factors so far).
    iterations : Newton iterations (all sub-steps); 1 in paper mode.
    history : relative residual after every iteration.
    substeps : increments the step was done in (> 1 after cut-backs).
    dropped_motion : prescribed non-zero displacements that acted on nodes without
        material this step, and so moved nothing (a grid-node condition the points left).
    reactions : (n_node, 2) forces the prescribed-DOF supports exert on the body at the
        end of the step [kN, kN/rad]; ``surface_reactions`` per SurfaceDisplacement the
        (m,) marker forces.  None in paper mode (no equilibrium is formed).
    timings : seconds per phase.
    stage : index of the stage the step belongs to.
    time : the time at the end of the step [s] (Σ of the step durations; 0 without them).
    weak_nodes, weak_load : finite strain, a retried increment: free nodes left out for
        their tiny support (:func:`weak_free_nodes`) and the force left unbalanced on them,
        Σ|r| there over Σ|f_ext| + Σ|reactions| + Σ|surface-condition forces|.
    linear : what the linear solver did this step: ``analyses`` (orderings),
        ``factorizations`` (numerical), ``reuses`` (a kept factor used again) and the
        seconds of each (``analyse_s``, ``factorize_s``, ``substitute_s``).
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
    load_factor: float = 0.0
    iterations: int = 1
    history: list[float] = field(default_factory=list)
    substeps: int = 1
    reactions: FloatArray | None = None
    surface_reactions: list[FloatArray] | None = None
    stage: int = 0
    dropped_motion: int = 0
    linear: dict[str, float] = field(default_factory=dict)
    weak_nodes: int = 0
    weak_load: float = 0.0
    time: float = 0.0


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
    step : number of completed steps (all stages).
    points : the material points after that step.
    surface_markers, traction_markers : current marker positions (m_i, 2) of the current
        stage's surface conditions and tractions, in order.
    load_factor : λ of the current stage: its load is λ × its load pattern.
    stage : index of the current stage; stage_step : its completed steps.
    held : final λ of every completed stage (their loads stay applied).
    held_markers : per completed stage, its traction marker positions.
    time : the time reached [s] (Σ of the step durations; 0 without them).
    """

    step: int
    points: MaterialPoints
    surface_markers: list[FloatArray]
    traction_markers: list[FloatArray]
    load_factor: float = 0.0
    stage: int = 0
    stage_step: int = 0
    held: list[float] = field(default_factory=list)
    held_markers: list[list[FloatArray]] = field(default_factory=list)
    time: float = 0.0

    @classmethod
    def initial(cls, problem: Problem) -> RunState:
        """The state before the first step (material state variables at virgin values)."""
        points = problem.points.copy()
        points.state = problem.materials.complete_state(points.material, points.state)
        return start_stage(problem, cls(0, points, [], []))


def start_stage(problem: Problem, state: RunState) -> RunState:
    """State at the start of ``state.stage``: its markers, its K0 stress, λ = 0 (or 1).

    A pure function of the stage definition and the points: applying it again (a resume
    from a checkpoint at the stage start) gives the same state.
    """
    stage = problem.all_stages[state.stage]
    points = state.points
    lam = 0.0
    if stage.initial_stress is not None:
        points = replace(points.copy(), stress=stage.initial_stress.stress(points, stage.gravity))
        lam = 1.0  # the loads the initial stress carries are applied at once
    return replace(
        state,
        points=points,
        surface_markers=[s.markers.copy() for s in stage.surfaces],
        traction_markers=[t.markers.copy() for t in stage.tractions],
        load_factor=lam,
        stage_step=0,
    )


def finish_stage(state: RunState) -> RunState:
    """State after the last step of ``state.stage``: its loads are held."""
    return replace(
        state,
        stage=state.stage + 1,
        stage_step=0,
        held=[*state.held, state.load_factor],
        held_markers=[*state.held_markers, [m.copy() for m in state.traction_markers]],
    )


def steps(
    problem: Problem, settings: Settings | None = None, state: RunState | None = None
) -> Generator[tuple[StepResult, RunState], None, None]:
    """Run the stages and steps of ``problem`` one step at a time (from ``state`` when
    resuming).

    Yields each committed step's result and the state reached, so a caller can write
    output and checkpoints without keeping every step in memory.  kconst is always
    assembled from the problem's *initial* points, so a resumed run is bit-for-bit the
    uninterrupted one.
    """
    settings = settings or Settings()
    stages = problem.all_stages
    methods: dict[int, Method] = {}
    for k, stage in enumerate(stages):  # every stage's method is checked before step 1
        chosen = stage.settings or settings
        methods[k] = Method.prepare(problem, chosen)
    kinds = sorted({m.settings.strain for m in methods.values()})
    if len(kinds) > 1:  # F and the Hencky strain mean nothing to a small-strain stage
        raise CmpmInputError(
            "strain", " and ".join(kinds), "every stage of a run needs the same strain setting"
        )
    if state is None:
        warn_reduced_q8(problem)
    state = state or RunState.initial(problem)
    # the step loop stays in this frame, so the initial state (its points: 0.1 GB at 10⁶)
    # goes once step 1 replaces it; a helper generator given `state` kept it to the end
    try:
        while state.stage < len(stages):
            k = state.stage
            stage, method = stages[k], methods[k]
            if state.stage_step == 0:
                state = start_stage(problem, state)
            for n in range(state.stage_step + 1, stage.n_steps + 1):
                s = float(stage.scale[n - 1])  # type: ignore[index]
                step = state.step + 1
                before = method.linear.counters()
                with vector_blas():  # its spinning threads would take Pardiso's and numba's cores
                    if method.settings.solution == "paper":
                        res, state = paper_step(problem, stage, method, state, step, s)
                    else:
                        res, state = newton_step(
                            problem, stage, method, state, step, s, method.settings.max_cutbacks,
                            stage.time_step,
                        )  # fmt: skip
                state = replace(
                    state, step=step, stage_step=n, time=state.time + (stage.time_step or 0.0)
                )
                res.stage, res.time = k, state.time
                res.linear = {key: v - before[key] for key, v in method.linear.counters().items()}
                yield res, state
                del res  # not held while the next step runs (its increments: ~60 MB at 10⁶)
            state = finish_stage(state)
    finally:
        heap.trim()  # a finished or abandoned run gives the memory it freed back


#: warnings already given in this process
_SAID = {"reduced_q8": False}


def reduced_q8(problem: Problem) -> bool:
    """Whether a plastic body fills Q8 cells with at most 2×2 points (the run warns).

    Q8's 2×2 Gauss points are its reduced integration: 4 points × 3 strains cannot control
    the 13 deformation modes of a cell, which Gauss positions keep non-communicating; once
    the points move off them, plastic flow (whose tangent loses a deviatoric stiffness per
    point) finds spurious mechanisms: the Q8 footing at h = B/32 peaks 16 % low and falls
    to half its capacity with 2×2 points, 3×3 points give +0.7 % (docs/plasticity.md)."""
    if problem.grid.element.name != "q8" or problem.materials.linear:
        return False
    counts = np.bincount(problem.grid.locate(problem.points.position).cell)
    return bool(np.median(counts[counts > 0]) <= 4)


def warn_reduced_q8(problem: Problem) -> None:
    """Say in the log, once per process (a strength reduction runs many trials), when
    :func:`reduced_q8` holds; called before a run and by ``cmpm run --check``."""
    if not _SAID["reduced_q8"] and reduced_q8(problem):
        _SAID["reduced_q8"] = True
        log.warning(
            "warning: Q8 cells hold 2×2 points or fewer (Q8's reduced integration) under a "
            "plastic material: once the points leave the Gauss positions the plastic flow can "
            "form spurious mechanisms that lower the capacity; use 3×3 points per cell "
            "(points_per_cell = 3)"
        )


def run(
    problem: Problem,
    settings: Settings | None = None,
    on_step: Callable[[StepResult, RunState], None] | None = None,
    state: RunState | None = None,
) -> Result:
    """Run every step of ``problem`` and keep their results (see :func:`steps`).

    ``on_step(result, state)`` is called after each committed step.
    """
    settings = settings or Settings()
    results, last = [], state
    for res, last in steps(problem, settings, state):
        results.append(res)
        if on_step is not None:
            on_step(res, last)
    final = last.points if last is not None else problem.points.copy()
    return Result(results, final, settings, last)


# -- Newton ---------------------------------------------------------------------------------
def newton_step(
    problem: Problem, stage: Stage, method: Method, state: RunState, n: int, s: float, cuts: int,
    dt: float | None = None,
) -> tuple[StepResult, RunState]:  # fmt: skip
    """One step by Newton iterations; halves the increment (and its duration ``dt`` [s])
    up to ``cuts`` times.

    At finite strain an increment that fails is first retried without the free nodes that
    the point functions reach only with their tails (:func:`weak_free_nodes`)."""
    try:
        return newton_increment(problem, stage, method, state, n, s, dt=dt)
    except (NotConverged, PointsInvertedError) as exc:
        failure: SolverError = exc
    if method.settings.strain == "finite":
        try:
            return newton_increment(problem, stage, method, state, n, s, True, dt)
        except _NothingToLeaveOut:
            pass  # the first failure stands
        except (NotConverged, PointsInvertedError) as exc:
            failure = exc
    if cuts == 0:
        lam = state.load_factor + (s if stage.ramped else 0.0)
        raise SolverError(
            f"step {n}: no equilibrium at load factor {lam:.6g} (increment {s:.3g} after "
            f"{method.settings.max_cutbacks} cut-backs): {failure}"
        ) from None
    half = None if dt is None else 0.5 * dt
    first, mid = newton_step(problem, stage, method, state, n, 0.5 * s, cuts - 1, half)
    second, end = newton_step(problem, stage, method, mid, n, 0.5 * s, cuts - 1, half)
    return _join(first, second), end


def newton_increment(
    problem: Problem,
    stage: Stage,
    method: Method,
    state: RunState,
    n: int,
    s: float,
    drop_weak: bool = False,
    dt: float | None = None,
) -> tuple[StepResult, RunState]:
    """One increment of factor ``s`` and duration ``dt`` [s] to equilibrium, committed
    (raises NotConverged); ``drop_weak``: without the weakly supported free nodes (finite
    strain)."""
    grid, kin, points = problem.grid, problem.kinematics, state.points
    clock = Clock()
    setup = _begin(problem, stage, method, state, n)
    inter, loc = setup.basis, setup.location
    fixed_K = None
    if method.settings.stiffness == "kconst":  # the initial FE stiffness, a fixed tangent
        fixed_K, active_nodes, _ = method.stiffness.matrix(
            grid, points, loc, inter, kin, method.materials
        )
    else:  # tangents re-assembled: the last increment's freed arrays go back first
        heap.trim()  # (as in the paper step)
        active_nodes = inter.touched_nodes(grid.n_nodes)
    active_cells = grid.cells_within(active_nodes)
    trac = [(t, marker_interactions(grid, t.markers, active_cells)) for t in setup.tractions]
    lam = state.load_factor + s if stage.ramped else state.load_factor
    f_held, held_pairs = held_force(setup, kin, grid, points, active_cells)
    f_ext = lam * external_force(stage, kin, grid.n_nodes, inter, points, trac) + f_held
    dofs, values = prescribed(stage, s)
    C, g, rows = surface_constraints(grid, setup.surfaces, active_cells, s)
    weak = np.zeros(grid.n_nodes, dtype=bool)
    if drop_weak:
        if fixed_K is None:
            weak = weak_free_nodes(inter, points.volume, active_nodes, dofs, C)
        if not weak.any():
            raise _NothingToLeaveOut("no weakly supported free node", [])
        active_nodes = active_nodes & ~weak
    strain = method.strain_operator.interactions(grid, inter, points.position, loc, active_nodes)
    clock.lap("basis")
    con = StepConstraints(grid.n_dofs, dofs, values, active_nodes, C, g)
    _check_strain_operator(method, strain, con, n, grid.element.name)
    clock.lap("loads")
    average = None
    if method.settings.locking != "none":  # B-bar, F-bar: averages over the cells' points
        average = CellAverage.of(loc.cell, points.volume)
        check_cell_node_sets(
            strain, average, f"recovery {method.settings.recovery!r}", method.settings.locking
        )
    kind = FiniteIncrementSystem if method.settings.strain == "finite" else IncrementSystem
    system = kind(grid, kin, method, points, inter, strain, f_ext, fixed_K, average, dt)
    eq = solve_increment(system, con, f"step {n}, load factor {lam:.6g}")
    clock.lap("newton")
    for k, v in eq.timings.items():  # where the Newton time went
        clock.laps[f"newton_{k}"] = v
    t = eq.trial
    du = t.du.reshape(-1, 2)
    motion = point_motion(inter, kin, du, points.position, _deformed(method, points))
    surfaces, cell = setup.surfaces, loc.cell
    del setup, inter, loc, strain, system, average  # the step's functions, before the new points
    if fixed_K is None:  # the last tangent's reduced matrix: never factorised again
        method.linear.forget(release=method.settings.memory == "low")
    new = new_points(method, grid, points, motion, du, t.dstrain, t.stress, t.state, n)
    start, incr = move_markers(surfaces, rows, du)
    clock.lap("update")
    split = np.cumsum([m.shape[0] for m in start])[:-1]
    res = StepResult(
        n, points.position, cell, t.dstrain, t.stress - points.stress, t.stress, du,
        active_nodes.copy(), con.n_unknowns, eq.history[-1], con.ignored_prescribed, start,
        incr, clock.laps, lam, eq.iterations, eq.history, 1, eq.reactions,
        np.split(eq.multipliers, split) if start else [], dropped_motion=con.dropped_motion,
        weak_nodes=int(np.count_nonzero(weak)),
        weak_load=(_left_out_force(t.residual, weak, f_ext, eq.reactions, eq.multipliers)
                   if weak.any() else 0.0),
    )  # fmt: skip
    return res, _end_state(state, new, start, incr, trac, held_pairs, du, lam)


def _deformed(method: Method, points: MaterialPoints) -> FloatArray | None:
    """The domains for :func:`point_motion` to deform with the motion, when the basis
    deforms them by ΔF (its ``update_domain`` is then not called)."""
    return points.domain if getattr(method.basis, "deforms_domain", False) else None


class _NothingToLeaveOut(NotConverged):
    """A retry without the weak nodes is pointless: there are none."""


#: a free node takes part in a finite-strain retry when its lumped volume Σ_p |N_a| V_p
#: reaches this fraction of the median point volume
SUPPORT_FLOOR = 1e-2


def _left_out_force(
    residual: FloatArray, weak: BoolArray, f_ext: FloatArray, reactions: FloatArray,
    multipliers: FloatArray,
) -> float:  # fmt: skip
    """Σ |r| at the left-out nodes over the forces the body carries, Σ |f_ext| + Σ |R| +
    Σ |λ| (loads, support reactions, surface-condition forces: a displacement-driven run
    has no external load): the out-of-balance force the step could not equilibrate there,
    relative to the loading."""
    total = float(np.abs(f_ext).sum() + np.abs(reactions).sum() + np.abs(multipliers).sum())
    left = float(np.abs(residual.reshape(-1, 2)[weak]).sum())
    return left / total if total > 0 else left


def weak_free_nodes(
    inter: Interactions,
    volume: FloatArray,
    active_nodes: BoolArray,
    dofs: IntArray,
    C: sp.csr_matrix | None,
) -> BoolArray:
    """(n_node,) bool: active nodes without a prescribed DOF or a surface condition whose
    lumped volume Σ_p |N_ap| V_p is below :data:`SUPPORT_FLOOR` of the median point volume.

    Wide functions (GIMP, CPDI, B-spline) reach such a node only with their tails — the
    surface of a bending beam.  It carries almost no stiffness, and at finite strain its
    Newton correction can grow to many metres (159 m on the cantilever of
    docs/finite-strain.md) so that the line search crawls.  An increment that fails is
    retried without these nodes (Δu = 0, their equations unsolved); the out-of-balance
    force left on them is reported (``StepResult.weak_load``) and the run warns when it is
    not negligible.
    """
    n = active_nodes.size
    lumped = np.bincount(
        inter.node.ravel(), weights=(np.abs(inter.N) * volume[:, None]).ravel(), minlength=n
    )
    floor = SUPPORT_FLOOR * float(np.median(volume)) if volume.size else 0.0
    held = np.zeros(n, dtype=bool)
    held[np.asarray(dofs, dtype=np.intp) // 2] = True
    if C is not None:
        held[np.unique(C.nonzero()[1]) // 2] = True
    return np.asarray(active_nodes & (lumped < floor) & ~held, dtype=bool)


def _begin(problem: Problem, stage: Stage, method: Method, state: RunState, n: int) -> StepSetup:
    held = [
        (st, lam, mk)
        for st, lam, mk in zip(problem.all_stages, state.held, state.held_markers, strict=False)
    ]
    return begin_step(
        problem, stage, method, state.points, state.surface_markers, state.traction_markers, n,
        held,
    )  # fmt: skip


def _end_state(
    state: RunState,
    points: MaterialPoints,
    start: list[FloatArray],
    incr: list[FloatArray],
    trac: list[tuple[SurfaceTraction, Interactions]],
    held_pairs: list[list[tuple[SurfaceTraction, Interactions]]],
    du: FloatArray,
    lam: float,
) -> RunState:
    return replace(
        state,
        points=points,
        surface_markers=[m + d for m, d in zip(start, incr, strict=True)],
        traction_markers=move_tractions(trac, du),
        held_markers=[move_tractions(p, du) for p in held_pairs],
        load_factor=lam,
    )


def _check_strain_operator(
    method: Method, strain: Interactions, con: StepConstraints, step: int, element: str
) -> None:
    """Refuse a strain operator that leaves free DOFs out of every strain (singular K)."""
    used = strain.touched_nodes(con.active_nodes.size)
    free_nodes = np.unique(con.free // 2)
    left = free_nodes[~used[free_nodes]]
    if left.size == 0:
        return
    st = method.settings
    hint = (
        "; the 8-node sub-region form never uses mid-side nodes: set the cmpm q8 option to "
        "'quartic17'"
        if element == "q8"
        and st.recovery == "cmpm"
        and st.recovery_options.get("q8", "serendipity8") == "serendipity8"
        else ""
    )
    msg = (
        f"leaves {left.size} node(s) with free DOFs (first #{left[0]}) out of every strain, so the "
        f"tangent is singular and the strain cannot drive the material{hint}"
    )
    if step == 1:
        raise CmpmInputError("recovery", st.recovery, msg)
    raise SolverError(f"step {step}: recovery {st.recovery!r} {msg}")


def _join(a: StepResult, b: StepResult) -> StepResult:
    """One step result from two consecutive sub-steps."""
    timings = {k: a.timings.get(k, 0.0) + b.timings.get(k, 0.0) for k in {*a.timings, *b.timings}}
    return replace(
        b,
        position=a.position,
        cell=a.cell,
        dstrain=a.dstrain + b.dstrain,
        dstress=a.dstress + b.dstress,
        du=a.du + b.du,
        known=a.known & b.known,
        surfaces=a.surfaces,
        surface_du=[x + y for x, y in zip(a.surface_du, b.surface_du, strict=True)],
        timings=timings,
        iterations=a.iterations + b.iterations,
        history=a.history + b.history,
        substeps=a.substeps + b.substeps,
        dropped_motion=max(a.dropped_motion, b.dropped_motion),
        weak_nodes=max(a.weak_nodes, b.weak_nodes),
        weak_load=max(a.weak_load, b.weak_load),
    )


# -- the paper's one-solve step ---------------------------------------------------------------
def paper_step(
    problem: Problem, stage: Stage, method: Method, state: RunState, n: int, s: float
) -> tuple[StepResult, RunState]:
    """One linear solve on the incremental right-hand side (linear elasticity)."""
    grid, kin, settings, points = problem.grid, problem.kinematics, method.settings, state.points
    clock = Clock()
    setup = _begin(problem, stage, method, state, n)
    loc, inter = setup.location, setup.basis
    clock.lap("locate")
    # a fresh matrix (knon) is spent on the reduced one and goes before the factorisation;
    # one kept across steps (kconst, or a strategy that does not say) is left untouched
    spent = bool(getattr(method.stiffness, "fresh", False))
    if spent:  # the last step's freed arrays go back to the system before this one's K:
        heap.trim()  # −70 MiB at the peak of a 10⁶-point step, ~0.03 s of fresh pages
    K, active_nodes, _ = method.stiffness.matrix(grid, points, loc, inter, kin, method.materials)
    # markers use the FE functions of a cell only if all its nodes carry stiffness
    active_cells = grid.cells_within(active_nodes)
    clock.lap("assembly")
    trac = [(t, marker_interactions(grid, t.markers, active_cells)) for t in setup.tractions]
    f_unit = external_force(stage, kin, grid.n_nodes, inter, points, trac)
    f_held, held_pairs = held_force(setup, kin, grid, points, active_cells)
    f = s * f_unit if stage.ramped else np.zeros_like(f_unit)  # held loads add no increment
    if settings.rhs == "equilibrium":  # r = f_ext^{n+1} − f_int^n
        if settings.integration == "gauss":
            f_int = gauss_internal_force(grid, kin, inter, loc.cell, points.stress, points.volume)
        else:
            f_int = internal_force(
                inter, kin, points.position, points.stress, points.volume, grid.n_nodes
            )
        f = f + state.load_factor * f_unit + f_held - f_int.ravel()
    dofs, values = prescribed(stage, s)
    C, g, rows = surface_constraints(grid, setup.surfaces, active_cells, s)
    clock.lap("loads")
    # the elastic stiffness Σ Bᵀ D B V is symmetric
    con, A, rhs = reduced_system(K, f, dofs, values, active_nodes, C, g, method.linear, True, spent)
    del K
    surfaces = setup.surfaces
    del setup
    low = settings.memory == "low"
    if low:  # not held across the factorisation (the peak): made again after it
        del inter, loc
        heap.trim()  # and what the step freed goes back to the system first
    sol = solve_reduced(con, A, rhs, method.linear, grid.nodes)
    del A
    if spent:  # never factorised again: its reduced matrix goes before the point update
        method.linear.forget(release=low)
    clock.lap("solve")
    if low:
        loc, inter = point_functions(problem, method, points, n)
        clock.lap("basis")
    ctx = RecoveryContext(grid, kin, inter, points.position, points.volume, loc, sol.known, sol.du)
    dstrain = method.recovery.strain(ctx)
    motion = point_motion(inter, kin, sol.du, points.position, _deformed(method, points))
    # the step's basis functions and location (~160 MB at 10⁶ points) go before the
    # stresses and the new points are made (the peak of a run's memory: the factor is
    # held for the next step)
    cell = loc.cell
    del inter, loc, ctx
    stress, mat_state, _ = method.materials.update(
        points.stress, dstrain, points.state, points.material
    )
    new = new_points(method, grid, points, motion, sol.du, dstrain, stress, mat_state, n)
    start, incr = move_markers(surfaces, rows, sol.du)
    clock.lap("recovery_update")
    lam = state.load_factor + s if stage.ramped else state.load_factor
    res = StepResult(
        n, points.position, cell, dstrain, stress - points.stress, stress, sol.du, sol.known,
        sol.n_unknowns, sol.residual, sol.ignored_prescribed, start, incr, clock.laps, lam,
        dropped_motion=sol.dropped_motion,
    )  # fmt: skip
    return res, _end_state(state, new, start, incr, trac, held_pairs, sol.du, lam)
