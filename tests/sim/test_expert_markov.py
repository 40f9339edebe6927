"""The Markov expert: every chunk a function of the measured state (no clock, no catch-up).

The node hands the model the committed actions of the executing chunk as a clean prefix; for
training data to show the model such prefixes, the expert's next chunk must start where the
executing one goes. Measured here through the node's IK and the sim's follower.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sim_bridge.commands import TrajectoryPoint
from sim_bridge.config import load_config
from sim_bridge.sim import SimCore
from xr1_policy_node.kinematics import ChunkSolver
from xr1_policy_node.sim_loop.expert_linear import LinearExpert
from xr1_policy_node.sim_loop.expert_markov import MarkovExpert, rollout

H, DT, REPLAN, PREFIX = 30, 1.0 / 30.0, 10, 6


@pytest.fixture(scope="module")
def sim():
    # config/sim.yaml: the full task's randomisation
    return SimCore(dataclasses.replace(load_config("config/sim.yaml"), cameras_enabled=False,
                                       seed=5))


def test_rollout_is_a_flow_replanning_from_step_m_gives_the_same_tail(sim):
    sim.reset()
    ex = MarkovExpert(sim)
    ex.reset()
    pose, grip = ex.measured()
    poses, grips, ks = rollout(ex.segments, 0, pose, grip, 3 * H, DT)
    for m in (5, 17, 40):
        again, g2, k2 = rollout(ex.segments, ks[m - 1], poses[m - 1], grips[m - 1], H, DT)
        for a, b in zip(again, poses[m:m + H], strict=True):
            np.testing.assert_allclose(a.pos, b.pos, atol=1e-12)
            np.testing.assert_allclose(a.rot, b.rot, atol=1e-12)
        np.testing.assert_allclose(g2, grips[m:m + H], atol=1e-12)
    assert len(set(ks)) > 1  # the rollout passed at least one goal


def test_a_chunk_depends_on_the_state_not_on_the_clock(sim):
    def chunks_one_second_apart(expert):
        sim.reset()
        expert.reset()
        first = expert.chunk(H, DT).actions
        sim.follower.hold()
        for _ in range(round(1.0 / sim.control_dt)):
            sim.step_control()  # the robot holds at home: the state does not change
        return first, expert.chunk(H, DT).actions

    a, b = chunks_one_second_apart(MarkovExpert(sim))
    np.testing.assert_allclose(a, b, atol=1e-6)
    a, b = chunks_one_second_apart(LinearExpert(sim))
    assert np.abs(a - b).max() > 0.01  # the timed plan ran on without the robot


def test_next_chunk_starts_where_the_committed_prefix_goes(sim):
    """Execute each chunk for REPLAN steps (the node's IK, the sim's follower), then compare
    the next chunk's first PREFIX actions with the executing chunk's committed ones, re-expressed
    relative to the new state as the node does. They differ by how far the robot lags the
    chunk: measured p50 1.6 mm, p90 3 mm, max 2 cm (where a via point is passed on the measured
    state a little before the rollout would)."""
    ex = MarkovExpert(sim)
    codec, solver = ex.codec, ChunkSolver(ex.codec.desc)
    names = list(sim.index.position_joints)
    cols = np.flatnonzero(sim.index.position_mask)
    errors, placed = [], 0
    for _ in range(2):
        sim.reset()
        ex.reset()
        warm, prev = sim.joint_positions(), None
        for _ in range(60):
            chunk = ex.chunk(H, DT)
            if prev is not None:
                committed = codec.encode(codec.decode(prev.actions[REPLAN:REPLAN + PREFIX],
                                                      prev.reference_q), chunk.reference_q)
                sl = codec.layout.find("ee_delta_pos", ex.arm).slice
                errors.append(np.abs(committed[:, sl] - chunk.actions[:PREFIX, sl]).max())
            q = solver.solve(chunk.actions, chunk.reference_q, warm).positions
            sim.submit_trajectory(names, [TrajectoryPoint(list(q[i, cols]), (), (), (i + 1) * DT)
                                          for i in range(H)])
            for _ in range(round(REPLAN * DT / sim.control_dt)):
                sim.step_control()
            warm, prev = q[REPLAN - 1], chunk
            if sim.task.milestones.placed:
                placed += 1
                break
    e = np.array(errors)
    assert placed == 2
    assert np.median(e) < 0.003 and np.percentile(e, 90) < 0.006 and e.max() < 0.03, \
        np.percentile(e, [50, 90, 100])
