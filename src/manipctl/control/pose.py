"""Pose laws (issue 41): Cartesian impedance and operational-space control of a
frame's full pose, position and orientation, on any URDF arm.

The task is a frame of the controller's model (default: its tip) with a fixed tool
offset, ``UrdfRobot.frame_spec``; its pose comes from the chain's own kinematics
(``chain_frame_pose``, ``chain_frame_jacobian``, ``chain_frame_drift``), called
directly: a pose law needs a URDF arm (:class:`~manipctl.robots.urdf.UrdfRobot`) as
its model and as the plant it is checked on. The reference is a pose reference
(``space = "pose"``, :class:`manipctl.references.pose.PoseReference`): ``[p, r | v,
w | a, alpha]``, r the world-frame rotation vector of R_d.

The pose error, in world coordinates, linear part first (docs/pose.md)::

    e = [p - p_d, e_o]
    e_o = -R vec(q^-1 (x) q_d), q_d flipped where q_d . q < 0   error = "quaternion"
                                 (libfranka's: sin(theta / 2) times the axis)
    e_o = log(R R_d^T)                                          error = "rotvec"
                                 (theta times the axis)

Both point from the desired orientation to the current one, as p - p_d points from
the desired position to the current one; both are computed from R and R_d, so the
sign of a quaternion never enters (the flip only picks the shorter way round).
"""

from __future__ import annotations

import math

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError
from ..layout import Block, LawLayout, flag, integer, mat, reference_starts, scalar, start, vec
from ..references.pose import POSE_K, PoseReference
from ..robots.base import same_model
from ..robots.chain import kinematics as chain
from ..so3 import exp_into, log3, quat_error3, rotation_error3
from .base import Controller, gain_matrix, kinetic, positive_scalar
from .joint_space import _same_gravity, _same_kinematics
from .registry import law

__all__ = ["CartesianImpedance", "OperationalSpace", "ERRORS"]

#: the orientation errors (module docstring), by their code in the gains
ERRORS = ("quaternion", "rotvec")
QUATERNION, ROTVEC = 0, 1
_FREE = {"cache": True, "_nrt": False}
_INLINE = {"cache": True, "inline": "always", "_nrt": False}


# --- helpers shared by the laws and their V ------------------------------------------
@kt.jit(**_FREE)
def pose_error(q, p, spec, ref, kind, R, Rd, x, e):
    """e (6,) = [p - p_d, e_o] of the frame ``spec`` at q (module docstring), with its
    pose into R (3, 3), x (3,) and R_d into Rd (R R_d^T for the rotation vector);
    returns cos(theta / 2) >= 0, theta the angle between R and R_d."""
    rp = reference_starts(POSE_K)[0]
    chain.chain_frame_pose(q, p, spec, R, x)
    exp_into(ref[rp + 3], ref[rp + 4], ref[rp + 5], Rd)
    for i in range(3):
        e[i] = x[i] - ref[rp + i]
    if kind == ROTVEC:
        e[3], e[4], e[5] = rotation_error3(R, Rd, Rd)
        return math.cos(0.5 * math.sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5]))
    e[3], e[4], e[5], eta = quat_error3(R, Rd)
    return eta


@kt.jit(**_INLINE)
def _clip(e, o, c):
    """Scale e[o : o + 3] to a norm of at most c (c = inf: as it is)."""
    s = math.sqrt(e[o] * e[o] + e[o + 1] * e[o + 1] + e[o + 2] * e[o + 2])
    if s > c:
        f = c / s
        for i in range(3):
            e[o + i] *= f


@kt.jit(**_FREE)
def cholesky_factor(A, m):
    """The Cholesky factor L of the leading m x m block of the symmetric positive
    definite A, into its lower triangle; returns False where A is not positive definite."""
    for j in range(m):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, m):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    return True


@kt.jit(**_FREE)
def cholesky_resolve(L, b, m):
    """Solve L L^T x = b[:m] in place, with the factor :func:`cholesky_factor` left in
    L's lower triangle."""
    for i in range(m):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * b[k]
        b[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, m):
            s -= L[k, i] * b[k]
        b[i] = s / L[i, i]


@kt.jit(**_FREE)
def cholesky_solve(A, b, m):
    """Solve A x = b for the leading m x m block of the symmetric positive definite A
    (its lower triangle overwritten with its Cholesky factor) and the first m entries
    of b (overwritten with x); returns False where A is not positive definite."""
    if not cholesky_factor(A, m):
        return False
    cholesky_resolve(A, b, m)
    return True


@kt.jit(**_FREE)
def posture(q, dq, gains, i_kns, i_dns, i_qns, y):
    """y (n,) = K_ns (q_ns - q) - D_ns dq, the null-space term's joint torque before its
    projection (the gains blocks at the indices given)."""
    qns = vec(gains, gains, i_qns)
    kns, dns = scalar(gains, i_kns), scalar(gains, i_dns)
    for j in range(q.shape[0]):
        y[j] = kns * (qns[j] - q[j]) - dns * dq[j]


