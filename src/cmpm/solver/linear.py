"""One place to solve K u = f, so a faster solver can be swapped in by name.

``superlu`` (scipy, always available) is the default and the tested reference.  The
others are optional extras, tried by ``auto`` in the order pardiso, cholmod, pyamg; a
solver whose package is missing falls back to SuperLU with a warning:

* ``pardiso``: MKL Pardiso via ``pypardiso``;
* ``cholmod``: CHOLMOD via ``scikit-sparse``;
* ``pyamg``: smoothed-aggregation AMG preconditioned CG (iterative, tolerance 1e-12).

:func:`factorize` returns a :class:`Factorization` that solves many right-hand sides
(modified Newton, unchanged matrices).  A matrix declared non-symmetric (a Petrov–Galerkin
CMPM tangent, a non-associated material) never reaches Cholesky or CG: CHOLMOD falls back
to SuperLU (COLAMD ordering), pyamg uses GMRES; Pardiso and SuperLU are general solvers.
"""

from __future__ import annotations

import importlib.util
import logging
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .._types import FloatArray
from ..errors import CmpmInputError, SolverError, did_you_mean

log = logging.getLogger(__name__)


class Factorization:
    """A factorised (or preconditioned) matrix: ``solve(f)`` may be called many times.

    Attributes
    ----------
    name : the solver actually used.
    symmetric : whether the matrix was declared symmetric.
    shape : the matrix shape.
    """

    def __init__(
        self,
        K: sp.csr_matrix,
        name: str,
        symmetric: bool,
        apply: Callable[..., Any],
        fallback: bool = False,
    ):
        self.K = K
        self.name = name
        self.symmetric = symmetric
        self.shape = K.shape
        self._apply = apply
        self._fallback = fallback  # chosen by "auto": an iterative failure falls back

    def solve(self, f: FloatArray) -> tuple[FloatArray, float]:
        """u with K u = f and the relative residual ‖K u − f‖ / ‖f‖ (checked, see module).

        A solver that ``auto`` chose and that fails here (an iterative solve that stalls,
        non-finite values) is replaced by SuperLU for this matrix, said once in the log:
        ``auto`` never leaves a solve to a solver that failed on it."""
        u, res = self._try(f)
        if (
            self._fallback
            and self.name != "superlu"
            and not (np.isfinite(res) and res <= RESIDUAL_LIMIT)
        ):
            _warn_fallback(self.name, res)
            self.name, self._apply = "superlu", _superlu(self.K, self.symmetric, None, 0.0)
            self._fallback = False
            u, res = self._try(f)
        if not np.all(np.isfinite(u)):
            raise SolverError(f"solver {self.name!r} returned non-finite values (singular system?)")
        return u, res

    def _try(self, f: FloatArray) -> tuple[FloatArray, float]:
        u = np.asarray(self._apply(f))
        norm_f = float(np.linalg.norm(f))
        r = float(np.linalg.norm(self.K @ u - f)) if np.all(np.isfinite(u)) else np.inf
        return u, (r / norm_f if norm_f > 0 else r)


_WARNED: set[str] = set()


def _warn_fallback(name: str, res: float) -> None:
    if name not in _WARNED:  # once per solver and process
        _WARNED.add(name)
        log.warning(
            "solver %r (chosen by auto) left a relative residual of %.1e: using superlu for "
            "this matrix and any other it fails on", name, res,
        )  # fmt: skip


def _superlu(K: sp.csr_matrix, symmetric: bool, modes: FloatArray | None, tol: float) -> Any:
    # MMD on AᵀA+A is 1.5-2x faster than the default COLAMD for these SPD stiffness
    # matrices (measured on this machine, see benchmarks/step_timing.py); a non-symmetric
    # (Petrov-Galerkin or non-associated) tangent keeps SuperLU's default COLAMD
    try:
        lu = spla.splu(K.tocsc(), permc_spec="MMD_AT_PLUS_A" if symmetric else "COLAMD")
    except RuntimeError as exc:
        raise SolverError(
            f"stiffness matrix is singular ({exc}); check that the body is restrained "
            "(boundary conditions) and that every active node carries stiffness"
        ) from None
    return lu.solve


def _cholmod(K: sp.csr_matrix, symmetric: bool, modes: FloatArray | None, tol: float) -> Any:
    from sksparse.cholmod import cholesky  # type: ignore[import-not-found]

    return cholesky(K.tocsc())


def _pardiso(K: sp.csr_matrix, symmetric: bool, modes: FloatArray | None, tol: float) -> Any:
    import pypardiso  # type: ignore[import-not-found]

    A = K.tocsr()
    return lambda f: pypardiso.spsolve(A, f)


