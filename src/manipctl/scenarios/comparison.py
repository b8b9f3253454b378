"""Several controllers on one task, side by side (``manipctl compare``).

The first scenario sets the task: the plant, the reference, the initial state and
the simulation settings. Every other scenario brings its controller (built on its
own model, so a wrong model stays wrong) and runs on that task; a plain-Python law
(:class:`manipctl.PythonController`, or any Controller) joins the same way. A
scenario whose own plant, reference and initial state are the task's has its claims
evaluated on its run; for the others the claims column says "other task".

The table (per controller): RMS and max tracking error over each window (for a pose
task the frame's position error in mm and orientation error in degrees), peak abs(u)
over joints and time, RMS torque ``sqrt(mean_t |u|^2)``, control energy
``integral |u|^2 dt`` (trapezoid over the samples), and the claims held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import metrics
from ..control import Controller
from ..errors import InputError, numbers

__all__ = ["Comparison", "compare", "load_law"]

#: the metrics (manipctl.metrics) of the table, after the error windows, and their heads
TABLE_METRICS = ("peak_abs_u", "rms_u", "energy")
_HEADS = {"peak_abs_u": "peak abs(u)", "rms_u": "RMS torque", "energy": "energy"}


@dataclass
class Comparison:
    """``rows``: one dict per controller (label, law, task, the numbers, claims);
    ``results``: label -> SimResult; ``windows``: the error windows (s)."""

    task: str
    windows: list
    rows: list = field(default_factory=list)
    results: dict = field(default_factory=dict)

    def table(self) -> tuple[list[str], list[list[str]]]:
        """The header and rows of the table, as text."""
        head = ["controller", "law"]
        pose = self.pose
        for a, b in self.windows:
            what = " (mm, deg)" if pose else ""
            head += [f"RMS error{what} [{a:g}, {b:g}] s", f"max error{what} [{a:g}, {b:g}] s"]
        head += [f"{_HEADS[k]} ({metrics.unit(k)})" for k in TABLE_METRICS] + ["claims"]
        out = []
        for r in self.rows:
            line = [r["label"], r["law"]]
            for w in r["windows"]:
                if pose:
                    line += [f"{w['rms_mm']:.3g}, {w['rms_deg']:.3g}", f"{w['max_mm']:.3g}, {w['max_deg']:.3g}"]
                else:
                    line += [f"{w['rms']:.3g}", f"{w['max']:.3g}"]
            line += [f"{r[k]:.4g}" for k in TABLE_METRICS] + [r["claims_text"]]
            out.append(line)
        return head, out

    @property
    def pose(self) -> bool:
        """A pose task: every run has the frame's pose error (the table gives mm and degrees)."""
        return bool(self.rows) and all("rms_mm" in w for r in self.rows for w in r["windows"])

    def markdown(self) -> str:
        head, rows = self.table()
        unit = next(iter(self.results.values())).metrics.get("error_unit", "")
        what = ("the norms of the frame's position error (mm) and orientation error (deg)" if self.pose
                else f"the norm of the tracking error ({unit})")  # fmt: skip
        lines = [
            f"# Comparison on the task of {self.task}",
            "",
            f"Errors are {what}; every controller ran on the "
            f"plant, reference and initial state of {self.task}.",
            "",
            "| " + " | ".join(head) + " |",
            "|" + "---|" * len(head),
        ]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        lines += ["", "![tracking error](errors.png)", "", "![torques](torques.png)", ""]
        return "\n".join(lines)

    def save(self, directory) -> Path:
        """report.md, comparison.json, errors.png and torques.png in ``directory``, and
        every run in ``directory/runs/LABEL`` (:meth:`SimResult.load` reads it back)."""
        from ..io.writers import output_folder, write_atomic, write_json

        d = output_folder(directory)
        for r in self.rows:
            r["run"] = f"runs/{_folder(r['label'])}"
            self.results[r["label"]].save(d / r["run"])
        write_atomic(d / "report.md", self.markdown())
        write_json(d / "comparison.json",
                   {"task": self.task, "windows": self.windows,
                    "rows": [{k: v for k, v in r.items() if k != "claims_text"} for r in self.rows]})  # fmt: skip
        self._figures(d)
        return d

    def _figures(self, d: Path) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        if self.pose:  # the position (mm) and orientation (deg) errors, one panel each
            fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
            for label, res in self.results.items():
                mm, deg = metrics.pose_error_norms(res.extra["pose_error"])
                axes[0].semilogy(res.t, np.maximum(mm, 1e-16), lw=1, label=label)
                axes[1].semilogy(res.t, np.maximum(deg, 1e-16), lw=1)
            axes[0].set_ylabel("|position error| (mm)")
            axes[1].set_ylabel("orientation error (deg)")
            axes[1].set_xlabel("t (s)")
            axes[0].legend(fontsize=8)
        else:
            fig, ax = plt.subplots(figsize=(8, 3.5))
            for label, res in self.results.items():
                en = np.linalg.norm(res.error, axis=1)
                ax.semilogy(res.t, np.maximum(en, 1e-16), lw=1, label=label)
            ax.set_xlabel("t (s)")
            ax.set_ylabel(f"|error| ({next(iter(self.results.values())).metrics.get('error_unit', '')})")
            ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(d / "errors.png", dpi=90)
        plt.close(fig)
        n = next(iter(self.results.values())).u.shape[1]
        fig, axes = plt.subplots(n, 1, figsize=(8, 1.8 * n), sharex=True, squeeze=False)
        for label, res in self.results.items():
            for j in range(n):
                axes[j, 0].plot(res.t, res.u[:, j], lw=0.8, label=label)
        for j in range(n):
            axes[j, 0].set_ylabel(f"u{j + 1} (N m)")
        axes[0, 0].legend(fontsize=8)
        axes[-1, 0].set_xlabel("t (s)")
        fig.tight_layout()
        fig.savefig(d / "torques.png", dpi=90)
        plt.close(fig)


