"""Task-space control under uncertain kinematics (Eq. 55-96): the laws recomputed by
the test's own code, dV/dt of Eq. 96, the scenarios' claims, singular Ĵ, bad input."""

import math

import numpy as np
import pytest

import manipctl as mc
from hand import regressor_by_hand  # the tests' own formulas
from manipctl import kernel_types as kt
from manipctl.cli import main
from manipctl.control import (
    AdaptiveJacobian,
    ApproxJacobianInverse,
    ApproxJacobianJointDamping,
    ApproxJacobianPD,
    ApproxJacobianTranspose,
)
from manipctl.scenarios.runner import run_scenario

ARM = mc.TwoLinkArm()
JH = ARM.replace(l1=0.22, l2=0.18)
NAMES = [
    "approx-jacobian-setpoint",
    "approx-jacobian-joint-damping",
    "approx-jacobian-adaptive-gravity-inverse",
    "approx-jacobian-adaptive-gravity",
    "approx-jacobian-adaptive-gravity-joint-damped",
    "adaptive-jacobian-tracking",
]


@pytest.fixture(scope="module")
def runs():
    cache = {}
    return {n: run_scenario(n, _cache=cache) for n in NAMES}


# -- the test's own two-link kinematics ---------------------------------------------


def J_by_hand(q, l1, l2):
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    return np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])


def Jdot_by_hand(q, dq, l1, l2, dl1, dl2):
    """d/dt J(q, l) along dq and dl, written out."""
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    w1, w12 = dq[0], dq[0] + dq[1]
    dJ_q = np.array(
        [
            [-l1 * c1 * w1 - l2 * c12 * w12, -l2 * c12 * w12],
            [-l1 * s1 * w1 - l2 * s12 * w12, -l2 * s12 * w12],
        ]
    )
    return dJ_q + J_by_hand(q, dl1, dl2)  # J is linear in (l1, l2)


def Yk_by_hand(q, dq):
    """Eq. 19: Y_k(q, dq) [l1, l2] = J dq."""
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    return np.array([[-s1 * dq[0], -s12 * (dq[0] + dq[1])], [c1 * dq[0], c12 * (dq[0] + dq[1])]])


def tanh_sat(e, level=0.1):
    return level * np.tanh(e / level)


def test_hand_kinematics_match_the_arm():
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, dq = rng.normal(size=(2, 2))
        assert np.allclose(J_by_hand(q, 0.2, 0.2), ARM.jacobian(q), atol=1e-14)
        assert np.allclose(Yk_by_hand(q, dq) @ [0.2, 0.2], ARM.jacobian(q) @ dq, atol=1e-14)
        h = 1e-6
        fd = (J_by_hand(q + h * dq, 0.3, 0.1) - J_by_hand(q - h * dq, 0.3, 0.1)) / (2 * h)
        assert np.allclose(Jdot_by_hand(q, dq, 0.3, 0.1, 0, 0), fd, atol=1e-8)


# -- the approximate-Jacobian family, by hand ----------------------------------------


def _random_state(rng):
    q = rng.uniform([-0.5, 0.6], [1.5, 2.2])
    dq = rng.normal(size=2)
    x, dx = ARM.fkine(q), ARM.jacobian(q) @ dq
    return q, dq, x, dx


