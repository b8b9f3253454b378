"""What every subcommand shares: the consoles, the one error path, argument types,
the progress bar and the claims table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

# piped output gets 120 columns (rich would use 80 and wrap the claims table)
console = Console(highlight=False, width=None if sys.stdout is not None and sys.stdout.isatty() else 120)
err_console = Console(stderr=True, highlight=False)


def error(message: str) -> None:
    """Bad input: one plain line on stderr (no wrapping, no markup)."""
    print(f"manipctl: error: {' '.join(message.split())}", file=sys.stderr)


def warn(message: str) -> None:
    """Something the user should know: one plain line on stderr."""
    print(f"manipctl: warning: {' '.join(message.split())}", file=sys.stderr)


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line and exit 2, as for every bad input
        error(f"{message} (see {self.prog} --help)")
        raise SystemExit(EXIT_BAD_INPUT)


def _checked(name, convert, what):
    """An argparse type: ``convert(text)`` finite and > 0, or one line naming the flag."""

    def parse(text):
        try:
            v = convert(text)
        except ValueError:
            v = None
        if v is None or not (0 < v < float("inf")):
            raise argparse.ArgumentTypeError(f"{name}: expected {what}, got {text!r}")
        return v

    return parse


def positive_float(name):
    """An argparse type: a finite number > 0."""
    return _checked(name, float, "a positive number")


def positive_int(name):
    """An argparse type: an integer >= 1."""
    return _checked(name, int, "a positive integer")


def command(sub, name: str, run, help: str, description: str):
    """The parser of one subcommand (``help`` in ``manipctl --help``, ``description``
    in its own), which calls ``run(args)``."""
    parser = sub.add_parser(name, help=help, description=description)
    parser.set_defaults(func=run)
    return parser


def add_t_final(parser, help: str) -> None:
    """The --t-final T option (a positive number of simulated seconds)."""
    option(parser, "--t-final", positive_float, metavar="T", help=help)


def option(parser, flag: str, kind, help: str, **kw) -> None:
    """An option whose value ``kind`` (positive_float, positive_int) checks, named by its flag."""
    parser.add_argument(flag, type=kind(flag), help=help, **kw)


def add_out(parser, *, required: bool = False, help: str | None = None) -> None:
    """The --out DIR option of the commands that write files."""
    if required:
        parser.add_argument("--out", metavar="DIR", required=True, help=help)
    else:
        parser.add_argument(
            "--out",
            metavar="DIR",
            default="results",
            help=help or "output folder (default: results)",
        )


def progress_bar(unit: str = "", *extra, transient: bool = True) -> Progress:
    """The progress bar of long commands (on stderr): done/total, elapsed, time left.
    Off where stderr is not a terminal (a log, a pipe): there a live bar draws nothing
    but its last line, which is noise in a log that should say only what went wrong."""
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}" + unit),
        *extra,
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        transient=transient,
        disable=not err_console.is_terminal,
    )


def expects_failure(res) -> bool:
    """Whether the scenario claims that this run diverges (a ``diverges`` claim)."""
    return any(c.get("kind") == "diverges" for c in res.metrics.get("claims", {}).values())


def print_claims(results: dict, *after: str) -> int:
    """Print the claims table of ``results`` (name -> SimResult), then the lines
    ``after``; the exit code: EXIT_OK when every claim holds (or could not be
    evaluated) and every run ended as it should (ok, or diverged where a claim
    says it diverges), else EXIT_FAILED."""
    table, ok = claims_table(results)
    console.print(table)
    for line in after:
        console.print(line)
    done = all(r.ok or expects_failure(r) for r in results.values())
    return EXIT_OK if ok and done else EXIT_FAILED


def claims_table(results: dict) -> tuple[Table, bool]:
    """The claims of every result as one table, and whether they all hold."""
    from ..viz.report import claim_rows

    t = Table(title="claims")
    t.add_column("scenario", no_wrap=True)
    for col in ("claim", "value", "threshold", "passed"):
        t.add_column(col)
    ok = True
    notes = {(n, c): v.get("note", "") for n, r in results.items()
             for c, v in r.metrics.get("claims", {}).items()}  # fmt: skip
    for row in claim_rows(results):
        if row[4] is None:  # the run ended before the claim's time: neither yes nor NO
            t.add_row(row[0], row[1], row[2], row[3], f"[yellow]{notes[(row[0], row[1])]}[/]")
            continue
        ok &= row[4]
        t.add_row(row[0], row[1], row[2], row[3], "[green]yes[/]" if row[4] else "[red]NO[/]")
    return t, ok


def save(res, scenario, out: Path, plots: bool, folder: str | None = None) -> dict:
    """Write DIR/FOLDER (default the scenario's name: trajectory, metrics) and, with
    ``plots``, the scenario's figures."""
    final = out / (folder or scenario.name)
    figures: dict = {}

    def draw(tmp):  # into the new folder, before it replaces the old one
        from ..viz.plots import scenario_figures  # matplotlib: only where a figure is drawn

        drawn = scenario_figures(res, scenario.plant, tmp, scenario.figures)
        figures.update({k: final / Path(p).name for k, p in drawn.items()})

    res.save(final, also=draw if plots else None)
    return figures
