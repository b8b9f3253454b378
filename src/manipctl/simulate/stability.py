"""The stability condition of the approximate-Jacobian regulator (Eq. 56-68, Fig. 7).

Eq. 55, ``u = -Ĵ^T (Kp s(x~) + Kv dx) + g(q)``, is stable when the Jacobian error
``γ >= ||J^T - Ĵ^T||`` (Eq. 56) is small enough for the gains. Every constant of
the proof is a max or min over a region Ω of joint space; this module computes
them on a grid over Ω and evaluates the conditions:

- ``chapter`` (Eq. 63 / 67 / 68): ``2 δ1 / (δ2 + 2 b_J) > γ`` (and ``2 α δ3 > γ``);
- ``full`` (Eq. 60, 63, 64): with the constants c0, c1 of Eq. 119 bounded over Ω
  and the best α and Young weight ε;
- ``young``: the same proof with the cross term of Eq. 122 kept whole, i.e. the
  2 x 2 form in (||dq||, ||s||) negative definite, optimized over α. It is
  unit-invariant, unlike Eq. 63, which adds δ2 = a (1/s) to 2 b_J (m).

How c0 and c1 are bounded (Eq. 119, with ERRATA's C^T: C^T + D - Mdot = D - C).
The left side of Eq. 119 is, with y = Ĵ^+ s(x~):

    α dq^T C(q, dq) y  -  α dq^T D y  +  α dq^T M (dĴ^+/dt) s  +  α dq^T M Ĵ^+ S'(x~) J dq.

C(q, dq) and dĴ^+/dt = -Ĵ^+ (dĴ/dt) Ĵ^+ are linear in dq, and |s_i| <= s_max, so
the first, third and fourth terms are at most c0' ||dq||^2 with

    c0' = max_{Ω, |v|=1} ||C(q, v) Ĵ^+|| s_max sqrt(m)
        + max_{Ω, |v|=1} ||M Ĵ^+ (dĴ/dq . v) Ĵ^+|| s_max sqrt(m) + max_Ω ||M Ĵ^+|| ||J||

(0 <= S' <= 1): no velocity bound is needed. The damping term is at most c_D ||dq|| ||s||, c_D =
max_Ω ||D Ĵ^+||; Young's inequality splits it as c0 = c0' + ε c_D / 2, c1 = c_D /
(2 ε). Each max is taken on the grid; the grid is fine enough that the maxima are
converged to about 1 % (``tests/test_stability.py`` refines it).

The theorem covers only trajectories that stay in Ω. ``empirical_map`` simulates a
grid of (a, Jacobian error) and classifies each run as converged, slow (not yet
converged, but its equilibrium is linearly stable), failed (it diverged, became
singular, or its equilibrium is linearly unstable), or left Ω (set aside).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import kernel_types as kt
from ..control.approx_jacobian import ApproxJacobianPD, JacobianKernel
from ..control.saturation import Saturation
from ..errors import InputError
from ..references import Reference
from ..robots.two_link import L1, L2
from .batch import simulate_batch


@dataclass(frozen=True)
class Region:
    """Ω: boxes of joint angles (rad). ``q2_abs`` bounds |q2| (either elbow)."""

    q1: tuple[float, float] = (-math.pi, math.pi)
    q2_abs: tuple[float, float] = (1.0, 2.2)
    n1: int = 5
    n2: int = 121

    def grid(self, elbow: str = "up") -> np.ndarray:
        """(N, 2) joint angles covering Ω on the given elbow branch (up: q2 <= 0)."""
        q1 = np.linspace(*self.q1, self.n1)
        q2 = np.linspace(*self.q2_abs, self.n2) * (-1.0 if elbow == "up" else 1.0)
        return np.array([(a, b) for a in q1 for b in q2])

    def contains(self, q: np.ndarray) -> np.ndarray:
        """Whether each row of q (..., 2) lies in Ω (either branch)."""
        q = np.asarray(q, dtype=float)
        a2 = np.abs(q[..., 1])
        w1 = (q[..., 0] + math.pi) % (2 * math.pi) - math.pi  # q1 wrapped
        in1 = (w1 >= self.q1[0] - 1e-12) & (w1 <= self.q1[1] + 1e-12)
        return in1 & (a2 >= self.q2_abs[0] - 1e-12) & (a2 <= self.q2_abs[1] + 1e-12)


@dataclass
class Constants:
    """Every constant of Eq. 56-68 and 119 over Ω (lengths in ``unit``)."""

    unit: str
    gamma: float  # max ||J^T - Ĵ^T||  (Eq. 56)
    b_J: float  # max ||J||
    b_Jhat: float  # max ||Ĵ||
    lam_JJ_min: float  # min lambda_min(J^T J)  (with D added per k_v in delta1)
    lam_m: float  # max lambda_max(Ĵ^+T M Ĵ^+)  (Eq. 59)
    c0_prime: float  # Eq. 119 without the damping share
    c0_parts: dict = field(default_factory=dict)
    c_D: float = 0.0  # max ||D Ĵ^+||
    s_max: float = 0.0
    c_bar: float = 0.5
    points: int = 0
    # for delta1 as a function of k_v: min over Ω of lambda_min(J^T J + D / k_v)
    _JJ: np.ndarray | None = None
    _JhJh: np.ndarray | None = None
    _D: np.ndarray | None = None

    def delta1(self, kv: float, hat: bool = False) -> float:
        """δ1 of Eq. 62 (``hat``: δ1^ of Eq. 66) for K_v = k_v I."""
        A = self._JhJh if hat else self._JJ
        return float(np.min(np.linalg.eigvalsh(A + self._D / kv)[:, 0]))

    def as_dict(self) -> dict:
        return {
            "unit": self.unit,
            "gamma": self.gamma,
            "b_J": self.b_J,
            "b_Jhat": self.b_Jhat,
            "lambda_m": self.lam_m,
            "c0_prime": self.c0_prime,
            "c0_parts": self.c0_parts,
            "c_D": self.c_D,
            "s_max": self.s_max,
            "c_bar": self.c_bar,
            "grid_points": self.points,
        }


def _pinv(A):
    return np.linalg.pinv(A)


def constants(
    plant,
    jhat,
    region: Region | None = None,
    saturation: Saturation | None = None,
    elbow: str = "up",
    unit: str = "m",
) -> Constants:
    """The constants of the proof over Ω for the true ``plant`` and the estimated
    Jacobian ``jhat`` (a function q -> (m, n), e.g. ``plant.replace(l1=0.22).jacobian``).

    ``unit`` ("m" or "mm") is the length unit of the task space: it scales J, Ĵ,
    γ and b_J (and the gains, in :func:`allowable_gamma`).
    """
    region = region or Region()
    sat = saturation or Saturation("tanh", 0.1)
    scale = {"m": 1.0, "mm": 1000.0}[unit]
    qs = region.grid(elbow)
    n = plant.n
    m = plant.m
    h = 1e-6
    gam = bJ = bJh = lam_m = 0.0
    kC_term = kJ_term = sdot_term = cD = 0.0
    JJ, JhJh, Ds = [], [], []
    for q in qs:
        J = plant.jacobian(q) * scale
        Jh = np.asarray(jhat(q), dtype=float) * scale
        M = plant.inertia(q)
        D = plant.damping(q)
        Jp = _pinv(Jh)
        gam = max(gam, np.linalg.norm(J - Jh, 2))
        bJ = max(bJ, np.linalg.norm(J, 2))
        bJh = max(bJh, np.linalg.norm(Jh, 2))
        lam_m = max(lam_m, np.linalg.eigvalsh(Jp.T @ M @ Jp).max())
        # k_C and k_Ĵ: operator norms of the maps v -> C(q, v), v -> dĴ/dq . v
        angles = np.linspace(0, math.pi, 37)  # unit v up to sign (both maps are linear)
        vs = np.stack([np.cos(angles), np.sin(angles)], axis=1) if n == 2 else np.eye(n)
        dJ = [
            (np.asarray(jhat(q + h * e), float) - np.asarray(jhat(q - h * e), float))
            * scale
            / (2 * h)
            for e in np.eye(n)
        ]
        MJp = M @ Jp
        # both maps are linear in v: build them from the unit vectors, all v at once
        Cv = np.einsum("ki,iab->kab", vs, np.array([plant.coriolis(q, e) for e in np.eye(n)]))
        dJv = np.einsum("ki,iab->kab", vs, np.array(dJ))
        # |dq^T C(q, dq) Ĵ^+ s| <= |dq|^2 ||C(q, v) Ĵ^+|| |s|, v = dq / |dq|
        kC_term = max(kC_term, float(np.linalg.norm(Cv @ Jp, 2, axis=(1, 2)).max()))
        # dĴ^+/dt = -Ĵ^+ (dĴ/dq . dq) Ĵ^+ (n = m)
        kJ_term = max(kJ_term, float(np.linalg.norm(MJp @ dJv @ Jp, 2, axis=(1, 2)).max()))
        sdot_term = max(sdot_term, np.linalg.norm(M @ Jp, 2) * np.linalg.norm(J, 2))
        cD = max(cD, np.linalg.norm(D @ Jp, 2))
        JJ.append(J.T @ J)
        JhJh.append(Jh.T @ Jh)
        Ds.append(D)
    s_norm = sat.s_max * scale * math.sqrt(m)  # |s| <= s_max per coordinate, in `unit`
    parts = {
        "coriolis": kC_term * s_norm,
        "jhat_dot": kJ_term * s_norm,
        "s_dot": sdot_term,
    }
    return Constants(
        unit=unit,
        gamma=float(gam),
        b_J=float(bJ),
        b_Jhat=float(bJh),
        lam_JJ_min=float(min(np.linalg.eigvalsh(A)[0] for A in JJ)),
        lam_m=float(lam_m),
        c0_prime=float(sum(parts.values())),
        c0_parts={k: float(v) for k, v in parts.items()},
        c_D=float(cD),
        s_max=sat.s_max * scale,
        c_bar=sat.constants(8 * sat.level)["c_bar"],
        points=len(qs),
        _JJ=np.array(JJ),
        _JhJh=np.array(JhJh),
        _D=np.array(Ds),
    )


def allowable_gamma(c: Constants, a: float, kv: float, form: str = "chapter") -> float:
    """The largest γ (m) the condition allows for K_v = k_v I, K_p = a k_v I, with
    ``k_v`` in N s/m and ``a`` in 1/s, evaluated in the constants' length unit.

    In mm the task force is in N/1000 per N (so that J^T F stays in N m): the gains
    become k_v / 1000^2, the lengths x 1000, and the result is converted back to m.

    ``form``: "chapter" (Eq. 68: 2 λ_min[Ĵ^T Ĵ + D/k_v] / (a + 2 b_j), the
    large-α limit of Eq. 67), "eq63" (2 δ1 / (δ2 + 2 b_J) with the true J),
    "full" (Eq. 60 + 63 + 64 with c0, c1 and the best α, ε) or "young" (the
    optimal-Young form).
    """
    scale = {"m": 1.0, "mm": 1000.0}[c.unit]
    return _allowable(c, a, kv / scale**2, form) / scale


def _allowable(c: Constants, a: float, kv: float, form: str) -> float:
    if form == "chapter":
        return 2 * c.delta1(kv, hat=True) / (a + 2 * c.b_Jhat)
    d1 = c.delta1(kv)
    if form == "eq63":
        return 2 * d1 / (a + 2 * c.b_J)
    alpha_max = kv * c.c_bar / c.lam_m  # Eq. 60: k_v c_bar - α λ_m > 0
    alphas = alpha_max * np.geomspace(1e-4, 1.0, 400)[:-1]
    best = 0.0
    if form == "full":
        for eps in np.geomspace(1e-3, 1e3, 61):
            c0 = c.c0_prime + eps * c.c_D / 2
            c1 = c.c_D / (2 * eps)
            g1 = 2 * (d1 - alphas * c0 / kv) / (a + 2 * c.b_J)  # Eq. 64, first line
            g2 = 2 * alphas * (1.0 - c1 / (a * kv))  # Eq. 64, second (δ3 = 1)
            best = max(best, float(np.max(np.minimum(g1, g2))))
        return max(best, 0.0)
    if form == "young":
        # dV/dt <= -A |dq|^2 + B |s||dq| - Cc |s|^2, negative definite iff
        # A > 0, Cc > 0 and 4 A Cc > B^2, with
        # A = k_v (δ1 - γ b_J) - α c0', B = γ a k_v + α c_D, Cc = α a k_v.
        kp = a * kv
        for al in alphas:
            P = kv * d1 - al * c.c0_prime
            if P <= 0:
                continue
            # 4 (P - γ b_J k_v) al kp - (γ kp + al c_D)^2 > 0: a quadratic in γ
            qa = -(kp**2)
            qb = -4 * c.b_J * kv * al * kp - 2 * kp * al * c.c_D
            qc = 4 * P * al * kp - (al * c.c_D) ** 2
            disc = qb * qb - 4 * qa * qc
            if qc <= 0 or disc < 0:
                continue
            root = (-qb - math.sqrt(disc)) / (2 * qa)  # the positive root
            best = max(best, root)
        return best
    raise InputError(f"form: expected chapter, eq63, full or young, got {form!r}")


def jacobian_error_family(plant, e: float) -> JacobianKernel:
    """Ĵ with wrong lengths L^ = (L1 (1 + e), L2 (1 - e)) (the family of stability.md).

    A :class:`JacobianKernel` on the arm's own Jacobian kernel: only the Jacobian
    is wrong, and e >= 1 (L^2 <= 0, a singular or flipped Ĵ) is allowed."""
    p = np.array(plant.params, dtype=float)
    p[L1] = plant.l1 * (1 + e)
    p[L2] = plant.l2 * (1 - e)
    return JacobianKernel(plant.kernels[kt.JACOBIAN], p, (plant.m, plant.n))


def evaluate_jacobian(src: JacobianKernel, q) -> np.ndarray:
    """Ĵ(q) (m, n) from a :class:`JacobianKernel`."""
    out = np.empty(src.shape)
    src.kernel(np.ascontiguousarray(q, dtype=float), src.params, out)
    return out


def linearly_stable(plant, ctrl, q_eq, h: float = 1e-6) -> bool:
    """Whether the equilibrium (q_eq, 0) of the closed loop of Eq. 55 is linearly
    stable: every eigenvalue of the finite-difference Jacobian has Re < 0."""
    n = plant.n
    ref = np.concatenate([plant.fkine(q_eq), np.zeros(2 * plant.m)])

    def f(y):
        q, dq = y[:n], y[n:]
        u, _ = ctrl.law(0.0, q, dq, plant.fkine(q), plant.jacobian(q) @ dq, np.zeros(0), ref)
        return np.concatenate([dq, plant.forward_dynamics(q, dq, u)])

    y0 = np.concatenate([q_eq, np.zeros(n)])
    A = np.column_stack([(f(y0 + h * e) - f(y0 - h * e)) / (2 * h) for e in np.eye(2 * n)])
    return bool(np.linalg.eigvals(A).real.max() < 0)


@dataclass
class MapPoint:
    a: float
    e: float
    gamma: float
    outcome: str  # converged | slow | failed | left_region
    final_error: float
    t_final: float


def empirical_map(
    plant,
    a_values,
    e_values,
    kv: float = 50.0,
    x_d=(0.1, 0.3),
    x0=(0.12, 0.28),
    region: Region | None = None,
    saturation: Saturation | None = None,
    elbow: str = "up",
    tol: float = 1e-3,
    horizon: float = 30.0,
    progress=None,
) -> list[MapPoint]:
    """Simulate Eq. 55 on a grid of gains ratios a and length errors e (Ĵ of
    :func:`jacobian_error_family`), K_v = k_v I, K_p = a k_v I, exact gravity: one
    :func:`~manipctl.simulate.batch.simulate_batch` per gains ratio.

    The horizon is ``max(20, horizon / a)`` s (the slow eigenvalue scales with a).
    A run is ``converged`` if its error falls below ``tol`` m, ``left_region`` if q
    leaves Ω (set aside: the theorem says nothing there), ``failed`` if it ends
    early (diverged, singular) or its equilibrium is linearly unstable, and
    ``slow`` otherwise.
    """
    region = region or Region()
    sat = saturation or Saturation("tanh", 0.1)
    ref = Reference.setpoint(list(x_d), space="task")
    q0 = plant.inverse_kinematics(np.asarray(x0), elbow=elbow)
    q_eq = plant.inverse_kinematics(np.asarray(x_d), elbow=elbow)
    out = []
    grid = region.grid(elbow)
    gammas = {
        e: float(
            max(
                np.linalg.norm(
                    plant.jacobian(q) - evaluate_jacobian(jacobian_error_family(plant, e), q), 2
                )
                for q in grid
            )
        )
        for e in e_values
    }
    for a in a_values:
        # one batch per gains ratio: every Ĵ of the row shares the kernels and the horizon
        T = max(20.0, horizon / a)
        ctrls = [
            ApproxJacobianPD(
                plant,
                Kp=a * kv,
                Kv=kv,
                jacobian=jacobian_error_family(plant, e),
                saturation=sat.kind,
                level=sat.level,
            )  # fmt: skip
            for e in e_values
        ]
        batch = simulate_batch(plant, ctrls, ref, q0=np.tile(q0, (len(ctrls), 1)), t_final=T,
                               dt_out=T / 400, rtol=1e-8, atol=1e-10)  # fmt: skip
        for b, e in enumerate(e_values):
            ctrl = ctrls[b]
            c = int(batch.count[b])
            qs = batch.y[b, :c, : plant.n]  # the recorded joint path
            err = float(np.linalg.norm(plant.fkine(qs[-1]) - np.asarray(x_d))) if c else math.inf
            gam = gammas[e]
            if not np.all(region.contains(qs)):
                outcome = "left_region"
            elif batch.status[b] != "ok":
                outcome = "failed"
            elif err < tol:
                outcome = "converged"
            elif linearly_stable(plant, ctrl, q_eq):
                outcome = "slow"
            else:
                outcome = "failed"
            out.append(MapPoint(float(a), float(e), gam, outcome, err, float(batch.t[b, c - 1])))
            if progress is not None:
                progress()
    return out


FORMS = ("chapter", "full", "young")


def analyse(
    plant,
    kv: float = 50.0,
    a_values=None,
    e_values=None,
    region: Region | None = None,
    saturation: Saturation | None = None,
    progress=None,
) -> dict:
    """Fig. 7 with its empirical overlay: the allowable γ against a for each form
    (and the chapter's in mm), the simulated grid, and the consistency check
    "analytic stable => converged or slow" (runs that leave Ω set aside)."""
    region = region or Region()
    sat = saturation or Saturation("tanh", 0.1)
    a_values = np.geomspace(0.1, 20, 30) if a_values is None else np.asarray(a_values, float)
    e_values = np.linspace(0, 1.2, 40) if e_values is None else np.asarray(e_values, float)
    # the curves need the constants of one Ĵ; only δ1, b_J, c0, c1, λ_m enter, which
    # depend on Ĵ mildly: take them at the Ĵ of each grid point (the sound choice)
    curve_a = np.geomspace(a_values.min(), a_values.max(), 60)
    c_ref = constants(plant, plant.jacobian, region, sat)  # Ĵ = J: the curves of Fig. 7
    c_ref_mm = constants(plant, plant.jacobian, region, sat, unit="mm")
    curves = {f: [allowable_gamma(c_ref, a, kv, f) for a in curve_a] for f in FORMS}
    curves["chapter_mm"] = [allowable_gamma(c_ref_mm, a, kv, "chapter") for a in curve_a]
    points = empirical_map(
        plant, a_values, e_values, kv, region=region, saturation=sat, progress=progress
    )
    # the analytic verdict at each point uses the constants of that point's own Ĵ
    per_e = {}
    for e in e_values:
        src = jacobian_error_family(plant, e)
        if plant.l2 * (1 - e) <= 0.05 * plant.l2:
            per_e[e] = None  # Ĵ (nearly) singular somewhere: no condition holds
            continue
        per_e[e] = constants(plant, lambda q, src=src: evaluate_jacobian(src, q), region, sat)
    rows = []
    for p in points:
        c = per_e[p.e]
        verdict = {
            f: bool(c is not None and p.gamma < allowable_gamma(c, p.a, kv, f)) for f in FORMS
        }
        rows.append({**p.__dict__, "analytic_stable": verdict})
    counted = [r for r in rows if r["outcome"] != "left_region"]
    consistent = {
        f: all(r["outcome"] in ("converged", "slow") for r in counted if r["analytic_stable"][f])
        for f in FORMS
    }
    # conservatism: per a, the largest γ that converged (before any failure) over the allowable
    ratio = {}
    for f in FORMS:
        rs = []
        for a in a_values:
            ok = [
                r["gamma"] for r in counted if r["a"] == a and r["outcome"] in ("converged", "slow")
            ]
            bad = [r["gamma"] for r in counted if r["a"] == a and r["outcome"] == "failed"]
            reach = max([g for g in ok if not bad or g < min(bad)], default=0.0)
            allow = allowable_gamma(c_ref, a, kv, f)
            if allow > 0 and reach > 0:
                rs.append(reach / allow)
        ratio[f] = [float(min(rs)), float(max(rs))] if rs else None
    counts = {
        k: sum(r["outcome"] == k for r in rows)
        for k in ("converged", "slow", "failed", "left_region")
    }
    return {
        "kv": kv,
        "unit": "m",
        "region": {"q1": list(region.q1), "q2_abs": list(region.q2_abs)},
        "saturation": {"kind": sat.kind, "level": sat.level},
        "constants_at_J": c_ref.as_dict(),
        "curve_a": curve_a.tolist(),
        "curves": curves,
        "points": rows,
        "counts": counts,
        "consistent": consistent,
        "conservatism": ratio,
    }
