"""The tables a sweep writes and reads back: its chunks and runs table (Parquet, or
CSV without pyarrow)."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import InputError
from ..io.readers import read_json
from ..scenarios import ScenarioError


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
    """A chunk or runs table (:func:`manipctl.io.readers.read_table`), each row checked
    to have its run number."""
    from ..io.readers import read_table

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


