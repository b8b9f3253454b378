"""Running a law on a torque-controlled arm at 1 kHz, safely (issue 27).

- :mod:`.arm`: the :class:`Arm` protocol, :class:`FrankaArm` (pylibfranka, the
  ``hardware`` extra) and :class:`SimulatedArm` (MuJoCo in-process, paced to the
  wall clock);
- :mod:`.loop`: :func:`run_on_arm`, the law through the step API with the vendor's
  gravity convention, saturation, the torque-rate limit, the watched joint limits,
  the ramp to zero on any fault, and the deadline statistics;
- :mod:`.cycle`: one period of that loop as one compiled call (the record, the
  observer, the watched limits, the law, the safety layer);
- :mod:`.quiet`: the loop's quiet process (the collector frozen, real-time priority,
  one CPU, no deep idle, progress from another thread);
- :mod:`.safety`: the stop signals, and the safety layer's rules in Python;
- :mod:`.observer`: the momentum observer (external-torque estimate, collision
  detection), in Python;
- :mod:`.franka_sim`: franka-sim in a virtual environment of its own, on loopback
  (what the tests drive, and a way to try a run before touching an arm).
"""

from .arm import FRANKA_DTAU_MAX, Arm, ArmState, FrankaArm, SimulatedArm
from .loop import STATUSES, deadline_statistics, run_on_arm
from .observer import MomentumObserver

__all__ = [
    "Arm",
    "ArmState",
    "FrankaArm",
    "SimulatedArm",
    "MomentumObserver",
    "run_on_arm",
    "deadline_statistics",
    "STATUSES",
    "FRANKA_DTAU_MAX",
]
