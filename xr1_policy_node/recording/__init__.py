"""Episode recording as rosbag2 MCAP directories, inspection of (truncated) recordings, plots.

The bag format itself (writer, reader, schemas) is the message layer's, `xr1_msgs_py.bag`.

No rclpy at import time: `EpisodeRecorder.write(msg)` imports `rclpy.serialization` in its
writer thread; `record_cli` is the only module that creates a ROS node.
"""

from xr1_msgs_py.bag import (
    BagWriter,
    InspectReport,
    RecordingError,
    inspect,
    iter_messages,
    qos_profile,
    recover,
)

from .recorder import EpisodeRecorder, RecorderStats

__all__ = [
    "BagWriter", "EpisodeRecorder", "InspectReport", "RecorderStats", "RecordingError",
    "inspect", "iter_messages", "qos_profile", "recover",
]
