"""numpy's own BLAS kept to one thread while a step runs.

cmpm's dense BLAS work is vector-sized: norms and dot products of residuals, small
per-point matrices.  The parallel work of a step is elsewhere: Pardiso's factorisation
(MKL and its own threads) and the numba point kernels (OpenMP threads).  OpenBLAS, the
BLAS that numpy and scipy wheels bundle, wakes its threads for a norm of a 10⁵-vector and
then keeps them spinning for a while (~0.1 s) on the cores that Pardiso and the kernels
need.  On a 2-core machine the plastic footing's Newton iteration (``benchmarks/
footing_timing.py --h 128 --steps 3 --solver pardiso``) took 1.8 s a step with one BLAS
thread against 2.5 s with two: the residual evaluations 0.026 s against 0.045 s, the
factorisations 0.09 s against 0.13 s.

Only the OpenBLAS copies of the numpy and scipy wheels are limited (library prefix
``libscipy_openblas``): MKL keeps its threads, as does a BLAS that a solver extension
links (CHOLMOD's).  Nothing is changed when ``threadpoolctl`` is not installed (it comes
with the ``fast``, ``numba`` and ``pardiso`` extras) or when the user has set
``OPENBLAS_NUM_THREADS``, which is then theirs to choose, nor for steps run outside the
main thread (a Dask worker's tasks): OpenBLAS takes a larger thread count back only from
the thread that made its pool.
"""

from __future__ import annotations

import os
import threading
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

#: the numpy/scipy wheels' OpenBLAS, by threadpoolctl's library prefix
BUNDLED_BLAS = "libscipy_openblas"
_cache: dict[str, Any] = {}


def _bundled_blas() -> Any:
    """threadpoolctl's handle on the bundled OpenBLAS libraries (None without it)."""
    if "blas" not in _cache:
        try:
            from threadpoolctl import ThreadpoolController  # type: ignore[import-not-found]
        except ImportError:
            _cache["blas"] = None
        else:
            with warnings.catch_warnings():  # its notes on OpenMP runtimes are not ours
                warnings.simplefilter("ignore")
                sel = ThreadpoolController().select(prefix=BUNDLED_BLAS)
            _cache["blas"] = sel if len(sel.lib_controllers) else None
    return _cache["blas"]


@contextmanager
def vector_blas() -> Iterator[None]:
    """Run a block of the main thread with the bundled OpenBLAS on one thread, restored
    after it.  In other threads (a Dask worker's task, say) nothing changes: OpenBLAS
    takes a larger thread count only from the thread that made its pool, so a limit set
    there could not be given back."""
    main = threading.current_thread() is threading.main_thread()
    sel = None if not main or "OPENBLAS_NUM_THREADS" in os.environ else _bundled_blas()
    if sel is None:
        yield
        return
    with sel.limit(limits=1):
        yield
