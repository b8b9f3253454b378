"""Every claim kind can fail: each is evaluated on hand-made results whose answer is
known, once where it must hold and once where it must not. Every "all claims hold"
test elsewhere trusts these classes. And compute_metrics against hand-computed values."""

import numpy as np
import pytest

from manipctl.analysis import setpoint_offset
from manipctl.io.filemodel import validate
from manipctl.scenarios import load_scenario
from manipctl.scenarios.claims import KINDS
from manipctl.scenarios.runner import simulate_scenario
from manipctl.simulate.results import SimResult, compute_metrics

T = np.linspace(0.0, 10.0, 101)  # 0.1 s samples
E = np.exp(-T)  # an error norm that halves every 0.69 s: e(t) = exp(-t) rad


def _result(err=E, t=T, V=None, status="ok", u=None, metrics=None) -> SimResult:
    """A joint-space run whose error is [err, 0] rad (q_d = 0)."""
    n = t.size
    q = np.column_stack([err, np.zeros(n)])
    zero = np.zeros((n, 2))
    res = SimResult(t=t, q=q, dq=zero, u=zero if u is None else u, x=zero, dx=zero, pos_d=zero,
                    vel_d=zero, acc_d=zero, space="joint", V=V, status=status)  # fmt: skip
    res.metrics = compute_metrics(res)
    res.metrics.update(metrics or {})
    return res


SC = load_scenario("pd-gravity")  # t_final = 20 s: the claims that read the end use it


class _Sc:  # a scenario whose run ends at 10 s, like the results above
    sim = {"t_final": 10.0}


def _claim(**table):
    return validate(KINDS[table["kind"]], table)


def _passed(claim, res, scenario=_Sc, others=None) -> bool:
    return claim.evaluate(scenario, res, others or {})["passed"]


def test_error_below():
    at5 = float(np.exp(-5.0))
    assert _passed(_claim(kind="error_below", at=5, threshold=1.01 * at5), _result())
    assert not _passed(_claim(kind="error_below", at=5, threshold=0.99 * at5), _result())
    assert not _passed(_claim(kind="error_below", at=5.05, threshold=1.0), _result())  # no sample
    # default: the end of the run (10 s)
    assert _passed(_claim(kind="error_below", threshold=1.01 * E[-1]), _result())
    assert not _passed(_claim(kind="error_below", threshold=0.99 * E[-1]), _result())


def test_error_window_max_and_rms():
    w = (T >= 2) & (T <= 4)
    mx, rms = E[w].max(), float(np.sqrt(np.mean(E[w] ** 2)))
    for stat, v in (("max", mx), ("rms", rms)):
        ok = _claim(kind="error_window", window=[2, 4], statistic=stat, threshold=1.01 * v)
        bad = _claim(kind="error_window", window=[2, 4], statistic=stat, threshold=0.99 * v)
        assert _passed(ok, _result()) and not _passed(bad, _result())
    assert rms < 0.99 * mx  # the two statistics differ here, so each is really read
    # a window past the end of the run cannot hold
    assert not _passed(_claim(kind="error_window", window=[9, 12], threshold=1.0), _result())


def test_error_shrinks():
    assert _passed(_claim(kind="error_shrinks", window=[5, 10], than=[0, 5]), _result())
    assert not _passed(_claim(kind="error_shrinks", window=[0, 5], than=[5, 10]), _result())
    slow = _result(err=1.0 + 0.01 * T)  # grows by 5 % over the run: the later window is larger
    assert not _passed(_claim(kind="error_shrinks", window=[5, 10], than=[0, 5]), slow)


def test_steady_state_below():
    last = E[T >= 9.0].max()  # the last 10 % of the run
    assert _passed(_claim(kind="steady_state_below", threshold=1.01 * last), _result())
    assert not _passed(_claim(kind="steady_state_below", threshold=0.99 * last), _result())
    assert not _passed(_claim(kind="steady_state_below", threshold=1.0), _result(status="diverged"))


