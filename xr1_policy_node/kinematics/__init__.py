"""Kinematics for xr1: robot description, action codec, Pinocchio IK, ruckig smoothing, safety.

No ROS here: plain numpy / Pinocchio / ruckig, unit-tested without a ROS graph.
"""

from .chunk_solver import ChunkSolver, JointChunk
from .codec import ActionCodec, ActionShapeError, ChunkTargets
from .description import (
    ArmSpec,
    ControlSpec,
    DescriptionError,
    IKSpec,
    JointLimits,
    RobotDescription,
    SafetySpec,
)
from .ik import ArmIK, IKResult
from .joint_state import JointStateError, joint_vector, joint_vector_from
from .layout import ActionLayout, LayoutEntry, LayoutError, StateEntry, StateLayout
from .robot_model import RobotModel
from .rotations import RotationError
from .safety import ClampCounter, EETargetLimiter, GuardOutput, SafetyError, SafetyGuard
from .smoother import BaseSmoother, Smoother, SmootherError

__all__ = [
    "ActionCodec",
    "ActionLayout",
    "ActionShapeError",
    "ArmIK",
    "BaseSmoother",
    "ChunkSolver",
    "ChunkTargets",
    "ClampCounter",
    "EETargetLimiter",
    "GuardOutput",
    "IKResult",
    "JointChunk",
    "JointStateError",
    "RobotModel",
    "RotationError",
    "SafetyError",
    "SafetyGuard",
    "Smoother",
    "SmootherError",
    "joint_vector",
    "joint_vector_from",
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
