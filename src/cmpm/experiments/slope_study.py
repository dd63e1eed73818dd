"""``cmpm study slope``: one slope, every method, by strength reduction.

For each method combination (:class:`~cmpm.experiments.methods.Method`: the studied
bases with the standard strain, the CMPM composite strain, each of the standard basis
and CMPM with and without B-bar) the case's factor of safety is found by bisection
(:func:`cmpm.strength.factor_of_safety`), and the stress field of the common stable
factor ``lo`` is measured for smoothness:

* **line oscillation**: along the vertical line of points under the middle of the body's
  top surface σ_yy grows monotonically with depth under gravity, so the total variation
  minus the net change (:func:`cmpm.measures.oscillation`) is spurious; it is given
  relative to the net change, for the points' own stresses and for the same stresses
  smoothed by double mapping (DM, and DM-C with the composite back-mapping: output
  smoothing, never fed back);
* **path oscillation** at the monitored points (``[output] monitor`` of the case, else
  the point at the middle of that line): the oscillation of p and q over the steps,
  relative to the largest |p| of the path.

Double mapping and Gauss mapping as *recoveries* are not available under Newton (double
mapping changes the discrete equilibrium; Gauss mapping's stiffness is not the
derivative of its internal force): the table says so rather than leaving them out
silently.  The run time and Newton iterations of each bisection are reported.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .. import config
from ..basis import BASES
from ..errors import CmpmInputError
from ..io import write_atomic, write_csv, write_json
from ..materials.base import MaterialSet, as_material_set
from ..measures import oscillation
from ..monitor import nearest_points, p_q
from ..recovery.double_mapping import smooth_stress
from ..runner import preflight
from ..solver.quasistatic import run
from ..strength import FactorOfSafety, factor_of_safety, reduced
from .methods import Method, studied_bases

#: recoveries and mappings the study cannot run under Newton, with the reason
NOT_UNDER_NEWTON = {
    "DM / DM-C as recoveries": "double mapping changes the discrete equilibrium and has no "
    "consistent tangent (measured here as output smoothing instead)",
    "Gauss mapping (DM-GC)": "its stiffness is not the derivative of its internal force, so "
    "Newton cannot converge quadratically; cmpm refuses it under Newton",
}


def slope_methods() -> list[Method]:
    """Every studied basis with the standard strain; the composite strain on the standard
    basis; the standard basis and CMPM with B-bar (Q4, knon, Newton)."""
    out = [Method("q4", "knon", "standard", basis=b, solution="newton") for b in studied_bases()]
    out.insert(1, Method("q4", "knon", "cmpm", solution="newton"))
    out += [
        Method("q4", "knon", rec, locking="bbar", solution="newton") for rec in ("standard", "cmpm")
    ]
    return out


@dataclass
class SlopeOutcome:
    """One method's results (NaN where the method failed)."""

    method: Method
    factor: float = math.nan
    bracket: tuple[float, float] = (math.nan, math.nan)
    trials: int = 0
    iterations: int = 0
    seconds: float = math.nan
    line_oscillation: dict[str, float] = field(default_factory=dict)
    path_oscillation: float = math.nan
    message: str = ""
    mechanism: Any = None  # the points at the factor of safety


def _method_case(case: dict[str, Any], m: Method) -> dict[str, Any]:
    raw = config.editable(case)
    raw["method"].update(
        stiffness=m.stiffness, basis=m.basis, recovery=m.recovery,
        integration=m.integration, locking=m.locking,
    )  # fmt: skip
    raw["solver"]["mode"] = "newton"
    return config.resolve(raw)


def measurement_line(position: np.ndarray, h: float) -> np.ndarray:
    """Indices of the points of the vertical line under the middle of the body's top
    surface (points within h/4 of the top, their median x; the column of points nearest
    that x), ordered by depth."""
    top = position[:, 1] >= position[:, 1].max() - 0.25 * h
    x_line = float(np.median(position[top, 0]))
    x_col = position[np.argmin(np.abs(position[:, 0] - x_line)), 0]  # one column of points
    line = np.flatnonzero(np.abs(position[:, 0] - x_col) <= 1e-9 * h)
    return line[np.argsort(position[line, 1], kind="stable")]


def _line_oscillations(run_points: Any, problem: Any, settings: Any,
                       case: dict[str, Any]) -> dict[str, float]:  # fmt: skip
    """The line is chosen on the initial positions (the points keep their order), its
    points ordered by their initial height."""
    start = problem.points.position
    line = measurement_line(start, float(min(problem.grid.cell_size(np.array([0]))[0])))
    if line.size < 3:
        return {}
    out = {}
    fields = {"points": run_points.stress}
    for name in ("dm", "dm_cmpm"):
        opts = case["method"]["cmpm"] if name == "dm_cmpm" else {}
        fields[name] = smooth_stress(
            name, problem.grid, problem.kinematics, BASES.get(settings.basis), run_points, **opts
        )
    for name, sig in fields.items():
        s = sig[line, 1]
        net = abs(s[-1] - s[0])
        v = oscillation(s, start[line, 1]) / net if net > 0 else math.nan
        out[name] = 0.0 if abs(v) < 1e-12 else v  # a monotone line: zero but for round-off
    return out


