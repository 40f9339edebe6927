"""The control tick on the wall clock, in a thread of its own with absolute deadlines.

An rclpy timer fires on the callback thread (the one rclpy's executor spins), so every image,
joint-state or status callback in front of it delays the tick (measured in bench/node_bench.py:
idle p99 12.5 ms for a 10 ms timer). A real-time loop belongs in its own thread, as
ros2_control's controller_manager does it: sleep until the next deadline (k * period from the
start, so errors do not accumulate), tick, and skip, not burst, the ticks an overrun has
missed. With use_sim_time the node keeps an rclpy timer instead: sim time is paced by /clock,
and rcl handles its jumps (a restarted bridge starts its clock at 0 again).

On a shared machine the scheduler, not the GIL, is what delays a wake-up most: the sim and
the inference worker keep the cores busy. So, as ros2_control does, the thread asks for
SCHED_FIFO at a configurable priority; where the OS refuses (no CAP_SYS_NICE / rtprio
limit), it runs at normal priority and says why in ``priority_error``.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable

from xr1_policy_node.runtime.rt_priority import request_fifo
from xr1_policy_node.runtime.stats import LatencyWindow

# A thread that wakes for its deadline waits for the GIL until the running thread yields it:
# at most the switch interval, 5 ms by default. 1 ms bounds that wait to a tenth of a period.
GIL_SWITCH_INTERVAL_S = 0.001


class ControlThread:
    def __init__(self, period_s: float, tick: Callable[[], None],
                 on_error: Callable[[BaseException], None], priority: int = 0,
                 window: int = 1000) -> None:
        if not period_s > 0:
            raise ValueError(f"control period must be > 0, got {period_s}")
        if not 0 <= priority <= 99:
            raise ValueError(f"SCHED_FIFO priority must be in 0..99 (0: normal), got {priority}")
        self.period = period_s
        self.priority = priority
        self.realtime = False  # SCHED_FIFO granted
        self.priority_error = ""  # why not, when it was asked for and refused
        self._started = threading.Event()
        self._tick = tick
        self._on_error = on_error
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="xr1_control", daemon=True)
        self.skipped = 0  # deadlines missed by an overrun (not made up later)
        # What a long control period is made of: the wake-up after the deadline (the OS, the
        # machine, the GIL) and the tick itself (our code, the controller lock).
        self.wake_late = LatencyWindow(window)
        self.tick_time = LatencyWindow(window)

    def start(self) -> None:
        """Start ticking; returns once the thread runs and its priority is settled."""
        sys.setswitchinterval(min(sys.getswitchinterval(), GIL_SWITCH_INTERVAL_S))
        self._thread.start()
        self._started.wait(2.0)

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop ticking; returns once no tick runs any more (or after timeout_s)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)

    def _set_priority(self) -> None:
        if self.priority == 0:
            return
        self.priority_error = request_fifo(self.priority)
        self.realtime = not self.priority_error

    def _run(self) -> None:
        self._set_priority()
        self._started.set()
        t0 = time.monotonic()
        k = 1
        while not self._stop.wait(max(0.0, t0 + k * self.period - time.monotonic())):
            woke = time.monotonic()
            self.wake_late.add(woke - (t0 + k * self.period))
            try:
                self._tick()
            except Exception as e:  # noqa: BLE001 - the loop must outlive one bad tick
                self._on_error(e)
            self.tick_time.add(time.monotonic() - woke)
            k += 1
            behind = time.monotonic() - (t0 + k * self.period)
            if behind >= self.period:  # overran whole periods: run once now, skip the rest
                missed = math.floor(behind / self.period)
                self.skipped += missed
                k += missed
