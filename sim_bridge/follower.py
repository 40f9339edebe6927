"""Joint trajectory following with ros2_control JTC semantics (no ROS).

A new trajectory replaces the active one. It starts at its header stamp (or on receipt when
the stamp is zero) from the current setpoint, and is interpolated point to point: linear with
positions only, cubic Hermite with velocities, quintic with velocities and accelerations.
Joints the trajectory does not name keep their setpoint. After the last point the setpoint
holds it. Setpoints are clamped into the joint range, so interpolation overshoot never
commands a joint outside its limits, and rate-limited to the joint velocity limits, as a
driver would: a jump (a far point given a short time) is executed at the limit speed instead
of as a step the servo would overshoot past the joint's range.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sim_bridge.commands import Trajectory


def _hermite(p0, v0, p1, v1, T, s):  # noqa: ANN001 - numpy arrays
    """Cubic Hermite at time s in [0, T]."""
    u = s / T
    h00 = 2 * u**3 - 3 * u**2 + 1
    h10 = u**3 - 2 * u**2 + u
    h01 = -2 * u**3 + 3 * u**2
    h11 = u**3 - u**2
    pos = h00 * p0 + h10 * T * v0 + h01 * p1 + h11 * T * v1
    dh00 = (6 * u**2 - 6 * u) / T
    dh10 = 3 * u**2 - 4 * u + 1
    dh01 = (-6 * u**2 + 6 * u) / T
    dh11 = 3 * u**2 - 2 * u
    vel = dh00 * p0 + dh10 * v0 + dh01 * p1 + dh11 * v1
    return pos, vel


def _quintic(p0, v0, a0, p1, v1, a1, T, s):  # noqa: ANN001 - numpy arrays
    """Quintic polynomial matching position, velocity, acceleration at both ends."""
    T2, T3, T4, T5 = T**2, T**3, T**4, T**5
    c0, c1, c2 = p0, v0, a0 / 2
    c3 = (20 * (p1 - p0) - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T2) / (2 * T3)
    c4 = (30 * (p0 - p1) + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T2) / (2 * T4)
    c5 = (12 * (p1 - p0) - (6 * v1 + 6 * v0) * T - (a0 - a1) * T2) / (2 * T5)
    pos = c0 + c1 * s + c2 * s**2 + c3 * s**3 + c4 * s**4 + c5 * s**5
    vel = c1 + 2 * c2 * s + 3 * c3 * s**2 + 4 * c4 * s**3 + 5 * c5 * s**4
    return pos, vel


class TrajectoryFollower:
    """Position setpoints for the position-controlled joints, driven by trajectories."""

    def __init__(
        self,
        joint_names: Sequence[str],
        initial: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        velocity: np.ndarray | None = None,
    ) -> None:
        self.joint_names = tuple(joint_names)
        self._index = {n: i for i, n in enumerate(self.joint_names)}
        self._lower = np.asarray(lower, dtype=float)
        self._upper = np.asarray(upper, dtype=float)
        self.setpoint = np.clip(np.asarray(initial, dtype=float), self._lower, self._upper)
        self.setpoint_velocity = np.zeros_like(self.setpoint)
        self._vmax = (np.full(len(self.joint_names), np.inf) if velocity is None
                      else np.asarray(velocity, dtype=float))
        self._last_update: float | None = None
        self.rate_limited = 0  # updates in which some joint hit its velocity limit
        self._traj: Trajectory | None = None
        self._cols: np.ndarray | None = None
        self._start = 0.0
        self._knot_t = np.zeros(0)
        self._knot_p = np.zeros((0, 0))
        self._knot_v: np.ndarray | None = None
        self._knot_a: np.ndarray | None = None

    @property
    def active(self) -> bool:
        return self._traj is not None

    @property
    def end_time(self) -> float:
        """Sim time the active trajectory reaches its last point (-inf when none)."""
        if self._traj is None:
            return -np.inf
        return self._start + float(self._knot_t[-1])

    def hold(self, positions: np.ndarray | None = None) -> None:
        """Drop the active trajectory; hold `positions` (default: the current setpoint)."""
        self._traj = None
        if positions is not None:
            self.setpoint = np.clip(np.asarray(positions, dtype=float), self._lower, self._upper)
        self.setpoint_velocity[:] = 0.0

    def accept(self, traj: Trajectory, now: float) -> None:
        """Make `traj` the active trajectory (validated beforehand), received at sim time now."""
        if traj.times.size == 0:  # JTC: an empty trajectory stops the motion
            self.hold()
            return
        cols = np.array([self._index[n] for n in traj.joint_names])
        start = now if traj.start_time is None else traj.start_time
        p0 = self.setpoint[cols]
        v0 = self.setpoint_velocity[cols]
        if traj.times[0] <= 0.0:  # the first point is the start state itself
            t = traj.times
            p, v, a = traj.positions, traj.velocities, traj.accelerations
        else:
            t = np.concatenate([[0.0], traj.times])
            p = np.vstack([p0, traj.positions])
            v = None if traj.velocities is None else np.vstack([v0, traj.velocities])
            a = None if traj.accelerations is None else np.vstack(
                [np.zeros_like(p0), traj.accelerations])
        self._traj, self._cols, self._start = traj, cols, start
        self._knot_t, self._knot_p, self._knot_v, self._knot_a = t, p, v, a

    def update(self, now: float) -> np.ndarray:
        """Setpoints (all position joints) at sim time now."""
        dt = 0.0 if self._last_update is None else max(0.0, now - self._last_update)
        self._last_update = now
        if self._traj is None or self._cols is None:
            return self.setpoint
        s = now - self._start
        t, p = self._knot_t, self._knot_p
        if s < 0.0:  # stamped in the future: not started yet, keep the old setpoint
            return self.setpoint
        finished = s >= t[-1]
        if finished:
            pos = p[-1]
            vel = self._knot_v[-1] if self._knot_v is not None else np.zeros(p.shape[1])
        else:
            i = int(np.searchsorted(t, s, side="right")) - 1
            T, ds = t[i + 1] - t[i], s - t[i]
            if self._knot_a is not None and self._knot_v is not None:
                pos, vel = _quintic(p[i], self._knot_v[i], self._knot_a[i], p[i + 1],
                                    self._knot_v[i + 1], self._knot_a[i + 1], T, ds)
            elif self._knot_v is not None:
                pos, vel = _hermite(p[i], self._knot_v[i], p[i + 1], self._knot_v[i + 1], T, ds)
            else:
                pos = p[i] + (p[i + 1] - p[i]) * (ds / T)
                vel = (p[i + 1] - p[i]) / T
        cols = self._cols
        pos = np.clip(pos, self._lower[cols], self._upper[cols])
        step = self._vmax[cols] * dt if dt > 0 else np.full(len(cols), np.inf)
        delta = pos - self.setpoint[cols]
        limited = bool(np.any(np.abs(delta) > step + 1e-12))
        if limited:
            self.rate_limited += 1
            pos = self.setpoint[cols] + np.clip(delta, -step, step)
            vel = np.clip(delta / max(dt, 1e-9), -self._vmax[cols], self._vmax[cols])
        elif finished:
            self._traj = None  # reached the last point: hold it
        self.setpoint[cols] = pos
        self.setpoint_velocity[cols] = vel
        return self.setpoint