def _path_oscillation(result: Any, where: list[list[float]], start: np.ndarray) -> float:
    idx = nearest_points(start, where)
    paths = np.stack([s.stress[idx] for s in result.steps])  # (steps, m, 4)
    worst = 0.0
    for k in range(idx.size):
        p, q = p_q(paths[:, k])
        scale = float(np.abs(p).max()) or 1.0
        steps = np.arange(p.size, dtype=float)
        worst = max(worst, (oscillation(p, steps) + oscillation(q, steps)) / scale)
    return worst


def run_study(
    case: dict[str, Any],
    methods: list[Method] | None = None,
    lo: float | None = None,
    hi: float | None = None,
    tolerance: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[SlopeOutcome]:
    """Every method's factor of safety and smoothness measures on a resolved case."""
    sr = case.get("strength_reduction") or config.STRENGTH_REDUCTION("strength_reduction", {})
    lo = sr["lo"] if lo is None else lo
    hi = sr["hi"] if hi is None else hi
    tol = sr["tolerance"] if tolerance is None else tolerance
    dmax = sr.get("max_displacement") or math.inf
    outcomes = []
    for m in methods or slope_methods():
        o = SlopeOutcome(m)
        t0 = time.perf_counter()
        try:
            mc = _method_case(case, m)
            problem, settings = preflight(mc)
            fos: FactorOfSafety = factor_of_safety(
                problem, settings, lo, hi, tol, max_displacement=dmax
            )
        except CmpmInputError as exc:  # a method refused for this case, or a bracket
            o.seconds = time.perf_counter() - t0
            if exc.field == "strength reduction hi":  # F above the bracket: say so
                o.factor, o.bracket = math.inf, (hi, math.inf)
                o.message = f"stands at F = {hi:g}: the factor of safety is above the bracket"
            elif exc.field == "strength reduction lo":
                o.factor, o.bracket = 0.0, (0.0, lo)
                o.message = f"fails at F = {lo:g}: the factor of safety is below the bracket"
            else:
                o.message = f"refused: {exc}"
            outcomes.append(o)
            if progress:
                progress(f"{m.label:<32} {o.message[:120]}")
            continue
        o.seconds = time.perf_counter() - t0
        o.factor, o.bracket = fos.factor, fos.bracket
        o.trials = len(fos.trials)
        o.iterations = sum(t.iterations for t in fos.trials)
        o.mechanism = fos.result.points if fos.result is not None else None
        # the stress field at the common stable factor lo, run once more (bisection keeps
        # only the run at the factor of safety)
        base = as_material_set(problem.materials)
        prob = replace(problem, material=MaterialSet([reduced(x, lo) for x in base.materials]))
        res = run(prob, settings)
        o.line_oscillation = _line_oscillations(res.points, problem, settings, mc)
        where = mc["output"]["monitor"]
        if not where:
            h = float(problem.grid.cell_size(np.array([0]))[0].min())
            line = measurement_line(problem.points.position, h)
            where = [problem.points.position[line[line.size // 2]].tolist()]
        o.path_oscillation = _path_oscillation(res, where, problem.points.position)
        outcomes.append(o)
        if progress:
            progress(f"{m.label:<32} F = {o.factor:.4g} ({o.trials} trials, {o.seconds:.1f} s)")
    return outcomes


def _fmt(v: float, spec: str = ".4g") -> str:
    return "n/a" if v is None or not np.isfinite(v) else format(v, spec)


def _winners(values: dict[str, float]) -> str:
    """The labels with the smallest finite value (ties within 1e-12 all named)."""
    finite = {k: v for k, v in values.items() if np.isfinite(v)}
    if not finite:
        return "none measured"
    low = min(finite.values())
    best = [k for k, v in finite.items() if v <= low + 1e-12]
    names = "every method" if len(best) == len(values) else ", ".join(f"**{b}**" for b in best)
    return f"{names} ({low:.3g})"


def markdown(outcomes: list[SlopeOutcome], title: str, reference: float | None) -> str:
    """The comparison table, the verdicts and what could not run."""
    lines = [
        f"# Slope study: {title}",
        "",
        "Factor of safety by strength reduction (bisection) for every method; smoothness of "
        "the stress field at the common stable factor: the oscillation of σ_yy along the "
        "vertical line under the middle of the crest relative to its net change (points' "
        "stresses; DM and DM-C: the same smoothed by double mapping, output only), and the "
        "oscillation of the p and q paths over the steps at the monitored point relative "
        "to its largest |p|.",
        "",
        "| method | F | bracket | trials | Newton iterations | seconds "
        "| line osc. (points) | line osc. (DM) | line osc. (DM-C) | path osc. |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for o in outcomes:
        lo_ = o.line_oscillation
        if o.message:
            f = {math.inf: f"> {o.bracket[0]:g}", 0.0: f"< {o.bracket[1]:g}"}.get(o.factor, "")
            lines.append(f"| {o.method.label} | {f} | {o.message[:160]} |||||||||")
            continue
        lines.append(
            f"| {o.method.label} | {_fmt(o.factor)} | {_fmt(o.bracket[0])}–"
            f"{_fmt(o.bracket[1])} | {o.trials} | {o.iterations} | {_fmt(o.seconds, '.1f')} "
            f"| {_fmt(lo_.get('points', math.nan), '.3g')} "
            f"| {_fmt(lo_.get('dm', math.nan), '.3g')} "
            f"| {_fmt(lo_.get('dm_cmpm', math.nan), '.3g')} "
            f"| {_fmt(o.path_oscillation, '.3g')} |"
        )
    ok = [o for o in outcomes if not o.message and np.isfinite(o.factor)]
    lines.append("")
    if ok:
        line = {o.method.label: o.line_oscillation.get("points", math.nan) for o in ok}
        path = {o.method.label: o.path_oscillation for o in ok}
        for what, values in (("stress field (points' own stresses)", line),
                             ("stress path", path)):  # fmt: skip
            lines.append(f"Smoothest {what}: {_winners(values)}.")
        if reference is not None:
            best = min(ok, key=lambda o: abs(o.factor - reference))
            lines.append(
                f"Factor of safety closest to the reference {reference:g}: "
                f"**{best.method.label}** ({best.factor:.4g}, "
                f"{100 * (best.factor - reference) / reference:+.1f} %; the bisection "
                f"tolerance is the bracket width)."
            )
    lines += ["", "Not run under Newton:", ""]
    lines += [f"- {k}: {v}." for k, v in NOT_UNDER_NEWTON.items()]
    return "\n".join(lines) + "\n"


def write(
    outcomes: list[SlopeOutcome], out: Path, problem: Any, title: str,
    reference: float | None,
) -> list[str]:  # fmt: skip
    """study_slope.csv, study_slope.md, summary.json and (with matplotlib) the mechanisms
    side by side, study_slope_mechanisms.png.  Returns the file names."""
    head = ["method", "basis", "recovery", "locking", "factor", "bracket_lo", "bracket_hi",
            "trials", "iterations", "seconds", "line_osc_points", "line_osc_dm",
            "line_osc_dm_cmpm", "path_osc", "message"]  # fmt: skip
    rows = [
        (o.method.label, o.method.basis, o.method.recovery, o.method.locking, o.factor,
         o.bracket[0], o.bracket[1], o.trials, o.iterations, o.seconds,
         o.line_oscillation.get("points", math.nan), o.line_oscillation.get("dm", math.nan),
         o.line_oscillation.get("dm_cmpm", math.nan), o.path_oscillation, o.message)
        for o in outcomes
    ]  # fmt: skip
    write_csv(out / "study_slope.csv", head, list(zip(*rows, strict=True)))
    write_atomic(out / "study_slope.md", markdown(outcomes, title, reference))
    write_json(out / "summary.json", {
        "title": title, "reference": reference,
        "methods": [dict(zip(head, r, strict=True)) for r in rows],
        "not_under_newton": NOT_UNDER_NEWTON,
    })  # fmt: skip
    files = ["study_slope.csv", "study_slope.md", "summary.json"]
    from ..plots import have_matplotlib

    shown = [o for o in outcomes if o.mechanism is not None]
    if have_matplotlib() and shown:
        files.append(_mechanisms(shown, out, problem).name)
    return files


def _mechanisms(outcomes: list[SlopeOutcome], out: Path, problem: Any) -> Path:
    from ..plots import _pyplot, save_figure

    plt = _pyplot()
    n = len(outcomes)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.2 * rows), squeeze=False)
    x0, x1, y0, y1 = problem.grid.bounds
    for ax, o in zip(axes.ravel(), outcomes, strict=False):
        pts = o.mechanism
        eq = pts.state.get("eps_q", np.zeros(pts.n))
        sc = ax.scatter(pts.position[:, 0], pts.position[:, 1], c=eq, s=2, cmap="viridis")
        fig.colorbar(sc, ax=ax, label="equivalent plastic strain")
        ax.set_title(f"{o.method.label}: F = {o.factor:.4g}", fontsize=9)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    return save_figure(fig, out / "study_slope_mechanisms.png")
