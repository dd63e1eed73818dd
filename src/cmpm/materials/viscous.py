"""Viscoplastic regularisation of the plastic models (Duvaut & Lions 1972).

A plastic material with a relaxation time τ [s] (``relaxation_time``) lets its stress lie
outside the yield surface; the overstress relaxes towards the rate-independent solution:

    ε̇_vp = (1/τ) D_e⁻¹ (σ − σ̄),     q̇ = −(1/τ) (q − q̄)

with σ̄, q̄ the rate-independent return of the current state (Simo & Hughes 1998, §2.7
and §3.7).  Backward Euler over a step Δt, with r = Δt/τ and the trial σ^tr = σ_n + D_e Δε,
gives the update in closed form from the rate-independent one of the *same* trial:

    σ_{n+1} = (σ^tr + r σ̄) / (1 + r)
    q_{n+1} = (q_n + r q̄) / (1 + r)            (plastic strain, equivalent plastic strain)
    D_alg   = (D_e + r D̄_alg) / (1 + r)

so every return of the rate-independent models (corners, apex, softening, the compiled
kernels) serves unchanged.  r → ∞ (τ → 0) is the rate-independent model, r → 0 elastic.

Why: with strain softening, or at a collapse load, the rate-independent tangent is
singular or loses definiteness and a quasi-static step has no (unique) equilibrium.  The
viscous tangent stays positive definite for small r, so a softening body can be followed
in time through its failure: the mechanism moves at a rate set by the overstress, and
stops when the residual strength carries the load again (Needleman 1988 on rate
dependence as a regularisation).  For a non-associated model σ̄ is the model's own
return (not a closest-point projection in the energy norm).
"""

from __future__ import annotations

import numpy as np

from .._types import FloatArray
from ..errors import optional_positive


def check_relaxation_time(value: object) -> float | None:
    """``relaxation_time`` validated: None (rate-independent) or a finite number > 0 [s]."""
    return optional_positive(
        "relaxation_time", value, "must be a finite number > 0 [s] (omit it: rate-independent)"
    )


def duvaut_lions(
    De: FloatArray,
    stress: FloatArray,
    dstrain: FloatArray,
    state: dict[str, FloatArray],
    inviscid: tuple[FloatArray, dict[str, FloatArray], FloatArray],
    ratio: float,
) -> tuple[FloatArray, dict[str, FloatArray], FloatArray]:
    """The viscoplastic update from the rate-independent one of the same trial.

    Parameters
    ----------
    De : (4, 4) elastic matrix [kPa].
    stress, dstrain : (n, 4) committed stress σ_n [kPa] and strain increment Δε.
    state : committed state (name -> (n, ...)).
    inviscid : (σ̄ (n, 4), state̅, D̄ ((4, 4) or (n, 4, 4))) of the rate-independent model.
    ratio : r = Δt / τ (> 0).

    Returns
    -------
    σ (n, 4), state, D_alg (n, 4, 4) (or the inviscid D when no point is plastic).  Points
    whose inviscid update is elastic keep it bit for bit.
    """
    sig_bar, st_bar, D_bar = inviscid
    trial = stress + dstrain @ De  # De symmetric, as the models' own trial
    plastic = np.any(sig_bar != trial, axis=1)
    for k, v in st_bar.items():
        if k in state and np.asarray(v).dtype.kind == "f":
            old = np.asarray(state[k])
            if old.shape == np.shape(v):
                plastic |= (np.asarray(v) != old).reshape(old.shape[0], -1).any(axis=1)
    if not plastic.any():
        return sig_bar, st_bar, D_bar
    r = float(ratio)
    w = 1.0 / (1.0 + r)
    i = np.flatnonzero(plastic)
    sig = np.array(sig_bar, dtype=float, copy=True)
    sig[i] = w * (trial[i] + r * sig_bar[i])
    new: dict[str, FloatArray] = {}
    for k, val in st_bar.items():
        v = np.asarray(val)
        if k not in state or v.dtype.kind != "f" or np.shape(state[k]) != v.shape:
            new[k] = v  # not an internal variable of the return (or not a float one)
            continue
        out = np.array(v, dtype=float, copy=True)
        out[i] = w * (np.asarray(state[k])[i] + r * v[i])
        new[k] = out
    n = stress.shape[0]
    D = np.array(np.broadcast_to(np.asarray(D_bar, float), (n, 4, 4)), copy=True)
    D[i] = w * (De + r * D[i])
    return sig, new, D
