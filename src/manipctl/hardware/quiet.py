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
- the CPUs are kept out of their deep idle states (``/dev/cpu_dma_latency`` held at
  0 us, the kernel's PM QoS request that real-time setups make), where the system
  allows: a CPU that halts while the loop waits for the next state (a sleep, or
  libfranka's blocking read) wakes with cold caches, and on a virtual machine its
  host may have given it away. On a 2-core VM against franka-sim the compute of a
  cycle was a median 13-21 us with deep idle states allowed, 9-10 us without. This
  holds for the whole machine while the loop runs, and is given back after;
- progress is reported from a thread of its own, four times a second, never from
  the loop's thread (which prints and draws nothing).
"""

from __future__ import annotations

import contextlib
import gc
import os
import struct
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


#: the kernel's PM QoS device: while a process holds it open with a value written,
#: no CPU enters an idle state whose exit latency exceeds it (us)
DMA_LATENCY = "/dev/cpu_dma_latency"


def _no_deep_idle(report: dict):
    """Hold DMA_LATENCY at 0 us; returns how to give it back (closing it)."""
    f = None
    try:
        f = open(DMA_LATENCY, "wb", buffering=0)  # noqa: SIM115 - held open for the loop
        f.write(struct.pack("i", 0))
    except OSError as exc:
        if f is not None:
            f.close()
        report["idle"] = f"deep idle states allowed ({DMA_LATENCY}: {exc.strerror or exc})"
        return []
    report["idle"] = f"deep idle states off while the loop runs ({DMA_LATENCY} = 0 us)"
    return [f.close]


@contextlib.contextmanager
def quiet_loop(realtime: bool = True, progress=None, fraction=None, hold_idle: bool = True):
    """``with quiet_loop(realtime, progress, fraction) as quiet:`` the loop runs in a
    quiet process (module docstring); ``progress(fraction())`` is called from a thread
    of its own every PROGRESS_PERIOD_S, and once at the end. ``hold_idle``: keep the
    CPUs out of deep idle (with ``realtime``), for a loop that blocks between periods
    (libfranka's read); a loop that spins to its deadlines keeps its own CPU awake,
    and the hold would only keep the others polling (on a 2-core VM that cost the
    MuJoCo backend 2-6 missed cycles in 10 s, against none without it)."""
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
    was_frozen = gc.get_freeze_count() > 0  # a caller's own freeze is left as it was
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
            if hold_idle:
                undo += _no_deep_idle(quiet.report)
            else:
                quiet.report["idle"] = "deep idle states left as they are (the loop spins to its deadlines)"
        else:
            quiet.report["scheduler"] = "default (not asked)"
        quiet.report["thread"] = "main" if in_main else threading.current_thread().name
        yield quiet
    finally:
        for give_back in reversed(undo):
            with contextlib.suppress(OSError):
                give_back()
        sys.setswitchinterval(interval)
        if not was_frozen:
            gc.unfreeze()
        if was_enabled:
            gc.enable()
        stop.set()
        if thread is not None:
            thread.join(timeout=2 * PROGRESS_PERIOD_S)
            progress(fraction())
        gc.collect()
