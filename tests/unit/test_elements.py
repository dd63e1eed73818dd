import numpy as np
import pytest

from cmpm.errors import CmpmInputError
from cmpm.grid import cell_points, get_element

ELEMENTS = ["q4", "q8"]


@pytest.mark.parametrize("name", ELEMENTS)
def test_partition_of_unity_and_nullity(name, rng):
    el = get_element(name)
    xi, eta = rng.uniform(-1, 1, (2, 500))
    assert np.allclose(el.shape(xi, eta).sum(axis=1), 1.0, atol=1e-14)
    assert np.allclose(el.dshape(xi, eta).sum(axis=1), 0.0, atol=1e-13)


@pytest.mark.parametrize("name", ELEMENTS)
def test_kronecker_delta(name):
    el = get_element(name)
    N = el.shape(el.local_nodes[:, 0], el.local_nodes[:, 1])
    assert np.allclose(N, np.eye(el.n_nodes), atol=1e-15)


@pytest.mark.parametrize("name", ELEMENTS)
def test_gradients_match_finite_differences(name, rng):
    el = get_element(name)
    xi, eta = rng.uniform(-1, 1, (2, 200))
    h = 1e-6
    fd_xi = (el.shape(xi + h, eta) - el.shape(xi - h, eta)) / (2 * h)
    fd_eta = (el.shape(xi, eta + h) - el.shape(xi, eta - h)) / (2 * h)
    dN = el.dshape(xi, eta)
    assert np.allclose(dN[..., 0], fd_xi, atol=1e-8)
    assert np.allclose(dN[..., 1], fd_eta, atol=1e-8)


@pytest.mark.parametrize("name", ELEMENTS)
def test_linear_reproduction(name, rng):
    el = get_element(name)
    xi, eta = rng.uniform(-1.5, 1.5, (2, 100))  # also when extrapolating
    N = el.shape(xi, eta)
    assert np.allclose(N @ el.local_nodes[:, 0], xi)
    assert np.allclose(N @ el.local_nodes[:, 1], eta)


def test_q8_reproduces_serendipity_quadratics(rng):
    el = get_element("q8")
    xi, eta = rng.uniform(-1, 1, (2, 100))
    xa, ea = el.local_nodes.T
    N = el.shape(xi, eta)
    for f in (lambda x, y: x * x, lambda x, y: x * y, lambda x, y: y * y, lambda x, y: x * x * y):
        assert np.allclose(N @ f(xa, ea), f(xi, eta))


def test_q4_does_not_reproduce_quadratics(rng):
    el = get_element("q4")
    xa, _ = el.local_nodes.T
    xi, eta = rng.uniform(-0.9, 0.9, (2, 100))
    assert not np.allclose(el.shape(xi, eta) @ xa**2, xi**2)


@pytest.mark.parametrize("placement", ["gauss", "regular"])
@pytest.mark.parametrize("n", [1, 2, 3])
def test_cell_points_integrate_area(placement, n):
    local, w = cell_points(n, placement)
    assert local.shape == (n * n, 2)
    assert np.isclose(w.sum(), 4.0)
    assert np.all(np.abs(local) < 1)


def test_gauss_points_are_pm_one_over_sqrt3():
    local, w = cell_points(2)
    assert np.allclose(np.abs(local), 1 / np.sqrt(3))
    assert np.allclose(w, 1)


def test_unknown_element_names_allowed():
    with pytest.raises(CmpmInputError, match="q4, q8"):
        get_element("q9")
