"""Visual servoing with uncertain depth (Eq. 97-104): the camera relation, the two
parameterizations, the law and its three updates recomputed in NumPy, dV/dt, the
depth floor, robustness to wrong cameras, the fixed-depth comparison, bad input."""

import math

import numpy as np
import pytest

import manipctl as mc
from manipctl import kernel_types as kt
from manipctl.cli import main
from manipctl.control.visual import VisualServo
from manipctl.errors import InputError
from manipctl.robots.visual_arm import Camera, VisualArm, wrong_camera_models
from manipctl.scenarios import load_scenario
from manipctl.scenarios.runner import run_scenario

ARM = mc.TwoLinkArm()
KW = dict(target=[0.2, 0.15, 0], distance=0.55, tilt=math.radians(55), f=400, u0=320, v0=240)


@pytest.fixture(scope="module")
def runs():
    cache = {}
    return {
        n: run_scenario(n, _cache=cache)
        for n in ("visual-tracking-uncertain-depth", "visual-tracking-fixed-depth")
    }


def _random_camera(rng):
    tilt = rng.uniform(0.2, 1.2)
    return Camera.looking_at([0.2, 0.15, 0], rng.uniform(0.4, 0.9), tilt, rng.uniform(200, 800),
                             rng.uniform(200, 400), rng.uniform(150, 300))  # fmt: skip


def _visible_q(va, rng):
    while True:
        q = np.array([rng.uniform(0.5, 2.8), -rng.uniform(0.8, 2.6)])
        if va.depth(q) > 0.1:
            return q


def test_eq_97_against_a_difference_of_the_projection():
    rng = np.random.default_rng(0)
    for _ in range(20):
        va = VisualArm(
            ARM.replace(l1=rng.uniform(0.15, 0.3), l2=rng.uniform(0.15, 0.3)), _random_camera(rng)
        )
        q, dq = _visible_q(va, rng), rng.normal(size=2)
        d = lambda h: (va.fkine(q + h * dq) - va.fkine(q - h * dq)) / (2 * h)  # noqa: B023, E731
        fd = (4 * d(5e-5) - d(1e-4)) / 3  # Richardson, O(h^4)
        xdot = va.jacobian(q) @ dq
        assert np.abs(fd - xdot).max() <= 1e-9 * max(1.0, np.abs(xdot).max())


def test_parameterizations_99_and_100():
    rng = np.random.default_rng(1)
    for _ in range(50):
        va = VisualArm(
            ARM.replace(l1=rng.uniform(0.15, 0.3), l2=rng.uniform(0.15, 0.3)), _random_camera(rng)
        )
        q, dq = _visible_q(va, rng), rng.normal(size=2)
        x, xdot = va.fkine(q), va.jacobian(q) @ dq
        Z = va.depth(q)
        # Z from the camera frame directly
        c = va.camera
        p = np.array([*ARM.replace(l1=va.arm.l1, l2=va.arm.l2).fkine(q), 0.0])
        assert Z == pytest.approx((c.R @ p + c.t)[2], abs=1e-14)
        assert np.allclose(
            va.depth_regressor(q, xdot) @ va.depth_params, Z * xdot, atol=1e-9
        )  # Eq. 99
        assert np.allclose(
            va.kinematic_regressor_at(x, q, dq) @ va.kinematic_params, Z * xdot, atol=1e-9
        )  # Eq. 100


def test_scenario_numbers(runs):
    r = runs["visual-tracking-uncertain-depth"]
    assert r.ok and r.metrics["all_claims_passed"], r.metrics["claims"]
    e = np.linalg.norm(r.error, axis=1)
    assert e[0] > 10  # tens of pixels at the start
    late = r.t >= 55
    assert np.sqrt(np.mean(e[late] ** 2)) < 1.0
    assert np.diff(r.V).max() <= 1e-6 * r.V[0]
    assert r.t[-1] == pytest.approx(60.0)


def test_fixed_depth_is_reported_beside_it(runs):
    a, b = runs["visual-tracking-uncertain-depth"], runs["visual-tracking-fixed-depth"]
    assert b.ok and b.metrics["all_claims_passed"]
    assert b.metrics["adapt_depth"] is False and np.ptp(b.theta_z_hat, axis=0).max() == 0
    assert a.metrics["rms_last_5s"] < b.metrics["rms_last_5s"]  # measured: 0.105 vs 0.219 px
    assert b.metrics["V_max_increase"] > 0  # without Eq. 104, V is not a Lyapunov function


