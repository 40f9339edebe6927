"""The robot's command messages: one JointTrajectory point and the base twist."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Twist, TwistStamped
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from xr1_msgs_py.stamps import sec_to_stamp

BASE_FRAME = "base_link"  # REP-105: the twist is in the robot's base frame


def command_knots(positions, velocities, lead_s: float, brake_s: float = 0.0,
                  lower=None, upper=None) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The points of one joint command: (positions, velocities, time_from_start) each.

    The command's point, reached `lead_s` after the stamp; with `brake_s` > 0 a second point
    where the joints come to rest, braking at a constant rate from the command's velocity over
    `brake_s` (position clipped into [lower, upper] where given). A controller rejects a
    trajectory that ended before it arrived (JTC does): with the second point a command late
    by up to `brake_s` is followed, and brakes, instead of being dropped. On time, the next
    command replaces it before its first point is reached, so the second changes nothing."""
    p = np.asarray(positions, dtype=np.float64)
    v = np.asarray(velocities, dtype=np.float64)
    knots = [(p, v, float(lead_s))]
    if brake_s > 0:
        rest = p + 0.5 * brake_s * v  # constant deceleration from v to 0 over brake_s
        if lower is not None and upper is not None:
            rest = np.clip(rest, lower, upper)
        knots.append((rest, np.zeros_like(v), float(lead_s + brake_s)))
    return knots


def _duration(seconds: float) -> Duration:
    ns = round(seconds * 1e9)
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def trajectory_msg(names: Sequence[str], positions, velocities, lead_s: float,
                   stamp: float | None = None, brake_s: float = 0.0, lower=None,
                   upper=None) -> JointTrajectory:
    """The command's point reached `lead_s` after the header stamp, and with `brake_s` the
    rest point after it (command_knots); `stamp` None leaves it 0 ("start now" for a
    controller on another clock)."""
    traj = JointTrajectory()
    if stamp is not None:
        traj.header.stamp = sec_to_stamp(stamp)
    traj.joint_names = list(names)
    for pos, vel, t in command_knots(positions, velocities, lead_s, brake_s, lower, upper):
        point = JointTrajectoryPoint()
        point.positions = pos.tolist()
        point.velocities = vel.tolist()
        point.time_from_start = _duration(t)
        traj.points.append(point)
    return traj


def twist_msg(twist, stamped: bool, header_from: JointTrajectory | None = None
              ) -> Twist | TwistStamped:
    """(vx, vy, wz) as a Twist, or a TwistStamped in BASE_FRAME stamped as `header_from`."""
    tw = Twist()
    tw.linear.x, tw.linear.y, tw.angular.z = (float(v) for v in twist)
    if not stamped:
        return tw
    out = TwistStamped(twist=tw)
    if header_from is not None:
        out.header.stamp = header_from.header.stamp
    out.header.frame_id = BASE_FRAME
    return out
