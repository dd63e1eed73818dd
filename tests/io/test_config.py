import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cmpm import config, limits
from cmpm.cli import main
from cmpm.config import ConfigError

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted(p for p in (ROOT / "examples").glob("*.toml")
                  if not p.name.endswith(".sweep.toml"))  # fmt: skip


def _raw(name="column"):
    return tomllib.loads((ROOT / "examples" / f"{name}.toml").read_text())


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_examples_resolve_and_round_trip(path):
    case = config.load(path)
    again = config.loads(config.dumps(case))
    assert again == case
    assert case["method"]["cmpm"]["layers"] == 1  # defaults filled in
    config.build_problem(case)


def _error(raw):
    with pytest.raises(ConfigError) as exc:
        config.resolve(raw)
    return str(exc.value)


def test_unknown_key_suggests():
    raw = _raw()
    raw["method"]["recovry"] = "cmpm"
    msg = _error(raw)
    assert "method.recovry" in msg and "did you mean 'recovery'" in msg


def test_unknown_section_suggests():
    raw = _raw()
    raw["boundaries"] = raw.pop("boundary")
    assert "did you mean 'boundary'" in _error(raw)


@pytest.mark.parametrize(
    "mutate,path,allowed",
    [
        (lambda r: r["materials"][0].update(E=-1.0), "materials[0].E", "(0, inf]"),
        (lambda r: r["materials"][0].update(nu=0.5), "materials[0].nu", "(-1, 0.5)"),
        (lambda r: r["materials"][0].update(E="stiff"), "materials[0].E", "must be a number"),
        (lambda r: r["grid"].update(cells=[1, 0]), "grid.cells[1]", ">= 1"),
        (lambda r: r["grid"].update(element="q9"), "grid.element", "q4, q8"),
        (lambda r: r["analysis"].update(steps=0), "analysis.steps", ">= 1"),
        (
            lambda r: r["bodies"][0].update(region=[0, 1, 0, 60]),
            "bodies[0].region",
            "inside the grid",
        ),
        (
            lambda r: r["bodies"][0].update(material="sand"),
            "bodies[0].material",
            "must name a material",
        ),
        (lambda r: r["boundary"][0].update(side="west"), "boundary[0].side", "left, right"),
        (
            lambda r: r["loads"].append({"type": "traction", "side": "front", "pressure": 1.0}),
            "loads[1].side",
            "left, right, bottom, top",
        ),
        (lambda r: r["method"].update(basis="spline"), "method.basis", "did you mean 'bspline'"),
        (
            lambda r: (r["method"].update(basis="bspline"), r["grid"].update(element="q8")),
            "method.basis",
            "needs a Q4 grid",
        ),
        (lambda r: r["output"].update(formats=["vtk"]), "output.formats[0]", "csv, vtu"),
        (lambda r: r.pop("grid"), "grid", "is required"),
    ],
)
def test_bad_values_name_path_value_and_allowed(mutate, path, allowed):
    raw = _raw()
    mutate(raw)
    msg = _error(raw)
    assert f"invalid {path} =" in msg and allowed in msg


