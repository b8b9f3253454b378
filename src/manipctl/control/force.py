"""Force control (issue 44): Cartesian impedance with a force task along one direction,
the force read from a momentum observer inside the law (docs/contact.md).

The law carries the generalized-momentum observer (De Luca and Mattone 2005) in its
state, so the same law runs in simulation and on an arm whose external wrench is not
reported (franka-sim), and the estimate it acts on is recorded with every run::

    r    = K_o (M^(q) dq - z_p)                      the external torque's estimate
    dz_p = u + (C^ + C^T) dq - h^(q, dq) + r          z_p(0) = M^(q0) dq0
    F^   = (J_p J_p^T + lam^2 I)^-1 J_p r            the external force (world), damped
                                                    where J_p loses rank
    f    = -d . F^                                   the force the tool applies along d

and the control, d the unit direction the tool pushes in (world), P = I - d d^T::

    f_c  = f_d + k_f (f_d - f) + xi,   dxi = k_i (f_d - f) while f >= f_contact (in contact),
                                       else 0; xi kept within [-xi_max, xi_max] (anti-windup)
    W    = [P (-K e - D de)_p + d (f_c - D_f d . v); (-K e - D de)_o]
    u    = g^(q) + J^T W + (I - J^T J^T#) (K_ns (q_ns - q) - D_ns dq)

With a tank (``tank_energy`` E0 > 0, Ferraguti et al. 2013; Schindlbeck and Haddadin
2015), the force task is the non-passive action, and its power comes from the tank E::

    f_c <- gamma f_c,   gamma = 1 - (1 - s(u)) s(d . v / (v0 u)),   u = (E - E_floor) / band in [0, 1]
    dE  = -f_c (d . v)                            E(0) = E0,  s the smoothstep

so E never goes below E_floor (the speeds it lets through shrink with u, so that what
leaks through at low speeds goes to zero with E - E_floor; at the floor gamma = 0
wherever the force would push the tool on), the force is cut smoothly, and energy the
force takes back from the arm (d . v < 0) returns to the tank. When contact is lost, the tool falls
about (E - E_floor) / f_c before the force fades, then creeps as it fades
(docs/contact.md); the damping D_f stops it.

A stiffness schedule (``K_to``, ``ramp = [t0, t1]``) takes K to K_to along a smoothstep
s(t) over [t0, t1]: K(sigma) = K + sigma (K_to - K). Raising a stiffness while the
error is e stores 1/2 e^T (K_to - K) e dsigma in the spring, energy from nowhere in a
passive law; with a tank it is drawn from the tank::

    dsigma = s'(t) (1 - (1 - s(u)) s(P_K / (1 mW u))),   P_K = 1/2 e_P^T (K_to - K) e_P s'(t)
    dE     = -(f_c (d . v) + 1/2 e_P^T (K_to - K) e_P dsigma)

(e_P the error without its part along d, where no spring acts; the orientation's
potential is taken as 1/2 e_o^T K_o e_o, the quaternion error's to second order), so
the schedule is followed while the tank can pay for it and waits where it cannot.

e, de the pose error and its rate (``control.pose``), v the frame's velocity: the
position along d is not held (the force is), the tangential position and the whole
orientation are under impedance. With the model exact and the arm at rest in
contact, r is the contact torque J_p^T F exactly, and f = f_d is the only equilibrium
of the integral."""

from __future__ import annotations

import math

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError, number, numbers
from ..layout import Block, LawLayout, flag, integer, mat, scalar, start, vec
from ..robots.chain import kinematics as chain
from .base import gain_matrix, positive_scalar
from .pose import (
    ERRORS,
    _PoseLaw,
    _urdf,
    add_transpose_times,
    cholesky_solve,
    damped_gram,
    damping_from,
    jacobian_velocity,
    null_space_torque,
    pose_error,
    posture,
)
from .registry import law

__all__ = ["ForceImpedance", "Admittance"]

FORCE_LAYOUT = LawLayout(
    gains=[Block("frame", (chain.FRAME_SPEC_SIZE,)), Block("K", (6, 6)), Block("D", (6, 6)),
           Block("direction", (3,)), Block("f_d", ()), Block("k_f", ()), Block("k_i", ()), Block("xi_max", ()),
           Block("f_contact", ()), Block("D_f", ()), Block("K_o", ()), Block("lam", ()), Block("K_ns", ()),
           Block("D_ns", ()), Block("q_ns", ("n",)), Block("ns_damping", ()), Block("error", (), "int"),
           Block("null_space", (), "flag"), Block("tank", (), "flag"), Block("tank_floor", ()),
           Block("tank_band", ()), Block("tank_speed", ()), Block("schedule", (), "flag"), Block("K_to", (6, 6)),
           Block("ramp", (2,))],
    work=[Block("Kw", (6, 6)), Block("J", (6, "n")), Block("R", (3, 3)), Block("Rd", (3, 3)), Block("x", (3,)),
          Block("e", (6,)), Block("de", (6,)), Block("A", (6, 6)), Block("s", (6,)), Block("y", ("n",)),
          Block("h", ("n",)), Block("M", ("n", "n")), Block("r", ("n",)), Block("F", (3,))],
    state=[Block("momentum", ("n",)), Block("force_integral", ()), Block("tank", ()), Block("sigma", ())],
)  # fmt: skip
(I_FRAME, I_K, I_D, I_DIR, I_FD, I_KF, I_KI, I_XIMAX, I_FC, I_DF, I_KO, I_LAMF, I_KNS, I_DNS, I_QNS, I_LAM, I_ERR,
 I_NS, I_TANK, I_FLOOR, I_BAND, I_TSPEED, I_SCHED, I_KTO, I_RAMP) = FORCE_LAYOUT.gains_index(
    "frame", "K", "D", "direction", "f_d", "k_f", "k_i", "xi_max", "f_contact", "D_f", "K_o", "lam", "K_ns", "D_ns",
    "q_ns", "ns_damping", "error", "null_space", "tank", "tank_floor", "tank_band", "tank_speed", "schedule", "K_to",
    "ramp")  # fmt: skip
