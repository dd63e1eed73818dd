"""A single material point through a laboratory strain or stress path (``cmpm lab``).

Each path controls, per Voigt slot [xx, yy, zz, xy], either the strain increment or the
stress (held at its initial value); the unknown strain increments are found by Newton with
the material's consistent tangent, so the controlled stresses hold to round-off.  y is the
axial direction.  Initial stress: isotropic −p0 (p0 >= 0 is compression; 0 for an
unconfined test).

=======================  ====================================================  ===========
path                     controlled                                            driven
=======================  ====================================================  ===========
triaxial_compression     σ_xx = σ_zz = −p0 (drained, radial), γ_xy = 0         ε_yy < 0
triaxial_extension       σ_xx = σ_zz = −p0, γ_xy = 0                           ε_yy > 0
biaxial                  σ_xx = −p0, ε_zz = 0 (plane strain), γ_xy = 0         ε_yy < 0
simple_shear             σ_yy = −p0, ε_xx = ε_zz = 0                           γ_xy > 0
oedometer                ε_xx = ε_zz = 0, γ_xy = 0                             ε_yy < 0
=======================  ====================================================  ===========
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._types import FloatArray
from .errors import CmpmInputError, SolverError, require_int, require_positive
from .io import write_csv
from .materials.base import Material
from .voigt import pressure, von_mises

#: per path: (driven slot, sign of the driven strain, slots whose stress is held)
PATHS: dict[str, tuple[int, float, tuple[int, ...]]] = {
    "triaxial_compression": (1, -1.0, (0, 2)),
    "triaxial_extension": (1, 1.0, (0, 2)),
    "biaxial": (1, -1.0, (0,)),
    "simple_shear": (3, 1.0, (1,)),
    "oedometer": (1, -1.0, ()),
}
MAX_ITERATIONS = 50
MAX_CUTS = 12


def _held_step(
    material: Material,
    sig: FloatArray,
    state: dict[str, FloatArray],
    driven: int,
    d_driven: float,
    free: np.ndarray,
    target: FloatArray,
    p0: float,
) -> tuple[FloatArray, dict[str, FloatArray], FloatArray] | None:
    """One strain increment with the held stresses solved for the free strains (Newton on
    the material's tangent); None when they do not converge."""
    de = np.zeros((1, 4))
    de[0, driven] = d_driven
    for _ in range(MAX_ITERATIONS):
        new, st, D = material.update(sig, de, state)
        if not np.all(np.isfinite(new)):
            return None
        r = new[0, free] - target
        if free.size == 0 or np.all(np.abs(r) <= 1e-11 * max(p0, np.abs(new).max(), 1e-300)):
            return new, st, de
        Dn = np.broadcast_to(D, (1, 4, 4))[0]
        # least squares: on a corner of a perfectly plastic surface the held block of
        # the tangent is singular (the split of the free strains is then the symmetric one)
        de[0, free] -= np.linalg.lstsq(Dn[np.ix_(free, free)], r, rcond=1e-12)[0]
    return None


@dataclass(frozen=True)
class LabResult:
    """The path: strains (m+1, 4) (engineering shear), stresses (m+1, 4), state history."""

    strain: FloatArray
    stress: FloatArray
    state: dict[str, FloatArray]

    @property
    def p(self) -> FloatArray:
        """Mean pressure (compression positive) [kPa]."""
        return pressure(self.stress)

    @property
    def q(self) -> FloatArray:
        """Von Mises deviator stress [kPa]."""
        return von_mises(self.stress)


def run_path(material: Material, path: str, p0: float, strain: float, steps: int) -> LabResult:
    """Drive one point from σ = −p0 1 along ``path`` to |driven strain| = ``strain``."""
    if path not in PATHS:
        raise CmpmInputError("path", path, f"must be one of {', '.join(PATHS)}")
    try:
        ok = not isinstance(p0, bool) and bool(np.isfinite(float(p0)) and float(p0) >= 0.0)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise CmpmInputError("confining pressure", p0, "must be a finite number >= 0 [kPa]")
    p0 = float(p0)
    strain = require_positive("strain", strain)
    steps = require_int("steps", steps, 1)
    driven, sign, held = PATHS[path]
    free = np.array(held, dtype=np.intp)
    sig = np.array([[-p0, -p0, -p0, 0.0]])
    state = material.initial_state(1)
    eps = np.zeros((1, 4))
    target = sig[0, free].copy()
    out_eps, out_sig = [eps[0].copy()], [sig[0].copy()]
    hist: dict[str, list[FloatArray]] = {k: [np.asarray(v[0]).copy()] for k, v in state.items()}
    for n in range(steps):
        # a step whose held stresses do not converge (a trial in the apex region, where the
        # tangent vanishes) is done in halves, up to MAX_CUTS times
        done, size, cuts = 0.0, 1.0, 0
        while done < 1.0:
            size = min(size, 1.0 - done)
            got = _held_step(material, sig, state, driven, sign * strain / steps * size,
                             free, target, p0)  # fmt: skip
            if got is None:
                cuts += 1
                if cuts > MAX_CUTS:
                    raise SolverError(
                        f"lab step {n + 1}: the held stresses did not converge after "
                        f"{MAX_CUTS} cut-backs of the step"
                    )
                size *= 0.5
                continue
            sig, state, de = got
            eps, done = eps + de, done + size
        out_eps.append(eps[0].copy())
        out_sig.append(sig[0].copy())
        for k, v in state.items():
            hist[k].append(np.asarray(v[0]).copy())
    return LabResult(
        np.array(out_eps), np.array(out_sig), {k: np.array(v) for k, v in hist.items()}
    )


def write_lab(result: LabResult, out: Path, path: str) -> list[Path]:
    """``lab.csv`` (and ``lab.png`` with matplotlib: p–q and driven strain–q)."""
    out.mkdir(parents=True, exist_ok=True)
    header = ["step", "eps_xx", "eps_yy", "eps_zz", "gamma_xy", "sigma_xx", "sigma_yy",
              "sigma_zz", "sigma_xy", "p", "q"]  # fmt: skip
    cols: list[Any] = [np.arange(result.strain.shape[0]), *result.strain.T, *result.stress.T,
                       result.p, result.q]  # fmt: skip
    for k, v in sorted(result.state.items()):
        arr = v.reshape(v.shape[0], -1)
        for j in range(arr.shape[1]):
            header.append(f"{k}_{j}" if arr.shape[1] > 1 else k)
            cols.append(arr[:, j])
    written = [write_csv(out / "lab.csv", header, cols)]
    from .plots import _pyplot, have_matplotlib, save_figure

    if have_matplotlib():
        plt = _pyplot()
        driven = PATHS[path][0]
        fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
        ax[0].plot(result.p, result.q, "-")
        ax[0].set_xlabel("p [kPa] (compression +)")
        ax[0].set_ylabel("q [kPa]")
        ax[1].plot(np.abs(result.strain[:, driven]), result.q, "-")
        ax[1].set_xlabel(f"|{header[1 + driven]}|")
        ax[1].set_ylabel("q [kPa]")
        fig.suptitle(path.replace("_", " "))
        fig.tight_layout()
        written.append(save_figure(fig, out / "lab.png"))
    return written
