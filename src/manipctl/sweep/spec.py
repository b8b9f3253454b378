"""The sweep file: its format (Vary, SweepFile), the loaded spec and its design
(every run's values, drawn up front from the seed)."""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from .. import metrics
from ..io.filemodel import Count, FileModel, Number, Seed, Text, Vector, fail, validate
from ..robots.base import KernelRobot
from ..scenarios import ScenarioError, load_scenario, read_toml
from ..scenarios.schema import SimulationSettings

TARGETS = ("plant", "model", "controller", "jacobian")
#: the metrics a sweep can keep: every metric of manipctl.metrics
METRIC_NAMES = metrics.names()
DEFAULT_METRICS = ("final_error", "steady_state_error", "peak_abs_u")


class Vary(FileModel):
    """One ``[[vary]]`` table: a parameter or gain and how it varies: a ``grid`` of
    values, a ``relative`` spread (a factor drawn uniformly in 1 +- relative) or a
    ``uniform`` [low, high] draw."""

    target: Literal[TARGETS] = Field(description=f"what it changes: {', '.join(TARGETS)}")
    name: Text = Field(description="a parameter (m1, l2, ...) or gain (Kp, ...) name")
    grid: list[Number] | None = Field(None, description="the values, one run set each")
    relative: Number | None = Field(None, description="a spread in (0, 1): factors 1 +- relative")
    uniform: Vector | None = Field(None, description="[low, high]: values drawn uniformly")

    @model_validator(mode="after")
    def _one_kind(self):
        kinds = [k for k in ("grid", "relative", "uniform") if getattr(self, k) is not None]
        if len(kinds) != 1:
            raise fail("vary", "give exactly one of grid, relative or uniform")
        if self.grid is not None and not self.grid:
            raise fail("vary", "expected a list of numbers", "grid")
        if self.relative is not None and not 0 < self.relative < 1:
            raise fail("vary", "expected a fraction in (0, 1)", "relative")
        if self.uniform is not None and not (len(self.uniform) == 2 and self.uniform[0] < self.uniform[1]):
            raise fail("vary", "expected [low, high] with low < high", "uniform")
        return self

    @property
    def column(self) -> str:
        return f"{self.target}.{self.name}"


class SweepFile(FileModel):
    """A sweep: base scenarios, the parameters that vary, how many runs, what to keep."""

    name: Text | None = Field(None, description="the sweep's name (default: the file's stem)")
    description: Text | None = Field(None, description="what the sweep shows")
    scenarios: Annotated[list[Text], Field(min_length=1)] = Field(
        description="base scenarios (built-in names or files beside this one)"
    )
    runs: Count = Field(1, description="random draws per grid point")
    seed: Seed = Field(0, description="seed of every draw")
    chunk_size: Count = Field(25, description="runs per chunk file (the unit of restart)")
    metrics: list[Literal[METRIC_NAMES]] = Field(
        list(DEFAULT_METRICS), description=f"metrics to keep: some of {', '.join(METRIC_NAMES)}"
    )
    simulation: SimulationSettings | None = Field(
        None, description="overrides of every base scenario's [simulation]"
    )
    vary: Annotated[list[Vary], Field(min_length=1)] = Field(description="[[vary]] tables")


@dataclass
class SweepSpec:
    name: str
    scenarios: list
    vary: list
    runs: int = 1
    seed: int = 0
    chunk_size: int = 25
    metrics: list = field(default_factory=lambda: list(DEFAULT_METRICS))
    sim: dict = field(default_factory=dict)
    description: str = ""
    source: str = ""

    def fingerprint(self) -> str:
        doc = {
            k: getattr(self, k)
            for k in ("name", "scenarios", "runs", "seed", "chunk_size", "metrics", "sim")
        }
        doc["vary"] = [v.model_dump() for v in self.vary]
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[
            :16
        ]


