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


@pytest.mark.slow
def test_q8_with_3x3_points_holds_its_plateau_within_3_percent_at_b_over_32():
    # with Q8's reduced 2×2 points this run peaks 16 % low and falls to half (a spurious
    # mechanism once the points move, docs/plasticity.md); 3×3 points keep a plateau
    r = run_footing(1 / 32, "q8", locking="none", solver="auto")
    p = r.pressure / r.su
    assert r.n_points == 9 * 2209  # the default for Q8: 3×3 points per cell
    assert abs(r.limit / PRANDTL - 1) < 0.03
    assert p[-1] > 0.985 * p.max()  # no softening of a perfectly plastic soil


def test_q8_default_points_and_the_coarse_q8_limit():
    r = run_footing(1 / 8, "q8", locking="none", steps=15)
    assert all(s.history[-1] < 1e-9 for s in r.result.steps)
    assert r.n_points == 9 * 289
    p = r.pressure / r.su
    assert abs(p[-1] - p[-2]) < 0.01 * p[-1]
    assert 1.0 < r.limit / PRANDTL < 1.15  # h = B/8: 10 % above, from above


def test_point_markers_keep_their_grip_where_ground_node_markers_lose_it():
    # E/su = 500 pushed to a full cell (h = B/8): the ground-node markers end up above the
    # points of their cell and the pressure collapses; markers on the top point layer hold
    curves = {
        base: run_footing(1 / 8, E=5000.0, settlement=0.12, steps=20, base=base).pressure / 10
        for base in ("nodes", "points")
    }
    nodes, points = curves["nodes"], curves["points"]
    assert nodes[-4:].min() < 0.75 * nodes.max()
    assert points[-6:].min() > 0.9 * points.max()  # a ~5 % dip as the points cross a cell
    assert 1.0 < points.max() / PRANDTL < 1.25


def test_footing_base_markers_and_a_smooth_base_keeps_its_width():
    from cmpm.grid.structured import StructuredGrid
    from cmpm.kinematics import get_kinematics
    from cmpm.points import MaterialPoints
    from cmpm.problems.footing import footing_base

    grid = StructuredGrid.rectangle(0.0, 2.0, -1.0, 0.25, 8, 5)
    pts = MaterialPoints.fill(grid, get_kinematics("plane_strain"), region=(0, 2, -1, 0))
    on_points = footing_base(grid, pts.position, 0.5, "points")
    assert np.allclose(on_points[:, 1], pts.position[:, 1].max())
    assert on_points[:, 0].max() < 0.5 and on_points.shape == (4, 2)  # 2 cells × 2 points
    on_nodes = footing_base(grid, pts.position, 0.5, "nodes")
    assert np.allclose(on_nodes, [[0, 0], [0.25, 0], [0.5, 0]])
    for rough in (False, True):  # smooth: the markers slide; rough: u_x = 0 holds them
        r = run_footing(1 / 8, steps=5, settlement=0.05, E=5000.0, rough=rough)
        markers = r.result.state.surface_markers[0]
        assert np.allclose(markers[:, 0], np.arange(5) * 0.125, atol=1e-12)
        assert np.allclose(markers[:, 1], -0.05)


def test_prandtl_reissner_factor_and_mechanism_extent():
    from cmpm.problems.footing import bearing_factor_nc, prandtl_extent

    assert bearing_factor_nc(0.0) == PRANDTL
    assert bearing_factor_nc(1e-6) == pytest.approx(PRANDTL, rel=1e-5)  # the Tresca limit
    assert bearing_factor_nc(30.0) == pytest.approx(30.14, abs=0.01)  # textbook value
    x, d = prandtl_extent(0.0)
    assert x == pytest.approx(1.5) and d == pytest.approx(np.sqrt(0.5))  # B/2 + B, B/√2


@pytest.mark.slow
def test_viscoplastic_non_associated_footing_approaches_the_rate_independent_one():
    """φ = 20°, ψ = 0 at h = B/8: the rate-independent run converges there (15.775 c,
    docs/plasticity.md); the viscoplastic one (1 s steps, τ = 10⁻³ s, r = 1000) converges
    at the default tolerance and lies just above it (the overstress), within 1 %."""
    from cmpm.problems.footing import bearing_factor_nc, drained_footing

    plain = drained_footing(1 / 8, 20.0, 0.0)
    viscous = drained_footing(1 / 8, 20.0, 0.0, relaxation_time=1e-3)
    assert all(s.history[-1] < 1e-9 for s in viscous.result.steps)
    assert plain.peak <= viscous.peak < 1.01 * plain.peak
    assert viscous.peak > bearing_factor_nc(20.0)  # h = B/8 stays above N_c (+6 %)


@pytest.mark.slow
def test_soft_clay_footing_within_3_percent_of_prandtl_at_b_over_64():
    """E/su = 500 (the issue's range), smooth, Q4 + B-bar, point markers, h = B/64,
    5 cm: the second half of the load-settlement curve within 3 % of (2 + π) su
    (measured 5.03-5.18 su; docs/plasticity.md)."""
    r = run_footing(1 / 64, E=5000.0, settlement=0.05, steps=25, base="points", headroom=0.1)
    p = r.pressure / r.su
    assert np.all(np.abs(p[len(p) // 2 :] / PRANDTL - 1) < 0.03)


def test_the_viscous_extrapolation_recovers_the_rate_independent_non_associated_footing():
    # `cmpm verify footing_drained_psi0`: two viscous rates extrapolated in 1/r against the
    # rate-independent run, on a grid where that one still converges (h = B/4)
    from cmpm.experiments.verification import _footing_viscous, drained_methods
    from cmpm.problems.footing import bearing_factor_nc, drained_footing

    m = drained_methods()[0]
    got = _footing_viscous(20.0, 0.0)(4, m)
    plain = drained_footing(1 / 4, 20.0, 0.0).peak / bearing_factor_nc(20.0) - 1
    assert got.rms == pytest.approx(abs(plain), abs=0.005)
    assert 0 < got.displacement < 0.02  # the overstress at r = 300: small and positive
