"""The case-file schema: every section's keys, their checks and defaults.

Choice lists come from the registries (bases, recoveries, materials, kinematics,
stiffness, linear solvers), so a new strategy is accepted without editing this file.
"""

from __future__ import annotations

import math
from typing import Any

from ..basis import BASES
from ..errors import CmpmInputError
from ..kinematics import KINEMATICS
from ..materials.base import MATERIALS
from ..recovery import RECOVERIES
from ..solver.linear import LINEAR_SOLVERS
from ..stiffness import STIFFNESS
from .checks import (
    _MISSING,
    Check,
    ConfigError,
    array,
    boolean,
    choice,
    integer,
    interval,
    number,
    registered,
    table,
    table_array,
    text,
)

# -- the schema ------------------------------------------------------------------------------
SIDES = ("left", "right", "bottom", "top")
COMPONENTS = ("x", "y")

ANALYSIS = table(
    {
        "kinematics": (registered(KINEMATICS), "plane_strain"),
        "strain": (choice("small", "finite"), "small"),
        "steps": (integer(1), None),
        "factors": (array(number()), None),
        "time_step": (number(0.0, lo_open=True), None),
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
    "type": (registered(MATERIALS), "linear_elastic"),
    "density": (number(0.0), 0.0),
}
ELASTIC: dict[str, tuple[Check, Any]] = {
    "E": (number(0.0, lo_open=True), _MISSING),
    "nu": (number(-1.0, 0.5, lo_open=True, hi_open=True), _MISSING),
}
#: the viscoplastic regularisation of a plastic model (cmpm.materials.viscous) [s]
VISCOUS: dict[str, tuple[Check, Any]] = {"relaxation_time": (number(0.0, lo_open=True), None)}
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
        **VISCOUS,
    },
    "tresca": {**ELASTIC, "su": (number(0.0, lo_open=True), _MISSING), **VISCOUS},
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
        **VISCOUS,
    },
    "drucker_prager": {
        **ELASTIC,
        **FRICTION,
        "match": (choice("plane_strain", "outer", "inner"), "plane_strain"),
        **VISCOUS,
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
        "side": (choice(*SIDES), None),
        "segment": (array(array(number(), 2), 2), None),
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
        # (the registry's knon_gauss is the knon stiffness chosen by integration = "gauss")
        "stiffness": (registered(STIFFNESS, exclude=("knon_gauss",)), "kconst"),
        "basis": (registered(BASES), "standard"),
        "recovery": (registered(RECOVERIES), "standard"),
        "integration": (choice("mp", "gauss"), "mp"),
        "rhs": (choice("incremental", "equilibrium"), "incremental"),
        "volume_update": (choice("det_f", "linear"), "det_f"),
        "locking": (choice("none", "bbar", "fbar"), "none"),
        "cmpm": (CMPM, {"layers": 1, "variant": "lagrange", "q8": "serendipity8"}),
    }
)
SOLVER_KEYS: dict[str, tuple[Check, Any]] = {
    "linear": (choice(*LINEAR_SOLVERS, "auto"), "superlu"),
    "tolerance": (number(0.0, 1.0, lo_open=True, hi_open=True), 1e-12),
    "mode": (choice("newton", "paper"), "newton"),
    "tangent": (choice("consistent", "elastic"), "consistent"),
    "refresh": (choice("iteration", "step"), "iteration"),
    "max_iterations": (integer(1), 25),
    "residual_tolerance": (number(0.0, 1.0, lo_open=True, hi_open=True), 1e-9),
    "correction_tolerance": (number(0.0, 1.0, lo_open=True, hi_open=True), 1e-12),
    "line_search": (boolean, True),
    "max_cutbacks": (integer(0), 5),
    "memory": (choice("fast", "low"), "fast"),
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
        "moved": (number(0.0, lo_open=True), 0.1),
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
                "element_test",
                "elastica",
            ),
            _MISSING,
        ),
    }
)
#: a log-normal random field of one material's strength or tan φ (cmpm.randomfield)
RANDOM_FIELD = table(
    {
        "material": (text, _MISSING),
        "property": (choice("strength", "tan_phi"), "strength"),
        "correlation": (number(-1.0, 1.0, lo_open=True, hi_open=True), 0.0),
        "mean": (number(0.0, lo_open=True), _MISSING),
        "cov": (number(0.0, lo_open=True), _MISSING),
        "scale": (array(number(0.0, lo_open=True), 2), _MISSING),
        "covariance": (choice("exponential", "gaussian", "matern"), "exponential"),
        "nu": (number(0.0, lo_open=True), 1.5),
        "averaging": (choice("point", "domain"), "domain"),
        "sub_points": (integer(1), 4),
        "seed": (integer(0), 0),
    }
)
#: the material types whose tan φ a random field may replace
FIELD_FRICTION = ("mohr_coulomb", "drucker_prager")
#: the strength parameter a random field replaces, by material type
FIELD_STRENGTH = {"tresca": "su", "mohr_coulomb": "c", "drucker_prager": "c",
                  "von_mises": "sigma_y"}  # fmt: skip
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
    "random_fields": (None, []),  # type: ignore[dict-item]
    "method": (METHOD, None),
    "solver": (SOLVER, None),
    "output": (OUTPUT, None),
    "analytic": (ANALYTIC, None),
    "strength_reduction": (STRENGTH_REDUCTION, None),
}


def _material(path: str, v: dict[str, Any]) -> dict[str, Any]:
    kind = v.get("type", "linear_elastic")
    registered(MATERIALS)(f"{path}.type", kind)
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
    if kind == "traction" and ("side" in out) == ("segment" in out):
        raise ConfigError(
            f"{path}.side", v.get("side", "(missing)"),
            "give exactly one of side (a grid side) or segment = [[x0, y0], [x1, y1]]",
        )  # fmt: skip
    if kind == "traction" and "segment" in out and "extent" in out:
        raise ConfigError(f"{path}.extent", out["extent"], "applies to a side, not a segment")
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
            "type": (choice("load", "strength_reduction"), "load"),
            "steps": (integer(0), _MISSING),
            "factors": (array(number()), None),
            "time_step": (number(0.0, lo_open=True), None),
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
    if out["type"] == "strength_reduction":
        for key in ("loads", "initial_stress", "factors"):
            if out.get(key):
                raise ConfigError(
                    f"{path}.{key}", "(given)", "a strength_reduction stage has no loads, "
                    "factors or initial stress: its steps ramp the strength reduction",
                )  # fmt: skip
        if out["steps"] < 1:
            raise ConfigError(f"{path}.steps", out["steps"], "must be >= 1 (the ramp of F)")
    return out


_ARRAYS = {
    "materials": (_material, 1),
    "bodies": (lambda p, v: BODY(p, v), 1),
    "boundary": (_boundary, 0),
    "loads": (_load, 0),
    "stages": (_stage, 0),
    "random_fields": (lambda p, v: RANDOM_FIELD(p, v), 0),
}


def stage_tables(case: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """(key path prefix, table with steps/factors/boundary/loads) of every stage.

    A case without [[stages]] is one stage made of its [analysis] steps and factors and its
    top-level [[boundary]] and [[loads]].
    """
    a = case["analysis"]
    if case["stages"]:  # [analysis] time_step is every stage's default
        dt = {"time_step": a["time_step"]} if "time_step" in a else {}
        return [(f"stages[{i}].", {**dt, **st}) for i, st in enumerate(case["stages"])]
    one = {"steps": a["steps"], "boundary": case["boundary"], "loads": case["loads"]}
    for key in ("factors", "time_step"):
        if key in a:
            one[key] = a[key]
    return [("", one)]
