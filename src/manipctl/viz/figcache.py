"""Figures are a pure function of a run: a fingerprint of the run and of the
plotting code, kept beside the figures (``figures.json``), lets ``reproduce`` keep
a scenario's figures when nothing they are drawn from changed. This module does
not import matplotlib, so that check costs no plotting import."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from importlib import metadata
from pathlib import Path

import numpy as np

#: the stamp beside a scenario's figures: their fingerprint and file names
FIGURES_STAMP = "figures.json"
PLOTS = Path(__file__).with_name("plots.py")
ANIMATE = Path(__file__).with_name("animate.py")  # the chapter experiments' animations


@functools.lru_cache(maxsize=1)
def _code_stamp() -> bytes:
    """The plotting code and matplotlib's version (read once per process: asking
    importlib.metadata costs tens of milliseconds a call)."""
    return PLOTS.read_bytes() + ANIMATE.read_bytes() + metadata.version("matplotlib").encode()


def digest(res, plant, figures: str) -> str:
    """The fingerprint of everything a scenario's figures are drawn from: every
    array and entry of the result, the arm, the figure tag, the plotting code
    (``plots.py``, ``animate.py``) and matplotlib's version."""
    h = hashlib.sha256(_code_stamp())
    h.update(f"|{figures}|{plant!r}".encode())

    def add(value):
        if isinstance(value, np.ndarray):
            h.update(f"{value.dtype}{value.shape}".encode())
            h.update(np.ascontiguousarray(value).tobytes())
        elif isinstance(value, dict):
            for k in sorted(value):
                h.update(str(k).encode())
                add(value[k])
        else:
            h.update(json.dumps(value, sort_keys=True, default=repr).encode())

    for f in dataclasses.fields(res):
        if f.name == "plant":  # the arm is in the digest above (its repr)
            continue
        h.update(f.name.encode())
        add(getattr(res, f.name))
    return h.hexdigest()


def cached_figures(directory, key: str) -> dict[str, Path] | None:
    """name -> path of the figures in ``directory`` if they were drawn from a run
    with fingerprint ``key`` and are all there; else None."""
    d = Path(directory)
    try:
        old = json.loads((d / FIGURES_STAMP).read_text())
        if old.get("digest") == key and all((d / f).is_file() for f in old["figures"].values()):
            return {k: d / f for k, f in old["figures"].items()}
    except (OSError, ValueError, KeyError, AttributeError, TypeError):
        pass
    return None


def stamp_figures(directory, key: str, figures: dict) -> None:
    """Record (atomically) that ``figures`` (name -> path) were drawn for ``key``."""
    from ..io.writers import write_json

    write_json(Path(directory) / FIGURES_STAMP,
               {"digest": key, "figures": {k: Path(p).name for k, p in figures.items()}})
