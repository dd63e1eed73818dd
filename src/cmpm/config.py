"""Case files in TOML: schema, validation with useful messages, and the Problem they build.

A case file has the sections ``[analysis]``, ``[grid]``, ``[[materials]]``, ``[[bodies]]``,
``[[boundary]]``, ``[[loads]]``, ``[method]``, ``[solver]``, ``[output]`` and optionally
``[analytic]`` (see ``docs/case-files.md`` and ``examples/``).  Validation happens before
any computation or output: an unknown key gets a did-you-mean suggestion, a wrong type or
value names the key path (``loads[1].pressure``), the value and what is allowed, and
inconsistent cases (a body outside the grid, a load on a side that does not exist, an
unknown material) are caught.  :func:`resolve` returns the case with every default filled
in; it is written next to the results.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from . import limits
from .basis import BASES
from .constraints import PrescribedDisplacement, SurfaceDisplacement
from .errors import CmpmInputError, did_you_mean
from .geometry import rectangle_integrals, signed_area, validate_polygon
from .grid.structured import StructuredGrid
from .kinematics import get_kinematics
from .loads import NodalLoad, SurfaceTraction
from .materials.base import MATERIALS
from .points import MaterialPoints
from .problem import GeostaticStress, Problem, Settings, Stage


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


# -- the schema ------------------------------------------------------------------------------
SIDES = ("left", "right", "bottom", "top")
COMPONENTS = ("x", "y")

ANALYSIS = table(
    {
        "kinematics": (choice("plane_strain", "axisymmetric"), "plane_strain"),
        "steps": (integer(1), None),
        "factors": (array(number()), None),
        "title": (text, None),
    }
)
GRID = table(
    {
        "element": (choice("q4", "q8"), "q4"),
        "x": (interval, _MISSING),
        "y": (interval, _MISSING),
        "cells": (array(integer(1), 2), _MISSING),
        "pad": (array(integer(0), 4), None),
    }
)
MATERIAL_BASE: dict[str, tuple[Check, Any]] = {
    "name": (text, _MISSING),
    "type": (choice(*MATERIALS.names()), "linear_elastic"),
    "density": (number(0.0), 0.0),
}
ELASTIC: dict[str, tuple[Check, Any]] = {
    "E": (number(0.0, lo_open=True), _MISSING),
    "nu": (number(-1.0, 0.5, lo_open=True, hi_open=True), _MISSING),
}
FRICTION: dict[str, tuple[Check, Any]] = {  # c, phi, psi as for Mohr–Coulomb
    "c": (number(0.0), _MISSING),
    "phi": (number(0.0, 90.0, lo_open=True, hi_open=True), _MISSING),
    "psi": (number(0.0, 90.0, hi_open=True), _MISSING),
}
MATERIAL_PARAMS: dict[str, dict[str, tuple[Check, Any]]] = {
    "linear_elastic": ELASTIC,
    "von_mises": {
        **ELASTIC,
        "sigma_y": (number(0.0, lo_open=True), _MISSING),
        "H": (number(0.0), 0.0),
    },
    "tresca": {**ELASTIC, "su": (number(0.0, lo_open=True), _MISSING)},
    "mohr_coulomb": {
        **ELASTIC,
        **FRICTION,
        "softening": (
            table(
                {
                    **FRICTION,
                    "start": (number(0.0), _MISSING),
                    "end": (number(0.0, lo_open=True), _MISSING),
                }
            ),
            None,
        ),
        "tension_cutoff": (number(0.0), None),
    },
    "drucker_prager": {
        **ELASTIC,
        **FRICTION,
        "match": (choice("plane_strain", "outer", "inner"), "plane_strain"),
    },
}
BODY = table(
    {
        "region": (array(number(), 4), None),
        "polygon": (array(array(number(), 2), min_length=3), None),
        "material": (text, _MISSING),
        "points_per_cell": (integer(1), 2),
        "placement": (choice("gauss", "regular"), "gauss"),
    }
)
BOUNDARY = table(
    {
        "type": (choice("fixed", "displacement", "surface"), _MISSING),
        "side": (choice(*SIDES), None),
        "nodes": (array(integer(0)), None),
        "box": (array(number(), 4), None),
        "components": (array(choice(*COMPONENTS)), None),
        "component": (choice(*COMPONENTS), None),
        "value": (number(), None),
        "per_step": (boolean, False),
        "markers": (choice("nodes", "points"), None),
        "slide": (boolean, None),
    }
)
LOAD_SCHEMAS: dict[str, dict[str, tuple[Check, Any]]] = {
    "gravity": {"g": (array(number(), 2), _MISSING)},
    "traction": {
        "side": (choice(*SIDES), _MISSING),
        "pressure": (number(), None),
        "traction": (array(number(), 2), None),
        "follow": (boolean, True),
        "extent": (interval, None),
    },
    "point": {
        "nodes": (array(integer(0)), None),
        "at": (array(number(), 2), None),
        "force": (array(number(), 2), _MISSING),
    },
}
CMPM = table(
    {
        "layers": (integer(0), 1),
        "variant": (choice("lagrange", "blend"), "lagrange"),
        "q8": (choice("serendipity8", "quartic17"), "serendipity8"),
    }
)
METHOD = table(
    {
        "stiffness": (choice("kconst", "knon"), "kconst"),
        "basis": (choice(*BASES.names()), "standard"),
        "recovery": (choice("standard", "cmpm", "dm", "dm_cmpm"), "standard"),
        "integration": (choice("mp", "gauss"), "mp"),
        "rhs": (choice("incremental", "equilibrium"), "incremental"),
        "volume_update": (choice("det_f", "linear"), "det_f"),
        "locking": (choice("none", "bbar"), "none"),
        "cmpm": (CMPM, {"layers": 1, "variant": "lagrange", "q8": "serendipity8"}),
    }
)
SOLVER_KEYS: dict[str, tuple[Check, Any]] = {
    "linear": (choice("superlu", "auto", "pyamg", "pardiso", "cholmod"), "superlu"),
    "tolerance": (number(0.0, 1.0, lo_open=True, hi_open=True), 1e-12),
    "mode": (choice("newton", "paper"), "newton"),
    "tangent": (choice("consistent", "elastic"), "consistent"),
    "refresh": (choice("iteration", "step"), "iteration"),
    "max_iterations": (integer(1), 25),
    "residual_tolerance": (number(0.0, 1.0, lo_open=True, hi_open=True), 1e-9),
    "correction_tolerance": (number(0.0, 1.0, lo_open=True, hi_open=True), 1e-12),
    "line_search": (boolean, True),
    "max_cutbacks": (integer(0), 5),
}
SOLVER = table(SOLVER_KEYS)
#: a stage's [stages.solver]: any [solver] key, overriding the case's for that stage
STAGE_SOLVER = table({k: (chk, None) for k, (chk, _) in SOLVER_KEYS.items()})
INITIAL_STRESS = table(
    {
        "K0": (number(0.0, lo_open=True), _MISSING),
        "surface": (number(), _MISSING),
        "unit_weight": (number(0.0, lo_open=True), None),
    }
)
OUTPUT = table(
    {
        "folder": (text, None),
        "formats": (array(choice("csv", "vtu", "parquet")), ["csv"]),
        "every": (integer(1), 1),
        "checkpoint_every": (integer(1), 1),
        "smoothing": (array(choice("dm", "dm_cmpm"), min_length=0), []),
        "monitor": (array(array(number(), 2), min_length=0), []),
    }
)
ANALYTIC = table(
    {
        "solution": (
            choice(
                "lame_displacement",
                "lame_pressure",
                "column",
                "surcharge",
                "tresca_cylinder",
                "prandtl_footing",
            ),
            _MISSING,
        ),
    }
)
#: sections that may be absent altogether (the others get their defaults)
STRENGTH_REDUCTION = table(
    {
        "lo": (number(0.0, lo_open=True), 0.5),
        "hi": (number(0.0, lo_open=True), 4.0),
        "tolerance": (number(0.0, lo_open=True), 0.01),
        "max_displacement": (number(0.0, lo_open=True), None),
    }
)
OPTIONAL_SECTIONS = ("analytic", "strength_reduction")
TOP: dict[str, tuple[Check, Any]] = {
    "analysis": (ANALYSIS, _MISSING),
    "grid": (GRID, _MISSING),
    "materials": (None, _MISSING),  # type: ignore[dict-item]
    "bodies": (None, _MISSING),  # type: ignore[dict-item]
    "boundary": (None, []),  # type: ignore[dict-item]
    "loads": (None, []),  # type: ignore[dict-item]
    "stages": (None, []),  # type: ignore[dict-item]
    "method": (METHOD, None),
    "solver": (SOLVER, None),
    "output": (OUTPUT, None),
    "analytic": (ANALYTIC, None),
    "strength_reduction": (STRENGTH_REDUCTION, None),
}


def _material(path: str, v: dict[str, Any]) -> dict[str, Any]:
    kind = v.get("type", "linear_elastic")
    choice(*MATERIALS.names())(f"{path}.type", kind)
    out = table({**MATERIAL_BASE, **MATERIAL_PARAMS[kind]})(path, v)
    try:  # the rules between parameters (psi <= phi, ...) live in the model
        MATERIALS.get(kind, **{k: x for k, x in out.items() if k not in MATERIAL_BASE})
    except CmpmInputError as exc:  # softening.c -> materials[0].softening.c
        raise ConfigError(f"{path}.{exc.field}", exc.value, exc.allowed) from None
    return out


def _load(path: str, v: dict[str, Any]) -> dict[str, Any]:
    if "type" not in v:
        raise ConfigError(
            f"{path}.type", "(missing)", f"is required: one of {', '.join(LOAD_SCHEMAS)}"
        )
    kind = choice(*LOAD_SCHEMAS)(f"{path}.type", v["type"])
    out = table({"type": (text, _MISSING), "per_step": (boolean, False), **LOAD_SCHEMAS[kind]})(
        path, v
    )
    if kind == "traction" and ("pressure" in out) == ("traction" in out):
        raise ConfigError(
            f"{path}.pressure",
            v.get("pressure", "(missing)"),
            "give exactly one of pressure or traction",
        )
    if kind == "point" and ("nodes" in out) == ("at" in out):
        raise ConfigError(
            f"{path}.nodes", v.get("nodes", "(missing)"), "give exactly one of nodes or at"
        )
    return out


def _boundary(path: str, v: dict[str, Any]) -> dict[str, Any]:
    out = BOUNDARY(path, v)
    if sum(k in out for k in ("side", "nodes", "box")) != 1:
        raise ConfigError(
            f"{path}.side", v.get("side", "(missing)"), "give exactly one of side, nodes or box"
        )
    if "box" in out:
        bx0, bx1, by0, by1 = out["box"]
        if not (bx1 >= bx0 and by1 >= by0):
            raise ConfigError(
                f"{path}.box", out["box"], "must be [x0, x1, y0, y1], x0 <= x1, y0 <= y1"
            )
    if out["type"] == "fixed":
        out.setdefault("components", ["x", "y"])
        for k in ("component", "value"):
            if k in out:
                raise ConfigError(
                    f"{path}.{k}", out[k], "not used by type = fixed (use components)"
                )
    else:
        for k in ("component", "value"):
            if k not in out:
                raise ConfigError(
                    f"{path}.{k}", "(missing)", f"is required for type = {out['type']}"
                )
        if "components" in out:
            raise ConfigError(f"{path}.components", out["components"], "only for type = fixed")
    if out["type"] != "surface":
        for k in ("markers", "slide"):
            if k in out:
                raise ConfigError(f"{path}.{k}", out[k], "only for type = surface")
    return out


def _nonzero_sum(path: str, factors: list[float]) -> None:
    """The load of a step is its factor over the sum of the factors (the totals of the
    stage are reached at its end): a zero sum cannot be divided by."""
    if abs(math.fsum(factors)) <= 1e-12 * max(1.0, max(abs(f) for f in factors)):
        raise ConfigError(
            path, factors, "must not sum to zero (each step applies factor / sum of the loads)"
        )


def _stage(path: str, v: dict[str, Any]) -> dict[str, Any]:
    out = table(
        {
            "name": (text, None),
            "steps": (integer(0), _MISSING),
            "factors": (array(number()), None),
            "initial_stress": (INITIAL_STRESS, None),
            "solver": (STAGE_SOLVER, None),
            "boundary": (table_array(_boundary), []),
            "loads": (table_array(_load), []),
        }
    )(path, v)
    if out["steps"] == 0 and "initial_stress" not in out:
        raise ConfigError(
            f"{path}.steps", 0, "must be >= 1 (only a stage with initial_stress may have none)"
        )
    if "factors" in out and len(out["factors"]) != out["steps"]:
        raise ConfigError(
            f"{path}.factors", out["factors"], f"needs one factor per step ({out['steps']})"
        )
    if "factors" in out and "initial_stress" not in out:
        _nonzero_sum(f"{path}.factors", out["factors"])
    return out


_ARRAYS = {
    "materials": (_material, 1),
    "bodies": (lambda p, v: BODY(p, v), 1),
    "boundary": (_boundary, 0),
    "loads": (_load, 0),
    "stages": (_stage, 0),
}


def resolve(raw: dict[str, Any]) -> dict[str, Any]:
    """Validate a parsed case and return it with every default filled in."""
    for key in raw:
        if key not in TOP:
            raise ConfigError(
                key,
                raw[key] if not isinstance(raw[key], dict) else "(table)",
                f"unknown section{did_you_mean(key, TOP)}; allowed: {', '.join(TOP)}",
            )
    case: dict[str, Any] = {}
    for key, (chk, default) in TOP.items():
        if key in _ARRAYS:
            make, min_len = _ARRAYS[key]
            if key not in raw and default is _MISSING:
                raise ConfigError(key, "(missing)", f"is required: at least one [[{key}]] table")
            case[key] = table_array(make, min_len)(key, raw.get(key, []))
        elif key in raw:
            case[key] = chk(key, raw[key])
        elif default is _MISSING:
            raise ConfigError(key, "(missing)", f"is required: a [{key}] table")
        elif key in OPTIONAL_SECTIONS:
            case[key] = None  # absent, not a table of defaults
        else:
            case[key] = chk(key, {})
    _pad_grid(case)
    _size_limits(case)  # first: the other checks may build the grid
    _consistency(case)
    _method_consistency(case)
    return case


def _pad_grid(case: dict[str, Any]) -> None:
    """``[grid] pad = [left, right, bottom, top]``: empty cells of the same spacing added
    around x, y, room for the material to move into (a slope's run-out).  The resolved
    case holds the padded extent and cell counts (and no pad), so resolving it again gives
    the same grid."""
    g = case["grid"]
    pad = g.pop("pad", None)
    if not pad:
        return
    left, right, bottom, top = pad
    (x0, x1), (y0, y1) = g["x"], g["y"]
    nx, ny = g["cells"]
    hx, hy = (x1 - x0) / nx, (y1 - y0) / ny
    if case["analysis"]["kinematics"] == "axisymmetric" and x0 - left * hx < 0:
        raise ConfigError(
            "grid.pad", pad, f"{left} cell(s) on the left would put the grid at r < 0 "
            f"(x0 = {x0:g}, h = {hx:g})",
        )  # fmt: skip
    g["x"] = [x0 - left * hx, x1 + right * hx]
    g["y"] = [y0 - bottom * hy, y1 + top * hy]
    g["cells"] = [nx + left + right, ny + bottom + top]


def estimate_memory(case: dict[str, Any]) -> tuple[int, int, float]:
    """(material points, grid nodes, bytes) a case will need, from its tables alone."""
    g = case["grid"]
    nx, ny = g["cells"]
    (x0, x1), (y0, y1) = g["x"], g["y"]
    hx, hy = (x1 - x0) / nx, (y1 - y0) / ny
    points = 0
    for b in case["bodies"]:
        bx0, bx1, by0, by1 = body_box(b)
        cx = max(0, min(nx, round((bx1 - x0) / hx)) - max(0, round((bx0 - x0) / hx)))
        cy = max(0, min(ny, round((by1 - y0) / hy)) - max(0, round((by0 - y0) / hy)))
        points += cx * cy * b["points_per_cell"] ** 2
    nodes = (nx + 1) * (ny + 1) + (nx * (ny + 1) + ny * (nx + 1) if g["element"] == "q8" else 0)
    est = limits.estimate(points, nodes, g["element"], case["method"]["basis"])
    return points, nodes, est


def _size_limits(case: dict[str, Any]) -> None:
    """Refuse, before anything is allocated, a case that cannot fit in this machine's
    memory (with the estimate), and CMPM layers beyond the grid (they would do nothing)."""
    points, nodes, _ = estimate_memory(case)
    try:
        limits.check_memory(
            points, nodes, "grid.cells", case["grid"]["cells"],
            "use fewer cells or a smaller points_per_cell", case["grid"]["element"],
            case["method"]["basis"],
        )  # fmt: skip
    except CmpmInputError as exc:
        raise ConfigError(exc.field, exc.value, exc.allowed) from None
    layers = case["method"]["cmpm"]["layers"]
    most = max(case["grid"]["cells"])
    if layers > most:
        raise ConfigError(
            "method.cmpm.layers", layers,
            f"must be at most {most} (the cells across the grid): more layers than cells "
            "have no effect",
        )  # fmt: skip


def stage_tables(case: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """(key path prefix, table with steps/factors/boundary/loads) of every stage.

    A case without [[stages]] is one stage made of its [analysis] steps and factors and its
    top-level [[boundary]] and [[loads]].
    """
    if case["stages"]:
        return [(f"stages[{i}].", st) for i, st in enumerate(case["stages"])]
    a = case["analysis"]
    one = {"steps": a["steps"], "boundary": case["boundary"], "loads": case["loads"]}
    if "factors" in a:
        one["factors"] = a["factors"]
    return [("", one)]


def _consistency(case: dict[str, Any]) -> None:
    a, g = case["analysis"], case["grid"]
    if case["stages"]:
        for key in ("steps", "factors"):
            if key in a:
                raise ConfigError(
                    f"analysis.{key}", a[key], "give steps per stage ([[stages]] steps)"
                )
        for key in ("boundary", "loads"):
            if case[key]:
                raise ConfigError(
                    key, "(top level)", f"with [[stages]], give [[stages.{key}]] per stage"
                )
        if case.get("analytic"):
            raise ConfigError(
                "analytic.solution",
                case["analytic"]["solution"],
                "the analytic comparisons apply to single-stage cases only",
            )
    elif "steps" not in a:
        raise ConfigError("analysis.steps", "(missing)", "is required (or give [[stages]])")
    else:
        steps = a["steps"]
        if "factors" in a and len(a["factors"]) != steps:
            raise ConfigError(
                "analysis.factors", a["factors"], f"needs one factor per step ({steps})"
            )
        if "factors" in a:
            _nonzero_sum("analysis.factors", a["factors"])
    (x0, x1), (y0, y1) = g["x"], g["y"]
    if a["kinematics"] == "axisymmetric" and x0 < 0:
        raise ConfigError("grid.x", g["x"], "axisymmetric grids need r >= 0")
    names = [m["name"] for m in case["materials"]]
    if len(set(names)) != len(names):
        raise ConfigError("materials", names, "material names must be unique")
    for i, b in enumerate(case["bodies"]):
        path = f"bodies[{i}]"
        if (b.get("region") is None) == (b.get("polygon") is None):
            raise ConfigError(
                path, "both" if b.get("region") is not None else "neither",
                "give exactly one of region = [x0, x1, y0, y1] or polygon = [[x, y], ...] "
                "(vertices counter-clockwise)",
            )  # fmt: skip
        if b.get("polygon") is not None:
            try:
                V = validate_polygon(b["polygon"], f"{path}.polygon")
                MaterialPoints.fill_polygon(
                    build_grid(case), get_kinematics(a["kinematics"]), V, 1, "regular"
                )  # the outline's checks against the grid, on one point per cell
            except CmpmInputError as exc:
                raise ConfigError(exc.field, exc.value, exc.allowed) from None
            if b["material"] not in names:
                raise ConfigError(
                    f"{path}.material", b["material"],
                    f"must name a material: {', '.join(names)}"
                    f"{did_you_mean(b['material'], names)}",
                )  # fmt: skip
            continue
        bx0, bx1, by0, by1 = b["region"]
        if not (bx1 > bx0 and by1 > by0):
            raise ConfigError(
                f"{path}.region", b["region"], "must be [x0, x1, y0, y1] with x0 < x1, y0 < y1"
            )
        if bx0 < x0 or bx1 > x1 or by0 < y0 or by1 > y1:
            raise ConfigError(
                f"{path}.region",
                b["region"],
                f"must lie inside the grid [{x0:g}, {x1:g}] x [{y0:g}, {y1:g}]",
            )
        if b["material"] not in names:
            raise ConfigError(
                f"{path}.material",
                b["material"],
                f"must name a material: {', '.join(names)}{did_you_mean(b['material'], names)}",
            )
        grid = build_grid(case)
        centres = grid.cell_centres()
        inside = (
            (centres[:, 0] > bx0)
            & (centres[:, 0] < bx1)
            & (centres[:, 1] > by0)
            & (centres[:, 1] < by1)
        )
        if not inside.any():
            raise ConfigError(
                f"{path}.region", b["region"], "contains no cell centre (too small for the grid)"
            )
    grid = build_grid(case)
    n_nodes = grid.n_nodes
    for pre, st in stage_tables(case):
        for i, bc in enumerate(st["boundary"]):
            for n in bc.get("nodes", []):
                if n >= n_nodes:
                    raise ConfigError(
                        f"{pre}boundary[{i}].nodes", n, f"node ids are 0..{n_nodes - 1}"
                    )
            if "box" in bc and boundary_nodes(grid, bc).size == 0:
                raise ConfigError(f"{pre}boundary[{i}].box", bc["box"], "contains no grid node")
        for i, ld in enumerate(st["loads"]):
            for n in ld.get("nodes", []):
                if n >= n_nodes:
                    raise ConfigError(f"{pre}loads[{i}].nodes", n, f"node ids are 0..{n_nodes - 1}")
            if "at" in ld:
                px, py = ld["at"]
                if not (x0 <= px <= x1 and y0 <= py <= y1):
                    raise ConfigError(f"{pre}loads[{i}].at", ld["at"], "must lie inside the grid")
    if (
        case.get("analytic")
        and case["analytic"]["solution"].startswith("lame")
        and a["kinematics"] != "axisymmetric"
    ):
        raise ConfigError(
            "analytic.solution", case["analytic"]["solution"], "the Lamé cylinder is axisymmetric"
        )
    if case.get("analytic") and case["analytic"]["solution"] == "prandtl_footing":
        surfaces = [b for b in case["boundary"] if b["type"] == "surface"]
        first = case["materials"][0]
        if first["type"] not in ("tresca", "mohr_coulomb") or not surfaces:
            raise ConfigError(
                "analytic.solution",
                "prandtl_footing",
                "needs a tresca or mohr_coulomb first material and the footing base as the "
                "first surface condition",
            )
        if first["type"] == "mohr_coulomb" and (first.get("softening") or first["c"] <= 0):
            raise ConfigError(
                "analytic.solution",
                "prandtl_footing",
                "compares with c N_c: needs c > 0 and no softening",
            )
    if case.get("analytic") and case["analytic"]["solution"] == "tresca_cylinder":
        if a["kinematics"] != "axisymmetric" or case["materials"][0]["type"] != "tresca":
            raise ConfigError(
                "analytic.solution",
                "tresca_cylinder",
                "needs an axisymmetric case whose first material is tresca",
            )
        p = sum(ld.get("pressure", 0.0) for ld in case["loads"] if ld["type"] == "traction")
        ri, re = case["grid"]["x"]
        limit = 2.0 * case["materials"][0]["su"] * math.log(re / ri)
        if not 0.0 <= p < limit:
            raise ConfigError(
                "analytic.solution",
                "tresca_cylinder",
                f"the internal pressure {p:g} kPa must be below the limit {limit:.6g} kPa",
            )


#: where a Settings field lives in a case file
_SETTING_KEYS = {
    "locking": "method.locking",
    "recovery": "method.recovery",
    "integration": "method.integration",
    "rhs": "method.rhs",
}


def _method_consistency(case: dict[str, Any]) -> None:
    nonlinear = [m["name"] for m in case["materials"] if m["type"] != "linear_elastic"]
    for k, st in enumerate(case["stages"] or [None]):
        pre = "solver" if st is None or "mode" not in st.get("solver", {}) else (
            f"stages[{k}].solver"
        )  # fmt: skip
        try:
            chosen = settings(case, k if st is not None else None)
        except CmpmInputError as exc:
            path = _SETTING_KEYS.get(exc.field, f"{pre}.{exc.field}")
            raise ConfigError(path, exc.value, exc.allowed) from None
        g, m = case["grid"], case["method"]
        if chosen.solution == "newton" and g["element"] == "q8" and m["recovery"] == "cmpm":
            one_cell = min(g["cells"]) < 2
            if m["cmpm"]["q8"] == "serendipity8" or one_cell:
                raise ConfigError(
                    "method.cmpm.q8",
                    m["cmpm"]["q8"],
                    "the 8-node sub-region form leaves every mid-side node out of the "
                    "composite strain, so it cannot drive the material under Newton: use "
                    "q8 = 'quartic17'"
                    + (" on a grid with at least 2 cells in both directions" if one_cell else "")
                    + ", recovery = 'standard', or mode = 'paper'",
                )
        if chosen.solution == "paper" and nonlinear:
            raise ConfigError(
                f"{pre}.mode",
                "paper",
                "one linear solve per step is exact only for linear elasticity; material(s) "
                f"{', '.join(nonlinear)} need mode = 'newton'",
            )

    basis = case["method"]["basis"]
    try:
        BASES.get(basis).supports(build_grid(case))
    except CmpmInputError as exc:
        raise ConfigError(
            "method.basis", basis, f"{exc.allowed} (grid.element = {case['grid']['element']!r})"
        ) from None


def load(path: str | Path) -> dict[str, Any]:
    """Read and validate a case file; TOML syntax errors name the line."""
    p = Path(path)
    try:
        text_ = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError("case file", str(p), f"cannot be read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(
            "case file", str(p), f"is not UTF-8 text (byte {exc.object[exc.start]:#04x} at "
            f"offset {exc.start}); TOML files are UTF-8",
        ) from None  # fmt: skip
    return loads(text_, str(p))


def loads(source: str, name: str = "<case>") -> dict[str, Any]:
    """Parse and validate TOML text."""
    try:
        raw = tomllib.loads(source)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("case file", name, f"is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError("case file", name, "nests arrays or tables too deeply") from None
    except ValueError as exc:  # e.g. an integer literal beyond Python's digit limit
        raise ConfigError("case file", name, f"is not a usable TOML file ({exc})") from None
    return resolve(raw)


# -- building the problem ----------------------------------------------------------------------
def build_grid(case: dict[str, Any]) -> StructuredGrid:
    """The grid of a resolved case."""
    g = case["grid"]
    return StructuredGrid.rectangle(
        g["x"][0], g["x"][1], g["y"][0], g["y"][1], g["cells"][0], g["cells"][1], g["element"]
    )


def settings(case: dict[str, Any], stage: int | None = None) -> Settings:
    """Method settings of a resolved case (of ``stage``: its [stages.solver] overrides)."""
    m = case["method"]
    solver = dict(case["solver"])
    if stage is not None:
        solver.update(case["stages"][stage].get("solver", {}))
    opts = dict(m["cmpm"]) if m["recovery"] in ("cmpm", "dm_cmpm") else {}
    return Settings(
        stiffness=m["stiffness"],
        basis=m["basis"],
        recovery=m["recovery"],
        recovery_options=opts,
        solver=solver["linear"],
        volume_update=m["volume_update"],
        locking=m["locking"],
        rhs=m["rhs"],
        integration=m["integration"],
        tolerance=solver["tolerance"],
        solution=solver["mode"],
        **{k: solver[k] for k in NEWTON_KEYS},
    )


#: [solver] keys that are Newton settings, named as in :class:`~cmpm.problem.Settings`
NEWTON_KEYS = (
    "tangent",
    "refresh",
    "max_iterations",
    "residual_tolerance",
    "correction_tolerance",
    "line_search",
    "max_cutbacks",
)


def boundary_nodes(grid: StructuredGrid, bc: dict[str, Any]) -> np.ndarray:
    """Grid nodes of a [[boundary]]: a side, explicit ids, or a coordinate box (inclusive,
    with a tolerance of 1e-9 cell sizes)."""
    if "side" in bc:
        return grid.nodes_on(bc["side"])
    if "nodes" in bc:
        return np.asarray(bc["nodes"], np.intp)
    x0, x1, y0, y1 = bc["box"]
    tol = 1e-9 * float(np.min(np.diff(grid.xs)) + np.min(np.diff(grid.ys)))
    x, y = grid.nodes[:, 0], grid.nodes[:, 1]
    inside = (x >= x0 - tol) & (x <= x1 + tol) & (y >= y0 - tol) & (y <= y1 + tol)
    return np.flatnonzero(inside)


def surface_points(grid: StructuredGrid, nodes: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Marker positions for ``markers = "points"``: the layer of material points (positions
    x (n, 2)) nearest to the selected nodes, which must lie on one grid line, among the
    points whose coordinate along that line falls within the nodes' extent (open at the
    ends, where a point belongs to the next span)."""
    lo, hi = grid.nodes[nodes].min(axis=0), grid.nodes[nodes].max(axis=0)
    tol = 1e-9 * float(np.ptp(grid.nodes[:, 0]) + np.ptp(grid.nodes[:, 1]))
    flat = hi - lo <= tol
    if flat.sum() != 1:
        raise ConfigError(
            "boundary.markers", "points", "needs surface nodes on one grid line (x or y const)"
        )
    normal, along = int(np.flatnonzero(flat)[0]), int(np.flatnonzero(~flat)[0])
    within = (x[:, along] > lo[along] - tol) & (x[:, along] < hi[along] - tol)
    if not within.any():
        raise ConfigError("boundary.markers", "points", "no material point lies along the nodes")
    dist = np.abs(x[:, normal] - lo[normal])
    near = within & (dist <= dist[within].min() + tol)
    return x[near].copy()


def _build_stage(
    table_: dict[str, Any],
    grid: StructuredGrid,
    name: str = "",
    ramped: bool = True,
    points: np.ndarray | None = None,
) -> Stage:
    """The :class:`~cmpm.problem.Stage` of one stage table (conditions, loads, steps);
    ``points``: the initial point positions (n, 2), for surface markers on points (first
    stage only)."""
    steps = table_["steps"]
    factors = np.asarray(table_.get("factors", [1.0] * steps), float)
    total = float(np.sum(factors)) if ramped else 1.0

    def per(item: dict[str, Any], v: Any) -> np.ndarray:
        # values are totals over the stage unless per_step = true (a K0 stage applies its
        # loads at once: they are totals)
        if item.get("per_step") or not ramped:
            return np.asarray(v, float)
        return np.asarray(v, float) / total

    disp, surfaces = [], []
    for bc in table_["boundary"]:
        nodes = boundary_nodes(grid, bc)
        if bc["type"] == "fixed":
            disp += [
                PrescribedDisplacement(nodes, COMPONENTS.index(c), 0.0) for c in bc["components"]
            ]
        elif bc["type"] == "displacement":
            disp.append(
                PrescribedDisplacement(
                    nodes, COMPONENTS.index(bc["component"]), float(per(bc, bc["value"]))
                )
            )
        else:
            # markers start at the selected nodes (or the nearest layer of points) and
            # then follow the material
            if bc.get("markers", "nodes") == "points":
                if points is None:
                    raise ConfigError(
                        "stages.boundary.markers", "points",
                        "is allowed in the first stage only (later stages start from moved "
                        "points); use markers = \"nodes\"",
                    )  # fmt: skip
                pos = surface_points(grid, nodes, points)
            else:
                pos = np.unique(grid.nodes[nodes], axis=0)
            surfaces.append(
                SurfaceDisplacement(
                    pos,
                    COMPONENTS.index(bc["component"]),
                    float(per(bc, bc["value"])),
                    bool(bc.get("slide", False)),
                )
            )
    loads, tractions, gravity = [], [], np.zeros(2)
    for ld in table_["loads"]:
        if ld["type"] == "gravity":
            gravity = gravity + per(ld, ld["g"])
        elif ld["type"] == "traction":
            kw = (
                {"pressure": float(per(ld, ld["pressure"]))}
                if "pressure" in ld
                else {"traction": per(ld, ld["traction"])}
            )
            ext = tuple(ld["extent"]) if "extent" in ld else None
            try:
                tractions.append(
                    SurfaceTraction.on_side(grid, ld["side"], extent=ext, follow=ld["follow"], **kw)
                )
            except CmpmInputError as exc:  # extent -> loads.extent (the key of the file)
                raise ConfigError(f"loads.{exc.field}", exc.value, exc.allowed) from None
        else:
            nodes = (
                np.asarray(ld["nodes"], np.intp)
                if "nodes" in ld
                else np.array(
                    [int(np.argmin(np.linalg.norm(grid.nodes - np.asarray(ld["at"]), axis=1)))]
                )
            )
            f = per(ld, ld["force"])
            loads += [NodalLoad(nodes, c, float(f[c])) for c in (0, 1) if f[c] != 0.0]
    k0 = table_.get("initial_stress")
    return Stage(
        steps, disp, surfaces, loads, tractions, gravity, scale=factors,
        initial_stress=GeostaticStress(k0["surface"], k0["K0"], k0.get("unit_weight"))
        if k0 else None,
        name=name,
    )  # fmt: skip


def body_box(b: dict[str, Any]) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1): a body's region, or the bounding box of its polygon."""
    if b.get("polygon") is not None:
        V = np.asarray(b["polygon"], dtype=float)
        return (
            float(V[:, 0].min()),
            float(V[:, 0].max()),
            float(V[:, 1].min()),
            float(V[:, 1].max()),
        )
    if b.get("region") is None:  # neither: refused by the body checks
        return 0.0, 0.0, 0.0, 0.0
    x0, x1, y0, y1 = b["region"]
    return x0, x1, y0, y1


