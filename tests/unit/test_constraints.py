import numpy as np
import pytest
import scipy.sparse as sp

from cmpm import LinearElastic, MaterialPoints, StructuredGrid, get_kinematics
from cmpm.basis import get_basis
from cmpm.constraints import solve_constrained
from cmpm.errors import CmpmInputError, SolverError
from cmpm.solver.linear import resolve_solver, solve_linear
from cmpm.stiffness import get_stiffness


def _system(element):
    g = StructuredGrid.rectangle(0.0, 3.0, 0.0, 2.0, 3, 2, element)
    kin = get_kinematics("plane_strain")
    pts = MaterialPoints.fill(g, kin)
    st = get_stiffness("kconst")
    mat = LinearElastic(1000.0, 0.3)
    st.prepare(g, pts, kin, mat, get_basis("standard"))
    K, nodes, _ = st.matrix(g, pts, None, None, kin, mat)
    return g, K, nodes


@pytest.mark.parametrize("element", ["q4", "q8"])
def test_elimination_equals_lagrange_multipliers(element, rng):
    g, K, nodes = _system(element)
    fixed = 2 * g.nodes_on("bottom")
    fixed = np.concatenate([fixed, fixed + 1])
    vals = np.zeros(fixed.size)
    # two constraints sharing DOFs: u_x at two points inside the same cell row
    basis = get_basis("standard")
    xm = np.array([[1.3, 1.0], [1.7, 1.5]])
    loc = g.locate(xm)
    inter = basis.interactions(g, xm, loc.cell, loc.local)
    rows = np.repeat(np.arange(2), inter.node.shape[1])
    C = sp.csr_matrix((inter.N.ravel(), (rows, (2 * inter.node).ravel())), shape=(2, g.n_dofs))
    gv = np.array([0.01, -0.02])
    f = rng.normal(size=g.n_dofs)
    sol = solve_constrained(K, f, fixed, vals, nodes, C, gv)
    # dense KKT reference
    free = np.setdiff1d(np.arange(g.n_dofs), fixed)
    Kd = K.toarray()[np.ix_(free, free)]
    Cd = C.toarray()[:, free]
    kkt = np.block([[Kd, Cd.T], [Cd, np.zeros((2, 2))]])
    x = np.linalg.solve(kkt, np.concatenate([f[free], gv]))
    u = np.zeros(g.n_dofs)
    u[free] = x[: free.size]
    assert np.allclose(sol.du.ravel(), u, atol=1e-12 * np.abs(u).max())
    assert np.allclose(C @ sol.du.ravel(), gv, rtol=1e-12)


def test_inactive_nodes_are_removed_not_singular():
    g = StructuredGrid.rectangle(0.0, 4.0, 0.0, 1.0, 4, 1)
    kin = get_kinematics("plane_strain")
    pts = MaterialPoints.fill(g, kin, region=(0.0, 2.0, 0.0, 1.0))  # cells 0, 1 only
    st = get_stiffness("knon")
    mat = LinearElastic(1000.0, 0.3)
    loc = g.locate(pts.position)
    inter = get_basis("standard").interactions(g, pts.position, loc.cell, loc.local)
    K, nodes, cells = st.matrix(g, pts, loc, inter, kin, mat)
    assert nodes.sum() == 6 and cells.sum() == 2
    left = g.nodes_on("left")
    fixed = np.concatenate([2 * left, 2 * left + 1, [2 * g.nodes_on("right")[0]]])
    sol = solve_constrained(K, np.ones(g.n_dofs), fixed, np.zeros(fixed.size), nodes)
    assert np.all(np.isfinite(sol.du)) and sol.ignored_prescribed == 1
    assert np.all(sol.du[~nodes] == 0) and not sol.known[~nodes].any()


def test_singular_system_is_reported():
    K = sp.csr_matrix(np.array([[1.0, -1.0], [-1.0, 1.0]]))
    with pytest.raises(SolverError, match="singular"):
        solve_linear(K, np.array([1.0, 0.0]))


def test_solver_names():
    assert resolve_solver("superlu") == "superlu"
    assert resolve_solver("auto") in ("superlu", "cholmod", "pardiso", "pyamg")
    with pytest.raises(CmpmInputError, match="did you mean 'superlu'"):
        resolve_solver("superlux")


@pytest.mark.parametrize("name", ["pyamg", "pardiso", "cholmod"])
def test_optional_solvers_agree_with_superlu(name):
    from cmpm.solver.linear import available_solvers

    if name not in available_solvers():
        pytest.skip(f"{name} not installed (optional extra)")
    g, K, nodes = _system("q4")
    fixed = np.concatenate([2 * g.nodes_on("bottom"), 2 * g.nodes_on("bottom") + 1])
    f = np.zeros(g.n_dofs)
    f[2 * g.nodes_on("top") + 1] = -1.0
    ref = solve_constrained(K, f, fixed, np.zeros(fixed.size), nodes)
    sol = solve_constrained(
        K, f, fixed, np.zeros(fixed.size), nodes, solver=name, coordinates=g.nodes
    )
    assert np.allclose(sol.du, ref.du, rtol=1e-8, atol=1e-10 * np.abs(ref.du).max())
    assert sol.residual < 1e-9
