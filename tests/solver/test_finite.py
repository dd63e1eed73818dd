"""Finite strain: Hencky kinematics, the consistent spatial tangent, the finite-strain patch
test (stretch, shear, rigid rotation of a prestressed body) and the refusals."""

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from cmpm import (
    CmpmInputError,
    LinearElastic,
    MaterialPoints,
    PrescribedDisplacement,
    Problem,
    Settings,
    StructuredGrid,
    get_kinematics,
    run,
)
from cmpm import finite as fs
from cmpm.materials import MohrCoulomb, VonMises
from cmpm.problems.cylinder import CylinderCase, build_cylinder
from cmpm.solver.finite import FiniteIncrementSystem
from cmpm.solver.step import Method

E, NU = 2500.0, 0.3


def _random_gradients(rng, n, scale=0.3):
    F = np.tile(fs.IDENTITY5, (n, 1)) + scale * rng.standard_normal((n, 5))
    F[:, 4] = 1.0 + 0.2 * rng.random(n)
    F[:, 0] = np.abs(F[:, 0]) + 0.5  # det > 0
    F[:, 3] = np.abs(F[:, 3]) + 0.5
    return F


def test_log_and_exp_strain_are_inverse_and_match_the_eigen_definition(rng):
    eps = 0.3 * rng.standard_normal((50, 4))
    b = fs.exp_strain(eps)
    assert np.allclose(fs.log_strain(b), eps, rtol=0, atol=1e-14)
    for k in range(5):  # against numpy's eigendecomposition of the 2×2 block
        m = np.array([[b[k, 0], b[k, 3]], [b[k, 3], b[k, 1]]])
        w, v = np.linalg.eigh(m)
        ln = 0.5 * (v * np.log(w)) @ v.T
        assert np.allclose([ln[0, 0], ln[1, 1], 2 * ln[0, 1]], eps[k, [0, 1, 3]], atol=1e-13)


@pytest.mark.parametrize("equal", [False, True])
def test_log_strain_derivative_is_the_derivative_of_the_log_strain(equal, rng):
    """M = ∂ε/∂l by central differences of ε(b(I + h E)): also with equal eigenvalues,
    where the divided difference of ln takes its limit."""
    n = 20
    if equal:
        b = np.tile([1.7, 1.7, 1.2, 0.0], (n, 1))
        b[:, 1] += np.logspace(-14, -3, n)
    else:
        b = fs.push(_random_gradients(rng, n), fs.exp_strain(0.2 * rng.standard_normal((n, 4))))
    M = fs.log_strain_derivative(b)
    h = 1e-6
    for c in range(5):
        E = np.zeros((n, 5))
        E[:, c] = h
        plus = fs.log_strain(fs.push(fs.IDENTITY5 + E, b))
        minus = fs.log_strain(fs.push(fs.IDENTITY5 - E, b))
        assert np.allclose(M[:, :, c], (plus - minus) / (2 * h), rtol=0, atol=1e-8)


def _system(problem, settings):
    from cmpm.solver.quasistatic import RunState
    from cmpm.solver.step import begin_step

    method = Method.prepare(problem, settings)
    st = RunState.initial(problem)
    setup = begin_step(
        problem, problem.all_stages[0], method, st.points, st.surface_markers,
        st.traction_markers, 1,
    )  # fmt: skip
    g = problem.grid
    active = setup.basis.touched_nodes(g.n_nodes)
    strain = method.strain_operator.interactions(
        g, setup.basis, st.points.position, setup.location, active
    )
    return FiniteIncrementSystem(
        g, problem.kinematics, method, st.points, setup.basis, strain, np.zeros(g.n_dofs)
    )


