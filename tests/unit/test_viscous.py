"""Viscoplastic regularisation (Duvaut–Lions): closed-form relaxation and constant-rate
shear, the consistent tangent, the rate-independent and elastic limits."""

import numpy as np
import pytest

from cmpm import CmpmInputError, kernels
from cmpm.materials import MaterialSet, MohrCoulomb, Tresca, VonMises
from cmpm.materials.mohr_coulomb import DruckerPrager

E, NU, SY = 1.0e4, 0.3, 20.0
G = E / (2 * (1 + NU))
K_SHEAR = SY / np.sqrt(3.0)  # von Mises yield stress in pure shear


def _shear_path(tau, rate, t_end, dt):
    """Pure shear γ = rate·t of a viscous von Mises point; (times, σ_xy)."""
    m = MaterialSet([VonMises(E, NU, SY, relaxation_time=tau)])
    n = round(t_end / dt)
    sig, st = np.zeros((1, 4)), m.initial_state(np.zeros(1, int))
    out = []
    for _ in range(n):
        de = np.array([[0.0, 0.0, 0.0, rate * dt]])
        sig, st, _ = m.update(sig, de, st, np.zeros(1, int), dt)
        out.append(sig[0, 3])
    return dt * np.arange(1, n + 1), np.array(out)


def _shear_exact(t, tau, rate):
    """σ_xy of Duvaut–Lions in constant-rate pure shear: G γ̇ t to yield, then the
    overstress s − k = G γ̇ τ (1 − e^{−(t − t_y)/τ})."""
    t_y = K_SHEAR / (G * rate)
    over = G * rate * tau * (1.0 - np.exp(-(t - t_y) / tau))
    return np.where(t <= t_y, G * rate * t, K_SHEAR + over)


def test_constant_rate_shear_converges_to_the_closed_form_at_first_order():
    tau, rate = 2.0, 1e-3  # yield at t_y = 3.0 s; overstress saturates at G γ̇ τ = 7.7 kPa
    errs = []
    for dt in (0.05, 0.025, 0.0125):
        t, s = _shear_path(tau, rate, 6.0, dt)
        errs.append(np.abs(s - _shear_exact(t, tau, rate)).max())
    assert errs[-1] < 0.02 * G * rate * tau
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(rates > 0.8), rates
    t, s = _shear_path(tau, rate, 12.0, 0.0125)
    assert s[-1] > K_SHEAR + 0.95 * G * rate * tau  # the stress lies outside the surface


def test_held_strain_relaxes_to_the_yield_surface():
    """After a jump beyond yield, a held strain relaxes the overstress by 1/(1 + Δt/τ) a
    step (backward Euler of e^{−t/τ}), onto the rate-independent stress."""
    tau, dt = 1.0, 0.01
    m = MaterialSet([VonMises(E, NU, SY, relaxation_time=tau)])
    ids = np.zeros(1, int)
    jump = np.array([[0.0, 0.0, 0.0, 3.0 * K_SHEAR / G]])
    sig, st, _ = m.update(np.zeros((1, 4)), jump, m.initial_state(ids), ids, dt)
    over0 = sig[0, 3] - K_SHEAR
    for _ in range(300):
        sig, st, _ = m.update(sig, np.zeros((1, 4)), st, ids, dt)
    assert sig[0, 3] - K_SHEAR == pytest.approx(over0 / (1 + dt / tau) ** 300, rel=1e-9)
    assert (sig[0, 3] - K_SHEAR) / over0 == pytest.approx(np.exp(-3.0), rel=0.02)
    # the plastic strain makes up the relaxed stress: G (γ − γ_p) = σ_xy
    assert G * (jump[0, 3] - st["eps_p"][0, 3]) == pytest.approx(sig[0, 3], rel=1e-12)


def _soft():
    return {"c": 4.0, "phi": 25.0, "psi": 0.0, "start": 0.002, "end": 0.02}


VISCOUS = [
    VonMises(E, NU, SY, H=300.0, relaxation_time=0.5),
    Tresca(E, NU, su=10.0, relaxation_time=0.5),
    MohrCoulomb(E, NU, 10.0, 30.0, 10.0, softening=_soft(), relaxation_time=0.5),
    MohrCoulomb(E, NU, 10.0, 30.0, 30.0, tension_cutoff=5.0, relaxation_time=0.5),
    DruckerPrager(E, NU, 10.0, 30.0, 5.0, relaxation_time=0.5),
]


