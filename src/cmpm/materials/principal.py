"""Isotropic return maps in principal stress space: decomposition, reconstruction and the
consistent tangent of any isotropic stress update (de Souza Neto, Perić & Owen 2008, §8.1
and appendix A).

In both 2-D analysis types the zz slot (out-of-plane or hoop) is a principal direction, so
the spectral decomposition of a 4-slot stress [xx, yy, zz, xy] is the 2×2 in-plane
eigenproblem plus σ_zz.  Principal values are kept in *slot order* [in-plane 1, in-plane 2,
zz] (in-plane 1 >= in-plane 2); a return map sorts them itself.

Tangent.  For σ = F(σ^tr) isotropic with principal values σ_a = f_a(σ^tr_b) and
J_ab = ∂f_a/∂σ^tr_b, in Mandel components [11, 22, 33, √2·12] of the principal frame

  M' = [[J, 0], [0, (σ_1 − σ_2)/(σ^tr_1 − σ^tr_2)]]

(the limit J_11 − J_12 when the in-plane trial values coincide), M = Qᵀ M' Q with the
in-plane rotation Q, and D_alg = S M S⁻¹ D_e with S = diag(1, 1, 1, 1/√2) converting
Mandel to the Voigt order of :mod:`cmpm.voigt` (tensor shear stress).
"""

from __future__ import annotations

import numpy as np

from .._types import FloatArray

_SQ2 = np.sqrt(2.0)
#: relative gap below which two in-plane principal values count as equal (tangent limit)
EQUAL_TOLERANCE = 1e-10


def decompose(stress: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Principal values (n, 3) in slot order and the in-plane direction cos, sin (n,).

    The first in-plane principal direction is (c, s), the second (−s, c).
    """
    a, b, t = stress[:, 0], stress[:, 1], stress[:, 3]
    mean, half = 0.5 * (a + b), 0.5 * (a - b)
    radius = np.hypot(half, t)
    theta = 0.5 * np.arctan2(t, half)  # angle of the major in-plane direction
    vals = np.column_stack([mean + radius, mean - radius, stress[:, 2]])
    return vals, np.cos(theta), np.sin(theta)


def recompose(values: FloatArray, c: FloatArray, s: FloatArray) -> FloatArray:
    """4-slot stresses (n, 4) from principal values (n, 3) in slot order and directions."""
    s1, s2 = values[:, 0], values[:, 1]
    out = np.empty((values.shape[0], 4))
    out[:, 0] = c * c * s1 + s * s * s2
    out[:, 1] = s * s * s1 + c * c * s2
    out[:, 2] = values[:, 2]
    out[:, 3] = c * s * (s1 - s2)
    return out


def strain_from_principal(values: FloatArray, c: FloatArray, s: FloatArray) -> FloatArray:
    """4-slot strains (n, 4, engineering shear) from principal strains (n, 3)."""
    out = recompose(values, c, s)
    out[:, 3] *= 2.0
    return out


def _rotation(c: FloatArray, s: FloatArray) -> FloatArray:
    """Mandel rotation Q (n, 4, 4): principal-frame components = Q @ xy components."""
    n = c.size
    Q = np.zeros((n, 4, 4))
    cc, ss, cs = c * c, s * s, c * s
    Q[:, 0, 0], Q[:, 0, 1], Q[:, 0, 3] = cc, ss, _SQ2 * cs
    Q[:, 1, 0], Q[:, 1, 1], Q[:, 1, 3] = ss, cc, -_SQ2 * cs
    Q[:, 2, 2] = 1.0
    Q[:, 3, 0], Q[:, 3, 1], Q[:, 3, 3] = -_SQ2 * cs, _SQ2 * cs, cc - ss
    return Q


def tangent(
    J: FloatArray,
    values: FloatArray,
    trial: FloatArray,
    c: FloatArray,
    s: FloatArray,
    De: FloatArray,
) -> FloatArray:
    """D_alg (n, 4, 4) of an isotropic update from its principal Jacobian.

    Parameters
    ----------
    J : (n, 3, 3) ∂σ_a/∂σ^tr_b in slot order.
    values, trial : (n, 3) returned and trial principal stresses in slot order.
    c, s : (n,) in-plane directions of the trial stress.
    De : (4, 4) elastic matrix (Voigt).
    """
    n = J.shape[0]
    Mp = np.zeros((n, 4, 4))
    Mp[:, :3, :3] = J
    gap = trial[:, 0] - trial[:, 1]
    scale = np.maximum(np.abs(trial).max(axis=1), 1e-300)
    equal = np.abs(gap) <= EQUAL_TOLERANCE * scale
    ratio = (values[:, 0] - values[:, 1]) / np.where(equal, 1.0, gap)
    Mp[:, 3, 3] = np.where(equal, J[:, 0, 0] - J[:, 0, 1], ratio)
    Q = _rotation(c, s)
    M = np.einsum("pji,pjk,pkl->pil", Q, Mp, Q)  # Qᵀ M' Q
    S = np.array([1.0, 1.0, 1.0, 1.0 / _SQ2])
    M = M * S[None, :, None] / S[None, None, :]
    return M @ De
