"""``simulate``: the inputs checked, the compiled pieces prepared, the run by the
integrator its mode names (error-controlled or fixed-step, with a sensor or a plant
scheme), and the result: its status, a law's error raised as one line, a divergence
explained."""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .. import kernel_types as kt
from ..control.base import Controller, law_label
from ..errors import InputError, LawError
from ..references import Reference
from ..robots.base import KernelRobot
from . import integrators as ig
from . import outputs as _outputs
from .outputs import SPLIT_OUTPUTS, _OutputPass, record
from .results import SimResult
from .sensors import Sensor, filter_start
from .setup import _state, check_run, integrator_for, loop_pieces, recorded_floats, run_kernels


def simulate(
    plant: KernelRobot,
    controller: Controller,
    reference: Reference,
    *,
    q0,
    dq0=None,
    z0=None,
    t_final: float,
    mode: str = "adaptive",
    rtol: float = 1e-10,
    atol: float = 1e-10,
    dt_out: float = 0.01,
    rate_hz: float = 1000.0,
    substeps: int = 1,
    plant_scheme: str = "rk4",
    h_max: float | None = None,
    max_steps: int = 20_000_000,
    bound: float = 1e6,
    name: str = "",
    sensor: Sensor | None = None,
    progress: Callable[[float], None] | None = None,
) -> SimResult:
    """Simulate the closed loop from t = 0 to ``t_final``.

    Parameters
    ----------
    plant : Robot
        The true arm. The controller never sees it.
    controller : Controller
        The law, with its own (possibly wrong) model.
    reference : Reference
        The desired position, in the controller's space.
    q0, dq0 : (n,) rad, rad/s
        Initial joint state (dq0 defaults to zero).
    z0 : (nz,), optional
        Initial controller state; defaults to ``controller.initial_state(q0, dq0)``
        (``controller.z0`` for every law whose state does not filter measurements).
    t_final : s
    mode : "adaptive" | "rk4" | "zoh" | "stiff" | "auto"
        ``adaptive``: Dormand-Prince 5(4), the accurate default. ``rk4``: fixed-step
        RK4 at ``rate_hz``, the law at every stage. ``zoh``: a digital controller at
        ``rate_hz``, sample-and-hold. ``stiff``: the Rosenbrock method Rodas5P
        (order 5, L-stable, linearly implicit, a forward-difference Jacobian every
        step), for loops whose fast poles make explicit steps tiny; an adaptive law
        whose many parameters stay out of the Jacobian takes ROS34PW2 steps (order
        3 with any Jacobian) while their coupling is not small. ``auto``:
        Dormand-Prince that switches to the stiff method where its steps are limited
        by stability and back (as LSODA); ``info`` counts the stiff steps (of them
        ``rodas5p_steps`` Rodas5P's), Jacobians and switches. See
        :mod:`manipctl.simulate.integrators`.
    rtol, atol : adaptive error tolerances (on rad, rad/s and z).
    dt_out : s, the sample period of the recorded trajectory. In the fixed-step
        modes it must be a whole number of controller periods.
    substeps : the plant's steps per sample in ``zoh`` mode (RK4 or ROS2 steps; the
        adaptive scheme's first step is the period over ``substeps``).
    plant_scheme : "rk4" | "adaptive" | "implicit" | "semi-implicit" | "euler"
        How ``zoh`` integrates the plant between two samples. ``rk4``: ``substeps``
        RK4 steps with u held (the default; a digital controller as it is).
        ``adaptive``: u held, Dormand-Prince 5(4) steps with error control (``rtol``,
        ``atol``) inside each period. ``implicit``: the law's linearization at the
        sample drives the plant within the period (u = u_k + du/dq (q - q_k) + du/ddq
        (dq - dq_k), by forward differences: its stiffness and damping act on the
        state as Drake's implicit PD gains do), with ``substeps`` linearly implicit
        ROS2 steps whose W matrix holds the plant's inertia and joint damping: L-stable
        on the loop's linearization, so stable where the continuous loop is at any
        rate the linearization holds over. ``semi-implicit``: the same with
        one linearly implicit Euler step per sub-step (first order, the cheapest: one
        plant evaluation). The law is linearized every ``LINEARIZE_EVERY`` periods.
        ``euler``: u held, ``substeps`` symplectic Euler steps (dq first, then q with
        the new dq), the joint damping D implicit ((M + hs D) ddq = u - bias, by
        :meth:`~manipctl.robots.base.KernelRobot.implicit_damping_data`: on a URDF
        arm; the two-link arm's closed forms take it explicitly, and ``info
        ["joint_damping"]`` says which): the step of Drake's discrete plant with an
        explicit PD. First order, one forward-dynamics evaluation a step, stable while
        each joint's Kd h / M stays below about 2. See :mod:`manipctl.simulate.integrators`.
    h_max : s, largest adaptive step (default: unlimited; dense output fills the grid).
    max_steps : adaptive steps (accepted + rejected) before giving up.
    bound : the run is ``diverged`` once any ``|y_i|`` exceeds it.
    sensor : :class:`manipctl.simulate.sensors.Sensor`, optional
        Measure x with noise, delay and a velocity estimate (``mode="zoh"`` only,
        task-space laws only; ``plant_scheme`` "rk4", "euler" or "adaptive": the
        linearized schemes linearize the law on the true state). The recorded ``u`` is then the applied torque, and
        ``extra`` holds ``x_measured`` and ``dx_measured``.
    progress : callable, optional
        Called with the fraction of ``t_final`` simulated so far (0 to 1), about ten
        times a second while the compiled loop runs (on a worker thread), and with 1
        at the end. The results are the same with or without it.

    Returns
    -------
    SimResult
    """
    checked = check_run(plant, controller, reference, mode=mode, t_final=t_final, dt_out=dt_out,
                        rtol=rtol, atol=atol, h_max=h_max, max_steps=max_steps, bound=bound,
                        substeps=substeps, plant_scheme=plant_scheme)  # fmt: skip
    t_final, dt_out, rtol, atol, h_max, bound = (checked[k] for k in
                                                 ("t_final", "dt_out", "rtol", "atol", "h_max", "bound"))  # fmt: skip
    n, m, k = plant.n, plant.m, controller.reference_size()
    q0 = _state("q0", q0, n)
    dq0 = np.zeros(n) if dq0 is None else _state("dq0", dq0, n)
    z0 = controller.initial_state(q0, dq0) if z0 is None else _state("z0", z0, controller.nz)
    controller.check_first_call(plant, reference, q0, dq0, z0)
    y0 = np.ascontiguousarray(np.concatenate([q0, dq0, z0]))
    ny = y0.size
    nref = 3 * k

    t_grid = ig.output_grid(t_final, dt_out, recorded_floats(plant, controller))
    T = np.full(t_grid.size + 1, np.nan)  # NaN: not written yet (ig.ready_samples)
    Y = np.zeros((t_grid.size + 1, ny))

    _check_sensor(sensor, mode, controller)
    if sensor is not None and plant_scheme in ("implicit", "semi-implicit"):
        raise InputError(f"plant_scheme: {plant_scheme!r} linearizes the law on the true state, which a "
                         "sensed law does not read; a sensed digital controller runs with plant_scheme = "
                         "'rk4', 'euler' or 'adaptive'")  # fmt: skip
    m_measured = m if controller.needs_measurement else 0
    info: dict = {"mode": mode, "t_final": t_final, "dt_out": dt_out}
    W = ig.workspace(n, m_measured, nref, ny, controller.work_size)
    integrator = integrator_for(mode, sensor is not None, plant_scheme)
    with kt.first_use(law_label(controller)):  # everything the run compiles, said once
        kt.prepare(*run_kernels(plant, controller, reference, integrator, plant_scheme))
    plant_data = None
    if mode == "zoh" and plant_scheme == "euler" and int(substeps) >= 1:  # the joint damping implicit
        plant_data = plant.implicit_damping_data(ig.controller_rate(rate_hz, dt_out, t_final)[0] / int(substeps))
        info["joint_damping"] = "explicit (this robot's data takes no added inertia)" if plant_data is None \
            else "implicit"  # fmt: skip
    args = (loop_pieces(plant, controller, reference, plant_scheme, plant_data), W, y0, t_grid)
    # the output pass alongside the integration, on two cores (without a progress report)
    watch = progress if progress is not None or t_grid.size < SPLIT_OUTPUTS or _outputs._cores() < 2 \
        else _OutputPass(plant, controller, reference, T, Y, info)  # fmt: skip
    if mode in ("adaptive", "stiff", "auto"):
        status, count, sensed = _run_adaptive(watch, T, Y, t_final, integrator, args, info,
                                              rtol, atol, h_max, max_steps, bound, mode)  # fmt: skip
    else:
        status, count, sensed = _run_fixed(watch, T, Y, t_final, integrator, args, info,
                                           plant, q0, dq0, rate_hz, dt_out, substeps, bound,
                                           sensor, plant_scheme, rtol, atol)  # fmt: skip
    _raise_law_error(controller)
    outputs = watch.outputs(count) if isinstance(watch, _OutputPass) else None
    return _result(plant, controller, reference, T[:count].copy(), Y[:count].copy(), status, W,
                   info, name, bound, sensor, sensed, count, outputs)  # fmt: skip


