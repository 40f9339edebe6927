"""Index maps between the robot's joint order and a compiled MuJoCo model (no ROS).

Names follow docs/ARCHITECTURE.md: one actuator per joint in `joint_order`, named like the
joint; the base joints are velocity-driven, all others position-driven.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import yaml

BASE_JOINTS = ("base_x", "base_y", "base_yaw")
CAMERAS = {  # camera key -> (MJCF camera name, image frame_id)
    "ego": ("ego_camera", "ego_camera_optical_frame"),
    "left_wrist": ("left_wrist_camera", "left_wrist_camera_optical_frame"),
    "right_wrist": ("right_wrist_camera", "right_wrist_camera_optical_frame"),
}
EE_SITES = {"left": "left_ee", "right": "right_ee"}


@dataclass(frozen=True)
class RobotSpec:
    """What the sim needs from robot.yaml: joint order, limits, home posture, base speeds."""

    joint_order: tuple[str, ...]
    lower: dict[str, float]  # position limits (-inf / inf when unbounded)
    upper: dict[str, float]
    velocity: dict[str, float]  # |velocity| limits
    home: dict[str, float]  # start posture; joints not named start at 0
    base_vel: tuple[float, float, float]  # max |vx|, |vy| (m/s), |wz| (rad/s)

    @classmethod
    def load(cls, robot_yaml: Path) -> RobotSpec:
        robot_yaml = Path(robot_yaml)
        if not robot_yaml.is_file():
            raise FileNotFoundError(f"robot description not found: {robot_yaml}")
        doc = yaml.safe_load(robot_yaml.read_text())
        try:
            order = tuple(doc["joint_order"])
            limits = doc["limits"]
            lower, upper, vel = {}, {}, {}
            for name in order:
                entry = limits[name]
                pos = entry.get("pos")
                lower[name] = -np.inf if pos is None else float(pos[0])
                upper[name] = np.inf if pos is None else float(pos[1])
                vel[name] = float(entry.get("vel", np.inf))
            home = {k: float(v) for k, v in (doc.get("home") or {}).items()}
            bv = doc.get("safety", {}).get("base_vel") or [vel[b] for b in BASE_JOINTS]
        except (KeyError, TypeError) as err:
            raise ValueError(f"{robot_yaml}: missing or malformed key {err}") from err
        unknown = sorted(set(home) - set(order))
        if unknown:
            raise ValueError(f"{robot_yaml}: home names joints not in joint_order: {unknown}")
        return cls(order, lower, upper, vel, home, (float(bv[0]), float(bv[1]), float(bv[2])))

    def home_vector(self) -> np.ndarray:
        return np.array([self.home.get(n, 0.0) for n in self.joint_order])


@dataclass(frozen=True)
class RobotIndex:
    """Where each joint of `joint_order` lives in the MuJoCo model."""

    joint_order: tuple[str, ...]
    qpos_adr: np.ndarray  # (n,) into data.qpos
    dof_adr: np.ndarray  # (n,) into data.qvel / qfrc_*
    actuator_id: np.ndarray  # (n,) into data.ctrl
    lower: np.ndarray  # (n,) joint range
    upper: np.ndarray
    position_mask: np.ndarray  # (n,) bool: position-driven (not base)
    base_cols: np.ndarray  # indices of base_x, base_y, base_yaw in joint_order

    @property
    def position_joints(self) -> tuple[str, ...]:
        return tuple(n for n, m in zip(self.joint_order, self.position_mask, strict=True) if m)

    @classmethod
    def build(cls, model: mujoco.MjModel, spec: RobotSpec) -> RobotIndex:
        """Limits are robot.yaml's, intersected with the MJCF joint ranges."""
        joint_order = spec.joint_order
        qadr, dadr, act, lo, hi = [], [], [], [], []
        for name in joint_order:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                raise ValueError(f"robot model has no joint '{name}' (robot.yaml joint_order)")
            aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            if aid < 0:
                raise ValueError(f"robot model has no actuator named '{name}'")
            qadr.append(model.jnt_qposadr[jid])
            dadr.append(model.jnt_dofadr[jid])
            act.append(aid)
            lo_j, hi_j = spec.lower[name], spec.upper[name]
            if model.jnt_limited[jid]:
                lo_j = max(lo_j, float(model.jnt_range[jid, 0]))
                hi_j = min(hi_j, float(model.jnt_range[jid, 1]))
            lo.append(lo_j)
            hi.append(hi_j)
        mask = np.array([n not in BASE_JOINTS for n in joint_order])
        missing = [b for b in BASE_JOINTS if b not in joint_order]
        if missing:
            raise ValueError(f"joint_order lacks the base joints {missing}")
        base_cols = np.array([joint_order.index(b) for b in BASE_JOINTS])
        return cls(tuple(joint_order), np.array(qadr), np.array(dadr), np.array(act),
                   np.array(lo), np.array(hi), mask, base_cols)
