"""Mohr–Coulomb and Tresca: returns constructed to land in every region, exact stresses,
yield consistency, flow directions, and the consistent tangent by central differences."""

import numpy as np
import pytest

from cmpm import CmpmInputError
from cmpm.materials import principal
from cmpm.materials.mohr_coulomb import MohrCoulomb, Tresca, _planes
from tests.conftest import fd_tangent

E, NU = 1.0e4, 0.3


def _elastic(m):
    from cmpm.materials import LinearElastic

    lam, G = LinearElastic(E, NU).lame
    return lam * np.ones((3, 3)) + 2 * G * np.eye(3)


def _strength(m):  # (c, φ, ψ) in radians
    st = m.strength()
    return st.c, st.phi, st.psi


def _targets(m, region, rng, n=40):
    """(returned σ* sorted (n, 3), trial sorted (n, 3), plastic multipliers, flows)."""
    c, phi, psi = _strength(m)
    sp, cp = np.sin(phi), np.cos(phi)
    nA, nB, nC = _planes(np.array([np.sin(psi)]))[0]  # flow of planes 1-3, 2-3, 1-2
    Dp = _elastic(m)
    k = 2 * c * cp
    p = -rng.uniform(20.0, 80.0, n)  # mean stress of the target (compression)
    if region == "apex":
        apex = c / np.tan(phi)
        target = np.full((n, 3), apex)
        t = rng.uniform(5.0, 50.0, n)
        trial = target + t[:, None] * rng.uniform(0.9, 1.1, (n, 3))
        return target, trial, None, None
    # a point on the plane(s): solve for σ with the given mean and spread
    if region == "main":
        gaps = rng.uniform(0.2, 0.8, n)  # σ2 strictly inside (σ3, σ1)
        # σ = p + [a, a(2g-1)... ]: parametrise σ1 = p + x, σ3 = p - y, σ2 between
        # choose x, y on the plane: (x + y) + (2p + x - y) sin φ = k
        x = rng.uniform(5.0, 20.0, n)
        y = (k - 2 * p * sp - x * (1 + sp)) / (1 - sp)
        s1, s3 = p + x, p - y
        s2 = s3 + gaps * (s1 - s3)
        target = np.column_stack([s1, s2, s3])
        mult = rng.uniform(1e-3, 5e-3, (n, 1))
        trial = target + mult * (Dp @ nA)
        return target, trial, mult, [nA]
    if region == "edge12":  # σ1 = σ2 > σ3: planes 1-3 and 2-3
        x = rng.uniform(5.0, 20.0, n)
        y = (k - 2 * p * sp - x * (1 + sp)) / (1 - sp)
        target = np.column_stack([p + x, p + x, p - y])
        mult = rng.uniform(1e-3, 5e-3, (n, 2))
        trial = target + mult[:, :1] * (Dp @ nA) + mult[:, 1:] * (Dp @ nB)
        return target, trial, mult, [nA, nB]
    # edge23: σ1 > σ2 = σ3: planes 1-3 and 1-2
    y = rng.uniform(5.0, 20.0, n)
    x = (k - 2 * p * sp - y * (1 - sp)) / (1 + sp)
    target = np.column_stack([p + x, p - y, p - y])
    mult = rng.uniform(1e-3, 5e-3, (n, 2))
    trial = target + mult[:, :1] * (Dp @ nA) + mult[:, 1:] * (Dp @ nC)
    return target, trial, mult, [nA, nC]


def _to_slots(sorted_vals, rng):
    """Random slot placement (which principal value is out of plane) and rotation."""
    n = sorted_vals.shape[0]
    zz = rng.integers(0, 3, n)
    slots = np.empty_like(sorted_vals)
    for k in range(3):  # the three choices of the out-of-plane value
        sel = zz == k
        inplane = [i for i in range(3) if i != k]
        slots[sel, 0] = sorted_vals[sel, inplane[0]]
        slots[sel, 1] = sorted_vals[sel, inplane[1]]
        slots[sel, 2] = sorted_vals[sel, k]
    theta = rng.uniform(0, np.pi, n)
    return slots, np.cos(theta), np.sin(theta)


