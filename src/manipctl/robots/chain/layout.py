"""The layout of a chain's parameter vector p and of its kernels' scratch: the
header, the per-joint fields (named once), the scratch slots, and the compiled
views into them."""

from __future__ import annotations

import numpy as np

from ... import kernel_types as kt

#: compiled without numba's reference counting: these kernels cannot allocate (the
#: compiler refuses), and the views into the scratch cost no atomic incref/decref
_FAST = {"cache": True, "_nrt": False}
_INLINE = {"cache": True, "inline": "always", "_nrt": False}
_KERNEL = {"cache": True, "error_model": "numpy", "_nrt": False}

# header entries
N, TASK, AX0, AX1, TIP, REGMODE, NBASE, THETA, SCR = range(9)
GRAV = 9  # 3
TIP_T = 12  # 3
TIP_R = 15  # 9
HDR = 24
#: the fields of one joint's block, named once: its parent joint (-1 for the base),
#: the joint frame's rotation R (9, row-major) and translation t (3) in the parent's
#: frame, the joint axis (3, unit), the body's mass, its centre of mass c (3) and its
#: rotational inertia about c (6: xx, xy, yy, xz, yz, zz), all in the joint frame
J_PARENT, J_R, J_T, J_AXIS, J_MASS, J_COM, J_INERTIA = 0, 1, 10, 13, 16, 17, 20
STRIDE = 26  # floats per joint: the fields above
#: after the joints, n floats each: the viscous coefficient Fv (N m s/rad), the Coulomb
#: level Fc (N m), the rotor inertia Ia (kg m^2, reflected: added to M's diagonal) and
#: the Stribeck excess Fs (N m: the breakaway torque is Fc + Fs) and the smoothing
#: velocity v_s of sign(dq) ~ tanh(dq / v_s) (rad/s; per joint, as identify fits it)
F_VISCOUS, F_COULOMB, F_ARMATURE, F_STRIBECK, F_WIDTH = range(5)
#: then three settings: whether any of Fc, Ia, Fs is non-zero (the kernels skip the
#: terms when not), the Stribeck velocity (rad/s), and whether the regressor has
#: Coulomb or rotor columns
F_ON, F_VST, F_COLS = range(3)
#: v_s by default: the width 1 / phi_2 of Gaz et al.'s (2019) fitted Panda friction
#: sigmoids is 0.06-0.2 rad/s; 0.05 keeps the sign sharp below their narrowest
V_S = 0.05
V_STRIBECK = 0.1  # rad/s
NTH = 13  # the full theta row per joint: 10 of its body, then Fv, Fc and Ia (3 n in all)

# scratch slots: (name, floats per joint), then FIXED floats
_SLOTS = (
    ("RW", 9), ("OW", 3), ("ZW", 3), ("SJ", 6), ("V1", 6), ("V2", 6), ("AC", 6),
    ("FC", 6), ("SG", 6), ("IA", 36), ("PA", 6), ("UU", 6), ("DD", 1), ("UJ", 1),
    ("CJ", 6), ("TH", NTH), ("WF", NTH), ("OM", 3), ("OD", 3), ("OQ", 3), ("E", 1), ("Z", 1), ("QK", 1),
)  # fmt: skip
_AT = {}
_o = 0
for _name, _w in _SLOTS:
    _AT[_name] = _o
    _o += _w
PER_JOINT = _o
FIXED = 24  # two spatial temporaries, and the flag of the kinematics in the scratch
KINEMATICS_VALID = FIXED - 1  # 1.0 once the scratch holds the kinematics of q = QK
(S_RW, S_OW, S_ZW, S_SJ, S_V1, S_V2, S_AC, S_FC, S_SG, S_IA, S_PA, S_UU, S_DD, S_UJ, S_CJ,
 S_TH, S_WF, S_OM, S_OD, S_OQ, S_EV, S_ZV, S_QK) = (_AT[k] for k, _ in _SLOTS)  # fmt: skip


N_FIELDS, N_SETTINGS = 5, 3  # the friction fields (n floats each) and the settings


def friction_at(n: int, field: int) -> int:
    """Where the n floats of a friction field (F_VISCOUS, ...) start in p."""
    return HDR + STRIDE * n + field * n


def friction_settings(n: int) -> int:
    """Where the three friction settings (F_ON, F_VST, F_COLS) start in p."""
    return HDR + STRIDE * n + N_FIELDS * n


def core_size(n: int) -> int:
    """Floats of the header, the joints and the friction: what ``finish`` completes
    (the regressor's column list starts here)."""
    return HDR + STRIDE * n + N_FIELDS * n + N_SETTINGS


# the same three, compiled (inlined) for the kernels: each offset is written once
_friction_at = kt.jit(**_INLINE)(friction_at)
_friction_settings = kt.jit(**_INLINE)(friction_settings)
_core_size = kt.jit(**_INLINE)(core_size)


def scratch_size(n: int) -> int:
    """Floats of scratch the kernels need for an n-joint chain."""
    return PER_JOINT * n + FIXED


