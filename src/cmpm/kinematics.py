"""Plane-strain and axisymmetric kinematics: B-matrices, strain increments, weights.

Rows of B follow :mod:`cmpm.voigt`: [ε_xx, ε_yy, ε_zz, γ_xy] in plane strain (ε_zz row
zero) and [ε_r, ε_z, ε_θ, γ_rz] in axisymmetry, where the hoop row is N_a / r (docs/conventions.md).
Axisymmetric integrals are per radian: dV = r dr dz (docs/conventions.md), so material-point volumes
are V_p = r_p A_p.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from . import kernels
from ._types import FloatArray
from .errors import CmpmInputError
from .registry import Registry

if TYPE_CHECKING:
    from .basis.base import Interactions


@dataclass(frozen=True)
class Kinematics:
    """Strategy for one 2-D analysis type.

    Attributes
    ----------
    name : str
        ``"plane_strain"`` or ``"axisymmetric"``.
    axisymmetric : bool
        Whether the hoop strain u_r / r enters the ε_zz slot.
    """

    name: str
    axisymmetric: bool

    def weight(self, x: FloatArray) -> FloatArray:
        """Integration weight per unit area: 1 (plane strain) or r (axisymmetric, per radian).

        Parameters
        ----------
        x : (n, 2) array of positions [m].
        """
        x = np.asarray(x, float)
        return x[:, 0].copy() if self.axisymmetric else np.ones(x.shape[0])

    def check_positions(self, x: FloatArray, what: str = "material point position") -> None:
        """Reject points with r <= 0 in axisymmetry (the hoop row N/r is undefined)."""
        if self.axisymmetric:
            bad = np.flatnonzero(~(np.asarray(x)[:, 0] > 0.0))
            if bad.size:
                raise CmpmInputError(
                    what,
                    f"{bad.size} point(s) with r <= 0 (first #{bad[0]})",
                    "axisymmetric analysis needs r > 0 at every material point",
                )

    def b_matrix(self, N: FloatArray, dN: FloatArray, x: FloatArray) -> FloatArray:
        """Strain-displacement matrices.

        Parameters
        ----------
        N : (n, k) shape-function values at the points.
        dN : (n, k, 2) physical gradients [1/m].
        x : (n, 2) point positions (r = x[:, 0] for the hoop row).

        Returns
        -------
        B : (n, 4, 2k) array; column ``2a`` multiplies Δu_x of local node a, ``2a+1`` Δu_y.
        """
        n, k = N.shape
        B = np.zeros((n, 4, 2 * k))
        B[:, 0, 0::2] = dN[:, :, 0]
        B[:, 1, 1::2] = dN[:, :, 1]
        if self.axisymmetric:
            B[:, 2, 0::2] = N / x[:, 0:1]
        B[:, 3, 0::2] = dN[:, :, 1]
        B[:, 3, 1::2] = dN[:, :, 0]
        return B

    def strain(self, N: FloatArray, dN: FloatArray, du: FloatArray, x: FloatArray) -> FloatArray:
        """Strain vectors Δε = B Δu without forming B.

        Parameters
        ----------
        N : (n, k), dN : (n, k, 2)
            Values and physical gradients of the functions at the points.
        du : (n, k, 2)
            Nodal displacement increments of the k nodes of each point [m].
        x : (n, 2)
            Positions where N was evaluated (r for the hoop strain).

        Returns
        -------
        (n, 4) strain increments, engineering shear.
        """
        # (n, 2, 2): grad[p, i, j] = ∂Δu_i/∂x_j (matmul: ~2x faster than einsum here)
        grad = np.matmul(du.transpose(0, 2, 1), dN)
        eps = np.empty((N.shape[0], 4))
        eps[:, 0] = grad[:, 0, 0]
        eps[:, 1] = grad[:, 1, 1]
        eps[:, 2] = np.einsum("pk,pk->p", N, du[:, :, 0]) / x[:, 0] if self.axisymmetric else 0.0
        eps[:, 3] = grad[:, 0, 1] + grad[:, 1, 0]
        return eps

    def strain_at(self, inter: Interactions, du: FloatArray, x: FloatArray) -> FloatArray:
        """Δε (n, 4) at points with interactions ``inter`` from nodal increments du
        (n_node, 2): :meth:`strain` of the gathered values (compiled when numba is in use,
        :mod:`cmpm.kernels`)."""
        nb = kernels.compiled()
        if nb is not None:
            return nb.strain_at(  # type: ignore[no-any-return]
                inter.node, inter.N, inter.dN, np.ascontiguousarray(du, dtype=float),
                np.ascontiguousarray(x, dtype=float), self.axisymmetric,
                np.empty((inter.n_points, 4)),
            )  # fmt: skip
        return self.strain(inter.N, inter.dN, inter.gather(du), x)

    def det_increment_gradient(
        self, N: FloatArray, dN: FloatArray, du: FloatArray, x: FloatArray
    ) -> FloatArray:
        """det ΔF for ΔF = I + ∂Δu/∂x, with the hoop stretch (1 + Δε_θ) in axisymmetry.

        Shapes as in :meth:`strain`; returns (n,).
        """
        return self.det_from_gradient(np.matmul(du.transpose(0, 2, 1), dN), N, du, x)

    def det_from_gradient(
        self, g: FloatArray, N: FloatArray, du: FloatArray, x: FloatArray
    ) -> FloatArray:
        """det ΔF from the displacement-increment gradient g (n, 2, 2) already formed."""
        det = (1.0 + g[:, 0, 0]) * (1.0 + g[:, 1, 1]) - g[:, 0, 1] * g[:, 1, 0]
        if self.axisymmetric:
            det = det * (1.0 + np.einsum("pk,pk->p", N, du[:, :, 0]) / x[:, 0])
        return det


KINEMATICS: Registry[Kinematics] = Registry("kinematics")
KINEMATICS.register("plane_strain")(lambda: Kinematics("plane_strain", False))
KINEMATICS.register("axisymmetric")(lambda: Kinematics("axisymmetric", True))


def get_kinematics(name: str) -> Kinematics:
    """Kinematics by name: ``plane_strain`` or ``axisymmetric``."""
    return KINEMATICS.get(name)
