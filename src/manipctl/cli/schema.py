"""manipctl schema: the JSON Schema (or the reference page) of a file format."""

from __future__ import annotations

import json
import sys

from .common import EXIT_OK, command


def add(sub) -> None:
    from ..schemas import FORMATS

    p = command(
        sub,
        "schema",
        run,
        help="print the JSON Schema of the scenario or sweep file format",
        description="Print the JSON Schema of a file format (for editors' completion and "
        "checking), or with --markdown its reference page (docs/formats/).",
    )
    p.add_argument("format", choices=list(FORMATS), help="which file format")
    p.add_argument("--markdown", action="store_true", help="the reference page instead")


def run(args) -> int:
    from ..schemas import json_schema, markdown

    if args.markdown:
        sys.stdout.write(markdown(args.format))
    else:
        sys.stdout.write(json.dumps(json_schema(args.format), indent=2) + "\n")
    return EXIT_OK
