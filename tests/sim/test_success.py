"""The success detector and milestones on hand-placed states."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from sim_bridge.config import SimConfig
from sim_bridge.expert import ScriptedExpert
from sim_bridge.expert_run import run_expert_episode
from sim_bridge.sim import SimCore
from sim_bridge.task import Milestones
from xr1_policy_node.kinematics import ChunkSolver


def place_cube(sim: SimCore, color: str, xyz, vel=(0, 0, 0)) -> None:
    a = sim.task._cube_qadr[color]
    d = sim.task._cube_dadr[color]
    sim.data.qpos[a:a + 3] = xyz
    sim.data.qpos[a + 3:a + 7] = (1, 0, 0, 0)
    sim.data.qvel[d:d + 6] = 0
    sim.data.qvel[d:d + 3] = vel
    mujoco.mj_forward(sim.model, sim.data)


@pytest.fixture
def sim() -> SimCore:
    s = SimCore(SimConfig(cameras_enabled=False))
    s.reset(seed=3, target="red")
    return s


def bin_floor(sim: SimCore) -> np.ndarray:
    centre, rot, half = sim.task.bin_interior(sim.data)
    return centre - rot[:, 2] * half[2]


def test_cube_resting_in_the_bin_is_a_success(sim: SimCore):
    floor = bin_floor(sim)
    place_cube(sim, "red", floor + [0.02, -0.03, sim.task.cube_half + 0.001])
    sim.run_for(0.5)
    assert sim.task.is_success(sim.data)
    assert sim.task.milestones.placed and sim.task.milestones.success


def test_negatives(sim: SimCore):
    floor = bin_floor(sim)
    h = sim.task.cube_half
    # the target cube still on the table
    sim.run_for(0.2)
    assert not sim.task.is_success(sim.data)
    # the other cube in the bin does not count for the red one
    place_cube(sim, "green", floor + [0, 0, h + 0.001])
    sim.run_for(0.5)
    assert sim.task.is_success(sim.data, "green") and not sim.task.is_success(sim.data)
    place_cube(sim, "green", (0.45, 0.3, 0.745))
    # just outside the wall, on the table
    centre, _, half = sim.task.bin_interior(sim.data)
    place_cube(sim, "red", (centre[0] + half[0] + 0.03, centre[1], 0.72 + h + 0.001))
    sim.run_for(0.3)
    assert not sim.task.is_success(sim.data)
    # above the bin but high in the air (not inside it)
    place_cube(sim, "red", floor + [0, 0, 0.2])
    assert not sim.task.is_success(sim.data)
    # inside but moving fast (falling into it / bouncing)
    place_cube(sim, "red", floor + [0, 0, h + 0.001], vel=(0, 0, -0.5))
    assert not sim.task.is_success(sim.data)
    assert not sim.task.milestones.placed


def test_a_cube_held_in_the_gripper_inside_the_bin_is_not_a_success():
    """Run the expert and stop it where it would open the gripper: inside the bin, but held."""
    sim = SimCore(SimConfig(cameras_enabled=False, seed=11))
    expert = ScriptedExpert(sim)
    run_expert_episode(sim, expert, ChunkSolver(expert.codec.desc), stop_phase="open")
    sim.run_for(0.5)
    pos, _ = sim.task.cube_pose(sim.data, sim.spec.target)
    centre, rot, half = sim.task.bin_interior(sim.data)
    assert np.all(np.abs(rot.T @ (pos - centre)) <= half)  # inside the bin volume
    assert sim.task.milestones.grasped and sim.task.milestones.lifted
    assert not sim.task.is_success(sim.data)  # but still held
    assert not sim.task.milestones.placed


def test_closest_reach_is_the_latched_minimum_distance_to_the_target_cube(sim: SimCore):
    assert Milestones().closest_reach == float("inf")  # nothing measured yet
    ee = sim.task.ee_positions(sim.data)[0]  # the left EE
    place_cube(sim, "red", ee + (0.0, 0.0, -0.2))
    m = sim.task.update(sim.data)
    assert m.closest_reach <= 0.2 + 1e-6 and not m.reached
    place_cube(sim, "red", ee + (0.0, 0.0, -0.01))
    m = sim.task.update(sim.data)
    assert m.closest_reach == pytest.approx(0.01, abs=1e-6) and m.reached
    place_cube(sim, "red", ee + (0.0, 0.0, -0.3))
    m = sim.task.update(sim.data)
    assert m.closest_reach == pytest.approx(0.01, abs=1e-6)  # kept: the nearest so far
    # not on the topic: the bridge publishes the JSON on change, this changes every tick
    assert "closest_reach" not in json.loads(m.to_json())
