"""numba kernels of the principal-space plastic updates (see :mod:`cmpm.kernels`).

:func:`principal_update` is ``_PrincipalReturn.update`` of :mod:`cmpm.materials.mohr_coulomb`
(Mohr–Coulomb with softening and the tension cut-off, Tresca, Drucker–Prager) point by
point: the elastic predictor, the in-plane spectral decomposition, the sorted return with
its principal Jacobian, the reconstruction and the consistent tangent of
:mod:`cmpm.materials.principal`.  The numpy code is the reference and defines every
step; the local Newton of a softening return stops per point here (the numpy one iterates
until every point has converged), so the two agree to the return tolerance, ~1e-12 of the
stress scale.

Model parameters travel as one float array ``prm`` (:data:`PARAMETERS` names the slots).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange  # type: ignore[import-not-found]

from ._types import FloatArray
from .materials.mohr_coulomb import CUTOFF_SETS

#: slots of the parameter vector: peak c, φ, ψ [rad]; residual c, φ, ψ and the κ where
#: softening starts and ends (softening = 1 when present); the tension cut-off σ_t
#: (cutoff = 1 when present); Drucker–Prager η, ξ, η̄
PARAMETERS = (
    "c", "phi", "psi", "c_r", "phi_r", "psi_r", "start", "end", "softening",
    "tension", "cutoff", "eta", "xi", "eta_b",
)  # fmt: skip
MOHR_COULOMB, DRUCKER_PRAGER = 0, 1
_SQ23 = np.sqrt(2.0 / 3.0)
_SQ2 = np.sqrt(2.0)
_ISQ2 = 1.0 / np.sqrt(2.0)
#: the active sets of the cut-off return: ``CUTOFF_SETS`` in order, then (3, 4, 5), padded
#: with -1 to three planes
_SETS = np.array([(*p, *(-1,) * (3 - len(p))) for p in (*CUTOFF_SETS, (3, 4, 5))],
                 dtype=np.int64)  # fmt: skip


# Scratch layout (allocated once per chunk of points, indexed by these slots so the
# inner loops create no array views): matrices W[slot] (4, 4), vectors V[slot] (4,)
_G, _N, _DG, _DN, _DNG, _DNDP, _A, _AW, _RHS, _JR, _JS = range(11)
_KK, _DK, _DSDK, _UNIT, _DEDK, _DGAM, _TR, _VALS, _SIG, _DEP, _RANK, _SR, _DR = range(13)


@njit(cache=True, error_model="numpy", inline="always")
def _strength(kappa: float, prm: FloatArray) -> tuple[float, float, float, float, float, float]:
    """(c, φ, ψ, dc/dκ, dφ/dκ, dψ/dκ) at κ (``Strength.at``)."""
    c, phi, psi = prm[0], prm[1], prm[2]
    if prm[8] == 0.0:
        return c, phi, psi, 0.0, 0.0, 0.0
    start, end = prm[6], prm[7]
    t = min(max((kappa - start) / (end - start), 0.0), 1.0)
    dc, dphi, dpsi = prm[3] - c, prm[4] - phi, prm[5] - psi
    vals = (c + t * dc, phi + t * dphi, psi + t * dpsi)
    if start < kappa < end:
        w = 1.0 / (end - start)
        return vals[0], vals[1], vals[2], dc * w, dphi * w, dpsi * w
    return vals[0], vals[1], vals[2], 0.0, 0.0, 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _set_plane(W: FloatArray, slot: int, i: int, j: int, sin_a: float) -> None:
    """Row i of W[slot]: the gradient of plane j (0: pair 1-3, 1: 2-3, 2: 1-2; 3-5: the
    cut-off σ_{j-3}) for an angle of sine sin_a (``_planes``)."""
    a, b = 1.0 + sin_a, -(1.0 - sin_a)
    W[slot, i, 0] = W[slot, i, 1] = W[slot, i, 2] = 0.0
    if j == 0:
        W[slot, i, 0], W[slot, i, 2] = a, b
    elif j == 1:
        W[slot, i, 1], W[slot, i, 2] = a, b
    elif j == 2:
        W[slot, i, 0], W[slot, i, 1] = a, b
    else:
        W[slot, i, j - 3] = 1.0


@njit(cache=True, error_model="numpy", inline="always")
def _set_dplane(W: FloatArray, slot: int, i: int, j: int, cos_a: float, rate: float) -> None:
    """Row i of W[slot]: d(gradient of plane j)/dκ, the angle (cosine cos_a) changing at
    ``rate`` (``_dplanes``)."""
    v = cos_a * rate
    W[slot, i, 0] = W[slot, i, 1] = W[slot, i, 2] = 0.0
    if j == 0:
        W[slot, i, 0], W[slot, i, 2] = v, v
    elif j == 1:
        W[slot, i, 1], W[slot, i, 2] = v, v
    elif j == 2:
        W[slot, i, 0], W[slot, i, 1] = v, v


@njit(cache=True, error_model="numpy", inline="always")
def _solve(W: FloatArray, a: int, b: int, n: int, nrhs: int) -> bool:
    """Solve W[a][:n, :n] X = W[b][:n, :nrhs] in place (X in W[b]) by Gaussian elimination
    with partial pivoting; False when a pivot vanishes (the return then fails)."""
    for col in range(n):
        piv = col
        for r in range(col + 1, n):
            if abs(W[a, r, col]) > abs(W[a, piv, col]):
                piv = r
        if W[a, piv, col] == 0.0 or not np.isfinite(W[a, piv, col]):
            return False
        if piv != col:
            for m in range(n):
                W[a, col, m], W[a, piv, m] = W[a, piv, m], W[a, col, m]
            for m in range(nrhs):
                W[b, col, m], W[b, piv, m] = W[b, piv, m], W[b, col, m]
        for r in range(col + 1, n):
            f = W[a, r, col] / W[a, col, col]
            for m in range(col, n):
                W[a, r, m] -= f * W[a, col, m]
            for m in range(nrhs):
                W[b, r, m] -= f * W[b, col, m]
    for col in range(n - 1, -1, -1):
        for m in range(nrhs):
            s = W[b, col, m]
            for q in range(col + 1, n):
                s -= W[a, col, q] * W[b, q, m]
            W[b, col, m] = s / W[a, col, col]
    return True


@njit(cache=True, error_model="numpy")
def _plane_return(
    W: FloatArray, V: FloatArray, kappa_n: float, Dp: FloatArray, prm: FloatArray,
    planes: np.ndarray, k: int, iterations: int, tol_rel: float,
) -> tuple[float, bool]:  # fmt: skip
    """One point's return of the sorted trial V[_RANK] to the intersection of
    ``planes[:k]`` (``_plane_return``): unknowns (Δγ_i, κ), residuals f_i = 0 and
    κ − κ_n − √(⅔)|dev Σ Δγ_i N_i| = 0, Newton.  Fills σ V[_SR], Δε_p V[_DR], Δγ V[_DGAM]
    and ∂σ/∂σ^tr W[_JR]; returns (κ, converged)."""
    kappa = kappa_n
    for i in range(k):
        V[_DGAM, i] = 0.0
    tmax = max(abs(V[_RANK, 0]), abs(V[_RANK, 1]), abs(V[_RANK, 2]))
    ok = polished = False
    for _ in range(iterations + 1):
        c, phi, psi, dc, dphi, dpsi = _strength(kappa, prm)
        if prm[8] == 0.0:  # constant strength: the trigonometry of the entry point
            sp, cp, ss, cs = prm[14], prm[15], prm[16], prm[17]
        else:
            sp, cp, ss, cs = np.sin(phi), np.cos(phi), np.sin(psi), np.cos(psi)
        kmax = 0.0
        for i in range(k):
            j = planes[i]
            _set_plane(W, _G, i, j, sp)
            _set_plane(W, _N, i, j, ss)
            _set_dplane(W, _DG, i, j, cp, dphi)
            _set_dplane(W, _DN, i, j, cs, dpsi)
            if j < 3:
                V[_KK, i] = 2.0 * c * cp
                V[_DK, i] = 2.0 * cp * dc - 2.0 * c * sp * dphi
            else:
                V[_KK, i] = prm[9]
                V[_DK, i] = 0.0
            kmax = max(kmax, abs(V[_KK, i]))
            for a in range(3):  # rows De N_i and De ∂N_i/∂κ (De symmetric)
                s1 = 0.0
                s2 = 0.0
                for b in range(3):
                    s1 += W[_N, i, b] * Dp[b, a]
                    s2 += W[_DN, i, b] * Dp[b, a]
                W[_DNG, i, a] = s1
                W[_DNDP, i, a] = s2
        for a in range(3):
            s_ = V[_RANK, a]
            e_ = 0.0
            d_ = 0.0
            de_ = 0.0
            for i in range(k):
                dg_i = V[_DGAM, i]
                s_ -= dg_i * W[_DNG, i, a]
                e_ += dg_i * W[_N, i, a]
                d_ -= dg_i * W[_DNDP, i, a]
                de_ += dg_i * W[_DN, i, a]
            V[_SR, a], V[_DR, a], V[_DSDK, a], V[_DEDK, a] = s_, e_, d_, de_
        mean = (V[_DR, 0] + V[_DR, 1] + V[_DR, 2]) / 3.0
        norm = 0.0
        for a in range(3):
            V[_UNIT, a] = V[_DR, a] - mean
            norm += V[_UNIT, a] ** 2
        norm = np.sqrt(norm)
        for a in range(3):
            V[_UNIT, a] = V[_UNIT, a] / norm if norm > 0 else 0.0
        scale = tmax + kmax + 1e-300
        ok = True
        for i in range(k):
            r = -V[_KK, i]
            for a in range(3):
                r += W[_G, i, a] * V[_SR, a]
            W[_RHS, i, 0] = -r
            ok = ok and abs(r) <= tol_rel * scale
        r = kappa - kappa_n - _SQ23 * norm
        W[_RHS, k, 0] = -r
        ok = ok and abs(r) <= tol_rel * (abs(kappa) + 1e-12)
        # the Jacobian ∂R/∂(Δγ, κ)
        for i in range(k):
            for m in range(k):
                s_ = 0.0
                for a in range(3):
                    s_ += W[_G, i, a] * W[_DNG, m, a]
                W[_A, i, m] = -s_
            s_ = -V[_DK, i]
            for a in range(3):
                s_ += W[_G, i, a] * V[_DSDK, a] + W[_DG, i, a] * V[_SR, a]
            W[_A, i, k] = s_
        for m in range(k):
            s_ = 0.0
            for a in range(3):
                s_ += V[_UNIT, a] * W[_N, m, a]
            W[_A, k, m] = -_SQ23 * s_
        s_ = 0.0
        for a in range(3):
            s_ += V[_UNIT, a] * V[_DEDK, a]
        W[_A, k, k] = 1.0 - _SQ23 * s_
        if ok and polished:
            break
        # one Newton step past the tolerance: the numpy reference keeps iterating while
        # any point of its batch has not converged, and the acceptance tests of the
        # active sets are tighter than the return tolerance
        polished = ok
        for i in range(k + 1):
            for m in range(k + 1):
                W[_AW, i, m] = W[_A, i, m]
        if not _solve(W, _AW, _RHS, k + 1, 1):
            return kappa, False
        for i in range(k):
            V[_DGAM, i] += W[_RHS, i, 0]
        kappa += W[_RHS, k, 0]
    if not ok:
        return kappa, False
    # the tangent by the implicit function theorem: dx/dσ^tr = −A⁻¹ ∂R/∂σ^tr
    for a in range(3):
        W[_RHS, k, a] = 0.0
        for i in range(k):
            W[_RHS, i, a] = -W[_G, i, a]
    if not _solve(W, _A, _RHS, k + 1, 3):
        return kappa, False
    for a in range(3):
        for b in range(3):
            v = 1.0 if a == b else 0.0
            for i in range(k):
                v -= W[_DNG, i, a] * W[_RHS, i, b]
            W[_JR, a, b] = v + V[_DSDK, a] * W[_RHS, k, b]
    return kappa, True


@njit(cache=True, error_model="numpy", inline="always")
def _main_plane(
    W: FloatArray, V: FloatArray, kappa_n: float, Dp: FloatArray, f: float, sp: float,
    ss: float,
) -> float:  # fmt: skip
    """The return of V[_RANK] to the main plane at constant strength (what the Newton of
    :func:`_plane_return` converges to in one step): Δγ = f / (a·Dp·n),
    σ = σ^tr − Δγ Dp n, ∂σ/∂σ^tr = I − (Dp n) aᵀ / (a·Dp·n) and
    κ = κ_n + √(⅔)|dev Δγ n|, with a, n the gradients of the yield and potential planes
    (angles of sine ``sp``, ``ss``).  Fills V[_SR], V[_DR], V[_DGAM], W[_JR]; returns κ."""
    a0, a2 = 1.0 + sp, -(1.0 - sp)
    n0, n2 = 1.0 + ss, -(1.0 - ss)
    for i in range(3):  # Dp n (symmetric Dp)
        V[_UNIT, i] = Dp[i, 0] * n0 + Dp[i, 2] * n2
    h = a0 * V[_UNIT, 0] + a2 * V[_UNIT, 2]
    dg = f / h
    V[_DGAM, 0] = dg
    for i in range(3):
        V[_SR, i] = V[_RANK, i] - dg * V[_UNIT, i]
        W[_JR, i, 0] = (1.0 if i == 0 else 0.0) - V[_UNIT, i] * a0 / h
        W[_JR, i, 1] = 1.0 if i == 1 else 0.0
        W[_JR, i, 2] = (1.0 if i == 2 else 0.0) - V[_UNIT, i] * a2 / h
    V[_DR, 0], V[_DR, 1], V[_DR, 2] = dg * n0, 0.0, dg * n2
    mean = (V[_DR, 0] + V[_DR, 2]) / 3.0
    norm = np.sqrt((V[_DR, 0] - mean) ** 2 + mean**2 + (V[_DR, 2] - mean) ** 2)
    return kappa_n + _SQ23 * norm


@njit(cache=True, error_model="numpy", inline="always")
def _reset(W: FloatArray, V: FloatArray) -> None:
    """σ = σ^tr, J = I, Δε_p = 0 (an elastic point)."""
    for a in range(3):
        V[_SR, a] = V[_RANK, a]
        V[_DR, a] = 0.0
        for b in range(3):
            W[_JR, a, b] = 1.0 if a == b else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _nan(V: FloatArray) -> None:
    """No return converged: NaN stresses, so that Newton cuts the step."""
    V[_SR, 0] = V[_SR, 1] = V[_SR, 2] = np.nan


@njit(cache=True, error_model="numpy", inline="always")
def _mc_return(
    W: FloatArray, V: FloatArray, kappa_n: float, Dp: FloatArray, Dinv: FloatArray, G: float,
    prm: FloatArray, planes: np.ndarray, iterations: int, tol_rel: float,
) -> tuple[float, bool]:  # fmt: skip
    """One point's sorted Mohr–Coulomb return of V[_RANK] (``mohr_coulomb_return`` without
    the cut-off): main plane, the edge it crossed, the apex.  Returns (κ, plastic)."""
    c, phi, _, _, _, _ = _strength(kappa_n, prm)
    t0, t1, t2 = V[_RANK, 0], V[_RANK, 1], V[_RANK, 2]
    tol = tol_rel * (max(max(abs(t0), abs(t1), abs(t2)), c) + 1e-300)
    _reset(W, V)
    sp = np.sin(phi)
    f_main = (1.0 + sp) * t0 - (1.0 - sp) * t2 - 2.0 * c * np.cos(phi)
    if not f_main > tol:
        return kappa_n, False
    planes[0] = 0
    if prm[8] == 0.0:  # constant strength: the main-plane return is linear, in closed form
        kappa = _main_plane(W, V, kappa_n, Dp, f_main, sp, prm[16])
    else:
        kappa, ok = _plane_return(W, V, kappa_n, Dp, prm, planes, 1, iterations, tol_rel)
        if not ok:
            _nan(V)
            return kappa, True
    if V[_SR, 0] - V[_SR, 1] >= -tol and V[_SR, 1] - V[_SR, 2] >= -tol:
        return kappa, True
    # an edge: the main plane with the plane the first return crossed
    planes[1] = 1 if V[_SR, 1] > V[_SR, 0] else 2
    kappa, ok = _plane_return(W, V, kappa_n, Dp, prm, planes, 2, iterations, tol_rel)
    if not ok:
        _nan(V)
        return kappa, True
    c_e, phi_e, _, _, _, _ = _strength(kappa, prm)
    p_apex = c_e / np.tan(phi_e) if phi_e > 0 else np.inf
    gt = tol / max(G, 1e-300)
    mean_sig = (V[_SR, 0] + V[_SR, 1] + V[_SR, 2]) / 3.0
    if V[_DGAM, 0] >= -gt and V[_DGAM, 1] >= -gt and mean_sig <= p_apex + tol:
        return kappa, True
    # the apex σ = c cot φ at κ = κ_n + √(⅔)|dev σ^tr| / 2G
    mean = (t0 + t1 + t2) / 3.0
    norm = np.sqrt((t0 - mean) ** 2 + (t1 - mean) ** 2 + (t2 - mean) ** 2)
    ka = kappa_n + _SQ23 * norm / (2.0 * G)
    c_a, phi_a, _, dc_a, dphi_a, _ = _strength(ka, prm)
    if not phi_a > 0:  # Tresca has no apex: its edges always hold
        _nan(V)
        return ka, True
    tan = np.tan(phi_a)
    p_apex = c_a / tan
    dp = dc_a / tan - c_a * dphi_a / np.sin(phi_a) ** 2
    for b in range(3):
        u = (V[_RANK, b] - mean) / norm if norm > 0 else 0.0
        for a in range(3):
            W[_JR, a, b] = dp * _SQ23 / (2.0 * G) * u
    for a in range(3):
        V[_SR, a] = p_apex
        s_ = 0.0
        for b in range(3):
            s_ += (V[_RANK, b] - p_apex) * Dinv[a, b]
        V[_DR, a] = s_
    return ka, True


@njit(cache=True, error_model="numpy", inline="always")
def _cutoff_return(
    W: FloatArray, V: FloatArray, kappa_n: float, Dp: FloatArray, G: float, prm: FloatArray,
    iterations: int, tol_rel: float,
) -> tuple[float, bool]:  # fmt: skip
    """One point's sorted Mohr–Coulomb return with the Rankine cut-off (``_cutoff_return``):
    the first active set of the fixed order that converges with its multipliers in the
    normal cone and an ordered, admissible stress."""
    ts = prm[9]
    c, phi, _, _, _, _ = _strength(kappa_n, prm)
    t0, t1, t2 = V[_RANK, 0], V[_RANK, 1], V[_RANK, 2]
    tol = tol_rel * (max(max(abs(t0), abs(t1), abs(t2)), max(c, abs(ts))) + 1e-300)
    _reset(W, V)
    sp = np.sin(phi)
    f_main = (1.0 + sp) * t0 - (1.0 - sp) * t2 - 2.0 * c * np.cos(phi)
    if not (f_main > tol or t0 > ts + tol):
        return kappa_n, False
    gt = tol / max(G, 1e-300)
    last = _SETS.shape[0] - 1
    for s in range(last + 1):
        k = 3 if _SETS[s, 2] >= 0 else (2 if _SETS[s, 1] >= 0 else 1)
        kap, ok = _plane_return(W, V, kappa_n, Dp, prm, _SETS[s], k, iterations, tol_rel)
        if not ok:
            continue
        if s == last:  # the last region: whatever is left
            return kap, True
        s0, s1, s2 = V[_SR, 0], V[_SR, 1], V[_SR, 2]
        cr, phr, psr, _, _, _ = _strength(kap, prm)
        f0 = (s0 - s2) + (s0 + s2) * np.sin(phr) - 2.0 * cr * np.cos(phr)
        good = f0 <= tol and s0 <= ts + tol and s0 - s1 >= -tol and s1 - s2 >= -tol
        if k == 3 and _SETS[s, 1] == 3 and _SETS[s, 2] == 4:  # σ1 = σ2 = σ_t on MC
            a0, a3, a4 = V[_DGAM, 0], V[_DGAM, 1], V[_DGAM, 2]
            good = good and a0 >= -gt and a4 >= -gt and a3 + a4 >= -gt
            good = good and a3 + (1.0 + np.sin(psr)) * a0 >= -gt
        else:
            for i in range(k):
                good = good and V[_DGAM, i] >= -gt
        if good:
            return kap, True
    _nan(V)  # no set converged and was admissible
    return kappa_n, True


@njit(cache=True, error_model="numpy", inline="always")
def _dp_return(W: FloatArray, V: FloatArray, K: float, G: float, prm: FloatArray,
               Dinv: FloatArray, tol_rel: float) -> bool:  # fmt: skip
    """One point's Drucker–Prager cone or apex return of V[_VALS] in slot order
    (``DruckerPrager.principal_return``) into V[_SIG], V[_DEP], W[_JS]; returns plastic."""
    eta, xi, eta_b, c = prm[11], prm[12], prm[13], prm[0]
    v0, v1, v2 = V[_VALS, 0], V[_VALS, 1], V[_VALS, 2]
    p = (v0 + v1 + v2) / 3.0
    q = np.sqrt(0.5 * ((v0 - p) ** 2 + (v1 - p) ** 2 + (v2 - p) ** 2))
    f = q + eta * p - xi * c
    scale = max(max(abs(v0), abs(v1), abs(v2)), c) + 1e-300
    for a in range(3):
        V[_SIG, a] = V[_VALS, a]
        V[_DEP, a] = 0.0
        for b in range(3):
            W[_JS, a, b] = 1.0 if a == b else 0.0
    if not f > tol_rel * scale:
        return False
    h = G + K * eta * eta_b
    dg = f / h
    if q - G * dg > tol_rel * scale:
        beta = 1.0 - G * dg / q
        for a in range(3):
            sa = V[_VALS, a] - p
            V[_SIG, a] = p - K * eta_b * dg + beta * sa
            V[_DEP, a] = dg * (sa / (2.0 * q) + eta_b / 3.0)
        for b in range(3):
            dq = (V[_VALS, b] - p) / (2.0 * q)
            ddg = (dq + eta / 3.0) / h
            dpb = 1.0 / 3.0 - K * eta_b * ddg
            dbeta = -G * (ddg * q - dg * dq) / (q * q)
            for a in range(3):
                dev = (1.0 if a == b else 0.0) - 1.0 / 3.0
                W[_JS, a, b] = dpb + beta * dev + (V[_VALS, a] - p) * dbeta
        return True
    p_apex = xi * c / eta
    for a in range(3):
        V[_SIG, a] = p_apex
        s_ = 0.0
        for b in range(3):
            W[_JS, a, b] = 0.0
            s_ += (V[_VALS, b] - p_apex) * Dinv[a, b]
        V[_DEP, a] = s_
    return True


@njit(cache=True)
def _load_parameters(prm: FloatArray, rows: FloatArray, p: int) -> None:
    """Row ``p`` of the parameters into ``prm`` (18,) with the trigonometry of constant
    strength in slots 14-17."""
    for i in range(14):
        prm[i] = rows[p, i]
    prm[14], prm[15] = np.sin(rows[p, 1]), np.cos(rows[p, 1])
    prm[16], prm[17] = np.sin(rows[p, 2]), np.cos(rows[p, 2])


@njit(cache=True, error_model="numpy", inline="always")
def _elastic(V: FloatArray, kappa: float, model: int, prm: FloatArray, tol_rel: float) -> bool:
    """Whether the trial V[_TR] is inside the surface, by the test each return opens
    with (the same values and tolerance), in scalars: an elastic point then skips the
    sorting and the scratch traffic of the return, ~4x faster.  False for NaN."""
    a, b, t = V[_TR, 0], V[_TR, 1], V[_TR, 3]
    mean, half = 0.5 * (a + b), 0.5 * (a - b)
    radius = np.sqrt(half * half + t * t)
    v0, v1, v2 = mean + radius, mean - radius, V[_TR, 2]  # v0 >= v1
    vmax = max(max(abs(v0), abs(v1)), abs(v2))
    if model == DRUCKER_PRAGER:
        c = prm[0]
        pm = (v0 + v1 + v2) / 3.0
        q = np.sqrt(0.5 * ((v0 - pm) ** 2 + (v1 - pm) ** 2 + (v2 - pm) ** 2))
        return q + prm[11] * pm - prm[12] * c <= tol_rel * (max(vmax, c) + 1e-300)
    if prm[8] == 0.0:  # constant strength: the trigonometry of the entry point
        c, sp, cp = prm[0], prm[14], prm[15]
    else:
        c, phi, _, _, _, _ = _strength(kappa, prm)
        sp, cp = np.sin(phi), np.cos(phi)
    hi, lo = max(v0, v2), min(v1, v2)
    f_main = (1.0 + sp) * hi - (1.0 - sp) * lo - 2.0 * c * cp
    if prm[10] == 0.0:
        return f_main <= tol_rel * (max(vmax, c) + 1e-300)
    ts = prm[9]
    tol = tol_rel * (max(vmax, max(c, abs(ts))) + 1e-300)
    return f_main <= tol and hi <= ts + tol


@njit(cache=True, error_model="numpy", inline="always")
def _main_plane_in_slots(
    W: FloatArray, V: FloatArray, order: np.ndarray, kappa_n: float, Dp: FloatArray,
    prm: FloatArray, tol_rel: float,
) -> tuple[bool, float]:  # fmt: skip
    """:func:`_mc_return` at constant strength without the cut-off when it ends on the main
    plane (most plastic points), in scalars and written straight in slot order (``order``
    the sorted slots): V[_SIG], V[_DEP], W[_JS] and (True, κ), the same values as the
    general path.  (False, κ_n) with nothing written when the trial is inside the surface
    or the return leaves the sextant (an edge): the general path then decides."""
    t0, t1, t2 = V[_RANK, 0], V[_RANK, 1], V[_RANK, 2]
    c, sp, cp, ss = prm[0], prm[14], prm[15], prm[16]
    tol = tol_rel * (max(max(abs(t0), abs(t1), abs(t2)), c) + 1e-300)
    f = (1.0 + sp) * t0 - (1.0 - sp) * t2 - 2.0 * c * cp
    if not f > tol:
        return False, kappa_n
    a0, a2 = 1.0 + sp, -(1.0 - sp)
    n0, n2 = 1.0 + ss, -(1.0 - ss)
    u0 = Dp[0, 0] * n0 + Dp[0, 2] * n2  # Dp n (symmetric Dp), as _main_plane
    u1 = Dp[1, 0] * n0 + Dp[1, 2] * n2
    u2 = Dp[2, 0] * n0 + Dp[2, 2] * n2
    h = a0 * u0 + a2 * u2
    dg = f / h
    s0, s1, s2 = t0 - dg * u0, t1 - dg * u1, t2 - dg * u2
    if not (s0 - s1 >= -tol and s1 - s2 >= -tol):
        return False, kappa_n
    e0, e2 = dg * n0, dg * n2
    mean = (e0 + e2) / 3.0
    kappa = kappa_n + _SQ23 * np.sqrt((e0 - mean) ** 2 + mean**2 + (e2 - mean) ** 2)
    o0, o1, o2 = order[0], order[1], order[2]
    V[_SIG, o0], V[_SIG, o1], V[_SIG, o2] = s0, s1, s2
    V[_DEP, o0], V[_DEP, o1], V[_DEP, o2] = e0, 0.0, e2
    # ∂σ/∂σ^tr = I − (Dp n) aᵀ / (a·Dp·n), a = (a0, 0, a2) in sorted order
    k0, k2 = a0 / h, a2 / h
    W[_JS, o0, o0], W[_JS, o0, o1], W[_JS, o0, o2] = 1.0 - u0 * k0, 0.0, -u0 * k2
    W[_JS, o1, o0], W[_JS, o1, o1], W[_JS, o1, o2] = -u1 * k0, 1.0, -u1 * k2
    W[_JS, o2, o0], W[_JS, o2, o1], W[_JS, o2, o2] = -u2 * k0, 0.0, 1.0 - u2 * k2
    return True, kappa


#: points per chunk of the parallel loop (scratch arrays are allocated once per chunk)
CHUNK = 512


@njit(parallel=True, cache=True, error_model="numpy")
def principal_update(
    stress: FloatArray,
    dstrain: FloatArray,
    eps_p: FloatArray,
    eps_q: FloatArray,
    De: FloatArray,
    K: float,
    G: float,
    model: int,
    prm_rows: FloatArray,
    iterations: int,
    tol_rel: float,
    equal_tol: float,
    out: FloatArray,
    ep: FloatArray,
    eq: FloatArray,
    D: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``_PrincipalReturn.update`` per point: (stress (n, 4), eps_p (n, 4), eps_q (n,),
    D_alg (n, 4, 4)), written into ``out``, ``ep``, ``eq``, ``D`` (allocated by the
    caller: numpy's huge pages, see :mod:`cmpm._compiled`); ``model`` is
    :data:`MOHR_COULOMB` (Tresca included) or :data:`DRUCKER_PRAGER`; ``prm_rows``
    (1, 14) the material's :data:`PARAMETERS` or (n, 14) each point's (its own
    friction)."""
    n = stress.shape[0]
    lam = K - 2.0 * G / 3.0
    Dp = np.full((3, 3), lam)
    for a in range(3):
        Dp[a, a] += 2.0 * G
    Dinv = np.linalg.inv(Dp)
    rows = prm_rows.shape[0]  # 1: one material's parameters; n: each point's own
    for ch in prange((n + CHUNK - 1) // CHUNK):
        W = np.zeros((11, 4, 4))
        V = np.zeros((13, 4))
        # the tangent's products in arrays of their own: no aliasing with the scratch W
        MQ, Mm = np.zeros((4, 4)), np.zeros((4, 4))
        idx = np.zeros((2, 3), dtype=np.int64)
        Ee = De.copy()  # a copy of its own: no aliasing with D, so kept in registers
        prm = np.zeros(18)  # the parameters and the trigonometry of constant strength
        _load_parameters(prm, prm_rows, 0)
        for p in range(ch * CHUNK, min(n, (ch + 1) * CHUNK)):
            if rows > 1:
                _load_parameters(prm, prm_rows, p)
            for i in range(4):
                s_ = stress[p, i]
                for j in range(4):
                    s_ += dstrain[p, j] * De[i, j]
                V[_TR, i] = s_
            if _elastic(V, eps_q[p], model, prm, tol_rel):  # most points: the predictor
                for i in range(4):
                    out[p, i] = V[_TR, i]
                    ep[p, i] = eps_p[p, i]
                    for j in range(4):
                        D[p, i, j] = De[i, j]
                eq[p] = eps_q[p]
                continue
            # in-plane spectral decomposition (``principal.decompose``)
            mean, half = 0.5 * (V[_TR, 0] + V[_TR, 1]), 0.5 * (V[_TR, 0] - V[_TR, 1])
            radius = np.sqrt(half * half + V[_TR, 3] * V[_TR, 3])
            # cos θ, sin θ of θ = ½ atan2(τ, half) from the double angle, without the
            # trigonometric calls that would dominate an elastic point
            # (each from the better-conditioned half-angle formula)
            c2 = half / radius if radius > 0 else 1.0
            s2 = V[_TR, 3] / radius if radius > 0 else 0.0
            if c2 >= 0.0:
                cs = np.sqrt(0.5 * (1.0 + c2))
                sn = 0.5 * s2 / cs
            else:
                sn = np.copysign(np.sqrt(0.5 * (1.0 - c2)), V[_TR, 3])
                cs = 0.5 * s2 / sn
            V[_VALS, 0], V[_VALS, 1], V[_VALS, 2] = mean + radius, mean - radius, V[_TR, 2]
            if model == DRUCKER_PRAGER:
                plastic = _dp_return(W, V, K, G, prm, Dinv, tol_rel)
                m = (V[_DEP, 0] + V[_DEP, 1] + V[_DEP, 2]) / 3.0
                dev2 = (V[_DEP, 0] - m) ** 2 + (V[_DEP, 1] - m) ** 2 + (V[_DEP, 2] - m) ** 2
                kappa = eps_q[p] + np.sqrt(2.0 / 3.0 * dev2)
            else:
                # sort descending, stable (``np.argsort(-vals, kind="stable")``)
                idx[1, 0], idx[1, 1], idx[1, 2] = 0, 1, 2
                for i in range(1, 3):
                    j = i
                    while j > 0 and V[_VALS, idx[1, j]] > V[_VALS, idx[1, j - 1]]:
                        idx[1, j], idx[1, j - 1] = idx[1, j - 1], idx[1, j]
                        j -= 1
                for a in range(3):
                    V[_RANK, a] = V[_VALS, idx[1, a]]
                # most plastic points of a constant strength: the main plane, in scalars
                fast, kappa = False, eps_q[p]
                if prm[10] == 0.0 and prm[8] == 0.0:
                    fast, kappa = _main_plane_in_slots(W, V, idx[1], eps_q[p], Dp, prm, tol_rel)
                if fast:
                    plastic = True
                elif prm[10] != 0.0:
                    kappa, plastic = _cutoff_return(W, V, eps_q[p], Dp, G, prm, iterations, tol_rel)
                else:
                    kappa, plastic = _mc_return(
                        W, V, eps_q[p], Dp, Dinv, G, prm, idx[0], iterations, tol_rel
                    )
                for a in range(0 if fast else 3):  # back to slot order
                    oa = idx[1, a]
                    V[_SIG, oa] = V[_SR, a]
                    V[_DEP, oa] = V[_DR, a]
                    for b in range(3):
                        W[_JS, oa, idx[1, b]] = W[_JR, a, b]
            # plastic strain: eps_p + the principal increment rotated back (engineering shear)
            d0, d1, d2 = V[_DEP, 0], V[_DEP, 1], V[_DEP, 2]
            ep[p, 0] = eps_p[p, 0] + cs * cs * d0 + sn * sn * d1
            ep[p, 1] = eps_p[p, 1] + sn * sn * d0 + cs * cs * d1
            ep[p, 2] = eps_p[p, 2] + d2
            ep[p, 3] = eps_p[p, 3] + 2.0 * cs * sn * (d0 - d1)
            eq[p] = kappa
            if not plastic:  # elastic points: exactly the predictor
                for i in range(4):
                    out[p, i] = V[_TR, i]
                    for j in range(4):
                        D[p, i, j] = De[i, j]
                continue
            s0, s1 = V[_SIG, 0], V[_SIG, 1]
            out[p, 0] = cs * cs * s0 + sn * sn * s1
            out[p, 1] = sn * sn * s0 + cs * cs * s1
            out[p, 2] = V[_SIG, 2]
            out[p, 3] = cs * sn * (s0 - s1)
            # the consistent tangent (``principal.tangent``): M = Qᵀ M' Q in Mandel components,
            # D = S M S⁻¹ De with S = diag(1, 1, 1, 1/√2); Q, the Mandel rotation, has rows
            # (cc, ss, 0, k), (ss, cc, 0, -k), (0, 0, 1, 0), (-k, k, 0, cc - ss), k = √2 cs sn,
            # and M' = diag(J, m33): the products are written out over Q's non-zeros
            v0, v1, v2 = V[_VALS, 0], V[_VALS, 1], V[_VALS, 2]
            gap = v0 - v1
            if abs(gap) <= equal_tol * max(max(abs(v0), abs(v1), abs(v2)), 1e-300):
                m33 = W[_JS, 0, 0] - W[_JS, 0, 1]
            else:
                m33 = (s0 - s1) / gap
            cc, ss = cs * cs, sn * sn
            k, dd = _SQ2 * cs * sn, cc - ss
            for a in range(3):  # M' Q, rows 0-2: J Q (Q's zeros skipped)
                j0, j1 = W[_JS, a, 0], W[_JS, a, 1]
                MQ[a, 0] = j0 * cc + j1 * ss
                MQ[a, 1] = j0 * ss + j1 * cc
                MQ[a, 2] = W[_JS, a, 2]
                MQ[a, 3] = k * (j0 - j1)
            MQ[3, 0], MQ[3, 1], MQ[3, 2], MQ[3, 3] = -k * m33, k * m33, 0.0, dd * m33
            for b in range(4):  # Qᵀ (M' Q), scaled S_a / S_b
                q0, q1, q2, q3 = MQ[0, b], MQ[1, b], MQ[2, b], MQ[3, b]
                r = _SQ2 if b == 3 else 1.0
                Mm[0, b] = (cc * q0 + ss * q1 - k * q3) * r
                Mm[1, b] = (ss * q0 + cc * q1 + k * q3) * r
                Mm[2, b] = q2 * r
                Mm[3, b] = (k * (q0 - q1) + dd * q3) * r * _ISQ2
            for a in range(4):
                m0, m1, m2, m3 = Mm[a, 0], Mm[a, 1], Mm[a, 2], Mm[a, 3]
                for b in range(4):
                    D[p, a, b] = m0 * Ee[0, b] + m1 * Ee[1, b] + m2 * Ee[2, b] + m3 * Ee[3, b]
    return out, ep, eq, D