# -- the law, by hand -------------------------------------------------------------------


def law_by_hand(q, dq, x, dx, z, r, gains_kw, floor=(0.10, 0.05, 5.0)):
    Kp, Kv, alpha, Ld, Lk, Lz = (gains_kw[k] for k in ("Kp", "Kv", "alpha", "Ld", "Lk", "Lz"))
    thd, thk, thz = z[:7], z[7:19], z[19:]
    s1, c1, s12, c12 = math.sin(q[0]), math.cos(q[0]), math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    yz = np.array([c1, c12, s1, s12, 1.0])
    dyz = np.array([-s1 * dq[0], -s12 * (dq[0] + dq[1]), c1 * dq[0], c12 * (dq[0] + dq[1]), 0.0])

    def Yk(v):
        w = np.array([-s1 * v[0], -s12 * (v[0] + v[1]), c1 * v[0], c12 * (v[0] + v[1])])
        return np.block([[w, np.zeros(4), -x[0] * w], [np.zeros(4), w, -x[1] * w]])

    zh = yz @ thz
    ex, edx = x - r[:2], dx - r[2:4]
    e = Kp @ ex + Kv @ edx
    dthk = Lk @ Yk(dq).T @ e / zh  # Eq. 103
    tau = -Lz @ np.outer(dx, yz).T @ e / zh  # Eq. 104
    zmin, eps, kz = floor
    lo = zmin + eps
    if zh < lo + eps:
        rr = min((lo + eps - zh) / eps, 1.0)
        sig = rr * rr * (3 - 2 * rr)
        lam = sig * (max(0.0, -yz @ tau) + kz * max(0.0, lo - zh)) / (yz @ Lz @ yz)
        tau = tau + lam * Lz @ yz
    dthz = tau
    dzh = dyz @ thz + yz @ dthz
    Jh = np.column_stack([Yk(ev) @ thk for ev in np.eye(2)])
    xr = r[2:4] - alpha * ex
    xrr = r[4:6] - alpha * edx
    dqr = np.linalg.solve(Jh, zh * xr)
    # d/dt of Y_k(x, q, v) theta with v = dq_r held, by a central difference in time
    h = 1e-7

    def Ykt(sgn):
        qq, xx = q + sgn * h * dq, x + sgn * h * dx
        a1, b1 = math.sin(qq[0]), math.cos(qq[0])
        a12, b12 = math.sin(qq[0] + qq[1]), math.cos(qq[0] + qq[1])
        w = np.array([-a1 * dqr[0], -a12 * (dqr[0] + dqr[1]), b1 * dqr[0], b12 * (dqr[0] + dqr[1])])
        return np.block([[w, np.zeros(4), -xx[0] * w], [np.zeros(4), w, -xx[1] * w]]) @ thk

    Ydot_thk = (Ykt(1) - Ykt(-1)) / (2 * h)
    ddqr = np.linalg.solve(Jh, dzh * xr + zh * xrr - Ydot_thk - Yk(dqr) @ dthk)
    s = dq - dqr
    Y = ARM.regressor(q, dq, dqr, ddqr)
    u = -Jh.T @ e / zh + Y @ thd  # Eq. 101
    dthd = -Ld @ Y.T @ s  # Eq. 102
    return u, np.concatenate([dthd, dthk, dthz])


def test_u_and_the_three_updates_recomputed_by_hand(runs):
    r = runs["visual-tracking-uncertain-depth"]
    sc = load_scenario("visual-tracking-uncertain-depth")
    ctrl = sc.controller()
    kw = {
        "Kp": ctrl.Kp,
        "Kv": ctrl.Kv,
        "alpha": ctrl.alpha,
        "Ld": ctrl.dyn.L,
        "Lk": ctrl.kin.L,
        "Lz": ctrl.dep.L,
    }
    worst_u = worst_d = 0.0
    for k in range(0, r.t.size, 5):
        z = np.concatenate([r.theta_d_hat[k], r.theta_k_hat[k], r.theta_z_hat[k]])
        ref = np.concatenate([r.pos_d[k], r.vel_d[k], r.acc_d[k]])
        u, dz = law_by_hand(r.q[k], r.dq[k], r.x[k], r.dx[k], z, ref, kw)
        worst_u = max(worst_u, np.abs(u - r.u[k]).max() / max(1.0, np.abs(u).max()))
        worst_d = max(worst_d, (np.abs(dz - r.dz[k]) / np.maximum(1.0, np.abs(dz))).max())
    assert worst_u < 1e-9 and worst_d < 1e-9, (worst_u, worst_d)


