"""Isotropic linear elasticity (docs/conventions.md)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .. import kernels
from .._types import FloatArray
from ..errors import CmpmInputError, require_positive
from .base import MATERIALS


@MATERIALS.register("linear_elastic")
@dataclass(frozen=True)
class LinearElastic:
    """Hooke's law in the 4-slot Voigt order [xx, yy, zz, xy] (engineering shear strain).

    Parameters
    ----------
    E : float
        Young's modulus [kPa], > 0.
    nu : float
        Poisson's ratio, -1 < ν < 0.5.
    """

    E: float
    nu: float
    name: str = "linear_elastic"
    symmetric_tangent: ClassVar[bool] = True
    linear: ClassVar[bool] = True

    def __post_init__(self) -> None:
        require_positive("E", self.E)
        try:
            nu = float(self.nu)
        except (TypeError, ValueError):
            raise CmpmInputError("nu", self.nu, "must be a number with -1 < nu < 0.5") from None
        if not (-1.0 < nu < 0.5):
            raise CmpmInputError("nu", self.nu, "must satisfy -1 < nu < 0.5")

    @property
    def lame(self) -> tuple[float, float]:
        """Lamé constants (λ, μ) [kPa]."""
        E, nu = float(self.E), float(self.nu)
        return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))

    @property
    def D(self) -> FloatArray:
        """(4, 4) elastic matrix."""
        lam, mu = self.lame
        D = np.zeros((4, 4))
        D[:3, :3] = lam
        D[[0, 1, 2], [0, 1, 2]] += 2 * mu
        D[3, 3] = mu
        return D

    def predictor(
        self, stress: FloatArray, dstrain: FloatArray
    ) -> tuple[float, float, FloatArray, FloatArray]:
        """(K, G, D, σ + D Δε): the elastic predictor of the plastic models."""
        lam, G = self.lame
        D = self.D
        return lam + 2.0 * G / 3.0, G, D, stress + dstrain @ D  # D = Dᵀ, see update

    def elastic_tangent(self) -> FloatArray:
        """The constant (4, 4) elastic matrix."""
        return self.D

    def initial_state(self, n: int) -> dict[str, FloatArray]:
        """No history variables."""
        return {}

    def update(
        self, stress: FloatArray, dstrain: FloatArray, state: dict[str, FloatArray]
    ) -> tuple[FloatArray, dict[str, FloatArray], FloatArray]:
        """σ + D Δε (n, 4), the state unchanged, and the tangent D (4, 4)."""
        D = self.D
        nb = kernels.compiled()
        if nb is not None and stress.ndim == 2 and stress.shape[0] > 0:
            s = nb.elastic_update(
                np.ascontiguousarray(stress, dtype=float),
                np.ascontiguousarray(dstrain, dtype=float), D, np.empty(stress.shape),
            )  # fmt: skip
            return s, state, D
        # D is symmetric: Δε Dᵀ = Δε D (the C-ordered D is faster for numpy's matmul)
        return stress + dstrain @ D, state, D
