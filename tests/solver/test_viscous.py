"""Viscoplastic materials through the Newton driver: the step duration reaches the
update, and a problem without one is refused."""

import numpy as np
import pytest

from cmpm import CmpmInputError
from cmpm.materials import MaterialSet, MohrCoulomb, Tresca
from cmpm.problems.element import run_cell_compression

E, NU = 1.0e4, 0.3
SOFT = {"c": 4.0, "phi": 25.0, "psi": 0.0, "start": 0.002, "end": 0.02}


@pytest.mark.parametrize("dt", [0.05, 1.0])
def test_a_viscous_cell_follows_the_viscous_point_path(dt):
    """The homogeneous cell: every point's stress after every step is the single-point
    viscous update of its strain increments with the step's duration."""
    m = MohrCoulomb(E, NU, 10.0, 30.0, 10.0, softening=SOFT, relaxation_time=0.5)
    run = run_cell_compression(m, 0.02, 20, time_step=dt).result
    ms = MaterialSet([m])
    ids = np.zeros(1, int)
    sig, st = np.zeros((1, 4)), ms.initial_state(ids)
    for s in run.steps:
        sig, st, _ = ms.update(sig, s.dstrain[:1], st, ids, dt)
        np.testing.assert_allclose(s.stress, np.repeat(sig, 4, axis=0), rtol=1e-9, atol=1e-9)
    assert st["eps_q"][0] > SOFT["start"]  # into the softening branch
    inviscid = run_cell_compression(
        MohrCoulomb(E, NU, 10.0, 30.0, 10.0, softening=SOFT), 0.02, 20
    ).result
    # the overstress: the viscous cell carries more than the rate-independent one
    assert -run.steps[-1].stress[0, 1] > -inviscid.steps[-1].stress[0, 1] + 0.1


def test_a_viscous_problem_needs_a_time_step():
    with pytest.raises(CmpmInputError, match="time_step"):
        run_cell_compression(Tresca(E, NU, su=10.0, relaxation_time=1.0), 0.01, 2)
    with pytest.raises(CmpmInputError, match="time_step"):
        run_cell_compression(Tresca(E, NU, su=10.0), 0.01, 2, time_step=-1.0)
