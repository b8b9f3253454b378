"""Run scenarios: build the plant, controller and reference, simulate, check claims."""

from __future__ import annotations

import threading

import numpy as np

from ..simulate import integrator_for, run_kernels, simulate
from ..simulate.results import SimResult
from . import (
    PICKUP_MODES,
    SIM_KEYS,
    Scenario,
    ScenarioError,
    load_scenario,
    parse_sim,
    pickup_mode_error,
)
from .claims import CONTINUOUS, Versus

OVERRIDABLE = tuple(sorted(SIM_KEYS))  # every [simulation] key can be overridden


def _settings(scenario: Scenario, overrides: dict) -> dict:
    for k in overrides:
        if k not in OVERRIDABLE:
            raise ScenarioError(
                f"{k}: not an overridable setting; expected one of {', '.join(OVERRIDABLE)}"
            )
    settings = dict(scenario.sim)
    settings.update(
        parse_sim({k: v for k, v in overrides.items() if v is not None}, prefix="override")
    )
    return settings


PLANTS = ("builtin", "urdf", "mujoco")


def simulate_scenario(
    scenario: Scenario, plant: str = "builtin", progress=None, **overrides
) -> SimResult:
    """Simulate a loaded scenario (no claims). Overrides: simulation settings.
    ``progress``: called with the fraction simulated (see :func:`simulate`).

    ``plant``: "builtin" (the scenario's), "urdf" (the chapter's arm from its
    URDF, :class:`~manipctl.robots.urdf.UrdfRobot`) or "mujoco" (MuJoCo with the
    shipped MJCF, or a URDF arm's own URDF as MuJoCo reads it; a digital controller
    at ``rate_hz``); "urdf" needs the scenario's plant to be Table 1's arm, and
    neither takes a sensor.
    """
    settings = _settings(scenario, overrides)
    controller = scenario.controller()
    if plant not in PLANTS:
        raise ScenarioError(f"plant: expected one of {', '.join(PLANTS)}, got {plant!r}")
    if plant != "builtin":
        from ..robots.two_link import TwoLinkArm
        from ..robots.urdf import UrdfRobot

        urdf_arm = isinstance(scenario.plant, UrdfRobot) and "source" in scenario.plant.info
        if scenario.sensor is not None or not (
            scenario.plant == TwoLinkArm() or (plant == "mujoco" and urdf_arm)
        ):
            raise ScenarioError(
                f"plant: --plant {plant} runs the chapter's arm (Table 1, no sensor)"
                + (" or, for mujoco, an arm from a URDF" if plant == "mujoco" else "")
                + f"; {scenario.name} has another plant"
            )
    if plant != "builtin" and scenario.pickup is not None:
        raise ScenarioError(f"plant: --plant {plant} does not pick up a payload mid-run; {scenario.name} "
                            "has [plant.pickup]")  # fmt: skip
    if plant != "builtin" and (scenario.disturbance is not None or scenario.push is not None):
        raise ScenarioError(f"plant: --plant {plant} applies no disturbance; {scenario.name} has "
                            "[[plant.disturbance]] (it runs on the arm in MuJoCo already)")  # fmt: skip
    if plant == "urdf":
        scenario = _with_plant(scenario, UrdfRobot.two_link())
    if plant == "mujoco":
        from ..simulate.mujoco_plant import MujocoPlant, simulate_mujoco

        # the chapter's arm from its MJCF; any other URDF arm as MuJoCo reads its URDF
        if urdf_arm:  # its URDF copy for MuJoCo is read once, then gone
            mp = MujocoPlant.from_urdf_robot(scenario.plant)
        else:
            mp = MujocoPlant.two_link()
        allowed = {"t_final", "dt_out", "rate_hz", "bound"}
        ignored = sorted(k for k, v in overrides.items() if v is not None and k not in allowed)
        if ignored:  # asked for, and MuJoCo would run without it
            raise ScenarioError(f"{ignored[0]}: --plant mujoco runs a digital controller against MuJoCo's "
                                f"own integrator and takes no {ignored[0]}; expected one of "
                                f"{', '.join(sorted(allowed))}")  # fmt: skip
        kw = {k: v for k, v in settings.items() if k in allowed}
        res = simulate_mujoco(
            mp, controller, scenario.reference, q0=scenario.q0, dq0=scenario.dq0,
            name=scenario.name, progress=progress, **kw,
        )  # fmt: skip
        return _annotate(res, scenario, controller)
    if scenario.pickup is not None:
        return _annotate(_with_pickup(scenario, controller, settings, progress), scenario, controller)
    if scenario.disturbance is not None or scenario.push is not None:
        return _annotate(_with_disturbance(scenario, controller, settings, progress), scenario, controller)
    res = simulate(  # simulate checks its inputs (InputError) before it runs
        scenario.plant,
        controller,
        scenario.reference,
        q0=scenario.q0,
        dq0=scenario.dq0,
        name=scenario.name,
        sensor=scenario.sensor,
        progress=progress,
        **settings,
    )
    return _annotate(res, scenario, controller)