W_KW, W_J, W_R, W_RD, W_X, W_E, W_DE, W_A, W_S, W_Y, W_H, W_M, W_RES, W_F = FORCE_LAYOUT.work_index(
    "Kw", "J", "R", "Rd", "x", "e", "de", "A", "s", "y", "h", "M", "r", "F")
S_P, S_XI, S_TANK, S_SIGMA = FORCE_LAYOUT.state_index("momentum", "force_integral", "tank", "sigma")
_FREE = {"cache": True, "_nrt": False}


@kt.jit(cache=True, inline="always", _nrt=False)
def smoothstep(x):
    """3 x^2 - 2 x^3 on [0, 1], 0 below and 1 above (C1)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * (3.0 - 2.0 * x)


@kt.jit(cache=True, inline="always", _nrt=False)
def tank_factor(E, floor, band, x, x0):
    """gamma in [0, 1], the share of a non-passive action the tank lets through (module
    docstring): with u = (E - E_floor) / band clipped to [0, 1],
    ``1 - (1 - s(u)) s(x / (x0 u))``, x the action's rate of drawing energy (the speed
    along d; the stiffness's power) and x0 its scale. 1 while the tank holds band above
    its floor or the action gives energy back (x <= 0); cut smoothly between; and as
    the tank nears its floor the rates it lets through shrink with u, so that what
    leaks through at low rates goes to zero with E - E_floor: E approaches its floor
    and never crosses it. At the floor (u = 0) it is 0 for any x > 0."""
    u = (E - floor) / band
    if u >= 1.0:
        return 1.0
    if u <= 0.0:
        return 0.0 if x > 0.0 else 1.0
    return 1.0 - (1.0 - smoothstep(u)) * smoothstep(x / (x0 * u))


@kt.jit(**_FREE)
def observed_torque(q, dq, z_p, K_o, model, mp, M, r):
    """r (n,) = K_o (M^(q) dq - z_p): the momentum observer's external torque (M into M)."""
    n = q.shape[0]
    model[kt.INERTIA](q, mp, M)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += M[i, j] * dq[j]
        r[i] = K_o * (acc - z_p[i])


@kt.jit(**_FREE)
def observer_rate(q, dq, u, r, model, mp, C, h, dz_p):
    """dz_p (n,) = u + (C^ + C^T) dq - h^(q, dq) + r (C^ into C, h^ into h)."""
    n = q.shape[0]
    model[kt.CORIOLIS](q, dq, mp, C)
    model[kt.BIAS](q, dq, mp, h)
    for i in range(n):
        acc = u[i] - h[i] + r[i]
        for j in range(n):
            acc += (C[i, j] + C[j, i]) * dq[j]
        dz_p[i] = acc


@kt.jit(**_FREE)
def force_estimate(J, r, lam, A, F):
    """F (3,) = (J_p J_p^T + lam^2 I)^-1 J_p r, J_p the first three rows of J (6, n);
    A (6, 6) scratch. NaN where it cannot solve."""
    damped_gram(J, r, lam, A, F, 3)
    if not cholesky_solve(A, F, 3):
        for i in range(3):
            F[i] = math.nan


@kt.kernel(kt.LAW_SIG, uses=("gravity", "bias", "inertia", "coriolis"), cache=True, error_model="numpy",
           _nrt=False)  # fmt: skip
