"""A Markov demonstration expert: every chunk is planned from the measured state, nothing else.

The timed experts (sim_bridge.expert, expert_linear) sample a plan on the clock. When the robot
lags the plan, every chunk opens with a catch-up jump relative to the measured state, and a
policy trained on them learns that jump. The node's committed prefix, handed to the model at
the next inference, has no such jump, so prefix and training data disagree.

Here the plan's waypoints are only *goals*. A chunk is a rollout of a first-order law from the
measured EE pose and gripper opening: move towards the current goal at the segment's speed
(rotate at its angular speed, open or close at its rate), and switch to the next goal once the
goal is reached. Reaching is judged on the state alone (position and angle within a tolerance
for moves; for the fingers, closed on the cube or open), with the same rule inside the rollout
as on the measured state. So the law is a flow: a chunk replanned from where the previous
chunk's step m put the robot equals that chunk from step m on (tests/train/test_expert_markov.py
checks both that and, in the sim, the node's committed prefix against the next chunk).

The other arm holds its pose at reset; the base and body stay still, as before.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from sim_bridge.expert import ExpertChunk, ScriptedExpert
from sim_bridge.expert_plan import EEPose, Waypoint, _rot_angle, _slerp

from .expert_linear import LINEAR_PARAMS

# (6 mm: at the grasp pose the pads pressing on the cube hold the EE up to 5 mm short of it.)
POS_TOL = 0.006  # m: a move's goal counts as reached within this distance ...
ROT_TOL = 0.04  # rad: ... and this angle, where the fingers act next (grasp, release) or last
# On the measured state, via points (another move follows) count as passed within a wider
# radius: the robot lags the chunk by one to two centimetres, and with the tight radius it
# turned back for every corner the chunk had already turned. Inside a rollout the goal is
# met exactly (the virtual robot does not lag).
VIA_POS_TOL = 0.025
VIA_ROT_TOL = 0.15
GRASPED_WIDTH = 0.05  # m: fingers at or below this are closed on the 4.5 cm cube
OPEN_TOL = 0.005  # m: an opening within this of its goal counts as open
MIN_SPEED = 0.02  # m/s: floor for segments the plan gives no length (correcting small errors)
MIN_ROT_SPEED = 0.2  # rad/s
MIN_GRIP_RATE = 0.05  # m/s


@dataclass(frozen=True)
class Segment:
    """Moving towards one waypoint: its goal and how fast."""

    goal: Waypoint
    speed: float  # m/s
    rot_speed: float  # rad/s
    grip_rate: float  # m/s
    fingers: bool  # the fingers act (close / open); position and rotation hold
    via: bool = False  # another move follows: passed within the wider radius


def segments_of(waypoints: list[Waypoint]) -> list[Segment]:
    """One segment per waypoint after the first, with the plan's own speeds."""
    out = []
    for a, b in zip(waypoints, waypoints[1:], strict=False):
        dur = max(b.time - a.time, 1e-6)
        dist = float(np.linalg.norm(b.pose.pos - a.pose.pos))
        grip = abs(b.gripper - a.gripper)
        out.append(Segment(b, max(dist / dur, MIN_SPEED),
                           max(_rot_angle(a.pose.rot, b.pose.rot) / dur, MIN_ROT_SPEED),
                           max(grip / dur, MIN_GRIP_RATE), fingers=dist < 1e-6 and grip > 1e-6))
    for i, seg in enumerate(out[:-1]):
        if not seg.fingers and not out[i + 1].fingers:
            out[i] = dataclasses.replace(seg, via=True)
    return out


def reached(seg: Segment, pose: EEPose, gripper: float, measured: bool = True) -> bool:
    """The state alone says whether the segment's goal is reached (`measured`: the robot's
    state, where via points get the wider radius; else a rollout's)."""
    g = seg.goal
    if seg.fingers:
        if g.gripper < gripper - OPEN_TOL:  # closing: done once closed on the cube
            return gripper <= max(g.gripper, GRASPED_WIDTH)
        return abs(gripper - g.gripper) <= OPEN_TOL
    pos_tol, rot_tol = (VIA_POS_TOL, VIA_ROT_TOL) if seg.via and measured else (POS_TOL, ROT_TOL)
    return (float(np.linalg.norm(g.pose.pos - pose.pos)) <= pos_tol
            and _rot_angle(pose.rot, g.pose.rot) <= rot_tol)


def advance(segs: list[Segment], k: int, pose: EEPose, gripper: float,
            measured: bool = True) -> int:
    """Index of the first segment from k on whose goal the state has not reached."""
    while k < len(segs) and reached(segs[k], pose, gripper, measured):
        k += 1
    return k


