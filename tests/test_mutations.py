"""Random mutations of the shipped scenario files: each either loads or fails with
one InputError line that names a field. Nothing else may escape (no TypeError,
KeyError, AttributeError...): that is the promise of the loader to a user typing a
file by hand."""

import copy
import math
import re
import tomllib
from importlib import resources

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from manipctl.errors import InputError
from manipctl.scenarios import builtin_names, parse_scenario
from manipctl.sweep import builtin_sweeps

FILES = {
    name: tomllib.loads((resources.files("manipctl") / "scenarios" / f"{name}.toml").read_text())
    for name in builtin_names()
}

#: values a user might type where something else was meant
ODD = st.sampled_from(
    [None, "", "abc", "pi/0", -1, 0, 1e308, -1e308, math.nan, math.inf, True, [], [1], [1, 2, 3],
     [[1, 2], [3]], {}, {"x": 1}, [-1.0, -1.0], "1e999"]  # fmt: skip
)


def _paths(doc, prefix=()):
    """Every (path, value) in a TOML document, tables and arrays included."""
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append((prefix + (k,), v))
            out += _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.append((prefix + (i,), v))
            out += _paths(v, prefix + (i,))
    return out


def _set(doc, path, value, delete=False):
    node = doc
    for k in path[:-1]:
        node = node[k]
    if delete:
        if isinstance(node, dict):
            del node[path[-1]]
        else:
            node.pop(path[-1])
    else:
        node[path[-1]] = value


@st.composite
def mutated(draw, files=FILES):
    """One of ``files``, with 1-3 random edits: a value replaced by an odd one, a key
    or entry deleted, or an unknown key added (to the edited section, or the top)."""
    name = draw(st.sampled_from(sorted(files)))
    doc = copy.deepcopy(files[name])
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(doc)
        if not paths:
            break
        path, _ = draw(st.sampled_from(paths))
        action = draw(st.sampled_from(["replace", "delete", "unknown"]))
        if action == "delete":
            _set(doc, path, None, delete=True)
        elif action == "unknown":
            section = doc.get(path[0])
            (section if isinstance(section, dict) else doc)["no_such_key"] = 1
        else:
            _set(doc, path, copy.deepcopy(draw(ODD)))  # never share a mutable sample
    return name, doc


FIELD = re.compile(r"^[A-Za-z_\-][\w\-]*(\[\d+\])?([.\w\[\]\-]*)?:|^[\w\-.]+\.toml:|^scenario:")


@pytest.mark.slow
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_a_mutated_scenario_loads_or_names_a_field(case):
    name, doc = case
    try:
        parse_scenario(doc, source=f"{name}.toml")
    except InputError as exc:
        msg = str(exc)
        assert "\n" not in msg, msg
        assert FIELD.match(msg), msg


@pytest.mark.slow
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_a_mutated_scenario_that_loads_runs_to_a_status_inside_out(case):
    """What loads also runs: to a status (never an exception other than a one-line
    InputError naming a field), and its files land in --out and nowhere else. The
    run is cut to 0.2 s of simulated time (its own t_final is bounded by the
    loader's output estimate), so this suite finishing is the check that none hangs."""
    import tempfile
    from pathlib import Path

    from manipctl.cli.common import save
    from manipctl.scenarios.runner import run_scenario
    from manipctl.simulate.integrators import STATUS

    name, doc = case
    try:
        scenario = parse_scenario(doc, source=f"{name}.toml")
    except InputError:
        return  # the test above checks the message
    with tempfile.TemporaryDirectory() as root:
        out = Path(root) / "out"
        try:
            res = run_scenario(scenario, t_final=min(scenario.sim["t_final"], 0.2))
        except InputError as exc:
            msg = str(exc)
            assert "\n" not in msg and FIELD.match(msg), msg
            return
        assert res.status in set(STATUS.values()) | {"singular"}, res.status
        assert res.t.size >= 1 and res.t[0] == 0.0
        save(res, scenario, out, plots=False)
        written = [p for p in Path(root).rglob("*") if p.is_file()]
        assert written and all(p.is_relative_to(out / scenario.name) for p in written), written


@pytest.mark.parametrize("name", sorted(FILES))
def test_every_shipped_file_still_loads(name):
    assert parse_scenario(copy.deepcopy(FILES[name]), source=f"{name}.toml").name == name


# -- sweep files ----------------------------------------------------------------------

SWEEPS = {
    name: tomllib.loads((resources.files("manipctl") / "sweeps" / f"{name}.toml").read_text())
    for name in builtin_sweeps()
}


def _toml(doc) -> str:
    """A small TOML writer for the sweep documents (tables, arrays of tables, values)."""
    import json

    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float) and not math.isfinite(v):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{json.dumps(k)} = {value(x)}" for k, x in v.items()) + "}"
        return json.dumps(v)

    return "\n".join(f"{json.dumps(k)} = {value(v)}" for k, v in doc.items() if v is not None) + "\n"


SWEEP_FIELD = re.compile(r"^sweep(\.[\w\[\]\-.]+)?:|^[\w\-.]+\.toml:|^scenario:|^[\w\-.\[\]]+:")


@pytest.mark.slow
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated(SWEEPS))
def test_a_mutated_sweep_loads_or_names_a_field(case):
    import tempfile
    from pathlib import Path

    from manipctl.sweep import load_sweep

    name, doc = case
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"{name}.toml"
        path.write_text(_toml(doc))
        try:
            load_sweep(path)
        except InputError as exc:
            msg = str(exc)
            assert "\n" not in msg and SWEEP_FIELD.match(msg), msg
        assert sorted(p.name for p in Path(folder).iterdir()) == [path.name]  # wrote nothing


def test_the_toml_writer_round_trips_the_shipped_sweeps():
    for doc in SWEEPS.values():
        assert tomllib.loads(_toml(doc)) == doc
