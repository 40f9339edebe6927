"""How far one tick advances: the wall-clock period between ticks (for status), the control
periods the node clock skipped, and a clock that went back (a restarted simulator)."""

from __future__ import annotations

import time

from xr1_policy_node.runtime.stats import LatencyWindow

TIME_JUMP_S = 0.5  # the clock going back by more than this = a restarted simulator
MAX_CATCH_UP = 5  # most control periods one tick advances the motion by


class TickClock:
    def __init__(self, control_dt: float, window: int) -> None:
        self.control_dt = control_dt
        self.period = LatencyWindow(max(window, 1000))  # wall time between ticks
        self._last_wall: float | None = None
        self.last_now: float | None = None

    def advance(self, now: float) -> tuple[int, float | None]:
        """(control periods to advance, the time the clock jumped back from or None).

        Ticks the node clock skipped (a sim /clock that came in bunches) are caught up, so
        trajectories keep their timing on the node clock."""
        wall = time.perf_counter()
        if self._last_wall is not None:
            self.period.add(wall - self._last_wall)
        self._last_wall = wall
        steps, jumped_from = 1, None
        if self.last_now is not None:
            if now < self.last_now - TIME_JUMP_S:
                jumped_from = self.last_now
            else:
                steps = int(min(MAX_CATCH_UP, max(1, round((now - self.last_now)
                                                             / self.control_dt))))
        self.last_now = now
        return steps, jumped_from
