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


@pytest.mark.parametrize("element", ["q4", "q8"])
def test_reactions_and_multipliers_equal_the_kkt_solution(element, rng):
    """StepConstraints: correction, Dirichlet reactions and surface multipliers of one
    linear solve equal those of the dense Lagrange-multiplier system."""
    from cmpm.constraints import StepConstraints
    from cmpm.solver.linear import factorize

    g, K, nodes = _system(element)
    fixed = np.concatenate([2 * g.nodes_on("bottom"), 2 * g.nodes_on("bottom") + 1])
    vals = rng.normal(size=fixed.size) * 1e-3  # an inhomogeneous first iteration
    xm = np.array([[1.3, 1.0], [1.7, 1.5]])
    loc = g.locate(xm)
    inter = get_basis("standard").interactions(g, xm, loc.cell, loc.local)
    rows = np.repeat(np.arange(2), inter.node.shape[1])
    C = sp.csr_matrix((inter.N.ravel(), (rows, (2 * inter.node).ravel())), shape=(2, g.n_dofs))
    gv = np.array([0.01, -0.02])
    f = rng.normal(size=g.n_dofs)
    con = StepConstraints(g.n_dofs, fixed, vals, nodes, C, gv)
    v, _ = factorize(con.reduce_matrix(K)).solve(con.reduce_vector(f, K, first=True))
    du = con.expand(v, first=True)
    R, lam = con.reactions(f - K @ du)  # the residual of the linear system r = f - K u
    # KKT: [K_ff Cᵀ; C 0] [u_f; μ] = [f_f - K_fp u_p; g - C_p u_p], reaction = -μ
    free = np.setdiff1d(np.arange(g.n_dofs), fixed)
    Kd = K.toarray()
    Cd = C.toarray()
    kkt = np.block([[Kd[np.ix_(free, free)], Cd[:, free].T], [Cd[:, free], np.zeros((2, 2))]])
    rhs = np.concatenate([f[free] - Kd[np.ix_(free, fixed)] @ vals, gv - Cd[:, fixed] @ vals])
    x = np.linalg.solve(kkt, rhs)
    u = np.zeros(g.n_dofs)
    u[free], u[fixed] = x[: free.size], vals
    assert np.allclose(du, u, atol=1e-12 * np.abs(u).max())
    assert np.allclose(lam, -x[free.size :], rtol=1e-9)
    Rk = np.zeros(g.n_dofs)
    Rk[fixed] = (Kd @ u - f)[fixed]
    assert np.allclose(R, Rk, atol=1e-10 * np.abs(Rk).max())
    # global balance: loads + support reactions + constraint forces = K u summed per row
    assert np.allclose(con.reduce_vector(f - K @ du), 0.0, atol=1e-10 * np.abs(f).max())


def test_a_factorisation_solves_many_right_hand_sides_and_knows_symmetry(rng):
    from cmpm.solver.linear import factorize

    _, K, nodes = _system("q4")
    keep = np.flatnonzero(np.repeat(nodes, 2))[4:]  # drop a few DOFs: a supported system
    A = K[keep][:, keep]
    fac = factorize(A, "superlu", symmetric=True)
    for _ in range(3):
        b = rng.normal(size=A.shape[0])
        x, res = fac.solve(b)
        assert res < 1e-12 and np.allclose(A @ x, b)
    N = (A + sp.diags(rng.normal(size=A.shape[0]) * 10.0) @ sp.random(
        A.shape[0], A.shape[0], density=0.01, random_state=1)).tocsr()  # fmt: skip
    b = rng.normal(size=A.shape[0])
    for name in ("superlu", "pyamg"):
        from cmpm.solver.linear import available_solvers

        if name not in available_solvers():
            continue
        nf = factorize(N, name, symmetric=False, tolerance=1e-12)
        x, res = nf.solve(b)
        assert not nf.symmetric and res < 1e-8, (name, res)


