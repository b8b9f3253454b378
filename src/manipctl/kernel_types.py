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
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import subprocess
import sys
import threading
import warnings
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from numba import njit, types
from numba.core import event
from numba.core.compiler_lock import global_compiler_lock
from numba.core.errors import NumbaExperimentalFeatureWarning
from numba.core.registry import CPUDispatcher
from numba.core.types.function_type import WrapperAddressProtocol
from numba.experimental.function_type import _get_wrapper_address
from numba.extending import typeof_impl

# First-class function types are marked experimental in numba, but they are the
# mechanism that lets one cached integrator call any kernel; silence the notice.
warnings.filterwarnings("ignore", category=NumbaExperimentalFeatureWarning)


# --- numba's first target refresh without scipy.linalg ------------------------------
class _BindCythonBlas:
    """A one-shot import hook: when ``scipy.linalg`` is imported after
    :func:`_preload_cython_blas`, bind the preloaded ``cython_blas`` to it as the
    import system would have."""

    def find_spec(self, name, path=None, target=None):
        if name != "scipy.linalg":
            return None
        import importlib.machinery

        sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is not None and spec.loader is not None:
            exec_module = spec.loader.exec_module

            def exec_then_bind(module):
                exec_module(module)
                module.cython_blas = sys.modules["scipy.linalg.cython_blas"]

            spec.loader.exec_module = exec_then_bind
        return spec


_BLAS_ONCE = threading.Lock()


def _preload_cython_blas() -> None:
    """Load ``scipy.linalg.cython_blas`` (8 ms) without the package ``scipy.linalg``
    (0.5 s here: it pulls in SciPy's array-API layer). numba's first target refresh,
    when it loads a cached kernel or compiles one, imports numba.np.arraymath, which
    checks for BLAS by importing ``scipy.linalg.cython_blas``; that import, and the
    BLAS calls of compiled code, need only the extension module itself. A later
    ``import scipy.linalg`` loads the package as usual (with this same module)."""
    with _BLAS_ONCE:
        if "scipy.linalg" in sys.modules or "scipy.linalg.cython_blas" in sys.modules:
            return
        try:
            import glob
            import importlib.machinery
            import importlib.util

            import scipy

            name = "scipy.linalg.cython_blas"
            found = glob.glob(os.path.join(scipy.__path__[0], "linalg", "cython_blas.*"))
            files = [f for f in found if f.endswith(tuple(importlib.machinery.EXTENSION_SUFFIXES))]
            loader = importlib.machinery.ExtensionFileLoader(name, files[0])
            spec = importlib.util.spec_from_file_location(name, files[0], loader=loader)
            module = importlib.util.module_from_spec(spec)
            loader.exec_module(module)
        except Exception:  # noqa: BLE001 (any layout but SciPy's usual: numba imports it)
            return
        sys.modules[name] = module
        sys.meta_path.insert(0, _BindCythonBlas())


# --- a cache that cannot go stale (issue 42) ------------------------------------------
#: the package's own folder: every kernel's cache entry is stamped with its sources
PACKAGE_ROOT = Path(__file__).resolve().parent


#: manipctl's folders that hold no compiled code and nothing a kernel reads (the
#: command line): an edit there compiles nothing again (tests/test_cache_stamp.py checks it)
UNSTAMPED = ("cli",)


