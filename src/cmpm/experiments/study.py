"""``cmpm compare``: every basis × recovery × integration on the knon cylinder and the
large-load column (issue: P20's modifications), with per-step errors, the oscillation
measure and the best combination named.

P20 (González Acosta et al. 2020) states that three modifications together — better
integration (Gauss mapping), better recovery (double mapping with CMPM) and smoother
functions (GIMP) — remove almost all oscillation.  :func:`p20_claim` checks that on our
benchmarks by comparing the oscillation measure of standard MPM (standard basis and
recovery, material-point integration) with DM-GC + GM (GIMP, ``dm_cmpm``, ``gauss``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import SolverError
from ..grid.structured import PointsOutsideGridError
from ..io import write_atomic, write_csv
from ..measures import oscillation, rms
from ..problems.column import ColumnCase, run_column
from ..problems.cylinder import CylinderCase, run_cylinder
from .methods import Method, studied_bases, studied_recoveries

INTEGRATIONS = ("mp", "gauss")


@dataclass
class Outcome:
    """Per-step RMS errors and oscillation measures of one benchmark run (NaN: diverged)."""

    benchmark: str
    combo: Method
    rms: list[float]
    oscillation: list[float]

    @property
    def mean_rms(self) -> float:
        """Mean over the steps."""
        return float(np.mean(self.rms))

    @property
    def mean_oscillation(self) -> float:
        """Mean over the steps."""
        return float(np.mean(self.oscillation))


def study_method(basis: str, recovery: str, integration: str) -> Method:
    """The studied combination: Q4, knon, and the given basis, recovery and integration."""
    return Method("q4", "knon", recovery, basis=basis, integration=integration)


def all_combos() -> list[Method]:
    """Every studied basis × recovery × integration."""
    return [
        study_method(b, r, i)
        for b in studied_bases()
        for r in studied_recoveries()
        for i in INTEGRATIONS
    ]


def cylinder_outcome(c: Method, nu: float, steps: int = 5) -> Outcome:
    """knon cylinder with the surface-following inner condition."""
    case = CylinderCase(
        stiffness="knon",
        bc="surface",
        nu=nu,
        steps=steps,
        basis=c.basis,
        recovery=c.recovery,
        integration=c.integration,
    )
    try:
        run = run_cylinder(case)
    except (SolverError, PointsOutsideGridError):
        nan = [float("nan")] * steps
        return Outcome(f"cylinder nu={nu}", c, nan, nan)
    osc = []
    for s, ex, e in zip(run.result.steps, run.exact, run.errors, strict=True):
        err = (s.dstress[:, 0] - ex[:, 0]) / e.norm
        line = s.position[:, 1] < 0.5 * case.h
        osc.append(oscillation(err[line], s.position[line, 0]))
    return Outcome(f"cylinder nu={nu}", c, [e.rms for e in run.errors], osc)


def column_outcome(c: Method, cells: int = 32, load: str = "large") -> Outcome:
    """Column (default E = 10 kPa, 40 steps): error after the last step."""
    case = ColumnCase(
        cells=cells,
        load=load,
        stiffness="knon",
        basis=c.basis,
        recovery=c.recovery,
        integration=c.integration,
    )
    try:
        r = run_column(case)
    except (SolverError, PointsOutsideGridError):
        return Outcome(f"column ({load})", c, [float("nan")], [float("nan")])
    line = r.result.points.position[:, 0] < 0.5 * case.h
    return Outcome(
        f"column ({load})", c, [rms(r.error)], [oscillation(r.error[line], r.initial_y[line])]
    )


def compare(
    progress: Callable[[str], None] | None = None,
    steps: int = 5,
    combos: list[Method] | None = None,
) -> list[Outcome]:
    """Outcomes on the cylinder (ν 0.35, 0.49) and the columns for every combination."""
    out = []
    for c in combos or all_combos():
        t = time.perf_counter()
        out += [
            cylinder_outcome(c, 0.35, steps),
            cylinder_outcome(c, 0.49, steps),
            column_outcome(c, load="default"),
            column_outcome(c, load="large"),
        ]
        if progress:
            progress(f"{c.label:<30} {time.perf_counter() - t:.1f} s")
    return out


def best(outcomes: list[Outcome], benchmark: str) -> Outcome:
    """The combination with the lowest mean RMS error on ``benchmark`` (diverged excluded)."""
    ok = [o for o in outcomes if o.benchmark == benchmark and np.isfinite(o.mean_rms)]
    return min(ok, key=lambda o: o.mean_rms)


def p20_claim(outcomes: list[Outcome]) -> list[tuple[str, float, float, float]]:
    """(benchmark, oscillation of standard MPM, of DM-GC + GM, reduction factor) per benchmark."""
    rows = []
    for b in dict.fromkeys(o.benchmark for o in outcomes):
        get = {o.combo: o for o in outcomes if o.benchmark == b}
        std = get[study_method("standard", "standard", "mp")].mean_oscillation
        mod = get[study_method("gimp", "dm_cmpm", "gauss")].mean_oscillation
        ratio = std / mod if np.isfinite(mod) and mod > 0 else float("nan")
        rows.append((b, std, mod, ratio))
    return rows


def markdown(outcomes: list[Outcome]) -> str:
    """Tables per benchmark, the best combinations and the P20 check."""
    lines = [
        "# Bases × recoveries × integration (knon)",
        "",
        "Generated by `cmpm compare`.  Cylinder: knon with the surface-following inner "
        "condition, per-step RMS error of Δσ_r (normalised as in `docs/cylinder.md`) and "
        "oscillation measure along the bottom row of points.  Column: large load "
        "(default E = 1 MPa, 20 steps; large E = 10 kPa, 40 steps; 32 cells, quarter points), "
        "σ_yy after the last step / ρgH.  "
        "NaN: the run diverged.  Q4 cells.",
        "",
    ]
    for b in dict.fromkeys(o.benchmark for o in outcomes):
        rs = [o for o in outcomes if o.benchmark == b]
        n = len(rs[0].rms)
        lines += [
            f"## {b}",
            "",
            "| method (element-stiffness-basis-recovery-integration) | "
            + " | ".join(f"RMS {i + 1}" for i in range(n))
            + " | mean RMS | mean oscillation |",
            "|---" * (n + 3) + "|",
        ]
        for o in sorted(rs, key=lambda o: (not np.isfinite(o.mean_rms), o.mean_rms)):
            lines.append(
                f"| {o.combo.label} | "
                + " | ".join(f"{x:.4f}" for x in o.rms)
                + f" | {o.mean_rms:.4f} | {o.mean_oscillation:.3f} |"
            )
        bo = best(outcomes, b)
        lines += ["", f"Best on {b}: **{bo.combo.label}** (mean RMS {bo.mean_rms:.4f}).", ""]
    lines += [
        "## P20's claim: the three modifications together remove almost all oscillation",
        "",
        "| benchmark | oscillation, standard MPM | oscillation, GIMP + DM-C + GM | reduction |",
        "|---|---|---|---|",
    ]
    for b, s, m, f in p20_claim(outcomes):
        red = f"{f:.1f}×" if np.isfinite(f) else "— (diverged)"
        mod = f"{m:.3f}" if np.isfinite(m) else "diverged"
        lines.append(f"| {b} | {s:.3f} | {mod} | {red} |")
    verdict = all(np.isfinite(f) and f >= 10 for *_, f in p20_claim(outcomes))
    lines += [
        "",
        "Verdict: "
        + (
            "confirmed (≥ 10× less oscillation on every benchmark)."
            if verdict
            else "not confirmed on every benchmark here (less than 10× reduction somewhere)."
        ),
    ]
    return "\n".join(lines) + "\n"


def write(outcomes: list[Outcome], out: Path, markdown_path: Path | None = None) -> None:
    """compare.csv and compare.md (and a copy of the Markdown where asked)."""
    cols: list[list[object]] = [[] for _ in range(7)]
    for o in outcomes:
        for i, (e, osc) in enumerate(zip(o.rms, o.oscillation, strict=True)):
            for c, v in zip(
                cols,
                [o.benchmark, o.combo.basis, o.combo.recovery, o.combo.integration, i + 1, e, osc],
                strict=True,
            ):
                c.append(v)
    write_csv(
        out / "compare.csv",
        ["benchmark", "basis", "recovery", "integration", "step", "rms", "oscillation"],
        [np.array(c) for c in cols],
    )
    md = markdown(outcomes)
    write_atomic(out / "compare.md", md)
    if markdown_path is not None:
        write_atomic(markdown_path, md)
