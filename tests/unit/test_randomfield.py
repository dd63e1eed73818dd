"""Random fields against their specification: mean, variance and correlation at several
lags of the underlying Gaussian, over R independent realisations, within 4.5 standard
errors of the estimators (sample mean: 1/√R; sample variance of a unit Gaussian:
√(2/R); sample correlation: (1 − ρ²)/√R, plus 0.02 for the finite number of spectral
modes), so a correct generator fails with probability ~1e-5 per check; the log-normal
transform exactly; cross-correlation; the variance reduction of domain averaging."""

import numpy as np
import pytest

from cmpm import CmpmInputError

gstools = pytest.importorskip("gstools")

from cmpm.randomfield import (  # noqa: E402
    FieldSpec,
    PointField,
    averaged_variance,
    gaussian_fields,
    realisation_seeds,
)

R = 400
PTS = np.array([[0.0, 0.0], [1.0, 0.0], [4.0, 0.0], [0.0, 0.5], [0.0, 1.0], [2.0, 0.25]])


def _ensemble(specs, pts, correlation=None, n=R):
    return np.stack([gaussian_fields(specs, pts, s, correlation)
                     for s in realisation_seeds(2017, n)])  # fmt: skip  # (R, k, n)


@pytest.mark.parametrize("covariance", ["exponential", "gaussian"])
def test_mean_variance_and_correlation_at_several_lags_meet_the_specification(covariance):
    spec = FieldSpec(50.0, 0.3, (4.0, 1.0), covariance)  # θx = 4 m, θy = 1 m
    G = _ensemble([spec], PTS)[:, 0]  # (R, 6)
    assert np.all(np.abs(G.mean(axis=0)) < 4.5 / np.sqrt(R))
    assert np.all(np.abs(G.var(axis=0, ddof=1) - 1.0) < 4.5 * np.sqrt(2.0 / R))
    rho = spec.correlation(PTS[1:] - PTS[0])
    est = np.array([np.corrcoef(G[:, 0], G[:, j])[0, 1] for j in range(1, PTS.shape[0])])
    assert np.all(np.abs(est - rho) < 4.5 * (1.0 - rho**2) / np.sqrt(R) + 0.02)
    # the specification itself: ρ(θ_x/2 along x) = e^-1 for the exponential model, and
    # anisotropy: the same lag in units of θ gives the same ρ in both directions
    if covariance == "exponential":
        assert abs(spec.correlation(np.array([2.0, 0.0])) - np.exp(-1.0)) < 1e-12
    assert abs(spec.correlation(np.array([1.0, 0.0])) - spec.correlation(np.array([0.0, 0.25]))) \
        < 1e-12  # fmt: skip


def test_the_scale_of_fluctuation_is_twice_the_integral_of_the_correlation():
    """θ = 2 ∫ ρ along each axis, for every model (Vanmarcke's definition)."""
    for cov in ("exponential", "gaussian", "matern"):
        spec = FieldSpec(1.0, 0.5, (6.0, 1.5), cov, nu=1.5)
        for axis, theta in enumerate(spec.scale):
            t = np.linspace(0.0, 40.0 * theta, 400001)
            lag = np.zeros((t.size, 2))
            lag[:, axis] = t
            assert abs(2.0 * np.trapezoid(spec.correlation(lag), t) - theta) < 1e-3 * theta


def test_the_lognormal_transform_has_the_given_mean_and_cov():
    spec = FieldSpec(40.0, 0.5, (1.0, 1.0))
    x, w = np.polynomial.hermite_e.hermegauss(80)  # E[f(G)] = Σ w f(x) / √(2π)
    w = w / np.sqrt(2.0 * np.pi)
    X = spec.transform(x)
    mean = np.sum(w * X)
    assert abs(mean - 40.0) < 1e-10 * 40.0
    assert abs(np.sqrt(np.sum(w * (X - mean) ** 2)) / mean - 0.5) < 1e-10


def test_cross_correlated_properties_follow_the_given_correlation():
    a = FieldSpec(10.0, 0.3, (2.0, 2.0))
    b = FieldSpec(0.5, 0.1, (2.0, 2.0))
    C = np.array([[1.0, -0.5], [-0.5, 1.0]])
    G = _ensemble([a, b], PTS[:2], C)  # (R, 2, 2)
    r = np.corrcoef(G[:, 0, 0], G[:, 1, 0])[0, 1]
    assert abs(r + 0.5) < 4.5 * 0.75 / np.sqrt(R) + 0.02
    with pytest.raises(CmpmInputError, match="different covariance"):
        gaussian_fields([a, FieldSpec(1.0, 0.1, (5.0, 2.0))], PTS, 1, C)
    with pytest.raises(CmpmInputError, match="positive definite"):
        gaussian_fields([a, b], PTS, 1, np.array([[1.0, 1.5], [1.5, 1.0]]))


def test_domain_averaging_reduces_the_variance_by_the_variance_function():
    """The k × k average over a domain half the scale of fluctuation wide has the
    variance of the mean correlation over its sub-point pairs, and each realisation is
    reproduced by its seed."""
    spec = FieldSpec(50.0, 0.3, (2.0, 2.0))
    dom = np.array([[[0.5, 0.0], [0.0, 0.5]]])  # a 1 m × 1 m domain (half-widths)
    pf = PointField([spec], averaging="domain", k=4)
    G = np.stack([pf.gaussian(np.zeros((1, 2)), dom, s)[0, 0]
                  for s in realisation_seeds(7, R)])  # fmt: skip
    v = averaged_variance(spec, dom[0], 4)
    assert 0.4 < v < 0.9  # a real reduction
    assert abs(G.var(ddof=1) - v) < 4.5 * np.sqrt(2.0 / R) * v
    again = pf.values(np.zeros((1, 2)), dom, realisation_seeds(7, R)[5])
    assert again[0, 0] == spec.transform(G[5])


def test_realisation_seeds_do_not_depend_on_the_count():
    assert realisation_seeds(3, 10)[:4] == realisation_seeds(3, 4)


@pytest.mark.parametrize(("kwargs", "key"), [
    ({"mean": -1.0}, "mean"), ({"cov": 0.0}, "cov"), ({"scale": (1.0, 0.0)}, "scale"),
    ({"covariance": "spherical"}, "covariance"), ({"nu": -1.0}, "nu"),
])  # fmt: skip
def test_bad_specifications_are_refused_with_the_key(kwargs, key):
    base = {"mean": 1.0, "cov": 0.2, "scale": (1.0, 1.0)}
    with pytest.raises(CmpmInputError, match=f"random field {key}"):
        FieldSpec(**{**base, **kwargs})
