"""Pose tasks in scenario files (issue 41): the pose references of the TOML format
against the NumPy statement of manipctl.references.pose, every bad input as one line
naming its field, the reach check, and the shipped pose scenarios' claims."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from manipctl import so3
from manipctl.cli import main
from manipctl.errors import InputError
from manipctl.references import pose as pr
from manipctl.scenarios import builtin_names, parse_scenario
from manipctl.scenarios.runner import run_scenario

Q0 = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
POSE_SCENARIOS = ["fr3-impedance-170", "panda-impedance-170", "panda-impedance-nullspace", "fr3-osc-figure8",
                  "fr3-osc-figure8-1khz", "panda-osc-figure8-1khz", "panda-osc-singularity"]  # fmt: skip


def _doc(reference: dict, controller=None, robot="panda", q0=Q0) -> dict:
    return {"plant": {"robot": robot},
            "controller": controller or {"law": "cartesian-impedance", "K": [600, 600, 600, 50, 50, 50]},
            "reference": reference, "initial": {"q0": list(q0)}, "simulation": {"t_final": 1.0}}  # fmt: skip


def _toml(value) -> str:
    """A value as TOML (inline tables and arrays; what these tests write)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return json.dumps(value)


def _write(path, doc: dict):
    path.write_text("".join(f"[{t}]\n" + "".join(f"{k} = {_toml(v)}\n" for k, v in table.items())
                            for t, table in doc.items()))  # fmt: skip
    return path


def _samples(ref, ts=(0.0, 0.37, 1.2, 2.9, 5.0)):
    return np.array([ref(t) for t in ts])


def test_the_shipped_pose_scenarios_are_there():
    assert set(POSE_SCENARIOS) <= set(builtin_names())


def test_a_relative_set_point_is_the_pose_at_q0_moved_and_turned():
    sc = parse_scenario(_doc({"kind": "pose", "relative": True, "position": [0.05, 0.0, -0.05],
                              "orientation": {"rpy_deg": [0, 0, 170]}}))  # fmt: skip
    R0, p0 = sc.plant.frame_pose(np.array(Q0))
    s = sc.reference.at(0.0)
    assert np.allclose(s.p, p0 + [0.05, 0.0, -0.05], atol=1e-14)
    Rz = Rotation.from_euler("xyz", [0, 0, 170], degrees=True).as_matrix()
    assert np.allclose(s.R, Rz @ R0, atol=1e-12)
    assert np.degrees(np.linalg.norm(so3.log(s.R @ R0.T))) == pytest.approx(170.0, abs=1e-9)
    # absolute, and each of the three orientation forms gives the same R
    q = Rotation.from_matrix(s.R).as_quat(scalar_first=True)
    forms = [{"quat": q.tolist()}, {"rotvec": so3.log(s.R).tolist()},
             {"rpy_deg": Rotation.from_matrix(s.R).as_euler("xyz", degrees=True).tolist()}]  # fmt: skip
    for form in forms:
        other = parse_scenario(_doc({"kind": "pose", "position": s.p.tolist(), "orientation": form}))
        assert np.allclose(other.reference.at(0.0).R, s.R, atol=1e-12), form
    # left out: the pose at q(0)
    held = parse_scenario(_doc({"kind": "pose"})).reference.at(0.0)
    assert np.allclose(held.p, p0, atol=1e-15) and np.allclose(held.R, R0, atol=1e-15)