MODELS = {
    "mc-nonassoc": MohrCoulomb(E, NU, c=10.0, phi=30.0, psi=10.0),
    "mc-assoc": MohrCoulomb(E, NU, c=5.0, phi=25.0, psi=25.0),
    "mc-cohesionless": MohrCoulomb(E, NU, c=0.0, phi=35.0, psi=5.0),
    "tresca": Tresca(E, NU, su=20.0),
}
CASES = [(name, r) for name in MODELS for r in ("main", "edge12", "edge23", "apex")
         if not (name == "tresca" and r == "apex")]  # fmt: skip


@pytest.mark.parametrize(("name", "region"), CASES)
def test_return_lands_on_the_constructed_stress_with_the_flow_rule(name, region, rng):
    m = MODELS[name]
    _check_return(m, *_targets(m, region, rng), rng)


def _check_return(m, target, trial, mult, flows, rng):
    """The trial (sorted principal values, placed in random slots and rotated) returns to
    ``target``, with plastic strain Σ Δγ_i N_i (flow rule, dilatancy exact; skipped when
    ``mult`` is None), κ of that plastic strain, and the tangent of central differences."""
    slots_t, c, s = _to_slots(trial, rng)
    sig_n = principal.recompose(slots_t, c, s)
    state = m.initial_state(sig_n.shape[0])
    new, st, D = m.update(sig_n, np.zeros_like(sig_n), state)
    got = np.sort(principal.decompose(new)[0], axis=1)[:, ::-1]
    assert np.allclose(got, target, atol=1e-9 * np.abs(target).max())
    if mult is not None:
        dep = np.sort(principal.decompose(_tensor_shear(st["eps_p"]))[0], axis=1)
        expect = sum(mult[:, i : i + 1] * f for i, f in enumerate(flows))
        assert np.allclose(dep, np.sort(expect, axis=1), atol=1e-12)
        dev = expect - expect.mean(axis=1, keepdims=True)
        assert np.allclose(st["eps_q"], np.sqrt(2 / 3) * np.linalg.norm(dev, axis=1), rtol=1e-10)
    fd = fd_tangent(m, sig_n, np.zeros_like(sig_n), state)
    assert np.abs(D - fd).max() < 1e-6 * np.abs(m.elastic_tangent()).max()


def _tensor_shear(eps):
    out = eps.copy()
    out[:, 3] *= 0.5
    return out


@pytest.mark.parametrize("name", list(MODELS))
def test_elastic_states_follow_hookes_law_and_plastic_ones_lie_on_the_surface(name, rng):
    m = MODELS[name]
    c, phi, _ = _strength(m)
    sig = rng.normal(size=(500, 4)) * 15 - 40
    sig[:, 3] *= 0.5
    dstrain = rng.normal(size=(500, 4)) * 1e-3
    state = m.initial_state(500)
    new, st, D = m.update(sig, dstrain, state)
    v = np.sort(principal.decompose(new)[0], axis=1)[:, ::-1]
    f = (v[:, 0] - v[:, 2]) + (v[:, 0] + v[:, 2]) * np.sin(phi) - 2 * c * np.cos(phi)
    plastic = st["eps_q"] > 0
    assert 50 < plastic.sum() < 450
    assert np.abs(f[plastic]).max() < 1e-9 * np.abs(new).max()
    assert f.max() < 1e-9 * np.abs(new).max()
    De = m.elastic_tangent()
    assert np.allclose(new[~plastic], sig[~plastic] + dstrain[~plastic] @ De.T, rtol=1e-14)
    assert np.allclose(D[~plastic], De)