def inertia_matrix(six) -> np.ndarray:
    """(3, 3) rotational inertia from its six stored entries (xx, xy, yy, xz, yz, zz)."""
    xx, xy, yy, xz, yz, zz = six
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def inertia_six(I) -> list:
    """The six stored entries (xx, xy, yy, xz, yz, zz) of a (3, 3) rotational inertia."""
    return [I[0, 0], I[0, 1], I[1, 1], I[0, 2], I[1, 2], I[2, 2]]


def finish(core: np.ndarray, n: int, independent=(), payload: bool = False) -> np.ndarray:
    """The full parameter vector from its first ``core_size(n)`` entries (header,
    joints, friction; a shorter core, as before friction, gets none and the default
    velocities): the base columns (``independent``, indices into the 13 n columns of
    the full regressor; none for the standard parameters), the plant's theta (13 n)
    and zeroed scratch. ``payload``: ``independent`` is [j, T (10 x 10, row-major)],
    the regressor's parameters a payload's on body j (REGMODE 2, see dynamics)."""
    core = np.asarray(core, dtype=float)
    if core.size < core_size(n):  # header, joints and damping only: no other friction
        old = core[: HDR + STRIDE * n + n]
        core = np.zeros(core_size(n))
        core[: old.size] = old
        core[friction_at(n, F_WIDTH) :][:n] = V_S
        core[friction_settings(n) + F_VST] = V_STRIBECK
    core = np.array(core[: core_size(n)])
    idx = np.asarray(independent, dtype=float).reshape(-1)
    th = np.empty(NTH * n)
    for j in range(n):
        o = HDR + STRIDE * j
        m, c, I6 = core[o + J_MASS], core[o + J_COM : o + J_COM + 3], core[o + J_INERTIA : o + J_INERTIA + 6]
        Io = inertia_matrix(I6) + m * (c @ c * np.eye(3) - np.outer(c, c))  # parallel axis
        th[10 * j : 10 * j + 10] = [m, *(m * c), *inertia_six(Io)]
    th[10 * n :] = core[HDR + STRIDE * n : HDR + STRIDE * n + 3 * n]  # Fv, Fc, Ia
    s = friction_settings(n)
    fields = core[friction_at(n, F_COULOMB) : friction_at(n, F_WIDTH)]  # Fc, Ia, Fs
    core[s + F_ON] = 1.0 if np.any(fields != 0) else 0.0
    core[s + F_COLS] = 1.0 if not payload and np.any(idx >= 11 * n) else 0.0
    p = np.concatenate([core, idx, th, np.zeros(scratch_size(n))])
    p[REGMODE] = 2.0 if payload else 1.0 if idx.size else 0.0
    p[NBASE] = idx.size
    p[THETA] = core.size + idx.size
    p[SCR] = core.size + idx.size + th.size
    return p  # zeroed scratch: the kinematics flag (KINEMATICS_VALID) is off


# --- views into the scratch ------------------------------------------------------
@kt.jit(**_INLINE)
def _rows(p, slot, n, width):
    a = int(p[SCR]) + slot * n
    return p[a : a + width * n].reshape((n, width))


@kt.jit(**_INLINE)
def _vector(p, slot, n, size):
    a = int(p[SCR]) + slot * n
    return p[a : a + size]


@kt.jit(**_INLINE)
def _fixed(p, n, k, size):
    """Fixed scratch (after the per-joint slots) at k."""
    a = int(p[SCR]) + PER_JOINT * n + k
    return p[a : a + size]


@kt.jit(**_INLINE)
def _frames(p, n):
    """The kinematics in the scratch (after ``_fk``): every joint frame's world
    rotation (n, 9), origin (n, 3), axis (n, 3) and motion subspace (n, 6)."""
    return _rows(p, S_RW, n, 9), _rows(p, S_OW, n, 3), _rows(p, S_ZW, n, 3), _rows(p, S_SJ, n, 6)


@kt.jit(**_INLINE)
def _pass_rows(p, n):
    """The rows of one Newton-Euler pass (n, 6 each): the velocities V1 and V2, the
    accelerations, the forces and the velocities under s (``_transpose_pass``)."""
    return (_rows(p, S_V1, n, 6), _rows(p, S_V2, n, 6), _rows(p, S_AC, n, 6),
            _rows(p, S_FC, n, 6), _rows(p, S_SG, n, 6))  # fmt: skip


@kt.jit(**_INLINE)
def _rate_rows(p, n):
    """Angular velocities (n, 3 each) under v and dq, and the rate of the first."""
    return _rows(p, S_OM, n, 3), _rows(p, S_OQ, n, 3), _rows(p, S_OD, n, 3)


@kt.jit(**_INLINE)
def _clear(v):
    for k in range(v.shape[0]):
        v[k] = 0.0


@kt.jit(**_INLINE)
def _parent(p, j):
    return int(p[HDR + STRIDE * j + J_PARENT])


