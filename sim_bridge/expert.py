"""The scripted expert: privileged sim state -> action chunks in the policy's representation.

It plans once per episode (sim_bridge.expert_plan) and, whenever asked, samples the plan over
the next H chunk steps and encodes those absolute EE targets relative to the current robot
state with the kinematics ActionCodec, exactly as a policy's chunk would be: a_i =
T_ref^-1 T_{t+(i+1) dt} per arm, gripper absolute, zero base twist and joint deltas. Action i
is the target for time t + (i + 1) * dt, t the time of the reference state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_bridge.expert_plan import EEPose, ExpertParams, Waypoint, plan_pick_place, sample_plan
from sim_bridge.sim import SimCore
from xr1_policy_node.kinematics.names import EE_SITES


def arm_for(cube_y_in_base: float) -> str:
    """The arm the experts take a cube with: the one on its side (REP-103: +y is left)."""
    return "left" if cube_y_in_base >= 0 else "right"


@dataclass(frozen=True)
class ExpertChunk:
    actions: np.ndarray  # (H, D) in the robot's action layout
    reference_q: np.ndarray  # (n,) joint positions (joint_order) the actions are relative to
    stamp: float  # sim time of the reference state
    step_dt: float
    phase: str  # plan phase at the chunk's first step


class ScriptedExpert:
    def __init__(self, sim: SimCore, codec: object | None = None,
                 params: ExpertParams | None = None) -> None:
        if codec is None:
            from xr1_policy_node.kinematics.codec import ActionCodec
            from xr1_policy_node.kinematics.description import RobotDescription

            codec = ActionCodec(RobotDescription.load(sim.cfg.resolve(sim.cfg.robot_yaml)))
        self.sim = sim
        self.codec = codec
        self.params = params or ExpertParams()
        self.arm = "left"
        self.waypoints: list[Waypoint] = []
        self._t0 = 0.0
        self._idle: tuple[EEPose, float] | None = None

    # --- privileged state ---
    def _ee_pose(self, arm: str) -> EEPose:
        d, sid = self.sim.data, self.sim.model.site(EE_SITES[arm]).id
        return EEPose(d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy())

    def _gripper(self, arm: str) -> float:
        col = self.sim.index.joint_order.index(f"{arm}_gripper")
        return float(self.sim.joint_positions()[col])

    def _base_T(self, q: np.ndarray) -> np.ndarray:
        """World pose of the base frame from the planar base joints."""
        x, y, yaw = q[self.sim.index.base_cols]
        c, s = math.cos(yaw), math.sin(yaw)
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        T[:2, 3] = (x, y)
        return T

    def reset(self) -> None:
        """Plan the current episode from the sim's state (call right after sim.reset)."""
        sim, spec = self.sim, self.sim.spec
        if spec is None:
            raise RuntimeError("the sim has no episode")
        cube_pos, cube_rot = sim.task.cube_pose(sim.data, spec.target)
        q = sim.joint_positions()
        base_in_world = self._base_T(q)
        cube_in_base = np.linalg.solve(base_in_world, np.append(cube_pos, 1.0))[:3]
        self.arm = arm_for(cube_in_base[1])
        other = "right" if self.arm == "left" else "left"
        centre, rot, half = sim.task.bin_interior(sim.data)
        floor = centre - rot[:, 2] * half[2]
        rim_z = float(centre[2] + half[2])
        self.waypoints = plan_pick_place(self._ee_pose(self.arm), self._gripper(self.arm),
                                         cube_pos, cube_rot, floor, rim_z, self.params)
        self._idle = (self._ee_pose(other), self._gripper(other))
        self._t0 = sim.time

    @property
    def duration(self) -> float:
        return self.waypoints[-1].time if self.waypoints else 0.0

    def phase(self, t: float | None = None) -> str:
        t = self.sim.time if t is None else t
        return sample_plan(self.waypoints, t - self._t0)[2]

    # --- chunks ---
    def _sample(self, t: float):
        """(pose, gripper, phase) of the plan at episode time t; subclasses change the timing."""
        return sample_plan(self.waypoints, t)

    def chunk(self, horizon: int = 30, step_dt: float = 1.0 / 30.0) -> ExpertChunk:
        from xr1_policy_node.kinematics.codec import ChunkTargets

        if not self.waypoints or self._idle is None:
            raise RuntimeError(f"{type(self).__name__}.reset() was not called for this episode")
        q_ref = self.sim.joint_positions()
        t = self.sim.time
        world_to_base = np.linalg.inv(self._base_T(q_ref))
        other = "right" if self.arm == "left" else "left"
        ee = {self.arm: np.empty((horizon, 4, 4)), other: np.empty((horizon, 4, 4))}
        grip = {self.arm: np.empty(horizon), other: np.full(horizon, self._idle[1])}
        for i in range(horizon):
            pose, g, _ = self._sample(t + (i + 1) * step_dt - self._t0)
            for arm, p in ((self.arm, pose), (other, self._idle[0])):
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = p.rot, p.pos
                ee[arm][i] = world_to_base @ T
            grip[self.arm][i] = g
        targets = ChunkTargets(horizon=horizon, ee=ee, gripper=grip,
                               base_twist=np.zeros((horizon, 3)))
        actions = self.codec.encode(targets, q_ref)
        return ExpertChunk(actions, q_ref, t, step_dt, self.phase(t + step_dt))
