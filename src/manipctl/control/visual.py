"""Vision-based adaptive Jacobian tracking with uncertain depth (Eq. 97-104,
Cheah et al. 2007/2010), for a planar n-link arm seen by a pinhole camera.

Camera and arm (``shared/spec/vision.md``, written there for the chapter's two
links). The tip p(q) = sum_i L_i [c_i, s_i, 0], with c_i = cos(sigma_i), s_i =
sin(sigma_i) and sigma_i = q_1 + ... + q_i, lies in the world plane z_w = 0; the
camera maps a world point to P_c = R p + t and to pixels x = [u, v] = [f X / Z +
u0, f Y / Z + v0]. Then

    dx/dt = Z^-1 L(x) J_m(q) dq                                   (Eq. 97)
    Z = r3^T p + t3,  L = [[f, 0, u0 - u], [0, f, v0 - v]],  J_m = R dp/dq.

Linear parameterizations (Eq. 99, 100), with omega_i(v) = v_1 + ... + v_i and
w(q, v) = [-s_i omega_i (n), c_i omega_i (n)] (2n):

    Z(q) = y_z(q)^T theta_z,  y_z = [c_1..c_n, s_1..s_n, 1],
    theta_z = [r31 L_i (n), r32 L_i (n), t3]                   (2n + 1)
    Z dx/dt = Y_z theta_z,  Y_z = dx/dt y_z^T                  (2 x (2n + 1), Eq. 99)
    L(x) J_m v = Y_k(x, q, v) theta_k,  Y_k = [[w, 0, -u w], [0, w, -v w]]  (2 x 6n)
    theta_k = [a_1 L_i, a_2 L_i, b_1 L_i, b_2 L_i, r31 L_i, r32 L_i]  (6n, each over i)
    a_j = f r1j + u0 r3j, b_j = f r2j + v0 r3j       (intrinsics, rotation, lengths)

For two links these are the 12 and 5 parameters of vision.md.

The controller (Eq. 101-104), with Ĵ v := Y_k(x, q, v) theta_k^ (2 x n) and
ẑ = y_z^T theta_z^:

    Dx = x - x_d, dx_r = dx_d - alpha Dx, ddx_r = ddx_d - alpha Ddx
    dq_r = Ĵ^+ ẑ dx_r  (the image-space reference: our choice, documented in vision.md)
    s = dq - dq_r, e = Kp Dx + Kv Ddx
    u = -Ĵ^T ẑ^-1 e + Y_d(q, dq, dq_r, ddq_r) theta_d^           (Eq. 101)
    theta_d^' = -L_d Y_d^T s                                    (Eq. 102)
    theta_k^' = +L_k Y_k(x, q, dq)^T ẑ^-1 e                     (Eq. 103)
    theta_z^' = -L_z Y_z^T ẑ^-1 e  (+ the depth floor)          (Eq. 104)

Ĵ^+ is Ĵ^-1 for two joints and Ĵ^T (Ĵ Ĵ^T)^-1 for a redundant arm (n > 2). Either
way Ĵ dq_r = ẑ dx_r, which is all the proof uses, and ddq_r is the exact time
derivative of dq_r: with r = ẑ dx_r, y = (Ĵ Ĵ^T)^-1 r and Ĵ' = dĴ/dt,

    ddq_r = Ĵ^+ (r' - Ĵ' dq_r) + (I - Ĵ^+ Ĵ) Ĵ'^T y,

whose last term vanishes when Ĵ is square. The redundant case is Eq. 105's reference
with psi = 0, computed by the adaptive-Jacobian law's own ``pinv_rates``. Ĵ' v = Ydot_k(v) theta_k^ + Y_k(v)
theta_k^' for a held v.

With Ĵ s = ẑ (Ddx + alpha Dx) - Y_k Dtheta_k + Y_z Dtheta_z, the Lyapunov function

    V = 1/2 s^T M s + 1/2 Dtheta_d^T L_d^-1 Dtheta_d + 1/2 Dtheta_k^T L_k^-1 Dtheta_k
      + 1/2 Dtheta_z^T L_z^-1 Dtheta_z + 1/2 Dx^T (Kp + alpha Kv) Dx

has dV/dt = -s^T D s - Ddx^T Kv Ddx - alpha Dx^T Kp Dx (tests/test_visual.py, for
two and three joints).

Depth floor (vision.md, pitfall 1): law 104 can drive ẑ to zero in a transient.
The update gets + lam L_z y_z with lam = sigma(ẑ) [max(0, -y_z^T tau) + k_z (z_min
+ eps - ẑ)^+] / (y_z^T L_z y_z), tau the raw update and sigma a C1 ramp from 1 at
ẑ <= z_min + eps to 0 at ẑ >= z_min + 2 eps. It adds -lam (z - ẑ) <= 0 to dV/dt
wherever the true depth exceeds z_min + 2 eps.
"""

