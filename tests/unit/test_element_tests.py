"""Element tests: the closed-form failure states, one point through the lab paths and one
cell through the whole Newton step, and their `cmpm verify` entries."""

import numpy as np
import pytest

from cmpm import CmpmInputError, DruckerPrager, LinearElastic, MohrCoulomb, Tresca, VonMises
from cmpm.analytic.element_tests import PATHS, dilatancy_ratio, failure_stress
from cmpm.experiments.verification import (
    BENCHMARKS,
    ELEMENT_P0,
    ELEMENT_STRAIN,
    element_materials,
    run_benchmark,
)
from cmpm.lab import run_path
from cmpm.problems.element import run_cell_compression

E, NU, P0 = 1.0e5, 0.3, 100.0
C, PHI, PSI = 10.0, 30.0, 10.0
MODELS = ["von_mises", "tresca", "mohr_coulomb", "drucker_prager", "softening"]


def _mc_axial(c, phi, p0, path):
    """Mohr's circle through (σ_3, σ_1) touching τ = c + σ tan φ (compression positive)."""
    s, k = np.sin(np.radians(phi)), np.cos(np.radians(phi))
    if path == "triaxial_extension":  # σ_1 = p0 radial, σ_3 axial
        return -(p0 * (1 - s) - 2 * c * k) / (1 + s)
    return -(p0 * (1 + s) + 2 * c * k) / (1 - s)


def test_mohr_coulomb_and_tresca_closed_forms_are_mohrs_circle():
    for path in PATHS:
        mc = MohrCoulomb(E, NU, C, PHI, PSI)
        assert failure_stress(mc, path, P0) == pytest.approx(_mc_axial(C, PHI, P0, path), 1e-13)
        t = failure_stress(Tresca(E, NU, 25.0), path, P0)
        assert abs(t + P0) == pytest.approx(50.0, rel=1e-13)


def test_drucker_prager_cones_meet_mohr_coulomb_where_they_are_matched():
    mc = MohrCoulomb(E, NU, C, PHI, PHI)
    outer = DruckerPrager(E, NU, C, PHI, PHI, "outer")
    inner = DruckerPrager(E, NU, C, PHI, PHI, "inner")
    plane = DruckerPrager(E, NU, C, PHI, PHI, "plane_strain")  # associated
    for p0 in (0.0, 50.0, 300.0):
        tc, te = "triaxial_compression", "triaxial_extension"
        assert failure_stress(outer, tc, p0) == pytest.approx(failure_stress(mc, tc, p0), 1e-12)
        assert failure_stress(inner, te, p0) == pytest.approx(failure_stress(mc, te, p0), 1e-12)
        assert failure_stress(plane, "biaxial", p0) == pytest.approx(
            failure_stress(mc, "biaxial", p0), 1e-12
        )
        # the outer cone lies outside Mohr–Coulomb in extension, the inner inside in compression
        assert failure_stress(outer, te, p0) > failure_stress(mc, te, p0)
        assert failure_stress(inner, tc, p0) > failure_stress(mc, tc, p0)
    # von Mises in plane strain: σ_1 − σ_3 = 2 σ_y / √3
    assert failure_stress(VonMises(E, NU, 50.0), "biaxial", P0) == pytest.approx(
        -P0 - 100.0 / np.sqrt(3.0), rel=1e-13
    )


def test_dilatancy_ratios_of_steady_triaxial_flow():
    sp = np.sin(np.radians(PSI))
    assert dilatancy_ratio(MohrCoulomb(E, NU, C, PHI, PSI)) == pytest.approx(-2 * sp / (1 - sp))
    assert dilatancy_ratio(MohrCoulomb(E, NU, C, PHI, 0.0)) == 0.0
    assert dilatancy_ratio(Tresca(E, NU, 1.0)) == dilatancy_ratio(VonMises(E, NU, 1.0)) == 0.0
    # the outer cone through the compression corners dilates there as Mohr–Coulomb does
    outer = DruckerPrager(E, NU, C, PHI, PSI, "outer")
    assert dilatancy_ratio(outer) == pytest.approx(-2 * sp / (1 - sp), rel=1e-12)


def test_models_without_a_closed_form_are_refused():
    with pytest.raises(CmpmInputError, match="material"):
        failure_stress(LinearElastic(E, NU), "biaxial", P0)
    with pytest.raises(CmpmInputError, match="H"):
        failure_stress(VonMises(E, NU, 50.0, H=100.0), "biaxial", P0)
    with pytest.raises(CmpmInputError, match="path"):
        failure_stress(Tresca(E, NU, 1.0), "simple_shear", P0)
    cut = MohrCoulomb(E, NU, C, PHI, PSI, tension_cutoff=1.0)
    assert failure_stress(cut, "triaxial_extension", P0) < 0  # stays below the cut-off
    with pytest.raises(CmpmInputError, match="tension_cutoff"):
        failure_stress(cut, "triaxial_extension", 5.0)  # would fail in tension above it


