"""After the integration: the output pass (u, x, dx, the reference, dz and V at each
recorded sample, in two halves or alongside the run on a second core), the V of a
law against its plant, and the :class:`SimResult` with its message and metrics."""

from __future__ import annotations

import concurrent.futures as cf
import os
import threading

import numpy as np

from .. import kernel_types as kt
from . import integrators as ig
from .results import SimResult, compute_metrics
from .setup import loop_pieces


def lyapunov_of(plant, controller, info: dict):
    """(whether V is evaluated, its kernel pointer, the plant's true parameters):
    V needs the law's kernel and the plant's parameters in the law's
    parameterization (else ``info`` says why it is not evaluated)."""
    has_V = controller.lyapunov_kernel is not None
    truth = controller.lyapunov_truth(plant) if has_V else np.zeros(0)
    if truth is None:  # the plant's parameters are not in the controller's parameterization
        has_V = False
        info["lyapunov"] = "not evaluated: the plant's true parameters do not match the law's"
        truth = np.zeros(0)
    lyap = kt.pointer(controller.lyapunov_kernel if has_V else ig.no_lyapunov, kt.LYAPUNOV_SIG)
    return has_V, lyap, np.ascontiguousarray(truth, dtype=float)


def output_arrays(plant, controller, count: int, batch: tuple = ()) -> tuple:
    """The arrays the output pass fills (``batch`` prepends member axes): U (n),
    X and DX (m), the reference (3 k), dz (nz) and V, ``count`` samples each."""
    e = np.empty
    lead = (*batch, count)
    k3 = 3 * controller.reference_size()
    return (e((*lead, plant.n)), e((*lead, plant.m)), e((*lead, plant.m)), e((*lead, k3)),
            e((*lead, controller.nz)), e(lead))  # fmt: skip


#: the fewest samples whose output pass runs in two halves at once, or alongside the
#: integration (below, one thread: handing work to another costs about 0.05 ms)
SPLIT_OUTPUTS = 200


#: the fewest samples the output pass alongside an integration takes in one call
#: while the run goes (a call from Python costs some 70 us; 128 samples of the
#: two-link arm's pass some 55)
OUTPUT_CHUNK = 128


#: (pid, the one worker thread of the output pass), made on first use in each process
#: (a forked child inherits the pool but not its thread)
_OUTPUT_POOL: list = []


def _pool():
    """This process's one worker thread (a ThreadPoolExecutor)."""
    if not _OUTPUT_POOL or _OUTPUT_POOL[0][0] != os.getpid():
        _OUTPUT_POOL[:] = [(os.getpid(), cf.ThreadPoolExecutor(1, thread_name_prefix="manipctl-outputs"))]
    return _OUTPUT_POOL[0][1]


def _split_outputs(outputs_of, count: int, start: int = 0) -> None:
    """``outputs_of(a, b)`` over samples [start, count): on two cores, the second half
    on a worker thread while this one computes the first (the pass releases the GIL;
    each sample depends on its own state alone, so the numbers are those of one pass)."""
    half = (start + count) // 2
    if count - start < SPLIT_OUTPUTS or _cores() < 2:
        outputs_of(start, count)
        return
    second = _pool().submit(outputs_of, half, count)
    try:
        outputs_of(start, half)
    finally:
        second.result()


