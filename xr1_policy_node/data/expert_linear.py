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

from sim_bridge.expert import ScriptedExpert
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

    def _sample(self, t: float):
        return sample_linear(self.waypoints, t)
