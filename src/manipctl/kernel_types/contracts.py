"""The kernel contracts: the signatures of the model kernels (the tuple ``MODEL``),
of a law, of its V and of a reference; function pointers to declared kernels
(:class:`KernelPointer`), the address table a compiled loop reads, the stand-ins that
fill a run's unused slots, and a law bound to its model (:func:`bound_law`)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.core.types.function_type import WrapperAddressProtocol
from numba.experimental.function_type import _get_wrapper_address
from numba.extending import typeof_impl

from .compiling import jit, kernel
from .slots import ALL_SLOTS, f8, mat, vec

Q_P_MAT = types.void(vec, vec, mat)  # inertia, damping, jacobian, gravity_regressor


Q_DQ_P_MAT = types.void(vec, vec, vec, mat)  # coriolis, kinematic_regressor


Q_P_VEC = types.void(vec, vec, vec)  # gravity, fkine


REGRESSOR_SIG = types.void(vec, vec, vec, vec, vec, mat)


Q_DQ_V_P_MAT = types.void(vec, vec, vec, vec, mat)  # kinematic_regressor_dot


Q_DQ_U_P_VEC = types.void(vec, vec, vec, vec, vec)  # forward_dynamics, inverse_dynamics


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
    Q_DQ_U_P_VEC,  # INVERSE_DYNAMICS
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


def addresses(*pointers) -> np.ndarray:
    """The wrapper addresses of ``pointers`` (KernelPointers, or tuples of them, in
    order) as one int64 array, for :func:`functions_at` inside a kernel. The
    pointers must outlive every call that reads the array (they keep the code)."""
    flat = [p for ps in pointers for p in (ps if isinstance(ps, tuple) else (ps,))]
    return np.array([p.__wrapper_address__() for p in flat], dtype=np.int64)


def functions_at(target):
    """An intrinsic ``at(addrs, start)`` that makes ``target`` (a FunctionType, or a
    Tuple of them such as MODEL) from the addresses ``addrs[start:]`` made by
    :func:`addresses` (int64, or float64 holding their bits: ``.view(np.float64)``,
    to ride in a float buffer).

    Why: numba unboxes a first-class function argument through two Python calls and
    a pickled signature (about 1.5 us each), so a kernel that takes a Loop (some 25
    pointers) from Python pays about 90 us per call; an int64 array unboxes in a
    fraction of a microsecond, and the functions it holds are rebuilt here as the
    unboxing would have built them (the wrapper's address, calls through it).
    """
    from llvmlite import ir
    from numba.core import cgutils
    from numba.extending import intrinsic

    members = list(target.types) if isinstance(target, types.BaseTuple) else [target]

    @intrinsic
    def at(typingctx, addrs, start):
        if not (isinstance(addrs, types.Array) and addrs.dtype in (types.int64, types.float64)
                and addrs.ndim == 1):  # fmt: skip (float64: the int64 bits, in a float buffer)
            return None
        if not isinstance(start, types.Integer):
            return None

        def codegen(context, builder, sig, args):
            aty = sig.args[0]
            arr = context.make_array(aty)(context, builder, args[0])
            first = context.cast(builder, args[1], sig.args[1], types.int64)
            vp = context.get_value_type(types.voidptr)
            shape = cgutils.unpack_tuple(builder, arr.shape)
            strides = cgutils.unpack_tuple(builder, arr.strides)
            values = []
            for i, fnty in enumerate(members):
                idx = builder.add(first, ir.Constant(ir.IntType(64), i))
                at_i = cgutils.get_item_pointer2(context, builder, data=arr.data, shape=shape, strides=strides,
                                                 layout=aty.layout, inds=[idx])  # fmt: skip
                # read as the integer it is (a float64 buffer holds its bits; no float
                # operation may touch them: they are subnormal numbers as doubles)
                addr = builder.load(builder.bitcast(at_i, ir.IntType(64).as_pointer()))
                f = cgutils.create_struct_proxy(fnty)(context, builder)
                f.c_addr = builder.inttoptr(addr, vp)
                f.py_addr = ir.Constant(vp, None)
                f.jit_addr = ir.Constant(vp, None)  # calls go through c_addr, as unboxed
                values.append(f._getvalue())
            if isinstance(target, types.BaseTuple):
                return context.make_tuple(builder, target, values)
            return values[0]

        return target(addrs, start), codegen

    return at


_POINTERS: dict = {}


def pointer(kernel, sig) -> KernelPointer:
    """The cached :class:`KernelPointer` of ``kernel`` for signature ``sig``."""
    key = (id(kernel), id(sig))  # the signatures are this module's constants
    ptr = _POINTERS.get(key)
    if ptr is None or ptr.kernel is not kernel or ptr._sig is not sig:
        ptr = _POINTERS[key] = KernelPointer(kernel, sig)
    return ptr


#: (id of a kernels tuple, used) -> (that tuple, its result): a run asks several times,
#: and building the tuples costs about 0.1 ms a run (the tuple is kept, so its id
#: cannot be reused while the entry lives)
_SLOTTED: dict = {}


_POINTED: dict = {}


def slot_kernels(kernels, used=ALL_SLOTS) -> tuple:
    """A robot's model kernels for the slots in ``used``, the stand-in of
    :func:`unused_kernel` in every other slot."""
    key = (id(kernels), used)
    hit = _SLOTTED.get(key)
    if hit is not None and hit[0] is kernels:
        return hit[1]
    out = tuple(
        k if slot in used else unused_kernel(sig)
        for slot, (k, sig) in enumerate(zip(kernels, MODEL_SIGNATURES, strict=True))
    )
    if isinstance(kernels, tuple):  # immutable: safe to remember
        _SLOTTED[key] = (kernels, out)
    return out


def model_pointers(kernels, used=ALL_SLOTS) -> tuple:
    """The model kernels of a robot as pointers (see the module docstring): those of
    the slots in ``used``; every other slot holds the stand-in of
    :func:`unused_kernel`, so a run compiles only the kernels it calls."""
    key = (id(kernels), used)
    hit = _POINTED.get(key)
    if hit is not None and hit[0] is kernels:
        return hit[1]
    ks = slot_kernels(kernels, used)
    out = tuple(pointer(k, sig) for k, sig in zip(ks, MODEL_SIGNATURES, strict=True))
    if isinstance(kernels, tuple):
        _POINTED[key] = (kernels, out)
    return out


@jit(cache=True, inline="always", _nrt=False)
def _nan_vec(out):
    for i in range(out.shape[0]):
        out[i] = math.nan


@jit(cache=True, inline="always", _nrt=False)
def _nan_mat(out):
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            out[i, j] = math.nan


_UNUSED_OPTIONS = {"cache": True, "_nrt": False}


@kernel(Q_P_MAT, **_UNUSED_OPTIONS)
def _unused_q_p_mat(q, p, out):
    _nan_mat(out)


@kernel(Q_DQ_P_MAT, **_UNUSED_OPTIONS)
def _unused_q_dq_p_mat(q, dq, p, out):
    _nan_mat(out)


@kernel(Q_P_VEC, **_UNUSED_OPTIONS)
def _unused_q_p_vec(q, p, out):
    _nan_vec(out)


@kernel(REGRESSOR_SIG, **_UNUSED_OPTIONS)
def _unused_regressor(q, dq, dq_r, ddq_r, p, out):
    _nan_mat(out)


@kernel(Q_DQ_V_P_MAT, **_UNUSED_OPTIONS)
def _unused_q_dq_v_p_mat(q, dq, v, p, out):
    _nan_mat(out)


@kernel(Q_DQ_U_P_VEC, **_UNUSED_OPTIONS)
def _unused_q_dq_u_p_vec(q, dq, u, p, out):
    _nan_vec(out)


@kernel(Q_DQ_P_VEC, **_UNUSED_OPTIONS)
def _unused_q_dq_p_vec(q, dq, p, out):
    _nan_vec(out)


@kernel(REGRESSOR_PRODUCTS_SIG, **_UNUSED_OPTIONS)
def _unused_regressor_products(q, dq, dq_r, ddq_r, theta, s, p, tau, w):
    _nan_vec(tau)
    _nan_vec(w)


@kernel(ESTIMATED_JACOBIAN_SIG, **_UNUSED_OPTIONS)
def _unused_estimated_jacobian(q, dq, thk, dthk, p, Jh, Jd):
    _nan_mat(Jh)
    _nan_mat(Jd)


_UNUSED = {
    Q_P_MAT: _unused_q_p_mat, Q_DQ_P_MAT: _unused_q_dq_p_mat, Q_P_VEC: _unused_q_p_vec,
    REGRESSOR_SIG: _unused_regressor, Q_DQ_V_P_MAT: _unused_q_dq_v_p_mat,
    Q_DQ_U_P_VEC: _unused_q_dq_u_p_vec, Q_DQ_P_VEC: _unused_q_dq_p_vec,
    REGRESSOR_PRODUCTS_SIG: _unused_regressor_products,
    ESTIMATED_JACOBIAN_SIG: _unused_estimated_jacobian,
}  # fmt: skip


#: the same, keyed by the identity of this module's signature constants (a run looks up
#: 15 slots: by equality that cost about 0.2 ms a run, some 800 hashes of numba types)
_UNUSED_BY_ID = {id(sig): _UNUSED[sig] for sig in MODEL_SIGNATURES}


def unused_kernel(sig):
    """The stand-in for a model slot that a run does not call: it writes NaN into
    its outputs, so a law that calls a kernel it did not declare (``kernel(uses=)``)
    diverges at once instead of reading stale numbers (every built-in law is
    checked against the full model in tests/test_layout.py)."""
    k = _UNUSED_BY_ID.get(id(sig))  # by identity: hashing a numba signature hashes every type in it
    return _UNUSED[sig] if k is None else k


_BOUND: dict = {}


def bound_law(law, kernels):
    """The law with the model's kernels bound in at compile time:
    ``f(t, q, dq, x, dx, z, ref, gains, model_params, work, u_out, dz_out)``.

    Calling a kernel from Python with the model as a tuple of function pointers costs
    tens of microseconds (numba types the tuple on every call); with the kernels
    bound in, a call costs about a microsecond. One compilation (a fraction of a
    second) per (law, robot kernels), kept for the process; not cached on disk.
    """
    key = (id(law), tuple(id(k) for k in kernels))
    hit = _BOUND.get(key)
    if hit is not None:
        return hit[0]
    K = tuple(kernels)
    k0, k1, k2, k3, k4, k5, k6, k7, k8, k9, k10, k11, k12, k13, k14 = K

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
            (k0, k1, k2, k3, k4, k5, k6, k7, k8, k9, k10, k11, k12, k13, k14),
            mp,
            work,
            u,
            dz,
        )

    _BOUND[key] = (call, K, law)  # keep the kernels alive with the compiled code
    return call
