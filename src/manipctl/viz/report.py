"""The reproduce report: one Markdown file with every figure and one claims table."""

from __future__ import annotations

from pathlib import Path

from ..io.writers import write_atomic


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, (list, tuple)):  # e.g. a pose claim's [mm, deg]
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def claim_rows(results: dict) -> list[tuple]:
    """(scenario, claim, value, threshold, passed) for every claim of every result;
    passed is None for a claim the run was too short to evaluate."""
    rows = []
    for name, res in results.items():
        claims = res.metrics.get("claims", {})
        expected = any(c.get("kind") == "diverges" for c in claims.values())
        if res.status != "ok" and not expected:
            rows.append((name, "run completes", res.status, "ok", False))
        for cname, c in claims.items():
            rel = c.get(
                "relation", "<" if c["kind"] in ("error_below", "offset_matches_root") else "<="
            )
            thr = c.get("threshold")
            rows.append(
                (
                    name,
                    cname,
                    _fmt(c.get("value")),
                    f"{rel} {_fmt(thr)}" if thr is not None else "-",
                    None if c["passed"] is None else bool(c["passed"]),
                )
            )
    return rows


def write_report(directory, results: dict, figures: dict, scenarios: dict) -> Path:
    """Write ``directory/report.md``: per scenario its description, metrics and
    figures, then one claims table for all."""
    d = Path(directory)
    lines = [
        "# manipctl reproduce",
        "",
        "The chapter's experiments, simulated and checked against the claims of scenarios.md.",
        "",
    ]
    lines += [
        "## Claims",
        "",
        "| scenario | claim | value | threshold | passed |",
        "|---|---|---|---|---|",
    ]
    for row in claim_rows(results):
        verdict = "not evaluated (the run ended first)" if row[4] is None else (
            "yes" if row[4] else "**NO**"
        )
        lines.append(f"| {row[0]} | {row[1]} | {row[2]} | {row[3]} | {verdict} |")
    lines.append("")
    for name, res in results.items():
        sc = scenarios[name]
        m = res.metrics
        lines += [f"## {name}: {sc.title}", ""]
        if sc.figures:
            lines.append(f"Chapter figures {sc.figures}. {sc.description}")
        else:
            lines.append(sc.description)
        if sc.notes:
            lines += ["", f"*{sc.notes}*"]
        unit = m["error_unit"]
        lines += [
            "",
            f"- status: {res.status} ({res.message})",
            f"- final error: {m['final_error']:.3g} {unit}; steady-state error: {m['steady_state_error']:.3g} {unit}",
            f"- peak |u| per joint: {', '.join(f'{v:.3g}' for v in _peaks(m))} N m",
            f"- 2 % settling time: {_fmt(m['settling_time_2pct'])} s",
        ]
        if "final_position_error_mm" in m:  # a pose law: the frame's errors in mm and degrees
            lines.append(
                f"- pose error: final {m['final_position_error_mm']:.3g} mm and {m['final_orientation_error_deg']:.3g}"
                f" deg; RMS over the last 5 s {m['rms_position_error_mm_last_5s']:.3g} mm and "
                f"{m['rms_orientation_error_deg_last_5s']:.3g} deg; peak {m['peak_position_error_mm']:.3g} mm and "
                f"{m['peak_orientation_error_deg']:.3g} deg; {m['pose_outcome']}"
            )
        if "V_max_increase" in m:
            lines.append(
                f"- largest rise of V between samples: {m['V_max_increase']:.3g} (V(0) = {m['V0']:.3g})"
            )
        lines.append("")
        for key, path in figures.get(name, {}).items():
            rel = Path(path).relative_to(d)
            lines.append(f"![{name} {key}]({rel.as_posix()})")
        lines.append("")
    path = d / "report.md"
    write_atomic(path, "\n".join(lines) + "\n")  # whole or not at all (a full disk: one line)
    return path


def _peaks(m: dict) -> list:
    """The per-joint peak |u| (a run saved before peak_abs_u became one number kept
    its list under peak_abs_u)."""
    joints = m.get("peak_abs_u_joints", m.get("peak_abs_u"))
    return list(joints) if isinstance(joints, list) else [joints]