def test_parameters_are_refused_with_the_key():
    for kw, key in [({"phi": 0.0}, "phi"), ({"phi": 90.0}, "phi"), ({"psi": 40.0}, "psi"),
                    ({"c": -1.0}, "c"), ({"psi": -1.0}, "psi")]:  # fmt: skip
        args = {"c": 1.0, "phi": 30.0, "psi": 0.0, **kw}
        with pytest.raises(CmpmInputError, match=key):
            MohrCoulomb(E, NU, **args)
    with pytest.raises(CmpmInputError, match="su"):
        Tresca(E, NU, su=0.0)
    assert MohrCoulomb(E, NU, 1.0, 30.0, 30.0).symmetric_tangent
    assert not MohrCoulomb(E, NU, 1.0, 30.0, 0.0).symmetric_tangent


# -- Drucker–Prager -------------------------------------------------------------------------
def _dp_f(m, sig):
    from cmpm.materials.mohr_coulomb import dp_constants

    eta, xi = dp_constants(np.radians(m.phi), m.match)
    v = principal.decompose(sig)[0] if sig.shape[-1] == 4 else sig
    p = v.mean(axis=1)
    q = np.sqrt(0.5 * np.sum((v - p[:, None]) ** 2, axis=1))
    return q + eta * p - xi * m.c, q


@pytest.mark.parametrize("match", ["plane_strain", "outer", "inner"])
@pytest.mark.parametrize("psi", [30.0, 5.0])
def test_drucker_prager_cone_and_apex_returns_and_tangent(match, psi, rng):
    from cmpm.materials.mohr_coulomb import DruckerPrager

    m = DruckerPrager(E, NU, c=10.0, phi=30.0, psi=psi, match=match)
    sig = rng.normal(size=(600, 4)) * 30 - 10
    sig[:100] = rng.uniform(30, 60, (100, 1)) * [1.0, 1.0, 1.0, 0.0]  # far beyond the apex
    state = m.initial_state(600)
    new, st, D = m.update(sig, np.zeros_like(sig), state)
    f, q = _dp_f(m, new)
    # (not eps_q > 0: a hydrostatic trial beyond the apex flows volumetrically, κ stays 0)
    plastic = np.abs(st["eps_p"]).max(axis=1) > 0
    apex = plastic & (q < 1e-9)
    assert apex[:100].all() and 100 < plastic.sum() < 600 and (plastic & ~apex).sum() > 100
    assert np.abs(f[plastic]).max() < 1e-10 * np.abs(new).max() and f.max() < 1e-10
    # flow: the volumetric / deviatoric plastic strain ratio is set by ψ on the cone
    from cmpm.materials.mohr_coulomb import dp_constants

    eta_b, _ = dp_constants(np.radians(psi), match)
    cone = plastic & ~apex
    ep = st["eps_p"][cone]
    vol = ep[:, :3].sum(axis=1)
    dev = principal.decompose(_tensor_shear(ep))[0]
    dev -= dev.mean(axis=1, keepdims=True)
    # Δε_p = Δγ (s / (2√J2) + η̄/3 1): |dev| = Δγ/√2, tr = Δγ η̄
    assert np.allclose(vol, eta_b * np.sqrt(2) * np.linalg.norm(dev, axis=1), rtol=1e-9)
    fd = fd_tangent(m, sig, np.zeros_like(sig), state)
    err = np.abs(D - fd).max(axis=(1, 2)) / np.abs(m.elastic_tangent()).max()
    assert np.median(err) < 1e-8 and np.mean(err > 1e-5) < 0.01  # FD across a region edge


