"""The handover task (`task: handover`): the whole robot in one episode (no ROS).

The robot starts `base_start_x_*` m back from the table at a random heading, so it must drive
before either arm can reach. Both cubes lie on one side of the table (the target's side, drawn
per episode); the bin stands on the other side, beyond the reach of the arm on the cube's side
(tests/sim/test_whole_task.py checks that with the IK). So the cube goes from one gripper to the
other in the air before it is placed: a moment where both grippers hold it.

Milestones (latched per episode, on /sim/milestones with the pick-and-place ones):
  arrived      the base footprint within `arrive_distance` of the table, heading within
               `arrive_yaw` of facing it
  grasped      both fingers of one gripper on the target cube (as in pick_place)
  both_held    both fingers of both grippers on it at once
  handed_over  after both_held: held by the other gripper alone, the first one off it, the
               cube lifted above the table
  placed       the pick-and-place detector: in the bin, released, at rest
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from sim_bridge.config import SimConfig
from sim_bridge.keep_out import Footprint
from sim_bridge.phrasings import PHRASINGS
from sim_bridge.task import COLORS, EpisodeSpec, Milestones, ObjectPose, PickPlaceTask
from xr1_policy_node.kinematics.names import BASE_JOINTS

SIDES = ("left", "right")  # REP-103: +y is left


@dataclass(frozen=True)
class HandoverSpec(EpisodeSpec):
    """An episode of the handover task: also where the base starts and the target's side."""

    base_start: tuple[float, float, float] = (0.0, 0.0, 0.0)  # world x, y (m), yaw (rad)
    side: str = "left"  # the side of the table the cubes lie on (the bin is on the other)


@dataclass
class HandoverMilestones(Milestones):
    arrived: bool = False
    both_held: bool = False
    handed_over: bool = False


def wrap(angle: float) -> float:
    """An angle in [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def sample_handover(cfg: SimConfig, episode_id: int, seed: int | None = None,
                    target: str | None = None) -> HandoverSpec:
    """Deterministic in (seed, episode_id); `target` replaces the drawn colour, nothing else."""
    seed = cfg.seed if seed is None else seed
    rng = np.random.default_rng([seed, episode_id])
    drawn = COLORS[int(rng.integers(len(COLORS)))]
    if target is not None and target not in COLORS:
        raise ValueError(f"unknown reset target '{target}' (have {sorted(COLORS)})")
    target = target or drawn
    side = SIDES[int(rng.integers(2))]
    sign = 1.0 if side == "left" else -1.0
    base = (float(rng.uniform(cfg.base_start_x_min, cfg.base_start_x_max)),
            float(rng.uniform(-cfg.base_start_y_range, cfg.base_start_y_range)),
            float(rng.uniform(-cfg.base_start_yaw_range, cfg.base_start_yaw_range)))
    bin_xy = (cfg.bin_x + float(rng.uniform(-cfg.bin_jitter, cfg.bin_jitter)),
              -sign * (abs(cfg.bin_y) + float(rng.uniform(-cfg.bin_jitter, cfg.bin_jitter))))
    for _ in range(1000):
        poses = {c: ObjectPose(float(rng.uniform(cfg.cube_x_min, cfg.cube_x_max)),
                               sign * float(rng.uniform(cfg.cube_y_min, cfg.cube_y_max)),
                               float(rng.uniform(-cfg.cube_yaw_range, cfg.cube_yaw_range)))
                 for c in COLORS}
        a, b = (poses[c] for c in COLORS)
        if math.hypot(a.x - b.x, a.y - b.y) >= cfg.cube_min_separation:
            break
    else:
        raise ValueError("sim config: cube ranges leave no room for two cubes on one side")
    phrases = PHRASINGS[cfg.phrasings]
    phrase = phrases[int(np.random.default_rng([seed, episode_id, 11]).integers(len(phrases)))]
    return HandoverSpec(episode_id, seed, cfg.task, target, phrase.format(c=target), poses,
                        bin_xy, base, side)


class HandoverTask(PickPlaceTask):
    """PickPlaceTask's scene and detector, a base that starts away from the table, and the
    handover milestones."""

    def __init__(self, model: mujoco.MjModel, cfg: SimConfig) -> None:
        super().__init__(model, cfg)
        self._base_qadr = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)]
                           for j in BASE_JOINTS]
        self.footprint = Footprint.from_model(model)
        self.milestones: HandoverMilestones = HandoverMilestones()
        self.first_arm: str | None = None  # the gripper that grasped the cube first

    def sample(self, episode_id: int, seed: int | None = None,
               target: str | None = None) -> HandoverSpec:
        return sample_handover(self.cfg, episode_id, seed, target)

    def apply(self, data: mujoco.MjData, spec: EpisodeSpec) -> None:
        super().apply(data, spec)
        if isinstance(spec, HandoverSpec):
            data.qpos[self._base_qadr] = spec.base_start
        self.milestones = HandoverMilestones()
        self.first_arm = None

    def base_pose(self, data: mujoco.MjData) -> tuple[float, float, float]:
        x, y, yaw = (float(v) for v in data.qpos[self._base_qadr])
        return x, y, yaw

    def update(self, data: mujoco.MjData) -> HandoverMilestones:
        m = super().update(data)
        assert isinstance(m, HandoverMilestones)
        if self.spec is None:
            return m
        if not m.arrived:
            x, y, yaw = self.base_pose(data)
            m.arrived = bool(abs(wrap(yaw)) <= self.cfg.arrive_yaw
                             and self.footprint.clearance(x, y, yaw) <= self.cfg.arrive_distance)
        color = self.spec.target
        touch = {s: self._touching(data, color, s) for s in SIDES}  # (any finger, both)
        holds = [s for s in SIDES if touch[s][1]]
        if self.first_arm is None and holds:
            self.first_arm = holds[0]
        if len(holds) == 2:
            m.both_held = True
        if m.both_held and self.first_arm is not None and not m.handed_over:
            other = SIDES[1 - SIDES.index(self.first_arm)]
            z = self.cube_pose(data, color)[0][2]
            m.handed_over = bool(touch[other][1] and not touch[self.first_arm][0]
                                 and z > self._start_z + self.cfg.lift_height)
        return m
