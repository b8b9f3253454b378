"""One period of the loop on an arm as one compiled call (:func:`cycle_kernel`).

Everything :func:`~manipctl.hardware.run_on_arm` does per period, other than the
arm's own read and send, runs in this kernel, with nothing allocated and no Python
object made:

1. the record: the row k of a preallocated (cap, columns) array gets t, q, dq, the
   law's z before the step and the measured torque (:func:`record_columns`);
2. the momentum observer (:mod:`~manipctl.hardware.observer`, the same
   discretization): r = K_O (M(q) dq - p0 - I), I advanced with the torque applied
   over the last period and beta = bias - dM/dt dq; r is recorded;
3. while the law runs: the watched joint limits, the observer's threshold, the law
   through the step API's own body (:func:`manipctl.simulate.realtime.step_body`: its
   watchdog, :func:`~manipctl.simulate.integrators.controller_period`, its watch on u and
   dz), a task-space law given x = fkine(q) and dx = J(q) dq of the loop's model;
4. the safety layer: the target u - g(q) (g where the arm adds its own gravity) is
   refused where it is not finite (the last good torque held), else saturated to
   +-tau_max and held within +-dtau of the last torque sent; after the law's time,
   on a stop request (a signal) or on any fault, the torque ramps at the rate limit
   to the holding torque (zero where the arm adds gravity, else g(q) within the
   limits, zero where that is not finite);
5. the torque sent and the torque applied in all (sent + g) are recorded, and the
   observer takes the applied torque for the next period.

The kernel returns RUNNING, RAMPING or DONE (the ramp has reached the holding
torque: send it as the motion's last command); why the law stopped is in the cycle
state (``status``, with the joint, the value and the time of a fault), which
:class:`Cycle` turns into a sentence after the run.

The Python classes :class:`~manipctl.hardware.observer.MomentumObserver` and
:class:`~manipctl.hardware.safety.SafetyLayer` state the same two pieces for use
outside the loop, and are what the tests compare this kernel with: the torque sent
to the last bit, r within 1e-7 N m (the kernel takes dM/dt dq by a central
difference of M along dq, :func:`_beta`, where the class forms the Christoffel C).
"""

from __future__ import annotations

import math

import numpy as np
from numba import types

from .. import kernel_types as kt
from ..layout import Block, LawLayout, flag, integer, mat, scalar, start, vec
from ..simulate import realtime as rt

RUNNING, RAMPING, DONE = 0, 1, 2
#: the kernel's answer to a q, dq or tau not of n joints (nothing touched)
BAD_SHAPE = -1

#: why the law stopped (the cycle state's ``status``)
S_OK, S_LIMIT_Q, S_LIMIT_DQ, S_COLLISION, S_WATCHDOG, S_LAW, S_REFUSED, S_INTERRUPTED, S_EXTERNAL = range(9)

#: the model kernels the cycle calls on the loop's model (the observer, gravity, x, dx)
SLOTS = kt.slots("inertia", "bias", "gravity", "fkine", "jacobian")

