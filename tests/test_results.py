"""Results that load back: SimResult.save -> SimResult.load, to_pandas, and the
tables of a finished sweep."""

import dataclasses
import os

import numpy as np
import pytest

import manipctl as mc
from manipctl.errors import InputError
from manipctl.io.writers import jsonable as _jsonable
from manipctl.scenarios.runner import run_scenario
from manipctl.simulate.results import SimResult


@pytest.fixture(scope="module", params=["adaptive-tracking", "task-pd-gravity"])
def saved(request, tmp_path_factory):
    res = run_scenario(request.param, t_final=1.0)
    folder = tmp_path_factory.mktemp("runs") / res.name
    res.save(folder)
    return res, folder


def test_load_round_trips_what_save_wrote(saved):
    res, folder = saved
    back = SimResult.load(folder)
    assert back.space == res.space and back.name == res.name
    assert back.status == res.status and back.message == res.message
    for field in ("t", "q", "dq", "u", "x", "dx", "pos_d", "vel_d", "acc_d", "dz"):
        assert np.array_equal(getattr(back, field), getattr(res, field)), field
    assert (back.V is None) == (res.V is None)
    if res.V is not None:
        assert np.array_equal(back.V, res.V)
    assert sorted(back.states) == sorted(res.states)
    for k in res.states:
        assert np.array_equal(back.states[k], res.states[k])
        assert np.array_equal(getattr(back, k), res.states[k])  # by name, as before saving
    # metrics and info as JSON keeps them (tuples as lists, NaN as None): equal as such
    assert back.metrics == _jsonable(res.metrics) and back.info == _jsonable(res.info)
    assert back.extra.keys() == res.extra.keys()
    # a loaded run is a run: its error and its own metrics recomputed agree
    assert np.array_equal(back.error, res.error)
    from manipctl.simulate.results import compute_metrics

    assert compute_metrics(back)["steady_state_error"] == res.metrics["steady_state_error"]


def test_to_pandas_is_one_row_per_sample_one_column_per_variable(saved):
    res, _ = saved
    df = res.to_pandas()
    n, m = res.q.shape[1], res.x.shape[1]
    assert len(df) == res.t.size and np.array_equal(df["t"], res.t)
    for j in range(n):
        assert np.array_equal(df[f"q{j + 1}"], res.q[:, j])
        assert np.array_equal(df[f"u{j + 1}"], res.u[:, j])
    for j in range(m):
        assert np.array_equal(df[f"x{j + 1}"], res.x[:, j])
    d = "q" if res.space == "joint" else "x"
    assert np.array_equal(df[f"{d}_d1"], res.pos_d[:, 0])
    for name, arr in res.states.items():
        assert np.array_equal(df[f"{name}{arr.shape[1]}"], arr[:, -1])
    if res.V is not None:
        assert np.array_equal(df["V"], res.V)
    assert df.shape[1] == 1 + sum(
        1 if np.ndim(a) == 1 else np.prod(np.shape(a)[1:])
        for k, a in res.arrays().items() if k != "t"
    )  # fmt: skip


def test_load_refuses_a_folder_that_is_not_a_run(tmp_path):
    with pytest.raises(InputError, match=r"^directory: .* has no trajectory\.npz"):
        SimResult.load(tmp_path)
    (tmp_path / "trajectory.npz").write_bytes(b"")
    with pytest.raises(InputError, match=r"^directory: .* has no metrics\.json"):
        SimResult.load(tmp_path)


def test_a_finished_sweep_loads_as_a_table(tmp_path):
    from manipctl.sweep import load_sweep, run_sweep

    spec = load_sweep("robustness")
    spec = spec.model_copy(update={"runs": 3}) if not dataclasses.is_dataclass(spec) else (
        dataclasses.replace(spec, runs=3))  # fmt: skip
    summary = run_sweep(spec, tmp_path)
    df = mc.load_sweep_results(tmp_path)
    assert len(df) == 3 * len(spec.scenarios)
    assert {"run", "scenario", "status", "steady_state_error", "plant.m1"} <= set(df.columns)
    assert df.attrs["summary"]["runs"] == summary["runs"]
    assert sorted(df["run"]) == list(range(len(df)))
    with pytest.raises(InputError, match=r"^directory: .* has no runs\.parquet"):
        mc.load_sweep_results(tmp_path / "chunks")


def test_a_writer_killed_while_saving_leaves_nothing_a_later_save_keeps(tmp_path):
    """kill -9 while saving leaves the writers' temporaries; the next save in that
    folder removes those whose process is gone, puts back a run one had moved aside,
    and leaves a live process's alone."""
    import subprocess
    import sys

    from manipctl.io.writers import write_atomic

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True).stdout.strip()  # fmt: skip
    live = str(os.getppid())
    (tmp_path / f".a.tmp-{dead}-abc123").mkdir()  # a run folder being written
    (tmp_path / f".a.tmp-{dead}-abc123" / "trajectory.npz").write_bytes(b"half")
    (tmp_path / f".m.json.{dead}.abc123.tmp").write_text("{")  # a file being written
    moved = tmp_path / f".b.old-{dead}-def456"  # a previous run moved aside, never replaced
    moved.mkdir()
    (moved / "metrics.json").write_text("{}")
    (tmp_path / f".c.tmp-{live}-abc123").mkdir()  # a live writer's
    write_atomic(tmp_path / "x.txt", "x")
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted([f".c.tmp-{live}-abc123", "b", "x.txt"]), names
    assert (tmp_path / "b" / "metrics.json").read_text() == "{}"
    (tmp_path / f".d.tmp-{dead}-abc123").mkdir()
    res = mc.simulate(mc.TwoLinkArm(), mc.PDGravity(mc.TwoLinkArm(), Kp=10.0, Kv=5.0),
                      mc.Reference.setpoint([0.1, 0.1]), q0=[0.0, 0.0], t_final=0.1)  # fmt: skip
    res.save(tmp_path / "run")
    assert not (tmp_path / f".d.tmp-{dead}-abc123").exists() and (tmp_path / "run").is_dir()