def test_the_file_references_equal_their_numpy_statement():
    sc = parse_scenario(_doc({"kind": "pose-lissajous", "A": 0.15, "B": 0.075, "period": 6.664, "e1": [0, 1, 0],
                              "e2": [1, 0, 0], "theta_max_deg": 30, "axis": [1, 0, 0]}))  # fmt: skip
    R0, p0 = sc.plant.frame_pose(np.array(Q0))
    numpy = pr.PoseReference(pr.PoseLissajous(p0, R0, 0.15, 0.075, 2 * np.pi / 6.664, 2, 0.0, (0, 1, 0), (1, 0, 0),
                                              np.radians(30), (1, 0, 0)))  # fmt: skip
    assert np.allclose(_samples(sc.reference), _samples(numpy), rtol=0, atol=1e-14)
    assert sc.reference.label == "figure-8"
    # a move from the pose at q(0) to an end given relative to it
    sc = parse_scenario(_doc({"kind": "pose-move", "duration": 2.0, "t0": 0.5, "relative": True,
                              "end": {"position": [0.1, 0, 0], "orientation": {"rotvec": [0, 0, 1.0]}}}))  # fmt: skip
    numpy = pr.PoseReference(pr.PoseMove(p0, R0, p0 + [0.1, 0, 0], so3.exp(np.array([0, 0, 1.0])) @ R0, 2.0, 0.5))
    assert np.allclose(_samples(sc.reference), _samples(numpy), rtol=0, atol=1e-14)
    # timed poses
    table = {"kind": "pose-timed", "times": [0, 1, 2.5], "positions": [[0.3, 0, 0.5], [0.4, 0.1, 0.5], [0.3, 0, 0.6]],
             "orientations": [{"rpy_deg": [180, 0, 0]}, {"rpy_deg": [180, 0, 30]}, {"quat": [0, 1, 0, 0]}]}
    sc = parse_scenario(_doc(table))
    Rs = [Rotation.from_euler("xyz", e, degrees=True).as_matrix() for e in ([180, 0, 0], [180, 0, 30])]
    numpy = pr.PoseReference(pr.TimedPoses(table["times"], table["positions"], [*Rs, np.diag([1.0, -1, -1])]))
    assert np.allclose(_samples(sc.reference), _samples(numpy), rtol=0, atol=1e-13)


BAD = [
    ({"kind": "pose", "orientation": {"quat": [0, 0, 0, 0]}}, None, "reference.orientation.quat: expected a unit "
     "quaternion (w, x, y, z), got zero"),
    ({"kind": "pose", "orientation": {"quat": [1, 0, 0, 0.01]}}, None, "reference.orientation.quat: expected a unit "
     "quaternion"),
    ({"kind": "pose", "orientation": {"quat": [1, 0, 0, "nan"]}}, None, "reference.orientation.quat"),
    ({"kind": "pose", "orientation": {"quat": [1, 0, 0]}}, None, "reference.orientation.quat: expected a quaternion"),
    ({"kind": "pose", "orientation": {"quat": [1, 0, 0, 0], "rpy_deg": [0, 0, 0]}}, None,
     "reference.orientation: expected exactly one of quat, rotvec or rpy_deg"),
    ({"kind": "pose", "orientation": {}}, None, "reference.orientation: expected exactly one"),
    ({"kind": "pose", "position": [0.3, 0.0]}, None, "reference.position: expected 3 numbers, got 2"),
    ({"kind": "pose", "position": [2.0, 0.0, 0.3]}, None, "reference: the position [2.0, 0.0, 0.3] m is out of reach"),
    ({"kind": "pose-lissajous", "A": 2.0, "B": 0.1, "period": 5}, None, "is out of reach"),
    ({"kind": "pose-lissajous", "A": 0.1, "B": 0.1, "period": 5, "e1": [1, 1, 0]}, None,
     "reference.e1: expected a unit vector"),
    ({"kind": "pose-move", "duration": 0.0, "end": {}}, None, "reference.duration: expected a positive number"),
    ({"kind": "pose-timed", "times": [0, 1], "positions": [[0.3, 0, 0.5]], "orientations": [{"quat": [1, 0, 0, 0]}]},
     None, "reference.positions: expected 2 positions"),
    ({"kind": "pose-timed", "times": [1, 0], "positions": [[0.3, 0, 0.5]] * 2,
      "orientations": [{"quat": [1, 0, 0, 0]}] * 2}, None, "reference.times: expected at least 2 increasing"),
    ({"kind": "setpoint", "x_d": [0.4, 0.0, 0.4]}, None, "reference.kind: a pose law takes a pose reference"),
    ({"kind": "pose"}, {"law": "cartesian-impedance", "K": [[1, 2, 0, 0, 0, 0]] + [[0] * 6] * 5},
     "controller.K: expected a symmetric matrix"),
    ({"kind": "pose"}, {"law": "cartesian-impedance", "K": [600, 600, 600, -50, 50, 50]},
     "controller.K: expected"),
    ({"kind": "pose"}, {"law": "operational-space", "Kp": [[100, 0, 0, 0, 0, 0], [0, 100, 0, 0, 0, 0],
                                                        [0, 0, 100, 0, 0, 0], [0, 0, 0, 0, 0, 0],
                                                        [0, 0, 0, 0, 10, 0], [0, 0, 0, 0, 0, 10]]},
     "controller.Kp: expected"),
    ({"kind": "pose"}, {"law": "cartesian-impedance", "K": [600, 600, 600, 50, 50]}, "controller.K: expected"),
    ({"kind": "pose"}, {"law": "cartesian-impedance", "K": 100.0, "frame": "no_such_frame"},
     "controller.frame: 'no_such_frame' is not a frame of this URDF; it has panda_link0, panda_joint1"),
    ({"kind": "pose"}, {"law": "pd-gravity", "Kp": 10.0, "Kv": 1.0}, "reference.kind: 'pose' is a pose reference"),
]  # fmt: skip


