"""Chunk -> joint waypoints for running the expert on the sim core directly (no ROS).

Decoding is the kinematics ActionCodec's (so the expert's chunks are checked by the decoder
the policy node uses). IK: damped least squares on SE(3) per arm with MuJoCo's site
Jacobian, warm-started from the previous step, joint limits by clipping. It exists because
the kinematics ChunkSolver had not landed when the expert was written; with ChunkSolver the
same `solve(actions, reference_q, warm_q) -> (H, n)` shape applies.
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim_bridge.robot import EE_SITES
from sim_bridge.sim import SimCore


def _rot_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking `current` to `target`."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, (target @ current.T).reshape(-1))
    err = np.empty(3)
    mujoco.mju_quat2Vel(err, quat, 1.0)
    return err


class MujocoChunkIK:
    def __init__(self, sim: SimCore, codec: object, iterations: int = 30,
                 damping: float = 1e-3, tol: float = 1e-5) -> None:
        self.model = sim.model
        self.data = mujoco.MjData(sim.model)  # private: kinematics only, never stepped
        self.codec = codec
        self.index = sim.index
        self.iterations, self.damping, self.tol = iterations, damping, tol
        order = list(sim.index.joint_order)
        self._arm_cols = {arm: np.array([order.index(f"{arm}_arm_joint{k}") for k in range(1, 8)])
                          for arm in EE_SITES}
        self._grip_col = {arm: order.index(f"{arm}_gripper") for arm in EE_SITES}
        self._site = {arm: self.model.site(s).id for arm, s in EE_SITES.items()}
        self.max_error = 0.0  # largest position error (m) of any solved step so far

    def _set_q(self, q: np.ndarray) -> None:
        qq = q.copy()
        qq[self.index.base_cols] = 0.0  # world = base frame, as the codec's targets
        self.data.qpos[self.index.qpos_adr] = qq
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def _solve_arm(self, q: np.ndarray, arm: str, T: np.ndarray) -> np.ndarray:
        cols = self._arm_cols[arm]
        dofs = self.index.dof_adr[cols]
        lo, hi = self.index.lower[cols], self.index.upper[cols]
        sid = self._site[arm]
        jp, jr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        err = np.zeros(6)
        for _ in range(self.iterations):
            self._set_q(q)
            pos = self.data.site_xpos[sid]
            rot = self.data.site_xmat[sid].reshape(3, 3)
            err = np.concatenate([T[:3, 3] - pos, _rot_error(T[:3, :3], rot)])
            if np.linalg.norm(err) < self.tol:
                break
            mujoco.mj_jacSite(self.model, self.data, jp, jr, sid)
            J = np.vstack([jp[:, dofs], jr[:, dofs]])
            dq = J.T @ np.linalg.solve(J @ J.T + self.damping * np.eye(6), err)
            q[cols] = np.clip(q[cols] + dq, lo, hi)
        self.max_error = max(self.max_error, float(np.linalg.norm(err[:3])))
        return q

    def solve(self, actions: np.ndarray, reference_q: np.ndarray,
              warm_q: np.ndarray) -> np.ndarray:
        """(H, n) joint positions in joint_order for the chunk."""
        targets = self.codec.decode(actions, reference_q)
        q = np.asarray(warm_q, dtype=float).copy()
        out = np.empty((targets.horizon, len(q)))
        for i in range(targets.horizon):
            for arm, Ts in targets.ee.items():
                q = self._solve_arm(q, arm, Ts[i])
            for arm, g in targets.gripper.items():
                col = self._grip_col[arm]
                q[col] = np.clip(g[i], self.index.lower[col], self.index.upper[col])
            out[i] = q
        return out
