"""Run the scripted expert on the sim core directly (no ROS): chunk -> IK -> trajectory.

Each replan period the expert emits a chunk from the current state, the solver turns it into
joint waypoints, and the whole chunk goes to the sim as one multi-point JointTrajectory (the
follower interpolates it), replaced by the next chunk after `replan` steps, like a chunked
policy executed open loop between inferences.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_bridge.commands import TrajectoryPoint
from sim_bridge.expert import ScriptedExpert
from sim_bridge.sim import SimCore
from sim_bridge.task import Milestones


@dataclass(frozen=True)
class EpisodeResult:
    episode_id: int
    target: str
    arm: str
    success: bool
    milestones: Milestones
    sim_time: float  # s from reset to the end of the run
    chunks: int


def run_expert_episode(sim: SimCore, expert: ScriptedExpert, solver: object,
                       horizon: int = 30, replan: int = 10, step_dt: float = 1.0 / 30.0,
                       settle: float = 1.0, stop_phase: str | None = None) -> EpisodeResult:
    """One episode from the sim's current reset state; stops `settle` s after success.

    solver: the kinematics ChunkSolver (what the policy node runs), or anything with
    `solve(actions, reference_q, warm_q)` giving (H, n) joint positions.

    stop_phase: stop (the robot then holds) as soon as the plan enters this phase.
    """
    expert.reset()
    t0 = sim.time
    names = list(sim.index.position_joints)
    cols = np.flatnonzero(sim.index.position_mask)
    warm = sim.joint_positions()
    steps = max(1, round(replan * step_dt / sim.control_dt))
    chunks = 0
    m = sim.task.milestones
    success_at = None
    while sim.time - t0 < expert.duration + 2.0:
        if stop_phase is not None and expert.phase() == stop_phase:
            sim.follower.hold()
            break
        chunk = expert.chunk(horizon, step_dt)
        q = solver.solve(chunk.actions, chunk.reference_q, warm)
        q = getattr(q, "positions", q)  # kinematics ChunkSolver returns a JointChunk
        points = [TrajectoryPoint(list(q[i, cols]), (), (), (i + 1) * step_dt)
                  for i in range(horizon)]
        if sim.submit_trajectory(names, points) is None:
            raise RuntimeError(f"expert trajectory rejected: {sim.rejections.last_reason}")
        chunks += 1
        for _ in range(steps):
            m = sim.step_control()
        warm = q[min(replan, horizon) - 1]
        if m.placed and success_at is None:
            success_at = sim.time
        if success_at is not None and sim.time - success_at >= settle:
            break
    spec = sim.spec
    assert spec is not None
    return EpisodeResult(spec.episode_id, spec.target, expert.arm, m.success, m,
                         sim.time - t0, chunks)
