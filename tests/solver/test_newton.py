"""Newton-Raphson equilibrium: convergence, tangents, reactions, cut-backs, refusals."""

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
    SolverError,
    StructuredGrid,
    get_kinematics,
    run,
)
from cmpm.analytic.lame import LameCylinder
from cmpm.materials import MohrCoulomb, Tresca, VonMises
from cmpm.problems.cylinder import CylinderCase, build_cylinder
from cmpm.solver.newton import LINE_TRIALS, IncrementSystem, Trial, _line_search, residual_norm
from cmpm.solver.step import Method

E, NU, RHO = 1.0e4, 0.25, 2.0


def _block(element="q4", material=None, steps=3, nx=4, ny=6):
    """A plane-strain block under gravity: rollers on the sides, fixed base."""
    kin = get_kinematics("plane_strain")
    grid = StructuredGrid.rectangle(0.0, 2.0, 0.0, 3.0, nx, ny, element)
    pts = MaterialPoints.fill(grid, kin, density=RHO)
    bcs = [PrescribedDisplacement(grid.nodes_on(s), 0) for s in ("left", "right")]
    bcs += [PrescribedDisplacement(grid.nodes_on("bottom"), c) for c in (0, 1)]
    mat = material or LinearElastic(E, NU)
    return Problem(grid, pts, kin, mat, bcs, gravity=[0.0, -10.0 / steps], n_steps=steps)


def _plastic_cylinder(steps=3, delta=0.005, sigma_y=30.0):
    base = build_cylinder(CylinderCase(stiffness="knon", bc="surface", steps=steps, delta=delta))
    mat = VonMises(2500.0, 0.3, sigma_y)
    return Problem(
        base.grid, base.points, base.kinematics, mat, base.displacements, base.surfaces,
        n_steps=steps,
    )  # fmt: skip


@pytest.mark.parametrize("basis", ["standard", "gimp", "cpdi", "cpdi2", "bspline"])
@pytest.mark.parametrize("recovery", ["standard", "cmpm"])
def test_linear_elasticity_converges_in_one_iteration(basis, recovery):
    res = run(_block(), Settings("knon", basis=basis, recovery=recovery))
    for s in res.steps:
        assert s.iterations == 1 and s.history[-1] < 1e-12, (s.step, s.history)


def test_newton_on_linear_elasticity_is_the_paper_step_with_the_equilibrium_rhs():
    """One Newton iteration from the committed state is r = f_ext^{n+1} - f_int^n."""
    prob = _block(steps=4)
    a = run(prob, Settings("knon"))
    b = run(prob, Settings("knon", solution="paper", rhs="equilibrium"))
    assert np.allclose(a.points.stress, b.points.stress, rtol=0, atol=1e-10 * RHO * 10 * 3)
    assert np.allclose(a.points.position, b.points.position, rtol=0, atol=1e-13)


def _increment_system(problem, settings):
    from cmpm.solver.quasistatic import RunState
    from cmpm.solver.step import begin_step

    method = Method.prepare(problem, settings)
    st = RunState.initial(problem)
    stage = problem.all_stages[0]
    setup = begin_step(
        problem, stage, method, st.points, st.surface_markers, st.traction_markers, 1
    )
    g = problem.grid
    active = setup.basis.touched_nodes(g.n_nodes)
    strain = method.strain_operator.interactions(
        g, setup.basis, st.points.position, setup.location, active
    )
    f = np.zeros(g.n_dofs)
    return IncrementSystem(g, problem.kinematics, method, st.points, setup.basis, strain, f)


@pytest.mark.parametrize(
    ("recovery", "material", "locking"),
    [("cmpm", LinearElastic(2500.0, 0.35), "none"), ("cmpm", VonMises(2500.0, 0.35, 1.0), "none"),
     ("standard", VonMises(2500.0, 0.35, 1.0), "none"),
     ("standard", VonMises(2500.0, 0.45, 1.0), "bbar"),
     ("cmpm", MohrCoulomb(2500.0, 0.45, 1.0, 25.0, 5.0), "bbar")],
)  # fmt: skip
def test_tangent_is_the_derivative_of_the_internal_force(recovery, material, locking, rng):
    """K du = d f_int / d(Δu) · du by central differences, at a plastic trial state."""
    from cmpm.locking import CellAverage

    base = build_cylinder(CylinderCase(stiffness="knon", steps=1))
    prob = Problem(base.grid, base.points, base.kinematics, material, base.displacements)
    system = _increment_system(prob, Settings("knon", recovery=recovery, locking=locking))
    if locking == "bbar":
        cells = prob.grid.locate(prob.points.position).cell
        system.average = CellAverage.of(cells, prob.points.volume)
    u0 = rng.normal(size=prob.grid.n_dofs) * 2e-3
    trial = system.evaluate(u0)
    if not material.linear:
        assert np.any(trial.state["eps_q"] > 0)  # some points are plastic at u0
    K = system.tangent(trial)
    assert system.petrov_galerkin == (recovery == "cmpm")
    v = rng.normal(size=prob.grid.n_dofs)
    h = 1e-7
    fd = (system.evaluate(u0 + h * v).f_int - system.evaluate(u0 - h * v).f_int) / (2 * h)
    assert np.linalg.norm(K @ v - fd) < 1e-6 * np.linalg.norm(fd)
    if recovery == "cmpm":  # Petrov-Galerkin: not symmetric, and the solver is told so
        assert abs(spla.norm(K - K.T)) > 1e-3 * spla.norm(K) and not system.symmetric
    elif material.symmetric_tangent:
        assert abs(spla.norm(K - K.T)) < 1e-12 * spla.norm(K) and system.symmetric