@functools.cache
def sources_hash(root: str) -> str:
    """sha256 of every ``*.py`` file under the folder ``root`` (relative paths and
    contents, in sorted order; in manipctl's own, not those in :data:`UNSTAMPED`): what
    a kernel compiled from there may depend on."""
    h = hashlib.sha256()
    base = Path(root)
    skip = UNSTAMPED if base == PACKAGE_ROOT else ()
    for path in sorted(base.rglob("*.py")):
        rel = path.relative_to(base).parts
        if "__pycache__" in path.parts or rel[0] in skip:
            continue
        h.update(path.relative_to(base).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def _package_of(py_file: str) -> str | None:
    """The top package folder that holds ``py_file`` (walking up while a folder has an
    ``__init__.py``), or None for a lone script."""
    folder = Path(py_file).resolve().parent
    top = None
    while (folder / "__init__.py").is_file():
        top = folder
        folder = folder.parent
    return None if top is None else str(top)


def dependency_stamp(py_file: str) -> tuple:
    """What a compiled kernel's freshness depends on beyond its own file (numba checks
    only that): the sources of manipctl and of the kernel's own top package (a user's
    law package that calls its own helpers or manipctl's). A change to any of them
    makes every cached kernel that depends on them compile again."""
    roots = {str(PACKAGE_ROOT)}
    own = _package_of(py_file)
    if own is not None:
        roots.add(own)
    return tuple(sources_hash(r) for r in sorted(roots))


def _stamped(base):
    """numba's cache locator ``base`` with :func:`dependency_stamp` in its source stamp."""

    class Stamped(base):
        def get_source_stamp(self):
            return (super().get_source_stamp(), dependency_stamp(self._py_file))

    Stamped.__name__ = Stamped.__qualname__ = f"Stamped{base.__name__}"
    return Stamped


def _stamped_cache_class():
    """numba's FunctionCache whose locators stamp each entry with its dependencies'
    sources (:func:`dependency_stamp`): an entry written before a helper in another
    file changed no longer matches and is compiled again (numba #1833, #8851)."""
    from numba.core import caching

    class StampedImpl(caching.CompileResultCacheImpl):
        _locator_classes = [*(_stamped(c) for c in (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator,
                                                    caching.UserWideCacheLocator)),
                            caching.IPythonCacheLocator, caching.ZipCacheLocator]  # fmt: skip

    class StampedFunctionCache(caching.FunctionCache):
        _impl_class = StampedImpl

    return StampedFunctionCache


def cache_location() -> str:
    """Where numba keeps manipctl's compiled kernels, in one line (``manipctl warmup``)."""
    from numba.core import config

    where = (f"NUMBA_CACHE_DIR ({config.CACHE_DIR})" if config.CACHE_DIR
             else f"the __pycache__ folders beside the package's modules ({PACKAGE_ROOT})")  # fmt: skip
    return (f"numba's cache is in {where}, each entry stamped with the hash of manipctl's sources "
            f"({sources_hash(str(PACKAGE_ROOT))[:12]}): an edit or an upgrade compiles again what it touched")


_STAMPED_CACHE: list = []


def _enable_stamped_caching(disp) -> None:
    """``disp.enable_caching()`` with the stamped cache (NUMBA_CACHE_LOCATOR_CLASSES,
    where a user sets it, still chooses the locators: numba reads it first)."""
    if not _STAMPED_CACHE:
        _STAMPED_CACHE.append(_stamped_cache_class())
    disp._cache = _STAMPED_CACHE[0](disp.py_func)


# --- declared kernels, compiled on first use ---------------------------------------
class LazyCacheDispatcher(CPUDispatcher):
    """numba's dispatcher with ``cache=True`` taking effect at the first compilation:
    numba opens (and creates) its cache folder when a function is decorated, so
    ``import manipctl`` would write into an empty cache without compiling anything."""

    def open_cache(self):
        """Turn on the ``cache=True`` of the decoration (once; numba creates its
        cache folder here)."""
        _preload_cython_blas()
        if self.__dict__.get("_cache_later"):
            with global_compiler_lock:
                if self.__dict__.get("_cache_later"):
                    try:
                        _enable_stamped_caching(self)
                    except RuntimeError as exc:  # numba found no writable cache folder
                        if "no locator available" not in str(exc):
                            raise
                        _writable_cache_instead()
                        _enable_stamped_caching(self)
                    self._cache_later = False

    def compile(self, sig):
        self.open_cache()
        return super().compile(sig)


def _writable_cache_instead() -> None:
    """Where numba has no writable cache folder (a read-only install: the package's
    __pycache__, NUMBA_CACHE_DIR and HOME all read-only, as in a locked-down
    container), cache in a new temporary folder for this process, saying so in one
    line; where none can be made either, one InputError naming NUMBA_CACHE_DIR."""
    import tempfile

    from numba.core import config

    from .errors import InputError

    try:
        folder = tempfile.mkdtemp(prefix="manipctl-numba-cache-")
    except OSError as exc:
        raise InputError(f"NUMBA_CACHE_DIR: expected a writable folder for numba's compiled kernels "
                         f"(the package, HOME and the temporary folder are read-only: "
                         f"{exc.strerror or exc})") from None  # fmt: skip
    previous = config.CACHE_DIR
    config.CACHE_DIR = folder
    named = f"NUMBA_CACHE_DIR={previous}, " if previous else ""
    print(f"manipctl: numba's cache folders are not writable ({named}the package's __pycache__, "
          f"HOME): compiled kernels go to {folder} for this process "
          "only; set NUMBA_CACHE_DIR to a writable folder to keep them", file=sys.stderr, flush=True)  # fmt: skip


def _dispatcher(fn, cls, options: dict):
    """``njit(**options)(fn)`` as a ``cls`` (a LazyCacheDispatcher) whose ``cache``
    option waits for the first compilation."""
    options = dict(options)
    cache = bool(options.pop("cache", False))
    disp = njit(**options)(fn)
    disp.__class__ = cls
    disp._cache_later = cache
    return disp


def jit(**options):
    """``@njit(**options)`` whose ``cache=True`` opens numba's on-disk cache at the
    first compilation, not at import (every compiled function of the package)."""
    return lambda fn: _dispatcher(fn, LazyCacheDispatcher, options)


class DeclaredKernel(LazyCacheDispatcher):
    """A numba dispatcher whose one signature is declared at decoration and compiled
    the first time it is needed: called from Python, typed by a caller being
    compiled, or asked for its address (:func:`pointer`). It then behaves exactly as
    ``@njit(SIG)``: that signature only (a literal or an int argument is converted to
    it, never a specialization of its own), loaded from numba's on-disk cache when
    it is there."""

    def ensure_compiled(self, args=None):
        """Compile (or load from the cache) the declared signature; returns self. A
        helper declared without one (``kernel(None)``) takes ``args``, its first
        caller's argument types with literals widened."""
        if not self._can_compile:
            return self
        with global_compiler_lock:  # threads: one compiles, the others then find it done
            if self._can_compile:
                sig = self.declared_signature
                if sig is None:
                    if args is None:
                        return self  # typed by its first caller
                    sig = tuple(types.unliteral(a) for a in args)
                self.compile(sig)
                self.disable_compile()
        return self

    def get_call_template(self, args, kws):  # a compiled caller types a call to this
        if self._can_compile and self.declared_signature is None:
            args = self._compiler.fold_argument_types(args, kws)[1]
            kws = {}
        self.ensure_compiled(args)
        return super().get_call_template(args, kws)

    def get_compile_result(self, sig):  # a function pointer's address
        self.ensure_compiled()
        return super().get_compile_result(sig)

    def _compile_for_args(self, *args, **kws):  # the first call from Python
        if self.declared_signature is None:  # a helper called from Python first
            with global_compiler_lock:
                if not self._can_compile:
                    return self  # another thread compiled it meanwhile
                entry = super()._compile_for_args(*args, **kws)
                self.disable_compile()
            return entry
        self.ensure_compiled()
        # numba calls what this returns; compilation is now off, so calling the
        # dispatcher again runs the declared signature (or raises numba's TypeError)
        return self


#: every declared kernel, in the order of its module's import (``compile_all``)
DECLARED: list = []


def kernel(sig, uses=None, **options):
    """``@kernel(SIG, cache=True, ...)``: ``@njit(SIG, **options)`` compiled on first use.

    ``sig`` is a numba signature (e.g. :data:`LAW_SIG`); ``options`` are numba's jit
    options. The kernel compiles its one declared signature when it is first needed
    and never another, so a flag passed as a literal ``True`` converts to the
    declared ``boolean`` instead of compiling a copy of the function.

    ``uses``: for a law or a Lyapunov function, the model kernels it calls (names of
    ``MODEL_KERNELS``, with those of every helper it calls): a run compiles those and
    fills the other slots of the model tuple with :func:`unused_kernel` stand-ins.
    Undeclared (``None``): every slot.

    ``sig=None`` declares a compiled helper (called only from other kernels) whose
    one signature is its first caller's argument types, literals widened: a flag
    passed as ``True`` by one caller and ``False`` by another is one compilation with
    a runtime branch, not two copies."""

    if sig is None:  # never a function pointer: no C entry point to build
        options = {"no_cfunc_wrapper": True, **options}

    def wrap(fn):
        disp = _dispatcher(fn, DeclaredKernel, options)
        disp.declared_signature = sig
        disp.model_slots = ALL_SLOTS if uses is None else slots(*uses)
        if sig is not None:
            DECLARED.append(disp)
        return disp

    return wrap


def compile_all(progress=None) -> int:
    """Compile (or load from the cache) every declared kernel of the imported modules;
    returns how many. ``progress(i, total, name)`` is called as they are done. On two
    cores the robots' kernels and the laws' and loops' compile in two processes
    (:func:`prepare`)."""
    todo = list(DECLARED)
    robots = [d for d in todo if ".robots." in (d.py_func.__module__ or "")]
    rest = [d for d in todo if d not in robots]
    if progress is None:
        prepare(robots, rest)
    else:  # in slices, so the bar moves (each slice on two cores where it pays)
        done = 0
        for a in range(0, max(len(robots), len(rest)), 8):
            part = robots[a : a + 8], rest[a : a + 8]
            progress(done, len(todo), _name(part[0][0] if part[0] else part[1][0]) or "")
            prepare(*part)
            done += len(part[0]) + len(part[1])
        progress(done, len(todo), "")
    for disp in todo:
        disp.ensure_compiled()  # anything prepare could not name
    return len(todo)


# --- two processes compile a cold run ----------------------------------------------
#: helper processes at once (``MANIPCTL_COMPILE_JOBS`` sets the total, this process
#: included; 1 turns the helper off)
_HELPERS = threading.BoundedSemaphore(
    max(1, int(os.environ.get("MANIPCTL_COMPILE_JOBS", os.cpu_count() or 1)) - 1)
)
#: a helper pays for its own start (about a second): fewer kernels are compiled here
HELPER_MIN_KERNELS = 4


def _name(disp) -> str | None:
    """"module:qualname" of a module-level kernel (what a helper process can import)."""
    f = disp.py_func
    module = sys.modules.get(f.__module__ or "")
    if module is None or getattr(module, f.__qualname__, None) is not disp:
        return None
    return f"{f.__module__}:{f.__qualname__}"


def _from_cache(disp) -> bool:
    """Load the declared signature from numba's on-disk cache only (never compile)."""
    if not disp._can_compile:
        return True  # done: no lock (another thread may hold it for a compilation)
    with global_compiler_lock:
        if not disp._can_compile:
            return True
        disp.open_cache()
        cres = disp._cache.load_overload(disp.declared_signature, disp.targetctx)
        if cres is None:
            return False
        disp.targetctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])
        disp.add_overload(cres)
        disp.disable_compile()
        return True


