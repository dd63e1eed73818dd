"""The finite-strain increment: residual and consistent tangent of the updated-Lagrangian
step with Hencky elasto-plasticity (docs/finite-strain.md).

With the start-of-step configuration x_n as reference and the strain operator's functions
N* (the basis's, or CMPM's composite ones):

  ΔF_p = I + Σ_a Δu_a ⊗ ∇N*_a(x_p)       (hoop: 1 + Σ_a N*_a Δu_{r,a} / r_p)
  b_e^tr = ΔF b_e^n ΔFᵀ,  ε^tr = ½ ln b_e^tr,  b_e^n = exp(2 D_e⁻¹ τ_n)
  τ_p, state_p, D_p = update(0, ε^tr, state_p^n)   (the small-strain return on τ)
  f_int = Σ_p G_pᵀ τ_p V0_p,   V0_p = v_p^n / J_p^n
  K = Σ_p G_pᵀ a_p G*_p V0_p   (a: :func:`cmpm.finite.spatial_tangent`)

G holds the test functions' gradients pushed to x_{n+1} by the point's ΔF, G* the strain
operator's; with the standard recovery G* = G.  The stored stress is Cauchy's, τ / J.

F-bar (``locking = "fbar"``; de Souza Neto, Perić, Dunne & Owen 1996, with the cell's
points in place of the element centroid): the stress is formed from
ΔF̄ = (ΔJ̄_c / ΔJ)^{1/d} ΔF, ΔJ̄_c = Σ_q v_q ΔJ_q / Σ_q v_q over the points of the cell,
scaling the in-plane block (d = 2, plane strain: the out-of-plane stretch stays 1) or the
whole diagonal block (d = 3, axisymmetry); F and the volumes follow ΔF̄.  The modified
velocity gradient δl̄ = δl + (δ ln ΔJ̄ − δ ln ΔJ) I_d / d, with
δ ln ΔJ̄ = Σ_q w_q tr δl_q (w_q = v_q ΔJ_q / Σ v ΔJ), couples the points of a cell in
K = Σ_p Gᵀ (a_mat L̄ + a_geo G*) V0 (L̄ the operator of δl̄).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .. import finite, kernels
from .._types import FloatArray
from ..assembly import block_stiffness, cell_pattern
from .newton import IncrementSystem, Trial


def elastic_left_cauchy_green(stress: FloatArray, F: FloatArray, De: FloatArray) -> FloatArray:
    """b_e (n, 4) = exp(2 D_e⁻¹ τ) of Cauchy stresses (n, 4), F (n, 5) and the elastic
    matrices De (4, 4) or (n, 4, 4): Hencky's τ = D_e ε_e inverted."""
    tau = stress * finite.det5(F)[:, None]
    if De.ndim == 2:
        eps_e = np.linalg.solve(De, tau.T).T
    else:
        eps_e = np.linalg.solve(De, tau[:, :, None])[:, :, 0]
    return finite.exp_strain(np.asarray(eps_e, dtype=float))


@dataclass
class FiniteStrainData:
    """What the tangent of a trial needs from its evaluation."""

    dF: FloatArray  # (n, 5) the strain operator's ΔF
    b_trial: FloatArray  # (n, 4) b_e^tr (of ΔF̄ under F-bar)
    tau: FloatArray  # (n, 4)
    J_inc: FloatArray  # (n,) det ΔF