def test_dV_closed_form():
    """dV/dt = -s^T D s - Ddx^T Kv Ddx - alpha Dx^T Kp Dx along the flow (floor inactive)."""
    sc = load_scenario("visual-tracking-uncertain-depth")
    ctrl, plant, ref = sc.controller(), sc.plant, sc.reference
    pp = kt.model_pointers(plant.kernels)
    truth = ctrl.lyapunov_truth(plant)
    rng = np.random.default_rng(3)

    def V(t, y):
        q, dq, z = y[:2], y[2:4], y[4:]
        x, dx = plant.fkine(q), plant.jacobian(q) @ dq
        return ctrl.lyapunov_kernel(t, q, dq, x, dx, z, ref(t), ctrl.gains, pp, plant.make_data(), truth)

    for _ in range(8):
        t = rng.uniform(0, 15)
        q = sc.q0 + rng.normal(scale=0.1, size=2)
        dq = rng.normal(scale=0.3, size=2)
        z = ctrl.z0 + rng.normal(scale=0.01, size=ctrl.nz) * np.abs(ctrl.z0)
        x, dx = plant.fkine(q), plant.jacobian(q) @ dq
        u, dz = ctrl.law(t, q, dq, x, dx, z, ref(t))
        y = np.concatenate([q, dq, z])
        f = np.concatenate([dq, plant.forward_dynamics(q, dq, u), dz])
        d = lambda h: (V(t + h, y + h * f) - V(t - h, y - h * f)) / (2 * h)  # noqa: B023, E731
        got = (4 * d(1e-6) - d(2e-6)) / 3
        r = ref(t)
        ex, edx = x - r[:2], dx - r[2:4]
        # s from the law's own reference
        thk, thz = z[7:19], z[19:]
        yz = np.array(
            [math.cos(q[0]), math.cos(q[0] + q[1]), math.sin(q[0]), math.sin(q[0] + q[1]), 1.0]
        )
        Jh = np.column_stack([plant.kinematic_regressor_at(x, q, e) @ thk for e in np.eye(2)])
        s = dq - np.linalg.solve(Jh, (yz @ thz) * (r[2:4] - ctrl.alpha * ex))
        expected = -s @ plant.damping(q) @ s - edx @ ctrl.Kv @ edx - ctrl.alpha * ex @ ctrl.Kp @ ex
        assert got == pytest.approx(expected, rel=1e-5, abs=1e-9)


# -- the depth floor and robustness ------------------------------------------------------


def test_depth_floor_prevents_the_collapse():
    sc = load_scenario("visual-tracking-uncertain-depth")
    out = {}
    for floor in ((0.10, 0.05, 5.0), None):
        c = VisualServo(sc.model, Kp=1e-2, Kv=2e-3, alpha=5, Ld=[0.5, 0.5, 0.5, 5, 5, 200, 200],
                        Lk_scale=0.3, Lz_scale=100, depth_floor=floor)  # fmt: skip
        r = mc.simulate(sc.plant, c, sc.reference, q0=sc.q0, t_final=10, rtol=1e-8, atol=1e-8)
        out[floor is None] = (r, c.estimated_depth(r))
    r, zh = out[False]
    assert r.ok and zh.min() > 0.14 and np.diff(r.V).max() <= 1e-6 * r.V[0]
    _, zh_free = out[True]
    assert zh_free.min() < 0.02  # collapses to a few percent of the true depth (>= 0.48 m)


def test_eight_wrong_cameras_with_and_without_depth_adaptation():
    """vision.md's robustness check; the counts are in docs/architecture.md."""
    sc = load_scenario("visual-tracking-uncertain-depth")
    summary = {}
    for adapt in (True, False):
        rms = []
        for guess in wrong_camera_models(KW, ARM, 8, seed=0):
            c = VisualServo(guess, Kp=1e-2, Kv=2e-3, alpha=5, Ld=[0.5, 0.5, 0.5, 5, 5, 200, 200],
                            Lk_scale=0.3, Lz_scale=0.3, adapt_depth=adapt)  # fmt: skip
            r = mc.simulate(sc.plant, c, sc.reference, q0=sc.q0, t_final=60, rtol=1e-8, atol=1e-8)
            rms.append(r.metrics["rms_last_5s"] if r.ok else np.inf)
            if adapt:  # the depth estimate never collapses (the one failure is Ĵ going singular)
                assert c.estimated_depth(r).min() > 0.14
        summary[adapt] = np.array(rms)
    converged = {k: int(np.sum(v < 1.0)) for k, v in summary.items()}
    assert converged[True] >= 7 and converged[True] >= converged[False]  # measured: 7 and 6
    assert summary[True][np.isfinite(summary[True])].max() < 0.5