def test_drucker_prager_matches_mohr_coulomb_where_it_says():
    from scipy.optimize import brentq

    from cmpm.materials.mohr_coulomb import DruckerPrager, dp_constants

    c, phi = 10.0, np.radians(30.0)
    sp, cp = np.sin(phi), np.cos(phi)
    conf = np.array([-50.0, -100.0, -200.0])
    # triaxial compression corner σ1 = σ2 = σ_r > σ3 on Mohr–Coulomb: the outer cone
    s3 = (conf * (1 + sp) - 2 * c * cp) / (1 - sp)
    outer = DruckerPrager(E, NU, c, 30.0, 30.0, "outer")
    assert np.allclose(_dp_f(outer, np.column_stack([conf, conf, s3]))[0], 0, atol=1e-9)
    # triaxial extension corner σ1 > σ2 = σ3 = σ_r: the inner cone
    s1 = (conf * (1 - sp) + 2 * c * cp) / (1 + sp)
    inner = DruckerPrager(E, NU, c, 30.0, 30.0, "inner")
    assert np.allclose(_dp_f(inner, np.column_stack([s1, conf, conf]))[0], 0, atol=1e-9)
    # plane strain, associated: at plastic flow with dε_zz^p = 0 the in-plane principal
    # stresses satisfy Mohr–Coulomb
    ps = DruckerPrager(E, NU, c, 30.0, 30.0, "plane_strain")
    eta, _ = dp_constants(phi, "plane_strain")
    for a in conf:
        b = (a * (1 + sp) - 2 * c * cp) / (1 - sp)  # in-plane σ1 = a, σ3 = b on MC

        def no_zz_flow(z, a=a, b=b):
            v = np.array([a, b, z])
            s = v - v.mean()
            return s[2] / (2 * np.sqrt(0.5 * s @ s)) + eta / 3

        z = brentq(no_zz_flow, b, a)
        assert abs(_dp_f(ps, np.array([[a, b, z]]))[0][0]) < 1e-9 * abs(b)


# -- softening ------------------------------------------------------------------------------
SOFT = {"c": 2.0, "phi": 20.0, "psi": 0.0, "start": 0.002, "end": 0.02}


def test_softening_return_is_consistent_and_its_tangent_exact(rng):
    m = MohrCoulomb(E, NU, c=10.0, phi=30.0, psi=10.0, softening=SOFT)
    n = 3000
    sig = rng.normal(size=(n, 4)) * 30 - 20
    state = m.initial_state(n)
    state["eps_q"] = rng.uniform(0.003, 0.015, n)  # inside the softening range
    dstrain = rng.normal(size=(n, 4)) * 1e-4
    new, st, D = m.update(sig, dstrain, state)
    kappa = st["eps_q"]
    plastic = kappa > state["eps_q"]
    c, phi, *_ = m.strength().at(kappa)
    v = np.sort(principal.decompose(new)[0], axis=1)[:, ::-1]
    f = (v[:, 0] - v[:, 2]) + (v[:, 0] + v[:, 2]) * np.sin(phi) - 2 * c * np.cos(phi)
    assert plastic.sum() > 1000 and np.abs(f[plastic]).max() < 1e-10 * np.abs(new).max()
    # κ grows by the equivalent plastic shear strain of this step's plastic strain
    dep = principal.decompose(_tensor_shear(st["eps_p"]))[0]  # eps_p started at 0
    dev = dep - dep.mean(axis=1, keepdims=True)
    assert np.allclose(kappa - state["eps_q"], np.sqrt(2 / 3) * np.linalg.norm(dev, axis=1),
                       rtol=1e-9, atol=1e-15)  # fmt: skip
    apex = plastic & (np.ptp(v, axis=1) < 1e-9)
    assert apex.sum() > 20  # the softening apex is exercised too
    fd = fd_tangent(m, sig, dstrain, state, h=1e-8)
    inside = plastic & (kappa < SOFT["end"])
    err = np.abs(D - fd).max(axis=(1, 2))[inside] / np.abs(m.elastic_tangent()).max()
    assert np.median(err) < 1e-8 and np.percentile(err, 99) < 1e-6


