"""Declared kernels, compiled on first use (:func:`kernel`, :func:`jit`), into numba's
on-disk cache stamped with the hash of manipctl's sources (issue 42: an edited
helper in another file compiles again); a second process that compiles half a cold
run; and the one notice a run gives when it compiles."""

from __future__ import annotations

import functools
import hashlib
import os
import subprocess
import sys
import threading
import warnings
from contextlib import contextmanager
from pathlib import Path

from numba import njit, types
from numba.core import event
from numba.core.compiler_lock import global_compiler_lock
from numba.core.errors import NumbaExperimentalFeatureWarning
from numba.core.registry import CPUDispatcher

from .slots import ALL_SLOTS, slots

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
PACKAGE_ROOT = Path(__file__).resolve().parent.parent  # manipctl/, above this package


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

    from ..errors import InputError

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