@kt.jit(**_INLINE)
def jacobian_times(J, v, out):
    """out (6,) = J v, v (n,)."""
    for i in range(6):
        acc = 0.0
        for j in range(v.shape[0]):
            acc += J[i, j] * v[j]
        out[i] = acc


@kt.jit(**_INLINE)
def add_transpose_times(J, f, u):
    """u (n,) += J^T f, f (6,): a task-space wrench as joint torques."""
    for j in range(u.shape[0]):
        acc = 0.0
        for i in range(6):
            acc += J[i, j] * f[i]
        u[j] += acc


@kt.jit(**_FREE)
def jacobian_velocity(J, dq, ref, f):
    """f (6,) = J dq - [v_d, w_d]: the frame's velocity error (world)."""
    rv = reference_starts(POSE_K)[1]
    jacobian_times(J, dq, f)
    for i in range(6):
        f[i] -= ref[rv + i]


# --- Cartesian impedance -------------------------------------------------------------
IMPEDANCE_LAYOUT = LawLayout(
    gains=[Block("frame", (chain.FRAME_SPEC_SIZE,)), Block("K", (6, 6)), Block("D", (6, 6)),
           Block("K_ns", ()), Block("D_ns", ()), Block("q_ns", ("n",)), Block("ns_damping", ()),
           Block("clip", (2,)), Block("error", (), "int"), Block("coriolis", (), "flag"),
           Block("null_space", (), "flag")],
    work=[Block("J", (6, "n")), Block("R", (3, 3)), Block("Rd", (3, 3)), Block("x", (3,)), Block("e", (6,)),
          Block("de", (6,)), Block("A", (6, 6)), Block("s", (6,)), Block("y", ("n",)), Block("h", ("n",))],
)  # fmt: skip
(I_FRAME, I_K, I_D, I_KNS, I_DNS, I_QNS, I_LAM, I_CLIP, I_ERR, I_COR,
 I_NS) = IMPEDANCE_LAYOUT.gains_index("frame", "K", "D", "K_ns", "D_ns", "q_ns", "ns_damping", "clip", "error",
                                      "coriolis", "null_space")  # fmt: skip
W_J, W_R, W_RD, W_X, W_E, W_DE, W_A, W_S, W_Y, W_H = IMPEDANCE_LAYOUT.work_index(
    "J", "R", "Rd", "x", "e", "de", "A", "s", "y", "h")


@kt.jit(**_INLINE)
def damped_gram(J, y, lam, A, s, m):
    """The damped least-squares system of J's first m rows: A[:m, :m] = J_m J_m^T +
    lam^2 I and s[:m] = J_m y, y (n,) (what :func:`cholesky_solve` then solves)."""
    n = y.shape[0]
    for i in range(m):
        acc = 0.0
        for j in range(n):
            acc += J[i, j] * y[j]
        s[i] = acc
        for k in range(i + 1):
            acc = 0.0
            for j in range(n):
                acc += J[i, j] * J[k, j]
            A[i, k] = acc
            A[k, i] = acc
        A[i, i] += lam * lam


@kt.jit(**_FREE)
def null_space_torque(J, y, A, s, lam, u):
    """u += (I - J^T J^T#) y, J^T# = (J J^T + lam^2 I)^-1 J the damped pseudo-inverse
    of J^T (franka_ros's, by its SVD: V S / (S^2 + lam^2) U^T, the same matrix)."""
    n = y.shape[0]
    damped_gram(J, y, lam, A, s, 6)
    if not cholesky_solve(A, s, 6):
        kt._nan_vec(u)
        return
    for j in range(n):
        acc = y[j]
        for i in range(6):
            acc -= J[i, j] * s[i]
        u[j] += acc


