"""Sweeps: many runs of a scenario over parameter distributions and gain grids,
written in chunks that survive a kill, optionally on a dask cluster.

A sweep spec (TOML)::

    name = "gain-tradeoff"
    scenarios = ["pd-gravity-mismatch"]     # base scenarios (a column of the table)
    runs = 1                                # random draws per grid point
    seed = 0
    chunk_size = 25
    metrics = ["steady_state_error", "peak_abs_u"]
    [simulation]                            # overrides of every base's [simulation]
    t_final = 20
    [[vary]]
    target = "controller"                   # "plant", "model" or "controller"
    name = "Kp"
    grid = [5, 10, 20, 40, 60]              # or relative = 0.2 (+-20 %, uniform) or uniform = [lo, hi]

The design (every run's values) is drawn up front from ``seed``, so a run's values
depend only on its index. Chunks of ``chunk_size`` runs are written atomically
(a temporary file, then ``os.replace``) to ``DIR/chunks/``; a restarted sweep
skips the chunks it finds, so after a ``kill -9`` the same command finishes the
table, identical to an uninterrupted run. ``DIR/runs.parquet`` (``runs.csv``
without pyarrow), ``DIR/summary.json`` and the figures come last.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from .errors import InputError
from .fileformat import Count, FileModel, Number, Seed, Text, Vector, fail, validate
from .readers import read_json
from .robots.base import KernelRobot
from .scenarios import ScenarioError, load_scenario, read_toml
from .scenarios.schema import SimulationSettings
from .writers import write_json

TARGETS = ("plant", "model", "controller", "jacobian")
METRIC_NAMES = (
    "final_error",
    "steady_state_error",
    "peak_abs_u",
    "settling_time_2pct",
    "V_max_increase",
)
DEFAULT_METRICS = ("final_error", "steady_state_error", "peak_abs_u")


class Vary(FileModel):
    """One ``[[vary]]`` table: a parameter or gain and how it varies: a ``grid`` of
    values, a ``relative`` spread (a factor drawn uniformly in 1 +- relative) or a
    ``uniform`` [low, high] draw."""

    target: Literal[TARGETS] = Field(description=f"what it changes: {', '.join(TARGETS)}")
    name: Text = Field(description="a parameter (m1, l2, ...) or gain (Kp, ...) name")
    grid: list[Number] | None = Field(None, description="the values, one run set each")
    relative: Number | None = Field(None, description="a spread in (0, 1): factors 1 +- relative")
    uniform: Vector | None = Field(None, description="[low, high]: values drawn uniformly")

    @model_validator(mode="after")
    def _one_kind(self):
        kinds = [k for k in ("grid", "relative", "uniform") if getattr(self, k) is not None]
        if len(kinds) != 1:
            raise fail("vary", "give exactly one of grid, relative or uniform")
        if self.grid is not None and not self.grid:
            raise fail("vary", "expected a list of numbers", "grid")
        if self.relative is not None and not 0 < self.relative < 1:
            raise fail("vary", "expected a fraction in (0, 1)", "relative")
        if self.uniform is not None and not (len(self.uniform) == 2 and self.uniform[0] < self.uniform[1]):
            raise fail("vary", "expected [low, high] with low < high", "uniform")
        return self

    @property
    def column(self) -> str:
        return f"{self.target}.{self.name}"


class SweepFile(FileModel):
    """A sweep: base scenarios, the parameters that vary, how many runs, what to keep."""

    name: Text | None = Field(None, description="the sweep's name (default: the file's stem)")
    description: Text | None = Field(None, description="what the sweep shows")
    scenarios: Annotated[list[Text], Field(min_length=1)] = Field(
        description="base scenarios (built-in names or files beside this one)"
    )
    runs: Count = Field(1, description="random draws per grid point")
    seed: Seed = Field(0, description="seed of every draw")
    chunk_size: Count = Field(25, description="runs per chunk file (the unit of restart)")
    metrics: list[Literal[METRIC_NAMES]] = Field(
        list(DEFAULT_METRICS), description=f"metrics to keep: some of {', '.join(METRIC_NAMES)}"
    )
    simulation: SimulationSettings | None = Field(
        None, description="overrides of every base scenario's [simulation]"
    )
    vary: Annotated[list[Vary], Field(min_length=1)] = Field(description="[[vary]] tables")


@dataclass
class SweepSpec:
    name: str
    scenarios: list
    vary: list
    runs: int = 1
    seed: int = 0
    chunk_size: int = 25
    metrics: list = field(default_factory=lambda: list(DEFAULT_METRICS))
    sim: dict = field(default_factory=dict)
    description: str = ""
    source: str = ""

    def fingerprint(self) -> str:
        doc = {
            k: getattr(self, k)
            for k in ("name", "scenarios", "runs", "seed", "chunk_size", "metrics", "sim")
        }
        doc["vary"] = [v.model_dump() for v in self.vary]
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[
            :16
        ]


def builtin_sweeps() -> list[str]:
    d = resources.files("manipctl") / "sweeps"
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def load_sweep(name_or_path) -> SweepSpec:
    """Read and validate a sweep spec (a built-in name or a TOML path)."""
    p = Path(str(name_or_path))
    if not p.is_file():
        cand = Path(str(resources.files("manipctl") / "sweeps" / f"{name_or_path}.toml"))
        if not cand.is_file():
            raise ScenarioError(
                f"sweep: no such file or built-in sweep {str(name_or_path)!r}; built-in: {', '.join(builtin_sweeps())}"
            )
        p = cand
    f = validate(SweepFile, read_toml(p), prefix="sweep")
    for i, name in enumerate(f.scenarios):
        if name in f.scenarios[:i]:
            raise ScenarioError(
                f"sweep.scenarios[{i}]: {name!r} is listed twice (at {f.scenarios.index(name)} too); "
                "expected each scenario once (runs sets the repetitions)"
            )
        if not name or name in (".", "..") or any(c in name for c in "/\\\0"):
            raise ScenarioError(
                f"sweep.scenarios[{i}]: expected a scenario name (built-in, or a file beside "
                f"this one, without a path), got {name!r}"
            )
        _sibling_scenario(p, name)  # validates
    spec = SweepSpec(
        name=f.name or p.stem, scenarios=list(f.scenarios), vary=list(f.vary), runs=f.runs,
        seed=f.seed, chunk_size=f.chunk_size, metrics=list(f.metrics),
        sim=f.simulation.settings() if f.simulation is not None else {},
        description=f.description or "", source=str(p),
    )  # fmt: skip
    design(spec)  # validates the names against the scenarios
    return spec


def _sibling_scenario(spec_path: Path, name: str):
    p = spec_path.with_name(f"{name}.toml")
    return load_scenario(p if p.is_file() else name)


def design(spec: SweepSpec) -> list[dict]:
    """Every run's values, drawn from the seed: {run, scenario, <target.name>: value}."""
    rng = np.random.default_rng(spec.seed)
    grids = [v for v in spec.vary if v.grid is not None]
    rows = []
    bases = {s: _sibling_scenario(Path(spec.source or "."), s) for s in spec.scenarios}
    for sc in bases.values():
        for v in spec.vary:
            _base_value(sc, v)  # raises on an unknown name
    for s in spec.scenarios:
        for combo in itertools.product(*[g.grid for g in grids]) if grids else [()]:
            for _ in range(spec.runs):
                row = {"run": len(rows), "scenario": s}
                values = dict(zip([g.column for g in grids], combo, strict=True))
                for v in spec.vary:
                    if v.grid is not None:
                        row[v.column] = float(values[v.column])
                    elif v.relative is not None:
                        row[v.column] = float(
                            1.0 + rng.uniform(-v.relative, v.relative)
                        )  # a factor
                    else:
                        row[v.column] = float(rng.uniform(*v.uniform))
                rows.append(row)
    return rows