@pytest.mark.parametrize("form", ["55", "70-71", "74", "75", "75-joint"])
def test_approx_jacobian_laws_by_hand(form):
    rng = np.random.default_rng(1)
    Kp, Kv, L, alpha = 1000.0, 100.0, 500.0, 7.0
    common = dict(Kp=Kp, Kv=Kv, jacobian=JH)
    ctrl = {
        "55": lambda: ApproxJacobianPD(ARM, **common),
        "70-71": lambda: ApproxJacobianInverse(ARM, **common, L=L, alpha=alpha),
        "74": lambda: ApproxJacobianJointDamping(ARM, **common),
        "75": lambda: ApproxJacobianTranspose(ARM, **common, L=L, alpha=alpha),
        "75-joint": lambda: ApproxJacobianTranspose(
            ARM, **common, L=L, alpha=alpha, damping="joint"
        ),
    }[form]()
    ref = np.array([0.1, 0.3, 0, 0, 0, 0])
    for _ in range(10):
        q, dq, x, dx = _random_state(rng)
        phi = rng.normal(size=2) * 10
        z = phi if ctrl.nz else np.zeros(0)
        u, dz = ctrl.law(0.0, q, dq, x, dx, z, ref)
        Jh = J_by_hand(q, 0.22, 0.18)
        s = tanh_sat(x - ref[:2])
        c12 = math.cos(q[0] + q[1])
        Z = np.array([[math.cos(q[0]), c12], [0, c12]])
        grav = Z @ phi if form in ("70-71", "75", "75-joint") else ARM.gravity(q)
        if form in ("74", "75-joint"):
            u_hand = -Jh.T @ (Kp * s) - Kv * dq + grav
        else:
            u_hand = -Jh.T @ (Kp * s + Kv * dx) + grav
        assert np.allclose(u, u_hand, rtol=1e-12, atol=1e-9)
        if form == "70-71":
            dphi = -L * Z.T @ (dq + alpha * np.linalg.solve(Jh, s))
            assert np.allclose(dz, dphi, rtol=1e-12, atol=1e-9)
        elif form.startswith("75"):
            dphi = -L * Z.T @ (dq + alpha * Jh.T @ s)
            assert np.allclose(dz, dphi, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_every_claim_holds(runs, name):
    r = runs[name]
    assert r.status == "ok"
    for cname, c in r.metrics["claims"].items():
        assert c["passed"], (cname, c)


def test_printed_eq_75_against_the_joint_damped_form(runs):
    """Done-when: |x - x_d| < 1e-3 m at 10 s and < 1e-4 m at 30 s; phi^ -> phi;
    the joint-damped form converges, far slower."""
    p, j = (
        runs["approx-jacobian-adaptive-gravity"],
        runs["approx-jacobian-adaptive-gravity-joint-damped"],
    )
    e = lambda r, t: np.linalg.norm(r.error[np.argmin(np.abs(r.t - t))])  # noqa: E731
    assert e(p, 10) < 1e-3 and e(p, 30) < 1e-4
    assert np.allclose(p.phi_hat[-1], ARM.gravity_params, rtol=1e-3)
    assert e(j, 10) > 10 * e(p, 10) and e(j, 60) < 1e-4
    assert p.metrics["jacobian_error_gamma"] == pytest.approx(0.0286, abs=5e-4)


# -- adaptive Jacobian tracking, by hand (Eq. 78-92) ---------------------------------


def adaptive_jacobian_by_hand(q, dq, x, dx, thk, thd, r, Kp, Kv, alpha, Lk, Ld):
    """u, theta_k^', theta_d^' and q_r', q_r'' of Eq. 78-92, in NumPy."""
    xd, dxd, ddxd = r[:2], r[2:4], r[4:]
    ex, edx = x - xd, dx - dxd
    f = Kv @ edx + Kp @ ex
    dthk = Lk @ Yk_by_hand(q, dq).T @ f  # Eq. 91
    Jh = J_by_hand(q, *thk)
    xr = dxd - alpha * ex  # Eq. 78
    xrr = ddxd - alpha * edx  # Eq. 79
    dqr = np.linalg.solve(Jh, xr)  # Eq. 83
    Jdot = Jdot_by_hand(q, dq, *thk, *dthk)
    Jinv = np.linalg.inv(Jh)
    ddqr = Jinv @ xrr - Jinv @ Jdot @ Jinv @ xr  # Eq. 84 with d/dt J^-1 = -J^-1 Jdot J^-1
    s = dq - dqr  # Eq. 85
    Y = regressor_by_hand(q, dq, dqr, ddqr)
    u = -Jh.T @ f + Y @ thd  # Eq. 90
    dthd = -Ld @ Y.T @ s  # Eq. 92
    return u, dthk, dthd, dqr, ddqr


def test_adaptive_jacobian_u_and_updates_recomputed_by_hand(runs):
    r = runs["adaptive-jacobian-tracking"]
    I2, I7 = np.eye(2), np.eye(7)
    worst = 0.0
    for k in range(0, r.t.size, 3):
        u, dthk, dthd, _, _ = adaptive_jacobian_by_hand(
            r.q[k], r.dq[k], r.x[k], r.dx[k], r.theta_k_hat[k], r.theta_d_hat[k],
            np.concatenate([r.pos_d[k], r.vel_d[k], r.acc_d[k]]),
            800 * I2, 80 * I2, 2.0, 5 * I2, 5 * I7,
        )  # fmt: skip
        dz = np.concatenate([dthk, dthd])
        worst = max(worst, np.abs(u - r.u[k]).max(), np.abs(dz - r.dz[k]).max())
    assert worst < 1e-9, worst


def test_ddq_r_is_the_derivative_of_dq_r_along_the_run():
    """q_r'' of Eq. 84 against a central difference of q_r' (Eq. 83) along a finely
    sampled run."""
    sc = mc.load_scenario("adaptive-jacobian-tracking")
    from manipctl.scenarios import runner

    res = runner.simulate_scenario(sc, t_final=3.0, dt_out=1e-4)
    I2, I7 = np.eye(2), np.eye(7)
    dqr, ddqr = [], []
    for k in range(res.t.size):
        out = adaptive_jacobian_by_hand(
            res.q[k], res.dq[k], res.x[k], res.dx[k], res.theta_k_hat[k], res.theta_d_hat[k],
            np.concatenate([res.pos_d[k], res.vel_d[k], res.acc_d[k]]),
            800 * I2, 80 * I2, 2.0, 5 * I2, 5 * I7,
        )  # fmt: skip
        dqr.append(out[3])
        ddqr.append(out[4])
    dqr, ddqr = np.array(dqr), np.array(ddqr)
    fd = (dqr[2:] - dqr[:-2]) / (2e-4)
    late = res.t[1:-1] >= 2.0  # past the stiff start
    err = np.abs(fd[late] - ddqr[1:-1][late]).max()
    assert err < 1e-4 * np.abs(ddqr[1:-1][late]).max(), err


def test_adaptive_jacobian_dV_is_eq_96():
    """dV/dt along the flow (central difference) = -s^T D s - x~'^T Kv x~' - alpha x~^T Kp x~."""
    rng = np.random.default_rng(7)
    ref = mc.Reference.eq108()
    ctrl = AdaptiveJacobian(ARM, Kp=800, Kv=80, alpha=2, Lk=[5, 3], Ld=5)
    pp = kt.model_pointers(ARM.kernels)
    truth = ctrl.lyapunov_truth(ARM)

    def V(t, y):
        q, dq, z = y[:2], y[2:4], y[4:]
        x, dx = ARM.fkine(q), ARM.jacobian(q) @ dq
        return ctrl.lyapunov_kernel(t, q, dq, x, dx, z, ref(t), ctrl.gains, pp, ARM.make_data(), truth)

    for _ in range(10):
        t = rng.uniform(0, 10)
        q = np.array([rng.uniform(-0.5, 1.5), -rng.uniform(0.6, 2.2)])
        dq = rng.normal(size=2)
        z = np.concatenate(
            [[0.2, 0.2] + rng.uniform(-0.05, 0.05, 2), ARM.dynamic_params + rng.normal(size=7)]
        )
        x, dx = ARM.fkine(q), ARM.jacobian(q) @ dq
        r = ref(t)
        u, dz = ctrl.law(t, q, dq, x, dx, z, r)
        ddq = ARM.forward_dynamics(q, dq, u)
        y = np.concatenate([q, dq, z])
        f = np.concatenate([dq, ddq, dz])
        d = lambda h, t=t, y=y, f=f: (V(t + h, y + h * f) - V(t - h, y - h * f)) / (2 * h)  # noqa: E731
        got = (4 * d(1e-6) - d(2e-6)) / 3  # Richardson: O(h^4)
        Jh = J_by_hand(q, *z[:2])
        s = dq - np.linalg.solve(Jh, r[2:4] - 2 * (x - r[:2]))
        ex, edx = x - r[:2], dx - r[2:4]
        expected = -s @ ARM.damping(q) @ s - 80 * edx @ edx - 2 * 800 * ex @ ex
        assert got == pytest.approx(expected, rel=1e-5, abs=1e-7)


def test_adaptive_jacobian_seed_is_recorded_and_runs_repeat_bit_for_bit(runs, tmp_path):
    r = runs["adaptive-jacobian-tracking"]
    assert r.metrics["seed"] == 0
    again = run_scenario("adaptive-jacobian-tracking")
    assert np.array_equal(r.q, again.q) and np.array_equal(r.theta_d_hat, again.theta_d_hat)
    r.save(tmp_path / "a")
    import json

    assert json.loads((tmp_path / "a" / "metrics.json").read_text())["seed"] == 0


# -- singular Ĵ -----------------------------------------------------------------------


def test_singular_jacobian_stops_the_run_with_a_status():
    ref = mc.Reference.setpoint([0.1, 0.3], space="task")
    # Eq. 71 inverts Ĵ: from q = (0, 0) (q2 = 0) it is singular at once
    c = ApproxJacobianInverse(ARM, Kp=1000, Kv=100, jacobian=JH, L=500, alpha=5)
    res = mc.simulate(ARM, c, ref, q0=[0.0, 0.0], t_final=1.0)
    assert res.status == "singular" and "singular" in res.message
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.t))
    # adaptive Jacobian with theta_k^(0) = 0: Ĵ = 0
    c = AdaptiveJacobian(ARM, Kp=800, Kv=80, alpha=2, Lk=5, Ld=5, theta_k_hat0=[0, 0])
    q0 = ARM.inverse_kinematics([0.0, 0.15])
    res = mc.simulate(ARM, c, mc.Reference.eq108(), q0=q0, t_final=1.0)
    assert res.status == "singular"
    assert np.all(np.isfinite(res.q))