def test_toml_syntax_error_names_the_line(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[grid]\nx = = [0, 1]\n")
    with pytest.raises(ConfigError, match="line 2"):
        config.load(p)


def test_cli_user_error_exit_2_no_traceback_no_output(tmp_path, capsys):
    raw = (
        (ROOT / "examples" / "column.toml")
        .read_text()
        .replace('recovery = "cmpm"', 'recovery = "cmp"')
    )
    p = tmp_path / "c.toml"
    p.write_text(raw)
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'cmpm'" in err and "Traceback" not in err
    assert not out.exists()


def test_check_prints_the_resolved_case(capsys):
    assert main(["run", str(ROOT / "examples" / "cylinder.toml"), "--check"]) == 0
    text = capsys.readouterr().out
    assert "[method.cmpm]" in text and 'q8 = "serendipity8"' in text
    assert config.loads(text) == config.load(ROOT / "examples" / "cylinder.toml")


def test_copy_of_example_is_valid():
    raw = copy.deepcopy(_raw("surcharge"))
    assert config.resolve(raw)["loads"][0]["follow"] is False


def test_method_and_solver_keys_reach_the_settings():
    raw = _raw()
    raw["method"].update(basis="cpdi", recovery="dm_cmpm", integration="gauss")
    raw["method"]["cmpm"] = {"layers": 2}
    raw["solver"] = {"linear": "pyamg", "tolerance": 1e-10, "mode": "paper"}
    s = config.settings(config.resolve(raw))
    assert (s.basis, s.recovery, s.integration, s.solver, s.tolerance) == (
        "cpdi", "dm_cmpm", "gauss", "pyamg", 1e-10)  # fmt: skip
    assert s.recovery_options["layers"] == 2 and s.stiffness_strategy == "knon_gauss"


def _two_materials(**second):
    raw = _raw()
    raw["materials"] = [
        {"name": "a", "type": "von_mises", "E": 1000.0, "nu": 0.0, "sigma_y": 50.0},
        {"name": "b", "type": "von_mises", "E": 1000.0, "nu": 0.0, "sigma_y": 5.0, **second},
    ]
    raw["bodies"] = [
        {"region": [0.0, 1.5625, 25.0, 50.0], "material": "a", "placement": "regular"},
        {"region": [0.0, 1.5625, 0.0, 25.0], "material": "b", "placement": "regular"},
    ]
    raw["solver"] = {"mode": "newton"}
    return raw


def test_materials_differing_in_any_parameter_stay_distinct():
    prob = config.build_problem(config.resolve(_two_materials()))
    a, b = prob.materials.materials
    assert (a.sigma_y, b.sigma_y) == (50.0, 5.0)
    y = prob.points.position[:, 1]
    assert set(prob.points.material[y > 25.0]) == {0} and set(prob.points.material[y < 25]) == {1}


def test_newton_keys_reach_the_settings_and_bad_modes_name_the_key():
    raw = _two_materials()
    raw["solver"].update(max_iterations=7, line_search=False, tangent="elastic", refresh="step")
    s = config.settings(config.resolve(raw))
    assert (s.solution, s.max_iterations, s.line_search, s.tangent, s.refresh) == (
        "newton", 7, False, "elastic", "step")  # fmt: skip
    raw["solver"]["mode"] = "paper"
    assert "solver.mode" in _error(raw) and "b need mode = 'newton'" in _error(raw)
    raw = _raw()
    raw["solver"] = {"mode": "newton"}
    raw["method"]["recovery"] = "dm"
    assert "method.recovery" in _error(raw)
    raw["method"].update(recovery="standard", integration="gauss")
    assert "method.integration" in _error(raw)
    raw = _two_materials(sigma_y=-1.0)
    assert "materials[1].sigma_y" in _error(raw)


def test_stage_tables_are_validated_with_their_key_paths():
    staged = _raw("staged_column")
    raw = copy.deepcopy(staged)
    raw["boundary"] = raw["stages"][0]["boundary"]
    assert "with [[stages]], give [[stages.boundary]]" in _error(raw)
    raw = copy.deepcopy(staged)
    raw["analysis"]["steps"] = 3
    assert "analysis.steps" in _error(raw)
    raw = copy.deepcopy(staged)
    raw["stages"][1]["steps"] = 0
    assert "stages[1].steps" in _error(raw)
    raw = copy.deepcopy(staged)
    raw["stages"][0]["boundary"][0]["box"] = [0.2, 0.3, 0.0, 10.0]
    assert "stages[0].boundary[0].box" in _error(raw) and "no grid node" in _error(raw)
    raw = copy.deepcopy(staged)
    raw["stages"][1]["solver"]["mode"] = "paper"
    assert "stages[1].solver.mode" in _error(raw)
    raw = copy.deepcopy(staged)
    raw["stages"][0]["initial_stress"]["K0"] = -1.0
    assert "stages[0].initial_stress.K0" in _error(raw)
    raw = _raw()
    del raw["analysis"]["steps"]
    assert "analysis.steps" in _error(raw)


def test_a_case_without_analytic_is_valid():
    raw = _raw()
    del raw["analytic"]
    case = config.resolve(raw)
    assert case["analytic"] is None and config.loads(config.dumps(case)) == case


def test_q8_composite_strain_that_cannot_drive_newton_is_refused_before_the_run():
    raw = _raw("surcharge")  # Q8, cmpm, serendipity8
    raw["solver"]["mode"] = "newton"
    msg = _error(raw)
    assert "method.cmpm.q8" in msg and "quartic17" in msg
    raw["method"]["cmpm"] = {"q8": "quartic17"}  # a one-cell-wide column: still refused
    assert "at least 2 cells" in _error(raw)


def test_soil_model_parameters_are_checked_with_their_key_paths():
    raw = _raw()
    raw["materials"][0] = {"name": "soil", "type": "mohr_coulomb", "E": 1e4, "nu": 0.3,
                           "c": 5.0, "phi": 25.0, "psi": 30.0}  # fmt: skip
    assert "materials[0].psi" in _error(raw) and "psi <= phi" in _error(raw)
    raw["materials"][0].update(psi=5.0, phi=0.0)
    assert "materials[0].phi" in _error(raw)
    raw["materials"][0] = {"name": "soil", "type": "tresca", "E": 1e4, "nu": 0.49, "su": -1.0}
    assert "materials[0].su" in _error(raw)
    raw["materials"][0]["su"] = 20.0
    raw["solver"] = {"mode": "newton"}
    prob = config.build_problem(config.resolve(raw))
    assert prob.materials.materials[0].name == "tresca"


def test_softening_table_of_a_mohr_coulomb_material():
    raw = _raw()
    raw["materials"][0] = {
        "name": "soil", "type": "mohr_coulomb", "E": 1e4, "nu": 0.3, "c": 10.0, "phi": 30.0,
        "psi": 5.0, "softening": {"c": 2.0, "phi": 20.0, "psi": 0.0, "start": 0.0, "end": 0.05},
    }  # fmt: skip
    raw["solver"] = {"mode": "newton"}
    case = config.resolve(raw)
    assert config.loads(config.dumps(case)) == case  # [materials.softening] round-trips
    soil = config.build_problem(case).materials.materials[0]
    assert soil.strength().residual is not None
    raw["materials"][0]["softening"]["phi"] = 32.0
    assert "materials[0].softening.phi" in _error(raw)
    raw["materials"][0]["softening"].update(phi=20.0, end=0.0)
    assert "materials[0].softening.end" in _error(raw)
    raw["materials"][0]["softening"]["tension"] = 1.0
    assert "materials[0].softening.tension" in _error(raw)


def test_tension_cutoff_of_a_mohr_coulomb_material():
    raw = _raw()
    raw["materials"][0] = {"name": "soil", "type": "mohr_coulomb", "E": 1e4, "nu": 0.3,
                           "c": 10.0, "phi": 30.0, "psi": 5.0, "tension_cutoff": 2.0}  # fmt: skip
    raw["solver"] = {"mode": "newton"}
    case = config.resolve(raw)
    assert config.loads(config.dumps(case)) == case
    assert config.build_problem(case).materials.materials[0].strength().tension == 2.0
    raw["materials"][0]["tension_cutoff"] = 20.0  # above the apex c cot φ = 17.3
    msg = _error(raw)
    assert "materials[0].tension_cutoff" in msg and "17.3" in msg


def test_a_surface_condition_can_start_at_a_box_of_nodes():
    raw = _raw("cylinder")
    surf = next(b for b in raw["boundary"] if b["type"] == "surface")
    ref = config.build_problem(config.resolve(copy.deepcopy(raw))).surfaces[0].markers
    del surf["side"]
    surf["box"] = [0.5, 0.5, 0.0, 1.0]  # the inner surface r = 0.5, as a coordinate box
    got = config.build_problem(config.resolve(raw)).surfaces[0].markers
    assert np.array_equal(got, ref)  # the same markers as side = "left"


def test_surface_markers_on_the_nearest_points_and_sliding():
    raw = _raw("footing_tresca")
    surf = next(b for b in raw["boundary"] if b["type"] == "surface")
    surf["markers"], surf["slide"] = "points", True
    prob = config.build_problem(config.resolve(raw))
    s = prob.surfaces[0]
    top = prob.points.position[:, 1].max()
    x0, x1 = surf["box"][:2]
    expect = prob.points.position[
        (prob.points.position[:, 1] == top)
        & (prob.points.position[:, 0] > x0)
        & (prob.points.position[:, 0] < x1)
    ]
    assert s.slides and np.array_equal(np.sort(s.markers, axis=0), np.sort(expect, axis=0))
    surf["box"] = [0.0, 0.5, -0.5, 0.0]  # nodes not on one line: refused when built
    with pytest.raises(ConfigError, match=r"boundary\.markers.*one grid line"):
        config.build_problem(config.resolve(raw))
    raw = _raw("footing_tresca")
    fixed = next(b for b in raw["boundary"] if b["type"] == "fixed")
    fixed["slide"] = True
    assert "only for type = surface" in _error(raw)


def test_silent_drops_are_refused_overlapping_bodies_and_a_traction_off_its_side():
    raw = _raw("column")
    body = copy.deepcopy(raw["bodies"][0])
    raw["bodies"].append(body)  # the same region twice: every point duplicated
    with pytest.raises(ConfigError, match=r"bodies\[1\]\.region.*overlaps bodies\[0\]"):
        config.build_problem(config.resolve(raw))
    raw = _raw("surcharge")
    load = next(ld for ld in raw["loads"] if ld["type"] == "traction")
    x = raw["grid"]["x"]
    load["extent"] = [x[0], x[1] + 1.0]  # reaches past the side: that part would be dropped
    with pytest.raises(ConfigError, match=r"loads\.extent.*side"):
        config.build_problem(config.resolve(raw))
    load["extent"] = [x[0], x[1]]
    config.build_problem(config.resolve(raw))


def test_the_resolved_case_is_valid_toml_whatever_the_strings_hold():
    raw = _raw()
    raw["analysis"]["title"] = 'odd \x01 title\n"quoted" \\ back\x7f ☃\ttab'
    case = config.resolve(raw)
    text = config.dumps(case)
    assert config.loads(text) == case  # round-trips: a resume can read it back
    assert "\x01" not in text and "\x7f" not in text


def test_cases_too_large_for_the_machine_are_refused_before_allocating():
    raw = _raw("column")
    raw["grid"]["cells"] = [100_000, 100_000]  # 10^10 cells: would allocate ~75 GB at once
    msg = _error(raw)
    assert "grid.cells" in msg and "GB" in msg and "material points" in msg
    raw = _raw("surcharge")
    raw["bodies"][0]["points_per_cell"] = 10_000  # 10^8 points per cell
    assert "points_per_cell" in _error(raw)
    raw = _raw("cylinder")
    raw.setdefault("method", {})["cmpm"] = {"layers": 10**9}
    msg = _error(raw)
    assert "method.cmpm.layers" in msg and "no effect" in msg
    points, nodes, need = config.estimate_memory(config.resolve(_raw("column")))
    assert points == 1 * 32 * 4 and nodes == 2 * 33 and 0 < need - limits.BASELINE < 1e8


def test_load_factors_that_sum_to_zero_are_refused():
    raw = _raw("column")
    n = raw["analysis"]["steps"]
    raw["analysis"]["factors"] = [1.0, -1.0] * (n // 2)
    assert "analysis.factors" in _error(raw) and "sum to zero" in _error(raw)
    raw["analysis"]["factors"] = [1.0] * n
    config.resolve(raw)


def _two_layers():
    """The surcharge example's block as two polygon layers meeting on a sloping line that
    cuts cells (the ground of issue 'Slopes': layered bodies of any shape)."""
    raw = _raw("surcharge")
    (x0, x1, y0, y1) = raw["bodies"][0].pop("region")
    mid = 0.5 * (y0 + y1)
    low = [[x0, y0], [x1, y0], [x1, mid - 0.13], [x0, mid + 0.21]]
    high = [[x0, mid + 0.21], [x1, mid - 0.13], [x1, y1], [x0, y1]]
    raw["bodies"][0]["polygon"] = low
    raw["bodies"].append(dict(raw["bodies"][0], polygon=high))
    return raw, (x1 - x0) * (y1 - y0)


def test_polygon_bodies_resolve_round_trip_and_share_cut_cells():
    raw, area = _two_layers()
    case = config.resolve(raw)
    assert config.loads(config.dumps(case)) == case
    pts = config.build_problem(case).points
    assert abs(pts.volume.sum() - area) < 1e-11 * area  # the two layers tile the block


def test_bad_polygon_bodies_are_refused_with_the_key():
    raw, _ = _two_layers()
    raw["bodies"][1]["region"] = [0.0, 1.0, 0.0, 1.0]
    assert "give exactly one of region" in _error(raw) and "bodies[1]" in _error(raw)
    raw, _ = _two_layers()
    del raw["bodies"][0]["polygon"]
    assert "bodies[0]" in _error(raw) and "neither" in _error(raw)
    raw, _ = _two_layers()
    raw["bodies"][0]["polygon"] = raw["bodies"][0]["polygon"][::-1]  # clockwise
    assert "bodies[0].polygon" in _error(raw) and "counter-clockwise" in _error(raw)
    raw, _ = _two_layers()
    raw["bodies"][1]["polygon"][0][1] -= 0.5  # the upper layer dips into the lower one
    with pytest.raises(ConfigError) as exc:  # refused when the problem is built (--check)
        config.build_problem(config.resolve(raw))
    assert "bodies[1].polygon" in str(exc.value) and "overlaps bodies[0]" in str(exc.value)


def test_grid_padding_adds_empty_cells_of_the_same_spacing():
    raw = _raw("slope_gravity")
    raw["grid"]["pad"] = [2, 5, 0, 3]
    case = config.resolve(raw)
    g = case["grid"]
    assert "pad" not in g and g["cells"] == [37, 15]
    assert g["x"] == [-2.0, 35.0] and g["y"] == [0.0, 15.0]
    assert config.loads(config.dumps(case)) == case  # resolved again: padded once only
    pts = config.build_problem(case).points
    assert abs(pts.volume.sum() - 225.0) < 1e-10  # the body is unchanged
    raw = _raw("cylinder")
    raw["grid"]["pad"] = [100, 0, 0, 0]
    assert "grid.pad" in _error(raw) and "r < 0" in _error(raw)
    raw = _raw("column")
    raw["grid"]["pad"] = [1, -1, 0, 0]
    assert "grid.pad" in _error(raw)


def test_a_newly_registered_strategy_is_a_case_choice_and_joins_the_studies(monkeypatch):
    """Choice lists come from the registries when a case is read: a recovery or basis
    registered after import is accepted by case files and studied by `cmpm compare` and
    `cmpm verify` without editing them."""
    from cmpm.basis import BASES
    from cmpm.experiments import study, verification
    from cmpm.recovery import RECOVERIES

    raw = _raw()
    raw["method"]["recovery"] = "my_recovery"
    assert "must be one of" in _error(copy.deepcopy(raw))
    monkeypatch.setitem(RECOVERIES._items, "my_recovery", RECOVERIES._items["standard"])
    monkeypatch.setitem(BASES._items, "my_basis", BASES._items["gimp"])
    assert config.resolve(copy.deepcopy(raw))["method"]["recovery"] == "my_recovery"
    raw["method"]["basis"] = "my_basis"
    assert config.resolve(raw)["method"]["basis"] == "my_basis"
    combos = study.all_combos()
    assert {c.recovery for c in combos} >= {"my_recovery"}
    assert {c.basis for c in combos} >= {"my_basis"}
    assert any(m.basis == "my_basis" for m in verification.all_methods())


def test_random_fields_give_the_points_their_own_strength_reproducibly():
    """[[random_fields]]: the material's points get state "strength" = su_p / su with a
    log-normal su_p of the given mean (within the sampling error of one realisation's
    spatial average), the same for the same seed, another for another seed; elsewhere 1."""
    pytest.importorskip("gstools")
    from cmpm.materials.base import STRENGTH

    raw = _raw("slope_random")
    case = config.resolve(copy.deepcopy(raw))
    p1 = config.build_problem(case).points
    s = p1.state[STRENGTH]
    assert s.shape == (p1.n,) and np.all(s > 0) and s.std() > 0.05
    assert abs(np.mean(s) - 1.0) < 0.5  # one realisation: θh = 20 m spans the slope
    again = config.build_problem(config.resolve(copy.deepcopy(raw))).points.state[STRENGTH]
    assert np.array_equal(s, again)
    raw["random_fields"][0]["seed"] = 2
    other = config.build_problem(config.resolve(copy.deepcopy(raw))).points.state[STRENGTH]
    assert not np.allclose(other, s)
    homogeneous = config.build_problem(config.load(ROOT / "examples" / "slope_fos.toml"))
    assert "strength" not in homogeneous.points.state


@pytest.mark.parametrize(("change", "field", "what"), [
    ({"material": "sand"}, "random_fields[0].material", "is not a material"),
    ({"cov": 0.0}, "random_fields[0].cov", "must be"),
    ({"scale": [1.0]}, "random_fields[0].scale", ""),
    ({"covariance": "spherical"}, "random_fields[0].covariance", "must be one of"),
    ({"sub_points": 40}, "random_fields[0].sub_points", "1..16"),
])  # fmt: skip
def test_bad_random_fields_name_the_key(change, field, what):
    raw = _raw("slope_random")
    raw["random_fields"][0].update(change)
    msg = _error(raw)
    assert field in msg and what in msg


def test_a_random_strength_needs_a_plastic_material_that_does_not_soften():
    raw = _raw("slope_random")
    raw["materials"][0] = {"name": "soil", "type": "linear_elastic", "E": 2e4, "nu": 0.3,
                           "density": 2.0}  # fmt: skip
    assert "a random strength needs one of" in _error(copy.deepcopy(raw))
    raw["materials"][0] = {"name": "soil", "type": "mohr_coulomb", "E": 2e4, "nu": 0.3,
                           "c": 10.0, "phi": 25.0, "psi": 0.0, "density": 2.0,
                           "softening": {"c": 2.0, "phi": 20.0, "psi": 0.0, "start": 0.0,
                                         "end": 0.1}}  # fmt: skip
    assert "softens" in _error(raw)


def test_finite_strain_key_reaches_the_settings_and_its_conflicts_are_named():
    raw = _raw("column_finite")
    s = config.settings(config.resolve(raw))
    assert s.strain == "finite" and s.solution == "newton"
    assert config.settings(config.resolve(_raw("column"))).strain == "small"
    raw["analysis"]["strain"] = "large"
    assert "analysis.strain" in _error(raw) and "finite" in _error(raw)
    raw = _raw("column_finite")
    raw["solver"] = {"mode": "paper"}
    msg = _error(raw)
    assert "analysis.strain" in msg and "solution = 'newton'" in msg
    raw = _raw("column_finite")
    raw["method"]["locking"] = "bbar"
    raw["method"]["basis"] = "standard"
    assert "method.locking" in _error(raw) and "use locking = 'fbar'" in _error(raw)


def test_an_element_test_needs_plane_strain_and_a_material_with_a_failure_state():
    raw = _raw("element_test")
    config.resolve(raw)
    axi = copy.deepcopy(raw)
    axi["analysis"]["kinematics"] = "axisymmetric"
    assert "plane_strain" in _error(axi)
    elastic = copy.deepcopy(raw)
    elastic["materials"][0] = {"name": "mc", "type": "linear_elastic", "E": 1e5, "nu": 0.3}
    assert "no closed-form failure state" in _error(elastic)
    frictional = copy.deepcopy(raw)
    frictional["materials"][0]["c"] = 0.0
    assert "no unconfined strength" in _error(frictional)


def test_cross_correlated_c_and_tan_phi_fields_reach_the_points():
    """A material with a strength and a tan_phi field: state "strength" = c_p / c and
    "friction" = tan φ_p / tan φ, log-normal with the given means; their underlying
    Gaussians correlated by the given ρ (sample correlation over one realisation's points,
    within 4.5 standard errors for ~(area / θ²) independent samples); the c field is the
    same with or without the tan φ field (one seed, the c field first)."""
    pytest.importorskip("gstools")
    from cmpm.materials.base import FRICTION, STRENGTH

    raw = _raw("slope_random_cphi")
    for rf in raw["random_fields"]:
        rf["scale"], rf["averaging"] = [1.0, 1.0], "point"  # many independent samples
    pts = config.build_problem(config.resolve(copy.deepcopy(raw))).points
    c, tf = pts.state[STRENGTH] * 10.0, pts.state[FRICTION] * np.tan(np.radians(20.0))
    g = []
    for v, (mean, cov) in ((c, (10.0, 0.3)), (tf, (0.364, 0.2))):
        s2 = np.log(1 + cov**2)
        g.append((np.log(v) - (np.log(mean) - s2 / 2)) / np.sqrt(s2))
    rho = np.corrcoef(g[0], g[1])[0, 1]
    n_eff = 30.0 * 10.0 / 1.0**2  # the slope's area over θ²
    assert abs(rho + 0.5) < 4.5 * 0.75 / np.sqrt(n_eff) + 0.02, rho
    assert abs(np.mean(c) / 10.0 - 1.0) < 4.5 * 0.3 / np.sqrt(n_eff)
    assert abs(np.mean(tf) / 0.364 - 1.0) < 4.5 * 0.2 / np.sqrt(n_eff)
    alone = copy.deepcopy(raw)
    alone["random_fields"] = alone["random_fields"][:1]
    only_c = config.build_problem(config.resolve(alone)).points
    assert np.array_equal(only_c.state[STRENGTH], pts.state[STRENGTH])
    assert FRICTION not in only_c.state


@pytest.mark.parametrize(("change", "index", "what"), [
    ({"scale": [10.0, 2.0]}, 1, "must equal random_fields[0].scale"),
    ({"seed": 5}, 1, "must equal random_fields[0].seed"),
    ({"correlation": 0.3}, 0, "differs from random_fields[0].correlation"),
    ({"property": "strength"}, 1, "has a random strength field already"),
])  # fmt: skip
def test_the_two_fields_of_one_material_must_be_generated_together(change, index, what):
    raw = _raw("slope_random_cphi")
    raw["random_fields"][index].update(change)
    if index == 0 and "correlation" in change:  # give it on both, differently
        raw["random_fields"][1]["correlation"] = -0.5
    assert what in _error(raw)


def test_a_random_tan_phi_needs_a_frictional_material_without_a_cut_off():
    raw = _raw("slope_random_cphi")
    lone = copy.deepcopy(raw)
    lone["random_fields"] = lone["random_fields"][1:]
    assert "needs the other field" in _error(lone)  # its correlation has no partner
    lone["random_fields"][0]["correlation"] = 0.0
    config.resolve(copy.deepcopy(lone))  # a tan φ field alone is fine
    cut = copy.deepcopy(lone)
    cut["materials"][0]["tension_cutoff"] = 1.0
    assert "tension cut-off" in _error(cut)
    clay = copy.deepcopy(lone)
    clay["materials"][0] = {"name": "soil", "type": "tresca", "E": 2e4, "nu": 0.3, "su": 10.0,
                            "density": 2.0}  # fmt: skip
    assert "a random tan_phi needs one of" in _error(clay)


def test_a_traction_on_a_segment_is_a_load_on_a_material_surface():
    from cmpm.grid.structured import StructuredGrid
    from cmpm.loads import SurfaceTraction

    grid = StructuredGrid.rectangle(0.0, 4.0, 0.0, 2.0, 8, 4, "q4")
    t = SurfaceTraction.on_segment(grid, [1.0, 0.2], [1.0, 1.7], pressure=3.0)
    assert t.weights.sum() == pytest.approx(1.5) and t.markers.shape == (9, 2)
    assert np.allclose(t.markers[:, 0], 1.0) and t.markers[:, 1].min() > 0.2
    # walking up the segment the body is on the left: the pressure pushes to -x
    assert np.allclose(t.traction, [-3.0, 0.0])
    # Gauss markers per piece integrate a linear function of the arc length exactly
    y = t.markers[:, 1]
    assert np.sum(t.weights * y) == pytest.approx(0.5 * (1.7**2 - 0.2**2), rel=1e-12)


@pytest.mark.parametrize(("change", "field", "what"), [
    ({"segment": [[9.9, 0.0], [9.9, 20.0]]}, "loads[0].segment", "inside the grid"),
    ({"segment": [[9.9, 0.5], [9.9, 0.5]]}, "loads[0].segment", "two distinct points"),
    ({"side": "right"}, "loads[0].side", "exactly one of side"),
    ({"extent": [0.0, 1.0]}, "loads[0].extent", "not a segment"),
])  # fmt: skip
def test_bad_segment_tractions_name_the_key(change, field, what):
    raw = _raw("cantilever")
    raw["loads"][0].update(change)
    msg = _error(raw)
    assert field in msg and what in msg


def test_the_elastica_comparison_needs_a_cantilever():
    raw = _raw("cantilever")
    small = copy.deepcopy(raw)
    small["analysis"]["strain"] = "small"
    assert "strain" in _error(small)
    up = copy.deepcopy(raw)
    up["loads"][0]["traction"] = [0.0, 100.0]
    assert "downward" in _error(up)


def test_two_layers_with_one_seed_get_independent_fields():
    """A sweep gives every field the realisation's seed: the second material's field comes
    from its own child seed (config.build.material_seed), not the first material's
    realisation evaluated at its points; the first material keeps the plain seed."""
    pytest.importorskip("gstools")
    from cmpm.config.build import material_seed
    from cmpm.materials.base import STRENGTH
    from cmpm.randomfield import FieldSpec, PointField

    raw = _raw("slope_random")
    lower = copy.deepcopy(raw["materials"][0])
    lower["name"] = "lower"
    raw["materials"].append(lower)
    raw["bodies"] = [
        {"polygon": [[0.0, 3.0], [30.0, 3.0], [30.0, 5.0], [20.0, 5.0], [10.0, 10.0],
                     [0.0, 10.0]], "material": "soil", "points_per_cell": 2},
        {"region": [0.0, 30.0, 0.0, 3.0], "material": "lower"},
    ]  # fmt: skip
    field = copy.deepcopy(raw["random_fields"][0])
    field["material"] = "lower"
    raw["random_fields"].append(field)
    pts = config.build_problem(config.resolve(raw)).points
    rf = raw["random_fields"][1]
    pf = PointField([FieldSpec(rf["mean"], rf["cov"], tuple(rf["scale"]))], averaging="domain")
    sel = np.flatnonzero(pts.material == 1)
    own = pf.values(pts.position[sel], pts.domain[sel], material_seed(rf["seed"], 1))[0]
    shared = pf.values(pts.position[sel], pts.domain[sel], rf["seed"])[0]
    assert np.allclose(pts.state[STRENGTH][sel] * 25.0, own, rtol=1e-12)
    assert not np.allclose(own, shared)
    assert material_seed(7, 0) == 7 and material_seed(7, 1) != material_seed(7, 2)


def test_a_viscous_material_needs_step_durations_per_stage():
    raw = _raw("staged_column")
    raw["materials"][0]["relaxation_time"] = 2.0
    assert "stages[0].time_step" in _error(raw) and "relaxation_time" in _error(raw)
    raw["analysis"]["time_step"] = 0.5  # every stage's default
    raw["stages"][1]["time_step"] = 4.0
    prob = config.build_problem(config.resolve(raw))
    assert [s.time_step for s in prob.all_stages] == [0.5, 4.0]
    assert prob.materials.materials[0].relaxation_time == 2.0
    raw["materials"][0]["relaxation_time"] = -1.0
    assert "materials[0].relaxation_time" in _error(raw)
    raw["materials"][0]["relaxation_time"] = 2.0
    raw["stages"][1]["time_step"] = 0.0
    assert "stages[1].time_step" in _error(raw)
    # durations without a viscous material have no effect: the run says so
    raw = _raw("column")
    raw["analysis"]["time_step"] = 1.0
    assert config.time_step_unused(config.resolve(raw))


def test_a_run_with_unused_time_steps_warns(tmp_path, caplog):
    raw = _raw("column")
    raw["analysis"]["time_step"] = 1.0
    path = tmp_path / "c.toml"
    path.write_text(config.dumps(config.resolve(raw)))
    with caplog.at_level("WARNING"):
        assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 0
    assert "time_step has no effect" in caplog.text


def test_check_warns_of_a_plastic_body_in_reduced_q8_cells(tmp_path, caplog, monkeypatch):
    import logging

    import cmpm.solver.quasistatic as qs

    caplog.set_level(logging.WARNING)

    text = (ROOT / "examples" / "footing_tresca.toml").read_text()
    assert 'element = "q4"' in text and "points_per_cell" not in text
    for q8, per_cell, warns in (("q8", "", True), ("q8", "points_per_cell = 3\n", False),
                                ("q4", "", False)):  # fmt: skip
        monkeypatch.setitem(qs._SAID, "reduced_q8", False)
        case = text.replace('element = "q4"', f'element = "{q8}"')
        case = case.replace('material = "clay"\n', f'material = "clay"\n{per_cell}', 1)
        path = tmp_path / f"{q8}{bool(per_cell)}.toml"
        path.write_text(case)
        caplog.clear()
        assert main(["run", str(path), "--check"]) == 0
        assert ("use 3×3 points per cell" in caplog.text) is warns, (q8, per_cell)


def test_the_memory_key_reaches_the_settings_and_a_bad_one_names_the_key():
    raw = _raw()
    assert config.settings(config.resolve(raw)).memory == "fast"
    raw["solver"]["memory"] = "low"
    assert config.settings(config.resolve(raw)).memory == "low"
    raw["solver"]["memory"] = "small"
    err = _error(raw)
    assert "solver.memory" in err and "'small'" in err and "low" in err
