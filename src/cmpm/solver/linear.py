"""One place to solve K u = f, so a faster solver can be swapped in by name.

``superlu`` (scipy, always available) is the default and the tested reference.  The
others are optional extras, tried by ``auto`` in the order pardiso, cholmod, pyamg; a
solver whose package is missing falls back to SuperLU with a warning:

* ``pardiso``: MKL Pardiso through its C interface (the library found by ``pypardiso``):
  real SPD (Cholesky on the upper triangle) for symmetric matrices, symmetric indefinite
  when a pivot is not positive, the general type otherwise;
* ``cholmod``: CHOLMOD via ``scikit-sparse`` (SPD only);
* ``pyamg``: smoothed-aggregation AMG preconditioned CG (iterative, tolerance 1e-12).

:class:`LinearSolver` (one per run) hands out :class:`Factorization` objects that solve
many right-hand sides and keeps what still applies: the factor of an unchanged matrix,
the ordering of an unchanged pattern (docs/performance.md).  :func:`factorize` is a
one-off.  A matrix declared non-symmetric (a Petrov–Galerkin CMPM tangent, a
non-associated material) never reaches Cholesky or CG: CHOLMOD falls back to SuperLU
(COLAMD ordering), pyamg uses GMRES; Pardiso and SuperLU are general solvers.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import importlib.util
import logging
import time
import weakref
from collections.abc import Callable
from typing import Any, TypeGuard

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .. import heap, kernels
from .._types import BoolArray, FloatArray, IntArray
from ..assembly import csr_on_pattern
from ..errors import CmpmInputError, SolverError, did_you_mean

log = logging.getLogger(__name__)


class SymmetricUpper:
    """A symmetric matrix held by its upper triangle U (CSR, sorted indices, the diagonal
    entry first in every row): A = U + Uᵀ − diag(U).

    What a fresh symmetric matrix is reduced to for Pardiso, which factorises the
    triangle: the full reduced matrix is never formed (half its memory, one gather from
    K instead of two), and A u for the residual check is U u + Uᵀ u − d u.
    """

    has_sorted_indices = True

    def __init__(self, upper: sp.csr_matrix) -> None:
        self.upper = upper
        self.shape: tuple[int, int] = upper.shape

    @property
    def nnz(self) -> int:
        """Stored entries of the full matrix."""
        return int(2 * self.upper.nnz - self.shape[0])

    def diagonal(self) -> FloatArray:
        """(n,) the diagonal."""
        return self.upper.data[self.upper.indptr[:-1]]  # type: ignore[no-any-return]

    def __matmul__(self, u: FloatArray) -> FloatArray:
        """A u for a vector u (n,) (compiled: one pass over U, ~2.5x scipy's two)."""
        U = self.upper
        nb = kernels.compiled()
        if nb is not None and u.ndim == 1 and u.dtype == np.float64:
            n = U.shape[0]
            return nb.upper_matvec(  # type: ignore[no-any-return]
                U.indptr, U.indices, U.data, np.ascontiguousarray(u), np.empty(n),
                np.zeros(n - n // 2),
            )  # fmt: skip
        return U @ u + U.T @ u - self.diagonal() * u  # type: ignore[no-any-return]

    def full(self) -> sp.csr_matrix:
        """A as a CSR matrix with sorted indices (for a solver that needs all of it)."""
        U = self.upper
        A = sp.csr_matrix(U + U.T - sp.diags(self.diagonal()))
        A.sort_indices()
        return A


def matvec(K: sp.spmatrix | SymmetricUpper, u: FloatArray) -> FloatArray:
    """K u for a vector u (n,): a CSR matrix's rows in parallel (compiled), else ``K @ u``."""
    nb = kernels.compiled()
    if (
        nb is not None
        and isinstance(K, sp.csr_matrix)
        and u.ndim == 1
        and u.dtype == np.float64
        and K.dtype == np.float64
        and u.shape[0] == K.shape[1]
    ):  # fmt: skip (any other u: scipy's product, which checks it)
        return nb.csr_matvec(  # type: ignore[no-any-return]
            K.indptr, K.indices, K.data, np.ascontiguousarray(u), np.empty(K.shape[0])
        )
    return K @ u  # type: ignore[no-any-return]


def _whole(K: sp.csr_matrix | SymmetricUpper) -> sp.csr_matrix:
    return K.full() if isinstance(K, SymmetricUpper) else K


class Factorization:
    """A factorised (or preconditioned) matrix: ``solve(f)`` may be called many times.

    Attributes
    ----------
    name : the solver actually used (``pardiso-spd`` etc. name the Pardiso matrix type).
    symmetric : whether the matrix was declared symmetric.
    shape : the matrix shape.
    """

    def __init__(
        self,
        K: sp.csr_matrix | SymmetricUpper,
        name: str,
        symmetric: bool,
        apply: Callable[..., Any],
        fallback: bool = False,
        valid: Callable[[], bool] | None = None,
        refactor: Callable[[], Callable[..., Any]] | None = None,
        seconds: dict[str, float] | None = None,
    ):
        self.K = K
        self.name = name
        self.symmetric = symmetric
        self.shape = K.shape
        self._apply = apply
        self._fallback = fallback  # chosen by "auto": a failed solve falls back to SuperLU
        # a factor held by a shared handle (Pardiso) is overwritten when the handle
        # refactorises another matrix: ``valid`` says whether it still holds this one,
        # ``refactor`` makes it hold this one again
        self._valid = valid
        self._refactor = refactor
        self._seconds = seconds  # the owning solver's clock ("substitute")

    def solve(self, f: FloatArray, limit: float | None = None) -> tuple[FloatArray, float]:
        """u with K u = f and the relative residual ‖K u − f‖ / ‖f‖ (checked, see module).

        A direct factor whose residual exceeds :data:`RESIDUAL_LIMIT` is refined
        (:meth:`_refine`).  A solver that ``auto`` chose and that fails here (a residual
        above ``limit``, default :data:`RESIDUAL_LIMIT`: an iterative solve that stalls,
        non-finite values) is replaced by SuperLU for this matrix, said once in the log:
        ``auto`` never leaves a solve to a solver that failed on it."""
        limit = RESIDUAL_LIMIT if limit is None else limit
        if self._valid is not None and not self._valid():
            assert self._refactor is not None
            self._apply = self._refactor()
        u, res = self._try(f)
        if self.name != "pyamg" and np.isfinite(res) and res > RESIDUAL_LIMIT:
            u, res = self._refine(f, u, res)
        if self._fallback and self.name != "superlu" and not (np.isfinite(res) and res <= limit):
            _warn_fallback(self.name, res)
            self.name, self._apply = "superlu", _superlu(_whole(self.K), self.symmetric)
            self._valid = self._refactor = None
            self._fallback = False
            u, res = self._try(f)
        if not np.all(np.isfinite(u)):
            raise SolverError(f"solver {self.name!r} returned non-finite values (singular system?)")
        return u, res

    def _refine(self, f: FloatArray, u: FloatArray, res: float) -> tuple[FloatArray, float]:
        """Iterative refinement with the factor: u += K⁻¹(f − K u) while it helps (at most
        three back-substitutions).  It recovers the accuracy a perturbed pivot (Pardiso's
        symmetric-indefinite type) or an ill-conditioned tangent costs a direct factor; a
        factor that refinement cannot rescue is left to the fallback and the residual check.
        """
        for _ in range(3):
            du, _r = self._try(f - matvec(self.K, u))
            if not np.all(np.isfinite(du)):
                break
            v = u + du
            r = self._residual(v, f)
            if not r < 0.5 * res:
                break
            u, res = v, r
            if res <= RESIDUAL_LIMIT:
                break
        return u, res

    def _try(self, f: FloatArray) -> tuple[FloatArray, float]:
        t0 = time.perf_counter()
        u = np.asarray(self._apply(f))
        if self._seconds is not None:
            self._seconds["substitute"] += time.perf_counter() - t0
        return u, self._residual(u, f)

    def _residual(self, u: FloatArray, f: FloatArray) -> float:
        """‖K u − f‖ / ‖f‖ (‖K u‖ for f = 0; infinite for a non-finite u)."""
        if not np.all(np.isfinite(u)):
            return float("inf")
        norm_f = float(np.linalg.norm(f))
        r = float(np.linalg.norm(matvec(self.K, u) - f))
        return r / norm_f if norm_f > 0 else r


_WARNED: set[str] = set()


def _warn_fallback(name: str, res: float) -> None:
    if name not in _WARNED:  # once per solver and process
        _WARNED.add(name)
        log.warning(
            "solver %r (chosen by auto) left a relative residual of %.1e: using superlu for "
            "this matrix and any other it fails on", name, res,
        )  # fmt: skip


def _superlu(K: sp.csr_matrix, symmetric: bool) -> Any:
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


# -- MKL Pardiso through its C interface: one handle keeps the symbolic analysis ------------
#: Pardiso matrix types: real SPD, real symmetric indefinite, real non-symmetric
PARDISO_SPD, PARDISO_SYM, PARDISO_GEN = 2, -2, 11
_PARDISO_NAMES = {PARDISO_SPD: "pardiso-spd", PARDISO_SYM: "pardiso-sym", PARDISO_GEN: "pardiso"}
_PARDISO_ERRORS = {
    -1: "input inconsistent", -2: "not enough memory", -3: "reordering problem",
    -4: "zero pivot (singular or, for the SPD type, not positive definite)",
    -5: "unclassified internal error", -6: "reordering failed", -7: "diagonal matrix problem",
    -8: "32-bit integer overflow", -9: "not enough memory for out-of-core",
}  # fmt: skip


class PardisoError(SolverError):
    """Pardiso returned an error code."""

    def __init__(self, code: int, phase: int) -> None:
        super().__init__(
            f"pardiso failed in phase {phase}: error {code} ({_PARDISO_ERRORS.get(code, '?')})"
        )
        self.code = code


@functools.cache
def _mkl() -> Any:
    """MKL's runtime library, found once per process: in ``<prefix>/lib`` (pip's wheel),
    else by pypardiso (whose search walks the installation's directory tree, ~1 s)."""
    import ctypes
    import glob
    import os
    import sys

    if "PYPARDISO_MKL_RT" not in os.environ:  # pip's MKL wheel puts it in <prefix>/lib:
        # looked up there directly in ~1 ms (pypardiso's recursive glob takes ~1 s)
        for path in sorted(glob.glob(f"{sys.prefix}/lib/libmkl_rt.so*"), key=len):
            with contextlib.suppress(OSError):
                return ctypes.CDLL(path)
    import pypardiso  # type: ignore[import-not-found]

    return pypardiso.PyPardisoSolver().libmkl


class _Pardiso:
    """One Pardiso handle: the analysis (ordering, symbolic factor) of a sparsity pattern,
    the numerical factor of the last matrix with that pattern, and solves with it.

    The matrix is given in CSR with sorted column indices; for the symmetric types only the
    upper triangle (diagonal included) is stored.  ``generation`` counts the numerical
    factorisations, so that a factor taken earlier can tell it was overwritten.
    """

    def __init__(self) -> None:
        import ctypes

        self._ct = ctypes
        f = _mkl().pardiso
        i32 = ctypes.POINTER(ctypes.c_int32)
        f.argtypes = [ctypes.POINTER(ctypes.c_int64), i32, i32, i32, i32, i32,
                      ctypes.c_void_p, i32, i32, i32, i32, i32, i32,
                      ctypes.c_void_p, ctypes.c_void_p, i32]  # fmt: skip
        f.restype = None
        self._f = f
        self.pt = np.zeros(64, dtype=np.int64)
        self.iparm = np.zeros(64, dtype=np.int32)
        self.mtype = 0
        self.n = 0
        self.indptr = np.zeros(1, dtype=np.int32)
        self.indices = np.zeros(0, dtype=np.int32)
        self.data = np.zeros(0)
        self.generation = 0
        self.analysed = False

    def _call(self, phase: int, b: FloatArray | None = None) -> FloatArray:
        ct = self._ct
        i32 = ct.c_int32
        if b is None:
            b = np.zeros(max(self.n, 1))
        b = np.ascontiguousarray(b, dtype=np.float64)
        x = np.zeros_like(b)
        err = i32(0)
        ip = ct.POINTER(i32)
        self._f(
            self.pt.ctypes.data_as(ct.POINTER(ct.c_int64)), ct.byref(i32(1)), ct.byref(i32(1)),
            ct.byref(i32(self.mtype)), ct.byref(i32(phase)), ct.byref(i32(self.n)),
            self.data.ctypes.data, self.indptr.ctypes.data_as(ip),
            self.indices.ctypes.data_as(ip), None, ct.byref(i32(1)),
            self.iparm.ctypes.data_as(ip), ct.byref(i32(0)), b.ctypes.data, x.ctypes.data,
            ct.byref(err),
        )  # fmt: skip
        if err.value != 0:
            raise PardisoError(err.value, phase)
        return x

    def same_pattern(self, mtype: int, indptr: IntArray, indices: IntArray) -> bool:
        """Whether the current analysis applies to a matrix of this type and pattern."""
        return (
            self.analysed
            and mtype == self.mtype
            and _same_array(indptr, self.indptr)
            and _same_array(indices, self.indices)
        )

    def analyse(self, mtype: int, indptr: IntArray, indices: IntArray, data: FloatArray) -> None:
        """Ordering and symbolic factorisation (phase 11) of a new pattern."""
        self.release()
        self.mtype, self.n = mtype, indptr.size - 1
        self.indptr = np.ascontiguousarray(indptr, dtype=np.int32)
        self.indices = np.ascontiguousarray(indices, dtype=np.int32)
        self.data = np.ascontiguousarray(data, dtype=np.float64)
        ip = self.iparm
        ip[:] = 0
        ip[0] = 1  # the values below, not Pardiso's defaults
        # METIS nested dissection, its parallel version: on the benchmark block it gave
        # the serial version's solutions to the bit (one and two threads), 0.2 s sooner
        # at 10⁶ points
        ip[1] = 3
        ip[9] = 13 if mtype == PARDISO_GEN else 8  # pivot perturbation 1e-13 / 1e-8
        # scaling and weighted matching: the general type, and the symmetric-indefinite
        # one, whose Bunch-Kaufman pivoting stays inside supernodes (MKL's advice for
        # indefinite tangents: fewer perturbed pivots); Cholesky needs neither
        ip[10] = ip[12] = 0 if mtype == PARDISO_SPD else 1
        ip[17] = -1  # report the factor's non-zeros
        ip[20] = 1  # Bunch-Kaufman pivoting for the symmetric indefinite type
        ip[34] = 1  # zero-based indices
        # two-level factorisation: on the 2-core benchmark machine 5-15 % faster than
        # the classic one, and ~20 MiB less resident at 10⁶ points (the improved
        # two-level variant, 10, crashed MKL 2026.2 on the footing's tangents)
        ip[23] = 1
        self._call(11)
        self.analysed = True

    def factor(self, data: FloatArray) -> None:
        """Numerical factorisation (phase 22) of values on the analysed pattern."""
        self.data = np.ascontiguousarray(data, dtype=np.float64)
        self.generation += 1
        self._call(22)

    def solve(self, b: FloatArray) -> FloatArray:
        """Forward and back substitution (phase 33) with the current factor."""
        return self._call(33, b)

    def drop_values(self) -> None:
        """Let the values the factor was made of go (the triangle: 36 MiB at 10⁶ points)
        and keep the factor's memory for the next numerical factorisation to reuse.  The
        solve refines with those values, so the factor counts as overwritten: one handed
        out earlier is made again (from its own matrix) before it solves."""
        if self.data.size:
            self.data = np.zeros(0)
            self.generation += 1

    def release_factor(self) -> None:
        """Free the numerical factor (phase 0) and the values it was made of; the ordering
        and symbolic factor stay, so the next matrix on this pattern is factorised
        (phase 22) without a new analysis.  A factor handed out earlier sees the changed
        ``generation`` and is made again before it solves."""
        if self.analysed:
            with contextlib.suppress(PardisoError):  # kept then: remade on use all the same
                self._call(0)
            self.generation += 1
            self.data = np.zeros(0)

    def release(self) -> None:
        """Free Pardiso's internal memory (phase −1)."""
        if self.analysed:
            self.analysed = False
            with contextlib.suppress(PardisoError):  # nothing more to do if release fails
                self._call(-1)

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # at shutdown the C library may be gone
            self.release()


def _upper(A: sp.csr_matrix) -> tuple[IntArray, IntArray, BoolArray]:
    """(indptr, indices, mask) of the upper triangle of a CSR matrix with sorted indices;
    ``A.data[mask]`` are its values."""
    return _upper_of(A.indptr, A.indices)


def _upper_of(indptr: IntArray, indices: IntArray) -> tuple[IntArray, IntArray, BoolArray]:
    """:func:`_upper` of the square CSR pattern (indptr, indices)."""
    n = indptr.size - 1
    uptr: IntArray = np.zeros(n + 1, dtype=np.int32)
    nb = kernels.compiled()
    if nb is not None:  # one pass instead of numpy's five (0.17 s for K_ff at 10⁶ points)
        mask: BoolArray = np.empty(indices.size, dtype=bool)
        uidx: IntArray = np.empty(indices.size, dtype=np.int32)
        m = nb.upper_pattern(indptr, indices, mask, uptr, uidx)
        return uptr, uidx[:m].copy(), mask
    rows = np.repeat(np.arange(n, dtype=np.int32), np.diff(indptr))
    mask = indices >= rows
    counts = np.bincount(rows[mask], minlength=n)
    np.cumsum(counts, out=uptr[1:])
    return uptr, indices[mask].astype(np.int32), mask


def _take(data: FloatArray, index: IntArray) -> FloatArray:
    """``data[index]`` (compiled: in parallel, ~4x numpy's fancy indexing)."""
    nb = kernels.compiled()
    if nb is None:
        return data[index]  # type: ignore[no-any-return]
    return nb.gather(data, index, np.empty(index.size))  # type: ignore[no-any-return]


def _place(out: FloatArray, dst: IntArray, data: FloatArray, src: IntArray) -> FloatArray:
    """``out[dst] = data[src]`` for distinct ``dst`` (compiled: in parallel)."""
    nb = kernels.compiled()
    if nb is None:
        out[dst] = data[src]
        return out
    return nb.place(out, dst, data, src)  # type: ignore[no-any-return]


def _has_diagonal(indptr: IntArray, indices: IntArray) -> bool:
    """Whether every row of an upper triangle (sorted indices, :func:`_upper`) stores its
    diagonal entry, which Pardiso's symmetric storage needs: the first entry of row i is
    then column i."""
    n = indptr.size - 1
    if n == 0:
        return True
    starts = indptr[:-1]
    if np.any(indptr[1:] == starts):  # an empty row has no diagonal
        return False
    return bool(np.array_equal(indices[starts], np.arange(n)))


def _selection(T: sp.csr_matrix) -> IntArray | None:
    """The kept rows when T (m, r) only selects: each of its r columns one row, ascending,
    with weight 1 (surface constraints that each fix a DOF alone leave such a T), so that
    Tᵀ A T = A[rows][:, rows]; None otherwise."""
    T = T.tocsr()
    counts = np.diff(T.indptr)
    if T.nnz != T.shape[1] or counts.max(initial=0) > 1 or np.any(T.data != 1.0):
        return None
    rows = np.flatnonzero(counts)
    if not np.array_equal(T.indices[T.indptr[rows]], np.arange(T.shape[1])):
        return None
    return rows


def _structural(T: sp.csr_matrix) -> sp.csr_matrix:
    """A copy of T without its exact zeros, indices sorted."""
    Tc = sp.csr_matrix(T, copy=True)
    Tc.eliminate_zeros()
    Tc.sort_indices()
    return Tc


def _unit_rows(Tc: sp.csr_matrix) -> tuple[IntArray, IntArray, BoolArray]:
    """(entries per row, first entry of each row, whether the row is simple) of a
    :func:`_structural` T: a row is simple when it holds one unit weight (a kept DOF,
    whose reduced index is then its column)."""
    tlen = np.diff(Tc.indptr)
    first = Tc.indptr[:-1].clip(max=max(Tc.nnz - 1, 0))
    if not Tc.nnz:
        return tlen, first, np.zeros(tlen.size, bool)
    return tlen, first, (tlen == 1) & (Tc.data[first] == 1.0)


def _reduction_map(K: sp.csr_matrix, free: IntArray) -> tuple[IntArray, IntArray, IntArray]:
    """(data selection, indptr, indices) of K[free][:, free] for a CSR K with sorted
    indices and ascending ``free``: the reduced data is ``K.data[selection]``."""
    n = K.shape[0]
    new = np.full(n, -1, dtype=np.int64)
    new[free] = np.arange(free.size)
    nb = kernels.compiled()
    if nb is not None:
        total = nb.reduction_count(K.indptr, K.indices, new)
        it = np.int32 if total < 2**31 - 1 else np.int64
        sel: IntArray = np.empty(total, dtype=it)
        ptr: IntArray = np.zeros(free.size + 1, dtype=it)
        idx: IntArray = np.empty(total, dtype=it)
        nb.reduction_fill(K.indptr, K.indices, new, sel, ptr, idx)
        return sel, ptr, idx
    rows = np.repeat(np.arange(n), np.diff(K.indptr))
    r, c = new[rows], new[K.indices]
    sel = np.flatnonzero((r >= 0) & (c >= 0))
    indptr = np.zeros(free.size + 1, dtype=np.int64)
    np.cumsum(np.bincount(r[sel], minlength=free.size), out=indptr[1:])
    return sel, indptr, c[sel]


class _ProductPlan:
    """Tᵀ K_ff T as a linear map of K's data, for a fixed pattern of K, free set and T.

    Surface constraints that couple DOFs (sliding markers between nodes) leave T (n_f, n_k)
    with one unit entry in each kept row and a few weights in the rows of the eliminated
    masters.  An entry K_ij of two kept rows lands, unchanged, on (t(i), t(j)); an entry
    touching a master spreads over the products of the two rows of T.  The plan stores
    both as index arrays, so each Newton iteration of a step reduces its tangent by one
    gather and a small scatter-add instead of two sparse products (~10x faster for the
    sliding footing), on a pattern that does not change from iteration to iteration.
    Exact zeros of T (the solved constraint weights of nodes a marker does not see) are
    dropped: they add nothing but structural entries.  Everything but the products of T's
    weights depends only on K's pattern, the free set, T's pattern and which of its rows
    are unit rows, so a new T of the same structure (the next step's markers, moved along
    the same cells) gets its plan by :meth:`reweighted` in a few milliseconds.
    """

    def __init__(
        self,
        K: sp.csr_matrix,
        key: bytes,
        T: sp.csr_matrix,
        gather: tuple[IntArray, IntArray, IntArray],
    ) -> None:
        self.indptr_ref, self.indices_ref, self.key = K.indptr, K.indices, key
        self.T = (T.indptr.copy(), T.indices.copy(), T.data.copy())
        Tc = _structural(T)
        nf, nk = Tc.shape
        self.n = nk
        tlen, first, simple = _unit_rows(Tc)
        col = np.where(simple, Tc.indices[first] if Tc.nnz else 0, -1).astype(np.int64)
        nb = kernels.compiled()
        if nb is not None:  # counted, then filled below in one pass (numpy: ~12 passes)
            sel, ptr, idx = gather
            n_a, eb, rising = nb.plan_count(ptr, idx, simple, col, nk)
            rb = np.searchsorted(ptr, eb, side="right") - 1
        if nb is None or not rising:
            sel, ptr, idx = (np.asarray(a, dtype=np.int64) for a in gather)
            rows = np.repeat(np.arange(nf, dtype=np.int64), np.diff(ptr))
            plain = simple[rows] & simple[idx]
            self.a_src = sel[plain]
            a_row, a_col = col[rows[plain]], col[idx[plain]]
            eb = np.flatnonzero(~plain)
            rb = rows[eb]
            a_key = a_row * nk + a_col
            rising = a_key.size < 2 or bool(np.all(a_key[1:] > a_key[:-1]))
        # the entries that touch a non-simple row: every product of their two rows of T
        cb = np.asarray(idx[eb], dtype=np.int64)
        lr, lc = tlen[rb], tlen[cb]
        cnt = lr * lc
        rep = np.repeat(np.arange(eb.size), cnt)
        local = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        ti = Tc.indptr[rb[rep]] + local // lc[rep]
        tj = Tc.indptr[cb[rep]] + local % lc[rep]
        b_key = Tc.indices[ti].astype(np.int64) * nk + Tc.indices[tj]
        self.b_weight = Tc.data[ti] * Tc.data[tj]
        self.b_src = np.asarray(sel[eb[rep]], dtype=np.int64)
        # what a T of the same structure needs to be planned by new weights alone
        self.t_pattern, self.simple, self.ti, self.tj = (Tc.indptr, Tc.indices), simple, ti, tj
        self.units = 0  # leading unit weights of b_weight (the general path below)
        if rising:
            # the plain entries already in CSR order (T numbers the kept DOFs ascending):
            # merge in the few keys only the spread entries create, without a global sort
            extra = np.unique(b_key)
            if nb is not None:  # the fill leaves out the extra keys that are plain keys
                it = np.int32 if n_a + extra.size < 2**31 - 1 else np.int64
                self.a_src = np.empty(n_a, dtype=np.int64)
                self.a_dst = np.empty(n_a, dtype=np.int64)
                cols = np.empty(n_a + extra.size, dtype=it)
                self.indptr: IntArray = np.zeros(nk + 1, dtype=it)
                o = nb.plan_fill(sel, ptr, idx, simple, col, nk, extra, self.a_src,
                                 self.a_dst, cols, self.indptr)  # fmt: skip
                self.indices: IntArray = cols if o == cols.size else cols[:o].copy()
                b_row, b_col = b_key // nk, b_key % nk
                b_at = np.empty(b_key.size, dtype=np.int64)
                self.b_dst = nb.row_positions(self.indptr, self.indices, b_row, b_col, b_at)
                self.dense = n_a == o  # every entry has a plain part: a gather
                return
            if a_key.size:
                at = np.searchsorted(a_key, extra).clip(max=a_key.size - 1)
                extra = extra[a_key[at] != extra]
            ins = np.searchsorted(a_key, extra)
            keys = np.insert(a_key, ins, extra)
            out_rows = np.insert(a_row, ins, extra // nk)
            out_cols = np.insert(a_col, ins, extra % nk)
            # a plain entry moves up by the number of extra keys inserted at or before it
            self.a_dst = (
                np.arange(a_key.size)
                + np.cumsum(np.bincount(ins, minlength=a_key.size + 1))[: a_key.size]
            )
        else:  # another numbering of T (perhaps two rows on one column): all scatter-added
            b_key = np.concatenate([a_key, b_key])
            self.units = a_key.size
            self.b_weight = np.concatenate([np.ones(a_key.size), self.b_weight])
            self.b_src = np.concatenate([self.a_src, self.b_src])
            self.a_src = self.a_dst = np.zeros(0, dtype=np.int64)
            keys = np.unique(b_key)
            out_rows, out_cols = keys // nk, keys % nk
        self.b_dst = np.searchsorted(keys, b_key)
        self.dense = self.a_dst.size == keys.size  # every entry has a plain part: a gather
        it = np.int32 if keys.size < 2**31 - 1 else np.int64
        self.indices = out_cols.astype(it)
        self.indptr = np.zeros(nk + 1, dtype=it)
        np.cumsum(np.bincount(out_rows, minlength=nk), out=self.indptr[1:])

    def applies(self, K: sp.csr_matrix, key: bytes, T: sp.csr_matrix) -> bool:
        """Whether this plan is the one for K's pattern, this free set and this T."""
        return self.fits(K, key) and all(
            _same_array(a, b) for a, b in zip(self.T, (T.indptr, T.indices, T.data), strict=True)
        )

    def fits(self, K: sp.csr_matrix, key: bytes) -> bool:
        """Whether this plan is for K's pattern and this free set (whatever T)."""
        return (
            self.key == key
            and _same_array(self.indptr_ref, K.indptr)
            and _same_array(self.indices_ref, K.indices)
        )

    def reweighted(self, T: sp.csr_matrix) -> _ProductPlan | None:
        """The plan for a new T on this plan's K pattern and free set, from T's weights
        alone when T has the same structure (the same pattern once exact zeros are
        dropped, the same unit rows); None when it has not (a new plan must be built)."""
        Tc = _structural(T)
        if not (
            Tc.shape == (self.simple.size, self.n)
            and np.array_equal(Tc.indptr, self.t_pattern[0])
            and np.array_equal(Tc.indices, self.t_pattern[1])
        ):
            return None
        if not np.array_equal(_unit_rows(Tc)[2], self.simple):
            return None
        new = copy.copy(self)  # the index arrays are shared, never written
        new.T = (T.indptr.copy(), T.indices.copy(), T.data.copy())
        w = Tc.data[self.ti] * Tc.data[self.tj]
        new.b_weight = np.concatenate([np.ones(self.units), w]) if self.units else w
        return new

    def apply(self, K: sp.csr_matrix) -> sp.csr_matrix:
        """Tᵀ K_ff T (n_k, n_k), CSR with sorted indices, for K on the plan's pattern."""
        if self.dense:
            data = _take(K.data, self.a_src)
        else:
            data = _place(np.zeros(self.indices.size), self.a_dst, K.data, self.a_src)
        np.add.at(data, self.b_dst, self.b_weight * K.data[self.b_src])
        return csr_on_pattern(data, self.indices, self.indptr, self.n)

    def _upper_part(self) -> dict[str, Any] | None:
        """The plan restricted to the upper triangle of its result (structure only, so a
        :meth:`reweighted` copy shares it); None when a row lacks its diagonal entry."""
        if not hasattr(self, "_up"):
            uptr, uidx, mask = _upper_of(self.indptr, self.indices)
            up: dict[str, Any] | None = None
            if _has_diagonal(uptr, uidx):
                b_keep = np.flatnonzero(mask[self.b_dst])
                b_dst = self.b_dst[b_keep]
                nb = kernels.compiled()
                if nb is not None:  # a_dst rises: the plain entries counted as it goes
                    m = nb.kept_upper_count(mask, self.a_dst)
                    a_src, a_dst = np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)
                    nb.kept_upper(mask, self.a_src, self.a_dst, a_src, a_dst)
                    # a row's upper entries end it: entry e of row r is e + uptr[r+1] − indptr[r+1]
                    r1 = np.searchsorted(self.indptr, b_dst, side="right")
                    b_dst = b_dst + (uptr[r1].astype(np.int64) - self.indptr[r1])
                else:
                    pos = np.cumsum(mask) - 1  # an upper entry's place in the triangle
                    a_keep = np.flatnonzero(mask[self.a_dst])
                    a_src, a_dst = self.a_src[a_keep], pos[self.a_dst[a_keep]]
                    b_dst = pos[b_dst]
                up = {
                    "indptr": uptr, "indices": uidx, "a_src": a_src, "a_dst": a_dst,
                    "b_src": self.b_src[b_keep], "b_dst": b_dst, "b_keep": b_keep,
                    "dense": a_src.size == uidx.size,
                }  # fmt: skip
            self._up = up
        return self._up

    def apply_upper(self, K: sp.csr_matrix) -> SymmetricUpper | None:
        """The upper triangle of :meth:`apply` (for Pardiso), gathered from K without the
        full product; None when the result lacks a diagonal entry."""
        up = self._upper_part()
        if up is None:
            return None
        if up["dense"]:
            data = _take(K.data, up["a_src"])
        else:
            data = _place(np.zeros(up["indices"].size), up["a_dst"], K.data, up["a_src"])
        w = self.b_weight[up["b_keep"]]
        np.add.at(data, up["b_dst"], w * K.data[up["b_src"]])
        return SymmetricUpper(csr_on_pattern(data, up["indices"], up["indptr"], self.n))


def _same_matrix(A: sp.csr_matrix | SymmetricUpper, B: sp.csr_matrix | SymmetricUpper) -> bool:
    """Whether two CSR matrices (or two upper triangles) are the same matrix, entry for
    entry and in storage."""
    if A is B:
        return True
    if isinstance(A, SymmetricUpper) or isinstance(B, SymmetricUpper):
        return (
            isinstance(A, SymmetricUpper)
            and isinstance(B, SymmetricUpper)
            and _same_matrix(A.upper, B.upper)
        )
    return (
        A.shape == B.shape
        and A.nnz == B.nnz
        and _same_array(A.indptr, B.indptr)
        and _same_array(A.indices, B.indices)
        and _same_array(A.data, B.data)
    )


def _keyed_map(
    m: tuple[Any, ...] | None, key: bytes, K: sp.csr_matrix
) -> TypeGuard[tuple[Any, ...]]:
    """Whether a kept map ``(key, indptr, indices, ...)`` is the one for this free set
    (``key``) and K's pattern."""
    return (
        m is not None
        and m[0] == key
        and _same_array(m[1], K.indptr)
        and _same_array(m[2], K.indices)
    )


def _same_pattern(A: sp.csr_matrix, pattern: tuple[IntArray, IntArray] | None) -> bool:
    return (
        pattern is not None
        and _same_array(A.indptr, pattern[0])
        and _same_array(A.indices, pattern[1])
    )


def _address(a: np.ndarray) -> int:
    """The address of an array's first element."""
    return int(a.__array_interface__["data"][0])


def _same_array(a: np.ndarray, b: np.ndarray) -> bool:
    """``np.array_equal`` that answers at once for one array (a kept pattern hands the
    same index arrays to every matrix on it) and, for arrays that differ, mostly from a
    sample of ~4000 entries: a knon step's new values differ nearly everywhere, and a
    full comparison of 10⁷ entries costs ~10 ms each time."""
    if a is b:
        return True
    if a.shape != b.shape:
        return False
    if a.dtype == b.dtype and a.strides == b.strides and _address(a) == _address(b):
        return True  # two views of one memory (a matrix on a kept pattern): no comparison
    stride = max(1, a.size // 4096)
    if not np.array_equal(a.ravel()[::stride], b.ravel()[::stride]):
        return False
    return bool(np.array_equal(a, b))


_MODULE = {"superlu": "scipy", "cholmod": "sksparse", "pardiso": "pypardiso", "pyamg": "pyamg"}
#: the solver names (``auto`` picks the first available of :data:`AUTO_ORDER`)
LINEAR_SOLVERS: tuple[str, ...] = ("superlu", "cholmod", "pardiso", "pyamg")
#: relative residual above which a solve counts as failed (a direct solve gives ~1e-14)
RESIDUAL_LIMIT = 1e-6
#: the limit for a Newton correction with a plastic tangent: an inexact direction only
#: slows the iteration (whose own residual decides equilibrium), and a tangent near a
#: mechanism (a footing at its limit load) is solved no better by any direct solver
INEXACT_LIMIT = 1e-3
AUTO_ORDER = ("pardiso", "cholmod", "pyamg", "superlu")
#: solvers that need a symmetric matrix (Cholesky, CG)
SYMMETRIC_ONLY = ("cholmod",)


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


class LinearSolver:
    """A linear solver that keeps what it computed while it still applies.

    * the same matrix again (entry for entry) → the factorisation (or the AMG hierarchy) is
      reused: a kconst run factorises once, and again only when its free DOFs change;
    * a matrix with the same sparsity pattern → Pardiso and CHOLMOD keep the ordering and
      symbolic factor and refactorise numerically (knon, a refreshed Newton tangent);
    * a symmetric matrix goes to Pardiso as real SPD (Cholesky on the upper triangle),
      falling back to symmetric indefinite (Bunch–Kaufman) if a pivot is not positive,
      and to CHOLMOD; a non-symmetric one to Pardiso's general type or SuperLU.

    ``stats`` counts ``analyses`` (orderings), ``factorizations`` (numerical),
    ``reuses`` (a factor handed out again) and ``releases`` (Pardiso factors freed by
    :meth:`forget`), and the seconds spent in ``analyse_s``,
    ``factorize_s`` and ``substitute_s`` (SuperLU and pyamg: set-up counted as
    factorisation).  One instance per run (``Method.linear``).
    """

    def __init__(self, solver: str = "superlu", tolerance: float = 1e-12) -> None:
        self.requested = solver
        self.name = resolve_solver(solver)
        self.tolerance = tolerance
        self.stats: dict[str, float] = {
            "analyses": 0, "factorizations": 0, "reuses": 0, "releases": 0,
            "analyse_s": 0.0, "factorize_s": 0.0, "substitute_s": 0.0,
        }  # fmt: skip
        self._seconds = {"substitute": 0.0}
        self._last: Factorization | None = None
        self._pardiso: _Pardiso | None = None
        self._upper_key: tuple[IntArray, IntArray] | None = None
        self._upper: tuple[IntArray, IntArray, BoolArray] | None = None
        self._chol: Any = None
        self._chol_pattern: tuple[IntArray, IntArray] | None = None
        # (K, free DOFs, K_ff) by weak reference: kept while the caller keeps K (kconst),
        # never keeping a knon step's matrices alive into the next step
        self._reduced: tuple[weakref.ref[Any], bytes, weakref.ref[Any]] | None = None
        self._map: tuple[Any, ...] | None = None
        self._map_increasing = False
        self._upper_gather: tuple[Any, ...] | None = None
        self._plan: _ProductPlan | None = None

    def reduce(
        self, K: sp.csr_matrix, con: Any, consume: bool = False, upper: bool = False
    ) -> sp.csr_matrix | SymmetricUpper:
        """``con.reduce_matrix(K)`` (K_ff, or Tᵀ K_ff T with surface constraints).

        ``consume``: K is not used again (a re-assembled stiffness once its right-hand
        side is formed), so a gathered K_ff may be compacted into K's own data (compiled
        kernels): no second 72 MB array at 10⁶ points, and none of the fresh memory that
        costs this machine ~0.1 s to touch.  K's values are then garbage.

        ``upper``: K is symmetric and the reduced matrix is factorised once (a fresh
        stiffness or tangent).  For Pardiso, which factorises the upper triangle, a
        :class:`SymmetricUpper` is then gathered straight from K's data by a map kept per
        pattern and free set (one pass over half the entries instead of the gather of K_ff
        and then of its triangle), or by the upper part of the product plan when
        constraints couple DOFs; other solvers get the full matrix as without it.

        Kept whole while K is the same object and the free DOFs are the same (the kconst
        stiffness of a run); for a new K on the same CSR pattern (knon assembles into a
        fixed pattern) K_ff is gathered from K's data by a map kept per pattern and free
        set, which is ~10x faster than slicing.  Surface constraints that each set one DOF
        alone leave a T that only selects: gathered the same way; constraints that couple
        DOFs are reduced by a :class:`_ProductPlan` kept while K's pattern, the free set
        and T are unchanged (the sparse products are the reference,
        ``StepConstraints.reduce_matrix``)."""
        if not isinstance(K, sp.csr_matrix) or not K.has_sorted_indices:
            return con.reduce_matrix(K)  # type: ignore[no-any-return]
        free = con.free
        if con.T is not None:
            kept = _selection(con.T)
            if kept is None:  # constraints that couple DOFs: by the plan kept for this T
                return self._product(K, free, free.tobytes(), con.T, upper)
            free = free[kept]  # each a DOF set alone: Tᵀ K_ff T = K[free'][:, free']
        key = free.tobytes()
        if upper and self.name == "pardiso":
            up = self._upper_map(K, free, key)
            if up is not None:  # else a free DOF without a diagonal entry: the full K_ff
                sel_up, uptr, uidx = up
                return SymmetricUpper(csr_on_pattern(_take(K.data, sel_up), uidx, uptr, free.size))
        if (
            self._reduced is not None
            and self._reduced[0]() is K
            and self._reduced[1] == key
            and self._reduced[2]() is not None
        ):
            return self._reduced[2]()  # type: ignore[no-any-return]
        sel, indptr, indices = self._gather_map(K, free, key)
        nb = kernels.compiled()
        spent = consume and nb is not None and self._map_increasing
        # in place when K is spent (its values are then garbage), else a gathered copy
        data = nb.compact(K.data, sel) if spent and nb is not None else _take(K.data, sel)
        Kff = csr_on_pattern(data, indices, indptr, free.size)
        # a spent K no longer holds its values: it must not name this K_ff again
        self._reduced = None if spent else (weakref.ref(K), key, weakref.ref(Kff))
        return Kff

    def _upper_map(
        self, K: sp.csr_matrix, free: IntArray, key: bytes
    ) -> tuple[IntArray, IntArray, IntArray] | None:
        """(selection, indptr, indices) of the upper triangle of K[free][:, free], kept per
        pattern and free set; None when a row of it lacks its diagonal entry."""
        m = self._upper_gather
        if not _keyed_map(m, key, K):
            sel, ptr, idx = _reduction_map(K, free)  # not kept: only its triangle is
            uptr, uidx, mask = _upper_of(ptr, idx)
            ok = _has_diagonal(uptr, uidx)
            it = np.int32 if sel.size < 2**31 - 1 else np.int64
            m = self._upper_gather = (
                key, K.indptr, K.indices,
                sel[mask].astype(it, copy=False) if ok else None, uptr, uidx,
            )  # fmt: skip
        if m[3] is None:
            return None
        return m[3], m[4], m[5]

    def _gather_map(
        self, K: sp.csr_matrix, free: IntArray, key: bytes
    ) -> tuple[IntArray, IntArray, IntArray]:
        """(selection, indptr, indices) of K[free][:, free], kept per pattern and free set."""
        m = self._map
        if not _keyed_map(m, key, K):
            sel, ptr, idx = _reduction_map(K, free)
            # ascending (free is, and rows and columns are walked in order): what lets a
            # spent K be compacted in place; checked once a map
            self._map_increasing = bool(np.all(sel[1:] > sel[:-1]))
            it = np.int32 if sel.size < 2**31 - 1 else np.int64
            m = self._map = (
                key,
                K.indptr,
                K.indices,
                sel.astype(it, copy=False),
                ptr.astype(it, copy=False),
                idx.astype(it, copy=False),
            )
        return m[3], m[4], m[5]  # int32 indices: scipy keeps them as given

    def _product(
        self,
        K: sp.csr_matrix,
        free: IntArray,
        key: bytes,
        T: sp.csr_matrix,
        upper: bool = False,
    ) -> sp.csr_matrix | SymmetricUpper:
        """Tᵀ K_ff T by a :class:`_ProductPlan` kept while K's pattern, the free DOFs and T
        are the same (a step's sliding markers: every Newton iteration of the step);
        ``upper`` (see :meth:`reduce`): its upper triangle for Pardiso."""
        plan = self._plan
        if plan is None or not plan.applies(K, key, T):
            same = plan.reweighted(T) if plan is not None and plan.fits(K, key) else None
            self._plan = None  # the old plan's arrays go before the new ones are built
            plan = (
                same
                if same is not None
                else _ProductPlan(K, key, T, self._gather_map(K, free, key))
            )
            self._plan = plan
        if upper and self.name == "pardiso":
            tri = plan.apply_upper(K)
            if tri is not None:
                return tri
        return plan.apply(K)

    def factorize(
        self,
        K: sp.spmatrix | SymmetricUpper,
        symmetric: bool = True,
        modes: FloatArray | None = None,
    ) -> Factorization:
        """A :class:`Factorization` of K (reused or refactorised where it can be).

        Parameters
        ----------
        K : (m, m) sparse matrix (or :class:`SymmetricUpper`); it must not be modified
            afterwards.
        symmetric : whether K is symmetric.
        modes : (m, k) near-null-space vectors (rigid-body modes) for ``pyamg``.
        """
        if isinstance(K, SymmetricUpper) and not (self.name == "pardiso" and symmetric):
            K = K.full()  # only Pardiso factorises a triangle
        A = K if isinstance(K, sp.csr_matrix | SymmetricUpper) else sp.csr_matrix(K)
        if isinstance(A, sp.csr_matrix) and not A.has_sorted_indices:
            A = A.sorted_indices()
        last = self._last
        if last is not None and last.symmetric == symmetric and _same_matrix(A, last.K):
            self.stats["reuses"] += 1
            return last
        # a new matrix: let the old factor (its matrix, Pardiso's upper-triangle copy) go
        # before the new one is built, not after (~70 MB less held at 10⁶ points, knon)
        self._last = last = None
        name = self.name
        if not symmetric and name in SYMMETRIC_ONLY:
            log.info("solver %r needs a symmetric matrix: using superlu for this one", name)
            name = "superlu"
        t0 = time.perf_counter()
        if name == "pardiso":
            fac = self._pardiso_factor(A, symmetric)
        elif name == "cholmod":
            fac = self._cholmod_factor(A)
        elif name == "pyamg":
            fac = Factorization(A, name, symmetric, _pyamg(A, symmetric, modes, self.tolerance))
        else:
            fac = Factorization(A, "superlu", symmetric, _superlu(A, symmetric))
        if name not in ("pardiso", "cholmod"):
            self.stats["analyses"] += 1
            self.stats["factorizations"] += 1
            self.stats["factorize_s"] += time.perf_counter() - t0
        fac._fallback = self.requested == "auto"
        fac._seconds = self._seconds
        self._last = fac
        return fac

    def forget(self, release: bool = False) -> None:
        """Let the last factorised matrix go (a re-assembled stiffness, never factorised
        again): its reduced copy (K_ff, or the triangle Pardiso got: 36-110 MB at 10⁶
        points) is no longer held into the next step.  The orderings and maps stay.
        Pardiso keeps its numerical factor, but not the values it was made of: the next
        factorisation reuses the factor's memory (fresh memory costs this machine ~0.3 s
        to touch at 10⁶ points).  With ``release`` (``Settings.memory = "low"``) the factor
        is freed too, ~0.4 GB at 10⁶ points, and the C heap trimmed
        (:func:`cmpm.heap.trim`).  The factorisation objects handed out stay valid: one
        whose factor was dropped or released is made again if it solves."""
        self._last = None
        self._reduced = None
        if self._pardiso is not None:
            if release:
                self._pardiso.release_factor()
                self.stats["releases"] += 1
            else:
                self._pardiso.drop_values()
        if release:
            heap.trim()

    def counters(self) -> dict[str, float]:
        """A copy of :attr:`stats` with the substitution time brought up to date."""
        self.stats["substitute_s"] = self._seconds["substitute"]
        return dict(self.stats)

    # -- Pardiso ---------------------------------------------------------------------------
    def _pardiso_factor(self, A: sp.csr_matrix | SymmetricUpper, symmetric: bool) -> Factorization:
        if self._pardiso is None:
            self._pardiso = _Pardiso()
        h = self._pardiso
        spd = symmetric and h.mtype != PARDISO_SYM  # an indefinite pattern stays indefinite
        upper: tuple[IntArray, IntArray, BoolArray | None] | None
        if isinstance(A, SymmetricUpper):  # the triangle itself (``reduce(..., upper=True)``)
            upper = (A.upper.indptr, A.upper.indices, None)
        else:
            if symmetric and not _same_pattern(A, self._upper_key):
                self._upper_key = (A.indptr, A.indices)
                up = _upper(A)
                self._upper = up if _has_diagonal(up[0], up[1]) else None
            # this matrix's upper triangle, kept by the closure; None: stored whole, general
            # type (non-symmetric, or a missing diagonal entry that symmetric storage needs)
            upper = self._upper if symmetric else None
        token = [0]

        def load() -> Callable[..., Any]:
            mtype = (PARDISO_SPD if spd else PARDISO_SYM) if upper is not None else PARDISO_GEN
            if upper is not None:
                indptr, indices, mask = upper
                data = A.upper.data if isinstance(A, SymmetricUpper) else A.data[mask]
            else:
                assert isinstance(A, sp.csr_matrix)
                indptr, indices, data = A.indptr, A.indices, A.data
            try:
                self._pardiso_numeric(h, mtype, indptr, indices, data)
            except PardisoError as exc:
                if exc.code != -4 or mtype != PARDISO_SPD:
                    msg = f"{exc}; is the body supported against rigid motion?"
                    raise SolverError(msg) from None
                log.info("pardiso: matrix not positive definite, using the indefinite type")
                self._pardiso_numeric(h, PARDISO_SYM, indptr, indices, data)
            token[0] = h.generation
            owner = owner_ref()
            if owner is not None:
                owner.name = _PARDISO_NAMES[h.mtype]
            return h.solve

        fac = Factorization(
            A, "pardiso", symmetric, lambda f: f, valid=lambda: h.generation == token[0],
            refactor=load,
        )  # fmt: skip
        # a weak reference: a closure holding the factorisation that holds the closure
        # would be a cycle, and a replaced factor (its matrix, ~70 MB at 10⁶ points) would
        # wait for the garbage collector
        owner_ref = weakref.ref(fac)
        fac._apply = load()
        return fac

    def _pardiso_numeric(
        self, h: _Pardiso, mtype: int, indptr: IntArray, indices: IntArray, data: FloatArray
    ) -> None:
        t0 = time.perf_counter()
        if not h.same_pattern(mtype, indptr, indices):
            h.analyse(mtype, indptr, indices, data)
            self.stats["analyses"] += 1
            self.stats["analyse_s"] += time.perf_counter() - t0
        t1 = time.perf_counter()
        h.factor(data)
        self.stats["factorizations"] += 1
        self.stats["factorize_s"] += time.perf_counter() - t1

    # -- CHOLMOD ---------------------------------------------------------------------------
    def _cholmod_factor(self, A: sp.csr_matrix) -> Factorization:
        from sksparse import cholmod  # type: ignore[import-not-found]

        C = A.tocsc()
        t0 = time.perf_counter()
        if not _same_pattern(A, self._chol_pattern):
            self._chol = cholmod.analyze(C)
            self._chol_pattern = (A.indptr, A.indices)
            self.stats["analyses"] += 1
            self.stats["analyse_s"] += time.perf_counter() - t0
        t1 = time.perf_counter()
        try:
            F = self._chol.cholesky(C)  # a new factor on the kept symbolic analysis
        except cholmod.CholmodNotPositiveDefiniteError:
            log.info("cholmod: matrix not positive definite, using superlu for this one")
            fac = Factorization(A, "superlu", True, _superlu(A, True))
        else:
            fac = Factorization(A, "cholmod", True, F)
        self.stats["factorizations"] += 1
        self.stats["factorize_s"] += time.perf_counter() - t1
        return fac


def factorize(
    K: sp.spmatrix,
    solver: str = "superlu",
    symmetric: bool = True,
    modes: FloatArray | None = None,
    tolerance: float = 1e-12,
) -> Factorization:
    """Factorise K once for many right-hand sides (a one-off :class:`LinearSolver`).

    Parameters
    ----------
    K : (m, m) sparse matrix.
    solver : name from :data:`LINEAR_SOLVERS` or ``"auto"``.
    symmetric : whether K is symmetric.  A non-symmetric K is never given to Cholesky or
        CG: ``cholmod`` falls back to SuperLU (with a log message), ``pyamg`` uses GMRES,
        ``pardiso`` uses its general type.
    modes : (m, k) near-null-space vectors (rigid-body modes) for ``pyamg``.
    tolerance : relative residual of the iterative solver (direct solvers ignore it).
    """
    return LinearSolver(solver, tolerance).factorize(K, symmetric, modes)


def check_residual(name: str, res: float, tolerance: float, limit: float = RESIDUAL_LIMIT) -> None:
    """Refuse a solve whose relative residual exceeds ``limit`` (:data:`RESIDUAL_LIMIT`;
    :data:`INEXACT_LIMIT` for a Newton correction with a plastic tangent)."""
    if res > max(limit, 100.0 * tolerance):
        raise SolverError(
            f"solver {name!r} left a relative residual of {res:.2e}: the stiffness is singular "
            "or nearly so (is the body supported against rigid motion? do some cells hold too "
            "few points?)"
        )


def solve_linear(
    K: sp.spmatrix | SymmetricUpper,
    f: FloatArray,
    solver: str | LinearSolver = "superlu",
    modes: FloatArray | None = None,
    tolerance: float = 1e-12,
    symmetric: bool = True,
) -> tuple[FloatArray, float]:
    """Solve K u = f (see :class:`LinearSolver`; a solver object reuses its factor).

    Returns
    -------
    u : (m,) solution.
    residual : relative residual ‖K u − f‖ / ‖f‖ (0 when f = 0).
    """
    if K.shape[0] == 0:
        return np.zeros(0), 0.0
    ls = solver if isinstance(solver, LinearSolver) else LinearSolver(solver, tolerance)
    fac = ls.factorize(K, symmetric, modes)
    u, res = fac.solve(f)
    check_residual(fac.name, res, ls.tolerance)
    return u, res