@dataclass
class FiniteIncrementSystem(IncrementSystem):
    """:class:`~cmpm.solver.newton.IncrementSystem` of the finite-strain step (F-bar when
    :attr:`average` is set)."""

    F_n: FloatArray = field(default_factory=lambda: np.zeros((0, 5)))
    be_n: FloatArray = field(default_factory=lambda: np.zeros((0, 4)))
    V0: FloatArray = field(default_factory=lambda: np.zeros(0))
    log_strain_n: FloatArray = field(default_factory=lambda: np.zeros((0, 4)))

    def __post_init__(self) -> None:
        p = self.points
        self.F_n = finite.deformation_gradient(p.state, p.n)
        De = np.asarray(self.method.materials.elastic_tangents(p.material), float)
        self.be_n = elastic_left_cauchy_green(p.stress, self.F_n, De)
        self.V0 = p.volume / finite.det5(self.F_n)
        self.log_strain_n = p.strain

    @property
    def _d(self) -> int:
        """Dimension of the F-bar scaling."""
        return 3 if self.kinematics.axisymmetric else 2

    def evaluate(self, du: FloatArray) -> Trial:
        """ΔF, the Hencky trial strain, the return on τ, Cauchy stress, f_int, residual."""
        p, kin, s = self.points, self.kinematics, self.strain
        nodal = du.reshape(-1, 2)
        dF = finite.increment_gradient(s.N, s.dN, s.gather(nodal), p.position, kin.axisymmetric)
        J_inc = finite.det5(dF)
        bad = ~(J_inc > 0)
        if np.any(bad):  # a point turned inside out: no stress can be formed
            return _inverted_trial(self, du, int(np.count_nonzero(bad)))
        dF_stress = dF
        if self.average is not None:  # F-bar: the cell's volume change at every point
            alpha = (self.average.mean(J_inc) / J_inc) ** (1.0 / self._d)
            dF_stress = dF.copy()
            dF_stress[:, :4] *= alpha[:, None]  # the whole in-plane block
            if kin.axisymmetric:
                dF_stress[:, 4] *= alpha
        b_tr = finite.push(dF_stress, self.be_n)
        eps_tr = finite.log_strain(b_tr)
        tau, state, D = self.method.materials.update(
            np.zeros_like(eps_tr), eps_tr, p.state, p.material, self.dt
        )
        F_new = finite.compose(dF_stress, self.F_n)
        J_new = finite.det5(F_new)
        state = {**state, finite.DEFORMATION: F_new}
        sigma = tau / J_new[:, None]
        f_int = self._internal_force(dF, tau)
        dstrain = finite.log_strain(finite.push(F_new, _identity4(p.n))) - self.log_strain_n
        trial = Trial(du, dstrain, sigma, state, D, f_int, self.f_ext - f_int)
        trial.finite = FiniteStrainData(dF, b_tr, tau, J_inc)
        return trial

    def _internal_force(self, dF: FloatArray, tau: FloatArray) -> FloatArray:
        """f_int = Σ_p G_pᵀ τ_p V0_p (n_dof,) (compiled when numba is in use)."""
        b, p, ax = self.basis, self.points, self.kinematics.axisymmetric
        nb = kernels.compiled()
        if nb is not None:
            f = nb.finite_internal_force(
                b.node, b.N, b.dN, np.ascontiguousarray(p.position, dtype=float), dF,
                np.ascontiguousarray(tau, dtype=float), self.V0, self.grid.n_nodes, ax,
            )  # fmt: skip
            return f.ravel()  # type: ignore[no-any-return]
        G = finite.gradient_operator(b.N, b.dN, p.position, dF, ax)
        fe = np.einsum("pia,pi->pa", G, finite.pairs_of(tau)) * self.V0[:, None]
        f_int = np.bincount(b.dofs().ravel(), weights=fe.ravel(), minlength=self.grid.n_dofs)
        return f_int.astype(float)

    def tangent(self, trial: Trial) -> sp.csr_matrix:
        """K = Σ_p G_pᵀ (a_mat L̄_p + a_geo G*_p) V0_p (L̄ = G* without F-bar), or the
        fixed kconst matrix."""
        if self.fixed_tangent is not None:
            return self.fixed_tangent
        data = trial.finite
        assert isinstance(data, FiniteStrainData)
        p, kin, s = self.points, self.kinematics, self.strain
        ax = kin.axisymmetric
        D = (
            np.asarray(trial.D, float)
            if self.method.settings.tangent == "consistent"
            else np.asarray(self.method.materials.elastic_tangents(p.material), float)
        )
        avg = self.average
        nb = kernels.compiled()
        if nb is not None and avg is None and not self.petrov_galerkin and s.cell_nodes:
            pat = cell_pattern(self.grid)
            data_ = nb.finite_cell_stiffness(
                s.cell, s.N, s.dN, np.ascontiguousarray(p.position, dtype=float), data.dF,
                data.b_trial, data.tau, np.ascontiguousarray(D, dtype=float).reshape(-1, 4, 4),
                self.V0, pat.block, pat.stride, np.zeros(pat.indices.size), ax,
            )  # fmt: skip
            return sp.csr_matrix((data_, pat.indices, pat.indptr), shape=(pat.n_dofs, pat.n_dofs))
        if avg is not None:  # the cell's Σ_q w_q tr δl_q per strain DOF
            rows = finite.trace_rows(s.N, s.dN, p.position, data.dF, ax)
            w = p.volume * data.J_inc
            w = w / np.bincount(avg.group, weights=w, minlength=avg.n_groups)[avg.group]
            cell_rows = avg.sum_rows(rows * w[:, None])
            slots = finite.scaled_diagonal_slots(ax) / self._d

        def blocks(idx: np.ndarray) -> FloatArray:
            dF = data.dF[idx]
            Dp = D if D.ndim == 2 else D[idx]
            M = finite.log_strain_derivative(data.b_trial[idx])
            G = finite.gradient_operator(
                self.basis.N[idx], self.basis.dN[idx], p.position[idx], dF, ax
            )
            Gs = (
                G
                if not self.petrov_galerkin
                else finite.gradient_operator(s.N[idx], s.dN[idx], p.position[idx], dF, ax)
            )
            if avg is None:
                a = finite.spatial_tangent(Dp, M, data.tau[idx])
                Ke = np.einsum("pia,pij,pjb->pab", G, a, Gs, optimize=True)
            else:
                a_geo = finite.geometric_tangent(data.tau[idx])
                a_mat = finite.material_tangent(Dp, M)
                change = cell_rows[avg.group[idx]] - rows[idx]  # (m, 2k*)
                Lbar = Gs + slots[None, :, None] * change[:, None, :]
                Ke = np.einsum("pia,pij,pjb->pab", G, a_mat, Lbar, optimize=True)
                Ke += np.einsum("pia,pij,pjb->pab", G, a_geo, Gs, optimize=True)
            Ke *= self.V0[idx, None, None]
            return Ke  # type: ignore[no-any-return]

        return block_stiffness(self.basis, self.strain, blocks, self.grid.n_dofs, self.grid)


def _identity4(n: int) -> FloatArray:
    """(n, 4) identity tensors [1, 1, 1, 0]."""
    out = np.ones((n, 4))
    out[:, 3] = 0.0
    return out


def _inverted_trial(system: FiniteIncrementSystem, du: FloatArray, count: int) -> Trial:
    """A trial whose residual is infinite: the line search backs off, Newton reports it."""
    p = system.points
    inf = np.full(system.grid.n_dofs, np.inf)
    trial = Trial(du, np.zeros_like(p.stress), p.stress, p.state, np.zeros((4, 4)), inf, inf)
    trial.inverted = count
    return trial
