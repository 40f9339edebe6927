"""Index maps between the robot's joint order and a compiled MuJoCo model (no ROS).

Names follow docs/ARCHITECTURE.md: one actuator per joint in `joint_order`, named like the
joint; the base joints are velocity-driven, all others position-driven.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from xr1_policy_node.kinematics.description import RobotDescription
from xr1_policy_node.kinematics.names import BASE_JOINTS


@dataclass(frozen=True)
class RobotSpec:
    """What the sim needs from robot.yaml: joint order, limits, home posture, base speeds
    (safety.base_vel), taken from its RobotDescription."""

    joint_order: tuple[str, ...]
    lower: dict[str, float]  # position limits (-inf / inf when unbounded)
    upper: dict[str, float]
    velocity: dict[str, float]  # |velocity| limits
    home: dict[str, float]  # start posture of every joint (0 where robot.yaml's home omits it)
    base_vel: tuple[float, float, float]  # max |vx|, |vy| (m/s), |wz| (rad/s)

    @classmethod
    def load(cls, robot_yaml: Path) -> RobotSpec:
        """robot.yaml read by the one parser, RobotDescription.load (it cross-checks the MJCF;
        a missing file or a bad key raises DescriptionError naming the file and the key)."""
        return cls.from_description(RobotDescription.load(robot_yaml))

    @classmethod
    def from_description(cls, desc: RobotDescription) -> RobotSpec:
        order = desc.joint_order
        lim = desc.limits
        bv = desc.safety.base_vel
        return cls(order,
                   {n: float(v) for n, v in zip(order, lim.lower, strict=True)},
                   {n: float(v) for n, v in zip(order, lim.upper, strict=True)},
                   {n: float(v) for n, v in zip(order, lim.vel, strict=True)},
                   {n: float(v) for n, v in zip(order, desc.home, strict=True)},
                   (float(bv[0]), float(bv[1]), float(bv[2])))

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
