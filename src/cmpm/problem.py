"""The problem definition and the method settings of a quasi-static analysis."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ._types import FloatArray
from .constraints import PrescribedDisplacement, SurfaceDisplacement
from .errors import CmpmInputError, optional_positive, require_int, require_positive
from .grid.structured import StructuredGrid
from .kinematics import Kinematics
from .loads import NodalLoad, SurfaceTraction
from .materials.base import Material, MaterialSet, as_material_set
from .points import MaterialPoints

VOLUME_UPDATES = ("det_f", "linear")
SOLUTIONS = ("newton", "paper")
TANGENTS = ("consistent", "elastic")
REFRESH = ("iteration", "step")
LOCKING = ("none", "bbar", "fbar")
STRAINS = ("small", "finite")
MEMORY = ("fast", "low")
#: recoveries that can be the strain operator of a Newton step (interaction recoveries)
STRAIN_OPERATORS = ("standard", "cmpm")
RHS_FORMS = ("incremental", "equilibrium")
INTEGRATIONS = ("mp", "gauss")


@dataclass(frozen=True)
class GeostaticStress:
    """A K0 initial stress set at the start of a stage (geostatic procedure).

    σ_v = −γ (y_s − y), σ_h = σ_θ = K0 σ_v, no shear, at every material point, where γ is
    ``unit_weight`` or, when not given, the point's density × |g_y| of the stage's gravity
    (one unit weight above each point: exact for a uniform layer).

    Attributes
    ----------
    surface : y_s, the level of the ground surface [m].
    K0 : coefficient of earth pressure at rest (> 0).
    unit_weight : γ [kN/m³], optional.
    """

    surface: float
    K0: float
    unit_weight: float | None = None

    def __post_init__(self) -> None:
        if not np.isfinite(self.surface):
            raise CmpmInputError("surface", self.surface, "must be a finite level")
        require_positive("K0", self.K0)
        if self.unit_weight is not None:
            require_positive("unit_weight", self.unit_weight)

    def stress(self, points: MaterialPoints, gravity: FloatArray) -> FloatArray:
        """(n, 4) initial stresses of ``points`` under the stage's ``gravity`` (2,) [kPa]."""
        if self.unit_weight is not None:
            gamma = np.full(points.n, float(self.unit_weight))
        else:
            gamma = points.mass / points.volume * abs(float(gravity[1]))
        sv = -gamma * (self.surface - points.position[:, 1])
        out = np.zeros((points.n, 4))
        out[:, 0] = out[:, 2] = self.K0 * sv
        out[:, 1] = sv
        return out


@dataclass
class Stage:
    """One stage of an analysis: its conditions, loads, steps and Newton settings.

    Loads are increments per step (times ``scale``) on top of the loads of the earlier
    stages, which stay applied at the level they reached (re-evaluated on the current
    configuration).  Conditions are this stage's only: a support of an earlier stage that
    should stay must be listed again (increment 0 holds the displacement reached).

    Attributes
    ----------
    n_steps : steps of the stage (>= 1; 0 allowed with ``initial_stress``).
    displacements, surfaces, loads, tractions, gravity, body_force, scale : as in
        :class:`Problem`.
    initial_stress : a :class:`GeostaticStress` set at the start of the stage.  The
        stage's loads are then applied at once (they are what the initial stress carries)
        and its steps add no load: they only restore equilibrium (no iteration is needed
        when the initial stress balances the loads).
    settings : method settings for this stage (default: the run's).
    name : a label for reports.
    strength_reduction : the stage of a staged factor of safety
        (:func:`cmpm.strength.factor_of_safety`): no loads; its steps ramp the strength
        reduction from 1 to F after the earlier stages.  A plain run keeps F = 1 (its
        steps only hold equilibrium).
    time_step : duration of each step [s] (a cut-back halves it with the increment); what
        a viscoplastic material (``relaxation_time``) integrates over.  None: no time.
    """

    n_steps: int = 1
    displacements: list[PrescribedDisplacement] = field(default_factory=list)
    surfaces: list[SurfaceDisplacement] = field(default_factory=list)
    loads: list[NodalLoad] = field(default_factory=list)
    tractions: list[SurfaceTraction] = field(default_factory=list)
    gravity: FloatArray = field(default_factory=lambda: np.zeros(2))
    body_force: FloatArray = field(default_factory=lambda: np.zeros(2))
    scale: FloatArray | None = None
    initial_stress: GeostaticStress | None = None
    settings: Settings | None = None
    name: str = ""
    strength_reduction: bool = False
    time_step: float | None = None

    def __post_init__(self) -> None:
        self.n_steps = require_int("steps", self.n_steps, 0 if self.initial_stress else 1)
        self.time_step = check_time_step(self.time_step)
        if self.scale is None:
            self.scale = np.ones(self.n_steps)
        self.scale = np.asarray(self.scale, float)
        if self.scale.shape != (self.n_steps,):
            raise CmpmInputError("scale", self.scale.shape, f"need {self.n_steps} factors")
        if not np.all(np.isfinite(self.scale)):
            raise CmpmInputError("scale", "non-finite", "step factors must be finite")
        self.body_force = np.asarray(self.body_force, float).reshape(2)
        self.gravity = np.asarray(self.gravity, float).reshape(2)

    @property
    def ramped(self) -> bool:
        """Whether the loads grow with the steps (False: applied at once, K0 stage)."""
        return self.initial_stress is None

    def check(self, grid: StructuredGrid, kinematics: Kinematics) -> None:
        """Refuse tractions whose markers lie outside the grid."""
        for t in self.tractions:
            kinematics.check_positions(t.markers, "traction marker")
            grid.locate(t.markers)


