"""Figures (matplotlib is an optional extra, imported lazily with the Agg backend)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError:
        return None
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def have_matplotlib() -> bool:
    """Whether figures can be drawn."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def save_figure(fig: Any, path: str | os.PathLike[str]) -> Path:
    """Save ``fig`` as PNG atomically (temporary file, then rename) and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120, bbox_inches="tight")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
        fig.clf()
        import matplotlib.pyplot as plt

        plt.close(fig)
    return path


def cylinder_profiles(run: Any, path: str | os.PathLike[str]) -> Path | None:
    """Δσ_r of every step across the wall against Lamé (one panel per step).

    ``run`` is a :class:`~cmpm.problems.cylinder.CylinderRun`.  Returns the PNG path, or
    None when matplotlib is not installed.
    """
    plt = _pyplot()
    if plt is None:
        return None
    from .analytic.lame import LameCylinder
    from .problems.cylinder import reference_inner_radius

    case = run.case
    steps = run.result.steps
    ncol = min(len(steps), 5)
    nrow = int(np.ceil(len(steps) / ncol))
    fig, axes = plt.subplots(
        nrow, ncol, figsize=(3.2 * ncol, 3.0 * nrow), squeeze=False, sharey=True
    )
    for ax, s, err in zip(axes.ravel(), steps, run.errors, strict=False):
        rb = reference_inner_radius(case, s.step)
        r = np.linspace(rb, case.re, 200)
        lame = LameCylinder(rb, case.re, case.E, case.nu)
        ax.plot(r, lame.stress_displacement_driven(r, case.delta)[:, 0], "k-", lw=1, label="Lamé")
        order = np.argsort(s.position[:, 0])
        ax.plot(s.position[order, 0], s.dstress[order, 0], "o-", ms=3, lw=0.8, label="MPM")
        ax.set_title(f"step {s.step}: RMS {err.rms:.3f}", fontsize=9)
        ax.set_xlabel("r at step start [m]")
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(steps) :]:
        ax.set_visible(False)
    axes[0, 0].set_ylabel("Δσ_r [kPa]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(
        f"Cylinder {case.element.upper()} {case.stiffness} {case.recovery} "
        f"bc={case.bc} ν={case.nu}",
        fontsize=10,
    )
    return save_figure(fig, path)


def field_unit(name: str) -> str:
    """The unit of a point-table column, for axis labels (strains and state: "-")."""
    if name.startswith("sigma") or name in ("p", "q"):
        return "kPa"
    if name in ("x", "y", "r", "z") or name.startswith("u_"):
        return "m"
    if name == "volume":
        return "m³ (per radian in axisymmetry)"
    if name == "mass":
        return "t"
    return "-"


def run_plot(
    folder: Path,
    field: str | None = None,
    along: str | None = None,
    step: int | None = None,
    history: int | None = None,
    out: Path | None = None,
    at: float | None = None,
    field_map: bool = False,
) -> Path:
    """A profile of a field along x or y at one step (on one line of points: the row or
    column nearest ``at``, default the middle one), a 2-D map of it (``field_map``: the
    points coloured by the field over the grid), or the history of one point
    (``cmpm plot``)."""
    import csv

    from .errors import CmpmInputError

    files = sorted(Path(folder).glob("points_*.csv"))
    if not files:
        raise CmpmInputError(
            "folder", str(folder), "holds no points_*.csv (is it a cmpm run folder?)"
        )
    steps = [int(f.stem.split("_")[1]) for f in files]

    def read(f: Path) -> dict[str, np.ndarray]:
        with open(f, newline="") as fh:
            rows = list(csv.reader(fh))
        return {h: np.array([float(r[i]) for r in rows[1:]]) for i, h in enumerate(rows[0])}

    first = read(files[-1])
    names = list(first)
    coords = names[1:3]
    field = field or names[3 + 2 * ("u_x" in first)]  # the first stress
    if field not in first:
        from .errors import did_you_mean

        raise CmpmInputError(
            "--field", field, f"must be one of {', '.join(names[3:])}{did_you_mean(field, names)}"
        )
    label = f"{field} [{field_unit(field)}]"
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    if history is not None:
        series = [read(f) for f in files]
        if not 0 <= history < len(first[field]):
            raise CmpmInputError("--history", history, f"point ids are 0..{len(first[field]) - 1}")
        ax.plot(steps, [d[field][history] for d in series], "o-")
        ax.set_xlabel("step")
        ax.set_ylabel(label)
        ax.set_title(f"{field} of point {history}")
        target = out or Path(folder) / f"history_{field}_{history}.png"
        ax.grid(alpha=0.3)
        return save_figure(fig, target)
    n = steps[-1] if step is None else step
    if n not in steps:
        raise CmpmInputError("--step", n, f"written steps are {steps}")
    d = read(files[steps.index(n)])
    if field_map:
        _draw_grid(ax, Path(folder))
        sc = ax.scatter(d[coords[0]], d[coords[1]], c=d[field], s=12, cmap="viridis")
        fig.colorbar(sc, ax=ax, label=label)
        ax.set_xlabel(f"{coords[0]} [m]")
        ax.set_ylabel(f"{coords[1]} [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{field} after step {n}")
        return save_figure(fig, out or Path(folder) / f"map_{field}_{n:05d}.png")
    line, c, other, nearest, n_lines = profile_line(d, coords, along, at)
    o = np.argsort(d[c][line], kind="stable")
    ax.plot(d[c][line][o], d[field][line][o], "o-", ms=3, lw=0.8, label="material points")
    exact = _exact_profile(Path(folder), d, coords, field)
    if exact is not None:
        values, solution = exact
        ax.plot(d[c][line][o], values[line][o], "k--", lw=1.0, label=f"exact ({solution})")
        ax.legend(fontsize=8)
    ax.set_xlabel(f"{c} [m]")
    ax.set_ylabel(label)
    where_txt = f" on the line that started at {other} = {nearest:.4g} m" if n_lines > 1 else ""
    ax.set_title(f"{field} after step {n}{where_txt}")
    target = out or Path(folder) / f"profile_{field}_{n:05d}.png"
    ax.grid(alpha=0.3)
    return save_figure(fig, target)


def profile_line(
    d: dict[str, np.ndarray], coords: list[str], along: str | None, at: float | None
) -> tuple[np.ndarray, str, str, float, int]:
    """The points of one line for a profile: (mask, coordinate along, the other coordinate,
    the line's starting value of it, number of lines).  The line is the row (``along`` x) or
    column of points that started nearest ``at`` (default: the middle one) — the initial
    coordinate x − u is used, since moved points no longer share the current one.
    ``along`` None: the longer direction of the point cloud."""
    from .errors import CmpmInputError

    k = 0 if (along or "x") == "x" else 1
    if along is None:
        k = int(np.ptp(d[coords[1]]) > np.ptp(d[coords[0]]))
    c, other = coords[k], coords[1 - k]
    u_other = "u_" + ("x" if k == 1 else "y")
    start = d[other] - d[u_other] if u_other in d else d[other]
    scale = max(float(np.ptp(start)), 1.0)
    levels = np.unique(np.round(start / scale, 9)) * scale
    if at is not None and not levels.min() - 1e-9 * scale <= at <= levels.max() + 1e-9 * scale:
        raise CmpmInputError(
            "--at", at, f"must lie within the points' {other} range [{levels.min():g}, "
            f"{levels.max():g}]",
        )  # fmt: skip
    where = float(np.median(levels)) if at is None else float(at)
    nearest = float(levels[np.argmin(np.abs(levels - where))])
    gap = float(np.min(np.diff(levels))) if levels.size > 1 else 1.0
    return np.abs(start - nearest) <= 0.25 * gap, c, other, nearest, int(levels.size)


def _exact_profile(
    folder: Path, d: dict[str, np.ndarray], coords: list[str], field: str
) -> tuple[np.ndarray, str] | None:
    """The case's closed-form value of ``field`` at the table's points and the solution's
    name, when the run folder holds a case with a field solution for it
    (``runner.exact_stress``), else None."""
    from . import config
    from .errors import CmpmInputError
    from .runner import exact_stress

    try:
        case = config.load(folder / "case.resolved.toml")
    except CmpmInputError:
        return None
    if not case.get("analytic"):
        return None
    pos = np.column_stack([d[coords[0]], d[coords[1]]])
    disp = ["u_x", "u_y"]  # the table's displacement columns (r, z in axisymmetry)
    initial = pos - np.column_stack([d[k] for k in disp]) if all(k in d for k in disp) else pos
    exact, _ = exact_stress(case, config.build_problem(case), pos, initial)
    return (exact[field], case["analytic"]["solution"]) if field in exact else None


def _draw_grid(ax: Any, folder: Path) -> None:
    """The background grid of the run (from its resolved case), in light lines."""
    from . import config
    from .errors import CmpmInputError

    try:
        case = config.load(folder / "case.resolved.toml")
    except CmpmInputError:  # not a case-file run (no resolved case): no grid lines
        return
    g = case["grid"]
    (x0, x1), (y0, y1), (nx, ny) = g["x"], g["y"], g["cells"]
    for x in np.linspace(x0, x1, nx + 1):
        ax.plot([x, x], [y0, y1], color="0.85", lw=0.5, zorder=0)
    for y in np.linspace(y0, y1, ny + 1):
        ax.plot([x0, x1], [y, y], color="0.85", lw=0.5, zorder=0)


def stress_paths(folder: Path, out: Path | None = None) -> Path:
    """The monitored points' p–q paths, their stress components against the step and
    their displacement against the time (the step when the run has no step durations)
    (``monitor.csv`` of a run with ``[output] monitor``), as one PNG."""
    from .monitor import read

    cols = read(Path(folder) / "monitor.csv")
    plt = _pyplot()
    fig, (a, b, c) = plt.subplots(1, 3, figsize=(16, 4.5))
    sig = [h for h in cols if h.startswith(("sigma_", "tau_"))]
    u = [h for h in cols if h.startswith("u_")]
    timed = "time" in cols and bool(np.any(cols["time"] > 0))
    clock = cols["time"] if timed else cols["step"]
    for k in np.unique(cols["monitor"]).astype(int):
        sel = cols["monitor"] == k
        pid = int(cols["point"][sel][0])
        a.plot(cols["p"][sel], cols["q"][sel], "o-", ms=3, label=f"monitor {k} (point {pid})")
        for j, h in enumerate(sig):
            b.plot(cols["step"][sel], cols[h][sel], ["-", "--", ":", "-."][j % 4],
                   color=f"C{k % 10}", label=f"{h} ({k})" if k < 3 else None)  # fmt: skip
        if len(u) == 2:
            c.plot(clock[sel], np.hypot(cols[u[0]][sel], cols[u[1]][sel]), "-",
                   color=f"C{k % 10}", label=f"monitor {k}")  # fmt: skip
    c.set_xlabel("time [s]" if timed else "step")
    c.set_ylabel("|u| [m]")
    c.set_title("displacement of the monitored points")
    c.grid(True, alpha=0.3)
    if len(u) == 2:
        c.legend(fontsize=7)
    a.set_xlabel("p = −tr σ / 3 [kPa]")
    a.set_ylabel("q = √(3 J₂) [kPa]")
    a.set_title("stress paths")
    a.grid(True, alpha=0.3)
    a.legend(fontsize=7)
    b.set_xlabel("step")
    b.set_ylabel("stress [kPa]")
    b.set_title("components (tension positive)")
    b.grid(True, alpha=0.3)
    b.legend(fontsize=6, ncol=2)
    return save_figure(fig, out or Path(folder) / "stress_paths.png")


def strength_reduction(fos: Any, problem: Any, folder: Path) -> Path:
    """The strength-reduction result as one PNG: the largest displacement of each stable
    trial against F, and the mechanism (equivalent plastic strain of the points) at the
    factor of safety."""
    plt = _pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5))
    ok = sorted((t.factor, t.max_displacement) for t in fos.trials if t.converged)
    bad = [t.factor for t in fos.trials if not t.converged]
    a.plot([f for f, _ in ok], [d for _, d in ok], "o-", label="stable")
    for f in bad:
        a.axvline(f, color="C3", alpha=0.3, lw=1)
    a.axvline(fos.factor, color="k", ls="--", label=f"F = {fos.factor:.4g}")
    a.set_xlabel("strength reduction factor F")
    a.set_ylabel("largest displacement [m]")
    a.set_title("trials (red lines: no equilibrium)")
    a.grid(True, alpha=0.3)
    a.legend(fontsize=8)
    pts = fos.result.points
    eq = pts.state.get("eps_q", np.zeros(pts.n))
    sc = b.scatter(pts.position[:, 0], pts.position[:, 1], c=eq, s=4, cmap="viridis")
    fig.colorbar(sc, ax=b, label="equivalent plastic strain")
    b.set_aspect("equal")
    b.set_title(f"mechanism at F = {fos.factor:.4g}")
    return save_figure(fig, Path(folder) / "strength_reduction.png")