def test_softening_reaches_the_residual_strength_in_simple_shear():
    m = MohrCoulomb(E, NU, c=10.0, phi=30.0, psi=0.0, softening=SOFT)
    sig = np.array([[-50.0, -50.0, -50.0, 0.0]])
    state = m.initial_state(1)
    taus = []
    for _ in range(400):  # γ = 0.04 in steps of 1e-4, σ_n held by the strain path (ε_yy = 0)
        sig, state, _ = m.update(sig, np.array([[0.0, 0.0, 0.0, 1e-4]]), state)
        taus.append(sig[0, 3])
    v = np.sort(principal.decompose(sig)[0], axis=1)[:, ::-1][0]
    c_r, phi_r = SOFT["c"], np.radians(SOFT["phi"])
    f_res = (v[0] - v[2]) + (v[0] + v[2]) * np.sin(phi_r) - 2 * c_r * np.cos(phi_r)
    assert state["eps_q"][0] > SOFT["end"] and abs(f_res) < 1e-9 * 50
    assert max(taus) > taus[-1] * 1.2  # a peak, then softening


def test_softening_parameters_are_refused():
    bad_cases = [({"c": 20.0}, "softening.c"), ({"phi": 35.0}, "softening.phi"),
                 ({"psi": 15.0}, "softening.psi"), ({"end": 0.001}, "softening.end"),
                 ({"start": -1.0}, "softening.start"), ({"phi": 0.0}, "softening.phi")]  # fmt: skip
    for bad, key in bad_cases:
        with pytest.raises(CmpmInputError, match=key):
            MohrCoulomb(E, NU, 10.0, 30.0, 10.0, softening={**SOFT, **bad})
    with pytest.raises(CmpmInputError, match="softening"):
        MohrCoulomb(E, NU, 10.0, 30.0, 10.0, softening={"c": 1.0})
    assert not MohrCoulomb(
        E, NU, 10.0, 30.0, 30.0, softening={**SOFT, "psi": 0.0}
    ).symmetric_tangent


# -- tension cut-off -------------------------------------------------------------------------
T_CUT = 5.0


def _cutoff_targets(m, region, rng, n=40):
    """Sorted (target σ*, trial) for the returns that involve the cut-off: trial = σ* +
    De Σ Δγ_i N_i with positive multipliers on the planes active at σ*."""
    c, phi, psi = _strength(m)
    sp = np.sin(phi)
    k = 2 * c * np.cos(phi)
    nA, nB, nC = _planes(np.array([np.sin(psi)]))[0]
    e1, e2, e3 = np.eye(3)
    Dp = _elastic(m)
    s3_mc = (T_CUT * (1 + sp) - k) / (1 - sp)  # σ3 on the MC plane when σ1 = σ_t
    u = rng.uniform(0.1, 0.9, n)
    if region == "tension":  # σ1 = σ_t, σ2 and σ3 inside
        s3 = s3_mc + u * (T_CUT - s3_mc) * 0.5 + 1.0
        s2 = s3 + rng.uniform(0.1, 0.9, n) * (T_CUT - s3)
        target, flows = np.column_stack([np.full(n, T_CUT), s2, s3]), [e1]
    elif region == "tension_edge":  # σ1 = σ2 = σ_t
        s3 = s3_mc + 1.0 + u * (T_CUT - s3_mc - 2.0)
        target, flows = np.column_stack([np.full(n, T_CUT), np.full(n, T_CUT), s3]), [e1, e2]
    elif region == "tension_apex":
        target, flows = np.full((n, 3), T_CUT), [e1, e2, e3]
    elif region == "mc_tension":  # σ1 = σ_t, σ3 on the plane, σ2 between
        s2 = s3_mc + u * (T_CUT - s3_mc)
        target = np.column_stack([np.full(n, T_CUT), s2, np.full(n, s3_mc)])
        flows = [nA, e1]
    elif region == "mc_tension_edge23":  # σ1 = σ_t, σ2 = σ3 on the plane
        target = np.column_stack([np.full(n, T_CUT), np.full(n, s3_mc), np.full(n, s3_mc)])
        flows = [nA, nC, e1]
    else:  # mc_tension_edge12: σ1 = σ2 = σ_t, σ3 on the plane
        target = np.column_stack([np.full(n, T_CUT), np.full(n, T_CUT), np.full(n, s3_mc)])
        flows = [nA, nB, e1, e2]
    mult = rng.uniform(1e-3, 5e-3, (n, len(flows)))
    trial = target + sum(mult[:, i : i + 1] * (Dp @ f) for i, f in enumerate(flows))
    return target, trial, mult, flows


