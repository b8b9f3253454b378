"""Adaptive control (Eq. 37-53): the chapter's claims as numbers, the laws and
their updates recomputed by the test's own code, dV/dt against its derivation,
projection, and bad gains."""

import numpy as np
import pytest

import manipctl as mc
from hand import gravity_regressor_by_hand, regressor_by_hand  # the tests' own formulas
from manipctl import kernel_types as kt
from manipctl.control import AdaptiveGravity, DesiredRegressor, Projection, SlotineLi
from manipctl.control.adaptation import _no_projection, _project, adaptation_blocks
from manipctl.control.saturation import FLAT, TANH, saturate, saturate_integral
from manipctl.layout import LawLayout
from manipctl.scenarios.runner import run_scenario

NAMES = [
    "adaptive-tracking",
    "adaptive-tracking-projection",
    "adaptive-tracking-pe",
    "adaptive-gravity-setpoint",
]
ARM = mc.TwoLinkArm()


@pytest.fixture(scope="module")
def runs():
    cache = {}
    return {n: run_scenario(n, _cache=cache) for n in NAMES}


# -- the test's own implementations -----------------------------------------------


def test_hand_regressor_matches_the_dynamics():
    rng = np.random.default_rng(1)
    for _ in range(10):
        q, dq, dqr, ddqr = rng.normal(size=(4, 2))
        rhs = (
            ARM.inertia(q) @ ddqr
            + ARM.coriolis(q, dq) @ dqr
            + ARM.damping(q) @ dqr
            + ARM.gravity(q)
        )
        assert np.allclose(
            regressor_by_hand(q, dq, dqr, ddqr) @ ARM.dynamic_params, rhs, atol=1e-12
        )


# -- the claims -------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_every_claim_holds(runs, name):
    res = runs[name]
    assert res.status == "ok"
    assert res.metrics["claims"]
    for cname, c in res.metrics["claims"].items():
        assert c["passed"], (cname, c)


def test_adaptive_tracking_numbers(runs):
    r = runs["adaptive-tracking"]
    assert r.states["theta_hat"].shape == (r.t.size, 7)
    assert r.V.shape == (r.t.size,)
    e = np.abs(r.error)
    late = (r.t >= 25) & (r.t <= 30)
    early = (r.t >= 5) & (r.t <= 10)
    assert e[late].max() < 5e-3
    rms = lambda s: np.sqrt(np.mean(np.sum(r.error[s] ** 2, axis=1)))  # noqa: E731
    assert rms(late) < rms(early)
    assert np.diff(r.V).max() <= 1e-6 * r.V[0]
    # Remark 5: tracking converges, theta^ does not reach theta
    assert np.abs(r.states["theta_hat"][-1] - ARM.dynamic_params).max() > 0.5


def test_slotine_li_u_and_update_recomputed_by_hand(runs):
    """Eq. 39-40 and 46-47 evaluated by the test at every recorded sample."""
    r = runs["adaptive-tracking"]
    Ks, lam, L = 15.0, 10.0, 50.0
    worst_u = worst_dz = 0.0
    for k in range(r.t.size):
        q, dq, th = r.q[k], r.dq[k], r.theta_hat[k]
        qd, dqd, ddqd = r.pos_d[k], r.vel_d[k], r.acc_d[k]
        dqr = dqd - lam * (q - qd)
        ddqr = ddqd - lam * (dq - dqd)
        s = dq - dqr
        Y = regressor_by_hand(q, dq, dqr, ddqr)
        u = -Ks * s + Y @ th
        dth = -L * Y.T @ s
        worst_u = max(worst_u, np.abs(u - r.u[k]).max())
        worst_dz = max(worst_dz, np.abs(dth - r.dz[k]).max())
    assert worst_u < 1e-9
    assert worst_dz < 1e-9


def test_adaptive_gravity_u_and_update_recomputed_by_hand(runs):
    r = runs["adaptive-gravity-setpoint"]
    Kp, Kv, L, alpha, gamma = 10.0, 5.0, 20.0, 2.0, 0.1
    for k in range(0, r.t.size, 11):
        q, dq, phi = r.q[k], r.dq[k], r.phi_hat[k]
        e = q - r.pos_d[k]
        Z = gravity_regressor_by_hand(q)
        u = -Kv * dq - Kp * e + Z @ phi
        dphi = -L * Z.T @ (dq + alpha * gamma * np.tanh(e / gamma))
        assert np.allclose(u, r.u[k], rtol=1e-9, atol=1e-9)
        assert np.allclose(dphi, r.dz[k], rtol=1e-9, atol=1e-9)