@pytest.mark.parametrize("reference, controller, message", BAD)
def test_bad_pose_input_is_one_line_naming_the_field(tmp_path, capsys, reference, controller, message):
    f = _write(tmp_path / "bad.toml", _doc(reference, controller))
    assert main(["run", str(f), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("manipctl: error: ") and "\n" not in err and "Traceback" not in err, err
    assert message in err, err


def test_a_nearly_unit_quaternion_is_normalized():
    q = np.array([1.0 + 5e-7, 0.0, 0.0, 0.0])
    sc = parse_scenario(_doc({"kind": "pose", "orientation": {"quat": q.tolist()}}))
    assert np.allclose(sc.reference.at(0.0).R, np.eye(3), atol=1e-15)


def test_the_reach_ball_holds_every_pose_and_refuses_outside_it():
    from manipctl.robots.urdf import UrdfRobot

    for name in ("panda", "fr3", "ur5"):
        robot = UrdfRobot.from_example(name)
        c, r = robot.reach()
        lo, hi = (np.clip(b, -2 * np.pi, 2 * np.pi) for b in robot.joint_limits())
        rng = np.random.default_rng(3)
        d = [np.linalg.norm(robot.frame_pose(rng.uniform(lo, hi))[1] - c) for _ in range(500)]
        assert max(d) < r, name  # the triangle inequality: never beyond
        assert max(d) > 0.75 * r, name  # and not a loose bound
    with pytest.raises(InputError, match="out of reach"):
        from manipctl.control.pose import check_reach

        ref = pr.PoseReference(pr.PoseSetpoint(c + [r + 0.01, 0, 0], np.eye(3)))
        check_reach(robot, None, None, ref)


@pytest.fixture(scope="module")
def pose_runs():
    return {name: run_scenario(name) for name in POSE_SCENARIOS}


@pytest.mark.parametrize("name", POSE_SCENARIOS)
def test_every_claim_of_the_pose_scenarios_holds(pose_runs, name):
    res = pose_runs[name]
    assert res.status == "ok" and res.metrics["claims"]
    for cname, c in res.metrics["claims"].items():
        assert c["passed"], (name, cname, c)


def test_the_pose_scenarios_numbers(pose_runs):
    # 170 degrees turned as 170, not 190: the peak orientation error is the start's
    for name in ("fr3-impedance-170", "panda-impedance-170"):
        m = pose_runs[name].metrics
        assert 169.9 < m["peak_orientation_error_deg"] < 170.1
    assert pose_runs["panda-impedance-170"].metrics["lyapunov_valid"]
    assert not pose_runs["fr3-impedance-170"].metrics["lyapunov_valid"]  # its clip: V not certified
    # the figure-8 at 0.2 m/s with +-30 degrees
    ref = pose_runs["fr3-osc-figure8"]
    speed = np.linalg.norm(ref.vel_d[:, :3], axis=1)
    assert speed.max() == pytest.approx(0.2, rel=1e-3)
    swing = np.degrees(np.linalg.norm(so3.log(so3.exp(ref.pos_d[0, 3:]).T @ so3.exp(ref.pos_d[1666, 3:]))))
    assert swing == pytest.approx(30.0, abs=0.1)  # a quarter period (1.666 s) in: the largest swing
    # the singular path: the damping recorded at every sample, J's sigma_min falling below 1e-3
    sing = pose_runs["panda-osc-singularity"]
    assert np.all(sing.extra["damping"] == 0.05) and sing.extra["damping"].shape == sing.t.shape
    assert np.nanmin(sing.extra["sigma_min"]) < 1e-3 and np.all(np.isfinite(sing.u))
    # the null space turned the elbow while the tool held
    ns = pose_runs["panda-impedance-nullspace"]
    assert np.abs(ns.q[-1, [0, 2]] - ns.q[0, [0, 2]]).min() > 0.1


def test_pose_runs_have_their_figures_report_lines_and_compare_columns(pose_runs, tmp_path):
    from manipctl.scenarios import load_scenario
    from manipctl.scenarios.comparison import compare
    from manipctl.viz.plots import scenario_figures
    from manipctl.viz.report import write_report

    name = "panda-osc-singularity"
    res = pose_runs[name]
    figs = scenario_figures(res, load_scenario(name).plant, tmp_path / name)
    assert {"errors", "sigma_min", "path", "torques"} <= set(figs)
    assert all(p.stat().st_size > 10_000 for p in figs.values())
    text = write_report(tmp_path, {name: res}, {name: figs}, {name: load_scenario(name)}).read_text()
    m = res.metrics
    final = f"final {m['final_position_error_mm']:.3g} mm and {m['final_orientation_error_deg']:.3g} deg"
    assert f"- pose error: {final}" in text
    assert "![panda-osc-singularity sigma_min](panda-osc-singularity/sigma_min.png)" in text
    # compare on a pose task: the frame's errors in mm and degrees, computed here again
    table = compare(["panda-impedance-170", "panda-impedance-nullspace"], t_final=2.0, windows=[(0.0, 2.0)])
    assert table.pose
    head, rows = table.table()
    assert head[2] == "RMS error (mm, deg) [0, 2] s"
    for row, r in zip(table.rows, rows, strict=True):
        run = table.results[row["label"]]
        err = run.extra["pose_error"]
        mm = np.sqrt(np.mean(np.sum(err[:, :3] ** 2, axis=1))) * 1e3
        deg = np.degrees(np.sqrt(np.mean(np.sum(err[:, 3:] ** 2, axis=1))))
        assert r[2] == f"{mm:.3g}, {deg:.3g}"
    # two laws on the Panda's task: libfranka's orientation stiffness, 10 N m/rad, turns the 170 degrees
    # slower than the other's 50
    a, b = (table.rows[i]["windows"][0]["rms_deg"] for i in (0, 1))
    assert b < a
    # a law of another robot on this task: its frame is not on this arm, one line
    with pytest.raises(InputError, match="frame: 'link8' is not a frame of this URDF"):
        compare(["panda-impedance-170", "fr3-impedance-170"], t_final=0.1)
    table.save(tmp_path / "cmp")
    assert "orientation error (deg)" in (tmp_path / "cmp" / "report.md").read_text()
