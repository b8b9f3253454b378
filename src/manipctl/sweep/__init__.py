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

from .report import summarize, sweep_figures
from .run import check_resume, run_sweep
from .runs import run_chunk, run_one
from .spec import (
    DEFAULT_METRICS,
    METRIC_NAMES,
    TARGETS,
    SweepFile,
    SweepSpec,
    Vary,
    builtin_sweeps,
    design,
    load_sweep,
)
from .tables import load_sweep_results, table_ext

__all__ = ["SweepFile", "SweepSpec", "Vary", "builtin_sweeps", "load_sweep", "design", "run_one",
           "run_chunk", "run_sweep", "check_resume", "load_sweep_results", "summarize",
           "sweep_figures", "table_ext", "TARGETS", "METRIC_NAMES", "DEFAULT_METRICS"]  # fmt: skip