def _with_disturbance(scenario: Scenario, controller, settings: dict, progress) -> SimResult:
    """A run with external torque pulses or pushes: the hardware loop (manipctl.hardware)
    on the arm in MuJoCo, free-running at ``rate_hz``, their torque added to the applied
    one; the momentum observer's estimate is ``extra["tau_ext_hat"]`` (and the wrench it
    means at the tip, ``extra["wrench_hat"]``), the true torque ``extra["tau_ext"]`` and
    the pushes' force ``extra["push_force"]``."""
    from ..hardware import SimulatedArm, run_on_arm
    from . import disturbance_torque, push_force

    if scenario.sensor is not None:
        raise ScenarioError("plant.disturbance: not with a [sensor]")
    push = disturbance_torque(scenario.disturbance, scenario.plant.n, scenario.push, scenario.plant)
    arm = SimulatedArm(scenario.plant, q0=scenario.q0, rate_hz=settings.get("rate_hz") or 1000.0,
                       pace=False, disturbance=push)  # fmt: skip
    res = run_on_arm(arm, controller, scenario.reference, duration=float(settings["t_final"]),
                     model=scenario.plant, blend=0.0, name=scenario.name, progress=progress)  # fmt: skip
    res.extra["tau_ext"] = np.array([push(t, q) for t, q in zip(res.t, res.q, strict=True)])
    if scenario.push is not None:
        res.extra["push_force"] = np.array([push_force(scenario.push, t) for t in res.t])
    return res


def _with_pickup(scenario: Scenario, controller, settings: dict, progress) -> SimResult:
    """A run in two segments: the plant up to the pickup time, then the plant carrying
    the payload, from the state reached (q, dq and the law's z: one continuous run of
    the law), the reference's clock going on. The joined result keeps every sample
    (the pickup instant once, from the second segment: its V has the new truth) and
    says where the second segment starts (``info["segment_starts"]``)."""
    from ..simulate.results import compute_metrics

    t_p, after = scenario.pickup
    if settings.get("mode", "adaptive") not in PICKUP_MODES:  # (an override: the file's was checked)
        raise ScenarioError(pickup_mode_error(settings.get("mode")))
    if float(settings["t_final"]) <= t_p:  # a shortened run ends before the pickup
        return simulate(scenario.plant, controller, scenario.reference, q0=scenario.q0, dq0=scenario.dq0,
                        name=scenario.name, progress=progress, **settings)  # fmt: skip
    settings = dict(settings)
    t_final = float(settings.pop("t_final"))
    dt = float(settings.get("dt_out", 0.01))
    if abs(round(t_p / dt) * dt - t_p) > 1e-9 * max(1.0, t_p):
        raise ScenarioError(f"plant.pickup.time: expected a multiple of dt_out = {dt:g} s, got {t_p:g}")
    def part(start, length):  # the progress of a segment as a fraction of the whole run
        return None if progress is None else (lambda f: progress((start + f * length) / t_final))

    first = simulate(scenario.plant, controller, scenario.reference, q0=scenario.q0, dq0=scenario.dq0,
                     t_final=t_p, name=scenario.name, progress=part(0.0, t_p), **settings)  # fmt: skip
    if first.status != "ok":
        first.message += f" (before the pickup at {t_p:g} s)"
        return first
    z = np.concatenate([first.states[name][-1] for name, _ in controller.state_names]) if controller.nz else None
    second = simulate(after, controller, scenario.reference.shifted(t_p), q0=first.q[-1], dq0=first.dq[-1],
                      z0=z, t_final=t_final - t_p, name=scenario.name, progress=part(t_p, t_final - t_p),
                      **settings)  # fmt: skip

    def join(a, b):
        return None if a is None else np.concatenate([a[:-1], b])

    res = SimResult(
        t=np.concatenate([first.t[:-1], second.t + t_p]), q=join(first.q, second.q), dq=join(first.dq, second.dq),
        u=join(first.u, second.u), x=join(first.x, second.x), dx=join(first.dx, second.dx),
        pos_d=join(first.pos_d, second.pos_d), vel_d=join(first.vel_d, second.vel_d),
        acc_d=join(first.acc_d, second.acc_d), space=first.space,
        states={k: join(v, second.states[k]) for k, v in first.states.items()},
        dz=join(first.dz, second.dz), V=join(first.V, second.V), status=second.status,
        message=second.message.replace(f"{t_final - t_p:g} s", f"{t_final:g} s")
        + f" (a payload of {after.info['payload']['mass']:g} kg picked up at {t_p:g} s)",
        info=dict(second.info, t_final=t_final, segment_starts=[len(first.t) - 1],
                  pickup={"time": t_p, **after.info["payload"]}),
        name=scenario.name, extra={k: join(v, second.extra[k]) for k, v in first.extra.items()},
        plant=after,
    )  # fmt: skip
    res.metrics = compute_metrics(res)
    res.metrics.update(controller.metrics(res, after))
    if res.V is not None:
        res.metrics["lyapunov_valid"] = controller.lyapunov_valid(after)
    return res