from __future__ import annotations

import math

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError
from ..layout import Block, LawLayout, flag, mat, reference, reference_starts, scalar, start, vec
from ..robots.visual_arm import (  # noqa: F401 (Camera, VisualArm, wrong_camera_models: their old home)
    Camera,
    VisualArm,
    _w,
    _yk_into,
    _yz,
    _yz_into,
    visual_sizes,
    wrong_camera_models,
)
from .adaptation import (
    A_L,
    L_times,
    _minus_L_times,
    _parameter_error,
    adaptation_block,
    adaptation_blocks,
)
from .adaptive_jacobian import pinv_blocks, pinv_rates
from .approx_jacobian import SINGULAR_FLAG, lu_solve
from .base import Controller, half_quadratic, kinetic, positive_scalar
from .registry import law

# ------------------------------------------------------------------------------
# the law
#
VISUAL_LAYOUT = LawLayout(
    gains=[
        Block("alpha"),
        Block("adapt_depth", (), "flag"),
        Block("z_min"),  # the depth floor (module docstring): z_min, eps in m, k_z in 1/s
        Block("eps"),
        Block("k_z"),
        Block("Kp", ("m", "m")),
        Block("Kv", ("m", "m")),
        *adaptation_blocks("_d", "pd"),
        *adaptation_blocks("_k", "pk"),
        *adaptation_blocks("_z", "pz"),
    ],
    work=[
        Block("singular", ()),
        # _visual_core: y_z (Eq. 99), its rate, L_z y_z (the floor), the errors
        Block("yz", ("pz",)),
        Block("dyz", ("pz",)),
        Block("Ly", ("pz",)),
        *(Block(k, (2,)) for k in ("e", "ex", "edx", "ez", "xr", "xrr")),
        Block("Yk", (2, "pk")),
        Block("Ytmp", (2, "pk")),
        Block("yke", ("pk",)),
        Block("Jh", (2, "n")),
        *(Block(k, ("n",)) for k in ("ev", "dq_r", "ddq_r", "s")),
        Block("w", ("pd",)),
        # _reference_velocity: r = ẑ x_r, its rate, the square solve, Ĵ' column by column
        Block("r", (2,)),
        Block("r2", (2,)),
        Block("A", (2, 2)),
        Block("Jd", (2, "n")),
        Block("basis", ("n",)),
        Block("zero", ("n",)),
        Block("jd", (2,)),
        *pinv_blocks(),  # m = 2
    ],
    state=[Block("theta_d_hat", ("pd",)), Block("theta_k_hat", ("pk",)),  # pk = 6n
           Block("theta_z_hat", ("pz",))],  # pz = 2n + 1  # fmt: skip
)
VZ_D, VZ_K, VZ_Z = VISUAL_LAYOUT.state_index("theta_d_hat", "theta_k_hat", "theta_z_hat")
V_ALPHA, V_ADAPT, V_ZMIN, V_EPS, V_KZ, V_KP, V_KV, V_LD, V_LK, V_LZ = VISUAL_LAYOUT.gains_index(
    "alpha", "adapt_depth", "z_min", "eps", "k_z", "Kp", "Kv", "L_d", "L_k", "L_z"
)
VW_SINGULAR = VISUAL_LAYOUT.work_index("singular")
(VW_YZ, VW_DYZ, VW_LY, VW_E, VW_EX, VW_EDX, VW_EZ, VW_XR, VW_XRR, VW_YK, VW_YTMP, VW_YKE, VW_JH,
 VW_EV, VW_DQR, VW_DDQR, VW_S, VW_W) = VISUAL_LAYOUT.work_index(
    "yz", "dyz", "Ly", "e", "ex", "edx", "ez", "xr", "xrr", "Yk", "Ytmp", "yke", "Jh",
    "ev", "dq_r", "ddq_r", "s", "w",
)  # fmt: skip
VW_R, VW_R2, VW_A, VW_JD, VW_BASIS, VW_ZERO, VW_JDV, VW_PINV = VISUAL_LAYOUT.work_index(
    "r", "r2", "A", "Jd", "basis", "zero", "jd", "pinv_A"
)
#: the end of the work blocks in the header (a V monitor sizes a work buffer by it)
VW_END = VISUAL_LAYOUT.work_end_index()