def test_singular_run_exits_1_through_the_cli(tmp_path):
    src = mc.scenarios.scenario_path("approx-jacobian-adaptive-gravity-inverse").read_text()
    p = tmp_path / "s.toml"
    p.write_text(src.replace("x0 = [0.25, 0.05]", "x0 = [0.4, 0.0]"))
    assert main(["run", str(p), "--out", str(tmp_path / "o")]) == 1
    import json

    m = json.loads(
        (tmp_path / "o" / "approx-jacobian-adaptive-gravity-inverse" / "metrics.json").read_text()
    )
    assert m["status"] == "singular"


# -- bad input --------------------------------------------------------------------------


def test_jacobian_of_the_wrong_shape_is_refused():
    with pytest.raises(ValueError, match=r"^jacobian: expected shape \(2, 2\), got \(3, 2\)"):
        ApproxJacobianPD(ARM, Kp=1, Kv=1, jacobian=lambda q: np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"^jacobian: expected a compiled"):
        ApproxJacobianPD(ARM, Kp=1, Kv=1, jacobian=lambda q: np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"^jacobian: expected a Robot"):
        ApproxJacobianPD(ARM, Kp=1, Kv=1, jacobian=3.0)


BASE = """
name = "mine"
[plant]
robot = "two-link"
[controller]
law = "adaptive-jacobian"
Kp = 800
Kv = 80
alpha = 2
Lk = 5
Ld = 5
theta_hat_uniform = [0, 10]
seed = 3
[reference]
kind = "eq108"
[initial]
x0 = [0.0, 0.15]
[simulation]
t_final = 0.5
"""
APPROX = """
name = "mine"
[plant]
robot = "two-link"
[controller]
law = "approx-jacobian"
Kp = 1000
Kv = 100
jacobian = { l1 = 0.22, l2 = 0.18 }
[reference]
kind = "setpoint"
x_d = [0.1, 0.3]
[initial]
x0 = [0.4, 0.0]
[simulation]
t_final = 0.5
"""


