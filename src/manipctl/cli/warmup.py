"""manipctl warmup: compile ahead of time what runs would compile on first use."""

from __future__ import annotations

import importlib
import time

from .common import EXIT_OK, command, console, progress_bar

#: the modules whose declared kernels ``--all`` compiles (every law, robot model,
#: reference, integrator, the step API's kernel and the identification kernel)
KERNEL_MODULES = (
    "manipctl.control",
    "manipctl.control.visual",
    "manipctl.robots.two_link",
    "manipctl.robots.chain",
    "manipctl.references",
    "manipctl.simulate.integrators",
    "manipctl.simulate.realtime",
    "manipctl.hardware.cycle",
    "manipctl.identification",
)


def add(sub) -> None:
    r = command(
        sub,
        "warmup",
        run,
        help="compile the kernels ahead of time (once per install)",
        description="Compile ahead of time what a first run would compile (numba keeps "
        "it in its on-disk cache, e.g. for a Docker image or a lab machine before a "
        "robot session). Without --all: every kernel the built-in scenarios run (what "
        "reproduce needs). With --all: every declared kernel of every "
        "law, robot, reference and integrator (a superset), and the batch runner. "
        "The cache lives in the __pycache__ folders beside the package's modules (or "
        "NUMBA_CACHE_DIR); each entry is stamped with the hash of manipctl's sources (and "
        "of a law package's own), so an edited helper or an upgrade compiles again "
        "instead of running stale code.",
    )
    r.add_argument(
        "--all",
        action="store_true",
        help="every declared kernel and the batch runner (what tests and sweeps use)",
    )


def run(args) -> int:
    start = time.perf_counter()
    if args.all:  # every declared kernel covers every scenario's
        from .. import kernel_types as kt

        for module in KERNEL_MODULES:
            importlib.import_module(module)
        with progress_bar(" kernels") as bar:
            task = bar.add_task("compile", total=len(kt.DECLARED))

            def tick(i, total, name):
                bar.update(task, completed=i, description=f"compile {name.split(':')[-1]}")

            count = kt.compile_all(tick)
            _batch()
        what = f"{count} declared kernels and the batch runner"
    else:  # what reproduce compiles first
        from ..scenarios import builtin_names, load_scenario
        from ..scenarios.runner import prepare_scenarios

        names = builtin_names()
        with progress_bar() as bar:
            bar.add_task(f"compile the kernels of {len(names)} scenarios", total=None)
            prepare_scenarios(load_scenario(name) for name in names)
        what = f"the kernels of {len(names)} scenarios"
    from ..kernel_types import cache_location

    console.print(f"warmup: {what} compiled or found in the cache in {time.perf_counter() - start:.1f} s")
    console.print(cache_location())
    return EXIT_OK


def _batch() -> None:
    """A two-member batch of the chapter's arm: the batch runners' own kernels
    (Dormand-Prince's and the stiff solver's)."""
    import numpy as np

    from .. import PDGravity, Reference, TwoLinkArm
    from ..simulate.batch import simulate_batch

    arm = TwoLinkArm()
    ctrl = PDGravity(arm, Kp=10.0, Kv=5.0)
    ref = Reference.setpoint([0.5, 0.2])
    simulate_batch(arm, ctrl, ref, q0=np.zeros((2, 2)), t_final=0.01).results()
    simulate_batch(arm, ctrl, ref, q0=np.zeros((2, 2)), t_final=0.01, mode="stiff")  # its stiff runner
