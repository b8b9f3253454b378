"""The stability condition of Eq. 56-68 (manipctl.simulate.stability): its constants against
stability.md and independent computations, Eq. 119 along runs, unit (in)variance,
and the sound "analytic stable => converged" check."""

import json
import math

import numpy as np
import pytest

import manipctl as mc
from manipctl.cli import main
from manipctl.control import ApproxJacobianPD
from manipctl.control.saturation import Saturation
from manipctl.simulate import stability as st

ARM = mc.TwoLinkArm()
JH = ARM.replace(l1=0.22, l2=0.18)


@pytest.fixture(scope="module")
def c():
    return st.constants(ARM, JH.jacobian)


def test_constants_match_stability_md(c):
    assert c.b_J == pytest.approx(0.395, abs=2e-3)
    for kv in (50, 200):
        assert c.delta1(kv) == pytest.approx(0.0073 + 1 / kv, abs=3e-4)
    assert c.c_D == pytest.approx(11.7, rel=0.03)
    assert c.c0_parts["s_dot"] == pytest.approx(0.55, rel=0.1)
    for e in (0.1, 0.4, 0.8):
        g = st.constants(
            ARM, lambda q, e=e: st.evaluate_jacobian(st.jacobian_error_family(ARM, e), q)
        ).gamma
        assert g == pytest.approx(0.401 * e, rel=5e-3)


def test_constants_are_converged_in_the_grid(c):
    fine = st.constants(ARM, JH.jacobian, st.Region(n1=9, n2=481))
    for k in ("gamma", "b_J", "b_Jhat", "lam_m", "c0_prime", "c_D"):
        assert getattr(fine, k) == pytest.approx(getattr(c, k), rel=0.01), k


def test_chapter_form_is_eq_68_computed_independently(c):
    qs = st.Region().grid()
    kv = 50.0
    lam = min(
        np.linalg.eigvalsh(JH.jacobian(q).T @ JH.jacobian(q) + ARM.damping(q) / kv)[0] for q in qs
    )
    bj = max(np.linalg.norm(JH.jacobian(q), 2) for q in qs)
    for a in (0.1, 1.05, 20):
        assert st.allowable_gamma(c, a, kv, "chapter") == pytest.approx(
            2 * lam / (a + 2 * bj), rel=1e-12
        )
    # the numbers of stability.md's table, to the precision it gives them
    assert st.allowable_gamma(c, 0.1, 50, "chapter") == pytest.approx(0.064, abs=1.5e-3)
    assert st.allowable_gamma(c, 20, 50, "chapter") == pytest.approx(0.0026, abs=1e-4)
    assert st.allowable_gamma(c, 20, 200, "full") == pytest.approx(0.0012, abs=1e-4)


def test_young_form_is_unit_invariant_and_the_chapters_is_not(c):
    cmm = st.constants(ARM, JH.jacobian, unit="mm")
    for a in (0.1, 1.0, 20):
        assert st.allowable_gamma(cmm, a, 50, "young") == pytest.approx(
            st.allowable_gamma(c, a, 50, "young"), rel=1e-6
        )
    assert st.allowable_gamma(cmm, 20, 50, "chapter") > 10 * st.allowable_gamma(
        c, 20, 50, "chapter"
    )


def test_young_is_less_conservative_at_high_a(c):
    for kv in (50, 200):
        assert st.allowable_gamma(c, 20, kv, "young") > 5 * st.allowable_gamma(c, 20, kv, "chapter")


