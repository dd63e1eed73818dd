"""Materials: the one-call update, its algorithmic tangent, and the material set."""

import numpy as np
import pytest

from cmpm import CmpmInputError
from cmpm.materials import LinearElastic, MaterialSet, VonMises, get_material
from cmpm.voigt import von_mises
from tests.conftest import fd_tangent

MODELS = [
    LinearElastic(1.0e4, 0.3),
    VonMises(1.0e4, 0.3, 20.0),
    VonMises(1.0e4, 0.3, 20.0, H=500.0),
]


def _states(model, rng, n=300):
    stress = rng.normal(size=(n, 4)) * 8.0
    if isinstance(model, VonMises):  # start inside or on the yield surface
        q = von_mises(stress)
        stress *= np.minimum(1.0, 0.99 * model.sigma_y / q)[:, None]
    state = model.initial_state(n)
    if "eps_q" in state:
        state["eps_q"] = rng.uniform(0.0, 0.01, n)
    dstrain = rng.normal(size=(n, 4)) * 2e-3
    return stress, dstrain, state


@pytest.mark.parametrize("model", MODELS, ids=lambda m: f"{m.name}-{getattr(m, 'H', '')}")
def test_algorithmic_tangent_is_the_derivative_of_the_update(model, rng):
    stress, dstrain, state = _states(model, rng)
    _, _, D = model.update(stress, dstrain, state)
    D = np.broadcast_to(D, (stress.shape[0], 4, 4))
    fd = fd_tangent(model, stress, dstrain, state)
    err = np.abs(D - fd).max(axis=(1, 2)) / np.abs(D).max(axis=(1, 2))
    assert err.max() < 1e-6


def test_von_mises_both_regions_are_sampled_and_the_return_is_exact(rng):
    m = VonMises(1.0e4, 0.3, 20.0, H=500.0)
    stress, dstrain, state = _states(m, rng)
    new, st, _ = m.update(stress, dstrain, state)
    plastic = st["eps_q"] > state["eps_q"]
    assert 50 < plastic.sum() < 250  # both the elastic and the plastic branch are tested
    # consistency: on the (hardened) yield surface to round-off
    q = von_mises(new[plastic])
    assert np.allclose(q, m.sigma_y + m.H * st["eps_q"][plastic], rtol=1e-12)
    # elastic points: Hooke's law, no plastic strain
    De = m.elastic_tangent()
    el = ~plastic
    assert np.allclose(new[el], stress[el] + dstrain[el] @ De.T, rtol=1e-13, atol=1e-12)
    assert np.all(st["eps_p"][el] == 0.0)
    # flow: isochoric, along the deviatoric stress, of length sqrt(3/2) dgamma
    dep = st["eps_p"][plastic]
    assert np.allclose(dep[:, :3].sum(axis=1), 0.0, atol=1e-14)
    s = new[plastic].copy()
    s[:, :3] -= s[:, :3].mean(axis=1, keepdims=True)
    tensor = dep.copy()
    tensor[:, 3] *= 0.5
    cross = tensor[:, :3] / s[:, :3]
    assert np.allclose(cross, cross[:, :1], rtol=1e-8)
    dg = st["eps_q"][plastic] - state["eps_q"][plastic]
    norm = np.sqrt(np.sum(tensor[:, :3] ** 2, axis=1) + 2 * tensor[:, 3] ** 2)
    assert np.allclose(norm, np.sqrt(1.5) * dg, rtol=1e-12)
    # stress update is pure: the inputs are untouched
    stress2, dstrain2, state2 = _states(m, np.random.default_rng(20170101))
    assert np.array_equal(stress, stress2) and np.array_equal(dstrain, dstrain2)
    assert all(np.array_equal(state[k], state2[k]) for k in state2)


def test_von_mises_parameters_are_validated():
    for kw, field in [({"sigma_y": 0.0}, "sigma_y"), ({"H": -1.0}, "H"), ({"nu": 0.5}, "nu")]:
        args = {"E": 1e4, "nu": 0.3, "sigma_y": 10.0, **kw}
        with pytest.raises(CmpmInputError, match=field):
            VonMises(**args)
    assert isinstance(get_material("von_mises", E=1.0, nu=0.2, sigma_y=1.0), VonMises)


