"""Run a case file: outputs per step, checkpoints, resume, progress, clean interruption.

Output folder layout (every file written atomically; ``status.json`` saying ``complete``
is written last, after ``summary.json``: it is the run's commit point):

* ``case.resolved.toml`` — the case with every default filled in;
* ``points_NNNNN.csv`` — material points after step N (every ``output.every`` steps;
  always written: it is what ``cmpm plot`` and a resume read);
* ``points_NNNNN.vtu``, ``grid_NNNNN.vtu`` and ``points.pvd``, ``grid.pvd`` (``vtu``
  format: binary appended VTU, :mod:`cmpm.vtk`) — for ParaView;
* ``points_NNNNN.parquet`` (``parquet`` format, needs ``pyarrow``) — the point table
  zstd-compressed and columnar, for large runs;
* ``checkpoint.npz`` — the state after the last checkpointed step;
* ``run_log.jsonl`` — a line per step: Newton history, timings, the analytic record
  (appended every step and synced before each checkpoint, so a resumed run's summary
  covers every step);
* ``status.json`` — ``running`` / ``interrupted`` / ``failed`` / ``complete``;
* ``summary.json`` — steps, timings and, for cases with ``[analytic]``, the errors.

``cmpm run --resume FOLDER`` rebuilds the problem from ``case.resolved.toml``, restores
the checkpoint and continues; the results are bit-for-bit those of an uninterrupted run
(the algorithm is deterministic and kconst is assembled from the initial points).  A run
stopped after its last checkpoint but before its commit only writes the missing tail
(``.pvd``, summary, status); one stopped before its first checkpoint starts again from
step 0 in the same folder.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import os
import sys
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from . import config, monitor
from ._types import FloatArray
from .analytic.lame import LameCylinder
from .analytic.plastic_cylinder import TrescaCylinder
from .basis.base import BASES
from .errors import CmpmInputError, SolverError, interrupted
from .io import write_atomic, write_csv, write_json
from .measures import failed_mass, rms
from .points import MaterialPoints
from .problem import Problem
from .recovery.double_mapping import smooth_stress
from .solver.quasistatic import RunState, StepResult, steps
from .vtk import VTK_QUAD, VTK_QUADRATIC_QUAD, VTK_VERTEX, write_vtu

log = logging.getLogger(__name__)


class Progress:
    """Progress on stderr: a redrawn one-line bar on a terminal; off a terminal (a batch
    log) a plain line per step, at most one every ``interval`` seconds, and always the last
    step; nothing when disabled (``--no-progress``)."""

    def __init__(self, total: int, enabled: bool | None = None, interval: float = 5.0) -> None:
        self.total = total
        self.enabled = True if enabled is None else enabled
        self.bar = sys.stderr.isatty() if enabled is None else enabled
        self.interval = interval
        self.t0 = self.last = time.perf_counter()

    def update(
        self, step: int, seconds: float, unknowns: int, residual: float, iterations: int = 1
    ) -> None:
        """Redraw the bar (or log a line) after ``step``."""
        if not self.enabled:
            return
        its = f"{iterations} iteration{'s' if iterations != 1 else ''}"
        if not self.bar:
            now = time.perf_counter()
            if now - self.last < self.interval and step != self.total and step != 1:
                return
            self.last = now
            sys.stderr.write(
                f"step {step}/{self.total}: {its}, residual {residual:.1e}, "
                f"{seconds:.2f} s/step, {now - self.t0:.0f} s elapsed\n"
            )
            sys.stderr.flush()
            return
        width = 24
        done = int(width * step / self.total)
        bar = "#" * done + "." * (width - done)
        sys.stderr.write(
            f"\r[{bar}] step {step}/{self.total}  {seconds:.2f} s/step  "
            f"{its}, {unknowns} unknowns, residual {residual:.1e}"
        )
        sys.stderr.flush()

    def close(self) -> None:
        """End the line."""
        if self.enabled:
            lead = "\n" if self.bar else ""
            sys.stderr.write(f"{lead}{self.total} steps in {time.perf_counter() - self.t0:.1f} s\n")


def _field_names(axisymmetric: bool) -> tuple[list[str], list[str], list[str]]:
    if axisymmetric:
        return (
            ["r", "z"],
            ["sigma_r", "sigma_z", "sigma_theta", "tau_rz"],
            ["eps_r", "eps_z", "eps_theta", "gamma_rz"],
        )
    return (
        ["x", "y"],
        ["sigma_xx", "sigma_yy", "sigma_zz", "sigma_xy"],
        ["eps_xx", "eps_yy", "eps_zz", "gamma_xy"],
    )


def point_table(
    points: MaterialPoints,
    cell: np.ndarray,
    axisymmetric: bool,
    displacement: np.ndarray | None = None,
    smoothed: dict[str, np.ndarray] | None = None,
) -> tuple[list[str], list[Any]]:
    """Header and columns of a per-point table.

    ``displacement``: (n, 2) totals; ``smoothed``: smoother name -> (n, 4) stresses,
    written as ``sigma_xx_<name>`` ... after the stresses.
    """
    xy, sig, eps = _field_names(axisymmetric)
    header = ["point", *xy, *sig, *eps, "volume", "mass", "cell", "material"]
    cols: list[Any] = [np.arange(points.n), points.position[:, 0], points.position[:, 1]]
    if displacement is not None:
        header[3:3] = [f"u_{xy[0]}", f"u_{xy[1]}"]
        cols += [displacement[:, 0], displacement[:, 1]]
    cols += list(points.stress.T)
    for name, sig_s in (smoothed or {}).items():
        header[len(cols) : len(cols)] = [f"{c}_{name}" for c in sig]
        cols += list(np.asarray(sig_s).T)
    cols += list(points.strain.T)
    cols += [points.volume, points.mass, cell, points.material]
    for k, v in sorted(points.state.items()):
        arr = np.asarray(v).reshape(points.n, -1)
        for j in range(arr.shape[1]):
            header.append(f"{k}_{j}" if arr.shape[1] > 1 else k)
            cols.append(arr[:, j])
    return header, cols


def write_vtu_step(
    out: Path,
    step: int,
    problem: Problem,
    points: MaterialPoints,
    s: StepResult,
    table: tuple[list[str], list[Any]] | None = None,
) -> list[str]:
    """Material points (vertex cells with every field of ``table``, default the
    :func:`point_table`) and grid (nodal Δu) as binary VTU (:mod:`cmpm.vtk`)."""
    ax = problem.kinematics.axisymmetric
    header, cols = table or point_table(
        points,
        s.cell if s.cell.size == points.n else np.zeros(points.n),
        ax,
        points.position - problem.points.position,
    )
    data = {
        h: np.asarray(c, dtype=float)
        for h, c in zip(header, cols, strict=True)
        if h not in ("x", "y", "r", "z", "u_x", "u_y", "u_r", "u_z")
    }
    u = np.column_stack([points.position - problem.points.position, np.zeros(points.n)])
    data["displacement"] = u
    write_vtu(out / f"points_{step:05d}.vtu", points.position, None, VTK_VERTEX, data)
    grid = problem.grid
    kind = VTK_QUAD if grid.element.name == "q4" else VTK_QUADRATIC_QUAD
    du = np.column_stack([s.du, np.zeros(grid.n_nodes)])
    write_vtu(
        out / f"grid_{step:05d}.vtu", grid.nodes, grid.cells, kind,
        {"du": du, "known": s.known.astype(float)},
    )  # fmt: skip
    return [f"points_{step:05d}.vtu", f"grid_{step:05d}.vtu"]


def write_parquet_step(out: Path, step: int, header: list[str], cols: list[Any]) -> str:
    """The point table of a step as a zstd-compressed Parquet file (pyarrow), atomically."""
    import pyarrow as pa  # type: ignore[import-not-found]
    import pyarrow.parquet as pq  # type: ignore[import-not-found]

    name = f"points_{step:05d}.parquet"
    table = pa.table({h: np.asarray(c) for h, c in zip(header, cols, strict=True)})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd")
    write_atomic(out / name, memoryview(sink.getvalue()))
    return name


def write_pvd(out: Path, prefix: str, steps: list[int]) -> None:
    """A ParaView time series over the step files ``prefix_NNNNN.vtu``."""
    items = "\n".join(
        f'    <DataSet timestep="{n}" group="" part="0" file="{prefix}_{n:05d}.vtu"/>'
        for n in steps
    )
    xml = (
        '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
        f"{items}\n  </Collection>\n</VTKFile>\n"
    )
    write_atomic(out / f"{prefix}.pvd", xml)


def save_checkpoint(path: Path, state: RunState) -> None:
    """Write the state atomically as .npz."""
    p = state.points
    arrays: dict[str, Any] = {
        "step": np.array(state.step),
        "load_factor": np.array(state.load_factor),
        "stage": np.array(state.stage),
        "stage_step": np.array(state.stage_step),
        "time": np.array(state.time),
        "held": np.array(state.held, dtype=float),
        "position": p.position,
        "volume": p.volume,
        "stress": p.stress,
        "strain": p.strain,
        "material": p.material,
        "mass": p.mass,
        "domain": p.domain,
        "corners": p.corner_positions(),
    }
    for k, v in p.state.items():
        arrays[f"state__{k}"] = v
    for i, m in enumerate(state.surface_markers):
        arrays[f"surface__{i}"] = m
    for i, m in enumerate(state.traction_markers):
        arrays[f"traction__{i}"] = m
    for j, markers in enumerate(state.held_markers):
        arrays[f"held_count__{j}"] = np.array(len(markers))
        for i, m in enumerate(markers):
            arrays[f"held__{j}__{i}"] = m
    arrays["digest"] = np.frombuffer(_digest(arrays), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    write_atomic(path, buf.getvalue())


def _digest(arrays: dict[str, Any]) -> bytes:
    """SHA-256 over the names, shapes, dtypes and bytes of the arrays (not "digest")."""
    h = hashlib.sha256()
    for k in sorted(a for a in arrays if a != "digest"):
        v = np.ascontiguousarray(arrays[k])
        h.update(f"{k}|{v.dtype.str}|{v.shape}|".encode())
        h.update(v.tobytes())
    return h.digest()


#: the largest array a checkpoint member may declare, per material point: (n, 4, 2) corners
#: are the widest (8 values); with room for the state variables
_BYTES_PER_POINT = 8 * 64


def _refuse(path: Path, why: str) -> CmpmInputError:
    return CmpmInputError("checkpoint", str(path), f"{why}; start the run again with --overwrite")


def load_checkpoint(path: Path, problem: Problem | None = None) -> RunState:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Refused with one line (:class:`CmpmInputError`): a file that is not a readable
    checkpoint (truncated, corrupt), one whose digest does not match its arrays (changed
    after it was written), members declaring more data than the points can hold (checked
    from the zip directory before anything is allocated), non-finite values, and — given
    the ``problem`` — one from another case (point count, step range).
    """
    n = problem.points.n if problem is not None else None
    limit = 1 << 30 if n is None else 4096 + _BYTES_PER_POINT * max(n, 1)
    try:
        with zipfile.ZipFile(path) as zf:  # the directory only: nothing is allocated yet
            big = [i for i in zf.infolist() if i.file_size > limit]
        if big:
            raise _refuse(path, f"declares {big[0].file_size} bytes for {big[0].filename}")
        state, arrays = _read_checkpoint(path)
    except CmpmInputError:
        raise
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise _refuse(path, f"is not a readable checkpoint ({type(exc).__name__})") from None
    if "digest" not in arrays or bytes(arrays["digest"]) != _digest(arrays):
        raise _refuse(path, "does not match its digest (changed or damaged after it was written)")
    if not all(np.all(np.isfinite(v)) for v in arrays.values() if v.dtype.kind == "f"):
        raise _refuse(path, "holds non-finite values")
    if problem is not None:
        if state.points.n != problem.points.n:
            raise _refuse(
                path, f"is from another case ({state.points.n} points, this case has {n})"
            )
        if not 0 <= state.step <= problem.total_steps:
            raise _refuse(path, f"is at step {state.step} of a {problem.total_steps}-step case")
    return state


