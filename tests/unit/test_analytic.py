import numpy as np
import pytest

from cmpm import LameCylinder


def test_reference_table_of_the_spec():
    c = LameCylinder(0.5, 1.1, 2500.0, 0.35)
    A, B = c.constants_displacement(0.02)
    assert pytest.approx(-1.041667e-2, rel=1e-6) == A
    assert pytest.approx(1.260417e-2, rel=1e-6) == B
    s = c.stress(np.array([0.5, 1.1]), A, B)
    assert s[0, 0] == pytest.approx(-157.665, abs=2e-3)
    assert s[1, 2] == pytest.approx(-45.010, abs=2e-3)
    s49 = LameCylinder(0.5, 1.1, 2500.0, 0.49).stress_displacement_driven(np.array([0.5]), 0.02)
    assert s49[0, 0] == pytest.approx(-958.473, abs=2e-3)


@pytest.mark.parametrize("kind", ["displacement", "pressure_free", "pressure_fixed"])
def test_equilibrium_and_boundary_conditions(kind):
    c = LameCylinder(0.5, 1.1, 2500.0, 0.3)
    if kind == "displacement":
        A, B = c.constants_displacement(0.02)
    else:
        A, B = c.constants_pressure(50.0, kind.split("_")[1])
    r = np.linspace(0.55, 1.05, 11)
    h = 1e-5
    s = c.stress(r, A, B)
    dsr = (c.stress(r + h, A, B)[:, 0] - c.stress(r - h, A, B)[:, 0]) / (2 * h)
    residual = dsr + (s[:, 0] - s[:, 2]) / r  # radial equilibrium
    assert np.max(np.abs(residual)) < 1e-6 * np.max(np.abs(s))
    # stresses are Hooke's law of the strains of u = A r + B/r (FD of u)
    u = lambda rr: c.displacement(rr, A, B)  # noqa: E731
    er = (u(r + h) - u(r - h)) / (2 * h)
    et = u(r) / r
    lam, mu = c.lame
    assert np.allclose(s[:, 0], (lam + 2 * mu) * er + lam * et, rtol=1e-7)
    assert np.allclose(s[:, 1], lam * (er + et), rtol=1e-7)
    ends = np.array([0.5, 1.1])
    if kind == "displacement":
        assert np.allclose(c.displacement(ends, A, B), [0.02, 0.0], atol=1e-15)
    elif kind == "pressure_free":
        assert np.allclose(c.stress(ends, A, B)[:, 0], [-50.0, 0.0], atol=1e-10)
    else:
        assert c.stress(ends, A, B)[0, 0] == pytest.approx(-50.0)
        assert c.displacement(ends, A, B)[1] == pytest.approx(0.0, abs=1e-15)