def _base_value(sc, v: Vary):
    if v.target == "jacobian":  # a parameter of the law's estimated Jacobian (a robot)
        jh = sc.controller_args.get("jacobian")
        if not (isinstance(jh, KernelRobot) and v.name in jh.param_names):
            raise ScenarioError(f"sweep.vary: {sc.name} has no Ĵ parameter {v.name!r}")
        return getattr(jh, v.name)
    if v.target == "controller":
        if v.name not in sc.controller_args:
            raise ScenarioError(
                f"sweep.vary: {sc.name} has no gain {v.name!r} (it has {', '.join(sc.controller_args)})"
            )
        return sc.controller_args[v.name]
    robot = sc.plant if v.target == "plant" else sc.model
    if v.name not in robot.param_names:
        raise ScenarioError(f"sweep.vary: the {v.target} of {sc.name} has no parameter {v.name!r}")
    return getattr(robot, v.name)


def _prepare(spec: SweepSpec, row: dict, bases: dict | None = None):
    """The row's scenario with its drawn values and its controller, or the row
    marked invalid (a draw the scenario refuses: kept, with the reason). ``bases``
    caches the loaded base scenarios (they are immutable) across a chunk's rows,
    and their controllers where the sweep varies only the plant."""
    import dataclasses

    bases = {} if bases is None else bases
    name = row["scenario"]
    if name not in bases:
        bases[name] = _sibling_scenario(Path(spec.source or "."), name)
    sc = bases[name]
    plant_changes, model_changes, jac_changes, gains = {}, {}, {}, dict(sc.controller_args)
    for v in spec.vary:
        val = row[v.column]
        if v.relative is not None:  # the row holds a factor on the base value
            val = val * np.asarray(_base_value(sc, v), dtype=float)
            val = float(val) if val.ndim == 0 else val
        {
            "plant": plant_changes,
            "model": model_changes,
            "jacobian": jac_changes,
            "controller": gains,
        }[v.target][v.name] = val
    try:
        if jac_changes:  # only the Jacobian matters: keep each lc within its new link
            jh = gains["jacobian"]
            for name, lc in (("l1", "lc1"), ("l2", "lc2")):
                if name in jac_changes and lc in jh.param_names:
                    jac_changes.setdefault(lc, min(getattr(jh, lc), jac_changes[name]))
            gains["jacobian"] = jh.replace(**jac_changes)
        same_law = not {"model", "jacobian", "controller"} & {v.target for v in spec.vary}
        sc = dataclasses.replace(
            sc,
            plant=sc.plant.replace(**plant_changes) if plant_changes else sc.plant,
            model=sc.model.replace(**model_changes) if model_changes else sc.model,
            controller_args=gains,
        )
        if not same_law:
            return sc, sc.controller(), None
        # only the plant varies: the law is the base scenario's (controllers are not
        # changed by a run), built and validated once per chunk
        if (name, "controller") not in bases:
            bases[name, "controller"] = sc.controller()
        return sc, bases[name, "controller"], None
    except (ValueError, ScenarioError) as exc:
        return None, None, _invalid(spec, row, exc)


