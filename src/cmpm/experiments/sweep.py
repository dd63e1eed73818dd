"""``cmpm sweep SWEEP.toml``: many runs of one case on Dask — random-field realisations
(Monte Carlo, the random material point method) or parameter ranges.

A sweep file::

    [sweep]
    case = "slope_random.toml"   # the base case, relative to the sweep file
    analysis = "fos"             # per realisation: "fos" (strength reduction) or "run"
    realisations = 100           # random-field realisations: every [[random_fields]]
    seed = 2017                  #   seed is replaced by one spawned from this seed
    # or parameters instead (or as well): a grid of values, or Latin-hypercube samples
    # [[sweep.parameters]]
    # key = "materials[0].su"
    # values = [20.0, 25.0, 30.0]          # a grid (the product over parameters), or
    # range = [20.0, 30.0]                 # with samples = N: Latin hypercube
    # samples = 50

Realisation i runs in ``r#####`` of the output folder, as a normal run of its resolved
case (``case.toml`` beside its results); its row (inputs, factor of safety or the run's
largest displacement, the run-out and failed volume of the points that moved more than
``moved`` [m] (default 0.1), status, message, seconds) is written last, atomically, as
``row.json``: a sweep that is stopped and started again skips the realisations that have
one, and ``--only I`` re-runs realisation i alone, bit for bit (its seed is spawned from
the sweep seed by ``numpy.random.SeedSequence``, independent of the count).  A failing
realisation records its status and message and the sweep goes on.

Execution is ``dask.distributed``: a ``LocalCluster`` with one single-threaded worker
per core by default (``--workers N``), or an existing cluster (``--scheduler ADDRESS``;
its workers need cmpm installed and the output folder on shared storage).  The table
of all rows is ``sweep.csv`` (and ``sweep.parquet`` with pyarrow), the probability of
failure P[F < 1] with its 95 % Wilson interval in ``summary.json``.
"""

from __future__ import annotations

import itertools
import json
import logging
import math
import os
import re
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import config
from ..errors import CmpmInputError, SolverError, did_you_mean
from ..grid.structured import PointsOutsideGridError
from ..io import write_atomic, write_csv, write_json

ANALYSES = ("fos", "run")
_SWEEP_KEYS = ("case", "analysis", "realisations", "seed", "parameters", "max_displacement",
               "moved")  # fmt: skip
_PARAM_KEYS = ("key", "values", "range", "samples")
#: realisations a sweep may hold (a row and a folder each)
MAX_REALISATIONS = 1_000_000


