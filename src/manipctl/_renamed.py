"""Module paths that have moved (issue 42): importing one by its old path warns once
and gives the module at its new path, for one release, without a file left at the
old path (:data:`MOVED`; a moved package's submodules follow it)."""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

#: old dotted path -> new one
MOVED = {
    "manipctl.readers": "manipctl.io.readers",
    "manipctl.writers": "manipctl.io.writers",
    "manipctl.filemodel": "manipctl.io.filemodel",
    "manipctl.fileformat": "manipctl.io.filemodel",
    "manipctl.formats": "manipctl.schemas",
    "manipctl.control.layout": "manipctl.layout",
    "manipctl.plots": "manipctl.viz.plots",
    "manipctl.animate": "manipctl.viz.animate",
    "manipctl.figcache": "manipctl.viz.figcache",
    "manipctl.report": "manipctl.viz.report",
    "manipctl.pose_references": "manipctl.references.pose",
    "manipctl.batch": "manipctl.simulate.batch",
    "manipctl.realtime": "manipctl.simulate.realtime",
    "manipctl.mujoco_plant": "manipctl.simulate.mujoco_plant",
    "manipctl.stability": "manipctl.simulate.stability",
    "manipctl.step_stability": "manipctl.simulate.step_stability",
    "manipctl.results": "manipctl.simulate.results",
    "manipctl.sensors": "manipctl.simulate.sensors",
    "manipctl.integrators": "manipctl.simulate.integrators",
    "manipctl.claims": "manipctl.scenarios.claims",
    "manipctl.runner": "manipctl.scenarios.runner",
    "manipctl.comparison": "manipctl.scenarios.comparison",
}


def new_path(name: str) -> str | None:
    """Where the module ``name`` lives now, or None where it has not moved."""
    for old in sorted(MOVED, key=len, reverse=True):
        if name == old or name.startswith(old + "."):
            return MOVED[old] + name[len(old) :]
    return None


class _Forward(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds an old path and loads it as the module at its new path, with a
    DeprecationWarning. It is the first finder: after ``import manipctl.integrators``
    the path finder would otherwise find ``manipctl.integrators.loop`` again through
    the package's ``__path__``, a second copy of the module."""

    def find_spec(self, name, path=None, target=None):
        new = new_path(name) if name.startswith("manipctl.") else None
        return None if new is None else importlib.util.spec_from_loader(name, self)

    def create_module(self, spec):
        new = new_path(spec.name)
        warnings.warn(f"{spec.name} is now {new} (the old path will be removed in a later release)",
                      DeprecationWarning, stacklevel=2)  # fmt: skip
        module = importlib.import_module(new)
        spec.loader_state = module.__spec__  # the import system sets __spec__ to this alias's; put it back
        return module

    def exec_module(self, module):
        module.__spec__ = module.__spec__.loader_state


def install() -> None:
    """Put the forwarding finder first on ``sys.meta_path`` (once); it answers None at
    once for every name that has not moved."""
    if not any(isinstance(f, _Forward) for f in sys.meta_path):
        sys.meta_path.insert(0, _Forward())


install()  # on import: ``import manipctl`` imports this first