def _invalid(spec: SweepSpec, row: dict, exc) -> dict:
    out = dict(row, status=f"invalid: {str(exc)[:80]}")
    for mname in spec.metrics:
        out[mname] = float("nan")
    return out


def _measured(spec: SweepSpec, row: dict, res) -> dict:
    out = dict(row, status=res.status)
    for mname in spec.metrics:
        val = res.metrics.get(mname)
        if mname == "peak_abs_u":
            val = float(max(val))
        out[mname] = float("nan") if val is None else float(val)
    return out


def run_one(spec: SweepSpec, row: dict) -> dict:
    """Simulate one row of the design and return it with its metrics."""
    sc, _, bad = _prepare(spec, row)
    return bad if bad is not None else _simulated(spec, row, sc)


def _simulated(spec: SweepSpec, row: dict, sc) -> dict:
    """The row with the metrics of its prepared scenario, simulated alone."""
    from .runner import simulate_scenario

    try:
        return _measured(spec, row, simulate_scenario(sc, **spec.sim))
    except (ValueError, ScenarioError) as exc:
        return _invalid(spec, row, exc)


#: the settings simulate_batch takes (the adaptive-step integrator)
BATCH_SETTINGS = ("t_final", "rtol", "atol", "dt_out", "h_max", "max_steps", "bound")


def _batchable(sc, controller, settings: dict) -> bool:
    """Whether a run can go through simulate_batch: the adaptive integrator, no
    sensor, and no law solve that reports "singular" (batch members do not)."""
    return (
        settings.get("mode", "adaptive") == "adaptive"
        and set(settings) <= {"mode", *BATCH_SETTINGS}
        and sc.sensor is None
        and controller.singular_flag is None
    )