def _toward(x: np.ndarray, goal: np.ndarray, step: float) -> np.ndarray:
    d = goal - x
    n = float(np.linalg.norm(d))
    return goal.copy() if n <= step else x + d * (step / n)


def step_state(seg: Segment, pose: EEPose, gripper: float, dt: float) -> tuple[EEPose, float]:
    """One dt of the law towards seg's goal: the pose moves towards the goal's (a finger act
    only corrects what the reach tolerance left), the fingers towards its opening."""
    g = seg.goal
    pos = _toward(pose.pos, g.pose.pos, seg.speed * dt)
    angle = _rot_angle(pose.rot, g.pose.rot)
    frac = 1.0 if angle <= seg.rot_speed * dt else seg.rot_speed * dt / angle
    # The fingers always move at a rate (never jump), in a move too.
    grip = float(_toward(np.array([gripper]), np.array([g.gripper]), seg.grip_rate * dt)[0])
    return EEPose(pos, _slerp(pose.rot, g.pose.rot, frac)), grip


def rollout(segs: list[Segment], k: int, pose: EEPose, gripper: float, horizon: int,
            dt: float) -> tuple[list[EEPose], np.ndarray, list[int]]:
    """Poses and openings at steps 1..H from (pose, gripper) in segment k, and the segment
    index at each step. Past the last goal the state holds."""
    poses, grips, ks = [], np.empty(horizon), []
    for i in range(horizon):
        k = advance(segs, k, pose, gripper, measured=False)
        if k < len(segs):
            pose, gripper = step_state(segs[k], pose, gripper, dt)
        poses.append(pose)
        grips[i] = gripper
        ks.append(k)
    return poses, grips, ks


class MarkovExpert(ScriptedExpert):
    """Chunks from the measured state by the first-order law above (same plan geometry and
    speeds as LinearExpert, same chunk encoding as ScriptedExpert)."""

    # Phases in which the recorder adds no DART offset: the fingers act, or the EE must settle
    # on its goal (grasp, release) before the next phase begins; an offset there would hold it
    # off the goal, and the state-based switch would wait for it.
    quiet_phases = ("descend", "close", "lower", "open")

    def __init__(self, sim, codec=None, params=None) -> None:
        super().__init__(sim, codec, params or LINEAR_PARAMS)
        self.segments: list[Segment] = []
        self.k = 0  # first segment whose goal the measured state has not reached

    def reset(self) -> None:
        super().reset()
        self.segments = segments_of(self.waypoints)
        self.k = 0

    @property
    def duration(self) -> float:
        # Goals, not times: allow for lag (the recorder stops at success anyway).
        return 1.5 * super().duration

    def phase(self, t: float | None = None) -> str:
        return self.segments[self.k].goal.phase if self.k < len(self.segments) else "done"

    def measured(self) -> tuple[EEPose, float]:
        return self._ee_pose(self.arm), self._gripper(self.arm)

    def chunk(self, horizon: int = 30, step_dt: float = 1.0 / 30.0) -> ExpertChunk:
        from xr1_policy_node.kinematics.codec import ChunkTargets

        if not self.segments or self._idle is None:
            raise RuntimeError("MarkovExpert.reset() was not called for this episode")
        q_ref = self.sim.joint_positions()
        pose, grip = self.measured()
        self.k = advance(self.segments, self.k, pose, grip)
        poses, grips, _ = rollout(self.segments, self.k, pose, grip, horizon, step_dt)
        world_to_base = np.linalg.inv(self._base_T(q_ref))
        other = "right" if self.arm == "left" else "left"
        ee = {self.arm: np.empty((horizon, 4, 4)), other: np.empty((horizon, 4, 4))}
        for i in range(horizon):
            for arm, p in ((self.arm, poses[i]), (other, self._idle[0])):
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = p.rot, p.pos
                ee[arm][i] = world_to_base @ T
        targets = ChunkTargets(horizon=horizon, ee=ee,
                               gripper={self.arm: grips, other: np.full(horizon, self._idle[1])},
                               base_twist=np.zeros((horizon, 3)))
        actions = self.codec.encode(targets, q_ref)
        return ExpertChunk(actions, q_ref, self.sim.time, step_dt, self.phase())


def pose_error(a: EEPose, b: EEPose) -> tuple[float, float]:
    """(m, rad) between two poses."""
    return float(np.linalg.norm(a.pos - b.pos)), _rot_angle(a.rot, b.rot)


__all__ = ["MarkovExpert", "Segment", "advance", "pose_error", "reached", "rollout",
           "segments_of", "step_state"]