def force_impedance_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Impedance with a force task along d, the force from the law's own momentum
    observer (module docstring). gains, work and z: FORCE_LAYOUT."""
    n = q.shape[0]
    spec = vec(gains, gains, I_FRAME)
    K = vec(gains, gains, I_K)
    D = vec(gains, gains, I_D)
    d = vec(gains, gains, I_DIR)
    scheduled = flag(gains, I_SCHED)
    ds_dt = 0.0
    if scheduled:  # K(sigma) = K + sigma (K_to - K), sigma the schedule's share done
        K0, K1, Kw = K, vec(gains, gains, I_KTO), vec(work, gains, W_KW)
        sig = z[start(gains, S_SIGMA)]
        for i in range(36):
            Kw[i] = K0[i] + sig * (K1[i] - K0[i])
        K = Kw
        rs = start(gains, I_RAMP)
        t0, t1 = gains[rs], gains[rs + 1]
        if t0 <= t < t1:
            y_ = (t - t0) / (t1 - t0)
            ds_dt = 6.0 * y_ * (1.0 - y_) / (t1 - t0)  # the smoothstep's rate
    J = mat(work, gains, W_J, 6, n)
    e = vec(work, gains, W_E)
    de = vec(work, gains, W_DE)
    s = vec(work, gains, W_S)
    A = mat(work, gains, W_A, 6, 6)
    M = mat(work, gains, W_M, n, n)
    r = vec(work, gains, W_RES)
    F = vec(work, gains, W_F)
    z_p, dz_p = vec(z, gains, S_P), vec(dz, gains, S_P)
    xi = z[start(gains, S_XI)]
    pose_error(q, mp, spec, ref, integer(gains, I_ERR), mat(work, gains, W_R, 3, 3), mat(work, gains, W_RD, 3, 3),
               vec(work, gains, W_X), e)  # fmt: skip
    chain.chain_frame_jacobian(q, mp, spec, J)
    jacobian_velocity(J, dq, ref, de)
    # the force the tool applies along d, from the observer
    observed_torque(q, dq, z_p, scalar(gains, I_KO), model, mp, M, r)
    force_estimate(J, r, scalar(gains, I_LAMF), A, F)
    f = -(d[0] * F[0] + d[1] * F[1] + d[2] * F[2])
    fd = scalar(gains, I_FD)
    ef = fd - f
    fc = fd + scalar(gains, I_KF) * ef + xi
    on_tank = flag(gains, I_TANK)
    # the velocity along d: J_p dq . d
    vd = 0.0
    for i in range(3):
        acc = 0.0
        for j in range(n):
            acc += J[i, j] * dq[j]
        vd += d[i] * acc
    for i in range(6):  # the impedance wrench -K e - D de, into s
        acc = 0.0
        for j in range(6):
            acc -= K[6 * i + j] * e[j] + D[6 * i + j] * de[j]
        s[i] = acc
    along = d[0] * s[0] + d[1] * s[1] + d[2] * s[2]
    if on_tank:  # the force task drawn from the tank: gamma f_c, its power -dE/dt
        fc *= tank_factor(z[start(gains, S_TANK)], scalar(gains, I_FLOOR), scalar(gains, I_BAND), vd,
                          scalar(gains, I_TSPEED))  # fmt: skip
    push = fc - scalar(gains, I_DF) * vd
    for i in range(3):  # P s_p + d (f_c - D_f v . d)
        s[i] += d[i] * (push - along)
    model[kt.GRAVITY](q, mp, u)
    add_transpose_times(J, s, u)
    if flag(gains, I_NS):
        y = vec(work, gains, W_Y)
        posture(q, dq, gains, I_KNS, I_DNS, I_QNS, y)
        null_space_torque(J, y, A, s, scalar(gains, I_LAM), u)
    # the states' rates: the observer's (with the torque just computed) and the integral's
    observer_rate(q, dq, u, r, model, mp, M, vec(work, gains, W_H), dz_p)
    rate = scalar(gains, I_KI) * ef if f >= scalar(gains, I_FC) else 0.0  # in contact only
    cap = scalar(gains, I_XIMAX)
    if (xi >= cap and rate > 0.0) or (xi <= -cap and rate < 0.0):
        rate = 0.0  # anti-windup: the integral stops at its bound
    dz[start(gains, S_XI)] = rate
    power = fc * vd  # the force task's power (the tank's outflow)
    dsig = 0.0
    if scheduled and ds_dt > 0.0:  # the stiffness's change stores 1/2 e^T (K_to - K) e dsigma in the spring
        K0, K1 = vec(gains, gains, I_K), vec(gains, gains, I_KTO)
        ed = d[0] * e[0] + d[1] * e[1] + d[2] * e[2]  # along d no spring stores anything
        for i in range(3):
            de[i] = e[i] - d[i] * ed  # de is free now: the projected error
        for i in range(3, 6):
            de[i] = e[i]
        quad = 0.0
        for i in range(6):
            for j in range(6):
                quad += de[i] * (K1[6 * i + j] - K0[6 * i + j]) * de[j]
        dsig = ds_dt
        if on_tank:  # drawn from the tank: the change slows where the tank is low and it would store energy
            dsig *= tank_factor(z[start(gains, S_TANK)], scalar(gains, I_FLOOR), scalar(gains, I_BAND),
                                0.5 * quad * ds_dt, 1e-3)  # fmt: skip
        power += 0.5 * quad * dsig
    dz[start(gains, S_SIGMA)] = dsig
    dz[start(gains, S_TANK)] = -power if on_tank else 0.0


def _tank(law_, E0, floor, band) -> tuple:
    """The tank's settings, checked, kept on ``law_`` (tank, tank_energy, tank_floor,
    tank_band); returns (E0, floor, band) to pack (0, 0, 1 without a tank)."""
    law_.tank = E0 is not None
    if law_.tank:
        E0 = positive_scalar("tank_energy", E0)
        floor = 0.05 * E0 if floor is None else number("tank_floor", floor, "a number of joules")
        if not (math.isfinite(floor) and 0 <= floor < E0):
            raise InputError(f"tank_floor: expected a number of joules from 0 to below the initial energy "
                             f"tank_energy = {E0:g} J, got {floor:g}")  # fmt: skip
        band = 0.1 * E0 if band is None else positive_scalar("tank_band", band)
        law_.tank_energy, law_.tank_floor, law_.tank_band = E0, floor, band
        return E0, floor, band
    if floor is not None or band is not None:
        raise InputError("tank_floor: a tank's floor and band need its initial energy; give tank_energy")
    return 0.0, 0.0, 1.0


def _tank_records(law_, result) -> dict:
    """The tank's energy (J) and the power it gives (W: -dE/dt) at every sample."""
    names = [name for name, _ in law_.state_names]
    k = sum(size for _, size in law_.state_names[: names.index("tank")])
    return {"tank_energy": result.states["tank"][:, 0].copy(), "tank_power": -result.dz[:, k].copy()}


