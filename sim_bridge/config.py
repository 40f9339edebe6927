"""Typed configuration of the sim bridge (`config/sim.yaml`, ROS 2 params format).

Every field says what it means and its unit. Flat scalar fields only, so each one maps onto a
typed ROS parameter one to one.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from sim_bridge.phrasings import PHRASINGS
from xr1_msgs_py import topics

NODE_NAME = "sim_bridge"
TASKS = ("pick_place", "handover")
REPO_ROOT = Path(__file__).resolve().parent.parent
PACKAGE_DIR = Path(__file__).resolve().parent


@dataclass(frozen=True)
class SimConfig:
    # --- files (relative paths resolve against the repository root) ---
    scene_file: str = "sim_bridge/assets/pick_place.xml"  # MJCF scene that includes robot.xml
    robot_yaml: str = "config/robots/xr1_bimanual/robot.yaml"  # joint order, limits, layout

    # --- time ---
    physics_timestep: float = 0.002  # s, MuJoCo integrator step
    speed: float = 1.0  # sim seconds per wall second; 0 = as fast as possible
    control_rate_hz: float = 100.0  # command application and /clock publication rate
    joint_state_rate_hz: float = 100.0  # /joint_states rate (sim time)
    seed: int = 0  # base seed; episode k uses the stream (seed, k)

    # --- cameras ---
    cameras_enabled: bool = True
    camera_rate_hz: float = 15.0  # per camera, sim time
    camera_width: int = 224
    camera_height: int = 224
    # offscreen multisampling (anti-aliasing) samples; 4 is MuJoCo's default and what the
    # shipped policies saw; 0 renders 2.5x cheaper in software GL (the node tests use it)
    camera_msaa_samples: int = 4

    # --- robot model, TF, odometry, camera info (sim_bridge/robot_state.py) ---
    robot_state_enabled: bool = True  # publish robot_description, /tf, /tf_static, odom and each camera_info
    # /tf and odom rate [Hz, sim time], each at a joint state's stamp (robot_state_publisher
    # caps its rate the same way): every joint state cost the physics loop 0.6 ms
    tf_rate_hz: float = 50.0
    # prepended to every frame id (TF, odom, images, camera info), like robot_state_publisher's
    frame_prefix: str = ""

    # --- commands and watchdog ---
    watchdog_timeout_ms: float = 500.0  # sim ms without a command -> hold / zero base velocity
    position_tolerance: float = 1e-6  # rad or m a commanded position may exceed a limit by

    # --- task: pick the named cube and place it in the bin ---
    # pick_place | handover (sim_bridge/task_handover.py: drive to the table, pick with the arm
    # on the cube's side, hand the cube to the other arm, place it in the bin on the other side)
    task: str = "pick_place"
    publish_instruction: bool = True  # also publish the instruction on /instruction at reset
    # instruction wording: canonical (one sentence) | train | heldout | all (sim_bridge/phrasings.py)
    phrasings: str = "canonical"
    episode_timeout_s: float = 60.0  # sim s an evaluator should allow; sent in /sim/task (0 = none)
    cube_x_min: float = 0.38  # m, world frame (robot base starts at the origin facing +x)
    cube_x_max: float = 0.5
    cube_y_min: float = -0.3
    cube_y_max: float = 0.3
    cube_yaw_range: float = 0.6  # rad, cube yaw drawn from [-range, range]
    cube_min_separation: float = 0.1  # m between the two cube centres
    bin_x: float = 0.6  # m, nominal bin centre
    bin_y: float = 0.0
    bin_jitter: float = 0.03  # m, bin centre drawn within +/- this of the nominal one
    bin_keep_out: float = 0.13  # m, cube centres stay this far from the bin centre in x or y
    rest_speed: float = 0.05  # m/s, the cube must move slower than this to count as placed
    lift_height: float = 0.05  # m above its start height for the `lifted` milestone
    reach_distance: float = 0.04  # m EE to cube centre for the `reached` milestone
    # handover: cube_y_min / max are the |y| range on the target's side (mirrored on the right),
    # and the bin sits at (bin_x, -side * |bin_y|), on the other side
    base_start_x_min: float = 0.0  # m, world x of the base at reset (0: at the table)
    base_start_x_max: float = 0.0
    base_start_y_range: float = 0.0  # m, base y drawn from [-range, range]
    base_start_yaw_range: float = 0.0  # rad, base heading drawn from [-range, range]
    arrive_distance: float = 0.12  # m footprint-to-table clearance for the `arrived` milestone
    arrive_yaw: float = 0.1  # rad |heading| (the table faces +x) for `arrived`
    # base safety: the base stops this far from the table's outline (sim_bridge/keep_out.py;
    # 0 = off). The docked base of pick_place is 0.07 m from the table.
    base_keep_out: float = 0.0
    base_keep_out_lookahead: float = 0.05  # s of the commanded twist checked ahead

    # --- topics (every one can be remapped here; cameras: xr1_msgs_py.topics.CAMERA_TABLE) ---
    joint_states_topic: str = "joint_states"
    trajectory_topic: str = "joint_trajectory_controller/joint_trajectory"
    cmd_vel_topic: str = "cmd_vel"
    cmd_vel_stamped: bool = False  # take geometry_msgs/TwistStamped (Jazzy's mobile base controllers)
    ego_camera_topic: str = topics.CAMERA_EGO
    left_wrist_camera_topic: str = topics.CAMERA_LEFT_WRIST
    right_wrist_camera_topic: str = topics.CAMERA_RIGHT_WRIST
    instruction_topic: str = "instruction"
    reset_topic: str = topics.SIM_RESET
    task_topic: str = topics.SIM_TASK
    success_topic: str = topics.SIM_SUCCESS
    milestones_topic: str = topics.SIM_MILESTONES
    stats_topic: str = topics.SIM_STATS
    action_chunk_topic: str = "xr1/action_chunk"
    robot_description_topic: str = "robot_description"
    odom_topic: str = "odom"
    base_safety_topic: str = "sim/base_safety"  # std_msgs/String, latched: keep-out stops

    # --- scripted expert (publishes ActionChunks from privileged state) ---
    expert_enabled: bool = False
    expert_replan_steps: int = 10  # publish a new chunk after this many chunk steps
    expert_chunk_dt: float = 1.0 / 30.0  # s between actions in a chunk

    def __post_init__(self) -> None:
        positive = ("physics_timestep", "control_rate_hz", "joint_state_rate_hz", "tf_rate_hz",
                    "camera_rate_hz", "watchdog_timeout_ms", "expert_chunk_dt")
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"sim config: {name} must be a positive finite number, got {value}")
        if not (math.isfinite(self.speed) and self.speed >= 0):
            raise ValueError(f"sim config: speed must be >= 0 (0 = as fast as possible), got {self.speed}")
        if self.camera_msaa_samples < 0:
            raise ValueError("sim config: camera_msaa_samples must be >= 0")
        if self.camera_width <= 0 or self.camera_height <= 0:
            raise ValueError("sim config: camera_width and camera_height must be positive")
        if self.cube_x_min > self.cube_x_max or self.cube_y_min > self.cube_y_max:
            raise ValueError("sim config: cube ranges need min <= max")
        if self.task not in TASKS:
            raise ValueError(f"sim config: task must be one of {TASKS}, got {self.task!r}")
        if self.base_start_x_min > self.base_start_x_max:
            raise ValueError("sim config: base_start_x_min must be <= base_start_x_max")
        if not (math.isfinite(self.base_keep_out) and self.base_keep_out >= 0):
            raise ValueError(f"sim config: base_keep_out must be >= 0 (0 = off), "
                             f"got {self.base_keep_out}")
        if self.phrasings not in PHRASINGS:
            raise ValueError(f"sim config: phrasings must be one of {sorted(PHRASINGS)}, "
                             f"got {self.phrasings!r}")
        if self.expert_replan_steps <= 0:
            raise ValueError("sim config: expert_replan_steps must be positive")
        if self.frame_prefix.startswith("/") or any(c.isspace() for c in self.frame_prefix):
            raise ValueError(f"sim config: frame_prefix {self.frame_prefix!r}: tf2 frame ids "
                             "take no leading '/' and no whitespace (e.g. 'robot1/')")
        if self.control_rate_hz * self.physics_timestep > 1.0 + 1e-9:
            raise ValueError("sim config: control period must be at least one physics step")

    def resolve(self, path: str) -> Path:
        """A config path: absolute as given, else relative to the repository root."""
        p = Path(path)
        return p if p.is_absolute() else REPO_ROOT / p

    def replace(self, **changes: object) -> SimConfig:
        return dataclasses.replace(self, **changes)

    def camera_topics(self) -> dict[str, str]:
        """Camera key -> image topic, one `<key>_camera_topic` field per camera of the table."""
        return {c.key: getattr(self, f"{c.key}_camera_topic") for c in topics.CAMERA_TABLE}


def load_config(path: str | Path | None) -> SimConfig:
    """Load `sim_bridge: ros__parameters:` from a params YAML (None -> defaults)."""
    if path is None:
        return SimConfig()
    from xr1_msgs_py.params import load_params

    return load_params(path, NODE_NAME, SimConfig)
