"""Batch simulation: B independent closed loops, compiled and parallel.

``simulate_batch`` runs B members that share one robot class, one law and one
reference kind (so one set of kernels: the same ones single runs use), each with
its own plant parameters, controller model parameters, gains, reference
parameters and initial state. The members run in a numba ``prange`` loop over
the cached adaptive-step integrator of :mod:`manipctl.simulate.integrators`, each with its
own workspace, so a diverging member stops alone and the others are untouched.

It returns a :class:`BatchResult` of arrays (statuses, recorded states), and
``results()`` turns members into ordinary :class:`~manipctl.simulate.results.SimResult`
objects (the same post-processing as ``simulate``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import prange

from .. import kernel_types as kt
from ..control.base import Controller
from ..errors import InputError
from ..references import Reference
from . import check_run, loop_models, lyapunov_of, output_arrays, record
from . import integrators as ig

#: the modes a batch runs: the error-controlled integrators of ``simulate``
BATCH_MODES = ("adaptive", "stiff", "auto")


@kt.jit(cache=True, inline="always")
def _member(b, plant, PP, ctrl, MP, law, G, ref_fn, RP, n, m, nref, ny, Wv, WJ, K7):
    """Member b's closed loop and workspace: views into the stacked arrays."""
    L = ig.Loop(plant, PP[b], ctrl, MP[b], law, G[b], ref_fn, RP[b], n)
    W = ig.Work(
        Wv[b, 0, :n], Wv[b, 1, :n], Wv[b, 2, : ny - 2 * n], Wv[b, 3, :nref],
        Wv[b, 4, :m], Wv[b, 5, :m], WJ[b], Wv[b, 6, :n], Wv[b, 7, : ny - 2 * n],
        Wv[b, 8, :n], K7[b], Wv[b, 9, :ny], Wv[b, 10, :ny], Wv[b, 11, :],
    )  # fmt: skip
    return L, W


@kt.jit(parallel=True, cache=True)
def _run_batch(plant, PP, ctrl, MP, law, G, ref_fn, RP, n, m, nref, Y0, t_out, rtol, atol, h_max,
               max_steps, bound, T, Y, S, Wv, WJ, K7):  # fmt: skip
    B = Y0.shape[0]
    ny = Y0.shape[1]
    for b in prange(B):
        L, W = _member(b, plant, PP, ctrl, MP, law, G, ref_fn, RP, n, m, nref, ny, Wv, WJ, K7)
        st, count, steps, rej = ig.integrate_adaptive(
            L, W, Y0[b], t_out, rtol, atol, h_max, max_steps, bound, T[b], Y[b]
        )
        S[b, 0] = st
        S[b, 1] = count
        S[b, 2] = steps
        S[b, 3] = rej


@kt.jit(parallel=True, cache=True)
def _run_batch_stiff(plant, PP, ctrl, MP, law, G, ref_fn, RP, n, m, nref, Y0, t_out, rtol, atol,
                     h_max, max_steps, bound, T, Y, S, Wv, WJ, K7, auto, SM, SV):  # fmt: skip
    """The batch by ``ig.integrate_stiff`` (``auto``: from Dormand-Prince, switching),
    each member with its own scratch SM[b], SV[b] (``ig.stiff_scratch``)."""
    B = Y0.shape[0]
    ny = Y0.shape[1]
    for b in prange(B):
        L, W = _member(b, plant, PP, ctrl, MP, law, G, ref_fn, RP, n, m, nref, ny, Wv, WJ, K7)
        st, count, steps, rej = ig.integrate_stiff(
            L, W, Y0[b], t_out, rtol, atol, h_max, max_steps, bound, T[b], Y[b], auto, SM[b], SV[b]
        )
        S[b, 0] = st
        S[b, 1] = count
        S[b, 2] = steps
        S[b, 3] = rej