def test_cmpm_strain_operator_converges_at_once_on_the_elastic_cylinder():
    res = run(
        build_cylinder(CylinderCase(stiffness="knon", bc="surface", steps=3)),
        Settings("knon", recovery="cmpm"),
    )
    assert all(s.iterations <= 2 and s.history[-1] < 1e-12 for s in res.steps)


def _orders(history, floor=1e-13):
    h = [x for x in history if x > floor]
    return [np.log(h[k + 1] / h[k]) / np.log(h[k] / h[k - 1]) for k in range(1, len(h) - 1)]


@pytest.mark.parametrize("recovery", ["standard", "cmpm"])
def test_newton_converges_quadratically_on_a_plastic_cylinder(recovery):
    res = run(_plastic_cylinder(), Settings("knon", recovery=recovery))
    assert np.any(res.points.state["eps_q"] > 0)
    orders = [o for s in res.steps for o in _orders(s.history)[-1:]]
    assert len(orders) == 3 and min(orders) >= 1.8, orders
    # the elastic tangent on the same problem converges only linearly: the test discriminates
    slow = run(_plastic_cylinder(), Settings("knon", recovery=recovery, tangent="elastic",
                                             max_iterations=200))  # fmt: skip
    assert max(o for s in slow.steps for o in _orders(s.history)[-3:]) < 1.5
    assert all(s.iterations > 8 for s in slow.steps[1:])
    assert np.allclose(slow.points.stress, res.points.stress, atol=1e-6)


@pytest.mark.parametrize(
    "material",
    [Tresca(2500.0, 0.3, 15.0), MohrCoulomb(2500.0, 0.3, 10.0, 20.0, 20.0),
     MohrCoulomb(2500.0, 0.3, 10.0, 20.0, 0.0)],
    ids=["tresca", "mc-associated", "mc-psi0"],
)  # fmt: skip
@pytest.mark.parametrize("recovery", ["standard", "cmpm"])
def test_piecewise_linear_surfaces_converge_exactly_once_the_active_set_settles(material, recovery):
    """Tresca and Mohr–Coulomb (perfectly plastic) make each return linear in its region,
    so the consistent tangent ends Newton in a few iterations at round-off; the elastic
    tangent needs many more (a non-associated tangent also exercises the non-symmetric
    solver path)."""
    base = _plastic_cylinder()
    prob = Problem(base.grid, base.points, base.kinematics, material, base.displacements,
                   base.surfaces, n_steps=3)  # fmt: skip
    res = run(prob, Settings("knon", recovery=recovery))
    assert np.any(res.points.state["eps_q"] > 0)
    assert all(s.iterations <= 5 and s.history[-1] < 1e-13 for s in res.steps)
    slow = run(prob, Settings("knon", recovery=recovery, tangent="elastic", max_iterations=200))
    assert sum(s.iterations for s in slow.steps) > 2 * sum(s.iterations for s in res.steps)


def test_reactions_balance_the_weight_of_the_block():
    prob = _block(steps=3)
    res = run(prob, Settings("knon", recovery="cmpm"))
    weight = RHO * 10.0 * 2.0 * 3.0  # ρ g × area [kN per unit thickness]
    for s in res.steps:
        R = s.reactions
        assert abs(R[:, 1].sum() - weight * s.load_factor / 3) < 1e-9 * weight
        assert abs(R[:, 0].sum()) < 1e-9 * weight  # the two side rollers balance
        assert np.all(R[prob.grid.nodes_on("top"), 1] == 0)


