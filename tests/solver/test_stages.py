"""Stages: held loads, K0 initial stress, resume across stages."""

import numpy as np
import pytest

from cmpm import (
    LinearElastic,
    MaterialPoints,
    PrescribedDisplacement,
    Problem,
    Settings,
    StructuredGrid,
    SurfaceTraction,
    get_kinematics,
    run,
)
from cmpm.problem import GeostaticStress, Stage
from cmpm.solver.quasistatic import steps

E, NU, RHO, G, H, W = 1.0e5, 0.0, 2.0, 10.0, 4.0, 1.0


def _column(first_stage=None, q=20.0, element="q4", placement="gauss"):
    kin = get_kinematics("plane_strain")
    grid = StructuredGrid.rectangle(0.0, W, 0.0, H, 1, 8, element)
    pts = MaterialPoints.fill(grid, kin, density=RHO, placement=placement)
    bcs = [PrescribedDisplacement(grid.nodes_on(s), 0) for s in ("left", "right")]
    bcs += [PrescribedDisplacement(grid.nodes_on("bottom"), 1)]
    top = SurfaceTraction.on_side(grid, "top", pressure=q / 2)
    surcharge = Stage(2, displacements=bcs, tractions=[top], name="surcharge")
    kw = first_stage or {"gravity": [0.0, -G / 4], "n_steps": 4}
    return Problem(grid, pts, kin, LinearElastic(E, NU), bcs, stages=[surcharge], **kw), q


@pytest.mark.parametrize("recovery", ["standard", "cmpm"])
def test_gravity_then_surcharge_superposes(recovery):
    prob, q = _column()
    res = run(prob, Settings("knon", recovery=recovery))
    assert [s.stage for s in res.steps] == [0] * 4 + [1] * 2
    assert [s.step for s in res.steps] == list(range(1, 7))
    # a one-cell-wide Q4 column has constant stress per cell: compare the cell means with
    # the exact stress at the cell centre, to the small-strain floor O(σ/E)
    Y = prob.points.position[:, 1].reshape(-1, 4).mean(axis=1)
    exact = -RHO * G * (H - Y) - q
    got = res.points.stress[:, 1].reshape(-1, 4).mean(axis=1)
    scale = RHO * G * H + q
    assert np.abs(got - exact).max() < 3 * scale * scale / E
    # the base carries the weight and the surcharge (gravity held in stage 2)
    base = prob.grid.nodes_on("bottom")
    for s in res.steps:
        expect = RHO * G * H * W * (s.load_factor / 4 if s.stage == 0 else 1.0)
        expect += q * W * (s.load_factor / 2 if s.stage == 1 else 0.0)
        assert s.reactions[base, 1].sum() == pytest.approx(expect, rel=1e-9)


def test_k0_initial_stress_is_in_equilibrium_without_iterating():
    K0 = 0.6
    first = {"gravity": [0.0, -G], "n_steps": 1, "initial_stress": GeostaticStress(H, K0)}
    prob, q = _column(first)
    res = run(prob, Settings("knon"))
    s = res.steps[0]
    assert s.iterations == 0 and s.history[0] < 1e-12  # the K0 state balances gravity
    Y = prob.points.position[:, 1]
    sv = -RHO * G * (H - Y)
    assert np.allclose(s.stress[:, 1], sv, rtol=1e-14) and np.allclose(s.stress[:, 0], K0 * sv)
    assert np.all(s.du == 0.0)
    # the surcharge then adds q everywhere, and gravity stays applied (to the O(σ/E) floor
    # of the small-strain update as the points move)
    scale = RHO * G * H + q
    assert np.allclose(res.points.stress[:, 1], sv - q, atol=scale * scale / E)


def test_a_k0_stage_may_have_no_steps():
    first = {"gravity": [0.0, -G], "n_steps": 0, "initial_stress": GeostaticStress(H, 0.5)}
    prob, q = _column(first)
    res = run(prob, Settings("knon"))
    assert [s.stage for s in res.steps] == [1, 1]
    Y = prob.points.position[:, 1]
    scale = RHO * G * H + q
    assert np.allclose(res.points.stress[:, 1], -RHO * G * (H - Y) - q, atol=scale * scale / E)


def test_resume_between_and_inside_stages_is_bit_for_bit(tmp_path):
    from cmpm.runner import load_checkpoint, save_checkpoint

    prob, _ = _column()
    settings = Settings("knon", recovery="cmpm")
    states = [st for _, st in steps(prob, settings)]
    ref = states[-1]
    for k in (3, 4):  # inside stage 1; at the end of stage 1 (before stage 2 starts)
        path = tmp_path / f"ck{k}.npz"
        save_checkpoint(path, states[k])
        again = run(prob, settings, state=load_checkpoint(path)).state
        assert again is not None and again.step == ref.step == 6
        for name in ("position", "volume", "stress", "strain"):
            assert np.array_equal(getattr(again.points, name), getattr(ref.points, name))
        assert again.held == ref.held and again.load_factor == ref.load_factor


def test_stage_settings_override_the_run_settings():
    prob, _ = _column()
    prob.stages[0].settings = Settings("knon", max_iterations=1, tangent="elastic")
    res = run(prob, Settings("knon"))
    assert all(s.iterations == 1 for s in res.steps)  # linear: one elastic iteration


def test_stage_input_is_validated():
    from cmpm import CmpmInputError

    with pytest.raises(CmpmInputError, match="steps"):
        Stage(0)  # only a K0 stage may have no steps
    with pytest.raises(CmpmInputError, match="K0"):
        GeostaticStress(1.0, -0.5)


def test_a_cpdi2_stage_after_a_standard_one_moves_the_points_once():
    """Entering CPDI2 from a stage on another basis, whose corners are derived: the first
    CPDI2 step moves the corners of the step's start, as a run restarted there with the
    corners stored does (before the fix the switch step moved the points twice, 0.04 m
    off for a 0.05 m push)."""
    from cmpm.points import domain_corners

    kin = get_kinematics("plane_strain")
    grid = StructuredGrid.rectangle(0.0, 2.0, 0.0, 2.0, 4, 4, "q4")
    pts = MaterialPoints.fill(grid, kin)
    bcs = [
        PrescribedDisplacement(grid.nodes_on("bottom"), 0),
        PrescribedDisplacement(grid.nodes_on("bottom"), 1),
        PrescribedDisplacement(grid.nodes_on("top"), 1, -0.05),
    ]
    mat = LinearElastic(1e3, 0.3)
    paper = Settings("knon", solution="paper")
    cpdi2 = Settings("knon", basis="cpdi2", solution="paper")
    later = Stage(2, displacements=bcs, settings=cpdi2)
    res = run(Problem(grid, pts, kin, mat, bcs, n_steps=2, stages=[later]), paper)
    p = run(Problem(grid, pts, kin, mat, bcs, n_steps=2), paper).points
    restart = MaterialPoints(
        p.position, p.volume, stress=p.stress, strain=p.strain, domain=p.domain,
        corners=domain_corners(p.position, p.domain),
    )  # fmt: skip
    ref = run(Problem(grid, restart, kin, mat, bcs, n_steps=2), cpdi2)
    assert np.abs(res.points.position - ref.points.position).max() < 1e-12
