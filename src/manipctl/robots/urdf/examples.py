"""The example robots: the URDFs of example-robot-data's wheel (Panda, UR5) and the FR3
shipped with manipctl, where each lies, and what their URDFs do not state."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from .parse import UrdfError

#: example robots: (URDF path, tip frame, joints to lock); a relative path is under
#: example-robot-data's robots/ folder, "manipctl:" names a URDF shipped with manipctl
EXAMPLES = {
    "panda": (
        "panda_description/urdf/panda.urdf",
        "panda_hand_tcp",
        ("panda_finger_joint1", "panda_finger_joint2"),
    ),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0", ()),
    # the Franka Research 3 (franka-sim and a real FR3 are FR3s, not Pandas): the arm
    # without its hand, link8 the flange, and the URDF's joint friction
    "fr3": ("manipctl:fr3.urdf", "link8", ()),
}


#: the FR3's reflected rotor inertias (kg m^2), which its URDF does not state: MuJoCo
#: Menagerie's franka_fr3 model (Apache-2.0), 0.195 on joints 1-4 and 0.074 on 5-7.
#: Without them the wrist's M77 is 2e-4 kg m^2 and a 1 kHz loop cannot hold it.
FR3_ARMATURE = (0.195, 0.195, 0.195, 0.195, 0.074, 0.074, 0.074)


def example_path(rel: str) -> Path:
    """Where an :data:`EXAMPLES` entry's URDF lies on this machine."""
    if rel.startswith("manipctl:"):
        return Path(str(resources.files("manipctl.robots") / "data" / rel.split(":", 1)[1]))
    return example_robot_data_dir() / rel


def example_robot_data_dir() -> Path:
    """The robots/ folder that example-robot-data installs (no download)."""
    import sys
    import sysconfig

    candidates = [Path(sysconfig.get_paths()["purelib"]), *map(Path, sys.path)]
    for base in candidates:
        d = base / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if d.is_dir():
            return d
    raise UrdfError("urdf: example-robot-data is not installed (pip install manipctl[urdf])")