@pytest.mark.parametrize(
    ("kin", "basis", "recovery", "material", "locking"),
    [
        ("axisymmetric", "standard", "standard", LinearElastic(E, 0.35), "none"),
        ("axisymmetric", "standard", "cmpm", VonMises(E, 0.35, 5.0), "none"),
        ("plane_strain", "standard", "standard", MohrCoulomb(E, 0.3, 2.0, 30.0, 10.0), "none"),
        ("plane_strain", "gimp", "standard", VonMises(E, 0.3, 5.0), "none"),
        ("plane_strain", "cpdi", "cmpm", LinearElastic(E, 0.2), "none"),
        ("plane_strain", "standard", "standard", VonMises(E, 0.49, 5.0), "fbar"),
        ("axisymmetric", "standard", "standard", LinearElastic(E, 0.45), "fbar"),
        ("plane_strain", "standard", "cmpm", MohrCoulomb(E, 0.45, 2.0, 25.0, 5.0), "fbar"),
    ],
)
def test_tangent_is_the_derivative_of_the_finite_strain_internal_force(
    kin, basis, recovery, material, locking, rng
):
    """K v = d f_int / d(Δu) · v by central differences at a trial state with 10-30 %
    strains, a prestress and (for the plastic models) plastic points; with F-bar too."""
    from cmpm.locking import CellAverage

    k = get_kinematics(kin)
    grid = StructuredGrid.rectangle(1.0, 3.0, 0.0, 2.0, 4, 4, "q4")
    pts = MaterialPoints.fill(grid, k, density=1.0)
    pts.stress[:] = [-3.0, -5.0, -4.0, 1.0]
    prob = Problem(grid, pts, k, material, [PrescribedDisplacement(grid.nodes_on("bottom"), 1)])
    settings = Settings("knon", basis=basis, recovery=recovery, strain="finite", locking=locking)
    system = _system(prob, settings)
    if locking == "fbar":
        system.average = CellAverage.of(grid.locate(pts.position).cell, pts.volume)
    u0 = rng.normal(size=grid.n_dofs) * 0.04
    trial = system.evaluate(u0)
    assert trial.inverted == 0
    if not material.linear:
        assert np.any(trial.state["eps_q"] > 0)
    K = system.tangent(trial)
    v = rng.normal(size=grid.n_dofs)
    h = 1e-7
    fd = (system.evaluate(u0 + h * v).f_int - system.evaluate(u0 - h * v).f_int) / (2 * h)
    assert np.linalg.norm(K @ v - fd) < 1e-6 * np.linalg.norm(fd)
    if recovery == "standard" and material.symmetric_tangent and locking == "none":
        assert abs(spla.norm(K - K.T)) < 1e-10 * spla.norm(K) and system.symmetric


def _affine_problem(C, steps, stress0=None, basis="standard", pad=0, free_interior=False):
    """A 2 m square body on a grid padded by ``pad`` empty cells, every grid node (or only
    the grid's boundary nodes) moved by Δu = C x each step: the homogeneous deformation
    F = (I + C)^steps about the origin, the body's centre."""
    k = get_kinematics("plane_strain")
    h = 0.5
    lo, hi = -1.0 - pad * h, 1.0 + pad * h
    n = 4 + 2 * pad
    grid = StructuredGrid.rectangle(lo, hi, lo, hi, n, n, "q4")
    body = StructuredGrid.rectangle(-1.0, 1.0, -1.0, 1.0, 4, 4, "q4")
    pts = MaterialPoints.fill(body, k, density=1.0)
    stress = np.zeros((pts.n, 4)) if stress0 is None else np.tile(stress0, (pts.n, 1))
    pts = MaterialPoints(pts.position, pts.volume, stress, mass=pts.mass, domain=pts.domain)
    nodes = np.arange(grid.n_nodes)
    if free_interior:
        sides = ("left", "right", "top", "bottom")
        nodes = np.unique(np.concatenate([grid.nodes_on(s) for s in sides]))
    x = grid.nodes[nodes]
    du = x @ np.asarray(C).T
    bcs = [PrescribedDisplacement(nodes, c, du[:, c]) for c in (0, 1)]
    return Problem(grid, pts, k, LinearElastic(E, NU), bcs, n_steps=steps)


