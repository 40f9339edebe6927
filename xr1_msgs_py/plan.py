"""Planned and executed end-effector paths as the ROS tools' visualisation messages.

What RViz's Path and MarkerArray displays and Foxglove's 3D panel draw: each arm's planned EE
path of a chunk (`nav_msgs/Path`), the same plan as markers (`visualization_msgs/MarkerArray`:
the committed prefix apart from the new part, the gripper closed or open at each step, a label),
and the EE path the arm took over the last seconds (`nav_msgs/Path`). Plain numpy in, messages
out; the policy node decodes the chunk (its kinematics) and calls these from its plan thread.

Frames and stamps: poses are in the robot's base frame (`base_link`, the root of the URDF the
bridge publishes TF for; with a bridge `frame_prefix` the caller passes the prefixed name). A
plan is stamped with the chunk's stamp (the observation it was computed from: TF holds the base
pose at that time), its pose i with the time action i is due (stamp + i * step_dt); an executed
path with the stamp of its newest sample, each pose with its own.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from geometry_msgs.msg import Point, Pose, PoseStamped
from nav_msgs.msg import Path
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from xr1_msgs_py.stamps import sec_to_stamp

BASE_FRAME = "base_link"
# Colours (r, g, b, a): each arm's new part, the committed prefix, gripper closed / open.
ARM_COLORS = {"left": (0.15, 0.55, 1.0, 1.0), "right": (1.0, 0.55, 0.1, 1.0)}
OTHER_ARM_COLOR = (0.7, 0.3, 0.9, 1.0)
COMMITTED_COLOR = (0.85, 0.85, 0.85, 1.0)
CLOSED_COLOR = (0.9, 0.1, 0.1, 1.0)
OPEN_COLOR = (0.1, 0.8, 0.2, 1.0)
LINE_WIDTH = 0.006  # [m] the new part; the committed prefix is drawn twice as wide
GRIPPER_DOT = 0.014  # [m] sphere diameter of the gripper marks


@dataclass(frozen=True)
class ArmPlan:
    """One arm's part of a plan. ee: (H, 4, 4) poses in the base frame; closed: (H,) bool,
    the gripper closed (True) or open at each step; empty when the layout has no gripper."""

    ee: np.ndarray
    closed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))


@dataclass(frozen=True)
class PlanView:
    """A chunk as the node started executing it. stamp: the chunk's (observation) time [s];
    step_dt: [s] per action; prefix_length: leading actions committed by the previous chunk;
    start_index: the first action executed (the ones before had expired on arrival)."""

    chunk_id: int
    episode_id: int
    stamp: float
    step_dt: float
    arms: Mapping[str, ArmPlan]
    prefix_length: int = 0
    start_index: int = 0
    source: str = ""


def matrix_to_quat_xyzw(r: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a 3x3 rotation matrix, w >= 0 (largest-pivot method,
    accurate for any rotation)."""
    m = np.asarray(r, dtype=np.float64)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4
    elif m[0, 0] >= m[1, 1] and m[0, 0] >= m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s
    elif m[1, 1] >= m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s
    qa = np.asarray(q, dtype=np.float64)
    qa /= np.linalg.norm(qa)
    if qa[3] < 0:
        qa = -qa
    return tuple(float(v) for v in qa)


def pose_msg(T: np.ndarray) -> Pose:
    """A 4x4 homogeneous transform as geometry_msgs/Pose."""
    p = Pose()
    p.position.x, p.position.y, p.position.z = (float(v) for v in T[:3, 3])
    q = p.orientation
    q.x, q.y, q.z, q.w = matrix_to_quat_xyzw(T[:3, :3])
    return p


