"""Building the :class:`~cmpm.problem.Problem` of a resolved case: grid, materials, bodies,
stages with their constraints and loads, method settings.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..constraints import PrescribedDisplacement, SurfaceDisplacement
from ..errors import CmpmInputError
from ..geometry import rectangle_integrals, signed_area
from ..grid.structured import StructuredGrid
from ..kinematics import get_kinematics
from ..loads import NodalLoad, SurfaceTraction
from ..materials.base import MATERIALS
from ..points import MaterialPoints
from ..problem import GeostaticStress, Problem, Settings, Stage
from .checks import ConfigError
from .schema import COMPONENTS, FIELD_STRENGTH, MATERIAL_BASE, stage_tables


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
        strain=case["analysis"]["strain"],
        memory=solver["memory"],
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
                if "segment" in ld:
                    a, b = ld["segment"]
                    tr = SurfaceTraction.on_segment(grid, a, b, follow=ld["follow"], **kw)
                else:
                    tr = SurfaceTraction.on_side(
                        grid, ld["side"], extent=ext, follow=ld["follow"], **kw
                    )
                tractions.append(tr)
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
        name=name, time_step=table_.get("time_step"),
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


def material_seed(seed: int, material: int) -> int:
    """The seed of the random fields of material ``material`` (its index in [[materials]])
    for a case seed: the seed itself for the first material, an independent child
    (``SeedSequence([seed, material])``) for the others, so that two layers given one seed
    (a sweep gives every field the realisation's seed) get independent fields rather than
    one realisation evaluated at their own points."""
    if material == 0:
        return int(seed)
    return int(np.random.SeedSequence([int(seed), int(material)]).generate_state(1)[0]) & 0x7FFFFFFF


def _random_strength(case: dict[str, Any], points: MaterialPoints, materials: list[Any]) -> None:
    """``state["strength"]`` and ``state["friction"]``: each [[random_fields]] material's
    points get their own strength (the field's value / the material's su, c or σ_y) or
    tan φ (/ the material's tan φ; tan ψ follows in proportion); 1 elsewhere.  The strength
    and tan φ fields of one material are generated together, cross-correlated by their
    ``correlation``, from the strength field's seed (:func:`material_seed`)."""
    if not case["random_fields"]:
        return
    from ..materials.base import FRICTION, STRENGTH
    from ..randomfield import FieldSpec, PointField

    ids = {m["name"]: i for i, m in enumerate(case["materials"])}
    out = {"strength": np.ones(points.n), "tan_phi": np.ones(points.n)}
    by_material: dict[str, list[dict[str, Any]]] = {}
    for rf in case["random_fields"]:
        by_material.setdefault(rf["material"], []).append(rf)
    for name, fields in by_material.items():
        fields = sorted(fields, key=lambda f: f["property"] != "strength")  # strength first
        i = ids[name]
        mat = case["materials"][i]
        sel = np.flatnonzero(points.material == i)
        specs = [FieldSpec(f["mean"], f["cov"], tuple(f["scale"]), f["covariance"], f["nu"])
                 for f in fields]  # fmt: skip
        rho = max((f["correlation"] for f in fields), key=abs)
        corr = np.array([[1.0, rho], [rho, 1.0]]) if len(fields) == 2 else None
        first = fields[0]
        pf = PointField(specs, corr, averaging=first["averaging"], k=first["sub_points"])
        values = pf.values(
            points.position[sel], points.domain[sel], material_seed(first["seed"], i)
        )
        for f, v in zip(fields, values, strict=True):
            if f["property"] == "strength":
                out["strength"][sel] = v / mat[FIELD_STRENGTH[mat["type"]]]
            else:
                out["tan_phi"][sel] = v / np.tan(np.radians(mat["phi"]))
    if any(f["property"] == "strength" for f in case["random_fields"]):
        points.state[STRENGTH] = out["strength"]
    if any(f["property"] == "tan_phi" for f in case["random_fields"]):
        points.state[FRICTION] = out["tan_phi"]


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
    _random_strength(case, points, materials)
    stages = []
    for k, (_, st) in enumerate(stage_tables(case)):
        stage = _build_stage(
            st, grid, st.get("name", ""), "initial_stress" not in st,
            points.position if k == 0 else None,
        )  # fmt: skip
        if case["stages"] and "solver" in st:
            stage.settings = settings(case, k)
        stage.strength_reduction = st.get("type") == "strength_reduction"
        stages.append(stage)
    first = stages[0]
    return Problem(
        grid, points, kin, materials, first.displacements, first.surfaces, first.loads,
        first.tractions, first.gravity, first.body_force, first.n_steps, first.scale,
        first.initial_stress, stages[1:], first.settings, first.time_step,
    )  # fmt: skip


# -- writing TOML (the resolved case) -------------------------------------------------------------