#: the keys both force laws read the same way (the observer, the frame, the null space,
#: the tank), beside each law's own (``control.pose._COMMON_KEYS`` for the pose laws)
_OBSERVER_KEYS = {
    "K_o": ("positive", "the momentum observer's gain (1/s, default 100)"),
    "lam": ("number", "damping of the force estimate's pseudo-inverse (m, default 0.01)"),
    "frame": ("text", "the task frame of the URDF (default: the robot's tip)"),
    "error": ("text", "orientation error: 'quaternion' or 'rotvec'"),
    "q_ns": ("vector", "null-space posture (rad)"),
    "K_ns": ("positive", "null-space stiffness toward q_ns (N m/rad)"),
    "D_ns": ("positive", "null-space damping (N m s/rad)"),
    "ns_damping": ("number", "damping of J^T's pseudo-inverse in the null space (default 0.2)"),
    "tank_floor": ("number", "the tank's floor (J, default 0.05 E0), below its initial energy"),
    "tank_band": ("positive", "the energy over the floor where the cut starts (J, default 0.1 E0)"),
    "tank_speed": ("positive", "the speed along d over which the cut sets in (m/s, default 1e-3)"),
}


class _ObserverLaw(_PoseLaw):
    """What the two force laws share: the momentum observer in their state (its gain
    and the force estimate's damping), the unit direction, the tank, and their records."""

    def _settings(self, direction, K_o, tank_energy, tank_floor, tank_band, tank_speed, **nonnegative):
        """Check and keep the direction (unit), K_o (> 0), the tank's settings and the
        numbers >= 0 in ``nonnegative``; returns the tank's (E0, floor, band) to pack."""
        d = numbers("direction", direction, 3)
        if not abs(np.linalg.norm(d) - 1.0) <= 1e-6:
            raise InputError(f"direction: expected a unit vector (|d| = 1 within 1e-6), got |d| = "
                             f"{np.linalg.norm(d):.6g}")  # fmt: skip
        self.direction = d
        for name, v in nonnegative.items():
            v = number(name, v, "a number >= 0")
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"{name}: expected a number >= 0, got {v:g}")
            setattr(self, name, v)
        self.K_o = positive_scalar("K_o", K_o)
        self.pinv_damping = self.ns_damping
        tank = _tank(self, tank_energy, tank_floor, tank_band)
        self.tank_speed = positive_scalar("tank_speed", tank_speed)
        return tank

    def _start(self, q0, dq0, **blocks) -> np.ndarray:
        """z(0): the observer from the arm's momentum M^(q0) dq0 (r(0) = 0), the tank
        full, the other blocks as given."""
        momentum = self.model.inertia(q0) @ np.asarray(dq0, dtype=float)
        return self.state_vector(momentum=momentum, tank=self.tank_energy if self.tank else 0.0, **blocks)

    def records(self, result, plant) -> dict:
        """The pose records (``control.pose``), and the law's observer's estimates at
        every sample: ``law_tau_ext_hat`` (N, n) N m (beside a hardware run's own
        ``tau_ext_hat``, the loop's observer) and ``force_hat`` (N, 3) N (world, the
        environment's force on the arm); with a tank, ``tank_energy`` and ``tank_power``."""
        out = super().records(result, plant)
        z_p = result.states.get("momentum")
        if z_p is None or result.t.shape[0] == 0:
            return out
        mp = self.model.kernel_params()
        N, n = result.t.shape[0], self.model.n
        tau, F = np.empty((N, n)), np.empty((N, 3))
        J, A = np.empty((6, n)), np.empty((6, 6))
        for i in range(N):
            q, dq = np.ascontiguousarray(result.q[i]), np.ascontiguousarray(result.dq[i])
            tau[i] = self.K_o * (self.model.inertia(q) @ dq - z_p[i])
            chain.chain_frame_jacobian(q, mp, self._spec, J)
            force_estimate(J, np.ascontiguousarray(tau[i]), self.lam, A, F[i])
        out = {**out, "law_tau_ext_hat": tau, "force_hat": F}
        if self.tank and result.dz is not None:
            out.update(_tank_records(self, result))
        return out

    def metrics(self, result, plant) -> dict:
        out = super().metrics(result, plant)
        E = result.extra.get("tank_energy")
        if E is not None and E.shape[0]:
            out["tank_energy_min_j"] = float(E.min())
            out["tank_floor_j"] = self.tank_floor
        return out


