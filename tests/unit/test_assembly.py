import numpy as np
import pytest

from cmpm import LinearElastic, StructuredGrid, get_kinematics
from cmpm.assembly import _stiffness_coo, body_force, internal_force, stiffness
from cmpm.basis import get_basis


def _setup(element, kin_name, rng, n=400):
    g = StructuredGrid.rectangle(0.5, 3.5, 0.0, 2.0, 5, 3, element)
    x = np.column_stack([rng.uniform(0.5, 3.5, n), rng.uniform(0.0, 2.0, n)])
    loc = g.locate(x)
    inter = get_basis("standard").interactions(g, x, loc.cell, loc.local)
    return g, get_kinematics(kin_name), x, inter, rng.uniform(0.1, 1.0, n)


@pytest.mark.parametrize("element", ["q4", "q8"])
@pytest.mark.parametrize("kin", ["plane_strain", "axisymmetric"])
def test_cell_path_equals_coo_path(element, kin, rng):
    g, k, x, inter, w = _setup(element, kin, rng)
    D = LinearElastic(1000.0, 0.3).D
    Ka = stiffness(inter, k, x, D, w, g.n_dofs, g)
    Kb = _stiffness_coo(inter, k, x, D, w, g.n_dofs)
    assert abs(Ka - Kb).max() < 1e-12 * abs(Kb).max()
    # per-point tangents
    Dp = D[None] * rng.uniform(0.5, 2.0, len(x))[:, None, None]
    Ka = stiffness(inter, k, x, Dp, w, g.n_dofs, g)
    Kb = _stiffness_coo(inter, k, x, Dp, w, g.n_dofs)
    assert abs(Ka - Kb).max() < 1e-12 * abs(Kb).max()


@pytest.mark.parametrize("kin", ["plane_strain", "axisymmetric"])
def test_stiffness_symmetric_with_rigid_modes(kin, rng):
    g, k, x, inter, w = _setup("q4", kin, rng)
    K = stiffness(inter, k, x, LinearElastic(1000.0, 0.3).D, w, g.n_dofs, g)
    assert abs(K - K.T).max() < 1e-12 * abs(K).max()
    modes = [np.tile([0.0, 1.0], g.n_nodes)]  # axial translation: rigid in both analyses
    if kin == "plane_strain":
        modes += [
            np.tile([1.0, 0.0], g.n_nodes),
            np.column_stack([-g.nodes[:, 1], g.nodes[:, 0]]).ravel(),
        ]
    for u in modes:
        assert np.abs(K @ u).max() < 1e-10 * abs(K).max()


def test_internal_force_is_k_times_u_for_elastic_stress(rng):
    g, k, x, inter, w = _setup("q8", "axisymmetric", rng)
    D = LinearElastic(1000.0, 0.3).D
    u = rng.normal(size=(g.n_nodes, 2))
    eps = k.strain(inter.N, inter.dN, inter.gather(u), x)
    f = internal_force(inter, k, x, eps @ D.T, w, g.n_nodes)
    K = stiffness(inter, k, x, D, w, g.n_dofs, g)
    assert np.allclose(f.ravel(), K @ u.ravel())


def test_body_force_totals(rng):
    g, _k, _x, inter, w = _setup("q4", "plane_strain", rng)
    f = body_force(inter, np.array([0.0, -9.81]), w, g.n_nodes)
    assert f[:, 1].sum() == pytest.approx(-9.81 * w.sum())
    assert np.allclose(f[:, 0], 0.0)
