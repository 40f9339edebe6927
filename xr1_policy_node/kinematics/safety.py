"""Safety clamps of the kinematics layer; every clamp is counted by reason, never silent.

Two places:
- EETargetLimiter, on a chunk's EE targets before IK: workspace box (base frame) and a maximum
  EE step (translation, rotation) between consecutive chunk steps (step 0 against the reference
  pose the chunk is anchored to).
- SafetyGuard, on every control-tick command after the smoother: non-finite values (hold the
  last good command), joint position limits (ruckig does not guarantee them), per-joint velocity
  caps, the position step a tick may take at that velocity, and base twist caps.
"""

from __future__ import annotations

from collections import Counter
from typing import NamedTuple

import numpy as np

from .description import RobotDescription, SafetySpec
from .rotations import exp_so3, log_so3


class SafetyError(RuntimeError):
    """No safe command can be produced (nothing finite to hold)."""


class ClampCounter(Counter):
    """reason -> count. Reasons look like "joint_limit:left_arm_joint4" or "workspace:left"."""

    @property
    def total(self) -> int:
        return int(sum(self.values()))


class EETargetLimiter:
    """Clamps (H, 4, 4) EE targets of one arm to the workspace box and the per-step limits.

    The box stops motion that goes further out; it never pulls an arm somewhere else. Per axis
    the bound is the box widened to the previous target (the reference pose at step 0): an arm
    already outside may stay where it is or come back in, but not go further out (as MoveIt
    Servo halts toward a limit). Clamping into the box instead moved still arms by up to 15 cm.
    """

    def __init__(self, spec: SafetySpec) -> None:
        self.spec = spec

    def clamp(self, arm: str, targets: np.ndarray, reference: np.ndarray,
              counter: ClampCounter) -> np.ndarray:
        sp = self.spec
        out = np.array(targets, dtype=np.float64)
        prev = reference
        for i in range(len(out)):
            T = out[i]
            p = T[:3, 3]
            pc = np.clip(p, np.minimum(sp.workspace_min, prev[:3, 3]),
                         np.maximum(sp.workspace_max, prev[:3, 3]))
            if not np.array_equal(pc, p):
                counter[f"workspace:{arm}"] += 1
                T[:3, 3] = pc
            dp = T[:3, 3] - prev[:3, 3]
            n = float(np.linalg.norm(dp))
            if n > sp.max_ee_step_pos:
                counter[f"ee_step_pos:{arm}"] += 1
                T[:3, 3] = prev[:3, 3] + dp * (sp.max_ee_step_pos / n)
            w = log_so3(prev[:3, :3].T @ T[:3, :3])
            th = float(np.linalg.norm(w))
            if th > sp.max_ee_step_rot:
                counter[f"ee_step_rot:{arm}"] += 1
                T[:3, :3] = prev[:3, :3] @ exp_so3(w * (sp.max_ee_step_rot / th))
            prev = T
        return out


class GuardOutput(NamedTuple):
    positions: np.ndarray  # (n_p,) position-controlled joints, desc.position_joints order
    velocities: np.ndarray  # (n_p,)
    base_twist: np.ndarray  # (3,) vx, vy, wz in the base frame
    clamps: int  # clamps applied to this command (reasons accumulate in SafetyGuard.counts)


class SafetyGuard:
    """check(positions, velocities, base_twist) -> GuardOutput: finite, within limits.

    Works on the position-controlled joints (desc.position_joints). control_dt: the tick period
    in s (default 1 / robot.yaml control.rate_hz); it bounds the position step per tick.
    """

    # slack on the per-tick step so that a command exactly at the velocity limit is not clamped
    STEP_SLACK = 1.05

    def __init__(self, desc: RobotDescription, control_dt: float | None = None) -> None:
        self.desc = desc
        self.joints = desc.position_joints
        lim = desc.limits.select(self.joints)
        self.lower, self.upper, self.vel_max = (np.array(lim.lower), np.array(lim.upper),
                                                np.array(lim.vel))
        self.base_max = np.array(desc.safety.base_vel, dtype=np.float64)
        self.dt = control_dt if control_dt is not None else 1.0 / desc.control.rate_hz
        self.counts = ClampCounter()
        self._last: np.ndarray | None = None

    def reset(self, positions: np.ndarray | None = None) -> None:
        """Forget the last command (or set it to `positions`, e.g. the measured state)."""
        self._last = None if positions is None else np.clip(
            np.asarray(positions, dtype=np.float64), self.lower, self.upper)

    def check(self, positions: np.ndarray, velocities: np.ndarray | None = None,
              base_twist: np.ndarray | None = None) -> GuardOutput:
        pos = np.array(positions, dtype=np.float64)
        n = len(self.joints)
        if pos.shape != (n,):
            raise ValueError(f"positions have shape {pos.shape}, expected ({n},) in "
                             "desc.position_joints order")
        vel = np.zeros(n) if velocities is None else np.array(velocities, dtype=np.float64)
        tw = np.zeros(3) if base_twist is None else np.array(base_twist, dtype=np.float64)
        c = ClampCounter()
        bad = ~np.isfinite(pos)
        if bad.any():
            if self._last is None:
                raise SafetyError(f"non-finite position command for {self._names(bad)} and no "
                                  "previous command to hold")
            c["nonfinite_position"] += int(bad.sum())
            pos[bad] = self._last[bad]
            vel[bad] = 0.0
        badv = ~np.isfinite(vel)
        if badv.any():
            c["nonfinite_velocity"] += int(badv.sum())
            vel[badv] = 0.0
        self._clamp(pos, self.lower, self.upper, "joint_limit", c)
        # at a limit, a velocity pushing further out is cut to 0
        out = ((pos <= self.lower) & (vel < 0)) | ((pos >= self.upper) & (vel > 0))
        if out.any():
            vel[out] = 0.0
        self._clamp(vel, -self.vel_max, self.vel_max, "velocity", c)
        if self._last is not None:
            step = self.vel_max * self.dt * self.STEP_SLACK
            self._clamp(pos, self._last - step, self._last + step, "position_step", c)
        badt = ~np.isfinite(tw)
        if badt.any():
            c["nonfinite_base_twist"] += int(badt.sum())
            tw[badt] = 0.0
        tc = np.clip(tw, -self.base_max, self.base_max)
        if not np.array_equal(tc, tw):
            c["base_vel"] += int(np.sum(tc != tw))
        self._last = pos
        self.counts.update(c)
        return GuardOutput(pos, vel, tc, c.total)

    def _clamp(self, x: np.ndarray, lo: np.ndarray, hi: np.ndarray, reason: str,
               c: ClampCounter) -> None:
        hit = (x < lo) | (x > hi)
        if hit.any():
            for j in np.flatnonzero(hit):
                c[f"{reason}:{self.joints[j]}"] += 1
            np.clip(x, lo, hi, out=x)

    def _names(self, mask: np.ndarray) -> list[str]:
        return [self.joints[i] for i in np.flatnonzero(mask)]
