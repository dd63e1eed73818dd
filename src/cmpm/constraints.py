"""Boundary conditions and their exact elimination from the linear system.

Two kinds of kinematic conditions are supported, both removed exactly (no penalty):

* **Dirichlet** conditions on grid DOFs (``PrescribedDisplacement``): the DOFs are
  eliminated, their values moved to the right-hand side.
* **Linear constraints** ``C Δu = g`` (``SurfaceDisplacement``, spec §2.5): a prescribed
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
from .solver.linear import solve_linear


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
    """Prescribed Δu_c at points of a material surface that moves with the body (spec §2.5).

    Attributes
    ----------
    markers : (m, 2) array
        Current positions of the surface points [m]; updated by the solver each step with
        the displacement interpolated there, so they follow the material.
    component : int
        0 (x/r) or 1 (y/z).
    increment : float
        Δu per step [m].
    """

    markers: FloatArray
    component: int
    increment: float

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
    """

    du: FloatArray
    known: BoolArray
    n_unknowns: int
    residual: float
    ignored_prescribed: int


def solve_constrained(
    K: sp.csr_matrix,
    f: FloatArray,
    fixed_dofs: IntArray,
    fixed_values: FloatArray,
    active_nodes: BoolArray,
    C: sp.csr_matrix | None = None,
    g: FloatArray | None = None,
    solver: str = "superlu",
    coordinates: FloatArray | None = None,
    tolerance: float = 1e-12,
) -> Solution:
    """Solve K Δu = f with Dirichlet values and linear constraints eliminated exactly.

    Parameters
    ----------
    K : (n_dof, n_dof) stiffness.
    f : (n_dof,) load increment.
    fixed_dofs, fixed_values : prescribed DOFs and their increments (later ones win).
    active_nodes : (n_node,) bool, nodes carrying stiffness.
    C, g : (m, n_dof) constraint matrix and (m,) values, optional.
    solver : linear solver name.
    coordinates : (n_node, 2) node positions; when given, the 2-D rigid-body modes are
        passed to the solver (used by ``pyamg`` as its near-null space).
    tolerance : relative residual for an iterative solver.
    """
    n = K.shape[0]
    active = np.repeat(np.asarray(active_nodes, bool), 2)
    u = np.zeros(n)
    fixed = np.zeros(n, dtype=bool)
    fixed_dofs = np.asarray(fixed_dofs, dtype=np.intp)
    fixed[fixed_dofs] = True
    u[fixed_dofs] = fixed_values
    ignored = int(np.count_nonzero(fixed & ~active))
    fixed &= active
    u[~active] = 0.0
    free = active & ~fixed
    fi = np.flatnonzero(free)
    pi = np.flatnonzero(fixed)
    Kf = K[fi]
    Kff = Kf[:, fi]
    r = f[fi] - Kf[:, pi] @ u[pi]
    modes = None
    if coordinates is not None and solver == "pyamg":
        xy = np.asarray(coordinates, float)
        rigid = np.zeros((n, 3))
        rigid[0::2, 0] = 1.0
        rigid[1::2, 1] = 1.0
        rigid[0::2, 2], rigid[1::2, 2] = -xy[:, 1], xy[:, 0]
        modes = rigid[fi]
    if C is not None and C.shape[0] > 0:
        assert g is not None
        C = sp.csr_matrix(C)
        off = C[:, np.flatnonzero(~active)]
        if off.nnz and np.any(off.data != 0):
            raise SolverError("a surface constraint involves nodes without stiffness")
        g2 = g - C[:, pi] @ u[pi]
        uf, res = _solve_with_constraints(Kff, r, C[:, fi], g2, solver, modes, tolerance)
    else:
        uf, res = solve_linear(Kff, r, solver, modes, tolerance)
    u[fi] = uf
    return Solution(u.reshape(-1, 2), np.asarray(active_nodes, bool).copy(), fi.size, res, ignored)


def _solve_with_constraints(
    Kff: sp.csr_matrix,
    r: FloatArray,
    Cf: sp.csr_matrix,
    g: FloatArray,
    solver: str,
    modes: FloatArray | None = None,
    tolerance: float = 1e-12,
) -> tuple[FloatArray, float]:
    nf = Kff.shape[0]
    m = Cf.shape[0]
    cols = np.unique(Cf.nonzero()[1])
    Cd = Cf[:, cols].toarray()  # (m, n_c): only the few DOFs the constraints touch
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
    T = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(colv))),
        shape=(nf, ki.size),
    )
    t0 = np.zeros(nf)
    t0[master] = t
    Kr = (T.T @ Kff @ T).tocsr()
    rr = T.T @ (r - Kff @ t0)
    v, res = solve_linear(Kr, rr, solver, None if modes is None else modes[keep], tolerance)
    return T @ v + t0, res
