"""Sizes that cannot fit in memory are refused before anything is allocated."""

import pytest

from cmpm import CmpmInputError, MaterialPoints, StructuredGrid, get_kinematics
from cmpm.cli import main
from cmpm.limits import check_memory, estimate, memory_available


def test_a_grid_or_a_point_count_beyond_the_machine_is_refused_with_the_estimate():
    with pytest.raises(CmpmInputError, match=r"grid cells.*GB.*machine"):
        StructuredGrid.rectangle(0, 1, 0, 1, 10**5, 10**5)  # would allocate ~160 GB
    grid = StructuredGrid.rectangle(0, 1, 0, 1, 10, 10)
    with pytest.raises(CmpmInputError, match="points per cell"):
        MaterialPoints.fill(grid, get_kinematics("plane_strain"), per_cell=10**4)
    MaterialPoints.fill(grid, get_kinematics("plane_strain"), per_cell=4)
    assert memory_available() > 1e8
    # measured peaks (benchmarks/scaling.py): 2.4 GB standard, 8.7 GB GIMP at 1e6 points
    # and 2.5e5 nodes; the estimate stays above them, within a factor two
    assert 2.4e9 < estimate(10**6, 251_001) < 4.8e9
    assert 8.7e9 < estimate(10**6, 251_001, "q4", "gimp") < 17.4e9
    assert estimate(10**6, 251_001, "q8") > estimate(10**6, 251_001)
    check_memory(1000, 1000, "x", 1, "")  # small: fine


def test_cmpm_layers_beyond_the_grid_are_refused_instead_of_hanging(capsys):
    argv = ["cylinder", "--recovery", "cmpm", "--cmpm-layers", str(10**9), "--no-plot",
            "--out", "/nonexistent/never-written"]  # fmt: skip
    assert main(argv) == 2
    assert "cmpm layers" in capsys.readouterr().err
