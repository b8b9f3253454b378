"""manipctl: Lyapunov-based motion control of robot manipulators under uncertainty.

The public surface: robots, controllers, references, the simulator and scenarios.
"""

from . import _renamed  # noqa: F401  (the old module paths forward to the new ones, for one release)
from . import kernel_types as _kernel_types  # noqa: F401  (silences numba's notice first)
from .control import *  # noqa: F403  (every law: manipctl.control.__all__)
from .control import __all__ as _laws
from .control.saturation import Saturation
from .errors import InputError
from .references import Reference
from .robots import KernelRobot, Robot, TwoLinkArm
from .robots.urdf import UrdfRobot
from .simulate import simulate
from .simulate.results import SimResult
from .simulate.sensors import Sensor

#: imported only when first used (the scenario files and their pydantic models, MuJoCo,
#: the batch runner, the hardware loop): ``import manipctl`` stays well under a second
_LAZY = {
    "run_scenario": ".scenarios.runner",
    "load_scenario": ".scenarios",
    "robot_of": ".scenarios",
    "ScenarioError": ".scenarios",
    "MujocoPlant": ".simulate.mujoco_plant",
    "simulate_mujoco": ".simulate.mujoco_plant",
    "simulate_batch": ".simulate.batch",
    "StepController": ".simulate.realtime",
    "load_sweep_results": ".sweep",
    "identify": ".identification",
    "load_identified": ".identification",
    "identify_payload": ".identification",
    "load_payload": ".identification",
    "design_excitation": ".identification",
    "Recording": ".identification",
    "compare": ".scenarios.comparison",
    "PoseReference": ".references.pose",
    "PoseSetpoint": ".references.pose",
    "PoseMove": ".references.pose",
    "PoseLissajous": ".references.pose",
    "TimedPoses": ".references.pose",
    "view": ".cli.view",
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
