"""Hardening, second round: every file manipctl reads back is read by one checked
reader per format (manipctl.io.readers), so a damaged file is one InputError line naming
the file and the field, from the API and from the CLI (exit code 2, no traceback)."""

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import manipctl as mc
from manipctl.cli import main
from manipctl.errors import InputError
from manipctl.identification import Recording, load_identified

ARM = mc.TwoLinkArm()


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
    """A short saved run of the two-link arm (module-wide; tests copy it)."""
    d = tmp_path_factory.mktemp("runs") / "pd"
    res = mc.simulate(ARM, mc.PDGravity(ARM, 10, 5), mc.Reference.setpoint([0.5, 0.2]),
                      q0=[0.0, 0.0], t_final=0.2, name="pd")  # fmt: skip
    res.save(d)
    return d


def _copy(src: Path, dst: Path) -> Path:
    dst.mkdir(parents=True)
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    return dst


def _npz_edit(d: Path, edit) -> None:
    with np.load(d / "trajectory.npz") as z:
        a = {k: z[k] for k in z.files}
    edit(a)
    with open(d / "trajectory.npz", "wb") as fh:
        np.savez(fh, **a)


def _json_edit(d: Path, edit) -> None:
    doc = json.loads((d / "metrics.json").read_text())
    edit(doc)
    (d / "metrics.json").write_text(json.dumps(doc))


def _truncate(name, keep):
    def go(d):
        b = (d / name).read_bytes()
        (d / name).write_bytes(b[: keep if keep >= 1 else int(len(b) * keep)])

    return go


def _bytes(name, data: bytes):
    return lambda d: (d / name).write_bytes(data)


def _object_array(d):
    a = {"t": np.arange(3.0), "q": np.array([object()] * 3, dtype=object)}
    with open(d / "trajectory.npz", "wb") as fh:
        np.savez(fh, **a)


def _folder(name):
    def go(d):
        (d / name).unlink()
        (d / name).mkdir()

    return go


#: (what is damaged, how, a word the one-line error must contain)
CORRUPTIONS = [
    ("npz-half", _truncate("trajectory.npz", 0.5), "trajectory.npz"),
    ("npz-10-bytes", _truncate("trajectory.npz", 10), "trajectory.npz"),
    ("npz-empty", _truncate("trajectory.npz", 0.0), "trajectory.npz"),
    ("npz-text", _bytes("trajectory.npz", b"t,q1\n0,1\n"), "trajectory.npz"),
    ("npz-folder", _folder("trajectory.npz"), "trajectory.npz"),
    ("npz-objects", _object_array, "trajectory.npz"),
    ("npz-no-q", lambda d: _npz_edit(d, lambda a: a.pop("q")), "q"),
    ("npz-no-t", lambda d: _npz_edit(d, lambda a: a.pop("t")), "t"),
    ("npz-short-q", lambda d: _npz_edit(d, lambda a: a.update(q=a["q"][:-3])), "q"),
    ("npz-short-u", lambda d: _npz_edit(d, lambda a: a.update(u=a["u"][1:])), "u"),
    ("npz-u-joints", lambda d: _npz_edit(d, lambda a: a.update(u=np.hstack([a["u"], a["u"]]))), "u"),
    ("npz-t-2d", lambda d: _npz_edit(d, lambda a: a.update(t=a["t"][:, None])), "t"),
    ("npz-t-backwards", lambda d: _npz_edit(d, lambda a: a.update(t=a["t"][::-1].copy())), "t"),
    ("npz-strings", lambda d: _npz_edit(d, lambda a: a.update(q=np.full(a["q"].shape, "x"))), "q"),
    ("json-half", _truncate("metrics.json", 0.5), "metrics.json"),
    ("json-empty", _truncate("metrics.json", 0.0), "metrics.json"),
    ("json-latin1", _bytes("metrics.json", '{"name": "caf\xe9"}'.encode("latin-1")), "UTF-8"),
    ("json-binary", _bytes("metrics.json", b"\x00\x01\x02{}"), "binary"),
    ("json-list", _bytes("metrics.json", b"[1, 2]"), "metrics.json"),
    ("json-layout-list", lambda d: _json_edit(d, lambda m: m.update(layout=[1])), "layout"),
    ("json-space", lambda d: _json_edit(d, lambda m: m["layout"].update(space="polar")), "space"),
    ("json-states", lambda d: _json_edit(d, lambda m: m["layout"].update(states="q")), "states"),
    ("json-state-missing", lambda d: _json_edit(d, lambda m: m["layout"].update(states=["theta"])), "theta"),
    ("json-info", lambda d: _json_edit(d, lambda m: m.update(info=[1, 2])), "info"),
    ("json-status", lambda d: _json_edit(d, lambda m: m.update(status=3)), "status"),
    ("json-no-space", lambda d: _json_edit(d, lambda m: m["layout"].pop("space")), "space"),
]


