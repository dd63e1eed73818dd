"""Finite-strain kinematics and Hencky elasticity for the updated-Lagrangian step
(docs/finite-strain.md).

Tensors of the 2-D analyses have an in-plane 2×2 block and one out-of-plane component
(zz in plane strain, the hoop θθ in axisymmetry); shear out of the plane is zero.  Two
layouts are used, both with that block structure:

* **gradients** (deformation gradients F, velocity gradients l, test-function gradients):
  5 components in the order ``(11, 12, 21, 22, 33)``, F_ij = ∂x_i/∂X_j;
* **symmetric tensors** (b, τ, σ, log strains): the 4-slot Voigt order of :mod:`cmpm.voigt`,
  ``[11, 22, 33, 12]`` — stresses with the tensor shear, strains with the engineering
  shear 2 ε_12 (so the small-strain D maps one to the other unchanged).

Within a step the configuration at its start (x_n) is the reference: ΔF = I + ∂Δu/∂x_n
(hoop: 1 + Δu_r / r_n), F_{n+1} = ΔF F_n, and the trial elastic left Cauchy–Green tensor
b_e^tr = ΔF b_e^n ΔF^T.  Hencky's model makes the Kirchhoff stress τ = D_e : ε_e linear in
the logarithmic elastic strain ε_e = ½ ln b_e, so b_e^n = exp(2 D_e⁻¹ τ_n) follows from the
stored stress, and the small-strain return maps act unchanged on τ with the trial strain
ε^tr = ½ ln b_e^tr (the exponential-map return: Simo 1992; de Souza Neto, Perić & Owen
2008, ch. 14).  The spatial tangent (their eq. 14.105)

    a_ijkl = ½ (D : L : B)_ijkl − τ_il δ_jk,   L = ∂ ln b / ∂b,   B_pqkl = δ_pk b_ql + δ_qk b_pl

(per reference volume: K = Σ_p Gᵀ a G* V0_p) gives the exact derivative of
f_int = Σ_p Gᵀ τ_p V0_p, with G the test-function gradients at x_{n+1}.
"""

from __future__ import annotations

import numpy as np

from ._types import FloatArray

#: gradient components (row, column) of the 5-slot layout; the out-of-plane one is (2, 2)
GRAD_PAIRS = ((0, 0), (0, 1), (1, 0), (1, 1), (2, 2))
#: the symmetric-tensor slot of each gradient pair (11→0, 12→3, 21→3, 22→1, 33→2)
SYM_OF_PAIR = np.array([0, 3, 3, 1, 2])
IDENTITY5 = np.array([1.0, 0.0, 0.0, 1.0, 1.0])
#: the point-state variable of the deformation gradient F (n, 5)
DEFORMATION = "F"


def deformation_gradient(state: dict[str, FloatArray], n: int) -> FloatArray:
    """F (n, 5) of a point state, the identity where the run has not stored one yet."""
    F = state.get(DEFORMATION)
    return np.tile(IDENTITY5, (n, 1)) if F is None else np.asarray(F, float)


# -- small per-point tensor algebra ----------------------------------------------------------
def det5(F: FloatArray) -> FloatArray:
    """det F (n,) of gradients (n, 5), the out-of-plane stretch included."""
    return (F[:, 0] * F[:, 3] - F[:, 1] * F[:, 2]) * F[:, 4]


def compose(A: FloatArray, B: FloatArray) -> FloatArray:
    """The product A B of gradients (n, 5) in the 5-slot layout."""
    out = np.empty_like(A)
    out[:, 0] = A[:, 0] * B[:, 0] + A[:, 1] * B[:, 2]
    out[:, 1] = A[:, 0] * B[:, 1] + A[:, 1] * B[:, 3]
    out[:, 2] = A[:, 2] * B[:, 0] + A[:, 3] * B[:, 2]
    out[:, 3] = A[:, 2] * B[:, 1] + A[:, 3] * B[:, 3]
    out[:, 4] = A[:, 4] * B[:, 4]
    return out


