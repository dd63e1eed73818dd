"""Reading and resolving a case: TOML parsing, the schema, defaults, size limits and the
cross-checks between sections (all before any computation or output).
"""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Any

from .. import limits
from ..basis import BASES
from ..errors import CmpmInputError, did_you_mean
from ..geometry import validate_polygon
from ..kinematics import get_kinematics
from ..points import MaterialPoints
from .build import body_box, boundary_nodes, build_grid, settings
from .checks import _MISSING, ConfigError, table_array
from .schema import (
    _ARRAYS,
    FIELD_FRICTION,
    FIELD_STRENGTH,
    MATERIAL_BASE,
    OPTIONAL_SECTIONS,
    TOP,
    _nonzero_sum,
    stage_tables,
)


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


def editable(case: dict[str, Any]) -> dict[str, Any]:
    """A deep copy of a resolved case that :func:`resolve` takes again after edits (the
    optional sections it left absent, None, are dropped)."""
    return {k: copy.deepcopy(v) for k, v in case.items() if v is not None}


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


def _random_fields(case: dict[str, Any]) -> None:
    """Each [[random_fields]] names a material and a property it may replace, once: the
    strength (su, c, σ_y > 0) or tan φ (Mohr–Coulomb, Drucker–Prager, φ > 0); the
    material neither softens nor (tan φ) has a cut-off; the two fields of one material share
    their correlation structure, averaging and seed (they are generated together), and a
    correlation needs both; gstools is installed."""
    by_name = {m["name"]: m for m in case["materials"]}
    seen: dict[tuple[str, str], int] = {}
    for i, rf in enumerate(case["random_fields"]):
        path = f"random_fields[{i}]"
        name, prop = rf["material"], rf["property"]
        if name not in by_name:
            raise ConfigError(f"{path}.material", name,
                              f"is not a material{did_you_mean(name, by_name)}")  # fmt: skip
        if (name, prop) in seen:
            raise ConfigError(f"{path}.material", name, f"has a random {prop} field already")
        seen[(name, prop)] = i
        m = by_name[name]
        if prop == "strength":
            key = FIELD_STRENGTH.get(m["type"])
            if key is None:
                raise ConfigError(
                    f"{path}.material", name, f"is {m['type']}: a random strength needs one "
                    f"of {', '.join(FIELD_STRENGTH)}",
                )  # fmt: skip
            if not m.get(key, 0.0) > 0:
                what = f"has {key} = {m.get(key)}: the field scales it, give it > 0"
                raise ConfigError(f"{path}.material", name, what)
        else:
            if m["type"] not in FIELD_FRICTION:
                raise ConfigError(
                    f"{path}.material", name, f"is {m['type']}: a random tan_phi needs one of "
                    f"{', '.join(FIELD_FRICTION)}",
                )  # fmt: skip
            if m.get("tension_cutoff") is not None:
                raise ConfigError(f"{path}.material", name, "has a tension cut-off: its "
                                  "apex would move past it with a random tan_phi")  # fmt: skip
        if m.get("softening") is not None:
            raise ConfigError(f"{path}.material", name, f"softens: its softening strains do "
                              f"not scale with a random {prop}")  # fmt: skip
        if rf["sub_points"] > 16:
            raise ConfigError(f"{path}.sub_points", rf["sub_points"], "must be 1..16")
        try:
            import gstools  # noqa: F401
        except ImportError:
            raise ConfigError(
                path, "gstools", "needs gstools: pip install 'cmpm[random]'"
            ) from None
    shared = ("covariance", "scale", "nu", "averaging", "sub_points", "seed")
    for (name, prop), i in seen.items():
        rf = case["random_fields"][i]
        other = seen.get((name, "tan_phi" if prop == "strength" else "strength"))
        if other is None:
            if rf["correlation"] != 0.0:
                raise ConfigError(
                    f"random_fields[{i}].correlation", rf["correlation"], f"needs the other "
                    f"field (strength and tan_phi) of material {name!r}",
                )  # fmt: skip
            continue
        lo, hi = sorted((i, other))
        first, second = case["random_fields"][lo], case["random_fields"][hi]
        for key in shared:
            if first[key] != second[key]:
                raise ConfigError(
                    f"random_fields[{hi}].{key}", second[key],
                    f"must equal random_fields[{lo}].{key} = {first[key]!r}: the strength and "
                    "tan_phi fields of one material are generated together",
                )  # fmt: skip
        rhos = (first["correlation"], second["correlation"])
        if rhos[0] != rhos[1] and 0.0 not in rhos:
            raise ConfigError(
                f"random_fields[{hi}].correlation", rhos[1],
                f"differs from random_fields[{lo}].correlation = {rhos[0]}: give it once",
            )  # fmt: skip


