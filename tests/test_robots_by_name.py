"""Robots as robots: a URDF arm's body parameters by name (param_names, getattr,
replace, scaled), as the two-link arm's, so sweeps and mismatches vary any arm."""

import numpy as np
import pytest

import manipctl as mc
from manipctl.errors import InputError


def test_every_body_parameter_has_a_name(panda):
    names = panda.param_names
    assert len(names) == 11 * panda.n and names[:3] == ("m1", "cx1", "cy1") and "Izz7" in names
    th = panda.standard_params  # per body m, m c, I about the joint origin
    for j in range(panda.n):
        m = getattr(panda, f"m{j + 1}")
        assert m == th[10 * j]
        c = np.array([getattr(panda, f"c{a}{j + 1}") for a in "xyz"])
        assert np.allclose(m * c, th[10 * j + 1 : 10 * j + 4])
    assert np.allclose([getattr(panda, f"d{j + 1}") for j in range(7)], th[70:])


def test_replace_changes_the_dynamics_and_round_trips(panda):
    q = np.linspace(-0.5, 0.5, 7)
    heavier = panda.replace(m7=1.5 * panda.m7, Izz7=2 * panda.Izz7)
    assert heavier.m7 == pytest.approx(1.5 * panda.m7) and heavier.Izz7 == pytest.approx(2 * panda.Izz7)
    assert not np.allclose(heavier.gravity(q), panda.gravity(q))
    assert heavier.inertia(q)[6, 6] > panda.inertia(q)[6, 6]
    back = heavier.replace(m7=panda.m7, Izz7=panda.Izz7)
    assert np.array_equal(back.params, panda.params) and panda.m7 == back.m7
    assert panda.scaled(1.1, ["m1", "m2"]).m2 == pytest.approx(1.1 * panda.m2)


@pytest.mark.parametrize(
    "changes,field",
    [({"m8": 1.0}, "m8"), ({"mass1": 1.0}, "mass1"), ({"m1": -1.0}, "m1"), ({"m1": "heavy"}, "m1"),
     ({"Ixx3": -1.0}, "Ixx3..Izz3"), ({"d2": -0.1}, "d2"), ({"cz1": float("nan")}, "cz1")],
    ids=["no-such-body", "no-such-field", "negative-mass", "text", "not-positive-definite",
         "negative-damping", "nan"],
)  # fmt: skip
def test_replace_refuses_an_unphysical_body(panda, changes, field):
    with pytest.raises(InputError, match=rf"^{field}:"):
        panda.replace(**changes)


def test_the_shipped_panda_sweep_varies_the_plant(tmp_path):
    from manipctl.sweep import design, load_sweep, run_sweep

    spec = load_sweep("panda-robustness")
    rows = design(spec)
    assert len(rows) == 24 and len({round(r["plant.m7"], 12) for r in rows}) == 24
    spec.runs, spec.sim = 2, {**spec.sim, "t_final": 1.0}
    summary = run_sweep(spec, tmp_path / "o")
    assert summary["runs"] == 2 and summary["by_scenario"]["panda-adaptive-jacobian"]["status"] == {"ok": 2}


@pytest.mark.slow
def test_a_panda_scenario_runs_on_mujoco():
    """--plant mujoco for an arm from a URDF: MuJoCo reads the Panda's URDF (meshes
    dropped, fingers fixed) and the law runs at 1 kHz against it; over the first
    second the tool point stays within 1 mm of manipctl's own plant."""
    on_mujoco = mc.run_scenario("panda-adaptive-jacobian", plant="mujoco", t_final=1.0)
    ours = mc.run_scenario("panda-adaptive-jacobian", t_final=1.0)
    assert on_mujoco.status == "ok" and on_mujoco.info["plant"]["robot"] == "mujoco"
    assert np.abs(on_mujoco.x - ours.x).max() < 1e-3


def test_mujoco_refuses_a_plant_it_cannot_read():
    with pytest.raises(InputError, match=r"^plant: --plant urdf runs the chapter's arm"):
        mc.run_scenario("panda-adaptive-jacobian", plant="urdf", t_final=0.1)