@pytest.mark.parametrize(
    "base,old,new,field",
    [
        (BASE, "seed = 3", "seed = 1.5", "controller.seed"),
        (BASE, "seed = 3", 'seed = "one"', "controller.seed"),
        (BASE, "seed = 3\n", "", "controller.seed"),
        (BASE, "x0 = [0.0, 0.15]", "x0 = [0.0, 0.45]", "initial.x0"),
        (APPROX, "x_d = [0.1, 0.3]", "x_d = [0.5, 0.3]", "reference.x_d"),
        (APPROX, "Kv = 100", 'Kv = 100\nsaturation = "linear"', "controller.saturation"),
        (APPROX, "Kv = 100", "Kv = 100\nlevel = -0.1", "controller.level"),
        (APPROX, "l1 = 0.22", "L1 = 0.22", "controller.jacobian.L1"),
        (APPROX, "l1 = 0.22", "l1 = -0.22", "controller.jacobian.l1"),
    ],
)
def test_bad_task_space_files_one_line_exit_2(tmp_path, capsys, base, old, new, field):
    assert old in base
    p = tmp_path / "s.toml"
    p.write_text(base.replace(old, new))
    assert main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and field in err, err


def test_good_task_space_files_run(tmp_path):
    """Both files run to their end: exit 0 (no claims, no divergence), status ok, and the
    task error shrinks over the half second."""
    import json

    for text in (BASE, APPROX):
        p = tmp_path / "s.toml"
        p.write_text(text)
        assert main(["run", str(p), "--out", str(tmp_path / "o"), "--no-plots"]) == 0
        m = json.loads((tmp_path / "o" / "mine" / "metrics.json").read_text())
        assert m["status"] == "ok" and m["t_final"] == pytest.approx(0.5)
        with np.load(tmp_path / "o" / "mine" / "trajectory.npz") as z:
            e = np.linalg.norm(z["x"] - z["x_d"], axis=1)
        assert e[-1] < 0.5 * e[0], (e[0], e[-1])


