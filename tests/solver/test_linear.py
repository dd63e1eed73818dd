"""The linear-solver layer: an automatically chosen solver that fails falls back."""

import logging

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import cmpm.solver.linear as linear
from cmpm import kernels
from cmpm.solver.linear import Factorization, factorize


def _spd(n=40, seed=0):
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, density=0.1, random_state=rng)
    return sp.csr_matrix(A @ A.T + n * sp.eye(n)), rng.normal(size=n)


def test_a_failing_automatic_choice_falls_back_to_superlu_once_logged(caplog):
    K, f = _spd()
    stalls = lambda rhs: np.zeros_like(rhs)  # noqa: E731 - an iterative solve that stalls
    linear._WARNED.clear()
    fac = Factorization(K, "pyamg", True, stalls, fallback=True)
    with caplog.at_level(logging.WARNING):
        u, res = fac.solve(f)
        fac.solve(2 * f)
    assert res < 1e-12 and np.allclose(K @ u, f) and fac.name == "superlu"
    assert caplog.text.count("chosen by auto") == 1  # said once
    explicit = Factorization(K, "pyamg", True, stalls, fallback=False)
    _, res = explicit.solve(f)  # a solver the user named is not replaced silently
    assert res > 0.5 and explicit.name == "pyamg"


def test_auto_solves_to_the_reference_and_marks_its_choice_replaceable():
    K, f = _spd(seed=1)
    ref = factorize(K, "superlu").solve(f)[0]
    fac = factorize(K, "auto")
    u, res = fac.solve(f)
    assert res < 1e-8 and np.allclose(u, ref, rtol=1e-8, atol=1e-10)
    assert fac._fallback or fac.name == "superlu"


def test_an_inaccurate_direct_factor_is_refined_to_the_residual_limit():
    # the factor of a slightly perturbed matrix (as after perturbed pivots): its plain
    # solve misses the limit, iterative refinement against K reaches it in a few steps
    K, f = _spd(seed=2)
    shift = 1e-3 * float(K.diagonal().mean())
    lu = spla.splu((K + shift * sp.eye(K.shape[0])).tocsc())
    plain = lu.solve(f)
    assert np.linalg.norm(K @ plain - f) / np.linalg.norm(f) > linear.RESIDUAL_LIMIT
    fac = Factorization(K, "pardiso-sym", True, lu.solve)
    u, res = fac.solve(f)
    assert res <= linear.RESIDUAL_LIMIT and fac.name == "pardiso-sym"
    assert np.allclose(u, spla.spsolve(K.tocsc(), f), rtol=1e-5)


# -- the solver object: every path to the reference, reuse and its invalidation -------------
import pytest  # noqa: E402

from cmpm.solver.linear import LinearSolver, available_solvers  # noqa: E402
from tests.conftest import column_problem  # noqa: E402

DIRECT = [n for n in ("superlu", "pardiso", "cholmod") if n in available_solvers()]
ALL = [*DIRECT, *(["pyamg"] if "pyamg" in available_solvers() else [])]


def _stiffness(n=12, seed=0):
    """A reduced plane-strain Q4 stiffness (SPD, base fixed) and a load."""
    from cmpm.basis.base import BASES
    from cmpm.grid.structured import StructuredGrid
    from cmpm.kinematics import get_kinematics
    from cmpm.materials import LinearElastic
    from cmpm.points import MaterialPoints
    from cmpm.stiffness import STIFFNESS

    g = StructuredGrid.rectangle(0.0, 1.0, 0.0, 1.0, n, n, "q4")
    kin = get_kinematics("plane_strain")
    pts = MaterialPoints.fill(g, kin)
    st = STIFFNESS.get("kconst")
    mat = LinearElastic(1e4, 0.3)
    st.prepare(g, pts, kin, mat, BASES.get("standard"))
    K, _, _ = st.matrix(g, pts, g.locate(pts.position), None, kin, mat)
    base = g.nodes_on("bottom")
    free = np.setdiff1d(np.arange(g.n_dofs), np.r_[2 * base, 2 * base + 1])
    rng = np.random.default_rng(seed)
    return sp.csr_matrix(K[free][:, free]), rng.normal(size=free.size)


def _relerr(u, ref):
    return float(np.linalg.norm(u - ref) / np.linalg.norm(ref))