@kt.kernel(kt.LAW_SIG, uses=("gravity", "bias"), cache=True, error_model="numpy", _nrt=False)
def cartesian_impedance_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Cartesian impedance (libfranka's and franka_ros's form)::

        u = J^T (-K e - D (J dq - [v_d; w_d])) + (I - J^T J^T#) (K_ns (q_ns - q) - D_ns dq) + g^(q)
            [+ C^(q, dq) dq with coriolis]

    gains and work: IMPEDANCE_LAYOUT; e clipped per part (``clip``)."""
    n = q.shape[0]
    spec = vec(gains, gains, I_FRAME)
    K = vec(gains, gains, I_K)
    D = vec(gains, gains, I_D)
    J = mat(work, gains, W_J, 6, n)
    R = mat(work, gains, W_R, 3, 3)
    Rd = mat(work, gains, W_RD, 3, 3)
    xf = vec(work, gains, W_X)
    e = vec(work, gains, W_E)
    de = vec(work, gains, W_DE)
    pose_error(q, mp, spec, ref, integer(gains, I_ERR), R, Rd, xf, e)
    clip = start(gains, I_CLIP)
    _clip(e, 0, gains[clip])
    _clip(e, 3, gains[clip + 1])
    chain.chain_frame_jacobian(q, mp, spec, J)
    jacobian_velocity(J, dq, ref, de)
    s = vec(work, gains, W_S)
    for i in range(6):  # the wrench F = -K e - D de, into s
        acc = 0.0
        for j in range(6):
            acc -= K[6 * i + j] * e[j] + D[6 * i + j] * de[j]
        s[i] = acc
    if flag(gains, I_COR):
        # C(q, dq) dq + g, not the model's damping or friction (libfranka's coriolis): C dq
        # is even in dq, damping and friction odd, so it is the mean of h(q, dq) and
        # h(q, -dq), two O(n) passes (the n x n matrix C costs four times as much)
        y = vec(work, gains, W_Y)
        h = vec(work, gains, W_H)
        for j in range(n):
            y[j] = -dq[j]
        model[kt.BIAS](q, dq, mp, u)
        model[kt.BIAS](q, y, mp, h)
        for j in range(n):
            u[j] = 0.5 * (u[j] + h[j])
    else:
        model[kt.GRAVITY](q, mp, u)
    add_transpose_times(J, s, u)
    if flag(gains, I_NS):
        y = vec(work, gains, W_Y)
        posture(q, dq, gains, I_KNS, I_DNS, I_QNS, y)
        null_space_torque(J, y, mat(work, gains, W_A, 6, 6), s, scalar(gains, I_LAM), u)


@kt.jit(cache=True)
def pose_potential(q, pp, gains, i_frame, i_k, i_err, ref):
    """1/2 e_p^T K_pp e_p + the orientation's potential with k_o = K[3, 3]: 2 k_o (1 -
    cos(theta / 2)) for the quaternion error, k_o theta^2 / 2 for the rotation vector
    (docs/pose.md), the frame's pose from the plant's data ``pp``."""
    R, Rd, x, e = np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty(6)
    kind = integer(gains, i_err)
    eta = pose_error(q, pp, vec(gains, gains, i_frame), ref, kind, R, Rd, x, e)
    K = vec(gains, gains, i_k)
    V = 0.0
    for i in range(3):
        for j in range(3):
            V += 0.5 * e[i] * K[6 * i + j] * e[j]
    ko = K[6 * 3 + 3]
    if kind == QUATERNION:
        V += 2.0 * ko * (1.0 - eta)
    else:
        V += 0.5 * ko * (e[3] * e[3] + e[4] * e[4] + e[5] * e[5])
    return V


@kt.kernel(kt.LYAPUNOV_SIG, uses=("inertia",), cache=True, error_model="numpy")
def cartesian_impedance_lyapunov(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    """V = 1/2 dq^T M(q) dq + the pose potential (:func:`pose_potential`), with the
    true M and the plant's kinematics; with the null space, + K_ns (q - q_ns)^T (q - q_ns) / 2."""
    V = kinetic(plant, pp, q, dq) + pose_potential(q, pp, gains, I_FRAME, I_K, I_ERR, ref)
    if flag(gains, I_NS):
        kns = scalar(gains, I_KNS)
        qns = vec(gains, gains, I_QNS)
        for j in range(q.shape[0]):
            V += 0.5 * kns * (q[j] - qns[j]) ** 2
    return V


# --- operational space -----------------------------------------------------------------
OSC_LAYOUT = LawLayout(
    gains=[Block("frame", (chain.FRAME_SPEC_SIZE,)), Block("Kp", (6, 6)), Block("Kd", (6, 6)),
           Block("K_ns", ()), Block("D_ns", ()), Block("q_ns", ("n",)), Block("damping", ()),
           Block("error", (), "int"), Block("split", (), "flag"), Block("null_space", (), "flag"),
           Block("feedforward", (), "flag")],
    work=[Block("J", (6, "n")), Block("M", ("n", "n")), Block("X", ("n", 6)), Block("R", (3, 3)),
          Block("Rd", (3, 3)), Block("x", (3,)), Block("e", (6,)), Block("de", (6,)), Block("a", (6,)),
          Block("L", (6, 6)), Block("A", (6, 6)), Block("F", (6,)), Block("y", ("n",)), Block("col", ("n",))],
)  # fmt: skip
(O_FRAME, O_KP, O_KD, O_KNS, O_DNS, O_QNS, O_LAM, O_ERR, O_SPLIT, O_NS,
 O_FF) = OSC_LAYOUT.gains_index("frame", "Kp", "Kd", "K_ns", "D_ns", "q_ns", "damping", "error", "split",
                                "null_space", "feedforward")  # fmt: skip
(V_J, V_M, V_X, V_R, V_RD, V_XF, V_E, V_DE, V_A, V_L, V_AA, V_F, V_Y,
 V_COL) = OSC_LAYOUT.work_index("J", "M", "X", "R", "Rd", "x", "e", "de", "a", "L", "A", "F", "y", "col")


