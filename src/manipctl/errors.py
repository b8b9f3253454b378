"""The one bad-input error of manipctl.

Every check at the edges (constructors, ``simulate``, the scenario and sweep
loaders, the CLI) raises :class:`InputError` with one line that names the field
or argument and says what was expected, e.g. ``"Kp: expected a positive definite
matrix, smallest eigenvalue -1"``. It is a ``ValueError``, so ``except ValueError``
keeps working. The CLI prints it as one line and exits with code 2.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: the message is one line naming the field and what was expected."""


#: the historical names of the same error (scenario files, URDF files)
ScenarioError = InputError
UrdfError = InputError


class LawError(InputError, RuntimeError):
    """A law written by the user (a :class:`manipctl.PythonController`, a ``--law``
    file) raised while it ran: one line naming the law, the exception and the line
    of the user's file; the exception itself is its ``__cause__``. It is an
    ``InputError`` (the CLI prints one line, exit code 2) and a ``RuntimeError``."""


def number(name: str, value, what: str = "a number") -> float:
    """``value`` as a finite float, or an InputError naming ``name`` (a string, None,
    a list, NaN or inf given where a number belongs)."""
    import math

    try:
        if isinstance(value, (str, bytes)) or isinstance(value, bool):
            raise TypeError
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected {what}, got {shown(value)}") from None
    if not math.isfinite(v):
        raise InputError(f"{name}: expected {what}, got {v}")
    return v


def numbers(name: str, value, n: int | None = None, what: str | None = None):
    """``value`` as a 1-D float array (of ``n`` entries if given), finite, or an
    InputError naming ``name``."""
    import numpy as np

    want = what or (f"{n} numbers" if n is not None else "numbers")
    try:
        if isinstance(value, (str, bytes)):
            raise TypeError
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected {want}, got {shown(value)}") from None
    if n is not None and arr.shape != (n,):
        raise InputError(f"{name}: expected {want}, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: expected finite numbers")
    return arr


def shown(value) -> str:
    """``repr(value)``, cut to 40 characters: what an error line shows of a bad value."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."