def run_chunk(spec: SweepSpec, rows: list, batch: bool = True) -> list:
    """The rows of one chunk with their metrics. The members of one base scenario
    (one law, one robot class, one reference kind) run as one compiled batch
    (``simulate_batch``), the rest one by one; both give the same numbers."""
    from .batch import simulate_batch
    from .runner import _settings

    out: list = [None] * len(rows)
    groups: dict = {}
    bases: dict = {}  # each base scenario read once per chunk
    for i, row in enumerate(rows):
        sc, ctrl, bad = _prepare(spec, row, bases)
        if bad is not None:
            out[i] = bad
            continue
        try:
            settings = _settings(sc, spec.sim)
        except (ValueError, ScenarioError) as exc:
            out[i] = _invalid(spec, row, exc)
            continue
        if batch and _batchable(sc, ctrl, settings):
            key = (row["scenario"], tuple(sorted((k, str(v)) for k, v in settings.items())))
            groups.setdefault(key, []).append((i, sc, ctrl, settings))
        else:
            out[i] = _simulated(spec, row, sc)
    for members in groups.values():
        settings = members[0][3]
        try:
            br = simulate_batch(
                [sc.plant for _, sc, _, _ in members],
                [c for _, _, c, _ in members],
                [sc.reference for _, sc, _, _ in members],
                q0=np.stack([sc.q0 for _, sc, _, _ in members]),
                dq0=np.stack([sc.dq0 for _, sc, _, _ in members]),
                **{k: v for k, v in settings.items() if k in BATCH_SETTINGS},
            )
        except InputError:  # members that cannot share one batch: one by one
            for i, sc, *_ in members:
                out[i] = _simulated(spec, rows[i], sc)
            continue
        for (i, *_), res in zip(members, br.results(), strict=True):
            out[i] = _measured(spec, rows[i], res)
    return out


