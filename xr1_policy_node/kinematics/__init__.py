"""Kinematics for xr1: robot description, action codec, Pinocchio IK, ruckig smoothing, safety.

No ROS here: plain numpy / Pinocchio / ruckig, unit-tested without a ROS graph.
"""

from .description import (
    ArmSpec,
    ControlSpec,
    DescriptionError,
    IKSpec,
    JointLimits,
    RobotDescription,
    SafetySpec,
)
from .layout import ActionLayout, LayoutEntry, LayoutError, StateEntry, StateLayout

__all__ = [
    "ActionLayout",
    "ArmSpec",
    "ControlSpec",
    "DescriptionError",
    "IKSpec",
    "JointLimits",
    "LayoutEntry",
    "LayoutError",
    "RobotDescription",
    "SafetySpec",
    "StateEntry",
    "StateLayout",
]
