"""Kinematics for xr1: robot description, action codec, Pinocchio IK, ruckig smoothing, safety.

No ROS here: plain numpy / Pinocchio / ruckig, unit-tested without a ROS graph.

Names are imported lazily, so that `import xr1_policy_node.kinematics.names` (what the sim
bridge needs) loads neither Pinocchio nor ruckig; `from xr1_policy_node.kinematics import
ChunkSolver` loads what ChunkSolver needs, when it is asked for.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS: dict[str, str] = {
    "ChunkSolver": "chunk_solver", "JointChunk": "chunk_solver",
    "ActionCodec": "codec", "ActionShapeError": "codec", "ChunkTargets": "codec",
    "ArmSpec": "description", "ControlSpec": "description", "DescriptionError": "description",
    "IKSpec": "description", "JointLimits": "description", "RobotDescription": "description",
    "SafetySpec": "description",
    "ArmIK": "ik", "IKResult": "ik",
    "JointStateError": "joint_state", "joint_vector": "joint_state",
    "joint_vector_from": "joint_state",
    "ActionLayout": "layout", "LayoutEntry": "layout", "LayoutError": "layout",
    "StateEntry": "layout", "StateLayout": "layout",
    "RobotModel": "robot_model",
    "RotationError": "rotations",
    "ClampCounter": "safety", "EETargetLimiter": "safety", "GuardOutput": "safety",
    "SafetyError": "safety", "SafetyGuard": "safety",
    "BaseSmoother": "smoother", "Smoother": "smoother", "SmootherError": "smoother",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)