@law("force-impedance", required=("K", "force"),
     optional=("D", "damping_ratio", "direction", "k_f", "k_i", "xi_max", "f_contact", "D_f", "K_o", "lam",
               "frame", "error", "q_ns", "K_ns", "D_ns", "ns_damping", "tank_energy", "tank_floor", "tank_band",
               "tank_speed", "K_to", "ramp"),
     keys={"K": ("gain", "6 x 6 stiffness [N/m, N m/rad] of the pose impedance, position rows first"),
           "D": ("gain", "6 x 6 damping [N s/m, N m s/rad]"),
           "damping_ratio": ("positive", "D = 2 zeta K^(1/2) (default 1)"),
           "force": ("positive", "the force f_d (N) the tool applies along direction"),
           "direction": ("vector", "the unit direction (world) the tool pushes in (default [0, 0, -1]: down)"),
           "k_f": ("number", "proportional force gain (default 0.5)"),
           "k_i": ("number", "integral force gain (1/s, default 5)"),
           "xi_max": ("number", "the integral term's bound, N (anti-windup; default 5)"),
           "f_contact": ("number", "the measured force (N) above which the integral runs: contact (default 1)"),
           "D_f": ("positive", "damping along the force direction (N s/m, default 400)"),
           "tank_energy": ("positive", "an energy tank for the force task: its initial energy (J)"),
           **_OBSERVER_KEYS,
           "K_to": ("gain", "a stiffness schedule: the stiffness K goes to (6 x 6), through the tank if any"),
           "ramp": ("vector", "[t0, t1] (s): when the stiffness goes from K to K_to (a smoothstep)")})  # fmt: skip