def prepare(mine, theirs=()) -> None:
    """Compile (or load from the cache) the declared kernels a run needs, before it
    needs them: ``mine`` here, ``theirs`` in a helper process where four or more
    kernels in all are not in numba's cache and a core is free. The helper
    (``manipctl.compile_worker``) compiles ``theirs`` in order; this process, once
    ``mine`` are done, takes ``theirs`` from the end, loading from the cache what the
    helper has finished, so the two meet in the middle. Give the groups kernels that
    share no compiled helpers (the robot's kernels in one, the law's and the loop's in
    the other), or both would compile them. Without a helper (one core,
    ``MANIPCTL_COMPILE_JOBS=1``, another helper running) this process compiles all."""

    def declared(ks):
        return [k for k in dict.fromkeys(ks)
                if isinstance(k, DeclaredKernel) and k.declared_signature is not None]  # fmt: skip

    mine = [k for k in declared(mine) if not _from_cache(k)]
    theirs = [k for k in declared(theirs) if k not in mine and not _from_cache(k)]
    names = [_name(k) for k in theirs]
    helper = None
    if theirs and len(mine) + len(theirs) >= HELPER_MIN_KERNELS and all(names) \
            and _HELPERS.acquire(blocking=False):  # fmt: skip
        try:
            helper = subprocess.Popen(
                [sys.executable, "-m", "manipctl.compile_worker", *names],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                env={**os.environ, "MANIPCTL_QUIET_COMPILE": "1"},
            )  # fmt: skip
        except OSError:
            _HELPERS.release()
            helper = None
    try:
        for k in [*mine, *reversed(theirs)]:
            if not _from_cache(k):  # the helper may have compiled it meanwhile
                k.ensure_compiled()
    finally:
        if helper is not None:
            try:  # what it has left is in the cache now: it ends by itself, or is at
                helper.wait(timeout=2)  # most one kernel into work done here too
            except subprocess.TimeoutExpired:
                helper.terminate()
                try:
                    helper.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    helper.kill()
                    helper.wait()
            finally:
                _HELPERS.release()


