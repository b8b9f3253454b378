"""Why a fixed-step run diverged: the loop linearized at its start, and the step
limits of the schemes that ran it.

A run of ``mode="zoh"`` or ``mode="rk4"`` that stops as ``diverged`` is looked at
here (by ``simulate``) at up to eight of the states it kept. The closed loop is
linearized at each, the law (its u and its dz) by forward differences of its
compiled kernel in y = [q, dq, z], and the plant from its inertia M, damping D and
gravity gradient K_g:

    A_c = [[0, I, 0], [M^-1 (G_q - K_g), M^-1 (G_d - D), M^-1 G_z], [dz/dq, dz/ddq, dz/dz]],
    G_q, G_d, G_z = du/dq, du/ddq, du/dz.

Where every eigenvalue of A_c has a negative real part, the continuous loop is
stable there and the divergence is the step's:

- ``zoh``: the digital loop. Over a period h the law's torque is held and z moves
  by forward Euler, so the sampled loop is x_{k+1} = (Phi + Gamma G_u) x_k for the
  plant and z_{k+1} = z_k + h dz_k, with Phi = exp(A_o h) and Gamma = int_0^h
  exp(A_o s) ds B of the open-loop plant (A_o = [[0, I], [-M^-1 K_g, -M^-1 D]],
  B = [0; M^-1]). A spectral radius above 1 means that no integrator of
  the plant can save it: a digital controller at this rate cannot hold these gains
  on this arm (Kd h / M above 2 for a pure damper). The remedies are a higher rate
  (the one where the radius falls to 1 is found by bisection) or
  ``plant_scheme="implicit"``, which lets the law's stiffness and damping act
  within the period as Drake's implicit PD does.
- ``zoh`` with a stable sampled loop: the plant's own RK4 sub-steps, where an
  eigenvalue lambda of A_o makes RK4's factor R(lambda h / substeps) grow beyond
  the exact exp(lambda h / substeps).
- ``rk4`` (the whole loop by RK4 at the controller rate): the same for A_c;
  ``mode="adaptive"`` or a higher rate is the remedy.

The result is a dict of numbers and a one-line message, or None where the
continuous loop is itself unstable at the start (the law or its gains, not the step).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

#: forward-difference step, relative to max(1, |y_j|) (as the implicit scheme's)
FD_STEP = 1.4901161193847656e-08


def linearize(plant, controller, reference, t: float, q, dq, z) -> dict:
    """The closed loop's pieces at (t, q, dq, z), y = [q, dq, z] (ny = 2n + nz): the
    law's Gu = du/dy (n, ny) and Gz = d(dz)/dy (nz, ny) by forward differences, the
    plant's M, D, K_g (n, n), and the matrices of the module docstring: Ac (ny, ny),
    the open-loop plant Ao (2n, 2n) and B (2n, n). (Gq and Gd are Gu's q and dq
    blocks.)"""
    n = plant.n
    q, dq, z = (np.asarray(v, float) for v in (q, dq, z))
    nz = z.size
    ref = reference(t)
    y0 = np.concatenate([q, dq, z])

    def law(y):
        qq, vv, zz = y[:n], y[n : 2 * n], y[2 * n :]
        if controller.needs_measurement:
            x, dx = plant.fkine(qq), plant.jacobian(qq) @ vv
        else:
            x = dx = np.zeros(plant.m)
        u, dz = controller.law(t, qq, vv, x, dx, zz, ref)
        return np.asarray(u, float), np.asarray(dz, float)

    u0, dz0 = law(y0)
    ny = y0.size
    Gu, Gz = np.empty((n, ny)), np.empty((nz, ny))
    Kg = np.empty((n, n))
    g0 = plant.gravity(q)
    for j in range(ny):
        y = y0.copy()
        e = FD_STEP * max(1.0, abs(y[j]))
        y[j] += e
        u, dz = law(y)
        Gu[:, j], Gz[:, j] = (u - u0) / e, (dz - dz0) / e
        if j < n:
            Kg[:, j] = (plant.gravity(y[:n]) - g0) / e
    M, D = plant.inertia(q), plant.damping(q)
    Minv = np.linalg.inv(M)
    Z, eye = np.zeros((n, n)), np.eye(n)
    Ao = np.block([[Z, eye], [-Minv @ Kg, -Minv @ D]])
    B = np.vstack([Z, Minv])
    Ac = np.zeros((ny, ny))
    Ac[: 2 * n, : 2 * n] = Ao
    Ac[: 2 * n] += B @ Gu
    Ac[2 * n :] = Gz
    return {"Gq": Gu[:, :n], "Gd": Gu[:, n : 2 * n], "Gu": Gu, "Gz": Gz, "M": M, "D": D,
            "Kg": Kg, "Ac": Ac, "Ao": Ao, "B": B}  # fmt: skip


def sampled_radius(lin: dict, h: float) -> float:
    """The spectral radius of the digital loop over one period h s: the plant's exact
    step with u_k = Gu y_k held, and z by forward Euler, z_{k+1} = z_k + h Gz y_k
    (the linearized :func:`~manipctl.simulate.integrators.controller_period`)."""
    Ao, B, Gu, Gz = lin["Ao"], lin["B"], lin["Gu"], lin["Gz"]
    m, k, ny = Ao.shape[0], B.shape[1], Gu.shape[1]
    aug = np.zeros((m + k, m + k))
    aug[:m, :m], aug[:m, m:] = Ao, B
    E = expm(aug * h)
    F = np.eye(ny)
    F[:m, :m] = E[:m, :m]
    F[:m] += E[:m, m:] @ Gu
    F[m:] += h * Gz
    return float(np.max(np.abs(np.linalg.eigvals(F))))


def rk4_amplification(eigs: np.ndarray, h: float) -> float:
    """max |R(lambda h)| over the eigenvalues, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24
    (RK4's amplification factor: above 1, the steps grow)."""
    zz = np.asarray(eigs) * h
    return float(np.max(np.abs(1 + zz + zz**2 / 2 + zz**3 / 6 + zz**4 / 24)))


def rk4_excess(eigs: np.ndarray, h: float) -> float:
    """How much RK4's steps grow beyond the exact solution's over h: max over the
    eigenvalues of |R(lambda h)| - max(1, |exp(lambda h)|) (above 0: an integration
    instability; a mode that grows in the exact solution too is the loop's own)."""
    zz = np.asarray(eigs) * h
    r = np.abs(1 + zz + zz**2 / 2 + zz**3 / 6 + zz**4 / 24)
    return float(np.max(r - np.maximum(1.0, np.abs(np.exp(zz)))))


#: a radius or factor counts as above 1 only beyond this (rounding, zero modes)
GROWTH_TOL = 1e-6


def _stable_rate(radius, h: float) -> float:
    """The lowest rate (Hz) at which ``radius(period) <= 1``, by bisection below h."""
    lo, hi = h * 1e-4, h  # radius(lo) <= 1 is checked by the caller's bracket
    if radius(lo) > 1.0:
        return float("nan")
    for _ in range(40):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if radius(mid) <= 1.0 else (lo, mid)
    return float(1.0 / lo)


def _at(plant, controller, reference, t, y, mode, rate_hz, substeps, plant_scheme) -> dict | None:
    """The step's verdict at one state (t, y): numbers, or None (stable there, or the
    loop's own growth)."""
    n = plant.n
    try:
        lin = linearize(plant, controller, reference, t, y[:n], y[n : 2 * n], y[2 * n :])
        eig_c = np.linalg.eigvals(lin["Ac"])
    except (np.linalg.LinAlgError, ValueError, FloatingPointError):
        return None
    if not np.all(np.isfinite(eig_c)):
        return None
    fastest = float(np.abs(eig_c).max())
    if eig_c.real.max() > GROWTH_TOL * max(1.0, fastest):  # the loop's own growth
        return None
    h = 1.0 / rate_hz
    base = {"t": float(t), "fastest_pole": fastest, "period": h, "fastest_pole_times_period": fastest * h}
    if mode == "zoh":
        rho = sampled_radius(lin, h)
        if rho > 1.0 + GROWTH_TOL:
            rate = _stable_rate(lambda p: sampled_radius(lin, p) - GROWTH_TOL, h)
            return {**base, "cause": "sampling", "sampled_radius": rho, "stable_rate_hz": rate}
        eig_o = np.linalg.eigvals(lin["Ao"])
        if plant_scheme == "rk4" and rk4_excess(eig_o, h / substeps) > GROWTH_TOL:
            need = substeps
            while rk4_excess(eig_o, h / need) > GROWTH_TOL and need < 10**6:
                need *= 2
            return {**base, "cause": "rk4_substep", "plant_fastest_mode": float(np.abs(eig_o).max()),
                    "rk4_amplification": rk4_amplification(eig_o, h / substeps), "substeps_needed": need}  # fmt: skip
        return None
    if rk4_excess(eig_c, h) > GROWTH_TOL:
        rate = _stable_rate(lambda p: 1.0 + rk4_excess(eig_c, p) - GROWTH_TOL, h)
        return {**base, "cause": "rk4_step", "rk4_amplification": rk4_amplification(eig_c, h),
                "stable_rate_hz": rate}  # fmt: skip
    return None


#: the recorded states at which a diverged run is looked at (evenly over what it kept,
#: without its last two, which may be blowing up)
LOOKS = 8


def diagnose(plant, controller, reference, T, Y, *, mode: str, rate_hz: float, substeps: int = 1,
             plant_scheme: str = "rk4") -> dict | None:  # fmt: skip
    """Why a fixed-step run that kept the samples (T, Y) diverged (module docstring):
    ``{"cause", "message", ...numbers}``, the worst verdict over up to ``LOOKS``
    recorded states (the rate named is the highest any of them needs: a lower
    bound, since the loop is only looked at there), or None where none finds the
    step unstable (or the scheme is implicit: its step is stable where the loop is)."""
    if plant_scheme in ("implicit", "semi-implicit"):
        return None
    T, Y = np.asarray(T, float), np.asarray(Y, float)
    last = max(len(T) - 3, 0)
    picks = sorted({int(round(i)) for i in np.linspace(0, last, min(LOOKS, last + 1))})
    found = [d for i in picks if np.all(np.isfinite(Y[i]))
             for d in [_at(plant, controller, reference, T[i], Y[i], mode, rate_hz, substeps, plant_scheme)]
             if d is not None]  # fmt: skip
    if not found:
        return None
    d = max(found, key=lambda v: (v["cause"] != "rk4_substep", v.get("stable_rate_hz", 0.0),
                                  v.get("substeps_needed", 0)))  # fmt: skip
    h, fastest, where = d["period"], d["fastest_pole"], f"at t = {d['t']:.4g} s"
    if d["cause"] == "sampling":
        d["message"] = (
            f"the digital loop is unstable at {rate_hz:g} Hz: with the torque held for {h * 1e3:.3g} ms "
            f"the sampled loop's spectral radius is {d['sampled_radius']:.3g} > 1 {where}, though the "
            f"continuous loop is stable there (its fastest pole {fastest:.3g} 1/s times the period is "
            f"{fastest * h:.3g}); no plant integrator changes that. Remedy: plant_scheme = 'implicit' "
            "(the law's stiffness and damping act within the period, as Drake's implicit PD gains do), "
            f"or rate_hz above {np.ceil(d['stable_rate_hz'] / 10) * 10:.0f} at least (the loop "
            "linearized where it was looked at)")
    elif d["cause"] == "rk4_substep":
        d["message"] = (
            f"the plant's RK4 sub-steps are unstable: its fastest mode {d['plant_fastest_mode']:.3g} 1/s "
            f"over a sub-step of {h / substeps * 1e3:.3g} ms grows by {d['rk4_amplification']:.3g} a step "
            f"{where}. Remedy: substeps >= {d['substeps_needed']}, or plant_scheme = 'adaptive' or "
            "'implicit'")
    else:
        d["message"] = (
            f"RK4 at {rate_hz:g} Hz is unstable on this loop: its fastest pole {fastest:.3g} 1/s times "
            f"the step {h * 1e3:.3g} ms is {fastest * h:.3g} {where}, outside RK4's region (a step "
            f"grows by {d['rk4_amplification']:.3g}). Remedy: mode = 'adaptive' or 'auto', or rate_hz "
            f"above {np.ceil(d['stable_rate_hz'] / 10) * 10:.0f} at least")
    return d
