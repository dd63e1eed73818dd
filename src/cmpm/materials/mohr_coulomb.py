"""Mohr–Coulomb and Tresca perfect plasticity, return maps in principal stress space.

With ordered principal stresses σ1 >= σ2 >= σ3 (tension positive) the yield function of
the main plane is

  f = (σ1 − σ3) + (σ1 + σ3) sin φ − 2 c cos φ,

non-associated flow with the potential of the dilatancy angle ψ (Tresca: φ = ψ = 0,
c = su, so σ1 − σ3 = 2 su).  The return (de Souza Neto, Perić & Owen 2008, §8.2) is tried
in the order: main plane; the edge where the main plane meets the plane of σ1 = σ2 (pair
2-3) or of σ2 = σ3 (pair 1-2), whichever the main-plane return violates; the apex
σ = c cot φ (Mohr–Coulomb only).  Each return is closed-form (perfect plasticity) and its
principal Jacobian gives the consistent tangent through :mod:`cmpm.materials.principal`.

State: ``eps_p`` (n, 4) plastic strain (engineering shear) and ``eps_q`` (n,) the equivalent
plastic shear strain ∫ √(⅔ ė_p : ė_p) (e_p the deviatoric plastic strain).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .. import kernels
from .._types import BoolArray, FloatArray
from ..errors import CmpmInputError, require_positive
from . import principal
from .base import FRICTION, MATERIALS, STRENGTH, plastic_state, with_point_strength
from .linear_elastic import LinearElastic
from .viscous import check_relaxation_time

#: yield and ordering tolerance, relative to the stress scale of the point
TOLERANCE = 1e-12


@dataclass(frozen=True)
class Strength:
    """c, φ, ψ as functions of the equivalent plastic shear strain κ.

    Constant (perfect plasticity) unless ``residual`` is given: then linear from the peak
    values at κ = ``start`` to the residual ones at κ = ``end``, constant outside.
    Angles in radians.  ``tension``: the tension cut-off σ_t (principal stresses <= σ_t,
    constant; None: no cut-off).  Perfect plasticity may give φ and ψ per point, (n,)
    arrays (a point's own friction); :meth:`take` then selects the points of a subset.
    """

    c: float
    phi: float | FloatArray
    psi: float | FloatArray
    residual: tuple[float, float, float] | None = None
    start: float = 0.0
    end: float = 1.0
    tension: float | None = None

    def with_friction(self, ratio: FloatArray) -> Strength:
        """Per-point angles (n,) with tan φ and tan ψ times ``ratio`` (n,) (a point's own
        friction; perfect plasticity without a cut-off only)."""
        r = np.asarray(ratio, dtype=float)
        phi, psi = np.arctan(r * np.tan(self.phi)), np.arctan(r * np.tan(self.psi))
        return Strength(self.c, phi, psi)

    def take(self, idx: np.ndarray) -> Strength:
        """The strength of the points ``idx`` of the ones this strength is for."""
        if np.ndim(self.phi) == 0 and np.ndim(self.psi) == 0:
            return self
        phi, psi = np.asarray(self.phi)[idx], np.asarray(self.psi)[idx]
        return Strength(self.c, phi, psi, self.residual, self.start, self.end, self.tension)

    def at(self, kappa: FloatArray) -> tuple[FloatArray, ...]:
        """(c, φ, ψ, dc/dκ, dφ/dκ, dψ/dκ), each (n,)."""
        if self.residual is None:
            n = kappa.size
            vals = [
                np.broadcast_to(np.asarray(v, float), (n,)) for v in (self.c, self.phi, self.psi)
            ]
            return (*vals, *np.zeros((3, n)))
        peak = np.array([self.c, self.phi, self.psi])
        res = np.asarray(self.residual)
        t = np.clip((kappa - self.start) / (self.end - self.start), 0.0, 1.0)
        vals = peak + t[:, None] * (res - peak)
        inside = (kappa > self.start) & (kappa < self.end)
        slope = np.where(inside[:, None], (res - peak) / (self.end - self.start), 0.0)
        return (*vals.T, *slope.T)


def _planes(sin_a: FloatArray) -> FloatArray:
    """Gradients (n, 3, 3) of the planes (pairs 1-3, 2-3, 1-2) for angles with sine sin_a:
    [:, k] is the gradient of plane k."""
    a, b = 1.0 + sin_a, -(1.0 - sin_a)
    z = np.zeros_like(sin_a)
    return np.stack(
        [np.stack([a, z, b], -1), np.stack([z, a, b], -1), np.stack([a, b, z], -1)], axis=1
    )


def _dplanes(angle: FloatArray) -> FloatArray:
    """d(plane gradients)/d(angle) (n, 3, 3)."""
    cz = np.cos(angle)
    z = np.zeros_like(cz)
    return np.stack(
        [np.stack([cz, z, cz], -1), np.stack([z, cz, cz], -1), np.stack([cz, cz, z], -1)], axis=1
    )


_SQ23 = np.sqrt(2.0 / 3.0)
#: local Newton iterations of a softening return
LOCAL_ITERATIONS = 50


def _surfaces(
    kappa: FloatArray, strength: Strength
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The six planes of the sorted return at κ: Mohr–Coulomb pairs 1-3, 2-3, 1-2 (0-2) and
    the tension cut-offs σ1, σ2, σ3 <= σ_t (3-5), f_i = g_i · σ − k_i.

    Returns g, N (m, 6, 3) yield gradients and flow directions (Rankine: associated),
    dg = ∂g/∂κ, dN = ∂N/∂κ (m, 6, 3), k (m, 6) and dk = ∂k/∂κ (m, 6).  Without a cut-off
    its planes have k = ∞ and are never active.
    """
    c, phi, psi, dc, dphi, dpsi = strength.at(kappa)
    m = kappa.size
    eye = np.broadcast_to(np.eye(3), (m, 3, 3))
    zero = np.zeros((m, 3, 3))
    g = np.concatenate([_planes(np.sin(phi)), eye], axis=1)
    N = np.concatenate([_planes(np.sin(psi)), eye], axis=1)
    dg = np.concatenate([_dplanes(phi) * dphi[:, None, None], zero], axis=1)
    dN = np.concatenate([_dplanes(psi) * dpsi[:, None, None], zero], axis=1)
    t = np.inf if strength.tension is None else strength.tension
    k = np.concatenate([np.repeat((2.0 * c * np.cos(phi))[:, None], 3, 1), np.full((m, 3), t)], 1)
    dk_mc = 2.0 * np.cos(phi) * dc - 2.0 * c * np.sin(phi) * dphi
    dk = np.concatenate([np.repeat(dk_mc[:, None], 3, 1), np.zeros((m, 3))], 1)
    return g, N, dg, dN, k, dk


def _plane_return(
    trial: FloatArray,
    kappa_n: FloatArray,
    Dp: FloatArray,
    strength: Strength,
    planes: tuple[int, ...],
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, BoolArray]:
    """Return to the intersection of ``planes`` (indices into :func:`_surfaces`) with
    κ-dependent strength: unknowns x = (Δγ_planes, κ), residuals f_i = 0 and
    κ − κ_n − √(⅔)|dev Σ Δγ_i N_i| = 0, solved by Newton per point.

    Returns σ (m, 3), J = dσ/dσ^tr (m, 3, 3), Δε_p (m, 3), κ (m,), Δγ (m, k), converged.
    """
    m, k = trial.shape[0], len(planes)
    pl = list(planes)
    kappa = kappa_n.copy()
    dgam = np.zeros((m, k))
    ok = np.zeros(m, dtype=bool)
    for _ in range(LOCAL_ITERATIONS):
        g_all, N_all, dg_all, dN_all, k_all, dk_all = _surfaces(kappa, strength)
        g, N, dg, dN = g_all[:, pl], N_all[:, pl], dg_all[:, pl], dN_all[:, pl]
        kk, dk = k_all[:, pl], dk_all[:, pl]
        DN = N @ Dp  # (m, k, 3): rows De N_i (De symmetric)
        sig = trial - np.einsum("pi,pij->pj", dgam, DN)
        e = np.einsum("pi,pij->pj", dgam, N)
        dev = e - e.mean(axis=1, keepdims=True)
        norm = np.linalg.norm(dev, axis=1)
        unit = np.where(norm[:, None] > 0, dev / np.where(norm > 0, norm, 1.0)[:, None], 0.0)
        R = np.empty((m, k + 1))
        R[:, :k] = np.einsum("pij,pj->pi", g, sig) - kk
        R[:, k] = kappa - kappa_n - _SQ23 * norm
        # Jacobian ∂R/∂(Δγ, κ)
        dsig_dk = -np.einsum("pi,pij->pj", dgam, dN @ Dp)  # (m, 3)
        A = np.zeros((m, k + 1, k + 1))
        A[:, :k, :k] = -np.einsum("pij,plj->pil", g, DN)
        A[:, :k, k] = np.einsum("pij,pj->pi", g, dsig_dk) + np.einsum("pij,pj->pi", dg, sig) - dk
        A[:, k, :k] = -_SQ23 * np.einsum("pj,pij->pi", unit, N)
        de_dk = np.einsum("pi,pij->pj", dgam, dN)
        A[:, k, k] = 1.0 - _SQ23 * np.einsum("pj,pj->p", unit, de_dk)
        scale = np.abs(trial).max(axis=1) + np.abs(kk).max(axis=1) + 1e-300
        ok = np.all(np.abs(R[:, :k]) <= TOLERANCE * scale[:, None], axis=1)
        ok &= np.abs(R[:, k]) <= TOLERANCE * (np.abs(kappa) + 1e-12)
        if ok.all():
            break
        step = np.linalg.solve(A, -R[:, :, None])[:, :, 0]
        dgam = dgam + step[:, :k]
        kappa = kappa + step[:, k]
    # the tangent by the implicit function theorem: dx/dσ^tr = −A⁻¹ ∂R/∂σ^tr
    Rs = np.zeros((m, k + 1, 3))
    Rs[:, :k] = g
    dx = -np.linalg.solve(A, Rs)  # (m, k+1, 3)
    J = (
        np.eye(3)
        - np.einsum("pij,pik->pjk", DN, dx[:, :k])
        + dsig_dk[:, :, None] * dx[:, k][:, None, :]
    )
    return sig, J, e, kappa, dgam, ok


#: active sets of the return with a tension cut-off, tried in this order (indices into
#: :func:`_surfaces`); a trial stress none of them accepts returns to σ1 = σ2 = σ3 = σ_t
CUTOFF_SETS = ((0,), (3,), (0, 1), (0, 2), (0, 3), (3, 4), (0, 2, 3), (0, 3, 4))


def _cutoff_return(
    trial: FloatArray, kappa_n: FloatArray, Dp: FloatArray, strength: Strength, G: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, BoolArray]:
    """:func:`mohr_coulomb_return` with the Rankine cut-off σ_i <= σ_t.

    Multi-surface return (Koiter): each active set of :data:`CUTOFF_SETS` is solved for the
    points no earlier set accepted; a set is accepted where its multipliers lie in the
    normal cone, the order σ1 >= σ2 >= σ3 holds and no plane is violated.  At σ1 = σ2 = σ_t
    on the Mohr–Coulomb plane (set 0, 3, 4) the planes 1-3 and 2-3 coincide, so the cone
    test uses the flow of the 2-3 plane, N_23 = N_13 + (1 + sin ψ)(e2 − e1).  σ_t is below
    the apex c cot φ (checked by the model), so the apex is never reached.
    """
    n = trial.shape[0]
    t = float(strength.tension)  # type: ignore[arg-type]
    c, phi, _, _, _, _ = strength.at(kappa_n)
    tol = TOLERANCE * (np.maximum(np.abs(trial).max(axis=1), np.maximum(c, abs(t))) + 1e-300)
    f_main = np.einsum("pj,pj->p", _planes(np.sin(phi))[:, 0], trial) - 2 * c * np.cos(phi)
    plastic = (f_main > tol) | (trial[:, 0] > t + tol)
    sigma = trial.copy()
    J = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    deps = np.zeros((n, 3))
    kappa = kappa_n.copy()
    rest = np.flatnonzero(plastic)
    for planes in (*CUTOFF_SETS, (3, 4, 5)):
        if rest.size == 0:
            break
        sig, Jr, e, kap, dg, ok = _plane_return(trial[rest], kappa_n[rest], Dp, strength, planes)
        if planes == (3, 4, 5):  # the last region: whatever is left
            good = ok
        else:
            tl = tol[rest]
            cr, phr, psr, _, _, _ = strength.at(kap)
            f0 = (sig[:, 0] - sig[:, 2]) + (sig[:, 0] + sig[:, 2]) * np.sin(phr)
            good = ok & (f0 - 2 * cr * np.cos(phr) <= tl) & (sig[:, 0] <= t + tl)
            good &= (sig[:, 0] - sig[:, 1] >= -tl) & (sig[:, 1] - sig[:, 2] >= -tl)
            gt = tl[:, None] / max(G, 1e-300)
            if planes == (0, 3, 4):
                s1 = 1.0 + np.sin(psr)
                a0, a3, a4 = dg.T
                good &= (a0 >= -gt[:, 0]) & (a4 >= -gt[:, 0]) & (a3 + a4 >= -gt[:, 0])
                good &= a3 + s1 * a0 >= -gt[:, 0]
            else:
                good &= np.all(dg >= -gt, axis=1)
        j = rest[good]
        sigma[j], J[j], deps[j], kappa[j] = sig[good], Jr[good], e[good], kap[good]
        rest = rest[~good]
    sigma[rest] = np.nan  # no set converged and was admissible: Newton cuts the step
    return sigma, J, deps, kappa, plastic


def mohr_coulomb_return(
    trial: FloatArray, kappa_n: FloatArray, K: float, G: float, strength: Strength
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, BoolArray]:
    """Return sorted trial principal stresses (n, 3), σ1 >= σ2 >= σ3, to the surface.

    Returns
    -------
    sigma : (n, 3) returned principal stresses (sorted order).
    J : (n, 3, 3) ∂σ/∂σ^tr.
    deps_p : (n, 3) principal plastic strain increments.
    kappa : (n,) equivalent plastic shear strain after the step.
    plastic : (n,) bool (NaN rows where a softening return did not converge).
    """
    n = trial.shape[0]
    lam = K - 2.0 * G / 3.0
    Dp = lam * np.ones((3, 3)) + 2.0 * G * np.eye(3)
    if strength.tension is not None:
        return _cutoff_return(trial, kappa_n, Dp, strength, G)
    c, phi, _, _, _, _ = strength.at(kappa_n)
    scale = np.maximum(np.abs(trial).max(axis=1), c) + 1e-300
    tol = TOLERANCE * scale
    sigma = trial.copy()
    J = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    deps = np.zeros((n, 3))
    kappa = kappa_n.copy()
    f_main = np.einsum("pj,pj->p", _planes(np.sin(phi))[:, 0], trial) - 2 * c * np.cos(phi)
    plastic = f_main > tol
    failed = np.zeros(n, dtype=bool)

    def accept(idx: np.ndarray, out: tuple[np.ndarray, ...], good: BoolArray) -> None:
        j = idx[good]
        sigma[j], J[j], deps[j], kappa[j] = out[0][good], out[1][good], out[2][good], out[3][good]

    # 1. the main plane
    todo = np.flatnonzero(plastic)
    out = _plane_return(trial[todo], kappa_n[todo], Dp, strength.take(todo), (0,))
    failed[todo[~out[5]]] = True
    s = out[0]
    good = (s[:, 0] - s[:, 1] >= -tol[todo]) & (s[:, 1] - s[:, 2] >= -tol[todo]) & out[5]
    accept(todo, out, good)
    keep = ~good & out[5]
    rest, s = todo[keep], s[keep]
    # 2. an edge: the main plane with the plane the first return crossed
    right = s[:, 1] > s[:, 0]  # σ2 overtook σ1: edge σ1 = σ2 (planes 1-3 and 2-3)
    apex_todo = []
    for sel, other in ((right, 1), (~right, 2)):
        idx = rest[sel]
        if idx.size == 0:
            continue
        out = _plane_return(trial[idx], kappa_n[idx], Dp, strength.take(idx), (0, other))
        failed[idx[~out[5]]] = True
        c_e, phi_e, _, _, _, _ = strength.take(idx).at(out[3])
        p_apex = np.where(phi_e > 0, c_e / np.tan(np.where(phi_e > 0, phi_e, 1.0)), np.inf)
        good = np.all(out[4] >= -tol[idx, None] / max(G, 1e-300), axis=1) & out[5]
        good &= out[0].mean(axis=1) <= p_apex + tol[idx]
        accept(idx, out, good)
        apex_todo.append(idx[~good & out[5]])
    # 3. the apex: σ = c cot φ at κ = κ_n + √(⅔)|dev σ^tr| / 2G (the plastic strain beyond the
    # apex is De⁻¹(σ^tr − σ), whose deviator is dev σ^tr / 2G)
    apex = np.concatenate(apex_todo) if apex_todo else np.zeros(0, dtype=np.intp)
    if apex.size:
        s_dev = trial[apex] - trial[apex].mean(axis=1, keepdims=True)
        norm = np.linalg.norm(s_dev, axis=1)
        ka = kappa_n[apex] + _SQ23 * norm / (2.0 * G)
        c_a, phi_a, _, dc_a, dphi_a, _ = strength.take(apex).at(ka)
        if np.any(phi_a <= 0):  # Tresca has no apex: its edges always hold
            failed[apex[phi_a <= 0]] = True
        tan = np.tan(np.where(phi_a > 0, phi_a, 1.0))
        p_apex = c_a / tan
        dp = dc_a / tan - c_a * dphi_a / np.sin(np.where(phi_a > 0, phi_a, 1.0)) ** 2
        unit = s_dev / np.where(norm > 0, norm, 1.0)[:, None]
        sigma[apex] = p_apex[:, None]
        J[apex] = (
            np.ones(3)[None, :, None] * (dp * _SQ23 / (2.0 * G))[:, None, None] * unit[:, None, :]
        )
        deps[apex] = (trial[apex] - p_apex[:, None]) @ np.linalg.inv(Dp).T
        kappa[apex] = ka
    sigma[failed] = np.nan  # a return that did not converge: Newton cuts the step
    return sigma, J, deps, kappa, plastic


@dataclass(frozen=True)
class _PrincipalReturn:
    """Shared update of the principal-space models: elastic predictor, sorted return,
    reconstruction, consistent tangent, plastic strains."""

    E: float
    nu: float

    def elastic_tangent(self) -> FloatArray:
        """The (4, 4) elastic matrix."""
        return LinearElastic(self.E, self.nu).D

    def initial_state(self, n: int) -> dict[str, FloatArray]:
        """Zero plastic strain."""
        return {"eps_p": np.zeros((n, 4)), "eps_q": np.zeros(n)}

    def strength(self) -> Strength:
        """c, φ, ψ (and their softening) of the model."""
        raise NotImplementedError  # pragma: no cover

    def principal_return(
        self, vals: FloatArray, kappa_n: FloatArray, K: float, G: float,
        friction: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, BoolArray]:  # fmt: skip
        """The return of trial principal stresses in slot order (n, 3): returned values,
        Jacobian (n, 3, 3), principal plastic strains, κ after the step, plastic mask.
        ``friction``: the points' tan φ (and tan ψ) / the material's, (n,) or None."""
        order = np.argsort(-vals, axis=1, kind="stable")
        ranked = np.take_along_axis(vals, order, axis=1)
        strength = self.strength()
        if friction is not None:
            strength = strength.with_friction(friction)
        sig_r, J_r, dep_r, kappa, plastic = mohr_coulomb_return(ranked, kappa_n, K, G, strength)
        inv = np.argsort(order, axis=1)
        rows = np.arange(vals.shape[0])[:, None, None]
        J = np.empty_like(J_r)
        J[rows, order[:, :, None], order[:, None, :]] = J_r  # back to slot order
        sig = np.take_along_axis(sig_r, inv, axis=1)
        return sig, J, np.take_along_axis(dep_r, inv, axis=1), kappa, plastic

    def kernel_parameters(self) -> tuple[int, FloatArray]:
        """The model code and parameter vector of the compiled update
        (:data:`cmpm._compiled_plastic.PARAMETERS`): Mohr–Coulomb form by default."""
        st = self.strength()
        res = st.residual or (st.c, st.phi, st.psi)
        t = st.tension
        prm = [st.c, st.phi, st.psi, *res, st.start, st.end, float(st.residual is not None),
               np.inf if t is None else t, float(t is not None), 0.0, 0.0, 0.0]  # fmt: skip
        return 0, np.array(prm, dtype=float)

    def point_parameters(self, prm: FloatArray, friction: FloatArray) -> FloatArray:
        """The compiled update's parameters per point (n, 14) for the points' own friction:
        φ and ψ (peak and residual slots) with tan φ, tan ψ times ``friction`` (n,)."""
        out = np.tile(prm, (friction.size, 1))
        r = np.asarray(friction, dtype=float)
        out[:, 1] = out[:, 4] = np.arctan(r * np.tan(prm[1]))
        out[:, 2] = out[:, 5] = np.arctan(r * np.tan(prm[2]))
        return out

    #: a point's own strength (``state["strength"]``, a random field) scales c or su
    point_strength: ClassVar[bool] = True
    #: a point's own friction (``state["friction"]``, a random field of tan φ) scales tan φ
    #: and tan ψ (Mohr–Coulomb and Drucker–Prager)
    point_friction: ClassVar[bool] = False

    def _friction(self, state: dict[str, FloatArray]) -> FloatArray | None:
        """The points' friction ratios, None when the model has none or all are 1;
        refused with softening or a tension cut-off (their strains and σ_t do not scale)."""
        fr = state.get(FRICTION)
        if not self.point_friction or fr is None or np.all(fr == 1.0):
            return None
        if getattr(self, "softening", None) is not None:
            raise CmpmInputError("friction", "random field", "cannot scale a softening material")
        if getattr(self, "tension_cutoff", None) is not None:
            raise CmpmInputError(
                "friction", "random field", "cannot vary the friction of a material with a "
                "tension cut-off (its apex would move past the cut-off)",
            )  # fmt: skip
        return np.asarray(fr, dtype=float)

    def update(
        self, stress: FloatArray, dstrain: FloatArray, state: dict[str, FloatArray]
    ) -> tuple[FloatArray, dict[str, FloatArray], FloatArray]:
        """Elastic predictor and principal-space return; D_alg (n, 4, 4).  With
        ``state["strength"]`` the points' c (su) is that multiple of the material's
        (:func:`~cmpm.materials.base.with_point_strength`)."""
        if STRENGTH in state:
            if getattr(self, "softening", None) is not None and np.any(state[STRENGTH] != 1):
                raise CmpmInputError(
                    "strength", "random field", "cannot scale a softening material (its "
                    "softening strains do not scale with the strength)",
                )  # fmt: skip
            return with_point_strength(self._update, self.elastic_tangent(), stress, dstrain,
                                       state)  # fmt: skip
        return self._update(stress, dstrain, state)

    def _update(
        self, stress: FloatArray, dstrain: FloatArray, state: dict[str, FloatArray]
    ) -> tuple[FloatArray, dict[str, FloatArray], FloatArray]:
        n = stress.shape[0]
        eps_p, eps_q = plastic_state(state, n)
        friction = self._friction(state)
        nb = kernels.compiled()
        if nb is not None:
            el = LinearElastic(self.E, self.nu)
            lam, G = el.lame
            model, prm1 = self.kernel_parameters()
            prm = prm1[None, :] if friction is None else self.point_parameters(prm1, friction)
            new, ep, eq, D = nb.principal_update(
                np.ascontiguousarray(stress, dtype=float),
                np.ascontiguousarray(dstrain, dtype=float),
                np.ascontiguousarray(eps_p, dtype=float),
                np.ascontiguousarray(eps_q, dtype=float), el.D, lam + 2.0 * G / 3.0, G,
                model, prm, LOCAL_ITERATIONS, TOLERANCE, principal.EQUAL_TOLERANCE,
                np.empty((n, 4)), np.empty((n, 4)), np.empty(n), np.empty((n, 4, 4)),
            )  # fmt: skip
            return new, {"eps_p": ep, "eps_q": eq}, D
        K, G, De, trial = LinearElastic(self.E, self.nu).predictor(stress, dstrain)
        vals, cos, sin = principal.decompose(trial)
        sig_p, J, dep_p, kappa, plastic = self.principal_return(vals, eps_q, K, G, friction)
        new = principal.recompose(sig_p, cos, sin)
        D = np.broadcast_to(De, (n, 4, 4)).copy()
        if plastic.any():
            i = np.flatnonzero(plastic)
            D[i] = principal.tangent(J[i], sig_p[i], vals[i], cos[i], sin[i], De)
        new[~plastic] = trial[~plastic]  # elastic points: exactly the predictor
        return (
            new,
            {"eps_p": eps_p + principal.strain_from_principal(dep_p, cos, sin), "eps_q": kappa},
            D,
        )


def _number(name: str, value: float, lo: float, hi: float, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if isinstance(value, bool) or not (lo <= v <= hi) or not np.isfinite(v):
        raise CmpmInputError(name, value, what)
    return v


@dataclass(frozen=True)
class Softening:
    """Residual strength of a softening Mohr–Coulomb soil.

    c, φ, ψ fall linearly with the equivalent plastic shear strain κ from their peak values
    at κ = ``start`` to these residual values at κ = ``end`` (constant outside).

    Attributes
    ----------
    c : residual cohesion [kPa] (0 <= c_r <= c).
    phi, psi : residual angles [degrees] (0 < φ_r <= φ; 0 <= ψ_r <= min(ψ, φ_r)).
    start, end : κ where softening starts and ends (0 <= start < end).
    """

    c: float
    phi: float
    psi: float
    start: float
    end: float

    def check(self, c: float, phi: float, psi: float) -> None:
        """Refuse a residual strength above the peak and strains out of order."""
        _number("softening.c", self.c, 0.0, c, f"must be in [0, c = {c:g}] (residual <= peak)")
        phi_r = _angle(
            "softening.phi", self.phi, 0.0, phi, f"must be in (0, phi = {phi:g}] [degrees]"
        )
        if phi_r <= 0:
            raise CmpmInputError("softening.phi", self.phi, f"must be in (0, phi = {phi:g}]")
        _angle(
            "softening.psi", self.psi, 0.0, min(psi, phi_r),
            f"must be in [0, min(psi, residual phi) = {min(psi, phi_r):g}] [degrees]",
        )  # fmt: skip
        start = _number("softening.start", self.start, 0.0, np.inf, "must be a number >= 0")
        _number("softening.end", self.end, start, np.inf, f"must be greater than start = {start:g}")
        if not float(self.end) > start:
            raise CmpmInputError(
                "softening.end", self.end, f"must be greater than start = {start:g}"
            )


def _angle(name: str, value: float, lo: float, hi: float, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if isinstance(value, bool) or not (lo <= v <= hi):
        raise CmpmInputError(name, value, what)
    return v


@MATERIALS.register("mohr_coulomb")
@dataclass(frozen=True)
class MohrCoulomb(_PrincipalReturn):
    """Mohr–Coulomb plasticity, non-associated, with optional linear strain softening.

    Parameters
    ----------
    E, nu : elastic constants [kPa], (−1 < ν < 0.5).
    c : cohesion [kPa] (>= 0).
    phi : friction angle [degrees] (0 < φ < 90).
    psi : dilatancy angle [degrees] (0 <= ψ <= φ).
    softening : :class:`Softening` (or a dict of its fields): c, φ, ψ fall linearly from
        these peak values to the residual ones between two equivalent plastic shear
        strains.  Without it, perfect plasticity.
    tension_cutoff : σ_t [kPa], the largest principal stress (Rankine planes σ_i <= σ_t,
        associated flow, no softening), 0 <= σ_t < c cot φ at peak and residual strength
        (at or above the apex it would never act).  None: no cut-off.
    relaxation_time : τ [s] of the viscoplastic regularisation
        (:mod:`cmpm.materials.viscous`); None: rate-independent.
    """

    c: float = 0.0
    phi: float = 30.0
    psi: float = 0.0
    softening: Softening | None = None
    tension_cutoff: float | None = None
    name: str = "mohr_coulomb"
    relaxation_time: float | None = None
    linear: ClassVar[bool] = False
    point_friction: ClassVar[bool] = True

    def __post_init__(self) -> None:
        LinearElastic(self.E, self.nu)
        c = _number("c", self.c, 0.0, np.inf, "must be a finite number >= 0 [kPa]")
        check_relaxation_time(self.relaxation_time)
        phi = _angle("phi", self.phi, 0.0, 90.0, "must be an angle 0 < phi < 90 [degrees]")
        if not 0.0 < phi < 90.0:
            raise CmpmInputError("phi", self.phi, "must be an angle 0 < phi < 90 [degrees]")
        psi = _angle(
            "psi", self.psi, 0.0, phi, f"must be an angle 0 <= psi <= phi = {phi:g} [degrees]"
        )
        if isinstance(self.softening, dict):
            try:
                object.__setattr__(self, "softening", Softening(**self.softening))
            except TypeError as exc:
                raise CmpmInputError("softening", self.softening, str(exc)) from None
        if self.softening is not None:
            self.softening.check(c, phi, psi)
        if self.tension_cutoff is not None:
            apex = self._lowest_apex()
            what = (
                f"must be a number in [0, {apex:g}): below the lowest apex c cot phi, "
                "where a cut-off would never act"
            )
            t = _number("tension_cutoff", self.tension_cutoff, 0.0, np.inf, what)
            if not t < apex:
                raise CmpmInputError("tension_cutoff", self.tension_cutoff, what)

    def _lowest_apex(self) -> float:
        """min over κ of c(κ) cot φ(κ) (sampled along the softening branch; c and φ are
        linear in κ there, their product need not be monotone)."""
        st = self.strength()
        kappa = np.linspace(st.start, st.end, 201) if st.residual else np.zeros(1)
        c, phi, *_ = st.at(kappa)
        return float(np.min(c / np.tan(phi)))

    @property
    def symmetric_tangent(self) -> bool:
        """Associated flow (ψ = φ) without softening gives a symmetric tangent (the
        cut-off's Rankine planes are associated)."""
        return float(self.psi) == float(self.phi) and self.softening is None

    def strength(self) -> Strength:
        """Peak c, φ, ψ (radians) and their softening."""
        peak = (float(self.c), np.radians(float(self.phi)), np.radians(float(self.psi)))
        t = None if self.tension_cutoff is None else float(self.tension_cutoff)
        s = self.softening
        if s is None:
            return Strength(*peak, tension=t)
        residual = (float(s.c), np.radians(float(s.phi)), np.radians(float(s.psi)))
        return Strength(*peak, residual=residual, start=float(s.start), end=float(s.end), tension=t)


@MATERIALS.register("tresca")
@dataclass(frozen=True)
class Tresca(_PrincipalReturn):
    """Tresca perfect plasticity: σ1 − σ3 = 2 su, with the corner (edge) returns.

    Parameters
    ----------
    E, nu : elastic constants [kPa].
    su : undrained shear strength [kPa] (> 0).
    relaxation_time : τ [s] of the viscoplastic regularisation
        (:mod:`cmpm.materials.viscous`); None: rate-independent.
    """

    su: float = 1.0
    name: str = "tresca"
    relaxation_time: float | None = None
    symmetric_tangent: ClassVar[bool] = True
    linear: ClassVar[bool] = False

    def __post_init__(self) -> None:
        LinearElastic(self.E, self.nu)
        require_positive("su", self.su)
        check_relaxation_time(self.relaxation_time)

    def strength(self) -> Strength:
        """c = su, φ = ψ = 0."""
        return Strength(float(self.su), 0.0, 0.0)


#: Drucker–Prager cones matched to Mohr–Coulomb (de Souza Neto et al. 2008, §6.4.2)
MATCHES = ("plane_strain", "outer", "inner")


def dp_constants(angle: float, match: str) -> tuple[float, float]:
    """(η, ξ) of f = √J2 + η p − ξ c for a friction (or dilatancy) angle [rad].

    ``outer``: the cone through the triaxial-compression corners of Mohr–Coulomb; ``inner``:
    through the triaxial-extension corners; ``plane_strain``: the same collapse load in
    plane strain with associated flow.
    """
    s, t = np.sin(angle), np.tan(angle)
    if match == "plane_strain":
        d = np.sqrt(9.0 + 12.0 * t * t)
        return 3.0 * t / d, 3.0 / d
    d = np.sqrt(3.0) * (3.0 - s if match == "outer" else 3.0 + s)
    return 6.0 * s / d, 6.0 * np.cos(angle) / d


@MATERIALS.register("drucker_prager")
@dataclass(frozen=True)
class DruckerPrager(_PrincipalReturn):
    """Drucker–Prager perfect plasticity, non-associated, matched to Mohr–Coulomb.

    f = √J2 + η p − ξ c (p = tr σ / 3, tension positive), potential √J2 + η̄ p with η̄ from
    ψ.  Return to the cone: Δγ = f^tr / (G + K η η̄), √J2 = √J2^tr − G Δγ,
    p = p^tr − K η̄ Δγ; where √J2 would become negative, the apex p = ξ c / η (de Souza
    Neto et al. 2008, box 8.9).

    Parameters
    ----------
    E, nu : elastic constants.
    c, phi, psi : cohesion [kPa] and angles [degrees] as for Mohr–Coulomb.
    match : ``plane_strain`` | ``outer`` | ``inner``.
    relaxation_time : τ [s] of the viscoplastic regularisation
        (:mod:`cmpm.materials.viscous`); None: rate-independent.
    """

    c: float = 0.0
    phi: float = 30.0
    psi: float = 0.0
    match: str = "plane_strain"
    name: str = "drucker_prager"
    relaxation_time: float | None = None
    linear: ClassVar[bool] = False
    point_friction: ClassVar[bool] = True

    def __post_init__(self) -> None:
        MohrCoulomb(self.E, self.nu, self.c, self.phi, self.psi)  # the same parameter rules
        check_relaxation_time(self.relaxation_time)
        if self.match not in MATCHES:
            raise CmpmInputError("match", self.match, f"must be one of {', '.join(MATCHES)}")

    @property
    def symmetric_tangent(self) -> bool:
        """Associated flow (ψ = φ) gives a symmetric tangent."""
        return float(self.psi) == float(self.phi)

    def kernel_parameters(self) -> tuple[int, FloatArray]:
        """Model code 1 and c, η, ξ, η̄ of the compiled update."""
        eta, xi = dp_constants(np.radians(float(self.phi)), self.match)
        eta_b, _ = dp_constants(np.radians(float(self.psi)), self.match)
        prm = np.zeros(14)
        prm[0], prm[11], prm[12], prm[13] = float(self.c), eta, xi, eta_b
        return 1, prm

    def cone(self, friction: FloatArray | None, n: int) -> tuple[FloatArray, ...]:
        """η, ξ, η̄ per point (n,) for the points' friction ratios (None: the material's)."""
        phi, psi = np.radians(float(self.phi)), np.radians(float(self.psi))
        if friction is not None:
            phi, psi = np.arctan(friction * np.tan(phi)), np.arctan(friction * np.tan(psi))
        eta, xi = dp_constants(phi, self.match)
        eta_b, _ = dp_constants(psi, self.match)
        return tuple(np.broadcast_to(np.asarray(v, float), (n,)) for v in (eta, xi, eta_b))

    def point_parameters(self, prm: FloatArray, friction: FloatArray) -> FloatArray:
        """The compiled update's parameters per point (n, 14): η, ξ, η̄ of each point's
        friction."""
        out = np.tile(prm, (friction.size, 1))
        out[:, 11], out[:, 12], out[:, 13] = self.cone(friction, friction.size)
        return out

    def principal_return(
        self, vals: FloatArray, kappa_n: FloatArray, K: float, G: float,
        friction: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, BoolArray]:  # fmt: skip
        """Cone or apex return of trial principal stresses (n, 3) in slot order."""
        n = vals.shape[0]
        eta, xi, eta_b = self.cone(friction, n)
        c = float(self.c)
        p = vals.mean(axis=1)
        s = vals - p[:, None]
        q = np.sqrt(0.5 * np.sum(s * s, axis=1))  # √J2
        f = q + eta * p - xi * c
        scale = np.maximum(np.abs(vals).max(axis=1), c) + 1e-300
        plastic = f > TOLERANCE * scale
        sig, J, dep = vals.copy(), np.broadcast_to(np.eye(3), (n, 3, 3)).copy(), np.zeros((n, 3))
        h = G + K * eta * eta_b
        dgam = np.where(plastic, f, 0.0) / h
        cone = plastic & (q - G * dgam > TOLERANCE * scale)
        apex = plastic & ~cone
        i = np.flatnonzero(cone)
        if i.size:
            qi, si, dg, eb = q[i], s[i], dgam[i], eta_b[i, None]
            beta = 1.0 - G * dg / qi
            sig[i] = (p[i] - K * eta_b[i] * dg)[:, None] + beta[:, None] * si
            dq = si / (2.0 * qi[:, None])  # ∂√J2/∂σ_b
            ddg = (dq + eta[i, None] / 3.0) / h[i, None]
            dp = 1.0 / 3.0 - K * eb * ddg
            dbeta = -G * (ddg * qi[:, None] - dg[:, None] * dq) / (qi * qi)[:, None]
            dev = np.eye(3) - 1.0 / 3.0
            J[i] = dp[:, None, :] + beta[:, None, None] * dev + si[:, :, None] * dbeta[:, None, :]
            dep[i] = dg[:, None] * (si / (2.0 * qi[:, None]) + eb / 3.0)
        j = np.flatnonzero(apex)
        if j.size:
            p_apex = (xi[j] * c / eta[j])[:, None]
            sig[j] = p_apex
            J[j] = 0.0
            lam = K - 2.0 * G / 3.0
            Dp = lam * np.ones((3, 3)) + 2.0 * G * np.eye(3)
            dep[j] = (vals[j] - p_apex) @ np.linalg.inv(Dp).T
        dev = dep - dep.mean(axis=1, keepdims=True)
        return sig, J, dep, kappa_n + np.sqrt(2.0 / 3.0 * np.sum(dev**2, axis=1)), plastic
