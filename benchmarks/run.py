"""manipctl against a plain SciPy solve_ivp + NumPy implementation, in one run.

For each built-in scenario: the wall time of ``manipctl.simulate`` (compiled
kernels, numba cache warm) and of what a user would otherwise write, SciPy's
``solve_ivp`` (RK45, the same Dormand-Prince pair) with a NumPy right-hand side,
at the same rtol/atol and the same output grid. Reports medians and the ratio.

Run with ``make bench``. Nothing here is asserted: speed lives in benchmarks.
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from baseline import baseline
from manipctl.scenarios import load_scenario
from manipctl.scenarios.runner import simulate_scenario

NAMES = [
    "pd-gravity",
    "pd-gravity-mismatch",
    "pd-gravity-high-gain",
    "pid-gravity",
    "task-pd-gravity",
    "adaptive-tracking",
    "adaptive-gravity-setpoint",
]


def timeit(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main(argv=None) -> int:
    console = Console(width=max(120, Console().width))
    quick = "--quick" in (argv or sys.argv[1:])
    table = Table(
        title="manipctl.simulate vs SciPy solve_ivp (RK45) + NumPy, same tolerance, same grid"
    )
    for col in (
        "scenario",
        "sim time (s)",
        "manipctl (ms)",
        "SciPy (ms)",
        "ratio",
        "max |q diff| (rad)",
    ):
        table.add_column(col, justify="right" if col != "scenario" else "left")
    ratios = []
    for name in NAMES:
        sc = load_scenario(name)
        simulate_scenario(sc)  # warm: numba cache loaded, pointers resolved
        t_mc, res = timeit(lambda sc=sc: simulate_scenario(sc), 5 if quick else 20)
        run = baseline(sc)
        t_sp, sol = timeit(run, 1 if quick else 3)
        diff = np.abs(sol.y[:2].T - res.q).max()
        ratio = t_sp / t_mc
        ratios.append(ratio)
        table.add_row(
            name,
            f"{sc.sim['t_final']:g}",
            f"{1e3 * t_mc:.2f}",
            f"{1e3 * t_sp:.1f}",
            f"{ratio:.0f}x",
            f"{diff:.1e}",
        )
    console.print(table)
    console.print(f"geometric-mean ratio: {np.exp(np.mean(np.log(ratios))):.0f}x (target >= 50x)")
    import panda  # one Panda law call against NumPy + Pinocchio

    panda.main()
    import real_arms  # issue 12: the Panda and UR5 at full speed, batches, sweeps, reproduce

    real_arms.main()
    import field  # batch throughput and the step API

    field.main()
    import cold  # the first run of each law family with an empty numba cache, beside warm

    cold.main(["--quick"] if quick else [])
    import work_precision  # issue 28: wall time against error, with SciPy and Drake

    work_precision.main(["--quick"] if quick else [])
    import loop_cost  # issue 47: the 1 kHz loop's own cost on both backends

    loop_cost.main(["--quick"] if quick else [])
    import pose_laws  # issue 41: Cartesian impedance and OSC on the FR3 against NumPy + Pinocchio

    pose_laws.main()
    import contact  # issue 44: the energy tank's cost in a law's call, the contact plant's in a run

    contact.main(["--quick"] if quick else [])
    return 0


if __name__ == "__main__":
    sys.exit(main())
