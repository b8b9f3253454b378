"""Laws in plain Python (PythonController): the same closed loop, the same numbers
as the compiled law they restate, in every mode, the step API and errors that
name the law."""

import math
import re

import numpy as np
import pytest

import manipctl as mc
from manipctl.errors import InputError
from manipctl.scenarios.comparison import compare

ARM = mc.TwoLinkArm()
Q0 = [math.pi / 4, math.pi / 6]
QD = [math.pi / 2, math.pi / 3]
REF = mc.Reference.setpoint(QD)


def pd_gravity(t, q, dq, ref, model, z):
    """Eq. 20 in NumPy: the same operations in the same order as the kernel."""
    return -10.0 * (q - ref[0]) - 5.0 * dq + model.gravity(q), np.zeros(0)


@pytest.mark.parametrize("compile", [False, True])
@pytest.mark.parametrize("mode", ["adaptive", "zoh", "rk4"])
def test_a_python_law_is_the_compiled_law_to_the_bit(mode, compile):
    law = mc.PythonController(pd_gravity, ARM, compile=compile)
    mine = mc.simulate(ARM, law, REF, q0=Q0, t_final=5, mode=mode)
    built_in = mc.simulate(ARM, mc.PDGravity(ARM, 10, 5), REF, q0=Q0, t_final=5, mode=mode)
    assert mine.status == "ok"
    assert np.array_equal(mine.q, built_in.q) and np.array_equal(mine.u, built_in.u)
    # it says that it is slow, unless compiled
    assert ("python_law" in mine.info) is (not compile)
    assert law.describe()["python"] == ("compiled by numba" if compile else
                                        "called back from Python")  # fmt: skip


def test_state_dz_and_v_in_python():
    """z integrates dz (here dz = e, the integral of the error), results carry z by
    its name, and V is the function evaluated at every recorded sample."""

    def pi_gravity(t, q, dq, ref, model, z):
        e = q - ref[0]
        return -10.0 * e - 5.0 * dq - 2.0 * z + model.gravity(q), e

    def energy(t, q, dq, ref, plant, z):
        return 0.5 * dq @ plant.inertia(q) @ dq

    ctrl = mc.PythonController(pi_gravity, ARM, z0=[0.1, -0.1], state_name="integral",
                               lyapunov=energy)  # fmt: skip
    res = mc.simulate(ARM, ctrl, REF, q0=Q0, t_final=3)
    assert res.status == "ok" and res.integral.shape == (res.t.size, 2)
    assert np.array_equal(res.integral[0], [0.1, -0.1])
    e = res.q - np.asarray(QD)
    # z(t) - z(0) = integral of e: the trapezoid rule on the 10 ms grid, to its error
    trap = np.concatenate([[0.0], np.cumsum(0.5 * (e[1:, 0] + e[:-1, 0]) * np.diff(res.t))])
    assert np.abs(res.integral[:, 0] - 0.1 - trap).max() < 1e-4
    assert np.allclose(res.dz, e, rtol=0, atol=1e-15)
    expected = [0.5 * dq @ ARM.inertia(q) @ dq for q, dq in zip(res.q, res.dq, strict=True)]
    assert np.allclose(res.V, expected, rtol=1e-14, atol=1e-15)


def test_the_step_api_runs_a_python_law():
    step = mc.StepController(mc.PythonController(pd_gravity, ARM), REF)
    built_in = mc.StepController(mc.PDGravity(ARM, 10, 5), REF)
    for t in (0.0, 0.001, 0.002):
        q, dq = np.array(Q0) + t, np.array([0.1, -0.2])
        assert np.array_equal(step.step(t, q, dq), built_in.step(t, q, dq))


def test_computed_torque_compiles_with_the_robot_methods():
    """One function body for Python and numba: M, C, D and g by the method names."""

    def computed_torque(t, q, dq, ref, model, z):
        e, de = q - ref[0], dq - ref[1]
        a = ref[2] - 25.0 * e - 10.0 * de
        return model.inertia(q) @ a + (model.coriolis(q, dq) + model.damping(q)) @ dq + model.gravity(
            q
        ), np.zeros(0)  # fmt: skip

    track = mc.Reference([0.5, 0.5], terms=[([0.3, 0.2], [1.0, 1.5], [0.0, 0.0])])
    runs = [mc.simulate(ARM, mc.PythonController(computed_torque, ARM, compile=c), track,
                        q0=[0.5, 0.5], t_final=4) for c in (False, True)]  # fmt: skip
    assert all(r.status == "ok" for r in runs)
    assert np.abs(runs[0].q - runs[1].q).max() < 1e-12  # BLAS vs NumPy matmul: round-off
    # the exact model: e'' + 10 e' + 25 e = 0, e(0) = 0, e'(0) = -dq_d(0), so
    # e(t) = e'(0) t exp(-5 t) (a critically damped error, by hand)
    r = runs[1]
    by_hand = -r.vel_d[0] * (r.t * np.exp(-5.0 * r.t))[:, None]
    assert np.abs(r.error - by_hand).max() < 1e-8