class ForceImpedance(_ObserverLaw):
    """Cartesian impedance with a force task along one direction, the force read from
    the law's own momentum observer (module docstring; docs/contact.md).

    Parameters
    ----------
    model : UrdfRobot, the controller's model (kinematics, dynamics: the observer's)
    K, D / damping_ratio : the pose impedance, as :class:`~manipctl.control.pose.CartesianImpedance`
    force : f_d, N > 0, the force the tool applies along ``direction`` (3,), a unit
        vector in the world (default [0, 0, -1]: down onto a table)
    k_f : the proportional force gain (>= 0, default 0.5); k_i (1/s, >= 0, default 5) and
        xi_max (N, >= 0, default 5): the integral term and its bound; it runs only while
        the measured force is at least f_contact (N, >= 0, default 1): in contact
    D_f : N s/m, the damping along the direction (default 400: it sets the approach
        speed before contact, (1 + k_f) f_d / D_f)
    K_o : 1/s, the observer's gain (default 100: a 10 ms lag); lam : m, the damping of
        the force's pseudo-inverse (default 0.01)
    frame, tool, error, q_ns, K_ns, D_ns, ns_damping : as CartesianImpedance
    """

    law_kernel = staticmethod(force_impedance_law)
    lyapunov_kernel = None
    layout = FORCE_LAYOUT
    equation = "impedance with a force task and a momentum observer (issue 44)"
    name = "force-impedance"

    def __init__(self, model, K, force, D=None, damping_ratio=None, direction=(0.0, 0.0, -1.0), k_f=0.5, k_i=5.0,
                 xi_max=5.0, f_contact=1.0, D_f=400.0, K_o=100.0, lam=0.01, frame=None, tool=None,
                 error="quaternion", q_ns=None, K_ns=None, D_ns=None, ns_damping=0.2, tank_energy=None,
                 tank_floor=None, tank_band=None, tank_speed=1e-3, K_to=None, ramp=None):  # fmt: skip
        super().__init__(_urdf(model))
        spec = self._common(model, frame, tool, error, q_ns, K_ns, D_ns)
        self.K = gain_matrix("K", K, 6)
        self.D = damping_from("D", self.K, D, damping_ratio)
        self.force = positive_scalar("force", force)
        self.D_f = positive_scalar("D_f", D_f)
        E0, floor, band = self._settings(direction, K_o, tank_energy, tank_floor, tank_band, tank_speed, k_f=k_f,
                                         k_i=k_i, xi_max=xi_max, f_contact=f_contact, lam=lam,
                                         ns_damping=ns_damping)  # fmt: skip
        self._spec, d = spec, self.direction
        self.schedule = K_to is not None
        if self.schedule:
            self.K_to = gain_matrix("K_to", K_to, 6)
            try:
                t0, t1 = (float(v) for v in ramp)
            except (TypeError, ValueError):
                raise InputError(f"ramp: expected [t0, t1] (s), when the stiffness goes from K to K_to, got "
                                 f"{ramp!r}") from None  # fmt: skip
            if not (math.isfinite(t0) and math.isfinite(t1) and 0 <= t0 < t1):
                raise InputError(f"ramp: expected 0 <= t0 < t1 (s), got [{t0:g}, {t1:g}]")
            self.ramp = (t0, t1)
        elif ramp is not None:
            raise InputError("ramp: a stiffness schedule needs the stiffness it goes to; give K_to")
        else:
            self.K_to, self.ramp = self.K, (0.0, 1.0)
        self._pack({"n": model.n}, frame=spec, K=self.K, D=self.D, direction=d, f_d=self.force, k_f=self.k_f,
                   k_i=self.k_i, xi_max=self.xi_max, f_contact=self.f_contact, D_f=self.D_f, K_o=self.K_o,
                   lam=self.lam, K_ns=self.K_ns,
                   D_ns=self.D_ns, q_ns=self.q_ns, ns_damping=self.ns_damping, error=ERRORS.index(error),
                   null_space=self.null_space, tank=self.tank, tank_floor=floor, tank_band=band,
                   tank_speed=self.tank_speed, schedule=self.schedule, K_to=self.K_to,
                   ramp=np.array(self.ramp))  # fmt: skip
        self.z0 = self.state_vector(tank=E0)

    def initial_state(self, q0, dq0) -> np.ndarray:
        """The observer starts from the arm's momentum M^(q0) dq0 (r(0) = 0), the
        integral from 0, the schedule from K."""
        return self._start(q0, dq0)

    def records(self, result, plant) -> dict:
        """The observer's and the tank's records (:class:`_ObserverLaw`); with a stiffness
        schedule, ``stiffness_share``, how much of the change has been made (0 to 1)."""
        out = super().records(result, plant)
        if self.schedule and "momentum" in result.states and result.t.shape[0]:
            out["stiffness_share"] = result.states["sigma"][:, 0].copy()
        return out

    def metrics(self, result, plant) -> dict:
        out = super().metrics(result, plant)
        F = result.extra.get("force_hat")
        if F is not None and F.shape[0]:
            f = -(F @ self.direction)
            out["force_hat_final_n"] = float(f[-1])
        return out

    def describe(self) -> dict:
        out = super().describe()
        out.update(force=self.force, direction=self.direction.tolist())
        if self.tank:
            out.update(tank_energy=self.tank_energy, tank_floor=self.tank_floor, tank_band=self.tank_band)
        return out


# --- admittance ------------------------------------------------------------------------
ADMITTANCE_LAYOUT = LawLayout(
    gains=[Block("frame", (chain.FRAME_SPEC_SIZE,)), Block("K", (6, 6)), Block("D", (6, 6)), Block("M_a", ()),
           Block("D_a", (3,)), Block("K_a", (3,)), Block("direction", (3,)), Block("f_d", ()), Block("K_o", ()),
           Block("lam", ()), Block("K_ns", ()), Block("D_ns", ()), Block("q_ns", ("n",)), Block("ns_damping", ()),
           Block("error", (), "int"), Block("null_space", (), "flag"), Block("tank", (), "flag"),
           Block("tank_floor", ()), Block("tank_band", ()), Block("tank_speed", ())],
    work=[Block("J", (6, "n")), Block("R", (3, 3)), Block("Rd", (3, 3)), Block("x", (3,)), Block("e", (6,)),
          Block("de", (6,)), Block("A", (6, 6)), Block("s", (6,)), Block("y", ("n",)), Block("h", ("n",)),
          Block("M", ("n", "n")), Block("r", ("n",)), Block("F", (3,)), Block("ref", (18,))],
    state=[Block("momentum", ("n",)), Block("x_a", (3,)), Block("v_a", (3,)), Block("tank", ())],
)  # fmt: skip
(A_FRAME, A_K, A_D, A_MA, A_DA, A_KA, A_DIR, A_FD, A_KO, A_LAMF, A_KNS, A_DNS, A_QNS, A_LAM, A_ERR,
 A_NS, A_TANK, A_FLOOR, A_BAND, A_TSPEED) = ADMITTANCE_LAYOUT.gains_index(
    "frame", "K", "D", "M_a", "D_a", "K_a", "direction", "f_d", "K_o", "lam", "K_ns", "D_ns", "q_ns", "ns_damping",
    "error", "null_space", "tank", "tank_floor", "tank_band", "tank_speed")  # fmt: skip
(B_J, B_R, B_RD, B_X, B_E, B_DE, B_A, B_S, B_Y, B_H, B_M, B_RES, B_F,
 B_REF) = ADMITTANCE_LAYOUT.work_index("J", "R", "Rd", "x", "e", "de", "A", "s", "y", "h", "M", "r", "F", "ref")
