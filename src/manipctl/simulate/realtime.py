"""A real-time step API: the same compiled law, one call per control period.

``StepController(controller, reference, rate_hz=1000)`` compiles (once, a fraction
of a second) a step kernel with the law, the controller's model and the reference
bound in. Each ``step(t, q, dq, x=None, dx=None)`` then, with nothing allocated:

1. checks the inputs (the watchdog): q and dq (and x, dx for task-space laws) must
   be present and finite, and t must advance by at most ``late_factor`` periods
   since the previous step;
2. runs one controller period, :func:`manipctl.simulate.integrators.controller_period`: the
   reference at t, the law (u and dz), and the controller's own state advanced by
   forward Euler over one period, ``z <- z + T dz`` (T = 1 / rate_hz). It is the
   same compiled function that ``simulate(mode="zoh")`` and the MuJoCo loop call;
3. clips u to the torque limits.

When the watchdog trips, the step returns the safe torque, the model's gravity
g^(q) at the last good q (clipped too), leaves z unchanged, and counts the fault;
``faults`` and ``last_fault`` report it. The returned u is a view of an internal
buffer, overwritten by the next step: copy it if you keep it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import types

from .. import kernel_types as kt
from ..control.base import Controller, law_label
from ..errors import InputError, numbers
from ..layout import Block, LawLayout, flag, scalar, start, vec
from ..references import Reference
from . import integrators as ig

OK, MISSING, NONFINITE, LATE, LAW_NONFINITE = 0, 1, 2, 3, 4
#: the watchdog's faults: an input missing, not finite or late; the law's own output
#: (u or dz) not finite
FAULTS = {MISSING: "missing", NONFINITE: "nonfinite", LATE: "late", LAW_NONFINITE: "law_nonfinite"}


#: the step kernel's settings (its "gains") and its one buffer (its "work")
STEP_LAYOUT = LawLayout(
    gains=[
        Block("needs_x", (), "flag"),  # the law reads x, dx: missing ones trip the watchdog
        Block("h"),  # s, the period
        Block("late"),  # periods after which a step is late
        Block("t_last"),  # s, the time of the last good step (NaN: none yet)
        Block("u_max", ("n",)),  # N m, the torque limits
    ],
    work=[
        Block("z", ("nz",)),
        Block("u", ("n",)),
        Block("dz", ("nz",)),
        Block("work", ("nw",)),  # the law's scratch
        Block("ref", ("nref",)),
        Block("q_good", ("n",)),  # the last good q (the safe torque is gravity there)
        Block("z_kept", ("nz",)),  # z before the step (restored when the law's output is not finite)
    ],
)
S_NEEDS_X, S_H, S_LATE, S_TLAST, S_UMAX = STEP_LAYOUT.gains_index(
    "needs_x", "h", "late", "t_last", "u_max"
)
B_Z, B_U, B_DZ, B_WORK, B_REF, B_QGOOD, B_ZKEPT = STEP_LAYOUT.work_index(
    "z", "u", "dz", "work", "ref", "q_good", "z_kept"
)

def _loop(controller: Controller, reference: Reference) -> ig.Loop:
    """The step kernel's pieces as an :class:`~manipctl.simulate.integrators.Loop`: the law
    with its gains, the controller's model kernels (the slots the law calls, and
    gravity for the safe torque) with a private copy of its parameters (the kernels
    keep scratch there), the reference with its parameters; the plant's slots are the
    model's (unused). The kernel is given their addresses (:func:`_addresses`)."""
    model = controller.model
    ctrl = kt.model_pointers(model.kernels, _step_slots(controller))
    mp = np.ascontiguousarray(model.kernel_params(), dtype=float)
    return ig.Loop(ctrl, mp, ctrl, mp, kt.pointer(controller.law_kernel, kt.LAW_SIG),
                   np.ascontiguousarray(controller.gains, dtype=float),
                   kt.pointer(reference.kernel, kt.REFERENCE_SIG),
                   np.ascontiguousarray(np.ravel(reference.params), dtype=float), int(model.n))  # fmt: skip


