"""Payload identification: a known arm carrying an unknown rigid body at a frame of
its last link. Only the payload's 10 inertial parameters are estimated, from the
torque the arm's model does not explain:

    u - tau_arm(q, dq, ddq) = Y_j(q, dq, ddq) T phi,

with Y_j the 10 regressor columns of the body j that carries the frame, T the map
of the payload's parameters in the frame (m, m c, its inertia about the frame's
origin) onto that body's (``UrdfRobot.payload_map``), and phi the payload's. Then
weighted least squares (one weight per joint, Gautier's), and a physically
consistent estimate (mass > 0, the inertia about the centre of mass positive
definite with the triangle inequalities: the log-Cholesky parameters of one body).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from .consistent import (
    _chol_params,
    _phi_link,
    _phi_link_jacobian,
    _pseudo_inertia,
    physically_consistent,
)
from .estimation import _prepared, checked_filter, decimation, recording_for, weighted_fit
from .regressor import stacked_regressor


@dataclass
class Payload:
    """A payload estimate (:func:`identify_payload`).

    Attributes
    ----------
    frame : str
        the frame its parameters are given in
    mass, com, inertia : float kg, (3,) m, (3, 3) kg m^2
        the physically consistent estimate: the inertia about the centre of mass, in
        the frame's axes
    mass_std, com_std, inertia_std : float, (3,), (3, 3)
        their standard deviations (the weighted least-squares covariance, to first order)
    phi, phi_std : (10,)
        the least-squares parameters in the frame (m, m c, the inertia about the
        frame's origin: xx, xy, yy, xz, yz, zz) and their standard deviations
    """

    frame: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    mass_std: float
    com_std: np.ndarray
    inertia_std: np.ndarray
    phi: np.ndarray
    phi_std: np.ndarray
    cond: float
    sigma: np.ndarray
    samples: int
    settings: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "frame": self.frame, "mass": self.mass, "com": self.com.tolist(),
            "inertia": self.inertia.tolist(), "mass_std": self.mass_std,
            "com_std": self.com_std.tolist(), "inertia_std": self.inertia_std.tolist(),
            "units": {"mass": "kg", "com": "m, in the frame", "inertia": "kg m^2, about the centre "
                      "of mass, in the frame's axes"},
            "least_squares": {"phi": self.phi.tolist(), "std": self.phi_std.tolist(),
                              "order": "m, m cx, m cy, m cz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz (about the "
                              "frame's origin)"},
            "cond": self.cond, "sigma": self.sigma.tolist(), "samples": self.samples,
            "settings": self.settings,
        }  # fmt: skip

    def save(self, directory) -> Path:
        """Write ``payload.json``."""
        from ..io.writers import output_folder, write_json

        d = output_folder(directory)
        write_json(d / "payload.json", self.as_dict())
        return d

    def export(self, vendor: str) -> str:
        """The values in the form a vendor's API takes: ``"ur"`` (URScript
        ``set_target_payload(mass, cog, inertia)``, inertia [Ixx, Iyy, Izz, Ixy, Ixz,
        Iyz] about the centre of gravity in the tool flange's axes) or ``"franka"``
        (libfranka ``Robot::setLoad(load_mass, F_x_Cload, load_inertia)``, the
        inertia column-major about the centre of mass, in the flange frame)."""
        m, c, I = self.mass, self.com, self.inertia
        if vendor == "ur":
            inertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
            return (f"set_target_payload({m:.4f}, [{', '.join(f'{x:.5f}' for x in c)}], "
                    f"[{', '.join(f'{x:.6g}' for x in inertia)}])  # frame {self.frame}")  # fmt: skip
        if vendor == "franka":
            col = I.T.reshape(-1)  # column-major
            return (f"robot.setLoad({m:.4f}, {{{', '.join(f'{x:.5f}' for x in c)}}}, "
                    f"{{{', '.join(f'{x:.6g}' for x in col)}}});  // frame {self.frame}")  # fmt: skip
        raise InputError(f"export: expected 'ur' or 'franka', got {vendor!r}")


def _all_numbers(v) -> bool:
    """Whether ``v`` is a number or a (nested) list of numbers, none a bool or string."""
    if isinstance(v, list):
        return all(_all_numbers(x) for x in v)
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def load_payload(directory) -> dict:
    """``payload.json`` as keyword arguments of ``UrdfRobot.with_payload`` (mass, com,
    inertia, frame)."""
    from ..io import readers

    path = Path(directory) / "payload.json"
    if not path.is_file():
        raise InputError(f"{directory}: no payload.json (write one with manipctl identify --payload --out)")
    doc = readers.read_json(path, "payload")
    out = {"frame": readers.field(doc, "frame", str, path, "a frame name")}
    out["mass"] = readers.field(doc, "mass", (int, float), path, "a mass in kg")
    for key, shape in (("com", (3,)), ("inertia", (3, 3))):
        raw = readers.field(doc, key, list, path, "numbers")
        try:
            if not _all_numbers(raw):  # "0.1" would convert; true would be 1
                raise TypeError
            v = np.asarray(raw, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{path}: {key}: expected numbers, got {raw!r}") from None
        if v.shape != shape:
            raise InputError(f"{path}: {key}: expected shape {shape}, got {v.shape}")
        out[key] = v
    return out


def identify_payload(
    data,
    robot,
    *,
    frame: str | None = None,
    cutoff_hz: float = 10.0,
    order: int = 4,
    trim: float = 0.5,
    decimate: int | None = None,
) -> Payload:
    """Estimate the payload at ``frame`` (default: the robot's tip frame) from
    ``data`` (a Recording or a path) of ``robot`` carrying it; ``robot`` is the arm's
    model without the payload (its URDF, or ``load_identified(DIR)`` of an earlier
    identification, with its friction). The filter and decimation are those of
    :func:`manipctl.identification.identify`."""
    rec = recording_for(data, robot, "payload identification needs a URDF robot with a tip frame on a moving link")
    cutoff_hz, trim = checked_filter(cutoff_hz, order, trim, decimate)
    frame = robot.info.get("tip") if frame is None else frame
    j, T = robot.payload_map(frame)
    k = decimation(decimate, cutoff_hz, rec)
    _, q, dq, ddq, u = _prepared(rec, cutoff_hz, order, trim, k)
    N, n = q.shape
    if N * n <= 10:
        raise InputError(f"data: {N} samples after trimming and decimation; need more for 10 parameters")
    # the arm's own torque: its regressor with the friction columns it has, times its parameters
    fr = robot.friction
    arm = robot.parametrized("standard", friction=bool(np.any(fr["coulomb"] > 0)),
                             armature=bool(np.any(fr["armature"] > 0)))  # fmt: skip
    tau_arm = stacked_regressor(arm, q, dq, ddq) @ arm.dynamic_params
    Yj = stacked_regressor(robot.parametrized("standard"), q, dq, ddq)[:, 10 * j : 10 * j + 10]
    phi, R, s2, sigma, cond = weighted_fit(Yj @ T, u.ravel() - tau_arm, n, np.abs(u).max())
    cov = s2 * np.linalg.inv(R.T @ R)
    good = _consistent(R / math.sqrt(s2), phi)
    mass, com, Ic = _physical(good)
    # standard deviations to first order through (m, h, I_origin) -> (m, c, I_com)
    J = _physical_jacobian(phi)
    cov_out = J @ cov @ J.T
    std = np.sqrt(np.maximum(np.diag(cov_out), 0.0))
    return Payload(
        frame=frame, mass=mass, com=com, inertia=Ic, mass_std=float(std[0]), com_std=std[1:4],
        inertia_std=std[4:13].reshape(3, 3), phi=phi, phi_std=np.sqrt(np.diag(cov)),
        cond=cond, sigma=sigma, samples=N,
        settings={"cutoff_hz": cutoff_hz, "order": order, "trim_s": trim, "decimate": k,
                  "source": rec.source, "robot_spec": robot.spec, "body": robot.joint_names[j]},
    )  # fmt: skip


def _physical(phi) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, com (3,), inertia about the com (3, 3)) of 10 parameters in a frame."""
    from ..robots.chain import inertia_matrix

    m = float(phi[0])
    c = np.asarray(phi[1:4]) / m
    Ic = inertia_matrix(phi[4:10]) - m * (c @ c * np.eye(3) - np.outer(c, c))
    return m, c, Ic


def _physical_jacobian(phi) -> np.ndarray:
    """(13, 10): d(m, c, I_com.ravel()) / d phi, by central differences."""
    J = np.empty((13, 10))
    for k in range(10):
        h = 1e-7 * max(1.0, abs(phi[k]))
        a, b = phi.copy(), phi.copy()
        a[k] += h
        b[k] -= h
        fa, fb = (np.concatenate([[m], c, I.ravel()]) for m, c, I in (_physical(a), _physical(b)))
        J[:, k] = (fa - fb) / (2 * h)
    return J


def _consistent(A, phi_ls) -> np.ndarray:
    """The physically consistent payload nearest the least-squares one in the
    weighted data metric |A (phi - phi_ls)| (log-Cholesky parameters of one body)."""
    import scipy.optimize

    start = phi_ls if physically_consistent(phi_ls, 1) else np.array([max(phi_ls[0], 0.1), *np.zeros(3),
                                                                      1e-3, 0, 1e-3, 0, 0, 1e-3])  # fmt: skip
    if not physically_consistent(start, 1):
        start = np.array([max(phi_ls[0], 0.1), 0, 0, 0, 1e-3, 0, 1e-3, 0, 0, 1e-3])
    xi0 = _chol_params(_pseudo_inertia(start))
    sol = scipy.optimize.least_squares(lambda x: A @ (_phi_link(x) - phi_ls), xi0,
                                       jac=lambda x: A @ _phi_link_jacobian(x), method="trf",
                                       xtol=1e-12, ftol=1e-12, max_nfev=200)  # fmt: skip
    return _phi_link(sol.x)
