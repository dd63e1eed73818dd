import numpy as np
import pytest

from cmpm import LinearElastic
from cmpm.basis import get_basis
from cmpm.errors import CmpmInputError
from cmpm.grid import StructuredGrid
from cmpm.kinematics import get_kinematics
from cmpm.voigt import from_tensor, pressure, to_tensor, von_mises


def test_voigt_round_trip(rng):
    v = rng.normal(size=(10, 4))
    assert np.allclose(from_tensor(to_tensor(v)), v)
    assert np.allclose(from_tensor(to_tensor(v, True), True), v)
    assert np.allclose(to_tensor(v, True)[:, 0, 1], v[:, 3] / 2)


def test_pressure_sign_and_von_mises():
    s = np.array([[-3.0, -3.0, -3.0, 0.0]])  # isotropic compression
    assert pressure(s)[0] == pytest.approx(3.0)
    assert von_mises(s)[0] == pytest.approx(0.0)
    assert von_mises(np.array([[0, 0, 0, 1.0]]))[0] == pytest.approx(np.sqrt(3))


@pytest.mark.parametrize("element", ["q4", "q8"])
@pytest.mark.parametrize("kin_name", ["plane_strain", "axisymmetric"])
def test_b_matrix_gives_exact_strain_of_linear_field(element, kin_name, rng):
    kin = get_kinematics(kin_name)
    g = StructuredGrid.rectangle(0.5, 2.0, 0.0, 1.0, 3, 2, element)
    x = np.column_stack([rng.uniform(0.5, 2.0, 50), rng.uniform(0, 1, 50)])
    loc = g.locate(x)
    inter = get_basis("standard").interactions(g, x, loc.cell, loc.local)
    a, G = rng.normal(size=2), rng.normal(size=(2, 2))
    u = a + g.nodes @ G.T
    B = kin.b_matrix(inter.N, inter.dN, x)
    eps_b = np.einsum("pij,pj->pi", B, u[inter.node].reshape(len(x), -1))
    eps = kin.strain(inter.N, inter.dN, inter.gather(u), x)
    assert np.allclose(eps_b, eps)
    ux = a[0] + x @ G[0]
    expect = np.column_stack(
        [
            np.full(50, G[0, 0]),
            np.full(50, G[1, 1]),
            ux / x[:, 0] if kin.axisymmetric else np.zeros(50),
            np.full(50, G[0, 1] + G[1, 0]),
        ]
    )
    assert np.allclose(eps, expect)


def test_det_f_of_homogeneous_stretch():
    kin = get_kinematics("axisymmetric")
    g = StructuredGrid.rectangle(1.0, 2.0, 0.0, 1.0, 1, 1)
    x = np.array([[1.5, 0.5]])
    loc = g.locate(x)
    inter = get_basis("standard").interactions(g, x, loc.cell, loc.local)
    u = 0.1 * g.nodes * [1, 0]  # u_r = 0.1 r
    det = kin.det_increment_gradient(inter.N, inter.dN, inter.gather(u), x)
    assert det[0] == pytest.approx(1.1 * 1.1)


def test_axisymmetric_rejects_nonpositive_radius():
    with pytest.raises(CmpmInputError, match="r > 0"):
        get_kinematics("axisymmetric").check_positions(np.array([[0.0, 1.0]]))


def test_elastic_matrix_matches_lame_form():
    m = LinearElastic(2500.0, 0.35)
    lam, mu = m.lame
    assert lam == pytest.approx(2160.494, abs=1e-3)
    assert mu == pytest.approx(925.926, abs=1e-3)
    c = 2500 / ((1.35) * (1 - 0.7))
    D = c * np.array(
        [[0.65, 0.35, 0.35, 0], [0.35, 0.65, 0.35, 0], [0.35, 0.35, 0.65, 0], [0, 0, 0, 0.15]]
    )
    assert np.allclose(m.D, D)


@pytest.mark.parametrize(
    "E,nu,field", [(0, 0.3, "E"), (-1, 0.3, "E"), (1, 0.5, "nu"), (1, -1, "nu")]
)
def test_elastic_parameters_validated(E, nu, field):
    with pytest.raises(CmpmInputError, match=f"invalid {field} ="):
        LinearElastic(E, nu)


def test_unknown_kinematics_suggests():
    with pytest.raises(CmpmInputError, match="did you mean 'axisymmetric'"):
        get_kinematics("axisymetric")
