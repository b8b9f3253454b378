"""Properties 1-4 of the chapter, checked numerically for any Robot.

Each check evaluates an identity at random states and reports its worst residual,
relative to the size of the terms involved, against a tolerance:

- Property 1: M(q) symmetric and positive definite (the smallest eigenvalue is
  reported);
- Property 2: x^T (Mdot - 2C) x = 0, with Mdot from a finite difference of M(q)
  along dq (independent of C), and Mdot = C + C^T (the Christoffel form);
- Property 3: Y(q, dq, dq_r, ddq_r) theta_d = M ddq_r + C dq_r + D dq_r + g (Eq. 45),
  Z(q) phi = g(q) (Eq. 69), and inverse/forward dynamics agreeing;
- Property 4: Y_k(q, dq) theta_k = J(q) dq (Eq. 16), with J checked against a
  finite difference of the forward kinematics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError


@dataclass
class CheckRow:
    name: str
    property: str
    worst: float
    tolerance: float
    detail: str = ""

    @property
    def passed(self) -> bool:
        return bool(np.isfinite(self.worst) and self.worst <= self.tolerance)


@dataclass
class CheckReport:
    robot: str
    n_states: int
    rows: list
    min_eigenvalue: float

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.rows)


def _derivative(f, h):
    """d/ds f(s) at s = 0: central differences at h and h/2, Richardson-extrapolated
    (error O(h^4))."""
    d1 = (f(h) - f(-h)) / (2 * h)
    d2 = (f(h / 2) - f(-h / 2)) / h
    return (4 * d2 - d1) / 3


def _mdot(robot, q, dq, h=1e-3):
    """dM/dt along dq, independent of C."""
    return _derivative(lambda s: robot.inertia(q + s * dq), h)


def _jac_fd(robot, q, h=1e-4):
    """dh/dq column by column."""
    return np.column_stack(
        [_derivative(lambda s, e=e: robot.fkine(q + s * e), h) for e in np.eye(robot.n)]
    )


def check_properties(robot, n_states: int = 100, seed: int = 0, tol: float = 1e-9) -> CheckReport:
    """Check Properties 1-4 of ``robot`` at ``n_states`` random states.

    States: q uniform in [-pi, pi]^n; dq, dq_r, ddq_r, x standard normal times 2.
    Residuals are relative: each is divided by the size of the terms it compares.
    The finite-difference checks (Mdot, J) use ``max(tol, 1e-7)``.
    """
    if int(n_states) < 1:
        raise InputError(f"n_states: expected an integer >= 1, got {n_states}")
    rng = np.random.default_rng(seed)
    n = robot.n
    theta = np.asarray(robot.dynamic_params)
    theta_k = np.asarray(robot.kinematic_params)
    phi = np.asarray(robot.gravity_params)
    worst = {k: 0.0 for k in ("sym", "pd", "skew", "christoffel", "Y", "Z", "id", "Yk", "J", "Ykd")}
    min_eig = np.inf
    fd_tol = max(tol, 1e-7)
    for _ in range(int(n_states)):
        q = rng.uniform(-np.pi, np.pi, n)
        dq, dq_r, ddq_r, x = (2 * rng.standard_normal(n) for _ in range(4))
        M = robot.inertia(q)
        C = robot.coriolis(q, dq)
        D = robot.damping(q)
        g = robot.gravity(q)
        scale_M = np.abs(M).max()
        worst["sym"] = max(worst["sym"], np.abs(M - M.T).max() / scale_M)
        eig = np.linalg.eigvalsh(0.5 * (M + M.T))
        min_eig = min(min_eig, eig.min())
        worst["pd"] = max(worst["pd"], 0.0 if eig.min() > 0 else 1.0)
        Md = _mdot(robot, q, dq)
        skew = x @ (Md - 2 * C) @ x
        # the scale of Mdot is |M| |dq|: it keeps the ratio honest when Mdot and C vanish
        md_scale = scale_M * np.abs(dq).max()
        denom = (x @ x) * (np.abs(Md).max() + 2 * np.abs(C).max() + md_scale + 1e-300)
        worst["skew"] = max(worst["skew"], abs(skew) / denom)
        worst["christoffel"] = max(
            worst["christoffel"],
            np.abs(Md - C - C.T).max() / (np.abs(Md).max() + np.abs(C).max() + md_scale + 1e-300),
        )
        Y = robot.regressor(q, dq, dq_r, ddq_r)
        rhs = M @ ddq_r + C @ dq_r + D @ dq_r + g
        worst["Y"] = max(worst["Y"], np.abs(Y @ theta - rhs).max() / (np.abs(rhs).max() + 1e-300))
        Z = robot.gravity_regressor(q)
        worst["Z"] = max(worst["Z"], np.abs(Z @ phi - g).max() / (np.abs(g).max() + 1e-300))
        u = robot.inverse_dynamics(q, dq, ddq_r)
        ddq = robot.forward_dynamics(q, dq, u)
        worst["id"] = max(worst["id"], np.abs(ddq - ddq_r).max() / (np.abs(ddq_r).max() + 1e-300))
        J = robot.jacobian(q)
        Yk = robot.kinematic_regressor(q, dq)
        Jdq = J @ dq
        worst["Yk"] = max(
            worst["Yk"], np.abs(Yk @ theta_k - Jdq).max() / (np.abs(Jdq).max() + 1e-300)
        )
        worst["J"] = max(
            worst["J"], np.abs(_jac_fd(robot, q) - J).max() / (np.abs(J).max() + 1e-300)
        )
        Ykd = robot.kinematic_regressor_dot(q, dq, x)
        Ykd_fd = _derivative(
            lambda h, q=q, dq=dq, x=x: robot.kinematic_regressor(q + h * dq, x), 1e-4
        )
        worst["Ykd"] = max(
            worst["Ykd"], np.abs(Ykd - Ykd_fd).max() / (np.abs(Ykd_fd).max() + 1e-300)
        )
    rows = [
        CheckRow("M = M^T", "1", worst["sym"], tol),
        CheckRow("M > 0", "1", worst["pd"], 0.0, f"smallest eigenvalue {min_eig:.4g} kg m^2"),
        CheckRow("x^T (Mdot - 2C) x = 0", "2", worst["skew"], fd_tol, "Mdot by finite differences"),
        CheckRow("Mdot = C + C^T", "2", worst["christoffel"], fd_tol, "Christoffel form (Eq. 6)"),
        CheckRow("Y theta = M ddq_r + C dq_r + D dq_r + g", "3", worst["Y"], tol, "Eq. 45"),
        CheckRow("Z phi = g", "3", worst["Z"], tol, "Eq. 69"),
        CheckRow("forward(inverse(ddq)) = ddq", "3", worst["id"], tol),
        CheckRow("Y_k theta_k = J dq", "4", worst["Yk"], tol, "Eq. 16"),
        CheckRow("J = dh/dq", "4", worst["J"], fd_tol, "finite differences of Eq. 13"),
        CheckRow(
            "d/dt Y_k(q, v) along dq", "4", worst["Ykd"], fd_tol, "finite differences (Eq. 84)"
        ),
    ]
    return CheckReport(repr(robot), int(n_states), rows, float(min_eig))


def random_two_link_arm(rng: np.random.Generator):
    """A random valid TwoLinkArm (masses 0.5-20 kg, lengths 0.05-2 m, lc in (0, l],
    damping 0-5 N m s/rad, g 0-20 m/s^2)."""
    from .two_link import TwoLinkArm

    l1, l2 = rng.uniform(0.05, 2.0, 2)
    return TwoLinkArm(
        m1=rng.uniform(0.5, 20),
        m2=rng.uniform(0.5, 20),
        l1=l1,
        l2=l2,
        lc1=l1 * rng.uniform(0.05, 1.0),
        lc2=l2 * rng.uniform(0.05, 1.0),
        d1=rng.uniform(0, 5),
        d2=rng.uniform(0, 5),
        g=rng.uniform(0, 20),
    )
