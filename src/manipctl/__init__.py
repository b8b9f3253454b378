"""manipctl: Lyapunov-based motion control of robot manipulators under uncertainty.

The public surface: robots, controllers, references, the simulator and scenarios.
"""

from . import kernel_types as _kernel_types  # noqa: F401  (silences numba's notice first)
from .control import (
    PID,
    AdaptiveGravity,
    AdaptiveJacobian,
    ApproxJacobianInverse,
    ApproxJacobianJointDamping,
    ApproxJacobianPD,
    ApproxJacobianTranspose,
    Controller,
    DesiredRegressor,
    JacobianKernel,
    PDDesiredGravity,
    PDGravity,
    PIDGravity,
    Projection,
    SaturatedPID,
    SlotineLi,
    TaskPDGravity,
)
from .control.saturation import Saturation
from .errors import InputError
from .references import Reference
from .results import SimResult
from .robots import KernelRobot, Robot, TwoLinkArm
from .robots.urdf import UrdfRobot
from .runner import run_scenario
from .scenarios import ScenarioError, load_scenario
from .sensors import Sensor
from .simulate import simulate


def __getattr__(name):  # MuJoCo is imported only when asked for
    if name in ("MujocoPlant", "simulate_mujoco"):
        from . import mujoco_plant

        return getattr(mujoco_plant, name)
    if name == "simulate_batch":
        from .batch import simulate_batch

        return simulate_batch
    if name == "StepController":
        from .realtime import StepController

        return StepController
    raise AttributeError(f"module 'manipctl' has no attribute {name!r}")


__version__ = "0.1.0"

__all__ = [
    "Robot",
    "KernelRobot",
    "TwoLinkArm",
    "UrdfRobot",
    "MujocoPlant",
    "simulate_mujoco",
    "simulate_batch",
    "StepController",
    "Controller",
    "PDGravity",
    "PDDesiredGravity",
    "PID",
    "SaturatedPID",
    "PIDGravity",
    "TaskPDGravity",
    "AdaptiveGravity",
    "SlotineLi",
    "DesiredRegressor",
    "Projection",
    "ApproxJacobianPD",
    "ApproxJacobianInverse",
    "ApproxJacobianJointDamping",
    "ApproxJacobianTranspose",
    "JacobianKernel",
    "AdaptiveJacobian",
    "Saturation",
    "Sensor",
    "Reference",
    "SimResult",
    "simulate",
    "run_scenario",
    "load_scenario",
    "ScenarioError",
    "InputError",
]
