"""Global stiffness and force vectors from an interaction table (COO -> CSR).

All functions take the padded :class:`~cmpm.basis.Interactions` of a set of integration
points (material points for knon, Gauss points for kconst) and never know which basis made
them.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ._types import FloatArray
from .basis.base import Interactions
from .kinematics import Kinematics


def stiffness(
    inter: Interactions,
    kinematics: Kinematics,
    position: FloatArray,
    D: FloatArray,
    weight: FloatArray,
    n_dofs: int,
) -> sp.csr_matrix:
    """K = Σ_p B_pᵀ D_p B_p w_p (spec §2.4 step 3), assembled through COO triplets.

    Parameters
    ----------
    inter : Interactions with n points and k slots.
    kinematics : plane strain or axisymmetric (hoop row N/r).
    position : (n, 2) point positions (r for the hoop row) [m].
    D : (4, 4) shared or (n, 4, 4) per-point tangent [kPa].
    weight : (n,) integration weights: V_p, or w_g det J_g (× r_g) [m² or m³/rad].
    n_dofs : size of the global system.

    Returns
    -------
    (n_dofs, n_dofs) CSR matrix [kN/m] (per unit thickness or per radian).
    """
    B = kinematics.b_matrix(inter.N, inter.dN, position)  # (n, 4, 2k)
    spec = "ij,pjl->pil" if D.ndim == 2 else "pij,pjl->pil"
    DB = np.einsum(spec, D, B)  # (n, 4, 2k)
    Ke = np.einsum("pik,pil->pkl", B, DB) * weight[:, None, None]  # (n, 2k, 2k) = Bᵀ D B w
    dofs = inter.dofs()  # (n, 2k)
    m = dofs.shape[1]
    rows = np.broadcast_to(dofs[:, :, None], (dofs.shape[0], m, m)).ravel()
    cols = np.broadcast_to(dofs[:, None, :], (dofs.shape[0], m, m)).ravel()
    # COO -> CSR sums the duplicate (row, col) pairs of points sharing nodes
    K = sp.coo_matrix((Ke.ravel(), (rows, cols)), shape=(n_dofs, n_dofs)).tocsr()
    K.sum_duplicates()
    return K


def internal_force(
    inter: Interactions,
    kinematics: Kinematics,
    position: FloatArray,
    stress: FloatArray,
    weight: FloatArray,
    n_nodes: int,
) -> FloatArray:
    """f_int = Σ_p B_pᵀ σ_p w_p as nodal vectors (n_node, 2) [kN]."""
    B = kinematics.b_matrix(inter.N, inter.dN, position)  # (n, 4, 2k)
    fe = np.einsum("pik,pi->pk", B, stress) * weight[:, None]  # (n, 2k)
    dofs = inter.dofs().ravel()
    f = np.bincount(dofs, weights=fe.ravel(), minlength=2 * n_nodes)
    return f.reshape(n_nodes, 2)


def body_force(
    inter: Interactions, force_density: FloatArray, weight: FloatArray, n_nodes: int
) -> FloatArray:
    """Consistent nodal forces Σ_p N_a b V_p (n_node, 2) [kN] of a body force b [kN/m³].

    ``force_density`` is (2,) shared or (n, 2) per point.
    """
    b = np.broadcast_to(np.asarray(force_density, float), (inter.n_points, 2))
    return inter.scatter(b * weight[:, None], n_nodes)
