"""Xiaomi-Robotics-1 policy: Qwen3-VL (transformers) + DiT action expert + Choice Policy head.

The runtime needs only `Observation`, `Policy`, `PolicyOutput` and the error types.
"""

from .checkpoint import CheckpointError, init_checkpoint, load_checkpoint, save_checkpoint
from .config import DEFAULT_ACTION_LAYOUT, ConfigError, LayoutEntry, XR1Config
from .modeling import XR1Model
from .norm import NormStats
from .observation import Observation
from .policy import NonFiniteActionError, Policy, PolicyOutput
from .presets import PRESETS, get_preset

__all__ = [
    "DEFAULT_ACTION_LAYOUT",
    "PRESETS",
    "CheckpointError",
    "ConfigError",
    "LayoutEntry",
    "NonFiniteActionError",
    "NormStats",
    "Observation",
    "Policy",
    "PolicyOutput",
    "XR1Config",
    "XR1Model",
    "get_preset",
    "init_checkpoint",
    "load_checkpoint",
    "save_checkpoint",
]