def _hencky(F):
    """Cauchy stress of Hencky elasticity (E, NU) for gradients F (5,) from rest."""
    De = LinearElastic(E, NU).elastic_tangent()
    b = fs.push(F[None], np.array([[1.0, 1.0, 1.0, 0.0]]))
    return (fs.log_strain(b) @ De.T) / fs.det5(F[None])[:, None]


def _power(C, steps):
    dF = np.eye(2) + np.asarray(C)
    F = np.linalg.matrix_power(dF, steps)
    return np.array([F[0, 0], F[0, 1], F[1, 0], F[1, 1], 1.0])


@pytest.mark.parametrize(
    ("basis", "locking"),
    [(b, "none") for b in ("standard", "gimp", "cpgimp", "cpdi", "cpdi2", "bspline")]
    + [("standard", "fbar")],
)
@pytest.mark.parametrize("recovery", ["standard", "cmpm"])
def test_a_homogeneous_deformation_is_reproduced_exactly(basis, locking, recovery):
    """Finite-strain patch test: stretch with simple shear, ~25 % strains in 8 steps; the
    stress and the volumes are exact at every point for every basis and recovery (and
    with F-bar, whose cell average of a uniform ΔJ is ΔJ)."""
    C = [[-0.03, 0.04], [0.01, 0.02]]
    steps = 8
    prob = _affine_problem(C, steps, basis=basis, pad=2)
    settings = Settings("knon", basis=basis, recovery=recovery, strain="finite", locking=locking)
    res = run(prob, settings)
    F = _power(C, steps)
    exact = _hencky(F)
    scale = np.abs(exact).max()
    assert np.allclose(res.points.stress, exact, rtol=0, atol=1e-10 * scale)
    assert np.allclose(res.points.state["F"], F, rtol=0, atol=1e-12)
    assert np.isclose(res.points.volume.sum(), 4.0 * fs.det5(F[None])[0], rtol=1e-12)
    eps = fs.log_strain(fs.push(F[None], np.array([[1.0, 1.0, 1.0, 0.0]])))
    assert np.allclose(res.points.strain, eps, rtol=0, atol=1e-12)


@pytest.mark.parametrize("recovery", ["standard", "cmpm"])
def test_newton_finds_the_homogeneous_state_with_free_interior_nodes(recovery):
    """Only the grid's boundary nodes are moved, in one step of 10-20 % strain: equilibrium
    puts the interior nodes on the affine field and the stress is Hencky's of F to
    round-off.  (One step: the points then sit at the cells' Gauss points, where the point
    quadrature of Σ_p ∇N_a v_p is exact; once they have moved it is not, and a uniform
    stress leaves an out-of-balance force at the free nodes — the MPM quadrature error.)"""
    C = [[-0.12, 0.09], [0.03, -0.18]]
    steps = 1
    prob = _affine_problem(C, steps, free_interior=True)
    res = run(prob, Settings("knon", recovery=recovery, strain="finite"))
    exact = _hencky(_power(C, steps))
    assert np.allclose(res.points.stress, exact, rtol=0, atol=1e-8 * np.abs(exact).max())
    assert res.steps[0].iterations <= 6 and res.steps[0].history[-1] < 1e-9


def test_a_prestressed_body_rotated_rigidly_carries_its_stress_round():
    """Objectivity: a rigid rotation by 60° in 12 steps rotates the stress, σ = Q σ0 Qᵀ,
    and leaves the volumes and the stress invariants unchanged."""
    theta = np.pi / 3 / 12
    c, s = np.cos(theta), np.sin(theta)
    C = [[c - 1.0, -s], [s, c - 1.0]]
    sig0 = np.array([-10.0, -4.0, -6.0, 3.0])
    prob = _affine_problem(C, 12, stress0=sig0, pad=2)
    res = run(prob, Settings("knon", strain="finite"))
    Q = np.linalg.matrix_power(np.array([[c, -s], [s, c]]), 12)
    S0 = np.array([[sig0[0], sig0[3]], [sig0[3], sig0[1]]])
    S = Q @ S0 @ Q.T
    exact = np.array([S[0, 0], S[1, 1], sig0[2], S[0, 1]])
    assert np.allclose(res.points.stress, exact, rtol=0, atol=1e-10 * 10)
    assert np.isclose(res.points.volume.sum(), 4.0, rtol=1e-12)


