"""One name per idea: the renamed API still answers to its old names, with a
DeprecationWarning (modules, methods) or a notice (a scenario file's claim kind)."""

import importlib
import sys
import tomllib

import numpy as np
import pytest

from manipctl.scenarios import parse_scenario


def _moved():
    from manipctl._renamed import MOVED

    return sorted(MOVED.items())


@pytest.mark.parametrize("old, new", _moved())
def test_an_old_module_path_warns_and_forwards(old, new):
    """Every moved path (issue 42) and the old aliases: the module at its new path,
    with a DeprecationWarning naming both, and no file left at the old one."""
    from pathlib import Path

    import manipctl

    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=rf"^{old} is now {new} \(the old path will be removed"):
        mod = importlib.import_module(old)
    target = importlib.import_module(new)
    assert mod is target and mod.__spec__.name == new and mod.__name__ == new
    stem = Path(manipctl.__file__).parent.joinpath(*old.split(".")[1:])
    assert not stem.with_suffix(".py").exists() and not stem.is_dir()
    with pytest.raises(AttributeError):
        mod.no_such_name  # noqa: B018


def test_a_moved_packages_submodule_and_from_imports_forward():
    with pytest.warns(DeprecationWarning, match=r"manipctl.integrators.loop is now manipctl.simulate.integrators.loop"):
        sys.modules.pop("manipctl.integrators.loop", None)
        from manipctl.integrators.loop import controller_period
    from manipctl.simulate.integrators import controller_period as new

    assert controller_period is new


def test_every_public_name_answers_from_manipctl():
    import manipctl as mc

    for name in mc.__all__:
        assert getattr(mc, name) is not None, name
    assert callable(mc.simulate) and mc.simulate.__module__ == "manipctl.simulate.run"


def test_the_standard_parameter_methods_have_one_name_each(robots):
    ur5 = robots["ur5"]
    theta = ur5.standard_params * 1.1
    new = ur5.replace_standard_params(theta)
    with pytest.warns(DeprecationWarning, match=r"with_standard_params\(theta\) is now .*replace_standard_params"):
        old = ur5.with_standard_params(theta)
    assert np.array_equal(new.params, old.params)
    base = ur5.parametrized("base")
    with pytest.warns(DeprecationWarning, match=r'parametrized\("base"\)'):
        assert np.array_equal(ur5.with_base_parameters().params, base.params)
    with pytest.warns(DeprecationWarning, match=r'parametrized\("standard"\)'):
        assert np.array_equal(base.with_standard_parameters().params, base.parametrized("standard").params)
    assert base.info["parameters"] == "base" and base.dynamic_params.size < ur5.standard_params.size
    with pytest.raises(ValueError, match=r"^parametrized: expected 'base', 'standard' .* or 'payload'"):
        ur5.parametrized("minimal")


SCENARIO = """
[plant]
robot = "two-link"
[controller]
law = "pd-gravity"
Kp = 50.0
Kv = 10.0
[reference]
q_d = [0.5, 0.2]
[initial]
q0 = [0.0, 0.0]
[simulation]
t_final = 1.0
[[claims]]
kind = "{kind}"
metric = "final_error"
other = "pd-gravity"
relation = "<"
"""


def test_the_claim_compare_is_now_versus():
    old = parse_scenario(tomllib.loads(SCENARIO.format(kind="compare")), "a.toml")
    new = parse_scenario(tomllib.loads(SCENARIO.format(kind="versus")), "a.toml")
    assert old.claims == new.claims and old.claims[0].kind == "versus"
    assert new.notices == []
    assert len(old.notices) == 1
    assert old.notices[0].startswith("claims[0].kind: 'compare' is read as 'versus'")


@pytest.mark.parametrize("kind", [[], {"a": 1}, 3])
def test_a_claim_kind_of_the_wrong_type_is_one_line(kind):
    doc = tomllib.loads(SCENARIO.format(kind="versus"))
    doc["claims"][0]["kind"] = kind
    with pytest.raises(ValueError, match=r"^claims\[0\]"):
        parse_scenario(doc, "a.toml")
