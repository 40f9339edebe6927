"""What a demonstration recording is: the topics it holds, the stride of its executed chunks
and how its bags are named.

Shared by the recorder that makes demonstrations (xr1_policy_node/sim_loop/record.py, the sim
in the loop) and the reader that trains on them (xr1_policy_node/data/reader.py), which needs
no sim: plain constants and names, no heavy import.
"""

from __future__ import annotations

from pathlib import Path

from xr1_msgs_py import topics
from xr1_policy_node.kinematics.names import CUBE_COLORS

EXEC_EVERY = 5  # the robot executes every k-th chunk (5 frames at 15 Hz = 1/3 s)
# Topics a demonstration holds (the bridge's and the chunk topic); the reader requires them.
CHUNK_TOPIC = "/" + topics.ACTION_CHUNK
JOINT_STATES_TOPIC = "/" + topics.JOINT_STATES
ODOM_TOPIC = "/" + topics.ODOM
ROBOT_DESCRIPTION_TOPIC = "/" + topics.ROBOT_DESCRIPTION
INSTRUCTION_TOPIC = "/" + topics.INSTRUCTION
TASK_TOPIC = "/" + topics.SIM_TASK
MILESTONES_TOPIC = "/" + topics.SIM_MILESTONES
CAMERA_TOPICS = {c.key: "/" + c.topic for c in topics.CAMERA_TABLE}  # key -> /camera/<key>/image_raw


def bag_name(seed: int, target: str | None = None) -> str:
    """A demonstration's bag directory: `demo_<seed>`, or `demo_<seed>_<colour>` for one of a
    scene's recordings per cube (`--all-targets`)."""
    return f"demo_{seed:06d}" + (f"_{target}" if target else "")


def scene_of(bag: Path | str) -> str:
    """The scene a bag shows, its `bag_name` less the colour (a bag directory or its .mcap)."""
    path = Path(bag)
    name = path.parent.name if path.suffix == ".mcap" else path.name
    stem, _, colour = name.rpartition("_")
    return stem if colour in CUBE_COLORS else name