def _write_table(rows: list, path: Path) -> Path:
    """Atomically write rows (list of dicts) as Parquet (or CSV without pyarrow)."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq

        cols = {k: [r[k] for r in rows] for k in rows[0]}
        pq.write_table(pa.table(cols), tmp)
    except ImportError:  # pragma: no cover - pyarrow is in the sweep extra
        import csv

        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            for r in rows:
                w.writerow({k: repr(v) if isinstance(v, float) else v for k, v in r.items()})
    os.replace(tmp, path)
    return path


def _read_table(path: Path) -> list:
    """A chunk or runs table (:func:`manipctl.readers.read_table`), each row checked
    to have its run number."""
    from .readers import read_table

    again = "; delete it to run its chunk again" if path.name.startswith("chunk-") else ""
    try:
        rows = read_table(path)
    except ScenarioError as exc:
        raise ScenarioError(f"{exc}{again}") from None
    for r in rows:
        if not isinstance(r.get("run"), int):
            raise ScenarioError(f"{path}: run: expected a run number in every row{again}")
    return rows


def table_ext() -> str:
    try:
        import pyarrow  # noqa: F401

        return ".parquet"
    except ImportError:  # pragma: no cover
        return ".csv"


def load_sweep_results(directory):
    """The table of a finished sweep in ``directory`` (``runs.parquet``, or
    ``runs.csv`` where it was written without pyarrow) as a pandas DataFrame: one
    row per run, with its design values, status and metrics. ``df.attrs["summary"]``
    holds ``summary.json``. A folder without a finished sweep is an InputError."""
    import pandas as pd

    path = Path(directory)
    table = next((path / f for f in ("runs.parquet", "runs.csv") if (path / f).is_file()), None)
    if table is not None:
        df = pd.DataFrame(_read_table(table))
    else:
        raise InputError(f"directory: {str(path)!r} has no runs.parquet (not a finished sweep)")
    summary = path / "summary.json"
    df.attrs["summary"] = read_json(summary, "a sweep summary") if summary.is_file() else {}
    return df


def run_sweep(spec: SweepSpec, out, dask: str | None = None, progress=None) -> dict:
    """Run (or finish) a sweep into ``out``; returns the summary."""
    check_resume(spec, out, dask)  # before any work
    out = Path(out)
    chunks_dir = out / "chunks"
    chunks_dir.mkdir(parents=True, exist_ok=True)
    rows = design(spec)
    fp = spec.fingerprint()
    meta = out / "design.json"
    if not meta.is_file():
        write_json(meta, {"fingerprint": fp, "spec": spec.source, "runs": len(rows)})
    ext = table_ext()
    size = spec.chunk_size
    chunks = [rows[i : i + size] for i in range(0, len(rows), size)]
    todo = [i for i in range(len(chunks)) if not (chunks_dir / f"chunk-{i:05d}{ext}").is_file()]
    done_runs = (len(chunks) - len(todo)) * size

    def finish(i, result):
        _write_table(result, chunks_dir / f"chunk-{i:05d}{ext}")
        if progress is not None:
            progress(len(result), len(rows))

    if progress is not None:
        progress(min(done_runs, len(rows)), len(rows))
    if dask:
        from distributed import Client, LocalCluster, as_completed

        cluster = (
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True)
            if dask == "local"
            else None
        )
        try:
            client = Client(cluster if cluster is not None else dask, timeout=5)
        except Exception as exc:  # noqa: BLE001 (what answers may not speak dask's protocol)
            if cluster is not None:
                cluster.close()
                raise
            raise InputError(f"--dask: {dask!r} answers but is not a dask scheduler "
                             f"({type(exc).__name__}: {' '.join(str(exc).split())[:120]})") from None  # fmt: skip
        try:
            futures = {client.submit(run_chunk, spec, chunks[i], pure=False): i for i in todo}
            for fut in as_completed(futures):
                finish(futures[fut], fut.result())
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    else:
        for i in todo:
            finish(i, run_chunk(spec, chunks[i]))
    table = []
    for i in range(len(chunks)):
        table += _read_table(chunks_dir / f"chunk-{i:05d}{ext}")
    table.sort(key=lambda r: r["run"])
    _write_table(table, out / f"runs{ext}")
    summary = summarize(spec, table)
    write_json(out / "summary.json", summary)
    figs = sweep_figures(spec, table, out)
    _report(spec, summary, figs, out)
    return summary


def check_resume(spec: SweepSpec, out, dask: str | None = None) -> None:
    """What ``run_sweep(spec, out, dask)`` reads before it runs, checked: a ``dask``
    scheduler address that answers, and in a folder being resumed, its design (the
    same sweep) and every chunk written so far (readable tables). Each problem is
    one InputError line naming the file."""
    if dask and dask != "local":
        _check_scheduler(dask)
    out = Path(out)
    meta = out / "design.json"
    if not meta.is_file():
        return
    old = read_json(meta, "a sweep's design")
    if not isinstance(old, dict) or not isinstance(old.get("fingerprint"), str):
        raise ScenarioError(f"{meta}: fingerprint: missing; expected the design of a sweep "
                            "(not a sweep folder, or damaged: use a new folder)")  # fmt: skip
    if old["fingerprint"] != spec.fingerprint():
        raise ScenarioError(
            f"--out: {out} holds another sweep (fingerprint {old['fingerprint']}); use a new folder"
        )
    chunks = out / "chunks"
    if chunks.is_dir():
        for f in sorted(chunks.glob("chunk-*")):
            if f.name.endswith(".tmp"):
                continue
            _read_table(f)


def _check_scheduler(address: str, timeout: float = 5.0) -> None:
    """``--dask ADDRESS`` (``tcp://host:port`` or ``host:port``) parsed and reached
    within ``timeout`` s before any work: a malformed address or a refused or
    silent port is one InputError line naming it."""
    import socket
    from urllib.parse import urlsplit

    text = address if "://" in address else f"tcp://{address}"
    try:
        parts = urlsplit(text)
        host, port = parts.hostname, parts.port
    except ValueError as exc:
        raise InputError(f"--dask: {address!r} is not an address ({exc}); expected "
                         "tcp://HOST:PORT or local") from None  # fmt: skip
    if parts.scheme not in ("tcp", "tls") or not host or port is None or parts.path not in ("", "/"):
        raise InputError(f"--dask: {address!r} is not an address; expected tcp://HOST:PORT or local")
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except TimeoutError:
        raise InputError(f"--dask: no answer from {host}:{port} within {timeout:g} s "
                         "(is a dask scheduler running there?)") from None  # fmt: skip
    except OSError as exc:
        raise InputError(f"--dask: cannot connect to {host}:{port}: {exc.strerror or exc} "
                         "(is a dask scheduler running there?)") from None  # fmt: skip


def _report(spec: SweepSpec, summary: dict, figs: list, out: Path) -> Path:
    """DIR/report.md: the spec, the summary per scenario and every figure."""
    lines = [
        f"# sweep {spec.name}",
        "",
        spec.description,
        "",
        f"{summary['runs']} runs, seed {spec.seed}.",
        "",
    ]
    lines += [
        "| scenario | status | " + " | ".join(f"{m} (median, min-max)" for m in spec.metrics) + " |"
    ]
    lines += ["|---" * (2 + len(spec.metrics)) + "|"]
    for s, d in summary["by_scenario"].items():
        cells = [
            f"{d[m]['median']:.3g} ({d[m]['min']:.3g}-{d[m]['max']:.3g})" if m in d else "-"
            for m in spec.metrics
        ]
        st = ", ".join(f"{k} {v}" for k, v in d["status"].items())
        lines.append(f"| {s} | {st} | " + " | ".join(cells) + " |")
    lines.append("")
    for f in figs:
        lines += [f"![{f.stem}]({f.name})", ""]
    p = out / "report.md"
    p.write_text("\n".join(lines))
    return p


def _finite(xs):
    return [float(x) for x in xs if isinstance(x, (int, float)) and math.isfinite(x)]


def summarize(spec: SweepSpec, table: list) -> dict:
    out = {"name": spec.name, "runs": len(table), "seed": spec.seed, "by_scenario": {}}
    for s in spec.scenarios:
        rows = [r for r in table if r["scenario"] == s]
        d = {"runs": len(rows), "status": {}}
        for r in rows:
            d["status"][r["status"]] = d["status"].get(r["status"], 0) + 1
        for mname in spec.metrics:
            vals = _finite(r[mname] for r in rows)
            if vals:
                d[mname] = {"mean": float(np.mean(vals)), "median": float(np.median(vals)),
                            "min": float(np.min(vals)), "max": float(np.max(vals))}  # fmt: skip
        out["by_scenario"][s] = d
    return out


def sweep_figures(spec: SweepSpec, table: list, out: Path) -> list:
    """Histograms of the final error and peak torque per scenario, and a heat map of
    each metric over a 2-D grid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for mname in [
        m for m in ("steady_state_error", "final_error", "peak_abs_u") if m in spec.metrics
    ][:2]:
        fig, ax = plt.subplots(figsize=(6, 3.4))
        for s in spec.scenarios:
            vals = _finite(r[mname] for r in table if r["scenario"] == s)
            if vals:
                pos = [v for v in vals if v > 0]
                bins = (
                    np.geomspace(min(pos), max(pos) * 1.0001, 30)
                    if mname != "peak_abs_u" and pos
                    else 30
                )
                ax.hist(vals, bins=bins, alpha=0.6, label=s)
        if mname != "peak_abs_u":
            ax.set_xscale("log")
        ax.set_xlabel(mname)
        ax.set_ylabel("runs")
        ax.legend(fontsize=8)
        ax.set_title(f"{spec.name}: {mname}", fontsize=10)
        fig.subplots_adjust(left=0.12, right=0.97, bottom=0.15, top=0.9)
        p = out / f"hist_{mname}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    grids = [v for v in spec.vary if v.grid is not None]
    if len(grids) == 2:
        a, b = grids
        for s in spec.scenarios:
            for mname in spec.metrics:
                Z = np.full((len(b.grid), len(a.grid)), np.nan)
                for r in table:
                    if r["scenario"] == s:
                        i, j = b.grid.index(r[b.column]), a.grid.index(r[a.column])
                        Z[i, j] = r[mname] if isinstance(r[mname], float) else np.nan
                fig, ax = plt.subplots(figsize=(5.4, 4.2))
                norm = None
                pos = Z[np.isfinite(Z) & (Z > 0)]
                if "error" in mname and pos.size:  # errors span decades: a log colour scale
                    from matplotlib.colors import LogNorm

                    norm = LogNorm(vmin=pos.min(), vmax=pos.max())
                im = ax.imshow(Z, origin="lower", aspect="auto", norm=norm,
                               extent=(-0.5, len(a.grid) - 0.5, -0.5, len(b.grid) - 0.5))  # fmt: skip
                ax.set_xticks(range(len(a.grid)), [f"{x:g}" for x in a.grid])
                ax.set_yticks(range(len(b.grid)), [f"{x:g}" for x in b.grid])
                ax.set_xlabel(a.column)
                ax.set_ylabel(b.column)
                fig.colorbar(im, ax=ax, label=mname)
                ax.set_title(f"{s}: {mname}", fontsize=10)
                p = out / f"heat_{s}_{mname}.png"
                fig.savefig(p, dpi=110)
                plt.close(fig)
                paths.append(p)
    return paths
