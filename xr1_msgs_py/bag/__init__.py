"""Messages on disk: rosbag2 MCAP directories that stay readable when the writer dies, their
inspection and recovery (truncated ones included), and the `ros2msg` schemas they embed.

Plain Python over the `mcap` package, no rclpy: `bag play` reads with it, and
`xr1_policy_node.recording` (the episode recorder, the `record` CLI, plots) writes with it.
"""

from .reader import InspectReport, inspect, iter_messages, recover
from .writer import BagWriter, RecordingError, qos_profile

__all__ = [
    "BagWriter", "InspectReport", "RecordingError", "inspect", "iter_messages", "qos_profile",
    "recover",
]
