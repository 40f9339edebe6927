"""Episode recording as rosbag2 MCAP directories, inspection of (truncated) recordings, plots.

No rclpy at import time: `EpisodeRecorder.write(msg)` imports `rclpy.serialization` in its
writer thread; `record_cli` is the only module that creates a ROS node.
"""

from .bag_writer import BagWriter, RecordingError, qos_profile
from .reader import InspectReport, inspect, iter_messages, recover
from .recorder import EpisodeRecorder, RecorderStats

__all__ = [
    "BagWriter", "EpisodeRecorder", "InspectReport", "RecorderStats", "RecordingError",
    "inspect", "iter_messages", "qos_profile", "recover",
]