def test_material_set_dispatches_by_id_and_keeps_state_per_material(rng):
    soft, hard = VonMises(1.0e4, 0.3, 5.0), VonMises(1.0e4, 0.3, 500.0)
    mset = MaterialSet([LinearElastic(2.0e4, 0.2), soft, hard])
    ids = np.array([0, 1, 2, 1, 0, 2])
    stress = np.zeros((6, 4))
    dstrain = np.tile([2e-3, -2e-3, 0.0, 1e-3], (6, 1))
    state = mset.initial_state(ids)
    assert set(state) == {"eps_p", "eps_q"} and state["eps_p"].shape == (6, 4)
    new, st, D = mset.update(stress, dstrain, state, ids)
    assert D.shape == (6, 4, 4)
    for i, m in enumerate(mset.materials):
        sel = ids == i
        own_state = m.initial_state(int(sel.sum()))
        s_i, st_i, D_i = m.update(stress[sel], dstrain[sel], own_state)
        assert np.array_equal(new[sel], s_i)
        assert np.allclose(D[sel], np.broadcast_to(D_i, (int(sel.sum()), 4, 4)))
        for k, v in st_i.items():
            assert np.array_equal(st[k][sel], v)
    # the soft material yielded, the hard one did not: parameters other than E, nu count
    assert np.all(st["eps_q"][ids == 1] > 0) and np.all(st["eps_q"][ids == 2] == 0)
    with pytest.raises(CmpmInputError, match="material id"):
        mset.check_ids(np.array([0, 3]))


def test_material_set_refuses_clashing_state_shapes():
    class Odd(LinearElastic):
        def initial_state(self, n):
            return {"eps_q": np.zeros((n, 2))}

    with pytest.raises(CmpmInputError, match="eps_q"):
        MaterialSet([VonMises(1.0, 0.2, 1.0), Odd(1.0, 0.2)])


def _strength_models():
    from cmpm.materials import DruckerPrager, MohrCoulomb, Tresca, VonMises

    return [
        (Tresca(1e4, 0.3, su=20.0), lambda s: Tresca(1e4, 0.3, su=20.0 * s)),
        (MohrCoulomb(1e4, 0.3, c=10.0, phi=30.0, psi=10.0),
         lambda s: MohrCoulomb(1e4, 0.3, c=10.0 * s, phi=30.0, psi=10.0)),
        (MohrCoulomb(1e4, 0.3, c=10.0, phi=30.0, psi=10.0, tension_cutoff=4.0),
         lambda s: MohrCoulomb(1e4, 0.3, c=10.0 * s, phi=30.0, psi=10.0, tension_cutoff=4.0 * s)),
        (VonMises(1e4, 0.3, 20.0, 300.0), lambda s: VonMises(1e4, 0.3, 20.0 * s, 300.0)),
        (DruckerPrager(1e4, 0.3, c=10.0, phi=30.0, psi=10.0),
         lambda s: DruckerPrager(1e4, 0.3, c=10.0 * s, phi=30.0, psi=10.0)),
    ]  # fmt: skip


@pytest.mark.parametrize("k", range(5))
def test_a_points_own_strength_equals_a_material_of_that_strength(k):
    """state["strength"] = s_p makes each point behave as its material with c (su, σ_y,
    and the cut-off: every stress parameter) times s_p: stress, tangent and state to
    round-off; elastic points keep the predictor exactly; in a MaterialSet too."""
    mat, scaled = _strength_models()[k]
    rng = np.random.default_rng(k)
    n = 400
    stress = rng.normal(size=(n, 4)) * 20 - np.array([30.0, 30.0, 30.0, 0.0])
    dstrain = rng.normal(size=(n, 4)) * 3e-3
    s = rng.uniform(0.5, 2.0, n)
    state = {"eps_p": rng.normal(size=(n, 4)) * 1e-3, "eps_q": rng.uniform(0, 1e-2, n),
             "strength": s}  # fmt: skip
    new, st, D = mat.update(stress, dstrain, state)
    plastic = np.any(st["eps_p"] != state["eps_p"], axis=1)
    assert 0.2 < plastic.mean() < 0.95
    for i in range(0, n, 7):
        one = {"eps_p": state["eps_p"][i : i + 1], "eps_q": state["eps_q"][i : i + 1]}
        r = scaled(s[i]).update(stress[i : i + 1], dstrain[i : i + 1], one)
        assert np.allclose(r[0][0], new[i], rtol=0, atol=1e-12 * 100)
        assert np.allclose(np.broadcast_to(r[2], (1, 4, 4))[0], D[i], rtol=0, atol=1e-10 * 1e4)
        assert np.allclose(r[1]["eps_p"][0], st["eps_p"][i], rtol=0, atol=1e-15)
        assert abs(r[1]["eps_q"][0] - st["eps_q"][i]) < 1e-15
    De = mat.elastic_tangent()
    trial = stress + dstrain @ De.T
    assert np.array_equal(new[~plastic], trial[~plastic])
    # two materials: the strength reaches the points of the plastic one
    ids = np.arange(n) % 2
    ms = MaterialSet([LinearElastic(1e4, 0.3), mat])
    full = {**ms.initial_state(ids), "strength": s}
    full["eps_p"][:], full["eps_q"][:] = state["eps_p"], state["eps_q"]
    sig2, st2, _ = ms.update(stress, dstrain, full, ids)
    assert np.allclose(sig2[ids == 1], new[ids == 1], rtol=0, atol=1e-12)
    assert np.array_equal(st2["strength"], s)


