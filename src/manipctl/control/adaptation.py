"""The adaptation machinery every adaptive law shares: an adapted vector's gains
(L, L^-1, whether L is diagonal), its initial value and its projection box (Remark 6),
declared once as a group of blocks (:func:`adaptation_blocks`), set up once in Python
(:func:`adaptation_block`, :func:`attach_adaptation`) and applied by the same compiled
helpers (``_project``, ``L_times``, ``_minus_L_times``, ``_parameter_error``) in the
adaptive-gravity, Slotine-Li, desired-regressor, composite, approximate-Jacobian,
adaptive-Jacobian and visual laws.

Projection
----------
A smooth box projection (Ioannou & Sun 1996, Sec. 4.4 with a boundary layer): for
each parameter i with bounds ``[lower_i, upper_i]`` and layer width
``eps_i = layer * (upper_i - lower_i)``, the raw update tau_i is kept inside the
box and scaled by ``1 - c_i`` when it points outwards, where c_i rises linearly
from 0 at ``upper_i - eps_i`` to 1 at ``upper_i - eps_i / 2`` (and likewise at the
lower bound). The update is Lipschitz (so the adaptive-step integrator does not
chatter) and vanishes before the bound: the exact solution stays within
``eps_i / 2`` of the inside of the box, which leaves a margin of ``eps_i / 2`` for
the integration error, so the computed theta_hat never leaves the box. With a diagonal
L the Lyapunov argument survives: the projection adds
``sum_i c_i tau_i (L^-1)_ii (theta_i - theta_hat_i)`` to dV/dt, which is <= 0
whenever the true theta lies inside ``[lower + eps, upper - eps]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError
from ..layout import Block, LawLayout, flag, start
from .base import gain_matrix, half_quadratic

# ---------------------------------------------------------------------------------
# the declaration: one group of blocks per adapted vector


def adaptation_blocks(suffix: str = "", size: str = "p") -> list[Block]:
    """The gains blocks of one adapted vector of ``size`` parameters: its gain L, L^-1
    (for V), whether L is diagonal (then -L v costs O(p)) and its projection box
    (on, lower, upper, eps), in this order; a kernel reaches them from the group's
    first index (``A_L``, ... below)."""
    return [
        Block(f"L{suffix}", (size, size)),
        Block(f"Linv{suffix}", (size, size)),
        Block(f"diagonal{suffix}", (), "flag"),
        Block(f"projection{suffix}", (), "flag"),
        Block(f"lower{suffix}", (size,)),
        Block(f"upper{suffix}", (size,)),
        Block(f"eps{suffix}", (size,)),
    ]


#: positions of the blocks inside one adaptation group (derived from its declaration)
A_L, A_LINV, A_DIAG, A_ON, A_LOWER, A_UPPER, A_EPS = LawLayout(
    gains=adaptation_blocks()
).gains_index("L", "Linv", "diagonal", "projection", "lower", "upper", "eps")


# ---------------------------------------------------------------------------------
# the compiled helpers


@kt.jit(cache=True, inline="always")  # every adaptive law's hot path
def _project(theta, tau, gains, a, out):
    """out <- tau projected (smooth box, see the module docstring), with the box of
    the adaptation group whose first header index is ``a``. (Read by offset, not
    through views: a view costs reference counting on every call of a hot helper.)"""
    p = theta.shape[0]
    on = flag(gains, a + A_ON)
    o_lo = start(gains, a + A_LOWER)
    o_hi = start(gains, a + A_UPPER)
    o_eps = start(gains, a + A_EPS)
    for i in range(p):
        d = tau[i]
        if on:
            lo = gains[o_lo + i]
            hi = gains[o_hi + i]
            eps = gains[o_eps + i]
            if d > 0.0:
                c = 2.0 * (theta[i] - (hi - eps)) / eps
            elif d < 0.0:
                c = 2.0 * ((lo + eps) - theta[i]) / eps
            else:
                c = 0.0
            if c >= 1.0:
                d = 0.0
            elif c > 0.0:
                d *= 1.0 - c
        out[i] = d


@kt.jit(cache=True, inline="always")
def _times(Y, v, out, transpose=False):
    """out <- Y v (the regressor torque of Property 4), or with ``transpose``
    Y^T v (the direction of every gradient update)."""
    rows, cols = (Y.shape[1], Y.shape[0]) if transpose else (Y.shape[0], Y.shape[1])
    for i in range(rows):
        acc = 0.0
        for j in range(cols):
            acc += (Y[j, i] if transpose else Y[i, j]) * v[j]
        out[i] = acc


@kt.jit(cache=True, inline="always")
def L_times(gains, a, v, out, sign):
    """out <- sign L v with the L (p, p) of the adaptation group at header index
    ``a``: O(p) when the group says L is diagonal (the same numbers: the dense sum
    adds only zeros to L_ii v_i), else the dense product."""
    p = v.shape[0]
    o = start(gains, a + A_L)
    if flag(gains, a + A_DIAG):
        for i in range(p):
            out[i] = sign * (gains[o + i * p + i] * v[i])
        return
    for i in range(p):
        acc = 0.0
        for j in range(p):
            acc += gains[o + i * p + j] * v[j]
        out[i] = sign * acc


@kt.jit(cache=True, inline="always")
def _minus_L_times(gains, a, v, out):
    """out <- -L v with the L (p, p) of the adaptation group at header index ``a``."""
    L_times(gains, a, v, out, -1.0)


@kt.jit(cache=True, inline="always")
def _parameter_error(hat, truth, gains, a):
    """1/2 (theta - theta^)^T L^-1 (theta - theta^) with the group at index ``a``:
    O(p) when L (so L^-1) is diagonal, the same terms as the dense sum without its
    zeros."""
    o = start(gains, a + A_LINV)
    if not flag(gains, a + A_DIAG):
        return half_quadratic(hat, truth, gains, o)
    p = hat.shape[0]
    e = 0.0
    for i in range(p):
        e += 0.5 * (truth[i] - hat[i]) * gains[o + i * p + i] * (truth[i] - hat[i])
    return e


# ---------------------------------------------------------------------------------
# Python side


@dataclass(frozen=True)
class Projection:
    """Bounds for an estimate: ``lower <= theta_hat <= upper`` (Remark 6).

    ``layer`` is the boundary-layer width as a fraction of each bound's width
    (see the module docstring); the true parameters must lie inside
    ``[lower + eps, upper - eps]`` for the Lyapunov argument.
    """

    lower: np.ndarray
    upper: np.ndarray
    layer: float = 0.01

    @classmethod
    def make(cls, value, p: int, name: str = "projection") -> Projection | None:
        """From None, a Projection, or a mapping with ``lower``, ``upper`` (and ``layer``)."""
        if value is None or isinstance(value, Projection):
            proj = value
        elif isinstance(value, dict):
            extra = set(value) - {"lower", "upper", "layer"}
            if extra:
                raise InputError(
                    f"{name}.{sorted(extra)[0]}: unknown key; expected lower, upper, layer"
                )
            for k in ("lower", "upper"):
                if k not in value:
                    raise InputError(f"{name}.{k}: missing bound")
            proj = cls(
                np.asarray(value["lower"], dtype=float),
                np.asarray(value["upper"], dtype=float),
                float(value.get("layer", 0.01)),
            )
        else:
            raise InputError(f"{name}: expected a table with lower and upper")
        if proj is None:
            return None
        for k in ("lower", "upper"):
            arr = np.asarray(getattr(proj, k), dtype=float).reshape(-1)
            if arr.shape != (p,):
                raise InputError(f"{name}.{k}: expected {p} numbers, got {arr.size}")
            if not np.all(np.isfinite(arr)):
                raise InputError(f"{name}.{k}: expected finite numbers")
        lo = np.asarray(proj.lower, dtype=float).reshape(p)
        hi = np.asarray(proj.upper, dtype=float).reshape(p)
        bad = np.nonzero(lo >= hi)[0]
        if bad.size:
            i = int(bad[0])
            raise InputError(
                f"{name}: expected lower < upper, got lower[{i}] = {lo[i]:g} >= upper[{i}] = {hi[i]:g}"
            )
        if not (0.0 < proj.layer < 0.5) or not math.isfinite(proj.layer):
            raise InputError(f"{name}.layer: expected a fraction in (0, 0.5), got {proj.layer!r}")
        return cls(lo, hi, float(proj.layer))

    @property
    def eps(self) -> np.ndarray:
        return self.layer * (self.upper - self.lower)

    def blocks(self, suffix: str = "") -> dict:
        """The projection blocks of an adaptation group (``adaptation_blocks``)."""
        return {
            f"projection{suffix}": True,
            f"lower{suffix}": self.lower,
            f"upper{suffix}": self.upper,
            f"eps{suffix}": self.eps,
        }

    def inside(self, theta: np.ndarray) -> np.ndarray:
        """Whether each row of theta (..., p) lies inside the bounds."""
        return np.all((theta >= self.lower) & (theta <= self.upper), axis=-1)

    def active(self, theta: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
        """Where the projection changed the update: (..., p) booleans, from the
        estimate and its (projected) derivative at recorded samples."""
        up = (theta > self.upper - self.eps) & (dtheta >= 0)
        down = (theta < self.lower + self.eps) & (dtheta <= 0)
        return up | down

    def as_dict(self) -> dict:
        return {"lower": self.lower.tolist(), "upper": self.upper.tolist(), "layer": self.layer}


def _no_projection(p: int, suffix: str = "") -> dict:
    z = np.zeros(p)
    return {f"projection{suffix}": False, f"lower{suffix}": z, f"upper{suffix}": z, f"eps{suffix}": z}


def _is_diagonal(K: np.ndarray) -> bool:
    return bool(np.all(K == np.diag(np.diag(K))))


@dataclass
class AdaptationBlock:
    """One adapted parameter vector: its gain L (p, p), L^-1, projection and initial
    value z0; ``blocks(suffix)`` gives its ``adaptation_blocks`` values."""

    L: np.ndarray
    Linv: np.ndarray
    projection: Projection | None
    z0: np.ndarray

    def metrics(self, name: str, hat, true, dz) -> dict:
        """Parameter error and projection activity of the estimate ``name`` from its
        recorded values ``hat`` (N, p) and rates ``dz`` (N, p), for metrics.json."""
        true = np.asarray(true, dtype=float)
        if true.shape != hat.shape[1:]:
            return {f"{name}_final": hat[-1].tolist()}
        rel = np.abs(hat - true) / np.maximum(np.abs(true), 1e-12)
        out = {
            f"{name}_final": hat[-1].tolist(),
            f"{name}_true": true.tolist(),
            "parameter_error_relative_final": rel[-1].tolist(),
            "parameter_error_relative_max_final": float(rel[-1].max()),
        }
        if self.projection is not None:
            act = self.projection.active(hat, dz)
            out["projection"] = self.projection.as_dict()
            out["projection_active_fraction"] = float(np.mean(np.any(act, axis=1)))
            out["projection_active_fraction_per_parameter"] = np.mean(act, axis=0).tolist()
            out["projection_inside_bounds"] = bool(np.all(self.projection.inside(hat)))
        return out

    def blocks(self, suffix: str = "") -> dict:
        p = self.z0.size
        box = _no_projection(p, suffix) if self.projection is None else self.projection.blocks(suffix)
        return {f"L{suffix}": self.L, f"Linv{suffix}": self.Linv,
                f"diagonal{suffix}": _is_diagonal(self.L), **box}  # fmt: skip


def adaptation_block(name: str, L, hat0, projection, p: int, L_name: str = "L") -> AdaptationBlock:
    """Validate an adaptation gain, an initial estimate (``name`` + "0") and bounds."""
    Lm = gain_matrix(L_name, L, p)
    Linv = np.linalg.inv(Lm)
    Linv = 0.5 * (Linv + Linv.T)
    name0 = f"{name}0"
    try:
        arr = np.asarray(hat0, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{name0}: expected {p} numbers") from None
    if arr.shape != (p,):
        raise InputError(f"{name0}: expected {p} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name0}: expected finite numbers")
    proj_name = "projection" if name in ("theta_hat", "phi_hat") else f"projection_{name}"
    proj = Projection.make(projection, p, proj_name)
    if proj is not None:
        if not _is_diagonal(Lm):
            raise InputError(f"{L_name}: the box projection needs a diagonal {L_name}")
        if not proj.inside(arr):
            raise InputError(f"{name0}: expected a value inside the projection bounds")
    return AdaptationBlock(Lm, Linv, proj, np.ascontiguousarray(arr))


def attach_adaptation(controller, estimate: str, L, hat0, projection, p: int) -> dict:
    """Give ``controller`` one adapted vector named ``estimate`` (its state): sets
    ``adaptation``, ``L``, ``Linv``, ``projection``, ``state_names`` and ``z0``, and
    returns the adaptation group's blocks for ``_pack``. (Composition: any
    Controller can hold one, not only an AdaptiveController.)"""
    blk = controller.adaptation = adaptation_block(estimate, L, hat0, projection, p)
    controller.L, controller.Linv, controller.projection = blk.L, blk.Linv, blk.projection
    controller.state_names = ((estimate, p),)
    controller.z0 = blk.z0
    return blk.blocks()
