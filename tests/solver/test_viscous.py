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


def test_a_viscous_run_resumed_from_a_checkpoint_is_bit_for_bit(tmp_path):
    """The time reached is part of the checkpoint: a resumed viscous run (two stages with
    different step durations) ends exactly where the uninterrupted one does."""
    from dataclasses import replace

    from cmpm.constraints import PrescribedDisplacement
    from cmpm.grid.structured import StructuredGrid
    from cmpm.kinematics import get_kinematics
    from cmpm.points import MaterialPoints
    from cmpm.problem import Problem, Settings, Stage
    from cmpm.runner import load_checkpoint, save_checkpoint
    from cmpm.solver.quasistatic import steps

    grid = StructuredGrid.rectangle(0.0, 1.0, 0.0, 1.0, 2, 2, "q4")
    kin = get_kinematics("plane_strain")
    pts = MaterialPoints.fill(grid, kin)
    m = MohrCoulomb(E, NU, 10.0, 30.0, 10.0, softening=SOFT, relaxation_time=0.5)

    def bcs(d):
        return [PrescribedDisplacement(grid.nodes_on("left"), 0),
                PrescribedDisplacement(grid.nodes_on("bottom"), 1),
                PrescribedDisplacement(grid.nodes_on("top"), 1, d)]  # fmt: skip

    hold = Stage(6, bcs(0.0), time_step=2.0)  # the strain held: the overstress relaxes
    prob = Problem(grid, pts, kin, m, bcs(-1e-3), n_steps=8, time_step=0.25, stages=[hold])
    settings = Settings("knon")
    full = list(steps(prob, settings))
    assert full[-1][1].time == 8 * 0.25 + 6 * 2.0
    _, mid = full[9]  # inside the second stage
    save_checkpoint(tmp_path / "c.npz", mid)
    back = load_checkpoint(tmp_path / "c.npz")
    assert back.time == mid.time == 8 * 0.25 + 2 * 2.0
    rest = list(steps(prob, settings, replace(back)))
    a, b = full[-1][1].points, rest[-1][1].points
    assert np.array_equal(a.stress, b.stress) and np.array_equal(a.state["eps_q"], b.state["eps_q"])
    assert rest[-1][0].time == full[-1][0].time
    # the held stage relaxed the overstress: the axial stress fell while the strain stood
    s_end_load, s_end = full[7][0].stress[0, 1], full[-1][0].stress[0, 1]
    assert abs(s_end) < abs(s_end_load)
