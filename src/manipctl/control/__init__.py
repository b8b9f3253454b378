"""Controllers: the laws of the chapter, one compiled kernel each."""

from .adaptive import AdaptiveGravity, DesiredRegressor, Projection, SlotineLi
from .adaptive_jacobian import AdaptiveJacobian
from .adaptive_pose import AdaptivePose
from .approx_jacobian import (
    ApproxJacobian,
    ApproxJacobianInverse,
    ApproxJacobianJointDamping,
    ApproxJacobianPD,
    ApproxJacobianTranspose,
    JacobianKernel,
)
from .base import Controller
from .composite import CompositeAdaptive
from .force import Admittance, ForceImpedance
from .joint_space import PID, PDDesiredGravity, PDGravity, PIDGravity, SaturatedPID
from .pose import CartesianImpedance, OperationalSpace
from .python_law import PythonController, python_law
from .task_space import TaskPDGravity

__all__ = [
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
    "CompositeAdaptive",
    "Projection",
    "ApproxJacobian",
    "ApproxJacobianPD",
    "ApproxJacobianInverse",
    "ApproxJacobianJointDamping",
    "ApproxJacobianTranspose",
    "JacobianKernel",
    "AdaptiveJacobian",
    "CartesianImpedance",
    "OperationalSpace",
    "ForceImpedance",
    "Admittance",
    "AdaptivePose",
    "PythonController",
    "python_law",
]
