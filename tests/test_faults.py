"""Hardening, second round: the faults of a lab machine (two writers of one run, a
full disk, a full or closed stdout, an unreachable dask scheduler), laws given as
files or compiled from Python that misbehave, and options that would ask for more
memory than a machine has. Each is one line and exit code 2 from the CLI, one
InputError from the API, and never a lost or mixed run."""

import errno
import json
import multiprocessing
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import manipctl as mc
from manipctl.cli import main
from manipctl.errors import InputError

ARM = mc.TwoLinkArm()
REF = mc.Reference.setpoint([0.5, 0.2])


def _one_line(capsys) -> str:
    lines = capsys.readouterr().err.strip().splitlines()
    err = [ln for ln in lines if ln.strip() and not ln.startswith("manipctl: compiling")]
    assert len(err) == 1 and err[0].startswith("manipctl: error:"), lines
    return err[0]


def _result(n_samples: int, tag: float) -> mc.SimResult:
    """A run of n_samples whose every array carries ``tag`` (a writer's mark)."""
    t = np.arange(n_samples) * 1e-3
    a = np.full((n_samples, 2), tag)
    return mc.SimResult(t=t, q=a, dq=a, u=a, x=a, dx=a, pos_d=a, vel_d=a, acc_d=a, space="joint",
                        metrics={"tag": tag, "samples": n_samples}, name="shared")  # fmt: skip


# --- the run-folder writer --------------------------------------------------------
def _writer(folder, n_samples, tag, rounds, barrier):
    res = _result(n_samples, tag)
    for _ in range(rounds):
        barrier.wait()
        res.save(folder)
        barrier.wait()


def test_two_concurrent_writers_leave_one_complete_run(tmp_path):
    """100 rounds: two processes save different runs into one folder at the same
    moment; after each round the folder is one of the two runs, whole."""
    folder = tmp_path / "out" / "shared"
    ctx = multiprocessing.get_context("fork")
    barrier = ctx.Barrier(3, timeout=60)
    rounds = 100
    writers = [ctx.Process(target=_writer, args=(folder, n, tag, rounds, barrier))
               for n, tag in ((300, 1.0), (500, 2.0))]  # fmt: skip
    for w in writers:
        w.start()
    seen = set()
    try:
        for _ in range(rounds):
            barrier.wait()  # both save now
            barrier.wait()  # both done
            res = mc.SimResult.load(folder)
            tag = res.metrics["tag"]
            assert res.metrics["samples"] == res.t.shape[0] == {1.0: 300, 2.0: 500}[tag]
            assert np.all(res.q == tag) and np.all(res.u == tag)
            seen.add(tag)
    finally:
        for w in writers:
            w.join(timeout=60)
            if w.is_alive():
                w.kill()
    assert all(w.exitcode == 0 for w in writers)
    assert [p.name for p in folder.parent.iterdir()] == ["shared"]  # no temporaries left
    assert seen  # (which one wins a round is the scheduler's choice)