@kt.jit(cache=True, inline="always")
def _minus_jhat_dot_v(x, dx, yz, dq, v, thk, dthk, acc):
    """acc -= Ĵ' v, where Ĵ' v = Y_k(v) theta_k^' + Ydot_k(v) theta_k^ for a held v.

    Row r of Y_k(x, q, v) theta is w . theta[2n r : 2n (r + 1)] - x_r w . theta[4n:6n];
    its rate with v held is w' . theta[2n r : ..] - (dx_r w + x_r w') . theta[4n:6n].
    The sums run over the entries k = part n + i of w in order."""
    n = v.shape[0]
    for r in range(2):
        a = acc[r]
        for part in range(2):
            om = 0.0
            for i in range(n):
                om += v[i]
                w, _ = _w(yz, n, part, i, om, 0.0)
                a -= w * dthk[2 * n * r + part * n + i]
        for part in range(2):
            om = 0.0
            for i in range(n):
                om += v[i]
                w, _ = _w(yz, n, part, i, om, 0.0)
                a -= (-x[r] * w) * dthk[4 * n + part * n + i]
        for part in range(2):
            om = 0.0
            Om = 0.0
            for i in range(n):
                om += v[i]
                Om += dq[i]
                w, wd = _w(yz, n, part, i, om, Om)
                k = part * n + i
                a -= wd * thk[2 * n * r + k] - (dx[r] * w + x[r] * wd) * thk[4 * n + k]
        acc[r] = a


@kt.jit(cache=True, inline="always")
def _copy_2x2(Jh, A):
    for i in range(2):
        for j in range(2):
            A[i, j] = Jh[i, j]


