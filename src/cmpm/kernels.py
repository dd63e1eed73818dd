"""Which implementation runs the hot point loops: the numpy reference or compiled kernels.

The numpy code in the modules that own each computation (kinematics, basis, assembly) is
the reference; :mod:`cmpm._compiled` holds numba versions of the loops that dominate a
large run (strain at the points, the point motion, domain update, the cell-block
stiffness scatter, the internal force), each tested equal to the reference to round-off.
numba is an optional extra (``pip install 'cmpm[numba]'``).

The backend is chosen once per process from the environment variable ``CMPM_KERNELS``
(``auto`` — numba when installed, the default; ``numpy``; ``numba`` — refuse to start
without it) and can be changed with :func:`set_backend` or, for a block, :func:`use`.
Results of the two backends differ only by the order of floating-point sums.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

from .errors import CmpmInputError

BACKENDS = ("auto", "numpy", "numba")
_state: dict[str, str] = {}


def numba_available() -> bool:
    """Whether numba can be imported here."""
    return importlib.util.find_spec("numba") is not None


def _resolve(name: str, what: str) -> str:
    if name not in BACKENDS:
        raise CmpmInputError(what, name, f"must be one of {', '.join(BACKENDS)}")
    if name == "numba" and not numba_available():
        raise CmpmInputError(what, name, "numba is not installed: pip install 'cmpm[numba]'")
    if name == "auto":
        return "numba" if numba_available() else "numpy"
    return name


def set_backend(name: str) -> str:
    """Use ``name`` (``auto`` | ``numpy`` | ``numba``) from now on; returns the one in use."""
    _state["backend"] = _resolve(name, "kernels")
    return _state["backend"]


def backend() -> str:
    """The backend in use (``numpy`` or ``numba``)."""
    if "backend" not in _state:
        _state["backend"] = _resolve(os.environ.get("CMPM_KERNELS", "auto"), "CMPM_KERNELS")
    return _state["backend"]


@contextmanager
def use(name: str) -> Iterator[str]:
    """Run a block with another backend (tests compare the two)."""
    before = backend()
    try:
        yield set_backend(name)
    finally:
        _state["backend"] = before


def compiled() -> ModuleType | None:
    """The compiled kernels when the numba backend is in use, else None."""
    if backend() != "numba":
        return None
    from . import _compiled

    return _compiled
