"""The elastica of a cantilever under a dead tip load (Euler–Bernoulli, inextensible).

With s ∈ [0, L] the arc length from the clamp, θ(s) the rotation of the centre line and a
vertical tip force P (positive downwards), the bending moment M(s) = P (x_tip − x(s)) and
EI θ' = M give, in s̄ = s / L and α = P L² / EI,

    θ'' = −α cos θ,   θ(0) = 0,   θ'(1) = 0   (no moment at the free end),

and the tip displacements δ_y / L = ∫0^1 sin θ ds̄ (down), δ_x / L = 1 − ∫0^1 cos θ ds̄.
The boundary-value problem is solved by collocation (``scipy.integrate.solve_bvp``,
tolerance 1e-10) from the small-deflection line θ = α (s̄ − s̄²/2) as initial guess,
continued in α for large loads; the quadratures are part of the same system
(y' = sin θ, x' = cos θ), so one solve gives the tip.  Against the classical tables
(Bisshopp & Drucker 1945: α = 1 → δ_y/L = 0.3017, α = 10 → 0.8106) to 4 digits
(tests/verification/test_finite_benchmarks.py).

In plane strain the bending stiffness per unit width is EI = E/(1 − ν²) · h³/12; the
elastica ignores shear and axial strain (of relative order (h/L)²).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_bvp

from ..errors import CmpmInputError, require_positive


@dataclass(frozen=True)
class ElasticaTip:
    """Tip of the elastica: rotation [rad] and displacements over the length."""

    alpha: float
    rotation: float
    deflection: float  # δ_y / L, downwards
    shortening: float  # δ_x / L


def cantilever_tip(alpha: float) -> ElasticaTip:
    """The tip of a cantilever with load parameter α = P L² / EI > 0."""
    alpha = require_positive("alpha", alpha)
    s = np.linspace(0.0, 1.0, 201)
    # continuation in α from the small-deflection solution: large loads start near
    guess = None
    for a in np.geomspace(min(alpha, 0.5), alpha, max(2, int(np.ceil(np.log2(alpha / 0.5))) + 2)):
        if guess is None:
            th = a * (s - 0.5 * s * s)
            guess = np.vstack([th, a * (1.0 - s), np.cumsum(np.sin(th)) / s.size, s])
        sol = _solve(a, s, guess)
        guess = sol.sol(s)
    y = sol.sol(1.0)
    return ElasticaTip(float(alpha), float(y[0]), float(y[2]), float(1.0 - y[3]))


def _solve(alpha: float, s: np.ndarray, guess: np.ndarray):  # type: ignore[no-untyped-def]
    def rhs(_s: np.ndarray, y: np.ndarray) -> np.ndarray:
        th, k = y[0], y[1]
        return np.vstack([k, -alpha * np.cos(th), np.sin(th), np.cos(th)])

    def bc(ya: np.ndarray, yb: np.ndarray) -> np.ndarray:
        return np.array([ya[0], yb[1], ya[2], ya[3]])

    sol = solve_bvp(rhs, bc, s, guess, tol=1e-10, max_nodes=100000)
    if not sol.success:
        raise CmpmInputError("alpha", alpha, f"the elastica did not solve ({sol.message})")
    return sol