@dataclass
class Problem:
    """Everything that defines the physical problem.

    Attributes
    ----------
    grid, points, kinematics
        Background grid, initial material points, analysis type.
    material : a Material, or a list of them indexed by the points' material ids
        (``MaterialPoints.material``); kept as given, :attr:`materials` is the set.
    displacements : list of PrescribedDisplacement
        Conditions on grid nodes, Δu per step.
    surfaces : list of SurfaceDisplacement
        Conditions on material surfaces (docs/algorithm.md), Δu per step.
    loads : list of NodalLoad
        Nodal force increments per step.
    tractions : list of SurfaceTraction
        Traction increments per step on material surfaces.
    gravity : (2,) array
        Gravity increment per step [m/s²], acting on the point masses.
    body_force : (2,) array
        Body-force increment per step [kN/m³] acting on the current volumes.
    n_steps : int
        Number of load/displacement steps.
    scale : (n_steps,) array, optional
        Factor on every increment at each step (default 1).
    initial_stress : GeostaticStress, optional
        K0 stress at the start of the first stage (see :class:`Stage`).
    stages : list of Stage
        Stages after the first, which is defined by the fields above.
    settings : Settings, optional
        Method settings of the first stage (default: the run's).
    time_step : float, optional
        Duration of a step of the first stage [s] (see :class:`Stage`).
    """

    grid: StructuredGrid
    points: MaterialPoints
    kinematics: Kinematics
    material: Material | Sequence[Material] | MaterialSet
    displacements: list[PrescribedDisplacement] = field(default_factory=list)
    surfaces: list[SurfaceDisplacement] = field(default_factory=list)
    loads: list[NodalLoad] = field(default_factory=list)
    tractions: list[SurfaceTraction] = field(default_factory=list)
    gravity: FloatArray = field(default_factory=lambda: np.zeros(2))
    body_force: FloatArray = field(default_factory=lambda: np.zeros(2))
    n_steps: int = 1
    scale: FloatArray | None = None
    initial_stress: GeostaticStress | None = None
    stages: list[Stage] = field(default_factory=list)
    settings: Settings | None = None
    time_step: float | None = None

    def __post_init__(self) -> None:
        self.materials = as_material_set(self.material)
        self.materials.check_ids(self.points.material)
        self.time_step = check_time_step(self.time_step)
        first = self._first_stage()
        self.n_steps, self.scale = first.n_steps, first.scale
        self.gravity, self.body_force = first.gravity, first.body_force
        for st in self.all_stages:
            st.check(self.grid, self.kinematics)
        viscous = self.materials.viscous
        timeless = [
            k for k, st in enumerate(self.all_stages) if st.n_steps and st.time_step is None
        ]
        if viscous and timeless:
            name = getattr(self.materials.materials[viscous[0]], "name", "?")
            raise CmpmInputError(
                "time_step", None,
                f"material #{viscous[0]} ({name}) has a relaxation time: give the duration "
                f"of a step [s] (stage #{timeless[0]} has none)",
            )  # fmt: skip
        self.kinematics.check_positions(self.points.position)
        self.grid.locate(self.points.position)  # raises if a point lies outside the grid

    def _first_stage(self) -> Stage:
        return Stage(
            self.n_steps, self.displacements, self.surfaces, self.loads, self.tractions,
            self.gravity, self.body_force, self.scale, self.initial_stress, self.settings,
            time_step=self.time_step,
        )  # fmt: skip

    @property
    def all_stages(self) -> list[Stage]:
        """The first stage (this problem's own conditions and loads), then :attr:`stages`."""
        return [self._first_stage(), *self.stages]

    @property
    def total_steps(self) -> int:
        """Steps of all stages."""
        return sum(s.n_steps for s in self.all_stages)