# --- saying so when a run compiles --------------------------------------------------
_local = threading.local()
_noticed: set = set()
_notice_lock = threading.Lock()


@contextmanager
def first_use(what: str):
    """Inside, the first kernel that numba actually compiles (not loaded from its
    cache) prints one line on stderr naming ``what`` (e.g. "Slotine-Li"), once per
    process and ``what``. ``MANIPCTL_QUIET_COMPILE=1`` silences it."""
    previous = getattr(_local, "what", None)
    _local.what = what
    try:
        yield
    finally:
        _local.what = previous


class _CompileListener(event.Listener):
    def on_start(self, ev):
        if os.environ.get("MANIPCTL_QUIET_COMPILE"):
            return
        if type(ev.data["dispatcher"]).__name__ == "ObjModeLiftedWith":
            # a cached kernel's object-mode block (the Python-law callback), lifted again
            # at its first call in a process (numba cannot cache it; about 0.1 s)
            return
        what = getattr(_local, "what", None)
        module = getattr(ev.data["dispatcher"].py_func, "__module__", None) or ""
        if what is None and not module.startswith("manipctl"):
            return  # someone else's function, compiled outside a manipctl run
        with _notice_lock:
            if what in _noticed:
                return
            _noticed.add(what)
        kernels = f"the {what} kernels for their first run" if what else "kernels on first use"
        print(
            f"manipctl: compiling {kernels} (once per install: numba caches them on disk; "
            "`manipctl warmup --all` compiles everything ahead)...",
            file=sys.stderr,
            flush=True,
        )

    def on_end(self, ev):
        pass


