"""The numba signatures of the compiled contracts, and the one way a kernel declares its own.

Every robot model, control law, Lyapunov function and reference is a plain
``@kernel(SIGNATURE, cache=True, error_model="numpy")`` function with one of the signatures
below (the built-in laws but the visual one, the models and the references add
``_nrt=False``: no reference counting, so no allocation; docs/architecture.md, "Three
details matter for speed"). :func:`kernel` records the signature and compiles it the
first time the kernel is needed (a pointer, a call, a caller being compiled), into
numba's on-disk cache: importing manipctl compiles nothing.
The closed-loop integrators take them as *first-class function pointers*
(``numba.types.FunctionType``), so one cached, compiled integrator serves every
combination of plant, controller and reference, and a new law needs no
recompilation of the integrators.

All kernels write their results into output arguments (the last ones) instead of
returning new arrays: nothing is allocated per call, which is what a 1 kHz hardware
loop and a batch of ten thousand runs need.

A robot model is a tuple of fifteen function pointers, indexed by the constants below::

    model[INERTIA](q, p, M)                       M  (n, n)   kg m^2
    model[CORIOLIS](q, dq, p, C)                  C  (n, n)   Christoffel form (Eq. 6)
    model[DAMPING](q, p, D)                       D  (n, n)   N m s/rad
    model[GRAVITY](q, p, g)                       g  (n,)     N m
    model[FKINE](q, p, x)                         x  (m,)     m
    model[JACOBIAN](q, p, J)                      J  (m, n)
    model[REGRESSOR](q, dq, dq_r, ddq_r, p, Y)    Y  (n, p_d)  Eq. 45
    model[KINEMATIC_REGRESSOR](q, dq, p, Y_k)     Y_k (m, p_k) Eq. 16/19
    model[GRAVITY_REGRESSOR](q, p, Z)             Z  (n, p_g)  Eq. 69
    model[KINEMATIC_REGRESSOR_DOT](q, dq, v, p, W) W (m, p_k) d/dt Y_k(q, v) along dq, v fixed
    model[FORWARD_DYNAMICS](q, dq, u, p, ddq)     ddq (n,)   Eq. 3 solved for ddq
    model[BIAS](q, dq, p, h)                      h  (n,)     C(q, dq) dq + D dq + g(q)
    model[REGRESSOR_PRODUCTS](q, dq, dq_r, ddq_r, theta, s, p, tau, w)
                                  tau = Y theta (n,), w = Y^T s (p_d,): Eq. 45 without Y
    model[ESTIMATED_JACOBIAN](q, dq, theta_k, dtheta_k, p, Jh, Jd)
                                  Jh = Ĵ(q, theta_k) (m, n) with Ĵ v = Y_k(q, v) theta_k,
                                  Jd = dĴ/dt along dq with theta_k' = dtheta_k (Eq. 84)
    model[INVERSE_DYNAMICS](q, dq, ddq, p, tau)   tau (n,)   M(q) ddq + C dq + D dq + g (Eq. 3)

The last five are what a simulator and the adaptive laws need per step; a robot
with recursive dynamics (:mod:`manipctl.robots.chain`) computes them in O(n)
passes without forming M, C or Y, and a robot with closed forms (the two-link
arm) computes them from those.

``p`` is the robot's own parameter vector (for the two-link arm, Table 1).

The package: :mod:`.slots` (the model tuple's slots and the scalar types),
:mod:`.compiling` (declared kernels compiled on first use, the stamped cache, the
second compiling process, the notice when a run compiles) and :mod:`.contracts`
(the signatures of the model, law, V and reference kernels, function pointers, the
stand-ins of unused slots). Every name is also here (``kernel_types.X``).
"""

from __future__ import annotations

from numba import types  # noqa: F401 (kt.types: the numba types the kernels write their signatures in)

from .compiling import (  # noqa: F401
    _BLAS_ONCE,
    _HELPERS,
    _STAMPED_CACHE,
    DECLARED,
    HELPER_MIN_KERNELS,
    PACKAGE_ROOT,
    UNSTAMPED,
    DeclaredKernel,
    LazyCacheDispatcher,
    _BindCythonBlas,
    _CompileListener,
    _dispatcher,
    _enable_stamped_caching,
    _from_cache,
    _local,
    _name,
    _notice_lock,
    _noticed,
    _package_of,
    _preload_cython_blas,
    _stamped,
    _stamped_cache_class,
    _writable_cache_instead,
    cache_location,
    compile_all,
    dependency_stamp,
    first_use,
    jit,
    kernel,
    prepare,
    sources_hash,
)
from .contracts import (  # noqa: F401
    _BOUND,
    _POINTED,
    _POINTERS,
    _SLOTTED,
    _UNUSED,
    _UNUSED_BY_ID,
    _UNUSED_OPTIONS,
    ESTIMATED_JACOBIAN_SIG,
    LAW,
    LAW_SIG,
    LYAPUNOV,
    LYAPUNOV_SIG,
    MODEL,
    MODEL_SIGNATURES,
    Q_DQ_P_MAT,
    Q_DQ_P_VEC,
    Q_DQ_U_P_VEC,
    Q_DQ_V_P_MAT,
    Q_P_MAT,
    Q_P_VEC,
    REFERENCE,
    REFERENCE_SIG,
    REGRESSOR_PRODUCTS_SIG,
    REGRESSOR_SIG,
    KernelPointer,
    _nan_mat,
    _nan_vec,
    _typeof_kernel_pointer,
    _unused_estimated_jacobian,
    _unused_q_dq_p_mat,
    _unused_q_dq_p_vec,
    _unused_q_dq_u_p_vec,
    _unused_q_dq_v_p_mat,
    _unused_q_p_mat,
    _unused_q_p_vec,
    _unused_regressor,
    _unused_regressor_products,
    addresses,
    bound_law,
    functions_at,
    model_pointers,
    pointer,
    slot_kernels,
    unused_kernel,
)
from .slots import (  # noqa: F401
    ALL_SLOTS,
    BIAS,
    CORIOLIS,
    DAMPING,
    ESTIMATED_JACOBIAN,
    FKINE,
    FORWARD_DYNAMICS,
    GRAVITY,
    GRAVITY_REGRESSOR,
    INERTIA,
    INVERSE_DYNAMICS,
    JACOBIAN,
    KINEMATIC_REGRESSOR,
    KINEMATIC_REGRESSOR_DOT,
    MODEL_KERNELS,
    REGRESSOR,
    REGRESSOR_PRODUCTS,
    f8,
    i8,
    mat,
    model_kernels,
    slots,
    vec,
)