@kt.jit(**_FREE)
def damped_inverse_times(Li, A, a, F, lam, split):
    """F = Lambda a with Lambda the damped pseudo-inverse of the symmetric Lambda^-1 =
    Li (6, 6): (Li^2 + lam^2 I)^-1 Li (eigenvalues s / (s^2 + lam^2); Li^-1 itself at
    lam = 0), of the whole, or (``split``) of its position and orientation blocks, the
    coupling dropped. Li is kept, A is scratch; returns False where it cannot solve."""
    for b in range(2 if split else 1):
        o = 3 * b
        m = 3 if split else 6
        if lam == 0.0:  # Li F = a itself (squaring Li would square its condition number)
            for i in range(m):
                F[o + i] = a[o + i]
                for k in range(m):
                    A[i, k] = Li[o + i, o + k]
            if not cholesky_solve(A, F[o : o + m], m):
                return False
            continue
        for i in range(m):  # F = Li a (the right side), A = Li^2 + lam^2 I
            acc = 0.0
            for j in range(m):
                acc += Li[o + i, o + j] * a[o + j]
            F[o + i] = acc
            for k in range(i + 1):
                acc = 0.0
                for j in range(m):
                    acc += Li[o + i, o + j] * Li[o + j, o + k]
                A[i, k] = acc
                A[k, i] = acc
            A[i, i] += lam * lam
        if not cholesky_solve(A, F[o : o + m], m):
            return False
    return True


