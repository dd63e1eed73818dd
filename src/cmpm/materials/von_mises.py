"""Von Mises elasto-plasticity with linear isotropic hardening, radial return.

Yield function f = q − (σ_y + H ε̄_p), q = √(3 J₂), associated flow.  The return to the
yield surface and its algorithmic tangent are closed-form (Simo & Taylor 1985; de Souza
Neto, Perić & Owen 2008, box 7.3 and eq. 7.120):

  Δγ = f_trial / (3G + H),   σ = p_tr 1 + (1 − 3G Δγ / q_tr) s_tr,
  D_alg = 2G (1 − 3G Δγ / q_tr) I_d + 6G² (Δγ / q_tr − 1/(3G + H)) N̄ ⊗ N̄ + K 1 ⊗ 1,

with N̄ = s_tr / ‖s_tr‖.  In the 4-slot order of :mod:`cmpm.voigt` (engineering shear
strain) I_d = diag(1, 1, 1, ½) − ⅓ 1 1ᵀ on the normal slots, and N̄ ⊗ N̄ has entries
N̄_a N̄_b with N̄_xy the tensor component.  Plane strain and axisymmetry alike: the zz slot
is the out-of-plane (or hoop) component.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .. import kernels
from .._types import FloatArray
from ..errors import CmpmInputError, require_positive
from .base import MATERIALS, STRENGTH, plastic_state, with_point_strength
from .linear_elastic import LinearElastic
from .viscous import check_relaxation_time

#: relative yield tolerance: f > TOL σ_y counts as plastic
YIELD_TOLERANCE = 1e-12
_ONE = np.array([1.0, 1.0, 1.0, 0.0])
_I_DEV = np.diag([1.0, 1.0, 1.0, 0.5]) - np.outer(_ONE, _ONE) / 3.0


@MATERIALS.register("von_mises")
@dataclass(frozen=True)
class VonMises:
    """Von Mises plasticity (associated, linear isotropic hardening).

    Parameters
    ----------
    E, nu : Young's modulus [kPa] (> 0) and Poisson's ratio (−1 < ν < 0.5).
    sigma_y : initial yield stress in uniaxial tension [kPa] (> 0); the undrained shear
        strength is sigma_y / √3.
    H : linear hardening modulus dσ_y/dε̄_p [kPa] (>= 0; 0 is perfect plasticity).
    relaxation_time : τ [s] of the viscoplastic regularisation
        (:mod:`cmpm.materials.viscous`); None: rate-independent.

    State: ``eps_p`` (n, 4) plastic strain (engineering shear), ``eps_q`` (n,) the
    equivalent plastic strain ε̄_p = ∫ √(⅔ ε̇_p : ε̇_p).
    """

    E: float
    nu: float
    sigma_y: float
    H: float = 0.0
    name: str = "von_mises"
    relaxation_time: float | None = None
    symmetric_tangent: ClassVar[bool] = True
    linear: ClassVar[bool] = False

    def __post_init__(self) -> None:
        LinearElastic(self.E, self.nu)  # validates E and nu
        require_positive("sigma_y", self.sigma_y)
        check_relaxation_time(self.relaxation_time)
        try:
            h = float(self.H)
        except (TypeError, ValueError):
            h = float("nan")
        if isinstance(self.H, bool) or not (np.isfinite(h) and h >= 0):
            raise CmpmInputError("H", self.H, "must be a finite number >= 0")

    def elastic_tangent(self) -> FloatArray:
        """The (4, 4) elastic matrix."""
        return LinearElastic(self.E, self.nu).D

    def initial_state(self, n: int) -> dict[str, FloatArray]:
        """Zero plastic strain."""
        return {"eps_p": np.zeros((n, 4)), "eps_q": np.zeros(n)}

    #: a point's own strength (``state["strength"]``, a random field) scales σ_y
    point_strength: ClassVar[bool] = True

    def update(
        self, stress: FloatArray, dstrain: FloatArray, state: dict[str, FloatArray]
    ) -> tuple[FloatArray, dict[str, FloatArray], FloatArray]:
        """Elastic predictor, radial return where f_trial > 0; D_alg (n, 4, 4).  With
        ``state["strength"]`` the points' σ_y is that multiple of the material's."""
        if STRENGTH in state:
            return with_point_strength(self._update, self.elastic_tangent(), stress, dstrain,
                                       state)  # fmt: skip
        return self._update(stress, dstrain, state)

    def _update(
        self, stress: FloatArray, dstrain: FloatArray, state: dict[str, FloatArray]
    ) -> tuple[FloatArray, dict[str, FloatArray], FloatArray]:
        n = stress.shape[0]
        eps_p, eps_q = plastic_state(state, n)
        nb = kernels.compiled()
        if nb is not None:
            el = LinearElastic(self.E, self.nu)
            lam, G = el.lame
            new, ep, eq, D = nb.von_mises_update(
                np.ascontiguousarray(stress, dtype=float),
                np.ascontiguousarray(dstrain, dtype=float),
                np.ascontiguousarray(eps_p, dtype=float),
                np.ascontiguousarray(eps_q, dtype=float), el.D, lam + 2.0 * G / 3.0, G,
                float(self.sigma_y), float(self.H), YIELD_TOLERANCE, np.empty((n, 4)),
                np.empty((n, 4)), np.empty(n), np.empty((n, 4, 4)),
            )  # fmt: skip
            return new, {"eps_p": ep, "eps_q": eq}, D
        K, G, De, trial = LinearElastic(self.E, self.nu).predictor(stress, dstrain)
        p = trial[:, :3].sum(axis=1) / 3.0
        s = trial - p[:, None] * _ONE
        norm = np.sqrt(np.sum(s[:, :3] ** 2, axis=1) + 2.0 * s[:, 3] ** 2)
        q = np.sqrt(1.5) * norm
        f = q - (self.sigma_y + self.H * eps_q)
        plastic = f > YIELD_TOLERANCE * self.sigma_y
        dgamma = np.where(plastic, f, 0.0) / (3.0 * G + self.H)
        qs = np.where(plastic, q, 1.0)
        scale = 1.0 - 3.0 * G * dgamma / qs
        new = p[:, None] * _ONE + scale[:, None] * s
        # plastic strain increment Δγ (3/2) s / q, with the engineering shear slot doubled
        flow = 1.5 * s / qs[:, None]
        flow[:, 3] *= 2.0
        D = np.broadcast_to(De, (n, 4, 4)).copy()
        if plastic.any():
            i = np.flatnonzero(plastic)
            nbar = s[i] / norm[i, None]
            a = 2.0 * G * scale[i]
            b = 6.0 * G**2 * (dgamma[i] / q[i] - 1.0 / (3.0 * G + self.H))
            D[i] = (
                a[:, None, None] * _I_DEV
                + b[:, None, None] * nbar[:, :, None] * nbar[:, None, :]
                + K * np.outer(_ONE, _ONE)
            )
        return (
            new,
            {"eps_p": eps_p + dgamma[:, None] * flow, "eps_q": eps_q + dgamma},
            D,
        )
