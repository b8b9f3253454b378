"""The plain SciPy solve_ivp + NumPy closed loops that the benchmarks time manipctl
against (run.py, work_precision.py): what a user would otherwise write, for the
chapter's two-link arm. A module of its own below both, so neither imports the other.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp


def _regressor(q, dq, dqr, ddqr):
    """Example 2: Y (2, 7) of Eq. 45, in NumPy."""
    c1, c2, s2, c12 = np.cos(q[0]), np.cos(q[1]), np.sin(q[1]), np.cos(q[0] + q[1])
    return np.array(
        [
            [
                ddqr[0],
                ddqr[1],
                c2 * (2 * ddqr[0] + ddqr[1]) - s2 * (dq[1] * dqr[0] + (dq[0] + dq[1]) * dqr[1]),
                dqr[0],
                0.0,
                c1,
                c12,
            ],
            [0.0, ddqr[0] + ddqr[1], c2 * ddqr[0] + s2 * dq[0] * dqr[0], 0.0, dqr[1], 0.0, c12],
        ]
    )


def _eq107(t):
    """q_d, dq_d, ddq_d of Eq. 107, in NumPy."""
    qd = np.array([0.1 + 0.1 * t + 0.2 * np.sin(t), 0.1 + 0.1 * t + 0.2 * np.cos(t)])
    dqd = np.array([0.1 + 0.2 * np.cos(t), 0.1 - 0.2 * np.sin(t)])
    ddqd = np.array([-0.2 * np.sin(t), -0.2 * np.cos(t)])
    return qd, dqd, ddqd


# --- the baseline: the chapter's arm and laws in plain NumPy ---------------------
def _arm(p):
    m1, m2, l1, l2, lc1, lc2, d1, d2, g = p

    def M(q):
        h = m2 * l1 * lc2
        c2 = np.cos(q[1])
        m22 = 4 / 3 * m2 * lc2**2
        return np.array(
            [
                [4 / 3 * m1 * lc1**2 + m22 + m2 * l1**2 + 2 * h * c2, m22 + h * c2],
                [m22 + h * c2, m22],
            ]
        )

    def C(q, dq):
        h = m2 * l1 * lc2 * np.sin(q[1])
        return np.array([[-h * dq[1], -h * (dq[0] + dq[1])], [h * dq[0], 0.0]])

    def G(q):
        c12 = np.cos(q[0] + q[1])
        return np.array(
            [(m1 * lc1 + m2 * l1) * g * np.cos(q[0]) + m2 * lc2 * g * c12, m2 * lc2 * g * c12]
        )

    def J(q):
        s1, c1, s12, c12 = np.sin(q[0]), np.cos(q[0]), np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
        return np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])

    def fk(q):
        return np.array(
            [
                l1 * np.cos(q[0]) + l2 * np.cos(q[0] + q[1]),
                l1 * np.sin(q[0]) + l2 * np.sin(q[0] + q[1]),
            ]
        )

    return M, C, np.diag([d1, d2]), G, J, fk


def baseline(sc, method="RK45", rtol=None, atol=None):
    """A SciPy + NumPy closed loop for scenario ``sc``; returns a callable that runs it
    (``method`` one of solve_ivp's; the tolerances default to the scenario's)."""
    M, C, D, G, J, fk = _arm(sc.plant.params)
    _, _, _, Gh, Jh, _ = _arm(sc.model.params)
    ctrl = sc.controller()  # its gain matrices, as the law's constructor built them
    a = {k: getattr(ctrl, k) for k in ("Kp", "Kv", "Ki", "Ks", "L") if hasattr(ctrl, k)}
    target = sc.reference(0.0)[:2]
    law = sc.law

    def rhs(t, y):
        q, dq = y[:2], y[2:4]
        if law == "pd-gravity":
            u = -a["Kv"] @ dq - a["Kp"] @ (q - target) + Gh(q)
            dz = np.zeros(0)
        elif law == "pid-gravity":
            e = q - target
            u = -a["Kv"] @ dq - a["Kp"] @ e - a["Ki"] @ y[4:] + Gh(q)
            dz = e
        elif law == "slotine-li":  # Eq. 39-47
            lam = ctrl.lam
            qd, dqd, ddqd = _eq107(t)
            dqr = dqd - lam * (q - qd)
            ddqr = ddqd - lam * (dq - dqd)
            s = dq - dqr
            Y = _regressor(q, dq, dqr, ddqr)
            u = -a["Ks"] @ s + Y @ y[4:]
            dz = -a["L"] @ (Y.T @ s)
        elif law == "adaptive-gravity":  # Eq. 37-38
            alpha, gam = ctrl.alpha, ctrl.level
            e = q - target
            c12 = np.cos(q[0] + q[1])
            Z = np.array([[np.cos(q[0]), c12], [0.0, c12]])
            u = -a["Kv"] @ dq - a["Kp"] @ e + Z @ y[4:]
            dz = -a["L"] @ (Z.T @ (dq + alpha * gam * np.tanh(e / gam)))
        else:  # task-pd-gravity
            x, dx = fk(q), J(q) @ dq
            u = -Jh(q).T @ (a["Kv"] @ dx + a["Kp"] @ (x - target)) + Gh(q)
            dz = np.zeros(0)
        ddq = np.linalg.solve(M(q), u - (C(q, dq) + D) @ dq - G(q))
        return np.concatenate([dq, ddq, dz])

    z0 = ctrl.z0
    y0 = np.concatenate([sc.q0, sc.dq0, z0])
    T = sc.sim["t_final"]
    dt = sc.sim.get("dt_out", 0.01)
    t_eval = np.linspace(0, T, int(round(T / dt)) + 1)
    rtol = sc.sim.get("rtol", 1e-10) if rtol is None else rtol
    atol = sc.sim.get("atol", 1e-10) if atol is None else atol

    def run():
        return solve_ivp(rhs, (0, T), y0, method=method, rtol=rtol, atol=atol, t_eval=t_eval)

    return run
