"""Command line: ``cmpm cylinder ...``.

User mistakes (bad option values, invalid physics, points outside the grid) print one
line naming the field, the value and what is allowed, and exit with status 2 — never a
traceback.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .errors import CmpmInputError, SolverError, interrupted

EXIT_USER_ERROR = 2


def printable(text: str) -> str:
    """``text`` with control characters (terminal escape sequences included) shown as
    ``\\xNN`` escapes, so echoing an input string cannot drive the terminal."""
    return "".join(
        ch if ch.isprintable() or ch == " " else ch.encode("unicode_escape").decode("ascii")
        for ch in text
    )


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        # one line and a pointer to the help, not the whole usage block
        prog = self.prog
        self.exit(
            EXIT_USER_ERROR, f"{printable(prog)}: error: {printable(message)} (see {prog} --help)\n"
        )


def _float(name: str):  # type: ignore[no-untyped-def]
    def conv(text: str) -> float:
        try:
            return float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None

    return conv


def _int(name: str):  # type: ignore[no-untyped-def]
    def conv(text: str) -> int:
        try:
            return int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None

    return conv


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("cmpm")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``cmpm`` command."""
    from .basis import BASES
    from .recovery import RECOVERIES
    from .solver.linear import LINEAR_SOLVERS

    p = _Parser(prog="cmpm", description="Quasi-static implicit MPM with CMPM stress recovery.")
    p.add_argument("-v", "--verbose", action="store_true", help="log solver details")
    p.add_argument("--version", action="version", version=f"cmpm {_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    c = sub.add_parser(
        "cylinder",
        help="thick-walled cylinder with prescribed inner displacement vs Lamé "
        "(González Acosta et al. 2017)",
        description="Thick-walled cylinder (ri 0.5 m, re 1.1 m, E 2500 kPa) against Lamé.",
    )
    c.add_argument("--element", choices=["q4", "q8"], default="q4")
    c.add_argument("--stiffness", choices=["kconst", "knon"], default="kconst")
    c.add_argument("--recovery", choices=RECOVERIES.names(), default="standard")
    c.add_argument("--basis", choices=BASES.names(), default="standard")
    c.add_argument(
        "--solution",
        choices=["paper", "newton"],
        default="paper",
        help="one linear solve per step on the incremental load (paper, default) or "
        "Newton equilibrium iterations",
    )
    c.add_argument(
        "--integration",
        choices=["mp", "gauss"],
        default="mp",
        help="knon stiffness at the points (mp) or Gauss mapping (gauss)",
    )
    c.add_argument(
        "--cmpm-layers", type=_int("--cmpm-layers"), default=None,
        help="CMPM neighbour node layers per side on Q4 grids (C^n)",
    )  # fmt: skip
    c.add_argument(
        "--cmpm-variant", choices=["lagrange", "blend"], default=None,
        help="CMPM 1-D form on Q4 grids",
    )  # fmt: skip
    c.add_argument(
        "--cmpm-q8", choices=["serendipity8", "quartic17"], default=None,
        help="CMPM sub-region functions on Q8 grids (quartic17: docs/recovery.md)",
    )  # fmt: skip
    c.add_argument(
        "--bc",
        choices=["grid", "surface"],
        default="grid",
        help="inner condition on the grid nodes at ri, or at the moving material surface",
    )
    c.add_argument("--nu", type=_float("--nu"), default=0.35, help="Poisson's ratio")
    c.add_argument(
        "--E", dest="E", type=_float("--E"), default=2500.0, help="Young's modulus [kPa]"
    )
    c.add_argument("--delta", type=_float("--delta"), default=0.02, help="inner Δu_r per step [m]")
    c.add_argument("--steps", type=_int("--steps"), default=5)
    c.add_argument("--cells-r", type=_int("--cells-r"), default=9)
    c.add_argument("--cells-z", type=_int("--cells-z"), default=1)
    c.add_argument("--solver", choices=["auto", *LINEAR_SOLVERS], default="superlu")
    c.add_argument(
        "--out", type=Path, default=Path("cmpm-out/cylinder-benchmark"),
        help="output folder (default cmpm-out/cylinder-benchmark: not the folder of "
        "'cmpm run examples/cylinder.toml')",
    )  # fmt: skip
    c.add_argument("--no-plot", action="store_true", help="skip the PNG figure")
    c.add_argument(
        "--overwrite", action="store_true",
        help="write into a folder that holds files of another kind of run",
    )  # fmt: skip
    r = sub.add_parser(
        "reproduce",
        help="every result of the CMPM paper: figures, CSV data and report.md",
        description="Run all cylinder cases of González Acosta et al. (2017) "
        "(element x stiffness x recovery x nu).",
    )
    r.add_argument("--out", type=Path, default=Path("cmpm-out/reproduce"), help="output folder")
    r.add_argument("--steps", type=_int("--steps"), default=5)
    v = sub.add_parser(
        "verify",
        help="analytic benchmarks x refinement x every method: errors, rates, plots",
        description="Run verification benchmarks for every element x stiffness x recovery.",
    )
    v.add_argument("benchmarks", nargs="*", default=["all"], help="benchmark names or 'all'")
    v.add_argument("--quick", action="store_true", help="coarse levels, Q4 only (seconds)")
    v.add_argument("--out", type=Path, default=Path("cmpm-out/verify"), help="output folder")
    v.add_argument("--markdown", type=Path, default=None, help="also write the tables here")
    v.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    rc = sub.add_parser(
        "run",
        help="run a TOML case file (see examples/)",
        description="Run a case file; --resume FOLDER continues a killed or interrupted run.",
    )
    rc.add_argument("case", nargs="?", type=Path, help="case file (.toml)")
    rc.add_argument("--out", type=Path, default=None, help="output folder (overrides the case)")
    rc.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="FOLDER",
        help="continue the run in FOLDER from its last checkpoint",
    )
    rc.add_argument("--overwrite", action="store_true", help="replace a non-empty output folder")
    rc.add_argument("--check", action="store_true", help="validate the case and print it resolved")
    rc.add_argument("--no-progress", action="store_true", help="no progress bar")
    cp = sub.add_parser(
        "compare", help="every basis x recovery x integration on the knon cylinder and column"
    )
    cp.add_argument("--out", type=Path, default=Path("cmpm-out/compare"), help="output folder")
    cp.add_argument("--markdown", type=Path, default=None, help="also write the tables here")
    cp.add_argument("--steps", type=_int("--steps"), default=5, help="cylinder steps")
    sl = sub.add_parser(
        "study", help="comparison studies: 'slope' = every method on one slope by strength "
        "reduction (factor of safety, stress smoothness, mechanisms, run time)",
        description="Every method combination on one slope case: the factor of safety by "
        "strength reduction, the smoothness of the stress field and of the stress paths, "
        "the mechanisms side by side and the run time (docs/slopes.md).",
    )  # fmt: skip
    sl.add_argument("study", choices=["slope"])
    sl.add_argument("case", type=Path, nargs="?", default=None,
                    help="a slope case (default: the bundled Griffiths-Lane slope)")  # fmt: skip
    sl.add_argument("--methods", nargs="+", default=None,
                    help="method labels to run (default: every one; see the table)")  # fmt: skip
    sl.add_argument("--reference", type=float, default=None,
                    help="a reference factor of safety (bundled case: 1.4)")  # fmt: skip
    sl.add_argument("--quick", action="store_true",
                    help="half the cells each way and a 0.05 bisection tolerance")  # fmt: skip
    sl.add_argument("--out", type=Path, default=None, help="default cmpm-out/<case>-study")
    sw = sub.add_parser(
        "sweep", help="many runs of one case on Dask: random-field realisations or parameter "
        "ranges (docs/reliability.md)",
        description="Run every realisation of a sweep file on a Dask LocalCluster (one "
        "worker per core) or an existing cluster; finished realisations are skipped on a "
        "restart.  Writes sweep.csv, sweep.parquet, summary.json (probability of failure "
        "with its 95 %% interval) and sweep.png.",
    )  # fmt: skip
    sw.add_argument("sweep", type=Path, help="the sweep file ([sweep] table)")
    sw.add_argument("--out", type=Path, default=None, help="default cmpm-out/<sweep>")
    sw.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    sw.add_argument("--workers", type=_int("--workers"), default=None,
                    help="local workers (default: one per core)")  # fmt: skip
    sw.add_argument("--only", type=int, nargs="+", default=None,
                    help="re-run these realisations alone (indices)")  # fmt: skip
    sw.add_argument("--check", action="store_true", help="validate the sweep and stop")
    fs = sub.add_parser(
        "fos", help="factor of safety of a case by strength reduction (bisection)",
        description="Divide the strength (c, tan phi, tan psi; su; sigma_y) by F and bisect "
        "F between a stable --lo and a failing --hi: a trial fails when Newton finds no "
        "equilibrium after the allowed cut-backs, or its largest displacement exceeds "
        "--max-displacement.",
    )  # fmt: skip
    fs.add_argument("case", type=Path)
    fs.add_argument("--lo", type=_float("--lo"), default=None,
                    help="a stable factor (default [strength_reduction] lo, or 0.5)")  # fmt: skip
    fs.add_argument("--hi", type=_float("--hi"), default=None,
                    help="a failing factor (default: [strength_reduction] hi, else 4)")  # fmt: skip
    fs.add_argument("--tolerance", type=_float("--tolerance"), default=None,
                    help="bracket width to stop at (default 0.01)")  # fmt: skip
    fs.add_argument(
        "--max-displacement", type=_float("--max-displacement"), default=None,
        help="[m] a larger displacement counts as failure (default: none)",
    )  # fmt: skip
    fs.add_argument("--out", type=Path, default=None, help="default cmpm-out/<case>-fos")
    lb = sub.add_parser(
        "lab",
        help="one material point through a laboratory path (triaxial, biaxial, shear, oedometer)",
    )
    lb.add_argument("case", type=Path, help="a case file: its materials are used")
    lb.add_argument("--material", default=None, help="material name (default: the first)")
    lb.add_argument("--path", default="triaxial_compression",
                    choices=["triaxial_compression", "triaxial_extension", "biaxial",
                             "simple_shear", "oedometer"])  # fmt: skip
    lb.add_argument("--confining", type=_float("--confining"), default=100.0,
                    help="initial isotropic pressure p0 [kPa] >= 0 (compression)")  # fmt: skip
    lb.add_argument("--strain", type=_float("--strain"), default=0.1,
                    help="total driven strain (magnitude)")  # fmt: skip
    lb.add_argument("--steps", type=_int("--steps"), default=200)
    lb.add_argument("--out", type=Path, default=Path("cmpm-out/lab"))
    pl = sub.add_parser("plot", help="plot a stress profile or a point history from a run folder")
    pl.add_argument("folder", type=Path)
    pl.add_argument("--field", default=None, help="column of points_*.csv (default: first stress)")
    pl.add_argument("--along", choices=["x", "y"], default=None, help="profile coordinate")
    pl.add_argument("--step", type=_int("--step"), default=None, help="step (default: last)")
    pl.add_argument(
        "--history",
        type=_int("--history"),
        default=None,
        metavar="POINT",
        help="plot the field of one point over the written steps",
    )
    pl.add_argument("--at", type=_float("--at"), default=None,
                    help="the other coordinate of the profile's line of points (default: "
                         "the middle line)")  # fmt: skip
    pl.add_argument("--map", action="store_true",
                    help="a 2-D map: the points coloured by the field, over the grid")  # fmt: skip
    pl.add_argument("--paths", action="store_true",
                    help="p-q stress paths of the monitored points ([output] monitor)")  # fmt: skip
    pl.add_argument("--out", type=Path, default=None, help="PNG path (default in the folder)")
    ex = sub.add_parser(
        "examples", help="copy the example case files out of the installed package",
        description="Copy the example case files (examples/*.toml) into DIR.",
    )  # fmt: skip
    ex.add_argument("dir", nargs="?", type=Path, default=Path("cmpm-examples"),
                    help="target folder (default ./cmpm-examples)")  # fmt: skip
    ex.add_argument("--overwrite", action="store_true", help="replace files already there")
    for sp in sub.choices.values():  # the global flag after the subcommand too
        sp.add_argument(
            "-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
            help="log solver details",
        )  # fmt: skip
    return p


