"""Sweeps: the design, resuming after kill -9 (a real subprocess), dask's
LocalCluster giving the same table, the shipped specs, bad specs."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from manipctl.cli import main
from manipctl.scenarios import ScenarioError
from manipctl.sweep import builtin_sweeps, design, load_sweep, run_sweep

SPEC = """
name = "t"
scenarios = ["pd-gravity-mismatch", "pid-gravity"]
runs = {runs}
seed = 3
chunk_size = {chunk}
metrics = ["steady_state_error", "peak_abs_u"]
[simulation]
t_final = {t_final}
[[vary]]
target = "plant"
name = "m1"
relative = 0.2
[[vary]]
target = "controller"
name = "Kv"
grid = [3, 6]
"""


def _spec(tmp_path, runs=4, chunk=4, t_final=2.0):
    p = tmp_path / "t.toml"
    p.write_text(SPEC.format(runs=runs, chunk=chunk, t_final=t_final))
    return p


def _table(d):
    return pq.read_table(Path(d) / "runs.parquet").to_pylist()


def test_design_is_fixed_by_the_seed(tmp_path):
    spec = load_sweep(_spec(tmp_path))
    a, b = design(spec), design(spec)
    assert a == b and len(a) == 2 * 2 * 4  # scenarios x grid x runs
    assert len({r["plant.m1"] for r in a}) == len(a)  # every run its own draw
    assert all(0.8 <= r["plant.m1"] <= 1.2 for r in a)  # factors within +-20 %


def test_a_batched_chunk_equals_the_runs_one_by_one():
    """A chunk's members that share a base scenario run as one simulate_batch; every
    metric equals the one-by-one run's to the bit (same integrator, same kernels),
    for both laws of the robustness sweep, an invalid draw included."""
    from manipctl.sweep import run_chunk

    spec = load_sweep("robustness")
    rows = design(spec)
    picked = rows[:5] + rows[-5:]  # both base scenarios
    assert {r["scenario"] for r in picked} == set(spec.scenarios)
    bad = dict(picked[0], run=-1, **{spec.vary[0].column: -1.0})  # a negative mass
    picked.append(bad)
    one = run_chunk(spec, picked, batch=False)
    many = run_chunk(spec, picked, batch=True)
    assert json.dumps(one) == json.dumps(many)  # (NaN != NaN: compare the text)
    assert many[-1]["status"].startswith("invalid: ")
    assert all(r["status"] == "ok" for r in many[:-1])


def test_a_stiff_sweep_is_batched_too(monkeypatch):
    """[simulation] mode = "auto" (or "stiff") goes through simulate_batch as well,
    with the same numbers as the runs one by one."""
    import dataclasses

    from manipctl.simulate import batch as batch_module  # (manipctl.simulate is the function)
    from manipctl.sweep import run_chunk

    spec = load_sweep("robustness")
    spec = dataclasses.replace(spec, sim={**spec.sim, "mode": "auto", "rtol": 1e-6, "atol": 1e-6})
    picked = design(spec)[:4]
    one = run_chunk(spec, picked, batch=False)
    modes = []
    real = batch_module.simulate_batch

    def counted(*a, **kw):
        modes.append(kw.get("mode"))
        return real(*a, **kw)

    monkeypatch.setattr(batch_module, "simulate_batch", counted)
    many = run_chunk(spec, picked, batch=True)
    assert modes == ["auto"]  # the four members: one batch, in the sweep's mode
    assert json.dumps(one) == json.dumps(many)
    assert all(r["status"] == "ok" for r in many)


def test_what_a_batch_cannot_take_runs_one_by_one():
    from manipctl.scenarios import load_scenario
    from manipctl.sweep.runs import _batchable

    sc = load_scenario("pd-gravity")
    ctrl = sc.controller()
    assert _batchable(sc, ctrl, {"mode": "stiff", "rtol": 1e-6})
    assert not _batchable(sc, ctrl, {"mode": "zoh"})
    assert not _batchable(sc, ctrl, {"mode": "auto", "plant_scheme": "euler"})
    pulse = load_scenario("panda-collision-pulse")  # its pulses run on the arm in MuJoCo
    assert pulse.disturbance is not None
    assert not _batchable(pulse, pulse.controller(), {"mode": "adaptive"})


@pytest.mark.slow
def test_kill_9_then_resume_gives_the_same_table(tmp_path):
    spec = _spec(tmp_path, runs=40, chunk=8, t_final=20.0)  # 160 runs, 20 chunks
    whole = tmp_path / "whole"
    run_sweep(load_sweep(spec), whole)
    killed = tmp_path / "killed"
    cmd = [sys.executable, "-m", "manipctl.cli", "sweep", str(spec), "--out", str(killed)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline:
        chunks = (
            list((killed / "chunks").glob("chunk-*.parquet"))
            if (killed / "chunks").is_dir()
            else []
        )
        if len(chunks) >= 3:
            break
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(list((killed / "chunks").glob("chunk-*.parquet")))
    assert 3 <= done < 20, done  # killed halfway
    assert not (killed / "runs.parquet").exists()
    assert subprocess.run(cmd, capture_output=True).returncode == 0  # the same command resumes
    assert _table(killed) == _table(whole)


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_table(tmp_path):
    spec = load_sweep(_spec(tmp_path, runs=3, chunk=3))
    run_sweep(spec, tmp_path / "inproc")
    run_sweep(spec, tmp_path / "dask", dask="local")
    assert _table(tmp_path / "dask") == _table(tmp_path / "inproc")


@pytest.mark.slow
def test_dask_scheduler_and_worker_processes_give_the_same_table(tmp_path):
    """--dask tcp://HOST:PORT with a real `dask scheduler` and `dask worker`, each its
    own process (as on a cluster), against the in-process table."""
    import socket

    with socket.socket() as probe:  # a free port for the scheduler
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    dask = str(Path(sys.executable).with_name("dask"))
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]  # fmt: skip
    try:
        procs.append(subprocess.Popen([dask, "worker", address, "--nworkers", "1", "--nthreads", "1",
                                       "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))  # fmt: skip
        from distributed import Client

        deadline = time.time() + 120
        while True:  # wait for the worker to join
            try:
                with Client(address, timeout=5) as c:
                    if c.scheduler_info()["workers"]:
                        break
            except OSError:
                pass
            assert time.time() < deadline, "the dask worker did not join in 120 s"
            time.sleep(1)
        spec = _spec(tmp_path, runs=2, chunk=2)
        assert main(["sweep", str(spec), "--out", str(tmp_path / "tcp"), "--dask", address]) == 0
        with Client(address, timeout=10) as c:  # the chunks ran there, not in this process
            prefixes = c.run_on_scheduler(lambda dask_scheduler: list(dask_scheduler.task_prefixes))
        assert "run_chunk" in prefixes, prefixes
    finally:
        for p in reversed(procs):
            p.terminate()
            p.wait(timeout=30)
    run_sweep(load_sweep(spec), tmp_path / "inproc")
    assert _table(tmp_path / "tcp") == _table(tmp_path / "inproc")


def test_shipped_specs_run(tmp_path, capsys):
    assert set(builtin_sweeps()) == {"gain-tradeoff", "robustness", "fig7-empirical", "panda-robustness"}
    assert main(["sweep", "gain-tradeoff", "--out", str(tmp_path / "g")]) == 0
    s = json.loads((tmp_path / "g" / "summary.json").read_text())
    rows = _table(tmp_path / "g")
    assert s["runs"] == len(rows) == 30
    # the trade-off of Figs. 15-17: more Kp, a smaller offset and a larger peak torque
    by_kp = {}
    for r in rows:
        if r["controller.Kv"] == 5:
            by_kp[r["controller.Kp"]] = (r["steady_state_error"], r["peak_abs_u"])
    kps = sorted(by_kp)
    assert all(by_kp[a][0] > by_kp[b][0] for a, b in zip(kps, kps[1:], strict=False))
    assert by_kp[kps[-1]][1] > by_kp[kps[0]][1]
    _has_a_picture(tmp_path / "g" / "heat_pd-gravity-mismatch_steady_state_error.png")
    report = (tmp_path / "g" / "report.md").read_text()
    assert "heat_pd-gravity-mismatch_steady_state_error.png" in report and "| pd-gravity-mismatch |" in report
    # the other two shipped specs run whole
    s = run_sweep(load_sweep("robustness"), tmp_path / "r")
    pd, sl = s["by_scenario"]["pd-gravity-mismatch"], s["by_scenario"]["slotine-li-setpoint"]
    assert pd["status"] == {"ok": 100} and sl["status"] == {"ok": 100}
    assert (
        sl["steady_state_error"]["max"] < 1e-3 < pd["steady_state_error"]["median"]
    )  # no offset left
    s = run_sweep(load_sweep("fig7-empirical"), tmp_path / "f")
    assert s["runs"] == 48
    _has_a_picture(tmp_path / "f" / "heat_approx-jacobian-setpoint_final_error.png")
    for png in (tmp_path / "r").glob("*.png"):  # the robustness histograms
        _has_a_picture(png)
    assert len(list((tmp_path / "r").glob("*.png"))) >= 2


def _has_a_picture(path):
    """The figure opens and shows data: a heat map's cells or a histogram's bars are
    coloured, while axes, ticks and text are white, grey or black. So at least 2 % of
    the pixels must be coloured (channels differing by more than 0.2); an empty
    axes with its labels has none."""
    import matplotlib.image

    img = matplotlib.image.imread(path)[..., :3]
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200, img.shape
    coloured = (img.max(axis=2) - img.min(axis=2)) > 0.2
    assert coloured.mean() > 0.02, (path.name, float(coloured.mean()))


def test_reusing_a_folder_for_another_sweep_is_refused(tmp_path):
    run_sweep(load_sweep(_spec(tmp_path, runs=1, chunk=2)), tmp_path / "o")
    with pytest.raises(ScenarioError, match="holds another sweep"):
        run_sweep(load_sweep(_spec(tmp_path, runs=2, chunk=2)), tmp_path / "o")


@pytest.mark.parametrize(
    "edit,field",
    [
        (lambda s: s.replace('name = "m1"', 'name = "mass"'), "sweep.vary"),
        (lambda s: s.replace('target = "plant"', 'target = "camera"'), "sweep.vary[0].target"),
        (lambda s: s.replace("relative = 0.2", "relative = 2"), "sweep.vary[0].relative"),
        (lambda s: s.replace("seed = 3", "seed = 1.5"), "sweep.seed"),
        (lambda s: s.replace('"peak_abs_u"]', '"speed"]'), "sweep.metrics"),
        (lambda s: "colour = 1\n" + s, "sweep.colour"),
    ],
)
def test_bad_specs_one_line_exit_2(tmp_path, capsys, edit, field):
    p = tmp_path / "bad.toml"
    p.write_text(edit(SPEC.format(runs=1, chunk=2, t_final=1.0)))
    assert main(["sweep", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and field in err, err