@pytest.mark.parametrize("model", MODELS)
def test_every_path_ends_on_its_closed_form_with_its_dilatancy(model):
    for mat in element_materials(model):
        for path in PATHS:
            r = run_path(mat, path, ELEMENT_P0, ELEMENT_STRAIN, 40)
            ex = failure_stress(mat, path, ELEMENT_P0)
            assert abs(r.stress[-1, 1] - ex) <= 1e-9 * abs(ex + ELEMENT_P0), (mat, path)
        r = run_path(mat, "triaxial_compression", ELEMENT_P0, ELEMENT_STRAIN, 40)
        d = r.strain[-1] - r.strain[-2]
        assert d[:3].sum() / d[1] == pytest.approx(dilatancy_ratio(mat), abs=1e-10)


def test_softening_peak_is_caught_only_by_steps_shorter_than_the_plateau():
    mat = element_materials("softening")[0]
    peak = failure_stress(mat, "triaxial_compression", ELEMENT_P0, "peak")
    fine = run_path(mat, "triaxial_compression", ELEMENT_P0, ELEMENT_STRAIN, 80)
    coarse = run_path(mat, "triaxial_compression", ELEMENT_P0, ELEMENT_STRAIN, 5)
    assert fine.stress[:, 1].min() == pytest.approx(peak, rel=1e-12)
    assert coarse.stress[:, 1].min() > peak + 0.05 * abs(peak + ELEMENT_P0)  # steps overshoot


def test_a_large_extension_step_into_the_apex_region_is_cut_back():
    mc = MohrCoulomb(E, NU, C, PHI, PSI)
    r = run_path(mc, "triaxial_extension", P0, 0.2, 2)  # 10 % per step
    assert r.stress[-1, 1] == pytest.approx(failure_stress(mc, "triaxial_extension", P0), 1e-10)
    assert np.allclose(r.stress[:, [0, 2]], -P0, atol=1e-9)


def test_an_unconfined_path_starts_from_zero_stress_and_negative_confinement_is_refused():
    r = run_path(Tresca(E, NU, 25.0), "biaxial", 0.0, 0.01, 10)
    assert r.stress[-1, 1] == pytest.approx(-50.0, rel=1e-12)
    with pytest.raises(CmpmInputError, match="confining"):
        run_path(Tresca(E, NU, 25.0), "biaxial", -1.0, 0.01, 10)


@pytest.mark.parametrize("model", MODELS)
def test_one_cell_follows_the_single_point_path(model):
    for mat in element_materials(model):
        c = run_cell_compression(mat, 0.1, 20)
        ref = run_path(mat, "biaxial", 0.0, 0.1, 20).stress
        sig = c.result.points.stress
        scale = abs(failure_stress(mat, "biaxial", 0.0))
        assert np.abs(sig - ref[-1]).max() <= 1e-9 * scale


@pytest.mark.parametrize("model", ["von_mises", "drucker_prager"])
def test_newton_converges_quadratically_on_one_cell(model):
    """Smooth surfaces: the order log(r_k+1/r_k)/log(r_k/r_k-1) of the last iterations
    above round-off reaches 2 (piecewise-linear surfaces converge exactly once the active
    set settles, test_newton)."""
    for mat in element_materials(model):
        c = run_cell_compression(mat, 0.1, 10)
        orders = []
        for s in c.result.steps[1:]:
            h = [x for x in s.history if x > 1e-13]
            if len(h) >= 3:
                orders.append(np.log(h[-1] / h[-2]) / np.log(h[-2] / h[-3]))
        assert orders and min(orders) > 1.8, orders


@pytest.mark.parametrize("model", MODELS)
def test_verify_entries_measure_round_off_at_the_finer_level(model):
    (row,) = run_benchmark(f"element_{model}", quick=True)
    last = row.measures[-1]
    assert last.rms < 1e-9 and last.max < 1e-9 and last.oscillation < 1e-10
    assert 2 <= last.displacement <= 8  # Newton iterations of a cell step
    assert BENCHMARKS[f"element_{model}"].columns[2] == "Newton its"
    if model == "softening":  # 5 steps of 4 % skip the 1 % peak plateau
        assert row.measures[0].rms > 0.01
