"""The Controller contract.

A controller sees measurements and its own model of the robot, never the plant.
It owns a state ``z`` (the integral of the error, theta_hat, phi_hat, ...), declared
as named blocks in ``state_names``, with initial value ``z0``. One compiled law

    law(t, q, dq, x, dx, z, ref, gains, model, model_params, work, u_out, dz_out)

returns the torque ``u`` (n,) N m and ``dz``. ``ref`` is the reference evaluated at
``t``: ``[pos_d, vel_d, acc_d]`` in joint space (rad) or task space (m), per
``space``. ``gains`` is the flat float64 vector that the class packs and the kernel
unpacks, and ``work`` is scratch space of ``work_size`` floats that the caller
allocates once, so that a law (a regressor product, a matrix-vector product) need
not allocate per call. Both come from one declaration per law, its ``layout``
(:class:`manipctl.layout.LawLayout`): the blocks' names, shapes and kinds,
from which Python packs the gains and the kernel finds every block. The joint-space laws,
task-space PD, the adaptive laws of ``adaptive.py`` and the approximate-Jacobian
family allocate nothing; the adaptive-Jacobian and visual laws still allocate their
small temporaries inside the kernel, and so do the URDF robots' model kernels.

The state lives in ``z``, never in ``self``: an integrator evaluates the law at trial
points that it may throw away. Where the chapter proves dV/dt <= 0, the controller
also provides a compiled Lyapunov function

    V(t, q, dq, x, dx, z, ref, gains, plant_model, plant_params, truth) -> float

evaluated with the true plant; ``truth`` is what ``lyapunov_truth(plant)`` returns
(the true parameters that the estimates are compared with).
"""

from __future__ import annotations

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError
from ..layout import LawLayout
from ..robots.base import KernelRobot


@kt.jit(cache=True, inline="always")
def kinetic(plant, pp, q, v):
    """1/2 v^T M(q) v with the plant's own M (the first term of every V here)."""
    n = q.shape[0]
    M = np.empty((n, n))
    plant[kt.INERTIA](q, pp, M)
    e = 0.0
    for i in range(n):
        for j in range(n):
            e += 0.5 * v[i] * M[i, j] * v[j]
    return e


@kt.jit(cache=True, inline="always")
def half_quadratic(a, b, K, o):
    """1/2 (b - a)^T K (b - a) for the first len(a) entries, with K (p, p) stored
    row-major at K[o:] (a gain, or an L^-1 for a parameter error)."""
    p = a.shape[0]
    e = 0.0
    for i in range(p):
        for j in range(p):
            e += 0.5 * (b[i] - a[i]) * K[o + i * p + j] * (b[j] - a[j])
    return e


def law_label(controller) -> str:
    """How the first-run notice (``kernel_types.first_use``) names a controller's kernels."""
    return getattr(controller, "name", "") or type(controller).__name__


def gain_matrix(name: str, value, n: int, *, allow_zero: bool = False) -> np.ndarray:
    """Turn a gain into an (n, n) symmetric positive definite matrix.

    A scalar means ``value * I``, a length-n vector a diagonal matrix, and an
    (n, n) array is taken as it is. Raises ``ValueError`` naming the gain if the
    result is not finite, symmetric and positive definite (positive semi-definite
    when ``allow_zero``).
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number, {n} numbers or an {n}x{n} matrix") from None
    if arr.ndim == 0:
        K = float(arr) * np.eye(n)
    elif arr.shape == (n,):
        K = np.diag(arr)
    elif arr.shape == (n, n):
        K = arr.copy()
    else:
        raise InputError(
            f"{name}: expected a number, {n} numbers or an {n}x{n} matrix, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(K)):
        raise InputError(f"{name}: expected finite values")
    if not np.allclose(K, K.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(K).max())):
        raise InputError(f"{name}: expected a symmetric matrix")
    eig = np.linalg.eigvalsh(K)
    if allow_zero:
        if eig.min() < 0:
            raise InputError(
                f"{name}: expected a positive semi-definite matrix, smallest eigenvalue {eig.min():.3g}"
            )
    elif eig.min() <= 0:
        raise InputError(
            f"{name}: expected a positive definite matrix, smallest eigenvalue {eig.min():.3g}"
        )
    return np.ascontiguousarray(K)


def positive_scalar(name: str, value) -> float:
    """A finite, strictly positive scalar gain, or ``ValueError`` naming it."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a positive number, got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise InputError(f"{name}: expected a positive number, got {value!r}")
    return v


