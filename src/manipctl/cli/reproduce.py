"""manipctl reproduce: every built-in scenario, one report."""

from __future__ import annotations

from .common import add_out, add_t_final, command, print_claims, progress_bar


def add(sub) -> None:
    rep = command(
        sub,
        "reproduce",
        run,
        help="run every built-in scenario and write a report",
        description="Run every built-in scenario, write DIR/NAME/ for each and DIR/report.md "
        "with every figure and one claims table, and print that table.",
    )
    add_out(rep)
    add_t_final(
        rep,
        "override every scenario's simulated time (s); claims at later times are "
        "shown as not evaluated",
    )


def run(args) -> int:
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

    from ..figcache import cached_figures, digest
    from ..report import write_report
    from ..results import output_folder
    from ..runner import run_scenario
    from ..scenarios import builtin_names, load_scenario

    out = output_folder(args.out, create=False)
    names = builtin_names()
    overrides = {"t_final": args.t_final} if args.t_final else {}
    cache: dict = {}
    results, figures, scenarios = {}, {}, {}
    with progress_bar() as progress:
        task = progress.add_task("reproduce", total=len(names))
        # figures are most of the time: draw them in worker processes while the next
        # scenarios simulate
        workers = max(1, min(4, os.cpu_count() or 1))
        pending, saved = {}, []
        # saving compresses the arrays (zlib runs without the GIL): a thread does it
        # while the next scenario simulates
        # the integrators release the GIL: one simulating thread per core (at most 4);
        # every run is independent, so the results are those of one thread
        def simulated(name):
            sc = load_scenario(name)
            return sc, run_scenario(sc, _cache=cache, **overrides)

        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool, \
                ThreadPoolExecutor(1) as saver, ThreadPoolExecutor(workers) as sims:  # fmt: skip
            runs = [sims.submit(simulated, name) for name in names]
            for name, fut in zip(names, runs, strict=True):
                progress.update(task, description=f"reproduce: {name}")
                sc, res = fut.result()
                scenarios[name], results[name] = sc, res
                d = out / sc.name
                saved.append(saver.submit(res.save, d))
                plant = sc.plant if sc.plant.has("planar_links") else None  # arm snapshots
                # figures of an identical run are kept (figcache): no plotting, no worker
                key = digest(res, plant, sc.figures)
                hit = cached_figures(d, key)
                if hit is not None:
                    figures[name] = hit
                else:
                    from ..plots import scenario_figures

                    pending[name] = pool.submit(scenario_figures, res, plant, d, sc.figures, key)
                progress.advance(task)
            progress.update(task, description="reproduce: figures")
            for fut in saved:
                fut.result()  # a save that failed raises here
            for name, fut in pending.items():
                figures[name] = fut.result()
    report = write_report(out, results, figures, scenarios)
    return print_claims(results, f"wrote {report}")
