"""xr1_msgs/ActionChunk <-> (H, D) float32 actions + metadata.

Two views of one message: `ActionChunkData` mirrors the message field by field (tools, bags,
the sim's expert); `ChunkFields` is what the policy node's runtime keeps of a chunk (its
`Chunk` extends it), the reference state in the robot's joint order. Both convert here, and
only here: `chunk_to_msg` / `msg_to_chunk`, `chunk_fields_to_msg` / `msg_to_chunk_fields`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from xr1_msgs.msg import ActionChunk

from xr1_msgs_py.chunk_fields import ChunkFields
from xr1_msgs_py.errors import MessageError
from xr1_msgs_py.joint_state import JointArrays, joint_state_to_numpy, numpy_to_joint_state
from xr1_msgs_py.stamps import sec_to_stamp, stamp_to_sec

_T = "xr1_msgs/ActionChunk"
_UINT32 = 2**32
_UINT64 = 2**64
C = TypeVar("C", bound="ChunkFields")


@dataclass(frozen=True)
class ActionChunkData:
    """One chunk as plain arrays; mirrors ActionChunk.msg field by field.

    actions: (horizon, action_dim) float32, denormalised, relative to `reference`.
    stamp: time of the observation the chunk was computed from, seconds.
    step_dt: seconds between consecutive actions.
    prefix_length: leading actions that were the committed prefix given to the model.
    reference: the robot state the actions are relative to (positions in joint order).
    inference_latency: seconds (NaN when unknown).
    """

    actions: np.ndarray
    stamp: float
    chunk_id: int
    episode_id: int
    step_dt: float
    layout_version: str
    reference: JointArrays
    prefix_length: int = 0
    source: str = ""
    inference_latency: float = math.nan
    frame_id: str = ""

    @property
    def horizon(self) -> int:
        return int(self.actions.shape[0])

    @property
    def action_dim(self) -> int:
        return int(self.actions.shape[1])


def _check_uint(value: int, bound: int, field: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value < bound:
        raise MessageError(_T, field, f"must be an integer in [0, {bound - 1}], got {value!r}")
    return int(value)


def _check_common(horizon: int, prefix_length: int, step_dt: float, actions: np.ndarray) -> None:
    if horizon == 0:
        raise MessageError(_T, "horizon", "must be at least 1")
    if actions.shape[1] == 0:
        raise MessageError(_T, "action_dim", "must be at least 1")
    if prefix_length > horizon:
        raise MessageError(_T, "prefix_length", f"{prefix_length} exceeds horizon {horizon}")
    if not (math.isfinite(step_dt) and step_dt > 0):
        raise MessageError(_T, "step_dt", f"must be a positive finite number of seconds, got {step_dt!r}")
    if not np.isfinite(actions).all():
        bad = np.argwhere(~np.isfinite(actions))[0]
        raise MessageError(_T, "actions", f"non-finite value at (step {bad[0]}, dim {bad[1]})")


def chunk_to_msg(chunk: ActionChunkData) -> ActionChunk:
    """ActionChunk message of a chunk; actions are cast to float32 (the wire type).

    Raises MessageError naming the field for a non-2-D or non-finite `actions`, a prefix
    longer than the horizon, a non-positive step_dt or out-of-range ids.
    """
    return _to_msg(chunk, chunk.reference, chunk.frame_id)


def chunk_fields_to_msg(chunk: ChunkFields, joint_names: tuple[str, ...]) -> ActionChunk:
    """ActionChunk message of the runtime's chunk: `joint_names` name reference_q's entries
    (the robot's joint order); the reference state is stamped with the chunk. Raises as
    chunk_to_msg does."""
    return _to_msg(chunk, JointArrays(tuple(joint_names), chunk.reference_q, stamp=chunk.stamp))


def _to_msg(chunk: ActionChunkData | ChunkFields, ref: JointArrays, frame_id: str = ""
            ) -> ActionChunk:
    actions = np.asarray(chunk.actions)
    if actions.ndim != 2:
        raise MessageError(_T, "actions", f"must be (horizon, action_dim), got shape {actions.shape}")
    actions = np.ascontiguousarray(actions, dtype=np.float32)
    horizon = _check_uint(actions.shape[0], _UINT32, "horizon")
    prefix = _check_uint(chunk.prefix_length, _UINT32, "prefix_length")
    _check_common(horizon, prefix, float(chunk.step_dt), actions)
    msg = ActionChunk()
    msg.header.stamp = sec_to_stamp(chunk.stamp)
    msg.header.frame_id = frame_id
    msg.chunk_id = _check_uint(chunk.chunk_id, _UINT64, "chunk_id")
    msg.episode_id = _check_uint(chunk.episode_id, _UINT32, "episode_id")
    msg.horizon = horizon
    msg.action_dim = _check_uint(actions.shape[1], _UINT32, "action_dim")
    msg.step_dt = float(chunk.step_dt)
    msg.actions.frombytes(actions.reshape(-1).view(np.uint8))  # one memcpy, float32 native == array 'f'
    msg.layout_version = chunk.layout_version
    msg.prefix_length = prefix
    msg.reference_state = numpy_to_joint_state(
        ref.names, ref.position, ref.velocity, ref.effort, stamp=ref.stamp)
    msg.source = chunk.source
    msg.inference_latency = float(chunk.inference_latency)
    return msg


def msg_to_chunk(msg: ActionChunk) -> ActionChunkData:
    """ActionChunkData of a message; `actions` is a read-only (horizon, action_dim) copy.

    Raises MessageError naming the field when `actions` does not hold horizon x action_dim
    values, holds a non-finite value, or horizon / action_dim / prefix_length / step_dt or
    the reference state are inconsistent.
    """
    actions, reference = _read(msg)
    return ActionChunkData(
        actions=actions,
        stamp=stamp_to_sec(msg.header.stamp),
        chunk_id=msg.chunk_id,
        episode_id=msg.episode_id,
        step_dt=msg.step_dt,
        layout_version=msg.layout_version,
        reference=reference,
        prefix_length=msg.prefix_length,
        source=msg.source,
        inference_latency=msg.inference_latency,
        frame_id=msg.header.frame_id,
    )


def msg_to_chunk_fields(msg: ActionChunk, joint_names: tuple[str, ...],
                        make: Callable[..., C] = ChunkFields, **extra) -> C:
    """The runtime's chunk of a message: reference_q in the order of `joint_names` (the
    message may name more joints). `make` builds it (ChunkFields, or a class extending it:
    the runtime's Chunk), given the message's fields and `extra`. Raises as msg_to_chunk
    does, and MessageError on reference_state.name for joints the message does not name."""
    actions, reference = _read(msg)
    lookup = {n: i for i, n in enumerate(reference.names)}
    missing = [n for n in joint_names if n not in lookup]
    if missing or reference.position is None:
        raise MessageError(_T, "reference_state.name", f"missing joints {missing}")
    return make(chunk_id=msg.chunk_id, episode_id=msg.episode_id,
                stamp=stamp_to_sec(msg.header.stamp), step_dt=msg.step_dt, actions=actions,
                reference_q=np.array([reference.position[lookup[n]] for n in joint_names]),
                prefix_length=msg.prefix_length, source=msg.source,
                inference_latency=msg.inference_latency, layout_version=msg.layout_version,
                **extra)


def _read(msg: ActionChunk) -> tuple[np.ndarray, JointArrays]:
    """The checked actions (read-only copy) and reference state of a message."""
    horizon, dim = msg.horizon, msg.action_dim
    flat = np.asarray(msg.actions, dtype=np.float32)
    if flat.size != horizon * dim:
        raise MessageError(
            _T, "actions", f"has {flat.size} values, expected horizon {horizon} x action_dim {dim}")
    actions = flat.reshape(horizon, dim).copy()
    _check_common(horizon, msg.prefix_length, msg.step_dt, actions)
    actions.flags.writeable = False
    try:
        reference = joint_state_to_numpy(msg.reference_state)
    except MessageError as e:
        raise MessageError(_T, f"reference_state.{e.field}", e.problem) from None
    return actions, reference