def test_cylinder_reactions_balance_and_give_the_lame_pressure():
    case = CylinderCase(stiffness="knon", bc="surface", steps=1, cells_r=18)
    res = run(build_cylinder(case), Settings("knon"))
    s = res.steps[0]
    R = s.reactions
    scale = np.abs(R).max()
    assert abs(R[:, 1].sum()) < 1e-9 * scale  # axial: top and bottom rollers balance
    lame = LameCylinder(case.ri, case.re, case.E, case.nu)
    p = -lame.stress_displacement_driven(np.array([case.ri]), case.delta)[0, 0]
    force = p * case.ri * case.h  # per radian, one cell high
    assert abs(s.surface_reactions[0].sum() - force) < 0.01 * force


def test_a_step_that_does_not_converge_is_cut_and_redone():
    res = run(_plastic_cylinder(steps=2, delta=0.01), Settings("knon", max_iterations=3))
    assert max(s.substeps for s in res.steps) > 1
    assert res.steps[-1].load_factor == pytest.approx(2.0, abs=1e-15)
    ref = run(_plastic_cylinder(steps=2, delta=0.01), Settings("knon"))
    assert max(s.substeps for s in ref.steps) == 1
    # the cut path is another load path for a history-dependent material: close, not equal
    assert np.allclose(res.points.stress, ref.points.stress, atol=0.05 * 30.0)


def test_a_singular_plastic_tangent_cuts_the_step_and_an_elastic_one_fails(monkeypatch):
    import cmpm.solver.newton as newton

    real, calls, fail_at = newton.check_residual, [], [2]

    def fails_once(name, residual, tolerance, limit=1e-6):
        calls.append(name)
        if len(calls) == fail_at[0]:  # 2: a plastic tangent in the first step
            raise SolverError("solver 'x' left a relative residual of 1e-3: singular")
        real(name, residual, tolerance, limit)

    monkeypatch.setattr(newton, "check_residual", fails_once)
    res = run(_plastic_cylinder(steps=2, delta=0.01), Settings("knon"))
    assert res.steps[0].substeps == 2 and res.steps[-1].load_factor == pytest.approx(2.0)
    calls.clear()
    fail_at[0] = 1
    with pytest.raises(SolverError, match="singular") as exc:  # elastic: not supported
        run(_block(material=None, steps=1), Settings("knon"))
    assert "no equilibrium" not in str(exc.value)


def _inexact_factors(monkeypatch, eta):
    """Every factor's solves miss by a fixed offset, eta × its first solution: a relative
    residual of eta that iterative refinement cannot reduce (as near a mechanism)."""
    import cmpm.solver.newton as newton

    real = newton._factor

    def factor(system, con, K):
        fac = real(system, con, K)
        inner, offset = fac._apply, []

        def apply(f):
            x = np.asarray(inner(f))
            if not offset:
                offset.append(eta * x)
            return x + offset[0]

        fac._apply = apply
        return fac

    monkeypatch.setattr(newton, "_factor", factor)


def test_an_inexact_plastic_correction_still_reaches_equilibrium(monkeypatch):
    exact = run(_plastic_cylinder(steps=2, delta=0.01), Settings("knon"))
    _inexact_factors(monkeypatch, 1e-5)  # above the 1e-6 a linear solve must reach
    res = run(_plastic_cylinder(steps=2, delta=0.01), Settings("knon"))
    assert np.any(res.points.state["eps_q"] > 0)
    assert all(s.history[-1] <= 1e-9 and s.substeps == 1 for s in res.steps)
    np.testing.assert_allclose(res.points.stress, exact.points.stress, atol=1e-6)
    with pytest.raises(SolverError, match="singular"):  # an elastic stiffness: checked strictly
        run(_block(steps=1), Settings("knon"))


def test_a_step_that_cannot_converge_fails_with_its_history():
    with pytest.raises(SolverError, match=r"step 1: no equilibrium at load factor 1 .*residuals"):
        run(_plastic_cylinder(steps=2, delta=0.01), Settings("knon", max_iterations=1,
                                                             max_cutbacks=0))  # fmt: skip


def test_what_cannot_run_under_newton_is_refused_with_the_alternative():
    with pytest.raises(CmpmInputError, match="quartic17"):
        run(_block("q8"), Settings("knon", recovery="cmpm"))
    run(_block("q8"), Settings("knon", recovery="cmpm", recovery_options={"q8": "quartic17"}))
    with pytest.raises(CmpmInputError, match="double mapping"):
        Settings("knon", recovery="dm")
    with pytest.raises(CmpmInputError, match="Gauss mapping"):
        Settings("knon", integration="gauss")
    with pytest.raises(CmpmInputError, match="rhs"):
        Settings("knon", rhs="equilibrium")
    with pytest.raises(CmpmInputError, match="von_mises need solution = 'newton'"):
        run(_plastic_cylinder(), Settings("knon", solution="paper"))


def test_kconst_under_newton_is_a_modified_newton_to_the_same_equilibrium():
    prob = _block(steps=2)
    a = run(prob, Settings("kconst", max_iterations=200))
    b = run(prob, Settings("knon"))
    assert np.allclose(a.points.stress, b.points.stress, rtol=0, atol=1e-7 * RHO * 30)
    assert all(s.iterations >= 1 for s in a.steps)