@kt.kernel(kt.LAW_SIG, uses=("inertia", "bias"), cache=True, error_model="numpy", _nrt=False)
def operational_space_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Operational-space control (Khatib)::

        u = J^T Lambda ([a_d; alpha_d] - Kp e - Kd (J dq - [v_d; w_d]) - dJ/dt dq) + h^(q, dq)
            + (I - J^T Jbar^T) M^ (K_ns (q_ns - q) - D_ns dq)

    Lambda = (J M^-1 J^T)^-1 by the damped pseudo-inverse (:func:`damped_inverse_times`),
    Jbar = M^-1 J^T Lambda, h^ = C dq + D dq + g: the dynamically consistent null space
    (its torque gives the frame no acceleration). gains and work: OSC_LAYOUT."""
    n = q.shape[0]
    spec = vec(gains, gains, O_FRAME)
    Kp = vec(gains, gains, O_KP)
    Kd = vec(gains, gains, O_KD)
    J = mat(work, gains, V_J, 6, n)
    M = mat(work, gains, V_M, n, n)
    X = mat(work, gains, V_X, n, 6)
    e = vec(work, gains, V_E)
    de = vec(work, gains, V_DE)
    a = vec(work, gains, V_A)
    Li = mat(work, gains, V_L, 6, 6)
    F = vec(work, gains, V_F)
    col = vec(work, gains, V_COL)
    pose_error(q, mp, spec, ref, integer(gains, O_ERR), mat(work, gains, V_R, 3, 3),
               mat(work, gains, V_RD, 3, 3), vec(work, gains, V_XF), e)  # fmt: skip
    chain.chain_frame_jacobian(q, mp, spec, J)
    jacobian_velocity(J, dq, ref, de)
    chain.chain_frame_drift(q, dq, mp, spec, a)  # a = dJ/dt dq for now
    ff = 1.0 if flag(gains, O_FF) else 0.0
    ra = reference_starts(POSE_K)[2]
    for i in range(6):
        acc = ff * ref[ra + i] - a[i]
        for j in range(6):
            acc -= Kp[6 * i + j] * e[j] + Kd[6 * i + j] * de[j]
        a[i] = acc
    model[kt.INERTIA](q, mp, M)
    # X = M^-1 J^T, column by column, M factored once (M's lower triangle becomes L)
    if not cholesky_factor(M, n):
        kt._nan_vec(u)
        return
    for i in range(6):
        for j in range(n):
            col[j] = J[i, j]
        cholesky_resolve(M, col, n)
        for j in range(n):
            X[j, i] = col[j]
    for i in range(6):  # Lambda^-1 = J X
        for k in range(i + 1):
            acc = 0.0
            for j in range(n):
                acc += J[i, j] * X[j, k]
            Li[i, k] = acc
            Li[k, i] = acc
    lam = scalar(gains, O_LAM)
    AA = mat(work, gains, V_AA, 6, 6)
    split = flag(gains, O_SPLIT)
    if not damped_inverse_times(Li, AA, a, F, lam, split):
        kt._nan_vec(u)
        return
    model[kt.BIAS](q, dq, mp, u)
    add_transpose_times(J, F, u)
    if flag(gains, O_NS):
        # tau_0 = M y; (I - J^T Jbar^T) tau_0 = M y - J^T Lambda J y (Jbar^T M y = Lambda J y)
        y = vec(work, gains, V_Y)
        posture(q, dq, gains, O_KNS, O_DNS, O_QNS, y)
        model[kt.INERTIA](q, mp, M)  # M again (its factor took its place)
        jacobian_times(J, y, a)
        if not damped_inverse_times(Li, AA, a, F, lam, split):
            kt._nan_vec(u)
            return
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += M[i, j] * y[j]
            for k in range(6):
                acc -= J[k, i] * F[k]
            u[i] += acc


@kt.kernel(kt.LYAPUNOV_SIG, uses=(), cache=True, error_model="numpy")
def operational_space_lyapunov(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    """V = 1/2 de^T de with de = J dq - [v_d; w_d], plus the pose potential with Kp (:func:`pose_potential`),
    the plant's kinematics: the closed loop's energy per unit task inertia."""
    n = q.shape[0]
    J = np.empty((6, n))
    de = np.empty(6)
    chain.chain_frame_jacobian(q, pp, vec(gains, gains, O_FRAME), J)
    jacobian_velocity(J, dq, ref, de)
    V = pose_potential(q, pp, gains, O_FRAME, O_KP, O_ERR, ref)
    for i in range(6):
        V += 0.5 * de[i] * de[i]
    return V


# --- the classes ------------------------------------------------------------------------
def _urdf(model, field: str = "model"):
    from ..robots.urdf import UrdfRobot

    if not isinstance(model, UrdfRobot):
        raise InputError(f"{field}: a pose law needs a URDF arm (its frames), got {type(model).__name__}")
    return model


def _tool(tool):
    """tool = None, (R (3, 3), t (3,)) or {position = [..], orientation = {..}} -> (R, t) or None."""
    if tool is None:
        return None
    if isinstance(tool, dict):
        from ..references.pose import _vector3, orientation

        unknown = set(tool) - {"position", "orientation"}
        if unknown:
            raise InputError(f"tool: expected the keys position and orientation, got {sorted(unknown)}")
        t = _vector3("tool.position", tool.get("position", (0.0, 0.0, 0.0)))
        R = orientation("tool.orientation", tool["orientation"]) if "orientation" in tool else np.eye(3)
        return R, t
    return tool


def damping_from(name: str, K: np.ndarray, D=None, zeta=None) -> np.ndarray:
    """D given directly (a gain: number, 6 numbers or 6 x 6, symmetric positive
    definite), or as the damping ratio zeta: D = 2 zeta K^(1/2) (libfranka's 2 sqrt(K)
    at zeta = 1); zeta = 1 without either."""
    if D is not None and zeta is not None:
        raise InputError(f"{name}: give the damping or its ratio (damping_ratio), not both")
    if D is not None:
        return gain_matrix(name, D, 6)
    z = 1.0 if zeta is None else positive_scalar("damping_ratio", zeta)
    w, V = np.linalg.eigh(K)
    return np.ascontiguousarray(2.0 * z * (V * np.sqrt(w)) @ V.T)


def check_reach(plant, frame, tool, reference) -> None:
    """An InputError naming ``reference`` when a position of its path lies outside the
    ball that ``frame`` (with ``tool``) of ``plant`` cannot leave (:meth:`UrdfRobot.reach`)."""
    if not isinstance(reference, PoseReference):  # not a pose reference: the space check says so
        return
    c, r = plant.reach(frame, tool)
    P = reference.waypoints()
    d = np.linalg.norm(P - c, axis=1)
    i = int(np.argmax(d))
    if d[i] > r:
        name = plant.info.get("example") or "the arm"
        raise InputError(
            f"reference: the position {np.round(P[i], 4).tolist()} m is out of reach of {name}'s frame "
            f"{frame!r}: {d[i]:.3f} m from joint 1's origin {np.round(c, 4).tolist()}, farther than the "
            f"{r:.3f} m the arm can stretch"
        )


class _PoseLaw(Controller):
    """What the pose laws share: the frame, the null space, the checks."""

    space = "pose"
    needs_measurement = False

    def reference_size(self) -> int:
        return POSE_K

    def _common(self, model, frame, tool, error, q_ns, K_ns, D_ns):
        _urdf(model)
        if error not in ERRORS:
            raise InputError(f"error: expected one of {', '.join(map(repr, ERRORS))}, got {error!r}")
        self.frame = frame if frame is not None else model.info.get("tip")
        self.tool = _tool(tool)
        spec = model.frame_spec(self.frame, self.tool)
        null_space = q_ns is not None or D_ns is not None
        if q_ns is not None:
            try:
                q_ns = np.asarray(q_ns, dtype=float).reshape(model.n)
            except (TypeError, ValueError):
                raise InputError(f"q_ns: expected {model.n} joint angles (rad)") from None
            if not np.all(np.isfinite(q_ns)):
                raise InputError("q_ns: expected finite joint angles (rad)")
            K_ns = 0.5 if K_ns is None else positive_scalar("K_ns", K_ns)
            D_ns = 2.0 * math.sqrt(K_ns) if D_ns is None else positive_scalar("D_ns", D_ns)
        elif K_ns is not None:
            raise InputError("K_ns: a null-space stiffness pulls toward a posture q_ns; give q_ns")
        else:  # damping of the self-motion alone, or no null-space term
            q_ns, K_ns = np.zeros(model.n), 0.0
            D_ns = 0.0 if D_ns is None else positive_scalar("D_ns", D_ns)
        self.error_kind, self.null_space = error, null_space
        self.q_ns, self.K_ns, self.D_ns = q_ns, K_ns, D_ns
        return spec

    def check_first_call(self, plant, reference, q0, dq0, z0) -> None:
        """The plant is a URDF arm, and the reference's path lies within the reach of
        the law's frame (:meth:`UrdfRobot.reach`): one InputError line otherwise."""
        _urdf(plant, "plant")
        check_reach(plant, self.frame, self.tool, reference)

    def _isotropic(self, K) -> bool:
        """Whether K is block diagonal with an orientation block k_o I (the potential
        of pose_potential is K's exactly then)."""
        off = np.abs(K[:3, 3:]).max() + np.abs(K[3:, :3]).max()
        Ko = K[3:, 3:]
        return bool(off == 0 and np.allclose(Ko, Ko[0, 0] * np.eye(3), rtol=1e-12, atol=0))

    def _same_kinematics(self, plant) -> bool:
        """The plant is a URDF arm (its frames) with the model's kinematics."""
        from ..robots.urdf import UrdfRobot

        return isinstance(plant, UrdfRobot) and _same_kinematics(self.model, plant)

    def records(self, result, plant) -> dict:
        """``pose`` (N, 6) = [p (m), log R (rad)], the frame's true pose (the plant's
        kinematics, the law's frame and tool), and ``pose_error`` (N, 6) = [p - p_d (m),
        log(R R_d^T) (rad)], world frame, whatever error the law feeds back."""
        if not self._same_frames(plant):
            return {}
        try:
            spec = self.record_spec(plant)
        except InputError:  # a plant without the law's frame: no pose records (the error falls back)
            return {}
        pp = plant.kernel_params()
        N = result.t.shape[0]
        pose, err, sigma = np.empty((N, 6)), np.empty((N, 6)), np.empty(N)
        R, Rd, x = np.empty((3, 3)), np.empty((3, 3)), np.empty(3)
        J = np.empty((6, plant.n))
        ref = np.empty(3 * POSE_K)
        for i in range(N):
            ref[:POSE_K] = result.pos_d[i]
            e = err[i]
            q = np.ascontiguousarray(result.q[i])
            pose_error(q, pp, spec, ref, ROTVEC, R, Rd, x, e)
            pose[i, :3] = x
            pose[i, 3:] = log3(R)
            chain.chain_frame_jacobian(q, pp, spec, J)
            sigma[i] = np.linalg.svd(J, compute_uv=False)[-1] if np.all(np.isfinite(J)) else np.nan
        return {"pose": pose, "pose_error": err, "sigma_min": sigma,
                "damping": np.full(N, self.pinv_damping)}  # fmt: skip

    def record_spec(self, plant) -> np.ndarray:
        """The frame spec, on the plant, of the pose the records and the outcome read:
        the law's frame and tool."""
        return plant.frame_spec(self.frame, self.tool)

    def _same_frames(self, plant) -> bool:
        from ..robots.urdf import UrdfRobot

        return isinstance(plant, UrdfRobot) and plant.n == self.model.n

    def metrics(self, result, plant) -> dict:
        """The pose error: position in mm and orientation in degrees, per axis (world)
        and as norms, at the end and as RMS over the run and over its last 5 s."""
        err = result.extra.get("pose_error")
        if err is None or err.shape[0] == 0:
            return {}
        mm, deg = err[:, :3] * 1e3, np.degrees(err[:, 3:])
        last = result.t >= result.t[-1] - 5.0
        out = {"final_position_error_mm": float(np.linalg.norm(mm[-1])),
               "final_orientation_error_deg": float(np.linalg.norm(deg[-1])),
               "final_position_error_mm_axes": mm[-1].tolist(),
               "final_orientation_error_deg_axes": deg[-1].tolist()}  # fmt: skip
        for tag, sel in (("", slice(None)), ("_last_5s", last)):
            out[f"rms_position_error_mm{tag}"] = float(np.sqrt(np.mean(np.sum(mm[sel] ** 2, axis=1))))
            out[f"rms_orientation_error_deg{tag}"] = float(np.sqrt(np.mean(np.sum(deg[sel] ** 2, axis=1))))
        out["peak_position_error_mm"] = float(np.linalg.norm(mm, axis=1).max())
        out["peak_orientation_error_deg"] = float(np.linalg.norm(deg, axis=1).max())
        sigma = result.extra.get("sigma_min")
        if sigma is not None and np.any(np.isfinite(sigma)):
            out["sigma_min_min"] = float(np.nanmin(sigma))  # J's smallest singular value, its least over the run
            out["pinv_damping"] = self.pinv_damping
        if self.K_ns > 0:  # how far the posture is from q_ns, at the start and the end (rad)
            out["posture_error_rad_initial"] = float(np.linalg.norm(result.q[0] - self.q_ns))
            out["posture_error_rad_final"] = float(np.linalg.norm(result.q[-1] - self.q_ns))
        out["pose_outcome"] = self.outcome(result, plant, out)
        return out

    #: where a run counts as arrived: mm and degrees (the convergence claims' numbers)
    ARRIVED = (1.0, 0.1)

    def outcome(self, result, plant, m) -> str:
        """How the run ended for its pose, in words: "converged" (within ARRIVED at
        the end), else why not: stalled at a singularity (J's smallest singular value
        below 0.02 with the arm at rest: the error left lies where J^T cannot push),
        stalled elsewhere (a local minimum of the potential), or still moving."""
        if m["final_position_error_mm"] < self.ARRIVED[0] and m["final_orientation_error_deg"] < self.ARRIVED[1]:
            return "converged"
        q, dq = np.ascontiguousarray(result.q[-1]), result.dq[-1]
        J = np.empty((6, plant.n))
        chain.chain_frame_jacobian(q, plant.kernel_params(), self.record_spec(plant), J)
        sigma = float(np.linalg.svd(J, compute_uv=False)[-1])
        speed = float(np.linalg.norm(dq))
        left = f"{m['final_position_error_mm']:.3g} mm and {m['final_orientation_error_deg']:.3g} deg left"
        if speed > 0.05:
            return f"still moving ({speed:.2g} rad/s) at the end, {left}"
        if sigma < 0.02:
            return (f"stalled at a singularity: J's smallest singular value {sigma:.2g} with the arm at rest "
                    f"({speed:.2g} rad/s), {left}")  # fmt: skip
        return f"stalled at rest ({speed:.2g} rad/s) away from a singularity (a local minimum), {left}"

    def describe(self) -> dict:
        out = super().describe()
        out.update(frame=self.frame, error=self.error_kind, null_space=self.null_space)
        return out


