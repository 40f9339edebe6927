"""ChunkFields: what /xr1/action_chunk carries of a chunk, as the policy node's runtime keeps
it. Plain numpy, no ROS import: the runtime's Chunk extends it without pulling in messages;
xr1_msgs_py.chunk converts it to and from the message.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ChunkFields:
    """The fields /xr1/action_chunk carries of a chunk, as the runtime keeps them: the base of
    xr1_policy_node.runtime.chunk.Chunk, which adds the joint plan and its timing.

    actions: (horizon, action_dim), relative to reference_q (n,) in the robot's joint order
    (the message names the joints). stamp: the observation's [s]. step_dt: [s] per action.
    """

    chunk_id: int
    episode_id: int
    stamp: float
    step_dt: float
    actions: np.ndarray
    reference_q: np.ndarray
    prefix_length: int = 0
    source: str = ""
    inference_latency: float = math.nan  # [s] observation -> chunk, where it was computed
    layout_version: str = ""