@pytest.mark.parametrize("recovery", ["standard", "cmpm"])
def test_bbar_passes_the_patch_test_and_is_linear_in_one_iteration(recovery, rng):
    """A homogeneous field is reproduced exactly (the cell average of a constant volumetric
    strain is itself) and linear elasticity needs one iteration."""
    kin = get_kinematics("plane_strain")
    grid = StructuredGrid.rectangle(0.0, 2.0, 0.0, 1.5, 4, 3, "q4")
    pts = MaterialPoints.fill(grid, kin, per_cell=3, placement="regular")
    G = rng.normal(size=(2, 2)) * 1e-3
    u = grid.nodes @ G.T
    edge = np.unique(np.concatenate([grid.nodes_on(s) for s in ("left", "right", "bottom", "top")]))
    bcs = [PrescribedDisplacement(edge, c, u[edge, c]) for c in (0, 1)]
    prob = Problem(grid, pts, kin, LinearElastic(1.0e4, 0.49), bcs)
    res = run(prob, Settings("knon", recovery=recovery, locking="bbar"))
    s = res.steps[0]
    exact = np.array([G[0, 0], G[1, 1], 0.0, G[0, 1] + G[1, 0]])
    assert s.iterations == 1 and np.allclose(s.dstrain, exact, atol=1e-13)


def test_bbar_is_refused_where_it_cannot_act():
    with pytest.raises(CmpmInputError, match="standard basis"):
        Settings("knon", basis="gimp", locking="bbar")
    with pytest.raises(CmpmInputError, match="newton"):
        Settings("knon", solution="paper", locking="bbar")


class _Coupled:
    """Constraints whose Tᵀ sums DOFs of both signs (a sliding surface's markers)."""

    T = np.array([[1.0, 0.0], [-1.0, 1.0], [0.0, 1.0]])  # (n_dof, n_unknowns)

    def reduce_vector(self, r):
        return self.T.T @ r


class _Valley:
    """evaluate(Δu) of a 1-unknown problem along d = 1: the trial inverts points for
    Δu > ``inverts``, else its residual is (Δu − ``root``) on every DOF."""

    def __init__(self, inverts, root):
        self.inverts, self.root, self.calls = inverts, root, 0

    def evaluate(self, du):
        self.calls += 1
        z = np.zeros((1, 4))
        if du[0] > self.inverts:  # as solver.finite's inverted trial: an infinite residual
            inf = np.full(3, np.inf)
            t = Trial(du, z, z, {}, np.zeros((4, 4)), inf, inf)
            t.inverted = 1
            return t
        return Trial(du, z, z, {}, np.zeros((4, 4)), np.zeros(3), np.full(3, du[0] - self.root))


def _search(system, du0=0.0):
    trial, d = system.evaluate(np.full(3, du0)), np.ones(3)
    return _line_search(system, _Coupled(), trial, d, system.evaluate(trial.du + d))


def test_the_least_finite_residual_is_taken_past_corrections_that_invert_points():
    # α = 1 and 1/2 invert, every shorter step raises the residual: the least finite one.
    # Tᵀ r of an infinite residual is inf − inf = NaN through coupling constraints, and
    # a NaN "least so far" had kept the inverting step (the footing at 0.92 B failed)
    system = _Valley(inverts=0.3, root=-5.0)
    alpha, cand = _search(system)
    assert alpha == 2.0**-7 and not cand.inverted
    assert system.calls == 1 + LINE_TRIALS  # the start, then α = 1 … 2⁻⁷: no more


def test_a_shorter_step_that_decreases_the_residual_is_taken_past_inverting_ones():
    alpha, cand = _search(_Valley(inverts=0.3, root=0.2))  # φ(1/4) = φ(0)/4
    assert alpha == 0.25 and not cand.inverted


def test_without_a_sufficient_decrease_the_least_residual_is_taken():
    # the root at 0.75·2⁻⁸: no α ≥ 2⁻⁷ decreases φ, the smallest comes closest
    system = _Valley(inverts=np.inf, root=0.75 * 2.0**-8)
    alpha, _ = _search(system)
    assert alpha == 2.0**-7 and system.calls == 1 + LINE_TRIALS


def test_an_inverting_trial_has_an_infinite_residual_norm_through_coupled_constraints():
    # Tᵀ r of an infinite residual is inf − inf = NaN, which no comparison ranks
    alpha, cand = _search(_Valley(inverts=-2.0 + 2.0**-9, root=0.0), du0=-2.0)
    assert alpha == 1.0 and cand.inverted and residual_norm(_Coupled(), cand) == np.inf
