"""Give the C heap's free memory back to the operating system (``memory = "low"``).

glibc serves allocations under its mmap threshold (which rises to 32 MiB once a block
that large has been freed) from its heap, and keeps what is freed there for reuse.  A
10⁶-point step frees many such arrays (stresses, strains, basis values of 8-31 MiB):
~0.2 GB stays resident after the step, so the next step's factorisation, the peak of the
run, stacks on it.  ``malloc_trim(0)`` returns the free pages.  Reusing them is what
makes the default fast (fresh memory costs the benchmark machine 0.2-1 ms per MB to
touch, with and without huge pages), so the low-memory mode calls it before a
factorisation and every run calls it once at its end (finished or abandoned), so that a
finished run does not leave its freed memory held.  Elsewhere than glibc it does nothing.

Raising glibc's thresholds instead (``MALLOC_MMAP_THRESHOLD_=268435456
MALLOC_TRIM_THRESHOLD_=536870912`` in the environment) keeps even the 64 MiB arrays of a
step for the next: ~10 % faster for a 10⁶-point 20-step kconst run on the benchmark
machine, but 50-180 MiB more peak memory in a knon step, beyond the 1.5 GB budget, so
cmpm leaves that choice to the user (docs/performance.md).
"""

from __future__ import annotations

import ctypes
import ctypes.util
from typing import Any

_libc: list[Any] = []


def _trim_function() -> Any:
    """glibc's ``malloc_trim`` (None where there is none)."""
    if not _libc:
        fn = None
        try:
            lib = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            fn = lib.malloc_trim
            fn.argtypes = [ctypes.c_size_t]
            fn.restype = ctypes.c_int
        except (OSError, AttributeError):  # not glibc: musl, macOS, Windows
            fn = None
        _libc.append(fn)
    return _libc[0]


def trim() -> bool:
    """Return the heap's free memory to the system; whether anything could be done."""
    fn = _trim_function()
    if fn is None:
        return False
    fn(0)
    return True