def test_parameters_converge_both_relations():
    res = _result(metrics={"parameter_error_relative_max_final": 0.03})
    assert _passed(_claim(kind="parameters_converge", threshold=0.05), res)
    assert not _passed(_claim(kind="parameters_converge", threshold=0.02), res)
    assert _passed(_claim(kind="parameters_converge", threshold=0.02, relation=">"), res)
    assert not _passed(_claim(kind="parameters_converge", threshold=0.05, relation=">"), res)
    assert not _passed(_claim(kind="parameters_converge", threshold=0.05), _result())  # no estimate


def test_parameters_converge_by_reads_the_settling_time():
    # theta^ = 1 + exp(-t) against theta = 1: within 2 % once exp(-t) < 0.02, t > 3.91 s
    res = _result(metrics={"theta_hat_true": [1.0, 2.0]})
    res.states = {"theta_hat": np.column_stack([1 + np.exp(-T), 2 * (1 + 0.5 * np.exp(-T))])}
    rec = _claim(kind="parameters_converge_by", threshold=0.02, before=4.5).evaluate(_Sc, res, {})
    assert rec["passed"] and rec["value"] == pytest.approx(4.0)  # the first sample after 3.91 s
    assert not _passed(_claim(kind="parameters_converge_by", threshold=0.02, before=3.9), res)
    # a late excursion resets the time: settled means staying within from then on
    res.states["theta_hat"][80, 0] = 1.5
    rec = _claim(kind="parameters_converge_by", threshold=0.02, before=8.0).evaluate(_Sc, res, {})
    assert not rec["passed"] and rec["value"] == pytest.approx(8.1)
    assert not _passed(_claim(kind="parameters_converge_by", threshold=0.02, before=9), _result())


def test_estimate_within_bounds():
    claim = _claim(kind="estimate_within_bounds")
    assert _passed(claim, _result(metrics={"projection_inside_bounds": True}))
    assert not _passed(claim, _result(metrics={"projection_inside_bounds": False}))
    assert not _passed(claim, _result())  # no projection


def test_diverges():
    late = _result(err=np.exp(T - 5.0))  # grows: 1 rad at 5 s, 148 rad at 10 s
    assert _passed(_claim(kind="diverges", window=[5, 10], threshold=100), late)
    assert not _passed(_claim(kind="diverges", window=[5, 10], threshold=200), late)
    assert not _passed(_claim(kind="diverges", window=[0, 10], threshold=1.5), _result())
    assert _passed(_claim(kind="diverges", window=[0, 10], threshold=1e9), _result(status="diverged"))


def test_offset_matches_root():
    sc = load_scenario("pd-gravity-mismatch")
    q_d = sc.reference(0.0)[:2]
    root = setpoint_offset(sc.plant, sc.model, sc.controller().Kp, q_d)
    t = np.linspace(0, sc.sim["t_final"], 11)

    def ending_at(offset):
        res = _result(err=np.zeros(t.size), t=t)
        res.q[-1] = offset  # q - q_d with q_d = 0 in the hand-made run
        return res

    claim = _claim(kind="offset_matches_root", threshold=1e-6)
    assert np.abs(root).max() > 1e-3  # a real offset, not zero
    assert _passed(claim, ending_at(root + 5e-7), sc)
    assert not _passed(claim, ending_at(root + 2e-6), sc)


def test_versus():
    small, large = _result(), _result(err=2 * E)
    claim = _claim(kind="versus", metric="final_error", other="b", relation="<")
    assert _passed(claim, small, others={"b": large})
    assert not _passed(claim, large, others={"b": small})
    assert not _passed(claim, small, others={})  # the other was not run
    factor = _claim(kind="versus", metric="final_error", other="b", relation="<", factor=0.4)
    assert not _passed(factor, small, others={"b": large})  # 1 < 0.4 * 2 is false
    flipped = _claim(kind="versus", metric="peak_abs_u", other="b", relation=">")
    u = np.ones((T.size, 2))
    assert _passed(flipped, _result(u=3 * u), others={"b": _result(u=u)})


