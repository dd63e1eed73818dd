"""Give the C heap's free memory back to the operating system (at the end of a run; at the
start of a step that re-assembles its stiffness; before a factorisation with
``memory = "low"``).

glibc serves allocations under its mmap threshold (which rises to 32 MiB once a block
that large has been freed) from its heap, and keeps what is freed there for reuse.  A
10⁶-point step frees many such arrays (stresses, strains, basis values of 8-31 MiB):
~0.2 GB stays resident after the step, so the next step's factorisation, the peak of the
run, stacks on it.  ``malloc_trim(0)`` returns the free pages.  Reusing them is what
makes the default fast (fresh memory costs the benchmark machine 0.2-1 ms per MB to
touch, with and without huge pages), so a kconst step keeps the heap; a knon step calls
it before it assembles (the previous step's results, freed by the caller, would
otherwise stay under its assembly: −40-70 MiB at the peak of a 10⁶-point step, ~0.03 s
of fresh pages), the low-memory mode before a factorisation too, and every run once at
its end (finished or abandoned), so that a finished run does not leave its freed memory
held.  Elsewhere than glibc it does nothing.

Raising glibc's thresholds instead (``MALLOC_MMAP_THRESHOLD_=268435456
MALLOC_TRIM_THRESHOLD_=536870912`` in the environment) keeps even the 64 MiB arrays of a
step for the next: ~10 % faster for a 10⁶-point 20-step kconst run on the benchmark
machine, but 50-80 MiB more peak memory in a knon step, which would take it over the
1.5 GB budget, so cmpm leaves that choice to the user (docs/performance.md).
"""

from __future__ import annotations

import ctypes
from typing import Any


def _trim_function() -> Any:
    """glibc's ``malloc_trim`` among the process's own symbols (None where there is none).

    Looked up once, at import: a run gives its memory back in a ``finally``, which may run
    while the interpreter shuts down (an abandoned run collected at exit), when a lookup
    through ``ctypes.util`` can no longer import what it needs."""
    try:
        fn = ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError, TypeError):  # not glibc: musl, macOS, Windows
        return None
    fn.argtypes = [ctypes.c_size_t]
    fn.restype = ctypes.c_int
    return fn


_TRIM = _trim_function()


def trim() -> bool:
    """Return the heap's free memory to the system; whether anything could be done."""
    if _TRIM is None:
        return False
    _TRIM(0)
    return True
