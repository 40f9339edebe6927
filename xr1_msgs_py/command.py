"""The robot's command messages: one JointTrajectory point and the base twist."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Twist, TwistStamped
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from xr1_msgs_py.stamps import sec_to_stamp

BASE_FRAME = "base_link"  # REP-105: the twist is in the robot's base frame


def trajectory_msg(names: Sequence[str], positions, velocities, lead_s: float,
                   stamp: float | None = None) -> JointTrajectory:
    """One point reached `lead_s` after the header stamp; `stamp` None leaves it 0 ("start
    now" for a controller on another clock)."""
    traj = JointTrajectory()
    if stamp is not None:
        traj.header.stamp = sec_to_stamp(stamp)
    traj.joint_names = list(names)
    point = JointTrajectoryPoint()
    point.positions = np.asarray(positions, dtype=np.float64).tolist()
    point.velocities = np.asarray(velocities, dtype=np.float64).tolist()
    point.time_from_start = Duration(sec=int(lead_s), nanosec=int((lead_s % 1) * 1e9))
    traj.points = [point]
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