#: the cycle's one state vector: settings, the observer's and the safety layer's
#: state, scratch, and the loop model's kernels (addresses) with their parameters
CYCLE_LAYOUT = LawLayout(
    gains=[
        Block("n_law", (), "int"),  # periods of the law; from there the ramp
        Block("h"),  # s, the period
        Block("dtau"),  # N m, the rate limit over one period
        Block("adds_gravity", (), "flag"),  # the arm adds g(q) itself: send u - g
        Block("needs_x", (), "flag"),  # the law reads x, dx
        Block("watch_r", (), "flag"),  # a collision threshold is set
        Block("lo", ("n",)),  # rad, the watched joint limits
        Block("hi", ("n",)),
        Block("dq_lim", ("n",)),  # rad/s
        Block("tau_max", ("n",)),  # N m
        Block("gain", ("n",)),  # 1/s, K_O
        Block("threshold", ("n",)),  # N m
        # the run's state
        Block("status", (), "int"),  # S_*
        Block("fault_joint", (), "int"),
        Block("fault_value"),
        Block("fault_t"),
        Block("step_code", (), "int"),  # the step API's code of a watchdog fault
        Block("p0", ("n",)),  # the observer: p(0), the integral, r, beta, the applied torque
        Block("integral", ("n",)),
        Block("r", ("n",)),
        Block("beta", ("n",)),
        Block("applied", ("n",)),
        Block("sent", ("n",)),  # N m, the last torque sent (finite, within the limits)
        Block("g", ("n",)),  # scratch: g(q), the target, the holding torque, p
        Block("target", ("n",)),
        Block("hold", ("n",)),
        Block("p", ("n",)),
        Block("qs", ("n",)),
        Block("x", ("m",)),
        Block("dx", ("m",)),
        Block("M", ("n", "n")),
        Block("C", ("n", "n")),
        Block("J", ("m", "n")),
        Block("addrs", ("na",)),  # the loop model's kernels (int64 bits)
        Block("mp", ("nm",)),  # and their parameters (their scratch too)
    ]
)
(C_NLAW, C_H, C_DTAU, C_GRAV, C_NEEDSX, C_WATCHR, C_LO, C_HI, C_DQLIM, C_TAUMAX, C_GAIN, C_THR,
 C_STATUS, C_FJ, C_FV, C_FT, C_STEPCODE, C_P0, C_INT, C_R, C_BETA, C_APPLIED, C_SENT, C_G, C_TARGET,
 C_HOLD, C_P, C_QS, C_X, C_DX, C_M, C_C, C_J, C_ADDRS, C_MP) = CYCLE_LAYOUT.gains_index(
    *(b.name for b in CYCLE_LAYOUT.gains))  # fmt: skip

_model_at = kt.functions_at(kt.MODEL)


@kt.jit(cache=True, inline="always")
def record_columns(n, nz):
    """Where each quantity starts in a record row: t, q, dq, z, u (applied in all),
    tau_sent, tau_measured, tau_ext_hat; and the row's width."""
    cq = 1
    cdq = cq + n
    cz = cdq + n
    cu = cz + nz
    cs = cu + n
    cm = cs + n
    cr = cm + n
    return cq, cdq, cz, cu, cs, cm, cr, cr + n


@kt.jit(cache=True, inline="always", _nrt=False)
def _matvec(A, v, out):
    for i in range(out.shape[0]):
        s = 0.0
        for j in range(v.shape[0]):
            s += A[i, j] * v[j]
        out[i] = s


#: rad, the largest joint step of the central difference of M(q) along dq in
#: :func:`_beta` (near the cube root of the machine epsilon: truncation and rounding
#: errors both near 1e-10 of |dM/dt dq|)
DM_STEP = 1e-5


@kt.jit(cache=True, inline="always", _nrt=False)
def _beta(q, dq, model, mp, M, qs, p, out):
    """The observer's beta (n,) = bias(q, dq) - (C + C^T) dq = bias - dM/dt dq (Eq. 6:
    dM/dt = C + C^T), with dM/dt dq the central difference of M(q) along dq,
    (M(q + e dq) - M(q - e dq)) dq / (2 e), e = DM_STEP / max|dq|: two inertia
    passes (CRBA) instead of the Christoffel matrix's n bilinear passes (about 10 us
    of a 7-joint arm's)."""
    model[kt.BIAS](q, dq, mp, out)
    n = dq.shape[0]
    big = 0.0
    for i in range(n):
        big = max(big, abs(dq[i]))
    if big == 0.0:  # at rest dM/dt dq = 0
        return
    e = DM_STEP / big
    for sign in (1.0, -1.0):
        for i in range(n):
            qs[i] = q[i] + sign * e * dq[i]
        model[kt.INERTIA](qs, mp, M)
        _matvec(M, dq, p)
        for i in range(n):
            out[i] -= sign * p[i] / (2.0 * e)


@kt.jit(cache=True, inline="always", _nrt=False)
def _towards(target, sent, tau_max, dtau):
    """sent <- target saturated to +-tau_max, then within +-dtau of sent."""
    for i in range(sent.shape[0]):
        v = min(max(target[i], -tau_max[i]), tau_max[i])
        sent[i] = min(max(v, sent[i] - dtau), sent[i] + dtau)