def _folder(label: str) -> str:
    """A label as a folder name (letters, digits, - _ . kept)."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in label).strip("._") or "run"


def row_numbers(res, windows) -> dict:
    """The table's numbers for one run (see the module docstring)."""
    en = np.linalg.norm(res.error, axis=1)
    pose = res.extra.get("pose_error")  # a pose law's run: the frame's errors in mm and degrees too
    norms = {} if pose is None else dict(zip(("mm", "deg"), metrics.pose_error_norms(pose), strict=True))
    out = []
    for a, b in windows:
        sel = metrics.window_mask(res.t, (a, b))
        if not np.any(sel):
            w = {"window": [a, b], "rms": math.nan, "max": math.nan}
            w.update({f"{s}_{u}": math.nan for u in norms for s in ("rms", "max")})
            out.append(w)
            continue
        w = {"window": [a, b], "rms": float(np.sqrt(np.mean(en[sel] ** 2))), "max": float(en[sel].max())}
        for u, v in norms.items():
            w[f"rms_{u}"], w[f"max_{u}"] = float(np.sqrt(np.mean(v[sel] ** 2))), float(v[sel].max())
        out.append(w)
    once = metrics.Measured(res)
    return {"windows": out, **{k: metrics.value(k, once) for k in TABLE_METRICS}}


def _same_task(a, b) -> bool:
    def same(x, y):
        return np.array_equal(np.asarray(x), np.asarray(y))

    return (type(a.plant) is type(b.plant) and same(a.plant.params, b.plant.params)
            and same(a.reference.params, b.reference.params) and a.reference.space == b.reference.space
            and same(a.q0, b.q0) and same(a.dq0, b.dq0) and a.sensor is None and b.sensor is None)  # fmt: skip


def load_law(spec: str, model) -> tuple[str, Controller]:
    """``FILE.py:NAME``: NAME in that file is a Controller, or a function of the
    task's model that returns one (e.g. a :class:`manipctl.PythonController`)."""
    path, sep, name = spec.rpartition(":")
    if not sep or not path.endswith(".py") or not name.isidentifier():
        raise InputError(f"--law: expected FILE.py:NAME, got {spec!r}")
    p = Path(path)
    if not p.is_file():
        raise InputError(f"--law: no such file {path!r}")
    from ..io.readers import describe, import_file, line_in

    module = import_file(p, "--law")
    obj = getattr(module, name, None)
    if obj is None:
        raise InputError(f"--law: {path} defines no {name!r}")
    ctrl = obj
    if not isinstance(obj, Controller) and callable(obj):
        try:
            ctrl = obj(model)
        except InputError as exc:
            raise InputError(f"--law: {name} in {path}: {exc}") from None
        except Exception as exc:  # noqa: BLE001 (the user's code: one line, with its line)
            raise InputError(f"--law: {name} in {p}:{line_in(exc, p)} raised {describe(exc)} "
                             "when given the task's model") from None  # fmt: skip
    if not isinstance(ctrl, Controller):
        raise InputError(f"--law: {name} in {path} is not a Controller or a function returning one")
    return f"{name} ({p.name})", ctrl