def _read_checkpoint(path: Path) -> tuple[RunState, dict[str, Any]]:
    """The run state of a checkpoint file, and its arrays by name."""
    with np.load(path, allow_pickle=False) as z:
        a = {k: z[k] for k in z.files}
    if {"load_factor", "stage", "stage_step", "held"} - set(a):
        raise CmpmInputError(
            "checkpoint",
            str(path),
            "has no load factor or stage (written by an older cmpm): start the run again",
        )
    pts = MaterialPoints(
        a["position"], a["volume"], a["stress"], a["strain"], a["material"],
        {k.split("__", 1)[1]: v for k, v in a.items() if k.startswith("state__")},
        a["mass"], a["domain"], a["corners"],
    )  # fmt: skip
    surf = [a[f"surface__{i}"] for i in range(sum(k.startswith("surface__") for k in a))]
    trac = [a[f"traction__{i}"] for i in range(sum(k.startswith("traction__") for k in a))]
    held = [float(x) for x in a["held"]]
    held_markers = [
        [a[f"held__{j}__{i}"] for i in range(int(a[f"held_count__{j}"]))] for j in range(len(held))
    ]
    state = RunState(
        int(a["step"]), pts, surf, trac, float(a["load_factor"]), int(a["stage"]),
        int(a["stage_step"]), held, held_markers,
        float(a["time"]) if "time" in a else 0.0,  # older checkpoints: runs without time
    )  # fmt: skip
    return state, a


