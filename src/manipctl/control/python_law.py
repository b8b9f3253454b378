"""Laws written in plain Python: ``PythonController`` (and the ``python_law``
decorator).

A user writes

    def law(t, q, dq, ref, model, z):
        ...
        return u, dz

with NumPy, where ``ref`` is the reference at t as a (3, k) array ``[pos_d, vel_d,
acc_d]`` (the rows the built-in laws read from their flat ``ref``), ``model`` the
controller's Robot (its NumPy methods: ``model.gravity(q)``, ``model.inertia(q)``,
...) and ``z`` the law's own state (empty when it has none); ``dz`` is its rate.
An optional ``lyapunov(t, q, dq, ref, plant, z) -> float`` is evaluated with the
true plant, like the built-in laws' V.

The function runs inside the one compiled closed loop, unchanged: the law kernel
of a PythonController is a small compiled function whose body calls back into
Python (numba's object mode, with the GIL), so ``simulate`` in every mode,
``StepController`` and the claims take it like any built-in law. That costs a
Python call per law evaluation (microseconds rather than the built-in laws'
fractions of one); a result's ``info["python_law"]`` says so.

With ``compile=True`` the function is compiled by numba instead, into the same
fast path as the built-in laws; then ``model`` is a compiled view of the robot's
kernels with the same method names (``inertia``, ``coriolis``, ``damping``,
``gravity``, ``fkine``, ``jacobian``, ``regressor``, ``bias``,
``forward_dynamics``, ``inverse_dynamics``), so one function body serves both.

An exception raised by the function, or a ``u`` or ``dz`` of the wrong shape,
stops the run at that call (the compiled loop cannot carry a Python exception):
``simulate`` then raises it, with the law's name, instead of returning a result.
"""

from __future__ import annotations

import itertools
import weakref
from pathlib import Path

import numpy as np
from numba import njit, objmode, types
from numba.core.extending import overload_method
from numba.experimental import structref

from .. import kernel_types as kt
from ..errors import InputError
from ..layout import Block, LawLayout, integer
from .base import RESERVED_NAMES, Controller

#: the gains of a Python law: the robot's sizes its compiled model view needs
#: and the controller's registry key, which the one cached callback kernel reads
PYTHON_LAYOUT = LawLayout(gains=[Block("m", (), "int"), Block("p", (), "int"), Block("key", (), "int")])
P_M, P_P, P_KEY = PYTHON_LAYOUT.gains_index("m", "p", "key")

# -- the Python side of the callback -----------------------------------------------

#: key -> the controller whose law a compiled kernel calls back (held weakly: the
#: controller holds its kernels, so a kernel never outlives its entry)
_REGISTRY: weakref.WeakValueDictionary[int, PythonController] = weakref.WeakValueDictionary()
_KEYS = itertools.count(1)


def _real(name: str, what: str, value, expected: str) -> np.ndarray:
    """``value`` as a float array, or the one line saying why it is not one: a law's
    output is real numbers (a complex u used to run on its real part, silently)."""
    a = np.asarray(value)
    if np.iscomplexobj(a):
        raise InputError(f"{what}: {name} returned complex numbers, expected {expected} (real)")
    if a.dtype.kind not in "biuf":
        raise InputError(f"{what}: {name} returned {a.dtype} values, expected {expected} (real numbers)")
    return a.astype(float)


def _run_law(key, t, q, dq, z, ref, u, dz):
    ctrl = _REGISTRY[key]
    if ctrl._error is not None:
        u[:] = np.nan
        return
    try:
        out = ctrl.function(t, q.copy(), dq.copy(), ref.reshape(3, -1).copy(), ctrl.model,
                            z.copy())  # fmt: skip
        if not isinstance(out, tuple | list) or len(out) != 2:
            got = "None" if out is None else f"a {type(out).__name__}"
            raise InputError(f"law: {ctrl.name} returned {got}, expected the pair (u, dz)")
        uu = _real(ctrl.name, "law", out[0], f"u of shape {u.shape}")
        dzz = _real(ctrl.name, "law", out[1], f"dz of shape {dz.shape}").reshape(-1)
        if uu.shape != u.shape or dzz.shape != dz.shape:
            raise InputError(
                f"law: {ctrl.name} returned u of shape {uu.shape} and dz of shape {dzz.shape}, "
                f"expected {u.shape} and {dz.shape}"
            )
        u[:] = uu
        dz[:] = dzz
    except BaseException as exc:  # handed to simulate: the compiled loop cannot raise it
        ctrl._error = exc
        u[:] = np.nan
        dz[:] = np.nan


