"""Lamé thick-walled cylinder, axisymmetric plane strain (ε_z = 0), docs/cylinder.md.

u(r) = A r + B / r with either a prescribed inner displacement δ and fixed outer radius,
or an internal pressure p with a free (or fixed) outer radius.  Stresses in the 4-slot
order of :mod:`cmpm.voigt`: [σ_r, σ_z, σ_θ, τ_rz], tension positive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._types import FloatArray
from ..errors import CmpmInputError, require_positive


@dataclass(frozen=True)
class LameCylinder:
    """Linear elastic thick cylinder ri ≤ r ≤ re in plane strain.

    Parameters
    ----------
    ri, re : inner and outer radius [m], 0 < ri < re.
    E : Young's modulus [kPa]; nu : Poisson's ratio.
    """

    ri: float
    re: float
    E: float
    nu: float

    def __post_init__(self) -> None:
        require_positive("ri", self.ri)
        require_positive("E", self.E)
        if not float(self.re) > float(self.ri):
            raise CmpmInputError("re", self.re, f"must be greater than ri = {self.ri}")
        if not -1.0 < float(self.nu) < 0.5:
            raise CmpmInputError("nu", self.nu, "must satisfy -1 < nu < 0.5")

    @property
    def lame(self) -> tuple[float, float]:
        """(λ, μ) [kPa]."""
        E, nu = self.E, self.nu
        return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))

    # constants A, B of u = A r + B/r
    def constants_displacement(self, delta: float) -> tuple[float, float]:
        """A, B for u(ri) = δ, u(re) = 0."""
        d = self.re**2 - self.ri**2
        return -delta * self.ri / d, delta * self.ri * self.re**2 / d

    def constants_pressure(self, p: float, outer: str = "free") -> tuple[float, float]:
        """A, B for σ_r(ri) = −p and σ_r(re) = 0 (``outer="free"``) or u(re) = 0 (``"fixed"``)."""
        lam, mu = self.lame
        if outer == "free":
            # 2(λ+μ)A − 2μB/r² = −p at ri, 0 at re
            M = np.array(
                [[2 * (lam + mu), -2 * mu / self.ri**2], [2 * (lam + mu), -2 * mu / self.re**2]]
            )
            rhs = np.array([-p, 0.0])
        elif outer == "fixed":
            M = np.array([[2 * (lam + mu), -2 * mu / self.ri**2], [self.re, 1.0 / self.re]])
            rhs = np.array([-p, 0.0])
        else:
            raise CmpmInputError("outer", outer, "must be free or fixed")
        A, B = np.linalg.solve(M, rhs)
        return float(A), float(B)

    def displacement(self, r: FloatArray, A: float, B: float) -> FloatArray:
        """u_r(r) [m]."""
        r = np.asarray(r, float)
        return A * r + B / r

    def strain(self, r: FloatArray, A: float, B: float) -> FloatArray:
        """(n, 4) [ε_r, ε_z, ε_θ, γ_rz]."""
        r = np.asarray(r, float)
        e = np.zeros((*r.shape, 4))
        e[..., 0] = A - B / r**2
        e[..., 2] = A + B / r**2
        return e

    def stress(self, r: FloatArray, A: float, B: float) -> FloatArray:
        """(n, 4) [σ_r, σ_z, σ_θ, τ_rz] [kPa]."""
        lam, mu = self.lame
        r = np.asarray(r, float)
        s = np.zeros((*r.shape, 4))
        s[..., 0] = 2 * (lam + mu) * A - 2 * mu * B / r**2
        s[..., 2] = 2 * (lam + mu) * A + 2 * mu * B / r**2
        s[..., 1] = 2 * lam * A
        return s

    def stress_displacement_driven(self, r: FloatArray, delta: float) -> FloatArray:
        """Stress (n, 4) for u(ri) = δ, u(re) = 0."""
        return self.stress(r, *self.constants_displacement(delta))