# -- analytic comparison ---------------------------------------------------------------
def step_record(case: dict[str, Any], problem: Problem, s: StepResult) -> dict[str, Any] | None:
    """The part of a step's analytic comparison that needs the step itself (kept in the
    run log, so the summary after a resume covers the whole run): the per-step Lamé error
    row, the footing force.  None when the case's comparison needs only the final state."""
    spec = case.get("analytic")
    kind = spec["solution"] if spec else None
    if kind == "prandtl_footing":  # the first surface condition is the footing base
        assert s.surface_reactions is not None
        return {"footing_force": -float(np.sum(s.surface_reactions[0]))}
    if kind != "lame_displacement":
        return None
    mat = case["materials"][0]
    ri, re = case["grid"]["x"]
    scale = np.asarray(problem.scale, float)
    surf = bool(problem.surfaces)
    delta = (
        problem.surfaces[0].increment
        if surf
        else next(
            d.values()[0]
            for d in problem.displacements
            if d.component == 0 and np.any(d.values() != 0)
        )
    )
    rb = ri + (s.step - 1) * delta * scale[s.step - 1] if surf else ri
    lame = LameCylinder(rb, re, mat["E"], mat["nu"])
    d = delta * scale[s.step - 1]
    ex = lame.stress_displacement_driven(s.position[:, 0], d)
    norm = abs(float(lame.stress_displacement_driven(np.array([rb]), d)[0, 0]))
    e = (s.dstress[:, 0] - ex[:, 0]) / norm
    return {"step": s.step, "inner_radius": rb, "rms": rms(e), "max": float(np.max(np.abs(e)))}


