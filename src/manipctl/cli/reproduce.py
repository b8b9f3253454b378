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


#: wall seconds per scenario of the last reproduce into a folder (it orders the next)
TIMINGS = ".timings.json"


def _timings(out) -> dict:
    import json

    try:
        doc = json.loads((out / TIMINGS).read_text())
    except (OSError, ValueError):
        return {}
    if not isinstance(doc, dict):
        return {}
    return {k: float(v) for k, v in doc.items() if isinstance(v, (int, float))}


def run(args) -> int:
    import dataclasses
    import multiprocessing
    import os
    import time
    from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, as_completed

    from ..io.writers import output_folder, write_json
    from ..scenarios import builtin_names, load_scenario
    from ..scenarios.runner import run_scenario
    from ..viz.figcache import cached_figures, digest
    from ..viz.report import write_report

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
        pending = {}
        # saving writes the arrays (file I/O runs without the GIL): a thread does it
        # while the next scenario simulates
        # the integrators release the GIL: one simulating thread per core (at most 4);
        # every run is independent, so the results are those of one thread
        def save_then_draw(res, d, plant, tag, key):
            """Save the run (the folder replaced whole), then its figures: kept where
            the old folder had them for an identical run (figcache: carried over by
            the save), else drawn by a worker process (a future)."""
            res.save(d)
            hit = cached_figures(d, key)
            if hit is not None:
                return hit
            from ..viz.plots import scenario_figures

            # (the worker gets the arrays; the plant it draws is passed, or none)
            return pool.submit(scenario_figures, dataclasses.replace(res, plant=None), plant, d, tag, key)

        def simulated(sc):
            t0 = time.perf_counter()
            res = run_scenario(sc, _cache=cache, **overrides)
            took[sc.name] = round(time.perf_counter() - t0, 4)
            return sc, res

        # the slowest first (the last reproduce's wall times, kept in the output folder;
        # else the longest simulated time), so the short runs fill the end. The shared
        # cache waits for a scenario another thread is running instead of rerunning it.
        loaded = {name: load_scenario(name) for name in names}
        # every scenario's kernels first, at once, on two cores: simulating threads
        # would each compile what they meet first, the same kernel in two processes at
        # times; warm, this only loads them from the cache
        from ..scenarios.runner import prepare_scenarios

        progress.update(task, description="reproduce: compiling (first run only)")
        prepare_scenarios(loaded.values(), **overrides)
        took, before = {}, _timings(out)
        order = sorted(names, key=lambda n: (-before.get(n, 0.0),
                                             -(args.t_final or loaded[n].sim.get("t_final", 0.0))))  # fmt: skip
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool, \
                ThreadPoolExecutor(1) as saver, ThreadPoolExecutor(workers) as sims:  # fmt: skip
            runs = {sims.submit(simulated, loaded[name]): name for name in order}
            for fut in as_completed(runs):  # each saved and checked as soon as it is done
                name = runs[fut]
                progress.update(task, description=f"reproduce: {name}")
                sc, res = fut.result()
                scenarios[name], results[name] = sc, res
                plant = sc.plant if sc.plant.has("planar_links") else None  # arm snapshots
                key = digest(res, plant, sc.figures)
                pending[name] = saver.submit(save_then_draw, res, out / sc.name, plant, sc.figures, key)
                progress.advance(task)
            progress.update(task, description="reproduce: figures")
            for name, fut in pending.items():
                drawn = fut.result()  # a save that failed raises here
                figures[name] = drawn if isinstance(drawn, dict) else drawn.result()
    if not args.t_final:
        write_json(out / TIMINGS, took)
    # the report in the scenarios' own order, whatever order they ran in
    results, figures, scenarios = ({n: d[n] for n in names} for d in (results, figures, scenarios))
    report = write_report(out, results, figures, scenarios)
    return print_claims(results, f"wrote {report}")