def test_adaptive_gravity_removes_the_offset(runs):
    a = runs["adaptive-gravity-setpoint"]
    pd = run_scenario("pd-gravity-mismatch")
    assert a.metrics["steady_state_error"] < 1e-4
    assert 0.03 <= pd.metrics["steady_state_error"] <= 0.06
    assert np.abs(pd.error[-1]).max() <= 0.045 and np.abs(pd.error[-1]).min() >= 0.03


def test_persistent_excitation_brings_every_parameter_within_2_percent(runs):
    r = runs["adaptive-tracking-pe"]
    rel = np.abs(r.theta_hat - ARM.dynamic_params) / ARM.dynamic_params
    assert rel[-1].max() < 0.02
    # and the error keeps falling: worse a quarter of the way in
    assert rel[r.t.size // 4].max() > 10 * rel[-1].max()


def test_projection_keeps_theta_inside_and_tracking_converges(runs):
    r = runs["adaptive-tracking-projection"]
    lo = np.zeros(7)
    hi = np.array([3.3, 1.2, 0.9, 5, 5, 58.9, 29.4])
    th = r.theta_hat
    assert np.all(th >= lo) and np.all(th <= hi)
    assert r.metrics["projection_active_fraction"] > 0  # it did something
    late = (r.t >= 25) & (r.t <= 30)
    assert np.abs(r.error[late]).max() < 5e-3
    assert np.diff(r.V).max() <= 1e-6 * r.V[0]
    # without the projection the same run leaves the box
    free = run_scenario("adaptive-tracking")
    assert free.theta_hat.min() < -0.5


# -- dV/dt against the derivations --------------------------------------------------


def _closed_loop_dV(ctrl, plant, reference, t, q, dq, z, h=1e-6):
    """dV/dt along the closed-loop flow, by a central difference in (t, y)."""
    lyap = ctrl.lyapunov_kernel
    truth = ctrl.lyapunov_truth(plant)
    pp = kt.model_pointers(plant.kernels)
    n = plant.n

    def V(t, q, dq, z):
        x, dx = plant.fkine(q), plant.jacobian(q) @ dq
        return lyap(t, q, dq, x, dx, z, reference(t), ctrl.gains, pp, plant.make_data(), truth)

    x, dx = plant.fkine(q), plant.jacobian(q) @ dq
    u, dz = ctrl.law(t, q, dq, x, dx, z, reference(t))
    ddq = plant.forward_dynamics(q, dq, u)
    y = np.concatenate([q, dq, z])
    f = np.concatenate([dq, ddq, dz])
    yp, ym = y + h * f, y - h * f
    Vp = V(t + h, yp[:n], yp[n : 2 * n], yp[2 * n :])
    Vm = V(t - h, ym[:n], ym[n : 2 * n], ym[2 * n :])
    return (Vp - Vm) / (2 * h)


def test_slotine_li_dV_is_eq_51():
    """Eq. 51: dV/dt = -s^T (D + Ks) s, at random states and estimates."""
    rng = np.random.default_rng(3)
    ref = mc.Reference.eq107()
    ctrl = SlotineLi(ARM, Ks=[15, 12], lam=10, L=[50, 40, 30, 20, 10, 5, 60])
    for _ in range(20):
        t = rng.uniform(0, 10)
        q, dq = rng.normal(size=(2, 2))
        z = ARM.dynamic_params + rng.normal(size=7)
        r = ref(t)
        s = dq - (r[2:4] - 10 * (q - r[:2]))
        expected = -s @ (ARM.damping(q) + ctrl.Ks) @ s
        got = _closed_loop_dV(ctrl, ARM, ref, t, q, dq, z)
        assert got == pytest.approx(expected, rel=1e-6, abs=1e-8)
        assert got <= 1e-8


def test_adaptive_gravity_dV_matches_its_derivation():
    """docs/adaptive.md: dV/dt = -dq^T (D + Kv) dq - alpha s^T Kp q~
    + alpha dq^T S'(q~) M dq + alpha s^T C^T dq, at random states."""
    rng = np.random.default_rng(4)
    wrong = ARM.scaled(1.1, ["m1", "m2", "l1", "l2"])
    ref = mc.Reference.setpoint([1.0, 0.5])
    alpha, gamma = 2.0, 0.1
    ctrl = AdaptiveGravity(wrong, Kp=10, Kv=5, L=20, alpha=alpha, level=gamma)
    for _ in range(20):
        q = ref(0)[:2] + rng.normal(scale=0.3, size=2)
        dq = rng.normal(size=2)
        z = ARM.gravity_params + rng.normal(size=2)
        e = q - ref(0)[:2]
        s = gamma * np.tanh(e / gamma)
        ds = 1 / np.cosh(e / gamma) ** 2
        M, C, D = ARM.inertia(q), ARM.coriolis(q, dq), ARM.damping(q)
        expected = (
            -dq @ (D + 5 * np.eye(2)) @ dq
            - alpha * s @ (10 * e)
            + alpha * dq @ np.diag(ds) @ M @ dq
            + alpha * s @ C.T @ dq
        )
        got = _closed_loop_dV(ctrl, ARM, ref, 0.0, q, dq, z)
        assert got == pytest.approx(expected, rel=1e-6, abs=1e-8)


@pytest.mark.parametrize("kind", [TANH, FLAT])
def test_saturation_potential(kind):
    """S(x) = int_0^x s: S' = s (central difference), S >= 0, S(0) = 0."""
    gamma, h = 0.1, 1e-6
    assert saturate_integral(kind, gamma, 0.0) == 0.0
    for x in np.linspace(-1, 1, 81):
        d = (saturate_integral(kind, gamma, x + h) - saturate_integral(kind, gamma, x - h)) / (
            2 * h
        )
        assert d == pytest.approx(saturate(kind, gamma, x), abs=1e-8)
        assert saturate_integral(kind, gamma, x) >= 0
    assert np.isfinite(saturate_integral(TANH, gamma, 1e4))  # no overflow


# -- desired-trajectory regressor -------------------------------------------------


def test_desired_regressor_u_update_and_cache():
    """Eq. 52-53 by hand; and the law's cached Y_d gives the same torque as a fresh one."""
    ctrl = DesiredRegressor(ARM, Kp=100, Kv=20, L=50, alpha=1.5, level=0.2)
    ref = mc.Reference.eq107()
    rng = np.random.default_rng(5)
    work = np.full(ctrl.work_size, np.nan)  # one buffer, kept across calls
    mp = kt.model_pointers(ARM.kernels)
    for t in (0.3, 0.3, 1.7, 1.7, 2.0):
        r = ref(t)
        q, dq = r[:2] + rng.normal(scale=0.1, size=2), r[2:4] + rng.normal(scale=0.1, size=2)
        z = rng.normal(size=7)
        Yd = regressor_by_hand(r[:2], r[2:4], r[2:4], r[4:])
        e, de = q - r[:2], dq - r[2:4]
        u_hand = -100 * e - 20 * de + Yd @ z
        dz_hand = -50 * Yd.T @ (de + 1.5 * 0.2 * np.tanh(e / 0.2))
        u_fresh, dz_fresh = ctrl.law(t, q, dq, np.zeros(2), np.zeros(2), z, r)
        u, dz = np.empty(2), np.empty(7)
        ctrl.law_kernel(
            t, q, dq, np.zeros(2), np.zeros(2), z, r, ctrl.gains, mp, ARM.make_data(), work, u, dz
        )
        assert np.allclose(u, u_hand, atol=1e-10) and np.allclose(dz, dz_hand, atol=1e-10)
        assert np.array_equal(u, u_fresh) and np.array_equal(dz, dz_fresh)
    table = ctrl.regressor_table(ref, [0.0, 1.0])
    assert table.shape == (2, 2, 7)
    r1 = ref(1.0)
    assert np.allclose(table[1], regressor_by_hand(r1[:2], r1[2:4], r1[2:4], r1[4:]))


def test_desired_regressor_tracks():
    ctrl = DesiredRegressor(ARM, Kp=100, Kv=20, L=50, alpha=1.0, theta_hat0=np.zeros(7))
    ref = mc.Reference.eq107()
    r0 = ref(0)
    res = mc.simulate(ARM, ctrl, ref, q0=r0[:2], dq0=r0[2:4], t_final=40)
    assert res.status == "ok"
    e = np.linalg.norm(res.error, axis=1)
    window = [e[(res.t >= a) & (res.t <= a + 5)].max() for a in (5, 15, 25, 35)]
    assert np.all(np.diff(window) < 0), window  # the error keeps shrinking
    assert window[-1] < 2e-3
    assert res.V is None  # no V is claimed for Eq. 52-53


def test_kelly_variant_uses_z_at_q_d():
    """Eq. 37-38 with Z(q_d): the torque's gravity part depends on q_d only."""
    ctrl = AdaptiveGravity(ARM, Kp=60, Kv=10, L=20, desired=True)
    assert ctrl.lyapunov_kernel is None
    ref = mc.Reference.setpoint([1.0, 0.5])
    r = ref(0)
    z = ARM.gravity_params
    q = np.array([0.2, -0.4])
    u, _ = ctrl.law(0.0, q, np.zeros(2), np.zeros(2), np.zeros(2), z, r)
    expected = -60 * (q - r[:2]) + gravity_regressor_by_hand(r[:2]) @ z
    assert np.allclose(u, expected, atol=1e-12)
    # from the 10 % wrong model it removes the offset that PD + g^(q_d) leaves
    wrong = ARM.scaled(1.1, ["m1", "m2", "l1", "l2"])
    ctrl = AdaptiveGravity(wrong, Kp=60, Kv=10, L=20, alpha=2, desired=True)
    res = mc.simulate(ARM, ctrl, ref, q0=[0.8, 0.3], t_final=40)
    pd = mc.simulate(ARM, mc.PDDesiredGravity(wrong, Kp=60, Kv=10), ref, q0=[0.8, 0.3], t_final=40)
    assert res.metrics["steady_state_error"] < 2e-4
    assert res.metrics["steady_state_error"] < 0.05 * pd.metrics["steady_state_error"]


# -- projection -------------------------------------------------------------------


def test_projection_helper():
    from numba import njit

    @njit
    def proj(theta, tau, g):
        out = np.empty_like(theta)
        _project(theta, tau, g, 0, out)
        return out

    p = Projection.make({"lower": [0.0, 0.0], "upper": [1.0, 1.0], "layer": 0.1}, 2)
    group = LawLayout(gains=adaptation_blocks())  # the declaration every adaptive law uses
    g = group.pack({"p": 2}, L=np.eye(2), Linv=np.eye(2), diagonal=True, **p.blocks())
    # deep inside: unchanged
    assert np.allclose(proj(np.array([0.5, 0.5]), np.array([3.0, -2.0]), g), [3.0, -2.0])
    # at the upper bound pushing out: stopped; pulling in: unchanged
    assert np.allclose(proj(np.array([1.0, 1.0]), np.array([3.0, -2.0]), g), [0.0, -2.0])
    # halfway into the outer half of the layer: scaled by 1/2 (c = 2 (0.925 - 0.9) / 0.1)
    assert np.allclose(proj(np.array([0.925, 0.5]), np.array([2.0, 0.0]), g), [1.0, 0.0])
    # at the lower bound pushing out: stopped; at 0.07, c = 2 (0.1 - 0.07) / 0.1 = 0.6
    assert np.allclose(proj(np.array([0.0, 0.07]), np.array([-1.0, -1.0]), g), [0.0, -0.4])
    # off: unchanged
    off = group.pack({"p": 2}, L=np.eye(2), Linv=np.eye(2), diagonal=True,
                       **_no_projection(2))
    assert np.allclose(proj(np.array([5.0, -5.0]), np.array([1.0, -1.0]), off), [1.0, -1.0])


# -- bad gains --------------------------------------------------------------------


@pytest.mark.parametrize(
    "make,field",
    [
        (lambda: SlotineLi(ARM, Ks=[[15, 1], [0, 15]], lam=10, L=50), "Ks"),
        (lambda: SlotineLi(ARM, Ks=[15, -1], lam=10, L=50), "Ks"),
        (lambda: SlotineLi(ARM, Ks=15, lam=-10, L=50), "lam"),
        (lambda: SlotineLi(ARM, Ks=15, lam=10, L=np.diag([1, 1, 1, 1, 1, 1, -1.0])), "L"),
        (lambda: SlotineLi(ARM, Ks=15, lam=10, L=[1, 2, 3]), "L"),
        (lambda: SlotineLi(ARM, Ks=15, lam=10, L=50, theta_hat0=np.zeros(6)), "theta_hat0"),
        (
            lambda: SlotineLi(
                ARM, Ks=15, lam=10, L=50, projection={"lower": [1] * 7, "upper": [0] * 7}
            ),
            "projection",
        ),
        (
            lambda: SlotineLi(
                ARM, Ks=15, lam=10, L=50, projection={"lower": [0] * 6, "upper": [1] * 6}
            ),
            "projection.lower",
        ),
        (
            lambda: SlotineLi(
                ARM,
                Ks=15,
                lam=10,
                L=50,
                theta_hat0=[5] * 7,
                projection={"lower": [0] * 7, "upper": [1] * 7},
            ),
            "theta_hat0",
        ),
        (
            lambda: SlotineLi(
                ARM,
                Ks=15,
                lam=10,
                L=np.eye(7) + 0.1 * np.ones((7, 7)),
                projection={"lower": [0] * 7, "upper": [1] * 7},
            ),
            "L",
        ),
        (lambda: AdaptiveGravity(ARM, Kp=10, Kv=5, L=20, alpha=0), "alpha"),
        (lambda: AdaptiveGravity(ARM, Kp=10, Kv=5, L=20, phi_hat0=[1, 2, 3]), "phi_hat0"),
        (lambda: AdaptiveGravity(ARM, Kp=10, Kv=5, L=20, saturation="cubic"), "saturation"),
        (lambda: DesiredRegressor(ARM, Kp=10, Kv=[[5, 1], [2, 5]], L=20), "Kv"),
    ],
)
def test_bad_gains_are_refused_naming_the_gain(make, field):
    with pytest.raises(ValueError) as info:
        make()
    msg = str(info.value)
    assert msg.startswith(f"{field}:"), msg
    assert "\n" not in msg
