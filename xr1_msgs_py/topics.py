"""Default topic names of the stack (../shared/INTERFACES.md). Every one can be remapped.

Everything that belongs to one robot is relative, so `-r __ns:=/robot1` (or launch
`namespace=`) moves it: in the root namespace `camera/ego/image_raw` is
`/camera/ego/image_raw`, the name users and other nodes rely on. `/diagnostics` and `/clock`
stay global, as ROS convention has them (remap `/clock` per simulator when several run).
"""

from __future__ import annotations

from dataclasses import dataclass


def camera_info_topic(image_topic: str) -> str:
    """`camera/ego/image_raw` -> `camera/ego/camera_info` (image_transport's convention)."""
    head, _, _ = image_topic.rpartition("/")
    return f"{head}/camera_info" if head else "camera_info"


@dataclass(frozen=True)
class Camera:
    """One camera of the robot, under every name it goes by."""

    key: str  # the view's key: Observation.images, the model config's cameras, prompt order
    mjcf: str  # the MJCF camera (robot.xml) the sim renders it from
    topic: str  # the image topic (relative; its camera_info beside it)
    frame_id: str  # the image's header.frame_id (the optical frame in the URDF / TF)

    @property
    def info_topic(self) -> str:
        return camera_info_topic(self.topic)


# The one camera table: everything that names a camera reads it (kinematics.names.CAMERAS,
# the model config's cameras, the sim bridge's topics and frame ids, the node's subscriptions,
# the demonstration format). robot.yaml's `cameras:` holds the same (a test checks it).
CAMERA_TABLE: tuple[Camera, ...] = (
    Camera("ego", "ego_camera", "camera/ego/image_raw", "ego_camera_optical_frame"),
    Camera("left_wrist", "left_wrist_camera", "camera/left_wrist/image_raw",
           "left_wrist_camera_optical_frame"),
    Camera("right_wrist", "right_wrist_camera", "camera/right_wrist/image_raw",
           "right_wrist_camera_optical_frame"),
)
# Observation image keys (xr1_policy_node.model.Observation) -> camera topics.
CAMERAS: dict[str, str] = {c.key: c.topic for c in CAMERA_TABLE}
CAMERA_EGO = CAMERAS["ego"]
CAMERA_LEFT_WRIST = CAMERAS["left_wrist"]
CAMERA_RIGHT_WRIST = CAMERAS["right_wrist"]
JOINT_STATES = "joint_states"
INSTRUCTION = "instruction"
ESTOP = "xr1/estop"
JOINT_TRAJECTORY = "joint_trajectory_controller/joint_trajectory"
CMD_VEL = "cmd_vel"
ACTION_CHUNK = "xr1/action_chunk"
STATUS = "xr1/status"
# What the node plans and did, for RViz / Foxglove (xr1_msgs_py/plan.py): per arm the planned
# EE path of each chunk it starts, the plan as markers, the EE path of the last seconds.
PLAN_PATHS: dict[str, str] = {"left": "xr1/plan/left", "right": "xr1/plan/right"}
PLAN_MARKERS = "xr1/plan/markers"
EXECUTED_PATHS: dict[str, str] = {"left": "xr1/executed/left", "right": "xr1/executed/right"}
DIAGNOSTICS = "/diagnostics"  # global
CLOCK = "/clock"  # global
# The robot's model, TF, odometry and camera info: what a robot runs beside its drivers
# (robot_state_publisher, the base controller, camera drivers); the sim bridge stands in.
ROBOT_DESCRIPTION = "robot_description"
TF = "/tf"  # global, as tf2 has it (frame_prefix tells robots apart)
TF_STATIC = "/tf_static"
ODOM = "odom"
# The sim bridge's own topics (sim_bridge/README.md), relative like the robot's. Not in TYPES:
# the README's topic table lists the stack's interface; sim_bridge/README.md documents these.
SIM_RESET = "sim/reset"  # std_msgs/String in: "" or JSON {"seed": int, "target": ...}
SIM_TASK = "sim/task"  # std_msgs/String, latched: the episode as JSON
SIM_SUCCESS = "sim/success"  # std_msgs/Bool, latched: the success detector's verdict
SIM_MILESTONES = "sim/milestones"  # std_msgs/String, latched: milestone JSON
SIM_STATS = "sim/stats"  # std_msgs/String, 1 Hz: counters and real-time factor

CAMERA_INFOS: dict[str, str] = {c.key: c.info_topic for c in CAMERA_TABLE}

# topic -> message type, as `pkg/msg/Type` (what `topic pub/echo` accept).
TYPES: dict[str, str] = {
    CAMERA_EGO: "sensor_msgs/msg/Image",
    CAMERA_LEFT_WRIST: "sensor_msgs/msg/Image",
    CAMERA_RIGHT_WRIST: "sensor_msgs/msg/Image",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    INSTRUCTION: "std_msgs/msg/String",
    ESTOP: "std_msgs/msg/Bool",
    JOINT_TRAJECTORY: "trajectory_msgs/msg/JointTrajectory",
    CMD_VEL: "geometry_msgs/msg/Twist",
    ACTION_CHUNK: "xr1_msgs/msg/ActionChunk",
    STATUS: "xr1_msgs/msg/PolicyStatus",
    **{t: "nav_msgs/msg/Path" for t in PLAN_PATHS.values()},
    PLAN_MARKERS: "visualization_msgs/msg/MarkerArray",
    **{t: "nav_msgs/msg/Path" for t in EXECUTED_PATHS.values()},
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    CLOCK: "rosgraph_msgs/msg/Clock",
    ROBOT_DESCRIPTION: "std_msgs/msg/String",
    TF: "tf2_msgs/msg/TFMessage",
    TF_STATIC: "tf2_msgs/msg/TFMessage",
    ODOM: "nav_msgs/msg/Odometry",
    **{t: "sensor_msgs/msg/CameraInfo" for t in CAMERA_INFOS.values()},
}
