"""Stress paths at monitored points: the nearest material point to each requested
location, its stress every step, the p–q path and an oscillation measure.

p = −tr σ / 3 (compression positive) and q = √(3 J₂), over the four stored components
(the out-of-plane or hoop stress included).  The oscillation of a path is the measure of
:func:`cmpm.measures.oscillation` taken over the steps: total variation minus the net
change, zero for a monotone history and growing with every reversal.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ._types import FloatArray, IntArray
from .errors import CmpmInputError
from .io import write_csv
from .measures import oscillation

_SIG = {False: ["sigma_xx", "sigma_yy", "sigma_zz", "tau_xy"],
        True: ["sigma_r", "sigma_z", "sigma_theta", "tau_rz"]}  # fmt: skip


def header(axisymmetric: bool) -> list[str]:
    """Columns of ``monitor.csv``: the step, its stage, load factor and end time [s] (0
    without step durations), the monitor and its point, the point's position and
    displacement from the start of the run [m], its stress [kPa], p and q."""
    xy = ["r", "z"] if axisymmetric else ["x", "y"]
    u = [f"u_{c}" for c in xy]
    return ["step", "stage", "load_factor", "time", "monitor", "point", *xy, *u,
            *_SIG[axisymmetric], "p", "q"]  # fmt: skip


def nearest_points(position: FloatArray, where: list[list[float]]) -> IntArray:
    """Index (m,) of the point nearest each location (m, 2) [m] (the first of ties)."""
    if not where:
        return np.zeros(0, dtype=np.intp)
    w = np.asarray(where, dtype=float).reshape(-1, 2)
    out = np.empty(w.shape[0], dtype=np.intp)
    for k in range(w.shape[0]):  # the few monitored locations, vectorised over the points
        out[k] = int(np.argmin(np.sum((position - w[k]) ** 2, axis=1)))
    return out


def p_q(stress: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(p, q) of stresses (n, 4): p = −tr σ / 3, q = √(3 J₂) [kPa]."""
    s = np.asarray(stress, dtype=float)
    tr = s[:, :3].sum(axis=1)
    dev = s[:, :3] - tr[:, None] / 3.0
    j2 = 0.5 * np.sum(dev**2, axis=1) + s[:, 3] ** 2
    return -tr / 3.0, np.sqrt(3.0 * j2)


def rows(
    step: int, stage: int, load_factor: float, time: float, index: IntArray,
    position: FloatArray, start: FloatArray, stress: FloatArray,
) -> list[tuple[Any, ...]]:  # fmt: skip
    """One row per monitored point of a committed step (``start``: the points' initial
    positions (n, 2))."""
    sig = stress[index]
    p, q = p_q(sig)
    x = position[index]
    u = x - start[index]
    return [
        (step, stage, load_factor, time, k, int(index[k]), *x[k], *u[k], *sig[k], p[k], q[k])
        for k in range(index.size)
    ]


def write(path: Path, axisymmetric: bool, table: list[tuple[Any, ...]]) -> None:
    """``monitor.csv`` (atomically)."""
    write_csv(path, header(axisymmetric), [np.array(c) for c in zip(*table, strict=True)])


def read(path: Path, up_to: int | None = None) -> dict[str, FloatArray]:
    """The columns of a ``monitor.csv`` (rows of steps <= ``up_to`` if given)."""
    if not path.exists():
        raise CmpmInputError("folder", str(path.parent), "holds no monitor.csv ([output] monitor)")
    lines = path.read_text().splitlines()
    head = lines[0].split(",")
    data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]]).reshape(-1, len(head))
    if up_to is not None:
        data = data[data[:, 0] <= up_to]
    return {h: data[:, i] for i, h in enumerate(head)}


def read_rows(path: Path, up_to: int) -> list[tuple[Any, ...]]:
    """Rows of an earlier monitor.csv for steps <= ``up_to`` (a resumed run)."""
    if not path.exists():
        return []
    cols = read(path, up_to)
    names = list(cols)
    n = cols["step"].size
    out = []
    for i in range(n):
        r = [cols[h][i] for h in names]
        out.append((int(r[0]), int(r[1]), r[2], r[3], int(r[4]), int(r[5]), *r[6:]))
    return out


def summary(table: list[tuple[Any, ...]], axisymmetric: bool) -> list[dict[str, Any]]:
    """Per monitored point: its point id, its largest and last displacement [m], and the
    oscillation of each stress component and of p and q over the steps."""
    if not table:
        return []
    # monitor, point, x, y, u_x, u_y, σ (4), p, q
    arr = np.array([r[4:] for r in table], dtype=float)
    names = [*_SIG[axisymmetric], "p", "q"]
    out = []
    for k in np.unique(arr[:, 0]).astype(int):
        sel = arr[arr[:, 0] == k]
        steps = np.arange(sel.shape[0], dtype=float)
        u = np.hypot(sel[:, 4], sel[:, 5])
        out.append({
            "monitor": int(k), "point": int(sel[0, 1]),
            "max_displacement": float(u.max()), "final_displacement": float(u[-1]),
            "oscillation": {n: oscillation(sel[:, 6 + j], steps) for j, n in enumerate(names)},
        })  # fmt: skip
    return out