def _random(n, rng):
    stress = rng.normal(size=(n, 4)) * 6.0 - np.array([15.0, 15.0, 15.0, 0.0])
    dstrain = rng.normal(size=(n, 4)) * 3e-3
    return stress, dstrain


@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("model", VISCOUS, ids=lambda m: m.name)
def test_viscous_tangent_is_the_derivative_of_the_update(model, backend, rng):
    if backend == "numba" and not kernels.numba_available():
        pytest.skip("numba not installed")
    n, dt, h = 200, 0.2, 1e-7
    m = MaterialSet([model])
    ids = np.zeros(n, int)
    stress, dstrain = _random(n, rng)
    with kernels.use(backend):
        state = m.initial_state(ids)
        state["eps_q"] = rng.uniform(0.0, 0.01, n)
        sig, st, D = m.update(stress, dstrain, state, ids, dt)
        fd = np.zeros((n, 4, 4))
        for j in range(4):
            e = np.zeros(4)
            e[j] = h
            fd[:, :, j] = (
                m.update(stress, dstrain + e, state, ids, dt)[0]
                - m.update(stress, dstrain - e, state, ids, dt)[0]
            ) / (2 * h)
    D = np.broadcast_to(D, (n, 4, 4))
    plastic = np.any(st["eps_p"] != 0.0, axis=1)
    assert plastic.sum() > n // 4  # both regions are sampled
    err = np.abs(D - fd).max(axis=(1, 2)) / np.abs(D).max(axis=(1, 2))
    # a state within h of a region boundary has a one-sided derivative
    assert np.quantile(err, 0.98) < 1e-6
    # the update is the convex combination of the trial and the inviscid return
    bar, st_bar, _ = model.update(stress, dstrain, state)
    trial = stress + dstrain @ model.elastic_tangent().T
    r = dt / model.relaxation_time
    np.testing.assert_allclose(sig, (trial + r * bar) / (1 + r), rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(
        st["eps_q"], (state["eps_q"] + r * st_bar["eps_q"]) / (1 + r), rtol=1e-12, atol=1e-15
    )


def test_limits_rate_independent_and_elastic(rng):
    n = 100
    stress, dstrain = _random(n, rng)
    ids = np.zeros(n, int)
    inviscid = MohrCoulomb(E, NU, 10.0, 30.0, 10.0)
    bar, _, _ = inviscid.update(stress, dstrain, inviscid.initial_state(n))
    fast = MaterialSet([MohrCoulomb(E, NU, 10.0, 30.0, 10.0, relaxation_time=1e-9)])
    sig, _, _ = fast.update(stress, dstrain, fast.initial_state(ids), ids, 1.0)
    np.testing.assert_allclose(sig, bar, rtol=1e-8, atol=1e-7)
    slow = MaterialSet([MohrCoulomb(E, NU, 10.0, 30.0, 10.0, relaxation_time=1e9)])
    sig, _, _ = slow.update(stress, dstrain, slow.initial_state(ids), ids, 1.0)
    trial = stress + dstrain @ inviscid.elastic_tangent().T
    np.testing.assert_allclose(sig, trial, rtol=1e-8, atol=1e-7)
    # a point that the inviscid model keeps elastic keeps its predictor bit for bit
    elastic = np.all(bar == trial, axis=1)
    assert elastic.any()
    mid = MaterialSet([MohrCoulomb(E, NU, 10.0, 30.0, 10.0, relaxation_time=1.0)])
    sig, _, _ = mid.update(stress, dstrain, mid.initial_state(ids), ids, 1.0)
    assert np.array_equal(sig[elastic], trial[elastic])


def test_a_viscous_material_needs_a_time_step_and_a_valid_relaxation_time():
    m = MaterialSet([Tresca(E, NU, su=10.0, relaxation_time=1.0)])
    ids = np.zeros(1, int)
    with pytest.raises(CmpmInputError, match="time_step"):
        m.update(np.zeros((1, 4)), np.full((1, 4), 1e-2), m.initial_state(ids), ids)
    for bad in (0.0, -1.0, float("inf"), "x", True):
        with pytest.raises(CmpmInputError, match="relaxation_time"):
            VonMises(E, NU, SY, relaxation_time=bad)
