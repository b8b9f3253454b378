"""Controllers: the laws of the chapter, one compiled kernel each."""

from .adaptive import AdaptiveGravity, DesiredRegressor, Projection, SlotineLi
from .base import Controller
from .joint_space import PID, PDDesiredGravity, PDGravity, PIDGravity, SaturatedPID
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
    "Projection",
]
