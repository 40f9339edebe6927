"""Default topic names of the stack (../shared/INTERFACES.md). Every one can be remapped."""

CAMERA_EGO = "/camera/ego/image_raw"
CAMERA_LEFT_WRIST = "/camera/left_wrist/image_raw"
CAMERA_RIGHT_WRIST = "/camera/right_wrist/image_raw"
# Observation image keys (xr1_policy_node.model.Observation) -> camera topics.
CAMERAS: dict[str, str] = {
    "ego": CAMERA_EGO,
    "left_wrist": CAMERA_LEFT_WRIST,
    "right_wrist": CAMERA_RIGHT_WRIST,
}
JOINT_STATES = "/joint_states"
INSTRUCTION = "/instruction"
ESTOP = "/xr1/estop"
JOINT_TRAJECTORY = "/joint_trajectory_controller/joint_trajectory"
CMD_VEL = "/cmd_vel"
ACTION_CHUNK = "/xr1/action_chunk"
STATUS = "/xr1/status"
DIAGNOSTICS = "/diagnostics"
CLOCK = "/clock"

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
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    CLOCK: "rosgraph_msgs/msg/Clock",
}