def test_eq_119_bound_holds_along_runs(c):
    """The left side of Eq. 119 (over alpha) never exceeds c0 |dq|^2 + c1 |s|^2 on a run
    that stays in Ω, for several Young weights eps."""
    ctrl = ApproxJacobianPD(ARM, Kp=500, Kv=50, jacobian=JH)
    ref = mc.Reference.setpoint([0.1, 0.3], space="task")
    q0 = ARM.inverse_kinematics([0.13, 0.26])
    res = mc.simulate(ARM, ctrl, ref, q0=q0, t_final=3.0, dt_out=0.001)
    assert np.all(st.Region().contains(res.q))
    sat = Saturation("tanh", 0.1)
    h = 1e-6
    worst = {eps: 0.0 for eps in (0.1, 1.0, 10.0)}
    for k in range(0, res.t.size, 10):
        q, dq = res.q[k], res.dq[k]
        x = ARM.fkine(q)
        e = x - ref(0)[:2]
        s = sat(e)
        Jp = np.linalg.inv(JH.jacobian(q))
        M, C, D = ARM.inertia(q), ARM.coriolis(q, dq), ARM.damping(q)
        Mdot = (ARM.inertia(q + h * dq) - ARM.inertia(q - h * dq)) / (2 * h)
        Jp_dot = (
            np.linalg.inv(JH.jacobian(q + h * dq)) - np.linalg.inv(JH.jacobian(q - h * dq))
        ) / (2 * h)
        sdot = (1 / np.cosh(e / 0.1) ** 2) * (ARM.jacobian(q) @ dq)
        lhs = -dq @ (C.T + D - Mdot) @ Jp @ s + dq @ M @ Jp_dot @ s + dq @ M @ Jp @ sdot
        for eps in worst:
            bound = (c.c0_prime + eps * c.c_D / 2) * dq @ dq + c.c_D / (2 * eps) * s @ s
            if bound > 1e-12:
                worst[eps] = max(worst[eps], lhs / bound)
    assert max(worst.values()) <= 1.0, worst
    assert max(worst.values()) > 0.05  # and the bound is not vacuous


def test_analytic_stable_points_converge_soundly():
    a_values = np.geomspace(0.1, 20, 4)
    e_values = np.array([0.0, 0.02, 0.05, 0.1, 0.3, 0.9, 1.1])
    d = st.analyse(ARM, 50.0, a_values, e_values)
    pts = d["points"]
    # the horizon scales with 1/a
    for p in pts:
        assert (
            p["t_final"] == pytest.approx(max(20.0, 30.0 / p["a"]), rel=1e-9)
            or p["outcome"] == "failed"
        )
    # some points are certified, and every certified point in Ω converged (or is slow)
    for f in st.FORMS:
        cert = [p for p in pts if p["analytic_stable"][f] and p["outcome"] != "left_region"]
        assert cert, f
        assert all(p["outcome"] in ("converged", "slow") for p in cert), f
        assert d["consistent"][f]
    # the classes are used as documented: slow runs are not failures
    assert {p["outcome"] for p in pts} <= {"converged", "slow", "failed", "left_region"}
    assert d["counts"]["converged"] > 0


def test_linear_stability_classifier():
    q_eq = ARM.inverse_kinematics([0.1, 0.3])
    good = ApproxJacobianPD(ARM, Kp=500, Kv=50, jacobian=JH)
    assert st.linearly_stable(ARM, good, q_eq)
    # a Jacobian pointing the wrong way (L^2 < 0 far beyond e = 1) destabilizes x_d
    flipped = ApproxJacobianPD(ARM, Kp=500, Kv=50, jacobian=st.jacobian_error_family(ARM, 3.0))
    assert not st.linearly_stable(ARM, flipped, q_eq)


def test_stability_command(tmp_path, capsys):
    assert main(["stability", "--out", str(tmp_path), "--grid-a", "3", "--grid-e", "4"]) == 0
    out = capsys.readouterr().out
    assert "approx-jacobian-setpoint" in out and "0.0401" in out
    data = json.loads((tmp_path / "stability.json").read_text())
    assert len(data["points"]) == 12 and data["unit"] == "m"
    assert all(data["consistent"].values())
    assert (tmp_path / "fig7.png").stat().st_size > 10_000


def test_stability_command_bad_region(tmp_path, capsys):
    assert main(["stability", "--out", str(tmp_path), "--q2", "2", "1"]) == 2
    assert "--q2" in capsys.readouterr().err


def test_region_contains_wraps_q1():
    r = st.Region()
    assert r.contains(np.array([3 * math.pi, -1.5]))
    assert not r.contains(np.array([0.0, -0.5]))