def test_cholesky_is_never_given_a_non_symmetric_matrix(monkeypatch):
    from cmpm.solver import linear

    calls = []
    monkeypatch.setattr(linear, "resolve_solver", lambda name: name)
    monkeypatch.setattr(linear.LinearSolver, "_cholmod_factor", lambda *a: calls.append(a))
    A = sp.csr_matrix(np.array([[2.0, 1.0], [0.0, 3.0]]))
    fac = linear.factorize(A, "cholmod", symmetric=False)
    assert fac.name == "superlu" and not calls
    x, _ = fac.solve(np.array([1.0, 1.0]))
    assert np.allclose(A @ x, [1.0, 1.0])


def test_dependent_consistent_marker_rows_are_dropped_and_still_hold(rng):
    """Three markers on one line inside one Q4 cell: bilinear functions along the line span
    two functions, so one row depends on the others.  With one prescribed value (a surface
    condition) the rows are consistent: all three still hold after the solve, the dropped
    row carries no multiplier.  Contradicting values are refused."""
    from cmpm.constraints import StepConstraints
    from cmpm.solver.linear import factorize

    g, K, nodes = _system("q4")
    fixed = np.concatenate([2 * g.nodes_on("bottom"), 2 * g.nodes_on("bottom") + 1])
    xm = np.array([[1.2, 1.5], [1.5, 1.5], [1.8, 1.5]])  # one cell: x in (1, 2), y in (1, 2)
    loc = g.locate(xm)
    assert len(set(loc.cell)) == 1
    inter = get_basis("standard").interactions(g, xm, loc.cell, loc.local)
    rows = np.repeat(np.arange(3), inter.node.shape[1])
    C = sp.csr_matrix((inter.N.ravel(), (rows, (2 * inter.node + 1).ravel())), shape=(3, g.n_dofs))
    f = rng.normal(size=g.n_dofs)
    con = StepConstraints(g.n_dofs, fixed, np.zeros(fixed.size), nodes, C, np.full(3, 0.01))
    v, _ = factorize(con.reduce_matrix(K)).solve(con.reduce_vector(f, K, first=True))
    du = con.expand(v, first=True)
    assert np.allclose(C @ du, 0.01, rtol=1e-12) and con.rows.size == 2
    _, lam = con.reactions(f - K @ du)
    assert lam.size == 3 and np.count_nonzero(lam) == 2
    with pytest.raises(SolverError, match="contradict"):
        StepConstraints(g.n_dofs, fixed, np.zeros(fixed.size), nodes, C,
                        np.array([0.01, 0.02, 0.01]))  # fmt: skip


@pytest.mark.parametrize("element", ["q4", "q8"])
def test_the_symmetric_right_hand_side_equals_the_full_product(element, rng):
    """K_fp u_p + K_ff t₀ through the rows of the non-zero DOFs of a symmetric K equals
    the product with the whole matrix (prescribed values and constrained masters)."""
    from cmpm.constraints import StepConstraints

    g, K, nodes = _system(element)
    fixed = np.concatenate([2 * g.nodes_on("bottom"), 2 * g.nodes_on("top") + 1])
    values = rng.normal(size=fixed.size) * 1e-3
    xm = np.array([[0.7, 1.3], [2.2, 0.4]])
    loc = g.locate(xm)
    inter = get_basis("standard").interactions(g, xm, loc.cell, loc.local)
    k = inter.node.shape[1]
    C = sp.csr_matrix(
        (inter.N.ravel(), (np.repeat(np.arange(2), k), (2 * inter.node).ravel())),
        shape=(2, g.n_dofs),
    )
    f = rng.normal(size=g.n_dofs)
    for con in (
        StepConstraints(g.n_dofs, fixed, values, nodes),
        StepConstraints(g.n_dofs, fixed, values, nodes, C, np.array([0.01, -0.02])),
    ):
        assert con.inhomogeneous
        full = con.reduce_vector(f, K, first=True)
        rows = con.reduce_vector(f, K, first=True, symmetric=True)
        assert np.allclose(rows, full, rtol=1e-13, atol=1e-13 * np.abs(full).max())
        # the sums of the rows' transposed product K[s]ᵀ u[s], in the same order: the bits
        u = np.zeros(g.n_dofs)
        u[con.fixed], u[con.free] = con.fixed_values, con.t0
        s = np.flatnonzero(u)
        rf = f[con.free] - (K[s].T @ u[s])[con.free]
        assert np.array_equal(rows, rf if con.T is None else con.T.T @ rf)