class _OutputPass:
    """The output pass of :func:`record` made alongside the integration: this thread
    integrates (the integrator releases the GIL) while the worker thread computes
    the outputs of the samples written so far, some ``OUTPUT_CHUNK`` or more at a
    time (``integrators.ready_samples``: every integrator writes a sample's row,
    then its time); once the run ends, the two share what is left. Each sample's
    outputs come from its own state alone, so the numbers are those of the pass
    after the run; it only overlaps the two. The worker is one per process: where
    several threads simulate at once, a follower that starts after its run has
    ended finds nothing left (this thread took it) and returns."""

    def __init__(self, plant, controller, reference, T, Y, info):
        self.plant, self.controller, self.reference, self.T, self.Y = plant, controller, reference, T, Y
        self.has_V, self.lyap, self.truth = lyapunov_of(plant, controller, info)
        self.arrays = output_arrays(plant, controller, T.shape[0])
        self.done = 0  # samples [0, done) claimed by one thread or the other
        self._lock = threading.Condition()
        self._limit = None  # once the run ended: how far the follower may still claim
        self._started = self._exited = self._busy = False
        self._ended = threading.Event()
        self._error: BaseException | None = None  # what stopped the follower, if anything

    def _pieces(self):
        """A loop and a workspace of the pass's own (the kernels keep their scratch there)."""
        c = self.controller
        ws = ig.workspace(self.plant.n, self.plant.m, 3 * c.reference_size(), self.Y.shape[1], c.work_size)
        return loop_pieces(self.plant, c, self.reference), ws

    def _compute(self, a, b, pieces=None):
        L, W = pieces or self._pieces()
        ig.evaluate_outputs(L, W, self.lyap, self.truth, self.T[a:b], self.Y[a:b], b - a,
                            *(x[a:b] for x in self.arrays))  # fmt: skip

    def _follow(self):
        """The worker's part: chunks of the samples written, while the run goes, then
        up to the limit this thread set when it ended."""
        pieces = None
        with self._lock:
            self._started = True
        try:
            while True:
                with self._lock:
                    ready = ig.ready_samples(self.T, self.done)
                    if self._limit is not None:
                        ready = min(ready, self._limit)
                    take = ready - self.done >= (1 if self._limit is not None else OUTPUT_CHUNK)
                    if take:
                        a, b = self.done, ready
                        self.done, self._busy = ready, True
                    elif self._limit is not None:
                        return
                if not take:
                    self._ended.wait(2e-4)
                    continue
                pieces = pieces or self._pieces()
                self._compute(a, b, pieces)
                with self._lock:
                    self._busy = False
                    self._lock.notify_all()
        except BaseException as e:  # handed to the calling thread (alongside)
            self._error = e
        finally:
            with self._lock:
                self._exited = True
                self._busy = False
                self._lock.notify_all()

    def alongside(self, fn, args):
        """``fn(*args)`` on this thread, the worker computing outputs meanwhile."""
        _pool().submit(self._follow)  # it returns at once if this thread took everything
        try:
            result = fn(*args)
        finally:
            with self._lock:  # what is left: half to the follower if it runs, else all here
                end = ig.ready_samples(self.T, self.done)
                start = self.done
                mid = (start + end) // 2 if self._started and not self._exited and \
                    end - start >= SPLIT_OUTPUTS else start  # fmt: skip
                self._limit = mid
                if mid == start:
                    self.done = end
            self._ended.set()
            if end > mid:
                self._compute(mid, end)
            with self._lock:  # the follower's last chunk, if it has one
                while self._started and not self._exited and (self.done < mid or self._busy):
                    self._lock.wait()
                self.done = end
        if self._error is not None:  # an error in the pass (none by design) is the run's
            raise self._error
        return result

    def outputs(self, count: int) -> tuple:
        """(has_V, U, X, DX, REF, DZ, V) of samples [0, count), as :func:`record` takes
        them: those not computed alongside a run (all of them, for :func:`record`'s
        own pass) now, in two halves at once (:func:`_split_outputs`)."""
        if self.done < count:
            _split_outputs(self._compute, count, self.done)
            self.done = count
        return (self.has_V, *(x[:count] for x in self.arrays))


def _cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def record(
    plant, controller, reference, T, Y, status_name, info, name, bound, U_applied=None,
    extra=None, outputs=None,
) -> SimResult:  # fmt: skip
    """The SimResult of recorded states: one compiled pass recomputes the reference,
    the true measurement, u, dz and V (with the true ``plant``) at every sample.
    ``U_applied`` replaces u where the applied torque differs (a sensor).
    ``outputs``: (has_V, U, X, DX, REF, DZ, V) already computed by that pass (a
    batch runs it for all its members at once)."""
    n = plant.n
    k = controller.reference_size()
    count = T.shape[0]
    if outputs is None:  # the pass after the run: nothing of it made alongside
        outputs = _OutputPass(plant, controller, reference, T, Y, info).outputs(count)
    has_V, *arrays = outputs
    U, X, DX, REF, DZ, V = arrays
    if not has_V:
        V = None
    if U_applied is not None:
        U = U_applied
    message = _message(status_name, T, info, bound)
    res = SimResult(
        t=T,
        q=Y[:, :n],
        dq=Y[:, n : 2 * n],
        u=U,
        x=X,
        dx=DX,
        pos_d=REF[:, :k],
        vel_d=REF[:, k : 2 * k],
        acc_d=REF[:, 2 * k :],
        space=controller.space,
        states=controller.split_state(Y[:, 2 * n :]),
        dz=DZ,
        V=V,
        status=status_name,
        message=message,
        info=info,
        name=name,
        extra=extra or {},
        plant=plant,
    )
    res.extra.update(controller.records(res, plant))
    res.extra.update(plant.records(res))
    res.metrics = compute_metrics(res)
    res.metrics.update(controller.metrics(res, plant))
    if V is not None:
        res.metrics["lyapunov_valid"] = controller.lyapunov_valid(plant)
    return res


def _message(status: str, T: np.ndarray, info: dict, bound: float) -> str:
    t_last = float(T[-1])
    if status == "ok":
        return f"completed {info['t_final']:g} s"
    if status == "diverged":
        return (
            f"diverged at t = {t_last:.6g} s: the state stopped being finite or exceeded "
            f"|y| <= {bound:g}; the trajectory up to that time is kept"
        )
    if status == "singular":
        return (
            f"stopped at t = {t_last:.6g} s: the estimated Jacobian became singular "
            "(a pivot of its solve fell below 1e-9 of its largest entry); the trajectory "
            "up to that time is kept"
        )
    if status == "max_steps":
        return (
            f"stopped at t = {t_last:.6g} s after {info.get('n_steps', 0)} accepted steps: the "
            "step budget (max_steps) ran out; the loop is very stiff or diverging"
        )
    return (
        f"stopped at t = {t_last:.6g} s: the adaptive step fell below machine precision or "
        "the closed loop's derivative stopped being finite; the solution is blowing up or "
        "the loop is singular"
    )
