"""Boundary conditions and their exact elimination from the linear system.

Two kinds of kinematic conditions are supported, both removed exactly (no penalty):

* **Dirichlet** conditions on grid DOFs (``PrescribedDisplacement``): the DOFs are
  eliminated, their values moved to the right-hand side.
* **Linear constraints** ``C Δu = g`` (``SurfaceDisplacement``, docs/algorithm.md): a prescribed
  displacement at points of a *material surface* that has moved off the grid nodes.  Each
  constraint row is Σ_a N_a(x_s) Δu_{c,a} = δ.  We eliminate one *master* DOF per row
  (chosen by column-pivoted QR, so rows that share DOFs are handled):
  u_m = C_m⁻¹ (g − C_s u_s), i.e. Δu = T v + t₀, and solve Tᵀ K T v = Tᵀ (f − K t₀).
  The reduced matrix stays symmetric positive definite, so every SPD solver applies,
  and the constraint holds to round-off.

Nodes that no integration point touches (no stiffness) are *inactive*: their DOFs are
removed from the system, never left singular; their Δu is reported as unknown.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ._types import BoolArray, FloatArray, IntArray
from .errors import CmpmInputError, SolverError
from .solver.linear import LinearSolver, SymmetricUpper, solve_linear


@dataclass(frozen=True)
class PrescribedDisplacement:
    """Δu_c = ``increment`` per step on grid ``nodes`` (``component`` 0 = x/r, 1 = y/z).

    ``increment`` is one value for all the nodes or one per node; 0 is a fixed support or
    roller.
    """

    nodes: IntArray
    component: int
    increment: float | FloatArray = 0.0

    def __post_init__(self) -> None:
        if self.component not in (0, 1):
            raise CmpmInputError("component", self.component, "must be 0 (x/r) or 1 (y/z)")
        inc = np.asarray(self.increment, dtype=float)
        n = np.asarray(self.nodes).size
        if inc.ndim > 0 and inc.shape != (n,):
            raise CmpmInputError("increment", inc.shape, f"one value or one per node ({n})")
        if not np.all(np.isfinite(inc)):
            raise CmpmInputError("increment", "non-finite", "prescribed values must be finite")

    def values(self) -> FloatArray:
        """(n_nodes,) increment per node."""
        return np.broadcast_to(np.asarray(self.increment, float), (np.asarray(self.nodes).size,))


@dataclass
class SurfaceDisplacement:
    """Prescribed Δu_c at points of a material surface that moves with the body (docs/algorithm.md).

    Attributes
    ----------
    markers : (m, 2) array
        Current positions of the surface points [m]; updated by the solver each step with
        the displacement interpolated there, so they follow the material.
    component : int
        0 (x/r) or 1 (y/z).
    increment : float
        Δu per step [m].
    slides : bool
        False: the markers follow the material in both directions (a rough or glued
        surface).  True: they move only along ``component`` and the material slides past
        them (a smooth rigid footing keeps its width while the soil spreads under it).
    """

    markers: FloatArray
    component: int
    increment: float
    slides: bool = False

    def __post_init__(self) -> None:
        self.markers = np.array(self.markers, dtype=float).reshape(-1, 2)
        if self.component not in (0, 1):
            raise CmpmInputError("component", self.component, "must be 0 (x/r) or 1 (y/z)")


@dataclass(frozen=True)
class Solution:
    """Result of one constrained solve.

    Attributes
    ----------
    du : (n_node, 2) nodal displacement increments (0 at inactive nodes) [m].
    known : (n_node,) bool, True where Δu was solved for or prescribed.
    n_unknowns : size of the reduced system.
    residual : relative residual of the reduced system.
    ignored_prescribed : number of prescribed DOFs dropped because their node is inactive.
    dropped_motion : of those, the ones with a non-zero value (a prescribed motion lost).
    """

    du: FloatArray
    known: BoolArray
    n_unknowns: int
    residual: float
    ignored_prescribed: int
    dropped_motion: int = 0


class StepConstraints:
    """The kinematic conditions of one step, built once and used by every iteration.

    Free DOFs are the active DOFs that are neither prescribed nor eliminated as masters of
    a surface constraint.  A correction δu is T v + t₀ on the free DOFs (t₀ and the
    prescribed values only at the first, *inhomogeneous* iteration of a step; later
    corrections are homogeneous), so the reduced system is Tᵀ K_ff T v = Tᵀ (r_f − K_fp u_p
    − K_ff t₀) at the first iteration and Tᵀ K_ff T v = Tᵀ r_f after.

    Parameters
    ----------
    n_dofs : size of the global system.
    fixed_dofs, fixed_values : prescribed DOFs and their increments (later ones win).
    active_nodes : (n_node,) bool, nodes carrying stiffness.
    C, g : (m, n_dof) constraint matrix and (m,) values of the surface conditions.
    """

    def __init__(
        self,
        n_dofs: int,
        fixed_dofs: IntArray,
        fixed_values: FloatArray,
        active_nodes: BoolArray,
        C: sp.csr_matrix | None = None,
        g: FloatArray | None = None,
    ) -> None:
        self.n_dofs = n = n_dofs
        self.active_nodes = np.asarray(active_nodes, bool).copy()
        active = np.repeat(self.active_nodes, 2)
        u = np.zeros(n)
        fixed = np.zeros(n, dtype=bool)
        fixed_dofs = np.asarray(fixed_dofs, dtype=np.intp)
        fixed[fixed_dofs] = True
        u[fixed_dofs] = fixed_values
        self.ignored_prescribed = int(np.count_nonzero(fixed & ~active))
        # of those, the ones that moved something: a load lost with its nodes' material
        self.dropped_motion = int(np.count_nonzero(fixed & ~active & (u != 0.0)))
        fixed &= active
        u[~active] = 0.0
        self.free = np.flatnonzero(active & ~fixed)
        self.fixed = np.flatnonzero(fixed)
        self.fixed_values = u[self.fixed]
        self.T: sp.csr_matrix | None = None
        self.t0 = np.zeros(self.free.size)
        self.keep = np.ones(self.free.size, dtype=bool)
        self.C: sp.csr_matrix | None = None
        self.n_constraints = 0
        if C is not None and C.shape[0] > 0:
            assert g is not None
            C = sp.csr_matrix(C)
            off = C[:, np.flatnonzero(~active)]
            if off.nnz and np.any(off.data != 0):
                raise SolverError("a surface constraint involves nodes without stiffness")
            self.C = C
            self.n_constraints = C.shape[0]
            g2 = g - C[:, self.fixed] @ self.fixed_values
            self._eliminate(C[:, self.free], g2)

    def _eliminate(self, Cf: sp.csr_matrix, g: FloatArray) -> None:
        nf = self.free.size
        cols = np.unique(Cf.nonzero()[1])
        Cd = Cf[:, cols].toarray()  # (m, n_c): only the few DOFs the constraints touch
        Cd, g = self._independent_rows(Cd, g)
        m = Cd.shape[0]
        _, R, piv = sla.qr(Cd, pivoting=True, mode="economic")
        diag = np.abs(np.diag(R))
        if diag.size < m or diag[-1] <= 1e-12 * max(diag[0], 1e-300):
            raise SolverError("surface constraints are linearly dependent or empty")
        master = cols[piv[:m]]
        other = cols[piv[m:]]
        Cm = Cd[:, piv[:m]]
        A = np.linalg.solve(Cm, Cd[:, piv[m:]])  # u_m = t - A u_other
        t = np.linalg.solve(Cm, g)
        keep = np.ones(nf, dtype=bool)
        keep[master] = False
        v_index = -np.ones(nf, dtype=np.intp)
        v_index[keep] = np.arange(np.count_nonzero(keep))
        ki = np.flatnonzero(keep)
        rows = [ki, np.repeat(master, other.size)]
        colv = [v_index[ki], np.tile(v_index[other], m)]
        vals = [np.ones(ki.size), -A.ravel()]
        self.T = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(colv))),
            shape=(nf, ki.size),
        )
        self.t0[master] = t
        self.keep = keep
        self.master = master
        self.master_matrix = Cm

    def _independent_rows(self, Cd: FloatArray, g: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Drop constraint rows that depend on others (markers of one surface that share a
        cell on a line: bilinear functions there span only two), if they are consistent.

        Sets :attr:`rows` (the kept rows); a dropped row carries no multiplier.
        """
        m = Cd.shape[0]
        self.rows = np.arange(m)
        if m == 0:
            raise SolverError("surface constraints are linearly dependent or empty")
        _, R, piv = sla.qr(Cd.T, pivoting=True, mode="economic")
        diag = np.abs(np.diag(R))
        rank = int(np.count_nonzero(diag > 1e-12 * max(float(diag[0]), 1e-300)))
        if rank == m:
            return Cd, g
        kept, dropped = np.sort(piv[:rank]), np.sort(piv[rank:])
        # dropped rows are combinations W of the kept ones: consistent iff g_d = W g_k
        W = np.linalg.lstsq(Cd[kept].T, Cd[dropped].T, rcond=None)[0].T
        scale = max(float(np.abs(g).max()), 1e-300)
        if np.abs(W @ g[kept] - g[dropped]).max() > 1e-9 * scale:
            raise SolverError(
                "surface constraints are linearly dependent and contradict each other "
                f"({m - rank} of {m} marker rows)"
            )
        self.rows = kept
        return Cd[kept], g[kept]

    @property
    def n_unknowns(self) -> int:
        """Size of the reduced system."""
        return self.free.size if self.T is None else int(self.T.shape[1])

    @property
    def inhomogeneous(self) -> bool:
        """Whether the first correction of the step carries non-zero prescribed values."""
        return bool(np.any(self.fixed_values != 0) or np.any(self.t0 != 0))

    def reduce_matrix(self, K: sp.csr_matrix) -> sp.csr_matrix:
        """Tᵀ K_ff T (K_ff without surface constraints)."""
        Kff = K[self.free][:, self.free]
        return Kff if self.T is None else (self.T.T @ Kff @ self.T).tocsr()

    def reduce_vector(
        self,
        r: FloatArray,
        K: sp.csr_matrix | None = None,
        first: bool = False,
        symmetric: bool = False,
    ) -> FloatArray:
        """Reduced right-hand side of the residual ``r`` (n_dof,).

        ``first``: the inhomogeneous form Tᵀ (r_f − K_fp u_p − K_ff t₀), which needs K.
        ``symmetric``: K is symmetric, so K u = K[s]ᵀ u[s] over the few DOFs s where u is
        non-zero (the prescribed ones and the constrained masters): the rows of those
        DOFs instead of a product with the whole matrix (~20 ms at 10⁶ points).
        """
        rf = r[self.free]
        if first and (np.any(self.fixed_values != 0) or np.any(self.t0 != 0)):
            assert K is not None
            if symmetric:
                rf = rf - self._free_part_of_product(K)
            else:  # one product with the full matrix: slicing its columns costs more
                u = np.zeros(self.n_dofs)
                u[self.fixed] = self.fixed_values
                u[self.free] = self.t0
                rf = rf - (K @ u)[self.free]
        return rf if self.T is None else self.T.T @ rf

    def _free_part_of_product(self, K: sp.csr_matrix) -> FloatArray:
        """(K u)[free] (n_free,) for the symmetric K and u the prescribed values and t₀:
        Σ_s K[s, free]ᵀ u_s over the few DOFs s where u is non-zero, in ascending s (the
        sums of ``K[s].T @ u[s]``, to the bit), with no vector of every DOF formed
        (~4 ms a step at 10⁶ points)."""
        nz_fixed = self.fixed_values != 0
        nz_free = np.flatnonzero(self.t0)
        s = np.concatenate([self.fixed[nz_fixed], self.free[nz_free]])
        v = np.concatenate([self.fixed_values[nz_fixed], self.t0[nz_free]])
        order = np.argsort(s, kind="stable")
        s, v = s[order], v[order]
        Ks = sp.csr_matrix(K[s])
        w = Ks.data * np.repeat(v, np.diff(Ks.indptr))
        at = np.searchsorted(self.free, Ks.indices).clip(max=max(self.free.size - 1, 0))
        on = self.free[at] == Ks.indices if self.free.size else np.zeros(Ks.nnz, dtype=bool)
        return np.asarray(np.bincount(at[on], weights=w[on], minlength=self.free.size), float)

    def expand(self, v: FloatArray, first: bool = False) -> FloatArray:
        """The full correction (n_dof,) of a reduced solution ``v``."""
        du = np.zeros(self.n_dofs)
        uf = v if self.T is None else self.T @ v
        if first:
            du[self.fixed] = self.fixed_values
            if self.T is not None:
                uf = uf + self.t0
        du[self.free] = uf
        return du

    def residual_norm(self, r: FloatArray) -> float:
        """‖Tᵀ r_f‖: the out-of-balance force the free DOFs still feel."""
        return float(np.linalg.norm(self.reduce_vector(r)))

    def reactions(self, r: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Reactions of a residual r = f_ext − f_int (n_dof,).

        Returns
        -------
        R : (n_dof,) force the prescribed-DOF supports exert on the body (f_int − f_ext at
            the prescribed DOFs, zero elsewhere) [kN or kN/rad].
        multipliers : (m,) force each surface constraint exerts at its marker, in its
            component: the λ with C_fᵀ λ = f_int − f_ext on the free DOFs, from the master
            rows (exact once the reduced residual vanishes).
        """
        R = np.zeros(self.n_dofs)
        R[self.fixed] = -r[self.fixed]
        if self.T is None:
            return R, np.zeros(0)
        lam = np.zeros(self.n_constraints)
        lam[self.rows] = np.linalg.solve(self.master_matrix.T, -r[self.free][self.master])
        return R, lam

    def rigid_modes(self, coordinates: FloatArray) -> FloatArray:
        """The 2-D rigid-body modes (n_unknowns, 3) on the reduced unknowns (for pyamg)."""
        xy = np.asarray(coordinates, float)
        rigid = np.zeros((self.n_dofs, 3))
        rigid[0::2, 0] = 1.0
        rigid[1::2, 1] = 1.0
        rigid[0::2, 2], rigid[1::2, 2] = -xy[:, 1], xy[:, 0]
        modes = rigid[self.free]
        return modes if self.T is None else modes[self.keep]


def solve_constrained(
    K: sp.csr_matrix,
    f: FloatArray,
    fixed_dofs: IntArray,
    fixed_values: FloatArray,
    active_nodes: BoolArray,
    C: sp.csr_matrix | None = None,
    g: FloatArray | None = None,
    solver: str | LinearSolver = "superlu",
    coordinates: FloatArray | None = None,
    tolerance: float = 1e-12,
) -> Solution:
    """Solve K Δu = f once with Dirichlet values and linear constraints eliminated exactly.

    Parameters
    ----------
    K : (n_dof, n_dof) stiffness.
    f : (n_dof,) load increment.
    fixed_dofs, fixed_values : prescribed DOFs and their increments (later ones win).
    active_nodes : (n_node,) bool, nodes carrying stiffness.
    C, g : (m, n_dof) constraint matrix and (m,) values, optional.
    solver : linear solver name, or a :class:`~cmpm.solver.linear.LinearSolver` that keeps
        its factorisation (and the reduced matrix) while K and the free DOFs are unchanged.
    coordinates : (n_node, 2) node positions; when given, the 2-D rigid-body modes are
        passed to the solver (used by ``pyamg`` as its near-null space).
    tolerance : relative residual for an iterative solver.
    """
    ls = solver if isinstance(solver, LinearSolver) else LinearSolver(solver, tolerance)
    con, A, rhs = reduced_system(K, f, fixed_dofs, fixed_values, active_nodes, C, g, ls)
    return solve_reduced(con, A, rhs, ls, coordinates)


def reduced_system(
    K: sp.csr_matrix,
    f: FloatArray,
    fixed_dofs: IntArray,
    fixed_values: FloatArray,
    active_nodes: BoolArray,
    C: sp.csr_matrix | None,
    g: FloatArray | None,
    solver: LinearSolver,
    symmetric: bool = False,
    consume: bool = False,
) -> tuple[StepConstraints, sp.csr_matrix | SymmetricUpper, FloatArray]:
    """The first half of :func:`solve_constrained`: the step's constraints, the reduced
    matrix Tᵀ K_ff T and right-hand side (with the prescribed values; ``symmetric``: K is,
    see :meth:`StepConstraints.reduce_vector`).  Nothing after needs K, so a caller that
    drops it frees the full matrix before the factorisation; ``consume``: the caller will
    not use K again, so its storage may hold the reduced matrix, or (symmetric) only its
    upper triangle be gathered for Pardiso (``LinearSolver.reduce``)."""
    con = StepConstraints(K.shape[0], fixed_dofs, fixed_values, active_nodes, C, g)
    rhs = con.reduce_vector(f, K, first=True, symmetric=symmetric)  # before K is spent
    return con, solver.reduce(K, con, consume, upper=consume and symmetric), rhs


def solve_reduced(
    con: StepConstraints,
    A: sp.csr_matrix | SymmetricUpper,
    rhs: FloatArray,
    solver: LinearSolver,
    coordinates: FloatArray | None = None,
) -> Solution:
    """The second half of :func:`solve_constrained`: solve the reduced system and expand
    the solution to every DOF (``coordinates``: the rigid-body modes for ``pyamg``)."""
    modes = None
    if coordinates is not None and solver.name == "pyamg":
        modes = con.rigid_modes(coordinates)
    v, res = solve_linear(A, rhs, solver, modes)
    du = con.expand(v, first=True)
    return Solution(
        du.reshape(-1, 2), con.active_nodes.copy(), con.free.size, res, con.ignored_prescribed,
        con.dropped_motion,
    )  # fmt: skip