event.register("numba:compile", _CompileListener())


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
INVERSE_DYNAMICS = 14
#: the model kernels' names in slot order (a robot module names its kernels
#: PREFIX + name: see ``model_kernels``)
MODEL_KERNELS = (
    "inertia", "coriolis", "damping", "gravity", "fkine", "jacobian", "regressor",
    "kinematic_regressor", "gravity_regressor", "kinematic_regressor_dot",
    "forward_dynamics", "bias", "regressor_products", "estimated_jacobian",
    "inverse_dynamics",
)  # fmt: skip
assert all(globals()[name.upper()] == slot for slot, name in enumerate(MODEL_KERNELS))


def model_kernels(namespace: dict, prefix: str, count: int = len(MODEL_KERNELS)) -> tuple:
    """A robot's kernel tuple in slot order: ``namespace[prefix + name]`` for the
    first ``count`` names of MODEL_KERNELS (e.g. ``model_kernels(globals(), "chain_")``)."""
    return tuple(namespace[prefix + name] for name in MODEL_KERNELS[:count])

#: every slot of the model tuple
ALL_SLOTS = frozenset(range(len(MODEL_KERNELS)))


def slots(*names: str) -> frozenset:
    """The slots of the model kernels named (names of ``MODEL_KERNELS``)."""
    return frozenset(MODEL_KERNELS.index(name) for name in names)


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
