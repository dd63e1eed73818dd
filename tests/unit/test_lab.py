"""Element tests through the lab driver: closed-form strengths and flow of every model."""

import numpy as np
import pytest

from cmpm import CmpmInputError, DruckerPrager, MohrCoulomb, Tresca, VonMises
from cmpm.cli import main
from cmpm.lab import run_path

E, NU, P0 = 2.0e4, 0.3, 100.0
C, PHI, PSI = 10.0, 30.0, 10.0
S, CS = np.sin(np.radians(PHI)), np.cos(np.radians(PHI))


def test_mohr_coulomb_triaxial_compression_strength_and_dilatancy():
    r = run_path(MohrCoulomb(E, NU, C, PHI, PSI), "triaxial_compression", P0, 0.05, 200)
    # radial σ held at −p0 to round-off; axial at failure on the compression meridian
    assert np.allclose(r.stress[:, [0, 2]], -P0, atol=1e-9)
    axial = (-P0 * (1 + S) - 2 * C * CS) / (1 - S)
    assert r.stress[-1, 1] == pytest.approx(axial, rel=1e-10)
    # steady flow on the σ1 = σ2 edge: dε_v / dε_a = −2 sin ψ / (1 − sin ψ)
    d = r.strain[-1] - r.strain[-2]
    sp = np.sin(np.radians(PSI))
    assert d[:3].sum() / d[1] == pytest.approx(-2 * sp / (1 - sp), rel=1e-9)


def test_mohr_coulomb_triaxial_extension_and_biaxial_strengths():
    m = MohrCoulomb(E, NU, C, PHI, PSI)
    ext = run_path(m, "triaxial_extension", P0, 0.05, 200)
    axial = (-P0 * (1 - S) + 2 * C * CS) / (1 + S)  # σ1 = axial, σ2 = σ3 = −p0
    assert ext.stress[-1, 1] == pytest.approx(axial, rel=1e-10)
    bi = run_path(m, "biaxial", P0, 0.05, 200)
    v = np.sort(bi.stress[-1, :3])[::-1]  # plane strain: the in-plane pair fails
    assert (v[0] - v[2]) + (v[0] + v[2]) * S == pytest.approx(2 * C * CS, rel=1e-10)
    assert bi.stress[-1, 0] == pytest.approx(-P0, abs=1e-9)


@pytest.mark.parametrize(
    ("material", "q_fail"),
    [(VonMises(E, NU, 50.0), 50.0), (Tresca(E, NU, 25.0), 50.0)],
    ids=["von_mises", "tresca"],
)
def test_pressure_independent_models_fail_at_their_strength(material, q_fail):
    for path in ("triaxial_compression", "triaxial_extension"):
        r = run_path(material, path, P0, 0.02, 100)
        assert r.q[-1] == pytest.approx(q_fail, rel=1e-10)
        assert np.allclose(np.diff(r.strain[-3:, :3].sum(axis=1)), 0.0, atol=1e-15)  # isochoric


def test_drucker_prager_outer_cone_fails_with_mohr_coulomb_in_triaxial_compression():
    r = run_path(DruckerPrager(E, NU, C, PHI, PSI, "outer"), "triaxial_compression", P0, 0.05, 200)
    assert r.stress[-1, 1] == pytest.approx((-P0 * (1 + S) - 2 * C * CS) / (1 - S), rel=1e-9)


def test_softening_path_peaks_then_holds_the_residual_strength():
    soft = {"c": 2.0, "phi": 20.0, "psi": 0.0, "start": 0.0, "end": 0.02}
    r = run_path(MohrCoulomb(E, NU, C, PHI, PSI, softening=soft), "triaxial_compression", P0,
                 0.1, 500)  # fmt: skip
    sr, cr = np.sin(np.radians(20.0)), np.cos(np.radians(20.0))
    residual = (-P0 * (1 + sr) - 2 * 2.0 * cr) / (1 - sr)
    peak = (-P0 * (1 + S) - 2 * C * CS) / (1 - S)
    assert r.stress[:, 1].min() > peak - 1e-6  # never beyond the peak strength
    assert r.stress[-1, 1] == pytest.approx(residual, rel=1e-9)
    assert r.state["eps_q"][-1] > 0.02


def test_oedometer_and_simple_shear_paths_hold_their_conditions():
    m = MohrCoulomb(E, NU, C, PHI, 0.0)
    oed = run_path(m, "oedometer", P0, 0.01, 50)
    assert np.all(oed.strain[:, [0, 2, 3]] == 0.0)
    sh = run_path(m, "simple_shear", P0, 0.05, 200)
    assert np.allclose(sh.stress[:, 1], -P0, atol=1e-9) and np.all(sh.strain[:, [0, 2]] == 0)


def test_lab_command_writes_the_path_and_refuses_bad_input(tmp_path, capsys):
    from pathlib import Path

    case = Path(__file__).resolve().parents[2] / "examples" / "plastic_cylinder.toml"
    assert main(["lab", str(case), "--path", "biaxial", "--steps", "20", "--out",
                 str(tmp_path)]) == 0  # fmt: skip
    header = (tmp_path / "lab.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["step", "eps_xx"] and "eps_q" in header
    assert main(["lab", str(case), "--confining", "-5", "--out", str(tmp_path)]) == 2
    assert "confining" in capsys.readouterr().err
    with pytest.raises(CmpmInputError, match="path"):
        run_path(VonMises(E, NU, 1.0), "triaxial", P0, 0.1, 10)
