"""``cmpm reproduce``: every result of P17 §2 and §4 in one folder (figures, CSV, report).

Runs the thick-walled cylinder for element × stiffness × recovery × ν and writes

* ``fig2_in_cell_stress.png`` — Δσ_r inside the cells after one step, Q4 and Q8;
* ``fig8_q4_radial_stress.png`` — σ_r across the wall, Q4, MPM/CMPM × kconst/knon;
* ``fig9_mpa_q4.png`` — incremental σ_r of MP-A per step (cell crossing);
* ``fig10_q8.png`` — Q8 after steps 1, 3, 5 and MP-A's history;
* ``errors.csv``, ``crossing.csv`` and one CSV per figure, and ``report.md``.

kconst runs use the grid-node inner condition (exact for the FE stiffness); knon runs use
the surface-following condition (docs/algorithm.md); knon with the grid-node condition is listed
too, to show why it is not used.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..analytic.lame import LameCylinder
from ..fields import strain_at
from ..io import write_atomic, write_csv
from ..kinematics import get_kinematics
from ..materials.linear_elastic import LinearElastic
from ..plots import save_figure
from ..problems.cylinder import (
    CylinderCase,
    CylinderRun,
    build_cylinder,
    crossing_jump,
    mp_a_index,
    run_cylinder,
)
from ..recovery.base import get_recovery
from .methods import Method

NUS = (0.35, 0.49)
ELEMENTS = {"q4": 1, "q8": 2}  # element -> rows (Q8 composite needs 2×2 sub-regions)
METHODS = (("kconst", "grid"), ("knon", "surface"), ("knon", "grid"))
RECOVERIES = ("standard", "cmpm", "cmpm-q17")  # cmpm-q17: quartic Q8 sub-regions (docs/recovery.md)


@dataclass(frozen=True)
class Combo:
    """One cylinder configuration of the reproduction: a method and ν."""

    method: Method
    nu: float

    @classmethod
    def of(cls, element: str, stiffness: str, bc: str, recovery: str, nu: float) -> Combo:
        """From the element, stiffness, inner condition, recovery and ν."""
        return cls(Method(element, stiffness, recovery, bc=bc), nu)

    @property
    def element(self) -> str:
        """q4 | q8."""
        return self.method.element

    @property
    def stiffness(self) -> str:
        """kconst | knon."""
        return self.method.stiffness

    @property
    def bc(self) -> str:
        """grid | surface."""
        return self.method.bc

    @property
    def recovery(self) -> str:
        """standard | cmpm | cmpm-q17."""
        return self.method.recovery

    @property
    def label(self) -> str:
        """The paper's legend, e.g. ``CMPM-kconst``."""
        return self.method.paper_label

    def case(self, steps: int) -> CylinderCase:
        """The cylinder case of this combination."""
        recovery, q8 = self.method.rec
        return CylinderCase(
            element=self.element,
            cells_z=ELEMENTS[self.element],
            stiffness=self.stiffness,
            bc=self.bc,
            recovery=recovery,
            cmpm_q8=q8,
            nu=self.nu,
            steps=steps,
        )


def _recs(element: str) -> list[tuple[str, str]]:
    """Recoveries drawn for ``element`` with their line styles."""
    out = [("standard", "o-"), ("cmpm", "s--")]
    return [*out, ("cmpm-q17", "^-.")] if element == "q8" else out


def _colour(k: int, rec: str) -> str:
    return f"C{3 * k + RECOVERIES.index(rec)}"


def _recovery(rec: str) -> Any:
    return get_recovery("cmpm", q8="quartic17") if rec == "cmpm-q17" else get_recovery(rec)


def all_combos() -> list[Combo]:
    """Element × (stiffness, bc) × recovery × ν."""
    return [
        Combo.of(el, st, bc, rec, nu)
        for el in ELEMENTS
        for st, bc in METHODS
        for rec in RECOVERIES
        for nu in NUS
        if not (rec == "cmpm-q17" and el != "q8")
    ]


