"""manipctl stability: the approximate-Jacobian condition (Eq. 56-68), Fig. 7."""

from __future__ import annotations

from rich.table import Table

from ..errors import InputError
from .common import (
    EXIT_FAILED,
    EXIT_OK,
    add_out,
    command,
    console,
    option,
    positive_float,
    positive_int,
    progress_bar,
)


def add(sub) -> None:
    st = command(
        sub,
        "stability",
        run,
        help="the approximate-Jacobian stability condition: Fig. 7 with a simulated overlay",
        description="Compute the constants of Eq. 56-68 over the region Ω, draw Fig. 7 (the "
        "allowable Jacobian error γ against the gains ratio a, K_v = k_v I, K_p = a k_v I) for the "
        "chapter's condition (in m and in mm), the full proof and the unit-invariant optimal-Young "
        "form, and overlay a grid of simulated runs of Eq. 55 with Ĵ from wrong link lengths "
        "(L1 (1 + e), L2 (1 - e)). Writes DIR/fig7.png and DIR/stability.json, prints the γ of "
        "each built-in Ĵ. Exits 1 if a run that the condition calls stable fails.",
    )
    add_out(st)
    option(st, "--kv", positive_float, default=50.0, help="k_v in N s/m (default: 50)")
    option(
        st,
        "--grid-a",
        positive_int,
        metavar="N",
        default=30,
        help="gains ratios a, log-spaced over [0.1, 20] (default: 30)",
    )
    option(
        st,
        "--grid-e",
        positive_int,
        metavar="N",
        default=40,
        help="length errors e over [0, 1.2] (default: 40); N_a x N_e runs in all",
    )
    st.add_argument(
        "--q2",
        metavar=("MIN", "MAX"),
        nargs=2,
        type=positive_float("--q2"),
        default=(1.0, 2.2),
        help="the region Ω: |q2| in [MIN, MAX] rad, q1 free (default: 1.0 2.2)",
    )


def run(args) -> int:

    import numpy as np

    from ..control.approx_jacobian import ApproxJacobian
    from ..io.readers import check_count
    from ..robots import TwoLinkArm
    from ..scenarios import builtin_names, load_scenario
    from ..simulate import stability as st
    from ..viz.plots import plot_fig7

    #: a grid of simulated runs takes about 5 ms a run on one core: a million is hours
    check_count(args.grid_a * args.grid_e, "--grid-a x --grid-e", limit=10**6, unit="runs")
    lo, hi = args.q2
    if not lo < hi:
        raise InputError(f"--q2: expected MIN < MAX, got {lo:g} {hi:g}")
    if hi > np.pi:
        raise InputError(f"--q2: |q2| is an angle in [0, pi] rad, got MAX = {hi:g}")
    region = st.Region(q2_abs=(lo, hi))
    plant = TwoLinkArm()
    from ..io.writers import output_folder, write_json

    out = output_folder(args.out)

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
    with progress_bar(" runs") as progress:
        task = progress.add_task("empirical Fig. 7", total=len(a_values) * len(e_values))
        data = st.analyse(
            plant, args.kv, a_values, e_values, region,
            progress=lambda: progress.advance(task),
        )  # fmt: skip
    data["builtin"] = builtin
    fig = plot_fig7(data, out / "fig7.png")
    write_json(out / "stability.json", data)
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