def _check_sensor(sensor, mode: str, controller) -> None:
    """A sensor is a Sensor, for a digital controller (zoh) of a law that reads x."""
    if sensor is None:
        return
    if not isinstance(sensor, Sensor):
        raise InputError(f"sensor: expected a manipctl.Sensor, got {type(sensor).__name__}")
    if mode != "zoh":
        raise InputError(f"sensor: a sensor needs mode = 'zoh' (a digital controller), got {mode!r}")
    if not controller.needs_measurement:
        raise InputError("sensor: this law does not read the task-space measurement")


def _run_adaptive(progress, T, Y, t_final, integrator, args, info, rtol, atol, h_max,
                  max_steps, bound, mode="adaptive"):  # fmt: skip
    """The error-controlled run (adaptive, stiff, auto): (status, samples written, None)."""
    hm = float(np.inf if h_max is None else h_max)
    common = (*args, float(rtol), float(atol), hm, int(max_steps), float(bound), T, Y)
    if mode == "adaptive":
        status, count, n_steps, n_rej = _watched(progress, T, t_final, integrator, *common)
    else:
        nj = ig.jacobian_columns(int(args[0].n), Y.shape[1])
        Sm, Sv = ig.stiff_scratch(Y.shape[1], nj)
        status, count, n_steps, n_rej = _watched(progress, T, t_final, integrator, *common,
                                                 mode == "auto", Sm, Sv)  # fmt: skip
        c = Sv[ig.STIFF_COUNTS].astype(int)
        info.update(stiff_steps=int(c[0]), rodas5p_steps=int(c[ig.STIFF_RODAS]), jacobians=int(c[1]),
                    switches_to_stiff=int(c[2]), switches_to_explicit=int(c[3]),
                    jacobian_columns=nj)  # fmt: skip
    info.update(rtol=rtol, atol=atol, h_max=hm, n_steps=n_steps, n_rejected=n_rej)
    return status, count, None


