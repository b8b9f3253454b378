"""The manipctl command line: one module per subcommand, one error path.

Each subcommand module has ``add(subparsers)``, which declares its arguments and
sets ``func``, and ``run(args) -> exit code``. Bad input anywhere (an argument, a
scenario or sweep file, a Python-level check) raises
:class:`manipctl.errors.InputError`; :func:`main` turns it into one line on stderr
and exit code 2. Any other exception is a bug and shows its traceback.

Exit codes: 0 every claim holds; 1 a claim failed or a run diverged; 2 bad input.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys

from ..errors import InputError
from ..io.writers import MACHINE_ERRORS
from . import (
    animate,
    check,
    compare,
    hw,
    identify,
    reproduce,
    run,
    schema,
    stability,
    sweep,
    view,
    warmup,
)
from . import list as list_
from .common import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, Parser, err_console, error

__all__ = ["main", "console", "build_parser", "EXIT_OK", "EXIT_FAILED", "EXIT_BAD_INPUT"]

#: the subcommands, in the order --help lists them
COMMANDS = (list_, run, reproduce, animate, view, compare, check, identify, sweep, stability, hw, schema, warmup)


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="manipctl",
        description="Lyapunov-based motion control of robot manipulators: simulate the chapter's "
        "controllers, check them against the theory, reproduce its experiments.",
        epilog="Exit codes: 0 every claim holds, 1 a claim failed or a run diverged, 2 bad input.",
    )
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for command in COMMANDS:
        command.add(sub)
    return p


def main(argv=None) -> int:
    if sys.stdout is None:  # started with stdout closed (cmd >&-)
        error("stdout is closed: expected somewhere to write (a file, a pipe, a terminal)")
        return EXIT_BAD_INPUT
    args = build_parser().parse_args(argv)
    try:
        code = args.func(args)
        sys.stdout.flush()  # a full or closed stdout fails here, inside the one error path
        return code
    except InputError as exc:  # bad input; anything else is a bug and shows its traceback
        error(str(exc))
        return EXIT_BAD_INPUT
    except OSError as exc:  # the machine's (a full disk or stdout, a closed pipe), not a bug
        if exc.errno not in MACHINE_ERRORS and not isinstance(exc, BrokenPipeError):
            raise
        if not exc.filename:  # stdout itself (a file's error names the file)
            _drop_stdout()
        where = f"{exc.filename}: " if exc.filename else "writing the output: "
        error(f"{where}{exc.strerror or exc}")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        err_console.print("manipctl: interrupted")
        return 130


def _drop_stdout() -> None:
    """Point stdout at /dev/null: what it still buffers can no longer be written,
    and Python would report that again at exit."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


def console() -> int:
    """The ``manipctl`` console script: :func:`main`, then no final garbage collection.
    Python's exit collects every object left, and numba's compiler and cache leave
    enough to take 0.3-0.4 s, a fifth of a warm run; what a command wrote is closed
    by then, so the objects are frozen out of that collection instead (``gc.freeze``)."""
    code = main()
    gc.freeze()
    return code


if __name__ == "__main__":
    sys.exit(console())