def analytic_errors(
    case: dict[str, Any],
    problem: Problem,
    records: list[dict[str, Any]],
    final: MaterialPoints,
) -> dict[str, Any]:
    """Errors against the case's ``[analytic]`` solution (empty dict when there is none).

    ``records``: the :func:`step_record` of every step of the run (from the run log, so a
    resumed run is compared as a whole); ``final``: the points after the last step.
    """
    spec = case.get("analytic")
    if not spec:
        return {}
    kind = spec["solution"]
    mat = case["materials"][0]
    if kind == "elastica":
        return _elastica_errors(case, problem, final)
    if kind == "prandtl_footing":  # the first surface condition is the footing base
        from .problems.footing import bearing_factor_nc

        base = next(b for b in case["boundary"] if b["type"] == "surface")
        xs = problem.grid.nodes[config.boundary_nodes(problem.grid, base), 0]
        half = float(xs.max() - xs.min())  # the selected nodes, wherever the markers sit
        tresca = mat["type"] == "tresca"
        strength = mat["su"] if tresca else mat["c"]
        nc = bearing_factor_nc(0.0 if tresca else mat["phi"])
        q = float(records[-1]["footing_force"]) / half / strength
        return {
            "solution": kind,
            "measure": (
                "footing pressure / su after the last step vs 2 + pi"
                if tresca
                else "footing pressure / c after the last step vs Prandtl-Reissner N_c"
            ),
            "limit": q,
            "prandtl": nc,
            "error": q / nc - 1.0,
        }
    ri, re = case["grid"]["x"]
    if kind == "lame_displacement":
        measure = "per-step dsigma_r / |dsigma_r(r_b)|"
        return {"solution": kind, "measure": measure, "steps": records}
    exact, scale = exact_stress(case, problem, final.position, problem.points.position)
    if kind == "element_test":
        ex = np.column_stack([exact["sigma_xx"], exact["sigma_yy"], exact["sigma_xy"]])
        err = (final.stress[:, [0, 1, 3]] - ex) / scale
        return {
            "solution": kind,
            "measure": "sigma_xx, sigma_yy, sigma_xy after the last step vs the plane-strain "
            "failure state, / |sigma_yy at failure|",
            "failure_sigma_yy": -scale,
            "rms": rms(err),
            "max": float(np.max(np.abs(err))),
        }
    if kind in ("column", "surcharge"):
        err = (final.stress[:, 1] - exact["sigma_yy"]) / scale
        return {
            "solution": kind,
            "measure": "sigma_yy after the last step / scale",
            "scale": scale,
            "rms": rms(err),
            "max": float(np.max(np.abs(err))),
        }
    if kind == "tresca_cylinder":  # Hill's elastic-plastic tube, outer surface free
        ana = TrescaCylinder(ri, re, mat["su"])
        err = (
            np.column_stack(
                [final.stress[:, 0] - exact["sigma_r"], final.stress[:, 2] - exact["sigma_theta"]]
            )
            / mat["su"]
        )
        r = final.position[:, 0]
        plastic = final.state.get("eps_q", np.zeros(final.n)) > 0
        return {
            "solution": kind,
            "measure": "sigma_r, sigma_theta after the last step / su",
            "pressure": scale,
            "rms_sigma_r": rms(err[:, 0]),
            "rms_sigma_theta": rms(err[:, 1]),
            "max": float(np.max(np.abs(err))),
            "plastic_radius": float(r[plastic].max()) if plastic.any() else float(ri),
            "plastic_radius_exact": ana.plastic_radius(scale),
        }
    # lame_pressure: internal pressure from the traction on the left side, outer fixed
    err = (final.stress[:, 0] - exact["sigma_r"]) / scale
    return {
        "solution": kind,
        "measure": "sigma_r after the last step / p",
        "rms": rms(err),
        "max": float(np.max(np.abs(err))),
    }


def _elastica_errors(
    case: dict[str, Any], problem: Problem, final: MaterialPoints
) -> dict[str, Any]:
    """The tip deflection of a cantilever (the first body's rectangle [0, L] x [0, d],
    clamped at x = 0) under the dead load of the first traction, against the elastica
    (:mod:`cmpm.analytic.elastica`): the tip is the point that started nearest the
    traction segment's midpoint."""
    from .analytic.elastica import cantilever_tip

    mat = case["materials"][0]
    x0, x1, y0, y1 = case["bodies"][0]["region"]
    L, d = x1 - x0, y1 - y0
    tr = problem.tractions[0]
    total = float(np.sum(np.asarray(problem.scale, float)))
    P = -float(tr.traction[1]) * float(np.sum(tr.weights)) * total  # [kN per unit width]
    EI = mat["E"] / (1.0 - mat["nu"] ** 2) * d**3 / 12.0
    alpha = P * L**2 / EI
    mid = tr.markers.mean(axis=0)
    tip = int(np.argmin(np.linalg.norm(problem.points.position - mid, axis=1)))
    delta = -float(final.position[tip, 1] - problem.points.position[tip, 1])
    ref = cantilever_tip(alpha).deflection * L
    return {
        "solution": "elastica",
        "measure": "tip deflection after the last step vs the elastica (Euler-Bernoulli)",
        "alpha": alpha,
        "deflection": delta,
        "elastica": ref,
        "error": delta / ref - 1.0,
    }


#: the analytic solutions whose stress field :func:`exact_stress` gives at the points
FIELD_SOLUTIONS = ("column", "surcharge", "tresca_cylinder", "lame_pressure", "element_test")
#: the share of the external load on left-out nodes above which a finite-strain run warns
WEAK_LOAD_WARNING = 1e-6


