"""See the arm move: animations of the three kinds of robot, from the API and the CLI."""

import numpy as np
import pytest
from PIL import Image

import manipctl as mc
from manipctl.cli import main
from manipctl.errors import InputError
from manipctl.scenarios.runner import run_scenario


def _frames(path):
    im = Image.open(path)
    out = []
    for i in range(im.n_frames):
        im.seek(i)
        out.append(np.asarray(im.convert("RGB"), dtype=float))
    return out


@pytest.mark.parametrize(
    "name", ["pd-gravity", "visual-tracking-uncertain-depth", "panda-adaptive-jacobian"]
)
def test_a_run_animates_and_the_arm_moves(name, tmp_path):
    res = run_scenario(name, t_final=1.0)
    out = res.animate(tmp_path, max_frames=6)
    frames = _frames(out["gif"])
    assert len(frames) == 6 and out["gif"].parent == tmp_path
    assert frames[0].std() > 10  # a picture, not a blank
    for a, b in zip(frames[:-1], frames[1:], strict=True):  # each frame new (the time label)
        assert np.abs(a - b).max() > 0
    assert np.abs(frames[0] - frames[-1]).mean() > 0.1  # and the arm moved
    assert not list(tmp_path.glob(".*tmp*"))  # written atomically


def test_the_cli_animates_a_saved_run(tmp_path, capsys):
    assert main(["run", "pd-gravity", "--out", str(tmp_path), "--no-plots", "--t-final", "1"]) in (0, 1)
    assert main(["animate", str(tmp_path / "pd-gravity"), "--max-frames", "4"]) == 0
    assert len(_frames(tmp_path / "pd-gravity" / "animation.gif")) == 4
    assert main(["animate", str(tmp_path / "nothing-here")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("manipctl: error: directory:") and "has no trajectory.npz" in err[-1]


def test_a_run_draws_its_own_plant_and_a_loaded_one_needs_it(tmp_path):
    """Drawing takes a robot, never a scenario: a run carries the plant it was
    simulated with; a run loaded from disk does not (robot= or mc.robot_of)."""
    arm = mc.TwoLinkArm()
    res = mc.simulate(arm, mc.PDGravity(arm, 10, 5), mc.Reference.setpoint([1.0, 0.5]),
                      q0=[0.0, 0.0], t_final=0.5)  # fmt: skip
    assert res.plant is arm
    assert len(_frames(res.animate(tmp_path / "a", max_frames=3)["gif"])) == 3
    loaded = mc.SimResult.load(res.save(tmp_path / "run"))
    assert loaded.plant is None
    with pytest.raises(InputError, match=r"^robot: this run carries no plant"):
        loaded.animate(tmp_path)
    with pytest.raises(InputError, match=r"^robot: this run names no scenario"):
        mc.robot_of(loaded)
    assert len(_frames(loaded.animate(tmp_path, robot=arm, max_frames=3)["gif"])) == 3
    with pytest.raises(InputError, match=r"^max_frames:"):
        res.animate(tmp_path, robot=arm, max_frames=1)