@kt.kernel(None, cache=True, error_model="numpy", _nrt=False)  # a call: compiled once
def _reference_velocity(Jh, zh, dzh, xr, xrr, x, dx, yz, dq, thk, dthk, dqr, ddqr, work, gains):
    """dq_r = Ĵ^+ ẑ dx_r and its exact derivative ddq_r (module docstring); False
    where Ĵ (or Ĵ Ĵ^T) is singular. Scratch: the law's work blocks (VISUAL_LAYOUT)."""
    n = dq.shape[0]
    r, r2 = vec(work, gains, VW_R), vec(work, gains, VW_R2)
    A = mat(work, gains, VW_A, 2, 2)
    for i in range(2):
        r[i] = zh * xr[i]
    for i in range(2):
        r2[i] = dzh * xr[i] + zh * xrr[i]  # r'
    if n == 2:  # square: dq_r = Ĵ^-1 r, ddq_r = Ĵ^-1 (r' - Ĵ' dq_r)
        _copy_2x2(Jh, A)
        ok = lu_solve(A, r, 2, dqr)
        _minus_jhat_dot_v(x, dx, yz, dq, dqr, thk, dthk, r2)
        _copy_2x2(Jh, A)
        return lu_solve(A, r2, 2, ddqr) and ok
    # redundant: the pseudo-inverse reference of Eq. 105 with psi = 0, given Ĵ'
    Jd = mat(work, gains, VW_JD, 2, n)
    e, zero, jd = vec(work, gains, VW_BASIS), vec(work, gains, VW_ZERO), vec(work, gains, VW_JDV)
    for j in range(n):
        e[j] = 0.0
        zero[j] = 0.0
    for j in range(n):
        e[j] = 1.0
        jd[0], jd[1] = 0.0, 0.0
        _minus_jhat_dot_v(x, dx, yz, dq, e, thk, dthk, jd)
        e[j] = 0.0
        Jd[0, j], Jd[1, j] = -jd[0], -jd[1]
    return pinv_rates(Jh, Jd, r, r2, zero, zero, dqr, ddqr, work, gains, VW_PINV)


