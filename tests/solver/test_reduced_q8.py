"""The run warns when a plastic body fills Q8 cells with only its reduced 2×2 points."""

import logging

import pytest

import cmpm.solver.quasistatic as qs
from cmpm.constraints import PrescribedDisplacement
from cmpm.grid.structured import StructuredGrid
from cmpm.kinematics import get_kinematics
from cmpm.materials import LinearElastic, Tresca
from cmpm.points import MaterialPoints
from cmpm.problem import Problem, Settings
from cmpm.solver.quasistatic import reduced_q8, run


def _problem(element, per_cell, material):
    grid = StructuredGrid.rectangle(0.0, 1.0, 0.0, 1.0, 2, 2, element)
    kin = get_kinematics("plane_strain")
    pts = MaterialPoints.fill(grid, kin, per_cell=per_cell)
    bcs = [
        PrescribedDisplacement(grid.nodes_on("bottom"), 0),
        PrescribedDisplacement(grid.nodes_on("bottom"), 1),
        PrescribedDisplacement(grid.nodes_on("top"), 1, -1e-4),
    ]
    return Problem(grid, pts, kin, material, bcs, n_steps=1)


@pytest.mark.parametrize(
    ("element", "per_cell", "plastic", "warns"),
    [("q8", 2, True, True), ("q8", 1, True, True), ("q8", 3, True, False),
     ("q8", 2, False, False), ("q4", 2, True, False)],
)  # fmt: skip
def test_only_plastic_q8_with_reduced_points_warns(element, per_cell, plastic, warns):
    mat = Tresca(1e4, 0.3, su=10.0) if plastic else LinearElastic(1e4, 0.3)
    assert reduced_q8(_problem(element, per_cell, mat)) is warns


def test_the_warning_is_in_the_run_log_once(caplog, monkeypatch):
    monkeypatch.setitem(qs._SAID, "reduced_q8", False)
    prob = _problem("q8", 2, Tresca(1e4, 0.3, su=10.0))
    with caplog.at_level(logging.WARNING):
        run(prob, Settings("knon"))
        run(prob, Settings("knon"))  # a second run (a strength-reduction trial) is quiet
    assert caplog.text.count("3×3 points per cell") == 1