def _cmd_run(args: argparse.Namespace) -> int:
    from . import config
    from .runner import default_folder, preflight, run_case

    if args.resume is not None:
        if args.case is not None:
            raise CmpmInputError(
                "case", str(args.case), "give either a case file or --resume FOLDER"
            )
        case = config.load(args.resume / "case.resolved.toml")
        return run_case(
            case, args.resume, resume=True, progress=None if not args.no_progress else False
        )
    if args.case is None:
        raise CmpmInputError("case", "(missing)", "give a case file, or --resume FOLDER")
    case = config.load(args.case)
    if args.check:  # refuses whatever run would refuse before its first step
        preflight(case)
        print(config.dumps(case), end="")
        return 0
    out = args.out or (
        Path(case["output"]["folder"]) if "folder" in case["output"] else default_folder(args.case)
    )
    status = run_case(
        case, out, progress=None if not args.no_progress else False, overwrite=args.overwrite
    )
    if status == 0:
        print(f"wrote {out} (summary.json)")
    return status


def _cmd_examples(args: argparse.Namespace) -> int:
    from importlib.resources import files

    from .io import write_atomic

    source = files("cmpm") / "examples"
    cases = sorted((f for f in source.iterdir() if f.name.endswith(".toml")), key=lambda f: f.name)
    target: Path = args.dir
    clash = [f.name for f in cases if (target / f.name).exists()]
    if clash and not args.overwrite:
        raise CmpmInputError(
            "dir", str(target), f"already holds {', '.join(clash[:3])}"
            f"{', ...' if len(clash) > 3 else ''}: use --overwrite or another folder",
        )  # fmt: skip
    for f in cases:
        write_atomic(target / f.name, f.read_text(encoding="utf-8"))
    print(f"wrote {len(cases)} case files to {target} (run one: cmpm run {target}/column.toml)")
    return 0


