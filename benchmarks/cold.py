"""The first run's wait: one `manipctl run` of each law family with an empty numba cache
(every kernel the run needs compiled), beside the same command warm (the cache filled by
the cold run), each in a fresh process. The difference is what numba's compilation costs
once per install; `manipctl warmup --all` pays it ahead.

Run with ``make bench`` (or ``python benchmarks/cold.py [--quick]``). Nothing is asserted.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

#: one scenario per law family (the first three are the ones the issue times)
FAMILIES = [
    ("pd-gravity", "PD + gravity, two-link"),
    ("adaptive-tracking", "Slotine-Li, two-link"),
    ("panda-adaptive-jacobian", "adaptive Jacobian, Panda (URDF chain)"),
    ("pid-gravity", "PID + gravity"),
    ("task-pd-gravity", "task-space PD"),
    ("adaptive-gravity-setpoint", "adaptive gravity"),
    ("approx-jacobian-setpoint", "approximate Jacobian"),
    ("adaptive-jacobian-tracking", "adaptive Jacobian, two-link"),
    ("composite-adaptive-pe", "composite adaptive"),
    ("visual-tracking-uncertain-depth", "visual servoing"),
]
QUICK = 3


def _run(name: str, cache: Path, out: Path) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "MANIPCTL_QUIET_COMPILE": "1"}
    cmd = [sys.executable, "-m", "manipctl.cli", "run", name, "--out", str(out), "--no-plots"]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    took = time.perf_counter() - t0
    if done.returncode not in (0, 1):
        raise RuntimeError(f"{name}: {done.stderr[-2000:]}")
    return took


def main(argv=None) -> int:
    quick = "--quick" in (argv if argv is not None else sys.argv[1:])
    console = Console(width=max(120, Console().width))
    table = Table(title="the first run: `manipctl run NAME --no-plots`, empty numba cache vs warm")
    for col in ("scenario", "law family", "cold (s)", "warm (s)", "compile (s)"):
        table.add_column(col, justify="left" if col in ("scenario", "law family") else "right")
    for name, family in FAMILIES[:QUICK] if quick else FAMILIES:
        with tempfile.TemporaryDirectory() as tmp:
            cache, out = Path(tmp) / "cache", Path(tmp) / "out"
            cold = _run(name, cache, out)
            warm = _run(name, cache, out)
        table.add_row(name, family, f"{cold:.1f}", f"{warm:.2f}", f"{cold - warm:.1f}")
    console.print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