def _addresses(L: ig.Loop) -> np.ndarray:
    """The addresses the step kernel rebuilds its functions from: the model's
    (N_MODEL), the law's, the reference's."""
    return kt.addresses(L.ctrl, L.law, L.ref_fn)


N_MODEL = len(kt.MODEL_SIGNATURES)
_model_at, _law_at, _reference_at = (kt.functions_at(t) for t in (kt.MODEL, kt.LAW, kt.REFERENCE))


def _step_slots(controller: Controller) -> frozenset:
    return controller.kernel_slots()[1] | kt.slots("gravity")


def run_step_kernels(controller: Controller, reference: Reference) -> list:
    """The compiled kernels a step calls (``kernel_types.prepare`` loads them from the
    cache, or compiles them, before the first step): the step kernel, the law, the
    model kernels of its slots and the reference."""
    ks = kt.slot_kernels(controller.model.kernels, _step_slots(controller))
    return [step_kernel, controller.law_kernel, reference.kernel, *ks]


#: the step kernel's one argument: the pieces, each found through its header
STATE_LAYOUT = LawLayout(
    gains=[
        Block("settings", ("nl",)),  # STEP_LAYOUT's gains
        Block("buffer", ("nb",)),  # STEP_LAYOUT's work
        Block("addrs", ("na",)),  # the kernels' addresses (int64 bits): _addresses
        Block("mp", ("nm",)),  # the controller model's parameters (its kernels' scratch too)
        Block("gains", ("ng",)),  # the law's
        Block("rp", ("nr",)),  # the reference's
    ]
)
T_SETTINGS, T_BUFFER, T_ADDRS, T_MP, T_GAINS, T_RP = STATE_LAYOUT.gains_index(
    "settings", "buffer", "addrs", "mp", "gains", "rp"
)

#: step(t, q, dq, x, dx, have_x, state) -> the watchdog's code; ``state`` holds, beside
#: the settings and the buffer, the addresses of the controller model's kernels, the
#: law and the reference (:func:`_addresses`, as int64 bits) and their parameters. The
#: functions are first-class pointers, so one cached kernel serves every law (compiled
#: once per install, by ``manipctl warmup --all`` or the first step), and they are
#: passed as addresses, not function objects, which numba unboxes at about 1.5 us each
#: (a Loop of them cost 90 us a step)
STEP_SIG = kt.i8(kt.f8, kt.vec, kt.vec, kt.vec, kt.vec, types.boolean, kt.vec)