def _reduction_stage(case: dict[str, Any]) -> None:
    """A strength_reduction stage is the last of two or more stages."""
    st = case["stages"]
    for i, s in enumerate(st):
        if s["type"] != "strength_reduction":
            continue
        if i != len(st) - 1:
            raise ConfigError(f"stages[{i}].type", s["type"], "must be the last stage")
        if i == 0:
            raise ConfigError(f"stages[{i}].type", s["type"], "needs earlier stages to "
                              "start from (else use [strength_reduction] alone)")  # fmt: skip


def _time_steps(case: dict[str, Any]) -> None:
    """A viscoplastic material needs every stage with steps to have a duration."""
    viscous = [m["name"] for m in case["materials"] if m.get("relaxation_time") is not None]
    if not viscous:
        return
    for prefix, st in stage_tables(case):
        if st["steps"] and "time_step" not in st:
            key = f"{prefix}time_step" if prefix else "analysis.time_step"
            raise ConfigError(
                key, "(missing)",
                f"material {viscous[0]!r} has a relaxation_time: give the duration of a step "
                "[s] ([analysis] time_step, or per stage)",
            )  # fmt: skip


def time_step_unused(case: dict[str, Any]) -> bool:
    """Whether the case gives step durations that no material uses."""
    if any(m.get("relaxation_time") is not None for m in case["materials"]):
        return False
    return "time_step" in case["analysis"] or any("time_step" in s for s in case["stages"])


def _consistency(case: dict[str, Any]) -> None:
    _random_fields(case)
    _reduction_stage(case)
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
    _time_steps(case)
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
            for px, py in ld.get("segment", []):
                if not (x0 <= px <= x1 and y0 <= py <= y1):
                    raise ConfigError(
                        f"{pre}loads[{i}].segment", ld["segment"], f"must lie inside the grid "
                        f"[{x0:g}, {x1:g}] x [{y0:g}, {y1:g}]",
                    )  # fmt: skip
                if ld["segment"][0] == ld["segment"][1]:
                    raise ConfigError(f"{pre}loads[{i}].segment", ld["segment"],
                                      "must join two distinct points")  # fmt: skip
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
    if case.get("analytic") and case["analytic"]["solution"] == "element_test":
        _check_element_test(case)
    if case.get("analytic") and case["analytic"]["solution"] == "elastica":
        _check_elastica(case)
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
    "strain": "analysis.strain",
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


def _check_element_test(case: dict[str, Any]) -> None:
    """An element test compares with the unconfined plane-strain failure state of the first
    material: plane strain, and a material with a closed form and a strength."""
    from ..analytic.element_tests import failure_stress
    from ..materials.base import MATERIALS

    if case["analysis"]["kinematics"] != "plane_strain":
        raise ConfigError(
            "analytic.solution", "element_test", "is a plane-strain compression: needs "
            "kinematics = \"plane_strain\"",
        )  # fmt: skip
    m = case["materials"][0]
    mat = MATERIALS.get(m["type"], **{k: v for k, v in m.items() if k not in MATERIAL_BASE})
    try:
        sf = failure_stress(mat, "biaxial", 0.0)
    except CmpmInputError as exc:
        raise ConfigError(
            "analytic.solution", "element_test", f"the first material {m['name']!r}: {exc}"
        ) from None
    if not sf < 0.0:
        raise ConfigError(
            "analytic.solution", "element_test", f"the first material {m['name']!r} has no "
            "unconfined strength (c = 0)",
        )  # fmt: skip


def _check_elastica(case: dict[str, Any]) -> None:
    """The elastica compares a cantilever: plane strain, finite strain, a linear-elastic
    first material, the first body a rectangle from x = 0 (the clamp), and a first load
    that is a vertical traction on a segment (the dead tip load)."""
    what = None
    a = case["analysis"]
    tractions = [ld for ld in case["loads"] if ld["type"] == "traction"]
    if a["kinematics"] != "plane_strain" or a.get("strain") != "finite":
        what = 'needs kinematics = "plane_strain" and strain = "finite"'
    elif case["materials"][0]["type"] != "linear_elastic":
        what = "needs a linear_elastic first material"
    elif case["bodies"][0].get("region") is None:
        what = "needs the first body as a region = [0, L, y0, y1] (the beam)"
    elif not tractions or "segment" not in tractions[0] or "traction" not in tractions[0]:
        what = "needs a traction = [0, ty] on a segment (the tip load) as the first traction"
    elif tractions[0]["traction"][0] != 0.0 or not tractions[0]["traction"][1] < 0.0:
        what = "compares a downward tip load: traction = [0, ty] with ty < 0"
    if what is not None:
        raise ConfigError("analytic.solution", "elastica", what)
