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
        plan = self.start(actions, reference_q, warm_q)
        if isinstance(plan, JointChunk):
            return plan
        plan.advance(plan.horizon)
        return plan.result()

    def start(self, actions: np.ndarray, reference_q: JointInput,
              warm_q: JointInput) -> ChunkPlan | JointChunk:
        """Decode and clamp the whole chunk, solve no step yet: a ChunkPlan that solves its
        steps in order as asked (the first ones can leave before the rest are solved), or the
        holding JointChunk with `fault` when the chunk is unusable."""
        warm = joint_vector(self.desc, warm_q)
        try:
            targets = self.codec.decode(actions, reference_q)
        except (ActionShapeError, JointStateError) as exc:
            return self._hold(warm, actions, str(exc))
        return ChunkPlan(self, targets, warm)

    def _hold(self, warm: np.ndarray, actions: np.ndarray, reason: str) -> JointChunk:
        a = np.asarray(actions)
        H = int(a.shape[0]) if a.ndim >= 1 and a.shape[0] > 0 else 1
        q = np.clip(warm, self._lo, self._hi)
        q[self.model.base_cols] = warm[self.model.base_cols]
        return JointChunk(positions=np.tile(q, (H, 1)), base_twist=np.zeros((H, 3)),
                          fault=reason)


class ChunkPlan:
    """A chunk being solved step by step; `advance(k)` solves up to step k (exclusive),
    `result()` is the JointChunk of the steps solved so far."""

    def __init__(self, solver: ChunkSolver, targets, warm: np.ndarray) -> None:
        s, desc = solver, solver.desc
        self._s, self._targets = solver, targets
        self.horizon = H = targets.horizon
        self._counter = ClampCounter()
        self._ee = {a: s.limiter.clamp(a, T, targets.reference_ee[a], self._counter)
                    for a, T in targets.ee.items()}
        self._positions = np.empty((H, desc.n))
        self._conv = {a: np.zeros(H, dtype=bool) for a in self._ee}
        self._perr = {a: np.zeros(H) for a in self._ee}
        self._rerr = {a: np.zeros(H) for a in self._ee}
        q = np.clip(warm, s._lo, s._hi)
        q[s.model.base_cols] = warm[s.model.base_cols]
        self._q = q
        self._post = {a: (np.array(desc.home[ik.cols]) if s.posture == "home"
                          else q[ik.cols].copy() if s.posture == "warm" else None)
                      for a, ik in s.ik.items()}
        twist = np.zeros((H, 3)) if targets.base_twist is None else targets.base_twist.copy()
        bmax = np.asarray(desc.safety.base_vel)
        self._twist = np.clip(twist, -bmax, bmax)
        if not np.array_equal(self._twist, twist):
            self._counter["base_vel"] += int(np.sum(self._twist != twist))
        self.solved = 0

    def advance(self, k: int) -> None:
        s, desc, q, c = self._s, self._s.desc, self._q, self._counter
        pidx, lo, hi = s._pidx, s._lo[s._pidx], s._hi[s._pidx]
        for i in range(self.solved, min(k, self.horizon)):
            for j, v in self._targets.joints.items():
                q[desc.index(j)] = v[i]
            for a, g in self._targets.gripper.items():
                q[desc.index(desc.arms[a].gripper)] = g[i]
            p = q[pidx]
            hit = (p < lo) | (p > hi)
            for n in np.flatnonzero(hit):
                c[f"joint_limit:{desc.position_joints[n]}"] += 1
            q[pidx] = np.clip(p, lo, hi)
            for a, Ts in self._ee.items():
                ik = s.ik[a]
                r = ik.solve(Ts[i], q, q[ik.cols], posture=self._post[a])
                q[ik.cols] = r.q
                self._conv[a][i], self._perr[a][i], self._rerr[a][i] = (r.converged, r.pos_err,
                                                                       r.rot_err)
                if not r.converged:
                    c[f"ik_best_effort:{a}"] += 1
            self._positions[i] = q
            self.solved = i + 1

    def result(self) -> JointChunk:
        n = self.solved
        return JointChunk(positions=self._positions[:n].copy(), base_twist=self._twist.copy(),
                          ik_converged={a: v[:n].copy() for a, v in self._conv.items()},
                          ik_pos_err={a: v[:n].copy() for a, v in self._perr.items()},
                          ik_rot_err={a: v[:n].copy() for a, v in self._rerr.items()},
                          clamps=dict(self._counter), issues=self._targets.issues)
