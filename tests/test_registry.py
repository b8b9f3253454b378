"""One registry of laws: a law added in one file (its class and its declaration)
loads from TOML, shows in the schema and its reference page, and plugins register
through the ``manipctl.laws`` entry point group."""

import json
import os
import subprocess
import sys
import textwrap
import tomllib

import numpy as np
import pytest

import manipctl as mc
from manipctl.control import registry
from manipctl.control.joint_space import PDGravity
from manipctl.control.registry import law
from manipctl.errors import InputError
from manipctl.scenarios import parse_scenario
from manipctl.schemas import json_schema, markdown

NAME = "test-scaled-pd"


class ScaledPD(PDGravity):
    """PD plus gravity whose position gain is gamma times Kp (a test's own law)."""

    def __init__(self, robot, Kp, Kv, gamma=1.0, flip=False):
        if not gamma > 0:
            raise ValueError(f"gamma: expected a positive factor, got {gamma}")
        self.gamma, self.flip = gamma, flip
        super().__init__(robot, gamma * np.asarray(Kp, dtype=float), Kv)


@pytest.fixture
def scaled_pd():
    """The test's law, registered for one test and removed after it (the registry is
    the process's: other tests must not see it)."""
    law(NAME, required=("Kp", "Kv"), optional=("gamma", "flip"),
        keys={"gamma": ("positive", "factor on Kp"), "flip": ("flag", "unused flag")})(ScaledPD)  # fmt: skip
    yield ScaledPD
    registry.unregister(NAME)


SCENARIO = """
[plant]
robot = "two-link"
[controller]
law = "{law}"
Kp = [60.0, 40.0]
Kv = [12.0, 8.0]
{extra}
[reference]
q_d = [0.6, -0.4]
[initial]
q0 = [0.0, 0.0]
[simulation]
t_final = 1.0
"""


def scenario(law_name: str, extra: str = ""):
    return parse_scenario(tomllib.loads(SCENARIO.format(law=law_name, extra=extra)), "x.toml")


def test_a_law_in_one_file_loads_from_toml_and_runs(scaled_pd):
    sc = scenario(NAME, "gamma = 2.0")
    ctrl = sc.controller()
    assert isinstance(ctrl, ScaledPD) and ctrl.gamma == 2.0
    # the same law as pd-gravity with Kp doubled: the same trajectory, bit for bit
    ref = scenario("pd-gravity").reference
    a = mc.simulate(sc.plant, ctrl, ref, q0=sc.q0, t_final=1.0)
    b = mc.simulate(sc.plant, mc.PDGravity(sc.plant, Kp=[120.0, 80.0], Kv=[12.0, 8.0]), ref,
                    q0=sc.q0, t_final=1.0)  # fmt: skip
    assert a.status == "ok"
    assert np.array_equal(a.q, b.q)
    assert np.abs(a.q[-1] - [0.6, -0.4]).max() < 0.05
    # left out: the constructor's default
    assert scenario(NAME).controller().gamma == 1.0


def test_its_keys_are_checked_by_the_schema(scaled_pd):
    with pytest.raises(InputError, match=r"^controller\.gamma: .*positive"):
        scenario(NAME, "gamma = -1.0")
    with pytest.raises(InputError, match=r"^controller\.flip: "):
        scenario(NAME, 'flip = "yes"')
    with pytest.raises(InputError, match=r"controller\.Ks"):
        scenario(NAME, "Ks = 1.0")
    # a key of another law is not one of this law's
    with pytest.raises(InputError, match=r"controller\.gamma"):
        scenario("pd-gravity", "gamma = 2.0")


def test_it_shows_in_the_schema_and_the_reference_page(scaled_pd):
    schema = json.dumps(json_schema("scenario"))
    assert "TestScaledPdLaw" in schema and '"factor on Kp"' in schema
    page = markdown("scenario")
    assert "law = 'test-scaled-pd': PD plus gravity whose position gain" in page
    assert "| `gamma` | number | default `1.0` | factor on Kp |" in page


def test_unregistered_it_is_gone(scaled_pd):
    registry.unregister(NAME)
    try:
        assert NAME not in registry.laws()
        assert "TestScaledPdLaw" not in json.dumps(json_schema("scenario"))
        with pytest.raises(InputError, match=r"^controller\.law: expected one of pd-gravity, "):
            scenario(NAME)
    finally:
        law(NAME, required=("Kp", "Kv"), optional=("gamma", "flip"),
            keys={"gamma": ("positive", "f"), "flip": ("flag", "f")})(ScaledPD)  # fmt: skip


