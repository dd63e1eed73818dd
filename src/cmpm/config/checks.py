"""Value checks of the case-file schema: each returns the normalised value or raises
:class:`ConfigError` naming the key path, the value and what is allowed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from ..errors import CmpmInputError, did_you_mean
from ..registry import Registry


class ConfigError(CmpmInputError):
    """A case-file error; ``field`` is the key path."""


Check = Callable[[str, Any], Any]
_MISSING = object()


# -- value checks (each returns the normalised value or raises ConfigError) ---------------------
def _type_name(v: Any) -> str:
    return {
        bool: "boolean",
        int: "integer",
        float: "number",
        str: "string",
        list: "array",
        dict: "table",
    }.get(type(v), type(v).__name__)


def number(
    lo: float = -math.inf, hi: float = math.inf, lo_open: bool = False, hi_open: bool = False
) -> Check:
    """A finite number in [lo, hi] (open ends if asked)."""

    def check(path: str, v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(path, v, f"must be a number (got {_type_name(v)})")
        try:
            x = float(v)
        except OverflowError:  # an integer beyond the float range
            raise ConfigError(path, _short(v), "must be a finite number") from None
        ok = (
            math.isfinite(x)
            and (x > lo if lo_open else x >= lo)
            and (x < hi if hi_open else x <= hi)
        )
        if not ok:
            lb = "(" if lo_open else "["
            rb = ")" if hi_open else "]"
            raise ConfigError(path, _short(v), f"must be a finite number in {lb}{lo:g}, {hi:g}{rb}")
        return x

    return check


#: the largest integer a case file may give (a count of steps, cells, points ...)
MAX_INTEGER = 2**31 - 1


def _short(v: Any) -> str:
    """A value for a message: huge integers described, not printed (str() of an integer of
    more than 4300 digits raises)."""
    if isinstance(v, int) and abs(v).bit_length() > 128:
        return f"(an integer of {abs(v).bit_length()} bits)"
    return str(v)


def integer(lo: int = 1) -> Check:
    """An integer >= lo."""

    def check(path: str, v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(path, v, f"must be an integer >= {lo} (got {_type_name(v)})")
        if v < lo:
            raise ConfigError(path, _short(v), f"must be an integer >= {lo}")
        if v > MAX_INTEGER:  # counts beyond this cannot be allocated or indexed anyway
            raise ConfigError(path, _short(v), f"must be an integer <= {MAX_INTEGER}")
        return int(v)

    return check


def choice(*options: str) -> Check:
    """One of the given strings."""

    def check(path: str, v: Any) -> str:
        if not isinstance(v, str) or v not in options:
            hint = did_you_mean(v, options) if isinstance(v, str) else ""
            raise ConfigError(path, v, f"must be one of {', '.join(options)}{hint}")
        return v

    return check


def registered(registry: Registry[Any], exclude: tuple[str, ...] = ()) -> Check:
    """One of the names of ``registry`` (but ``exclude``) when the case is read, so a
    strategy registered by a plug-in after import is accepted too."""

    def check(path: str, v: Any) -> str:
        return choice(*(n for n in registry.names() if n not in exclude))(path, v)  # type: ignore[no-any-return]

    return check


def boolean(path: str, v: Any) -> bool:
    """true or false."""
    if not isinstance(v, bool):
        raise ConfigError(path, v, f"must be true or false (got {_type_name(v)})")
    return v


def text(path: str, v: Any) -> str:
    """A non-empty string."""
    if not isinstance(v, str) or not v.strip():
        raise ConfigError(path, v, "must be a non-empty string")
    return v


def array(item: Check, length: int | None = None, min_length: int = 1) -> Check:
    """An array of items (fixed length if given)."""

    def check(path: str, v: Any) -> list[Any]:
        if not isinstance(v, list):
            need = f"{length} " if length else ""
            raise ConfigError(path, v, f"must be an array of {need}values (got {_type_name(v)})")
        if length is not None and len(v) != length:
            raise ConfigError(path, v, f"must have exactly {length} entries")
        if len(v) < min_length:
            raise ConfigError(path, v, f"must have at least {min_length} entries")
        return [item(f"{path}[{i}]", x) for i, x in enumerate(v)]

    return check


def interval(path: str, v: Any) -> list[float]:
    """[a, b] with a < b."""
    a, b = array(number(), 2)(path, v)
    if not b > a:
        raise ConfigError(path, v, "must be [a, b] with a < b")
    return [a, b]


def table(schema: dict[str, tuple[Check, Any]]) -> Check:
    """A table with known keys: schema maps key -> (check, default or _MISSING = required)."""

    def check(path: str, v: Any) -> dict[str, Any]:
        if not isinstance(v, dict):
            raise ConfigError(path, v, f"must be a table (got {_type_name(v)})")
        out: dict[str, Any] = {}
        for key in v:
            if key not in schema:
                where = f"{path}." if path else ""
                raise ConfigError(
                    f"{where}{key}",
                    v[key],
                    f"unknown key{did_you_mean(key, schema)}; allowed: {', '.join(schema)}",
                )
        for key, (chk, default) in schema.items():
            sub = f"{path}.{key}" if path else key
            if key in v:
                out[key] = chk(sub, v[key])
            elif default is _MISSING:
                raise ConfigError(sub, "(missing)", "is required")
            elif default is not None:
                out[key] = default
        return out

    return check


def table_array(
    make: Callable[[str, dict[str, Any]], dict[str, Any]], min_length: int = 0
) -> Check:
    """An array of tables, each validated by ``make(path, table)``."""

    def check(path: str, v: Any) -> list[dict[str, Any]]:
        if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
            raise ConfigError(
                path,
                v if not isinstance(v, list) else "(array)",
                f"must be an array of tables ([[{path}]])",
            )
        if len(v) < min_length:
            raise ConfigError(
                path, v, f"needs at least {min_length} entr{'y' if min_length == 1 else 'ies'}"
            )
        return [make(f"{path}[{i}]", x) for i, x in enumerate(v)]

    return check