def exact_stress(
    case: dict[str, Any], problem: Problem, position: FloatArray, initial: FloatArray
) -> tuple[dict[str, FloatArray], float]:
    """The closed-form stresses of the case's ``[analytic]`` solution at points with
    current ``position`` and ``initial`` position (n, 2), by point-table column name, and
    the solution's scale (ρ g H, the surcharge q, or the pressure p).  Empty when the case
    has no field solution (see :data:`FIELD_SOLUTIONS`)."""
    spec = case.get("analytic")
    kind = spec["solution"] if spec else None
    if kind not in FIELD_SOLUTIONS:
        return {}, float("nan")
    mat = case["materials"][0]
    total = float(np.sum(np.asarray(problem.scale, float)))
    if kind == "element_test":  # unconfined plane-strain compression of the first material
        from .analytic.element_tests import failure_stress

        sf = failure_stress(problem.materials.materials[0], "biaxial", 0.0)
        zero = np.zeros(position.shape[0])
        return {"sigma_xx": zero, "sigma_yy": zero + sf, "sigma_xy": zero}, abs(sf)
    if kind in ("column", "surcharge"):
        H = case["grid"]["y"][1]
        if kind == "column":
            g = abs(problem.gravity[1]) * total
            scale = mat["density"] * g * H
            return {"sigma_yy": -mat["density"] * g * (H - initial[:, 1])}, scale
        q = abs(sum(t.traction[1] for t in problem.tractions)) * total
        return {"sigma_yy": np.full(initial.shape[0], -q)}, q
    ri, re = case["grid"]["x"]
    p = sum(float(t.traction[0]) for t in problem.tractions) * total
    if kind == "tresca_cylinder":  # at the current radii (the tube is small-strain)
        ex = TrescaCylinder(ri, re, mat["su"]).stress(position[:, 0], p)
        return {"sigma_r": ex[:, 0], "sigma_theta": ex[:, 2]}, p
    lame = LameCylinder(ri, re, mat["E"], mat["nu"])
    A, B = lame.constants_pressure(p, "fixed")
    return {"sigma_r": lame.stress(initial[:, 0], A, B)[:, 0]}, p


# -- reactions -------------------------------------------------------------------------
REACTION_HEADER = ["step", "stage", "boundary", "type", "where", "Fx", "Fy", "ux_mean", "uy_mean"]


def boundary_groups(case: dict[str, Any], problem: Problem) -> list[list[dict[str, Any]]]:
    """Per stage, one entry per case-file boundary table: its key path, its nodes or its
    surface index, and its prescribed increment per unit step factor (component, value)."""
    grid = problem.grid
    out = []
    for (pre, table_), stage in zip(config.stage_tables(case), problem.all_stages, strict=True):
        groups, surface = [], 0
        disp = iter(stage.displacements)
        for i, bc in enumerate(table_["boundary"]):
            where = bc.get("side", "box" if "box" in bc else "nodes")
            g: dict[str, Any] = {"path": f"{pre}boundary[{i}]", "type": bc["type"], "where": where}
            if bc["type"] == "surface":
                g["surface"] = surface
                comp = config.COMPONENTS.index(bc["component"])
                g["increment"] = (comp, stage.surfaces[surface].increment)
                g["components"] = [comp]
                surface += 1
            else:
                g["nodes"] = config.boundary_nodes(grid, bc)
                pds = [
                    next(disp) for _ in range(len(bc["components"]) if bc["type"] == "fixed" else 1)
                ]
                g["increment"] = (pds[0].component, float(np.mean(pds[0].values())))
                g["components"] = [p.component for p in pds]
            groups.append(g)
        out.append(groups)
    return out


def reaction_table(groups: list[dict[str, Any]], s: StepResult) -> list[tuple[Any, ...]]:
    """Rows (step, stage, boundary, type, where, Fx, Fy, ux_mean, uy_mean) of one step.

    F is the force the boundary exerts on the body in the components it prescribes (summed
    over its nodes, or over the markers of a surface condition; a node shared by two
    boundaries counts in both; a component it does not prescribe is left empty); u is the
    mean displacement this stage has prescribed so far (λ × the increment per unit step
    factor).  Paper mode forms no equilibrium: no rows.
    """
    if s.reactions is None:
        return []
    rows = []
    for g in groups:
        comp, inc = g["increment"]
        u = np.zeros(2)
        u[comp] = inc * s.load_factor
        if "surface" in g:
            F = np.zeros(2)
            assert s.surface_reactions is not None
            F[comp] = float(np.sum(s.surface_reactions[g["surface"]]))
        else:
            F = s.reactions[g["nodes"]].sum(axis=0)
        Fs = [f"{F[c]:.12g}" if c in g["components"] else "" for c in (0, 1)]
        rows.append((s.step, s.stage, g["path"], g["type"], g["where"], *Fs, u[0], u[1]))
    return rows


def read_reactions(path: Path, up_to: int) -> list[tuple[Any, ...]]:
    """Rows of an earlier reactions.csv for steps <= ``up_to`` (a resumed run)."""
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines()[1:]:
        f = line.split(",")
        if int(f[0]) <= up_to:
            rows.append((int(f[0]), int(f[1]), f[2], f[3], f[4], f[5], f[6], *map(float, f[7:])))
    return rows


