"""The one Voigt order and sign convention of cmpm.

Every stress and strain vector has four components, in the same slots for both
analysis types:

========  ==============  ==============
index     plane strain    axisymmetric
========  ==============  ==============
0         xx              rr
1         yy              zz (axial)
2         zz (out-of-plane, ε_zz = 0)  θθ (hoop)
3         xy              rz
========  ==============  ==============

* Strain vectors carry **engineering** shear ``γ_xy = 2 ε_xy``; stress vectors carry the
  tensor shear ``τ_xy = σ_xy``.
* **Tension is positive** (geomechanics outputs use :func:`pressure`, compression positive).
* The out-of-plane shears (yz, zx) are identically zero in both 2-D analysis types and
  are not stored.

This matches the axisymmetric order [ε_r, ε_z, ε_θ, γ_rz] of the project spec (§1) and
puts the plane-strain ε_zz in the hoop slot (the spec's plane-strain order differs; we
use one order for both so materials never know the analysis type).
"""

from __future__ import annotations

import numpy as np

from ._types import FloatArray

N_VOIGT = 4
XX, YY, ZZ, XY = 0, 1, 2, 3
COMPONENTS_PLANE = ("xx", "yy", "zz", "xy")
COMPONENTS_AXI = ("r", "z", "theta", "rz")


def to_tensor(v: FloatArray, engineering_shear: bool = False) -> FloatArray:
    """Voigt vectors (..., 4) -> symmetric 3×3 tensors (..., 3, 3).

    With ``engineering_shear`` the shear slot is halved (strain vectors).
    """
    v = np.asarray(v, dtype=float)
    t = np.zeros((*v.shape[:-1], 3, 3))
    shear = v[..., XY] / (2.0 if engineering_shear else 1.0)
    t[..., 0, 0] = v[..., XX]
    t[..., 1, 1] = v[..., YY]
    t[..., 2, 2] = v[..., ZZ]
    t[..., 0, 1] = shear
    t[..., 1, 0] = shear
    return t


def from_tensor(t: FloatArray, engineering_shear: bool = False) -> FloatArray:
    """Symmetric 3×3 tensors (..., 3, 3) -> Voigt vectors (..., 4) (inverse of to_tensor)."""
    t = np.asarray(t, dtype=float)
    v = np.empty((*t.shape[:-2], 4))
    v[..., XX] = t[..., 0, 0]
    v[..., YY] = t[..., 1, 1]
    v[..., ZZ] = t[..., 2, 2]
    v[..., XY] = 0.5 * (t[..., 0, 1] + t[..., 1, 0]) * (2.0 if engineering_shear else 1.0)
    return v


def pressure(stress: FloatArray) -> FloatArray:
    """Mean pressure p = -tr(σ)/3 (compression positive), shape (...,)."""
    s = np.asarray(stress, dtype=float)
    return -(s[..., XX] + s[..., YY] + s[..., ZZ]) / 3.0


def von_mises(stress: FloatArray) -> FloatArray:
    """Von Mises equivalent stress q = sqrt(3 J2), shape (...,)."""
    s = np.asarray(stress, dtype=float)
    p = (s[..., XX] + s[..., YY] + s[..., ZZ]) / 3.0
    dev = s[..., :3] - p[..., None]
    j2 = 0.5 * np.sum(dev**2, axis=-1) + s[..., XY] ** 2
    return np.sqrt(3.0 * j2)
