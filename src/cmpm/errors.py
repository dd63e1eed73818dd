"""User-facing errors.

A :class:`CmpmInputError` is raised at the boundary of the package (public API, CLI,
configuration) for a user mistake.  Its message names the field, the bad value and what
is allowed; the CLI prints it without a traceback and exits with status 2.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable


class CmpmInputError(ValueError):
    """A user input (field, value) is not allowed."""

    def __init__(self, field: str, value: object, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"invalid {field} = {value!r}: {allowed}")


class SolverError(RuntimeError):
    """The linear system could not be solved (singular, or the solver failed)."""


def interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` is a Ctrl-C: a :class:`KeyboardInterrupt`, or an error raised from one.

    A SIGINT that arrives while a compiled (numba) parallel kernel runs is turned into
    the ``KeyboardInterrupt`` when the kernel hands its result back to Python, and the
    caller sees a ``SystemError`` ("returned a result with an exception set") whose cause
    is that ``KeyboardInterrupt``.  Follows ``__cause__`` and ``__context__``.
    """
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest choice, or an empty string."""
    close = difflib.get_close_matches(name, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def require_positive(field: str, value: float) -> float:
    """Return ``value`` as float if it is finite and > 0, else raise :class:`CmpmInputError`."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise CmpmInputError(field, value, "must be a positive number") from None
    if not (v > 0.0 and v < float("inf")):
        raise CmpmInputError(field, value, "must be a finite number > 0")
    return v


def optional_positive(field: str, value: object, what: str) -> float | None:
    """None, or ``value`` as a finite float > 0; else :class:`CmpmInputError` with ``what``
    (booleans are refused, not read as 0/1)."""
    if value is None:
        return None
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        v = float("nan")
    if isinstance(value, bool) or not (math.isfinite(v) and v > 0.0):
        raise CmpmInputError(field, value, what)
    return v


def require_int(field: str, value: object, minimum: int = 1) -> int:
    """Return ``value`` as int if it is an integer >= ``minimum``, else raise."""
    if isinstance(value, bool) or not isinstance(value, int | float) or int(value) != value:
        raise CmpmInputError(field, value, f"must be an integer >= {minimum}")
    if int(value) < minimum:
        raise CmpmInputError(field, value, f"must be an integer >= {minimum}")
    return int(value)