def _run_fixed(progress, T, Y, t_final, integrator, args, info, plant, q0, dq0, rate_hz,
               dt_out, substeps, bound, sensor, plant_scheme="rk4", rtol=1e-10, atol=1e-10):  # fmt: skip
    """The fixed-step run (rk4, zoh, zoh with a sensor): (status, samples written, the
    sensor's records (applied u, measured x, dx) or None)."""
    h, every = ig.controller_rate(rate_hz, dt_out, t_final)
    if int(substeps) < 1:
        raise InputError(f"substeps: expected an integer >= 1, got {substeps}")
    if info["mode"] == "zoh" and t_final * float(rate_hz) * int(substeps) > ig.MAX_FIXED_STEPS:
        raise InputError(f"substeps: expected at most {ig.MAX_FIXED_STEPS / (t_final * float(rate_hz)):.0f} "
                         f"here: {int(substeps)} plant steps a period at {float(rate_hz):g} Hz over {t_final:g} s "
                         f"is {t_final * float(rate_hz) * int(substeps):.3g} steps, beyond "
                         f"{ig.MAX_FIXED_STEPS:.3g} (hours of compute)")  # fmt: skip
    fixed = (*args, h, int(substeps), every, float(bound), T, Y)
    sensed, sensing = None, ()
    if sensor is not None:  # the sensor's arguments (after the scheme's, if any)
        n, m = plant.n, plant.m
        n_samples = (T.shape[0] - 2) * every + 1
        x0 = plant.fkine(q0)
        v0 = plant.jacobian(q0) @ dq0
        sensed = (np.full((T.shape[0], n), np.nan), np.full((T.shape[0], m), np.nan),
                  np.full((T.shape[0], m), np.nan))  # fmt: skip
        hist = np.ascontiguousarray(np.tile(x0, (sensor.delay + 1, 1)))
        sensing = (sensor.pack(h), sensor.noise(n_samples, m), hist, filter_start(x0, v0, h), *sensed)
        info["sensor"] = sensor.as_dict()
    if integrator in (ig.integrate_zoh_scheme, ig.integrate_zoh_scheme_sensor):
        code = ig.PLANT_SCHEMES.index(plant_scheme)  # the scheme's code (integrators.SCHEME_*)
        status, count, n_steps, n_rej = _watched(progress, T, t_final, integrator, *fixed,
                                                 code, float(rtol), float(atol),
                                                 *ig.scheme_scratch(plant.n, Y.shape[1]), *sensing)  # fmt: skip
        info.update(plant_scheme=plant_scheme, plant_steps=n_steps)
        if plant_scheme == "adaptive":
            info.update(rtol=rtol, atol=atol, plant_rejected=n_rej)
        n_steps = int(round(float(T[count - 1]) / h))  # the controller periods, as zoh's
    else:
        status, count, n_steps, n_rej = _watched(progress, T, t_final, integrator, *fixed, *sensing)
    if info["mode"] == "zoh":
        info.setdefault("plant_scheme", plant_scheme)
    info.update(rate_hz=rate_hz, substeps=int(substeps), n_steps=n_steps)
    return status, count, sensed


