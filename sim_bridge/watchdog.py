"""Robot-side command watchdog, like a real driver's (no ROS).

Joint commands: the deadline is `timeout` after the later of the last command and the end of
the trajectory it started (JTC's cmd_timeout counts from the last point). Base: `timeout`
after the last /cmd_vel. Each lapse trips once and is counted.
"""

from __future__ import annotations

import math


class Watchdog:
    def __init__(self, timeout: float) -> None:
        self.timeout = timeout  # s, sim time
        self.arm_trips = 0
        self.base_trips = 0
        self._arm_deadline = math.inf
        self._base_deadline = math.inf

    def reset(self, now: float) -> None:
        """Disarm both (nothing commanded yet in the new episode)."""
        del now
        self._arm_deadline = math.inf
        self._base_deadline = math.inf

    def arm_command(self, now: float, trajectory_end: float) -> None:
        self._arm_deadline = max(now, trajectory_end) + self.timeout

    def base_command(self, now: float) -> None:
        self._base_deadline = now + self.timeout

    def check(self, now: float) -> tuple[bool, bool]:
        """(arm tripped now, base tripped now); a trip disarms until the next command."""
        arm = now > self._arm_deadline
        base = now > self._base_deadline
        if arm:
            self.arm_trips += 1
            self._arm_deadline = math.inf
        if base:
            self.base_trips += 1
            self._base_deadline = math.inf
        return arm, base