# -- a redundant arm: three joints watched in the image ------------------------------------
#
# The law takes its sizes from its model (p_d = 33, p_k = 18, p_z = 7 here) and uses
# dq_r = Ĵ^T (Ĵ Ĵ^T)^-1 ẑ dx_r with its exact derivative. The URDF arm's dynamics
# regressor depends on its geometry (the chapter's two-link regressor carries the
# lengths inside theta_d), so the model has the true lengths, wrong masses and a wrong
# camera; the kinematic-camera and depth parameters adapt from that camera.

LINKS = [0.2, 0.15, 0.1]
Q3 = np.array([0.9, -1.2, -0.6])


@pytest.fixture(scope="module")
def three_joints():
    from manipctl.robots.urdf import UrdfRobot

    cam = Camera.looking_at([0.2, 0.15, 0], 0.55, math.radians(55), 400, 320, 240)
    guess = Camera.looking_at([0.2, 0.15, 0], 0.77, math.radians(33), 280, 345, 220)
    plant = VisualArm(UrdfRobot.planar(LINKS), cam)
    model = VisualArm(UrdfRobot.planar(LINKS, masses=[4, 6, 3]), guess)
    ref = mc.Reference([330, 230], terms=[([50, 50], [2 * math.pi / 15] * 2, [math.pi / 2, 0])],
                       space="task")  # fmt: skip
    ctrl = VisualServo(model, Kp=1e-2, Kv=2e-3, alpha=5, Ld=np.full(model.p_d, 0.5), Lk_scale=0.3,
                       Lz_scale=0.3)  # fmt: skip
    return plant, model, ref, ctrl


def test_three_joint_camera_model(three_joints):
    plant, _, _, _ = three_joints
    assert (plant.n, plant.p_k, plant.p_z) == (3, 18, 7)
    rng = np.random.default_rng(4)
    for _ in range(20):
        q, dq = Q3 + rng.normal(scale=0.3, size=3), rng.normal(size=3)
        x, xdot = plant.fkine(q), plant.jacobian(q) @ dq
        # the tip in the camera frame, from the links directly
        sig = np.cumsum(q)
        p = np.array([np.sum(np.multiply(LINKS, np.cos(sig))), np.sum(np.multiply(LINKS, np.sin(sig))), 0])
        Pc = plant.camera.R @ p + plant.camera.t
        assert np.allclose(x, [400 * Pc[0] / Pc[2] + 320, 400 * Pc[1] / Pc[2] + 240], atol=1e-9)
        assert plant.depth(q) == pytest.approx(Pc[2], abs=1e-14)
        d = lambda h: (plant.fkine(q + h * dq) - plant.fkine(q - h * dq)) / (2 * h)  # noqa: B023, E731
        assert np.abs((4 * d(5e-5) - d(1e-4)) / 3 - xdot).max() <= 1e-8 * max(1.0, np.abs(xdot).max())
        Z = plant.depth(q)
        assert np.allclose(plant.depth_regressor(q, xdot) @ plant.depth_params, Z * xdot, atol=1e-9)
        assert np.allclose(plant.kinematic_regressor_at(x, q, dq) @ plant.kinematic_params, Z * xdot,
                           atol=1e-9)  # fmt: skip