def check_time_step(value: object) -> float | None:
    """A step duration: None or a finite number > 0 [s]."""
    return optional_positive("time_step", value, "must be a finite number > 0 [s]")


@dataclass(frozen=True)
class Settings:
    """Method choices.

    Attributes
    ----------
    solution : ``newton`` (default: Newton–Raphson equilibrium iterations every step) or
        ``paper`` (one linear solve per step with the incremental right-hand side, as
        González Acosta et al. 2017; linear-elastic materials only)
    stiffness : ``kconst`` | ``knon``.  Under Newton, ``knon`` integrates the tangent at the
        material points; ``kconst`` keeps the FE stiffness of the initially filled cells
        as a fixed (initial-stiffness) tangent: modified Newton, factorised once per step
    basis : basis name (``standard``)
    recovery : the strain that drives the material: ``standard`` (the basis's, symmetric
        tangent) or ``cmpm`` (composite strain, Petrov–Galerkin tangent); in paper mode
        also ``dm`` and ``dm_cmpm``
    recovery_options : keyword options of the recovery (cmpm: ``layers``, ``variant``, ``q8``)
    solver : linear solver name (``superlu`` | ``auto`` | ...)
    volume_update : ``det_f`` (V ← V det ΔF) or ``linear`` (V ← V (1 + tr Δε)), docs/algorithm.md
    rhs : ``incremental`` (r = Δf_ext, default, docs/algorithm.md) or ``equilibrium``
        (r = f_ext^{n+1} − f_int^n, which corrects the drift of the previous steps)
    integration : ``mp`` (knon: stiffness at the material points) or ``gauss`` (knon: Gauss
        mapping, the cells' Gauss points scaled by their fill fraction,
        docs/bases-and-mappings.md); kconst always uses the Gauss points of the initially
        filled cells
    tolerance : relative residual of an iterative linear solver (``pyamg``)
    tangent : Newton: ``consistent`` (the algorithmic tangent of the material) or
        ``elastic`` (D_e at the points)
    refresh : Newton: re-form the tangent every ``iteration`` (full Newton) or once per
        ``step`` (modified Newton, one factorisation per step)
    max_iterations : Newton iterations per step before the increment is cut
    residual_tolerance : convergence when ‖reduced residual‖ / (‖f_ext‖ + ‖reactions‖)
        falls to this
    correction_tolerance : or when ‖δu‖ / ‖Δu‖ falls to this (round-off floor), from the
        second iteration on
    line_search : backtracking line search on the residual norm
    max_cutbacks : times a step's increment may be halved before the run fails
    locking : ``none``, ``bbar`` or ``fbar`` (Newton, standard basis: the volumetric strain
        averaged over each cell, against the locking of Q4 under isochoric flow; B-bar in
        small strain, ``cmpm.locking``; F-bar, its finite-strain form, ``cmpm.solver.finite``)
    strain : ``small`` (incremental small strain, the default) or ``finite`` (updated
        Lagrangian with the deformation gradient, Hencky elasticity and the
        exponential-map return; Newton only, docs/finite-strain.md)
    memory : ``fast`` (default: a solver keeps what a later step can reuse) or ``low``: a
        re-assembled stiffness's Pardiso factor is freed after its step instead of being
        kept for its memory to be reused, and the paper step makes its basis functions
        again after the linear solve instead of holding them across it (10⁶-point knon:
        peak ~25 % lower, the step ~0.3 s slower; docs/performance.md)
    """

    stiffness: str = "kconst"
    basis: str = "standard"
    recovery: str = "standard"
    recovery_options: dict[str, object] = field(default_factory=dict)
    solver: str = "superlu"
    volume_update: str = "det_f"
    rhs: str = "incremental"
    integration: str = "mp"
    tolerance: float = 1e-12
    solution: str = "newton"
    tangent: str = "consistent"
    refresh: str = "iteration"
    max_iterations: int = 25
    residual_tolerance: float = 1e-9
    correction_tolerance: float = 1e-12
    line_search: bool = True
    max_cutbacks: int = 5
    locking: str = "none"
    strain: str = "small"
    memory: str = "fast"

    def __post_init__(self) -> None:
        for name, allowed in (
            ("solution", SOLUTIONS),
            ("tangent", TANGENTS),
            ("refresh", REFRESH),
            ("memory", MEMORY),
        ):
            if getattr(self, name) not in allowed:
                raise CmpmInputError(name, getattr(self, name), f"one of {allowed}")
        require_int("max_iterations", self.max_iterations, 1)
        require_int("max_cutbacks", self.max_cutbacks, 0)
        for name in ("residual_tolerance", "correction_tolerance"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, float | int) and 0.0 < v < 1.0):
                raise CmpmInputError(name, v, "must be a number in (0, 1)")
        if not isinstance(self.line_search, bool):
            raise CmpmInputError("line_search", self.line_search, "must be true or false")
        if self.locking not in LOCKING:
            raise CmpmInputError("locking", self.locking, f"one of {LOCKING}")
        if self.locking != "none":
            name = "B-bar" if self.locking == "bbar" else "F-bar"
            if self.solution != "newton":
                raise CmpmInputError(
                    "locking", self.locking,
                    f"needs solution = 'newton' (the paper mode has no {name})",
                )  # fmt: skip
            if self.basis != "standard":
                raise CmpmInputError(
                    "locking",
                    self.locking,
                    f"needs the standard basis (one node set per cell), not {self.basis!r}",
                )
            wanted = "small" if self.locking == "bbar" else "finite"
            if self.strain != wanted:
                other = "fbar" if self.locking == "bbar" else "bbar"
                raise CmpmInputError(
                    "locking", self.locking,
                    f"is the {wanted}-strain operator; with strain = {self.strain!r} use "
                    f"locking = {other!r}",
                )  # fmt: skip
        if self.solution == "newton":
            if self.rhs != "incremental":
                raise CmpmInputError(
                    "rhs",
                    self.rhs,
                    "applies to solution = 'paper' only (Newton always iterates on f_ext - f_int)",
                )
            if self.recovery not in STRAIN_OPERATORS:
                raise CmpmInputError(
                    "recovery",
                    self.recovery,
                    "cannot drive the material under Newton: double mapping changes the "
                    "discrete equilibrium and has no consistent tangent (it stagnates); use "
                    f"one of {', '.join(STRAIN_OPERATORS)}, or the paper solution mode",
                )
            if self.integration == "gauss":
                raise CmpmInputError(
                    "integration",
                    self.integration,
                    "Gauss mapping is not available under Newton: its stiffness is not the "
                    "derivative of its internal force (Newton stagnates); use integration = "
                    "'mp', or the paper solution mode",
                )
        if self.strain not in STRAINS:
            raise CmpmInputError("strain", self.strain, f"one of {STRAINS}")
        if self.strain == "finite":
            for key, value, ok, why in (
                ("solution", self.solution, "newton", "the paper's one-solve step is linear"),
                ("volume_update", self.volume_update, "det_f", "volumes follow V = det F V0"),
            ):
                if value != ok:
                    raise CmpmInputError(
                        "strain", "finite", f"needs {key} = {ok!r}, not {value!r}: {why}"
                    )
        if self.volume_update not in VOLUME_UPDATES:
            raise CmpmInputError("volume_update", self.volume_update, f"one of {VOLUME_UPDATES}")
        if self.rhs not in RHS_FORMS:
            raise CmpmInputError("rhs", self.rhs, f"one of {RHS_FORMS}")
        if not (isinstance(self.tolerance, float | int) and 0.0 < float(self.tolerance) < 1.0):
            raise CmpmInputError("tolerance", self.tolerance, "must be a number in (0, 1)")
        if self.integration not in INTEGRATIONS:
            raise CmpmInputError("integration", self.integration, f"one of {INTEGRATIONS}")
        # every name is checked here, before any computation
        from .basis.base import BASES
        from .recovery.base import RECOVERIES
        from .solver.linear import resolve_solver
        from .stiffness import STIFFNESS

        if self.stiffness not in ("kconst", "knon"):
            STIFFNESS.get(self.stiffness)  # the error lists what is registered
        STIFFNESS.get(self.stiffness_strategy)
        BASES.get(self.basis)
        try:
            RECOVERIES.get(self.recovery, **self.recovery_options)
        except TypeError as exc:
            raise CmpmInputError(
                "recovery options",
                self.recovery_options,
                f"not accepted by {self.recovery!r}: {exc}",
            ) from None
        resolve_solver(self.solver)

    @property
    def stiffness_strategy(self) -> str:
        """Registry name of the stiffness used: kconst, knon or knon_gauss."""
        return (
            "knon_gauss"
            if self.stiffness == "knon" and self.integration == "gauss"
            else self.stiffness
        )