@kt.jit(parallel=True, cache=True)
def _outputs_batch(plant, PP, ctrl, MP, law, G, ref_fn, RP, n, m, nref, lyap, TR, T, Y, C,
                   Wv, WJ, K7, U, X, DX, REF, DZ, V):  # fmt: skip
    """The output pass of ``simulate.record`` (ig.evaluate_outputs) for every member
    at once, in parallel: the same numbers, member by member."""
    ny = Y.shape[2]
    for b in prange(Y.shape[0]):
        L, W = _member(b, plant, PP, ctrl, MP, law, G, ref_fn, RP, n, m, nref, ny, Wv, WJ, K7)
        ig.evaluate_outputs(L, W, lyap, TR[b], T[b], Y[b], C[b], U[b], X[b], DX[b], REF[b],
                            DZ[b], V[b])  # fmt: skip


@dataclass
class BatchResult:
    """B runs: ``status`` (B,) names, ``count`` (B,) valid samples, ``t`` (B, N + 1)
    and ``y`` (B, N + 1, 2 n + nz) recorded states (rows past ``count`` unused),
    and what ``results()`` needs to build SimResults."""

    status: list
    count: np.ndarray
    n_steps: np.ndarray
    t: np.ndarray
    y: np.ndarray
    plants: list
    controllers: list
    references: list
    info: dict
    #: (B, 5) the stiff modes' counters per member (see ``simulate``'s info), or None
    stiff_counts: np.ndarray | None = None

    def __len__(self):
        return len(self.status)

    def final_state(self) -> np.ndarray:
        """(B, 2 n + nz): the last recorded state of each member."""
        return self.y[np.arange(len(self)), self.count - 1]

    def result(self, b: int):
        """Member b as a SimResult (the reference, u, the measurement, dz and V
        recomputed from its recorded states, as ``simulate`` does)."""
        c = int(self.count[b])
        info = self._info(b)
        return record(self.plants[b], self.controllers[b], self.references[b], self.t[b, :c].copy(),
                      self.y[b, :c].copy(), self.status[b], info, f"member {b}", self.info["bound"])  # fmt: skip

    def _info(self, b: int) -> dict:
        """Member b's info: the batch's, with its own step count (and stiff counters)."""
        info = dict(self.info, member=b, n_steps=int(self.n_steps[b]))
        if self.stiff_counts is not None:
            c = self.stiff_counts[b]
            info.update(stiff_steps=int(c[0]), jacobians=int(c[1]), switches_to_stiff=int(c[2]),
                        switches_to_explicit=int(c[3]), rodas5p_steps=int(c[4]))  # fmt: skip
        return info

    def results(self) -> list:
        """Every member as a SimResult, the output pass run for all of them at once
        (in parallel; the same numbers as ``result(b)`` one by one)."""
        B = len(self)
        infos = [self._info(b) for b in range(B)]
        ctrls = self.controllers
        vs = [lyapunov_of(p, c, i) for p, c, i in zip(self.plants, ctrls, infos, strict=True)]
        kinds = {(h, id(c.lyapunov_kernel), t.shape) for (h, _, t), c in zip(vs, ctrls, strict=True)}
        if len(kinds) != 1:  # members whose V differs in kind: one by one
            return [self.result(b) for b in range(B)]
        p0, c0 = self.plants[0], self.controllers[0]
        n, m, nref, ny = p0.n, p0.m, 3 * c0.reference_size(), self.y.shape[2]
        N = self.t.shape[1]
        arrays = output_arrays(p0, c0, N, (B,))
        Wv = np.zeros((B, 12, max(ny, nref, m, n, c0.work_size, 1)))
        Wv[:, 11, :] = np.nan  # the law's scratch starts as NaN, as in record
        plant_model, ctrl_model = loop_models(p0, c0)
        _outputs_batch(
            plant_model, _stack("plant params", [p.params for p in self.plants]),
            ctrl_model,
            _stack("model params", [c.model.params for c in self.controllers]),
            kt.pointer(c0.law_kernel, kt.LAW_SIG), _stack("gains", [c.gains for c in self.controllers]),
            kt.pointer(self.references[0].kernel, kt.REFERENCE_SIG),
            _stack("reference params", [r.params for r in self.references]),
            n, m, nref, vs[0][1], _stack("truth", [t for _, _, t in vs]), self.t, self.y,
            self.count.astype(np.int64), Wv, np.zeros((B, m, n)), np.zeros((B, 7, ny)), *arrays,
        )  # fmt: skip
        out = []
        for b in range(B):
            c = int(self.count[b])
            mine = (vs[b][0], *(a[b, :c].copy() for a in arrays))
            out.append(record(self.plants[b], self.controllers[b], self.references[b],
                              self.t[b, :c].copy(), self.y[b, :c].copy(), self.status[b], infos[b],
                              f"member {b}", self.info["bound"], outputs=mine))  # fmt: skip
        return out