def test_the_shipped_laws_are_registered_once_each():
    entries = registry.laws()
    assert list(entries)[:3] == ["pd-gravity", "pd-desired-gravity", "pid"]
    assert len(entries) >= 17
    # one class under two names, the second fixing an argument and sizing Kv by the joints
    damped = entries["approx-jacobian-adaptive-gravity-joint-damped"]
    assert damped.cls is entries["approx-jacobian-adaptive-gravity"].cls
    assert dict(damped.fixed) == {"damping": "joint"} and damped.size_space("Kv") == "joint"
    assert entries["approx-jacobian"].size_space("Kv") == "task"


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"keys": {"g": ("colour", "x")}}, "kind one of"),
        ({"optional": ("g",), "keys": {"g": ("number",)}}, "kind one of"),
        ({"keys": {"g": ("number", "x")}}, "neither required nor optional"),
        ({"required": ("Kp",), "optional": ("Kp",)}, "both required and optional"),
        ({"sizes": {"Kp": "image"}}, "'joint' or 'task'"),
        ({"required": ("law",)}, "the table's tag"),
    ],
)
def test_a_bad_declaration_is_refused_where_it_is_made(kw, match):
    with pytest.raises(ValueError, match=match):
        law("test-bad", **kw)(ScaledPD)
    assert "test-bad" not in registry.laws()


def test_a_second_class_cannot_take_a_name():
    class Other(PDGravity):
        pass

    with pytest.raises(ValueError, match=r"'pd-gravity': already registered by manipctl"):
        law("pd-gravity", required=("Kp", "Kv"))(Other)
    assert registry.laws()["pd-gravity"].cls is PDGravity


def test_an_undeclared_key_is_named_when_the_schema_is_made():
    law("test-undeclared", required=("Kp", "Kv", "gamma"))(ScaledPD)
    try:
        with pytest.raises(InputError, match=r"law 'test-undeclared' .*key 'gamma' is not a shared key"):
            json_schema("scenario")
    finally:
        registry.unregister("test-undeclared")


PLUGIN = '''
"""A third-party law, registered through the manipctl.laws entry point group."""
import numpy as np
from manipctl.control.joint_space import PDGravity
from manipctl.control.registry import law


@law("plugin-pd", required=("Kp", "Kv"), optional=("gain_scale",),
     keys={"gain_scale": ("positive", "factor on Kp and Kv")})
class PluginPD(PDGravity):
    """PD plus gravity with both gains scaled (a plugin's law)."""

    def __init__(self, robot, Kp, Kv, gain_scale=1.0):
        s = gain_scale
        super().__init__(robot, s * np.asarray(Kp, float), s * np.asarray(Kv, float))
'''


def _plugin(tmp_path, module_text: str, value: str = "plugin_laws"):
    """A distribution on disk: the module and a dist-info with its entry point."""
    (tmp_path / "plugin_laws.py").write_text(textwrap.dedent(module_text))
    info = tmp_path / "plugin_laws-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: plugin-laws\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[manipctl.laws]\nplugin-pd = {value}\n")
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    return env


def _manipctl(args, env, cwd):
    return subprocess.run([sys.executable, "-m", "manipctl.cli", *args], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=300)  # fmt: skip


def test_a_plugin_registers_through_its_entry_point(tmp_path):
    env = _plugin(tmp_path, PLUGIN)
    out = _manipctl(["schema", "scenario", "--markdown"], env, tmp_path)
    assert out.returncode == 0, out.stderr
    assert "law = 'plugin-pd': PD plus gravity with both gains scaled" in out.stdout
    listed = _manipctl(["list", "--laws"], env, tmp_path)
    assert listed.returncode == 0 and "plugin-pd" in listed.stdout and "plugin_laws" in listed.stdout
    (tmp_path / "p.toml").write_text(SCENARIO.format(law="plugin-pd", extra="gain_scale = 2.0"))
    run = _manipctl(["run", "p.toml", "--no-plots", "--out", "out"], env, tmp_path)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "out" / "p" / "trajectory.npz").is_file()


def test_a_broken_plugin_is_one_line_naming_it(tmp_path):
    env = _plugin(tmp_path, "raise ImportError('no such robot driver')\n")
    out = _manipctl(["schema", "scenario"], env, tmp_path)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr
    assert "manipctl.laws:plugin-pd (plugin_laws, from plugin-laws) failed to load" in lines[0]
    assert "ImportError: no such robot driver" in lines[0]


def test_a_plugin_that_exits_at_import_does_not_end_manipctl(tmp_path):
    env = _plugin(tmp_path, "import sys\nsys.exit(0)\n")
    out = _manipctl(["schema", "scenario"], env, tmp_path)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1
    assert "plugin-pd (plugin_laws, from plugin-laws) failed to load: called sys.exit(0)" in lines[0]


def test_threads_that_load_at_once_see_every_law(tmp_path):
    """The registry fills itself on first use; a thread per built-in scenario loading at once
    (as reproduce may) all find their law (a fresh process: the registry empty)."""
    code = textwrap.dedent('''
        import threading
        from manipctl.scenarios import builtin_names, load_scenario
        names = builtin_names()
        errors, start = [], threading.Barrier(len(names))
        def load(name):
            start.wait()
            try:
                load_scenario(name)
            except Exception as exc:
                errors.append(f"{name}: {exc}")
        threads = [threading.Thread(target=load, args=(n,)) for n in names]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        print("errors:", errors)
    ''')
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "errors: []" in out.stdout, out.stdout