def path_msg(poses: np.ndarray, stamps: Sequence[float], frame_id: str, stamp: float) -> Path:
    """(N, 4, 4) poses, one stamp each [s], as a Path in `frame_id` stamped `stamp`."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(stamps) != len(poses):
        raise ValueError(f"path_msg: poses {poses.shape} and {len(stamps)} stamps; expected "
                         "(N, 4, 4) and N")
    msg = Path(header=Header(frame_id=frame_id, stamp=sec_to_stamp(stamp)))
    msg.poses = [PoseStamped(header=Header(frame_id=frame_id, stamp=sec_to_stamp(t)),
                             pose=pose_msg(T)) for T, t in zip(poses, stamps, strict=True)]
    return msg


def plan_stamps(plan: PlanView, horizon: int) -> list[float]:
    """The time each action of the chunk is due: stamp + i * step_dt [s]."""
    return [plan.stamp + i * plan.step_dt for i in range(horizon)]


def plan_path_msg(plan: PlanView, arm: str, frame_id: str = BASE_FRAME) -> Path:
    """The planned EE path of one arm: every action of the chunk, in order."""
    ee = plan.arms[arm].ee
    return path_msg(ee, plan_stamps(plan, len(ee)), frame_id, plan.stamp)


def executed_path_msg(poses: np.ndarray, stamps: Sequence[float],
                      frame_id: str = BASE_FRAME) -> Path:
    """The EE path an arm took (oldest first), stamped with its newest sample."""
    return path_msg(poses, stamps, frame_id, stamps[-1] if len(stamps) else 0.0)


def _color(rgba: tuple[float, float, float, float]) -> ColorRGBA:
    return ColorRGBA(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))


def _points(ee: np.ndarray) -> list[Point]:
    return [Point(x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])) for T in ee]


def _marker(header: Header, ns: str, kind: int, width: float, rgba) -> Marker:
    m = Marker(header=header, ns=ns, id=0, type=kind, action=Marker.ADD)
    m.pose.orientation.w = 1.0  # points are in the header's frame as they are
    m.scale.x = m.scale.y = m.scale.z = float(width)
    m.color = _color(rgba)
    return m


def plan_markers(plan: PlanView, frame_id: str = BASE_FRAME) -> MarkerArray:
    """The plan as markers, after a DELETEALL that clears the previous chunk's.

    Per arm (namespace `<arm>/...`): `committed`, a wide grey line over the committed prefix
    (actions 0 .. prefix_length - 1); `new`, a line in the arm's colour from the prefix's last
    action to the end (it shares that point, so the two join); `gripper`, a dot per action, red
    where the gripper is closed and green where open; `start`, a sphere at the first action
    executed. One `label` above the base: chunk id, prefix and horizon. Lines need two points:
    a part with fewer is left out.
    """
    header = Header(frame_id=frame_id, stamp=sec_to_stamp(plan.stamp))
    out = [Marker(header=header, action=Marker.DELETEALL)]
    horizon = 0
    for arm, part in plan.arms.items():
        ee = np.asarray(part.ee, dtype=np.float64)
        horizon = max(horizon, len(ee))
        pts = _points(ee)
        p = min(max(plan.prefix_length, 0), len(pts))
        if p >= 2:
            m = _marker(header, f"{arm}/committed", Marker.LINE_STRIP, 2 * LINE_WIDTH,
                        COMMITTED_COLOR)
            m.points = pts[:p]
            out.append(m)
        new = pts[max(p - 1, 0):]
        if len(new) >= 2:
            m = _marker(header, f"{arm}/new", Marker.LINE_STRIP, LINE_WIDTH,
                        ARM_COLORS.get(arm, OTHER_ARM_COLOR))
            m.points = new
            out.append(m)
        if len(part.closed) == len(pts) and pts:
            m = _marker(header, f"{arm}/gripper", Marker.SPHERE_LIST, GRIPPER_DOT, OPEN_COLOR)
            m.points = pts
            m.colors = [_color(CLOSED_COLOR if c else OPEN_COLOR) for c in part.closed]
            out.append(m)
        if 0 <= plan.start_index < len(pts):
            m = _marker(header, f"{arm}/start", Marker.SPHERE, 2 * GRIPPER_DOT,
                        ARM_COLORS.get(arm, OTHER_ARM_COLOR))
            m.pose.position = pts[plan.start_index]
            out.append(m)
    label = _marker(header, "label", Marker.TEXT_VIEW_FACING, 0.05, (1.0, 1.0, 1.0, 1.0))
    label.pose.position.z = 1.4
    label.text = (f"chunk {plan.chunk_id} (episode {plan.episode_id}): prefix "
                  f"{plan.prefix_length}/{horizon}, from step {plan.start_index}")
    out.append(label)
    return MarkerArray(markers=out)
