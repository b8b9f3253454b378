"""Reading a URDF with Pinocchio: the joint kinds manipctl takes, urdfdom's complaints
captured from file descriptor 2, and the bodies checked for physical possibility."""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile

import numpy as np

from ...errors import InputError

_REVOLUTE = {"JointModelRX": (1, 0, 0), "JointModelRY": (0, 1, 0), "JointModelRZ": (0, 0, 1)}


_CONTINUOUS = {
    "JointModelRUBX": (1, 0, 0),
    "JointModelRUBY": (0, 1, 0),
    "JointModelRUBZ": (0, 0, 1),
}


_AXES = {"x": 0, "y": 1, "z": 2}


UrdfError = InputError  # the project's one bad-input error (manipctl.errors)


def _pin():
    try:
        import pinocchio as pin
    except ImportError:  # pragma: no cover - the extra is installed by make
        raise UrdfError("urdf: needs the 'urdf' extra (pip install manipctl[urdf])") from None
    return pin


@contextlib.contextmanager
def _captured_stderr():
    """Capture what C/C++ code writes to file descriptor 2 (urdfdom's parser prints
    its complaints there); yields a function that returns the captured text."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        text = []
        try:
            yield lambda: "".join(text)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        text.append(tmp.read().decode(errors="replace"))


def _check_bodies(model, names) -> None:
    """Each moving body (fixed joints merged) physically possible: mass >= 0 and its
    rotational inertia about the centre of mass positive semi-definite with the
    triangle inequalities; and not every body massless."""
    masses = []
    for j in range(1, model.njoints):
        inert = model.inertias[j]
        mass = float(inert.mass)
        joint = names[j - 1] if j - 1 < len(names) else str(j)
        if not (math.isfinite(mass) and mass >= 0):
            raise UrdfError(f"urdf: the link moved by joint {joint!r} has mass {mass:g} kg, expected >= 0")
        w = np.linalg.eigvalsh(0.5 * (np.asarray(inert.inertia) + np.asarray(inert.inertia).T))
        tol = 1e-12 * max(1.0, float(np.abs(w).max()))
        if not np.all(np.isfinite(w)) or w[0] < -tol or w[2] > w[0] + w[1] + tol:
            raise UrdfError(
                f"urdf: the link moved by joint {joint!r} has an impossible inertia "
                f"(principal moments {', '.join(f'{v:.3g}' for v in w)} kg m^2: expected >= 0 "
                "and each at most the sum of the other two)"
            )
        masses.append(mass)
    if not any(m > 0 for m in masses):
        raise UrdfError("urdf: every link has mass 0 kg: there is nothing to simulate")

