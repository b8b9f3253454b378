"""Spatial algebra in world coordinates (Featherstone 2008, Ch. 2): cross products,
the body inertia times a motion, the world inertia, gradients."""

from __future__ import annotations

from ... import kernel_types as kt
from .layout import _INLINE


# --- spatial algebra -----------------------------------------------------------------
@kt.jit(**_INLINE)
def _crm_add(v, m, scale, out):
    """out += scale (v x m) for motions v, m (6,)."""
    out[0] += scale * (v[1] * m[2] - v[2] * m[1])
    out[1] += scale * (v[2] * m[0] - v[0] * m[2])
    out[2] += scale * (v[0] * m[1] - v[1] * m[0])
    out[3] += scale * (v[1] * m[5] - v[2] * m[4] + v[4] * m[2] - v[5] * m[1])
    out[4] += scale * (v[2] * m[3] - v[0] * m[5] + v[5] * m[0] - v[3] * m[2])
    out[5] += scale * (v[0] * m[4] - v[1] * m[3] + v[3] * m[1] - v[4] * m[0])


@kt.jit(**_INLINE)
def _crf_add(v, f, scale, out):
    """out += scale (v x* f) for a motion v and a force f (6,)."""
    out[0] += scale * (v[1] * f[2] - v[2] * f[1] + v[4] * f[5] - v[5] * f[4])
    out[1] += scale * (v[2] * f[0] - v[0] * f[2] + v[5] * f[3] - v[3] * f[5])
    out[2] += scale * (v[0] * f[1] - v[1] * f[0] + v[3] * f[4] - v[4] * f[3])
    out[3] += scale * (v[1] * f[5] - v[2] * f[4])
    out[4] += scale * (v[2] * f[3] - v[0] * f[5])
    out[5] += scale * (v[0] * f[4] - v[1] * f[3])


@kt.jit(**_INLINE)
def _dot6(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]


@kt.jit(**_INLINE)
def _local(R, r, x):
    """A motion x at the world origin, at the joint origin r in the joint frame R:
    (R^T omega, R^T (v_O + omega x r))."""
    wx, wy, wz = x[0], x[1], x[2]
    vx = x[3] + wy * r[2] - wz * r[1]
    vy = x[4] + wz * r[0] - wx * r[2]
    vz = x[5] + wx * r[1] - wy * r[0]
    return (
        R[0] * wx + R[3] * wy + R[6] * wz,
        R[1] * wx + R[4] * wy + R[7] * wz,
        R[2] * wx + R[5] * wy + R[8] * wz,
        R[0] * vx + R[3] * vy + R[6] * vz,
        R[1] * vx + R[4] * vy + R[7] * vz,
        R[2] * vx + R[5] * vy + R[8] * vz,
    )


@kt.jit(**_INLINE)  # inlined: the passes call it per joint (a call costs 10-20 %)
def _inertia_times(th, k, R, r, x, out, scale):
    """out += scale I x: the spatial inertia of the body with parameters th[k:k+10]
    (local, about its joint origin r, frame R) times the motion x (world origin)."""
    w0, w1, w2, l0, l1, l2 = _local(R, r, x)
    m = th[k]
    h0, h1, h2 = th[k + 1], th[k + 2], th[k + 3]
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = th[k + 4], th[k + 5], th[k + 6], th[k + 7], th[k + 8], th[k + 9]
    L0 = Ixx * w0 + Ixy * w1 + Ixz * w2 + h1 * l2 - h2 * l1  # I w + h x v
    L1 = Ixy * w0 + Iyy * w1 + Iyz * w2 + h2 * l0 - h0 * l2
    L2 = Ixz * w0 + Iyz * w1 + Izz * w2 + h0 * l1 - h1 * l0
    P0 = m * l0 - (h1 * w2 - h2 * w1)  # m v - h x w
    P1 = m * l1 - (h2 * w0 - h0 * w2)
    P2 = m * l2 - (h0 * w1 - h1 * w0)
    f0 = R[0] * P0 + R[1] * P1 + R[2] * P2
    f1 = R[3] * P0 + R[4] * P1 + R[5] * P2
    f2 = R[6] * P0 + R[7] * P1 + R[8] * P2
    n0 = R[0] * L0 + R[1] * L1 + R[2] * L2 + r[1] * f2 - r[2] * f1  # about the origin
    n1 = R[3] * L0 + R[4] * L1 + R[5] * L2 + r[2] * f0 - r[0] * f2
    n2 = R[6] * L0 + R[7] * L1 + R[8] * L2 + r[0] * f1 - r[1] * f0
    out[0] += scale * n0
    out[1] += scale * n1
    out[2] += scale * n2
    out[3] += scale * f0
    out[4] += scale * f1
    out[5] += scale * f2