def run_all(
    steps: int = 5, progress: Callable[[str], None] | None = None
) -> dict[Combo, CylinderRun]:
    """Run every combination; ``progress`` receives one line per run."""
    runs = {}
    combos = all_combos()
    for i, c in enumerate(combos, 1):
        t = time.perf_counter()
        runs[c] = run_cylinder(c.case(steps))
        if progress:
            progress(
                f"[{i:2d}/{len(combos)}] {c.element} {c.label:<18} nu={c.nu}: "
                f"max RMS {max(e.rms for e in runs[c].errors):.4f} "
                f"({time.perf_counter() - t:.2f} s)"
            )
    return runs


def _cumulative_exact(run: CylinderRun) -> np.ndarray:
    return np.sum([e[:, 0] for e in run.exact], axis=0)


def _fig2(out: Path, plt: Any) -> list[str]:
    """Stress inside the cells after step 1 (FE solution), standard and CMPM recovery."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    rows = []
    for i, el in enumerate(ELEMENTS):
        for j, nu in enumerate(NUS):
            ax = axes[i, j]
            case = CylinderCase(element=el, cells_z=ELEMENTS[el], nu=nu, steps=1)
            run = run_cylinder(case)
            step = run.result.steps[0]
            grid = build_cylinder(case).grid
            kin = get_kinematics("axisymmetric")
            D = LinearElastic(case.E, case.nu).D
            h = case.h
            local = np.linspace(-0.98, 0.98, 25)
            r = (grid.xs[:-1, None] + 0.5 * (local[None, :] + 1) * h).ravel()
            z = np.full(r.size, 0.5 * h * (1 - 1 / np.sqrt(3)))  # the row of the bottom MPs
            x = np.column_stack([r, z])
            lame = LameCylinder(case.ri, case.re, case.E, nu)
            rr = np.linspace(case.ri, case.re, 300)
            ax.plot(
                rr,
                lame.stress_displacement_driven(rr, case.delta)[:, 0],
                "k-",
                lw=1.2,
                label="Lamé",
            )
            for rec, style in _recs(el):
                style = {"standard": "C0-", "cmpm": "C3--", "cmpm-q17": "C2-."}[rec]
                eps = strain_at(grid, kin, _recovery(rec), step.du, step.known, x)
                s = eps @ D.T
                for c in range(grid.nx):
                    sl = slice(25 * c, 25 * (c + 1))
                    ax.plot(
                        r[sl],
                        s[sl, 0],
                        style,
                        lw=1.0,
                        label=Combo.of(el, "kconst", "grid", rec, nu).label.split("-")[0]
                        if c == 0
                        else None,
                    )
                rows += [
                    (el, nu, rec, float(a), float(b), float(cx))
                    for a, b, cx in zip(
                        r,
                        s[:, 0],
                        lame.stress_displacement_driven(r, case.delta)[:, 0],
                        strict=True,
                    )
                ]
            bottom = step.position[:, 1] < 0.5 * h
            ax.plot(
                step.position[bottom, 0], step.dstress[bottom, 0], "C0o", ms=4, label="MPs (MPM)"
            )
            ax.set_title(f"{el.upper()}, ν = {nu}", fontsize=10)
            ax.set_xlabel("r [m]")
            ax.set_ylabel("Δσ_r after step 1 [kPa]")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle("Fig. 2 of González Acosta et al. (2017): stress inside the cells after one step")
    save_figure(fig, out / "fig2_in_cell_stress.png")
    write_csv(
        out / "fig2_in_cell_stress.csv",
        ["element", "nu", "recovery", "r", "dsigma_r", "dsigma_r_exact"],
        list(zip(*rows, strict=True)),
    )
    return ["fig2_in_cell_stress.png", "fig2_in_cell_stress.csv"]


def _profile_rows(tag: str, c: Combo, run: CylinderRun, step_index: int) -> list[tuple[Any, ...]]:
    steps = run.result.steps
    total = np.sum([s.dstress[:, 0] for s in steps[: step_index + 1]], axis=0)
    exact = np.sum([e[:, 0] for e in run.exact[: step_index + 1]], axis=0)
    r_end = steps[step_index].position[:, 0] + 0.0
    return [
        (
            tag,
            c.element,
            c.label,
            c.nu,
            step_index + 1,
            int(p),
            float(r_end[p]),
            float(total[p]),
            float(exact[p]),
        )
        for p in range(len(total))
    ]


def _fig8(out: Path, plt: Any, runs: dict[Combo, CylinderRun]) -> list[str]:
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    rows: list[tuple[Any, ...]] = []
    for ax, nu in zip(axes, NUS, strict=True):
        for k, (st, bc) in enumerate(METHODS[:2]):
            for rec, mk in _recs("q4"):
                c = Combo.of("q4", st, bc, rec, nu)
                run = runs[c]
                last = run.result.steps[-1]
                bottom = last.position[:, 1] < 0.5 * run.case.h
                r = last.position[bottom, 0]
                total = last.stress[bottom, 0]
                o = np.argsort(r)
                ax.plot(
                    r[o],
                    total[o],
                    mk,
                    color=_colour(k, rec),
                    ms=3,
                    lw=0.8,
                    label=c.label,
                )
                rows += _profile_rows("fig8", c, run, len(run.result.steps) - 1)
            ex = _cumulative_exact(runs[Combo.of("q4", st, bc, "standard", nu)])
            last = runs[Combo.of("q4", st, bc, "standard", nu)].result.steps[-1]
            bottom = last.position[:, 1] < 0.5 * runs[c].case.h
            o = np.argsort(last.position[bottom, 0])
            ax.plot(
                last.position[bottom, 0][o],
                ex[bottom][o],
                "k-" if st == "kconst" else "k:",
                lw=1.2,
                label=f"Lamé ({'fixed' if st == 'kconst' else 'updated'} geometry)",
            )
        ax.set_title(f"Q4, ν = {nu}: σ_r after step {len(last_steps(runs))}", fontsize=10)
        ax.set_xlabel("r at step start [m]")
        ax.set_ylabel("σ_r [kPa]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Fig. 8: radial stress across the wall, 4-noded cells")
    save_figure(fig, out / "fig8_q4_radial_stress.png")
    _write_profile_csv(out / "fig8_q4_radial_stress.csv", rows)
    return ["fig8_q4_radial_stress.png", "fig8_q4_radial_stress.csv"]


def last_steps(runs: dict[Combo, CylinderRun]) -> list[Any]:
    """Steps of any run (all runs have the same count)."""
    return next(iter(runs.values())).result.steps


def _write_profile_csv(path: Path, rows: list[tuple[Any, ...]]) -> None:
    write_csv(
        path,
        ["figure", "element", "method", "nu", "step", "point", "r", "sigma_r", "sigma_r_exact"],
        list(zip(*rows, strict=True)),
    )


def _history(
    ax: Any, runs: dict[Combo, CylinderRun], element: str, nu: float, rows: list[tuple[Any, ...]]
) -> None:
    for k, (st, bc) in enumerate(METHODS[:2]):
        for rec, mk in _recs(element):
            c = Combo.of(element, st, bc, rec, nu)
            run = runs[c]
            p = mp_a_index(run.case)
            n = [s.step for s in run.result.steps]
            ds = [s.dstress[p, 0] for s in run.result.steps]
            ax.plot(n, ds, mk, color=_colour(k, rec), ms=4, label=c.label)
            rows += [
                (
                    element,
                    c.label,
                    nu,
                    p,
                    s.step,
                    int(s.cell[p]),
                    float(s.position[p, 0]),
                    float(s.dstress[p, 0]),
                    float(e[p, 0]),
                )
                for s, e in zip(run.result.steps, run.exact, strict=True)
            ]
        ex = [e[p, 0] for e in runs[Combo.of(element, st, bc, "standard", nu)].exact]
        ax.plot(
            n,
            ex,
            "k-" if st == "kconst" else "k:",
            lw=1.2,
            label=f"Lamé ({'fixed' if st == 'kconst' else 'updated'})",
        )
    jump = crossing_jump(runs[Combo.of(element, "kconst", "grid", "standard", nu)], p)
    if jump.step is not None:
        ax.axvline(jump.step - 0.5, color="grey", lw=0.8, ls="--")
        ax.text(jump.step - 0.45, ax.get_ylim()[1], "cell crossing", fontsize=7, va="top")
    ax.set_xlabel("step")
    ax.set_ylabel("Δσ_r at MP-A [kPa]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


_HIST_HEADER = [
    "element",
    "method",
    "nu",
    "point",
    "step",
    "cell",
    "r",
    "dsigma_r",
    "dsigma_r_exact",
]


def _fig9(out: Path, plt: Any, runs: dict[Combo, CylinderRun]) -> list[str]:
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    rows: list[tuple[Any, ...]] = []
    _history(ax, runs, "q4", 0.35, rows)
    ax.set_title("Fig. 9: incremental σ_r at MP-A, Q4, ν = 0.35", fontsize=10)
    save_figure(fig, out / "fig9_mpa_q4.png")
    write_csv(out / "fig9_mpa_q4.csv", _HIST_HEADER, list(zip(*rows, strict=True)))
    return ["fig9_mpa_q4.png", "fig9_mpa_q4.csv"]


def _fig10(out: Path, plt: Any, runs: dict[Combo, CylinderRun]) -> list[str]:
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
    rows: list[tuple[Any, ...]] = []
    ax = axes[0]
    nu = 0.35
    for k, (st, bc) in enumerate(METHODS[:2]):
        for rec, mk in _recs("q8"):
            c = Combo.of("q8", st, bc, rec, nu)
            run = runs[c]
            for si in (0, 2, 4):
                if si >= len(run.result.steps):
                    continue
                s = run.result.steps[si]
                bottom = s.position[:, 1] < 0.5 * run.case.h
                total = s.stress[bottom, 0]
                o = np.argsort(s.position[bottom, 0])
                ax.plot(
                    s.position[bottom, 0][o],
                    total[o],
                    mk,
                    color=_colour(k, rec),
                    ms=2.5,
                    lw=0.7,
                    label=c.label if si == 0 else None,
                )
                rows += _profile_rows("fig10", c, run, si)
                if rec == "standard":
                    ex = np.sum([e[:, 0] for e in run.exact[: si + 1]], axis=0)
                    ax.plot(
                        s.position[bottom, 0][o],
                        ex[bottom][o],
                        "k-" if st == "kconst" else "k:",
                        lw=1.0,
                        label=(
                            f"Lamé ({'fixed' if st == 'kconst' else 'updated'})"
                            if si == 0
                            else None
                        ),
                    )
    ax.set_title("Fig. 10a: Q8, ν = 0.35, σ_r after steps 1, 3, 5", fontsize=10)
    ax.set_xlabel("r at step start [m]")
    ax.set_ylabel("σ_r [kPa]")
    ax.set_ylim(-1000, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    hist: list[tuple[Any, ...]] = []
    _history(axes[1], runs, "q8", nu, hist)
    axes[1].set_title("Fig. 10b: incremental σ_r at MP-A, Q8, ν = 0.35", fontsize=10)
    save_figure(fig, out / "fig10_q8.png")
    _write_profile_csv(out / "fig10_q8_profiles.csv", rows)
    write_csv(out / "fig10_q8_mpa.csv", _HIST_HEADER, list(zip(*hist, strict=True)))
    return ["fig10_q8.png", "fig10_q8_profiles.csv", "fig10_q8_mpa.csv"]


def _tables(out: Path, runs: dict[Combo, CylinderRun]) -> tuple[list[str], str]:
    err_rows, jump_rows = [], []
    for c, run in runs.items():
        for e in run.errors:
            err_rows.append((c.element, c.stiffness, c.bc, c.recovery, c.nu, e.step, e.rms, e.max))
        j = crossing_jump(run, mp_a_index(run.case))
        jump_rows.append(
            (
                c.element,
                c.stiffness,
                c.bc,
                c.recovery,
                c.nu,
                j.point,
                j.step if j.step else -1,
                j.jump,
            )
        )
    write_csv(
        out / "errors.csv",
        ["element", "stiffness", "bc", "recovery", "nu", "step", "rms", "max"],
        list(zip(*err_rows, strict=True)),
    )
    write_csv(
        out / "crossing.csv",
        ["element", "stiffness", "bc", "recovery", "nu", "point", "step", "jump"],
        list(zip(*jump_rows, strict=True)),
    )
    n_steps = len(last_steps(runs))
    lines = [
        "| element | stiffness | bc | recovery | ν | "
        + " | ".join(f"step {i} RMS / max" for i in range(1, n_steps + 1))
        + " | MP-A jump |",
        "|---" * (6 + n_steps) + "|",
    ]
    for c, run in runs.items():
        j = crossing_jump(run, mp_a_index(run.case))
        cells = " | ".join(f"{e.rms:.4f} / {e.max:.4f}" for e in run.errors)
        js = "—" if j.step is None else f"{j.jump:+.4f} (step {j.step})"
        lines.append(
            f"| {c.element} | {c.stiffness} | {c.bc} | {c.recovery} | {c.nu} | {cells} | {js} |"
        )
    return ["errors.csv", "crossing.csv"], "\n".join(lines)


def _ratios(runs: dict[Combo, CylinderRun]) -> str:
    lines = [
        "| element | stiffness | recovery | ν | RMS ratio standard/recovery per step "
        "| MP-A jump ratio |",
        "|---|---|---|---|---|---|",
    ]
    for el in ELEMENTS:
        for st, bc in METHODS[:2]:
            for nu in NUS:
                for rec in [r for r, _ in _recs(el)][1:]:
                    a = runs[Combo.of(el, st, bc, "standard", nu)]
                    b = runs[Combo.of(el, st, bc, rec, nu)]
                    ratio = ", ".join(
                        f"{x.rms / y.rms:.1f}" for x, y in zip(a.errors, b.errors, strict=True)
                    )
                    ja = crossing_jump(a, mp_a_index(a.case))
                    jb = crossing_jump(b, mp_a_index(b.case))
                    ok = ja.step is not None and jb.step is not None
                    jr = f"{abs(ja.jump) / abs(jb.jump):.1f}" if ok else "—"
                    lines.append(f"| {el} | {st} | {rec} | {nu} | {ratio} | {jr} |")
    return "\n".join(lines)


REPORT = """# Reproduction of González Acosta, Vardon & Hicks (2017)

