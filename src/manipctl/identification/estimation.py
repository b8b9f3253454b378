"""Estimation: filtering, differentiation, weighted least squares for the base
parameters, the consistent fit, validation, and the identified robot."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError, number
from .consistent import (
    _chol_params,
    _phi_link,
    _phi_link_jacobian,
    _pseudo_inertia,
    physically_consistent,
)
from .recording import Recording
from .regressor import stacked_regressor

#: the 10 standard parameters of one body, in the regressor's column order
STANDARD_NAMES = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


@dataclass
class Identification:
    """The result of :func:`identify`.

    Attributes
    ----------
    names : the base parameters, each named by the standard parameter whose column
        it keeps (it also carries the dependent ones: ``beta = K theta``)
    beta, std : (p_b,), the weighted-least-squares estimate and its standard deviation
    rel_std : (p_b,), std / abs(beta)
    cond : condition number of the weighted base regressor of the data
    sigma : (n,) N m, each joint's residual standard deviation (its weight is 1/sigma)
    phi : (11 n,) or None, the physically consistent standard parameters
    beta_consistent : (p_b,) or None, K phi
    samples : data samples used (after trimming and decimation)
    settings : the filter and decimation used
    """

    robot: object
    K: np.ndarray
    independent: np.ndarray
    names: list
    beta: np.ndarray
    std: np.ndarray
    rel_std: np.ndarray
    cond: float
    sigma: np.ndarray
    phi: np.ndarray | None
    beta_consistent: np.ndarray | None
    samples: int
    settings: dict = field(default_factory=dict)
    validation: dict | None = None
    validation_series: dict = field(default_factory=dict)

    @property
    def columns(self) -> np.ndarray:
        """(p,) where the standard parameters (phi) sit in the full row of 13 n: the
        11 n, then the Coulomb (11 n + j) and rotor (12 n + j) columns identified."""
        return self.robot._columns(self.friction == "coulomb", self.armature)

    @property
    def friction(self) -> str:
        return self.settings.get("friction", "viscous")

    @property
    def armature(self) -> bool:
        return bool(self.settings.get("armature", False))

    def _standard_robot(self):
        return self.robot.parametrized("standard", friction=self.friction == "coulomb", armature=self.armature)

    def base_regressor(self, q, dq, ddq) -> np.ndarray:
        """The base regressor stacked at N samples: (N n, p_b)."""
        return stacked_regressor(self._standard_robot(), q, dq, ddq)[:, self.independent]

    def predict(self, q, dq, ddq, consistent: bool = False) -> np.ndarray:
        """Torque (N, n) N m that the estimate predicts at the samples."""
        beta = self.beta_consistent if consistent else self.beta
        return (self.base_regressor(q, dq, ddq) @ beta).reshape(-1, self.robot.n)

    def robot_model(self):
        """A copy of the robot carrying the physically consistent estimate (every
        kernel: M, C, g, the regressor and the parameters the laws adapt)."""
        if self.phi is None:
            raise InputError("identification: no physically consistent estimate (consistent=False)")
        return self.robot.replace_standard_params(self.phi, self.columns)

    def summary(self) -> dict:
        out = {
            "robot": self.robot.info.get("source", ""),
            "n": self.robot.n,
            "p_b": len(self.beta),
            "cond": self.cond,
            "samples": self.samples,
            "sigma": self.sigma.tolist(),
            "settings": self.settings,
            "base": [
                {"name": nm, "value": float(b), "std": float(s), "rel_std": float(r),
                 **({"consistent": float(c)} if self.beta_consistent is not None else {})}
                for nm, b, s, r, c in zip(self.names, self.beta, self.std, self.rel_std,
                                          self.beta_consistent if self.beta_consistent
                                          is not None else self.beta, strict=True)
            ],  # fmt: skip
        }
        if self.phi is not None:
            out["standard_consistent"] = self.phi.tolist()
            out["standard_columns"] = self.columns.tolist()
        out["friction"] = self.friction_table()
        if self.validation is not None:
            out["validation"] = self.validation
        return out

    def friction_table(self) -> list:
        """Per joint: the viscous Fv (N m s/rad), and with ``friction="coulomb"`` the
        Coulomb Fc (N m), with ``armature`` the rotor inertia (kg m^2), each with its
        standard deviation where the base parameter is that column alone (else only
        the consistent value), and the consistent estimate; with ``friction="coulomb"``
        also ``coulomb_width``, the v_s (rad/s) of its tanh(dq / v_s)."""
        n = self.robot.n
        cols = self.columns
        kinds = [("viscous", 10 * n)] + ([("coulomb", 11 * n)] if self.friction == "coulomb" else []) \
            + ([("armature", 12 * n)] if self.armature else [])  # fmt: skip
        rows = []
        for j, joint in enumerate(self.robot.joint_names):
            row = {"joint": joint}
            for kind, start in kinds:
                c = int(np.flatnonzero(cols == start + j)[0])  # its column among the standard ones
                used = np.abs(self.K) > 1e-9
                alone = np.flatnonzero(used[:, c] & (used.sum(axis=1) == 1))
                if alone.size:
                    b = int(alone[0])
                    row[kind], row[f"{kind}_std"] = float(self.beta[b] / self.K[b, c]), float(self.std[b])
                if self.phi is not None:
                    row[f"{kind}_consistent"] = float(self.phi[c])
            if self.friction == "coulomb":
                row["coulomb_width"] = float(self.robot.friction["v_s"][j])
            rows.append(row)
        return rows

    def save(self, directory) -> Path:
        """Write ``identified.json`` (everything :func:`load_identified` needs)."""
        from ..io.writers import output_folder, write_json

        d = output_folder(directory)
        doc = dict(self.summary(), robot_spec=self.settings.get("robot_spec"),
                   K=self.K.tolist(), independent=self.independent.tolist())  # fmt: skip
        write_json(d / "identified.json", doc)
        return d


def _standard_names(robot, friction: bool = False, armature: bool = False) -> list[str]:
    names = [f"{j}.{s}" for j in robot.joint_names for s in STANDARD_NAMES]
    names += [f"{j}.damping" for j in robot.joint_names]
    names += [f"{j}.coulomb" for j in robot.joint_names] if friction else []
    return names + ([f"{j}.armature" for j in robot.joint_names] if armature else [])


def derivatives(rec: Recording, cutoff_hz: float = 10.0, order: int = 4):
    """(q, dq, ddq, u) filtered with one zero-phase Butterworth low-pass
    (``sosfiltfilt``), dq and ddq by central differences (``np.gradient``); a
    recorded dq is filtered and differentiated once."""
    import scipy.signal

    dt = rec.dt
    fs = 1.0 / dt
    if not (0 < cutoff_hz < 0.5 * fs):
        raise InputError(
            f"cutoff: expected a frequency between 0 and the Nyquist {0.5 * fs:g} Hz, got {cutoff_hz!r}"
        )
    sos = scipy.signal.butter(order, cutoff_hz, fs=fs, output="sos")
    # sosfiltfilt's default padding: the data must be longer than it
    zeros = min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    padlen = 3 * (2 * len(sos) + 1 - zeros)
    if len(rec.t) <= padlen:
        raise InputError(
            f"{rec.source}: t: the order-{order} zero-phase filter needs more than {padlen} "
            f"samples, got {len(rec.t)}"
        )
    filt = lambda x: scipy.signal.sosfiltfilt(sos, x, axis=0)  # noqa: E731
    q = filt(rec.q)
    dq = filt(rec.dq) if rec.dq is not None else np.gradient(q, dt, axis=0, edge_order=2)
    ddq = np.gradient(dq, dt, axis=0, edge_order=2)
    return q, dq, ddq, filt(rec.u)


def _prepared(rec: Recording, cutoff_hz: float, order: int, trim: float, step: int = 1):
    """(t, q, dq, ddq, u) of ``rec`` filtered and differentiated (:func:`derivatives`),
    ``trim`` s dropped at both ends (the filter's edges), every ``step``-th sample."""
    q, dq, ddq, u = derivatives(rec, cutoff_hz, order)
    edge = int(round(trim / rec.dt))
    if len(rec.t) - 2 * edge < 2:
        raise InputError(
            f"{rec.source}: t: {len(rec.t)} samples ({rec.t[-1] - rec.t[0]:g} s) leave nothing once "
            f"the filter's edges ({trim:g} s at each end) are dropped; expected a longer recording"
        )
    keep = slice(edge, len(rec.t) - edge, step)
    return rec.t[keep], q[keep], dq[keep], ddq[keep], u[keep]


def identify(
    data,
    robot,
    *,
    cutoff_hz: float = 10.0,
    order: int = 4,
    trim: float = 0.5,
    decimate: int | None = None,
    consistent: bool = True,
    validation=None,
    holdout: float = 0.0,
    prior=None,
    friction: str = "viscous",
    armature: bool = False,
    coulomb_width="fit",
) -> Identification:
    """Identify ``robot``'s base parameters from ``data`` (a Recording, or a path to
    a CSV or a saved run).

    Parameters
    ----------
    data : Recording or path
    robot : UrdfRobot, whose structure (kinematics, which joints) is trusted and
        whose inertial parameters are the unknowns
    cutoff_hz : the zero-phase low-pass (Hz) applied to q, dq and u
    trim : seconds dropped at each end (the filter's edges)
    decimate : keep every k-th sample after filtering; default fs / (2 cutoff), the
        Nyquist rate of the filtered band, so the residuals are close to independent
        and the standard deviations honest
    consistent : also fit the physically consistent estimate (log-Cholesky)
    validation : a Recording or path; its predicted-against-measured torque error
        goes into ``Identification.validation``
    holdout : a fraction in [0, 0.5): the last part of ``data`` kept out of the fit
        and validated on instead (when no ``validation`` is given)
    prior : (11 n,) standard parameters that start (and weakly regularize) the
        consistent fit (with the friction, (p,) in the order of
        ``Identification.columns``); default one 1 kg body with 0.01 kg m^2 per link
    friction : "viscous" (each joint's Fv dq, the default) or "coulomb" (also its
        Fc tanh(dq / v_s_j))
    armature : also each joint's rotor inertia (its column ddq_j)
    coulomb_width : "fit" (default), a number or (n,) rad/s: each joint's v_s_j.
        "fit" finds it per joint from the data (:func:`fit_coulomb_widths`: a 1-D
        search on the weighted residual); a number keeps it fixed (the robot's own is
        ``robot.friction["v_s"]``). The identified robot carries it.
    """
    rec = recording_for(data, robot, "identification needs a URDF robot (its regressor and base parameters)")
    if friction not in ("viscous", "coulomb"):
        raise InputError(f"friction: expected 'viscous' or 'coulomb', got {friction!r}")
    if not isinstance(armature, (bool, np.bool_)):
        raise InputError(f"armature: expected true or false, got {armature!r}")
    coulomb = friction == "coulomb"
    widths = None
    fit = isinstance(coulomb_width, str)
    if fit and coulomb_width != "fit":
        raise InputError(f"coulomb_width: expected 'fit' or velocities > 0 rad/s, got {coulomb_width!r}")
    if not fit and not coulomb:
        raise InputError("coulomb_width: goes with friction='coulomb' (the width of its tanh(dq / v_s))")
    if not fit:
        robot = robot.with_friction(v_s=coulomb_width)  # checked there (friction.v_s)
    if not (isinstance(holdout, (int, float)) and 0 <= holdout < 0.5):
        raise InputError(f"holdout: expected a fraction in [0, 0.5), got {holdout!r}")
    cutoff_hz, trim = checked_filter(cutoff_hz, order, trim, decimate)
    if holdout > 0 and validation is None:
        cut = int(round((1 - holdout) * len(rec.t)))
        validation = rec.part(slice(cut, None), source=f"{rec.source} (its last "
                              f"{100 * holdout:g} %, held out of the fit)")  # fmt: skip
        rec = rec.part(slice(0, cut))
    full = robot.parametrized("standard", friction=coulomb, armature=armature)
    base = robot.base_parameters(friction=coulomb, armature=armature)
    k = decimation(decimate, cutoff_hz, rec)
    _, q, dq, ddq, u = _prepared(rec, cutoff_hz, order, trim, k)
    N, n = q.shape
    if N * n <= base.rank:
        raise InputError(f"data: {N} samples after trimming and decimation; need more than "
                         f"{base.rank / n:.0f} for {base.rank} base parameters")  # fmt: skip
    W = stacked_regressor(full, q, dq, ddq)[:, base.independent]
    if coulomb and fit:
        cols = [np.flatnonzero(base.independent == 11 * n + j) for j in range(n)]
        if any(c.size == 0 for c in cols):  # a Coulomb level that the data cannot tell apart
            raise InputError("friction: a joint's Coulomb column is not a base parameter of this arm; "
                             "identify with coulomb_width set (a number)")  # fmt: skip
        widths = fit_coulomb_widths(W, u, dq, [int(c[0]) for c in cols], robot.friction["v_s"])
        robot = robot.with_friction(v_s=widths)
        full = robot.parametrized("standard", friction=coulomb, armature=armature)
        W = stacked_regressor(full, q, dq, ddq)[:, base.independent]
    beta, R, s2, sigma, cond = weighted_fit(W, u.ravel(), n, np.abs(u).max())
    Rinv = np.linalg.inv(R)
    std = np.sqrt(s2 * np.sum(Rinv**2, axis=1))
    names = [_standard_names(robot, coulomb, armature)[i] for i in base.independent]
    out = Identification(
        robot=robot, K=base.K, independent=base.independent, names=names, beta=beta, std=std,
        rel_std=std / np.maximum(np.abs(beta), 1e-300), cond=cond, sigma=sigma,
        phi=None, beta_consistent=None, samples=N,
        settings={"cutoff_hz": cutoff_hz, "order": order, "trim_s": trim, "decimate": k,
                  "source": rec.source, "robot_spec": robot.spec, "friction": friction,
                  "armature": bool(armature),
                  **({"coulomb_width": robot.friction["v_s"].tolist(),
                      "coulomb_width_fitted": widths is not None} if coulomb else {})},
    )  # fmt: skip
    if consistent:
        out.phi = _consistent(R / math.sqrt(s2), beta, base.K, n, prior, base.K.shape[1])
        out.beta_consistent = base.K @ out.phi
    if validation is not None:
        out.validation = validate(out, validation, cutoff_hz=cutoff_hz, order=order, trim=trim)
    return out


#: where fit_coulomb_widths looks (rad/s): from a harmonic drive's sharp edge to a
#: sign ten times wider than the default's (Gaz et al.'s Panda sigmoids: 0.06-0.2)
WIDTH_RANGE = (1e-3, 1.0)


def fit_coulomb_widths(W, u, dq, columns, start, sweeps: int = 3) -> np.ndarray:
    """Each joint's smoothing velocity v_s_j of its Coulomb column tanh(dq_j / v_s_j):
    a 1-D search per joint on the least-squares residual of the whole fit, the other
    columns (and the other joints' widths) held, in ``sweeps`` rounds.

    For joint j the other columns are projected out once (QR), so a width costs one
    projection of its column: ``RSS(v) = |r_y|^2 - (r_c . r_y)^2 / |r_c|^2``, r the
    residuals after the projection. The rows are weighted by each joint's residual
    standard deviation of a first fit (as :func:`weighted_fit`). A width is kept
    only where it lowers the residual by more than 0.1 % (else the data cannot tell
    it: a joint without dry friction keeps ``start``).

    Parameters
    ----------
    W : (N n, p_b) the base regressor at the robot's current widths
    u : (N, n) N m, the measured torque
    dq : (N, n) rad/s, the (filtered) joint velocity the regressor saw
    columns : n ints, joint j's Coulomb column in W
    start : (n,) rad/s, the widths W was built with
    """
    import scipy.optimize

    N, n = u.shape
    y = u.ravel()
    W = np.array(W, dtype=float)
    widths = np.array(start, dtype=float).copy()
    r0 = y - W @ np.linalg.lstsq(W, y, rcond=None)[0]
    sigma = np.sqrt(np.mean(r0.reshape(N, n) ** 2, axis=0))
    w = np.tile(1.0 / np.maximum(sigma, 1e-12 * np.abs(u).max()), N)
    Ww, yw = W * w[:, None], y * w
    lo, hi = np.log(WIDTH_RANGE[0]), np.log(WIDTH_RANGE[1])
    for _ in range(sweeps):
        for j, c in enumerate(columns):
            others = np.delete(Ww, c, axis=1)
            Q, _ = np.linalg.qr(others)
            ry = yw - Q @ (Q.T @ yw)
            rows = np.arange(j, N * n, n)

            def rss(logv, j=j, rows=rows, Q=Q, ry=ry):
                col = np.zeros(N * n)
                col[rows] = np.tanh(dq[:, j] / math.exp(logv)) * w[rows]
                rc = col - Q @ (Q.T @ col)
                cc = float(rc @ rc)
                return float(ry @ ry) - (float(rc @ ry) ** 2 / cc if cc > 0 else 0.0)

            grid = np.linspace(lo, hi, 25)
            values = [rss(g) for g in grid]
            k = int(np.argmin(values))
            a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
            best = scipy.optimize.minimize_scalar(rss, bounds=(a, b), method="bounded",
                                                  options={"xatol": 1e-4})  # fmt: skip
            now = rss(math.log(widths[j]))
            if best.fun < (1 - 1e-3) * now:
                widths[j] = math.exp(best.x)
                Ww[:, c] = 0.0
                Ww[rows, c] = np.tanh(dq[:, j] / widths[j]) * w[rows]
    return widths


def recording_for(data, robot, why: str) -> Recording:
    """``data`` (a Recording or a path) for ``robot``, a URDF arm (else ``why``) with
    as many joints as the data."""
    from ..robots.urdf import UrdfRobot

    if not isinstance(robot, UrdfRobot):
        raise InputError(f"robot: {why}")
    rec = data if isinstance(data, Recording) else Recording.load(data)
    if rec.n != robot.n:
        raise InputError(
            f"robot: {robot!r} has {robot.n} joints, the data {rec.source} has {rec.n} (q1..q{rec.n})"
        )
    return rec


def checked_filter(cutoff_hz, order, trim, decimate) -> tuple[float, float]:
    """The filter and decimation settings checked (one line naming the field):
    (cutoff_hz, trim) as floats."""
    cutoff_hz = number("cutoff_hz", cutoff_hz, "a frequency in Hz")
    trim = number("trim", trim, "seconds dropped at each end")
    if trim < 0:
        raise InputError(f"trim: expected seconds >= 0, got {trim}")
    if decimate is not None and (not isinstance(decimate, (int, np.integer)) or isinstance(decimate, bool)
                                 or decimate < 1):  # fmt: skip
        raise InputError(f"decimate: expected a positive integer (keep every k-th sample), got {decimate!r}")
    if not (isinstance(order, (int, np.integer)) and 1 <= order <= 12):
        raise InputError(f"order: expected the filter's order, an integer in 1..12, got {order!r}")
    return cutoff_hz, trim


def decimation(decimate, cutoff_hz: float, rec: Recording) -> int:
    """Every k-th sample: ``decimate``, or by default the Nyquist rate of the
    filtered band, fs / (2 cutoff)."""
    return decimate if decimate is not None else max(1, int(round(1.0 / (2 * cutoff_hz * rec.dt))))


def weighted_fit(W, y, n: int, scale: float):
    """Weighted least squares of y ~ W beta over samples of n joints (Gautier):
    ordinary least squares, then one weight per joint from its residual.
    Returns (beta, R of the weighted W's QR, the residual variance s2, each joint's
    residual standard deviation sigma (n,), the weighted W's condition number);
    ``scale`` (the largest |torque|) floors the weights' sigma."""
    N, p = y.size // n, W.shape[1]
    sv = np.linalg.svd(W, compute_uv=False) if np.all(np.isfinite(W)) else np.array([np.inf, 0.0])
    if not sv[-1] > 1e-12 * sv[0]:  # a column the data never move: no fit can tell it
        raise InputError(f"data: the regressor is singular (its smallest singular value "
                         f"{sv[-1]:.3g} against {sv[0]:.3g}): these data do not excite every "
                         "parameter (an arm at rest, or motion in a plane for a payload's 3-D "
                         "parameters); record an excitation (manipctl excite)")  # fmt: skip
    beta0 = np.linalg.lstsq(W, y, rcond=None)[0]
    r = (y - W @ beta0).reshape(N, n)
    sigma = np.sqrt(np.sum(r**2, axis=0) / max(N - p / n, 1))
    w = np.tile(1.0 / np.maximum(sigma, 1e-12 * scale), N)
    Ww, yw = W * w[:, None], y * w
    Q, R = np.linalg.qr(Ww)
    beta = np.linalg.solve(R, Q.T @ yw)
    res = yw - Ww @ beta
    s2 = float(res @ res) / (N * n - p)
    sv = np.linalg.svd(Ww, compute_uv=False)
    return beta, R, s2, sigma, float(sv[0] / sv[-1])


def _consistent(A, beta, K, n, prior, p=None):
    """Standard parameters phi (p: 10 per body, then p - 10 n friction or rotor
    entries, each >= 0), every body's pseudo-inertia positive definite, minimizing
    |A (K phi - beta)|^2 (the weighted data residual, to a constant) plus a weak
    pull toward ``prior``."""
    import scipy.optimize

    p = 11 * n if p is None else p
    if prior is None:
        prior = np.concatenate([np.tile([1.0, 0, 0, 0, 0.01, 0, 0.01, 0, 0, 0.01], n),
                                np.zeros(p - 10 * n)])  # fmt: skip
    prior = np.asarray(prior, dtype=float)
    if prior.shape != (p,) or not physically_consistent(prior, n) or np.any(prior[10 * n :] < 0):
        raise InputError(f"prior: expected {p} standard parameters of physical bodies "
                         "(the friction entries >= 0)")  # fmt: skip
    xi0 = np.concatenate([np.concatenate([_chol_params(_pseudo_inertia(prior[10 * j : 10 * j + 10]))
                                          for j in range(n)]),
                          np.sqrt(np.maximum(prior[10 * n :], 1e-2))])  # fmt: skip (a zero start would stay)
    lam = 1e-6 * np.linalg.norm(A, 2)  # regularization: only the unidentifiable directions feel it

    def phi_of(xi):
        links = [_phi_link(xi[10 * j : 10 * j + 10]) for j in range(n)]
        return np.concatenate(links + [xi[10 * n :] ** 2])

    def jac_phi(xi):
        D = np.zeros((p, p))
        for j in range(n):
            D[10 * j : 10 * j + 10, 10 * j : 10 * j + 10] = _phi_link_jacobian(xi[10 * j : 10 * j + 10])
        D[10 * n :, 10 * n :] = np.diag(2 * xi[10 * n :])
        return D

    AK = A @ K

    def resid(xi):
        phi = phi_of(xi)
        return np.concatenate([AK @ phi - A @ beta, lam * (phi - prior)])

    def jac(xi):
        D = jac_phi(xi)
        return np.vstack([AK @ D, lam * D])

    sol = scipy.optimize.least_squares(resid, xi0, jac=jac, method="trf", x_scale="jac",
                                       max_nfev=400, xtol=1e-10, ftol=1e-10)  # fmt: skip
    return phi_of(sol.x)


def validate(ident: Identification, data, *, cutoff_hz=10.0, order=4, trim=0.5) -> dict:
    """Predicted against measured torque on other data: per joint and overall RMS
    error over RMS torque, for the base estimate and the consistent one (the
    series go into ``ident.validation_series``: t, measured, predicted)."""
    rec = data if isinstance(data, Recording) else Recording.load(data)
    if rec.n != ident.robot.n:
        raise InputError(f"validation: the data has {rec.n} joints, the robot {ident.robot.n}")
    t, q, dq, ddq, u = _prepared(rec, cutoff_hz, order, trim)
    out = {"source": rec.source, "samples": int(q.shape[0])}
    rms = np.sqrt(np.mean(u**2, axis=0))
    if not np.all(rms > 0):
        j = int(np.argmin(rms > 0)) + 1
        raise InputError(f"{rec.source}: u{j}: the measured torque is zero over the validation "
                         "samples; a relative error needs torque to compare with")  # fmt: skip
    W = ident.base_regressor(q, dq, ddq)  # once, for both estimates
    predicted = None
    for key, beta in (("base", ident.beta), ("consistent", ident.beta_consistent)):
        if beta is None:
            continue
        predicted = (W @ beta).reshape(u.shape)
        e = predicted - u
        out[key] = {
            "relative_rms_error": float(np.sqrt(np.mean(e**2)) / np.sqrt(np.mean(u**2))),
            "relative_rms_error_per_joint": (np.sqrt(np.mean(e**2, axis=0)) / rms).tolist(),
        }
    # the series shown: the consistent estimate's where there is one (the last above)
    ident.validation_series = {"t": t, "measured": u, "predicted": predicted}
    return out


def load_identified(directory, robot=None):
    """The Robot that :meth:`Identification.save` (or ``manipctl identify --out``)
    described: ``robot`` (default: the URDF named in the file) carrying the
    physically consistent estimate."""
    path = Path(directory) / "identified.json"
    if not path.is_file():
        raise InputError(f"{directory}: no identified.json (write one with manipctl identify --out)")
    from ..io import readers

    doc = readers.read_json(path, "identified parameters")
    values = readers.field(doc, "standard_consistent", list, path, "a list of numbers")
    columns = doc.get("standard_columns")  # absent before friction: the standard 11 n
    try:
        phi = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{path}: standard_consistent: expected a list of numbers") from None
    if phi.ndim != 1 or not np.all(np.isfinite(phi)):
        raise InputError(f"{path}: standard_consistent: expected a flat list of finite numbers")
    if robot is None:
        from ..robots.urdf import UrdfRobot

        spec = doc.get("robot_spec") or {}
        if not isinstance(spec, dict):
            raise InputError(f"{path}: robot_spec: expected an object, got {type(spec).__name__}")
        robot = UrdfRobot.from_spec(spec)
    settings = doc.get("settings") if isinstance(doc.get("settings"), dict) else {}
    if settings.get("coulomb_width") is not None:  # each joint's fitted v_s
        try:
            robot = robot.with_friction(v_s=settings["coulomb_width"])
        except InputError as exc:
            raise InputError(f"{path}: settings.coulomb_width: {exc}") from None
    if columns is not None:
        try:
            columns = np.asarray(columns, dtype=int)
        except (TypeError, ValueError):
            raise InputError(f"{path}: standard_columns: expected a list of integers") from None
        if columns.shape != phi.shape:
            raise InputError(f"{path}: standard_columns: expected {phi.size} integers, one per entry "
                             "of standard_consistent")  # fmt: skip
    elif phi.shape != (11 * robot.n,):
        raise InputError(f"{path}: standard_consistent: expected {11 * robot.n} numbers for {robot!r}")
    try:
        return robot.replace_standard_params(phi, columns)
    except InputError as exc:
        raise InputError(f"{path}: standard_consistent: {exc}") from None