# -- the run -------------------------------------------------------------------------
def preflight(case: dict[str, Any]) -> tuple[Problem, Any]:
    """Everything that can refuse a case before its run: the problem and settings are
    built, every stage's method is prepared (the checks a run makes before step 1) and the
    output formats are available.  Used by ``run`` before anything is written and by
    ``run --check``.  Returns (problem, settings)."""
    from .solver.quasistatic import warn_reduced_q8
    from .solver.step import Method

    problem = config.build_problem(case)
    settings = config.settings(case)
    for stage in problem.all_stages:
        Method.prepare(problem, stage.settings or settings)
    warn_reduced_q8(problem)
    formats = case["output"]["formats"]
    if "parquet" in formats:
        try:
            import pyarrow.parquet  # noqa: F401
        except ImportError:
            raise CmpmInputError(
                "output.formats", formats, "parquet needs pyarrow: pip install 'cmpm[parquet]'"
            ) from None
    return problem, settings


def default_folder(case_path: Path) -> Path:
    """cmpm-out/<case file stem>."""
    return Path("cmpm-out") / case_path.stem


def run_case(
    case: dict[str, Any],
    out: Path,
    resume: bool = False,
    progress: bool | None = None,
    overwrite: bool = False,
) -> int:
    """Run a resolved case into ``out``; returns the exit status (0, or 130 if interrupted).

    The folder is locked for the run (``.lock``, an advisory ``flock`` that the system
    releases if the process dies): a second run, resume or overwrite while this one is
    live is refused.
    """
    if case.get("strength_reduction"):
        log.warning(
            "warning: [strength_reduction] is read by `cmpm fos`; `cmpm run` computes the "
            "case once at full strength"
        )
    if any(st.get("type") == "strength_reduction" for st in case["stages"]):
        log.warning(
            "warning: the strength_reduction stage is used by `cmpm fos`; `cmpm run` keeps "
            "F = 1 there (its steps only hold equilibrium)"
        )
    if config.time_step_unused(case):
        log.warning(
            "warning: time_step has no effect: no material has a relaxation_time (the "
            "rate-independent models do not depend on time)"
        )
    problem, settings = preflight(case)
    try:
        if out.is_symlink() and not out.exists():
            raise CmpmInputError("output folder", str(out), "is a link to a missing target")
        if out.exists() and not out.is_dir():
            raise CmpmInputError("output folder", str(out), "is a file, not a folder")
        if resume and not out.is_dir():
            raise CmpmInputError("resume folder", str(out), "does not exist")
        out.mkdir(parents=True, exist_ok=True)
        lock = _lock(out)
    except OSError as exc:  # no permission, a name too long, ...
        why = exc.strerror or type(exc).__name__
        raise CmpmInputError("output folder", str(out), f"cannot be used: {why}") from None
    try:
        return _run_locked(case, out, problem, settings, resume, progress, overwrite)
    finally:
        _unlock(out, lock)


