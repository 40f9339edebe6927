"""MuJoCo's own forward kinematics, the reference the robot-model tests compare against."""

from __future__ import annotations

import mujoco
import numpy as np


def mujoco_site_pose(model: mujoco.MjModel, names, positions, site: str) -> np.ndarray:  # noqa: ANN001
    """World (= odom) pose of `site` for a joint state (the mimic fingers follow at half)."""
    data = mujoco.MjData(model)
    q = dict(zip(names, positions, strict=True))
    for arm in ("left", "right"):
        q[f"{arm}_gripper_mimic"] = 0.5 * q[f"{arm}_gripper"]
    for name, value in q.items():
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = value
    mujoco.mj_kinematics(model, data)
    s = model.site(site).id
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = data.site_xmat[s].reshape(3, 3), data.site_xpos[s]
    return t