@kt.kernel(None, cache=True, _nrt=False)  # want_u: a runtime flag, one compilation; allocates nothing
def _visual_core(q, dq, x, dx, z, ref, gains, model, mp, u, dz, want_u, work):
    """Everything of Eq. 101-104; returns (ok, ẑ), s (n,) left in its work block (a
    kernel without reference counting returns no array). gains, state and work:
    VISUAL_LAYOUT (nothing is allocated)."""
    n = q.shape[0]
    alpha = scalar(gains, V_ALPHA)
    adapt = flag(gains, V_ADAPT)
    zmin, eps, kz = scalar(gains, V_ZMIN), scalar(gains, V_EPS), scalar(gains, V_KZ)
    Kp = vec(gains, gains, V_KP)
    Kv = vec(gains, gains, V_KV)
    Lz = vec(gains, gains, V_LZ + A_L)
    thd, thk, thz = vec(z, gains, VZ_D), vec(z, gains, VZ_K), vec(z, gains, VZ_Z)
    pk, pz = thk.shape[0], thz.shape[0]
    yz, dyz, Ly = vec(work, gains, VW_YZ), vec(work, gains, VW_DYZ), vec(work, gains, VW_LY)
    e, ex, edx = vec(work, gains, VW_E), vec(work, gains, VW_EX), vec(work, gains, VW_EDX)
    ez, xr, xrr = vec(work, gains, VW_EZ), vec(work, gains, VW_XR), vec(work, gains, VW_XRR)
    Yk, Ytmp = mat(work, gains, VW_YK, 2, pk), mat(work, gains, VW_YTMP, 2, pk)
    yke, Jh = vec(work, gains, VW_YKE), mat(work, gains, VW_JH, 2, n)
    ev, dqr, ddqr = vec(work, gains, VW_EV), vec(work, gains, VW_DQR), vec(work, gains, VW_DDQR)
    s, w = vec(work, gains, VW_S), vec(work, gains, VW_W)
    rp, rv, ra = reference_starts(2)
    _yz_into(q, yz)
    Om = 0.0
    for i in range(n):
        Om += dq[i]
        dyz[i] = -yz[n + i] * Om
        dyz[n + i] = yz[i] * Om
    dyz[2 * n] = 0.0
    zh = 0.0
    for i in range(pz):
        zh += yz[i] * thz[i]
    for i in range(2):
        ex[i] = x[i] - ref[rp + i]
        edx[i] = dx[i] - ref[rv + i]
    for i in range(2):
        e[i] = (
            Kp[2 * i] * ex[0] + Kp[2 * i + 1] * ex[1]
            + Kv[2 * i] * edx[0] + Kv[2 * i + 1] * edx[1]
        )  # fmt: skip
    for i in range(2):
        ez[i] = e[i] / zh
    # Eq. 103: theta_k^' = L_k Y_k(x, q, dq)^T ẑ^-1 e
    _yk_into(x, yz, dq, Yk)
    dthk = vec(dz, gains, VZ_K)
    for b in range(pk):
        yke[b] = Yk[0, b] * ez[0] + Yk[1, b] * ez[1]
    L_times(gains, V_LK, yke, dthk, 1.0)
    # Eq. 104 with the depth floor: theta_z^' = -L_z Y_z^T ẑ^-1 e, Y_z = dx y_z^T
    dthz = vec(dz, gains, VZ_Z)
    if adapt:
        g = dx[0] * ez[0] + dx[1] * ez[1]
        for a in range(pz):
            acc = 0.0
            for b in range(pz):
                acc += Lz[a * pz + b] * yz[b]
            dthz[a] = -acc * g
        # the floor (module docstring)
        lo = zmin + eps
        if zh < lo + eps:
            r = (lo + eps - zh) / eps
            sg = 1.0 if r >= 1.0 else r * r * (3.0 - 2.0 * r)
            ytau = 0.0
            yLy = 0.0
            for a in range(pz):
                acc = 0.0
                for b in range(pz):
                    acc += Lz[a * pz + b] * yz[b]
                Ly[a] = acc
                ytau += yz[a] * dthz[a]
                yLy += yz[a] * acc
            lam = sg * (max(0.0, -ytau) + kz * max(0.0, lo - zh)) / yLy
            for a in range(pz):
                dthz[a] += lam * Ly[a]
    else:
        for a in range(pz):
            dthz[a] = 0.0
    dzh = 0.0
    for i in range(pz):
        dzh += dyz[i] * thz[i] + yz[i] * dthz[i]
    # Ĵ (2 x n): columns Y_k(x, q, e_j) theta_k
    for j in range(n):
        ev[j] = 0.0
    for j in range(n):
        ev[j] = 1.0
        _yk_into(x, yz, ev, Ytmp)
        ev[j] = 0.0
        for i in range(2):
            acc = 0.0
            for k in range(pk):
                acc += Ytmp[i, k] * thk[k]
            Jh[i, j] = acc
    for i in range(2):
        xr[i] = ref[rv + i] - alpha * ex[i]
        xrr[i] = ref[ra + i] - alpha * edx[i]
    ok = _reference_velocity(Jh, zh, dzh, xr, xrr, x, dx, yz, dq, thk, dthk, dqr, ddqr, work, gains)
    for i in range(n):
        s[i] = dq[i] - dqr[i]
    if want_u:
        # Y theta_d^ and Y^T s without forming Y
        model[kt.REGRESSOR_PRODUCTS](q, dq, dqr, ddqr, thd, s, mp, u, w)
        for k in range(n):
            u[k] -= Jh[0, k] * ez[0] + Jh[1, k] * ez[1]  # Eq. 101
        _minus_L_times(gains, V_LD, w, vec(dz, gains, VZ_D))  # Eq. 102
    return ok and zh > 0.0, zh