def test_what_the_function_raises_stops_the_run_and_names_the_law():
    def breaks_at_one_second(t, q, dq, ref, model, z):
        if t > 1.0:
            raise ZeroDivisionError("boom")
        return -10.0 * (q - ref[0]), np.zeros(0)

    with pytest.raises(RuntimeError, match=r"^law: breaks_at_one_second raised ZeroDivisionError"):
        mc.simulate(ARM, mc.PythonController(breaks_at_one_second, ARM), REF, q0=Q0, t_final=3)

    def three_torques(t, q, dq, ref, model, z):
        return np.zeros(3), np.zeros(0)

    ctrl = mc.PythonController(three_torques, ARM)
    with pytest.raises(InputError, match=r"^law: three_torques returned u of shape \(3,\)"):
        mc.simulate(ARM, ctrl, REF, q0=Q0, t_final=1)
    with pytest.raises(InputError, match=r"^law: three_torques returned u"):
        mc.StepController(ctrl, REF)  # its first (warm-up) step


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: mc.PythonController("pd", ARM), "law"),
        (lambda: mc.PythonController(pd_gravity, "arm"), "model"),
        (lambda: mc.PythonController(pd_gravity, ARM, space="image"), "space"),
        (lambda: mc.PythonController(pd_gravity, ARM, z0=[math.nan]), "z0"),
        (lambda: mc.PythonController(pd_gravity, ARM, lyapunov=3), "lyapunov"),
        (lambda: mc.PythonController(pd_gravity, ARM, z0="abc"), "z0"),
        (lambda: mc.PythonController(pd_gravity, ARM, z0={"a": 1.0}), "z0"),
        (lambda: mc.PythonController(pd_gravity, ARM, z0=[1.0], state_name="t"), "state_name"),
        (lambda: mc.PythonController(pd_gravity, ARM, z0=[1.0], state_name="the integral"), "state_name"),
        (lambda: mc.StepController(mc.PythonController(pd_gravity, ARM), "setpoint"), "reference"),
        (lambda: mc.simulate("two-link", mc.PythonController(pd_gravity, ARM), REF, q0=Q0, t_final=1), "plant"),
        (lambda: mc.simulate_batch(ARM, mc.PythonController(pd_gravity, ARM), REF,
                                   q0=[Q0, Q0], t_final=1), "controllers"),  # fmt: skip
    ],
)
def test_bad_python_law_input_names_the_argument(call, field):
    with pytest.raises(InputError, match=rf"^{field}:"):
        call()


def test_a_compiled_python_law_joins_a_batch():
    law = mc.PythonController(pd_gravity, ARM, compile=True)
    plants = [ARM.scaled(f, ["m1"]) for f in (0.9, 1.0, 1.1)]
    br = mc.simulate_batch(plants, law, REF, q0=[Q0] * 3, t_final=2)
    for b, plant in enumerate(plants):
        alone = mc.simulate(plant, mc.PDGravity(ARM, 10, 5), REF, q0=Q0, t_final=2)
        assert np.array_equal(br.result(b).q, alone.q)


def test_the_decorator_form():
    @mc.python_law(model=ARM)
    def pd(t, q, dq, ref, model, z):
        return pd_gravity(t, q, dq, ref, model, z)

    assert isinstance(pd, mc.PythonController) and pd.name == "pd"
    assert np.array_equal(mc.simulate(ARM, pd, REF, q0=Q0, t_final=1).q,
                          mc.simulate(ARM, mc.PDGravity(ARM, 10, 5), REF, q0=Q0, t_final=1).q)  # fmt: skip


def test_a_python_law_and_its_compiled_twin_agree_on_the_panda(robots):
    panda = robots["panda"]
    q0 = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.8])
    track = mc.Reference(q0, terms=[(0.1 * np.ones(7), np.linspace(0.8, 1.4, 7), np.zeros(7))])

    def computed_torque(t, q, dq, ref, model, z):
        e, de = q - ref[0], dq - ref[1]
        a = ref[2] - 100.0 * e - 20.0 * de
        return model.inertia(q) @ a + model.bias(q, dq), np.zeros(0)

    runs = [mc.simulate(panda, mc.PythonController(computed_torque, panda, compile=c), track,
                        q0=q0, t_final=0.5) for c in (False, True)]  # fmt: skip
    assert all(r.status == "ok" for r in runs)
    assert np.abs(runs[0].q - runs[1].q).max() < 1e-9
    # the exact model: e'' + 20 e' + 100 e = 0, e(0) = 0, e'(0) = -dq_d(0)
    r = runs[1]
    assert np.abs(r.error + r.vel_d[0] * (r.t * np.exp(-10.0 * r.t))[:, None]).max() < 1e-8