def _stack(name, arrays):
    sizes = {a.shape for a in arrays}
    if len(sizes) != 1:
        raise InputError(f"{name}: every member needs the same size, got {sorted(sizes)}")
    return np.ascontiguousarray(np.stack(arrays))


def simulate_batch(
    plants,
    controllers,
    references,
    *,
    q0,
    dq0=None,
    t_final: float,
    mode: str = "adaptive",
    rtol: float = 1e-10,
    atol: float = 1e-10,
    dt_out: float = 0.01,
    h_max: float | None = None,
    max_steps: int = 20_000_000,
    bound: float = 1e6,
) -> BatchResult:
    """Simulate B closed loops in parallel with an error-controlled integrator:
    ``mode`` "adaptive" (Dormand-Prince 5(4), as ``simulate``'s default), "stiff" or
    "auto" (the Rosenbrock methods, alone or switched to from Dormand-Prince, as in
    ``simulate``; each member switches on its own).

    Members run independently: one diverging member ends with its own status and
    does not change the others' results.

    Parameters
    ----------
    plants, controllers, references : a list of B each, or one object shared by all
        They must share their kernels (one robot class, one law, one reference kind).
    q0, dq0 : (B, n) rad, rad/s
        dq0 defaults to zero.
    t_final, mode, rtol, atol, dt_out, h_max, max_steps, bound
        As in ``simulate`` (``mode``: one of BATCH_MODES).

    Returns
    -------
    BatchResult
    """
    if mode not in BATCH_MODES:
        raise InputError(f"mode: a batch runs one of {', '.join(BATCH_MODES)}, got {mode!r} "
                         "(a fixed-step or digital run goes through simulate, one by one)")  # fmt: skip
    q0 = np.atleast_2d(np.asarray(q0, dtype=float))
    B = q0.shape[0]

    def as_list(name, v, cls):
        out = list(v) if isinstance(v, (list, tuple)) else [v] * B
        if len(out) != B:
            raise InputError(f"{name}: expected {B} members (one per row of q0), got {len(out)}")
        for o in out:
            if not isinstance(o, cls):
                raise InputError(f"{name}: expected {cls.__name__} objects, got {type(o).__name__}")
        return out

    plants = as_list("plants", plants, object)
    ctrls = as_list("controllers", controllers, Controller)
    if not all(c.batchable for c in ctrls):
        raise InputError(
            "controllers: a law in Python (or one with a V in Python) runs one run at a time "
            "(simulate); PythonController(compile=True) without lyapunov can join a batch"
        )
    refs = as_list("references", references, Reference)
    for b in range(B):  # what simulate checks, for every member
        checked = check_run(plants[b], ctrls[b], refs[b], t_final=t_final, dt_out=dt_out, rtol=rtol,
                            atol=atol, h_max=h_max, max_steps=max_steps, bound=bound)  # fmt: skip
    t_final, dt_out, rtol, atol, h_max, bound = (checked[k] for k in
                                                 ("t_final", "dt_out", "rtol", "atol", "h_max", "bound"))  # fmt: skip
    n = plants[0].n
    dq0 = np.zeros_like(q0) if dq0 is None else np.atleast_2d(np.asarray(dq0, dtype=float))
    if q0.shape != (B, n) or dq0.shape != (B, n):
        raise InputError(
            f"q0: expected shape ({B}, {n}) (and dq0 the same), got {q0.shape}, {dq0.shape}"
        )
    for name, objs, key in (
        ("plants", plants, lambda p: p.kernels),
        ("controllers", [c.model for c in ctrls], lambda p: p.kernels),
        ("controllers", ctrls, lambda c: (c.law_kernel,)),
        ("references", refs, lambda r: (r.kernel,)),
    ):
        first = key(objs[0])
        if any(key(o) != first for o in objs):
            raise InputError(
                f"{name}: every member must share the same kernels (robot class, law, reference kind)"
            )
    ny_all = 2 * n + int(np.size(ctrls[0].z0))
    t_grid = ig.output_grid(t_final, dt_out, B * (ny_all + 1))  # T (B, N) and Y (B, N, ny)
    n_out = t_grid.size - 1
    c0 = ctrls[0]
    m = plants[0].m if c0.needs_measurement else 0
    nref = 3 * c0.reference_size()
    Z0 = _stack("controllers z0", [np.asarray(c.initial_state(q0[b], dq0[b]), float)
                                   for b, c in enumerate(ctrls)])  # fmt: skip
    Y0 = np.ascontiguousarray(np.concatenate([q0, dq0, Z0], axis=1))
    ny = Y0.shape[1]
    if not np.all(np.isfinite(Y0)):
        raise InputError("q0: expected finite initial states")
    width = max(ny, nref, m, n, c0.work_size, 1)
    Wv = np.zeros((B, 12, width))
    Wv[:, 11, :] = np.nan  # the law's scratch (row 11) starts as NaN, as in simulate
    WJ = np.zeros((B, m, n))
    K7 = np.zeros((B, 7, ny))
    T = np.zeros((B, n_out + 2))
    Y = np.zeros((B, n_out + 2, ny))
    S = np.zeros((B, 4), dtype=np.int64)
    plant_model, ctrl_model = loop_models(plants[0], c0)
    args = (
        plant_model, _stack("plant params", [p.params for p in plants]),
        ctrl_model, _stack("model params", [c.model.params for c in ctrls]),
        kt.pointer(c0.law_kernel, kt.LAW_SIG), _stack("gains", [c.gains for c in ctrls]),
        kt.pointer(refs[0].kernel, kt.REFERENCE_SIG), _stack("reference params", [r.params for r in refs]),
        n, m, nref, Y0, t_grid, float(rtol), float(atol),
        float(math.inf if h_max is None else h_max), int(max_steps), float(bound),
        T, Y, S, Wv, WJ, K7,
    )  # fmt: skip
    info = {"mode": mode, "t_final": t_final, "dt_out": dt_out, "rtol": rtol, "atol": atol,
            "bound": bound, "batch": B}  # fmt: skip
    counts = None
    if mode == "adaptive":
        _run_batch(*args)
    else:  # each member's own stiff scratch (its J and factors), as simulate's
        nj = ig.jacobian_columns(n, ny)
        Sm, Sv = ig.stiff_scratch(ny, nj)
        SM = np.repeat(Sm[None], B, axis=0)  # copies (writable, also for B = 1)
        SV = np.repeat(Sv[None], B, axis=0)
        _run_batch_stiff(*args, mode == "auto", SM, SV)
        counts = SV[:, ig.STIFF_COUNTS, [0, 1, 2, 3, ig.STIFF_RODAS]].astype(int)
        info["jacobian_columns"] = nj
    status = [ig.STATUS[int(s)] for s in S[:, 0]]
    return BatchResult(status, S[:, 1].copy(), S[:, 2].copy(), T, Y, plants, ctrls, refs, info, counts)