@dataclass(frozen=True)
class Realisation:
    """One run of the sweep: its index, random-field seed (None: the case's own) and the
    case keys it sets."""

    index: int
    seed: int | None
    values: dict[str, float] = field(default_factory=dict)

    @property
    def folder(self) -> str:
        """Its sub-folder name."""
        return f"r{self.index:05d}"


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file."""

    path: Path
    case: dict[str, Any]  # the resolved base case
    analysis: str
    realisations: list[Realisation]
    max_displacement: float = math.inf
    moved: float = 0.1  # [m] a point that moved more belongs to the failed mass


def _err(key: str, value: Any, what: str) -> CmpmInputError:
    return CmpmInputError(f"sweep.{key}" if not key.startswith("sweep") else key, value, what)


_PATH = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(\[(\d+)\])?$")


def _split(key: str) -> list[tuple[str, int | None]]:
    parts = []
    for part in key.split("."):
        m = _PATH.match(part)
        if m is None:
            raise _err("parameters.key", key, "must be a case key path like materials[0].su")
        parts.append((m.group(1), None if m.group(3) is None else int(m.group(3))))
    return parts


def set_key(case: dict[str, Any], key: str, value: float) -> None:
    """Set ``key`` (``materials[0].su``, ``grid.cells`` …) of a raw case dict in place."""
    parts = _split(key)
    node: Any = case
    for i, (name, idx) in enumerate(parts):
        last = i == len(parts) - 1
        if not isinstance(node, dict) or name not in node:
            have = list(node) if isinstance(node, dict) else []
            raise _err("parameters.key", key, f"{name!r} is not in the case"
                       f"{did_you_mean(name, have)}")  # fmt: skip
        if idx is None:
            if last:
                node[name] = value
            else:
                node = node[name]
            continue
        seq = node[name]
        if not isinstance(seq, list) or idx >= len(seq):
            raise _err("parameters.key", key, f"{name} has no entry [{idx}]")
        if last:
            seq[idx] = value
        else:
            node = seq[idx]


def load(path: str | Path) -> Sweep:
    """Read and validate a sweep file (one line naming the key for any error)."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise _err("sweep", str(path), "is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise _err("sweep", str(path), f"is not valid TOML ({exc})") from None
    if set(raw) != {"sweep"}:
        extra = sorted(set(raw) - {"sweep"})
        raise _err("sweep", extra or "(missing)", "a sweep file holds one [sweep] table")
    sw = raw["sweep"]
    for k in sw:
        if k not in _SWEEP_KEYS:
            raise _err(k, sw[k], f"unknown key{did_you_mean(k, _SWEEP_KEYS)}; allowed: "
                       f"{', '.join(_SWEEP_KEYS)}")  # fmt: skip
    if not isinstance(sw.get("case"), str):
        raise _err("case", sw.get("case"), "must name the base case file")
    case_path = (path.parent / sw["case"]).resolve()
    if not case_path.is_file():
        raise _err("case", sw["case"], f"no such file ({case_path})")
    base = config.load(case_path)
    analysis = sw.get("analysis", "fos")
    if analysis not in ANALYSES:
        raise _err("analysis", analysis, f"must be one of {', '.join(ANALYSES)}")
    n = sw.get("realisations", 0)
    if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= MAX_REALISATIONS:
        raise _err("realisations", n, f"must be an integer 0..{MAX_REALISATIONS}")
    seed = sw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err("seed", seed, "must be an integer >= 0")
    if n and not base["random_fields"]:
        raise _err("realisations", n, "the case has no [[random_fields]] to realise")
    dmax = sw.get("max_displacement", math.inf)
    if isinstance(dmax, bool) or not isinstance(dmax, int | float) or not dmax > 0:
        raise _err("max_displacement", dmax, "must be a number > 0 [m]")
    moved = sw.get("moved", 0.1)
    if isinstance(moved, bool) or not isinstance(moved, int | float) or not 0 < moved < math.inf:
        raise _err("moved", moved, "must be a number > 0 [m]")
    grid = _parameters(sw.get("parameters", []), base, seed)
    if not n and not grid:
        raise _err("sweep", "(empty)", "give realisations = N or [[sweep.parameters]]")
    seeds = _seeds(seed, n) if n else [None]
    points = grid or [{}]
    reals = [Realisation(i, s, dict(v))
             for i, (s, v) in enumerate(itertools.product(seeds, points))]  # fmt: skip
    if len(reals) > MAX_REALISATIONS:
        raise _err("sweep", len(reals), f"holds more than {MAX_REALISATIONS} realisations")
    sweep = Sweep(path, base, analysis, reals, float(dmax), float(moved))
    case_of(sweep, reals[0])  # every key resolves: refuse a bad sweep before any worker
    if grid:
        case_of(sweep, reals[-1])
    return sweep


def _seeds(seed: int, n: int) -> list[int]:
    from ..randomfield import realisation_seeds

    return realisation_seeds(seed, n)


