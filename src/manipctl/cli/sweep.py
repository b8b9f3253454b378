"""manipctl sweep: many runs over distributions and grids, resumable."""

from __future__ import annotations

from rich.progress import TextColumn
from rich.table import Table

from ..errors import InputError
from .common import EXIT_OK, add_out, command, console, progress_bar

#: where --dask may point besides a tcp:// address
DASK_LOCAL = "local"


def add(sub) -> None:
    from ..sweep import builtin_sweeps

    sw = command(
        sub,
        "sweep",
        run,
        help="many runs over parameter distributions and gain grids, resumable",
        description=f"Run a sweep spec (a built-in name: {', '.join(builtin_sweeps())}; or a "
        "TOML path). Writes DIR/chunks/ as it goes (atomically: a killed sweep resumes where it "
        "stopped, with the same result), then DIR/runs.parquet, DIR/summary.json and figures "
        "(histograms; heat maps over 2-D grids).",
    )
    sw.add_argument("spec", metavar="SPEC", help="a built-in sweep name or a .toml path")
    add_out(sw, required=True, help="output folder (reuse it to resume)")
    sw.add_argument(
        "--dask",
        metavar="WHERE",
        help=f"run the chunks on dask: '{DASK_LOCAL}' (a LocalCluster of 2 workers) or "
        "tcp://HOST:PORT",
    )


def run(args) -> int:
    from ..sweep import check_resume, load_sweep, run_sweep

    if args.dask is not None and args.dask != DASK_LOCAL and not args.dask.startswith("tcp://"):
        raise InputError(f"--dask: expected '{DASK_LOCAL}' or tcp://HOST:PORT, got {args.dask!r}")
    spec = load_sweep(args.spec)
    check_resume(spec, args.out, args.dask)  # before the progress bar: a bad folder is one line
    with progress_bar(" runs", TextColumn("{task.fields[rate]}"), transient=False) as progress:
        task = progress.add_task(f"sweep {spec.name}", total=None, rate="")

        def tick(k, total):
            progress.update(task, total=total, advance=k)
            speed = progress.tasks[0].speed
            progress.update(task, rate=f"{speed:.0f} runs/s" if speed else "")

        summary = run_sweep(spec, args.out, dask=args.dask, progress=tick, checked=True)
    t = Table(title=f"sweep {spec.name}: {summary['runs']} runs")
    t.add_column("scenario")
    t.add_column("status")
    for mname in spec.metrics:
        t.add_column(f"{mname} (median)")
    for s, d in summary["by_scenario"].items():
        t.add_row(s, ", ".join(f"{k} {v}" for k, v in d["status"].items()),
                  *(f"{d[m]['median']:.3g}" if m in d else "-" for m in spec.metrics))  # fmt: skip
    console.print(t)
    console.print(f"wrote {args.out}")
    return EXIT_OK
