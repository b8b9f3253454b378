"""The closed loop: a plant, a controller and a reference, integrated as one ODE.

``simulate`` checks its inputs, hands the compiled kernels to one of the
integrators of :mod:`manipctl.integrators`, and returns a :class:`SimResult`. It
never raises on a diverging run: the result carries ``status`` and keeps every
sample computed before the state stopped being finite or left its bound.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import os
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np

from . import integrators as ig
from . import kernel_types as kt
from .control.base import Controller, law_label
from .errors import InputError, LawError, number, numbers
from .references import Reference
from .results import SimResult, compute_metrics
from .robots.base import KernelRobot, same_model
from .sensors import Sensor, filter_start

MODES = ig.MODES
PLANT_SCHEMES = ig.PLANT_SCHEMES


def _state(name, value, n):
    return np.ascontiguousarray(numbers(name, value, n))


def recorded_floats(plant, controller) -> int:
    """float64 per recorded sample of one run: t, y, u, x, dx, the reference, dz and
    V, twice (the integrator's arrays and the SimResult's copies)."""
    n, m, nz = plant.n, plant.m, controller.nz
    return 2 * (2 + 2 * n + nz + n + 2 * m + 3 * controller.reference_size() + nz)


def loop_slots(controller, plant_scheme: str = "rk4") -> tuple[frozenset, frozenset]:
    """(the plant's, the controller model's) model-kernel slots a run calls: the
    loop's and V's on the plant (and the implicit plant scheme's inertia and damping),
    the law's on its model (``Controller.kernel_slots``)."""
    plant_slots, model_slots = controller.kernel_slots()
    if plant_scheme in ("implicit", "semi-implicit"):
        plant_slots = plant_slots | ig.IMPLICIT_SLOTS
    return ig.PLANT_SLOTS | plant_slots, model_slots


def loop_models(plant, controller, plant_scheme: str = "rk4") -> tuple:
    """(the plant's, the controller model's) kernel tuples as pointers, with the slots
    of :func:`loop_slots` (stand-ins in the others)."""
    plant_slots, model_slots = loop_slots(controller, plant_scheme)
    return (
        kt.model_pointers(plant.kernels, plant_slots),
        kt.model_pointers(controller.model.kernels, model_slots),
    )


def integrator_for(mode: str, sensor: bool, plant_scheme: str = "rk4"):
    """The compiled loop of a mode ("adaptive", "rk4", "zoh"; zoh with a sensor, zoh
    with a plant scheme other than RK4)."""
    if mode == "adaptive":
        return ig.integrate_adaptive
    if mode in ("stiff", "auto"):
        return ig.integrate_stiff
    if mode == "zoh" and plant_scheme != "rk4":
        return ig.integrate_zoh_scheme_sensor if sensor else ig.integrate_zoh_scheme
    if sensor:
        return ig.integrate_zoh_sensor
    return ig.integrate_rk4 if mode == "rk4" else ig.integrate_zoh


def run_kernels(plant, controller, reference, integrator, plant_scheme: str = "rk4") -> tuple[list, list]:
    """Every compiled kernel one run calls, in two groups that share no compiled
    helpers (``kernel_types.prepare`` compiles them on two cores): the model kernels
    of the slots used (the stand-ins of the others) and the reference; the integrator,
    the output pass, the law and V."""
    plant_slots, model_slots = loop_slots(controller, plant_scheme)
    has_V = controller.lyapunov_kernel is not None
    robot = [
        *kt.slot_kernels(plant.kernels, plant_slots),
        *kt.slot_kernels(controller.model.kernels, model_slots),
        reference.kernel,
    ]
    loop = [
        integrator,
        ig.evaluate_outputs,
        controller.law_kernel,
        controller.lyapunov_kernel if has_V else ig.no_lyapunov,
    ]
    return robot, loop


def loop_pieces(plant, controller, reference, plant_scheme: str = "rk4", plant_data=None) -> ig.Loop:
    """The closed-loop bundle every compiled loop takes: the plant's and the
    controller's model kernels with their parameters, the law with its gains, the
    reference with its parameters, and n. ``plant_data``: the plant's data in place
    of its own (``implicit_damping_data`` for the euler scheme)."""
    f = np.ascontiguousarray  # the types ig.LOOP declares
    plant_model, ctrl_model = loop_models(plant, controller, plant_scheme)
    pp = plant.kernel_params() if plant_data is None else plant_data  # private copies: the kernels' scratch lives there
    # the law's model the plant itself (its kernels and numbers): one data for both, so
    # the plant's step reuses the kinematics the law computed at the same q (the chain's
    # cache, keyed by q) instead of computing them again, about 0.2 us an evaluation on
    # the Panda; the same numbers, since the two models are the same numbers
    mp = pp if plant_data is None and same_model(plant, controller.model) else controller.model.kernel_params()
    return ig.Loop(
        plant_model,
        pp,
        ctrl_model,
        mp,
        kt.pointer(controller.law_kernel, kt.LAW_SIG),
        f(controller.gains, float),
        kt.pointer(reference.kernel, kt.REFERENCE_SIG),
        f(reference.params, float),
        int(plant.n),
    )


def check_run(plant, controller, reference, *, mode="adaptive", t_final, dt_out=0.01, rtol=1e-10,
              atol=1e-10, h_max=None, max_steps=20_000_000, bound=1e6, substeps=1,
              plant_scheme="rk4") -> dict:
    """The checks of one closed loop before it runs, shared by :func:`simulate` and
    :func:`manipctl.batch.simulate_batch` (each member): the three pieces and their
    sizes, the mode, and every setting as a number of the right kind. Returns the
    settings as floats (``h_max`` None or a float); an InputError names the field."""
    if not isinstance(plant, KernelRobot):
        raise InputError(f"plant: expected a Robot, got {type(plant).__name__}")
    if not isinstance(controller, Controller):
        raise InputError(f"controller: expected a Controller, got {type(controller).__name__}")
    if not isinstance(reference, Reference):
        raise InputError(f"reference: expected a Reference, got {type(reference).__name__}")
    if not (plant.compiled and controller.model.compiled):
        raise InputError("plant: the compiled simulator needs robots with compiled kernels")
    n = plant.n
    if controller.model.n != n:
        raise InputError(f"controller: its model has {controller.model.n} joints, the plant {n}")
    if reference.space != controller.space:
        raise InputError(
            f"reference: a {reference.space}-space reference for a {controller.space}-space law"
        )
    k = controller.reference_size()
    if reference.k != k:
        raise InputError(f"reference: expected {k} coordinates, got {reference.k}")
    if mode not in MODES:
        raise InputError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    if plant_scheme not in PLANT_SCHEMES:
        raise InputError(f"plant_scheme: expected one of {', '.join(PLANT_SCHEMES)}, "
                         f"got {plant_scheme!r}")  # fmt: skip
    if plant_scheme != "rk4" and mode != "zoh":
        raise InputError(f"plant_scheme: {plant_scheme!r} is the plant between a digital "
                         f"controller's samples: it needs mode = 'zoh', got {mode!r}")  # fmt: skip
    out = {
        "t_final": number("t_final", t_final, "a positive number of seconds"),
        "dt_out": number("dt_out", dt_out, "a positive number of seconds"),
        "rtol": number("rtol", rtol, "a tolerance"),
        "atol": number("atol", atol, "a tolerance"),
        "bound": number("bound", bound, "a positive number") if bound != math.inf else bound,
        "h_max": None if h_max is None or h_max == math.inf else number("h_max", h_max, "a positive number of seconds"),
    }  # fmt: skip
    if not isinstance(max_steps, (int, np.integer)) or isinstance(max_steps, bool) or max_steps < 1:
        raise InputError(f"max_steps: expected a positive integer, got {max_steps!r}")
    if not isinstance(substeps, (int, np.integer)) or isinstance(substeps, bool) or substeps < 1:
        raise InputError(f"substeps: expected an integer >= 1, got {substeps!r}")
    if not out["t_final"] > 0:
        raise InputError(f"t_final: expected a positive number of seconds, got {out['t_final']}")
    return out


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
        :mod:`manipctl.integrators`.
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
        each joint's Kd h / M stays below about 2. See :mod:`manipctl.integrators`.
    h_max : s, largest adaptive step (default: unlimited; dense output fills the grid).
    max_steps : adaptive steps (accepted + rejected) before giving up.
    bound : the run is ``diverged`` once any ``|y_i|`` exceeds it.
    sensor : :class:`manipctl.sensors.Sensor`, optional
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
    watch = progress if progress is not None or t_grid.size < SPLIT_OUTPUTS or _cores() < 2 \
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
        raise InputError(f"sensor: expected a manipctl.sensors.Sensor, got {type(sensor).__name__}")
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
    (:mod:`manipctl.step_stability`)."""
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


def lyapunov_of(plant, controller, info: dict):
    """(whether V is evaluated, its kernel pointer, the plant's true parameters):
    V needs the law's kernel and the plant's parameters in the law's
    parameterization (else ``info`` says why it is not evaluated)."""
    has_V = controller.lyapunov_kernel is not None
    truth = controller.lyapunov_truth(plant) if has_V else np.zeros(0)
    if truth is None:  # the plant's parameters are not in the controller's parameterization
        has_V = False
        info["lyapunov"] = "not evaluated: the plant's true parameters do not match the law's"
        truth = np.zeros(0)
    lyap = kt.pointer(controller.lyapunov_kernel if has_V else ig.no_lyapunov, kt.LYAPUNOV_SIG)
    return has_V, lyap, np.ascontiguousarray(truth, dtype=float)


def output_arrays(plant, controller, count: int, batch: tuple = ()) -> tuple:
    """The arrays the output pass fills (``batch`` prepends member axes): U (n),
    X and DX (m), the reference (3 k), dz (nz) and V, ``count`` samples each."""
    e = np.empty
    lead = (*batch, count)
    k3 = 3 * controller.reference_size()
    return (e((*lead, plant.n)), e((*lead, plant.m)), e((*lead, plant.m)), e((*lead, k3)),
            e((*lead, controller.nz)), e(lead))  # fmt: skip


#: the fewest samples whose output pass runs in two halves at once, or alongside the
#: integration (below, one thread: handing work to another costs about 0.05 ms)
SPLIT_OUTPUTS = 200
#: the fewest samples the output pass alongside an integration takes in one call
#: while the run goes (a call from Python costs some 70 us; 128 samples of the
#: two-link arm's pass some 55)
OUTPUT_CHUNK = 128
#: (pid, the one worker thread of the output pass), made on first use in each process
#: (a forked child inherits the pool but not its thread)
_OUTPUT_POOL: list = []


def _pool():
    """This process's one worker thread (a ThreadPoolExecutor)."""
    if not _OUTPUT_POOL or _OUTPUT_POOL[0][0] != os.getpid():
        _OUTPUT_POOL[:] = [(os.getpid(), cf.ThreadPoolExecutor(1, thread_name_prefix="manipctl-outputs"))]
    return _OUTPUT_POOL[0][1]


def _split_outputs(outputs_of, count: int, start: int = 0) -> None:
    """``outputs_of(a, b)`` over samples [start, count): on two cores, the second half
    on a worker thread while this one computes the first (the pass releases the GIL;
    each sample depends on its own state alone, so the numbers are those of one pass)."""
    half = (start + count) // 2
    if count - start < SPLIT_OUTPUTS or _cores() < 2:
        outputs_of(start, count)
        return
    second = _pool().submit(outputs_of, half, count)
    try:
        outputs_of(start, half)
    finally:
        second.result()


class _OutputPass:
    """The output pass of :func:`record` made alongside the integration: this thread
    integrates (the integrator releases the GIL) while the worker thread computes
    the outputs of the samples written so far, some ``OUTPUT_CHUNK`` or more at a
    time (``integrators.ready_samples``: every integrator writes a sample's row,
    then its time); once the run ends, the two share what is left. Each sample's
    outputs come from its own state alone, so the numbers are those of the pass
    after the run; it only overlaps the two. The worker is one per process: where
    several threads simulate at once, a follower that starts after its run has
    ended finds nothing left (this thread took it) and returns."""

    def __init__(self, plant, controller, reference, T, Y, info):
        self.plant, self.controller, self.reference, self.T, self.Y = plant, controller, reference, T, Y
        self.has_V, self.lyap, self.truth = lyapunov_of(plant, controller, info)
        self.arrays = output_arrays(plant, controller, T.shape[0])
        self.done = 0  # samples [0, done) claimed by one thread or the other
        self._lock = threading.Condition()
        self._limit = None  # once the run ended: how far the follower may still claim
        self._started = self._exited = self._busy = False
        self._ended = threading.Event()
        self._error: BaseException | None = None  # what stopped the follower, if anything

    def _pieces(self):
        """A loop and a workspace of the pass's own (the kernels keep their scratch there)."""
        c = self.controller
        ws = ig.workspace(self.plant.n, self.plant.m, 3 * c.reference_size(), self.Y.shape[1], c.work_size)
        return loop_pieces(self.plant, c, self.reference), ws

    def _compute(self, a, b, pieces=None):
        L, W = pieces or self._pieces()
        ig.evaluate_outputs(L, W, self.lyap, self.truth, self.T[a:b], self.Y[a:b], b - a,
                            *(x[a:b] for x in self.arrays))  # fmt: skip

    def _follow(self):
        """The worker's part: chunks of the samples written, while the run goes, then
        up to the limit this thread set when it ended."""
        pieces = None
        with self._lock:
            self._started = True
        try:
            while True:
                with self._lock:
                    ready = ig.ready_samples(self.T, self.done)
                    if self._limit is not None:
                        ready = min(ready, self._limit)
                    take = ready - self.done >= (1 if self._limit is not None else OUTPUT_CHUNK)
                    if take:
                        a, b = self.done, ready
                        self.done, self._busy = ready, True
                    elif self._limit is not None:
                        return
                if not take:
                    self._ended.wait(2e-4)
                    continue
                pieces = pieces or self._pieces()
                self._compute(a, b, pieces)
                with self._lock:
                    self._busy = False
                    self._lock.notify_all()
        except BaseException as e:  # handed to the calling thread (alongside)
            self._error = e
        finally:
            with self._lock:
                self._exited = True
                self._busy = False
                self._lock.notify_all()

    def alongside(self, fn, args):
        """``fn(*args)`` on this thread, the worker computing outputs meanwhile."""
        _pool().submit(self._follow)  # it returns at once if this thread took everything
        try:
            result = fn(*args)
        finally:
            with self._lock:  # what is left: half to the follower if it runs, else all here
                end = ig.ready_samples(self.T, self.done)
                start = self.done
                mid = (start + end) // 2 if self._started and not self._exited and \
                    end - start >= SPLIT_OUTPUTS else start  # fmt: skip
                self._limit = mid
                if mid == start:
                    self.done = end
            self._ended.set()
            if end > mid:
                self._compute(mid, end)
            with self._lock:  # the follower's last chunk, if it has one
                while self._started and not self._exited and (self.done < mid or self._busy):
                    self._lock.wait()
                self.done = end
        if self._error is not None:  # an error in the pass (none by design) is the run's
            raise self._error
        return result

    def outputs(self, count: int) -> tuple:
        """(has_V, U, X, DX, REF, DZ, V) of samples [0, count), as :func:`record` takes
        them: those not computed alongside a run (all of them, for :func:`record`'s
        own pass) now, in two halves at once (:func:`_split_outputs`)."""
        if self.done < count:
            _split_outputs(self._compute, count, self.done)
            self.done = count
        return (self.has_V, *(x[:count] for x in self.arrays))


def _cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def record(
    plant, controller, reference, T, Y, status_name, info, name, bound, U_applied=None,
    extra=None, outputs=None,
) -> SimResult:  # fmt: skip
    """The SimResult of recorded states: one compiled pass recomputes the reference,
    the true measurement, u, dz and V (with the true ``plant``) at every sample.
    ``U_applied`` replaces u where the applied torque differs (a sensor).
    ``outputs``: (has_V, U, X, DX, REF, DZ, V) already computed by that pass (a
    batch runs it for all its members at once)."""
    n = plant.n
    k = controller.reference_size()
    count = T.shape[0]
    if outputs is None:  # the pass after the run: nothing of it made alongside
        outputs = _OutputPass(plant, controller, reference, T, Y, info).outputs(count)
    has_V, *arrays = outputs
    U, X, DX, REF, DZ, V = arrays
    if not has_V:
        V = None
    if U_applied is not None:
        U = U_applied
    message = _message(status_name, T, info, bound)
    res = SimResult(
        t=T,
        q=Y[:, :n],
        dq=Y[:, n : 2 * n],
        u=U,
        x=X,
        dx=DX,
        pos_d=REF[:, :k],
        vel_d=REF[:, k : 2 * k],
        acc_d=REF[:, 2 * k :],
        space=controller.space,
        states=controller.split_state(Y[:, 2 * n :]),
        dz=DZ,
        V=V,
        status=status_name,
        message=message,
        info=info,
        name=name,
        extra=extra or {},
        plant=plant,
    )
    res.extra.update(controller.records(res, plant))
    res.metrics = compute_metrics(res)
    res.metrics.update(controller.metrics(res, plant))
    if V is not None:
        res.metrics["lyapunov_valid"] = controller.lyapunov_valid(plant)
    return res


def _message(status: str, T: np.ndarray, info: dict, bound: float) -> str:
    t_last = float(T[-1])
    if status == "ok":
        return f"completed {info['t_final']:g} s"
    if status == "diverged":
        return (
            f"diverged at t = {t_last:.6g} s: the state stopped being finite or exceeded "
            f"|y| <= {bound:g}; the trajectory up to that time is kept"
        )
    if status == "singular":
        return (
            f"stopped at t = {t_last:.6g} s: the estimated Jacobian became singular "
            "(a pivot of its solve fell below 1e-9 of its largest entry); the trajectory "
            "up to that time is kept"
        )
    if status == "max_steps":
        return (
            f"stopped at t = {t_last:.6g} s after {info.get('n_steps', 0)} accepted steps: the "
            "step budget (max_steps) ran out; the loop is very stiff or diverging"
        )
    return (
        f"stopped at t = {t_last:.6g} s: the adaptive step fell below machine precision or "
        "the closed loop's derivative stopped being finite; the solution is blowing up or "
        "the loop is singular"
    )
