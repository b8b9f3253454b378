"""manipctl compare: several controllers on the same plant and reference."""

from __future__ import annotations

from pathlib import Path

from rich.table import Table

from ..errors import InputError
from .common import EXIT_FAILED, EXIT_OK, add_out, add_t_final, command, console


def _window(text: str):
    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise InputError(f"--window: expected START,END in seconds, got {text!r}") from None
    return a, b


def add(sub) -> None:
    c = command(
        sub,
        "compare",
        run,
        help="run several controllers on one task and tabulate them",
        description="The first SCENARIO sets the task (plant, reference, initial state, settings); "
        "every SCENARIO's controller and every --law runs on it. Writes DIR/compare/report.md: one "
        "table (RMS and max tracking error per window, peak and RMS torque, control energy, the "
        "claims of the scenarios whose own task it is), overlaid error and torque plots, "
        "comparison.json and every run under DIR/compare/runs/.",
    )
    c.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="built-in names or TOML files")
    c.add_argument("--law", action="append", default=[], metavar="FILE.py:NAME",
                   help="a Controller in FILE.py, or a function of the task's model returning one "
                   "(e.g. a PythonController); repeatable")  # fmt: skip
    c.add_argument("--window", action="append", type=str, metavar="START,END",
                   help="an error window in seconds; repeatable (default: the run and its second half)")  # fmt: skip
    add_t_final(c, "simulated seconds (default: the first scenario's t_final)")
    add_out(c)


def run(args) -> int:
    from ..scenarios import load_scenario
    from ..scenarios.comparison import compare, load_law
    from .common import progress_bar

    task = load_scenario(args.scenarios[0])
    laws = [load_law(spec, task.model) for spec in args.law]
    windows = [_window(w) for w in args.window] if args.window else None
    total = len(args.scenarios) + len(laws)
    with progress_bar(" runs") as bar:
        t = bar.add_task("compare", total=total)
        done = []

        def tick(label):
            bar.update(t, completed=len(done), description=label)
            done.append(label)

        cmp = compare([task, *args.scenarios[1:]], laws=laws, windows=windows,
                      t_final=args.t_final, progress=tick)  # fmt: skip
    head, rows = cmp.table()
    table = Table(title=f"compare on the task of {cmp.task}")
    for h in head:
        table.add_column(h)
    for r in rows:
        table.add_row(*r)
    console.print(table)
    d = cmp.save(Path(args.out) / "compare")
    console.print(f"wrote {d / 'report.md'}, errors.png, torques.png, comparison.json")
    ok = all(r["status"] == "ok" and (r["claims"] is None or all(
        c["passed"] is not False for c in r["claims"].values())) for r in cmp.rows)  # fmt: skip
    return EXIT_OK if ok else EXIT_FAILED
