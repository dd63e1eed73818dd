"""One place to solve K u = f, so a faster solver can be swapped in by name.

``superlu`` (scipy, always available) is the default and the tested reference.  The
others are optional extras, tried by ``auto`` in the order pardiso, cholmod, pyamg; a
solver whose package is missing falls back to SuperLU with a warning:

* ``pardiso``: MKL Pardiso via ``pypardiso``;
* ``cholmod``: CHOLMOD via ``scikit-sparse``;
* ``pyamg``: smoothed-aggregation AMG preconditioned CG (iterative, tolerance 1e-12).
"""

from __future__ import annotations

import importlib.util
import logging
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .._types import FloatArray
from ..errors import CmpmInputError, SolverError, did_you_mean

log = logging.getLogger(__name__)


def _superlu(
    K: sp.csr_matrix, f: FloatArray, modes: FloatArray | None = None, tol: float = 1e-12
) -> FloatArray:
    # MMD on AᵀA+A is 1.5-2x faster than the default COLAMD for these SPD stiffness
    # matrices (measured on this machine, see benchmarks/step_timing.py)
    try:
        lu = spla.splu(K.tocsc(), permc_spec="MMD_AT_PLUS_A")
    except RuntimeError as exc:
        raise SolverError(
            f"stiffness matrix is singular ({exc}); check that the body is restrained "
            "(boundary conditions) and that every active node carries stiffness"
        ) from None
    return np.asarray(lu.solve(f))


def _cholmod(
    K: sp.csr_matrix, f: FloatArray, modes: FloatArray | None = None, tol: float = 1e-12
) -> FloatArray:
    from sksparse.cholmod import cholesky  # type: ignore[import-not-found]

    return np.asarray(cholesky(K.tocsc())(f))


def _pardiso(
    K: sp.csr_matrix, f: FloatArray, modes: FloatArray | None = None, tol: float = 1e-12
) -> FloatArray:
    import pypardiso  # type: ignore[import-not-found]

    return np.asarray(pypardiso.spsolve(K.tocsr(), f))


def _pyamg(
    K: sp.csr_matrix, f: FloatArray, modes: FloatArray | None = None, tol: float = 1e-12
) -> FloatArray:
    import pyamg  # type: ignore[import-not-found]

    # the rigid-body modes as near-null space make smoothed aggregation effective for
    # elasticity (about 2.5x fewer CG iterations than the default constant vector)
    ml = pyamg.smoothed_aggregation_solver(K.tocsr(), B=modes, symmetry="symmetric")
    residuals: list[float] = []
    x = ml.solve(f, tol=tol, accel="cg", maxiter=1000, residuals=residuals)
    return np.asarray(x)


_MODULE = {"superlu": "scipy", "cholmod": "sksparse", "pardiso": "pypardiso", "pyamg": "pyamg"}
LINEAR_SOLVERS: dict[str, Callable[..., FloatArray]] = {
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


def solve_linear(
    K: sp.spmatrix,
    f: FloatArray,
    solver: str = "superlu",
    modes: FloatArray | None = None,
    tolerance: float = 1e-12,
) -> tuple[FloatArray, float]:
    """Solve the SPD system K u = f.

    Parameters
    ----------
    K : (m, m) sparse matrix.
    f : (m,) right-hand side.
    solver : name from :data:`LINEAR_SOLVERS` or ``"auto"``.
    modes : (m, k) near-null-space vectors (rigid-body modes) for the iterative solver.
    tolerance : relative residual of the iterative solver (direct solvers ignore it).

    Returns
    -------
    u : (m,) solution.
    residual : relative residual ‖K u − f‖ / ‖f‖ (0 when f = 0).
    """
    if K.shape[0] == 0:
        return np.zeros(0), 0.0
    name = resolve_solver(solver)
    K = sp.csr_matrix(K)
    u = LINEAR_SOLVERS[name](K, f, modes, tolerance)
    norm_f = float(np.linalg.norm(f))
    res = float(np.linalg.norm(K @ u - f)) / norm_f if norm_f > 0 else float(np.linalg.norm(K @ u))
    if not np.all(np.isfinite(u)):
        raise SolverError(f"solver {name!r} returned non-finite values (singular system?)")
    if res > max(RESIDUAL_LIMIT, 100.0 * tolerance):
        raise SolverError(
            f"solver {name!r} left a relative residual of {res:.2e}: the stiffness is singular "
            "or nearly so (is the body supported against rigid motion? do some cells hold too "
            "few points?)"
        )
    return u, res