@kt.jit(cache=True, inline="always", _nrt=False)
def _fault(cyc, status, joint, value, t):
    cyc[start(cyc, C_STATUS)] = status
    cyc[start(cyc, C_FJ)] = joint
    cyc[start(cyc, C_FV)] = value
    cyc[start(cyc, C_FT)] = t


#: cycle(k, t, q, dq, tau_measured, stop, step_state, cycle_state, record) -> RUNNING,
#: RAMPING or DONE (module docstring)
CYCLE_SIG = kt.i8(kt.i8, kt.f8, kt.vec, kt.vec, kt.vec, types.boolean, kt.vec, kt.vec, kt.mat)


@kt.kernel(CYCLE_SIG, cache=True, error_model="numpy", _nrt=False)
def cycle_kernel(k, t, q, dq, tau, stop, step, cyc, rec):
    """One period of the loop on an arm (module docstring)."""
    tau_max = vec(cyc, cyc, C_TAUMAX)
    n = tau_max.shape[0]
    if q.shape[0] != n or dq.shape[0] != n or tau.shape[0] != n:
        return BAD_SHAPE
    model = _model_at(vec(cyc, cyc, C_ADDRS), 0)
    mp = vec(cyc, cyc, C_MP)
    lay, buf = vec(step, step, rt.T_SETTINGS), vec(step, step, rt.T_BUFFER)
    z, u = vec(buf, lay, rt.B_Z), vec(buf, lay, rt.B_U)
    nz = z.shape[0]
    h, dtau = scalar(cyc, C_H), scalar(cyc, C_DTAU)
    sent, g, target, hold = (vec(cyc, cyc, C_SENT), vec(cyc, cyc, C_G), vec(cyc, cyc, C_TARGET),
                             vec(cyc, cyc, C_HOLD))  # fmt: skip
    r, p, integral, beta = vec(cyc, cyc, C_R), vec(cyc, cyc, C_P), vec(cyc, cyc, C_INT), vec(cyc, cyc, C_BETA)
    applied, p0, gain = vec(cyc, cyc, C_APPLIED), vec(cyc, cyc, C_P0), vec(cyc, cyc, C_GAIN)
    M, C = mat(cyc, cyc, C_M, n, n), mat(cyc, cyc, C_C, n, n)
    # 1. the record of what came in
    cq, cdq, cz, cu, cs, cm, cr, _ = record_columns(n, nz)
    row = rec[k]
    row[0] = t
    for i in range(n):
        row[cq + i] = q[i]
        row[cdq + i] = dq[i]
        row[cm + i] = tau[i]
    for i in range(nz):
        row[cz + i] = z[i]
    # 2. the observer (at the first state: p0, r = 0)
    model[kt.INERTIA](q, mp, M)
    _matvec(M, dq, p)
    if k == 0:
        for i in range(n):
            p0[i] = p[i]
            integral[i] = 0.0
            r[i] = 0.0
    else:
        for i in range(n):
            integral[i] += h * (applied[i] - beta[i] + r[i])
            r[i] = gain[i] * (p[i] - p0[i] - integral[i])
    for i in range(n):
        row[cr + i] = r[i]
    grav = flag(cyc, C_GRAV)
    if grav:
        model[kt.GRAVITY](q, mp, g)
    else:
        for i in range(n):
            g[i] = 0.0
    # 3. the watch and the law, while it runs
    status = integer(cyc, C_STATUS)
    ramping = status != S_OK or k >= integer(cyc, C_NLAW)
    if stop and not ramping:
        _fault(cyc, S_INTERRUPTED, -1, 0.0, t)
        ramping = True
    if not ramping:
        lo, hi, dq_lim = vec(cyc, cyc, C_LO), vec(cyc, cyc, C_HI), vec(cyc, cyc, C_DQLIM)
        for i in range(n):
            if q[i] < lo[i] or q[i] > hi[i]:
                _fault(cyc, S_LIMIT_Q, i, q[i], t)
                break
        if integer(cyc, C_STATUS) == S_OK:
            for i in range(n):
                if abs(dq[i]) > dq_lim[i]:
                    _fault(cyc, S_LIMIT_DQ, i, dq[i], t)
                    break
        if integer(cyc, C_STATUS) == S_OK and flag(cyc, C_WATCHR):
            thr = vec(cyc, cyc, C_THR)
            for i in range(n):
                if abs(r[i]) > thr[i]:
                    _fault(cyc, S_COLLISION, i, r[i], t)
                    break
        if integer(cyc, C_STATUS) == S_OK:
            x, dx = vec(cyc, cyc, C_X), vec(cyc, cyc, C_DX)
            needs_x = flag(cyc, C_NEEDSX)
            if needs_x:
                J = mat(cyc, cyc, C_J, x.shape[0], n)
                model[kt.FKINE](q, mp, x)
                model[kt.JACOBIAN](q, mp, J)
                _matvec(J, dq, dx)
            code = rt.step_body(t, q, dq, x, dx, needs_x, step)
            if code == rt.LAW_NONFINITE:
                _fault(cyc, S_LAW, -1, 0.0, t)
            elif code != rt.OK:
                _fault(cyc, S_WATCHDOG, -1, 0.0, t)
                cyc[start(cyc, C_STEPCODE)] = code
        if integer(cyc, C_STATUS) == S_OK:
            for i in range(n):
                target[i] = u[i] - g[i]
            for i in range(n):
                if not math.isfinite(target[i]):
                    _fault(cyc, S_REFUSED, i, target[i], t)
                    break
            if integer(cyc, C_STATUS) == S_OK:  # 4. the safety layer
                _towards(target, sent, tau_max, dtau)
        ramping = integer(cyc, C_STATUS) != S_OK
    done = False
    if ramping:  # to zero beyond gravity: 0 where the arm adds it, g(q) where not
        if grav:
            for i in range(n):
                hold[i] = 0.0
        else:
            model[kt.GRAVITY](q, mp, hold)
            finite = True
            for i in range(n):
                finite = finite and math.isfinite(hold[i])
            for i in range(n):
                hold[i] = min(max(hold[i], -tau_max[i]), tau_max[i]) if finite else 0.0
        _towards(hold, sent, tau_max, dtau)
        done = True
        for i in range(n):
            done = done and sent[i] == hold[i]
    # 5. what was sent and applied; the observer's torque for the next period
    for i in range(n):
        applied[i] = sent[i] + g[i]
        row[cu + i] = applied[i]
        row[cs + i] = sent[i]
    _beta(q, dq, model, mp, C, vec(cyc, cyc, C_QS), p, beta)
    if done:
        return DONE
    return RAMPING if ramping else RUNNING