@kt.jit(**_INLINE)  # inlined: the passes call it per joint (a call costs 10-20 %)
def _world_inertia(th, k, R, r, out):
    """out (36, row-major 6 x 6) <- the spatial inertia at the world origin of the
    body with parameters th[k:k+10] (local, about its joint origin r, frame R):
    [[I_O, [h_O]x], [-[h_O]x, m 1]] with h_w = R h, I_w = R I R^T about r, and
    h_O = h_w + m r, I_O = I_w + (2 h_w.r + m r.r) 1 - r h_w^T - h_w r^T - m r r^T."""
    m = th[k]
    h0, h1, h2 = th[k + 1], th[k + 2], th[k + 3]
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = th[k + 4], th[k + 5], th[k + 6], th[k + 7], th[k + 8], th[k + 9]
    hw0 = R[0] * h0 + R[1] * h1 + R[2] * h2
    hw1 = R[3] * h0 + R[4] * h1 + R[5] * h2
    hw2 = R[6] * h0 + R[7] * h1 + R[8] * h2
    r0, r1, r2 = r[0], r[1], r[2]
    diag = 2.0 * (hw0 * r0 + hw1 * r1 + hw2 * r2) + m * (r0 * r0 + r1 * r1 + r2 * r2)
    for a in range(3):
        # row a of I R^T: (I R^T)[b, a] = sum_c I[b, c] R[a, c]
        ra0, ra1, ra2 = R[3 * a], R[3 * a + 1], R[3 * a + 2]
        t0 = Ixx * ra0 + Ixy * ra1 + Ixz * ra2
        t1 = Ixy * ra0 + Iyy * ra1 + Iyz * ra2
        t2 = Ixz * ra0 + Iyz * ra1 + Izz * ra2
        ha = hw0 if a == 0 else (hw1 if a == 1 else hw2)
        rr = r0 if a == 0 else (r1 if a == 1 else r2)
        for b in range(a, 3):
            Iw = R[3 * b] * t0 + R[3 * b + 1] * t1 + R[3 * b + 2] * t2
            hb = hw0 if b == 0 else (hw1 if b == 1 else hw2)
            rb = r0 if b == 0 else (r1 if b == 1 else r2)
            v = Iw - rr * hb - ha * rb - m * rr * rb
            if a == b:
                v += diag
            out[6 * a + b] = v
            out[6 * b + a] = v
    g0, g1, g2 = hw0 + m * r0, hw1 + m * r1, hw2 + m * r2  # h_O
    # [h_O]x (top right) and -[h_O]x = [h_O]x^T (bottom left)
    out[3], out[4], out[5] = 0.0, -g2, g1
    out[9], out[10], out[11] = g2, 0.0, -g0
    out[15], out[16], out[17] = -g1, g0, 0.0
    out[18], out[19], out[20] = 0.0, g2, -g1
    out[24], out[25], out[26] = -g2, 0.0, g0
    out[30], out[31], out[32] = g1, -g0, 0.0
    for a in range(3):
        for b in range(3):
            out[6 * (3 + a) + 3 + b] = m if a == b else 0.0


@kt.jit(**_INLINE)
def _times36(A, x, out):
    """out <- A x for A (36, row-major 6 x 6)."""
    for a in range(6):
        out[a] = (A[6 * a] * x[0] + A[6 * a + 1] * x[1] + A[6 * a + 2] * x[2]
                  + A[6 * a + 3] * x[3] + A[6 * a + 4] * x[4] + A[6 * a + 5] * x[5])  # fmt: skip


@kt.jit(**_INLINE)  # inlined: the passes call it per joint (a call costs 10-20 %)
def _grad_add(R, r, x, y, scale, out, k):
    """out[k:k+10] += scale d(x^T I y)/d theta for the body at (R, r): the regressor
    of the pairing of two motions x, y through the body's inertia."""
    a0, a1, a2, b0, b1, b2 = _local(R, r, x)
    c0, c1, c2, d0, d1, d2 = _local(R, r, y)
    out[k] += scale * (b0 * d0 + b1 * d1 + b2 * d2)
    # h: v_y x w_x + v_x x w_y
    out[k + 1] += scale * (d1 * a2 - d2 * a1 + b1 * c2 - b2 * c1)
    out[k + 2] += scale * (d2 * a0 - d0 * a2 + b2 * c0 - b0 * c2)
    out[k + 3] += scale * (d0 * a1 - d1 * a0 + b0 * c1 - b1 * c0)
    out[k + 4] += scale * (a0 * c0)
    out[k + 5] += scale * (a0 * c1 + a1 * c0)
    out[k + 6] += scale * (a1 * c1)
    out[k + 7] += scale * (a0 * c2 + a2 * c0)
    out[k + 8] += scale * (a1 * c2 + a2 * c1)
    out[k + 9] += scale * (a2 * c2)


