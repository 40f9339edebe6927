"""Names of joints, sites, cameras and actuators of the xr1_bimanual robot, and of the
pick-and-place scene's cubes (one place).

These are the contract of docs/ARCHITECTURE.md; robot.xml and robot.yaml use exactly these.
Plain constants, no heavy import: the sim bridge takes its names from here too, and
importing this module loads neither Pinocchio nor ruckig (kinematics/__init__.py is lazy).
"""

from pathlib import Path

from xr1_msgs_py.topics import CAMERA_TABLE

ARMS: tuple[str, ...] = ("left", "right")

BASE_JOINTS: tuple[str, ...] = ("base_x", "base_y", "base_yaw")
TORSO_LIFT = "torso_lift"
WAIST_YAW = "waist_yaw"
HEAD_JOINTS: tuple[str, ...] = ("head_pan", "head_tilt")


def arm_joints(arm: str) -> tuple[str, ...]:
    """The 7 arm joints of `arm` ("left" or "right"), shoulder to wrist."""
    return tuple(f"{arm}_arm_joint{i}" for i in range(1, 8))


def gripper_joint(arm: str) -> str:
    """The commanded gripper joint: slide, value = finger opening in m."""
    return f"{arm}_gripper"


def mimic_joint(arm: str) -> str:
    """The second finger's MuJoCo joint (follows at half the opening, not commanded)."""
    return f"{arm}_gripper_mimic"


# The /joint_states order (robot.yaml: joint_order).
JOINT_ORDER: tuple[str, ...] = (
    *BASE_JOINTS,
    TORSO_LIFT,
    WAIST_YAW,
    *HEAD_JOINTS,
    *arm_joints("left"),
    gripper_joint("left"),
    *arm_joints("right"),
    gripper_joint("right"),
)
MIMIC_JOINTS: tuple[str, ...] = tuple(mimic_joint(a) for a in ARMS)

# One actuator per joint in JOINT_ORDER, named like the joint; the base ones are velocity.
ACTUATORS: tuple[str, ...] = JOINT_ORDER
VELOCITY_ACTUATORS: tuple[str, ...] = BASE_JOINTS

# Sites: EE sites in the unified (UMI) EE frame, and the base origin.
EE_SITES: dict[str, str] = {a: f"{a}_ee" for a in ARMS}
BASE_SITE = "base_link"

# Cameras (MJCF names) and the frame_ids of their images, keyed like Observation.images: views
# of the one camera table (xr1_msgs_py.topics.CAMERA_TABLE, with the topics).
CAMERAS: dict[str, str] = {c.key: c.mjcf for c in CAMERA_TABLE}
CAMERA_FRAME_IDS: dict[str, str] = {c.key: c.frame_id for c in CAMERA_TABLE}

# The cubes of the pick-and-place scene (sim_bridge/assets/pick_place.xml: bodies `<colour>_cube`):
# the sim's task names one as the target, and demonstration bags are named by it.
CUBE_COLORS: tuple[str, ...] = ("red", "green")

ROBOT_DIR = Path(__file__).resolve().parents[2] / "config" / "robots" / "xr1_bimanual"
ROBOT_YAML = ROBOT_DIR / "robot.yaml"
ROBOT_XML = ROBOT_DIR / "robot.xml"
SCENE_XML = ROBOT_DIR / "scene.xml"