class Cycle:
    """The compiled cycle of a run (module docstring): its state and its record.

    Parameters
    ----------
    arm : the Arm (its limits, rate and gravity convention).
    step : the law's :class:`~manipctl.simulate.realtime.StepController` (its state is
        stepped in place).
    model : the loop's model: gravity, the observer's dynamics, x and dx.
    n_law : periods of the law.
    cap : rows of the record.
    lo, hi, dq_lim : (n,) the watched limits (rad, rad/s).
    gain, threshold : (n,) the observer's K_O (1/s) and its threshold (N m, or None).
    """

    def __init__(self, arm, step, model, n_law: int, cap: int, lo, hi, dq_lim, gain, threshold):
        n, nz = arm.n, step.controller.nz
        self.step, self.model, self.n, self.nz = step, model, n, nz
        #: the model kernels, kept: the state holds their addresses
        self._pointers = kt.model_pointers(model.kernels, SLOTS)
        addrs = kt.addresses(self._pointers).view(np.float64)
        mp = np.ascontiguousarray(model.kernel_params(), dtype=float).copy()
        m = int(model.m) if step.controller.needs_measurement else 0
        dims = {"n": n, "m": m, "na": addrs.size, "nm": mp.size}
        zeros = np.zeros(n)
        self.state = CYCLE_LAYOUT.pack(
            dims, n_law=int(n_law), h=1.0 / arm.rate_hz, dtau=arm.dtau_max / arm.rate_hz,
            adds_gravity=bool(arm.adds_gravity), needs_x=bool(step.controller.needs_measurement),
            watch_r=threshold is not None, lo=lo, hi=hi, dq_lim=dq_lim, tau_max=arm.tau_max, gain=gain,
            threshold=zeros if threshold is None else threshold, status=S_OK, fault_joint=-1, fault_value=0.0,
            fault_t=0.0, step_code=0, p0=zeros, integral=zeros, r=zeros, beta=zeros, applied=zeros, sent=zeros,
            g=zeros, target=zeros, hold=zeros, p=zeros, qs=zeros, x=np.zeros(m), dx=np.zeros(m), M=np.zeros((n, n)),
            C=np.zeros((n, n)), J=np.zeros((m, n)), addrs=addrs, mp=mp)  # fmt: skip
        self._views = v = CYCLE_LAYOUT.unpack(self.state, dims)
        #: the watched limits and the observer's threshold (views)
        self.lo, self.hi, self.threshold = v["lo"], v["hi"], v["threshold"]
        #: (n,) N m, the torque to send (a view: the kernel updates it each period)
        self.sent = self._views["sent"]
        cols = record_columns.py_func(n, nz)
        self.columns = cols
        self.record = np.zeros((cap, cols[-1]))
        self.record[:, 0] = np.nan
        self._status = CYCLE_LAYOUT.offsets(dims)[0]["status"][0]
        kt.prepare([cycle_kernel, *kt.slot_kernels(model.kernels, SLOTS)])
        self.kernel = cycle_kernel

    def begin(self, start) -> None:
        """Start from ``start`` (n,) N m, the torque taken to have held the arm before
        the first period (finite: the rate limit starts from it)."""
        start = np.asarray(start, dtype=float)
        if not np.all(np.isfinite(start)):
            raise ValueError(f"the holding torque at the start is not finite: {start}")
        self.sent[:] = start

    def __call__(self, k: int, t: float, q, dq, tau, stop: bool) -> int:
        """One period (module docstring): RUNNING, RAMPING or DONE. q, dq, tau: (n,)
        float64 (anything else is converted, off the fast path)."""
        try:
            code = self.kernel(k, t, q, dq, tau, stop, self.step._state, self.state, self.record)
        except TypeError:  # not contiguous float64 arrays: an arm that gives lists
            q, dq, tau = (np.ascontiguousarray(a, dtype=float) for a in (q, dq, tau))
            code = self.kernel(k, float(t), q, dq, tau, bool(stop), self.step._state, self.state, self.record)
        if code == BAD_SHAPE:
            raise ValueError(f"the arm's state: expected q, dq and tau of {self.n} joints, got shapes "
                             f"{np.shape(q)}, {np.shape(dq)}, {np.shape(tau)}")  # fmt: skip
        return code

    @property
    def status(self) -> int:
        """Why the law stopped (S_*; S_OK while it runs)."""
        return int(self.state[self._status])

    def stop(self, status: int = S_EXTERNAL) -> None:
        """Ramp from the next period on (a fault seen outside the kernel)."""
        if self.status == S_OK:
            self.state[self._status] = status

    def fault(self) -> tuple[int, float, float]:
        """(joint, value, t) of the fault that stopped the law."""
        v = self._views
        return int(v["fault_joint"]), float(v["fault_value"]), float(v["fault_t"])

    @property
    def step_code(self) -> int:
        return int(self._views["step_code"])

    def columns_of(self, count: int) -> dict:
        """The record's first ``count`` rows by quantity (copies)."""
        n, nz = self.n, self.nz
        cq, cdq, cz, cu, cs, cm, cr, _ = self.columns
        R = self.record[:count]
        return {"t": R[:, 0].copy(), "y": np.ascontiguousarray(R[:, cq:cu]), "u": R[:, cu:cs].copy(),
                "tau_sent": R[:, cs:cm].copy(), "tau_measured": R[:, cm:cr].copy(),
                "tau_ext_hat": R[:, cr:cr + n].copy(), "z": R[:, cz:cz + nz]}  # fmt: skip
