"""Online trajectory generation with ruckig at the control rate.

Smoother: every position-controlled joint (arms, grippers, torso, waist, head; the
desc.position_joints order), position + velocity + acceleration targets per chunk waypoint,
minimum duration = the time until that waypoint, time synchronisation, velocity / acceleration /
jerk limits from robot.yaml. A new waypoint mid-motion starts from the current state, so the
output stays continuous. BaseSmoother: the base twist through ruckig's velocity interface.

Typical use at 100 Hz with 30 Hz chunk steps: each tick, the next waypoint is the first chunk
step at or after this tick's output time (now + control_dt); when it changes, call
set_waypoint(q_i, v_i, a_i, t_i - now) (so min_duration >= control_dt), then update().
A waypoint reached with velocity and no next one (an underrun) makes the smoother brake.
"""

from __future__ import annotations

import numpy as np
from ruckig import (
    ControlInterface,
    InputParameter,
    OutputParameter,
    Result,
    Ruckig,
    RuckigError,
    Synchronization,
)

from .description import RobotDescription

# Targets are kept strictly inside the limits: ruckig rejects a target state at a limit.
TARGET_MARGIN = 0.99
# |velocity| below which the joints are considered at rest (rad/s or m/s).
REST_VEL = 1e-6


class SmootherError(ValueError):
    """A waypoint that cannot be used (wrong shape, non-finite)."""


