"""Compiled O(n) recursive dynamics for a tree of revolute joints (any URDF arm).

Every quantity is a spatial vector in world coordinates about the world origin
(Featherstone 2008, Ch. 2): a motion ``(omega, v_O)`` and a force ``(n_O, f)``.
In one common frame a child needs no coordinate transform from its parent, so
each algorithm is a few lines over the parent array. Joint j is a revolute joint
about the world line through ``o_j`` with direction ``z_j``: its motion subspace
is ``S_j = (z_j, o_j x z_j)``.

The algorithms (each one forward-kinematics sweep, then O(n) passes):

- forward dynamics by the articulated-body algorithm, joint damping in the bias
  (``chain_forward_dynamics``; Featherstone 2008, Table 7.1 in a common frame);
- the bias C(q, dq) dq + D dq + g(q) in one Newton-Euler pass (``chain_bias``);
- M(q) by the composite-rigid-body algorithm (``chain_inertia``);
- the Christoffel C (Eq. 6) column by column from one *bilinear* Newton-Euler pass:
  every product of two velocities in the recursion, ``v x S_j dq_j`` and
  ``v x* I v``, is replaced by its symmetric bilinear form in (u, w), which gives
  B(u, w) = C(q, u) w with C(q, u) w = C(q, w) u (Christoffel's C: Property 2,
  Mdot - 2 C skew, holds);
- the Slotine-Li torque Y(q, dq, dq_r, ddq_r) theta (Eq. 45) in the same bilinear
  pass with u = dq, w = dq_r, the joint accelerations ddq_r, gravity, and the
  inertias built from theta (Niemeyer & Slotine 1991: no regressor is formed);
- Y^T s in one more pass: (Y^T s)_j = sigma_j^T df_j/dtheta_j with sigma_j the
  spatial velocity of body j under joint rates s (forward), so the adaptive update
  -L Y^T s needs no n x 11 n matrix (``chain_regressor_products``);
- the explicit regressor Y (row k = (Y^T e_k)^T) and the gravity regressor, kept
  for checks, identification and base parameters;
- the kinematic regressor Y_k (Eq. 16) and its time derivative in closed form.

Parameters (10 per body, Pinocchio's standard order): m, h = m c (3), the
rotational inertia about the joint origin (xx, xy, yy, xz, yz, zz), all in the
joint frame, then one viscous coefficient per joint; theta may be an estimate
(non-physical: the recursions are linear in it).

Scratch: the kernels allocate nothing. The parameter vector ``p`` ends with the
kernels' own scratch space (``scratch_size(n)`` floats, located by the header
entry ``SCR``), so a kernel's caller gives the scratch with the parameters: every
simulation, batch member and step controller holds its own copy of ``p``
(``KernelRobot.kernel_params``), and no kernel keeps anything there between calls.

Friction and rotor inertia per joint: tau_f = Fv dq + (Fc + Fs exp(-(dq/v_st)^2))
tanh(dq/v_s) (v_s per joint), the rotor inertia Ia on M's diagonal (D_j + Ia_j in the articulated-body
pass). Skipped when Fc, Ia and Fs are all zero (``F_ON``). The regressor's columns are
the standard 11 n (REGMODE 0), a list into the full row of 13 n (REGMODE 1: base
parameters, or the standard ones with Coulomb columns tanh(dq_j/v_s) and rotor columns
ddq_r_j), or a payload's 10 on the known arm (REGMODE 2, ``PAYLOAD``: [j, T (100)] in the
column slot, theta added through T onto body j's parameters).

Layout of ``p``::

    header (HDR) | per joint STRIDE: parent, R (9), t (3), axis (3), m, c (3), I_com (6)
    | Fv (n) | Fc (n) | Ia (n) | Fs (n) | v_s (n) | F_ON, v_st, F_COLS
    | columns (NBASE) | theta of the plant (13 n: 10 per body, Fv, Fc, Ia) | scratch
"""

from ... import kernel_types as kt
from .dynamics import *  # noqa: F403
from .dynamics import _forces, _motion, _rows_by_transpose  # noqa: F401 (tests, identification)
from .kinematics import *  # noqa: F403
from .layout import *  # noqa: F403
from .layout import _rows, _vector  # noqa: F401

KERNELS = kt.model_kernels(globals(), "chain_")
