"""manipctl check: Properties 1-4, numerically, on any robot."""

from __future__ import annotations

from rich.table import Table

from ..errors import InputError
from .common import EXIT_FAILED, EXIT_OK, command, console, option, positive_int

#: the robots --robot names besides a URDF path (robots.urdf.EXAMPLES and the chapter's arm)
TWO_LINK_URDF = "two-link-urdf"


def add(sub) -> None:
    from ..robots.urdf import EXAMPLES

    c = command(
        sub,
        "check",
        run,
        help="check Properties 1-4 of the arm numerically",
        description="Verify Properties 1-4 (M symmetric positive definite, Mdot - 2C skew, the "
        "regressor identities) at random states, on the chapter's arm and on random valid arms. "
        "Prints the worst residuals; exits 1 if any identity fails.",
    )
    option(
        c,
        "--states",
        positive_int,
        metavar="N",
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
        help=f"check this robot instead: {', '.join((TWO_LINK_URDF, *EXAMPLES))} or a URDF path "
        "(needs --tip); also prints its standard and base parameter counts p and p_b",
    )
    c.add_argument("--tip", metavar="FRAME", help="the tip frame of a URDF given by path")


def robot_from_args(args):
    """The robot --robot (and --tip) name."""
    from ..robots.urdf import EXAMPLES, UrdfRobot

    if args.robot == TWO_LINK_URDF:
        return UrdfRobot.two_link()
    if args.robot in EXAMPLES:
        return UrdfRobot.from_example(args.robot)
    from pathlib import Path

    looks_like_a_path = args.robot.endswith((".urdf", ".xml")) or "/" in args.robot
    if not (looks_like_a_path or Path(args.robot).is_file()):
        raise InputError(
            f"--robot: expected one of {', '.join((TWO_LINK_URDF, *EXAMPLES))} or a URDF file, "
            f"got {args.robot!r}"
        )
    if not args.tip:
        raise InputError("--tip: a URDF given by path needs its tip frame")
    return UrdfRobot.from_urdf(args.robot, tip=args.tip)


def run(args) -> int:
    import numpy as np

    from ..robots import TwoLinkArm
    from ..robots.checks import check_properties, random_two_link_arm

    if args.tip and not args.robot:
        raise InputError("--tip: names the tip frame of --robot URDF; give --robot too")
    if args.random_arms < 0:
        raise InputError(f"--random-arms: expected an integer >= 0, got {args.random_arms}")
    rng = np.random.default_rng(args.seed)
    base = None
    if args.robot:
        robot = robot_from_args(args)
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