def test_lyapunov_nonincreasing():
    claim = _claim(kind="lyapunov_nonincreasing", relative_tolerance=1e-6)
    falling = np.exp(-2 * T)
    assert _passed(claim, _result(V=falling))
    bump = falling.copy()
    bump[50] = bump[49] + 1e-5  # a rise of 1e-5 V(0) between two samples: ten times the tolerance
    assert not _passed(claim, _result(V=bump))
    assert not _passed(claim, _result())  # no V


def test_status_ok():
    claim = _claim(kind="status_ok")
    assert _passed(claim, _result())
    assert not _passed(claim, _result(status="diverged"))


def test_external_torque_estimated():
    """The observer's record against a first-order response to one pulse, by hand."""
    t = np.arange(0, 2.0, 1e-3)
    on = (t >= 1.0) & (t < 1.2)
    tau = np.where(on, 5.0, 0.0)
    r = np.zeros((t.size, 2))
    for k in range(1, t.size):  # dr/dt = K (tau - r), K = 100 1/s
        r[k, 1] = r[k - 1, 1] + 1e-3 * 100.0 * (tau[k - 1] - r[k - 1, 1])
    res = _result(t=t, err=np.zeros(t.size))
    res.extra["tau_ext_hat"] = r

    class Pulse:
        disturbance = ((1, 1.0, 0.2, 5.0),)

    rec = _claim(kind="external_torque_estimated").evaluate(Pulse, res, {})
    assert rec["passed"] and rec["value"] < 1e-3 and 0.001 <= rec["detection_s"] <= 0.004
    assert not _passed(_claim(kind="external_torque_estimated", detect_within=0.001), res, Pulse)
    r[500, 0] = 0.6  # a false alarm away from the pulse
    assert not _passed(_claim(kind="external_torque_estimated"), res, Pulse)
    r[500, 0] = 0.0
    r[1150:1200, 1] = 4.0  # the estimate 20 % low over the pulse's second half
    assert not _passed(_claim(kind="external_torque_estimated"), res, Pulse)
    assert not _passed(_claim(kind="external_torque_estimated"), res, _Sc)  # no pulses


def _pressed(t, onset=1.0, tau=0.05, target=10.0, overshoot=0.0):
    """A run in contact from ``onset``: f = target (1 - exp(-(t - onset) / tau)), with a
    bump of ``overshoot`` target at 2 tau after the onset."""
    s = np.clip(t - onset, 0.0, None)
    f = np.where(t >= onset, target * (1 - np.exp(-s / tau)) + overshoot * target * np.exp(-((s - 2 * tau) / tau) ** 2),
                 0.0)  # fmt: skip
    res = _result(t=t, err=np.zeros(t.size))
    res.extra["normal_force"] = f
    res.extra["penetration"] = np.where(t >= onset, 1e-3, -1e-3)
    res.extra["contact_force"] = np.column_stack([np.zeros(t.size), np.zeros(t.size), f])
    return res


def test_contact_force_settles_peaks_and_needs_a_contact():
    t = np.linspace(0.0, 3.0, 3001)
    res = _pressed(t)  # within 0.5 N of 10 N from 1 + 0.05 ln 20 = 1.15 s
    rec = _claim(kind="contact_force", force=10.0, tolerance=0.5).evaluate(_Sc, res, {})
    assert rec["passed"] and rec["onset_s"] == pytest.approx(1.0) and rec["overshoot"] < 1e-9
    assert not _passed(_claim(kind="contact_force", force=10.0, tolerance=0.5, settle_within=0.1), res)
    assert not _passed(_claim(kind="contact_force", force=11.0, tolerance=0.5), res)
    bumped = _pressed(t, overshoot=0.6)  # a peak of 14.6 N
    assert not _passed(_claim(kind="contact_force", force=10.0, tolerance=0.5, overshoot=0.3), bumped)
    assert _passed(_claim(kind="contact_force", force=10.0, tolerance=0.5, overshoot=0.5), bumped)
    rms = float(np.sqrt(np.mean((res.extra["normal_force"][t >= 1.5] - 10.0) ** 2)))
    assert _passed(_claim(kind="contact_force", force=10.0, tolerance=0.5, rms=1.01 * rms), res)
    assert not _passed(_claim(kind="contact_force", force=10.0, tolerance=0.5, rms=0.99 * rms), res)
    free = _pressed(t, onset=5.0)  # never touches
    assert not _passed(_claim(kind="contact_force", force=10.0, tolerance=0.5), free)
    rec = _claim(kind="contact_force", force=10.0, tolerance=0.5).evaluate(_Sc, _result(), {})  # no environment
    assert rec["passed"] is False and rec["value"] is None and "no environment" in rec["note"]