@kt.jit(cache=True, inline="always", _nrt=False)
def step_body(t, q, dq, x, dx, have_x, state):
    """One step of the step API (module docstring): the watchdog on the inputs, one
    :func:`~manipctl.simulate.integrators.controller_period`, the watch on the law's outputs
    (a non-finite u or dz: code LAW_NONFINITE, z kept as it was), the torque limits.
    Returns OK or the fault's code; u is in the buffer's ``u`` block. Inlined into
    :func:`step_kernel` and into the arm loop's compiled cycle
    (:mod:`manipctl.hardware.cycle`): one implementation of a step."""
    lay, buf = vec(state, state, T_SETTINGS), vec(state, state, T_BUFFER)
    addrs, mp = vec(state, state, T_ADDRS), vec(state, state, T_MP)
    gains, rp = vec(state, state, T_GAINS), vec(state, state, T_RP)
    # the law's state, output and scratch; the reference; the last good sample
    z, u, dz = vec(buf, lay, B_Z), vec(buf, lay, B_U), vec(buf, lay, B_DZ)
    work, ref, qgood = vec(buf, lay, B_WORK), vec(buf, lay, B_REF), vec(buf, lay, B_QGOOD)
    z_kept = vec(buf, lay, B_ZKEPT)
    n = u.shape[0]
    h = scalar(lay, S_H)
    late = scalar(lay, S_LATE)
    u_max = vec(lay, lay, S_UMAX)
    ctrl = _model_at(addrs, 0)
    law = _law_at(addrs, N_MODEL)
    ref_fn = _reference_at(addrs, N_MODEL + 1)
    grav = ctrl[kt.GRAVITY]
    code = OK
    if q.shape[0] != n or dq.shape[0] != n:
        code = MISSING
    elif flag(lay, S_NEEDS_X) and not have_x:
        code = MISSING
    else:
        for i in range(n):
            if not (math.isfinite(q[i]) and math.isfinite(dq[i])):
                code = NONFINITE
        if have_x:
            for i in range(x.shape[0]):
                if not (math.isfinite(x[i]) and math.isfinite(dx[i])):
                    code = NONFINITE
    t_last = scalar(lay, S_TLAST)
    if code == OK and t_last == t_last and not (t > t_last and t - t_last <= late * h):
        code = LATE  # not advancing, or more than `late` periods since the last step
    if code == OK:
        for i in range(z.shape[0]):
            z_kept[i] = z[i]
        ig.controller_period(t, h, q, dq, x, dx, z, law, ctrl, mp, gains, ref_fn, rp, ref, work, u, dz)
        for i in range(n):
            qgood[i] = q[i]
        lay[start(lay, S_TLAST)] = t
        for i in range(n):
            if not math.isfinite(u[i]):
                code = LAW_NONFINITE
        for i in range(dz.shape[0]):
            if not math.isfinite(dz[i]):
                code = LAW_NONFINITE
        if code != OK:  # the law's state as it was before this step
            for i in range(z.shape[0]):
                z[i] = z_kept[i]
    if code != OK:
        grav(qgood, mp, u)  # the safe torque: gravity at the last good q
    for i in range(n):  # torque limits
        lim = u_max[i]
        if u[i] > lim:
            u[i] = lim
        elif u[i] < -lim:
            u[i] = -lim
    return code


# no reference counting (as the integrators): the views of state cost nothing, and
# the compiler refuses an allocation here
@kt.kernel(STEP_SIG, cache=True, error_model="numpy", _nrt=False)
def step_kernel(t, q, dq, x, dx, have_x, state):
    """:func:`step_body` as the step API's one compiled call."""
    return step_body(t, q, dq, x, dx, have_x, state)


