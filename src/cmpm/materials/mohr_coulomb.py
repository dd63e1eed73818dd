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

from .._types import BoolArray, FloatArray
from ..errors import CmpmInputError, require_positive
from . import principal
from .base import MATERIALS
from .linear_elastic import LinearElastic

#: yield and ordering tolerance, relative to the stress scale of the point
TOLERANCE = 1e-12


def _flow(sin_a: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Gradients of the three planes (pairs 1-3, 2-3, 1-2) for an angle with sine sin_a."""
    a, b = 1.0 + sin_a, -(1.0 - sin_a)
    return np.array([a, 0.0, b]), np.array([0.0, a, b]), np.array([a, b, 0.0])


def mohr_coulomb_return(
    trial: FloatArray, K: float, G: float, c: float, phi: float, psi: float
) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray]:
    """Return sorted trial principal stresses (n, 3), σ1 >= σ2 >= σ3, to the surface.

    Returns
    -------
    sigma : (n, 3) returned principal stresses (sorted order).
    J : (n, 3, 3) ∂σ/∂σ^tr.
    deps_p : (n, 3) principal plastic strain increments.
    plastic : (n,) bool.
    """
    n = trial.shape[0]
    lam = K - 2.0 * G / 3.0
    Dp = lam * np.ones((3, 3)) + 2.0 * G * np.eye(3)
    gA, gB, gC = _flow(np.sin(phi))
    nA, nB, nC = _flow(np.sin(psi))
    k = 2.0 * c * np.cos(phi)
    scale = np.maximum(np.abs(trial).max(axis=1), c) + 1e-300
    tol = TOLERANCE * scale
    sigma = trial.copy()
    J = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    deps = np.zeros((n, 3))
    plastic = trial @ gA - k > tol
    todo = np.flatnonzero(plastic)
    # 1. the main plane
    dA = Dp @ nA
    dgam = (trial[todo] @ gA - k) / (gA @ dA)
    s = trial[todo] - dgam[:, None] * dA
    ok = (s[:, 0] - s[:, 1] >= -tol[todo]) & (s[:, 1] - s[:, 2] >= -tol[todo])
    i = todo[ok]
    sigma[i] = s[ok]
    J[i] = np.eye(3) - np.outer(dA, gA) / (gA @ dA)
    deps[i] = dgam[ok, None] * nA
    todo, s = todo[~ok], s[~ok]
    # 2. an edge: the main plane with the plane the first return crossed
    right = s[:, 1] > s[:, 0]  # σ2 overtook σ1: edge σ1 = σ2 (planes 1-3 and 2-3)
    p_apex = c / np.tan(phi) if phi > 0 else np.inf
    failed = []
    for sel, gX, nX in ((right, gB, nB), (~right, gC, nC)):
        idx = todo[sel]
        if idx.size == 0:
            continue
        G2 = np.stack([gA, gX])  # (2, 3) yield gradients
        D2 = np.stack([Dp @ nA, Dp @ nX], axis=1)  # (3, 2) De N
        A = G2 @ D2
        Ainv = np.linalg.inv(A)
        f = trial[idx] @ G2.T - k  # (m, 2)
        dg = f @ Ainv.T
        se = trial[idx] - dg @ D2.T
        good = np.all(dg >= -tol[idx, None] / max(G, 1e-300), axis=1)
        good &= se.mean(axis=1) <= p_apex + tol[idx]
        j = idx[good]
        sigma[j] = se[good]
        J[j] = np.eye(3) - D2 @ Ainv @ G2
        deps[j] = dg[good] @ np.stack([nA, nX])
        failed.append(idx[~good])
    # 3. the apex (Mohr–Coulomb): every stress beyond the edges returns to σ = c cot φ
    apex = np.concatenate(failed) if failed else np.zeros(0, dtype=np.intp)
    if apex.size:
        if not np.isfinite(p_apex):  # Tresca has no apex: the edges always hold
            raise AssertionError("Tresca edge return failed")  # pragma: no cover
        sigma[apex] = p_apex
        J[apex] = 0.0
        deps[apex] = (trial[apex] - p_apex) @ np.linalg.inv(Dp).T
    return sigma, J, deps, plastic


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

    def _strength(self) -> tuple[float, float, float]:
        """(c, φ, ψ) [kPa, rad, rad]."""
        raise NotImplementedError  # pragma: no cover

    def principal_return(
        self, vals: FloatArray, K: float, G: float
    ) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray]:
        """The return of trial principal stresses in slot order (n, 3): returned values,
        Jacobian (n, 3, 3), principal plastic strains, plastic mask (slot order)."""
        order = np.argsort(-vals, axis=1, kind="stable")
        ranked = np.take_along_axis(vals, order, axis=1)
        c, phi, psi = self._strength()
        sig_r, J_r, dep_r, plastic = mohr_coulomb_return(ranked, K, G, c, phi, psi)
        inv = np.argsort(order, axis=1)
        rows = np.arange(vals.shape[0])[:, None, None]
        J = np.empty_like(J_r)
        J[rows, order[:, :, None], order[:, None, :]] = J_r  # back to slot order
        sig = np.take_along_axis(sig_r, inv, axis=1)
        return sig, J, np.take_along_axis(dep_r, inv, axis=1), plastic

    def update(
        self, stress: FloatArray, dstrain: FloatArray, state: dict[str, FloatArray]
    ) -> tuple[FloatArray, dict[str, FloatArray], FloatArray]:
        """Elastic predictor and principal-space return; D_alg (n, 4, 4)."""
        lam, G = LinearElastic(self.E, self.nu).lame
        K = lam + 2.0 * G / 3.0
        De = self.elastic_tangent()
        n = stress.shape[0]
        eps_p = state.get("eps_p", np.zeros((n, 4)))
        eps_q = state.get("eps_q", np.zeros(n))
        trial = stress + dstrain @ De.T
        vals, cos, sin = principal.decompose(trial)
        sig_p, J, dep_p, plastic = self.principal_return(vals, K, G)
        new = principal.recompose(sig_p, cos, sin)
        D = np.broadcast_to(De, (n, 4, 4)).copy()
        if plastic.any():
            i = np.flatnonzero(plastic)
            D[i] = principal.tangent(J[i], sig_p[i], vals[i], cos[i], sin[i], De)
        new[~plastic] = trial[~plastic]  # elastic points: exactly the predictor
        dev = dep_p - dep_p.mean(axis=1, keepdims=True)
        deq = np.sqrt(2.0 / 3.0 * np.sum(dev**2, axis=1))
        return (
            new,
            {
                "eps_p": eps_p + principal.strain_from_principal(dep_p, cos, sin),
                "eps_q": eps_q + deq,
            },
            D,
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
    """Mohr–Coulomb perfect plasticity, non-associated.

    Parameters
    ----------
    E, nu : elastic constants [kPa], (−1 < ν < 0.5).
    c : cohesion [kPa] (>= 0).
    phi : friction angle [degrees] (0 < φ < 90).
    psi : dilatancy angle [degrees] (0 <= ψ <= φ).
    """

    c: float = 0.0
    phi: float = 30.0
    psi: float = 0.0
    name: str = "mohr_coulomb"
    linear: ClassVar[bool] = False

    def __post_init__(self) -> None:
        LinearElastic(self.E, self.nu)
        if isinstance(self.c, bool) or not (np.isfinite(float(self.c)) and float(self.c) >= 0):
            raise CmpmInputError("c", self.c, "must be a finite number >= 0 [kPa]")
        phi = _angle("phi", self.phi, 0.0, 90.0, "must be an angle 0 < phi < 90 [degrees]")
        if not 0.0 < phi < 90.0:
            raise CmpmInputError("phi", self.phi, "must be an angle 0 < phi < 90 [degrees]")
        _angle("psi", self.psi, 0.0, phi, f"must be an angle 0 <= psi <= phi = {phi:g} [degrees]")

    @property
    def symmetric_tangent(self) -> bool:
        """Associated flow (ψ = φ) gives a symmetric tangent."""
        return float(self.psi) == float(self.phi)

    def _strength(self) -> tuple[float, float, float]:
        return float(self.c), np.radians(float(self.phi)), np.radians(float(self.psi))


@MATERIALS.register("tresca")
@dataclass(frozen=True)
class Tresca(_PrincipalReturn):
    """Tresca perfect plasticity: σ1 − σ3 = 2 su, with the corner (edge) returns.

    Parameters
    ----------
    E, nu : elastic constants [kPa].
    su : undrained shear strength [kPa] (> 0).
    """

    su: float = 1.0
    name: str = "tresca"
    symmetric_tangent: ClassVar[bool] = True
    linear: ClassVar[bool] = False

    def __post_init__(self) -> None:
        LinearElastic(self.E, self.nu)
        require_positive("su", self.su)

    def _strength(self) -> tuple[float, float, float]:
        return float(self.su), 0.0, 0.0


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
    """

    c: float = 0.0
    phi: float = 30.0
    psi: float = 0.0
    match: str = "plane_strain"
    name: str = "drucker_prager"
    linear: ClassVar[bool] = False

    def __post_init__(self) -> None:
        MohrCoulomb(self.E, self.nu, self.c, self.phi, self.psi)  # the same parameter rules
        if self.match not in MATCHES:
            raise CmpmInputError("match", self.match, f"must be one of {', '.join(MATCHES)}")

    @property
    def symmetric_tangent(self) -> bool:
        """Associated flow (ψ = φ) gives a symmetric tangent."""
        return float(self.psi) == float(self.phi)

    def principal_return(
        self, vals: FloatArray, K: float, G: float
    ) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray]:
        """Cone or apex return of trial principal stresses (n, 3) in slot order."""
        n = vals.shape[0]
        eta, xi = dp_constants(np.radians(float(self.phi)), self.match)
        eta_b, _ = dp_constants(np.radians(float(self.psi)), self.match)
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
            qi, si, dg = q[i], s[i], dgam[i]
            beta = 1.0 - G * dg / qi
            sig[i] = (p[i] - K * eta_b * dg)[:, None] + beta[:, None] * si
            dq = si / (2.0 * qi[:, None])  # ∂√J2/∂σ_b
            ddg = (dq + eta / 3.0) / h
            dp = 1.0 / 3.0 - K * eta_b * ddg
            dbeta = -G * (ddg * qi[:, None] - dg[:, None] * dq) / (qi * qi)[:, None]
            dev = np.eye(3) - 1.0 / 3.0
            J[i] = dp[:, None, :] + beta[:, None, None] * dev + si[:, :, None] * dbeta[:, None, :]
            dep[i] = dg[:, None] * (si / (2.0 * qi[:, None]) + eta_b / 3.0)
        j = np.flatnonzero(apex)
        if j.size:
            p_apex = xi * c / eta
            sig[j] = p_apex
            J[j] = 0.0
            lam = K - 2.0 * G / 3.0
            Dp = lam * np.ones((3, 3)) + 2.0 * G * np.eye(3)
            dep[j] = (vals[j] - p_apex) @ np.linalg.inv(Dp).T
        return sig, J, dep, plastic