def test_wrench_estimated_follows_within_its_error_and_lag():
    t = np.linspace(0.0, 3.0, 3001)
    res = _pressed(t)
    F = res.extra["contact_force"]
    Fh = np.zeros_like(F)
    for k in range(1, t.size):  # a first-order estimate, K = 100 1/s
        Fh[k] = Fh[k - 1] + 1e-3 * 100.0 * (F[k - 1] - Fh[k - 1])
    res.extra["force_hat"] = Fh
    rec = _claim(kind="wrench_estimated", window=[2.0, 3.0]).evaluate(_Sc, res, {})
    assert rec["passed"] and rec["value"] < 1e-3 and 0.005 <= rec["onset_lag_s"] <= 0.02
    assert not _passed(_claim(kind="wrench_estimated", window=[2.0, 3.0], onset_within=0.005), res)
    res.extra["force_hat"] = Fh * 1.15  # 15 % high
    assert not _passed(_claim(kind="wrench_estimated", window=[2.0, 3.0]), res)
    assert not _passed(_claim(kind="wrench_estimated", window=[0.5, 3.0]), res)  # not in contact throughout


def _falling(t, lost=1.0, rate=0.03, stop=None):
    """A contact point in contact (1 mm in, on a table whose normal is +z) until
    ``lost``, then moving along x at 0.1 m/s and falling at ``rate`` m/s (until ``stop``)."""
    res = _result(t=t, err=np.zeros(t.size))
    s = np.clip(t - lost, 0.0, None if stop is None else stop - lost)
    X = np.column_stack([0.1 * np.clip(t - lost, 0, None), np.zeros(t.size), -rate * s])
    res.extra["contact_point"] = X
    res.extra["penetration"] = np.where(t < lost, 1e-3, -1e-3)
    res.extra["contact_normal"] = np.where((t < lost)[:, None], [0.0, 0.0, 1.0], 0.0)
    return res


def test_contact_loss_measures_the_fall_past_the_surface_not_the_commanded_motion():
    t = np.linspace(0.0, 3.0, 3001)
    res = _falling(t, stop=1.5)  # falls 1.5 cm, then stops; moves 20 cm along x
    rec = _claim(kind="contact_loss", travel=0.02).evaluate(_Sc, res, {})
    assert rec["passed"] and rec["value"] == pytest.approx(0.015, abs=1e-4) and rec["lost_at_s"] == pytest.approx(1.0)
    assert rec["distance_m"] > 0.15
    assert not _passed(_claim(kind="contact_loss", travel=0.01), res)
    assert _passed(_claim(kind="contact_loss", at_least=0.01), res) and not _passed(
        _claim(kind="contact_loss", at_least=0.02), res)  # fmt: skip
    held = _falling(t, lost=5.0)  # never lost within the run
    assert not _passed(_claim(kind="contact_loss", travel=0.02), held)
    with pytest.raises(Exception, match="exactly one of travel or at_least"):
        _claim(kind="contact_loss", travel=0.02, at_least=0.01)