_COMMON_KEYS = {
    "frame": ("text", "the task frame of the URDF (default: the robot's tip)"),
    "error": ("text", "orientation error: 'quaternion' (libfranka's) or 'rotvec' (log(R R_d^T))"),
    "q_ns": ("vector", "null-space posture (rad); without it and D_ns, no null-space term"),
    "K_ns": ("positive", "null-space stiffness toward q_ns (N m/rad), default 0.5 (franka_ros's)"),
    "D_ns": ("positive", "null-space damping (N m s/rad), default 2 sqrt(K_ns); alone, it damps the self-motion"),
}


@law("cartesian-impedance", required=("K",),
     optional=("D", "damping_ratio", "frame", "error", "q_ns", "K_ns", "D_ns", "ns_damping", "clip_position",
               "clip_orientation", "coriolis"),
     keys={"K": ("gain", "6 x 6 stiffness [N/m, N m/rad], position rows first"),
           "D": ("gain", "6 x 6 damping [N s/m, N m s/rad]"),
           "damping_ratio": ("positive", "D = 2 zeta K^(1/2) (default 1: libfranka's 2 sqrt(K))"),
           **_COMMON_KEYS,
           "ns_damping": ("number", "damping of the pseudo-inverse of J^T in the null space (default 0.2)"),
           "clip_position": ("positive", "largest position error fed back (m), as franky clips"),
           "clip_orientation": ("positive", "largest orientation error fed back (rad or sin(theta/2))"),
           "coriolis": ("flag", "add C(q, dq) dq, as libfranka's example (V is then not certified)")})  # fmt: skip
