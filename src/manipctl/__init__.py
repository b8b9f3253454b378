"""manipctl: Lyapunov-based motion control of robot manipulators under uncertainty.

The public surface: robots, controllers, references, the simulator and scenarios.
"""

from . import kernel_types as _kernel_types  # noqa: F401  (silences numba's notice first)
from .control import *  # noqa: F403  (every law: manipctl.control.__all__)
from .control import __all__ as _laws
from .control.saturation import Saturation
from .errors import InputError
from .references import Reference
from .results import SimResult
from .robots import KernelRobot, Robot, TwoLinkArm
from .robots.urdf import UrdfRobot
from .sensors import Sensor
from .simulate import simulate

#: imported only when first used (the scenario files and their pydantic models, MuJoCo,
#: the batch runner, the hardware loop): ``import manipctl`` stays well under a second
_LAZY = {
    "run_scenario": ".runner",
    "load_scenario": ".scenarios",
    "robot_of": ".scenarios",
    "ScenarioError": ".scenarios",
    "MujocoPlant": ".mujoco_plant",
    "simulate_mujoco": ".mujoco_plant",
    "simulate_batch": ".batch",
    "StepController": ".realtime",
    "load_sweep_results": ".sweep",
    "identify": ".identification",
    "load_identified": ".identification",
    "identify_payload": ".identification",
    "load_payload": ".identification",
    "design_excitation": ".identification",
    "Recording": ".identification",
    "compare": ".comparison",
    "PoseReference": ".pose_references",
    "PoseSetpoint": ".pose_references",
    "PoseMove": ".pose_references",
    "PoseLissajous": ".pose_references",
    "TimedPoses": ".pose_references",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module 'manipctl' has no attribute {name!r}")


__version__ = "0.1.0"

__all__ = [
    "Robot",
    "KernelRobot",
    "TwoLinkArm",
    "UrdfRobot",
    *_LAZY,
    *_laws,
    "Saturation",
    "Sensor",
    "Reference",
    "SimResult",
    "simulate",
    "InputError",
]