def test_tank_books_balance_and_the_floor_is_kept():
    t = np.linspace(0.0, 2.0, 2001)
    P = np.sin(3 * t) ** 2  # W given
    E = 2.0 - (t / 2 - np.sin(6 * t) / 12)  # its integral, by hand
    res = _result(t=t, err=np.zeros(t.size), metrics={"tank_floor_j": 0.1})
    res.extra["tank_energy"], res.extra["tank_power"] = E, P
    rec = _claim(kind="tank_books").evaluate(_Sc, res, {})
    assert rec["passed"] and rec["value"] < 1e-5 and rec["tank_min_j"] == pytest.approx(E.min())
    res.extra["tank_energy"] = E + 0.01 * (t > 1.0)  # energy from nowhere
    assert not _passed(_claim(kind="tank_books"), res)
    res.extra["tank_energy"] = E
    assert not _passed(_claim(kind="tank_books", floor=1.5), res)  # E ends at 1.05 J
    assert not _passed(_claim(kind="tank_books"), _result())  # no tank


def test_every_kind_has_its_test_here():
    tests = [name for name in globals() if name.startswith("test_")]
    missing = [k for k in KINDS if not any(t == f"test_{k}" or t.startswith(f"test_{k}_") for t in tests)]
    assert not missing, missing


def test_claims_beyond_a_shorter_run_are_not_evaluated():
    short = _result()  # ends at 10 s; pd-gravity's own run is 20 s
    rec = _claim(kind="steady_state_below", threshold=1.0).record(SC, short, {})
    assert rec["passed"] is None and "not evaluated" in rec["note"]
    rec = _claim(kind="error_below", at=5, threshold=1.0).record(SC, short, {})
    assert rec["passed"] is True  # 5 s lies inside the run


# -- compute_metrics against hand computation ------------------------------------------


def test_compute_metrics_by_hand():
    t = np.linspace(0.0, 10.0, 11)  # 1 s samples
    err = np.array([1.0, 0.5, 0.3, 0.03, 0.01, 0.021, 0.005, 0.004, 0.003, 0.002, 0.001])
    u = np.column_stack([np.arange(11.0), -2 * np.arange(11.0)])
    V = np.array([5.0, 4.0, 4.5, 3.0, 2.0, 1.0, 1.0, 0.5, 0.4, 0.3, 0.2])
    m = _result(err=err, t=t, u=u, V=V).metrics
    assert m["final_error"] == 0.001 and m["t_final"] == 10.0
    assert m["final_error_vector"] == [0.001, 0.0]
    assert m["steady_state_error"] == 0.002  # the samples in [9, 10] s: max(0.002, 0.001)
    assert m["peak_abs_u"] == 20.0 and m["peak_abs_u_joints"] == [10.0, 20.0]
    assert m["settling_time_2pct"] == 6.0  # 0.021 at 5 s is the last sample above 2 % of e(0)
    assert m["V0"] == 5.0 and m["V_final"] == 0.2
    assert m["V_max_increase"] == 0.5  # 4.0 -> 4.5
    assert m["V_max_increase_relative"] == pytest.approx(0.5 / 5.0)
    assert m["error_unit"] == "rad"


def test_matches_continuous():
    """A digital run against the same scenario simulated as a continuous loop."""
    from manipctl.scenarios.claims import CONTINUOUS
    from manipctl.scenarios.runner import continuous_twin

    sc = load_scenario("pd-gravity")
    zoh = simulate_scenario(sc, mode="zoh", plant_scheme="implicit", t_final=2.0)
    twin = {CONTINUOUS: continuous_twin(sc, zoh)}
    rec = _claim(kind="matches_continuous", threshold=1e-3).evaluate(sc, zoh, twin)
    assert rec["passed"] and 0 < rec["value"] < 1e-3
    # the difference is real: a tighter threshold fails, and so does a held torque at 20 Hz
    assert not _passed(_claim(kind="matches_continuous", threshold=rec["value"] / 2), zoh, sc, twin)
    slow = simulate_scenario(sc, mode="zoh", rate_hz=20, dt_out=0.05, t_final=2.0)
    if slow.status == "ok":
        slow_twin = {CONTINUOUS: continuous_twin(sc, slow)}
        assert not _passed(_claim(kind="matches_continuous", threshold=1e-3), slow, sc, slow_twin)
    # the claim runs nothing itself: without the continuous loop it is not passed
    rec = _claim(kind="matches_continuous", threshold=1e-3).evaluate(sc, zoh, {})
    assert rec["passed"] is False and "not run" in rec["note"]