def test_a_failed_save_keeps_the_previous_run(tmp_path):
    """A save that fails halfway (here the extra files' writer raises) leaves the
    previous run as it was and no temporary folder."""
    folder = tmp_path / "run"
    _result(100, 1.0).save(folder)

    def fail(tmp):
        (tmp / "figure.png").write_bytes(b"half")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(InputError, match=r"cannot write: No space left on device \(the previous"):
        _result(200, 2.0).save(folder, also=fail)
    res = mc.SimResult.load(folder)
    assert res.t.shape[0] == 100 and np.all(res.q == 1.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_save_carries_the_files_it_does_not_write(tmp_path):
    folder = tmp_path / "run"
    _result(50, 1.0).save(folder)
    (folder / "notes.txt").write_text("mine")
    _result(60, 2.0).save(folder)
    assert (folder / "notes.txt").read_text() == "mine" and mc.SimResult.load(folder).t.size == 60


@pytest.fixture
def small_disk(tmp_path):
    """A 1 MiB tmpfs (root only; skipped elsewhere, with the reason)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)],
                          capture_output=True, text=True)  # fmt: skip
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_a_full_disk_during_a_save_keeps_the_previous_run(small_disk):
    folder = small_disk / "run"
    _result(1000, 1.0).save(folder)  # about 100 kB
    with pytest.raises(InputError, match=r"No space left on device"):
        _result(20000, 2.0).save(folder)  # about 2 MB: the disk fills
    res = mc.SimResult.load(folder)
    assert res.t.shape[0] == 1000 and np.all(res.q == 1.0)
    assert [p.name for p in small_disk.iterdir()] == ["run"]


def test_a_full_disk_during_run_is_one_line(small_disk, capsys):
    assert main(["run", "pd-gravity", "--out", str(small_disk), "--no-plots", "--t-final", "1"]) in (0, 1)
    before = mc.SimResult.load(small_disk / "pd-gravity")
    filler = small_disk / "filler"
    with open(filler, "wb") as fh:  # leave less room than the next run needs
        try:
            fh.write(b"\0" * (1024 * 1024))
        except OSError:
            pass
    capsys.readouterr()
    assert main(["run", "pd-gravity", "--out", str(small_disk), "--no-plots", "--t-final", "3"]) == 2
    assert "No space left on device" in _one_line(capsys)
    after = mc.SimResult.load(small_disk / "pd-gravity")
    assert np.array_equal(before.q, after.q)


def test_write_atomic_on_a_full_disk_keeps_the_old_file(small_disk):
    from manipctl.io.writers import write_atomic

    p = write_atomic(small_disk / "a.json", "old")
    with pytest.raises(InputError, match=r"a.json: cannot write: No space left"):
        write_atomic(p, "x" * (2 * 1024 * 1024))
    assert p.read_text() == "old" and sorted(f.name for f in small_disk.iterdir()) == ["a.json"]


# --- stdout -------------------------------------------------------------------------
def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "manipctl.cli", *args], capture_output=True,
                          text=True, timeout=300, env={**os.environ, "MANIPCTL_QUIET_COMPILE": "1"}, **kw)  # fmt: skip


def test_schema_to_a_full_stdout_is_one_line():
    with open("/dev/full", "w") as full:
        done = subprocess.run([sys.executable, "-m", "manipctl.cli", "schema", "scenario"], stdout=full,
                              stderr=subprocess.PIPE, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == ["manipctl: error: writing the output: No space left on device"]


def test_schema_to_a_closed_pipe_is_one_line():
    proc = subprocess.Popen([sys.executable, "-m", "manipctl.cli", "schema", "scenario"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    proc.stdout.close()  # the reader went away (e.g. `| head` finished)
    err = proc.stderr.read()
    assert proc.wait(timeout=300) == 2
    assert err.strip().splitlines() == ["manipctl: error: writing the output: Broken pipe"], err


def test_a_closed_stdout_is_one_line():
    done = subprocess.run([sys.executable, "-c", "import os, sys; os.close(1); sys.stdout = None; "
                           "sys.argv = ['manipctl', 'list']; from manipctl.cli import main; sys.exit(main())"],
                          stderr=subprocess.PIPE, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 2 and "stdout is closed" in done.stderr and "Traceback" not in done.stderr


# --- --dask -------------------------------------------------------------------------
SWEEP = """
name = "t"
scenarios = {scenarios}
runs = 1
chunk_size = 2
[simulation]
t_final = 0.5
[[vary]]
target = "plant"
name = "m1"
relative = 0.1
"""


def _sweep(tmp_path, scenarios='["pd-gravity-mismatch"]') -> Path:
    p = tmp_path / "t.toml"
    p.write_text(SWEEP.format(scenarios=scenarios))
    return p


def test_dask_with_a_closed_port_is_one_line_within_5_s(tmp_path, capsys):
    t0 = time.perf_counter()
    assert main(["sweep", str(_sweep(tmp_path)), "--out", str(tmp_path / "o"), "--dask", "tcp://127.0.0.1:9"]) == 2
    assert time.perf_counter() - t0 < 5.0
    line = _one_line(capsys)
    assert "127.0.0.1:9" in line and "refused" in line
    assert not (tmp_path / "o").exists()  # checked before any work


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:port", "tcp://[::1", "tcp://:8786", "tcp://host:8786/path"])
def test_a_malformed_dask_address_is_one_line(tmp_path, capsys, address):
    assert main(["sweep", str(_sweep(tmp_path)), "--out", str(tmp_path / "o"), "--dask", address]) == 2
    assert address in _one_line(capsys)


# --- sweep folders --------------------------------------------------------------------
def test_a_sweep_listing_a_scenario_twice_is_refused(tmp_path):
    from manipctl.sweep import load_sweep

    with pytest.raises(InputError, match=r"^sweep.scenarios\[1\]: 'pd-gravity' is listed twice"):
        load_sweep(_sweep(tmp_path, '["pd-gravity", "pd-gravity"]'))


@pytest.fixture
def finished_sweep(tmp_path):
    out = tmp_path / "o"
    assert main(["sweep", str(_sweep(tmp_path, '["pd-gravity-mismatch", "pid-gravity"]')), "--out", str(out)]) == 0
    return tmp_path, out


@pytest.mark.parametrize(
    "target,data,word",
    [
        ("design.json", b"{half", "design.json"),
        ("design.json", b"[1, 2]", "fingerprint"),
        ("design.json", b'{"fingerprint": 7}', "fingerprint"),
        ("chunk", b"PAR1garbage", "chunk-00000"),
        ("chunk", b"", "chunk-00000"),
    ],
    ids=["design-not-json", "design-a-list", "design-no-fingerprint", "chunk-garbage", "chunk-empty"],
)
def test_a_damaged_sweep_folder_resumed_is_one_line(finished_sweep, capsys, target, data, word):
    tmp_path, out = finished_sweep
    path = out / target if target != "chunk" else sorted((out / "chunks").iterdir())[0]
    path.write_bytes(data)
    capsys.readouterr()
    assert main(["sweep", str(tmp_path / "t.toml"), "--out", str(out)]) == 2
    assert word in _one_line(capsys)


# --- --law files ------------------------------------------------------------------------
LAWS = {
    "raises-at-import": ("x = 1\nraise RuntimeError('boom')\n", ":2: raised RuntimeError: boom at import"),
    "syntax-error": ("def make(model:\n    pass\n", ":1: syntax error"),
    "factory-raises": ("def make(model):\n    return 1 / 0\n", ":2 raised ZeroDivisionError"),
    "not-a-controller": ("make = 3\n", "is not a Controller"),
    "no-such-name": ("other = 3\n", "defines no 'make'"),
    "import-missing": ("import no_such_module_here\n", "ModuleNotFoundError"),
    "latin-1": (b"# caf\xe9\nmake = 3\n", "UTF-8"),
    "exits-at-import": ("import sys\nsys.exit(3)\n", ":2: called sys.exit(3) at import"),
}


@pytest.mark.parametrize("label", list(LAWS))
def test_a_bad_law_file_is_one_line_naming_it(tmp_path, capsys, label):
    text, word = LAWS[label]
    p = tmp_path / "mylaw.py"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    assert main(["compare", "pd-gravity", "--law", f"{p}:make", "--out", str(tmp_path / "o"), "--t-final", "0.2"]) == 2
    line = _one_line(capsys)
    assert word in line and "mylaw.py" in line, line


def test_a_law_that_raises_inside_compare_is_one_line(tmp_path, capsys):
    p = tmp_path / "mylaw.py"
    p.write_text(textwrap.dedent("""
        import numpy as np
        import manipctl as mc

        def law(t, q, dq, ref, model, z):
            if t > 0.05:
                raise ValueError("gave up")
            return np.zeros(2), np.zeros(0)

        def make(model):
            return mc.PythonController(law, model, name="quits")
        """))
    assert main(["compare", "pd-gravity", "--law", f"{p}:make", "--out", str(tmp_path / "o"), "--t-final", "0.2"]) == 2
    line = _one_line(capsys)
    assert "law: quits raised ValueError: gave up (mylaw.py:7)" in line, line


# --- plain-Python laws ------------------------------------------------------------------
def _short(t, q, dq, ref, model, z):
    return np.zeros(1), np.zeros(0)


def _long_dz(t, q, dq, ref, model, z):
    return np.zeros(2), np.zeros(3)


def _nan_u(t, q, dq, ref, model, z):
    return np.full(2, np.nan), np.zeros(0)


def _inf_dz(t, q, dq, ref, model, z):
    return np.zeros(2), np.full(1, np.inf)


@pytest.mark.parametrize("compile", [True, False], ids=["compiled", "python"])
@pytest.mark.parametrize(
    "law,z0,match",
    [
        (_short, None, r"returned u of .*1.* expected .*2"),
        (_long_dz, None, r"returned u of .* dz of .*3.*expected .*0"),
        (_nan_u, None, r"returned a non-finite u at its first call"),
        (_inf_dz, [0.0], r"returned a non-finite dz at its first call"),
    ],
    ids=["short-u", "long-dz", "nan-u", "inf-dz"],
)
def test_a_python_law_is_checked_at_its_first_call(compile, law, z0, match):
    ctrl = mc.PythonController(law, ARM, z0=z0, compile=compile)
    with pytest.raises(InputError, match=match):
        mc.simulate(ARM, ctrl, REF, q0=[0.0, 0.0], t_final=0.05)


def test_a_compiled_law_that_goes_wrong_later_stops_with_its_error():
    """Sizes are checked at every call of a compiled law, not only the first: a law
    whose u shrinks at t > 0.02 stops the run with the error, never uninitialized u."""

    def shrinks(t, q, dq, ref, model, z):
        return (np.zeros(1) if t > 0.02 else np.zeros(2)), np.zeros(0)

    ctrl = mc.PythonController(shrinks, ARM, compile=True)
    with pytest.raises(InputError, match=r"^law: shrinks returned u of 1 values"):
        mc.simulate(ARM, ctrl, REF, q0=[0.0, 0.0], t_final=0.05)


def _untyped(t, q, dq, ref, model, z):
    s = "a" + 1  # noqa: F841 (what numba cannot type)
    return np.zeros(2), np.zeros(0)


def _no_method(t, q, dq, ref, model, z):
    return model.teleport(q), np.zeros(0)


@pytest.mark.parametrize("law,word", [(_untyped, "add"), (_no_method, "teleport")], ids=["add-str-int", "no-method"])
def test_numba_typing_errors_are_one_line(law, word):
    with pytest.raises(InputError) as info:
        mc.PythonController(law, ARM, compile=True)
    msg = str(info.value)
    assert "\n" not in msg and word in msg and "test_faults.py:" in msg and "compile=False" in msg, msg


def test_a_python_law_error_is_a_law_error_with_its_line():
    def breaks(t, q, dq, ref, model, z):
        if t > 0.01:
            return {}["missing"]
        return np.zeros(2), np.zeros(0)

    from manipctl.errors import LawError

    with pytest.raises(LawError, match=r"^law: breaks raised KeyError: 'missing' \(test_faults.py:\d+\)$"):
        mc.simulate(ARM, mc.PythonController(breaks, ARM), REF, q0=[0.0, 0.0], t_final=0.05)


def test_a_law_under_a_folder_named_manipctl_keeps_its_line(tmp_path):
    """A fresh `git clone` names its folder manipctl: a user's law anywhere under a
    folder of that name is still the user's frame (only the package's own folder is
    dropped from the traceback)."""
    import importlib.util

    from manipctl.errors import LawError

    d = tmp_path / "manipctl" / "laws"
    d.mkdir(parents=True)
    (d / "mine.py").write_text("import numpy as np\n\n\ndef breaks(t, q, dq, ref, model, z):\n"
                               "    if t > 0.01:\n        return {}['missing']\n"
                               "    return np.zeros(2), np.zeros(0)\n")  # fmt: skip
    spec = importlib.util.spec_from_file_location("mine_law", d / "mine.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    with pytest.raises(LawError, match=r"^law: breaks raised KeyError: 'missing' \(mine.py:6\)$"):
        mc.simulate(ARM, mc.PythonController(module.breaks, ARM), REF, q0=[0.0, 0.0], t_final=0.05)


# --- numbers checked before work ------------------------------------------------------------
def test_excite_with_huge_harmonics_is_refused_at_once(tmp_path, capsys):
    t0 = time.perf_counter()
    assert main(["excite", "--robot", "two-link-urdf", "--out", str(tmp_path / "x.toml"),
                 "--harmonics", "100000000000"]) == 2  # fmt: skip
    assert time.perf_counter() - t0 < 10
    line = _one_line(capsys)
    assert line.startswith("manipctl: error: harmonics: would need") and "GiB" in line


def test_design_excitation_with_huge_samples_is_refused():
    from manipctl.identification import design_excitation

    with pytest.raises(InputError, match=r"^samples: would need"):
        design_excitation(mc.UrdfRobot.two_link(), samples=10**12, iterations=0)


# --- claims beyond a short run ---------------------------------------------------------------
def test_a_diverges_claim_beyond_a_short_run_is_not_evaluated(tmp_path, capsys):
    name = "adaptive-jacobian-tracking-noisy-unfiltered"
    assert main(["run", name, "--out", str(tmp_path), "--no-plots", "--t-final", "2"]) == 0
    claims = json.loads((tmp_path / name / "metrics.json").read_text())["claims"]
    diverges = [c for c in claims.values() if c["kind"] == "diverges"]
    assert diverges and all(c["passed"] is None and "not evaluated" in c["note"] for c in diverges)


# --- numbers at the API's edge ----------------------------------------------------------------
def _pd():
    return mc.PDGravity(ARM, 10, 5)


def test_the_step_api_takes_lists_as_numbers():
    step = mc.StepController(_pd(), REF)
    assert np.array_equal(step.step(0.0, [0, 0], [0, 0]), step.step(0.0, np.zeros(2), np.zeros(2)))


@pytest.fixture(scope="module")
def recording():
    from manipctl.identification import random_excitation, simulate_experiment

    robot = mc.UrdfRobot.two_link()
    return robot, simulate_experiment(robot, random_excitation(robot, seed=1), t_final=2.0)[0]


@pytest.mark.parametrize(
    "kwargs,field",
    [({"decimate": 0}, "decimate"), ({"decimate": "x"}, "decimate"), ({"cutoff_hz": "x"}, "cutoff_hz"),
     ({"trim": "x"}, "trim"), ({"trim": -1.0}, "trim"), ({"order": 0}, "order")],
    ids=["decimate-0", "decimate-str", "cutoff-str", "trim-str", "trim-negative", "order-0"],
)  # fmt: skip
def test_identify_options_are_checked(recording, kwargs, field):
    from manipctl.identification import identify

    robot, rec = recording
    with pytest.raises(InputError, match=rf"^{field}:"):
        identify(rec, robot, consistent=False, **kwargs)


def test_a_recording_of_strings_is_one_line():
    from manipctl.identification import Recording

    with pytest.raises(InputError, match=r"^data: t, q, u and dq: expected arrays of numbers"):
        Recording.from_arrays(["a", "b"], np.zeros((2, 2)), np.zeros((2, 2)))


def test_random_excitation_checks_its_harmonics():
    from manipctl.identification import random_excitation

    with pytest.raises(InputError, match=r"^harmonics: expected a positive integer"):
        random_excitation(mc.UrdfRobot.two_link(), harmonics=0)


def test_a_stability_grid_too_large_is_refused_before_work(tmp_path, capsys):
    assert main(["stability", "--out", str(tmp_path / "s"), "--grid-a", "100000", "--grid-e", "100000"]) == 2
    assert "--grid-a x --grid-e: would need 1e+10 runs; at most 1e+06" in _one_line(capsys)
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize(
    "kwargs,field",
    [({"t_final": "long"}, "t_final"), ({"rtol": None}, "rtol"), ({"max_steps": 0}, "max_steps"),
     ({"references": [REF, mc.Reference.setpoint([0.5, 0.2, 0.1])]}, "reference")],
    ids=["t_final", "rtol", "max_steps", "a-member's-reference"],
)  # fmt: skip
def test_a_batch_checks_what_simulate_checks(kwargs, field):
    args = {"plants": ARM, "controllers": _pd(), "references": REF, "q0": np.zeros((2, 2)), "t_final": 0.1}
    with pytest.raises(InputError, match=rf"^{field}:"):
        mc.simulate_batch(**{**args, **kwargs})


def test_a_run_never_replaces_the_current_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.txt").write_text("keep")
    with pytest.raises(InputError, match=r"cannot replace the current folder"):
        _result(10, 1.0).save(".")
    assert (tmp_path / "mine.txt").read_text() == "keep"


@pytest.mark.parametrize("tmp_ok", [True, False])
def test_a_read_only_install_caches_in_a_temporary_folder_or_says_so(tmp_path, tmp_ok):
    """numba finds no writable cache folder (as in a locked-down container: the
    package, NUMBA_CACHE_DIR and HOME read-only; here every locator numba may use is
    under a plain file, which even root cannot write into): the kernels are cached in
    a temporary folder with one line saying so, or, where none can be made (mkdtemp
    failing), the CLI says so in one line naming NUMBA_CACHE_DIR, exit code 2."""
    import os
    import subprocess
    import sys

    blocker = tmp_path / "a-file"
    blocker.write_text("")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(blocker / "cache"), TMPDIR=str(tmp_path),
               NUMBA_CACHE_LOCATOR_CLASSES="UserProvidedCacheLocator", HOME=str(blocker / "home"))  # fmt: skip
    env.pop("MANIPCTL_QUIET_COMPILE", None)
    if tmp_ok:
        code = "import numpy as np, manipctl as mc; print(mc.TwoLinkArm().gravity(np.zeros(2)))"
    else:
        code = ("import errno, sys, tempfile\n"
                "made = tempfile.mkdtemp\n"
                "def no(*a, prefix='', **k):\n"
                "    if prefix.startswith('manipctl-numba'):\n"
                "        raise OSError(errno.EROFS, 'Read-only file system')\n"
                "    return made(*a, prefix=prefix, **k)\n"
                "tempfile.mkdtemp = no\n"
                "from manipctl.cli import main\n"
                "sys.exit(main(['run', 'pd-gravity', '--no-plots', '--out', sys.argv[1]]))\n")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "out")], env=env,
                         capture_output=True, text=True)  # fmt: skip
    assert "Traceback" not in out.stderr, out.stderr
    if tmp_ok:
        assert out.returncode == 0, out.stderr
        lines = [ln for ln in out.stderr.splitlines() if "not writable" in ln]
        assert len(lines) == 1 and "NUMBA_CACHE_DIR" in lines[0] and str(tmp_path) in lines[0]
        assert any(p.name.startswith("manipctl-numba-cache-") for p in tmp_path.iterdir())
    else:
        err = [ln for ln in out.stderr.splitlines() if "error" in ln]
        assert out.returncode == 2 and len(err) == 1, out.stderr
        assert "NUMBA_CACHE_DIR: expected a writable folder" in err[0]


# --- hardening, round three (issue 40): numbers and tables checked before work ---------------
def test_a_friction_no_motor_overcomes_is_refused_at_once(run_changed):
    t0 = time.perf_counter()
    expected = "friction.coulomb: expected at most joint 1's effort limit 87 N m"
    code, err = run_changed("panda-friction-tracking", "coulomb = [0.55, 0.45, 0.6, 0.5, 0.35, 0.3, 0.2]",
                            "coulomb = 1e6")  # fmt: skip
    assert code == 2 and expected in err and time.perf_counter() - t0 < 30, err
    assert len([ln for ln in err.strip().splitlines() if "error" in ln]) == 1


def test_substeps_beyond_what_can_be_computed_are_refused_at_once(run_changed):
    t0 = time.perf_counter()
    code, err = run_changed("panda-pd-gravity-1khz", 'mode = "zoh"', 'mode = "zoh"\nsubsteps = 1000000000')
    assert code == 2 and "substeps: expected at most" in err and time.perf_counter() - t0 < 30, err


def test_a_pickup_far_away_or_in_a_digital_mode_is_one_line(run_changed):
    code, err = run_changed("panda-payload-pickup", "com = [0.01, -0.01, 0.06]", "com = [1e200, 0, 0]")
    assert code == 2 and "plant.pickup.com: expected a centre of mass within 10 m" in err, err
    from manipctl.scenarios import load_scenario
    from manipctl.scenarios.runner import simulate_scenario

    sc = load_scenario("panda-payload-pickup")
    with pytest.raises(InputError, match=r"^plant.pickup: runs in the error-controlled modes .* 'zoh'"):
        simulate_scenario(sc, mode="zoh", t_final=10.5)


def test_the_simulated_arm_checks_its_robot_and_pose():
    from manipctl.hardware import SimulatedArm
    from manipctl.robots.urdf import UrdfRobot

    fr3 = UrdfRobot.from_example("fr3")
    for q0, match in [(np.full(7, np.nan), "^q0: expected finite"), (np.zeros(3), "^q0: expected 7")]:
        with pytest.raises(InputError, match=match):
            SimulatedArm(fr3, q0=q0)
    with pytest.raises(InputError, match="^robot: SimulatedArm needs an arm from a URDF"):
        SimulatedArm(mc.TwoLinkArm())


def test_friction_and_payload_values_of_the_wrong_kind(tmp_path):
    import json

    from manipctl.identification.payload import load_payload
    from manipctl.robots.urdf import UrdfRobot

    panda = UrdfRobot.from_example("panda")
    for bad in (True, "1", [True] * 7):
        with pytest.raises(InputError, match="^friction.coulomb: expected a number or 7 numbers"):
            panda.with_friction(coulomb=bad)
    doc = {"frame": "panda_hand", "mass": 1.0, "com": [0, 0, 0.1],
           "inertia": [["0.01", "0", "0"], ["0", "0.01", "0"], ["0", "0", "0.01"]]}  # fmt: skip
    (tmp_path / "payload.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"payload.json: inertia: expected numbers"):
        load_payload(tmp_path)
    with pytest.raises(InputError, match="^payload.com: expected a centre of mass within"):
        panda.with_payload(1.0, [1e200, 0, 0])


def test_the_chapters_urdf_arm_says_what_it_cannot_do():
    from manipctl.robots.urdf import UrdfRobot
    from manipctl.simulate.mujoco_plant import MujocoPlant

    arm = UrdfRobot.two_link()
    with pytest.raises(InputError, match=r"^payload: not supported on two_link.urdf: .* thin rod"):
        arm.with_payload(1.0, [0, 0, 0])
    with pytest.raises(InputError, match=r"^plant: .* is not supported by MuJoCo: .* thin rods"):
        MujocoPlant.from_urdf_robot(arm)


def test_a_huge_pulse_writes_no_mujoco_log(run_changed, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, err = run_changed("panda-collision-pulse", "size = 5.0", "size = 1e9")
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert code in (0, 1)  # it ran: a fault is its status, not a crash


def test_identify_on_data_no_fit_can_use_is_one_line(tmp_path, capsys):
    from manipctl import identification as ident

    t = np.arange(2000) * 1e-3
    q = 0.1 * np.sin(np.outer(t, np.arange(1, 8)))
    u = np.cos(np.outer(t, np.arange(1, 8)))
    for name, qq, uu, args, expected in [
        ("huge", q * 1e300, u, [], "q1: expected |value| <= 1e+06"),
        ("torque", q, u * 1e300, [], "u1: expected |value| <= 1e+06"),
        ("still", 0 * q, u, [], "data: the regressor is singular"),
        ("still-payload", 0 * q, u, ["--payload"], "data: the regressor is singular"),
    ]:  # fmt: skip
        path = tmp_path / f"{name}.csv"
        ident.Recording(t, qq, uu, None, "x").to_csv(path)
        assert main(["identify", str(path), "--robot", "panda", *args]) == 2, name
        assert expected in _one_line(capsys), name
    two = tmp_path / "planar.csv"
    ident.Recording(t, q[:, :2], u[:, :2], None, "x").to_csv(two)
    assert main(["identify", str(two), "--robot", "two-link-urdf", "--payload"]) == 2
    assert "data: the regressor is singular" in _one_line(capsys)


@pytest.mark.parametrize("args,expected", [
    (["--payload", "--validate", "X"], "--validate: not with --payload"),
    (["--payload", "--armature"], "--armature: not with --payload"),
    (["--payload", "--holdout", "0.3"], "--holdout: not with --payload"),
    (["--validate", "X", "--holdout", "0.3"], "--holdout: not with --validate"),
])  # fmt: skip
def test_identify_options_that_would_be_ignored_are_refused(tmp_path, capsys, args, expected):
    from manipctl import identification as ident

    t = np.arange(200) * 1e-3
    path = tmp_path / "d.csv"
    ident.Recording(t, np.zeros((200, 7)), np.zeros((200, 7)), None, "x").to_csv(path)
    args = [str(path) if a == "X" else a for a in args]
    assert main(["identify", str(path), "--robot", "panda", *args]) == 2
    assert expected in _one_line(capsys)


def test_excite_with_a_negative_seed_or_a_folder_as_out(tmp_path, capsys):
    assert main(["excite", "--robot", "two-link-urdf", "--out", str(tmp_path / "x.toml"), "--seed", "-1"]) == 2
    assert "--seed: expected an integer >= 0" in _one_line(capsys)
    (tmp_path / "d.toml").mkdir()
    assert main(["excite", "--robot", "two-link-urdf", "--out", str(tmp_path / "d.toml"),
                 "--iterations", "1"]) == 2  # fmt: skip
    assert "is a folder" in _one_line(capsys)


def test_a_sweep_varying_a_gain_twice_or_naming_its_scenario_file(tmp_path, capsys):
    from manipctl.scenarios import scenario_path
    from manipctl.sweep.spec import load_sweep

    (tmp_path / "mine.toml").write_text(scenario_path("pd-gravity").read_text())
    vary = '[[vary]]\ntarget = "controller"\nname = "Kp"\nrelative = 0.1\n'
    (tmp_path / "s.toml").write_text('scenarios = ["mine.toml"]\nruns = 2\n' + vary)
    assert load_sweep(tmp_path / "s.toml").scenarios == ["mine.toml"]  # found beside the spec
    (tmp_path / "twice.toml").write_text('scenarios = ["mine"]\nruns = 2\n' + vary + vary)
    with pytest.raises(InputError, match=r"^sweep.vary\[1\]: controller.Kp is varied twice"):
        load_sweep(tmp_path / "twice.toml")


def test_a_file_reference_with_a_bad_table_names_that_file(tmp_path, capsys):
    """The reader owns the included [reference]: its errors name the file they are in."""
    from importlib import resources

    base = (resources.files("manipctl") / "scenarios" / "pd-gravity.toml").read_text()
    use = base.replace('kind = "setpoint"\nq_d = ["pi/2", "pi/3"]', 'kind = "file"\npath = "ref.toml"')
    assert use != base
    (tmp_path / "use.toml").write_text(use)
    for table, word in (('kind = "sinus"', "reference.kind"), ('kind = "setpoint"\nq_d = [1, 2, 3]', "reference.q_d")):
        (tmp_path / "ref.toml").write_text(f"[reference]\n{table}\n")
        assert main(["run", str(tmp_path / "use.toml"), "--no-plots", "--out", str(tmp_path / "o")]) == 2
        line = _one_line(capsys)
        assert line.startswith(f"manipctl: error: {tmp_path / 'ref.toml'}: {word}"), line