def _parameters(params: Any, base: dict[str, Any], seed: int) -> list[dict[str, float]]:
    """The parameter points: the product of the value lists, or Latin-hypercube samples
    of the ranges (all ranged parameters share one sample count)."""
    if not isinstance(params, list):
        raise _err("parameters", params, "must be an array of tables ([[sweep.parameters]])")
    lists: dict[str, list[float]] = {}
    ranges: dict[str, tuple[float, float]] = {}
    samples = None
    for i, p in enumerate(params):
        where = f"parameters[{i}]"
        if not isinstance(p, dict):
            raise _err(where, p, "must be a table")
        for k in p:
            if k not in _PARAM_KEYS:
                raise _err(f"{where}.{k}", p[k], f"unknown key{did_you_mean(k, _PARAM_KEYS)}")
        key = p.get("key")
        if not isinstance(key, str):
            raise _err(f"{where}.key", key, "must be a case key path like materials[0].su")
        _split(key)
        if ("values" in p) == ("range" in p):
            raise _err(where, key, "give values = [...] or range = [lo, hi] (one of them)")
        if "values" in p:
            v = p["values"]
            if (
                not isinstance(v, list)
                or not v
                or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
            ):
                raise _err(f"{where}.values", v, "must be a non-empty array of numbers")
            lists[key] = [float(x) for x in v]
            continue
        r = p["range"]
        if (not isinstance(r, list) or len(r) != 2
                or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in r)
                or not r[0] < r[1]):  # fmt: skip
            raise _err(f"{where}.range", r, "must be [lo, hi] with lo < hi")
        s = p.get("samples")
        if isinstance(s, bool) or not isinstance(s, int) or not 1 <= s <= MAX_REALISATIONS:
            raise _err(f"{where}.samples", s, "a range needs samples = N (1..10^6)")
        if samples is not None and s != samples:
            raise _err(f"{where}.samples", s, f"every range shares one count ({samples})")
        samples = s
        ranges[key] = (float(r[0]), float(r[1]))
    points: list[dict[str, float]] = [dict(zip(lists, c, strict=True))
                                      for c in itertools.product(*lists.values())]  # fmt: skip
    if ranges:
        assert samples is not None
        from scipy.stats import qmc

        u = qmc.LatinHypercube(d=len(ranges), seed=np.random.default_rng(seed)).random(samples)
        lo = np.array([a for a, _ in ranges.values()])
        hi = np.array([b for _, b in ranges.values()])
        lhs = [dict(zip(ranges, lo + row * (hi - lo), strict=True)) for row in u]
        points = [{**a, **b} for a in (points or [{}]) for b in lhs]
    return [p for p in points if p]


def case_of(sweep: Sweep, r: Realisation) -> dict[str, Any]:
    """The resolved case of realisation ``r``."""
    raw = config.editable(sweep.case)
    if r.seed is not None:
        for rf in raw["random_fields"]:
            rf["seed"] = r.seed
    for k, v in r.values.items():
        set_key(raw, k, v)
    try:
        return config.resolve(raw)
    except CmpmInputError as exc:
        what = f"realisation {r.index}" + (f" ({r.values})" if r.values else "")
        raise _err("sweep", what, f"gives an invalid case: {exc}") from None


def run_one(sweep: Sweep, r: Realisation, out: Path) -> dict[str, Any]:
    """Run realisation ``r`` into ``out / r.folder``; its row, also written there last
    (atomically) as ``row.json``.  Never raises for a failing run: the row says why."""
    from .. import kernels

    if kernels.backend() == "numba":  # one thread per single-threaded worker
        import numba  # type: ignore[import-not-found]

        numba.set_num_threads(1)
    folder = out / r.folder
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    row: dict[str, Any] = {"index": r.index, "seed": r.seed, **r.values}
    try:
        case = case_of(sweep, r)
        write_atomic(folder / "case.toml", config.dumps(case))
        row.update(_analyse(sweep, case, folder))
        row["status"], row["message"] = "complete", ""
    except Exception as exc:  # any failure is this realisation's: recorded, the sweep goes on
        what = str(exc) if isinstance(exc, CmpmInputError | SolverError) else (
            f"{type(exc).__name__}: {exc}")  # fmt: skip
        row.update(status="failed", message=what[:500])
    row["seconds"] = time.perf_counter() - t0
    write_json(folder / "row.json", row)
    return row


