"""Error measures for verification against analytic solutions (one module, docs/cylinder.md).

All stress errors are *relative*: divided by a reference magnitude given by the benchmark
(|Δσ_r^Lamé(r_b)| for the cylinder, ρ g H for the column, q for a surcharge).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from ._types import FloatArray


def rms(error: FloatArray) -> float:
    """Root mean square of a per-point error, (n,) -> float."""
    e = np.asarray(error, float)
    return float(np.sqrt(np.mean(e**2)))


def max_abs(error: FloatArray) -> float:
    """Largest absolute per-point error."""
    return float(np.max(np.abs(np.asarray(error, float))))


def l2_volume(error: FloatArray, volume: FloatArray) -> float:
    """Volume-weighted L2 norm sqrt(Σ V_p e_p² / Σ V_p) (a quadrature of the L2 norm)."""
    e, v = np.asarray(error, float), np.asarray(volume, float)
    return float(np.sqrt(np.sum(v * e**2) / np.sum(v)))


def total_variation(error: FloatArray, coordinate: FloatArray) -> float:
    """Σ |e_{i+1} − e_i| along the points sorted by ``coordinate`` (ties keep input order)."""
    order = np.argsort(np.asarray(coordinate, float), kind="stable")
    return float(np.sum(np.abs(np.diff(np.asarray(error, float)[order]))))


def oscillation(error: FloatArray, coordinate: FloatArray) -> float:
    """Oscillation measure: total variation of the error minus its net change.

    Zero for any monotone (in particular any smooth, slowly varying) error along the line,
    ≈ 2 × (number of reversals) × amplitude for a saw-tooth error.  Points sharing a
    coordinate (several points on one line across) must share their error for this to be
    meaningful; pass one line of points.
    """
    order = np.argsort(np.asarray(coordinate, float), kind="stable")
    e = np.asarray(error, float)[order]
    return (
        total_variation(e, np.arange(e.size, dtype=float)) - abs(e[-1] - e[0])
        if e.size > 1
        else 0.0
    )


@dataclass(frozen=True)
class ErrorSummary:
    """The standard set of measures of one stress component at one instant."""

    rms: float
    max: float
    l2: float
    oscillation: float
    displacement: float = float("nan")

    def as_dict(self) -> dict[str, float]:
        """Plain dict (for JSON/CSV)."""
        return asdict(self)


def summarise(
    error: FloatArray,
    volume: FloatArray,
    coordinate: FloatArray,
    line: NDArray[np.bool_] | None = None,
    displacement_error: float = float("nan"),
) -> ErrorSummary:
    """All measures of a relative per-point error.

    ``line`` (bool mask) selects the points used for the oscillation measure (one line of
    points along ``coordinate``); default all.
    """
    mask = np.ones(len(error), bool) if line is None else np.asarray(line, bool)
    return ErrorSummary(
        rms(error), max_abs(error), l2_volume(error, volume),
        oscillation(np.asarray(error)[mask], np.asarray(coordinate)[mask]), displacement_error,
    )  # fmt: skip


def fitted_rate(h: FloatArray, error: FloatArray) -> float:
    """Least-squares slope of log(error) against log(h) (the convergence rate)."""
    h, e = np.asarray(h, float), np.asarray(error, float)
    if h.size < 2 or not (np.all(np.isfinite(e)) and np.all(np.isfinite(h))) or np.any(e <= 0):
        return float("nan")
    return float(np.polyfit(np.log(h), np.log(e), 1)[0])


def failed_mass(displacement: FloatArray, volume: FloatArray, moved: float) -> tuple[float, float]:
    """(run-out, failed volume) of the points that moved more than ``moved`` [m]: the
    largest horizontal travel |u_x| among them [m] and their total (initial) volume
    [m³ per unit thickness in plane strain, per radian in axisymmetry]; (0, 0) when no
    point moved that far.  ``displacement`` (n, 2) from the start of the run, ``volume``
    (n,)."""
    u = np.asarray(displacement, float)
    failed = np.linalg.norm(u, axis=1) > moved
    if not failed.any():
        return 0.0, 0.0
    return float(np.abs(u[failed, 0]).max()), float(np.sum(np.asarray(volume, float)[failed]))
