"""The numba signatures of the compiled contracts.

Every robot model, control law, Lyapunov function and reference is a plain
``@njit(SIGNATURE, cache=True, error_model="numpy")`` function with one of the signatures below
(the built-in laws but the visual one, the models and the references add ``_nrt=False``:
no reference counting, so no allocation; docs/architecture.md, "Three details matter
for speed").
The closed-loop integrators take them as *first-class function pointers*
(``numba.types.FunctionType``), so one cached, compiled integrator serves every
combination of plant, controller and reference, and a new law needs no
recompilation of the integrators.

All kernels write their results into output arguments (the last ones) instead of
returning new arrays: nothing is allocated per call, which is what a 1 kHz hardware
loop and a batch of ten thousand runs need.

A robot model is a tuple of thirteen function pointers, indexed by the constants below::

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

The last four are what a simulator and the adaptive laws need per step; a robot
with recursive dynamics (:mod:`manipctl.robots.chain`) computes them in O(n)
passes without forming M, C or Y, and a robot with closed forms (the two-link
arm) computes them from those.

``p`` is the robot's own parameter vector (for the two-link arm, Table 1).
"""

from __future__ import annotations

import warnings

from numba import types
from numba.core.errors import NumbaExperimentalFeatureWarning
from numba.core.types.function_type import WrapperAddressProtocol
from numba.experimental.function_type import _get_wrapper_address
from numba.extending import typeof_impl

# First-class function types are marked experimental in numba, but they are the
# mechanism that lets one cached integrator call any kernel; silence the notice.
warnings.filterwarnings("ignore", category=NumbaExperimentalFeatureWarning)

f8 = types.float64
i8 = types.int64
vec = types.float64[::1]
mat = types.float64[:, ::1]

# --- robot model -------------------------------------------------------------
INERTIA = 0
CORIOLIS = 1
DAMPING = 2
GRAVITY = 3
FKINE = 4
JACOBIAN = 5
REGRESSOR = 6
KINEMATIC_REGRESSOR = 7
GRAVITY_REGRESSOR = 8
KINEMATIC_REGRESSOR_DOT = 9
FORWARD_DYNAMICS = 10
BIAS = 11
REGRESSOR_PRODUCTS = 12
ESTIMATED_JACOBIAN = 13
#: the model kernels' names in slot order (a robot module names its kernels
#: PREFIX + name: see ``model_kernels``)
MODEL_KERNELS = (
    "inertia", "coriolis", "damping", "gravity", "fkine", "jacobian", "regressor",
    "kinematic_regressor", "gravity_regressor", "kinematic_regressor_dot",
    "forward_dynamics", "bias", "regressor_products", "estimated_jacobian",
)  # fmt: skip
assert all(globals()[name.upper()] == slot for slot, name in enumerate(MODEL_KERNELS))


def model_kernels(namespace: dict, prefix: str, count: int = len(MODEL_KERNELS)) -> tuple:
    """A robot's kernel tuple in slot order: ``namespace[prefix + name]`` for the
    first ``count`` names of MODEL_KERNELS (e.g. ``model_kernels(globals(), "chain_")``)."""
    return tuple(namespace[prefix + name] for name in MODEL_KERNELS[:count])

Q_P_MAT = types.void(vec, vec, mat)  # inertia, damping, jacobian, gravity_regressor
Q_DQ_P_MAT = types.void(vec, vec, vec, mat)  # coriolis, kinematic_regressor
Q_P_VEC = types.void(vec, vec, vec)  # gravity, fkine
REGRESSOR_SIG = types.void(vec, vec, vec, vec, vec, mat)
Q_DQ_V_P_MAT = types.void(vec, vec, vec, vec, mat)  # kinematic_regressor_dot
Q_DQ_U_P_VEC = types.void(vec, vec, vec, vec, vec)  # forward_dynamics
Q_DQ_P_VEC = types.void(vec, vec, vec, vec)  # bias
REGRESSOR_PRODUCTS_SIG = types.void(vec, vec, vec, vec, vec, vec, vec, vec, vec)
ESTIMATED_JACOBIAN_SIG = types.void(vec, vec, vec, vec, vec, mat, mat)