def _analyse(sweep: Sweep, case: dict[str, Any], folder: Path) -> dict[str, Any]:
    from ..runner import preflight

    problem, settings = preflight(case)
    if sweep.analysis == "fos":
        from ..strength import factor_of_safety

        sr = case.get("strength_reduction") or config.STRENGTH_REDUCTION("sr", {})
        dmax = min(sweep.max_displacement, sr.get("max_displacement") or math.inf)
        try:
            fos = factor_of_safety(problem, settings, sr["lo"], sr["hi"], sr["tolerance"],
                                   max_displacement=dmax)  # fmt: skip
        except CmpmInputError as exc:  # F outside the bracket: a result, not a failure
            if exc.field == "strength reduction hi":
                return {"factor": math.inf, "failed": False, "note": "F above the bracket"}
            if exc.field == "strength reduction lo":
                return {"factor": 0.0, "failed": True, "note": "F below the bracket"}
            raise
        res = fos.result
        out = {"factor": fos.factor, "failed": fos.factor < 1.0, **_motion(sweep, problem, res),
               "trials": len(fos.trials), "note": ""}  # fmt: skip
        if res is not None:
            _write_points(folder, res.points, problem)
        return out
    from ..solver.quasistatic import run

    try:
        res = run(problem, settings)
    except (SolverError, PointsOutsideGridError) as exc:  # no equilibrium, or run out
        return {"factor": math.nan, "failed": True, "note": str(exc)[:300]}
    motion = _motion(sweep, problem, res)
    _write_points(folder, res.points, problem)
    return {"failed": motion["max_displacement"] > sweep.max_displacement, **motion, "note": ""}


def _motion(sweep: Sweep, problem: Any, res: Any) -> dict[str, float]:
    """The largest point displacement, the run-out and the failed volume of the points that
    moved more than ``sweep.moved`` (:func:`cmpm.measures.failed_mass`); NaN without a
    result."""
    if res is None:
        return {"max_displacement": math.nan, "runout": math.nan, "failed_volume": math.nan}
    from ..measures import failed_mass

    u = res.points.position - problem.points.position
    runout, volume = failed_mass(u, problem.points.volume, sweep.moved)
    d = float(np.max(np.linalg.norm(u, axis=1)))
    return {"max_displacement": d, "runout": runout, "failed_volume": volume}


def _write_points(folder: Path, points: Any, problem: Any) -> None:
    """The points at the result (position, strength and friction ratios, equivalent plastic
    strain)."""
    st = points.state
    cols = [points.position[:, 0], points.position[:, 1], st.get("strength", np.ones(points.n)),
            st.get("friction", np.ones(points.n)), st.get("eps_q", np.zeros(points.n))]  # fmt: skip
    write_csv(folder / "points.csv", ["x", "y", "strength", "friction", "eps_q"], cols)


