"""Motion stage: ruckig smoothing at the control rate, then the safety guard.

Wraps the kinematics layer's Smoother and SafetyGuard over the position-controlled joints;
the base is velocity-driven and carried as a twist. Commands are full joint-order vectors
(base entries hold the last measured base pose; they are never commanded as positions).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from xr1_policy_node.runtime.scheduler import Waypoint

AT_REST_VEL = 1e-3  # rad/s or m/s: below this on every joint the robot is at rest


class MotionOut(NamedTuple):
    positions: np.ndarray  # (n,) joint order
    velocities: np.ndarray  # (n,)
    base_twist: np.ndarray  # (3,)


class MotionStage:
    def __init__(self, desc, control_dt: float) -> None:
        from xr1_policy_node.kinematics.safety import SafetyGuard
        from xr1_policy_node.kinematics.smoother import BaseSmoother, Smoother

        self.desc = desc
        self.n_joints = desc.n
        self.action_dim = desc.action_layout.dim
        self._pidx = desc.indices(desc.position_joints)
        self._smoother = Smoother(desc, control_dt)
        self._guard = SafetyGuard(desc, control_dt)
        self._base_factory = lambda: BaseSmoother(desc, control_dt)
        self._base = self._base_factory()
        self._q: np.ndarray | None = None  # full joint-order template (base entries)
        self._pos: np.ndarray | None = None  # last commanded position-joint positions
        self._vel: np.ndarray | None = None
        self._twist = np.zeros(3)
        self._stopping = False
        self.clamps_total = 0
        self.smoother_errors = 0  # waypoints ruckig refused (the motion braked instead)

    def counters(self) -> dict[str, int]:
        """Since start: waypoints ruckig refused, and underruns (a moving waypoint reached with
        nothing after it: the smoother braked)."""
        return {"smoother_errors": self.smoother_errors,
                "smoother_underruns": self._smoother.underruns}

    def count_clamps(self, clamps: int) -> None:
        """Clamps applied upstream (IK targets of an accepted chunk) join the guard's."""
        self.clamps_total += int(clamps)

    @property
    def seeded(self) -> bool:
        return self._pos is not None

    def seed(self, q: np.ndarray) -> None:
        """Start from the measured posture at rest (first state, or after a restart)."""
        self._q = np.array(q, dtype=np.float64)
        self._pos = self._q[self._pidx].copy()
        self._vel = np.zeros_like(self._pos)
        self._twist = np.zeros(3)
        self._base = self._base_factory()
        self._smoother.reset(self._pos)
        self._guard.reset(self._pos)
        self._stopping = False

    def unseed(self) -> None:
        """Forget the commanded posture (the robot may be anywhere): nothing to command until
        the next seed()."""
        self._pos = None

    def distance(self, q: np.ndarray) -> float:
        """Largest |measured - commanded| over the position joints."""
        return float(np.max(np.abs(np.asarray(q)[self._pidx] - self._pos)))

    def warm_q(self) -> np.ndarray:
        q = self._q.copy()
        q[self._pidx] = self._pos
        return q

    def set_waypoint(self, wp: Waypoint) -> None:
        self._stopping = False
        self._smoother.set_waypoint(wp.position[self._pidx], wp.velocity[self._pidx],
                                    wp.acceleration[self._pidx], wp.min_duration)
        self._base.set_twist(np.asarray(wp.base_twist, dtype=np.float64))

    def stop(self) -> None:
        """Come to a smooth stop where the motion takes us (ruckig, jerk-limited)."""
        if not self._stopping:
            self._smoother.hold()
            self._base.hold()
            self._stopping = True

    def stop_base(self) -> None:
        self._base.hold()

    def freeze(self) -> None:
        """Stop now (e-stop): hold the last commanded position, zero velocity."""
        self._smoother.reset(self._pos)
        self._guard.reset(self._pos)
        self._vel = np.zeros_like(self._pos)
        self._base = self._base_factory()  # zero base velocity now, not ramped
        self._twist = np.zeros(3)
        self._stopping = True

    def at_rest(self) -> bool:
        return (self._vel is not None and float(np.max(np.abs(self._vel))) < AT_REST_VEL
                and float(np.max(np.abs(self._twist))) < AT_REST_VEL)

    def update(self, steps: int = 1) -> MotionOut:
        """Advance `steps` control periods (normally 1); returns the guarded command."""
        for _ in range(steps):
            pos, vel, twist = self._step()
        return self._full(pos, vel, twist)

    def _step(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        try:
            pos, vel, _ = self._smoother.update()
        except Exception:  # ruckig refused this target (RuckigError): brake instead
            self.smoother_errors += 1
            try:
                self._smoother.hold()
                pos, vel, _ = self._smoother.update()
            except Exception:
                self._smoother.reset(self._pos)  # cannot even brake: stay where we are
                pos, vel = self._pos.copy(), np.zeros_like(self._pos)
        twist, _ = self._base.update()
        pos, vel, twist, clamps = self._guard.check(pos, vel, twist)
        self._twist = twist
        self.clamps_total += clamps
        self._pos, self._vel = pos, vel
        return pos, vel, twist

    def hold_command(self) -> MotionOut:
        return self._full(self._pos, np.zeros_like(self._pos), np.zeros(3))

    def _full(self, pos: np.ndarray, vel: np.ndarray, twist: np.ndarray) -> MotionOut:
        q = self._q.copy()
        q[self._pidx] = pos
        v = np.zeros(self.n_joints)
        v[self._pidx] = vel
        return MotionOut(q, v, np.asarray(twist, dtype=np.float64))
