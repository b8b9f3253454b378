"""What a run is made of, before it runs: the checked initial state, the model kernels
the loop and the law call (only those are compiled), the integrator of each mode, and
the :class:`~manipctl.simulate.integrators.Loop` of a plant, a law and a reference; shared by
``simulate``, ``simulate_batch`` and the MuJoCo loop."""

from __future__ import annotations

import math

import numpy as np

from .. import kernel_types as kt
from ..control.base import Controller
from ..errors import InputError, number, numbers
from ..references import Reference
from ..robots.base import KernelRobot, same_model
from . import integrators as ig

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
    :func:`manipctl.simulate.batch.simulate_batch` (each member): the three pieces and their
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
