"""Strength reduction: the factor of safety as the factor F by which the strength must be
divided for the body to stop finding equilibrium (Griffiths & Lane 1999).

Every trial is a complete run of the problem with reduced strength: Mohr–Coulomb and
Drucker–Prager c/F, tan φ/F and tan ψ/F (their residual values too), Tresca su/F, von
Mises σ_y/F; elastic constants unchanged.  A trial **fails** when its Newton iterations
find no equilibrium within the iteration limit after the allowed cut-backs (a mechanism
has formed), or when its largest point displacement exceeds ``max_displacement`` (a
jump of the monitored displacement).  F is bracketed between a stable ``lo`` and a
failing ``hi`` and bisected until hi − lo <= ``tolerance``; the factor of safety is the
largest stable F (a lower estimate, within the tolerance).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .errors import CmpmInputError, SolverError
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
    base = as_material_set(problem.materials)
    trials: list[Trial] = []
    results: dict[float, Any] = {}

    def attempt(F: float) -> bool:
        mats = MaterialSet([reduced(m, F) for m in base.materials])
        prob = replace(problem, material=mats)
        t0 = time.perf_counter()
        try:
            res = run(prob, settings)
        except SolverError as exc:
            trial = Trial(F, False, math.inf, 0, time.perf_counter() - t0, str(exc))
        else:
            d = float(np.max(np.linalg.norm(res.points.position - problem.points.position,
                                            axis=1)))  # fmt: skip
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