def scenario_kernels(scenario: Scenario, **overrides) -> tuple[list, list]:
    """The compiled kernels a run of ``scenario`` calls, as ``simulate.run_kernels``
    groups them (``kernel_types.prepare`` compiles many scenarios' at once)."""
    settings = _settings(scenario, overrides)
    mode, scheme = settings.get("mode", "adaptive"), settings.get("plant_scheme", "rk4")
    integrator = integrator_for(mode, scenario.sensor is not None, scheme)
    return run_kernels(scenario.plant, scenario.controller(), scenario.reference, integrator, scheme)


def prepare_scenarios(scenarios, **overrides) -> None:
    """Compile (or load) every kernel that runs of ``scenarios`` call, at once, on two
    cores where numba would compile (``kernel_types.prepare``)."""
    from .. import kernel_types as kt

    groups = [scenario_kernels(sc, **overrides) for sc in scenarios]
    kt.prepare([k for g in groups for k in g[0]], [k for g in groups for k in g[1]])


def _with_plant(scenario: Scenario, plant) -> Scenario:
    import dataclasses

    return dataclasses.replace(scenario, plant=plant)


def _warnings(scenario: Scenario, controller) -> list[str]:
    """What a user should know before trusting the run (shown by the CLI, kept in
    metrics.json)."""
    out = list(scenario.notices)
    plant = scenario.plant if scenario.pickup is None else scenario.pickup[1]  # what there is to learn
    truth = controller.lyapunov_truth(plant) if controller.nz else None
    if truth is not None and np.size(truth) == controller.nz and np.allclose(
        controller.z0, truth, rtol=1e-12, atol=0
    ):
        names = ", ".join(name for name, _ in controller.state_names)
        out.append(
            f"the initial estimate ({names}) equals the plant's true parameters, so adaptation "
            "has nothing to learn: the default estimate is the controller model's parameters; "
            "give a [model] section or an initial estimate (theta_hat0, phi_hat0, ...)"
        )
    return out


def _annotate(res: SimResult, scenario: Scenario, controller) -> SimResult:
    res.info.update(
        scenario=scenario.name,
        source=scenario.source,
        law=controller.describe(),
        plant=res.info.get("plant") or scenario.plant.as_dict(),
        model=scenario.model.as_dict(),
        gains={k: _plain(v) for k, v in scenario.controller_args.items()},
        initial=scenario.initial or {"q0": scenario.q0.tolist()},
    )
    warnings = _warnings(scenario, controller)
    if warnings:
        res.info["warnings"] = warnings
    if scenario.random:
        res.info["random_initial_estimates"] = scenario.random
        res.metrics["seed"] = scenario.seed
    return res