def _run_lyapunov(key, t, q, dq, z, ref):
    ctrl = _REGISTRY[key]
    plant = ctrl._plant
    if plant is None or ctrl._error is not None:
        return np.nan
    try:
        v = ctrl.lyapunov(t, q.copy(), dq.copy(), ref.reshape(3, -1).copy(), plant, z.copy())
        name = getattr(ctrl.lyapunov, "__name__", "lyapunov")
        a = _real(name, "lyapunov", v, "one float, V")
        if a.ndim != 0 and a.size != 1:
            raise InputError(f"lyapunov: {name} returned an array of shape {a.shape}, expected one float, V")
        return float(a.reshape(()))
    except BaseException as exc:
        ctrl._error = exc
        return np.nan


# The law and V kernels of every PythonController: compiled shells that call back into
# Python (object mode) with the controller's registry key, read from its gains. One
# cached pair serves every law, so a law run again (in this process or the next) never
# compiles: `manipctl warmup --all` compiles them once per install.
@kt.kernel(kt.LAW_SIG, cache=True)
def python_law_callback(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    key = integer(gains, P_KEY)
    with objmode():
        _run_law(key, t, q, dq, z, ref, u, dz)


@kt.kernel(kt.LYAPUNOV_SIG, cache=True)
def python_lyapunov_callback(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    key = integer(gains, P_KEY)
    with objmode(v="float64"):
        v = _run_lyapunov(key, t, q, dq, z, ref)
    return v


# -- the compiled side: a robot view with the NumPy method names --------------------


@structref.register
class CompiledModelType(types.StructRef):
    pass


class CompiledModel(structref.StructRefProxy):
    """The controller's robot inside a compiled law: its kernels and parameters,
    with the Robot protocol's method names (each allocates its result)."""

    def __new__(cls, kernels, params, m, p):
        return structref.StructRefProxy.__new__(cls, kernels, params, m, p)


structref.define_proxy(CompiledModel, CompiledModelType, ["kernels", "params", "m", "p"])


def _q_method(name: str, slot: int, matrix: bool) -> None:
    """``model.<name>(q)``: the kernel in ``slot`` into a new (n, n) or (n,) array."""

    @overload_method(CompiledModelType, name)
    def method(self, q):
        if matrix:

            def impl(self, q):
                out = np.empty((q.shape[0], q.shape[0]))
                self.kernels[slot](q, self.params, out)
                return out

        else:

            def impl(self, q):
                out = np.empty(q.shape[0])
                self.kernels[slot](q, self.params, out)
                return out

        return impl


_q_method("inertia", kt.INERTIA, True)
_q_method("damping", kt.DAMPING, True)
_q_method("gravity", kt.GRAVITY, False)


@overload_method(CompiledModelType, "coriolis")
def _coriolis(self, q, dq):
    def impl(self, q, dq):
        out = np.empty((q.shape[0], q.shape[0]))
        self.kernels[kt.CORIOLIS](q, dq, self.params, out)
        return out

    return impl


@overload_method(CompiledModelType, "bias")
def _bias(self, q, dq):
    def impl(self, q, dq):
        out = np.empty(q.shape[0])
        self.kernels[kt.BIAS](q, dq, self.params, out)
        return out

    return impl


@overload_method(CompiledModelType, "forward_dynamics")
def _forward(self, q, dq, u):
    def impl(self, q, dq, u):
        out = np.empty(q.shape[0])
        self.kernels[kt.FORWARD_DYNAMICS](q, dq, u, self.params, out)
        return out

    return impl


@overload_method(CompiledModelType, "inverse_dynamics")
def _inverse(self, q, dq, ddq):
    def impl(self, q, dq, ddq):
        # u = M(q) ddq + bias(q, dq) (rotor inertia in M, damping and dry friction in
        # the bias): the robot's INVERSE_DYNAMICS kernel, one Newton-Euler pass on a
        # chain, without forming M
        out = np.empty(q.shape[0])
        self.kernels[kt.INVERSE_DYNAMICS](q, dq, ddq, self.params, out)
        return out

    return impl


@overload_method(CompiledModelType, "fkine")
def _fkine(self, q):
    def impl(self, q):
        out = np.empty(self.m)
        self.kernels[kt.FKINE](q, self.params, out)
        return out

    return impl


@overload_method(CompiledModelType, "jacobian")
def _jacobian(self, q):
    def impl(self, q):
        out = np.empty((self.m, q.shape[0]))
        self.kernels[kt.JACOBIAN](q, self.params, out)
        return out

    return impl


@overload_method(CompiledModelType, "regressor")
def _regressor(self, q, dq, dq_r, ddq_r):
    def impl(self, q, dq, dq_r, ddq_r):
        out = np.empty((q.shape[0], self.p))
        self.kernels[kt.REGRESSOR](q, dq, dq_r, ddq_r, self.params, out)
        return out

    return impl


def _wrong_shapes(key, nu, ndz, n, nz):
    """Called back (object mode) when a compiled law returns the wrong sizes: the
    same error as the Python path's, raised by ``simulate`` after the loop stops."""
    ctrl = _REGISTRY[key]
    if ctrl._error is None:
        ctrl._error = InputError(
            f"law: {ctrl.name} returned u of {nu} values and dz of {ndz}, expected {n} and {nz}"
        )


def _typing_error(name: str, exc) -> InputError:
    """numba's TypingError as one line: the law, where, and the construct numba
    rejected (its first message, without the pipeline's "Failed in" lines)."""
    import re

    lines = [re.sub(r"\x1b\[[0-9;]*m", "", ln).strip() for ln in str(exc).splitlines()]
    lines = [ln for ln in lines if ln]
    body = [ln for ln in lines if not ln.startswith(("Failed in", "During:"))]
    what = body[0] if body else "numba could not compile it"
    if what.endswith(":") and len(body) > 1:
        what = f"{what} {body[1].lstrip('>').strip()}"
    where = "?"
    for ln in lines:
        m = re.match(r'File "(.+)", line (\d+)', ln)
        if m and not m.group(1).endswith("python_law.py"):
            where = f"{Path(m.group(1)).name}:{m.group(2)}"
            break
    if len(what) > 200:
        what = what[:197] + "..."
    return InputError(
        f"law: {name} cannot be compiled by numba (compile=True) at {where}: {what}; "
        "compile=False runs it in Python"
    )


def _compiled_kernel(function, key, name):
    """The law kernel of ``compile=True``: the user's function compiled by numba,
    called with a CompiledModel and ``ref`` as (3, k). The sizes of u and dz it
    returns are checked at every call (a wrong size stops the run with an error);
    numba's typing errors become one InputError line."""
    from numba.core.errors import NumbaError

    user = njit(function)

    @njit
    def law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
        view = CompiledModel(model, mp, integer(gains, P_M), integer(gains, P_P))
        uu, dzz = user(t, q, dq, ref.reshape((3, ref.shape[0] // 3)), view, z)
        uu = np.asarray(uu).ravel()
        dzz = np.asarray(dzz).ravel()
        if uu.shape[0] != u.shape[0] or dzz.shape[0] != dz.shape[0]:
            nu, ndz, n, nz = uu.shape[0], dzz.shape[0], u.shape[0], dz.shape[0]
            with objmode():
                _wrong_shapes(key, nu, ndz, n, nz)
            for i in range(u.shape[0]):
                u[i] = np.nan
            for i in range(dz.shape[0]):
                dz[i] = np.nan
            return
        for i in range(u.shape[0]):
            u[i] = uu[i]
        for i in range(dz.shape[0]):
            dz[i] = dzz[i]

    try:
        law.compile(kt.LAW_SIG)
    except NumbaError as exc:
        raise _typing_error(name, exc) from None
    law.disable_compile()
    return law


# -- the controller ------------------------------------------------------------------


class PythonController(Controller):
    """A law in plain Python, run by the simulator, batch-free (see the module
    docstring for what the function receives).

    Parameters
    ----------
    law : callable ``(t, q, dq, ref, model, z) -> (u (n,) N m, dz (nz,))``
        ``ref`` is (3, k): pos_d, vel_d, acc_d (k = n in joint space, m in task
        space); ``model`` is the ``model`` below (a compiled view with
        ``compile=True``).
    model : Robot
        The controller's own model of the arm.
    z0 : (nz,), optional
        The initial state of the law (default: none).
    state_name : str
        The name of z in results (``result.<state_name>``).
    lyapunov : callable ``(t, q, dq, ref, plant, z) -> float``, optional
        V, evaluated with the true plant at every recorded sample.
    space : "joint" or "task"
        The space of the reference.
    compile : bool
        Compile ``law`` with numba (it must be numba-compatible) into the built-in
        laws' fast path instead of calling Python (``lyapunov`` stays Python).
    name : str, optional
        The law's name in results (default: the function's name).
    """

    equation = "a law in Python"
    layout = PYTHON_LAYOUT

    def __init__(self, law, model, z0=None, state_name="z", lyapunov=None, space="joint",
                 compile=False, name=None):  # fmt: skip
        super().__init__(model)
        if not callable(law):
            raise InputError(f"law: expected a function (t, q, dq, ref, model, z) -> (u, dz), "
                             f"got {type(law).__name__}")  # fmt: skip
        if lyapunov is not None and not callable(lyapunov):
            raise InputError(f"lyapunov: expected a function or None, got {type(lyapunov).__name__}")
        if space not in ("joint", "task"):
            raise InputError(f"space: expected 'joint' or 'task', got {space!r}")
        self.function, self.lyapunov, self.space = law, lyapunov, space
        self.compiled_law = bool(compile)
        self.name = name or getattr(law, "__name__", "python-law")
        z0 = np.zeros(0) if z0 is None else np.asarray(z0)
        if z0.dtype.kind not in "biuf" or not np.all(np.isfinite(z0)):
            raise InputError(f"z0: expected (nz,) finite real numbers, the law's initial state, got "
                             f"{np.array2string(z0, threshold=6) if z0.ndim else repr(z0.item())}")  # fmt: skip
        z0 = z0.astype(float).reshape(-1)
        state_name = str(state_name)
        if z0.size and (not state_name.isidentifier() or state_name in RESERVED_NAMES):
            raise InputError(f"state_name: {state_name!r} is not a name a result can hold; expected an "
                             f"identifier other than {', '.join(sorted(RESERVED_NAMES))}")  # fmt: skip
        self.z0 = np.ascontiguousarray(z0)
        self.state_names = ((state_name, self.z0.size),) if self.z0.size else ()
        self._error: BaseException | None = None
        self._plant = None
        self.key = next(_KEYS)
        _REGISTRY[self.key] = self
        self.law_kernel = (_compiled_kernel(law, self.key, self.name) if compile
                           else python_law_callback)  # fmt: skip
        self.lyapunov_kernel = python_lyapunov_callback if lyapunov is not None else None
        self._pack({}, m=model.m, p=len(model.dynamic_params), key=self.key)
        #: a batch runs its members in parallel threads: only a compiled law without
        #: a Python V can join one
        self.batchable = bool(compile) and lyapunov is None

    def lyapunov_truth(self, plant) -> np.ndarray:
        # V is a Python function of the plant itself: keep it for the callback
        self._plant = plant
        return np.zeros(0)

    def take_error(self) -> BaseException | None:
        """The exception the function raised during the last run (cleared)."""
        err, self._error = self._error, None
        return err

    @property
    def speed_note(self) -> str | None:
        if self.compiled_law:
            return None
        return ("the law runs in Python (a callback from the compiled loop per evaluation): "
                "expect microseconds per call; compile=True compiles a numba-compatible law")  # fmt: skip

    def law(self, t, q, dq, x, dx, z, ref):
        u, dz = super().law(t, q, dq, x, dx, z, ref)
        err = self.take_error()
        if err is not None:
            raise err
        return u, dz

    def check_first_call(self, plant, reference, q0, dq0, z0) -> None:
        """The law evaluated once at t = 0 on the initial state, before the run: u and
        dz of the right sizes (every path) and finite (a law that cannot give a
        torque at its first call has a bug, not a diverging run)."""
        x = plant.fkine(q0)
        dx = plant.jacobian(q0) @ dq0
        u, dz = self.law(0.0, q0, dq0, x, dx, z0, reference(0.0))
        for what, v in (("u", u), ("dz", dz)):
            if not np.all(np.isfinite(v)):
                raise InputError(f"law: {self.name} returned a non-finite {what} at its first call "
                                 f"(t = 0, the initial state): {np.array2string(v, precision=4)}")  # fmt: skip

    def describe(self) -> dict:
        d = super().describe()
        d["python"] = "compiled by numba" if self.compiled_law else "called back from Python"
        return d


def python_law(model=None, **kw):
    """Decorator form: ``@python_law(model=arm, z0=...)`` over ``def law(t, q, dq,
    ref, model, z)`` gives ``PythonController(law, model, **kw)``."""

    def wrap(fn):
        if model is None:
            raise InputError("model: python_law needs model=the controller's Robot")
        return PythonController(fn, model, **kw)

    return wrap
