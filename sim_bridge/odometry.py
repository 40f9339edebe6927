"""Base odometry from the planar base joints (no ROS): REP-105 odom -> base_link.

The sim's base is three joints in series: slide `base_x` and slide `base_y` along the world
axes, then hinge `base_yaw` about z in body `base_link`. The odom frame is the world frame the
robot started in, so odom -> base_link is the pose of body base_link: (x, y) and yaw on top of
the body's fixed offset. Ground truth, as a simulator's base controller can report it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np

from sim_bridge.tf_tree import matrix_to_quat_xyzw
from xr1_policy_node.kinematics.names import BASE_JOINTS


@dataclass(frozen=True)
class Odometry:
    translation: np.ndarray  # (3,) base_link origin in odom [m]
    rotation: np.ndarray  # (4,) quaternion x, y, z, w
    linear: np.ndarray  # (3,) velocity in base_link [m/s] (REP-103: twist in the child frame)
    angular: np.ndarray  # (3,) [rad/s]


class PlanarOdometry:
    """odom -> base body pose and base-frame twist from the base joints' positions/velocities."""

    def __init__(self, model: mujoco.MjModel, base_body: str = "base_link") -> None:
        axes = {}
        for name, kind in zip(BASE_JOINTS, ("slide", "slide", "hinge"), strict=True):
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j < 0 or mujoco.mjtJoint(int(model.jnt_type[j])).name != f"mjJNT_{kind.upper()}":
                raise ValueError(f"base joint {name!r} missing or not a {kind} joint")
            axes[name] = model.jnt_axis[j]
        if not (np.allclose(axes["base_x"], [1, 0, 0]) and np.allclose(axes["base_y"], [0, 1, 0])
                and np.allclose(axes["base_yaw"], [0, 0, 1])):
            raise ValueError(f"base joints are not slide x, slide y, yaw z: {axes}")
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, base_body)
        if body < 0:
            raise ValueError(f"the model has no base body {base_body!r}")
        data = mujoco.MjData(model)
        data.qpos[:] = 0.0
        mujoco.mj_kinematics(model, data)
        if not np.allclose(data.xmat[body].reshape(3, 3), np.eye(3)):
            raise ValueError(f"{base_body!r} is rotated at zero base posture; odom assumes not")
        self.offset = data.xpos[body].copy()  # base_link origin at x = y = yaw = 0

    def __call__(self, position: Mapping[str, float], velocity: Mapping[str, float]) -> Odometry:
        yaw = position["base_yaw"]
        c, s = np.cos(yaw), np.sin(yaw)
        t = self.offset + np.array([position["base_x"], position["base_y"], 0.0])
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        vx, vy = velocity["base_x"], velocity["base_y"]  # world frame (the slides' axes)
        linear = np.array([c * vx + s * vy, -s * vx + c * vy, 0.0])
        return Odometry(t, matrix_to_quat_xyzw(rot), linear, np.array([0.0, 0.0, velocity["base_yaw"]]))