CUTOFF_MODELS = {
    "nonassoc": MohrCoulomb(E, NU, c=10.0, phi=30.0, psi=10.0, tension_cutoff=T_CUT),
    "assoc": MohrCoulomb(E, NU, c=10.0, phi=25.0, psi=25.0, tension_cutoff=T_CUT),
}
CUTOFF_REGIONS = ["tension", "tension_edge", "tension_apex", "mc_tension",
                  "mc_tension_edge23", "mc_tension_edge12"]  # fmt: skip


@pytest.mark.parametrize("region", CUTOFF_REGIONS)
@pytest.mark.parametrize("name", list(CUTOFF_MODELS))
def test_tension_cutoff_returns_to_the_constructed_stress_with_its_tangent(name, region, rng):
    m = CUTOFF_MODELS[name]
    _check_return(m, *_cutoff_targets(m, region, rng), rng)


@pytest.mark.parametrize("name", list(CUTOFF_MODELS))
def test_tension_cutoff_keeps_every_state_admissible_and_acts_only_in_tension(name, rng):
    m = CUTOFF_MODELS[name]
    plain = MohrCoulomb(E, NU, m.c, m.phi, m.psi)
    _, phi, _ = _strength(m)
    n = 4000
    sig = rng.normal(size=(n, 4)) * 20 - 5
    dstrain = rng.normal(size=(n, 4)) * 2e-3
    new, _, D = m.update(sig, dstrain, m.initial_state(n))
    assert np.isfinite(new).all()
    v = np.sort(principal.decompose(new)[0], axis=1)[:, ::-1]
    f = (v[:, 0] - v[:, 2]) + (v[:, 0] + v[:, 2]) * np.sin(phi) - 2 * m.c * np.cos(phi)
    scale = np.abs(new).max()
    assert f.max() < 1e-9 * scale and v[:, 0].max() < T_CUT + 1e-9 * scale
    cut = v[:, 0] > T_CUT - 1e-9 * scale
    assert 200 < cut.sum() < n - 200  # the cut-off acts on a good share of the states
    ref, _, D_ref = plain.update(sig, dstrain, plain.initial_state(n))
    below = np.sort(principal.decompose(ref)[0], axis=1)[:, -1] < T_CUT - 1e-6
    assert below.sum() > 200  # where plain MC stays below σ_t the cut-off changes nothing
    assert np.allclose(new[below], ref[below], rtol=1e-12, atol=1e-10)
    assert np.allclose(D[below], D_ref[below], rtol=1e-8, atol=1e-6)


def test_tension_cutoff_is_refused_at_or_above_the_apex_and_below_zero():
    for bad in (-1.0, 10.0 / np.tan(np.radians(30.0)), 100.0):
        with pytest.raises(CmpmInputError, match="tension_cutoff"):
            MohrCoulomb(E, NU, 10.0, 30.0, 10.0, tension_cutoff=bad)
    with pytest.raises(CmpmInputError, match="tension_cutoff"):  # the residual apex is 0
        MohrCoulomb(E, NU, 10.0, 30.0, 0.0, softening={**SOFT, "c": 0.0}, tension_cutoff=1.0)
    MohrCoulomb(E, NU, 10.0, 30.0, 0.0, softening=SOFT, tension_cutoff=1.0)
