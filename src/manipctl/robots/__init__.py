"""Robot models: the Robot contract and the chapter's two-link arm."""

from .base import KernelRobot, Robot
from .two_link import TwoLinkArm

__all__ = ["Robot", "KernelRobot", "TwoLinkArm"]