@pytest.mark.parametrize("label,damage,word", CORRUPTIONS, ids=[c[0] for c in CORRUPTIONS])
def test_a_damaged_saved_run_is_one_input_error(saved_run, tmp_path, label, damage, word):
    d = _copy(saved_run, tmp_path / "run")
    damage(d)
    with pytest.raises(InputError) as info:
        mc.SimResult.load(d)
    msg = str(info.value)
    assert "\n" not in msg and word in msg, msg


@pytest.mark.parametrize("label,damage,word", CORRUPTIONS, ids=[c[0] for c in CORRUPTIONS])
def test_the_cli_reports_a_damaged_run_in_one_line(saved_run, tmp_path, capsys, label, damage, word):
    d = _copy(saved_run, tmp_path / "run")
    damage(d)
    assert main(["animate", str(d), "--max-frames", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("manipctl: error:") and word in err[0], err


def test_an_intact_copy_loads_and_keeps_its_arrays(saved_run, tmp_path):
    """The control: the copy the corruption tests start from is a good run."""
    a, b = mc.SimResult.load(saved_run), mc.SimResult.load(_copy(saved_run, tmp_path / "run"))
    assert np.array_equal(a.q, b.q) and a.status == b.status == "ok" and a.name == "pd"


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(which=st.sampled_from(["trajectory.npz", "metrics.json"]), cut=st.floats(0.0, 1.0),
       flips=st.lists(st.tuples(st.floats(0, 1), st.integers(0, 255)), max_size=4))  # fmt: skip
def test_any_damaged_saved_run_loads_or_is_an_input_error(saved_run, tmp_path_factory, which, cut, flips):
    """Hypothesis: a saved run truncated anywhere and with bytes overwritten anywhere
    either loads (a flip that changed only values) or is an InputError, never
    another exception."""
    d = _copy(saved_run, tmp_path_factory.mktemp("h") / "run")
    data = bytearray((d / which).read_bytes())
    for where, value in flips:
        if data:
            data[min(int(where * len(data)), len(data) - 1)] = value
    (d / which).write_bytes(bytes(data[: int(cut * len(data)) if cut < 1 else len(data)]))
    try:
        res = mc.SimResult.load(d)
    except InputError as exc:
        assert "\n" not in str(exc)
    else:
        assert res.t.shape[0] == res.q.shape[0] == res.u.shape[0]


# --- recordings (CSV) -----------------------------------------------------------
def _csv(tmp_path, text, name="rec.csv") -> Path:
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return p


def _good_rows(n=400, header="t,q1,q2,u1,u2"):
    t = np.arange(n) * 1e-3
    rows = [header] + [f"{ti:.6f},{np.sin(ti):.6f},{np.cos(ti):.6f},{1 + ti:.6f},{2 - ti:.6f}" for ti in t]
    return "\n".join(rows) + "\n"


BAD_CSV = [
    ("latin-1", "t,q1,q2,u1,u2\n0,\xe9,1,2,3\n".encode("latin-1"), "UTF-8"),
    ("binary", bytes(range(256)), "binary"),
    ("empty", b"", "empty"),
    ("duplicated-column", "t,q1,q1,u1,u2\n0,0,0,0,0\n", "appears twice"),
    ("empty-column-name", "t,q1,,u1,u2\n0,0,0,0,0\n", "empty column"),
    ("ragged", "t,q1,q2,u1,u2\n0,0,0,0,0\n0.001,0,0\n", "line 3"),
    ("not-a-number", "t,q1,q2,u1,u2\n0,0,zero,0,0\n", "q2"),
    ("no-t", "time,q1,q2,u1,u2\n0,0,0,0,0\n", "column t"),
    ("header-only", "t,q1,q2,u1,u2\n", "samples"),
    ("too-short-for-the-filter", _good_rows(14), "filter"),
]


@pytest.mark.parametrize("label,text,word", BAD_CSV, ids=[c[0] for c in BAD_CSV])
def test_a_bad_recording_is_one_line_from_identify(tmp_path, capsys, label, text, word):
    p = _csv(tmp_path, text)
    assert main(["identify", str(p), "--robot", "two-link-urdf", "--no-consistent", "--holdout", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("manipctl: error:") and word in err[0], err


def test_a_byte_order_mark_is_read_as_utf8(tmp_path):
    """Excel's UTF-8 CSV starts with a byte-order mark: the header is still t, q1, ..."""
    p = _csv(tmp_path, b"\xef\xbb\xbf" + _good_rows(50).encode())
    rec = Recording.load(p)
    assert rec.n == 2 and rec.t.shape == (50,) and rec.t[0] == 0.0


def test_too_short_for_the_filter_names_the_needed_count(tmp_path):
    p = _csv(tmp_path, _good_rows(14))
    from manipctl.identification import derivatives

    with pytest.raises(InputError, match=r"needs more than \d+ samples, got 14"):
        derivatives(Recording.load(p))


def test_validation_with_no_torque_is_an_error_not_nan(tmp_path):
    """A validation recording whose torque is all zero cannot give a relative error."""
    from manipctl.identification import identify, random_excitation, simulate_experiment, validate

    robot = mc.UrdfRobot.two_link()
    rec, _ = simulate_experiment(robot, random_excitation(robot, seed=1), t_final=3.0)
    ident = identify(rec, robot, consistent=False)
    zero = Recording.from_arrays(rec.t, rec.q, np.zeros_like(rec.u), None, source="zero.csv")
    with pytest.raises(InputError, match=r"^zero.csv: u1: the measured torque is zero"):
        validate(ident, zero)


_cell = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.text(max_size=4),
                  st.integers(-5, 5).map(str))  # fmt: skip


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(header=st.lists(st.sampled_from(["t", "q1", "q2", "u1", "u2", "dq1", "x", ""]), min_size=0, max_size=7),
       rows=st.lists(st.lists(_cell, min_size=0, max_size=7), max_size=30),
       raw=st.binary(max_size=40))  # fmt: skip
def test_any_csv_loads_or_is_an_input_error(tmp_path_factory, header, rows, raw):
    """Hypothesis: whatever a CSV holds (any header, cells, bytes appended), loading
    it gives a Recording or an InputError line, never another exception."""
    text = "\n".join([",".join(header)] + [",".join(r) for r in rows]).encode() + raw
    p = _csv(tmp_path_factory.mktemp("csv"), text)
    try:
        rec = Recording.load(p)
    except InputError as exc:
        assert "\n" not in str(exc)
    else:
        assert rec.q.shape == rec.u.shape and np.all(np.isfinite(rec.q))


# --- identified.json ------------------------------------------------------------
BAD_IDENTIFIED = [
    ("not-json", b"{standard", "not JSON"),
    ("latin-1", '{"x": "\xe9"}'.encode("latin-1"), "UTF-8"),
    ("a-list", b"[1, 2, 3]", "JSON object"),
    ("no-parameters", b'{"robot_spec": {"example": "ur5"}}', "standard_consistent"),
    ("parameters-text", b'{"standard_consistent": "many"}', "standard_consistent"),
    ("parameters-nested", b'{"standard_consistent": [[1, 2], [3, 4]]}', "standard_consistent"),
    ("parameters-strings", b'{"standard_consistent": ["a", "b"]}', "standard_consistent"),
    ("robot-spec-list", b'{"standard_consistent": [1.0], "robot_spec": [1]}', "robot_spec"),
]


@pytest.mark.parametrize("label,data,word", BAD_IDENTIFIED, ids=[c[0] for c in BAD_IDENTIFIED])
def test_a_bad_identified_json_is_one_input_error(tmp_path, label, data, word):
    (tmp_path / "identified.json").write_bytes(data)
    with pytest.raises(InputError) as info:
        load_identified(tmp_path)
    assert word in str(info.value) and "identified.json" in str(info.value), str(info.value)


# --- scenario files ---------------------------------------------------------------
@pytest.mark.parametrize(
    "data,word",
    [(b"name = 'caf\xe9'\n", "UTF-8"), (b"\x00\x00binary", "binary"), (b"name = [\n", "TOML")],
    ids=["latin-1", "binary", "syntax"],
)
def test_a_bad_scenario_file_is_one_line(tmp_path, capsys, data, word):
    p = tmp_path / "s.toml"
    p.write_bytes(data)
    assert main(["run", str(p), "--out", str(tmp_path / "o"), "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0] and "s.toml" in err[0], err


def test_a_scenario_with_a_byte_order_mark_runs(tmp_path):
    from manipctl.scenarios import load_scenario

    src = Path(mc.__file__).parent / "scenarios" / "pd-gravity.toml"
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + src.read_bytes())
    assert load_scenario(p).name == load_scenario("pd-gravity").name


# --- the readers themselves ---------------------------------------------------------
def test_read_npz_refuses_pickles(tmp_path):
    from manipctl.io.readers import read_npz

    with zipfile.ZipFile(tmp_path / "x.npz", "w") as z:
        z.writestr("q.npy", b"\x93NUMPY\x01\x00v\x00{'descr': '|O', 'fortran_order': False, 'shape': (1,), }"
                   + b" " * 40 + b"\n" + b"garbage")  # fmt: skip
    with pytest.raises(InputError, match=r"x.npz"):
        read_npz(tmp_path / "x.npz")


def test_check_count_names_the_option():
    from manipctl.io.readers import check_count

    assert check_count(10, "frames") == 10
    with pytest.raises(InputError, match=r"^harmonics: would need .* GiB"):
        check_count(2**40, "harmonics")
