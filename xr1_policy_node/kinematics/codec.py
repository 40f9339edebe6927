"""ActionCodec: the policy's action vectors <-> per-step targets, anchored to the reference state.

Every action of a chunk is relative to the chunk's reference state (the state of the observation
it was computed from): T_target,i = T_ref a_i, never cumulative. Decoding needs only the
reference state, so it gives the same targets however far the robot has moved since.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from .description import RobotDescription
from .joint_state import JointInput, joint_vector
from .robot_model import RobotModel
from .rotations import (
    RotationError,
    exp_so3,
    inv_T,
    log_so3,
    make_T,
    matrix_from_rot6d,
    rot6d_from_matrix,
)


class ActionShapeError(ValueError):
    """An action array that does not match the layout (not (H, D))."""


@dataclass
class ChunkTargets:
    """Decoded targets of one chunk, all in the base frame, one row per chunk step.

    ee: arm -> (H, 4, 4) unified-EE-frame poses (arms whose entries are masked are absent).
    gripper: arm -> (H,) finger opening in m. joints: joint -> (H,) absolute positions (reference
    + delta for joint_delta, as given for joint_abs). base_twist: (H, 3) vx, vy, wz in the base frame, or None when masked.
    reference_ee: arm -> (4, 4) the reference poses the chunk is anchored to.
    issues: reason -> count of what decode had to repair (non-finite values held, rot6d
    renormalised, invalid rotations held); empty when the chunk was clean.
    """

    horizon: int
    ee: dict[str, np.ndarray] = field(default_factory=dict)
    gripper: dict[str, np.ndarray] = field(default_factory=dict)
    joints: dict[str, np.ndarray] = field(default_factory=dict)
    base_twist: np.ndarray | None = None
    reference_ee: dict[str, np.ndarray] = field(default_factory=dict)
    issues: dict[str, int] = field(default_factory=dict)


class ActionCodec:
    """decode / encode action chunks and build the policy's state vector for one robot."""

    def __init__(self, desc: RobotDescription, model: RobotModel | None = None) -> None:
        self.desc = desc
        self.layout = desc.action_layout
        self.model = model or RobotModel(desc)

    # -- decode ---------------------------------------------------------------------------------
    def decode(self, actions: np.ndarray, reference_q: JointInput) -> ChunkTargets:
        """(H, D) actions relative to reference_q -> ChunkTargets.

        Bad values never propagate: a non-finite or invalid entry at step i holds that part's
        previous target (the reference at step 0; zero twist for the base) and is counted in
        `issues`. A wrong shape raises ActionShapeError; a bad reference_q raises JointStateError.
        """
        a = np.asarray(actions, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != self.layout.dim or a.shape[0] < 1:
            raise ActionShapeError(f"actions have shape {a.shape}, expected (H >= 1, "
                                   f"{self.layout.dim}) for action layout v{self.layout.version} "
                                   f"({self.layout.rotation})")
        q_ref = joint_vector(self.desc, reference_q)
        H = a.shape[0]
        issues: Counter[str] = Counter()
        ref_ee = self.model.ee_poses(q_ref)
        out = ChunkTargets(horizon=H, reference_ee=ref_ee)
        finite = np.isfinite(a)
        L = self.layout
        for arm in self.desc.arms:
            pos_e, rot_e = L.find("ee_delta_pos", arm), L.find("ee_delta_rot", arm)
            if pos_e is None or rot_e is None or (pos_e.masked and rot_e.masked):
                continue
            T_ref = ref_ee[arm]
            Ts = np.empty((H, 4, 4))
            prev = T_ref
            for i in range(H):
                dp = a[i, pos_e.slice] if not pos_e.masked else np.zeros(3)
                if not pos_e.masked and not finite[i, pos_e.slice].all():
                    issues[f"nonfinite:{pos_e.name}"] += 1
                    Ts[i] = prev
                    continue
                if rot_e.masked:
                    R = np.eye(3)
                else:
                    R = self._rotation(a[i, rot_e.slice], finite[i, rot_e.slice].all(),
                                       rot_e.name, issues)
                    if R is None:
                        Ts[i] = prev
                        continue
                Ts[i] = T_ref @ make_T(R, dp)
                prev = Ts[i]
            out.ee[arm] = Ts
        for e in L.entries:
            if e.masked:
                continue
            if e.kind == "gripper_abs":
                arm = next((k for k, s in self.desc.arms.items() if s.gripper == e.joint), e.joint)
                out.gripper[arm] = self._held(a[:, e.start], q_ref[self.desc.index(e.joint)],
                                              e.name, issues)
            elif e.kind == "gripper_delta":  # the release's grippers: a change from the reference
                arm = next((k for k, s in self.desc.arms.items() if s.gripper == e.joint), e.joint)
                ref = q_ref[self.desc.index(e.joint)]
                out.gripper[arm] = self._held(a[:, e.start] + ref, ref, e.name, issues)
            elif e.kind in ("joint_delta", "joint_abs"):
                j = e.joint
                ref = q_ref[self.desc.index(j)]
                target = a[:, e.start] + ref if e.kind == "joint_delta" else a[:, e.start]
                out.joints[j] = self._held(target, ref, e.name, issues)
            elif e.kind == "base_vel":
                tw = a[:, e.slice].copy()
                bad = ~finite[:, e.slice].all(axis=1)
                if bad.any():
                    issues[f"nonfinite:{e.name}"] += int(bad.sum())
                    tw[bad] = 0.0
                out.base_twist = tw
        out.issues = dict(issues)
        return out

    def _rotation(self, r: np.ndarray, finite: bool, name: str,
                  issues: Counter[str]) -> np.ndarray | None:
        if not finite:
            issues[f"nonfinite:{name}"] += 1
            return None
        if self.layout.rotation == "axis_angle":
            return exp_so3(r)
        try:
            R, normalised = matrix_from_rot6d(r)
        except RotationError:
            issues[f"invalid_rotation:{name}"] += 1
            return None
        if not normalised:
            issues[f"rot6d_not_normalised:{name}"] += 1
        return R

    @staticmethod
    def _held(x: np.ndarray, first: float, name: str, issues: Counter[str]) -> np.ndarray:
        """Replace non-finite values by the previous finite one (`first` before any)."""
        x = np.array(x, dtype=np.float64)
        bad = ~np.isfinite(x)
        if bad.any():
            issues[f"nonfinite:{name}"] += int(bad.sum())
            prev = first
            for i in range(len(x)):
                if bad[i]:
                    x[i] = prev
                prev = x[i]
        return x

    # -- encode ---------------------------------------------------------------------------------
    def encode(self, targets: ChunkTargets, reference_q: JointInput) -> np.ndarray:
        """The inverse of decode: targets -> (H, D) actions relative to reference_q.

        Masked entries and parts missing from `targets` are written as 0.
        """
        q_ref = joint_vector(self.desc, reference_q)
        H = targets.horizon
        a = np.zeros((H, self.layout.dim))
        ref_ee = self.model.ee_poses(q_ref)
        for e in self.layout.entries:
            if e.masked:
                continue
            if e.kind in ("ee_delta_pos", "ee_delta_rot") and e.arm in targets.ee:
                inv_ref = inv_T(ref_ee[e.arm])
                for i in range(H):
                    D = inv_ref @ targets.ee[e.arm][i]
                    if e.kind == "ee_delta_pos":
                        a[i, e.slice] = D[:3, 3]
                    elif self.layout.rotation == "axis_angle":
                        a[i, e.slice] = log_so3(D[:3, :3])
                    else:
                        a[i, e.slice] = rot6d_from_matrix(D[:3, :3])
            elif e.kind in ("gripper_abs", "gripper_delta"):
                arm = next((k for k, s in self.desc.arms.items() if s.gripper == e.joint), e.joint)
                if arm in targets.gripper:
                    ref = q_ref[self.desc.index(e.joint)] if e.kind == "gripper_delta" else 0.0
                    a[:, e.start] = targets.gripper[arm] - ref
            elif e.kind in ("joint_delta", "joint_abs") and e.joint in targets.joints:
                ref = q_ref[self.desc.index(e.joint)] if e.kind == "joint_delta" else 0.0
                a[:, e.start] = targets.joints[e.joint] - ref
            elif e.kind == "base_vel" and targets.base_twist is not None:
                a[:, e.slice] = targets.base_twist
        return a

    # -- state ----------------------------------------------------------------------------------
    @property
    def state_dim(self) -> int:
        return self.desc.state_layout.dim

    def state_vector(self, q: JointInput) -> np.ndarray:
        """(S,) the policy's state input for joint state q (state_layout of robot.yaml)."""
        qv = joint_vector(self.desc, q)
        ee = self.model.ee_poses(qv)
        s = np.zeros(self.desc.state_layout.dim)
        for e in self.desc.state_layout.entries:
            if e.kind == "ee_pos":
                s[e.slice] = ee[e.arm][:3, 3]
            elif e.kind == "ee_rot6d":
                s[e.slice] = rot6d_from_matrix(ee[e.arm][:3, :3])
            elif e.kind == "ee_axis_angle":
                s[e.slice] = log_so3(ee[e.arm][:3, :3])
            elif e.kind == "zero":
                continue
            else:
                s[e.slice] = qv[self.desc.indices(e.joints)]
        return s