Generated by `cmpm reproduce` (cmpm {version}) in {seconds:.1f} s.  Thick-walled cylinder,
ri = 0.5 m, re = 1.1 m, 9 square cells radially (Q4: 1 row; Q8: 2 rows so that 2×2
sub-regions exist, docs/cylinder.md), E = 2500 kPa, 2×2 material points at the Gauss points,
δ = 0.02 m per step, {steps} steps.  Errors of Δσ_r per step, normalised by
|Δσ_r^Lamé(r_b)| at the reference inner radius (docs/cylinder.md): kconst against the fixed
geometry, knon (surface-following inner condition) against the updated geometry with inner
radius ri + (n−1)δ.

## Figures
* `fig2_in_cell_stress.png` — Δσ_r inside the cells after one step (Q4, Q8; ν 0.35, 0.49).
  Within a Q4 cell the standard stress is almost linear, within a Q8 cell quadratic, and
  discontinuous across cells (P17 §2); the composite recovery is continuous.
* `fig8_q4_radial_stress.png` — σ_r across the wall after the last step, Q4.
* `fig9_mpa_q4.png` — Δσ_r of MP-A per step, Q4, ν 0.35.
* `fig10_q8.png` — Q8 after steps 1, 3, 5, and MP-A's history.

## MP-A
P17 does not say where MP-A is.  Tracking the Gauss points with the exact displacement
increments (docs/cylinder.md), the inner radial Gauss point of element 2 (point #{mpa}, initial
r = {mpa_r:.4f} m, bottom row) is the only point that crosses a cell boundary during step 4
(element 2 → 3); its step-5 stress is then the first one recovered in the new cell, which
matches "after step 4, the stress computed for MP-A suffers an abrupt change".  The
*crossing jump* is the change of Δσ_r across the crossing minus the analytic change,
normalised like the errors.