def finished(out: Path, r: Realisation) -> dict[str, Any] | None:
    """The row of a realisation already run (a complete or failed ``row.json``)."""
    f = out / r.folder / "row.json"
    try:
        row = json.loads(f.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return row if isinstance(row, dict) and row.get("status") in ("complete", "failed") else None


def run_sweep(
    sweep: Sweep,
    out: Path,
    scheduler: str | None = None,
    workers: int | None = None,
    only: list[int] | None = None,
    progress: Callable[[int, int, dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run every realisation not finished yet on Dask; returns every row (index order)."""
    todo = [r for r in sweep.realisations if only is None or r.index in only]
    if only is not None:
        known = {r.index for r in sweep.realisations}
        bad = [i for i in only if i not in known]
        if bad:
            raise CmpmInputError("--only", bad[0], f"must be 0..{len(sweep.realisations) - 1}")
    rows = {} if only is not None else {r.index: row for r in todo
                                         if (row := finished(out, r)) is not None}  # fmt: skip
    pending = [r for r in todo if r.index not in rows]
    done = len(rows)
    if pending:
        client, cluster = _client(scheduler, workers, len(pending))
        try:
            from distributed import as_completed

            futures = [client.submit(run_one, sweep, r, out, key=f"cmpm-{r.folder}-{os.getpid()}",
                                     pure=False) for r in pending]  # fmt: skip
            for fut in as_completed(futures):
                row = fut.result()
                rows[row["index"]] = row
                done += 1
                if progress:
                    progress(done, len(todo), row)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    return [rows[i] for i in sorted(rows)]


def _client(scheduler: str | None, workers: int | None, n: int) -> tuple[Any, Any]:
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise CmpmInputError("sweep", "dask", "needs dask.distributed: pip install "
                             "'cmpm[sweep]'") from None  # fmt: skip
    if scheduler:
        return Client(scheduler), None
    w = workers or os.cpu_count() or 1
    quiet = logging.getLogger("cmpm").getEffectiveLevel() > logging.DEBUG
    import dask

    # Dask starts its workers with MALLOC_TRIM_THRESHOLD_=65536, which makes glibc hand
    # every freed numpy buffer back to the system: measured 40 % slower realisations
    # (benchmarks/sweep_timing.py).  Keep its single-threaded BLAS/OpenMP, drop the trim.
    # Its statistical profiler samples the task thread's stack every 10 ms, and its event-loop
    # tick runs every 20 ms, each taking the GIL from the realisation: measured 8-16 % slower
    # realisations in a worker than in a plain process, -5 % with both eased (profiler off,
    # a 1 s tick, no GIL-contention sampling; benchmarks/sweep_timing.py).
    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    env.pop("MALLOC_TRIM_THRESHOLD_", None)
    own = {
        "distributed.nanny.pre-spawn-environ": env,
        "distributed.worker.profile.enabled": False,
        "distributed.admin.system-monitor.gil.enabled": False,
        "distributed.admin.tick.interval": "1s",
    }
    with dask.config.set(own):  # this cluster only
        cluster = LocalCluster(n_workers=max(1, min(w, n)), threads_per_worker=1,
                               processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR if quiet else logging.INFO)  # fmt: skip
    return Client(cluster), cluster


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The 95 % Wilson score interval of a probability from k of n."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    # (the bounds are exactly 0 and 1 at k = 0 and k = n: no round-off left there)
    return (0.0 if k == 0 else max(0.0, c - h), 1.0 if k == n else min(1.0, c + h))


def write_results(sweep: Sweep, rows: list[dict[str, Any]], out: Path) -> list[str]:
    """sweep.csv (and sweep.parquet with pyarrow), summary.json and sweep.png."""
    keys = ["index", "seed", *sorted({k for r in sweep.realisations for k in r.values}),
            "status", "factor", "failed", "max_displacement", "trials", "seconds", "note",
            "message"]  # fmt: skip
    cols = [[_cell(r.get(k)) for r in rows] for k in keys]
    write_csv(out / "sweep.csv", keys, cols)
    files = ["sweep.csv"]
    try:
        import pyarrow as pa  # type: ignore[import-not-found]
        import pyarrow.parquet as pq  # type: ignore[import-not-found]
    except ImportError:
        pass
    else:
        sink = pa.BufferOutputStream()
        # missing values as nulls (the CSV leaves them empty)
        table = {k: pa.array([int(v) if isinstance(v, bool) else v
                              for v in (r.get(k) for r in rows)]) for k in keys}  # fmt: skip
        pq.write_table(pa.table(table), sink, compression="zstd")
        write_atomic(out / "sweep.parquet", memoryview(sink.getvalue()))
        files.append("sweep.parquet")
    ok = [r for r in rows if r.get("status") == "complete"]
    k = sum(1 for r in ok if r.get("failed"))
    fs = [r["factor"] for r in with_factor(ok)]
    summary = {
        "realisations": len(sweep.realisations),
        "run": len(rows),
        "complete": len(ok),
        "failed_runs": len(rows) - len(ok),
        "analysis": sweep.analysis,
        "probability_of_failure": k / len(ok) if ok else None,
        "probability_of_failure_95": list(wilson(k, len(ok))) if ok else None,
        "factor_mean": float(np.mean(fs)) if fs else None,
        "factor_std": float(np.std(fs, ddof=1)) if len(fs) > 1 else None,
    }
    write_json(out / "summary.json", summary)
    files.append("summary.json")
    from ..plots import have_matplotlib

    if have_matplotlib() and fs:
        files.append(_plot(ok, out, out / "sweep.png").name)
    return files


def plot_folder(folder: Path, target: Path | None = None) -> Path:
    """``cmpm plot`` of a sweep folder: sweep.png (or ``target``) from the rows of its
    finished realisations."""
    rows = []
    for f in sorted(Path(folder).glob("r*/row.json")):
        try:
            row = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if isinstance(row, dict) and row.get("status") == "complete":
            rows.append(row)
    if not with_factor(rows):
        raise CmpmInputError("folder", str(folder), "holds no finished realisation with a "
                             "factor of safety (r#####/row.json)")  # fmt: skip
    return _plot(rows, Path(folder), target or Path(folder) / "sweep.png")


def with_factor(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows holding a finite factor of safety."""
    return [r for r in rows if isinstance(r.get("factor"), float | int)
            and not isinstance(r["factor"], bool) and math.isfinite(r["factor"])]  # fmt: skip


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, bool):
        return int(v)
    return v


def _plot(rows: list[dict[str, Any]], out: Path, target: Path) -> Path:
    """Histogram and empirical CDF of F with P[F < 1] and its 95 % interval, the
    convergence of that probability with the number of realisations, and the weakest
    realisation's field of strength with its mechanism."""
    from ..plots import _pyplot, save_figure

    plt = _pyplot()
    finite = with_factor(rows)
    F = np.array([r["factor"] for r in finite])
    fig, axes = plt.subplots(2, 3, figsize=(14, 8))
    (a, b, c), (d, e, f) = axes
    a.hist(F, bins=max(5, int(np.sqrt(F.size))), color="C0", alpha=0.8)
    a.axvline(1.0, color="C3", ls="--", label="F = 1")
    a.set_xlabel("factor of safety F")
    a.set_ylabel("realisations")
    a.legend()
    xs = np.sort(F)
    b.step(xs, np.arange(1, xs.size + 1) / xs.size, where="post")
    k = int(np.sum(F < 1.0))
    lo, hi = wilson(k, F.size)
    b.axvline(1.0, color="C3", ls="--")
    b.set_title(f"P[F < 1] = {k / F.size:.3g} (95 %: {lo:.3g}–{hi:.3g})")
    b.set_xlabel("factor of safety F")
    b.set_ylabel("empirical CDF")
    order = np.array([r["index"] for r in finite])
    fails = (F[np.argsort(order)] < 1.0).astype(float)
    n = np.arange(1, fails.size + 1)
    pf = np.cumsum(fails) / n
    band = np.array([wilson(int(x), int(m)) for x, m in zip(np.cumsum(fails), n, strict=True)])
    c.plot(n, pf, label="P[F < 1]")
    c.fill_between(n, band[:, 0], band[:, 1], alpha=0.3, label="95 % (Wilson)")
    c.set_xlabel("realisations")
    c.set_ylabel("probability of failure")
    c.legend()
    for ax in (a, b, c):
        ax.grid(True, alpha=0.3)
    # the weakest realisation: its field of strength and its mechanism
    weakest = min(finite, key=lambda r: r["factor"])
    pts = out / f"r{weakest['index']:05d}" / "points.csv"
    if pts.is_file():
        t = np.genfromtxt(pts, delimiter=",", names=True)
        for ax, col, label in ((d, "strength", "strength / material's"),
                               (e, "eps_q", "equivalent plastic strain")):  # fmt: skip
            sc = ax.scatter(t["x"], t["y"], c=t[col], s=3, cmap="viridis")
            fig.colorbar(sc, ax=ax, label=label)
            ax.set_aspect("equal")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
        d.set_title(f"weakest realisation r{weakest['index']:05d}: its strength")
        e.set_title(f"its mechanism at F = {weakest['factor']:.4g}")
    else:
        d.set_visible(False)
        e.set_visible(False)
    f.set_visible(False)
    fig.tight_layout()
    return save_figure(fig, target)
