"""Forward kinematics of the whole robot with Pinocchio, from joint_order vectors.

EE poses are in the base frame (base_link) and in the unified EE frame: T = T_site X, with X the
per-arm ee_transform of robot.yaml.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .description import RobotDescription


class RobotModel:
    """Pinocchio model of desc.mjcf_path plus the index maps joint_order <-> Pinocchio q."""

    def __init__(self, desc: RobotDescription) -> None:
        self.desc = desc
        self.model = pin.buildModelFromMJCF(str(desc.mjcf_path))
        self.data = self.model.createData()
        m = self.model
        for j in (*desc.joint_order, *desc.mimic_joints):
            jm = m.joints[m.getJointId(j)]
            if m.getJointId(j) >= m.njoints or jm.nq != 1:
                raise ValueError(f"{desc.mjcf_path}: joint {j!r} missing in Pinocchio or not 1-DoF")
        self.q_index = np.array([m.joints[m.getJointId(j)].idx_q for j in desc.joint_order])
        self.mimic = [(m.joints[m.getJointId(mj)].idx_q, desc.index(src), k)
                      for mj, (src, k) in desc.mimic_joints.items()]
        self.base_cols = desc.indices(desc.base_joints)
        self.ee_frame = {a: m.getFrameId(s.ee_site) for a, s in desc.arms.items()}
        self.X = {a: np.array(s.ee_transform) for a, s in desc.arms.items()}
        self.X_inv = {a: np.linalg.inv(x) for a, x in self.X.items()}

    def pin_q(self, q: np.ndarray, base_frame: bool = True) -> np.ndarray:
        """Pinocchio configuration from a joint_order vector (mimic joints filled in).

        base_frame: zero the planar base joints so that world = base_link.
        """
        qq = np.array(q, dtype=np.float64)
        if base_frame:
            qq[self.base_cols] = 0.0
        out = np.zeros(self.model.nq)
        out[self.q_index] = qq
        for iq, src, k in self.mimic:
            out[iq] = k * qq[src]
        return out

    def ee_poses(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """arm -> 4x4 pose of the unified EE frame in the base frame."""
        pin.framesForwardKinematics(self.model, self.data, self.pin_q(q))
        return {a: self.data.oMf[f].homogeneous @ self.X[a] for a, f in self.ee_frame.items()}
