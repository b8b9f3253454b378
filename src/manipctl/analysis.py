"""Closed-form and numerical predictions that the simulations are checked against."""

from __future__ import annotations

import numpy as np


def setpoint_offset(plant, model, Kp, q_d, *, desired_gravity: bool = False, tol: float = 1e-14):
    """The steady-state offset q~ = q - q_d of PD plus estimated gravity.

    At rest, Eq. 3 with Eq. 20 (g^ from the controller's ``model``) gives::

        Kp q~ = g^(q_d + q~) - g(q_d + q~)

    (with ``desired_gravity``, Eq. 34: ``Kp q~ = g^(q_d) - g(q_d + q~)``). This solves
    it by Powell's hybrid method from q~ = 0, then polishes with Newton steps.

    Parameters
    ----------
    plant, model : Robot
    Kp : (n, n) or scalar
    q_d : (n,) rad

    Returns
    -------
    (n,) rad, the offset. Raises ``RuntimeError`` if no root is found.
    """
    from scipy.optimize import root  # here: SciPy's optimizers cost 0.5 s at import

    q_d = np.asarray(q_d, dtype=float)
    n = q_d.size
    Kp = np.asarray(Kp, dtype=float) * (np.eye(n) if np.ndim(Kp) == 0 else 1.0)

    def residual(e):
        q = q_d + e
        g_hat = model.gravity(q_d if desired_gravity else q)
        return Kp @ e - (g_hat - plant.gravity(q))

    sol = root(residual, np.zeros(n), method="hybr", tol=tol)
    e = sol.x
    for _ in range(5):  # Newton polish with a finite-difference Jacobian
        r = residual(e)
        if np.abs(r).max() < 1e-15:
            break
        h = 1e-7
        Jr = np.column_stack(
            [(residual(e + h * ei) - residual(e - h * ei)) / (2 * h) for ei in np.eye(n)]
        )
        e = e - np.linalg.solve(Jr, r)
    if not np.all(np.isfinite(e)) or np.abs(residual(e)).max() > 1e-10:
        raise RuntimeError("setpoint_offset: no equilibrium found")
    return e