@pytest.mark.parametrize("name", ALL)
def test_every_solver_path_gives_the_reference_solution(name):
    """SPD, symmetric indefinite and non-symmetric matrices, each against a dense solve."""
    K, f = _stiffness()
    n = K.shape[0]
    rng = np.random.default_rng(3)
    shift = sp.diags(np.where(np.arange(n) % 7 == 0, -2.0 * K.diagonal(), 0.0))
    indefinite = sp.csr_matrix(K + shift)  # symmetric, some negative eigenvalues
    skew = sp.csr_matrix(K + 0.05 * sp.diags(K.diagonal()[1:] * rng.uniform(0, 1, n - 1), 1))
    cases = [("spd", K, True), ("non-symmetric", skew, False)]
    if name != "pyamg":  # CG needs definiteness; CHOLMOD falls back to SuperLU
        cases.append(("indefinite", indefinite, True))
    ls = LinearSolver(name, tolerance=1e-14)
    for label, A, sym in cases:
        ref = np.linalg.solve(A.toarray(), f)
        u, res = ls.factorize(A, symmetric=sym).solve(f)
        assert _relerr(u, ref) < 1e-10, (name, label, _relerr(u, ref), res)


@pytest.mark.parametrize("name", ALL)
def test_the_same_matrix_reuses_its_factor(name):
    K, f = _stiffness()
    ls = LinearSolver(name, tolerance=1e-14)
    a = ls.factorize(K)
    b = ls.factorize(sp.csr_matrix(K, copy=True))  # equal entries, another object
    assert a is b and ls.stats["reuses"] == 1 and ls.stats["factorizations"] == 1
    c = ls.factorize(K * 2.0)  # other values: a new factor, and it solves the new matrix
    assert c is not a and ls.stats["factorizations"] == 2
    assert _relerr(c.solve(f)[0], np.linalg.solve(2.0 * K.toarray(), f)) < 1e-10


@pytest.mark.parametrize("name", [n for n in DIRECT if n != "superlu"])
def test_the_ordering_is_kept_while_the_pattern_is_and_redone_when_it_changes(name):
    K, _ = _stiffness()
    ls = LinearSolver(name)
    ls.factorize(K)
    scaled = K.copy()
    scaled.data *= 3.0  # the same pattern, other values
    ls.factorize(scaled)
    assert ls.stats["analyses"] == 1 and ls.stats["factorizations"] == 2
    bigger, g = _stiffness(n=13)  # another pattern
    u, _ = ls.factorize(bigger).solve(g)
    assert ls.stats["analyses"] == 2
    assert _relerr(u, np.linalg.solve(bigger.toarray(), g)) < 1e-10


@pytest.mark.parametrize("name", DIRECT)
def test_an_older_factor_still_solves_its_own_matrix(name):
    """Pardiso keeps one factor per handle: a factor overwritten by a later matrix must
    refactorise itself rather than solve with the other matrix's factor."""
    K, f = _stiffness()
    ls = LinearSolver(name)
    first = ls.factorize(K)
    second = ls.factorize(K * 5.0)
    u1, _ = first.solve(f)
    u2, _ = second.solve(f)
    ref = np.linalg.solve(K.toarray(), f)
    assert _relerr(u1, ref) < 1e-10 and _relerr(u2, ref / 5.0) < 1e-10


@pytest.mark.skipif("pardiso" not in available_solvers(), reason="pypardiso not installed")
def test_pardiso_uses_cholesky_for_spd_and_the_indefinite_type_otherwise():
    K, f = _stiffness()
    ls = LinearSolver("pardiso")
    assert ls.factorize(K).name == "pardiso-spd"
    n = K.shape[0]
    shift = sp.diags(np.where(np.arange(n) % 5 == 0, -3.0 * K.diagonal(), 0.0))
    A = sp.csr_matrix(K + shift)
    fac = ls.factorize(A)
    u, _ = fac.solve(f)
    assert fac.name == "pardiso-sym" and _relerr(u, np.linalg.solve(A.toarray(), f)) < 1e-10
    assert ls.factorize(A, symmetric=False).name == "pardiso"


def _column_run(solver, stiffness, steps=4, solution=None):
    from cmpm import Settings, run

    extra = {} if solution is None else {"solution": solution}
    return run(column_problem(steps), Settings(stiffness=stiffness, solver=solver, **extra))


