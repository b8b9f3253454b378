"""Runs of a sweep: each row's scenario with its drawn values, simulated one by one
or as a batch per chunk."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import metrics
from ..errors import InputError
from ..scenarios import ScenarioError
from .spec import (
    SweepSpec,
    _base_value,
    _sibling_scenario,
)


def _prepare(spec: SweepSpec, row: dict, bases: dict | None = None):
    """The row's scenario with its drawn values and its controller, or the row
    marked invalid (a draw the scenario refuses: kept, with the reason). ``bases``
    caches the loaded base scenarios (they are immutable) across a chunk's rows,
    and their controllers where the sweep varies only the plant."""
    import dataclasses

    bases = {} if bases is None else bases
    name = row["scenario"]
    if name not in bases:
        bases[name] = _sibling_scenario(Path(spec.source or "."), name)
    sc = bases[name]
    plant_changes, model_changes, jac_changes, gains = {}, {}, {}, dict(sc.controller_args)
    for v in spec.vary:
        val = row[v.column]
        if v.relative is not None:  # the row holds a factor on the base value
            val = val * np.asarray(_base_value(sc, v), dtype=float)
            val = float(val) if val.ndim == 0 else val
        {
            "plant": plant_changes,
            "model": model_changes,
            "jacobian": jac_changes,
            "controller": gains,
        }[v.target][v.name] = val
    try:
        if jac_changes:  # only the Jacobian matters: keep each lc within its new link
            jh = gains["jacobian"]
            for name, lc in (("l1", "lc1"), ("l2", "lc2")):
                if name in jac_changes and lc in jh.param_names:
                    jac_changes.setdefault(lc, min(getattr(jh, lc), jac_changes[name]))
            gains["jacobian"] = jh.replace(**jac_changes)
        same_law = not {"model", "jacobian", "controller"} & {v.target for v in spec.vary}
        sc = dataclasses.replace(
            sc,
            plant=sc.plant.replace(**plant_changes) if plant_changes else sc.plant,
            model=sc.model.replace(**model_changes) if model_changes else sc.model,
            controller_args=gains,
        )
        if not same_law:
            return sc, sc.controller(), None
        # only the plant varies: the law is the base scenario's (controllers are not
        # changed by a run), built and validated once per chunk
        if (name, "controller") not in bases:
            bases[name, "controller"] = sc.controller()
        return sc, bases[name, "controller"], None
    except (ValueError, ScenarioError) as exc:
        return None, None, _invalid(spec, row, exc)


def _invalid(spec: SweepSpec, row: dict, exc) -> dict:
    out = dict(row, status=f"invalid: {str(exc)[:80]}")
    for mname in spec.metrics:
        out[mname] = float("nan")
    return out


def _measured(spec: SweepSpec, row: dict, res) -> dict:
    out = dict(row, status=res.status)
    once = None
    for mname in spec.metrics:
        known = res.metrics.get(mname)  # what compute_metrics already read from the registry
        if isinstance(known, float):
            out[mname] = known
            continue
        once = metrics.Measured(res) if once is None else once  # the error once, not once a metric
        out[mname] = metrics.value(mname, once)
    return out


def run_one(spec: SweepSpec, row: dict) -> dict:
    """Simulate one row of the design and return it with its metrics."""
    sc, _, bad = _prepare(spec, row)
    return bad if bad is not None else _simulated(spec, row, sc)


def _simulated(spec: SweepSpec, row: dict, sc) -> dict:
    """The row with the metrics of its prepared scenario, simulated alone."""
    from ..scenarios.runner import simulate_scenario

    try:
        return _measured(spec, row, simulate_scenario(sc, **spec.sim))
    except (ValueError, ScenarioError) as exc:
        return _invalid(spec, row, exc)


#: the settings simulate_batch takes (its error-controlled integrators)
BATCH_SETTINGS = ("t_final", "mode", "rtol", "atol", "dt_out", "h_max", "max_steps", "bound")


def _batchable(sc, controller, settings: dict) -> bool:
    """Whether a run can go through simulate_batch: an error-controlled integrator
    (adaptive, stiff, auto), no sensor, no payload picked up mid-run (two segments:
    simulate_scenario), no disturbance (that one runs on the arm in MuJoCo), and no
    law solve that reports "singular" (batch members do not)."""
    from ..simulate.batch import BATCH_MODES

    return (
        settings.get("mode", "adaptive") in BATCH_MODES
        and settings.get("plant_scheme", "rk4") == "rk4"
        and set(settings) <= {"plant_scheme", *BATCH_SETTINGS}
        and sc.sensor is None
        and sc.pickup is None
        and sc.disturbance is None
        and sc.push is None
        and controller.singular_flag is None
    )


def run_chunk(spec: SweepSpec, rows: list, batch: bool = True) -> list:
    """The rows of one chunk with their metrics. The members of one base scenario
    (one law, one robot class, one reference kind) run as one compiled batch
    (``simulate_batch``), the rest one by one; both give the same numbers."""
    from ..scenarios.runner import _settings
    from ..simulate.batch import simulate_batch

    out: list = [None] * len(rows)
    groups: dict = {}
    bases: dict = {}  # each base scenario read once per chunk
    for i, row in enumerate(rows):
        sc, ctrl, bad = _prepare(spec, row, bases)
        if bad is not None:
            out[i] = bad
            continue
        try:
            settings = _settings(sc, spec.sim)
        except (ValueError, ScenarioError) as exc:
            out[i] = _invalid(spec, row, exc)
            continue
        if batch and _batchable(sc, ctrl, settings):
            key = (row["scenario"], tuple(sorted((k, str(v)) for k, v in settings.items())))
            groups.setdefault(key, []).append((i, sc, ctrl, settings))
        else:
            out[i] = _simulated(spec, row, sc)
    for members in groups.values():
        settings = members[0][3]
        try:
            br = simulate_batch(
                [sc.plant for _, sc, _, _ in members],
                [c for _, _, c, _ in members],
                [sc.reference for _, sc, _, _ in members],
                q0=np.stack([sc.q0 for _, sc, _, _ in members]),
                dq0=np.stack([sc.dq0 for _, sc, _, _ in members]),
                **{k: v for k, v in settings.items() if k in BATCH_SETTINGS},
            )
        except InputError:  # members that cannot share one batch: one by one
            for i, sc, *_ in members:
                out[i] = _simulated(spec, rows[i], sc)
            continue
        for (i, *_), res in zip(members, br.results(), strict=True):
            out[i] = _measured(spec, rows[i], res)
    return out