class CartesianImpedance(_PoseLaw):
    """Cartesian impedance of a frame's pose, libfranka's ``cartesian_impedance_control``
    with franka_ros's null-space posture (docs/pose.md)::

        u = J^T (-K e - D (J dq - [v_d; w_d])) + (I - J^T J^T#) (K_ns (q_ns - q) - D_ns dq) + g^(q)

    V = 1/2 dq^T M dq + 1/2 e_p^T K_p e_p + 2 k_o (1 - cos(theta/2)) (quaternion) or
    k_o theta^2 / 2 (rotvec); dV/dt = -(J dq)^T D (J dq) - dq^T D_j dq - D_ns dq^T N dq
    <= 0 at a set point (N = I - J^T J^T# is symmetric positive semi-definite), with the
    plant's gravity and kinematics, K block diagonal with K_o = k_o I, no clip, no
    null-space stiffness (D_ns alone damps the self-motion) and no Coriolis term
    (:meth:`lyapunov_valid`).

    Parameters
    ----------
    model : UrdfRobot, the controller's model (its kinematics, gravity)
    K : number, (6,) or (6, 6), symmetric positive definite stiffness, N/m (position
        rows) and N m/rad (orientation rows)
    D : as K, N s/m and N m s/rad; or ``damping_ratio`` zeta: D = 2 zeta K^(1/2)
    frame : a frame of the URDF (default: the tip); ``tool``: (R, t) or {position,
        orientation}, a fixed offset in that frame
    error : "quaternion" (libfranka's e_o) or "rotvec"
    q_ns : (n,) rad, a null-space posture (with ``K_ns`` N m/rad, default 0.5, ``D_ns``
        default 2 sqrt(K_ns)); ``ns_damping`` the pseudo-inverse's damping (0.2, franka_ros's)
    clip_position, clip_orientation : the largest error fed back (m; rad or sin(theta/2))
    coriolis : add C^(q, dq) dq (libfranka's example does; the energy argument then fails)
    """

    law_kernel = staticmethod(cartesian_impedance_law)
    lyapunov_kernel = staticmethod(cartesian_impedance_lyapunov)
    layout = IMPEDANCE_LAYOUT
    equation = "Cartesian impedance (libfranka, franka_ros)"
    name = "cartesian-impedance"

    def __init__(self, model, K, D=None, damping_ratio=None, frame=None, tool=None, error="quaternion",
                 q_ns=None, K_ns=None, D_ns=None, ns_damping=0.2, clip_position=None, clip_orientation=None,
                 coriolis=False):  # fmt: skip
        super().__init__(_urdf(model))
        spec = self._common(model, frame, tool, error, q_ns, K_ns, D_ns)
        self.K = gain_matrix("K", K, 6)
        self.D = damping_from("D", self.K, D, damping_ratio)
        lam = float(ns_damping)
        if not (math.isfinite(lam) and lam >= 0):
            raise InputError(f"ns_damping: expected a number >= 0, got {ns_damping!r}")
        clip = [math.inf if c is None else positive_scalar(f"clip_{w}", c)
                for c, w in ((clip_position, "position"), (clip_orientation, "orientation"))]  # fmt: skip
        self.clip, self.coriolis, self.ns_damping = clip, bool(coriolis), lam
        self.pinv_damping = lam  #: the damping of the pseudo-inverse (recorded as extra["damping"])
        self._pack({"n": model.n}, frame=spec, K=self.K, D=self.D, K_ns=self.K_ns, D_ns=self.D_ns, q_ns=self.q_ns,
                   ns_damping=lam, clip=np.array(clip), error=ERRORS.index(error), coriolis=bool(coriolis),
                   null_space=self.null_space)  # fmt: skip

    def lyapunov_valid(self, plant) -> bool:
        return (self._same_kinematics(plant) and _same_gravity(self.model, plant) and self._isotropic(self.K)
                and self.K_ns == 0 and not self.coriolis and not np.any(np.isfinite(self.clip)))  # fmt: skip