def in_plane_inverse(F: FloatArray) -> FloatArray:
    """(n, 2, 2) inverse of the in-plane block of gradients (n, 5)."""
    det = F[:, 0] * F[:, 3] - F[:, 1] * F[:, 2]
    inv = np.empty((F.shape[0], 2, 2))
    inv[:, 0, 0] = F[:, 3] / det
    inv[:, 0, 1] = -F[:, 1] / det
    inv[:, 1, 0] = -F[:, 2] / det
    inv[:, 1, 1] = F[:, 0] / det
    return inv


def push(F: FloatArray, S: FloatArray) -> FloatArray:
    """F S Fᵀ (n, 4) of gradients F (n, 5) and symmetric tensors S (n, 4) (tensor shear)."""
    f11, f12, f21, f22, f33 = F.T
    s11, s22, s33, s12 = S.T
    a11, a12 = f11 * s11 + f12 * s12, f11 * s12 + f12 * s22  # rows of F S
    a21, a22 = f21 * s11 + f22 * s12, f21 * s12 + f22 * s22
    out = np.empty_like(S)
    out[:, 0] = a11 * f11 + a12 * f12
    out[:, 1] = a21 * f21 + a22 * f22
    out[:, 2] = f33 * s33 * f33
    out[:, 3] = a11 * f21 + a12 * f22
    return out


def _eig2(a: FloatArray, b: FloatArray, c: FloatArray) -> tuple[FloatArray, ...]:
    """Eigenvalues l1 ≥ l2 and the unit eigenvector (cos θ, sin θ) of l1 of the symmetric
    2×2 matrices [[a, c], [c, b]] (each (n,))."""
    mean, half = 0.5 * (a + b), 0.5 * (a - b)
    rad = np.hypot(half, c)
    theta = 0.5 * np.arctan2(c, half)
    return mean + rad, mean - rad, np.cos(theta), np.sin(theta)


def _from_eig(f1: FloatArray, f2: FloatArray, cs: FloatArray, sn: FloatArray) -> FloatArray:
    """In-plane symmetric tensor f1 n1⊗n1 + f2 n2⊗n2 as (n, 3): [11, 22, 12]."""
    out = np.empty((f1.shape[0], 3))
    out[:, 0] = f1 * cs * cs + f2 * sn * sn
    out[:, 1] = f1 * sn * sn + f2 * cs * cs
    out[:, 2] = (f1 - f2) * cs * sn
    return out


def log_strain(b: FloatArray) -> FloatArray:
    """ε = ½ ln b as Voigt strains (n, 4) (engineering shear) of SPD tensors b (n, 4)."""
    l1, l2, cs, sn = _eig2(b[:, 0], b[:, 1], b[:, 3])
    e = _from_eig(0.5 * np.log(l1), 0.5 * np.log(l2), cs, sn)
    return np.column_stack([e[:, 0], e[:, 1], 0.5 * np.log(b[:, 2]), 2.0 * e[:, 2]])


def exp_strain(eps: FloatArray) -> FloatArray:
    """b = exp(2 ε) (n, 4) (tensor shear) of Voigt strains ε (n, 4) (engineering shear)."""
    l1, l2, cs, sn = _eig2(eps[:, 0], eps[:, 1], 0.5 * eps[:, 3])
    e = _from_eig(np.exp(2.0 * l1), np.exp(2.0 * l2), cs, sn)
    return np.column_stack([e[:, 0], e[:, 1], np.exp(2.0 * eps[:, 2]), e[:, 2]])


def _log_divided_difference(l1: FloatArray, l2: FloatArray) -> FloatArray:
    """(ln l1 − ln l2) / (l1 − l2) for l1 ≥ l2 > 0, without cancellation when l1 ≈ l2."""
    s = l1 + l2
    t = (l1 - l2) / s  # in [0, 1)
    small = t < 1e-4
    ts = np.where(small, 0.5, t)  # keep the unused branch finite
    exact = 2.0 * np.arctanh(ts) / (ts * s)
    series = (2.0 / s) * (1.0 + t * t / 3.0)  # next term t⁴/5: below round-off here
    return np.where(small, series, exact)


