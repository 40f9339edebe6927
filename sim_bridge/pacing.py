"""Pacing of sim time against wall time (no ROS).

speed = sim seconds per wall second; 0 runs as fast as possible. When the sim falls behind
by more than `max_lag` wall seconds (a slow step, a loaded machine) the pacer re-anchors
instead of racing to catch up, and counts the overrun. The default lag is two control periods:
racing through 0.1 s of sim time in a few ms of wall time would put every client's view of
/clock that far behind, and their stamped commands would end before the sim's time (measured
under load: a fifth fewer rejected commands than with 0.1 s).
"""

from __future__ import annotations

import time


class Pacer:
    def __init__(self, speed: float, max_lag: float = 0.02) -> None:
        if speed < 0:
            raise ValueError(f"speed must be >= 0, got {speed}")
        self.speed = speed
        self.max_lag = max_lag
        self.overruns = 0
        self._wall0: float | None = None
        self._sim0 = 0.0

    def start(self, sim_time: float) -> None:
        self._wall0 = time.monotonic()
        self._sim0 = sim_time

    def wait(self, sim_time: float) -> None:
        """Sleep until wall time catches up with `sim_time`."""
        if self.speed == 0:
            return
        if self._wall0 is None:
            self.start(sim_time)
            return
        due = self._wall0 + (sim_time - self._sim0) / self.speed
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        elif -delay > self.max_lag:
            self.overruns += 1
            self.start(sim_time)

    def real_time_factor(self, sim_time: float) -> float:
        """Sim seconds per wall second since the last anchor."""
        if self._wall0 is None:
            return float("nan")
        wall = time.monotonic() - self._wall0
        return (sim_time - self._sim0) / wall if wall > 0 else float("nan")
