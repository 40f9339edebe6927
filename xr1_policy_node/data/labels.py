"""Action labels from recorded motion: the paper's relative actions, a_{t+i} = T_t^-1 T_{t+i}.

For a sample at time t, the chunk is the recorded future at the model's action rate: action i
(i = 0..H-1) is what the robot reached at t + (i + 1) dt (the runtime commands action i at
t + i dt and reaches it one step later: runtime/scheduler.py). Per arm, the end effector's pose
from forward kinematics of the recorded joints, relative to the pose at t; grippers and the
other joints as the layout says (deltas from t, or absolute); the base velocity as recorded
(in the base frame) over each step. All of it is encoded by the same codec the node decodes
with (kinematics/codec.py), so serving a model trained on these labels executes the motion
that was recorded.

Resampling is explicit: the joint states (any rate, e.g. 100 Hz) are interpolated linearly at
the action times; past the end of the recording the last state is held (the robot is taken to
stay where it stopped).

Two things a recording of the motion cannot say by itself (LabelRules, off by default; a topic
map's `labels:` turns them on): a gripper closed on an object stops at the object's width
although it was commanded shut, and a base told to stand still jitters in its odometry as the
arms swing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from xr1_policy_node.kinematics.codec import ActionCodec, ChunkTargets


@dataclass(frozen=True)
class LabelRules:
    """grasp_below (m, 0 = off): a recorded gripper opening under it is labelled grasp_command,
    the close the operator gave (a gripper stalled on an object reads the object's width).
    twist_deadband (vx m/s, vy m/s, wz rad/s): recorded base speeds under it are labelled 0."""

    grasp_below: float = 0.0
    grasp_command: float = 0.0
    twist_deadband: tuple[float, float, float] = (0.0, 0.0, 0.0)


NO_RULES = LabelRules()


def interpolate(stamps: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """values (M, n) sampled at strictly increasing stamps (M,), linearly at `at` (K,): (K, n).

    Times after the last stamp hold the last value; times before the first are an error (a
    sample is never taken before its recording starts)."""
    stamps, values, at = np.asarray(stamps, float), np.asarray(values, float), np.asarray(at, float)
    if values.ndim != 2 or stamps.shape != (values.shape[0],) or stamps.size == 0:
        raise ValueError(f"interpolate: stamps {stamps.shape} and values {values.shape} do not match")
    if np.any(np.diff(stamps) <= 0):
        raise ValueError("interpolate: stamps must be strictly increasing")
    if at.size and at.min() < stamps[0] - 1e-9:
        raise ValueError(f"interpolate: time {at.min():.3f} is before the first stamp {stamps[0]:.3f}")
    if stamps.size == 1:
        return np.repeat(values, at.size, axis=0)
    i = np.clip(np.searchsorted(stamps, at, side="right") - 1, 0, stamps.size - 2)
    w = np.clip((at - stamps[i]) / (stamps[i + 1] - stamps[i]), 0.0, 1.0)[:, None]
    return (1 - w) * values[i] + w * values[i + 1]


def chunk_from_motion(codec: ActionCodec, q_stamps: np.ndarray, q: np.ndarray, t: float,
                      horizon: int, dt: float, twist_stamps: np.ndarray | None = None,
                      twist: np.ndarray | None = None, rules: LabelRules = NO_RULES
                      ) -> tuple[np.ndarray, np.ndarray]:
    """((H, D) actions relative to the state at t, (n,) that state) from a recorded joint
    trajectory q (M, n) in the robot's joint order, and the base twist (M2, 3: vx, vy, wz in
    the base frame) where the robot has one."""
    desc = codec.desc
    times = t + dt * np.arange(horizon + 1)
    path = interpolate(q_stamps, q, times)  # row 0: the reference, row i + 1: action i
    ref, future = path[0], path[1:]
    targets = ChunkTargets(horizon=horizon)
    poses = [codec.model.ee_poses(qi) for qi in future]
    for arm, spec in desc.arms.items():
        targets.ee[arm] = np.stack([p[arm] for p in poses])
        if spec.gripper:
            opening = future[:, desc.index(spec.gripper)]
            if rules.grasp_below > 0:
                opening = np.where(opening < rules.grasp_below, rules.grasp_command, opening)
            targets.gripper[arm] = opening
    for e in codec.layout.entries:
        if e.kind in ("joint_delta", "joint_abs"):
            targets.joints[e.joint] = future[:, desc.index(e.joint)]
    if twist is not None and twist_stamps is not None and len(twist_stamps):
        mid = np.maximum(times[:-1] + dt / 2, twist_stamps[0])  # the velocity over step i
        v = interpolate(twist_stamps, twist, mid)
        targets.base_twist = np.where(np.abs(v) < np.asarray(rules.twist_deadband), 0.0, v)
    else:
        targets.base_twist = np.zeros((horizon, 3))
    return codec.encode(targets, ref).astype(np.float32), ref