def test_a_softening_material_refuses_a_strength_field():
    from cmpm.materials import MohrCoulomb

    soft = {"c": 2.0, "phi": 20.0, "psi": 0.0, "start": 0.0, "end": 0.1}
    m = MohrCoulomb(1e4, 0.3, c=10.0, phi=30.0, psi=0.0, softening=soft)
    st = {"eps_p": np.zeros((2, 4)), "eps_q": np.zeros(2), "strength": np.array([1.0, 1.5])}
    with pytest.raises(CmpmInputError, match="softening"):
        m.update(np.zeros((2, 4)), np.zeros((2, 4)), st)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("k", range(2))
def test_a_points_own_friction_equals_a_material_of_that_friction(k, backend):
    """state["friction"] = r_p makes each point behave as its material with tan φ and
    tan ψ times r_p (c kept): stress, tangent and plastic strain to round-off, on both
    kernel backends; with a point strength as well; the numpy and compiled paths agree."""
    from cmpm import kernels
    from cmpm.materials import DruckerPrager, MohrCoulomb

    if backend == "numba" and not kernels.numba_available():
        pytest.skip("numba not installed")
    make = [lambda phi, psi, c=10.0: MohrCoulomb(1e4, 0.3, c=c, phi=phi, psi=psi),
            lambda phi, psi, c=10.0: DruckerPrager(1e4, 0.3, c=c, phi=phi, psi=psi,
                                                   match="outer")][k]  # fmt: skip
    mat = make(30.0, 10.0)
    rng = np.random.default_rng(10 + k)
    n = 300
    stress = rng.normal(size=(n, 4)) * 20 - np.array([30.0, 30.0, 30.0, 0.0])
    dstrain = rng.normal(size=(n, 4)) * 3e-3
    r, s = rng.uniform(0.5, 1.6, n), rng.uniform(0.6, 1.5, n)
    state = {"eps_p": np.zeros((n, 4)), "eps_q": np.zeros(n), "friction": r, "strength": s}
    with kernels.use(backend):
        new, st, D = mat.update(stress, dstrain, state)
    with kernels.use("numpy" if backend == "numba" else "numba"):
        other = mat.update(stress, dstrain, state)
    assert np.allclose(other[0], new, rtol=0, atol=1e-11)
    assert np.allclose(other[2], D, rtol=0, atol=1e-7)
    plastic = np.any(st["eps_p"] != 0, axis=1)
    assert 0.2 < plastic.mean() < 0.95
    for i in range(0, n, 11):
        phi = np.degrees(np.arctan(r[i] * np.tan(np.radians(30.0))))
        psi = np.degrees(np.arctan(r[i] * np.tan(np.radians(10.0))))
        one = {"eps_p": np.zeros((1, 4)), "eps_q": np.zeros(1)}
        with kernels.use(backend):
            o = make(phi, psi, 10.0 * s[i]).update(stress[i : i + 1], dstrain[i : i + 1], one)
        assert np.allclose(o[0][0], new[i], rtol=0, atol=1e-11)
        assert np.allclose(np.broadcast_to(o[2], (1, 4, 4))[0], D[i], rtol=0, atol=1e-7)
        assert np.allclose(o[1]["eps_p"][0], st["eps_p"][i], rtol=0, atol=1e-15)


def test_a_point_friction_is_refused_where_it_cannot_act():
    from cmpm.materials import MohrCoulomb

    st = {"eps_p": np.zeros((2, 4)), "eps_q": np.zeros(2), "friction": np.array([1.0, 1.2])}
    cut = MohrCoulomb(1e4, 0.3, c=10.0, phi=30.0, psi=0.0, tension_cutoff=2.0)
    with pytest.raises(CmpmInputError, match="tension cut-off"):
        cut.update(np.zeros((2, 4)), np.full((2, 4), 1e-3), st)
    soft = {"c": 2.0, "phi": 20.0, "psi": 0.0, "start": 0.0, "end": 0.1}
    m = MohrCoulomb(1e4, 0.3, c=10.0, phi=30.0, psi=0.0, softening=soft)
    with pytest.raises(CmpmInputError, match="softening"):
        m.update(np.zeros((2, 4)), np.full((2, 4), 1e-3), st)
