"""ChunkSolver: a whole action chunk -> joint waypoints, in sequence, each step warm-starting the
next. decode (anchored to the reference state) -> EE target clamps -> per-arm IK -> joint clamps.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .codec import ActionCodec, ActionShapeError
from .description import RobotDescription
from .ik import ArmIK
from .joint_state import JointInput, JointStateError, joint_vector
from .robot_model import RobotModel
from .safety import ClampCounter, EETargetLimiter


@dataclass
class JointChunk:
    """positions: (H, n) joint targets in joint_order (base columns hold warm_q's base pose;
    the base moves by base_twist (H, 3), base frame). Per arm and step: ik_converged (bool),
    ik_pos_err (m), ik_rot_err (rad). clamps: reason -> count; issues: what decode repaired.
    fault: non-empty when the chunk could not be used at all; positions then hold warm_q."""

    positions: np.ndarray
    base_twist: np.ndarray
    ik_converged: dict[str, np.ndarray] = field(default_factory=dict)
    ik_pos_err: dict[str, np.ndarray] = field(default_factory=dict)
    ik_rot_err: dict[str, np.ndarray] = field(default_factory=dict)
    clamps: dict[str, int] = field(default_factory=dict)
    issues: dict[str, int] = field(default_factory=dict)
    fault: str = ""

    @property
    def horizon(self) -> int:
        return len(self.positions)

    @property
    def ok(self) -> bool:
        """No fault and every IK step converged."""
        return not self.fault and all(bool(c.all()) for c in self.ik_converged.values())

    @property
    def clamp_counts(self) -> np.ndarray:
        """Counts of `clamps` as an array (np.sum gives the total)."""
        return np.array(list(self.clamps.values()), dtype=int)

    @property
    def ik_status(self) -> dict[str, list[str]]:
        return {a: ["converged" if c else "best_effort" for c in v]
                for a, v in self.ik_converged.items()}


class ChunkSolver:
    """solve(actions (H, D), reference_q, warm_q) -> JointChunk.

    posture: "home" (default; pulls the arms' redundant DoF toward robot.yaml home with
    ik.posture_weight), "warm" (toward the warm start) or None.
    """

    def __init__(self, desc: RobotDescription, model: RobotModel | None = None,
                 posture: str | None = "home") -> None:
        if posture not in ("home", "warm", None):
            raise ValueError(f"posture {posture!r}: expected 'home', 'warm' or None")
        self.desc = desc
        self.model = model or RobotModel(desc)
        self.codec = ActionCodec(desc, self.model)
        self.ik = {a: ArmIK(desc, a, self.model) for a in desc.arms}
        self.limiter = EETargetLimiter(desc.safety)
        self.posture = posture
        self._pidx = desc.indices(desc.position_joints)
        self._lo = np.array(desc.limits.lower)
        self._hi = np.array(desc.limits.upper)

    def solve(self, actions: np.ndarray, reference_q: JointInput,
              warm_q: JointInput) -> JointChunk:
        """Joint waypoints for every chunk step. Never raises for bad actions or a bad
        reference state (the chunk holds warm_q with `fault` saying why); raises
        JointStateError only when warm_q itself is unusable (there is nothing to hold)."""
        warm = joint_vector(self.desc, warm_q)
        try:
            targets = self.codec.decode(actions, reference_q)
        except (ActionShapeError, JointStateError) as exc:
            return self._hold(warm, actions, str(exc))
        H = targets.horizon
        counter = ClampCounter()
        ee = {a: self.limiter.clamp(a, T, targets.reference_ee[a], counter)
              for a, T in targets.ee.items()}
        positions = np.empty((H, self.desc.n))
        conv = {a: np.zeros(H, dtype=bool) for a in ee}
        perr = {a: np.zeros(H) for a in ee}
        rerr = {a: np.zeros(H) for a in ee}
        q = np.clip(warm, self._lo, self._hi)
        q[self.model.base_cols] = warm[self.model.base_cols]
        post = {a: (np.array(self.desc.home[ik.cols]) if self.posture == "home"
                    else q[ik.cols].copy() if self.posture == "warm" else None)
                for a, ik in self.ik.items()}
        for i in range(H):
            for j, v in targets.joints.items():
                q[self.desc.index(j)] = v[i]
            for a, g in targets.gripper.items():
                q[self.desc.index(self.desc.arms[a].gripper)] = g[i]
            p = q[self._pidx]
            hit = (p < self._lo[self._pidx]) | (p > self._hi[self._pidx])
            for k in np.flatnonzero(hit):
                counter[f"joint_limit:{self.desc.position_joints[k]}"] += 1
            q[self._pidx] = np.clip(p, self._lo[self._pidx], self._hi[self._pidx])
            for a, Ts in ee.items():
                ik = self.ik[a]
                r = ik.solve(Ts[i], q, q[ik.cols], posture=post[a])
                q[ik.cols] = r.q
                conv[a][i], perr[a][i], rerr[a][i] = r.converged, r.pos_err, r.rot_err
                if not r.converged:
                    counter[f"ik_best_effort:{a}"] += 1
            positions[i] = q
        twist = np.zeros((H, 3)) if targets.base_twist is None else targets.base_twist.copy()
        bmax = np.asarray(self.desc.safety.base_vel)
        tc = np.clip(twist, -bmax, bmax)
        if not np.array_equal(tc, twist):
            counter["base_vel"] += int(np.sum(tc != twist))
        return JointChunk(positions=positions, base_twist=tc, ik_converged=conv, ik_pos_err=perr,
                          ik_rot_err=rerr, clamps=dict(counter), issues=targets.issues)

    def _hold(self, warm: np.ndarray, actions: np.ndarray, reason: str) -> JointChunk:
        a = np.asarray(actions)
        H = int(a.shape[0]) if a.ndim >= 1 and a.shape[0] > 0 else 1
        q = np.clip(warm, self._lo, self._hi)
        q[self.model.base_cols] = warm[self.model.base_cols]
        return JointChunk(positions=np.tile(q, (H, 1)), base_twist=np.zeros((H, 3)),
                          fault=reason)
