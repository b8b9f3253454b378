"""The safety layer's rules for the torque sent to an arm, and the stop signals.

In a run on an arm nothing reaches the arm except through the safety step of the
loop's compiled cycle (:mod:`~manipctl.hardware.cycle`, as libfranka's rate limiter
and its reflex on a NaN command, and franka_ros's ``saturateTorqueRate``).
:class:`SafetyLayer` states the same rules in Python, for use outside the loop (the
tests replay runs through it and find the same torques to the last bit):

- :meth:`SafetyLayer.law` takes the torque a law asks for. A target that is not
  finite everywhere is refused: the last good torque is held (it is returned
  unchanged) and the caller is told why, so it can end the run in the ramp. A finite
  one is saturated to +-tau_max and rate-limited to dtau per period.
- :meth:`SafetyLayer.ramp` moves the torque towards the holding torque at the rate
  limit (zero beyond gravity); a holding torque that is not finite (a model's g at a
  non-finite q) is replaced by zero.

Whatever the caller does, the torque it gets back is finite, within the limits, and
within dtau of the one before: ``sent`` never holds anything else.

:class:`StopSignals` turns SIGINT (Ctrl-C) and SIGTERM into a request the loop reads
once a period (``requested``), so that a signal ends the run in the same ramp and a
saved run (status ``interrupted``) instead of an exception or a killed process. A
second signal during the ramp is counted and changes nothing: the ramp is never cut
short. It takes the signals only in the main thread (where Python runs handlers) and
gives the previous handlers back on exit.
"""

from __future__ import annotations

import signal
import threading

import numpy as np

#: the signals that stop a run on an arm in its ramp (a lab's Ctrl-C, a supervisor's TERM)
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def holding_torque(arm, model, q) -> np.ndarray:
    """What is sent to hold the arm at q with nothing beyond gravity: zero where the
    arm adds its gravity itself, else the model's g(q) (as a brake or a holding
    controller would), within the torque limits."""
    if arm.adds_gravity:
        return np.zeros(arm.n)
    return np.clip(model.gravity(q), -arm.tau_max, arm.tau_max)


def limited(target, previous, tau_max, dtau) -> np.ndarray:
    """``target`` saturated to +-tau_max, then within +-dtau of ``previous`` (the
    torque-rate limit over one period)."""
    return np.clip(np.clip(target, -tau_max, tau_max), previous - dtau, previous + dtau)


def first_nonfinite(v) -> int | None:
    """The index of the first entry of ``v`` that is not finite, else None."""
    bad = np.flatnonzero(~np.isfinite(v))
    return int(bad[0]) if bad.size else None


class SafetyLayer:
    """The torque sent to ``arm`` (module docstring).

    Parameters
    ----------
    arm : the Arm: its ``tau_max`` (n,) N m, ``dtau_max`` N m/s, ``rate_hz``, ``n``.
    start : (n,) N m, the torque taken to have held the arm before the first period
        (the rate limit starts from it); it must be finite.
    """

    def __init__(self, arm, start):
        self.tau_max = np.asarray(arm.tau_max, dtype=float)
        self.dtau = float(arm.dtau_max) / float(arm.rate_hz)
        start = np.asarray(start, dtype=float)
        if first_nonfinite(start) is not None:
            raise ValueError(f"the holding torque at the start is not finite: {start}")
        #: (n,) N m, the last torque sent (always finite, within the limits)
        self.sent = start.copy()

    def law(self, target) -> str | None:
        """Take the law's torque ``target`` (n,) N m (what is sent, gravity already
        taken out): None and ``sent`` updated, or why it was refused (a non-finite
        entry) with ``sent`` held at its last good value."""
        j = first_nonfinite(target)
        if j is not None:
            return f"u[{j}] = {float(np.asarray(target)[j])!r}"
        self.sent = limited(target, self.sent, self.tau_max, self.dtau)
        return None

    def ramp(self, hold) -> bool:
        """One period of the ramp towards ``hold`` (n,) N m (zero where that is not
        finite); True once ``sent`` has reached it."""
        hold = np.asarray(hold, dtype=float)
        if first_nonfinite(hold) is not None:
            hold = np.zeros_like(self.sent)
        self.sent = limited(hold, self.sent, self.tau_max, self.dtau)
        return bool(np.array_equal(self.sent, np.clip(hold, -self.tau_max, self.tau_max)))


class StopSignals:
    """``with StopSignals() as stop:`` SIGINT and SIGTERM set ``stop.requested`` (the
    first signal's name, e.g. "SIGINT") instead of raising or killing (module
    docstring); ``count`` is how many came. Outside the main thread it takes none."""

    def __init__(self):
        self.requested: str | None = None
        self.count = 0
        self._previous: dict = {}

    def _handle(self, signum, frame):  # noqa: ARG002 - the handler's signature
        self.count += 1
        if self.requested is None:
            self.requested = signal.Signals(signum).name

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in STOP_SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()
        return False

    @property
    def exit_code(self) -> int:
        """128 + the signal's number (130 for SIGINT, 143 for SIGTERM), as a shell
        reports a process ended by it; 0 when none came."""
        return 128 + int(signal.Signals[self.requested]) if self.requested else 0