def _plain(v):
    """A controller argument as JSON-friendly data (arrays, robots, bound tables)."""
    if hasattr(v, "as_dict"):
        return v.as_dict()
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (str, bool)):
        return v
    return np.asarray(v).tolist()


class _Running:
    """A cache entry while a scenario runs in another thread: ``simulated`` is set once
    the run exists (all a versus claim reads of it), ``done`` once its claims are in."""

    def __init__(self):
        self.simulated, self.done = threading.Event(), threading.Event()
        self.result: SimResult | None = None
        self.error: BaseException | None = None

    def wait(self, complete: bool) -> SimResult:
        (self.done if complete else self.simulated).wait()
        if self.error is not None:
            raise self.error
        return self.result


def run_scenario(
    name_or_path,
    *,
    _cache: dict | None = None,
    plant: str = "builtin",
    progress=None,
    **overrides,
) -> SimResult:
    """Load, simulate and check a scenario (a built-in name, a TOML path, or a
    :class:`Scenario` already loaded).

    ``overrides`` are simulation settings, e.g. ``t_final=5`` or ``mode="zoh"``.
    The result's ``metrics["claims"]`` holds name -> {passed, value, threshold}.
    Scenarios that a ``versus`` claim refers to are run too, with the same
    overrides. ``progress`` (the fraction simulated, see :func:`simulate`) follows
    the main run only. Threads may share ``_cache``: a scenario that another thread
    is running is waited for, not run twice.
    """
    return _run(name_or_path, {} if _cache is None else _cache, plant, progress, overrides, True)


def continuous_twin(scenario: Scenario, res):
    """The continuous loop a digital run ``res`` of ``scenario`` stands for: the same
    scenario with ``mode = "adaptive"`` (default tolerances, the plant by RK4 between
    samples) over the same time (what ``matches_continuous`` compares with)."""
    return simulate_scenario(scenario, mode="adaptive", plant_scheme="rk4", t_final=float(res.t[-1]))


def _run(name_or_path, cache: dict, plant: str, progress, overrides: dict, complete: bool):
    scenario = name_or_path if isinstance(name_or_path, Scenario) else load_scenario(name_or_path)
    key = (scenario.source, plant, tuple(sorted(overrides.items())))
    mine = _Running()
    hit = cache.setdefault(key, mine)  # atomic: one thread runs each key
    if hit is not mine:
        # another thread's run: a versus claim needs only its simulation (so two
        # scenarios that name each other in versus claims cannot wait on each other)
        return hit.wait(complete) if isinstance(hit, _Running) else hit
    try:
        res = simulate_scenario(scenario, plant=plant, progress=progress, **overrides)
        mine.result = res
        mine.simulated.set()
        others = {}
        for claim in scenario.claims:
            if isinstance(claim, Versus) and claim.other not in others:
                others[claim.other] = _run(_sibling(scenario, claim.other), cache, plant, None,
                                           overrides, False)  # fmt: skip
            if claim.needs_continuous and CONTINUOUS not in others and res.status == "ok":
                others[CONTINUOUS] = continuous_twin(scenario, res)
        res.metrics["claims"] = {c.label: c.record(scenario, res, others) for c in scenario.claims}
        # a claim the run was too short to decide (passed None) neither holds nor fails
        res.metrics["all_claims_passed"] = all(
            c["passed"] is not False for c in res.metrics["claims"].values()
        )
        res.metrics["claims_not_evaluated"] = sum(
            c["passed"] is None for c in res.metrics["claims"].values()
        )
    except BaseException as exc:  # in the run or its claims: waiters see it, no entry stays
        del cache[key]
        mine.error = exc
        mine.simulated.set()
        mine.done.set()
        raise
    cache[key] = res
    mine.done.set()
    return res


def _sibling(scenario: Scenario, other: str):
    """Resolve a scenario named in a claim: a file beside this one, else a built-in."""
    from pathlib import Path

    if scenario.source:
        p = Path(scenario.source).with_name(f"{other}.toml")
        if p.is_file():
            return p
    return other
