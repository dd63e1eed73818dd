import numpy as np
import pytest

RTOL_TIGHT = 1e-10  # exact-reproduction properties (round-off of a few hundred operations)
RTOL_FD = 1e-6  # central finite differences


@pytest.fixture
def rng():
    return np.random.default_rng(20170101)


def fd_tangent(material, stress, dstrain, state, h=1e-7):
    """Central-difference derivative (n, 4, 4) of a material's stress update w.r.t. Δε."""
    D = np.zeros((stress.shape[0], 4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        plus = material.update(stress, dstrain + e, state)[0]
        minus = material.update(stress, dstrain - e, state)[0]
        D[:, :, j] = (plus - minus) / (2 * h)
    return D


def column_problem(steps):
    """A Q4 elastic column, base fixed, top pushed down in ``steps`` steps."""
    from cmpm import (
        LinearElastic,
        MaterialPoints,
        PrescribedDisplacement,
        Problem,
        StructuredGrid,
        get_kinematics,
    )  # fmt: skip

    g = StructuredGrid.rectangle(0.0, 1.0, 0.0, 2.0, 4, 8, "q4")
    kin = get_kinematics("plane_strain")
    pts = MaterialPoints.fill(g, kin)
    bcs = [
        PrescribedDisplacement(g.nodes_on("bottom"), 0, 0.0),
        PrescribedDisplacement(g.nodes_on("bottom"), 1, 0.0),
        PrescribedDisplacement(g.nodes_on("top"), 1, -1e-3),
    ]
    return Problem(g, pts, kin, LinearElastic(1e4, 0.3), bcs, n_steps=steps)
