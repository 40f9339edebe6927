"""QoS profiles of the stack, one per kind of traffic (see ../shared/INTERFACES.md).

Readers of sensor data are best effort so they match any writer (a best-effort reader
matches reliable and best-effort writers; a reliable reader matches only reliable ones).
Everything a user or controller must not miss is reliable and volatile: a volatile writer
such as `ros2 topic pub` would not match a transient-local reader.
"""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from xr1_msgs_py import topics
from xr1_msgs_py.transport import configure_fastdds

# Before any rclpy.init() of this process: a shared-memory segment that fits images.
configure_fastdds()


def _profile(reliability: ReliabilityPolicy, depth: int) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=reliability,
        durability=DurabilityPolicy.VOLATILE,
    )


# Cameras and joint states: newest sample matters, a lost one is replaced 1/30 s later
# (same as rclpy's qos_profile_sensor_data: best effort, keep last 5).
SENSOR_QOS = _profile(ReliabilityPolicy.BEST_EFFORT, 5)
# Trajectory and base velocity commands to the controllers.
COMMAND_QOS = _profile(ReliabilityPolicy.RELIABLE, 10)
# /instruction: the rclpy / ros2 topic pub default (reliable, volatile, keep last 10).
INSTRUCTION_QOS = _profile(ReliabilityPolicy.RELIABLE, 10)
# /xr1/estop: reliable; a stop must not be dropped.
ESTOP_QOS = _profile(ReliabilityPolicy.RELIABLE, 10)
# /xr1/action_chunk: reliable, a missing chunk would be a gap in the action stream.
CHUNK_QOS = _profile(ReliabilityPolicy.RELIABLE, 10)
# /xr1/status and /diagnostics.
STATUS_QOS = _profile(ReliabilityPolicy.RELIABLE, 10)
DIAGNOSTICS_QOS = _profile(ReliabilityPolicy.RELIABLE, 10)
# Plans and executed paths (RViz's Path / MarkerArray displays subscribe reliable by default).
PLAN_QOS = _profile(ReliabilityPolicy.RELIABLE, 10)
# /clock: as rclpy's TimeSource subscribes it (best effort, keep last 1).
CLOCK_QOS = _profile(ReliabilityPolicy.BEST_EFFORT, 1)

# Default QoS of each topic of the stack.
# Latched (reliable, transient local, keep last 1): robot_state_publisher's QoS for
# robot_description, tf2's for /tf_static, and the sim bridge's /sim/task, /sim/success,
# /sim/milestones: late joiners (RViz, a recorder, an evaluator) still get the last message.
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)  # tf2_ros' default
ROBOT_STATE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)  # odom, camera_info

QOS_BY_TOPIC: dict[str, QoSProfile] = {
    topics.CAMERA_EGO: SENSOR_QOS,
    topics.CAMERA_LEFT_WRIST: SENSOR_QOS,
    topics.CAMERA_RIGHT_WRIST: SENSOR_QOS,
    topics.JOINT_STATES: SENSOR_QOS,
    topics.INSTRUCTION: INSTRUCTION_QOS,
    topics.ESTOP: ESTOP_QOS,
    topics.JOINT_TRAJECTORY: COMMAND_QOS,
    topics.CMD_VEL: COMMAND_QOS,
    topics.ACTION_CHUNK: CHUNK_QOS,
    topics.STATUS: STATUS_QOS,
    **{t: PLAN_QOS for t in topics.PLAN_PATHS.values()},
    topics.PLAN_MARKERS: PLAN_QOS,
    **{t: PLAN_QOS for t in topics.EXECUTED_PATHS.values()},
    topics.DIAGNOSTICS: DIAGNOSTICS_QOS,
    topics.CLOCK: CLOCK_QOS,
    topics.ROBOT_DESCRIPTION: LATCHED_QOS,
    topics.TF: TF_QOS,
    topics.TF_STATIC: LATCHED_QOS,
    topics.ODOM: ROBOT_STATE_QOS,
    **{t: ROBOT_STATE_QOS for t in topics.CAMERA_INFOS.values()},
}
