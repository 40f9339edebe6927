"""Pick-and-place task: episode sampling, success detection and milestones (no ROS).

Scene names it relies on (sim_bridge/assets/pick_place.xml): bodies `<color>_cube` with free
joints `<color>_cube_free`, a mocap body `bin` with a box site `bin_interior` whose size is the
interior's half extents, and a site `table_top` on the table surface.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np

from sim_bridge.config import SimConfig
from sim_bridge.phrasings import PHRASINGS
from xr1_policy_node.kinematics.names import CUBE_COLORS, EE_SITES

COLORS = CUBE_COLORS  # the scene's cubes, the targets an episode names


@dataclass(frozen=True)
class ObjectPose:
    x: float  # m, world
    y: float
    yaw: float  # rad


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode: where things are and what to do."""

    episode_id: int
    seed: int
    task: str
    target: str  # color of the cube to place
    instruction: str
    cubes: dict[str, ObjectPose]
    bin_xy: tuple[float, float]

    def to_json(self) -> str:
        d = asdict(self)
        d["target_object"] = f"{self.target}_cube"
        return json.dumps(d, sort_keys=True)


@dataclass
class Milestones:
    """Latched per episode: once reached they stay true."""

    reached: bool = False  # an EE came within reach_distance of the target cube
    grasped: bool = False  # both fingers of one gripper touch the target cube
    lifted: bool = False  # grasped and lifted lift_height above its start
    placed: bool = False  # success: inside the bin, released, at rest
    success: bool = False  # the detector's current (not latched) verdict
    first_success_time: float = field(default=math.nan)
    # m, the nearest either EE came to the target cube so far: how far a failed reach fell short.
    # Left out of the JSON: the bridge publishes on change, and this changes every tick.
    closest_reach: float = field(default=math.inf)

    def to_json(self) -> str:
        d = asdict(self)
        del d["closest_reach"]
        if math.isnan(d["first_success_time"]):
            d["first_success_time"] = None
        return json.dumps(d, sort_keys=True)


def sample_episode(cfg: SimConfig, episode_id: int, seed: int | None = None) -> EpisodeSpec:
    """Deterministic in (seed, episode_id): target, cube poses, bin position."""
    seed = cfg.seed if seed is None else seed
    rng = np.random.default_rng([seed, episode_id])
    target = COLORS[int(rng.integers(len(COLORS)))]
    bin_xy = (cfg.bin_x + float(rng.uniform(-cfg.bin_jitter, cfg.bin_jitter)),
              cfg.bin_y + float(rng.uniform(-cfg.bin_jitter, cfg.bin_jitter)))
    keep_out = cfg.bin_keep_out
    for _ in range(1000):
        poses: dict[str, ObjectPose] = {}
        for color in COLORS:
            poses[color] = ObjectPose(
                float(rng.uniform(cfg.cube_x_min, cfg.cube_x_max)),
                float(rng.uniform(cfg.cube_y_min, cfg.cube_y_max)),
                float(rng.uniform(-cfg.cube_yaw_range, cfg.cube_yaw_range)),
            )
        a, b = poses["red"], poses["green"]
        apart = math.hypot(a.x - b.x, a.y - b.y) >= cfg.cube_min_separation
        clear = all(abs(p.x - bin_xy[0]) > keep_out or abs(p.y - bin_xy[1]) > keep_out
                    for p in poses.values())
        if apart and clear:
            break
    else:
        raise ValueError("sim config: cube ranges leave no room for two cubes and the bin")
    # Its own stream: the phrasing never changes where the cubes are for a seed.
    phrases = PHRASINGS[cfg.phrasings]
    phrase = phrases[int(np.random.default_rng([seed, episode_id, 11]).integers(len(phrases)))]
    instruction = phrase.format(c=target)
    return EpisodeSpec(episode_id, seed, cfg.task, target, instruction, poses, bin_xy)