def _law_pairs(laws) -> list:
    """``laws`` as a list of (label, Controller), or the one line saying what was
    given instead (a bare Controller, a string, a flat pair)."""
    form = "a list of (label, Controller) pairs, e.g. laws=[('mine', PythonController(...))]"
    if isinstance(laws, str | Controller) or not hasattr(laws, "__iter__"):
        raise InputError(f"laws: expected {form}, got {type(laws).__name__}")
    laws = list(laws)
    if len(laws) == 2 and isinstance(laws[0], str) and isinstance(laws[1], Controller):
        raise InputError(f"laws: expected {form}, got one flat pair: write [({laws[0]!r}, ...)]")
    for i, pair in enumerate(laws):
        if isinstance(pair, Controller):
            raise InputError(f"laws[{i}]: expected a (label, Controller) pair, got a bare "
                             f"{type(pair).__name__}: write ('a label', controller)")  # fmt: skip
        if (not isinstance(pair, tuple | list) or len(pair) != 2 or not isinstance(pair[0], str)
                or not isinstance(pair[1], Controller)):  # fmt: skip
            raise InputError(f"laws[{i}]: expected a (label, Controller) pair, got {type(pair).__name__} "
                             f"{str(pair)[:60]!r}")  # fmt: skip
    return laws


def compare(scenarios, *, laws=(), windows=None, t_final=None, progress=None) -> Comparison:
    """Run every scenario's controller, and every ``(label, Controller)`` of ``laws``,
    on the task of the first scenario (names, paths or loaded Scenarios).

    Parameters
    ----------
    windows : list of (start, end) s
        The error columns; default the whole run and its second half.
    t_final : float, optional
        Shortens (or lengthens) the task's run.
    progress : callable, optional
        Called with the label before each run.
    """
    from ..simulate import simulate
    from . import Scenario, load_scenario
    from .runner import run_scenario

    if isinstance(scenarios, str | Path | Scenario) or not hasattr(scenarios, "__iter__"):
        shown = str(scenarios)[:60]
        raise InputError(f"scenarios: expected a list of scenarios (names, paths or Scenarios), got "
                         f"{type(scenarios).__name__} {shown!r}: write [{shown!r}]")  # fmt: skip
    laws = _law_pairs(laws)
    scs = [s if isinstance(s, Scenario) else load_scenario(s) for s in scenarios]
    if not scs:
        raise InputError("scenarios: expected at least one scenario (the first sets the task)")
    task = scs[0]
    if task.pickup is not None:
        raise InputError(f"{task.name}: compare runs every law on one plant; this task picks up a payload "
                         "mid-run ([plant.pickup]): run it with manipctl run")  # fmt: skip
    sim = dict(task.sim)
    if t_final is not None:
        sim["t_final"] = float(t_final)
    T = sim["t_final"]
    if windows is not None:
        windows = [tuple(numbers(f"windows[{i}]", w, 2, "[start, end] in seconds"))
                   for i, w in enumerate(windows)]  # fmt: skip
    windows = [(0.0, T), (T / 2, T)] if windows is None else windows
    for a, b in windows:
        if not (0 <= a < b <= T):
            raise InputError(f"--window: expected 0 <= start < end <= {T:g} s, got {a:g},{b:g}")
    out = Comparison(task.name, [list(w) for w in windows])
    entries = []
    for sc in scs:
        if sc.space != task.space:
            raise InputError(f"{sc.name}: its law is {sc.space}-space, the task of {task.name} "
                             f"is {task.space}-space")  # fmt: skip
        if sc.plant.n != task.plant.n:
            raise InputError(f"{sc.name}: its arm has {sc.plant.n} joints, the task's {task.plant.n}")
        entries.append((sc.name, sc, sc.controller()))
    for label, ctrl in laws:
        if ctrl.model.n != task.plant.n or ctrl.space != task.space:
            raise InputError(f"{label}: expected a {task.space}-space law for {task.plant.n} joints")
        entries.append((label, None, ctrl))
    labels = [e[0] for e in entries]
    if len(set(labels)) != len(labels):
        raise InputError("scenarios: each controller appears once (a scenario was given twice)")
    for label, sc, ctrl in entries:
        if progress is not None:
            progress(label)
        if sc is not None and _same_task(sc, task):
            res = run_scenario(sc, **sim)  # the task's settings, so every row is alike
            claims = res.metrics.get("claims", {})
            held = sum(c["passed"] is True for c in claims.values())
            undecided = sum(c["passed"] is None for c in claims.values())
            text = f"{held}/{len(claims)} held" + (f" ({undecided} not evaluated)" if undecided else "")
            same = True
        else:
            res = simulate(task.plant, ctrl, task.reference, q0=task.q0, dq0=task.dq0,
                           name=label, sensor=task.sensor, **sim)  # fmt: skip
            claims, text, same = None, "other task" if sc is not None else "none (a law)", False
        row = {"label": label, "law": ctrl.name or type(ctrl).__name__, "same_task": same,
               "status": res.status, "claims": claims, "claims_text": text,
               **row_numbers(res, windows)}  # fmt: skip
        if res.status != "ok":
            row["claims_text"] = f"{res.status}; " + text
        out.rows.append(row)
        out.results[label] = res
    return out