def _result(plant, controller, reference, T, Y, status, W, info, name, bound, sensor, sensed,
            count, outputs=None) -> SimResult:  # fmt: skip
    """The SimResult of a finished run: its status (a failed solve of Ĵ is "singular"),
    what a sensor saw and applied, and the sensor's velocity error. ``outputs``: the
    output pass already made alongside the run (:class:`_OutputPass`)."""
    status_name = ig.STATUS[status]
    flag = controller.singular_flag
    if status != ig.OK and flag is not None and W.w[flag] == 1.0:
        status_name = "singular"  # the law's solve failed: Ĵ lost rank
    U_applied, extra = None, {}
    if sensed is not None:  # what the controller saw and applied, not the ideal law
        U_rec, XM, DXM = sensed
        U_applied = U_rec[:count].copy()
        extra = {"x_measured": XM[:count].copy(), "dx_measured": DXM[:count].copy()}
    if controller.speed_note:
        info["python_law"] = controller.speed_note
    res = record(
        plant, controller, reference, T, Y, status_name, info, name, bound, U_applied, extra, outputs
    )
    _raise_law_error(controller)  # from the output pass
    if status_name == "diverged" and info["mode"] in ("zoh", "rk4"):
        _explain_divergence(res, plant, controller, reference, T, Y, info)
    if sensor is not None:
        res.metrics["sensor"] = sensor.as_dict()
        ok_rows = np.all(np.isfinite(extra["dx_measured"]), axis=1)
        dv = extra["dx_measured"][ok_rows] - res.dx[ok_rows]
        res.metrics["sensor_velocity_error_rms"] = (
            float(np.sqrt(np.mean(dv**2))) if dv.size else None
        )
    return res


def _explain_divergence(res, plant, controller, reference, T, Y, info) -> None:
    """A fixed-step run that diverged from its step's instability (the digital loop at
    its rate, the RK4 sub-steps) says so: status "unstable_step", the cause and the
    remedy in its message, the numbers in ``info["instability"]``
    (:mod:`manipctl.simulate.step_stability`)."""
    from .step_stability import diagnose

    d = diagnose(plant, controller, reference, T, Y, mode=info["mode"], rate_hz=info["rate_hz"],
                 substeps=info.get("substeps", 1), plant_scheme=info.get("plant_scheme", "rk4"))  # fmt: skip
    if d is None:
        return
    res.status = "unstable_step"
    res.message = (f"diverged at t = {float(res.t[-1]):.6g} s: {d['message']}; the trajectory "
                   "up to that time is kept")  # fmt: skip
    res.info["instability"] = {k: v for k, v in d.items() if k != "message"}


def _raise_law_error(controller) -> None:
    """Raise what a law in Python raised inside the compiled loop (which stopped
    at that call): an InputError as it is, anything else with the law's name."""
    err = controller.take_error()
    if err is None:
        return
    if isinstance(err, InputError):
        raise err
    raise law_error(controller.name, err) from err


def law_error(name: str, err: BaseException) -> LawError:
    """``law: NAME raised Type: message (file.py:line)``: where in the user's code."""
    import traceback

    # the user's frames: those outside this package's own folder (a user's law may well
    # sit under a folder named manipctl, such as a clone of this repository)
    package = Path(__file__).resolve().parent
    frames = [f for f in traceback.extract_tb(err.__traceback__)
              if not Path(f.filename).resolve().is_relative_to(package)]  # fmt: skip
    where = f" ({Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    msg = " ".join(str(err).split())
    return LawError(f"law: {name} raised {type(err).__name__}: {msg}{where}")


def _watched(progress, T, t_final, fn, *args):
    """``fn(*args)``; with ``progress``, on a worker thread (the integrators release
    the GIL) while this one reports how far T (NaN beyond the samples written) has
    got, about ten times a second; ``progress`` an :class:`_OutputPass`: while this
    one computes the outputs of the samples written."""
    if progress is None:
        return fn(*args)
    if isinstance(progress, _OutputPass):
        return progress.alongside(fn, args)
    out: dict = {}

    def work():
        try:
            out["result"] = fn(*args)
        except BaseException as e:  # handed back to the caller below
            out["error"] = e

    worker = threading.Thread(target=work, name="manipctl-simulate", daemon=True)
    worker.start()
    i = 0
    while worker.is_alive():
        worker.join(0.1)
        while i + 1 < T.shape[0] and T[i + 1] > 0.0:
            i += 1
        progress(min(float(T[i]) / t_final, 1.0))
    if "error" in out:
        raise out["error"]
    progress(1.0)
    return out["result"]
