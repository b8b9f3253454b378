"""manipctl run: one scenario, its files and its claims."""

from __future__ import annotations

from ..scenarios.runner import PLANTS
from ..simulate.integrators import MODES, PLANT_SCHEMES
from .common import (
    add_out,
    add_t_final,
    command,
    console,
    option,
    positive_float,
    print_claims,
    progress_bar,
    save,
    warn,
)


def add(sub) -> None:
    r = command(
        sub,
        "run",
        run,
        help="run one scenario and check its claims",
        description="Run a built-in scenario or a TOML file. Writes DIR/NAME/trajectory.npz, "
        "metrics.json and PNG figures, prints the claims table.",
    )
    r.add_argument(
        "scenario",
        metavar="NAME_OR_FILE",
        help="a built-in name (see `manipctl list`) or a .toml path",
    )
    add_out(r)
    add_t_final(
        r,
        "simulated time in s (default: the scenario's)",
    )
    r.add_argument("--mode", choices=MODES, help="integrator (default: the scenario's)")
    r.add_argument(
        "--plant-scheme",
        choices=PLANT_SCHEMES,
        help="the plant between a digital controller's samples (--mode zoh): rk4 (u held, "
        "RK4 sub-steps), adaptive (u held, error-controlled steps), implicit (the law's "
        "stiffness and damping act within the period: stable wherever the continuous loop "
        "is), semi-implicit (the same, one linearly implicit Euler step), euler (u held, "
        "symplectic Euler, the joint damping implicit on a URDF arm, as Drake's discrete plant: "
        "the cheapest, first order); default: the scenario's, else rk4",
    )
    r.add_argument(
        "--plant",
        choices=PLANTS,
        default=PLANTS[0],
        help="the plant: the scenario's own (default), the chapter's arm from its URDF, or "
        "MuJoCo (the chapter's arm from the shipped MJCF, a URDF arm such as the Panda from "
        "its URDF; a digital controller at --rate-hz)",
    )
    option(
        r,
        "--rate-hz",
        positive_float,
        metavar="HZ",
        help="controller rate for --mode rk4/zoh and --plant mujoco (default: 1000)",
    )
    r.add_argument("--no-plots", action="store_true", help="skip the figures")


def run(args) -> int:
    from ..io.writers import output_folder
    from ..scenarios import load_scenario
    from ..scenarios.runner import run_scenario

    out = output_folder(args.out, create=False)  # before any work: a bad --out is one line, not a lost run
    scenario = load_scenario(args.scenario)
    overrides = {"t_final": args.t_final, "mode": args.mode, "rate_hz": args.rate_hz,
                 "plant_scheme": args.plant_scheme}  # fmt: skip
    overrides = {k: v for k, v in overrides.items() if v is not None}
    with progress_bar(" s") as bar:
        t_final = overrides.get("t_final", scenario.sim["t_final"])
        task = bar.add_task(f"simulate {scenario.name}", total=t_final)
        res = run_scenario(
            scenario,
            plant=args.plant,
            progress=lambda f: bar.update(task, completed=round(f * t_final, 2)),
            **overrides,
        )
    # each plant, mode and scheme its own folder: pd-gravity, pd-gravity@mujoco,
    # pd-gravity@zoh, pd-gravity@zoh@implicit
    parts = (args.plant if args.plant != PLANTS[0] else None, args.mode, args.plant_scheme)
    tag = "@".join(v for v in parts if v)
    folder = f"{scenario.name}@{tag}" if tag else scenario.name
    save(res, scenario, out, not args.no_plots, folder=folder)
    console.print(f"{scenario.name}: {res.status}: {res.message}; wrote {out / folder}")
    for w in res.info.get("warnings", []):
        warn(w)
    return print_claims({scenario.name: res})