T_P, T_XA, T_VA, T_TANK = ADMITTANCE_LAYOUT.state_index("momentum", "x_a", "v_a", "tank")


@kt.kernel(kt.LAW_SIG, uses=("gravity", "bias", "inertia", "coriolis"), cache=True, error_model="numpy",
           _nrt=False)  # fmt: skip
def admittance_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Admittance (docs/contact.md): the measured force (the law's momentum observer)
    moves a virtual position x_a, which an inner Cartesian impedance tracks::

        M_a (dv_a - a_d) = F^ + f_d d - D_a (v_a - v_d) - K_a (x_a - p_d),   dx_a = v_a
        u = g^(q) + J^T (-K e_a - D de_a) + (I - J^T J^T#) (K_ns (q_ns - q) - D_ns dq)

    e_a, de_a the pose error and its rate against (x_a, v_a, dv_a) and the reference's
    orientation. With a tank, f_d is drawn from it as the force-impedance law's force is
    (its power into the virtual mass f_d d . v_a; :func:`tank_factor`). gains, work and
    z: ADMITTANCE_LAYOUT."""
    n = q.shape[0]
    spec = vec(gains, gains, A_FRAME)
    K = vec(gains, gains, A_K)
    D = vec(gains, gains, A_D)
    J = mat(work, gains, B_J, 6, n)
    e = vec(work, gains, B_E)
    de = vec(work, gains, B_DE)
    s = vec(work, gains, B_S)
    A = mat(work, gains, B_A, 6, 6)
    M = mat(work, gains, B_M, n, n)
    r = vec(work, gains, B_RES)
    F = vec(work, gains, B_F)
    r2 = vec(work, gains, B_REF)
    z_p, dz_p = vec(z, gains, T_P), vec(dz, gains, T_P)
    xa, va = vec(z, gains, T_XA), vec(z, gains, T_VA)
    dxa, dva = vec(dz, gains, T_XA), vec(dz, gains, T_VA)
    d = vec(gains, gains, A_DIR)
    Da, Ka = vec(gains, gains, A_DA), vec(gains, gains, A_KA)
    chain.chain_frame_jacobian(q, mp, spec, J)
    observed_torque(q, dq, z_p, scalar(gains, A_KO), model, mp, M, r)
    force_estimate(J, r, scalar(gains, A_LAMF), A, F)
    fd, ma = scalar(gains, A_FD), scalar(gains, A_MA)
    vd = d[0] * va[0] + d[1] * va[1] + d[2] * va[2]  # the virtual position's speed along d
    if flag(gains, A_TANK):  # the force setpoint is the non-passive input: drawn from the tank
        fd *= tank_factor(z[start(gains, T_TANK)], scalar(gains, A_FLOOR), scalar(gains, A_BAND), vd,
                          scalar(gains, A_TSPEED))  # fmt: skip
        dz[start(gains, T_TANK)] = -fd * vd
    else:
        dz[start(gains, T_TANK)] = 0.0
    rp, rv, ra = 0, 6, 12  # the pose reference's blocks: [p, r | v, w | a, alpha]
    for i in range(18):
        r2[i] = ref[i]
    for i in range(3):  # the outer loop: the virtual position's dynamics
        acc = F[i] + fd * d[i] - Da[i] * (va[i] - ref[rv + i]) - Ka[i] * (xa[i] - ref[rp + i])
        dxa[i] = va[i]
        dva[i] = ref[ra + i] + acc / ma
        r2[rp + i], r2[rv + i], r2[ra + i] = xa[i], va[i], dva[i]
    pose_error(q, mp, spec, r2, integer(gains, A_ERR), mat(work, gains, B_R, 3, 3), mat(work, gains, B_RD, 3, 3),
               vec(work, gains, B_X), e)  # fmt: skip
    jacobian_velocity(J, dq, r2, de)
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc -= K[6 * i + j] * e[j] + D[6 * i + j] * de[j]
        s[i] = acc
    model[kt.GRAVITY](q, mp, u)
    add_transpose_times(J, s, u)
    if flag(gains, A_NS):
        y = vec(work, gains, B_Y)
        posture(q, dq, gains, A_KNS, A_DNS, A_QNS, y)
        null_space_torque(J, y, A, s, scalar(gains, A_LAM), u)
    observer_rate(q, dq, u, r, model, mp, M, vec(work, gains, B_H), dz_p)


def _per_axis(name, v, allow_zero) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.size == 1:
        a = np.full(3, a[0])
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a < 0) or (not allow_zero and np.any(a == 0)):
        raise InputError(f"{name}: expected a number {'>=' if allow_zero else '>'} 0 or three (N/m, N s/m), "
                         f"got {v!r}")  # fmt: skip
    return a


@law("admittance", required=("K",),
     optional=("D", "damping_ratio", "M_a", "D_a", "K_a", "force", "direction", "K_o", "lam", "frame", "error",
               "q_ns", "K_ns", "D_ns", "ns_damping", "tank_energy", "tank_floor", "tank_band", "tank_speed"),
     keys={"K": ("gain", "6 x 6 stiffness of the inner impedance [N/m, N m/rad], position rows first"),
           "D": ("gain", "6 x 6 damping of the inner impedance [N s/m, N m s/rad]"),
           "damping_ratio": ("positive", "D = 2 zeta K^(1/2) (default 1)"),
           "M_a": ("positive", "the admittance's mass (kg, default 2)"),
           "D_a": ("vector", "its damping per world axis (N s/m, default 200)"),
           "K_a": ("vector", "its stiffness toward the reference per world axis (N/m, default 300; 0: free)"),
           "force": ("number", "a force f_d (N, default 0) applied along direction"),
           "direction": ("vector", "the unit direction of f_d (world, default [0, 0, -1])"),
           "tank_energy": ("positive", "an energy tank for the force setpoint: its initial energy (J)"),
           **_OBSERVER_KEYS})  # fmt: skip
class Admittance(_ObserverLaw):
    """Admittance control, the way UR and industrial arms are driven: an outer loop turns
    the measured force (the law's own momentum observer, as :class:`ForceImpedance`)
    into a virtual position, a mass-damper-spring driven by it, which an inner Cartesian
    impedance tracks (:func:`admittance_law`; docs/contact.md).

    Parameters
    ----------
    model : UrdfRobot
    K, D / damping_ratio : the inner impedance (stiff: it tracks the virtual position)
    M_a : kg (default 2); D_a, K_a : per world axis, N s/m (default 200) and N/m (default
        300; 0 along an axis leaves it free, so a force there is held: f_d with K_a = 0
        along d presses with f_d)
    force, direction : f_d N >= 0 along the unit d (world; default 0 along [0, 0, -1])
    K_o, lam, frame, tool, error, q_ns, K_ns, D_ns, ns_damping : as ForceImpedance
    """

    law_kernel = staticmethod(admittance_law)
    lyapunov_kernel = None
    layout = ADMITTANCE_LAYOUT
    equation = "admittance with an inner impedance and a momentum observer (issue 44)"
    name = "admittance"

    def __init__(self, model, K, D=None, damping_ratio=None, M_a=2.0, D_a=200.0, K_a=300.0, force=0.0,
                 direction=(0.0, 0.0, -1.0), K_o=100.0, lam=0.01, frame=None, tool=None, error="quaternion",
                 q_ns=None, K_ns=None, D_ns=None, ns_damping=0.2, tank_energy=None, tank_floor=None,
                 tank_band=None, tank_speed=1e-3):  # fmt: skip
        super().__init__(_urdf(model))
        spec = self._common(model, frame, tool, error, q_ns, K_ns, D_ns)
        self.K = gain_matrix("K", K, 6)
        self.D = damping_from("D", self.K, D, damping_ratio)
        self.M_a = positive_scalar("M_a", M_a)
        self.D_a, self.K_a = _per_axis("D_a", D_a, False), _per_axis("K_a", K_a, True)
        f = number("force", force, "a number of newtons >= 0")
        if not (math.isfinite(f) and f >= 0):
            raise InputError(f"force: expected a number of newtons >= 0, got {f:g}")
        self.force = f
        E0, floor, band = self._settings(direction, K_o, tank_energy, tank_floor, tank_band, tank_speed, lam=lam,
                                         ns_damping=ns_damping)  # fmt: skip
        self._spec, d = spec, self.direction
        self._pack({"n": model.n}, frame=spec, K=self.K, D=self.D, M_a=self.M_a, D_a=self.D_a, K_a=self.K_a,
                   direction=d, f_d=f, K_o=self.K_o, lam=self.lam, K_ns=self.K_ns, D_ns=self.D_ns, q_ns=self.q_ns,
                   ns_damping=self.ns_damping, error=ERRORS.index(error), null_space=self.null_space,
                   tank=self.tank, tank_floor=floor, tank_band=band, tank_speed=self.tank_speed)  # fmt: skip
        self.z0 = self.state_vector(tank=E0)

    def initial_state(self, q0, dq0) -> np.ndarray:
        """The observer from the arm's momentum M^(q0) dq0, the virtual position at the
        frame's position at q0 and at rest."""
        R, x = np.empty((3, 3)), np.empty(3)
        q0 = np.ascontiguousarray(q0, dtype=float)
        chain.chain_frame_pose(q0, self.model.kernel_params(), self._spec, R, x)
        return self._start(q0, dq0, x_a=x)

    def records(self, result, plant) -> dict:
        """The observer's and the tank's records (:class:`_ObserverLaw`), and the
        virtual position ``x_a`` (N, 3) m."""
        out = super().records(result, plant)
        if "momentum" in result.states and result.t.shape[0]:
            out["x_a"] = result.states["x_a"].copy()
        return out

    def describe(self) -> dict:
        out = super().describe()
        out.update(M_a=self.M_a, D_a=self.D_a.tolist(), K_a=self.K_a.tolist(), force=self.force)
        return out
