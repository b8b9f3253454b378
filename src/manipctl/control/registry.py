"""The laws a scenario file can name: one registry, filled by the laws themselves.

Each law class declares beside itself how it is written in a ``[controller]``
table, with the :func:`law` decorator::

    @law("pd-gravity", required=("Kp", "Kv"))
    class PDGravity(Controller): ...

The scenario schema (:mod:`manipctl.scenarios.schema`) builds its controller
tables from this registry, and the loader calls ``cls(model, **args, **fixed)``,
so a law added in one new file (its class and its decorator) loads from TOML and
shows in ``manipctl schema scenario`` and the format's reference page, with no
other file edited. Third-party packages register theirs through the entry point
group ``manipctl.laws``: each entry point names a module or a class, and loading
it runs the decorators (``[project.entry-points."manipctl.laws"]`` in their
pyproject, e.g. ``my-law = "mypkg.laws"``). The entry points are loaded when a
scenario names a law that is not shipped, and for the whole list (the schema,
``manipctl list --laws``), never for a run of a shipped law.

The keys a law takes are names of the shared vocabulary of gains (``Kp``, ``Kv``,
``L``, ``projection``, ...: :data:`manipctl.scenarios.schema.GAINS`, whose types
and meanings the schema holds), or keys the law declares itself in ``keys``:
``{"gamma": ("positive", "the adaptation rate (1/s)")}``, a kind of
:data:`KEY_KINDS` and a meaning. Optional keys the file leaves out are not passed,
so the constructor's defaults hold; the schema shows a default taken from the
constructor's signature where it is a plain number, string or flag.

This module holds plain data (no pydantic, nothing compiled), so that the laws
layer stays below the files layer.
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from ..errors import InputError

__all__ = ["KEY_KINDS", "ENTRY_POINTS", "LawFile", "law", "laws", "find", "law_file", "unregister", "version"]

#: the entry point group of third-party laws
ENTRY_POINTS = "manipctl.laws"

#: kinds of a key a law declares itself (how the file writes it -> what the law gets):
#: number, positive (> 0), gain (a number, a diagonal or a matrix: an array),
#: vector (an array), flag (true/false), count (an int >= 1), text (a string)
KEY_KINDS = ("number", "positive", "gain", "vector", "flag", "count", "text")

#: the modules whose classes register the shipped laws, in the chapter's order
_BUILTIN = tuple(
    f"manipctl.control.{m}"
    for m in ("joint_space", "task_space", "adaptive", "composite", "approx_jacobian",
              "adaptive_jacobian", "visual", "pose")
)  # fmt: skip


@dataclass(frozen=True)
class LawFile:
    """How one law is written in a scenario's ``[controller]`` table.

    name : the ``law = "..."`` tag.
    cls : the law's class, called as ``cls(model, **args, **fixed)``.
    required, optional : the keys the table must give, and may give.
    fixed : constructor arguments this name fixes (one class under two names).
    sizes : key -> ``"joint"`` or ``"task"``: a gain sized by that space (n or m)
        instead of the law's own space (e.g. a task-space law's joint damping Kv).
    keys : the law's own keys: name -> (kind of :data:`KEY_KINDS`, meaning).
    """

    name: str
    cls: type
    required: tuple = ()
    optional: tuple = ()
    fixed: Mapping = field(default_factory=dict)
    sizes: Mapping = field(default_factory=dict)
    keys: Mapping = field(default_factory=dict)

    def __post_init__(self):
        where = f"law {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"{where}: the name must be a non-empty string")
        for k, spec in self.keys.items():
            if not (isinstance(spec, tuple) and len(spec) == 2 and spec[0] in KEY_KINDS):
                raise ValueError(
                    f"{where}: key {k!r} must be declared as (kind, meaning) with kind "
                    f"one of {', '.join(KEY_KINDS)}, got {spec!r}"
                )
        for k, space in self.sizes.items():
            if space not in ("joint", "task"):
                raise ValueError(f"{where}: sizes[{k!r}] must be 'joint' or 'task', got {space!r}")
        both = set(self.required) & set(self.optional)
        if both:
            raise ValueError(f"{where}: keys both required and optional: {sorted(both)}")
        unused = set(self.keys) - set(self.required) - set(self.optional)
        if unused:
            raise ValueError(f"{where}: keys declared but neither required nor optional: {sorted(unused)}")
        if "law" in (*self.required, *self.optional):
            raise ValueError(f"{where}: 'law' is the table's tag, not a key of the law")
        object.__setattr__(self, "fixed", MappingProxyType(dict(self.fixed)))
        object.__setattr__(self, "sizes", MappingProxyType(dict(self.sizes)))
        object.__setattr__(self, "keys", MappingProxyType(dict(self.keys)))

    @property
    def space(self) -> str:
        """The law's space ("joint" or "task"): what its reference and Kp are sized by."""
        return self.cls.space

    def size_space(self, key: str) -> str:
        """The space that sizes the gain ``key``."""
        return self.sizes.get(key, self.space)