@kt.kernel(kt.LAW_SIG, uses=("regressor_products",), cache=True, error_model="numpy", _nrt=False)
def visual_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Eq. 101-104 (module docstring)."""
    ok, _ = _visual_core(q, dq, x, dx, z, ref, gains, model, mp, u, dz, True, work)
    if not ok:
        work[start(gains, VW_SINGULAR)] = 1.0
        for k in range(q.shape[0]):
            u[k] = math.nan


@kt.kernel(kt.LYAPUNOV_SIG, uses=("inertia", "regressor_products"), cache=True, error_model="numpy")
def visual_lyapunov(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    """V of the module docstring, with the true M and parameters (truth = [theta_d,
    theta_k, theta_z]); without depth adaptation the theta_z term is left out."""
    n = q.shape[0]
    alpha = scalar(gains, V_ALPHA)
    adapt = flag(gains, V_ADAPT)
    u = np.empty(n)
    dz = np.empty(z.shape[0])
    work = np.empty(int(gains[VW_END]))  # the law's work size: V is a monitor, not the hot path
    ok, _ = _visual_core(q, dq, x, dx, z, ref, gains, plant, pp, u, dz, False, work)
    s = vec(work, gains, VW_S)
    if not ok:
        return math.nan
    v = kinetic(plant, pp, q, s)
    v += half_quadratic(x, reference(ref, x.shape[0])[0], gains, start(gains, V_KP))
    v += alpha * half_quadratic(x, reference(ref, x.shape[0])[0], gains, start(gains, V_KV))
    # truth: [theta_d, theta_k, theta_z], in the state's order (lyapunov_truth)
    thd, thk, thz = vec(z, gains, VZ_D), vec(z, gains, VZ_K), vec(z, gains, VZ_Z)
    pd, pk = thd.shape[0], thk.shape[0]
    v += _parameter_error(thd, truth[:pd], gains, V_LD)
    v += _parameter_error(thk, truth[pd : pd + pk], gains, V_LK)
    if adapt:  # without depth adaptation the theta_z term is not part of V
        v += _parameter_error(thz, truth[pd + pk :], gains, V_LZ)
    return v


@law(
    "visual-servo",
    required=("Kp", "Kv", "alpha", "Ld"),
    optional=("Lk", "Lz", "Lk_scale", "Lz_scale", "adapt_depth", "depth_floor"),
)
class VisualServo(Controller):
    """Vision-based adaptive Jacobian tracking with uncertain depth, Eq. 101-104.

    Parameters
    ----------
    model : VisualArm
        The controller's guess: its camera and link lengths give theta_k^(0) and
        theta_z^(0); its dynamics are not used beyond the regressor structure. The
        sizes follow from it: n joints, p_d dynamic parameters (7 for the chapter's
        arm), p_k = 6n and p_z = 2n + 1.
    Kp, Kv : (2, 2) or scalar, N m / px^2 and N m s / px^2 (in pixels Kp is about 1e-2).
    alpha : 1/s.
    Ld (p_d), Lk (p_k), Lz (p_z) : adaptation gains (scalars, diagonals or matrices).
    theta_d_hat0 : (p_d,), default zeros (the dynamics start unknown).
    adapt_depth : False keeps ẑ's parameters fixed at the guess (the fixed-depth
        adaptive Jacobian controller, for comparison: then V is not a Lyapunov function).
    depth_floor : (z_min, eps, k_z) m, m, 1/s of the floor projection, or None to turn it off.

    State: ``theta_d_hat`` (p_d), ``theta_k_hat`` (p_k), ``theta_z_hat`` (p_z).
    """

    law_kernel = staticmethod(visual_law)
    lyapunov_kernel = staticmethod(visual_lyapunov)
    space = "task"
    needs_measurement = True
    equation = "Eq. 101-104"
    name = "visual-servo"
    layout = VISUAL_LAYOUT

    def __init__(self, model, Kp, Kv, alpha, Ld, Lk=None, Lz=None, theta_d_hat0=None,
                 adapt_depth: bool = True, depth_floor=(0.10, 0.05, 5.0), Lk_scale=None,
                 Lz_scale=None):  # fmt: skip
        if not isinstance(model, VisualArm):
            raise InputError("model: expected a VisualArm (the arm and its camera model)")
        super().__init__(model)
        self._gains(2, Kp=Kp, Kv=Kv)  # on the image plane (pixels)
        self.alpha = positive_scalar("alpha", alpha)
        self.adapt_depth = bool(adapt_depth)
        if depth_floor is None:
            floor = (-1.0, 1.0, 0.0)  # never active (ẑ > 0 always)
        else:
            floor = tuple(float(v) for v in depth_floor)
            if len(floor) != 3 or not (floor[0] > 0 and floor[1] > 0 and floor[2] >= 0):
                raise InputError("depth_floor: expected (z_min > 0 m, eps > 0 m, k_z >= 0 1/s)")
        self.depth_floor = depth_floor
        n, pd = model.n, model.p_d
        pk, pz = visual_sizes(n)
        d0 = np.zeros(pd) if theta_d_hat0 is None else theta_d_hat0
        # vision.md, pitfall 4: L = gamma diag(sigma^2), sigma the size of each group of the guess
        Lk = _grouped("Lk", Lk, Lk_scale, model.kinematic_params,
                      (slice(0, 2 * n), slice(2 * n, 4 * n), slice(4 * n, 6 * n)))  # fmt: skip
        Lz = _grouped("Lz", Lz, Lz_scale, model.depth_params, (slice(0, 2 * n), slice(2 * n, pz)))
        self.dyn = adaptation_block("theta_d_hat", Ld, d0, None, pd, "Ld")
        self.kin = adaptation_block("theta_k_hat", Lk, model.kinematic_params, None, pk, "Lk")
        self.dep = adaptation_block("theta_z_hat", Lz, model.depth_params, None, pz, "Lz")
        if not model.depth_params[-1] > 0:
            raise InputError("model: the camera guess puts the arm behind the camera")
        self.projection = None
        self.z0 = np.ascontiguousarray(np.concatenate([self.dyn.z0, self.kin.z0, self.dep.z0]))
        self._pack(
            {"n": model.n, "m": 2, "pd": pd, "pk": pk, "pz": pz},
            alpha=self.alpha,
            adapt_depth=self.adapt_depth,
            z_min=floor[0],
            eps=floor[1],
            k_z=floor[2],
            Kp=self.Kp,
            Kv=self.Kv,
            **self.dyn.blocks("_d"),
            **self.kin.blocks("_k"),
            **self.dep.blocks("_z"),
        )
        self.singular_flag = self.work_offset(SINGULAR_FLAG)
        if not self.adapt_depth:
            self.equation = "Eq. 101-103, fixed depth"
            self.name = "visual-servo-fixed-depth"

    def lyapunov_valid(self, plant) -> bool:
        return self.adapt_depth

    def lyapunov_truth(self, plant):
        if not isinstance(plant, VisualArm):
            return None
        return np.concatenate([plant.dynamic_params, plant.kinematic_params, plant.depth_params])

    def estimated_depth(self, result) -> np.ndarray:
        """ẑ(t) (N,) m from the recorded theta_z^."""
        yz = np.array([_yz(np.ascontiguousarray(q)) for q in result.q])
        return np.sum(yz * result.theta_z_hat, axis=1)

    def metrics(self, result, plant) -> dict:
        zt = np.array([plant.depth(q) for q in result.q])
        zh = self.estimated_depth(result)
        late = result.t >= result.t[-1] - 5.0
        e = np.linalg.norm(result.error, axis=1)
        result.extra["depth"] = zt
        result.extra["depth_estimate"] = zh
        return {
            "error_unit": "px",
            "rms_last_5s": float(np.sqrt(np.mean(e[late] ** 2))),
            "depth_min": float(zt.min()),
            "depth_max": float(zt.max()),
            "depth_estimate_min": float(zh.min()),
            "depth_ratio_final": float(zh[-1] / zt[-1]),
            "adapt_depth": self.adapt_depth,
        }


def _grouped(name, L, scale, guess, groups):
    """L as given, or ``scale * diag(sigma^2)`` with sigma the RMS of each group of
    the initial guess (the parameters differ by orders of magnitude)."""
    if (L is None) == (scale is None):
        raise InputError(f"{name}: give {name} or {name}_scale (not both)")
    if L is not None:
        return L
    k = positive_scalar(f"{name}_scale", scale)
    out = np.empty_like(guess)
    for g in groups:
        out[g] = np.mean(guess[g] ** 2)
    if not np.all(out > 0):
        raise InputError(f"{name}_scale: a group of the initial guess is all zero")
    return k * out
