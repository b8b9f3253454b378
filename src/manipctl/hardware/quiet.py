"""A quiet process for the loop on an arm (:func:`quiet_loop`).

For the length of the loop, as libfranka's examples and franka_ros keep their
control thread:

- Python's garbage collector is frozen (every object alive moved out of its reach,
  ``gc.freeze``) and off; it is given back, and runs once, after the loop;
- the interpreter's thread switch interval is 0.2 ms instead of 5 ms, so the loop's
  thread gets the interpreter back within 0.2 ms of another thread taking it (the
  progress bar's);
- the loop's thread asks for real-time priority (SCHED_FIFO, priority 80 of 99) and
  one CPU of its own (the last it may run on), where the system allows (a real-time
  kernel, or CAP_SYS_NICE); what it got, or why not, is in the report
  (``info["realtime"]`` of the run), and both are given back after the loop;
- progress is reported from a thread of its own, four times a second, never from
  the loop's thread (which prints and draws nothing).
"""

from __future__ import annotations

import contextlib
import gc
import os
import sys
import threading

#: the loop thread's SCHED_FIFO priority (below the kernel's own threaded interrupts)
PRIORITY = 80
SWITCH_INTERVAL_S = 2e-4
PROGRESS_PERIOD_S = 0.25


class Quiet:
    """What :func:`quiet_loop` got: ``report`` (a dict for ``info["realtime"]``)."""

    def __init__(self):
        self.report: dict = {}


def _realtime(report: dict):
    """Ask for SCHED_FIFO and one CPU for this thread; returns how to give them back."""
    undo = []
    if not hasattr(os, "sched_setscheduler"):  # not Linux
        report["scheduler"] = "default (no sched_setscheduler on this system)"
        return undo
    try:
        before = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(PRIORITY))
        report["scheduler"] = f"SCHED_FIFO {PRIORITY}"
        undo.append(lambda: os.sched_setscheduler(0, before[0], before[1]))
    except OSError as exc:  # no CAP_SYS_NICE, no RT budget
        report["scheduler"] = f"SCHED_OTHER (SCHED_FIFO refused: {exc.strerror or exc})"
    try:
        cpus = os.sched_getaffinity(0)
        if len(cpus) > 1:
            mine = max(cpus)
            os.sched_setaffinity(0, {mine})
            report["cpu"] = mine
            undo.append(lambda: os.sched_setaffinity(0, cpus))
        else:
            report["cpu"] = f"{next(iter(cpus))} (the only one allowed)"
    except OSError as exc:
        report["cpu"] = f"any (affinity refused: {exc.strerror or exc})"
    return undo


@contextlib.contextmanager
def quiet_loop(realtime: bool = True, progress=None, fraction=None):
    """``with quiet_loop(realtime, progress, fraction) as quiet:`` the loop runs in a
    quiet process (module docstring); ``progress(fraction())`` is called from a thread
    of its own every PROGRESS_PERIOD_S, and once at the end."""
    quiet = Quiet()
    stop = threading.Event()
    thread = None
    if progress is not None and fraction is not None:  # before the priority: it must not inherit it

        def report_progress():
            while not stop.wait(PROGRESS_PERIOD_S):
                progress(fraction())

        thread = threading.Thread(target=report_progress, name="manipctl-progress", daemon=True)
        thread.start()
    was_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    interval = sys.getswitchinterval()
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    quiet.report = {"gc": "frozen", "switch_interval_s": SWITCH_INTERVAL_S}
    undo = []
    in_main = threading.current_thread() is threading.main_thread()
    try:
        if realtime:
            undo = _realtime(quiet.report)
        else:
            quiet.report["scheduler"] = "default (not asked)"
        quiet.report["thread"] = "main" if in_main else threading.current_thread().name
        yield quiet
    finally:
        for give_back in reversed(undo):
            with contextlib.suppress(OSError):
                give_back()
        sys.setswitchinterval(interval)
        gc.unfreeze()
        if was_enabled:
            gc.enable()
        stop.set()
        if thread is not None:
            thread.join(timeout=2 * PROGRESS_PERIOD_S)
            progress(fraction())
        gc.collect()
