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

The gripper phases get the same treatment. While the fingers press on the cube the state stops
changing, so a pause there ("settle", or a close command ramping on below the cube width) is a
stretch of identical states with different chunks: the policy learns "wait a little, then
lift", re-plans before the wait is over and never lifts. So there is no settle, the close and
open ramps are short, and holding commands 2 cm rather than 0: the fingers still squeeze the
4.5 cm cube (kp 800 -> 20 N), and on release they start to move after ~0.1 s, not 0.4 s.
"""

from __future__ import annotations

from sim_bridge.expert import ScriptedExpert
from sim_bridge.expert_plan import EEPose, ExpertParams, Waypoint, sample_plan

# The plan of the sim expert with the gripper phases made observable (see the module docstring).
LINEAR_PARAMS = ExpertParams(close_time=0.4, open_time=0.4, settle_time=0.0, gripper_closed=0.02)


def sample_linear(waypoints: list[Waypoint], t: float) -> tuple[EEPose, float, str]:
    """(pose, gripper opening, phase) at plan time t with constant speed inside each segment."""
    return sample_plan(waypoints, t, ease=lambda u: u)


class LinearExpert(ScriptedExpert):
    """ScriptedExpert with constant-speed segments (same plan, same chunk encoding)."""

    def __init__(self, sim, codec=None, params: ExpertParams | None = None) -> None:
        super().__init__(sim, codec, params or LINEAR_PARAMS)

    def _sample(self, t: float):
        return sample_linear(self.waypoints, t)
