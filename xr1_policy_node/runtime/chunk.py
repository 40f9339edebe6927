"""Chunk: one action chunk, the same shape from the policy (or /xr1/action_chunk) to the
smoother. It extends the message layer's ChunkFields (what /xr1/action_chunk carries), so
xr1_msgs_py.chunk converts it both ways without a copy into another shape.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from xr1_msgs_py.chunk_fields import ChunkFields


@dataclass(frozen=True)
class Chunk(ChunkFields):
    """ChunkFields (actions (H, D) relative to reference_q (n,), robot joint order; stamp:
    the observation's, node clock) and what the runtime adds. After IK the joint plan is
    filled in: positions (H, n) and base_twist (H, 3); the inference role of a split pair
    never solves IK, so it publishes chunks without a plan."""

    image_stamp: float = math.nan  # oldest image stamp of the observation [s]
    positions: np.ndarray | None = None
    base_twist: np.ndarray | None = None
    clamps: int = 0  # safety clamps IK applied to this chunk
    # Seconds per stage of runtime/stats.py STAGES up to the result (to_command comes later).
    trace: dict[str, float] = field(default_factory=dict)
    taken_at: float = math.nan  # node clock: the tick that took the worker's answer

    @property
    def horizon(self) -> int:
        return len(self.actions)

    @property
    def planned(self) -> bool:
        return self.positions is not None

    @property
    def planned_steps(self) -> int:
        """Steps with joint targets: the worker may answer before it solved the whole plan."""
        return 0 if self.positions is None else len(self.positions)

    def with_rest(self, positions: np.ndarray, clamps: int) -> Chunk:
        """The plan completed with its remaining rows."""
        return replace(self, positions=np.concatenate([self.positions, positions]),
                       clamps=self.clamps + clamps)

    def with_plan(self, positions: np.ndarray, base_twist: np.ndarray, clamps: int) -> Chunk:
        return replace(self, positions=positions, base_twist=base_twist, clamps=clamps)
