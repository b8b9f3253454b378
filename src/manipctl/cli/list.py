"""manipctl list: the built-in scenarios."""

from __future__ import annotations

from rich.table import Table

from .common import EXIT_OK, command, console


def add(sub) -> None:
    command(
        sub,
        "list",
        run,
        help="list the built-in scenarios",
        description="List the built-in scenarios with their law and chapter figures.",
    )


def run(args) -> int:
    from ..scenarios import builtin_names, load_scenario

    t = Table(title="built-in scenarios")
    t.add_column("name", no_wrap=True)
    for col in ("law", "figures", "title"):
        t.add_column(col)
    for name in builtin_names():
        sc = load_scenario(name)
        t.add_row(name, f"{sc.law} ({sc.controller().equation})", sc.figures, sc.title)
    console.print(t)
    return EXIT_OK
