"""The manipctl command line.

Exit codes: 0 every claim holds; 1 a claim failed or a run diverged; 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

# piped output gets 120 columns (rich would use 80 and wrap the claims table)
console = Console(highlight=False, width=None if sys.stdout.isatty() else 120)
err_console = Console(stderr=True, highlight=False)


def _error(message: str) -> None:
    """Bad input: one plain line on stderr (no wrapping, no markup)."""
    print(f"manipctl: error: {' '.join(message.split())}", file=sys.stderr)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line and exit 2, as for every bad input
        _error(f"{message} (see {self.prog} --help)")
        raise SystemExit(EXIT_BAD_INPUT)


def _positive_float(name):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name}: expected a positive number, got {text!r}"
            ) from None
        if not v > 0 or v == float("inf"):
            raise argparse.ArgumentTypeError(f"{name}: expected a positive number, got {text!r}")
        return v

    return parse


def _positive_int(name):
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name}: expected a positive integer, got {text!r}"
            ) from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"{name}: expected a positive integer, got {text!r}")
        return v

    return parse


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="manipctl",
        description="Lyapunov-based motion control of robot manipulators: simulate the chapter's "
        "controllers, check them against the theory, reproduce its experiments.",
        epilog="Exit codes: 0 every claim holds, 1 a claim failed or a run diverged, 2 bad input.",
    )
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sub.add_parser(
        "list",
        help="list the built-in scenarios",
        description="List the built-in scenarios with their law and chapter figures.",
    )

    r = sub.add_parser(
        "run",
        help="run one scenario and check its claims",
        description="Run a built-in scenario or a TOML file. Writes DIR/NAME/trajectory.npz, "
        "metrics.json and PNG figures, prints the claims table.",
    )
    r.add_argument(
        "scenario",
        metavar="NAME_OR_FILE",
        help="a built-in name (see `manipctl list`) or a .toml path",
    )
    r.add_argument(
        "--out", metavar="DIR", default="results", help="output folder (default: results)"
    )
    r.add_argument(
        "--t-final",
        metavar="T",
        type=_positive_float("--t-final"),
        help="simulated time in s (default: the scenario's)",
    )
    r.add_argument(
        "--mode", choices=("adaptive", "rk4", "zoh"), help="integrator (default: the scenario's)"
    )
    r.add_argument(
        "--plant",
        choices=("builtin", "urdf", "mujoco"),
        default="builtin",
        help="the plant: the scenario's own (default), the chapter's arm from its URDF, or "
        "MuJoCo with the shipped MJCF (a digital controller at --rate-hz)",
    )
    r.add_argument(
        "--rate-hz",
        metavar="HZ",
        type=_positive_float("--rate-hz"),
        help="controller rate for --mode rk4/zoh and --plant mujoco (default: 1000)",
    )
    r.add_argument("--no-plots", action="store_true", help="skip the figures")

    rep = sub.add_parser(
        "reproduce",
        help="run every built-in scenario and write a report",
        description="Run every built-in scenario, write DIR/NAME/ for each and DIR/report.md "
        "with every figure and one claims table, and print that table.",
    )
    rep.add_argument(
        "--out", metavar="DIR", default="results", help="output folder (default: results)"
    )
    rep.add_argument(
        "--t-final",
        metavar="T",
        type=_positive_float("--t-final"),
        help="override every scenario's simulated time (s); claims at later times then fail",
    )

    c = sub.add_parser(
        "check",
        help="check Properties 1-4 of the arm numerically",
        description="Verify Properties 1-4 (M symmetric positive definite, Mdot - 2C skew, the "
        "regressor identities) at random states, on the chapter's arm and on random valid arms. "
        "Prints the worst residuals; exits 1 if any identity fails.",
    )
    c.add_argument(
        "--states",
        metavar="N",
        type=_positive_int("--states"),
        default=200,
        help="random states per arm (default: 200)",
    )
    c.add_argument(
        "--random-arms",
        metavar="K",
        type=int,
        default=20,
        help="random valid two-link arms to check besides Table 1 (default: 20)",
    )
    c.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    c.add_argument(
        "--robot",
        metavar="NAME_OR_URDF",
        help="check this robot instead: two-link-urdf, panda, ur5 or a URDF path (needs --tip); "
        "also prints its standard and base parameter counts p and p_b",
    )
    c.add_argument("--tip", metavar="FRAME", help="the tip frame of a URDF given by path")

    sw = sub.add_parser(
        "sweep",
        help="many runs over parameter distributions and gain grids, resumable",
        description="Run a sweep spec (a built-in name: gain-tradeoff, robustness, fig7-empirical; or a "
        "TOML path). Writes DIR/chunks/ as it goes (atomically: a killed sweep resumes where it "
        "stopped, with the same result), then DIR/runs.parquet, DIR/summary.json and figures "
        "(histograms; heat maps over 2-D grids).",
    )
    sw.add_argument("spec", metavar="SPEC", help="a built-in sweep name or a .toml path")
    sw.add_argument(
        "--out", metavar="DIR", required=True, help="output folder (reuse it to resume)"
    )
    sw.add_argument(
        "--dask",
        metavar="WHERE",
        help="run the chunks on dask: 'local' (a LocalCluster of 2 workers) or tcp://HOST:PORT",
    )

    st = sub.add_parser(
        "stability",
        help="the approximate-Jacobian stability condition: Fig. 7 with a simulated overlay",
        description="Compute the constants of Eq. 56-68 over the region Ω, draw Fig. 7 (the "
        "allowable Jacobian error γ against the gains ratio a, K_v = k_v I, K_p = a k_v I) for the "
        "chapter's condition (in m and in mm), the full proof and the unit-invariant optimal-Young "
        "form, and overlay a grid of simulated runs of Eq. 55 with Ĵ from wrong link lengths "
        "(L1 (1 + e), L2 (1 - e)). Writes DIR/fig7.png and DIR/stability.json, prints the γ of "
        "each built-in Ĵ. Exits 1 if a run that the condition calls stable fails.",
    )
    st.add_argument(
        "--out", metavar="DIR", default="results", help="output folder (default: results)"
    )
    st.add_argument(
        "--kv",
        type=_positive_float("--kv"),
        default=50.0,
        help="k_v in N s/m (default: 50)",
    )
    st.add_argument(
        "--grid-a",
        metavar="N",
        type=_positive_int("--grid-a"),
        default=30,
        help="gains ratios a, log-spaced over [0.1, 20] (default: 30)",
    )
    st.add_argument(
        "--grid-e",
        metavar="N",
        type=_positive_int("--grid-e"),
        default=40,
        help="length errors e over [0, 1.2] (default: 40); N_a x N_e runs in all",
    )
    st.add_argument(
        "--q2",
        metavar=("MIN", "MAX"),
        nargs=2,
        type=_positive_float("--q2"),
        default=(1.0, 2.2),
        help="the region Ω: |q2| in [MIN, MAX] rad, q1 free (default: 1.0 2.2)",
    )
    return p


def _progress(unit: str = "", *extra, transient: bool = True) -> Progress:
    """The progress bar of long commands (on stderr): done/total, elapsed, time left."""
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}" + unit),
        *extra,
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        transient=transient,
    )


def expects_failure(res) -> bool:
    """Whether the scenario claims that this run diverges (a ``diverges`` claim)."""
    return any(c.get("kind") == "diverges" for c in res.metrics.get("claims", {}).values())


def _claims_table(results: dict) -> tuple[Table, bool]:
    from .report import claim_rows

    t = Table(title="claims")
    t.add_column("scenario", no_wrap=True)
    for col in ("claim", "value", "threshold", "passed"):
        t.add_column(col)
    ok = True
    for row in claim_rows(results):
        ok &= row[4]
        t.add_row(row[0], row[1], row[2], row[3], "[green]yes[/]" if row[4] else "[red]NO[/]")
    return t, ok


def _save(res, scenario, out: Path, plots: bool) -> dict:
    from .plots import scenario_figures

    d = res.save(out / scenario.name)
    return scenario_figures(res, scenario.plant, d, scenario.figures) if plots else {}


def cmd_list(args) -> int:
    from .scenarios import builtin_names, load_scenario

    t = Table(title="built-in scenarios")
    t.add_column("name", no_wrap=True)
    for col in ("law", "figures", "title"):
        t.add_column(col)
    for name in builtin_names():
        sc = load_scenario(name)
        t.add_row(name, f"{sc.law} ({sc.controller().equation})", sc.figures, sc.title)
    console.print(t)
    return EXIT_OK


def cmd_run(args) -> int:
    from .runner import run_scenario
    from .scenarios import load_scenario

    scenario = load_scenario(args.scenario)
    overrides = {"t_final": args.t_final, "mode": args.mode, "rate_hz": args.rate_hz}
    overrides = {k: v for k, v in overrides.items() if v is not None}
    res = run_scenario(scenario, plant=args.plant, **overrides)
    out = Path(args.out)
    _save(res, scenario, out, not args.no_plots)
    console.print(f"{scenario.name}: {res.status}: {res.message}; wrote {out / scenario.name}")
    table, ok = _claims_table({scenario.name: res})
    console.print(table)
    return EXIT_OK if ok and (res.ok or expects_failure(res)) else EXIT_FAILED


def cmd_reproduce(args) -> int:
    from .report import write_report
    from .runner import run_scenario
    from .scenarios import builtin_names, load_scenario

    out = Path(args.out)
    names = builtin_names()
    overrides = {"t_final": args.t_final} if args.t_final else {}
    cache: dict = {}
    results, figures, scenarios = {}, {}, {}
    with _progress() as progress:
        task = progress.add_task("reproduce", total=len(names))
        # figures are most of the time: draw them in worker processes while the next
        # scenarios simulate
        import multiprocessing
        import os
        from concurrent.futures import ProcessPoolExecutor

        from .plots import scenario_figures
        from .robots.two_link import TwoLinkArm

        workers = max(1, min(4, os.cpu_count() or 1))
        pending = {}
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            for name in names:
                progress.update(task, description=f"reproduce: {name}")
                sc = load_scenario(name)
                res = run_scenario(sc, _cache=cache, **overrides)
                scenarios[name], results[name] = sc, res
                d = res.save(out / sc.name)
                plant = sc.plant if isinstance(sc.plant, TwoLinkArm) else None  # arm snapshots
                pending[name] = pool.submit(scenario_figures, res, plant, d, sc.figures)
                progress.advance(task)
            progress.update(task, description="reproduce: figures")
            for name, fut in pending.items():
                figures[name] = fut.result()
    report = write_report(out, results, figures, scenarios)
    table, ok = _claims_table(results)
    console.print(table)
    console.print(f"wrote {report}")
    done = all(r.ok or expects_failure(r) for r in results.values())
    return EXIT_OK if ok and done else EXIT_FAILED


def cmd_check(args) -> int:
    import numpy as np

    from .robots import TwoLinkArm
    from .robots.checks import check_properties, random_two_link_arm

    if args.random_arms < 0:
        from .scenarios import ScenarioError

        raise ScenarioError(f"--random-arms: expected an integer >= 0, got {args.random_arms}")
    rng = np.random.default_rng(args.seed)
    base = None
    if args.robot:
        from .robots.urdf import UrdfError, UrdfRobot
        from .scenarios import ScenarioError

        try:
            if args.robot == "two-link-urdf":
                robot = UrdfRobot.two_link()
            elif args.robot in ("panda", "ur5"):
                robot = UrdfRobot.from_example(args.robot)
            else:
                if not args.tip:
                    raise ScenarioError("--tip: a URDF given by path needs its tip frame")
                robot = UrdfRobot.from_urdf(args.robot, tip=args.tip)
        except UrdfError as exc:
            raise ScenarioError(str(exc)) from None
        arms = [(args.robot, robot)]
        base = robot.base_parameters()
    else:
        arms = [("Table 1", TwoLinkArm())] + [
            (f"random arm {i + 1}", random_two_link_arm(rng)) for i in range(args.random_arms)
        ]
    reports = [
        (label, check_properties(arm, args.states, seed=args.seed + i))
        for i, (label, arm) in enumerate(arms)
    ]
    first = reports[0][1]
    t = Table(
        title=f"Properties 1-4: worst relative residual over {len(arms)} arms x {args.states} states"
    )
    for col in ("property", "identity", "worst residual", "tolerance", "passed"):
        t.add_column(col)
    ok = True
    for j, row in enumerate(first.rows):
        worst = max(rep.rows[j].worst for _, rep in reports)
        passed = all(rep.rows[j].passed for _, rep in reports)
        ok &= passed
        t.add_row(
            row.property,
            row.name,
            f"{worst:.2e}",
            f"{row.tolerance:.0e}",
            "[green]yes[/]" if passed else "[red]NO[/]",
        )
    console.print(t)
    if base is not None:
        console.print(
            f"{args.robot}: n = {arms[0][1].n} joints, p = {arms[0][1].p_d} standard parameters "
            f"(10 per body + 1 damping per joint), p_b = {base.rank} base parameters "
            f"(QR with pivoting on {base.samples} random states, tolerance {base.tolerance:.1e} "
            "relative to the largest |R_ii|)"
        )
    eig = min(rep.min_eigenvalue for _, rep in reports)
    console.print(
        f"smallest eigenvalue of M: {first.min_eigenvalue:.4g} kg m^2 ({arms[0][0]}), "
        f"{eig:.4g} kg m^2 (all arms)"
    )
    for label, rep in reports:
        if not rep.passed:
            bad = ", ".join(r.name for r in rep.rows if not r.passed)
            console.print(f"[red]{label} fails:[/] {bad}")
    return EXIT_OK if ok else EXIT_FAILED


def cmd_sweep(args) -> int:
    from .scenarios import ScenarioError
    from .sweep import load_sweep, run_sweep

    if args.dask is not None and args.dask != "local" and not args.dask.startswith("tcp://"):
        raise ScenarioError(f"--dask: expected 'local' or tcp://HOST:PORT, got {args.dask!r}")
    spec = load_sweep(args.spec)
    with _progress(" runs", TextColumn("{task.fields[rate]}"), transient=False) as progress:
        task = progress.add_task(f"sweep {spec.name}", total=None, rate="")

        def tick(k, total):
            progress.update(task, total=total, advance=k)
            speed = progress.tasks[0].speed
            progress.update(task, rate=f"{speed:.0f} runs/s" if speed else "")

        summary = run_sweep(spec, args.out, dask=args.dask, progress=tick)
    t = Table(title=f"sweep {spec.name}: {summary['runs']} runs")
    t.add_column("scenario")
    t.add_column("status")
    for mname in spec.metrics:
        t.add_column(f"{mname} (median)")
    for s, d in summary["by_scenario"].items():
        t.add_row(s, ", ".join(f"{k} {v}" for k, v in d["status"].items()),
                  *(f"{d[m]['median']:.3g}" if m in d else "-" for m in spec.metrics))  # fmt: skip
    console.print(t)
    console.print(f"wrote {args.out}")
    return EXIT_OK


def cmd_stability(args) -> int:
    import json

    import numpy as np

    from . import stability as st
    from .control.approx_jacobian import ApproxJacobian
    from .plots import plot_fig7
    from .robots import TwoLinkArm
    from .scenarios import ScenarioError, builtin_names, load_scenario

    lo, hi = args.q2
    if not lo < hi:
        raise ScenarioError(f"--q2: expected MIN < MAX, got {lo:g} {hi:g}")
    region = st.Region(q2_abs=(lo, hi))
    plant = TwoLinkArm()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    # the γ of every built-in Ĵ, and what the condition says at its gains
    t = Table(
        title=f"built-in Ĵ: γ over Ω (|q2| in [{lo:g}, {hi:g}] rad) and the condition at their gains"
    )
    for col in (
        "scenario",
        "Ĵ",
        "γ (m)",
        "a (1/s)",
        "allowed: chapter",
        "full",
        "young",
        "certified",
    ):
        t.add_column(col)
    builtin = []
    for name in builtin_names():
        sc = load_scenario(name)
        ctrl = sc.controller()
        if not isinstance(ctrl, ApproxJacobian):
            continue
        c = st.constants(sc.plant, ctrl.model.jacobian, region, ctrl.sat)
        kv = float(np.linalg.eigvalsh(ctrl.Kv).max())
        a = float(np.linalg.eigvalsh(ctrl.Kp).max()) / kv
        allowed = {f: st.allowable_gamma(c, a, kv, f) for f in st.FORMS}
        jh = sc.controller_args["jacobian"]
        label = f"l1 = {jh.l1:g}, l2 = {jh.l2:g}"
        builtin.append(
            {
                "scenario": name,
                "jacobian": label,
                "gamma": c.gamma,
                "a": a,
                "kv": kv,
                "damping": ctrl.damping,
                "allowed": allowed,
            }
        )
        t.add_row(name, label, f"{c.gamma:.4f}", f"{a:g}", *(f"{allowed[f]:.4f}" for f in st.FORMS))
    console.print(t)

    a_values = np.geomspace(0.1, 20, args.grid_a)
    e_values = np.linspace(0, 1.2, args.grid_e)
    with _progress(" runs") as progress:
        task = progress.add_task("empirical Fig. 7", total=len(a_values) * len(e_values))
        data = st.analyse(
            plant, args.kv, a_values, e_values, region,
            progress=lambda: progress.advance(task),
        )  # fmt: skip
    data["builtin"] = builtin
    fig = plot_fig7(data, out / "fig7.png")
    (out / "stability.json").write_text(json.dumps(data, indent=1) + "\n")
    counts = data["counts"]
    console.print(
        f"{sum(counts.values())} runs: {counts['converged']} converged, {counts['slow']} slow, "
        f"{counts['failed']} failed, {counts['left_region']} left Ω (set aside)"
    )
    for f in st.FORMS:
        r = data["conservatism"][f]
        span = f"{r[0]:.1f}-{r[1]:.1f}x conservative" if r else "no ratio"
        verdict = "[green]consistent[/]" if data["consistent"][f] else "[red]INCONSISTENT[/]"
        console.print(f"  {f}: analytic stable => converged or slow: {verdict}; {span}")
    console.print(f"wrote {fig} and {out / 'stability.json'}")
    return EXIT_OK if all(data["consistent"].values()) else EXIT_FAILED


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from .scenarios import ScenarioError

    handlers = {
        "list": cmd_list,
        "run": cmd_run,
        "reproduce": cmd_reproduce,
        "check": cmd_check,
        "stability": cmd_stability,
        "sweep": cmd_sweep,
    }
    try:
        return handlers[args.command](args)
    except ScenarioError as exc:  # bad input; anything else is a bug and shows its traceback
        _error(str(exc))
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        err_console.print("manipctl: interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
