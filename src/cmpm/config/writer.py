"""The resolved case written back as TOML (saved next to the results; valid TOML whatever
its strings hold).
"""

from __future__ import annotations

from typing import Any

_TOML_ESCAPES = {"\\": "\\\\", '"': '\\"'}


def _control(ch: str) -> str:
    """A character of a TOML basic string: control characters (forbidden raw) as \\uXXXX."""
    return f"\\u{ord(ch):04X}" if ord(ch) < 0x20 or ord(ch) == 0x7F else ch


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):  # a basic string: backslash, quote and control chars escaped
        return '"' + "".join(_TOML_ESCAPES.get(ch) or _control(ch) for ch in v) + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(type(v))


def dumps(case: dict[str, Any]) -> str:
    """A resolved case as TOML text (round-trips through :func:`loads`)."""
    lines: list[str] = ["# resolved case: every default filled in (written by cmpm)"]

    def tbl(name: str, d: dict[str, Any], header: str) -> None:
        lines.append(f"\n{header}")
        subs, arrays = [], []
        for k, v in d.items():
            if isinstance(v, dict):
                subs.append((k, v))
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                arrays.append((k, v))  # [[name.k]]: an array of tables inside this table
            elif isinstance(v, list) and not v and k in ("boundary", "loads"):
                continue  # an empty array of tables is the default
            else:
                lines.append(f"{k} = {_toml_value(v)}")
        for k, v in subs:
            tbl(f"{name}.{k}", v, f"[{name}.{k}]")
        for k, items in arrays:
            for item in items:
                tbl(f"{name}.{k}", item, f"[[{name}.{k}]]")

    for key, v in case.items():
        if key.startswith("_") or v is None:
            continue
        if isinstance(v, list):
            for item in v:
                tbl(key, item, f"[[{key}]]")
        else:
            tbl(key, v, f"[{key}]")
    return "\n".join(lines) + "\n"
