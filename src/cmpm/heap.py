"""Give the C heap's free memory back to the operating system (``memory = "low"``).

glibc serves allocations under its mmap threshold (which rises to 32 MiB once a block
that large has been freed) from its heap, and keeps what is freed there for reuse.  A
10⁶-point step frees many such arrays (stresses, strains, basis values of 8-31 MiB):
~0.2 GB stays resident after the step, so the next step's factorisation, the peak of the
run, stacks on it.  ``malloc_trim(0)`` returns the free pages.  Reusing them is what
makes the default fast (fresh memory costs the benchmark machine 0.2-1 ms per MB to
touch, with and without huge pages), so only the low-memory mode calls it, before a
factorisation.  Elsewhere than glibc it does nothing.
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
