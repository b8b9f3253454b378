"""What a finished sweep shows: the summary per scenario, the figures, report.md."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import metrics
from ..io.writers import write_atomic
from .spec import (
    SweepSpec,
)


def _report(spec: SweepSpec, summary: dict, figs: list, out: Path) -> Path:
    """DIR/report.md: the spec, the summary per scenario and every figure."""
    lines = [
        f"# sweep {spec.name}",
        "",
        spec.description,
        "",
        f"{summary['runs']} runs, seed {spec.seed}.",
        "",
    ]
    lines += [
        "| scenario | status | " + " | ".join(f"{m} (median, min-max)" for m in spec.metrics) + " |"
    ]
    lines += ["|---" * (2 + len(spec.metrics)) + "|"]
    for s, d in summary["by_scenario"].items():
        cells = [
            f"{d[m]['median']:.3g} ({d[m]['min']:.3g}-{d[m]['max']:.3g})" if m in d else "-"
            for m in spec.metrics
        ]
        st = ", ".join(f"{k} {v}" for k, v in d["status"].items())
        lines.append(f"| {s} | {st} | " + " | ".join(cells) + " |")
    lines.append("")
    for f in figs:
        lines += [f"![{f.stem}]({f.name})", ""]
    p = out / "report.md"
    write_atomic(p, "\n".join(lines))  # whole or not at all (a full disk: one line)
    return p


def _finite(xs):
    return [float(x) for x in xs if isinstance(x, (int, float)) and math.isfinite(x)]


def summarize(spec: SweepSpec, table: list) -> dict:
    out = {"name": spec.name, "runs": len(table), "seed": spec.seed, "by_scenario": {}}
    for s in spec.scenarios:
        rows = [r for r in table if r["scenario"] == s]
        d = {"runs": len(rows), "status": {}}
        for r in rows:
            d["status"][r["status"]] = d["status"].get(r["status"], 0) + 1
        for mname in spec.metrics:
            vals = _finite(r[mname] for r in rows)
            if vals:
                d[mname] = {"mean": float(np.mean(vals)), "median": float(np.median(vals)),
                            "min": float(np.min(vals)), "max": float(np.max(vals))}  # fmt: skip
        out["by_scenario"][s] = d
    return out


def sweep_figures(spec: SweepSpec, table: list, out: Path) -> list:
    """Histograms of the final error and peak torque per scenario, and a heat map of
    each metric over a 2-D grid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for mname in [
        m for m in ("steady_state_error", "final_error", "peak_abs_u") if m in spec.metrics
    ][:2]:
        fig, ax = plt.subplots(figsize=(6, 3.4))
        errors = metrics.METRICS[mname].unit == metrics.ERROR_UNIT  # spread over decades
        for s in spec.scenarios:
            vals = _finite(r[mname] for r in table if r["scenario"] == s)
            if vals:
                pos = [v for v in vals if v > 0]
                bins = (
                    np.geomspace(min(pos), max(pos) * 1.0001, 30)
                    if errors and pos
                    else 30
                )
                ax.hist(vals, bins=bins, alpha=0.6, label=s)
        if errors:
            ax.set_xscale("log")
        ax.set_xlabel(f"{mname} ({metrics.unit(mname)})")
        ax.set_ylabel("runs")
        ax.legend(fontsize=8)
        ax.set_title(f"{spec.name}: {mname}", fontsize=10)
        fig.subplots_adjust(left=0.12, right=0.97, bottom=0.15, top=0.9)
        p = out / f"hist_{mname}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    grids = [v for v in spec.vary if v.grid is not None]
    if len(grids) == 2:
        a, b = grids
        for s in spec.scenarios:
            for mname in spec.metrics:
                Z = np.full((len(b.grid), len(a.grid)), np.nan)
                for r in table:
                    if r["scenario"] == s:
                        i, j = b.grid.index(r[b.column]), a.grid.index(r[a.column])
                        Z[i, j] = r[mname] if isinstance(r[mname], float) else np.nan
                fig, ax = plt.subplots(figsize=(5.4, 4.2))
                norm = None
                pos = Z[np.isfinite(Z) & (Z > 0)]
                if "error" in mname and pos.size:  # errors span decades: a log colour scale
                    from matplotlib.colors import LogNorm

                    norm = LogNorm(vmin=pos.min(), vmax=pos.max())
                im = ax.imshow(Z, origin="lower", aspect="auto", norm=norm,
                               extent=(-0.5, len(a.grid) - 0.5, -0.5, len(b.grid) - 0.5))  # fmt: skip
                ax.set_xticks(range(len(a.grid)), [f"{x:g}" for x in a.grid])
                ax.set_yticks(range(len(b.grid)), [f"{x:g}" for x in b.grid])
                ax.set_xlabel(a.column)
                ax.set_ylabel(b.column)
                fig.colorbar(im, ax=ax, label=mname)
                ax.set_title(f"{s}: {mname}", fontsize=10)
                p = out / f"heat_{s}_{mname}.png"
                fig.savefig(p, dpi=110)
                plt.close(fig)
                paths.append(p)
    return paths