def _cmd_fos(args: argparse.Namespace) -> int:
    from . import config
    from .io import write_csv, write_json
    from .runner import point_table, preflight
    from .strength import factor_of_safety

    case = config.load(args.case)
    problem, settings = preflight(case)
    sr = case.get("strength_reduction") or config.STRENGTH_REDUCTION("strength_reduction", {})
    lo = args.lo if args.lo is not None else sr["lo"]
    hi = args.hi if args.hi is not None else sr["hi"]
    tol = args.tolerance if args.tolerance is not None else sr["tolerance"]
    dmax = args.max_displacement
    if dmax is None:
        dmax = sr.get("max_displacement", float("inf"))
    out = args.out or Path("cmpm-out") / f"{args.case.stem}-fos"
    if out.exists() and not out.is_dir():
        raise CmpmInputError("--out", str(out), "is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)

    def said(t: Any) -> None:
        state = "stable" if t.converged else "fails"
        print(f"F = {t.factor:.5g}: {state} ({t.iterations} iterations, max displacement "
              f"{t.max_displacement:.4g} m, {t.seconds:.2f} s)", flush=True)  # fmt: skip

    fos = factor_of_safety(problem, settings, lo, hi, tol, max_displacement=dmax,
                           on_trial=said)  # fmt: skip
    cols = list(zip(*[(t.factor, int(t.converged), t.max_displacement, t.iterations,
                       t.seconds) for t in fos.trials], strict=True))  # fmt: skip
    head = ["factor", "converged", "max_displacement", "iterations", "seconds"]
    write_csv(out / "fos_trials.csv", head, cols)
    files = ["fos_trials.csv"]
    if fos.result is not None:
        pts = fos.result.points
        cell = fos.result.steps[-1].cell  # at the start of the last step: a point of a
        # mechanism may have moved out of the grid by its end
        header, table = point_table(pts, cell, problem.kinematics.axisymmetric,
                                    pts.position - problem.points.position)  # fmt: skip
        write_csv(out / "points_mechanism.csv", header, table)
        files.append("points_mechanism.csv")
        from .plots import have_matplotlib, strength_reduction

        if have_matplotlib():
            files.append(strength_reduction(fos, problem, out).name)
    write_json(out / "summary.json", {
        "factor_of_safety": fos.factor, "bracket": list(fos.bracket),
        "tolerance": tol, "trials": [vars(t) for t in fos.trials],
    })  # fmt: skip
    print(f"factor of safety {fos.factor:.4g} (bracket {fos.bracket[0]:.4g}–"
          f"{fos.bracket[1]:.4g}); wrote {out} ({', '.join(files)}, summary.json)")  # fmt: skip
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .experiments import sweep as sw

    sweep = sw.load(args.sweep)  # every error before any worker starts
    n = len(sweep.realisations)
    if args.check:
        print(f"sweep {args.sweep}: {n} realisation(s) of {sweep.analysis}, case valid")
        return 0
    out = args.out or Path("cmpm-out") / args.sweep.stem
    if out.exists() and not out.is_dir():
        raise CmpmInputError("--out", str(out), "is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()

    def said(done: int, total: int, row: dict[str, Any]) -> None:
        f = row.get("factor")
        what = f"F = {f:.4g}" if isinstance(f, float) else row.get("status", "")
        bar = "#" * int(30 * done / max(total, 1))
        print(f"[{bar:<30}] {done}/{total} r{row['index']:05d} {what} "
              f"({row.get('seconds', 0.0):.1f} s)", flush=True)  # fmt: skip

    rows = sw.run_sweep(sweep, out, args.scheduler, args.workers, args.only, said)
    if args.only is not None:  # the table covers every finished realisation
        rows = [r for x in sweep.realisations if (r := sw.finished(out, x)) is not None]
    files = sw.write_results(sweep, rows, out)
    took = time.perf_counter() - t0
    print(f"{len(rows)} of {n} realisation(s) in {took:.1f} s; wrote {out} "
          f"({', '.join(files)})")  # fmt: skip
    return 0


def _cmd_study(args: argparse.Namespace) -> int:
    from . import config
    from .errors import did_you_mean
    from .experiments.slope_study import run_study, slope_methods, write

    bundled = args.case is None
    path = args.case or Path(__file__).parent / "examples" / "slope_griffiths_lane.toml"
    case = config.load(path)
    reference = args.reference if args.reference is not None else (1.4 if bundled else None)
    tolerance = None
    if args.quick:
        raw = config.editable(case)
        raw["grid"]["cells"] = [max(1, c // 2) for c in raw["grid"]["cells"]]
        case = config.resolve(raw)
        tolerance = 0.05
    methods = slope_methods()
    if args.methods:
        labels = [m.label for m in methods]
        for name in args.methods:
            if name not in labels:
                raise CmpmInputError(
                    "--methods", name, f"must be one of {', '.join(labels)}"
                    f"{did_you_mean(name, labels)}",
                )  # fmt: skip
        methods = [m for m in methods if m.label in args.methods]
    out = args.out or Path("cmpm-out") / f"{path.stem}-study"
    if out.exists() and not out.is_dir():
        raise CmpmInputError("--out", str(out), "is a file, not a folder")
    outcomes = run_study(case, methods, tolerance=tolerance,
                         progress=lambda s: print(s, flush=True))  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    problem = config.build_problem(case)
    title = case["analysis"].get("title") or path.stem
    files = write(outcomes, out, problem, title, reference)
    print(f"wrote {out} ({', '.join(files)})")
    return 0


def _cmd_lab(args: argparse.Namespace) -> int:
    from . import config
    from .errors import did_you_mean
    from .lab import run_path, write_lab
    from .materials.base import MATERIALS

    case = config.load(args.case)
    names = [m["name"] for m in case["materials"]]
    name = args.material or names[0]
    if name not in names:
        raise CmpmInputError(
            "--material", name, f"must be one of {', '.join(names)}{did_you_mean(name, names)}"
        )
    m = case["materials"][names.index(name)]
    material = MATERIALS.get(
        m["type"], **{k: v for k, v in m.items() if k not in config.MATERIAL_BASE}
    )
    if m.get("relaxation_time") is not None:  # the lab's paths have no time axis
        print(f"cmpm: warning: the lab drives the rate-independent model; {name!r}'s "
              "relaxation_time is not used", file=sys.stderr)  # fmt: skip
    result = run_path(material, args.path, args.confining, args.strain, args.steps)
    files = write_lab(result, args.out, args.path)
    print(f"{name} ({m['type']}), {args.path}: q from {result.q[0]:.4g} to {result.q[-1]:.4g} "
          f"kPa (max {result.q.max():.4g}); wrote {', '.join(str(f) for f in files)}")  # fmt: skip
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from .plots import have_matplotlib, run_plot, stress_paths

    if not have_matplotlib():
        print("cmpm: error: plot needs matplotlib: pip install 'cmpm[plot]'", file=sys.stderr)
        return EXIT_USER_ERROR
    if args.paths:
        print(f"wrote {stress_paths(args.folder, args.out)}")
        return 0
    if (args.folder / "sweep.csv").is_file():  # a sweep: F histogram, CDF, P[F < 1]
        from .experiments.sweep import plot_folder

        print(f"wrote {plot_folder(args.folder, args.out)}")
        return 0
    path = run_plot(
        args.folder, args.field, args.along, args.step, args.history, args.out, args.at,
        args.map,
    )  # fmt: skip
    print(f"wrote {path}")
    return 0


def _cmd_verify(args: argparse.Namespace) -> int:
    from .experiments.verification import BENCHMARKS, verify

    if args.list:
        for name, b in BENCHMARKS.items():
            print(f"{name:<18} levels {list(b.levels)}: {b.measures}")
        return 0
    names = args.benchmarks or ["all"]
    for n in names:
        if n != "all" and n not in BENCHMARKS:
            from .errors import did_you_mean

            raise CmpmInputError(
                "benchmark",
                n,
                f"must be one of all, {', '.join(BENCHMARKS)}{did_you_mean(n, BENCHMARKS)}",
            )
    rows = verify(names, args.out, args.quick, args.markdown, lambda s: print(s, flush=True))
    print(f"{len(rows)} studies; tables in {args.out / 'verification.md'}")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .errors import require_int
    from .experiments.reproduce import reproduce
    from .plots import have_matplotlib

    require_int("steps", args.steps, 1)
    if not have_matplotlib():
        print("cmpm: error: reproduce needs matplotlib: pip install 'cmpm[plot]'", file=sys.stderr)
        return EXIT_USER_ERROR
    files = reproduce(args.out, args.steps, lambda line: print(line, flush=True))
    print(f"wrote {len(files)} files to {args.out} (see {args.out / 'report.md'})")
    return 0


def _no_effect_options(args: argparse.Namespace) -> None:
    """Refuse a CMPM option given where it does nothing (a flag that silently does not act
    is a wrong result waiting to be trusted)."""
    composite = args.recovery in ("cmpm", "dm_cmpm")
    given = {
        "--cmpm-layers": args.cmpm_layers, "--cmpm-variant": args.cmpm_variant,
        "--cmpm-q8": args.cmpm_q8,
    }  # fmt: skip
    for flag, value in given.items():
        if value is None:
            continue
        if not composite:
            raise CmpmInputError(
                flag, value, f"has no effect with --recovery {args.recovery} (only cmpm, dm_cmpm)"
            )
        on_q8 = flag == "--cmpm-q8"
        if on_q8 != (args.element == "q8"):
            raise CmpmInputError(
                flag, value, f"has no effect on a {args.element} grid (it is a "
                f"{'Q8' if on_q8 else 'Q4'} option)",
            )  # fmt: skip


def _cmd_cylinder(args: argparse.Namespace) -> int:
    from .io import write_csv, write_json
    from .plots import cylinder_profiles, have_matplotlib
    from .problems.cylinder import CylinderCase, csv_columns, run_cylinder

    _no_effect_options(args)
    case = CylinderCase(
        cells_r=args.cells_r, cells_z=args.cells_z, element=args.element, E=args.E, nu=args.nu,
        delta=args.delta, steps=args.steps, stiffness=args.stiffness, recovery=args.recovery,
        bc=args.bc, solver=args.solver,
        cmpm_layers=1 if args.cmpm_layers is None else args.cmpm_layers,  # 0 stays 0
        cmpm_variant=args.cmpm_variant or "lagrange", cmpm_q8=args.cmpm_q8 or "serendipity8",
        basis=args.basis,
        integration=args.integration, solution=args.solution,
    )  # fmt: skip
    print(
        f"cylinder: {case.element} {case.stiffness} basis={case.basis} recovery={case.recovery} "
        f"integration={case.integration} bc={case.bc} solution={case.solution} "
        f"nu={case.nu} cells {case.cells_r}x{case.cells_z}, {case.steps} steps"
    )
    out: Path = args.out
    own = {"points.csv", "summary.json", "cylinder_dsigma_r.png"}
    foreign = sorted(f.name for f in out.iterdir() if f.name not in own) if out.is_dir() else []
    if foreign and not args.overwrite:  # e.g. a case-file run's folder: do not mix them
        raise CmpmInputError(
            "--out", str(out),
            f"holds files of another run ({', '.join(foreign[:3])}"
            f"{', ...' if len(foreign) > 3 else ''}): use another --out or --overwrite",
        )  # fmt: skip
    run = run_cylinder(case)
    print(f"{'step':>4} {'r_inner':>8} {'RMS err dsr':>12} {'max err dsr':>12}")
    for e in run.errors:
        print(f"{e.step:>4} {e.inner_radius:>8.4f} {e.rms:>12.5f} {e.max:>12.5f}")
    header, cols = csv_columns(run)
    write_csv(out / "points.csv", header, cols)
    figure = None
    if not args.no_plot:
        if have_matplotlib():
            figure = cylinder_profiles(run, out / "cylinder_dsigma_r.png")
        else:
            print("matplotlib not installed (pip install 'cmpm[plot]'): no figure written")
    summary = run.summary()
    summary["files"] = ["points.csv"] + (["cylinder_dsigma_r.png"] if figure else [])
    write_json(out / "summary.json", summary)  # last: marks the run complete
    print(f"wrote {out / 'points.csv'}, {out / 'summary.json'}" + (f", {figure}" if figure else ""))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cmpm`` console command; returns the exit status."""
    try:
        return _main(argv)
    except BrokenPipeError:  # the reader went away (``cmpm ... | head``): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # no second error when Python flushes stdout
        return 1
    except (KeyboardInterrupt, Exception) as exc:
        if not interrupted(exc):  # a Ctrl-C inside a compiled kernel comes wrapped
            raise
        print("\ncmpm: interrupted", file=sys.stderr)
        return 130


def _main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="%(message)s"
    )
    try:
        if args.command == "cylinder":
            return _cmd_cylinder(args)
        if args.command == "reproduce":
            return _cmd_reproduce(args)
        if args.command == "verify":
            return _cmd_verify(args)
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "plot":
            return _cmd_plot(args)
        if args.command == "lab":
            return _cmd_lab(args)
        if args.command == "fos":
            return _cmd_fos(args)
        if args.command == "study":
            return _cmd_study(args)
        if args.command == "sweep":
            return _cmd_sweep(args)
        if args.command == "examples":
            return _cmd_examples(args)
        if args.command == "compare":
            from .errors import require_int
            from .experiments.study import compare, write

            require_int("steps", args.steps, 1)
            outcomes = compare(lambda s: print(s, flush=True), args.steps)
            write(outcomes, args.out, args.markdown)
            print(f"wrote {args.out / 'compare.md'}")
            return 0
    except CmpmInputError as exc:
        print(f"cmpm: error: {printable(str(exc))}", file=sys.stderr)
        return EXIT_USER_ERROR
    except SolverError as exc:
        print(f"cmpm: solver failed: {printable(str(exc))}", file=sys.stderr)
        return 1
    except OSError as exc:  # reading or writing a file failed (permissions, disk, names)
        if isinstance(exc, BrokenPipeError):
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"cmpm: error: {printable(where + (exc.strerror or str(exc)))}", file=sys.stderr)
        return 1
    parser.error(f"unknown command {args.command!r}")
    return EXIT_USER_ERROR


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