def test_three_joint_dV_closed_form(three_joints):
    """dV/dt = -s^T D s - Ddx^T Kv Ddx - alpha Dx^T Kp Dx with the pseudo-inverse
    reference: it holds only if ddq_r is the exact derivative of dq_r."""
    from test_adaptive import _closed_loop_dV  # dV/dt along the flow, by a central difference

    plant, model, ref, ctrl = three_joints
    pd = model.p_d
    rng = np.random.default_rng(3)
    for _ in range(6):
        t = rng.uniform(0, 15)
        q, dq = Q3 + rng.normal(scale=0.1, size=3), rng.normal(scale=0.3, size=3)
        z = ctrl.z0 + rng.normal(scale=0.01, size=ctrl.nz) * np.abs(ctrl.z0)
        x, dx = plant.fkine(q), plant.jacobian(q) @ dq
        got = _closed_loop_dV(ctrl, plant, ref, t, q, dq, z)
        r = ref(t)
        ex, edx = x - r[:2], dx - r[2:4]
        sig = np.cumsum(q)
        zh = np.concatenate([np.cos(sig), np.sin(sig), [1.0]]) @ z[pd + 18 :]
        Jh = np.column_stack([plant.kinematic_regressor_at(x, q, e) @ z[pd : pd + 18] for e in np.eye(3)])
        s = dq - np.linalg.pinv(Jh) @ (zh * (r[2:4] - ctrl.alpha * ex))
        expected = -s @ plant.damping(q) @ s - edx @ ctrl.Kv @ edx - ctrl.alpha * ex @ ctrl.Kp @ ex
        assert got == pytest.approx(expected, rel=1e-6), (got, expected)


def test_three_joint_arm_tracks_the_circle(three_joints):
    plant, _, ref, ctrl = three_joints
    r = mc.simulate(plant, ctrl, ref, q0=Q3, t_final=30, rtol=1e-8, atol=1e-8)
    e = np.linalg.norm(r.error, axis=1)
    assert r.ok and e[0] > 150  # starts 158 px off the circle
    assert e[r.t >= 25].max() < 1.0  # measured 0.58 px
    assert np.diff(r.V).max() <= 1e-6 * r.V[0]  # V never rises (measured: falls at every sample)
    assert ctrl.estimated_depth(r).min() > 0.2  # the depth floor (0.15 m) never acts


# -- bad input -----------------------------------------------------------------------------


def test_visual_arm_needs_a_planar_arm():
    from manipctl.robots.urdf import UrdfRobot

    cam = Camera.looking_at([0.2, 0.15, 0], 0.55, 1.0)
    with pytest.raises(InputError, match=r"^arm: the visual model needs a planar arm"):
        VisualArm(UrdfRobot.two_link(), cam)  # a URDF arm in the x-z plane: not planar_links
    with pytest.raises(InputError, match=r"^initial\.x0: this arm has no closed-form"):
        VisualArm(UrdfRobot.planar(LINKS), cam).back_project([320, 240])


def test_bad_camera_input():
    R = np.eye(3)
    with pytest.raises(ValueError, match="^camera.f: expected a positive focal length"):
        Camera(0, 320, 240, R, [0, 0, 1])
    with pytest.raises(ValueError, match="^camera.R: expected a rotation matrix"):
        Camera(400, 320, 240, [[1, 0, 0], [0, 2, 0], [0, 0, 1]], [0, 0, 1])
    with pytest.raises(ValueError, match="^camera.R: expected a rotation matrix"):
        Camera(400, 320, 240, np.diag([1, 1, -1]), [0, 0, 1])  # a reflection


SCEN = """
name = "mine"
[plant]
robot = "two-link"
[camera]
f = 400
principal_point = [320, 240]
target = [0.2, 0.15, 0.0]
distance = 0.55
tilt = 0.96
[controller]
law = "visual-servo"
Kp = 1e-2
Kv = 2e-3
alpha = 5
Ld = 0.5
Lk_scale = 0.3
Lz_scale = 0.3
[reference]
kind = "setpoint"
x_d = [330, 230]
[initial]
x0 = [380, 272]
[simulation]
t_final = 0.5
"""


@pytest.mark.parametrize(
    "old,new,field",
    [
        ("f = 400", "f = -400", "camera.f"),
        (
            "target = [0.2, 0.15, 0.0]\ndistance = 0.55\ntilt = 0.96\n[controller]",
            "R = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nt = [0, 0, -1]\n[controller]",
            "camera: the feature is behind the camera",
        ),
        (
            "target = [0.2, 0.15, 0.0]\ndistance = 0.55\ntilt = 0.96",
            "R = [[1, 0, 0], [0, 1, 0], [0, 0, 2]]\nt = [0, 0, 1]",
            "camera.R",
        ),
        ("[controller]", "[model.camera]\nf = 0\n[controller]", "model.camera.f"),
    ],
)
def test_bad_camera_files(tmp_path, capsys, old, new, field):
    assert main(["run", _write(tmp_path, SCEN), "--out", str(tmp_path / "o")]) in (0, 1)
    assert (
        main(["run", _write(tmp_path, SCEN.replace(old, new)), "--out", str(tmp_path / "o")]) == 2
    )
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and field in err, err


def _write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return str(p)
