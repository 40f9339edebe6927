"""The scripted expert on the sim core: chunk -> kinematics ChunkSolver (decode, EE clamps, IK,
joint clamps: the policy node's execution path) -> JointTrajectory -> physics."""

from __future__ import annotations

import numpy as np
import pytest

from sim_bridge.config import SimConfig
from sim_bridge.expert import ScriptedExpert, arm_for
from sim_bridge.expert_run import run_expert_episode
from sim_bridge.sim import SimCore
from xr1_policy_node.kinematics import ChunkSolver


@pytest.fixture(scope="module")
def setup():
    sim = SimCore(SimConfig(cameras_enabled=False, seed=1234))
    expert = ScriptedExpert(sim)
    return sim, expert, CountingSolver(ChunkSolver(expert.codec.desc))


class CountingSolver:
    """ChunkSolver that keeps what it clamped and whether every IK step converged."""

    def __init__(self, solver: ChunkSolver) -> None:
        self.solver = solver
        self.clamps: dict[str, int] = {}
        self.not_ok = 0

    def solve(self, actions, reference_q, warm_q):
        chunk = self.solver.solve(actions, reference_q, warm_q)
        for k, v in chunk.clamps.items():
            self.clamps[k] = self.clamps.get(k, 0) + v
        self.not_ok += not chunk.ok
        return chunk


def test_expert_chunks_are_relative_to_the_reference_state(setup):
    sim, expert, solver = setup
    sim.reset()
    expert.reset()
    chunk = expert.chunk(30, 1 / 30)
    assert chunk.actions.shape == (30, expert.codec.layout.dim)
    np.testing.assert_array_equal(chunk.reference_q, sim.joint_positions())
    # the first action is a small step from the reference, later ones move further away
    pos = expert.codec.layout.find("ee_delta_pos", expert.arm).slice
    steps = np.linalg.norm(chunk.actions[:, pos], axis=1)
    assert steps[0] < 0.01 and steps[-1] > steps[0]
    # decoding what was encoded gives back the plan's targets
    targets = expert.codec.decode(chunk.actions, chunk.reference_q)
    assert set(targets.ee) == {"left", "right"}


def test_expert_places_the_cube_on_each_of_8_seeded_episodes(setup):
    """Eight episodes take both cubes with both arms; each must succeed (deterministic: the
    seed fixes every scene). The success rate over more seeds is `make eval-expert`'s."""
    sim, expert, solver = setup
    results = []
    for _ in range(8):
        sim.reset()
        results.append(run_expert_episode(sim, expert, solver))
    summary = [(r.episode_id, r.target, r.arm, r.success) for r in results]
    assert all(r.success for r in results), summary
    assert {r.target for r in results} == {"red", "green"}
    assert {r.arm for r in results} == {"left", "right"}
    assert all(r.milestones.grasped and r.milestones.lifted for r in results)
    assert sim.rejections.total == 0
    # the expert's chunks are within the safety limits and every IK step converged
    assert solver.clamps == {} and solver.not_ok == 0


def test_the_experts_take_a_cube_with_the_arm_on_its_side():
    assert (arm_for(0.2), arm_for(-0.2), arm_for(0.0)) == ("left", "right", "left")
