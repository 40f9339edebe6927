"""xr1's Python message layer: numpy <-> ROS messages, QoS, topic names, typed params.

Names are imported lazily so that `import xr1_msgs_py` costs nothing and pulls in rclpy
(QoS) or xr1_msgs (chunks, status) only when those names are used:

    from xr1_msgs_py import image_to_numpy, numpy_to_image, SENSOR_QOS, load_params
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS: dict[str, str] = {
    "MessageError": "errors",
    "stamp_to_sec": "stamps", "sec_to_stamp": "stamps",
    "stamp_to_ns": "stamps", "ns_to_stamp": "stamps",
    "image_to_numpy": "image", "numpy_to_image": "image", "ENCODINGS": "image",
    "JointArrays": "joint_state", "joint_state_to_numpy": "joint_state",
    "numpy_to_joint_state": "joint_state",
    "ActionChunkData": "chunk", "chunk_to_msg": "chunk", "msg_to_chunk": "chunk",
    "ChunkFields": "chunk_fields", "chunk_fields_to_msg": "chunk", "msg_to_chunk_fields": "chunk",
    "MODE_NAMES": "status", "mode_name": "status", "mode_value": "status", "set_mode": "status",
    "status_msg": "status", "diagnostics_msg": "diagnostics",
    "trajectory_msg": "command", "twist_msg": "command",
    "SENSOR_QOS": "qos", "COMMAND_QOS": "qos", "INSTRUCTION_QOS": "qos", "ESTOP_QOS": "qos",
    "CHUNK_QOS": "qos", "STATUS_QOS": "qos", "DIAGNOSTICS_QOS": "qos", "CLOCK_QOS": "qos",
    "LATCHED_QOS": "qos",
    "QOS_BY_TOPIC": "qos",
    "ParamsError": "params", "load_params": "params", "declare_params": "params",
    "topics": "topics",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'xr1_msgs_py' has no attribute {name!r}")
    mod = importlib.import_module(f"xr1_msgs_py.{module}")
    return mod if name == module else getattr(mod, name)
