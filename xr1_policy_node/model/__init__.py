"""Xiaomi-Robotics-1 policy: Qwen3-VL (transformers) + DiT action expert + Choice Policy head.

The runtime needs only `Observation`, `Policy`, `PolicyOutput` and the error types.

Each name is imported from its module on first use (PEP 562), so that `Observation` or
`XR1Config` cost no torch import: a worker serving a scripted policy starts in a second or
two instead of the ten that torch and transformers take on a 2-core machine.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

_MODULE_OF = {
    "CheckpointError": "checkpoint_config", "init_checkpoint": "checkpoint",
    "load_checkpoint": "checkpoint", "save_checkpoint": "checkpoint",
    "DEFAULT_ACTION_LAYOUT": "config", "ConfigError": "config", "LayoutEntry": "config",
    "XR1Config": "config",
    "XR1Model": "modeling",
    "NormStats": "norm",
    "Observation": "observation",
    "NonFiniteActionError": "policy", "Policy": "policy", "PolicyOutput": "policy",
    "PRESETS": "presets", "get_preset": "presets",
}
__all__ = [  # the names of _MODULE_OF (a test checks)
    "CheckpointError",
    "ConfigError",
    "DEFAULT_ACTION_LAYOUT",
    "LayoutEntry",
    "NonFiniteActionError",
    "NormStats",
    "Observation",
    "PRESETS",
    "Policy",
    "PolicyOutput",
    "XR1Config",
    "XR1Model",
    "get_preset",
    "init_checkpoint",
    "load_checkpoint",
    "save_checkpoint",
]

if TYPE_CHECKING:
    from .checkpoint import init_checkpoint, load_checkpoint, save_checkpoint
    from .checkpoint_config import CheckpointError
    from .config import DEFAULT_ACTION_LAYOUT, ConfigError, LayoutEntry, XR1Config
    from .modeling import XR1Model
    from .norm import NormStats
    from .observation import Observation
    from .policy import NonFiniteActionError, Policy, PolicyOutput
    from .presets import PRESETS, get_preset


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
