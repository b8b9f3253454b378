"""Why a fixed-step run diverged: the loop linearized at its start, and the step
limits of the schemes that ran it.

A run of ``mode="zoh"`` or ``mode="rk4"`` that stops as ``diverged`` is looked at
here (by ``simulate``) at the state it started from. The closed loop is linearized
there, the law by forward differences of its compiled kernel and the plant from
its inertia M, damping D and gravity gradient K_g:

    d/dt [dq_e; ddq_e] = A_c [q_e; dq_e],
    A_c = [[0, I], [M^-1 (G_q - K_g), M^-1 (G_d - D)]],   G_q = du/dq, G_d = du/ddq.

Where every eigenvalue of A_c has a negative real part, the continuous loop is
stable there and the divergence is the step's:

- ``zoh``: the digital loop. Over a period h the law's torque is held, so the
  sampled loop is x_{k+1} = (Phi + Gamma [G_q G_d]) x_k, with Phi = exp(A_o h) and
  Gamma = int_0^h exp(A_o s) ds B of the open-loop plant (A_o = [[0, I], [-M^-1 K_g,
  -M^-1 D]], B = [0; M^-1]). A spectral radius above 1 means that no integrator of
  the plant can save it: a digital controller at this rate cannot hold these gains
  on this arm (Kd h / M above 2 for a pure damper). The remedies are a higher rate
  (the one where the radius falls to 1 is found by bisection) or
  ``plant_scheme="implicit"``, which lets the law's stiffness and damping act
  within the period as Drake's implicit PD does.
- ``zoh`` with a stable sampled loop: the plant's own RK4 sub-steps, where an
  eigenvalue lambda of A_o puts lambda h / substeps outside RK4's stability region.
- ``rk4`` (the whole loop by RK4 at the controller rate): lambda h of A_c outside
  RK4's region; ``mode="adaptive"`` or a higher rate is the remedy.

The result is a dict of numbers and a one-line message, or None where the
continuous loop is itself unstable at the start (the law or its gains, not the step).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

#: forward-difference step, relative to max(1, |y_j|) (as the implicit scheme's)
FD_STEP = 1.4901161193847656e-08


def linearize(plant, controller, reference, t: float, q, dq, z) -> dict:
    """The closed loop's pieces at (t, q, dq, z): the law's G_q, G_d (n, n) N m/rad
    and N m s/rad, the plant's M, D, K_g (n, n), and A_c (2n, 2n) of the module
    docstring."""
    n = plant.n
    q, dq, z = (np.asarray(v, float) for v in (q, dq, z))
    ref = reference(t)

    def u(qq, vv):
        if controller.needs_measurement:
            x, dx = plant.fkine(qq), plant.jacobian(qq) @ vv
        else:
            x = dx = np.zeros(plant.m)
        return controller.law(t, qq, vv, x, dx, z, ref)[0]

    u0 = u(q, dq)
    G = np.empty((n, 2 * n))
    Kg = np.empty((n, n))
    g0 = plant.gravity(q)
    for j in range(2 * n):
        y = np.concatenate([q, dq])
        e = FD_STEP * max(1.0, abs(y[j]))
        y[j] += e
        G[:, j] = (u(y[:n], y[n:]) - u0) / e
        if j < n:
            Kg[:, j] = (plant.gravity(y[:n]) - g0) / e
    M, D = plant.inertia(q), plant.damping(q)
    Minv = np.linalg.inv(M)
    Gq, Gd = G[:, :n], G[:, n:]
    Ac = np.block([[np.zeros((n, n)), np.eye(n)], [Minv @ (Gq - Kg), Minv @ (Gd - D)]])
    Ao = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ Kg, -Minv @ D]])
    B = np.vstack([np.zeros((n, n)), Minv])
    return {"Gq": Gq, "Gd": Gd, "M": M, "D": D, "Kg": Kg, "Ac": Ac, "Ao": Ao, "B": B}


def sampled_radius(lin: dict, h: float) -> float:
    """The spectral radius of the sampled loop Phi + Gamma [G_q G_d] at period h s."""
    Ao, B = lin["Ao"], lin["B"]
    m, k = Ao.shape[0], B.shape[1]
    aug = np.zeros((m + k, m + k))
    aug[:m, :m], aug[:m, m:] = Ao, B
    E = expm(aug * h)
    F = E[:m, :m] + E[:m, m:] @ np.hstack([lin["Gq"], lin["Gd"]])
    return float(np.max(np.abs(np.linalg.eigvals(F))))


def rk4_amplification(eigs: np.ndarray, h: float) -> float:
    """max |R(lambda h)| over the eigenvalues, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24
    (RK4's amplification factor: above 1, the steps grow)."""
    zz = np.asarray(eigs) * h
    return float(np.max(np.abs(1 + zz + zz**2 / 2 + zz**3 / 6 + zz**4 / 24)))


def _stable_rate(radius, h: float) -> float:
    """The lowest rate (Hz) at which ``radius(period) <= 1``, by bisection below h."""
    lo, hi = h * 1e-4, h  # radius(lo) <= 1 is checked by the caller's bracket
    if radius(lo) > 1.0:
        return float("nan")
    for _ in range(40):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if radius(mid) <= 1.0 else (lo, mid)
    return float(1.0 / lo)


def diagnose(plant, controller, reference, y0, *, mode: str, rate_hz: float, substeps: int = 1,
             plant_scheme: str = "rk4") -> dict | None:  # fmt: skip
    """Why a fixed-step run from ``y0`` = [q, dq, z] diverged (module docstring):
    ``{"cause", "message", ...numbers}``, or None where the continuous loop is not
    stable there (or the scheme is implicit: its step is stable wherever the loop is)."""
    n = plant.n
    y0 = np.asarray(y0, float)
    try:
        lin = linearize(plant, controller, reference, 0.0, y0[:n], y0[n : 2 * n], y0[2 * n :])
    except (np.linalg.LinAlgError, ValueError, FloatingPointError):
        return None
    eig_c = np.linalg.eigvals(lin["Ac"])
    if not np.all(np.isfinite(eig_c)) or eig_c.real.max() >= 0.0 or plant_scheme == "implicit":
        return None
    h = 1.0 / rate_hz
    fastest = float(np.abs(eig_c).max())
    base = {"fastest_pole": fastest, "period": h, "fastest_pole_times_period": fastest * h}
    if mode == "zoh":
        rho = sampled_radius(lin, h)
        if rho > 1.0:
            rate = _stable_rate(lambda p: sampled_radius(lin, p), h)
            return {**base, "cause": "sampling", "sampled_radius": rho, "stable_rate_hz": rate,
                    "message": (
                        f"the digital loop is unstable at {rate_hz:g} Hz: with the torque held "
                        f"for {h * 1e3:.3g} ms the sampled loop's spectral radius is {rho:.3g} > 1 "
                        f"at the start, though the continuous loop is stable there (its fastest "
                        f"pole {fastest:.3g} 1/s times the period is {fastest * h:.3g}); no plant "
                        "integrator changes that. Remedy: plant_scheme = 'implicit' (the law's "
                        "stiffness and damping act within the period, as Drake's implicit PD "
                        f"gains do), or rate_hz >= {np.ceil(rate / 10) * 10:.0f}")}  # fmt: skip
        eig_o = np.linalg.eigvals(lin["Ao"])
        amp = rk4_amplification(eig_o, h / substeps)
        if plant_scheme == "rk4" and amp > 1.0:
            need = substeps
            while rk4_amplification(eig_o, h / need) > 1.0 and need < 10**6:
                need *= 2
            return {**base, "cause": "rk4_substep", "rk4_amplification": amp,
                    "substeps_needed": need,
                    "message": (
                        f"the plant's RK4 sub-steps are unstable: the plant's fastest mode "
                        f"{np.abs(eig_o).max():.3g} 1/s over a sub-step of {h / substeps * 1e3:.3g} "
                        f"ms grows by {amp:.3g} a step. Remedy: substeps >= {need}, or "
                        "plant_scheme = 'adaptive' or 'implicit'")}  # fmt: skip
        return None
    amp = rk4_amplification(eig_c, h)
    if amp > 1.0:
        rate = _stable_rate(lambda p: rk4_amplification(eig_c, p), h)
        return {**base, "cause": "rk4_step", "rk4_amplification": amp, "stable_rate_hz": rate,
                "message": (
                    f"RK4 at {rate_hz:g} Hz is unstable on this loop: its fastest pole "
                    f"{fastest:.3g} 1/s times the step {h * 1e3:.3g} ms is {fastest * h:.3g}, "
                    f"outside RK4's region (a step grows by {amp:.3g}). Remedy: mode = "
                    f"'adaptive', or rate_hz >= {np.ceil(rate / 10) * 10:.0f}")}  # fmt: skip
    return None