class StepController:
    """The controller as a 1 kHz (or any fixed-rate) step function (module docstring).

    Parameters
    ----------
    controller : Controller
    reference : Reference, in the controller's space.
    rate_hz : the control rate; z advances by forward Euler over 1 / rate_hz.
    u_max : None, a number or (n,) N m, the torque limits (symmetric).
    late_factor : the watchdog trips when t advances by more than this many periods.
    """

    def __init__(self, controller: Controller, reference: Reference, rate_hz: float = 1000.0,
                 u_max=None, late_factor: float = 1.5):  # fmt: skip
        if not isinstance(controller, Controller):
            raise InputError(f"controller: expected a Controller, got {type(controller).__name__}")
        if not isinstance(reference, Reference):
            raise InputError(f"reference: expected a Reference (e.g. Reference.setpoint(q_d)), "
                             f"got {type(reference).__name__}")  # fmt: skip
        if reference.space != controller.space:
            raise InputError(
                f"reference: a {reference.space}-space reference for a {controller.space}-space law"
            )
        h, _ = ig.controller_rate(rate_hz, None)
        if not (late_factor >= 1.0):
            raise InputError(f"late_factor: expected a number >= 1 (periods), got {late_factor!r}")
        n = controller.model.n
        lim = (
            np.full(n, np.inf)
            if u_max is None
            else np.broadcast_to(np.asarray(u_max, float), (n,)).copy()
        )
        if not np.all(lim > 0):
            raise InputError("u_max: expected positive torque limits (N m)")
        self.controller, self.reference = controller, reference
        self.n, self.h = n, h
        dims = {"n": n, "nz": controller.nz, "nw": controller.work_size,
                "nref": 3 * controller.reference_size()}  # fmt: skip
        lay = STEP_LAYOUT.pack(dims, needs_x=controller.needs_measurement, h=self.h,
                               late=late_factor, t_last=np.nan, u_max=lim)  # fmt: skip
        #: the law, its model (with gravity, the safe torque) and the reference, as pointers
        #: (kept: they hold the code whose addresses the state carries)
        self._loop = L = _loop(controller, reference)
        parts = {"settings": lay, "buffer": np.zeros(STEP_LAYOUT.work_size(dims)),
                 "addrs": _addresses(L).view(np.float64), "mp": L.mp, "gains": L.gains, "rp": L.rp}  # fmt: skip
        sizes = {b.shape[0]: parts[b.name].size for b in STATE_LAYOUT.gains}  # nl, nb, na, ...
        #: the step kernel's one state argument; the pieces below are views into it
        self._state = STATE_LAYOUT.pack(sizes, **parts)
        views = STATE_LAYOUT.unpack(self._state, sizes)
        self._lay, self._buf = views["settings"], views["buffer"]
        blocks = {k: self._buf[a:b] for k, (a, b) in STEP_LAYOUT.offsets(dims)[1].items()}
        self._u, self._z, self._work, self._qgood = (blocks[k] for k in ("u", "z", "work", "q_good"))
        self._t_last = STEP_LAYOUT.offsets(dims)[0]["t_last"][0]
        self._empty = np.zeros(controller.model.m)
        self._python = controller.speed_note is not None
        self.faults = {name: 0 for name in FAULTS.values()}
        self.last_fault = None
        with kt.first_use(f"{law_label(controller)} step"):  # compiled here, never in the loop
            kt.prepare(run_step_kernels(controller, reference))
            self._step = step_kernel
            self.reset(np.zeros(n), np.zeros(n))
            self._warm()

    def _warm(self):
        z = self._empty
        self._step(0.0, self._qgood, self._qgood, z, z, False, self._state)
        self._raise_law_error()
        self.reset(self._qgood.copy(), np.zeros(self.n))

    def _raise_law_error(self):
        if self._python:
            err = self.controller.take_error()
            if err is not None:  # a law in Python raised: a programming error
                raise err

    @property
    def z(self) -> np.ndarray:
        """The controller's state (a copy)."""
        return self._z.copy()

    def reset(self, q0, dq0, z0=None):
        """Start again: z = z0 (default ``controller.initial_state(q0, dq0)``), the
        watchdog cleared."""
        self._work[:] = np.nan
        self._z[:] = (self.controller.initial_state(np.asarray(q0, float), np.asarray(dq0, float))
                      if z0 is None else np.asarray(z0, float))  # fmt: skip
        self._qgood[:] = np.asarray(q0, dtype=float)
        self._lay[self._t_last] = np.nan  # no previous step
        self.faults = {name: 0 for name in FAULTS.values()}
        self.last_fault = None

    def step(self, t: float, q, dq, x=None, dx=None) -> np.ndarray:
        """u (n,) N m for the measurement at time t (s); see the module docstring."""
        have = x is not None and dx is not None
        if q is not None and dq is not None and (len(q) != self.n or len(dq) != self.n):
            # a wrong shape is a programming error, not a sensor fault
            raise InputError(f"q: expected {self.n} joint positions and velocities, got "
                             f"{len(q)} and {len(dq)}")  # fmt: skip
        if q is None or dq is None:
            code = self._step(float(t), self._empty[:0], self._empty[:0], self._empty, self._empty,
                              False, self._state)  # fmt: skip
        else:
            try:
                code = self._step(float(t), q, dq, x if have else self._empty,
                                  dx if have else self._empty, have, self._state)  # fmt: skip
            except Exception:  # noqa: BLE001 (not float arrays: lists, ints, strings; off the hot path)
                q, dq = numbers("q", q), numbers("dq", dq)
                x, dx = (numbers("x", x), numbers("dx", dx)) if have else (self._empty, self._empty)
                code = self._step(float(t), q, dq, x, dx, have, self._state)
        if self._python:  # (checked here: a method call per step costs the built-in laws)
            self._raise_law_error()
        if code:
            name = FAULTS[code]
            self.faults[name] += 1
            self.last_fault = (float(t), name)
        return self._u
