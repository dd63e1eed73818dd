"""Hundreds of malformed case files: each gives one clean error (exit 2), never a traceback
and never an output folder."""

import tomllib
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cmpm.cli import main
from cmpm.config import resolve

ROOT = Path(__file__).resolve().parents[2]
BASE = tomllib.loads((ROOT / "examples" / "column.toml").read_text())
BASE["grid"]["cells"] = [1, 4]

FUZZ = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def _paths(d, prefix=()):
    """Every (path, value) of scalars and arrays in the raw case."""
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(d, list) and d and all(isinstance(x, dict) for x in d):
        for i, v in enumerate(d):
            yield from _paths(v, (*prefix, i))
    else:
        yield prefix, d


LEAVES = list(_paths(BASE))


def _family(v):
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, int | float):
        return "number"
    if isinstance(v, str):
        return "string"
    if isinstance(v, list):
        return "array"
    return "table"


OTHER = {
    "bool": st.one_of(st.integers(), st.text(max_size=5)),
    "number": st.one_of(st.booleans(), st.text(max_size=5), st.lists(st.integers(), max_size=2)),
    "string": st.one_of(st.integers(), st.booleans(), st.lists(st.integers(), max_size=2)),
    "array": st.one_of(st.integers(), st.text(max_size=5), st.booleans()),
    "table": st.one_of(st.integers(), st.text(max_size=5)),
}


def _set(d, path, value):
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value


def resolve_raw_copy():
    import copy

    return copy.deepcopy(BASE)


@st.composite
def wrong_type(draw):
    path, value = draw(st.sampled_from(LEAVES))
    raw = resolve_raw_copy()
    _set(raw, path, draw(OTHER[_family(value)]))
    return raw


@st.composite
def unknown_key(draw):
    raw = resolve_raw_copy()
    tables = [p for p, _ in _paths(raw)]
    path = draw(st.sampled_from(tables))[:-1]
    name = draw(st.from_regex(r"[a-z]{3,9}_x", fullmatch=True))
    target = raw
    for k in path:
        target = target[k]
    target[name] = 1
    return raw


OUT_OF_RANGE = [
    (("materials", 0, "E"), st.floats(max_value=0.0, allow_nan=False)),
    (
        ("materials", 0, "nu"),
        st.one_of(
            st.floats(min_value=0.5, allow_nan=False, allow_infinity=False),
            st.floats(max_value=-1.0, allow_nan=False, allow_infinity=False),
        ),
    ),
    (("grid", "cells"), st.lists(st.integers(max_value=0), min_size=2, max_size=2)),
    (("analysis", "steps"), st.integers(max_value=0)),
    (("bodies", 0, "region"), st.just([-5.0, 1.0, 0.0, 50.0])),
    (("grid", "x"), st.just([1.0, 0.0])),
    (("materials", 0, "density"), st.floats(max_value=-1e-3, allow_nan=False)),
]

REQUIRED = [
    ("analysis",),
    ("grid",),
    ("materials",),
    ("bodies",),
    ("grid", "x"),
    ("grid", "cells"),
    ("analysis", "steps"),
    ("materials", 0, "E"),
    ("bodies", 0, "material"),
]


@st.composite
def out_of_range_or_missing(draw):
    raw = resolve_raw_copy()
    if draw(st.booleans()):
        path, strat = draw(st.sampled_from(OUT_OF_RANGE))
        _set(raw, path, draw(strat))
    else:
        path = draw(st.sampled_from(REQUIRED))
        target = raw
        for k in path[:-1]:
            target = target[k]
        del target[path[-1]]
    return raw


def _toml(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\\\", "").replace('"', "").replace("\\n", "") + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return "{ " + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + " }"


def _write(raw):
    lines = []
    for key, v in raw.items():
        if isinstance(v, dict):
            lines.append(f"[{key}]")
            lines += [f"{k} = {_toml(x)}" for k, x in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for item in v:
                lines.append(f"[[{key}]]")
                lines += [f"{k} = {_toml(x)}" for k, x in item.items()]
        else:
            lines.append(f"{key} = {_toml(v)}")
    return "\n".join(lines) + "\n"


def _assert_clean_error(text, tmp_path, capsys):
    case = tmp_path / "case.toml"
    case.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    if out.exists():
        import shutil

        shutil.rmtree(out)
    code = main(["run", str(case), "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2, (code, err, text)
    assert "Traceback" not in err and err.startswith("cmpm: error: ")
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


@FUZZ
@given(raw=wrong_type())
def test_wrong_types(raw, tmp_path, capsys):
    _assert_clean_error(_write(raw), tmp_path, capsys)


@FUZZ
@given(raw=unknown_key())
def test_unknown_keys(raw, tmp_path, capsys):
    _assert_clean_error(_write(raw), tmp_path, capsys)


@FUZZ
@given(raw=out_of_range_or_missing())
def test_out_of_range_and_missing(raw, tmp_path, capsys):
    _assert_clean_error(_write(raw), tmp_path, capsys)


@settings(
    max_examples=100,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(text=st.text(max_size=200))
def test_random_text(text, tmp_path, capsys):
    _assert_clean_error(text, tmp_path, capsys)


def test_base_case_itself_is_valid():
    assert resolve(resolve_raw_copy())["grid"]["cells"] == [1, 4]