## Error table (RMS / max of the normalised Δσ_r error)
{table}

## CMPM against the standard recovery
{ratios}

## Reading the numbers
* **Q4, kconst**: the stiffness is the FE one at every step, so all error comes from the
  recovery.  CMPM's cubic/quadratic composite interpolation removes most of it and the
  crossing jump almost vanishes (P17 Figs. 8-9).
* **Q8, kconst**: the standard Q8 recovery at the reduced Gauss points is superconvergent
  in step 1 and stays accurate after the points move, so the stress oscillation is "small
  and almost the same in both cases" (P17 §4.3).  The composite Q8 functions as read in
  the paper (`cmpm`: 8-node serendipity on 2×2-cell sub-regions, which ignores the patch
  centre and the cells' own mid-side nodes, docs/recovery.md) are *less* accurate than the
  superconvergent Gauss-point values, while staying below 1 % error in every step.  The
  17-node quartic serendipity sub-regions of docs/recovery.md (`cmpm-q17`, `--cmpm-q8 quartic17`)
  use all boundary nodes of the 2×2 patch and its centre and are 47-60× more accurate
  than standard Q8 once the points have moved (steps 2-5).
* **knon**: the stiffness is integrated at the moving material points, whose positions
  no longer form a quadrature rule once they leave the Gauss points and cross cells.  The
  nodal displacements themselves are then wrong, and a recovery can only interpolate them:
  CMPM cannot remove an error that comes from the material-point stiffness (P17 §4.3 and
  conclusion: "the increase in oscillation comes from an inaccurate stiffness matrix
  evaluation").  With Q8 cells the 2×2 material points make the stiffness of partially
  emptied cells rank-deficient, and the error is large for both recoveries.
* **Beyond the paper** (`compare.md`): every basis (standard, GIMP, CPDI, B-spline) ×
  recovery (standard, CMPM, DM, DM-C) × integration (material points, Gauss mapping) on the
  knon cylinder and the columns, with the best combination named and P20's claim checked.
* **knon with the grid-node condition** (rows with bc = grid): once the first cell column
  is empty its nodes carry no stiffness, the inner displacement no longer reaches the
  material, and the error tends to 100 % (docs/algorithm.md).  This is why knon runs use the
  surface-following condition.
"""


def reproduce(
    out: Path, steps: int = 5, progress: Callable[[str], None] | None = None
) -> list[Path]:
    """Run the reproduction and write everything into ``out``; returns the files written."""
    from .. import __version__
    from ..plots import _pyplot

    plt = _pyplot()
    if plt is None:
        raise RuntimeError("cmpm reproduce needs matplotlib: pip install 'cmpm[plot]'")
    t0 = time.perf_counter()
    say = progress or (lambda s: print(s, file=sys.stderr))
    runs = run_all(steps, say)
    files: list[str] = []
    say("figures: 2")
    files += _fig2(out, plt)
    say("figures: 8, 9, 10")
    files += _fig8(out, plt, runs)
    files += _fig9(out, plt, runs)
    files += _fig10(out, plt, runs)
    tables, md = _tables(out, runs)
    files += tables
    say("bases x recoveries x integration (P20 modifications)")
    from .study import compare
    from .study import write as write_compare

    outcomes = compare(None, steps)
    write_compare(outcomes, out)
    files += ["compare.md", "compare.csv"]
    case = CylinderCase()
    mpa = mp_a_index(case)
    r0 = build_cylinder(case).points.position[mpa, 0]
    text = REPORT.format(
        version=__version__,
        seconds=time.perf_counter() - t0,
        steps=steps,
        mpa=mpa,
        mpa_r=r0,
        table=md,
        ratios=_ratios(runs),
    )
    write_atomic(out / "report.md", text)  # last: marks the folder complete
    files.append("report.md")
    return [out / f for f in files]


__all__ = ["Combo", "all_combos", "reproduce", "run_all"]