@pytest.mark.parametrize("name", DIRECT)
def test_a_kconst_run_factorises_once_and_matches_fresh_solves(name, monkeypatch):
    res = _column_run(name, "kconst")
    counts = [s.linear for s in res.steps]
    assert sum(c["factorizations"] for c in counts) == 1
    assert all(c["reuses"] == 1 for c in counts[1:])
    with monkeypatch.context() as m:  # the reference: nothing kept, a fresh solve per step
        m.setattr(linear, "_same_matrix", lambda a, b: False)
        m.setattr(LinearSolver, "reduce", lambda self, K, con, *_, **__: con.reduce_matrix(K))
        ref = _column_run(name, "kconst")
    assert [s.linear["factorizations"] for s in ref.steps] == [1] * len(ref.steps)
    for a, b in zip(res.steps, ref.steps, strict=True):
        assert np.allclose(a.du, b.du, rtol=1e-12, atol=1e-16)
    knon = _column_run(name, "knon")  # a new matrix every step, on one pattern
    counts = [s.linear for s in knon.steps]
    assert [c["factorizations"] for c in counts] == [1] * len(counts)
    if name != "superlu":
        assert sum(c["analyses"] for c in counts) == 1


@pytest.mark.parametrize(("stiffness", "solution"), [("knon", "paper"), ("knon", "newton"),
                                                   ("kconst", "paper")])  # fmt: skip
def test_a_re_assembled_stiffness_is_not_held_into_the_next_step(stiffness, solution, monkeypatch):
    """knon: once a step is solved its reduced matrix is never factorised again, so the
    run lets it go before the new points are made (~110 MB at 10⁶ points); kconst keeps
    its one matrix (and factor) for every step."""
    import gc
    import weakref

    from cmpm import Settings
    from cmpm.solver.quasistatic import steps

    problem = column_problem(3)
    seen: list[weakref.ref[sp.csr_matrix]] = []
    original = LinearSolver.factorize

    def spy(self, K, *args, **kwargs):  # type: ignore[no-untyped-def]
        seen.append(weakref.ref(K))
        return original(self, K, *args, **kwargs)

    monkeypatch.setattr(LinearSolver, "factorize", spy)
    for res, _ in steps(problem, Settings(stiffness=stiffness, solution=solution)):
        del res
        gc.collect()
        alive = [r() is not None for r in seen]
        assert any(alive) == (stiffness == "kconst"), alive


def test_a_stiffness_strategy_that_keeps_its_matrix_is_never_spent(monkeypatch):
    """A registered strategy that returns one matrix for the run and does not say it is
    ``fresh`` is not spent: its matrix is not compacted into, and the paper-mode run
    equals kconst's step for step."""
    from cmpm.stiffness import STIFFNESS, KConst

    class Kept:  # kconst's matrix under another name, silent about ``fresh``
        name = "kept"

        def __init__(self) -> None:
            self.inner = KConst()

        def prepare(self, *args):  # type: ignore[no-untyped-def]
            self.inner.prepare(*args)

        def matrix(self, *args):  # type: ignore[no-untyped-def]
            return self.inner.matrix(*args)

    monkeypatch.setitem(STIFFNESS._items, "kept", Kept)
    ref = _column_run("superlu", "kconst", steps=3, solution="paper")
    got = _column_run("superlu", "kept", steps=3, solution="paper")
    for a, b in zip(ref.steps, got.steps, strict=True):
        assert np.array_equal(a.du, b.du)