class Smoother:
    """ruckig over desc.position_joints. update() -> (pos, vel, acc), each (n_p,)."""

    def __init__(self, desc: RobotDescription, control_dt: float,
                 initial: np.ndarray | None = None) -> None:
        if not control_dt > 0:
            raise ValueError(f"control_dt must be > 0 s, got {control_dt}")
        self.desc = desc
        self.joints = desc.position_joints
        self.dt = float(control_dt)
        lim = desc.limits.select(self.joints)
        self.lower, self.upper = np.array(lim.lower), np.array(lim.upper)
        self.vmax, self.amax, self.jmax = np.array(lim.vel), np.array(lim.acc), np.array(lim.jerk)
        n = self.n = len(self.joints)
        self._otg = Ruckig(n, self.dt)
        self._inp = InputParameter(n)
        self._out = OutputParameter(n)
        self._inp.max_velocity = lim.vel.tolist()
        self._inp.max_acceleration = lim.acc.tolist()
        self._inp.max_jerk = lim.jerk.tolist()
        self._inp.synchronization = Synchronization.Time
        self.errors = 0  # ruckig errors (each one made the smoother brake)
        self.underruns = 0  # waypoints reached with velocity and no next one: braked
        start = desc.home[desc.indices(self.joints)] if initial is None else initial
        self.reset(start)

    # -- commands -------------------------------------------------------------------------------
    def reset(self, pos: np.ndarray) -> None:
        """Start at rest at `pos` (clipped into the position limits)."""
        p = self._vector(pos, "pos")
        p = np.clip(p, self.lower, self.upper)
        self._state = (p, np.zeros(self.n), np.zeros(self.n))
        inp = self._inp
        inp.current_position = p.tolist()
        inp.current_velocity = [0.0] * self.n
        inp.current_acceleration = [0.0] * self.n
        inp.control_interface = ControlInterface.Position
        inp.target_position = p.tolist()
        inp.target_velocity = [0.0] * self.n
        inp.target_acceleration = [0.0] * self.n
        inp.minimum_duration = None
        self._idle = True
        self._fresh = self._arrived_moving = False

    def set_waypoint(self, pos: np.ndarray, vel: np.ndarray | None = None,
                     acc: np.ndarray | None = None, min_duration: float | None = None) -> None:
        """Head for (pos, vel, acc), arriving no earlier than min_duration s from now."""
        p = np.clip(self._vector(pos, "pos"), self.lower, self.upper)
        v = np.zeros(self.n) if vel is None else self._vector(vel, "vel")
        a = np.zeros(self.n) if acc is None else self._vector(acc, "acc")
        v = np.clip(v, -TARGET_MARGIN * self.vmax, TARGET_MARGIN * self.vmax)
        # ruckig needs a target state it can reach and leave within the limits:
        # |a| <= amax and |v| + a^2 / (2 jmax) <= vmax
        a_cap = np.sqrt(2.0 * self.jmax * np.maximum(self.vmax - np.abs(v), 0.0)) * TARGET_MARGIN
        a_cap = np.minimum(a_cap, TARGET_MARGIN * self.amax)
        a = np.clip(a, -a_cap, a_cap)
        # a target at a position limit must not keep moving out of it
        at_lo, at_hi = p <= self.lower, p >= self.upper
        v[(at_lo & (v < 0)) | (at_hi & (v > 0))] = 0.0
        a[(at_lo & (a < 0)) | (at_hi & (a > 0))] = 0.0
        inp = self._inp
        inp.control_interface = ControlInterface.Position
        inp.target_position = p.tolist()
        inp.target_velocity = v.tolist()
        inp.target_acceleration = a.tolist()
        if min_duration is not None and not (np.isfinite(min_duration) and min_duration >= 0):
            raise SmootherError(f"min_duration must be a finite time >= 0 s, got {min_duration}")
        inp.minimum_duration = None if not min_duration else float(min_duration)
        self._idle = False
        self._fresh = True

    def hold(self) -> None:
        """Come to a smooth, jerk-limited stop from the current motion, then stay there."""
        inp = self._inp
        inp.control_interface = ControlInterface.Velocity
        inp.target_velocity = [0.0] * self.n
        inp.target_acceleration = [0.0] * self.n
        inp.minimum_duration = None
        self._idle = False

    # -- tick -----------------------------------------------------------------------------------
    def update(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance one control tick; returns (pos, vel, acc) copies, all finite."""
        if self._idle:
            return tuple(x.copy() for x in self._state)  # type: ignore[return-value]
        if self._arrived_moving and not self._fresh:
            self.underruns += 1  # reached a moving waypoint and nothing followed: brake
            self.hold()
        self._fresh = self._arrived_moving = False
        res = self._step()
        if res not in (Result.Working, Result.Finished):
            self.errors += 1
            self.hold()
            res = self._step()
            if res not in (Result.Working, Result.Finished):
                p = self._state[0]  # cannot even brake: stop where we are
                self.reset(p)
                return p.copy(), np.zeros(self.n), np.zeros(self.n)
        out = self._out
        state = (np.array(out.new_position), np.array(out.new_velocity),
                 np.array(out.new_acceleration))
        out.pass_to_input(self._inp)
        if res == Result.Finished:
            if self._inp.control_interface == ControlInterface.Velocity:
                self.reset(state[0])  # braked to rest: hold position from here
            elif np.max(np.abs(state[1])) > REST_VEL:
                self._arrived_moving = True  # brake next tick unless a waypoint comes first
            else:
                self._idle = True
        self._state = state
        return tuple(x.copy() for x in state)  # type: ignore[return-value]

    def _step(self) -> Result:
        try:
            return self._otg.update(self._inp, self._out)
        except RuckigError:  # invalid input: reported like an error result
            return Result.ErrorInvalidInput

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return tuple(x.copy() for x in self._state)  # type: ignore[return-value]

    def _vector(self, x: np.ndarray, name: str) -> np.ndarray:
        v = np.asarray(x, dtype=np.float64)
        if v.shape != (self.n,):
            raise SmootherError(f"{name} has shape {v.shape}, expected ({self.n},) in "
                                "desc.position_joints order")
        if not np.isfinite(v).all():
            bad = [self.joints[i] for i in np.flatnonzero(~np.isfinite(v))]
            raise SmootherError(f"{name} is not finite for {bad}")
        return v


class BaseSmoother:
    """The base twist (vx, vy, wz; base frame) through ruckig's velocity interface, with the
    base joints' acceleration / jerk limits and robot.yaml safety.base_vel caps."""

    def __init__(self, desc: RobotDescription, control_dt: float) -> None:
        lim = desc.limits.select(desc.base_joints)
        self.vmax = np.array(desc.safety.base_vel, dtype=np.float64)
        self._otg = Ruckig(3, float(control_dt))
        self._inp = InputParameter(3)
        self._out = OutputParameter(3)
        self._inp.control_interface = ControlInterface.Velocity
        self._inp.max_velocity = self.vmax.tolist()
        self._inp.max_acceleration = lim.acc.tolist()
        self._inp.max_jerk = lim.jerk.tolist()
        self._inp.synchronization = Synchronization.No
        self._twist = np.zeros(3)
        self._acc = np.zeros(3)
        self.errors = 0

    def set_twist(self, twist: np.ndarray) -> None:
        tw = np.asarray(twist, dtype=np.float64)
        if tw.shape != (3,) or not np.isfinite(tw).all():
            raise SmootherError(f"base twist must be 3 finite numbers, got {tw.tolist()}")
        self._inp.target_velocity = np.clip(tw, -TARGET_MARGIN * self.vmax,
                                            TARGET_MARGIN * self.vmax).tolist()
        self._inp.target_acceleration = [0.0] * 3

    def hold(self) -> None:
        """Ramp the base down to standstill."""
        self.set_twist(np.zeros(3))

    def update(self) -> tuple[np.ndarray, np.ndarray]:
        """Advance one tick; returns (twist, twist rate)."""
        try:
            res = self._otg.update(self._inp, self._out)
        except RuckigError:
            res = Result.ErrorInvalidInput
        if res not in (Result.Working, Result.Finished):
            self.errors += 1
            self._inp.current_velocity = [0.0] * 3
            self._inp.current_acceleration = [0.0] * 3
            self._twist, self._acc = np.zeros(3), np.zeros(3)
            return self._twist.copy(), self._acc.copy()
        self._twist = np.array(self._out.new_velocity)
        self._acc = np.array(self._out.new_acceleration)
        self._out.pass_to_input(self._inp)
        return self._twist.copy(), self._acc.copy()
