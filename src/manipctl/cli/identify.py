"""manipctl excite and manipctl identify: excitation design and parameter identification."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..errors import InputError
from .common import (
    EXIT_OK,
    command,
    console,
    option,
    positive_float,
    positive_int,
    progress_bar,
    warn,
)


def _robot_options(c, what: str) -> None:
    from ..robots.urdf import EXAMPLES

    c.add_argument("--robot", metavar="NAME_OR_URDF", required=True,
                   help=f"{what}: {', '.join(('two-link-urdf', *EXAMPLES))} or a URDF path "
                   "(needs --tip)")  # fmt: skip
    c.add_argument("--tip", metavar="FRAME", help="the tip frame of a URDF given by path")


def add(sub) -> None:
    e = command(
        sub,
        "excite",
        run_excite,
        help="design an excitation trajectory for identification",
        description="A finite Fourier series per joint (Swevers et al. 1997) whose coefficients "
        "and offsets minimize the condition number of the stacked base regressor, scaled into "
        "the joint position limits (from the URDF, shrunk by --margin), velocity limits (URDF, or "
        "--max-vel) and acceleration limits (--max-acc). Writes OUT (TOML): the design and a "
        "scenario [reference] table; a scenario uses it with [reference] kind = \"file\", "
        "path = \"OUT\". Prints its condition number beside random series in the same limits.",
    )
    _robot_options(e, "the arm")
    e.add_argument("--out", metavar="TRAJ.toml", required=True, help="the file to write")
    option(e, "--harmonics", positive_int, metavar="N", default=5,
           help="Fourier terms per joint (default 5)")  # fmt: skip
    option(e, "--period", positive_float, metavar="S", default=10.0,
           help="period of the series in seconds (default 10)")  # fmt: skip
    option(e, "--iterations", positive_int, metavar="K", default=30,
           help="L-BFGS-B iterations (default 30; each costs about 0.5 s on a 7-joint arm)")  # fmt: skip
    option(e, "--max-vel", positive_float, metavar="RAD_S",
           help="one velocity limit for every joint (default: the URDF's)")  # fmt: skip
    option(e, "--max-acc", positive_float, metavar="RAD_S2", default=10.0,
           help="acceleration limit for every joint (default 10 rad/s^2; a URDF states none)")  # fmt: skip
    e.add_argument("--margin", type=float, default=0.05,
                   help="fraction of each joint's range kept free at both ends (default 0.05)")
    e.add_argument("--seed", type=int, default=0, help="random seed (default 0)")

    i = command(
        sub,
        "identify",
        run_identify,
        help="identify an arm's base parameters from recorded data",
        description="Read RUN_OR_CSV (a run saved by `manipctl run`, or a CSV with the header "
        "t, q1..qn, u1..un and optionally dq1..dqn), filter q, dq and u with one zero-phase "
        "low-pass, differentiate, and estimate the base parameters by weighted least squares "
        "(with their relative standard deviations and the regressor's condition number) and a "
        "physically consistent estimate (log-Cholesky: every mass positive, every inertia "
        "physical). --out DIR writes identified.json (read back by mc.load_identified) and "
        "report.md with the torque predicted against the measured one on --validate data, or on "
        "the last --holdout of the data, which the fit then leaves out.",
    )
    i.add_argument("data", metavar="RUN_OR_CSV", help="a saved run's folder or a CSV file")
    _robot_options(i, "the arm whose parameters are identified (its joint count must match)")
    i.add_argument("--validate", metavar="RUN_OR_CSV",
                   help="other data to predict, e.g. another trajectory (default: the last "
                   "--holdout of the data, kept out of the fit)")  # fmt: skip
    i.add_argument("--holdout", type=float, default=None, metavar="F",
                   help="without --validate: the fraction at the end of the data held out of the "
                   "fit and predicted (default 0.25; 0 fits everything and predicts nothing)")  # fmt: skip
    option(i, "--cutoff", positive_float, metavar="HZ", default=10.0,
           help="low-pass cut-off in Hz (default 10)")  # fmt: skip
    i.add_argument("--no-consistent", action="store_true",
                   help="skip the physically consistent estimate")
    i.add_argument("--friction", choices=("viscous", "coulomb"), default="viscous",
                   help="the joint friction identified: viscous Fv dq (the default), or coulomb: "
                   "also Fc tanh(dq / v_s), each joint's width v_s fitted (--coulomb-width)")  # fmt: skip
    option(i, "--coulomb-width", positive_float, metavar="RAD_S", default=None,
           help="with --friction coulomb: every joint's v_s fixed at this (rad/s) instead of "
           "fitted per joint from the data")  # fmt: skip
    i.add_argument("--armature", action="store_true",
                   help="also identify each joint's rotor inertia (added to M's diagonal)")
    i.add_argument("--payload", action="store_true",
                   help="identify only a payload's 10 parameters at --frame on the known arm (its URDF, "
                   "or --model): mass, centre of mass and inertia, physically consistent; --out writes "
                   "payload.json")  # fmt: skip
    i.add_argument("--model", metavar="DIR",
                   help="with --payload: the arm's model from an earlier identify --out DIR (its "
                   "identified.json, friction included) instead of the URDF's")  # fmt: skip
    i.add_argument("--frame", metavar="FRAME",
                   help="with --payload: the frame its values are given in (default: the robot's tip "
                   "frame; Franka's setLoad wants the flange, panda_link8)")  # fmt: skip
    i.add_argument("--export", choices=("ur", "franka"),
                   help="with --payload: print the values as the vendor's API takes them (UR "
                   "set_target_payload, Franka setLoad)")  # fmt: skip
    i.add_argument("--out", metavar="DIR", help="write identified.json, report.md and a figure")


def run_excite(args) -> int:
    import numpy as np

    from ..identification import Limits, design_excitation
    from ..io.writers import output_folder, write_atomic
    from .check import robot_from_args

    if not 0 <= args.margin < 0.5:
        raise InputError(f"--margin: expected a fraction in [0, 0.5), got {args.margin}")
    if args.seed < 0:
        raise InputError(f"--seed: expected an integer >= 0, got {args.seed}")
    robot = robot_from_args(args)
    limits = Limits.of(robot, velocity=args.max_vel, acceleration=args.max_acc,
                       margin=args.margin)  # fmt: skip
    out = Path(args.out)
    if out.suffix != ".toml":
        raise InputError(f"--out: expected a .toml file, got {args.out!r}")
    if out.is_dir():
        raise InputError(f"--out: {args.out!r} is a folder, expected a .toml file to write")
    with progress_bar(" iterations") as bar:
        task = bar.add_task("excitation", total=args.iterations)
        ex = design_excitation(
            robot, harmonics=args.harmonics, period=args.period, limits=limits,
            iterations=args.iterations, seed=args.seed,
            progress=lambda f: bar.update(task, completed=round(f * args.iterations)),
        )  # fmt: skip
        bar.update(task, completed=args.iterations)  # (the search may converge sooner)
    write_atomic(output_folder(out.parent) / out.name, dataclasses.replace(ex, robot=args.robot).toml())
    console.print(
        f"{args.robot}: cond {ex.cond:.4g} over {ex.samples} points of one {args.period:g} s "
        f"period; random Fourier series in the same limits: median {np.median(ex.random_cond):.4g} "
        f"(min {ex.random_cond.min():.4g}, {len(ex.random_cond)} series): {ex.improvement:.2f}x "
        f"better. Wrote {out}"
    )
    return EXIT_OK


def run_identify(args) -> int:
    import numpy as np

    from ..identification import Recording, identify
    from .check import robot_from_args

    for key in ("model", "frame", "export"):
        if getattr(args, key) is not None and not args.payload:
            raise InputError(f"--{key}: goes with --payload")
    if args.payload:  # the payload's 10 parameters on the known arm: none of the arm's options
        given = [f"--{k.replace('_', '-')}" for k in ("validate", "holdout", "armature", "no_consistent")
                 if getattr(args, k) not in (None, False)]  # fmt: skip
        given += ["--friction"] if args.friction != "viscous" else []
        given += ["--coulomb-width"] if args.coulomb_width is not None else []
        if given:
            raise InputError(f"{given[0]}: not with --payload (it identifies only the payload's 10 "
                             "parameters on the known arm)")  # fmt: skip
    if args.holdout is not None and args.validate:
        raise InputError("--holdout: not with --validate (the --validate data are predicted; nothing "
                         "is held out of the fit)")  # fmt: skip
    if args.coulomb_width is not None and args.friction != "coulomb":
        raise InputError("--coulomb-width: goes with --friction coulomb")
    holdout = 0.25 if args.holdout is None else args.holdout
    data = Recording.load(args.data)
    if data.filled:
        warn(f"{args.data}: {data.filled} samples filled in where the run missed cycles "
             "(q and dq interpolated, u held)")  # fmt: skip
    robot = robot_from_args(args)
    if args.payload:
        return _run_payload(args, data, robot)
    val = Recording.load(args.validate) if args.validate else None
    res = identify(data, robot, cutoff_hz=args.cutoff, consistent=not args.no_consistent,
                   validation=val, holdout=0.0 if val is not None else holdout,
                   friction=args.friction, armature=args.armature,
                   coulomb_width="fit" if args.coulomb_width is None else args.coulomb_width)  # fmt: skip
    good = int(np.sum(res.rel_std < 0.01))
    console.print(
        f"{args.robot}: {len(res.beta)} base parameters from {res.samples} samples "
        f"(decimated by {res.settings['decimate']}); condition number {res.cond:.4g}; "
        f"{good} with relative standard deviation below 1 %"
    )
    if res.validation:
        for key in ("base", "consistent"):
            if key in res.validation:
                e = res.validation[key]["relative_rms_error"]
                console.print(f"  {key} estimate: RMS torque error {100 * e:.3g} % of the RMS torque "
                              f"on {res.validation['source']}")  # fmt: skip
    if args.out:
        d = res.save(args.out)
        write_report(res, d)
        console.print(f"wrote {d / 'identified.json'} and {d / 'report.md'}")
    return EXIT_OK


def _run_payload(args, data, robot) -> int:
    import numpy as np

    from ..identification import identify_payload, load_identified

    if args.model:
        robot = load_identified(args.model, robot)
    pl = identify_payload(data, robot, frame=args.frame, cutoff_hz=args.cutoff)
    c, cs = pl.com * 1000, pl.com_std * 1000
    console.print(
        f"{args.robot}: payload at {pl.frame} from {pl.samples} samples: mass {pl.mass:.4g} kg "
        f"(std {pl.mass_std:.2g}), centre of mass [{', '.join(f'{x:.2f}' for x in c)}] mm "
        f"(std [{', '.join(f'{x:.2g}' for x in cs)}]), inertia about it diag "
        f"[{', '.join(f'{x:.3g}' for x in np.diag(pl.inertia))}] kg m^2; condition number {pl.cond:.4g}"
    )
    if args.export:
        print(pl.export(args.export))
    if args.out:
        d = pl.save(args.out)
        console.print(f"wrote {d / 'payload.json'}")
    return EXIT_OK


def write_report(res, d: Path) -> None:
    """report.md: the estimates with their statistics, and the validation figure."""
    import numpy as np

    from ..io.writers import write_atomic, write_json

    lines = [
        "# Identified parameters",
        "",
        f"Data: {res.settings['source']}; {res.samples} samples after filtering "
        f"(zero-phase Butterworth, order {res.settings['order']}, {res.settings['cutoff_hz']:g} Hz) "
        f"and decimation by {res.settings['decimate']}; condition number of the weighted base "
        f"regressor {res.cond:.4g}.",
        "",
        "| base parameter | WLS | std | rel. std | consistent |",
        "|---|---|---|---|---|",
    ]
    cons = res.beta_consistent if res.beta_consistent is not None else [float("nan")] * len(res.beta)
    for nm, b, s, r, c in zip(res.names, res.beta, res.std, res.rel_std, cons, strict=True):
        lines.append(f"| {nm} | {b:.6g} | {s:.3g} | {100 * r:.3g} % | {c:.6g} |")
    kinds = [k for k in ("viscous", "coulomb", "armature") if any(k in row or f"{k}_consistent" in row
                                                                  for row in res.friction_table())]  # fmt: skip
    units = {"viscous": "N m s/rad", "coulomb": "N m", "armature": "kg m^2"}
    lines += ["", "## Joint friction", "",
              "| joint | " + " | ".join(f"{k} ({units[k]}) | std | consistent" for k in kinds) + " |",
              "|---|" + "---|---|---|" * len(kinds)]  # fmt: skip
    for row in res.friction_table():
        cells = []
        for k in kinds:
            cells += [f"{row[k]:.5g}" if k in row else "(combined)", f"{row[k + '_std']:.2g}" if k in row else "",
                      f"{row[k + '_consistent']:.5g}" if k + "_consistent" in row else ""]  # fmt: skip
        lines.append(f"| {row['joint']} | " + " | ".join(cells) + " |")
    if "coulomb_width" in res.settings:
        how = ("fitted per joint (a 1-D search on the weighted residual)" if res.settings["coulomb_width_fitted"]
               else "fixed (--coulomb-width)")  # fmt: skip
        widths = ", ".join(f"{row['joint']} {row['coulomb_width']:.3g}" for row in res.friction_table())
        lines += ["", f"Coulomb width v_s of tanh(dq / v_s), {how}, rad/s: {widths}."]
    if res.validation:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        v = dict(res.validation, **res.validation_series)
        n = v["measured"].shape[1]
        fig, axes = plt.subplots(n, 1, figsize=(8, 1.6 * n), sharex=True)
        for j, ax in enumerate(np.atleast_1d(axes)):
            ax.plot(v["t"], v["measured"][:, j], lw=0.8, label="measured")
            ax.plot(v["t"], v["predicted"][:, j], lw=0.8, ls="--", label="predicted")
            ax.set_ylabel(f"u{j + 1} (N m)")
        np.atleast_1d(axes)[0].legend(loc="upper right")
        np.atleast_1d(axes)[-1].set_xlabel("t (s)")
        fig.tight_layout()
        fig.savefig(d / "validation.png", dpi=90)
        plt.close(fig)
        lines += ["", f"## Validation on {v['source']}", ""]
        for key in ("base", "consistent"):
            if key in v:
                e = v[key]["relative_rms_error"]
                lines.append(f"- {key} estimate: RMS error {100 * e:.3g} % of the RMS torque")
        lines += ["", "![predicted against measured torque](validation.png)"]
        write_json(d / "validation.json", res.validation)
    write_atomic(d / "report.md", "\n".join(lines) + "\n")