def test_the_kept_reduced_matrix_follows_the_free_dofs():
    """A kconst stiffness reduced for one set of free DOFs is not reused for another."""
    from cmpm.constraints import StepConstraints

    K, _ = _stiffness(n=6)
    n = K.shape[0]
    active = np.ones(n // 2, dtype=bool)
    ls = LinearSolver("superlu")
    a = StepConstraints(n, np.array([0, 1]), np.zeros(2), active)
    b = StepConstraints(n, np.array([0, 1, 2]), np.zeros(3), active)
    Ra = ls.reduce(K, a)
    assert ls.reduce(K, a) is Ra  # same K, same free DOFs: kept
    Rb = ls.reduce(K, b)
    assert Rb.shape[0] == Ra.shape[0] - 1
    assert (Rb != b.reduce_matrix(K)).nnz == 0
    assert ls.reduce(K.copy(), a) is not Ra  # another matrix object: reduced again
    ls.factorize(Ra)
    ls.factorize(Rb)
    assert ls.stats["factorizations"] == 2 and ls.stats["reuses"] == 0


def test_the_reduction_map_follows_the_pattern_and_the_free_dofs():
    """A new K on the same pattern is reduced by the kept map; another pattern or free set
    builds a new one; every reduction equals slicing."""
    from cmpm.constraints import StepConstraints

    K, _ = _stiffness(n=5)
    n = K.shape[0]
    active = np.ones(n // 2, dtype=bool)
    ls = LinearSolver("superlu")
    a = StepConstraints(n, np.array([0, 3]), np.zeros(2), active)
    b = StepConstraints(n, np.array([1, 2, 7]), np.zeros(3), active)
    K2 = K.copy()
    K2.data = np.random.default_rng(0).normal(size=K.nnz)  # same pattern, other values
    other = sp.csr_matrix(K + sp.eye(n, k=5))  # another pattern
    for A, con in [(K, a), (K2, a), (K2, b), (other, b), (K, a)]:
        R = ls.reduce(A, con)
        assert R.has_sorted_indices
        assert abs(R - con.reduce_matrix(A)).max() == 0.0


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_a_spent_stiffness_holds_its_reduced_matrix_in_its_own_storage(backend):
    """``consume``: K_ff is compacted into the data of a K that is not used again
    (compiled kernels), equal to the gather; without numba it is the gather itself."""
    from cmpm import kernels
    from cmpm.constraints import StepConstraints

    if backend == "numba" and not kernels.numba_available():
        pytest.skip("numba not installed")
    K, _ = _stiffness(n=6)
    n = K.shape[0]
    active = np.ones(n // 2, dtype=bool)
    con = StepConstraints(n, np.array([0, 1, 5, 6, 17]), np.zeros(5), active)
    ref = con.reduce_matrix(K)
    with kernels.use(backend):
        ls = LinearSolver("superlu")
        for _ in range(2):  # a new map, then the kept one
            spent = K.copy()
            R = ls.reduce(spent, con, consume=True)
            assert R.has_sorted_indices and abs(R - ref).max() == 0.0
            assert np.shares_memory(R.data, spent.data) == (backend == "numba")
        kept = ls.reduce(K, con)  # not consumed: K untouched, a gathered copy
        assert abs(kept - ref).max() == 0.0 and not np.shares_memory(kept.data, K.data)


def test_surface_constraints_reduce_to_the_products_and_selections_are_gathered():
    """With surface constraints the reduction equals Tᵀ K_ff T: by the products when the
    constraints couple DOFs, by the kept gather map when each sets one DOF alone."""
    from cmpm.constraints import StepConstraints

    K, _ = _stiffness(n=5)
    n = K.shape[0]
    active = np.ones(n // 2, dtype=bool)
    rng = np.random.default_rng(3)
    coupled = sp.csr_matrix(rng.normal(size=(2, n)) * (rng.uniform(size=(2, n)) < 0.1))
    single = sp.csr_matrix((2.0 * np.ones(3), ([0, 1, 2], [4, 9, 13])), shape=(3, n))
    ls = LinearSolver("superlu")
    K2 = K.copy()
    K2.data = rng.normal(size=K.nnz)
    for C in (coupled, single):
        con = StepConstraints(n, np.array([0, 1]), np.zeros(2), active, C, np.ones(C.shape[0]))
        assert con.T is not None
        for A in (K, K2, K):
            R = ls.reduce(A, con)
            ref = con.reduce_matrix(A)
            assert R.shape == ref.shape and R.has_sorted_indices
            assert abs(R - ref).max() <= 1e-14 * abs(ref).max()
        gathered = ls._map is not None and ls._map[0] == con.free[con.keep].tobytes()
        assert gathered == (C is single)


def test_the_product_plan_equals_the_sparse_products_and_follows_k_free_and_t():
    """Coupling constraints: Tᵀ K_ff T by the kept plan equals the sparse products for new
    values on K's pattern; a new T (other weights), free set or pattern builds a new plan."""
    from cmpm.constraints import StepConstraints

    K, _ = _stiffness(n=6)
    n = K.shape[0]
    active = np.ones(n // 2, dtype=bool)
    rng = np.random.default_rng(11)

    def coupling(seed: int) -> sp.csr_matrix:
        # markers between nodes: each row couples 2-4 DOFs (a master and its others)
        r = np.random.default_rng(seed)
        rows = [r.choice(np.arange(4, n), size=r.integers(2, 5), replace=False) for _ in range(3)]
        C = sp.lil_matrix((3, n))
        for i, cols in enumerate(rows):
            C[i, cols] = r.uniform(0.2, 1.0, size=cols.size)
        return sp.csr_matrix(C)

    ls = LinearSolver("superlu")
    K2 = K.copy()
    K2.data = rng.normal(size=K.nnz)
    other = sp.csr_matrix(K + sp.eye(n, k=7))
    cases = [(K, 1, [0, 1]), (K2, 1, [0, 1]), (K2, 2, [0, 1]), (K2, 2, [0, 1, 3]),
             (other, 2, [0, 1, 3])]  # fmt: skip
    plans = []
    for A, seed, fixed in cases:
        C = coupling(seed)
        con = StepConstraints(n, np.array(fixed), np.zeros(len(fixed)), active, C, np.ones(3))
        assert con.T is not None and len(set(np.diff(con.T.indptr))) > 1  # coupled rows
        R = ls.reduce(A, con)
        ref = con.reduce_matrix(A)
        assert R.shape == ref.shape and R.has_sorted_indices
        assert abs(R - ref).max() <= 1e-13 * abs(ref).max()
        plans.append(ls._plan)
    assert plans[1] is plans[0]  # new values on the same pattern: the same plan
    assert all(plans[i] is not plans[i - 1] for i in (2, 3, 4))  # T, free set, pattern


def _two_masters(seed):
    """A small stiffness, its free DOFs (all but two) and the rows of a T that keeps all
    but the last two of them: (K, rng, free, n_kept, rows) — the kept rows once each, then
    three entries of the first master row and one of the second."""
    K, _ = _stiffness(n=4)
    free = np.arange(2, K.shape[0])
    nk = free.size - 2
    rows = np.concatenate([np.arange(nk), [nk, nk, nk, nk + 1]])
    return K, np.random.default_rng(seed), free, nk, rows


def test_the_product_plan_handles_any_numbering_of_t_and_its_exact_zeros():
    """The general path (T's kept columns not ascending, explicit zeros, an empty row)."""
    from cmpm.solver.linear import _ProductPlan, _reduction_map

    K, rng, free, nk, rows = _two_masters(5)
    nf = free.size
    cols = np.concatenate([rng.permutation(nk), [0, 3, 5, 1]])
    vals = np.concatenate([np.ones(nk), [0.3, 0.0, -0.7, 0.0]])  # row nk+1: only a zero
    T = sp.csr_matrix((vals, (rows, cols)), shape=(nf, nk))
    T.sort_indices()
    Kff = K[free][:, free]
    tied = T.tolil()
    tied[1, :] = 0.0
    tied[1, T.indices[T.indptr[0]]] = 1.0  # two unit rows on one column: DOFs tied equal
    for A in (T, sp.csr_matrix(tied)):
        A.sort_indices()
        plan = _ProductPlan(K, free.tobytes(), A, _reduction_map(K, free))
        R = plan.apply(K)
        ref = (A.T @ Kff @ A).tocsr()
        assert R.has_sorted_indices
        assert abs(R - ref).max() <= 1e-13 * abs(ref).max()


@pytest.mark.parametrize("numbering", ["ascending", "permuted"])
def test_a_t_of_the_same_structure_reweights_the_plan_and_any_other_rebuilds_it(numbering):
    """A new T with the pattern and unit rows of the plan's (the next step's markers on
    the same cells) is planned by its weights alone; a weight that becomes an exact zero,
    or a single weight that becomes 1 (a unit row), changes the structure: a new plan.
    Every reduction equals the sparse products."""
    from cmpm.solver.linear import _ProductPlan, _reduction_map

    K, rng, free, nk, rows = _two_masters(8)
    nf = free.size
    kept = np.arange(nk) if numbering == "ascending" else rng.permutation(nk)
    # the last two rows are masters: one spread over three kept DOFs, one on a single
    # kept DOF with a weight that is not 1
    cols = np.concatenate([kept, [0, 3, 5, 2]])
    Kff = K[free][:, free]

    def t_of(w: list[float]) -> sp.csr_matrix:
        T = sp.csr_matrix((np.concatenate([np.ones(nk), w]), (rows, cols)), shape=(nf, nk))
        T.sort_indices()
        return T

    plan = _ProductPlan(K, free.tobytes(), t_of([0.3, -0.2, 0.6, 0.5]), _reduction_map(K, free))
    for w, same in [([0.4, -0.1, 0.7, 0.8], True), ([0.4, 0.0, 0.7, 0.8], False),
                    ([0.4, -0.1, 0.7, 1.0], False)]:  # fmt: skip
        T = t_of(w)
        new = plan.reweighted(T)
        assert (new is not None) == same
        if new is None:
            new = _ProductPlan(K, free.tobytes(), T, _reduction_map(K, free))
        else:
            assert new.b_src is plan.b_src and new.applies(K, free.tobytes(), T)
        ref = (T.T @ Kff @ T).tocsr()
        assert abs(new.apply(K) - ref).max() <= 1e-13 * abs(ref).max()


def _plan_arrays(plan) -> dict:
    """A product plan's index and weight arrays and those of its upper part."""
    out = {k: v for k, v in vars(plan).items() if isinstance(v, np.ndarray)}
    up = plan._upper_part()
    if up is not None:
        out.update({f"up_{k}": v for k, v in up.items() if isinstance(v, np.ndarray)})
    out["dense"], out["up"] = plan.dense, None if up is None else up["dense"]
    return out


@pytest.mark.skipif(not kernels.numba_available(), reason="numba not installed")
@pytest.mark.parametrize("case", ["coupled", "plain_extra", "permuted", "tied"])
def test_the_compiled_product_plan_is_the_numpy_plan_array_for_array(case):
    """The compiled plan (counted, then filled in one merge) holds the numpy plan's arrays,
    value for value and dtype for dtype, for T's kept DOFs ascending (markers coupling
    DOFs; a master row whose products land only on plain entries), permuted, and two unit
    rows on one column; so the reductions are the same bits."""
    from cmpm.solver.linear import _ProductPlan, _reduction_map

    if case in ("coupled", "plain_extra"):
        K, rng, free, nk, rows = _two_masters(21)
        nf = free.size
        # plain_extra: the masters spread onto kept DOFs next to each other, whose
        # products are entries of K_ff's pattern already (no new key)
        spread = [0, 3, 5, 1] if case == "coupled" else [0, 1, 0, 1]
        cols = np.concatenate([np.arange(nk), spread])
        vals = np.concatenate([np.ones(nk), rng.uniform(0.2, 0.9, size=4)])
    else:
        K, rng, free, nk, rows = _two_masters(22)
        nf = free.size
        cols = np.concatenate([rng.permutation(nk), [0, 3, 5, 1]])
        vals = np.concatenate([np.ones(nk), [0.3, 0.0, -0.7, 0.4]])
    T = sp.csr_matrix((vals, (rows, cols)), shape=(nf, nk))
    if case == "tied":
        tied = T.tolil()
        tied[1, :] = 0.0
        tied[1, T.indices[T.indptr[0]]] = 1.0
        T = sp.csr_matrix(tied)
    T.sort_indices()
    K2 = K.copy()
    K2.data = rng.normal(size=K.nnz)
    with kernels.use("numpy"):
        ref = _ProductPlan(K, free.tobytes(), T, _reduction_map(K, free))
        ref_arrays = _plan_arrays(ref)
        ref_upper = ref.apply_upper(K2)
    with kernels.use("numba"):
        plan = _ProductPlan(K, free.tobytes(), T, _reduction_map(K, free))
        arrays = _plan_arrays(plan)
        upper = plan.apply_upper(K2)
    assert arrays.keys() == ref_arrays.keys()
    for name, a in ref_arrays.items():
        b = arrays[name]
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and np.array_equal(a, b), name
        else:
            assert a == b, name
    Kff = K2[free][:, free]
    full = (T.T @ Kff @ T).tocsr()
    assert abs(plan.apply(K2) - full).max() <= 1e-13 * abs(full).max()
    assert (upper is None) == (ref_upper is None)
    if upper is not None:
        assert np.array_equal(upper.upper.data, ref_upper.upper.data)
        assert np.array_equal(upper.upper.indices, ref_upper.upper.indices)


def test_the_linear_solver_reweights_its_plan_for_a_t_of_the_same_structure():
    """Through ``LinearSolver.reduce``: the second T (other weights, same structure) keeps
    the plan's index arrays, and the reduction equals the products."""
    from cmpm.constraints import StepConstraints

    K, _ = _stiffness(n=6)
    n = K.shape[0]
    active = np.ones(n // 2, dtype=bool)
    cols = np.array([9, 14, 21, 30])
    ls = LinearSolver("superlu")
    plans = []
    for w in ([0.3, 0.5, 0.2, 0.9], [0.35, 0.45, 0.25, 0.8]):
        C = sp.csr_matrix((np.array(w), (np.zeros(4, int), cols)), shape=(1, n))
        con = StepConstraints(n, np.array([0, 1]), np.zeros(2), active, C, np.ones(1))
        R = ls.reduce(K, con)
        ref = con.reduce_matrix(K)
        assert abs(R - ref).max() <= 1e-13 * abs(ref).max()
        plans.append(ls._plan)
    assert plans[1] is not plans[0] and plans[1].b_src is plans[0].b_src


def test_same_array_answers_for_views_of_one_memory_and_compares_the_rest(monkeypatch):
    """Two views of one memory (a matrix on a kept pattern) are the same without a
    comparison; equal copies, other strides or other values are compared."""
    from cmpm.solver.linear import _same_array

    a = np.arange(10_000, dtype=np.int32)
    b = a.copy()
    calls = []
    original = np.array_equal
    monkeypatch.setattr(np, "array_equal", lambda x, y: calls.append(1) or original(x, y))
    assert _same_array(a[:], a) and not calls
    assert _same_array(b, a) and calls
    assert not _same_array(a[::2], a[:5000])  # the same address, other strides
    b[-1] += 1
    assert not _same_array(b, a)


def test_the_upper_triangle_knows_a_missing_diagonal():
    """Pardiso's symmetric storage needs every diagonal entry: a symmetric matrix that
    does not store one (a saddle-point block) is solved through the general type."""
    from cmpm.solver.linear import _has_diagonal, _upper

    K, f = _stiffness()
    assert _has_diagonal(*_upper(K)[:2])
    n = K.shape[0]
    # [[K, e], [eᵀ, 0]]: symmetric, indefinite, no stored (n, n) entry
    e = sp.csr_matrix((np.ones(1), ([0], [0])), shape=(n, 1))
    A = sp.bmat([[K, e], [e.T, None]], format="csr")
    A.sort_indices()
    assert not _has_diagonal(*_upper(A)[:2])
    empty_row = sp.csr_matrix((np.ones(2), ([0, 0], [0, 1])), shape=(2, 2))
    assert not _has_diagonal(*_upper(empty_row)[:2])
    g = np.append(f, 0.0)
    for name in DIRECT:
        u, _ = LinearSolver(name).factorize(A).solve(g)
        assert _relerr(u, np.linalg.solve(A.toarray(), g)) < 1e-10, name


@pytest.mark.skipif("pardiso" not in available_solvers(), reason="pypardiso not installed")
def test_a_released_pardiso_factor_is_made_again_on_the_kept_ordering():
    """``forget(release=True)``: Pardiso's numerical factor and values are freed, the
    ordering stays (no new analysis for the next matrix on the pattern), and a factor
    handed out before the release still solves its own matrix."""
    K, f = _stiffness()
    ls = LinearSolver("pardiso")
    first = ls.factorize(K)
    ls.forget(release=True)
    h = ls._pardiso
    assert ls.stats["releases"] == 1 and h.data.size == 0 and h.analysed
    u, _ = first.solve(f)  # its factor was freed: made again from its matrix
    assert _relerr(u, np.linalg.solve(K.toarray(), f)) < 1e-10
    assert ls.stats["factorizations"] == 2 and ls.stats["analyses"] == 1
    ls.forget(release=True)
    v, _ = ls.factorize(K * 2.0).solve(f)
    assert _relerr(v, np.linalg.solve(2.0 * K.toarray(), f)) < 1e-10
    assert ls.stats["analyses"] == 1 and ls.stats["factorizations"] == 3
    ls.forget()  # the default keeps the factor's memory, not the values it was made of
    assert ls.stats["releases"] == 2 and h.data.size == 0 and h.analysed


@pytest.mark.skipif("pardiso" not in available_solvers(), reason="pypardiso not installed")
def test_a_factor_whose_values_were_dropped_is_made_again_before_it_solves():
    """The default ``forget()`` lets Pardiso's copy of the values go (its solve refines
    with them): a factor handed out before then is refactorised from its own matrix, on
    the kept ordering, and solves that matrix; the next matrix is factorised as usual."""
    K, f = _stiffness()
    ls = LinearSolver("pardiso")
    first = ls.factorize(K)
    ls.forget()
    assert ls._pardiso.data.size == 0 and ls.stats["releases"] == 0
    u, _ = first.solve(f)
    assert _relerr(u, np.linalg.solve(K.toarray(), f)) < 1e-10
    assert ls.stats["factorizations"] == 2 and ls.stats["analyses"] == 1
    v, _ = ls.factorize(K * 3.0).solve(f)
    assert _relerr(v, np.linalg.solve(3.0 * K.toarray(), f)) < 1e-10
    assert ls.stats["factorizations"] == 3 and ls.stats["analyses"] == 1


@pytest.mark.parametrize("name", DIRECT)
@pytest.mark.parametrize(
    ("stiffness", "solution"), [("knon", "paper"), ("knon", "newton"), ("kconst", "paper")]
)
def test_low_memory_gives_the_same_run_bit_for_bit(name, stiffness, solution):
    """``memory = "low"`` frees and remakes (the factor, the paper step's basis functions):
    the results are those of the default, to the last bit; a knon Pardiso run releases
    its factor every step and still analyses the pattern once."""
    from cmpm import Settings, run

    def go(memory):  # type: ignore[no-untyped-def]
        s = Settings(stiffness=stiffness, solver=name, solution=solution, memory=memory)
        return run(column_problem(3), s)

    fast, low = go("fast"), go("low")
    for a, b in zip(fast.steps, low.steps, strict=True):
        for field in ("du", "stress", "dstrain", "position"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), (a.step, field)
    assert np.array_equal(fast.points.stress, low.points.stress)
    releases = [s.linear["releases"] for s in low.steps]
    if name == "pardiso" and stiffness == "knon":
        assert releases == [1, 1, 1]  # counted per step
        assert sum(s.linear["analyses"] for s in low.steps) == 1
    else:  # kconst keeps its factor; SuperLU and CHOLMOD have no factor to release alone
        assert releases == [0, 0, 0]
    assert all(s.linear["releases"] == 0 for s in fast.steps)


def test_memory_is_validated():
    from cmpm import CmpmInputError, Settings

    with pytest.raises(CmpmInputError, match="memory"):
        Settings(memory="lo")


def test_a_symmetric_upper_triangle_is_its_matrix():
    """``SymmetricUpper``: the product, the diagonal and the full matrix are those of the
    symmetric matrix it holds the upper triangle of."""
    from cmpm.solver.linear import SymmetricUpper

    K, f = _stiffness(n=5)
    U = sp.csr_matrix(sp.triu(K))
    U.sort_indices()
    S = SymmetricUpper(U)
    A = sp.csr_matrix(sp.triu(K) + sp.triu(K, 1).T)  # K's round-off asymmetry aside
    assert S.shape == K.shape and S.nnz == 2 * U.nnz - K.shape[0]
    assert np.allclose(S @ f, A @ f, rtol=1e-13, atol=1e-13 * abs(A @ f).max())
    assert np.array_equal(S.diagonal(), K.diagonal())
    assert abs(S.full() - A).max() == 0.0 and S.full().has_sorted_indices


def _coupled_case(seed=1):
    """A stiffness, constraints that couple DOFs (a product plan) and ones that select."""
    from cmpm.constraints import StepConstraints

    K, f = _stiffness(n=6)
    n = K.shape[0]
    active = np.ones(n // 2, dtype=bool)
    r = np.random.default_rng(seed)
    C = sp.lil_matrix((3, n))
    for i in range(3):
        cols = r.choice(np.arange(4, n), size=3, replace=False)
        C[i, cols] = r.uniform(0.2, 1.0, size=3)
    coupled = StepConstraints(n, np.array([0, 1]), np.zeros(2), active, sp.csr_matrix(C),
                              np.ones(3))  # fmt: skip
    plain = StepConstraints(n, np.array([0, 1, 5]), np.zeros(3), active)
    return K, f, coupled, plain


@pytest.mark.parametrize("name", DIRECT)
def test_upper_reduction_is_the_triangle_for_pardiso_and_whole_for_the_others(name):
    """``reduce(..., upper=True)``: Pardiso gets the upper triangle of the reduced matrix
    (by the gather map, and by the product plan when constraints couple DOFs), equal to
    the triangle of the reference reduction; other solvers the whole matrix.  Solving
    with it gives the reference solution, and so does the SuperLU fallback from it."""
    from cmpm.solver.linear import SymmetricUpper, _superlu

    K, _, coupled, plain = _coupled_case()
    ls = LinearSolver(name)
    for con in (plain, coupled, plain):  # the kept maps, then again
        ref = con.reduce_matrix(K)
        R = ls.reduce(K, con, upper=True)
        if name == "pardiso":
            assert isinstance(R, SymmetricUpper)
            assert abs(R.upper - sp.triu(ref)).max() <= 1e-14 * abs(ref).max()
        else:
            assert isinstance(R, sp.csr_matrix) and abs(R - ref).max() <= 1e-14 * abs(ref).max()
        g = np.random.default_rng(2).normal(size=ref.shape[0])
        u, res = ls.factorize(R, symmetric=True).solve(g)
        assert _relerr(u, np.linalg.solve(ref.toarray(), g)) < 1e-10 and res < 1e-10
        if isinstance(R, SymmetricUpper):  # the residual of the triangle is the whole's
            fac = ls.factorize(R, symmetric=True)
            assert fac.K is R
            v = _superlu(R.full(), True)(g)
            assert _relerr(v, np.linalg.solve(ref.toarray(), g)) < 1e-10


@pytest.mark.skipif("pardiso" not in available_solvers(), reason="pypardiso not installed")
def test_a_triangle_given_as_non_symmetric_is_solved_whole():
    from cmpm.solver.linear import SymmetricUpper

    K, f = _stiffness(n=4)
    U = sp.csr_matrix(sp.triu(K))
    U.sort_indices()
    ls = LinearSolver("pardiso")
    fac = ls.factorize(SymmetricUpper(U), symmetric=False)
    assert isinstance(fac.K, sp.csr_matrix) and fac.name == "pardiso"
    assert _relerr(fac.solve(f)[0], np.linalg.solve(K.toarray(), f)) < 1e-10