@pytest.mark.slow
def test_adaptive_jacobian_over_seeds_0_to_19():
    """The median over seeds 0-19 of the max error over [30, 40] s is below 1 cm (the
    distribution is in docs/architecture.md)."""
    sc = mc.load_scenario("adaptive-jacobian-tracking")
    q0 = sc.q0
    ctrls = []
    for seed in range(20):
        rng = np.random.default_rng(seed)  # as the loader draws them: theta_k^ first
        k0, d0 = rng.uniform(0, 10, 2), rng.uniform(0, 10, 7)
        if seed == 0:
            assert np.array_equal(k0, sc.controller().z0[:2])
        ctrls.append(AdaptiveJacobian(
            ARM, Kp=800, Kv=80, alpha=2, Lk=5, Ld=5, theta_k_hat0=k0, theta_d_hat0=d0
        ))  # fmt: skip
    # one batch (both cores; test_batch shows a member equals its single run)
    runs = mc.simulate_batch(ARM, ctrls, mc.Reference.eq108(), q0=np.tile(q0, (20, 1)),
                             t_final=40, max_steps=5_000_000).results()  # fmt: skip
    late = np.array([np.linalg.norm(r.error[r.t >= 30], axis=1).max() if r.ok else np.inf
                     for r in runs])  # fmt: skip
    assert np.median(late) < 0.01
    assert np.all(late < 0.01)  # measured: every seed, worst 9.0 mm