def _refuse_overlapping_bodies(grid: StructuredGrid, bodies: list[dict[str, Any]]) -> None:
    """Two bodies filling the same area would put two sets of points there (twice the
    mass and stiffness): refuse it, naming the bodies.  A rectangular region owns the
    cells whose centres it holds; a polygon owns its exact area in each cell, so two
    polygons may share a cut cell (a layer boundary through it) as long as their areas
    there add up to at most the cell's."""
    cells = np.arange(grid.n_cells)
    ex, ey = cells % grid.nx, cells // grid.nx
    h = grid.cell_size(cells)
    cell_area = h[:, 0] * h[:, 1]
    c = grid.cell_centres()
    filled = np.zeros(grid.n_cells)
    first = np.full(grid.n_cells, -1)
    for i, b in enumerate(bodies):
        area = np.zeros(grid.n_cells)
        if b.get("polygon") is not None:
            key, value = "polygon", "overlapping"
            V = np.asarray(b["polygon"], dtype=float)
            if signed_area(V) < 0:
                V = V[::-1]
            x0, x1, y0, y1 = body_box(b)
            near = np.flatnonzero(
                (grid.xs[ex + 1] > x0) & (grid.xs[ex] < x1)
                & (grid.ys[ey + 1] > y0) & (grid.ys[ey] < y1)
            )  # fmt: skip
            a, _, _ = rectangle_integrals(
                V, grid.xs[ex[near]], grid.xs[ex[near] + 1], grid.ys[ey[near]],
                grid.ys[ey[near] + 1],
            )  # fmt: skip
            area[near] = np.maximum(a, 0.0)
        else:
            key, value = "region", b["region"]
            x0, x1, y0, y1 = b["region"]
            inside = (c[:, 0] > x0) & (c[:, 0] < x1) & (c[:, 1] > y0) & (c[:, 1] < y1)
            area[inside] = cell_area[inside]
        over = (area > 1e-12 * cell_area) & (filled + area > cell_area * (1.0 + 1e-9))
        if over.any():
            j = int(first[np.flatnonzero(over)[0]])
            raise ConfigError(
                f"bodies[{i}].{key}", value,
                f"overlaps bodies[{j}] in {int(over.sum())} cell(s): their points would be "
                "duplicated; make the bodies disjoint",
            )  # fmt: skip
        first[(area > 0) & (first < 0)] = i
        filled += area


