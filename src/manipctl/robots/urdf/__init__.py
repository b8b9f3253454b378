"""Any serial (or tree) arm from a URDF, on Pinocchio (the ``urdf`` extra).

Pinocchio reads the URDF (merging fixed joints into their parents, as it must: the
case of Robotics Toolbox issue #636); manipctl then packs the joint placements,
axes, inertias and damping into the flat parameter vector of
:mod:`manipctl.robots.chain`, whose compiled kernels implement the whole Robot
contract. Pinocchio is used to load and to check, never in the simulation loop.

Parameters (``dynamic_params``): per body, Pinocchio's standard 10 (m, m c (3),
I about the joint origin xx, xy, yy, xz, yz, zz, in the joint frame), then one
viscous coefficient per joint. ``kinematic_params``: the translations of every
joint placement (in its parent's frame) and of the tip (in the tip joint's
frame), 3 (n + 1); the tip position is linear in them. ``gravity_params``: m and
m c of every body, 4 n.

Supported joints: revolute (any axis) and continuous (taken as an unbounded
revolute angle). Prismatic, floating and other joints are refused by name; lock
them first (``lock=[...]``), as :meth:`UrdfRobot.from_example` does for the Panda's
fingers.
"""

from __future__ import annotations

from .examples import EXAMPLES, FR3_ARMATURE, example_path, example_robot_data_dir
from .parameters import PAYLOAD_MASS, PAYLOAD_REACH, BaseParameters
from .parse import UrdfError
from .robot import UrdfRobot

__all__ = ["UrdfRobot", "UrdfError", "BaseParameters", "EXAMPLES", "FR3_ARMATURE", "example_path",
           "example_robot_data_dir", "PAYLOAD_MASS", "PAYLOAD_REACH"]
