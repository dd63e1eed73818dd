"""Each analytic solution is checked on its own before it judges the solver."""

import numpy as np
import pytest

from cmpm import LameCylinder, LinearElastic
from cmpm.experiments.verification import lame_plane_field
from cmpm.problems.column import ColumnCase, exact_displacement, exact_stress


@pytest.mark.parametrize("kind", ["self_weight", "surcharge"])
@pytest.mark.parametrize("nu", [0.0, 0.3])
def test_column_solution_equilibrium_and_boundary_conditions(kind, nu):
    case = ColumnCase(kind=kind, nu=nu)
    Y = np.linspace(0.5, case.H - 0.5, 50)
    h = 1e-4
    dsyy = (exact_stress(case, Y + h)[:, 1] - exact_stress(case, Y - h)[:, 1]) / (2 * h)
    body = case.density * case.g if kind == "self_weight" else 0.0
    assert np.allclose(dsyy - body, 0.0, atol=1e-8)  # dσ_yy/dy − ρ g = 0 (gravity along −y)
    # Hooke: ε_yy = du/dY, σ = D ε with ε_xx = ε_zz = 0 (oedometric)
    eyy = (exact_displacement(case, Y + h) - exact_displacement(case, Y - h)) / (2 * h)
    eps = np.zeros((Y.size, 4))
    eps[:, 1] = eyy
    assert np.allclose(eps @ LinearElastic(case.E, nu).D.T, exact_stress(case, Y), atol=1e-7)
    assert exact_displacement(case, np.array([0.0]))[0] == 0.0  # fixed base
    if kind == "self_weight":
        assert exact_stress(case, np.array([case.H]))[0, 1] == pytest.approx(0.0)  # free top
    else:
        assert exact_stress(case, np.array([case.H]))[0, 1] == pytest.approx(-case.q)


def test_plane_strain_lame_field_equilibrium_and_hooke():
    lame = LameCylinder(0.5, 1.1, 2500.0, 0.35)
    rng = np.random.default_rng(3)
    x = np.column_stack([rng.uniform(0.6, 1.0, 40), rng.uniform(0.1, 0.5, 40)])
    h = 1e-5
    dx, dy = np.array([h, 0.0]), np.array([0.0, h])
    sx = (lame_plane_field(x + dx, lame, 0.02)[1] - lame_plane_field(x - dx, lame, 0.02)[1]) / (
        2 * h
    )
    sy = (lame_plane_field(x + dy, lame, 0.02)[1] - lame_plane_field(x - dy, lame, 0.02)[1]) / (
        2 * h
    )
    scale = np.abs(lame_plane_field(x, lame, 0.02)[1]).max()
    assert np.allclose(sx[:, 0] + sy[:, 3], 0.0, atol=1e-6 * scale)  # ∂σxx/∂x + ∂σxy/∂y
    assert np.allclose(sx[:, 3] + sy[:, 1], 0.0, atol=1e-6 * scale)  # ∂σxy/∂x + ∂σyy/∂y
    ux = (lame_plane_field(x + dx, lame, 0.02)[0] - lame_plane_field(x - dx, lame, 0.02)[0]) / (
        2 * h
    )
    uy = (lame_plane_field(x + dy, lame, 0.02)[0] - lame_plane_field(x - dy, lame, 0.02)[0]) / (
        2 * h
    )
    eps = np.column_stack([ux[:, 0], uy[:, 1], np.zeros(len(x)), uy[:, 0] + ux[:, 1]])
    sig = lame_plane_field(x, lame, 0.02)[1]
    assert np.allclose(eps @ LinearElastic(2500.0, 0.35).D.T, sig, atol=1e-6 * scale)
    # boundary values: u_r(ri) = δ, u(re) = 0 on the circles
    th = np.linspace(0.1, 1.4, 5)
    for r, ur in ((0.5, 0.02), (1.1, 0.0)):
        pts = np.column_stack([r * np.cos(th), r * np.sin(th)])
        u = lame_plane_field(pts, lame, 0.02)[0]
        assert np.allclose(np.hypot(u[:, 0], u[:, 1]), ur, atol=1e-14)