def test_a_compiled_law_calls_inverse_dynamics_equal_to_m_ddq_plus_bias(robots):
    # the compiled model view has the NumPy robot's inverse_dynamics: one body serves both
    panda = robots["panda"]
    q0 = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.8])
    track = mc.Reference(q0, terms=[(0.1 * np.ones(7), np.linspace(0.8, 1.4, 7), np.zeros(7))])

    def computed_torque(t, q, dq, ref, model, z):
        a = ref[2] - 100.0 * (q - ref[0]) - 20.0 * (dq - ref[1])
        return model.inverse_dynamics(q, dq, a), np.zeros(0)

    for c in (True, False):
        r = mc.simulate(panda, mc.PythonController(computed_torque, panda, compile=c), track,
                        q0=q0, t_final=0.3, dt_out=0.05)  # fmt: skip
        assert r.status == "ok"
        for k in range(len(r.t)):
            q, dq = r.q[k], r.dq[k]
            a = r.acc_d[k] - 100.0 * (q - r.pos_d[k]) - 20.0 * (dq - r.vel_d[k])
            expect = panda.inertia(q) @ a + panda.bias(q, dq)
            assert np.abs(r.u[k] - expect).max() <= 1e-12 * max(1.0, np.abs(expect).max())
        # and it tracks as computed torque on the exact model does (the test above)
        assert np.abs(r.error + r.vel_d[0] * (r.t * np.exp(-10.0 * r.t))[:, None]).max() < 1e-8


def _later(fn):
    """pd_gravity until t = 0.05 s, then ``fn``'s return (past the first-call check)."""

    def law(t, q, dq, ref, model, z):
        return fn(q) if t > 0.05 else pd_gravity(t, q, dq, ref, model, z)

    return law


@pytest.mark.parametrize(
    ("returned", "words"),
    [
        (lambda q: (q + 1j, np.zeros(0)), "returned complex numbers, expected u of shape (2,)"),
        (lambda q: (q, np.zeros(0, dtype=complex)), "returned complex numbers, expected dz"),
        (lambda q: None, "returned None, expected the pair (u, dz)"),
        (lambda q: q, "returned a ndarray, expected the pair (u, dz)"),
        (lambda q: (np.array(["1", "2"]), np.zeros(0)), "returned <U1 values, expected u of shape (2,)"),
    ],
)
def test_a_law_output_that_is_not_a_pair_of_real_arrays_stops_the_run(returned, words):
    """A complex u ran 'ok' on its real part; None was a TypeError in compare."""
    ctrl = mc.PythonController(_later(returned), ARM, name="odd")
    with pytest.raises(InputError, match=rf"^law: odd {re.escape(words)}"):
        mc.simulate(ARM, ctrl, REF, q0=Q0, t_final=0.2)
    with pytest.raises(InputError, match=rf"^law: odd {re.escape(words)}"):
        compare(["pd-gravity"], laws=[("odd", mc.PythonController(_later(returned), ARM, name="odd"))],
                t_final=0.2)  # fmt: skip


def test_a_lyapunov_function_returning_an_array_is_named():
    def v(t, q, dq, ref, plant, z):
        return q - ref[0]

    with pytest.raises(InputError, match=r"^lyapunov: v returned an array of shape \(2,\), expected one float"):
        mc.simulate(ARM, mc.PythonController(pd_gravity, ARM, lyapunov=v), REF, q0=Q0, t_final=0.2)


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"scenarios": "pd-gravity"}, "scenarios"),
        ({"scenarios": ["pd-gravity"], "laws": "pd"}, "laws"),
        ({"scenarios": ["pd-gravity"], "laws": [mc.PythonController(pd_gravity, ARM)]}, r"laws\[0\]"),
        ({"scenarios": ["pd-gravity"], "laws": ("mine", mc.PythonController(pd_gravity, ARM))}, "laws"),
        ({"scenarios": ["pd-gravity"], "laws": [("mine", "pd")]}, r"laws\[0\]"),
    ],
)
def test_compare_says_what_form_its_arguments_take(kw, field):
    with pytest.raises(InputError, match=rf"^{field}: expected"):
        compare(kw.pop("scenarios"), t_final=0.2, **kw)


def test_the_reserved_state_names_are_every_name_a_result_has():
    from manipctl.control.base import RESERVED_NAMES
    from manipctl.simulate.results import SimResult

    r = mc.simulate(ARM, mc.PDGravity(ARM, Kp=10.0, Kv=5.0), REF, q0=Q0, t_final=0.05)
    names = {n for n in dir(SimResult) if not n.startswith("_")} | set(SimResult.__dataclass_fields__)
    assert names | set(r.arrays()) <= RESERVED_NAMES