#: the names a law's state cannot take: a result's own fields, properties and methods
#: and the keys of trajectory.npz (a state named t hid the time and replaced it on
#: saving); tests/test_python_law.py checks it against SimResult
RESERVED_NAMES = frozenset({
    "t", "q", "dq", "u", "x", "dx", "pos_d", "vel_d", "acc_d", "space", "states", "dz", "V",
    "status", "message", "metrics", "info", "name", "extra", "plant", "ok", "error",
    "arrays", "load", "animate", "to_pandas", "save",
    "q_d", "dq_d", "ddq_d", "x_d", "dx_d", "ddx_d", "pose_d", "dpose_d", "ddpose_d", "pose", "pose_error", "sigma_min",
    "damping",
})  # fmt: skip


class Controller:
    """Base class: holds a model, packed gains and the compiled kernels.

    Subclasses set ``law_kernel`` (and ``lyapunov_kernel`` where a V exists),
    ``layout`` (the law's :class:`~manipctl.layout.LawLayout`), ``space``
    ("joint" or "task"), ``equation`` (e.g. "Eq. 20"), and in ``__init__`` call
    ``self._pack(dims, **blocks)`` (which sets ``gains`` and ``work_size`` from the
    layout) and fill ``self.state_names`` and ``self.z0``.
    """

    #: the declaration of the law's gains and work blocks
    layout: LawLayout = LawLayout()
    #: where in ``work`` a law that solves with Ĵ flags a singular solve (None: it does not)
    singular_flag: int | None = None

    law_kernel = None
    lyapunov_kernel = None
    space: str = "joint"
    #: whether the law reads the measured x, dx (task-space laws do)
    needs_measurement: bool = False
    #: whether the measurement is the tool's pose (the plant's pose task, m = 12)
    measures_pose: bool = False
    equation: str = ""
    name: str = ""
    #: whether simulate_batch may run it (its members run in parallel threads)
    batchable: bool = True
    #: a line for results when the law is slow by nature (a law in Python)
    speed_note: str | None = None

    def __init__(self, model: KernelRobot):
        if not isinstance(model, KernelRobot):
            raise InputError(
                f"model: expected a Robot (e.g. TwoLinkArm), got {type(model).__name__}"
            )
        self.model = model
        self.dims: dict = {}
        self.gains = np.zeros(0)  # set by _pack
        self.state_names: tuple[tuple[str, int], ...] = ()
        self.z0 = np.zeros(0)

    def _gains(self, size: int, **given) -> dict:
        """Validate every gain in ``given`` (name -> scalar, (size,) or (size, size):
        symmetric positive definite), keep each as an attribute, and return them as
        blocks for ``_pack``."""
        out = {name: gain_matrix(name, value, size) for name, value in given.items()}
        self.__dict__.update(out)
        return out

    def _pack(self, dims: dict, **blocks) -> None:
        """Pack ``gains`` from the layout (sizes ``dims``, e.g. {"n": 2, "p": 7})."""
        self.dims = dict(dims)
        self.gains = np.ascontiguousarray(self.layout.pack(self.dims, **blocks))
        if self.layout.state:  # the state's blocks, from the declaration
            self.state_names = self.layout.state_names(self.dims)

    @property
    def work_size(self) -> int:
        """Floats of scratch space the law needs (the ``work`` argument), from its layout
        (computed once per ``dims``: a Python-level law call asks for it every time)."""
        cached = self.__dict__.get("_work_size")
        if cached is None or cached[0] is not self.dims:
            cached = self.__dict__["_work_size"] = (self.dims, self.layout.work_size(self.dims))
        return cached[1]

    def work_offset(self, name: str) -> int:
        """Where the work block ``name`` starts (e.g. a flag the caller reads after a run)."""
        return self.layout.offsets(self.dims)[1][name][0]

    @property
    def nz(self) -> int:
        """Size of the controller's own state z."""
        return int(sum(size for _, size in self.state_names))

    def initial_state(self, q0, dq0) -> np.ndarray:
        """The controller state z at t = 0 for the initial arm state (q0, dq0): ``z0``
        unless a law's filters start from the measurements (the composite law)."""
        return self.z0

    def check_first_call(self, plant, reference, q0, dq0, z0) -> None:
        """Checked before a run's first step (``simulate``); the built-in laws are
        checked at construction, a law in Python here (:class:`PythonController`)."""

    def reference_size(self) -> int:
        """Size k of one block of the reference: n in joint space, m in task space."""
        return self.model.n if self.space == "joint" else self.model.m

    def lyapunov_truth(self, plant) -> np.ndarray:
        """The true quantities that V compares the estimates with (default: none)."""
        return np.zeros(0)

    def lyapunov_valid(self, plant) -> bool:
        """Whether the chapter's proof of dV/dt <= 0 applies with this plant."""
        return self.lyapunov_kernel is not None

    def state_vector(self, **blocks) -> np.ndarray:
        """z from its declared blocks (``layout.state``): the given ones (name ->
        values), the others zero."""
        spans = self.layout.state_offsets(self.dims)
        z = np.zeros(self.layout.state_size(self.dims))
        for name, value in blocks.items():
            a, b = spans[name]
            z[a:b] = np.asarray(value, dtype=float).reshape(-1)
        return z

    def split_state(self, z: np.ndarray) -> dict[str, np.ndarray]:
        """Split z (..., nz) into its named blocks."""
        out, i = {}, 0
        for name, size in self.state_names:
            out[name] = z[..., i : i + size]
            i += size
        return out

    def kernel_slots(self) -> tuple[frozenset, frozenset]:
        """(the plant's, the model's) model-kernel slots that the Lyapunov function and
        the law call (their ``kernel(uses=...)``; every slot where undeclared): a run
        compiles only those (``kernel_types.model_pointers``)."""
        every = kt.ALL_SLOTS
        model = getattr(self.law_kernel, "model_slots", every)
        plant = frozenset()
        if self.lyapunov_kernel is not None:
            plant = getattr(self.lyapunov_kernel, "model_slots", every)
        return plant, model

    def law(self, t, q, dq, x, dx, z, ref):
        """Evaluate the compiled law once: returns ``(u (n,) N m, dz (nz,))``.

        ``x, dx`` (m,) are the measured task-space position and velocity (ignored by
        joint-space laws); ``ref`` is ``[pos_d, vel_d, acc_d]`` (3k,).
        """
        n = self.model.n
        u = np.empty(n)
        dz = np.empty(self.nz)
        work = np.full(self.work_size, np.nan)
        f = np.ascontiguousarray
        # the model's kernels bound in at compile time: a tuple of function pointers
        # would be typed by numba on every call (tens of microseconds)
        kt.bound_law(self.law_kernel, self.model.kernels)(
            float(t),
            f(q, float),
            f(dq, float),
            f(x, float),
            f(dx, float),
            f(z, float),
            f(ref, float),
            self.gains,
            self.model.thread_data(),
            work,
            u,
            dz,
        )
        return u, dz

    def take_error(self) -> BaseException | None:
        """An exception the law raised during the last run, cleared (a law in Python
        can raise; a compiled law cannot: None)."""
        return None

    def records(self, result, plant) -> dict:
        """Arrays (N, ...) the law adds to a run's ``extra``, from its recorded states
        and the true plant, before the metrics are computed (default: none; the pose
        laws add the frame's pose and its error)."""
        return {}

    def metrics(self, result, plant) -> dict:
        """Law-specific entries for metrics.json (default: none)."""
        return {}

    def describe(self) -> dict:
        """A JSON-friendly description (for metrics.json)."""
        return {"law": self.name, "equation": self.equation, "space": self.space}