def _lock(out: Path) -> int:
    """Take the folder's run lock; refuse when another live process holds it."""
    import fcntl

    fd = os.open(out / LOCK, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.read(fd, 64).decode(errors="replace").strip() or "another process"
        os.close(fd)
        raise CmpmInputError(
            "output folder", str(out),
            f"is in use by a live run (pid {holder}): wait for it, stop it, or use another "
            "--out",
        ) from None  # fmt: skip
    os.ftruncate(fd, 0)
    os.write(fd, str(os.getpid()).encode())
    return fd


def _unlock(out: Path, fd: int) -> None:
    """Release the run lock and remove its file."""
    with contextlib.suppress(OSError):
        (out / LOCK).unlink()
    os.close(fd)


def _stopped(out: Path, bar: Progress, cp: RunState | None) -> int:
    """Record a Ctrl-C'd run as interrupted at its last checkpoint ``cp``; exit status 130."""
    bar.close()
    write_json(
        out / "status.json", {"status": "interrupted", "completed_steps": cp.step if cp else 0}
    )
    if cp is None:
        print(
            f"\ninterrupted before the first checkpoint; cmpm run --resume {out} starts "
            "the run again from step 0",
            file=sys.stderr,
        )
    else:
        print(
            f"\ninterrupted: results up to step {cp.step} are in {out}; continue with "
            f"cmpm run --resume {out}",
            file=sys.stderr,
        )
    return 130


def _run_locked(
    case: dict[str, Any],
    out: Path,
    problem: Problem,
    settings: Any,
    resume: bool,
    progress: bool | None,
    overwrite: bool,
) -> int:
    state = None
    _remove_temporaries(out)  # left by a write a kill interrupted
    if resume and not (out / "checkpoint.npz").exists():
        # stopped before its first checkpoint: nothing to continue, start it again here
        print(f"{out}: no checkpoint yet, restarting from step 0", file=sys.stderr)
        resume, overwrite = False, True
    if resume:
        state = load_checkpoint(out / "checkpoint.npz", problem)
        if state.step >= problem.total_steps and _is_complete(out):
            print(f"{out}: already complete ({state.step} steps)")
            return 0
        # otherwise continue; a run killed after its last checkpoint only finishes its tail
    else:
        if any(f.name != LOCK for f in out.iterdir()):
            if not overwrite:
                raise CmpmInputError(
                    "output folder",
                    str(out),
                    "exists and is not empty: use --resume, --overwrite or another --out",
                )
            _clear_run_files(out)  # no step file of the previous run stays behind
        write_atomic(out / "case.resolved.toml", config.dumps(case))
    o = case["output"]
    formats, every, ck_every = o["formats"], o["every"], o["checkpoint_every"]
    bar = Progress(problem.total_steps, progress)
    last_state: dict[str, RunState | None] = {"state": state}
    t_step = [time.perf_counter()]
    write_json(
        out / "status.json", {"status": "running", "completed_steps": state.step if state else 0}
    )

    groups = boundary_groups(case, problem)
    reaction_rows = read_reactions(out / "reactions.csv", state.step) if state else []
    ax = problem.kinematics.axisymmetric
    # the monitored points: nearest to the requested places at the start (so a resumed
    # run monitors the same points)
    watched = monitor.nearest_points(problem.points.position, o["monitor"])
    monitor_rows = monitor.read_rows(out / MONITOR, state.step) if state else []
    # the per-step log (Newton history, timings, analytic records) is saved with every
    # checkpoint, so the summary of a resumed run covers all of it
    run_log = read_run_log(out / RUN_LOG, state.step) if state else []
    # appended one line per step; the steps after the checkpoint are redone, so drop them
    write_atomic(out / RUN_LOG, "".join(json.dumps(r, default=_jsonable) + "\n" for r in run_log))
    log_file = open(out / RUN_LOG, "a", encoding="utf-8")  # noqa: SIM115 - closed below
    warnings: list[str] = []
    if settings.strain == "finite" and settings.basis == "gimp":
        warnings.append(
            "uGIMP keeps its point domains fixed: at finite strain they overlap or part as "
            'the body compacts or stretches; basis = "cpgimp" lets them follow the stretch '
            "(docs/finite-strain.md)"
        )
        log.warning("warning: %s", warnings[-1])

    def on_step(s: StepResult, st: RunState) -> None:
        bad = [
            name
            for name, v in (("stress", st.points.stress), ("positions", st.points.position),
                            ("volumes", st.points.volume), ("residual", np.array(s.residual)))
            if not np.all(np.isfinite(v))
        ]  # fmt: skip
        if bad:  # never written: a NaN in a result file would look like a result
            raise SolverError(f"step {s.step}: non-finite {', '.join(bad)}; nothing written")
        if s.dropped_motion and not warnings:
            warnings.append(
                f"step {s.step}: {s.dropped_motion} prescribed displacement(s) act on grid "
                "nodes that no longer carry material, so that part of the loading is lost "
                '(the points moved away): use a surface condition (type = "surface") that '
                "follows the material"
            )
            log.warning("warning: %s", warnings[-1])
        if s.weak_load > WEAK_LOAD_WARNING and not any("tails" in w for w in warnings):
            warnings.append(
                f"step {s.step}: {s.weak_nodes} free node(s) reached only by the tails of the "
                f"point functions were left out of the step (retried after a failure); the "
                f"force left unbalanced on them is {s.weak_load:.2e} of the loads and "
                "reactions "
                "(docs/finite-strain.md)"
            )
            log.warning("warning: %s", warnings[-1])
        run_log.append(
            {"step": s.step, "load_factor": s.load_factor, "time": s.time,
             "iterations": s.iterations,
             "substeps": s.substeps, "residuals": s.history, "timings": s.timings,
             "linear_solver": s.linear, "weak_nodes": s.weak_nodes, "weak_load": s.weak_load,
             "analytic": step_record(case, problem, s)}
        )  # fmt: skip
        log_file.write(json.dumps(run_log[-1], default=_jsonable) + "\n")
        reaction_rows.extend(reaction_table(groups[s.stage], s))
        if watched.size:
            monitor_rows.extend(monitor.rows(
                s.step, s.stage, s.load_factor, s.time, watched, st.points.position,
                problem.points.position, st.points.stress,
            ))  # fmt: skip
        last = s.step == problem.total_steps
        if s.step % every == 0 or last:
            smoothed = {
                name: smooth_stress(
                    name, problem.grid, problem.kinematics, BASES.get(settings.basis),
                    st.points, **(case["method"]["cmpm"] if name == "dm_cmpm" else {}),
                )
                for name in o["smoothing"]
            }  # fmt: skip
            header, cols = point_table(
                st.points, s.cell, problem.kinematics.axisymmetric,
                st.points.position - problem.points.position, smoothed,
            )  # fmt: skip
            write_csv(out / f"points_{s.step:05d}.csv", header, cols)
            if "vtu" in formats:
                write_vtu_step(out, s.step, problem, st.points, s, (header, cols))
            if "parquet" in formats:
                write_parquet_step(out, s.step, header, cols)
        if reaction_rows and (s.step % every == 0 or s.step % ck_every == 0 or last):
            # with every checkpoint too: a resume keeps the rows up to its checkpoint
            write_csv(
                out / "reactions.csv", REACTION_HEADER, list(zip(*reaction_rows, strict=True))
            )
        if monitor_rows and (s.step % every == 0 or s.step % ck_every == 0 or last):
            monitor.write(out / MONITOR, ax, monitor_rows)
        if s.step % ck_every == 0 or last:
            log_file.flush()  # before the checkpoint that it must cover
            os.fsync(log_file.fileno())
            save_checkpoint(out / "checkpoint.npz", st)
            last_state["state"] = st
        now = time.perf_counter()
        log.info(
            "step %d: %d iterations, %d unknowns, residual %.2e, %.3f s",
            s.step,
            s.iterations,
            s.n_unknowns,
            s.residual,
            now - t_step[0],
        )
        bar.update(s.step, now - t_step[0], s.n_unknowns, s.residual, s.iterations)
        t_step[0] = now
        last_state["final"] = st

    try:
        for s, st in steps(problem, settings, state):  # streamed: nothing accumulates
            on_step(s, st)
            del s  # written: its increments are not held while the next step runs
    except Exception as exc:
        cp = last_state["state"]
        if interrupted(exc):  # Ctrl-C inside a compiled kernel
            return _stopped(out, bar, cp)
        write_json(
            out / "status.json",
            {"status": "failed", "message": str(exc), "completed_steps": cp.step if cp else 0},
        )
        raise
    except KeyboardInterrupt:
        return _stopped(out, bar, last_state["state"])
    finally:
        log_file.close()
    bar.close()
    final = last_state.get("final") or state
    assert final is not None
    written = sorted(int(p.stem.split("_")[1]) for p in out.glob("points_*.csv"))
    if "vtu" in formats:
        write_pvd(out, "points", written)
        write_pvd(out, "grid", written)
    if len(run_log) != problem.total_steps:  # a log lost or from an older version
        log.warning("the run log covers %d of %d steps", len(run_log), problem.total_steps)
    records = [r["analytic"] for r in run_log if r.get("analytic") is not None]
    summary = {
        "status": "complete",
        "steps": problem.total_steps,
        "resumed_from": state.step if state else 0,
        "n_points": problem.points.n,
        "newton": [{k: r[k] for k in NEWTON_KEYS if k in r} for r in run_log],
        "timings": [{"step": r["step"], **r.get("timings", {})} for r in run_log],
        "errors": analytic_errors(case, problem, records, final.points),
        "monitor": monitor.summary(monitor_rows, ax),
        "motion": motion_summary(problem.points, final.points, case["output"]["moved"]),
        "time": final.time,
        "warnings": warnings,
    }
    # the commit point: status "complete" is written last, after everything it vouches for
    _remove_temporaries(out)
    write_json(out / "summary.json", summary)
    write_json(out / "status.json", {"status": "complete", "completed_steps": problem.total_steps})
    return 0


def motion_summary(start: MaterialPoints, end: MaterialPoints, moved: float) -> dict[str, Any]:
    """How far the body moved: the largest point displacement [m], and for the points
    that moved more than ``moved`` [m] (the failed mass) their largest horizontal travel
    (run-out) and initial volume (:func:`cmpm.measures.failed_mass`); the total mass at
    the start and the end (the points carry their mass: equal unless a point was lost)."""
    u = end.position - start.position
    dist = np.linalg.norm(u, axis=1)
    runout, failed = failed_mass(u, start.volume, moved)
    return {
        "moved": moved,
        "max_displacement": float(dist.max()) if dist.size else 0.0,
        "runout": runout,
        "failed_volume": failed,
        "failed_points": int(np.count_nonzero(dist > moved)),
        "mass_start": float(start.mass.sum()),
        "mass_end": float(end.mass.sum()),
    }


RUN_LOG = "run_log.jsonl"
MONITOR = "monitor.csv"
NEWTON_KEYS = ("step", "load_factor", "time", "iterations", "substeps", "residuals")


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.integer | np.floating):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