class PickPlaceTask:
    """Reads the scene, places objects for an episode, and judges success."""

    def __init__(self, model: mujoco.MjModel, cfg: SimConfig) -> None:
        self.model = model
        self.cfg = cfg
        name2id = mujoco.mj_name2id
        obj = mujoco.mjtObj
        self._cube_body = {c: name2id(model, obj.mjOBJ_BODY, f"{c}_cube") for c in COLORS}
        self._cube_qadr = {}
        self._cube_dadr = {}
        for c in COLORS:
            jid = name2id(model, obj.mjOBJ_JOINT, f"{c}_cube_free")
            if jid < 0 or self._cube_body[c] < 0:
                raise ValueError(f"scene lacks body '{c}_cube' with free joint '{c}_cube_free'")
            self._cube_qadr[c] = model.jnt_qposadr[jid]
            self._cube_dadr[c] = model.jnt_dofadr[jid]
        bin_body = name2id(model, obj.mjOBJ_BODY, "bin")
        self._bin_mocap = model.body_mocapid[bin_body] if bin_body >= 0 else -1
        self._bin_site = name2id(model, obj.mjOBJ_SITE, "bin_interior")
        if self._bin_mocap < 0 or self._bin_site < 0:
            raise ValueError("scene lacks mocap body 'bin' with site 'bin_interior'")
        table_site = name2id(model, obj.mjOBJ_SITE, "table_top")
        if table_site < 0:
            raise ValueError("scene lacks site 'table_top'")
        self.table_height = float(model.site_pos[table_site][2])
        self.cube_half = float(model.geom_size[self._cube_geoms("red")[0]][0])
        self._finger_geoms = {side: self._gripper_geoms(side) for side in ("left", "right")}
        self._ee_site = {s: name2id(model, obj.mjOBJ_SITE, EE_SITES[s]) for s in ("left", "right")}
        self._grip_qadr = {
            s: model.jnt_qposadr[name2id(model, obj.mjOBJ_JOINT, f"{s}_gripper")]
            for s in ("left", "right")
        }
        self.spec: EpisodeSpec | None = None
        self.milestones = Milestones()
        self._start_z = 0.0

    def _cube_geoms(self, color: str) -> list[int]:
        body = self._cube_body[color]
        return [g for g in range(self.model.ngeom) if self.model.geom_bodyid[g] == body]

    def _gripper_geoms(self, side: str) -> set[int]:
        """Geoms of the two finger bodies (the bodies of `<side>_gripper` and its mimic)."""
        bodies = set()
        for jn in (f"{side}_gripper", f"{side}_gripper_mimic"):
            jid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, jn)
            if jid >= 0:
                bodies.add(int(self.model.jnt_bodyid[jid]))
        if not bodies:
            raise ValueError(f"robot has no joint '{side}_gripper'")
        return {g for g in range(self.model.ngeom) if int(self.model.geom_bodyid[g]) in bodies}

    # --- episode set-up ---
    def sample(self, episode_id: int, seed: int | None = None,
               target: str | None = None) -> EpisodeSpec:
        """The episode (seed, episode_id) draws; `target` names the cube instead of the draw."""
        spec = sample_episode(self.cfg, episode_id, seed)
        if target is None:
            return spec
        if target not in spec.cubes:
            raise ValueError(f"unknown reset target '{target}' (have {sorted(spec.cubes)})")
        return EpisodeSpec(spec.episode_id, spec.seed, spec.task, target,
                           f"put the {target} cube in the bin", spec.cubes, spec.bin_xy)

    def apply(self, data: mujoco.MjData, spec: EpisodeSpec) -> None:
        """Place bin and cubes (call after mj_resetData, before mj_forward)."""
        z = self.table_height + self.cube_half + 1e-4
        for color, pose in spec.cubes.items():
            a = self._cube_qadr[color]
            data.qpos[a:a + 3] = (pose.x, pose.y, z)
            data.qpos[a + 3:a + 7] = (math.cos(pose.yaw / 2), 0.0, 0.0, math.sin(pose.yaw / 2))
            d = self._cube_dadr[color]
            data.qvel[d:d + 6] = 0.0
        data.mocap_pos[self._bin_mocap][:2] = spec.bin_xy
        self.spec = spec
        self.milestones = Milestones()
        self._start_z = z

    # --- privileged state (used by the expert and the detector) ---
    def cube_pose(self, data: mujoco.MjData, color: str) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), rotation matrix (3, 3)) of a cube, world frame."""
        b = self._cube_body[color]
        return data.xpos[b].copy(), data.xmat[b].reshape(3, 3).copy()

    def bin_interior(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(centre (3,), rotation (3, 3), half extents (3,)) of the bin's interior box."""
        s = self._bin_site
        return (data.site_xpos[s].copy(), data.site_xmat[s].reshape(3, 3).copy(),
                self.model.site_size[s].copy())

    def _touching(self, data: mujoco.MjData, color: str, side: str) -> tuple[bool, bool]:
        """(any finger touches the cube, both fingers touch it)."""
        cube = set(self._cube_geoms(color))
        fingers = self._finger_geoms[side]
        touched_bodies = set()
        for i in range(data.ncon):
            c = data.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if g1 in cube and g2 in fingers:
                touched_bodies.add(int(self.model.geom_bodyid[g2]))
            elif g2 in cube and g1 in fingers:
                touched_bodies.add(int(self.model.geom_bodyid[g1]))
        return bool(touched_bodies), len(touched_bodies) >= 2

    def is_success(self, data: mujoco.MjData, color: str | None = None) -> bool:
        """Cube centre inside the bin interior, no finger touching it, cube at rest."""
        if color is None:
            if self.spec is None:
                return False
            color = self.spec.target
        pos, _ = self.cube_pose(data, color)
        centre, rot, half = self.bin_interior(data)
        local = rot.T @ (pos - centre)
        if np.any(np.abs(local) > half):
            return False
        if any(self._touching(data, color, side)[0] for side in ("left", "right")):
            return False
        d = self._cube_dadr[color]
        return float(np.linalg.norm(data.qvel[d:d + 3])) < self.cfg.rest_speed

    def ee_positions(self, data: mujoco.MjData) -> np.ndarray:
        """(2, 3) world positions of the left and the right EE site (a copy)."""
        return data.site_xpos[[self._ee_site["left"], self._ee_site["right"]]]

    def update(self, data: mujoco.MjData) -> Milestones:
        """Advance the latched milestones from the current state (call after mj_step)."""
        m = self.milestones
        if self.spec is None:
            return m
        color = self.spec.target
        pos, _ = self.cube_pose(data, color)
        for side, ee in zip(("left", "right"), self.ee_positions(data), strict=True):
            dist = float(np.linalg.norm(ee - pos))
            m.closest_reach = min(m.closest_reach, dist)
            if dist < self.cfg.reach_distance:
                m.reached = True
            _, both = self._touching(data, color, side)
            if both:
                m.grasped = True
                if pos[2] > self._start_z + self.cfg.lift_height:
                    m.lifted = True
        m.success = self.is_success(data, color)
        if m.success and not m.placed:
            m.placed = True
            m.first_success_time = float(data.time)
        return m