@law("operational-space", required=("Kp",),
     optional=("Kd", "damping_ratio", "frame", "error", "q_ns", "K_ns", "D_ns", "damping", "split",
               "feedforward"),
     keys={"Kp": ("gain", "6 x 6 stiffness per unit task inertia [1/s^2], position rows first"),
           "Kd": ("gain", "6 x 6 damping per unit task inertia [1/s]"),
           "damping_ratio": ("positive", "Kd = 2 zeta Kp^(1/2) (default 1, critical)"),
           **_COMMON_KEYS,
           "damping": ("number", "damping of the pseudo-inverse of Lambda^-1 (default 0.01)"),
           "split": ("flag", "Lambda of the position and the orientation blocks apart (deoxys)"),
           "feedforward": ("flag", "feed the reference's acceleration forward (default true)")})  # fmt: skip
class OperationalSpace(_PoseLaw):
    """Operational-space control (Khatib) of a frame's pose (docs/pose.md)::

        u = J^T Lambda (a_d - Kp e - Kd (J dq - v_d) - dJ/dt dq) + h^ + (I - J^T Jbar^T) M^ (K_ns (q_ns - q) - D_ns dq)

    With the model exact and J of full rank (``damping`` 0) the frame follows
    d/dt (J dq) = a_d - Kp e - Kd (J dq - v_d): for the position a linear second-order
    error, for the orientation (rotvec, Kp_o = k I) V = 1/2 de^T de (de = J dq - v_d) + 1/2 e_p^T
    Kp_p e_p + k theta^2 / 2 decreasing as -(J dq - v_d)^T Kd (J dq - v_d).

    Parameters
    ----------
    model : UrdfRobot
    Kp : number, (6,) or (6, 6), 1/s^2; Kd as Kp, 1/s, or ``damping_ratio`` zeta
        (Kd = 2 zeta Kp^(1/2), default critical)
    frame, tool, error, q_ns, K_ns, D_ns : as :class:`CartesianImpedance`
    damping : lam >= 0, Lambda = (Li^2 + lam^2 I)^-1 Li for Li = J M^-1 J^T (default 0.01)
    split : Lambda of the position and orientation blocks apart (deoxys's decoupled form)
    feedforward : feed the reference's acceleration forward (default True)
    """

    law_kernel = staticmethod(operational_space_law)
    lyapunov_kernel = staticmethod(operational_space_lyapunov)
    layout = OSC_LAYOUT
    equation = "operational space (Khatib 1987)"
    name = "operational-space"

    def __init__(self, model, Kp, Kd=None, damping_ratio=None, frame=None, tool=None, error="rotvec",
                 q_ns=None, K_ns=None, D_ns=None, damping=0.01, split=False, feedforward=True):  # fmt: skip
        super().__init__(_urdf(model))
        spec = self._common(model, frame, tool, error, q_ns, K_ns, D_ns)
        self.Kp = gain_matrix("Kp", Kp, 6)
        self.Kd = damping_from("Kd", self.Kp, Kd, damping_ratio)
        lam = float(damping)
        if not (math.isfinite(lam) and lam >= 0):
            raise InputError(f"damping: expected a number >= 0, got {damping!r}")
        self.damping, self.split, self.feedforward = lam, bool(split), bool(feedforward)
        self.pinv_damping = lam  #: the damping of the pseudo-inverse (recorded as extra["damping"])
        self._pack({"n": model.n}, frame=spec, Kp=self.Kp, Kd=self.Kd, K_ns=self.K_ns, D_ns=self.D_ns,
                   q_ns=self.q_ns, damping=lam, error=ERRORS.index(error), split=bool(split),
                   null_space=self.null_space, feedforward=bool(feedforward))  # fmt: skip

    def lyapunov_valid(self, plant) -> bool:
        return (same_model(self.model, plant) and self._isotropic(self.Kp) and self._isotropic(self.Kd)
                and self.error_kind == "rotvec" and self.damping == 0 and not self.split)  # fmt: skip
