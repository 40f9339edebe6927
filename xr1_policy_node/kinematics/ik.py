"""Per-arm IK: damped least squares / Levenberg-Marquardt on SE(3) with Pinocchio.

Each arm is solved over a reduced model (its 7 joints; everything else locked at 0). The arm's
root (the body its first joint hangs from: waist, torso) moves with torso_lift / waist_yaw, so
a base-frame target is moved into the reduced model's world with
T_red = A(q_lock) A(q)^-1 T, where A(q) is the root joint's pose. Joint limits by an active set
(violating joints are pinned at their limit and the rest re-solved); iterations are bounded and
the result says converged or best effort, with the residual.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .description import IKSpec, RobotDescription
from .robot_model import RobotModel
from .rotations import inv_T

# A step larger than this (rad, per iteration) is scaled down: keeps LM inside the region where
# the linearisation holds when a target is far or near a singularity.
MAX_STEP = 0.5
# Weight of rotation error against position error (m per rad) when picking the best iterate.
ROT_WEIGHT = 0.1
# Unreachable targets: stop when the cost has not dropped by STALL_GAIN for this many iterations.
STALL_GAIN = 1e-3
STALL_ITERATIONS = 3


@dataclass(frozen=True)
class IKResult:
    """q: (7,) arm joints, always within limits. converged: residual within converged_* of IKSpec;
    otherwise best effort (the closest configuration found). pos_err m, rot_err rad."""

    q: np.ndarray
    converged: bool
    pos_err: float
    rot_err: float
    iterations: int

    @property
    def status(self) -> str:
        return "converged" if self.converged else "best_effort"


class ArmIK:
    """IK for one arm of a RobotDescription."""

    def __init__(self, desc: RobotDescription, arm: str, model: RobotModel | None = None,
                 spec: IKSpec | None = None) -> None:
        self.desc, self.arm = desc, arm
        self.full = model or RobotModel(desc)
        self.spec = spec or desc.ik
        fm = self.full.model
        arm_spec = desc.arms[arm]
        self.joints = arm_spec.joints
        self.cols = desc.indices(self.joints)
        arm_ids = [fm.getJointId(j) for j in self.joints]
        lock = [i for i in range(1, fm.njoints) if i not in arm_ids]
        self._q_lock = np.zeros(fm.nq)
        self.model = pin.buildReducedModel(fm, lock, self._q_lock)
        self.data = self.model.createData()
        self.frame = self.model.getFrameId(arm_spec.ee_site)
        # red q index of each arm joint, in self.joints order
        self._red_idx = np.array([self.model.joints[self.model.getJointId(j)].idx_q
                                  for j in self.joints])
        self.lower = np.array(desc.limits.lower[self.cols])
        self.upper = np.array(desc.limits.upper[self.cols])
        self._root = fm.parents[arm_ids[0]]
        fd = fm.createData()
        pin.forwardKinematics(fm, fd, self._q_lock)
        self._A_lock = fd.oMi[self._root].homogeneous.copy()
        self._fd = fd
        self._X_inv = self.full.X_inv[arm]

    def root_pose(self, q: np.ndarray) -> np.ndarray:
        """4x4 pose of the arm's root joint frame in the base frame for joint_order q."""
        pin.forwardKinematics(self.full.model, self._fd, self.full.pin_q(q))
        return self._fd.oMi[self._root].homogeneous

    def to_reduced(self, T_base: np.ndarray, q_body: np.ndarray) -> np.ndarray:
        """A unified-EE target in the base frame -> a site target in the reduced model's world."""
        return self._A_lock @ inv_T(self.root_pose(q_body)) @ T_base @ self._X_inv

    def fk(self, q_arm: np.ndarray) -> np.ndarray:
        """Site pose in the reduced model's world for arm joints q_arm (7,)."""
        pin.framesForwardKinematics(self.model, self.data, self._red_q(q_arm))
        return self.data.oMf[self.frame].homogeneous

    def _red_q(self, q_arm: np.ndarray) -> np.ndarray:
        q = np.zeros(self.model.nq)
        q[self._red_idx] = q_arm
        return q

    def solve(self, T_target: np.ndarray, q_body: np.ndarray, q_warm: np.ndarray,
              posture: np.ndarray | None = None, posture_weight: float | None = None
              ) -> IKResult:
        """Arm joints reaching T_target (4x4 unified EE pose in the base frame).

        q_body: joint_order vector giving the torso / waist (the arm's root pose).
        q_warm: (7,) start (the previous solution). posture: (7,) pulled toward in the null space
        of the task with posture_weight (default IKSpec.posture_weight; 0 disables).
        """
        return self.solve_reduced(self.to_reduced(T_target, q_body), q_warm, posture,
                                  posture_weight)

    def solve_reduced(self, T_goal: np.ndarray, q_warm: np.ndarray,
                      posture: np.ndarray | None = None, posture_weight: float | None = None
                      ) -> IKResult:
        """solve() with the target already in the reduced model's world (site frame)."""
        sp = self.spec
        w_post = sp.posture_weight if posture_weight is None else posture_weight
        M_goal = pin.SE3(T_goal[:3, :3].copy(), T_goal[:3, 3].copy())
        lo, hi = self.lower, self.upper
        q = np.clip(np.asarray(q_warm, dtype=np.float64), lo, hi)
        qr = self._red_q(q)
        ridx = self._red_idx
        best = (np.inf, q.copy(), np.inf, np.inf)
        it = stalled = 0
        for it in range(sp.max_iterations + 1):  # noqa: B007 (it is reported)
            pin.computeJointJacobians(self.model, self.data, qr)  # also forward kinematics
            M = pin.updateFramePlacement(self.model, self.data, self.frame)
            J = pin.getFrameJacobian(self.model, self.data, self.frame, pin.LOCAL)
            dMi = M_goal.actInv(M)  # goal^-1 current; err = 0 at the goal
            err = pin.log6(dMi).vector
            ep = float(np.linalg.norm(M.translation - M_goal.translation))
            er = float(np.linalg.norm(err[3:]))
            cost = ep + ROT_WEIGHT * er
            if cost < best[0] * (1.0 - STALL_GAIN):
                stalled = 0
            else:
                stalled += 1
            if cost < best[0]:
                best = (cost, q.copy(), ep, er)
            if ((ep < sp.tol_pos and er < sp.tol_rot) or it == sp.max_iterations
                    or stalled >= STALL_ITERATIONS):
                break
            # log(dMi exp(J dq)) ~ err + Jlog6(dMi) J dq: the step solves Jt dq = -err (damped)
            Jt = pin.Jlog6(dMi) @ J[:, ridx]
            lam = sp.damping + 1e-3 * float(err @ err)
            dq = self._active_set_step(Jt, -err, q, lam)
            if w_post > 0 and posture is not None:
                dq += self._null_space(Jt, lam, w_post * (np.asarray(posture) - q))
            n = float(np.max(np.abs(dq)))
            if n > MAX_STEP:
                dq *= MAX_STEP / n
            q = np.minimum(np.maximum(q + dq, lo), hi)
            qr[ridx] = q
        _, q, ep, er = best
        ok = ep < sp.converged_pos and er < sp.converged_rot
        return IKResult(q=q, converged=ok, pos_err=ep, rot_err=er, iterations=it)

    def _active_set_step(self, Jt: np.ndarray, b: np.ndarray, q: np.ndarray, lam: float
                         ) -> np.ndarray:
        """Damped least-squares step for Jt dq = b; joints that would cross a limit are pinned
        at it and the others re-solved (active set)."""
        lo, hi = self.lower, self.upper
        A = Jt @ Jt.T
        A.flat[::7] += lam
        dq = Jt.T @ np.linalg.solve(A, b)
        q_new = q + dq
        viol = (q_new < lo) | (q_new > hi)
        if not viol.any():  # the common case: one solve
            return dq
        free = np.ones(len(q), dtype=bool)
        dq = np.zeros(len(q))
        while viol.any():
            idx = np.flatnonzero(free)[viol]
            dq[idx] = np.clip(q_new[viol], lo[idx], hi[idx]) - q[idx]
            free[idx] = False
            if not free.any():
                return dq
            Jf = Jt[:, free]
            A = Jf @ Jf.T
            A.flat[::7] += lam
            dq_f = Jf.T @ np.linalg.solve(A, b - Jt[:, ~free] @ dq[~free])
            q_new = q[free] + dq_f
            viol = (q_new < lo[free]) | (q_new > hi[free])
            dq[free] = dq_f
        return dq

    @staticmethod
    def _null_space(Jt: np.ndarray, lam: float, v: np.ndarray) -> np.ndarray:
        """Project a joint-space pull v into the null space of the (damped) task Jacobian."""
        A = Jt @ Jt.T
        A.flat[::7] += lam
        return v - Jt.T @ np.linalg.solve(A, Jt @ v)