def log_strain_derivative(b: FloatArray) -> FloatArray:
    """M (n, 4, 5) = ∂ε/∂l: the change of ε = ½ ln b (Voigt, engineering shear) when b
    changes by δb = δl b + b δlᵀ (δl a velocity gradient, 5-slot layout): ½ L : B.

    The derivative of the isotropic function ln on the in-plane block uses its eigenbasis:
    diagonal terms 1/l_i, the off-diagonal term the divided difference of ln.
    """
    n = b.shape[0]
    l1, l2, cs, sn = _eig2(b[:, 0], b[:, 1], b[:, 3])
    f12 = _log_divided_difference(l1, l2)
    M = np.zeros((n, 4, 5))
    bm = np.empty((n, 2, 2))
    bm[:, 0, 0], bm[:, 1, 1] = b[:, 0], b[:, 1]
    bm[:, 0, 1] = bm[:, 1, 0] = b[:, 3]
    n1 = np.stack([cs, sn], axis=1)
    n2 = np.stack([-sn, cs], axis=1)
    for col, (k, m) in enumerate(GRAD_PAIRS[:4]):
        # δb = E b + b Eᵀ for the unit gradient E = e_k ⊗ e_m: (E b)_ij = δ_ik b_mj
        db = np.zeros((n, 2, 2))
        db[:, k, :] += bm[:, m, :]
        db[:, :, k] += bm[:, :, m]
        x11 = np.einsum("pi,pij,pj->p", n1, db, n1)
        x22 = np.einsum("pi,pij,pj->p", n2, db, n2)
        x12 = np.einsum("pi,pij,pj->p", n1, db, n2)
        # d ln b in the eigenbasis: diag(x11/l1, x22/l2), off-diagonal f12 x12
        d1, d2, off = x11 / l1, x22 / l2, f12 * x12
        dl11 = d1 * cs * cs + d2 * sn * sn - 2.0 * off * cs * sn
        dl22 = d1 * sn * sn + d2 * cs * cs + 2.0 * off * cs * sn
        dl12 = (d1 - d2) * cs * sn + off * (cs * cs - sn * sn)
        M[:, 0, col] = 0.5 * dl11
        M[:, 1, col] = 0.5 * dl22
        M[:, 3, col] = dl12  # engineering shear: 2 × ½ d(ln b)_12
    M[:, 2, 4] = 1.0  # δ(½ ln b33) = ½ (2 b33 δl33) / b33
    return M


def spatial_tangent(D: FloatArray, M: FloatArray, tau: FloatArray) -> FloatArray:
    """a (n, 5, 5) per reference volume: rows the test-gradient pairs (i, j) of
    f_i = τ_ij g_j, columns the velocity-gradient pairs (k, l).

    Parameters
    ----------
    D : (4, 4) or (n, 4, 4) ∂τ/∂ε^tr of the return map (the small-strain tangent) [kPa].
    M : (n, 4, 5) from :func:`log_strain_derivative` of b_e^tr.
    tau : (n, 4) Kirchhoff stress [kPa].
    """
    return material_tangent(D, M) + geometric_tangent(tau)


def material_tangent(D: FloatArray, M: FloatArray) -> FloatArray:
    """½ (D : L : B) (n, 5, 5): the change of τ (as gradient pairs) per δl."""
    DM = np.matmul(D, M)  # (n, 4, 5): δτ (Voigt) per δl
    return DM[:, SYM_OF_PAIR, :]  # type: ignore[no-any-return]


def geometric_tangent(tau: FloatArray) -> FloatArray:
    """−τ_il δ_jk (n, 5, 5): the change of the test gradients g = ∇_n N ΔF⁻¹ at fixed τ."""
    full = tensor3(tau)
    a = np.zeros((tau.shape[0], 5, 5))
    for r, (i, j) in enumerate(GRAD_PAIRS):
        for c, (k, l) in enumerate(GRAD_PAIRS):
            if j == k:
                a[:, r, c] = -full[:, i, l]
    return a


def tensor3(S: FloatArray) -> FloatArray:
    """(n, 3, 3) full tensors of symmetric tensors S (n, 4) (tensor shear)."""
    out = np.zeros((S.shape[0], 3, 3))
    out[:, 0, 0], out[:, 1, 1], out[:, 2, 2] = S[:, 0], S[:, 1], S[:, 2]
    out[:, 0, 1] = out[:, 1, 0] = S[:, 3]
    return out