def _pyamg(K: sp.csr_matrix, symmetric: bool, modes: FloatArray | None, tol: float) -> Any:
    import pyamg  # type: ignore[import-not-found]

    # the rigid-body modes as near-null space make smoothed aggregation effective for
    # elasticity (about 2.5x fewer CG iterations than the default constant vector); CG
    # needs a symmetric matrix, GMRES takes the others
    ml = pyamg.smoothed_aggregation_solver(
        K.tocsr(), B=modes, symmetry="symmetric" if symmetric else "nonsymmetric"
    )
    accel = "cg" if symmetric else "gmres"
    maxiter = 1000 if symmetric else min(1000, K.shape[0])  # GMRES: at most n iterations

    def apply(f: FloatArray) -> FloatArray:
        residuals: list[float] = []
        return np.asarray(ml.solve(f, tol=tol, accel=accel, maxiter=maxiter, residuals=residuals))

    return apply


_MODULE = {"superlu": "scipy", "cholmod": "sksparse", "pardiso": "pypardiso", "pyamg": "pyamg"}
LINEAR_SOLVERS: dict[str, Callable[..., Any]] = {
    "superlu": _superlu,
    "cholmod": _cholmod,
    "pardiso": _pardiso,
    "pyamg": _pyamg,
}
#: relative residual above which a solve counts as failed (a direct solve gives ~1e-14)
RESIDUAL_LIMIT = 1e-6
AUTO_ORDER = ("pardiso", "cholmod", "pyamg", "superlu")


def available_solvers() -> list[str]:
    """Names of the solvers whose package is importable here."""
    return [n for n, m in _MODULE.items() if importlib.util.find_spec(m) is not None]


def resolve_solver(name: str) -> str:
    """The solver that ``name`` will actually use (``auto`` and missing extras resolved)."""
    if name != "auto" and name not in LINEAR_SOLVERS:
        allowed = ", ".join(["auto", *LINEAR_SOLVERS])
        raise CmpmInputError(
            "solver", name, f"must be one of {allowed}{did_you_mean(name, LINEAR_SOLVERS)}"
        )
    avail = available_solvers()
    if name == "auto":
        return next(n for n in AUTO_ORDER if n in avail)
    if name not in avail:
        log.warning("solver %r needs package %r, not installed: using superlu", name, _MODULE[name])
        return "superlu"
    return name


#: solvers that need a symmetric matrix (Cholesky, CG)
SYMMETRIC_ONLY = ("cholmod",)


def factorize(
    K: sp.spmatrix,
    solver: str = "superlu",
    symmetric: bool = True,
    modes: FloatArray | None = None,
    tolerance: float = 1e-12,
) -> Factorization:
    """Factorise K once for many right-hand sides.

    Parameters
    ----------
    K : (m, m) sparse matrix.
    solver : name from :data:`LINEAR_SOLVERS` or ``"auto"``.
    symmetric : whether K is symmetric.  A non-symmetric K is never given to Cholesky or
        CG: ``cholmod`` falls back to SuperLU (with a log message), ``pyamg`` uses GMRES,
        ``pardiso`` is the general solver in both cases.
    modes : (m, k) near-null-space vectors (rigid-body modes) for ``pyamg``.
    tolerance : relative residual of the iterative solver (direct solvers ignore it).
    """
    name = resolve_solver(solver)
    if not symmetric and name in SYMMETRIC_ONLY:
        log.info("solver %r needs a symmetric matrix: using superlu for this one", name)
        name = "superlu"
    A = sp.csr_matrix(K)
    apply = LINEAR_SOLVERS[name](A, symmetric, modes, tolerance)
    return Factorization(A, name, symmetric, apply, fallback=solver == "auto")


def check_residual(name: str, res: float, tolerance: float) -> None:
    """Refuse a solve whose relative residual exceeds :data:`RESIDUAL_LIMIT`."""
    if res > max(RESIDUAL_LIMIT, 100.0 * tolerance):
        raise SolverError(
            f"solver {name!r} left a relative residual of {res:.2e}: the stiffness is singular "
            "or nearly so (is the body supported against rigid motion? do some cells hold too "
            "few points?)"
        )


def solve_linear(
    K: sp.spmatrix,
    f: FloatArray,
    solver: str = "superlu",
    modes: FloatArray | None = None,
    tolerance: float = 1e-12,
    symmetric: bool = True,
) -> tuple[FloatArray, float]:
    """Solve K u = f once (see :func:`factorize`).

    Returns
    -------
    u : (m,) solution.
    residual : relative residual ‖K u − f‖ / ‖f‖ (0 when f = 0).
    """
    if K.shape[0] == 0:
        return np.zeros(0), 0.0
    fac = factorize(K, solver, symmetric, modes, tolerance)
    u, res = fac.solve(f)
    check_residual(fac.name, res, tolerance)
    return u, res
