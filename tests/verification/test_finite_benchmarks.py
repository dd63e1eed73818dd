"""Finite-strain benchmarks without a grid-free closed form: the cantilever against the
elastica, and the collapsing block's equilibrium."""

import numpy as np
import pytest

from cmpm.analytic.elastica import cantilever_tip
from cmpm.problems.cantilever import CantileverCase, run_cantilever
from cmpm.problems.collapse import CollapseCase, run_collapse


@pytest.mark.parametrize(
    ("alpha", "deflection", "rotation"),
    [(1.0, 0.3017, 0.4613), (2.0, 0.4935, 0.7818), (10.0, 0.8106, 1.4303)],
)
def test_elastica_matches_the_classical_table(alpha, deflection, rotation):
    """Bisshopp & Drucker (1945), large deflection of cantilever beams (4 digits)."""
    tip = cantilever_tip(alpha)
    assert tip.deflection == pytest.approx(deflection, abs=1e-4)
    assert tip.rotation == pytest.approx(rotation, abs=1e-4)


def test_elastica_small_loads_are_the_linear_beam():
    tip = cantilever_tip(1e-3)
    assert tip.deflection == pytest.approx(1e-3 / 3.0, rel=1e-5)  # P L³ / 3 EI
    assert tip.rotation == pytest.approx(1e-3 / 2.0, rel=1e-5)  # P L² / 2 EI


def test_the_cantilever_approaches_the_elastica_with_refinement():
    """GIMP, 6×6 points per cell, 50 steps: the tip falls by ~0.8 L; one cell across the
    depth misses the elastica by ~5 %, two cells by ~1 % (of which ~0.7 % is the shear
    flexibility the elastica leaves out)."""
    one = run_cantilever(CantileverCase(cells=1))
    two = run_cantilever(CantileverCase(cells=2))
    assert two.deflection > 0.75
    assert two.error < 0.02 and two.error < 0.5 * one.error, (one.error, two.error)
    assert np.all(np.isfinite(two.result.points.stress))


def test_a_cpgimp_domain_stretched_past_half_a_cell_fails_the_run_not_the_input():
    """3×3 points per cell (half-width h/6) stretch past h/2 as the block spreads."""
    from cmpm import SolverError

    with pytest.raises(SolverError, match="cannot represent the deformed points"):
        run_collapse(CollapseCase(per_cell=3))


def test_the_collapsing_block_is_in_equilibrium_with_its_weight_at_every_step():
    """The base reaction equals the weight times the load factor (mass is conserved and
    the slump is quasi-static), while the top corner falls by metres."""
    r = run_collapse(CollapseCase())
    weight = r.load_factor * r.case.weight / r.case.steps
    assert np.allclose(r.reaction, weight, rtol=1e-6)
    assert r.corner[-1, 1] < -1.5
    assert np.isclose(r.result.points.mass.sum(), r.case.weight / r.case.g)
    assert np.all(np.isfinite(r.result.points.stress))
    assert (
        np.all(r.result.points.state["eps_q"] >= 0) and r.result.points.state["eps_q"].max() > 0.1
    )