def pairs_of(S: FloatArray) -> FloatArray:
    """(n, 5) gradient-layout copy of symmetric tensors S (n, 4): (11, 12, 21, 22, 33)."""
    return S[:, SYM_OF_PAIR]


# -- the operators of one step ------------------------------------------------------------------
def increment_gradient(
    N: FloatArray, dN: FloatArray, du: FloatArray, x: FloatArray, axisymmetric: bool
) -> FloatArray:
    """ΔF (n, 5) = I + Σ_a Δu_a ⊗ ∇N_a (hoop: 1 + Σ_a N_a Δu_{r,a} / r).

    N (n, k), dN (n, k, 2) at the start-of-step positions x (n, 2); du (n, k, 2) the
    gathered nodal increments.
    """
    g = np.matmul(du.transpose(0, 2, 1), dN)  # (n, 2, 2) ∂Δu_i/∂x_j
    F = np.empty((N.shape[0], 5))
    F[:, 0] = 1.0 + g[:, 0, 0]
    F[:, 1] = g[:, 0, 1]
    F[:, 2] = g[:, 1, 0]
    F[:, 3] = 1.0 + g[:, 1, 1]
    F[:, 4] = 1.0 + np.einsum("pk,pk->p", N, du[:, :, 0]) / x[:, 0] if axisymmetric else 1.0
    return F


def gradient_operator(
    N: FloatArray, dN: FloatArray, x: FloatArray, dF: FloatArray, axisymmetric: bool
) -> FloatArray:
    """G (n, 5, 2k): the gradient pairs of the functions pushed to x_{n+1} by ΔF.

    Row (i, j) of column 2a + i holds g_aj = Σ_m ∂N_a/∂x_{n,m} (ΔF⁻¹)_mj; the hoop row
    (3, 3) of column 2a holds N_a / (r_n ΔF_33).  G Δu is the gradient of a field with
    nodal values Δu at x_{n+1}, and Gᵀ τ the nodal forces of a stress τ.
    """
    n, k = N.shape
    g, hoop = pushed_gradients(N, dN, x, dF, axisymmetric)
    G = np.zeros((n, 5, 2 * k))
    G[:, 0, 0::2] = g[:, :, 0]
    G[:, 1, 0::2] = g[:, :, 1]
    G[:, 2, 1::2] = g[:, :, 0]
    G[:, 3, 1::2] = g[:, :, 1]
    if hoop is not None:
        G[:, 4, 0::2] = hoop
    return G


def pushed_gradients(
    N: FloatArray, dN: FloatArray, x: FloatArray, dF: FloatArray, axisymmetric: bool
) -> tuple[FloatArray, FloatArray | None]:
    """The functions' gradients at x_{n+1}, ∇_n N ΔF⁻¹ (n, k, 2), and their hoop term
    N / (r_n ΔF_33) (n, k) in axisymmetry (None in plane strain)."""
    g = np.matmul(dN, in_plane_inverse(dF))
    return g, (N / (x[:, 0:1] * dF[:, 4:5]) if axisymmetric else None)


def trace_rows(
    N: FloatArray, dN: FloatArray, x: FloatArray, dF: FloatArray, axisymmetric: bool
) -> FloatArray:
    """(n, 2k): tr δl = δ ln J per nodal DOF (the in-plane divergence at x_{n+1}, plus the
    hoop term δu_r / r_{n+1} in axisymmetry): the row sum of :func:`gradient_operator`'s
    diagonal rows, without forming it."""
    n, k = N.shape
    g, hoop = pushed_gradients(N, dN, x, dF, axisymmetric)
    rows = np.empty((n, 2 * k))
    rows[:, 0::2] = g[:, :, 0]
    rows[:, 1::2] = g[:, :, 1]
    if hoop is not None:
        rows[:, 0::2] += hoop
    return rows


def scaled_diagonal_slots(axisymmetric: bool) -> FloatArray:
    """(5,) the gradient slots F-bar scales: the in-plane block (plane strain, where the
    out-of-plane stretch stays 1) or the in-plane block and the hoop stretch."""
    return np.array([1.0, 0.0, 0.0, 1.0, 1.0 if axisymmetric else 0.0])