def build_problem(case: dict[str, Any]) -> Problem:
    """The :class:`~cmpm.problem.Problem` of a resolved case."""
    a = case["analysis"]
    kin = get_kinematics(a["kinematics"])
    grid = build_grid(case)
    mats = {m["name"]: i for i, m in enumerate(case["materials"])}
    materials = [
        MATERIALS.get(m["type"], **{k: v for k, v in m.items() if k not in MATERIAL_BASE})
        for m in case["materials"]
    ]  # one per [[materials]] entry, in order: the points' material ids index this list
    parts = []
    for b in case["bodies"]:
        dens = case["materials"][mats[b["material"]]]["density"]
        if b.get("polygon") is not None:
            parts.append(
                MaterialPoints.fill_polygon(
                    grid, kin, np.asarray(b["polygon"], dtype=float), b["points_per_cell"],
                    b["placement"], material=mats[b["material"]], density=dens,
                )
            )  # fmt: skip
            continue
        x0, x1, y0, y1 = b["region"]
        parts.append(
            MaterialPoints.fill(
                grid,
                kin,
                (x0, x1, y0, y1),
                b["points_per_cell"],
                b["placement"],
                material=mats[b["material"]],
                density=dens,
            )
        )
    _refuse_overlapping_bodies(grid, case["bodies"])
    points = MaterialPoints(
        np.vstack([p.position for p in parts]),
        np.concatenate([p.volume for p in parts]),
        material=np.concatenate([p.material for p in parts]),
        mass=np.concatenate([p.mass for p in parts]),
        domain=np.concatenate([p.domain for p in parts]),
    )
    stages = []
    for k, (_, st) in enumerate(stage_tables(case)):
        stage = _build_stage(
            st, grid, st.get("name", ""), "initial_stress" not in st,
            points.position if k == 0 else None,
        )  # fmt: skip
        if case["stages"] and "solver" in st:
            stage.settings = settings(case, k)
        stages.append(stage)
    first = stages[0]
    return Problem(
        grid, points, kin, materials, first.displacements, first.surfaces, first.loads,
        first.tractions, first.gravity, first.body_force, first.n_steps, first.scale,
        first.initial_stress, stages[1:], first.settings,
    )  # fmt: skip


# -- writing TOML (the resolved case) -------------------------------------------------------------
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