def test_small_strain_is_the_default_and_finite_strain_agrees_at_small_strains():
    base = build_cylinder(CylinderCase(stiffness="knon", bc="surface", steps=2, delta=1e-7))
    small = run(base, Settings("knon"))
    big = run(base, Settings("knon", strain="finite"))
    scale = np.abs(small.points.stress).max()
    assert Settings().strain == "small"
    assert np.allclose(big.points.stress, small.points.stress, rtol=0, atol=1e-5 * scale)


@pytest.mark.parametrize(
    ("key", "kwargs"),
    [
        ("solution", {"solution": "paper"}),
        ("use locking = 'fbar'", {"locking": "bbar"}),
        ("volume_update", {"volume_update": "linear"}),
        ("strain", {"strain": "large"}),  # the key itself
    ],
)
def test_what_finite_strain_cannot_do_is_refused(key, kwargs):
    strain = kwargs.pop("strain", "finite")
    with pytest.raises(CmpmInputError, match=key):
        Settings("knon", strain=strain, **kwargs)


def test_fbar_is_refused_in_small_strain_and_with_wide_bases():
    with pytest.raises(CmpmInputError, match="use locking = 'bbar'"):
        Settings("knon", locking="fbar")
    with pytest.raises(CmpmInputError, match="standard basis"):
        Settings("knon", locking="fbar", strain="finite", basis="gimp")


def test_an_inverting_step_fails_and_says_so():
    """A step that squashes the body flat cannot be equilibrated: the run fails with the
    inverted points named, after its cut-backs, never with NaN stresses."""
    from cmpm import SolverError

    C = [[0.0, 0.0], [0.0, -2.5]]  # halved once: still det ΔF = 1 - 1.25 < 0
    prob = _affine_problem(C, 1)
    with pytest.raises(SolverError, match="invert"):
        run(prob, Settings("knon", strain="finite", max_cutbacks=1))


def test_kconst_at_finite_strain_is_a_modified_newton_to_the_same_equilibrium():
    """The fixed initial stiffness is only a tangent: the residual is the finite-strain
    one, so kconst converges (more slowly) to knon's state."""
    from cmpm.problems.column import ColumnCase, run_column

    runs = {
        st: run_column(ColumnCase(cells=8, load="default", basis="cpdi", stiffness=st,
                                  strain="finite"))
        for st in ("kconst", "knon")
    }  # fmt: skip
    a, b = runs["kconst"].result, runs["knon"].result
    assert np.allclose(a.points.stress, b.points.stress, rtol=0, atol=1e-6 * 40.0)
    assert sum(s.iterations for s in a.steps) > sum(s.iterations for s in b.steps)


def test_stages_cannot_mix_small_and_finite_strain():
    from dataclasses import replace

    from cmpm.problem import Stage

    prob = _affine_problem([[-0.01, 0.0], [0.0, -0.01]], 1)
    later = Stage(1, prob.displacements, settings=Settings("knon", strain="small"))
    prob = replace(prob, stages=[later])
    with pytest.raises(CmpmInputError, match="same strain"):
        run(prob, Settings("knon", strain="finite"))