MODEL_SIGNATURES = (
    Q_P_MAT,  # INERTIA
    Q_DQ_P_MAT,  # CORIOLIS
    Q_P_MAT,  # DAMPING
    Q_P_VEC,  # GRAVITY
    Q_P_VEC,  # FKINE
    Q_P_MAT,  # JACOBIAN
    REGRESSOR_SIG,  # REGRESSOR
    Q_DQ_P_MAT,  # KINEMATIC_REGRESSOR
    Q_P_MAT,  # GRAVITY_REGRESSOR
    Q_DQ_V_P_MAT,  # KINEMATIC_REGRESSOR_DOT
    Q_DQ_U_P_VEC,  # FORWARD_DYNAMICS
    Q_DQ_P_VEC,  # BIAS
    REGRESSOR_PRODUCTS_SIG,  # REGRESSOR_PRODUCTS
    ESTIMATED_JACOBIAN_SIG,  # ESTIMATED_JACOBIAN
)
MODEL = types.Tuple([types.FunctionType(s) for s in MODEL_SIGNATURES])

# --- controller --------------------------------------------------------------
#: law(t, q, dq, x, dx, z, ref, gains, model, model_params, work, u_out, dz_out);
#: ``work`` is scratch space of ``Controller.work_size`` floats, so a law need not allocate
LAW_SIG = types.void(f8, vec, vec, vec, vec, vec, vec, vec, MODEL, vec, vec, vec, vec)
LAW = types.FunctionType(LAW_SIG)

#: V(t, q, dq, x, dx, z, ref, gains, plant_model, plant_params, truth) -> V
LYAPUNOV_SIG = f8(f8, vec, vec, vec, vec, vec, vec, vec, MODEL, vec, vec)
LYAPUNOV = types.FunctionType(LYAPUNOV_SIG)

# --- reference ---------------------------------------------------------------
#: reference(t, ref_params, out): out = [pos_d (k), vel_d (k), acc_d (k)]
REFERENCE_SIG = types.void(f8, vec, vec)
REFERENCE = types.FunctionType(REFERENCE_SIG)


# --- pointers ----------------------------------------------------------------
class KernelPointer(WrapperAddressProtocol):
    """A compiled kernel as a first-class function pointer, resolved once.

    Numba resolves a dispatcher passed as a function-typed argument on *every*
    call (a few tens of microseconds each); this object caches the address.
    """

    __slots__ = ("kernel", "_sig", "_addr", "numba_type")

    def __init__(self, kernel, sig):
        self.kernel = kernel  # keeps the compiled code alive
        self._sig = sig
        self._addr = _get_wrapper_address(kernel, sig)
        self.numba_type = types.FunctionType(sig)

    def __wrapper_address__(self):
        return self._addr

    def signature(self):
        return self._sig

    def __call__(self, *args):
        return self.kernel(*args)

    def __repr__(self):
        return f"KernelPointer({getattr(self.kernel, '__name__', self.kernel)!r})"


@typeof_impl.register(KernelPointer)
def _typeof_kernel_pointer(val, c):
    # numba would rebuild FunctionType(sig) on every call; the pointer knows it
    return val.numba_type


_POINTERS: dict = {}


def pointer(kernel, sig) -> KernelPointer:
    """The cached :class:`KernelPointer` of ``kernel`` for signature ``sig``."""
    key = (id(kernel), id(sig))  # the signatures are this module's constants
    ptr = _POINTERS.get(key)
    if ptr is None or ptr.kernel is not kernel or ptr._sig is not sig:
        ptr = _POINTERS[key] = KernelPointer(kernel, sig)
    return ptr


def model_pointers(kernels) -> tuple:
    """The model kernels of a robot as pointers (see the module docstring)."""
    return tuple(pointer(k, s) for k, s in zip(kernels, MODEL_SIGNATURES, strict=True))


_BOUND: dict = {}


def bound_law(law, kernels):
    """The law with the model's kernels bound in at compile time:
    ``f(t, q, dq, x, dx, z, ref, gains, model_params, work, u_out, dz_out)``.

    Calling a kernel from Python with the model as a tuple of function pointers costs
    tens of microseconds (numba types the tuple on every call); with the kernels
    bound in, a call costs about a microsecond. One compilation (a fraction of a
    second) per (law, robot kernels), kept for the process; not cached on disk.
    """
    from numba import njit

    key = (id(law), tuple(id(k) for k in kernels))
    hit = _BOUND.get(key)
    if hit is not None:
        return hit[0]
    K = tuple(kernels)
    k0, k1, k2, k3, k4, k5, k6, k7, k8, k9, k10, k11, k12, k13 = K

    @njit(error_model="numpy")
    def call(t, q, dq, x, dx, z, ref, gains, mp, work, u, dz):
        law(
            t,
            q,
            dq,
            x,
            dx,
            z,
            ref,
            gains,
            (k0, k1, k2, k3, k4, k5, k6, k7, k8, k9, k10, k11, k12, k13),
            mp,
            work,
            u,
            dz,
        )

    _BOUND[key] = (call, K, law)  # keep the kernels alive with the compiled code
    return call
