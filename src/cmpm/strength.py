"""Strength reduction: the factor of safety as the factor F by which the strength must be
divided for the body to stop finding equilibrium (Griffiths & Lane 1999).

Every trial is a complete run of the problem with reduced strength: Mohr–Coulomb and
Drucker–Prager c/F, tan φ/F and tan ψ/F (their residual values too), Tresca su/F, von
Mises σ_y/F; elastic constants unchanged.  A trial **fails** when its Newton iterations
find no equilibrium within the iteration limit after the allowed cut-backs (a mechanism
has formed), or when its largest point displacement exceeds ``max_displacement`` (a
jump of the monitored displacement).  F is bracketed between a stable ``lo`` and a
failing ``hi`` and bisected until hi − lo <= ``tolerance``; the factor of safety is the
largest stable F (a lower estimate, within the tolerance).  At finite strain the
displacement limit is required: a slope can slump into a new equilibrium, which
non-convergence alone would count as stable.

**After other stages.**  When the problem's last stage is a strength-reduction stage
(``[[stages]] type = "strength_reduction"``), the earlier stages (an initial stress, a
gravity loading, an excavation) run once at full strength; every trial then starts from
their end state and ramps the reduction over the stage's n steps, F_i = 1 + (F − 1) i/n.
A step without equilibrium is cut back by halving its strength increment (up to
``max_cutbacks`` times); the displacement measured is the one during the reduction.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .errors import CmpmInputError, SolverError
from .grid.structured import PointsOutsideGridError
from .materials.base import MaterialSet, as_material_set
from .problem import Problem, Settings


def _angle(deg: float, F: float) -> float:
    return math.degrees(math.atan(math.tan(math.radians(deg)) / F))


def reduced(material: Any, F: float) -> Any:
    """``material`` with its strength divided by F (see the module); others unchanged."""
    name = getattr(material, "name", "")
    if name in ("mohr_coulomb", "drucker_prager"):
        out = replace(material, c=material.c / F, phi=_angle(material.phi, F),
                      psi=_angle(material.psi, F))  # fmt: skip
        soft = getattr(material, "softening", None)
        if soft is not None:
            out = replace(out, softening=replace(soft, c=soft.c / F, phi=_angle(soft.phi, F),
                                                 psi=_angle(soft.psi, F)))  # fmt: skip
        return out
    if name == "tresca":
        return replace(material, su=material.su / F)
    if name == "von_mises":
        return replace(material, sigma_y=material.sigma_y / F)
    return material


@dataclass(frozen=True)
class Trial:
    """One run at factor F: whether it found equilibrium every step, its largest point
    displacement at the end (or when it stopped) [m], Newton iterations, seconds."""

    factor: float
    converged: bool
    max_displacement: float
    iterations: int
    seconds: float
    message: str = ""


@dataclass(frozen=True)
class FactorOfSafety:
    """The result: ``factor`` (the largest stable F), the final bracket and every trial
    in the order run; ``result`` is the run at ``factor`` (its mechanism: the points'
    equivalent plastic strain)."""

    factor: float
    bracket: tuple[float, float]
    trials: list[Trial] = field(default_factory=list)
    result: Any = None


def factor_of_safety(
    problem: Problem,
    settings: Settings | None = None,
    lo: float = 0.5,
    hi: float = 4.0,
    tolerance: float = 0.01,
    max_trials: int = 40,
    max_displacement: float = math.inf,
    on_trial: Callable[[Trial], None] | None = None,
) -> FactorOfSafety:
    """Bisect the strength-reduction factor between a stable ``lo`` and a failing ``hi``.

    Raises CmpmInputError when ``lo`` already fails (the body is unstable at that
    strength) or ``hi`` still stands (the factor of safety is above the bracket).
    """
    from .solver.quasistatic import run

    if not (0 < lo < hi) or not tolerance > 0:
        raise CmpmInputError(
            "strength reduction bracket", (lo, hi, tolerance), "need 0 < lo < hi, tolerance > 0"
        )
    settings = settings or Settings()
    strains = {(st.settings or settings).strain for st in problem.all_stages}
    if "finite" in strains and not math.isfinite(max_displacement):
        # a finite-strain body can slump into a new equilibrium: no equilibrium is lost, so
        # without a displacement limit the bisection would call a collapsed slope stable
        raise CmpmInputError(
            "max_displacement",
            max_displacement,
            "strength reduction at finite strain needs a displacement limit (case files: "
            "[strength_reduction] max_displacement = ... m): the slope can slump into a new "
            "equilibrium, so non-convergence alone overestimates the factor of safety",
        )
    base = as_material_set(problem.materials)
    if base.viscous:
        # the overstress of a viscous material carries any load for a while: no trial would
        # lose equilibrium, and the displacement would measure the trial's duration
        m = base.materials[base.viscous[0]]
        raise CmpmInputError(
            f"material #{base.viscous[0]} ({getattr(m, 'name', '?')}) relaxation_time",
            getattr(m, "relaxation_time", None),
            "strength reduction finds the collapse of the rate-independent model: remove "
            "relaxation_time for `cmpm fos`",
        )
    trials: list[Trial] = []
    results: dict[float, Any] = {}
    staged = bool(problem.stages) and problem.all_stages[-1].strength_reduction
    if staged:
        start = run(replace(problem, stages=problem.stages[:-1]), settings)
        reference = start.points.position
    else:
        reference = problem.points.position

    def attempt(F: float) -> bool:
        t0 = time.perf_counter()
        try:
            if staged:
                res = _ramp(problem, base, settings, start, F)
            else:
                mats = MaterialSet([reduced(m, F) for m in base.materials])
                res = run(replace(problem, material=mats), settings)
        except (SolverError, PointsOutsideGridError) as exc:
            trial = Trial(F, False, math.inf, 0, time.perf_counter() - t0, str(exc))
        else:
            d = float(np.max(np.linalg.norm(res.points.position - reference, axis=1)))
            its = sum(s.iterations for s in res.steps)
            ok = d <= max_displacement
            why = "" if ok else f"displacement {d:.4g} m > {max_displacement:g}"
            trial = Trial(F, ok, d, its, time.perf_counter() - t0, why)
            if ok:
                results[F] = res
        trials.append(trial)
        if on_trial is not None:
            on_trial(trial)
        return trial.converged

    if not attempt(lo):
        raise CmpmInputError(
            "strength reduction lo", lo, f"fails already ({trials[-1].message[:200]}): lower it"
        )
    if attempt(hi):
        raise CmpmInputError("strength reduction hi", hi, "still stands: the factor is higher")
    while hi - lo > tolerance and len(trials) < max_trials:
        mid = 0.5 * (lo + hi)
        if attempt(mid):
            lo = mid
        else:
            hi = mid
    return FactorOfSafety(lo, (lo, hi), trials, results.get(lo))


def _ramp(problem: Problem, base: MaterialSet, settings: Settings, start: Any,
          F: float) -> Any:  # fmt: skip
    """The strength-reduction stage of one trial from the end state of the earlier stages:
    its steps ramp the factor to F, a step without equilibrium is split in two halves of
    its strength increment (``max_cutbacks`` times at most); returns a Result of the
    stage's steps.  Raises SolverError when a step cannot be split further."""
    from .solver.quasistatic import Result, steps

    stage = problem.all_stages[-1]
    chosen = stage.settings or settings
    cuts = chosen.max_cutbacks
    n = stage.n_steps
    # the stage, long enough for every sub-step; each call of one step uses its own F
    # and no cut-back of its own (the load increment it would halve is zero)
    room = n * 2**cuts
    long = replace(stage, n_steps=room, scale=np.ones(room),
                   settings=replace(chosen, max_cutbacks=0))  # fmt: skip
    stages = [*problem.stages[:-1], long]
    inner = replace(settings, max_cutbacks=0)
    out: list[Any] = []

    def one(state: Any, f: float) -> Any:
        mats = MaterialSet([reduced(m, f) for m in base.materials])
        prob = replace(problem, material=mats, stages=stages)
        gen = steps(prob, inner, state)
        try:
            res, new = next(gen)
        finally:
            gen.close()
        out.append(res)
        return new

    def advance(state: Any, fa: float, fb: float, left: int) -> Any:
        try:
            return one(state, fb)
        except (SolverError, PointsOutsideGridError):
            if left == 0:
                raise
            mid = 0.5 * (fa + fb)
            return advance(advance(state, fa, mid, left - 1), mid, fb, left - 1)

    state, f_prev = start.state, 1.0
    for i in range(1, n + 1):
        f = 1.0 + (F - 1.0) * i / n
        state = advance(state, f_prev, f, cuts)
        f_prev = f
    return Result(out, state.points, settings, state)
