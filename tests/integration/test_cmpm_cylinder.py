"""CMPM against the standard recovery on the thick cylinder (P17 §4.3); numbers in the report."""

import numpy as np
import pytest

from cmpm import CylinderCase, run_cylinder
from cmpm.problems.cylinder import crossing_jump, mp_a_index


def _pair(**kw):
    a = run_cylinder(CylinderCase(recovery="standard", **kw))
    b = run_cylinder(CylinderCase(recovery="cmpm", **kw))
    return a, b


@pytest.mark.parametrize("nu", [0.35, 0.49])
def test_q4_kconst_cmpm_at_least_5x_smaller_error_every_step(nu):
    a, b = _pair(nu=nu)
    ra = np.array([e.rms for e in a.errors])
    rb = np.array([e.rms for e in b.errors])
    assert np.all(ra >= 5 * rb), ra / rb


@pytest.mark.parametrize("nu", [0.35, 0.49])
def test_q4_kconst_mp_a_crossing_jump_at_least_5x_smaller(nu):
    a, b = _pair(nu=nu)
    p = mp_a_index(a.case)
    ja, jb = crossing_jump(a, p), crossing_jump(b, p)
    assert ja.step == jb.step == 5  # crosses during step 4 (docs/cylinder.md)
    assert abs(ja.jump) >= 5 * abs(jb.jump), (ja.jump, jb.jump)


def test_mp_a_is_the_inner_gauss_point_of_element_2():
    case = CylinderCase()
    run = run_cylinder(case)
    p = mp_a_index(case)
    assert run.result.steps[0].position[p, 0] == pytest.approx(0.5808, abs=1e-4)
    cells = [s.cell[p] % case.cells_r for s in run.result.steps]
    assert cells == [1, 1, 1, 1, 2]


@pytest.mark.parametrize("nu", [0.35, 0.49])
def test_q8_kconst_cmpm_accurate_every_step(nu):
    _, b = _pair(nu=nu, element="q8", cells_z=2)
    assert max(e.rms for e in b.errors) < 0.01


@pytest.mark.xfail(
    strict=True,
    reason="standard Q8 at the reduced Gauss points is superconvergent in step 1 (error ~2e-5); "
    "the paper's 8-node sub-region serendipity (docs/recovery.md) is not, so 'CMPM <= 2x standard' "
    "fails in steps 1 and 3 (docs/recovery.md)",
)
@pytest.mark.parametrize("nu", [0.35, 0.49])
def test_q8_kconst_cmpm_no_worse_than_2x_standard(nu):
    a, b = _pair(nu=nu, element="q8", cells_z=2)
    assert all(y.rms <= 2 * x.rms for x, y in zip(a.errors, b.errors, strict=True))


@pytest.mark.parametrize("nu", [0.35, 0.49])
def test_knon_error_is_not_removed_by_cmpm(nu):
    """Pinned (P17 §4.3): after the points leave the Gauss points the knon error comes from
    the MP-integrated stiffness, which a recovery cannot correct."""
    a, b = _pair(nu=nu, stiffness="knon", bc="surface")
    assert a.errors[0].rms >= 5 * b.errors[0].rms  # step 1: knon == kconst
    for x, y in zip(a.errors[1:], b.errors[1:], strict=True):
        assert 0.5 < x.rms / y.rms < 2.0
        assert y.rms > 0.05


@pytest.mark.parametrize("nu", [0.35, 0.49])
def test_q8_kconst_quartic17_beats_standard_after_step_1(nu):
    """docs/recovery.md: 17-node quartic sub-regions.  Steps 2-5: >= 10x smaller error than standard
    Q8; step 1 (points at the reduced Gauss points, standard superconvergent): both < 5e-5."""
    a, b = _pair(nu=nu, element="q8", cells_z=2, cmpm_q8="quartic17")
    assert b.errors[0].rms < 5e-5 and a.errors[0].rms < 5e-5
    for x, y in zip(a.errors[1:], b.errors[1:], strict=True):
        assert x.rms >= 10 * y.rms
