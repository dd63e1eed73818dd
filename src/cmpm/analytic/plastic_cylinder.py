"""Elastic–perfectly-plastic thick cylinder of Tresca material under internal pressure,
axisymmetric plane strain, outer surface traction-free (Hill 1950, ch. V; Yu 2006).

With σ_z the intermediate principal stress (ν near ½), yield is σ_θ − σ_r = 2 su.  The
plastic zone ri <= r <= c grows with the pressure

  p = su [2 ln(c/ri) + 1 − c²/re²],      limit p_lim = 2 su ln(re/ri) (c = re);

in it σ_r = −p + 2 su ln(r/ri), σ_θ = σ_r + 2 su; in the elastic zone c <= r <= re the
Lamé field of a tube loaded by q_c = su (1 − c²/re²) at c:

  σ_r = −q_c (re²/r² − 1) / (re²/c² − 1),   σ_θ = q_c (re²/r² + 1) / (re²/c² − 1).

Stresses in the 4-slot order [σ_r, σ_z, σ_θ, τ_rz] (σ_z is not given: it depends on ν
and the loading history in the plastic zone), tension positive, kPa.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .._types import FloatArray
from ..errors import CmpmInputError, require_positive


@dataclass(frozen=True)
class TrescaCylinder:
    """Thick cylinder ri <= r <= re of Tresca material (undrained strength su)."""

    ri: float
    re: float
    su: float

    def __post_init__(self) -> None:
        require_positive("ri", self.ri)
        require_positive("su", self.su)
        if not float(self.re) > float(self.ri):
            raise CmpmInputError("re", self.re, f"must be greater than ri = {self.ri}")

    @property
    def limit_pressure(self) -> float:
        """p_lim = 2 su ln(re/ri) [kPa]."""
        return 2.0 * self.su * np.log(self.re / self.ri)

    @property
    def first_yield_pressure(self) -> float:
        """The pressure at which the inner surface yields: su (1 − ri²/re²)."""
        return self.su * (1.0 - (self.ri / self.re) ** 2)

    def pressure(self, c: float) -> float:
        """p for a plastic radius c (ri <= c <= re)."""
        return self.su * (2.0 * np.log(c / self.ri) + 1.0 - (c / self.re) ** 2)

    def plastic_radius(self, p: float) -> float:
        """c for a pressure p: ri below first yield, solved from :meth:`pressure` above."""
        if not 0.0 <= p < self.limit_pressure:
            raise CmpmInputError(
                "pressure", p, f"must be in [0, p_lim = {self.limit_pressure:.6g}) kPa"
            )
        if p <= self.first_yield_pressure:
            return float(self.ri)
        return float(brentq(lambda c: self.pressure(c) - p, self.ri, self.re, xtol=1e-14))

    def stress(self, r: FloatArray, p: float) -> FloatArray:
        """(n, 4) σ_r and σ_θ at radii r (σ_z and τ_rz columns are zero)."""
        r = np.asarray(r, float)
        c = self.plastic_radius(p)
        out = np.zeros((r.size, 4))
        if c > self.ri:
            qc = self.su * (1.0 - (c / self.re) ** 2)
        else:  # fully elastic: the Lamé tube loaded by p at ri
            qc, c = p, float(self.ri)
        k = (self.re / c) ** 2 - 1.0
        out[:, 0] = -qc * ((self.re / r) ** 2 - 1.0) / k
        out[:, 2] = qc * ((self.re / r) ** 2 + 1.0) / k
        plastic = r < c
        out[plastic, 0] = -p + 2.0 * self.su * np.log(r[plastic] / self.ri)
        out[plastic, 2] = out[plastic, 0] + 2.0 * self.su
        return out