def read_run_log(path: Path, up_to: int) -> list[dict[str, Any]]:
    """The per-step log (one JSON object per line) of the steps up to ``up_to`` (the
    checkpoint being resumed); a line a kill cut short is skipped."""
    if not path.exists():
        return []
    rows: list[dict[str, Any]] = []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, ValueError):
        log.warning("%s is unreadable: the summary will cover the resumed steps only", path)
        return []
    for line in lines:
        try:
            r = json.loads(line)
        except ValueError:
            continue
        if isinstance(r, dict) and isinstance(r.get("step"), int) and r["step"] <= up_to:
            rows.append(r)
    last: dict[int, dict[str, Any]] = {r["step"]: r for r in rows}  # a redone step: the last
    return [last[k] for k in sorted(last)]


def _is_complete(out: Path) -> bool:
    """Whether the folder holds a committed, complete run (status written last)."""
    try:
        status = json.loads((out / "status.json").read_text())
    except (OSError, ValueError):
        return False
    return status.get("status") == "complete" and (out / "summary.json").exists()


LOCK = ".lock"


def _remove_temporaries(out: Path) -> None:
    """Temporary files of atomic writes that a kill left behind."""
    for f in out.glob(".*.tmp"):
        with contextlib.suppress(OSError):
            f.unlink()


def _clear_run_files(out: Path) -> None:
    """Remove what a run writes, keeping the resolved case (a restart in place)."""
    patterns = ("points_*.csv", "points_*.vtu", "points_*.parquet", "grid_*.vtu", "*.pvd",
                "reactions.csv", MONITOR, RUN_LOG, "summary.json", "status.json",
                "checkpoint.npz")  # fmt: skip
    for pat in patterns:
        for f in out.glob(pat):
            f.unlink()