_REGISTRY: dict[str, LawFile] = {}
_STATE = {"version": 0, "loaded": False}
_LOCK = threading.RLock()


def law(name: str, required=(), optional=(), fixed=None, sizes=None, keys=None):
    """Class decorator: register the class as the law ``name`` of the scenario files
    (the fields are those of :class:`LawFile`). Stack it to register one class under
    several names. The class gains ``law_files``, its entries."""

    def register(cls):
        entry = LawFile(name, cls, tuple(required), tuple(optional), fixed or {},
                        sizes or {}, keys or {})  # fmt: skip
        old = _REGISTRY.get(name)
        if old is not None and old.cls is not cls and _qualname(old.cls) != _qualname(cls):
            raise ValueError(
                f"law {name!r}: already registered by {_qualname(old.cls)}, not {_qualname(cls)}"
            )
        _REGISTRY[name] = entry
        cls.law_files = (*cls.__dict__.get("law_files", ()), entry)
        _STATE["version"] += 1
        return cls

    return register


def unregister(name: str) -> LawFile:
    """Remove the law ``name`` from the registry (a plugin reloaded, a test's law);
    returns its entry. KeyError if there is none."""
    entry = _REGISTRY.pop(name)
    entry.cls.law_files = tuple(e for e in entry.cls.__dict__.get("law_files", ()) if e is not entry)
    _STATE["version"] += 1
    return entry


def _qualname(cls) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def _load(plugins: bool) -> None:
    """Import the shipped laws (once), and with ``plugins`` the entry points of
    ``manipctl.laws`` (once: scanning the installed distributions takes ~50 ms, so a
    run of a shipped law never does it)."""
    if _STATE["loaded"] and (not plugins or _STATE.get("plugins")):
        return
    with _LOCK:  # threads that load scenarios at once see the registry whole
        if not _STATE["loaded"]:
            for mod in _BUILTIN:
                importlib.import_module(mod)
            _STATE["loaded"] = True
        if not plugins or _STATE.get("plugins"):
            return
        from importlib.metadata import entry_points

        for ep in entry_points(group=ENTRY_POINTS):
            try:
                ep.load()
            except (Exception, SystemExit) as exc:  # a broken plugin: one line naming it
                dist = getattr(ep.dist, "name", None) or "?"
                what = (f"called sys.exit({exc.code!r})" if isinstance(exc, SystemExit)
                        else f"{type(exc).__name__}: {exc}")  # fmt: skip
                raise InputError(
                    f"entry point {ENTRY_POINTS}:{ep.name} ({ep.value}, from {dist}) failed "
                    f"to load: {what}"
                ) from None
        _STATE["plugins"] = True


def laws(plugins: bool = True) -> dict[str, LawFile]:
    """Every registered law: name -> :class:`LawFile`, the shipped ones first (in the
    chapter's order of their modules, then as each module registers them), then those
    of entry points and of code that registered since. ``plugins=False`` does not load
    the entry points (those loaded already are listed)."""
    _load(plugins)
    rank = {m: i for i, m in enumerate(_BUILTIN)}
    order = sorted(_REGISTRY.values(), key=lambda e: rank.get(e.cls.__module__, len(rank)))
    return {e.name: e for e in order}


def find(name) -> LawFile | None:
    """The law ``name``: a shipped or registered one, else one of the entry points
    (loaded only then); None if there is none (or ``name`` is not a string)."""
    if not isinstance(name, str):
        return None
    _load(False)
    if name not in _REGISTRY:
        _load(True)
    return _REGISTRY.get(name)


def law_file(name: str) -> LawFile:
    """The registered law ``name``, or an InputError naming the known ones."""
    found = find(name)
    if found is None:
        raise InputError(f"controller.law: expected one of {', '.join(laws())}, got {name!r}")
    return found


def version() -> int:
    """A number that changes whenever a law is registered (caches key on it)."""
    _load(False)
    return _STATE["version"]
