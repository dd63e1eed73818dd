"""Rigid strip footing on weightless Tresca clay against Prandtl's (2 + π) su."""

import numpy as np
import pytest

from cmpm.problems.footing import PRANDTL, graded, run_footing


def test_graded_coordinates_are_uniform_then_growing():
    xs = graded(1.0, 0.125, 5.0, 1.25)
    d = np.diff(xs)
    assert xs[0] == 0.0 and xs[-1] == 5.0 and np.allclose(d[:8], 0.125)
    assert np.all(np.diff(d[8:-1]) > 0)


def test_coarse_footing_converges_and_its_base_carries_the_load():
    r = run_footing(h=1 / 8, steps=15)
    assert all(s.history[-1] < 1e-9 for s in r.result.steps)
    p = r.pressure / r.su
    assert np.all(np.diff(p) > -1e-6 * p[-1])  # load-settlement rises to a plateau
    assert abs(p[-1] - p[-2]) < 0.01 * p[-1]
    assert 1.0 < r.limit / PRANDTL < 1.15  # h = B/8: 12 % above, from above


@pytest.mark.slow
@pytest.mark.parametrize("rough", [False, True])
def test_q4_bbar_limit_load_converges_to_prandtl(rough):
    errors = [run_footing(h, rough=rough).limit / PRANDTL - 1 for h in (1 / 8, 1 / 16, 1 / 32)]
    assert errors[0] > errors[1] > errors[2] > 0
    assert errors[2] < 0.035  # h = B/32 (graded); B/64 in docs/plasticity.md
