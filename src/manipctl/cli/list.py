"""manipctl list: the built-in scenarios, or (--laws) the laws a scenario can name."""

from __future__ import annotations

from rich.table import Table

from .common import EXIT_OK, command, console


def add(sub) -> None:
    command(
        sub,
        "list",
        run,
        help="list the built-in scenarios (or, with --laws, the laws)",
        description="List the built-in scenarios with their law and chapter figures; with "
        "--laws, the laws a scenario's [controller] law = ... can name (the shipped ones and "
        "those of installed plugins, entry point group manipctl.laws) with their keys.",
    ).add_argument("--laws", action="store_true", help="list the laws and their keys instead")


def run(args) -> int:
    if args.laws:
        return _laws()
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


def _laws() -> int:
    from ..control.registry import laws

    t = Table(title="laws (scenario files: [controller] law = ...)")
    t.add_column("law", no_wrap=True)
    for col in ("class", "space", "required keys", "optional keys"):
        t.add_column(col)
    for name, entry in laws().items():
        cls = entry.cls
        t.add_row(name, f"{cls.__module__}.{cls.__qualname__}", entry.space,
                  ", ".join(entry.required), ", ".join(entry.optional))  # fmt: skip
    console.print(t)
    return EXIT_OK