@pytest.mark.parametrize("recovery", ["standard", "cmpm"])
def test_an_axisymmetric_homogeneous_stretch_is_reproduced_exactly(recovery):
    """u_r = a r, u_z = b z per step: F = diag(1 + a, 1 + b) with the hoop stretch
    r/R = 1 + a, homogeneous; Hencky's stress at every point after 6 steps."""
    k = get_kinematics("axisymmetric")
    grid = StructuredGrid.rectangle(0.5, 3.5, -0.5, 2.5, 6, 6, "q4")  # one empty cell round
    pts = MaterialPoints.fill(grid, k, region=(1.0, 3.0, 0.0, 2.0), density=1.0)
    a, b, steps = 0.02, -0.04, 6
    du = grid.nodes * [a, b]
    nodes = np.arange(grid.n_nodes)
    bcs = [PrescribedDisplacement(nodes, c, du[:, c]) for c in (0, 1)]
    prob = Problem(grid, pts, k, LinearElastic(E, NU), bcs, n_steps=steps)
    res = run(prob, Settings("knon", recovery=recovery, strain="finite"))
    F = np.array([(1 + a) ** steps, 0.0, 0.0, (1 + b) ** steps, (1 + a) ** steps])
    exact = _hencky(F)
    assert np.allclose(res.points.stress, exact, rtol=0, atol=1e-10 * np.abs(exact).max())
    assert np.allclose(res.points.state["F"], F, rtol=0, atol=1e-12)


def test_weak_free_nodes_are_the_tail_touched_ones_and_never_prescribed():
    """Lumped volume below 1 % of a point's: a GIMP point whose domain barely reaches a
    node row; prescribed and surface-condition nodes are always kept."""
    import scipy.sparse as sparse

    from cmpm.solver.quasistatic import weak_free_nodes

    grid = StructuredGrid.rectangle(0.0, 4.0, 0.0, 4.0, 4, 4, "q4")
    h, l = 1.0, 0.25
    x = np.array([[1.5, 1.5], [2.5, 1.5], [1.5, 2.0 - l + 1e-4 * h]])  # the last one: a tail
    dom = np.zeros((3, 2, 2))
    dom[:, 0, 0] = dom[:, 1, 1] = l
    pts = MaterialPoints(x, np.full(3, 0.25), domain=dom)
    loc = grid.locate(pts.position)
    from cmpm.basis import get_basis

    inter = get_basis("gimp").interactions(grid, pts.position, loc.cell, loc.local, pts.domain)
    active = inter.touched_nodes(grid.n_nodes)
    weak = weak_free_nodes(inter, pts.volume, active, np.zeros(0, dtype=np.intp), None)
    row3 = np.flatnonzero(np.isclose(grid.nodes[:, 1], 3.0))
    assert weak.any() and set(np.flatnonzero(weak)) <= set(row3)
    assert not np.any(weak & ~active)
    held = weak_free_nodes(inter, pts.volume, active, 2 * np.flatnonzero(weak), None)
    assert not held.any()
    C = sparse.csr_matrix((np.ones(1), ([0], [2 * np.flatnonzero(weak)[0] + 1])),
                          shape=(1, grid.n_dofs))  # fmt: skip
    assert weak_free_nodes(inter, pts.volume, active, np.zeros(0, dtype=np.intp), C).sum() == (
        weak.sum() - 1
    )


@pytest.mark.slow
def test_the_deep_cantilever_converges_with_the_weak_node_retry_and_reports_it():
    """4 cells deep: one increment needs the retry without the tail-touched surface nodes;
    the run reaches the elastica within 3 % and says how much force it left out."""
    from cmpm.problems.cantilever import CantileverCase, run_cantilever

    r = run_cantilever(CantileverCase(cells=4))
    assert r.error < 0.03
    retried = [s for s in r.result.steps if s.weak_nodes]
    assert retried and all(0.0 < s.weak_load < 0.05 for s in retried)


def test_strength_reduction_at_finite_strain_needs_a_displacement_limit():
    """A slope can slump into a new equilibrium at finite strain, so the bisection on
    non-convergence alone would call a collapsed slope stable: refused up front."""
    from cmpm.strength import factor_of_safety

    prob = _affine_problem([[-0.01, 0.0], [0.0, -0.01]], 1)
    with pytest.raises(CmpmInputError, match="displacement limit"):
        factor_of_safety(prob, Settings("knon", strain="finite"))
