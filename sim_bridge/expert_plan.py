"""The scripted expert's plan: privileged sim state -> timed EE waypoints (no ROS, no IK).

A top-down pick with the arm on the cube's side: approach above the cube, descend, close,
lift, move above the bin, lower, open, retreat. Poses are absolute, in the world frame; the
other arm and both grippers' openings are part of every sample so a chunk covers both arms.
Between waypoints the position follows a minimum-jerk profile and the rotation a slerp.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

GRIPPER_OPEN = 0.08  # m finger opening before grasping and after release
GRIPPER_CLOSED = 0.0  # m: commanded below the cube width, so the fingers squeeze


@dataclass(frozen=True)
class EEPose:
    pos: np.ndarray  # (3,) m, world
    rot: np.ndarray  # (3, 3) columns = EE axes in world


@dataclass(frozen=True)
class Waypoint:
    time: float  # s since the plan started
    pose: EEPose  # pose of the active arm
    gripper: float  # m, active arm's opening
    phase: str


@dataclass(frozen=True)
class ExpertParams:
    approach_height: float = 0.12  # m above the grasp pose
    grasp_offset: float = -0.005  # m, EE below the cube centre (pads reach lower on the cube)
    lift_height: float = 0.15  # m above the grasp pose
    carry_clearance: float = 0.12  # m of EE above the bin rim while moving over it
    release_height: float = 0.045  # m of EE above the bin floor at release (cube ~2.5 cm up)
    retreat_height: float = 0.12  # m up after release
    speed: float = 0.15  # m/s cruise speed for free moves
    slow_speed: float = 0.08  # m/s for descents
    rot_speed: float = 1.0  # rad/s
    close_time: float = 0.8  # s
    open_time: float = 0.8  # s (min-jerk peak 1.9x mean: stays under the 0.2 m/s finger limit)
    settle_time: float = 0.3  # s pause after the grasp closes (0: lift as soon as closed)
    gripper_closed: float = GRIPPER_CLOSED  # m commanded while holding (below the cube width)


def _rot_angle(a: np.ndarray, b: np.ndarray) -> float:
    c = (np.trace(a.T @ b) - 1.0) / 2.0
    return float(math.acos(max(-1.0, min(1.0, c))))


def grasp_rotation(cube_rot: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Top-down EE rotation (+z down) closing across a cube face, nearest to `current`."""
    z = np.array([0.0, 0.0, -1.0])
    face = cube_rot[:, 0].copy()
    face[2] = 0.0
    face /= max(np.linalg.norm(face), 1e-9)
    best, best_angle = None, math.inf
    for k in range(4):
        c, s = math.cos(k * math.pi / 2), math.sin(k * math.pi / 2)
        x = np.array([c * face[0] - s * face[1], s * face[0] + c * face[1], 0.0])
        rot = np.column_stack([x, np.cross(z, x), z])
        angle = _rot_angle(current, rot)
        if angle < best_angle:
            best, best_angle = rot, angle
    assert best is not None
    return best


def plan_pick_place(
    ee_start: EEPose,
    gripper_start: float,
    cube_pos: np.ndarray,
    cube_rot: np.ndarray,
    bin_floor_centre: np.ndarray,
    bin_rim_z: float,
    params: ExpertParams = ExpertParams(),  # noqa: B008 - frozen dataclass
) -> list[Waypoint]:
    """Waypoints of the active arm for one pick-and-place."""
    p = params
    rot_grasp = grasp_rotation(cube_rot, ee_start.rot)
    grasp = cube_pos + np.array([0.0, 0.0, p.grasp_offset])
    above = grasp + np.array([0.0, 0.0, p.approach_height])
    lifted = grasp + np.array([0.0, 0.0, p.lift_height])
    over_bin = np.array([bin_floor_centre[0], bin_floor_centre[1],
                         max(bin_rim_z + p.carry_clearance, lifted[2])])
    release = np.array([bin_floor_centre[0], bin_floor_centre[1],
                        bin_floor_centre[2] + p.release_height])
    retreat = release + np.array([0.0, 0.0, p.retreat_height])

    waypoints = [Waypoint(0.0, ee_start, gripper_start, "start")]

    def add(pos: np.ndarray, rot: np.ndarray, grip: float, phase: str,
            speed: float | None = None, duration: float | None = None) -> None:
        last = waypoints[-1]
        if duration is None:
            dist = float(np.linalg.norm(pos - last.pose.pos))
            dur = max(dist / (speed or p.speed), _rot_angle(last.pose.rot, rot) / p.rot_speed)
            duration = max(dur * 1.25, 0.5)  # min-jerk peaks at 1.875x mean speed: keep margin
        waypoints.append(Waypoint(last.time + duration, EEPose(pos, rot), grip, phase))

    add(above, rot_grasp, GRIPPER_OPEN, "approach")
    add(grasp, rot_grasp, GRIPPER_OPEN, "descend", speed=p.slow_speed)
    add(grasp, rot_grasp, p.gripper_closed, "close", duration=p.close_time)
    if p.settle_time > 0:
        add(grasp, rot_grasp, p.gripper_closed, "settle", duration=p.settle_time)
    add(lifted, rot_grasp, p.gripper_closed, "lift", speed=p.slow_speed)
    add(over_bin, rot_grasp, p.gripper_closed, "carry")
    add(release, rot_grasp, p.gripper_closed, "lower", speed=p.slow_speed)
    add(release, rot_grasp, GRIPPER_OPEN, "open", duration=p.open_time)
    add(retreat, rot_grasp, GRIPPER_OPEN, "retreat", speed=p.slow_speed)
    return waypoints


def _min_jerk(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u**3 * (10 - 15 * u + 6 * u * u)


def _slerp(r0: np.ndarray, r1: np.ndarray, s: float) -> np.ndarray:
    """Rotation s of the way from r0 to r1 (geodesic)."""
    rel = r0.T @ r1
    angle = _rot_angle(np.eye(3), rel)
    if angle < 1e-9:
        return r1.copy()
    axis = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]])
    if np.linalg.norm(axis) < 1e-9:  # angle ~ pi: any perpendicular axis from the symmetric part
        w, v = np.linalg.eigh((rel + rel.T) / 2)
        axis = v[:, int(np.argmax(w))]
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    a = s * angle
    step = np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * (k @ k)
    return r0 @ step


def sample_plan(waypoints: list[Waypoint], t: float,
                ease: Callable[[float], float] | None = None) -> tuple[EEPose, float, str]:
    """(pose, gripper opening, phase) of the plan at time t (holds the last waypoint). Inside a
    segment the progress is `ease(u)` of the segment's time fraction u: minimum jerk unless
    given (the identity gives constant speed)."""
    ease = ease or _min_jerk
    if t <= waypoints[0].time:
        w = waypoints[0]
        return w.pose, w.gripper, w.phase
    for a, b in zip(waypoints, waypoints[1:], strict=False):
        if t < b.time:
            u = (t - a.time) / (b.time - a.time)
            s = ease(u)
            pos = a.pose.pos + s * (b.pose.pos - a.pose.pos)
            rot = _slerp(a.pose.rot, b.pose.rot, s)
            grip = a.gripper + s * (b.gripper - a.gripper)
            return EEPose(pos, rot), grip, b.phase
    w = waypoints[-1]
    return w.pose, w.gripper, "done"
