"""A demonstration expert whose chunks a state-only policy can learn: constant-speed segments.

The sim's ScriptedExpert follows its waypoints with minimum-jerk profiles in time. For a policy
that sees positions but not time or velocities that is ambiguous: near the start and end of
every segment the robot hardly moves, so "just started" and "a third of a second in" look the
same, the policy averages them, the robot creeps, and it stalls at every segment start
(measured: 0/20 closed-loop successes although the offline action MSE was low). Here the same
waypoints (sim_bridge.expert_plan) are followed at constant speed per segment (linear in
position, slerp linear in angle, gripper linear), so anywhere along a segment the chunk is "go
towards the next waypoint at the segment's speed": a function of the state, not of the clock.
The robot's joint controllers and the node's ruckig smoother absorb the corners.
"""

from __future__ import annotations

import numpy as np

from sim_bridge.expert import ExpertChunk, ScriptedExpert
from sim_bridge.expert_plan import EEPose, Waypoint, _slerp


def sample_linear(waypoints: list[Waypoint], t: float) -> tuple[EEPose, float, str]:
    """(pose, gripper opening, phase) at plan time t with constant speed inside each segment."""
    if t <= waypoints[0].time:
        w = waypoints[0]
        return w.pose, w.gripper, w.phase
    for a, b in zip(waypoints, waypoints[1:], strict=False):
        if t < b.time:
            u = (t - a.time) / (b.time - a.time)
            pos = a.pose.pos + u * (b.pose.pos - a.pose.pos)
            return EEPose(pos, _slerp(a.pose.rot, b.pose.rot, u)), a.gripper + u * (b.gripper - a.gripper), b.phase
    w = waypoints[-1]
    return w.pose, w.gripper, "done"


class LinearExpert(ScriptedExpert):
    """ScriptedExpert with constant-speed segments (same plan, same chunk encoding)."""

    def chunk(self, horizon: int = 30, step_dt: float = 1.0 / 30.0) -> ExpertChunk:
        from xr1_policy_node.kinematics.codec import ChunkTargets

        if not self.waypoints or self._idle is None:
            raise RuntimeError("LinearExpert.reset() was not called for this episode")
        q_ref = self.sim.joint_positions()
        t = self.sim.time
        world_to_base = np.linalg.inv(self._base_T(q_ref))
        other = "right" if self.arm == "left" else "left"
        ee = {self.arm: np.empty((horizon, 4, 4)), other: np.empty((horizon, 4, 4))}
        grip = {self.arm: np.empty(horizon), other: np.full(horizon, self._idle[1])}
        for i in range(horizon):
            pose, g, _ = sample_linear(self.waypoints, t + (i + 1) * step_dt - self._t0)
            for arm, p in ((self.arm, pose), (other, self._idle[0])):
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = p.rot, p.pos
                ee[arm][i] = world_to_base @ T
            grip[self.arm][i] = g
        targets = ChunkTargets(horizon=horizon, ee=ee, gripper=grip, base_twist=np.zeros((horizon, 3)))
        actions = self.codec.encode(targets, q_ref)
        return ExpertChunk(actions, q_ref, t, step_dt, self.phase(t + step_dt))
