"""Newton–Raphson equilibrium iterations of one load increment.

The residual is r(Δu) = f_ext^{n+1} − f_int(Δu) with

  Δε_p = B*_p Δu                         (the strain operator: basis or CMPM composite)
  σ_p, state_p, D_p = update(σ_p^n, Δε_p, state_p^n)   (always from the committed state)
  f_int = Σ_p B_pᵀ σ_p V_p^n             (material-point integration, start-of-step
                                          positions and volumes)

and the consistent tangent K = ∂f_int/∂Δu = Σ_p B_pᵀ D_p B*_p V_p (Petrov–Galerkin when
B* ≠ B).  Each iteration solves the reduced system of
:class:`~cmpm.constraints.StepConstraints` (inhomogeneous at the first iteration), then a
backtracking line search on the reduced residual norm.  Convergence: ‖Tᵀ r_f‖ /
(‖f_ext‖ + ‖reactions‖) below the residual tolerance, or (from the second iteration) the
correction ‖δu‖ / ‖Δu‖ below the correction tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .._types import FloatArray
from ..assembly import TangentReuse, internal_force, petrov_galerkin_stiffness
from ..assembly import stiffness as assemble_stiffness
from ..basis.base import Interactions
from ..constraints import StepConstraints
from ..errors import SolverError
from ..grid.structured import StructuredGrid
from ..kinematics import Kinematics
from ..locking import (
    CellAverage,
    bbar_stiffness,
    bbar_strain,
    bbar_stress,
)
from ..points import MaterialPoints
from .linear import INEXACT_LIMIT, RESIDUAL_LIMIT, Factorization, check_residual
from .step import Clock, Method, PointsInvertedError

#: Armijo constant and the number of step lengths the backtracking line search tries
#: (α = 1, 1/2, … 1/128)
ARMIJO = 1e-4
LINE_TRIALS = 8


class NotConverged(SolverError):
    """Newton did not converge within the iteration limit (the increment may be cut)."""

    def __init__(self, message: str, history: list[float]) -> None:
        super().__init__(message)
        self.history = history


@dataclass
class Trial:
    """The response of the points to a trial increment Δu (nothing is committed)."""

    du: FloatArray  # (n_dof,)
    dstrain: FloatArray  # (n, 4)
    stress: FloatArray  # (n, 4)
    state: dict[str, FloatArray]
    D: FloatArray  # (4, 4) or (n, 4, 4)
    f_int: FloatArray  # (n_dof,)
    residual: FloatArray  # (n_dof,) f_ext − f_int
    finite: object | None = None  # what a finite-strain tangent needs (solver.finite)
    inverted: int = 0  # points this trial would turn inside out (det ΔF <= 0)
    norm: float | None = None  # ‖Tᵀ r_f‖ once asked for (:func:`residual_norm`)
    reduced: FloatArray | None = None  # Tᵀ r_f once asked for (:func:`reduced_residual`)


def reduced_residual(con: StepConstraints, trial: Trial) -> FloatArray:
    """``con.reduce_vector(trial.residual)`` (n_unknowns,), formed once per trial: its norm
    and the next correction's right-hand side are both made from it."""
    if trial.reduced is None:
        trial.reduced = con.reduce_vector(trial.residual)
    return trial.reduced


def residual_norm(con: StepConstraints, trial: Trial) -> float:
    """``con.residual_norm(trial.residual)``, formed once per trial: an iteration asks for
    it up to four times (its line search, the convergence test, the next line search).

    Infinite for a trial that inverts points: its residual is infinite everywhere, and
    through surface constraints (Tᵀ r_f sums entries of both signs) it would reduce to
    NaN, which no comparison can rank."""
    if trial.norm is None:
        trial.norm = (
            float("inf") if trial.inverted else float(np.linalg.norm(reduced_residual(con, trial)))
        )
    return trial.norm


@dataclass
class Equilibrium:
    """A converged increment."""

    trial: Trial
    iterations: int
    history: list[float]
    reactions: FloatArray  # (n_node, 2)
    multipliers: FloatArray  # (m,)
    timings: dict[str, float] = field(default_factory=dict)