def _pose_result(mm, deg, t=T):
    """A run whose pose error is mm (m x 1e3) along x and deg about z, per sample."""
    res = _result(t=t)
    err = np.zeros((t.size, 6))
    err[:, 0], err[:, 5] = np.asarray(mm) * 1e-3, np.radians(deg)
    res.extra["pose_error"] = err
    return res


def test_pose_error_window_max_and_rms():
    res = _pose_result(mm=2.0 * E, deg=0.5 * E)  # 2 mm and 0.5 deg at t = 0, decaying as exp(-t)
    w = (T >= 2) & (T <= 4)
    mx = (2.0 * E[w].max(), 0.5 * E[w].max())
    rms = (2.0 * np.sqrt(np.mean(E[w] ** 2)), 0.5 * np.sqrt(np.mean(E[w] ** 2)))
    for stat, (a, b) in (("max", mx), ("rms", rms)):
        ok = _claim(kind="pose_error_window", window=[2, 4], statistic=stat, position_mm=1.01 * a,
                    orientation_deg=1.01 * b)  # fmt: skip
        rec = ok.evaluate(_Sc, res, {})
        assert rec["passed"] and rec["value"] == pytest.approx([a, b], rel=1e-12)
        for pos, ori in ((0.99 * a, 1.01 * b), (1.01 * a, 0.99 * b)):  # either bound alone fails it
            bad = _claim(kind="pose_error_window", window=[2, 4], statistic=stat, position_mm=pos, orientation_deg=ori)
            assert not _passed(bad, res)
    no_pose = _claim(kind="pose_error_window", window=[2, 4], position_mm=1.0, orientation_deg=1.0)
    assert not _passed(no_pose, _result())  # not a pose law: undecided, not passed
    late = _claim(kind="pose_error_window", window=[2, 12], position_mm=1.0, orientation_deg=1.0)
    assert not _passed(late, res)


def test_torque_within_limits():
    from manipctl.robots.urdf import UrdfRobot

    class Arm:
        plant = UrdfRobot.two_link()  # effort limits from its URDF

    limits = Arm.plant.effort_limits()
    u = np.zeros((T.size, 2))
    u[50] = 0.5 * limits
    u[60, 1] = -0.9 * limits[1]
    rec = _claim(kind="torque_within_limits").evaluate(Arm, _result(u=u), {})
    assert rec["passed"] and rec["value"] == pytest.approx(0.9)
    assert not _passed(_claim(kind="torque_within_limits", factor=0.8), _result(u=u), Arm)
    u[70, 0] = np.nan  # a non-finite torque never passes
    assert not _passed(_claim(kind="torque_within_limits"), _result(u=u), Arm)

    class NoLimits:
        plant = SC.plant  # the chapter's arm states none

    assert not _passed(_claim(kind="torque_within_limits"), _result(), NoLimits)


def test_metric():
    res = _result(metrics={"sigma_min_min": 2e-4, "pose_outcome": "converged"})
    assert _passed(_claim(kind="metric", metric="sigma_min_min", threshold=1e-3), res)
    assert not _passed(_claim(kind="metric", metric="sigma_min_min", threshold=1e-4), res)
    assert _passed(_claim(kind="metric", metric="sigma_min_min", relation=">", threshold=1e-4), res)
    assert not _passed(_claim(kind="metric", metric="sigma_min_min", relation=">", threshold=1e-3), res)
    rec = _claim(kind="metric", metric="pose_outcome", threshold=1.0).evaluate(_Sc, res, {})
    assert rec["passed"] is False and "no number 'pose_outcome'" in rec["note"]  # not a number
    assert not _passed(_claim(kind="metric", metric="nothing", threshold=1.0), res)
    diverged = _result(status="diverged", metrics={"sigma_min_min": 0.0})
    assert not _passed(_claim(kind="metric", metric="sigma_min_min", threshold=1e-3), diverged)
