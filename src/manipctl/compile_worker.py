"""A helper process for :func:`manipctl.kernel_types.prepare`: compile (or load from
numba's cache) the declared kernels named ``module:qualname`` on the command line, in
that order, into the on-disk cache the process that started it reads.

``python -m manipctl.compile_worker manipctl.simulate.integrators:integrate_adaptive ...``
"""

from __future__ import annotations

import importlib
import sys

from . import kernel_types as kt


def main(names: list[str]) -> int:
    for name in names:
        module, _, qualname = name.partition(":")
        disp = getattr(importlib.import_module(module), qualname)
        if not kt._from_cache(disp):  # the other process may have finished it
            disp.ensure_compiled()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