@dataclass
class IncrementSystem:
    """One increment's discretisation: residual and tangent at fixed geometry."""

    grid: StructuredGrid
    kinematics: Kinematics
    method: Method
    points: MaterialPoints  # committed state at the start of the increment
    basis: Interactions  # test functions B (and the integration of f_int)
    strain: Interactions  # trial functions B* of the strain operator
    f_ext: FloatArray  # (n_dof,) total external force at the end of the increment
    fixed_tangent: sp.csr_matrix | None = None  # kconst under Newton
    average: CellAverage | None = None  # B-bar: the cells' volumetric averages
    dt: float | None = None  # the increment's duration [s] (viscoplastic materials)
    # what the tangents of this increment share (band order, B-bar cell averages)
    reuse: TangentReuse = field(default_factory=TangentReuse, repr=False)

    @property
    def petrov_galerkin(self) -> bool:
        """Whether B* differs from B."""
        return self.strain is not self.basis

    @property
    def symmetric(self) -> bool:
        """Whether the tangent is symmetric."""
        if self.fixed_tangent is not None:
            return True
        elastic = self.method.settings.tangent == "elastic"
        return not self.petrov_galerkin and (elastic or self.method.materials.symmetric_tangent)

    def evaluate(self, du: FloatArray) -> Trial:
        """Strain, stress update from the committed state, internal force and residual."""
        p, kin = self.points, self.kinematics
        nodal = du.reshape(-1, 2)
        dstrain = kin.strain_at(self.strain, nodal, p.position)
        if self.average is not None:
            dstrain = bbar_strain(dstrain, self.average)
        stress, state, D = self.method.materials.update(
            p.stress, dstrain, p.state, p.material, self.dt
        )
        sig_f = stress if self.average is None else bbar_stress(stress, self.average)
        f_int = internal_force(
            self.basis, kin, p.position, sig_f, p.volume, self.grid.n_nodes
        ).ravel()
        return Trial(du, dstrain, stress, state, D, f_int, self.f_ext - f_int)

    def tangent(self, trial: Trial) -> sp.csr_matrix:
        """K = Σ_p B_pᵀ D_p B*_p V_p with the consistent or elastic D (or the fixed K)."""
        if self.fixed_tangent is not None:
            return self.fixed_tangent
        p = self.points
        D = (
            trial.D
            if self.method.settings.tangent == "consistent"
            else self.method.materials.elastic_tangents(p.material)
        )
        if self.average is not None:
            return bbar_stiffness(
                self.basis, self.strain, self.kinematics, p.position, D, p.volume,
                self.average, self.grid.n_dofs, self.grid, self.reuse,
            )  # fmt: skip
        if self.petrov_galerkin:
            return petrov_galerkin_stiffness(
                self.basis, self.strain, self.kinematics, p.position, D, p.volume,
                self.grid.n_dofs,
            )  # fmt: skip
        return assemble_stiffness(
            self.basis, self.kinematics, p.position, D, p.volume, self.grid.n_dofs, self.grid,
            self.reuse,
        )  # fmt: skip


def relative_residual(system: IncrementSystem, con: StepConstraints, trial: Trial) -> float:
    """‖Tᵀ r_f‖ / (‖f_ext‖ + ‖reactions‖ + ‖multipliers‖) (falls back to ‖f_int‖); infinite
    for a trial that inverts points (even when every DOF is prescribed)."""
    if trial.inverted:
        return float("inf")
    R, lam = con.reactions(trial.residual)
    scale = float(np.linalg.norm(system.f_ext) + np.linalg.norm(R) + np.linalg.norm(lam))
    if scale == 0.0:
        scale = float(np.linalg.norm(trial.f_int))
    norm = residual_norm(con, trial)
    return norm / scale if scale > 0 else norm