def builtin_sweeps() -> list[str]:
    d = resources.files("manipctl") / "sweeps"
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def load_sweep(name_or_path) -> SweepSpec:
    """Read and validate a sweep spec (a built-in name or a TOML path)."""
    p = Path(str(name_or_path))
    if not p.is_file():
        cand = Path(str(resources.files("manipctl") / "sweeps" / f"{name_or_path}.toml"))
        if not cand.is_file():
            raise ScenarioError(
                f"sweep: no such file or built-in sweep {str(name_or_path)!r}; built-in: {', '.join(builtin_sweeps())}"
            )
        p = cand
    f = validate(SweepFile, read_toml(p), prefix="sweep")
    for i, name in enumerate(f.scenarios):
        if name in f.scenarios[:i]:
            raise ScenarioError(
                f"sweep.scenarios[{i}]: {name!r} is listed twice (at {f.scenarios.index(name)} too); "
                "expected each scenario once (runs sets the repetitions)"
            )
        if not name or name in (".", "..") or any(c in name for c in "/\\\0"):
            raise ScenarioError(
                f"sweep.scenarios[{i}]: expected a scenario name (built-in, or a file beside "
                f"this one, without a path), got {name!r}"
            )
        _sibling_scenario(p, name)  # validates
    for i, v in enumerate(f.vary):
        first = next(j for j, w in enumerate(f.vary) if w.column == v.column)
        if first != i:
            raise ScenarioError(f"sweep.vary[{i}]: {v.column} is varied twice (at vary[{first}] too); "
                                "expected each parameter or gain once")  # fmt: skip
    spec = SweepSpec(
        name=f.name or p.stem, scenarios=list(f.scenarios), vary=list(f.vary), runs=f.runs,
        seed=f.seed, chunk_size=f.chunk_size, metrics=list(f.metrics),
        sim=f.simulation.settings() if f.simulation is not None else {},
        description=f.description or "", source=str(p),
    )  # fmt: skip
    design(spec)  # validates the names against the scenarios
    return spec


def _sibling_scenario(spec_path: Path, name: str):
    """The scenario ``name`` (``x`` or ``x.toml``) beside the sweep file, else built in."""
    p = spec_path.with_name(name if name.endswith(".toml") else f"{name}.toml")
    return load_scenario(p if p.is_file() else name)


def design(spec: SweepSpec) -> list[dict]:
    """Every run's values, drawn from the seed: {run, scenario, <target.name>: value}."""
    rng = np.random.default_rng(spec.seed)
    grids = [v for v in spec.vary if v.grid is not None]
    rows = []
    bases = {s: _sibling_scenario(Path(spec.source or "."), s) for s in spec.scenarios}
    for sc in bases.values():
        for v in spec.vary:
            _base_value(sc, v)  # raises on an unknown name
    for s in spec.scenarios:
        for combo in itertools.product(*[g.grid for g in grids]) if grids else [()]:
            for _ in range(spec.runs):
                row = {"run": len(rows), "scenario": s}
                values = dict(zip([g.column for g in grids], combo, strict=True))
                for v in spec.vary:
                    if v.grid is not None:
                        row[v.column] = float(values[v.column])
                    elif v.relative is not None:
                        row[v.column] = float(
                            1.0 + rng.uniform(-v.relative, v.relative)
                        )  # a factor
                    else:
                        row[v.column] = float(rng.uniform(*v.uniform))
                rows.append(row)
    return rows


def _base_value(sc, v: Vary):
    if v.target == "jacobian":  # a parameter of the law's estimated Jacobian (a robot)
        jh = sc.controller_args.get("jacobian")
        if not (isinstance(jh, KernelRobot) and v.name in jh.param_names):
            raise ScenarioError(f"sweep.vary: {sc.name} has no Ĵ parameter {v.name!r}")
        return getattr(jh, v.name)
    if v.target == "controller":
        if v.name not in sc.controller_args:
            raise ScenarioError(
                f"sweep.vary: {sc.name} has no gain {v.name!r} (it has {', '.join(sc.controller_args)})"
            )
        return sc.controller_args[v.name]
    robot = sc.plant if v.target == "plant" else sc.model
    if v.name not in robot.param_names:
        raise ScenarioError(f"sweep.vary: the {v.target} of {sc.name} has no parameter {v.name!r}")
    return getattr(robot, v.name)