def solve_increment(system: IncrementSystem, con: StepConstraints, label: str) -> Equilibrium:
    """Iterate to equilibrium from Δu = 0; raises :class:`NotConverged`.

    ``label`` names the increment in messages (step, load factor).
    """
    st = system.method.settings
    clock = Clock()
    trial = system.evaluate(np.zeros(system.grid.n_dofs))
    clock.lap("residual")
    history: list[float] = []
    K: sp.csr_matrix | None = None
    fac: Factorization | None = None
    if not con.inhomogeneous:
        res0 = relative_residual(system, con, trial)
        if res0 <= st.residual_tolerance:  # already in equilibrium (a K0 state, a rest)
            return _done(con, trial, 0, [res0], clock)
    for it in range(1, st.max_iterations + 1):
        first = it == 1
        refresh = st.refresh == "iteration" and system.fixed_tangent is None
        try:
            if fac is None or refresh:
                K = system.tangent(trial)
                clock.lap("tangent")
                fac = _factor(system, con, K)
                clock.lap("factorize")
            assert K is not None
            # past the first correction the prescribed values are in Δu: Tᵀ r_f alone
            if first:
                rhs = con.reduce_vector(trial.residual, K, True)
            else:
                rhs = reduced_residual(con, trial)
            # elastic: the residual check detects an unsupported body; plastic: an
            # inexact correction (a tangent near a mechanism) still leads to equilibrium
            limit = RESIDUAL_LIMIT if _elastic_tangent(system) else INEXACT_LIMIT
            v, lin_res = fac.solve(rhs, limit)
            check_residual(fac.name, lin_res, st.tolerance, limit)
        except SolverError as exc:
            if _elastic_tangent(system):
                raise  # an elastic stiffness is singular: the body is not supported
            # a plastic tangent can be singular at a corner of the surface or in a mechanism:
            # a smaller increment may avoid the state, so let the step be cut back
            raise NotConverged(f"{label}: iteration {it}: {exc}", history) from None
        d = con.expand(v, first)
        clock.lap("solve")
        alpha, new = 1.0, system.evaluate(trial.du + d)
        if st.line_search and not first:  # the first correction carries the prescribed values
            alpha, new = _line_search(system, con, trial, d, new)
        clock.lap("residual")
        corr = alpha * float(np.linalg.norm(d)) / max(float(np.linalg.norm(new.du)), 1e-300)
        trial = new
        res = relative_residual(system, con, trial)
        history.append(res)
        if not np.isfinite(res):
            break
        if res <= st.residual_tolerance or (it >= 2 and corr <= st.correction_tolerance):
            return _done(con, trial, it, history, clock)
    if trial.inverted:
        raise PointsInvertedError(
            f"{label}: iteration {len(history)}: {trial.inverted} material point(s) would "
            "invert (det ΔF <= 0)"
        )
    raise NotConverged(
        f"{label}: Newton did not converge in {st.max_iterations} iterations; relative "
        f"residuals {', '.join(f'{h:.2e}' for h in history)}",
        history,
    )


def _elastic_tangent(system: IncrementSystem) -> bool:
    """Whether the tangent is an elastic stiffness (linear materials, the elastic tangent
    kind or the fixed kconst tangent), whose singularity no smaller increment can cure; at
    finite strain only the fixed one is (the tangent depends on the deformed state)."""
    m = system.method
    if system.fixed_tangent is not None:
        return True
    if m.settings.strain == "finite":  # the geometric stiffness changes with the increment
        return False
    return bool(m.materials.linear or m.settings.tangent == "elastic")


def _factor(system: IncrementSystem, con: StepConstraints, K: sp.csr_matrix) -> Factorization:
    """Factorise the reduced tangent through the run's solver, which hands back its factor
    while the matrix is unchanged (kconst, modified Newton) and keeps the ordering while
    the pattern is (knon, a refreshed tangent)."""
    ls = system.method.linear
    modes = con.rigid_modes(system.grid.nodes) if ls.name == "pyamg" else None
    # a refreshed tangent is factorised once: Pardiso then gets only its upper triangle
    upper = system.symmetric and system.fixed_tangent is None
    return ls.factorize(ls.reduce(K, con, upper=upper), system.symmetric, modes)


def _line_search(
    system: IncrementSystem,
    con: StepConstraints,
    trial: Trial,
    d: FloatArray,
    full: Trial,
) -> tuple[float, Trial]:
    """Backtracking on φ(α) = ‖Tᵀ r_f(Δu + α d)‖ over α = 1, 1/2, … 2^−(LINE_TRIALS−1):
    the first α with φ ≤ (1 − c α) φ(0), else the α of the least finite φ tried (a trial
    that inverts points counts as infinite); α = 1 when every trial inverts points, which
    Newton then reports so that the increment is cut back."""
    phi0 = residual_norm(con, trial)
    alpha, cand = 1.0, full
    best = (float("inf"), 1.0, full)
    for k in range(LINE_TRIALS):
        if k:
            alpha *= 0.5
            cand = system.evaluate(trial.du + alpha * d)
        phi = residual_norm(con, cand)
        if np.isfinite(phi) and phi <= (1.0 - ARMIJO * alpha) * phi0:
            return alpha, cand
        if np.isfinite(phi) and phi < best[0]:
            best = (phi, alpha, cand)
    return best[1], best[2]


def _done(
    con: StepConstraints, trial: Trial, iterations: int, history: list[float], clock: Clock
) -> Equilibrium:
    R, lam = con.reactions(trial.residual)
    return Equilibrium(trial, iterations, history, R.reshape(-1, 2), lam, clock.laps)
